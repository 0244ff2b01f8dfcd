//! `[loop]`, `[log]` and `[telemetry]`: the real-time loop, the MCAP log, the services.

use super::check;
use super::values::named_enum;
use anyhow::Result;
use serde::Deserialize;
use std::path::PathBuf;

/// `[loop]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LoopSection {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Ask for SCHED_FIFO and mlockall.
    pub realtime: bool,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// CPU to pin the loop to (the log writer and relay threads are kept off it).
    pub cpu: Option<usize>,
    /// Hold `/dev/cpu_dma_latency` at 0 while running in real time.
    pub cpu_dma_latency: bool,
    /// How the loop waits for its deadline.
    pub wake: WakeKind,
    /// Hybrid wake: how long before the deadline the loop stops sleeping and spins (us).
    pub spin_us: f64,
}

impl Default for LoopSection {
    fn default() -> Self {
        Self {
            rate_hz: 500.0,
            realtime: true,
            priority: 50,
            cpu: None,
            cpu_dma_latency: true,
            wake: WakeKind::Sleep,
            spin_us: 450.0,
        }
    }
}

impl LoopSection {
    /// Rate and priority within range.
    pub(super) fn validate(&self) -> Result<()> {
        check(
            self.rate_hz.is_finite() && (10.0..=4000.0).contains(&self.rate_hz),
            "loop.rate_hz",
            self.rate_hz,
            "in 10..=4000",
        )?;
        check((1..=99).contains(&self.priority), "loop.priority", self.priority, "in 1..=99")?;
        let period_us = 1e6 / self.rate_hz;
        check(
            self.spin_us.is_finite() && self.spin_us > 0.0 && self.spin_us < period_us,
            "loop.spin_us",
            self.spin_us,
            &format!("more than 0 and less than the period ({period_us:.0} us)"),
        )
    }

    /// The spin window of a hybrid wake, `None` when the loop sleeps.
    pub fn spin(&self) -> Option<std::time::Duration> {
        (self.wake == WakeKind::Hybrid).then(|| std::time::Duration::from_secs_f64(self.spin_us * 1e-6))
    }
}

named_enum!(
    /// `[loop] wake`: how the loop waits for each deadline.
    WakeKind, "loop.wake", {
    /// Sleep until the deadline (clock_nanosleep): no CPU while waiting, the host's
    /// wake-up latency in the tail.
    Sleep => "sleep",
    /// Sleep until `spin_us` before the deadline, then spin on the clock: on time, at the
    /// CPU cost of the spin (`spin_us` per period).
    Hybrid => "hybrid",
});

/// `[log]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LogSection {
    /// MCAP file to write; absent: `kraken-YYYYmmdd-HHMMSS.mcap` (the start, UTC) in the
    /// working directory. An existing file is never overwritten: the run is refused.
    pub path: Option<PathBuf>,
    /// `/tf` and `/kraken/markers` per second of controller time (the arm drawn in
    /// Foxglove: `/robot_description` and `/tf_static` once, at the start), computed on the
    /// log's writer thread from the logged joint angles; 0 leaves the robot topics out.
    /// Default 50; at most 500 (every sample).
    pub tf_rate_hz: f64,
}

impl Default for LogSection {
    fn default() -> Self {
        Self { path: None, tf_rate_hz: kraken_telemetry::log::DEFAULT_TF_RATE_HZ }
    }
}

impl LogSection {
    pub(super) fn validate(&self) -> Result<()> {
        let max = kraken_telemetry::log::MAX_TF_RATE_HZ;
        check(
            self.tf_rate_hz == 0.0 || (self.tf_rate_hz > 0.0 && self.tf_rate_hz <= max),
            "log.tf_rate_hz",
            self.tf_rate_hz,
            &format!("0 (no robot topics) or a rate in (0, {max}] Hz"),
        )
    }

    /// The log's path for a run that starts at `now`: `path`, or the name that carries the
    /// start time (with `-2`, `-3`, ... when a run in the same second took it).
    pub fn path_at(&self, now: jiff::Timestamp) -> PathBuf {
        if let Some(p) = &self.path {
            return p.clone();
        }
        let stem = format!("kraken-{}", now.strftime("%Y%m%d-%H%M%S"));
        (1..)
            .map(|k| PathBuf::from(if k == 1 { format!("{stem}.mcap") } else { format!("{stem}-{k}.mcap") }))
            .find(|p| !p.exists())
            .expect("an unused name")
    }
}

/// `[telemetry]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TelemetrySection {
    /// iceoryx2 instance name (services `kraken/<instance>/...`).
    pub instance: String,
}

impl Default for TelemetrySection {
    fn default() -> Self {
        Self { instance: "default".into() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::config::tests::err;

    /// The wake mode by name; the spin window within the period.
    #[test]
    fn the_wake_mode_and_its_spin_are_checked() {
        let c = Config::parse("").unwrap();
        assert_eq!((c.run_loop.wake, c.run_loop.spin()), (WakeKind::Sleep, None));
        // The embedded default wakes hybrid at 450 us, and is valid.
        let e = Config::embedded();
        assert_eq!(e.run_loop.spin(), Some(std::time::Duration::from_micros(450)));
        assert!(e.validate().is_ok());
        assert_eq!(Config { run_loop: LoopSection::default(), ..e }, Config::default());
        let c = Config::parse("[loop]\nwake = \"hybrid\"\nspin_us = 300.0").unwrap();
        assert_eq!(c.run_loop.spin(), Some(std::time::Duration::from_micros(300)));
        assert!(err("[loop]\nwake = \"spin\"").contains("loop.wake"));
        for bad in ["0.0", "-5.0", "2000.0", "nan"] {
            assert!(
                err(&format!("[loop]\nwake = \"hybrid\"\nspin_us = {bad}")).contains("loop.spin_us"),
                "{bad}"
            );
        }
        assert!(err("[loop]\nrate_hz = 1000.0\nspin_us = 1500.0").contains("less than the period (1000 us)"));
    }

    #[test]
    fn the_tf_rate_is_off_or_a_rate_up_to_the_sample_rate() {
        assert_eq!(Config::parse("").unwrap().log.tf_rate_hz, 50.0);
        for ok in ["0", "0.5", "100", "500"] {
            assert!(Config::parse(&format!("[log]\ntf_rate_hz = {ok}")).is_ok(), "{ok}");
        }
        for bad in ["-1", "501", "nan", "inf"] {
            let e = err(&format!("[log]\ntf_rate_hz = {bad}"));
            assert!(e.contains("log.tf_rate_hz") && e.contains("must be 0 (no robot topics)"), "{bad}: {e}");
        }
    }
}
