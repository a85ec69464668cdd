//! What the aligned student reads (its spec, a ranked sequence) and what it is (its weights,
//! scale and calibration), with the checks that refuse a damaged one.

use crate::train::EpochReport;
use gcnloc_contract::bundle::BundleError;
use serde::{Deserialize, Serialize};

/// The rank weighings φ_b.
pub const BASES: usize = 3;

/// φ(p) for a map image at position p (0 = nearest) of a `top_k` list.
pub(super) fn basis(p: usize, top_k: usize) -> [f32; BASES] {
    let q = p as f32 + 1.0;
    [
        1.0 / q,
        1.0 / q.sqrt(),
        1.0 - p as f32 / top_k.max(1) as f32,
    ]
}

/// What the student reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedSpec {
    /// The attributes of each teacher's node slots of a frame, RGB first.
    pub attributes: Vec<gcnloc_contract::messages::Attribute>,
    /// Teachers whose node lists it reads side by side (1: the map's first only): a frame's
    /// K slots are the attributes under the map's first teacher, then under the next.
    pub teachers: usize,
    /// W frames.
    pub window: usize,
    /// Metres between the frames of a sequence (datasets with odometry).
    pub spacing_m: f64,
    /// Nearest map images per node.
    pub top_k: usize,
    /// D: how far (in map images) a frame's match may sit from the alignment.
    pub reach: usize,
}

impl AlignedSpec {
    /// K: node slots per frame, every teacher's attributes.
    pub fn slots(&self) -> usize {
        self.attributes.len() * self.teachers
    }

    pub fn nodes(&self) -> usize {
        self.window * self.slots()
    }

    pub(super) fn offsets(&self) -> usize {
        2 * self.reach + 1
    }

    pub(super) fn weight_count(&self) -> usize {
        self.nodes() * self.offsets() * BASES
    }

    pub(super) fn index(&self, node: usize, offset: usize, b: usize) -> usize {
        (node * self.offsets() + offset) * BASES + b
    }

    /// The unlearned aligned sum of the RGB nodes' reciprocal ranks (`aligned-rr`), which is
    /// also where training starts (of every teacher's RGB nodes, for a student of several).
    pub fn aligned_sum(&self) -> AlignedStudent {
        let mut weights = vec![0f32; self.weight_count()];
        let (a, k) = (self.attributes.len(), self.slots());
        for t in 0..self.window {
            for teacher in 0..self.teachers {
                weights[self.index(t * k + teacher * a, self.reach, 0)] = 1.0;
            }
        }
        AlignedStudent {
            spec: self.clone(),
            weights,
            log_scale: 0.0,
            epochs: Vec::new(),
            trained_sequences: 0,
            calibration: Calibration::default(),
            map_weights: Vec::new(),
        }
    }
}

/// One view sequence as the student reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedSequence {
    /// W·K lists of map image ids, nearest first; node t·K + k is frame t, slot k.
    pub nodes: Vec<Vec<u32>>,
    pub label: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedStudent {
    pub spec: AlignedSpec,
    /// W × K × (2D+1) × 3, see the module doc.
    pub weights: Vec<f32>,
    /// ln α.
    pub log_scale: f32,
    pub epochs: Vec<EpochReport>,
    pub trained_sequences: usize,
    pub calibration: Calibration,
    /// How much each map image counts where it is listed (one per map image; empty: all 1,
    /// a student trained with `hub_power` 0): map-side normalisation of its hubness, the
    /// map images that are in many of the training sequences' node lists (a tunnel, a
    /// snowfield, the black run-in: images that look like everything) counting less —
    /// `(mean count / its count)^hub_power`, counted on the training lists, which are the
    /// map's own ([`super::training`]).
    pub map_weights: Vec<f32>,
}

#[derive(Debug, thiserror::Error)]
pub enum AlignedError {
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("aligned student: {0}")]
    Invalid(String),
}

impl RankedSequence {
    /// The sequence an MVIL scene graph of node lists carries (the live `graph` topic): its
    /// node order is RGB nodes t = 0..W first, then each frame's K − 1 other slots
    /// (`gcnloc_contract::graph`); each value a map image id, −1 padding.
    pub fn from_mvil_graph(
        g: &gcnloc_contract::graph::SceneGraph,
        window: usize,
        slots: usize,
    ) -> Result<Self, AlignedError> {
        if g.nodes != window * slots {
            return Err(AlignedError::Invalid(format!(
                "a graph of {} nodes for W {window} × K {slots}",
                g.nodes
            )));
        }
        let list = |node: usize| -> Result<Vec<u32>, AlignedError> {
            let mut out = Vec::with_capacity(g.dim);
            for &v in &g.features[node * g.dim..(node + 1) * g.dim] {
                if v == -1.0 {
                    continue;
                }
                if !((0.0..16_777_216.0).contains(&v) && v.fract() == 0.0) {
                    return Err(AlignedError::Invalid(format!(
                        "node {node} holds {v}, not a map image id"
                    )));
                }
                out.push(v as u32);
            }
            Ok(out)
        };
        let mut nodes = Vec::with_capacity(g.nodes);
        for t in 0..window {
            nodes.push(list(t)?);
            for k in 1..slots {
                nodes.push(list(window + t * (slots - 1) + (k - 1))?);
            }
        }
        Ok(Self {
            nodes,
            label: g.label,
        })
    }
}

impl AlignedStudent {
    /// Refuses weights of the wrong count or not finite, and an empty spec.
    pub fn check(&self) -> Result<(), AlignedError> {
        let spec = &self.spec;
        if spec.window == 0 || spec.attributes.is_empty() || spec.top_k == 0 || spec.teachers == 0 {
            return Err(AlignedError::Invalid(format!(
                "window {}, {} attributes, top_k {}, {} teachers: each must be at least 1",
                spec.window,
                spec.attributes.len(),
                spec.top_k,
                spec.teachers
            )));
        }
        if self.weights.len() != spec.weight_count()
            || self.weights.iter().any(|w| !w.is_finite())
            || !self.log_scale.is_finite()
            || !(self.calibration.temperature.is_finite() && self.calibration.temperature > 0.0)
        {
            return Err(AlignedError::Invalid(format!(
                "{} weights, expected {} finite ones",
                self.weights.len(),
                spec.weight_count()
            )));
        }
        Ok(())
    }
}

/// How the student's probability is made to mean what it says, and below which it answers
/// "I don't know". Fitted on held-out map sequences only (never the query season): the map's
/// sequences drawn from changed copies of its frames that training did not use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Temperature scaling: the logits are divided by it (the NLL minimum on the held-out).
    pub temperature: f32,
    /// Below this calibrated probability the student abstains: the lowest threshold at which
    /// its held-out answers are [`super::TARGET_PRECISION`] precise (1 when none is).
    pub abstain_below: f32,
    /// Held-out sequences it was fitted on (0: not calibrated, temperature 1, never abstains).
    pub held_out: usize,
    /// Expected calibration error on the held-out sequences of known places, before and after.
    pub ece_before: f32,
    pub ece_after: f32,
    /// Held-out precision of the answers kept at `abstain_below` (known and unknown places),
    /// and the share of the known places answered right there.
    pub precision: f32,
    pub answered: f32,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            temperature: 1.0,
            abstain_below: 0.0,
            held_out: 0,
            ece_before: 0.0,
            ece_after: 0.0,
            precision: 0.0,
            answered: 1.0,
        }
    }
}
