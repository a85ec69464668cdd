//! `gcnloc-bridge out`: this host's topics forwarded to a `bridge in`, at most a window of
//! messages ahead of what the far side took, and at its end the answer of what arrived.

use crate::link::*;
use gcnloc_contract::dataflow;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::messages::{ServiceState, StatsMessage};
use gcnloc_contract::topics::{Topic, MESSAGE_TOPICS};
use gcnloc_transport::runtime::{ServiceRuntime, StatsReader};
use gcnloc_transport::service::{topics_option, ServiceArgs};
use gcnloc_transport::transport::FrameInput;
use gcnloc_transport::writers::Writers;
use serde_json::Value;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(clap::Args, Debug)]
pub struct OutArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(flatten)]
    pub link: LinkArgs,
    /// Topics to forward, comma separated (default: every topic of a pipeline but `stats`).
    #[arg(long)]
    pub topics: Option<String>,
    /// Messages on the link the far side has not published yet, at most: the far pipeline's
    /// pace holds this one back, and little is in flight when it stops.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub window: u64,
    /// When stopping: how long the far side may take nothing before the bridge gives up on
    /// it, and how long to wait for its answer of what arrived, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub end_timeout: f64,
    /// Frames the source had published before this process started (the launcher sets it
    /// when it restarts a bridge out): the far side counts against them all, so frames that
    /// went by while no bridge out was there are lost there, not forgotten.
    #[arg(long, default_value_t = 0)]
    pub frames_before: u64,
}

/// One forwarded topic: read here, put on the link.
struct Forward {
    topic: Topic,
    input: FrameInput,
    publisher: zenoh::pubsub::Publisher<'static>,
}

/// The messages a `bridge in` has taken, as it acknowledges them on [`ack_key`] ([`Ack`]):
/// the sequence number after the last one it took, and which bridge in says so.
#[derive(Default)]
struct Acks {
    next: AtomicU64,
    /// The bridge in that acknowledged last (its start time, ns; 0 for none yet).
    bridge_in: AtomicU64,
    /// Times another bridge in began acknowledging.
    changes: AtomicU64,
}

impl Acks {
    fn take(&self, ack: Ack) {
        if ack.bridge_in != 0
            && self.bridge_in.swap(ack.bridge_in, Ordering::Relaxed) != ack.bridge_in
        {
            self.changes.fetch_add(1, Ordering::Relaxed);
        }
        self.next.fetch_max(ack.next, Ordering::Relaxed);
    }
}

/// This host's sources, as their reports on `stats` say (under a launcher the declared
/// writers of `frame/rgb`, outside one the services named `source`): how they ended goes in
/// the end of stream, so that the far host tells a replay that finished from a host stopped
/// at a frame.
struct SourceWatch {
    stats: StatsReader,
    writers: Option<Writers>,
    /// The last report of each source, by service and instance.
    last: BTreeMap<(String, u32), StatsMessage>,
    /// The processes judged so far: whether each is a declared writer of `frame/rgb`.
    judged: Vec<(u32, bool)>,
    looked: Instant,
}

impl SourceWatch {
    fn open(rt: &ServiceRuntime) -> Result<Self, Failure> {
        Ok(Self {
            stats: StatsReader::open(rt.node(), rt.namespace())?,
            writers: Writers::from_env(),
            last: BTreeMap::new(),
            judged: Vec::new(),
            looked: Instant::now(),
        })
    }

    /// Takes the reports waiting (at most every 100 ms: the reader keeps the newest 64).
    fn look(&mut self) -> Result<(), Failure> {
        if self.looked.elapsed() < Duration::from_millis(100) {
            return Ok(());
        }
        self.looked = Instant::now();
        let reports = self.stats.drain()?;
        if reports.is_empty() {
            return Ok(());
        }
        let topic = Topic::FrameRgb.name();
        for m in reports {
            let source = match self.writers.as_mut() {
                // The launcher's file is read again only for a process not judged yet (a
                // source it restarted), not for every report.
                Some(w) => match self.judged.iter().find(|(pid, _)| *pid == m.pid) {
                    Some(&(_, is)) => is,
                    None => {
                        let is = w.now(&topic).contains(&m.pid);
                        self.judged.push((m.pid, is));
                        is
                    }
                },
                None => m.service_name() == "source",
            };
            if source {
                self.last
                    .insert((m.service_name().to_string(), m.instance), m);
            }
        }
        Ok(())
    }

    /// How the sources ended, as far as their reports said when this bridge out stopped:
    /// finished only when every one said so (one still running was stopped with its host).
    fn end(&mut self) -> Result<Option<SourceEnd>, Failure> {
        self.looked = Instant::now() - Duration::from_secs(1);
        self.look()?;
        let last = self.last.values();
        Ok((!self.last.is_empty()).then(|| SourceEnd {
            finished: last
                .clone()
                .all(|m| m.state() == Some(ServiceState::Finished)),
            frames: last
                .clone()
                .filter(|m| m.last_frame_id != u64::MAX)
                .map(|m| m.last_frame_id + 1)
                .max()
                .unwrap_or(0),
            total: last.map(|m| m.progress_total).max().unwrap_or(0),
        }))
    }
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
    /// When the far side was last looked at ([`Window::far_side_still_there`]).
    checked: Instant,
    /// The bridges in seen acknowledging so far ([`Acks::changes`]).
    bridges_in: u64,
}

impl Window {
    /// Whether the bridge in is still there, looked at every 100 ms while forwarding and while
    /// waiting for room (one clock for both). A bridge
    /// in that goes away while the window has room, and a new one that subscribes before the
    /// window fills, would otherwise leave the window full of messages the dead one never
    /// acknowledged: the new one would be waited for forever (a killed and restarted bridge
    /// in).
    fn far_side_still_there(&mut self, links: &[Forward]) -> Result<bool, Failure> {
        self.take_over_by_a_new_bridge_in();
        if self.checked.elapsed() < Duration::from_millis(100) {
            return Ok(true);
        }
        self.checked = Instant::now();
        if far_side_listens(&links[0].publisher)? {
            return Ok(true);
        }
        eprintln!(
            "gcnloc-bridge out: the bridge in on {} went away; {} messages in flight may be lost",
            self.publisher,
            self.in_flight()
        );
        Ok(false)
    }

    /// A bridge in that began acknowledging after another (one restarted before the link
    /// noticed its predecessor went, as over QUIC): what was in flight to the one before is
    /// not waited for, and it is said.
    fn take_over_by_a_new_bridge_in(&mut self) {
        let changes = self.acks.changes.load(Ordering::Relaxed);
        if changes == self.bridges_in {
            return;
        }
        if self.bridges_in > 0 {
            eprintln!(
                "gcnloc-bridge out: another bridge in took over on {}; the one before went \
                 away, {} messages in flight to it may be lost",
                self.publisher,
                self.in_flight()
            );
            self.base = self.sent;
        }
        self.bridges_in = changes;
    }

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
        while self.in_flight() >= self.size {
            idle_while_waiting(rt, links, Duration::from_micros(200))?;
            let now = self.in_flight();
            if now != progress.0 {
                progress = (now, Instant::now());
            }
            // A far side that takes nothing for a second holds this host back: the writers
            // here wait for it, they are not stalled.
            rt.set_waiting(progress.1.elapsed() > Duration::from_secs(1));
            if !self.far_side_still_there(links)? {
                return Ok(false);
            }
            if (stopping || !rt.keep_running()) && progress.1.elapsed() > self.give_up_after {
                eprintln!(
                    "gcnloc-bridge out: the far side took nothing for {:?}; stopping without it",
                    self.give_up_after
                );
                return Ok(false);
            }
        }
        rt.set_waiting(false);
        Ok(true)
    }
}

pub fn run(a: &OutArgs) -> Result<(), Failure> {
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
    // Says to the bridges in that this one is here, until its session goes.
    let token = bridge_out_token(&a.link.key, gcnloc_transport::time::now_ns());
    let _token = session
        .liveliness()
        .declare_token(&token)
        .wait()
        .map_err(zenoh_failure("liveliness token"))?;
    let acks = Arc::new(Acks::default());
    let _ack_subscriber = session
        .declare_subscriber(ack_key(&a.link.key))
        .callback({
            let acks = acks.clone();
            move |sample| {
                if let Some(ack) = Ack::from_bytes(&sample.payload().to_bytes()) {
                    acks.take(ack);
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
    let mut sources = SourceWatch::open(&rt)?;
    rt.ready()?;
    let mut window = Window {
        size: a.window,
        // Sequence numbers go on from the clock, so a restarted bridge out's are above its
        // last incarnation's, which the bridge in may have acknowledged.
        sent: gcnloc_transport::time::now_ns() / 1000,
        base: 0,
        acks,
        give_up_after: Duration::from_secs_f64(a.end_timeout),
        publisher: links[0].publisher.key_expr().to_string(),
        checked: Instant::now(),
        bridges_in: 0,
    };
    let mut sent = Tally::default();
    let (mut unsent, mut far_side, mut said_waiting) = (0u64, false, false);
    // After a stop request, what still waits on the topics is forwarded too: passes over the
    // inputs go on until one finds them all empty.
    let mut draining = false;
    loop {
        draining |= !rt.keep_running();
        sources.look()?;
        // Nothing goes out before a `bridge in` listens (it would be lost): until then the
        // messages wait here, and blocking publishers hold the pipeline back.
        if !far_side && !draining {
            far_side = far_side_listens(&links[0].publisher)?;
            rt.set_waiting(!far_side);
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
        if far_side && !draining {
            far_side = window.far_side_still_there(&links)?;
        }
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
    // Every message acknowledged before the end of stream is asked for: the query can
    // overtake the last messages (Zenoh carries them apart), and the far side would answer
    // before they arrive (seen under load: the last frame/canny "never arrived").
    while far_side && window.in_flight() > 0 && Instant::now() < until {
        idle_while_waiting(&mut rt, &links, Duration::from_millis(1))?;
    }
    if far_side {
        if topics.contains(&Topic::FrameRgb) && a.frames_before > 0 {
            sent.frames = Some(sent.frames.unwrap_or(0).max(a.frames_before));
        }
        sent.source = sources.end()?;
        sent.bridge_out = Some(token.clone());
        end_of_stream(&session, a, &sent, &mut rt);
    }
    let refs: Vec<&FrameInput> = links.iter().map(|l| &l.input).collect();
    rt.finish(ServiceState::Stopping, &refs)?;
    drop(refs);
    drop(links);
    close_session(session);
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
