//! The devices a run drives: the simulated arm, or the JR3 and Q8 cards.
//!
//! Each is locked and checked (the encoder signs) before the loop starts.

use super::cycle_loop::run_loop;
use super::operator::GripperStation;
use super::settings::{jr3_config, lock_dir, sim_encoder_truth, watchdog_s};
use super::{RunOptions, Summary, Wiring};
use crate::config::{BaseKind, Config, pose_of};
use crate::lock;
use crate::scenario::mode_label;
use anyhow::{Context, Result};
use kraken_dynamics::{Chain, Vec3};
use kraken_formats::truth::TruthFile;
use kraken_hal::sim::{SimArm, SimConfig, Truth, TruthRanges, TruthTerms};
use kraken_hal::{BaseMotionSensor, DriveModel, Encoders, ForceTorqueSensor, MotorDrives};
use std::cell::RefCell;
use std::path::Path;
use std::time::Duration;

/// The run on the simulated arm `chain` (its drives `drives`), started from
/// [`start_pose`]; `name` is the model's, `label` what the run says it is.
///
/// # Errors
/// The simulated arm of this instance is another run's, a setting does not fit the arm,
/// the sign check fails, or the run does.
pub(super) fn simulated<const N: usize>(
    cfg: &Config,
    opts: &RunOptions,
    name: &str,
    label: &str,
    chain: Chain<N>,
    drives: [DriveModel; N],
    wiring: Wiring<N>,
) -> Result<Summary> {
    let Wiring { ctrl, scenario, scales, stage, drive_models } = wiring;
    // Before the simulated card exists, its log is created or its services offered.
    let instance = &cfg.telemetry.instance;
    let _lock = lock::take(&lock_dir(cfg), &format!("sim-{instance}"), "telemetry.instance")?;
    let (sim_cfg, truth) = sim_config(cfg, name, chain, &drives)?;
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
    let devices = Devices { sensor: &mut s, encoders: &mut e, drives: &mut d, imu: imu.as_mut(), truth };
    run_loop(cfg, opts, what, ctrl, scenario, devices, Some(&sim), gripper)
}

/// The simulated arm `chain` as it really is: its drives, noise, friction, start pose,
/// sensor mounting and encoders (`[sim]`), watchdog, moving base, current and obstacles,
/// and its truth against the model (`sim.truth`, with the file that says it unless the
/// plant is the model).
///
/// # Errors
/// A `[sim]` list of the wrong length, an obstacle on a link the arm lacks, a truth that
/// cannot be drawn.
fn sim_config<const N: usize>(
    cfg: &Config,
    name: &str,
    chain: Chain<N>,
    drives: &[DriveModel; N],
) -> Result<(SimConfig<N>, Option<TruthFile>)> {
    let (seed, terms) = cfg.sim.truth.terms()?;
    let truth = Truth::draw(&chain, seed, terms, &TruthRanges::DEFAULT);
    let file = (terms != TruthTerms::NONE).then(|| TruthFile::from_truth(name, &chain, &truth));
    let mut sim_cfg = configured_plant(cfg, name, chain, drives)?;
    truth.apply(&mut sim_cfg).context("sim.truth")?;
    Ok((sim_cfg, file))
}

/// The plant of [`sim_config`] before its truth.
fn configured_plant<const N: usize>(
    cfg: &Config,
    name: &str,
    chain: Chain<N>,
    drives: &[DriveModel; N],
) -> Result<SimConfig<N>> {
    let truth = sim_encoder_truth::<N>(cfg, chain.dof())?;
    let (last_link, tool_point): (usize, [f64; 3]) =
        (chain.dof().saturating_sub(1), chain.tool().translation.vector.into());
    let mut sim_cfg = SimConfig::new(chain);
    for (m, d) in sim_cfg.motors.iter_mut().zip(drives) {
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
    Ok(sim_cfg)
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

/// Where the arm is, for the run's description: nothing for a lab arm in air on a fixed
/// base.
pub(super) fn surroundings(cfg: &Config) -> String {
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

/// The run on the JR3 and Q8 cards: both locked and checked, the JR3 started (its
/// firmware downloaded when `hal.jr3_firmware` gives it), the Q8's encoders and drives
/// opened with the watchdog at [`watchdog_s`]; `name` is what the run says it is.
///
/// # Errors
/// A card is another run's, missing or not what it should be, the sign check fails, or
/// the run does.
pub(super) fn hardware<const N: usize>(
    cfg: &Config,
    opts: &RunOptions,
    name: &str,
    wiring: Wiring<N>,
) -> Result<Summary> {
    use kraken_hal::clock::StdClock;
    use kraken_hal::jr3::Jr3;
    use kraken_hal::pci::{self, PciBar};
    use kraken_hal::q8::{Q8, Q8Channel, Q8Config, Q8Drives, Q8Encoders};
    let Wiring { ctrl, scenario, scales, stage, drive_models } = wiring;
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
    start_jr3(&mut jr3, h.jr3_firmware.as_deref())?;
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
    let devices = Devices {
        sensor: &mut jr3,
        encoders: &mut enc,
        drives: &mut drives,
        imu: None::<&mut NoImu>,
        truth: None,
    };
    run_loop::<N, _, _, _, _>(cfg, opts, what, ctrl, scenario, devices, None, None)
}

/// Start the JR3: with `firmware` (`hal.jr3_firmware`), download it and run comedi's
/// start-up, reporting its progress on stderr; without, attach to the running card.
///
/// # Errors
/// An unreadable or bad firmware file, or a card that does not start or answer.
fn start_jr3(
    jr3: &mut kraken_hal::jr3::Jr3<kraken_hal::pci::PciBar, kraken_hal::clock::StdClock>,
    firmware: Option<&Path>,
) -> Result<()> {
    use kraken_hal::jr3::Jr3Progress;
    use kraken_hal::jr3::idm::Firmware;
    match firmware {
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
    Ok(())
}

/// The devices one cycle reads and drives: the base sensor, the encoders, the drives, and
/// the base's IMU when the base moves.
pub(super) struct Devices<'a, S, E, D, I> {
    pub(super) sensor: &'a mut S,
    pub(super) encoders: &'a mut E,
    pub(super) drives: &'a mut D,
    pub(super) imu: Option<&'a mut I>,
    /// What a simulated arm really is, written beside the log (none on the real arm, and
    /// none for a simulated arm that is its model).
    pub(super) truth: Option<TruthFile>,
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
