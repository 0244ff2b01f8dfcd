//! The operator station's heartbeat, as an ROV's pilot uses it: a kraken-ctl configured
//! with `[operator] heartbeat = "required"` refuses to start a mode without one (the
//! scenario's start and the operator's); with `host-cli heartbeat` running it starts; and
//! when that station dies (SIGKILL) the arm trips "operator lost" and holds (a stop 2), in
//! the log as in the summary.

mod common;

use common::{host_cli, kraken_ctl, live_config, run};
use kraken_telemetry::log::read_log;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Bit of `kraken_control::Fault::OperatorLost`.
const OPERATOR_LOST: u32 = 1 << 16;

#[test]
fn a_required_heartbeat_gates_the_modes_and_its_loss_holds_the_arm() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let instance = format!("test-{}-operator", std::process::id());
    let extra = format!(
        "[log]\npath = \"{}\"\n[scenario]\nkind = \"hold\"\n\
         [operator]\nheartbeat = \"required\"\nheartbeat_timeout_s = 0.5\n",
        log.display()
    );
    let cfg = live_config(dir.path(), &instance, &extra);
    let ctl = Command::new(kraken_ctl())
        .arg("--config")
        .arg(&cfg)
        .args(["--duration", "8"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let cli = |args: &[&str]| {
        let mut c = host_cli();
        c.args(args).args(["--instance", &instance, "--timeout", "5"]);
        run(&mut c)
    };
    // Until it is tared and ready, a start is refused for the phase; then for the operator.
    let deadline = Instant::now() + Duration::from_secs(20);
    let refusal = loop {
        let (ok, stdout, stderr) = cli(&["start", "admittance"]);
        assert!(!ok, "started without a heartbeat: {stdout}");
        if stdout.contains("heartbeat") || Instant::now() > deadline {
            break format!("{stdout}{stderr}");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(refusal.contains("refused: no operator heartbeat"), "{refusal}");

    let mut station = host_cli()
        .args(["heartbeat", "--rate-hz", "20", "--instance", &instance])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let (ok, stdout, stderr) = cli(&["start", "admittance"]);
    assert!(ok && stdout == "accepted\n", "{stdout}{stderr}");
    std::thread::sleep(Duration::from_millis(1000));
    station.kill().unwrap();
    let killed_at = Instant::now();
    station.wait().unwrap();

    let out = ctl.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(killed_at.elapsed() < Duration::from_secs(8), "kraken-ctl ran on too long to check");
    assert!(stdout.contains("faults: operator lost (first: operator lost"), "{stdout}");
    assert!(stderr.contains("refused: no operator heartbeat"), "the scenario's own start: {stderr}");
    // The station's first beat is named once, not every beat.
    assert_eq!(stderr.matches("heartbeat from host-cli@").count(), 1, "{stderr}");

    // In the log: running in admittance, then the fault with its stop 2, the arm held.
    let log = read_log(&log).unwrap();
    let cycles = &log.cycles;
    let ran = cycles.iter().position(|c| c.phase == 3 && c.mode == 2).expect("ran admittance");
    let tripped = cycles.iter().position(|c| c.faults & OPERATOR_LOST != 0).expect("tripped");
    assert!(tripped > ran + 400, "ran {} cycles before the loss", tripped - ran);
    let after = &cycles[tripped..];
    assert!(after.iter().all(|c| c.phase == 4 && c.stop == 2), "a stop 2 hold to the end");
    let q = &log.joint_states;
    let drift = q[tripped..]
        .iter()
        .flat_map(|s| s.position.iter().zip(&q[tripped].position).map(|(a, b)| (a - b).abs()))
        .fold(0.0_f64, f64::max);
    assert!(drift < 2e-3, "the hold moved {drift} rad");
}
