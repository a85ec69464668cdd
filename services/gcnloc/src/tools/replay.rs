//! `gcnloc replay`: the messages of an MCAP recording (`gcnloc record`) published back on
//! their topics with their headers, in the order they were recorded, so any service can run
//! against a recording: as fast as the readers take them (blocking), or at `--rate` times the
//! recorded pace. Frame ids are kept; each topic now has one publisher (id stride 1).
//! As a pipeline entry (`name = "replay"`) it is the pipeline's source: the run ends when the
//! recording is replayed.

use super::foxglove::decode;
use gcnloc_shared::dataflow;
use gcnloc_shared::messages::{FrameHeader, ServiceState};
use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{topics_option, Failure, ServiceArgs};
use gcnloc_shared::topics::Topic;
use gcnloc_shared::transport::{expected_frame_bytes, FrameOutput};
use serde_json::Value;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// The recording (`gcnloc record`).
    pub file: PathBuf,
    /// Topics to replay, comma separated (default: every topic of the recording).
    #[arg(long)]
    pub topics: Option<String>,
    /// Replay at this many times the recorded pace (default: as fast as the readers take
    /// the messages).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Start after the recorded `frame/rgb` message of this frame id (and everything recorded
    /// before it): the launcher sets it when it restarts a replay, so that nothing the
    /// pipeline already saw is published twice.
    #[arg(long)]
    pub after_frame: Option<u64>,
}

/// The messages of a recording in the order they were written, and what was wrong with its
/// end if it was damaged: a file whose recorder was killed has no summary and an unfinished
/// last chunk, and every message of the chunks before it is read (the recorder finishes a
/// chunk at least once a second). A file that is not MCAP, or damaged before any message, is
/// an error.
pub fn readable_messages(bytes: &[u8]) -> Result<(Vec<mcap::Message<'_>>, Option<String>), String> {
    let unreadable = |e: mcap::McapError| match e {
        mcap::McapError::UnsupportedCompression(c) => format!(
            "its chunks are {c}-compressed, which this build does not read (gcnloc records \
             LZ4; zstd recordings of earlier versions are read with the gcnloc crate's \
             default `zstd` feature: cargo build --release -p gcnloc)"
        ),
        e => e.to_string(),
    };
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(bytes).map_err(unreadable)? {
        match m {
            Ok(m) => messages.push(m),
            Err(e) if !messages.is_empty() => {
                let damage = format!(
                    "it ends after {} complete messages in a damaged or unfinished record: {e} \
                     (a recorder that was killed)",
                    messages.len()
                );
                return Ok((messages, Some(damage)));
            }
            Err(e) => return Err(unreadable(e)),
        }
    }
    Ok((messages, None))
}

/// The pipeline topics of `messages` (of `wanted`, when given), in dataflow order.
fn recorded_topics(messages: &[mcap::Message<'_>], wanted: Option<&[Topic]>) -> Vec<Topic> {
    let mut names: Vec<&str> = messages.iter().map(|m| m.channel.topic.as_str()).collect();
    names.sort();
    names.dedup();
    gcnloc_shared::topics::MESSAGE_TOPICS
        .iter()
        .copied()
        .filter(|t| names.contains(&t.name().as_str()))
        .filter(|t| wanted.is_none_or(|w| w.contains(t)))
        .collect()
}

pub fn run(a: &ReplayArgs) -> Result<(), Failure> {
    a.service.check()?;
    if let Some(r) = a.rate {
        if !(r.is_finite() && r > 0.0) {
            return Err(Failure::bad_input(format!(
                "--rate must be a positive number, not {r}"
            )));
        }
    }
    let bad = |e: &dyn std::fmt::Display| Failure::bad_input(format!("{}: {e}", a.file.display()));
    let bytes = std::fs::read(&a.file).map_err(|e| bad(&e))?;
    let wanted: Option<Vec<Topic>> = topics_option(a.topics.as_deref())?;
    let (recorded, damage) = readable_messages(&bytes).map_err(|e| bad(&e))?;
    if let Some(damage) = &damage {
        eprintln!(
            "gcnloc replay: {}: {damage}; replaying the {} messages recovered",
            a.file.display(),
            recorded.len()
        );
    }
    if a.service.ports {
        let topics = recorded_topics(&recorded, wanted.as_deref());
        let why = format!("{} holds it", a.file.display());
        let policy = a.service.output_policy();
        let mut ports = dataflow::relay_in(&topics, true, &why);
        for p in &mut ports.ports {
            p.policy = policy;
        }
        ports.print();
        return Ok(());
    }
    // Every message first (a recording too damaged to read is refused before anything is
    // published), in the order they were written.
    let mut messages: Vec<(Topic, u64, FrameHeader, Vec<u8>)> = Vec::new();
    for m in &recorded {
        let Some(topic) = Topic::parse(&m.channel.topic) else {
            continue;
        };
        if wanted.as_ref().is_some_and(|w| !w.contains(&topic)) {
            continue;
        }
        let v: Value = serde_json::from_slice(&m.data).map_err(|e| bad(&e))?;
        let (h, payload) =
            decode(topic, &v).map_err(|e| bad(&format!("a {} message: {e}", topic.name())))?;
        messages.push((topic, m.log_time, h, payload));
    }
    if let Some(id) = a.after_frame {
        let at = messages
            .iter()
            .rposition(|m| m.0 == Topic::FrameRgb && m.2.frame_id == id)
            .ok_or_else(|| {
                bad(&format!(
                    "--after-frame {id}: no frame/rgb message of that id"
                ))
            })?;
        messages.drain(..=at);
    }
    let frames = messages.iter().filter(|m| m.0 == Topic::FrameRgb).count() as u64;
    let mut rt = ServiceRuntime::start("replay", a.service.instance, &a.service.namespace)?;
    let mut outputs: HashMap<Topic, FrameOutput> = HashMap::new();
    let mut topics: Vec<Topic> = messages.iter().map(|m| m.0).collect();
    topics.sort_by_key(|t| t.name());
    topics.dedup();
    for t in topics {
        let output = rt.frame_output(t, expected_frame_bytes(t), a.service.backpressure())?;
        outputs.insert(t, output);
    }
    eprintln!(
        "gcnloc replay: {} messages on {} topics from {}{}",
        messages.len(),
        outputs.len(),
        a.file.display(),
        a.rate
            .map_or(" as fast as the readers take them".into(), |r| format!(
                " at {r}× the recorded pace"
            ))
    );
    rt.ready()?;
    let (start, first_log) = (Instant::now(), messages.first().map_or(0, |m| m.1));
    let mut done = 0u64;
    for (topic, log_time, header, payload) in &messages {
        if !rt.keep_running() {
            break;
        }
        if let Some(r) = a.rate {
            let due = Duration::from_secs_f64(log_time.saturating_sub(first_log) as f64 / 1e9 / r);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let started = Instant::now();
        let output = &outputs[topic];
        let mut loan = output.loan_bytes_overwrite(*header, payload.len())?;
        loan.pixels_mut().copy_from_slice(payload);
        loan.send()?;
        rt.processed(started, header.frame_id);
        // The pipeline counts frames: the source's frames are the recording's frame/rgb.
        if *topic == Topic::FrameRgb {
            rt.published(header.frame_id);
            done += 1;
            rt.set_progress(done, frames);
        }
        rt.tick(&[])?;
    }
    let state = match rt.keep_running() {
        true => ServiceState::Finished,
        false => ServiceState::Stopping,
    };
    rt.finish(state, &[])?;
    Ok(())
}
