//! The default student (row `student` of `gcnloc eval`): a learned alignment of image-level
//! reciprocal ranks along the map.
//!
//! Input, one view sequence of W frames × K attribute images: for each node (t, k) the
//! teacher's `top_k` nearest map images, nearest first
//! (gcnloc-teacher's `ranking::nearest_images`). Map images are in route order, so a query
//! whose first frame lies at map image m should find its frame t near map image m + t — the
//! ordered edges t → t + 1 of the sequence graph become a shift along the map. Every
//! alignment m is scored:
//!
//! ```text
//! s(m) = Σ_{t,k} Σ_{δ=−D..D} Σ_b w[t,k,δ,b] · φ_b(p_{t,k}(m + t + δ))
//! ```
//!
//! where p_{t,k}(j) is the position of map image j in node (t, k)'s list (not listed: φ = 0)
//! and φ(p) = (1/(p+1), 1/√(p+1), 1 − p/top_k) are three ways of weighing a rank. The class
//! logits are z_c = α · max_{m in class c} s(m) (the best alignment inside the class) and the
//! probabilities softmax(z). With w = 1 on (δ = 0, b = reciprocal rank, k = RGB) and 0
//! elsewhere, s(m) is the unlearned aligned sum of reciprocal ranks (the `aligned-rr`
//! baseline, [`AlignedSpec::aligned_sum`]); training starts there and an L2 penalty pulls it
//! back there, so the student learns what to change rather than everything.
//!
//! Shapes: a sequence is W·K lists (node t·K + k), each at most `top_k` map image ids < N;
//! the map is N images with a class id each, C classes; `weights` is W × K × (2D+1) × 3.
//!
//! ```
//! use gcnloc_gcn::aligned::{AlignedSpec, Aligner, RankedSequence};
//! use gcnloc_shared::messages::Attribute;
//! let spec = AlignedSpec { attributes: vec![Attribute::Rgb], window: 2, spacing_m: 0.0, top_k: 2, reach: 0 };
//! // Six map images in route order, classes 0 0 1 1 2 2.
//! let a = Aligner::new(spec.aligned_sum(), vec![0, 0, 1, 1, 2, 2], 3).unwrap();
//! // Frame 0 looks most like image 2, frame 1 like image 3: the alignment m = 2, class 1.
//! let q = RankedSequence { nodes: vec![vec![2, 5], vec![3, 0]], label: None };
//! assert_eq!(a.classify(&q).unwrap().class, 1);
//! ```

use crate::confidence::{assess, Answer};
use crate::model::Rng;
use crate::student::Prediction;
use crate::train::EpochReport;
use gcnloc_shared::bundle::BundleError;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The rank weighings φ_b.
pub const BASES: usize = 3;

/// φ(p) for a map image at position p (0 = nearest) of a `top_k` list.
fn basis(p: usize, top_k: usize) -> [f32; BASES] {
    let q = p as f32 + 1.0;
    [
        1.0 / q,
        1.0 / q.sqrt(),
        1.0 - p as f32 / top_k.max(1) as f32,
    ]
}

/// What the student reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedSpec {
    /// The attribute of each node slot of a frame, RGB first (K of them).
    pub attributes: Vec<gcnloc_shared::messages::Attribute>,
    /// W frames.
    pub window: usize,
    /// Metres between the frames of a sequence (datasets with odometry).
    pub spacing_m: f64,
    /// Nearest map images per node.
    pub top_k: usize,
    /// D: how far (in map images) a frame's match may sit from the alignment.
    pub reach: usize,
}

impl AlignedSpec {
    pub fn nodes(&self) -> usize {
        self.window * self.attributes.len()
    }

    fn offsets(&self) -> usize {
        2 * self.reach + 1
    }

    fn weight_count(&self) -> usize {
        self.nodes() * self.offsets() * BASES
    }

    fn index(&self, node: usize, offset: usize, b: usize) -> usize {
        (node * self.offsets() + offset) * BASES + b
    }

    /// The unlearned aligned sum of the RGB nodes' reciprocal ranks (`aligned-rr`), which is
    /// also where training starts.
    pub fn aligned_sum(&self) -> AlignedStudent {
        let mut weights = vec![0f32; self.weight_count()];
        let k = self.attributes.len();
        for t in 0..self.window {
            weights[self.index(t * k, self.reach, 0)] = 1.0;
        }
        AlignedStudent {
            spec: self.clone(),
            weights,
            log_scale: 0.0,
            epochs: Vec::new(),
            trained_sequences: 0,
            calibration: Calibration::default(),
        }
    }
}

/// How the student's probability is made to mean what it says, and below which it answers
/// "I don't know". Fitted on held-out map sequences only (never the query season): the map's
/// sequences drawn from changed copies of its frames that training did not use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Temperature scaling: the logits are divided by it (the NLL minimum on the held-out).
    pub temperature: f32,
    /// Below this calibrated probability the student abstains: the lowest threshold at which
    /// its held-out answers are [`TARGET_PRECISION`] precise (1 when none is).
    pub abstain_below: f32,
    /// Held-out sequences it was fitted on (0: not calibrated, temperature 1, never abstains).
    pub held_out: usize,
    /// Expected calibration error on the held-out sequences of known places, before and after.
    pub ece_before: f32,
    pub ece_after: f32,
    /// Held-out precision of the answers kept at `abstain_below` (known and unknown places),
    /// and the share of the known places answered right there.
    pub precision: f32,
    pub answered: f32,
}

/// The precision the abstention threshold is chosen for, on the held-out map sequences.
pub const TARGET_PRECISION: f64 = 0.99;

impl Default for Calibration {
    fn default() -> Self {
        Self {
            temperature: 1.0,
            abstain_below: 0.0,
            held_out: 0,
            ece_before: 0.0,
            ece_after: 0.0,
            precision: 0.0,
            answered: 1.0,
        }
    }
}

/// One view sequence as the student reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedSequence {
    /// W·K lists of map image ids, nearest first; node t·K + k is frame t, slot k.
    pub nodes: Vec<Vec<u32>>,
    pub label: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedStudent {
    pub spec: AlignedSpec,
    /// W × K × (2D+1) × 3, see the module doc.
    pub weights: Vec<f32>,
    /// ln α.
    pub log_scale: f32,
    pub epochs: Vec<EpochReport>,
    pub trained_sequences: usize,
    pub calibration: Calibration,
}

#[derive(Debug, thiserror::Error)]
pub enum AlignedError {
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("aligned student: {0}")]
    Invalid(String),
}

impl RankedSequence {
    /// The sequence an MVIL scene graph of node lists carries (the live `graph` topic): its
    /// node order is RGB nodes t = 0..W first, then each frame's K − 1 other slots
    /// (`gcnloc_shared::graph`); each value a map image id, −1 padding.
    pub fn from_mvil_graph(
        g: &gcnloc_shared::graph::SceneGraph,
        window: usize,
        slots: usize,
    ) -> Result<Self, AlignedError> {
        if g.nodes != window * slots {
            return Err(AlignedError::Invalid(format!(
                "a graph of {} nodes for W {window} × K {slots}",
                g.nodes
            )));
        }
        let list = |node: usize| -> Result<Vec<u32>, AlignedError> {
            let mut out = Vec::with_capacity(g.dim);
            for &v in &g.features[node * g.dim..(node + 1) * g.dim] {
                if v == -1.0 {
                    continue;
                }
                if !((0.0..16_777_216.0).contains(&v) && v.fract() == 0.0) {
                    return Err(AlignedError::Invalid(format!(
                        "node {node} holds {v}, not a map image id"
                    )));
                }
                out.push(v as u32);
            }
            Ok(out)
        };
        let mut nodes = Vec::with_capacity(g.nodes);
        for t in 0..window {
            nodes.push(list(t)?);
            for k in 1..slots {
                nodes.push(list(window + t * (slots - 1) + (k - 1))?);
            }
        }
        Ok(Self {
            nodes,
            label: g.label,
        })
    }
}

impl AlignedStudent {
    /// Refuses weights of the wrong count or not finite, and an empty spec.
    pub fn check(&self) -> Result<(), AlignedError> {
        let spec = &self.spec;
        if spec.window == 0 || spec.attributes.is_empty() || spec.top_k == 0 {
            return Err(AlignedError::Invalid(format!(
                "window {}, {} attributes, top_k {}: each must be at least 1",
                spec.window,
                spec.attributes.len(),
                spec.top_k
            )));
        }
        if self.weights.len() != spec.weight_count()
            || self.weights.iter().any(|w| !w.is_finite())
            || !self.log_scale.is_finite()
            || !(self.calibration.temperature.is_finite() && self.calibration.temperature > 0.0)
        {
            return Err(AlignedError::Invalid(format!(
                "{} weights, expected {} finite ones",
                self.weights.len(),
                spec.weight_count()
            )));
        }
        Ok(())
    }
}

/// A student bound to its map: ready to answer.
pub struct Aligner {
    /// Private: the scoring table below is made from its weights ([`Aligner::student`]).
    student: AlignedStudent,
    /// Class of each map image, route order.
    map_classes: Vec<u32>,
    classes: usize,
    /// The map as maximal runs of one class, in route order: (first image, end, class).
    runs: Vec<(usize, usize, u32)>,
    /// φ(p) for every position p < top_k.
    phi: Vec<[f32; BASES]>,
    /// What a map image at position p of node `node`'s list adds to s at offset o, for the
    /// student's weights ([`Aligner::contributions`]).
    table: Vec<f32>,
}

/// Per class: the best alignment's score and (when asked for: training needs it) where it
/// is.
struct Best {
    score: Vec<f32>,
    at: Vec<usize>,
}

/// Whether [`Aligner::best`] finds where each class's best alignment is, or only its score.
#[derive(Clone, Copy, PartialEq)]
enum Find {
    Score,
    ScoreAndPlace,
}

impl Aligner {
    pub fn new(
        student: AlignedStudent,
        map_classes: Vec<u32>,
        classes: usize,
    ) -> Result<Self, AlignedError> {
        student.check()?;
        if classes == 0 {
            return Err(AlignedError::Invalid("a map of no classes".into()));
        }
        if let Some(c) = map_classes.iter().find(|&&c| c as usize >= classes) {
            return Err(AlignedError::Invalid(format!(
                "a map image of class {c}, but the map has {classes} classes"
            )));
        }
        let mut runs: Vec<(usize, usize, u32)> = Vec::new();
        for (m, &c) in map_classes.iter().enumerate() {
            match runs.last_mut() {
                Some(run) if run.2 == c => run.1 = m + 1,
                _ => runs.push((m, m + 1, c)),
            }
        }
        let top_k = student.spec.top_k;
        let mut aligner = Self {
            student,
            map_classes,
            classes,
            runs,
            phi: (0..top_k).map(|p| basis(p, top_k)).collect(),
            table: Vec::new(),
        };
        aligner.table = aligner.contributions(&aligner.student.weights);
        Ok(aligner)
    }

    pub fn classes(&self) -> usize {
        self.classes
    }

    /// The student this answers with.
    pub fn student(&self) -> &AlignedStudent {
        &self.student
    }

    /// `w[node, o] · φ(p)` for every node, position p < top_k and offset o (node-major, then
    /// p, then o): the weights of one scoring, worked out once.
    fn contributions(&self, weights: &[f32]) -> Vec<f32> {
        let spec = &self.student.spec;
        let mut table = Vec::with_capacity(spec.nodes() * spec.top_k * spec.offsets());
        for node in 0..spec.nodes() {
            for phi in &self.phi {
                for o in 0..spec.offsets() {
                    let w = &weights[spec.index(node, o, 0)..][..BASES];
                    table.push(w[0] * phi[0] + w[1] * phi[1] + w[2] * phi[2]);
                }
            }
        }
        table
    }

    fn validate(&self, q: &RankedSequence) -> Result<(), AlignedError> {
        let spec = &self.student.spec;
        if q.nodes.len() != spec.nodes() {
            return Err(AlignedError::Invalid(format!(
                "a sequence of {} nodes for a student of {} (W {} × K {})",
                q.nodes.len(),
                spec.nodes(),
                spec.window,
                spec.attributes.len()
            )));
        }
        let n = self.map_classes.len();
        // The largest id of each list (a loop that vectorises), then which one.
        let out = |list: &Vec<u32>| list.iter().fold(0u32, |a, &j| a.max(j)) as usize >= n;
        if let Some(list) = q.nodes.iter().find(|l| out(l)) {
            let j = list.iter().max().copied().unwrap_or_default();
            return Err(AlignedError::Invalid(format!(
                "map image {j} in a node list, the map has {n}"
            )));
        }
        Ok(())
    }

    /// s(m) for every map image m (`table`: [`Aligner::contributions`] of the weights), then
    /// the best alignment per class: the first m of the highest score.
    fn best<L: AsRef<[u32]>>(
        &self,
        table: &[f32],
        nodes: &[L],
        s: &mut Vec<f32>,
        find: Find,
    ) -> Best {
        let spec = &self.student.spec;
        let (k, d, n) = (
            spec.attributes.len(),
            spec.reach as isize,
            self.map_classes.len(),
        );
        let (top_k, offsets) = (spec.top_k, spec.offsets());
        s.clear();
        s.resize(n, 0.0);
        let s = &mut s[..n];
        for (node, list) in nodes.iter().enumerate() {
            // m = j − t − (o − D) for offset o.
            let shift = (node / k) as isize - d;
            let row = &table[node * top_k * offsets..][..top_k * offsets];
            for (&j, w) in list.as_ref().iter().zip(row.chunks_exact(offsets)) {
                let first = j as isize - shift;
                for (o, &v) in w.iter().enumerate() {
                    // Negative m wraps to a huge index: one comparison for both ends.
                    let m = (first - o as isize) as usize;
                    if m < n {
                        s[m] += v;
                    }
                }
            }
        }
        let mut best = Best {
            score: vec![f32::NEG_INFINITY; self.classes],
            at: match find {
                Find::Score => Vec::new(),
                Find::ScoreAndPlace => vec![0; self.classes],
            },
        };
        for &(lo, hi, c) in &self.runs {
            let run = &s[lo..hi];
            let top = run_max(run);
            let c = c as usize;
            if top > best.score[c] {
                best.score[c] = top;
                if find == Find::ScoreAndPlace {
                    // The first of the highest, and its own value (0 and −0 compare equal).
                    let at = run.iter().position(|&x| x == top).unwrap_or(0);
                    best.score[c] = run[at];
                    best.at[c] = lo + at;
                }
            }
        }
        best
    }

    /// Softmax of α · best scores (a class without map images gets probability 0).
    fn probabilities(&self, log_scale: f32, best: &Best) -> Vec<f32> {
        let a = log_scale.exp();
        let top = best.score.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut p: Vec<f32> = best
            .score
            .iter()
            .map(|&v| match v.is_finite() {
                true => (a * (v - top)).exp(),
                false => 0.0,
            })
            .collect();
        let sum: f32 = p.iter().sum::<f32>().max(f32::MIN_POSITIVE);
        p.iter_mut().for_each(|x| *x /= sum);
        p
    }

    /// The calibrated class probabilities of one sequence (length C).
    pub fn probabilities_of(&self, q: &RankedSequence) -> Result<Vec<f32>, AlignedError> {
        self.calibrated(q, &mut Vec::new())
    }

    /// [`Aligner::probabilities_of`] with `s` as the score buffer.
    fn calibrated(&self, q: &RankedSequence, s: &mut Vec<f32>) -> Result<Vec<f32>, AlignedError> {
        self.validate(q)?;
        let best = self.best(&self.table, &q.nodes, s, Find::Score);
        Ok(self.probabilities(self.calibrated_log_scale(), &best))
    }

    /// ln α less ln T: the temperature divides the logits α·s.
    fn calibrated_log_scale(&self) -> f32 {
        self.student.log_scale - self.student.calibration.temperature.ln()
    }

    /// Whether the student says "I don't know" for this answer.
    pub fn abstains(&self, p: &Prediction) -> bool {
        p.probability < self.student.calibration.abstain_below
    }

    /// Fits the [`Calibration`] on held-out labelled sequences: the temperature by the least
    /// mean negative log-likelihood (golden-section search over ln T in [−4, 4]), then the
    /// abstention threshold for [`TARGET_PRECISION`].
    ///
    /// `held_out`: labelled sequences of places the map has; `unknown`: sequences of places
    /// it lacks (every answer to them is wrong), which set the threshold but not the
    /// temperature.
    pub fn calibrate(
        &self,
        held_out: &[(RankedSequence, u32)],
        unknown: &[RankedSequence],
    ) -> Result<Calibration, AlignedError> {
        if held_out.is_empty() {
            return Err(AlignedError::Invalid(
                "no held-out sequences to calibrate on".into(),
            ));
        }
        let mut scratch = Vec::new();
        let bests: Vec<(Best, u32)> = held_out
            .iter()
            .map(|(q, label)| {
                self.validate(q)?;
                let best = self.best(&self.table, &q.nodes, &mut scratch, Find::Score);
                Ok((best, *label))
            })
            .collect::<Result<_, AlignedError>>()?;
        let unknown_bests: Vec<Best> = unknown
            .iter()
            .map(|q| {
                self.validate(q)?;
                Ok(self.best(&self.table, &q.nodes, &mut scratch, Find::Score))
            })
            .collect::<Result<_, AlignedError>>()?;
        let top = |log_scale: f32, b: &Best| -> f64 {
            self.probabilities(log_scale, b)
                .into_iter()
                .fold(0f32, f32::max) as f64
        };
        let answers = |log_scale: f32| -> Vec<(f64, bool, f64)> {
            bests
                .iter()
                .map(|(b, label)| {
                    let p = self.probabilities(log_scale, b);
                    let (mut top, mut arg) = (0f32, 0usize);
                    for (c, &v) in p.iter().enumerate() {
                        if v > top {
                            (top, arg) = (v, c);
                        }
                    }
                    let nll = -(p[*label as usize].max(1e-12) as f64).ln();
                    (top as f64, arg as u32 == *label, nll)
                })
                .collect()
        };
        let nll = |ln_t: f64| -> f64 {
            let a = answers(self.student.log_scale - ln_t as f32);
            a.iter().map(|x| x.2).sum::<f64>() / a.len() as f64
        };
        let (mut lo, mut hi) = (-4.0f64, 4.0f64);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..60 {
            let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if nll(x1) <= nll(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        let ln_t = (lo + hi) / 2.0;
        // The ECE on the known places (what the temperature is fitted to); the threshold on
        // them and the unknown ones together.
        let assessed = |log_scale: f32, with_unknown: bool| {
            let mut v: Vec<Answer> = answers(log_scale)
                .iter()
                .map(|&(confidence, correct, _)| Answer {
                    correct,
                    confidence,
                    seen: true,
                })
                .collect();
            if with_unknown {
                v.extend(unknown_bests.iter().map(|b| Answer {
                    correct: false,
                    confidence: top(log_scale, b),
                    seen: false,
                }));
            }
            assess(&v)
        };
        let calibrated = self.student.log_scale - ln_t as f32;
        let before = assessed(self.student.log_scale, false);
        let after = assessed(calibrated, true);
        let after_known = assessed(calibrated, false);
        // The lowest threshold whose kept answers are precise enough (the curve runs from the
        // highest threshold down).
        let chosen = after
            .curve
            .iter()
            .rev()
            .find(|&&(_, _, precision)| precision >= TARGET_PRECISION)
            .copied();
        let (abstain_below, precision, answered) = match chosen {
            Some((t, recall, precision)) => (t as f32, precision as f32, recall as f32),
            None => (1.0, 0.0, 0.0),
        };
        Ok(Calibration {
            temperature: ln_t.exp() as f32,
            abstain_below,
            held_out: held_out.len() + unknown.len(),
            ece_before: before.ece as f32,
            ece_after: after_known.ece as f32,
            precision,
            answered,
        })
    }

    pub fn classify(&self, q: &RankedSequence) -> Result<Prediction, AlignedError> {
        Ok(Prediction::of(&self.probabilities_of(q)?))
    }

    /// [`classify`](Self::classify) for many sequences, with one score buffer for all: the
    /// same answers.
    pub fn classify_many(&self, qs: &[RankedSequence]) -> Result<Vec<Prediction>, AlignedError> {
        let mut s = Vec::new();
        qs.iter()
            .map(|q| Ok(Prediction::of(&self.calibrated(q, &mut s)?)))
            .collect()
    }

    /// Cross-entropy of one labelled sequence; adds its gradient (weights, then ln α) into
    /// `grad`. Returns (loss, whether the arg-max was right).
    /// `table`: [`Aligner::contributions`] of the weights.
    fn loss_and_gradient<L: AsRef<[u32]>>(
        &self,
        (table, log_scale): (&[f32], f32),
        nodes: &[L],
        label: u32,
        scratch: &mut Scratch,
        grad: &mut [f32],
    ) -> (f32, bool) {
        let spec = &self.student.spec;
        let best = self.best(table, nodes, &mut scratch.s, Find::ScoreAndPlace);
        let p = self.probabilities(log_scale, &best);
        let y = label as usize;
        let loss = -p[y].max(1e-12).ln();
        let right = (0..p.len()).all(|c| c == y || p[c] < p[y]);
        // Where each listed map image sits in each node's list.
        let n = self.map_classes.len();
        scratch.position.resize(nodes.len() * n, u32::MAX);
        for (node, list) in nodes.iter().enumerate() {
            for (pos, &j) in list.as_ref().iter().take(spec.top_k).enumerate() {
                scratch.position[node * n + j as usize] = pos as u32;
            }
        }
        let a = log_scale.exp();
        let (k, d) = (spec.attributes.len(), spec.reach as isize);
        let mut g_log_scale = 0.0;
        for (c, &pc) in p.iter().enumerate() {
            if !best.score[c].is_finite() {
                continue;
            }
            let dz = pc - (c == y) as u32 as f32;
            if dz.abs() < 1e-7 {
                continue;
            }
            // z_c = α · best_c, measured from the top score (which cancels in softmax).
            g_log_scale += dz * a * best.score[c];
            let m = best.at[c] as isize;
            for node in 0..nodes.len() {
                let t = (node / k) as isize;
                for o in 0..spec.offsets() {
                    let j = m + t + (o as isize - d);
                    if j < 0 || j >= n as isize {
                        continue;
                    }
                    let pos = scratch.position[node * n + j as usize];
                    if pos == u32::MAX {
                        continue;
                    }
                    let phi = &self.phi[pos as usize];
                    let at = spec.index(node, o, 0);
                    for b in 0..BASES {
                        grad[at + b] += a * dz * phi[b];
                    }
                }
            }
        }
        *grad.last_mut().expect("ln α") += g_log_scale;
        for (node, list) in nodes.iter().enumerate() {
            for &j in list.as_ref().iter().take(spec.top_k) {
                scratch.position[node * n + j as usize] = u32::MAX;
            }
        }
        (loss, right)
    }
}

/// The highest value of `v` (no NaN; −∞ when empty), in 8 lanes.
fn run_max(v: &[f32]) -> f32 {
    let mut lanes = [f32::NEG_INFINITY; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..8 {
            // A select, so that it vectorises.
            lanes[i] = if c[i] > lanes[i] { c[i] } else { lanes[i] };
        }
    }
    lanes
        .iter()
        .chain(rest)
        .fold(f32::NEG_INFINITY, |a, &b| if b > a { b } else { a })
}

#[derive(Default)]
struct Scratch {
    s: Vec<f32>,
    position: Vec<u32>,
}

/// How the student is trained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignedTraining {
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f32,
    /// λ of λ · ‖w − w₀‖² (w₀: the aligned sum), per batch.
    pub pull: f32,
    pub seed: u64,
}

impl Default for AlignedTraining {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch: 32,
            learning_rate: 0.01,
            pull: 1e-3,
            seed: 1,
        }
    }
}

/// The map's training sequences: for every map image, several versions of its K node lists
/// (as the map image itself, augmented images of it, …); each training sequence draws one
/// version per frame at random, so the student sees sequences that do not all look like the
/// map.
pub struct TrainingSet {
    /// [map image][version][slot]: a node list.
    pub versions: Vec<Vec<Vec<Vec<u32>>>>,
    /// (map images of the sequence in order, its class).
    pub sequences: Vec<(Vec<usize>, u32)>,
}

impl TrainingSet {
    /// The same sequences with only the versions in `range` of every map image.
    pub fn with_versions(&self, range: std::ops::Range<usize>) -> TrainingSet {
        TrainingSet {
            versions: self
                .versions
                .iter()
                .map(|v| v[range.clone()].to_vec())
                .collect(),
            sequences: self.sequences.clone(),
        }
    }

    /// Every sequence drawn `copies` times (each frame from a random version, seeded): the
    /// held-out sequences a calibration is fitted on.
    pub fn drawn(&self, copies: usize, seed: u64) -> Vec<(RankedSequence, u32)> {
        let mut rng = Rng::new(seed);
        (0..copies)
            .flat_map(|_| (0..self.sequences.len()).collect::<Vec<_>>())
            .map(|i| self.draw(i, &mut rng))
            .collect()
    }

    fn draw(&self, i: usize, rng: &mut Rng) -> (RankedSequence, u32) {
        let mut lists = Vec::new();
        let label = self.draw_lists(i, rng, &mut lists);
        let nodes = lists.into_iter().map(<[u32]>::to_vec).collect();
        (
            RankedSequence {
                nodes,
                label: Some(label),
            },
            label,
        )
    }

    /// Sequence `i` with one version per frame drawn, as borrowed node lists into `nodes`;
    /// returns its class.
    fn draw_lists<'a>(&'a self, i: usize, rng: &mut Rng, nodes: &mut Vec<&'a [u32]>) -> u32 {
        let (frames, label) = &self.sequences[i];
        nodes.clear();
        for &j in frames {
            let v = &self.versions[j];
            nodes.extend(v[rng.below(v.len())].iter().map(Vec::as_slice));
        }
        *label
    }
}

/// Trains from the aligned sum on `set`; `progress` sees each epoch.
pub fn train_aligned(
    spec: &AlignedSpec,
    map_classes: Vec<u32>,
    classes: usize,
    set: &TrainingSet,
    opts: &AlignedTraining,
    mut progress: impl FnMut(&EpochReport),
) -> Result<AlignedStudent, AlignedError> {
    if set.sequences.is_empty() {
        return Err(AlignedError::Invalid("no training sequences".into()));
    }
    if let Some((f, _)) = set.sequences.iter().find(|(f, _)| f.len() != spec.window) {
        return Err(AlignedError::Invalid(format!(
            "a training sequence of {} frames for a window of {}",
            f.len(),
            spec.window
        )));
    }
    let start = spec.aligned_sum();
    let w0 = start.weights.clone();
    let mut aligner = Aligner::new(start, map_classes, classes)?;
    let mut params: Vec<f32> = w0.iter().copied().chain([0.0]).collect();
    let (mut m, mut v) = (vec![0f32; params.len()], vec![0f32; params.len()]);
    let mut t = 0i32;
    let mut rng = Rng::new(opts.seed);
    let mut scratch = Scratch::default();
    let mut lists: Vec<&[u32]> = Vec::new();
    let mut order: Vec<usize> = (0..set.sequences.len()).collect();
    let mut epochs = Vec::new();
    for epoch in 0..opts.epochs {
        let began = Instant::now();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let (mut loss_sum, mut right, mut batches) = (0f32, 0usize, 0usize);
        for chunk in order.chunks(opts.batch.max(1)) {
            let mut grad = vec![0f32; params.len()];
            let mut loss = 0f32;
            let (weights, log_scale) = params.split_at(params.len() - 1);
            let table = aligner.contributions(weights);
            for &i in chunk {
                let label = set.draw_lists(i, &mut rng, &mut lists);
                let (l, r) = aligner.loss_and_gradient(
                    (&table, log_scale[0]),
                    &lists,
                    label,
                    &mut scratch,
                    &mut grad,
                );
                loss += l;
                right += r as usize;
            }
            let scale = 1.0 / chunk.len() as f32;
            grad.iter_mut().for_each(|g| *g *= scale);
            for (i, (g, w)) in grad.iter_mut().zip(&w0).enumerate() {
                *g += 2.0 * opts.pull * (params[i] - w);
            }
            loss_sum += loss * scale;
            batches += 1;
            // Adam.
            let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
            t += 1;
            let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
            for i in 0..params.len() {
                m[i] = b1 * m[i] + (1.0 - b1) * grad[i];
                v[i] = b2 * v[i] + (1.0 - b2) * grad[i] * grad[i];
                params[i] -= opts.learning_rate * (m[i] / c1) / ((v[i] / c2).sqrt() + eps);
            }
        }
        let report = EpochReport {
            epoch: epoch + 1,
            loss: loss_sum / batches.max(1) as f32,
            train_accuracy: right as f32 / order.len() as f32,
            seconds: began.elapsed().as_secs_f64(),
        };
        progress(&report);
        epochs.push(report);
    }
    let (weights, log_scale) = params.split_at(params.len() - 1);
    aligner.student.weights = weights.to_vec();
    aligner.student.log_scale = log_scale[0];
    aligner.student.epochs = epochs;
    aligner.student.trained_sequences = set.sequences.len();
    aligner.student.check()?;
    Ok(aligner.student)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(k: usize, reach: usize) -> AlignedSpec {
        AlignedSpec {
            attributes: gcnloc_shared::messages::Attribute::ALL[..k].to_vec(),
            window: 3,
            spacing_m: 0.0,
            top_k: 4,
            reach,
        }
    }

    /// A sequence whose frame t sees image `start + t` first, then distractors.
    fn sequence(start: u32, k: usize, n: u32) -> RankedSequence {
        let mut nodes = Vec::new();
        for t in 0..3 {
            for slot in 0..k as u32 {
                let j = start + t;
                nodes.push(vec![j, (j + 7 + slot) % n, (j + 13) % n]);
            }
        }
        RankedSequence { nodes, label: None }
    }

    #[test]
    fn the_aligned_sum_scores_worked_out_on_paper() {
        // 8 images, classes 0 0 0 0 1 1 1 1; RGB only, no reach.
        let s = spec(1, 0);
        let a = Aligner::new(s.aligned_sum(), vec![0, 0, 0, 0, 1, 1, 1, 1], 2).unwrap();
        // Frame 0 lists [4, 0], frame 1 [1, 5], frame 2 [6, 2].
        let q = RankedSequence {
            nodes: vec![vec![4, 0], vec![1, 5], vec![6, 2]],
            label: None,
        };
        let best = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::ScoreAndPlace);
        // s(4) = 1 (frame 0 at 4) + ½ (frame 1 sees 5) + 1 (frame 2 sees 6) = 2.5.
        // s(0) = ½ + 1 + ½ = 2.
        assert_eq!(best.score, [2.0, 2.5]);
        assert_eq!(best.at, [0, 4]);
        assert_eq!(a.classify(&q).unwrap().class, 1);
    }

    /// s(m) and each class's first best alignment, by the definition (the module doc): one
    /// image at a time, φ worked out each time, one scan of the map.
    fn scores_by_definition(a: &Aligner, q: &RankedSequence) -> (Vec<f32>, Vec<usize>) {
        let spec = &a.student.spec;
        let n = a.map_classes.len() as isize;
        let mut s = vec![0f32; n as usize];
        for (node, list) in q.nodes.iter().enumerate() {
            let t = (node / spec.attributes.len()) as isize;
            for (p, &j) in list.iter().take(spec.top_k).enumerate() {
                let phi = basis(p, spec.top_k);
                for o in 0..spec.offsets() {
                    let m = j as isize - t - (o as isize - spec.reach as isize);
                    if (0..n).contains(&m) {
                        let w = &a.student.weights[spec.index(node, o, 0)..];
                        s[m as usize] += w[0] * phi[0] + w[1] * phi[1] + w[2] * phi[2];
                    }
                }
            }
        }
        let (mut score, mut at) = (vec![f32::NEG_INFINITY; a.classes], vec![0; a.classes]);
        for (m, (&v, &c)) in s.iter().zip(&a.map_classes).enumerate() {
            if v > score[c as usize] {
                (score[c as usize], at[c as usize]) = (v, m);
            }
        }
        (score, at)
    }

    #[test]
    fn scores_equal_the_definition_bit_for_bit() {
        let n = 90u32;
        // Classes in runs, one class coming back later, one without images.
        let classes: Vec<u32> = (0..n)
            .map(|j| if j % 17 == 3 { 5 } else { j / 20 })
            .collect();
        for reach in [0, 2] {
            let mut student = spec(2, reach).aligned_sum();
            let mut rng = Rng::new(8 + reach as u64);
            student
                .weights
                .iter_mut()
                .for_each(|w| *w += rng.unit() as f32 - 0.5);
            let a = Aligner::new(student, classes.clone(), 7).unwrap();
            for start in 0..40 {
                let mut q = sequence(start * 2, 2, n);
                q.nodes[1].push(rng.below(n as usize) as u32);
                let (score, at) = scores_by_definition(&a, &q);
                let best = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::ScoreAndPlace);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&best.score),
                    bits(&score),
                    "reach {reach}, start {start}"
                );
                assert_eq!(best.at, at, "reach {reach}, start {start}");
                let only = a.best(&a.table, &q.nodes, &mut Vec::new(), Find::Score);
                assert_eq!(only.score, score);
                assert!(score[6] == f32::NEG_INFINITY && score[5].is_finite());
            }
        }
    }

    #[test]
    fn many_sequences_at_once_get_the_answers_of_one_at_a_time() {
        let n = 30u32;
        let mut student = spec(2, 1).aligned_sum();
        let mut rng = Rng::new(4);
        student
            .weights
            .iter_mut()
            .for_each(|w| *w += rng.unit() as f32 - 0.5);
        let a = Aligner::new(student, (0..n).map(|j| j / 6).collect(), 5).unwrap();
        let qs: Vec<RankedSequence> = (0..12).map(|i| sequence(i * 2, 2, n)).collect();
        let many = a.classify_many(&qs).unwrap();
        let one: Vec<Prediction> = qs.iter().map(|q| a.classify(q).unwrap()).collect();
        assert_eq!(many, one);
        assert!(many.iter().any(|p| p.class != many[0].class), "{many:?}");
        let mut bad = qs.clone();
        bad[5].nodes.pop();
        assert!(a
            .classify_many(&bad)
            .unwrap_err()
            .to_string()
            .contains("5 nodes"));
        assert!(Aligner::new(spec(1, 0).aligned_sum(), vec![], 0).is_err());
    }

    #[test]
    fn bad_sequences_are_refused_by_name() {
        let a = Aligner::new(spec(1, 1).aligned_sum(), vec![0; 5], 1).unwrap();
        let e = a
            .classify(&RankedSequence {
                nodes: vec![vec![0]; 2],
                label: None,
            })
            .unwrap_err();
        assert!(e.to_string().contains("2 nodes"), "{e}");
        let e = a
            .classify(&RankedSequence {
                nodes: vec![vec![9]; 3],
                label: None,
            })
            .unwrap_err();
        assert!(e.to_string().contains("map image 9"), "{e}");
        assert!(Aligner::new(spec(1, 1).aligned_sum(), vec![3], 2).is_err());
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let s = spec(2, 1);
        let n = 20u32;
        let classes: Vec<u32> = (0..n).map(|j| j / 5).collect();
        let mut student = s.aligned_sum();
        let mut rng = Rng::new(3);
        for w in &mut student.weights {
            *w += rng.unit() as f32 * 0.5;
        }
        student.log_scale = 0.3;
        let a = Aligner::new(student.clone(), classes, 4).unwrap();
        let q = sequence(6, 2, n);
        let params: Vec<f32> = student
            .weights
            .iter()
            .copied()
            .chain([student.log_scale])
            .collect();
        let loss_and_gradient = |p: &[f32], grad: &mut [f32]| {
            let (w, log_scale) = p.split_at(p.len() - 1);
            let table = a.contributions(w);
            let scratch = &mut Scratch::default();
            a.loss_and_gradient((&table, log_scale[0]), &q.nodes, 3, scratch, grad)
        };
        let mut grad = vec![0f32; params.len()];
        loss_and_gradient(&params, &mut grad);
        let loss = |p: &[f32]| loss_and_gradient(p, &mut vec![0f32; p.len()]).0 as f64;
        let h = 1e-2f32;
        let mut checked = 0;
        for i in 0..params.len() {
            let (mut up, mut down) = (params.clone(), params.clone());
            up[i] += h;
            down[i] -= h;
            let numeric = (loss(&up) - loss(&down)) / (2.0 * h as f64);
            assert!(
                (numeric - grad[i] as f64).abs() < 2e-3 + 0.02 * numeric.abs(),
                "parameter {i}: numeric {numeric}, analytic {}",
                grad[i]
            );
            checked += (grad[i] != 0.0) as usize;
        }
        assert!(
            checked > 10,
            "only {checked} non-zero gradients were checked"
        );
    }

    #[test]
    fn training_learns_an_attribute_the_sum_ignores() {
        // Slot 0 (the sum's) points at a wrong place; slot 1 at the right one: training must
        // learn to trust slot 1, which the aligned sum cannot.
        let s = spec(2, 0);
        let n = 40usize;
        let classes: Vec<u32> = (0..n as u32).map(|j| j / 5).collect();
        let mut versions = Vec::new();
        for j in 0..n {
            let wrong = ((j + 17) % n) as u32;
            versions.push(vec![vec![vec![wrong], vec![j as u32]]]);
        }
        let sequences: Vec<(Vec<usize>, u32)> = (0..n - 3)
            .filter(|&j| classes[j] == classes[j + 2])
            .map(|j| ((j..j + 3).collect(), classes[j]))
            .collect();
        let set = TrainingSet {
            versions,
            sequences,
        };
        let opts = AlignedTraining {
            epochs: 30,
            pull: 0.0,
            ..Default::default()
        };
        let before = Aligner::new(s.aligned_sum(), classes.clone(), 8).unwrap();
        let student = train_aligned(&s, classes.clone(), 8, &set, &opts, |_| {}).unwrap();
        let after = Aligner::new(student, classes, 8).unwrap();
        let accuracy = |a: &Aligner| {
            let mut rng = Rng::new(1);
            (0..set.sequences.len())
                .filter(|&i| {
                    let (q, y) = set.draw(i, &mut rng);
                    a.classify(&q).unwrap().class == y
                })
                .count() as f64
                / set.sequences.len() as f64
        };
        assert!(accuracy(&before) < 0.2, "the sum: {}", accuracy(&before));
        assert!(accuracy(&after) > 0.9, "trained: {}", accuracy(&after));
        let stored = crate::student::StoredStudent::Aligned(after.student.clone());
        let back = crate::student::StoredStudent::from_bytes(&stored.to_bytes().unwrap());
        assert_eq!(back.unwrap(), stored);
    }
}
