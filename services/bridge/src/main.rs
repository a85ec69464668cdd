//! gcnloc-bridge: a pipeline's topics from one host to another over Zenoh (the transport of
//! ROS 2's rmw_zenoh and dora-rs), headers intact.
//!
//! - `gcnloc-bridge out` reads the chosen topics of its namespace and puts every message on
//!   the Zenoh key `<key>/<topic>` (`gcnloc/frame/rgb`): the 88 header bytes of
//!   docs/protocol.md, then the payload, with its sequence number (u64 little-endian) as the
//!   Zenoh attachment. It forwards nothing until a `bridge in` subscribes (nothing is sent
//!   into the void while the far side starts), keeps at most `--window` messages the far side
//!   has not taken (so a slow far pipeline holds this one back instead of filling buffers),
//!   and when it is stopped it forwards what still waits, then asks the far side (a query on
//!   `<key>/bridge/end` carrying what it sent) and says what the answer says arrived.
//! - `gcnloc-bridge in` publishes what arrives on the same topics of its namespace, with the
//!   headers as they were: frame ids, stamps, classes, and the id stride of each instance of
//!   a scaled-out stage (one publisher per stage instance, so readers count gaps exactly). It
//!   acknowledges on `<key>/bridge/ack` the sequence number after the last message it took.
//!   In a pipeline it is the source: it ends, Finished, when the far side says it has sent
//!   everything, and reports as dropped the far source's frames that never arrived (so the
//!   launcher expects them and counts them lost).
//!
//! Both take Zenoh endpoints (`--listen tcp/0.0.0.0:7447` on one host, `--connect
//! tcp/HOST:7447` on the other; either side may listen) or a Zenoh configuration file. With
//! endpoints given, multicast scouting is off: the bridge talks to the hosts it is told.
//! docs/deployment.md shows two hosts; docs/protocol.md has the link's keys and bytes.

use clap::{Parser, Subcommand};
use gcnloc_shared::dataflow;
use gcnloc_shared::messages::{FrameHeader, ServiceState};
use gcnloc_shared::runtime::ServiceRuntime;
use gcnloc_shared::service::{exit_with, topics_option, Failure, ServiceArgs};
use gcnloc_shared::topics::{Topic, MESSAGE_TOPICS};
use gcnloc_shared::transport::{expected_frame_bytes, FrameInput, FrameOutput};
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "A pipeline's topics between hosts over Zenoh (docs/deployment.md)"
)]
struct Cli {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand, Debug)]
enum Mode {
    /// Forward topics of this host's namespace to a `bridge in` on another host.
    Out(OutArgs),
    /// Publish what a `bridge out` forwards on this host's namespace (a pipeline's source).
    In(InArgs),
}

/// Where the link goes: Zenoh endpoints, or a Zenoh configuration file.
#[derive(clap::Args, Debug)]
struct LinkArgs {
    /// A Zenoh endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// A Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// A Zenoh configuration file (JSON5); --connect and --listen add to it.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// The first part of every Zenoh key, the same on both sides: two links on one Zenoh
    /// network stay apart with two keys.
    #[arg(long, default_value = "gcnloc")]
    key: String,
}

#[derive(clap::Args, Debug)]
struct OutArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(flatten)]
    link: LinkArgs,
    /// Topics to forward, comma separated (default: every topic of a pipeline but `stats`).
    #[arg(long)]
    topics: Option<String>,
    /// Messages on the link the far side has not published yet, at most: the far pipeline's
    /// pace holds this one back, and little is in flight when it stops.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    window: u64,
    /// When stopping: how long the far side may take nothing before the bridge gives up on
    /// it, and how long to wait for its answer of what arrived, seconds.
    #[arg(long, default_value_t = 3.0)]
    end_timeout: f64,
    /// Frames the source had published before this process started (the launcher sets it
    /// when it restarts a bridge out): the far side counts against them all, so frames that
    /// went by while no bridge out was there are lost there, not forgotten.
    #[arg(long, default_value_t = 0)]
    frames_before: u64,
}

#[derive(clap::Args, Debug)]
struct InArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(flatten)]
    link: LinkArgs,
    /// Topics to publish, comma separated (default: every topic that arrives).
    #[arg(long)]
    topics: Option<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.mode {
        Mode::Out(a) => run_out(a),
        Mode::In(a) => run_in(a),
    };
    exit_with("gcnloc-bridge", result)
}

/// A Zenoh session on the link's endpoints; a configuration Zenoh refuses is bad input.
fn open_session(link: &LinkArgs) -> Result<zenoh::Session, Failure> {
    let bad = |what: &str, e: &dyn std::fmt::Display| Failure::bad_input(format!("{what}: {e}"));
    zenoh::key_expr::KeyExpr::try_from(format!("{}/x", link.key))
        .map_err(|e| bad(&format!("--key {:?}", link.key), &e))?;
    let mut config = match &link.zenoh_config {
        Some(path) => {
            zenoh::Config::from_file(path).map_err(|e| bad(&path.display().to_string(), &e))?
        }
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String, option: &str| {
        config
            .insert_json5(key, &value)
            .map_err(|e| bad(&format!("{option} {value}"), &e))
    };
    for (list, key, option) in [
        (&link.connect, "connect/endpoints", "--connect"),
        (&link.listen, "listen/endpoints", "--listen"),
    ] {
        if !list.is_empty() {
            set(key, json!(list).to_string(), option)?;
        }
    }
    if !link.connect.is_empty() || !link.listen.is_empty() {
        set("scouting/multicast/enabled", "false".into(), "scouting")?;
    }
    zenoh::open(config)
        .wait()
        .map_err(|e| bad("cannot open the Zenoh session (--connect/--listen)", &e))
}

fn zenoh_failure(what: &str) -> impl Fn(zenoh::Error) -> Failure + '_ {
    move |e| Failure::fatal(format!("zenoh {what}: {e}"))
}

/// The Zenoh key of a topic on the link.
fn topic_key(key: &str, topic: Topic) -> String {
    format!("{key}/{}", topic.name())
}

/// The key on which a `bridge out` says it has sent everything (a query: the answer is
/// what arrived).
fn end_key(key: &str) -> String {
    format!("{key}/bridge/end")
}

/// One message on the link: the header's wire bytes, then the payload.
fn encode(header: &FrameHeader, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(FrameHeader::WIRE_BYTES + payload.len());
    out.extend_from_slice(&header.to_wire());
    out.extend_from_slice(payload);
    out
}

fn decode(bytes: &[u8]) -> Result<(FrameHeader, &[u8]), String> {
    let header = FrameHeader::from_wire(bytes).ok_or_else(|| {
        format!(
            "{} bytes, shorter than a {}-byte header",
            bytes.len(),
            FrameHeader::WIRE_BYTES
        )
    })?;
    Ok((header, &bytes[FrameHeader::WIRE_BYTES..]))
}

/// What a `bridge out` sent on each topic, and what a `bridge in` received: the end of a run.
#[derive(Debug, Default, PartialEq)]
struct Tally {
    /// Messages per topic name.
    messages: BTreeMap<String, u64>,
    /// Frames of the far source: the newest `frame/rgb` id + 1 (when frame/rgb is bridged).
    frames: Option<u64>,
}

impl Tally {
    fn count(&mut self, topic: Topic, frame_id: u64) {
        *self.messages.entry(topic.name()).or_default() += 1;
        if topic == Topic::FrameRgb {
            self.frames = Some(self.frames.unwrap_or(0).max(frame_id + 1));
        }
    }

    fn to_json(&self) -> Value {
        json!({"messages": self.messages, "frames": self.frames})
    }

    fn from_json(v: &Value) -> Result<Self, String> {
        let messages = v["messages"]
            .as_object()
            .ok_or("no `messages` object")?
            .iter()
            .map(|(k, n)| Ok((k.clone(), n.as_u64().ok_or(format!("{k}: not a count"))?)))
            .collect::<Result<_, String>>()?;
        Ok(Self {
            messages,
            frames: v["frames"].as_u64(),
        })
    }

    /// Messages `self` (sent) has that `arrived` has not, per topic.
    fn missing_from(&self, arrived: &Tally) -> BTreeMap<String, u64> {
        self.messages
            .iter()
            .map(|(t, &n)| {
                (
                    t.clone(),
                    n.saturating_sub(*arrived.messages.get(t).unwrap_or(&0)),
                )
            })
            .filter(|(_, n)| *n > 0)
            .collect()
    }

    fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// One forwarded topic: read here, put on the link.
struct Forward {
    topic: Topic,
    input: FrameInput,
    publisher: zenoh::pubsub::Publisher<'static>,
}

/// The messages a `bridge in` has taken, as it acknowledges them on [`ack_key`]: the
/// sequence number after the last one it took.
#[derive(Default)]
struct Acks {
    next: AtomicU64,
}

/// Flow control of a `bridge out`: at most `size` messages on the link that the far side has
/// not taken, so the link holds no backlog, the far pipeline's pace holds this one back, and
/// a stop finds little in flight.
struct Window {
    size: u64,
    /// Sequence number of the next message (each message carries its own as attachment).
    sent: u64,
    /// Messages before this one went to a bridge in that went away: not waited for.
    base: u64,
    acks: Arc<Acks>,
    /// While stopping: how long a far side that takes nothing is waited for.
    give_up_after: Duration,
    publisher: String,
}

impl Window {
    fn in_flight(&self) -> u64 {
        let taken = self.acks.next.load(Ordering::Relaxed).max(self.base);
        self.sent.saturating_sub(taken)
    }

    /// Waits until one more message fits. False when the far side is gone: no subscriber
    /// matches any more, or (while stopping) it took nothing for `give_up_after`.
    fn wait_for_room(
        &mut self,
        rt: &mut ServiceRuntime,
        links: &[Forward],
        stopping: bool,
    ) -> Result<bool, Failure> {
        let mut progress = (self.in_flight(), Instant::now());
        let mut checked = Instant::now();
        while self.in_flight() >= self.size {
            idle_while_waiting(rt, links, Duration::from_micros(200))?;
            let now = self.in_flight();
            if now != progress.0 {
                progress = (now, Instant::now());
            }
            if checked.elapsed() > Duration::from_millis(100) {
                checked = Instant::now();
                if !far_side_listens(&links[0].publisher)? {
                    eprintln!(
                        "gcnloc-bridge out: the bridge in on {} went away; {} messages in \
                         flight may be lost",
                        self.publisher,
                        self.in_flight()
                    );
                    return Ok(false);
                }
            }
            if (stopping || !rt.keep_running()) && progress.1.elapsed() > self.give_up_after {
                eprintln!(
                    "gcnloc-bridge out: the far side took nothing for {:?}; stopping without it",
                    self.give_up_after
                );
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// The key on which a `bridge in` acknowledges the messages it has published (a count, u64
/// little-endian).
fn ack_key(key: &str) -> String {
    format!("{key}/bridge/ack")
}

fn run_out(a: &OutArgs) -> Result<(), Failure> {
    a.service.check()?;
    if !(a.end_timeout.is_finite() && a.end_timeout >= 0.0) {
        return Err(Failure::bad_input(format!(
            "--end-timeout must be a number of seconds, not {}",
            a.end_timeout
        )));
    }
    let topics = topics_option(a.topics.as_deref())?.unwrap_or_else(|| MESSAGE_TOPICS.to_vec());
    let ports = dataflow::bridge_out(&topics);
    if a.service.declared(&ports) {
        return Ok(());
    }
    let session = open_session(&a.link)?;
    let mut rt = ServiceRuntime::start("bridge-out", a.service.instance, &a.service.namespace)?;
    let mut links = Vec::new();
    for port in &ports.ports {
        let topic = port.topic;
        let publisher = session
            .declare_publisher(topic_key(&a.link.key, topic))
            // A full link blocks the put rather than dropping.
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(zenoh_failure("publisher"))?;
        links.push(Forward {
            topic,
            input: rt.input(port)?,
            publisher,
        });
    }
    let acks = Arc::new(Acks::default());
    let _ack_subscriber = session
        .declare_subscriber(ack_key(&a.link.key))
        .callback({
            let acks = acks.clone();
            move |sample| {
                if let Ok(b) = <[u8; 8]>::try_from(&*sample.payload().to_bytes()) {
                    acks.next
                        .fetch_max(u64::from_le_bytes(b), Ordering::Relaxed);
                }
            }
        })
        .wait()
        .map_err(zenoh_failure("subscriber"))?;
    eprintln!(
        "gcnloc-bridge out: {} topics of namespace {} to Zenoh keys {}/<topic>, at most {} \
         unacknowledged",
        links.len(),
        a.service.namespace.as_str(),
        a.link.key,
        a.window
    );
    rt.ready()?;
    let mut window = Window {
        size: a.window,
        // Sequence numbers go on from the clock, so a restarted bridge out's are above its
        // last incarnation's, which the bridge in may have acknowledged.
        sent: gcnloc_shared::time::now_ns() / 1000,
        base: 0,
        acks,
        give_up_after: Duration::from_secs_f64(a.end_timeout),
        publisher: links[0].publisher.key_expr().to_string(),
    };
    let mut sent = Tally::default();
    let (mut unsent, mut far_side, mut said_waiting) = (0u64, false, false);
    // After a stop request, what still waits on the topics is forwarded too: passes over the
    // inputs go on until one finds them all empty.
    let mut draining = false;
    loop {
        draining |= !rt.keep_running();
        // Nothing goes out before a `bridge in` listens (it would be lost): until then the
        // messages wait here, and blocking publishers hold the pipeline back.
        if !far_side && !draining {
            far_side = far_side_listens(&links[0].publisher)?;
            if !far_side {
                if !said_waiting {
                    eprintln!(
                        "gcnloc-bridge out: waiting for a bridge in on {}/**",
                        a.link.key
                    );
                    said_waiting = true;
                }
                idle_while_waiting(&mut rt, &links, Duration::from_millis(10))?;
                continue;
            }
            eprintln!("gcnloc-bridge out: a bridge in listens; forwarding");
            // What was in flight to a bridge in that went away is not waited for.
            window.base = window.sent;
        }
        let wait = Duration::from_millis(if draining { 0 } else { 1 });
        let mut idle = true;
        for i in 0..links.len() {
            if far_side {
                far_side = window.wait_for_room(&mut rt, &links, draining)?;
            }
            // The bridge in went away: wait for it (the top of the loop) unless stopping.
            if !far_side && !draining {
                break;
            }
            let link = &mut links[i];
            let Some(frame) = link.input.next(wait)? else {
                continue;
            };
            idle = false;
            let started = Instant::now();
            let h = *frame.header();
            if !far_side {
                unsent += 1;
                continue;
            }
            let payload = match frame.pixels() {
                Ok(p) => p,
                Err(e) => {
                    let t = link.topic.name();
                    eprintln!("gcnloc-bridge out: skipping a {t} message: {e}");
                    rt.skipped();
                    continue;
                }
            };
            link.publisher
                .put(encode(&h, payload))
                .attachment(window.sent.to_le_bytes().to_vec())
                .wait()
                .map_err(zenoh_failure("put"))?;
            window.sent += 1;
            sent.count(link.topic, h.frame_id);
            rt.processed(started, h.frame_id);
            rt.published(h.frame_id);
        }
        if draining && idle {
            break;
        }
        let refs: Vec<&FrameInput> = links.iter().map(|l| &l.input).collect();
        rt.tick(&refs)?;
    }
    if unsent > 0 {
        eprintln!("gcnloc-bridge out: {unsent} messages not forwarded: no bridge in took them");
    }
    // A restarted bridge out stopped before it saw the far side (at the end of a run): the
    // far side still has to hear how many frames the source published.
    let until = Instant::now() + Duration::from_secs_f64(a.end_timeout);
    while !far_side && a.frames_before > 0 && Instant::now() < until {
        far_side = far_side_listens(&links[0].publisher)?;
        if !far_side {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    if far_side {
        if topics.contains(&Topic::FrameRgb) && a.frames_before > 0 {
            sent.frames = Some(sent.frames.unwrap_or(0).max(a.frames_before));
        }
        end_of_stream(&session, a, &sent, &mut rt);
    }
    let refs: Vec<&FrameInput> = links.iter().map(|l| &l.input).collect();
    rt.finish(ServiceState::Stopping, &refs)?;
    Ok(())
}

/// A pause while the far side is not ready: the inputs stay attached (their publishers wait
/// for them instead of dropping) and the stats go on.
fn idle_while_waiting(
    rt: &mut ServiceRuntime,
    links: &[Forward],
    pause: Duration,
) -> Result<(), Failure> {
    for link in links {
        link.input.attach()?;
    }
    std::thread::sleep(pause);
    let refs: Vec<&FrameInput> = links.iter().map(|l| &l.input).collect();
    rt.tick(&refs)?;
    Ok(())
}

/// Whether a subscriber on the far side matches this publisher (a `bridge in` listens).
fn far_side_listens(publisher: &zenoh::pubsub::Publisher<'static>) -> Result<bool, Failure> {
    let status = publisher
        .matching_status()
        .wait()
        .map_err(zenoh_failure("matching status"))?;
    Ok(status.matching())
}

/// Tells the far side what was sent and says what it answers arrived. A restarted bridge out
/// counts the source's frames that never reached the far side (they went by while no bridge
/// out was there) as dropped, so both hosts' tables say them.
fn end_of_stream(session: &zenoh::Session, a: &OutArgs, sent: &Tally, rt: &mut ServiceRuntime) {
    let timeout = Duration::from_secs_f64(a.end_timeout);
    let asked = session
        .get(end_key(&a.link.key))
        .payload(sent.to_json().to_string())
        .timeout(timeout)
        .wait();
    let answer = asked
        .map_err(|e| e.to_string())
        .and_then(|replies| {
            replies
                .recv_timeout(timeout)
                .map_err(|e| e.to_string())?
                .ok_or_else(|| "no answer".to_string())
        })
        .and_then(|reply| {
            let sample = reply.into_result().map_err(|e| format!("{e:?}"))?;
            let v: Value =
                serde_json::from_slice(&sample.payload().to_bytes()).map_err(|e| e.to_string())?;
            Tally::from_json(&v)
        });
    match answer {
        Ok(arrived) => {
            // A restarted bridge out knows the frames that went by before it was there; the
            // bridge in that answers has taken every frame since this run's start when only
            // this side restarted (a restarted bridge in counts only its own, so a bridge out
            // that never restarted says nothing here: the far host counts those losses).
            let far = arrived.messages.get("frame/rgb").copied().unwrap_or(0);
            let never = sent.frames.unwrap_or(0).saturating_sub(far);
            if never > 0 && a.frames_before > 0 {
                eprintln!(
                    "gcnloc-bridge out: {never} of the source's {} frames never reached the \
                     far side",
                    sent.frames.unwrap_or(0)
                );
                rt.dropped(never);
            }
            let missing = sent.missing_from(&arrived);
            match missing.is_empty() {
                true => eprintln!(
                    "gcnloc-bridge out: {} messages sent, all arrived",
                    sent.total()
                ),
                false => eprintln!(
                    "gcnloc-bridge out: {} messages sent; never arrived: {missing:?}",
                    sent.total()
                ),
            }
        }
        Err(e) => eprintln!(
            "gcnloc-bridge out: {} messages sent; the far side did not say what arrived ({e})",
            sent.total()
        ),
    }
}

/// The outputs of a `bridge in`: one publisher per topic and producer lane (instance i of a
/// stage scaled out to N publishes ids ≡ i mod N with stride N), so that each reader here
/// counts gaps per publisher as it would on the far host.
struct Outputs {
    backpressure: gcnloc_shared::transport::Backpressure,
    by_lane: HashMap<(Topic, u32, u64), FrameOutput>,
}

impl Outputs {
    fn publish(
        &mut self,
        rt: &ServiceRuntime,
        topic: Topic,
        h: &FrameHeader,
        payload: &[u8],
    ) -> Result<(), Failure> {
        let stride = h.id_stride.max(1);
        let lane = (topic, stride, h.frame_id % stride as u64);
        if !self.by_lane.contains_key(&lane) {
            let output = rt
                .frame_output(topic, expected_frame_bytes(topic), self.backpressure)?
                .with_id_stride(stride);
            self.by_lane.insert(lane, output);
        }
        let mut loan = self.by_lane[&lane].loan_bytes(*h, payload.len())?;
        loan.pixels_mut().copy_from_slice(payload);
        loan.send()?;
        Ok(())
    }
}

/// The state of a `bridge in`.
struct Incoming {
    /// The Zenoh key of every pipeline topic, made once: the topic, when it is published here
    /// (`--topics`), or `None` when it is left out.
    keys: HashMap<String, Option<Topic>>,
    /// `<key>/bridge/`: what another bridge in on the same key acknowledges.
    control: String,
    outputs: Outputs,
    received: Tally,
    /// The sequence number after the last message taken from the link, whatever became of
    /// it (acknowledged to the far side).
    next: u64,
}

impl Incoming {
    /// Publishes one message from the link here, or says why it cannot (and counts it
    /// skipped).
    fn take(
        &mut self,
        rt: &mut ServiceRuntime,
        sample: zenoh::sample::Sample,
    ) -> Result<(), Failure> {
        let started = Instant::now();
        let key = sample.key_expr().as_str();
        // What another bridge in on the same key acknowledges is not for this one.
        if key.starts_with(&self.control) {
            return Ok(());
        }
        if let Some(seq) = sample
            .attachment()
            .and_then(|a| <[u8; 8]>::try_from(&*a.to_bytes()).ok())
        {
            self.next = self.next.max(u64::from_le_bytes(seq) + 1);
        }
        let topic = match self.keys.get(key) {
            Some(Some(topic)) => Ok(*topic),
            // A topic this bridge in does not publish (--topics).
            Some(None) => return Ok(()),
            None => Err(format!("{key:?} is not the key of a topic")),
        };
        let bytes = sample.payload().to_bytes();
        let message = topic.and_then(|topic| decode(&bytes).map(|(h, p)| (topic, h, p)));
        let (topic, h, payload) = match message {
            Ok(m) => m,
            Err(e) => {
                eprintln!("gcnloc-bridge in: skipping a message on {key}: {e}");
                rt.skipped();
                return Ok(());
            }
        };
        self.outputs.publish(rt, topic, &h, payload)?;
        self.received.count(topic, h.frame_id);
        rt.processed(started, h.frame_id);
        // The pipeline counts frames: the far source's frames are frame/rgb.
        if topic == Topic::FrameRgb {
            rt.published(h.frame_id);
        }
        Ok(())
    }

    /// The far side's end: what it sent against what arrived. Frames of the far source that
    /// never arrived are counted dropped (the launcher then expects them and counts them
    /// lost). Answers with what arrived.
    fn end(&self, rt: &mut ServiceRuntime, query: &zenoh::query::Query) -> Result<(), Failure> {
        let sent = query
            .payload()
            .ok_or_else(|| "no payload".to_string())
            .and_then(|p| serde_json::from_slice::<Value>(&p.to_bytes()).map_err(|e| e.to_string()))
            .and_then(|v| Tally::from_json(&v));
        match sent {
            Ok(sent) => {
                let missing = sent.missing_from(&self.received);
                match missing.is_empty() {
                    true => eprintln!(
                        "gcnloc-bridge in: end of stream: {} messages, all arrived",
                        sent.total()
                    ),
                    false => eprintln!(
                        "gcnloc-bridge in: end of stream: {} messages sent; never arrived: \
                         {missing:?}",
                        sent.total()
                    ),
                }
                // Frames ids 0..far left the far source; those not published here were lost.
                let far = sent.frames.unwrap_or(0);
                let here = self
                    .received
                    .messages
                    .get("frame/rgb")
                    .copied()
                    .unwrap_or(0);
                rt.dropped(far.saturating_sub(here));
            }
            Err(e) => eprintln!("gcnloc-bridge in: an end of stream that does not parse: {e}"),
        }
        query
            .reply(
                query.key_expr().clone(),
                self.received.to_json().to_string(),
            )
            .wait()
            .map_err(zenoh_failure("reply"))
    }
}

fn run_in(a: &InArgs) -> Result<(), Failure> {
    a.service.check()?;
    let wanted = topics_option(a.topics.as_deref())?;
    let mut ports = dataflow::relay_in(
        wanted.as_deref().unwrap_or(MESSAGE_TOPICS),
        false,
        "the far host's bridge out may send it",
    );
    for p in &mut ports.ports {
        // The far source's frames are this pipeline's clock.
        p.required |= p.topic == Topic::FrameRgb;
        p.policy = a.service.output_policy();
    }
    if a.service.declared(&ports) {
        return Ok(());
    }
    let session = open_session(&a.link)?;
    let mut rt = ServiceRuntime::start("bridge-in", a.service.instance, &a.service.namespace)?;
    // A short queue: a full one holds the link (and so the far pipeline) back.
    let subscriber = session
        .declare_subscriber(format!("{}/**", a.link.key))
        // Not its own acknowledgements (they are under the key too).
        .allowed_origin(zenoh::sample::Locality::Remote)
        .with(zenoh::handlers::FifoChannel::new(8))
        .wait()
        .map_err(zenoh_failure("subscriber"))?;
    let queryable = session
        .declare_queryable(end_key(&a.link.key))
        .wait()
        .map_err(zenoh_failure("queryable"))?;
    let acks = session
        .declare_publisher(ack_key(&a.link.key))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(zenoh_failure("publisher"))?;
    eprintln!(
        "gcnloc-bridge in: Zenoh keys {}/<topic> to namespace {}",
        a.link.key,
        a.service.namespace.as_str()
    );
    rt.ready()?;
    let keys = Topic::pipeline_topics()
        .into_iter()
        .map(|t| {
            let published = wanted.as_ref().is_none_or(|w| w.contains(&t));
            (topic_key(&a.link.key, t), published.then_some(t))
        })
        .collect();
    let mut incoming = Incoming {
        keys,
        control: format!("{}/bridge/", a.link.key),
        outputs: Outputs {
            backpressure: a.service.backpressure(),
            by_lane: HashMap::new(),
        },
        received: Tally::default(),
        next: 0,
    };
    let finished = loop {
        if !rt.keep_running() {
            break false;
        }
        if let Some(sample) = subscriber
            .recv_timeout(Duration::from_millis(50))
            .map_err(zenoh_failure("receive"))?
        {
            incoming.take(&mut rt, sample)?;
            acks.put(incoming.next.to_le_bytes().to_vec())
                .wait()
                .map_err(zenoh_failure("put"))?;
        }
        // The end comes after the last message: everything sent before it is queued here.
        if let Some(query) = queryable.try_recv().map_err(zenoh_failure("query"))? {
            while let Some(sample) = subscriber.try_recv().map_err(zenoh_failure("receive"))? {
                incoming.take(&mut rt, sample)?;
            }
            incoming.end(&mut rt, &query)?;
            break true;
        }
        rt.tick(&[])?;
    };
    let state = match finished {
        true => ServiceState::Finished,
        false => ServiceState::Stopping,
    };
    rt.finish(state, &[])?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_on_the_link_is_the_header_then_the_payload() {
        let h = FrameHeader {
            frame_id: 7,
            id_stride: 2,
            width: 3,
            height: 1,
            ..FrameHeader::default()
        };
        let bytes = encode(&h, &[1, 2, 3]);
        assert_eq!(bytes.len(), FrameHeader::WIRE_BYTES + 3);
        let (back, payload) = decode(&bytes).unwrap();
        assert_eq!((back, payload), (h, &[1u8, 2, 3][..]));
        let e = decode(&bytes[..10]).unwrap_err();
        assert!(e.contains("10 bytes, shorter than a 88-byte header"), "{e}");
    }

    #[test]
    fn what_never_arrived_is_counted_per_topic_and_frames_by_the_newest_id() {
        let (mut sent, mut arrived) = (Tally::default(), Tally::default());
        for id in 0..5 {
            sent.count(Topic::FrameRgb, id);
            sent.count(Topic::FrameCanny, id);
            if id != 2 {
                arrived.count(Topic::FrameRgb, id);
            }
            if id < 3 {
                arrived.count(Topic::FrameCanny, id);
            }
        }
        assert_eq!(sent.frames, Some(5));
        assert_eq!(sent.total(), 10);
        let missing = sent.missing_from(&arrived);
        assert_eq!(
            missing,
            BTreeMap::from([("frame/canny".to_string(), 2), ("frame/rgb".to_string(), 1)])
        );
        assert!(arrived.missing_from(&sent).is_empty());
        assert_eq!(Tally::from_json(&sent.to_json()).unwrap(), sent);
        let e = Tally::from_json(&json!({"messages": {"frame/rgb": "x"}})).unwrap_err();
        assert!(e.contains("frame/rgb: not a count"), "{e}");
    }
}
