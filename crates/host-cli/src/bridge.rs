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
use kraken_telemetry::log::{ROBOT_TOPICS, RobotDescription, SAMPLE_TOPICS, encode_sample};
use kraken_telemetry::ros2;
use kraken_telemetry::{RateLimiter, Rewind};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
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
    let session = open_session(ctx, args)?;
    // Commands are served on their own thread: a verdict kraken-ctl takes a while to give
    // does not hold up the telemetry.
    let commands = match &args.operator {
        Some(_) => Some(serve_commands(&session, &ctx.instance, Arc::clone(&stop))?),
        None => None,
    };
    let Graph { tokens, samples, robot } = Graph::declare(&session, ctx, args)?;
    let mut sub = Telemetry::open(ctx, 512)?;
    let Some(first) = crate::link::first_sample(ctx, &mut sub, Some(&stop))? else {
        bail!("interrupted before kraken-ctl '{}' published anything; nothing bridged", ctx.instance);
    };
    let description = robot.as_ref().map(|r| &r.robot);
    args.robot.check(description, first.joints(), &format!("kraken-ctl '{}'", ctx.instance))?;
    let joints = crate::common::joint_names(&args.joints, &[], description);
    let meta = crate::common::live_meta(&joints, first.joints(), String::new())?;
    announce(ctx, args)?;
    let mut bridge = Bridge { samples, robot, meta, buf: Vec::new(), counts: Counts::default() };
    bridge.publish(&first);
    bridge.relay(ctx, args, &stop, &mut sub)?;
    drop(bridge.samples);
    drop(tokens);
    stop.store(true, Ordering::Relaxed);
    let answered =
        commands.map(|t| t.join().map_err(|_| anyhow!("the command thread panicked"))).transpose()?;
    session.close().wait().map_err(|e| anyhow!("closing the Zenoh session: {e}"))?;
    let Counts { samples, sent, failed } = bridge.counts;
    outln!("bridged {samples} samples: {sent} messages published, {failed} failed")?;
    if let Some((served, repeats)) = answered {
        outln!("answered {served} command requests ({repeats} repeats answered without sending again)")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The Zenoh session on `--listen`/`--connect`, with the access `--users` and `--operator`
/// give.
///
/// # Errors
/// The configuration is refused or the session does not open.
fn open_session(ctx: &Context, args: &Args) -> Result<zenoh::Session> {
    let access = Access {
        users: args.users.clone(),
        operator: args.operator.clone(),
        credentials: ctx.credentials.clone(),
    };
    zenoh::open(zenoh_config("peer", &args.listen, &args.connect, &access)?)
        .wait()
        .map_err(|e| anyhow!("cannot open the Zenoh session on {:?}: {e}", args.listen))
}

/// Say on stdout what is bridged, where, and whose commands pass.
///
/// # Errors
/// Stdout cannot be written.
fn announce(ctx: &Context, args: &Args) -> Result<()> {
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
    Ok(())
}

/// The bridge on the ROS 2 graph: node `kraken_bridge`, one publisher per topic, each
/// announced by its liveliness token (as rmw_zenoh announces its own).
struct Graph {
    /// The node's token, then each publisher's.
    tokens: Vec<zenoh::liveliness::LivelinessToken>,
    samples: SampleTopics,
    /// With `--model`.
    robot: Option<RobotTopics>,
}

impl Graph {
    /// Declare the node and the sample topics' publishers, then load `--model` and declare
    /// the robot topics'.
    ///
    /// # Errors
    /// A key, publisher or token Zenoh refuses; a model that does not load.
    fn declare(session: &zenoh::Session, ctx: &Context, args: &Args) -> Result<Self> {
        let node = ros2::Node {
            domain_id: ctx.domain,
            zid: session.zid().to_string(),
            id: 0,
            namespace: "/".into(),
            name: "kraken_bridge".into(),
        };
        let mut tokens = vec![declare_token(session, ros2::node_token(&node))?];
        let (publishers, gids) = declare_topics(session, &node, ctx.domain, 1, &SAMPLE_TOPICS, &mut tokens)?;
        let limits = SAMPLE_TOPICS
            .iter()
            .map(|(topic, _)| {
                let hz = args.rates.iter().rev().find(|(t, _)| t == topic).map(|(_, hz)| *hz);
                // Truncated, and a jump back waits for the old schedule: as the bridge's own
                // schedule did before the shared limiter.
                RateLimiter::with_rewind(hz.map_or(0, |hz| (1e9 / hz) as u64), Rewind::Wait)
            })
            .collect();
        let samples = SampleTopics { publishers, gids, limits, sequence: [0; SAMPLE_TOPICS.len()] };
        let robot = match args.robot.description()? {
            Some(robot) => {
                let first = 1 + SAMPLE_TOPICS.len() as u32;
                let (publishers, gids) =
                    declare_topics(session, &node, ctx.domain, first, &ROBOT_TOPICS, &mut tokens)?;
                Some(RobotTopics {
                    latched: RateLimiter::new(LATCHED_PERIOD_NS),
                    tf: RateLimiter::new(robot.tf_period_ns()),
                    robot,
                    publishers,
                    gids,
                    sequence: [0; ROBOT_TOPICS.len()],
                })
            }
            None => None,
        };
        Ok(Self { tokens, samples, robot })
    }
}

/// Messages bridged so far.
#[derive(Debug, Default)]
struct Counts {
    samples: u64,
    /// Messages published.
    sent: u64,
    /// Puts that failed: counted (and reported at the end), not an error that stops the rest.
    failed: u64,
}

/// What turns samples into publications: the topics, the joints and frames of the
/// messages, the encode buffer and the counts.
struct Bridge {
    samples: SampleTopics,
    robot: Option<RobotTopics>,
    meta: kraken_telemetry::log::LogMeta,
    buf: Vec<u8>,
    counts: Counts,
}

impl Bridge {
    /// Publish what is due of sample `s`.
    fn publish(&mut self, s: &kraken_telemetry::TelemetrySample) {
        self.counts.samples += 1;
        let (ok, bad) = self.samples.publish(s, &self.meta, &mut self.buf);
        (self.counts.sent, self.counts.failed) = (self.counts.sent + ok, self.counts.failed + bad);
        if let Some(r) = &mut self.robot {
            let (ok, bad) = r.publish(s, &mut self.buf);
            (self.counts.sent, self.counts.failed) = (self.counts.sent + ok, self.counts.failed + bad);
        }
    }

    /// Publish every sample that arrives until the duration ends, Ctrl-C, or kraken-ctl
    /// has been quiet for the timeout (at least a second).
    ///
    /// # Errors
    /// The subscription fails.
    fn relay(&mut self, ctx: &Context, args: &Args, stop: &AtomicBool, sub: &mut Telemetry) -> Result<()> {
        let start = Instant::now();
        let mut quiet_since = Instant::now();
        while !stop.load(Ordering::Relaxed) && args.duration.is_none_or(|d| start.elapsed() < d) {
            let n = sub.receive_all(|s| self.publish(s))?;
            if n > 0 {
                quiet_since = Instant::now();
            } else if quiet_since.elapsed() > ctx.timeout.max(Duration::from_secs(1)) {
                eprintln!("host-cli: kraken-ctl stopped publishing; the bridge ends");
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }
}

/// The sample topics over Zenoh: their publishers and rates.
struct SampleTopics {
    /// Of [`SAMPLE_TOPICS`], in order.
    publishers: Vec<zenoh::pubsub::Publisher<'static>>,
    gids: Vec<[u8; 16]>,
    /// Each topic's `--rate` on the controller's clock (default every sample): the next
    /// due stamp advances by the period (not from the last sent stamp, which the loop's
    /// jitter would stretch), so the average rate is the one asked; after a pause (no
    /// samples for a while) the schedule restarts from the next sample.
    limits: Vec<RateLimiter>,
    /// Each publisher's count of messages, rmw_zenoh's sequence number (from 1).
    sequence: [i64; SAMPLE_TOPICS.len()],
}

impl SampleTopics {
    /// The sample's messages due at `s`; how many were published and how many failed.
    fn publish(
        &mut self,
        s: &kraken_telemetry::TelemetrySample,
        meta: &kraken_telemetry::log::LogMeta,
        buf: &mut Vec<u8>,
    ) -> (u64, u64) {
        let (mut sent, mut failed) = (0, 0);
        let Ok(()) = encode_sample(s, meta, buf, |i, bytes| -> Result<(), std::convert::Infallible> {
            if self.limits[i].due(s.time_ns) {
                match put(&self.publishers[i], self.gids[i], &mut self.sequence[i], bytes.to_vec()) {
                    Ok(()) => sent += 1,
                    Err(_) => failed += 1,
                }
            }
            Ok(())
        });
        (sent, failed)
    }
}

/// The robot's topics over Zenoh: their publishers and clocks.
struct RobotTopics {
    robot: RobotDescription,
    /// `/robot_description` and `/tf_static`, once a second.
    latched: RateLimiter,
    /// `/tf` and `/kraken/markers`.
    tf: RateLimiter,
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
            match put(&self.publishers[i], self.gids[i], &mut self.sequence[i], buf.clone()) {
                Ok(()) => sent += 1,
                Err(_) => failed += 1,
            }
        }
        (sent, failed)
    }
}

/// Put `bytes` on `publisher` with rmw_zenoh's attachment: the next of its `sequence`
/// numbers (counted here, a failed put too), the time now, its `gid`.
///
/// # Errors
/// Zenoh's, when the put fails.
fn put(
    publisher: &zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: &mut i64,
    bytes: Vec<u8>,
) -> zenoh::Result<()> {
    *sequence += 1;
    let attachment =
        ros2::Attachment { sequence_number: *sequence, source_timestamp_ns: unix_time_ns(), source_gid: gid };
    publisher.put(bytes).attachment(attachment.encode().to_vec()).wait()
}

/// Publishers of `topics` (with their types), publisher `first`, `first + 1`, ... of
/// `node`: the publishers and their gids, their tokens pushed onto `tokens`.
///
/// # Errors
/// As [`declare_topic`].
fn declare_topics(
    session: &zenoh::Session,
    node: &ros2::Node,
    domain: u32,
    first: u32,
    topics: &[(&str, &str)],
    tokens: &mut Vec<zenoh::liveliness::LivelinessToken>,
) -> Result<(Vec<zenoh::pubsub::Publisher<'static>>, Vec<[u8; 16]>)> {
    let (mut publishers, mut gids) = (Vec::new(), Vec::new());
    for (entity, (topic, ty)) in (first..).zip(topics) {
        let (publisher, gid, token) = declare_topic(session, node, domain, entity, topic, ty)?;
        publishers.push(publisher);
        gids.push(gid);
        tokens.push(token);
    }
    Ok((publishers, gids))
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
