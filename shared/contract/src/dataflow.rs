//! The dataflow of a process, declared once: every port it opens, with the topic, which way
//! it goes, what it carries, how the launcher counts it and how it treats slow readers.
//!
//! The same [`Ports`] value is what a service opens its ports from and what it prints with
//! `--ports` (JSON), which is all `gcnloc run` and `gcnloc pipeline check` know of it: the
//! launcher derives the wiring (who reads whom), the start order, the accounting and the
//! checks from these declarations, and an outside program writes the same fields in its
//! pipeline entry (docs/architecture.md, "Ports").
//!
//! ```
//! use gcnloc_contract::dataflow::{self, Policy};
//! use gcnloc_contract::topics::Topic;
//!
//! let canny = dataflow::canny();
//! assert_eq!(canny.input_topics(), [Topic::FrameRgb]);
//! assert_eq!(canny.output_topics(), [Topic::FrameCanny]);
//! // A viewer never holds a writer back.
//! let view = dataflow::view(&[Topic::FrameRgb]);
//! assert_eq!(view.ports[0].policy, Policy::Lossy);
//! ```

use crate::attributes::{AttributeSize, CannyParams, Percentiles};
use crate::graph::{GraphKind, GraphSpec, SVSL_BOX_IDS};
use crate::messages::Attribute;
use crate::topics::Topic;
use serde::{Deserialize, Serialize};

/// Which way a port goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    Input,
    Output,
}

/// What a topic carries (docs/protocol.md has the layouts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Carries {
    /// An image of a frame (`frame/*`).
    Frame,
    /// A teacher's vector of a frame (`rank/*`).
    Vector,
    /// The teacher's nearest map images of a frame (`images/*`).
    Images,
    /// A scene graph of a view sequence (`graph`).
    Graph,
    /// The student's answer for a view sequence (`localization`).
    Localization,
    /// That answer as a position (`pose`).
    Pose,
}

impl Carries {
    pub fn of(topic: Topic) -> Self {
        match topic {
            Topic::Rank(_) | Topic::RankBox(_) => Carries::Vector,
            Topic::Images(..) => Carries::Images,
            Topic::Graph => Carries::Graph,
            Topic::Localization => Carries::Localization,
            Topic::Pose => Carries::Pose,
            _ => Carries::Frame,
        }
    }
}

/// How the messages of a topic are counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Counting {
    /// One message per frame of the source, with the frame's id.
    PerFrame,
    /// One message per view sequence, known by the id of its newest frame.
    PerSequence,
}

impl Counting {
    pub fn of(topic: Topic) -> Self {
        match topic {
            Topic::Graph | Topic::Localization | Topic::Pose => Counting::PerSequence,
            _ => Counting::PerFrame,
        }
    }
}

/// A port's policy toward slow readers.
///
/// On an input: `block` — its writers wait while it is full, so it loses nothing (a stage
/// of the pipeline, a recorder); `lossy` — writers skip it while it is full, so it never
/// holds the pipeline back, and it counts what it missed itself (a viewer). On an output:
/// `block` — it waits for its blocking readers (an offline replay); `lossy` — it skips a
/// full reader, which counts the gap (a live camera, `--backpressure discard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Policy {
    #[default]
    Block,
    Lossy,
}

impl Policy {
    pub fn name(self) -> &'static str {
        match self {
            Policy::Block => "block",
            Policy::Lossy => "lossy",
        }
    }
}

/// One port of a process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Port {
    #[serde(with = "topic_name")]
    pub topic: Topic,
    pub direction: Direction,
    pub carries: Carries,
    pub counting: Counting,
    pub policy: Policy,
    /// An input it cannot run without, or an output it publishes on every frame (or
    /// sequence) it is given: a run where such an output carries nothing has lost it.
    /// Not required: an input it takes when there is one (a recorder's topics), an output
    /// it publishes when its input has it (a replay's topics).
    pub required: bool,
    /// Why the port is there when it depends on a file or an option (`the student of
    /// maps/summer.gcnloc reads it`), for the launcher's messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub because: Option<String>,
    /// On an output: the inputs it is made of (empty: all the process's inputs). What lets the
    /// launcher tell which entries feed the pipeline's result and which feed nothing it needs.
    #[serde(default, with = "topic_names", skip_serializing_if = "Vec::is_empty")]
    pub from: Vec<Topic>,
}

impl Port {
    fn new(topic: Topic, direction: Direction) -> Self {
        Self {
            topic,
            direction,
            carries: Carries::of(topic),
            counting: Counting::of(topic),
            policy: Policy::Block,
            required: true,
            because: None,
            from: Vec::new(),
        }
    }

    /// An input it cannot run without, blocking its writers while full.
    pub fn input(topic: Topic) -> Self {
        Self::new(topic, Direction::Input)
    }

    /// An output it publishes for every input.
    pub fn output(topic: Topic) -> Self {
        Self::new(topic, Direction::Output)
    }

    pub fn lossy(mut self) -> Self {
        self.policy = Policy::Lossy;
        self
    }

    pub fn with_policy(mut self, policy: Policy) -> Self {
        self.policy = policy;
        self
    }

    /// Taken or published when there is one (see [`Port::required`]).
    pub fn optional(mut self) -> Self {
        self.required = false;
        self
    }

    /// An output made of these inputs only.
    pub fn from(mut self, inputs: &[Topic]) -> Self {
        self.from = inputs.to_vec();
        self
    }

    pub fn because(mut self, why: impl Into<String>) -> Self {
        self.because = Some(why.into());
        self
    }

    /// The port's fields agree with its topic (an outside program's declaration).
    pub fn check(&self) -> Result<(), String> {
        let (carries, counting) = (Carries::of(self.topic), Counting::of(self.topic));
        if self.carries != carries || self.counting != counting {
            return Err(format!(
                "{} carries {carries:?} counted {counting:?}, not {:?} counted {:?} \
                 (`gcnloc protocol` lists the topics)",
                self.topic.name(),
                self.carries,
                self.counting
            ));
        }
        Ok(())
    }
}

/// An attribute image a filter makes, with the settings that change it (checked against the
/// teacher's map before anything starts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Makes {
    /// Canny's settings and the size it makes its images at.
    Canny(CannyParams, AttributeSize),
    /// The segmentation's working size, `WxH` (`None`: not told, it follows the map's, the
    /// default without one), and the size it makes its images at.
    Segment(Option<String>, AttributeSize),
    /// Monocular depth, its percentiles and the size it makes its images at (stereo depth is
    /// another method: not a map's).
    Depth(Percentiles, AttributeSize),
}

/// How a graph service makes view sequences of the frames (its `per_sequence` output): W
/// frames `spacing_m` apart by odometry (the next frame id without odometry), one class, as
/// `gcnloc_graph::Assembler` does. The launcher applies the same rule to the source's frames
/// to know which graphs, and so which localizations, a run should have.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SequenceRule {
    pub window: usize,
    pub spacing_m: f64,
}

/// What a restarted process is told of the frames the pipeline saw before it, so that
/// nothing is published twice or forgotten.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnRestart {
    /// Nothing: it takes what comes (a stage, a bridge in, which publishes the ids it is
    /// given).
    #[default]
    Nothing,
    /// The dataset source goes on after the newest frame with the next id (`--first-id`,
    /// `--resume-after`).
    Resume,
    /// A replay goes on after the newest frame the pipeline saw (`--after-frame ID`).
    AfterFrame,
    /// A bridge out is told how many frames the source had published (`--frames-before N`),
    /// so that the far host counts against all of them.
    FramesBefore,
}

/// What a process is to the launcher, as it declares it with its ports: the launcher keeps
/// no table of programs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Role {
    /// The pipeline's frames start here (a pipeline has one), and its end ends a finite run.
    #[serde(default)]
    pub source: bool,
    /// What a restarted process of it is told.
    #[serde(default)]
    pub on_restart: OnRestart,
    /// A reader that watches (a recorder, a viewer): it may watch a run it did not start,
    /// and a run goes on, degraded, without one that gave up.
    #[serde(default)]
    pub observer: bool,
}

impl Role {
    /// A source, told `on_restart` when it is started again.
    pub fn source(on_restart: OnRestart) -> Self {
        Self {
            source: true,
            on_restart,
            observer: false,
        }
    }

    /// A reader that watches.
    pub fn observer() -> Self {
        Self {
            observer: true,
            ..Self::default()
        }
    }

    /// A stage: not a source, not an observer, told nothing when restarted.
    pub fn is_stage(&self) -> bool {
        *self == Self::default()
    }
}

/// Every port of one process, and what the launcher checks against the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Ports {
    pub ports: Vec<Port>,
    /// What the process is to the launcher.
    #[serde(default, skip_serializing_if = "Role::is_stage")]
    pub role: Role,
    /// The file it writes (a recorder's), as it will open it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub writes: Option<std::path::PathBuf>,
    /// A graph service's rule for its sequences.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequences: Option<SequenceRule>,
    /// The attribute image it makes and how (a filter).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub makes: Option<Makes>,
    /// The map bundle it ranks against (a teacher)...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<std::path::PathBuf>,
    /// ...and how that map's attribute images were made: the filters' settings must be these
    /// (the launcher checks them without reading the bundle again).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_settings: Option<crate::attributes::AttributeSettings>,
}

impl Ports {
    pub fn new(ports: Vec<Port>) -> Self {
        Self {
            ports,
            ..Self::default()
        }
    }

    pub fn inputs(&self) -> impl Iterator<Item = &Port> {
        self.ports
            .iter()
            .filter(|p| p.direction == Direction::Input)
    }

    pub fn outputs(&self) -> impl Iterator<Item = &Port> {
        self.ports
            .iter()
            .filter(|p| p.direction == Direction::Output)
    }

    pub fn input_topics(&self) -> Vec<Topic> {
        self.inputs().map(|p| p.topic).collect()
    }

    pub fn output_topics(&self) -> Vec<Topic> {
        self.outputs().map(|p| p.topic).collect()
    }

    /// The input port of `topic`, if it declares one.
    pub fn input(&self, topic: Topic) -> Option<&Port> {
        self.inputs().find(|p| p.topic == topic)
    }

    /// As JSON, what `--ports` prints.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("plain data")
    }

    /// Reads what `--ports` printed.
    pub fn from_json(text: &str) -> Result<Self, String> {
        serde_json::from_str(text).map_err(|e| e.to_string())
    }

    /// Prints the declaration for the launcher (`--ports`); a closed stdout is no error of
    /// the process's.
    pub fn print(&self) {
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), "{}", self.to_json());
    }
}

/// The dataset source: camera frames (and a stereo pair with --stereo).
pub fn source(stereo: bool, policy: Policy) -> Ports {
    let mut ports = vec![Port::output(Topic::FrameRgb).with_policy(policy)];
    if stereo {
        for t in [Topic::FrameStereoLeft, Topic::FrameStereoRight] {
            ports.push(Port::output(t).with_policy(policy).because("--stereo"));
        }
    }
    Ports {
        role: Role::source(OnRestart::Resume),
        ..Ports::new(ports)
    }
}

/// `gcnloc-canny`: `frame/rgb` → `frame/canny`.
pub fn canny() -> Ports {
    Ports::new(vec![
        Port::input(Topic::FrameRgb),
        Port::output(Topic::FrameCanny),
    ])
}

/// `gcnloc-segment`: `frame/rgb` → `frame/segment` and its class ids.
pub fn segment() -> Ports {
    Ports::new(vec![
        Port::input(Topic::FrameRgb),
        Port::output(Topic::FrameSegment),
        Port::output(Topic::FrameSegmentIds),
    ])
}

/// `gcnloc-depth`: `frame/rgb` (or the stereo pair) → `frame/depth`.
pub fn depth(stereo: bool) -> Ports {
    let mut ports = match stereo {
        true => vec![
            Port::input(Topic::FrameStereoLeft).because("--stereo"),
            Port::input(Topic::FrameStereoRight).because("--stereo"),
        ],
        false => vec![Port::input(Topic::FrameRgb)],
    };
    ports.push(Port::output(Topic::FrameDepth));
    Ports::new(ports)
}

/// `gcnloc-teacher`: the attribute images of `attributes` → `rank/<attribute>`, with
/// `images/<attribute>` for the attributes `images` lists, and why (the nearest map images:
/// `--images`, or the map's student reads them) — under each of the map's first `teachers`
/// teachers (`images/<attribute>@2` the second's) — and the SVSL boxes' vectors when `boxes`.
/// `why` says where the attributes come from (the map, `--attributes`).
pub fn teacher(
    attributes: &[Attribute],
    images: Option<(&str, &[Attribute])>,
    teachers: usize,
    boxes: bool,
    why: &str,
) -> Ports {
    let mut ports = Vec::new();
    for &a in attributes {
        let image = [Topic::frame(a)];
        ports.push(Port::input(image[0]).because(why));
        ports.push(Port::output(Topic::Rank(a)).because(why).from(&image));
        if let Some((images, _)) = images.filter(|(_, listed)| listed.contains(&a)) {
            for t in 0..teachers.max(1) {
                ports.push(
                    Port::output(Topic::images(a, t))
                        .because(images)
                        .from(&image),
                );
            }
        }
        if boxes && a == Attribute::Rgb {
            for b in SVSL_BOX_IDS {
                ports.push(
                    Port::output(Topic::RankBox(b))
                        .because("--boxes")
                        .from(&image),
                );
            }
        }
    }
    Ports::new(ports)
}

/// The topics a scene graph of `spec` is made of, one per node slot of a frame: for a
/// student of the nearest images of `teachers` teachers, each attribute's under the first,
/// then under the next.
pub fn graph_inputs(spec: &GraphSpec, teachers: usize) -> Vec<Topic> {
    match spec.kind {
        GraphKind::Mvil if spec.reads_images() => (0..teachers.max(1))
            .flat_map(|t| spec.attributes.iter().map(move |&a| Topic::images(a, t)))
            .collect(),
        GraphKind::Mvil => spec.attributes.iter().map(|&a| Topic::Rank(a)).collect(),
        GraphKind::Svsl | GraphKind::SvslNoEdges => std::iter::once(Topic::Rank(Attribute::Rgb))
            .chain(SVSL_BOX_IDS.map(Topic::RankBox))
            .collect(),
    }
}

/// `gcnloc-graph`: the node topics of `spec` (under `teachers` teachers, see
/// [`graph_inputs`]) → `graph`. `why` says where the spec comes from (the student of a map,
/// the options).
pub fn graph(spec: &GraphSpec, teachers: usize, why: &str) -> Ports {
    let mut ports: Vec<Port> = graph_inputs(spec, teachers)
        .into_iter()
        .map(|t| Port::input(t).because(why))
        .collect();
    ports.push(Port::output(Topic::Graph));
    let window = match spec.kind {
        GraphKind::Mvil => spec.window.max(1),
        GraphKind::Svsl | GraphKind::SvslNoEdges => 1,
    };
    Ports {
        sequences: Some(SequenceRule {
            window,
            spacing_m: spec.spacing_m,
        }),
        ..Ports::new(ports)
    }
}

/// `gcnloc-gcn`: `graph` → `localization`, the pipeline's result.
pub fn gcn() -> Ports {
    Ports::new(vec![
        Port::input(Topic::Graph),
        Port::output(Topic::Localization),
        Port::output(Topic::Pose),
    ])
}

/// `gcnloc record`: every topic it is given that some process writes, blocking unless
/// `lossy` (a recording must be complete).
pub fn record(topics: &[Topic], lossy: bool) -> Ports {
    let policy = if lossy { Policy::Lossy } else { Policy::Block };
    Ports {
        role: Role::observer(),
        ..Ports::new(
            topics
                .iter()
                .map(|&t| Port::input(t).optional().with_policy(policy))
                .collect(),
        )
    }
}

/// `gcnloc-ros`: a ROS 2 camera topic as `frame/rgb` (with `--image-topic`, at `policy`:
/// a camera's, which skips a full reader), or `frame/rgb` to ROS 2 (with `--frames-out`),
/// and the `pose` to ROS 2, lossy: a ROS graph never holds the robot back.
pub fn ros(camera: bool, frames_out: bool, policy: Policy) -> Ports {
    let mut ports = Vec::new();
    if camera {
        let p = Port::output(Topic::FrameRgb).with_policy(policy);
        ports.push(p.because("--image-topic"));
    }
    if frames_out {
        ports.push(Port::input(Topic::FrameRgb).lossy().because("--frames-out"));
    }
    ports.push(Port::input(Topic::Pose).optional().lossy());
    Ports {
        // A ROS 2 camera is the pipeline's source; restarted, it takes what comes.
        role: Role {
            source: camera,
            ..Role::default()
        },
        ..Ports::new(ports)
    }
}

/// `gcnloc view`: every topic it is given, lossy: a viewer never holds the robot back.
pub fn view(topics: &[Topic]) -> Ports {
    Ports {
        role: Role::observer(),
        ..Ports::new(
            topics
                .iter()
                .map(|&t| Port::input(t).optional().lossy())
                .collect(),
        )
    }
}

/// What a recording or a far host brings (`gcnloc replay`, `gcnloc-bridge in`), the
/// pipeline's source: the topics it publishes, every one of them when `known` (a recording's
/// channels), else each when its far side sends it. `on_restart`: a replay goes on after the
/// newest frame the pipeline saw, a bridge in takes what comes.
pub fn relay_in(topics: &[Topic], known: bool, why: &str, on_restart: OnRestart) -> Ports {
    let ports = Ports::new(
        topics
            .iter()
            .map(|&t| {
                let p = Port::output(t).because(why);
                if known {
                    p
                } else {
                    p.optional()
                }
            })
            .collect(),
    );
    Ports {
        role: Role::source(on_restart),
        ..ports
    }
}

/// `gcnloc-bridge out`: the topics it forwards, lossless; restarted, it is told how many
/// frames the source had published, so that the far host counts against all of them.
pub fn bridge_out(topics: &[Topic]) -> Ports {
    Ports {
        role: Role {
            on_restart: OnRestart::FramesBefore,
            ..Role::default()
        },
        ..Ports::new(topics.iter().map(|&t| Port::input(t).optional()).collect())
    }
}

/// Who can produce `topic`, for a message about an input nobody produces.
pub fn producers_hint(topic: Topic) -> String {
    match topic {
        Topic::FrameRgb => "the source (or a replay, or a bridge in)".into(),
        Topic::FrameStereoLeft | Topic::FrameStereoRight => "the source with --stereo".into(),
        Topic::FrameCanny => "a canny entry".into(),
        Topic::FrameSegment | Topic::FrameSegmentIds => "a segment entry".into(),
        Topic::FrameDepth => "a depth entry".into(),
        Topic::Rank(a) => format!(
            "the teacher, with a map that has {} and {} images in the pipeline",
            a.name(),
            a.name()
        ),
        Topic::RankBox(_) => "the teacher with --boxes".into(),
        Topic::Images(a, 0) => format!(
            "the teacher with --images K (the default when the map's student reads images), \
             with a map that has {}",
            a.name()
        ),
        Topic::Images(a, t) => format!(
            "the teacher with a map of {} teachers or more whose student reads them, with {} \
             images in the pipeline",
            t as usize + 1,
            a.name()
        ),
        Topic::Graph => "a graph entry".into(),
        Topic::Localization | Topic::Pose => "a gcn entry".into(),
        Topic::Stats | Topic::Bench(_) => "no pipeline entry".into(),
    }
}

/// A list of topics as their names in JSON.
mod topic_names {
    use crate::topics::Topic;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(t: &[Topic], s: S) -> Result<S::Ok, S::Error> {
        t.iter().map(|t| t.name()).collect::<Vec<_>>().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Topic>, D::Error> {
        Vec::<String>::deserialize(d)?
            .into_iter()
            .map(|name| {
                Topic::parse(&name).ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        "{name:?} is not a topic (`gcnloc protocol` lists them)"
                    ))
                })
            })
            .collect()
    }
}

/// A topic as its name in JSON (`frame/rgb`).
mod topic_name {
    use crate::topics::Topic;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(t: &Topic, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&t.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Topic, D::Error> {
        let name = String::deserialize(d)?;
        Topic::parse(&name).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "{name:?} is not a topic (`gcnloc protocol` lists them)"
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_declaration_survives_its_json() {
        let t = teacher(
            &[Attribute::Rgb, Attribute::Canny],
            Some(("x", &[Attribute::Rgb, Attribute::Canny])),
            1,
            false,
            "the map",
        );
        let back = Ports::from_json(&t.to_json()).unwrap();
        assert_eq!(back, t);
        assert_eq!(
            back.ports[1].from,
            [Topic::FrameRgb],
            "rank/rgb of frame/rgb"
        );
        assert_eq!(
            back.output_topics(),
            [
                Topic::Rank(Attribute::Rgb),
                Topic::Images(Attribute::Rgb, 0),
                Topic::Rank(Attribute::Canny),
                Topic::Images(Attribute::Canny, 0)
            ]
        );
        let e = Ports::from_json(r#"{"ports":[{"topic":"rank/rbg","direction":"input","carries":"vector","counting":"per_frame","policy":"block","required":true}]}"#)
            .unwrap_err();
        assert!(e.contains("\"rank/rbg\" is not a topic"), "{e}");
    }

    #[test]
    fn a_default_students_graph_reads_the_nearest_images() {
        use crate::graph::NodeFeature;
        let spec = GraphSpec {
            feature: NodeFeature::NearestImages,
            ..GraphSpec::mvil(vec![Attribute::Rgb, Attribute::Canny])
        };
        assert!(spec.reads_images());
        assert_eq!(
            graph(&spec, 1, "x").input_topics(),
            [
                Topic::Images(Attribute::Rgb, 0),
                Topic::Images(Attribute::Canny, 0)
            ]
        );
        // A student of two teachers: every attribute under the first, then the second
        // (`images/rgb@2`), the slots of its frames.
        let two = graph(&spec, 2, "x").input_topics();
        assert_eq!(
            two.iter().map(|t| t.name()).collect::<Vec<_>>(),
            [
                "images/rgb",
                "images/canny",
                "images/rgb@2",
                "images/canny@2"
            ]
        );
        assert!(two.iter().all(|&t| Topic::parse(&t.name()) == Some(t)));
        let both = teacher(
            &[Attribute::Rgb],
            Some(("x", &[Attribute::Rgb])),
            2,
            false,
            "the map",
        );
        assert_eq!(
            both.output_topics(),
            [
                Topic::Rank(Attribute::Rgb),
                Topic::Images(Attribute::Rgb, 0),
                Topic::Images(Attribute::Rgb, 1)
            ]
        );
        let paper = GraphSpec::mvil(vec![Attribute::Rgb, Attribute::Segment]);
        assert_eq!(
            graph(&paper, 1, "x").input_topics(),
            [Topic::Rank(Attribute::Rgb), Topic::Rank(Attribute::Segment)]
        );
    }

    #[test]
    fn a_port_that_disagrees_with_its_topic_is_named() {
        let mut p = Port::input(Topic::Graph);
        assert!(p.check().is_ok());
        p.carries = Carries::Frame;
        let e = p.check().unwrap_err();
        assert!(e.contains("graph carries Graph"), "{e}");
    }
}
