//! The default student (row `student` of `gcnloc eval`): a learned alignment of image-level
//! reciprocal ranks along the map — what it reads and is (`spec`, its calibration with it),
//! how it scores a sequence (`score`), how it is trained (`training`) and calibrated
//! (`calibrate`), a file each, in that order: each reads only the files before it.
//!
//! Input, one view sequence of W frames × K attribute images: for each node (t, k) the
//! teacher's `top_k` nearest map images, nearest first
//! (gcnloc-teacher's `ranking::nearest_images`). Map images are in route order, so a query
//! whose first frame lies at map image m should find its frame t near map image m + t — the
//! ordered edges t → t + 1 of the sequence graph become a shift along the map. Every
//! alignment m is scored:
//!
//! ```text
//! s(m) = Σ_{t,k} Σ_{δ=−D..D} Σ_b w[t,k,δ,b] · φ_b(p_{t,k}(m + t + δ)) · g(m + t + δ)
//! ```
//!
//! where g(j) is how much map image j counts (`AlignedStudent::map_weights`, 1 when there
//! are none: a map-side normalisation of hubness, [`map_weights`]), and
//! p_{t,k}(j) is the position of map image j in node (t, k)'s list (not listed: φ = 0)
//! and φ(p) = (1/(p+1), 1/√(p+1), 1 − p/top_k) are three ways of weighing a rank. The class
//! logits are z_c = α · max_{m in class c} s(m) (the best alignment inside the class) and the
//! probabilities softmax(z). With g = 1 and w = 1 on (δ = 0, b = reciprocal rank, k = RGB), 0
//! elsewhere, s(m) is the unlearned aligned sum of reciprocal ranks (the `aligned-rr`
//! baseline, [`AlignedSpec::aligned_sum`]); training starts there and an L2 penalty pulls it
//! back there, so the student learns what to change rather than everything.
//!
//! Shapes: a sequence is W·K lists (node t·K + k), each at most `top_k` map image ids < N;
//! the map is N images with a class id each, C classes; `weights` is W × K × (2D+1) × 3.
//!
//! ```
//! use gcnloc_gcn::aligned::{AlignedSpec, Aligner, RankedSequence};
//! use gcnloc_contract::messages::Attribute;
//! let spec = AlignedSpec { attributes: vec![Attribute::Rgb], teachers: 1, window: 2, spacing_m: 0.0, top_k: 2, reach: 0 };
//! // Six map images in route order, classes 0 0 1 1 2 2.
//! let a = Aligner::new(spec.aligned_sum(), vec![0, 0, 1, 1, 2, 2], 3).unwrap();
//! // Frame 0 looks most like image 2, frame 1 like image 3: the alignment m = 2, class 1.
//! let q = RankedSequence { nodes: vec![vec![2, 5], vec![3, 0]], label: None };
//! assert_eq!(a.classify(&q).unwrap().class, 1);
//! ```

mod calibrate;
mod score;
mod spec;
#[cfg(test)]
mod tests;
mod training;

pub use calibrate::TARGET_PRECISION;
pub use score::Aligner;
pub use spec::{AlignedError, AlignedSpec, AlignedStudent, Calibration, RankedSequence, BASES};
pub use training::{map_weights, train_aligned, AlignedTraining, TrainingSet};
