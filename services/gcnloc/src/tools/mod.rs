//! The tools around a pipeline: `record`, `replay` and `view` (each a service of the
//! pipeline it joins), over the recordings' library (gcnloc-recording); `map info`,
//! `dataset info`, `dataset folds` and `protocol`, which read a bundle, a dataset or the code's own layouts;
//! `cache info` and `cache prune`, the offline commands' descriptor cache.

pub mod cache;
pub mod dataset_folds;
pub mod dataset_info;
pub mod map_images;
pub mod map_info;
pub mod protocol;
pub mod record;
pub mod replay;
pub mod replay_bag;
pub mod view;

/// Prints `value` as pretty JSON. A reader that stopped reading (`| head`) ends the output
/// there, quietly, as it would end `cat`'s; another write error is said.
pub fn print_json(value: &impl serde::Serialize) {
    use std::io::Write as _;
    let text = serde_json::to_string_pretty(value).expect("plain data");
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        Err(e) => eprintln!("gcnloc: cannot write to stdout: {e}"),
    }
}
