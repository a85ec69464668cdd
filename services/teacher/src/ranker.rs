//! The one ranking path: what the teacher service does to a live frame and what the offline
//! paths (train, eval) do to a query frame, so the two give the same vectors.
//!
//! - [`bundle_teacher`]: the teacher that built a map bundle, with what it learned from one
//!   attribute's map images, checked against the bundle.
//! - [`View`]: what a teacher looks at — a whole attribute image or an SVSL box of the RGB
//!   image — and [`View::describe`], which crops the box.
//! - [`Ranker`]: one attribute's map database and the node feature asked for; a descriptor
//!   becomes its node vector, its K nearest map images, or both.

use crate::database::{DatabaseError, Exclude, MapDatabase};
use crate::ranking::{nearest_images, node_feature};
use crate::{create, create_from_id, crop_rgb, Teacher, TeacherError};
use gcnloc_contract::graph::{svsl_box, NodeFeature, SVSL_BOXES, SVSL_BOX_IDS};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;

/// Why a bundle's teacher or database cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RankerError {
    #[error(transparent)]
    Teacher(#[from] TeacherError),
    #[error(transparent)]
    Database(#[from] DatabaseError),
    #[error(transparent)]
    Map(#[from] gcnloc_contract::map::MapError),
    #[error(
        "the map was built by teacher {built:?}; --teacher gives {given:?} (give the spec of \
         one of the map's teachers, or rebuild the map with this one)"
    )]
    OtherTeacher { built: String, given: String },
    #[error("the map's {attribute} descriptors have {map} values, the teacher gives {teacher}")]
    Dim {
        attribute: &'static str,
        map: usize,
        teacher: usize,
    },
}

/// Settles what each of `bundle`'s teachers is made from: a spec of `given` (`--teacher`,
/// each refused unless it makes one of the map's teachers), else the spec it was built with
/// while that still makes its teacher; a recorded spec that no longer does (an `onnx:` model
/// that moved or changed) is forgotten, so that making the teacher from its id says to give
/// the spec. The one place train and the teacher service take `--teacher`.
pub fn settle_specs(bundle: &mut MapBundle, given: &[String]) -> Result<(), RankerError> {
    let mut specs = bundle.specs_mut();
    for (id, built_with) in specs.iter_mut() {
        if !built_with
            .as_deref()
            .is_some_and(|s| create(s).is_ok_and(|t| t.id() == *id))
        {
            **built_with = None;
        }
    }
    for spec in given {
        let id = create(spec)?.id();
        match specs.iter_mut().find(|(t, _)| *t == id) {
            Some((_, built_with)) => **built_with = Some(spec.clone()),
            None => {
                let built: Vec<&str> = specs.iter().map(|(t, _)| *t).collect();
                return Err(RankerError::OtherTeacher {
                    built: built.join(" and "),
                    given: id,
                });
            }
        }
    }
    Ok(())
}

/// The teacher that described `attribute` of `bundle`, restored with what it learned from
/// that attribute's map images, made from the spec the bundle records (or was given,
/// [`settle_specs`]), else from its id (an `onnx:` id says to give the spec). Refused when it
/// is not the teacher that built the map, or gives descriptors of another size.
pub fn bundle_teacher(
    bundle: &MapBundle,
    attribute: Attribute,
) -> Result<Box<dyn Teacher>, RankerError> {
    let mut teacher = match bundle.built_with.as_deref() {
        Some(s) => create(s)?,
        None => create_from_id(&bundle.teacher)?,
    };
    if teacher.id() != bundle.teacher {
        return Err(RankerError::OtherTeacher {
            built: bundle.teacher.clone(),
            given: teacher.id(),
        });
    }
    let a = bundle.attribute(attribute)?;
    teacher.restore(&a.teacher_state)?;
    if a.dim != teacher.dim() {
        return Err(RankerError::Dim {
            attribute: attribute.name(),
            map: a.dim,
            teacher: teacher.dim(),
        });
    }
    Ok(teacher)
}

/// What a teacher looks at: a whole attribute image, or SVSL box `i` (one of
/// [`SVSL_BOX_IDS`]: 1 CENTER, 2 RIGHT, 3 LEFT; docs/method.md §5) of the RGB image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Whole(Attribute),
    RgbBox(u8),
}

impl View {
    /// The four node slots of an SVSL graph: the whole RGB image, then its boxes 1, 2, 3.
    pub fn svsl() -> [View; SVSL_BOXES.len()] {
        let [a, b, c] = SVSL_BOX_IDS;
        [
            View::Whole(Attribute::Rgb),
            View::RgbBox(a),
            View::RgbBox(b),
            View::RgbBox(c),
        ]
    }

    /// The attribute whose teacher (and database) serves this view.
    pub fn attribute(self) -> Attribute {
        match self {
            View::Whole(a) => a,
            View::RgbBox(_) => Attribute::Rgb,
        }
    }

    /// Describes this view of `image` (RGB8, `width × height`: the attribute image of a
    /// whole view, the RGB image of a box) into `out`.
    pub fn describe(
        self,
        teacher: &mut dyn Teacher,
        image: &[u8],
        width: u32,
        height: u32,
        out: &mut [f32],
    ) -> Result<(), TeacherError> {
        match self {
            View::Whole(_) => teacher.describe(image, width, height, out),
            View::RgbBox(i) => {
                let (x, y, w, h) = svsl_box(i as usize, width, height);
                let crop = crop_rgb(image, width, (x, y, w, h));
                teacher.describe(&crop, w, h, out)
            }
        }
    }
}

/// A query's node vector and its class distances.
pub type Ranked = (Vec<f32>, Vec<f32>);

/// One attribute's map database and the node feature its vectors carry.
pub struct Ranker {
    db: MapDatabase,
    feature: NodeFeature,
}

impl Ranker {
    pub fn new(
        bundle: &MapBundle,
        attribute: Attribute,
        feature: NodeFeature,
    ) -> Result<Self, RankerError> {
        Ok(Self {
            db: MapDatabase::from_bundle(bundle, attribute)?,
            feature,
        })
    }

    pub fn db(&self) -> &MapDatabase {
        &self.db
    }

    pub fn feature(&self) -> NodeFeature {
        self.feature
    }

    /// Values of a node vector: the descriptor's for raw vectors, else one per class.
    pub fn vector_len(&self) -> usize {
        match self.feature {
            NodeFeature::Raw => self.db.dim(),
            _ => self.db.class_count(),
        }
    }

    /// The node vector of a query from its descriptor and its class distances.
    pub fn vector(&self, descriptor: &[f32], class_distances: &[f32]) -> Vec<f32> {
        node_feature(self.feature, descriptor, class_distances)
    }

    /// The node vector of a query that sees the whole map.
    pub fn rank(&self, descriptor: &[f32]) -> Result<Vec<f32>, DatabaseError> {
        let d = self.db.class_distances(descriptor, Exclude::None)?;
        Ok(self.vector(descriptor, &d))
    }

    /// The node vectors of many queries (`descriptors`: one after the other), each not seeing
    /// the map images of its `exclude`, in one matrix product; with the class distances.
    pub fn rank_batch(
        &self,
        descriptors: &[f32],
        exclude: &[Exclude],
    ) -> Result<Vec<Ranked>, DatabaseError> {
        let classes = self.db.class_count();
        let all = self.db.class_distances_batch(descriptors, exclude)?;
        Ok(descriptors
            .chunks_exact(self.db.dim())
            .zip(all.chunks_exact(classes))
            .map(|(q, d)| (self.vector(q, d), d.to_vec()))
            .collect())
    }

    /// The `k` nearest map images of a query (their positions in the bundle, nearest first,
    /// −1 past the map's end) and its node vector.
    pub fn nearest(
        &self,
        descriptor: &[f32],
        k: usize,
    ) -> Result<(Vec<f32>, Vec<f32>), DatabaseError> {
        let all = self.db.image_distances(descriptor, &Exclude::None)?;
        let d = self.db.class_distances_of_images(&all);
        Ok((positions(&all, k), self.vector(descriptor, &d)))
    }

    /// The `k` nearest map images of a query alone, as [`Ranker::nearest`] gives them (a
    /// further teacher's lists, whose class vector nobody reads).
    pub fn nearest_only(&self, descriptor: &[f32], k: usize) -> Result<Vec<f32>, DatabaseError> {
        Ok(positions(
            &self.db.image_distances(descriptor, &Exclude::None)?,
            k,
        ))
    }
}

/// The `k` nearest of the map images at distances `all`, their positions as f32, −1 past the
/// map's end.
fn positions(all: &[f32], k: usize) -> Vec<f32> {
    let mut ids: Vec<f32> = nearest_images(all, k)
        .into_iter()
        .map(|j| j as f32)
        .collect();
    ids.resize(k, -1.0);
    ids
}
