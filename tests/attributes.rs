//! The attribute services alone between real processes: this test publishes frames on
//! `frame/rgb` and reads what `gcnloc-segment` and `gcnloc-depth` make of them.

use gcnloc_contract::messages::{Attribute, FrameHeader, PixelFormat};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_tests::*;
use gcnloc_transport::transport::{Frame, FrameInput, Wake};
use std::collections::BTreeSet;
use std::process::Command;
use std::time::{Duration, Instant};

/// Cityscapes colours of ids 0..19 (from models/PROVENANCE.md, written out here again).
const PALETTE: [[u8; 3]; 20] = [
    [128, 64, 128],
    [244, 35, 232],
    [70, 70, 70],
    [102, 102, 156],
    [190, 153, 153],
    [153, 153, 153],
    [250, 170, 30],
    [220, 220, 0],
    [107, 142, 35],
    [152, 251, 152],
    [70, 130, 180],
    [220, 20, 60],
    [255, 0, 0],
    [0, 0, 142],
    [0, 0, 70],
    [0, 60, 100],
    [0, 80, 100],
    [0, 0, 230],
    [119, 11, 32],
    [0, 0, 0],
];

const W: u32 = 540;
const H: u32 = 400;

/// The Cityscapes street image, resized to 540×400 by the image crate.
fn street() -> Vec<u8> {
    let path = repo().join("tests/fixtures/cityscapes/frankfurt_000000_000294_leftImg8bit.png");
    image::open(path)
        .unwrap()
        .resize_exact(W, H, image::imageops::FilterType::Triangle)
        .to_rgb8()
        .into_raw()
}

fn header(id: u64, format: PixelFormat) -> FrameHeader {
    FrameHeader {
        frame_id: id,
        stamp_ns: 1_000_000 + id * 7,
        dataset_index: 100 + id,
        latitude: 51.75,
        longitude: -1.26,
        odometry_m: id as f64 * 2.0,
        class_id: 3,
        width: W,
        height: H,
        pixel_format: format as u32,
        attribute: Attribute::Rgb as u32,
        id_stride: 1,
        producer_id: 0,
        feature: 0,
        publisher_pid: 0,
        flags: 0,
    }
}

/// Starts `n` instances of a service and waits until all are ready.
fn start(ns: &Namespace, binary: &str, service: &str, n: u32, extra: &[&str]) -> Vec<Proc> {
    let watch = StatsWatch::open(ns);
    let procs: Vec<Proc> = (0..n)
        .map(|i| {
            Proc::spawn(
                Command::new(bin(binary))
                    .args(["--namespace", ns.as_str()])
                    .args(["--instance", &i.to_string(), "--instances", &n.to_string()])
                    .args(extra),
            )
        })
        .collect();
    let mut ready = BTreeSet::new();
    while ready.len() < n as usize {
        let m = watch.wait_for("ready", Duration::from_secs(60), |m| {
            m.service_name() == service
        });
        ready.insert(m.instance);
    }
    procs
}

/// Reads frames from `inputs` until `n` have arrived on each (or a minute has passed).
fn collect(inputs: &mut [FrameInput], n: usize) -> Vec<Vec<(FrameHeader, Vec<u8>)>> {
    let mut got: Vec<Vec<(FrameHeader, Vec<u8>)>> = inputs.iter().map(|_| Vec::new()).collect();
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.iter().any(|g| g.len() < n) && Instant::now() < deadline {
        for (input, g) in inputs.iter_mut().zip(&mut got) {
            if let Some(f) = input.next(Duration::from_millis(5)).unwrap() {
                let f: Frame = f;
                g.push((*f.header(), f.payload().to_vec()));
            }
        }
    }
    got
}

fn carried(a: &FrameHeader, b: &FrameHeader) {
    assert_eq!(
        (a.frame_id, a.stamp_ns, a.dataset_index, a.class_id),
        (b.frame_id, b.stamp_ns, b.dataset_index, b.class_id)
    );
    assert_eq!(
        (a.latitude, a.longitude, a.odometry_m),
        (b.latitude, b.longitude, b.odometry_m)
    );
    assert_eq!((a.width, a.height), (b.width, b.height));
}

#[test]
fn segment_carries_the_frame_and_draws_only_palette_colours() {
    let ns = unique_namespace("seg");
    let feeder = Feeder::open(&ns, Topic::FrameRgb, (W * H * 3) as usize);
    let procs = start(&ns, "gcnloc-segment", "segment", 1, &[]);
    let node = test_node("test", &ns);
    let mut inputs = [
        FrameInput::open(&node, &ns, Topic::FrameSegment, Wake::Park).unwrap(),
        FrameInput::open(&node, &ns, Topic::FrameSegmentIds, Wake::Park).unwrap(),
    ];
    let rgb = street();
    let watch = StatsWatch::open(&ns);
    let mut frames: Vec<_> = (0..5)
        .map(|id| (header(id, PixelFormat::Rgb8), rgb.clone()))
        .collect();
    // A grey frame where RGB is expected: skipped, counted, logged.
    frames[3] = (
        header(3, PixelFormat::Gray8),
        rgb[..(W * H) as usize].to_vec(),
    );
    feeder.feed(frames);
    let got = collect(&mut inputs, 4);
    feeder.finish();
    let (colour, ids) = (&got[0], &got[1]);
    assert_eq!(colour.len(), 4, "colour frames");
    assert_eq!(ids.len(), 4, "id frames");
    let sent: Vec<u64> = colour.iter().map(|(h, _)| h.frame_id).collect();
    assert_eq!(sent, [0, 1, 2, 4]);
    for ((ch, cpx), (ih, ipx)) in colour.iter().zip(ids) {
        let want = header(ch.frame_id, PixelFormat::Rgb8);
        carried(ch, &want);
        carried(ih, &want);
        assert_eq!(ch.pixel_format(), Ok(PixelFormat::Rgb8));
        assert_eq!(ih.pixel_format(), Ok(PixelFormat::ClassId8));
        assert_eq!(ch.attribute(), Ok(Attribute::Segment));
        assert_eq!(cpx.len(), (W * H * 3) as usize);
        assert_eq!(ipx.len(), (W * H) as usize);
        for (px, &id) in cpx.chunks_exact(3).zip(ipx) {
            assert!(id < 20, "class id {id}");
            assert_eq!(px, PALETTE[id as usize], "colour of class {id}");
        }
        // A street: road (0), building (2), vegetation (8) and sky (10) cover real areas.
        for class in [0u8, 2, 8, 10] {
            let n = ipx.iter().filter(|&&c| c == class).count();
            assert!(n > (W * H / 100) as usize, "class {class}: {n} pixels");
        }
    }
    let m = watch.wait_for("skip counted", Duration::from_secs(5), |m| {
        m.service_name() == "segment" && m.skipped == 1 && m.processed == 4
    });
    assert_eq!(m.dropped, 0);
    let out = procs
        .into_iter()
        .next()
        .unwrap()
        .terminate(Duration::from_secs(10));
    let log = text(&out.stderr);
    assert!(
        log.contains("skipping frame 3") && log.contains("Gray8"),
        "{log}"
    );
}

#[test]
fn two_segment_instances_deliver_every_frame_once() {
    let ns = unique_namespace("seg2");
    let feeder = Feeder::open(&ns, Topic::FrameRgb, (W * H * 3) as usize);
    let procs = start(
        &ns,
        "gcnloc-segment",
        "segment",
        2,
        &["--threads", "1", "--size", "256x128"],
    );
    let node = test_node("test", &ns);
    let mut inputs = [FrameInput::open(&node, &ns, Topic::FrameSegmentIds, Wake::Park).unwrap()];
    let rgb = street();
    let frames = 12u64;
    feeder.feed(
        (0..frames)
            .map(|id| (header(id, PixelFormat::Rgb8), rgb.clone()))
            .collect(),
    );
    let got = collect(&mut inputs, frames as usize);
    let mut ids: Vec<u64> = got[0].iter().map(|(h, _)| h.frame_id).collect();
    // A frame delivered twice would come after the others: give it time to.
    while let Some(f) = inputs[0].next(Duration::from_millis(1500)).unwrap() {
        ids.push(f.header().frame_id);
    }
    feeder.finish();
    assert_eq!(ids.len(), frames as usize, "no frame twice: {ids:?}");
    assert_eq!(
        ids.iter().copied().collect::<BTreeSet<_>>(),
        (0..frames).collect()
    );
    // Each instance's stream steps by 2: the reader counts no gap.
    assert!(got[0].iter().all(|(h, _)| h.id_stride == 2));
    assert_eq!(got[0].len(), frames as usize);
    assert_eq!(inputs[0].dropped(), 0);
    drop(procs);
}

#[test]
fn depth_gives_a_grey_image_of_the_frames_size() {
    let ns = unique_namespace("dep");
    let feeder = Feeder::open(&ns, Topic::FrameRgb, (W * H * 3) as usize);
    let procs = start(&ns, "gcnloc-depth", "depth", 1, &[]);
    let node = test_node("test", &ns);
    let mut inputs = [FrameInput::open(&node, &ns, Topic::FrameDepth, Wake::Park).unwrap()];
    let rgb = street();
    feeder.feed(
        (0..2)
            .map(|id| (header(id, PixelFormat::Rgb8), rgb.clone()))
            .collect(),
    );
    let got = collect(&mut inputs, 2);
    feeder.finish();
    assert_eq!(got[0].len(), 2);
    for (h, px) in &got[0] {
        carried(h, &header(h.frame_id, PixelFormat::Rgb8));
        assert_eq!(h.pixel_format(), Ok(PixelFormat::Gray8));
        assert_eq!(h.attribute(), Ok(Attribute::Depth));
        assert_eq!(px.len(), (W * H) as usize);
        // Stretched between percentiles: most of the range is used.
        let (lo, hi) = (px.iter().min().unwrap(), px.iter().max().unwrap());
        assert!(*lo < 20 && *hi > 235, "range {lo}..{hi}");
    }
    drop(procs);
}

#[test]
fn missing_or_corrupt_models_fail_at_start_naming_the_file() {
    let dir = temp_dir("models");
    let corrupt = dir.join("corrupt.onnx");
    std::fs::write(&corrupt, b"\x08\x07garbage that is not a model").unwrap();
    let missing = dir.join("missing.onnx");
    for binary in ["gcnloc-segment", "gcnloc-depth"] {
        for model in [&missing, &corrupt] {
            let out = Command::new(bin(binary))
                .args(["--namespace", unique_namespace("bad").as_str()])
                .args(["--model", model.to_str().unwrap()])
                .output()
                .unwrap();
            assert_eq!(out.status.code(), Some(2), "{binary} {}", model.display());
            let e = text(&out.stderr);
            assert!(e.contains(model.to_str().unwrap()), "{binary}: {e}");
        }
    }
}

/// A textured stereo pair, 640×320: the right image is the left shifted by 32 px in the left
/// half (near) and by 8 px in the right half (far).
fn stereo_pair() -> (Vec<u8>, Vec<u8>) {
    let (w, h) = (640usize, 320usize);
    let tex =
        |x: usize, y: usize| ((((x / 3) * 7919 + (y / 3) * 104_729) % 251) as u8).wrapping_mul(37);
    let mut left = vec![0u8; w * h * 3];
    let mut right = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let d = if x < w / 2 { 32 } else { 8 };
            left[(y * w + x) * 3..][..3].fill(tex(x + 100, y));
            right[(y * w + x) * 3..][..3].fill(tex(x + d + 100, y));
        }
    }
    (left, right)
}

#[test]
fn stereo_depth_pairs_frames_by_id_and_sees_near_and_far() {
    let ns = unique_namespace("ste");
    let (left_feeder, right_feeder) = (
        Feeder::open(&ns, Topic::FrameStereoLeft, 640 * 320 * 3),
        Feeder::open(&ns, Topic::FrameStereoRight, 640 * 320 * 3),
    );
    let procs = start(&ns, "gcnloc-depth", "depth", 1, &["--stereo"]);
    let node = test_node("test", &ns);
    let mut inputs = [FrameInput::open(&node, &ns, Topic::FrameDepth, Wake::Park).unwrap()];
    let watch = StatsWatch::open(&ns);
    let (left, right) = stereo_pair();
    let hd = |id| FrameHeader {
        width: 640,
        height: 320,
        ..header(id, PixelFormat::Rgb8)
    };
    // Frame 1's right image never comes: it is skipped, frames 0 and 2 are paired.
    left_feeder.feed((0..3).map(|id| (hd(id), left.clone())).collect());
    right_feeder.feed([0, 2].map(|id| (hd(id), right.clone())).to_vec());
    let got = collect(&mut inputs, 2);
    left_feeder.finish();
    right_feeder.finish();
    let ids: Vec<u64> = got[0].iter().map(|(h, _)| h.frame_id).collect();
    if ids != [0, 2] {
        let out = procs
            .into_iter()
            .next()
            .unwrap()
            .terminate(Duration::from_secs(10));
        panic!("depth frames {ids:?}; stderr: {}", text(&out.stderr));
    }
    for (h, px) in &got[0] {
        carried(h, &hd(h.frame_id));
        assert_eq!(h.attribute(), Ok(Attribute::Depth));
        let mean = |x0: usize, x1: usize| {
            let sum: f64 = (80..240)
                .flat_map(|y| (x0..x1).map(move |x| px[y * 640 + x] as f64))
                .sum();
            sum / (160 * (x1 - x0)) as f64
        };
        let (near, far) = (mean(200, 300), mean(400, 560));
        assert!(near + 100.0 < far, "near {near}, far {far}");
    }
    watch.wait_for("the unpaired frame counted", Duration::from_secs(5), |m| {
        m.service_name() == "depth" && m.skipped == 1
    });
    drop(procs);
}

/// OpenCV's Canny (100/200, aperture 3, L1) of an RGB8 image, computed here.
fn opencv_canny(rgb: &[u8], w: u32, h: u32) -> Vec<u8> {
    use opencv::prelude::*;
    let flat = opencv::core::Mat::new_rows_cols_with_data(h as i32, (w * 3) as i32, rgb).unwrap();
    let mut grey = opencv::core::Mat::default();
    let rgb = flat.reshape(3, h as i32).unwrap();
    opencv::imgproc::cvt_color(&rgb, &mut grey, opencv::imgproc::COLOR_RGB2GRAY, 0).unwrap();
    let mut edges = opencv::core::Mat::default();
    opencv::imgproc::canny(&grey, &mut edges, 100.0, 200.0, 3, false).unwrap();
    edges.data_bytes().unwrap().to_vec()
}

/// Issue 29, point 3: `gcnloc-canny --attribute-size 64x32` makes the Canny images of camera frames
/// (the bundled 64×32 winter frames upscaled to 1080×800 by the image crate, as `gcnloc bench
/// live` makes them) at the map's size: each is OpenCV's Canny of the camera frame
/// area-averaged to 64×32 (computed here), and that equals OpenCV's Canny of the frame at the
/// map's size but for the resize's rounding (measured: 97.8 % of the pixels the same).
#[test]
fn canny_at_the_maps_size_from_a_camera_frame_equals_canny_of_the_small_frame() {
    let (cw, ch, mw, mh) = (1080u32, 800u32, 64u32, 32u32);
    let ns = unique_namespace("cannysize");
    let feeder = Feeder::open(&ns, Topic::FrameRgb, (cw * ch * 3) as usize);
    let procs = start(
        &ns,
        "gcnloc-canny",
        "canny",
        1,
        &["--attribute-size", "64x32"],
    );
    let node = test_node("test", &ns);
    let mut inputs = [FrameInput::open(&node, &ns, Topic::FrameCanny, Wake::Park).unwrap()];
    let mut files: Vec<_> = std::fs::read_dir(nordland("winter"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let small: Vec<Vec<u8>> = files[100..120]
        .iter()
        .map(|p| image::open(p).unwrap().to_rgb8().into_raw())
        .collect();
    let frames: Vec<(FrameHeader, Vec<u8>)> = small
        .iter()
        .enumerate()
        .map(|(id, px)| {
            let img = image::RgbImage::from_raw(mw, mh, px.clone()).unwrap();
            let big = image::imageops::resize(&img, cw, ch, image::imageops::FilterType::Triangle);
            let h = FrameHeader {
                width: cw,
                height: ch,
                ..header(id as u64, PixelFormat::Rgb8)
            };
            (h, big.into_raw())
        })
        .collect();
    feeder.feed(frames.clone());
    let got = collect(&mut inputs, small.len());
    feeder.finish();
    // Stopped, not killed: a killed service's files are the namespace's last process's to
    // remove, and this test's node may not be that.
    for p in procs {
        let out = p.terminate(Duration::from_secs(10));
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    assert_eq!(got[0].len(), small.len());
    let (mut same, mut total, mut edges) = (0usize, 0usize, 0usize);
    for (((h, edge), px), (_, big)) in got[0].iter().zip(&small).zip(&frames) {
        assert_eq!((h.width, h.height), (mw, mh));
        assert_eq!(h.pixel_format(), Ok(PixelFormat::Gray8));
        // Exactly OpenCV's Canny of the camera frame area-averaged to the map's size, here.
        let flat =
            opencv::core::Mat::new_rows_cols_with_data(ch as i32, (cw * 3) as i32, big).unwrap();
        let mut down = opencv::core::Mat::default();
        opencv::imgproc::resize(
            &flat.reshape(3, ch as i32).unwrap(),
            &mut down,
            opencv::core::Size::new(mw as i32, mh as i32),
            0.0,
            0.0,
            opencv::imgproc::INTER_AREA,
        )
        .unwrap();
        use opencv::prelude::*;
        assert_eq!(edge, &opencv_canny(down.data_bytes().unwrap(), mw, mh));
        // And but for that resize's rounding the Canny of the small frame itself.
        let want = opencv_canny(px, mw, mh);
        same += edge.iter().zip(&want).filter(|(a, b)| a == b).count();
        edges += want.iter().filter(|&&e| e == 255).count();
        total += want.len();
    }
    let agree = same as f64 / total as f64;
    eprintln!("canny at 64x32 from 1080x800: {agree:.4} of pixels as at 64x32 ({edges} edges)");
    assert!(
        edges > total / 50,
        "the frames have edges: {edges} of {total}"
    );
    assert!(agree > 0.97, "{agree}");
}
