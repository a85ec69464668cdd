//! The aligned student bound to its map: every alignment of a sequence scored, the best per
//! class, and the class probabilities.

use super::spec::{basis, AlignedError, AlignedStudent, RankedSequence, BASES};
use crate::prediction::Prediction;

/// A student bound to its map: ready to answer.
pub struct Aligner {
    /// Private: the scoring table below is made from its weights ([`Aligner::student`]).
    pub(super) student: AlignedStudent,
    /// Class of each map image, route order.
    pub(super) map_classes: Vec<u32>,
    pub(super) classes: usize,
    /// The map as maximal runs of one class, in route order: (first image, end, class).
    pub(super) runs: Vec<(usize, usize, u32)>,
    /// φ(p) for every position p < top_k.
    pub(super) phi: Vec<[f32; BASES]>,
    /// What a map image at position p of node `node`'s list adds to s at offset o, for the
    /// student's weights ([`Aligner::contributions`]).
    pub(super) table: Vec<f32>,
    /// How much each map image counts (the student's `map_weights`, or 1 each).
    pub(super) map_weight: Vec<f32>,
}

/// Per class: the best alignment's score and (when asked for: training needs it) where it
/// is.
pub(super) struct Best {
    pub(super) score: Vec<f32>,
    pub(super) at: Vec<usize>,
}

/// Whether [`Aligner::best`] finds where each class's best alignment is, or only its score.
#[derive(Clone, Copy, PartialEq)]
pub(super) enum Find {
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
            map_weight: Vec::new(),
        };
        let (weights, n) = (&aligner.student.map_weights, aligner.map_classes.len());
        if !(weights.is_empty() || weights.len() == n)
            || weights.iter().any(|w| !(w.is_finite() && *w > 0.0))
        {
            return Err(AlignedError::Invalid(format!(
                "{} map weights for a map of {n} images (positive and finite, or none)",
                weights.len()
            )));
        }
        aligner.map_weight = match weights.is_empty() {
            true => vec![1.0; n],
            false => weights.clone(),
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
    pub(super) fn contributions(&self, weights: &[f32]) -> Vec<f32> {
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

    pub(super) fn validate(&self, q: &RankedSequence) -> Result<(), AlignedError> {
        let spec = &self.student.spec;
        if q.nodes.len() != spec.nodes() {
            return Err(AlignedError::Invalid(format!(
                "a sequence of {} nodes for a student of {} (W {} × K {})",
                q.nodes.len(),
                spec.nodes(),
                spec.window,
                spec.slots()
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
    pub(super) fn best<L: AsRef<[u32]>>(
        &self,
        table: &[f32],
        nodes: &[L],
        s: &mut Vec<f32>,
        find: Find,
    ) -> Best {
        let spec = &self.student.spec;
        let (k, d, n) = (spec.slots(), spec.reach as isize, self.map_classes.len());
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
                let weight = self.map_weight[j as usize];
                for (o, &v) in w.iter().enumerate() {
                    // Negative m wraps to a huge index: one comparison for both ends.
                    let m = (first - o as isize) as usize;
                    if m < n {
                        s[m] += v * weight;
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
    pub(super) fn probabilities(&self, log_scale: f32, best: &Best) -> Vec<f32> {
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
    pub(super) fn calibrated(
        &self,
        q: &RankedSequence,
        s: &mut Vec<f32>,
    ) -> Result<Vec<f32>, AlignedError> {
        self.validate(q)?;
        let best = self.best(&self.table, &q.nodes, s, Find::Score);
        Ok(self.probabilities(self.calibrated_log_scale(), &best))
    }

    /// ln α less ln T: the temperature divides the logits α·s.
    pub(super) fn calibrated_log_scale(&self) -> f32 {
        self.student.log_scale - self.student.calibration.temperature.ln()
    }

    /// Whether the student says "I don't know" for this answer.
    pub fn abstains(&self, p: &Prediction) -> bool {
        p.probability < self.student.calibration.abstain_below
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
}

/// The highest value of `v` (no NaN; −∞ when empty), in 8 lanes.
pub(super) fn run_max(v: &[f32]) -> f32 {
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
