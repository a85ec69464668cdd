//! The student network (docs/method.md §6), forward and backward by hand.
//!
//! Two graph-convolution layers `h_v' = ReLU(W · Σ_{u ∈ N(v) ∪ {v}} h_u [+ b])`, a mean
//! readout over each graph's nodes, and a fully connected layer (with bias) to C logits;
//! softmax cross-entropy. The authors' code's variant — neighbours without the node itself,
//! biases in the graph layers — is [`Config::self_loops`] = false, [`Config::bias`] = true.
//!
//! A batch of graphs is one block-diagonal adjacency over all their nodes ([`Batch`]): each
//! layer is one sparse aggregation (a sum of neighbour columns) plus one dense matrix
//! product over the whole batch. Activations are stored feature × node (column-major: a
//! node's features are contiguous), so a layer is `Z = W · S` with S the aggregated input.
//!
//! Written as layers, each with its forward and backward pass: [`GraphConv`] (aggregate,
//! multiply, bias), the ReLU and mean readout, and [`Linear`] (the output layer); `forward`
//! and [`loss_and_gradient`] chain them, and the gradient check below tests the chain.
//!
//! Generic over the float type: the gradient check runs in f64, training and inference in f32.

use gcnloc_contract::graph::SceneGraph;
use nalgebra::{DMatrix, DVector, RealField};
use serde::{Deserialize, Serialize};

/// The architecture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Config {
    /// Node feature size (C for rank vectors, D for raw descriptors).
    pub input: usize,
    /// Width of both graph layers (paper: 256).
    pub hidden: usize,
    /// Output classes C.
    pub classes: usize,
    /// Sum over the node itself too (the paper's equation); false: neighbours only (the
    /// authors' code).
    pub self_loops: bool,
    /// Biases in the graph layers (the authors' code); the output layer always has one.
    pub bias: bool,
    /// Standardise each node's input vector (mean 0, standard deviation 1) before the first
    /// layer — an input-feature normalisation tried against the raw reciprocal ranks.
    pub normalise: bool,
}

/// A graph-convolution layer: `Z = W · (A H) [+ b]`, A the batch's adjacency (with
/// self-loops as the config says). `w`: out × in. The ReLU is the next stage's.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphConv<T: RealField + Copy> {
    pub w: DMatrix<T>,
    pub b: DVector<T>,
}

/// What a graph layer's forward pass keeps for its backward pass.
struct ConvCache<T: RealField + Copy> {
    /// The aggregated input `A H`.
    s: DMatrix<T>,
    /// The output before its ReLU.
    z: DMatrix<T>,
}

impl<T: RealField + Copy> GraphConv<T> {
    fn forward(&self, batch: &Batch<T>, h: &DMatrix<T>, bias: bool) -> ConvCache<T> {
        let mut s = DMatrix::zeros(h.nrows(), batch.nodes());
        batch.aggregate(h, &mut s);
        let mut z = matmul(&self.w, &s);
        if bias {
            add_bias(&mut z, &self.b);
        }
        ConvCache { s, z }
    }

    /// From `dz` = dL/dZ: the layer's gradient and, with `input_grad`, dL/dH (A is
    /// symmetric, so aggregating again is multiplying by Aᵀ).
    fn backward(
        &self,
        batch: &Batch<T>,
        cache: &ConvCache<T>,
        dz: &DMatrix<T>,
        bias: bool,
        input_grad: bool,
    ) -> (Self, Option<DMatrix<T>>) {
        let w = matmul(dz, &cache.s.transpose());
        let b = match bias {
            true => dz.column_sum(),
            false => DVector::zeros(self.b.len()),
        };
        let dh = input_grad.then(|| {
            let ds = matmul(&self.w.transpose(), dz);
            let mut dh = DMatrix::zeros(ds.nrows(), batch.nodes());
            batch.aggregate(&ds, &mut dh);
            dh
        });
        (Self { w, b }, dh)
    }
}

/// A fully connected layer with bias: `Y = W X + b`. `w`: out × in.
#[derive(Debug, Clone, PartialEq)]
pub struct Linear<T: RealField + Copy> {
    pub w: DMatrix<T>,
    pub b: DVector<T>,
}

impl<T: RealField + Copy> Linear<T> {
    fn forward(&self, x: &DMatrix<T>) -> DMatrix<T> {
        let mut y = &self.w * x;
        add_bias(&mut y, &self.b);
        y
    }

    /// From `dy` = dL/dY and the forward input `x`: the layer's gradient and dL/dX.
    fn backward(&self, x: &DMatrix<T>, dy: &DMatrix<T>) -> (Self, DMatrix<T>) {
        let grad = Self {
            w: dy * x.transpose(),
            b: dy.column_sum(),
        };
        (grad, self.w.transpose() * dy)
    }
}

/// The weights: two graph layers (hidden × input, hidden × hidden) and the output layer
/// (classes × hidden).
#[derive(Debug, Clone, PartialEq)]
pub struct Params<T: RealField + Copy> {
    pub conv1: GraphConv<T>,
    pub conv2: GraphConv<T>,
    pub out: Linear<T>,
}

pub use gcnloc_truth::rng::Rng;

fn c<T: RealField + Copy>(v: f64) -> T {
    nalgebra::convert(v)
}

impl<T: RealField + Copy> Params<T> {
    /// Glorot-uniform weights, zero biases, from `seed`.
    pub fn init(cfg: &Config, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let mut glorot = |rows: usize, cols: usize| {
            let a = (6.0 / (rows + cols) as f64).sqrt();
            DMatrix::from_fn(rows, cols, |_, _| c::<T>((rng.unit() * 2.0 - 1.0) * a))
        };
        let w1 = glorot(cfg.hidden, cfg.input);
        let w2 = glorot(cfg.hidden, cfg.hidden);
        let wf = glorot(cfg.classes, cfg.hidden);
        Self {
            conv1: GraphConv {
                w: w1,
                b: DVector::zeros(cfg.hidden),
            },
            conv2: GraphConv {
                w: w2,
                b: DVector::zeros(cfg.hidden),
            },
            out: Linear {
                w: wf,
                b: DVector::zeros(cfg.classes),
            },
        }
    }

    /// The same shapes, all zeros (Adam's moments).
    pub fn zeros_like(&self) -> Self {
        let mut z = self.clone();
        z.slices_mut().into_iter().for_each(|s| s.fill(T::zero()));
        z
    }

    /// Every parameter array, in a fixed order (w1, b1, w2, b2, wf, bf: how a stored
    /// student lists them).
    pub fn slices(&self) -> [&[T]; 6] {
        [
            self.conv1.w.as_slice(),
            self.conv1.b.as_slice(),
            self.conv2.w.as_slice(),
            self.conv2.b.as_slice(),
            self.out.w.as_slice(),
            self.out.b.as_slice(),
        ]
    }

    pub fn slices_mut(&mut self) -> [&mut [T]; 6] {
        [
            self.conv1.w.as_mut_slice(),
            self.conv1.b.as_mut_slice(),
            self.conv2.w.as_mut_slice(),
            self.conv2.b.as_mut_slice(),
            self.out.w.as_mut_slice(),
            self.out.b.as_mut_slice(),
        ]
    }

    /// `self += other` (summing the gradients of sub-batches).
    pub fn add(&mut self, other: &Self) {
        for (a, b) in self.slices_mut().into_iter().zip(other.slices()) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += *y);
        }
    }
}

/// Graphs stacked into one block-diagonal batch.
#[derive(Debug, Clone)]
pub struct Batch<T: RealField + Copy> {
    /// input × nodes: column v is node v's features.
    pub x: DMatrix<T>,
    /// CSR adjacency: the nodes summed into node v are `neighbours[offsets[v]..offsets[v+1]]`
    /// (itself included when the config has self-loops). Symmetric.
    offsets: Vec<usize>,
    neighbours: Vec<u32>,
    /// Node range of graph b: `starts[b]..starts[b + 1]`.
    starts: Vec<usize>,
    pub labels: Vec<Option<u32>>,
}

impl<T: RealField + Copy> Batch<T> {
    /// Stacks `graphs` (all of feature size `input`; the caller validated them).
    pub fn new(graphs: &[&SceneGraph], self_loops: bool) -> Self {
        let total: usize = graphs.iter().map(|g| g.nodes).sum();
        let input = graphs.first().map_or(0, |g| g.dim);
        let mut x = DMatrix::zeros(input, total);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); total];
        let mut starts = Vec::with_capacity(graphs.len() + 1);
        let mut base = 0usize;
        for g in graphs {
            assert_eq!(
                g.dim, input,
                "every graph of a batch has the same feature size"
            );
            starts.push(base);
            for v in 0..g.nodes {
                for (dst, src) in x
                    .column_mut(base + v)
                    .iter_mut()
                    .zip(&g.features[v * g.dim..(v + 1) * g.dim])
                {
                    *dst = c(*src as f64);
                }
                if self_loops {
                    lists[base + v].push((base + v) as u32);
                }
            }
            for &(a, b) in &g.edges {
                let (a, b) = (base + a as usize, base + b as usize);
                lists[a].push(b as u32);
                lists[b].push(a as u32);
            }
            base += g.nodes;
        }
        starts.push(base);
        let mut offsets = Vec::with_capacity(total + 1);
        let mut neighbours = Vec::new();
        offsets.push(0);
        for mut l in lists {
            l.sort_unstable();
            neighbours.extend(l);
            offsets.push(neighbours.len());
        }
        Self {
            x,
            offsets,
            neighbours,
            starts,
            labels: graphs.iter().map(|g| g.label).collect(),
        }
    }

    pub fn graphs(&self) -> usize {
        self.starts.len() - 1
    }

    pub fn nodes(&self) -> usize {
        self.x.ncols()
    }

    /// `out[:, v] = Σ_{u ∈ N(v)} h[:, u]` (the adjacency is symmetric, so this is also its
    /// transpose, as the backward pass needs).
    fn aggregate(&self, h: &DMatrix<T>, out: &mut DMatrix<T>) {
        let rows = h.nrows();
        let src = h.as_slice();
        let dst = out.as_mut_slice();
        for v in 0..self.nodes() {
            let o = &mut dst[v * rows..(v + 1) * rows];
            o.fill(T::zero());
            for &u in &self.neighbours[self.offsets[v]..self.offsets[v + 1]] {
                let s = &src[u as usize * rows..(u as usize + 1) * rows];
                o.iter_mut().zip(s).for_each(|(a, b)| *a += *b);
            }
        }
    }
}

/// What the forward pass keeps for the backward pass.
struct Cache<T: RealField + Copy> {
    conv1: ConvCache<T>,
    conv2: ConvCache<T>,
    /// hidden × graphs: the mean readout.
    g: DMatrix<T>,
    /// classes × graphs.
    logits: DMatrix<T>,
}

/// `a · b`: through [`crate::kernel`] for f32 products it takes, nalgebra otherwise.
fn matmul<T: RealField + Copy>(a: &DMatrix<T>, b: &DMatrix<T>) -> DMatrix<T> {
    use std::any::Any;
    let (m, k, n) = (a.nrows(), a.ncols(), b.ncols());
    if crate::kernel::applies(m) {
        if let (Some(a32), Some(b32)) = (
            (a as &dyn Any).downcast_ref::<DMatrix<f32>>(),
            (b as &dyn Any).downcast_ref::<DMatrix<f32>>(),
        ) {
            let mut c = DMatrix::<T>::zeros(m, n);
            let c32 = (&mut c as &mut dyn Any)
                .downcast_mut::<DMatrix<f32>>()
                .expect("T is f32");
            crate::kernel::gemm(m, k, n, a32.as_slice(), b32.as_slice(), c32.as_mut_slice());
            return c;
        }
    }
    a * b
}

fn relu<T: RealField + Copy>(z: &DMatrix<T>) -> DMatrix<T> {
    z.map(|v| if v > T::zero() { v } else { T::zero() })
}

fn add_bias<T: RealField + Copy>(z: &mut DMatrix<T>, b: &DVector<T>) {
    for mut col in z.column_iter_mut() {
        col += b;
    }
}

/// Each column shifted to mean 0 and scaled to standard deviation 1 (a constant column
/// becomes zeros).
fn standardised<T: RealField + Copy>(x: &DMatrix<T>) -> DMatrix<T> {
    let mut out = x.clone();
    let d = c::<T>(x.nrows().max(1) as f64);
    for mut col in out.column_iter_mut() {
        let mean = col.sum() / d;
        col.apply(|v| *v -= mean);
        let sd = (col.norm_squared() / d).sqrt();
        if sd > c(1e-12) {
            col /= sd;
        }
    }
    out
}

/// The readout: ReLU, then the mean over each graph's nodes (hidden × graphs).
fn mean_relu<T: RealField + Copy>(z: &DMatrix<T>, batch: &Batch<T>) -> DMatrix<T> {
    let h = z.nrows();
    let mut g = DMatrix::zeros(h, batch.graphs());
    let (zs, gs) = (z.as_slice(), g.as_mut_slice());
    for b in 0..batch.graphs() {
        let (lo, hi) = (batch.starts[b], batch.starts[b + 1]);
        let inv = T::one() / c::<T>((hi - lo) as f64);
        let gc = &mut gs[b * h..(b + 1) * h];
        for v in lo..hi {
            for (o, z) in gc.iter_mut().zip(&zs[v * h..(v + 1) * h]) {
                // ReLU then the mean: max(z, 0) / n.
                *o += z.max(T::zero()) * inv;
            }
        }
    }
    g
}

/// The readout's backward pass: each node of graph b gets dg[:, b] / n_b where z > 0.
fn mean_relu_backward<T: RealField + Copy>(
    z: &DMatrix<T>,
    dg: &DMatrix<T>,
    batch: &Batch<T>,
) -> DMatrix<T> {
    let h = z.nrows();
    let mut dz = DMatrix::zeros(h, batch.nodes());
    let (zs, dgs, ds) = (z.as_slice(), dg.as_slice(), dz.as_mut_slice());
    for b in 0..batch.graphs() {
        let (lo, hi) = (batch.starts[b], batch.starts[b + 1]);
        let inv = T::one() / c::<T>((hi - lo) as f64);
        let dgc = &dgs[b * h..(b + 1) * h];
        for v in lo..hi {
            let range = v * h..(v + 1) * h;
            for ((d, z), g) in ds[range.clone()].iter_mut().zip(&zs[range]).zip(dgc) {
                // A select, not a conditional store, so that it vectorises.
                *d = if *z > T::zero() { *g * inv } else { T::zero() };
            }
        }
    }
    dz
}

/// graph layer → ReLU → graph layer → ReLU and mean readout → output layer.
fn forward<T: RealField + Copy>(p: &Params<T>, cfg: &Config, batch: &Batch<T>) -> Cache<T> {
    let normalised;
    let input = match cfg.normalise {
        true => {
            normalised = standardised(&batch.x);
            &normalised
        }
        false => &batch.x,
    };
    let conv1 = p.conv1.forward(batch, input, cfg.bias);
    let conv2 = p.conv2.forward(batch, &relu(&conv1.z), cfg.bias);
    let g = mean_relu(&conv2.z, batch);
    let logits = p.out.forward(&g);
    Cache {
        conv1,
        conv2,
        g,
        logits,
    }
}

/// Softmax of each column of `logits`.
fn softmax<T: RealField + Copy>(logits: &DMatrix<T>) -> DMatrix<T> {
    let mut p = logits.clone();
    for mut col in p.column_iter_mut() {
        let max = col.iter().copied().fold(col[0], |a, b| a.max(b));
        col.apply(|v| *v = (*v - max).exp());
        let s = col.sum();
        col /= s;
    }
    p
}

/// The class probabilities of every graph of the batch (classes × graphs).
pub fn predict<T: RealField + Copy>(p: &Params<T>, cfg: &Config, batch: &Batch<T>) -> DMatrix<T> {
    softmax(&forward(p, cfg, batch).logits)
}

/// Mean cross-entropy over the batch's labelled graphs and its gradient, scaled by `weight`
/// (a sub-batch's share of the whole batch). Also returns how many graphs the arg-max got
/// right. Graphs without a label do not count.
pub fn loss_and_gradient<T: RealField + Copy>(
    p: &Params<T>,
    cfg: &Config,
    batch: &Batch<T>,
    weight: T,
) -> (T, Params<T>, usize) {
    let cache = forward(p, cfg, batch);
    let probs = softmax(&cache.logits);
    let labelled = batch.labels.iter().filter(|l| l.is_some()).count().max(1);
    let scale = weight / c::<T>(labelled as f64);
    // dL/dlogits = (softmax − one-hot) · scale for labelled graphs, 0 for the others.
    let mut dlogits = probs.clone();
    let mut loss = T::zero();
    let mut correct = 0;
    for (b, label) in batch.labels.iter().enumerate() {
        let mut col = dlogits.column_mut(b);
        match label {
            Some(y) => {
                let y = *y as usize;
                loss -= probs[(y, b)].max(c(1e-30)).ln() * scale;
                let best = (0..cfg.classes)
                    .max_by(|&i, &j| {
                        probs[(i, b)]
                            .partial_cmp(&probs[(j, b)])
                            .unwrap_or(std::cmp::Ordering::Equal)
                    })
                    .unwrap_or(0);
                correct += (best == y) as usize;
                col[y] -= T::one();
                col *= scale;
            }
            None => col.fill(T::zero()),
        }
    }
    let (out, dg) = p.out.backward(&cache.g, &dlogits);
    let dz2 = mean_relu_backward(&cache.conv2.z, &dg, batch);
    let (conv2, dh1) = p.conv2.backward(batch, &cache.conv2, &dz2, cfg.bias, true);
    let dh1 = dh1.expect("asked for the input gradient");
    let dz1 = dh1.zip_map(
        &cache.conv1.z,
        |d, z| if z > T::zero() { d } else { T::zero() },
    );
    let (conv1, _) = p.conv1.backward(batch, &cache.conv1, &dz1, cfg.bias, false);
    let grad = Params { conv1, conv2, out };
    (loss, grad, correct)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_graph(rng: &mut Rng, nodes: usize, dim: usize, classes: usize) -> SceneGraph {
        let mut edges = Vec::new();
        for a in 0..nodes {
            for b in a + 1..nodes {
                if rng.unit() < 0.4 {
                    edges.push((a as u32, b as u32));
                }
            }
        }
        SceneGraph {
            nodes,
            dim,
            features: (0..nodes * dim).map(|_| rng.unit() as f32).collect(),
            edges,
            label: Some(rng.below(classes) as u32),
        }
    }

    /// Every weight and bias against central differences, in f64, for both variants.
    #[test]
    fn gradients_match_finite_differences() {
        for (self_loops, bias, normalise) in [
            (true, false, false),
            (false, true, false),
            (true, true, true),
        ] {
            let cfg = Config {
                input: 5,
                hidden: 6,
                classes: 4,
                self_loops,
                bias,
                normalise,
            };
            let mut rng = Rng::new(3);
            let graphs: Vec<SceneGraph> = [3, 5, 2]
                .iter()
                .map(|&n| random_graph(&mut rng, n, cfg.input, cfg.classes))
                .collect();
            let refs: Vec<&SceneGraph> = graphs.iter().collect();
            let batch = Batch::<f64>::new(&refs, self_loops);
            let mut p = Params::<f64>::init(&cfg, 11);
            // Non-zero biases, so their gradients are exercised away from zero too.
            for v in p
                .conv1
                .b
                .iter_mut()
                .chain(p.conv2.b.iter_mut())
                .chain(p.out.b.iter_mut())
            {
                *v = rng.unit() * 0.2 - 0.1;
            }
            let (_, grad, _) = loss_and_gradient(&p, &cfg, &batch, 1.0);
            let eps = 1e-6;
            let mut checked = 0;
            for k in 0..6 {
                if !bias && (k == 1 || k == 3) {
                    assert!(grad.slices()[k].iter().all(|g| *g == 0.0), "unused bias");
                    continue;
                }
                for i in 0..p.slices()[k].len() {
                    let orig = p.slices()[k][i];
                    p.slices_mut()[k][i] = orig + eps;
                    let up = loss_and_gradient(&p, &cfg, &batch, 1.0).0;
                    p.slices_mut()[k][i] = orig - eps;
                    let down = loss_and_gradient(&p, &cfg, &batch, 1.0).0;
                    p.slices_mut()[k][i] = orig;
                    let numeric = (up - down) / (2.0 * eps);
                    let analytic = grad.slices()[k][i];
                    let rel =
                        (numeric - analytic).abs() / (numeric.abs() + analytic.abs()).max(1e-7);
                    assert!(
                        rel < 1e-3 || (numeric - analytic).abs() < 1e-9,
                        "param {k}[{i}] (self_loops {self_loops}, bias {bias}): analytic {analytic}, numeric {numeric}"
                    );
                    checked += 1;
                }
            }
            let expected = 6 * 5 + 6 * 6 + 4 * 6 + 4 + if bias { 12 } else { 0 };
            assert_eq!(checked, expected);
        }
    }

    #[test]
    fn batching_equals_one_graph_at_a_time() {
        let cfg = Config {
            input: 4,
            hidden: 8,
            classes: 3,
            self_loops: true,
            bias: false,
            normalise: false,
        };
        let mut rng = Rng::new(5);
        let graphs: Vec<SceneGraph> = (0..4)
            .map(|i| random_graph(&mut rng, 2 + i, cfg.input, cfg.classes))
            .collect();
        let p = Params::<f64>::init(&cfg, 1);
        let all = predict(
            &p,
            &cfg,
            &Batch::new(&graphs.iter().collect::<Vec<_>>(), true),
        );
        for (b, g) in graphs.iter().enumerate() {
            let one = predict(&p, &cfg, &Batch::new(&[g], true));
            for k in 0..cfg.classes {
                assert!((one[(k, 0)] - all[(k, b)]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn aggregation_by_hand() {
        // Path 0 – 1 – 2, features 1, 10, 100: with self-loops 11, 111, 110; without 10, 101, 10.
        let g = SceneGraph {
            nodes: 3,
            dim: 1,
            features: vec![1.0, 10.0, 100.0],
            edges: vec![(0, 1), (1, 2)],
            label: None,
        };
        for (loops, want) in [(true, [11.0, 111.0, 110.0]), (false, [10.0, 101.0, 10.0])] {
            let b = Batch::<f64>::new(&[&g], loops);
            let mut out = DMatrix::zeros(1, 3);
            b.aggregate(&b.x, &mut out);
            assert_eq!(out.as_slice(), want);
        }
    }
}
