//! A matrix product for the student's hot path, `C = A · B` (column-major, f32), written for
//! AVX-512 and picked at run time.
//!
//! Why not nalgebra's product (matrixmultiply): it packs both operands on every call, and
//! for one 30-node graph packing the 256 × 256 weight matrix costs as much as the product
//! (measured: 153 µs per graph one at a time against 131 µs per graph in batches of 32).
//! Here the weights are read in place: for each block of 32 output rows and 6 columns the
//! 12 accumulators stay in AVX-512 registers and every step is two loads of A, six
//! broadcasts of B and twelve fused multiply-adds. Used when the CPU has AVX-512F and the
//! row count is a multiple of 32 (the 256-wide layers); otherwise the caller falls back.

/// Rows of C per block (two 16-float registers).
const MR: usize = 32;
/// Columns of C per block.
const NR: usize = 6;
/// Columns of B per cache panel (60 × 256 floats = 60 KB).
const PANEL: usize = 60;

/// Whether [`gemm`] takes an `m`-row product on this CPU.
pub fn applies(m: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        m > 0 && m.is_multiple_of(MR) && std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = m;
        false
    }
}

/// `c = a · b` with `a` m × k, `b` k × n, `c` m × n, all column-major. The caller checked
/// [`applies`]`(m)`; the slices must have exactly those sizes.
pub fn gemm(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(
        a.len() == m * k && b.len() == k * n && c.len() == m * n,
        "gemm shapes"
    );
    assert!(applies(m), "gemm without AVX-512 or with m = {m}");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `applies` checked that the CPU has AVX-512F; the shapes were checked above
    // and the kernel only indexes inside them.
    unsafe {
        gemm_avx512(m, k, n, a, b, c)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn gemm_avx512(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    // Columns of B in panels that stay in cache while every row block of A passes over them.
    for j0 in (0..n).step_by(PANEL) {
        let end = (j0 + PANEL).min(n);
        for r0 in (0..m).step_by(MR) {
            let mut j = j0;
            while j + NR <= end {
                block::<NR>(m, k, r0, j, a, b, c);
                j += NR;
            }
            while j < end {
                block::<1>(m, k, r0, j, a, b, c);
                j += 1;
            }
        }
    }
}

/// Rows `r0..r0+32`, columns `j..j+NB` of C.
#[inline(always)]
fn block<const NB: usize>(
    m: usize,
    k: usize,
    r0: usize,
    j: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
) {
    let mut acc = [[0f32; MR]; NB];
    let cols: [&[f32]; NB] = std::array::from_fn(|v| &b[(j + v) * k..(j + v + 1) * k]);
    for kk in 0..k {
        let col: &[f32; MR] = a[kk * m + r0..kk * m + r0 + MR]
            .try_into()
            .expect("32 rows");
        for v in 0..NB {
            let x = cols[v][kk];
            for i in 0..MR {
                acc[v][i] = col[i].mul_add(x, acc[v][i]);
            }
        }
    }
    for (v, row) in acc.iter().enumerate() {
        c[(j + v) * m + r0..(j + v) * m + r0 + MR].copy_from_slice(row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn equals_nalgebra_on_odd_shapes() {
        if !applies(32) {
            eprintln!("no AVX-512 here: the kernel is not used, nothing to compare");
            return;
        }
        for (m, k, n) in [(32, 1, 1), (64, 86, 30), (256, 256, 13), (32, 7, 6)] {
            let a =
                DMatrix::<f32>::from_fn(m, k, |i, j| ((i * 31 + j * 17) % 23) as f32 / 11.0 - 1.0);
            let b =
                DMatrix::<f32>::from_fn(k, n, |i, j| ((i * 7 + j * 13) % 19) as f32 / 9.0 - 1.0);
            let want = &a * &b;
            let mut c = vec![0f32; m * n];
            gemm(m, k, n, a.as_slice(), b.as_slice(), &mut c);
            for (x, y) in c.iter().zip(want.as_slice()) {
                assert!(
                    (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                    "{m}x{k}x{n}: {x} vs {y}"
                );
            }
        }
    }
}
