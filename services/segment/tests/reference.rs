//! ESPNet through OpenCV dnn against the reference outputs of models/PROVENANCE.md
//! (tests/fixtures/cityscapes, made by scripts/make-reference-fixtures.py).

#![allow(clippy::excessive_precision)] // the published statistics, digit for digit

use gcnloc_segment::{render, SegmentModel, Segmenter, WorkSize};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cityscapes")
        .join(format!("frankfurt_000000_000294_{name}"))
}

fn reference_ids() -> Vec<u8> {
    let img = image::open(fixture("espnet_ids_512x1024.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(img.dimensions(), (1024, 512));
    img.into_raw()
}

fn agreement(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

#[test]
fn the_exact_reference_tensor_gives_the_reference_ids() {
    // The reference tensor, rebuilt here from its 8-bit pixels with the model's
    // normalisation (bit for bit the kit's tensor: see the fixture script).
    let rgb = image::open(fixture("espnet_input_512x1024.png"))
        .unwrap()
        .to_rgb8();
    let (w, h) = (1024usize, 512usize);
    let mean = [72.3923111f32, 82.90893555, 73.15840149];
    let std = [45.3192215f32, 46.15289307, 44.91483307];
    let mut tensor = vec![0f32; 3 * w * h];
    for (i, p) in rgb.pixels().enumerate() {
        for (c, v) in [p[2], p[1], p[0]].into_iter().enumerate() {
            tensor[c * w * h + i] = ((v as f32 - mean[c]) / std[c]) / 255.0;
        }
    }
    let mut model = SegmentModel::load(None).unwrap();
    let ids = model
        .class_ids_of_tensor(&tensor, w as u32, h as u32)
        .unwrap();
    let a = agreement(&ids, &reference_ids());
    println!("exact tensor: {:.4}% of pixels agree", a * 100.0);
    assert!(a >= 0.999, "{a}");
}

#[test]
fn the_whole_path_from_the_png_agrees_with_the_reference() {
    let img = image::open(fixture("leftImg8bit.png")).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    assert_eq!((w, h), (2048, 1024));
    let mut seg = Segmenter::load(None, WorkSize::new(1024, 512).unwrap()).unwrap();
    let ids = seg.class_ids(img.as_raw(), w, h).unwrap().to_vec();
    let a = agreement(&ids, &reference_ids());
    println!("own resize: {:.4}% of pixels agree", a * 100.0);
    assert!(a >= 0.98, "{a}");
    // Rendered at the frame's size: only palette colours, and the ids behind them.
    let mut colour = vec![0u8; (w * h * 3) as usize];
    let mut full = vec![0u8; (w * h) as usize];
    render(
        &ids,
        seg.work_size(),
        w,
        h,
        Some(&mut colour),
        Some(&mut full),
    );
    for (px, id) in colour.chunks_exact(3).zip(&full) {
        assert_eq!(px, gcnloc_segment::PALETTE[*id as usize]);
    }
    // A street scene: road, building, vegetation, sky and cars are all there.
    for class in [0u8, 2, 8, 10, 13] {
        assert!(
            full.iter().filter(|&&c| c == class).count() > 1000,
            "class {class}"
        );
    }
}
