//! Training the student: Adam (lr 1e-3 by default), mini-batches of 32 graphs, shuffled per
//! epoch from the seed. With `threads` > 1 a batch is split into that many contiguous parts
//! whose gradients are computed in parallel and summed in a fixed order, so a run is
//! deterministic for a (seed, threads) pair.

use crate::model::{loss_and_gradient, Batch, Config, Params, Rng};
use gcnloc_contract::graph::SceneGraph;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainOptions {
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f32,
    pub seed: u64,
    pub threads: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            epochs: 5,
            batch: 32,
            learning_rate: 1e-3,
            seed: 1,
            threads: 2,
        }
    }
}

/// One epoch's figures.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpochReport {
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub loss: f32,
    /// Share of training graphs the arg-max got right during the epoch.
    pub train_accuracy: f32,
    pub seconds: f64,
}

/// Where training is, for a progress bar.
#[derive(Debug, Clone, Copy)]
pub enum Progress {
    Batch {
        epoch: usize,
        done: usize,
        total: usize,
    },
    Epoch(EpochReport),
}

/// Adam's moments.
struct Adam {
    m: Params<f32>,
    v: Params<f32>,
    t: i32,
}

impl Adam {
    fn step(&mut self, p: &mut Params<f32>, g: &Params<f32>, lr: f32) {
        let (b1, b2, eps) = (0.9f32, 0.999f32, 1e-8f32);
        self.t += 1;
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        for (((p, g), m), v) in p
            .slices_mut()
            .into_iter()
            .zip(g.slices())
            .zip(self.m.slices_mut())
            .zip(self.v.slices_mut())
        {
            for i in 0..p.len() {
                m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                p[i] -= lr * (m[i] / c1) / ((v[i] / c2).sqrt() + eps);
            }
        }
    }
}

/// The loss, gradient and correct count of one batch, split over `threads`.
fn batch_gradient(
    p: &Params<f32>,
    cfg: &Config,
    graphs: &[&SceneGraph],
    threads: usize,
) -> (f32, Params<f32>, usize) {
    let labelled = graphs.iter().filter(|g| g.label.is_some()).count().max(1) as f32;
    let part = |gs: &[&SceneGraph]| {
        let w = gs.iter().filter(|g| g.label.is_some()).count() as f32 / labelled;
        loss_and_gradient(p, cfg, &Batch::<f32>::new(gs, cfg.self_loops), w)
    };
    let threads = threads.clamp(1, graphs.len().max(1));
    if threads == 1 {
        return part(graphs);
    }
    let size = graphs.len().div_ceil(threads);
    let results: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = graphs
            .chunks(size)
            .map(|chunk| s.spawn(move || part(chunk)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a gradient thread panicked"))
            .collect()
    });
    let mut it = results.into_iter();
    let (mut loss, mut grad, mut correct) = it.next().expect("at least one part");
    for (l, g, k) in it {
        loss += l;
        grad.add(&g);
        correct += k;
    }
    (loss, grad, correct)
}

/// Trains a new student of architecture `cfg` on `graphs` (each labelled, of feature size
/// `cfg.input`), reporting progress; returns the weights and one report per epoch.
pub fn train(
    cfg: &Config,
    graphs: &[SceneGraph],
    opts: &TrainOptions,
    progress: &mut dyn FnMut(Progress),
) -> (Params<f32>, Vec<EpochReport>) {
    let mut params = Params::<f32>::init(cfg, opts.seed);
    let mut adam = Adam {
        m: params.zeros_like(),
        v: params.zeros_like(),
        t: 0,
    };
    let mut rng = Rng::new(opts.seed ^ 0x5EED);
    let mut order: Vec<usize> = (0..graphs.len()).collect();
    let batch = opts.batch.max(1);
    let total = graphs.len().div_ceil(batch);
    let mut reports = Vec::new();
    for epoch in 1..=opts.epochs {
        let start = Instant::now();
        // Fisher–Yates.
        for i in (1..order.len()).rev() {
            order.swap(i, rng.below(i + 1));
        }
        let (mut loss_sum, mut correct, mut seen) = (0f64, 0usize, 0usize);
        for (done, idx) in order.chunks(batch).enumerate() {
            let gs: Vec<&SceneGraph> = idx.iter().map(|&i| &graphs[i]).collect();
            let (loss, grad, k) = batch_gradient(&params, cfg, &gs, opts.threads);
            adam.step(&mut params, &grad, opts.learning_rate);
            loss_sum += loss as f64;
            correct += k;
            seen += gs.iter().filter(|g| g.label.is_some()).count();
            progress(Progress::Batch {
                epoch,
                done: done + 1,
                total,
            });
        }
        let report = EpochReport {
            epoch,
            loss: (loss_sum / total.max(1) as f64) as f32,
            train_accuracy: correct as f32 / seen.max(1) as f32,
            seconds: start.elapsed().as_secs_f64(),
        };
        progress(Progress::Epoch(report));
        reports.push(report);
    }
    (params, reports)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::predict;

    /// Eight 3-node graphs in four classes, told apart only by which node feature is hot.
    fn tiny_set() -> Vec<SceneGraph> {
        (0..8)
            .map(|i| {
                let class = i % 4;
                let mut features = vec![0.1f32; 3 * 4];
                features[(i % 3) * 4 + class] = 1.0;
                SceneGraph {
                    nodes: 3,
                    dim: 4,
                    features,
                    edges: vec![(0, 1), (1, 2)],
                    label: Some(class as u32),
                }
            })
            .collect()
    }

    #[test]
    fn overfits_a_tiny_training_set() {
        let cfg = Config {
            input: 4,
            hidden: 16,
            classes: 4,
            self_loops: true,
            bias: false,
            normalise: false,
        };
        let set = tiny_set();
        let opts = TrainOptions {
            epochs: 150,
            batch: 4,
            learning_rate: 1e-2,
            seed: 2,
            threads: 2,
        };
        let (p, reports) = train(&cfg, &set, &opts, &mut |_| {});
        assert!(
            reports.last().unwrap().loss < reports[0].loss / 10.0,
            "{reports:?}"
        );
        let refs: Vec<&SceneGraph> = set.iter().collect();
        let probs = predict(&p, &cfg, &Batch::<f32>::new(&refs, true));
        for (b, g) in set.iter().enumerate() {
            let best = (0..4)
                .max_by(|&i, &j| probs[(i, b)].total_cmp(&probs[(j, b)]))
                .unwrap();
            assert_eq!(best as u32, g.label.unwrap(), "graph {b}");
        }
    }

    #[test]
    fn training_is_deterministic_for_a_seed() {
        let cfg = Config {
            input: 4,
            hidden: 8,
            classes: 4,
            self_loops: false,
            bias: true,
            normalise: false,
        };
        let set = tiny_set();
        let opts = TrainOptions {
            epochs: 3,
            batch: 3,
            ..TrainOptions::default()
        };
        let a = train(&cfg, &set, &opts, &mut |_| {}).0;
        let b = train(&cfg, &set, &opts, &mut |_| {}).0;
        assert_eq!(a, b);
        let other = TrainOptions { seed: 9, ..opts };
        assert_ne!(a, train(&cfg, &set, &other, &mut |_| {}).0);
    }
}
