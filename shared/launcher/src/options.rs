//! What one `gcnloc run` is told beside its pipeline: [`RunOptions`], and what to do with a
//! stalled service ([`OnStall`]).

use std::path::PathBuf;
use std::time::Duration;

/// Settings of one `gcnloc run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Where the service binaries are.
    pub bin_dir: PathBuf,
    /// How long a service may take to say it is ready.
    pub ready_timeout: Duration,
    /// Write the final summary here as JSON.
    pub summary_json: Option<PathBuf>,
    /// A running service that reports nothing for this long while the services reading its
    /// outputs are fine is stalled (`None`: never checked).
    pub stall_after: Option<Duration>,
    /// What to do with a stalled service.
    pub on_stall: OnStall,
    /// While the run goes on, rewrite the summary JSON and log a line this often (`None`:
    /// at the end only).
    pub summary_every: Option<Duration>,
}

/// The stall window `gcnloc run` uses unless told (`--stall-after`); also how long a run
/// settles before a topic that carried nothing is called silent when the stall check is off.
pub const DEFAULT_STALL_AFTER: Duration = Duration::from_secs(10);

/// What the launcher does with a stalled service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum OnStall {
    /// Say so, kill it and start it again (counted as a stall and a restart).
    Restart,
    /// Only say so (the run may then wait for it forever).
    Report,
}
