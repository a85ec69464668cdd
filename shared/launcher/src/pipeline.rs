//! The pipeline file: which services run, with which arguments, under which namespace.
//! The launcher is the only thing that reads it.
//!
//! ```toml
//! namespace = "gcnloc"          # optional, default "gcnloc"
//!
//! [[service]]
//! name = "source"               # a gcnloc service: the program gcnloc-source
//! args = ["--dataset", "nordland:../data/nordland/summer"]
//!
//! [[service]]
//! name = "canny"
//! instances = 1                 # optional: processes of this service, each `--instance i`
//!
//! [[service]]
//! name = "my-teacher"           # an outside program: any unique name
//! command = ["python3", "teachers/mine.py", "--map", "../maps/summer.gcnloc"]
//! inputs = ["frame/rgb"]        # topics it cannot run without
//! outputs = ["rank/rgb"]        # topics it publishes (counted, scored)
//!
//! [[service]]
//! name = "logger"               # an observer: inputs only, a port as a table
//! command = ["python3", "log.py"]
//! inputs = [{ topic = "localization", policy = "lossy", required = false }]
//!
//! [[service]]
//! name = "teacher"
//! cpus = [1]                    # optional: the CPUs its processes may run on
//! priority = 50                 # optional: SCHED_FIFO at 50 (1–99), if this user may
//! lock_memory = true            # optional: its memory locked in RAM (crate::sched)
//! ```
//!
//! An entry's name says which of gcnloc's programs it runs (the planner finds it,
//! [`super::plan::program`]): `gcnloc-<name>`, or for `<a>-<b>` the command `<b>` of
//! `gcnloc-<a>` (`bridge-in`), or else `gcnloc <name>` (`record`, `replay`, `view`). What a
//! program is — its ports, whether it is the source, what a restarted one is told — it
//! declares itself (`--ports`): the launcher keeps no table of programs. An outside program
//! declares its ports here, with the fields of `gcnloc_contract::dataflow::Port` (`topic`, and optionally
//! `policy` = "block" | "lossy", `required`, `carries`, `counting`, which must agree with the
//! topic). The launcher appends `--namespace NS --instance I --instances N` to every command
//! line. An outside program is ready when it sends a Ready stats message under its entry's
//! name, or when each of its outputs has a publisher (an observer without outputs: when it
//! has started); without stats it is counted from what arrives on its outputs and never
//! judged stalled.
//!
//! Services run in the pipeline file's folder, so relative paths in `args` are relative to
//! the file, wherever `gcnloc run` is started from.

use gcnloc_contract::dataflow::{
    Carries, Counting as DeclaredCounting, Direction, Policy, Port, Ports,
};
use gcnloc_contract::topics::{Namespace, Topic};
use gcnloc_transport::transport::STATS_LIMITS;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    namespace: Option<String>,
    #[serde(default)]
    service: Vec<ServiceEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ServiceEntry {
    name: String,
    #[serde(default)]
    args: Vec<String>,
    #[serde(default = "one")]
    instances: u32,
    /// An outside program: its command line, with its ports in `inputs` and `outputs`.
    command: Option<Vec<String>>,
    #[serde(default)]
    inputs: Vec<PortEntry>,
    #[serde(default)]
    outputs: Vec<PortEntry>,
    /// How its processes are scheduled ([`crate::sched`]).
    #[serde(default)]
    cpus: Vec<usize>,
    priority: Option<i32>,
    #[serde(default)]
    lock_memory: bool,
}

/// An outside program's port: a topic name, or a table of the fields of a declared port
/// ([`gcnloc_contract::dataflow::Port`]), of which `topic` is the one it must give.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum PortEntry {
    Topic(String),
    Port(PortTable),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortTable {
    topic: String,
    policy: Option<Policy>,
    required: Option<bool>,
    carries: Option<Carries>,
    counting: Option<DeclaredCounting>,
}

fn one() -> u32 {
    1
}

/// One service of a pipeline.
#[derive(Debug)]
pub struct ServiceSpec {
    /// Its entry's name: which gcnloc program it runs, or an outside program's own name.
    pub name: String,
    /// An outside program's command line (program, then its own arguments); empty for
    /// gcnloc's programs.
    pub command: Vec<String>,
    pub args: Vec<String>,
    pub instances: u32,
    /// An outside program's ports, as its entry declares them (gcnloc's services declare
    /// theirs with `--ports`).
    pub declared: Option<Ports>,
    /// How its processes are scheduled (`cpus`, `priority`, `lock_memory`).
    pub sched: crate::sched::Sched,
}

/// A parsed, checked pipeline file.
#[derive(Debug)]
pub struct Pipeline {
    pub path: PathBuf,
    /// Where the services run (the file's folder).
    pub workdir: PathBuf,
    pub namespace: Namespace,
    pub services: Vec<ServiceSpec>,
}

/// A pipeline file that cannot be used; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("cannot read pipeline file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("pipeline file {path} is not valid: {message}")]
    Syntax { path: PathBuf, message: String },
    #[error("pipeline file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl ServiceSpec {
    /// Whether this is an outside program (an entry with `command`).
    pub fn is_outside(&self) -> bool {
        !self.command.is_empty()
    }
}

impl Pipeline {
    /// Adds a `record` entry writing every topic to `file` (`gcnloc run --record`), with
    /// `args` after its `--out` (`--format ros2`).
    pub fn record_to(&mut self, file: &Path, args: &[&str]) -> Result<(), PipelineError> {
        if self.services.iter().any(|s| s.name == "record") {
            return Err(PipelineError::Invalid {
                path: self.path.clone(),
                message: "--record and a record entry: give one of them".into(),
            });
        }
        let out = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
        self.services.push(ServiceSpec {
            name: "record".into(),
            command: Vec::new(),
            args: ["--out".to_string(), out.display().to_string()]
                .into_iter()
                .chain(args.iter().map(|a| a.to_string()))
                .collect(),
            instances: 1,
            declared: None,
            sched: Default::default(),
        });
        Ok(())
    }

    pub fn load(path: &Path) -> Result<Self, PipelineError> {
        let text = std::fs::read_to_string(path).map_err(|source| PipelineError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Self, PipelineError> {
        let invalid = |message: String| PipelineError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let file: File = toml::from_str(text).map_err(|e| PipelineError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let namespace = Namespace::new(file.namespace.as_deref().unwrap_or(Namespace::DEFAULT))
            .map_err(|e| invalid(e.to_string()))?;
        let mut services: Vec<ServiceSpec> = Vec::new();
        for (n, entry) in file.service.into_iter().enumerate() {
            let declared = match &entry.command {
                Some(command) => Some(outside(&entry, command).map_err(&invalid)?),
                None => {
                    if !entry.inputs.is_empty() || !entry.outputs.is_empty() {
                        return Err(invalid(format!(
                            "service {:?}: `inputs` and `outputs` are for a `command` entry; \
                             gcnloc's services have theirs (docs/architecture.md)",
                            entry.name
                        )));
                    }
                    if entry.name.is_empty() || entry.name.contains(['/', '.', ' ']) {
                        return Err(invalid(format!(
                            "service {:?}: a name of a gcnloc program (source, canny, …) or, \
                             with `command`, of your own",
                            entry.name
                        )));
                    }
                    None
                }
            };
            if entry.instances == 0 {
                return Err(invalid(format!(
                    "service {:?} has instances = 0",
                    entry.name
                )));
            }
            if let Some(a) = entry
                .args
                .iter()
                .find(|a| a.starts_with("--namespace") || a.starts_with("--instance"))
            {
                return Err(invalid(format!(
                    "service {:?}: {a} is set by the launcher (use `namespace` and `instances`)",
                    entry.name
                )));
            }
            if let Some(first) = services.iter().position(|s| s.name == entry.name) {
                return Err(invalid(format!(
                    "service {:?} appears twice ([[service]] entries {} and {}): one entry per \
                     service, with `instances = N` for N processes",
                    entry.name,
                    first + 1,
                    n + 1
                )));
            }
            let sched = crate::sched::Sched {
                cpus: entry.cpus,
                priority: entry.priority,
                lock_memory: entry.lock_memory,
            };
            sched
                .check()
                .map_err(|e| invalid(format!("service {:?}: {e}", entry.name)))?;
            services.push(ServiceSpec {
                name: entry.name,
                command: entry.command.unwrap_or_default(),
                args: entry.args,
                instances: entry.instances,
                declared,
                sched,
            });
        }
        check_process_count(&services).map_err(&invalid)?;
        if services.is_empty() {
            return Err(invalid("no [[service]] entries".into()));
        }
        let workdir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf();
        Ok(Self {
            path: path.to_path_buf(),
            workdir,
            namespace,
            services,
        })
    }
}

/// The ports an outside program (a `command` entry) declares in its entry.
fn outside(entry: &ServiceEntry, command: &[String]) -> Result<Ports, String> {
    let what = |e: String| format!("service {:?}: {e}", entry.name);
    if command.is_empty() || command[0].is_empty() {
        return Err(what(
            "`command` is empty: give the program and its arguments".into(),
        ));
    }
    let port = |e: &PortEntry, field: &str, direction: Direction| -> Result<Port, String> {
        let (name, table) = match e {
            PortEntry::Topic(t) => (t, None),
            PortEntry::Port(p) => (&p.topic, Some(p)),
        };
        let topic = Topic::parse(name).ok_or_else(|| {
            what(format!(
                "{field} has {name:?}, not a topic (`gcnloc protocol` lists them)"
            ))
        })?;
        let mut port = match direction {
            Direction::Input => Port::input(topic),
            Direction::Output => Port::output(topic),
        };
        if let Some(t) = table {
            port.policy = t.policy.unwrap_or_default();
            port.required = t.required.unwrap_or(true);
            port.carries = t.carries.unwrap_or(port.carries);
            port.counting = t.counting.unwrap_or(port.counting);
        }
        port.check().map_err(|e| what(format!("{field}: {e}")))?;
        Ok(port.because(format!("the entry {:?} declares it", entry.name)))
    };
    let mut ports = Vec::new();
    for e in &entry.inputs {
        ports.push(port(e, "inputs", Direction::Input)?);
    }
    for e in &entry.outputs {
        ports.push(port(e, "outputs", Direction::Output)?);
    }
    if ports.is_empty() {
        return Err(what(
            "an outside program declares its ports: `outputs` (the topics it publishes), \
             `inputs` (the topics it reads), or both"
                .into(),
        ));
    }
    Ok(Ports::new(ports))
}

/// Processes a pipeline may have: one stats publisher each (and room for a restarted one
/// while the dead one is cleaned up).
pub const MAX_PROCESSES: u32 = STATS_LIMITS.max_publishers as u32 - 1;

/// The instance counts fit the stats topic: one publisher per process. The limits of each
/// topic (its readers and writers) are checked on the planned dataflow ([`super::plan`]).
fn check_process_count(services: &[ServiceSpec]) -> Result<(), String> {
    let total: u32 = services.iter().map(|s| s.instances).sum();
    if total > MAX_PROCESSES {
        return Err(format!(
            "{total} processes in all ({}); a pipeline runs at most {MAX_PROCESSES}",
            services
                .iter()
                .map(|s| format!("{} × {}", s.name, s.instances))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Pipeline, PipelineError> {
        Pipeline::parse(Path::new("pipes/p.toml"), text)
    }

    use gcnloc_contract::messages::Attribute;

    #[test]
    fn a_good_file_parses() {
        let p = parse(
            r#"namespace = "ns1"
               [[service]]
               name = "source"
               args = ["--dataset", "x"]
               [[service]]
               name = "canny"
               instances = 2"#,
        )
        .unwrap();
        assert_eq!(p.namespace.as_str(), "ns1");
        assert_eq!(p.workdir, Path::new("pipes"));
        assert_eq!(p.services[0].args, ["--dataset", "x"]);
        assert_eq!(
            (p.services[1].name.as_str(), p.services[1].instances),
            ("canny", 2)
        );
    }

    #[test]
    fn outside_programs_declare_their_dataflow() {
        let source = "[[service]]\nname = \"source\"\n";
        let p = parse(&format!(
            "{source}[[service]]\nname = \"mine\"\ncommand = [\"python3\", \"t.py\"]\n\
             inputs = [\"frame/rgb\"]\noutputs = [\"rank/rgb\"]\n"
        ))
        .unwrap();
        let k = &p.services[1];
        assert!(k.is_outside() && k.command == ["python3", "t.py"]);
        let ports = p.services[1].declared.as_ref().unwrap();
        assert_eq!(
            (ports.input_topics(), ports.output_topics()),
            (vec![Topic::FrameRgb], vec![Topic::Rank(Attribute::Rgb)])
        );
        // An observer: inputs only, one as a table with its policy.
        let p = parse(&format!(
            "{source}[[service]]\nname = \"log\"\ncommand = [\"x\"]\n\
             inputs = [{{ topic = \"localization\", policy = \"lossy\", required = false }}]\n"
        ))
        .unwrap();
        let port = &p.services[1].declared.as_ref().unwrap().ports[0];
        assert_eq!(
            (port.topic, port.policy, port.required),
            (Topic::Localization, Policy::Lossy, false)
        );
        for (entry, expect) in [
            ("name = \"mine\"\ncommand = [\"x\"]", "declares its ports"),
            (
                "name = \"mine\"\ncommand = [\"x\"]\noutputs = [\"rank/rbg\"]",
                "\"rank/rbg\", not a topic",
            ),
            (
                "name = \"mine\"\ncommand = [\"x\"]\ninputs = [{ topic = \"graph\", carries = \"frame\" }]",
                "graph carries Graph",
            ),
            ("name = \"canny\"\noutputs = [\"rank/rgb\"]", "are for a `command` entry"),
            ("name = \"mine\"\ncommand = []\noutputs = [\"rank/rgb\"]", "`command` is empty"),
        ] {
            let e = parse(&format!("{source}[[service]]\n{entry}\n")).unwrap_err().to_string();
            assert!(e.contains(expect) && e.contains("pipes/p.toml"), "{entry}: {e}");
        }
    }

    /// The pipeline files we ship parse: the examples of the README and docs/deployment.md.
    #[test]
    fn every_shipped_pipeline_file_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let p = Pipeline::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(!p.services.is_empty(), "{}", path.display());
            names.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
        names.sort();
        assert!(names.contains(&"host-b.toml".to_string()), "{names:?}");
    }

    #[test]
    fn errors_name_the_file_and_the_problem() {
        let e = parse("[[service]\nname = 1").unwrap_err();
        assert!(matches!(e, PipelineError::Syntax { .. }), "{e}");
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = parse("[[service]]\nname = \"canny\"\nargz = []").unwrap_err();
        assert!(e.to_string().contains("argz"), "{e}");
        let e = parse("namespace = \"a b\"\n[[service]]\nname = \"source\"").unwrap_err();
        assert!(e.to_string().contains("invalid namespace"), "{e}");
        let e =
            parse("[[service]]\nname = \"source\"\nargs = [\"--namespace\", \"x\"]").unwrap_err();
        assert!(e.to_string().contains("set by the launcher"), "{e}");
        let e =
            parse("[[service]]\nname = \"source\"\n[[service]]\nname = \"source\"").unwrap_err();
        assert!(e.to_string().contains("appears twice"), "{e}");
    }

    #[test]
    fn more_processes_than_the_stats_topic_takes_are_refused() {
        let e = parse(
            "[[service]]\nname = \"source\"\n[[service]]\nname = \"canny\"\ninstances = 10000",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("10001 processes in all") && e.contains("at most 63"),
            "{e}"
        );
    }
}
