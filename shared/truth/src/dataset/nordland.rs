//! One season of the Nordland layout: `images-NNNNN.png`, the same file number in every
//! season being the same place.

use super::{list_dir, DatasetError, FrameReader, FrameRecord, Skipped, Stepping};
use std::path::{Path, PathBuf};

/// Metres of track per Nordland file number. The footage's file numbers count seconds (the
/// bundled frames, every 10th file, are ~10 s apart) and the train covers the 729 km line in
/// about 10 hours, ~20 m/s. An estimate: Nordland has no GPS; set `spacing_m=` to change it.
pub const NORDLAND_SPACING_M: f64 = 20.0;

pub struct Nordland {
    folder: PathBuf,
    frames: Vec<FrameRecord>,
    skipped: Vec<Skipped>,
}

/// The file number of a Nordland frame name (`images-00180.png` → 180).
pub fn nordland_number(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    name.strip_prefix("images-")?
        .strip_suffix(".png")?
        .parse()
        .ok()
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

impl Nordland {
    /// Lists a season folder. `spacing_m`: metres per file number (odometry).
    pub fn open(folder: &Path, spacing_m: f64) -> Result<Self, DatasetError> {
        let mut numbered: Vec<(u64, PathBuf)> = list_dir(folder)?
            .into_iter()
            .filter_map(|p| nordland_number(&p).map(|n| (n, p)))
            .collect();
        if numbered.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "Nordland frames (images-NNNNN.png)",
            });
        }
        numbered.sort();
        // Frames along the route: the file numbers divided by their common step, so that
        // a folder of every 10th file still counts one frame per image.
        let step = numbered.iter().fold(0, |g, (n, _)| gcd(g, *n)).max(1);
        let mut frames: Vec<FrameRecord> = numbered
            .into_iter()
            .enumerate()
            .map(|(i, (n, p))| FrameRecord {
                route_index: n / step,
                odometry_m: n as f64 * spacing_m,
                ..FrameRecord::at(i, p)
            })
            .collect();
        // Route indices stay the file numbers' (the same place in every season).
        let mut skipped = Vec::new();
        super::screen(&mut frames, &mut skipped);
        if frames.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "readable Nordland frames",
            });
        }
        Ok(Self {
            folder: folder.to_path_buf(),
            frames,
            skipped,
        })
    }
}

impl FrameReader for Nordland {
    fn describe(&self) -> String {
        format!("nordland:{}", self.folder.display())
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }
    /// W consecutive frames (docs/method.md §2): they are already far apart.
    fn stepping(&self, _spacing_m: f64) -> Stepping {
        Stepping::Consecutive
    }
}

#[cfg(test)]
mod tests {
    use super::super::open;
    use super::super::tests::{temp_dir, write_png};
    use super::*;

    #[test]
    fn frames_are_ordered_by_file_number_and_aligned_by_it() {
        let d = temp_dir("order");
        for n in [1000, 20, 300] {
            write_png(&d.join(format!("images-{n:05}.png")), 4, 2, |_, _| {
                [1, 2, 3]
            });
        }
        std::fs::write(d.join("notes.txt"), "not a frame").unwrap();
        let ds = open(&format!("nordland:{}", d.display())).unwrap();
        let numbers: Vec<u64> = ds
            .frames()
            .iter()
            .map(|f| nordland_number(&f.path).unwrap())
            .collect();
        assert_eq!(numbers, [20, 300, 1000]);
        assert_eq!(ds.frames()[2].index, 2);
        // The common step of 20, 300, 1000 is 20: route positions 1, 15, 50.
        let route: Vec<u64> = ds.frames().iter().map(|f| f.route_index).collect();
        assert_eq!(route, [1, 15, 50]);
        assert_eq!(ds.frames()[1].odometry_m, 300.0 * NORDLAND_SPACING_M);
        assert_eq!(ds.stepping(2.0), Stepping::Consecutive);
        // A bare path with the Nordland layout is detected as Nordland.
        assert!(open(d.to_str().unwrap())
            .unwrap()
            .describe()
            .starts_with("nordland:"));
    }
}
