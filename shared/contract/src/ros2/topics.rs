//! gcnloc's topics as ROS 2 topics: which of them have a standard message type, under which
//! names, and their messages as CDR — what `gcnloc record --format ros2` writes and
//! `gcnloc-ros` publishes.
//!
//! | gcnloc topic | ROS 2 topic | type |
//! | --- | --- | --- |
//! | `frame/rgb`, `frame/canny`, … (every image) | `/gcnloc/frame/rgb`, … | `sensor_msgs/msg/Image` (`rgb8`, `mono8`), frame id `camera` |
//! | `pose` | `/gcnloc/pose` | `geometry_msgs/msg/PoseWithCovarianceStamped`, frame id `map` |
//! | `pose` (a map with positions) | `/gcnloc/fix` | `sensor_msgs/msg/NavSatFix` |
//! | `pose` | `/diagnostics` | `diagnostic_msgs/msg/DiagnosticArray` (class, probability, unknown) |
//!
//! The rank vectors, image lists, scene graphs, localizations and stats have no standard
//! type: a ROS 2 recording leaves them out, and asking for one is refused naming it.

use super::msg::{self, msg_type, MsgType};
use crate::messages::{FrameHeader, PixelFormat};
use crate::pose::Pose;
use crate::topics::Topic;

/// The frame id of gcnloc's images: the camera's.
pub const CAMERA_FRAME: &str = "camera";
pub use gcnloc_truth::ros2::CAMERA_TOPIC;
pub const POSE_TOPIC: &str = "/gcnloc/pose";
pub const FIX_TOPIC: &str = "/gcnloc/fix";
pub const DIAGNOSTICS_TOPIC: &str = "/diagnostics";

/// Whether `t` carries images.
fn is_image(t: Topic) -> bool {
    t.name().starts_with("frame/")
}

/// The ROS 2 topics (name and type) a gcnloc topic becomes, `None` when it has no standard
/// type.
pub fn ros_topics(t: Topic) -> Option<Vec<(String, &'static MsgType)>> {
    let of = |name: &str| msg_type(name).expect("a type of msg::TYPES");
    if is_image(t) {
        return Some(vec![(format!("/gcnloc/{}", t.name()), of(msg::IMAGE))]);
    }
    (t == Topic::Pose).then(|| {
        vec![
            (POSE_TOPIC.into(), of(msg::POSE_WITH_COVARIANCE_STAMPED)),
            (FIX_TOPIC.into(), of(msg::NAV_SAT_FIX)),
            (DIAGNOSTICS_TOPIC.into(), of(msg::DIAGNOSTIC_ARRAY)),
        ]
    })
}

/// The gcnloc topics of `topics` that have a ROS 2 type, or an error naming those that have
/// none.
pub fn with_ros_types(topics: &[Topic]) -> Result<Vec<Topic>, String> {
    let none: Vec<String> = topics
        .iter()
        .filter(|t| ros_topics(**t).is_none())
        .map(|t| t.name())
        .collect();
    match none.is_empty() {
        true => Ok(topics.to_vec()),
        false => Err(format!(
            "{} {} no standard ROS 2 message type: a ROS 2 recording holds the images \
             (frame/*) and the pose (docs/ros2.md)",
            none.join(", "),
            if none.len() == 1 { "has" } else { "have" }
        )),
    }
}

/// One gcnloc message as CDR on each of [`ros_topics`] of its topic (`None` where it has
/// nothing to say: the fix of a map without positions); `extra` goes into the diagnostics.
pub fn ros_messages(
    t: Topic,
    h: &FrameHeader,
    payload: &[u8],
    extra: &[(&str, String)],
) -> Result<Vec<Option<Vec<u8>>>, String> {
    if is_image(t) {
        let encoding = match h.pixel_format().map_err(|e| e.to_string())? {
            PixelFormat::Rgb8 => "rgb8",
            PixelFormat::Gray8 | PixelFormat::ClassId8 => "mono8",
            other => return Err(format!("{other:?} pixels on an image topic")),
        };
        let size = (h.width, h.height);
        return Ok(vec![Some(msg::image(
            h.stamp_ns,
            CAMERA_FRAME,
            size,
            encoding,
            payload,
        ))]);
    }
    if t != Topic::Pose {
        return Err(format!("{} has no standard ROS 2 message type", t.name()));
    }
    let p = Pose::read(payload).map_err(|e| e.to_string())?;
    Ok(vec![
        Some(msg::pose_with_covariance(&p)),
        msg::nav_sat_fix(&p),
        Some(msg::diagnostics(&p, extra)),
    ])
}
