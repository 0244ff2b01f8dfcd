//! What the relay says on the terminal: kraken-ctl's liveness and the status line.

use std::io::Write;
use std::time::{Duration, Instant};

/// Whether kraken-ctl is publishing: it has stopped after a quiet spell of the timeout (at
/// least 0.2 s), and is back with its next sample; each change said once on stderr.
pub(super) struct Liveness {
    quiet_after: Duration,
    last_sample: Instant,
    publishing: bool,
}

impl Liveness {
    pub(super) fn new(timeout: Duration) -> Self {
        Self {
            quiet_after: timeout.max(Duration::from_millis(200)),
            last_sample: Instant::now(),
            publishing: true,
        }
    }

    /// `n` samples arrived at `now` from `instance`; `nl` ends a status line drawn in place.
    pub(super) fn note(&mut self, n: usize, now: Instant, instance: &str, nl: &str) {
        if n > 0 {
            self.last_sample = now;
            if !self.publishing {
                self.publishing = true;
                eprintln!("{nl}host-cli: kraken-ctl '{instance}' is publishing again; relaying");
            }
        } else if self.publishing && now.duration_since(self.last_sample) > self.quiet_after {
            self.publishing = false;
            eprintln!(
                "{nl}host-cli: kraken-ctl '{instance}' stopped publishing; the server stays up and waits for it"
            );
        }
    }
}

/// The periodic status on stdout: on a terminal one line redrawn in place every 0.5 s,
/// else a line every 10 s.
pub(super) struct StatusLine {
    terminal: bool,
    /// Ends the line drawn in place before other output (empty off a terminal).
    pub(super) nl: &'static str,
    every: Duration,
    next: Instant,
}

impl StatusLine {
    pub(super) fn new(terminal: bool) -> Self {
        let every = if terminal { Duration::from_millis(500) } else { Duration::from_secs(10) };
        Self { terminal, nl: if terminal { "\n" } else { "" }, every, next: Instant::now() + every }
    }

    /// Whether a status is due at `now` (then the next one is due a period later).
    pub(super) fn due(&mut self, now: Instant) -> bool {
        if now < self.next {
            return false;
        }
        self.next = now + self.every;
        true
    }

    /// Write `line` and flush.
    ///
    /// # Errors
    /// Stdout cannot be written (a closed pipe).
    pub(super) fn print(&self, out: &mut impl Write, line: &str) -> std::io::Result<()> {
        if self.terminal {
            write!(out, "\r{line}   ")?;
        } else {
            writeln!(out, "{line}")?;
        }
        out.flush()
    }
}

pub(super) fn status(relayed: u64, lost: u64, clients: usize) -> String {
    format!("relayed {relayed} samples, lost {lost}, {clients} Foxglove client(s)")
}
