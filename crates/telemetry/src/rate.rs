//! One rate limiter for everything that thins the 500 Hz stream by sample time.
//!
//! [`RateLimiter`] keeps the first event at or after each tick of a grid of `period_ns`:
//! the grid advances by the period from the tick (not from the event kept, which the
//! loop's jitter would stretch), so `N` events spread over `T` s at `R` Hz keep
//! `floor(R T)` or `ceil(R T)`; a gap longer than a period starts a new grid at the next
//! event. Its users: the robot topics of a log (`/tf`, `/kraken/markers`), the same topics
//! and the sample rate of host-cli's Foxglove relay, and host-cli bridge's per-topic rates
//! and its robot topics.
//!
//! What a jump back in time does is the one thing they differ in ([`Rewind`]): a
//! restarted controller's stamps start again from zero.

/// What a [`RateLimiter`] does with an event stamped before the grid's next tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rewind {
    /// More than a period before the next tick: a jump back (a restarted controller). The
    /// event is kept and starts a new grid; within a period it is skipped as early.
    Restart,
    /// Always skipped: events are kept again once their stamps reach the next tick (after a
    /// restart, once the new controller's clock passes the old one's). NOTE: at period 0
    /// this keeps only events not older than the last one kept.
    Wait,
}

/// Keeps the first event at or after each tick of a `period_ns` grid of event time (the
/// module's rule); period 0 keeps every event (with [`Rewind::Restart`]).
#[derive(Clone, Copy, Debug)]
pub struct RateLimiter {
    period_ns: u64,
    rewind: Rewind,
    /// The grid's next tick; `None` before the first event.
    next_ns: Option<u64>,
}

impl RateLimiter {
    /// A limiter keeping one event per `period_ns` (0: every event), restarting its grid on
    /// a jump back ([`Rewind::Restart`]).
    pub fn new(period_ns: u64) -> Self {
        Self::with_rewind(period_ns, Rewind::Restart)
    }

    /// A limiter keeping one event per `period_ns`, a jump back handled as `rewind` says.
    pub fn with_rewind(period_ns: u64, rewind: Rewind) -> Self {
        Self { period_ns, rewind, next_ns: None }
    }

    /// The period of its grid (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Whether to keep the event stamped `t_ns` (the first event is always kept).
    pub fn due(&mut self, t_ns: u64) -> bool {
        let p = self.period_ns;
        let next = match self.next_ns {
            // On the grid: the next tick a period on, unless the event is a period or
            // more late (a gap), which starts the grid again from it.
            Some(next) if t_ns >= next && t_ns - next < p => next + p,
            Some(next) if t_ns < next => match self.rewind {
                Rewind::Restart if next - t_ns > p => t_ns.saturating_add(p),
                _ => return false,
            },
            _ => t_ns.saturating_add(p),
        };
        self.next_ns = Some(next);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first sample at or after each tick: a 2 ms stream at 20 ms keeps every tenth,
    /// a jittered stream stays on the grid, a gap or a restart starts a new grid.
    #[test]
    fn the_tf_clock_keeps_the_first_sample_of_each_tick() {
        let mut c = RateLimiter::new(20_000_000);
        let kept: Vec<u64> = (0..100u64).map(|k| 5_000_000 + 2_000_000 * k).filter(|&t| c.due(t)).collect();
        assert_eq!(kept.len(), 10);
        assert!(kept.windows(2).all(|w| w[1] - w[0] == 20_000_000), "{kept:?}");
        // Jitter of +-0.9 ms around 2 ms: still one per 20 ms tick, on the grid.
        let mut c = RateLimiter::new(20_000_000);
        let mut rng = kraken_testkit::Rng::new(4);
        let stamps: Vec<u64> =
            (0..1000u64).map(|k| 2_000_000 * k + (rng.uniform(0.0, 900_000.0)) as u64).collect();
        let kept: Vec<u64> = stamps.iter().copied().filter(|&t| c.due(t)).collect();
        assert!((99..=101).contains(&kept.len()), "{}", kept.len());
        for (j, t) in kept.iter().enumerate() {
            let tick = kept[0] + 20_000_000 * j as u64;
            assert!(*t >= tick && *t - tick < 3_000_000, "{j}: {t} vs tick {tick}");
        }
        // A gap of a second: the next sample is kept and starts the grid again.
        let mut c = RateLimiter::new(20_000_000);
        assert!(c.due(0) && !c.due(2_000_000) && c.due(1_000_000_000) && !c.due(1_010_000_000));
        // A restarted controller (the clock back at zero): kept at once.
        assert!(c.due(0));
        // Period 0: every sample.
        let mut every = RateLimiter::new(0);
        assert!((0..10).all(|k| every.due(k)));
    }

    /// `N` events `dt` apart, over `T = N dt`, at a period `p >= dt`: the limiter keeps
    /// exactly `floor((N - 1) dt / p) + 1`, which is `floor(R T)` or `ceil(R T)` for
    /// `R = 1/p`; the first event is kept. Both rewind rules agree on a monotonic clock.
    #[test]
    fn n_events_over_t_seconds_at_r_hz_keep_floor_or_ceil_of_r_t() {
        for rewind in [Rewind::Restart, Rewind::Wait] {
            for (dt, p, n) in [
                (2_000_000u64, 10_000_000u64, 500u64), // 500 Hz to 100 Hz, exact: 100
                (2_000_000, 3_333_333, 500),           // to 300 Hz
                (2_000_000, 20_000_000, 1),            // one event
                (2_000_000, 7_000_000, 1000),
                (1_000_000, 142_857_143, 10_000), // 7 Hz over 10 s
                (2_000_000, 2_000_000, 100),      // the period of the events: all
            ] {
                let mut r = RateLimiter::with_rewind(p, rewind);
                let t0 = 123_456_789;
                let kept: Vec<u64> = (0..n).map(|k| t0 + k * dt).filter(|&t| r.due(t)).collect();
                assert_eq!(kept.first(), Some(&t0), "the first event passes");
                let want = (n - 1) * dt / p + 1;
                assert_eq!(kept.len() as u64, want, "dt {dt} p {p} n {n} {rewind:?}");
                let rt = (n * dt) as f64 / p as f64;
                assert!((rt.floor()..=rt.ceil()).contains(&(want as f64)), "{rt} {want}");
            }
        }
    }

    /// Jittered events (gaps of 1.1 to 2.9 ms, shorter than the period): over their span
    /// `T` the count is within one of `R T`.
    #[test]
    fn jittered_events_keep_r_t_within_one() {
        let mut rng = kraken_testkit::Rng::new(11);
        for p in [3_000_000u64, 10_000_000, 33_333_333] {
            let mut r = RateLimiter::new(p);
            let stamps: Vec<u64> =
                (0..5000u64).map(|k| 2_000_000 * k + rng.uniform(0.0, 900_000.0) as u64).collect();
            let kept = stamps.iter().filter(|&&t| r.due(t)).count() as f64;
            let rt = (stamps[stamps.len() - 1] - stamps[0]) as f64 / p as f64;
            assert!((kept - rt).abs() <= 1.0 + 1e-9, "p {p}: {kept} vs {rt}");
        }
    }

    /// A jump back: `Restart` keeps the event and starts again from it when it is more than
    /// a period early, skips it within a period; `Wait` skips until the old grid's tick.
    #[test]
    fn a_jump_back_restarts_or_waits() {
        let mut restart = RateLimiter::new(10);
        assert!(restart.due(100)); // next tick 110
        assert!(!restart.due(100) && !restart.due(105) && !restart.due(101));
        assert!(restart.due(99)); // 11 before the tick: a jump back
        assert!(!restart.due(100) && restart.due(109));
        assert!(restart.due(0) && !restart.due(9) && restart.due(10));

        let mut wait = RateLimiter::with_rewind(10, Rewind::Wait);
        assert!(wait.due(100));
        assert!(!wait.due(0) && !wait.due(99) && !wait.due(109));
        assert!(wait.due(110) && !wait.due(119) && wait.due(120));
        // Period 0: each event not older than the last one kept.
        let mut all = RateLimiter::with_rewind(0, Rewind::Wait);
        assert!(all.due(5) && all.due(5) && all.due(6) && !all.due(4) && all.due(7));
        let mut all = RateLimiter::new(0);
        assert!(all.due(5) && all.due(5) && all.due(4) && all.due(0));
        assert_eq!(all.period_ns(), 0);
    }

    /// The log's and Foxglove's `/tf` clock before this type, verbatim.
    struct TfClock {
        period_ns: u64,
        next_ns: Option<u64>,
    }

    impl TfClock {
        fn due(&mut self, t_ns: u64) -> bool {
            let p = self.period_ns;
            if p == 0 {
                return true;
            }
            let next = match self.next_ns {
                Some(next) if t_ns < next && next - t_ns <= p => return false,
                Some(next) if t_ns >= next && t_ns - next < p => next + p,
                _ => t_ns.saturating_add(p),
            };
            self.next_ns = Some(next);
            true
        }
    }

    /// host-cli bridge's per-topic schedule before this type, verbatim.
    struct BridgeSchedule {
        period: u64,
        next_due: Option<u64>,
    }

    impl BridgeSchedule {
        fn due(&mut self, t: u64) -> bool {
            if self.next_due.is_none_or(|due| t >= due) {
                let due = self.next_due.map_or(t, |d| d + self.period);
                self.next_due = Some(if due <= t { t + self.period } else { due });
                true
            } else {
                false
            }
        }
    }

    /// Event for event the limiter decides as the two rules it replaced ([`Rewind::Restart`]
    /// as the `/tf` clock, [`Rewind::Wait`] as the bridge's schedule), on streams with
    /// jitter, gaps, repeats, steps back and restarts: the logs' `/tf` and the relays'
    /// choices stay what they were.
    #[test]
    fn it_decides_as_the_rules_it_replaced() {
        let mut rng = kraken_testkit::Rng::new(7);
        for period in [0, 1_000_000, 2_000_000, 3_333_333, 20_000_000, 1_000_000_000] {
            let mut restart = RateLimiter::new(period);
            let mut tf = TfClock { period_ns: period, next_ns: None };
            let mut wait = RateLimiter::with_rewind(period, Rewind::Wait);
            let mut bridge = BridgeSchedule { period, next_due: None };
            let mut t = 1_000_000u64;
            let (mut kept, mut steps_back) = (0, 0);
            for k in 0..20_000 {
                let u = rng.uniform(0.0, 1.0);
                t = match u {
                    _ if u < 0.85 => t + rng.uniform(1.1e6, 2.9e6) as u64,
                    _ if u < 0.90 => t + rng.uniform(0.0, 3e9) as u64,
                    _ if u < 0.93 => t,
                    _ if u < 0.98 => t.saturating_sub(rng.uniform(0.0, 4e7) as u64),
                    _ => rng.uniform(0.0, 1e7) as u64,
                };
                steps_back += usize::from(u >= 0.93);
                let r = restart.due(t);
                assert_eq!(r, tf.due(t), "period {period}, event {k} at {t}");
                assert_eq!(wait.due(t), bridge.due(t), "period {period}, event {k} at {t}");
                kept += usize::from(r);
            }
            assert!(steps_back > 1000 && kept > 100, "{steps_back} {kept}");
        }
    }
}
