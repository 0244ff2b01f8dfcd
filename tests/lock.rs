//! One controller per card: a second kraken-ctl on the same simulated card refuses to
//! start, naming the first one's pid, before it creates a log or opens a service, and the
//! first runs its job to the end.

mod common;

use common::{host_cli, kraken_ctl, live_config, run};
use kraken_telemetry::log::read_log;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn a_second_kraken_ctl_on_the_same_card_is_refused_and_the_first_runs_on() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let instance = format!("test-{}-lock", std::process::id());
    let extra = format!("[log]\npath = \"{}\"\n[scenario]\nkind = \"hold\"\n", log.display());
    let cfg = live_config(dir.path(), &instance, &extra);
    let first = Command::new(kraken_ctl())
        .arg("--config")
        .arg(&cfg)
        .args(["--duration", "2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The first holds the card once its pid is in the lock file.
    let lock = dir.path().join(format!("kraken-ctl.sim-{instance}.lock"));
    let pid = first.id().to_string();
    let deadline = Instant::now() + Duration::from_secs(20);
    while std::fs::read_to_string(&lock).map(|t| t.trim() != pid).unwrap_or(true) {
        assert!(
            Instant::now() < deadline,
            "the first kraken-ctl never wrote its pid into {}",
            lock.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    let (ok, stdout, stderr) =
        run(Command::new(kraken_ctl()).arg("--config").arg(&cfg).args(["--duration", "1"]));
    assert!(!ok, "the second kraken-ctl ran: {stdout}");
    assert!(
        stderr.contains(&format!("is in use by kraken-ctl pid {pid}"))
            && stderr.contains("telemetry.instance"),
        "{stderr}"
    );
    // The first still serves its operator.
    let (ok, stdout, stderr) =
        run(host_cli().args(["set", "stiffness", "2", "--instance", &instance, "--timeout", "5"]));
    assert!(ok && stdout == "accepted\n", "{stdout}{stderr}");

    let out = first.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("faults: none"), "{stdout}");
    // The second did not touch the first's log: finished, and the whole 2 s of it there.
    let log = read_log(&log).unwrap();
    assert!(!log.truncated);
    assert!(log.joint_states.len() >= 900, "{} joint states in 2 s at 500 Hz", log.joint_states.len());
    // The lock goes with the process: the card is free again (a log of its own: the first
    // one is never overwritten).
    let again = dir.path().join("again.mcap");
    let (ok, _, stderr) = run(Command::new(kraken_ctl())
        .arg("--config")
        .arg(&cfg)
        .arg("--log")
        .arg(&again)
        .args(["--duration", "0.2", "--as-fast-as-possible"]));
    assert!(ok, "{stderr}");
}
