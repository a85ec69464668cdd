//! The service runtime every gcnloc process uses: one iceoryx2 node with the pipeline's
//! configuration, clean stop on SIGINT/SIGTERM, and the once-a-second `stats` message.

use crate::service::{FrameError, ServiceArgs};
use crate::stats::Histogram;
use crate::time::now_ns;
use crate::transport::{
    ApplyLimits, Backpressure, Frame, FrameInput, FrameOutput, TransportError, Wake, STATS_LIMITS,
};
use gcnloc_contract::messages::{ServiceState, StatsMessage};
use gcnloc_contract::topics::{Namespace, Topic};
// The signal flag and the pipeline's nodes live in modules of their own (transport and
// service need them too); re-exported here, where services look for them.
pub use crate::nodes::{
    alive_nodes, create_node, release_namespace, release_service_namespace, AliveNode,
    ReleaseOnDrop,
};
pub use crate::signals::{install_signal_handler, termination_requested, termination_signal};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

fn stats_factory(
    node: &Node<ipc::Service>,
    ns: &Namespace,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, StatsMessage, ()>,
    TransportError,
> {
    let name = ns.service_name(Topic::Stats);
    let topic_err = |reason: String| TransportError::Topic {
        topic: name.clone(),
        reason,
    };
    let sn = ServiceName::new(&name).map_err(|e| topic_err(format!("{e:?}")))?;
    STATS_LIMITS
        .apply(
            node.service_builder(&sn)
                .publish_subscribe::<StatsMessage>(),
        )
        .open_or_create()
        .map_err(|e| topic_err(format!("{e:?}")))
}

/// Reads the `stats` topic (the launcher, `gcnloc` tools, tests).
pub struct StatsReader {
    subscriber: Subscriber<ipc::Service, StatsMessage, ()>,
    topic: String,
}

impl StatsReader {
    pub fn open(node: &Node<ipc::Service>, ns: &Namespace) -> Result<Self, TransportError> {
        let topic = ns.service_name(Topic::Stats);
        let subscriber = stats_factory(node, ns)?
            .subscriber_builder()
            .buffer_size(STATS_LIMITS.subscriber_buffer)
            .create()
            .map_err(|e| TransportError::Port {
                port: "subscriber",
                topic: topic.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self { subscriber, topic })
    }

    /// Every stats message waiting now.
    pub fn drain(&self) -> Result<Vec<StatsMessage>, TransportError> {
        let mut out = Vec::new();
        loop {
            match self.subscriber.receive() {
                Ok(Some(s)) => out.push(*s.payload()),
                Ok(None) => return Ok(out),
                Err(e) => {
                    return Err(TransportError::Receive {
                        topic: self.topic.clone(),
                        reason: format!("{e:?}"),
                    })
                }
            }
        }
    }
}

/// How often a service reports on the `stats` topic.
pub const STATS_PERIOD: Duration = Duration::from_secs(1);

/// What a service binary holds for its whole life: the node, its identity, its stats.
pub struct ServiceRuntime {
    node: Node<ipc::Service>,
    ns: Namespace,
    wake: Wake,
    stats: Publisher<ipc::Service, StatsMessage, ()>,
    msg: StatsMessage,
    window: Histogram,
    total: Histogram,
    window_start: Instant,
    window_processed: u64,
    own_dropped: u64,
    /// Inputs this service itself found unusable (its inputs add the foreign frames they
    /// refused).
    own_skipped: u64,
    /// Held back by a peer ([`ServiceRuntime::set_waiting`]).
    waiting: bool,
}

/// Set to `1` by the launcher for an entry with `lock_memory = true`: the service locks its
/// memory in RAM (`mlockall`, current and future pages) as it starts.
pub const LOCK_MEMORY_ENV: &str = "GCNLOC_LOCK_MEMORY";

impl ServiceRuntime {
    /// Installs the signal handler, creates the node `<service>-<instance>` (cleaning up dead
    /// nodes of the pipeline) and the stats publisher.
    pub fn start(service: &str, instance: u32, ns: &Namespace) -> Result<Self, TransportError> {
        install_signal_handler();
        if std::env::var_os(LOCK_MEMORY_ENV).is_some_and(|v| v == "1") {
            // SAFETY: mlockall(2) has no memory-safety preconditions.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                return Err(TransportError::Node {
                    node: format!("{service}-{instance}"),
                    reason: format!(
                        "lock_memory: mlockall failed ({}): RLIMIT_MEMLOCK too small, no \
                         CAP_IPC_LOCK",
                        std::io::Error::last_os_error()
                    ),
                });
            }
        }
        crate::nodes::set_service_namespace(ns);
        let node = create_node(&format!("{service}-{instance}"), ns)?;
        let stats = stats_factory(&node, ns)?
            .publisher_builder()
            .create()
            .map_err(|e| TransportError::Port {
                port: "publisher",
                topic: ns.service_name(Topic::Stats),
                reason: format!("{e:?}"),
            })?;
        let mut msg = StatsMessage::default();
        msg.set_service_name(service);
        msg.instance = instance;
        msg.pid = std::process::id();
        msg.last_frame_id = u64::MAX;
        Ok(Self {
            node,
            ns: ns.clone(),
            wake: Wake::from_env(),
            stats,
            msg,
            window: Histogram::default(),
            total: Histogram::default(),
            window_start: Instant::now(),
            window_processed: 0,
            own_dropped: 0,
            own_skipped: 0,
            waiting: false,
        })
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    pub fn namespace(&self) -> &Namespace {
        &self.ns
    }

    pub fn frame_output(
        &self,
        topic: Topic,
        frame_bytes: usize,
        backpressure: Backpressure,
    ) -> Result<FrameOutput, TransportError> {
        FrameOutput::open(
            &self.node,
            &self.ns,
            topic,
            frame_bytes,
            backpressure,
            self.wake,
        )
    }

    pub fn frame_input(&self, topic: Topic) -> Result<FrameInput, TransportError> {
        FrameInput::open(&self.node, &self.ns, topic, self.wake)
    }

    /// Opens the input `port` declares, with its policy toward writers.
    pub fn input(
        &self,
        port: &gcnloc_contract::dataflow::Port,
    ) -> Result<FrameInput, TransportError> {
        FrameInput::open_with(&self.node, &self.ns, port.topic, port.policy, self.wake)
    }

    /// A reader of each of `ports`, their subscribers made one after the other
    /// ([`FrameInput::open_many`]: a reader of many topics joining a running pipeline).
    pub fn inputs(
        &self,
        ports: &[gcnloc_contract::dataflow::Port],
    ) -> Result<Vec<FrameInput>, TransportError> {
        let topics: Vec<_> = ports.iter().map(|p| (p.topic, p.policy)).collect();
        FrameInput::open_many(&self.node, &self.ns, &topics, self.wake)
    }

    /// The services of each of `ports`, opened, their readers not made yet
    /// ([`FrameInput::open_services`]).
    pub fn input_services(
        &self,
        ports: &[gcnloc_contract::dataflow::Port],
    ) -> Result<Vec<crate::transport::TopicServices>, TransportError> {
        let topics: Vec<_> = ports.iter().map(|p| (p.topic, p.policy)).collect();
        FrameInput::open_services(&self.node, &self.ns, &topics, self.wake)
    }

    /// False once a stop was requested.
    pub fn keep_running(&self) -> bool {
        !termination_requested()
    }

    /// The longest a loop should block before it checks for a stop request and reports.
    pub fn poll_interval(&self) -> Duration {
        Duration::from_millis(100)
    }

    /// Records one processed input that started at `started`.
    pub fn processed(&mut self, started: Instant, frame_id: u64) {
        let d = started.elapsed();
        self.window.record(d);
        self.total.record(d);
        self.msg.processed += 1;
        self.window_processed += 1;
        self.msg.last_frame_id = frame_id;
    }

    /// Records one published output.
    pub fn published(&mut self, frame_id: u64) {
        self.msg.published += 1;
        self.msg.last_frame_id = frame_id;
    }

    /// Records an input that was read but unusable (the caller logs why).
    pub fn skipped(&mut self) {
        self.own_skipped += 1;
        self.msg.skipped += 1;
    }

    /// Records inputs lost outside any [`FrameInput`] (e.g. a live source that fell behind).
    pub fn dropped(&mut self, n: u64) {
        self.own_dropped += n;
    }

    /// How many times a source reopened its lost camera or stream.
    pub fn set_reopened(&mut self, times: u32) {
        self.msg.reopened = times;
    }

    /// Progress of a finite job; `total` 0 when unknown or endless.
    pub fn set_progress(&mut self, done: u64, total: u64) {
        self.msg.progress_done = done;
        self.msg.progress_total = total;
    }

    /// Says the service is ready (ports open): the launcher waits for this.
    pub fn ready(&mut self) -> Result<(), TransportError> {
        self.report(ServiceState::Ready, &[])
    }

    /// Whether the service is held back by a peer that is not there or takes nothing (a
    /// bridge out whose far host has not joined): its reports say `Waiting` instead of
    /// `Ready` from the next one on, and the launcher does not call the services that write
    /// to it stalled.
    pub fn set_waiting(&mut self, waiting: bool) {
        self.waiting = waiting;
    }

    /// Publishes the stats message if a period has passed since the last one.
    pub fn tick(&mut self, inputs: &[&FrameInput]) -> Result<(), TransportError> {
        if self.window_start.elapsed() >= STATS_PERIOD {
            let state = match self.waiting {
                true => ServiceState::Waiting,
                false => ServiceState::Ready,
            };
            self.report(state, inputs)?;
        }
        Ok(())
    }

    /// Publishes the last stats message: `Finished` (input complete) or `Stopping`.
    pub fn finish(
        &mut self,
        state: ServiceState,
        inputs: &[&FrameInput],
    ) -> Result<(), TransportError> {
        self.report(state, inputs)
    }

    /// The stats message as it would be published now.
    pub fn snapshot(&self) -> StatsMessage {
        self.msg
    }

    fn report(
        &mut self,
        state: ServiceState,
        inputs: &[&FrameInput],
    ) -> Result<(), TransportError> {
        let m = &mut self.msg;
        m.state = state as u32;
        // Gaps counted by the inputs, plus what the service counted itself.
        m.dropped = self.own_dropped + inputs.iter().map(|i| i.dropped()).sum::<u64>();
        m.queue_depth = inputs.iter().map(|i| i.queue_depth()).sum();
        // Frames refused as foreign are inputs read but unusable too.
        m.skipped = self.own_skipped + inputs.iter().map(|i| i.refused()).sum::<u64>();
        let secs = self.window_start.elapsed().as_secs_f64().max(1e-9);
        m.window_rate_hz = (self.window_processed as f64 / secs) as f32;
        m.window_p50_us = self.window.quantile_us(0.5) as f32;
        m.window_p99_us = self.window.quantile_us(0.99) as f32;
        m.total_p50_us = self.total.quantile_us(0.5) as f32;
        m.total_p99_us = self.total.quantile_us(0.99) as f32;
        m.stamp_ns = now_ns();
        self.stats.send_copy(*m).map_err(|e| TransportError::Send {
            topic: self.ns.service_name(Topic::Stats),
            reason: format!("{e:?}"),
        })?;
        self.window.clear();
        self.window_processed = 0;
        self.window_start = Instant::now();
        Ok(())
    }
}

/// The life of a filter service once its ports are open: says it is ready, then hands every
/// frame of `input` that this instance takes (frame id mod N, see [`ServiceArgs::takes`]) to
/// `process`, which publishes its outputs. A frame `process` rejects is logged with the
/// reason and counted as skipped; the loop goes on until a stop request.
pub fn run_filter<F>(
    rt: &mut ServiceRuntime,
    input: &mut FrameInput,
    share: &ServiceArgs,
    binary: &str,
    mut process: F,
) -> Result<(), TransportError>
where
    F: FnMut(&Frame) -> Result<(), FrameError>,
{
    rt.ready()?;
    while rt.keep_running() {
        if let Some(frame) = input.next(rt.poll_interval())? {
            let id = frame.header().frame_id;
            if share.takes(id) {
                let started = Instant::now();
                match process(&frame) {
                    Ok(()) => {
                        rt.processed(started, id);
                        rt.published(id);
                    }
                    Err(e) => {
                        eprintln!("{binary}: skipping frame {id}: {e}");
                        rt.skipped();
                    }
                }
            }
        }
        rt.tick(&[input])?;
    }
    rt.finish(ServiceState::Stopping, &[input])
}

/// [`run_filter`] for a filter of two images per frame (a stereo pair): frames of `first` and
/// `second` are matched by frame id (both come in id order from one publisher); a frame
/// whose partner never comes is logged and counted as skipped.
pub fn run_pair_filter<F>(
    rt: &mut ServiceRuntime,
    first: &mut FrameInput,
    second: &mut FrameInput,
    share: &ServiceArgs,
    binary: &str,
    mut process: F,
) -> Result<(), TransportError>
where
    F: FnMut(&Frame, &Frame) -> Result<(), FrameError>,
{
    rt.ready()?;
    let half = rt.poll_interval() / 2;
    let (mut a, mut b): (Option<Frame>, Option<Frame>) = (None, None);
    while rt.keep_running() {
        if a.is_none() {
            a = first.next(half)?;
        }
        if b.is_none() {
            b = second.next(half)?;
        }
        if let (Some(fa), Some(fb)) = (&a, &b) {
            let (ia, ib) = (fa.header().frame_id, fb.header().frame_id);
            if ia == ib {
                if share.takes(ia) {
                    let started = Instant::now();
                    match process(fa, fb) {
                        Ok(()) => {
                            rt.processed(started, ia);
                            rt.published(ia);
                        }
                        Err(e) => {
                            eprintln!("{binary}: skipping frame {ia}: {e}");
                            rt.skipped();
                        }
                    }
                }
                (a, b) = (None, None);
            } else {
                let (lonely, topic) = if ia < ib {
                    (ia, first.topic().to_string())
                } else {
                    (ib, second.topic().to_string())
                };
                if share.takes(lonely) {
                    eprintln!(
                        "{binary}: skipping frame {lonely}: it came on {topic} without its pair"
                    );
                    rt.skipped();
                }
                if ia < ib {
                    a = None;
                } else {
                    b = None;
                }
            }
        }
        rt.tick(&[first, second])?;
    }
    rt.finish(ServiceState::Stopping, &[first, second])
}
