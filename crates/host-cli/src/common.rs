//! What the subcommands share: the instance and timeout, sending one command, mode names.

use anyhow::Context as _;
use kraken_telemetry::ipc::{
    CommandClient, MODE_CARTESIAN_ADMITTANCE, MODE_IMPEDANCE, MODE_JOINT_ADMITTANCE, MODE_POSITION,
    OperatorCommand,
};
use std::process::ExitCode;
use std::time::Duration;

/// Frame of the external wrench and the tool force in what host-cli writes and relays.
pub(crate) const BASE_FRAME: &str = "base";
/// Frame of the raw force/torque reading.
pub(crate) const SENSOR_FRAME: &str = "jr3";

/// The global options.
#[derive(Clone, Debug)]
pub(crate) struct Context {
    /// kraken-ctl instance.
    pub(crate) instance: String,
    /// How long to wait for kraken-ctl.
    pub(crate) timeout: Duration,
}

/// A positive number of seconds.
pub(crate) fn parse_seconds(s: &str) -> Result<Duration, String> {
    let secs: f64 = s.parse().map_err(|_| format!("{s:?} is not a number of seconds"))?;
    if secs.is_finite() && secs > 0.0 && secs <= 3600.0 {
        Ok(Duration::from_secs_f64(secs))
    } else {
        Err(format!("{s} s is outside 0..3600 s"))
    }
}

/// Send `cmd`, print `accepted` or `refused: <reason>`, exit 0 or 1.
pub(crate) fn send(ctx: &Context, cmd: &OperatorCommand) -> anyhow::Result<ExitCode> {
    let mut client = CommandClient::create(&ctx.instance).context("cannot reach kraken-ctl")?;
    let reply = client.send(cmd, ctx.timeout)?;
    println!("{reply}");
    Ok(if reply.is_accepted() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// A mode on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ModeArg {
    /// Follow the trajectory with the position loop.
    Position,
    /// Joint-space admittance.
    JointAdmittance,
    /// Cartesian admittance of the tool.
    #[value(alias = "cartesian-admittance")]
    Admittance,
    /// Cartesian impedance.
    #[value(alias = "cartesian-impedance")]
    Impedance,
}

impl ModeArg {
    /// The mode code of the command.
    pub(crate) fn code(self) -> u32 {
        match self {
            Self::Position => MODE_POSITION,
            Self::JointAdmittance => MODE_JOINT_ADMITTANCE,
            Self::Admittance => MODE_CARTESIAN_ADMITTANCE,
            Self::Impedance => MODE_IMPEDANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_telemetry::ipc::parse_mode;

    #[test]
    fn mode_args_match_the_library_names() {
        for (m, name) in [
            (ModeArg::Position, "position"),
            (ModeArg::JointAdmittance, "joint-admittance"),
            (ModeArg::Admittance, "admittance"),
            (ModeArg::Impedance, "impedance"),
        ] {
            assert_eq!(Some(m.code()), parse_mode(name));
        }
    }

    #[test]
    fn seconds_must_be_positive() {
        assert_eq!(parse_seconds("0.5"), Ok(Duration::from_millis(500)));
        assert!(parse_seconds("0").is_err());
        assert!(parse_seconds("nan").is_err());
        assert!(parse_seconds("x").is_err());
    }
}
