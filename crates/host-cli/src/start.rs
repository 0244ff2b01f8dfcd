//! `host-cli start MODE`: start a mode from ready.

use crate::common::{Context, ModeArg};
use crate::link::send;
use kraken_telemetry::ipc::OperatorCommand;
use std::process::ExitCode;

/// The mode to start.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// The mode.
    #[arg(value_enum)]
    mode: ModeArg,
}

/// Send the command.
pub(crate) fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    send(ctx, &OperatorCommand::start(args.mode.code()))
}
