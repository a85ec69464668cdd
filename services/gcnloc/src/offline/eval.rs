//! `gcnloc eval`: every method on exactly the same query sequences of a (map, query) pair
//! (docs/method.md): the teacher single view and its vote, SeqSLAM on thumbnails and on the
//! teacher's distances, and students on each graph kind, with the node-feature and
//! self-feature ablations. Several seasons give every ordered pair.

use crate::offline::build_map::{build_bundle, describe, MapRecipe, View};
use crate::offline::default_student::{self, StudentArgs};
use crate::offline::query::{self, MapSide, QueryDescriptors};
use crate::offline::train::{
    fit_student, score, student_ranked_with_confidence, teacher_confidences, teacher_ranked, Fit,
};
use gcnloc_gcn::aligned::Aligner;
use gcnloc_gcn::confidence::{assess, ratio_confidence, two_lowest, Answer};
use gcnloc_gcn::student::{Classifier, GraphSpec};
use gcnloc_gcn::train::TrainOptions;
use gcnloc_shared::graph::{GraphKind, SceneGraph};
use gcnloc_shared::graph::{NodeFeature, SelfFeatures};
use gcnloc_shared::messages::Attribute;
use gcnloc_shared::traversal::{GroundTruthArgs, Traversal};
use gcnloc_teacher::database::MapDatabase;
use gcnloc_teacher::seqslam::{difference_matrix, ranked_classes, search_sequences, SeqSlam};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use crate::BoxError;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The map season (a dataset spec).
    #[arg(long)]
    pub dataset: Option<String>,
    /// The query season.
    #[arg(long)]
    pub query: Option<String>,
    /// Instead of --dataset/--query: several seasons, comma separated; every ordered pair
    /// (map, query) of them is evaluated.
    #[arg(long)]
    pub seasons: Option<String>,
    /// Teachers, comma separated (each builds its own map).
    #[arg(long, default_value = gcnloc_teacher::DEFAULT_TEACHER)]
    pub teachers: String,
    /// How each map's descriptors are stored (see `gcnloc build-map --storage`).
    #[arg(long, default_value = gcnloc_shared::map::Storage::DEFAULT, value_parser = gcnloc_shared::map::parse_storage_option)]
    pub storage: gcnloc_shared::map::StorageChoice,
    /// Leave out depth (and so gcn-mvil-k4): depth is the slowest attribute to compute.
    #[arg(long)]
    pub no_depth: bool,
    /// Leave out the ablation rows (+feat=…, +self=…).
    #[arg(long)]
    pub no_ablations: bool,
    /// Student training: epochs and seed (the rest as `gcnloc train`'s defaults).
    #[arg(long, default_value_t = TrainOptions::default().epochs)]
    pub epochs: usize,
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    pub seed: u64,
    /// How the attribute images are made, map and query alike.
    #[command(flatten)]
    pub attribute_options: crate::offline::build_map::AttributeOptions,
    /// Threads for training and for describing images.
    #[arg(long, default_value_t = super::WORKERS)]
    pub workers: usize,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[command(flatten)]
    pub cache: crate::offline::cache::CacheArgs,
    /// Write the plots (PNG and SVG) into this folder: fig_h (top-1 per season pair and
    /// method), fig_i (SVSL with and without edges), ablation_features (node features),
    /// per_class_<map>_<query> (top-1 per place class along the route).
    #[arg(long)]
    pub plots: Option<PathBuf>,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
    #[command(flatten)]
    pub student: StudentArgs,
}

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub method: String,
    pub teacher: String,
    pub map: String,
    pub query: String,
    pub top1: f64,
    pub recall5: f64,
    pub n: usize,
    /// Average precision of its answers ranked by its confidence (gcnloc_gcn::confidence).
    pub ap: f64,
    /// The highest recall at 99 % and at 100 % precision.
    pub recall_at_p99: f64,
    pub recall_at_p100: f64,
    /// Expected calibration error of its confidence (15 bins).
    pub ece: f64,
    /// For a method with an abstention threshold chosen on the map (the default student):
    /// how often it says "I don't know", for queries of places in the map and not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abstention: Option<default_student::Abstention>,
    /// Inference per query sequence, from its frames' descriptors (describing the images is
    /// common to all methods and not counted).
    pub ms_per_query: f64,
}

#[derive(Serialize)]
struct Report {
    protocol: serde_json::Value,
    results: Vec<Row>,
    /// Wall time per stage, summed over the pairs, in the order first met.
    stages_s: Vec<(String, f64)>,
    total_s: f64,
}

/// Wall time per stage of the eval.
#[derive(Default)]
struct Stages(Vec<(String, f64)>);

impl Stages {
    /// Runs `f`, adding its wall time to `stage`.
    fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        self.add(stage, t0.elapsed().as_secs_f64());
        out
    }

    fn add(&mut self, stage: &str, s: f64) {
        match self.0.iter_mut().find(|(n, _)| n == stage) {
            Some((_, total)) => *total += s,
            None => self.0.push((stage.to_string(), s)),
        }
    }

    fn print(&self, total: f64) {
        eprintln!("eval: wall time by stage");
        for (name, s) in &self.0 {
            eprintln!("  {name:<28} {s:>8.1} s");
        }
        let rest = total - self.0.iter().map(|(_, s)| s).sum::<f64>();
        eprintln!("  {:<28} {:>8.1} s", "other", rest.max(0.0));
        eprintln!("  {:<28} {total:>8.1} s", "total");
    }
}

/// The student variants: (method name, graph spec).
fn variants(no_depth: bool, ablations: bool, gt: &GroundTruthArgs) -> Vec<(String, GraphSpec)> {
    use Attribute::{Canny, Depth, Rgb, Segment};
    let mvil = |attributes: &[Attribute], feature: NodeFeature, selfs: SelfFeatures| GraphSpec {
        kind: GraphKind::Mvil,
        attributes: attributes.to_vec(),
        window: gt.window,
        spacing_m: gt.spacing_m,
        feature,
        self_features: selfs,
    };
    let svsl = |kind: GraphKind| GraphSpec {
        kind,
        attributes: vec![Rgb],
        window: 1,
        spacing_m: gt.spacing_m,
        feature: NodeFeature::ReciprocalRank,
        self_features: SelfFeatures::Kept,
    };
    let (rr, kept) = (NodeFeature::ReciprocalRank, SelfFeatures::Kept);
    let k3 = Attribute::DEFAULT;
    let mut v = vec![
        ("gcn-svsl".to_string(), svsl(GraphKind::Svsl)),
        ("gcn-svsl-noedges".to_string(), svsl(GraphKind::SvslNoEdges)),
        ("gcn-mvil-k2".to_string(), mvil(&[Rgb, Canny], rr, kept)),
        ("gcn-mvil-k3".to_string(), mvil(&k3, rr, kept)),
    ];
    if !no_depth {
        v.push((
            "gcn-mvil-k4".into(),
            mvil(&[Rgb, Canny, Segment, Depth], rr, kept),
        ));
    }
    if ablations {
        for f in [NodeFeature::Raw, NodeFeature::Distance, NodeFeature::Rank] {
            v.push((format!("gcn-mvil-k3+feat={}", f.name()), mvil(&k3, f, kept)));
        }
        v.push((
            "gcn-mvil-k3+self=out".into(),
            mvil(&k3, rr, SelfFeatures::Out),
        ));
    }
    v
}

/// SeqSLAM's answer for every query sequence, with its confidence (1 − s₁/s₂ between the
/// best trajectory score of the best and of the second class). `column(k)` is query frame
/// k's difference column against the n map images: columns are made as the sequences need
/// them and dropped after (`seqslam::search_sequences`), so memory grows with the map, not
/// with map × queries. Two threads, one half of the sequences each.
fn seqslam_ranked(
    n: usize,
    sequences: &[query::Scored],
    column: impl Fn(usize) -> Vec<f32> + Sync,
    map_classes: &[u32],
    classes: usize,
) -> (Vec<Vec<u32>>, Vec<f64>) {
    let s = SeqSlam::default();
    let run = |part: &[query::Scored]| -> Vec<(Vec<u32>, f64)> {
        let frames: Vec<&[usize]> = part.iter().map(|(f, _)| f.as_slice()).collect();
        let mut out = Vec::with_capacity(part.len());
        search_sequences(&s, n, &frames, &column, |_, starts| {
            let mut best = vec![f32::INFINITY; classes];
            for (v, &c) in starts.iter().zip(map_classes) {
                best[c as usize] = best[c as usize].min(*v);
            }
            let (b1, b2) = two_lowest(&best);
            out.push((
                ranked_classes(starts, map_classes, classes),
                ratio_confidence(b1, b2),
            ));
        });
        out
    };
    let (first, second) = sequences.split_at(sequences.len().div_ceil(2));
    let (a, b) = std::thread::scope(|scope| {
        let a = scope.spawn(|| run(first));
        let b = run(second);
        (a.join().expect("the SeqSLAM thread panicked"), b)
    });
    a.into_iter().chain(b).unzip()
}

/// Per query sequence of one method: (truth, predicted class), and its confidence.
pub struct Detail {
    pub method: String,
    pub map: String,
    pub query: String,
    pub answers: Vec<(Option<u32>, u32)>,
    pub confidence: gcnloc_gcn::confidence::Assessment,
    pub classes: usize,
}

/// Methods whose per-class accuracy is plotted along the route, and whose precision–recall
/// and reliability are plotted.
const STRIP: [&str; 7] = [
    "teacher-nn/",
    "teacher-vote/",
    "seqslam/",
    "seqslam",
    "aligned-rr/",
    "student",
    "gcn-mvil-k3",
];

/// One (map, query) pair, every teacher and method.
fn evaluate_pair(
    a: &EvalArgs,
    map_spec: &str,
    query_spec: &str,
    details: &mut Vec<Detail>,
    stages: &mut Stages,
) -> Result<Vec<Row>, BoxError> {
    let gt = &a.ground_truth;
    let map = Traversal::open(map_spec, &gt.class_settings())?;
    let query = Traversal::open(query_spec, &gt.class_settings())?;
    let mut rows = Vec::new();
    let mut row = |method: &str,
                   teacher: &str,
                   (ranked, sure): (&[Vec<u32>], &[f64]),
                   truth: &[Option<u32>],
                   secs: f64| {
        let s = score(ranked, truth);
        let answers: Vec<Answer> = ranked
            .iter()
            .zip(sure)
            .zip(truth)
            .map(|((r, &confidence), t)| Answer {
                correct: t.is_some() && r.first() == t.as_ref(),
                confidence,
                seen: t.is_some(),
            })
            .collect();
        let c = assess(&answers);
        if STRIP
            .iter()
            .any(|m| method == *m || (m.ends_with('/') && method.starts_with(m)))
        {
            details.push(Detail {
                method: method.into(),
                map: map_spec.into(),
                query: query_spec.into(),
                answers: truth
                    .iter()
                    .zip(ranked)
                    .map(|(t, r)| (*t, r.first().copied().unwrap_or(u32::MAX)))
                    .collect(),
                confidence: c.clone(),
                classes: ranked.first().map_or(0, |r| r.len()),
            });
        }
        Row {
            method: method.into(),
            teacher: teacher.into(),
            map: map_spec.into(),
            query: query_spec.into(),
            top1: s.top1,
            recall5: s.recall5,
            n: s.n,
            ap: c.ap,
            recall_at_p99: c.recall_at_p99,
            recall_at_p100: c.recall_at_p100,
            ece: c.ece,
            abstention: None,
            ms_per_query: secs * 1e3 / s.n.max(1) as f64,
        }
    };
    let mut seqslam_done = false;
    for teacher in a.teachers.split(',').map(str::trim) {
        let mut attributes = vec![Attribute::Rgb, Attribute::Canny, Attribute::Segment];
        if !a.no_depth {
            attributes.push(Attribute::Depth);
        }
        eprintln!("eval: {map_spec} → {query_spec}, teacher {teacher}: building the map ...");
        let bundle = stages.time("describe map", || {
            build_bundle(&MapRecipe {
                dataset: map_spec.into(),
                teacher: teacher.into(),
                attributes: attributes.clone(),
                settings: a.attribute_options.settings()?,
                workers: a.workers,
                storage: a.storage.0,
                ground_truth: gt.clone(),
            })
        })?;
        let side = MapSide {
            bundle: &bundle,
            traversal: &map,
            spec: map_spec,
            gt,
            workers: a.workers,
            vectors: None,
        };
        let tid = gcnloc_teacher::project::short_id(&bundle.teacher);
        let mut views: Vec<View> = attributes.iter().map(|&x| View::Whole(x)).collect();
        views.extend(&View::svsl()[1..]);
        eprintln!("eval: describing the query frames ...");
        let qd: QueryDescriptors = stages.time("describe query", || {
            query::describe_query(&bundle, &map, &query, query_spec, gt, &views, a.workers)
        })?;
        let truth: Vec<Option<u32>> = qd.sequences.iter().map(|(_, t)| *t).collect();

        // The teacher alone.
        let t0 = Instant::now();
        let rgb = stages.time("rank (class vectors)", || {
            qd.vectors(
                &bundle,
                &[View::Whole(Attribute::Rgb)],
                NodeFeature::ReciprocalRank,
            )
        })?;
        let ((nn, vote), (nn_sure, vote_sure)) = stages.time("score", || {
            (teacher_ranked(&rgb), teacher_confidences(&rgb))
        });
        let secs = t0.elapsed().as_secs_f64();
        rows.push(row(
            &format!("teacher-nn/{tid}"),
            &tid,
            (&nn, &nn_sure),
            &truth,
            secs,
        ));
        rows.push(row(
            &format!("teacher-vote/{tid}"),
            &tid,
            (&vote, &vote_sure),
            &truth,
            secs,
        ));

        // SeqSLAM over the teacher's distances (RGB descriptors, L2).
        let positions = query::map_positions(&bundle, &map, map_spec)?;
        let mut columns: Vec<usize> = qd.descriptors.keys().copied().collect();
        columns.sort_unstable();
        let map_classes: Vec<u32> = bundle.frames.iter().map(|f| f.class).collect();
        let db = MapDatabase::from_bundle(&bundle, Attribute::Rgb)?;
        let t0 = Instant::now();
        let n = bundle.frames.len();
        let classes = bundle.classes.len();
        let seqslam_started = Instant::now();
        // Map image i against query frame k, by the difference itself summed in order (the
        // sum ‖q‖² + ‖x‖² − 2 q·x, or even another summation order, moves this row by a
        // point on the Nordland halves: the contrast enhancement magnifies the last bits
        // where the local spread is near zero — docs/results.md).
        let l2 = |q: &[f32], x: &[f32]| -> f32 {
            x.iter()
                .zip(q)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
                .sqrt()
        };
        let map_rows = db.descriptors(0..n);
        let hog_column = |k: usize| -> Vec<f32> {
            let q = &qd.descriptors[&k][0];
            map_rows.chunks_exact(db.dim()).map(|x| l2(q, x)).collect()
        };
        let ranked = seqslam_ranked(n, &qd.sequences, hog_column, &map_classes, classes);
        stages.add("seqslam", seqslam_started.elapsed().as_secs_f64());
        let secs = t0.elapsed().as_secs_f64();
        let name = format!("seqslam/{tid}");
        rows.push(row(&name, &tid, (&ranked.0, &ranked.1), &truth, secs));

        // SeqSLAM proper: thumbnails (once per pair).
        if !seqslam_done {
            seqslam_done = true;
            let rgb_only = [View::Whole(Attribute::Rgb)];
            let thumbs = |spec: &str, frames: &[usize]| -> Result<Vec<f32>, BoxError> {
                Ok(describe(
                    spec,
                    gt,
                    "thumbnail",
                    &rgb_only,
                    &[Vec::new()],
                    &bundle.attribute_settings,
                    None,
                    frames,
                    a.workers,
                    "thumbnails",
                )?
                .into_iter()
                .flat_map(|(_, d)| d.into_iter().next().expect("one view"))
                .collect())
            };
            let map_t = stages.time("describe (thumbnails)", || thumbs(map_spec, &positions))?;
            let query_t = stages.time("describe (thumbnails)", || thumbs(query_spec, &columns))?;
            let t0 = Instant::now();
            let dim = gcnloc_teacher::thumbnail::WIDTH * gcnloc_teacher::thumbnail::HEIGHT;
            let at: HashMap<usize, usize> =
                columns.iter().enumerate().map(|(j, &k)| (k, j)).collect();
            let thumb_column =
                |k: usize| difference_matrix(&map_t, &query_t[at[&k] * dim..][..dim], dim);
            let ranked = seqslam_ranked(n, &qd.sequences, thumb_column, &map_classes, classes);
            let secs = t0.elapsed().as_secs_f64();
            stages.add("seqslam", secs);
            rows.push(row(
                "seqslam",
                "thumbnail",
                (&ranked.0, &ranked.1),
                &truth,
                secs,
            ));
        }

        // The unlearned aligned sum of image-level reciprocal ranks, and the default
        // student, which starts from it.
        let spec = a.student.spec(gt)?;
        let nodes = stages.time("rank (image lists)", || {
            default_student::query_nodes(&bundle, &qd, &spec)
        })?;
        let sequences = default_student::query_sequences(&qd, &nodes);
        type Ranked = (Vec<Vec<u32>>, Vec<f64>);
        let aligned = |student| -> Result<(Ranked, f64), BoxError> {
            let c = Aligner::new(
                student,
                default_student::map_classes(&bundle),
                bundle.classes.len(),
            )?;
            let t0 = Instant::now();
            let (mut ranked, mut sure) = (Vec::new(), Vec::new());
            for q in &sequences {
                let p = c.classify(q)?;
                ranked.push(p.top5.iter().map(|(k, _)| *k).collect());
                sure.push(p.probability as f64);
            }
            Ok(((ranked, sure), t0.elapsed().as_secs_f64()))
        };
        let (ranked, secs) = stages.time("score", || aligned(spec.aligned_sum()))?;
        rows.push(row(
            &format!("aligned-rr/{tid}"),
            &tid,
            (&ranked.0, &ranked.1),
            &truth,
            secs,
        ));
        eprintln!("eval: training student ...");
        let set = stages.time("student training set", || {
            default_student::training_set(&side, &spec, &a.student)
        })?;
        let mut student = stages.time("train student", || {
            gcnloc_gcn::aligned::train_aligned(
                &spec,
                default_student::map_classes(&bundle),
                bundle.classes.len(),
                &set,
                &a.student.training(a.seed),
                |_| {},
            )
        })?;
        stages.time("calibrate student", || {
            default_student::calibrate(&mut student, &side, &a.student, a.seed)
        })?;
        let abstain_below = student.calibration.abstain_below as f64;
        let (ranked, secs) = stages.time("score", || aligned(student))?;
        let mut r = row("student", &tid, (&ranked.0, &ranked.1), &truth, secs);
        r.abstention = Some(default_student::Abstention::of(
            &ranked.0,
            &ranked.1,
            &truth,
            abstain_below,
        ));
        rows.push(r);

        // The students.
        for (name, spec) in variants(a.no_depth, !a.no_ablations, gt) {
            eprintln!("eval: training {name} ...");
            let fit = Fit {
                options: TrainOptions {
                    epochs: a.epochs,
                    seed: a.seed,
                    threads: a.workers.max(1),
                    ..TrainOptions::default()
                },
                validation: 0.0,
                ..Fit::default()
            };
            let student =
                stages.time(&format!("train {name}"), || fit_student(&side, &spec, &fit))?;
            let c = Classifier::new(student)?;
            let set = stages.time("rank (class vectors)", || {
                qd.vectors(&bundle, &query::views(&spec), spec.feature)
            })?;
            let t0 = Instant::now();
            let graphs: Vec<SceneGraph> = (0..set.sequences.len())
                .map(|i| set.graph(i, &spec))
                .collect();
            let ranked = student_ranked_with_confidence(&c, &graphs)?;
            stages.add("score", t0.elapsed().as_secs_f64());
            rows.push(row(
                &name,
                &tid,
                (&ranked.0, &ranked.1),
                &truth,
                t0.elapsed().as_secs_f64(),
            ));
        }
    }
    Ok(rows)
}

fn print_table(rows: &[Row], heading: bool) {
    if heading {
        println!(
            "{:<26} {:<10} {:>6} {:>9} {:>6} {:>7} {:>8} {:>6} {:>5} {:>11}",
            "method",
            "teacher",
            "top-1",
            "recall@5",
            "AP",
            "R@P99",
            "R@P100",
            "ECE",
            "n",
            "ms/query"
        );
    }
    let mut last = None;
    for r in rows {
        let pair = (r.map.as_str(), r.query.as_str());
        if last != Some(pair) {
            println!("-- map {} → query {}", r.map, r.query);
            last = Some(pair);
        }
        println!(
            "{:<26} {:<10} {:>6.3} {:>9.3} {:>6.3} {:>7.3} {:>8.3} {:>6.3} {:>5} {:>11.3}",
            r.method,
            r.teacher,
            r.top1,
            r.recall5,
            r.ap,
            r.recall_at_p99,
            r.recall_at_p100,
            r.ece,
            r.n,
            r.ms_per_query
        );
        if let Some(x) = &r.abstention {
            println!("  {}", x.line(&r.method));
        }
    }
}

pub fn run(a: &EvalArgs) -> Result<(), BoxError> {
    let pairs: Vec<(String, String)> = match (&a.seasons, &a.dataset, &a.query) {
        (Some(list), None, None) => {
            let s: Vec<String> = list.split(',').map(|x| x.trim().to_string()).collect();
            if s.len() < 2 {
                return Err("--seasons needs at least two datasets".into());
            }
            s.iter()
                .flat_map(|m| {
                    s.iter()
                        .filter(move |q| *q != m)
                        .map(move |q| (m.clone(), q.clone()))
                })
                .collect()
        }
        (None, Some(m), Some(q)) => vec![(m.clone(), q.clone())],
        _ => return Err("give --dataset and --query, or --seasons (not both)".into()),
    };
    let started = Instant::now();
    a.cache.configure()?;
    let mut rows = Vec::new();
    let mut details = Vec::new();
    let mut stages = Stages::default();
    for (i, (m, q)) in pairs.iter().enumerate() {
        let pair = evaluate_pair(a, m, q, &mut details, &mut stages)?;
        // Each pair's table as soon as it is done: a long eval shows its results as it goes.
        print_table(&pair, i == 0);
        rows.extend(pair);
    }
    if let Some(dir) = &a.plots {
        stages.time("plots", || {
            write_plots(dir, &rows, &details).map_err(super::failed)
        })?;
    }
    let total_s = started.elapsed().as_secs_f64();
    stages.print(total_s);
    if let Some(c) = crate::offline::cache::get() {
        eprintln!("eval: cache: {}", c.summary());
    }
    eprintln!("eval: {} rows in {total_s:.1} s", rows.len());
    if let Some(path) = &a.json {
        let gt = &a.ground_truth;
        let report = Report {
            protocol: serde_json::json!({
                "pairs": pairs,
                "classes": format!("{:?}", gt.class_settings()),
                "window": gt.window,
                "spacing_m": gt.spacing_m,
                "min_map_images": gt.min_map_images,
                "single_view_scored_on": "the first frame of each sequence",
                "epochs": a.epochs,
                "seed": a.seed,
                "teachers": a.teachers,
                "segment_size": a.attribute_options.segment_size,
                "cache": crate::offline::cache::get().map(|c| c.report()),
                "student": format!("{:?}", a.student),
                "machine": crate::host::machine(),
            }),
            results: rows,
            stages_s: stages.0,
            total_s,
        };
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .map_err(|e| super::failed(format!("{}: {e}", path.display())))?;
        eprintln!("eval: wrote {}", path.display());
    }
    Ok(())
}

/// A short name of a season for plots: the last folder of its spec.
fn short(spec: &str) -> String {
    let path = spec.split_once(':').map_or(spec, |(_, p)| p);
    let path = path.split(',').next().unwrap_or(path);
    let name = std::path::Path::new(path)
        .file_name()
        .map_or_else(|| path.to_string(), |f| f.to_string_lossy().into_owned());
    // Safe in a file name (a dot would be taken for an extension).
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

fn write_plots(dir: &std::path::Path, rows: &[Row], details: &[Detail]) -> Result<(), BoxError> {
    use crate::offline::plots::{bar_chart, line_chart, Bars, Lines};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut pairs: Vec<(String, String)> = Vec::new();
    for r in rows {
        let p = (r.map.clone(), r.query.clone());
        if !pairs.contains(&p) {
            pairs.push(p);
        }
    }
    let groups: Vec<String> = pairs
        .iter()
        .map(|(m, q)| format!("{} → {}", short(m), short(q)))
        .collect();
    let top1 = |method: &str| -> Vec<f64> {
        pairs
            .iter()
            .map(|(m, q)| {
                rows.iter()
                    .find(|r| &r.map == m && &r.query == q && r.method == method)
                    .map_or(0.0, |r| r.top1)
            })
            .collect()
    };
    let mut methods: Vec<String> = Vec::new();
    for r in rows {
        if !methods.contains(&r.method) {
            methods.push(r.method.clone());
        }
    }
    let chart = |file: &str, title: &str, keep: &dyn Fn(&str) -> bool| -> Result<(), BoxError> {
        bar_chart(
            &dir.join(file),
            &Bars {
                title: title.into(),
                y_label: "top-1 accuracy".into(),
                groups: groups.clone(),
                series: methods
                    .iter()
                    .filter(|m| keep(m))
                    .map(|m| (m.clone(), top1(m)))
                    .collect(),
            },
        )
    };
    chart("fig_h", "Top-1 per season pair (map → query)", &|m| {
        !m.contains('+') && m != "gcn-svsl-noedges"
    })?;
    chart("fig_i", "SVSL graphs with and without edges", &|m| {
        m.starts_with("gcn-svsl")
    })?;
    chart(
        "ablation_features",
        "Node features of the student (MVIL, K = 3)",
        &|m| m == "gcn-mvil-k3" || m.starts_with("gcn-mvil-k3+feat="),
    )?;
    // The details of one (map, query) pair.
    let of_pair = |m: &String, q: &String| -> Vec<&Detail> {
        details
            .iter()
            .filter(|d| &d.map == m && &d.query == q)
            .collect()
    };
    for (m, q) in &pairs {
        let ds = of_pair(m, q);
        let classes = ds.iter().map(|d| d.classes).max().unwrap_or(0);
        let series = ds
            .iter()
            .map(|d| {
                let mut hit = vec![(0usize, 0usize); classes];
                for (t, p) in &d.answers {
                    if let Some(t) = t {
                        let h = &mut hit[*t as usize];
                        h.1 += 1;
                        h.0 += (p == t) as usize;
                    }
                }
                let acc = hit
                    .iter()
                    .map(|(c, n)| if *n > 0 { *c as f64 / *n as f64 } else { 0.0 })
                    .collect();
                (d.method.clone(), acc)
            })
            .collect();
        bar_chart(
            &dir.join(format!("per_class_{}_{}", short(m), short(q))),
            &Bars {
                title: format!(
                    "Top-1 per place class along the route, {} → {}",
                    short(m),
                    short(q)
                ),
                y_label: "top-1 accuracy".into(),
                groups: (0..classes).map(|c| c.to_string()).collect(),
                series,
            },
        )?;
    }
    // Precision–recall of every method on one figure, and how its confidence compares with
    // its accuracy (reliability), per pair.
    for (m, q) in &pairs {
        let ds = of_pair(m, q);
        let pr = |d: &Detail| {
            let pts = d.confidence.curve.iter().map(|&(_, r, p)| (r, p)).collect();
            (format!("{} (AP {:.3})", d.method, d.confidence.ap), pts)
        };
        let reliability = |d: &Detail| {
            let b = &d.confidence.reliability;
            let pts = b.iter().map(|b| (b.confidence, b.accuracy)).collect();
            (format!("{} (ECE {:.3})", d.method, d.confidence.ece), pts)
        };
        type Series<'a> = &'a dyn Fn(&Detail) -> (String, Vec<(f64, f64)>);
        let charts: [(&str, &str, &str, &str, Series, bool); 2] = [
            ("pr", "Precision–recall", "recall", "precision", &pr, false),
            (
                "reliability",
                "Reliability",
                "confidence",
                "accuracy",
                &reliability,
                true,
            ),
        ];
        for (file, title, x, y, series, diagonal) in charts {
            line_chart(
                &dir.join(format!("{file}_{}_{}", short(m), short(q))),
                &Lines {
                    title: format!("{title}, {} → {}", short(m), short(q)),
                    x_label: x.into(),
                    y_label: y.into(),
                    series: ds.iter().map(|d| series(d)).collect(),
                    diagonal,
                },
            )?;
        }
    }
    eprintln!("eval: plots in {}", dir.display());
    Ok(())
}
