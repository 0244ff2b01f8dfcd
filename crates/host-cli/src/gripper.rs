//! `host-cli gripper open 0.08 | grip 30 | release`: the gripper axis outside the arm chain.

use crate::common::Context;
use crate::link::send;
use kraken_telemetry::ipc::{GRIPPER_GRIP, GRIPPER_OPEN, GRIPPER_RELEASE, OperatorCommand};
use std::process::ExitCode;

/// What the gripper does.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Move the fingers to an opening (close by position on nothing too).
    Open {
        /// The opening (m), within the gripper's stroke.
        #[arg(allow_negative_numbers = true)]
        width_m: f64,
    },
    /// Close on what is between the fingers and squeeze it with a force (the motor's
    /// current limit makes it).
    Grip {
        /// The grip force (N), above 0 and within the motor's limit.
        #[arg(allow_negative_numbers = true)]
        force_n: f64,
    },
    /// No current: the fingers free.
    Release,
}

/// Send the command.
pub(crate) fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let cmd = match args.action {
        Action::Open { width_m } => OperatorCommand::gripper(GRIPPER_OPEN, width_m),
        Action::Grip { force_n } => OperatorCommand::gripper(GRIPPER_GRIP, force_n),
        Action::Release => OperatorCommand::gripper(GRIPPER_RELEASE, 0.0),
    };
    send(ctx, &cmd)
}
