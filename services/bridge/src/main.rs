//! gcnloc-bridge: a pipeline's topics from one host to another over Zenoh (the library's
//! docs say how; docs/deployment.md shows two hosts).

use clap::{Parser, Subcommand};
use gcnloc_bridge::{inbound, out};
use gcnloc_transport::service::exit_with;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "A pipeline's topics between hosts over Zenoh (docs/deployment.md)"
)]
struct Cli {
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand, Debug)]
enum Mode {
    /// Forward topics of this host's namespace to a `bridge in` on another host.
    Out(out::OutArgs),
    /// Publish what a `bridge out` forwards on this host's namespace (a pipeline's source).
    In(inbound::InArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Zenoh's own log (links, handshakes, refused peers) on stderr: errors only, unless
    // RUST_LOG asks for more (RUST_LOG=zenoh=debug).
    zenoh::init_log_from_env_or("error");
    let result = match &cli.mode {
        Mode::Out(a) => out::run(a).map(|()| inbound::Ended::Finished),
        Mode::In(a) => inbound::run(a),
    };
    let lost = matches!(result, Ok(inbound::Ended::InputLost));
    let code = exit_with("gcnloc-bridge", result.map(|_| ()));
    match lost {
        true => ExitCode::from(gcnloc_transport::service::EXIT_INPUT_LOST),
        false => code,
    }
}
