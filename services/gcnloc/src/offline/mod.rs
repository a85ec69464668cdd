//! The offline commands: `build-map` (describe a map traversal into a bundle), `train` (fit
//! a student into it) and `eval` (every method on one protocol), and what they share: the
//! query path (`query`: the teacher vectors and scene graphs the live pipeline makes,
//! computed in process), the default student's training set, the descriptor cache, the
//! random changes of the map frames and the plots.

pub mod augment;
pub mod build_map;
pub mod cache;
pub mod default_student;
pub mod eval;
pub mod map_vectors;
pub mod plots;
pub mod query;
pub mod train;

/// Worker threads describing images, by default (each with its own models; OpenCV then
/// uses one thread each): this machine's two cores.
pub const WORKERS: usize = 2;

/// A failure of an offline command that is not its input's fault — a worker that crashed,
/// an output that cannot be written — exits 1. Every other error of build-map, train and
/// eval is its input's (a dataset, a map bundle, an option) and exits 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Failed(pub String);

/// `e` as a [`Failed`].
pub fn failed(e: impl std::fmt::Display) -> crate::BoxError {
    Box::new(Failed(e.to_string()))
}

/// The exit code of an offline command's error: 1 for a [`Failed`], else 2 (bad input).
pub fn exit_code(e: &crate::BoxError) -> u8 {
    match e.downcast_ref::<Failed>() {
        Some(_) => 1,
        None => gcnloc_shared::EXIT_BAD_INPUT as u8,
    }
}
