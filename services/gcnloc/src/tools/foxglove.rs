//! A gcnloc message as JSON, both ways: what `gcnloc view` sends to Foxglove and `gcnloc
//! record` writes into MCAP for everything but images ([`message`], with the JSON schema of
//! each kind), and what `gcnloc replay` reads back ([`decode`]; also the JSON images of
//! recordings made before images were recorded in protobuf, [`super::raw_image`]).
//!
//! - images (`frame/*`): Foxglove's `foxglove.RawImage` (rgb8 or mono8, the pixels in
//!   base64), plus the gcnloc header as `gcnloc_header`;
//! - rank vectors and image lists (`rank/*`, `images/*`): `gcnloc.Vector`, the header and the
//!   values;
//! - `localization`: `gcnloc.Localization`, the header and the decoded answer;
//! - `graph`: `gcnloc.Graph`, the header and the payload in base64 (layout in
//!   docs/protocol.md).

use base64::Engine as _;
use gcnloc_shared::graph::Localization;
use gcnloc_shared::messages::{FrameHeader, PixelFormat};
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::Frame;
use serde_json::{json, Value};

/// The JSON schema of a message kind.
pub fn schema(kind: &str) -> Value {
    let header =
        json!({"type": "object", "description": "the gcnloc FrameHeader (docs/protocol.md)"});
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
        _ => json!({
            "title": kind, "type": "object",
            "properties": {"header": header, "payload": {"type": "string", "contentEncoding": "base64"}}
        }),
    }
}

/// The message kind (schema title) of a topic.
pub fn schema_of(topic: Topic) -> &'static str {
    match topic {
        Topic::Rank(_) | Topic::RankBox(_) | Topic::Images(_) => "gcnloc.Vector",
        Topic::Localization => "gcnloc.Localization",
        Topic::Graph => "gcnloc.Graph",
        _ => "foxglove.RawImage",
    }
}

fn header_json(h: &FrameHeader) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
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
                "timestamp": {"sec": h.stamp_ns / 1_000_000_000, "nsec": h.stamp_ns % 1_000_000_000},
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
        Topic::Rank(_) | Topic::RankBox(_) | Topic::Images(_) => v["values"]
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
