//! The local/remote façade the live subcommands use: kraken-ctl's telemetry ([`Telemetry`])
//! and its commands ([`Commander`], [`send`]) over shared memory on this host, or across the
//! tether through a bridge (`--remote`, [`tether`](crate::tether)).

use crate::common::{Context, client_name};
use crate::tether::command::RemoteClient;
use crate::tether::telemetry::RemoteTelemetry;
use anyhow::{Context as _, Result, bail};
use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{CommandClient, CommandReply, OperatorCommand};
use kraken_telemetry::ipc::{TelemetrySubscriber, telemetry_service_name};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// kraken-ctl's telemetry: its shared memory on this host, or a bridge's topics over Zenoh.
pub(crate) enum Telemetry {
    /// On the same host.
    Local(TelemetrySubscriber),
    /// Across the tether (`--remote`).
    Remote(Box<RemoteTelemetry>),
}

impl Telemetry {
    /// Subscribe as `ctx` says: `--remote`'s bridge, else kraken-ctl's shared memory with a
    /// queue of `buffer` samples.
    ///
    /// # Errors
    /// kraken-ctl's service, or the bridge, cannot be reached.
    pub(crate) fn open(ctx: &Context, buffer: usize) -> Result<Self> {
        Ok(match &ctx.remote {
            Some(endpoint) => Self::Remote(Box::new(RemoteTelemetry::connect(
                endpoint,
                ctx.credentials.as_deref(),
                ctx.domain,
            )?)),
            None => Self::Local(
                TelemetrySubscriber::with_buffer(&ctx.instance, buffer)
                    .context("cannot subscribe to kraken-ctl")?,
            ),
        })
    }

    /// The newest sample, dropping older ones.
    ///
    /// # Errors
    /// A broken subscriber.
    pub(crate) fn latest(&mut self) -> Result<Option<TelemetrySample>> {
        match self {
            Self::Local(s) => Ok(s.latest()?),
            Self::Remote(r) => Ok(r.latest()),
        }
    }

    /// Hand every sample that has arrived to `f`, oldest first; how many.
    ///
    /// # Errors
    /// A broken subscriber.
    pub(crate) fn receive_all(&mut self, f: impl FnMut(&TelemetrySample)) -> Result<usize> {
        match self {
            Self::Local(s) => Ok(s.receive_all(f)?),
            Self::Remote(r) => Ok(r.receive_all(f)),
        }
    }

    /// Samples received so far.
    pub(crate) fn received(&self) -> u64 {
        match self {
            Self::Local(s) => s.received(),
            Self::Remote(r) => r.received,
        }
    }

    /// Cycles missing between the samples received.
    pub(crate) fn lost(&self) -> u64 {
        match self {
            Self::Local(s) => s.lost(),
            Self::Remote(r) => r.lost,
        }
    }

    /// Joint names the stream carries (over Zenoh, the joint states' names), if any.
    pub(crate) fn joint_names(&self) -> &[String] {
        match self {
            Self::Local(_) => &[],
            Self::Remote(r) => &r.joint_names,
        }
    }

    /// What was lost on the way that the cycle numbers do not show (over Zenoh: cycles
    /// given up incomplete, messages that did not decode).
    pub(crate) fn losses(&self) -> Option<(u64, u64)> {
        match self {
            Self::Local(_) => None,
            Self::Remote(r) => Some((r.incomplete, r.undecodable)),
        }
    }

    /// Over Zenoh, per topic, what its messages show of the link (count, loss, latency).
    pub(crate) fn link_report(&self) -> Vec<String> {
        match self {
            Self::Local(_) => Vec::new(),
            Self::Remote(r) => r.link_report(),
        }
    }

    /// Where it comes from, for messages.
    pub(crate) fn source(&self, ctx: &Context) -> String {
        match (self, &ctx.remote) {
            (Self::Remote(_), Some(endpoint)) => format!("kraken-ctl '{}' via {endpoint}", ctx.instance),
            _ => format!("kraken-ctl '{}'", ctx.instance),
        }
    }
}

/// Send `cmd`, print `accepted` or `refused: <reason>`, exit 0 or 1.
pub(crate) fn send(ctx: &Context, cmd: &OperatorCommand) -> anyhow::Result<ExitCode> {
    // On this host a stop goes on its own path, which a flood of other commands cannot fill.
    let reply = Commander::for_command(ctx, cmd)?.send(cmd, ctx.timeout)?;
    outln!("{reply}")?;
    Ok(if reply.is_accepted() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// kraken-ctl's first telemetry sample on `sub`, waited for up to `ctx.timeout` (polling
/// every millisecond); `None` when `stop` is raised first (Ctrl-C while waiting).
///
/// # Errors
/// No sample within the timeout, naming the service and the instance; a broken subscriber.
pub(crate) fn first_sample(
    ctx: &Context,
    sub: &mut Telemetry,
    stop: Option<&AtomicBool>,
) -> Result<Option<TelemetrySample>> {
    let waited = std::time::Instant::now();
    loop {
        if let Some(s) = sub.latest()? {
            return Ok(Some(s));
        }
        if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            return Ok(None);
        }
        if waited.elapsed() >= ctx.timeout {
            if let Some(endpoint) = &ctx.remote {
                bail!(
                    "no telemetry from the bridge at {endpoint} within {:.1} s: is `host-cli bridge` running there beside kraken-ctl, on --domain {}?",
                    ctx.timeout.as_secs_f64(),
                    ctx.domain
                );
            }
            bail!(
                "no telemetry on '{}' within {:.1} s: is kraken-ctl running with --instance {}?",
                telemetry_service_name(&ctx.instance),
                ctx.timeout.as_secs_f64(),
                ctx.instance
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Where commands go: kraken-ctl's shared memory on this host, or a bridge over Zenoh.
pub(crate) enum Commander {
    /// On the same host.
    Local(CommandClient),
    /// Across the tether.
    Remote(RemoteClient),
}

impl Commander {
    /// The way to kraken-ctl for `cmd` (a stop takes its own path on the same host).
    ///
    /// # Errors
    /// kraken-ctl's service or the bridge cannot be reached.
    pub(crate) fn for_command(ctx: &Context, cmd: &OperatorCommand) -> Result<Self> {
        Ok(match &ctx.remote {
            Some(endpoint) => {
                Self::Remote(RemoteClient::connect(endpoint, ctx.credentials.as_deref(), &ctx.instance)?)
            }
            None => Self::Local(
                CommandClient::create_for(&ctx.instance, cmd)
                    .context("cannot reach kraken-ctl")?
                    .named(&client_name()),
            ),
        })
    }

    /// Send `cmd` and wait up to `timeout` for kraken-ctl's verdict.
    ///
    /// # Errors
    /// An invalid command; no verdict in time.
    pub(crate) fn send(&mut self, cmd: &OperatorCommand, timeout: Duration) -> Result<CommandReply> {
        match self {
            Self::Local(c) => Ok(c.send(cmd, timeout)?),
            Self::Remote(c) => c.send(cmd, timeout),
        }
    }
}
