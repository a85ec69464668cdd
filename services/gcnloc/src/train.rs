//! `gcnloc train`: trains the student on the map and writes it into the map bundle;
//! optionally scores it on a query traversal beside the teacher. The default student is the
//! learned alignment of image-level ranks ([`gcnloc_offline::student_data`]); `--paper` trains
//! the paper's GCN on the map's own scene graphs instead ([`gcnloc_offline::paper`]).

use gcnloc_gcn::aligned::Aligner;
use gcnloc_gcn::student::{Classifier, GraphSpec, Prediction, StoredStudent};
use gcnloc_gcn::train::TrainOptions;
use gcnloc_offline::cache::DescriptorCache;
use gcnloc_offline::describe::View;
use gcnloc_offline::map_vectors::MapVectors;
use gcnloc_offline::paper::{fit_student, Fit};
use gcnloc_offline::query::{self, MapSide, QuerySet};
use gcnloc_offline::score::{score, student_ranked, teacher_ranked};
use gcnloc_offline::student_data::{self, StudentArgs};
use gcnloc_offline::{failed, BoxError};
use gcnloc_shared::graph::{GraphKind, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_shared::map::MapBundle;
use gcnloc_shared::messages::{Attribute, AttributeList};
use gcnloc_shared::traversal::{GroundTruthArgs, Traversal};
use std::path::PathBuf;
use std::time::Instant;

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
    pub cache: gcnloc_offline::cache::CacheArgs,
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
    /// The teacher spec the map was built with, needed for an `onnx:` teacher (its id in the
    /// map names the model file, not where it is): `--teacher
    /// onnx:models/nordland-cnn.onnx,size=64x32,l2`. Refused if it is not the map's teacher.
    #[arg(long)]
    pub teacher: Option<String>,
    /// With --query: write the student's prediction for every query sequence here (JSON:
    /// last frame index, predicted class, probability, truth).
    #[arg(long)]
    pub predictions: Option<PathBuf>,
    /// Threads describing images (SVSL boxes, query frames).
    #[arg(long, default_value_t = gcnloc_offline::workers())]
    pub workers: usize,
    #[command(flatten)]
    pub ground_truth: GroundTruthArgs,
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
        .map_err(|e| failed(format!("{}: {e}", path.display())))?;
    Ok(())
}

impl TrainArgs {
    /// The map side of training: `bundle` of the traversal `map` (the dataset argument).
    fn map_side<'a>(
        &'a self,
        bundle: &'a MapBundle,
        map: &'a Traversal,
        gt: &'a GroundTruthArgs,
        cache: Option<&'a DescriptorCache>,
        vectors: Option<&'a MapVectors>,
    ) -> MapSide<'a> {
        MapSide {
            bundle,
            traversal: map,
            spec: &self.dataset,
            gt,
            workers: self.workers,
            cache,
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
    let cache = a.cache.open();
    let done = match a.paper {
        true => run_paper(a, cache.as_ref()),
        false => run_default(a, cache.as_ref()),
    };
    a.cache.finish(cache.as_ref(), "train");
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
    bundle.write(&out).map_err(failed)?;
    eprintln!(
        "train: wrote the student into {} ({:.1} s)",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The map bundle of --map, its teacher to be made from --teacher when given (checked to be
/// the map's).
fn read_map(a: &TrainArgs) -> Result<MapBundle, BoxError> {
    let mut bundle = MapBundle::read(&a.map)?;
    if let Some(spec) = &a.teacher {
        let given = gcnloc_teacher::create(spec)?.id();
        if given != bundle.teacher {
            return Err(format!(
                "{}: the map was built by teacher {:?}; --teacher gives {given:?}",
                a.map.display(),
                bundle.teacher
            )
            .into());
        }
        bundle.built_with = Some(spec.clone());
    }
    Ok(bundle)
}

/// The default student: trained, written, and scored on --query beside the unlearned
/// aligned sum and the teacher.
fn run_default(a: &TrainArgs, cache: Option<&DescriptorCache>) -> Result<(), BoxError> {
    let mut bundle = read_map(a)?;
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
    let side = a.map_side(&bundle, &map, &gt, cache, None);
    let student = student_data::fit(&side, &a.student, a.seed, true)?;
    store(
        a,
        &mut bundle,
        &StoredStudent::Aligned(student.clone()),
        started,
    )?;
    let Some(q) = &a.query else { return Ok(()) };
    let query = Traversal::open(q, &gt.class_settings())?;
    let mut views: Vec<View> = spec.attributes.iter().map(|&a| View::Whole(a)).collect();
    views.dedup();
    let qd = query::describe_query(&bundle, &map, &query, &gt, &views, a.workers, cache)?;
    let nodes = student_data::query_nodes(&bundle, &qd, &spec)?;
    let sequences = student_data::query_sequences(&qd, &nodes);
    let truth: Vec<Option<u32>> = qd.sequences.iter().map(|(_, t)| *t).collect();
    let classes = student_data::map_classes(&bundle);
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
        &[View::Whole(Attribute::Rgb)],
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
    let x = student_data::Abstention::of(&ranked(&trained), &sure, &truth, abstain_below);
    println!("{}", x.line("student"));
    Ok(())
}

/// The paper's student (`--paper`).
fn run_paper(a: &TrainArgs, cache: Option<&DescriptorCache>) -> Result<(), BoxError> {
    let mut bundle = read_map(a)?;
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
    let side = a.map_side(&bundle, &map, &gt, cache, vectors.as_ref());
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
        let set = query::describe_query(&bundle, &map, &query, &gt, &views, a.workers, cache)?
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
