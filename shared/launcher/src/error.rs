//! How a run ends: [`Outcome`] and its exit code ([`EXIT_DEGRADED`]), or why it failed
//! ([`RunError`], each classified as the contract's bad input or failure).

use crate::plan::PlanError;
use gcnloc_contract::fail::{Classify, Kind};
use serde::Serialize;
use std::path::PathBuf;

/// Exit code of a run that completed but not exactly: frames lost or duplicated, or
/// services restarted or stalled on the way.
pub const EXIT_DEGRADED: u8 = 3;

/// How a run ended, for its exit code.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The replay finished, every frame arrived once everywhere, nothing was restarted.
    Exact,
    /// The replay finished with losses, duplicates, restarts or stalls (the reasons say).
    Degraded,
    /// Stopped by a signal before the end of the replay.
    Stopped,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("cannot start {label} ({binary}): {source}")]
    Spawn {
        label: String,
        binary: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Transport(#[from] gcnloc_transport::transport::TransportError),
    #[error("{label} did not become ready within {secs} s{log}")]
    NotReady {
        label: String,
        secs: u64,
        log: String,
    },
    #[error("{label} refused its input:\n  {message}")]
    BadInput { label: String, message: String },
    #[error(
        "namespace {namespace:?} is in use by {who} (another `gcnloc run` of it?); stop that \
         one or pick another with --namespace"
    )]
    NamespaceInUse { namespace: String, who: String },
    #[error("{0}")]
    Plan(#[from] PlanError),
    #[error("--summary-json {path}: the folder {folder} does not exist")]
    SummaryFolder { path: PathBuf, folder: PathBuf },
    #[error("{label} crashed {times} times in a row; giving up{log}")]
    GaveUp {
        label: String,
        times: u32,
        log: String,
    },
    #[error("cannot write summary {path}: {source}")]
    Summary {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write the run's writers file {path}: {source}")]
    Writers {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Monitor(String),
    #[error("{0}")]
    Settings(gcnloc_contract::attributes::SettingsMismatch),
}

/// Whose fault a failed run is: a wrong pipeline, namespace, summary folder or map is the
/// input's (exit 2); a service that cannot start or keeps failing is not (exit 1).
impl Classify for RunError {
    fn kind(&self) -> Kind {
        match self {
            RunError::BadInput { .. }
            | RunError::NamespaceInUse { .. }
            | RunError::SummaryFolder { .. }
            | RunError::Settings(_) => Kind::BadInput,
            RunError::Plan(e) => e.kind(),
            RunError::Transport(e) => e.kind(),
            _ => Kind::Failed,
        }
    }

    fn hint(&self) -> Option<&'static str> {
        match self {
            RunError::Transport(e) => e.hint(),
            _ => None,
        }
    }
}
