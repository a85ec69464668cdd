//! The zero-copy transport and the small service runtime every gcnloc process runs on:
//! iceoryx2 ports with the contract's limits ([`transport`]), nodes and namespaces
//! ([`nodes`]), the service loop (ready, stats, clean shutdown: [`runtime`], [`service`],
//! [`signals`], [`stats`]), who may write a topic ([`writers`]) and the host's facts
//! ([`host`], [`net`], [`time`]).
//!
//! A service binary is a thin loop around this crate:
//!
//! ```no_run
//! use gcnloc_contract::topics::{Namespace, Topic};
//! use gcnloc_transport::runtime::ServiceRuntime;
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

pub mod host;
pub mod net;
pub mod nodes;
pub mod runtime;
pub mod service;
pub mod signals;
pub mod stats;
pub mod time;
pub mod transport;
pub mod writers;
