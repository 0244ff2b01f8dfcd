//! A bridge's telemetry, topside ([`RemoteTelemetry`]): its sample topics over Zenoh put
//! back together into kraken-ctl's samples, and what their messages show of the link
//! ([`TopicLink`], [`LatencyHistogram`]).

use super::session::{Access, zenoh_config};
use anyhow::{Result, anyhow};
use kraken_telemetry::TelemetrySample;
use kraken_telemetry::log::{CycleMsg, JointStateMsg, SAMPLE_TOPICS, WrenchMsg, sample_from};
use std::path::Path;
use zenoh::Wait;

/// Latencies in bins 1 % wide from 1 us up (about 100 s in the last bin): quantiles to 1 %
/// over any length of run, in fixed memory.
#[derive(Clone, Debug)]
pub(crate) struct LatencyHistogram {
    bins: Vec<u64>,
    count: u64,
    /// Arrived before they were sent by the sender's clock: the two clocks differ.
    pub(crate) early: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { bins: vec![0; LATENCY_BINS], count: 0, early: 0 }
    }
}

/// The width of a latency bin (a ratio).
const LATENCY_RATIO: f64 = 1.01;
/// Bins from 1 us to 1 us * 1.01^1850 (about 100 s).
const LATENCY_BINS: usize = 1851;

impl LatencyHistogram {
    /// One latency, ns (negative: sent after it arrived, by the two clocks).
    pub(crate) fn add(&mut self, ns: i64) {
        if ns < 0 {
            self.early += 1;
        }
        let us = (ns as f64 / 1e3).max(1.0);
        let bin = (us.ln() / LATENCY_RATIO.ln()).floor() as usize;
        self.bins[bin.min(LATENCY_BINS - 1)] += 1;
        self.count += 1;
    }

    /// The `q` quantile (0 to 1), ms: the middle of its bin (`None`: no latency yet).
    pub(crate) fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return Some(LATENCY_RATIO.powf(i as f64 + 0.5) / 1e3);
            }
        }
        None
    }
}

/// What one topic's messages show of the link, from their rmw_zenoh attachments.
#[derive(Clone, Debug, Default)]
pub(crate) struct TopicLink {
    /// Messages received.
    pub(crate) received: u64,
    /// Messages the publisher's sequence numbers say did not arrive.
    pub(crate) lost: u64,
    /// Messages that came again or out of order (a sequence number not above the last).
    pub(crate) reordered: u64,
    /// Messages without a readable attachment.
    pub(crate) unattached: u64,
    /// From the bridge's send to the arrival here, by the two hosts' system clocks.
    pub(crate) latency: LatencyHistogram,
    last: Option<i64>,
}

impl TopicLink {
    /// A message with `attachment` (its raw bytes, if any) arrived at `now_ns`.
    pub(crate) fn arrived(&mut self, attachment: Option<&[u8]>, now_ns: i64) {
        self.received += 1;
        let Some(a) = attachment.and_then(|a| kraken_telemetry::ros2::Attachment::decode(a).ok()) else {
            self.unattached += 1;
            return;
        };
        match self.last {
            Some(last) if a.sequence_number <= last => self.reordered += 1,
            // Saturating: the numbers come off the wire, any i64 may arrive.
            Some(last) => self.lost += a.sequence_number.saturating_sub(last).saturating_sub(1) as u64,
            None => {}
        }
        self.last = Some(self.last.map_or(a.sequence_number, |l| l.max(a.sequence_number)));
        self.latency.add(now_ns.saturating_sub(a.source_timestamp_ns));
    }

    /// One line: count, loss, latency.
    pub(crate) fn report(&self, topic: &str) -> String {
        let ms = |q: f64| self.latency.quantile_ms(q).map_or("-".to_owned(), |v| format!("{v:.2} ms"));
        let mut line = format!(
            "{topic}: {} messages, {} lost, latency median {}, p99 {}",
            self.received,
            self.lost,
            ms(0.5),
            ms(0.99)
        );
        if self.reordered > 0 {
            line += &format!(", {} out of order", self.reordered);
        }
        if self.unattached > 0 {
            line += &format!(", {} without an attachment", self.unattached);
        }
        if self.latency.early > 0 {
            line += &format!(
                " ({} arrived before they were sent: the clocks of the two hosts differ; the latency is only true with them synchronised)",
                self.latency.early
            );
        }
        line
    }
}

/// One cycle's messages as they arrive.
#[derive(Default)]
struct Partial {
    joint_states: Option<JointStateMsg>,
    joint_commands: Option<JointStateMsg>,
    base_wrench: Option<WrenchMsg>,
    external_wrench: Option<WrenchMsg>,
    cycle: Option<CycleMsg>,
}

/// How long (in controller time) a cycle's messages may stay incomplete behind the newest
/// stamp before they are given up as lost.
const REASSEMBLY_WINDOW_NS: u64 = 1_000_000_000;
/// Most cycles waiting for the rest of their messages (a flood of odd stamps cannot grow
/// the reassembly without bound); the oldest are given up first.
const MAX_PENDING: usize = 4096;

/// A bridge's telemetry, topside: the five sample topics subscribed to under their
/// rmw_zenoh keys and each cycle's messages put back together into the sample kraken-ctl
/// published ([`sample_from`], as a log's reader does), in order.
pub(crate) struct RemoteTelemetry {
    /// Open while subscribed (dropping it closes it).
    _session: zenoh::Session,
    /// Each message with the time it arrived (ns since the UNIX epoch).
    arrivals: std::sync::mpsc::Receiver<(i64, zenoh::sample::Sample)>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    keys: Vec<String>,
    pending: std::collections::BTreeMap<u64, Partial>,
    /// Cycles given up incomplete (a decimated topic, or messages lost).
    pub(crate) incomplete: u64,
    /// Messages that did not decode.
    pub(crate) undecodable: u64,
    /// Joint names the joint states carry.
    pub(crate) joint_names: Vec<String>,
    /// Per sample topic, what its messages show of the link.
    pub(crate) links: Vec<TopicLink>,
    /// Samples handed out.
    pub(crate) received: u64,
    /// Cycles missing between the samples handed out (decimated by the bridge, or lost).
    pub(crate) lost: u64,
    last_cycle: Option<u64>,
}

impl RemoteTelemetry {
    /// Subscribe to the telemetry of the bridge at `endpoint`, ROS 2 domain `domain`.
    ///
    /// # Errors
    /// The credentials cannot be read; the bridge cannot be reached or refuses the login.
    pub(crate) fn connect(endpoint: &str, credentials: Option<&Path>, domain: u32) -> Result<Self> {
        let access = Access { credentials: credentials.map(Path::to_path_buf), ..Access::default() };
        let config = zenoh_config("client", &[], &[endpoint.to_owned()], &access)?;
        let session = zenoh::open(config).wait().map_err(|e| {
            anyhow!("cannot reach the bridge at {endpoint}: {e} (is `host-cli bridge` running there, and are the --credentials those of a user of its --users?)")
        })?;
        let keys = SAMPLE_TOPICS[..5]
            .iter()
            .map(|(topic, ty)| kraken_telemetry::ros2::topic_key(domain, topic, ty))
            .collect::<Result<Vec<_>, _>>()?;
        // Deep enough for a second of every topic at 500 Hz between two drains; when full,
        // Zenoh's thread waits (as its own FIFO handler does): nothing is dropped here. Each
        // message is stamped as Zenoh hands it over, so its latency is the link's and the
        // bridge's, not this program's polling.
        let (tx, arrivals) = std::sync::mpsc::sync_channel(8192);
        let subscriber = session
            .declare_subscriber(format!("{domain}/**"))
            .callback(move |sample| {
                let _ = tx.send((super::unix_time_ns(), sample));
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe at {endpoint}: {e}"))?;
        Ok(Self {
            _session: session,
            arrivals,
            _subscriber: subscriber,
            keys,
            pending: std::collections::BTreeMap::new(),
            incomplete: 0,
            undecodable: 0,
            joint_names: Vec::new(),
            links: vec![TopicLink::default(); SAMPLE_TOPICS[..5].len()],
            received: 0,
            lost: 0,
            last_cycle: None,
        })
    }

    /// Hand every sample complete by now to `f`, oldest first; how many.
    pub(crate) fn receive_all(&mut self, mut f: impl FnMut(&TelemetrySample)) -> usize {
        while let Ok((arrived, sample)) = self.arrivals.try_recv() {
            let Some(topic) = self.keys.iter().position(|k| k == sample.key_expr().as_str()) else {
                continue; // the marker, or another program's topic
            };
            let attachment = sample.attachment().map(|a| a.to_bytes());
            self.links[topic].arrived(attachment.as_deref(), arrived);
            if self.file(topic, &sample.payload().to_bytes()).is_err() {
                self.undecodable += 1;
            }
        }
        let mut n = 0;
        let newest = self.pending.keys().next_back().copied().unwrap_or(0);
        loop {
            let pending = self.pending.len();
            let Some(mut entry) = self.pending.first_entry() else { break };
            let p = entry.get_mut();
            let complete =
                match (&p.joint_states, &p.joint_commands, &p.base_wrench, &p.external_wrench, &p.cycle) {
                    (Some(js), Some(jc), Some(raw), Some(ext), Some(c)) => sample_from(js, jc, raw, ext, c),
                    _ => None,
                };
            if let Some(s) = complete {
                entry.remove();
                if let Some(last) = self.last_cycle {
                    self.lost += s.cycle.saturating_sub(last + 1);
                }
                self.last_cycle = Some(s.cycle);
                self.received += 1;
                f(&s);
                n += 1;
            } else if newest.saturating_sub(*entry.key()) > REASSEMBLY_WINDOW_NS || pending > MAX_PENDING {
                entry.remove();
                self.incomplete += 1;
            } else {
                break; // the rest of its messages may still come
            }
        }
        n
    }

    /// The newest complete sample, dropping older ones (`None`: none yet).
    pub(crate) fn latest(&mut self) -> Option<TelemetrySample> {
        let mut newest = None;
        self.receive_all(|s| newest = Some(*s));
        newest
    }

    /// Put one message of topic `topic` (an index of the five) with its cycle's others.
    fn file(&mut self, topic: usize, bytes: &[u8]) -> Result<(), kraken_telemetry::log::CdrError> {
        match topic {
            0 | 1 => {
                let m = JointStateMsg::from_cdr(bytes)?;
                if topic == 0 && self.joint_names != m.names {
                    self.joint_names.clone_from(&m.names);
                }
                let p = self.pending.entry(m.stamp_ns).or_default();
                *(if topic == 0 { &mut p.joint_states } else { &mut p.joint_commands }) = Some(m);
            }
            2 | 3 => {
                let m = WrenchMsg::from_cdr(bytes)?;
                let p = self.pending.entry(m.stamp_ns).or_default();
                *(if topic == 2 { &mut p.base_wrench } else { &mut p.external_wrench }) = Some(m);
            }
            _ => {
                let m = CycleMsg::from_cdr(bytes)?;
                let p = self.pending.entry(m.stamp_ns).or_default();
                p.cycle = Some(m);
            }
        }
        Ok(())
    }

    /// Per topic, a line of what its messages show of the link.
    pub(crate) fn link_report(&self) -> Vec<String> {
        SAMPLE_TOPICS.iter().zip(&self.links).map(|((topic, _), link)| link.report(topic)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_quantiles_are_within_a_bin_and_loss_is_counted_from_the_sequence() {
        let mut h = LatencyHistogram::default();
        for us in 1..=1000 {
            h.add(us * 1000); // 1 to 1000 us
        }
        let (median, p99) = (h.quantile_ms(0.5).unwrap(), h.quantile_ms(0.99).unwrap());
        assert!((median / 0.5 - 1.0).abs() < 0.011 && (p99 / 0.99 - 1.0).abs() < 0.011, "{median} {p99}");
        h.add(-5);
        assert_eq!((h.count, h.early), (1001, 1));
        assert_eq!(LatencyHistogram::default().quantile_ms(0.5), None);

        let mut link = TopicLink::default();
        let at = |seq: i64, sent: i64| {
            kraken_telemetry::ros2::Attachment {
                sequence_number: seq,
                source_timestamp_ns: sent,
                source_gid: [0; 16],
            }
            .encode()
        };
        for (seq, sent) in [(1, 0), (2, 0), (5, 0), (4, 0), (6, 0)] {
            link.arrived(Some(&at(seq, sent)), 2_000_000);
        }
        link.arrived(None, 0);
        link.arrived(Some(b"junk"), 0);
        // Extreme numbers off the wire count, they do not overflow.
        let mut wild = TopicLink::default();
        wild.arrived(Some(&at(i64::MIN, i64::MAX)), i64::MIN);
        wild.arrived(Some(&at(i64::MAX, i64::MIN)), i64::MAX);
        assert_eq!((wild.received, wild.lost, wild.latency.early), (2, (i64::MAX - 1) as u64, 1));
        assert_eq!((link.received, link.lost, link.reordered, link.unattached), (7, 2, 1, 2));
        assert_eq!(link.latency.quantile_ms(0.5).map(|v| (v * 10.0).round()), Some(20.0));
        let line = link.report("/joint_states");
        assert!(line.starts_with("/joint_states: 7 messages, 2 lost, latency median 1.99 ms"), "{line}");
        assert!(line.ends_with("1 out of order, 2 without an attachment"), "{line}");
    }
}
