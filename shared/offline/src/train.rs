//! `gcnloc train`'s work: the student trained on the map and written into its bundle, and
//! with a query traversal scored beside the teacher, as eval's rows are. The default student
//! is the learned alignment of image-level ranks ([`crate::student_data`]); the paper's GCN
//! is trained on the map's own scene graphs ([`crate::paper`]). [`TrainPlan`] is what the
//! command asks for, in plain values.

use crate::cache::DescriptorCache;
use crate::describe::View;
use crate::map_vectors::MapVectors;
use crate::paper::{fit_student, Fit};
use crate::query::{self, MapSide, QuerySet};
use crate::score::{score, student_ranked, teacher_ranked};
use crate::student_data::{self, StudentArgs};
use crate::{failed, BoxError};
use gcnloc_contract::graph::{GraphKind, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_gcn::aligned::Aligner;
use gcnloc_gcn::student::{Classifier, GraphSpec, Prediction, StoredStudent};
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};
use std::path::PathBuf;
use std::time::Instant;

/// What one `gcnloc train` does.
#[derive(Debug, Clone)]
pub struct TrainPlan {
    /// The map traversal the bundle was built from (its dataset spec).
    pub dataset: String,
    /// The map bundle, and where the bundle with the student is written (it, by default).
    pub map: PathBuf,
    pub out: PathBuf,
    /// The teacher specs the map was built with, each checked to be one of the map's (an
    /// `onnx:` teacher's id names the model file, not where it is).
    pub teachers: Vec<String>,
    /// Which student, and how it is trained.
    pub student: Student,
    pub seed: u64,
    /// A query traversal to score the student on, beside the teacher, and where its answers
    /// to each query sequence go.
    pub query: Option<String>,
    pub predictions: Option<PathBuf>,
    /// Threads describing images.
    pub workers: usize,
    pub ground_truth: GroundTruthArgs,
}

/// The student a [`TrainPlan`] trains.
#[derive(Debug, Clone)]
pub enum Student {
    /// The default student.
    Aligned(StudentArgs),
    /// The paper's GCN on the graphs `graphs` asks for, fitted as `fit` says, on the map's
    /// vectors from an outside teacher's file when given.
    Paper {
        graphs: GraphChoice,
        fit: Fit,
        map_vectors: Option<PathBuf>,
    },
}

/// The paper's student's graphs as asked for; [`GraphChoice::spec`] makes them the map's.
#[derive(Debug, Clone)]
pub struct GraphChoice {
    pub kind: GraphKind,
    /// MVIL node attributes, RGB first (None: all of the bundle's).
    pub attributes: Option<Vec<Attribute>>,
    pub feature: NodeFeature,
    pub self_features: SelfFeatures,
}

/// Trains the plan's student, writes it and scores it on the plan's query.
pub fn train(plan: &TrainPlan, cache: Option<&DescriptorCache>) -> Result<(), BoxError> {
    match &plan.student {
        Student::Aligned(student) => run_default(plan, student, cache),
        Student::Paper {
            graphs,
            fit,
            map_vectors,
        } => run_paper(plan, graphs, fit, map_vectors.as_deref(), cache),
    }
}

impl GraphChoice {
    /// The graphs of `bundle` (of the map file `map`) this choice makes, checked.
    pub fn spec(
        &self,
        bundle: &MapBundle,
        map: &std::path::Path,
        gt: &GroundTruthArgs,
    ) -> Result<GraphSpec, BoxError> {
        let kind = self.kind;
        let attributes: Vec<Attribute> = match &self.attributes {
            Some(list) => list.clone(),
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
        query::check_attributes(bundle, &attributes, map, "")?;
        query::self_mode(self.self_features, 0)?;
        Ok(GraphSpec {
            kind,
            attributes: match kind {
                GraphKind::Mvil => attributes,
                _ => vec![Attribute::Rgb],
            },
            window: match kind {
                GraphKind::Mvil => gt.window,
                _ => 1,
            },
            spacing_m: gt.spacing_m,
            feature: self.feature,
            self_features: self.self_features,
        })
    }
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

/// The map side of training: `bundle` of the traversal `map` (the plan's dataset).
fn map_side<'a>(
    plan: &'a TrainPlan,
    bundle: &'a MapBundle,
    map: &'a Traversal,
    gt: &'a GroundTruthArgs,
    cache: Option<&'a DescriptorCache>,
    vectors: Option<&'a MapVectors>,
) -> MapSide<'a> {
    MapSide {
        bundle,
        traversal: map,
        spec: &plan.dataset,
        gt,
        workers: plan.workers,
        cache,
        vectors,
    }
}

/// Writes `student` into the bundle (with what the teacher must publish for it) at the
/// plan's `out`.
fn store(
    plan: &TrainPlan,
    bundle: &mut MapBundle,
    student: &StoredStudent,
    started: Instant,
) -> Result<(), BoxError> {
    bundle.student = Some(student.to_bundled()?);
    let out = &plan.out;
    bundle.write(out).map_err(failed)?;
    eprintln!(
        "train: wrote the student into {} ({:.1} s)",
        out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The plan's map bundle, each of its teachers to be made from the plan's teacher spec of
/// it when given (each checked to be one of the map's).
fn read_map(plan: &TrainPlan) -> Result<MapBundle, BoxError> {
    let mut bundle = MapBundle::read(&plan.map)?;
    gcnloc_teacher::ranker::settle_specs(&mut bundle, &plan.teachers)
        .map_err(|e| format!("{}: {e}", plan.map.display()))?;
    Ok(bundle)
}

/// The default student: trained, written, and scored on --query beside the unlearned
/// aligned sum and the teacher.
fn run_default(
    plan: &TrainPlan,
    args: &StudentArgs,
    cache: Option<&DescriptorCache>,
) -> Result<(), BoxError> {
    let mut bundle = read_map(plan)?;
    let gt = plan.ground_truth.clone();
    let map = Traversal::open(&plan.dataset, &gt.class_settings())?;
    let one = args.spec(&gt)?;
    // The map under each of its teachers: the student reads them all side by side.
    let teachers: Vec<MapBundle> = (0..bundle.teachers().len())
        .filter_map(|i| bundle.of_teacher(i))
        .collect();
    for t in &teachers {
        query::check_attributes(t, &one.attributes, &plan.map, "; give --student-attributes")?;
    }
    let spec = student_data::side_by_side(&one, teachers.len());
    let started = Instant::now();
    eprintln!(
        "train: the default student ({} × W {}{}, {} nearest map images per node, versions {})",
        Attribute::list_name(&spec.attributes),
        spec.window,
        match teachers.len() {
            1 => String::new(),
            n => format!(" × {n} teachers ({})", bundle.teachers().join(", ")),
        },
        spec.top_k,
        args.versions
    );
    let sides: Vec<MapSide> = teachers
        .iter()
        .map(|t| map_side(plan, t, &map, &gt, cache, None))
        .collect();
    let student = student_data::fit(&sides, args, plan.seed, true)?;
    store(
        plan,
        &mut bundle,
        &StoredStudent::Aligned(student.clone()),
        started,
    )?;
    let Some(q) = &plan.query else { return Ok(()) };
    let query = Traversal::open(q, &gt.class_settings())?;
    let mut views: Vec<View> = spec.attributes.iter().map(|&a| View::Whole(a)).collect();
    views.dedup();
    let described = teachers
        .iter()
        .map(|t| query::describe_query(t, &map, &query, &gt, &views, plan.workers, cache))
        .collect::<Result<Vec<_>, _>>()?;
    let sequences = student_data::query_sequences_beside(teachers.iter().zip(&described), &one)?;
    let qd = &described[0];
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
    if let Some(path) = &plan.predictions {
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
        &teachers[0],
        &[View::Whole(Attribute::Rgb)],
        NodeFeature::ReciprocalRank,
    )?;
    let (nn, vote) = teacher_ranked(&rgb);
    println!("{} → {}: {} query sequences", plan.dataset, q, truth.len());
    println!("{:<28} {:>6} {:>9}", "method", "top-1", "recall@5");
    for (name, sc) in [
        ("student".to_string(), score(&ranked(&trained), &truth)),
        (
            format!("aligned-rr/{}", bundle.teachers().join("&")),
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
fn run_paper(
    plan: &TrainPlan,
    graphs: &GraphChoice,
    fit: &Fit,
    map_vectors: Option<&std::path::Path>,
    cache: Option<&DescriptorCache>,
) -> Result<(), BoxError> {
    let mut bundle = read_map(plan)?;
    let gt = plan.ground_truth.clone();
    let spec = graphs.spec(&bundle, &plan.map, &gt)?;
    let map = Traversal::open(&plan.dataset, &gt.class_settings())?;
    let started = Instant::now();
    let vectors = match map_vectors {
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
    let side = map_side(plan, &bundle, &map, &gt, cache, vectors.as_ref());
    let student = fit_student(&side, &spec, fit)?;
    store(
        plan,
        &mut bundle,
        &StoredStudent::Gcn(student.clone()),
        started,
    )?;
    if let Some(q) = &plan.query {
        let query = Traversal::open(q, &gt.class_settings())?;
        let views = query::views(&spec);
        let set = query::describe_query(&bundle, &map, &query, &gt, &views, plan.workers, cache)?
            .vectors(&bundle, &views, spec.feature)?;
        let classifier = Classifier::new(student)?;
        let graphs: Vec<SceneGraph> = (0..set.sequences.len())
            .map(|i| set.graph(i, &spec))
            .collect();
        let truth: Vec<Option<u32>> = set.sequences.iter().map(|(_, t)| *t).collect();
        if let Some(path) = &plan.predictions {
            write_predictions(path, &classifier, &graphs, &set, spec.kind)?;
        }
        let s = score(&student_ranked(&classifier, &graphs)?, &truth);
        let (nn, vote) = teacher_ranked(&set);
        let (nn, vote) = (score(&nn, &truth), score(&vote, &truth));
        println!("{} → {}: {} query sequences", plan.dataset, q, s.n);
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
