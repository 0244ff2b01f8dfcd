//! `host-cli foxglove`: a Foxglove WebSocket server (`foxglove.sdk.v1`) that relays the
//! live telemetry of a running kraken-ctl, so the topside operator plots it in Foxglove over
//! the tether (*Open connection* -> *Foxglove WebSocket* -> the printed `ws://` URL).
//!
//! ```text
//! kraken-ctl --iceoryx2--> host-cli foxglove --WebSocket (JSON)--> Foxglove app(s)
//! ```
//!
//! # Channels
//!
//! The topics, their message fields and their frames are those of the MCAP log
//! (docs/telemetry-format.md), so one Foxglove layout serves the live view and a recorded
//! log: `/joint_states.position[0]`, `/base_wrench.wrench.force.z`,
//! `/kraken/cycle.compute_ns` plot the same either way.
//!
//! | topic | schema name | content |
//! |---|---|---|
//! | `/joint_states` | `sensor_msgs/msg/JointState` | `name`, `position` = q, `velocity` = qd, `effort` = commanded torque |
//! | `/joint_commands` | `sensor_msgs/msg/JointState` | `name`, `position` = q_cmd, `velocity` empty, `effort` = commanded torque |
//! | `/base_wrench` | `geometry_msgs/msg/WrenchStamped` | raw sensor reading, `frame_id` = sensor frame |
//! | `/external_wrench` | `geometry_msgs/msg/WrenchStamped` | estimated external wrench, `frame_id` = base frame |
//! | `/kraken/cycle` | `kraken_msgs/msg/Cycle` | the log's cycle fields plus `phase_name`, `mode_name`, `fault_names` |
//! | `/kraken/contact` | `visualization_msgs/msg/Marker` | the located contact as the log draws it: an ADD arrow `[point - 0.01 m/N * force, point]`, frame base; a DELETE when none is located |
//!
//! Messages are JSON (`encoding: json`) described by a JSON Schema (`schemaEncoding:
//! jsonschema`): Foxglove's well-known schemas have no wrench and would give joint states
//! another shape than the log's, while JSON keeps the log's field names and adds the
//! readable names of phase, mode and faults. JSON has no NaN or infinity: a non-finite
//! value arrives as `null` (the `not finite` fault names it). The 3D panel draws
//! `/kraken/contact` by its schema name, from JSON as from the log's CDR; a contact with a
//! non-finite point or force is not drawn.
//!
//! Each message's log time and `header.stamp` are the sample's `time_ns` (the controller's
//! monotonic clock since it started, as in the log), so Foxglove shows the time near
//! 1970-01-01 plus the controller's uptime.
//!
//! # Rate
//!
//! `--rate HZ` (default 100) relays at most about `HZ` samples per second of controller
//! time: the first sample at or after each tick of a `1/HZ` grid, not an average (a spike
//! shows at its true height or not at all). `--rate 0` relays every sample (500 Hz). A
//! sample is about 2 kB of JSON for 2 joints (2.8 kB for 7; the contact marker is 0.4 to
//! 0.6 kB of it): 0.2 MB/s per connected app at 100 Hz, 1 MB/s at 500 Hz. Channels nobody
//! subscribes to are not encoded.
//!
//! # Lifetime
//!
//! No telemetry within `--timeout`: an error, exit 1, before any port is opened. When
//! kraken-ctl stops publishing while the server runs, the relay says so, keeps the server
//! and the connected apps, and goes on relaying when a kraken-ctl publishes again on the
//! instance. Ctrl-C or SIGTERM stops the server and exits 0.

mod messages;
mod relay;
mod schemas;
mod status;

use crate::common::Context;
use ::foxglove::{WebSocketServer, WebSocketServerHandle};
use anyhow::{Context as _, Result, bail};
use relay::{Channels, Decimator, Forwarder, Latched};
use status::{Liveness, StatusLine, status};
use std::io::{IsTerminal as _, Write};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// `foxglove` options.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Address to listen on (0.0.0.0: every interface, e.g. the tether's).
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// TCP port to listen on (0: any free port; the URL printed names it).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Samples relayed per second of controller time, 0.1 to 10000; 0 relays every sample.
    #[arg(long, default_value_t = 100.0, value_parser = parse_rate)]
    rate: f64,
    /// Joint names, comma separated (default: the model's, else joint1, joint2, ...).
    #[arg(long, value_delimiter = ',')]
    joints: Vec<String>,
    #[command(flatten)]
    robot: crate::common::RobotArgs,
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(hz) if hz == 0.0 || (0.1..=10_000.0).contains(&hz) => Ok(hz),
        _ => Err(format!("{s} is not a rate in 0.1..=10000 Hz (or 0 for every sample)")),
    }
}

/// Serve until Ctrl-C / SIGTERM.
pub(crate) fn run(ctx: &Context, args: &Args) -> Result<ExitCode> {
    let stop = crate::common::stop_on_signals()?;
    // A model that does not load is refused before anything waits for telemetry.
    let robot = args.robot.description()?;
    let mut sub = crate::link::Telemetry::open(ctx, kraken_telemetry::ipc::SUBSCRIBER_BUFFER)?;
    let Some(first) = crate::link::first_sample(ctx, &mut sub, Some(&stop))? else {
        return Ok(ExitCode::SUCCESS);
    };
    if !args.joints.is_empty() && args.joints.len() != first.joints() {
        bail!("--joints: {} names for a {}-joint arm", args.joints.len(), first.joints());
    }
    args.robot.check(robot.as_ref(), first.joints(), &format!("kraken-ctl '{}'", ctx.instance))?;
    let names = crate::common::joint_names(&args.joints, &[], robot.as_ref());
    let runtime = server_runtime()?;
    let fox = ::foxglove::Context::new();
    let (relay, latched) = Channels::new(&fox, names, robot)?;
    let server = start_server(&runtime, ctx, args, &fox, latched)?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "relaying kraken-ctl '{}' to Foxglove at {} ({})",
        ctx.instance,
        url(&args.host, server.port()),
        if args.rate > 0.0 { format!("up to {} samples/s", args.rate) } else { "every sample".to_owned() }
    )?;
    out.flush()?;

    let mut forward = Forwarder { decimate: Decimator::new(args.rate), relay, relayed: 0 };
    forward.offer(&first);
    let mut liveness = Liveness::new(ctx.timeout);
    let mut status_line = StatusLine::new(out.is_terminal());
    while !stop.load(Ordering::Relaxed) {
        let n = sub.receive_all(|s| forward.offer(s))?;
        let now = Instant::now();
        liveness.note(n, now, &ctx.instance, status_line.nl);
        if status_line.due(now) {
            status_line.print(&mut out, &status(forward.relayed, sub.lost(), server.client_count()))?;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let clients = server.client_count();
    server.stop().wait_blocking();
    runtime.shutdown_timeout(Duration::from_secs(1));
    writeln!(out, "{}{}; server stopped", status_line.nl, status(forward.relayed, sub.lost(), clients))?;
    Ok(ExitCode::SUCCESS)
}

/// The server's own runtime: one worker is plenty for a few viewers, and the relay's
/// thread stays free.
///
/// # Errors
/// The runtime cannot start.
fn server_runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("foxglove")
        .enable_all()
        .build()
        .context("cannot start the server's runtime")
}

/// The WebSocket server on `--host`/`--port` for the channels of `fox`, on `runtime`.
///
/// # Errors
/// The address cannot be served, naming the URL.
fn start_server(
    runtime: &tokio::runtime::Runtime,
    ctx: &Context,
    args: &Args,
    fox: &Arc<::foxglove::Context>,
    latched: Option<Arc<Latched>>,
) -> Result<WebSocketServerHandle> {
    let mut server = WebSocketServer::new()
        .name(format!("kraken-ctl '{}' (host-cli foxglove)", ctx.instance))
        .bind(args.host.as_str(), args.port)
        .context(fox);
    if let Some(latched) = latched {
        server = server.listener(latched);
    }
    runtime
        .block_on(server.start())
        .with_context(|| format!("cannot serve on {}", url(&args.host, args.port)))
}

/// The WebSocket URL of `host:port` (IPv6 addresses in brackets).
fn url(host: &str, port: u16) -> String {
    if host.contains(':') && !host.starts_with('[') {
        format!("ws://[{host}]:{port}")
    } else {
        format!("ws://{host}:{port}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_and_rates() {
        assert_eq!(url("127.0.0.1", 8765), "ws://127.0.0.1:8765");
        assert_eq!(url("::1", 9), "ws://[::1]:9");
        assert_eq!(parse_rate("0"), Ok(0.0));
        assert_eq!(parse_rate("250"), Ok(250.0));
        assert!(parse_rate("-1").is_err());
        assert!(parse_rate("0.01").is_err());
        assert!(parse_rate("nan").is_err());
    }
}
