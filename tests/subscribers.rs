//! Subscribers that die, as they do on an ROV's topside: monitors and recorders killed
//! with SIGKILL, three times as many as the telemetry service has subscriber slots. Each
//! dead one's slot is freed by kraken-ctl's dead-node sweep, every new one attaches, and
//! the loop does not notice: the run ends normally, with no fault and its log whole.

mod common;

use common::{check_consistent, host_cli, kill, live_config, run_logging, wait_for};
use kraken_telemetry::ipc::{DEAD_NODE_SWEEP, MAX_SUBSCRIBERS};
use kraken_telemetry::log::read_log;
use std::io::Read;
use std::path::Path;
use std::process::{Child, ChildStdout, Stdio};

const ROUNDS: usize = 3;

/// A subscriber process and what keeps it alive until it is killed (a monitor's stdout:
/// closing it would end the monitor by SIGPIPE, not by SIGKILL).
struct Subscriber {
    child: Child,
    _stdout: Option<ChildStdout>,
}

/// A `host-cli monitor`, once it has drawn its first table (it has a subscriber slot and
/// receives samples).
fn monitor(instance: &str) -> Subscriber {
    let mut child = host_cli()
        .args(["monitor", "--rate", "50", "--instance", instance, "--timeout", "10"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    let header = format!("kraken-ctl '{instance}'");
    while !String::from_utf8_lossy(&seen).contains(&header) {
        let n = stdout.read(&mut buf).unwrap();
        if n == 0 {
            let out = child.wait_with_output().unwrap();
            panic!("the monitor did not attach: {}", String::from_utf8_lossy(&out.stderr));
        }
        seen.extend_from_slice(&buf[..n]);
    }
    Subscriber { child, _stdout: Some(stdout) }
}

/// A `host-cli record`, once it has its first sample (it creates the file then).
fn recorder(instance: &str, out: &Path) -> Subscriber {
    let child = host_cli()
        .args(["record", "--instance", instance, "--timeout", "10"])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(out, 1);
    Subscriber { child, _stdout: None }
}

#[test]
fn killed_subscribers_are_cleaned_up_and_new_ones_attach() {
    let dir = tempfile::tempdir().unwrap();
    let instance = format!("test-{}-subs", std::process::id());
    let cfg = live_config(dir.path(), &instance, "");
    let main_log = dir.path().join("main.mcap");
    let ctl = run_logging(&cfg, &main_log, "30");
    let mut killed = 0u64;
    for round in 0..ROUNDS {
        // Every slot taken, half by monitors and half by recorders: with the previous
        // round's dead still registered, the first of these could not attach.
        let mut recordings = Vec::new();
        let subs: Vec<Subscriber> = (0..MAX_SUBSCRIBERS)
            .map(|k| {
                if k % 2 == 0 {
                    monitor(&instance)
                } else {
                    let out = dir.path().join(format!("recorded-{round}-{k}.mcap"));
                    let sub = recorder(&instance, &out);
                    recordings.push(out);
                    sub
                }
            })
            .collect();
        for sub in subs {
            kill(sub.child);
            killed += 1;
        }
        for out in &recordings {
            let read = read_log(out).unwrap_or_else(|e| panic!("{}: {e:#}", out.display()));
            check_consistent(&read, &out.display().to_string());
        }
        // Nothing else starts now: the dead are kraken-ctl's to sweep.
        std::thread::sleep(DEAD_NODE_SWEEP * 3);
    }
    // One more, after all that.
    let mut last = monitor(&instance);
    last.child.kill().unwrap();
    last.child.wait().unwrap();

    let out = ctl.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("faults: none"), "{stdout}");
    let removed: u64 = stdout
        .split("operator commands answered; ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count of removed nodes in {stdout}"));
    println!("{killed} subscribers killed; kraken-ctl removed {removed} dead nodes\n{stdout}");
    assert!(removed >= killed, "{killed} killed, {removed} removed by kraken-ctl");
    let whole = read_log(&main_log).unwrap();
    assert!(!whole.truncated);
    check_consistent(&whole, "the main run");
}
