//! `host-cli set stiffness 3 [--axis rz] | mass 0.5 | damping 0.9 | mode admittance |
//! point q1 q2 ... | interaction contact | payload 0.3 [--com x y z] [--radius r]`.

use crate::common::{Context, ModeArg};
use crate::link::send;
use kraken_telemetry::ipc::{AxisSelection, InteractionPoint, OperatorCommand};
use std::process::ExitCode;

/// What to set.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, clap::Subcommand)]
enum What {
    /// Admittance stiffness (N/m; N·m/rad about an axis and in joint admittance), or the
    /// impedance's while impedance runs.
    Stiffness {
        /// Stiffness, >= 0.
        #[arg(allow_negative_numbers = true)]
        value: f64,
        /// The tool axes it applies to: translation (x, y and z; the default), one of x, y,
        /// z, rx, ry, rz, rotation (rx, ry and rz; arms of 6 joints or more), or null (the
        /// null space of an arm of more than 6 joints, per joint).
        #[arg(long, default_value = "translation", value_parser = parse_axes)]
        axis: AxisSelection,
    },
    /// Admittance mass (kg; kg·m² about an axis and in joint admittance).
    Mass {
        /// Mass, > 0.
        #[arg(allow_negative_numbers = true)]
        value: f64,
        /// The tool axes it applies to (as for stiffness).
        #[arg(long, default_value = "translation", value_parser = parse_axes)]
        axis: AxisSelection,
    },
    /// Admittance damping ratio.
    #[command(alias = "damping-ratio")]
    Damping {
        /// Damping ratio xi, >= 0 (1: critically damped).
        #[arg(allow_negative_numbers = true)]
        value: f64,
        /// The tool axes it applies to (as for stiffness).
        #[arg(long, default_value = "translation", value_parser = parse_axes)]
        axis: AxisSelection,
    },
    /// Switch the running mode.
    Mode {
        /// The mode.
        #[arg(value_enum)]
        mode: ModeArg,
    },
    /// Joint set-point (rad), one value per joint.
    Point {
        /// Joint positions (rad).
        #[arg(required = true, num_args = 1.., allow_negative_numbers = true)]
        q: Vec<f64>,
    },
    /// Where Cartesian admittance and impedance act: at the tool, or at the point where the
    /// arm is touched (located from the base sensor; the arm yields there).
    Interaction {
        /// The point.
        #[arg(value_enum)]
        at: InteractionArg,
    },
    /// What the gripper holds, for the model the estimator subtracts (0: nothing): set it
    /// when the object is lifted, so its weight is not felt as an external force.
    Payload {
        /// Mass (kg), >= 0.
        #[arg(allow_negative_numbers = true)]
        mass: f64,
        /// Its centre of mass in the tool frame (m).
        #[arg(long, num_args = 3, value_names = ["X", "Y", "Z"], allow_negative_numbers = true, default_values_t = [0.0, 0.0, 0.0])]
        com: Vec<f64>,
        /// The radius of the solid sphere it is taken for (m; 0: a point mass).
        #[arg(long, default_value_t = 0.0)]
        radius: f64,
    },
}

/// `tool` or `contact`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum InteractionArg {
    /// The tool frame's origin.
    Tool,
    /// The located contact point.
    Contact,
}

impl InteractionArg {
    fn point(self) -> InteractionPoint {
        match self {
            Self::Tool => InteractionPoint::Tool,
            Self::Contact => InteractionPoint::Contact,
        }
    }
}

/// Send the command.
pub(crate) fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let cmd = match &args.what {
        What::Stiffness { value, axis } => OperatorCommand::set_stiffness(*value).on_axes(*axis),
        What::Mass { value, axis } => OperatorCommand::set_mass(*value).on_axes(*axis),
        What::Damping { value, axis } => OperatorCommand::set_damping_ratio(*value).on_axes(*axis),
        What::Mode { mode } => OperatorCommand::set_mode(mode.code()),
        What::Point { q } => OperatorCommand::set_point(q),
        What::Interaction { at } => OperatorCommand::set_interaction(at.point()),
        What::Payload { mass, com, radius } => {
            OperatorCommand::set_payload(*mass, [com[0], com[1], com[2]], *radius)
        }
    };
    send(ctx, &cmd)
}

/// `translation`, `x` .. `rz`, `rotation`.
fn parse_axes(s: &str) -> Result<AxisSelection, String> {
    s.parse().map_err(|_| format!("{s:?}: one of translation, x, y, z, rx, ry, rz, rotation, null"))
}
