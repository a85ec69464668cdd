//! One instance of a pipeline's service and its history of processes ([`Instance`], each
//! process an [`Incarnation`]), in its [`Phase`]: what the supervisor keeps of each.

use crate::plan::{Node, Program};
use gcnloc_contract::dataflow::Role;
use gcnloc_contract::messages::{ServiceState, StatsMessage};
use indicatif::ProgressBar;
use std::collections::VecDeque;
use std::os::unix::process::ExitStatusExt;
use std::process::{Child, ExitStatus};
use std::sync::{Arc, Mutex};
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Phase {
    Starting,
    Ready,
    /// Exited by itself after finishing its input (a source).
    Finished,
    /// Crashed; restarts at the given time.
    Backoff(Instant),
    Stopped,
}

/// One incarnation of a process: its pid, the last stats it published, and when it was last
/// heard of.
pub(crate) struct Incarnation {
    pub(crate) pid: u32,
    pub(crate) last: Option<StatsMessage>,
    pub(crate) last_heard: Instant,
    /// For a source: the id of its first frame (a restarted source goes on numbering).
    pub(crate) first_id: u64,
    /// Already reported as stalled.
    pub(crate) stalled: bool,
    /// The last time its silence was excused (a reader of its outputs was not well).
    pub(crate) excused: Instant,
}

impl Incarnation {
    /// Its own counters are final: its last report says it finished or stopped.
    pub(crate) fn reported_to_the_end(&self) -> bool {
        matches!(
            self.last.as_ref().and_then(|s| s.state()),
            Some(ServiceState::Finished | ServiceState::Stopping)
        )
    }
}

/// One instance of a service and its history of processes.
pub(crate) struct Instance<'a> {
    /// Its entry in the plan: its name, its program and what it declared itself to be.
    pub(crate) planned: &'a Node,
    /// The index of that entry (and of the pipeline file's).
    pub(crate) node: usize,
    pub(crate) instance: u32,
    /// How many instances the service has.
    pub(crate) of: u32,
    pub(crate) label: String,
    pub(crate) args: Vec<String>,
    pub(crate) child: Option<Child>,
    /// The threads that copy the current process's stdout and stderr (joined at its exit, so
    /// its last words are in `log`).
    pub(crate) readers: Vec<std::thread::JoinHandle<()>>,
    pub(crate) started: Instant,
    pub(crate) phase: Phase,
    pub(crate) crashes_in_a_row: u32,
    pub(crate) restarts: u32,
    pub(crate) stalls: u32,
    pub(crate) incarnations: Vec<Incarnation>,
    /// The current process's last lines of output.
    pub(crate) log: Arc<Mutex<VecDeque<String>>>,
    pub(crate) bar: Option<ProgressBar>,
    /// Why an observer stopped for good during the run (a recorder whose disk is full): the
    /// run went on without it, degraded.
    pub(crate) gave_up: Option<String>,
}

impl Instance<'_> {
    /// Its entry's name.
    pub(crate) fn name(&self) -> &str {
        &self.planned.name
    }

    /// What it declared itself to be (source, observer, what a restarted one is told).
    pub(crate) fn role(&self) -> Role {
        self.planned.ports.role
    }

    /// Whether it is an outside program.
    pub(crate) fn is_outside(&self) -> bool {
        matches!(self.planned.program, Program::Outside(_))
    }

    pub(crate) fn current(&self) -> Option<&StatsMessage> {
        self.incarnations.last().and_then(|i| i.last.as_ref())
    }

    pub(crate) fn log_lines(&self) -> Vec<String> {
        self.log
            .lock()
            .map(|l| Vec::from(l.clone()))
            .unwrap_or_default()
    }

    /// The last line it wrote, or "(no message)": why it stopped, as it said it.
    pub(crate) fn last_line(&self) -> String {
        self.log_lines()
            .pop()
            .unwrap_or_else(|| "(no message)".into())
    }

    pub(crate) fn log_tail(&self) -> String {
        let log = self.log_lines();
        if log.is_empty() {
            String::new()
        } else {
            format!("; its last output:\n  {}", log.join("\n  "))
        }
    }

    /// A counter summed over the last report of every process it has had.
    pub(crate) fn reported(&self, f: fn(&StatsMessage) -> u64) -> u64 {
        self.incarnations
            .iter()
            .filter_map(|c| c.last.as_ref())
            .map(f)
            .sum()
    }

    /// Waits for the output of the process that just exited to be read to its end.
    pub(crate) fn join_readers(&mut self) {
        for r in self.readers.drain(..) {
            let _ = r.join();
        }
    }
}

pub(crate) fn describe_exit(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "exited".into(),
    }
}
