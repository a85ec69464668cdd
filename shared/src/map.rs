//! The map bundle: everything a localizer needs about one map traversal — its place
//! classes, the teacher that described it and how its attribute images were made, one
//! database of descriptors per attribute and (later) the trained student with the graphs it
//! reads — in one versioned file ([`crate::bundle`]). It is the contract between build-map
//! and train (which write it) and the teacher, graph and gcn services (which read it), so it
//! lives here: each service depends on this crate only.

use crate::attributes::AttributeSettings;
use crate::bundle::{self, BundleError};
use crate::graph::GraphSpec;
use crate::messages::Attribute;
use crate::places::ClassKey;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One place class of the map (id = its position in [`MapBundle::classes`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapClass {
    pub key: ClassKey,
    pub map_images: usize,
}

/// The descriptors of the map images for one attribute, in [`MapBundle::frames`] order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttributeDescriptors {
    pub attribute: String,
    pub dim: usize,
    /// frames × dim values, row-major.
    pub descriptors: Vec<f32>,
    /// What the teacher learned from this attribute's map images (`Teacher::state` of
    /// gcnloc-teacher; empty for training-free teachers).
    pub teacher_state: Vec<f32>,
}

/// One map image: where it is in the dataset, and its class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFrame {
    pub dataset_index: u64,
    /// The image file, as the dataset reader found it (an outside teacher describes it).
    pub path: std::path::PathBuf,
    pub class: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapBundle {
    /// The dataset spec of the map traversal.
    pub dataset: String,
    /// The teacher's id (name and settings).
    pub teacher: String,
    /// How places were cut: scheme, cell size, run length, minimum map images.
    pub class_settings: String,
    /// How the map's attribute images were made; a query's must be made the same way (the
    /// offline paths use these, the launcher checks the filter services' options).
    pub attribute_settings: AttributeSettings,
    pub classes: Vec<MapClass>,
    pub frames: Vec<MapFrame>,
    pub attributes: Vec<AttributeDescriptors>,
    /// The trained student, when there is one (`gcnloc train`).
    pub student: Option<BundledStudent>,
}

/// A trained student as the bundle carries it: what the graph and teacher services need to
/// serve it in the open, the model itself encoded by its crate (gcnloc-gcn's
/// `StoredStudent`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundledStudent {
    /// The graphs it reads (what gcnloc-graph builds).
    pub graph: GraphSpec,
    /// How many nearest map images it reads per attribute image: the teacher service
    /// publishes that many on `images/<attribute>` (0: it reads class vectors).
    pub images_per_node: usize,
    /// Values per node vector of its graphs (the class count for rank vectors, the
    /// descriptor's size for raw ones, the images per node for the default student).
    pub node_values: usize,
    /// The model (gcnloc-gcn's `StoredStudent`, framed by [`crate::bundle::encode`]).
    pub model: Vec<u8>,
}

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("map bundle: {0}")]
    Invalid(String),
    #[error("map bundle has no {0} database (it has: {1})")]
    NoAttribute(&'static str, String),
    #[error("{0}: no trained student in the bundle (run gcnloc train)")]
    NoStudent(String),
}

impl MapBundle {
    pub fn write(&self, path: &Path) -> Result<(), MapError> {
        self.validate()?;
        Ok(bundle::write(path, self)?)
    }

    /// Reads and checks a bundle: the file's framing, then that its parts agree.
    pub fn read(path: &Path) -> Result<Self, MapError> {
        let b: MapBundle = bundle::read(path)?;
        b.validate()
            .map_err(|e| MapError::Invalid(format!("{}: {e}", path.display())))?;
        Ok(b)
    }

    /// The parts agree: classes referenced exist, every attribute has a descriptor per frame.
    pub fn validate(&self) -> Result<(), MapError> {
        let c = self.classes.len();
        if let Some(f) = self.frames.iter().find(|f| f.class as usize >= c) {
            return Err(MapError::Invalid(format!(
                "frame {} has class {}, the map has {c} classes",
                f.dataset_index, f.class
            )));
        }
        for a in &self.attributes {
            if a.dim == 0 || a.descriptors.len() != a.dim * self.frames.len() {
                return Err(MapError::Invalid(format!(
                    "{} holds {} values, not {} frames × {}",
                    a.attribute,
                    a.descriptors.len(),
                    self.frames.len(),
                    a.dim
                )));
            }
        }
        Ok(())
    }

    /// A short id of the map's content (CRC-32 of its descriptors and classes), carried in
    /// every rank message so a consumer can tell which map produced it.
    pub fn map_id(&self) -> u32 {
        let mut h = crc32fast::Hasher::new();
        h.update(self.dataset.as_bytes());
        h.update(self.teacher.as_bytes());
        for f in &self.frames {
            h.update(&f.class.to_le_bytes());
        }
        for a in &self.attributes {
            h.update(a.attribute.as_bytes());
            for v in &a.descriptors {
                h.update(&v.to_le_bytes());
            }
        }
        h.finalize()
    }

    pub fn attribute_names(&self) -> Vec<&str> {
        self.attributes
            .iter()
            .map(|a| a.attribute.as_str())
            .collect()
    }

    /// The descriptors of one attribute.
    pub fn attribute(&self, attribute: Attribute) -> Result<&AttributeDescriptors, MapError> {
        self.attributes
            .iter()
            .find(|a| a.attribute == attribute.name())
            .ok_or_else(|| {
                MapError::NoAttribute(attribute.name(), self.attribute_names().join(", "))
            })
    }

    /// The class of every map image, in [`MapBundle::frames`] order.
    pub fn frame_classes(&self) -> Vec<u32> {
        self.frames.iter().map(|f| f.class).collect()
    }

    /// The trained student, or an error naming the bundle (`path`) that has none.
    pub fn trained_student(&self, path: &Path) -> Result<&BundledStudent, MapError> {
        self.student
            .as_ref()
            .ok_or_else(|| MapError::NoStudent(path.display().to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> MapBundle {
        MapBundle {
            dataset: "nordland:x".into(),
            teacher: "hog".into(),
            class_settings: "runs".into(),
            attribute_settings: AttributeSettings::default(),
            classes: vec![MapClass {
                key: ClassKey::Run(1),
                map_images: 2,
            }],
            frames: vec![
                MapFrame {
                    dataset_index: 0,
                    path: "0.png".into(),
                    class: 0,
                },
                MapFrame {
                    dataset_index: 1,
                    path: "1.png".into(),
                    class: 0,
                },
            ],
            attributes: vec![AttributeDescriptors {
                attribute: "rgb".into(),
                dim: 2,
                descriptors: vec![1.0, 2.0, 3.0, 4.0],
                teacher_state: vec![],
            }],
            student: None,
        }
    }

    #[test]
    fn bundles_round_trip_and_inconsistent_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("gcnloc-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.gcnloc");
        small().write(&p).unwrap();
        let back = MapBundle::read(&p).unwrap();
        assert_eq!(back, small());
        assert_eq!(back.map_id(), small().map_id());
        let rgb = back.attribute(Attribute::Rgb).unwrap();
        assert_eq!((rgb.descriptors.len(), rgb.dim), (4, 2));
        let e = back.attribute(Attribute::Canny).unwrap_err().to_string();
        assert!(e.contains("canny") && e.contains("rgb"), "{e}");
        let mut bad = small();
        bad.frames[1].class = 3;
        assert!(bad.write(&p).is_err());
        let mut bad = small();
        bad.attributes[0].descriptors.pop();
        assert!(bad.validate().is_err());
        let mut other = small();
        other.attributes[0].descriptors[0] = 9.0;
        assert_ne!(other.map_id(), small().map_id());
    }
}
