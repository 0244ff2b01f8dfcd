//! The TOML configuration of `kraken-ctl`, every key checked before anything moves.
//!
//! An unknown key, a wrong type or a value out of range is an error that names the key.
//! Every key has a default, so an empty file (or none) runs the lab arm in simulation.
//!
//! # Where each section lives
//! - here: [`Config`] itself, its parse, the check of the whole, and `[model]`;
//! - `values`: what the sections share: [`PerJoint`] lists, names read as a [`Setting`],
//!   the named enums, [`pose_of`];
//! - `control`: `[controller]`, `[safety]`, `[operator]`;
//! - `scenario`: `[scenario]` and its `[[scenario.steps]]`;
//! - `devices`: `[hal]`, `[sensor]`, `[encoders]`, `[gripper]`;
//! - `sim`: `[sim]` (with `[[sim.obstacles]]`), `[water]`, `[base]`;
//! - `runtime`: `[loop]`, `[log]`, `[telemetry]`.
//!
//! Each section's struct, its defaults and its check sit together; the checks share
//! `check` and `check_debug`, which spell every refusal `key = value: must be range`.
//!
//! # Every key
//! The full configuration, every key with its default and meaning, is
//! `examples/full.toml` (a test checks it names every key):
//!
#![doc = concat!("```toml\n", include_str!("../../../../examples/full.toml"), "```")]

mod control;
mod devices;
mod runtime;
mod scenario;
mod sim;
mod values;

pub use control::{ControllerSection, Feedforward, HeartbeatSetting, OperatorSection, SafetySection};
pub use devices::{
    Backend, DelayConsistent, EncoderSection, GripperKind, GripperSection, HalSection, SensorSection,
};
pub use runtime::{LogSection, LoopSection, TelemetrySection, WakeKind};
pub use scenario::{GripperAction, ScenarioKind, ScenarioSection, ScriptStep, SetParameter, StepTrajectory};
pub use sim::{
    BaseKind, BaseSection, Medium, ObstacleSection, SimImuKind, SimSection, TruthSetting, TruthTable,
    WaterSection,
};
pub use values::{
    AxesSetting, FilterSetting, InteractionSetting, ModeSetting, Named, PerJoint, PerJointCounts,
    PerJointValue, Setting, pose_of,
};

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The whole configuration.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm model.
    pub model: ModelSection,
    /// Control law and gains.
    pub controller: ControllerSection,
    /// Stops and the limits supervised.
    pub safety: SafetySection,
    /// The operator station's heartbeat.
    pub operator: OperatorSection,
    /// What the run does.
    pub scenario: ScenarioSection,
    /// The force/torque sensor: filter stage and mounting.
    pub sensor: SensorSection,
    /// Encoder calibration.
    pub encoders: EncoderSection,
    /// Hardware or simulation.
    pub hal: HalSection,
    /// The simulated arm.
    pub sim: SimSection,
    /// The gripper.
    pub gripper: GripperSection,
    /// The water the arm is in.
    pub water: WaterSection,
    /// The base: fixed, or an ROV whose IMU the cycle reads.
    pub base: BaseSection,
    /// The MCAP log.
    pub log: LogSection,
    /// The real-time loop.
    #[serde(rename = "loop")]
    pub run_loop: LoopSection,
    /// Telemetry.
    pub telemetry: TelemetrySection,
}

/// `[model]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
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

impl Default for ModelSection {
    fn default() -> Self {
        Self { name: Some("lab_2dof".into()), urdf: None, tip_link: None, parameters: None }
    }
}

impl ModelSection {
    /// A built-in model's name or a URDF file, not both.
    fn validate(&self) -> Result<()> {
        match (&self.name, &self.urdf) {
            (Some(_), Some(_)) => bail!("model: give either name or urdf, not both"),
            (None, None) => bail!("model: give name (a built-in model) or urdf (a file)"),
            (Some(n), None) => check(
                kraken_dynamics::models::BUILTIN_MODELS.contains(&n.as_str()),
                "model.name",
                n,
                &format!("one of {:?}", kraken_dynamics::models::BUILTIN_MODELS),
            ),
            (None, Some(_)) => Ok(()),
        }
    }
}

impl Config {
    /// The embedded default, `kraken-ctl` without `--config`: [`Config::default`] on the
    /// simulated arm, waking hybrid at the default `spin_us` (450 us). On this project's
    /// 2-core VM that is what wakes the loop within 20 us at the 99.9th percentile (1 us
    /// measured, sleep: 114 us) for 21 % of a core (docs/realtime.md). A configuration file
    /// keeps `wake = "sleep"` unless it says otherwise: on a PREEMPT_RT target with an
    /// isolated CPU sleeping is usually on time, and the spin's CPU is the file's choice.
    pub fn embedded() -> Self {
        Self { run_loop: LoopSection { wake: WakeKind::Hybrid, ..LoopSection::default() }, ..Self::default() }
    }

    /// Read and check a file.
    ///
    /// # Errors
    /// Unreadable file, TOML error (with the key and line), or a value out of range.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("bad config {}", path.display()))
    }

    /// Parse and check TOML text.
    ///
    /// # Errors
    /// As [`Config::load`].
    pub fn parse(text: &str) -> Result<Self> {
        let mut cfg: Config = toml::from_str(text)?;
        // `[model] urdf` alone: the built-in model a config without `[model]` runs is not
        // also named (that would read as both given).
        let table: toml::Table = toml::from_str(text)?;
        let named = table.get("model").and_then(|m| m.get("name")).is_some();
        if cfg.model.urdf.is_some() && !named {
            cfg.model.name = None;
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// Check every value that has a range.
    ///
    /// # Errors
    /// The first key out of range, named.
    pub fn validate(&self) -> Result<()> {
        self.controller.validate()?;
        self.safety.validate()?;
        self.operator.validate(self.run_loop.rate_hz)?;
        self.scenario.validate()?;
        self.gripper.validate(self.hal.backend)?;
        self.water.validate()?;
        self.base.validate(self.hal.backend)?;
        self.sim.validate_motion()?;
        self.validate_sensor_and_encoders()?;
        if self.hal.backend == Backend::Jr3Q8 && self.hal.q8_pci.is_none() {
            bail!("hal.q8_pci: the PCI address of the Q8 card is needed with backend = \"jr3-q8\"");
        }
        self.run_loop.validate()?;
        self.model.validate()?;
        self.log.validate()?;
        check(!self.telemetry.instance.is_empty(), "telemetry.instance", "\"\"", "a non-empty name")?;
        Ok(())
    }

    /// `[sensor]`, `[encoders]` and the simulated hardware's own mounting and encoders.
    fn validate_sensor_and_encoders(&self) -> Result<()> {
        let sn = &self.sensor;
        let xyz_ok = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= 5.0);
        let rpy_ok = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= core::f64::consts::TAU);
        check_debug(xyz_ok(&sn.mounting_xyz), "sensor.mounting_xyz", sn.mounting_xyz, "finite, within 5 m")?;
        check_debug(
            rpy_ok(&sn.mounting_rpy),
            "sensor.mounting_rpy",
            sn.mounting_rpy,
            "finite, within 2 pi rad",
        )?;
        let sim = &self.sim;
        check_debug(xyz_ok(&sim.sensor_xyz), "sim.sensor_xyz", sim.sensor_xyz, "finite, within 5 m")?;
        check_debug(rpy_ok(&sim.sensor_rpy), "sim.sensor_rpy", sim.sensor_rpy, "finite, within 2 pi rad")?;
        let e = &self.encoders;
        for &v in e.counts_per_rev.values() {
            check_debug(v.is_finite() && v >= 1.0, "encoders.counts_per_rev", v, "a count of at least 1")?;
        }
        for (key, g) in [("encoders.sign", &e.sign), ("sim.encoder_sign", &sim.encoder_sign)] {
            for &v in g.values() {
                check_debug(v == 1.0 || v == -1.0, key, v, "1 or -1")?;
            }
        }
        let angle_ok = |v: f64| v.is_finite() && v.abs() <= 100.0;
        for (key, g) in [
            ("encoders.offset_rad", e.offset_rad.as_ref()),
            ("encoders.home_rad", e.home_rad.as_ref()),
            ("sim.encoder_offset_rad", Some(&sim.encoder_offset_rad)),
        ] {
            for &v in g.map(PerJoint::values).unwrap_or_default() {
                check_debug(angle_ok(v), key, v, "a finite angle within 100 rad")?;
            }
        }
        e.validate_reference()
    }
}

/// `Ok` when `ok`, else the error `key = v: must be range`.
fn check(ok: bool, key: &str, v: impl std::fmt::Display, range: &str) -> Result<()> {
    if ok { Ok(()) } else { bail!("{key} = {v}: must be {range}") }
}

/// [`check`] with the value in its `Debug` form (lists, and numbers as TOML would not
/// spell them: `1e20`).
fn check_debug(ok: bool, key: &str, v: impl std::fmt::Debug, range: &str) -> Result<()> {
    check(ok, key, format_args!("{v:?}"), range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_config_is_the_lab_arm_in_simulation() {
        let c = Config::parse("").unwrap();
        assert_eq!(c.model.name.as_deref(), Some("lab_2dof"));
        assert_eq!(c.hal.backend, Backend::Sim);
        assert_eq!(c.run_loop.rate_hz, 500.0);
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
        // A URDF alone is the model; naming a built-in one too is refused.
        let c = Config::parse("[model]\nurdf = \"arm.urdf\"").unwrap();
        assert_eq!((c.model.name, c.model.urdf), (None, Some("arm.urdf".into())));
        let e =
            format!("{:#}", Config::parse("[model]\nname = \"lab_2dof\"\nurdf = \"a.urdf\"").unwrap_err());
        assert!(e.contains("either name or urdf"), "{e}");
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

    pub(super) fn err(text: &str) -> String {
        format!("{:#}", Config::parse(text).unwrap_err())
    }

    /// The fields serde expects where `unknown_key` is refused: its own list, from the
    /// error message of `deny_unknown_fields` ("expected one of `a`, `b`").
    fn fields_expected(toml_text: &str) -> Vec<String> {
        let e = toml::from_str::<Config>(toml_text).unwrap_err().to_string();
        let list = e.split("expected").nth(1).unwrap_or_else(|| panic!("no field list in: {e}"));
        list.split('`').skip(1).step_by(2).map(str::to_owned).collect()
    }

    #[test]
    fn the_full_example_names_every_key() {
        let text = include_str!("../../../../examples/full.toml");
        // Valid as it stands: every value in range, the keys of one backend and mode.
        Config::parse(text).unwrap();
        let table: toml::Table = toml::from_str(text).unwrap();
        // Each key given, or shown commented out (`# key = ...`), in its section.
        let named = |section: &str, key: &str| {
            let mut inside = false;
            text.lines().any(|line| {
                let l = line.trim_start_matches('#').trim();
                if l.starts_with('[') {
                    let name = l.trim_matches(|c| c == '[' || c == ']').split(']').next().unwrap_or("");
                    // A table or array of tables under the section names its key.
                    if name == format!("{section}.{key}") {
                        return true;
                    }
                    inside = name == section || name.starts_with(&format!("{section}."));
                }
                inside && (l.starts_with(&format!("{key} =")) || l.starts_with(&format!("{key}=")))
            })
        };
        let sections = fields_expected("unknown_key = 1");
        assert!(sections.len() >= 10, "{sections:?}");
        let mut missing = Vec::new();
        for section in &sections {
            if !table.contains_key(section) {
                missing.push(format!("[{section}]"));
                continue;
            }
            if !table[section].is_table() {
                continue;
            }
            for key in fields_expected(&format!("[{section}]\nunknown_key = 1")) {
                if !named(section, &key) {
                    missing.push(format!("{section}.{key}"));
                }
            }
        }
        assert!(missing.is_empty(), "examples/full.toml lacks {missing:?}");
    }
}
