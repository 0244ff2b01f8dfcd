//! `host-cli record OUT.mcap`: a separate process recording the live telemetry of a running
//! kraken-ctl into the same MCAP format kraken-ctl writes itself.

use crate::common::{BASE_FRAME, Context, SENSOR_FRAME};
use anyhow::{Context as _, Result, bail};
use kraken_telemetry::ipc::TelemetrySubscriber;
use kraken_telemetry::log::{LogMeta, LogWriter};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// `record` options.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// MCAP file to write.
    out: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_parser = crate::common::parse_seconds)]
    duration: Option<Duration>,
    /// Joint names, comma separated (default: joint1, joint2, ...).
    #[arg(long, value_delimiter = ',')]
    joints: Vec<String>,
}

/// Record until the duration ends, Ctrl-C, or the publisher goes away.
pub(crate) fn run(ctx: &Context, args: &Args) -> Result<ExitCode> {
    let stop = crate::common::stop_on_signals()?;
    // A deep queue: the recorder drains it every few milliseconds and must lose nothing.
    let mut sub =
        TelemetrySubscriber::with_buffer(&ctx.instance, 512).context("cannot subscribe to kraken-ctl")?;
    let Some(first) = crate::common::first_sample(ctx, &mut sub, Some(&stop))? else {
        bail!("interrupted before kraken-ctl '{}' published anything; nothing recorded", ctx.instance);
    };
    let dof = first.joints();
    let joint_names = if args.joints.is_empty() {
        (1..=dof).map(|i| format!("joint{i}")).collect()
    } else if args.joints.len() == dof {
        args.joints.clone()
    } else {
        bail!("--joints: {} names for a {dof}-joint arm", args.joints.len());
    };
    let meta = LogMeta {
        joint_names,
        base_frame: BASE_FRAME.into(),
        sensor_frame: SENSOR_FRAME.into(),
        model: format!("recorded by host-cli from instance {}", ctx.instance),
    };
    let (writer, mut producer) = LogWriter::create(&args.out, meta, 16_384)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    producer.push(&first);
    let (mut last_cycle, mut gaps) = (first.cycle, 0u64);
    let start = Instant::now();
    let mut quiet_since = Instant::now();
    while !stop.load(Ordering::Relaxed) && args.duration.is_none_or(|d| start.elapsed() < d) {
        let n = sub.receive_all(|s| {
            gaps += s.cycle.saturating_sub(last_cycle + 1);
            last_cycle = s.cycle;
            producer.push(s);
        })?;
        if n > 0 {
            quiet_since = Instant::now();
        } else if quiet_since.elapsed() > ctx.timeout.max(Duration::from_secs(1)) {
            eprintln!("host-cli: kraken-ctl stopped publishing; closing the log");
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let dropped = producer.dropped();
    let stats = writer.finish().with_context(|| format!("finishing {}", args.out.display()))?;
    outln!(
        "recorded {} samples to {} ({} lost on the way, {} dropped by the writer)",
        stats.samples,
        args.out.display(),
        gaps,
        dropped
    )?;
    Ok(ExitCode::SUCCESS)
}
