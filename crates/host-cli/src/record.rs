//! `host-cli record OUT.mcap`: a separate process recording the live telemetry of a running
//! kraken-ctl into the same MCAP format kraken-ctl writes itself.

use crate::common::Context;
use crate::link::Telemetry;
use anyhow::{Context as _, Result, bail};
use kraken_telemetry::log::LogWriter;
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
    /// Joint names, comma separated (default: the model's, else joint1, joint2, ...).
    #[arg(long, value_delimiter = ',')]
    joints: Vec<String>,
    #[command(flatten)]
    robot: crate::common::RobotArgs,
}

/// Record until the duration ends, Ctrl-C, or the publisher goes away.
pub(crate) fn run(ctx: &Context, args: &Args) -> Result<ExitCode> {
    let stop = crate::common::stop_on_signals()?;
    // A model that does not load is refused before anything waits for telemetry.
    let robot = args.robot.description()?;
    // A deep queue: the recorder drains it every few milliseconds and must lose nothing.
    let mut sub = Telemetry::open(ctx, 512)?;
    let Some(first) = crate::link::first_sample(ctx, &mut sub, Some(&stop))? else {
        bail!("interrupted before {} published anything; nothing recorded", sub.source(ctx));
    };
    args.robot.check(robot.as_ref(), first.joints(), &sub.source(ctx))?;
    // Over Zenoh the joint states name the joints as kraken-ctl's bridge was told to; a
    // model names its own.
    let joints = crate::common::joint_names(&args.joints, sub.joint_names(), robot.as_ref());
    let mut meta = crate::common::live_meta(
        &joints,
        first.joints(),
        format!("recorded by host-cli from {}", sub.source(ctx)),
    )?;
    meta.robot = robot.map(std::sync::Arc::new);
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
            eprintln!("host-cli: {} stopped publishing; closing the log", sub.source(ctx));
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
    if let Some((incomplete, undecodable)) = sub.losses() {
        outln!(
            "over Zenoh: {incomplete} cycles incomplete (a topic decimated by the bridge's --rate, or lost), {undecodable} messages undecodable"
        )?;
    }
    for line in sub.link_report() {
        outln!("  {line}")?;
    }
    Ok(ExitCode::SUCCESS)
}
