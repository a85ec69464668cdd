//! `gcnloc eval`'s driver: every method on exactly the same query sequences of a (map, query)
//! pair (docs/method.md), a step each of [`crate::methods`]: the teacher single view and its
//! vote, SeqSLAM on thumbnails and on the teacher's distances, and students on each graph
//! kind, with the node-feature and self-feature ablations — under each teacher, and a
//! teacher per route fold once per fold. [`EvalPlan`] is what the command asks for, in plain
//! values; the command prints and writes what [`Scoring`] gathers.

use crate::cache::DescriptorCache;
use crate::describe::View;
use crate::map::{build_bundle, MapRecipe};
use crate::methods::{self, Pair, Scoring};
use crate::query::{self, MapSide};
use crate::student_data::StudentArgs;
use crate::BoxError;
use gcnloc_contract::attributes::AttributeSettings;
use gcnloc_contract::map::Storage;
use gcnloc_contract::messages::Attribute;
use gcnloc_gcn::train::TrainOptions;
use gcnloc_truth::traversal::{GroundTruthArgs, Traversal};

/// In a teacher spec, where the route fold's number goes: a teacher fitted per fold
/// (`onnx:models/nordland-cnn-fold{fold}.onnx,…`, each trained without its fold's frames by
/// scripts/train_teacher.py) is run once per fold, and each fold is scored under its own.
pub const FOLD: &str = "{fold}";

/// What one `gcnloc eval` evaluates on each (map, query) pair.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// Teacher specs, each building its own map (one with [`FOLD`] is a teacher per fold).
    pub teachers: Vec<String>,
    /// How each map's descriptors are stored (None: the teacher's choice).
    pub storage: Option<Storage>,
    /// Leave out depth (and so gcn-mvil-k4).
    pub no_depth: bool,
    /// The ablation rows (+feat=…, +self=…).
    pub ablations: bool,
    /// The paper's students' epochs and seed; the default student's seed too.
    pub epochs: usize,
    pub seed: u64,
    /// How the attribute images are made, map and query alike.
    pub settings: AttributeSettings,
    /// Threads describing images.
    pub workers: usize,
    pub ground_truth: GroundTruthArgs,
    pub student: StudentArgs,
    /// Route folds (0: none).
    pub folds: usize,
}

impl EvalPlan {
    /// Refuses what cannot be evaluated, before anything is described: a per-fold teacher
    /// spec without folds.
    pub fn check(&self) -> Result<(), BoxError> {
        if self.folds < 2 {
            if let Some(t) = self.teachers.iter().find(|t| t.contains(FOLD)) {
                return Err(format!(
                    "--teachers {t:?}: a teacher per route fold ({FOLD} in its spec) needs --folds K"
                )
                .into());
            }
        }
        Ok(())
    }

    /// The attributes every map is built with.
    fn attributes(&self) -> Vec<Attribute> {
        let mut attributes = vec![Attribute::Rgb, Attribute::Canny, Attribute::Segment];
        if !self.no_depth {
            attributes.push(Attribute::Depth);
        }
        attributes
    }
}

/// The teacher specs of a comma-separated list, each keeping its own options
/// (`hog,onnx:m.onnx,size=64x32,l2`).
pub use gcnloc_teacher::split_specs as split_teachers;

/// In a `--teachers` entry, what joins teachers whose node lists one default student reads
/// together (`hog&onnx:models/nordland-cnn.onnx,size=64x32,l2`): the entry's rows are that
/// student's and its aligned sum's, each teacher's own rows its own entry's.
pub const TOGETHER: char = '&';

/// One (map, query) pair, every teacher and method, into `out`.
pub fn evaluate_pair(
    plan: &EvalPlan,
    (map_spec, query_spec): (&str, &str),
    cache: Option<&DescriptorCache>,
    out: &mut Scoring,
) -> Result<(), BoxError> {
    let gt = &plan.ground_truth;
    let map = Traversal::open(map_spec, &gt.class_settings())?;
    let query = Traversal::open(query_spec, &gt.class_settings())?;
    let attributes = plan.attributes();
    let sides = Sides {
        specs: (map_spec, query_spec),
        traversals: (&map, &query),
        attributes: &attributes,
        paper: true,
        cache,
    };
    for (i, teacher) in plan.teachers.iter().enumerate() {
        if !teacher.contains(FOLD) {
            evaluate_teacher(plan, &sides, (teacher, teacher), None, i == 0, out)?;
            continue;
        }
        // (EvalPlan::check refused a per-fold spec without folds.)
        for k in 0..plan.folds {
            out.fold_teacher(k);
            let spec = teacher.replace(FOLD, &k.to_string());
            evaluate_teacher(plan, &sides, (&spec, teacher), Some(k), i == 0, out)?;
        }
        out.stitch_rows()?;
    }
    Ok(())
}

/// What every teacher of one (map, query) pair shares.
#[derive(Clone, Copy)]
struct Sides<'a> {
    specs: (&'a str, &'a str),
    traversals: (&'a Traversal, &'a Traversal),
    attributes: &'a [Attribute],
    /// The paper's students are scored: the query's SVSL boxes are described too.
    paper: bool,
    cache: Option<&'a DescriptorCache>,
}

/// One teacher's map of a pair and its query described: what a [`Pair`] borrows.
struct Described {
    bundle: gcnloc_contract::map::MapBundle,
    query: query::QueryDescriptors,
    /// Its rows' teacher name.
    label: String,
}

/// The map of `teacher` built and the query described under it (`given`: the spec as
/// given, which names its rows; `fold` when it is the teacher of that route fold only).
fn describe(
    plan: &EvalPlan,
    sides: &Sides,
    (teacher, given): (&str, &str),
    fold: Option<usize>,
    out: &mut Scoring,
) -> Result<Described, BoxError> {
    let ((map_spec, query_spec), (map, query)) = (sides.specs, sides.traversals);
    let (gt, cache) = (&plan.ground_truth, sides.cache);
    let of_fold = fold.map_or(String::new(), |k| format!(" (route fold {k}'s)"));
    eprintln!("eval: {map_spec} → {query_spec}, teacher {teacher}{of_fold}: building the map ...");
    let recipe = MapRecipe {
        teacher: teacher.into(),
        attributes: sides.attributes.to_vec(),
        settings: plan.settings.clone(),
        workers: plan.workers,
        storage: plan.storage,
        ground_truth: gt.clone(),
    };
    let bundle = out
        .stages
        .time("describe map", || build_bundle(map, &recipe, cache))?;
    if plan.folds > bundle.classes.len() {
        return Err(format!(
            "--folds {}: the map has only {} place classes",
            plan.folds,
            bundle.classes.len()
        )
        .into());
    }
    let mut views: Vec<View> = sides.attributes.iter().map(|&x| View::Whole(x)).collect();
    if sides.paper {
        views.extend(&View::svsl()[1..]);
    }
    eprintln!("eval: describing the query frames ...");
    let described = out.stages.time("describe query", || {
        query::describe_query(&bundle, map, query, gt, &views, plan.workers, cache)
    })?;
    let label = row_label(given, &bundle.teacher);
    Ok(Described {
        bundle,
        query: described,
        label,
    })
}

/// Every method of one pair under the entry `teacher` (the spec, and the spec as given: see
/// [`describe`]); for teachers joined by [`TOGETHER`], the default student and its aligned
/// sum over all of them. `first` for the pair's first entry (which also scores SeqSLAM on
/// thumbnails, a method without a teacher).
fn evaluate_teacher(
    plan: &EvalPlan,
    sides: &Sides,
    (teacher, given): (&str, &str),
    fold: Option<usize>,
    first: bool,
    out: &mut Scoring,
) -> Result<(), BoxError> {
    let (specs, givens) = (together(teacher), together(given));
    // Teachers read together make only the default student's rows: their maps carry its
    // attributes alone (no segmentation or depth to make for the paper's students).
    let student_only = Sides {
        attributes: &plan.student.student_attributes.0,
        paper: false,
        ..*sides
    };
    let sides = if specs.len() > 1 {
        &student_only
    } else {
        sides
    };
    let mut described = Vec::with_capacity(specs.len());
    for (spec, given) in specs.iter().zip(&givens) {
        described.push(describe(plan, sides, (spec, given), fold, out)?);
    }
    let ((map_spec, query_spec), (map, query)) = (sides.specs, sides.traversals);
    let gt = &plan.ground_truth;
    let pairs: Vec<Pair> = described
        .iter()
        .map(|d| Pair {
            map_spec,
            query_spec,
            side: MapSide {
                bundle: &d.bundle,
                traversal: map,
                spec: map_spec,
                gt,
                workers: plan.workers,
                cache: sides.cache,
                vectors: None,
            },
            query,
            described: &d.query,
            teacher: d.label.clone(),
            folds: plan.folds,
        })
        .collect();
    let refs: Vec<&Pair> = pairs.iter().collect();
    if let [pair] = &refs[..] {
        methods::teacher(pair, out)?;
        methods::seqslam_teacher(pair, out)?;
        if first {
            methods::seqslam_thumbnails(pair, sides.cache, out)?;
        }
    }
    methods::aligned(&refs, &plan.student, plan.seed, out)?;
    if let [pair] = &refs[..] {
        let options = TrainOptions {
            epochs: plan.epochs,
            seed: plan.seed,
            threads: TrainOptions::default().threads,
            ..TrainOptions::default()
        };
        for variant in methods::variants(plan.no_depth, plan.ablations, gt) {
            methods::paper(pair, &variant, options, out)?;
        }
    }
    Ok(())
}

/// The teachers of one `--teachers` entry ([`TOGETHER`]).
fn together(entry: &str) -> Vec<&str> {
    entry.split(TOGETHER).map(str::trim).collect()
}

/// The name of a teacher's rows (and of its methods, `teacher-vote/<name>`): its short id
/// (`hog`, `hog+pca=256`), and for an `onnx:` teacher its model's file stem too, since two
/// models are two teachers — `onnx:nordland-cnn`, and for a teacher per route fold the spec's
/// own `onnx:nordland-cnn-fold{fold}`.
fn row_label(spec: &str, id: &str) -> String {
    let short = gcnloc_teacher::project::short_id(id);
    let Some(rest) = spec.strip_prefix("onnx:") else {
        return short;
    };
    let file = rest.split([',', '+']).next().unwrap_or(rest);
    let stem = std::path::Path::new(file)
        .file_stem()
        .map_or(file.into(), |s| s.to_string_lossy());
    format!("onnx:{stem}{}", short.strip_prefix("onnx").unwrap_or(""))
}
