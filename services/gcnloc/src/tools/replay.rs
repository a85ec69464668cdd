//! `gcnloc replay`: the messages of an MCAP recording (`gcnloc record`) published back on
//! their topics with their headers, in the order they were recorded, so any service can run
//! against a recording: as fast as the readers take them (blocking), or at `--rate` times the
//! recorded pace. Frame ids are kept; each topic now has one publisher (id stride 1).
//! As a pipeline entry (`name = "replay"`) it is the pipeline's source: the run ends when the
//! recording is replayed. A ROS 2 bag's images are replayed as frame/rgb ([`super::replay_bag`]).

use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::ServiceState;
use gcnloc_contract::topics::Topic;
use gcnloc_recording as recording;
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{topics_option, ServiceArgs};
use gcnloc_transport::transport::{expected_frame_bytes, FrameOutput, IdReach};
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// The recording (`gcnloc record`), or a ROS 2 bag (its folder, `.mcap` or `.db3`),
    /// whose images are replayed as frame/rgb.
    pub file: PathBuf,
    /// A ROS 2 bag's image topic to replay (`sensor_msgs/msg/Image` or `CompressedImage`;
    /// default: its only one).
    #[arg(long)]
    pub image_topic: Option<String>,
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

/// `topics` (of `wanted`, when given) in dataflow order.
fn in_dataflow_order(topics: &[Topic], wanted: Option<&[Topic]>) -> Vec<Topic> {
    gcnloc_contract::topics::MESSAGE_TOPICS
        .iter()
        .copied()
        .filter(|t| topics.contains(t))
        .filter(|t| wanted.is_none_or(|w| w.contains(t)))
        .collect()
}

/// What the first pass over a recording found: its wanted messages decode, and where its
/// frames are.
struct Scanned {
    /// The pipeline topics it holds (all, not only the wanted ones).
    topics: Vec<Topic>,
    /// How many wanted messages.
    messages: usize,
    /// (index among the wanted messages, frame id) of each frame/rgb message.
    frames: Vec<(usize, u64)>,
    damage: Option<String>,
}

/// The first pass: every wanted message decoded (a recording too damaged to read is refused
/// before anything is published), nothing kept but where the frames are.
fn scan(file: &std::path::Path, wanted: Option<&[Topic]>) -> Result<Scanned, String> {
    let (mut topics, mut messages, mut frames) = (Vec::new(), 0, Vec::new());
    let mut read = recording::messages(file)?;
    for m in &mut read {
        let m = m?;
        let Some(topic) = recording::topic(&m) else {
            continue;
        };
        if !topics.contains(&topic) {
            topics.push(topic);
        }
        let replayed = gcnloc_contract::topics::MESSAGE_TOPICS.contains(&topic);
        if !replayed || wanted.is_some_and(|w| !w.contains(&topic)) {
            continue;
        }
        let (h, _) = recording::decode(topic, &m)?;
        if topic == Topic::FrameRgb {
            frames.push((messages, h.frame_id));
        }
        messages += 1;
    }
    Ok(Scanned {
        topics,
        messages,
        frames,
        damage: read.damage().map(str::to_string),
    })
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
    if super::replay_bag::is_ros2_bag(&a.file) {
        return super::replay_bag::run(a);
    }
    if a.image_topic.is_some() {
        return Err(Failure::bad_input(format!(
            "--image-topic: {} is a gcnloc recording, not a ROS 2 bag",
            a.file.display()
        )));
    }
    let bad = |e: &dyn std::fmt::Display| Failure::bad_input(format!("{}: {e}", a.file.display()));
    let wanted: Option<Vec<Topic>> = topics_option(a.topics.as_deref())?;
    let scanned = scan(&a.file, wanted.as_deref()).map_err(|e| bad(&e))?;
    if let Some(damage) = &scanned.damage {
        eprintln!(
            "gcnloc replay: {}: {damage}; replaying the {} messages recovered",
            a.file.display(),
            scanned.messages
        );
    }
    let topics = in_dataflow_order(&scanned.topics, wanted.as_deref());
    if a.service.ports {
        let why = format!("{} holds it", a.file.display());
        let policy = a.service.output_policy();
        let mut ports = dataflow::relay_in(&topics, true, &why, dataflow::OnRestart::AfterFrame);
        for p in &mut ports.ports {
            p.policy = policy;
        }
        ports.print();
        return Ok(());
    }
    // The wanted messages from index `first` on are published.
    let first = match a.after_frame {
        None => 0,
        Some(id) => {
            let at = scanned.frames.iter().rev().find(|f| f.1 == id);
            let (at, _) = at.ok_or_else(|| {
                bad(&format!(
                    "--after-frame {id}: no frame/rgb message of that id"
                ))
            })?;
            at + 1
        }
    };
    let frames = scanned.frames.iter().filter(|f| f.0 >= first).count() as u64;
    let mut rt = ServiceRuntime::start("replay", a.service.instance, &a.service.namespace)?;
    let mut outputs: HashMap<Topic, FrameOutput> = HashMap::new();
    for t in topics {
        let output = rt.frame_output(t, expected_frame_bytes(t), a.service.backpressure())?;
        outputs.insert(t, output);
    }
    eprintln!(
        "gcnloc replay: {} messages on {} topics from {}{}",
        scanned.messages - first,
        outputs.len(),
        a.file.display(),
        pace(a.rate)
    );
    rt.ready()?;
    // The second pass: each message published as it is read.
    let (start, mut first_log) = (Instant::now(), None);
    let (mut index, mut done) = (0usize, 0u64);
    // A message whose frame id its topic cannot have (a damaged recording) is skipped.
    let mut reach: HashMap<Topic, IdReach> = HashMap::new();
    for m in recording::messages(&a.file).map_err(|e| bad(&e))? {
        let m = m.map_err(|e| bad(&e))?;
        let Some((topic, output)) =
            recording::topic(&m).and_then(|t| outputs.get(&t).map(|o| (t, o)))
        else {
            continue;
        };
        index += 1;
        if index <= first {
            continue;
        }
        if !rt.keep_running() {
            break;
        }
        let (header, payload) = recording::decode(topic, &m).map_err(|e| bad(&e))?;
        if let Err(far) = reach.entry(topic).or_default().check(&header) {
            eprintln!(
                "gcnloc replay: {}: skipping a {} message: {far}",
                a.file.display(),
                topic.name()
            );
            rt.skipped();
            continue;
        }
        if let Some(r) = a.rate {
            let first_log = *first_log.get_or_insert(m.log_time);
            let due =
                Duration::from_secs_f64(m.log_time.saturating_sub(first_log) as f64 / 1e9 / r);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let started = Instant::now();
        let mut loan = output.loan_bytes_overwrite(header, payload.len())?;
        loan.pixels_mut().copy_from_slice(&payload);
        loan.send()?;
        rt.processed(started, header.frame_id);
        // The pipeline counts frames: the source's frames are the recording's frame/rgb.
        if topic == Topic::FrameRgb {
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

/// How a replay is paced, as its first line says it.
pub(super) fn pace(rate: Option<f64>) -> String {
    rate.map_or(" as fast as the readers take them".into(), |r| {
        format!(" at {r}× the recorded pace")
    })
}
