//! One Oxford RobotCar session: `stereo/centre/<stamp>.png` (raw Bayer GBRG, 1280×960),
//! `stereo.timestamps` (`<stamp µs> <chunk>` per line) and `gps/ins.csv` (INS rows in
//! µs, position interpolated at each image stamp). Images are demosaiced and cropped to
//! 1080×800 as in the paper. Optionally the authors' class list (`<stamp>.png <class id>`
//! per line) selects the frames and gives their place classes.

use super::{
    check_folder, odometry_from_positions, renumber, Crop, DatasetError, FrameReader, FrameRecord,
    ImageError, PendingImage, Skipped,
};
use crate::geo::LatLon;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// An image stamp further than this from both of its INS neighbours has no usable
/// position (the INS runs at 50 Hz; a longer gap is a dropout).
const MAX_INS_GAP_US: u64 = 1_000_000;

pub struct RobotCar {
    folder: PathBuf,
    class_list: Option<PathBuf>,
    frames: Vec<FrameRecord>,
    skipped: Vec<Skipped>,
}

/// The INS track: strictly increasing stamps (µs) with positions.
#[derive(Debug, Clone, PartialEq)]
pub struct InsTrack {
    stamps_us: Vec<u64>,
    positions: Vec<LatLon>,
    /// A last row cut short (the file ends mid-line), left out: its line number.
    pub truncated_line: Option<usize>,
}

/// Why the INS track gives no position at a stamp.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NoPosition {
    Outside { first_us: u64, last_us: u64 },
    Gap { before_us: u64, after_us: u64 },
}

impl std::fmt::Display for NoPosition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NoPosition::Outside { first_us, last_us } => {
                write!(
                    f,
                    "no INS coverage (ins.csv covers {first_us}..{last_us} µs)"
                )
            }
            NoPosition::Gap {
                before_us,
                after_us,
            } => write!(
                f,
                "INS gap of {:.1} s ({before_us}..{after_us} µs)",
                (after_us - before_us) as f64 * 1e-6
            ),
        }
    }
}

impl InsTrack {
    pub fn len(&self) -> usize {
        self.stamps_us.len()
    }

    pub fn is_empty(&self) -> bool {
        self.stamps_us.is_empty()
    }

    /// The position at `stamp_us`, linearly interpolated between the INS rows around it.
    pub fn at(&self, stamp_us: u64) -> Result<LatLon, NoPosition> {
        let (first, last) = match (self.stamps_us.first(), self.stamps_us.last()) {
            (Some(f), Some(l)) => (*f, *l),
            _ => {
                return Err(NoPosition::Outside {
                    first_us: 0,
                    last_us: 0,
                })
            }
        };
        if stamp_us < first || stamp_us > last {
            return Err(NoPosition::Outside {
                first_us: first,
                last_us: last,
            });
        }
        let i = self.stamps_us.partition_point(|&s| s <= stamp_us);
        if self.stamps_us[i - 1] == stamp_us {
            return Ok(self.positions[i - 1]);
        }
        let (t0, t1) = (self.stamps_us[i - 1], self.stamps_us[i]);
        if t1 - t0 > MAX_INS_GAP_US {
            return Err(NoPosition::Gap {
                before_us: t0,
                after_us: t1,
            });
        }
        let w = (stamp_us - t0) as f64 / (t1 - t0) as f64;
        let (a, b) = (self.positions[i - 1], self.positions[i]);
        Ok(LatLon::new(
            a.latitude + w * (b.latitude - a.latitude),
            a.longitude + w * (b.longitude - a.longitude),
        ))
    }
}

/// Parses `ins.csv`: a header naming at least `timestamp`, `latitude` and `longitude`, then
/// one row per INS solution with strictly increasing timestamps.
pub fn parse_ins(path: &Path, text: &str) -> Result<InsTrack, DatasetError> {
    let malformed = |line: usize, reason: String| DatasetError::Malformed {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = match lines.next() {
        Some((_, h)) => h.split(',').map(str::trim).collect(),
        None => return Err(malformed(1, "empty file, expected a header line".into())),
    };
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| malformed(1, format!("no {name:?} column in the header {header:?}")))
    };
    let (t_col, lat_col, lon_col) = (
        column("timestamp")?,
        column("latitude")?,
        column("longitude")?,
    );
    let needed = t_col.max(lat_col).max(lon_col) + 1;
    let ends_mid_line = !text.is_empty() && !text.ends_with('\n');
    let n_lines = text.lines().count();
    let mut track = InsTrack {
        stamps_us: Vec::new(),
        positions: Vec::new(),
        truncated_line: None,
    };
    for (i, line) in lines {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < header.len() && ends_mid_line && line_no == n_lines {
            track.truncated_line = Some(line_no);
            break;
        }
        if fields.len() < needed {
            return Err(malformed(
                line_no,
                format!("{} fields, the header has {}", fields.len(), header.len()),
            ));
        }
        let stamp: u64 = fields[t_col].parse().map_err(|_| {
            malformed(
                line_no,
                format!("timestamp {:?} is not an integer (µs)", fields[t_col]),
            )
        })?;
        let number = |col: usize, what: &str| {
            fields[col].parse::<f64>().map_err(|_| {
                malformed(line_no, format!("{what} {:?} is not a number", fields[col]))
            })
        };
        let p = LatLon::new(number(lat_col, "latitude")?, number(lon_col, "longitude")?);
        if !p.is_valid() {
            return Err(malformed(
                line_no,
                format!("{},{} is not a WGS84 position", p.latitude, p.longitude),
            ));
        }
        if let Some(&prev) = track.stamps_us.last() {
            if stamp <= prev {
                return Err(malformed(
                    line_no,
                    format!("timestamp {stamp} is not after the previous row's {prev}"),
                ));
            }
        }
        track.stamps_us.push(stamp);
        track.positions.push(p);
    }
    if track.is_empty() {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            reason: "no INS rows after the header".into(),
        });
    }
    Ok(track)
}

/// Parses `stereo.timestamps`: `<stamp µs> [<chunk>]` per line, strictly increasing.
pub fn parse_stereo_timestamps(path: &Path, text: &str) -> Result<Vec<u64>, DatasetError> {
    let mut out: Vec<u64> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let malformed = |reason: String| DatasetError::Malformed {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let Some(first) = line.split_whitespace().next() else {
            continue;
        };
        let stamp: u64 = first
            .parse()
            .map_err(|_| malformed(format!("{first:?} is not a timestamp (integer µs)")))?;
        if let Some(&prev) = out.last() {
            if stamp <= prev {
                return Err(malformed(format!(
                    "timestamp {stamp} is not after the previous line's {prev}"
                )));
            }
        }
        out.push(stamp);
    }
    Ok(out)
}

/// Parses the authors' class list: `<stamp>.png <class id>` per line (the name may carry a
/// folder). Returns class ids by image stamp.
pub fn parse_class_list(path: &Path, text: &str) -> Result<HashMap<u64, u32>, DatasetError> {
    let mut out = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let malformed = |reason: String| DatasetError::Malformed {
            path: path.to_path_buf(),
            line: i + 1,
            reason,
        };
        let fields: Vec<&str> = line.split_whitespace().collect();
        match fields[..] {
            [] => continue,
            [name, class] => {
                let stamp = Path::new(name)
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .and_then(|s| s.parse::<u64>().ok())
                    .filter(|_| name.ends_with(".png"))
                    .ok_or_else(|| malformed(format!("{name:?} is not <stamp>.png")))?;
                let class: u32 = class
                    .parse()
                    .map_err(|_| malformed(format!("class id {class:?} is not a whole number")))?;
                if out.insert(stamp, class).is_some() {
                    return Err(malformed(format!("{name} is listed twice")));
                }
            }
            _ => {
                return Err(malformed(format!(
                    "expected `<stamp>.png <class id>`, found {} fields",
                    fields.len()
                )))
            }
        }
    }
    Ok(out)
}

fn read_text(path: &Path, what: &str) -> Result<String, DatasetError> {
    if !path.is_file() {
        return Err(DatasetError::Invalid {
            path: path.to_path_buf(),
            reason: format!("missing: a RobotCar session needs {what}"),
        });
    }
    std::fs::read_to_string(path).map_err(DatasetError::read(path))
}

impl RobotCar {
    /// Whether `folder` has the RobotCar layout.
    pub fn looks_like(folder: &Path) -> bool {
        folder.join("stereo.timestamps").is_file() || folder.join("stereo/centre").is_dir()
    }

    /// Lists a session folder; `class_list` (relative to the working directory or to the
    /// session folder) selects the frames and their classes.
    pub fn open(folder: &Path, class_list: Option<&Path>) -> Result<Self, DatasetError> {
        check_folder(folder)?;
        let ts_path = folder.join("stereo.timestamps");
        let stamps = parse_stereo_timestamps(&ts_path, &read_text(&ts_path, "stereo.timestamps")?)?;
        let ins_path = folder.join("gps").join("ins.csv");
        let ins = parse_ins(&ins_path, &read_text(&ins_path, "gps/ins.csv")?)?;
        let mut skipped = Vec::new();
        if let Some(line) = ins.truncated_line {
            skipped.push(Skipped {
                what: format!("{} line {line}", ins_path.display()),
                reason: "row cut short (the file ends mid-line); left out".into(),
            });
        }
        let class_list = class_list.map(|p| {
            if p.exists() || p.is_absolute() {
                p.to_path_buf()
            } else {
                folder.join(p)
            }
        });
        let mut classes = match &class_list {
            Some(p) => Some(parse_class_list(p, &read_text(p, "the class list")?)?),
            None => None,
        };
        let centre = folder.join("stereo").join("centre");
        let mut frames = Vec::new();
        for &stamp in &stamps {
            let path = centre.join(format!("{stamp}.png"));
            let mut skip = |reason: String| {
                skipped.push(Skipped {
                    what: path.display().to_string(),
                    reason,
                })
            };
            let listed_class = match classes.as_mut() {
                Some(c) => match c.remove(&stamp) {
                    Some(class) => Some(class),
                    None => continue, // not one of the listed frames: not part of this dataset
                },
                None => None,
            };
            if !path.is_file() {
                skip("named in stereo.timestamps but not on disk".into());
                continue;
            }
            match ins.at(stamp) {
                Ok(position) => frames.push(FrameRecord {
                    stamp_ns: Some(stamp * 1000),
                    position: Some(position),
                    listed_class,
                    ..FrameRecord::at(0, path)
                }),
                Err(why) => skip(why.to_string()),
            }
        }
        if let (Some(left), Some(list)) = (classes, &class_list) {
            let mut left: Vec<u64> = left.into_keys().collect();
            left.sort();
            skipped.extend(left.into_iter().map(|stamp| Skipped {
                what: format!("{stamp}.png in {}", list.display()),
                reason: "listed but not in stereo.timestamps".into(),
            }));
        }
        super::screen(&mut frames, &mut skipped);
        if frames.is_empty() {
            return Err(DatasetError::Invalid {
                path: folder.to_path_buf(),
                reason: format!(
                    "no usable frames ({} in stereo.timestamps, {} skipped{})",
                    stamps.len(),
                    skipped.len(),
                    skipped
                        .first()
                        .map(|s| format!(", first: {}: {}", s.what, s.reason))
                        .unwrap_or_default()
                ),
            });
        }
        renumber(&mut frames);
        odometry_from_positions(&mut frames);
        Ok(Self {
            folder: folder.to_path_buf(),
            class_list,
            frames,
            skipped,
        })
    }
}

impl FrameReader for RobotCar {
    fn describe(&self) -> String {
        match &self.class_list {
            Some(l) => format!("robotcar:{},{}", self.folder.display(), l.display()),
            None => format!("robotcar:{}", self.folder.display()),
        }
    }
    fn frames(&self) -> &[FrameRecord] {
        &self.frames
    }
    fn skipped(&self) -> &[Skipped] {
        &self.skipped
    }
    fn image(&self, record: &FrameRecord) -> Result<PendingImage, ImageError> {
        PendingImage::open_bayer_gbrg(&record.path, Crop::ROBOTCAR)
    }
    /// `stereo/left/<stamp>.png` and `stereo/right/<stamp>.png` (the wide pair), demosaiced
    /// and cropped like the centre image. They are raw camera images, not rectified.
    fn stereo_images(
        &self,
        record: &FrameRecord,
    ) -> Option<Result<(PendingImage, PendingImage), ImageError>> {
        let name = record.path.file_name()?;
        let stereo = self.folder.join("stereo");
        let open = |side: &str| {
            PendingImage::open_bayer_gbrg(&stereo.join(side).join(name), Crop::ROBOTCAR)
        };
        Some(open("left").and_then(|l| Ok((l, open("right")?))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down,utm_zone,velocity_north,velocity_east,velocity_down,roll,pitch,yaw";

    fn row(stamp: u64, lat: f64, lon: f64) -> String {
        format!("{stamp},INS_SOLUTION_GOOD,{lat},{lon},100,0,0,0,30U,0,0,0,0,0,0")
    }

    #[test]
    fn positions_are_interpolated_between_rows() {
        let text = format!(
            "{HEADER}\n{}\n{}\n{}\n",
            row(1_000_000, 51.75, -1.26),
            row(1_020_000, 51.7502, -1.2604),
            row(3_500_000, 51.76, -1.27)
        );
        let ins = parse_ins(Path::new("ins.csv"), &text).unwrap();
        assert_eq!(ins.len(), 3);
        let p = ins.at(1_005_000).unwrap();
        assert!((p.latitude - 51.75005).abs() < 1e-9 && (p.longitude + 1.2601).abs() < 1e-9);
        assert_eq!(ins.at(1_020_000).unwrap(), LatLon::new(51.7502, -1.2604));
        assert!(matches!(ins.at(999_999), Err(NoPosition::Outside { .. })));
        assert!(matches!(ins.at(3_500_001), Err(NoPosition::Outside { .. })));
        // 2.48 s between rows 2 and 3: a dropout, no position.
        assert!(matches!(ins.at(2_000_000), Err(NoPosition::Gap { .. })));
    }

    #[test]
    fn bad_ins_files_are_clear_errors() {
        let p = Path::new("gps/ins.csv");
        let cases = [
            (String::new(), "line 1"),
            ("timestamp,latitude\n1,2\n".to_string(), "\"longitude\""),
            (
                format!("{HEADER}\n{}\n1000,INS,51.7\n", row(1, 51.7, -1.2)),
                "line 3",
            ),
            (
                format!("{HEADER}\n{}\n{}\n", row(5, 51.7, -1.2), row(5, 51.7, -1.2)),
                "not after",
            ),
            (
                format!("{HEADER}\n{}\n", row(5, 951.7, -1.2)),
                "not a WGS84",
            ),
            (
                format!("{HEADER}\nabc,x,51.7,-1.2,0,0,0,0,0,0,0,0,0,0,0\n"),
                "not an integer",
            ),
            (format!("{HEADER}\n"), "no INS rows"),
        ];
        for (text, want) in cases {
            let e = parse_ins(p, &text).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("ins.csv"), "{text:?}: {e}");
        }
        // A file cut mid-row keeps the rows before it and says which line was left out.
        let cut = format!(
            "{HEADER}\n{}\n{}\n1000300,INS_SOL",
            row(1_000_100, 51.7, -1.2),
            row(1_000_200, 51.7, -1.2)
        );
        let ins = parse_ins(p, &cut).unwrap();
        assert_eq!((ins.len(), ins.truncated_line), (2, Some(4)));
    }

    #[test]
    fn stereo_timestamps_and_class_lists_parse_and_name_bad_lines() {
        let p = Path::new("stereo.timestamps");
        assert_eq!(
            parse_stereo_timestamps(p, "10 1\n20 1\n\n30 2\n").unwrap(),
            [10, 20, 30]
        );
        let e = parse_stereo_timestamps(p, "10 1\n9 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("not after"), "{e}");
        let e = parse_stereo_timestamps(p, "10 1\nten 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");

        let l = Path::new("classes.txt");
        let c =
            parse_class_list(l, "1418381798076682.png 0\nsub/1418381798139156.png 12\n").unwrap();
        assert_eq!(c[&1418381798076682], 0);
        assert_eq!(c[&1418381798139156], 12);
        for (text, want) in [
            ("1.png 0\n2.png\n", "line 2"),
            ("1.png 0\n\n1.png 3\n", "line 3"),
            ("1.jpg 0\n", "line 1"),
            ("1.png -4\n", "class id"),
            ("abc.png 1\n", "<stamp>.png"),
        ] {
            let e = parse_class_list(l, text).unwrap_err().to_string();
            assert!(
                e.contains(want) && e.contains("classes.txt"),
                "{text:?}: {e}"
            );
        }
    }
}
