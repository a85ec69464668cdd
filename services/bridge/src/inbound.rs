//! `gcnloc-bridge in`: what a `bridge out` forwards, published on this host's namespace with
//! the headers as they were (a pipeline's source), acknowledged, and counted at the end.

use crate::link::*;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{FrameHeader, ServiceState};
use gcnloc_contract::topics::{Topic, MESSAGE_TOPICS};
use gcnloc_transport::runtime::ServiceRuntime;
use gcnloc_transport::service::{topics_option, ServiceArgs};
use gcnloc_transport::transport::{expected_frame_bytes, FrameOutput};
use serde_json::Value;
use std::collections::HashMap;
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(clap::Args, Debug)]
pub struct InArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Topics to publish, comma separated (default: every topic that arrives).
    #[arg(long)]
    pub topics: Option<String>,
    /// What to do when the far host's bridge out has been gone --peer-timeout seconds (its
    /// host lost power, was killed, or its link broke; noticed within the link lease, 3 s):
    /// `fail` ends this run without its end of stream (the launcher's table names the far
    /// host and the run is degraded, exit 3), `wait` waits for it, saying so once a minute.
    #[arg(long, value_enum, default_value_t = PeerLost::Fail)]
    pub peer_lost: PeerLost,
    /// Seconds the far host's bridge out may be gone before --peer-lost applies.
    #[arg(long, default_value_t = 30.0)]
    pub peer_timeout: f64,
}

/// What a bridge in does when its far side is gone for good ([`InArgs::peer_lost`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PeerLost {
    Fail,
    Wait,
}

/// The outputs of a `bridge in`: one publisher per topic and producer lane (instance i of a
/// stage scaled out to N publishes ids ≡ i mod N with stride N), so that each reader here
/// counts gaps per publisher as it would on the far host.
struct Outputs {
    backpressure: gcnloc_transport::transport::Backpressure,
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
        let mut loan = self.by_lane[&lane].loan_bytes_overwrite(*h, payload.len())?;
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
    /// lost). Answers with what arrived; says (and returns) why the far host's source ended
    /// before its input's end, when it did.
    fn end(
        &self,
        rt: &mut ServiceRuntime,
        query: &zenoh::query::Query,
    ) -> Result<Option<String>, Failure> {
        let sent = query
            .payload()
            .ok_or_else(|| "no payload".to_string())
            .and_then(|p| serde_json::from_slice::<Value>(&p.to_bytes()).map_err(|e| e.to_string()))
            .and_then(|v| Tally::from_json(&v));
        let mut stopped = None;
        match sent {
            Ok(sent) => {
                stopped = sent.source.filter(|s| !s.finished).map(|s| {
                    let far = sent.bridge_out.as_deref().unwrap_or("?");
                    let of = match s.total {
                        0 => String::new(),
                        total => format!(" of {total}"),
                    };
                    format!(
                        "the far host (bridge out {far}) stopped its source at frame {}{of}, \
                         before the end of its input (stopped there by SIGINT or SIGTERM): \
                         this host's input ends with it",
                        // Its newest frame: the source's last report may be older than
                        // the last frame it sent.
                        s.frames.max(sent.frames.unwrap_or(0)).saturating_sub(1)
                    )
                });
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
            .map_err(zenoh_failure("reply"))?;
        Ok(stopped)
    }
}

/// How a bridge in ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// The far side's end of stream came (or a stop was asked).
    Finished,
    /// The far host went away for good (`--peer-lost fail`), or its source was stopped
    /// before the end of its input (its end of stream says so): exit
    /// [`gcnloc_transport::service::EXIT_INPUT_LOST`], the reason its last line.
    InputLost,
}

pub fn run(a: &InArgs) -> Result<Ended, Failure> {
    a.service.check()?;
    if !(a.peer_timeout.is_finite() && a.peer_timeout >= 0.0) {
        return Err(Failure::bad_input(format!(
            "--peer-timeout must be a number of seconds, not {}",
            a.peer_timeout
        )));
    }
    let wanted = topics_option(a.topics.as_deref())?;
    let mut ports = dataflow::relay_in(
        wanted.as_deref().unwrap_or(MESSAGE_TOPICS),
        false,
        "the far host's bridge out may send it",
        dataflow::OnRestart::Nothing,
    );
    for p in &mut ports.ports {
        // The far source's frames are this pipeline's clock.
        p.required |= p.topic == Topic::FrameRgb;
        p.policy = a.service.output_policy();
    }
    if a.service.declared(&ports) {
        return Ok(Ended::Finished);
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
        // For the bridge out only: this session's own subscriber (`<key>/**`) would match
        // it, and its matching status could never say the bridge out went.
        .allowed_destination(zenoh::sample::Locality::Remote)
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
    // Which bridge in this is: a restarted one is another (see `Ack`).
    let bridge_in = gcnloc_transport::time::now_ns();
    let ack = |next: u64| {
        acks.put(Ack { next, bridge_in }.to_bytes().to_vec())
            .wait()
            .map_err(zenoh_failure("put"))
    };
    let mut far = FarSide::watch(&session, &a.link.key)?;
    let peer_timeout = Duration::from_secs_f64(a.peer_timeout);
    let (mut peer_lost, mut far_stopped) = (false, None);
    let finished = loop {
        if !rt.keep_running() {
            break false;
        }
        far.look()?;
        if far.given_up(a.peer_lost, peer_timeout) {
            peer_lost = true;
            break false;
        }
        match subscriber
            .recv_timeout(Duration::from_millis(50))
            .map_err(zenoh_failure("receive"))?
        {
            Some(sample) => {
                incoming.take(&mut rt, sample)?;
                ack(incoming.next)?;
            }
            // Quiet: the acknowledgement again (it is cumulative), before anything arrived
            // too (it says this bridge in is here). One put before Zenoh had learned of the
            // bridge out's subscriber is dropped, and a window full of messages whose
            // acknowledgements were all dropped would wait forever (seen over TLS: a link
            // up, nothing moving).
            None => ack(incoming.next)?,
        }
        // The end comes after the last message: everything sent before it is queued here.
        if let Some(query) = queryable.try_recv().map_err(zenoh_failure("query"))? {
            while let Some(sample) = subscriber.try_recv().map_err(zenoh_failure("receive"))? {
                incoming.take(&mut rt, sample)?;
            }
            far_stopped = incoming.end(&mut rt, &query)?;
            break true;
        }
        rt.tick(&[])?;
    };
    let state = match finished && far_stopped.is_none() {
        true => ServiceState::Finished,
        false => ServiceState::Stopping,
    };
    rt.finish(state, &[])?;
    if finished {
        linger_until_the_far_side_leaves(&acks);
    }
    drop((subscriber, queryable, acks));
    close_session(session);
    // The reason last: the launcher names it in its table.
    if let Some(why) = &far_stopped {
        eprintln!("gcnloc-bridge in: {why}");
    }
    Ok(match peer_lost || far_stopped.is_some() {
        true => Ended::InputLost,
        false => Ended::Finished,
    })
}

/// The bridges out there, by their liveliness tokens ([`bridge_out_token`]): one's going
/// (killed, stopped, a host that lost power: Zenoh drops its token when its session closes,
/// or after the link lease, [`LINK_LEASE_MS`], when it went silent) and one's coming are said
/// once each, a restarted one that comes before its predecessor's token went as taking over.
struct FarSide {
    tokens: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    there: Vec<String>,
    key: String,
    /// Whether one was there once (the first is not "back").
    seen: bool,
    /// Since when none has been there (from the start, or since the last went), and the
    /// token of the last one, ns since the epoch.
    gone_since: (Instant, u64),
    last: Option<String>,
    /// When the wait was last said.
    said: Option<Instant>,
}

impl FarSide {
    fn watch(session: &zenoh::Session, key: &str) -> Result<Self, Failure> {
        let tokens = session
            .liveliness()
            .declare_subscriber(bridge_out_tokens(key))
            .history(true)
            .with(zenoh::handlers::FifoChannel::new(16))
            .wait()
            .map_err(zenoh_failure("liveliness subscriber"))?;
        Ok(Self {
            tokens,
            there: Vec::new(),
            key: key.to_string(),
            seen: false,
            gone_since: (Instant::now(), gcnloc_transport::time::now_ns()),
            last: None,
            said: None,
        })
    }

    fn look(&mut self) -> Result<(), Failure> {
        while let Some(s) = self
            .tokens
            .try_recv()
            .map_err(zenoh_failure("liveliness"))?
        {
            let token = s.key_expr().as_str().to_string();
            let key = &self.key;
            match s.kind() {
                zenoh::sample::SampleKind::Put => {
                    if !self.there.is_empty() {
                        eprintln!(
                            "gcnloc-bridge in: another bridge out on {key}/** is there ({token}): \
                             a restarted one takes over"
                        );
                    } else if self.seen {
                        eprintln!("gcnloc-bridge in: a bridge out on {key}/** is back ({token})");
                    }
                    self.seen = true;
                    self.there.push(token);
                }
                zenoh::sample::SampleKind::Delete => {
                    self.there.retain(|t| *t != token);
                    if self.there.is_empty() {
                        self.gone_since = (Instant::now(), gcnloc_transport::time::now_ns());
                        self.said = None;
                    }
                    self.last = Some(token.clone());
                    eprintln!(
                        "gcnloc-bridge in: the bridge out {token} went away (its session \
                         closed, or its link was silent for {LINK_LEASE_MS} ms){}",
                        match self.there.is_empty() {
                            true => "; waiting for one",
                            false => "",
                        }
                    );
                }
            }
        }
        Ok(())
    }

    /// Whether the run ends for want of its far side: once none has been there for
    /// `timeout` after one was (`fail`), said once; while waiting, it says so once a
    /// minute — from the start, too, before any bridge out came.
    fn given_up(&mut self, policy: PeerLost, timeout: Duration) -> bool {
        if !self.there.is_empty() {
            return false;
        }
        let (since, since_ns) = self.gone_since;
        let gone = since.elapsed();
        let far = match &self.last {
            Some(token) => format!("the far host (bridge out {token})"),
            None => format!("no bridge out on {}/** yet", self.key),
        };
        if self.seen && policy == PeerLost::Fail && gone >= timeout {
            eprintln!(
                "gcnloc-bridge in: {far} gone since {} ({:.0} s): ending without its end of \
                 stream (--peer-lost fail; --peer-lost wait waits for it)",
                gcnloc_transport::time::utc(since_ns),
                gone.as_secs_f64()
            );
            return true;
        }
        let first = self.said.is_none() && gone >= Duration::from_secs(5);
        if first
            || self
                .said
                .is_some_and(|t| t.elapsed() >= Duration::from_secs(60))
        {
            match self.seen {
                true => eprintln!(
                    "gcnloc-bridge in: {far} gone since {} ({:.0} s); waiting for it",
                    gcnloc_transport::time::utc(since_ns),
                    gone.as_secs_f64()
                ),
                false => eprintln!(
                    "gcnloc-bridge in: {far} ({:.0} s since start); waiting for one",
                    gone.as_secs_f64()
                ),
            }
            self.said = Some(Instant::now());
        }
        false
    }
}

/// How long a bridge in that has answered the end of stream waits for the bridge out to go.
const LINGER: Duration = Duration::from_secs(3);

/// The answer to the end of stream is queued, not delivered: a session closed at once can
/// drop it (seen over QUIC under load, 1 run in 7: the bridge in said "end of stream … all
/// arrived" and the bridge out heard "channel is empty and closed", so host A's table could not
/// say what arrived). The bridge out closes its session once it has the answer, so the
/// session stays open until no bridge out takes the acknowledgements any more (at most
/// [`LINGER`]).
fn linger_until_the_far_side_leaves(acks: &zenoh::pubsub::Publisher<'_>) {
    let until = std::time::Instant::now() + LINGER;
    while std::time::Instant::now() < until
        && acks.matching_status().wait().is_ok_and(|s| s.matching())
    {
        std::thread::sleep(Duration::from_millis(10));
    }
}
