//! The real-time side: periods, real-time scheduling and histograms of timing.
//!
//! Absolute-deadline periods on `CLOCK_MONOTONIC`, real-time scheduling when the system
//! allows it, and fixed-size histograms of timing.

use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};
use std::time::Duration;

/// Monotonic time (ns).
pub(crate) fn now_ns() -> u64 {
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map_or(0, |t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
}

/// A periodic timer with absolute deadlines: no drift, missed periods skipped and counted.
///
/// It sleeps until each deadline, or (hybrid, [`Periodic::with_spin`]) until `spin` before
/// it and then spins on the clock: a sleeping thread wakes when the kernel (in a virtual
/// machine, the hypervisor) gets round to it, hundreds of microseconds late at the tail; a
/// spinning one is already running at the deadline, at the price of the spin's CPU time.
#[derive(Debug)]
pub(crate) struct Periodic {
    period_ns: u64,
    next_ns: u64,
    last_wake_ns: u64,
    overruns: u32,
    spin_ns: Option<u64>,
    spun_ns: u64,
}

/// What one wake-up was like.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Wake {
    /// Time of waking (ns).
    pub now_ns: u64,
    /// How late after the deadline (ns).
    pub late_ns: u64,
    /// Since the previous wake (ns).
    pub period_ns: u64,
    /// Whole periods skipped because the loop fell behind.
    pub skipped: u64,
    /// CPU time spun on the clock before this deadline (ns; 0 sleeping).
    pub spun_ns: u64,
}

impl Periodic {
    /// A timer whose first deadline is one period from now.
    pub(crate) fn new(period: Duration) -> Self {
        let period_ns = period.as_nanos() as u64;
        let now = now_ns();
        Self {
            period_ns,
            next_ns: now + period_ns,
            last_wake_ns: now,
            overruns: 0,
            spin_ns: None,
            spun_ns: 0,
        }
    }

    /// Hybrid wake: sleep until `spin` before each deadline, then spin on the clock.
    pub(crate) fn with_spin(mut self, spin: Duration) -> Self {
        self.spin_ns = Some((spin.as_nanos() as u64).min(self.period_ns));
        self
    }

    /// Wait for the next deadline (returns at once when already past it); never returns
    /// before it when spinning.
    pub(crate) fn wait(&mut self) -> Wake {
        let deadline = self.next_ns;
        let spun = match self.spin_ns {
            None => {
                sleep_until(deadline);
                0
            }
            Some(spin) => {
                sleep_until(deadline.saturating_sub(spin));
                let from = now_ns();
                let mut now = from;
                while now < deadline {
                    std::hint::spin_loop();
                    now = now_ns();
                }
                now - from
            }
        };
        self.spun_ns += spun;
        Wake { spun_ns: spun, ..self.advance(now_ns()) }
    }

    /// CPU time spent spinning so far (ns).
    pub(crate) fn spun_ns(&self) -> u64 {
        self.spun_ns
    }

    /// Account for a wake-up at `now` without sleeping (for as-fast-as-possible runs).
    pub(crate) fn advance(&mut self, now: u64) -> Wake {
        let late = now.saturating_sub(self.next_ns);
        let skipped = late / self.period_ns;
        if skipped > 0 {
            self.overruns += 1;
        }
        let wake = Wake {
            now_ns: now,
            late_ns: late,
            period_ns: now.saturating_sub(self.last_wake_ns),
            skipped,
            spun_ns: 0,
        };
        self.next_ns += (skipped + 1) * self.period_ns;
        self.last_wake_ns = now;
        wake
    }

    /// Cycles that overran their deadline.
    pub(crate) fn overruns(&self) -> u32 {
        self.overruns
    }
}

/// Sleep until the monotonic time `deadline_ns` (at once when it has passed). EINTR (a
/// signal) just ends the sleep early; the caller's lateness check is what counts.
fn sleep_until(deadline_ns: u64) {
    let t = TimeSpec::new((deadline_ns / 1_000_000_000) as i64, (deadline_ns % 1_000_000_000) as i64);
    let _ = clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &t);
}

/// Microsecond histogram up to 100 ms, fixed size (no allocation once made).
#[derive(Clone, Debug)]
pub(crate) struct Histogram {
    buckets: Box<[u32; 100_000]>,
    over: u64,
    count: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self { buckets: Box::new([0; 100_000]), over: 0, count: 0, max_ns: 0 }
    }
}

impl Histogram {
    /// Record a value (ns).
    pub(crate) fn record(&mut self, ns: u64) {
        let us = (ns / 1000) as usize;
        match self.buckets.get_mut(us) {
            Some(b) => *b = b.saturating_add(1),
            None => self.over += 1,
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Values recorded.
    pub(crate) fn count(&self) -> u64 {
        self.count
    }

    /// Largest value (ns).
    #[cfg(test)]
    pub(crate) fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The `p` quantile (0..1) in microseconds (upper edge of its bucket).
    pub(crate) fn quantile_us(&self, p: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = (p * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += u64::from(*n);
            if seen >= target {
                return (us + 1) as f64;
            }
        }
        self.max_ns as f64 / 1000.0
    }

    /// "p50 .. p99 .. p99.9 .. max" in microseconds.
    pub(crate) fn summary(&self) -> String {
        format!(
            "p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.1} us ({} samples)",
            self.quantile_us(0.5),
            self.quantile_us(0.99),
            self.quantile_us(0.999),
            self.max_ns as f64 / 1000.0,
            self.count
        )
    }
}

/// What real-time setup achieved.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub(crate) struct RtStatus {
    /// SCHED_FIFO granted.
    pub fifo: bool,
    /// Memory locked.
    pub locked: bool,
    /// Pinned to a CPU.
    pub pinned: Option<usize>,
    /// The CPUs the log writer and relay threads were left to (the loop's kept off them).
    pub helpers_on: Option<Vec<usize>>,
    /// `/dev/cpu_dma_latency` held at 0.
    pub dma_latency_held: bool,
    /// The kernel is PREEMPT_RT.
    pub preempt_rt: bool,
    /// Why something was refused.
    pub warnings: Vec<String>,
}

impl RtStatus {
    /// One line: what the loop got ("SCHED_FIFO 50, memory locked, loop on CPU 1, ...").
    pub(crate) fn describe(&self) -> String {
        let mut parts = vec![if self.fifo { "SCHED_FIFO" } else { "normal priority" }.to_owned()];
        if self.locked {
            parts.push("memory locked".into());
        }
        if let Some(c) = self.pinned {
            parts.push(format!("loop on CPU {c}"));
        }
        if let Some(cpus) = &self.helpers_on {
            let list: Vec<String> = cpus.iter().map(usize::to_string).collect();
            parts.push(format!("log writer and relay on CPU {}", list.join(",")));
        }
        if self.dma_latency_held {
            parts.push("cpu_dma_latency held at 0".into());
        }
        parts.push(if self.preempt_rt { "PREEMPT_RT kernel" } else { "kernel not PREEMPT_RT" }.into());
        parts.join(", ")
    }
}

/// `/dev/cpu_dma_latency` held at 0 us for as long as this lives (the kernel's PM QoS: no
/// CPU enters an idle state whose exit takes longer, as cyclictest does while it measures).
/// Closing the file (drop) releases it.
#[derive(Debug)]
pub(crate) struct DmaLatency(#[allow(dead_code)] std::fs::File);

/// Open `/dev/cpu_dma_latency` and ask for 0 us.
fn hold_cpu_dma_latency() -> std::io::Result<DmaLatency> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new().write(true).open("/dev/cpu_dma_latency")?;
    f.write_all(&0i32.to_ne_bytes())?;
    Ok(DmaLatency(f))
}

/// Whether the running kernel is PREEMPT_RT (`/sys/kernel/realtime` is 1 there; older
/// patch sets only say so in `/proc/version`).
pub(crate) fn kernel_is_preempt_rt() -> bool {
    let flag = std::fs::read_to_string("/sys/kernel/realtime").is_ok_and(|s| s.trim() == "1");
    flag || std::fs::read_to_string("/proc/version").is_ok_and(|v| v.contains("PREEMPT_RT"))
}

/// Keep threads the calling thread spawns from now on off `cpu`: its affinity becomes the
/// CPUs it may use less `cpu` (threads inherit it). Called before the log writer and relay
/// threads start, and followed by pinning the loop to `cpu`. Returns the CPUs left.
///
/// # Errors
/// `cpu` is the only CPU allowed (the helpers then share it), or the kernel refused.
pub(crate) fn keep_helpers_off(cpu: usize) -> Result<Vec<usize>, String> {
    use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
    use nix::unistd::Pid;
    let allowed = sched_getaffinity(Pid::from_raw(0)).map_err(|e| format!("affinity unreadable ({e})"))?;
    let mut others = CpuSet::new();
    let mut left = Vec::new();
    for c in (0..CpuSet::count()).filter(|&c| c != cpu && allowed.is_set(c).unwrap_or(false)) {
        others.set(c).map_err(|e| format!("CPU {c}: {e}"))?;
        left.push(c);
    }
    if left.is_empty() {
        return Err(format!(
            "CPU {cpu} is the only one allowed: the log writer and relay share it with the loop"
        ));
    }
    sched_setaffinity(Pid::from_raw(0), &others)
        .map_err(|e| format!("the log writer and relay not kept off CPU {cpu} ({e})"))?;
    Ok(left)
}

/// Ask for SCHED_FIFO at `priority`, `mlockall`, pinning, and (`dma_latency`) the CPUs
/// out of deep idle states; each refusal becomes a warning and the loop runs as it can.
/// The returned guard holds the idle-state request until it is dropped.
pub(crate) fn setup_realtime(
    priority: i32,
    cpu: Option<usize>,
    dma_latency: bool,
) -> (RtStatus, Option<DmaLatency>) {
    use nix::sched::{CpuSet, sched_setaffinity};
    use nix::sys::mman::{MlockAllFlags, mlockall};
    use nix::unistd::Pid;
    let mut st = RtStatus { preempt_rt: kernel_is_preempt_rt(), ..RtStatus::default() };
    match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
        Ok(()) => st.locked = true,
        Err(e) => st.warnings.push(format!("mlockall refused ({e}): pages may fault in the loop")),
    }
    // The kernel pads the sleeps of normal threads by a timer slack (50 us by default):
    // ask for none, whatever the scheduling class.
    if !set_timer_slack_ns(1) {
        st.warnings.push(format!("timer slack not reduced ({})", std::io::Error::last_os_error()));
    }
    if set_fifo(priority) {
        st.fifo = true;
    } else {
        st.warnings.push(format!(
            "SCHED_FIFO priority {priority} refused ({}): running at normal priority",
            std::io::Error::last_os_error()
        ));
    }
    if let Some(c) = cpu {
        let mut set = CpuSet::new();
        match set.set(c).and_then(|()| sched_setaffinity(Pid::from_raw(0), &set)) {
            Ok(()) => st.pinned = Some(c),
            Err(e) => st.warnings.push(format!("pinning to CPU {c} refused ({e})")),
        }
    }
    let guard = if dma_latency {
        match hold_cpu_dma_latency() {
            Ok(g) => {
                st.dma_latency_held = true;
                Some(g)
            }
            Err(e) => {
                st.warnings.push(format!(
                    "/dev/cpu_dma_latency not held at 0 ({e}): idle states may add wake-up latency"
                ));
                None
            }
        }
    } else {
        None
    };
    if !st.preempt_rt {
        st.warnings.push(
            "the kernel is not PREEMPT_RT: wake-up latency is the kernel's best effort (docs/realtime.md)"
                .into(),
        );
    }
    (st, guard)
}

/// The calling thread's timer slack (ns).
#[allow(unsafe_code)]
fn set_timer_slack_ns(ns: u64) -> bool {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and touches no memory of ours.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) == 0 }
}

/// SCHED_FIFO for the calling thread (nix 0.32 has no wrapper for it).
#[allow(unsafe_code)]
fn set_fifo(priority: i32) -> bool {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: `param` is a valid `sched_param` that lives across the call; pid 0 is the
    // calling thread; the call only reads it.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Threads started after `keep_helpers_off(c)` run anywhere the process may but on `c`
    /// (where there are other CPUs to run on).
    #[test]
    fn helpers_started_after_keep_off_the_loop_cpu() {
        use nix::sched::sched_getaffinity;
        use nix::unistd::Pid;
        std::thread::spawn(|| {
            let allowed = sched_getaffinity(Pid::from_raw(0)).unwrap();
            let cpus: Vec<usize> =
                (0..nix::sched::CpuSet::count()).filter(|&c| allowed.is_set(c).unwrap_or(false)).collect();
            let loop_cpu = *cpus.last().unwrap();
            match keep_helpers_off(loop_cpu) {
                Ok(left) => {
                    assert_eq!(left, cpus[..cpus.len() - 1]);
                    let helper = std::thread::spawn(|| sched_getaffinity(Pid::from_raw(0)).unwrap());
                    let mask = helper.join().unwrap();
                    assert!(!mask.is_set(loop_cpu).unwrap());
                    assert!(left.iter().all(|&c| mask.is_set(c).unwrap()));
                }
                Err(why) => assert!(cpus.len() == 1 && why.contains("only one"), "{why}"),
            }
        })
        .join()
        .unwrap();
    }

    /// The summary's line names what the loop got.
    #[test]
    fn the_status_line_names_what_was_granted() {
        let st = RtStatus {
            fifo: true,
            locked: true,
            pinned: Some(1),
            helpers_on: Some(vec![0, 2]),
            dma_latency_held: true,
            preempt_rt: false,
            warnings: vec![],
        };
        assert_eq!(
            st.describe(),
            "SCHED_FIFO, memory locked, loop on CPU 1, log writer and relay on CPU 0,2, \
             cpu_dma_latency held at 0, kernel not PREEMPT_RT"
        );
        assert_eq!(RtStatus::default().describe(), "normal priority, kernel not PREEMPT_RT");
    }

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = Histogram::default();
        for us in 0..1000u64 {
            h.record(us * 1000 + 500);
        }
        assert_eq!(h.quantile_us(0.5), 500.0);
        assert_eq!(h.quantile_us(0.99), 990.0);
        assert_eq!(h.max_ns(), 999_500);
        h.record(200_000_000);
        assert_eq!(h.count(), 1001);
    }

    /// Hybrid wake: every wait ends at or after its deadline (the spin reads the clock
    /// until it has passed), the deadlines stay on their grid, and the spin's time is
    /// counted.
    #[test]
    fn a_hybrid_wait_never_wakes_early_and_counts_its_spin() {
        let period = Duration::from_millis(2);
        let mut p = Periodic::new(period).with_spin(Duration::from_micros(300));
        let mut deadline = p.next_ns;
        for _ in 0..20 {
            let w = p.wait();
            assert!(w.now_ns >= deadline, "woke {} ns early", deadline - w.now_ns);
            let next = deadline + (w.skipped + 1) * 2_000_000;
            assert_eq!(p.next_ns, next, "the deadlines stay on their grid");
            deadline = next;
        }
        assert!(p.spun_ns() > 0, "it spun");
        assert!(p.spun_ns() <= 20 * 2_000_000, "at most the periods: {}", p.spun_ns());
        // A spin window longer than the period is the period: the timer never sleeps.
        let p = Periodic::new(period).with_spin(Duration::from_millis(5));
        assert_eq!(p.spin_ns, Some(2_000_000));
    }

    #[test]
    fn a_late_wake_skips_whole_periods() {
        let mut p = Periodic::new(Duration::from_millis(2));
        let start = p.next_ns;
        let w = p.advance(start + 5_000_000);
        assert_eq!(w.skipped, 2);
        assert_eq!(p.next_ns, start + 6_000_000);
        assert_eq!(p.overruns(), 1);
        let w = p.advance(start + 6_000_100);
        assert_eq!((w.skipped, w.late_ns), (0, 100));
    }
}
