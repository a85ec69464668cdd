//! Zero-copy frame transport over iceoryx2: topics with explicit limits, publishers that
//! loan a sample and let the caller write pixels in place, subscribers that wake with a short
//! spin before parking on an event.
//!
//! # Waking up
//! A subscriber parked on an iceoryx2 event costs nothing while idle but pays the kernel's
//! wake-up (36–51 µs per hop measured on this machine type); a spinning one answers in a few
//! µs but burns a core. [`Wake::Hybrid`] gets both: the publisher *announces* a frame on the
//! event when it loans the sample, before it writes the pixels; the subscriber wakes during
//! the write and spins for at most `spin` until the sample arrives, then parks again. When
//! the write takes longer than the wake-up, the send → receive latency is the spinning one.
//! A second notification after `send()` wakes a subscriber whose spin ran out first. A
//! subscriber spins only when it has seen more announcements than sends, so stale
//! notifications of frames it already has never make it spin; while idle it is parked.
//!
//! Why one file of ~1,000 lines (and its tests): it is the only place that touches iceoryx2's
//! ports, and what is in it must agree with itself — the limits each port is opened with, the
//! backpressure of a writer and the lossy readers it skips, the wake-up protocol between a
//! publisher's notifications and a subscriber's spin. Split, each half would hold the other's
//! invariants.

use gcnloc_contract::fail::{Classify, Kind};
pub use gcnloc_contract::limits::{
    TopicLimits, EVENT_ANNOUNCE, EVENT_SENT, FRAME_LIMITS, STATS_LIMITS,
};
use gcnloc_contract::messages::FrameHeader;
use gcnloc_contract::topics::{Namespace, Topic};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::BackpressureAction;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use std::cell::Cell;
use std::collections::VecDeque;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::{Duration, Instant};

/// An iceoryx2 operation that failed, naming the topic it failed on.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("cannot create the iceoryx2 node `{node}`: {reason}")]
    Node { node: String, reason: String },
    #[error("cannot open or create topic `{topic}`: {reason}")]
    Topic { topic: String, reason: String },
    #[error("cannot create a {port} on topic `{topic}`: {reason}")]
    Port {
        port: &'static str,
        topic: String,
        reason: String,
    },
    #[error("cannot loan a {bytes}-byte sample on topic `{topic}`: {reason}")]
    Loan {
        topic: String,
        bytes: usize,
        reason: String,
    },
    #[error("cannot send on topic `{topic}`: {reason}")]
    Send { topic: String, reason: String },
    #[error("cannot receive on topic `{topic}`: {reason}")]
    Receive { topic: String, reason: String },
}

impl TransportError {
    /// A topic already has as many readers, writers or processes as its limits allow: a
    /// configuration error (too many instances), which a restart cannot mend.
    pub fn is_over_a_limit(&self) -> bool {
        match self {
            TransportError::Topic { reason, .. } | TransportError::Port { reason, .. } => {
                reason.contains("ExceedsMaxSupported") || reason.contains("ExceedsMaxNumberOf")
            }
            _ => false,
        }
    }

    /// A topic exists with other types, limits or messaging pattern than gcnloc opens it with
    /// (another program created it first): a configuration error, which a restart cannot
    /// mend.
    pub fn is_incompatible(&self) -> bool {
        match self {
            TransportError::Topic { reason, .. } => {
                reason.contains("Incompatible") || reason.contains("DoesNotSupportRequested")
            }
            _ => false,
        }
    }
}

/// A transport failure (shared memory, the OS) is worth a restart; a topic that cannot be
/// opened as asked (over its limits, or made by another program with other types) is not:
/// it is said as bad input, with what to do.
impl Classify for TransportError {
    fn kind(&self) -> Kind {
        match self.hint() {
            Some(_) => Kind::BadInput,
            None => Kind::Failed,
        }
    }

    fn hint(&self) -> Option<&'static str> {
        if self.is_over_a_limit() {
            return Some(
                "the topic's limits are in shared/contract/src/limits.rs (FRAME_LIMITS); run \
                 fewer instances",
            );
        }
        if self.is_incompatible() {
            return Some(
                "the topic exists with other types or limits than gcnloc's (did another \
                 program create it first?); `gcnloc protocol --json` lists what every topic \
                 must be opened with",
            );
        }
        None
    }
}

fn reason(e: impl Debug) -> String {
    format!("{e:?}")
}

/// The iceoryx2 configuration of one pipeline, set in code (never looked up from the working
/// directory, where a stray `config/iceoryx2.toml` would silently change the file prefix).
/// Shared-memory files are prefixed `gcnloc_<namespace>_`, so the files of one pipeline can
/// be found, counted and cleaned apart from any other.
pub fn iceoryx_config(ns: &Namespace) -> Config {
    let mut config = Config::default();
    let prefix = file_prefix(ns);
    // A namespace is checked to be [A-Za-z0-9_-]{1,32}, which is a valid file name.
    if let Ok(p) = FileName::new(prefix.as_bytes()) {
        config.global.prefix = p;
    }
    // Every process of a pipeline removes what dead processes left behind when it starts.
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config
}

/// The prefix of every shared-memory file of the pipeline `ns` (in /dev/shm and the iceoryx2
/// directory under /tmp).
pub fn file_prefix(ns: &Namespace) -> String {
    format!("gcnloc_{}_", ns.as_str())
}

/// Sets a topic's limits (the contract's [`TopicLimits`]) on an iceoryx2 builder.
pub trait ApplyLimits {
    /// Sets these limits on a publish-subscribe service builder.
    fn apply<P, H>(
        &self,
        b: PubSubBuilder<P, H, ipc::Service>,
    ) -> PubSubBuilder<P, H, ipc::Service>
    where
        P: Debug + iceoryx2::prelude::IceoryxSend + ?Sized,
        H: Debug + ZeroCopySend;
}

impl ApplyLimits for TopicLimits {
    fn apply<P, H>(&self, b: PubSubBuilder<P, H, ipc::Service>) -> PubSubBuilder<P, H, ipc::Service>
    where
        P: Debug + iceoryx2::prelude::IceoryxSend + ?Sized,
        H: Debug + ZeroCopySend,
    {
        b.max_publishers(self.max_publishers)
            .max_subscribers(self.max_subscribers)
            .max_nodes(self.max_nodes)
            .subscriber_max_buffer_size(self.subscriber_buffer)
            .subscriber_max_borrowed_samples(self.subscriber_max_borrowed)
            .history_size(self.history)
            .enable_safe_overflow(self.safe_overflow)
    }
}

/// How a publisher treats a reader whose buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backpressure {
    /// Wait until the reader has room: nothing is lost, the slowest reader sets the pace
    /// (offline replays, map building).
    Block,
    /// Give the reader nothing this time: the reader counts the gap in frame ids as dropped
    /// (a live camera that must not wait).
    Discard,
}

/// How a subscriber waits for the next sample (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Park on the event until notified.
    Park,
    /// Poll without sleeping: lowest latency, one core busy all the time.
    Spin,
    /// Publisher announces at loan; subscriber spins at most `spin` after a wake-up, then parks.
    Hybrid { spin: Duration },
}

impl Wake {
    pub const DEFAULT: Wake = Wake::Hybrid {
        spin: Duration::from_millis(2),
    };

    /// The wake mode from `GCNLOC_WAKE` (`park`, `spin`, `hybrid` or `hybrid:<µs>`), else the
    /// default. Invalid values fall back to the default with a warning on stderr.
    pub fn from_env() -> Wake {
        match std::env::var("GCNLOC_WAKE") {
            Ok(v) => v.parse().unwrap_or_else(|e| {
                eprintln!("GCNLOC_WAKE: {e}; using {:?}", Wake::DEFAULT);
                Wake::DEFAULT
            }),
            Err(_) => Wake::DEFAULT,
        }
    }

    fn announces(self) -> bool {
        matches!(self, Wake::Hybrid { .. })
    }
}

impl FromStr for Wake {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "park" => Ok(Wake::Park),
            "spin" => Ok(Wake::Spin),
            "hybrid" => Ok(Wake::DEFAULT),
            _ => match s.strip_prefix("hybrid:").map(str::parse::<u64>) {
                Some(Ok(us)) => Ok(Wake::Hybrid {
                    spin: Duration::from_micros(us),
                }),
                _ => Err(format!(
                    "unknown wake mode {s:?} (use park, spin, hybrid or hybrid:<µs>)"
                )),
            },
        }
    }
}

/// How long a blocking publisher that was asked to stop still waits for a full reader: the
/// launcher stops a pipeline once its monitor has seen the last frame, and a reader that is
/// draining its input (a bridge out forwarding the end of a run) still takes it.
const STOP_DELIVERY_GRACE: Duration = Duration::from_secs(1);

/// How long a blocking publisher lets the readers already there attach when it opens, before
/// its first frame. 50 ms was too short on a loaded 2-core machine (a depth service busy with
/// its model start lost its first frames in a test run).
const READER_ATTACH_GRACE: Duration = Duration::from_millis(200);

const ANNOUNCE: EventId = EventId::new(EVENT_ANNOUNCE);
const SENT: EventId = EventId::new(EVENT_SENT);

type FramePorts = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    ipc::Service,
    [u8],
    FrameHeader,
>;
type EventPorts = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
type FramePublisher = Publisher<ipc::Service, [u8], FrameHeader>;
type FrameSubscriber = Subscriber<ipc::Service, [u8], FrameHeader>;
type FrameSample = Sample<ipc::Service, [u8], FrameHeader>;

fn service_name(ns: &Namespace, topic: Topic) -> Result<(String, ServiceName), TransportError> {
    let name = ns.service_name(topic);
    let sn = ServiceName::new(&name).map_err(|e| TransportError::Topic {
        topic: name.clone(),
        reason: reason(e),
    })?;
    Ok((name, sn))
}

fn frame_ports(
    node: &Node<ipc::Service>,
    ns: &Namespace,
    topic: Topic,
) -> Result<(String, FramePorts, EventPorts), TransportError> {
    let (name, sn) = service_name(ns, topic)?;
    let l = FRAME_LIMITS;
    let data = l
        .apply(
            node.service_builder(&sn)
                .publish_subscribe::<[u8]>()
                .user_header::<FrameHeader>(),
        )
        .open_or_create()
        .map_err(|e| TransportError::Topic {
            topic: name.clone(),
            reason: reason(e),
        })?;
    let event = node
        .service_builder(&sn)
        .event()
        .event_id_max_value(SENT.as_value())
        .max_notifiers(l.max_publishers)
        .max_listeners(l.max_subscribers)
        .max_nodes(l.max_nodes)
        .open_or_create()
        .map_err(|e| TransportError::Topic {
            topic: format!("{name} (event)"),
            reason: reason(e),
        })?;
    Ok((name, data, event))
}

/// How many publishers a frame topic has now (the launcher's readiness test for an outside
/// program that sends no stats).
pub fn frame_publishers(
    node: &Node<ipc::Service>,
    ns: &Namespace,
    topic: Topic,
) -> Result<usize, TransportError> {
    use iceoryx2::service::port_factory::PortFactory as _;
    let (_, data, _) = frame_ports(node, ns, topic)?;
    Ok(data.dynamic_config().number_of_publishers())
}

/// How many readers of a frame topic can hold its writers back now: its subscribers but the
/// lossy ones (the launcher's test for a reader outside the pipeline).
pub fn blocking_readers(
    node: &Node<ipc::Service>,
    ns: &Namespace,
    topic: Topic,
) -> Result<usize, TransportError> {
    use iceoryx2::service::port_factory::PortFactory as _;
    let (_, data, _) = frame_ports(node, ns, topic)?;
    let mut n = 0;
    data.dynamic_config().list_subscribers(|d| {
        n += (d.subscriber_name.as_str() != LOSSY_READER) as usize;
        CallbackProgression::Continue
    });
    Ok(n)
}

/// Pixels of the frame size an image output is first sized for (the paper's 1080 × 800
/// RobotCar frames); a larger frame grows the segment on demand.
pub const EXPECTED_FRAME_PIXELS: usize = gcnloc_contract::messages::CAMERA_WIDTH as usize
    * gcnloc_contract::messages::CAMERA_HEIGHT as usize;

/// The payload size an output of `topic` is first sized for, when the frames are not known
/// yet (a replay, a bridge): three bytes a pixel for colour images, one otherwise.
pub fn expected_frame_bytes(topic: Topic) -> usize {
    match topic {
        Topic::FrameRgb | Topic::FrameSegment => EXPECTED_FRAME_PIXELS * 3,
        _ => EXPECTED_FRAME_PIXELS,
    }
}

/// The port name a lossy reader gives its subscriber ([`Policy::Lossy`]): blocking writers
/// skip it when it is full instead of waiting (outside programs name theirs the same).
///
/// [`Policy::Lossy`]: gcnloc_contract::dataflow::Policy::Lossy
pub const LOSSY_READER: &str = "lossy";

/// Which readers of a topic are lossy, found by their port name when one is full (cached:
/// a subscriber's id is never reused).
struct LossyReaders {
    ports: FramePorts,
    known: std::sync::Mutex<Vec<(u128, bool)>>,
}

impl LossyReaders {
    fn is_lossy(&self, subscriber: u128) -> bool {
        use iceoryx2::service::port_factory::PortFactory as _;
        let Ok(mut known) = self.known.lock() else {
            return false;
        };
        if let Some(&(_, lossy)) = known.iter().find(|(id, _)| *id == subscriber) {
            return lossy;
        }
        let mut lossy = false;
        self.ports.dynamic_config().list_subscribers(|d| {
            let id = d.subscriber_id.value();
            let is = d.subscriber_name.as_str() == LOSSY_READER;
            if !known.iter().any(|(k, _)| *k == id) {
                known.push((id, is));
            }
            lossy |= id == subscriber && is;
            iceoryx2::prelude::CallbackProgression::Continue
        });
        lossy
    }
}

/// Publishes image frames on one topic.
pub struct FrameOutput {
    topic: String,
    data: FramePorts,
    publisher: FramePublisher,
    backpressure: Backpressure,
    known_readers: Cell<usize>,
    notifier: Notifier<ipc::Service>,
    wake: Wake,
    published: Cell<u64>,
    id_stride: u32,
    flags: u32,
}

impl FrameOutput {
    /// Opens (or creates) `topic` and a publisher on it. `frame_bytes` is the expected payload
    /// size; larger frames still work (the segment grows by powers of two).
    pub fn open(
        node: &Node<ipc::Service>,
        ns: &Namespace,
        topic: Topic,
        frame_bytes: usize,
        backpressure: Backpressure,
        wake: Wake,
    ) -> Result<Self, TransportError> {
        let (name, data, event) = frame_ports(node, ns, topic)?;
        let port_err = |port, e| TransportError::Port {
            port,
            topic: name.clone(),
            reason: reason(e),
        };
        let builder = data
            .publisher_builder()
            .initial_max_slice_len(frame_bytes.max(1))
            // Frame sizes are known only at run time (a dataset's first image); grow on demand.
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            // One frame being written, one more so a filter can start the next before the
            // previous is sent.
            .max_loaned_samples(2);
        let publisher = match backpressure {
            Backpressure::Discard => builder
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .create(),
            Backpressure::Block => {
                let lossy = LossyReaders {
                    ports: frame_ports(node, ns, topic)?.1,
                    known: std::sync::Mutex::new(Vec::new()),
                };
                builder
                    .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                    // While a reader is full, keep retrying, and stop burning the core after
                    // the first millisecond. A stop request gives the reader a moment more (a
                    // draining reader takes the last frames of a run) before the frame is let
                    // go. A lossy reader (a viewer) is skipped: it never holds anyone back.
                    .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                        let stopping = crate::signals::termination_requested()
                            && info.elapsed_time > STOP_DELIVERY_GRACE;
                        if stopping || lossy.is_lossy(info.receiver_port_id) {
                            return BackpressureAction::DiscardData;
                        }
                        if info.elapsed_time > Duration::from_millis(1) {
                            std::thread::sleep(Duration::from_micros(100));
                        }
                        BackpressureAction::Retry
                    })
                    .create()
            }
        }
        .map_err(|e| port_err("publisher", reason(e)))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", reason(e)))?;
        let output = Self {
            topic: name,
            data,
            publisher,
            backpressure,
            known_readers: Cell::new(0),
            notifier,
            wake,
            published: Cell::new(0),
            id_stride: 1,
            flags: 0,
        };
        // Readers already there are let attach now, before the service says it is ready,
        // rather than on its first frame (where the wait made a live source's next frames
        // overflow this service's input: frames 3–4 lost on every `--rate` run).
        if backpressure == Backpressure::Block {
            output.connect_new_readers(true);
        }
        Ok(output)
    }

    /// For instance i of a stage scaled out to `instances` processes: the frame ids it sends
    /// step by `instances`, which every header says (readers count gaps per publisher).
    pub fn with_id_stride(mut self, instances: u32) -> Self {
        self.id_stride = instances.max(1);
        self
    }

    /// Its ids are not consecutive (graphs, known by their last frame): every header says
    /// so, and readers count no gaps in them.
    pub fn with_sparse_ids(mut self) -> Self {
        self.flags |= FrameHeader::SPARSE_IDS;
        self
    }

    /// Loans a sample of `header.payload_bytes()` bytes to be written in place, and announces
    /// it to parked readers (in [`Wake::Hybrid`]).
    pub fn loan(&self, header: FrameHeader) -> Result<FrameLoan<'_>, TransportError> {
        let bytes = self.payload_bytes(&header)?;
        self.loan_filled(header, bytes, Fill::Zeroed)
    }

    /// A sample for `header`'s payload that the caller overwrites in full before it sends
    /// it (a decoded image, a filter's output, a copy of a payload): it is not zeroed first,
    /// which was a pass over every frame (65 µs per 1080×800×3 frame, release build, the
    /// 2-core VM). Its bytes are an earlier sample's until written. In a debug build (the
    /// tests) they are set to 0xA5 instead, so that a writer that leaves a byte alone shows
    /// in what its readers get.
    pub fn loan_overwrite(&self, header: FrameHeader) -> Result<FrameLoan<'_>, TransportError> {
        let bytes = self.payload_bytes(&header)?;
        self.loan_filled(header, bytes, Fill::Overwrite)
    }

    fn payload_bytes(&self, header: &FrameHeader) -> Result<usize, TransportError> {
        header.payload_bytes().map_err(|e| TransportError::Loan {
            topic: self.topic.clone(),
            bytes: 0,
            reason: e.to_string(),
        })
    }

    /// A sample of `bytes` payload bytes, zeroed (see [`FrameOutput::loan`]).
    pub fn loan_bytes(
        &self,
        header: FrameHeader,
        bytes: usize,
    ) -> Result<FrameLoan<'_>, TransportError> {
        self.loan_filled(header, bytes, Fill::Zeroed)
    }

    /// A sample of `bytes` payload bytes that the caller overwrites in full (see
    /// [`FrameOutput::loan_overwrite`]).
    pub fn loan_bytes_overwrite(
        &self,
        header: FrameHeader,
        bytes: usize,
    ) -> Result<FrameLoan<'_>, TransportError> {
        self.loan_filled(header, bytes, Fill::Overwrite)
    }

    fn loan_filled(
        &self,
        header: FrameHeader,
        bytes: usize,
        fill: Fill,
    ) -> Result<FrameLoan<'_>, TransportError> {
        if self.backpressure == Backpressure::Block {
            self.connect_new_readers(false);
        }
        let mut sample =
            self.publisher
                .loan_slice_uninit(bytes)
                .map_err(|e| TransportError::Loan {
                    topic: self.topic.clone(),
                    bytes,
                    reason: reason(e),
                })?;
        // The binding types a loaned payload as uninitialised; a reused one holds an old
        // frame. A writer that may leave bytes alone gets zeros; one that overwrites every
        // byte gets the memory as it is (see `FrameLoan::pixels_mut` for why its bytes are
        // initialised), poisoned in debug builds.
        let set = match fill {
            Fill::Zeroed => Some(0u8),
            Fill::Overwrite if cfg!(debug_assertions) => Some(0xA5),
            Fill::Overwrite => None,
        };
        if let Some(v) = set {
            for b in sample.payload_mut() {
                b.write(v);
            }
        }
        *sample.user_header_mut() = FrameHeader {
            id_stride: self.id_stride,
            publisher_pid: std::process::id(),
            flags: header.flags | self.flags,
            ..header
        };
        if self.wake.announces() {
            // A failed wake-up only costs latency: the notification after send follows.
            let _ = self.notifier.notify_with_custom_event_id(ANNOUNCE);
        }
        Ok(FrameLoan {
            sample,
            output: self,
        })
    }

    /// Connects readers that joined since the last frame and wakes them, so that they attach
    /// (iceoryx2 0.10 delivers into a new connection before its reader has attached, and
    /// once that buffer is full a *blocking* send drops the sample for the unattached reader
    /// instead of waiting: measured, a parked canny lost frames 2–8 of a fast replay). Only
    /// when the output opens does the writer wait for them ([`READER_ATTACH_GRACE`]), before
    /// its first frame, for the pipeline's readers that opened first and attach on their next
    /// receive. A reader that joins a running writer (a viewer, a recorder, a restarted
    /// service) attaches itself as it opens ([`FrameInput::open_with`]): the writer never
    /// sleeps for it (a 200 ms sleep per joining reader cost a paced run 11–18 frames a topic).
    fn connect_new_readers(&self, grace: bool) {
        let readers = self.data.dynamic_config().number_of_subscribers();
        if readers > self.known_readers.get() {
            let _ = self.publisher.update_connections();
            let _ = self.notifier.notify_with_custom_event_id(SENT);
            if grace {
                std::thread::sleep(READER_ATTACH_GRACE);
            }
        }
        self.known_readers.set(readers);
    }

    /// Frames sent so far.
    pub fn published(&self) -> u64 {
        self.published.get()
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A loaned sample: write the pixels with [`FrameLoan::pixels_mut`], then [`FrameLoan::send`].
/// Dropping it without sending returns the memory to the publisher.
/// How a loaned payload starts (see [`FrameOutput::loan_overwrite`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fill {
    Zeroed,
    Overwrite,
}

pub struct FrameLoan<'a> {
    sample: SampleMutUninit<ipc::Service, [MaybeUninit<u8>], FrameHeader>,
    output: &'a FrameOutput,
}

impl FrameLoan<'_> {
    pub fn header_mut(&mut self) -> &mut FrameHeader {
        self.sample.user_header_mut()
    }

    /// The payload bytes, in shared memory: zeros ([`FrameOutput::loan`]), or an earlier
    /// sample's bytes that the writer overwrites ([`FrameOutput::loan_overwrite`]).
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        let p = self.sample.payload_mut();
        // SAFETY: a zeroed loan's bytes were all written when it was loaned. An overwrite
        // loan's were not, but they are still initialised `u8`s: the payload lies in the
        // topic's data segment, a file mapped into this process (its pages zero-filled by the
        // kernel when made), whose bytes are only ever written with whole bytes — by loans
        // like this one, each zeroed or overwritten in full before it is sent — never made
        // uninitialised by Rust code; the binding's MaybeUninit is its conservative type for
        // memory it did not fill itself.
        unsafe { std::slice::from_raw_parts_mut(p.as_mut_ptr().cast::<u8>(), p.len()) }
    }

    /// Sends the sample to every reader and wakes parked readers. Returns how many readers got
    /// it.
    pub fn send(self) -> Result<usize, TransportError> {
        // SAFETY: every byte is an initialised `u8` (see `pixels_mut`).
        let sample = unsafe { self.sample.assume_init() };
        let n = sample.send().map_err(|e| TransportError::Send {
            topic: self.output.topic.clone(),
            reason: reason(e),
        })?;
        self.output.published.set(self.output.published.get() + 1);
        if self.output.wake != Wake::Spin {
            let _ = self.output.notifier.notify_with_custom_event_id(SENT);
        }
        Ok(n)
    }
}

/// A received frame, still in shared memory.
pub struct Frame {
    sample: FrameSample,
}

/// A received frame whose payload does not match its header.
#[derive(Debug, thiserror::Error)]
pub enum BadFrame {
    #[error(transparent)]
    Field(#[from] gcnloc_contract::messages::BadField),
    #[error("frame {frame_id}: carries {found:?} pixels, expected {expected:?}")]
    Format {
        frame_id: u64,
        found: gcnloc_contract::messages::PixelFormat,
        expected: gcnloc_contract::messages::PixelFormat,
    },
    #[error(
        "frame {frame_id}: header says {expected} bytes ({width}x{height}), payload has {actual}"
    )]
    Size {
        frame_id: u64,
        width: u32,
        height: u32,
        expected: usize,
        actual: usize,
    },
}

impl Frame {
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The pixel bytes, if the frame has `format` (and its size matches).
    pub fn pixels_as(
        &self,
        format: gcnloc_contract::messages::PixelFormat,
    ) -> Result<&[u8], BadFrame> {
        let found = self.header().pixel_format()?;
        if found != format {
            return Err(BadFrame::Format {
                frame_id: self.header().frame_id,
                found,
                expected: format,
            });
        }
        self.pixels()
    }

    /// The values of an F32 vector (a rank vector, an image list), little endian.
    pub fn f32_values(&self) -> Result<Vec<f32>, BadFrame> {
        Ok(self
            .pixels_as(gcnloc_contract::messages::PixelFormat::F32)?
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// The pixel bytes, checked against the header's size and format.
    pub fn pixels(&self) -> Result<&[u8], BadFrame> {
        let h = self.header();
        let expected = h.payload_bytes()?;
        let data = self.sample.payload();
        if data.len() != expected {
            return Err(BadFrame::Size {
                frame_id: h.frame_id,
                width: h.width,
                height: h.height,
                expected,
                actual: data.len(),
            });
        }
        Ok(data)
    }

    /// The raw payload bytes, unchecked.
    pub fn payload(&self) -> &[u8] {
        self.sample.payload()
    }
}

/// What a reader knows of one publisher's ids.
#[derive(Debug, Default)]
struct Seen {
    last: u64,
    /// Ids skipped over recently, counted as lost until they arrive late (a stage fed by
    /// several instances can publish frames out of order).
    missing: std::collections::BTreeSet<u64>,
}

/// Skipped ids remembered per publisher for late arrivals.
const LATE_WINDOW: usize = 1024;

/// How many frames (times the id stride) a frame id may be ahead of a stream's newest one
/// beside what the capture time since allows ([`IdReach`]).
const ID_WINDOW: u64 = 4096;
/// The most frames per second of capture time any stream is taken to carry (for how far its
/// ids can move in a while).
const MAX_FRAME_RATE_HZ: u64 = 1000;

/// The change in the count of frames a publisher sent that never arrived, given the
/// publisher's id stride: positive for ids skipped over, −1 for a skipped id that arrives
/// late. Ids far behind the last one mean the publisher restarted: nothing lost.
fn gap<O: PartialEq>(seen: &mut Vec<(O, Seen)>, origin: O, id: u64, stride: u32) -> i64 {
    let stride = stride.max(1) as u64;
    let Some((_, s)) = seen.iter_mut().find(|(o, _)| *o == origin) else {
        seen.push((
            origin,
            Seen {
                last: id,
                ..Seen::default()
            },
        ));
        return 0;
    };
    if id > s.last {
        let lost = (id - s.last) / stride - 1;
        let mut skipped = s.last + stride;
        while skipped < id && s.missing.len() < LATE_WINDOW {
            s.missing.insert(skipped);
            skipped += stride;
        }
        while s.missing.len() >= LATE_WINDOW {
            s.missing.pop_first();
        }
        s.last = id;
        lost as i64
    } else if s.missing.remove(&id) {
        -1
    } else {
        // Far behind: the publisher started again from its first ids. Near: a late id from
        // before this reader's first one, or a repeat.
        if s.last - id > LATE_WINDOW as u64 * stride {
            s.last = id;
            s.missing.clear();
        }
        0
    }
}

/// How far a stream's frame ids can move: not further ahead of the newest id taken than its
/// id stride times [`ID_WINDOW`] frames, plus the frames its capture stamps say could have
/// been made since at [`MAX_FRAME_RATE_HZ`] (a bridge's link down for a while skips many
/// ids, and as much time). A far-future id (a bug, a damaged recording) is refused and moves
/// nothing: no window, no release point, no count of lost frames. Ids behind the newest are
/// the readers' to judge (a restarted writer, a late frame).
#[derive(Debug, Clone, Copy, Default)]
pub struct IdReach {
    /// The newest frame id taken and the newest capture stamp.
    newest: Option<(u64, u64)>,
}

/// A frame id further ahead than its stream can have moved ([`IdReach`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "frame {id}: {ahead} frames ahead of the newest ({newest}), more than the stream can have \
     moved ({possible} in {:.1} s of capture time)", *elapsed_ns as f64 / 1e9
)]
pub struct FarAhead {
    pub id: u64,
    pub newest: u64,
    pub ahead: u64,
    pub possible: u64,
    pub elapsed_ns: u64,
}

impl IdReach {
    /// Takes `header`'s id as the stream's newest, or refuses it (moving nothing).
    pub fn check(&mut self, header: &FrameHeader) -> Result<(), FarAhead> {
        let Some((newest, stamp)) = self.newest else {
            self.newest = Some((header.frame_id, header.stamp_ns));
            return Ok(());
        };
        if header.frame_id <= newest {
            return Ok(());
        }
        let ahead = (header.frame_id - newest) / header.id_stride.max(1) as u64;
        let elapsed_ns = header.stamp_ns.saturating_sub(stamp);
        let possible = ID_WINDOW + elapsed_ns / (1_000_000_000 / MAX_FRAME_RATE_HZ);
        if ahead > possible {
            return Err(FarAhead {
                id: header.frame_id,
                newest,
                ahead,
                possible,
                elapsed_ns,
            });
        }
        self.newest = Some((header.frame_id, header.stamp_ns.max(stamp)));
        Ok(())
    }
}

/// Reads image frames from one topic, counting the frames it never saw.
pub struct FrameInput {
    topic: String,
    subscriber: FrameSubscriber,
    listener: Listener<ipc::Service>,
    wake: Wake,
    spin_until: Option<Instant>,
    pending: VecDeque<FrameSample>,
    max_pending: usize,
    /// The last frame id from each publisher (a scaled-out stage has several).
    last_ids: Vec<(UniquePublisherId, Seen)>,
    dropped: u64,
    received: u64,
    spun: u64,
    /// When the last wait of [`FrameInput::next`] returned, in the call that returned a
    /// frame (None: it was there without a wait). For the bench's account of a hop.
    woke: Option<Instant>,
    /// The topic's name (`frame/rgb`), as the launcher's writers file has it.
    topic_name: String,
    /// The topic's ports, to find the process behind a publisher.
    ports: FramePorts,
    /// Under a launcher: who may write this topic ([`crate::writers`]).
    writers: Option<crate::writers::Writers>,
    /// Publishers looked up: whether their frames are taken, and when it was decided (a
    /// refused one is looked up again a second later: a writer restarted that instant).
    admitted: Vec<(UniquePublisherId, bool, Instant)>,
    /// Frames refused: from a process that is not the topic's declared writer, or with an
    /// id the stream cannot have ([`FrameInput::plausible`]).
    refused: u64,
    /// How many publishers the topic had at the last look.
    publishers_seen: usize,
    /// Whether frames of a publisher gone before it was looked up were refused (said once).
    unknown_refused: bool,
    /// How far the stream's ids can move.
    reach: IdReach,
    /// Publishers whose far-future ids were refused (each said once).
    far_ahead_from: Vec<UniquePublisherId>,
}

/// One topic's services, opened, with no reader yet ([`FrameInput::open_services`]).
pub struct TopicServices {
    ports: (String, FramePorts, EventPorts),
    topic: Topic,
    policy: gcnloc_contract::dataflow::Policy,
    wake: Wake,
}

impl TopicServices {
    /// The topic's reader, attached to the writers there now: from here on its buffer fills.
    pub fn reader(self) -> Result<FrameInput, TransportError> {
        FrameInput::subscribe(self.ports, self.topic, self.policy, self.wake)
    }
}

impl FrameInput {
    pub fn open(
        node: &Node<ipc::Service>,
        ns: &Namespace,
        topic: Topic,
        wake: Wake,
    ) -> Result<Self, TransportError> {
        Self::open_with(
            node,
            ns,
            topic,
            gcnloc_contract::dataflow::Policy::Block,
            wake,
        )
    }

    /// Opens `topic` as a reader of `policy`: a lossy reader is skipped by writers while it
    /// is full, and counts what it missed in [`FrameInput::dropped`].
    pub fn open_with(
        node: &Node<ipc::Service>,
        ns: &Namespace,
        topic: Topic,
        policy: gcnloc_contract::dataflow::Policy,
        wake: Wake,
    ) -> Result<Self, TransportError> {
        Self::subscribe(frame_ports(node, ns, topic)?, topic, policy, wake)
    }

    /// Opens a reader of each of `topics` (with its policy): every topic's services first,
    /// then every subscriber, one after the other. A reader of many topics that joins a
    /// running pipeline (a recorder) is connected to by each writer at its next frame, and
    /// holds two frames of a topic until it first receives: opening the services of twenty
    /// topics between two subscribers took longer than two frames of a 20 Hz camera, and the
    /// first topics' frames were lost to it.
    pub fn open_many(
        node: &Node<ipc::Service>,
        ns: &Namespace,
        topics: &[(Topic, gcnloc_contract::dataflow::Policy)],
        wake: Wake,
    ) -> Result<Vec<Self>, TransportError> {
        Self::open_services(node, ns, topics, wake)?
            .into_iter()
            .map(TopicServices::reader)
            .collect()
    }

    /// The first step of [`FrameInput::open_many`]: every topic's services opened, no reader
    /// made yet. A reader that must not lose its first frames while it makes the others (a
    /// recorder: a topic's two buffered frames last 100 ms at 20 Hz, and making twenty
    /// subscribers on a loaded 2-core machine took longer) takes what each opened reader
    /// holds before it makes the next ([`TopicServices::reader`]).
    pub fn open_services(
        node: &Node<ipc::Service>,
        ns: &Namespace,
        topics: &[(Topic, gcnloc_contract::dataflow::Policy)],
        wake: Wake,
    ) -> Result<Vec<TopicServices>, TransportError> {
        topics
            .iter()
            .map(|&(topic, policy)| {
                let ports = frame_ports(node, ns, topic)?;
                Ok(TopicServices {
                    ports,
                    topic,
                    policy,
                    wake,
                })
            })
            .collect()
    }

    fn subscribe(
        (name, data, event): (String, FramePorts, EventPorts),
        topic: Topic,
        policy: gcnloc_contract::dataflow::Policy,
        wake: Wake,
    ) -> Result<Self, TransportError> {
        let port_err = |port, e| TransportError::Port {
            port,
            topic: name.clone(),
            reason: e,
        };
        let mut builder = data
            .subscriber_builder()
            .buffer_size(FRAME_LIMITS.subscriber_buffer);
        if policy == gcnloc_contract::dataflow::Policy::Lossy {
            let lossy = iceoryx2::port::port_name::PortName::new(LOSSY_READER)
                .map_err(|e| port_err("subscriber", reason(e)))?;
            builder = builder.name(&lossy);
        }
        let subscriber = builder
            .create()
            .map_err(|e| port_err("subscriber", reason(e)))?;
        // Attached to the writers already there at once, so that none of them waits for this
        // reader or drops a frame for it while it is not attached yet (a reader joining a
        // running pipeline: a viewer, a recorder, a restarted service).
        subscriber
            .update_connections()
            .map_err(|e| port_err("subscriber", reason(e)))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| port_err("listener", reason(e)))?;
        Ok(Self {
            topic: name,
            subscriber,
            listener,
            wake,
            spin_until: None,
            pending: VecDeque::new(),
            // One borrowed sample is the one the caller holds.
            max_pending: FRAME_LIMITS.subscriber_max_borrowed - 1,
            last_ids: Vec::new(),
            dropped: 0,
            received: 0,
            spun: 0,
            woke: None,
            topic_name: topic.name(),
            ports: data,
            writers: crate::writers::Writers::from_env(),
            admitted: Vec::new(),
            refused: 0,
            publishers_seen: 0,
            unknown_refused: false,
            reach: IdReach::default(),
            far_ahead_from: Vec::new(),
        })
    }

    /// Takes frames only from the declared writers in the launcher's `writers` file (a
    /// reader in the launcher itself, which has no [`crate::writers::ENV`]).
    pub fn taking_from(mut self, writers: PathBuf) -> Self {
        self.writers = Some(crate::writers::Writers::at(writers));
        self
    }

    /// Looks up the publishers the topic has now, and decides for each new one whether its
    /// frames are taken: a publisher is judged while it (and its process) is there to be
    /// looked up, before its first frame is taken — one that sends and is gone before this
    /// reader ever saw it is refused ([`FrameInput::admits`]). Only under a launcher.
    fn look_up_publishers(&mut self) {
        use iceoryx2::service::port_factory::PortFactory as _;
        let Some(writers) = self.writers.as_mut() else {
            return;
        };
        let mut found: Vec<(UniquePublisherId, Option<u32>)> = Vec::new();
        let known = &self.admitted;
        self.ports.dynamic_config().list_publishers(|d| {
            // A refused one is judged again a second later: a writer restarted that instant.
            let judged = known.iter().any(|(o, ok, at)| {
                *o == d.publisher_id && (*ok || at.elapsed() < Duration::from_secs(1))
            });
            if !judged {
                let pid = d
                    .node_id
                    .pid::<ipc::Service>()
                    .ok()
                    .map(|p| p.value() as u32);
                found.push((d.publisher_id, pid));
            }
            CallbackProgression::Continue
        });
        for (origin, pid) in found {
            let ok = pid.is_some_and(|pid| writers.allows(&self.topic_name, pid));
            let seen = self.admitted.iter().position(|(o, _, _)| *o == origin);
            if !ok && seen.is_none() {
                eprintln!(
                    "refusing frames on {} from process {}: not a declared writer of it (the \
                     dataflow's are {:?}); they are counted as skipped",
                    self.topic_name,
                    pid.map_or("?".into(), |p| p.to_string()),
                    writers.of(&self.topic_name)
                );
            }
            match seen {
                Some(i) => self.admitted[i] = (origin, ok, Instant::now()),
                None => self.admitted.push((origin, ok, Instant::now())),
            }
        }
    }

    /// Whether frames of `origin` are taken: always outside a launcher; under one, when the
    /// process that created the publisher's node is one the dataflow declares the topic's
    /// writer (or its descendant), as judged when the publisher was looked up. A publisher
    /// this reader never saw — one that sent and was deleted before it could be looked up —
    /// is refused, whatever its timing: its process cannot be known.
    fn admits(&mut self, origin: UniquePublisherId) -> bool {
        if self.writers.is_none() {
            return true;
        }
        // Frames of a publisher that appeared since the last look, or of one refused more
        // than a second ago (a writer the launcher had just restarted): look now.
        let judged = |&(o, ok, at): &(UniquePublisherId, bool, Instant)| {
            o == origin && (ok || at.elapsed() < Duration::from_secs(1))
        };
        if !self.admitted.iter().any(judged) {
            self.look_up_publishers();
        }
        match self.admitted.iter().find(|(o, _, _)| *o == origin) {
            Some(&(_, ok, _)) => ok,
            None => {
                if !self.unknown_refused {
                    self.unknown_refused = true;
                    eprintln!(
                        "refusing frames on {} from a publisher already gone when they \
                         arrived: its process cannot be checked against the declared writers \
                         ({:?}); they are counted as skipped",
                        self.topic_name,
                        self.writers
                            .as_ref()
                            .map_or(&[][..], |w| w.of(&self.topic_name))
                    );
                }
                self.admitted.push((origin, false, Instant::now()));
                false
            }
        }
    }

    /// Whether `header`'s id is one the stream can have ([`IdReach`]); a far-future id is
    /// logged once per publisher.
    fn plausible(&mut self, origin: UniquePublisherId, header: &FrameHeader) -> bool {
        let Err(far) = self.reach.check(header) else {
            return true;
        };
        if !self.far_ahead_from.contains(&origin) {
            self.far_ahead_from.push(origin);
            eprintln!(
                "refusing {far} on {} from process {}; such frames are counted as skipped",
                self.topic_name, header.publisher_pid
            );
        }
        false
    }

    /// Moves every sample waiting in the transport into the local queue (as far as the borrow
    /// limit allows), counting gaps in frame ids.
    fn drain(&mut self) -> Result<(), TransportError> {
        // The publishers are looked up when their number changed (one came or went), not
        // on every frame; a publisher that replaced another between two drains is looked
        // up at its first frame ([`FrameInput::admits`]).
        if self.writers.is_some() {
            use iceoryx2::service::port_factory::PortFactory as _;
            let n = self.ports.dynamic_config().number_of_publishers();
            if n != self.publishers_seen {
                self.publishers_seen = n;
                self.look_up_publishers();
            }
        }
        while self.pending.len() < self.max_pending {
            match self.subscriber.receive() {
                Ok(Some(s)) => {
                    let h = *s.user_header();
                    if !self.admits(s.origin()) || !self.plausible(s.origin(), &h) {
                        self.refused += 1;
                        continue;
                    }
                    if h.flags & FrameHeader::SPARSE_IDS == 0 {
                        let delta = gap(&mut self.last_ids, s.origin(), h.frame_id, h.id_stride);
                        self.dropped = self.dropped.saturating_add_signed(delta);
                    }
                    self.received += 1;
                    self.pending.push_back(s);
                }
                Ok(None) => break,
                Err(e) => {
                    return Err(TransportError::Receive {
                        topic: self.topic.clone(),
                        reason: reason(e),
                    })
                }
            }
        }
        Ok(())
    }

    fn pop(&mut self) -> Result<Option<Frame>, TransportError> {
        if self.pending.is_empty() {
            self.drain()?;
        }
        Ok(self.pending.pop_front().map(|sample| Frame { sample }))
    }

    /// The next frame, waiting at most `timeout` for it (see [`Wake`]).
    pub fn next(&mut self, timeout: Duration) -> Result<Option<Frame>, TransportError> {
        let deadline = Instant::now() + timeout;
        self.woke = None;
        loop {
            if let Some(f) = self.pop()? {
                self.spin_until = None;
                return Ok(Some(f));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            match self.wake {
                Wake::Spin => std::hint::spin_loop(),
                Wake::Hybrid { .. } if self.spin_until.is_some_and(|t| now < t) => {
                    // The kernel tends to wake us on the publisher's core: yield, so that
                    // the publisher can finish the frame we are waiting for.
                    std::thread::yield_now()
                }
                Wake::Park | Wake::Hybrid { .. } => {
                    self.spin_until = None;
                    let (mut announced, mut sent) = (0, 0);
                    let waited = self.listener.timed_wait(
                        |a| match a.id {
                            ANNOUNCE => announced += a.count,
                            _ => sent += a.count,
                        },
                        deadline - now,
                    );
                    match waited {
                        Ok(_) => self.woke = Some(Instant::now()),
                        // A signal (a stop request): return, so the caller's loop sees it.
                        Err(ListenerWaitError::InterruptSignal) => return Ok(None),
                        Err(e) => {
                            return Err(TransportError::Receive {
                                topic: self.topic.clone(),
                                reason: reason(e),
                            })
                        }
                    }
                    // More announcements than sends: a frame is being written right now, so
                    // spin for it. An announce/send pair is a frame already here (or taken).
                    if let (Wake::Hybrid { spin }, true) = (self.wake, announced > sent) {
                        self.spin_until = Some(Instant::now() + spin);
                        self.spun += 1;
                    }
                }
            }
        }
    }

    /// Connects to publishers that appeared since the last receive, taking nothing: a reader
    /// that is not ready to process yet (a bridge waiting for its far side) stays attached,
    /// so a blocking publisher waits for it. iceoryx2 0.10 otherwise attaches a reader only
    /// when it receives, and drops what a full, unattached connection cannot take (measured:
    /// a bridge out that waited got 2 of 120 frames).
    pub fn attach(&self) -> Result<(), TransportError> {
        self.subscriber
            .update_connections()
            .map_err(|e| TransportError::Receive {
                topic: self.topic.clone(),
                reason: reason(e),
            })
    }

    /// The wait set a reader of many topics sleeps on ([`FrameInput::wait_any`]), made once.
    pub fn waitset() -> Result<WaitSet<ipc::Service>, TransportError> {
        WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::Receive {
                topic: "(wait set)".into(),
                reason: reason(e),
            })
    }

    /// Waits on `waitset` until one of `inputs` is notified of a frame or `timeout` passed
    /// (false on a time-out or a stop request), taking the notifications: a reader of many
    /// topics (a viewer) sleeps on all of them at once instead of polling each in turn. The
    /// inputs are attached for the wait only (their listeners stay theirs between waits).
    pub fn wait_any(
        waitset: &WaitSet<ipc::Service>,
        inputs: &[&FrameInput],
        timeout: Duration,
    ) -> Result<bool, TransportError> {
        let failed = |e: String| TransportError::Receive {
            topic: inputs.first().map_or(String::new(), |i| i.topic.clone()),
            reason: e,
        };
        if inputs
            .iter()
            .any(|i| i.subscriber.has_samples().unwrap_or(false))
        {
            return Ok(true);
        }
        let mut guards = Vec::with_capacity(inputs.len());
        for i in inputs {
            guards.push(
                waitset
                    .attach_notification(&i.listener)
                    .map_err(|e| failed(reason(e)))?,
            );
        }
        let mut woke = false;
        waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    woke = true;
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| failed(reason(e)))?;
        drop(guards);
        for i in inputs {
            let _ = i.listener.try_wait(|_| {});
        }
        Ok(woke && !crate::signals::termination_requested())
    }

    /// Frames received but not yet handed out, plus one if more wait in the transport.
    pub fn queue_depth(&self) -> u32 {
        let more = self.subscriber.has_samples().unwrap_or(false) as usize;
        (self.pending.len() + more) as u32
    }

    /// Frames refused: from a process that is not a declared writer of the topic
    /// ([`crate::writers`]), or with a frame id the stream cannot have.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Frames the publisher sent that this reader never got (gaps in frame ids).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    /// Wake-ups on an announcement, after which the reader spun for the frame.
    pub fn spin_wakeups(&self) -> u64 {
        self.spun
    }

    /// When the last wait of the [`FrameInput::next`] call that returned the current frame
    /// woke up, if it waited at all (`gcnloc bench ipc`'s account of where a hop's time
    /// goes).
    pub fn woke_at(&self) -> Option<Instant> {
        self.woke
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 29, point 5: a writer that overwrites its sample in full (no zeroing first)
    /// sends exactly what it wrote, nothing of the frames the same memory carried before; a
    /// debug build (the tests) poisons what a writer leaves alone, so such a writer shows.
    #[test]
    fn an_overwritten_sample_holds_what_its_writer_wrote_and_nothing_of_an_earlier_one() {
        let ns = Namespace::new(&format!("tover{}", std::process::id())).unwrap();
        let node = crate::runtime::create_node("test", &ns).unwrap();
        let mut input = FrameInput::open(&node, &ns, Topic::FrameRgb, Wake::Park).unwrap();
        let out = FrameOutput::open(
            &node,
            &ns,
            Topic::FrameRgb,
            12,
            Backpressure::Block,
            Wake::Park,
        )
        .unwrap();
        for (id, value) in [(0u64, 1u8), (1, 2), (2, 3), (3, 4)] {
            let mut header = FrameHeader::rgb_frame(2, 2);
            header.frame_id = id;
            let mut loan = out.loan_overwrite(header).unwrap();
            match id {
                // A writer that leaves the second half alone.
                3 => loan.pixels_mut()[..6].fill(value),
                _ => loan.pixels_mut().fill(value),
            }
            loan.send().unwrap();
            let frame = input.next(Duration::from_secs(10)).unwrap().unwrap();
            let got = frame.pixels().unwrap().to_vec();
            match id {
                3 if cfg!(debug_assertions) => assert_eq!(got, [[4; 6], [0xA5; 6]].concat()),
                3 => assert_eq!(&got[..6], &[4; 6]),
                _ => assert_eq!(got, vec![value; 12], "frame {id}"),
            }
        }
        drop((input, out, node));
        crate::runtime::release_namespace(&ns);
    }

    #[test]
    fn gaps_are_counted_per_publisher_with_its_stride() {
        let mut last = Vec::new();
        // One publisher, every id: 0, 1, then 4 (2 and 3 lost).
        assert_eq!(gap(&mut last, 'a', 0, 1), 0);
        assert_eq!(gap(&mut last, 'a', 1, 0), 0);
        assert_eq!(gap(&mut last, 'a', 4, 1), 2);
        // Two instances of stride 2, interleaved and out of order: nothing lost...
        let mut last = Vec::new();
        for (o, id) in [('x', 0), ('y', 1), ('y', 3), ('x', 2), ('x', 4), ('y', 5)] {
            assert_eq!(gap(&mut last, o, id, 2), 0, "{o} {id}");
        }
        // ...until instance y skips 7: 9 follows 5.
        assert_eq!(gap(&mut last, 'y', 9, 2), 1);
        // A restart (ids go back) loses nothing.
        assert_eq!(gap(&mut last, 'x', 0, 2), 0);
        // One publisher out of order (two instances behind it): 0, 2, 1, 4, 3 — the late
        // ids take back the loss counted when they were skipped.
        let mut last = Vec::new();
        let deltas: Vec<i64> = [0, 2, 1, 4, 3, 5]
            .iter()
            .map(|&id| gap(&mut last, 'z', id, 1))
            .collect();
        assert_eq!(deltas, [0, 1, -1, 1, -1, 0]);
        // A skipped id that never comes stays lost; a repeat of a seen id changes nothing.
        assert_eq!(gap(&mut last, 'z', 7, 1), 1);
        assert_eq!(gap(&mut last, 'z', 7, 1), 0);
        // The first ids out of order (1 before 0): 0 is late, not a restart, so 2 loses nothing.
        let mut last = Vec::new();
        let deltas: Vec<i64> = [1, 0, 2, 3]
            .iter()
            .map(|&id| gap(&mut last, 'w', id, 1))
            .collect();
        assert_eq!(deltas, [0, 0, 0, 0]);
        // A restart from far behind.
        assert_eq!(gap(&mut last, 'w', 5000, 1), 4996);
        assert_eq!(gap(&mut last, 'w', 0, 1), 0);
        assert_eq!(gap(&mut last, 'w', 1, 1), 0);
    }

    /// A blocking writer skips a full lossy reader (a viewer that never reads) and still
    /// waits for nothing else: every frame reaches the blocking reader, the lossy one gets
    /// the first two and counts the rest as dropped once it reads again.
    #[test]
    fn a_blocking_writer_skips_a_full_lossy_reader() {
        use gcnloc_contract::dataflow::Policy;
        let ns = Namespace::new("t_lossy_reader").unwrap();
        crate::nodes::release_namespace(&ns);
        // In a thread of its own: a writer that waited on the full viewer would never finish,
        // and the test fails on the time-out instead of hanging.
        let (done, finished) = std::sync::mpsc::channel();
        let run = ns.clone();
        let writer = std::thread::spawn(move || {
            let ns = run;
            let node = crate::nodes::create_node("t", &ns).unwrap();
            let open = |policy| {
                FrameInput::open_with(&node, &ns, Topic::FrameCanny, policy, Wake::Park).unwrap()
            };
            let (mut reader, mut viewer) = (open(Policy::Block), open(Policy::Lossy));
            let out = FrameOutput::open(
                &node,
                &ns,
                Topic::FrameCanny,
                16,
                Backpressure::Block,
                Wake::Park,
            )
            .unwrap();
            // Both attached, as a reader that has received once is.
            reader.attach().unwrap();
            viewer.attach().unwrap();
            let send = |id| {
                out.loan_bytes(FrameHeader::bytes(id, 0, 4), 4)
                    .unwrap()
                    .send()
            };
            let mut got = Vec::new();
            for id in 0..10u64 {
                send(id).unwrap();
                while let Some(f) = reader.next(Duration::ZERO).unwrap() {
                    got.push(f.header().frame_id);
                }
            }
            let mut seen = Vec::new();
            while let Some(f) = viewer.next(Duration::ZERO).unwrap() {
                seen.push(f.header().frame_id);
            }
            send(10).unwrap();
            let next = viewer.next(Duration::from_secs(1)).unwrap();
            let _ = done.send((
                got,
                seen,
                next.map(|f| f.header().frame_id),
                viewer.dropped(),
            ));
        });
        let (got, seen, next, dropped) = finished
            .recv_timeout(Duration::from_secs(20))
            .expect("the writer waited for the full lossy reader");
        writer.join().unwrap();
        // Every frame reached the blocking reader; the viewer took the two its buffer holds,
        // and counts the eight it missed when the next one arrives.
        assert_eq!(got, (0..10).collect::<Vec<_>>());
        assert_eq!(seen, [0, 1]);
        assert_eq!((next, dropped), (Some(10), 8));
        crate::nodes::release_namespace(&ns);
    }

    /// Opens a reader of `topic` under a writers file that declares this process its writer,
    /// and a writer node; returns (node, reader, writers file's folder).
    fn declared_reader(ns: &Namespace, topic: Topic) -> (Node<ipc::Service>, FrameInput, PathBuf) {
        let dir =
            std::env::temp_dir().join(format!("gcnloc-{}-{}", ns.as_str(), std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("writers.json");
        let pids = crate::writers::WriterPids::from([(topic.name(), vec![std::process::id()])]);
        crate::writers::write(&file, &pids).unwrap();
        let node = crate::nodes::create_node("t", ns).unwrap();
        let reader = FrameInput::open(&node, ns, topic, Wake::Park)
            .unwrap()
            .taking_from(file);
        (node, reader, dir)
    }

    /// Issue 39, point 2: a frame id far further ahead than the stream can have moved is
    /// refused and counted and moves nothing (no frames counted lost, the next real id
    /// taken); a jump its capture stamps account for (a link down for minutes) is taken.
    #[test]
    fn a_far_future_frame_id_is_refused_and_moves_nothing() {
        let ns = Namespace::new("t_far_future").unwrap();
        crate::nodes::release_namespace(&ns);
        let (node, mut reader, dir) = declared_reader(&ns, Topic::FrameCanny);
        let out = FrameOutput::open(
            &node,
            &ns,
            Topic::FrameCanny,
            16,
            Backpressure::Discard,
            Wake::Park,
        )
        .unwrap();
        let t0 = 1_000_000_000_000u64;
        let send = |id: u64, stamp_ns: u64| {
            let mut h = FrameHeader::bytes(id, 0, 4);
            h.stamp_ns = stamp_ns;
            out.loan_bytes(h, 4).unwrap().send().unwrap();
        };
        let mut ids = Vec::new();
        for (id, stamp) in [
            (0, t0),
            (1, t0 + 50_000_000),
            (1_000_000_000, t0 + 100_000_000),
            (2, t0 + 100_000_000),
            // 10 minutes later, 18,000 frames on (30 Hz): a gap the time explains.
            (18_002, t0 + 600_100_000_000),
        ] {
            send(id, stamp);
            if let Some(f) = reader.next(Duration::from_secs(1)).unwrap() {
                ids.push(f.header().frame_id);
            }
        }
        assert_eq!(ids, [0, 1, 2, 18_002]);
        assert_eq!((reader.refused(), reader.dropped()), (1, 17_999));
        drop((out, reader, node));
        crate::nodes::release_namespace(&ns);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn wake_modes_parse() {
        assert_eq!("park".parse::<Wake>(), Ok(Wake::Park));
        assert_eq!("spin".parse::<Wake>(), Ok(Wake::Spin));
        assert_eq!("hybrid".parse::<Wake>(), Ok(Wake::DEFAULT));
        assert_eq!(
            "hybrid:500".parse::<Wake>(),
            Ok(Wake::Hybrid {
                spin: Duration::from_micros(500)
            })
        );
        assert!("hybrid:x".parse::<Wake>().unwrap_err().contains("hybrid:x"));
    }
}
