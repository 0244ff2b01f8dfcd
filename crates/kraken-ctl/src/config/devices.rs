//! `[hal]`, `[sensor]`, `[encoders]` and `[gripper]`: the devices and their calibration.
//!
//! The backend and the cards it opens, the JR3's filter stage and mounting, what the
//! encoders' counts mean, and the gripper beside the arm.

use super::values::{FilterSetting, PerJoint, PerJointCounts, Setting, named_enum, pose_of};
use super::{check, check_debug};
use anyhow::{Result, bail};
use kraken_dynamics::Pose;
use kraken_hal::{EncoderScale, FilterStage};
use serde::Deserialize;
use std::path::PathBuf;

named_enum!(
    /// `[hal] backend`.
    Backend, "hal.backend", {
    /// The simulated arm.
    Sim => "sim",
    /// A JR3 PCI card and a Quanser Q8.
    Jr3Q8 => "jr3-q8",
});

/// `[hal]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HalSection {
    /// sim | jr3-q8.
    pub backend: Backend,
    /// PCI address of the JR3 card (`jr3-q8`), e.g. "0000:03:00.0"; first JR3 found if absent.
    pub jr3_pci: Option<String>,
    /// JR3 channel on the card.
    pub jr3_channel: usize,
    /// JR3 firmware (IDM) to download at start; absent: the card is already running.
    pub jr3_firmware: Option<PathBuf>,
    /// PCI address of the Q8 card (`jr3-q8`).
    pub q8_pci: Option<String>,
    /// Directory of the per-card lock files; absent: `$KRAKEN_LOCK_DIR`, else `/run/lock`.
    pub lock_dir: Option<PathBuf>,
    /// The start-up encoder sign check (`kraken_control::sign_check`); absent: on for
    /// `jr3-q8`, off for `sim`.
    pub sign_check: Option<bool>,
}

impl HalSection {
    /// Whether the encoder sign check runs before the loop.
    pub fn sign_check(&self) -> bool {
        self.sign_check.unwrap_or(self.backend == Backend::Jr3Q8)
    }
}

impl Default for HalSection {
    fn default() -> Self {
        Self {
            backend: Backend::Sim,
            jr3_pci: None,
            jr3_channel: 0,
            jr3_firmware: None,
            q8_pci: None,
            lock_dir: None,
            sign_check: None,
        }
    }
}

/// `[sensor]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSection {
    /// JR3 filter stage, `"F0"` to `"F6"`.
    pub filter: FilterSetting,
    /// Sensor frame origin in the base frame (m).
    pub mounting_xyz: [f64; 3],
    /// Sensor frame orientation in the base frame, URDF roll-pitch-yaw (rad).
    pub mounting_rpy: [f64; 3],
    /// Delay-consistent estimation: the model's wrench through the same stages as the
    /// reading before the two are compared.
    pub delay_consistent: DelayConsistent,
}

impl Default for SensorSection {
    fn default() -> Self {
        Self {
            filter: Setting(FilterStage::F2),
            mounting_xyz: [0.0; 3],
            mounting_rpy: [0.0; 3],
            delay_consistent: DelayConsistent::Auto,
        }
    }
}

impl SensorSection {
    /// The filter stage.
    pub fn filter_stage(&self) -> FilterStage {
        self.filter.0
    }

    /// The sensor's pose in the base frame.
    pub fn sensor_in_base(&self) -> Pose {
        pose_of(self.mounting_xyz, self.mounting_rpy)
    }

    /// Whether the estimate is delay-consistent at the configured stage.
    pub fn delay_consistent(&self) -> bool {
        match self.delay_consistent {
            DelayConsistent::On => true,
            DelayConsistent::Off => false,
            DelayConsistent::Auto => self.filter_stage() >= FilterStage::F3,
        }
    }

    /// Cycles the tare waits, at a loop period of `dt_s`, for the stage to settle after the
    /// arm comes to rest: 1.5 / cut-off (its step is within 0.1 % by about 0.95 / cut-off),
    /// at least 50 (F1-F3 settle within a few ms; F6 needs 3 s).
    pub fn tare_settle_cycles(&self, dt_s: f64) -> u32 {
        let stage = self.filter_stage();
        if stage == FilterStage::F0 {
            return 50;
        }
        ((1.5 / stage.cutoff_hz() / dt_s).ceil() as u32).max(50)
    }
}

/// `[sensor] delay_consistent`: whether the model's wrench goes through the stages:
/// `"auto"`, `"on"`, `"off"`, or `true` / `false` for on / off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DelayConsistent {
    /// From F3 on: where the stage's delay is longer than the model estimator's own lag.
    Auto,
    /// Always.
    On,
    /// Never (the model's wrench subtracted as it is).
    Off,
}

impl<'de> Deserialize<'de> for DelayConsistent {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Given {
            Flag(bool),
            Name(String),
        }
        match Given::deserialize(d) {
            Ok(Given::Flag(true)) => Ok(Self::On),
            Ok(Given::Flag(false)) => Ok(Self::Off),
            Ok(Given::Name(n)) if n == "auto" => Ok(Self::Auto),
            Ok(Given::Name(n)) if n == "on" => Ok(Self::On),
            Ok(Given::Name(n)) if n == "off" => Ok(Self::Off),
            Ok(Given::Name(n)) => Err(serde::de::Error::custom(format!(
                "sensor.delay_consistent = {n:?}: must be \"auto\", \"on\", \"off\", true or false"
            ))),
            Err(_) => Err(serde::de::Error::custom(
                "sensor.delay_consistent: must be \"auto\", \"on\", \"off\", true or false",
            )),
        }
    }
}

/// `[encoders]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderSection {
    /// Counts per joint revolution.
    pub counts_per_rev: PerJoint,
    /// +1 or -1 per joint.
    pub sign: PerJoint,
    /// Joint angle at zero counts (rad); exclusive with `home_rad`.
    pub offset_rad: Option<PerJoint>,
    /// Counts read at the home pose (with `home_rad`).
    pub zero_counts: Option<PerJointCounts>,
    /// Joint angles of the home pose (rad, with `zero_counts`).
    pub home_rad: Option<PerJoint>,
}

impl Default for EncoderSection {
    fn default() -> Self {
        Self {
            counts_per_rev: PerJoint::All(EncoderScale::FHA8C_100.counts_per_rev),
            sign: PerJoint::All(1.0),
            offset_rad: None,
            zero_counts: None,
            home_rad: None,
        }
    }
}

impl EncoderSection {
    /// The scale of each of `n` joints: `q = sign * 2 pi (counts - zero) / cpr + home`, that
    /// is an offset (angle at zero counts) of `home - sign * 2 pi zero / cpr`.
    ///
    /// # Errors
    /// A list of the wrong length, naming the key.
    pub fn scales(&self, n: usize) -> Result<Vec<EncoderScale>> {
        let cpr = self.counts_per_rev.resolve(n, "encoders.counts_per_rev")?;
        let sign = self.sign.resolve(n, "encoders.sign")?;
        let offset = match (&self.offset_rad, &self.zero_counts, &self.home_rad) {
            (Some(o), None, None) => o.resolve(n, "encoders.offset_rad")?,
            (None, Some(zero), Some(home)) => {
                let zero = zero.resolve(n, "encoders.zero_counts")?;
                let home = home.resolve(n, "encoders.home_rad")?;
                (0..n).map(|j| home[j] - sign[j] * core::f64::consts::TAU * zero[j] as f64 / cpr[j]).collect()
            }
            (None, None, None) => vec![0.0; n],
            // Config::validate refuses the other combinations.
            _ => bail!("encoders: give offset_rad, or zero_counts with home_rad"),
        };
        Ok((0..n)
            .map(|j| EncoderScale { counts_per_rev: cpr[j], sign: sign[j], offset_rad: offset[j] })
            .collect())
    }

    /// The angle reference: `offset_rad`, or `zero_counts` with `home_rad`, or neither.
    pub(super) fn validate_reference(&self) -> Result<()> {
        match (&self.offset_rad, &self.zero_counts, &self.home_rad) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => bail!(
                "encoders.offset_rad: give either offset_rad (the angle at zero counts) or the homing \
                 reference zero_counts + home_rad, not both"
            ),
            (None, Some(_), None) => {
                bail!("encoders.home_rad: zero_counts needs the home pose's angles (home_rad)")
            }
            (None, None, Some(_)) => {
                bail!("encoders.zero_counts: home_rad needs the counts read at the home pose (zero_counts)")
            }
            _ => {}
        }
        if let Some(PerJointCounts::Each(z)) = &self.zero_counts {
            check_debug(!z.is_empty(), "encoders.zero_counts", z, "one count per joint")?;
        }
        Ok(())
    }
}

named_enum!(
    /// `[gripper] kind`.
    GripperKind, "gripper.kind", {
    /// No gripper.
    None => "none",
    /// The simulated ROV gripper (simulated arm only).
    Sim => "sim",
});

/// `[gripper]`: a gripper axis outside the arm chain, stepped with each cycle.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSection {
    /// Which gripper.
    pub kind: GripperKind,
    /// The fingers' opening at the start (m).
    pub open_m: f64,
    /// Simulated: an object between the fingers from the start, this wide (m).
    pub object_width_m: Option<f64>,
    /// Simulated: its stiffness when squeezed (N/m).
    pub object_stiffness_n_m: f64,
}

impl Default for GripperSection {
    fn default() -> Self {
        Self { kind: GripperKind::None, open_m: 0.08, object_width_m: None, object_stiffness_n_m: 20_000.0 }
    }
}

impl GripperSection {
    /// Within the simulated gripper's stroke; an object only for a simulated one.
    pub(super) fn validate(&self, backend: Backend) -> Result<()> {
        let stroke = kraken_hal::sim::SimGripperConfig::ROV.max_width_m;
        check(
            self.open_m.is_finite() && (0.0..=stroke).contains(&self.open_m),
            "gripper.open_m",
            self.open_m,
            "within the stroke, 0..=0.1 m",
        )?;
        if let Some(w) = self.object_width_m {
            check(w.is_finite() && w > 0.0 && w < self.open_m, "gripper.object_width_m", w, "in 0..open_m")?;
        }
        check(
            self.object_stiffness_n_m.is_finite() && (1.0..=1e6).contains(&self.object_stiffness_n_m),
            "gripper.object_stiffness_n_m",
            self.object_stiffness_n_m,
            "in 1..=1e6 N/m",
        )?;
        if self.kind == GripperKind::Sim && backend != Backend::Sim {
            bail!(
                "gripper.kind = \"sim\": the simulated gripper goes with the simulated arm (hal.backend = \"sim\")"
            );
        }
        if self.kind == GripperKind::None && self.object_width_m.is_some() {
            bail!("gripper.object_width_m: an object for the simulated gripper, with kind = \"sim\"");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::config::tests::err;

    #[test]
    fn sensor_filter_is_chosen_and_a_bad_stage_is_named() {
        assert_eq!(Config::parse("").unwrap().sensor.filter_stage(), FilterStage::F2);
        let c = Config::parse("[sensor]\nfilter = \"F4\"").unwrap();
        assert_eq!(c.sensor.filter_stage(), FilterStage::F4);
        for bad in ["\"F7\"", "\"2\"", "\"\"", "3"] {
            let e = err(&format!("[sensor]\nfilter = {bad}"));
            assert!(e.contains("sensor.filter") || e.contains("filter"), "{bad}: {e}");
        }
        assert!(err("[sensor]\nfilter = \"F9\"").contains("sensor.filter"));
        assert!(err("[sensor]\nfiltre = \"F3\"").contains("filtre"));
    }

    /// The delay-consistent estimate is on from F3 by default (where it wins), forced by
    /// "on" or "off"; the tare waits 1.5 / cut-off for the stage to settle.
    #[test]
    fn delay_consistency_and_the_tare_follow_the_stage() {
        let at = |stage: &str, dc: &str| {
            let c = Config::parse(&format!("[sensor]\nfilter = \"{stage}\"\n{dc}")).unwrap();
            (c.sensor.delay_consistent(), c.sensor.tare_settle_cycles(0.002))
        };
        assert_eq!(at("F2", ""), (false, 50));
        assert_eq!(at("F3", ""), (true, 50));
        assert_eq!(at("F4", ""), (true, 96));
        assert_eq!(at("F6", "delay_consistent = \"off\""), (false, 1536));
        assert_eq!(at("F0", "delay_consistent = \"on\""), (true, 50));
        assert_eq!(at("F4", "delay_consistent = false"), (false, 96));
        assert_eq!(at("F1", "delay_consistent = true"), (true, 50));
        assert!(err("[sensor]\ndelay_consistent = 1").contains("sensor.delay_consistent"));
        assert!(err("[sensor]\ndelay_consistent = \"maybe\"").contains("\"auto\""));
    }

    /// Every stage by its name, lower case too; anything else refused naming the key, the
    /// value and the stages it may be.
    #[test]
    fn sensor_filter_is_a_stage_name_and_a_bad_one_names_the_key_and_the_stages() {
        for stage in FilterStage::ALL {
            for name in [stage.name().to_owned(), stage.name().to_lowercase()] {
                let c = Config::parse(&format!("[sensor]\nfilter = {name:?}")).unwrap();
                assert_eq!(c.sensor.filter_stage(), stage, "{name}");
            }
        }
        for bad in ["F7", "F", "f-2", " F2", "F2 "] {
            let e = err(&format!("[sensor]\nfilter = {bad:?}"));
            assert!(e.contains(&format!("sensor.filter = {bad:?}: must be one of F0..F6")), "{bad}: {e}");
        }
    }

    /// URDF rpy: `R = Rz(yaw) Ry(pitch) Rx(roll)`, checked against the product of the three
    /// elementary rotations written out.
    #[test]
    fn mounting_rpy_is_the_urdf_convention() {
        let c =
            Config::parse("[sensor]\nmounting_xyz = [0.01, -0.02, 0.03]\nmounting_rpy = [0.3, -0.5, 1.2]")
                .unwrap();
        let (r, p, y) = (0.3_f64, -0.5_f64, 1.2_f64);
        let rx = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
        let ry = nalgebra::Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
        let rz = nalgebra::Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
        let pose = c.sensor.sensor_in_base();
        assert!((pose.rotation.matrix() - rz * ry * rx).norm() < 1e-12);
        assert_eq!(pose.translation.vector, kraken_dynamics::Vec3::new(0.01, -0.02, 0.03));
        assert!(err("[sensor]\nmounting_rpy = [0.0, nan, 0.0]").contains("sensor.mounting_rpy"));
        assert!(err("[sensor]\nmounting_xyz = [0.0, 0.0, 9.0]").contains("sensor.mounting_xyz"));
        assert!(err("[sensor]\nmounting_xyz = [0.0, 0.0]").contains("mounting_xyz"));
        assert!(err("[sim]\nsensor_rpy = [0.0, 0.0, inf]").contains("sim.sensor_rpy"));
    }

    /// The homing reference: at the home pose the counts read `zero_counts` and the angles
    /// are `home_rad`; a quarter turn of counts later a -1 joint is a quarter turn lower.
    #[test]
    fn encoder_homing_gives_the_home_angles_at_the_home_counts() {
        let c = Config::parse(
            "[encoders]\nsign = [1, -1]\nzero_counts = [1000, -2000]\nhome_rad = [0.0, 1.5]\ncounts_per_rev = 800000",
        )
        .unwrap();
        let s = c.encoders.scales(2).unwrap();
        assert!((s[0].angle_rad(1000) - 0.0).abs() < 1e-12);
        assert!((s[1].angle_rad(-2000) - 1.5).abs() < 1e-12);
        assert!((s[1].angle_rad(-2000 + 200_000) - (1.5 - core::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert!((s[0].angle_rad(1000 + 400_000) - core::f64::consts::PI).abs() < 1e-12);
        // offset_rad is the angle at zero counts.
        let c = Config::parse("[encoders]\noffset_rad = [0.25, -1.0]").unwrap();
        let s = c.encoders.scales(2).unwrap();
        assert_eq!((s[0].angle_rad(0), s[1].angle_rad(0)), (0.25, -1.0));
        // The default: angles from the power-on (zero) counts, FHA-8C-100 resolution.
        let s = Config::parse("").unwrap().encoders.scales(2).unwrap();
        assert_eq!(s[1], EncoderScale::FHA8C_100);
    }

    #[test]
    fn bad_encoder_keys_are_named() {
        assert!(err("[encoders]\nsign = [1, 0.5]").contains("encoders.sign"));
        assert!(err("[encoders]\ncounts_per_rev = 0").contains("encoders.counts_per_rev"));
        assert!(err("[encoders]\noffset_rad = [0.0, nan]").contains("encoders.offset_rad"));
        assert!(err("[encoders]\nzero_counts = [1, 2]").contains("encoders.home_rad"));
        assert!(err("[encoders]\nhome_rad = [1, 2]").contains("encoders.zero_counts"));
        let both = err("[encoders]\noffset_rad = 0.1\nzero_counts = 0\nhome_rad = 0.0");
        assert!(both.contains("encoders.offset_rad"), "{both}");
        assert!(err("[encoders]\nzero_counts = [0.5, 1]\nhome_rad = 0.0").contains("zero_counts"));
        assert!(err("[sim]\nencoder_sign = 2").contains("sim.encoder_sign"));
        let c = Config::parse("[encoders]\nsign = [1, -1, 1]").unwrap();
        let e = format!("{:#}", c.encoders.scales(2).unwrap_err());
        assert!(e.contains("encoders.sign: 3 values for a 2-joint arm"), "{e}");
        let c = Config::parse("[encoders]\nzero_counts = [1, 2, 3]\nhome_rad = 0.0").unwrap();
        assert!(format!("{:#}", c.encoders.scales(2).unwrap_err()).contains("encoders.zero_counts"));
    }

    /// `[gripper]`: its opening within the stroke, an object narrower than it and only for
    /// the simulated gripper, which goes with the simulated arm; a script's gripper step
    /// takes its value.
    #[test]
    fn gripper_section_is_checked() {
        let ok = Config::parse("[gripper]\nkind = \"sim\"\nobject_width_m = 0.03").unwrap();
        assert_eq!((ok.gripper.kind, ok.gripper.object_width_m), (GripperKind::Sim, Some(0.03)));
        for (text, expect) in [
            ("[gripper]\nkind = \"sim\"\nopen_m = 0.5", "gripper.open_m = 0.5"),
            ("[gripper]\nkind = \"sim\"\nobject_width_m = 0.09", "gripper.object_width_m = 0.09"),
            ("[gripper]\nobject_width_m = 0.03", "with kind = \"sim\""),
            ("[gripper]\nkind = \"hydraulic\"", "gripper.kind = \"hydraulic\""),
            (
                "[gripper]\nkind = \"sim\"\n[hal]\nbackend = \"jr3-q8\"\nq8_pci = \"0000:04:00.0\"",
                "goes with the simulated arm",
            ),
            (
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.0\ngripper = \"grip\"",
                "scenario.steps[1].value",
            ),
            (
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.0\ngripper = \"release\"\nvalue = 1.0",
                "a release takes no value",
            ),
        ] {
            let e = err(text);
            assert!(e.contains(expect), "{text:?}: {e}");
        }
    }
}
