//! `host-cli calibrate`: the force/torque sensor's mounting rotation and bias from a log of
//! static poses (the work is in `kraken_identify::calibrate`), printed as the `[sensor]`
//! keys of kraken-ctl's configuration.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use kraken_dynamics::BaseMotion;
use kraken_identify::calibrate::{
    RestOptions, SensorCalibration, Yaw, calibrate_sensor, static_poses_from_log,
};

use crate::common::ModelArgs;

/// `host-cli calibrate`.
#[derive(Debug, ClapArgs)]
pub(crate) struct CalibrateArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The sensor origin in the base frame (m), from the drawing: not observable at rest
    /// (it shifts only the moment bias found).
    #[arg(long, value_name = "X,Y,Z", value_delimiter = ',', default_values_t = [0.0, 0.0, 0.0], allow_negative_numbers = true)]
    mounting_xyz: Vec<f64>,
    /// The sensor's turn about the base's vertical (rad): kept at this value (from the
    /// drawing) with only the tilt (roll, pitch) estimated, or `fit` to estimate it from the
    /// moments, which is only as good as the model's horizontal centres of mass (an
    /// identified model; the lab arm's second link's centre of mass 12 mm to the side turns it by
    /// 14 mrad).
    #[arg(long, default_value = "0", value_parser = parse_yaw, allow_negative_numbers = true)]
    yaw: Yaw,
    /// A joint slower than this (rad/s) is at rest.
    #[arg(long, default_value_t = RestOptions::default().max_speed_rad_s)]
    rest_speed: f64,
    /// Seconds dropped at the start of each rest (settling; longer than the JR3 filter's delay).
    #[arg(long, default_value_t = RestOptions::default().settle_s)]
    settle: f64,
    /// Seconds at rest averaged, at least, per pose.
    #[arg(long, default_value_t = RestOptions::default().min_rest_s)]
    min_rest: f64,
    /// Write the `[sensor]` TOML here (else only printed).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the whole estimate (rotation, bias, residuals, poses) as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The log (MCAP of kraken-ctl, e.g. a `[scenario] kind = "poses"` run).
    log: PathBuf,
}

/// Run `calibrate`.
///
/// # Errors
/// An unreadable log or model, too few or too similar poses, no rest, NaN.
pub(crate) fn calibrate(args: &CalibrateArgs) -> Result<ExitCode> {
    let chain = args.model.load()?;
    let names: Vec<String> = chain.joints().iter().map(|j| j.name.as_str().to_owned()).collect();
    let opts =
        RestOptions { max_speed_rad_s: args.rest_speed, settle_s: args.settle, min_rest_s: args.min_rest };
    let poses = static_poses_from_log(&args.log, &names, &opts)
        .with_context(|| format!("cannot calibrate from {}", args.log.display()))?;
    let xyz = match args.mounting_xyz.as_slice() {
        [x, y, z] => [*x, *y, *z],
        other => bail!("--mounting-xyz: three numbers, got {other:?}"),
    };
    let cal = calibrate_sensor(&chain, &poses, xyz, args.yaw, &BaseMotion::EARTH).with_context(|| {
        format!("cannot calibrate from {} ({} poses at rest)", args.log.display(), poses.len())
    })?;
    for (i, p) in poses.iter().enumerate() {
        eprintln!(
            "pose {i}: q = {:.4?} rad, {:.2}..{:.2} s, {} samples",
            p.q, p.window_s[0], p.window_s[1], p.samples
        );
    }
    let toml = sensor_toml(&cal, args.yaw, &args.log.display().to_string());
    // Through `outln!`: a closed pipe (`| head`) ends quietly instead of panicking.
    outln!("{}", toml.trim_end())?;
    // A residual far above the spread means the model does not explain the readings.
    if cal.residual_rms[1] > 0.1 * cal.spread[1] {
        eprintln!(
            "warning: the moment residual ({:.4} N·m rms) is large against the poses' spread ({:.4}): \
             check the model's masses, the joint angles ([encoders]), and that nothing (a cable, a \
             contact) loads the arm",
            cal.residual_rms[1], cal.spread[1]
        );
    }
    if let Some(path) = &args.out {
        std::fs::write(path, &toml).with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(path) = &args.json {
        let doc = serde_json::json!({ "calibration": cal, "poses": poses });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// `--yaw`: `fit` or a number of radians.
fn parse_yaw(s: &str) -> Result<Yaw, String> {
    if s == "fit" {
        return Ok(Yaw::Fit);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Yaw::Fixed(v)),
        _ => Err(format!("{s:?}: `fit` or the yaw in radians")),
    }
}

/// The `[sensor]` keys kraken-ctl takes, with what they rest on as comments.
fn sensor_toml(c: &SensorCalibration, yaw: Yaw, source: &str) -> String {
    let mut s = String::new();
    let b = c.bias;
    let _ = writeln!(s, "# host-cli calibrate from {source}: {} static poses", c.poses);
    let _ = writeln!(
        s,
        "# residual rms {:.5} N, {:.5} N·m; spread of the model loads {:.4} / {:.4} / {:.4}",
        c.residual_rms[0], c.residual_rms[1], c.spread[0], c.spread[1], c.spread[2]
    );
    let _ = writeln!(
        s,
        "# bias (sensor frame, for this mounting_xyz; kraken-ctl tares at start): \
         [{:.5}, {:.5}, {:.5}, {:.6}, {:.6}, {:.6}]",
        b[0], b[1], b[2], b[3], b[4], b[5]
    );
    let _ = writeln!(s, "[sensor]");
    let x = c.mounting_xyz;
    let _ = writeln!(s, "mounting_xyz = [{}, {}, {}] # as given: not observable at rest", x[0], x[1], x[2]);
    let r = c.mounting_rpy;
    let yaw = match yaw {
        Yaw::Fit => "yaw fitted",
        Yaw::Fixed(_) => "yaw as given (--yaw fit to estimate it)",
    };
    let _ = writeln!(s, "mounting_rpy = [{:.6}, {:.6}, {:.6}] # roll, pitch fitted; {yaw}", r[0], r[1], r[2]);
    s
}
