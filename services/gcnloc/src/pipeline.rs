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
//! ```
//!
//! Services run in the pipeline file's folder, so relative paths in `args` are relative to
//! the file, wherever `gcnloc run` is started from.

use gcnloc_shared::messages::Attribute;
use gcnloc_shared::topics::{Namespace, Topic};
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
    /// A source ends the pipeline when its replay is complete.
    pub is_source: bool,
}

/// Every service `gcnloc run` can start.
pub const KINDS: &[Kind] = &[
    Kind {
        name: "source",
        binary: "gcnloc-source",
        outputs: &[Topic::FrameRgb],
        optional_outputs: &[],
        is_source: true,
    },
    Kind {
        name: "canny",
        binary: "gcnloc-canny",
        outputs: &[Topic::FrameCanny],
        optional_outputs: &[],
        is_source: false,
    },
    Kind {
        name: "segment",
        binary: "gcnloc-segment",
        outputs: &[Topic::FrameSegment, Topic::FrameSegmentIds],
        optional_outputs: &[],
        is_source: false,
    },
    Kind {
        name: "depth",
        binary: "gcnloc-depth",
        outputs: &[Topic::FrameDepth],
        optional_outputs: &[],
        is_source: false,
    },
    Kind {
        name: "teacher",
        binary: "gcnloc-teacher",
        outputs: &[],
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
        is_source: false,
    },
    Kind {
        name: "graph",
        binary: "gcnloc-graph",
        outputs: &[Topic::Graph],
        optional_outputs: &[],
        is_source: false,
    },
    Kind {
        name: "gcn",
        binary: "gcnloc-gcn",
        outputs: &[Topic::Localization],
        optional_outputs: &[],
        is_source: false,
    },
];

/// Topics whose message ids number their own messages (graphs), not the source's frames:
/// the launcher counts them against what their producer published.
pub fn numbers_own_messages(topic: Topic) -> bool {
    matches!(topic, Topic::Graph | Topic::Localization)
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
        let mut services = Vec::new();
        for entry in file.service {
            let kind = kind(&entry.name).ok_or_else(|| PipelineError::UnknownService {
                path: path.to_path_buf(),
                name: entry.name.clone(),
                known: KINDS.iter().map(|k| k.name).collect::<Vec<_>>().join(", "),
            })?;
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
            services.push(ServiceSpec {
                kind,
                args: entry.args,
                instances: entry.instances,
            });
        }
        if services.is_empty() {
            return Err(invalid("no [[service]] entries".into()));
        }
        if !services.iter().any(|s| s.kind.is_source) {
            return Err(invalid(
                "no source service: nothing would feed the pipeline".into(),
            ));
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
    }
}
