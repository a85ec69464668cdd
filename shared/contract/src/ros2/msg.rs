//! The standard ROS 2 messages gcnloc writes of its answers, beside the types and decoders of
//! the ground truth's `ros2::msg` (re-exported here, so one path names every message).
//!
//! Out: `Image` ([`image`]), `geometry_msgs/msg/PoseWithCovarianceStamped`
//! ([`pose_with_covariance`]), `NavSatFix` ([`nav_sat_fix`]) and
//! `diagnostic_msgs/msg/DiagnosticArray` ([`diagnostics`]) of a gcnloc [`Pose`].

pub use gcnloc_truth::ros2::msg::*;

use crate::pose::{Pose, UNKNOWN_VARIANCE};
use gcnloc_truth::ros2::cdr::CdrWriter;

/// The frame gcnloc's poses are in: the map's local east-north frame (x east, y north of the
/// map's origin, metres; REP 103).
pub const MAP_FRAME: &str = "map";

/// A `sensor_msgs/msg/Image` of `pixels` (rows of `width × channels` bytes, no padding) in
/// `encoding` (`rgb8`, `mono8`).
pub fn image(
    stamp_ns: u64,
    frame_id: &str,
    (width, height): (u32, u32),
    encoding: &str,
    pixels: &[u8],
) -> Vec<u8> {
    let step = pixels.len().checked_div(height as usize).unwrap_or(0) as u32;
    let mut w = CdrWriter::with_capacity(pixels.len() + 64);
    w.header(stamp_ns, frame_id)
        .u32(height)
        .u32(width)
        .string(encoding)
        .u8(0)
        .u32(step)
        .bytes(pixels);
    w.finish()
}

/// The 6×6 covariance of a ROS pose (x, y, z, rotation about x, y, z) from a gcnloc pose's
/// 3×3 (x, y, heading): z, roll and pitch are not estimated (0, as a planar localizer such
/// as AMCL leaves them).
fn covariance_6x6(c: &[f64; 9]) -> [f64; 36] {
    let mut out = [0.0; 36];
    // gcnloc's index (x 0, y 1, heading 2) → ROS's (x 0, y 1, yaw 5).
    let at = [0usize, 1, 5];
    for (i, &r) in at.iter().enumerate() {
        for (j, &col) in at.iter().enumerate() {
            out[r * 6 + col] = c[i * 3 + j];
        }
    }
    out
}

/// A `geometry_msgs/msg/PoseWithCovarianceStamped` of a gcnloc pose, in [`MAP_FRAME`] at the
/// capture stamp of its graph's last frame: x, y and the heading as a rotation about z. A map
/// without positions gives the distance along the route as x, and its covariance says that
/// y and the heading are unknown ([`UNKNOWN_VARIANCE`]).
pub fn pose_with_covariance(p: &Pose) -> Vec<u8> {
    let e = &p.estimate;
    let (s, c) = (e.heading_rad / 2.0).sin_cos();
    let mut w = CdrWriter::with_capacity(400);
    w.header(p.stamp_ns, MAP_FRAME)
        .f64(e.x_m)
        .f64(e.y_m)
        .f64(0.0)
        .f64(0.0)
        .f64(0.0)
        .f64(s)
        .f64(c);
    for v in covariance_6x6(&e.covariance) {
        w.f64(v);
    }
    w.finish()
}

/// A `sensor_msgs/msg/NavSatFix` of a gcnloc pose, when it is a position: status FIX
/// (service unknown), altitude unknown (0 with a huge variance), the covariance in east,
/// north, up metres, `COVARIANCE_TYPE_APPROXIMATED`.
pub fn nav_sat_fix(p: &Pose) -> Option<Vec<u8>> {
    let e = &p.estimate;
    if !e.positioned || !e.latitude.is_finite() || !e.longitude.is_finite() {
        return None;
    }
    let c = &e.covariance;
    let mut w = CdrWriter::new();
    w.header(p.stamp_ns, MAP_FRAME)
        .u8(0)
        .u16(0)
        .f64(e.latitude)
        .f64(e.longitude)
        .f64(0.0);
    for v in [c[0], c[1], 0.0, c[3], c[4], 0.0, 0.0, 0.0, UNKNOWN_VARIANCE] {
        w.f64(v);
    }
    w.u8(1);
    Some(w.finish())
}

/// The name of gcnloc's status in a `DiagnosticArray`.
pub const DIAGNOSTIC_NAME: &str = "gcnloc: localization";

/// A `diagnostic_msgs/msg/DiagnosticArray` of one status for a gcnloc pose: level OK for an
/// answer, WARN when the student abstains; the values `class`, `probability`, `unknown`,
/// `last_frame_id`, and what `extra` adds (the live node's lost frames).
pub fn diagnostics(p: &Pose, extra: &[(&str, String)]) -> Vec<u8> {
    let message = match p.unknown {
        true => format!("unknown (place {} at p {:.3})", p.class, p.probability),
        false => format!("place {} (p {:.3})", p.class, p.probability),
    };
    let mut values = vec![
        ("class", p.class.to_string()),
        ("probability", format!("{}", p.probability)),
        ("unknown", p.unknown.to_string()),
        ("last_frame_id", p.last_frame_id.to_string()),
    ];
    values.extend(extra.iter().map(|(k, v)| (*k, v.clone())));
    let mut w = CdrWriter::new();
    w.header(p.stamp_ns, "")
        .len(1)
        .u8(if p.unknown { 1 } else { 0 })
        .string(DIAGNOSTIC_NAME)
        .string(&message)
        .string("gcnloc")
        .len(values.len());
    for (k, v) in &values {
        w.string(k).string(v);
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_covariance_lands_on_x_y_and_yaw_of_the_6x6() {
        let c = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let m = covariance_6x6(&c);
        assert_eq!((m[0], m[1], m[5]), (1.0, 2.0, 3.0));
        assert_eq!((m[6], m[7], m[11]), (4.0, 5.0, 6.0));
        assert_eq!((m[30], m[31], m[35]), (7.0, 8.0, 9.0));
        assert_eq!(m.iter().filter(|&&v| v != 0.0).count(), 9);
    }
}
