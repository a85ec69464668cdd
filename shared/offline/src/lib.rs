//! The offline engine under `gcnloc build-map`, `train` and `eval`: what they share, each job
//! in one module, and none of the commands themselves (those are thin modules of the `gcnloc`
//! binary over this crate).
//!
//! - [`describe`]: a traversal's frames made into attribute images and described by the
//!   teacher, on worker threads, through the descriptor [`cache`] (a value passed in);
//! - [`map`]: a map bundle made in process from a traversal;
//! - [`query`]: a query traversal ranked against a map (the teacher vectors and scene graphs
//!   the live pipeline makes), and the map's own training graphs;
//! - [`student_data`]: the default student's training set (the map's node lists and those of
//!   changed copies, [`augment`]), training and calibration;
//! - [`paper`]: the paper's student fitted on the map's graphs; [`train`]: `gcnloc train`'s
//!   work, a student trained, written and scored on a query;
//! - [`score`]: every method's answers scored into rows (top-1, confidence), [`methods`]:
//!   the methods of `gcnloc eval`, one step each, [`eval`]: its driver over every pair,
//!   teacher and fold, and [`plots`]: the figures of the rows.
//!
//! ```no_run
//! use gcnloc_offline::{cache::CacheArgs, map::{build_bundle, MapRecipe}};
//! use gcnloc_contract::{attributes::AttributeSettings, messages::Attribute};
//! use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
//! # fn main() -> Result<(), gcnloc_offline::BoxError> {
//! let gt = GroundTruthArgs::default();
//! let map = Traversal::open("nordland:data/nordland/summer", &gt.class_settings())?;
//! let recipe = MapRecipe {
//!     teacher: "hog".into(),
//!     attributes: vec![Attribute::Rgb, Attribute::Canny],
//!     settings: AttributeSettings::default(),
//!     workers: gcnloc_offline::workers(),
//!     storage: None,
//!     ground_truth: gt,
//! };
//! let cache = CacheArgs::default().open();
//! let bundle = build_bundle(&map, &recipe, cache.as_ref())?;
//! println!("{} map frames in {} classes", bundle.frames.len(), bundle.classes.len());
//! # Ok(()) }
//! ```

pub mod augment;
pub mod cache;
pub mod describe;
pub mod eval;
pub mod map;
pub mod map_vectors;
pub mod methods;
pub mod paper;
pub mod plots;
pub mod query;
pub mod score;
pub mod seqslam;
pub mod student_data;
pub mod train;

/// How the students train and which teacher a map gets unless told: the engine's inputs,
/// named here so that its callers need not know the crates that do the work.
pub use gcnloc_gcn::train::TrainOptions;
pub use gcnloc_teacher::DEFAULT_TEACHER;

/// The error of the engine's work: anything that says what went wrong. A
/// [`Failure`](gcnloc_contract::fail::Failure) inside (made by [`failed`]) is not the input's
/// fault; anything else is.
pub use gcnloc_contract::fail::BoxError;

/// Worker threads describing images and training, by default: the machine's cores (each
/// worker with its own models; OpenCV then uses one thread each).
pub fn workers() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A failure of the engine that is not its input's fault — a worker that crashed, an output
/// that cannot be written — as the contract's [`Failure`](gcnloc_contract::fail::Failure).
/// Every other error of build-map, train and eval is its input's (a dataset, a map bundle,
/// an option).
pub fn failed(e: impl std::fmt::Display) -> BoxError {
    Box::new(gcnloc_contract::fail::Failure::failed(e.to_string()))
}
