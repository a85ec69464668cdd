//! `gcnloc train`: trains the student on the map and writes it into the map bundle;
//! optionally scores it on a query traversal beside the teacher. The default student is the
//! learned alignment of image-level ranks ([`crate::offline::default_student`]); `--paper` trains the
//! paper's GCN on the map's own scene graphs instead.

use crate::offline::default_student::{self, StudentArgs};
use crate::offline::map_vectors::MapVectors;
use crate::offline::query::{self, MapSide, QuerySet};
use gcnloc_gcn::aligned::Aligner;
use gcnloc_gcn::model::Config;
use gcnloc_gcn::student::{Classifier, GraphSpec, Prediction, StoredStudent, Student};
use gcnloc_gcn::train::{train, Progress, TrainOptions};
use gcnloc_shared::graph::{GraphKind, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_shared::map::MapBundle;
use gcnloc_shared::messages::{Attribute, AttributeList};
use gcnloc_shared::traversal::{GroundTruthArgs, Traversal};
use gcnloc_teacher::ranking::reciprocal_ranks;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

use crate::BoxError;

#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// The map traversal the bundle was built from (its dataset spec).
    pub dataset: String,
    /// The map bundle (from `gcnloc build-map`); the student is written into it.
    #[arg(long)]
    pub map: PathBuf,
    /// Write the bundle with the student here instead of over --map.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Train the paper's student (a GCN over class reciprocal-rank vectors) instead of the
    /// default one. The options from --kind to --validation are the paper's student's.
    #[arg(long)]
    pub paper: bool,
    #[command(flatten)]
    pub student: StudentArgs,
    #[command(flatten)]
    pub cache: crate::offline::cache::CacheArgs,
    /// Graph kind: mvil (W frames × K attributes), svsl (whole image and three boxes, star
    /// edges), svsl-noedges.
    #[arg(long, default_value = "mvil", value_parser = GraphKind::from_name)]
    pub kind: GraphKind,
    /// MVIL node attributes, RGB first, comma separated (default: all of the bundle's).
    #[arg(long)]
    pub attributes: Option<AttributeList>,
    /// Node feature: rr (reciprocal ranks), rank, dist, raw (the descriptor).
    #[arg(long, default_value = "rr", value_parser = NodeFeature::parse_node_feature)]
    pub feature: NodeFeature,
    /// The map's own teacher vectors: kept (each image still in the database, the
    /// authors' code), out (the image left out) or out-window (the image and the W map
    /// images before and after it left out). See docs/results.md.
    #[arg(long, default_value = "kept", value_parser = SelfFeatures::parse)]
    pub self_features: SelfFeatures,
    #[arg(long, default_value_t = TrainOptions::default().epochs)]
    pub epochs: usize,
    #[arg(long, default_value_t = TrainOptions::default().batch)]
    pub batch: usize,
    #[arg(long, default_value_t = TrainOptions::default().learning_rate)]
    pub learning_rate: f32,
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    pub seed: u64,
    /// Threads computing each batch's gradient.
    #[arg(long, default_value_t = TrainOptions::default().threads)]
    pub threads: usize,
    /// Width of the two graph layers.
    #[arg(long, default_value_t = Fit::default().hidden)]
    pub hidden: usize,
    /// Sum over neighbours only, without the node itself (the authors' code).
    #[arg(long)]
    pub no_self_loops: bool,
    /// Biases in the graph layers (the authors' code).
    #[arg(long)]
    pub bias: bool,
    /// Standardise each node vector (mean 0, sd 1) before the first layer.
    #[arg(long)]
    pub normalise: bool,
    /// Share of each class's map sequences held out for validation (the last ones of the
    /// class along the route).
    #[arg(long, default_value_t = Fit::default().validation)]
    pub validation: f64,
    /// With --paper: train on an outside teacher's vectors of the map's frames (a JSON file:
    /// map id, feature, one vector per map frame and attribute; docs/clients.md) instead of
    /// gcnloc's teacher's, so that the outside teacher gets a student of its own.
    #[arg(long)]
    pub map_vectors: Option<PathBuf>,
    /// Also score the student, the teacher and the teacher's vote on this query traversal.
    #[arg(long)]
    pub query: Option<String>,
    /// With --query: write the student's prediction for every query sequence here (JSON:
    /// last frame index, predicted class, probability, truth).
    #[arg(long)]
    pub predictions: Option<PathBuf>,
    /// Threads describing images (SVSL boxes, query frames).
    #[arg(long, default_value_t = super::WORKERS)]
    pub workers: usize,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
}

/// Top-1, recall@5 and count of predictions against truths.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Score {
    pub top1: f64,
    pub recall5: f64,
    pub n: usize,
}

/// Scores `ranked` (per sequence: class ids, best first) against `truth`.
pub fn score(ranked: &[Vec<u32>], truth: &[Option<u32>]) -> Score {
    let (mut t1, mut t5) = (0, 0);
    for (r, t) in ranked.iter().zip(truth) {
        if let Some(t) = t {
            t1 += (r.first() == Some(t)) as usize;
            t5 += r.iter().take(5).any(|c| c == t) as usize;
        }
    }
    let n = ranked.len().max(1) as f64;
    Score {
        top1: t1 as f64 / n,
        recall5: t5 as f64 / n,
        n: ranked.len(),
    }
}

/// Class ids by decreasing value of `v` (ties by id).
pub fn order_desc(v: &[f32]) -> Vec<u32> {
    let mut o: Vec<u32> = (0..v.len() as u32).collect();
    o.sort_by(|&a, &b| v[b as usize].total_cmp(&v[a as usize]).then(a.cmp(&b)));
    o
}

/// The student's ranked classes for graphs.
pub fn student_ranked(c: &Classifier, graphs: &[SceneGraph]) -> Result<Vec<Vec<u32>>, BoxError> {
    let mut out = Vec::with_capacity(graphs.len());
    for chunk in graphs.chunks(256) {
        let refs: Vec<&SceneGraph> = chunk.iter().collect();
        for p in c.classify(&refs)? {
            out.push(p.top5.iter().map(|(k, _)| *k).collect());
        }
    }
    Ok(out)
}

/// The student's ranked classes for graphs, and its probability of the first.
pub fn student_ranked_with_confidence(
    c: &Classifier,
    graphs: &[SceneGraph],
) -> Result<(Vec<Vec<u32>>, Vec<f64>), BoxError> {
    let (mut ranked, mut sure) = (Vec::with_capacity(graphs.len()), Vec::new());
    for chunk in graphs.chunks(256) {
        let refs: Vec<&SceneGraph> = chunk.iter().collect();
        for p in c.classify(&refs)? {
            ranked.push(p.top5.iter().map(|(k, _)| *k).collect());
            sure.push(p.probability as f64);
        }
    }
    Ok((ranked, sure))
}

/// The confidences of [`teacher_ranked`]'s answers: for the single view, 1 − d₁/d₂ between
/// its best and second class distances; for the vote, the winner's share of the summed
/// reciprocal ranks.
pub fn teacher_confidences(q: &QuerySet) -> (Vec<f64>, Vec<f64>) {
    let mut nn = Vec::new();
    let mut vote = Vec::new();
    for (frames, _) in &q.sequences {
        let (d1, d2) = gcnloc_gcn::confidence::two_lowest(&q.rgb_distances[&frames[0]]);
        nn.push(gcnloc_gcn::confidence::ratio_confidence(d1, d2));
        let mut sum = vec![0f64; q.classes];
        for k in frames {
            for (s, r) in sum.iter_mut().zip(reciprocal_ranks(&q.rgb_distances[k])) {
                *s += r as f64;
            }
        }
        let total: f64 = sum.iter().sum();
        let top = sum.iter().copied().fold(0.0, f64::max);
        vote.push(if total > 0.0 { top / total } else { 0.0 });
    }
    (nn, vote)
}

/// The teacher's single-view ranking (RGB, first frame) and its vote over the W RGB frames.
pub fn teacher_ranked(q: &QuerySet) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
    let mut nn = Vec::new();
    let mut vote = Vec::new();
    for (frames, _) in &q.sequences {
        let d = &q.rgb_distances[&frames[0]];
        nn.push(order_desc(&reciprocal_ranks(d)));
        let mut sum = vec![0f32; q.classes];
        for k in frames {
            for (s, r) in sum.iter_mut().zip(reciprocal_ranks(&q.rgb_distances[k])) {
                *s += r;
            }
        }
        vote.push(order_desc(&sum));
    }
    (nn, vote)
}

/// One graph at a time, as the live gcn service classifies. `last_frame` is the frame the
/// live graph service would make the graph at: the sequence's last (MVIL) or the single
/// frame (SVSL: the sequence's first, where single-view methods are scored).
fn write_predictions(
    path: &std::path::Path,
    c: &Classifier,
    graphs: &[SceneGraph],
    set: &QuerySet,
    kind: GraphKind,
) -> Result<(), BoxError> {
    let mut rows = Vec::with_capacity(graphs.len());
    for (g, (frames, truth)) in graphs.iter().zip(&set.sequences) {
        let p = c.classify(&[g])?.remove(0);
        let frame = match kind {
            GraphKind::Mvil => frames[frames.len() - 1],
            _ => frames[0],
        };
        rows.push((frame, p, *truth, false));
    }
    write_answers(path, &rows)
}

/// Splits graphs into (train, validation): the last `share` of each class's graphs (in
/// route order) are held out, when a class has at least two.
fn split(graphs: Vec<SceneGraph>, share: f64) -> (Vec<SceneGraph>, Vec<SceneGraph>) {
    let mut per_class: std::collections::BTreeMap<Option<u32>, usize> = Default::default();
    for g in &graphs {
        *per_class.entry(g.label).or_default() += 1;
    }
    let mut seen: std::collections::BTreeMap<Option<u32>, usize> = Default::default();
    let (mut tr, mut va) = (Vec::new(), Vec::new());
    for g in graphs {
        let n = per_class[&g.label];
        let hold = if n >= 2 {
            ((n as f64 * share).ceil() as usize).min(n - 1)
        } else {
            0
        };
        let i = seen.entry(g.label).or_default();
        *i += 1;
        if *i > n - hold {
            va.push(g);
        } else {
            tr.push(g);
        }
    }
    (tr, va)
}

pub fn graph_spec(a: &TrainArgs, bundle: &MapBundle) -> Result<GraphSpec, BoxError> {
    let kind = a.kind;
    let attributes: Vec<Attribute> = match &a.attributes {
        Some(list) => list.0.clone(),
        None => {
            let mut names: Vec<Attribute> = bundle
                .attribute_names()
                .iter()
                .filter_map(|s| Attribute::parse(s))
                .collect();
            names.sort_by_key(|&n| n != Attribute::Rgb);
            names
        }
    };
    if attributes.first() != Some(&Attribute::Rgb) {
        return Err(format!(
            "--attributes must start with rgb (got {})",
            Attribute::list_name(&attributes)
        )
        .into());
    }
    query::check_attributes(bundle, &attributes, &a.map, "")?;
    query::self_mode(a.self_features, 0)?;
    Ok(GraphSpec {
        kind,
        attributes: match kind {
            GraphKind::Mvil => attributes,
            _ => vec![Attribute::Rgb],
        },
        window: match kind {
            GraphKind::Mvil => a.ground_truth.window,
            _ => 1,
        },
        spacing_m: a.ground_truth.spacing_m,
        feature: a.feature,
        self_features: a.self_features,
    })
}

/// How to train, beyond the graphs.
#[derive(Debug, Clone, Copy)]
pub struct Fit {
    pub options: TrainOptions,
    pub hidden: usize,
    pub self_loops: bool,
    pub bias: bool,
    pub normalise: bool,
    /// Share of each class's graphs held out.
    pub validation: f64,
    /// Show a progress bar and a line per epoch.
    pub verbose: bool,
}

impl Default for Fit {
    /// The paper's student: 256-wide layers, self-loops, no graph-layer biases, raw inputs,
    /// a tenth of each class held out; quiet.
    fn default() -> Self {
        Self {
            options: TrainOptions::default(),
            hidden: 256,
            self_loops: true,
            bias: false,
            normalise: false,
            validation: 0.1,
            verbose: false,
        }
    }
}

/// Trains a student on the map's own graphs of `spec` (validation share held out).
pub fn fit_student(side: &MapSide, spec: &GraphSpec, fit: &Fit) -> Result<Student, BoxError> {
    let (bundle, map_spec) = (side.bundle, side.spec);
    let graphs = query::map_graphs(side, spec)?;
    if graphs.is_empty() {
        return Err(format!(
            "{map_spec}: no training graph (no {} sequence of {} frames inside a class)",
            spec.kind.name(),
            spec.window
        )
        .into());
    }
    let dim = graphs[0].dim;
    let (train_set, validation) = split(graphs, fit.validation);
    if fit.verbose {
        eprintln!(
            "train: {} {} graphs of {} nodes ({} attributes, feature {}, self-features {}), {} held out; {} classes",
            train_set.len(),
            spec.kind.name(),
            spec.nodes(),
            Attribute::list_name(&spec.attributes),
            spec.feature.name(),
            spec.self_features.name(),
            validation.len(),
            bundle.classes.len()
        );
    }
    let cfg = Config {
        input: dim,
        hidden: fit.hidden.max(1),
        classes: bundle.classes.len(),
        self_loops: fit.self_loops,
        bias: fit.bias,
        normalise: fit.normalise,
    };
    let opts = fit.options;
    let batches = train_set.len().div_ceil(opts.batch.max(1)) as u64;
    let bar = if fit.verbose {
        ProgressBar::new(batches * opts.epochs as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] epoch {msg}").expect("template"),
    );
    let (params, epochs) = train(&cfg, &train_set, &opts, &mut |p| match p {
        Progress::Batch { epoch, .. } => {
            bar.inc(1);
            bar.set_message(format!("{epoch}/{}", opts.epochs));
        }
        Progress::Epoch(r) if fit.verbose => bar.println(format!(
            "train: epoch {}/{}: loss {:.4}, train accuracy {:.3} ({:.1} s)",
            r.epoch, opts.epochs, r.loss, r.train_accuracy, r.seconds
        )),
        Progress::Epoch(_) => {}
    });
    bar.finish_and_clear();
    let trained = Student::new(cfg, spec.clone(), &params, epochs, None, train_set.len());
    let classifier = Classifier::new(trained)?;
    let validation_accuracy = if validation.is_empty() {
        None
    } else {
        let ranked = student_ranked(&classifier, &validation)?;
        let truth: Vec<Option<u32>> = validation.iter().map(|g| g.label).collect();
        Some(score(&ranked, &truth).top1 as f32)
    };
    if let (Some(v), true) = (validation_accuracy, fit.verbose) {
        eprintln!(
            "train: validation accuracy {v:.3} on {} held-out map graphs",
            validation.len()
        );
    }
    let mut student = classifier.student;
    student.validation_accuracy = validation_accuracy;
    Ok(student)
}

/// Writes one row per query sequence (JSON: last frame index, predicted class, probability,
/// truth) — what the live gcn service answers for the graph that ends at that frame.
/// (the frame the live pipeline answers at, the answer, the truth, "I don't know").
type Answered = (usize, Prediction, Option<u32>, bool);

fn write_answers(path: &std::path::Path, answers: &[Answered]) -> Result<(), BoxError> {
    let rows: Vec<serde_json::Value> = answers
        .iter()
        .map(|(frame, p, truth, unknown)| {
            serde_json::json!({
                "last_frame": frame,
                "class": p.class,
                "probability": p.probability,
                "truth": truth,
                "unknown": unknown,
            })
        })
        .collect();
    std::fs::write(path, serde_json::to_string_pretty(&rows)?)
        .map_err(|e| super::failed(format!("{}: {e}", path.display())))?;
    Ok(())
}

impl TrainArgs {
    /// The map side of training: `bundle` of the traversal `map` (the dataset argument).
    fn map_side<'a>(
        &'a self,
        bundle: &'a MapBundle,
        map: &'a Traversal,
        gt: &'a GroundTruthArgs,
        vectors: Option<&'a MapVectors>,
    ) -> MapSide<'a> {
        MapSide {
            bundle,
            traversal: map,
            spec: &self.dataset,
            gt,
            workers: self.workers,
            vectors,
        }
    }

    /// Refuses settings that would train a useless student or are silently changed, before
    /// any work (`gcnloc train` exits 2 on them).
    pub fn check(&self) -> Result<(), String> {
        if self.map_vectors.is_some() && !self.paper {
            return Err(
                "--map-vectors trains the paper's student (--paper) on class vectors; the \
                 default student reads the teacher's nearest map images"
                    .into(),
            );
        }
        if self.map_vectors.is_some() && self.query.is_some() {
            return Err(
                "--query scores with gcnloc's teacher, not the one that wrote --map-vectors: \
                 score an outside teacher's student with gcnloc run"
                    .into(),
            );
        }
        let at_least_one = [
            ("--epochs", self.epochs),
            ("--hidden", self.hidden),
            ("--batch", self.batch),
            ("--threads", self.threads),
            ("--workers", self.workers),
        ];
        if let Some((flag, _)) = at_least_one.iter().find(|(_, v)| *v == 0) {
            return Err(format!("{flag} must be at least 1, not 0"));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(format!(
                "--learning-rate must be a positive number, not {}",
                self.learning_rate
            ));
        }
        if !(self.validation.is_finite() && (0.0..1.0).contains(&self.validation)) {
            return Err(format!(
                "--validation is the share of graphs held out, in [0, 1), not {}",
                self.validation
            ));
        }
        self.student.check()
    }
}

pub fn run(a: &TrainArgs) -> Result<(), BoxError> {
    a.cache.configure()?;
    let done = match a.paper {
        true => run_paper(a),
        false => run_default(a),
    };
    if let Some(c) = crate::offline::cache::get() {
        eprintln!("train: cache: {}", c.summary());
    }
    done
}

/// Writes `student` into the bundle (with what the teacher must publish for it) at --out,
/// else over --map.
fn store(
    a: &TrainArgs,
    bundle: &mut MapBundle,
    student: &StoredStudent,
    started: Instant,
) -> Result<(), BoxError> {
    bundle.student = Some(student.to_bundled()?);
    let out = a.out.clone().unwrap_or_else(|| a.map.clone());
    bundle.write(&out).map_err(super::failed)?;
    eprintln!(
        "train: wrote the student into {} ({:.1} s)",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The default student: trained, written, and scored on --query beside the unlearned
/// aligned sum and the teacher.
fn run_default(a: &TrainArgs) -> Result<(), BoxError> {
    let mut bundle = MapBundle::read(&a.map)?;
    let gt = a.ground_truth.clone();
    let map = Traversal::open(&a.dataset, &gt.class_settings())?;
    let spec = a.student.spec(&gt)?;
    query::check_attributes(
        &bundle,
        &spec.attributes,
        &a.map,
        "; give --student-attributes",
    )?;
    let started = Instant::now();
    eprintln!(
        "train: the default student ({} × W {}, {} nearest map images per node, versions {})",
        Attribute::list_name(&spec.attributes),
        spec.window,
        spec.top_k,
        a.student.versions
    );
    let side = a.map_side(&bundle, &map, &gt, None);
    let student = default_student::fit(&side, &a.student, a.seed, true)?;
    store(
        a,
        &mut bundle,
        &StoredStudent::Aligned(student.clone()),
        started,
    )?;
    let Some(q) = &a.query else { return Ok(()) };
    let query = Traversal::open(q, &gt.class_settings())?;
    let mut views: Vec<crate::offline::build_map::View> = spec
        .attributes
        .iter()
        .map(|&a| crate::offline::build_map::View::Whole(a))
        .collect();
    views.dedup();
    let qd = query::describe_query(&bundle, &map, &query, q, &gt, &views, a.workers)?;
    let nodes = default_student::query_nodes(&bundle, &qd, &spec)?;
    let sequences = default_student::query_sequences(&qd, &nodes);
    let truth: Vec<Option<u32>> = qd.sequences.iter().map(|(_, t)| *t).collect();
    let classes = default_student::map_classes(&bundle);
    let answer = |s| -> Result<Vec<Prediction>, BoxError> {
        let c = Aligner::new(s, classes.clone(), bundle.classes.len())?;
        sequences
            .iter()
            .map(|q| Ok(c.classify(q)?))
            .collect::<Result<_, BoxError>>()
    };
    let abstain_below = student.calibration.abstain_below as f64;
    let trained = answer(student)?;
    let summed = answer(spec.aligned_sum())?;
    if let Some(path) = &a.predictions {
        let rows: Vec<Answered> = qd
            .sequences
            .iter()
            .zip(&trained)
            .map(|((frames, t), p)| {
                let unknown = (p.probability as f64) < abstain_below;
                (frames[frames.len() - 1], p.clone(), *t, unknown)
            })
            .collect();
        write_answers(path, &rows)?;
    }
    let ranked = |ps: &[Prediction]| -> Vec<Vec<u32>> {
        ps.iter()
            .map(|p| p.top5.iter().map(|(k, _)| *k).collect())
            .collect()
    };
    let rgb = qd.vectors(
        &bundle,
        &[crate::offline::build_map::View::Whole(Attribute::Rgb)],
        NodeFeature::ReciprocalRank,
    )?;
    let (nn, vote) = teacher_ranked(&rgb);
    println!("{} → {}: {} query sequences", a.dataset, q, truth.len());
    println!("{:<28} {:>6} {:>9}", "method", "top-1", "recall@5");
    for (name, sc) in [
        ("student".to_string(), score(&ranked(&trained), &truth)),
        (
            format!("aligned-rr/{}", bundle.teacher),
            score(&ranked(&summed), &truth),
        ),
        (format!("teacher-nn/{}", bundle.teacher), score(&nn, &truth)),
        (
            format!("teacher-vote/{}", bundle.teacher),
            score(&vote, &truth),
        ),
    ] {
        println!("{:<28} {:>6.3} {:>9.3}", name, sc.top1, sc.recall5);
    }
    let sure: Vec<f64> = trained.iter().map(|p| p.probability as f64).collect();
    let x = default_student::Abstention::of(&ranked(&trained), &sure, &truth, abstain_below);
    println!("{}", x.line("student"));
    Ok(())
}

/// The paper's student (`--paper`).
fn run_paper(a: &TrainArgs) -> Result<(), BoxError> {
    let mut bundle = MapBundle::read(&a.map)?;
    let gt = a.ground_truth.clone();
    let spec = graph_spec(a, &bundle)?;
    let map = Traversal::open(&a.dataset, &gt.class_settings())?;
    let started = Instant::now();
    let fit = Fit {
        options: TrainOptions {
            epochs: a.epochs,
            batch: a.batch.max(1),
            learning_rate: a.learning_rate,
            seed: a.seed,
            threads: a.threads.max(1),
        },
        hidden: a.hidden,
        self_loops: !a.no_self_loops,
        bias: a.bias,
        normalise: a.normalise,
        validation: a.validation,
        verbose: true,
    };
    let vectors = match &a.map_vectors {
        Some(path) => {
            let v = MapVectors::read(path, &bundle)?;
            eprintln!(
                "train: the map's vectors from {} (feature {})",
                path.display(),
                v.feature.name()
            );
            Some(v)
        }
        None => None,
    };
    let side = a.map_side(&bundle, &map, &gt, vectors.as_ref());
    let student = fit_student(&side, &spec, &fit)?;
    store(
        a,
        &mut bundle,
        &StoredStudent::Gcn(student.clone()),
        started,
    )?;
    if let Some(q) = &a.query {
        let query = Traversal::open(q, &gt.class_settings())?;
        let views = query::views(&spec);
        let set = query::describe_query(&bundle, &map, &query, q, &gt, &views, a.workers)?
            .vectors(&bundle, &views, spec.feature)?;
        let classifier = Classifier::new(student)?;
        let graphs: Vec<SceneGraph> = (0..set.sequences.len())
            .map(|i| set.graph(i, &spec))
            .collect();
        let truth: Vec<Option<u32>> = set.sequences.iter().map(|(_, t)| *t).collect();
        if let Some(path) = &a.predictions {
            write_predictions(path, &classifier, &graphs, &set, spec.kind)?;
        }
        let s = score(&student_ranked(&classifier, &graphs)?, &truth);
        let (nn, vote) = teacher_ranked(&set);
        let (nn, vote) = (score(&nn, &truth), score(&vote, &truth));
        println!("{} → {}: {} query sequences", a.dataset, q, s.n);
        println!("{:<28} {:>6} {:>9}", "method", "top-1", "recall@5");
        for (name, sc) in [
            (format!("gcn-{}", spec.kind.name()), s),
            (format!("teacher-nn/{}", bundle.teacher), nn),
            (format!("teacher-vote/{}", bundle.teacher), vote),
        ] {
            println!("{:<28} {:>6.3} {:>9.3}", name, sc.top1, sc.recall5);
        }
    }
    Ok(())
}
