//! Wiring: the model, the devices (simulated arm or JR3 + Q8), the controller, telemetry,
//! operator commands and the log, around the periodic loop.

use crate::config::{Backend, BaseKind, Config, Feedforward, GripperKind, PerJoint, ScenarioKind, pose_of};
use crate::lock;
use crate::rt::{self, Histogram, Periodic, RtStatus};
use crate::scenario::{Action, Scenario};
use anyhow::{Context, Result, bail};
use kraken_control::admittance::AxisParams;
use kraken_control::cartesian::AxisSelection;
use kraken_control::contact::LocatorConfig;
use kraken_control::cycle::ImpedanceParams;
use kraken_control::gripper::{GripperConfig, GripperGoal, GripperLaw};
use kraken_control::trajectory::Trajectory;
use kraken_control::{
    CartesianAxes, Command, Controller, ControllerConfig, CycleSample, Fault, InteractionPoint, Mode,
    Payload, Phase,
};
use kraken_dynamics::geometry::Geometry;
use kraken_dynamics::urdf::{UrdfOptions, geometry_from_urdf_file};
use kraken_dynamics::{Chain, HostChain, JointLimits, Vec3, Water, models};
use kraken_formats::excitation::ExcitationFile;
use kraken_formats::hydro::HydroFile;
use kraken_formats::identification::IdentificationResult;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::sim::{GripObject, SimGripper, SimGripperConfig};
use kraken_hal::sim::{SimArm, SimConfig};
use kraken_hal::{
    BaseMotionSensor, DriveModel, EncoderScale, Encoders, FilterStage, ForceTorqueSensor, MotorDrives,
};
use kraken_telemetry::ipc::{
    CommandKind, CommandReply, GRIPPER_GRIP, GRIPPER_OPEN, GRIPPER_RELEASE, LoopLink, OperatorCommand, Relay,
};
use kraken_telemetry::log::{LogMeta, LogProducer, LogWriter, RobotDescription};
use kraken_telemetry::{CycleTiming, TelemetrySample};
use std::cell::RefCell;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Command-line choices on top of the configuration.
#[derive(Clone, Debug)]
pub(crate) struct RunOptions {
    /// Stop after this many seconds (default: the scenario's length).
    pub duration_s: Option<f64>,
    /// Do not wait for the clock (simulator only).
    pub as_fast_as_possible: bool,
    /// Log path override.
    pub log_path: Option<PathBuf>,
    /// Set by SIGTERM and the other terminating signals (`main::STOP_SIGNALS`).
    pub stop: Arc<AtomicBool>,
}

/// What a run did, for the summary.
#[derive(Clone, Debug, Default)]
pub(crate) struct Summary {
    /// Model and backend line.
    pub what: String,
    /// Real-time setup.
    pub rt: RtStatus,
    /// Cycles run.
    pub cycles: u64,
    /// Controller time at the end (s).
    pub time_s: f64,
    /// Wake-up lateness.
    pub jitter: Histogram,
    /// Compute time per cycle.
    pub compute: Histogram,
    /// Overruns.
    pub overruns: u32,
    /// RMS and max of |q - q_cmd| over running cycles (rad).
    pub tracking_rms_rad: f64,
    /// Largest |q - q_cmd| (rad).
    pub tracking_max_rad: f64,
    /// Peak estimated tool force (N) and when (s).
    pub peak_force_n: (f64, f64),
    /// Faults latched at the end, and the first.
    pub faults: Vec<&'static str>,
    /// The first fault.
    pub first_fault: Option<String>,
    /// Log file and its statistics.
    pub log: String,
    /// Why the log is incomplete, when its writer failed (the run itself went on).
    pub log_error: Option<String>,
    /// Telemetry published and lost.
    pub telemetry: (u64, u64),
    /// Nodes of dead processes (a killed monitor or recorder) the relay removed.
    pub dead_nodes_cleaned: u64,
    /// Operator commands answered.
    pub commands: u64,
    /// Hybrid wake: the spin window, and the share of a core the spinning took.
    pub spin: Option<(Duration, f64)>,
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "kraken-ctl: {}", self.what)?;
        let sched = if self.rt.fifo { "SCHED_FIFO" } else { "normal priority" };
        writeln!(
            f,
            "ran {:.2} s, {} cycles at {sched}, {} overruns",
            self.time_s, self.cycles, self.overruns
        )?;
        if self.jitter.count() == 0 {
            writeln!(f, "wake-up lateness: not measured (no deadlines as fast as possible)")?;
        } else {
            writeln!(f, "real time: {}", self.rt.describe())?;
            writeln!(f, "wake-up lateness: {}", self.jitter.summary())?;
        }
        if let Some((spin, share)) = self.spin {
            writeln!(
                f,
                "wake: hybrid, spinning the last {} us before each deadline: {:.1} % of a core",
                spin.as_micros(),
                100.0 * share
            )?;
        }
        writeln!(f, "cycle compute:    {}", self.compute.summary())?;
        writeln!(
            f,
            "tracking |q - q_cmd|: rms {:.3} mrad, max {:.3} mrad",
            self.tracking_rms_rad * 1e3,
            self.tracking_max_rad * 1e3
        )?;
        writeln!(
            f,
            "peak estimated external force: {:.3} N at {:.2} s",
            self.peak_force_n.0, self.peak_force_n.1
        )?;
        match &self.first_fault {
            None => writeln!(f, "faults: none")?,
            Some(first) => writeln!(f, "faults: {} (first: {first})", self.faults.join(", "))?,
        }
        writeln!(f, "log: {}", self.log)?;
        write!(
            f,
            "telemetry: {} samples published, {} lost; {} operator commands answered; \
             {} dead processes' iceoryx2 nodes removed",
            self.telemetry.0, self.telemetry.1, self.commands, self.dead_nodes_cleaned
        )
    }
}

/// Load the configured model as a host chain.
///
/// # Errors
/// An unknown model or a bad URDF.
pub(crate) fn load_model(cfg: &Config) -> Result<(String, HostChain)> {
    if let Some(path) = &cfg.model.urdf {
        let opts = UrdfOptions { tip_link: cfg.model.tip_link.as_deref() };
        let chain = HostChain::from_urdf_file(path, opts)
            .with_context(|| format!("model.urdf {}", path.display()))?;
        return Ok((path.display().to_string(), chain));
    }
    let name = cfg.model.name.clone().unwrap_or_default();
    let chain = models::builtin(&name).with_context(|| format!("model.name {name}"))?;
    Ok((name, chain))
}

/// The arm's surface for the contact locator: the built-in model's, or the URDF's
/// `<collision>` elements (what was approximated or left out said on stderr); `None`, with
/// the reason on stderr, when there is none: the run goes on without contact location.
fn contact_surface(cfg: &Config) -> Option<Geometry> {
    let found = match &cfg.model.urdf {
        Some(path) => {
            let opts = UrdfOptions { tip_link: cfg.model.tip_link.as_deref() };
            geometry_from_urdf_file(path, opts).map_err(|e| e.to_string()).map(|u| {
                for note in &u.notes {
                    eprintln!("kraken-ctl: contact location: {note}");
                }
                if !u.uncovered.is_empty() {
                    eprintln!(
                        "kraken-ctl: contact location: no <collision> on {}: contacts there are not located",
                        u.uncovered.join(", ")
                    );
                }
                u.geometry
            })
        }
        None => {
            models::builtin_geometry(cfg.model.name.as_deref().unwrap_or_default()).map_err(|e| e.to_string())
        }
    };
    match found {
        Ok(g) if !g.is_empty() => Some(g),
        Ok(_) => {
            eprintln!("kraken-ctl: contact location off: the model has no <collision> on its moving links");
            None
        }
        Err(e) => {
            eprintln!("kraken-ctl: contact location off: {e}");
            None
        }
    }
}

/// Run the configured job.
///
/// # Errors
/// Anything that stops it before or while it runs; the drives are stopped first.
pub(crate) fn run(cfg: &Config, opts: &RunOptions) -> Result<Summary> {
    let (name, mut chain) = load_model(cfg)?;
    let (mut model, identified) = controller_model(cfg, &chain)?;
    let surface = contact_surface(cfg);
    if let Some(water) = cfg.water.water() {
        submerge(cfg, &mut chain, water, surface.as_ref())?;
        if cfg.water.in_model {
            submerge(cfg, &mut model, water, surface.as_ref())?;
        }
    }
    kraken_control::dispatch_control_dof!(chain.dof(),
        N => run_n::<N>(cfg, opts, &name, identified.as_deref(), chain.resized::<N>()?, model.resized::<N>()?, surface),
        d => bail!("model {name}: {d} joints; this build runs arms of 1 to {} joints", kraken_control::MAX_CONTROL_DOF)
    )
}

/// Put `chain` in `water`: each link's buoyancy, added mass and drag from the arm's
/// surface (strip theory, `kraken_dynamics::hydro`), then the entries of `water.hydro`.
///
/// # Errors
/// An unreadable or impossible sidecar file, naming the link and key.
fn submerge(cfg: &Config, chain: &mut HostChain, water: Water, surface: Option<&Geometry>) -> Result<()> {
    match surface {
        Some(g) => chain.submerge(water, g).context("water: the hydrodynamics of the model's surface")?,
        None => {
            chain.set_water(Some(water)).context("water.density")?;
            if cfg.water.hydro.is_none() {
                eprintln!(
                    "kraken-ctl: water: the model has no surface, so no link has buoyancy, added mass or drag; give them in water.hydro"
                );
            }
        }
    }
    if let Some(path) = &cfg.water.hydro {
        let file = HydroFile::load(path).with_context(|| format!("water.hydro {}", path.display()))?;
        if let Some(d) = file.density
            && (d - water.density).abs() > 0.01 * water.density
        {
            eprintln!(
                "kraken-ctl: water.hydro {} gives its values for {d} kg/m³, the arm is in {} kg/m³: its added mass is used as given",
                path.display(),
                water.density
            );
        }
        file.apply(chain).with_context(|| format!("water.hydro {}", path.display()))?;
    }
    Ok(())
}

/// The controller's model: `chain` with the identified parameters of `model.parameters`
/// when given (and a note of where they came from), else `chain` itself.
///
/// # Errors
/// An unreadable result or one identified for another arm, naming the key.
fn controller_model(cfg: &Config, chain: &HostChain) -> Result<(HostChain, Option<String>)> {
    let Some(path) = &cfg.model.parameters else { return Ok((chain.clone(), None)) };
    let key = || format!("model.parameters {}", path.display());
    let result = IdentificationResult::load(path).with_context(key)?;
    let model = result.apply_to(chain, path).with_context(key)?;
    let note = format!(
        "identified parameters from {} ({} base parameters)",
        path.display(),
        result.base_parameters.len()
    );
    Ok((model, Some(note)))
}

/// The drives' watchdog timeout (s): three periods of the loop (6 ms at 500 Hz, the Q8's
/// default), so a loop at any rate keeps it fed and a dead one stops the arm within three.
fn watchdog_s(cfg: &Config) -> f64 {
    3.0 / cfg.run_loop.rate_hz
}

pub(crate) fn controller_config<const N: usize>(
    cfg: &Config,
    chain: &Chain<N>,
) -> Result<ControllerConfig<N>> {
    let c = &cfg.controller;
    let mut cc = ControllerConfig::<N>::lab();
    cc.dt_s = 1.0 / cfg.run_loop.rate_hz;
    let kp = c.kp.resolve(chain.dof(), "controller.kp")?;
    let kd = c.kd.resolve(chain.dof(), "controller.kd")?;
    cc.kp = core::array::from_fn(|i| kp[i]);
    cc.kd = core::array::from_fn(|i| kd[i]);
    cc.gravity_compensation = c.feedforward != Feedforward::None;
    cc.inertia_feedforward = c.feedforward == Feedforward::InverseDynamics;
    cc.sensor_filter_replica = cfg.sensor.delay_consistent().then(|| cfg.sensor.filter_stage());
    cc.tare_settle_cycles = cfg.sensor.tare_settle_cycles(cc.dt_s);
    let axis = AxisParams { mass: c.mass, stiffness: c.stiffness, damping_ratio: c.damping_ratio };
    cc.cartesian = axis;
    cc.joint = axis;
    cc.rotational = AxisParams {
        mass: c.rotational_inertia,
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
    cc.null_space =
        AxisParams { mass: c.null_inertia, stiffness: c.null_stiffness, damping_ratio: c.null_damping_ratio };
    cc.collision_force_n = c.collision_force_n;
    cc.interaction = c.interaction.0;
    cc.force_feedforward = c.force_feedforward;
    cc.null_limit_zone_rad = c.null_limit_zone_rad;
    if let Some(posture) = &c.posture {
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
        cc.posture = Some(core::array::from_fn(|j| posture[j]));
    }
    cc.sensor_in_base = cfg.sensor.sensor_in_base();
    let s = &cfg.safety;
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
    cc.heartbeat = cfg.operator.heartbeat();
    cc.imu = cfg.base.imu_config();
    Ok(cc)
}

/// The encoders' scales of `[encoders]`: what kraken-ctl believes counts mean.
///
/// # Errors
/// A list of the wrong length, naming the key.
fn encoder_scales<const N: usize>(cfg: &Config, dof: usize) -> Result<[EncoderScale; N]> {
    let scales = cfg.encoders.scales(dof)?;
    Ok(core::array::from_fn(|j| scales.get(j).copied().unwrap_or(EncoderScale::FHA8C_100)))
}

/// The simulated encoders as they really are (`[sim] encoder_sign`, `encoder_offset_rad`).
///
/// # Errors
/// A list of the wrong length, naming the key.
fn sim_encoder_truth<const N: usize>(cfg: &Config, dof: usize) -> Result<[EncoderScale; N]> {
    let sign = cfg.sim.encoder_sign.resolve(dof, "sim.encoder_sign")?;
    let offset = cfg.sim.encoder_offset_rad.resolve(dof, "sim.encoder_offset_rad")?;
    Ok(core::array::from_fn(|j| EncoderScale {
        sign: sign.get(j).copied().unwrap_or(1.0),
        offset_rad: offset.get(j).copied().unwrap_or(0.0),
        ..EncoderScale::FHA8C_100
    }))
}

/// The directory of the per-card locks (`hal.lock_dir`, `$KRAKEN_LOCK_DIR`, `/run/lock`).
fn lock_dir(cfg: &Config) -> PathBuf {
    lock::lock_dir(cfg.hal.lock_dir.as_deref())
}

/// The simulated arm's drives: the SC-610's scaling sized to each joint's torque limit
/// (unchanged for the lab arm's FHA-8C, whose limit is its 44.8 N·m; a joint without a
/// positive finite limit keeps the SC-610's).
fn sim_drives<const N: usize>(chain: &Chain<N>) -> [DriveModel; N] {
    core::array::from_fn(|j| match chain.joints().get(j).map(|joint| joint.limits.effort) {
        Some(e) if e.is_finite() && e > 0.0 => DriveModel::SC610_FHA8C.sized_for(e),
        _ => DriveModel::SC610_FHA8C,
    })
}

/// The JR3 driver's configuration: the filter stage of `sensor.filter`.
fn jr3_config(stage: FilterStage) -> kraken_hal::jr3::Jr3Config {
    kraken_hal::jr3::Jr3Config { filter: stage, ..kraken_hal::jr3::Jr3Config::default() }
}

fn run_n<const N: usize>(
    cfg: &Config,
    opts: &RunOptions,
    name: &str,
    identified: Option<&str>,
    chain: Chain<N>,
    model: Chain<N>,
    surface: Option<Geometry>,
) -> Result<Summary> {
    let mut ctrl_cfg = controller_config(cfg, &model)?;
    // The simulated arm's drives give each joint its own peak torque (the lab arm's are
    // the SC-610 on the FHA-8C as they are); the controller knows them as they are. A real
    // card's amplifiers are what they are: the SC-610's scaling.
    let drives = sim_drives(&chain);
    if cfg.hal.backend == Backend::Sim {
        ctrl_cfg.drives = drives;
    }
    let scales = encoder_scales::<N>(cfg, model.dof())?;
    let stage = cfg.sensor.filter_stage();
    // What the run says it is: the model, and where its parameters came from.
    let label = &match identified {
        Some(note) => format!("{name} with {note}"),
        None => name.to_owned(),
    };
    let mode = cfg.controller.mode.0;
    let push = Vec3::from(cfg.scenario.push_n);
    let scenario = match cfg.scenario.kind {
        ScenarioKind::Hold => Scenario::hold(mode),
        ScenarioKind::Excitation => excitation_scenario(cfg, &soft_limited(cfg, &chain)?)?,
        ScenarioKind::Poses => poses_scenario(cfg, &soft_limited(cfg, &chain)?)?,
        ScenarioKind::Default => Scenario::default_run(mode, push, chain.joints()[0].limits.velocity),
        ScenarioKind::Script => script_scenario(cfg, &soft_limited(cfg, &chain)?)?,
    };
    let drive_models = ctrl_cfg.drives;
    let mut ctrl = Controller::new(model, ctrl_cfg).context("controller configuration")?;
    match surface {
        Some(surface) => {
            ctrl.set_surface(surface, LocatorConfig::DEFAULT).context("the model's collision surface")?
        }
        None if cfg.controller.interaction.0 == InteractionPoint::Contact => bail!(
            "controller.interaction = \"contact\" needs the arm's surface to locate contacts on, and this model has none (see above)"
        ),
        None => {}
    }
    match cfg.hal.backend {
        Backend::Sim => {
            // Before the simulated card exists, its log is created or its services offered.
            let instance = &cfg.telemetry.instance;
            let _lock = lock::take(&lock_dir(cfg), &format!("sim-{instance}"), "telemetry.instance")?;
            let truth = sim_encoder_truth::<N>(cfg, chain.dof())?;
            let (last_link, tool_point): (usize, [f64; 3]) =
                (chain.dof().saturating_sub(1), chain.tool().translation.vector.into());
            let mut sim_cfg = SimConfig::new(chain);
            for (m, d) in sim_cfg.motors.iter_mut().zip(&drives) {
                m.drive = *d;
            }
            sim_cfg.seed = cfg.sim.seed;
            sim_cfg.friction = cfg.sim.friction;
            if !cfg.sim.noise {
                sim_cfg.sensor.noise_std = [0.0; 6];
            }
            sim_cfg.initial_q = start_pose::<N>(name);
            sim_cfg.sensor.sensor_in_base = pose_of(cfg.sim.sensor_xyz, cfg.sim.sensor_rpy);
            sim_cfg.encoders = truth;
            sim_cfg.watchdog_timeout_s = watchdog_s(cfg);
            sim_cfg.world.base = cfg.sim.base_profile();
            sim_cfg.world.current = Vec3::from(cfg.sim.current_m_s);
            for (k, o) in cfg.sim.obstacles.iter().enumerate() {
                sim_cfg.world.obstacles[k] = Some(o.obstacle(k, last_link, tool_point)?);
            }
            let sim = RefCell::new(SimArm::new(sim_cfg));
            let mut imu =
                (cfg.base.kind == BaseKind::Imu).then(|| SimArm::imu(&sim, cfg.sim.imu.model(cfg.sim.seed)));
            let (mut s, e, mut d) = SimArm::handles(&sim);
            // The simulated hardware counts as it really is; kraken-ctl reads the counts
            // with its own calibration, as on the real arm.
            let mut e = e.with_scales(scales);
            s.set_filter(stage).with_context(|| format!("sensor.filter {}", stage.name()))?;
            let what = format!(
                "{label} on the simulated arm, {} at {} Hz, JR3 {}{}",
                mode_label(cfg),
                cfg.run_loop.rate_hz,
                stage.name(),
                surroundings(cfg)
            );
            let gripper = GripperStation::from_config(cfg)?;
            let dt = 1.0 / cfg.run_loop.rate_hz;
            sign_check(cfg, ctrl.chain(), &drive_models, &mut e, &mut d, || sim.borrow_mut().advance(dt))?;
            let devices = Devices { sensor: &mut s, encoders: &mut e, drives: &mut d, imu: imu.as_mut() };
            run_loop(cfg, opts, what, ctrl, scenario, devices, Some(&sim), gripper)
        }
        Backend::Jr3Q8 => {
            if opts.as_fast_as_possible {
                bail!(
                    "--as-fast-as-possible is for the simulator only, not hal.backend = {:?}",
                    cfg.hal.backend.name()
                );
            }
            hardware::<N>(cfg, opts, label, ctrl, scenario, scales, stage, drive_models)
        }
    }
}

/// The start-up encoder sign check (`[hal] sign_check`), before the loop: each joint's
/// small open-loop test move, on top of the model's gravity hold, must be seen by its
/// encoder in the commanded direction, else the drives are stopped and the run refused
/// naming the joint. `wait` returns one period later.
fn sign_check<const N: usize, E: Encoders<N>, D: MotorDrives<N>>(
    cfg: &Config,
    model: &Chain<N>,
    drive_models: &[DriveModel; N],
    encoders: &mut E,
    drives: &mut D,
    wait: impl FnMut(),
) -> Result<()> {
    use kraken_control::sign_check::{SignCheckConfig, check_encoder_signs};
    if !cfg.hal.sign_check() {
        return Ok(());
    }
    let check = SignCheckConfig { period_s: 1.0 / cfg.run_loop.rate_hz, ..SignCheckConfig::DEFAULT };
    let gravity = Vec3::new(0.0, 0.0, -kraken_dynamics::GRAVITY_EARTH);
    let hold = |q: &[f64; N]| {
        let tau = model.gravity_torques(&kraken_dynamics::JointVector::from(*q), &gravity);
        core::array::from_fn(|j| drive_models[j].volts_for_torque(tau[j]))
    };
    let seen = check_encoder_signs(encoders, drives, &check, hold, wait)
        .map_err(|e| anyhow::anyhow!("{e} (hal.sign_check = false skips the check)"))?;
    let joints: Vec<String> = seen
        .iter()
        .enumerate()
        .map(|(j, s)| format!("joint {j} {:+.1} mrad at {:.2} V", s.moved_rad * 1e3, s.volts))
        .collect();
    eprintln!("kraken-ctl: encoder signs checked: {}", joints.join(", "));
    Ok(())
}

/// The model with its joints' position limits moved `safety.soft_limit_margin_rad` inwards:
/// the soft limits, where the running reference is clamped, which a scenario stays within.
fn soft_limited<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Chain<N>> {
    let m = cfg.safety.soft_limit_margin_rad;
    let mut soft = chain.clone();
    for (j, joint) in chain.joints().iter().enumerate() {
        let l = joint.limits;
        soft.set_limits(j, JointLimits { lower: l.lower + m, upper: l.upper - m, ..l })?;
    }
    Ok(soft)
}

/// The excitation run of `scenario.trajectory`, checked against the model before anything
/// is opened or moves: readable, this format, the model's joints by name and count, and the
/// whole trajectory (one period at 1 ms, it repeats) within the joints' speed limits and
/// soft position limits (`chain` has them), its highest harmonic below the loop's Nyquist
/// frequency: a file designed for other limits, or edited by hand, is refused, not run into
/// the safety supervisor.
fn excitation_scenario<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Scenario<N>> {
    let path = cfg.scenario.trajectory.as_deref().context("scenario.trajectory: not given")?;
    let file =
        ExcitationFile::load(path).with_context(|| format!("scenario.trajectory {}", path.display()))?;
    let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
    if file.joint_names != names {
        bail!(
            "scenario.trajectory {}: designed for joints {:?} (model {}), the arm has {names:?}",
            path.display(),
            file.joint_names,
            file.model
        );
    }
    file.check_sampling(cfg.run_loop.rate_hz)
        .with_context(|| format!("scenario.trajectory {} at loop.rate_hz", path.display()))?;
    let fourier = file.fourier::<N>().with_context(|| format!("scenario.trajectory {}", path.display()))?;
    kraken_formats::limits::check_fourier(&fourier, file.duration_s, chain).with_context(|| {
        format!(
            "scenario.trajectory {} (the limits are the soft limits, safety.soft_limit_margin_rad inside the model's)",
            path.display()
        )
    })?;
    let limits: Vec<_> = chain.joints().iter().map(|j| j.limits).collect();
    let lower = core::array::from_fn(|j| limits[j].lower);
    let upper = core::array::from_fn(|j| limits[j].upper);
    Ok(Scenario::excitation(fourier, file.duration_s, lower, upper))
}

/// The static-poses run of `scenario.poses`, checked against the model before anything
/// is opened or moves: one angle per joint, every pose within the joints' soft limits
/// (`chain` has them).
fn poses_scenario<const N: usize>(cfg: &Config, chain: &Chain<N>) -> Result<Scenario<N>> {
    let poses = cfg.scenario.poses.as_deref().context("scenario.poses: not given")?;
    let limits: Vec<_> = chain.joints().iter().map(|j| j.limits).collect();
    let mut out = Vec::with_capacity(poses.len());
    for (i, pose) in poses.iter().enumerate() {
        let q = PerJoint::Each(pose.clone()).resolve(chain.dof(), &format!("scenario.poses[{i}]"))?;
        for (j, l) in limits.iter().enumerate() {
            if !(q[j] >= l.lower && q[j] <= l.upper) {
                bail!(
                    "scenario.poses[{i}]: q{} = {} rad is outside the joint's soft limits [{}, {}] (safety.soft_limit_margin_rad inside the model's)",
                    j + 1,
                    q[j],
                    l.lower,
                    l.upper
                );
            }
        }
        out.push(core::array::from_fn(|j| q[j]));
    }
    let lower = core::array::from_fn(|j| limits[j].lower);
    let upper = core::array::from_fn(|j| limits[j].upper);
    Ok(Scenario::poses(out, cfg.scenario.hold_s, lower, upper))
}

/// The `kind = "script"` timeline for the arm `soft` (its joints' soft limits): each step
/// checked against the arm (a move's joint count and its soft limits, a pushed link), then
/// turned into the action it names.
fn script_scenario<const N: usize>(cfg: &Config, soft: &Chain<N>) -> Result<Scenario<N>> {
    use crate::config::SetParameter;
    let mut steps = Vec::with_capacity(cfg.scenario.steps.len());
    for (i, step) in cfg.scenario.steps.iter().enumerate() {
        let key = |name: &str| format!("scenario.steps[{}].{name}", i + 1);
        let action = if let Some(mode) = &step.start {
            let trajectory = step.trajectory.map(|t| match t {
                crate::config::StepTrajectory::Bell => {
                    Trajectory::Bell(crate::scenario::thesis_bell::<N>(soft.joints()[0].limits.velocity))
                }
            });
            Action::Command(Command::Start { mode: mode.0, trajectory })
        } else if step.stop {
            Action::Command(Command::Stop)
        } else if step.tare {
            Action::Command(Command::Tare)
        } else if step.end {
            Action::End
        } else if let Some(q) = &step.move_to {
            if q.len() != soft.dof() {
                bail!("{}: {} angles for an arm of {} joints", key("move_to"), q.len(), soft.dof());
            }
            for (j, joint) in soft.joints().iter().enumerate() {
                let l = joint.limits;
                if !(l.lower..=l.upper).contains(&q[j]) {
                    bail!(
                        "{}: joint {} at {} rad, outside its soft limits {:.3}..={:.3} rad",
                        key("move_to"),
                        j + 1,
                        q[j],
                        l.lower,
                        l.upper
                    );
                }
            }
            match step.duration_s {
                Some(duration_s) => {
                    Action::Command(Command::MoveTo { q: core::array::from_fn(|j| q[j]), duration_s })
                }
                None => Action::Operator(OperatorCommand::set_point(q)),
            }
        } else if let Some(force) = step.push_n {
            let on = match step.link {
                Some(link) if link >= soft.dof() => {
                    bail!("{}: link {link} of an arm whose links are 0..={}", key("link"), soft.dof() - 1)
                }
                Some(link) => Some((link, Vec3::from(step.point_m.unwrap_or([0.0; 3])))),
                None => None,
            };
            Action::Push { force: Vec3::from(force), hold_s: step.hold_s.unwrap_or(0.0), on }
        } else if let Some(param) = step.set {
            let value = step.value.unwrap_or(f64::NAN);
            let cmd = match param {
                SetParameter::Stiffness => OperatorCommand::set_stiffness(value),
                SetParameter::Mass => OperatorCommand::set_mass(value),
                SetParameter::DampingRatio => OperatorCommand::set_damping_ratio(value),
            };
            let axes = match &step.axis {
                Some(a) => {
                    a.parse::<AxisSelection>().map_err(|_| anyhow::anyhow!("{}: {a:?}", key("axis")))?
                }
                None => AxisSelection::Translation,
            };
            Action::Operator(cmd.on_axes(axes))
        } else if let Some(point) = &step.interaction {
            Action::Operator(OperatorCommand::set_interaction(point.0))
        } else if let Some(g) = step.gripper {
            use crate::config::GripperAction;
            let v = step.value.unwrap_or(0.0);
            Action::Operator(match g {
                GripperAction::Open => OperatorCommand::gripper(GRIPPER_OPEN, v),
                GripperAction::Grip => OperatorCommand::gripper(GRIPPER_GRIP, v),
                GripperAction::Release => OperatorCommand::gripper(GRIPPER_RELEASE, 0.0),
            })
        } else {
            unreachable!("the configuration's check gives every step one action")
        };
        steps.push((step.at_s, action));
    }
    Ok(Scenario::script(steps))
}

/// The mode a run uses, for the summary: an excitation runs in position mode whatever
/// `controller.mode` says.
fn mode_label(cfg: &Config) -> String {
    match (cfg.scenario.kind, &cfg.scenario.trajectory) {
        (ScenarioKind::Excitation, Some(path)) => format!("position (excitation {})", path.display()),
        (ScenarioKind::Poses, _) => format!("position (static poses, {} s each)", cfg.scenario.hold_s),
        (ScenarioKind::Script, _) => format!("a script of {} steps", cfg.scenario.steps.len()),
        _ => cfg.controller.mode.name(),
    }
}

/// Where the simulated arm starts: the lab arm with link 2 horizontal (the thesis'
/// experiments), other arms bent away from their straight-up singularity.
fn start_pose<const N: usize>(name: &str) -> [f64; N] {
    core::array::from_fn(|i| match (name, i) {
        ("lab_2dof", 1) => core::f64::consts::FRAC_PI_2,
        ("lab_2dof", _) => 0.0,
        (_, i) if i % 2 == 1 => 0.6,
        _ => 0.0,
    })
}

#[allow(clippy::too_many_arguments)]
fn hardware<const N: usize>(
    cfg: &Config,
    opts: &RunOptions,
    name: &str,
    ctrl: Controller<N>,
    scenario: Scenario<N>,
    scales: [EncoderScale; N],
    stage: FilterStage,
    drive_models: [DriveModel; N],
) -> Result<Summary> {
    use kraken_hal::clock::StdClock;
    use kraken_hal::jr3::idm::Firmware;
    use kraken_hal::jr3::{Jr3, Jr3Progress};
    use kraken_hal::pci::{self, PciBar};
    use kraken_hal::q8::{Q8, Q8Channel, Q8Config, Q8Drives, Q8Encoders};
    let h = &cfg.hal;
    let jr3_addr = match &h.jr3_pci {
        Some(addr) => addr.clone(),
        None => pci::find_first(&pci::JR3_IDS).context("hal.jr3_pci: looking for a JR3 card")?,
    };
    let q8_addr = h.q8_pci.as_deref().unwrap_or_default();
    // Both cards are ours before either is touched, and both are what they should be.
    let dir = lock_dir(cfg);
    let _locks = [
        lock::take(&dir, &format!("pci-{jr3_addr}"), "hal.jr3_pci")?,
        lock::take(&dir, &format!("pci-{q8_addr}"), "hal.q8_pci")?,
    ];
    pci::check_ids(q8_addr, &pci::Q8_IDS).with_context(|| format!("hal.q8_pci {q8_addr}"))?;
    let mut jr3 = Jr3::<PciBar, StdClock>::open(&jr3_addr, h.jr3_channel, jr3_config(stage))
        .with_context(|| format!("hal.jr3_pci {jr3_addr}"))?;
    jr3.set_filter(stage).with_context(|| format!("sensor.filter {}", stage.name()))?;
    match &h.jr3_firmware {
        Some(path) => {
            let bytes =
                std::fs::read(path).with_context(|| format!("hal.jr3_firmware {}", path.display()))?;
            let fw =
                Firmware::parse(&bytes).with_context(|| format!("hal.jr3_firmware {}", path.display()))?;
            jr3.download_firmware(&fw).context("JR3 firmware download")?;
            // comedi's start-up: the sensor, the DSP's own offsets (about 10 s), then the
            // identity transform, full scales, offset set 0 and zeroed offsets.
            let info = jr3
                .start_with(|p| match p {
                    Jr3Progress::WaitingForSensor => {
                        eprintln!("kraken-ctl: JR3: waiting for the sensor head")
                    }
                    Jr3Progress::SettlingOffsets { serial, remaining_us } => eprintln!(
                        "kraken-ctl: JR3: sensor {serial} found, its offsets settle for {:.0} s more",
                        remaining_us as f64 * 1e-6
                    ),
                    Jr3Progress::Configuring => eprintln!("kraken-ctl: JR3: configuring"),
                })
                .context("JR3 start")?;
            eprintln!("kraken-ctl: JR3: sensor {} (model {}) ready", info.serial, info.model);
        }
        None => {
            jr3.attach().context("JR3 (already running, no hal.jr3_firmware given)")?;
        }
    }
    let bar = PciBar::open(q8_addr).with_context(|| format!("hal.q8_pci {q8_addr}"))?;
    let q8_cfg = Q8Config { watchdog_timeout_ns: (watchdog_s(cfg) * 1e9) as u64, ..Q8Config::DEFAULT };
    let card = RefCell::new(Q8::new(bar, q8_cfg).with_context(|| format!("Q8 at {q8_addr}"))?);
    let channels: [Q8Channel; N] = core::array::from_fn(Q8Channel::same);
    let mut enc = Q8Encoders::new(&card, channels).context("Q8 encoders")?.with_scales(scales);
    let mut drives = Q8Drives::new(&card, channels).context("Q8 drives")?;
    let what = format!(
        "{name} on JR3 + Q8 hardware, {} at {} Hz, JR3 {}",
        mode_label(cfg),
        cfg.run_loop.rate_hz,
        stage.name()
    );
    let dt = 1.0 / cfg.run_loop.rate_hz;
    sign_check(cfg, ctrl.chain(), &drive_models, &mut enc, &mut drives, || {
        std::thread::sleep(Duration::from_secs_f64(dt))
    })?;
    let devices =
        Devices { sensor: &mut jr3, encoders: &mut enc, drives: &mut drives, imu: None::<&mut NoImu> };
    run_loop::<N, _, _, _, _>(cfg, opts, what, ctrl, scenario, devices, None, None)
}

/// Where the arm is, for the run's description: nothing for a lab arm in air on a fixed
/// base.
fn surroundings(cfg: &Config) -> String {
    let mut out = String::new();
    if let Some(w) = cfg.water.water() {
        let model = if cfg.water.in_model { "in the model" } else { "not in the model" };
        out += &format!(", in {} water ({} kg/m³, {model})", cfg.water.medium.name(), w.density);
    }
    if let Some(b) = cfg.sim.base_profile() {
        out += &format!(
            ", on an ROV heaving ±{} m at {} Hz and rolling ±{}° at {} Hz",
            b.heave_m, b.heave_hz, cfg.sim.roll_deg, b.roll_hz
        );
    }
    if cfg.base.kind == BaseKind::Imu {
        out += &format!(", base motion from its IMU ({})", cfg.sim.imu.name());
    }
    out
}

/// The devices one cycle reads and drives: the base sensor, the encoders, the drives, and
/// the base's IMU when the base moves.
struct Devices<'a, S, E, D, I> {
    sensor: &'a mut S,
    encoders: &'a mut E,
    drives: &'a mut D,
    imu: Option<&'a mut I>,
}

/// The IMU of a build that has none for its backend ([`BaseKind::Imu`] is refused there).
struct NoImu;

impl kraken_hal::ErrorType for NoImu {
    type Error = kraken_hal::ErrorKind;
}

impl BaseMotionSensor for NoImu {
    fn read_motion(&mut self) -> Result<kraken_hal::ImuSample, kraken_hal::ErrorKind> {
        Err(kraken_hal::ErrorKind::NotReady)
    }
}

/// The loop itself. Nothing in the per-cycle path allocates or waits: telemetry and
/// commands go through lock-free rings to the relay thread (which owns the iceoryx2
/// endpoints), the log sample through a lock-free ring to the writer thread.
#[allow(clippy::too_many_arguments)]
fn run_loop<const N: usize, S, E, D, I>(
    cfg: &Config,
    opts: &RunOptions,
    what: String,
    mut ctrl: Controller<N>,
    mut scenario: Scenario<N>,
    devices: Devices<'_, S, E, D, I>,
    sim: Option<&RefCell<SimArm<N>>>,
    mut gripper: Option<GripperStation>,
) -> Result<Summary>
where
    S: ForceTorqueSensor,
    E: Encoders<N>,
    D: MotorDrives<N>,
    I: BaseMotionSensor,
{
    let Devices { sensor, encoders, drives, mut imu } = devices;
    let dt = 1.0 / cfg.run_loop.rate_hz;
    let realtime = cfg.run_loop.realtime && !opts.as_fast_as_possible;
    // Before the log writer and relay threads start: they inherit the CPUs left to them.
    let helpers = cfg.run_loop.cpu.filter(|_| realtime).map(rt::keep_helpers_off);
    let mut outlets = Outlets::open(cfg, opts, &what, ctrl.chain())?;
    let duration = opts.duration_s.or(scenario.length_s().map(|l| l + 1.0)).unwrap_or(f64::INFINITY);
    // Held until the loop ends: the CPUs stay out of deep idle states.
    let (rt_status, _dma_latency) = realtime_setup(cfg, realtime, helpers);
    let mut state = LoopState::<N>::new(Summary { what, rt: rt_status, ..Summary::default() });

    let mut timer = Periodic::new(Duration::from_secs_f64(dt));
    if let Some(spin) = cfg.run_loop.spin() {
        timer = timer.with_spin(spin);
    }
    let t_start = rt::now_ns();
    while !state.ended && !opts.stop.load(Ordering::Relaxed) && state.summary.time_s < duration {
        let wake = next_wake(&mut timer, opts.as_fast_as_possible);
        if state.summary.cycles > 0 && !opts.as_fast_as_possible {
            state.summary.jitter.record(wake.late_ns);
        }
        let late_us = lateness_us(&wake, sim);

        // Scenario and operator commands, before the cycle uses them.
        state.ended |= run_due_actions(
            &mut scenario,
            &mut ctrl,
            &mut gripper,
            sim,
            state.phase,
            state.summary.time_s,
            &state.hold_q,
        );
        state.summary.commands +=
            outlets.link.poll_commands(|cmd| answer_all(&mut ctrl, &mut gripper, cmd)) as u64;

        let sample = match imu.as_deref_mut() {
            Some(imu) => ctrl.step_on_moving_base(sensor, encoders, drives, imu, late_us),
            None => ctrl.step(sensor, encoders, drives, late_us),
        };
        let held = gripper.as_mut().map(|g| g.step(dt));
        let compute_ns = rt::now_ns().saturating_sub(wake.now_ns);
        state.summary.compute.record(compute_ns);
        if let Some(s) = sim {
            s.borrow_mut().advance(dt);
        }

        state.record(&sample);
        let timing = cycle_timing(&wake, compute_ns, timer.overruns());
        let time_ns = log_time_ns(opts, &sample, t_start);
        let mut t = TelemetrySample::from_cycle(&sample, state.summary.cycles - 1, time_ns, timing);
        // Logging is not safety: a failed writer is a warning the operator sees live, and
        // the arm goes on being controlled.
        if outlets.log.writer_failed() {
            t.warnings |= kraken_telemetry::WARN_LOG_FAILED;
        }
        if let Some((state, width, force)) = held {
            (t.gripper_state, t.gripper_width, t.gripper_force) = (state, width, force);
        }
        if let Some(s) = sim {
            // What the estimate should find: the simulated world's forces on the arm.
            t.applied_force = s.borrow().external_force().into();
        }
        outlets.link.publish(&t);
        outlets.log.push(&t);
    }
    drives.safe_stop();
    let mut summary = state.finish(&ctrl, timer.overruns());
    if let Some(spin) = cfg.run_loop.spin().filter(|_| !opts.as_fast_as_possible) {
        let elapsed = rt::now_ns().saturating_sub(t_start).max(1);
        summary.spin = Some((spin, timer.spun_ns() as f64 / elapsed as f64));
    }
    outlets.finish(&mut summary);
    Ok(summary)
}

/// Where the loop's samples go: the MCAP log (its writer thread and the ring to it) and the
/// relay thread (telemetry out, operator commands in).
struct Outlets {
    log_path: PathBuf,
    writer: LogWriter,
    log: LogProducer,
    relay: Relay,
    link: LoopLink,
}

impl Outlets {
    /// Create the log (`--log`, else `log.path`) for the arm `chain` and start the relay.
    ///
    /// # Errors
    /// The log cannot be created or the iceoryx2 services cannot be opened, naming which.
    fn open<const N: usize>(cfg: &Config, opts: &RunOptions, what: &str, chain: &Chain<N>) -> Result<Self> {
        let names: Vec<String> = chain.joints().iter().map(|j| j.name.to_string()).collect();
        let log_path = opts.log_path.clone().unwrap_or_else(|| cfg.log.path_at(jiff::Timestamp::now()));
        let meta = LogMeta {
            joint_names: names,
            base_frame: chain.base_frame().into(),
            sensor_frame: kraken_dynamics::frames::SENSOR.into(),
            model: what.to_owned(),
            robot: robot_description(cfg, chain)?.map(std::sync::Arc::new),
        };
        // Half a minute of samples in the ring: the writer thread has ample slack.
        let (writer, log) = LogWriter::create(&log_path, meta, 16_384)
            .with_context(|| format!("log.path {}", log_path.display()))?;
        let instance = cfg.telemetry.instance.as_str();
        // iceoryx2 allocates per sample and per command: its endpoints live on a relay thread,
        // the loop only touches lock-free rings.
        // Who changed what, on the relay thread (the loop never prints); of an operator
        // station's heartbeats only the first.
        let mut beating = std::collections::HashSet::new();
        let (relay, link) = Relay::spawn(instance, move |req, reply| {
            let heartbeat = req.command.kind() == Some(CommandKind::Heartbeat);
            if reply.is_accepted() && (!heartbeat || beating.insert(req.client().to_owned())) {
                eprintln!("kraken-ctl: {} from {}: accepted", describe(&req.command), req.client());
            }
        })
        .context("telemetry and operator command services")?;
        Ok(Self { log_path, writer, log, relay, link })
    }

    /// Stop the relay, finish the log, and note what each did in `summary` (a log that
    /// failed too: the summary is printed all the same, `Summary::log_error` says why).
    fn finish(self, summary: &mut Summary) {
        let relayed = self.relay.finish();
        summary.telemetry = (relayed.published, relayed.lost + self.link.dropped());
        summary.dead_nodes_cleaned = relayed.dead_nodes_cleaned;
        let dropped = self.log.dropped();
        let log_path = self.log_path;
        let written = self.writer.stats();
        match self.writer.finish() {
            Ok(stats) => {
                summary.log = format!(
                    "{} ({} samples, {} messages, {} dropped, {:.1} kB)",
                    log_path.display(),
                    stats.samples,
                    stats.messages,
                    dropped.max(stats.dropped),
                    stats.bytes as f64 / 1000.0
                );
            }
            Err(e) => {
                let e = anyhow::Error::from(e);
                summary.log = format!(
                    "{} FAILED: {e:#}; it holds the {} samples of its closed chunks, {dropped} were not logged",
                    log_path.display(),
                    written.samples,
                );
                summary.log_error = Some(format!("the log {} is incomplete: {e:#}", log_path.display()));
            }
        }
    }
}

/// What draws the arm in the log (`log.tf_rate_hz` > 0): a URDF model's own file, passed
/// through with its visuals, or the built-in model's export with its surface as visuals.
///
/// # Errors
/// The URDF cannot be read again.
pub(crate) fn robot_description<const N: usize>(
    cfg: &Config,
    chain: &Chain<N>,
) -> Result<Option<RobotDescription>> {
    if cfg.log.tf_rate_hz == 0.0 {
        return Ok(None);
    }
    let sensor = kraken_dynamics::frames::SENSOR;
    let description = match &cfg.model.urdf {
        Some(path) => {
            let opts = UrdfOptions { tip_link: cfg.model.tip_link.as_deref() };
            RobotDescription::from_urdf_file(path, opts, sensor)
        }
        None => {
            let name = cfg.model.name.as_deref().unwrap_or_default();
            let geometry = models::builtin_geometry(name).ok();
            RobotDescription::from_chain(&chain.resized()?, geometry.as_ref(), name, sensor)
        }
    };
    let description = description.and_then(|d| d.with_tf_rate(cfg.log.tf_rate_hz));
    Ok(Some(description.context("the robot description for the log")?))
}

/// A command as the operator typed it: `set stiffness 10`, `set point [0.1, 1.5]`, `start 2`.
fn describe(cmd: &OperatorCommand) -> String {
    let Some(kind) = cmd.kind() else { return format!("unknown command kind {}", cmd.kind) };
    match (kind, cmd.values()) {
        (CommandKind::Start | CommandKind::SetMode, _) => {
            let mode =
                Mode::from_code(cmd.mode).map_or_else(|| cmd.mode.to_string(), |m| m.name().to_owned());
            format!("{kind} {mode}")
        }
        (CommandKind::SetPoint, q) => format!("{kind} {q:?}"),
        (CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio, [v]) => {
            match cmd.axes() {
                Some(AxisSelection::Translation) | None => format!("{kind} {v}"),
                Some(axes) => format!("{kind} {v} --axis {}", axes.name()),
            }
        }
        (CommandKind::Gripper, [v]) => match cmd.mode {
            GRIPPER_OPEN => format!("gripper open {v} m"),
            GRIPPER_GRIP => format!("gripper grip {v} N"),
            _ => "gripper release".to_owned(),
        },
        (CommandKind::SetPayload, [m, x, y, z, r]) => {
            format!("set payload {m} kg at [{x}, {y}, {z}] m, radius {r} m")
        }
        (_, [v]) => format!("{kind} {v}"),
        _ => kind.name().to_owned(),
    }
}

/// SCHED_FIFO, locked memory, pinning and the idle-state request when `loop.realtime` asks
/// for them and the run waits for the clock (`realtime`), with what `helpers` (keeping the
/// log writer and relay off the loop's CPU) achieved; a refusal is a warning, and the run
/// goes on.
fn realtime_setup(
    cfg: &Config,
    realtime: bool,
    helpers: Option<Result<Vec<usize>, String>>,
) -> (RtStatus, Option<rt::DmaLatency>) {
    if !realtime {
        return (RtStatus { preempt_rt: rt::kernel_is_preempt_rt(), ..RtStatus::default() }, None);
    }
    let (mut status, guard) =
        rt::setup_realtime(cfg.run_loop.priority, cfg.run_loop.cpu, cfg.run_loop.cpu_dma_latency);
    match helpers {
        Some(Ok(cpus)) => status.helpers_on = Some(cpus),
        Some(Err(why)) => status.warnings.push(why),
        None => {}
    }
    for w in &status.warnings {
        eprintln!("kraken-ctl: warning: {w}");
    }
    (status, guard)
}

/// What the loop carries from one cycle to the next, and the summary it builds.
struct LoopState<const N: usize> {
    summary: Summary,
    /// Sum of squares of |q - q_cmd| over running cycles, and how many terms.
    tracking_sq: f64,
    tracking_n: u64,
    /// The last cycle's phase and joint angles, for the scenario.
    phase: Phase,
    hold_q: [f64; N],
    /// The scenario has ended.
    ended: bool,
}

impl<const N: usize> LoopState<N> {
    fn new(summary: Summary) -> Self {
        Self { summary, tracking_sq: 0.0, tracking_n: 0, phase: Phase::Init, hold_q: [0.0; N], ended: false }
    }

    /// Account for one cycle: its phase and angles, time, tracking error and tool force.
    fn record(&mut self, sample: &CycleSample<N>) {
        self.phase = sample.phase;
        self.hold_q = sample.q;
        let summary = &mut self.summary;
        summary.cycles += 1;
        summary.time_s = sample.time_s;
        if matches!(sample.phase, Phase::Running(_)) {
            for j in 0..N {
                let e = sample.q[j] - sample.q_cmd[j];
                self.tracking_sq += e * e;
                summary.tracking_max_rad = summary.tracking_max_rad.max(e.abs());
            }
            self.tracking_n += N as u64;
        }
        let f = Vec3::from(sample.tool_force).norm();
        if f > summary.peak_force_n.0 {
            summary.peak_force_n = (f, sample.time_s);
        }
    }

    /// The summary at the end: overruns, RMS tracking error, the faults latched.
    fn finish(self, ctrl: &Controller<N>, overruns: u32) -> Summary {
        let mut summary = self.summary;
        summary.overruns = overruns;
        summary.tracking_rms_rad =
            if self.tracking_n > 0 { (self.tracking_sq / self.tracking_n as f64).sqrt() } else { 0.0 };
        let sup = ctrl.supervisor();
        summary.faults = sup.latched().iter().map(Fault::name).collect();
        summary.first_fault = sup.first().map(|r| {
            // A collision names the link hit, when the contact was located.
            let place = match (r.fault, r.index) {
                (Fault::Collision, Some(link)) => format!(" on link {}", u32::from(link) + 1),
                _ => String::new(),
            };
            format!("{}{place} at {:.3} s", r.fault, r.time_s)
        });
        summary
    }
}

/// Wait for the next period; as fast as possible there is no deadline: simulated time is
/// the only clock, and the wake-up is now.
fn next_wake(timer: &mut Periodic, as_fast_as_possible: bool) -> rt::Wake {
    if as_fast_as_possible {
        let now = rt::now_ns();
        rt::Wake { now_ns: now, late_ns: 0, period_ns: 0, skipped: 0, spun_ns: 0 }
    } else {
        timer.wait()
    }
}

/// The cycle's lateness for the controller (µs): the wake-up's, plus what the simulator's
/// fault script injects.
fn lateness_us<const N: usize>(wake: &rt::Wake, sim: Option<&RefCell<SimArm<N>>>) -> u32 {
    let injected = sim.and_then(|s| s.borrow().injected_lateness_us()).unwrap_or(0);
    (wake.late_ns / 1000).min(u64::from(u32::MAX / 2)) as u32 + injected
}

/// Carry out the scenario's actions due in `phase` at `time_s`; whether one ended the run.
#[allow(clippy::too_many_arguments)] // the loop's parts the actions reach
fn run_due_actions<const N: usize>(
    scenario: &mut Scenario<N>,
    ctrl: &mut Controller<N>,
    gripper: &mut Option<GripperStation>,
    sim: Option<&RefCell<SimArm<N>>>,
    phase: Phase,
    time_s: f64,
    hold_q: &[f64; N],
) -> bool {
    let mut ended = false;
    while let Some(action) = scenario.next_due(phase, time_s, hold_q) {
        match action {
            Action::Command(c) => {
                if let Err(e) = ctrl.command(c) {
                    eprintln!("kraken-ctl: scenario command {c:?} refused: {e}");
                }
            }
            Action::Operator(cmd) => {
                let reply = answer_all(ctrl, gripper, &cmd);
                if !reply.is_accepted() {
                    let what = cmd.kind().map_or("command", CommandKind::name);
                    eprintln!("kraken-ctl: scenario {what} at {time_s:.3} s refused: {}", reply.reason());
                }
            }
            Action::Push { force, hold_s, on } => {
                if let Some(s) = sim {
                    push(s, force, hold_s, on);
                }
            }
            Action::End => ended = true,
        }
    }
    ended
}

/// Push the simulated arm with `force` (base frame, N) from now on, for `hold_s` at full
/// strength: on `on`'s link at its point (link frame), or at the tool. A push replaces the
/// one before it.
fn push<const N: usize>(sim: &RefCell<SimArm<N>>, force: Vec3, hold_s: f64, on: Option<(usize, Vec3)>) {
    let mut arm = sim.borrow_mut();
    let t = arm.time_s();
    let (link, point_link) = on.unwrap_or_else(|| {
        let chain = &arm.config().chain;
        (chain.dof() - 1, chain.tool().translation.vector)
    });
    arm.world_mut().forces[0] = Some(ScriptedForce {
        link,
        point_link,
        force_base: force,
        start_s: t,
        hold_s,
        ramp_s: kraken_hal::sim::world::PUSH_RAMP_S,
    });
}

/// The cycle's timing for telemetry, each figure saturated to 32 bits.
fn cycle_timing(wake: &rt::Wake, compute_ns: u64, overruns: u32) -> CycleTiming {
    CycleTiming {
        wake_late_ns: wake.late_ns.min(u64::from(u32::MAX)) as u32,
        compute_ns: compute_ns.min(u64::from(u32::MAX)) as u32,
        period_ns: wake.period_ns.min(u64::from(u32::MAX)) as u32,
        overruns,
        spin_ns: wake.spun_ns.min(u64::from(u32::MAX)) as u32,
    }
}

/// The sample's time stamp (ns since the start). As fast as possible the simulated time is
/// the arm's clock: stamping the log with the wall clock would compress its motion (and an
/// identification from it) in time.
fn log_time_ns<const N: usize>(opts: &RunOptions, sample: &CycleSample<N>, t_start_ns: u64) -> u64 {
    if opts.as_fast_as_possible { (sample.time_s * 1e9).round() as u64 } else { rt::now_ns() - t_start_ns }
}

/// The gripper kraken-ctl steps beside the arm (`[gripper] kind = "sim"`): its law and the
/// simulated gripper, advanced one period per cycle.
struct GripperStation {
    law: GripperLaw,
    device: SimGripper,
}

impl GripperStation {
    /// The configured gripper, if any, open to `gripper.open_m` and holding that opening,
    /// with `gripper.object_width_m`'s object between its fingers.
    fn from_config(cfg: &Config) -> Result<Option<Self>> {
        let g = &cfg.gripper;
        if g.kind == GripperKind::None {
            return Ok(None);
        }
        let mut device = SimGripper::new(SimGripperConfig::ROV, g.open_m);
        device.place(
            g.object_width_m.map(|w| GripObject { width_m: w, stiffness_n_m: g.object_stiffness_n_m }),
        );
        let mut law = GripperLaw::new(GripperConfig::ROV).map_err(|e| anyhow::anyhow!("gripper: {e}"))?;
        law.command(GripperGoal::Width(g.open_m)).map_err(|e| anyhow::anyhow!("gripper.open_m: {e}"))?;
        Ok(Some(Self { law, device }))
    }

    /// An operator's gripper command, checked by the law.
    fn answer(&mut self, cmd: &OperatorCommand) -> CommandReply {
        let v = cmd.values[0];
        let goal = match cmd.mode {
            GRIPPER_OPEN => GripperGoal::Width(v),
            GRIPPER_GRIP => GripperGoal::Grip(v),
            GRIPPER_RELEASE => GripperGoal::Release,
            other => return CommandReply::refused_fmt(format_args!("unknown gripper action {other}")),
        };
        match self.law.command(goal) {
            Ok(()) => CommandReply::accepted(),
            Err(e) => CommandReply::refused_fmt(format_args!("{e}")),
        }
    }

    /// One period: the law's step, then the simulated gripper's. Its state for telemetry
    /// (`gripper_state`, opening m, grip force N).
    fn step(&mut self, dt: f64) -> (u8, f64, f64) {
        let status = self.law.step(&mut self.device, dt);
        self.device.advance(dt);
        match status {
            Err(_) => (5, f64::NAN, 0.0),
            Ok(s) => {
                let state = match self.law.goal() {
                    GripperGoal::Release => 1,
                    GripperGoal::Width(_) => 2,
                    GripperGoal::Grip(_) if s.holding => 4,
                    GripperGoal::Grip(_) => 3,
                };
                (state, s.width_m, s.grip_force_n)
            }
        }
    }
}

/// [`answer`], and the gripper's commands to the gripper when there is one.
fn answer_all<const N: usize>(
    ctrl: &mut Controller<N>,
    gripper: &mut Option<GripperStation>,
    cmd: &OperatorCommand,
) -> CommandReply {
    match (cmd.kind(), gripper) {
        (Some(CommandKind::Gripper), Some(g)) => g.answer(cmd),
        _ => answer(ctrl, cmd),
    }
}

/// The verdict on an operator command: validated by the controller itself (ranges, finite
/// numbers, allowed in the phase), answered with the reason when refused.
///
/// A parameter change composes on the targets last asked for, not on the values in force
/// (those may still be ramping towards the previous change). While impedance runs,
/// `set stiffness` sets the impedance stiffness, its damping following as `sqrt(K)` (the
/// damping ratio the configured gains have stays); the admittance's mass and damping ratio
/// mean nothing there and are refused with the reason.
fn answer<const N: usize>(ctrl: &mut Controller<N>, cmd: &OperatorCommand) -> CommandReply {
    let v = cmd.values;
    let result = match cmd.kind() {
        Some(CommandKind::Start) => match Mode::from_code(cmd.mode) {
            Some(mode) => ctrl.command(Command::Start { mode, trajectory: None }),
            None => return CommandReply::refused_fmt(format_args!("unknown mode {}", cmd.mode)),
        },
        Some(CommandKind::SetMode) => {
            let Some(mode) = Mode::from_code(cmd.mode) else {
                return CommandReply::refused_fmt(format_args!("unknown mode {}", cmd.mode));
            };
            if matches!(ctrl.phase(), Phase::Running(_)) {
                let _ = ctrl.command(Command::Stop);
            }
            ctrl.command(Command::Start { mode, trajectory: None })
        }
        Some(CommandKind::Stop) => ctrl.command(Command::Stop),
        Some(CommandKind::Tare) => ctrl.command(Command::Tare),
        Some(CommandKind::ClearFaults) => ctrl.command(Command::ClearFaults),
        Some(CommandKind::Heartbeat) => ctrl.command(Command::Heartbeat),
        Some(CommandKind::SetInteraction) => match InteractionPoint::from_code(cmd.mode) {
            Some(point) => ctrl.command(Command::SetInteraction(point)),
            None => {
                return CommandReply::refused_fmt(format_args!("unknown interaction point {}", cmd.mode));
            }
        },
        Some(kind @ (CommandKind::SetStiffness | CommandKind::SetMass | CommandKind::SetDampingRatio)) => {
            match set_parameter(ctrl, kind, cmd.mode, v[0]) {
                Ok(result) => result,
                Err(reply) => return reply,
            }
        }
        Some(CommandKind::Gripper) => {
            return CommandReply::refused_fmt(format_args!(
                "this arm has no gripper ([gripper] kind = \"sim\" on the simulated arm)"
            ));
        }
        Some(CommandKind::SetPayload) => ctrl.command(Command::SetPayload(Payload {
            mass_kg: v[0],
            com_tool_m: [v[1], v[2], v[3]],
            radius_m: v[4],
        })),
        Some(CommandKind::SetPoint) => {
            // The mode field carries how many joint values were sent.
            if cmd.mode as usize != N {
                return CommandReply::refused_fmt(format_args!(
                    "set-point has {} values for a {N}-joint arm",
                    cmd.mode
                ));
            }
            let q: [f64; N] = core::array::from_fn(|i| v[i]);
            // As fast as the joints' limits allow, and no faster than a second.
            let duration_s = ctrl.move_duration(&q).1.max(1.0);
            ctrl.command(Command::MoveTo { q, duration_s })
        }
        None => return CommandReply::refused_fmt(format_args!("unknown command kind {}", cmd.kind)),
    };
    match result {
        Ok(()) => CommandReply::accepted(),
        Err(e) => CommandReply::refused_fmt(format_args!("{e}")),
    }
}

/// `set stiffness | mass | damping` on the axes `axes` (an [`AxisSelection`] code): the
/// admittance's, or while impedance runs the impedance's stiffness (its damping following as
/// `sqrt(K)`); each composed on the target last asked for on that axis. An impedance mass
/// or damping ratio is refused here, a rotational axis on an arm that controls its tool's
/// position only by the controller.
fn set_parameter<const N: usize>(
    ctrl: &mut Controller<N>,
    kind: CommandKind,
    axes: u32,
    value: f64,
) -> Result<Result<(), kraken_control::CommandError>, CommandReply> {
    let Some(axes) = AxisSelection::from_code(axes) else {
        return Err(CommandReply::refused_fmt(format_args!("unknown axes {axes}")));
    };
    if ctrl.phase() == Phase::Running(Mode::Impedance) {
        if kind != CommandKind::SetStiffness {
            // (At most REASON_CAPACITY bytes.)
            return Err(CommandReply::refused_fmt(format_args!(
                "impedance has no virtual mass or damping ratio: its damping follows the stiffness"
            )));
        }
        let now = ctrl.impedance_target();
        let (k0, d0) = match axes {
            // The null space's spring is the null-space admittance's own (its damping
            // follows at its damping ratio).
            AxisSelection::Null => {
                let params = AxisParams { stiffness: value, ..ctrl.null_space_target() };
                return Ok(ctrl.command(Command::SetNullSpace(params)));
            }
            AxisSelection::Translation => (now.stiffness[0], now.damping[0]),
            AxisSelection::Rotation => (now.rotational_stiffness[0], now.rotational_damping[0]),
            AxisSelection::Axis(a) if a.is_rotational() => {
                (now.rotational_stiffness[a.index() - 3], now.rotational_damping[a.index() - 3])
            }
            AxisSelection::Axis(a) => (now.stiffness[a.index()], now.damping[a.index()]),
        };
        let damping =
            if k0 > 0.0 && value.is_finite() && value >= 0.0 { d0 * (value / k0).sqrt() } else { d0 };
        return Ok(ctrl.command(match axes {
            AxisSelection::Translation => Command::SetImpedance { stiffness: value, damping },
            AxisSelection::Rotation => Command::SetRotationalImpedance { stiffness: value, damping },
            AxisSelection::Axis(axis) => Command::SetAxisImpedance { axis, stiffness: value, damping },
            AxisSelection::Null => unreachable!("answered above"),
        }));
    }
    let with = |p: AxisParams| match kind {
        CommandKind::SetStiffness => AxisParams { stiffness: value, ..p },
        CommandKind::SetMass => AxisParams { mass: value, ..p },
        _ => AxisParams { damping_ratio: value, ..p },
    };
    Ok(ctrl.command(match axes {
        AxisSelection::Translation => Command::SetAdmittance(with(ctrl.cartesian_target())),
        AxisSelection::Rotation => Command::SetRotationalAdmittance(with(ctrl.rotational_target())),
        AxisSelection::Axis(axis) => {
            Command::SetAxisAdmittance { axis, params: with(ctrl.axis_target(axis)) }
        }
        AxisSelection::Null => Command::SetNullSpace(with(ctrl.null_space_target())),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_hal::sim::{SimArm, SimConfig};

    /// A lab controller closed around the simulated arm, tared and ready.
    fn ready() -> (RefCell<SimArm<2>>, Controller<2>) {
        let chain = models::lab_2dof();
        let mut sc = SimConfig::new(chain.clone());
        sc.initial_q = [0.0, core::f64::consts::FRAC_PI_2];
        let sim = RefCell::new(SimArm::new(sc));
        let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();
        cycles(&sim, &mut ctrl, 250);
        assert_eq!(ctrl.phase(), Phase::Ready);
        (sim, ctrl)
    }

    fn cycles(sim: &RefCell<SimArm<2>>, ctrl: &mut Controller<2>, n: usize) {
        let (mut s, mut e, mut d) = SimArm::handles(sim);
        for _ in 0..n {
            ctrl.step(&mut s, &mut e, &mut d, 0);
            sim.borrow_mut().advance(0.002);
        }
    }

    fn accepted(ctrl: &mut Controller<2>, cmd: &OperatorCommand) {
        let reply = answer(ctrl, cmd);
        assert!(reply.is_accepted(), "{reply}");
    }

    /// Regression: each set command started from the parameters still ramping towards the
    /// last target, so `set mass` right after `set stiffness` reset the stiffness to a value
    /// in between.
    #[test]
    fn quick_set_commands_compose_on_the_targets() {
        let (sim, mut ctrl) = ready();
        accepted(&mut ctrl, &OperatorCommand::start(2));
        cycles(&sim, &mut ctrl, 10);
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(1.0));
        cycles(&sim, &mut ctrl, 1);
        accepted(&mut ctrl, &OperatorCommand::set_mass(0.1));
        let t = ctrl.cartesian_target();
        assert_eq!((t.stiffness, t.mass, t.damping_ratio), (1.0, 0.1, 1.0));
        // And the parameters in force get there.
        cycles(&sim, &mut ctrl, 1000);
        assert_eq!(ctrl.cartesian_params(), t);
    }

    /// Regression: `set stiffness` was accepted in impedance mode and changed nothing there.
    #[test]
    fn set_stiffness_in_impedance_sets_the_impedance() {
        let (sim, mut ctrl) = ready();
        accepted(&mut ctrl, &OperatorCommand::start(3));
        cycles(&sim, &mut ctrl, 10);
        let before = ctrl.cartesian_target();
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(75.0));
        let t = ctrl.impedance_target();
        // 300 -> 75 N/m: the damping keeps its ratio, 30 sqrt(75 / 300) = 15 N·s/m.
        assert_eq!(t.stiffness, [75.0; 3]);
        assert!((t.damping[0] - 15.0).abs() < 1e-12, "{:?}", t.damping);
        assert_eq!(ctrl.cartesian_target(), before, "the admittance is not touched");
        cycles(&sim, &mut ctrl, 500);
        assert_eq!(ctrl.impedance_params().stiffness, [75.0; 3]);
        // Out of range: refused with the reason, nothing changed.
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(1e6));
        assert!(!reply.is_accepted() && reply.to_string().contains("stiffness"), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_mass(0.1));
        assert!(!reply.is_accepted() && reply.to_string().contains("impedance"), "{reply}");
        assert_eq!(ctrl.impedance_target(), t);
        // Outside impedance, set stiffness is the admittance's again.
        accepted(&mut ctrl, &OperatorCommand::set_mode(2));
        accepted(&mut ctrl, &OperatorCommand::set_stiffness(2.0));
        assert_eq!(ctrl.cartesian_target().stiffness, 2.0);
        assert_eq!(ctrl.impedance_target(), t);
    }

    /// Every operator command in every phase (init, tare, ready, running in each mode, a
    /// fault) is answered: accepted, or refused with a reason; a refused one leaves the phase
    /// as it was, and only these are accepted where the phase allows them.
    #[test]
    fn every_command_in_every_phase_is_answered() {
        let commands = [
            OperatorCommand::start(2),
            OperatorCommand::start(9),
            OperatorCommand::set_mode(0),
            OperatorCommand::stop(),
            OperatorCommand::tare(),
            OperatorCommand::clear_faults(),
            OperatorCommand::set_stiffness(2.0),
            OperatorCommand::set_mass(0.4),
            OperatorCommand::set_damping_ratio(0.9),
            OperatorCommand::set_point(&[0.1, 1.5]),
            OperatorCommand::set_point(&[0.1]),
            OperatorCommand::heartbeat(),
            OperatorCommand::set_interaction(InteractionPoint::Contact),
            OperatorCommand::set_interaction(InteractionPoint::Tool),
            OperatorCommand { mode: 7, ..OperatorCommand::set_interaction(InteractionPoint::Tool) },
            OperatorCommand { kind: 99, mode: 0, values: [0.0; kraken_dynamics::MAX_DOF] },
        ];
        let phases = ["init", "tare", "ready", "position", "joint", "cartesian", "impedance", "fault"];
        let mut answered = 0;
        for phase in phases {
            for cmd in &commands {
                let (sim, mut ctrl) = match phase {
                    "init" | "tare" => {
                        let chain = models::lab_2dof();
                        let mut sc = SimConfig::new(chain.clone());
                        sc.initial_q = [0.0, core::f64::consts::FRAC_PI_2];
                        let sim = RefCell::new(SimArm::new(sc));
                        let mut ctrl = Controller::new(chain, ControllerConfig::lab()).unwrap();
                        cycles(&sim, &mut ctrl, usize::from(phase == "tare") * 5);
                        (sim, ctrl)
                    }
                    _ => ready(),
                };
                let mode = ["position", "joint", "cartesian", "impedance"].iter().position(|m| *m == phase);
                if let Some(m) = mode {
                    accepted(&mut ctrl, &OperatorCommand::start(m as u32));
                    cycles(&sim, &mut ctrl, 5);
                }
                if phase == "fault" {
                    sim.borrow_mut().set_estop(true);
                    cycles(&sim, &mut ctrl, 5);
                    sim.borrow_mut().set_estop(false);
                    cycles(&sim, &mut ctrl, 5);
                    assert_eq!(ctrl.phase(), Phase::Fault);
                }
                let before = ctrl.phase();
                let reply = answer(&mut ctrl, cmd);
                answered += 1;
                let text = reply.to_string();
                if reply.is_accepted() {
                    assert_eq!(text, "accepted");
                } else {
                    assert!(text.starts_with("refused: ") && text.len() > 12, "{phase} {cmd:?}: {text}");
                    assert_eq!(ctrl.phase(), before, "{phase} {cmd:?}: a refused command changed the phase");
                }
                // A start, a mode switch and a stop only where they mean something.
                let kind = cmd.kind();
                if reply.is_accepted() && matches!(kind, Some(CommandKind::Start)) {
                    assert_eq!(before, Phase::Ready, "{phase}");
                }
                if reply.is_accepted() && kind == Some(CommandKind::ClearFaults) {
                    assert_eq!(before, Phase::Fault, "{phase}");
                }
                // And the loop goes on after it.
                cycles(&sim, &mut ctrl, 2);
            }
        }
        assert_eq!(answered, phases.len() * commands.len());
    }

    /// `set stiffness | mass | damping --axis`: one axis of a 7-joint arm's tool changes and
    /// the others keep theirs; the rotational ones together; each composes on the target;
    /// the lab arm, which controls its tool's position only, refuses a rotational axis.
    #[test]
    fn parameters_are_set_per_axis() {
        use kraken_control::cartesian::TaskAxis;
        let mut cfg = ControllerConfig::<7>::lab();
        cfg.drives = [kraken_hal::DriveModel::SC610_FHA8C; 7];
        let mut ctrl = Controller::new(models::kraken_7dof(), cfg).unwrap();
        let rz = AxisSelection::Axis(TaskAxis::Rz);
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(8.0).on_axes(rz));
        assert!(reply.is_accepted(), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_mass(0.3).on_axes(rz));
        assert!(reply.is_accepted(), "{reply}");
        let before = cfg.rotational;
        assert_eq!(ctrl.axis_target(TaskAxis::Rz), AxisParams { stiffness: 8.0, mass: 0.3, ..before });
        assert_eq!(ctrl.axis_target(TaskAxis::Rx), before);
        assert_eq!(ctrl.axis_target(TaskAxis::Y), cfg.cartesian);
        let y = AxisSelection::Axis(TaskAxis::Y);
        assert!(answer(&mut ctrl, &OperatorCommand::set_damping_ratio(0.8).on_axes(y)).is_accepted());
        assert_eq!(ctrl.axis_target(TaskAxis::Y), AxisParams { damping_ratio: 0.8, ..cfg.cartesian });
        assert_eq!(ctrl.axis_target(TaskAxis::X), cfg.cartesian);
        assert!(
            answer(&mut ctrl, &OperatorCommand::set_stiffness(2.0).on_axes(AxisSelection::Rotation))
                .is_accepted()
        );
        assert!(TaskAxis::ALL[3..].iter().all(|&a| ctrl.axis_target(a).stiffness == 2.0));
        assert!(
            answer(&mut ctrl, &OperatorCommand::set_stiffness(12.0).on_axes(AxisSelection::Null))
                .is_accepted()
        );
        assert_eq!(ctrl.null_space_target(), AxisParams { stiffness: 12.0, ..cfg.null_space });
        // Out of range on one axis: refused, nothing changed.
        let reply = answer(&mut ctrl, &OperatorCommand::set_stiffness(-1.0).on_axes(rz));
        assert!(!reply.is_accepted() && reply.to_string().contains("stiffness"), "{reply}");
        assert_eq!(ctrl.axis_target(TaskAxis::Rz).stiffness, 2.0);

        let (_sim, mut lab) = ready();
        let reply = answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(rz));
        assert!(!reply.is_accepted() && reply.to_string().contains("position only (2 joints)"), "{reply}");
        let x = AxisSelection::Axis(TaskAxis::X);
        assert!(answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(x)).is_accepted());
        let reply = answer(&mut lab, &OperatorCommand { mode: 9, ..OperatorCommand::set_stiffness(2.0) });
        assert!(!reply.is_accepted() && reply.to_string().contains("unknown axes 9"), "{reply}");
        let reply = answer(&mut lab, &OperatorCommand::set_stiffness(2.0).on_axes(AxisSelection::Null));
        assert!(!reply.is_accepted() && reply.to_string().contains("position only"), "{reply}");
    }

    /// `set interaction`: refused without a surface, with the reason; accepted with one, and
    /// the controller acts there; an unknown point is refused. The configuration's
    /// `controller.interaction` reaches the controller, and a bad one is named.
    #[test]
    fn set_interaction_needs_a_surface_and_reaches_the_controller() {
        let (sim, mut ctrl) = ready();
        let reply = answer(&mut ctrl, &OperatorCommand::set_interaction(InteractionPoint::Contact));
        assert!(!reply.is_accepted() && reply.to_string().contains("surface"), "{reply}");
        ctrl.set_surface(models::lab_2dof_geometry(), LocatorConfig::DEFAULT).unwrap();
        accepted(&mut ctrl, &OperatorCommand::start(2));
        accepted(&mut ctrl, &OperatorCommand::set_interaction(InteractionPoint::Contact));
        assert_eq!(ctrl.interaction(), InteractionPoint::Contact);
        cycles(&sim, &mut ctrl, 10);
        let unknown = OperatorCommand { mode: 7, ..OperatorCommand::set_interaction(InteractionPoint::Tool) };
        let reply = answer(&mut ctrl, &unknown);
        assert!(!reply.is_accepted() && reply.to_string().contains("interaction point 7"), "{reply}");
        assert_eq!(ctrl.interaction(), InteractionPoint::Contact);

        let cfg = crate::config::Config::parse("[controller]\ninteraction = \"contact\"").unwrap();
        let chain = models::lab_2dof();
        assert_eq!(controller_config::<2>(&cfg, &chain).unwrap().interaction, InteractionPoint::Contact);
        let cfg =
            crate::config::Config::parse("[controller]\nnull_stiffness = 7.5\nrotational_stiffness = 9.0")
                .unwrap();
        let cc = controller_config::<2>(&cfg, &chain).unwrap();
        assert_eq!((cc.null_space.stiffness, cc.rotational.stiffness), (7.5, 9.0));
        let e = config_err("[controller]\nnull_stiffness = -1.0");
        assert!(e.contains("controller.null_stiffness = -1: must be in 0..=10000"), "{e}");
        let pose = crate::config::Config::parse("[controller]\naxes = \"pose\"").unwrap();
        let e = controller_config::<2>(&pose, &chain).unwrap_err().to_string();
        assert!(e.contains("6 joints or more"), "{e}");
        let e = config_err("[controller]\ninteraction = \"elbow\"");
        assert!(e.contains("controller.interaction = \"elbow\": must be \"tool\" or \"contact\""), "{e}");
    }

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

    /// `[water]`, `[base]` and the simulated ROV: the defaults are a lab arm in air on a
    /// fixed base; a submerged run puts the plant and (unless told not to) the model in the
    /// water, and impossible settings are named.
    #[test]
    fn water_and_base_settings_reach_the_run_and_bad_ones_are_named() {
        let cfg = crate::config::Config::parse("").unwrap();
        assert_eq!(cfg.water.water(), None);
        assert_eq!(cfg.base.kind, BaseKind::Fixed);
        assert_eq!(cfg.sim.base_profile(), None);
        assert_eq!(surroundings(&cfg), "");
        let wet = crate::config::Config::parse(
            "[water]\nmedium = \"sea\"\ndensity = 1027.0\n[base]\nkind = \"imu\"\n[sim]\nheave_m = 0.2\nroll_deg = 5.0",
        )
        .unwrap();
        assert_eq!(wet.water.water(), Some(Water { density: 1027.0 }));
        let profile = wet.sim.base_profile().unwrap();
        assert!((profile.roll_rad - 5f64.to_radians()).abs() < 1e-15 && profile.heave_m == 0.2);
        let text = surroundings(&wet);
        assert!(text.contains("in sea water (1027 kg/m³, in the model)") && text.contains("IMU"), "{text}");
        let mut chain = models::builtin("lab_2dof").unwrap();
        submerge(&wet, &mut chain, Water { density: 1027.0 }, Some(&models::lab_2dof_geometry())).unwrap();
        assert!(chain.link_hydro().iter().all(|h| h.volume > 0.0));
        for (text, key) in [
            ("[water]\nmedium = \"oil\"", "water.medium"),
            ("[water]\nmedium = \"sea\"\ndensity = 100.0", "water.density"),
            ("[water]\ndensity = 1000.0", "the arm is in air"),
            (
                "[base]\nkind = \"imu\"\n[hal]\nbackend = \"jr3-q8\"\nq8_pci = \"0000:03:00.0\"",
                "no IMU driver",
            ),
            ("[base]\ngravity_tolerance = 0.0", "base.gravity_tolerance"),
            ("[sim]\nheave_m = -1.0", "sim.heave_m"),
            ("[sim]\ncurrent_m_s = [0.0, 9.0, 0.0]", "sim.current_m_s"),
            ("[sim]\nimu = \"laser\"", "sim.imu"),
        ] {
            let e = config_err(text);
            assert!(e.contains(key), "{text}: {e}");
        }
        // A sidecar that does not exist is named with its key.
        let missing = crate::config::Config::parse(
            "[water]\nmedium = \"fresh\"\nhydro = \"/nonexistent/arm.hydro.toml\"",
        )
        .unwrap();
        let mut chain = models::builtin("lab_2dof").unwrap();
        let e = submerge(&missing, &mut chain, Water::FRESH, None).unwrap_err();
        assert!(format!("{e:#}").contains("water.hydro /nonexistent/arm.hydro.toml"), "{e:#}");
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

    /// The audit line of an accepted command says what it changed: the axes of a parameter,
    /// the gripper's action, the payload.
    #[test]
    fn accepted_commands_are_described_in_full() {
        assert_eq!(describe(&OperatorCommand::set_stiffness(3.0)), "set stiffness 3");
        assert_eq!(
            describe(&OperatorCommand::set_stiffness(200.0).on_axes(AxisSelection::Null)),
            "set stiffness 200 --axis null"
        );
        assert_eq!(describe(&OperatorCommand::gripper(GRIPPER_GRIP, 30.0)), "gripper grip 30 N");
        assert_eq!(describe(&OperatorCommand::gripper(GRIPPER_RELEASE, 0.0)), "gripper release");
        assert_eq!(
            describe(&OperatorCommand::set_payload(0.3, [0.05, 0.0, 0.0], 0.0)),
            "set payload 0.3 kg at [0.05, 0, 0] m, radius 0 m"
        );
    }

    /// `set payload` reaches the model; an impossible one is refused with its cause and the
    /// one before kept.
    #[test]
    fn set_payload_reaches_the_model_and_an_impossible_one_is_refused() {
        let (_sim, mut ctrl) = ready();
        let bare = ctrl.chain().total_mass();
        accepted(&mut ctrl, &OperatorCommand::set_payload(0.3, [0.04, 0.0, 0.0], 0.03));
        assert_eq!(ctrl.payload(), Payload { mass_kg: 0.3, com_tool_m: [0.04, 0.0, 0.0], radius_m: 0.03 });
        assert!((ctrl.chain().total_mass() - bare - 0.3).abs() < 1e-12);
        let reply = answer(&mut ctrl, &OperatorCommand::set_payload(-0.3, [0.0; 3], 0.0));
        assert!(!reply.is_accepted() && reply.to_string().contains("negative"), "{reply}");
        let reply = answer(&mut ctrl, &OperatorCommand::set_payload(0.3, [0.0, 0.0, 30.0], 0.0));
        assert!(!reply.is_accepted() && reply.to_string().contains("tool point"), "{reply}");
        assert_eq!(ctrl.payload().mass_kg, 0.3);
        accepted(&mut ctrl, &OperatorCommand::set_payload(0.0, [0.0; 3], 0.0));
        assert!((ctrl.chain().total_mass() - bare).abs() < 1e-12);
    }

    /// A script's steps against the arm: a move of the wrong joint count or past a soft
    /// limit and a link the arm lacks are named; a good script becomes its actions, a
    /// set-point without a duration timed by the joints as `host-cli set-point` is.
    #[test]
    fn script_steps_are_checked_against_the_arm() {
        let chain = models::lab_2dof();
        let script = |body: &str| {
            let cfg = crate::config::Config::parse(&format!(
                "[scenario]\nkind = \"script\"\n[[scenario.steps]]\n{body}"
            ))
            .unwrap();
            script_scenario::<2>(&cfg, &soft_limited(&cfg, &chain).unwrap()).map(|_| ())
        };
        for (body, expect) in [
            ("at_s = 0.0\nmove_to = [0.1]", "scenario.steps[1].move_to: 1 angles for an arm of 2 joints"),
            ("at_s = 0.0\nmove_to = [0.1, 9.0]", "joint 2 at 9 rad, outside its soft limits"),
            (
                "at_s = 0.0\npush_n = [0.0, 1.0, 0.0]\nhold_s = 1.0\nlink = 2",
                "link 2 of an arm whose links are 0..=1",
            ),
        ] {
            let e = script(body).unwrap_err().to_string();
            assert!(e.contains(expect), "{body:?}: {e}");
        }
        assert!(
            script("at_s = 0.0\npush_n = [0.0, 1.0, 0.0]\nhold_s = 1.0\nlink = 1\npoint_m = [0.1, 0.0, 0.0]")
                .is_ok()
        );
        let cfg = crate::config::Config::parse(
            "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.5\nmove_to = [0.1, 1.2]\n[[scenario.steps]]\nat_s = 3.0\nend = true",
        )
        .unwrap();
        let mut s = script_scenario::<2>(&cfg, &chain).unwrap();
        assert_eq!(s.length_s(), Some(3.0 + 10.0), "the end, and time for the tare");
        assert_eq!(s.next_due(Phase::Ready, 0.0, &[0.0; 2]), None);
        assert_eq!(
            s.next_due(Phase::Ready, 0.6, &[0.0; 2]),
            Some(Action::Operator(OperatorCommand::set_point(&[0.1, 1.2])))
        );
    }

    fn config_err(text: &str) -> String {
        format!("{:#}", crate::config::Config::parse(text).unwrap_err())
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
