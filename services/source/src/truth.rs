//! The ground truth of a camera's frames (`--truth`): what is known of frame n of a camera,
//! stream or video — its position, travelled distance and place class under the map's
//! classes — from a table of positions by frame number (`positions.csv`, see
//! [`gcnloc_shared::dataset::FrameTable`]) or from a dataset whose frame n it is (a video
//! made from a dataset's frames: `nordland:winter` gives video frame n the n-th frame's
//! truth).

use gcnloc_shared::dataset::{FrameRecord, FrameTable};
use gcnloc_shared::geo::LatLon;
use gcnloc_shared::messages::NO_CLASS;
use gcnloc_shared::traversal::{GroundTruthArgs, Traversal, TraversalError};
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
