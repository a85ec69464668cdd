//! `gcnloc bench ipc|filters|teacher|gcn`: the measurements behind docs/performance.md, run
//! by hand (never timed asserts in tests).

pub mod filters;
pub mod gcn;
pub mod ipc;
pub mod teacher;

use std::path::{Path, PathBuf};

/// The bundled Cityscapes frame the benches use by default.
const FIXTURE: &str = "tests/fixtures/cityscapes/frankfurt_000000_000294_leftImg8bit.png";

/// The bundled test image (`--image` overrides it), found above the running binary.
pub fn find_image(given: Option<&Path>) -> Result<PathBuf, String> {
    if let Some(p) = given {
        return Ok(p.to_path_buf());
    }
    let exe = std::env::current_exe().map_err(|e| format!("where is this binary? {e}"))?;
    exe.ancestors()
        .skip(1)
        .take(4)
        .map(|d| d.join(FIXTURE))
        .find(|p| p.is_file())
        .ok_or_else(|| format!("{FIXTURE} not found above {}: give --image", exe.display()))
}

/// The median of a non-empty list (the benches' summary of repeated timings).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
