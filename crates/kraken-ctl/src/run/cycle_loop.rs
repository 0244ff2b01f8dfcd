//! The periodic loop and the parts of each cycle.
//!
//! Each cycle: the wake-up, the scenario's and the operator's commands, the controller's
//! step, and the sample to telemetry and the log.

use super::devices::Devices;
use super::operator::{GripperStation, answer_all};
use super::outlets::Outlets;
use super::{RunOptions, Summary};
use crate::config::Config;
use crate::rt::{self, Periodic, RtStatus};
use crate::scenario::{Action, Scenario};
use anyhow::Result;
use kraken_control::{Controller, CycleSample, Fault, Phase};
use kraken_dynamics::Vec3;
use kraken_hal::sim::SimArm;
use kraken_hal::sim::world::ScriptedForce;
use kraken_hal::{BaseMotionSensor, Encoders, ForceTorqueSensor, MotorDrives};
use kraken_telemetry::ipc::CommandKind;
use kraken_telemetry::log::LogProducer;
use kraken_telemetry::{CycleTiming, TelemetrySample};
use std::cell::RefCell;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The loop itself. Nothing in the per-cycle path allocates or waits: telemetry and
/// commands go through lock-free rings to the relay thread (which owns the iceoryx2
/// endpoints), the log sample through a lock-free ring to the writer thread.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_loop<const N: usize, S, E, D, I>(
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
    let Devices { sensor, encoders, drives, mut imu, truth } = devices;
    let dt = 1.0 / cfg.run_loop.rate_hz;
    let realtime = cfg.run_loop.realtime && !opts.as_fast_as_possible;
    // Before the log writer and relay threads start: they inherit the CPUs left to them.
    let helpers = cfg.run_loop.cpu.filter(|_| realtime).map(rt::keep_helpers_off);
    let mut outlets = Outlets::open(cfg, opts, &what, ctrl.chain())?;
    if let Some(t) = &truth {
        outlets.write_truth(t)?;
    }
    let duration = opts.duration_s.or(scenario.length_s().map(|l| l + 1.0)).unwrap_or(f64::INFINITY);
    // Held until the loop ends: the CPUs stay out of deep idle states.
    let (rt_status, _dma_latency) = realtime_setup(cfg, realtime, helpers);
    let mut state = LoopState::<N>::new(Summary { what, rt: rt_status, ..Summary::default() });

    let mut timer = loop_timer(cfg, dt);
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

        let sample = step_cycle(&mut ctrl, sensor, encoders, drives, imu.as_deref_mut(), late_us);
        let held = gripper.as_mut().map(|g| g.step(dt));
        let compute_ns = rt::now_ns().saturating_sub(wake.now_ns);
        state.summary.compute.record(compute_ns);
        if let Some(s) = sim {
            s.borrow_mut().advance(dt);
        }

        state.record(&sample);
        let timing = cycle_timing(&wake, compute_ns, timer.overruns());
        let time_ns = log_time_ns(opts, &sample, t_start);
        let t = telemetry_sample(&sample, state.summary.cycles - 1, time_ns, timing, &outlets.log, held, sim);
        outlets.link.publish(&t);
        outlets.log.push(&t);
    }
    drives.safe_stop();
    let mut summary = state.finish(&ctrl, timer.overruns());
    if let Some(spin) = spin_share(cfg, opts, &timer, t_start) {
        summary.spin = Some(spin);
    }
    outlets.finish(&mut summary);
    Ok(summary)
}

/// The loop's timer, one period `dt` (s) apart, hybrid when `loop.wake` says so.
fn loop_timer(cfg: &Config, dt: f64) -> Periodic {
    let mut timer = Periodic::new(Duration::from_secs_f64(dt));
    if let Some(spin) = cfg.run_loop.spin() {
        timer = timer.with_spin(spin);
    }
    timer
}

/// One controller cycle on the devices, on a moving base when there is its IMU to read.
fn step_cycle<const N: usize, S, E, D, I>(
    ctrl: &mut Controller<N>,
    sensor: &mut S,
    encoders: &mut E,
    drives: &mut D,
    imu: Option<&mut I>,
    late_us: u32,
) -> CycleSample<N>
where
    S: ForceTorqueSensor,
    E: Encoders<N>,
    D: MotorDrives<N>,
    I: BaseMotionSensor,
{
    match imu {
        Some(imu) => ctrl.step_on_moving_base(sensor, encoders, drives, imu, late_us),
        None => ctrl.step(sensor, encoders, drives, late_us),
    }
}

/// The telemetry sample of cycle number `cycle`: the controller's, with the log writer's
/// failure as a warning, the gripper's state `held` and, on the simulator, the world's
/// forces on the arm.
fn telemetry_sample<const N: usize>(
    sample: &CycleSample<N>,
    cycle: u64,
    time_ns: u64,
    timing: CycleTiming,
    log: &LogProducer,
    held: Option<(u8, f64, f64)>,
    sim: Option<&RefCell<SimArm<N>>>,
) -> TelemetrySample {
    let mut t = TelemetrySample::from_cycle(sample, cycle, time_ns, timing);
    // Logging is not safety: a failed writer is a warning the operator sees live, and
    // the arm goes on being controlled.
    if log.writer_failed() {
        t.warnings |= kraken_telemetry::WARN_LOG_FAILED;
    }
    if let Some((state, width, force)) = held {
        (t.gripper_state, t.gripper_width, t.gripper_force) = (state, width, force);
    }
    if let Some(s) = sim {
        // What the estimate should find: the simulated world's forces on the arm.
        t.applied_force = s.borrow().external_force().into();
    }
    t
}

/// Hybrid wake, waiting for the clock: the spin window, and the share of the time since
/// `t_start_ns` that `timer` spent spinning.
fn spin_share(cfg: &Config, opts: &RunOptions, timer: &Periodic, t_start_ns: u64) -> Option<(Duration, f64)> {
    let spin = cfg.run_loop.spin().filter(|_| !opts.as_fast_as_possible)?;
    let elapsed = rt::now_ns().saturating_sub(t_start_ns).max(1);
    Some((spin, timer.spun_ns() as f64 / elapsed as f64))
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
