//! The paper's student fitted on the map: a GCN over class reciprocal-rank vectors, trained
//! on the map's own scene graphs with a share of each class held out for validation.

use crate::query::{self, MapSide};
use crate::score::{score, student_ranked};
use crate::BoxError;
use gcnloc_contract::graph::SceneGraph;
use gcnloc_contract::messages::Attribute;
use gcnloc_gcn::model::Config;
use gcnloc_gcn::student::{Classifier, GraphSpec, Student};
use gcnloc_gcn::train::{train, Progress, TrainOptions};
use indicatif::{ProgressBar, ProgressStyle};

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
