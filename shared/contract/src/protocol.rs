//! The wire protocol as data: every topic's iceoryx2 service, the type names iceoryx2
//! compares, the header and payload layouts (field, type, offset, size), the limits, the event
//! ids and the file prefix — taken from the types and constants the services use, so a client
//! written from `gcnloc protocol --json` (or docs/protocol.md, which a test checks against it)
//! cannot drift from the code.

use crate::limits::{TopicLimits, FRAME_LIMITS, STATS_LIMITS};
use crate::messages::{Attribute, FrameHeader, StatsMessage};
use crate::topics::Topic;
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use std::mem::{offset_of, size_of};

/// One field of a layout.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Field {
    pub name: &'static str,
    /// Little-endian scalar (`u32`, `u64`, `f32`, `f64`) or `[u8; N]`.
    pub r#type: &'static str,
    pub offset: usize,
    pub size: usize,
}

/// A fixed layout: its fields in order, its size and alignment.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Layout {
    /// The name iceoryx2 compares when a port opens (the `ZeroCopySend` derive's, which
    /// messages.rs sets), or a description for a payload without a Rust type.
    pub type_name: String,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<Field>,
}

/// The limits of a publish-subscribe service (every process must open it with these).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PubSubLimits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    pub subscriber_max_buffer_size: usize,
    pub subscriber_max_borrowed_samples: usize,
    pub history_size: usize,
    pub enable_safe_overflow: bool,
}

impl From<TopicLimits> for PubSubLimits {
    fn from(l: TopicLimits) -> Self {
        Self {
            max_publishers: l.max_publishers,
            max_subscribers: l.max_subscribers,
            max_nodes: l.max_nodes,
            subscriber_max_buffer_size: l.subscriber_buffer,
            subscriber_max_borrowed_samples: l.subscriber_max_borrowed,
            history_size: l.history,
            enable_safe_overflow: l.safe_overflow,
        }
    }
}

/// The event service beside each frame topic (same name): wake-ups.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EventService {
    pub event_id_max_value: usize,
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
    /// (id, meaning).
    pub event_ids: Vec<(usize, &'static str)>,
}

/// One topic.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicInfo {
    /// The topic (`frame/rgb`); the iceoryx2 service is `<namespace>/<topic>`.
    pub topic: String,
    /// iceoryx2's payload type: `u8` as a slice (`[u8]`, sized per sample) or a fixed type.
    pub payload_type: String,
    pub payload_is_slice: bool,
    /// The user header type, when there is one.
    pub user_header_type: Option<String>,
    pub limits: PubSubLimits,
    pub event: Option<EventService>,
    /// What the payload holds.
    pub payload: &'static str,
}

/// The whole protocol.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Protocol {
    /// The iceoryx2 service name of a topic.
    pub service_name: &'static str,
    /// Every shared-memory file of a pipeline starts with this (`config.global.prefix`);
    /// a client with iceoryx2's default prefix opens services of its own and sees nothing.
    pub file_prefix: &'static str,
    pub default_namespace: &'static str,
    /// Nodes are named `<service>-<instance>` (the launcher: `launcher`, its readers
    /// `monitor-<n>`).
    pub node_names: &'static str,
    pub frame_header: Layout,
    pub stats_message: Layout,
    /// The `graph` payload's fixed prefix (then N × F f32 features and E × 2 u32 edges).
    pub graph_prefix: Layout,
    pub localization: Layout,
    pub pose: Layout,
    pub topics: Vec<TopicInfo>,
    /// Values of the header's enumerations.
    pub pixel_formats: Vec<(u32, &'static str)>,
    pub attributes: Vec<(u32, &'static str)>,
    pub features: Vec<(u32, &'static str)>,
    pub service_states: Vec<(u32, &'static str)>,
    /// Exit code of a service whose input or options are wrong (not restarted).
    pub exit_bad_input: i32,
}

macro_rules! fields {
    ($ty:ty; $($f:ident : $t:ty),* $(,)?) => {
        vec![$(Field {
            name: stringify!($f),
            r#type: stringify!($t),
            offset: offset_of!($ty, $f),
            size: size_of::<$t>(),
        }),*]
    };
}

/// The name iceoryx2 compares for `T` when a port opens.
fn wire_name<T: ZeroCopySend + ?Sized>() -> String {
    // SAFETY: only reads the name; the layouts it names are the ones this module describes.
    unsafe { <T as ZeroCopySend>::type_name() }.to_string()
}

fn layout<T: ZeroCopySend>(fields: Vec<Field>) -> Layout {
    Layout {
        type_name: wire_name::<T>(),
        size: size_of::<T>(),
        align: std::mem::align_of::<T>(),
        fields,
    }
}

/// A byte layout written by hand (a payload without a `repr(C)` type): consecutive fields.
fn packed(type_name: &str, fields: &[(&'static str, &'static str, usize)]) -> Layout {
    let mut offset = 0;
    let fields: Vec<Field> = fields
        .iter()
        .map(|&(name, t, size)| {
            let f = Field {
                name,
                r#type: t,
                offset,
                size,
            };
            offset += size;
            f
        })
        .collect();
    Layout {
        type_name: type_name.to_string(),
        size: offset,
        align: 1,
        fields,
    }
}

fn payload_of(topic: Topic) -> &'static str {
    match topic {
        Topic::Rank(_) | Topic::RankBox(_) => "F32 class vector of the teacher (feature 1-4)",
        Topic::Images(..) => "F32 nearest map images (feature 5)",
        Topic::Graph => "Bytes: graph_prefix, then the node features and edges",
        Topic::Localization => "Bytes: localization",
        Topic::Pose => "Bytes: pose",
        Topic::Stats => "stats_message",
        Topic::Bench(_) => "bench frames",
        _ => "pixels: width × height × bytes per pixel",
    }
}

pub fn protocol() -> Protocol {
    let frame_header = layout::<FrameHeader>(fields!(FrameHeader;
        frame_id: u64, stamp_ns: u64, dataset_index: u64, latitude: f64, longitude: f64,
        odometry_m: f64, class_id: u32, width: u32, height: u32, pixel_format: u32,
        attribute: u32, id_stride: u32, producer_id: u32, feature: u32, publisher_pid: u32,
        flags: u32,
    ));
    let stats_message = layout::<StatsMessage>(fields!(StatsMessage;
        service: [u8; 32], instance: u32, pid: u32, state: u32, reopened: u32, published: u64,
        processed: u64, dropped: u64, skipped: u64, queue_depth: u32, _pad: u32,
        window_p50_us: f32, window_p99_us: f32, total_p50_us: f32, total_p99_us: f32,
        window_rate_hz: f32, _pad2: u32, progress_done: u64, progress_total: u64,
        last_frame_id: u64, stamp_ns: u64,
    ));
    let graph_prefix = packed(
        "graph payload prefix",
        &[
            ("kind", "u32", 4),
            ("nodes", "u32", 4),
            ("values_per_node", "u32", 4),
            ("edges", "u32", 4),
            ("first_frame_id", "u64", 8),
            ("last_frame_id", "u64", 8),
            ("joined_ns", "u64", 8),
            ("published_ns", "u64", 8),
        ],
    );
    let mut loc = vec![
        ("last_frame_id", "u64", 8),
        ("class", "u32", 4),
        ("probability", "f32", 4),
        ("top_entries", "u32", 4),
    ];
    const TOP: [(&str, &str); 5] = [
        ("top0_class", "top0_probability"),
        ("top1_class", "top1_probability"),
        ("top2_class", "top2_probability"),
        ("top3_class", "top3_probability"),
        ("top4_class", "top4_probability"),
    ];
    for (c, p) in TOP {
        loc.extend([(c, "u32", 4), (p, "f32", 4)]);
    }
    for s in [
        "capture_ns",
        "joined_ns",
        "graph_published_ns",
        "graph_received_ns",
        "published_ns",
    ] {
        loc.push((s, "u64", 8));
    }
    loc.push(("flags", "u32", 4));
    let localization = packed("localization payload", &loc);
    let mut pose = vec![
        ("last_frame_id", "u64", 8),
        ("class", "u32", 4),
        ("probability", "f32", 4),
        ("flags", "u32", 4),
        ("_pad", "u32", 4),
        ("x_m", "f64", 8),
        ("y_m", "f64", 8),
        ("heading_rad", "f64", 8),
    ];
    // The 3×3 covariance over (x, y, heading), row after row.
    for name in [
        "cov_xx", "cov_xy", "cov_xh", "cov_yx", "cov_yy", "cov_yh", "cov_hx", "cov_hy", "cov_hh",
    ] {
        pose.push((name, "f64", 8));
    }
    pose.extend([
        ("latitude", "f64", 8),
        ("longitude", "f64", 8),
        ("route_m", "f64", 8),
        ("capture_ns", "u64", 8),
    ]);
    let pose = packed("pose payload", &pose);
    let frames = FRAME_LIMITS;
    let topics = Topic::pipeline_topics()
        .into_iter()
        .map(|t| {
            let stats = t == Topic::Stats;
            TopicInfo {
                topic: t.name(),
                payload_type: match stats {
                    true => wire_name::<StatsMessage>(),
                    false => wire_name::<u8>(),
                },
                payload_is_slice: !stats,
                user_header_type: (!stats).then(wire_name::<FrameHeader>),
                limits: if stats { STATS_LIMITS } else { frames }.into(),
                event: (!stats).then(|| EventService {
                    event_id_max_value: crate::limits::EVENT_SENT,
                    max_notifiers: frames.max_publishers,
                    max_listeners: frames.max_subscribers,
                    max_nodes: frames.max_nodes,
                    event_ids: vec![
                        (
                            crate::limits::EVENT_ANNOUNCE,
                            "a sample is being written (sent at loan; readers may spin for it)",
                        ),
                        (crate::limits::EVENT_SENT, "a sample was sent"),
                    ],
                }),
                payload: payload_of(t),
            }
        })
        .collect();
    use crate::messages::{PixelFormat, ServiceState, VectorKind};
    Protocol {
        service_name: "<namespace>/<topic>",
        file_prefix: "gcnloc_<namespace>_",
        default_namespace: crate::topics::Namespace::DEFAULT,
        node_names: "<service>-<instance>",
        frame_header,
        stats_message,
        graph_prefix,
        localization,
        pose,
        topics,
        pixel_formats: [
            PixelFormat::Rgb8,
            PixelFormat::Gray8,
            PixelFormat::ClassId8,
            PixelFormat::F32,
            PixelFormat::Bytes,
        ]
        .map(|p| (p as u32, p.name()))
        .to_vec(),
        attributes: Attribute::ALL.map(|a| (a as u32, a.name())).to_vec(),
        features: VectorKind::ALL.map(|k| (k as u32, k.name())).to_vec(),
        service_states: [
            ServiceState::Ready,
            ServiceState::Finished,
            ServiceState::Stopping,
            ServiceState::Waiting,
        ]
        .map(|s| (s as u32, s.name()))
        .to_vec(),
        exit_bad_input: crate::EXIT_BAD_INPUT,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{GraphMessage, Localization};

    /// Every listed field, in order, tiles the type: none is forgotten, none overlaps.
    #[test]
    fn the_layouts_cover_their_types() {
        let p = protocol();
        for l in [&p.frame_header, &p.stats_message] {
            let mut end = 0;
            for f in &l.fields {
                assert_eq!(f.offset, end, "{} {}", l.type_name, f.name);
                end = f.offset + f.size;
            }
            assert_eq!(end, l.size, "{}", l.type_name);
        }
        assert_eq!(p.frame_header.size, 88);
        assert_eq!(p.graph_prefix.size, GraphMessage::PREFIX);
        assert_eq!(p.localization.size, Localization::BYTES);
        assert_eq!(p.pose.size, crate::pose::Pose::BYTES);
        assert!(p.frame_header.type_name.ends_with("messages::FrameHeader"));
    }
}
