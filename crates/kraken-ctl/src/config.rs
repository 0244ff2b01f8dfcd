//! The TOML configuration of `kraken-ctl`, checked in full before anything moves: an
//! unknown key, a wrong type or a value out of range is an error that names the key.
//!
//! Every key has a default, so an empty file (or none) runs the lab arm in simulation.
//!
//! ```toml
//! [model]
//! name = "lab_2dof"            # or "kraken_7dof"; or urdf = "arm.urdf" (+ tip_link)
//! parameters = "result.json"    # optional: `host-cli identify`'s result for the controller
//!
//! [controller]
//! mode = "cartesian-admittance" # position | joint-admittance | cartesian-admittance | impedance
//! kp = 1500.0                   # N·m/rad, every joint (or a list, one per joint)
//! kd = 10.0
//! mass = 0.5                    # admittance
//! stiffness = 3.0
//! damping_ratio = 1.0
//! collision_force_n = 40.0
//!
//! [scenario]
//! kind = "default"              # default | hold | excitation
//! push_n = [0.0, 0.15, 0.0]     # the virtual push at the tool (sim), base frame
//! trajectory = "excite.toml"    # excitation only: a `host-cli excite` file (path from the
//!                               # working directory, like log.path)
//!
//! [hal]
//! backend = "sim"               # sim | jr3-q8
//! jr3_pci = "0000:03:00.0"      # jr3-q8 only
//! q8_pci = "0000:04:00.0"
//!
//! [sim]
//! seed = 1
//! noise = true
//! friction = true
//!
//! [log]
//! path = "kraken.mcap"
//!
//! [loop]
//! rate_hz = 500.0
//! realtime = true               # try SCHED_FIFO + mlockall, warn and go on if refused
//! cpu = 1                       # optional pinning
//! ```

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The whole configuration.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct Config {
    /// The arm model.
    pub model: ModelConfig,
    /// Control law and gains.
    pub controller: ControllerSection,
    /// What the run does.
    pub scenario: ScenarioConfig,
    /// Hardware or simulation.
    pub hal: HalConfig,
    /// The simulated arm.
    pub sim: SimSection,
    /// The MCAP log.
    pub log: LogConfig,
    /// The real-time loop.
    #[serde(rename = "loop")]
    pub rt: LoopConfig,
    /// Telemetry.
    pub telemetry: TelemetryConfig,
}

/// `[model]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct ModelConfig {
    /// A built-in model name.
    pub name: Option<String>,
    /// A URDF file instead.
    pub urdf: Option<PathBuf>,
    /// The URDF link that is the tool; default: the chain's leaf link (a flange, `tool0`: fixed links included) when it is unique, else the last moving link.
    pub tip_link: Option<String>,
    /// Identified parameters for the controller's model (`host-cli identify`'s result);
    /// absent: the model's own. The simulated arm always stays the model itself.
    pub parameters: Option<PathBuf>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self { name: Some("lab_2dof".into()), urdf: None, tip_link: None, parameters: None }
    }
}

/// A gain for every joint, or one per joint.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub(crate) enum PerJoint {
    /// The same for all.
    All(f64),
    /// One per joint.
    Each(Vec<f64>),
}

impl PerJoint {
    /// The values for `n` joints.
    ///
    /// # Errors
    /// A list of the wrong length.
    pub(crate) fn resolve(&self, n: usize, key: &str) -> Result<Vec<f64>> {
        match self {
            Self::All(v) => Ok(vec![*v; n]),
            Self::Each(v) if v.len() == n => Ok(v.clone()),
            Self::Each(v) => bail!("{key}: {} values for a {n}-joint arm", v.len()),
        }
    }
}

/// `[controller]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct ControllerSection {
    /// position | joint-admittance | cartesian-admittance | impedance.
    pub mode: String,
    /// PD proportional gain (N·m/rad).
    pub kp: PerJoint,
    /// PD derivative gain (N·m·s/rad).
    pub kd: PerJoint,
    /// Admittance mass.
    pub mass: f64,
    /// Admittance stiffness.
    pub stiffness: f64,
    /// Admittance damping ratio.
    pub damping_ratio: f64,
    /// Impedance stiffness (N/m).
    pub impedance_stiffness: f64,
    /// Impedance damping (N·s/m).
    pub impedance_damping: f64,
    /// Collision reflex threshold (N).
    pub collision_force_n: f64,
}

impl Default for ControllerSection {
    fn default() -> Self {
        Self {
            mode: "cartesian-admittance".into(),
            kp: PerJoint::All(1500.0),
            kd: PerJoint::All(10.0),
            mass: 0.5,
            stiffness: 3.0,
            damping_ratio: 1.0,
            impedance_stiffness: 300.0,
            impedance_damping: 30.0,
            collision_force_n: 40.0,
        }
    }
}

/// `[scenario]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct ScenarioConfig {
    /// default (tare, bell move, push, release, hold) | hold (tare, then the mode until
    /// stopped) | excitation (tare, move to the start, run `trajectory` in position mode).
    pub kind: String,
    /// The virtual push at the tool in the simulator (base frame, N).
    pub push_n: [f64; 3],
    /// The excitation trajectory file (`kind = "excitation"`).
    pub trajectory: Option<PathBuf>,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self { kind: "default".into(), push_n: [0.0, 0.15, 0.0], trajectory: None }
    }
}

/// `[hal]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct HalConfig {
    /// sim | jr3-q8.
    pub backend: String,
    /// PCI address of the JR3 card (`jr3-q8`), e.g. "0000:03:00.0"; first JR3 found if absent.
    pub jr3_pci: Option<String>,
    /// JR3 channel on the card.
    pub jr3_channel: usize,
    /// JR3 firmware (IDM) to download at start; absent: the card is already running.
    pub jr3_firmware: Option<PathBuf>,
    /// PCI address of the Q8 card (`jr3-q8`).
    pub q8_pci: Option<String>,
}

impl Default for HalConfig {
    fn default() -> Self {
        Self { backend: "sim".into(), jr3_pci: None, jr3_channel: 0, jr3_firmware: None, q8_pci: None }
    }
}

/// `[sim]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct SimSection {
    /// Noise seed.
    pub seed: u64,
    /// Sensor noise on.
    pub noise: bool,
    /// Joint friction on.
    pub friction: bool,
}

impl Default for SimSection {
    fn default() -> Self {
        Self { seed: 1, noise: true, friction: true }
    }
}

/// `[log]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct LogConfig {
    /// MCAP file to write.
    pub path: PathBuf,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self { path: "kraken.mcap".into() }
    }
}

/// `[loop]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct LoopConfig {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Ask for SCHED_FIFO and mlockall.
    pub realtime: bool,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// CPU to pin the loop to.
    pub cpu: Option<usize>,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self { rate_hz: 500.0, realtime: true, priority: 50, cpu: None }
    }
}

/// `[telemetry]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct TelemetryConfig {
    /// iceoryx2 instance name (services `kraken/<instance>/...`).
    pub instance: String,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self { instance: "default".into() }
    }
}

impl Config {
    /// Read and check a file.
    ///
    /// # Errors
    /// Unreadable file, TOML error (with the key and line), or a value out of range.
    pub(crate) fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("bad config {}", path.display()))
    }

    /// Parse and check TOML text.
    ///
    /// # Errors
    /// As [`Config::load`].
    pub(crate) fn parse(text: &str) -> Result<Self> {
        let cfg: Config = toml::from_str(text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value that has a range.
    ///
    /// # Errors
    /// The first key out of range, named.
    pub(crate) fn validate(&self) -> Result<()> {
        fn check(ok: bool, key: &str, v: impl std::fmt::Display, range: &str) -> Result<()> {
            if ok { Ok(()) } else { bail!("{key} = {v}: must be {range}") }
        }
        let c = &self.controller;
        let modes = ["position", "joint-admittance", "cartesian-admittance", "impedance"];
        check(modes.contains(&c.mode.as_str()), "controller.mode", &c.mode, &format!("one of {modes:?}"))?;
        check(
            c.mass.is_finite() && (0.01..=100.0).contains(&c.mass),
            "controller.mass",
            c.mass,
            "in 0.01..=100",
        )?;
        check(
            c.stiffness.is_finite() && (0.0..=10_000.0).contains(&c.stiffness),
            "controller.stiffness",
            c.stiffness,
            "in 0..=10000",
        )?;
        check(
            c.damping_ratio.is_finite() && (0.3..=5.0).contains(&c.damping_ratio),
            "controller.damping_ratio",
            c.damping_ratio,
            "in 0.3..=5",
        )?;
        check(
            c.impedance_stiffness.is_finite() && (0.0..=5000.0).contains(&c.impedance_stiffness),
            "controller.impedance_stiffness",
            c.impedance_stiffness,
            "in 0..=5000",
        )?;
        check(
            c.impedance_damping.is_finite() && (0.0..=500.0).contains(&c.impedance_damping),
            "controller.impedance_damping",
            c.impedance_damping,
            "in 0..=500",
        )?;
        check(
            c.collision_force_n.is_finite() && c.collision_force_n > 0.0,
            "controller.collision_force_n",
            c.collision_force_n,
            "> 0",
        )?;
        for (key, g) in [("controller.kp", &c.kp), ("controller.kd", &c.kd)] {
            let values = match g {
                PerJoint::All(v) => vec![*v],
                PerJoint::Each(v) => v.clone(),
            };
            for v in values {
                check(v.is_finite() && (0.0..=100_000.0).contains(&v), key, v, "in 0..=100000")?;
            }
        }
        let s = &self.scenario;
        check(
            ["default", "hold", "excitation"].contains(&s.kind.as_str()),
            "scenario.kind",
            &s.kind,
            "default, hold or excitation",
        )?;
        match (s.kind.as_str(), &s.trajectory) {
            ("excitation", None) => {
                bail!("scenario.trajectory: kind = \"excitation\" needs a trajectory file (host-cli excite)")
            }
            ("excitation", Some(_)) => {}
            (kind, Some(_)) => {
                bail!("scenario.trajectory: only used with kind = \"excitation\", not {kind:?}")
            }
            _ => {}
        }
        check(
            s.push_n.iter().all(|v| v.is_finite() && v.abs() <= 100.0),
            "scenario.push_n",
            format!("{:?}", s.push_n),
            "finite, within 100 N",
        )?;
        check(
            ["sim", "jr3-q8"].contains(&self.hal.backend.as_str()),
            "hal.backend",
            &self.hal.backend,
            "sim or jr3-q8",
        )?;
        if self.hal.backend == "jr3-q8" && self.hal.q8_pci.is_none() {
            bail!("hal.q8_pci: the PCI address of the Q8 card is needed with backend = \"jr3-q8\"");
        }
        check(
            self.rt.rate_hz.is_finite() && (10.0..=4000.0).contains(&self.rt.rate_hz),
            "loop.rate_hz",
            self.rt.rate_hz,
            "in 10..=4000",
        )?;
        check((1..=99).contains(&self.rt.priority), "loop.priority", self.rt.priority, "in 1..=99")?;
        match (&self.model.name, &self.model.urdf) {
            (Some(_), Some(_)) => bail!("model: give either name or urdf, not both"),
            (None, None) => bail!("model: give name (a built-in model) or urdf (a file)"),
            (Some(n), None) => check(
                kraken_dynamics::models::BUILTIN_MODELS.contains(&n.as_str()),
                "model.name",
                n,
                &format!("one of {:?}", kraken_dynamics::models::BUILTIN_MODELS),
            )?,
            (None, Some(_)) => {}
        }
        check(!self.telemetry.instance.is_empty(), "telemetry.instance", "\"\"", "a non-empty name")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_config_is_the_lab_arm_in_simulation() {
        let c = Config::parse("").unwrap();
        assert_eq!(c.model.name.as_deref(), Some("lab_2dof"));
        assert_eq!(c.hal.backend, "sim");
        assert_eq!(c.rt.rate_hz, 500.0);
    }

    #[test]
    fn bad_configs_name_the_key() {
        let e = format!("{:#}", Config::parse("[controller]\nstifness = 3").unwrap_err());
        assert!(e.contains("stifness"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nstiffness = -3.0").unwrap_err());
        assert!(e.contains("controller.stiffness"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nmode = \"dance\"").unwrap_err());
        assert!(e.contains("controller.mode"), "{e}");
        let e = format!("{:#}", Config::parse("[model]\nname = \"octopus\"").unwrap_err());
        assert!(e.contains("model.name"), "{e}");
        let e = format!("{:#}", Config::parse("[loop]\nrate_hz = \"fast\"").unwrap_err());
        assert!(e.contains("rate_hz"), "{e}");
        let e = format!("{:#}", Config::parse("[hal]\nbackend = \"jr3-q8\"").unwrap_err());
        assert!(e.contains("hal.q8_pci"), "{e}");
        let e = format!("{:#}", Config::parse("[controller]\nkp = [1.0, nan]").unwrap_err());
        assert!(e.contains("controller.kp"), "{e}");
        let e = format!("{:#}", Config::parse("[scenario]\nkind = \"excitation\"").unwrap_err());
        assert!(e.contains("scenario.trajectory"), "{e}");
        let e = format!("{:#}", Config::parse("[scenario]\ntrajectory = \"e.toml\"").unwrap_err());
        assert!(e.contains("scenario.trajectory"), "{e}");
        let ok = Config::parse("[scenario]\nkind = \"excitation\"\ntrajectory = \"e.toml\"").unwrap();
        assert_eq!(ok.scenario.trajectory.as_deref(), Some(Path::new("e.toml")));
    }
}
