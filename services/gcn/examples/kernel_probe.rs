//! Times the pieces of one 30-node forward pass (a probe for docs/performance.md).
use gcnloc_gcn::kernel;
use nalgebra::DMatrix;
use std::time::Instant;

fn main() {
    let (m, k, n) = (256, 256, 30);
    let a = DMatrix::<f32>::from_fn(m, k, |i, j| ((i + j) % 7) as f32);
    let b = DMatrix::<f32>::from_fn(k, n, |i, j| ((i * j) % 5) as f32);
    let mut c = vec![0f32; m * n];
    let reps = 20000;
    let t = Instant::now();
    for _ in 0..reps {
        kernel::gemm(m, k, n, a.as_slice(), b.as_slice(), &mut c);
        std::hint::black_box(&c);
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
    println!(
        "kernel 256x256x30: {us:.1} µs, {:.1} GMAC/s",
        (m * k * n) as f64 / us / 1e3
    );
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(&a * &b);
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
    println!(
        "nalgebra 256x256x30: {us:.1} µs, {:.1} GMAC/s",
        (m * k * n) as f64 / us / 1e3
    );
}
