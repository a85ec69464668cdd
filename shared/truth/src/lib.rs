//! The ground truth: where a route's frames were and which place each belongs to. Datasets
//! (Nordland, RobotCar, folders, videos, ROS 2 bags: [`dataset`]), positions and tracks
//! ([`geo`], [`track`]), place classes ([`places`]), view sequences ([`sequences`]) and
//! traversals ([`traversal`]) — what the offline engine scores against and the source
//! replays. No shared memory and no message layouts: a library user reading a dataset
//! builds only this.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let reader = gcnloc_truth::dataset::open("nordland:data/nordland/summer")?;
//! println!("{}: {} frames", reader.describe(), reader.frames().len());
//! # Ok(()) }
//! ```

pub mod bytes;
pub mod dataset;
pub mod geo;
pub mod places;
pub mod rng;
pub mod ros2;
pub mod sequences;
pub mod track;
pub mod traversal;
