//! `host-cli`: the operator's command line for a running kraken-ctl. It watches the live
//! telemetry (`monitor`), records it (`record`), relays it to Foxglove (`foxglove`) and sends operator commands (`set`, `start`, `stop`, `tare`,
//! `clear`, `gripper`, `heartbeat`), each answered `accepted` or `refused: <reason>`; off line it designs excitations
//! (`excite`), identifies the model from logs (`identify`), checks it (`validate`) and
//! calibrates the force/torque sensor's mounting from static poses (`calibrate`). This file only wires the
//! command line to one module per subcommand.

/// `println!` that hands a write error back (`?`) instead of panicking: `host-cli ... | head`
/// closes the pipe early, and [`main`] then ends quietly as a Unix tool does.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)
    }};
}

mod calibrate;
mod clear;
mod common;
mod excite;
mod foxglove;
mod gripper;
mod heartbeat;
mod identify;
mod monitor;
mod plot;
mod record;
mod set;
mod start;
mod stop;
mod tare;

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let ctx = Context { instance: cli.instance, timeout: cli.timeout };
    let result = match cli.command {
        Command::Monitor(args) => monitor::run(&ctx, &args),
        Command::Record(args) => record::run(&ctx, &args),
        Command::Foxglove(args) => foxglove::run(&ctx, &args),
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
    };
    result.unwrap_or_else(|e| {
        if common::is_broken_pipe(&e) {
            common::exit_as_if_by_sigpipe();
        }
        eprintln!("host-cli: {e:#}");
        ExitCode::FAILURE
    })
}
