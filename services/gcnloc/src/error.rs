//! How every command ends, in one place: a command returns a [`Finished`] (its exit code when
//! it succeeded: 0, or the launcher's 3 / 130 / 143) or a [`Failure`], and [`exit`] turns
//! that into the process's exit code, printing the error as `gcnloc <command>: …`.
//!
//! The codes are the README's: 0 done (a run: every frame arrived exactly once); 1 failed (not
//! the input's fault: a service kept crashing, a worker panicked, an output cannot be
//! written); 2 bad input (a file, a field, an option — named in the message); 3 a run finished
//! degraded; 130 / 143 stopped by SIGINT / SIGTERM.

use gcnloc_contract::fail::{Failure, Kind};
use std::process::ExitCode;

/// The error of a command's work: anything that says what went wrong.
pub use gcnloc_contract::fail::BoxError;

/// The exit code of a command that did its work (0, or a run's summary: 3, 130, 143), or
/// why it did not (the contract's one [`Failure`]: 2 bad input, 1 failed).
pub type Finished = Result<u8, Failure>;

/// An offline command's error (build-map, train, eval): the engine's own failures are
/// [`Failure`]s (exit 1), anything else is its input's (2).
pub fn offline(e: BoxError) -> Failure {
    Failure::from_boxed(e, Kind::BadInput)
}

/// Refuses an output file whose folder is not there (bad input, naming the option), before the
/// work that makes it: a map build or an eval that ran for minutes then failed to write.
pub fn out_folder(option: &str, file: &std::path::Path) -> Result<(), BoxError> {
    match file.parent().filter(|f| !f.as_os_str().is_empty()) {
        Some(folder) if !folder.is_dir() => Err(format!(
            "{option} {}: the folder {} does not exist",
            file.display(),
            folder.display()
        )
        .into()),
        _ => Ok(()),
    }
}

/// A command's `Result<(), E>` as it finishes: 0, or its error as `err` says.
pub fn done<E>(result: Result<(), E>, err: impl FnOnce(E) -> Failure) -> Finished {
    result.map(|()| 0).map_err(err)
}

/// The process's exit code for `command`'s result; an error is printed as `gcnloc <command>:
/// <error>` (and what to do about it, when known). The namespace of a command that ran as a
/// service (record, replay, view) is released first.
pub fn exit(command: &str, result: Finished) -> ExitCode {
    gcnloc_transport::nodes::release_service_namespace();
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("gcnloc {command}: {e}");
            if let Some(hint) = e.hint() {
                eprintln!("gcnloc {command}: {hint}");
            }
            ExitCode::from(e.exit_code())
        }
    }
}
