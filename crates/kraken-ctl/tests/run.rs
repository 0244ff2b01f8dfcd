//! `kraken-ctl` as a user runs it: the binary on the simulated arm, its log, its live
//! telemetry and operator commands, a bad configuration, and a stop by signal.

use kraken_telemetry::ipc::{CommandClient, CommandReply, OperatorCommand, TelemetrySubscriber};
use kraken_telemetry::log::read_log;
use nix::sys::signal::Signal;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn kraken_ctl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kraken-ctl"))
}

/// Live runs share two cores with the other tests, without real-time scheduling: a stall of
/// many periods is the test machine's, not the controller's (the overrun fault has its own
/// tests in kraken-control).
const STALL_TOLERANT: &str = "[safety]\nmax_stall_periods = 500\nmax_late_cycles = 1000\n";

fn config(dir: &Path, instance: &str, extra: &str) -> std::path::PathBuf {
    let path = dir.join("kraken.toml");
    let text = format!(
        "[telemetry]\ninstance = \"{instance}\"\n[log]\npath = \"{}\"\n[loop]\nrealtime = false\n\
         [hal]\nlock_dir = \"{}\"\n{STALL_TOLERANT}{extra}",
        dir.join("run.mcap").display(),
        dir.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn instance(test: &str) -> String {
    format!("test-{}-{test}", std::process::id())
}

#[test]
fn the_default_scenario_runs_and_its_log_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &instance("scenario"), "");
    let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("faults: none"), "{stdout}");
    // The push of the scenario (0.15 N) shows as the peak estimated force.
    let peak: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("peak estimated external force: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("summary has the peak force");
    assert!((peak - 0.15).abs() < 0.03, "peak {peak} N for a 0.15 N push");
    let log = read_log(&dir.path().join("run.mcap")).unwrap();
    assert!(!log.truncated);
    assert_eq!(log.joint_names, ["joint1", "joint2"]);
    assert!(log.joint_states.len() > 8000, "{} joint states", log.joint_states.len());
    assert_eq!(log.joint_states.len(), log.base_wrench.len());
    assert_eq!(log.joint_states.len(), log.cycles.len());
    // Time runs forward at 2 ms a cycle.
    let t: Vec<u64> = log.joint_states.iter().map(|m| m.stamp_ns).collect();
    assert!(t.windows(2).all(|w| w[1] > w[0]));
}

#[test]
fn a_bad_config_is_refused_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &instance("bad"), "[controller]\nstiffness = -2.0\n");
    let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("controller.stiffness"), "{err}");
    assert!(!dir.path().join("run.mcap").exists(), "no log for a run that never started");
    let typo = config(dir.path(), &instance("typo"), "[controler]\nmode = \"position\"\n");
    let out = kraken_ctl().arg("--config").arg(&typo).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("controler"));
}

/// While it runs in real time, a subscriber sees live samples, a valid command is accepted
/// and takes effect, a bad one is refused with its reason; SIGTERM stops it cleanly with
/// the log finished.
#[test]
fn live_telemetry_commands_and_a_clean_stop() {
    let dir = tempfile::tempdir().unwrap();
    let name = instance("live");
    let cfg = config(dir.path(), &name, "[scenario]\nkind = \"hold\"\n");
    let mut child = kraken_ctl()
        .arg("--config")
        .arg(&cfg)
        .arg("--duration")
        .arg("30")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let sample = running_sample(&name);
    assert_eq!(sample.dof, 2);
    assert!(sample.q[1] > 1.0, "the lab arm holds link 2 horizontal: q2 = {}", sample.q[1]);

    let mut client = CommandClient::create(&name).unwrap().named("test-operator@lab:1");
    // The client refuses what is obviously wrong; the controller what is out of its range.
    assert!(client.send(&OperatorCommand::set_stiffness(-5.0), Duration::from_secs(2)).is_err());
    let reply = client.send(&OperatorCommand::set_stiffness(1e6), Duration::from_secs(2)).unwrap();
    assert!(!reply.is_accepted(), "a stiffness of 1e6 N/m is outside the allowed range");
    assert!(reply.reason().contains("stiffness"), "{}", reply.reason());
    let reply = client.send(&OperatorCommand::set_stiffness(10.0), Duration::from_secs(2)).unwrap();
    assert!(reply.is_accepted(), "{}", reply.reason());

    // A stop on its own path, through a flood-proof service.
    let reply =
        CommandClient::create_stop(&name).unwrap().send(&OperatorCommand::stop(), Duration::from_secs(2));
    assert!(reply.as_ref().is_ok_and(CommandReply::is_accepted), "{reply:?}");

    stops_cleanly(&mut child, Signal::SIGTERM, dir.path());
    // kraken-ctl says who changed what, only what it accepted.
    let mut stderr = String::new();
    child.stderr.take().unwrap().read_to_string(&mut stderr).unwrap();
    assert!(stderr.contains("kraken-ctl: set stiffness 10 from test-operator@lab:1: accepted\n"), "{stderr}");
    assert!(!stderr.contains("1000000"), "a refused command is not reported as a change: {stderr}");
    // An unnamed client is `<program>:<pid>`.
    let stop = stderr.lines().find(|l| l.starts_with("kraken-ctl: stop from ")).unwrap_or_default();
    assert!(stop.ends_with(&format!(":{}: accepted", std::process::id())), "{stderr}");
}

/// The first telemetry sample of `instance` with the controller running (phase 3).
fn running_sample(instance: &str) -> kraken_telemetry::TelemetrySample {
    let mut sub = None;
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
        if sub.is_none() {
            sub = TelemetrySubscriber::create(instance).ok();
        }
        if let Some(s) = sub.as_mut()
            && let Ok(Some(sample)) = s.latest()
            && sample.phase == 3
        {
            return sample;
        }
    }
    panic!("no live telemetry from a running controller on {instance}");
}

/// Send `signal` to the running `child`: it exits 0 with its summary printed and the log
/// in `dir` finished (both come after the drives' `safe_stop` at the end of the loop).
fn stops_cleanly(child: &mut std::process::Child, signal: Signal, dir: &Path) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), signal).unwrap();
    let status = child.wait().unwrap();
    let mut stdout = String::new();
    child.stdout.take().unwrap().read_to_string(&mut stdout).unwrap();
    assert!(status.success(), "{signal}: exit {status}: {stdout}");
    assert!(stdout.contains("operator commands answered"), "{signal}: {stdout}");
    let log = read_log(&dir.join("run.mcap")).unwrap();
    assert!(!log.truncated, "{signal} finishes the log");
    assert!(!log.joint_states.is_empty());
}

/// Regression: SIGHUP (the terminal closed, the ssh session dropped) killed kraken-ctl with
/// its drives at their last command and the log unfinished. It, and every other terminating
/// signal a handler can catch, stops it as SIGTERM does.
#[test]
fn sighup_and_the_other_terminating_signals_stop_it_cleanly() {
    for signal in [Signal::SIGHUP, Signal::SIGINT, Signal::SIGQUIT, Signal::SIGUSR1] {
        let dir = tempfile::tempdir().unwrap();
        let name = instance(&format!("signal-{}", signal as i32));
        let cfg = config(dir.path(), &name, "[scenario]\nkind = \"hold\"\n");
        let mut child = kraken_ctl()
            .arg("--config")
            .arg(&cfg)
            .args(["--duration", "30"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        running_sample(&name);
        stops_cleanly(&mut child, signal, dir.path());
    }
}

/// A result identified from motion of `model` (its own dynamics as the plant, a sensor
/// offset), saved as `host-cli identify` saves it.
fn identified(model: &str, path: &Path) {
    use kraken_dynamics::{BaseMotion, JointVector, models};
    let chain = models::builtin(model).unwrap();
    let n = chain.dof();
    let mut rec = kraken_identify::Recording::default();
    for k in 0..20_000 {
        let t = k as f64 * 0.002;
        let (mut q, mut qd, mut qdd) =
            (JointVector::<12>::zeros(), JointVector::<12>::zeros(), JointVector::<12>::zeros());
        for j in 0..n {
            let (w, p) = (2.0 * std::f64::consts::PI * (0.2 + 0.07 * j as f64), j as f64);
            q[j] = 0.7 * (w * t + p).sin() + if j == 1 { 0.8 } else { 0.0 };
            qd[j] = 0.7 * w * (w * t + p).cos();
            qdd[j] = -0.7 * w * w * (w * t + p).sin();
        }
        let w = chain.base_wrench(&q, &qd, &qdd, &BaseMotion::EARTH);
        rec.t.push(t);
        rec.q.push(q.as_slice()[..n].to_vec());
        rec.wrench.push(core::array::from_fn(|c| 0.5 - w[c]));
    }
    let options = kraken_identify::FitOptions { use_efforts: Some(false), ..Default::default() };
    let result = kraken_identify::identify_samples(&chain, model, &rec, &options).unwrap();
    result.save(path).unwrap();
}

#[test]
fn identified_parameters_run_the_controller() {
    // The same run twice, with the model's own parameters and with identified ones: the
    // controller must feel the same external force all along (the bell move's inertial
    // and gravity reactions subtracted alike), not just at the push.
    let (nominal, ident) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let result = ident.path().join("result.json");
    identified("lab_2dof", &result);
    let runs = [
        (nominal.path(), String::new()),
        (ident.path(), format!("[model]\nname = \"lab_2dof\"\nparameters = \"{}\"\n", result.display())),
    ];
    let mut logs = Vec::new();
    for (dir, extra) in &runs {
        let cfg = config(dir, &instance("identified"), extra);
        let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("faults: none"), "{stdout}");
        assert_eq!(stdout.contains("with identified parameters from"), !extra.is_empty(), "{stdout}");
        logs.push(read_log(&dir.join("run.mcap")).unwrap());
    }
    let (a, b) = (&logs[0].external_wrench, &logs[1].external_wrench);
    assert_eq!(a.len(), b.len());
    // Sample by sample the runs differ by the encoders' quantisation (a torque a hair
    // different moves a count a cycle earlier); a model error persists for the length of
    // the move: compare 0.2 s means.
    const WINDOW: usize = 100;
    let (mut worst, mut peak) = (0.0_f64, 0.0_f64);
    for (x, y) in a.chunks(WINDOW).zip(b.chunks(WINDOW)) {
        for k in 0..3 {
            let mean = |w: &[kraken_telemetry::log::WrenchMsg]| {
                w.iter().map(|m| m.force[k]).sum::<f64>() / w.len() as f64
            };
            worst = worst.max((mean(x) - mean(y)).abs());
            peak = peak.max(mean(x).abs());
        }
    }
    assert!(peak > 0.1, "the push shows ({peak} N)");
    assert!(
        worst < 0.0025,
        "estimated external force differs by up to {worst} N with the identified parameters"
    );
}

#[test]
fn parameters_for_another_arm_or_no_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let seven = dir.path().join("seven.json");
    identified("kraken_7dof", &seven);
    for (file, expect) in
        [(seven.clone(), "identified for joints"), (dir.path().join("none.json"), "result file")]
    {
        let extra = format!("[model]\nname = \"lab_2dof\"\nparameters = \"{}\"\n", file.display());
        let cfg = config(dir.path(), &instance("wrong-result"), &extra);
        let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains("model.parameters") && stderr.contains(expect), "{stderr}");
        assert!(!dir.path().join("run.mcap").exists(), "nothing ran");
    }
}

/// An excitation file that is missing, made for another arm, or leaving the arm's limits
/// anywhere along the way is refused naming `scenario.trajectory`, before a log is opened
/// or the arm moves.
#[test]
fn an_excitation_that_does_not_fit_the_arm_is_refused_before_anything_moves() {
    use kraken_formats::excitation::{ExcitationFile, FORMAT, FileLimits};
    let dir = tempfile::tempdir().unwrap();
    // Run with `trajectory`: it must fail before the log is opened; its error.
    let refused = |trajectory: &Path, name: &str| {
        let extra = format!("[scenario]\nkind = \"excitation\"\ntrajectory = \"{}\"\n", trajectory.display());
        let cfg = config(dir.path(), &instance(name), &extra);
        let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
        assert!(!out.status.success());
        assert!(!dir.path().join("run.mcap").exists());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = refused(&dir.path().join("missing.toml"), "exc-missing");
    assert!(err.contains("scenario.trajectory") && err.contains("missing.toml"), "{err}");

    // A valid file for three joints named otherwise.
    let n = 3;
    let file = ExcitationFile {
        format: FORMAT.into(),
        model: "other".into(),
        joint_names: vec!["a".into(), "b".into(), "c".into()],
        fundamental_hz: 0.1,
        harmonics: 2,
        periods: 1,
        duration_s: 10.0,
        q0: vec![0.0; n],
        a: vec![vec![0.0; 2]; n],
        b: vec![vec![0.0; 2]; n],
        start_q: vec![0.0; n],
        limits: FileLimits {
            lower: vec![-1.0; n],
            upper: vec![1.0; n],
            velocity: vec![1.0; n],
            acceleration: vec![1.0; n],
            effort: vec![1.0; n],
        },
        condition: Default::default(),
        design: Default::default(),
    };
    let other = dir.path().join("other.toml");
    file.save(&other).unwrap();
    let err = refused(&other, "exc-other");
    assert!(err.contains("scenario.trajectory") && err.contains("joint1"), "{err}");

    // The lab arm's joints, starting inside the limits, but swinging joint 2 past its
    // +-2 rad, or joint 1 faster than its 2 pi rad/s: refused for the whole trajectory.
    let lab = |fundamental_hz: f64, b: Vec<Vec<f64>>| ExcitationFile {
        joint_names: vec!["joint1".into(), "joint2".into()],
        model: "lab_2dof".into(),
        fundamental_hz,
        duration_s: 1.0 / fundamental_hz,
        q0: vec![0.0; 2],
        a: vec![vec![0.0; 2]; 2],
        b,
        start_q: vec![0.0; 2],
        limits: FileLimits {
            lower: vec![-1.0; 2],
            upper: vec![1.0; 2],
            velocity: vec![1.0; 2],
            acceleration: vec![1.0; 2],
            effort: vec![1.0; 2],
        },
        ..file.clone()
    };
    let wide = dir.path().join("wide.toml");
    lab(0.1, vec![vec![0.0; 2], vec![2.5, -1.25]]).save(&wide).unwrap();
    let err = refused(&wide, "exc-wide");
    assert!(err.contains("scenario.trajectory") && err.contains("q2 = ") && err.contains("outside"), "{err}");
    let fast = dir.path().join("fast.toml");
    lab(2.0, vec![vec![0.6, -0.3], vec![0.0; 2]]).save(&fast).unwrap();
    let err = refused(&fast, "exc-fast");
    assert!(
        err.contains("scenario.trajectory") && err.contains("qd1 = ") && err.contains("speed limit"),
        "{err}"
    );
}

/// Regression: `kraken-ctl | head` panicked writing the summary into a closed pipe. The run
/// and its log are complete; the process then ends as a Unix tool does (SIGPIPE).
#[test]
fn the_summary_into_a_closed_pipe_ends_quietly_with_the_log_finished() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &instance("pipe"), "");
    let mut child = kraken_ctl()
        .arg("--config")
        .arg(&cfg)
        .args(["--as-fast-as-possible", "--duration", "2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.signal(), Some(13), "status {:?}, stderr: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    let log = read_log(&dir.path().join("run.mcap")).unwrap();
    assert!(!log.truncated, "the log is finished before the summary is written");
}

/// `kraken-ctl --version` prints the workspace version.
#[test]
fn version_is_the_workspace_version() {
    let out = kraken_ctl().arg("--version").output().unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        format!("kraken-ctl {}", env!("CARGO_PKG_VERSION"))
    );
}
