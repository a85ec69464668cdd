//! `gcnloc bench teacher`: what describing an image costs per teacher, and what ranking a
//! query against a map costs as the map grows.
//!
//! Method. Describe: each teacher on the 1080×800 street frame (the Cityscapes fixture
//! resized, or `--image`), `--frames` calls after one warm-up, median. Rank: a map of N
//! random descriptors (uniform in [−1, 1), of each teacher's real dimension and of
//! `--small-dim`, the size a PCA would reduce them to) in C = `--classes` classes; one query
//! at a time, class distances for all C classes (matrix-vector product, then the per-class
//! minimum), median over `--queries` queries. One thread: nalgebra's product does not
//! spawn threads.

use super::median;
use gcnloc_contract::messages::{CAMERA_HEIGHT as H, CAMERA_WIDTH as W};
use gcnloc_teacher::create;
use gcnloc_teacher::database::{Exclude, MapDatabase};
use gcnloc_truth::rng::Rng;
use gcnloc_vision::resize_rgb;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

use crate::BoxError;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Images described per teacher (after the warm-up).
    #[arg(long, default_value_t = 20)]
    frames: usize,
    /// Teachers to time, comma separated.
    #[arg(long, default_value = "hog,thumbnail,netvlad")]
    teachers: String,
    /// Map sizes (images) of the ranking runs, comma separated.
    #[arg(long, default_value = "1000,10000,50000")]
    map_images: String,
    /// Place classes of the ranking runs (the paper's RobotCar maps have 82–86).
    #[arg(long, default_value_t = 86)]
    classes: usize,
    /// Reduced descriptor sizes to rank at too (what `netvlad:pca=D` gives), comma
    /// separated; empty for none.
    #[arg(long, default_value = "64,256")]
    small_dims: String,
    /// Queries answered together in the batched runs (one pass over the map for all).
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Queries timed per ranking run.
    #[arg(long, default_value_t = 50)]
    queries: usize,
    /// The image to describe (default: the Cityscapes frame in tests/fixtures).
    #[arg(long)]
    image: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Describe {
    teacher: String,
    dim: usize,
    ms_per_image: f64,
}

#[derive(Serialize)]
struct Rank {
    map_images: usize,
    dim: usize,
    classes: usize,
    us_per_query: f64,
    /// Per query, when `batch` queries share one pass over the map.
    batched_us_per_query: f64,
    batch: usize,
}

#[derive(Serialize)]
struct Report {
    machine: String,
    describe: Vec<Describe>,
    rank: Vec<Rank>,
}

/// `rgb` (rows of `width` RGB pixels) shifted cyclically right by `by` pixels.
fn shifted(rgb: &[u8], width: u32, by: usize) -> Vec<u8> {
    let row = width as usize * 3;
    let by = (by % width as usize) * 3;
    rgb.chunks_exact(row)
        .flat_map(|r| r[row - by..].iter().chain(&r[..row - by]).copied())
        .collect()
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    let path = super::find_image(a.image.as_deref())?;
    let (w, h, px) = gcnloc_truth::dataset::read_rgb(&path)?;
    let mut resized = Mat::default();
    resize_rgb(&px, w, h, W, H, &mut resized)?;
    let rgb = resized.data_bytes()?.to_vec();
    let mut describe = Vec::new();
    let mut dims = Vec::new();
    for name in gcnloc_teacher::split_specs(&a.teachers) {
        let mut t = create(&name)?;
        if t.needs_fit() {
            // A learning teacher is fitted on the bench image itself, shifted sideways by a
            // few pixels per copy (a PCA needs more images than dimensions): enough to time it.
            let images: Vec<_> = (0..t.fit_images().max(1))
                .map(|i| (shifted(&rgb, W, i * 5), W, H))
                .collect();
            t.fit(&images)?;
        }
        let mut out = vec![0f32; t.dim()];
        t.describe(&rgb, W, H, &mut out)?;
        let times = (0..a.frames.max(1))
            .map(|_| {
                let s = Instant::now();
                t.describe(&rgb, W, H, &mut out)
                    .map(|_| s.elapsed().as_secs_f64() * 1e3)
            })
            .collect::<Result<Vec<_>, _>>()?;
        dims.push(t.dim());
        describe.push(Describe {
            teacher: t.id(),
            dim: t.dim(),
            ms_per_image: median(times),
        });
    }
    for d in a
        .small_dims
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
    {
        dims.push(
            d.parse::<usize>()
                .ok()
                .filter(|&d| d > 0)
                .ok_or_else(|| format!("--small-dims: {d:?} is not a positive number"))?,
        );
    }
    dims.sort_unstable();
    dims.dedup();
    let sizes: Vec<usize> = a
        .map_images
        .split(',')
        .map(|s| s.trim().parse::<usize>().ok().filter(|&n| n > 0))
        .collect::<Option<_>>()
        .ok_or("--map-images: positive numbers, comma separated")?;
    let mut rank = Vec::new();
    for &dim in &dims {
        for &n in &sizes {
            if !a.json {
                eprintln!("bench teacher: ranking against {n} images of {dim} values ...");
            }
            let classes: Vec<u32> = (0..n).map(|j| (j * a.classes / n) as u32).collect();
            let db = MapDatabase::new(dim, Rng::new(7).uniform(n * dim), classes, a.classes)?;
            let queries = Rng::new(11).uniform(a.queries.max(1) * dim);
            let mut times = Vec::new();
            for q in queries.chunks_exact(dim) {
                let s = Instant::now();
                std::hint::black_box(db.class_distances(q, Exclude::None)?);
                times.push(s.elapsed().as_secs_f64() * 1e6);
            }
            let batch = a.batch.max(1);
            let excludes = vec![Exclude::None; batch];
            let mut batched = Vec::new();
            for _ in 0..(a.queries / batch).max(3) {
                let qs = Rng::new(13 + batched.len() as u64).uniform(batch * dim);
                let s = Instant::now();
                std::hint::black_box(db.class_distances_batch(&qs, &excludes)?);
                batched.push(s.elapsed().as_secs_f64() * 1e6 / batch as f64);
            }
            rank.push(Rank {
                map_images: n,
                dim,
                classes: a.classes,
                us_per_query: median(times),
                batched_us_per_query: median(batched),
                batch,
            });
        }
    }
    let report = Report {
        machine: gcnloc_transport::host::machine(),
        describe,
        rank,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("machine: {}", report.machine);
        for d in &report.describe {
            println!(
                "describe  {:<45} dim {:>5}  {:>8.2} ms/image",
                d.teacher, d.dim, d.ms_per_image
            );
        }
        for r in &report.rank {
            println!(
                "rank      {:>6} images x {:>5} dims, {} classes  {:>10.1} µs/query  {:>10.1} µs/query in batches of {}",
                r.map_images, r.dim, r.classes, r.us_per_query, r.batched_us_per_query, r.batch
            );
        }
    }
    Ok(())
}
