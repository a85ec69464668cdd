//! Scene-graph assembly (docs/method.md §5, docs/protocol.md): the teacher publishes one vector per attribute
//! image of a frame (`rank/<attr>`); [`Assembler`] joins them by frame id, keeps the recent
//! frames, and makes an MVIL graph whenever a view sequence of W frames is complete.
//!
//! - **Join**: a frame is complete when every attribute of the graph has arrived. A frame
//!   still incomplete `timeout` after its first vector is dropped and counted.
//! - **Order**: frames are released to the window in frame-id order; a complete frame waits
//!   for earlier incomplete ones (scaled-out stages can finish frames out of order).
//! - **Sequences**, as offline ([`gcnloc_truth::sequences`]): from every start frame, the
//!   next frame is the first one more than `spacing_m` further by odometry, or the next frame
//!   id when odometry is unknown (a dropped frame then breaks the sequences across it). The
//!   graph of a start is emitted when its W-th frame is released. A sequence whose frames do
//!   not all have the start's ground-truth class is dropped and counted (as offline), unless
//!   the classes are unknown. Odometry that goes back starts a new traversal (a looping
//!   source's next pass): no sequence spans it.
//!
//! ```
//! use gcnloc_graph::{Assembler, RankVector};
//! use gcnloc_contract::messages::Attribute;
//! let mut a = Assembler::new(vec![Attribute::Rgb], 2, 2.0, 1_000_000_000);
//! let v = |id: u64| RankVector { frame_id: id, stamp_ns: id, odometry_m: f64::NAN,
//!     class: Some(0), attribute: Attribute::Rgb, values: vec![1.0, 0.5] };
//! assert!(a.push(v(0), 0).is_empty());
//! let out = a.push(v(1), 0);
//! assert_eq!(out.len(), 1);
//! assert_eq!((out[0].graph.nodes, out[0].graph.edges.clone()), (2, vec![(0, 1)]));
//! ```

use gcnloc_contract::graph::{mvil_edges, GraphKind, SceneGraph};
use gcnloc_contract::messages::Attribute;
use gcnloc_truth::sequences::{LiveSequences, SeenFrame};
use std::collections::BTreeMap;

/// One teacher vector of one attribute image.
#[derive(Debug, Clone, PartialEq)]
pub struct RankVector {
    pub frame_id: u64,
    pub stamp_ns: u64,
    pub odometry_m: f64,
    pub class: Option<u32>,
    pub attribute: Attribute,
    pub values: Vec<f32>,
}

/// A frame with every attribute's vector.
#[derive(Debug, Clone)]
struct Frame {
    id: u64,
    stamp_ns: u64,
    odometry_m: f64,
    class: Option<u32>,
    /// One per attribute slot.
    vectors: Vec<Vec<f32>>,
    /// When the last vector arrived.
    joined_ns: u64,
}

#[derive(Debug)]
struct Partial {
    first_ns: u64,
    frame: Frame,
    have: Vec<bool>,
}

/// A graph ready to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Assembled {
    pub graph: SceneGraph,
    pub first_frame_id: u64,
    pub last_frame_id: u64,
    /// Capture stamp of the last frame.
    pub stamp_ns: u64,
    /// When the last frame's last vector arrived.
    pub joined_ns: u64,
}

/// What the assembler did, for the stats topic and the end report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblyCounts {
    pub vectors: u64,
    pub frames_joined: u64,
    /// Frames with an attribute missing after the timeout.
    pub frames_dropped: u64,
    /// Vectors refused: unknown attribute for this graph, wrong length, duplicate, or for a
    /// frame already released or dropped.
    pub vectors_refused: u64,
    pub graphs: u64,
    /// Sequences dropped because they cross a class boundary.
    pub crossing: u64,
    /// Times the odometry went back (a new pass of a looping source, a reset odometer).
    pub passes: u64,
}

pub struct Assembler {
    kind: GraphKind,
    attributes: Vec<Attribute>,
    timeout_ns: u64,
    dim: Option<usize>,
    pending: BTreeMap<u64, Partial>,
    complete: BTreeMap<u64, Frame>,
    /// Released frames and the sequence rule over them.
    sequences: LiveSequences<Frame>,
    /// Frame ids at or below this were released or dropped.
    released_up_to: Option<u64>,
    pub counts: AssemblyCounts,
}

impl Assembler {
    /// SVSL graphs, one per frame: slot 0 the whole RGB image, slots 1–3 the CENTER, RIGHT
    /// and LEFT boxes (given to [`Assembler::push_slot`]); star edges or none.
    pub fn svsl(star: bool, timeout_ns: u64) -> Self {
        let mut a = Self::new(vec![Attribute::Rgb; 4], 1, 0.0, timeout_ns);
        a.kind = if star {
            GraphKind::Svsl
        } else {
            GraphKind::SvslNoEdges
        };
        a
    }

    /// `attributes`: the node slots of a frame, RGB first; `window` ≥ 1.
    pub fn new(attributes: Vec<Attribute>, window: usize, spacing_m: f64, timeout_ns: u64) -> Self {
        Self {
            kind: GraphKind::Mvil,
            attributes,
            timeout_ns,
            dim: None,
            pending: BTreeMap::new(),
            complete: BTreeMap::new(),
            sequences: LiveSequences::new(window, spacing_m),
            released_up_to: None,
            counts: AssemblyCounts::default(),
        }
    }

    fn too_old(&self, id: u64) -> bool {
        self.released_up_to.is_some_and(|r| id <= r)
    }

    /// Takes one vector received at `now_ns`, in the slot of its attribute; returns the
    /// graphs it completes.
    pub fn push(&mut self, v: RankVector, now_ns: u64) -> Vec<Assembled> {
        let slot = self.attributes.iter().position(|a| *a == v.attribute);
        self.push_slot(slot, v, now_ns)
    }

    /// Takes one vector for node slot `slot` (None: not one of this graph's).
    pub fn push_slot(&mut self, slot: Option<usize>, v: RankVector, now_ns: u64) -> Vec<Assembled> {
        self.counts.vectors += 1;
        let slot = slot.filter(|&s| s < self.attributes.len());
        let dim_ok = self.dim.is_none_or(|d| d == v.values.len()) && !v.values.is_empty();
        let Some(slot) = slot.filter(|_| dim_ok && !self.too_old(v.frame_id)) else {
            self.counts.vectors_refused += 1;
            return self.expire(now_ns);
        };
        self.dim = Some(v.values.len());
        let k = self.attributes.len();
        let p = self.pending.entry(v.frame_id).or_insert_with(|| Partial {
            first_ns: now_ns,
            frame: Frame {
                id: v.frame_id,
                stamp_ns: v.stamp_ns,
                odometry_m: v.odometry_m,
                class: v.class,
                vectors: vec![Vec::new(); k],
                joined_ns: now_ns,
            },
            have: vec![false; k],
        });
        if p.have[slot] {
            self.counts.vectors_refused += 1;
            return self.expire(now_ns);
        }
        p.have[slot] = true;
        p.frame.vectors[slot] = v.values;
        p.frame.joined_ns = now_ns;
        if p.have.iter().all(|h| *h) {
            let p = self.pending.remove(&v.frame_id).expect("just seen");
            self.counts.frames_joined += 1;
            self.complete.insert(p.frame.id, p.frame);
        }
        self.expire(now_ns)
    }

    /// Drops frames incomplete for longer than the timeout, releases what can be released.
    pub fn expire(&mut self, now_ns: u64) -> Vec<Assembled> {
        let late: Vec<u64> = self
            .pending
            .iter()
            .filter(|(_, p)| now_ns.saturating_sub(p.first_ns) > self.timeout_ns)
            .map(|(id, _)| *id)
            .collect();
        for id in late {
            self.pending.remove(&id);
            self.counts.frames_dropped += 1;
            self.released_up_to = Some(self.released_up_to.map_or(id, |r| r.max(id)));
        }
        let mut out = Vec::new();
        // Release complete frames older than every pending one.
        while let Some((&id, _)) = self.complete.first_key_value() {
            if self.pending.first_key_value().is_some_and(|(&p, _)| p < id) {
                break;
            }
            let f = self.complete.remove(&id).expect("first key");
            self.released_up_to = Some(self.released_up_to.map_or(id, |r| r.max(id)));
            let seen = SeenFrame {
                id: f.id,
                odometry_m: f.odometry_m,
                class: f.class,
            };
            let chains = self.sequences.release(seen, f);
            self.counts.passes = self.sequences.passes();
            self.counts.crossing = self.sequences.crossing();
            self.sequences_ending_now(chains, &mut out);
        }
        out
    }

    /// The graphs whose W-th frame is the newest released frame: `chains`, the sequences
    /// the rule gives ending there.
    fn sequences_ending_now(&mut self, chains: Vec<Vec<usize>>, out: &mut Vec<Assembled>) {
        if self.kind != GraphKind::Mvil {
            let f = self.sequences.newest().expect("just released");
            let v: Vec<&[f32]> = f.vectors.iter().map(|v| v.as_slice()).collect();
            out.push(Assembled {
                graph: svsl_from_vectors(
                    [v[0], v[1], v[2], v[3]],
                    self.kind == GraphKind::Svsl,
                    f.class,
                ),
                first_frame_id: f.id,
                last_frame_id: f.id,
                stamp_ns: f.stamp_ns,
                joined_ns: f.joined_ns,
            });
            self.counts.graphs += 1;
            return;
        }
        for chain in chains {
            let frames: Vec<&Frame> = chain.iter().map(|&i| self.sequences.item(i)).collect();
            let class = frames[0].class;
            out.push(mvil_graph(&frames, class, self.dim.unwrap_or(0)));
            self.counts.graphs += 1;
        }
    }
}

/// The MVIL graph of `frames` (each with K vectors of `dim` values): RGB nodes first, then
/// each frame's K − 1 attribute nodes ([`gcnloc_contract::graph`]).
fn mvil_graph(frames: &[&Frame], class: Option<u32>, dim: usize) -> Assembled {
    let w = frames.len();
    let k = frames[0].vectors.len();
    let mut features = Vec::with_capacity(w * k * dim);
    for f in frames {
        features.extend_from_slice(&f.vectors[0]);
    }
    for f in frames {
        for v in &f.vectors[1..] {
            features.extend_from_slice(v);
        }
    }
    let last = frames[w - 1];
    Assembled {
        graph: SceneGraph {
            nodes: w * k,
            dim,
            features,
            edges: mvil_edges(w, k),
            label: class,
        },
        first_frame_id: frames[0].id,
        last_frame_id: last.id,
        stamp_ns: last.stamp_ns,
        joined_ns: last.joined_ns,
    }
}

/// The MVIL graph of a sequence from vectors already at hand, in the same node order as the
/// live assembler: `vectors[t][a]` is attribute slot a of frame t. The offline path (train,
/// eval) builds its graphs with this.
pub fn mvil_from_vectors(vectors: &[Vec<Vec<f32>>], label: Option<u32>) -> SceneGraph {
    let frames: Vec<Frame> = vectors
        .iter()
        .enumerate()
        .map(|(t, v)| Frame {
            id: t as u64,
            stamp_ns: 0,
            odometry_m: f64::NAN,
            class: label,
            vectors: v.clone(),
            joined_ns: 0,
        })
        .collect();
    let refs: Vec<&Frame> = frames.iter().collect();
    let dim = vectors[0][0].len();
    mvil_graph(&refs, label, dim).graph
}

/// The SVSL graph of one frame: the whole image's vector and the CENTER, RIGHT and LEFT
/// boxes' (in that order), star edges or none.
pub fn svsl_from_vectors(boxes: [&[f32]; 4], star: bool, label: Option<u32>) -> SceneGraph {
    SceneGraph {
        nodes: 4,
        dim: boxes[0].len(),
        features: boxes.iter().flat_map(|b| b.iter().copied()).collect(),
        edges: gcnloc_contract::graph::svsl_edges(star),
        label,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEC: u64 = 1_000_000_000;

    fn v(id: u64, attr: Attribute, class: u32, odo: f64) -> RankVector {
        RankVector {
            frame_id: id,
            stamp_ns: 100 + id,
            odometry_m: odo,
            class: Some(class),
            attribute: attr,
            // Values tell frame and attribute apart: id + attribute / 10.
            values: vec![id as f32 + attr as u32 as f32 / 10.0, 1.0],
        }
    }

    fn both(a: &mut Assembler, id: u64, class: u32, odo: f64) -> Vec<Assembled> {
        let mut out = a.push(v(id, Attribute::Rgb, class, odo), id * 10);
        out.extend(a.push(v(id, Attribute::Canny, class, odo), id * 10 + 1));
        out
    }

    #[test]
    fn graphs_of_three_frames_two_attributes() {
        let mut a = Assembler::new(vec![Attribute::Rgb, Attribute::Canny], 3, 2.0, SEC);
        let mut out = Vec::new();
        for id in 0..5 {
            out.extend(both(&mut a, id, 7, f64::NAN));
        }
        // Starts 0, 1, 2 complete (at frames 2, 3, 4).
        assert_eq!(out.len(), 3);
        let g = &out[0];
        assert_eq!((g.first_frame_id, g.last_frame_id, g.stamp_ns), (0, 2, 102));
        assert_eq!(g.graph.nodes, 6);
        assert_eq!(g.graph.label, Some(7));
        // RGB nodes 0..3 (frames 0, 1, 2), then the Canny nodes 3..6.
        let firsts: Vec<f32> = g.graph.features.chunks(2).map(|c| c[0]).collect();
        assert_eq!(firsts, [0.0, 1.0, 2.0, 0.1, 1.1, 2.1]);
        assert_eq!(g.graph.edges, [(0, 1), (0, 3), (1, 2), (1, 4), (2, 5)]);
        g.graph.validate().unwrap();
        assert_eq!(a.counts.graphs, 3);
    }

    #[test]
    fn sequences_crossing_a_class_boundary_are_dropped() {
        let mut a = Assembler::new(vec![Attribute::Rgb], 3, 2.0, SEC);
        let mut out = Vec::new();
        for (id, class) in [0, 0, 0, 1, 1, 1].into_iter().enumerate() {
            out.extend(a.push(v(id as u64, Attribute::Rgb, class, f64::NAN), 0));
        }
        // Starts 0..=3 complete; starts 1 and 2 cross from class 0 into 1.
        assert_eq!(
            out.iter().map(|g| g.first_frame_id).collect::<Vec<_>>(),
            [0, 3]
        );
        assert_eq!(a.counts.crossing, 2);
    }

    #[test]
    fn a_frame_with_a_missing_attribute_is_dropped_and_breaks_its_sequences() {
        let mut a = Assembler::new(vec![Attribute::Rgb, Attribute::Canny], 2, 2.0, SEC);
        let mut out = both(&mut a, 0, 0, f64::NAN);
        // Frame 1: RGB only. Frame 2 completes but waits for frame 1.
        out.extend(a.push(v(1, Attribute::Rgb, 0, f64::NAN), 10));
        out.extend(both(&mut a, 2, 0, f64::NAN));
        assert!(out.is_empty());
        // After the timeout frame 1 is dropped; 0 → 2 is not a sequence (a gap), 2 → 3 is.
        out.extend(a.expire(10 + 2 * SEC));
        assert!(out.is_empty());
        assert_eq!(a.counts.frames_dropped, 1);
        let late = a.push(v(1, Attribute::Canny, 0, f64::NAN), 10 + 2 * SEC);
        assert!(late.is_empty());
        assert_eq!(a.counts.vectors_refused, 1, "a vector of a dropped frame");
        let mut t = 3 * SEC;
        out.extend(a.push(v(3, Attribute::Rgb, 0, f64::NAN), t));
        t += 1;
        out.extend(a.push(v(3, Attribute::Canny, 0, f64::NAN), t));
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].first_frame_id, out[0].last_frame_id), (2, 3));
    }

    #[test]
    fn frames_are_spaced_by_odometry() {
        let mut a = Assembler::new(vec![Attribute::Rgb], 3, 2.0, SEC);
        // Odometry 0, 1, 2.5, 3.5, 5, 6: from 0 the chain is 0 → 2 (2.5) → 4 (5.0).
        let odo = [0.0, 1.0, 2.5, 3.5, 5.0, 6.0];
        let mut out = Vec::new();
        for (id, &o) in odo.iter().enumerate() {
            out.extend(a.push(v(id as u64, Attribute::Rgb, 0, o), 0));
        }
        let chains: Vec<(u64, u64)> = out
            .iter()
            .map(|g| (g.first_frame_id, g.last_frame_id))
            .collect();
        // 0 → 2 → 4; 1 → 3 (3.5 > 1 + 2) → 5 (6.0 > 5.5); 2 → 4 and 3 → 4: too short.
        assert_eq!(chains, [(0, 4), (1, 5)]);
        let firsts: Vec<f32> = out[0].graph.features.chunks(2).map(|c| c[0]).collect();
        assert_eq!(firsts, [0.0, 2.0, 4.0]);
    }

    /// Issue 39, point 3: a looping source's ids go on while its odometry starts again;
    /// every pass makes the graphs the first one made (the history held the previous pass's
    /// far odometry, and no frame after the wrap was ever far enough from it).
    #[test]
    fn every_pass_of_a_looping_source_makes_its_graphs() {
        let mut a = Assembler::new(vec![Attribute::Rgb], 3, 2.0, SEC);
        let odo = [0.0, 1.0, 2.5, 3.5, 5.0, 6.0];
        let mut per_pass = Vec::new();
        for pass in 0..3u64 {
            let mut chains = Vec::new();
            for (i, &o) in odo.iter().enumerate() {
                let id = pass * odo.len() as u64 + i as u64;
                let out = a.push(v(id, Attribute::Rgb, 0, o), 0);
                chains.extend(out.iter().map(|g| {
                    let base = pass * odo.len() as u64;
                    (g.first_frame_id - base, g.last_frame_id - base)
                }));
            }
            per_pass.push(chains);
        }
        assert_eq!(per_pass, vec![vec![(0, 4), (1, 5)]; 3]);
        assert_eq!(a.counts.passes, 2);
    }

    #[test]
    fn bad_vectors_are_refused_and_counted() {
        let mut a = Assembler::new(vec![Attribute::Rgb], 1, 2.0, SEC);
        assert_eq!(a.push(v(0, Attribute::Rgb, 0, f64::NAN), 0).len(), 1);
        // Not an attribute of this graph; a different length; a frame already released.
        a.push(v(1, Attribute::Segment, 0, f64::NAN), 0);
        let mut short = v(2, Attribute::Rgb, 0, f64::NAN);
        short.values.pop();
        a.push(short, 0);
        a.push(v(0, Attribute::Rgb, 0, f64::NAN), 0);
        assert_eq!(a.counts.vectors_refused, 3);
        assert_eq!(a.counts.graphs, 1);
    }

    #[test]
    fn svsl_graphs_one_per_frame() {
        let mut a = Assembler::svsl(true, SEC);
        let mut out = Vec::new();
        for slot in 0..4 {
            let mut x = v(5, Attribute::Rgb, 2, f64::NAN);
            x.values[1] = slot as f32;
            out.extend(a.push_slot(Some(slot), x, 0));
        }
        assert_eq!(out.len(), 1);
        let g = &out[0].graph;
        assert_eq!((g.nodes, g.label), (4, Some(2)));
        assert_eq!(g.edges, [(0, 1), (0, 2), (0, 3)]);
        let second: Vec<f32> = g.features.chunks(2).map(|c| c[1]).collect();
        assert_eq!(second, [0.0, 1.0, 2.0, 3.0], "slot order");
        let mut b = Assembler::svsl(false, SEC);
        for slot in 0..4 {
            out = b.push_slot(Some(slot), v(1, Attribute::Rgb, 0, f64::NAN), 0);
        }
        assert!(out[0].graph.edges.is_empty());
        assert!(b
            .push_slot(Some(4), v(2, Attribute::Rgb, 0, 0.0), 0)
            .is_empty());
        assert_eq!(b.counts.vectors_refused, 1);
    }

    #[test]
    fn offline_builder_equals_the_live_one() {
        let mut a = Assembler::new(vec![Attribute::Rgb, Attribute::Canny], 2, 2.0, SEC);
        both(&mut a, 0, 3, f64::NAN);
        let live = both(&mut a, 1, 3, f64::NAN).remove(0).graph;
        let vecs: Vec<Vec<Vec<f32>>> = (0..2)
            .map(|id| {
                [Attribute::Rgb, Attribute::Canny]
                    .iter()
                    .map(|&at| v(id, at, 3, f64::NAN).values)
                    .collect()
            })
            .collect();
        assert_eq!(mvil_from_vectors(&vecs, Some(3)), live);
    }
}
