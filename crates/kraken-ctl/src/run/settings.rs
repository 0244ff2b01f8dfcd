//! The configuration as settings: the controller's, and the devices'.
//!
//! The devices': the encoders' scales, the drives, the watchdog, the locks, the JR3.

use crate::config::{Config, ControllerSection, Feedforward, SafetySection};
use crate::lock;
use anyhow::{Result, bail};
use kraken_control::admittance::AxisParams;
use kraken_control::cycle::ImpedanceParams;
use kraken_control::{CartesianAxes, ControllerConfig};
use kraken_dynamics::Chain;
use kraken_hal::{DriveModel, EncoderScale, FilterStage};
use std::path::PathBuf;

/// The drives' watchdog timeout (s): three periods of the loop (6 ms at 500 Hz, the Q8's
/// default), so a loop at any rate keeps it fed and a dead one stops the arm within three.
pub(super) fn watchdog_s(cfg: &Config) -> f64 {
    3.0 / cfg.run_loop.rate_hz
}

/// The controller's configuration for the arm `chain` (the controller's model): the loop's
/// period, the joints' PD and feed-forward, the sensor's filter replica and tare, the
/// admittance, impedance and null space, the posture, the sensor's mounting, the stops
/// and limits supervised, the heartbeat and the IMU's limits.
///
/// # Errors
/// A setting that does not fit the arm, naming the key: a per-joint list of the wrong
/// length, the tool's orientation on fewer than 6 joints, a posture past a soft limit, a
/// soft-limit margin that leaves a joint no room.
pub(crate) fn controller_config<const N: usize>(
    cfg: &Config,
    chain: &Chain<N>,
) -> Result<ControllerConfig<N>> {
    let c = &cfg.controller;
    let mut cc = ControllerConfig::<N>::lab();
    cc.dt_s = 1.0 / cfg.run_loop.rate_hz;
    set_joint_pd(&mut cc, c, chain)?;
    cc.sensor_filter_replica = cfg.sensor.delay_consistent().then(|| cfg.sensor.filter_stage());
    cc.tare_settle_cycles = cfg.sensor.tare_settle_cycles(cc.dt_s);
    set_admittance_and_impedance(&mut cc, c, chain)?;
    if let Some(posture) = &c.posture {
        cc.posture = Some(posture_within_soft_limits(cfg, chain, posture)?);
    }
    cc.sensor_in_base = cfg.sensor.sensor_in_base();
    set_safety(&mut cc, &cfg.safety, chain)?;
    cc.heartbeat = cfg.operator.heartbeat();
    cc.imu = cfg.base.imu_config();
    Ok(cc)
}

/// The joints' PD gains (`controller.kp`, `kd`) and what the model feeds forward.
///
/// # Errors
/// A gain list of the wrong length, naming the key.
fn set_joint_pd<const N: usize>(
    cc: &mut ControllerConfig<N>,
    c: &ControllerSection,
    chain: &Chain<N>,
) -> Result<()> {
    let kp = c.kp.resolve(chain.dof(), "controller.kp")?;
    let kd = c.kd.resolve(chain.dof(), "controller.kd")?;
    cc.kp = core::array::from_fn(|i| kp[i]);
    cc.kd = core::array::from_fn(|i| kd[i]);
    cc.gravity_compensation = c.feedforward != Feedforward::None;
    cc.inertia_feedforward = c.feedforward == Feedforward::InverseDynamics;
    Ok(())
}

/// The admittance (Cartesian, joint, rotational, null space), the impedance, the tool
/// directions controlled, the collision reflex, the interaction point and the force
/// feed-forward.
///
/// # Errors
/// `controller.axes = "pose"` on an arm of fewer than 6 joints.
fn set_admittance_and_impedance<const N: usize>(
    cc: &mut ControllerConfig<N>,
    c: &ControllerSection,
    chain: &Chain<N>,
) -> Result<()> {
    let axis = AxisParams { inertia: c.mass, stiffness: c.stiffness, damping_ratio: c.damping_ratio };
    cc.cartesian = axis;
    cc.joint = axis;
    cc.rotational = AxisParams {
        inertia: c.rotational_inertia,
        stiffness: c.rotational_stiffness,
        damping_ratio: c.rotational_damping_ratio,
    };
    cc.impedance = ImpedanceParams::uniform(
        c.impedance_stiffness,
        c.impedance_damping,
        c.impedance_rotational_stiffness,
        c.impedance_rotational_damping,
        cc.impedance.joint_damping,
    );
    if c.axes.0 == CartesianAxes::Pose && chain.dof() < 6 {
        bail!(
            "controller.axes = \"pose\": the tool's orientation needs 6 joints or more, and this arm has {}",
            chain.dof()
        );
    }
    cc.cartesian_axes = c.axes.0;
    cc.null_space = AxisParams {
        inertia: c.null_inertia,
        stiffness: c.null_stiffness,
        damping_ratio: c.null_damping_ratio,
    };
    cc.collision_force_n = c.collision_force_n;
    cc.interaction = c.interaction.0;
    cc.force_feedforward = c.force_feedforward;
    cc.null_limit_zone_rad = c.null_limit_zone_rad;
    Ok(())
}

/// `controller.posture`, one angle per joint, each within the joint's soft limits.
///
/// # Errors
/// The wrong number of angles, or one past a soft limit, naming the joint.
fn posture_within_soft_limits<const N: usize>(
    cfg: &Config,
    chain: &Chain<N>,
    posture: &[f64],
) -> Result<[f64; N]> {
    if posture.len() != chain.dof() {
        bail!("controller.posture: {} angles for an arm of {} joints", posture.len(), chain.dof());
    }
    for (j, (&q, joint)) in posture.iter().zip(chain.joints()).enumerate() {
        let m = cfg.safety.soft_limit_margin_rad;
        let (lower, upper) = (joint.limits.lower + m, joint.limits.upper - m);
        if !(q.is_finite() && (lower..=upper).contains(&q)) {
            bail!(
                "controller.posture: joint {} at {q} rad, outside its soft limits {lower:.3}..={upper:.3} rad",
                j + 1
            );
        }
    }
    Ok(core::array::from_fn(|j| posture[j]))
}

/// `[safety]`: how stops are carried out and the limits supervised.
///
/// # Errors
/// A soft-limit margin that leaves some joint no room between its soft limits.
fn set_safety<const N: usize>(
    cc: &mut ControllerConfig<N>,
    s: &SafetySection,
    chain: &Chain<N>,
) -> Result<()> {
    cc.stop.decel_rad_s2 = s.stop1_decel_rad_s2;
    cc.stop.settle_s = s.stop1_settle_s;
    cc.stop.hold_escalate_s = s.hold_escalate_s;
    cc.stop.hold_max_error_rad = s.hold_max_error_rad;
    cc.max_following_error_rad = s.max_following_error_rad;
    cc.max_stall_periods = s.max_stall_periods;
    cc.max_late_cycles = s.max_late_cycles;
    cc.estop_category = if s.estop_category == 1 {
        kraken_control::StopCategory::Stop1
    } else {
        kraken_control::StopCategory::Stop0
    };
    cc.move_accel_rad_s2 = s.move_accel_rad_s2;
    cc.sensor_full_scale = s.sensor_full_scale;
    cc.max_wrench_step = s.max_wrench_step;
    cc.soft_limit_margin_rad = s.soft_limit_margin_rad;
    if let Some(j) =
        chain.joints().iter().find(|j| j.limits.upper - j.limits.lower <= 2.0 * s.soft_limit_margin_rad)
    {
        bail!(
            "safety.soft_limit_margin_rad = {}: joint {} has a range of {} rad, which leaves no room between its soft limits",
            s.soft_limit_margin_rad,
            j.name,
            j.limits.upper - j.limits.lower
        );
    }
    Ok(())
}

/// The encoders' scales of `[encoders]`: what kraken-ctl believes counts mean.
///
/// # Errors
/// A list of the wrong length, naming the key.
pub(super) fn encoder_scales<const N: usize>(cfg: &Config, dof: usize) -> Result<[EncoderScale; N]> {
    let scales = cfg.encoders.scales(dof)?;
    Ok(core::array::from_fn(|j| scales.get(j).copied().unwrap_or(EncoderScale::FHA8C_100)))
}

/// The simulated encoders as they really are (`[sim] encoder_sign`, `encoder_offset_rad`).
///
/// # Errors
/// A list of the wrong length, naming the key.
pub(super) fn sim_encoder_truth<const N: usize>(cfg: &Config, dof: usize) -> Result<[EncoderScale; N]> {
    let sign = cfg.sim.encoder_sign.resolve(dof, "sim.encoder_sign")?;
    let offset = cfg.sim.encoder_offset_rad.resolve(dof, "sim.encoder_offset_rad")?;
    Ok(core::array::from_fn(|j| EncoderScale {
        sign: sign.get(j).copied().unwrap_or(1.0),
        offset_rad: offset.get(j).copied().unwrap_or(0.0),
        ..EncoderScale::FHA8C_100
    }))
}

/// The directory of the per-card locks (`hal.lock_dir`, `$KRAKEN_LOCK_DIR`, `/run/lock`).
pub(super) fn lock_dir(cfg: &Config) -> PathBuf {
    lock::lock_dir(cfg.hal.lock_dir.as_deref())
}

/// The simulated arm's drives: the SC-610's scaling sized to each joint's torque limit
/// (unchanged for the lab arm's FHA-8C, whose limit is its 44.8 N·m; a joint without a
/// positive finite limit keeps the SC-610's).
pub(super) fn sim_drives<const N: usize>(chain: &Chain<N>) -> [DriveModel; N] {
    core::array::from_fn(|j| match chain.joints().get(j).map(|joint| joint.limits.effort) {
        Some(e) if e.is_finite() && e > 0.0 => DriveModel::SC610_FHA8C.sized_for(e),
        _ => DriveModel::SC610_FHA8C,
    })
}

/// The JR3 driver's configuration: the filter stage of `sensor.filter`.
pub(super) fn jr3_config(stage: FilterStage) -> kraken_hal::jr3::Jr3Config {
    kraken_hal::jr3::Jr3Config { filter: stage, ..kraken_hal::jr3::Jr3Config::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::tests::config_err;
    use kraken_dynamics::models;

    /// `controller.force_feedforward` and `controller.posture` reach the controller; a share
    /// past 1, a posture of the wrong length or past a soft limit are named.
    #[test]
    fn feedforward_and_posture_reach_the_controller_and_bad_ones_are_named() {
        let chain = models::lab_2dof();
        let cfg = crate::config::Config::parse(
            "[controller]\nforce_feedforward = 1.0\nposture = [0.1, 1.2]\nnull_limit_zone_rad = 0.3",
        )
        .unwrap();
        let cc = controller_config::<2>(&cfg, &chain).unwrap();
        assert_eq!((cc.force_feedforward, cc.posture, cc.null_limit_zone_rad), (1.0, Some([0.1, 1.2]), 0.3));
        let e = config_err("[controller]\nnull_limit_zone_rad = -0.1");
        assert!(e.contains("controller.null_limit_zone_rad = -0.1: must be in 0..=1"), "{e}");
        let e = config_err("[controller]\nforce_feedforward = 1.5");
        assert!(e.contains("controller.force_feedforward = 1.5: must be in 0..=1"), "{e}");
        let short = crate::config::Config::parse("[controller]\nposture = [0.1]").unwrap();
        let e = controller_config::<2>(&short, &chain).unwrap_err().to_string();
        assert!(e.contains("controller.posture: 1 angles for an arm of 2 joints"), "{e}");
        let past = crate::config::Config::parse("[controller]\nposture = [0.1, 9.0]").unwrap();
        let e = controller_config::<2>(&past, &chain).unwrap_err().to_string();
        assert!(e.contains("joint 2 at 9 rad, outside its soft limits"), "{e}");
    }

    /// The simulated drives: the lab arm's are the SC-610 on the FHA-8C exactly; the 7-joint
    /// arm's give each joint its torque limit at full command.
    #[test]
    fn simulated_drives_give_each_joint_its_torque_limit() {
        assert_eq!(sim_drives(&models::lab_2dof()), [DriveModel::SC610_FHA8C; 2]);
        let seven = models::kraken_7dof();
        for (d, j) in sim_drives(&seven).iter().zip(seven.joints()) {
            assert!((d.torque_for_volts(d.volt_limit) - j.limits.effort).abs() < 1e-9);
        }
    }

    /// `[safety]` defaults are the controller's, a setting reaches it, and a bad one is
    /// named with its range.
    #[test]
    fn safety_settings_default_to_the_controllers_and_bad_ones_are_named() {
        let c = crate::config::Config::parse("").unwrap();
        let lab = kraken_control::ControllerConfig::<2>::lab();
        assert_eq!(c.safety.stop1_decel_rad_s2, lab.stop.decel_rad_s2);
        assert_eq!(c.safety.max_wrench_step, lab.max_wrench_step);
        let c = crate::config::Config::parse("[safety]\nstop1_decel_rad_s2 = 4.0\nmax_stall_periods = 2")
            .unwrap();
        let cc = controller_config(&c, &kraken_dynamics::models::lab_2dof()).unwrap();
        assert_eq!((cc.stop.decel_rad_s2, cc.max_stall_periods), (4.0, 2));
        let e = config_err("[safety]\nhold_escalate_s = 0.0");
        assert!(e.contains("safety.hold_escalate_s = 0: must be > 0"), "{e}");
        let e = config_err("[safety]\nsensor_full_scale = [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]");
        assert!(e.contains("safety.sensor_full_scale"), "{e}");
        let c = crate::config::Config::parse("[safety]\nestop_category = 1").unwrap();
        let cc = controller_config(&c, &kraken_dynamics::models::lab_2dof()).unwrap();
        assert_eq!(cc.estop_category, kraken_control::StopCategory::Stop1);
        assert!(
            config_err("[safety]\nestop_category = 2").contains("safety.estop_category = 2: must be 0 or 1")
        );
        let e = config_err("[safety]\nmax_stall_periods = 0");
        assert!(e.contains("safety.max_stall_periods"), "{e}");
        assert!(config_err("[safety]\nstop_decel = 1.0").contains("stop_decel"));
        // Soft limits: a margin that leaves no room on some joint is refused with the joint.
        let lab_chain = kraken_dynamics::models::lab_2dof();
        let c = crate::config::Config::parse("[safety]\nsoft_limit_margin_rad = 0.1").unwrap();
        assert_eq!(controller_config(&c, &lab_chain).unwrap().soft_limit_margin_rad, 0.1);
        let c = crate::config::Config::parse("[safety]\nsoft_limit_margin_rad = 2.5").unwrap();
        let e = format!("{:#}", controller_config(&c, &lab_chain).unwrap_err());
        assert!(e.contains("safety.soft_limit_margin_rad = 2.5: joint") && e.contains("no room"), "{e}");
        assert!(
            config_err("[safety]\nsoft_limit_margin_rad = -0.1").contains("safety.soft_limit_margin_rad")
        );
    }

    /// `[operator]`: no heartbeat by default (the lab); required, with its timeout and the
    /// stop its loss calls for; bad values named.
    #[test]
    fn operator_heartbeat_is_off_by_default_and_checked_when_required() {
        let lab_chain = kraken_dynamics::models::lab_2dof();
        let c = crate::config::Config::parse("").unwrap();
        assert_eq!(controller_config(&c, &lab_chain).unwrap().heartbeat, None);
        let c = crate::config::Config::parse(
            "[operator]\nheartbeat = \"required\"\nheartbeat_timeout_s = 0.3\nheartbeat_loss_stop = 1",
        )
        .unwrap();
        let h = controller_config(&c, &lab_chain).unwrap().heartbeat.unwrap();
        assert_eq!((h.timeout_s, h.category), (0.3, kraken_control::StopCategory::Stop1));
        let c = crate::config::Config::parse("[operator]\nheartbeat = \"required\"").unwrap();
        let h = controller_config(&c, &lab_chain).unwrap().heartbeat.unwrap();
        assert_eq!(h.category, kraken_control::StopCategory::Stop2, "an ROV arm holds by default");
        assert!(config_err("[operator]\nheartbeat = \"sometimes\"").contains("heartbeat"));
        let e = config_err("[operator]\nheartbeat_loss_stop = 3");
        assert!(e.contains("operator.heartbeat_loss_stop = 3: must be 0, 1 or 2"), "{e}");
        let e = config_err("[operator]\nheartbeat_timeout_s = 0.001");
        assert!(e.contains("operator.heartbeat_timeout_s"), "{e}");
        assert!(config_err("[operator]\nheartbeat_timout_s = 1.0").contains("heartbeat_timout_s"));
    }
}
