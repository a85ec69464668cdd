//! The planned dataflow of a pipeline: every entry with the ports it declares (gcnloc's
//! services with `--ports`, outside programs in their entry), and every edge, topic by topic,
//! from the entry that writes it to each entry that reads it. `gcnloc run` starts, counts and
//! judges the pipeline from this plan alone, and `gcnloc pipeline check` shows it.
//!
//! A plan is refused, before anything starts, when an entry reads a topic it cannot run
//! without and nobody produces (naming who could), when two entries write one topic, when
//! the entries read each other in a cycle, or when a topic would have more readers or writers
//! than its limits allow.
//!
//! Why one file of ~700 lines (and its tests): a plan and every check made of it (producers,
//! writers, cycles, limits, what feeds the localization) read the same edge list, and its three
//! renderings (table, JSON, Graphviz) must show the same plan.

use super::pipeline::{Pipeline, ServiceSpec};
use gcnloc_contract::dataflow::{producers_hint, Counting, Policy, Ports};
use gcnloc_contract::topics::Topic;
use gcnloc_transport::transport::FRAME_LIMITS;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// One entry of the pipeline, the program it runs and the ports it declared.
#[derive(Debug, Clone)]
pub struct Node {
    pub name: String,
    pub program: Program,
    pub instances: u32,
    pub ports: Ports,
    /// How its processes are scheduled (`cpus`, `priority`, `lock_memory`).
    pub sched: crate::sched::Sched,
}

impl Node {
    /// The pipeline's source, as it declares itself.
    pub fn is_source(&self) -> bool {
        self.ports.role.source
    }
}

/// How the launcher starts an entry's processes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Program {
    /// One of gcnloc's programs, found by the entry's name in the binaries' folder
    /// ([`program`]), and the command of it the entry runs (`gcnloc record`, `gcnloc-bridge
    /// in`).
    Gcnloc {
        binary: PathBuf,
        command: Option<String>,
    },
    /// An outside program's command line, as its entry gives it.
    Outside(Vec<String>),
}

/// The gcnloc program an entry's name runs, from the programs in `bin_dir`: `gcnloc-<name>`
/// (the services: `canny` is `gcnloc-canny`), or for `<a>-<b>` the command `<b>` of
/// `gcnloc-<a>` (`bridge-in` is `gcnloc-bridge in`), or else the command `<name>` of
/// `gcnloc` itself (`record`, `replay`, `view`). No table of names: what the program is, it
/// says itself when asked for its ports.
pub fn program(spec: &ServiceSpec, bin_dir: &Path) -> Program {
    if spec.is_outside() {
        return Program::Outside(spec.command.clone());
    }
    let (binary, command) = service_program(&spec.name, bin_dir)
        .unwrap_or_else(|| (bin_dir.join("gcnloc"), Some(spec.name.clone())));
    Program::Gcnloc { binary, command }
}

/// The `gcnloc-…` program in `bin_dir` that `name` names, and its command: `gcnloc-<name>`,
/// or `gcnloc-<a>` with `<b>` for `<a>-<b>`.
fn service_program(name: &str, bin_dir: &Path) -> Option<(PathBuf, Option<String>)> {
    if let Some(program) = own_program(name, bin_dir) {
        return Some((program, None));
    }
    let (program, command) = name.split_once('-')?;
    own_program(program, bin_dir).map(|p| (p, Some(command.to_string())))
}

/// `gcnloc-<name>` in `bin_dir`, when there is one.
fn own_program(name: &str, bin_dir: &Path) -> Option<PathBuf> {
    Some(bin_dir.join(format!("gcnloc-{name}"))).filter(|p| p.is_file())
}

/// gcnloc's programs in `bin_dir` (`gcnloc-<name>`), by name, for a message about a name
/// that is none of them.
fn programs_in(bin_dir: &Path) -> String {
    let mut names: Vec<String> = std::fs::read_dir(bin_dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_file())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let rest = name.strip_prefix("gcnloc-")?;
            // cargo's hashed copies (`gcnloc-canny-0123abcd`) and its .d files are not programs.
            (!rest.contains('.') && !rest.contains('-')).then(|| rest.to_string())
        })
        .collect();
    names.sort();
    names.join(", ")
}

/// A topic from the entry that writes it to one that reads it (indices into the nodes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    pub topic: Topic,
    pub from: usize,
    pub to: usize,
    /// The reader's policy: a `block` reader holds its writer back while it is full.
    pub policy: Policy,
}

/// The resolved dataflow.
#[derive(Debug, Clone)]
pub struct Plan {
    pub path: PathBuf,
    pub namespace: String,
    pub nodes: Vec<Node>,
    pub edges: Vec<Edge>,
}

/// Why a pipeline's dataflow is refused; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("service binary {0} not found (build the workspace, or set --bin-dir)")]
    MissingBinary(PathBuf),
    #[error("cannot start {service} ({binary}) to read its ports: {source}")]
    Spawn {
        service: String,
        binary: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "pipeline file {path}: the arguments of service {service:?} are refused:\n  {message}"
    )]
    BadArgs {
        path: PathBuf,
        service: String,
        message: String,
    },
    #[error(
        "pipeline file {path}: service {service:?} reads {topic}{because}, which no service of \
         the pipeline produces: it could come from {hint}"
    )]
    NoProducer {
        path: PathBuf,
        service: String,
        topic: String,
        because: String,
        hint: String,
    },
    #[error(
        "pipeline file {path}: {topic} would have two writers, {first:?} and {second:?}: one \
         entry writes a topic (with `instances = N` for N processes of it)"
    )]
    TwoWriters {
        path: PathBuf,
        topic: String,
        first: String,
        second: String,
    },
    #[error("pipeline file {path}: the services read each other in a cycle: {cycle}")]
    Cycle { path: PathBuf, cycle: String },
    #[error("pipeline file {path}: {message}")]
    Limits { path: PathBuf, message: String },
    #[error(
        "pipeline file {path}: unknown service {name:?}: no program gcnloc-{name} in {bin_dir} \
         and no command {name} of gcnloc (its programs there: {known}; its own commands in a \
         pipeline: `gcnloc help`)"
    )]
    UnknownService {
        path: PathBuf,
        name: String,
        bin_dir: PathBuf,
        known: String,
    },
    #[error("pipeline file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// A pipeline that is wrong is the input's fault (exit 2 from `gcnloc run` / `gcnloc pipeline
/// check`); a machine that cannot run it (a program missing or not starting) is not (1).
impl gcnloc_contract::fail::Classify for PlanError {
    fn kind(&self) -> gcnloc_contract::fail::Kind {
        match self {
            PlanError::MissingBinary(_) | PlanError::Spawn { .. } => {
                gcnloc_contract::fail::Kind::Failed
            }
            _ => gcnloc_contract::fail::Kind::BadInput,
        }
    }
}

/// Asks every gcnloc service of `pipeline` for its ports (its own argument parser and, where
/// its ports depend on a map, its reading of the bundle: `--ports`), takes an outside
/// program's from its entry, and checks the dataflow.
pub fn resolve(pipeline: &Pipeline, bin_dir: &Path) -> Result<Plan, PlanError> {
    let invalid = |message: String| PlanError::Invalid {
        path: pipeline.path.clone(),
        message,
    };
    let mut nodes = Vec::new();
    for spec in &pipeline.services {
        let program = program(spec, bin_dir);
        let ports = match &program {
            Program::Outside(_) => {
                // (Only the exact name: `teacher-py` is no gcnloc program's.)
                if own_program(&spec.name, bin_dir).is_some() {
                    return Err(invalid(format!(
                        "service {:?} is the name of one of gcnloc's services; give an outside \
                         program another name",
                        spec.name
                    )));
                }
                // (The entry's own ports: the file refuses an outside entry without any.)
                spec.declared.clone().unwrap_or_default()
            }
            Program::Gcnloc { binary, command } => {
                declared_by(spec, (binary, command.as_deref()), pipeline, bin_dir)?
            }
        };
        nodes.push(Node {
            name: spec.name.clone(),
            program,
            instances: spec.instances,
            ports,
            sched: spec.sched.clone(),
        });
    }
    let sources: Vec<&str> = nodes
        .iter()
        .filter(|n| n.is_source())
        .map(|n| n.name.as_str())
        .collect();
    match sources[..] {
        [] => {
            return Err(invalid(
                "no source service: nothing would feed the pipeline".into(),
            ))
        }
        [_] => {}
        _ => {
            return Err(invalid(format!(
                "{} are both sources: a pipeline has one",
                sources.join(" and ")
            )))
        }
    }
    Plan::new(&pipeline.path, pipeline.namespace.as_str(), nodes)
}

/// What a gcnloc service prints with `--ports` after its own arguments: it parses them (an
/// unknown or malformed one is refused with the service's whole message) and opens the files
/// its ports depend on.
fn declared_by(
    spec: &ServiceSpec,
    (binary, command): (&Path, Option<&str>),
    pipeline: &Pipeline,
    bin_dir: &Path,
) -> Result<Ports, PlanError> {
    if !binary.is_file() {
        return Err(PlanError::MissingBinary(binary.to_path_buf()));
    }
    let out = Command::new(binary)
        .args(command)
        .args(&spec.args)
        .args(["--namespace", pipeline.namespace.as_str()])
        .args(["--instances", &spec.instances.to_string(), "--ports"])
        .current_dir(&pipeline.workdir)
        .stdin(Stdio::null())
        .output()
        .map_err(|source| PlanError::Spawn {
            service: spec.name.clone(),
            binary: binary.to_path_buf(),
            source,
        })?;
    let refused = |message: String| PlanError::BadArgs {
        path: pipeline.path.clone(),
        service: spec.name.clone(),
        message: message.trim_end().replace('\n', "\n  "),
    };
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        // `gcnloc <name>` for a name that is none of gcnloc's programs or commands.
        if binary.file_name() == Some("gcnloc".as_ref()) && err.contains("unrecognized subcommand")
        {
            return Err(PlanError::UnknownService {
                path: pipeline.path.clone(),
                name: spec.name.clone(),
                bin_dir: bin_dir.to_path_buf(),
                known: programs_in(bin_dir),
            });
        }
        return Err(refused(err.into_owned()));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    Ports::from_json(last)
        .map_err(|e| refused(format!("its --ports answer is not a declaration: {e}")))
}

impl Plan {
    /// The edges between `nodes`, checked (see the module docs).
    pub fn new(path: &Path, namespace: &str, nodes: Vec<Node>) -> Result<Self, PlanError> {
        let path = path.to_path_buf();
        // The writer of each topic: one entry that declares it for every input; an entry that
        // only may write it (a bridge in without --topics: whatever the far side sends) yields
        // to one that does.
        let mut writer: Vec<(Topic, usize, bool)> = Vec::new();
        for (i, n) in nodes.iter().enumerate() {
            for p in n.ports.outputs() {
                match writer.iter_mut().find(|(t, _, _)| *t == p.topic) {
                    Some((_, first, required)) if *first != i && *required && p.required => {
                        return Err(PlanError::TwoWriters {
                            path,
                            topic: p.topic.name(),
                            first: nodes[*first].name.clone(),
                            second: n.name.clone(),
                        });
                    }
                    Some((_, first, required)) => {
                        if p.required && !*required {
                            (*first, *required) = (i, true);
                        }
                    }
                    None => writer.push((p.topic, i, p.required)),
                }
            }
        }
        let writer: Vec<(Topic, usize)> = writer.into_iter().map(|(t, w, _)| (t, w)).collect();
        let mut edges = Vec::new();
        for (to, n) in nodes.iter().enumerate() {
            for p in n.ports.inputs() {
                match writer.iter().find(|(t, _)| *t == p.topic) {
                    Some(&(_, from)) => edges.push(Edge {
                        topic: p.topic,
                        from,
                        to,
                        policy: p.policy,
                    }),
                    None if p.required => {
                        return Err(PlanError::NoProducer {
                            path,
                            service: n.name.clone(),
                            topic: p.topic.name(),
                            because: p
                                .because
                                .as_ref()
                                .map_or(String::new(), |b| format!(" ({b})")),
                            hint: producers_hint(p.topic),
                        })
                    }
                    None => {}
                }
            }
        }
        let plan = Self {
            path,
            namespace: namespace.to_string(),
            nodes,
            edges,
        };
        plan.check_cycles()?;
        plan.check_limits()?;
        Ok(plan)
    }

    /// Whether `reader` reads anything `writer` writes.
    #[cfg(test)]
    pub fn reads(&self, reader: usize, writer: usize) -> bool {
        self.edges
            .iter()
            .any(|e| e.to == reader && e.from == writer)
    }

    /// Whether `reader` can hold `writer` back: it reads one of its topics as `block`.
    pub fn holds_back(&self, reader: usize, writer: usize) -> bool {
        self.edges
            .iter()
            .any(|e| e.to == reader && e.from == writer && e.policy == Policy::Block)
    }

    /// Every topic some entry writes, once, in the order of the entries.
    pub fn written_topics(&self) -> Vec<Topic> {
        let mut out = Vec::new();
        for n in &self.nodes {
            for t in n.ports.output_topics() {
                if !out.contains(&t) {
                    out.push(t);
                }
            }
        }
        out
    }

    /// The sequence rule the graph entry declared (the graphs a run should have), if any.
    pub fn sequence_rule(&self) -> Option<gcnloc_contract::dataflow::SequenceRule> {
        self.writer(Topic::Graph)
            .and_then(|w| self.nodes[w].ports.sequences)
    }

    /// The entry that writes `topic` (one that declares it for every input before one that
    /// only may write it).
    pub fn writer(&self, topic: Topic) -> Option<usize> {
        let declares = |required: bool| {
            self.nodes.iter().position(|n| {
                n.ports
                    .outputs()
                    .any(|p| p.topic == topic && (p.required || !required))
            })
        };
        declares(true).or_else(|| declares(false))
    }

    /// How `topic`'s messages are counted, as its writer declares it (per frame or per view
    /// sequence).
    pub fn counting(&self, topic: Topic) -> Counting {
        self.writer(topic)
            .and_then(|w| self.nodes[w].ports.outputs().find(|p| p.topic == topic))
            .map_or(Counting::of(topic), |p| p.counting)
    }

    /// Whether the entry that writes `topic` publishes it for every input (a run in which it
    /// carried nothing lost it), rather than when its input has it (a replay's topics).
    pub fn always_written(&self, topic: Topic) -> bool {
        self.nodes
            .iter()
            .flat_map(|n| n.ports.outputs())
            .any(|p| p.topic == topic && p.required)
    }

    /// The topics on which each message of `node` is one input it processed: how the work of
    /// a process that died before its last report is counted. A source's frames; a stage's
    /// main outputs (not the side outputs it writes with them: class ids, image lists, boxes).
    pub fn counted_on(&self, node: usize) -> Vec<Topic> {
        let n = &self.nodes[node];
        n.ports
            .output_topics()
            .into_iter()
            .filter(|&t| match n.is_source() {
                true => t == Topic::FrameRgb,
                false => !matches!(
                    t,
                    Topic::FrameSegmentIds
                        | Topic::Images(..)
                        | Topic::RankBox(_)
                        | Topic::FrameStereoLeft
                        | Topic::FrameStereoRight
                ),
            })
            .collect()
    }

    /// The entries in groups to start one after the other: an entry after every entry that
    /// reads it, so no frame is published to a reader that is not there yet.
    pub fn start_order(&self) -> Vec<Vec<usize>> {
        // The plan has no cycles but through lossy readers (`check_cycles`), whose edges back
        // are left out: the depth of a node is the longest chain of readers below it.
        fn depth(plan: &Plan, node: usize, memo: &mut Vec<Option<usize>>) -> usize {
            if let Some(d) = memo[node] {
                return d;
            }
            let readers: Vec<usize> = plan
                .edges
                .iter()
                .filter(|e| e.from == node && e.to != node && !plan.is_back_edge(e))
                .map(|e| e.to)
                .collect();
            let d = readers
                .into_iter()
                .map(|r| 1 + depth(plan, r, memo))
                .max()
                .unwrap_or(0);
            memo[node] = Some(d);
            d
        }
        let mut memo = vec![None; self.nodes.len()];
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for i in 0..self.nodes.len() {
            let d = depth(self, i, &mut memo);
            if groups.len() <= d {
                groups.resize(d + 1, Vec::new());
            }
            groups[d].push(i);
        }
        groups.retain(|g| !g.is_empty());
        groups
    }

    /// Whether `e` closes a cycle through a lossy reader (gcnloc-ros reads the poses of the
    /// frames it publishes): such a reader never holds its writer back, so the cycle cannot
    /// stall, and it is started with its writer's own readers, not before them.
    fn is_back_edge(&self, e: &Edge) -> bool {
        e.policy == Policy::Lossy && self.reaches(e.to, e.from)
    }

    /// Whether `to` reads, through any chain of readers, what `from` writes.
    fn reaches(&self, from: usize, to: usize) -> bool {
        let (mut seen, mut stack) = (vec![false; self.nodes.len()], vec![from]);
        while let Some(n) = stack.pop() {
            if n == to {
                return true;
            }
            if std::mem::replace(&mut seen[n], true) {
                continue;
            }
            stack.extend(self.edges.iter().filter(|e| e.from == n).map(|e| e.to));
        }
        false
    }

    /// A cycle of entries reading each other, named in order (a cycle that goes through a
    /// lossy reader is not one: it never holds its writer back).
    fn check_cycles(&self) -> Result<(), PlanError> {
        // 0 unvisited, 1 on the current path, 2 done.
        fn visit(
            plan: &Plan,
            n: usize,
            state: &mut [u8],
            path: &mut Vec<usize>,
        ) -> Option<Vec<usize>> {
            state[n] = 1;
            path.push(n);
            for e in plan
                .edges
                .iter()
                .filter(|e| e.from == n && e.policy != Policy::Lossy)
            {
                match state[e.to] {
                    1 => {
                        let start = path.iter().position(|&p| p == e.to).unwrap_or(0);
                        let mut cycle = path[start..].to_vec();
                        cycle.push(e.to);
                        return Some(cycle);
                    }
                    0 => {
                        if let Some(c) = visit(plan, e.to, state, path) {
                            return Some(c);
                        }
                    }
                    _ => {}
                }
            }
            path.pop();
            state[n] = 2;
            None
        }
        let mut state = vec![0u8; self.nodes.len()];
        for n in 0..self.nodes.len() {
            if state[n] == 0 {
                if let Some(cycle) = visit(self, n, &mut state, &mut Vec::new()) {
                    let steps: Vec<String> = cycle
                        .windows(2)
                        .map(|w| {
                            let topic = self
                                .edges
                                .iter()
                                .find(|e| e.from == w[0] && e.to == w[1])
                                .map_or(String::new(), |e| e.topic.name());
                            format!("{} → ({topic}) → ", self.nodes[w[0]].name)
                        })
                        .collect();
                    return Err(PlanError::Cycle {
                        path: self.path.clone(),
                        cycle: format!("{}{}", steps.concat(), self.nodes[cycle[0]].name),
                    });
                }
            }
        }
        Ok(())
    }

    /// Readers and writers per topic within the topics' limits (the launcher's monitor reads
    /// every written topic too).
    fn check_limits(&self) -> Result<(), PlanError> {
        let limits = |message: String| PlanError::Limits {
            path: self.path.clone(),
            message,
        };
        for topic in self.written_topics() {
            let readers: Vec<&Node> = self
                .edges
                .iter()
                .filter(|e| e.topic == topic)
                .map(|e| &self.nodes[e.to])
                .collect();
            let count = 1 + readers.iter().map(|n| n.instances).sum::<u32>();
            if count as usize > FRAME_LIMITS.max_subscribers {
                return Err(limits(format!(
                    "{} would have {count} readers ({}, the launcher's monitor), more than the \
                     {} a topic allows: lower `instances`",
                    topic.name(),
                    readers
                        .iter()
                        .map(|n| format!("{} × {}", n.name, n.instances))
                        .collect::<Vec<_>>()
                        .join(", "),
                    FRAME_LIMITS.max_subscribers
                )));
            }
        }
        let max_writers = FRAME_LIMITS.max_publishers as u32 - 1;
        for n in &self.nodes {
            if n.instances > max_writers && n.ports.outputs().next().is_some() {
                return Err(limits(format!(
                    "service {:?} has instances = {}, but at most {max_writers} processes can \
                     write one topic",
                    n.name, n.instances
                )));
            }
        }
        Ok(())
    }

    /// The entries whose outputs feed nothing the pipeline's result (`localization`) needs,
    /// each with the outputs it writes for nobody: following each needed topic back through
    /// what it is made of (an output's `from`, else all its writer's inputs). Empty when no
    /// entry writes the result. An observer (no outputs) is never one of them.
    pub fn needless(&self) -> Vec<(usize, Vec<Topic>)> {
        let Some(result) = self
            .writer(Topic::Localization)
            .map(|_| Topic::Localization)
        else {
            return Vec::new();
        };
        let mut needed = vec![result];
        let mut i = 0;
        while i < needed.len() {
            let topic = needed[i];
            i += 1;
            let Some(w) = self.writer(topic) else {
                continue;
            };
            let node = &self.nodes[w];
            let made_of: Vec<Topic> = match node.ports.outputs().find(|p| p.topic == topic) {
                Some(p) if !p.from.is_empty() => p.from.clone(),
                _ => node.ports.input_topics(),
            };
            for t in made_of {
                if !needed.contains(&t) {
                    needed.push(t);
                }
            }
        }
        self.nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| n.ports.outputs().next().is_some())
            .filter(|(_, n)| n.ports.outputs().all(|p| !needed.contains(&p.topic)))
            .map(|(i, n)| (i, n.ports.output_topics()))
            .collect()
    }

    /// The ports that depend on a file or an option (a map's student, `--attributes`).
    fn depends(&self) -> Vec<(usize, &gcnloc_contract::dataflow::Port)> {
        self.nodes
            .iter()
            .enumerate()
            .flat_map(|(i, n)| n.ports.ports.iter().map(move |p| (i, p)))
            .filter(|(_, p)| p.because.is_some())
            .collect()
    }

    /// The plan as a table, for people.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let processes: u32 = self.nodes.iter().map(|n| n.instances).sum();
        let _ = writeln!(
            s,
            "pipeline {} (namespace {}): {} entries, {processes} processes",
            self.path.display(),
            self.namespace,
            self.nodes.len()
        );
        let _ = writeln!(
            s,
            "\n{:<14} {:>9}  {:<40} writes",
            "entry", "instances", "reads"
        );
        for n in &self.nodes {
            let list = |ports: Vec<String>| match ports.is_empty() {
                true => "-".to_string(),
                false => ports.join(", "),
            };
            let reads = list(
                n.ports
                    .inputs()
                    .map(|p| match p.policy {
                        Policy::Lossy => format!("{} (lossy)", p.topic.name()),
                        Policy::Block => p.topic.name(),
                    })
                    .collect(),
            );
            let writes = list(n.ports.outputs().map(|p| p.topic.name()).collect());
            let _ = writeln!(s, "{:<14} {:>9}  {reads:<40} {writes}", n.name, n.instances);
        }
        let _ = writeln!(
            s,
            "\n{:<20} {:<14} {:<14} policy",
            "topic", "writer", "reader"
        );
        for e in &self.edges {
            let _ = writeln!(
                s,
                "{:<20} {:<14} {:<14} {}",
                e.topic.name(),
                self.nodes[e.from].name,
                self.nodes[e.to].name,
                e.policy.name()
            );
        }
        for (i, topics) in self.needless() {
            let _ = writeln!(
                s,
                "\n{} feeds nothing localization needs (it writes {} for nobody on the way to \
                 it): leave it out to save its CPU",
                self.nodes[i].name,
                topics
                    .iter()
                    .map(|t| t.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let scheduled: Vec<&Node> = self
            .nodes
            .iter()
            .filter(|n| !n.sched.is_default())
            .collect();
        if !scheduled.is_empty() {
            let _ = writeln!(s, "\nscheduling:");
            for n in scheduled {
                let _ = writeln!(s, "  {}: {}", n.name, n.sched);
            }
        }
        let depends = self.depends();
        if !depends.is_empty() {
            let _ = writeln!(s, "\nports that depend on a file or an option:");
            for (i, p) in depends {
                let way = match p.direction {
                    gcnloc_contract::dataflow::Direction::Input => "reads",
                    gcnloc_contract::dataflow::Direction::Output => "writes",
                };
                let _ = writeln!(
                    s,
                    "  {} {way} {}: {}",
                    self.nodes[i].name,
                    p.topic.name(),
                    p.because.as_deref().unwrap_or("")
                );
            }
        }
        s
    }

    /// The plan as JSON: the entries with their ports, the edges, and what depends on a file
    /// or an option.
    pub fn json(&self) -> serde_json::Value {
        #[derive(Serialize)]
        struct EdgeJson<'a> {
            topic: String,
            from: &'a str,
            to: &'a str,
            policy: Policy,
        }
        let nodes: Vec<serde_json::Value> = self
            .nodes
            .iter()
            .map(|n| {
                serde_json::json!({
                    "name": n.name, "instances": n.instances, "source": n.is_source(),
                    "ports": n.ports.ports, "map": n.ports.map, "makes": n.ports.makes,
                    "sched": n.sched,
                })
            })
            .collect();
        let edges: Vec<EdgeJson> = self
            .edges
            .iter()
            .map(|e| EdgeJson {
                topic: e.topic.name(),
                from: &self.nodes[e.from].name,
                to: &self.nodes[e.to].name,
                policy: e.policy,
            })
            .collect();
        let depends: Vec<serde_json::Value> = self
            .depends()
            .into_iter()
            .map(|(i, p)| {
                serde_json::json!({"service": self.nodes[i].name, "topic": p.topic.name(),
                    "direction": p.direction, "because": p.because})
            })
            .collect();
        let needless: Vec<&str> = self
            .needless()
            .into_iter()
            .map(|(i, _)| self.nodes[i].name.as_str())
            .collect();
        serde_json::json!({
            "pipeline": self.path.display().to_string(),
            "namespace": self.namespace,
            "nodes": nodes,
            "edges": edges,
            "depends": depends,
            "needless": needless,
        })
    }

    /// The plan as a Graphviz digraph: an entry a box, an edge a topic (dashed: a lossy
    /// reader), the topics nobody in the pipeline reads as plain text at the end.
    pub fn dot(&self) -> String {
        let q = |s: &str| format!("\"{}\"", s.replace('"', "\\\""));
        let mut s = String::from(
            "digraph gcnloc {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n  \
             edge [fontname=\"Helvetica\", fontsize=10];\n",
        );
        for n in &self.nodes {
            let label = match n.instances {
                1 => n.name.clone(),
                k => format!("{} ×{k}", n.name),
            };
            let style = if n.is_source() { ", style=bold" } else { "" };
            let _ = writeln!(s, "  {} [label={}{style}];", q(&n.name), q(&label));
        }
        for e in &self.edges {
            let dashed = match e.policy {
                Policy::Lossy => ", style=dashed",
                Policy::Block => "",
            };
            let _ = writeln!(
                s,
                "  {} -> {} [label={}{dashed}];",
                q(&self.nodes[e.from].name),
                q(&self.nodes[e.to].name),
                q(&e.topic.name())
            );
        }
        for (i, n) in self.nodes.iter().enumerate() {
            for t in n.ports.output_topics() {
                if !self.edges.iter().any(|e| e.topic == t) {
                    let id = format!("out {}", t.name());
                    let _ = writeln!(
                        s,
                        "  {} [shape=plaintext, label={}];\n  {} -> {};",
                        q(&id),
                        q(&t.name()),
                        q(&self.nodes[i].name),
                        q(&id)
                    );
                }
            }
        }
        s.push_str("}\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gcnloc_contract::dataflow;
    use gcnloc_contract::messages::Attribute;

    fn node(name: &str, instances: u32, ports: Ports) -> Node {
        Node {
            name: name.into(),
            program: Program::Outside(vec![name.into()]),
            instances,
            ports,
            sched: Default::default(),
        }
    }

    /// A folder of programs that answer `--ports` as gcnloc's do, each with the declaration
    /// given for it (`gcnloc-<name>`, or `gcnloc-<a>` per command; `gcnloc` per command,
    /// refusing others as clap does).
    fn fake_bin(tag: &str, programs: &[(&str, &[(&str, Ports)])]) -> PathBuf {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = std::env::temp_dir().join(format!("gcnloc-plan-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (file, answers) in programs {
            let mut script = String::from("#!/bin/sh\ncase \"$1\" in\n");
            for (command, ports) in answers.iter() {
                let pattern = if command.is_empty() { "*" } else { command };
                script += &format!("{pattern}) echo '{}' ;;\n", ports.to_json());
            }
            script += "*) echo \"error: unrecognized subcommand '$1'\" >&2; exit 2 ;;\nesac\n";
            let path = dir.join(file);
            std::fs::write(&path, script).unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        }
        dir
    }

    /// A pipeline file in `dir` (where its programs run).
    fn pipeline(dir: &Path, text: &str) -> Pipeline {
        Pipeline::parse(&dir.join("p.toml"), text).unwrap()
    }

    /// An entry's name finds its program by the rule, with no table, and what the program is
    /// — the source, an observer, what a restarted one is told, the file it writes — comes
    /// from its own declaration.
    #[test]
    fn names_find_their_programs_and_programs_say_what_they_are() {
        use gcnloc_contract::dataflow::{OnRestart, Role};
        let topics = [Topic::FrameRgb];
        let recorder = Ports {
            writes: Some(PathBuf::from("/tmp/run.mcap")),
            ..dataflow::record(&topics, false)
        };
        let canny = dataflow::canny();
        let bin = fake_bin(
            "rule",
            &[
                (
                    "gcnloc-bridge",
                    &[
                        (
                            "in",
                            dataflow::relay_in(&topics, false, "far", OnRestart::Nothing),
                        ),
                        ("out", dataflow::bridge_out(&topics)),
                    ],
                ),
                ("gcnloc-canny", &[("", canny)]),
                ("gcnloc", &[("record", recorder)]),
            ],
        );
        let p = pipeline(
            &bin,
            "[[service]]\nname = \"bridge-in\"\n[[service]]\nname = \"canny\"\n\
             [[service]]\nname = \"record\"\n[[service]]\nname = \"bridge-out\"\n",
        );
        let plan = resolve(&p, &bin).unwrap();
        let at = |name: &str| plan.nodes.iter().find(|n| n.name == name).unwrap();
        assert_eq!(
            at("bridge-in").program,
            Program::Gcnloc {
                binary: bin.join("gcnloc-bridge"),
                command: Some("in".into())
            }
        );
        assert_eq!(at("bridge-in").ports.role, Role::source(OnRestart::Nothing));
        assert_eq!(
            at("canny").program,
            Program::Gcnloc {
                binary: bin.join("gcnloc-canny"),
                command: None
            }
        );
        assert!(at("canny").ports.role.is_stage());
        let record = at("record");
        assert_eq!(
            record.program,
            Program::Gcnloc {
                binary: bin.join("gcnloc"),
                command: Some("record".into())
            }
        );
        assert!(record.ports.role.observer && !record.is_source());
        assert_eq!(
            record.ports.writes.as_deref(),
            Some(Path::new("/tmp/run.mcap"))
        );
        assert_eq!(
            at("bridge-out").ports.role.on_restart,
            OnRestart::FramesBefore
        );
        let _ = std::fs::remove_dir_all(&bin);
    }

    /// Names that are no program, pipelines without a source or with two, and an outside
    /// program under a service's name are refused when planned, naming the file.
    #[test]
    fn what_the_programs_declare_is_checked_when_planned() {
        use gcnloc_contract::dataflow::OnRestart;
        let topics = [Topic::FrameRgb];
        let source = dataflow::source(false, Policy::Block);
        let bin = fake_bin(
            "refused",
            &[
                ("gcnloc-source", &[("", source)]),
                ("gcnloc-canny", &[("", dataflow::canny())]),
                (
                    "gcnloc-bridge",
                    &[(
                        "in",
                        dataflow::relay_in(&topics, false, "far", OnRestart::Nothing),
                    )],
                ),
                ("gcnloc", &[("view", dataflow::view(&topics))]),
            ],
        );
        for (text, expect) in [
            (
                "[[service]]\nname = \"sorce\"\n",
                vec!["unknown service \"sorce\"", "canny, source", "p.toml"],
            ),
            (
                "[[service]]\nname = \"canny\"\n",
                vec!["no source service", "p.toml"],
            ),
            (
                "[[service]]\nname = \"source\"\n[[service]]\nname = \"bridge-in\"\n",
                vec!["source and bridge-in are both sources"],
            ),
            (
                "[[service]]\nname = \"source\"\n[[service]]\nname = \"canny\"\n\
                 command = [\"x\"]\noutputs = [\"rank/rgb\"]\n",
                vec!["\"canny\" is the name of one of gcnloc's services"],
            ),
        ] {
            let e = resolve(&pipeline(&bin, text), &bin)
                .unwrap_err()
                .to_string();
            assert!(expect.iter().all(|x| e.contains(x)), "{text}: {e}");
        }
        // A viewer of it and the source plan.
        let p = pipeline(
            &bin,
            "[[service]]\nname = \"source\"\n[[service]]\nname = \"view\"\n",
        );
        let plan = resolve(&p, &bin).unwrap();
        assert!(plan.nodes[0].is_source() && plan.nodes[1].ports.role.observer);
        let _ = std::fs::remove_dir_all(&bin);
    }

    fn plan(nodes: Vec<Node>) -> Result<Plan, PlanError> {
        Plan::new(Path::new("pipes/p.toml"), "ns", nodes)
    }

    fn localizer() -> Vec<Node> {
        use gcnloc_contract::graph::{GraphSpec, NodeFeature};
        let spec = GraphSpec {
            feature: NodeFeature::NearestImages,
            ..GraphSpec::mvil(vec![Attribute::Rgb, Attribute::Canny])
        };
        vec![
            node("source", 1, dataflow::source(false, Policy::Block)),
            node("canny", 1, dataflow::canny()),
            node(
                "teacher",
                1,
                dataflow::teacher(
                    &[Attribute::Rgb, Attribute::Canny],
                    Some(("--images", &[Attribute::Rgb, Attribute::Canny])),
                    1,
                    false,
                    "the map",
                ),
            ),
            node(
                "graph",
                1,
                dataflow::graph(&spec, 1, "the student of m reads it"),
            ),
            node("gcn", 1, dataflow::gcn()),
            node(
                "view",
                1,
                dataflow::view(&[Topic::FrameRgb, Topic::Localization]),
            ),
        ]
    }

    #[test]
    fn edges_go_topic_by_topic_from_writer_to_reader() {
        let p = plan(localizer()).unwrap();
        let edges: Vec<(String, &str, &str, Policy)> = p
            .edges
            .iter()
            .map(|e| {
                (
                    e.topic.name(),
                    p.nodes[e.from].name.as_str(),
                    p.nodes[e.to].name.as_str(),
                    e.policy,
                )
            })
            .collect();
        let want = |t: &str, f, r, pol| (t.to_string(), f, r, pol);
        assert!(edges.contains(&want("frame/rgb", "source", "canny", Policy::Block)));
        assert!(edges.contains(&want("images/canny", "teacher", "graph", Policy::Block)));
        assert!(edges.contains(&want("localization", "gcn", "view", Policy::Lossy)));
        assert_eq!(edges.len(), 8, "{edges:?}");
        // The viewer reads the source but never holds it back.
        assert!(p.reads(5, 0) && !p.holds_back(5, 0) && p.holds_back(1, 0));
        // Readers first: the viewer (it reads gcn), gcn, graph, teacher, canny, the source.
        assert_eq!(p.start_order(), [[5], [4], [3], [2], [1], [0]]);
        assert_eq!(
            p.counted_on(2),
            [Topic::Rank(Attribute::Rgb), Topic::Rank(Attribute::Canny)]
        );
        let dot = p.dot();
        assert!(
            dot.contains("\"gcn\" -> \"view\" [label=\"localization\", style=dashed];"),
            "{dot}"
        );
        let json = p.json();
        assert_eq!(json["edges"].as_array().unwrap().len(), 8);
        assert_eq!(json["depends"][0]["because"], "the map");
    }

    /// A segment entry beside the default student's localizer: the teacher ranks its images,
    /// but nothing on the way to `localization` reads them.
    #[test]
    fn an_entry_that_feeds_nothing_the_result_needs_is_named() {
        let mut nodes = localizer();
        assert!(plan(nodes.clone()).unwrap().needless().is_empty());
        nodes.push(node("segment", 2, dataflow::segment()));
        nodes[2].ports = dataflow::teacher(
            &[Attribute::Rgb, Attribute::Canny, Attribute::Segment],
            Some((
                "--images",
                &[Attribute::Rgb, Attribute::Canny, Attribute::Segment],
            )),
            1,
            false,
            "the map",
        );
        let p = plan(nodes).unwrap();
        assert_eq!(
            p.needless(),
            [(6, vec![Topic::FrameSegment, Topic::FrameSegmentIds])]
        );
        assert!(p
            .table()
            .contains("segment feeds nothing localization needs"));
        assert_eq!(p.json()["needless"], serde_json::json!(["segment"]));
    }

    #[test]
    fn an_input_nobody_produces_is_refused_naming_who_could() {
        // The teacher without --images: the default student's graph has no node lists.
        let mut nodes = localizer();
        nodes[2].ports =
            dataflow::teacher(&[Attribute::Rgb, Attribute::Canny], None, 1, false, "m");
        let e = plan(nodes).unwrap_err().to_string();
        assert!(
            e.contains("pipes/p.toml")
                && e.contains("service \"graph\" reads images/rgb (the student of m reads it)")
                && e.contains("the teacher with --images K"),
            "{e}"
        );
        // An observer's topics are taken when they are there.
        let mut nodes = localizer();
        nodes[5].ports = dataflow::view(&[Topic::Rank(Attribute::Depth)]);
        assert!(plan(nodes).is_ok());
    }

    #[test]
    fn two_writers_and_cycles_are_refused_by_name() {
        let mut nodes = localizer();
        nodes.push(node(
            "mine",
            1,
            Ports::new(vec![dataflow::Port::output(Topic::FrameRgb)]),
        ));
        let e = plan(nodes).unwrap_err().to_string();
        assert!(
            e.contains("frame/rgb would have two writers, \"source\" and \"mine\""),
            "{e}"
        );
        // A bridge in that may bring any topic yields to the canny entry that makes one.
        let nodes = vec![
            node(
                "bridge-in",
                1,
                dataflow::relay_in(
                    &[Topic::FrameRgb, Topic::FrameCanny],
                    false,
                    "far",
                    dataflow::OnRestart::Nothing,
                ),
            ),
            node("canny", 1, dataflow::canny()),
            node(
                "mine",
                1,
                Ports::new(vec![dataflow::Port::input(Topic::FrameCanny)]),
            ),
        ];
        let p = plan(nodes).unwrap();
        assert_eq!(p.writer(Topic::FrameCanny), Some(1));
        assert!(p.reads(2, 1) && !p.reads(2, 0));
        let nodes = vec![
            node("source", 1, dataflow::source(false, Policy::Block)),
            node(
                "a",
                1,
                Ports::new(vec![
                    dataflow::Port::input(Topic::FrameRgb),
                    dataflow::Port::input(Topic::Graph),
                    dataflow::Port::output(Topic::FrameCanny),
                ]),
            ),
            node(
                "b",
                1,
                Ports::new(vec![
                    dataflow::Port::input(Topic::FrameCanny),
                    dataflow::Port::output(Topic::Graph),
                ]),
            ),
        ];
        let e = plan(nodes).unwrap_err().to_string();
        assert!(
            e.contains("in a cycle: a → (frame/canny) → b → (graph) → a"),
            "{e}"
        );
    }

    #[test]
    fn a_cycle_through_a_lossy_reader_is_planned_and_started_after_its_readers() {
        // gcnloc-ros: its camera's frames through the localizer back to it as poses, lossy.
        let nodes = vec![
            node("ros", 1, dataflow::ros(true, false, Policy::Lossy)),
            node(
                "gcn",
                1,
                Ports::new(vec![
                    dataflow::Port::input(Topic::FrameRgb),
                    dataflow::Port::output(Topic::Pose),
                ]),
            ),
        ];
        let p = plan(nodes).unwrap();
        assert!(p.reads(1, 0) && p.reads(0, 1));
        assert_eq!(p.start_order(), vec![vec![1], vec![0]]);
        // The same with a blocking reader of the poses is a cycle.
        let nodes = vec![
            node(
                "mine",
                1,
                Ports::new(vec![
                    dataflow::Port::input(Topic::Pose),
                    dataflow::Port::output(Topic::FrameRgb),
                ]),
            ),
            node(
                "gcn",
                1,
                Ports::new(vec![
                    dataflow::Port::input(Topic::FrameRgb),
                    dataflow::Port::output(Topic::Pose),
                ]),
            ),
        ];
        let e = plan(nodes).unwrap_err().to_string();
        assert!(e.contains("in a cycle"), "{e}");
    }

    #[test]
    fn readers_beyond_a_topics_limit_are_refused_with_the_limit() {
        let with = |n: u32| {
            plan(vec![
                node("source", 1, dataflow::source(false, Policy::Block)),
                node("canny", n, dataflow::canny()),
            ])
        };
        assert!(with(7).is_ok());
        let e = with(8).unwrap_err().to_string();
        assert!(
            e.contains("frame/rgb would have 9 readers (canny × 8, the launcher's monitor)")
                && e.contains("the 8 a topic allows"),
            "{e}"
        );
    }
}
