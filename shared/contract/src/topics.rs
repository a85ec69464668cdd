//! Every topic name of the pipeline, in one place, under a configurable namespace.
//!
//! A topic's iceoryx2 service name is `<namespace>/<topic>`, e.g. `gcnloc/frame/rgb`.
//! Two pipelines with different namespaces never see each other's samples: they share no
//! service name, and their shared-memory files carry different prefixes
//! (see `gcnloc_transport::transport::iceoryx_config`).

use std::fmt;

/// The namespace every topic name of one pipeline starts with (default `gcnloc`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Namespace(String);

/// A namespace that cannot be used in service and file names.
#[derive(Debug, thiserror::Error)]
#[error("invalid namespace {0:?}: use 1 to 32 characters of a-z, A-Z, 0-9, '_' or '-'")]
pub struct InvalidNamespace(pub String);

impl Namespace {
    pub const DEFAULT: &'static str = "gcnloc";

    pub fn new(name: &str) -> Result<Self, InvalidNamespace> {
        let ok = !name.is_empty()
            && name.len() <= 32
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if ok {
            Ok(Self(name.to_string()))
        } else {
            Err(InvalidNamespace(name.to_string()))
        }
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The full iceoryx2 service name of `topic` in this namespace.
    pub fn service_name(&self, topic: Topic) -> String {
        format!("{}/{}", self.0, topic.name())
    }
}

impl Default for Namespace {
    fn default() -> Self {
        Self(Self::DEFAULT.to_string())
    }
}

impl fmt::Display for Namespace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// The topics of the pipeline (docs/protocol.md). The payload of each is documented in
/// docs/protocol.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// RGB camera frames from the source.
    FrameRgb,
    /// Canny edge images (one grey channel) from the canny service.
    FrameCanny,
    /// Depth images from the depth service.
    FrameDepth,
    /// The left and right images of a stereo camera (RobotCar's wide pair), from the source
    /// with `--stereo`, for stereo depth.
    FrameStereoLeft,
    FrameStereoRight,
    /// Cityscapes-coloured segmentation images from the segment service.
    FrameSegment,
    /// The class ids behind `FrameSegment` (one byte per pixel), from the segment service.
    FrameSegmentIds,
    /// A teacher's node-feature vectors for one attribute (`rank/rgb`, `rank/canny`, ...).
    Rank(crate::messages::Attribute),
    /// The teacher's vectors of the SVSL boxes of the RGB image (1 CENTER, 2 RIGHT,
    /// 3 LEFT; `gcnloc-teacher --boxes`): `rank/rgb-center`, `rank/rgb-right`, `rank/rgb-left`.
    RankBox(u8),
    /// The teacher's nearest map images for one attribute (`images/rgb`, …; `gcnloc-teacher
    /// --images K`): the default student's node lists. The second field is which of the map's
    /// teachers ranked them (0 the first, `images/rgb`; 1 the second, `images/rgb@2`), for a
    /// student that reads several ([`LIVE_TEACHERS`] at most).
    Images(crate::messages::Attribute, u8),
    /// Scene graphs (`gcnloc-graph` → `gcnloc-gcn`; layout in [`crate::graph::GraphMessage`]).
    Graph,
    /// The student's answer per graph ([`crate::graph::Localization`]).
    Localization,
    /// The answer as a position: metres, heading, covariance, latitude/longitude
    /// ([`crate::pose::Pose`]), one per localization.
    Pose,
    /// Once-a-second statistics of every service, and their ready/finished signals.
    Stats,
    /// Topic used only by `gcnloc bench ipc`.
    Bench(u8),
}

/// The most teachers whose nearest map images a live pipeline carries (`images/<attribute>`,
/// `images/<attribute>@2`).
pub const LIVE_TEACHERS: usize = 2;

/// The topics a pipeline uses, in dataflow order; `stats` last.
pub const PIPELINE_TOPICS: &[Topic] = {
    use crate::messages::Attribute::{Canny, Depth, Rgb, Segment};
    &[
        Topic::FrameRgb,
        Topic::FrameStereoLeft,
        Topic::FrameStereoRight,
        Topic::FrameCanny,
        Topic::FrameSegment,
        Topic::FrameSegmentIds,
        Topic::FrameDepth,
        Topic::Rank(Rgb),
        Topic::Rank(Canny),
        Topic::Rank(Depth),
        Topic::Rank(Segment),
        Topic::RankBox(1),
        Topic::RankBox(2),
        Topic::RankBox(3),
        Topic::Images(Rgb, 0),
        Topic::Images(Canny, 0),
        Topic::Images(Depth, 0),
        Topic::Images(Segment, 0),
        Topic::Images(Rgb, 1),
        Topic::Images(Canny, 1),
        Topic::Images(Depth, 1),
        Topic::Images(Segment, 1),
        Topic::Graph,
        Topic::Localization,
        Topic::Pose,
        Topic::Stats,
    ]
};

/// The topics of frames and messages (every pipeline topic but `stats`).
pub const MESSAGE_TOPICS: &[Topic] = match PIPELINE_TOPICS.split_last() {
    Some((_, rest)) => rest,
    None => &[],
};

impl Topic {
    /// The topics a pipeline uses, in dataflow order ([`PIPELINE_TOPICS`]).
    pub fn pipeline_topics() -> Vec<Topic> {
        PIPELINE_TOPICS.to_vec()
    }

    /// A comma-separated list of pipeline topics (an option's value), naming an unknown one.
    pub fn parse_list(s: &str) -> Result<Vec<Topic>, String> {
        s.split(',')
            .map(|t| {
                Topic::parse(t.trim())
                    .ok_or_else(|| format!("{t:?} is not a topic (gcnloc protocol lists them)"))
            })
            .collect()
    }

    /// The pipeline topic called `name` (`frame/rgb`, `rank/canny`, …).
    pub fn parse(name: &str) -> Option<Topic> {
        Self::pipeline_topics()
            .into_iter()
            .find(|t| t.name() == name)
    }

    /// The nearest map images of `attribute` under the map's teacher `teacher` (0: the
    /// first).
    pub fn images(attribute: crate::messages::Attribute, teacher: usize) -> Topic {
        Topic::Images(attribute, teacher.min(u8::MAX as usize) as u8)
    }

    /// The topic that carries the images of `attribute` (`frame/<attribute>`).
    pub fn frame(attribute: crate::messages::Attribute) -> Topic {
        use crate::messages::Attribute;
        match attribute {
            Attribute::Rgb => Topic::FrameRgb,
            Attribute::Canny => Topic::FrameCanny,
            Attribute::Depth => Topic::FrameDepth,
            Attribute::Segment => Topic::FrameSegment,
        }
    }

    pub fn name(self) -> String {
        match self {
            Topic::FrameRgb => "frame/rgb".into(),
            Topic::FrameCanny => "frame/canny".into(),
            Topic::FrameDepth => "frame/depth".into(),
            Topic::FrameStereoLeft => "frame/stereo-left".into(),
            Topic::FrameStereoRight => "frame/stereo-right".into(),
            Topic::FrameSegment => "frame/segment".into(),
            Topic::FrameSegmentIds => "frame/segment-ids".into(),
            Topic::Rank(a) => format!("rank/{}", a.name()),
            Topic::RankBox(b) => format!(
                "rank/rgb-{}",
                match b {
                    1 => "center",
                    2 => "right",
                    3 => "left",
                    _ => "box",
                }
            ),
            Topic::Images(a, 0) => format!("images/{}", a.name()),
            Topic::Images(a, t) => format!("images/{}@{}", a.name(), t as usize + 1),
            Topic::Graph => "graph".into(),
            Topic::Localization => "localization".into(),
            Topic::Pose => "pose".into(),
            Topic::Stats => "stats".into(),
            Topic::Bench(hop) => format!("bench/hop{hop}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_carry_the_namespace() {
        let ns = Namespace::new("robot_7").unwrap();
        assert_eq!(ns.service_name(Topic::FrameRgb), "robot_7/frame/rgb");
        assert_eq!(ns.service_name(Topic::Stats), "robot_7/stats");
        assert_eq!(
            Namespace::default().service_name(Topic::FrameCanny),
            "gcnloc/frame/canny"
        );
    }

    #[test]
    fn bad_namespaces_are_refused() {
        for bad in ["", "a/b", "with space", &"x".repeat(33)] {
            assert!(Namespace::new(bad).is_err(), "{bad:?} accepted");
        }
    }
}
