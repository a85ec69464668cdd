//! `gcnloc run`: starts every service of a pipeline file, waits until each is ready, shows
//! live progress, restarts crashed services with backoff, removes the shared memory of dead
//! processes, and stops everything on Ctrl-C or when the source has finished.

use crate::monitor::Monitor;
use crate::pipeline::{Kind, Pipeline};
use gcnloc_shared::messages::{ServiceState, StatsMessage};
use gcnloc_shared::runtime::{
    create_node, install_signal_handler, termination_requested, StatsReader,
};
use gcnloc_shared::topics::Topic;
use gcnloc_shared::EXIT_BAD_INPUT;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, IsTerminal};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Settings of one `gcnloc run`.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Where the service binaries are.
    pub bin_dir: PathBuf,
    /// How long a service may take to say it is ready.
    pub ready_timeout: Duration,
    /// Write the final summary here as JSON.
    pub summary_json: Option<PathBuf>,
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("service binary {0} not found (build the workspace, or set --bin-dir)")]
    MissingBinary(PathBuf),
    #[error("cannot start {label} ({binary}): {source}")]
    Spawn {
        label: String,
        binary: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Transport(#[from] gcnloc_shared::transport::TransportError),
    #[error("{label} did not become ready within {secs} s{log}")]
    NotReady {
        label: String,
        secs: u64,
        log: String,
    },
    #[error("{label} refused its input: {message}")]
    BadInput { label: String, message: String },
    #[error("{label} crashed {times} times in a row; giving up{log}")]
    GaveUp {
        label: String,
        times: u32,
        log: String,
    },
    #[error("cannot write summary {path}: {source}")]
    Summary {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Monitor(String),
}

impl RunError {
    /// Exit code of `gcnloc run` for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            RunError::BadInput { .. } => EXIT_BAD_INPUT as u8,
            _ => 1,
        }
    }
}

const RESTART_BACKOFF_START: Duration = Duration::from_millis(200);
const RESTART_BACKOFF_MAX: Duration = Duration::from_secs(5);
/// A service that ran this long since its last start is healthy again: backoff resets.
const HEALTHY_AFTER: Duration = Duration::from_secs(10);
const MAX_CONSECUTIVE_CRASHES: u32 = 8;
const LOOP_PERIOD: Duration = Duration::from_millis(50);
/// After the source finished: how long the outputs may stay unchanged before we stop.
const DRAIN_QUIET: Duration = Duration::from_millis(1500);
const DRAIN_MAX: Duration = Duration::from_secs(15);
const STOP_GRACE: Duration = Duration::from_secs(5);
const LOG_LINES_KEPT: usize = 20;

/// Where output lines go: above the progress bars on a terminal, plain stderr otherwise.
#[derive(Clone)]
struct Console {
    bars: Option<MultiProgress>,
}

impl Console {
    fn line(&self, s: &str) {
        match &self.bars {
            Some(mp) => {
                let _ = mp.println(s);
            }
            None => eprintln!("{s}"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Starting,
    Ready,
    /// Exited by itself after finishing its input (a source).
    Finished,
    /// Crashed; restarts at the given time.
    Backoff(Instant),
    Stopped,
}

/// One incarnation of a process: its pid and the last stats it published.
struct Incarnation {
    pid: u32,
    last: Option<StatsMessage>,
}

/// One instance of a service and its history of processes.
struct Instance {
    kind: &'static Kind,
    instance: u32,
    /// How many instances the service has.
    of: u32,
    label: String,
    args: Vec<String>,
    child: Option<Child>,
    started: Instant,
    phase: Phase,
    crashes_in_a_row: u32,
    restarts: u32,
    incarnations: Vec<Incarnation>,
    log: Arc<Mutex<VecDeque<String>>>,
    bar: Option<ProgressBar>,
}

impl Instance {
    fn current(&self) -> Option<&StatsMessage> {
        self.incarnations.last().and_then(|i| i.last.as_ref())
    }

    fn log_tail(&self) -> String {
        let log = self.log.lock().map(|l| l.clone()).unwrap_or_default();
        if log.is_empty() {
            String::new()
        } else {
            format!("; its last output:\n  {}", Vec::from(log).join("\n  "))
        }
    }

    fn last_error_line(&self) -> String {
        self.log
            .lock()
            .ok()
            .and_then(|l| l.back().cloned())
            .unwrap_or_else(|| "(no message)".into())
    }

    /// Sum of a counter over every incarnation.
    fn total(&self, f: impl Fn(&StatsMessage) -> u64) -> u64 {
        self.incarnations
            .iter()
            .filter_map(|i| i.last.as_ref())
            .map(f)
            .sum()
    }
}

/// What `gcnloc run` prints at the end, also written as JSON with `--summary-json`.
#[derive(Debug, Serialize)]
pub struct Summary {
    pub pipeline: String,
    pub namespace: String,
    pub finished: bool,
    pub services: Vec<ServiceSummary>,
    pub topics: Vec<TopicSummary>,
}

#[derive(Debug, Serialize)]
pub struct ServiceSummary {
    pub service: String,
    pub instance: u32,
    pub pids: Vec<u32>,
    pub restarts: u32,
    pub processed: u64,
    pub published: u64,
    pub dropped: u64,
    pub skipped: u64,
    pub p50_us: f32,
    pub p99_us: f32,
}

#[derive(Debug, Serialize)]
pub struct TopicSummary {
    pub topic: String,
    /// Frames the source published (ids 0..expected).
    pub expected: u64,
    pub received: u64,
    /// Frames that arrived more than once (would mean two sources on one topic).
    pub duplicates: u64,
    pub lost: u64,
    /// Inclusive ranges of the ids that never arrived.
    pub lost_ids: Vec<(u64, u64)>,
    /// Rank topics: vectors of frames with a ground-truth class, and the share of them whose
    /// best class is the true one (single-view top-1).
    pub scored: u64,
    pub top1: Option<f64>,
}

/// Runs `pipeline` to its end. Returns the summary (also printed).
pub fn run(pipeline: &Pipeline, opts: &RunOptions) -> Result<Summary, RunError> {
    install_signal_handler();
    let tty = std::io::stderr().is_terminal();
    let console = Console {
        bars: tty.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(4))),
    };
    let ns = &pipeline.namespace;

    let mut instances = Vec::new();
    for spec in &pipeline.services {
        let binary = opts.bin_dir.join(spec.kind.binary);
        if !binary.is_file() {
            return Err(RunError::MissingBinary(binary));
        }
        for i in 0..spec.instances {
            instances.push(Instance {
                kind: spec.kind,
                instance: i,
                of: spec.instances,
                label: format!("{}#{i}", spec.kind.name),
                args: spec.args.clone(),
                child: None,
                started: Instant::now(),
                phase: Phase::Starting,
                crashes_in_a_row: 0,
                restarts: 0,
                incarnations: Vec::new(),
                log: Arc::new(Mutex::new(VecDeque::new())),
                bar: None,
            });
        }
    }

    // The launcher's own node: creating it removes what dead processes of this pipeline left.
    let node = create_node("launcher", ns)?;
    let stats = StatsReader::open(&node, ns)?;
    let mut monitors = Vec::new();
    for spec in pipeline.services.iter().filter(|s| !s.kind.is_source) {
        for &topic in spec.kind.outputs.iter().chain(spec.kind.optional_outputs) {
            monitors.push(Monitor::start(ns, topic).map_err(RunError::Monitor)?);
        }
    }

    let mut ctx = Ctx {
        pipeline,
        opts,
        console: console.clone(),
        node,
        stats,
        instances,
    };
    let result = ctx.run_all(&monitors);
    ctx.stop_all();
    ctx.collect_stats();
    for inst in &ctx.instances {
        if let Some(b) = &inst.bar {
            b.finish_and_clear();
        }
    }
    let finished = result?;
    let summary = ctx.summary(&monitors, finished);
    drop(monitors);
    print_summary(&summary);
    if let Some(path) = &opts.summary_json {
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default();
        std::fs::write(path, text).map_err(|source| RunError::Summary {
            path: path.clone(),
            source,
        })?;
    }
    Ok(summary)
}

struct Ctx<'a> {
    pipeline: &'a Pipeline,
    opts: &'a RunOptions,
    console: Console,
    node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    stats: StatsReader,
    instances: Vec<Instance>,
}

impl Ctx<'_> {
    /// Starts everything and runs until the source finished (true) or a stop was requested
    /// (false).
    fn run_all(&mut self, monitors: &[Monitor]) -> Result<bool, RunError> {
        // Readers first, so that no frame is published before they are subscribed.
        let (sources, others): (Vec<usize>, Vec<usize>) =
            (0..self.instances.len()).partition(|&i| self.instances[i].kind.is_source);
        for group in [others, sources] {
            for &i in &group {
                self.spawn(i)?;
            }
            self.wait_ready(&group)?;
        }
        self.console.line(&format!(
            "gcnloc run: {} services ready in namespace {:?}",
            self.instances.len(),
            self.pipeline.namespace.as_str()
        ));

        let mut last_plain = Instant::now();
        let mut drain_since: Option<Instant> = None;
        loop {
            if termination_requested() {
                self.console
                    .line("gcnloc run: stop requested, stopping all services");
                return Ok(false);
            }
            self.collect_stats();
            self.supervise()?;
            self.show(monitors, &mut last_plain);
            let sources_done = self
                .instances
                .iter()
                .filter(|i| i.kind.is_source)
                .all(|i| i.phase == Phase::Finished);
            if sources_done {
                let since = *drain_since.get_or_insert_with(Instant::now);
                if self.drained(monitors, since) {
                    return Ok(true);
                }
            }
            std::thread::sleep(LOOP_PERIOD);
        }
    }

    /// True when every monitored topic has seen the source's last frame or stayed quiet.
    fn drained(&self, monitors: &[Monitor], since: Instant) -> bool {
        if since.elapsed() > DRAIN_MAX {
            return true;
        }
        // The source's last message (Finished) gives the exact count; it was sent before the
        // process exited but may be read a moment after the exit was seen.
        let counted = self
            .instances
            .iter()
            .filter(|i| i.kind.is_source)
            .all(|i| i.current().and_then(|s| s.state()) == Some(ServiceState::Finished));
        if !counted && since.elapsed() < DRAIN_QUIET {
            return false;
        }
        monitors.iter().all(|m| {
            let expected = self.expected(m.topic);
            let t = m.snapshot();
            let complete = expected == 0 || t.contains(expected - 1);
            let quiet = t.last_change.elapsed() > DRAIN_QUIET && since.elapsed() > DRAIN_QUIET;
            complete || quiet
        })
    }

    /// Messages a topic should carry: the source's frames, or for a topic that numbers its
    /// own messages (graphs) what its producer says it published.
    fn expected(&self, topic: Topic) -> u64 {
        if !crate::pipeline::numbers_own_messages(topic) {
            return self.source_published();
        }
        self.instances
            .iter()
            .filter(|i| i.kind.outputs.contains(&topic))
            .map(|i| i.total(|s| s.published))
            .sum()
    }

    fn source_published(&self) -> u64 {
        self.instances
            .iter()
            .filter(|i| i.kind.is_source)
            .map(|i| i.current().map_or(0, |s| s.published))
            .sum()
    }

    fn spawn(&mut self, idx: usize) -> Result<(), RunError> {
        let ns = self.pipeline.namespace.as_str().to_string();
        let inst = &mut self.instances[idx];
        let binary = self.opts.bin_dir.join(inst.kind.binary);
        let mut cmd = Command::new(&binary);
        cmd.args(&inst.args)
            .arg("--namespace")
            .arg(&ns)
            .arg("--instance")
            .arg(inst.instance.to_string())
            .arg("--instances")
            .arg(inst.of.to_string())
            .current_dir(&self.pipeline.workdir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: prctl is async-signal-safe; it makes the child stop if the launcher dies, so
        // no service outlives a killed launcher.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let mut child = cmd.spawn().map_err(|source| RunError::Spawn {
            label: inst.label.clone(),
            binary: binary.clone(),
            source,
        })?;
        for stream in [
            child
                .stdout
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            child
                .stderr
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        ]
        .into_iter()
        .flatten()
        {
            let (log, console, label) =
                (inst.log.clone(), self.console.clone(), inst.label.clone());
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    console.line(&format!("[{label}] {line}"));
                    if let Ok(mut l) = log.lock() {
                        if l.len() == LOG_LINES_KEPT {
                            l.pop_front();
                        }
                        l.push_back(line);
                    }
                }
            });
        }
        inst.incarnations.push(Incarnation {
            pid: child.id(),
            last: None,
        });
        inst.child = Some(child);
        inst.started = Instant::now();
        inst.phase = Phase::Starting;
        if inst.bar.is_none() {
            if let Some(mp) = &self.console.bars {
                let bar = if inst.kind.is_source {
                    mp.add(ProgressBar::new(0)).with_style(
                        ProgressStyle::with_template(
                            "{prefix:>10} [{bar:30}] {pos}/{len} frames {msg}",
                        )
                        .unwrap_or_else(|_| ProgressStyle::default_bar())
                        .progress_chars("=> "),
                    )
                } else {
                    mp.add(ProgressBar::new_spinner()).with_style(
                        ProgressStyle::with_template("{prefix:>10} {msg}")
                            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                    )
                };
                bar.set_prefix(inst.label.clone());
                inst.bar = Some(bar);
            }
        }
        Ok(())
    }

    /// Waits until every instance in `group` published its first stats message.
    fn wait_ready(&mut self, group: &[usize]) -> Result<(), RunError> {
        let deadline = Instant::now() + self.opts.ready_timeout;
        loop {
            self.collect_stats();
            self.supervise()?;
            if group
                .iter()
                .all(|&i| matches!(self.instances[i].phase, Phase::Ready | Phase::Finished))
            {
                return Ok(());
            }
            if termination_requested() {
                return Ok(());
            }
            if Instant::now() > deadline {
                let late = group
                    .iter()
                    .map(|&i| &self.instances[i])
                    .find(|i| !matches!(i.phase, Phase::Ready | Phase::Finished));
                if let Some(inst) = late {
                    return Err(RunError::NotReady {
                        label: inst.label.clone(),
                        secs: self.opts.ready_timeout.as_secs(),
                        log: inst.log_tail(),
                    });
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Reads every waiting stats message into the incarnation that sent it.
    fn collect_stats(&mut self) {
        let Ok(msgs) = self.stats.drain() else { return };
        for m in msgs {
            let Some(inst) = self
                .instances
                .iter_mut()
                .find(|i| i.kind.name == m.service_name() && i.instance == m.instance)
            else {
                continue;
            };
            let is_current = inst.incarnations.last().is_some_and(|c| c.pid == m.pid);
            if let Some(inc) = inst.incarnations.iter_mut().find(|c| c.pid == m.pid) {
                inc.last = Some(m);
            }
            if is_current && inst.phase == Phase::Starting {
                inst.phase = Phase::Ready;
            }
        }
    }

    /// Reaps exited children: a finished source is done, bad input fails the run, anything
    /// else is a crash to be restarted with backoff.
    fn supervise(&mut self) -> Result<(), RunError> {
        let now = Instant::now();
        for idx in 0..self.instances.len() {
            let inst = &mut self.instances[idx];
            if let Phase::Backoff(at) = inst.phase {
                if now >= at {
                    inst.restarts += 1;
                    self.console
                        .line(&format!("gcnloc run: restarting {}", inst.label));
                    self.spawn(idx)?;
                }
                continue;
            }
            let Some(child) = inst.child.as_mut() else {
                continue;
            };
            let status = match child.try_wait() {
                Ok(Some(s)) => s,
                _ => continue,
            };
            inst.child = None;
            // Release what the dead process held in shared memory, so a publisher blocked on
            // its full buffer goes on and its files leave /dev/shm.
            let _ = self.node.try_cleanup_dead_nodes();
            let inst = &mut self.instances[idx];
            if inst.kind.is_source && status.success() {
                inst.phase = Phase::Finished;
                continue;
            }
            if status.code() == Some(EXIT_BAD_INPUT) {
                // Let the reader threads deliver its last words first.
                std::thread::sleep(Duration::from_millis(100));
                return Err(RunError::BadInput {
                    label: inst.label.clone(),
                    message: inst.last_error_line(),
                });
            }
            if inst.started.elapsed() > HEALTHY_AFTER {
                inst.crashes_in_a_row = 0;
            }
            inst.crashes_in_a_row += 1;
            if inst.crashes_in_a_row > MAX_CONSECUTIVE_CRASHES {
                return Err(RunError::GaveUp {
                    label: inst.label.clone(),
                    times: inst.crashes_in_a_row - 1,
                    log: inst.log_tail(),
                });
            }
            let backoff = (RESTART_BACKOFF_START * 2u32.pow(inst.crashes_in_a_row - 1))
                .min(RESTART_BACKOFF_MAX);
            self.console.line(&format!(
                "gcnloc run: {} (pid {}) {}; restarting in {:.1} s",
                inst.label,
                inst.incarnations.last().map_or(0, |c| c.pid),
                describe_exit(status),
                backoff.as_secs_f64()
            ));
            inst.phase = Phase::Backoff(now + backoff);
        }
        Ok(())
    }

    /// Live progress: bars on a terminal, a plain line per service every 2 s otherwise. The
    /// source's line also carries the live top-1 of every scored topic (the teacher's
    /// `rank/*`, the student's `localization`) when the ground truth is known.
    fn show(&self, monitors: &[Monitor], last_plain: &mut Instant) {
        let plain = self.console.bars.is_none() && last_plain.elapsed() >= Duration::from_secs(2);
        let accuracy: Vec<String> = monitors
            .iter()
            .filter_map(|m| {
                let t = m.snapshot();
                (t.scored > 0).then(|| {
                    format!(
                        "{} {:.3}",
                        m.topic.name(),
                        t.correct as f64 / t.scored as f64
                    )
                })
            })
            .collect();
        for inst in &self.instances {
            let Some(s) = inst.current() else { continue };
            let mut line = status_line(inst, s);
            if inst.kind.is_source && !accuracy.is_empty() {
                line.push_str(&format!("; live top-1: {}", accuracy.join(", ")));
            }
            if let Some(bar) = &inst.bar {
                if inst.kind.is_source && s.progress_total > 0 {
                    bar.set_length(s.progress_total);
                    bar.set_position(s.progress_done);
                }
                bar.set_message(line);
            } else if plain {
                eprintln!("{:>10} {line}", inst.label);
            }
        }
        if plain {
            *last_plain = Instant::now();
        }
    }

    /// SIGTERM to every child, SIGKILL after a grace period.
    fn stop_all(&mut self) {
        for inst in &mut self.instances {
            if let Some(child) = &inst.child {
                // SAFETY: kill(2) on a pid we spawned and have not reaped.
                unsafe {
                    libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
                }
            }
        }
        let deadline = Instant::now() + STOP_GRACE;
        for inst in &mut self.instances {
            if let Some(mut child) = inst.child.take() {
                loop {
                    match child.try_wait() {
                        Ok(Some(_)) => break,
                        Ok(None) if Instant::now() < deadline => {
                            std::thread::sleep(Duration::from_millis(20))
                        }
                        _ => {
                            self.console.line(&format!(
                                "gcnloc run: {} did not stop within {} s; killing it",
                                inst.label,
                                STOP_GRACE.as_secs()
                            ));
                            let _ = child.kill();
                            let _ = child.wait();
                            break;
                        }
                    }
                }
            }
            if inst.phase != Phase::Finished {
                inst.phase = Phase::Stopped;
            }
        }
        let _ = self.node.try_cleanup_dead_nodes();
        // Last stats messages (Stopping) may still be in flight.
        std::thread::sleep(Duration::from_millis(50));
    }

    fn summary(&self, monitors: &[Monitor], finished: bool) -> Summary {
        let services = self
            .instances
            .iter()
            .map(|i| ServiceSummary {
                service: i.kind.name.to_string(),
                instance: i.instance,
                pids: i.incarnations.iter().map(|c| c.pid).collect(),
                restarts: i.restarts,
                processed: i.total(|s| s.processed),
                published: i.total(|s| s.published),
                dropped: i.total(|s| s.dropped),
                skipped: i.total(|s| s.skipped),
                p50_us: i.current().map_or(0.0, |s| s.total_p50_us),
                p99_us: i.current().map_or(0.0, |s| s.total_p99_us),
            })
            .collect();
        let optional: Vec<Topic> = self
            .pipeline
            .services
            .iter()
            .flat_map(|s| s.kind.optional_outputs.iter().copied())
            .collect();
        let topics = monitors
            .iter()
            .filter_map(|m| {
                let t = m.snapshot();
                // A topic that depends on the service's configuration and carried nothing
                // was not published at all: leave it out rather than call it lost.
                if t.received == 0 && optional.contains(&m.topic) {
                    return None;
                }
                let expected = self.expected(m.topic);
                let lost_ids = t.missing(expected);
                Some(TopicSummary {
                    topic: m.topic.name(),
                    expected,
                    received: t.received,
                    duplicates: t.duplicates,
                    lost: lost_ids.iter().map(|(a, b)| b - a + 1).sum(),
                    lost_ids,
                    scored: t.scored,
                    top1: (t.scored > 0).then(|| t.correct as f64 / t.scored as f64),
                })
            })
            .collect();
        Summary {
            pipeline: self.pipeline.path.display().to_string(),
            namespace: self.pipeline.namespace.as_str().to_string(),
            finished,
            services,
            topics,
        }
    }
}

fn status_line(inst: &Instance, s: &StatsMessage) -> String {
    let state = match (inst.phase, s.state()) {
        (Phase::Backoff(_), _) => "restarting",
        (Phase::Starting, _) => "starting",
        (_, Some(ServiceState::Finished)) | (Phase::Finished, _) => "finished",
        _ => "running",
    };
    format!(
        "{state}: {} done, {:.1}/s, p50 {:.0} µs, p99 {:.0} µs, dropped {}, skipped {}, queue {}, restarts {}",
        s.processed, s.window_rate_hz, s.window_p50_us, s.window_p99_us,
        inst.total(|m| m.dropped), inst.total(|m| m.skipped), s.queue_depth, inst.restarts
    )
}

fn describe_exit(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "exited".into(),
    }
}

fn print_summary(s: &Summary) {
    println!(
        "\n{:<12} {:>8} {:>9} {:>10} {:>10} {:>8} {:>8} {:>9} {:>9}",
        "service",
        "pid",
        "restarts",
        "processed",
        "published",
        "dropped",
        "skipped",
        "p50 µs",
        "p99 µs"
    );
    for v in &s.services {
        println!(
            "{:<12} {:>8} {:>9} {:>10} {:>10} {:>8} {:>8} {:>9.0} {:>9.0}",
            format!("{}#{}", v.service, v.instance),
            v.pids.last().copied().unwrap_or(0),
            v.restarts,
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
            "\n{:<18} {:>9} {:>9} {:>6} {:>7}  lost ids",
            "topic", "expected", "received", "lost", "top-1"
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
                "{:<18} {:>9} {:>9} {:>6} {:>7}  {}{more}",
                t.topic,
                t.expected,
                t.received,
                t.lost,
                top1,
                ids.join(", ")
            );
        }
    }
    println!(
        "\n{}",
        if s.finished {
            "replay finished"
        } else {
            "stopped before the end of the replay"
        }
    );
}

/// The folder of the running `gcnloc` binary, where cargo puts the service binaries too.
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}
