//! `host-cli excite`: design a Fourier excitation for a model and write the trajectory file
//! kraken-ctl runs (the work is in `kraken_identify::excite`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use kraken_identify::excite::{self, ExcitationSpec, JointBounds, MIN_HARMONICS};

/// `host-cli excite`.
#[derive(Debug, ClapArgs)]
pub(crate) struct ExciteArgs {
    #[command(flatten)]
    model: crate::common::ModelArgs,
    /// Where to write the trajectory (TOML, `kraken-excitation/1`).
    #[arg(long)]
    out: PathBuf,
    /// Harmonics of the fundamental (2..=8).
    #[arg(long, default_value = "5")]
    harmonics: usize,
    /// Fundamental frequency (Hz).
    #[arg(long, default_value = "0.1")]
    fundamental: f64,
    /// Length of the run (s), rounded up to whole periods.
    #[arg(long, default_value = "60")]
    duration: f64,
    /// Largest joint acceleration (rad/s²).
    #[arg(long, default_value_t = excite::DEFAULT_ACCELERATION)]
    max_acceleration: f64,
    /// Keep this far inside the model's position limits (rad).
    #[arg(long, default_value_t = excite::DEFAULT_MARGIN_RAD)]
    margin: f64,
    /// Optimise the combined regressor (base wrench and joint torques, with friction).
    #[arg(long)]
    torques: bool,
    /// Seed of the random start and the optimiser's steps.
    #[arg(long, default_value = "1")]
    seed: u64,
    /// Candidates the optimiser tries.
    #[arg(long, default_value = "1500")]
    iterations: usize,
    /// Points over one period at which the regressor is evaluated.
    #[arg(long, default_value = "150")]
    samples: usize,
}

fn positive(flag: &str, v: f64, unit: &str) -> Result<()> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { bail!("{flag} {v}: must be a positive number{unit}") }
}

pub(crate) fn excite(args: &ExciteArgs) -> Result<ExitCode> {
    if !(MIN_HARMONICS..=kraken_identify::excite::MAX_HARMONICS).contains(&args.harmonics) {
        bail!(
            "--harmonics {}: must be in {MIN_HARMONICS}..={} (one harmonic cannot start at rest and move)",
            args.harmonics,
            kraken_identify::excite::MAX_HARMONICS
        );
    }
    positive("--fundamental", args.fundamental, " of Hz")?;
    positive("--duration", args.duration, " of seconds")?;
    positive("--max-acceleration", args.max_acceleration, " of rad/s²")?;
    if !(args.margin.is_finite() && args.margin >= 0.0) {
        bail!("--margin {}: must be zero or a positive number of rad", args.margin);
    }
    if args.duration * args.fundamental > 10_000.0 {
        bail!(
            "--duration {} s at --fundamental {} Hz: more than 10000 periods",
            args.duration,
            args.fundamental
        );
    }
    if args.iterations == 0 {
        bail!("--iterations 0: at least one");
    }
    if !(8..=100_000).contains(&args.samples) {
        bail!("--samples {}: must be in 8..=100000", args.samples);
    }
    let chain = args.model.load()?;
    let mut spec = ExcitationSpec::new(
        &chain,
        args.harmonics,
        args.fundamental,
        args.duration,
        args.max_acceleration,
        args.torques,
    );
    spec.bounds = JointBounds::from_model(&chain, args.margin, args.max_acceleration);
    spec.seed = args.seed;
    spec.iterations = args.iterations;
    spec.samples = args.samples;
    let design = excite::design(&chain, &spec).context("excitation design failed; nothing written")?;
    let file = design.to_file(&spec, &args.model.name, &chain);
    file.save(&args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    let channels = if args.torques { "base wrench + joint torques" } else { "base wrench" };
    outln!(
        "{} joints, {} harmonics of {} Hz, {} periods ({:.1} s); regressor: {channels}, {} base parameters",
        chain.dof(),
        spec.harmonics,
        spec.fundamental_hz,
        spec.periods,
        spec.duration_s(),
        design.base_parameters,
    )?;
    outln!(
        "condition number before (random start): {:.1} (columns scaled), {:.4e} raw",
        design.start_condition.scaled,
        design.start_condition.raw
    )?;
    outln!(
        "condition number after ({} iterations, {} accepted): {:.1} (columns scaled), {:.4e} raw",
        design.iterations,
        design.accepted,
        design.condition.scaled,
        design.condition.raw
    )?;
    outln!(
        "starts at rest at q = [{}] rad",
        file.start_q.iter().map(|q| format!("{q:.4}")).collect::<Vec<_>>().join(", ")
    )?;
    outln!("wrote {}", args.out.display())?;
    Ok(ExitCode::SUCCESS)
}
