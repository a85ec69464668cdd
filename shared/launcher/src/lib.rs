//! `gcnloc run`: plans a pipeline from the ports its entries declare ([`plan`]), starts every
//! service of it, waits until each is ready, shows live progress, restarts crashed services
//! with backoff, removes the shared memory of dead processes, stops everything on Ctrl-C or
//! when the source has finished, and counts every topic against the source's frames
//! ([`monitor`], `summary`); [`gaps`] is the same expectation for a reader that joins a
//! run (`gcnloc view`). The `gcnloc` command's `run` and `pipeline check` are thin
//! shells around [`run`] and [`plan::resolve`].
//!
//! The supervisor (`supervisor.rs`) holds the run's state and every write to it; the other
//! modules take what they read as arguments: the options (`options.rs`), how a run ends or
//! fails (`error.rs`), an instance and its processes (`instance.rs`), the accounts, the
//! display, the summary, systemd's notifications.

mod accounts;
mod display;
mod error;
pub mod gaps;
mod instance;
pub mod monitor;
mod notify;
mod options;
pub mod pipeline;
pub mod plan;
pub mod sched;
mod settings;
mod summary;
mod supervisor;

pub use error::{Outcome, RunError, EXIT_DEGRADED};
pub use options::{OnStall, RunOptions, DEFAULT_STALL_AFTER};
pub use summary::Summary;
pub use supervisor::run;
