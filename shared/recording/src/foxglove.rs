//! A gcnloc message as JSON, both ways: what `gcnloc view` sends to Foxglove and `gcnloc
//! record` writes into MCAP for everything but images ([`message`], with the JSON schema of
//! each kind), and what `gcnloc replay` reads back ([`decode`]; also the JSON images of
//! recordings made before images were recorded in protobuf, [`crate::raw_image`]).
//!
//! - images (`frame/*`): Foxglove's `foxglove.RawImage` (rgb8 or mono8, the pixels in
//!   base64), plus the gcnloc header as `gcnloc_header`;
//! - rank vectors and image lists (`rank/*`, `images/*`): `gcnloc.Vector`, the header and the
//!   values;
//! - `localization`: `gcnloc.Localization`, the header and the decoded answer;
//! - `pose`: Foxglove's `foxglove.PoseInFrame` (position and heading as a quaternion about
//!   z, in the frame `map`: the map's local east-north frame) with the header and the whole
//!   pose as `gcnloc_header` and `gcnloc_pose`, and on a second channel, `pose/fix`,
//!   Foxglove's `foxglove.LocationFix` (latitude, longitude and the covariance in east-north-up
//!   metres; none when the map has no positions) for the Map panel;
//! - `graph`: `gcnloc.Graph`, the header and the payload in base64 (layout in
//!   docs/protocol.md).

use base64::Engine as _;
use gcnloc_contract::graph::Localization;
use gcnloc_contract::messages::{FrameHeader, PixelFormat};
use gcnloc_contract::pose::{Pose, PoseEstimate};
use gcnloc_contract::topics::Topic;
use gcnloc_transport::transport::Frame;
use serde_json::{json, Value};

/// The JSON schema of a message kind.
pub fn schema(kind: &str) -> Value {
    let header =
        json!({"type": "object", "description": "the gcnloc FrameHeader (docs/protocol.md)"});
    let time = json!({"type": "object", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    match kind {
        "foxglove.RawImage" => json!({
            "title": "foxglove.RawImage",
            "type": "object",
            "properties": {
                "timestamp": {"type": "object", "properties": {
                    "sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                "frame_id": {"type": "string"},
                "width": {"type": "integer"},
                "height": {"type": "integer"},
                "encoding": {"type": "string"},
                "step": {"type": "integer"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "gcnloc_header": header,
            }
        }),
        "gcnloc.Vector" => json!({
            "title": "gcnloc.Vector", "type": "object",
            "properties": {"header": header, "values": {"type": "array", "items": {"type": "number"}}}
        }),
        "gcnloc.Localization" => json!({
            "title": "gcnloc.Localization", "type": "object",
            "properties": {"header": header, "last_frame_id": {"type": "integer"},
                "class": {"type": "integer"}, "probability": {"type": "number"},
                "top5": {"type": "array"}, "unknown": {"type": "boolean"},
                "stamps_ns": {"type": "array", "items": {"type": "integer"}}}
        }),
        "foxglove.PoseInFrame" => {
            let xyz = json!({"type": "object", "properties": {
                "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
            json!({
                "title": "foxglove.PoseInFrame", "type": "object",
                "properties": {
                    "timestamp": time,
                    "frame_id": {"type": "string"},
                    "pose": {"type": "object", "properties": {
                        "position": xyz,
                        "orientation": {"type": "object", "properties": {
                            "x": {"type": "number"}, "y": {"type": "number"},
                            "z": {"type": "number"}, "w": {"type": "number"}}}}},
                    "gcnloc_header": header,
                    "gcnloc_pose": {"type": "object", "description":
                        "the gcnloc pose (docs/protocol.md): class, probability, unknown, positioned, heading_rad, covariance (x, y, heading; row-major), latitude, longitude, route_m, capture_ns"},
                }
            })
        }
        "foxglove.LocationFix" => json!({
            "title": "foxglove.LocationFix", "type": "object",
            "properties": {
                "timestamp": time,
                "frame_id": {"type": "string"},
                "latitude": {"type": "number"},
                "longitude": {"type": "number"},
                "altitude": {"type": "number"},
                "position_covariance": {"type": "array", "items": {"type": "number"},
                    "minItems": 9, "maxItems": 9},
                "position_covariance_type": {"type": "integer"},
            }
        }),
        _ => json!({
            "title": kind, "type": "object",
            "properties": {"header": header, "payload": {"type": "string", "contentEncoding": "base64"}}
        }),
    }
}

/// The frame of a pose's x and y: the map's local east-north frame.
pub const MAP_FRAME: &str = "map";
/// The channel of a pose's latitude and longitude, beside `pose`.
pub const FIX_CHANNEL: &str = "pose/fix";

/// The channels a topic is shown and recorded on, with their message kinds: one per topic,
/// but `pose`, which also has [`FIX_CHANNEL`] for Foxglove's Map panel.
pub fn channels(topic: Topic) -> Vec<(String, &'static str)> {
    let mut out = vec![(topic.name(), schema_of(topic))];
    if topic == Topic::Pose {
        out.push((FIX_CHANNEL.to_string(), "foxglove.LocationFix"));
    }
    out
}

/// One message as JSON on each of [`channels`] of its topic: `None` where it has nothing to
/// say (the fix of a map without positions).
pub fn messages(topic: Topic, frame: &Frame) -> Result<Vec<Option<Value>>, String> {
    let first = message(topic, frame)?;
    if topic != Topic::Pose {
        return Ok(vec![Some(first)]);
    }
    let p = Pose::read(frame.pixels().map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    Ok(vec![Some(first), location_fix(frame.header(), &p.estimate)])
}

/// Foxglove's `LocationFix` of a pose, when it is a position: its covariance in east, north,
/// up (the up axis unknown: a huge variance).
fn location_fix(h: &FrameHeader, e: &PoseEstimate) -> Option<Value> {
    if !e.positioned || !e.latitude.is_finite() || !e.longitude.is_finite() {
        return None;
    }
    let c = &e.covariance;
    let up = gcnloc_contract::pose::UNKNOWN_VARIANCE;
    Some(json!({
        "timestamp": stamp(h.stamp_ns),
        "frame_id": MAP_FRAME,
        "latitude": e.latitude,
        "longitude": e.longitude,
        "altitude": 0.0,
        "position_covariance": [c[0], c[1], 0.0, c[3], c[4], 0.0, 0.0, 0.0, up],
        // Foxglove's (and ROS's NavSatFix's) COVARIANCE_TYPE_APPROXIMATED.
        "position_covariance_type": 1,
    }))
}

fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// A finite number, or JSON's null (NaN has no JSON).
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// The message kind (schema title) of a topic.
pub fn schema_of(topic: Topic) -> &'static str {
    match topic {
        Topic::Rank(_) | Topic::RankBox(_) | Topic::Images(..) => "gcnloc.Vector",
        Topic::Localization => "gcnloc.Localization",
        Topic::Pose => "foxglove.PoseInFrame",
        Topic::Graph => "gcnloc.Graph",
        _ => "foxglove.RawImage",
    }
}

fn header_json(h: &FrameHeader) -> Value {
    json!({
        "frame_id": h.frame_id, "stamp_ns": h.stamp_ns, "dataset_index": h.dataset_index,
        "latitude": num(h.latitude), "longitude": num(h.longitude), "odometry_m": num(h.odometry_m),
        "class_id": h.class_id, "width": h.width, "height": h.height,
        "pixel_format": h.pixel_format, "attribute": h.attribute, "id_stride": h.id_stride,
        "producer_id": h.producer_id, "feature": h.feature, "publisher_pid": h.publisher_pid,
        "flags": h.flags,
    })
}

/// The Foxglove encoding of an image's pixels (`rgb8`, `mono8`) and its bytes per pixel.
pub fn image_encoding(h: &FrameHeader) -> Result<(&'static str, u32), String> {
    match h.pixel_format().map_err(|e| e.to_string())? {
        PixelFormat::Rgb8 => Ok(("rgb8", 3)),
        PixelFormat::Gray8 | PixelFormat::ClassId8 => Ok(("mono8", 1)),
        other => Err(format!("{other:?} pixels on an image topic")),
    }
}

/// One message as JSON, or why it cannot be recorded.
pub fn message(topic: Topic, frame: &Frame) -> Result<Value, String> {
    let h = frame.header();
    let b64 = base64::engine::general_purpose::STANDARD;
    let px = frame.pixels().map_err(|e| e.to_string())?;
    Ok(match schema_of(topic) {
        "foxglove.RawImage" => {
            let (encoding, bpp) = image_encoding(h)?;
            json!({
                "timestamp": stamp(h.stamp_ns),
                "frame_id": topic.name(),
                "width": h.width, "height": h.height, "encoding": encoding,
                "step": h.width * bpp, "data": b64.encode(px),
                "gcnloc_header": header_json(h),
            })
        }
        "gcnloc.Vector" => {
            let values = frame.f32_values().map_err(|e| e.to_string())?;
            json!({"header": header_json(h), "values": values})
        }
        "gcnloc.Localization" => {
            let l = Localization::read(px).map_err(|e| e.to_string())?;
            json!({"header": header_json(h), "last_frame_id": l.last_frame_id, "class": l.class,
                "probability": l.probability, "top5": l.top5, "unknown": l.unknown,
                "stamps_ns": l.stamps_ns})
        }
        "foxglove.PoseInFrame" => {
            let p = Pose::read(px).map_err(|e| e.to_string())?;
            let e = &p.estimate;
            // The heading as a rotation about z (up): (0, 0, sin h/2, cos h/2).
            let (s, c) = (e.heading_rad / 2.0).sin_cos();
            json!({
                "timestamp": stamp(h.stamp_ns),
                "frame_id": MAP_FRAME,
                "pose": {"position": {"x": num(e.x_m), "y": num(e.y_m), "z": 0.0},
                    "orientation": {"x": 0.0, "y": 0.0, "z": num(s), "w": num(c)}},
                "gcnloc_header": header_json(h),
                "gcnloc_pose": {"last_frame_id": p.last_frame_id, "class": p.class,
                    "probability": p.probability, "unknown": p.unknown,
                    "positioned": e.positioned, "x_m": num(e.x_m), "y_m": num(e.y_m),
                    "heading_rad": num(e.heading_rad),
                    "covariance": e.covariance.map(num), "latitude": num(e.latitude),
                    "longitude": num(e.longitude), "route_m": num(e.route_m),
                    "capture_ns": p.stamp_ns},
            })
        }
        _ => json!({"header": header_json(h), "payload": b64.encode(px)}),
    })
}

/// One recorded message, decoded: its topic, header and payload bytes.
pub fn decode(topic: Topic, v: &Value) -> Result<(FrameHeader, Vec<u8>), String> {
    let b64 = base64::engine::general_purpose::STANDARD;
    let h = v
        .get("gcnloc_header")
        .or_else(|| v.get("header"))
        .ok_or("no gcnloc header")?;
    let u = |k: &str| {
        h[k].as_u64()
            .ok_or_else(|| format!("header field {k} missing"))
    };
    let f = |k: &str| h[k].as_f64().unwrap_or(f64::NAN);
    let header = FrameHeader {
        frame_id: u("frame_id")?,
        stamp_ns: u("stamp_ns")?,
        dataset_index: u("dataset_index")?,
        latitude: f("latitude"),
        longitude: f("longitude"),
        odometry_m: f("odometry_m"),
        class_id: u("class_id")? as u32,
        width: u("width")? as u32,
        height: u("height")? as u32,
        pixel_format: u("pixel_format")? as u32,
        attribute: u("attribute")? as u32,
        id_stride: 1,
        producer_id: u("producer_id")? as u32,
        feature: u("feature")? as u32,
        publisher_pid: 0,
        flags: u("flags")? as u32,
    };
    let payload = match topic {
        Topic::Rank(_) | Topic::RankBox(_) | Topic::Images(..) => v["values"]
            .as_array()
            .ok_or("no values")?
            .iter()
            .map(|x| {
                x.as_f64()
                    .map(|x| x as f32)
                    .ok_or("a value is not a number")
            })
            .collect::<Result<Vec<f32>, _>>()?
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect(),
        Topic::Localization => {
            let top5 = v["top5"]
                .as_array()
                .ok_or("no top5")?
                .iter()
                .map(|p| Some((p[0].as_u64()? as u32, p[1].as_f64()? as f32)))
                .collect::<Option<Vec<_>>>()
                .ok_or("top5 entries are (class, probability)")?;
            let stamps: Vec<u64> = v["stamps_ns"]
                .as_array()
                .ok_or("no stamps_ns")?
                .iter()
                .filter_map(|s| s.as_u64())
                .collect();
            let l = Localization {
                last_frame_id: v["last_frame_id"].as_u64().ok_or("no last_frame_id")?,
                class: v["class"].as_u64().ok_or("no class")? as u32,
                probability: v["probability"].as_f64().ok_or("no probability")? as f32,
                top5,
                stamps_ns: stamps
                    .try_into()
                    .map_err(|_| "stamps_ns is not five stamps")?,
                unknown: v["unknown"].as_bool().ok_or("no unknown flag")?,
            };
            let mut out = Vec::new();
            l.write(&mut out);
            out
        }
        Topic::Pose => {
            let p = &v["gcnloc_pose"];
            // null is NaN (what JSON cannot hold).
            let f = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
            let covariance: [f64; 9] = p["covariance"]
                .as_array()
                .ok_or("no covariance")?
                .iter()
                .map(|c| c.as_f64().unwrap_or(f64::NAN))
                .collect::<Vec<_>>()
                .try_into()
                .map_err(|_| "the covariance is not 9 values")?;
            let pose = Pose {
                last_frame_id: p["last_frame_id"].as_u64().ok_or("no last_frame_id")?,
                class: p["class"].as_u64().ok_or("no class")? as u32,
                probability: p["probability"].as_f64().ok_or("no probability")? as f32,
                unknown: p["unknown"].as_bool().ok_or("no unknown flag")?,
                estimate: PoseEstimate {
                    positioned: p["positioned"].as_bool().ok_or("no positioned flag")?,
                    x_m: f("x_m"),
                    y_m: f("y_m"),
                    heading_rad: f("heading_rad"),
                    covariance,
                    latitude: f("latitude"),
                    longitude: f("longitude"),
                    route_m: f("route_m"),
                },
                stamp_ns: p["capture_ns"].as_u64().ok_or("no capture_ns")?,
            };
            let mut out = Vec::new();
            pose.write(&mut out);
            out
        }
        _ => {
            let field = if v.get("data").is_some() {
                "data"
            } else {
                "payload"
            };
            b64.decode(v[field].as_str().ok_or("no data")?)
                .map_err(|e| e.to_string())?
        }
    };
    Ok((header, payload))
}
