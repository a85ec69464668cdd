//! PCA-whitening of global descriptors, fitted on the map (the NetVLAD paper's last step):
//! `y = L2( Λ^{-1/2} Uᵀ (x − μ) )`, with μ the mean map descriptor and U, Λ the first D
//! principal axes and their variances.
//!
//! Fitted through the N × N Gram matrix of the centred map descriptors (N map images of R
//! values, N ≪ R for VLAD vectors), whose eigenvectors v_i give the axes
//! `u_i = Xᵀ v_i / √λ_i` — one eigen-decomposition of N × N instead of R × R.
//!
//! ```
//! use gcnloc_teacher::pca::Whitening;
//! // Three 3-D points that vary along x (a lot) and y (a little).
//! let x = [0.0, 0.0, 1.0, 2.0, 0.1, 1.0, 4.0, -0.1, 1.0];
//! let w = Whitening::fit(&x, 3, 2).unwrap();
//! let mut y = [0.0; 2];
//! w.project(&x[3..6], &mut y);
//! assert!((y[0] * y[0] + y[1] * y[1] - 1.0).abs() < 1e-5); // L2-normalised
//! ```

use nalgebra::{DMatrix, SymmetricEigen};

/// Added to each variance before the inverse square root (axes of almost no variance would
/// otherwise blow up noise).
const EPS: f32 = 1e-6;

#[derive(Debug, Clone, PartialEq)]
pub struct Whitening {
    /// R: the descriptor size before.
    pub input: usize,
    /// D: after.
    pub output: usize,
    /// μ, R values.
    pub mean: Vec<f32>,
    /// D × R, row-major: axis i already divided by √(variance_i + ε).
    pub axes: Vec<f32>,
}

impl Whitening {
    /// Fits D = `output` axes on `x` (N × R, row-major). Needs N > D (N points span at most
    /// N − 1 directions) and finite values.
    pub fn fit(x: &[f32], input: usize, output: usize) -> Result<Self, String> {
        if input == 0 || !x.len().is_multiple_of(input) {
            return Err(format!("{} values are not rows of {input}", x.len()));
        }
        let n = x.len() / input;
        if output == 0 || output >= n || output > input {
            return Err(format!(
                "PCA to {output} dimensions needs more than {output} map images (got {n}) \
                 and at most {input} dimensions"
            ));
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err("a descriptor is not finite".into());
        }
        let mut mean = vec![0f64; input];
        for row in x.chunks_exact(input) {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += *v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        // Centred X: N × R (column-major here, so row i is image i).
        let centred = DMatrix::from_fn(n, input, |i, j| x[i * input + j] as f64 - mean[j]);
        let gram = &centred * centred.transpose();
        let eig = SymmetricEigen::new(gram);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let mut axes = Vec::with_capacity(output * input);
        for &i in order.iter().take(output) {
            let lambda = eig.eigenvalues[i].max(0.0);
            if lambda <= 1e-12 {
                return Err(format!(
                    "the map descriptors span fewer than {output} directions"
                ));
            }
            // u = Xᵀ v / √λ is a unit axis; its variance is λ / (N − 1).
            let u = centred.tr_mul(&eig.eigenvectors.column(i)) / lambda.sqrt();
            let scale = 1.0 / ((lambda / (n - 1) as f64) as f32 + EPS).sqrt();
            axes.extend(u.iter().map(|v| *v as f32 * scale));
        }
        Ok(Self {
            input,
            output,
            mean: mean.iter().map(|m| *m as f32).collect(),
            axes,
        })
    }

    /// The whitened, L2-normalised descriptor of `x` (R values) into `out` (D values).
    pub fn project(&self, x: &[f32], out: &mut [f32]) {
        assert_eq!(x.len(), self.input, "PCA input size");
        assert_eq!(out.len(), self.output, "PCA output size");
        for (o, axis) in out.iter_mut().zip(self.axes.chunks_exact(self.input)) {
            *o = axis
                .iter()
                .zip(x.iter().zip(&self.mean))
                .map(|(a, (v, m))| a * (v - m))
                .sum();
        }
        crate::vlad::l2_normalise_rows(out, self.output);
    }

    /// Mean then axes, for the map bundle.
    pub fn state(&self) -> Vec<f32> {
        self.mean.iter().chain(&self.axes).copied().collect()
    }

    pub fn restore(state: &[f32], input: usize, output: usize) -> Result<Self, String> {
        if state.len() != input * (output + 1) {
            return Err(format!(
                "a PCA state of {} values, expected {} (mean of {input} and {output} axes)",
                state.len(),
                input * (output + 1)
            ));
        }
        Ok(Self {
            input,
            output,
            mean: state[..input].to_vec(),
            axes: state[input..].to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcnloc_truth::rng::Rng;

    #[test]
    fn whitened_map_has_unit_variance_and_uncorrelated_axes() {
        // 40 points in 10-D, with very different spreads per coordinate.
        let (n, r, d) = (40, 10, 4);
        let mut x = Rng::new(5).uniform(n * r);
        for row in x.chunks_exact_mut(r) {
            for (j, v) in row.iter_mut().enumerate() {
                *v *= (j + 1) as f32;
            }
        }
        let w = Whitening::fit(&x, r, d).unwrap();
        // Without the final L2: the raw whitened coordinates.
        let ys: Vec<Vec<f64>> = x
            .chunks_exact(r)
            .map(|row| {
                w.axes
                    .chunks_exact(r)
                    .map(|a| {
                        a.iter()
                            .zip(row.iter().zip(&w.mean))
                            .map(|(a, (v, m))| (a * (v - m)) as f64)
                            .sum()
                    })
                    .collect()
            })
            .collect();
        for p in 0..d {
            for q in 0..d {
                let cov: f64 = ys.iter().map(|y| y[p] * y[q]).sum::<f64>() / (n - 1) as f64;
                let want = if p == q { 1.0 } else { 0.0 };
                assert!((cov - want).abs() < 1e-3, "cov[{p}][{q}] = {cov}");
            }
        }
        // The first axis is the direction of largest spread: mostly the last coordinate.
        let first = &w.axes[..r];
        let biggest = (0..r)
            .max_by(|&a, &b| first[a].abs().total_cmp(&first[b].abs()))
            .unwrap();
        assert!(biggest >= r - 3, "first axis leans on coordinate {biggest}");
    }

    #[test]
    fn state_round_trips_and_bad_sizes_are_refused() {
        let x = Rng::new(2).uniform(12 * 6);
        let w = Whitening::fit(&x, 6, 3).unwrap();
        assert_eq!(Whitening::restore(&w.state(), 6, 3).unwrap(), w);
        assert!(Whitening::restore(&w.state(), 6, 2).is_err());
        // 12 images span at most 11 directions.
        assert!(Whitening::fit(&x, 6, 12).is_err());
        assert!(Whitening::fit(&x[..5], 6, 2).is_err());
    }
}
