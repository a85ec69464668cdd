//! A traversal: a dataset with its place keys, ready for ground truth. This is where the
//! source, `gcnloc dataset info` and the offline commands meet, so that they all label
//! frames and cut sequences the same way.
//!
//! ```no_run
//! use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let gt = GroundTruthArgs::default();
//! let map = Traversal::open("nordland:data/nordland/summer", &gt.class_settings())?;
//! let query = Traversal::open("nordland:data/nordland/winter", &gt.class_settings())?;
//! let classes = map.classes_for_query(&query, gt.min_map_images)?;
//! let sequences = query.sequences(gt.window, gt.spacing_m);
//! println!("{} classes, {} query sequences", classes.len(), sequences.sequences.len());
//! # Ok(()) }
//! ```

use crate::dataset::{self, DatasetError, FrameReader, FrameRecord, Stepping};
use crate::places::{self, ClassKey, ClassSettings, Label, PlaceClasses, PlaceError, Scheme};
use crate::sequences::{self, view_sequences, Sequences};

/// Command-line settings of the ground truth: place classes and view sequences. Every
/// command that labels frames flattens these, so the defaults live here only.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct GroundTruthArgs {
    /// How places are cut: `grid` (GPS cells), `runs` (consecutive frames) or `listed`
    /// (a class-list file). Default: the class list if the dataset has one, else the grid
    /// if it has positions, else runs.
    #[cfg_attr(feature = "cli", arg(long = "classes", value_enum))]
    pub scheme: Option<Scheme>,
    /// Grid cell size in degrees of latitude and longitude.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = places::CELL_DEG))]
    pub cell_deg: f64,
    /// Frames per class for the runs scheme.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = places::RUN_LENGTH))]
    pub run_length: usize,
    /// Classes with fewer map images are dropped.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = places::MIN_MAP_IMAGES))]
    pub min_map_images: usize,
    /// Frames per view sequence (W).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = sequences::WINDOW, value_parser = at_least_one))]
    pub window: usize,
    /// Metres between the frames of a view sequence (datasets with odometry; Nordland steps
    /// frame by frame).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = sequences::SPACING_M))]
    pub spacing_m: f64,
}

#[cfg(feature = "cli")]
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("{s:?} is not a whole number of at least 1")),
    }
}

impl Default for GroundTruthArgs {
    fn default() -> Self {
        let c = ClassSettings::default();
        Self {
            scheme: c.scheme,
            cell_deg: c.cell_deg,
            run_length: c.run_length,
            min_map_images: c.min_map_images,
            window: sequences::WINDOW,
            spacing_m: sequences::SPACING_M,
        }
    }
}

impl GroundTruthArgs {
    pub fn class_settings(&self) -> ClassSettings {
        ClassSettings {
            scheme: self.scheme,
            cell_deg: self.cell_deg,
            run_length: self.run_length,
            min_map_images: self.min_map_images,
        }
    }
}

/// A traversal that cannot be labelled.
#[derive(Debug, thiserror::Error)]
pub enum TraversalError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("{spec}: {source}")]
    Places { spec: String, source: PlaceError },
    #[error("the map {map} cuts places by {map_scheme}, the query {query} by {query_scheme}: use the same --classes for both")]
    SchemeMismatch {
        map: String,
        map_scheme: &'static str,
        query: String,
        query_scheme: &'static str,
    },
}

/// A dataset with the place key of each of its frames.
pub struct Traversal {
    reader: Box<dyn FrameReader>,
    pub scheme: Scheme,
    /// `keys[i]` is the place of `frames()[i]`.
    pub keys: Vec<ClassKey>,
}

impl Traversal {
    /// Opens the dataset `spec` and keys its frames.
    pub fn open(spec: &str, settings: &ClassSettings) -> Result<Self, TraversalError> {
        Self::new(dataset::open(spec)?, settings)
    }

    pub fn new(
        reader: Box<dyn FrameReader>,
        settings: &ClassSettings,
    ) -> Result<Self, TraversalError> {
        let (scheme, keys) = places::class_keys(reader.frames(), settings).map_err(|source| {
            TraversalError::Places {
                spec: reader.describe(),
                source,
            }
        })?;
        Ok(Self {
            reader,
            scheme,
            keys,
        })
    }

    pub fn reader(&self) -> &dyn FrameReader {
        self.reader.as_ref()
    }

    pub fn frames(&self) -> &[FrameRecord] {
        self.reader.frames()
    }

    /// The classes of this traversal taken as the map.
    pub fn own_classes(&self, min_map_images: usize) -> PlaceClasses {
        PlaceClasses::from_map(&self.keys, min_map_images)
    }

    /// The classes for scoring `query` against this traversal as the map (map-only places
    /// dropped); both must cut places the same way.
    pub fn classes_for_query(
        &self,
        query: &Traversal,
        min_map_images: usize,
    ) -> Result<PlaceClasses, TraversalError> {
        if self.scheme != query.scheme {
            return Err(TraversalError::SchemeMismatch {
                map: self.reader.describe(),
                map_scheme: self.scheme.name(),
                query: query.reader.describe(),
                query_scheme: query.scheme.name(),
            });
        }
        Ok(PlaceClasses::for_pair(
            &self.keys,
            &query.keys,
            min_map_images,
        ))
    }

    /// The label of every frame under `classes`.
    pub fn labels(&self, classes: &PlaceClasses) -> Vec<Label> {
        self.keys.iter().map(|k| classes.label(k)).collect()
    }

    /// How sequences step through this traversal.
    pub fn stepping(&self, spacing_m: f64) -> Stepping {
        self.reader.stepping(spacing_m)
    }

    /// The view sequences of W = `window` frames.
    pub fn sequences(&self, window: usize, spacing_m: f64) -> Sequences {
        let odometry: Vec<f64> = self.frames().iter().map(|f| f.odometry_m).collect();
        view_sequences(&odometry, &self.keys, self.stepping(spacing_m), window)
    }
}

/// What a (map, query) pair is scored on (docs/method.md): the pair's classes, the map frames
/// that belong to one of them, and the first frame of every query view sequence that is
/// scored — with its class, or `None` for a query-only place (always an error).
pub struct PairProtocol {
    pub classes: PlaceClasses,
    /// (map frame index, class id).
    pub map_frames: Vec<(usize, u32)>,
    /// (query frame index of a sequence start, true class).
    pub queries: Vec<(usize, Option<u32>)>,
}

impl PairProtocol {
    pub fn new(
        map: &Traversal,
        query: &Traversal,
        gt: &GroundTruthArgs,
    ) -> Result<Self, TraversalError> {
        let classes = map.classes_for_query(query, gt.min_map_images)?;
        let map_frames = map
            .keys
            .iter()
            .enumerate()
            .filter_map(|(i, k)| classes.id(k).map(|c| (i, c)))
            .collect();
        let queries = query
            .sequences(gt.window, gt.spacing_m)
            .sequences
            .iter()
            .filter_map(|s| match classes.label(&s.key) {
                Label::Class(c) => Some((s.frames[0], Some(c))),
                Label::QueryOnly => Some((s.frames[0], None)),
                Label::TooFewMapImages | Label::MapOnly => None,
            })
            .collect();
        Ok(Self {
            classes,
            map_frames,
            queries,
        })
    }
}
