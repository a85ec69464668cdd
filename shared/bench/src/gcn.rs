//! `gcnloc bench gcn`: the students' inference and training times.
//!
//! The paper's student (a GCN): inference time per graph (MVIL W = 10, K = 3: 30 nodes;
//! SVSL: 4 nodes), one graph at a time and in batches, and the training time of the paper's
//! training-set size (31,835 graphs × 5 epochs) on 1 and on N threads. Features are random
//! reciprocal-rank vectors of the right shape (values 1/(rank+1) of a random permutation),
//! labels random: the cost does not depend on the values.
//!
//! The default student (the learned alignment, `gcnloc_gcn::aligned`) with its default
//! settings (W = 10 frames × K = 2 attributes, top_k 64, reach 0) on a synthetic map of
//! `--map-images` images in `--classes` runs: inference per sequence, one per call (what
//! the gcn service does) and in calls of `--batch`; training on one sequence per map image
//! (as `gcnloc train` makes them), 4 versions of each image's node lists, the default
//! epochs and batch. A sequence's frame t lists map image m + t first most of the time, then
//! random other images: the cost depends on the shapes, not on the values.

use super::median;
use gcnloc_contract::graph::{mvil_edges, svsl_edges, SceneGraph};
use gcnloc_contract::messages::Attribute;
use gcnloc_gcn::aligned::{
    train_aligned, AlignedSpec, AlignedTraining, Aligner, RankedSequence, TrainingSet,
};
use gcnloc_gcn::model::{predict, Batch, Config, Params, Rng};
use gcnloc_gcn::train::{train, Progress, TrainOptions};
use serde::Serialize;
use std::time::Instant;

use crate::BoxError;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Place classes C (the paper's RobotCar maps have 82–86).
    #[arg(long, default_value_t = 86)]
    classes: usize,
    /// Training graphs (the paper's training set: 31,835).
    #[arg(long, default_value_t = 31_835)]
    train_graphs: usize,
    #[arg(long, default_value_t = 5)]
    epochs: usize,
    /// Threads of the parallel training run (the other run uses 1).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Graphs per batch in the batched inference run.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Graphs timed one at a time (after a warm-up).
    #[arg(long, default_value_t = 2000)]
    graphs: usize,
    /// Map images of the default student's synthetic map (the Nordland halves: 1788;
    /// RobotCar: 30,000–50,000).
    #[arg(long, default_value_t = 1788)]
    map_images: usize,
    /// Skip the training runs (they take a while).
    #[arg(long)]
    no_train: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    machine: String,
    classes: usize,
    hidden: usize,
    /// MVIL, 30 nodes, one graph per call, one thread: median.
    infer_us_per_graph: f64,
    /// MVIL, 30 nodes, `batch` graphs per call: median per graph.
    infer_batched_us_per_graph: f64,
    batch: usize,
    svsl_infer_us_per_graph: f64,
    svsl_infer_batched_us_per_graph: f64,
    /// Training on `threads` threads.
    train_s: f64,
    /// Training on one thread.
    train_s_one_thread: f64,
    train_graphs: usize,
    epochs: usize,
    threads: usize,
    /// The default student.
    student: StudentReport,
}

#[derive(Serialize)]
struct StudentReport {
    map_images: usize,
    window: usize,
    slots: usize,
    top_k: usize,
    reach: usize,
    /// One sequence per call, one thread: median.
    infer_us_per_sequence: f64,
    /// `batch` sequences per call (one after the other, one scratch), one thread: median
    /// per sequence.
    infer_batched_us_per_sequence: f64,
    /// Training on one thread (it has no parallel path).
    train_s: f64,
    train_sequences: usize,
    epochs: usize,
}

fn rr_vector(rng: &mut Rng, c: usize) -> Vec<f32> {
    let mut ranks: Vec<usize> = (0..c).collect();
    for i in (1..c).rev() {
        ranks.swap(i, rng.below(i + 1));
    }
    ranks.iter().map(|&r| 1.0 / (r as f32 + 1.0)).collect()
}

fn random_graph(rng: &mut Rng, nodes: usize, edges: &[(u32, u32)], c: usize) -> SceneGraph {
    SceneGraph {
        nodes,
        dim: c,
        features: (0..nodes).flat_map(|_| rr_vector(rng, c)).collect(),
        edges: edges.to_vec(),
        label: Some(rng.below(c) as u32),
    }
}

/// (one at a time, batched) µs per graph.
fn time_inference(
    p: &Params<f32>,
    cfg: &Config,
    graphs: &[SceneGraph],
    batch: usize,
) -> (f64, f64) {
    let mut one = Vec::with_capacity(graphs.len());
    for (i, g) in graphs.iter().enumerate() {
        let s = Instant::now();
        std::hint::black_box(predict(p, cfg, &Batch::<f32>::new(&[g], cfg.self_loops)));
        if i >= 50 {
            one.push(s.elapsed().as_secs_f64() * 1e6);
        }
    }
    let mut batched = Vec::new();
    for chunk in graphs.chunks_exact(batch.max(1)) {
        let refs: Vec<&SceneGraph> = chunk.iter().collect();
        let s = Instant::now();
        std::hint::black_box(predict(p, cfg, &Batch::<f32>::new(&refs, cfg.self_loops)));
        batched.push(s.elapsed().as_secs_f64() * 1e6 / chunk.len() as f64);
    }
    (median(one), median(batched))
}

fn time_training(
    cfg: &Config,
    set: &[SceneGraph],
    epochs: usize,
    threads: usize,
    quiet: bool,
) -> f64 {
    let opts = TrainOptions {
        epochs,
        threads,
        ..TrainOptions::default()
    };
    let s = Instant::now();
    train(cfg, set, &opts, &mut |p| {
        if let (Progress::Epoch(r), false) = (p, quiet) {
            eprintln!(
                "bench gcn: {threads} thread(s), epoch {} of {epochs}: {:.1} s",
                r.epoch, r.seconds
            );
        }
    });
    s.elapsed().as_secs_f64()
}

/// A synthetic sequence for the default student: frame t's lists hold `m + t` first three
/// times in four, then other map images.
fn ranked_sequence(rng: &mut Rng, spec: &AlignedSpec, n: usize) -> RankedSequence {
    let m = rng.below(n - spec.window);
    let nodes = (0..spec.nodes())
        .map(|node| node_list(rng, m + node / spec.attributes.len(), spec.top_k, n))
        .collect();
    RankedSequence { nodes, label: None }
}

/// `top_k` distinct map images of `n`, `near` first three times in four.
fn node_list(rng: &mut Rng, near: usize, top_k: usize, n: usize) -> Vec<u32> {
    let mut list = Vec::with_capacity(top_k);
    if rng.below(4) != 0 {
        list.push(near as u32);
    }
    while list.len() < top_k.min(n) {
        let j = rng.below(n) as u32;
        if !list.contains(&j) {
            list.push(j);
        }
    }
    list
}

/// The default student: (one per call, batched) µs per sequence, and training seconds (NaN
/// when skipped) with its sequence count and epochs.
fn time_default_student(a: &BenchArgs) -> Result<StudentReport, BoxError> {
    let n = a.map_images;
    let spec = AlignedSpec {
        teachers: 1,
        attributes: vec![Attribute::Rgb, Attribute::Canny],
        window: gcnloc_truth::sequences::WINDOW,
        spacing_m: 0.0,
        top_k: 64,
        reach: 0,
    };
    if n < 2 * a.classes || n <= spec.window + spec.top_k {
        return Err(format!(
            "--map-images {n}: the default student's map needs at least 2 images per class and more than {}",
            spec.window + spec.top_k
        )
        .into());
    }
    let map_classes: Vec<u32> = (0..n).map(|j| (j * a.classes / n) as u32).collect();
    let mut rng = Rng::new(11);
    // Trained-looking weights: the aligned sum moved a little everywhere.
    let mut student = spec.aligned_sum();
    student
        .weights
        .iter_mut()
        .for_each(|w| *w += (rng.unit() as f32 - 0.5) * 0.1);
    let aligner = Aligner::new(student, map_classes.clone(), a.classes)?;
    let queries: Vec<RankedSequence> = (0..a.graphs)
        .map(|_| ranked_sequence(&mut rng, &spec, n))
        .collect();
    let mut one = Vec::with_capacity(queries.len());
    for (i, q) in queries.iter().enumerate() {
        let s = Instant::now();
        std::hint::black_box(aligner.classify(q)?);
        if i >= 50 {
            one.push(s.elapsed().as_secs_f64() * 1e6);
        }
    }
    let mut batched = Vec::new();
    for chunk in queries.chunks_exact(a.batch) {
        let s = Instant::now();
        std::hint::black_box(aligner.classify_many(chunk)?);
        batched.push(s.elapsed().as_secs_f64() * 1e6 / chunk.len() as f64);
    }
    let opts = AlignedTraining::default();
    let set = TrainingSet {
        versions: (0..n)
            .map(|j| {
                (0..4)
                    .map(|_| {
                        (0..spec.attributes.len())
                            .map(|_| node_list(&mut rng, j, spec.top_k, n))
                            .collect()
                    })
                    .collect()
            })
            .collect(),
        sequences: (0..n - spec.window)
            .map(|j| ((j..j + spec.window).collect(), map_classes[j]))
            .collect(),
    };
    let mut train_s = f64::NAN;
    if !a.no_train {
        let s = Instant::now();
        train_aligned(&spec, map_classes, a.classes, &set, &opts, |r| {
            if !a.json {
                eprintln!(
                    "bench gcn: default student, epoch {} of {}: {:.2} s",
                    r.epoch, opts.epochs, r.seconds
                );
            }
        })?;
        train_s = s.elapsed().as_secs_f64();
    }
    Ok(StudentReport {
        map_images: n,
        window: spec.window,
        slots: spec.attributes.len(),
        top_k: spec.top_k,
        reach: spec.reach,
        infer_us_per_sequence: median(one),
        infer_batched_us_per_sequence: median(batched),
        train_s,
        train_sequences: set.sequences.len(),
        epochs: opts.epochs,
    })
}

pub fn run(a: &BenchArgs) -> Result<(), BoxError> {
    if a.classes < 2 || a.graphs < 100 || a.batch == 0 {
        return Err("--classes ≥ 2, --graphs ≥ 100 and --batch ≥ 1, please".into());
    }
    let cfg = Config {
        input: a.classes,
        hidden: 256,
        classes: a.classes,
        self_loops: true,
        bias: false,
        normalise: false,
    };
    let p = Params::<f32>::init(&cfg, 1);
    let mut rng = Rng::new(7);
    let mvil = mvil_edges(10, 3);
    let graphs: Vec<SceneGraph> = (0..a.graphs)
        .map(|_| random_graph(&mut rng, 30, &mvil, a.classes))
        .collect();
    let (one, batched) = time_inference(&p, &cfg, &graphs, a.batch);
    let svsl = svsl_edges(true);
    let small: Vec<SceneGraph> = (0..a.graphs)
        .map(|_| random_graph(&mut rng, 4, &svsl, a.classes))
        .collect();
    let (svsl_one, svsl_batched) = time_inference(&p, &cfg, &small, a.batch);
    let (mut train_s, mut train_one) = (f64::NAN, f64::NAN);
    if !a.no_train {
        let set: Vec<SceneGraph> = (0..a.train_graphs)
            .map(|_| random_graph(&mut rng, 30, &mvil, a.classes))
            .collect();
        train_s = time_training(&cfg, &set, a.epochs, a.threads, a.json);
        train_one = time_training(&cfg, &set, a.epochs, 1, a.json);
    }
    let student = time_default_student(a)?;
    let report = Report {
        machine: gcnloc_transport::host::machine(),
        classes: a.classes,
        hidden: cfg.hidden,
        infer_us_per_graph: one,
        infer_batched_us_per_graph: batched,
        batch: a.batch,
        svsl_infer_us_per_graph: svsl_one,
        svsl_infer_batched_us_per_graph: svsl_batched,
        train_s,
        train_s_one_thread: train_one,
        train_graphs: a.train_graphs,
        epochs: a.epochs,
        threads: a.threads,
        student,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("machine: {}", report.machine);
        println!(
            "infer MVIL 30 nodes, C = {}: {:.1} µs/graph one at a time, {:.1} µs/graph in batches of {}",
            a.classes, one, batched, a.batch
        );
        println!(
            "infer SVSL 4 nodes:          {:.1} µs/graph one at a time, {:.1} µs/graph in batches of {}",
            svsl_one, svsl_batched, a.batch
        );
        if !a.no_train {
            println!(
                "train {} graphs × {} epochs: {:.1} s on {} threads, {:.1} s on 1",
                a.train_graphs, a.epochs, train_s, a.threads, train_one
            );
        }
        let st = &report.student;
        println!(
            "default student, {} map images, W {} × K {}, top_k {}: {:.1} µs/sequence one at a time, {:.1} µs/sequence in calls of {}",
            st.map_images, st.window, st.slots, st.top_k, st.infer_us_per_sequence,
            st.infer_batched_us_per_sequence, a.batch
        );
        if !a.no_train {
            println!(
                "default student: train {} sequences × {} epochs: {:.2} s on 1 thread",
                st.train_sequences, st.epochs, st.train_s
            );
        }
    }
    Ok(())
}
