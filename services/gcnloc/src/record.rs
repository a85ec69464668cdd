//! `gcnloc record`: every message of a pipeline's topics into an MCAP file (the format of
//! ROS 2 bags and Foxglove), streamed to disk in zstd-compressed chunks, with the summary
//! and index written when it stops (SIGINT, SIGTERM or --seconds).
//!
//! Encodings, all JSON with a JSON schema, so any MCAP reader decodes them:
//! - images (`frame/*`): Foxglove's `foxglove.RawImage` (rgb8 or mono8, the pixels in base64),
//!   which Foxglove shows, plus the gcnloc header as `gcnloc_header`;
//! - rank vectors and image lists (`rank/*`, `images/*`): `gcnloc.Vector`, the header and the
//!   values;
//! - `localization`: `gcnloc.Localization`, the header and the decoded answer;
//! - `graph`: `gcnloc.Graph`, the header and the payload in base64 (layout in
//!   docs/protocol.md).
//!
//! Log time is the capture stamp (`stamp_ns`), publish time when the recorder received it.

use base64::Engine as _;
use gcnloc_shared::dataflow;
use gcnloc_shared::graph::Localization;
use gcnloc_shared::messages::{FrameHeader, PixelFormat};
use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{topics_option, Failure, ServiceArgs};
use gcnloc_shared::time::now_ns;
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::{Frame, FrameInput};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Topics to record, comma separated (default: every topic of a pipeline but `stats`).
    #[arg(long)]
    pub topics: Option<String>,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Never hold the pipeline back: writers skip the recorder while it is full, and the
    /// frames it missed are its own count (`dropped`), not the pipeline's loss. Without it a
    /// recording is complete, and a recorder that cannot keep up slows the pipeline down.
    #[arg(long)]
    pub lossy: bool,
}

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

/// One message as JSON, or why it cannot be recorded.
pub fn message(topic: Topic, frame: &Frame) -> Result<Value, String> {
    let h = frame.header();
    let b64 = base64::engine::general_purpose::STANDARD;
    let px = frame.pixels().map_err(|e| e.to_string())?;
    Ok(match schema_of(topic) {
        "foxglove.RawImage" => {
            let (encoding, bpp) = match h.pixel_format().map_err(|e| e.to_string())? {
                PixelFormat::Rgb8 => ("rgb8", 3),
                PixelFormat::Gray8 | PixelFormat::ClassId8 => ("mono8", 1),
                other => return Err(format!("{other:?} pixels on an image topic")),
            };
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

pub fn run(a: &RecordArgs) -> Result<(), Failure> {
    a.service.check()?;
    let topics: Vec<Topic> = topics_option(a.topics.as_deref())?
        .unwrap_or_else(|| gcnloc_shared::topics::MESSAGE_TOPICS.to_vec());
    let ports = dataflow::record(&topics, a.lossy);
    if a.service.ports {
        // The file is made only when the run starts; its folder must be there now.
        let folder = a.out.parent().filter(|p| !p.as_os_str().is_empty());
        if folder.is_some_and(|f| !f.is_dir()) {
            return Err(Failure::bad_input(format!(
                "--out {}: the folder {} does not exist",
                a.out.display(),
                folder.map_or(String::new(), |f| f.display().to_string())
            )));
        }
        ports.print();
        return Ok(());
    }
    let file = std::fs::File::create(&a.out)
        .map_err(|e| Failure::bad_input(format!("{}: {e}", a.out.display())))?;
    let failed = |e: &dyn std::fmt::Display| Failure::fatal(format!("{}: {e}", a.out.display()));
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(BufWriter::new(file))
        .map_err(|e| failed(&e))?;
    let mut rt = ServiceRuntime::start("record", a.service.instance, &a.service.namespace)?;
    let mut inputs: Vec<(Topic, FrameInput, u16)> = Vec::new();
    let mut schemas: BTreeMap<&'static str, u16> = BTreeMap::new();
    for port in &ports.ports {
        let t = port.topic;
        let kind = schema_of(t);
        let schema_id = match schemas.get(kind) {
            Some(&id) => id,
            None => {
                let data = serde_json::to_vec(&schema(kind)).expect("plain data");
                let id = writer
                    .add_schema(kind, "jsonschema", &data)
                    .map_err(|e| failed(&e))?;
                schemas.insert(kind, id);
                id
            }
        };
        let channel = writer
            .add_channel(schema_id, &t.name(), "json", &BTreeMap::new())
            .map_err(|e| failed(&e))?;
        inputs.push((t, rt.input(port)?, channel));
    }
    eprintln!(
        "gcnloc record: {} topics of namespace {} into {}",
        inputs.len(),
        a.service.namespace.as_str(),
        a.out.display()
    );
    rt.ready()?;
    let until = a
        .seconds
        .map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut sequence = 0u32;
    // After a stop request, what still waits on the topics is written too: passes over the
    // inputs go on until one finds them all empty.
    let mut draining = false;
    loop {
        draining |= !rt.keep_running() || until.is_some_and(|u| Instant::now() >= u);
        let wait = Duration::from_millis(if draining { 0 } else { 1 });
        let mut idle = true;
        for (topic, input, channel) in inputs.iter_mut() {
            let Some(frame) = input.next(wait)? else {
                continue;
            };
            idle = false;
            let started = Instant::now();
            let h = *frame.header();
            match message(*topic, &frame) {
                Ok(v) => {
                    let data = serde_json::to_vec(&v).expect("plain data");
                    let header = mcap::records::MessageHeader {
                        channel_id: *channel,
                        sequence,
                        log_time: h.stamp_ns,
                        publish_time: now_ns(),
                    };
                    writer
                        .write_to_known_channel(&header, &data)
                        .map_err(|e| failed(&e))?;
                    sequence = sequence.wrapping_add(1);
                    rt.processed(started, h.frame_id);
                    rt.published(h.frame_id);
                }
                Err(e) => {
                    let t = topic.name();
                    eprintln!("gcnloc record: skipping a {t} message {}: {e}", h.frame_id);
                    rt.skipped();
                }
            }
        }
        if draining && idle {
            break;
        }
        if idle {
            std::thread::sleep(Duration::from_millis(1));
        }
        let refs: Vec<&FrameInput> = inputs.iter().map(|(_, i, _)| i).collect();
        rt.tick(&refs)?;
    }
    writer.finish().map_err(|e| failed(&e))?;
    eprintln!(
        "gcnloc record: wrote {} messages to {}",
        sequence,
        a.out.display()
    );
    let refs: Vec<&FrameInput> = inputs.iter().map(|(_, i, _)| i).collect();
    rt.finish(gcnloc_shared::messages::ServiceState::Stopping, &refs)?;
    Ok(())
}
