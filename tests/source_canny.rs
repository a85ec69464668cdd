//! source → canny across real processes: the edge images that arrive are OpenCV's Canny of
//! the dataset frames, byte for byte, with frame ids and stamps carried.

use gcnloc_contract::messages::{Attribute, PixelFormat};
use gcnloc_contract::topics::Topic;
use gcnloc_tests::*;
use gcnloc_transport::transport::{FrameInput, Wake};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// OpenCV's Canny (100/200, aperture 3, L1) of an image file, computed here, independently of
/// the services: OpenCV decodes the file, BGR → grey.
fn opencv_canny(path: &Path) -> Vec<u8> {
    let bgr = imgcodecs::imread(path.to_str().unwrap(), imgcodecs::IMREAD_COLOR).unwrap();
    assert!(!bgr.empty(), "OpenCV cannot read {}", path.display());
    let mut grey = Mat::default();
    imgproc::cvt_color(&bgr, &mut grey, imgproc::COLOR_BGR2GRAY, 0).unwrap();
    let mut edges = Mat::default();
    imgproc::canny(&grey, &mut edges, 100.0, 200.0, 3, false).unwrap();
    edges.data_bytes().unwrap().to_vec()
}

#[test]
fn canny_images_equal_opencv_canny_and_carry_ids_and_stamps() {
    let ns = unique_namespace("sc");
    let frames = 40;
    let watch = StatsWatch::open(&ns);
    let canny = Proc::spawn(Command::new(bin("gcnloc-canny")).args(["--namespace", ns.as_str()]));
    watch.wait_for("canny ready", Duration::from_secs(20), |m| {
        m.service_name() == "canny" && m.pid == canny.pid()
    });

    // Subscribe to both topics before the source starts, so nothing is published unseen.
    let node = test_node("test-reader", &ns);
    let mut rgb_in = FrameInput::open(&node, &ns, Topic::FrameRgb, Wake::Park).unwrap();
    let mut canny_in = FrameInput::open(&node, &ns, Topic::FrameCanny, Wake::Park).unwrap();

    let folder = nordland("summer");
    // Start at frame 100 so the ids (from 0) and the dataset positions differ.
    let source = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--namespace",
        ns.as_str(),
        "--dataset",
        &format!("nordland:{}", folder.display()),
        "--start",
        "100",
        "--end",
        &(100 + frames).to_string(),
    ]));

    let mut rgb_headers = HashMap::new();
    let mut edges = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while edges.len() < frames && Instant::now() < deadline {
        if let Some(f) = rgb_in.next(Duration::from_millis(2)).unwrap() {
            rgb_headers.insert(f.header().frame_id, *f.header());
        }
        if let Some(f) = canny_in.next(Duration::from_millis(2)).unwrap() {
            edges.push((*f.header(), f.pixels().unwrap().to_vec()));
        }
    }
    while let Some(f) = rgb_in.next(Duration::from_millis(50)).unwrap() {
        rgb_headers.insert(f.header().frame_id, *f.header());
    }
    let out = source.finish(Duration::from_secs(30));
    assert!(out.status.success(), "source failed: {}", text(&out.stderr));
    assert_eq!(edges.len(), frames, "canny frames received");

    let mut files: Vec<_> = std::fs::read_dir(&folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    for (i, (h, pixels)) in edges.iter().enumerate() {
        assert_eq!(h.frame_id, i as u64, "frame ids in order from 0");
        assert_eq!(h.dataset_index, 100 + i as u64);
        assert_eq!(h.attribute(), Ok(Attribute::Canny));
        assert_eq!(h.pixel_format(), Ok(PixelFormat::Gray8));
        let rgb = rgb_headers
            .get(&h.frame_id)
            .expect("rgb frame of the same id");
        assert_eq!(
            h.stamp_ns, rgb.stamp_ns,
            "stamp carried for frame {}",
            h.frame_id
        );
        assert!(h.stamp_ns > 0);
        assert_eq!((h.width, h.height), (rgb.width, rgb.height));
        let expected = opencv_canny(&files[h.dataset_index as usize]);
        assert_eq!(pixels.len(), expected.len());
        assert!(
            pixels == &expected,
            "frame {} differs from OpenCV's Canny",
            h.frame_id
        );
    }
    // The frames are not all empty: the comparison means something.
    let edge_pixels: usize = edges
        .iter()
        .map(|(_, p)| p.iter().filter(|&&v| v == 255).count())
        .sum();
    assert!(
        edge_pixels > 1000,
        "only {edge_pixels} edge pixels in {frames} frames"
    );
    assert_eq!(rgb_in.dropped() + canny_in.dropped(), 0);
    let out = canny.terminate(Duration::from_secs(10));
    assert!(
        out.status.success(),
        "canny did not stop cleanly: {}",
        text(&out.stderr)
    );
}

#[test]
fn a_missing_dataset_folder_is_a_clear_error() {
    let ns = unique_namespace("missing");
    let out = Proc::spawn(Command::new(bin("gcnloc-source")).args([
        "--namespace",
        ns.as_str(),
        "--dataset",
        "nordland:/no/such/dataset/summer",
    ]))
    .finish(Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("/no/such/dataset/summer") && err.contains("does not exist"),
        "{err}"
    );
}
