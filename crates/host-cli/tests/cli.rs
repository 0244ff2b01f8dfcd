//! The built `host-cli` against telemetry and a command server run by the test: `monitor
//! --once` prints the published values, and each command arrives as sent and prints the
//! server's verdict with exit code 0 or 1. Each test has its own instance name.

use kraken_telemetry::ipc::{CommandKind, CommandReply, CommandServer, OperatorCommand, TelemetryPublisher};
use kraken_telemetry::{CycleTiming, TelemetrySample};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::Duration;

fn instance(test: &str) -> String {
    format!("cli-{}-{test}", std::process::id())
}

fn host_cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host-cli")).args(args).output().expect("host-cli runs")
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Stops and joins a background thread when dropped (also when an assertion fails).
struct Background<T> {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<T>>,
}

impl<T> Background<T> {
    fn finish(mut self) -> T {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.take().unwrap().join().unwrap()
    }
}

impl<T> Drop for Background<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn known_sample(cycle: u64) -> TelemetrySample {
    let mut s = TelemetrySample {
        time_ns: 12_345_678_900,
        cycle,
        dof: 2,
        phase: 3,
        mode: 1,
        faults: (1 << 2) | (1 << 12),
        sensor_counter: 4242,
        unexplained: 0.125,
        timing: CycleTiming {
            wake_late_ns: 12_300,
            compute_ns: 85_000,
            period_ns: 2_000_000,
            overruns: 3,
            spin_ns: 0,
        },
        ..Default::default()
    };
    s.q[..2].copy_from_slice(&[0.1234, -1.5]);
    s.q_cmd[..2].copy_from_slice(&[0.125, -1.25]);
    s.qd[..2].copy_from_slice(&[0.0625, 2.5]);
    s.torque_cmd[..2].copy_from_slice(&[10.125, -7.5]);
    s.volts[..2].copy_from_slice(&[1.375, -0.625]);
    s.wrench_raw = [1.5, 2.5, 3.5, 0.25, 0.5, 0.75];
    s.wrench_ext = [-4.5, 5.5, -6.5, 0.125, -0.375, 0.625];
    s.tool_force = [7.25, -8.25, 9.25];
    s
}

/// Publish `known_sample` at about 1 kHz until stopped.
fn publish_in_background(name: &str) -> Background<u64> {
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = mpsc::channel();
    let handle = {
        let (name, stop) = (name.to_owned(), stop.clone());
        std::thread::spawn(move || {
            let mut publisher = TelemetryPublisher::create(&name).unwrap();
            ready_tx.send(()).unwrap();
            let mut cycle = 0;
            while !stop.load(Ordering::Relaxed) {
                publisher.publish(&known_sample(cycle)).unwrap();
                cycle += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
            cycle
        })
    };
    ready.recv().unwrap();
    Background { stop, handle: Some(handle) }
}

#[test]
fn monitor_once_prints_the_published_values() {
    let name = instance("monitor");
    let publisher = publish_in_background(&name);
    let out = host_cli(&["monitor", "--once", "--instance", &name, "--timeout", "10", "--rate", "5"]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(!stdout.contains('\x1b'), "no ANSI codes in --once: {stdout:?}");
    for expected in [
        format!("kraken-ctl '{name}'"),
        "t 12.346 s".to_owned(),
        "phase running   mode joint admittance   faults torque limit, overrun".to_owned(),
        "wake late 12.3   compute 85.0   period 2000.0   overruns 3   sensor counter 4242".to_owned(),
        "tool force [N]   Fx 7.250   Fy -8.250   Fz 9.250   unexplained 12.5 %".to_owned(),
    ] {
        assert!(stdout.contains(&expected), "missing {expected:?} in\n{stdout}");
    }
    let rows: Vec<Vec<&str>> =
        stdout.lines().filter(|l| l.starts_with("    ")).map(|l| l.split_whitespace().collect()).collect();
    assert_eq!(
        rows,
        [
            ["1", "0.1234", "0.1250", "0.0625", "10.125", "1.375"],
            ["2", "-1.5000", "-1.2500", "2.5000", "-7.500", "-0.625"],
        ],
        "{stdout}"
    );
    let wrench = |prefix: &str| -> Vec<String> {
        let line = stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_default();
        line.split_whitespace().skip(1).map(str::to_owned).collect()
    };
    assert_eq!(wrench("raw"), ["1.500", "2.500", "3.500", "0.250", "0.500", "0.750"]);
    assert_eq!(wrench("external"), ["-4.500", "5.500", "-6.500", "0.125", "-0.375", "0.625"]);
    // About 1 kHz arrives: far more than nothing, far less than impossible.
    let rate: f64 = stdout.split(" samples/s").next().unwrap().rsplit(' ').next().unwrap().parse().unwrap();
    assert!((50.0..5000.0).contains(&rate), "{rate} samples/s\n{stdout}");
    assert!(publisher.finish() > 0);
}

#[test]
fn monitor_without_kraken_ctl_fails_clearly() {
    let name = instance("monitor-nobody");
    let out = host_cli(&["monitor", "--once", "--instance", &name, "--timeout", "0.3"]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stderr.contains(&format!("no telemetry on 'kraken/{name}/telemetry' within 0.3 s")), "{stderr}");
    assert!(stderr.contains("is kraken-ctl running"), "{stderr}");
}

/// A controller stand-in: stiffness 0..=100 accepted, anything else refused; every command
/// seen goes back to the test.
fn serve_in_background(name: &str) -> (Background<usize>, mpsc::Receiver<OperatorCommand>) {
    let stop = Arc::new(AtomicBool::new(false));
    let (seen_tx, seen) = mpsc::channel();
    let (ready_tx, ready) = mpsc::channel();
    let handle = {
        let (name, stop) = (name.to_owned(), stop.clone());
        std::thread::spawn(move || {
            // Every command on its service, `stop` on its own.
            let mut servers =
                [CommandServer::create(&name).unwrap(), CommandServer::create_stop(&name).unwrap()];
            ready_tx.send(()).unwrap();
            let mut answered = 0;
            while !stop.load(Ordering::Relaxed) {
                for server in &mut servers {
                    answered += server
                        .poll(|req| {
                            let cmd = &req.command;
                            assert!(req.client().starts_with("host-cli@"), "sent by {:?}", req.client());
                            seen_tx.send(*cmd).unwrap();
                            match cmd.kind() {
                                Some(CommandKind::SetStiffness) if cmd.values[0] <= 100.0 => {
                                    CommandReply::accepted()
                                }
                                Some(CommandKind::SetStiffness) => CommandReply::refused_fmt(format_args!(
                                    "stiffness {} above the limit 100",
                                    cmd.values[0]
                                )),
                                Some(CommandKind::Tare) => {
                                    CommandReply::refused("not allowed in phase running")
                                }
                                _ => CommandReply::accepted(),
                            }
                        })
                        .unwrap();
                }
                std::thread::sleep(Duration::from_millis(1));
            }
            answered
        })
    };
    ready.recv().unwrap();
    (Background { stop, handle: Some(handle) }, seen)
}

#[test]
fn set_stiffness_prints_the_verdict() {
    let name = instance("set-stiffness");
    let (server, seen) = serve_in_background(&name);

    let out = host_cli(&["set", "stiffness", "3", "--instance", &name, "--timeout", "10"]);
    let (stdout, stderr) = text(&out);
    assert_eq!((out.status.code(), stdout.as_str()), (Some(0), "accepted\n"), "{stderr}");
    assert_eq!(seen.recv().unwrap(), OperatorCommand::set_stiffness(3.0));

    let out = host_cli(&["set", "stiffness", "500", "--instance", &name, "--timeout", "10"]);
    let (stdout, stderr) = text(&out);
    assert_eq!(
        (out.status.code(), stdout.as_str()),
        (Some(1), "refused: stiffness 500 above the limit 100\n"),
        "{stderr}"
    );
    assert_eq!(seen.recv().unwrap(), OperatorCommand::set_stiffness(500.0));
    assert_eq!(server.finish(), 2);
}

#[test]
fn every_command_arrives_as_typed() {
    let name = instance("commands");
    let (server, seen) = serve_in_background(&name);
    use kraken_telemetry::ipc::{AxisSelection, InteractionPoint};
    let rz = AxisSelection::from_code(6).unwrap();
    let cases: [(&[&str], OperatorCommand); 19] = [
        (&["set", "mass", "0.5"], OperatorCommand::set_mass(0.5)),
        (&["set", "damping", "0.9"], OperatorCommand::set_damping_ratio(0.9)),
        (&["set", "damping-ratio", "1"], OperatorCommand::set_damping_ratio(1.0)),
        (&["set", "mode", "admittance"], OperatorCommand::set_mode(2)),
        (&["set", "mode", "joint-admittance"], OperatorCommand::set_mode(1)),
        (&["set", "point", "0.1", "-0.2", "1.5"], OperatorCommand::set_point(&[0.1, -0.2, 1.5])),
        (&["set", "stiffness", "8", "--axis", "rz"], OperatorCommand::set_stiffness(8.0).on_axes(rz)),
        (
            &["set", "mass", "0.2", "--axis", "rotation"],
            OperatorCommand::set_mass(0.2).on_axes(AxisSelection::Rotation),
        ),
        (&["set", "interaction", "contact"], OperatorCommand::set_interaction(InteractionPoint::Contact)),
        (&["set", "interaction", "tool"], OperatorCommand::set_interaction(InteractionPoint::Tool)),
        (
            &["set", "payload", "0.3", "--com", "0.04", "0", "-0.01", "--radius", "0.03"],
            OperatorCommand::set_payload(0.3, [0.04, 0.0, -0.01], 0.03),
        ),
        (&["set", "payload", "0"], OperatorCommand::set_payload(0.0, [0.0; 3], 0.0)),
        (&["gripper", "open", "0.08"], OperatorCommand::gripper(0, 0.08)),
        (&["gripper", "grip", "30"], OperatorCommand::gripper(1, 30.0)),
        (&["gripper", "release"], OperatorCommand::gripper(2, 0.0)),
        (&["start", "impedance"], OperatorCommand::start(3)),
        (&["start", "position"], OperatorCommand::start(0)),
        (&["stop"], OperatorCommand::stop()),
        (&["clear"], OperatorCommand::clear_faults()),
    ];
    let cases_len = cases.len();
    for (args, expected) in cases {
        let mut argv = args.to_vec();
        argv.extend(["--instance", &name, "--timeout", "10"]);
        let out = host_cli(&argv);
        let (stdout, stderr) = text(&out);
        assert_eq!((out.status.code(), stdout.as_str()), (Some(0), "accepted\n"), "{args:?}: {stderr}");
        assert_eq!(seen.recv().unwrap(), expected, "{args:?}");
    }
    let out = host_cli(&["tare", "--instance", &name, "--timeout", "10"]);
    assert_eq!(
        (out.status.code(), text(&out).0.as_str()),
        (Some(1), "refused: not allowed in phase running\n")
    );
    assert_eq!(seen.recv().unwrap(), OperatorCommand::tare());
    assert_eq!(server.finish(), cases_len + 1);
}

#[test]
fn invalid_values_are_refused_before_sending() {
    let name = instance("invalid");
    for args in [&["set", "stiffness", "-1"][..], &["set", "mass", "0"], &["set", "damping", "nan"]] {
        let mut argv = args.to_vec();
        argv.extend(["--instance", &name, "--timeout", "10"]);
        let start = std::time::Instant::now();
        let out = host_cli(&argv);
        let (stdout, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stdout}");
        assert!(
            stderr.contains("invalid command: ") && stderr.contains("must be a finite number"),
            "{stderr}"
        );
        assert!(start.elapsed() < Duration::from_secs(5), "refused without waiting for a server");
    }
    let out = host_cli(&["set", "point", "0.1", "inf", "--instance", &name]);
    assert!(text(&out).1.contains("set-point value of joint 2 is not a finite number"), "{:?}", text(&out));
    let out = host_cli(&["start", "dance", "--instance", &name]);
    assert_eq!(out.status.code(), Some(2), "clap rejects an unknown mode");
    let out = host_cli(&["stop", "--instance", "a/b"]);
    assert!(text(&out).1.contains("invalid instance name"), "{:?}", text(&out));
}

#[test]
fn a_command_without_kraken_ctl_times_out_clearly() {
    let name = instance("no-server");
    let out = host_cli(&["set", "stiffness", "3", "--instance", &name, "--timeout", "0.3"]);
    let (stdout, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(
        stderr.contains(&format!("no reply on 'kraken/{name}/command' within 300 ms"))
            && stderr.contains("is kraken-ctl running"),
        "{stderr}"
    );
}

/// `record` writes what it receives into an MCAP file that reads back sample for sample.
#[test]
fn record_writes_the_live_telemetry_to_mcap() {
    let name = instance("record");
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("rec.mcap");
    let publisher = publish_in_background(&name);
    let out = host_cli(&[
        "record",
        out_path.to_str().unwrap(),
        "--duration",
        "1",
        "--joints",
        "shoulder,elbow",
        "--instance",
        &name,
        "--timeout",
        "10",
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(publisher.finish() > 0);
    let log = kraken_telemetry::log::read_log(&out_path).unwrap();
    assert!(!log.truncated);
    assert_eq!(log.joint_names, ["shoulder", "elbow"]);
    assert!(log.joint_states.len() > 100, "{} samples in 1 s at ~1 kHz", log.joint_states.len());
    let samples = log.samples();
    // Consecutive cycles: nothing lost between the publisher and the file.
    assert!(samples.windows(2).all(|w| w[1].cycle == w[0].cycle + 1), "gaps in the recording");
    let expect = known_sample(samples[0].cycle);
    assert_eq!(samples[0], expect);
    assert!(stdout.contains(&format!("recorded {} samples", samples.len())), "{stdout}");
    let out = host_cli(&[
        "record",
        out_path.to_str().unwrap(),
        "--instance",
        &instance("nobody"),
        "--timeout",
        "0.3",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).1.contains("no telemetry"), "{}", text(&out).1);
}

/// Regression: `host-cli ... | head` closed the pipe and host-cli panicked on the next
/// `println!`. It must end as a Unix tool does: killed by SIGPIPE (status 141 in a shell),
/// nothing on stderr.
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_host-cli"))
        .args(["excite", "--model", "lab_2dof", "--duration", "10", "--iterations", "20", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The reader goes away before host-cli has written anything (the design takes a while).
    drop(child.stdout.take());
    let result = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.signal(), Some(13), "status {:?}, stderr: {stderr}", result.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.trim().is_empty(), "{stderr}");
    // The work itself was done before the first line was printed.
    assert!(out.exists());
}

/// `host-cli --version` prints the workspace version (the crate takes it from the root).
#[test]
fn version_is_the_workspace_version() {
    let out = host_cli(&["--version"]);
    assert!(out.status.success());
    assert_eq!(text(&out).0.trim(), format!("host-cli {}", env!("CARGO_PKG_VERSION")));
}
