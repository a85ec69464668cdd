//! What every gcnloc process shares: message layouts, topic names, datasets and the small
//! service runtime (node, ports with explicit limits, stats, clean shutdown).
//!
//! A service binary is a thin loop around this crate:
//!
//! ```no_run
//! use gcnloc_shared::{runtime::ServiceRuntime, topics::{Namespace, Topic}};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let ns = Namespace::new("gcnloc")?;
//! let mut rt = ServiceRuntime::start("canny", 0, &ns)?;
//! let mut input = rt.frame_input(Topic::FrameRgb)?;
//! rt.ready()?;
//! while rt.keep_running() {
//!     if let Some(frame) = input.next(rt.poll_interval())? {
//!         let _ = frame.header().frame_id; // ... process, publish ...
//!     }
//!     rt.tick(&[&input])?;
//! }
//! # Ok(()) }
//! ```

pub mod attributes;
pub mod bundle;
pub mod dataflow;
pub mod dataset;
pub mod geo;
pub mod graph;
pub mod host;
pub mod map;
pub mod messages;
pub mod net;
pub mod nodes;
pub mod places;
pub mod pose;
pub mod protocol;
pub mod rng;
pub mod ros2;
pub mod runtime;
pub mod sequences;
pub mod service;
pub mod signals;
pub mod stats;
pub mod time;
pub mod topics;
pub mod track;
pub mod transport;
pub mod traversal;
pub mod writers;

/// Exit code of a service whose input or arguments are wrong (missing dataset, bad option):
/// the launcher does not restart such a service, it reports the message and stops.
pub const EXIT_BAD_INPUT: i32 = 2;
