//! The runs of kraken-ctl: an example with overrides, run as fast as possible, its log read back.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, anyhow, bail};
use kraken_telemetry::TelemetrySample;

use super::analysis::secs;

/// Runs the examples through kraken-ctl.
pub(super) struct Runner {
    kraken_ctl: PathBuf,
    scenarios: PathBuf,
    logs: PathBuf,
    /// Short versions: the first variation of each figure only.
    pub(super) quick: bool,
    /// The runs of kraken-ctl so far.
    pub(super) runs: usize,
}

/// One run's log, as telemetry samples, and the configuration it ran.
pub(super) struct Run {
    /// The run's name on figures.
    pub(super) label: String,
    pub(super) samples: Vec<TelemetrySample>,
    pub(super) config: toml::Table,
    pub(super) log: PathBuf,
}

impl Runner {
    /// A runner of `kraken_ctl` on the configurations of `scenarios`, its configurations and
    /// logs written to `logs`.
    pub(super) fn new(kraken_ctl: PathBuf, scenarios: PathBuf, logs: PathBuf, quick: bool) -> Self {
        Self { kraken_ctl, scenarios, logs, quick, runs: 0 }
    }

    /// Run `example` (a file of the scenarios directory) with `overrides` (dotted keys) as
    /// the run `name`: its configuration and log go to the logs directory.
    pub(super) fn run(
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
        self.kraken_ctl_run(&run_cfg, &log)?;
        let contents =
            kraken_telemetry::log::read_log(&log).with_context(|| format!("reading {}", log.display()))?;
        let samples = contents.samples();
        if samples.is_empty() {
            bail!("{}: no samples", log.display());
        }
        Ok(Run { label: label.to_owned(), samples, config, log })
    }

    /// Run kraken-ctl as fast as possible on the configuration `run_cfg`, logging to `log`.
    fn kraken_ctl_run(&mut self, run_cfg: &Path, log: &Path) -> Result<()> {
        let out = Command::new(&self.kraken_ctl)
            .arg("--config")
            .arg(run_cfg)
            .arg("--as-fast-as-possible")
            .arg("--log")
            .arg(log)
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
        Ok(())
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

/// A number as an override's value.
pub(super) fn float(v: f64) -> toml::Value {
    toml::Value::Float(v)
}

/// Phase code of "running" in the log (`kraken_msgs/Cycle.phase`).
const RUNNING: u8 = 3;

impl Run {
    /// The samples of the `k`-th stretch (from 0; negative from the end) of running, and
    /// the time (s) of its first sample.
    pub(super) fn running(&self, k: isize) -> Result<(&[TelemetrySample], f64)> {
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
