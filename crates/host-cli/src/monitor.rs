//! `host-cli monitor`: a live table of kraken-ctl's telemetry, redrawn a few times a second.

use crate::common::Context;
use kraken_telemetry::TelemetrySample;
use kraken_telemetry::ipc::{fault_names, mode_name, phase_name};
use std::fmt::Write as _;
use std::io::Write as _;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How to show the telemetry.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    /// Redraws per second (0.2 to 50).
    #[arg(long, default_value_t = 4.0, value_parser = parse_rate)]
    rate: f64,
    /// Print one table (after one redraw period, for the rate) and exit.
    #[arg(long)]
    once: bool,
}

fn parse_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(hz) if (0.2..=50.0).contains(&hz) => Ok(hz),
        _ => Err(format!("{s} is not a rate in 0.2..=50 Hz")),
    }
}

/// What the table shows besides the sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Stats {
    /// Samples per second over the last redraw period.
    pub(crate) rate_hz: f64,
    /// Samples received so far.
    pub(crate) received: u64,
    /// Samples this monitor lost (gaps in the cycle numbers).
    pub(crate) lost: u64,
    /// Time since the last sample, when it is suspiciously long.
    pub(crate) stale: Option<Duration>,
}

/// Watch the telemetry until interrupted (or once).
pub(crate) fn run(ctx: &Context, args: &Args) -> anyhow::Result<ExitCode> {
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut sub = crate::link::Telemetry::open(ctx, kraken_telemetry::ipc::SUBSCRIBER_BUFFER)?;
    let Some(mut latest) = crate::link::first_sample(ctx, &mut sub, None)? else {
        return Ok(ExitCode::SUCCESS);
    };
    let mut window = Instant::now();
    let mut last_sample = window;
    let mut next = window + period;
    let mut out = std::io::stdout().lock();
    loop {
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += period;
        let n = sub.receive_all(|s| latest = *s)?;
        let now = Instant::now();
        let rate_hz = n as f64 / now.duration_since(window).as_secs_f64().max(1e-9);
        window = now;
        if n > 0 {
            last_sample = now;
        }
        let silent = now.duration_since(last_sample);
        let stats = Stats {
            rate_hz,
            received: sub.received(),
            lost: sub.lost(),
            stale: (silent > (3 * period).max(Duration::from_millis(500))).then_some(silent),
        };
        let table = render(&ctx.instance, &latest, &stats);
        if args.once {
            write!(out, "{table}")?;
            return Ok(ExitCode::SUCCESS);
        }
        // Clear the screen, cursor home, table.
        write!(out, "\x1b[2J\x1b[H{table}")?;
        out.flush()?;
    }
}

/// The table of one sample.
pub(crate) fn render(instance: &str, s: &TelemetrySample, stats: &Stats) -> String {
    let mut t = String::with_capacity(4096);
    // Writing to a String cannot fail.
    let _ = write_table(&mut t, instance, s, stats);
    t
}

fn write_table(t: &mut String, instance: &str, s: &TelemetrySample, stats: &Stats) -> std::fmt::Result {
    writeln!(
        t,
        "kraken-ctl '{instance}'   cycle {}   t {:.3} s   {:.1} samples/s   received {}   lost {}",
        s.cycle,
        s.time_ns as f64 * 1e-9,
        stats.rate_hz,
        stats.received,
        stats.lost
    )?;
    if let Some(silent) = stats.stale {
        writeln!(t, "!! no telemetry for {:.1} s: kraken-ctl stopped or stalled", silent.as_secs_f64())?;
    }
    let mode = mode_name(u32::from(s.mode)).unwrap_or("-");
    let faults: Vec<&str> = fault_names(s.faults).collect();
    let faults = if s.faults == 0 { "none".to_owned() } else { faults.join(", ") };
    writeln!(t, "phase {}   mode {mode}   faults {faults}", phase_name(s.phase))?;
    let us = |ns: u32| f64::from(ns) * 1e-3;
    writeln!(
        t,
        "timing [us]   wake late {:.1}   compute {:.1}   period {:.1}   overruns {}   sensor counter {}",
        us(s.timing.wake_late_ns),
        us(s.timing.compute_ns),
        us(s.timing.period_ns),
        s.timing.overruns,
        s.sensor_counter
    )?;
    writeln!(t)?;
    writeln!(
        t,
        "joint {:>11} {:>11} {:>11} {:>13} {:>10}",
        "q [rad]", "q_cmd [rad]", "qd [rad/s]", "torque [N·m]", "volts [V]"
    )?;
    for j in 0..s.joints() {
        writeln!(
            t,
            "{:>5} {:>11.4} {:>11.4} {:>11.4} {:>13.3} {:>10.3}",
            j + 1,
            s.q[j],
            s.q_cmd[j],
            s.qd[j],
            s.torque_cmd[j],
            s.volts[j]
        )?;
    }
    writeln!(t)?;
    writeln!(
        t,
        "wrench   {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "Fx [N]", "Fy [N]", "Fz [N]", "Mx [N·m]", "My [N·m]", "Mz [N·m]"
    )?;
    for (name, w) in [("raw", &s.wrench_raw), ("external", &s.wrench_ext)] {
        write!(t, "{name:<8}")?;
        for v in w {
            write!(t, " {v:>10.3}")?;
        }
        writeln!(t)?;
    }
    writeln!(
        t,
        "tool force [N]   Fx {:.3}   Fy {:.3}   Fz {:.3}   unexplained {:.1} %",
        s.tool_force[0],
        s.tool_force[1],
        s.tool_force[2],
        s.unexplained * 100.0
    )?;
    // The gripper, when the arm has one.
    if s.gripper_state != 0 {
        let state = match s.gripper_state {
            1 => "released",
            2 => "moving",
            3 => "gripping",
            4 => "holding",
            5 => "opening unreadable",
            _ => "unknown state",
        };
        writeln!(
            t,
            "gripper          {state}   opening {:.1} mm   grip {:.1} N",
            s.gripper_width * 1e3,
            s.gripper_force
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_decodes_names_and_shows_every_joint() {
        let mut s = TelemetrySample {
            dof: 2,
            phase: 4,
            mode: 255,
            faults: (1 << 5) | (1 << 11),
            ..Default::default()
        };
        s.q[..2].copy_from_slice(&[0.1234, -1.5]);
        s.torque_cmd[1] = 12.345;
        s.wrench_ext[2] = -3.25;
        s.timing.compute_ns = 85_000;
        let stats = Stats { rate_hz: 500.0, received: 10, lost: 2, stale: Some(Duration::from_secs(2)) };
        let t = render("arm", &s, &stats);
        assert!(t.contains("phase fault   mode -   faults sensor stale, collision"), "{t}");
        assert!(t.contains("500.0 samples/s   received 10   lost 2"), "{t}");
        assert!(t.contains("no telemetry for 2.0 s"), "{t}");
        assert!(t.contains("compute 85.0"), "{t}");
        let joints: Vec<&str> = t.lines().filter(|l| l.starts_with("    ")).collect();
        assert_eq!(joints.len(), 2, "{t}");
        assert!(
            joints[0].contains("0.1234") && joints[1].contains("-1.5000") && joints[1].contains("12.345")
        );
        assert!(t.lines().any(|l| l.starts_with("external") && l.contains("-3.250")), "{t}");
        let running = TelemetrySample { phase: 3, mode: 2, ..s };
        let t = render("arm", &running, &Stats { stale: None, ..stats });
        assert!(t.contains("phase running   mode Cartesian admittance"), "{t}");
        assert!(!t.contains("no telemetry"), "{t}");
        assert!(!t.contains("gripper"), "no gripper, no line: {t}");
        let gripping =
            TelemetrySample { gripper_state: 4, gripper_width: 0.0385, gripper_force: 30.0, ..running };
        let t = render("arm", &gripping, &Stats { stale: None, ..stats });
        assert!(t.contains("gripper          holding   opening 38.5 mm   grip 30.0 N"), "{t}");
    }

    #[test]
    fn rates_outside_the_range_are_refused() {
        assert_eq!(parse_rate("4"), Ok(4.0));
        assert!(parse_rate("0").is_err());
        assert!(parse_rate("100").is_err());
        assert!(parse_rate("nan").is_err());
    }
}
