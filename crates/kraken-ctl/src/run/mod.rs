//! A run: the model, the controller and the scenario wired to the devices around the loop.
//!
//! # Where each part lives
//! - here: [`run`] and what it returns ([`Summary`]), the dispatch on the arm's joint
//!   count, and the wiring both backends share;
//! - `model`: the plant's and the controller's model, their surface and their water;
//! - `settings`: the configuration as the controller's and the devices' settings;
//! - `devices`: the simulated arm or the JR3 and Q8 cards, and the sign check before the loop;
//! - `cycle_loop`: the periodic loop and each cycle's parts;
//! - `outlets`: the MCAP log and the relay thread the samples go to;
//! - `operator`: the answers to operator commands, and the gripper beside the arm.
//!
//! What a run does (its scenario) is `crate::scenario`.

mod cycle_loop;
mod devices;
mod model;
mod operator;
mod outlets;
mod settings;

use crate::config::{Backend, Config};
use crate::rt::{Histogram, RtStatus};
use crate::scenario::{self, Scenario};
use anyhow::{Context, Result, bail};
use devices::{hardware, simulated};
use kraken_control::contact::LocatorConfig;
use kraken_control::{Controller, InteractionPoint};
use kraken_dynamics::Chain;
use kraken_dynamics::geometry::Geometry;
use kraken_hal::{DriveModel, EncoderScale, FilterStage};
use model::{contact_surface, controller_model, load_model, submerge};
use settings::{controller_config, encoder_scales, sim_drives};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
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

/// What both backends run, wired from the configuration before any device is opened: the
/// controller and the scenario, and how the devices' readings and commands are scaled.
struct Wiring<const N: usize> {
    /// The controller, on the model.
    ctrl: Controller<N>,
    /// What the run does.
    scenario: Scenario<N>,
    /// What kraken-ctl believes the encoders' counts mean (`[encoders]`).
    scales: [EncoderScale; N],
    /// The JR3's filter stage.
    stage: FilterStage,
    /// The drives as the controller knows them.
    drive_models: [DriveModel; N],
}

/// A run of an arm of `N` joints: the controller and the scenario from the configuration,
/// then the configured backend's devices around the loop.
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
    let scenario = scenario::configured(cfg, &chain)?;
    let drive_models = ctrl_cfg.drives;
    let mut ctrl = Controller::new(model, ctrl_cfg).context("controller configuration")?;
    attach_surface(cfg, &mut ctrl, surface)?;
    let wiring = Wiring { ctrl, scenario, scales, stage, drive_models };
    match cfg.hal.backend {
        Backend::Sim => simulated::<N>(cfg, opts, name, label, chain, drives, wiring),
        Backend::Jr3Q8 => {
            if opts.as_fast_as_possible {
                bail!(
                    "--as-fast-as-possible is for the simulator only, not hal.backend = {:?}",
                    cfg.hal.backend.name()
                );
            }
            hardware::<N>(cfg, opts, label, wiring)
        }
    }
}

/// Give the controller the arm's surface to locate contacts on; without one, contact as
/// the interaction point is refused.
///
/// # Errors
/// The surface does not fit the model, or `controller.interaction = "contact"` without one.
fn attach_surface<const N: usize>(
    cfg: &Config,
    ctrl: &mut Controller<N>,
    surface: Option<Geometry>,
) -> Result<()> {
    match surface {
        Some(surface) => {
            ctrl.set_surface(surface, LocatorConfig::DEFAULT).context("the model's collision surface")?
        }
        None if cfg.controller.interaction.0 == InteractionPoint::Contact => bail!(
            "controller.interaction = \"contact\" needs the arm's surface to locate contacts on, and this model has none (see above)"
        ),
        None => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// The error of a configuration that does not parse, in full (for the tests of the
    /// run's parts that check a message).
    pub(super) fn config_err(text: &str) -> String {
        format!("{:#}", crate::config::Config::parse(text).unwrap_err())
    }
}
