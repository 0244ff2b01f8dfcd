//! `kraken-ctl`: the Kraken arm's 500 Hz control loop.
//!
//! With no arguments it runs the embedded default: the simulated lab arm under admittance
//! control through a short scenario (tare, bell move, a virtual push at the tool, release,
//! hold) in real time, writes `kraken.mcap` and prints a summary. `--config FILE` chooses
//! model, gains, mode, scenario, HAL backend (`sim` or `jr3-q8`), log path and loop
//! settings (see `config/` for every key).

mod lock;
mod rt;
mod run;
mod scenario;

use anyhow::{Context, Result};
// The configuration lives in the library (so the fuzzer reaches it); `crate::config` here.
use clap::Parser;
use kraken_ctl::config;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The Kraken arm's 500 Hz control loop (the simulated lab arm by default).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// TOML configuration (model, gains, mode, scenario, HAL backend, log, loop).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop after this many seconds (default: the scenario's length).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Run the simulator without waiting for the clock.
    #[arg(long)]
    as_fast_as_possible: bool,
    /// MCAP log path (overrides log.path).
    #[arg(long, value_name = "PATH")]
    log: Option<PathBuf>,
}

/// Every signal whose default action ends the process and that a handler may catch: each
/// only raises the stop flag, so the loop ends as after SIGTERM (drives stopped, log
/// finished, summary printed, exit 0) instead of dying with the drives at their last volts.
/// A closed terminal (SIGHUP), a stray `kill -USR1` or a CPU-time limit (SIGXCPU) all stop
/// the arm safely. A file size limit (SIGXFSZ) is ignored instead: the log's write then
/// fails with EFBIG, which the log writer reports, and logging is not safety, so the arm
/// goes on being controlled (`[log]`: the summary says the log is incomplete).
/// SIGPIPE is left ignored (Rust's default: a write to a closed pipe fails instead);
/// SIGKILL cannot be caught, and SIGSEGV, SIGBUS, SIGILL, SIGFPE and SIGABRT mean this
/// process is broken and must not go on running code. (SIGPWR: a UPS says the power
/// fails.)
const STOP_SIGNALS: [i32; 11] = {
    use signal_hook::consts::signal::*;
    [SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGALRM, SIGXCPU, SIGVTALRM, SIGPROF, libc::SIGPWR]
};

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("kraken-ctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn real_main() -> Result<()> {
    let args = Args::parse();
    let cfg = match &args.config {
        Some(path) => config::Config::load(path)?,
        None => config::Config::embedded(),
    };
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        anyhow::bail!("--duration {d}: must be a positive number of seconds");
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in STOP_SIGNALS {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("installing the signal handlers")?;
    }
    let opts = run::RunOptions {
        duration_s: args.duration,
        as_fast_as_possible: args.as_fast_as_possible,
        log_path: args.log,
        stop,
    };
    ignore_file_size_signal()?;
    let summary = run::run(&cfg, &opts)?;
    // `kraken-ctl | head`: the run is over and its log finished when the summary is written,
    // so a reader that has gone ends the process as it would end a Unix tool (SIGPIPE, shell
    // status 141), without a panic.
    match writeln!(std::io::stdout().lock(), "{summary}") {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => die_of_sigpipe(),
        r => r.context("writing the summary")?,
    }
    // The run went on without its log; a script must still learn that the log is short.
    match summary.log_error {
        Some(e) => anyhow::bail!(e),
        None => Ok(()),
    }
}

/// `SIGXFSZ` ignored: a write past the file size limit fails with EFBIG instead of killing
/// the process with the drives at their last volts.
#[allow(unsafe_code)]
fn ignore_file_size_signal() -> Result<()> {
    use nix::sys::signal::{SigHandler, Signal, signal};
    // SAFETY: SIG_IGN installs no handler code; nothing else changes SIGXFSZ's disposition.
    unsafe { signal(Signal::SIGXFSZ, SigHandler::SigIgn) }.context("ignoring SIGXFSZ")?;
    Ok(())
}

/// Restore `SIGPIPE`'s default action (Rust ignores it) and raise it.
#[allow(unsafe_code)]
fn die_of_sigpipe() -> ! {
    use nix::sys::signal::{SigHandler, Signal, raise, signal};
    // SAFETY: the default action installs no handler code; no other thread changes SIGPIPE.
    let _ = unsafe { signal(Signal::SIGPIPE, SigHandler::SigDfl) };
    let _ = raise(Signal::SIGPIPE);
    std::process::exit(128 + Signal::SIGPIPE as i32)
}
