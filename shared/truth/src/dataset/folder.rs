//! A plain folder of images (a user's own robot), in file-name order, with an optional CSV
//! of positions: `name,latitude,longitude` per line (a header line is allowed).

use super::{
    list_dir, odometry_from_positions, renumber, DatasetError, FrameReader, FrameRecord, Skipped,
};
use crate::geo::LatLon;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub struct ImageFolder {
    folder: PathBuf,
    poses: Option<PathBuf>,
    frames: Vec<FrameRecord>,
    skipped: Vec<Skipped>,
}

fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

impl ImageFolder {
    /// Lists `folder`; with `poses` (a path, relative to the working directory or to the
    /// folder), every frame gets its position and the travelled distance.
    pub fn open(folder: &Path, poses: Option<&Path>) -> Result<Self, DatasetError> {
        let mut paths: Vec<PathBuf> = list_dir(folder)?
            .into_iter()
            .filter(|p| is_image(p))
            .collect();
        if paths.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "images (.png, .jpg, .jpeg)",
            });
        }
        paths.sort();
        let mut frames: Vec<FrameRecord> = paths
            .into_iter()
            .enumerate()
            .map(|(i, p)| FrameRecord::at(i, p))
            .collect();
        let mut skipped = Vec::new();
        let poses = poses.map(|p| {
            if p.exists() || p.is_absolute() {
                p.to_path_buf()
            } else {
                folder.join(p)
            }
        });
        if let Some(csv) = &poses {
            let text = std::fs::read_to_string(csv).map_err(DatasetError::read(csv))?;
            let mut by_name = parse_poses(csv, &text)?;
            frames.retain_mut(|f| {
                let name = f.path.file_name().and_then(|n| n.to_str()).unwrap_or("");
                match by_name.remove(name) {
                    Some(p) => {
                        f.position = Some(p);
                        true
                    }
                    None => {
                        skipped.push(Skipped {
                            what: f.path.display().to_string(),
                            reason: format!("no position in {}", csv.display()),
                        });
                        false
                    }
                }
            });
            let mut missing: Vec<String> = by_name.into_keys().collect();
            missing.sort();
            skipped.extend(missing.into_iter().map(|name| Skipped {
                reason: format!("named in {} but not in the folder", csv.display()),
                what: folder.join(name).display().to_string(),
            }));
            renumber(&mut frames);
            odometry_from_positions(&mut frames);
        }
        super::screen(&mut frames, &mut skipped);
        if frames.is_empty() {
            return Err(DatasetError::Empty {
                path: folder.to_path_buf(),
                what: "readable images",
            });
        }
        Ok(Self {
            folder: folder.to_path_buf(),
            poses,
            frames,
            skipped,
        })
    }
}

/// Parses `name,latitude,longitude` lines into positions by name (a file name, or for a
/// [`super::FrameTable`] a frame number).
pub(crate) fn parse_poses(
    path: &Path,
    text: &str,
) -> Result<HashMap<String, LatLon>, DatasetError> {
    let mut out = HashMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        let bad = |reason: String| DatasetError::Malformed {
            path: path.to_path_buf(),
            line: n + 1,
            reason,
        };
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if n == 0
            && fields
                .get(1)
                .is_some_and(|f| f.eq_ignore_ascii_case("latitude"))
        {
            continue;
        }
        let [name, lat, lon] = fields[..] else {
            return Err(bad(format!(
                "expected name,latitude,longitude, found {} fields",
                fields.len()
            )));
        };
        let number = |what: &str, v: &str| {
            v.parse::<f64>()
                .map_err(|_| bad(format!("{what} {v:?} is not a number")))
        };
        let p = LatLon::new(number("latitude", lat)?, number("longitude", lon)?);
        if !p.is_valid() {
            return Err(bad(format!("{lat},{lon} is not a WGS84 position")));
        }
        if out.insert(name.to_string(), p).is_some() {
            return Err(bad(format!("{name} appears twice")));
        }
    }
    Ok(out)
}

impl FrameReader for ImageFolder {
    fn describe(&self) -> String {
        match &self.poses {
            Some(p) => format!("folder:{},{}", self.folder.display(), p.display()),
            None => format!("folder:{}", self.folder.display()),
        }
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }
}

#[cfg(test)]
mod tests {
    use super::super::open;
    use super::super::tests::{temp_dir, write_png};

    #[test]
    fn poses_give_positions_and_odometry_and_gaps_are_skipped() {
        let d = temp_dir("poses");
        for name in ["a.png", "b.png", "c.jpg", "d.png"] {
            write_png(&d.join(name), 2, 2, |_, _| [9, 9, 9]);
        }
        std::fs::write(
            d.join("poses.csv"),
            "name,latitude,longitude\na.png,51.75,-1.26\nb.png,51.751,-1.26\n\
             c.jpg,51.751,-1.259\nz.png,51.0,-1.0\n",
        )
        .unwrap();
        let ds = open(&format!("folder:{},poses.csv", d.display())).unwrap();
        let names: Vec<_> = ds
            .frames()
            .iter()
            .map(|f| f.path.file_name().unwrap().to_str().unwrap().to_string())
            .collect();
        assert_eq!(names, ["a.png", "b.png", "c.jpg"]);
        let odo: Vec<f64> = ds.frames().iter().map(|f| f.odometry_m).collect();
        assert!(
            (odo[1] - 111.26).abs() < 0.01 && (odo[2] - 180.32).abs() < 0.01,
            "{odo:?}"
        );
        assert_eq!(ds.frames()[2].index, 2);
        let skipped: Vec<_> = ds.skipped().iter().map(|s| s.what.clone()).collect();
        assert_eq!(skipped.len(), 2);
        assert!(skipped[0].ends_with("d.png") && skipped[1].ends_with("z.png"));
        assert!(matches!(
            ds.stepping(2.0),
            super::super::Stepping::Distance { .. }
        ));
    }

    #[test]
    fn malformed_pose_lines_are_reported_with_their_line() {
        let d = temp_dir("badposes");
        write_png(&d.join("a.png"), 2, 2, |_, _| [9, 9, 9]);
        for (text, want) in [
            ("a.png,51.75\n", "line 1"),
            ("a.png,51.75,-1.2\na.png,51.75,-1.2\n", "twice"),
            ("a.png,51.75,-1.2\nb.png,north,-1.2\n", "line 2"),
            ("a.png,151.75,-1.2\n", "not a WGS84"),
        ] {
            std::fs::write(d.join("p.csv"), text).unwrap();
            let e = open(&format!("folder:{},p.csv", d.display()))
                .err()
                .unwrap();
            assert!(e.to_string().contains(want), "{text:?}: {e}");
            assert!(e.to_string().contains("p.csv"), "{e}");
        }
    }
}
