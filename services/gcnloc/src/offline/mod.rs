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
pub mod plots;
pub mod query;
pub mod train;
