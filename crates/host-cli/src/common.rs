//! What the subcommands share: the instance and timeout, the client's name, mode names,
//! the arm's model (`--model`, `--tip-link`).

use anyhow::Context as _;
use kraken_telemetry::ipc::{
    MODE_CARTESIAN_ADMITTANCE, MODE_IMPEDANCE, MODE_JOINT_ADMITTANCE, MODE_POSITION,
};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Result, bail};
use clap::Args as ClapArgs;
use kraken_dynamics::{HostChain, ModelSource, models};

/// Frame of the external wrench and the tool force in what host-cli writes and relays.
pub(crate) const BASE_FRAME: &str = kraken_dynamics::frames::BASE;
/// Frame of the raw force/torque reading.
pub(crate) const SENSOR_FRAME: &str = kraken_dynamics::frames::SENSOR;

/// The global options.
#[derive(Clone, Debug)]
pub(crate) struct Context {
    /// kraken-ctl instance.
    pub(crate) instance: String,
    /// How long to wait for kraken-ctl.
    pub(crate) timeout: Duration,
    /// A bridge's Zenoh endpoint to send commands through instead of shared memory.
    pub(crate) remote: Option<String>,
    /// `user:password` file to log in to Zenoh with.
    pub(crate) credentials: Option<std::path::PathBuf>,
    /// The ROS 2 domain id the Zenoh keys start with.
    pub(crate) domain: u32,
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

/// Who sends: `host-cli@<hostname>:<pid>`, as kraken-ctl reports it.
pub(crate) fn client_name() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let host = host.trim();
    format!("host-cli@{}:{}", if host.is_empty() { "localhost" } else { host }, std::process::id())
}

/// A mode on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ModeArg {
    /// Follow the trajectory with the position loop.
    Position,
    /// Joint-space admittance.
    JointAdmittance,
    /// Cartesian admittance of the tool (`admittance` too).
    #[value(alias = "admittance")]
    CartesianAdmittance,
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
            Self::CartesianAdmittance => MODE_CARTESIAN_ADMITTANCE,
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
            (ModeArg::CartesianAdmittance, "cartesian-admittance"),
            (ModeArg::Impedance, "impedance"),
        ] {
            assert_eq!(Some(m.code()), parse_mode(name));
            // Printed as the library's name, kebab case.
            let printed = clap::ValueEnum::to_possible_value(&m).unwrap();
            assert_eq!(printed.get_name(), name);
        }
        // The short spelling is still taken.
        assert_eq!(
            <ModeArg as clap::ValueEnum>::from_str("admittance", false),
            Ok(ModeArg::CartesianAdmittance)
        );
    }

    #[test]
    fn seconds_must_be_positive() {
        assert_eq!(parse_seconds("0.5"), Ok(Duration::from_millis(500)));
        assert!(parse_seconds("0").is_err());
        assert!(parse_seconds("nan").is_err());
        assert!(parse_seconds("x").is_err());
    }
}

/// `--model` and `--tip-link`: the arm, for every subcommand that needs its model.
#[derive(Debug, ClapArgs)]
pub(crate) struct ModelArgs {
    /// The arm: a built-in model name (`lab_2dof`, `kraken_7dof`) or a URDF file.
    #[arg(long = "model", value_name = "MODEL")]
    pub(crate) name: String,
    /// URDF link that is the tool (URDF models only); default: the chain's leaf link (a flange, `tool0`: fixed links included) when it is unique, else the last moving link.
    #[arg(long)]
    pub(crate) tip_link: Option<String>,
}

impl ModelArgs {
    /// The built-in model or the URDF file.
    ///
    /// # Errors
    /// Neither a built-in name nor a readable, valid URDF.
    pub(crate) fn load(&self) -> Result<HostChain> {
        let source = self.source()?;
        source.chain().with_context(|| format!("cannot load URDF {}", self.name))
    }

    /// Where `--model` comes from (nothing read yet).
    ///
    /// # Errors
    /// Neither a built-in name nor a file; `--tip-link` with a built-in model.
    pub(crate) fn source(&self) -> Result<ModelSource<'_>> {
        Ok(ModelSource::from_spec(&self.name, self.tip_link.as_deref())?)
    }
}

/// `--model`, `--tip-link`, `--tf-rate`: the arm a live subcommand draws (`record`,
/// `foxglove`, `bridge`).
#[derive(Debug, ClapArgs)]
pub(crate) struct RobotArgs {
    /// The arm kraken-ctl runs, to draw it: a built-in model name (`lab_2dof`,
    /// `kraken_7dof`) or its URDF file. Adds `/robot_description`, `/tf_static`, `/tf` and
    /// `/kraken/markers` (docs/telemetry-format.md).
    #[arg(long = "model", value_name = "MODEL")]
    pub(crate) model: Option<String>,
    /// URDF link that is the tool (URDF models only), as kraken-ctl's `model.tip_link`.
    #[arg(long, requires = "model")]
    pub(crate) tip_link: Option<String>,
    /// `/tf` and `/kraken/markers` per second of controller time (with `--model`), at most
    /// 500.
    #[arg(long, default_value_t = kraken_telemetry::log::DEFAULT_TF_RATE_HZ, value_parser = parse_tf_rate, requires = "model")]
    pub(crate) tf_rate: f64,
}

/// A `/tf` rate in (0, 500] Hz.
fn parse_tf_rate(s: &str) -> Result<f64, String> {
    let max = kraken_telemetry::log::MAX_TF_RATE_HZ;
    match s.parse::<f64>() {
        Ok(hz) if hz > 0.0 && hz <= max => Ok(hz),
        _ => Err(format!("{s} is not a rate in (0, {max}] Hz")),
    }
}

impl RobotArgs {
    /// The description of `--model`, none without it (before any telemetry is read).
    ///
    /// # Errors
    /// As [`robot_description`].
    pub(crate) fn description(&self) -> Result<Option<kraken_telemetry::log::RobotDescription>> {
        self.model
            .as_deref()
            .map(|spec| robot_description(spec, self.tip_link.as_deref(), self.tf_rate))
            .transpose()
    }

    /// `robot`'s joints are the `dof` that `source` publishes.
    ///
    /// # Errors
    /// Another joint count, naming both.
    pub(crate) fn check(
        &self,
        robot: Option<&kraken_telemetry::log::RobotDescription>,
        dof: usize,
        source: &str,
    ) -> Result<()> {
        if let (Some(r), Some(spec)) = (robot, &self.model)
            && r.chain().dof() != dof
        {
            bail!("--model {spec}: {} joints, {source} runs {dof}", r.chain().dof());
        }
        Ok(())
    }
}

/// The joint names of a live subcommand: `--joints` as given, else the stream's own (over
/// Zenoh), else the model's, else none (`joint1`, ... by `live_meta`).
pub(crate) fn joint_names(
    given: &[String],
    stream: &[String],
    robot: Option<&kraken_telemetry::log::RobotDescription>,
) -> Vec<String> {
    match (given.is_empty(), stream.is_empty(), robot) {
        (false, _, _) => given.to_vec(),
        (true, false, _) => stream.to_vec(),
        (true, true, Some(r)) => r.chain().joints().iter().map(|j| j.name.to_string()).collect(),
        (true, true, None) => Vec::new(),
    }
}

/// What draws the arm `spec` (a built-in model name or a URDF file) in a log or the live
/// view: the built-in model's export with its surface as visuals, or the URDF file itself,
/// publishing `/tf` at `tf_rate_hz`.
///
/// # Errors
/// Neither a built-in name nor a readable URDF the chain import takes (at most
/// `MAX_DESCRIPTION_BYTES`); `--tip-link` with a built-in model.
fn robot_description(
    spec: &str,
    tip_link: Option<&str>,
    tf_rate_hz: f64,
) -> Result<kraken_telemetry::log::RobotDescription> {
    use kraken_telemetry::log::RobotDescription;
    let description = match ModelSource::from_spec(spec, tip_link)? {
        ModelSource::Builtin(name) => {
            let chain = models::builtin(name)?;
            let geometry = models::builtin_geometry(name).ok();
            RobotDescription::from_chain(&chain, geometry.as_ref(), spec, SENSOR_FRAME)
        }
        ModelSource::Urdf { path, options } => RobotDescription::from_urdf_file(path, options, SENSOR_FRAME),
    };
    let description = description.and_then(|d| d.with_tf_rate(tf_rate_hz));
    description.with_context(|| format!("--model {spec}"))
}

/// Did this error come from writing into a pipe whose reader has gone (`| head`)?
pub(crate) fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// End the way a Unix tool ends when its reader closes the pipe: killed by `SIGPIPE`, which
/// the shell reports as status 141, with nothing on stderr. (Rust ignores `SIGPIPE` so that
/// writes fail instead; this restores the default action and raises it.)
#[allow(unsafe_code)]
pub(crate) fn exit_as_if_by_sigpipe() -> ! {
    use nix::sys::signal::{SigHandler, Signal, raise, signal};
    // SAFETY: restoring the default action of SIGPIPE installs no handler code, and nothing
    // else in this process changes SIGPIPE's disposition concurrently.
    let _ = unsafe { signal(Signal::SIGPIPE, SigHandler::SigDfl) };
    let _ = raise(Signal::SIGPIPE);
    // Not reached: the default action of SIGPIPE ends the process.
    std::process::exit(128 + Signal::SIGPIPE as i32)
}

/// A flag that Ctrl-C (SIGINT) or SIGTERM raises, for a subcommand that runs until stopped.
///
/// # Errors
/// The handlers cannot be installed.
pub(crate) fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handlers")?;
    }
    Ok(stop)
}

/// What a live subscriber's log or bridge names besides the samples: the joints (`joints`
/// as given, or `joint1`, `joint2`, ... for the `dof` the first sample has) and the frames.
///
/// # Errors
/// `--joints` with another count than the arm's joints.
pub(crate) fn live_meta(
    joints: &[String],
    dof: usize,
    model: String,
) -> anyhow::Result<kraken_telemetry::log::LogMeta> {
    let joint_names = if joints.is_empty() {
        (1..=dof).map(|i| format!("joint{i}")).collect()
    } else if joints.len() == dof {
        joints.to_vec()
    } else {
        anyhow::bail!("--joints: {} names for a {dof}-joint arm", joints.len());
    };
    Ok(kraken_telemetry::log::LogMeta {
        joint_names,
        base_frame: BASE_FRAME.into(),
        sensor_frame: SENSOR_FRAME.into(),
        model,
        robot: None,
    })
}
