//! `gcnloc record`: every message of a pipeline's topics into an MCAP file (the format of
//! ROS 2 bags and Foxglove), streamed to disk in zstd-compressed chunks, with the summary
//! and index written when it stops (SIGINT, SIGTERM or --seconds).
//!
//! Encodings, all JSON with a JSON schema, so any MCAP reader decodes them: [`super::foxglove`]
//! (Foxglove's `foxglove.RawImage` for images, which Foxglove shows).
//!
//! Log time is the capture stamp (`stamp_ns`), publish time when the recorder received it.

use super::foxglove::{message, schema, schema_of};
use gcnloc_shared::dataflow;

use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{topics_option, Failure, ServiceArgs};
use gcnloc_shared::time::now_ns;
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::FrameInput;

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
