//! How much the segmentation working size costs in quality: agreement of each size (upscaled
//! to 1024×512) with the reference ids of the Cityscapes fixture (docs/performance.md).
//! Run from the repository root: `cargo run --release -p gcnloc-segment --example size_agreement`.

use gcnloc_segment::{render, Segmenter, WorkSize};
fn main() {
    let d = "tests/fixtures/cityscapes/frankfurt_000000_000294_";
    let img = image::open(format!("{d}leftImg8bit.png"))
        .unwrap()
        .to_rgb8();
    let reference = image::open(format!("{d}espnet_ids_512x1024.png"))
        .unwrap()
        .to_luma8()
        .into_raw();
    let (w, h) = img.dimensions();
    for s in [
        "128x64", "256x128", "384x192", "512x256", "768x384", "1024x512",
    ] {
        let size = WorkSize::parse(s).unwrap();
        let mut seg = Segmenter::load(None, size).unwrap();
        let ids = seg.class_ids(img.as_raw(), w, h).unwrap().to_vec();
        let mut up = vec![0u8; 1024 * 512];
        render(&ids, size, 1024, 512, None, Some(&mut up));
        let agree =
            up.iter().zip(&reference).filter(|(a, b)| a == b).count() as f64 / up.len() as f64;
        println!("{s}: {:.2}% of the 1024x512 reference ids", agree * 100.0);
    }
}
