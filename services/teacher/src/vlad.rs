//! The NetVLAD layer (Arandjelović et al.), initialised the way the NetVLAD paper does it:
//! centres from k-means on local features of the map, soft assignment from those centres.
//!
//! Shapes: local features `M × D` (one row per location of a feature map, each L2-normalised)
//! → `V` of `K × D`: `V_k = Σ_i a_k(x_i) (x_i − c_k)` with the soft assignment
//! `a_k(x) = softmax_k(−α ‖x − c_k‖²)` → each `V_k` L2-normalised (intra-normalisation) →
//! the whole `K·D` vector L2-normalised. α is set as in the reference implementation of
//! NetVLAD's initialisation: `−ln(0.01) / mean(d₂ − d₁)`, with d₁, d₂ the squared distances
//! of a feature to its nearest and second-nearest centre, so that a feature gives its nearest
//! centre 100× the weight of the next.
//!
//! ```
//! use gcnloc_teacher::vlad::Vlad;
//! // Two clusters of 2-D features.
//! let f = [1.0, 0.0, 0.9, 0.1, 0.0, 1.0, 0.1, 0.9];
//! let v = Vlad::fit(&f, 2, 2, 7, 10);
//! let mut out = vec![0.0; 4];
//! v.encode(&f, &mut out);
//! let norm: f32 = out.iter().map(|x| x * x).sum::<f32>().sqrt();
//! assert!((norm - 1.0).abs() < 1e-5);
//! ```

use gcnloc_truth::rng::Rng;

/// A VLAD layer: K centres of dimension D and the assignment sharpness α.
#[derive(Debug, Clone, PartialEq)]
pub struct Vlad {
    pub k: usize,
    pub d: usize,
    /// K × D, row-major.
    pub centres: Vec<f32>,
    pub alpha: f32,
}

fn sq_dist(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// L2-normalises each row of `x` (`rows × d`) in place; zero rows stay zero.
pub fn l2_normalise_rows(x: &mut [f32], d: usize) {
    for row in x.chunks_exact_mut(d) {
        let n = row.iter().map(|v| v * v).sum::<f32>().sqrt();
        if n > 1e-12 {
            row.iter_mut().for_each(|v| *v /= n);
        }
    }
}

impl Vlad {
    /// k-means (Lloyd, `iterations` rounds) on `features` (`N × d`), initialised with `k`
    /// distinct rows drawn with `seed`: the same input and seed give the same centres.
    /// Panics if there are fewer than `k` features or `k` or `d` is 0 (a caller's bug).
    pub fn fit(features: &[f32], d: usize, k: usize, seed: u64, iterations: usize) -> Self {
        assert!(
            d > 0 && k > 0 && features.len().is_multiple_of(d),
            "features must be N × d"
        );
        let n = features.len() / d;
        assert!(n >= k, "k-means needs at least k = {k} features, got {n}");
        let row = |i: usize| &features[i * d..(i + 1) * d];
        let mut rng = Rng::new(seed);
        let mut picked: Vec<usize> = Vec::with_capacity(k);
        while picked.len() < k {
            let i = rng.below(n);
            if !picked.contains(&i) {
                picked.push(i);
            }
        }
        let mut centres: Vec<f32> = picked.iter().flat_map(|&i| row(i).to_vec()).collect();
        let mut assign = vec![0usize; n];
        for _ in 0..iterations {
            for (i, a) in assign.iter_mut().enumerate() {
                *a = (0..k)
                    .min_by(|&p, &q| {
                        sq_dist(row(i), &centres[p * d..(p + 1) * d])
                            .total_cmp(&sq_dist(row(i), &centres[q * d..(q + 1) * d]))
                    })
                    .unwrap_or(0);
            }
            let mut sums = vec![0f32; k * d];
            let mut counts = vec![0usize; k];
            for (i, &a) in assign.iter().enumerate() {
                counts[a] += 1;
                for (s, v) in sums[a * d..(a + 1) * d].iter_mut().zip(row(i)) {
                    *s += v;
                }
            }
            for c in 0..k {
                // An empty cluster keeps its centre.
                if counts[c] > 0 {
                    for (dst, s) in centres[c * d..(c + 1) * d]
                        .iter_mut()
                        .zip(&sums[c * d..(c + 1) * d])
                    {
                        *dst = s / counts[c] as f32;
                    }
                }
            }
        }
        let alpha = if k > 1 {
            let gaps: Vec<f32> = (0..n)
                .map(|i| {
                    let mut ds: Vec<f32> = (0..k)
                        .map(|c| sq_dist(row(i), &centres[c * d..(c + 1) * d]))
                        .collect();
                    ds.sort_by(f32::total_cmp);
                    ds[1] - ds[0]
                })
                .collect();
            let mean_gap = gaps.iter().sum::<f32>() / n as f32;
            if mean_gap > 1e-12 {
                -(0.01f32.ln()) / mean_gap
            } else {
                1.0
            }
        } else {
            1.0
        };
        Self {
            k,
            d,
            centres,
            alpha,
        }
    }

    /// The VLAD vector (`K × D`, intra-normalised, then L2-normalised) of local features
    /// `local` (`M × D`) into `out`.
    pub fn encode(&self, local: &[f32], out: &mut [f32]) {
        let (k, d) = (self.k, self.d);
        assert_eq!(out.len(), k * d, "VLAD output must be K × D");
        out.fill(0.0);
        let mut weights = vec![0f32; k];
        for x in local.chunks_exact(d) {
            let scores: Vec<f32> = (0..k)
                .map(|c| -self.alpha * sq_dist(x, &self.centres[c * d..(c + 1) * d]))
                .collect();
            let max = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut total = 0.0;
            for (w, s) in weights.iter_mut().zip(&scores) {
                *w = (s - max).exp();
                total += *w;
            }
            for (c, w) in weights.iter().enumerate() {
                let a = w / total;
                let centre = &self.centres[c * d..(c + 1) * d];
                for ((o, xi), ci) in out[c * d..(c + 1) * d].iter_mut().zip(x).zip(centre) {
                    *o += a * (xi - ci);
                }
            }
        }
        l2_normalise_rows(out, d);
        l2_normalise_rows(out, k * d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn features(n: usize, d: usize, seed: u64) -> Vec<f32> {
        let mut rng = Rng::new(seed);
        let mut f: Vec<f32> = (0..n * d)
            .map(|_| rng.below(1000) as f32 / 500.0 - 1.0)
            .collect();
        l2_normalise_rows(&mut f, d);
        f
    }

    #[test]
    fn vlad_is_intra_and_l2_normalised_and_order_free() {
        let (d, k) = (16, 4);
        let map = features(200, d, 3);
        let v = Vlad::fit(&map, d, k, 1, 15);
        let local = features(30, d, 9);
        let mut a = vec![0f32; k * d];
        v.encode(&local, &mut a);
        let total: f32 = a.iter().map(|x| x * x).sum();
        assert!((total - 1.0).abs() < 1e-4, "{total}");
        // Intra-normalised: every non-empty block has the same norm, 1/√K after the final L2.
        for block in a.chunks_exact(d) {
            let n: f32 = block.iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!((n - 1.0 / (k as f32).sqrt()).abs() < 1e-4, "block norm {n}");
        }
        // The order of the local features does not matter.
        let mut reversed: Vec<f32> = local.chunks_exact(d).rev().flatten().copied().collect();
        let mut b = vec![0f32; k * d];
        v.encode(&reversed, &mut b);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5));
        reversed.truncate(d * 10);
        v.encode(&reversed, &mut b);
        assert!(
            a.iter().zip(&b).any(|(x, y)| (x - y).abs() > 1e-3),
            "other features, other vector"
        );
    }

    #[test]
    fn kmeans_is_deterministic_for_a_seed() {
        let f = features(100, 8, 5);
        assert_eq!(Vlad::fit(&f, 8, 5, 42, 10), Vlad::fit(&f, 8, 5, 42, 10));
        assert_ne!(
            Vlad::fit(&f, 8, 5, 42, 10).centres,
            Vlad::fit(&f, 8, 5, 43, 10).centres
        );
    }
}
