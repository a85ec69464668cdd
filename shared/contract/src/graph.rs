//! Scene graphs (docs/method.md §5): the student's input. Nodes carry the teacher's vectors
//! (N × F values); edges are undirected, each stored once as `(a, b)` with `a < b`.
//!
//! - **MVIL** (multi-view, image level): W RGB nodes (nodes 0..W, in frame order) with time
//!   edges between consecutive frames; the K − 1 attribute nodes of frame t are nodes
//!   `W + t·(K−1) + a`, each joined to its RGB node.
//! - **SVSL** (single view, sub-image level): the whole image (node 0) and the CENTER, RIGHT
//!   and LEFT boxes (nodes 1–3), star edges from node 0; or no edges (the ablation).
//!
//! ```
//! use gcnloc_contract::graph::{mvil_edges, svsl_edges};
//! // W = 2 frames, K = 2 (RGB + Canny): RGB nodes 0, 1; Canny nodes 2, 3.
//! assert_eq!(mvil_edges(2, 2), [(0, 1), (0, 2), (1, 3)]);
//! assert_eq!(svsl_edges(true), [(0, 1), (0, 2), (0, 3)]);
//! ```

use crate::messages::{CAMERA_HEIGHT, CAMERA_WIDTH};
pub(crate) use gcnloc_truth::bytes::Reader;
use serde::{Deserialize, Serialize};

/// Which graphs a student is trained on and served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GraphKind {
    /// W frames × K attributes.
    Mvil,
    /// Whole image and three boxes, star edges.
    Svsl,
    /// The same four nodes, no edges (the paper's Fig. I ablation).
    SvslNoEdges,
}

impl GraphKind {
    pub const ALL: [GraphKind; 3] = [GraphKind::Mvil, GraphKind::Svsl, GraphKind::SvslNoEdges];

    pub fn name(self) -> &'static str {
        match self {
            GraphKind::Mvil => "mvil",
            GraphKind::Svsl => "svsl",
            GraphKind::SvslNoEdges => "svsl-noedges",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// [`GraphKind::parse`], with the names there are when `s` is none of them.
    pub fn from_name(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| format!("unknown graph kind {s:?} (mvil, svsl, svsl-noedges)"))
    }

    /// The wire code (graph messages carry it).
    pub fn code(self) -> u32 {
        match self {
            GraphKind::Mvil => 1,
            GraphKind::Svsl => 2,
            GraphKind::SvslNoEdges => 3,
        }
    }

    pub fn from_code(c: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == c)
    }
}

/// The teacher's node feature of a rank vector, and the graphs a student reads: which
/// vector each node carries (the paper's ablation). The same codes travel in a rank
/// message's header ([`crate::messages::FrameHeader::feature`]).
pub use crate::messages::VectorKind as NodeFeature;

/// How the map's own teacher vectors are made for training (docs/method.md §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SelfFeatures {
    /// The map image stays in the database it is ranked against (the authors' code).
    Kept,
    /// The map image itself is left out.
    Out,
    /// The image and its neighbours within the sequence window are left out.
    OutWindow,
    /// The default student's: each map sequence seen with itself left out, with a fresh
    /// random change, and with its whole class left out (`gcnloc train`).
    Versions,
}

impl SelfFeatures {
    pub const ALL: [SelfFeatures; 4] = [Self::Kept, Self::Out, Self::OutWindow, Self::Versions];

    pub fn name(self) -> &'static str {
        match self {
            Self::Kept => "kept",
            Self::Out => "out",
            Self::OutWindow => "out-window",
            Self::Versions => "versions",
        }
    }

    /// Parses a name of [`SelfFeatures::name`], or says which names there are.
    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown self-feature mode {s:?} (kept, out, out-window, versions)")
            })
    }
}

/// The graphs a student reads: what the graph service builds for it and what training and
/// evaluation build offline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphSpec {
    pub kind: GraphKind,
    /// The attribute of each node slot of a frame, RGB first (MVIL: K of them).
    pub attributes: Vec<crate::messages::Attribute>,
    /// W frames (MVIL); 1 for SVSL.
    pub window: usize,
    /// Metres between the frames of a sequence (datasets with odometry).
    pub spacing_m: f64,
    /// What each node carries: the teacher's class vector (rr, rank, dist), its raw
    /// descriptor, or its nearest map images (the default student).
    pub feature: NodeFeature,
    /// How the map's own teacher vectors were made for training.
    pub self_features: SelfFeatures,
}

impl GraphSpec {
    /// The paper's MVIL graphs of `attributes` over the default window: reciprocal ranks,
    /// the map images kept in their databases.
    pub fn mvil(attributes: Vec<crate::messages::Attribute>) -> Self {
        Self {
            kind: GraphKind::Mvil,
            attributes,
            window: gcnloc_truth::sequences::WINDOW,
            spacing_m: gcnloc_truth::sequences::SPACING_M,
            feature: NodeFeature::ReciprocalRank,
            self_features: SelfFeatures::Kept,
        }
    }

    /// Nodes per graph.
    pub fn nodes(&self) -> usize {
        match self.kind {
            GraphKind::Mvil => self.window * self.attributes.len(),
            GraphKind::Svsl | GraphKind::SvslNoEdges => SVSL_BOXES.len(),
        }
    }

    /// The edges of every graph of this spec.
    pub fn edges(&self) -> Vec<(u32, u32)> {
        match self.kind {
            GraphKind::Mvil => mvil_edges(self.window, self.attributes.len()),
            GraphKind::Svsl => svsl_edges(true),
            GraphKind::SvslNoEdges => svsl_edges(false),
        }
    }

    /// Whether the nodes are the teacher's nearest map images (`images/<attribute>`) rather
    /// than its class vectors (`rank/<attribute>`).
    pub fn reads_images(&self) -> bool {
        self.feature == NodeFeature::NearestImages
    }
}

/// The SVSL boxes on the paper's 1080 × 800 image ([`CAMERA_WIDTH`] × [`CAMERA_HEIGHT`]), `[x0, y0, x1, y1]`: whole, CENTER, RIGHT,
/// LEFT (docs/method.md §5). [`svsl_box`] scales them to another image size.
pub const SVSL_BOXES: [[u32; 4]; 4] = [
    [0, 0, 1080, 800],
    [270, 200, 810, 600],
    [780, 0, 1080, 800],
    [0, 0, 300, 800],
];

/// The boxes of [`SVSL_BOXES`] after the whole image: 1 CENTER, 2 RIGHT, 3 LEFT — the ids
/// of the teacher's box views and of their topics (`Topic::RankBox`, `rank/rgb-center` …).
pub const SVSL_BOX_IDS: [u8; 3] = [1, 2, 3];

/// Box `i` of [`SVSL_BOXES`] scaled to a `width × height` image: `(x, y, w, h)`, at least
/// one pixel each way, inside the image.
pub fn svsl_box(i: usize, width: u32, height: u32) -> (u32, u32, u32, u32) {
    let [x0, y0, x1, y1] = SVSL_BOXES[i];
    // Rounded to the nearest pixel.
    let (cw, ch) = (CAMERA_WIDTH as u64, CAMERA_HEIGHT as u64);
    let sx = |v: u32| ((v as u64 * width as u64 + cw / 2) / cw) as u32;
    let sy = |v: u32| ((v as u64 * height as u64 + ch / 2) / ch) as u32;
    let (x, y) = (sx(x0).min(width - 1), sy(y0).min(height - 1));
    let (w, h) = (
        (sx(x1).min(width) - x).max(1),
        (sy(y1).min(height) - y).max(1),
    );
    (x, y, w, h)
}

/// The edges of an MVIL graph of `window` frames and `k` attributes per frame (RGB first).
pub fn mvil_edges(window: usize, k: usize) -> Vec<(u32, u32)> {
    let mut e: Vec<(u32, u32)> = (1..window).map(|t| (t as u32 - 1, t as u32)).collect();
    for t in 0..window {
        for a in 0..k.saturating_sub(1) {
            e.push((t as u32, (window + t * (k - 1) + a) as u32));
        }
    }
    e.sort_unstable();
    e
}

/// The edges of an SVSL graph: a star from the whole-image node, or none.
pub fn svsl_edges(star: bool) -> Vec<(u32, u32)> {
    if star {
        vec![(0, 1), (0, 2), (0, 3)]
    } else {
        Vec::new()
    }
}

/// One graph: `nodes × dim` features (node after node) and its undirected edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGraph {
    pub nodes: usize,
    pub dim: usize,
    pub features: Vec<f32>,
    pub edges: Vec<(u32, u32)>,
    /// The ground-truth class, when known.
    pub label: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("{values} feature values are not {nodes} nodes × {dim}")]
    Shape {
        values: usize,
        nodes: usize,
        dim: usize,
    },
    #[error("edge ({0}, {1}) is not between two different nodes below {2}, smaller first")]
    Edge(u32, u32, usize),
    #[error("edge ({0}, {1}) is listed twice")]
    Duplicate(u32, u32),
    #[error("a node feature is not finite")]
    NotFinite,
    #[error("a {what} payload of {actual} bytes, expected {expected}")]
    Payload {
        what: &'static str,
        actual: usize,
        expected: usize,
    },
    #[error("unknown graph kind {0}")]
    Kind(u32),
    #[error("a graph of {nodes} nodes × {dim}, {edges} edges is too large")]
    TooLarge {
        nodes: usize,
        dim: usize,
        edges: usize,
    },
}

impl SceneGraph {
    /// Checks the parts agree (a graph from shared memory is data from outside).
    pub fn validate(&self) -> Result<(), GraphError> {
        if self.nodes == 0 || self.dim == 0 || self.features.len() != self.nodes * self.dim {
            return Err(GraphError::Shape {
                values: self.features.len(),
                nodes: self.nodes,
                dim: self.dim,
            });
        }
        let mut seen = std::collections::HashSet::new();
        for &(a, b) in &self.edges {
            if a >= b || b as usize >= self.nodes {
                return Err(GraphError::Edge(a, b, self.nodes));
            }
            if !seen.insert((a, b)) {
                return Err(GraphError::Duplicate(a, b));
            }
        }
        if self.features.iter().any(|v| !v.is_finite()) {
            return Err(GraphError::NotFinite);
        }
        Ok(())
    }

    /// The graph as bytes for the `graph` topic: features (f32) then edges (u32 pairs),
    /// little-endian; the counts travel in the message header.
    pub fn to_bytes(&self, out: &mut Vec<u8>) {
        out.clear();
        for v in &self.features {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for (a, b) in &self.edges {
            out.extend_from_slice(&a.to_le_bytes());
            out.extend_from_slice(&b.to_le_bytes());
        }
    }

    /// Bytes of a graph of these counts.
    pub fn byte_len(nodes: usize, dim: usize, edges: usize) -> usize {
        4 * nodes * dim + 8 * edges
    }

    /// Reads [`SceneGraph::to_bytes`] back and validates it.
    pub fn from_bytes(
        bytes: &[u8],
        nodes: usize,
        dim: usize,
        edges: usize,
        label: Option<u32>,
    ) -> Result<Self, GraphError> {
        if bytes.len() != Self::byte_len(nodes, dim, edges) {
            return Err(GraphError::Shape {
                values: bytes.len() / 4,
                nodes,
                dim,
            });
        }
        let word = |i: usize| [bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]];
        let features = (0..nodes * dim)
            .map(|i| f32::from_le_bytes(word(4 * i)))
            .collect();
        let base = 4 * nodes * dim;
        let edges = (0..edges)
            .map(|e| {
                (
                    u32::from_le_bytes(word(base + 8 * e)),
                    u32::from_le_bytes(word(base + 8 * e + 4)),
                )
            })
            .collect();
        let g = Self {
            nodes,
            dim,
            features,
            edges,
            label,
        };
        g.validate()?;
        Ok(g)
    }
}

/// The payload of a `graph` message: a fixed prefix, then the graph
/// ([`SceneGraph::to_bytes`]). The message header's `frame_id` numbers the graphs of a
/// publisher (0, 1, 2 …, so lost graphs are counted), `stamp_ns` is the capture stamp of the
/// last frame, `class_id` the graph's label, `producer_id` the map's id, `feature` the
/// node-feature kind.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphMessage {
    pub kind: GraphKind,
    pub first_frame_id: u64,
    pub last_frame_id: u64,
    /// When the graph service had the last frame's last vector (ns since the epoch).
    pub joined_ns: u64,
    /// When it published the graph.
    pub published_ns: u64,
    pub graph: SceneGraph,
}

impl GraphMessage {
    /// Bytes before the graph: kind, nodes, dim, edges (u32), four u64 stamps and ids.
    pub const PREFIX: usize = 16 + 32;

    pub fn byte_len(&self) -> usize {
        Self::PREFIX
            + SceneGraph::byte_len(self.graph.nodes, self.graph.dim, self.graph.edges.len())
    }

    pub fn write(&self, out: &mut Vec<u8>) {
        let mut body = Vec::new();
        self.graph.to_bytes(&mut body);
        out.clear();
        for v in [
            self.kind.code(),
            self.graph.nodes as u32,
            self.graph.dim as u32,
            self.graph.edges.len() as u32,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [
            self.first_frame_id,
            self.last_frame_id,
            self.joined_ns,
            self.published_ns,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&body);
    }

    /// Reads and validates a payload; `label` comes from the message header.
    pub fn read(bytes: &[u8], label: Option<u32>) -> Result<Self, GraphError> {
        if bytes.len() < Self::PREFIX {
            return Err(GraphError::Payload {
                what: "graph (at least its prefix)",
                actual: bytes.len(),
                expected: Self::PREFIX,
            });
        }
        let mut r = Reader(bytes);
        let code = r.u32();
        let kind = GraphKind::from_code(code).ok_or(GraphError::Kind(code))?;
        let (nodes, dim, edges) = (r.u32() as usize, r.u32() as usize, r.u32() as usize);
        let (first_frame_id, last_frame_id, joined_ns, published_ns) =
            (r.u64(), r.u64(), r.u64(), r.u64());
        // Sizes from outside: check before allocating.
        if nodes.saturating_mul(dim) > 1 << 24 || edges > 1 << 20 {
            return Err(GraphError::TooLarge { nodes, dim, edges });
        }
        let graph = SceneGraph::from_bytes(r.0, nodes, dim, edges, label)?;
        Ok(Self {
            kind,
            first_frame_id,
            last_frame_id,
            joined_ns,
            published_ns,
            graph,
        })
    }
}

/// The payload of a `localization` message: the student's answer for one graph and the
/// stamps of its way through the pipeline. The header's `frame_id` is the graph's number,
/// `stamp_ns` the capture stamp, `class_id` the truth when known, `producer_id` the model's id.
#[derive(Debug, Clone, PartialEq)]
pub struct Localization {
    pub last_frame_id: u64,
    pub class: u32,
    pub probability: f32,
    /// Up to five (class, probability), most probable first.
    pub top5: Vec<(u32, f32)>,
    /// Capture of the last frame, its vectors joined, graph published, graph received by
    /// the gcn service, result published (ns since the epoch).
    pub stamps_ns: [u64; 5],
    /// The student says "I don't know": its probability is below the threshold it chose on
    /// the map (the place may not be in the map). `class` is still its best guess.
    pub unknown: bool,
}

impl Localization {
    pub const BYTES: usize = 8 + 4 + 4 + 4 + 5 * 8 + 5 * 8 + 4;
    /// Bit 0 of the flags word (bytes 100..104): [`Self::unknown`].
    pub const UNKNOWN: u32 = 1;

    pub fn write(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&self.last_frame_id.to_le_bytes());
        out.extend_from_slice(&self.class.to_le_bytes());
        out.extend_from_slice(&self.probability.to_le_bytes());
        let n = self.top5.len().min(5);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        for i in 0..5 {
            let (c, p) = self.top5.get(i).copied().unwrap_or((u32::MAX, 0.0));
            out.extend_from_slice(&c.to_le_bytes());
            out.extend_from_slice(&p.to_le_bytes());
        }
        for s in self.stamps_ns {
            out.extend_from_slice(&s.to_le_bytes());
        }
        let flags = if self.unknown { Self::UNKNOWN } else { 0 };
        out.extend_from_slice(&flags.to_le_bytes());
    }

    pub fn read(bytes: &[u8]) -> Result<Self, GraphError> {
        if bytes.len() != Self::BYTES {
            return Err(GraphError::Payload {
                what: "localization",
                actual: bytes.len(),
                expected: Self::BYTES,
            });
        }
        let mut r = Reader(bytes);
        let last_frame_id = r.u64();
        let class = r.u32();
        let probability = r.f32();
        let n = (r.u32() as usize).min(5);
        let all: Vec<(u32, f32)> = (0..5).map(|_| (r.u32(), r.f32())).collect();
        let mut stamps_ns = [0u64; 5];
        for s in &mut stamps_ns {
            *s = r.u64();
        }
        let flags = r.u32();
        Ok(Self {
            last_frame_id,
            class,
            probability,
            top5: all[..n].to_vec(),
            stamps_ns,
            unknown: flags & Self::UNKNOWN != 0,
        })
    }

    /// Milliseconds from capture to each later stamp.
    pub fn latencies_ms(&self) -> [f64; 4] {
        let c = self.stamps_ns[0];
        let mut out = [0.0; 4];
        for (o, s) in out.iter_mut().zip(&self.stamps_ns[1..]) {
            *o = s.saturating_sub(c) as f64 / 1e6;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mvil_w3_k3_by_hand() {
        // RGB 0,1,2; frame 0's attributes 3,4; frame 1's 5,6; frame 2's 7,8.
        assert_eq!(
            mvil_edges(3, 3),
            [
                (0, 1),
                (0, 3),
                (0, 4),
                (1, 2),
                (1, 5),
                (1, 6),
                (2, 7),
                (2, 8)
            ]
        );
        assert_eq!(mvil_edges(10, 3).len(), 9 + 20);
        assert_eq!(mvil_edges(1, 1), []);
    }

    #[test]
    fn svsl_boxes_scale_to_the_image() {
        assert_eq!(svsl_box(0, 1080, 800), (0, 0, 1080, 800));
        assert_eq!(svsl_box(1, 1080, 800), (270, 200, 540, 400));
        assert_eq!(svsl_box(2, 1080, 800), (780, 0, 300, 800));
        assert_eq!(svsl_box(3, 1080, 800), (0, 0, 300, 800));
        // 64 × 32 (Nordland): 270·64/1080 = 16, 200·32/800 = 8, 810·64/1080 = 48, 600·32/800 = 24.
        assert_eq!(svsl_box(1, 64, 32), (16, 8, 32, 16));
        // 780·64/1080 = 46.2 → 46; 300·64/1080 = 17.8 → 18.
        assert_eq!(svsl_box(2, 64, 32), (46, 0, 18, 32));
        assert_eq!(svsl_box(3, 64, 32), (0, 0, 18, 32));
    }

    #[test]
    fn messages_round_trip() {
        let g = SceneGraph {
            nodes: 2,
            dim: 3,
            features: vec![1.0, 0.5, 0.25, 0.5, 1.0, 0.125],
            edges: vec![(0, 1)],
            label: Some(1),
        };
        let m = GraphMessage {
            kind: GraphKind::Mvil,
            first_frame_id: 4,
            last_frame_id: 13,
            joined_ns: 77,
            published_ns: 78,
            graph: g,
        };
        let mut b = Vec::new();
        m.write(&mut b);
        assert_eq!(b.len(), m.byte_len());
        assert_eq!(GraphMessage::read(&b, Some(1)).unwrap(), m);
        assert!(GraphMessage::read(&b[..20], None).is_err());
        b[0] = 9;
        assert_eq!(GraphMessage::read(&b, None), Err(GraphError::Kind(9)));
        let l = Localization {
            last_frame_id: 13,
            class: 2,
            probability: 0.75,
            top5: vec![(2, 0.75), (0, 0.25)],
            stamps_ns: [1_000_000, 2_000_000, 2_500_000, 3_000_000, 4_000_000],
            unknown: true,
        };
        l.write(&mut b);
        assert_eq!(b.len(), Localization::BYTES);
        assert_eq!(Localization::read(&b).unwrap(), l);
        assert_eq!(&b[100..104], &[1, 0, 0, 0], "the unknown flag's place");
        assert_eq!(l.latencies_ms(), [1.0, 1.5, 2.0, 3.0]);
        assert!(Localization::read(&b[1..]).is_err());
    }

    #[test]
    fn bytes_round_trip_and_bad_graphs_are_refused() {
        let g = SceneGraph {
            nodes: 3,
            dim: 2,
            features: vec![0.5, 1.0, 0.25, 0.0, 1.0, 0.125],
            edges: vec![(0, 1), (1, 2)],
            label: Some(4),
        };
        let mut b = Vec::new();
        g.to_bytes(&mut b);
        assert_eq!(b.len(), SceneGraph::byte_len(3, 2, 2));
        assert_eq!(SceneGraph::from_bytes(&b, 3, 2, 2, Some(4)).unwrap(), g);
        assert!(SceneGraph::from_bytes(&b, 3, 2, 1, None).is_err());
        let mut bad = g.clone();
        bad.edges = vec![(1, 0)];
        assert_eq!(bad.validate(), Err(GraphError::Edge(1, 0, 3)));
        bad.edges = vec![(0, 3)];
        assert!(bad.validate().is_err());
        bad.edges = vec![(0, 1), (0, 1)];
        assert_eq!(bad.validate(), Err(GraphError::Duplicate(0, 1)));
        bad.edges.clear();
        bad.features[2] = f32::NAN;
        assert_eq!(bad.validate(), Err(GraphError::NotFinite));
    }
}
