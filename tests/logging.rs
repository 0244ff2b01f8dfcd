//! No log lost, as a user meets it: kraken-ctl and `host-cli record` killed with SIGKILL at
//! random instants leave logs that the project's reader reads back whole up to the last
//! synced chunk, with nothing decoded wrong; a disk that fills up (a file size limit) stops
//! the log, not the arm: the run goes on, its telemetry says the log failed, the summary is
//! printed and says so, and the exit status tells a script.

mod common;

use common::{check_consistent, host_cli, kill, kraken_ctl, live_config, run_logging, wait_for};
use kraken_telemetry::log::read_log;
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn sigkill_at_random_instants_leaves_readable_logs() {
    let dir = tempfile::tempdir().unwrap();
    let instance = format!("test-{}-kill", std::process::id());
    let cfg = live_config(dir.path(), &instance, "");
    let mut rng = kraken_testkit::Rng::new(20261220);
    let mut samples = Vec::new();
    for k in 0..20 {
        let log = dir.path().join(format!("killed-{k}.mcap"));
        let fast = k % 2 == 0;
        let mut cmd = Command::new(kraken_ctl());
        cmd.arg("--config").arg(&cfg).arg("--log").arg(&log).args(["--duration", "30"]);
        if fast {
            cmd.arg("--as-fast-as-possible");
        }
        let child = cmd.stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
        // Once the header is on disk, a random instant in the next 1.5 s.
        wait_for(&log, 1);
        std::thread::sleep(Duration::from_secs_f64(rng.uniform(0.0, 1.5)));
        kill(child);
        let read = read_log(&log).unwrap_or_else(|e| panic!("run {k}: {e:#}"));
        check_consistent(&read, &format!("run {k}"));
        samples.push(read.cycles.len());
    }
    println!("samples recovered after each SIGKILL: {samples:?}");
    assert!(samples.iter().filter(|&&n| n > 0).count() >= 10, "{samples:?}");

    // The recorder too, beside a kraken-ctl that runs on.
    let main_log = dir.path().join("main.mcap");
    let ctl = run_logging(&cfg, &main_log, "12");
    wait_for(&main_log, 1);
    for k in 0..5 {
        let out = dir.path().join(format!("recorded-{k}.mcap"));
        let rec = host_cli()
            .args(["record", "--instance", &instance, "--timeout", "10"])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_for(&out, 1);
        std::thread::sleep(Duration::from_secs_f64(rng.uniform(0.2, 1.5)));
        kill(rec);
        let read = read_log(&out).unwrap_or_else(|e| panic!("recording {k}: {e:#}"));
        check_consistent(&read, &format!("recording {k}"));
    }
    // The loop did not notice its recorders die: the run ends normally, its log whole.
    let out = ctl.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("faults: none"), "{stdout}");
    let whole = read_log(&main_log).unwrap();
    assert!(!whole.truncated);
    check_consistent(&whole, "the main run");
}

#[test]
fn a_full_disk_stops_the_log_not_the_arm() {
    let dir = tempfile::tempdir().unwrap();
    let instance = format!("test-{}-full", std::process::id());
    let cfg = live_config(dir.path(), &instance, "");
    let log = dir.path().join("full.mcap");
    let ctl = run_logging(&cfg, &log, "5");
    // Once it runs (its shared memory made), the disk fills up as the process sees it:
    // 150 kB more of file, then writes fail with EFBIG (a file size limit, set from outside).
    wait_for(&log, 20_000);
    let limit = std::fs::metadata(&log).unwrap().len() + 150_000;
    let rl = libc::rlimit { rlim_cur: limit, rlim_max: limit };
    #[allow(unsafe_code)]
    // SAFETY: prlimit reads `rl` and writes nothing back (the old-limit pointer is null).
    let r = unsafe { libc::prlimit(ctl.id() as libc::pid_t, libc::RLIMIT_FSIZE, &rl, std::ptr::null_mut()) };
    assert_eq!(r, 0, "prlimit: {}", std::io::Error::last_os_error());
    // A recorder beside it, with no such limit, sees the warning live.
    let recorded = dir.path().join("recorded.mcap");
    let rec = host_cli()
        .args(["record", "--instance", &instance, "--timeout", "20"])
        .arg(&recorded)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = ctl.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "the exit status must tell that the log is short");
    assert!(stderr.contains("is incomplete"), "{stderr}");
    // The run went on to its end, controlled, and the summary is there.
    assert!(stdout.contains("faults: none"), "{stdout}");
    let ran: f64 = stdout.split("ran ").nth(1).and_then(|s| s.split(' ').next()).unwrap().parse().unwrap();
    assert!(ran > 3.9, "{stdout}");
    assert!(stdout.contains("FAILED"), "{stdout}");
    // The log holds what was written before, intact.
    let read = read_log(&log).unwrap();
    check_consistent(&read, "the full log");
    assert!(read.truncated && !read.cycles.is_empty(), "{} cycles", read.cycles.len());
    assert!(std::fs::metadata(&log).unwrap().len() <= limit);
    // And the live telemetry said so.
    let rec = rec.wait_with_output().unwrap();
    assert!(rec.status.success(), "{}", String::from_utf8_lossy(&rec.stderr));
    let live = read_log(&recorded).unwrap();
    let warned = live.cycles.iter().filter(|c| c.warnings & kraken_telemetry::WARN_LOG_FAILED != 0).count();
    assert!(warned > 500, "{warned} cycles with the warning");
    assert!(live.cycles.first().unwrap().warnings == 0, "no warning before the disk filled");
}
