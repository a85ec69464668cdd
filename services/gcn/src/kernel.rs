//! A matrix product for the student's hot path, `C = A · B` (column-major, f32), written for
//! AVX-512 or AVX2 with FMA and picked at run time.
//!
//! Why not nalgebra's product (matrixmultiply): it packs both operands on every call, and
//! for one 30-node graph packing the 256 × 256 weight matrix costs as much as the product
//! (measured: 153 µs per graph one at a time against 131 µs per graph in batches of 32).
//! Here the weights are read in place: for each block of MR output rows and 6 columns the
//! accumulators stay in registers (AVX-512: 32 rows, two 16-float registers per column,
//! 12 in all; AVX2: 16 rows, two 8-float registers per column, 12 of its 16), and every step
//! is two loads of A, six broadcasts of B and twelve fused multiply-adds. Each element of C
//! is the same chain of fused multiply-adds over k in order on both, so both give the same
//! bits. Used when the CPU has one of them and the row count is a multiple of its MR (the
//! 256-wide layers); otherwise the caller falls back.

/// Columns of C per block.
const NR: usize = 6;
/// Columns of B per cache panel (60 × 256 floats = 60 KB).
const PANEL: usize = 60;

/// Which kernel this CPU runs.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Isa {
    Avx512,
    Avx2,
    None,
}

fn isa() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return Isa::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Isa::Avx2;
        }
    }
    Isa::None
}

impl Isa {
    /// Rows of C per block (0: no kernel).
    fn rows_per_block(self) -> usize {
        match self {
            Isa::Avx512 => 32,
            Isa::Avx2 => 16,
            Isa::None => 0,
        }
    }
}

/// Whether [`gemm`] takes an `m`-row product on this CPU.
pub fn applies(m: usize) -> bool {
    let mr = isa().rows_per_block();
    mr > 0 && m > 0 && m.is_multiple_of(mr)
}

/// `c = a · b` with `a` m × k, `b` k × n, `c` m × n, all column-major. The caller checked
/// [`applies`]`(m)`; the slices must have exactly those sizes.
pub fn gemm(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(
        a.len() == m * k && b.len() == k * n && c.len() == m * n,
        "gemm shapes"
    );
    assert!(applies(m), "gemm without AVX-512 or AVX2, or with m = {m}");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `applies` checked that the CPU has the kernel's features (isa()); the shapes
    // were checked above and the kernel only indexes inside them.
    unsafe {
        match isa() {
            Isa::Avx512 => gemm_avx512(m, k, n, a, b, c),
            Isa::Avx2 => gemm_avx2(m, k, n, a, b, c),
            Isa::None => unreachable!("applies() said there is a kernel"),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn gemm_avx512(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    panels::<32>(m, k, n, a, b, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gemm_avx2(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    panels::<16>(m, k, n, a, b, c)
}

/// Columns of B in panels that stay in cache while every row block of A passes over them.
#[inline(always)]
fn panels<const MR: usize>(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    for j0 in (0..n).step_by(PANEL) {
        let end = (j0 + PANEL).min(n);
        for r0 in (0..m).step_by(MR) {
            let mut j = j0;
            while j + NR <= end {
                block::<MR, NR>(m, k, r0, j, a, b, c);
                j += NR;
            }
            while j < end {
                block::<MR, 1>(m, k, r0, j, a, b, c);
                j += 1;
            }
        }
    }
}

/// Rows `r0..r0+MR`, columns `j..j+NB` of C.
#[inline(always)]
fn block<const MR: usize, const NB: usize>(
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
            .expect("MR rows");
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
        if isa() == Isa::None {
            eprintln!("no AVX-512 nor AVX2 here: the kernel is not used, nothing to compare");
            return;
        }
        for (m, k, n) in [(32, 1, 1), (64, 86, 30), (256, 256, 13), (32, 7, 6)] {
            assert!(applies(m), "{:?} takes {m} rows", isa());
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
