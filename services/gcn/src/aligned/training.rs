//! Training the aligned student: from the aligned sum, by cross-entropy on the map's training
//! sequences (each drawing one version of every frame's node lists), with a pull back to the
//! sum.

use super::score::Find;
use super::spec::{AlignedError, AlignedSpec, AlignedStudent, RankedSequence, BASES};
use super::Aligner;
use crate::model::Rng;
use crate::train::EpochReport;
use std::time::Instant;

impl Aligner {
    /// Cross-entropy of one labelled sequence; adds its gradient (weights, then ln α) into
    /// `grad`. Returns (loss, whether the arg-max was right).
    /// `table`: [`Aligner::contributions`] of the weights.
    pub(super) fn loss_and_gradient<L: AsRef<[u32]>>(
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
        let (k, d) = (spec.slots(), spec.reach as isize);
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
                    let weight = self.map_weight[j as usize];
                    for b in 0..BASES {
                        grad[at + b] += a * dz * phi[b] * weight;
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

#[derive(Default)]
pub(super) struct Scratch {
    pub(super) s: Vec<f32>,
    pub(super) position: Vec<u32>,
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
    /// The power of the map-side normalisation of hubness ([`map_weights`]; 0: none).
    pub hub_power: f32,
}

impl Default for AlignedTraining {
    fn default() -> Self {
        Self {
            epochs: 10,
            batch: 32,
            learning_rate: 0.01,
            pull: 1e-3,
            seed: 1,
            // Chosen by route folds on the Nordland halves (docs/results.md): 0.25 of 0,
            // 0.25, 0.5 and 1.
            hub_power: 0.25,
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

    /// The same map images with only the sequences whose class `keep` keeps: a route fold's
    /// training set, which never shows the student the fold's places.
    pub fn of_classes(&self, keep: impl Fn(u32) -> bool) -> TrainingSet {
        TrainingSet {
            versions: self.versions.clone(),
            sequences: self
                .sequences
                .iter()
                .filter(|(_, c)| keep(*c))
                .cloned()
                .collect(),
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

    pub(super) fn draw(&self, i: usize, rng: &mut Rng) -> (RankedSequence, u32) {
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
    pub(super) fn draw_lists<'a>(
        &'a self,
        i: usize,
        rng: &mut Rng,
        nodes: &mut Vec<&'a [u32]>,
    ) -> u32 {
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
/// The student's [`AlignedStudent::map_weights`]: how often each of the `n` map images is in
/// the training set's node lists (every version of every map image's lists, the first
/// `top_k`: the map ranked against itself and its changed copies, nothing of a query),
/// `(mean / count)^power`, a count below a tenth of the mean counted as a tenth. Power 0:
/// none (all 1).
pub fn map_weights(set: &TrainingSet, n: usize, top_k: usize, power: f32) -> Vec<f32> {
    if power == 0.0 || n == 0 {
        return Vec::new();
    }
    let mut count = vec![0f32; n];
    for list in set.versions.iter().flatten().flatten() {
        for &j in list.iter().take(top_k) {
            if let Some(c) = count.get_mut(j as usize) {
                *c += 1.0;
            }
        }
    }
    let mean = (count.iter().sum::<f32>() / n as f32).max(f32::MIN_POSITIVE);
    count
        .iter()
        .map(|&c| (mean / c.max(mean * 0.1)).powf(power))
        .collect()
}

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
    let mut start = spec.aligned_sum();
    start.map_weights = map_weights(set, map_classes.len(), spec.top_k, opts.hub_power);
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
