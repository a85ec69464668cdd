//! The student (docs/method.md §6): a two-layer graph convolutional network over scene graphs
//! of teacher vectors, written by hand on nalgebra ([`model`]), trained with Adam
//! ([`train`]), stored in the map bundle ([`student`]).
//!
//! ```
//! use gcnloc_gcn::model::{predict, Batch, Config, Params};
//! use gcnloc_contract::graph::SceneGraph;
//! let cfg = Config { input: 3, hidden: 8, classes: 3, self_loops: true, bias: false, normalise: false };
//! let p = Params::<f32>::init(&cfg, 1);
//! let g = SceneGraph { nodes: 2, dim: 3, features: vec![1.0, 0.5, 0.33, 0.5, 1.0, 0.33],
//!                      edges: vec![(0, 1)], label: None };
//! let probs = predict(&p, &cfg, &Batch::new(&[&g], true));
//! assert!((probs.column(0).sum() - 1.0).abs() < 1e-5);
//! ```

pub mod aligned;
pub mod confidence;
pub mod kernel;
pub mod model;
pub mod prediction;
pub mod student;
pub mod train;
