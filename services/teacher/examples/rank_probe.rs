//! Where one query's time goes against a large i8 map (by hand: `cargo run --release -p
//! gcnloc-teacher --example rank_probe [N] [D]`): the product, the distances, the nearest
//! images, the class distances.
use gcnloc_teacher::database::{Descriptors, Exclude, MapDatabase, Storage};
use gcnloc_teacher::ranking::nearest_images;
use gcnloc_truth::rng::Rng;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse::<usize>().ok().filter(|&v| v > 0).ok_or_else(|| {
                format!("{a:?} is not a positive number (usage: rank_probe [N] [D])")
            })
        })
        .collect::<Result<Vec<usize>, _>>()?;
    let (n, dim) = (
        args.first().copied().unwrap_or(50_000),
        args.get(1).copied().unwrap_or(256),
    );
    let classes: Vec<u32> = (0..n).map(|j| (j * 100 / n) as u32).collect();
    let values = Rng::new(1).uniform(n * dim);
    for storage in [Storage::F32, Storage::I8] {
        let dbs = (0..3)
            .map(|k| {
                let v: Vec<f32> = values.iter().map(|x| x + k as f32 * 0.01).collect();
                let stored = Descriptors::store(v, dim, storage);
                MapDatabase::stored(dim, stored, classes.clone(), 100)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let q = Rng::new(2).uniform(dim);
        let (mut t_img, mut t_near, mut t_class) = (0.0, 0.0, 0.0);
        let reps = 50;
        for r in 0..reps {
            // Three maps in turn, as a frame's K attributes: each query finds its map cold.
            let db = &dbs[r % 3];
            let s = Instant::now();
            let d = db.image_distances(&q, &Exclude::None)?;
            t_img += s.elapsed().as_secs_f64();
            let s = Instant::now();
            std::hint::black_box(nearest_images(&d, 10));
            t_near += s.elapsed().as_secs_f64();
            let s = Instant::now();
            std::hint::black_box(db.class_distances_of_images(&d));
            t_class += s.elapsed().as_secs_f64();
        }
        let us = |t: f64| t * 1e6 / reps as f64;
        println!(
            "{storage:?} {n} x {dim}: image distances {:.0} µs, nearest {:.0} µs, classes {:.0} µs",
            us(t_img),
            us(t_near),
            us(t_class)
        );
    }
    Ok(())
}
