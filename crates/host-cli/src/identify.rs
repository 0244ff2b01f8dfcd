//! `host-cli identify` and `host-cli validate`: the dynamic model from logged excitation
//! runs, and its prediction of other logs (the work is in `kraken-identify`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use kraken_identify::source::Topics;
use kraken_identify::validate::{ValidateOptions, validate_logs};
use kraken_identify::{FitOptions, IdentificationResult, StageTimes, identify_logs_timed};

use crate::common::ModelArgs;

/// `host-cli identify`.
#[derive(Debug, ClapArgs)]
pub(crate) struct IdentifyArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Where to write the result (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Joint states topic (`sensor_msgs/msg/JointState`).
    #[arg(long, default_value = kraken_telemetry::log::TOPIC_JOINT_STATES)]
    joint_states: String,
    /// Base force/torque topic (`geometry_msgs/msg/WrenchStamped`, raw sensor frame).
    #[arg(long, default_value = kraken_telemetry::log::TOPIC_BASE_WRENCH)]
    base_wrench: String,
    /// Low-pass cut-off (Hz) for positions and wrench; default: chosen from the data.
    #[arg(long)]
    cutoff: Option<f64>,
    /// Fit the base wrench only, even when the logs have joint efforts.
    #[arg(long, conflicts_with = "torques")]
    no_torques: bool,
    /// Require joint efforts and fit the combined model (wrench + torques + friction).
    #[arg(long)]
    torques: bool,
    /// Do not estimate the sensor offset (the sensor was tared perfectly).
    #[arg(long)]
    no_offset: bool,
    /// Largest accepted condition number of the (column-scaled) base regressor.
    #[arg(long, default_value = "1e5")]
    max_condition: f64,
    /// Velocity band of the Coulomb friction term (rad/s): `fc tanh(qd / band)` in the
    /// joint-torque rows and the predictions; 0 is the ideal sign, which chatters at rest.
    #[arg(long, default_value_t = kraken_identify::estimate::DEFAULT_COULOMB_BAND_RAD_S)]
    coulomb_band: f64,
    /// The sensor's mounting: a TOML file whose `[sensor]` table has `mounting_xyz` and
    /// `mounting_rpy` (what `host-cli calibrate --out` writes; a kraken-ctl configuration has
    /// them too). Each reading is taken through it into the base frame and the result
    /// records it (`validate` then uses it); default: the sensor frame is the base frame.
    #[arg(long, value_name = "FILE", conflicts_with = "water")]
    sensor: Option<PathBuf>,
    /// Write the result even when no physical arm has its base parameters (a sign
    /// convention, a wrong model or an external load is then the likely cause).
    #[arg(long)]
    allow_unphysical: bool,
    /// Logs of the arm in water (a tank test): fit each link's buoyancy (displaced mass and
    /// its first moment) and the sensor offset, the rest of the model known, and write a
    /// `kraken-hydro/1` sidecar (docs/hydro-format.md) to --out instead of RESULT.json.
    /// What a fixed base cannot tell apart is named and kept (docs/underwater.md).
    #[arg(long, conflicts_with_all = ["torques", "no_torques", "no_offset", "allow_unphysical"])]
    water: bool,
    /// With --water: the water's density (kg/m³; 1000 fresh, 1025 sea).
    #[arg(long, requires = "water", default_value_t = kraken_dynamics::hydro::FRESH_WATER_DENSITY)]
    density: f64,
    /// With --water: the arm's rigid parameters from an identification in air (RESULT.json);
    /// default: the model's own.
    #[arg(long, requires = "water")]
    parameters: Option<PathBuf>,
    /// With --water: the hydrodynamics before the fit, over the model surface's defaults (a
    /// `kraken-hydro/1` sidecar).
    #[arg(long, requires = "water")]
    hydro: Option<PathBuf>,
    /// With --water: how late the sensor's wrench is against the encoders (ms), the group
    /// delay of its low-pass stage: each wrench is taken as of its stamp minus this. A JR3
    /// read at F2 as the simulator models it: 1.81 (docs/underwater.md).
    #[arg(long, requires = "water", default_value_t = 0.0)]
    sensor_delay: f64,
    /// Print the time each stage took (read, align, filter, queue, regress, hand-off, QR,
    /// solve) on stderr; the clocks themselves cost a few percent.
    #[arg(long, conflicts_with = "water")]
    timings: bool,
    /// The logs (MCAP, ros2 profile, CDR); several are fitted together.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
}

/// `host-cli validate`.
#[derive(Debug, ClapArgs)]
pub(crate) struct ValidateArgs {
    // The arm the result was identified for (as for `identify`).
    #[command(flatten)]
    model: ModelArgs,
    /// A result of `host-cli identify`.
    #[arg(long)]
    result: PathBuf,
    /// Joint states topic.
    #[arg(long, default_value = kraken_telemetry::log::TOPIC_JOINT_STATES)]
    joint_states: String,
    /// Base force/torque topic.
    #[arg(long, default_value = kraken_telemetry::log::TOPIC_BASE_WRENCH)]
    base_wrench: String,
    /// Write the per-channel figures as JSON too.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw measured and predicted per channel into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Logs to predict.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
}

fn spinner(what: &str) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} {pos} samples ({per_sec}, {elapsed})")
            .expect("a valid template"),
    );
    bar.set_message(what.to_owned());
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

pub(crate) fn identify(args: &IdentifyArgs) -> Result<ExitCode> {
    if args.water {
        return identify_water(args);
    }
    let chain = args.model.load()?;
    let options = FitOptions {
        topics: Topics { joint_states: args.joint_states.clone(), base_wrench: args.base_wrench.clone() },
        cutoff_hz: args.cutoff,
        use_efforts: if args.no_torques {
            Some(false)
        } else if args.torques {
            Some(true)
        } else {
            None
        },
        offset: !args.no_offset,
        max_condition: args.max_condition,
        coulomb_band_rad_s: args.coulomb_band,
        sensor_mounting: match &args.sensor {
            Some(path) => {
                Some(kraken_formats::identification::SensorMounting::load_toml(path).context("--sensor")?)
            }
            None => None,
        },
        ..FitOptions::default()
    };
    let bar = spinner("identifying");
    let progress = &mut |n| bar.set_position(n);
    let result = if args.timings {
        identify_logs_timed(&chain, &args.model.name, &args.logs, &options, progress)
            .map(|(r, times)| (r, Some(times)))
    } else {
        kraken_identify::identify_logs(&chain, &args.model.name, &args.logs, &options, progress)
            .map(|r| (r, None))
    };
    bar.finish_and_clear();
    let (result, times) = result.context("identification failed; no result written")?;
    if let Some(times) = times {
        eprintln!("{}", describe_times(&times));
    }
    print_result(&result)?;
    if let (Some(m), Some(path)) = (&result.sensor_mounting, &args.sensor) {
        outln!(
            "readings taken into the base frame through the sensor mounting of {}: xyz {:?} m, rpy {:?} rad",
            path.display(),
            m.xyz_m,
            m.rpy_rad
        )?;
    }
    for log in &result.fit.logs {
        if log.segments > 1 {
            outln!(
                "{}: {} segments (the streams have {} holes; the filters start afresh after each)",
                log.path.display(),
                log.segments,
                log.segments - 1
            )?;
        }
    }
    let physical = kraken_identify::physical::check(&result);
    match physical.explanation() {
        None => outln!("physically consistent: a physical arm has these base parameters")?,
        Some(why) if args.allow_unphysical => eprintln!("host-cli: warning: {why}"),
        Some(why) => {
            eprintln!("host-cli: {why}.\nNo result written; --allow-unphysical writes it anyway.");
            return Ok(ExitCode::FAILURE);
        }
    }
    result.save(&args.out)?;
    outln!("wrote {}", args.out.display())?;
    Ok(ExitCode::SUCCESS)
}

/// One line: each stage's time (the reader's thread, then the QR worker's) and the wall time.
fn describe_times(t: &StageTimes) -> String {
    let s = |d: std::time::Duration| format!("{:.3} s", d.as_secs_f64());
    format!(
        "time per stage: read {}, align {}, filter {}, queue {} (reading thread); regress {}, \
         QR {}, hand-off {} (rows thread); QR {} (QR thread); solve {}; total {} (wall)",
        s(t.read),
        s(t.align),
        s(t.filter),
        s(t.queue),
        s(t.regress),
        s(t.qr_rows),
        s(t.hand_off),
        s(t.qr),
        s(t.solve),
        s(t.total)
    )
}

/// `host-cli identify --water`: the buoyancy fit, written as a hydrodynamics sidecar.
fn identify_water(args: &IdentifyArgs) -> Result<ExitCode> {
    use kraken_identify::water::{WaterOptions, identify_water};
    let chain = water_chain(args)?;
    let options = WaterOptions {
        topics: Topics { joint_states: args.joint_states.clone(), base_wrench: args.base_wrench.clone() },
        cutoff_hz: args.cutoff.unwrap_or(WaterOptions::default().cutoff_hz),
        max_condition: args.max_condition,
        sensor_delay_s: args.sensor_delay * 1e-3,
        ..WaterOptions::default()
    };
    let fit = identify_water(&chain, &args.logs, &options).context("buoyancy fit failed; nothing written")?;
    print_water_fit(&fit, chain.dof(), args)?;
    write_hydro(&fit, &chain, args)?;
    Ok(ExitCode::SUCCESS)
}

/// The arm in water before the buoyancy fit: the model (with `--parameters`' rigid ones),
/// submerged at `--density` with its surface's hydrodynamics, then `--hydro`'s.
fn water_chain(args: &IdentifyArgs) -> Result<kraken_dynamics::HostChain> {
    use kraken_dynamics::Water;
    use kraken_formats::hydro::HydroFile;
    let mut chain = args.model.load()?;
    if let Some(path) = &args.parameters {
        let result = IdentificationResult::load(path)?;
        chain = result.apply_to(&chain, path).with_context(|| format!("--parameters {}", path.display()))?;
    }
    let density = args.density;
    anyhow::ensure!(
        density.is_finite() && (900.0..=1100.0).contains(&density),
        "--density {density}: in 900..=1100 kg/m³"
    );
    let surface = match args.model.source()?.surface() {
        Ok(u) => Some(u.geometry),
        Err(e) => {
            eprintln!(
                "host-cli: the model's surface: {e}; its links start without buoyancy, added mass or drag"
            );
            None
        }
    };
    let water = Water { density };
    match &surface {
        Some(g) => chain.submerge(water, g).context("the hydrodynamics of the model's surface")?,
        None => chain.set_water(Some(water)).context("--density")?,
    }
    if let Some(path) = &args.hydro {
        let file = HydroFile::load(path).with_context(|| format!("--hydro {}", path.display()))?;
        file.apply(&mut chain).with_context(|| format!("--hydro {}", path.display()))?;
    }
    Ok(chain)
}

/// The buoyancy fit's table: each estimate, what the logs can identify of it, residuals.
fn print_water_fit(fit: &kraken_identify::water::WaterFit, dof: usize, args: &IdentifyArgs) -> Result<()> {
    outln!(
        "buoyancy of {dof} links from {} samples at {} kg/m³: rank {} of {}, condition number {:.1}",
        fit.samples,
        args.density,
        fit.rank,
        kraken_identify::water::BUOYANCY_PER_LINK * dof,
        fit.condition
    )?;
    let base = if fit.base_motion_samples == 0 {
        "a fixed base (no base motion in the logs)".to_owned()
    } else {
        format!("the logged base motion ({} of {} samples read)", fit.base_motion_samples, fit.samples_read)
    };
    outln!("on {base}; the wrench taken {:.3} ms early", args.sensor_delay)?;
    outln!("{:<14} {:>12} {:>12} {:>12}  identifiable as", "name", "value", "std", "model")?;
    for e in &fit.estimates {
        let (std, what) = match (&e.std, &e.combination) {
            (Some(s), Some((text, v))) => (format!("{s:.3e}"), format!("{text} = {v:.6}")),
            (Some(s), None) => (format!("{s:.3e}"), String::new()),
            (None, _) => ("-".into(), "not from these logs: the model's value kept".into()),
        };
        outln!("{:<14} {:>12.6} {:>12} {:>12.6}  {what}", e.name, e.value, std, e.prior)?;
    }
    outln!(
        "residual RMS Fx..Mz: {}",
        fit.residual_rms.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(" ")
    )?;
    Ok(())
}

/// The fitted buoyancy as the `kraken-hydro/1` sidecar at `--out`, whole or not at all.
fn write_hydro(
    fit: &kraken_identify::water::WaterFit,
    chain: &kraken_dynamics::HostChain,
    args: &IdentifyArgs,
) -> Result<()> {
    use kraken_formats::hydro::{HydroFile, LinkEntry};
    let mut file = HydroFile { density: Some(args.density), ..HydroFile::default() };
    for (i, link) in chain.links().iter().enumerate() {
        let h = fit.link_hydro(chain, i)?;
        let entry = LinkEntry {
            volume_m3: Some(h.volume),
            centre_m: Some([h.centre.x, h.centre.y, h.centre.z]),
            ..LinkEntry::default()
        };
        file.links.insert(link.name.as_str().to_owned(), entry);
    }
    let text = toml::to_string(&file).context("the sidecar file")?;
    kraken_formats::durable::write_atomically(&args.out, text.as_bytes())
        .map_err(|(path, e)| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    outln!("wrote {} (kraken-ctl: [water] hydro = \"{}\")", args.out.display(), args.out.display())?;
    Ok(())
}

fn print_result(r: &IdentificationResult) -> Result<()> {
    outln!(
        "{} joints, {} base parameters from {} samples ({} logs); filter cut-off {:.2} Hz",
        r.dof,
        r.base_parameters.len(),
        r.fit.samples,
        r.fit.logs.len(),
        r.filter.cutoff_hz
    )?;
    outln!(
        "condition number {:.1} (columns scaled: {:.1}), rank {}",
        r.fit.condition_number,
        r.fit.condition_number_scaled,
        r.fit.rank
    )?;
    outln!("{:<8} {:>14} {:>12} {:>8}  definition", "name", "value", "std", "rel %")?;
    for b in &r.base_parameters {
        outln!(
            "{:<8} {:>14.6} {:>12.3e} {:>8.3}  {}",
            b.name,
            b.value,
            b.std,
            b.relative_std_percent,
            b.definition
        )?;
    }
    if let Some(o) = &r.offset {
        for (k, axis) in kraken_identify::layout::WRENCH_CHANNEL_NAMES.iter().enumerate() {
            let with = &o.confounded_with[k];
            if with.is_empty() {
                outln!("offset {axis}: {:.4}", o.values[k])?;
            } else {
                outln!(
                    "offset {axis}: not separable from {} (value with their a-priori values: {:.4})",
                    with.join(", "),
                    o.values[k]
                )?;
            }
        }
    }
    outln!("{:<8} {:>12} {:>12} {:>10}", "channel", "residual", "spread", "ratio")?;
    for c in &r.fit.channels {
        outln!("{:<8} {:>12.5} {:>12.5} {:>10.5}", c.name, c.rms, c.spread, c.ratio)?;
    }
    Ok(())
}

pub(crate) fn validate(args: &ValidateArgs) -> Result<ExitCode> {
    let chain = args.model.load()?;
    let result = IdentificationResult::load(&args.result)?;
    result.check_model(&chain, &args.result)?;
    let options = ValidateOptions {
        topics: Topics { joint_states: args.joint_states.clone(), base_wrench: args.base_wrench.clone() },
        ..ValidateOptions::default()
    };
    let bar = spinner("predicting");
    let report = validate_logs(&result, &chain, &args.logs, &options);
    bar.finish_and_clear();
    let report = report.context("validation failed")?;
    outln!("{} samples from {} logs", report.samples, report.logs.len())?;
    outln!("{:<8} {:>12} {:>12} {:>10} {:>12}", "channel", "rms error", "spread", "ratio", "max error")?;
    for c in &report.channels {
        outln!("{:<8} {:>12.5} {:>12.5} {:>10.5} {:>12.5}", c.name, c.rms, c.spread, c.ratio, c.max)?;
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.channels)?;
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        crate::plot::plot(&report, path)?;
        outln!("plotted {}", path.display())?;
    }
    Ok(ExitCode::SUCCESS)
}
