//! PyDNet through OpenCV dnn against the reference output of models/PROVENANCE.md
//! (tests/fixtures/cityscapes, made by scripts/make-reference-fixtures.py).

use gcnloc_depth::{preprocess, DepthModel, MonoDepth, INPUT_H, INPUT_W};
use opencv::core::Mat;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cityscapes")
        .join(format!("frankfurt_000000_000294_{name}"))
}

fn reference_depth() -> Vec<f32> {
    let bytes = std::fs::read(fixture("pydnet_448x640.f32")).unwrap();
    assert_eq!(bytes.len(), 448 * 640 * 4);
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// Pearson correlation.
fn correlation(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let n = a.len() as f64;
    let (ma, mb) = (
        a.iter().map(|&v| v as f64).sum::<f64>() / n,
        b.iter().map(|&v| v as f64).sum::<f64>() / n,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (x as f64 - ma, y as f64 - mb);
        sab += dx * dy;
        saa += dx * dx;
        sbb += dy * dy;
    }
    sab / (saa * sbb).sqrt()
}

#[test]
fn the_exact_reference_tensor_gives_the_reference_depth() {
    // The reference NHWC tensor, rebuilt from its 8-bit pixels as v / 255 (bit for bit).
    let rgb = image::open(fixture("pydnet_input_448x640.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(rgb.dimensions(), (INPUT_W, INPUT_H));
    let tensor: Vec<f32> = rgb.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
    let mut model = DepthModel::load(None).unwrap();
    let depth = model.depth_of_tensor(&tensor).unwrap();
    let r = correlation(&depth, &reference_depth());
    println!("exact tensor: correlation {r:.6}");
    assert!(r >= 0.999, "{r}");
}

#[test]
fn the_whole_path_from_the_png_correlates_with_the_reference() {
    let img = image::open(fixture("leftImg8bit.png")).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    let mut resized = Mat::default();
    let mut tensor = Vec::new();
    preprocess(img.as_raw(), w, h, &mut resized, &mut tensor).unwrap();
    let mut model = DepthModel::load(None).unwrap();
    let depth = model.depth_of_tensor(&tensor).unwrap();
    let r = correlation(&depth, &reference_depth());
    println!("own resize: correlation {r:.6}");
    assert!(r >= 0.99, "{r}");

    // The 8-bit image at the frame's size: spread over the range, far at the top (sky and
    // buildings), near at the bottom (the road in front of the car).
    let mut mono = MonoDepth::new(model, Default::default()).unwrap();
    let mut out = vec![0u8; (w * h) as usize];
    mono.depth_image(img.as_raw(), w, h, &mut out).unwrap();
    let zeros = out.iter().filter(|&&v| v == 0).count() as f64 / out.len() as f64;
    let full = out.iter().filter(|&&v| v == 255).count() as f64 / out.len() as f64;
    assert!(zeros < 0.05 && full < 0.05, "clipped {zeros} {full}");
    let row_mean = |y: u32| {
        out[(y * w) as usize..((y + 1) * w) as usize]
            .iter()
            .map(|&v| v as f64)
            .sum::<f64>()
            / w as f64
    };
    assert!(
        row_mean(h / 5) > row_mean(h - 10),
        "{} vs {}",
        row_mean(h / 5),
        row_mean(h - 10)
    );
}
