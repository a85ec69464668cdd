//! `gcnloc train`: trains the student on the map and writes it into the map bundle;
//! optionally scores it on a query traversal beside the teacher. The options, checked, become
//! the engine's plan ([`gcnloc_offline::train`]). The default student is the learned
//! alignment of image-level ranks; `--paper` trains the paper's GCN on the map's own scene
//! graphs instead.

use gcnloc_contract::graph::{GraphKind, NodeFeature, SelfFeatures};
use gcnloc_contract::messages::AttributeList;
use gcnloc_offline::paper::Fit;
use gcnloc_offline::student_data::StudentArgs;
use gcnloc_offline::train::{train, GraphChoice, Student, TrainPlan};
use gcnloc_offline::{BoxError, TrainOptions};
use gcnloc_truth::traversal::GroundTruthArgs;
use std::path::PathBuf;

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
    /// The teacher spec the map was built with, for an `onnx:` teacher whose model is no
    /// longer where the map records it (its id names the model file, not where it is):
    /// `--teacher onnx:models/nordland-cnn.onnx,size=64x32,l2`; once per such teacher of a map
    /// of several. Refused if it is not one of the map's teachers. The default student reads
    /// every teacher of the map.
    #[arg(long)]
    pub teacher: Vec<String>,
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

impl TrainArgs {
    /// The engine's plan of this training.
    fn plan(&self) -> TrainPlan {
        let student = match self.paper {
            false => Student::Aligned(self.student.clone()),
            true => Student::Paper {
                graphs: GraphChoice {
                    kind: self.kind,
                    attributes: self.attributes.as_ref().map(|list| list.0.clone()),
                    feature: self.feature,
                    self_features: self.self_features,
                },
                fit: Fit {
                    options: TrainOptions {
                        epochs: self.epochs,
                        batch: self.batch.max(1),
                        learning_rate: self.learning_rate,
                        seed: self.seed,
                        threads: self.threads.max(1),
                    },
                    hidden: self.hidden,
                    self_loops: !self.no_self_loops,
                    bias: self.bias,
                    normalise: self.normalise,
                    validation: self.validation,
                    verbose: true,
                },
                map_vectors: self.map_vectors.clone(),
            },
        };
        TrainPlan {
            dataset: self.dataset.clone(),
            map: self.map.clone(),
            out: self.out.clone().unwrap_or_else(|| self.map.clone()),
            teachers: self.teacher.clone(),
            student,
            seed: self.seed,
            query: self.query.clone(),
            predictions: self.predictions.clone(),
            workers: self.workers,
            ground_truth: self.ground_truth.clone(),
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
    let done = train(&a.plan(), cache.as_ref());
    a.cache.finish(cache.as_ref(), "train");
    done
}
