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

type Error = Box<dyn std::error::Error>;

/// An image file as RGB, or an error naming it.
fn open_rgb(path: &std::path::Path) -> Result<image::RgbImage, Error> {
    Ok(image::open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .to_rgb8())
}

fn main() -> Result<(), Error> {
    let d = "tests/fixtures/cityscapes/frankfurt_000000_000294_";
    let img = open_rgb(format!("{d}leftImg8bit.png").as_ref())?;
    let ids_file = format!("{d}espnet_ids_512x1024.png");
    let reference = image::open(&ids_file)
        .map_err(|e| format!("{ids_file}: {e}"))?
        .to_luma8()
        .into_raw();
    let (w, h) = img.dimensions();
    for s in SIZES {
        let size = WorkSize::parse(s)?;
        let mut seg = Segmenter::load(None, size)?;
        let ids = seg.class_ids(img.as_raw(), w, h)?.to_vec();
        let mut up = vec![0u8; 1024 * 512];
        render(&ids, size, 1024, 512, None, Some(&mut up));
        let agree =
            up.iter().zip(&reference).filter(|(a, b)| a == b).count() as f64 / up.len() as f64;
        println!("{s}: {:.2}% of the 1024x512 reference ids", agree * 100.0);
    }
    let folder = "data/nordland/winter";
    let mut files = std::fs::read_dir(folder)
        .map_err(|e| format!("{folder}: {e} (run from the repository root)"))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<Vec<_>, _>>()?;
    files.sort();
    let frames = files
        .iter()
        .step_by(5)
        .map(|p| open_rgb(p))
        .collect::<Result<Vec<_>, _>>()?;
    let ids_at = |s: &str| -> Result<Vec<Vec<u8>>, Error> {
        let size = WorkSize::parse(s)?;
        let mut seg = Segmenter::load(None, size)?;
        frames
            .iter()
            .map(|f| {
                let (w, h) = f.dimensions();
                let ids = seg.class_ids(f.as_raw(), w, h)?.to_vec();
                let mut at = vec![0u8; (w * h) as usize];
                render(&ids, size, w, h, None, Some(&mut at));
                Ok(at)
            })
            .collect()
    };
    let default = ids_at("512x256")?;
    for s in SIZES {
        let ids = ids_at(s)?;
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
    Ok(())
}
