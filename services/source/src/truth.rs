//! The ground truth of a camera's frames: what is known of frame n of a camera, stream or
//! video — its position, travelled distance and place class under the map's classes.
//!
//! - By frame number (`--truth`): a table of positions (`positions.csv`, see
//!   [`gcnloc_truth::dataset::FrameTable`]) or a dataset whose frame n it is (a video made
//!   from a dataset's frames: `nordland:winter` gives video frame n the n-th frame's truth).
//! - By time (`--track`, [`TrackTruth`]): a GPS track (GPX, NMEA, CSV), each frame placed at
//!   its time — a file's own (its start, from `--track-start` or an MP4's creation time, plus
//!   the frame's time in it), a live camera's grab stamp — and its class the map's grid cell
//!   there; the travelled distance summed frame to frame.

use gcnloc_contract::messages::NO_CLASS;
use gcnloc_truth::dataset::{FrameRecord, FrameTable};
use gcnloc_truth::geo::{distance_m, LatLon};
use gcnloc_truth::places::{class_keys, ClassSettings, PlaceClasses, Scheme};
use gcnloc_truth::track::Track;
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal, TraversalError};
use std::collections::HashMap;
use std::path::Path;

/// What is known of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Known {
    pub position: Option<LatLon>,
    pub odometry_m: f64,
    /// The dense class id under the map's classes, or [`NO_CLASS`].
    pub class_id: u32,
}

impl Known {
    /// A frame with no ground truth.
    pub const NOTHING: Known = Known {
        position: None,
        odometry_m: f64::NAN,
        class_id: NO_CLASS,
    };
}

/// Frame number → what is known of it.
pub struct CameraTruth {
    spec: String,
    by_frame: HashMap<u64, Known>,
    classes: usize,
}

impl CameraTruth {
    /// Opens `spec` (a `.csv` table, else a dataset spec) and labels its frames with the
    /// classes of `map` (a dataset spec; without it the truth is its own map).
    pub fn open(
        spec: &str,
        map: Option<&str>,
        gt: &GroundTruthArgs,
    ) -> Result<Self, TraversalError> {
        let settings = gt.class_settings();
        let table = spec.to_ascii_lowercase().ends_with(".csv");
        let truth = if table {
            Traversal::new(Box::new(FrameTable::open(Path::new(spec))?), &settings)?
        } else {
            Traversal::open(spec, &settings)?
        };
        let classes = match map {
            Some(m) => Traversal::open(m, &settings)?.own_classes(gt.min_map_images),
            None => truth.own_classes(gt.min_map_images),
        };
        // A table names its frames; a dataset's frame n is its n-th usable frame.
        let number = |f: &FrameRecord| if table { f.route_index } else { f.index };
        let by_frame = truth
            .frames()
            .iter()
            .zip(&truth.keys)
            .map(|(f, key)| {
                let known = Known {
                    position: f.position,
                    odometry_m: f.odometry_m,
                    class_id: classes.id(key).unwrap_or(NO_CLASS),
                };
                (number(f), known)
            })
            .collect();
        Ok(Self {
            spec: truth.reader().describe(),
            by_frame,
            classes: classes.len(),
        })
    }

    /// What is known of frame `n` (nothing past the truth's frames).
    pub fn get(&self, n: u64) -> Known {
        self.by_frame.get(&n).copied().unwrap_or(Known::NOTHING)
    }

    /// "<spec> (N frames, C place classes)", for the source's first line.
    pub fn describe(&self) -> String {
        format!(
            "{} ({} frames, {} place classes)",
            self.spec,
            self.by_frame.len(),
            self.classes
        )
    }
}

/// Frames placed on a GPS track by their time (see the module docs).
pub struct TrackTruth {
    spec: String,
    track: Track,
    /// A file's start, ns since the epoch: its frames' times are this + their time in it.
    /// `None`: frames are placed by their grab stamps (a live camera).
    start_ns: Option<u64>,
    classes: Option<PlaceClasses>,
    settings: ClassSettings,
    last: Option<LatLon>,
    travelled_m: f64,
    /// The frame whose grid cell is asked of `class_keys`, made once (only its position changes).
    probe: FrameRecord,
    /// Frames outside the track's span (no position), counted for the end.
    pub outside: u64,
}

impl TrackTruth {
    /// The track `file`, its frames labelled with the grid classes of `map` (a dataset with
    /// positions; without it, frames get positions and no class).
    pub fn open(
        file: &Path,
        start_ns: Option<u64>,
        map: Option<&str>,
        gt: &GroundTruthArgs,
    ) -> Result<Self, String> {
        let track = Track::read(file).map_err(|e| e.to_string())?;
        let settings = ClassSettings {
            scheme: Some(Scheme::Grid),
            ..gt.class_settings()
        };
        let classes = match map {
            Some(m) => {
                let map = Traversal::open(m, &gt.class_settings()).map_err(|e| e.to_string())?;
                if map.scheme != Scheme::Grid {
                    return Err(format!(
                        "--track places frames by position, but the map {m} cuts places by {} \
                         (its frames have no positions): give --truth by frame number instead",
                        map.scheme.name()
                    ));
                }
                Some(map.own_classes(gt.min_map_images))
            }
            None => None,
        };
        Ok(Self {
            spec: file.display().to_string(),
            track,
            start_ns,
            classes,
            settings,
            last: None,
            travelled_m: 0.0,
            probe: FrameRecord::at(0, file.to_path_buf()),
            outside: 0,
        })
    }

    /// A file's start (its media time 0), when the truth aligns by it.
    pub fn start_ns(&self) -> Option<u64> {
        self.start_ns
    }

    /// What is known of a frame grabbed at `stamp_ns`, `media_ms` into its file.
    pub fn get(&mut self, stamp_ns: u64, media_ms: Option<f64>) -> Known {
        let t = match (self.start_ns, media_ms) {
            (Some(start), Some(ms)) => start + (ms * 1e6).round() as u64,
            _ => stamp_ns,
        };
        let Some(p) = self.track.at(t) else {
            self.outside += 1;
            return Known::NOTHING;
        };
        if let Some(prev) = self.last {
            self.travelled_m += distance_m(prev, p);
        }
        self.last = Some(p);
        self.probe.position = Some(p);
        let keys = class_keys(std::slice::from_ref(&self.probe), &self.settings);
        let class_id = match (&self.classes, keys) {
            (Some(c), Ok((_, keys))) => c.id(&keys[0]).unwrap_or(NO_CLASS),
            _ => NO_CLASS,
        };
        Known {
            position: Some(p),
            odometry_m: self.travelled_m,
            class_id,
        }
    }

    /// "<file> (N fixes over S s, from <time>)", for the source's first line.
    pub fn describe(&self) -> String {
        let (a, b) = self.track.span_ns();
        format!(
            "{} ({} fixes over {:.1} s{}; frames placed by {})",
            self.spec,
            self.track.fixes.len(),
            (b - a) as f64 / 1e9,
            self.classes
                .as_ref()
                .map_or(", no map: no classes".into(), |c| format!(
                    ", {} place classes",
                    c.len()
                )),
            match self.start_ns {
                Some(_) => "the file's start + their time in it",
                None => "their grab stamps",
            }
        )
    }

    /// Whether a file whose frames span `0..=duration_ms` overlaps the track at all.
    pub fn overlaps(&self, duration_ms: f64) -> bool {
        let (a, b) = self.track.span_ns();
        match self.start_ns {
            Some(s) => s <= b && s + (duration_ms.max(0.0) * 1e6) as u64 >= a,
            None => true,
        }
    }
}
