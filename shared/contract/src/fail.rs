//! One way to fail, for every process and command: an error is either its input's fault (a
//! file, a field, an option — exit 2, and the launcher does not restart the process, since
//! it would fail the same way) or a failure (the machine, the OS, a crashed worker — exit 1,
//! worth a restart). The launcher's outcomes (a degraded run 3, stopped 130 / 143) are not
//! errors: a run that ends so did its work.
//!
//! An error type of one operation says which it is by [`Classify`] (iceoryx2-style: a caller
//! that acts on the kind matches the operation's own enum); at the top, a process or command
//! holds a [`Failure`], which keeps the kind, the message and what to do about it.
//!
//! ```
//! use gcnloc_contract::fail::{Classify, Failure, Kind};
//!
//! #[derive(Debug, thiserror::Error)]
//! enum OpenError {
//!     #[error("{0}: no such file")]
//!     Missing(String),
//!     #[error("the disk is full")]
//!     Full,
//! }
//! impl Classify for OpenError {
//!     fn kind(&self) -> Kind {
//!         match self {
//!             OpenError::Missing(_) => Kind::BadInput,
//!             OpenError::Full => Kind::Failed,
//!         }
//!     }
//! }
//!
//! fn open() -> Result<(), Failure> {
//!     Err(OpenError::Missing("map.gcnloc".into()))?
//! }
//! let f = open().unwrap_err();
//! assert_eq!((f.kind(), f.exit_code()), (Kind::BadInput, 2));
//! assert_eq!(f.to_string(), "map.gcnloc: no such file");
//! ```

use crate::EXIT_BAD_INPUT;
use std::fmt;

/// An error of any kind, with its message: what a [`Failure`] carries.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Whose fault an error is, which is what its exit code says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The input's: a file, a field, an option (exit 2; not restarted).
    BadInput,
    /// Not the input's: the machine, the OS, a crashed worker, an output that cannot be
    /// written (exit 1; the launcher restarts a service that fails so).
    Failed,
}

impl Kind {
    /// The process's exit code for an error of this kind (the README's table).
    pub fn exit_code(self) -> u8 {
        match self {
            Kind::BadInput => EXIT_BAD_INPUT as u8,
            Kind::Failed => 1,
        }
    }
}

/// An operation's error type says whose fault each of its errors is, and what to do about
/// it when that is known. `?` turns such an error into a [`Failure`] of its kind.
pub trait Classify {
    fn kind(&self) -> Kind;

    /// What the user can do about it (printed on a line of its own after the error).
    fn hint(&self) -> Option<&'static str> {
        None
    }
}

/// Why a process or a command did not do its work: the kind, the error and what to do.
#[derive(Debug)]
pub struct Failure {
    kind: Kind,
    error: BoxError,
    hint: Option<&'static str>,
}

impl Failure {
    /// The input is wrong (exit 2).
    pub fn bad_input(e: impl Into<BoxError>) -> Self {
        Self::new(Kind::BadInput, e)
    }

    /// Not the input's fault (exit 1; a service failing so is restarted).
    pub fn failed(e: impl Into<BoxError>) -> Self {
        Self::new(Kind::Failed, e)
    }

    pub fn new(kind: Kind, e: impl Into<BoxError>) -> Self {
        Failure {
            kind,
            error: e.into(),
            hint: None,
        }
    }

    /// An error passed up as a [`BoxError`]: the [`Failure`] it is, when it is one (its kind
    /// kept), else one of `kind`. The offline engine's errors travel so: its own failures are
    /// [`Failure::failed`], and anything else is its input's.
    pub fn from_boxed(e: BoxError, kind: Kind) -> Self {
        match e.downcast::<Failure>() {
            Ok(f) => *f,
            Err(e) => Self::new(kind, e),
        }
    }

    /// The same failure, with what to do about it.
    pub fn with_hint(mut self, hint: &'static str) -> Self {
        self.hint = Some(hint);
        self
    }

    pub fn kind(&self) -> Kind {
        self.kind
    }

    pub fn hint(&self) -> Option<&'static str> {
        self.hint
    }

    /// The process's exit code: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        self.kind.exit_code()
    }

    /// The error inside (to look for an operation's own type with `downcast_ref`).
    pub fn error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        self.error.as_ref()
    }
}

/// Any classified error becomes a failure of its kind, with its hint.
impl<E: Classify + std::error::Error + Send + Sync + 'static> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure {
            kind: e.kind(),
            hint: e.hint(),
            error: Box::new(e),
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.error)
    }
}

impl std::error::Error for Failure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.error.source()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_boxed_failure_keeps_its_kind_and_anything_else_takes_the_default() {
        let failed: BoxError = Box::new(Failure::failed("a worker crashed").with_hint("retry"));
        let f = Failure::from_boxed(failed, Kind::BadInput);
        assert_eq!((f.kind(), f.exit_code()), (Kind::Failed, 1));
        assert_eq!(
            (f.to_string().as_str(), f.hint()),
            ("a worker crashed", Some("retry"))
        );
        let other: BoxError = "no such dataset".into();
        let f = Failure::from_boxed(other, Kind::BadInput);
        assert_eq!((f.kind(), f.exit_code()), (Kind::BadInput, 2));
    }
}
