//! Datasets replayed by the source and read by the offline commands.
//!
//! A dataset is chosen by a spec string, `<kind>:<path>[,<option>]…`:
//!
//! | spec | layout |
//! | --- | --- |
//! | `nordland:<season folder>[,spacing_m=<m>]` | `images-NNNNN.png`, aligned across seasons by file number; odometry = file number × spacing (default 20 m) |
//! | `robotcar:<session folder>[,<class list>]` | Oxford RobotCar: `stereo/centre/<stamp>.png` (raw Bayer GBRG), `stereo.timestamps`, `gps/ins.csv`; optionally the authors' `<stamp>.png <class id>` list |
//! | `folder:<folder>[,<poses.csv>]` | any images in name order; optional CSV `name,latitude,longitude` |
//! | `video:<file>[,track=<gpx\|nmea\|csv>][,every=<m>][,step=<n>][,start=<ISO time>]` | a video's frames, sampled by distance along a GPS track or every n-th ([`VideoDataset`]) |
//! | `rosbag2:<bag folder\|.mcap\|.db3>[,image=<topic>][,gps=<topic>\|odom=<topic>]` | a ROS 2 bag's images (`sensor_msgs/msg/Image` or `CompressedImage`), placed on its `NavSatFix` or `Odometry` topic ([`Rosbag2Dataset`]) |
//! | `<path>` | a folder whose layout is detected (RobotCar, Nordland, else plain folder) |
//!
//! Every reader gives the same thing: the usable frames in order, each with the path it came
//! from and what is known of it (stamp, position, odometry, listed class), and the frames
//! it had to skip, each with the reason.
//!
//! ```
//! let e = gcnloc_truth::dataset::open("nordland:/no/such/season").err().unwrap();
//! assert!(e.to_string().contains("/no/such/season"));
//! ```

mod bayer;
mod extracted;
mod folder;
mod image;
mod nordland;
mod robotcar;
pub mod rosbag2;
mod table;
mod video;

pub use self::bayer::{demosaic, demosaic_gbrg, Bayer};
pub use self::image::{decode_all, read_rgb, Crop, ImageError, PendingImage};
pub use folder::ImageFolder;
pub use nordland::{nordland_number, Nordland, NORDLAND_SPACING_M};
pub use robotcar::{parse_class_list, parse_ins, parse_stereo_timestamps, InsTrack, RobotCar};
pub use rosbag2::Rosbag2Dataset;
pub use table::FrameTable;
pub use video::{
    install_decoder, write_frame, DecodedFrame, SubprocessDecoder, VideoDataset, VideoDecoder,
    VideoOptions, DEFAULT_EVERY_M,
};

use crate::geo::{distance_m, LatLon};
use std::path::{Path, PathBuf};

/// One usable frame of a dataset, before its image is read.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRecord {
    /// Position among the dataset's usable frames (0-based, no gaps).
    pub index: u64,
    /// Position along the route in frames, comparable between traversals of the same route
    /// (Nordland: file number ÷ the folder's file-number step; others: `index`). Runs of
    /// frames (place classes without GPS) are cut on it.
    pub route_index: u64,
    pub path: PathBuf,
    /// When the dataset recorded the frame, ns since the Unix epoch, when known.
    pub stamp_ns: Option<u64>,
    /// WGS84 position, when known.
    pub position: Option<LatLon>,
    /// Distance along the route, metres (from the first frame, or for Nordland from the
    /// start of the footage); NaN when unknown.
    pub odometry_m: f64,
    /// The place class a class-list file gives the frame (the authors' ids, not yet dense).
    pub listed_class: Option<u32>,
}

impl FrameRecord {
    /// A frame known only by its path.
    pub fn at(index: usize, path: PathBuf) -> Self {
        Self {
            index: index as u64,
            route_index: index as u64,
            path,
            stamp_ns: None,
            position: None,
            odometry_m: f64::NAN,
            listed_class: None,
        }
    }
}

/// A frame a reader could not use, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// The file, or the index entry, that names the frame.
    pub what: String,
    pub reason: String,
}

/// How a view sequence steps from one frame to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stepping {
    /// The next frame is the first one more than this many metres further along.
    Distance { spacing_m: f64 },
    /// The next frame in the dataset's order (Nordland: frames are already ~10 s apart).
    Consecutive,
}

/// A dataset that can be listed: its frames in order.
pub trait FrameReader: Send + Sync {
    /// The spec that reopens it, e.g. `nordland:data/nordland/summer`.
    fn describe(&self) -> String;
    fn frames(&self) -> &[FrameRecord];
    /// Frames named by the dataset but left out, with the reasons.
    fn skipped(&self) -> &[Skipped];
    /// Opens the image of one of [`Self::frames`], ready to decode as RGB8.
    fn image(&self, record: &FrameRecord) -> Result<PendingImage, ImageError> {
        PendingImage::open(&record.path)
    }
    /// The (left, right) images of a stereo camera taken with `record`, when the dataset has
    /// them (RobotCar); `None` otherwise.
    fn stereo_images(
        &self,
        _record: &FrameRecord,
    ) -> Option<Result<(PendingImage, PendingImage), ImageError>> {
        None
    }
    /// How view sequences step through this dataset by default.
    fn stepping(&self, spacing_m: f64) -> Stepping {
        if self.frames().iter().all(|f| f.odometry_m.is_finite()) {
            Stepping::Distance { spacing_m }
        } else {
            Stepping::Consecutive
        }
    }
}

/// A dataset spec that could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset folder {0} does not exist")]
    NotFound(PathBuf),
    #[error("dataset path {0} is not a folder")]
    NotAFolder(PathBuf),
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("dataset folder {path} holds no {what}")]
    Empty { path: PathBuf, what: &'static str },
    #[error(
        "unknown dataset kind {kind:?} in spec {spec:?} (use nordland:, robotcar:, folder:, video: or rosbag2:)"
    )]
    UnknownKind { kind: String, spec: String },
    #[error("dataset spec {spec:?}: {reason}")]
    BadOption { spec: String, reason: String },
    #[error("{path}, line {line}: {reason}")]
    Malformed {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

impl DatasetError {
    pub(crate) fn read(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| DatasetError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// A field of the CSV tables gcnloc writes (`gcnloc dataset folds`, `gcnloc eval
/// --answers`): quoted where it holds a comma, a quote or a line break.
pub fn csv_field(s: &str) -> String {
    match s.contains([',', '"', '\n', '\r']) {
        true => format!("\"{}\"", s.replace('"', "\"\"")),
        false => s.to_string(),
    }
}

/// Opens the image file of one frame of the dataset `spec` as that dataset's reader does
/// ([`FrameReader::image`]: a RobotCar frame is a Bayer mosaic, demosaiced and cropped),
/// without opening the dataset itself — a map bundle names its frames by path, and its
/// dataset spec may be relative to wherever the bundle was built.
pub fn open_frame(spec: &str, path: &Path) -> Result<PendingImage, ImageError> {
    match spec.split_once(':') {
        Some(("robotcar", _)) => PendingImage::open_bayer_gbrg(path, Crop::ROBOTCAR),
        _ => PendingImage::open(path),
    }
}

/// Opens the dataset named by `spec` (see the module docs).
pub fn open(spec: &str) -> Result<Box<dyn FrameReader>, DatasetError> {
    let (kind, rest) = match spec.split_once(':') {
        Some((kind, rest)) if !kind.contains('/') && !Path::new(spec).exists() => {
            (Some(kind), rest)
        }
        _ => (None, spec),
    };
    let mut parts = rest.split(',');
    let path = Path::new(parts.next().unwrap_or_default());
    let options: Vec<&str> = parts.filter(|o| !o.is_empty()).collect();
    let bad = |reason: String| DatasetError::BadOption {
        spec: spec.to_string(),
        reason,
    };
    match kind {
        Some("nordland") => {
            let mut spacing_m = NORDLAND_SPACING_M;
            for o in options {
                match o.split_once('=') {
                    Some(("spacing_m", v)) => {
                        spacing_m = v
                            .parse()
                            .ok()
                            .filter(|s: &f64| s.is_finite() && *s > 0.0)
                            .ok_or_else(|| {
                                bad(format!("spacing_m must be a positive number, not {v:?}"))
                            })?;
                    }
                    _ => {
                        return Err(bad(format!(
                            "unknown Nordland option {o:?} (spacing_m=<metres>)"
                        )))
                    }
                }
            }
            Ok(Box::new(Nordland::open(path, spacing_m)?))
        }
        Some("robotcar") => {
            let list = single_option(&options).map_err(&bad)?;
            Ok(Box::new(RobotCar::open(path, list.map(Path::new))?))
        }
        Some("folder") => {
            let poses = single_option(&options).map_err(&bad)?;
            Ok(Box::new(ImageFolder::open(path, poses.map(Path::new))?))
        }
        Some("video") => Ok(Box::new(VideoDataset::open(spec, path, &options)?)),
        Some("rosbag2") => Ok(Box::new(Rosbag2Dataset::open(spec, path, &options)?)),
        Some(kind) => Err(DatasetError::UnknownKind {
            kind: kind.to_string(),
            spec: spec.to_string(),
        }),
        None => {
            if !options.is_empty() {
                return Err(bad(
                    "options need a kind (nordland:, robotcar:, folder:)".into()
                ));
            }
            if RobotCar::looks_like(path) {
                return Ok(Box::new(RobotCar::open(path, None)?));
            }
            match Nordland::open(path, NORDLAND_SPACING_M) {
                Ok(n) => Ok(Box::new(n)),
                Err(DatasetError::Empty { .. }) => Ok(Box::new(ImageFolder::open(path, None)?)),
                Err(e) => Err(e),
            }
        }
    }
}

fn single_option<'a>(options: &[&'a str]) -> Result<Option<&'a str>, String> {
    match options {
        [] => Ok(None),
        [one] => Ok(Some(one)),
        more => Err(format!(
            "one extra file expected, found {}: {more:?}",
            more.len()
        )),
    }
}

/// The files of a folder (not sub-folders).
pub(crate) fn list_dir(path: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    check_folder(path)?;
    let mut out = Vec::new();
    for entry in std::fs::read_dir(path).map_err(DatasetError::read(path))? {
        let p = entry.map_err(DatasetError::read(path))?.path();
        if p.is_file() {
            out.push(p);
        }
    }
    Ok(out)
}

pub(crate) fn check_folder(path: &Path) -> Result<(), DatasetError> {
    if !path.exists() {
        return Err(DatasetError::NotFound(path.to_path_buf()));
    }
    if !path.is_dir() {
        return Err(DatasetError::NotAFolder(path.to_path_buf()));
    }
    Ok(())
}

/// Fills `odometry_m` from the positions: the distance travelled from the first frame, summed
/// frame to frame with [`distance_m`]. Frames without a position keep NaN.
pub(crate) fn odometry_from_positions(frames: &mut [FrameRecord]) {
    let mut travelled = 0.0;
    let mut last: Option<LatLon> = None;
    for f in frames {
        if let Some(p) = f.position {
            if let Some(prev) = last {
                travelled += distance_m(prev, p);
            }
            f.odometry_m = travelled;
            last = Some(p);
        }
    }
}

/// Numbers the usable frames 0.. in order.
/// Leaves out the frames whose file is not a whole image ([`image::check_image_file`]) or is
/// not the size of the first good frame, each with its reason in `skipped`, so that a reader
/// (`dataset info`, the source, build-map) never counts or publishes them. Returns the size.
pub(crate) fn screen(
    frames: &mut Vec<FrameRecord>,
    skipped: &mut Vec<Skipped>,
) -> Option<(u32, u32)> {
    let mut size: Option<(u32, u32)> = None;
    frames.retain(|f| {
        let why = match image::check_image_file(&f.path) {
            Err(reason) => reason,
            Ok(s) if size.is_none_or(|first| first == s) => {
                size = Some(s);
                return true;
            }
            Ok((w, h)) => {
                let (fw, fh) = size.unwrap_or_default();
                format!("{w}×{h} pixels, but the dataset's first frame is {fw}×{fh}")
            }
        };
        skipped.push(Skipped {
            what: f.path.display().to_string(),
            reason: why,
        });
        false
    });
    for (i, f) in frames.iter_mut().enumerate() {
        f.index = i as u64;
    }
    size
}

pub(crate) fn renumber(frames: &mut [FrameRecord]) {
    for (i, f) in frames.iter_mut().enumerate() {
        f.index = i as u64;
        f.route_index = i as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gcnloc-dataset-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    pub(crate) fn write_png(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) {
        let img = ::image::RgbImage::from_fn(w, h, |x, y| ::image::Rgb(f(x, y)));
        img.save(path).unwrap();
    }

    #[test]
    fn missing_and_empty_folders_name_the_path() {
        let e = open("nordland:/no/such/place").err().unwrap();
        assert!(e.to_string().contains("/no/such/place"), "{e}");
        let d = temp_dir("empty");
        let e = open(&format!("folder:{}", d.display())).err().unwrap();
        assert!(e.to_string().contains(d.to_str().unwrap()), "{e}");
        let e = open("robotcar2:/x").err().unwrap();
        assert!(e.to_string().contains("robotcar2"), "{e}");
    }

    #[test]
    fn bad_options_are_named() {
        let d = temp_dir("options");
        write_png(&d.join("images-00010.png"), 2, 2, |_, _| [0, 0, 0]);
        let e = open(&format!("nordland:{},spacing_m=-3", d.display()))
            .err()
            .unwrap();
        assert!(e.to_string().contains("spacing_m"), "{e}");
        let e = open(&format!("nordland:{},speed=3", d.display()))
            .err()
            .unwrap();
        assert!(e.to_string().contains("speed=3"), "{e}");
        let e = open(&format!("folder:{},a.csv,b.csv", d.display()))
            .err()
            .unwrap();
        assert!(e.to_string().contains("b.csv"), "{e}");
        let ds = open(&format!("nordland:{},spacing_m=7.5", d.display())).unwrap();
        assert_eq!(ds.frames()[0].odometry_m, 75.0);
    }

    #[test]
    fn decoding_gives_the_pixels_written_grey_files_too() {
        let d = temp_dir("decode");
        let p = d.join("a.png");
        write_png(&p, 5, 3, |x, y| [x as u8 * 10, y as u8 * 20, 7]);
        let (w, h, px) = read_rgb(&p).unwrap();
        assert_eq!((w, h), (5, 3));
        assert_eq!(&px[(5 + 2) * 3..(5 + 2) * 3 + 3], &[20, 20, 7]);
        let g = d.join("g.png");
        ::image::GrayImage::from_fn(2, 2, |x, _| ::image::Luma([x as u8 * 100]))
            .save(&g)
            .unwrap();
        let (_, _, px) = read_rgb(&g).unwrap();
        assert_eq!(px, [0, 0, 0, 100, 100, 100, 0, 0, 0, 100, 100, 100]);
        std::fs::write(d.join("bad.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = read_rgb(&d.join("bad.png")).unwrap_err();
        assert!(e.to_string().contains("bad.png"), "{e}");
    }

    #[test]
    fn odometry_sums_the_steps() {
        let mut frames: Vec<FrameRecord> = (0..3)
            .map(|i| FrameRecord::at(i, PathBuf::from(format!("{i}.png"))))
            .collect();
        frames[0].position = Some(LatLon::new(51.75, -1.26));
        frames[2].position = Some(LatLon::new(51.751, -1.26));
        odometry_from_positions(&mut frames);
        assert_eq!(frames[0].odometry_m, 0.0);
        assert!(frames[1].odometry_m.is_nan());
        assert!((frames[2].odometry_m - 111.26).abs() < 0.01);
    }
}
