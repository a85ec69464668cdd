//! The offline path (train, eval): the same teacher vectors and scene graphs the live
//! pipeline makes, computed in process from a map bundle and a dataset.
//!
//! - Map side: each map image's teacher vector comes from its bundle database with the
//!   image kept or left out ([`SelfFeatures`]); MVIL training graphs are the map's view
//!   sequences, SVSL training graphs one per map image (its boxes described from the image).
//! - Query side: every frame of the query traversal is described (attribute images made by
//!   the services' code), ranked against the bundle's databases, and the scored view
//!   sequences of the pair protocol become graphs.

use crate::cache::DescriptorCache;
use crate::describe::{Describer, View};
use crate::map_vectors::MapVectors;
use gcnloc_contract::graph::{
    GraphKind, GraphSpec, NodeFeature, SceneGraph, SelfFeatures as GraphSelfFeatures,
};
use gcnloc_contract::map::MapBundle;
use gcnloc_contract::messages::Attribute;
use gcnloc_graph::{mvil_from_vectors, svsl_from_vectors};
use gcnloc_teacher::database::{Exclude, SelfFeatures};
use gcnloc_teacher::ranker::Ranker;
use gcnloc_truth::traversal::{GroundTruthArgs, PairProtocol, Traversal};
use std::collections::HashMap;

use crate::BoxError;

/// Per frame, per node slot: the teacher's vector.
pub type Vectors = Vec<Vec<Vec<f32>>>;

/// A scored query sequence: its frames (traversal indices, in order) and its truth as a
/// map class id (None for a query-only place, always wrong).
pub type Scored = (Vec<usize>, Option<u32>);

/// The node slots of a frame for a graph spec: MVIL, its attributes; SVSL, the whole RGB
/// image then its three boxes.
pub fn views(spec: &GraphSpec) -> Vec<View> {
    match spec.kind {
        GraphKind::Mvil => spec.attributes.iter().map(|&a| View::Whole(a)).collect(),
        GraphKind::Svsl | GraphKind::SvslNoEdges => View::svsl().to_vec(),
    }
}

/// The bundle position of every map frame, by dataset index.
fn positions(bundle: &MapBundle) -> HashMap<u64, usize> {
    bundle
        .frames
        .iter()
        .enumerate()
        .map(|(p, f)| (f.dataset_index, p))
        .collect()
}

/// The traversal position of every map image of the bundle, in bundle order; an error
/// naming both when `map` (the spec `map_spec`) is not the dataset the bundle was built from.
pub fn map_positions(
    bundle: &MapBundle,
    map: &Traversal,
    map_spec: &str,
) -> Result<Vec<usize>, BoxError> {
    let at: HashMap<u64, usize> = map
        .frames()
        .iter()
        .enumerate()
        .map(|(k, f)| (f.index, k))
        .collect();
    bundle
        .frames
        .iter()
        .map(|f| {
            at.get(&f.dataset_index).copied().ok_or_else(|| {
                format!(
                    "{map_spec}: has no frame {} of the map bundle (built from {})",
                    f.dataset_index, bundle.dataset
                )
                .into()
            })
        })
        .collect()
}

/// Refuses attribute names the bundle has no database for, naming the bundle (`path`).
pub fn check_attributes(
    bundle: &MapBundle,
    names: &[Attribute],
    path: &std::path::Path,
    hint: &str,
) -> Result<(), BoxError> {
    for n in names.iter().map(|a| a.name()) {
        if !bundle.attribute_names().contains(&n) {
            return Err(format!(
                "{}: the map has no {n} database (it has {}){hint}",
                path.display(),
                bundle.attribute_names().join(", ")
            )
            .into());
        }
    }
    Ok(())
}

/// How a GCN's training graphs rank the map's own images (the default student's versions
/// are made by its own training, not here).
pub fn self_mode(mode: GraphSelfFeatures, window: usize) -> Result<SelfFeatures, BoxError> {
    match mode {
        GraphSelfFeatures::Kept => Ok(SelfFeatures::Kept),
        GraphSelfFeatures::Out => Ok(SelfFeatures::LeftOut { window: 0 }),
        GraphSelfFeatures::OutWindow => Ok(SelfFeatures::LeftOut { window }),
        GraphSelfFeatures::Versions => {
            Err("self-features \"versions\" are the default student's; the paper's GCN takes kept, out or out-window".into())
        }
    }
}

/// The rankers of the views' attributes.
fn rankers(
    bundle: &MapBundle,
    views: &[View],
    feature: NodeFeature,
) -> Result<Vec<Ranker>, BoxError> {
    views
        .iter()
        .map(|v| Ok(Ranker::new(bundle, v.attribute(), feature)?))
        .collect()
}

/// The teacher states of the views (a box is described by the RGB teacher).
pub fn states(bundle: &MapBundle, views: &[View]) -> Result<Vec<Vec<f32>>, BoxError> {
    views
        .iter()
        .map(|v| Ok(bundle.attribute(v.attribute())?.teacher_state.clone()))
        .collect()
}

/// The map side of the offline path: the bundle, the traversal it was built from (`spec`
/// names it in messages), the ground truth, how many workers describe images and the
/// descriptor cache.
#[derive(Clone, Copy)]
pub struct MapSide<'a> {
    pub bundle: &'a MapBundle,
    pub traversal: &'a Traversal,
    pub spec: &'a str,
    pub gt: &'a GroundTruthArgs,
    pub workers: usize,
    /// The descriptor cache, if any.
    pub cache: Option<&'a DescriptorCache>,
    /// An outside teacher's vectors of the map's frames, to train on instead of gcnloc's
    /// teacher's (`gcnloc train --map-vectors`).
    pub vectors: Option<&'a MapVectors>,
}

/// The training graphs of the map for `spec`.
pub fn map_graphs(side: &MapSide, spec: &GraphSpec) -> Result<Vec<SceneGraph>, BoxError> {
    if let Some(outside) = side.vectors {
        if spec.kind != GraphKind::Mvil {
            return Err("map vectors make MVIL graphs (--kind mvil)".into());
        }
        if spec.feature != outside.feature {
            return Err(format!(
                "the map vectors hold feature {}, the student is asked for {} (--feature)",
                outside.feature.name(),
                spec.feature.name()
            )
            .into());
        }
        let pos = positions(side.bundle);
        return mvil_graphs(side, spec, &pos, |j, slot| {
            outside.vector(spec.attributes[slot], j)
        });
    }
    let (bundle, map, map_spec) = (side.bundle, side.traversal, side.spec);
    let views = views(spec);
    let rankers = rankers(bundle, &views, spec.feature)?;
    let mode = self_mode(spec.self_features, spec.window)?;
    let exclude = |j: usize| mode.exclusion(j, bundle.frames.len());
    let pos = positions(bundle);
    let in_map: std::collections::HashSet<u64> = map.frames().iter().map(|f| f.index).collect();
    if let Some(f) = bundle
        .frames
        .iter()
        .find(|f| !in_map.contains(&f.dataset_index))
    {
        return Err(format!(
            "{map_spec}: has no frame {} of the map bundle (built from {}): give the dataset \
             the map was built from",
            f.dataset_index, bundle.dataset
        )
        .into());
    }
    // Whole-image views straight from the databases; boxes need the images.
    let box_slots: Vec<usize> = (0..views.len())
        .filter(|&i| matches!(views[i], View::RgbBox(_)))
        .collect();
    let mut boxes: HashMap<usize, Vec<Vec<f32>>> = HashMap::new();
    if !box_slots.is_empty() {
        let frames: Vec<usize> = (0..map.frames().len())
            .filter(|&k| pos.contains_key(&map.frames()[k].index))
            .collect();
        let box_views: Vec<View> = box_slots.iter().map(|&i| views[i]).collect();
        let st = states(bundle, &box_views)?;
        let describer = Describer {
            traversal: map,
            teacher: bundle.teacher_spec(),
            views: &box_views,
            states: &st,
            settings: &bundle.attribute_settings,
            augment: None,
            cache: side.cache,
            workers: side.workers,
        };
        for (k, d) in describer.describe(&frames, "map frames (SVSL boxes)")? {
            boxes.insert(pos[&map.frames()[k].index], d);
        }
    }
    // Each whole view's class distances of every map image at once.
    let whole: Vec<Option<Vec<f32>>> = (0..views.len())
        .map(|slot| match views[slot] {
            View::Whole(_) => Some(rankers[slot].db().self_distances_all(mode)),
            View::RgbBox(_) => None,
        })
        .collect();
    let classes = bundle.classes.len();
    // Each box view's class distances of every map image's box, 256 images per product.
    let mut box_distances: HashMap<usize, Vec<f32>> = HashMap::new();
    for (b, &slot) in box_slots.iter().enumerate() {
        let n = bundle.frames.len();
        let mut all = Vec::with_capacity(n * classes);
        for start in (0..n).step_by(256) {
            let end = (start + 256).min(n);
            let flat: Vec<f32> = (start..end)
                .flat_map(|j| boxes[&j][b].iter().copied())
                .collect();
            let ex: Vec<Exclude> = (start..end).map(exclude).collect();
            all.extend(rankers[slot].db().class_distances_batch(&flat, &ex)?);
        }
        box_distances.insert(slot, all);
    }
    let vector = |j: usize, slot: usize| -> Result<Vec<f32>, BoxError> {
        let ranker = &rankers[slot];
        let desc: Vec<f32> = match views[slot] {
            View::Whole(_) => ranker.db().descriptor(j).to_vec(),
            View::RgbBox(_) => {
                let b = box_slots
                    .iter()
                    .position(|&s| s == slot)
                    .expect("a box slot");
                boxes[&j][b].clone()
            }
        };
        let d = match (views[slot], mode) {
            (View::Whole(_), _) => {
                whole[slot].as_ref().expect("a whole view")[j * classes..(j + 1) * classes].to_vec()
            }
            (View::RgbBox(_), _) => box_distances[&slot][j * classes..(j + 1) * classes].to_vec(),
        };
        Ok(ranker.vector(&desc, &d))
    };
    let label = |j: usize| Some(bundle.frames[j].class);
    let mut graphs = Vec::new();
    match spec.kind {
        GraphKind::Mvil => return mvil_graphs(side, spec, &pos, vector),
        GraphKind::Svsl | GraphKind::SvslNoEdges => {
            for j in 0..bundle.frames.len() {
                let v: Vec<Vec<f32>> = (0..4)
                    .map(|slot| vector(j, slot))
                    .collect::<Result<_, _>>()?;
                graphs.push(svsl_from_vectors(
                    [&v[0], &v[1], &v[2], &v[3]],
                    spec.kind == GraphKind::Svsl,
                    label(j),
                ));
            }
        }
    }
    Ok(graphs)
}

/// The MVIL graphs of the map's view sequences, node slot `slot` of map image `j` being
/// `vector(j, slot)`; labelled with their class.
fn mvil_graphs(
    side: &MapSide,
    spec: &GraphSpec,
    pos: &HashMap<u64, usize>,
    vector: impl Fn(usize, usize) -> Result<Vec<f32>, BoxError>,
) -> Result<Vec<SceneGraph>, BoxError> {
    let map = side.traversal;
    let mut graphs = Vec::new();
    for s in &map.sequences(spec.window, spec.spacing_m).sequences {
        let js: Option<Vec<usize>> = s
            .frames
            .iter()
            .map(|&k| pos.get(&map.frames()[k].index).copied())
            .collect();
        let Some(js) = js else { continue };
        let vecs: Vectors = js
            .iter()
            .map(|&j| {
                (0..spec.attributes.len())
                    .map(|slot| vector(j, slot))
                    .collect()
            })
            .collect::<Result<_, _>>()?;
        graphs.push(mvil_from_vectors(
            &vecs,
            Some(side.bundle.frames[js[0]].class),
        ));
    }
    Ok(graphs)
}

/// A query traversal described for some views: the descriptors of every frame of a scored
/// sequence, and the scored sequences with their truth in the map's class ids.
pub struct QueryDescriptors {
    pub views: Vec<View>,
    /// Query frame index → its descriptor per view.
    pub descriptors: HashMap<usize, Vec<Vec<f32>>>,
    /// (frames of the sequence, truth as a map class id; None for a query-only place).
    pub sequences: Vec<Scored>,
}

/// The scored view sequences of `query` against the map of `bundle` (the pair protocol of
/// docs/method.md), with their truth in the bundle's class ids.
pub fn scored_sequences(
    bundle: &MapBundle,
    map: &Traversal,
    query: &Traversal,
    gt: &GroundTruthArgs,
) -> Result<Vec<Scored>, BoxError> {
    let pair = PairProtocol::new(map, query, gt)?;
    let by_key: HashMap<_, u32> = bundle
        .classes
        .iter()
        .enumerate()
        .map(|(i, c)| (c.key, i as u32))
        .collect();
    let scored_starts: std::collections::HashSet<usize> =
        pair.queries.iter().map(|(i, _)| *i).collect();
    Ok(query
        .sequences(gt.window, gt.spacing_m)
        .sequences
        .iter()
        .filter(|s| scored_starts.contains(&s.frames[0]))
        .map(|s| (s.frames.clone(), by_key.get(&s.key).copied()))
        .collect())
}

/// Describes every frame of the scored sequences of `query` for `views` with the bundle's
/// teacher.
pub fn describe_query(
    bundle: &MapBundle,
    map: &Traversal,
    query: &Traversal,
    gt: &GroundTruthArgs,
    views: &[View],
    workers: usize,
    cache: Option<&DescriptorCache>,
) -> Result<QueryDescriptors, BoxError> {
    let sequences = scored_sequences(bundle, map, query, gt)?;
    let mut frames: Vec<usize> = sequences.iter().flat_map(|(f, _)| f.clone()).collect();
    frames.sort_unstable();
    frames.dedup();
    let st = states(bundle, views)?;
    let described = Describer {
        traversal: query,
        teacher: bundle.teacher_spec(),
        views,
        states: &st,
        settings: &bundle.attribute_settings,
        augment: None,
        cache,
        workers,
    }
    .describe(&frames, "query frames")?;
    Ok(QueryDescriptors {
        views: views.to_vec(),
        descriptors: described.into_iter().collect(),
        sequences,
    })
}

impl QueryDescriptors {
    /// The node vectors for `views` (a subset of the described views; the first must be
    /// the whole RGB image) ranked against the bundle's databases.
    pub fn vectors(
        &self,
        bundle: &MapBundle,
        views: &[View],
        feature: NodeFeature,
    ) -> Result<QuerySet, BoxError> {
        let slots: Vec<usize> = views
            .iter()
            .map(|v| {
                self.views
                    .iter()
                    .position(|w| w == v)
                    .ok_or_else(|| format!("the query was not described for {v:?}"))
            })
            .collect::<Result<_, _>>()?;
        let rankers = rankers(bundle, views, feature)?;
        let mut frames: Vec<usize> = self.descriptors.keys().copied().collect();
        frames.sort_unstable();
        let mut vectors: HashMap<usize, Vec<Vec<f32>>> = frames
            .iter()
            .map(|&k| (k, Vec::with_capacity(views.len())))
            .collect();
        let mut rgb_distances = HashMap::new();
        for (i, &slot) in slots.iter().enumerate() {
            // 256 frames per matrix product.
            for chunk in frames.chunks(256) {
                let flat: Vec<f32> = chunk
                    .iter()
                    .flat_map(|k| self.descriptors[k][slot].iter().copied())
                    .collect();
                let ranked = rankers[i].rank_batch(&flat, &vec![Exclude::None; chunk.len()])?;
                for (k, (vector, dist)) in chunk.iter().zip(ranked) {
                    if i == 0 {
                        rgb_distances.insert(*k, dist);
                    }
                    vectors.get_mut(k).expect("every frame").push(vector);
                }
            }
        }
        Ok(QuerySet {
            vectors,
            rgb_distances,
            sequences: self.sequences.clone(),
            classes: bundle.classes.len(),
        })
    }
}

/// A query traversal ranked against a map: the vectors of every frame of a scored
/// sequence, and the scored sequences with their truth in the map's class ids.
pub struct QuerySet {
    /// Query frame index → its vectors per view.
    pub vectors: HashMap<usize, Vec<Vec<f32>>>,
    /// Class distances of the RGB view per query frame (for the teacher's own baselines).
    pub rgb_distances: HashMap<usize, Vec<f32>>,
    /// (frames of the sequence, truth as a map class id; None for a query-only place).
    pub sequences: Vec<Scored>,
    pub classes: usize,
}

impl QuerySet {
    /// The graph of scored sequence `i` for `spec`.
    pub fn graph(&self, i: usize, spec: &GraphSpec) -> SceneGraph {
        let (frames, truth) = &self.sequences[i];
        match spec.kind {
            GraphKind::Mvil => {
                let vecs: Vectors = frames.iter().map(|k| self.vectors[k].clone()).collect();
                mvil_from_vectors(&vecs, *truth)
            }
            GraphKind::Svsl | GraphKind::SvslNoEdges => {
                let v = &self.vectors[&frames[0]];
                svsl_from_vectors(
                    [&v[0], &v[1], &v[2], &v[3]],
                    spec.kind == GraphKind::Svsl,
                    *truth,
                )
            }
        }
    }
}
