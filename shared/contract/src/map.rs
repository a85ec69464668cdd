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
use crate::pose::MapPlaces;
use gcnloc_truth::places::ClassKey;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One place class of the map (id = its position in [`MapBundle::classes`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapClass {
    pub key: ClassKey,
    pub map_images: usize,
}

/// How a map's descriptors are stored (`gcnloc build-map --storage`; docs/performance.md has
/// what each costs and saves).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Storage {
    /// 4 bytes a value, as the teacher computed them.
    #[default]
    F32,
    /// 1 byte a value and 4 a map image: `value ≈ q × scale`, `q` in −127..=127, with the
    /// image's scale = its largest |value| / 127. Distances are then exact distances to the
    /// stored (rounded) map descriptors; queries stay f32.
    I8,
}

/// Maps of this many images or more are large: build-map's default teacher projects them
/// (`hog+pca=256`) and stores them as i8 — what ranks 50,000 images in 2 ms and holds them in
/// a few tens of MB (docs/performance.md); smaller maps keep HOG's 3780 values as f32 (what
/// the projection costs and gains at 1788 images: docs/results.md).
pub const LARGE_MAP_IMAGES: usize = 10_000;

/// The value of `--storage auto|f32|i8`: `None` is auto, by the map's size
/// ([`Storage::for_map`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StorageChoice(pub Option<Storage>);

/// Parses `--storage auto|f32|i8`.
pub fn parse_storage_option(s: &str) -> Result<StorageChoice, String> {
    match s {
        "auto" => Ok(StorageChoice(None)),
        other => Storage::parse(other)
            .map(|s| StorageChoice(Some(s)))
            .map_err(|e| format!("{e}, or auto")),
    }
}

impl Storage {
    /// build-map's default: by the map's size ([`LARGE_MAP_IMAGES`]).
    pub const DEFAULT: &'static str = "auto";

    /// The storage of a map of `images` images when none is asked for.
    pub fn for_map(images: usize) -> Storage {
        match images >= LARGE_MAP_IMAGES {
            true => Storage::I8,
            false => Storage::F32,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Storage::F32 => "f32",
            Storage::I8 => "i8",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Storage::F32),
            "i8" => Ok(Storage::I8),
            other => Err(format!("unknown storage {other:?} (f32 or i8)")),
        }
    }
}

/// The descriptors of the map images of one attribute: frames × dim values, row-major, as
/// stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Descriptors {
    F32(Vec<f32>),
    /// See [`Storage::I8`]: `values[j·dim + i] × scales[j]` is value i of image j.
    I8 {
        values: Vec<i8>,
        scales: Vec<f32>,
    },
}

impl Descriptors {
    /// `values` (images × `dim`, row-major) stored as `storage` says.
    pub fn store(values: Vec<f32>, dim: usize, storage: Storage) -> Self {
        match storage {
            Storage::F32 => Descriptors::F32(values),
            Storage::I8 => {
                let mut q = Vec::with_capacity(values.len());
                let mut scales = Vec::with_capacity(values.len() / dim.max(1));
                for row in values.chunks(dim.max(1)) {
                    let max = row.iter().fold(0f32, |m, v| m.max(v.abs()));
                    let scale = if max > 0.0 && max.is_finite() {
                        max / 127.0
                    } else {
                        1.0
                    };
                    q.extend(
                        row.iter()
                            .map(|v| (v / scale).round().clamp(-127.0, 127.0) as i8),
                    );
                    scales.push(scale);
                }
                Descriptors::I8 { values: q, scales }
            }
        }
    }

    pub fn storage(&self) -> Storage {
        match self {
            Descriptors::F32(_) => Storage::F32,
            Descriptors::I8 { .. } => Storage::I8,
        }
    }

    /// Values stored (images × dim).
    pub fn len(&self) -> usize {
        match self {
            Descriptors::F32(v) => v.len(),
            Descriptors::I8 { values, .. } => values.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes of the stored values (and scales).
    pub fn bytes(&self) -> usize {
        match self {
            Descriptors::F32(v) => v.len() * 4,
            Descriptors::I8 { values, scales } => values.len() + scales.len() * 4,
        }
    }

    /// Image `j`'s descriptor as f32 (`dim` values; the stored values for i8 storage).
    pub fn image(&self, j: usize, dim: usize) -> std::borrow::Cow<'_, [f32]> {
        match self {
            Descriptors::F32(v) => std::borrow::Cow::Borrowed(&v[j * dim..(j + 1) * dim]),
            Descriptors::I8 { values, scales } => std::borrow::Cow::Owned(
                values[j * dim..(j + 1) * dim]
                    .iter()
                    .map(|&q| q as f32 * scales[j])
                    .collect(),
            ),
        }
    }

    /// Feeds the stored bytes to a hasher, in large pieces (one call per value made the map
    /// id of a 50,000-image map take seconds).
    fn hash_into(&self, h: &mut crc32fast::Hasher) {
        let mut buf = Vec::with_capacity(1 << 16);
        let flush = |buf: &mut Vec<u8>, h: &mut crc32fast::Hasher| {
            h.update(buf);
            buf.clear();
        };
        match self {
            Descriptors::F32(v) => {
                for chunk in v.chunks(1 << 14) {
                    chunk
                        .iter()
                        .for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
                    flush(&mut buf, h);
                }
            }
            Descriptors::I8 { values, scales } => {
                h.update(b"i8");
                for chunk in values.chunks(1 << 16) {
                    buf.extend(chunk.iter().map(|&q| q as u8));
                    flush(&mut buf, h);
                }
                for chunk in scales.chunks(1 << 14) {
                    chunk
                        .iter()
                        .for_each(|x| buf.extend_from_slice(&x.to_le_bytes()));
                    flush(&mut buf, h);
                }
            }
        }
    }
}

/// The descriptors of the map images for one attribute, in [`MapBundle::frames`] order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttributeDescriptors {
    pub attribute: String,
    pub dim: usize,
    /// frames × dim values, row-major, as stored.
    pub descriptors: Descriptors,
    /// What the teacher learned from this attribute's map images (`Teacher::state` of
    /// gcnloc-teacher; empty for training-free teachers).
    pub teacher_state: Vec<f32>,
}

/// One more teacher's descriptors of a bundle's map images ([`MapBundle::more_teachers`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherDescriptors {
    /// Its id (name and settings), as [`MapBundle::teacher`].
    pub teacher: String,
    pub attributes: Vec<AttributeDescriptors>,
    /// The spec it was built with (see [`MapBundle::built_with`]).
    pub built_with: Option<String>,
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
    /// Where each class is (by class id), from its frames' positions: what the gcn service
    /// turns an answer into a `pose` with.
    pub places: MapPlaces,
    pub attributes: Vec<AttributeDescriptors>,
    /// Further teachers' descriptors of the same map images (`gcnloc build-map --teacher A
    /// --teacher B`), for a default student that reads every teacher's nearest map images;
    /// empty for a map of one teacher. `teacher` and `attributes` above are the first's.
    pub more_teachers: Vec<TeacherDescriptors>,
    /// The trained student, when there is one (`gcnloc train`).
    pub student: Option<BundledStudent>,
    /// The teacher spec the bundle was built with, an `onnx:` model's file as an absolute
    /// path (`gcnloc build-map` writes it so): the offline paths and the teacher service make
    /// the teacher from it, since an `onnx:` teacher's id names its model file but not where
    /// the file is; a `--teacher` given replaces it (a model that moved). See
    /// [`MapBundle::teacher_spec`].
    pub built_with: Option<String>,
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
    /// How many of the bundle's teachers' nearest images it reads side by side (1: the
    /// first's). The live pipeline serves students of at most `topics::LIVE_TEACHERS`
    /// ([`MapBundle::trained_student`]).
    pub teachers: usize,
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
    /// What to make this bundle's teacher from: the spec it was built with (or given again),
    /// else its id (enough for every teacher but `onnx:`, whose file must be given).
    pub fn teacher_spec(&self) -> &str {
        self.built_with.as_deref().unwrap_or(&self.teacher)
    }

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
        if self.places.places.len() != c {
            return Err(MapError::Invalid(format!(
                "{} places, the map has {c} classes",
                self.places.places.len()
            )));
        }
        let every = std::iter::once(&self.attributes)
            .chain(self.more_teachers.iter().map(|t| &t.attributes));
        if let Some(t) = self.more_teachers.iter().find(|t| t.attributes.is_empty()) {
            return Err(MapError::Invalid(format!(
                "teacher {} has no attribute",
                t.teacher
            )));
        }
        for a in every.flatten() {
            if a.dim == 0 || a.descriptors.len() != a.dim * self.frames.len() {
                return Err(MapError::Invalid(format!(
                    "{} holds {} values, not {} frames × {}",
                    a.attribute,
                    a.descriptors.len(),
                    self.frames.len(),
                    a.dim
                )));
            }
            if let Descriptors::I8 { scales, .. } = &a.descriptors {
                if scales.len() != self.frames.len() || scales.iter().any(|s| !s.is_finite()) {
                    return Err(MapError::Invalid(format!(
                        "{} has {} finite i8 scales, not one per frame ({})",
                        a.attribute,
                        scales.iter().filter(|s| s.is_finite()).count(),
                        self.frames.len()
                    )));
                }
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
            a.descriptors.hash_into(&mut h);
        }
        // (A map of one teacher keeps the id it had before bundles could hold several.)
        for t in &self.more_teachers {
            h.update(t.teacher.as_bytes());
            for a in &t.attributes {
                h.update(a.attribute.as_bytes());
                a.descriptors.hash_into(&mut h);
            }
        }
        h.finalize()
    }

    /// Every teacher's id with the spec it was built with ([`MapBundle::built_with`], each of
    /// [`MapBundle::more_teachers`]'s), the first one's first, the specs to settle.
    pub fn specs_mut(&mut self) -> Vec<(&str, &mut Option<String>)> {
        std::iter::once((self.teacher.as_str(), &mut self.built_with))
            .chain(
                self.more_teachers
                    .iter_mut()
                    .map(|t| (t.teacher.as_str(), &mut t.built_with)),
            )
            .collect()
    }

    /// Every teacher's id, the first one's first.
    pub fn teachers(&self) -> Vec<&str> {
        std::iter::once(self.teacher.as_str())
            .chain(self.more_teachers.iter().map(|t| t.teacher.as_str()))
            .collect()
    }

    /// The map as teacher `i` alone made it (0: the first): the bundle of one teacher that
    /// `gcnloc build-map --teacher` of that teacher alone writes, without a student.
    pub fn of_teacher(&self, i: usize) -> Option<MapBundle> {
        let (teacher, attributes, built_with) = match i {
            0 => (
                self.teacher.clone(),
                self.attributes.clone(),
                self.built_with.clone(),
            ),
            _ => {
                let t = self.more_teachers.get(i - 1)?;
                (
                    t.teacher.clone(),
                    t.attributes.clone(),
                    t.built_with.clone(),
                )
            }
        };
        Some(MapBundle {
            teacher,
            attributes,
            built_with,
            more_teachers: Vec::new(),
            student: None,
            ..self.clone_without_descriptors()
        })
    }

    /// This bundle with teachers `others` (one-teacher bundles of the same map images, as
    /// [`MapBundle::of_teacher`] gives them) after its own.
    pub fn with_teachers(mut self, others: Vec<MapBundle>) -> Result<MapBundle, MapError> {
        for o in others {
            if o.frames != self.frames || o.classes != self.classes {
                return Err(MapError::Invalid(format!(
                    "teacher {}'s map images or classes are not teacher {}'s",
                    o.teacher, self.teacher
                )));
            }
            if o.attribute_settings != self.attribute_settings {
                return Err(MapError::Invalid(format!(
                    "teacher {}'s attribute images were made otherwise than teacher {}'s",
                    o.teacher, self.teacher
                )));
            }
            self.more_teachers.push(TeacherDescriptors {
                teacher: o.teacher,
                attributes: o.attributes,
                built_with: o.built_with,
            });
        }
        self.validate()?;
        Ok(self)
    }

    /// Everything but the teachers' descriptors and the student (cheap to clone).
    fn clone_without_descriptors(&self) -> MapBundle {
        MapBundle {
            dataset: self.dataset.clone(),
            teacher: self.teacher.clone(),
            class_settings: self.class_settings.clone(),
            attribute_settings: self.attribute_settings.clone(),
            classes: self.classes.clone(),
            frames: self.frames.clone(),
            places: self.places.clone(),
            attributes: Vec::new(),
            more_teachers: Vec::new(),
            student: None,
            built_with: self.built_with.clone(),
        }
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

    /// The trained student the live pipeline serves, or an error naming the bundle (`path`)
    /// that has none, or whose student reads more teachers than the map has or a pipeline
    /// carries ([`crate::topics::LIVE_TEACHERS`]).
    pub fn trained_student(&self, path: &Path) -> Result<&BundledStudent, MapError> {
        let student = self
            .student
            .as_ref()
            .ok_or_else(|| MapError::NoStudent(path.display().to_string()))?;
        let (reads, has) = (student.teachers, self.teachers().len());
        if reads == 0 || reads > has || reads > crate::topics::LIVE_TEACHERS {
            return Err(MapError::Invalid(format!(
                "{}: its student reads the nearest map images of {reads} teachers; the map has \
                 {has} and a pipeline carries {} at most",
                path.display(),
                crate::topics::LIVE_TEACHERS
            )));
        }
        Ok(student)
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
            // No positions: NaN fields, which must read back equal.
            places: crate::pose::MapPlaces::from_frames(
                &[crate::pose::MapFramePosition {
                    class: 0,
                    position: None,
                    odometry_m: 0.0,
                }],
                1,
            ),
            attributes: vec![AttributeDescriptors {
                attribute: "rgb".into(),
                dim: 2,
                descriptors: Descriptors::F32(vec![1.0, 2.0, 3.0, 4.0]),
                teacher_state: vec![],
            }],
            more_teachers: Vec::new(),
            student: None,
            built_with: None,
        }
    }

    /// A fresh folder of this test process for `tag`, and the bundle file `name` in it.
    fn bundle_file(tag: &str, name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
        let dir = std::env::temp_dir().join(format!("gcnloc-map-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(name);
        (dir, file)
    }

    /// A bundle of two teachers round-trips; each teacher's map alone is what the bundle of
    /// that teacher alone is, descriptors and all; its id is not either one's; a teacher of
    /// other map images, or with descriptors missing, is refused.
    #[test]
    fn a_bundle_of_two_teachers_holds_each_ones_map() {
        let (dir, p) = bundle_file("two", "two.gcnloc");
        let mut cnn = small();
        cnn.teacher = "onnx:cnn".into();
        cnn.attributes[0].descriptors = Descriptors::F32(vec![5.0, 6.0, 7.0, 8.0]);
        let two = small().with_teachers(vec![cnn.clone()]).unwrap();
        assert_eq!(two.teachers(), ["hog", "onnx:cnn"]);
        two.write(&p).unwrap();
        let back = MapBundle::read(&p).unwrap();
        assert_eq!(back, two);
        assert_eq!(back.of_teacher(0).unwrap(), small());
        assert_eq!(back.of_teacher(1).unwrap(), cnn);
        assert!(back.of_teacher(2).is_none());
        assert_ne!(back.map_id(), small().map_id());
        assert_ne!(back.map_id(), cnn.map_id());
        let mut elsewhere = cnn.clone();
        elsewhere.frames[1].dataset_index = 7;
        let e = small()
            .with_teachers(vec![elsewhere])
            .unwrap_err()
            .to_string();
        assert!(e.contains("onnx:cnn's map images"), "{e}");
        let mut short = two.clone();
        short.more_teachers[0].attributes[0].descriptors = Descriptors::F32(vec![1.0]);
        assert!(short.validate().is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bundles_round_trip_and_inconsistent_ones_are_refused() {
        let (dir, p) = bundle_file("one", "m.gcnloc");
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
        bad.attributes[0].descriptors = Descriptors::F32(vec![1.0, 2.0, 3.0]);
        assert!(bad.validate().is_err());
        let mut other = small();
        other.attributes[0].descriptors = Descriptors::F32(vec![9.0, 2.0, 3.0, 4.0]);
        assert_ne!(other.map_id(), small().map_id());
        // i8 storage: another map id, and one scale per frame or it is refused.
        let mut q = small();
        q.attributes[0].descriptors = Descriptors::store(vec![1.0, 2.0, 3.0, 4.0], 2, Storage::I8);
        q.validate().unwrap();
        assert_ne!(q.map_id(), small().map_id());
        q.write(&p).unwrap();
        assert_eq!(MapBundle::read(&p).unwrap(), q);
        if let Descriptors::I8 { scales, .. } = &mut q.attributes[0].descriptors {
            scales.pop();
        }
        let e = q.validate().unwrap_err().to_string();
        assert!(
            e.contains("1 finite i8 scales, not one per frame (2)"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// An i8 bundle cut anywhere — in its header, its descriptors or its scales — is
    /// refused naming the file and saying it is truncated; whole, it reads back.
    #[test]
    fn a_truncated_i8_bundle_is_refused_by_name() {
        let (dir, p) = bundle_file("cut", "cut.gcnloc");
        let mut m = small();
        let values: Vec<f32> = (0..2 * 300).map(|i| (i % 7) as f32 - 3.0).collect();
        m.attributes[0].dim = 300;
        m.attributes[0].descriptors = Descriptors::store(values, 300, Storage::I8);
        m.write(&p).unwrap();
        let whole = std::fs::read(&p).unwrap();
        assert_eq!(MapBundle::read(&p).unwrap(), m);
        for keep in [10, 30, whole.len() / 2, whole.len() - 9, whole.len() - 1] {
            std::fs::write(&p, &whole[..keep]).unwrap();
            let e = MapBundle::read(&p).unwrap_err().to_string();
            assert!(
                e.contains("cut.gcnloc") && e.contains("truncated"),
                "cut to {keep} of {} bytes: {e}",
                whole.len()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// i8 storage keeps each value within half a step (its image's largest |value| / 254)
    /// and a zero image stays zero.
    #[test]
    fn i8_storage_rounds_each_value_to_its_images_scale() {
        let dim = 5;
        let values: Vec<f32> = (0..3 * dim)
            .map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.13)
            .collect();
        let mut values = values;
        values[2 * dim..].iter_mut().for_each(|v| *v = 0.0);
        let stored = Descriptors::store(values.clone(), dim, Storage::I8);
        assert_eq!((stored.len(), stored.bytes()), (15, 15 + 3 * 4));
        for j in 0..3 {
            let row = &values[j * dim..(j + 1) * dim];
            let max = row.iter().fold(0f32, |m, v| m.max(v.abs()));
            for (a, b) in row.iter().zip(stored.image(j, dim).iter()) {
                assert!((a - b).abs() <= max / 254.0 + 1e-7, "image {j}: {a} vs {b}");
            }
        }
        assert!(stored.image(2, dim).iter().all(|&v| v == 0.0));
        assert_eq!(Storage::parse("i8"), Ok(Storage::I8));
        assert!(Storage::parse("f16").unwrap_err().contains("f32 or i8"));
    }
}
