//! Place classes: which part of the route a frame belongs to (docs/method.md §1).
//!
//! A frame's [`ClassKey`] comes from one of three schemes: the cell of a latitude/longitude
//! grid (0.001° by default, the paper's RobotCar classes), a class-list file (the authors'
//! ids), or, for a dataset without GPS, the run of `run_length` consecutive frames it falls
//! in. The *map* traversal then turns keys into dense class ids 0..C−1, in the order the map
//! first reaches them (so ids follow the route), after dropping classes with fewer than
//! `min_map_images` map images. For a (map, query) pair, [`PlaceClasses::for_pair`] also
//! drops classes the query never visits; a query frame in a place the map does not have is
//! [`Label::QueryOnly`]: it is scored, and can only be an error.
//!
//! ```
//! use gcnloc_truth::places::{ClassKey, Label, PlaceClasses};
//! let run = |r| ClassKey::Run(r);
//! // Map: 6 frames in run 0, 2 in run 1, 5 in run 2. Query: runs 0, 1 and 9.
//! let map: Vec<_> = [0, 0, 0, 0, 0, 0, 1, 1, 2, 2, 2, 2, 2].map(run).to_vec();
//! let query = [0, 1, 9].map(run);
//! let classes = PlaceClasses::for_pair(&map, &query, 5);
//! assert_eq!(classes.len(), 1); // run 1 has too few map images, run 2 is map-only
//! assert_eq!(classes.label(&run(0)), Label::Class(0));
//! assert_eq!(classes.label(&run(1)), Label::TooFewMapImages);
//! assert_eq!(classes.label(&run(9)), Label::QueryOnly);
//! ```

use crate::dataset::FrameRecord;
use std::collections::{HashMap, HashSet};

/// The paper's grid cell, degrees of latitude and longitude.
pub const CELL_DEG: f64 = 0.001;
/// Frames per class for datasets without GPS.
pub const RUN_LENGTH: usize = 20;
/// Classes with fewer map images are dropped.
pub const MIN_MAP_IMAGES: usize = 5;

/// Where a frame's place comes from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum ClassKey {
    /// A grid cell: `floor(latitude / cell)`, `floor(longitude / cell)`.
    Cell { lat: i64, lon: i64 },
    /// A run of consecutive frames: `route_index / run_length`.
    Run(u64),
    /// A class id from a class-list file.
    Listed(u32),
}

impl std::fmt::Display for ClassKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClassKey::Cell { lat, lon } => write!(f, "cell({lat},{lon})"),
            ClassKey::Run(r) => write!(f, "run {r}"),
            ClassKey::Listed(c) => write!(f, "listed {c}"),
        }
    }
}

/// How keys are made for a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Scheme {
    /// The latitude/longitude grid (needs positions).
    Grid,
    /// Runs of consecutive frames.
    Runs,
    /// The class-list file's ids (needs a class list).
    Listed,
}

impl Scheme {
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Grid => "grid",
            Scheme::Runs => "runs",
            Scheme::Listed => "listed",
        }
    }

    /// The scheme a dataset supports best: its class list, else its GPS, else runs.
    pub fn for_frames(frames: &[FrameRecord]) -> Scheme {
        if !frames.is_empty() && frames.iter().all(|f| f.listed_class.is_some()) {
            Scheme::Listed
        } else if !frames.is_empty() && frames.iter().all(|f| f.position.is_some()) {
            Scheme::Grid
        } else {
            Scheme::Runs
        }
    }
}

/// The settings that define place classes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassSettings {
    /// `None`: the dataset's best ([`Scheme::for_frames`]).
    pub scheme: Option<Scheme>,
    pub cell_deg: f64,
    pub run_length: usize,
    pub min_map_images: usize,
}

impl Default for ClassSettings {
    fn default() -> Self {
        Self {
            scheme: None,
            cell_deg: CELL_DEG,
            run_length: RUN_LENGTH,
            min_map_images: MIN_MAP_IMAGES,
        }
    }
}

/// A scheme the dataset cannot give keys for.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlaceError {
    #[error("frame {index} ({path}) has no {what}, which the {scheme} scheme needs")]
    Missing {
        index: u64,
        path: String,
        what: &'static str,
        scheme: &'static str,
    },
    #[error("{0}")]
    Settings(String),
}

/// The class key of every frame, and the scheme used.
pub fn class_keys(
    frames: &[FrameRecord],
    settings: &ClassSettings,
) -> Result<(Scheme, Vec<ClassKey>), PlaceError> {
    if !(settings.cell_deg.is_finite() && settings.cell_deg > 0.0) {
        return Err(PlaceError::Settings(format!(
            "the grid cell must be a positive number of degrees, not {}",
            settings.cell_deg
        )));
    }
    if settings.run_length == 0 {
        return Err(PlaceError::Settings(
            "the run length must be at least 1 frame".into(),
        ));
    }
    let scheme = settings
        .scheme
        .unwrap_or_else(|| Scheme::for_frames(frames));
    let missing = |f: &FrameRecord, what| PlaceError::Missing {
        index: f.index,
        path: f.path.display().to_string(),
        what,
        scheme: scheme.name(),
    };
    // A value on a cell boundary must not fall below it through rounding (51.751 / 0.001).
    let cell = |deg: f64| (deg / settings.cell_deg + 1e-9).floor() as i64;
    let keys = frames
        .iter()
        .map(|f| match scheme {
            Scheme::Grid => f
                .position
                .map(|p| ClassKey::Cell {
                    lat: cell(p.latitude),
                    lon: cell(p.longitude),
                })
                .ok_or_else(|| missing(f, "position")),
            Scheme::Runs => Ok(ClassKey::Run(f.route_index / settings.run_length as u64)),
            Scheme::Listed => f
                .listed_class
                .map(ClassKey::Listed)
                .ok_or_else(|| missing(f, "class in a class list")),
        })
        .collect::<Result<_, _>>()?;
    Ok((scheme, keys))
}

/// One place class of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaceClass {
    /// Dense id, 0..C−1, in the order the map reaches the place.
    pub id: u32,
    pub key: ClassKey,
    /// Map frames in the class.
    pub map_images: usize,
}

/// What a key is for a set of classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Label {
    /// One of the classes.
    Class(u32),
    /// A place the map does not have: scored as an error.
    QueryOnly,
    /// A place the map has, with fewer than the minimum images: not used.
    TooFewMapImages,
    /// A map place the query never visits (for a pair): not used.
    MapOnly,
}

/// The place classes of a map (or of a map, query pair).
#[derive(Debug, Clone)]
pub struct PlaceClasses {
    classes: Vec<PlaceClass>,
    index: HashMap<ClassKey, u32>,
    too_small: HashSet<ClassKey>,
    map_only: HashSet<ClassKey>,
}

impl PlaceClasses {
    /// The classes of a map traversal (`map_keys` in route order): every place with at least
    /// `min_map_images` frames.
    pub fn from_map(map_keys: &[ClassKey], min_map_images: usize) -> Self {
        let mut order: Vec<ClassKey> = Vec::new();
        let mut counts: HashMap<ClassKey, usize> = HashMap::new();
        for k in map_keys {
            let c = counts.entry(*k).or_insert(0);
            if *c == 0 {
                order.push(*k);
            }
            *c += 1;
        }
        let (kept, too_small): (Vec<ClassKey>, Vec<ClassKey>) =
            order.into_iter().partition(|k| counts[k] >= min_map_images);
        let mut out = Self {
            classes: Vec::new(),
            index: HashMap::new(),
            too_small: too_small.into_iter().collect(),
            map_only: HashSet::new(),
        };
        for k in kept {
            out.push(k, counts[&k]);
        }
        out
    }

    /// The classes for scoring `query_keys` against a map: [`Self::from_map`] without the
    /// places the query never visits.
    pub fn for_pair(map_keys: &[ClassKey], query_keys: &[ClassKey], min_map_images: usize) -> Self {
        let map = Self::from_map(map_keys, min_map_images);
        let visited: HashSet<&ClassKey> = query_keys.iter().collect();
        let mut out = Self {
            classes: Vec::new(),
            index: HashMap::new(),
            too_small: map.too_small,
            map_only: HashSet::new(),
        };
        for c in map.classes {
            if visited.contains(&c.key) {
                out.push(c.key, c.map_images);
            } else {
                out.map_only.insert(c.key);
            }
        }
        out
    }

    fn push(&mut self, key: ClassKey, map_images: usize) {
        let id = self.classes.len() as u32;
        self.index.insert(key, id);
        self.classes.push(PlaceClass {
            id,
            key,
            map_images,
        });
    }

    /// C, the number of classes.
    pub fn len(&self) -> usize {
        self.classes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    /// The classes by id.
    pub fn classes(&self) -> &[PlaceClass] {
        &self.classes
    }

    /// Places left out for having too few map images.
    pub fn too_small(&self) -> usize {
        self.too_small.len()
    }

    /// Map places left out because the query never visits them.
    pub fn map_only(&self) -> usize {
        self.map_only.len()
    }

    /// The dense id of a key, if it is one of the classes.
    pub fn id(&self, key: &ClassKey) -> Option<u32> {
        self.index.get(key).copied()
    }

    pub fn label(&self, key: &ClassKey) -> Label {
        if let Some(id) = self.id(key) {
            Label::Class(id)
        } else if self.too_small.contains(key) {
            Label::TooFewMapImages
        } else if self.map_only.contains(key) {
            Label::MapOnly
        } else {
            Label::QueryOnly
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::LatLon;
    use std::path::PathBuf;

    fn at(lat: f64, lon: f64) -> FrameRecord {
        FrameRecord {
            position: Some(LatLon::new(lat, lon)),
            ..FrameRecord::at(0, PathBuf::from("x.png"))
        }
    }

    #[test]
    fn grid_cells_follow_the_degrees() {
        let frames = [
            at(51.7505, -1.2595),
            at(51.7509, -1.2591),
            at(51.751, -1.2595),
        ];
        let (scheme, keys) = class_keys(&frames, &ClassSettings::default()).unwrap();
        assert_eq!(scheme, Scheme::Grid);
        assert_eq!(
            keys[0],
            ClassKey::Cell {
                lat: 51750,
                lon: -1260
            }
        );
        assert_eq!(keys[1], keys[0]);
        // Exactly on the boundary: the next cell up.
        assert_eq!(
            keys[2],
            ClassKey::Cell {
                lat: 51751,
                lon: -1260
            }
        );
        let coarse = ClassSettings {
            cell_deg: 0.01,
            ..Default::default()
        };
        let (_, keys) = class_keys(&frames, &coarse).unwrap();
        assert!(keys.iter().all(|k| *k == keys[0]));
    }

    #[test]
    fn runs_cut_the_route_index_and_schemes_need_their_data() {
        let frames: Vec<FrameRecord> = (0..45)
            .map(|i| FrameRecord::at(i, PathBuf::from(format!("{i}.png"))))
            .collect();
        let (scheme, keys) = class_keys(&frames, &ClassSettings::default()).unwrap();
        assert_eq!(scheme, Scheme::Runs);
        assert_eq!(
            (keys[19], keys[20], keys[44]),
            (ClassKey::Run(0), ClassKey::Run(1), ClassKey::Run(2))
        );
        let grid = ClassSettings {
            scheme: Some(Scheme::Grid),
            ..Default::default()
        };
        let e = class_keys(&frames, &grid).unwrap_err();
        assert!(
            e.to_string().contains("0.png") && e.to_string().contains("position"),
            "{e}"
        );
        let zero = ClassSettings {
            run_length: 0,
            ..Default::default()
        };
        assert!(class_keys(&frames, &zero).is_err());
    }

    #[test]
    fn ids_are_dense_in_route_order_and_pairs_drop_map_only_classes() {
        use ClassKey::Run;
        // Map visits 5, 3, 7 (7 with 4 images), 8, and 5 again later.
        let map: Vec<ClassKey> = [5, 5, 5, 3, 3, 3, 3, 3, 7, 7, 7, 7, 8, 8, 8, 8, 8, 5, 5]
            .map(Run)
            .to_vec();
        let classes = PlaceClasses::from_map(&map, 5);
        let keys: Vec<ClassKey> = classes.classes().iter().map(|c| c.key).collect();
        assert_eq!(keys, [Run(5), Run(3), Run(8)]);
        assert_eq!(classes.classes()[0].map_images, 5);
        assert_eq!(classes.too_small(), 1);
        // The query visits 8, 5, 7 and a new place 11; never 3.
        let query = [Run(8), Run(5), Run(7), Run(11)];
        let pair = PlaceClasses::for_pair(&map, &query, 5);
        assert_eq!(pair.len(), 2);
        assert_eq!(pair.label(&Run(5)), Label::Class(0));
        assert_eq!(pair.label(&Run(8)), Label::Class(1));
        assert_eq!(pair.label(&Run(3)), Label::MapOnly);
        assert_eq!(pair.label(&Run(7)), Label::TooFewMapImages);
        assert_eq!(pair.label(&Run(11)), Label::QueryOnly);
        assert_eq!(pair.map_only(), 1);
        // The same map gives the same ids every time.
        assert_eq!(PlaceClasses::from_map(&map, 5).classes(), classes.classes());
    }
}
