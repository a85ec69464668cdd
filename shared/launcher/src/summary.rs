//! What `gcnloc run` prints at the end, and writes as JSON with `--summary-json`: a row per
//! service and, for every topic, what arrived, what was lost and what came twice.

use crate::accounts::Accounts;
use crate::error::{Outcome, EXIT_DEGRADED};
use crate::pipeline::Pipeline;
use gcnloc_contract::dataflow::Policy;
use gcnloc_contract::topics::Topic;
use gcnloc_transport::runtime::termination_signal;
use serde::Serialize;

/// What `gcnloc run` prints at the end, also written as JSON with `--summary-json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub pipeline: String,
    pub namespace: String,
    pub finished: bool,
    /// The signal that ended an unbounded run (its sources stopped, the rest drained: the
    /// run is counted up to there, `finished`), if one did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped_by: Option<&'static str>,
    /// The sources whose input ended before its end (a bridge in whose far host was lost or
    /// stopped mid-run): the run is counted up to there, degraded for it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub input_lost: Vec<String>,
    pub outcome: Outcome,
    /// Why the run is degraded (empty when exact).
    pub degraded: Vec<String>,
    pub services: Vec<ServiceSummary>,
    pub topics: Vec<TopicSummary>,
    /// A summary written while the run goes on (`--summary-every`): counts since the start,
    /// a message lost only once a later one of its topic arrived; `outcome` is the run's so
    /// far.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub running: bool,
    /// Seconds since every entry was ready.
    pub elapsed_s: f64,
    /// The same counts over the last minute (or since the start, when shorter).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_minute: Option<Window>,
}

/// What a run did over a span of time (the last minute): per topic.
#[derive(Debug, Clone, Serialize)]
pub struct Window {
    pub seconds: f64,
    pub topics: Vec<WindowTopic>,
    /// Restarts of any service in it.
    pub restarts: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct WindowTopic {
    pub topic: String,
    pub received: u64,
    pub lost: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ms_p50: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ms_p99: Option<f64>,
    /// Localizations: "I don't know"s, and the share of the scored answers given that were
    /// right.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abstained: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub precision_answered: Option<f64>,
    /// Rank topics: vectors of frames with a ground truth in it, and the share whose best
    /// class was right (single-view top-1).
    #[serde(skip_serializing_if = "is_zero")]
    pub scored: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub top1: Option<f64>,
}

/// The counts of a run at some instant, to take the last minute's from.
#[derive(Debug, Clone)]
struct Point {
    at: std::time::Instant,
    /// (received, lost, abstained, answered scored, answered right, scored, scored right)
    /// per topic.
    topics: Vec<(String, [u64; 7])>,
    restarts: u64,
}

/// The run's counts as they were, a minute back at most ([`Window`]).
#[derive(Debug, Default)]
pub(crate) struct History {
    points: std::collections::VecDeque<Point>,
}

impl History {
    /// The last minute of `s` (and of the monitors' latencies), keeping `s`'s counts.
    pub(crate) fn window(&mut self, s: &Summary, monitors: &[crate::monitor::Monitor]) -> Window {
        let now = std::time::Instant::now();
        let point = Point {
            at: now,
            topics: s
                .topics
                .iter()
                .map(|t| {
                    (
                        t.topic.clone(),
                        [
                            t.received,
                            t.lost,
                            t.abstained.unwrap_or(0),
                            t.answered.0,
                            t.answered.1,
                            t.scored,
                            t.correct,
                        ],
                    )
                })
                .collect(),
            restarts: s.services.iter().map(|v| u64::from(v.restarts)).sum(),
        };
        // The oldest point kept is the newest one at least a minute old.
        while self.points.len() > 1
            && now.duration_since(self.points[1].at) >= crate::monitor::RECENT
        {
            self.points.pop_front();
        }
        let base = self.points.front().cloned();
        self.points.push_back(point.clone());
        let then = |topic: &str| {
            base.as_ref()
                .and_then(|b| b.topics.iter().find(|(t, _)| t == topic))
                .map_or([0; 7], |(_, c)| *c)
        };
        let topics = point
            .topics
            .iter()
            .map(|(topic, now_counts)| {
                let was = then(topic);
                let d = |i: usize| now_counts[i].saturating_sub(was[i]);
                let latency = monitors
                    .iter()
                    .find(|m| m.topic.name() == *topic)
                    .map(|m| m.read(|t| t.latency.clone()));
                let localization = *topic == Topic::Localization.name();
                WindowTopic {
                    topic: topic.clone(),
                    received: d(0),
                    lost: d(1),
                    latency_ms_p50: latency.as_ref().and_then(|l| l.last_minute_ms(0.5)),
                    latency_ms_p99: latency.as_ref().and_then(|l| l.last_minute_ms(0.99)),
                    abstained: localization.then(|| d(2)),
                    precision_answered: (d(3) > 0).then(|| d(4) as f64 / d(3) as f64),
                    scored: d(5),
                    top1: (d(5) > 0).then(|| d(6) as f64 / d(5) as f64),
                }
            })
            .collect();
        Window {
            seconds: base
                .as_ref()
                .map_or(0.0, |b| now.duration_since(b.at).as_secs_f64()),
            topics,
            restarts: point
                .restarts
                .saturating_sub(base.map_or(0, |b| b.restarts)),
        }
    }
}

impl Summary {
    /// The exit code of `gcnloc run` for this run (README: 0, 3, 130/143).
    pub fn exit_code(&self) -> u8 {
        match self.outcome {
            Outcome::Exact => 0,
            Outcome::Degraded => EXIT_DEGRADED,
            Outcome::Stopped => termination_signal().map_or(130, |s| 128 + s as u8),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct ServiceSummary {
    pub service: String,
    pub instance: u32,
    pub pids: Vec<u32>,
    pub restarts: u32,
    /// Times it was found stalled (no report while its readers were fine).
    pub stalls: u32,
    pub processed: u64,
    pub published: u64,
    pub dropped: u64,
    pub skipped: u64,
    /// Processes whose counters came from what the launcher's monitor received from them
    /// (they died before their last report), not from their own reports.
    pub counted_by_launcher: u32,
    pub p50_us: f32,
    pub p99_us: f32,
    /// Times a source lost its camera or stream and reopened it (`gcnloc-source --camera`).
    #[serde(skip_serializing_if = "is_zero")]
    pub reopened: u64,
    /// Why it stopped for good during the run (an observer that gave up: a full disk).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gave_up: Option<String>,
    /// The file it writes, as it declared it (a recorder's recording).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub writes: Option<std::path::PathBuf>,
}

#[derive(Debug, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    /// Messages the topic should carry: the source's frames (ids 0..expected), what the
    /// producer published (graph), or one per graph (localization).
    pub expected: u64,
    pub received: u64,
    /// Messages that arrived more than once (a replayed frame, two producers).
    pub duplicates: u64,
    pub lost: u64,
    /// Inclusive ranges of the ids that never arrived (where the ids are known).
    pub lost_ids: Vec<(u64, u64)>,
    /// Rank topics: vectors of frames with a ground-truth class, and the share of them whose
    /// best class is the true one (single-view top-1).
    pub scored: u64,
    pub top1: Option<f64>,
    /// Localizations: how many the student abstained on ("I don't know"), and the share of
    /// the scored answers it gave that were right.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abstained: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub precision_answered: Option<f64>,
    /// Arrival − capture stamp of its messages since the start, ms (within 2 %).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ms_p50: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ms_p99: Option<f64>,
    /// (scored answers given, right ones), for the last minute's precision.
    #[serde(skip)]
    pub answered: (u64, u64),
    /// Rank topics: the scored vectors whose best class was right, for the last minute's
    /// top-1.
    #[serde(skip)]
    pub correct: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// The run's summary, from what it counted.
pub(crate) fn summary(acc: &Accounts, pipeline: &Pipeline, finished: bool) -> Summary {
    let services: Vec<ServiceSummary> = acc
        .instances
        .iter()
        .map(|i| {
            let (processed, published, counted_by_launcher) = acc.counters(i);
            ServiceSummary {
                service: i.name().to_string(),
                instance: i.instance,
                pids: i.incarnations.iter().map(|c| c.pid).collect(),
                restarts: i.restarts,
                stalls: i.stalls,
                processed,
                published,
                dropped: i.reported(|s| s.dropped),
                skipped: i.reported(|s| s.skipped),
                counted_by_launcher,
                p50_us: i.current().map_or(0.0, |s| s.total_p50_us),
                p99_us: i.current().map_or(0.0, |s| s.total_p99_us),
                reopened: i.reported(|s| u64::from(s.reopened)),
                gave_up: i.gave_up.clone(),
                writes: i.planned.ports.writes.clone(),
            }
        })
        .collect();
    let frames = acc.source_frames();
    let mut silent = Vec::new();
    let topics: Vec<TopicSummary> = acc
        .monitors
        .iter()
        .filter_map(|m| {
            let t = m.snapshot();
            // A topic written only when its input has it (a replay's, a bridge's) that
            // carried nothing was not published at all: leave it out rather than call it
            // lost. One declared for every input that carried nothing while the source
            // published frames is a loss, whoever made it so.
            if t.received == 0 {
                if !acc.plan.always_written(m.topic) {
                    return None;
                }
                if frames > 0 && !acc.settling {
                    silent.push(m.topic);
                }
            }
            let (expected, lost_ids) = acc.expected(m.topic, &t);
            let lost = match lost_ids.is_empty() {
                true => expected.saturating_sub(t.received),
                false => lost_ids.iter().map(|(a, b)| b - a + 1).sum(),
            };
            Some(TopicSummary {
                topic: m.topic.name(),
                expected,
                received: t.received,
                duplicates: t.duplicates,
                lost,
                lost_ids,
                scored: t.scored,
                top1: (t.scored > 0).then(|| t.correct as f64 / t.scored as f64),
                abstained: (m.topic == Topic::Localization).then_some(t.abstained),
                precision_answered: (t.answered_scored > 0)
                    .then(|| t.answered_correct as f64 / t.answered_scored as f64),
                latency_ms_p50: t.latency.since_start_ms(0.5),
                latency_ms_p99: t.latency.since_start_ms(0.99),
                answered: (t.answered_scored, t.answered_correct),
                correct: t.correct,
            })
        })
        .collect();
    let mut degraded = Vec::new();
    for &topic in &silent {
        let writer = acc
            .plan
            .writer(topic)
            .map_or("?", |w| acc.plan.nodes[w].name.as_str());
        degraded.push(format!(
            "{} carried nothing from {frames} frames (its writer {writer} declares it for \
             every input)",
            topic.name()
        ));
    }
    for t in &topics {
        if t.lost > 0 {
            degraded.push(format!("{} lost {} of {}", t.topic, t.lost, t.expected));
        }
        if t.duplicates > 0 {
            degraded.push(format!("{} had {} duplicates", t.topic, t.duplicates));
        }
    }
    for s in &services {
        if let Some(why) = &s.gave_up {
            degraded.push(format!("{}#{} gave up: {why}", s.service, s.instance));
        }
        if s.restarts > 0 {
            degraded.push(format!(
                "{}#{} restarted {} times",
                s.service, s.instance, s.restarts
            ));
        }
        if s.reopened > 0 {
            degraded.push(format!(
                "{}#{} lost its camera and reopened it {} times",
                s.service, s.instance, s.reopened
            ));
        }
        // A blocking reader that writes nothing here (a bridge out) has no topic to show
        // what it missed: its own count is the pipeline's loss.
        let node = acc.plan.nodes.iter().find(|n| n.name == s.service);
        let sink = node.is_some_and(|n| {
            n.ports.outputs().next().is_none()
                && n.ports.inputs().next().is_some()
                && n.ports.inputs().all(|p| p.policy == Policy::Block)
        });
        if sink && s.dropped > 0 {
            degraded.push(format!(
                "{}#{} missed {} frames (they never reached what it feeds)",
                s.service, s.instance, s.dropped
            ));
        }
        if s.stalls > 0 {
            degraded.push(format!(
                "{}#{} stalled {} times",
                s.service, s.instance, s.stalls
            ));
        }
    }
    let outcome = match (finished, degraded.is_empty()) {
        (false, _) => Outcome::Stopped,
        (true, true) => Outcome::Exact,
        (true, false) => Outcome::Degraded,
    };
    Summary {
        pipeline: pipeline.path.display().to_string(),
        namespace: pipeline.namespace.as_str().to_string(),
        finished,
        stopped_by: None,
        input_lost: Vec::new(),
        outcome,
        degraded,
        services,
        topics,
        running: false,
        elapsed_s: 0.0,
        last_minute: None,
    }
}

/// One line of what the run did, for a log (journald) while it goes on: the topics' counts
/// since the start and over the last minute, the answers' latency, the restarts.
pub(crate) fn log_line(s: &Summary) -> String {
    let Some(w) = &s.last_minute else {
        return String::new();
    };
    let topics: Vec<String> = s
        .topics
        .iter()
        .zip(&w.topics)
        .map(|(t, m)| {
            let latency = match (m.latency_ms_p50, m.latency_ms_p99) {
                (Some(a), Some(b)) => format!(", latency p50 {a:.1} ms p99 {b:.1} ms"),
                _ => String::new(),
            };
            let top1 = match (t.top1, m.top1) {
                (Some(all), Some(last)) => {
                    format!(", top-1 {all:.3} (last {:.0} s: {last:.3})", w.seconds)
                }
                (Some(all), None) => format!(", top-1 {all:.3}"),
                _ => String::new(),
            };
            format!(
                "{} {} ({} lost; last {:.0} s: {}, {} lost{latency}){top1}",
                t.topic, t.received, t.lost, w.seconds, m.received, m.lost
            )
        })
        .collect();
    let restarts: u32 = s.services.iter().map(|v| v.restarts).sum();
    format!(
        "gcnloc run: {:.0} s, {}: {}; restarts {restarts}",
        s.elapsed_s,
        match s.outcome {
            Outcome::Exact => "exact so far",
            _ if s.degraded.is_empty() => "so far",
            _ => "degraded",
        },
        topics.join("; ")
    )
}

/// Writes `s` to `path` as JSON in one step (a new file renamed over the old): a reader
/// never sees half of it.
pub(crate) fn write_json(path: &std::path::Path, s: &Summary) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let text = serde_json::to_string_pretty(s).unwrap_or_default();
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

pub(crate) fn print_summary(s: &Summary) {
    println!(
        "\n{:<12} {:>8} {:>9} {:>7} {:>10} {:>10} {:>8} {:>8} {:>9} {:>9}",
        "service",
        "pid",
        "restarts",
        "stalls",
        "processed",
        "published",
        "dropped",
        "skipped",
        "p50 µs",
        "p99 µs"
    );
    for v in &s.services {
        let counted = match v.counted_by_launcher {
            0 => String::new(),
            n => format!(
                "  ({n} process{} counted by the launcher)",
                if n > 1 { "es" } else { "" }
            ),
        };
        println!(
            "{:<12} {:>8} {:>9} {:>7} {:>10} {:>10} {:>8} {:>8} {:>9.0} {:>9.0}{counted}",
            format!("{}#{}", v.service, v.instance),
            v.pids.last().copied().unwrap_or(0),
            v.restarts,
            v.stalls,
            v.processed,
            v.published,
            v.dropped,
            v.skipped,
            v.p50_us,
            v.p99_us
        );
    }
    if !s.topics.is_empty() {
        println!(
            "\n{:<18} {:>9} {:>9} {:>6} {:>5} {:>7}  lost ids",
            "topic", "expected", "received", "lost", "dup", "top-1"
        );
        for t in &s.topics {
            let ids: Vec<String> = t
                .lost_ids
                .iter()
                .take(8)
                .map(|(a, b)| {
                    if a == b {
                        a.to_string()
                    } else {
                        format!("{a}-{b}")
                    }
                })
                .collect();
            let more = if t.lost_ids.len() > 8 { ", ..." } else { "" };
            let top1 = t.top1.map_or("-".to_string(), |a| format!("{a:.3}"));
            println!(
                "{:<18} {:>9} {:>9} {:>6} {:>5} {:>7}  {}{more}",
                t.topic,
                t.expected,
                t.received,
                t.lost,
                t.duplicates,
                top1,
                ids.join(", ")
            );
        }
    }
    for t in &s.topics {
        if let Some(n) = t.abstained {
            println!(
                "{}: {} answers, {n} \"I don't know\"{}",
                t.topic,
                t.received.saturating_sub(n),
                t.precision_answered.map_or(String::new(), |p| format!(
                    "; {p:.3} of the scored answers right"
                ))
            );
        }
    }
    let ended = match (s.stopped_by, s.input_lost.as_slice()) {
        (Some(signal), _) => format!("stopped by {signal}, the sources first"),
        (None, []) => "replay finished".into(),
        (None, sources) => format!(
            "the input of {} ended before its end, counted up to there",
            sources.join(", ")
        ),
    };
    match s.outcome {
        Outcome::Exact => {
            println!("\n{ended}: every frame arrived once, nothing restarted")
        }
        Outcome::Degraded => println!(
            "\n{ended}, degraded: {} (exit code {EXIT_DEGRADED})",
            s.degraded.join("; ")
        ),
        Outcome::Stopped => println!("\nstopped before the end of the replay"),
    }
}
