//! `host-cli heartbeat`: the operator station's heartbeat. With `[operator] heartbeat =
//! "required"`, kraken-ctl runs a mode only while one arrives within its timeout; this
//! sends it at a fixed rate until stopped (Ctrl-C, SIGTERM) or `--count` beats, and keeps
//! trying through a kraken-ctl restart, saying when the link is lost and when it is back.

use crate::common::{Context, stop_on_signals};
use anyhow::bail;
use kraken_telemetry::ipc::OperatorCommand;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// `host-cli heartbeat` arguments.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Beats per second; at least twice per kraken-ctl's `operator.heartbeat_timeout_s`.
    #[arg(long, default_value = "10")]
    rate_hz: f64,
    /// Stop after this many beats (default: until Ctrl-C).
    #[arg(long)]
    count: Option<u64>,
}

/// Beat until stopped.
pub(crate) fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    if !(args.rate_hz.is_finite() && (0.1..=100.0).contains(&args.rate_hz)) {
        bail!("--rate-hz {}: must be between 0.1 and 100 beats per second", args.rate_hz);
    }
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    // A reply slower than one period is a lost beat: the next one is due. Across the
    // tether a round trip may take longer than a period: wait up to half a second there.
    let wait = if ctx.remote.is_some() {
        period.max(Duration::from_millis(500)).min(ctx.timeout)
    } else {
        period.min(ctx.timeout)
    };
    let stop = stop_on_signals()?;
    let beat = OperatorCommand::heartbeat();
    // Over the tether with --remote: link loss is then a lost heartbeat, and the controller's
    // configured stop follows.
    let mut client = crate::link::Commander::for_command(ctx, &beat)?;
    let (mut sent, mut linked) = (0u64, None);
    let start = Instant::now();
    while !stop.load(Ordering::Relaxed) && args.count.is_none_or(|n| sent < n) {
        let ok = match client.send(&beat, wait) {
            Ok(reply) if reply.is_accepted() => true,
            Ok(reply) => {
                outln!("heartbeat: {reply}")?;
                false
            }
            Err(e) => {
                if linked != Some(false) {
                    outln!("heartbeat: no answer from kraken-ctl {}: {e}", ctx.instance)?;
                }
                false
            }
        };
        if ok && linked != Some(true) {
            outln!("heartbeat: kraken-ctl {} answers, beating at {} Hz", ctx.instance, args.rate_hz)?;
        }
        linked = Some(ok);
        sent += 1;
        // On a fixed schedule from the start, not a period after each reply.
        let next = start + period.mul_f64(sent as f64);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    Ok(if linked == Some(true) { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
