//! An outside teacher's vectors of the map's own frames, so that it gets a student of its
//! own: `gcnloc train --paper --map-vectors FILE` makes the map's training graphs from them
//! instead of from gcnloc's teacher (docs/clients.md).
//!
//! The file is JSON:
//!
//! ```json
//! {"map_id": "1abbdc1b", "feature": "rr",
//!  "attributes": {"rgb": [[0.5, 1.0, 0.333], ...]}}
//! ```
//!
//! `map_id` is the bundle's (`gcnloc map info --json`); `feature` what the vectors hold (rr,
//! rank or dist: class vectors of C values, C = the map's classes); each attribute has one
//! vector per map frame, in the order `gcnloc map info` lists the frames. How the teacher
//! ranked a map frame against its own map (the frame kept or left out) is its choice.

use crate::BoxError;
use gcnloc_contract::graph::NodeFeature;
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    map_id: String,
    feature: String,
    attributes: HashMap<String, Vec<Vec<f32>>>,
}

/// The checked vectors of one map.
#[derive(Debug)]
pub struct MapVectors {
    pub feature: NodeFeature,
    vectors: HashMap<Attribute, Vec<Vec<f32>>>,
}

impl MapVectors {
    /// Reads `path` and checks it against `bundle`: its map id, one vector per map frame of
    /// C finite values per attribute.
    pub fn read(path: &Path, bundle: &MapBundle) -> Result<Self, BoxError> {
        let at = |e: String| -> BoxError { format!("{}: {e}", path.display()).into() };
        let text = std::fs::read_to_string(path).map_err(|e| at(e.to_string()))?;
        let file: File = serde_json::from_str(&text).map_err(|e| at(e.to_string()))?;
        let id = format!("{:08x}", bundle.map_id());
        if file.map_id != id {
            return Err(at(format!(
                "vectors of map {}, the bundle is map {id} (gcnloc map info)",
                file.map_id
            )));
        }
        let feature = NodeFeature::parse_node_feature(&file.feature).map_err(at)?;
        if feature == NodeFeature::Raw {
            return Err(at(
                "feature raw: the student reads class vectors (rr, rank, dist)".into(),
            ));
        }
        let (frames, classes) = (bundle.frames.len(), bundle.classes.len());
        let mut vectors = HashMap::new();
        for (name, list) in file.attributes {
            let attribute =
                Attribute::parse(&name).ok_or_else(|| at(format!("unknown attribute {name:?}")))?;
            if list.len() != frames {
                return Err(at(format!(
                    "{name}: {} vectors, the map has {frames} frames",
                    list.len()
                )));
            }
            if let Some((j, v)) = list
                .iter()
                .enumerate()
                .find(|(_, v)| v.len() != classes || v.iter().any(|x| !x.is_finite()))
            {
                return Err(at(format!(
                    "{name}: the vector of map frame {j} has {} values (finite ones: {}), the \
                     map has {classes} classes",
                    v.len(),
                    v.iter().filter(|x| x.is_finite()).count()
                )));
            }
            vectors.insert(attribute, list);
        }
        Ok(Self { feature, vectors })
    }

    /// The vector of map frame `j` (bundle order) for `attribute`.
    pub fn vector(&self, attribute: Attribute, j: usize) -> Result<Vec<f32>, BoxError> {
        let list = self.vectors.get(&attribute).ok_or_else(|| {
            format!(
                "the map vectors have no {} (they have {})",
                attribute.name(),
                self.vectors
                    .keys()
                    .map(|a| a.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
        Ok(list[j].clone())
    }
}
