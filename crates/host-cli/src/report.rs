//! `host-cli report`: the thesis' experiments re-run on the simulated lab arm, and what
//! goes beyond them, as figures and a page (`docs/report/README.md`).
//!
//! Each experiment is a `kraken-ctl` configuration in `examples/report/` (a user runs one
//! alone and opens its log in Foxglove); the report runs them with `kraken-ctl
//! --as-fast-as-possible`, with the variations of a figure written as overrides of the
//! example's keys (each run's configuration is kept beside its log), reads the logs with
//! the project's reader, and draws and tabulates them. It is a `host-cli` subcommand, not a
//! Python module, because it needs no more than the crates that already read logs and draw
//! (`kraken-telemetry`, `plotters`) and then runs wherever `host-cli` runs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{Context, Result, anyhow, bail};
use kraken_control::trajectory::Bell;
use kraken_dynamics::{JointVector, Vec3, models};
use kraken_hal::FilterStage;
use kraken_telemetry::TelemetrySample;

use crate::plot::{Line, Panel, figure};

/// `host-cli report`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Where the page and its figures go.
    #[arg(long, default_value = "docs/report")]
    out: PathBuf,
    /// The experiments' kraken-ctl configurations.
    #[arg(long, default_value = "examples/report")]
    scenarios: PathBuf,
    /// The kraken-ctl to run (default: the one beside this host-cli, else on PATH).
    #[arg(long, value_name = "PATH")]
    kraken_ctl: Option<PathBuf>,
    /// Where the runs' configurations and logs go (default: a temporary directory,
    /// removed at the end).
    #[arg(long, value_name = "DIR")]
    logs: Option<PathBuf>,
    /// Short versions: the first variation of each figure only (for tests).
    #[arg(long)]
    quick: bool,
}

pub(crate) fn run(args: &Args) -> Result<ExitCode> {
    let temp;
    let logs = match &args.logs {
        Some(dir) => dir.clone(),
        None => {
            temp = tempfile::tempdir().context("creating a directory for the logs")?;
            temp.path().to_owned()
        }
    };
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut runner = Runner {
        kraken_ctl: kraken_ctl(args.kraken_ctl.as_deref())?,
        scenarios: args.scenarios.clone(),
        logs,
        quick: args.quick,
        runs: 0,
    };
    let mut page = Page::default();
    identification(&mut runner, &args.out, &mut page)?;
    pd_tracking(&mut runner, &args.out, &mut page)?;
    joint_admittance(&mut runner, &args.out, &mut page)?;
    obstacle(&mut runner, &args.out, &mut page)?;
    impedance(&mut runner, &args.out, &mut page)?;
    filter_study(&mut runner, &args.out, &mut page)?;
    let readme = args.out.join("README.md");
    std::fs::write(&readme, page.markdown(args.quick))
        .with_context(|| format!("cannot write {}", readme.display()))?;
    outln!(
        "{} runs of kraken-ctl; {} figures and {} in {}",
        runner.runs,
        page.sections.len(),
        readme.display(),
        args.out.display()
    )?;
    Ok(ExitCode::SUCCESS)
}

/// The kraken-ctl binary: `given`, else the one beside this executable, else `kraken-ctl`
/// on PATH.
fn kraken_ctl(given: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = given {
        return Ok(p.to_owned());
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join("kraken-ctl")))
        .filter(|p| p.is_file());
    Ok(beside.unwrap_or_else(|| PathBuf::from("kraken-ctl")))
}

/// Runs the examples through kraken-ctl.
struct Runner {
    kraken_ctl: PathBuf,
    scenarios: PathBuf,
    logs: PathBuf,
    quick: bool,
    runs: usize,
}

/// One run's log, as telemetry samples, and the configuration it ran.
struct Run {
    label: String,
    samples: Vec<TelemetrySample>,
    config: toml::Table,
    log: PathBuf,
}

impl Runner {
    /// Run `example` (a file of the scenarios directory) with `overrides` (dotted keys) as
    /// the run `name`: its configuration and log go to the logs directory.
    fn run(
        &mut self,
        example: &str,
        name: &str,
        label: &str,
        overrides: &[(&str, toml::Value)],
    ) -> Result<Run> {
        let path = self.scenarios.join(example);
        let text =
            std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut config: toml::Table =
            text.parse().with_context(|| format!("{}: not TOML", path.display()))?;
        let instance = format!("report-{}-{name}", std::process::id());
        let fixed = [
            ("telemetry.instance", toml::Value::String(instance)),
            // As fast as possible: a real-time priority would only starve the machine.
            ("loop.realtime", toml::Value::Boolean(false)),
        ];
        for (key, value) in overrides.iter().chain(&fixed) {
            set(&mut config, key, value.clone());
        }
        let run_cfg = self.logs.join(format!("{name}.toml"));
        let log = self.logs.join(format!("{name}.mcap"));
        let _ = std::fs::remove_file(&log);
        std::fs::write(&run_cfg, toml::to_string(&config)?)
            .with_context(|| format!("cannot write {}", run_cfg.display()))?;
        let out = Command::new(&self.kraken_ctl)
            .arg("--config")
            .arg(&run_cfg)
            .arg("--as-fast-as-possible")
            .arg("--log")
            .arg(&log)
            .output()
            .with_context(|| {
                format!("cannot run {} (--kraken-ctl names another)", self.kraken_ctl.display())
            })?;
        if !out.status.success() {
            bail!(
                "kraken-ctl --config {} failed ({}):\n{}",
                run_cfg.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
        }
        self.runs += 1;
        let contents =
            kraken_telemetry::log::read_log(&log).with_context(|| format!("reading {}", log.display()))?;
        let samples = contents.samples();
        if samples.is_empty() {
            bail!("{}: no samples", log.display());
        }
        Ok(Run { label: label.to_owned(), samples, config, log })
    }
}

/// Set the dotted `key` of `table` (creating its tables).
fn set(table: &mut toml::Table, key: &str, value: toml::Value) {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().expect("a key");
    let mut t = table;
    for p in parts {
        t = t
            .entry(p)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .expect("a table on the way to a key");
    }
    t.insert(last.to_owned(), value);
}

fn float(v: f64) -> toml::Value {
    toml::Value::Float(v)
}

/// A step of `[[scenario.steps]]` with the key `action`: its `at_s` and the step.
fn step<'a>(config: &'a toml::Table, action: &str) -> Option<(f64, &'a toml::Table)> {
    let steps = config.get("scenario")?.get("steps")?.as_array()?;
    steps
        .iter()
        .filter_map(|s| s.as_table())
        .find(|s| s.contains_key(action))
        .map(|s| (s.get("at_s").and_then(num).unwrap_or(0.0), s))
}

fn num(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

fn vec3(v: Option<&toml::Value>) -> Option<Vec3> {
    let a = v?.as_array()?;
    match a.as_slice() {
        [x, y, z] => Some(Vec3::new(num(x)?, num(y)?, num(z)?)),
        _ => None,
    }
}

/// Phase code of "running" in the log (`kraken_msgs/Cycle.phase`).
const RUNNING: u8 = 3;

impl Run {
    /// The samples of the `k`-th stretch (from 0; negative from the end) of running, and
    /// the time (s) of its first sample.
    fn running(&self, k: isize) -> Result<(&[TelemetrySample], f64)> {
        let mut stretches = Vec::new();
        let mut start = None;
        for (i, s) in self.samples.iter().enumerate() {
            match (s.phase == RUNNING, start) {
                (true, None) => start = Some(i),
                (false, Some(a)) => {
                    stretches.push(a..i);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(a) = start {
            stretches.push(a..self.samples.len());
        }
        let n = stretches.len() as isize;
        let idx = if k < 0 { n + k } else { k };
        let r = usize::try_from(idx)
            .ok()
            .and_then(|i| stretches.get(i))
            .ok_or_else(|| anyhow!("{}: no stretch {k} of running among {n}", self.label))?
            .clone();
        if self.samples[r.clone()].iter().any(|s| s.faults != 0) {
            bail!("{}: a fault while running (faults {:#x})", self.label, self.samples[r.end - 1].faults);
        }
        let t0 = secs(&self.samples[r.start]);
        Ok((&self.samples[r], t0))
    }
}

fn secs(s: &TelemetrySample) -> f64 {
    s.time_ns as f64 * 1e-9
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in v {
        sum += x * x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { (sum / n as f64).sqrt() }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for x in v {
        sum += x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// Every `k`-th point, so a figure stays light (500 Hz logs of tens of seconds).
fn thin(points: Vec<(f64, f64)>, most: usize) -> Vec<(f64, f64)> {
    let k = points.len().div_ceil(most.max(1)).max(1);
    points.into_iter().step_by(k).collect()
}

/// The report's page: one section per figure.
#[derive(Default)]
struct Page {
    sections: Vec<Section>,
}

struct Section {
    title: String,
    figure: String,
    thesis: String,
    body: String,
    /// The key number, for the summary.
    key: String,
    /// The thesis' counterpart, in short.
    thesis_key: String,
}

impl Page {
    fn markdown(&self, quick: bool) -> String {
        let mut md = String::from(
            "# The thesis' experiments, reproduced on the simulated lab arm\n\n\
             Regenerated by `host-cli report` (from the repository root; `cargo run --release \
             -p kraken-host-cli -- report`): every figure below is drawn from the logs of \
             `kraken-ctl --as-fast-as-possible` runs of the configurations in \
             `examples/report/`, read back with the project's MCAP reader. Each experiment \
             names its configuration and the keys a variation changes, so any run can be \
             repeated alone and its log opened in Foxglove.\n\n",
        );
        if quick {
            md.push_str("**Quick version** (`--quick`): one variation per figure.\n\n");
        }
        md.push_str("| experiment | measured here | the thesis |\n|---|---|---|\n");
        for s in &self.sections {
            let _ = writeln!(md, "| {} | {} | {} |", s.title, s.key, s.thesis_key);
        }
        md.push('\n');
        for s in &self.sections {
            let _ = write!(
                md,
                "## {}\n\n![{}]({})\n\n**Thesis:** {}\n\n{}\n\n",
                s.title, s.title, s.figure, s.thesis, s.body
            );
        }
        md
    }
}

/// Fig. 4.2-4.7: identification from an excitation run, validated on the bell move:
/// measured against predicted base wrench per channel.
fn identification(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    use kraken_identify::validate::{ValidateOptions, validate_logs};
    use kraken_identify::{FitOptions, identify_logs};
    let excitation = runner.run("identify_excitation.toml", "identify_excitation", "excitation", &[])?;
    let validation = runner.run("free_motion.toml", "identify_validation", "validation", &[])?;
    let chain = models::builtin("lab_2dof").map_err(|e| anyhow!("{e}"))?;
    let result = identify_logs(
        &chain,
        "lab_2dof",
        std::slice::from_ref(&excitation.log),
        &FitOptions::default(),
        &mut |_| {},
    )
    .context("identifying the excitation run")?;
    let physical = kraken_identify::physical::check(&result);
    let report =
        validate_logs(&result, &chain, std::slice::from_ref(&validation.log), &ValidateOptions::default())
            .context("validating on the bell move")?;
    let name = "identification.png";
    crate::plot::plot(&report, &out.join(name))?;
    let mut table = String::from(
        "| channel | rms error | spread of the signal | ratio | max error |\n|---|---|---|---|---|\n",
    );
    for c in &report.channels {
        let unit = if c.name.starts_with('F') { "N" } else { "N·m" };
        // A channel the bell move leaves still (its spread no more than the error): its
        // ratio would compare noise with noise.
        let ratio =
            if c.spread > 2.0 * c.rms { format!("{:.2} %", 100.0 * c.ratio) } else { "(still)".to_owned() };
        let _ = writeln!(
            table,
            "| {} | {:.4} {unit} | {:.4} {unit} | {ratio} | {:.4} {unit} |",
            c.name, c.rms, c.spread, c.max
        );
    }
    let moving: Vec<f64> =
        report.channels.iter().filter(|c| c.spread > 2.0 * c.rms).map(|c| 100.0 * c.ratio).collect();
    let key = format!(
        "validation error {:.1}-{:.1} % of each moving channel's spread; condition number {:.1} (columns scaled)",
        moving.iter().copied().fold(f64::INFINITY, f64::min),
        moving.iter().copied().fold(0.0, f64::max),
        result.fit.condition_number_scaled
    );
    page.sections.push(Section {
        title: "Identification (Fig. 4.2-4.7)".into(),
        figure: name.into(),
        thesis: "Fig. 4.2-4.7 compare the measured base wrench with the identified model's prediction \
                 per channel; the fit was spoiled by the tension of the motors' cables, and the \
                 estimated parameters (Table 4.2) are not physically consistent."
            .into(),
        body: format!(
            "`examples/report/identify_excitation.toml` runs `examples/report/excitation.toml` \
             (designed by `host-cli excite --model lab_2dof --duration 60`); the model is \
             identified from its log (as `host-cli identify`: {}, sensor offset, rank \
             {} of the regressor, {} base parameters, condition number {:.1}, {:.1} with its \
             columns scaled; {}) and validated on another run, the bell move of \
             `examples/report/free_motion.toml` (as `host-cli validate`). The bell turns joint 1 \
             about the vertical with link 2 horizontal, so Fz and joint 2's torque hardly change \
             (their spread is sensor noise: marked still). The simulated arm has no cable \
             pulling on it, the thesis' spoiler.\n\n{table}",
            if result.channels.torques {
                "the combined model of base wrench and joint torques with friction"
            } else {
                "the base wrench"
            },
            result.fit.rank,
            result.base_parameters.len(),
            result.fit.condition_number,
            result.fit.condition_number_scaled,
            match physical.explanation() {
                None => "physically consistent: a physical arm has these base parameters".to_owned(),
                Some(why) => format!("not physically consistent: {why}"),
            }
        ),
        key,
        thesis_key:
            "Fig. 4.2-4.7 overlaid, no error figure; cable tension spoiled the fit, Table 4.2 not physical"
                .into(),
    });
    Ok(())
}

/// Fig. 4.8-4.10: PD tracking of the thesis' Fourier trajectory, Kp 1500 vs 500 (Kd 10),
/// and the model's feed-forward.
fn pd_tracking(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let variants: &[(&str, &str, f64, &str)] = &[
        ("pd_kp1500", "Kp 1500 (thesis)", 1500.0, "none"),
        ("pd_kp500", "Kp 500 (thesis)", 500.0, "none"),
        ("pd_kp1500_ff", "Kp 1500 + model feed-forward", 1500.0, "inverse-dynamics"),
    ];
    let variants = if runner.quick { &variants[..1] } else { variants };
    let mut runs = Vec::new();
    for (name, label, kp, ff) in variants {
        let overrides = [
            ("controller.kp", float(*kp)),
            ("controller.feedforward", toml::Value::String((*ff).to_owned())),
        ];
        runs.push(runner.run("pd_tracking.toml", name, label, &overrides)?);
    }
    // The Fourier trajectory is the last stretch of running (after the move to its start).
    let mut table = String::from(
        "| run | joint 1 rms error | joint 1 max error | joint 2 rms error | joint 2 max error |\n|---|---|---|---|---|\n",
    );
    let (mut track, mut zoom, mut err1, mut err2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut peak_t = None;
    let mut pd_key = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let (s, t0) = r.running(-1)?;
        let t = |x: &TelemetrySample| secs(x) - t0;
        if k == 0 {
            track.push(Line::reference(
                "reference q_ref",
                thin(s.iter().map(|x| (t(x), x.q_cmd[0])).collect(), 4000),
            ));
            // The zoom: around the reference's highest peak away from the ends.
            let end = s.last().map_or(0.0, t);
            let top = s
                .iter()
                .filter(|x| t(x) > 2.0 && t(x) < end - 2.0)
                .max_by(|a, b| a.q_cmd[0].total_cmp(&b.q_cmd[0]))
                .map_or(0.0, t);
            peak_t = Some(top);
        }
        track.push(Line::run(k, &r.label, thin(s.iter().map(|x| (t(x), x.q[0])).collect(), 4000)));
        let top = peak_t.unwrap_or(0.0);
        let near: Vec<&TelemetrySample> = s.iter().filter(|x| (t(x) - top).abs() <= 0.2).collect();
        if k == 0 {
            zoom.push(Line::reference("reference q_ref", near.iter().map(|x| (t(x), x.q_cmd[0])).collect()));
        }
        zoom.push(Line::run(k, &r.label, near.iter().map(|x| (t(x), x.q[0])).collect()));
        let e = |j: usize| s.iter().map(move |x| x.q_cmd[j] - x.q[j]);
        err1.push(Line::run(
            k,
            &r.label,
            thin(s.iter().map(|x| (t(x), 1e3 * (x.q_cmd[0] - x.q[0]))).collect(), 4000),
        ));
        err2.push(Line::run(
            k,
            &r.label,
            thin(s.iter().map(|x| (t(x), 1e3 * (x.q_cmd[1] - x.q[1]))).collect(), 4000),
        ));
        let max = |j: usize| e(j).map(f64::abs).fold(0.0, f64::max);
        pd_key.push(format!("{}: {:.2} mrad rms", r.label, 1e3 * rms(e(0))));
        let _ = writeln!(
            table,
            "| {} | {:.2} mrad | {:.2} mrad | {:.2} mrad | {:.2} mrad |",
            r.label,
            1e3 * rms(e(0)),
            1e3 * max(0),
            1e3 * rms(e(1)),
            1e3 * max(1)
        );
    }
    let name = "pd_tracking.png";
    figure(
        &out.join(name),
        "PD tracking of the thesis' Fourier trajectory (joint 1; link 2 horizontal)",
        &[
            Panel::over_time("joint 1: reference and measured", "q1 [rad]", track),
            Panel::over_time("zoom on the highest peak", "q1 [rad]", zoom),
            Panel::over_time("joint 1 error q_ref - q", "e1 [mrad]", err1),
            Panel::over_time("joint 2 error q_ref - q (held horizontal)", "e2 [mrad]", err2),
        ],
        2,
    )?;
    page.sections.push(Section {
        title: "PD tracking (Fig. 4.8-4.10)".into(),
        figure: name.into(),
        thesis: "Fig. 4.8-4.10 follow the Fourier trajectory a_i = [0.2, 0.42, 0.02, 1, 0.4], a_0 = 0.89, \
                 b_i = [0.2, 0.4, 0.04, 0.4, 0.4] on joint 1 with link 2 horizontal, Kd = 10: Kp = 1500 \
                 follows with a visibly smaller error than Kp = 500 (zoom between 5 and 5.35 s); no \
                 error figure is given."
            .into(),
        body: format!(
            "`examples/report/pd_tracking.toml` (position mode, `controller.feedforward = \"none\"` as \
             in the thesis; the trajectory `examples/report/thesis_fourier.toml`, fundamental 0.05 Hz, \
             which the thesis does not state); variations: `controller.kp = 500`, and \
             `controller.feedforward = \"inverse-dynamics\"` (our addition: the model's gravity, \
             inertial and friction torques along the reference added to the PD).\n\n{table}"
        ),
        key: pd_key.join(", "),
        thesis_key: "Kp 1500 visibly better than 500 (zoom 5-5.35 s), no error figure".into(),
    });
    Ok(())
}

/// The lab arm's tool relative to joint 1's axis (the base z axis), at the joints `q`.
fn tool(q: [f64; 2]) -> Vec3 {
    models::lab_2dof().tool_pose(&JointVector::<2>::from(q)).translation.vector
}

/// The torque about joint 1's axis (base z) of the force `f` at the tool at `q`.
fn torque_z(q: [f64; 2], f: &Vec3) -> f64 {
    tool(q).cross(f).z
}

/// The response of the ideal `M x'' + D x' + K x = tau(t)` (D from the damping ratio),
/// integrated at the log's own times (semi-implicit Euler at 0.1 ms): what the admittance
/// should do with the torque it was given.
fn ideal_response(times: &[f64], tau: impl Fn(f64) -> f64, m: f64, k: f64, xi: f64) -> Vec<f64> {
    let d = 2.0 * xi * (k * m).sqrt();
    let (mut x, mut v, mut t) = (0.0, 0.0, times.first().copied().unwrap_or(0.0));
    let h = 1e-4;
    times
        .iter()
        .map(|&until| {
            while t < until {
                v += h * (tau(t) - d * v - k * x) / m;
                x += h * v;
                t += h;
            }
            x
        })
        .collect()
}

/// The push of a run: start (s after the mode started), hold (s), force (base frame, N).
fn push_of(config: &toml::Table) -> Result<(f64, f64, Vec3)> {
    let (t_start, _) = step(config, "start").ok_or_else(|| anyhow!("the scenario starts no mode"))?;
    let (t_push, s) = step(config, "push_n").ok_or_else(|| anyhow!("the scenario has no push"))?;
    let hold = s.get("hold_s").and_then(num).ok_or_else(|| anyhow!("the push has no hold_s"))?;
    let f = vec3(s.get("push_n")).ok_or_else(|| anyhow!("push_n is not 3 numbers"))?;
    Ok((t_push - t_start, hold, f))
}

/// The strength (0..=1) at `x` s after its start of a push held `hold` s, as the simulator
/// applies a scripted push.
fn push_profile(x: f64, hold: f64) -> f64 {
    use kraken_hal::sim::world::{PUSH_RAMP_S, ScriptedForce};
    let push = ScriptedForce {
        link: 0,
        point_link: Vec3::zeros(),
        force_base: Vec3::zeros(),
        start_s: 0.0,
        hold_s: hold,
        ramp_s: PUSH_RAMP_S,
    };
    push.profile(x)
}

/// Step metrics of `x` (after `from`) against its settled value `target`: overshoot
/// (share of the target) and the 2 % settling time from `from`.
fn step_metrics(t: &[f64], x: &[f64], from: f64, until: f64, target: f64) -> (f64, f64) {
    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= from && t[i] <= until).collect();
    let peak = idx.iter().map(|&i| x[i] * target.signum()).fold(f64::NEG_INFINITY, f64::max);
    let overshoot = (peak / target.abs() - 1.0).max(0.0);
    let band = 0.02 * target.abs();
    let last_out = idx.iter().rev().find(|&&i| (x[i] - target).abs() > band).map_or(from, |&i| t[i]);
    (overshoot, last_out - from)
}

/// Fig. 4.11-4.18: joint admittance responses to a push for K in {1, 3}, M in {0.1, 0.5},
/// and the damping ratio's effect.
fn joint_admittance(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut variants: Vec<(String, String, f64, f64, f64)> = Vec::new();
    for (k, m) in [(1.0, 0.1), (3.0, 0.1), (1.0, 0.5), (3.0, 0.5)] {
        variants.push((format!("adm_k{k}_m{m}"), format!("K={k} M={m} xi=1"), k, m, 1.0));
    }
    variants.push(("adm_k1_m0.5_xi0.707".into(), "K=1 M=0.5 xi=0.707".into(), 1.0, 0.5, 0.707));
    if runner.quick {
        variants.truncate(1);
    }
    let mut table = String::from(
        "| run | settled q1 - q_ref | tau/K | overshoot | ideal overshoot | 2 % settling |\n|---|---|---|---|---|---|\n",
    );
    let (mut disp, mut force, mut xi_panel) = (Vec::new(), Vec::new(), Vec::new());
    let (mut worst, mut underdamped) = (0.0f64, None);
    for (k_idx, (name, label, k, m, xi)) in variants.iter().enumerate() {
        let overrides = [
            ("controller.stiffness", float(*k)),
            ("controller.mass", float(*m)),
            ("controller.damping_ratio", float(*xi)),
        ];
        let r = runner.run("joint_admittance.toml", name, label, &overrides)?;
        let (t_push, hold, f) = push_of(&r.config)?;
        let (s, t0) = r.running(0)?;
        let q_ref = s[0].q_cmd[0];
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let dq: Vec<f64> = s.iter().map(|x| x.q[0] - q_ref).collect();
        // The torque the push puts on joint 1 at the measured pose, and its settled value.
        let applied = |i: usize| push_profile(t[i] - t_push, hold) * torque_z([s[i].q[0], s[i].q[1]], &f);
        let tau_hold =
            mean((0..s.len()).filter(|&i| t[i] > t_push + hold - 0.5 && t[i] < t_push + hold).map(applied));
        let q_series: Vec<[f64; 2]> = s.iter().map(|x| [x.q[0], x.q[1]]).collect();
        let torque_at = |tt: f64| {
            let i = t.partition_point(|&x| x < tt).min(t.len() - 1);
            push_profile(tt - t_push, hold) * torque_z(q_series[i], &f)
        };
        let ideal = ideal_response(&t, torque_at, *m, *k, *xi);
        let settled =
            mean((0..s.len()).filter(|&i| t[i] > t_push + hold - 0.5 && t[i] < t_push + hold).map(|i| dq[i]));
        let (overshoot, settle) = step_metrics(&t, &dq, t_push, t_push + hold, settled);
        let (ideal_os, _) = step_metrics(&t, &ideal, t_push, t_push + hold, tau_hold / k);
        worst = worst.max((settled / (tau_hold / k) - 1.0).abs());
        if *xi < 1.0 {
            underdamped = Some((*xi, overshoot, ideal_os));
        }
        let _ = writeln!(
            table,
            "| {label} | {:.4} rad | {:.4} rad | {:.1} % | {:.1} % | {:.2} s |",
            settled,
            tau_hold / k,
            100.0 * overshoot,
            100.0 * ideal_os,
            settle
        );
        let pts = |v: &[f64]| thin(t.iter().copied().zip(v.iter().copied()).collect(), 3000);
        if *xi == 1.0 {
            disp.push(Line::run(k_idx, label.as_str(), pts(&dq)));
            let ext: Vec<f64> = s.iter().map(|x| x.wrench_ext[5]).collect();
            force.push(Line::run(k_idx, format!("{label}: estimated"), pts(&ext)));
            if k_idx == 0 {
                let app: Vec<f64> = (0..s.len()).map(applied).collect();
                force.push(Line::reference("applied (the sim's push)", pts(&app)));
            }
            disp.push(Line {
                width: 1,
                ..Line::run(
                    k_idx,
                    format!("{label}: tau/K"),
                    vec![(t_push + 0.3, tau_hold / k), (t_push + hold, tau_hold / k)],
                )
            });
        }
        if *k == 1.0 && *m == 0.5 {
            xi_panel.push(Line::run(xi_panel.len() / 2, format!("xi={xi}: measured"), pts(&dq)));
            xi_panel.push(Line {
                width: 1,
                ..Line::run(xi_panel.len() / 2, format!("xi={xi}: ideal second order"), pts(&ideal))
            });
        }
    }
    let mut panels = vec![
        Panel::over_time("joint 1 displacement from the reference", "q1 - q_ref [rad]", disp),
        Panel::over_time("external torque about joint 1", "tau_ext [N·m]", force),
    ];
    if !xi_panel.is_empty() {
        panels.push(Panel::over_time(
            "damping ratio, K=1 M=0.5: xi = 1 against 0.707",
            "q1 - q_ref [rad]",
            xi_panel,
        ));
    }
    let adm_key = format!(
        "settled within {:.1} % of tau/K{}",
        100.0 * worst,
        underdamped.map_or(String::new(), |(xi, o, i)| format!(
            "; xi = {xi} overshoots {:.1} % (the ideal second order {:.1} %)",
            100.0 * o,
            100.0 * i
        ))
    );
    let name = "joint_admittance.png";
    figure(&out.join(name), "Joint admittance: a push at the tool (the thesis' virtual force)", &panels, 1)?;
    page.sections.push(Section {
        title: "Admittance responses (Fig. 4.11-4.18)".into(),
        figure: name.into(),
        thesis: "Fig. 4.11-4.18: for K = 1, 3 and M = 0.1, 0.5 (joint space, N·m/rad and kg·m²), the higher \
                 K the smaller the displacement for the same force; the higher M the slower the response, \
                 the final position the same. The thesis chose xi >= 0.707 \"to avoid overshoot\": a \
                 second-order system overshoots up to xi = 1 (by 4.3 % at xi = 0.707)."
            .into(),
        body: format!(
            "`examples/report/joint_admittance.toml` (joint admittance; a push at the tool, ramped in \
             0.3 s, held); variations: `controller.stiffness`, `controller.mass`, \
             `controller.damping_ratio`. The ideal response integrates M x'' + D x' + K x = tau(t) \
             with the torque the push applied at the measured pose; its overshoot is below the \
             textbook 4.3 % of a step by the ramp's 0.3 s.\n\n{table}"
        ),
        key: adm_key,
        thesis_key: "K, M effects shown; claims xi >= 0.707 avoids overshoot".into(),
    });
    Ok(())
}

/// A plane obstacle of a log's configuration, its first `[[sim.obstacles]]`: a point of
/// its surface, its normal into free space, its stiffness (N/m).
struct Wall {
    point: Vec3,
    normal: Vec3,
    stiffness: f64,
}

impl Wall {
    fn of(config: &toml::Table) -> Result<Self> {
        let wall = config
            .get("sim")
            .and_then(|s| s.get("obstacles"))
            .and_then(|o| o.as_array())
            .and_then(|a| a.first())
            .and_then(|o| o.as_table())
            .ok_or_else(|| anyhow!("the scenario has no [[sim.obstacles]]"))?;
        Ok(Self {
            point: vec3(wall.get("point_m")).ok_or_else(|| anyhow!("sim.obstacles.point_m"))?,
            normal: vec3(wall.get("normal")).ok_or_else(|| anyhow!("sim.obstacles.normal"))?.normalize(),
            stiffness: wall
                .get("stiffness_n_m")
                .and_then(num)
                .ok_or_else(|| anyhow!("sim.obstacles.stiffness_n_m"))?,
        })
    }

    /// The torque about joint 1 of the wall's push on the tool, joint 2 at `q2`.
    fn torque(&self, q: f64, q2: f64) -> f64 {
        let depth = self.normal.dot(&(self.point - tool([q, q2]))).max(0.0);
        torque_z([q, q2], &(self.normal * (self.stiffness * depth)))
    }

    /// Joint 1 where the tool meets the surface, between `free` (outside) and `inside`.
    fn contact(&self, free: f64, inside: f64, q2: f64) -> f64 {
        let (mut lo, mut hi) = (free, inside);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.normal.dot(&(self.point - tool([mid, q2]))) > 0.0 { hi = mid } else { lo = mid }
        }
        hi
    }
}

/// The controller's spring and the wall in series: joint 1 where `spring(q) + wall(q) +
/// bias = 0` (the spring's torque about joint 1 towards the reference `q_ref`, the wall's,
/// and a constant such as a friction torque), by bisection between the free side and the
/// reference: `(q, the wall's torque)`.
fn series_equilibrium(
    q_ref: f64,
    q2: f64,
    spring: impl Fn(f64) -> f64,
    wall: &Wall,
    bias: f64,
) -> Option<(f64, f64)> {
    let f = |q: f64| spring(q) + wall.torque(q, q2) + bias;
    let (mut lo, mut hi) = (q_ref - 1.5, q_ref);
    if f(lo).signum() == f(hi).signum() {
        return None;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid).signum() == f(lo).signum() { lo = mid } else { hi = mid }
    }
    let q = 0.5 * (lo + hi);
    Some((q, wall.torque(q, q2)))
}

/// Fig. 4.19-4.22: the bell move into a spring-like obstacle under joint admittance.
fn obstacle(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut pairs = vec![(1.0, 0.1), (3.0, 0.1), (1.0, 0.5), (3.0, 0.5)];
    if runner.quick {
        pairs.truncate(1);
    }
    let mut table = String::from(
        "| K, M | contact torque (plateau) | predicted | q1 at the plateau | predicted |\n|---|---|---|---|---|\n",
    );
    let (mut pos, mut tau) = (Vec::new(), Vec::new());
    let mut worst = 0.0f64;
    for (k_idx, (k, m)) in pairs.iter().enumerate() {
        let label = format!("K={k} M={m}");
        let overrides = [("controller.stiffness", float(*k)), ("controller.mass", float(*m))];
        let r = runner.run("obstacle_bell.toml", &format!("obstacle_k{k}_m{m}"), &label, &overrides)?;
        let (s, t0) = r.running(0)?;
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let q0 = s[0].q_cmd[0];
        // The bell is flat within 1e-3 of its top for a few seconds around its centre.
        let plateau: Vec<usize> = (0..s.len()).filter(|&i| (t[i] - 15.0).abs() < 1.0).collect();
        let wall = Wall::of(&r.config)?;
        let q_ref = q0 + core::f64::consts::FRAC_PI_2;
        let q2 = s[0].q[1];
        let measured_tau = mean(plateau.iter().map(|&i| s[i].wrench_ext[5]));
        let measured_q = mean(plateau.iter().map(|&i| s[i].q[0]));
        let (pq, ptau) = series_equilibrium(q_ref, q2, |q| k * (q_ref - q), &wall, 0.0)
            .ok_or_else(|| anyhow!("the obstacle does not meet the bell's reference"))?;
        worst = worst.max((measured_tau / ptau - 1.0).abs());
        let _ = writeln!(
            table,
            "| {label} | {measured_tau:.4} N·m | {ptau:.4} N·m | {measured_q:.4} rad | {pq:.4} rad |"
        );
        let pts = |v: Vec<f64>| thin(t.iter().copied().zip(v).collect(), 3000);
        if k_idx == 0 {
            pos.push(Line::reference("bell reference", pts(s.iter().map(|x| bell(q0, x, t0)).collect())));
        }
        pos.push(Line::run(k_idx, &label, pts(s.iter().map(|x| x.q[0]).collect())));
        tau.push(Line::run(
            k_idx,
            format!("{label}: estimated"),
            pts(s.iter().map(|x| x.wrench_ext[5]).collect()),
        ));
        if !tau.iter().any(|l: &Line| l.label == format!("K={k}: spring in series")) {
            tau.push(Line::reference(format!("K={k}: spring in series"), vec![(13.0, ptau), (17.0, ptau)]));
        }
        if k_idx == 0 {
            let surface = wall.contact(q0, q_ref, q2);
            pos.push(Line::reference("the obstacle's surface", vec![(11.0, surface), (19.0, surface)]));
        }
    }
    let obs_key = format!(
        "contact torque within {:.1} % of the admittance and obstacle springs in series",
        100.0 * worst
    );
    let name = "obstacle.png";
    figure(
        &out.join(name),
        "The bell move into a spring-like obstacle under joint admittance",
        &[
            Panel::over_time("joint 1", "q1 [rad]", pos),
            Panel::over_time(
                "contact torque about joint 1 (estimated from the base sensor)",
                "tau_ext [N·m]",
                tau,
            ),
        ],
        1,
    )?;
    page.sections.push(Section {
        title: "Trajectory with an obstacle (Fig. 4.19-4.22)".into(),
        figure: name.into(),
        thesis: "Fig. 4.19-4.22: the arm meets an obstacle that behaves as a spring, the same for all \
                 four (K, M); the stiffness sets how hard the arm keeps to its trajectory, the inertia its \
                 \"overshoot\" into the obstacle. No force or deflection is compared with a prediction."
            .into(),
        body: format!(
            "`examples/report/obstacle_bell.toml` (joint admittance following the thesis' bell move, \
             eq. 4.2, into a plane of `sim.obstacles`); variations `controller.stiffness`, \
             `controller.mass`. The prediction is the admittance spring and the obstacle in series, \
             solved exactly for the geometry: K (q1 - q_ref) = tau_wall(q1), q_ref the bell's top.\n\n{table}"
        ),
        key: obs_key,
        thesis_key: "overshoot into the obstacle shown, no prediction".into(),
    });
    Ok(())
}

/// The largest distance of the points from their least-squares parabola: what is left of
/// a slow approach (a heavy arm coming back to the obstacle) is oscillation.
fn oscillation(points: &[(f64, f64)]) -> f64 {
    let t0 = points.first().map_or(0.0, |p| p.0);
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut aty = nalgebra::Vector3::<f64>::zeros();
    for &(t, y) in points {
        let x = t - t0;
        let a = nalgebra::Vector3::new(1.0, x, x * x);
        ata += a * a.transpose();
        aty += a * y;
    }
    let Some(c) = ata.cholesky().map(|c| c.solve(&aty)) else { return f64::INFINITY };
    points
        .iter()
        .map(|&(t, y)| (y - c[0] - c[1] * (t - t0) - c[2] * (t - t0).powi(2)).abs())
        .fold(0.0, f64::max)
}

/// The thesis' bell (eq. 4.2, [`Bell::thesis`]) on joint 1 from `q0` at the time of `x`
/// since `t0`.
fn bell(q0: f64, x: &TelemetrySample, t0: f64) -> f64 {
    Bell::<2>::thesis([q0, 0.0]).at(secs(x) - t0).q[0]
}

/// The impedance controller the thesis could not make work: the same push, stable.
fn impedance(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let mut stiffness = vec![300.0, 1000.0];
    if runner.quick {
        stiffness.truncate(1);
    }
    let mut table = String::from(
        "| K | deflection at the end of the hold | F/K | friction band | overshoot |\n|---|---|---|---|---|\n",
    );
    // Joint 1's Coulomb friction seen at the tool (not compensated: impedance has no
    // position loop to hide it): the balance may stop anywhere within it.
    let chain = models::lab_2dof();
    let mut lines = Vec::new();
    let mut imp = Vec::new();
    for (k_idx, k) in stiffness.iter().enumerate() {
        let label = format!("K={k} N/m");
        let r = runner.run(
            "impedance_push.toml",
            &format!("impedance_k{k}"),
            &label,
            &[("controller.impedance_stiffness", float(*k))],
        )?;
        let (t_push, hold, f) = push_of(&r.config)?;
        let (s, t0) = r.running(0)?;
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let p0 = tool([s[0].q[0], s[0].q[1]]);
        let dir = f.normalize();
        let d: Vec<f64> = s.iter().map(|x| dir.dot(&(tool([x.q[0], x.q[1]]) - p0))).collect();
        let settled =
            mean((0..s.len()).filter(|&i| t[i] > t_push + hold - 0.5 && t[i] < t_push + hold).map(|i| d[i]));
        let (overshoot, _) = step_metrics(&t, &d, t_push, t_push + hold, settled);
        imp.push(format!("{:.1} %", 100.0 * (1.0 - settled * k / f.norm())));
        let lever = tool([s[0].q[0], s[0].q[1]]).xy().norm();
        let fc = chain.joints()[0].friction.coulomb / lever;
        let _ = writeln!(
            table,
            "| {k} N/m | {:.2} mm | {:.2} mm | {:.2}-{:.2} mm | {:.1} % |",
            1e3 * settled,
            1e3 * f.norm() / k,
            1e3 * (f.norm() - fc) / k,
            1e3 * (f.norm() + fc) / k,
            100.0 * overshoot
        );
        lines.push(Line::run(
            k_idx,
            &label,
            thin(t.iter().copied().zip(d.iter().map(|v| 1e3 * v)).collect(), 3000),
        ));
        lines.push(Line {
            width: 1,
            ..Line::run(
                k_idx,
                format!("{label}: F/K"),
                vec![(t_push, 1e3 * f.norm() / k), (t_push + hold, 1e3 * f.norm() / k)],
            )
        });
    }
    // The bell move into the stiff obstacle under impedance: the impedance spring (at the
    // tool, towards the bell's top) and the obstacle in series, anywhere within joint 1's
    // Coulomb friction of that balance.
    let k_imp = 300.0;
    let r =
        runner.run("impedance_obstacle.toml", "impedance_obstacle", "impedance into the obstacle", &[])?;
    let (s, t0) = r.running(0)?;
    let wall = Wall::of(&r.config)?;
    let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
    let (q0, q2) = (s[0].q_cmd[0], s[0].q[1]);
    let q_ref = q0 + core::f64::consts::FRAC_PI_2;
    let spring = |q: f64| torque_z([q, q2], &((tool([q_ref, q2]) - tool([q, q2])) * k_imp));
    let fc = chain.joints()[0].friction.coulomb;
    let solve = |bias: f64| {
        series_equilibrium(q_ref, q2, spring, &wall, bias)
            .map(|(_, tau)| tau)
            .ok_or_else(|| anyhow!("the obstacle does not meet the bell's reference"))
    };
    let (ptau, lo, hi) = (solve(0.0)?, solve(fc)?, solve(-fc)?);
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    let plateau = || (0..s.len()).filter(|&i| (t[i] - 15.0).abs() < 1.0);
    let measured = mean(plateau().map(|i| s[i].wrench_ext[5]));
    let _ = write!(
        table,
        "\nThe bell move into the obstacle (`examples/report/impedance_obstacle.toml`, the obstacle \
         {:.0} N/m): the contact torque about joint 1 at the bell's top, the springs in series, and \
         the band joint 1's Coulomb friction ({fc} N·m) leaves around that balance.\n\n\
         | run | contact torque | springs in series | band from | band to |\n|---|---|---|---|---|\n\
         | into the obstacle, K={k_imp} N/m | {measured:.3} N·m | {ptau:.3} N·m | {lo:.3} N·m | {hi:.3} N·m |\n",
        wall.stiffness
    );
    let contact = vec![
        Line::run(
            0,
            "estimated from the base sensor",
            thin(t.iter().copied().zip(s.iter().map(|x| x.wrench_ext[5])).collect(), 3000),
        ),
        Line::reference("springs in series", vec![(13.0, ptau), (17.0, ptau)]),
        Line::reference(
            "within the friction",
            vec![(13.0, lo), (17.0, lo), (17.0, hi), (13.0, hi), (13.0, lo)],
        ),
    ];
    let imp_key = format!(
        "stable; the deflection at {} N/m short of F/K by {}, within the drives' friction; into the \
         obstacle {measured:.2} N·m against {ptau:.2} N·m for the springs in series (friction band {lo:.2} to {hi:.2})",
        stiffness.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", "),
        imp.join(", ")
    );
    let name = "impedance.png";
    figure(
        &out.join(name),
        "Cartesian impedance: a push, and the bell into a stiff obstacle",
        &[
            Panel::over_time("tool displacement along the push", "d [mm]", lines),
            Panel::over_time(
                "the bell into the obstacle: contact torque about joint 1",
                "tau_ext [N·m]",
                contact,
            ),
        ],
        1,
    )?;
    page.sections.push(Section {
        title: "Impedance control, stable".into(),
        figure: name.into(),
        thesis: "The thesis' impedance controller did not work: it was never shown stable on the arm.".into(),
        body: format!(
            "`examples/report/impedance_push.toml`; variation `controller.impedance_stiffness`; and \
             `examples/report/impedance_obstacle.toml`, the obstacle experiment under impedance. \
             Why the thesis' version failed and this one holds: its law took the commanded motion \
             for the measured one and had no model of the drives (torque to volts), so the torque \
             it asked for was not the torque the joints got; here the law closes on the measured \
             joints through the SC-610 drive model, with the harmonic drives' friction the only \
             force it does not see (docs/ARCHITECTURE.md). The deflection ends within that \
             friction (joint 1's Coulomb friction at the tool's lever) of F/K, and creeps towards \
             F/K as the drives' friction lets it.\n\n{table}"
        ),
        key: imp_key,
        thesis_key: "did not work".into(),
    });
    Ok(())
}

/// The JR3 filter stage study (thesis future work): for each stage F0-F6, the joint
/// admittance step (K = 3, M = 0.5), the estimated force in free motion with and without
/// the delay-consistent estimate, and the smallest virtual mass that stays stable at K = 3.
fn filter_study(runner: &mut Runner, out: &Path, page: &mut Page) -> Result<()> {
    let stages: Vec<usize> = if runner.quick { vec![2] } else { (0..7).collect() };
    let mut table = String::from(
        "| stage | cut-off | step overshoot | 2 % settling | free-motion force rms | rms, delay-consistent | peak | peak, delay-consistent | smallest stable M at K = 3 |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    let (mut steps, mut plain, mut matched, mut lightest) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut gains, mut masses) = (Vec::new(), Vec::new());
    for (i, &k) in stages.iter().enumerate() {
        let stage = FilterStage::ALL[k].name();
        let filter = ("sensor.filter", toml::Value::String(stage.to_owned()));
        let r = runner.run(
            "joint_admittance.toml",
            &format!("filter_{stage}"),
            stage,
            std::slice::from_ref(&filter),
        )?;
        let (t_push, hold, _) = push_of(&r.config)?;
        let (s, t0) = r.running(0)?;
        let t: Vec<f64> = s.iter().map(|x| secs(x) - t0).collect();
        let q_ref = s[0].q_cmd[0];
        let dq: Vec<f64> = s.iter().map(|x| x.q[0] - q_ref).collect();
        let settled =
            mean((0..s.len()).filter(|&j| t[j] > t_push + hold - 0.5 && t[j] < t_push + hold).map(|j| dq[j]));
        let (overshoot, settle) = step_metrics(&t, &dq, t_push, t_push + hold, settled);
        steps.push(Line::run(i, stage, thin(t.iter().copied().zip(dq.iter().copied()).collect(), 3000)));
        // Free motion: the bell move with nothing touching the arm, the estimate all error.
        let mut free = [(0.0, 0.0); 2];
        for (m, on) in [false, true].into_iter().enumerate() {
            let name = format!("free_{stage}{}", if on { "_dc" } else { "" });
            let r = runner.run(
                "free_motion.toml",
                &name,
                stage,
                &[
                    filter.clone(),
                    (
                        "sensor.delay_consistent",
                        toml::Value::String(if on { "on" } else { "off" }.to_owned()),
                    ),
                ],
            )?;
            let (s, _) = r.running(0)?;
            let norm = |x: &TelemetrySample| Vec3::from(x.tool_force).norm();
            free[m] = (rms(s.iter().map(norm)), s.iter().map(norm).fold(0.0, f64::max));
        }
        gains.push(format!("{stage} {:.1}x", free[0].0 / free[1].0));
        plain.push((k as f64, free[0].0.log10()));
        matched.push((k as f64, free[1].0.log10()));
        let m_min = lightest_stable(runner, stage)?;
        masses.push(format!("{stage} {m_min}"));
        if let Lightest::At(m) = m_min {
            lightest.push((k as f64, m.log10()));
        }
        let _ = writeln!(
            table,
            "| {stage} | {} | {:.1} % | {:.2} s | {:.4} N | {:.4} N | {:.3} N | {:.3} N | {m_min} kg·m² |",
            cutoff(FilterStage::ALL[k]),
            100.0 * overshoot,
            settle,
            free[0].0,
            free[1].0,
            free[0].1,
            free[1].1,
        );
    }
    let filter_key = format!(
        "free-motion force rms, model as it is / delay-consistent: {}; lightest stable M in contact (kg·m²): {}",
        gains.join(", "),
        masses.join(", ")
    );
    let name = "filter_study.png";
    figure(
        &out.join(name),
        "JR3 filter stages F0-F6 in the loop",
        &[
            Panel::over_time("joint admittance step, K=3 M=0.5", "q1 - q_ref [rad]", steps),
            Panel::new(
                "free motion (the bell move): estimated force rms",
                "stage k (Fk)",
                "log10 of |F| rms [N]",
                vec![
                    Line::run(0, "model subtracted as it is", plain),
                    Line::run(1, "delay-consistent", matched),
                ],
            ),
            Panel::new(
                "smallest virtual mass stable at K = 3",
                "stage k (Fk)",
                "log10 of M [kg·m²]",
                vec![Line::run(2, "bisection on kraken-ctl runs", lightest)],
            ),
        ],
        1,
    )?;
    page.sections.push(Section {
        title: "The JR3 filter stage (thesis future work)".into(),
        figure: name.into(),
        thesis: "The thesis read one filter stage and left the choice among F0-F6 (Table 3.1: cut-offs \
                 500 to 0.49 Hz, delay about one over the cut-off) to future work."
            .into(),
        body: format!(
            "`examples/report/joint_admittance.toml` (the step; K = 3 N·m/rad, M = 0.5 kg·m²) and \
             `examples/report/free_motion.toml` (the bell move in position mode, nothing touching \
             the arm: the estimated force is all error), each with `sensor.filter` = the stage and \
             `sensor.delay_consistent` off and on (the model's predicted wrench through the same \
             stages before it is subtracted, `crates/control/src/delay.rs`). The smallest stable M \
             bisects `controller.mass` at `controller.stiffness = 3` on \
             `examples/report/contact_stability.toml` (the bell move into an obstacle ten times \
             stiffer than the admittance: the delay limits how light the arm can feel in contact; \
             stable is no fault and no oscillation: joint 1 within 20 mrad of its least-squares \
             parabola over the bell's flat top); the configuration's floor is 0.01. The \
             simulated JR3 runs the card's cascade at 8 kHz.\n\n{table}"
        ),
        key: filter_key,
        thesis_key: "future work".into(),
    });
    Ok(())
}

/// The lightest stable virtual mass of a stage (kg·m²).
#[derive(Clone, Copy, Debug)]
enum Lightest {
    /// Even the configuration's floor is stable.
    Floor(f64),
    /// Found by bisection.
    At(f64),
    /// Not even the heaviest tried is.
    Above(f64),
}

impl std::fmt::Display for Lightest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Floor(m) => write!(f, "<= {m:.3}"),
            Self::At(m) => write!(f, "{m:.3}"),
            Self::Above(m) => write!(f, "unstable at {m:.3}"),
        }
    }
}

/// A stage's cut-off as the table shows it.
fn cutoff(stage: FilterStage) -> String {
    match stage {
        FilterStage::F0 => "8 kHz (raw)".to_owned(),
        s => format!("{:.2} Hz", s.cutoff_hz()),
    }
}

/// The smallest `controller.mass` (kg·m²) for which the bell move into the stiff obstacle
/// of `contact_stability.toml` under joint admittance at K = 3 through `stage` is stable
/// (no fault, and no oscillation over the bell's top: joint 1 within 20 mrad of its
/// least-squares parabola over 15.5-17.5 s), by bisection on a log scale in [0.01, 50].
fn lightest_stable(runner: &mut Runner, stage: &str) -> Result<Lightest> {
    let stable = |runner: &mut Runner, m: f64| -> Result<bool> {
        let overrides = [
            ("sensor.filter", toml::Value::String(stage.to_owned())),
            ("controller.stiffness", float(3.0)),
            ("controller.mass", float(m)),
        ];
        let r = runner.run("contact_stability.toml", &format!("mass_{stage}_{m:.4}"), stage, &overrides)?;
        if r.samples.iter().any(|x| x.faults != 0) {
            return Ok(false);
        }
        let Ok((s, t0)) = r.running(0) else { return Ok(false) };
        // Over the bell's flat top, joint 1 less its slow drift (a heavy arm that bounced
        // off the obstacle comes back slowly): what is left is oscillation.
        let top: Vec<(f64, f64)> =
            s.iter().map(|x| (secs(x) - t0, x.q[0])).filter(|(t, _)| (15.5..17.5).contains(t)).collect();
        Ok(top.len() > 10 && oscillation(&top) < 0.02)
    };
    let (mut lo, mut hi) = (0.01f64, 50.0f64);
    if stable(runner, lo)? {
        return Ok(Lightest::Floor(lo));
    }
    if !stable(runner, hi)? {
        return Ok(Lightest::Above(hi));
    }
    let iterations = if runner.quick { 1 } else { 8 };
    for _ in 0..iterations {
        let mid = (lo * hi).sqrt();
        if stable(runner, mid)? { hi = mid } else { lo = mid }
    }
    Ok(Lightest::At(hi))
}
