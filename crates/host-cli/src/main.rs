//! `host-cli`: the operator's command line for a running kraken-ctl. It watches the live
//! telemetry (`monitor`), records it (`record`), relays it to Foxglove (`foxglove`),
//! publishes it over Zenoh for a topside computer and serves the commands from there
//! (`bridge`; the Zenoh side in `tether`, the local/remote choice of every live
//! subcommand's `--remote` in `link`) and sends operator commands (`set`, `start`, `stop`, `tare`,
//! `clear`, `gripper`, `heartbeat`), each answered `accepted` or `refused: <reason>`; off
//! line it designs excitations (`excite`), identifies the model from logs (`identify`),
//! checks it (`validate`) and calibrates the force/torque sensor's mounting from static
//! poses (`calibrate`), and re-runs the thesis' experiments as figures (`report`). This
//! file only wires the command line to one module per subcommand.

/// `println!` that hands a write error back (`?`) instead of panicking: `host-cli ... | head`
/// closes the pipe early, and [`main`] then ends quietly as a Unix tool does.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)
    }};
}

mod bridge;
mod calibrate;
mod clear;
mod common;
mod excite;
mod foxglove;
mod gripper;
mod heartbeat;
mod identify;
mod link;
mod monitor;
mod plot;
mod record;
mod report;
mod set;
mod start;
mod stop;
mod tare;
mod tether;

use clap::{Parser, Subcommand};
use common::Context;
use kraken_telemetry::ipc::DEFAULT_INSTANCE;
use std::process::ExitCode;
use std::time::Duration;

/// Operator CLI of the Kraken arm controller.
#[derive(Debug, Parser)]
#[command(name = "host-cli", version, about)]
struct Cli {
    /// Instance of kraken-ctl to talk to (its `--instance`).
    #[arg(long, global = true, default_value = DEFAULT_INSTANCE)]
    instance: String,
    /// Seconds to wait for kraken-ctl to publish or answer.
    #[arg(long, global = true, default_value = "2", value_parser = common::parse_seconds)]
    timeout: Duration,
    /// Send commands through the `host-cli bridge` at this Zenoh endpoint (`tcp/rov:7447`)
    /// instead of shared memory on this host.
    #[arg(long, global = true, value_name = "ENDPOINT")]
    remote: Option<String>,
    /// A file with one `user:password` line (mode 600): the Zenoh login, for --remote and
    /// for a bridge that connects to a router.
    #[arg(long, global = true, value_name = "FILE")]
    credentials: Option<std::path::PathBuf>,
    /// The ROS 2 domain id the Zenoh keys start with (bridge and --remote).
    #[arg(long, global = true, default_value_t = 0)]
    domain: u32,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Live table of the telemetry.
    Monitor(monitor::Args),
    /// Record the live telemetry into an MCAP file.
    Record(record::Args),
    /// Serve the live telemetry to Foxglove over WebSocket.
    Foxglove(foxglove::Args),
    /// Publish the live telemetry over Zenoh (rmw_zenoh keys, CDR), for a computer topside.
    Bridge(bridge::Args),
    /// Set an admittance parameter, the mode or the joint set-point.
    Set(set::Args),
    /// Start a mode from ready.
    Start(start::Args),
    /// Stop: back to ready, holding position.
    Stop,
    /// Re-tare the force sensor.
    Tare,
    /// Clear latched faults.
    Clear,
    /// The gripper: open to an opening, grip with a force, release.
    Gripper(gripper::Args),
    /// Send the operator station's heartbeat until stopped (for `[operator] heartbeat = "required"`).
    Heartbeat(heartbeat::Args),
    /// Identify the arm's dynamic model from logged runs (writes RESULT.json).
    Identify(identify::IdentifyArgs),
    /// Design a Fourier excitation for a model (writes the trajectory file kraken-ctl runs).
    Excite(excite::ExciteArgs),
    /// Predict other logs with an identification result and report the errors.
    Validate(identify::ValidateArgs),
    /// Estimate the force/torque sensor's mounting rotation and bias from static poses in a log.
    Calibrate(calibrate::CalibrateArgs),
    /// Re-run the thesis' experiments on the simulated arm: figures and a page (docs/report).
    Report(report::Args),
}

impl Command {
    /// Does `--remote` apply to it (it watches kraken-ctl or commands it)?
    fn works_remotely(&self) -> bool {
        matches!(
            self,
            Self::Monitor(_)
                | Self::Record(_)
                | Self::Foxglove(_)
                | Self::Set(_)
                | Self::Start(_)
                | Self::Stop
                | Self::Tare
                | Self::Clear
                | Self::Gripper(_)
                | Self::Heartbeat(_)
        )
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let ctx = Context {
        instance: cli.instance,
        timeout: cli.timeout,
        remote: cli.remote,
        credentials: cli.credentials,
        domain: cli.domain,
    };
    if ctx.remote.is_some() && !cli.command.works_remotely() {
        eprintln!(
            "host-cli: --remote applies to the live subcommands (monitor, record, foxglove and the commands); this one runs on its own files or beside kraken-ctl (docs/tether.md)"
        );
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Monitor(args) => monitor::run(&ctx, &args),
        Command::Record(args) => record::run(&ctx, &args),
        Command::Foxglove(args) => foxglove::run(&ctx, &args),
        Command::Bridge(args) => bridge::run(&ctx, &args),
        Command::Set(args) => set::run(&ctx, &args),
        Command::Start(args) => start::run(&ctx, &args),
        Command::Stop => stop::run(&ctx),
        Command::Tare => tare::run(&ctx),
        Command::Clear => clear::run(&ctx),
        Command::Gripper(args) => gripper::run(&ctx, &args),
        Command::Heartbeat(args) => heartbeat::run(&ctx, &args),
        Command::Identify(args) => identify::identify(&args),
        Command::Validate(args) => identify::validate(&args),
        Command::Excite(args) => excite::excite(&args),
        Command::Calibrate(args) => calibrate::calibrate(&args),
        Command::Report(args) => report::run(&args),
    };
    result.unwrap_or_else(|e| {
        if common::is_broken_pipe(&e) {
            common::exit_as_if_by_sigpipe();
        }
        eprintln!("host-cli: {e:#}");
        ExitCode::FAILURE
    })
}
