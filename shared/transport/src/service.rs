//! What every service binary has in common: its command-line options for the pipeline, and
//! how its `main` turns a failure (the contract's one [`Failure`]) into a message and an exit
//! code.

use crate::transport::Backpressure;
use gcnloc_contract::fail::Failure;
use gcnloc_contract::topics::Namespace;
use std::process::ExitCode;

/// Options every service takes (the launcher passes them from the pipeline file).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ServiceArgs {
    /// Namespace of the pipeline: every topic name starts with it, so two pipelines with
    /// different namespaces run side by side without seeing each other.
    #[cfg_attr(feature = "cli", arg(long, default_value = Namespace::DEFAULT, value_parser = parse_namespace))]
    pub namespace: Namespace,
    /// Instance number, for a service scaled out to several processes: instance i of N
    /// takes the frames whose id mod N is i.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0))]
    pub instance: u32,
    /// Number of instances of this service (the pipeline file's `instances`).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..)))]
    pub instances: u32,
    /// When a reader of an output is full: `block` (wait, lose nothing; the default) or
    /// `discard` (skip that reader, which counts the gap). The source's default is `discard`
    /// when --rate paces it like a camera.
    #[cfg_attr(feature = "cli", arg(long, value_parser = parse_backpressure))]
    pub backpressure: Option<Backpressure>,
    /// Print the ports these arguments open (JSON: topic, direction, what it carries, how it
    /// is counted, its policy toward slow readers) and exit: what `gcnloc run` and `gcnloc
    /// pipeline check` plan the dataflow from.
    #[cfg_attr(feature = "cli", arg(long))]
    pub ports: bool,
}

impl ServiceArgs {
    /// The backpressure of this service's outputs (`block` unless --backpressure says).
    pub fn backpressure(&self) -> Backpressure {
        self.backpressure.unwrap_or(Backpressure::Block)
    }

    /// Whether this instance processes frame `frame_id` (ids mod N).
    pub fn takes(&self, frame_id: u64) -> bool {
        frame_id % self.instances as u64 == self.instance as u64
    }

    /// The output policy of these options: `lossy` with `--backpressure discard`.
    pub fn output_policy(&self) -> gcnloc_contract::dataflow::Policy {
        match self.backpressure() {
            Backpressure::Block => gcnloc_contract::dataflow::Policy::Block,
            Backpressure::Discard => gcnloc_contract::dataflow::Policy::Lossy,
        }
    }

    /// With `--ports`: prints `ports` and says the process is done (its `run` returns).
    pub fn declared(&self, ports: &gcnloc_contract::dataflow::Ports) -> bool {
        if self.ports {
            ports.print();
        }
        self.ports
    }

    /// An instance number that exists.
    pub fn check(&self) -> Result<(), Failure> {
        if self.instance >= self.instances {
            return Err(Failure::bad_input(format!(
                "--instance {} must be below --instances {}",
                self.instance, self.instances
            )));
        }
        Ok(())
    }
}

/// The topics an option `--topics a,b,…` names (`None` without the option), refused as bad
/// input naming the unknown topic (`gcnloc record`, `replay`, `view`, `gcnloc-bridge`).
pub fn topics_option(
    list: Option<&str>,
) -> Result<Option<Vec<gcnloc_contract::topics::Topic>>, Failure> {
    list.map(|l| {
        gcnloc_contract::topics::Topic::parse_list(l)
            .map_err(|e| Failure::bad_input(format!("--topics: {e}")))
    })
    .transpose()
}

#[cfg(feature = "cli")]
fn parse_namespace(s: &str) -> Result<Namespace, String> {
    Namespace::new(s).map_err(|e| e.to_string())
}

/// Parses `block` or `discard` (see [`Backpressure`]).
pub fn parse_backpressure(s: &str) -> Result<Backpressure, String> {
    match s {
        "block" => Ok(Backpressure::Block),
        "discard" => Ok(Backpressure::Discard),
        _ => Err(format!("unknown backpressure {s:?} (use block or discard)")),
    }
}

/// Why one input could not be used: the service logs it and counts the input as skipped.
pub type FrameError = Box<dyn std::error::Error>;

/// The exit code of a source whose input went away for good before its end (a bridge in
/// whose far host is gone, `--peer-lost fail`): the launcher does not restart it, and counts
/// the run degraded, naming why (its last line).
pub const EXIT_INPUT_LOST: u8 = 3;

/// Runs a service's `run` and maps its result to an exit code ([`Failure::exit_code`]); the
/// error is printed as `<binary>: <message>`, with what to do about it when that is known.
pub fn exit_with(binary: &str, result: Result<(), Failure>) -> ExitCode {
    crate::nodes::release_service_namespace();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{binary}: {f}");
            if let Some(hint) = f.hint() {
                eprintln!("{binary}: {hint}");
            }
            ExitCode::from(f.exit_code())
        }
    }
}
