//! `host-cli clear`: clear latched faults.

use crate::common::Context;
use crate::link::send;
use kraken_telemetry::ipc::OperatorCommand;
use std::process::ExitCode;

/// Send the command.
pub(crate) fn run(ctx: &Context) -> anyhow::Result<ExitCode> {
    send(ctx, &OperatorCommand::clear_faults())
}
