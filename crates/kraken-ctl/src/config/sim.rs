//! `[sim]`, `[water]` and `[base]`: the simulated arm, the water and the base it stands on.
//!
//! The simulated arm as it really is and its world (a moving ROV, a current, obstacles),
//! the water the arm is in, and what an IMU sample of a moving base must satisfy.

use super::devices::Backend;
use super::values::{PerJoint, named_enum};
use super::{check, check_debug};
use anyhow::{Result, bail};
use serde::Deserialize;
use std::path::PathBuf;

/// `[sim]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// Noise seed.
    pub seed: u64,
    /// Sensor noise on.
    pub noise: bool,
    /// Joint friction on.
    pub friction: bool,
    /// The simulated sensor's true origin in the base frame (m).
    pub sensor_xyz: [f64; 3],
    /// The simulated sensor's true orientation, URDF roll-pitch-yaw (rad).
    pub sensor_rpy: [f64; 3],
    /// The simulated encoders' true sign.
    pub encoder_sign: PerJoint,
    /// The simulated encoders' true angle at zero counts (rad).
    pub encoder_offset_rad: PerJoint,
    /// The ROV's heave amplitude along the base's z (m).
    pub heave_m: f64,
    /// Heave frequency (Hz).
    pub heave_hz: f64,
    /// The ROV's roll amplitude about the base's x (degrees).
    pub roll_deg: f64,
    /// Roll frequency (Hz).
    pub roll_hz: f64,
    /// A constant current in the world frame (m/s), felt by an arm in water.
    pub current_m_s: [f64; 3],
    /// The simulated IMU of `base.kind = "imu"`.
    pub imu: SimImuKind,
    /// Spring-like plane obstacles (at most [`kraken_hal::sim::world::MAX_ITEMS`]).
    pub obstacles: Vec<ObstacleSection>,
    /// What the simulated arm is against the model (`kraken_hal::sim::Truth`).
    pub truth: TruthSetting,
}

/// `[sim] truth`: `"nominal"` (the plant is the model itself), `"perturbed"` (every term of
/// [`kraken_hal::sim::TruthTerms`], seed 1), or a table `{ seed = 7, terms = ["inertia",
/// ...] }` (default seed 1, every term).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum TruthSetting {
    /// `"nominal"` or `"perturbed"`.
    Named(String),
    /// A seed and the terms on.
    Drawn(TruthTable),
}

/// `[sim.truth]` as a table.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruthTable {
    /// The seed the truth is drawn from (not the noise's).
    #[serde(default = "one")]
    pub seed: u64,
    /// The terms on, by name.
    #[serde(default = "every_term")]
    pub terms: Vec<String>,
}

fn one() -> u64 {
    1
}

fn every_term() -> Vec<String> {
    kraken_hal::sim::TruthTerms::NAMES.iter().map(|n| (*n).to_owned()).collect()
}

impl TruthSetting {
    /// The seed and terms to draw (no terms: the model itself).
    ///
    /// # Errors
    /// An unknown name or term, naming the key and what it may be.
    pub fn terms(&self) -> Result<(u64, kraken_hal::sim::TruthTerms)> {
        use kraken_hal::sim::TruthTerms;
        match self {
            Self::Named(n) if n == "nominal" => Ok((0, TruthTerms::NONE)),
            Self::Named(n) if n == "perturbed" => Ok((1, TruthTerms::ALL)),
            Self::Named(n) => {
                bail!("sim.truth = {n:?}: \"nominal\", \"perturbed\" or a table {{ seed, terms }}")
            }
            Self::Drawn(t) => {
                let mut terms = TruthTerms::NONE;
                for name in &t.terms {
                    terms =
                        terms.with(name).map_err(|e| anyhow::anyhow!("sim.truth.terms: {name:?}: {e}"))?;
                }
                Ok((t.seed, terms))
            }
        }
    }
}

impl Default for SimSection {
    fn default() -> Self {
        Self {
            seed: 1,
            noise: true,
            friction: true,
            sensor_xyz: [0.0; 3],
            sensor_rpy: [0.0; 3],
            encoder_sign: PerJoint::All(1.0),
            encoder_offset_rad: PerJoint::All(0.0),
            heave_m: 0.0,
            heave_hz: 0.2,
            roll_deg: 0.0,
            roll_hz: 0.1,
            current_m_s: [0.0; 3],
            imu: SimImuKind::MemsDvl,
            obstacles: Vec::new(),
            truth: TruthSetting::Named("nominal".into()),
        }
    }
}

impl SimSection {
    /// The ROV's motion, if it moves.
    pub fn base_profile(&self) -> Option<kraken_hal::sim::world::BaseProfile> {
        (self.heave_m > 0.0 || self.roll_deg > 0.0).then(|| kraken_hal::sim::world::BaseProfile {
            heave_m: self.heave_m,
            heave_hz: self.heave_hz,
            roll_rad: self.roll_deg.to_radians(),
            roll_hz: self.roll_hz,
        })
    }

    pub(super) fn validate_motion(&self) -> Result<()> {
        self.truth.terms()?;
        let most = kraken_hal::sim::world::MAX_ITEMS;
        if self.obstacles.len() > most {
            bail!("sim.obstacles: {} given, the simulator holds at most {most}", self.obstacles.len());
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            o.validate(k)?;
        }
        for (v, key, hi, range) in [
            (self.heave_m, "sim.heave_m", 2.0, "in 0..=2 m"),
            (self.heave_hz, "sim.heave_hz", 2.0, "in 0..=2 Hz"),
            (self.roll_deg, "sim.roll_deg", 30.0, "in 0..=30 degrees"),
            (self.roll_hz, "sim.roll_hz", 2.0, "in 0..=2 Hz"),
        ] {
            check(v.is_finite() && (0.0..=hi).contains(&v), key, v, range)?;
        }
        check_debug(
            self.current_m_s.iter().all(|c| c.is_finite() && c.abs() <= 3.0),
            "sim.current_m_s",
            self.current_m_s,
            "each within 3 m/s",
        )
    }
}

named_enum!(
    /// `[sim] imu`: the simulated IMU's errors (`kraken_hal::sim::ImuModel`).
    SimImuKind, "sim.imu", {
    /// A MEMS AHRS: noise, bias, attitude error, no velocity through the water.
    Mems => "mems",
    /// The MEMS IMU in the ROV's INS aided by a DVL: also the velocity through the water.
    MemsDvl => "mems-dvl",
    /// Perfect, with the water's velocity.
    Ideal => "ideal",
});

impl SimImuKind {
    /// The simulated IMU.
    pub fn model(self, seed: u64) -> kraken_hal::sim::ImuModel {
        use kraken_hal::sim::ImuModel;
        let m = match self {
            Self::Mems => ImuModel::MEMS,
            Self::MemsDvl => ImuModel::MEMS_DVL,
            Self::Ideal => ImuModel::IDEAL,
        };
        ImuModel { seed: seed ^ 0x1A2B, ..m }
    }
}

/// `[[sim.obstacles]]`: a plane that pushes back on one point of the arm.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSection {
    /// A point of the surface (base frame, m).
    pub point_m: [f64; 3],
    /// The surface's normal, into free space (base frame; normalised, not zero).
    pub normal: [f64; 3],
    /// Stiffness (N/m).
    pub stiffness_n_m: f64,
    /// Damping while in contact (N·s/m).
    #[serde(default = "default_obstacle_damping")]
    pub damping_n_s_m: f64,
    /// The link whose point meets the surface (0-based; default the last).
    #[serde(default)]
    pub link: Option<usize>,
    /// That point in the link's frame (m); default the tool's origin on the last link.
    #[serde(default)]
    pub link_point_m: Option<[f64; 3]>,
}

fn default_obstacle_damping() -> f64 {
    0.5
}

impl ObstacleSection {
    fn validate(&self, k: usize) -> Result<()> {
        let key = |f: &str| format!("sim.obstacles[{k}].{f}");
        let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite() && x.abs() <= 100.0);
        check_debug(finite(&self.point_m), &key("point_m"), self.point_m, "finite, within 100 m")?;
        let n = nalgebra::Vector3::from(self.normal).norm();
        check_debug(
            finite(&self.normal) && n > 1e-6,
            &key("normal"),
            self.normal,
            "a finite direction, not zero",
        )?;
        check(
            self.stiffness_n_m.is_finite() && self.stiffness_n_m > 0.0 && self.stiffness_n_m <= 1e7,
            &key("stiffness_n_m"),
            self.stiffness_n_m,
            "in (0, 1e7] N/m",
        )?;
        check(
            self.damping_n_s_m.is_finite() && (0.0..=1e5).contains(&self.damping_n_s_m),
            &key("damping_n_s_m"),
            self.damping_n_s_m,
            "in 0..=1e5 N·s/m",
        )?;
        if let Some(p) = &self.link_point_m {
            check_debug(finite(p), &key("link_point_m"), p, "finite, within 100 m")?;
        }
        Ok(())
    }

    /// The simulated obstacle on an arm whose last link is `last` and whose tool sits at
    /// `tool_point` on it; a link beyond the arm is refused.
    pub fn obstacle(
        &self,
        k: usize,
        last: usize,
        tool_point: [f64; 3],
    ) -> Result<kraken_hal::sim::world::Obstacle> {
        let link = self.link.unwrap_or(last);
        if link > last {
            bail!("sim.obstacles[{k}].link = {link}: the arm's links are 0..={last}");
        }
        let point = self.link_point_m.unwrap_or(if link == last { tool_point } else { [0.0; 3] });
        let normal = nalgebra::Vector3::from(self.normal).normalize();
        Ok(kraken_hal::sim::world::Obstacle {
            link,
            point_link: point.into(),
            normal_base: normal,
            offset_m: normal.dot(&nalgebra::Vector3::from(self.point_m)),
            stiffness: self.stiffness_n_m,
            damping: self.damping_n_s_m,
        })
    }
}

named_enum!(
    /// `[water] medium`.
    Medium, "water.medium", {
    /// In air: no hydrodynamics.
    Air => "air",
    /// Fresh water (1000 kg/m³): a lab tank.
    Fresh => "fresh",
    /// Sea water (1025 kg/m³).
    Sea => "sea",
});

/// `[water]`: the arm under water. The simulated arm is in it; the controller's model
/// holds its buoyancy, added mass and drag unless `in_model = false`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct WaterSection {
    /// Air, fresh or sea water.
    pub medium: Medium,
    /// The density instead of the medium's (kg/m³).
    pub density: Option<f64>,
    /// A sidecar TOML (`kraken-hydro/1`, docs/hydro-format.md) whose entries, keyed by
    /// link name, replace the hydrodynamics derived from the model's surface.
    pub hydro: Option<PathBuf>,
    /// The controller's model includes the water (off: to see what it costs not to).
    pub in_model: bool,
}

impl Default for WaterSection {
    fn default() -> Self {
        Self { medium: Medium::Air, density: None, hydro: None, in_model: true }
    }
}

impl WaterSection {
    /// The water, `None` in air.
    pub fn water(&self) -> Option<kraken_dynamics::Water> {
        let density = match self.medium {
            Medium::Air => return None,
            Medium::Fresh => kraken_dynamics::hydro::FRESH_WATER_DENSITY,
            Medium::Sea => kraken_dynamics::hydro::SEA_WATER_DENSITY,
        };
        Some(kraken_dynamics::Water { density: self.density.unwrap_or(density) })
    }

    pub(super) fn validate(&self) -> Result<()> {
        if let Some(d) = self.density {
            check(d.is_finite() && (900.0..=1100.0).contains(&d), "water.density", d, "in 900..=1100 kg/m³")?;
        }
        if self.medium == Medium::Air && (self.density.is_some() || self.hydro.is_some()) {
            bail!("water.density / water.hydro: the arm is in air; set water.medium = \"fresh\" or \"sea\"");
        }
        Ok(())
    }
}

named_enum!(
    /// `[base] kind`.
    BaseKind, "base.kind", {
    /// A fixed base (the lab; an ROV sitting on the seabed).
    Fixed => "fixed",
    /// An ROV that moves: the cycle reads its IMU and subtracts the base's motion.
    Imu => "imu",
});

/// `[base]`: the arm's base, and what an IMU sample must satisfy
/// (`kraken_control::base_motion::BaseMotionConfig`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BaseSection {
    /// Fixed, or read from the IMU.
    pub kind: BaseKind,
    /// Reads in a row that may find the IMU's counter unchanged.
    pub stale_reads: u32,
    /// Largest departure of the IMU's gravity from 9.81 m/s² (m/s²).
    pub gravity_tolerance: f64,
    /// Largest specific force (m/s²).
    pub max_specific_force: f64,
    /// Largest angular rate (rad/s).
    pub max_angular_rate: f64,
}

impl Default for BaseSection {
    fn default() -> Self {
        let c = kraken_control::base_motion::BaseMotionConfig::ROV;
        Self {
            kind: BaseKind::Fixed,
            stale_reads: c.stale_reads,
            gravity_tolerance: c.gravity_tolerance,
            max_specific_force: c.max_specific_force,
            max_angular_rate: c.max_angular_rate,
        }
    }
}

impl BaseSection {
    /// The IMU's limits for the controller.
    pub fn imu_config(&self) -> kraken_control::base_motion::BaseMotionConfig {
        kraken_control::base_motion::BaseMotionConfig {
            stale_reads: self.stale_reads,
            gravity_tolerance: self.gravity_tolerance,
            max_specific_force: self.max_specific_force,
            max_angular_rate: self.max_angular_rate,
        }
    }

    pub(super) fn validate(&self, backend: Backend) -> Result<()> {
        check(self.stale_reads <= 100, "base.stale_reads", self.stale_reads, "in 0..=100")?;
        for (v, key, lo, hi, range) in [
            (self.gravity_tolerance, "base.gravity_tolerance", 0.05, 5.0, "in 0.05..=5 m/s²"),
            (self.max_specific_force, "base.max_specific_force", 10.0, 200.0, "in 10..=200 m/s²"),
            (self.max_angular_rate, "base.max_angular_rate", 0.1, 20.0, "in 0.1..=20 rad/s"),
        ] {
            check(v.is_finite() && (lo..=hi).contains(&v), key, v, range)?;
        }
        if self.kind == BaseKind::Imu && backend != Backend::Sim {
            bail!(
                "base.kind = \"imu\": this build has no IMU driver for the hardware backend yet; only the simulated arm's IMU (hal.backend = \"sim\")"
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::tests::err;
    use crate::config::{Config, Feedforward};

    /// `[sim] truth` by name or as a table; unknown names, terms and keys are named.
    #[test]
    fn the_truth_is_a_name_or_a_seed_and_terms() {
        use kraken_hal::sim::TruthTerms;
        let terms = |toml: &str| Config::parse(toml).unwrap().sim.truth.terms().unwrap();
        assert_eq!(terms(""), (0, TruthTerms::NONE));
        assert_eq!(terms("[sim]\ntruth = \"perturbed\""), (1, TruthTerms::ALL));
        assert_eq!(terms("[sim.truth]\nseed = 4"), (4, TruthTerms::ALL));
        let only = TruthTerms::NONE.with("mounting").unwrap().with("friction").unwrap();
        assert_eq!(terms("[sim]\ntruth = { terms = [\"friction\", \"mounting\"] }"), (1, only));
        assert!(err("[sim]\ntruth = \"real\"").contains("sim.truth = \"real\""));
        assert!(err("[sim.truth]\nterms = [\"cables\"]").contains("sim.truth.terms: \"cables\""));
        assert!(Config::parse("[sim.truth]\nsed = 4").is_err());
    }

    /// The feed-forward by name; obstacles checked key by key, at most four.
    #[test]
    fn feedforward_and_obstacles_are_checked() {
        assert_eq!(Config::parse("").unwrap().controller.feedforward, Feedforward::Gravity);
        let c = Config::parse("[controller]\nfeedforward = \"inverse-dynamics\"").unwrap();
        assert_eq!(c.controller.feedforward, Feedforward::InverseDynamics);
        assert!(err("[controller]\nfeedforward = \"all\"").contains("controller.feedforward"));
        let wall =
            "[[sim.obstacles]]\npoint_m = [0.0, 0.5, 0.0]\nnormal = [0.0, -2.0, 0.0]\nstiffness_n_m = 10.0\n";
        let c = Config::parse(wall).unwrap();
        let o = c.sim.obstacles[0].obstacle(0, 1, [0.0; 3]).unwrap();
        assert_eq!((o.link, o.stiffness, o.damping), (1, 10.0, 0.5));
        assert!((o.normal_base - nalgebra::Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((o.offset_m + 0.5).abs() < 1e-12, "the plane through point_m: {}", o.offset_m);
        assert!(c.sim.obstacles[0].obstacle(0, 0, [0.0; 3]).is_ok());
        let beyond = Config::parse(&format!("{wall}link = 5\n")).unwrap();
        assert!(
            format!("{:#}", beyond.sim.obstacles[0].obstacle(0, 1, [0.0; 3]).unwrap_err())
                .contains("link = 5")
        );
        for (bad, key) in [
            ("normal = [0.0, 0.0, 0.0]", "normal = [0.0, -2.0, 0.0]"),
            ("stiffness_n_m = -1.0", "stiffness_n_m = 10.0"),
            ("point_m = [0.0, nan, 0.0]", "point_m = [0.0, 0.5, 0.0]"),
        ] {
            let e = err(&wall.replace(key, bad));
            let field = bad.split(' ').next().unwrap();
            assert!(e.contains(&format!("sim.obstacles[0].{field}")), "{bad}: {e}");
        }
        assert!(err(&wall.repeat(5)).contains("at most 4"));
        assert!(err(&format!("{wall}depth = 1.0\n")).contains("depth"));
    }
}
