//! `kraken-ctl` as a user runs it: the binary on the simulated arm, its log, its live
//! telemetry and operator commands, a bad configuration, and a stop by signal.

use kraken_formats::identification::{IdentificationResult, SensorMounting};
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

/// Hybrid wake in real time: the run goes as with sleep, and the summary states the
/// spin's share of a core, about spin / period (300 us of 2 ms: 15 %), never more than all.
#[test]
fn a_hybrid_wake_runs_and_reports_its_spin() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &instance("hybrid"), "[scenario]\nkind = \"hold\"\n");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("[loop]\n", "[loop]\nwake = \"hybrid\"\nspin_us = 300.0\n");
    std::fs::write(&cfg, text).unwrap();
    let out = kraken_ctl().arg("--config").arg(&cfg).args(["--duration", "1"]).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("faults: none"),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let share: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("wake: hybrid, spinning the last 300 us before each deadline: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no spin line in {stdout}"));
    assert!(share > 0.0 && share <= 100.0, "{share} %");
    // Each cycle's spin is in its /kraken/cycle message: never more than the window and
    // that wake-up's lateness (the sleep ends at the window's start at the earliest; a
    // thread preempted while it spins wakes late by as much as it spun too long), and over
    // the run the same share of the time as the summary's (both from the same clock
    // readings, the summary over the wall time from the start, the log over the logged
    // periods).
    let log = read_log(&dir.path().join("run.mcap")).unwrap();
    let cycles = &log.cycles[1..];
    let over = cycles.iter().find(|c| u64::from(c.spin_ns) > 300_000 + u64::from(c.wake_late_ns) + 20_000);
    assert!(over.is_none(), "a spin longer than its window and its lateness: {over:?}");
    let spun: f64 = cycles.iter().map(|c| f64::from(c.spin_ns)).sum();
    let time: f64 = cycles.iter().map(|c| f64::from(c.period_ns)).sum();
    let logged = 100.0 * spun / time;
    assert!((logged - share).abs() < 0.1 * share + 0.5, "log {logged} % against summary {share} %");
    assert!(stdout.contains("real time: normal priority"), "{stdout}");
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
    // Fitted through a tilted sensor, run with [sensor] saying it sits square: refused,
    // naming both mountings; run with the same mounting, accepted.
    let tilted = dir.path().join("tilted.json");
    identified("lab_2dof", &tilted);
    let mut r = IdentificationResult::load(&tilted).unwrap();
    r.sensor_mounting = Some(SensorMounting { xyz_m: [0.0; 3], rpy_rad: [0.02, -0.01, 0.0] });
    r.save(&tilted).unwrap();
    for (sensor, ok) in [("", false), ("[sensor]\nmounting_rpy = [0.02, -0.01, 0.0]\n", true)] {
        let extra = format!("[model]\nname = \"lab_2dof\"\nparameters = \"{}\"\n{sensor}", tilted.display());
        let cfg = config(dir.path(), &instance("mounting"), &extra);
        let mut ctl = kraken_ctl();
        let out =
            ctl.arg("--config").arg(&cfg).arg("--as-fast-as-possible").args(["--duration", "0.1"]).output();
        let out = out.unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.success(), ok, "{sensor}: {stderr}");
        if !ok {
            assert!(stderr.contains("model.parameters") && stderr.contains("[0.02, -0.01, 0.0]"), "{stderr}");
        }
        let _ = std::fs::remove_file(dir.path().join("run.mcap"));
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

/// The shipped 7-joint scenario (`examples/kraken_7dof.toml`) as a user runs it: no fault;
/// from its log and the model's kinematics, the tool yields `F / K` to the 10 N push (2 cm at
/// 500 N/m, 1 cm at the 1000 N/m set live) within 5 % with its orientation held within
/// 1 mrad; under the push on the upper arm the tool moves less than 2 mm while the joints
/// swing in the null space, four times less after its stiffness is set four times higher;
/// every push released, the tool back where it was.
#[test]
fn the_seven_joint_example_runs_its_scenario() {
    use kraken_dynamics::{JointVector, Pose, models};
    let dir = tempfile::tempdir().unwrap();
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/kraken_7dof.toml");
    let text = std::fs::read_to_string(&example).unwrap();
    // The example as shipped, with this test's own log, services and lock.
    let cfg = dir.path().join("seven.toml");
    std::fs::write(
        &cfg,
        format!(
            "{text}\n[telemetry]\ninstance = \"{}\"\n[log]\npath = \"{}\"\n[hal]\nlock_dir = \"{}\"\n",
            instance("seven"),
            dir.path().join("run.mcap").display(),
            dir.path().display()
        ),
    )
    .unwrap();
    let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("faults: none"), "{stdout}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("refused"), "a scenario step was refused: {stderr}");
    let log = read_log(&dir.path().join("run.mcap")).unwrap();
    let chain = models::kraken_7dof();
    // Time from the first running cycle (the scenario's 0: the position mode starts there).
    let t0 = log.cycles.iter().find(|c| c.phase == 3).expect("it ran").stamp_ns;
    let poses: Vec<(f64, Pose, Vec<f64>)> = log
        .joint_states
        .iter()
        .map(|m| {
            let q = JointVector::<7>::from_fn(|j, _| m.position[j]);
            ((m.stamp_ns as f64 - t0 as f64) * 1e-9, chain.tool_pose(&q), m.position.clone())
        })
        .collect();
    // The mean tool position, its rotation from `from`'s mean, and the mean joints over [a, b) s.
    let mean = |a: f64, b: f64| {
        let w: Vec<_> = poses.iter().filter(|(t, _, _)| (a..b).contains(t)).collect();
        let n = w.len() as f64;
        let p = w.iter().fold(kraken_dynamics::Vec3::zeros(), |s, (_, x, _)| s + x.translation.vector) / n;
        let q: Vec<f64> = (0..7).map(|j| w.iter().map(|(_, _, q)| q[j]).sum::<f64>() / n).collect();
        (p, w[w.len() / 2].1.rotation, q)
    };
    let (rest, r_rest, q_rest) = mean(4.6, 5.0);
    let mut null_swings = Vec::new();
    for (label, before, during, stiffness, tool_push) in [
        ("10 N at the tool, 500 N/m", (4.6, 5.0), (8.0, 9.0), 500.0, true),
        ("5 N on the upper arm, null space 5", (10.6, 11.0), (14.0, 15.0), 0.0, false),
        ("10 N at the tool, 1000 N/m", (17.6, 18.0), (21.0, 22.0), 1000.0, true),
        ("5 N on the upper arm, null space 20", (24.6, 25.0), (28.0, 29.0), 0.0, false),
    ] {
        let (p0, r0, q0) = mean(before.0, before.1);
        let (p1, r1, q1) = mean(during.0, during.1);
        let moved = p1 - p0;
        let turned = (r1 * r0.inverse()).angle();
        let swing = (0..7).map(|j| (q1[j] - q0[j]).powi(2)).sum::<f64>().sqrt();
        println!(
            "{label}: the tool moved {:.2} mm and turned {:.2} mrad; the joints {:.1} mrad",
            moved.norm() * 1e3,
            turned * 1e3,
            swing * 1e3
        );
        assert!(turned < 1e-3, "{label}: the tool turned {turned} rad");
        if tool_push {
            let expect = 10.0 / stiffness;
            assert!((moved.y / expect - 1.0).abs() < 0.05, "{label}: {} m for F/K {expect}", moved.y);
            assert!(moved.x.abs().max(moved.z.abs()) < 0.05 * expect, "{label}: {moved}");
        } else {
            assert!(moved.norm() < 2e-3, "{label}: the tool moved {moved}");
            null_swings.push(swing);
        }
        // Released, the tool is back (the admittance's spring) and so are the joints.
        let after = during.1 + 2.0;
        let (p2, _, _) = mean(after, after + 0.5);
        assert!((p2 - rest).norm() < 1e-3, "{label}: released, the tool is {} m off", (p2 - rest).norm());
    }
    let ratio = null_swings[0] / null_swings[1];
    assert!((ratio - 4.0).abs() < 0.6, "a null space four times as stiff swings {ratio} times less");
    let (_, r_end, q_end) = mean(30.2, 30.9);
    let turned = (r_end * r_rest.inverse()).angle();
    println!("released: the tool {:.2} mrad from where it was", turned * 1e3);
    assert!(turned < 1e-3, "released, the tool is turned {turned} rad");
    assert!(
        (0..7).all(|j| (q_end[j] - q_rest[j]).abs() < 5e-3),
        "the posture is back: {q_end:?} vs {q_rest:?}"
    );
}

/// A simulated gripper beside the arm, as a user configures it: a script grips the 40 mm
/// object placed between its fingers with 30 N, then opens to 80 mm. Its log's cycle
/// messages say so: holding at 38.5 mm (the object's 20 kN/m squeezed by 30 N) with 30 N
/// within 5 %, then moving, at 80 mm.
#[test]
fn a_simulated_gripper_grips_and_opens_as_scripted() {
    let dir = tempfile::tempdir().unwrap();
    let extra = "[gripper]\nkind = \"sim\"\nopen_m = 0.06\nobject_width_m = 0.04\n\
                 [scenario]\nkind = \"script\"\n\
                 [[scenario.steps]]\nat_s = 0.0\nstart = \"position\"\n\
                 [[scenario.steps]]\nat_s = 0.5\ngripper = \"grip\"\nvalue = 30.0\n\
                 [[scenario.steps]]\nat_s = 2.5\ngripper = \"open\"\nvalue = 0.08\n\
                 [[scenario.steps]]\nat_s = 4.0\nend = true\n";
    let cfg = config(dir.path(), &instance("gripper"), extra);
    let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("refused"), "{stderr}");
    let log = read_log(&dir.path().join("run.mcap")).unwrap();
    let t0 = log.cycles.iter().find(|c| c.phase == 3).expect("it ran").stamp_ns;
    let at =
        |s: f64| log.cycles.iter().find(|c| c.stamp_ns >= t0 + (s * 1e9) as u64).expect("the log reaches it");
    let held = at(2.4);
    println!(
        "at 2.4 s: state {}, {:.2} mm, {:.2} N",
        held.gripper_state,
        held.gripper_width * 1e3,
        held.gripper_force
    );
    assert_eq!(held.gripper_state, 4, "holding");
    assert!((held.gripper_force / 30.0 - 1.0).abs() < 0.05);
    assert!((held.gripper_width - 0.0385).abs() < 2e-4);
    let opened = at(3.9);
    assert_eq!(opened.gripper_state, 2);
    assert!((opened.gripper_width - 0.08).abs() < 2e-4, "{}", opened.gripper_width);
    // Before the grip it held its start opening.
    assert!((at(0.4).gripper_width - 0.06).abs() < 2e-4);
}

/// The shipped underwater scenario (`examples/underwater_lab.toml`) as a user runs it: the
/// lab arm in a tank on a heaving, rolling ROV. With the water and the IMU in the model the
/// estimated external force while the arm holds stays near zero and the 4 N push moves the
/// tool by F / K = 4 cm (within 10 %); the same run without them (`[water] in_model =
/// false`, `[base] kind = "fixed"`) reads the water and the base's motion as a force many
/// times larger.
#[test]
fn the_underwater_example_runs_its_scenario() {
    use kraken_dynamics::{JointVector, models};
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/underwater_lab.toml");
    let text = std::fs::read_to_string(&example).unwrap();
    let run = |name: &str, extra: &str| {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("water.toml");
        let text = text
            .replace("in_model = true ", extra.split('|').next().unwrap())
            .replace("kind = \"imu\" ", extra.split('|').nth(1).unwrap());
        std::fs::write(
            &cfg,
            format!(
                "{text}\n[telemetry]\ninstance = \"{}\"\n[log]\npath = \"{}\"\n[hal]\nlock_dir = \"{}\"\n",
                instance(name),
                dir.path().join("run.mcap").display(),
                dir.path().display()
            ),
        )
        .unwrap();
        let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
        (stdout, read_log(&dir.path().join("run.mcap")).unwrap())
    };
    let (stdout, log) = run("water", "in_model = true |kind = \"imu\" ");
    assert!(stdout.contains("faults: none"), "{stdout}");
    assert!(stdout.contains("in fresh water") && stdout.contains("IMU"), "the summary says where: {stdout}");
    let (bare_out, bare) = run("water-bare", "in_model = false |kind = \"fixed\" ");
    assert!(bare_out.contains("not in the model"), "{bare_out}");
    // The estimated external tool force's RMS over [a, b) s of the scenario (its 0: the
    // first running cycle).
    let rms = |log: &kraken_telemetry::log::LogContents, a: f64, b: f64| {
        let t0 = log.cycles.iter().find(|c| c.phase == 3).expect("it ran").stamp_ns;
        let f: Vec<f64> = log
            .cycles
            .iter()
            .filter(|c| (a..b).contains(&((c.stamp_ns as f64 - t0 as f64) * 1e-9)))
            .map(|c| c.tool_force.iter().map(|x| x * x).sum::<f64>().sqrt())
            .collect();
        (f.iter().map(|x| x * x).sum::<f64>() / f.len() as f64).sqrt()
    };
    let (with, without) = (rms(&log, 1.0, 6.0), rms(&bare, 1.0, 6.0));
    println!(
        "holding on the moving base: external force RMS {with:.3} N with the model, {without:.3} N without"
    );
    assert!(with < 0.15, "{with}");
    assert!(without > 5.0 * with, "{without} vs {with}");
    // The push: the tool's mean y over the last 2 s of it, from its place before.
    let chain = models::lab_2dof();
    let t0 = log.cycles.iter().find(|c| c.phase == 3).unwrap().stamp_ns;
    let tool_y = |a: f64, b: f64| {
        let ys: Vec<f64> = log
            .joint_states
            .iter()
            .filter(|m| (a..b).contains(&((m.stamp_ns as f64 - t0 as f64) * 1e-9)))
            .map(|m| {
                chain.tool_pose(&JointVector::<2>::new(m.position[0], m.position[1])).translation.vector.y
            })
            .collect();
        ys.iter().sum::<f64>() / ys.len() as f64
    };
    let moved = tool_y(11.0, 13.0) - tool_y(7.0, 8.0);
    println!("push 4 N at 100 N/m: the tool moved {moved:.4} m");
    assert!((moved / 0.04 - 1.0).abs() < 0.1, "{moved}");
}

/// `[sim] truth`: a perturbed arm writes what it really is beside the log (`run.truth.json`,
/// `kraken-truth/1`), and moved away from where it was tared its estimate feels what the
/// model does not explain (its weight elsewhere, the cable stretched); the nominal arm
/// writes none and feels almost nothing. A bad term is named.
#[test]
fn a_perturbed_arm_says_what_it_is_beside_its_log() {
    let held_force = |truth: &str, name: &str| {
        let dir = tempfile::tempdir().unwrap();
        let extra = format!(
            "[scenario]\nkind = \"script\"\n[[scenario.steps]]\nat_s = 0.0\nstart = \"position\"\n\
             [[scenario.steps]]\nat_s = 0.2\nmove_to = [1.0, 1.2]\nduration_s = 2.0\n\
             [sim]\nnoise = false\n{truth}\n"
        );
        let cfg = config(dir.path(), &instance(name), &extra);
        let out = kraken_ctl()
            .arg("--config")
            .arg(&cfg)
            .args(["--as-fast-as-possible", "--duration", "3"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let log = read_log(&dir.path().join("run.mcap")).unwrap();
        // The last second, at rest in the new pose: the estimated external force's largest.
        let n = log.external_wrench.len();
        let force = log.external_wrench[n - 500..]
            .iter()
            .map(|w| w.force.iter().map(|f| f * f).sum::<f64>().sqrt())
            .fold(0.0_f64, f64::max);
        let sidecar = dir.path().join("run.truth.json");
        let truth = sidecar.exists().then(|| kraken_formats::truth::TruthFile::load(&sidecar).unwrap());
        (force, truth)
    };
    let (nominal, none) = held_force("truth = \"nominal\"", "truth-nominal");
    assert!(none.is_none(), "the model itself writes no truth");
    let (perturbed, truth) =
        held_force("truth = { seed = 3, terms = [\"inertia\", \"cable\"] }", "truth-drawn");
    let truth = truth.expect("a drawn truth is written beside the log");
    assert_eq!((truth.model.as_str(), truth.seed), ("lab_2dof", 3));
    assert_eq!(truth.terms, ["inertia", "cable"]);
    assert!(truth.cable.is_some() && truth.links.len() == 2);
    println!(
        "at rest after a move, estimated external force: nominal {nominal:.3} N, perturbed {perturbed:.3} N"
    );
    assert!(nominal < 0.2, "the model feels almost nothing of itself: {nominal} N");
    assert!(
        perturbed > 1.0 && perturbed > 5.0 * nominal,
        "a perturbed arm feels its own mismatch: {perturbed} N"
    );

    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), &instance("truth-bad"), "[sim]\ntruth = { terms = [\"cables\"] }\n");
    let out = kraken_ctl().arg("--config").arg(&cfg).arg("--as-fast-as-possible").output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("sim.truth.terms: \"cables\""), "{stderr}");
}
