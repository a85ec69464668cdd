//! The supervisor: [`run`] starts a planned pipeline, restarts, stops and drains it. Why one
//! file: it is the supervisor's state (`Ctx`) and everything that
//! changes it — start, readiness, restart with what a restarted process is told, stalls, the
//! stop and the drain. The other modules take what they read as arguments and change nothing,
//! so one file holds every write to the supervisor's state.

use crate::accounts::Accounts;
use crate::display::Console;
use crate::error::RunError;
use crate::instance::{describe_exit, Incarnation, Instance, Phase};
use crate::monitor::Monitor;
use crate::options::{OnStall, RunOptions};
use crate::pipeline::Pipeline;
use crate::plan::Plan;
use crate::plan::Program;
use crate::summary::{print_summary, Summary};
use crate::{display, notify, plan, settings, summary};
use gcnloc_contract::dataflow::{OnRestart, Policy};
use gcnloc_contract::messages::ServiceState;
use gcnloc_contract::topics::Topic;
use gcnloc_contract::EXIT_BAD_INPUT;
use gcnloc_transport::runtime::{
    alive_nodes, create_node, install_signal_handler, release_namespace, termination_requested,
    termination_signal, StatsReader, STATS_PERIOD,
};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, IsTerminal};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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

/// Runs `pipeline` to its end. Returns the summary (also printed).
pub fn run(pipeline: &Pipeline, opts: &RunOptions) -> Result<Summary, RunError> {
    install_signal_handler();
    let tty = std::io::stderr().is_terminal();
    let console = Console {
        bars: tty.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr_with_hz(4))),
    };
    let ns = &pipeline.namespace;

    if let Some(path) = &opts.summary_json {
        let folder = path.parent().filter(|p| !p.as_os_str().is_empty());
        if let Some(folder) = folder.filter(|f| !f.is_dir()) {
            return Err(RunError::SummaryFolder {
                path: path.clone(),
                folder: folder.to_path_buf(),
            });
        }
    }
    // Every service's ports from its own arguments, and the dataflow checked, before
    // anything starts.
    let plan = plan::resolve(pipeline, &opts.bin_dir)?;
    let mut instances = Vec::new();
    for (node, (spec, planned)) in pipeline.services.iter().zip(&plan.nodes).enumerate() {
        for i in 0..spec.instances {
            instances.push(Instance {
                planned,
                node,
                instance: i,
                of: spec.instances,
                label: format!("{}#{i}", planned.name),
                args: spec.args.clone(),
                child: None,
                readers: Vec::new(),
                started: Instant::now(),
                phase: Phase::Starting,
                crashes_in_a_row: 0,
                restarts: 0,
                stalls: 0,
                incarnations: Vec::new(),
                log: Arc::new(Mutex::new(VecDeque::new())),
                bar: None,
                gave_up: None,
            });
        }
    }
    for (node, [option, value]) in settings::check_attribute_settings(pipeline, &plan)? {
        for inst in instances.iter_mut().filter(|i| i.node == node) {
            inst.args.extend([option.clone(), value.clone()]);
        }
        console.line(&format!(
            "gcnloc run: {} makes its images as the map's were made ({option} {value})",
            plan.nodes[node].name
        ));
    }
    for (i, topics) in plan.needless() {
        console.line(&format!(
            "gcnloc run: {} feeds nothing localization needs (it writes {} for nobody on the way \
             to it); leaving it out of {} would save its CPU",
            plan.nodes[i].name,
            topics
                .iter()
                .map(|t| t.name())
                .collect::<Vec<_>>()
                .join(", "),
            pipeline.path.display()
        ));
    }
    refuse_a_namespace_in_use(ns, &plan)?;
    // The launcher's own node: creating it removes what dead processes of this pipeline left.
    let node = create_node("launcher", ns)?;
    let stats = StatsReader::open(&node, ns)?;
    // Who may write each topic (the current processes of its declared writers): the
    // children and the monitors take frames from those only (gcnloc_transport::writers).
    let writers_file = std::env::temp_dir().join(format!(
        "gcnloc-{}-{}.writers.json",
        ns.as_str(),
        std::process::id()
    ));
    let mut monitors = Vec::new();
    for topic in plan.written_topics() {
        monitors.push(
            Monitor::start(ns, topic, &writers_file, plan.sequence_rule())
                .map_err(RunError::Monitor)?,
        );
    }

    let mut ctx = Ctx {
        pipeline,
        plan: &plan,
        opts,
        console: console.clone(),
        node,
        stats,
        instances,
        writers_file,
        ending: None,
        notifier: notify::Notifier::from_env(),
        history: summary::History::default(),
        ready_at: None,
        last_report: None,
    };
    let result = ctx.run_all(&monitors);
    if let Some(n) = &ctx.notifier {
        n.stopping();
    }
    ctx.stop_all();
    ctx.collect_stats();
    for inst in &ctx.instances {
        if let Some(b) = &inst.bar {
            b.finish_and_clear();
        }
    }
    let stopped_by = ctx.ending.map(|_| "SIGTERM");
    // A source whose input ended before its end (a far host lost or stopped).
    let input_lost = ctx
        .instances
        .iter()
        .filter(|i| i.role().source && i.gave_up.is_some())
        .map(|i| i.label.clone())
        .collect::<Vec<_>>();
    let summary = result.map(|finished| {
        let mut s = ctx.summary_now(&monitors, finished, false);
        s.stopped_by = stopped_by;
        s.input_lost = input_lost;
        s
    });
    drop(monitors);
    let _ = std::fs::remove_file(&ctx.writers_file);
    drop(ctx);
    release_namespace(ns);
    let summary = summary?;
    print_summary(&summary);
    if let Some(path) = &opts.summary_json {
        summary::write_json(path, &summary).map_err(|source| RunError::Summary {
            path: path.clone(),
            source,
        })?;
    }
    Ok(summary)
}

/// Another launcher, or processes of this pipeline's services, alive in `ns`: two runs in one
/// namespace would read each other's frames. Other nodes (a user's tool, a test's reader, a
/// recorder or a viewer, which may watch a run they did not start) are fine.
fn refuse_a_namespace_in_use(
    ns: &gcnloc_contract::topics::Namespace,
    plan: &Plan,
) -> Result<(), RunError> {
    let ours = |name: &str| {
        name == "launcher"
            || name.starts_with("monitor-")
            || plan
                .nodes
                .iter()
                .filter(|n| !n.ports.role.observer)
                .any(|n| {
                    name.strip_prefix(n.name.as_str())
                        .and_then(|r| r.strip_prefix('-'))
                        .is_some_and(|i| i.parse::<u32>().is_ok())
                })
    };
    let busy: Vec<String> = alive_nodes(ns)?
        .into_iter()
        .filter(|n| ours(&n.name))
        .map(|n| format!("{} (pid {})", n.name, n.pid))
        .collect();
    if busy.is_empty() {
        return Ok(());
    }
    Err(RunError::NamespaceInUse {
        namespace: ns.as_str().to_string(),
        who: busy.join(", "),
    })
}

struct Ctx<'a> {
    pipeline: &'a Pipeline,
    plan: &'a Plan,
    opts: &'a RunOptions,
    console: Console,
    node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    stats: StatsReader,
    instances: Vec<Instance<'a>>,
    /// The writers file of this run (gcnloc_transport::writers), named to every child.
    writers_file: PathBuf,
    /// Set when a SIGTERM ended an unbounded run: the sources were told to stop then, and
    /// the rest finishes what they sent (a source that exits now is not restarted).
    ending: Option<Instant>,
    /// systemd's notify socket, when it gave one.
    notifier: Option<notify::Notifier>,
    /// The counts of the last minute's reports (`--summary-every`).
    history: summary::History,
    /// When every entry was ready, and when the run last reported while it went on.
    ready_at: Option<Instant>,
    last_report: Option<Instant>,
}

impl Ctx<'_> {
    /// Starts everything and runs until the source finished (true) or a stop was requested
    /// (false).
    fn run_all(&mut self, monitors: &[Monitor]) -> Result<bool, RunError> {
        // Readers before writers, stage by stage against the dataflow (gcn, graph, teacher,
        // filters, source): every reader is subscribed before the service that feeds it opens
        // its output, so no frame is published to a reader that is not there yet.
        for group in self.start_order() {
            if termination_requested() {
                self.console
                    .line("gcnloc run: stop requested during start-up, stopping");
                return Ok(false);
            }
            for &i in &group {
                self.spawn(i, monitors)?;
            }
            self.wait_ready(&group, monitors)?;
        }
        self.console.line(&format!(
            "gcnloc run: {} services ready in namespace {:?}",
            self.instances.len(),
            self.pipeline.namespace.as_str()
        ));
        if let Some(n) = &mut self.notifier {
            n.ready();
        }
        self.ready_at = Some(Instant::now());

        let mut last_plain = Instant::now();
        let mut last_cleanup = Instant::now();
        let mut drain_since: Option<Instant> = None;
        loop {
            if termination_requested() && self.ending.is_none() {
                // SIGTERM (systemd's stop) ends an unbounded run as its source's end would:
                // the sources stop, the rest takes what they sent, and the run is counted up
                // to there. SIGINT, or a replay that has an end, stops it as it is.
                let sigterm = termination_signal() == Some(libc::SIGTERM);
                if !(sigterm && self.unbounded()) {
                    self.console
                        .line("gcnloc run: stop requested, stopping all services");
                    return Ok(false);
                }
                self.console.line(
                    "gcnloc run: SIGTERM: stopping the sources; the pipeline finishes what they \
                     sent, and the run is counted up to there",
                );
                self.stop_sources();
                self.ending = Some(Instant::now());
            }
            self.collect_stats();
            self.supervise(monitors)?;
            // What a dead reader outside the pipeline (a recorder killed by hand) holds is
            // released within a second, so its writers go on.
            if last_cleanup.elapsed() > Duration::from_secs(1) {
                let _ = self.node.try_cleanup_dead_nodes();
                last_cleanup = Instant::now();
            }
            self.find_stalls();
            display::show(&self.console, &self.instances, monitors, &mut last_plain);
            if let Some(n) = &mut self.notifier {
                n.tick(monitors);
            }
            self.report_while_running(monitors)?;
            let sources_done = self
                .instances
                .iter()
                .filter(|i| i.role().source)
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

    /// The run's summary now: since the start, with the last minute's counts; `running`: a
    /// report while it goes on (a message lost only once a later one of its topic arrived).
    fn summary_now(&mut self, monitors: &[Monitor], finished: bool, running: bool) -> Summary {
        let mut acc = self.accounts(monitors);
        acc.running = running;
        let window = self
            .opts
            .stall_after
            .unwrap_or(crate::options::DEFAULT_STALL_AFTER);
        acc.settling = running && self.ready_at.is_none_or(|t| t.elapsed() < window);
        let mut s = summary::summary(&acc, self.pipeline, finished || running);
        s.running = running;
        s.finished = finished;
        s.elapsed_s = self.ready_at.map_or(0.0, |t| t.elapsed().as_secs_f64());
        s.last_minute = Some(self.history.window(&s, monitors));
        s
    }

    /// Every `--summary-every`: the summary JSON rewritten (in one step) and, without a
    /// terminal, a log line (journald's) of what the run did since the start and in the
    /// last minute.
    fn report_while_running(&mut self, monitors: &[Monitor]) -> Result<(), RunError> {
        let Some(every) = self.opts.summary_every else {
            return Ok(());
        };
        if self.last_report.is_some_and(|t| t.elapsed() < every) {
            return Ok(());
        }
        self.last_report = Some(Instant::now());
        let s = self.summary_now(monitors, false, true);
        if let Some(path) = &self.opts.summary_json {
            summary::write_json(path, &s).map_err(|source| RunError::Summary {
                path: path.clone(),
                source,
            })?;
        }
        if self.console.bars.is_none() {
            self.console.line(&summary::log_line(&s));
        }
        Ok(())
    }

    /// Whether no source says it has an end: a camera, a stream, a looping replay, a bridge
    /// in (each reports a total of 0 frames), as far as their reports say.
    fn unbounded(&self) -> bool {
        let mut sources = self.instances.iter().filter(|i| i.role().source).peekable();
        sources.peek().is_some()
            && sources.all(|i| i.current().is_some_and(|s| s.progress_total == 0))
    }

    /// SIGTERM to every source (an unbounded run's stop: [`Ctx::ending`]).
    fn stop_sources(&mut self) {
        for inst in self.instances.iter_mut().filter(|i| i.role().source) {
            match &inst.child {
                // SAFETY: kill(2) on a pid we spawned and have not reaped.
                Some(child) => unsafe {
                    libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
                },
                // One waiting to be restarted is not.
                None if matches!(inst.phase, Phase::Backoff(_) | Phase::Starting) => {
                    inst.phase = Phase::Finished;
                }
                None => {}
            }
        }
    }

    /// The instances in groups to start one after the other: an entry after every entry
    /// that reads it ([`Plan::start_order`]).
    fn start_order(&self) -> Vec<Vec<usize>> {
        self.plan
            .start_order()
            .into_iter()
            .map(|nodes| {
                (0..self.instances.len())
                    .filter(|&i| nodes.contains(&self.instances[i].node))
                    .collect()
            })
            .collect()
    }

    /// True when every monitored topic has seen the source's last frame or stayed quiet.
    fn drained(&self, monitors: &[Monitor], since: Instant) -> bool {
        if since.elapsed() > DRAIN_MAX {
            return true;
        }
        // A process being restarted gets to finish its work first (a bridge out tells the far
        // host what the source published: stopped while starting, it would tell nothing).
        let restarting = self
            .instances
            .iter()
            .any(|i| !i.role().source && matches!(i.phase, Phase::Backoff(_) | Phase::Starting));
        if restarting {
            return false;
        }
        // The source's last message (Finished) gives the exact count; it was sent before the
        // process exited but may be read a moment after the exit was seen.
        let counted = self
            .instances
            .iter()
            .filter(|i| i.role().source)
            .all(|i| i.current().and_then(|s| s.state()) == Some(ServiceState::Finished));
        if !counted && since.elapsed() < DRAIN_QUIET {
            return false;
        }
        let frames = self.accounts(monitors).source_frames();
        monitors.iter().all(|m| {
            let t = m.snapshot();
            // A topic counted per sequence has no last id known in advance: it must go quiet.
            let complete = self.plan.counting(m.topic)
                == gcnloc_contract::dataflow::Counting::PerFrame
                && (frames == 0 || t.contains(frames - 1));
            let quiet = t.last_change.elapsed() > DRAIN_QUIET && since.elapsed() > DRAIN_QUIET;
            complete || quiet
        })
    }

    /// What the run counts, from the plan, the processes and the launcher's monitors.
    fn accounts<'m>(&'m self, monitors: &'m [Monitor]) -> Accounts<'m> {
        Accounts {
            plan: self.plan,
            instances: &self.instances,
            monitors,
            running: false,
            settling: false,
        }
    }

    /// Rewrites the writers file: every topic with the current process of each entry that
    /// writes it (called whenever a process starts, before it can publish).
    fn write_writers_file(&self) -> Result<(), RunError> {
        let mut writers = gcnloc_transport::writers::WriterPids::new();
        for topic in self.plan.written_topics() {
            writers.entry(topic.name()).or_default();
        }
        for inst in &self.instances {
            let Some(child) = &inst.child else { continue };
            for topic in self.plan.nodes[inst.node].ports.output_topics() {
                writers.entry(topic.name()).or_default().push(child.id());
            }
        }
        gcnloc_transport::writers::write(&self.writers_file, &writers).map_err(|source| {
            RunError::Writers {
                path: self.writers_file.clone(),
                source,
            }
        })
    }

    fn spawn(&mut self, idx: usize, monitors: &[Monitor]) -> Result<(), RunError> {
        let ns = self.pipeline.namespace.as_str().to_string();
        // A restarted process is told of the newest frame the pipeline saw (see OnRestart).
        let newest = match self.instances[idx].incarnations.is_empty() {
            true => None,
            false => monitors
                .iter()
                .find(|m| m.topic == Topic::FrameRgb)
                .and_then(|m| m.read(|t| t.newest)),
        };
        let inst = &mut self.instances[idx];
        let workdir = &self.pipeline.workdir;
        let (binary, own_args): (PathBuf, &[String]) = match &inst.planned.program {
            // A program given with a path runs from the pipeline file's folder, as its
            // arguments do; a bare name is looked up on PATH. Absolute: a relative program
            // path is taken from the child's working folder, which is already `workdir`
            // (`pipelines/../.venv/bin/python` from `pipelines/` was not found).
            Program::Outside(command) => match command.split_first() {
                Some((program, rest)) if program.contains('/') => (
                    std::path::absolute(workdir.join(program))
                        .unwrap_or_else(|_| workdir.join(program)),
                    rest,
                ),
                Some((program, rest)) => (PathBuf::from(program), rest),
                None => (PathBuf::new(), &[]),
            },
            Program::Gcnloc { binary, command } => (binary.clone(), command.as_slice()),
        };
        let mut cmd = Command::new(&binary);
        cmd.args(own_args)
            .args(&inst.args)
            .arg("--namespace")
            .arg(&ns)
            .arg("--instance")
            .arg(inst.instance.to_string())
            .arg("--instances")
            .arg(inst.of.to_string());
        let restarted = !inst.incarnations.is_empty();
        let mut first_id = 0;
        match (inst.role().on_restart, newest) {
            (OnRestart::Resume, Some((id, dataset_index))) => {
                cmd.arg("--first-id")
                    .arg((id + 1).to_string())
                    .arg("--resume-after")
                    .arg(dataset_index.to_string());
                first_id = id + 1;
            }
            (OnRestart::AfterFrame, Some((id, _))) => {
                cmd.arg("--after-frame").arg(id.to_string());
            }
            (OnRestart::FramesBefore, newest) if restarted => {
                let frames = newest.map_or(0, |(id, _)| id + 1);
                cmd.arg("--frames-before").arg(frames.to_string());
            }
            _ => {}
        }
        // Its memory locked by the program itself (a lock does not survive exec).
        if self.pipeline.services[inst.node].sched.lock_memory {
            cmd.env(gcnloc_transport::runtime::LOCK_MEMORY_ENV, "1");
        }
        cmd.current_dir(&self.pipeline.workdir)
            .env(gcnloc_transport::writers::ENV, &self.writers_file)
            // systemd's notifications are the launcher's to send, for the whole pipeline.
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: prctl is async-signal-safe; it makes the child stop if the launcher dies, so
        // no service outlives a killed launcher.
        unsafe {
            // Its entry's CPUs and real-time priority (crate::sched): they survive exec.
            let sched = self.pipeline.services[inst.node].sched.clone();
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                sched.apply_in_child()
            });
        }
        let mut child = cmd.spawn().map_err(|source| RunError::Spawn {
            label: inst.label.clone(),
            binary: binary.clone(),
            source,
        })?;
        if let Ok(mut l) = inst.log.lock() {
            l.clear();
        }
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
            let reader = std::thread::Builder::new()
                .name(format!("{label} output"))
                .spawn(move || {
                    for line in BufReader::new(stream).lines().map_while(Result::ok) {
                        console.line(&format!("[{label}] {line}"));
                        if let Ok(mut l) = log.lock() {
                            if l.len() == LOG_LINES_KEPT {
                                l.pop_front();
                            }
                            l.push_back(line);
                        }
                    }
                })
                .map_err(|source| RunError::Spawn {
                    label: inst.label.clone(),
                    binary: binary.clone(),
                    source,
                })?;
            inst.readers.push(reader);
        }
        // An entry scheduled its own way says how, as the kernel has it (its memory lock is
        // the program's to take: it refuses to start without it).
        let sched = &self.pipeline.services[inst.node].sched;
        if !sched.is_default() {
            let now = crate::sched::of_process(child.id()).unwrap_or_else(|| "gone".into());
            self.console.line(&format!(
                "gcnloc run: {} (pid {}) runs on {now}{} (asked: {sched})",
                inst.label,
                child.id(),
                match sched.lock_memory {
                    true => ", its memory locked as it starts",
                    false => "",
                }
            ));
        }
        inst.incarnations.push(Incarnation {
            pid: child.id(),
            last: None,
            last_heard: Instant::now(),
            first_id,
            stalled: false,
            excused: Instant::now(),
        });
        inst.child = Some(child);
        inst.started = Instant::now();
        inst.phase = Phase::Starting;
        if inst.bar.is_none() {
            if let Some(mp) = &self.console.bars {
                let bar = if inst.role().source {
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
        self.write_writers_file()
    }

    /// Waits until every instance in `group` published its first stats message.
    fn wait_ready(&mut self, group: &[usize], monitors: &[Monitor]) -> Result<(), RunError> {
        let deadline = Instant::now() + self.opts.ready_timeout;
        loop {
            self.collect_stats();
            self.supervise(monitors)?;
            self.ready_by_outputs(group);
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

    /// An outside program that sends no stats is ready once every output it declared has a
    /// publisher.
    fn ready_by_outputs(&mut self, group: &[usize]) {
        for &i in group {
            let inst = &self.instances[i];
            if !inst.is_outside() || inst.phase != Phase::Starting || inst.child.is_none() {
                continue;
            }
            let ns = &self.pipeline.namespace;
            // An observer (no outputs) is ready once started.
            let outputs = self.plan.nodes[inst.node].ports.output_topics();
            let published = outputs.iter().all(|&t| {
                gcnloc_transport::transport::frame_publishers(&self.node, ns, t)
                    .is_ok_and(|n| n > 0)
            });
            if published {
                self.instances[i].phase = Phase::Ready;
            }
        }
    }

    /// Reads every waiting stats message into the incarnation that sent it.
    fn collect_stats(&mut self) {
        let Ok(msgs) = self.stats.drain() else { return };
        for m in msgs {
            let Some(inst) = self
                .instances
                .iter_mut()
                .find(|i| i.name() == m.service_name() && i.instance == m.instance)
            else {
                continue;
            };
            let is_current = inst.incarnations.last().is_some_and(|c| c.pid == m.pid);
            if let Some(inc) = inst.incarnations.iter_mut().find(|c| c.pid == m.pid) {
                inc.last = Some(m);
                inc.last_heard = Instant::now();
            }
            if is_current && inst.phase == Phase::Starting {
                inst.phase = Phase::Ready;
            }
        }
    }

    /// A running service that has reported nothing for `stall_after`, while every service
    /// that reads its outputs still reports (so it is not merely held back by a full reader
    /// downstream), is stalled: said, counted, and (by default) killed to be restarted.
    fn find_stalls(&mut self) {
        let Some(limit) = self.opts.stall_after else {
            return;
        };
        let now = Instant::now();
        // How long each instance's current process has been silent (None: not running).
        let silence: Vec<Option<Duration>> = self
            .instances
            .iter()
            .map(
                // A process that never reported (an outside program without stats) cannot be
                // judged by its reports.
                |i| match (i.phase, i.child.is_some(), i.incarnations.last()) {
                    (Phase::Ready, true, Some(c)) if c.last.is_some() => {
                        Some(now.duration_since(c.last_heard))
                    }
                    _ => None,
                },
            )
            .collect();
        let waits = self.held_by_a_waiting_peer();
        for idx in 0..self.instances.len() {
            // Only a blocking reader can hold it back: a lossy one is skipped when full.
            let producer = self.instances[idx].node;
            let readers: Vec<usize> = (0..self.instances.len())
                .filter(|&r| self.plan.holds_back(self.instances[r].node, producer))
                .collect();
            // A reader that is starting or restarting holds its writers back: their silence
            // counts from when it is up again.
            let restarting = readers
                .iter()
                .any(|&r| matches!(self.instances[r].phase, Phase::Starting | Phase::Backoff(_)));
            let inst = &mut self.instances[idx];
            let Some(inc) = inst.incarnations.last_mut() else {
                continue;
            };
            // A writer held back by a peer that is not there yet (a bridge out whose far
            // host has not joined, through every blocking reader between) waits.
            if restarting || waits[idx] {
                inc.excused = now;
                continue;
            }
            let Some(quiet) = silence[idx].map(|s| s.min(now.duration_since(inc.excused))) else {
                continue;
            };
            if quiet <= limit || inc.stalled {
                continue;
            }
            // A reader silent since about when this one went quiet (reports come once a
            // second) is what holds it back: a full reader blocks its writer.
            let held_back = readers
                .iter()
                .any(|&r| silence[r].is_some_and(|s| s + STATS_PERIOD + STATS_PERIOD / 2 >= quiet));
            if held_back {
                continue;
            }
            // A reader that died (outside the pipeline: a recorder started by hand) holds its
            // writers back until its ports are released; then the writer goes on.
            if self.node.try_cleanup_dead_nodes().cleanups > 0 {
                inc.excused = now;
                continue;
            }
            // A blocking reader outside the pipeline that takes nothing (stopped, or too
            // slow) holds a healthy writer back: said once, and the writer is not killed for
            // it (restarting it would not help).
            if let Some(outside) = self.outside_reader(producer) {
                let inst = &mut self.instances[idx];
                let Some(inc) = inst.incarnations.last_mut() else {
                    continue;
                };
                inc.stalled = true;
                let what = format!(
                    "gcnloc run: {} (pid {}) has waited {:.0} s for a reader outside the \
                     pipeline: {outside}; it is not restarted (stop or resume that reader)",
                    inst.label,
                    inc.pid,
                    quiet.as_secs_f64()
                );
                self.console.line(&what);
                continue;
            }
            let inst = &mut self.instances[idx];
            let Some(inc) = inst.incarnations.last_mut() else {
                continue;
            };
            inc.stalled = true;
            inst.stalls += 1;
            let what = format!(
                "gcnloc run: {} (pid {}) is stalled: no report for {:.0} s while its readers are fine",
                inst.label,
                inc.pid,
                quiet.as_secs_f64()
            );
            match self.opts.on_stall {
                OnStall::Restart => {
                    self.console
                        .line(&format!("{what}; killing it to restart it"));
                    if let Some(child) = inst.child.as_mut() {
                        let _ = child.kill();
                    }
                }
                OnStall::Report => self.console.line(&what),
            }
        }
    }

    /// Per instance: whether a blocking reader of its outputs says it waits for a peer
    /// ([`ServiceState::Waiting`]), or is itself held back by one that does.
    fn held_by_a_waiting_peer(&self) -> Vec<bool> {
        // Per pipeline entry: one of its processes waits, or a blocking reader of it is held.
        let mut held = vec![false; self.plan.nodes.len()];
        for i in &self.instances {
            held[i.node] |= i.current().and_then(|s| s.state()) == Some(ServiceState::Waiting);
        }
        if held.iter().any(|&h| h) {
            // Up the chain of blocking readers, until nothing changes.
            let mut changed = true;
            while changed {
                changed = false;
                for e in self.plan.edges.iter().filter(|e| e.policy == Policy::Block) {
                    if held[e.to] && !held[e.from] {
                        held[e.from] = true;
                        changed = true;
                    }
                }
            }
        }
        // A waiting process itself is not held back (it reports).
        self.instances
            .iter()
            .map(|i| {
                self.plan
                    .edges
                    .iter()
                    .any(|e| e.from == i.node && e.policy == Policy::Block && held[e.to])
            })
            .collect()
    }

    /// A blocking reader of one of `node`'s topics that is none of the pipeline's (nor the
    /// launcher's monitor), described with the processes outside the pipeline that could be
    /// it; `None` when every blocking reader is the pipeline's.
    fn outside_reader(&self, node: usize) -> Option<String> {
        let ns = &self.pipeline.namespace;
        let topic = self.plan.nodes[node]
            .ports
            .output_topics()
            .into_iter()
            .find(|&t| {
                let ours = 1 + self
                    .plan
                    .edges
                    .iter()
                    .filter(|e| {
                        e.topic == t && e.policy == gcnloc_contract::dataflow::Policy::Block
                    })
                    .map(|e| self.plan.nodes[e.to].instances as usize)
                    .sum::<usize>();
                gcnloc_transport::transport::blocking_readers(&self.node, ns, t)
                    .is_ok_and(|n| n > ours)
            })?;
        let ours: Vec<u32> = self
            .instances
            .iter()
            .flat_map(|i| i.incarnations.iter().map(|c| c.pid))
            .chain([std::process::id()])
            .collect();
        let others: Vec<String> = alive_nodes(ns)
            .unwrap_or_default()
            .into_iter()
            .filter(|n| !ours.contains(&n.pid))
            .map(|n| format!("{} (pid {})", n.name, n.pid))
            .collect();
        Some(format!(
            "{} has a reader that is not in the pipeline file ({})",
            topic.name(),
            match others.is_empty() {
                true => "no other process of the namespace is alive".to_string(),
                false => others.join(", "),
            }
        ))
    }

    /// Reaps exited children: a finished source is done, bad input fails the run, anything
    /// else is a crash to be restarted with backoff.
    fn supervise(&mut self, monitors: &[Monitor]) -> Result<(), RunError> {
        let now = Instant::now();
        for idx in 0..self.instances.len() {
            let inst = &mut self.instances[idx];
            if let Phase::Backoff(at) = inst.phase {
                if inst.role().source && self.ending.is_some() {
                    inst.phase = Phase::Finished;
                    continue;
                }
                if now >= at {
                    inst.restarts += 1;
                    self.console
                        .line(&format!("gcnloc run: restarting {}", inst.label));
                    self.spawn(idx, monitors)?;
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
            inst.join_readers();
            // Release what the dead process held in shared memory, so a publisher blocked on
            // its full buffer goes on and its files leave /dev/shm.
            let _ = self.node.try_cleanup_dead_nodes();
            let inst = &mut self.instances[idx];
            // A source told to stop at the end of an unbounded run is done, however it ended.
            if inst.role().source && (status.success() || self.ending.is_some()) {
                inst.phase = Phase::Finished;
                continue;
            }
            // A source whose input went away for good (a bridge in whose far host is gone)
            // ended before its input's end: not restarted, the run degraded for it.
            if inst.role().source
                && status.code() == Some(i32::from(gcnloc_transport::service::EXIT_INPUT_LOST))
            {
                let why = inst.last_line();
                self.console.line(&format!(
                    "gcnloc run: {} ended before its input's end: {why}",
                    inst.label
                ));
                inst.gave_up = Some(why);
                inst.phase = Phase::Finished;
                continue;
            }
            if status.code() == Some(EXIT_BAD_INPUT) {
                let lines = inst.log_lines();
                // An observer (it writes nothing the pipeline reads: a recorder, a viewer, a
                // logger) that gives up on bad input it met while running — a recorder whose
                // disk is full — is not restarted into the same failure and holds nobody
                // back: the run goes on without it, and ends degraded naming it.
                let writes_nothing = self.plan.nodes[inst.node].ports.outputs().next().is_none();
                let observer = writes_nothing && (inst.role().observer || inst.is_outside());
                if observer && matches!(inst.phase, Phase::Ready) {
                    let why = inst.last_line();
                    self.console.line(&format!(
                        "gcnloc run: {} gave up (exit 2), not restarted; the run goes on: {why}",
                        inst.label
                    ));
                    inst.gave_up = Some(why);
                    inst.phase = Phase::Stopped;
                    continue;
                }
                return Err(RunError::BadInput {
                    label: inst.label.clone(),
                    message: if lines.is_empty() {
                        "(no message)".into()
                    } else {
                        lines.join("\n  ")
                    },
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
                inst.join_readers();
            }
            if inst.phase != Phase::Finished {
                inst.phase = Phase::Stopped;
            }
        }
        let _ = self.node.try_cleanup_dead_nodes();
        // Last stats messages (Stopping) may still be in flight.
        std::thread::sleep(Duration::from_millis(50));
    }
}
