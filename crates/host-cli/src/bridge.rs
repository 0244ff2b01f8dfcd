//! `host-cli bridge`: a running kraken-ctl's telemetry over Zenoh, for a topside computer
//! at the end of the tether (docs/tether.md).
//!
//! It is one more iceoryx2 subscriber beside kraken-ctl (the 500 Hz loop does not know it
//! exists): each sample becomes the log's six messages, CDR-encoded exactly as the MCAP log
//! stores them, published under the key rmw_zenoh gives the topic
//! (`<domain>/<topic>/<DDS type>/<RIHS01 hash>`, `kraken_telemetry::ros2`), each topic at
//! its own rate (`--rate /kraken/cycle=100`; by default every sample). With `--model` also
//! the robot's topics: `/tf` and `/kraken/markers` at `--tf-rate`, and `/robot_description`
//! and `/tf_static` once a second of controller time (volatile, as every topic of the
//! bridge: a late ROS 2 subscriber has them within a second; one asking for
//! transient-local durability does not match).

use crate::common::Context;
use crate::link::Telemetry;
use crate::tether::command::{command_key, serve_commands};
use crate::tether::session::{Access, zenoh_config};
use crate::tether::unix_time_ns;
use anyhow::{Result, anyhow, bail};
use kraken_telemetry::log::{ROBOT_TOPICS, RobotDescription, SAMPLE_TOPICS, TfClock, encode_sample};
use kraken_telemetry::ros2;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// `bridge` options.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Zenoh endpoints to listen on (a topside client connects here).
    #[arg(long, default_value = "tcp/0.0.0.0:7447")]
    listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router, or the topside computer).
    #[arg(long)]
    connect: Vec<String>,
    /// A topic's rate, `TOPIC=HZ` (repeatable; e.g. `/kraken/cycle=100` for a display):
    /// at most one message per `1/HZ` of controller time; default every sample.
    #[arg(long = "rate", value_parser = parse_rate)]
    rates: Vec<(String, f64)>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_parser = crate::common::parse_seconds)]
    duration: Option<Duration>,
    /// Joint names, comma separated (default: joint1, joint2, ...).
    #[arg(long, value_delimiter = ',')]
    joints: Vec<String>,
    /// Zenoh's user/password dictionary (`user:password` per line, mode 600): every link
    /// that comes in must log in as one of its users.
    #[arg(long, value_name = "FILE")]
    users: Option<std::path::PathBuf>,
    /// The user of --users whose operator commands the bridge passes to kraken-ctl; no one
    /// else's reach it. Without it the bridge serves telemetry only.
    #[arg(long, value_name = "USER", requires = "users")]
    operator: Option<String>,
    #[command(flatten)]
    robot: crate::common::RobotArgs,
}

/// Controller time between two publications of `/robot_description` and `/tf_static`.
const LATCHED_PERIOD_NS: u64 = 1_000_000_000;

/// `TOPIC=HZ`, a topic of the log and a positive finite rate.
fn parse_rate(s: &str) -> Result<(String, f64), String> {
    let (topic, hz) = s.split_once('=').ok_or_else(|| format!("{s:?}: expected TOPIC=HZ"))?;
    if !SAMPLE_TOPICS.iter().any(|(t, _)| *t == topic) {
        let known: Vec<&str> = SAMPLE_TOPICS.iter().map(|(t, _)| *t).collect();
        return Err(format!("{topic:?} is not a topic of the telemetry ({})", known.join(", ")));
    }
    match hz.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok((topic.to_owned(), v)),
        _ => Err(format!("{hz:?}: the rate must be a positive number of Hz")),
    }
}

/// Bridge until the duration ends, Ctrl-C, or kraken-ctl stops publishing.
pub(crate) fn run(ctx: &Context, args: &Args) -> Result<ExitCode> {
    let stop = crate::common::stop_on_signals()?;
    let access = Access {
        users: args.users.clone(),
        operator: args.operator.clone(),
        credentials: ctx.credentials.clone(),
    };
    let session = zenoh::open(zenoh_config("peer", &args.listen, &args.connect, &access)?)
        .wait()
        .map_err(|e| anyhow!("cannot open the Zenoh session on {:?}: {e}", args.listen))?;
    // Commands are served on their own thread: a verdict kraken-ctl takes a while to give
    // does not hold up the telemetry.
    let commands = match &args.operator {
        Some(_) => Some(serve_commands(&session, &ctx.instance, Arc::clone(&stop))?),
        None => None,
    };
    // The ROS 2 graph: the bridge is node `kraken_bridge`, one publisher per topic, each
    // announced by its liveliness token (as rmw_zenoh announces its own).
    let node = ros2::Node {
        domain_id: ctx.domain,
        zid: session.zid().to_string(),
        id: 0,
        namespace: "/".into(),
        name: "kraken_bridge".into(),
    };
    let mut tokens = vec![declare_token(&session, ros2::node_token(&node))?];
    let mut publishers = Vec::new();
    let mut gids = Vec::new();
    let mut periods = Vec::new();
    for (entity, (topic, ty)) in (1..).zip(SAMPLE_TOPICS) {
        let (publisher, gid, token) = declare_topic(&session, &node, ctx.domain, entity, topic, ty)?;
        publishers.push(publisher);
        gids.push(gid);
        tokens.push(token);
        let hz = args.rates.iter().rev().find(|(t, _)| t == topic).map(|(_, hz)| *hz);
        periods.push(hz.map_or(0, |hz| (1e9 / hz) as u64));
    }
    let robot = args.robot.description()?;
    let mut robot_publishers = Vec::new();
    let mut robot_gids = Vec::new();
    if robot.is_some() {
        for (entity, (topic, ty)) in (1 + SAMPLE_TOPICS.len() as u32..).zip(ROBOT_TOPICS) {
            let (publisher, gid, token) = declare_topic(&session, &node, ctx.domain, entity, topic, ty)?;
            robot_publishers.push(publisher);
            robot_gids.push(gid);
            tokens.push(token);
        }
    }
    let mut sub = Telemetry::open(ctx, 512)?;
    let Some(first) = crate::link::first_sample(ctx, &mut sub, Some(&stop))? else {
        bail!("interrupted before kraken-ctl '{}' published anything; nothing bridged", ctx.instance);
    };
    args.robot.check(robot.as_ref(), first.joints(), &format!("kraken-ctl '{}'", ctx.instance))?;
    let joints = crate::common::joint_names(&args.joints, &[], robot.as_ref());
    let meta = crate::common::live_meta(&joints, first.joints(), String::new())?;
    let mut robot = robot.map(|r| RobotTopics {
        latched: TfClock::new(LATCHED_PERIOD_NS),
        tf: TfClock::new(r.tf_period_ns()),
        robot: r,
        publishers: robot_publishers,
        gids: robot_gids,
        sequence: [0; ROBOT_TOPICS.len()],
    });
    outln!(
        "bridging kraken-ctl '{}' to Zenoh (listening on {}), domain {}; {}",
        ctx.instance,
        args.listen.join(", "),
        ctx.domain,
        match (&args.operator, &args.users) {
            (Some(op), _) => format!("commands from {op} on {}", command_key(&ctx.instance)),
            (None, Some(_)) => "telemetry only, to logged-in users (no --operator)".to_owned(),
            (None, None) => "telemetry only (no --users, no --operator)".to_owned(),
        }
    )?;
    let mut buf = Vec::new();
    // Each topic's next due stamp: it advances by the period (not from the last sent
    // stamp, which the loop's jitter would stretch), so the average rate is the one asked.
    let mut next_due: Vec<Option<u64>> = vec![None; SAMPLE_TOPICS.len()];
    // Each publisher's count of messages, rmw_zenoh's sequence number (from 1).
    let mut sequence = [0i64; SAMPLE_TOPICS.len()];
    let (mut samples, mut sent, mut failed) = (0u64, 0u64, 0u64);
    let mut publish = |s: &kraken_telemetry::TelemetrySample| {
        samples += 1;
        // A failed put is counted (and reported at the end), not an error that stops the rest.
        let Ok(()) = encode_sample(s, &meta, &mut buf, |i, bytes| -> Result<(), std::convert::Infallible> {
            let t = s.time_ns;
            if next_due[i].is_none_or(|due| t >= due) {
                // After a pause (no samples for a while) the schedule restarts from now.
                let due = next_due[i].map_or(t, |d| d + periods[i]);
                next_due[i] = Some(if due <= t { t + periods[i] } else { due });
                sequence[i] += 1;
                let attachment = ros2::Attachment {
                    sequence_number: sequence[i],
                    source_timestamp_ns: unix_time_ns(),
                    source_gid: gids[i],
                };
                match publishers[i].put(bytes.to_vec()).attachment(attachment.encode().to_vec()).wait() {
                    Ok(()) => sent += 1,
                    Err(_) => failed += 1,
                }
            }
            Ok(())
        });
        if let Some(r) = &mut robot {
            let (ok, bad) = r.publish(s, &mut buf);
            (sent, failed) = (sent + ok, failed + bad);
        }
    };
    publish(&first);
    let start = Instant::now();
    let mut quiet_since = Instant::now();
    while !stop.load(Ordering::Relaxed) && args.duration.is_none_or(|d| start.elapsed() < d) {
        let n = sub.receive_all(&mut publish)?;
        if n > 0 {
            quiet_since = Instant::now();
        } else if quiet_since.elapsed() > ctx.timeout.max(Duration::from_secs(1)) {
            eprintln!("host-cli: kraken-ctl stopped publishing; the bridge ends");
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(publishers);
    drop(tokens);
    stop.store(true, Ordering::Relaxed);
    let answered =
        commands.map(|t| t.join().map_err(|_| anyhow!("the command thread panicked"))).transpose()?;
    session.close().wait().map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    outln!("bridged {samples} samples: {sent} messages published, {failed} failed")?;
    if let Some((served, repeats)) = answered {
        outln!("answered {served} command requests ({repeats} repeats answered without sending again)")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The robot's topics over Zenoh: their publishers and clocks.
struct RobotTopics {
    robot: RobotDescription,
    /// `/robot_description` and `/tf_static`, once a second.
    latched: TfClock,
    /// `/tf` and `/kraken/markers`.
    tf: TfClock,
    /// Of [`ROBOT_TOPICS`], in order.
    publishers: Vec<zenoh::pubsub::Publisher<'static>>,
    gids: Vec<[u8; 16]>,
    sequence: [i64; ROBOT_TOPICS.len()],
}

impl RobotTopics {
    /// The robot's messages due at sample `s`; how many were published and how many failed.
    fn publish(&mut self, s: &kraken_telemetry::TelemetrySample, buf: &mut Vec<u8>) -> (u64, u64) {
        let (t, n) = (s.time_ns, s.joints());
        let mut due = [false; ROBOT_TOPICS.len()];
        if self.latched.due(t) {
            (due[0], due[1]) = (true, true);
        }
        // Another arm after a restart: its joints are not the model's; nothing drawn.
        if n == self.robot.chain().dof() && self.tf.due(t) {
            (due[2], due[3]) = (true, true);
        }
        let (mut sent, mut failed) = (0, 0);
        for (i, _) in due.iter().enumerate().filter(|(_, d)| **d) {
            match i {
                0 => self.robot.description_cdr(buf),
                1 => self.robot.tf_static_cdr(t, buf),
                2 => self.robot.tf_cdr(t, &s.q[..n], buf),
                _ => self.robot.markers_cdr(s, buf),
            }
            self.sequence[i] += 1;
            let attachment = ros2::Attachment {
                sequence_number: self.sequence[i],
                source_timestamp_ns: unix_time_ns(),
                source_gid: self.gids[i],
            };
            match self.publishers[i].put(buf.clone()).attachment(attachment.encode().to_vec()).wait() {
                Ok(()) => sent += 1,
                Err(_) => failed += 1,
            }
        }
        (sent, failed)
    }
}

/// A publisher of `topic` (type `ty`) under its rmw_zenoh key, publisher `entity` of
/// `node`: the publisher, its gid (for the attachments) and its liveliness token.
fn declare_topic(
    session: &zenoh::Session,
    node: &ros2::Node,
    domain: u32,
    entity: u32,
    topic: &str,
    ty: &str,
) -> Result<(zenoh::pubsub::Publisher<'static>, [u8; 16], zenoh::liveliness::LivelinessToken)> {
    let key = ros2::topic_key(domain, topic, ty)?;
    let publisher =
        session.declare_publisher(key.clone()).wait().map_err(|e| anyhow!("cannot publish {key}: {e}"))?;
    let token = ros2::publisher_token(node, entity, topic, ty)?;
    let gid = ros2::publisher_gid(&token);
    Ok((publisher, gid, declare_token(session, token)?))
}

/// Announce `key` on the ROS 2 graph while the token lives.
fn declare_token(session: &zenoh::Session, key: String) -> Result<zenoh::liveliness::LivelinessToken> {
    session.liveliness().declare_token(&key).wait().map_err(|e| anyhow!("cannot declare {key}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_name_a_topic_and_a_positive_rate() {
        assert_eq!(parse_rate("/kraken/cycle=100"), Ok(("/kraken/cycle".into(), 100.0)));
        assert!(parse_rate("/nope=1").unwrap_err().contains("not a topic"));
        assert!(parse_rate("/joint_states=0").unwrap_err().contains("positive"));
        assert!(parse_rate("/joint_states=NaN").unwrap_err().contains("positive"));
        assert!(parse_rate("/joint_states").unwrap_err().contains("TOPIC=HZ"));
    }
}
