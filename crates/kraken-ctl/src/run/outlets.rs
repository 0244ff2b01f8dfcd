//! Where the loop's samples go: the MCAP log and the relay thread.
//!
//! The log carries what draws the arm; the relay thread sends telemetry out and takes
//! operator commands in.

use super::operator::describe;
use super::{RunOptions, Summary};
use crate::config::Config;
use anyhow::{Context, Result};
use kraken_dynamics::urdf::UrdfOptions;
use kraken_dynamics::{Chain, models};
use kraken_formats::truth::TruthFile;
use kraken_telemetry::ipc::{CommandKind, LoopLink, Relay};
use kraken_telemetry::log::{LogMeta, LogProducer, LogWriter, RobotDescription};
use std::path::{Path, PathBuf};

/// Where the loop's samples go: the MCAP log (its writer thread and the ring to it) and the
/// relay thread (telemetry out, operator commands in).
pub(super) struct Outlets {
    log_path: PathBuf,
    writer: LogWriter,
    pub(super) log: LogProducer,
    relay: Relay,
    pub(super) link: LoopLink,
}

impl Outlets {
    /// Create the log (`--log`, else `log.path`) for the arm `chain` and start the relay.
    ///
    /// # Errors
    /// The log cannot be created or the iceoryx2 services cannot be opened, naming which.
    pub(super) fn open<const N: usize>(
        cfg: &Config,
        opts: &RunOptions,
        what: &str,
        chain: &Chain<N>,
    ) -> Result<Self> {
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

    /// Write what the simulated arm really is beside the log: `run.mcap` gets
    /// `run.truth.json` (`kraken-truth/1`), for tools to compare with; the controller
    /// never reads it.
    ///
    /// # Errors
    /// The file cannot be written, naming it.
    pub(super) fn write_truth(&self, truth: &TruthFile) -> Result<()> {
        let path = truth_path(&self.log_path);
        truth.save(&path).with_context(|| format!("the simulated arm's truth {}", path.display()))
    }

    /// Stop the relay, finish the log, and note what each did in `summary` (a log that
    /// failed too: the summary is printed all the same, `Summary::log_error` says why).
    pub(super) fn finish(self, summary: &mut Summary) {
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

/// The truth sidecar of the log `log`: its extension replaced by `truth.json`.
pub(crate) fn truth_path(log: &Path) -> PathBuf {
    log.with_extension("truth.json")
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
