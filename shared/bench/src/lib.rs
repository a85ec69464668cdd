//! `gcnloc bench ipc|filters|teacher|gcn|bridge|live|scale|soak`: the measurements behind
//! docs/performance.md, run by hand (never timed asserts in tests). A library the `gcnloc`
//! command calls, so that the command's own crate is its commands and the filters, models
//! and students the benches run are linked here.

pub mod bridge;
pub mod filters;
pub mod gcn;
pub mod ipc;
pub mod live;
pub mod scale;
pub mod soak;
pub mod teacher;

/// The error of a measurement that could not be made, said to its user as it is.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

use gcnloc_contract::messages::{ServiceState, StatsMessage};
use gcnloc_transport::runtime::StatsReader;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// The bundled Cityscapes frame the benches use by default.
const FIXTURE: &str = "tests/fixtures/cityscapes/frankfurt_000000_000294_leftImg8bit.png";

/// The bundled test image (`--image` overrides it), found above the running binary.
pub fn find_image(given: Option<&Path>) -> Result<PathBuf, String> {
    match given {
        Some(p) => Ok(p.to_path_buf()),
        None => find_above(FIXTURE),
    }
}

/// A path of the repository (`relative`), found above the running binary (target/<profile>/).
pub fn find_above(relative: &str) -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("where is this binary? {e}"))?;
    exe.ancestors()
        .skip(1)
        .take(4)
        .map(|d| d.join(relative))
        .find(|p| p.exists())
        .ok_or_else(|| format!("{relative} not found above {}", exe.display()))
}

/// The median of a non-empty list (the benches' summary of repeated timings).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Kills the service processes of a run when dropped.
pub struct Services(pub Vec<Child>);

impl Drop for Services {
    fn drop(&mut self) {
        for c in &mut self.0 {
            // SAFETY: kill(2) on a child we started and have not reaped.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        for c in &mut self.0 {
            let _ = c.wait();
        }
    }
}

/// Waits until `n` instances of `service` said Ready on `stats` (60 s at most).
pub fn wait_ready(stats: &StatsReader, service: &str, n: usize) -> Result<(), BoxError> {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut ready = std::collections::HashSet::new();
    while ready.len() < n {
        if Instant::now() > deadline {
            return Err(format!(
                "{service}: only {} of {n} instances ready after 60 s",
                ready.len()
            )
            .into());
        }
        for m in stats.drain()? {
            let m: StatsMessage = m;
            if m.service_name() == service && m.state == ServiceState::Ready as u32 {
                ready.insert(m.instance);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
