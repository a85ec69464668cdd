//! A trained student as it travels in the map bundle: the architecture, the graphs it was
//! trained on (kind, attributes, window, node feature, self-feature mode), its weights and
//! its training figures.

use crate::aligned::AlignedStudent;
use crate::model::{predict, Batch, Config, GraphConv, Linear, Params};
pub use crate::prediction::Prediction;
use crate::train::EpochReport;
use gcnloc_contract::bundle::{self, BundleError};
pub use gcnloc_contract::graph::GraphSpec;
use gcnloc_contract::graph::{GraphKind, NodeFeature, SceneGraph, SelfFeatures};
use gcnloc_contract::map::BundledStudent;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Student {
    pub config: Config,
    pub graph: GraphSpec,
    /// w1, b1, w2, b2, wf, bf (column-major).
    pub weights: Vec<Vec<f32>>,
    pub epochs: Vec<EpochReport>,
    /// Top-1 on the held-out map sequences, when some were held out.
    pub validation_accuracy: Option<f32>,
    /// Training graphs.
    pub trained_graphs: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum StudentError {
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("student: {0}")]
    Invalid(String),
}

impl Student {
    pub fn new(
        config: Config,
        graph: GraphSpec,
        params: &Params<f32>,
        epochs: Vec<EpochReport>,
        validation_accuracy: Option<f32>,
        trained_graphs: usize,
    ) -> Self {
        Self {
            config,
            graph,
            weights: params.slices().iter().map(|s| s.to_vec()).collect(),
            epochs,
            validation_accuracy,
            trained_graphs,
        }
    }

    /// The weights, after checking their shapes against the config.
    pub fn params(&self) -> Result<Params<f32>, StudentError> {
        let c = &self.config;
        let shapes = [
            (c.hidden, c.input),
            (c.hidden, 1),
            (c.hidden, c.hidden),
            (c.hidden, 1),
            (c.classes, c.hidden),
            (c.classes, 1),
        ];
        if self.weights.len() != 6 {
            return Err(StudentError::Invalid(format!(
                "{} weight arrays, expected 6",
                self.weights.len()
            )));
        }
        for (k, ((r, cols), w)) in shapes.iter().zip(&self.weights).enumerate() {
            if w.len() != r * cols || w.iter().any(|v| !v.is_finite()) {
                return Err(StudentError::Invalid(format!(
                    "weight array {k} holds {} values, expected {r} × {cols} finite ones",
                    w.len()
                )));
            }
        }
        let m = |k: usize| DMatrix::from_column_slice(shapes[k].0, shapes[k].1, &self.weights[k]);
        let v = |k: usize| DVector::from_column_slice(&self.weights[k]);
        Ok(Params {
            conv1: GraphConv { w: m(0), b: v(1) },
            conv2: GraphConv { w: m(2), b: v(3) },
            out: Linear { w: m(4), b: v(5) },
        })
    }
}

/// The student a map bundle carries: the default one (a learned alignment of image-level
/// ranks, [`crate::aligned`]) or the paper's GCN (`gcnloc train --paper`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StoredStudent {
    Aligned(AlignedStudent),
    Gcn(Student),
}

impl StoredStudent {
    pub fn to_bytes(&self) -> Result<Vec<u8>, StudentError> {
        Ok(bundle::encode(self)?)
    }

    /// How many nearest map images it reads per attribute image: what the teacher must
    /// publish on `images/<attr>` (`MapBundle::student_images`); 0 for the paper's GCN.
    pub fn images_per_node(&self) -> usize {
        match self {
            StoredStudent::Aligned(a) => a.spec.top_k,
            StoredStudent::Gcn(_) => 0,
        }
    }

    /// How many of the map's teachers' nearest images it reads (1: the first's).
    pub fn teachers(&self) -> usize {
        match self {
            StoredStudent::Aligned(a) => a.spec.teachers,
            StoredStudent::Gcn(_) => 1,
        }
    }

    /// The graphs it reads.
    pub fn graph(&self) -> GraphSpec {
        match self {
            StoredStudent::Aligned(a) => GraphSpec {
                kind: GraphKind::Mvil,
                attributes: a.spec.attributes.clone(),
                window: a.spec.window,
                spacing_m: a.spec.spacing_m,
                feature: NodeFeature::NearestImages,
                self_features: SelfFeatures::Versions,
            },
            StoredStudent::Gcn(g) => g.graph.clone(),
        }
    }

    /// The student as a map bundle carries it.
    pub fn to_bundled(&self) -> Result<BundledStudent, StudentError> {
        Ok(BundledStudent {
            graph: self.graph(),
            images_per_node: self.images_per_node(),
            node_values: self.node_values(),
            teachers: self.teachers(),
            model: self.to_bytes()?,
        })
    }

    /// Decodes and checks the student of a bundle, and that what the bundle says of it in
    /// the open (the graphs it reads, the images per node) is what it is.
    pub fn from_bundled(b: &BundledStudent) -> Result<Self, StudentError> {
        let s = Self::from_bytes(&b.model)?;
        let said = (&b.graph, b.images_per_node, b.node_values, b.teachers);
        let is = (
            &s.graph(),
            s.images_per_node(),
            s.node_values(),
            s.teachers(),
        );
        if said != is {
            return Err(StudentError::Invalid(format!(
                "the bundle says it reads {said:?} (graphs, images and values per node, \
                 teachers); the model reads {is:?}"
            )));
        }
        Ok(s)
    }

    /// Values per node vector of the graphs it reads.
    pub fn node_values(&self) -> usize {
        match self {
            StoredStudent::Aligned(a) => a.spec.top_k,
            StoredStudent::Gcn(g) => g.config.input,
        }
    }

    /// Decodes and checks the student of a bundle.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, StudentError> {
        let s: StoredStudent = bundle::decode(bytes)?;
        match &s {
            StoredStudent::Aligned(a) => {
                a.check()
                    .map_err(|e| StudentError::Invalid(e.to_string()))?;
            }
            StoredStudent::Gcn(g) => {
                g.params()?;
            }
        }
        Ok(s)
    }
}

/// A student ready to answer: its weights unpacked once.
pub struct Classifier {
    pub student: Student,
    params: Params<f32>,
}

impl Classifier {
    pub fn new(student: Student) -> Result<Self, StudentError> {
        let params = student.params()?;
        Ok(Self { student, params })
    }

    pub fn classes(&self) -> usize {
        self.student.config.classes
    }

    /// Predictions for `graphs` (validated, of the student's feature size), in one batch.
    pub fn classify(&self, graphs: &[&SceneGraph]) -> Result<Vec<Prediction>, StudentError> {
        if graphs.is_empty() {
            return Ok(Vec::new());
        }
        if let Some(g) = graphs.iter().find(|g| g.dim != self.student.config.input) {
            return Err(StudentError::Invalid(format!(
                "a graph of {}-value node features for a student of {}",
                g.dim, self.student.config.input
            )));
        }
        let cfg = &self.student.config;
        let probs = predict(
            &self.params,
            cfg,
            &Batch::<f32>::new(graphs, cfg.self_loops),
        );
        Ok(probs
            .column_iter()
            .map(|col| Prediction::of(col.as_slice()))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::Prediction;

    #[test]
    fn the_five_most_probable_in_order_equal_ones_by_class_id() {
        let p = [0.1, 0.3, 0.05, 0.3, 0.0, 0.2, 0.05];
        let got = Prediction::of(&p);
        assert_eq!(got.class, 1);
        assert_eq!(got.probability, 0.3);
        assert_eq!(
            got.top5,
            [(1, 0.3), (3, 0.3), (5, 0.2), (0, 0.1), (2, 0.05)]
        );
        let few = Prediction::of(&[0.25, 0.75]);
        assert_eq!(few.top5, [(1, 0.75), (0, 0.25)]);
    }
}
