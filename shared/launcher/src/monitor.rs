//! The launcher's monitor: one thread per output topic reads every frame header and records
//! which frame ids arrived, so frames lost anywhere (a crashed service, a full reader) are
//! counted exactly, not inferred from the services' own reports.

use gcnloc_contract::messages::{PixelFormat, VectorKind};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::runtime::create_node;
use gcnloc_transport::transport::{Frame, FrameInput, Wake};
use gcnloc_truth::sequences::LiveSequences;
pub use gcnloc_truth::sequences::SeenFrame;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Which frame ids arrived on a topic.
#[derive(Debug, Clone)]
pub struct Tally {
    seen: Vec<u64>,
    pub received: u64,
    pub duplicates: u64,
    pub last_id: Option<u64>,
    pub last_change: Instant,
    /// Rank vectors of frames with a ground-truth class, and how many of them put that
    /// class first (a teacher's single-view accuracy, live).
    pub scored: u64,
    pub correct: u64,
    /// Localizations whose student said "I don't know", and of the scored ones it did
    /// answer, how many were right.
    pub abstained: u64,
    pub answered_scored: u64,
    pub answered_correct: u64,
    /// Messages per publishing process (header `publisher_pid`), so the counters of a process
    /// that died without its last report come from what arrived from it.
    pub per_pid: Vec<(u32, u64)>,
    /// The highest id seen and the dataset index its message carried (where a restarted
    /// source goes on from).
    pub newest: Option<(u64, u64)>,
    /// Camera frames (`frame/rgb`), given a sequence rule: the ids of the graphs the rule
    /// makes of the frames that arrived ([`SequenceCounter`]), as bits, kept as they come
    /// (a run that never ends keeps no list of its frames).
    pub expected_graphs: Ids,
    /// Arrival − capture stamp of each message (a localization's: how late the answer is),
    /// since the start and over the last minute.
    pub latency: Latency,
}

/// A set of message ids, as bits.
#[derive(Debug, Clone, Default)]
pub struct Ids {
    words: Vec<u64>,
    pub len: u64,
}

impl Ids {
    pub fn insert(&mut self, id: u64) {
        let (word, bit) = ((id / 64) as usize, id % 64);
        if word >= self.words.len() {
            self.words.resize(word + 1, 0);
        }
        if self.words[word] & (1 << bit) == 0 {
            self.words[word] |= 1 << bit;
            self.len += 1;
        }
    }

    /// The ids, in order.
    pub fn to_vec(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(self.len as usize);
        for (w, &word) in self.words.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                out.push(w as u64 * 64 + bits.trailing_zeros() as u64);
                bits &= bits - 1;
            }
        }
        out
    }
}

/// Latencies in µs: a histogram since the start (buckets 2 % apart) and the last minute's
/// values.
#[derive(Debug, Clone, Default)]
pub struct Latency {
    buckets: Vec<u64>,
    count: u64,
    recent: std::collections::VecDeque<(Instant, f64)>,
}

/// The span of [`Latency`]'s recent values.
pub const RECENT: Duration = Duration::from_secs(60);

impl Latency {
    fn bucket(us: f64) -> usize {
        (us.max(1.0).ln() / 1.02f64.ln()) as usize
    }

    pub fn record(&mut self, us: f64, now: Instant) {
        let b = Self::bucket(us);
        if b >= self.buckets.len() {
            self.buckets.resize(b + 1, 0);
        }
        self.buckets[b] += 1;
        self.count += 1;
        self.recent.push_back((now, us));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t) > RECENT)
        {
            self.recent.pop_front();
        }
    }

    /// The `q` quantile since the start, ms (within 2 %), if anything was recorded.
    pub fn since_start_ms(&self, q: f64) -> Option<f64> {
        let rank = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (b, &n) in self.buckets.iter().enumerate() {
            seen += n;
            if n > 0 && seen >= rank {
                return Some(1.02f64.powi(b as i32 + 1) / 1000.0);
            }
        }
        None
    }

    /// The `q` quantile of the last minute's values, ms.
    pub fn last_minute_ms(&self, q: f64) -> Option<f64> {
        let mut v: Vec<f64> = self.recent.iter().map(|(_, us)| *us).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
        Some(v[i] / 1000.0)
    }
}

/// The ids of the graphs a sequence rule makes of camera frames, as they arrive in id order
/// (the graph service's own rule, [`LiveSequences`]; a frame at or below the newest one
/// pushed — a repeat — is left out).
pub struct SequenceCounter {
    sequences: LiveSequences<()>,
    newest: Option<u64>,
}

impl SequenceCounter {
    pub fn new(rule: gcnloc_contract::dataflow::SequenceRule) -> Self {
        Self {
            sequences: LiveSequences::new(rule.window, rule.spacing_m),
            newest: None,
        }
    }

    /// The graphs `f` completes.
    pub fn push(&mut self, f: SeenFrame) -> Vec<u64> {
        if self.newest.is_some_and(|n| f.id <= n) {
            return Vec::new();
        }
        self.newest = Some(f.id);
        // Each sequence is known by its newest frame, this one.
        let ending = self.sequences.release(f, ()).len();
        vec![f.id; ending]
    }
}

/// The ids of the graphs `rule` makes of `frames` (each known by its newest frame's id),
/// with the graph service's own assembler: every view sequence of W frames of one class.
pub fn expected_sequences(
    frames: &[SeenFrame],
    rule: gcnloc_contract::dataflow::SequenceRule,
) -> Vec<u64> {
    let mut sorted = frames.to_vec();
    sorted.sort_by_key(|f| f.id);
    let mut counter = SequenceCounter::new(rule);
    sorted.into_iter().flat_map(|f| counter.push(f)).collect()
}

impl Tally {
    fn new() -> Self {
        Self {
            seen: Vec::new(),
            received: 0,
            duplicates: 0,
            last_id: None,
            last_change: Instant::now(),
            scored: 0,
            correct: 0,
            abstained: 0,
            answered_scored: 0,
            answered_correct: 0,
            per_pid: Vec::new(),
            newest: None,
            expected_graphs: Ids::default(),
            latency: Latency::default(),
        }
    }

    /// Messages that arrived from process `pid`.
    pub fn sent_by(&self, pid: u32) -> u64 {
        self.per_pid
            .iter()
            .find(|(p, _)| *p == pid)
            .map_or(0, |(_, n)| *n)
    }

    /// Records one message: its id, publisher and dataset index.
    pub fn record_message(&mut self, id: u64, pid: u32, dataset_index: u64) {
        self.record(id);
        match self.per_pid.iter_mut().find(|(p, _)| *p == pid) {
            Some((_, n)) => *n += 1,
            None => self.per_pid.push((pid, 1)),
        }
        if self.newest.is_none_or(|(newest, _)| id > newest) {
            self.newest = Some((id, dataset_index));
        }
    }

    /// Ids of `expected` that never arrived here, as inclusive ranges of consecutive ones.
    pub fn missing_among(&self, expected: &[u64]) -> Vec<(u64, u64)> {
        let mut out: Vec<(u64, u64)> = Vec::new();
        for &id in expected.iter().filter(|&&id| !self.contains(id)) {
            match out.last_mut() {
                Some((_, end)) if *end + 1 == id => *end = id,
                _ => out.push((id, id)),
            }
        }
        out
    }

    /// Ids seen in `other` that never arrived here, as inclusive ranges (a reply topic
    /// counted against the topic it answers: a localization for every graph).
    pub fn missing_of(&self, other: &Tally) -> Vec<(u64, u64)> {
        let mut out: Vec<(u64, u64)> = Vec::new();
        for (w, &word) in other.seen.iter().enumerate() {
            let mut absent = word & !self.seen.get(w).copied().unwrap_or(0);
            while absent != 0 {
                let id = w as u64 * 64 + absent.trailing_zeros() as u64;
                absent &= absent - 1;
                match out.last_mut() {
                    Some((_, end)) if *end + 1 == id => *end = id,
                    _ => out.push((id, id)),
                }
            }
        }
        out
    }

    /// Scores a rank vector whose best class is `predicted` against the truth.
    pub fn score(&mut self, predicted: u32, truth: u32) {
        self.scored += 1;
        self.correct += (predicted == truth) as u64;
    }

    /// Counts a localization's "I don't know", and scores the answers given.
    pub fn answer(&mut self, unknown: bool, scored: Option<(u32, u32)>) {
        self.abstained += unknown as u64;
        if let (false, Some((predicted, truth))) = (unknown, scored) {
            self.answered_scored += 1;
            self.answered_correct += (predicted == truth) as u64;
        }
    }

    pub fn record(&mut self, id: u64) {
        let (word, bit) = ((id / 64) as usize, id % 64);
        if word >= self.seen.len() {
            self.seen.resize(word + 1, 0);
        }
        if self.seen[word] & (1 << bit) != 0 {
            self.duplicates += 1;
        } else {
            self.seen[word] |= 1 << bit;
            self.received += 1;
        }
        self.last_id = Some(id);
        self.last_change = Instant::now();
    }

    pub fn contains(&self, id: u64) -> bool {
        self.seen
            .get((id / 64) as usize)
            .is_some_and(|w| w & (1 << (id % 64)) != 0)
    }

    /// The ids in `0..expected` that never arrived, as inclusive ranges.
    pub fn missing(&self, expected: u64) -> Vec<(u64, u64)> {
        let mut out: Vec<(u64, u64)> = Vec::new();
        for id in 0..expected {
            if !self.contains(id) {
                match out.last_mut() {
                    Some((_, end)) if *end + 1 == id => *end = id,
                    _ => out.push((id, id)),
                }
            }
        }
        out
    }
}

/// What a message answers, read once: for a rank vector or a localization of a frame with a
/// ground-truth class, (predicted class, true class); for a localization, whether the
/// student said "I don't know".
struct Reading {
    scored: Option<(u32, u32)>,
    unknown: Option<bool>,
}

fn read_answer(frame: &Frame) -> Reading {
    let h = frame.header();
    let truth = h.class();
    match h.pixel_format() {
        Ok(PixelFormat::Bytes) => {
            // A localization: the student's answer.
            let loc = frame
                .pixels()
                .ok()
                .and_then(|px| gcnloc_contract::graph::Localization::read(px).ok());
            Reading {
                scored: loc.as_ref().zip(truth).map(|(l, t)| (l.class, t)),
                unknown: loc.map(|l| l.unknown),
            }
        }
        Ok(PixelFormat::F32) => {
            let scored = truth.and_then(|t| {
                let values = frame.f32_values().ok()?;
                Some((
                    VectorKind::from_u32(h.feature)?.predicted_class(&values)?,
                    t,
                ))
            });
            Reading {
                scored,
                unknown: None,
            }
        }
        _ => Reading {
            scored: None,
            unknown: None,
        },
    }
}

/// A running monitor thread for one topic.
pub struct Monitor {
    pub topic: Topic,
    pub tally: Arc<Mutex<Tally>>,
    handle: Option<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl Monitor {
    /// Starts the thread and returns once it is subscribed (or failed to).
    /// A monitor of `topic` taking frames only from the declared writers that the run's
    /// `writers` file names (gcnloc_transport::writers).
    /// For `frame/rgb`, `rule` is the graph entry's sequence rule (the graphs to expect).
    pub fn start(
        ns: &Namespace,
        topic: Topic,
        writers: &std::path::Path,
        rule: Option<gcnloc_contract::dataflow::SequenceRule>,
    ) -> Result<Self, String> {
        let mut sequences = rule
            .filter(|_| topic == Topic::FrameRgb)
            .map(SequenceCounter::new);
        let tally = Arc::new(Mutex::new(Tally::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let handle = {
            let (ns, tally, stop) = (ns.clone(), tally.clone(), stop.clone());
            let writers = writers.to_path_buf();
            std::thread::spawn(move || {
                let node_name = format!("monitor-{}", topic.name().replace('/', "-"));
                let opened = create_node(&node_name, &ns).and_then(|node| {
                    let input = FrameInput::open(&node, &ns, topic, Wake::Park)?;
                    Ok((input.taking_from(writers), node))
                });
                let (mut input, _node) = match opened {
                    Ok(v) => {
                        let _ = ready_tx.send(Ok(()));
                        v
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                while !stop.load(Ordering::Relaxed) {
                    match input.next(Duration::from_millis(50)) {
                        Ok(Some(frame)) => {
                            let h = *frame.header();
                            let r = read_answer(&frame);
                            let graphs = sequences.as_mut().map(|c| {
                                c.push(SeenFrame {
                                    id: h.frame_id,
                                    odometry_m: h.odometry_m,
                                    class: h.class(),
                                })
                            });
                            let late_us =
                                gcnloc_transport::time::now_ns().saturating_sub(h.stamp_ns) as f64
                                    / 1e3;
                            if let Ok(mut t) = tally.lock() {
                                t.record_message(h.frame_id, h.publisher_pid, h.dataset_index);
                                for id in graphs.into_iter().flatten() {
                                    t.expected_graphs.insert(id);
                                }
                                if h.stamp_ns > 0 {
                                    t.latency.record(late_us, Instant::now());
                                }
                                if let Some((predicted, truth)) = r.scored {
                                    t.score(predicted, truth);
                                }
                                if let Some(unknown) = r.unknown {
                                    t.answer(unknown, r.scored);
                                }
                            }
                        }
                        Ok(None) => {}
                        Err(e) => {
                            eprintln!("gcnloc run: monitor of {}: {e}", topic.name());
                            std::thread::sleep(Duration::from_millis(50));
                        }
                    }
                }
            })
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                topic,
                tally,
                handle: Some(handle),
                stop,
            }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(format!("monitor of {} died at start", topic.name())),
        }
    }

    /// `f` of the tally as it is now, without copying it (the launcher's loop looks every
    /// 50 ms; a copy holds the last minute's latencies).
    pub fn read<R>(&self, f: impl FnOnce(&Tally) -> R) -> R {
        match self.tally.lock() {
            Ok(t) => f(&t),
            Err(p) => f(&p.into_inner()),
        }
    }

    pub fn snapshot(&self) -> Tally {
        self.tally
            .lock()
            .map(|t| t.clone())
            .unwrap_or_else(|p| p.into_inner().clone())
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Latency quantiles since the start come from 2 % buckets, the last minute's from the
    /// values themselves, which leave the window after a minute.
    #[test]
    fn latency_quantiles_since_the_start_and_over_the_last_minute() {
        let mut l = Latency::default();
        let t0 = Instant::now();
        for i in 1..=100u32 {
            l.record(f64::from(i) * 1000.0, t0);
        }
        let near = |got: Option<f64>, want: f64| {
            let got = got.unwrap();
            assert!((got - want).abs() <= want * 0.021, "{got} vs {want}");
        };
        near(l.since_start_ms(0.5), 50.0);
        near(l.since_start_ms(0.99), 99.0);
        assert_eq!(l.last_minute_ms(0.5), Some(50.0));
        // A value two minutes on: the old ones leave the last minute, not the start's.
        l.record(7000.0, t0 + Duration::from_secs(120));
        assert_eq!(l.last_minute_ms(0.99), Some(7.0));
        near(l.since_start_ms(0.5), 50.0);
        let mut ids = Ids::default();
        for id in [3, 64, 3, 200] {
            ids.insert(id);
        }
        assert_eq!((ids.to_vec(), ids.len), (vec![3, 64, 200], 3));
    }

    #[test]
    fn missing_ids_come_as_ranges() {
        let mut t = Tally::new();
        for id in [0, 1, 2, 5, 6, 9, 9] {
            t.record(id);
        }
        assert_eq!(t.received, 6);
        assert_eq!(t.duplicates, 1);
        assert_eq!(t.missing(12), [(3, 4), (7, 8), (10, 11)]);
        assert_eq!(t.missing(3), []);
    }

    /// The graphs a run should have come from the graph service's own rule over the frames:
    /// W = 3 without odometry, sequences across a class boundary none.
    #[test]
    fn expected_graphs_follow_the_sequence_rule_over_the_frames() {
        let frame = |id, class| SeenFrame {
            id,
            odometry_m: f64::NAN,
            class: Some(class),
        };
        let frames: Vec<SeenFrame> = (0..8).map(|id| frame(id, (id / 5) as u32)).collect();
        let rule = gcnloc_contract::dataflow::SequenceRule {
            window: 3,
            spacing_m: 2.0,
        };
        // 0-1-2, 1-2-3, 2-3-4 in class 0; 5-6-7 in class 1; 3-4-5, 4-5-6 cross.
        assert_eq!(expected_sequences(&frames, rule), [2, 3, 4, 7]);
        let mut got = Tally::new();
        for id in [2, 7] {
            got.record(id);
        }
        assert_eq!(got.missing_among(&[2, 3, 4, 7]), [(3, 4)]);
    }

    #[test]
    fn a_reply_topic_is_counted_against_the_ids_it_answers() {
        let (mut asked, mut answered) = (Tally::new(), Tally::new());
        for (id, pid) in [(4, 10), (5, 10), (70, 11), (71, 11), (200, 11)] {
            asked.record_message(id, pid, id + 1000);
        }
        for id in [4, 71] {
            answered.record_message(id, 12, 0);
        }
        assert_eq!(answered.missing_of(&asked), [(5, 5), (70, 70), (200, 200)]);
        assert_eq!(
            (asked.sent_by(10), asked.sent_by(11), asked.sent_by(9)),
            (2, 3, 0)
        );
        assert_eq!(asked.newest, Some((200, 1200)));
    }
}
