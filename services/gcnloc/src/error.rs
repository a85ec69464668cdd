//! How every command ends, in one place: a command returns a [`Finished`] (its exit code when
//! it succeeded: 0, or the launcher's 3 / 130 / 143) or a [`CommandError`], and [`exit`]
//! turns that into the process's exit code, printing the error as `gcnloc <command>: …`.
//!
//! The codes are the README's: 0 done (a run: every frame arrived exactly once); 1 failed (not
//! the input's fault: a service kept crashing, a worker panicked, an output cannot be
//! written); 2 bad input (a file, a field, an option — named in the message); 3 a run finished
//! degraded; 130 / 143 stopped by SIGINT / SIGTERM.

use gcnloc_contract::EXIT_BAD_INPUT;
use gcnloc_transport::service::Failure;
use std::process::ExitCode;

/// The error of a command's work: anything that says what went wrong.
pub use gcnloc_offline::BoxError;

/// The exit code of a command that did its work (0, or a run's summary: 3, 130, 143).
pub type Finished = Result<u8, CommandError>;

/// Why a command did not do its work, with the exit code that says so.
#[derive(Debug)]
pub enum CommandError {
    /// Its input is wrong: exit 2.
    BadInput(BoxError),
    /// It failed otherwise: exit 1.
    Failed(BoxError),
    /// A failure that knows its code (the launcher's, a service's), and what to do about it.
    Coded {
        code: u8,
        error: BoxError,
        hint: Option<&'static str>,
    },
}

impl CommandError {
    /// An offline command's error (build-map, train, eval): 1 where the engine says it
    /// [`gcnloc_offline::Failed`], else its input's (2).
    pub fn offline(e: BoxError) -> Self {
        match e.downcast_ref::<gcnloc_offline::Failed>() {
            Some(_) => CommandError::Failed(e),
            None => CommandError::BadInput(e),
        }
    }

    pub fn bad_input(e: impl Into<BoxError>) -> Self {
        CommandError::BadInput(e.into())
    }

    pub fn exit_code(&self) -> u8 {
        match self {
            CommandError::BadInput(_) => EXIT_BAD_INPUT as u8,
            CommandError::Failed(_) => 1,
            CommandError::Coded { code, .. } => *code,
        }
    }
}

/// A service-like command's failure (record, replay, view): bad input or a topic that cannot
/// be opened as asked exit 2, the rest 1 ([`Failure::exit_code`]).
impl From<Failure> for CommandError {
    fn from(f: Failure) -> Self {
        let (code, hint) = (f.exit_code(), f.hint());
        CommandError::Coded {
            code,
            error: f.to_string().into(),
            hint,
        }
    }
}

/// The launcher's errors know their exit codes.
macro_rules! coded {
    ($($error:ty),*) => {$(
        impl From<$error> for CommandError {
            fn from(e: $error) -> Self {
                CommandError::Coded {
                    code: e.exit_code(),
                    error: Box::new(e),
                    hint: None,
                }
            }
        }
    )*};
}
coded!(gcnloc_launcher::RunError, gcnloc_launcher::plan::PlanError);

/// A command's `Result<(), E>` as it finishes: 0, or its error as `err` says.
pub fn done<E>(result: Result<(), E>, err: impl FnOnce(E) -> CommandError) -> Finished {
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
            let error = match &e {
                CommandError::BadInput(e) | CommandError::Failed(e) => e,
                CommandError::Coded { error, .. } => error,
            };
            eprintln!("gcnloc {command}: {error}");
            if let CommandError::Coded {
                hint: Some(hint), ..
            } = &e
            {
                eprintln!("gcnloc {command}: {hint}");
            }
            ExitCode::from(e.exit_code())
        }
    }
}
