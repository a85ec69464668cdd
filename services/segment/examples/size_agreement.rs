//! How much the segmentation working size costs in quality (docs/performance.md): agreement
//! of each size (upscaled to 1024×512) with the reference ids of the Cityscapes fixture; and,
//! on the bundled Nordland winter frames (64×32, what the maps and the live K = 3 pipeline
//! segment), agreement of each size's class ids at the frame's size with those of the default
//! 512×256. Run from the repository root:
//! `cargo run --release -p gcnloc-segment --example size_agreement`.

use gcnloc_segment::{render, Segmenter, WorkSize};

const SIZES: [&str; 6] = [
    "128x64", "256x128", "384x192", "512x256", "768x384", "1024x512",
];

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
    for s in SIZES {
        let size = WorkSize::parse(s).unwrap();
        let mut seg = Segmenter::load(None, size).unwrap();
        let ids = seg.class_ids(img.as_raw(), w, h).unwrap().to_vec();
        let mut up = vec![0u8; 1024 * 512];
        render(&ids, size, 1024, 512, None, Some(&mut up));
        let agree =
            up.iter().zip(&reference).filter(|(a, b)| a == b).count() as f64 / up.len() as f64;
        println!("{s}: {:.2}% of the 1024x512 reference ids", agree * 100.0);
    }
    let mut files: Vec<_> = std::fs::read_dir("data/nordland/winter")
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let frames: Vec<image::RgbImage> = files
        .iter()
        .step_by(5)
        .map(|p| image::open(p).unwrap().to_rgb8())
        .collect();
    let ids_at = |s: &str| -> Vec<Vec<u8>> {
        let size = WorkSize::parse(s).unwrap();
        let mut seg = Segmenter::load(None, size).unwrap();
        frames
            .iter()
            .map(|f| {
                let (w, h) = f.dimensions();
                let ids = seg.class_ids(f.as_raw(), w, h).unwrap().to_vec();
                let mut at = vec![0u8; (w * h) as usize];
                render(&ids, size, w, h, None, Some(&mut at));
                at
            })
            .collect()
    };
    let default = ids_at("512x256");
    for s in SIZES {
        let ids = ids_at(s);
        let (same, all) = ids
            .iter()
            .zip(&default)
            .fold((0, 0), |(same, all), (a, b)| {
                (
                    same + a.iter().zip(b).filter(|(x, y)| x == y).count(),
                    all + a.len(),
                )
            });
        println!(
            "{s}: {:.2}% of 512x256's ids on {} Nordland winter frames (64x32)",
            same as f64 / all as f64 * 100.0,
            frames.len()
        );
    }
}
