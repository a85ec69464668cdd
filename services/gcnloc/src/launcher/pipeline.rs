//! The pipeline file: which services run, with which arguments, under which namespace.
//! The launcher is the only thing that reads it.
//!
//! ```toml
//! namespace = "gcnloc"          # optional, default "gcnloc"
//!
//! [[service]]
//! name = "source"               # one of the known services (see `KINDS`)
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
//! ```
//!
//! The launcher appends `--namespace NS --instance I --instances N` to every command line. An
//! outside program is ready when it sends a Ready stats message under its entry's name, or
//! when each of its outputs has a publisher; without stats it is counted from what arrives
//! on its outputs and never judged stalled.
//!
//! Services run in the pipeline file's folder, so relative paths in `args` are relative to
//! the file, wherever `gcnloc run` is started from.

use gcnloc_shared::messages::Attribute;
use gcnloc_shared::topics::{Namespace, Topic};
use gcnloc_shared::transport::{FRAME_LIMITS, STATS_LIMITS};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A service the launcher knows how to start.
#[derive(Debug)]
pub struct Kind {
    pub name: &'static str,
    pub binary: &'static str,
    /// Topics it publishes, which the launcher's monitor counts frame by frame.
    pub outputs: &'static [Topic],
    /// Topics it may publish, depending on its configuration (a teacher publishes the
    /// attributes of its map): counted when they carry frames, left out when they carry none.
    pub optional_outputs: &'static [Topic],
    /// Topics on which each message is one input processed: the launcher counts the work of
    /// a process that died before its last report from them.
    pub counted_on: &'static [Topic],
    /// The services whose outputs it may read (for the limits of each topic, and to tell a
    /// stalled service from one held back by a full reader).
    pub reads: &'static [&'static str],
    /// A source ends the pipeline when its replay is complete.
    pub is_source: bool,
    /// A restarted process of it goes on after the newest frame the pipeline saw
    /// (`--first-id`, `--resume-after`): the dataset source. A replay or a bridge in
    /// publishes the ids it is given.
    pub resumes: bool,
    /// Topics it cannot run without: a pipeline in which nobody produces one is refused.
    pub inputs: &'static [Topic],
    /// An outside program: its command line (program, then its own arguments), instead of
    /// a gcnloc binary. Empty for gcnloc's services.
    pub command: &'static [String],
    /// Arguments of the binary before the entry's own (`gcnloc record`'s subcommand).
    pub subcommand: &'static [&'static str],
}

impl Kind {
    /// Whether this is an outside program (a pipeline entry with `command`).
    pub fn is_outside(&self) -> bool {
        !self.command.is_empty()
    }
}

const RANKS: &[Topic] = &[
    Topic::Rank(Attribute::Rgb),
    Topic::Rank(Attribute::Canny),
    Topic::Rank(Attribute::Segment),
    Topic::Rank(Attribute::Depth),
];

/// What a kind has unless it says otherwise: no topics, no readers, not a source, a gcnloc
/// binary of its own.
const SERVICE: Kind = Kind {
    name: "",
    binary: "",
    outputs: &[],
    optional_outputs: &[],
    counted_on: &[],
    reads: &[],
    is_source: false,
    resumes: false,
    inputs: &[],
    command: &[],
    subcommand: &[],
};

/// Every service `gcnloc run` can start.
pub const KINDS: &[Kind] = &[
    Kind {
        name: "source",
        binary: "gcnloc-source",
        outputs: &[Topic::FrameRgb],
        optional_outputs: &[Topic::FrameStereoLeft, Topic::FrameStereoRight],
        counted_on: &[Topic::FrameRgb],
        is_source: true,
        resumes: true,
        ..SERVICE
    },
    Kind {
        name: "canny",
        binary: "gcnloc-canny",
        outputs: &[Topic::FrameCanny],
        counted_on: &[Topic::FrameCanny],
        reads: &["source"],
        inputs: &[Topic::FrameRgb],
        ..SERVICE
    },
    Kind {
        name: "segment",
        binary: "gcnloc-segment",
        outputs: &[Topic::FrameSegment, Topic::FrameSegmentIds],
        counted_on: &[Topic::FrameSegment],
        reads: &["source"],
        inputs: &[Topic::FrameRgb],
        ..SERVICE
    },
    Kind {
        name: "depth",
        binary: "gcnloc-depth",
        outputs: &[Topic::FrameDepth],
        counted_on: &[Topic::FrameDepth],
        reads: &["source"],
        ..SERVICE
    },
    Kind {
        name: "teacher",
        binary: "gcnloc-teacher",
        optional_outputs: &[
            Topic::Rank(Attribute::Rgb),
            Topic::Rank(Attribute::Canny),
            Topic::Rank(Attribute::Segment),
            Topic::Rank(Attribute::Depth),
            Topic::RankBox(1),
            Topic::RankBox(2),
            Topic::RankBox(3),
            Topic::Images(Attribute::Rgb),
            Topic::Images(Attribute::Canny),
            Topic::Images(Attribute::Segment),
            Topic::Images(Attribute::Depth),
        ],
        counted_on: RANKS,
        reads: &["source", "canny", "segment", "depth"],
        ..SERVICE
    },
    Kind {
        name: "graph",
        binary: "gcnloc-graph",
        outputs: &[Topic::Graph],
        counted_on: &[Topic::Graph],
        reads: &["teacher"],
        ..SERVICE
    },
    Kind {
        name: "gcn",
        binary: "gcnloc-gcn",
        outputs: &[Topic::Localization],
        counted_on: &[Topic::Localization],
        reads: &["graph"],
        inputs: &[Topic::Graph],
        ..SERVICE
    },
    // `gcnloc replay`: a recording as the pipeline's source (its args: the file, --topics).
    Kind {
        name: "replay",
        binary: "gcnloc",
        // Any topic a recording holds.
        optional_outputs: gcnloc_shared::topics::MESSAGE_TOPICS,
        counted_on: &[Topic::FrameRgb],
        is_source: true,
        subcommand: &["replay"],
        ..SERVICE
    },
    // `gcnloc record`: every topic into an MCAP file (`gcnloc run --record FILE` adds it).
    Kind {
        name: "record",
        binary: "gcnloc",
        reads: EVERY_STAGE,
        subcommand: &["record"],
        ..SERVICE
    },
    // `gcnloc-bridge in`: what a bridge out on another host forwards, as this pipeline's
    // source (docs/deployment.md).
    Kind {
        name: "bridge-in",
        binary: "gcnloc-bridge",
        optional_outputs: gcnloc_shared::topics::MESSAGE_TOPICS,
        counted_on: &[Topic::FrameRgb],
        is_source: true,
        subcommand: &["in"],
        ..SERVICE
    },
    // `gcnloc-bridge out`: the chosen topics to a bridge in on another host.
    Kind {
        name: "bridge-out",
        binary: "gcnloc-bridge",
        reads: EVERY_STAGE,
        subcommand: &["out"],
        ..SERVICE
    },
];

/// The services that may feed a reader of every topic (a recorder, a bridge out).
const EVERY_STAGE: &[&str] = &[
    "source", "canny", "segment", "depth", "teacher", "graph", "gcn",
];

/// What the launcher counts a topic's messages against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Counting {
    /// One message per frame of the source, ids 0..n (frames, rank vectors, image lists).
    Frames,
    /// What its producer published (graphs: one per frame that completes a view sequence,
    /// known by that frame's id).
    Producer,
    /// One message per message of another topic, with the same id (a localization per graph).
    Answers(Topic),
}

pub fn counting(topic: Topic) -> Counting {
    match topic {
        Topic::Graph => Counting::Producer,
        Topic::Localization => Counting::Answers(Topic::Graph),
        _ => Counting::Frames,
    }
}

pub fn kind(name: &str) -> Option<&'static Kind> {
    KINDS.iter().find(|k| k.name == name)
}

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
    /// An outside program: its command line (with `outputs`, and `inputs` when it reads).
    command: Option<Vec<String>>,
    #[serde(default)]
    inputs: Vec<String>,
    #[serde(default)]
    outputs: Vec<String>,
}

fn one() -> u32 {
    1
}

/// One service of a pipeline.
#[derive(Debug)]
pub struct ServiceSpec {
    pub kind: &'static Kind,
    pub args: Vec<String>,
    pub instances: u32,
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
    #[error("pipeline file {path}: unknown service {name:?} (known: {known})")]
    UnknownService {
        path: PathBuf,
        name: String,
        known: String,
    },
    #[error("pipeline file {path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl Pipeline {
    /// Adds a `record` entry writing every topic to `file` (`gcnloc run --record`).
    pub fn record_to(&mut self, file: &Path) -> Result<(), PipelineError> {
        let kind = kind("record").expect("a known kind");
        if self.services.iter().any(|s| std::ptr::eq(s.kind, kind)) {
            return Err(PipelineError::Invalid {
                path: self.path.clone(),
                message: "--record and a record entry: give one of them".into(),
            });
        }
        let out = std::path::absolute(file).unwrap_or_else(|_| file.to_path_buf());
        self.services.push(ServiceSpec {
            kind,
            args: vec!["--out".into(), out.display().to_string()],
            instances: 1,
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
            let kind = match &entry.command {
                Some(command) => outside(&entry, command).map_err(&invalid)?,
                None => {
                    if !entry.inputs.is_empty() || !entry.outputs.is_empty() {
                        return Err(invalid(format!(
                            "service {:?}: `inputs` and `outputs` are for a `command` entry; \
                             gcnloc's services have theirs (docs/architecture.md)",
                            entry.name
                        )));
                    }
                    kind(&entry.name).ok_or_else(|| PipelineError::UnknownService {
                        path: path.to_path_buf(),
                        name: entry.name.clone(),
                        known: KINDS.iter().map(|k| k.name).collect::<Vec<_>>().join(", "),
                    })?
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
            if let Some(first) = services
                .iter()
                .position(|s| std::ptr::eq(s.kind, kind) || s.kind.name == kind.name)
            {
                return Err(invalid(format!(
                    "service {:?} appears twice ([[service]] entries {} and {}): one entry per \
                     service, with `instances = N` for N processes",
                    entry.name,
                    first + 1,
                    n + 1
                )));
            }
            services.push(ServiceSpec {
                kind,
                args: entry.args,
                instances: entry.instances,
            });
        }
        check_limits(&services).map_err(&invalid)?;
        if services.is_empty() {
            return Err(invalid("no [[service]] entries".into()));
        }
        if !services.iter().any(|s| s.kind.is_source) {
            return Err(invalid(
                "no source service: nothing would feed the pipeline".into(),
            ));
        }
        let sources: Vec<&str> = services
            .iter()
            .filter(|s| s.kind.is_source)
            .map(|s| s.kind.name)
            .collect();
        if sources.len() > 1 {
            return Err(invalid(format!(
                "{} are both sources: a pipeline has one",
                sources.join(" and ")
            )));
        }
        check_inputs(&services).map_err(&invalid)?;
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

/// The kind of an outside program (a `command` entry). It lives as long as the process, like
/// the built-in kinds: a pipeline is loaded once.
fn outside(entry: &ServiceEntry, command: &[String]) -> Result<&'static Kind, String> {
    let what = |e: String| format!("service {:?}: {e}", entry.name);
    if command.is_empty() || command[0].is_empty() {
        return Err(what(
            "`command` is empty: give the program and its arguments".into(),
        ));
    }
    if kind(&entry.name).is_some() {
        return Err(what(
            "is the name of one of gcnloc's services; give an outside program another name".into(),
        ));
    }
    let topics = |list: &[String], field: &str| -> Result<Vec<Topic>, String> {
        list.iter()
            .map(|t| {
                Topic::parse(t).ok_or_else(|| {
                    what(format!(
                        "{field} has {t:?}, not a topic (`gcnloc protocol` lists them)"
                    ))
                })
            })
            .collect()
    };
    let outputs = topics(&entry.outputs, "outputs")?;
    if outputs.is_empty() {
        return Err(what(
            "an outside program declares its `outputs` (the topics it publishes)".into(),
        ));
    }
    let inputs = topics(&entry.inputs, "inputs")?;
    let leak = |v: Vec<Topic>| -> &'static [Topic] { Box::leak(v.into_boxed_slice()) };
    let outputs = leak(outputs);
    Ok(Box::leak(Box::new(Kind {
        name: Box::leak(entry.name.clone().into_boxed_str()),
        binary: "",
        outputs,
        optional_outputs: &[],
        counted_on: outputs,
        reads: &[],
        is_source: false,
        resumes: false,
        inputs: leak(inputs),
        command: Box::leak(command.to_vec().into_boxed_slice()),
        subcommand: &[],
    })))
}

/// Every input some entry cannot run without has a producer in the pipeline.
fn check_inputs(services: &[ServiceSpec]) -> Result<(), String> {
    for s in services {
        for input in s.kind.inputs {
            let produced = services
                .iter()
                .any(|p| p.kind.outputs.contains(input) || p.kind.optional_outputs.contains(input));
            if !produced {
                return Err(format!(
                    "service {:?} reads {}, which no service of the pipeline produces",
                    s.kind.name,
                    input.name()
                ));
            }
        }
    }
    Ok(())
}

/// Whether `reader` may read what `producer` publishes (for the limits of each topic, and
/// to tell a stalled service from one held back by a full reader).
pub fn reads(reader: &Kind, producer: &Kind) -> bool {
    reader.reads.contains(&producer.name)
        // A replay stands in for the source (and the stages it recorded).
        || (producer.is_source && reader.reads.contains(&"source"))
        || reader
            .inputs
            .iter()
            .any(|t| producer.outputs.contains(t) || producer.optional_outputs.contains(t))
}

/// Processes a pipeline may have: one stats publisher each (and room for a restarted one
/// while the dead one is cleaned up).
pub const MAX_PROCESSES: u32 = STATS_LIMITS.max_publishers as u32 - 1;

/// The instance counts fit what the topics allow, checked before anything starts: readers
/// per topic (the launcher's monitor is one), writers per topic, processes in all.
fn check_limits(services: &[ServiceSpec]) -> Result<(), String> {
    let total: u32 = services.iter().map(|s| s.instances).sum();
    if total > MAX_PROCESSES {
        return Err(format!(
            "{total} processes in all ({}); a pipeline runs at most {MAX_PROCESSES}",
            services
                .iter()
                .map(|s| format!("{} × {}", s.kind.name, s.instances))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    for producer in services {
        let readers: Vec<&ServiceSpec> = services
            .iter()
            .filter(|s| reads(s.kind, producer.kind))
            .collect();
        let count = 1 + readers.iter().map(|s| s.instances).sum::<u32>();
        if count as usize > FRAME_LIMITS.max_subscribers {
            let topic = producer
                .kind
                .outputs
                .first()
                .map_or(format!("each output of {}", producer.kind.name), |t| {
                    t.name()
                });
            return Err(format!(
                "{topic} would have {count} readers ({}, the launcher's monitor), more than the \
                 {} a topic allows: lower `instances`",
                readers
                    .iter()
                    .map(|s| format!("{} × {}", s.kind.name, s.instances))
                    .collect::<Vec<_>>()
                    .join(", "),
                FRAME_LIMITS.max_subscribers
            ));
        }
    }
    let max_writers = FRAME_LIMITS.max_publishers as u32 - 1;
    for producer in services {
        if producer.instances > max_writers {
            return Err(format!(
                "service {:?} has instances = {}, but at most {max_writers} processes can write \
                 one topic",
                producer.kind.name, producer.instances
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Pipeline, PipelineError> {
        Pipeline::parse(Path::new("pipes/p.toml"), text)
    }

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
            (p.services[1].kind.name, p.services[1].instances),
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
        let k = p.services[1].kind;
        assert!(k.is_outside() && k.command == ["python3", "t.py"]);
        assert_eq!(
            (k.inputs, k.outputs),
            (&[Topic::FrameRgb][..], &[Topic::Rank(Attribute::Rgb)][..])
        );
        assert!(reads(k, p.services[0].kind));
        for (entry, expect) in [
            // Nobody produces frame/canny.
            (
                "name = \"mine\"\ncommand = [\"x\"]\ninputs = [\"frame/canny\"]\noutputs = [\"rank/rgb\"]",
                "reads frame/canny, which no service of the pipeline produces",
            ),
            ("name = \"mine\"\ncommand = [\"x\"]", "declares its `outputs`"),
            (
                "name = \"mine\"\ncommand = [\"x\"]\noutputs = [\"rank/rbg\"]",
                "\"rank/rbg\", not a topic",
            ),
            ("name = \"teacher\"\ncommand = [\"x\"]\noutputs = [\"rank/rgb\"]", "gcnloc's services"),
            ("name = \"canny\"\noutputs = [\"rank/rgb\"]", "are for a `command` entry"),
            ("name = \"mine\"\ncommand = []\noutputs = [\"rank/rgb\"]", "`command` is empty"),
        ] {
            let e = parse(&format!("{source}[[service]]\n{entry}\n")).unwrap_err().to_string();
            assert!(e.contains(expect) && e.contains("pipes/p.toml"), "{entry}: {e}");
        }
    }

    #[test]
    fn a_bridge_in_is_the_pipelines_source_and_a_bridge_out_reads_every_stage() {
        let p = parse(
            "[[service]]\nname = \"bridge-in\"\nargs = [\"--connect\", \"tcp/h:7447\"]\n\
             [[service]]\nname = \"teacher\"\n[[service]]\nname = \"graph\"\n\
             [[service]]\nname = \"gcn\"\n",
        )
        .unwrap();
        let bridge = p.services[0].kind;
        assert!(bridge.is_source && !bridge.resumes);
        assert_eq!(
            (bridge.binary, bridge.subcommand),
            ("gcnloc-bridge", &["in"][..])
        );
        assert!(
            reads(p.services[1].kind, bridge),
            "the teacher reads what it brings"
        );
        let e = parse("[[service]]\nname = \"source\"\n[[service]]\nname = \"bridge-in\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("source and bridge-in are both sources"), "{e}");
        let p =
            parse("[[service]]\nname = \"source\"\n[[service]]\nname = \"bridge-out\"\n").unwrap();
        assert!(reads(p.services[1].kind, p.services[0].kind));
        assert!(p.services[0].kind.resumes);
    }

    /// The pipeline files we ship parse: the examples of the README and docs/deployment.md.
    #[test]
    fn every_shipped_pipeline_file_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let p = Pipeline::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                p.services.iter().any(|s| s.kind.is_source),
                "{}",
                path.display()
            );
            names.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
        names.sort();
        assert!(names.contains(&"host-b.toml".to_string()), "{names:?}");
    }

    #[test]
    fn errors_name_the_file_and_the_problem() {
        let e = parse("[[service]]\nname = \"sorce\"\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("pipes/p.toml") && msg.contains("\"sorce\"") && msg.contains("canny"),
            "{msg}"
        );
        let e = parse("[[service]\nname = 1").unwrap_err();
        assert!(matches!(e, PipelineError::Syntax { .. }), "{e}");
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = parse("[[service]]\nname = \"canny\"\nargz = []").unwrap_err();
        assert!(e.to_string().contains("argz"), "{e}");
        let e = parse("[[service]]\nname = \"canny\"").unwrap_err();
        assert!(e.to_string().contains("no source"), "{e}");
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
    fn instance_counts_beyond_the_topics_limits_are_refused_with_the_limit() {
        let with = |n: u32| {
            parse(&format!(
                "[[service]]\nname = \"source\"\n[[service]]\nname = \"canny\"\ninstances = {n}"
            ))
        };
        assert!(with(7).is_ok());
        let e = with(8).unwrap_err().to_string();
        assert!(
            e.contains("frame/rgb would have 9 readers (canny × 8"),
            "{e}"
        );
        let e = with(10000).unwrap_err().to_string();
        assert!(
            e.contains("10001 processes in all") && e.contains("at most 63"),
            "{e}"
        );
        let e = parse(
            "[[service]]\nname = \"source\"\n[[service]]\nname = \"canny\"\ninstances = 4\n\
             [[service]]\nname = \"segment\"\ninstances = 4",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("frame/rgb would have 9 readers") && e.contains("the 8 a topic allows"),
            "{e}"
        );
    }
}
