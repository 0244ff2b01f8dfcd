//! What the end-to-end tests share: the workspace's binaries, built with this test's
//! profile, and running them.

use kraken_telemetry::log::LogContents;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The directory of this profile's binaries (`target/debug` for the dev profile), with
/// `kraken-ctl` and `host-cli` built in it once per test process. They are other packages'
/// binaries, so cargo does not build them for this package's tests.
fn binaries() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // The test runs from target/<profile dir>/deps/<test>-<hash>.
        let exe = std::env::current_exe().expect("the test's path");
        let dir = exe.parent().and_then(Path::parent).expect("target/<profile dir>").to_owned();
        let profile = match dir.file_name().and_then(|d| d.to_str()) {
            Some("debug") | None => "dev".to_owned(),
            Some(other) => other.to_owned(),
        };
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            // The whole workspace's tests, as `cargo test --workspace` builds them: the same
            // features everywhere, so the binaries `cargo test` built are these (a `-p`
            // build resolves other features and builds half the dependencies again).
            .args(["build", "--locked", "--profile", &profile, "--workspace", "--tests"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .expect("cargo runs");
        assert!(status.success(), "cannot build kraken-ctl and host-cli ({profile} profile)");
        dir
    })
}

/// host-cli, as a command.
pub(crate) fn host_cli() -> Command {
    Command::new(binaries().join("host-cli"))
}

/// The kraken-ctl binary.
pub(crate) fn kraken_ctl() -> PathBuf {
    binaries().join("kraken-ctl")
}

/// Run `cmd`: success, stdout, stderr.
#[allow(dead_code)] // not every test binary runs a command to its end
pub(crate) fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `host-cli validate` of the lab arm's `result` on `log`, its channels written to
/// `json`: what it printed, and each channel's name and error ratio (rms over spread).
#[allow(dead_code)] // not every test binary validates
pub(crate) fn validate_lab(result: &Path, log: &Path, json: &Path) -> (String, Vec<(String, f64)>) {
    let (ok, out, err) = run(host_cli()
        .args(["validate", "--model", "lab_2dof", "--result"])
        .arg(result)
        .arg("--json")
        .arg(json)
        .arg(log));
    assert!(ok, "{out}\n{err}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
    let ratios = v.as_array().unwrap().iter();
    (out, ratios.map(|c| (c["name"].as_str().unwrap().to_owned(), c["ratio"].as_f64().unwrap())).collect())
}

/// A kraken-ctl configuration file in `dir` for a test that talks to a live run: telemetry
/// `instance`, no real-time scheduling, the card's lock in `dir`, a supervisor that lets a
/// loaded test machine's late wake-ups pass (these tests are about other things), then the
/// test's own `extra` sections.
#[allow(dead_code)] // not every test binary runs kraken-ctl live
pub(crate) fn live_config(dir: &Path, instance: &str, extra: &str) -> PathBuf {
    let cfg = dir.join("kraken.toml");
    let text = format!(
        "[telemetry]\ninstance = \"{instance}\"\n[loop]\nrealtime = false\n[hal]\nlock_dir = \"{}\"\n\
         [safety]\nmax_stall_periods = 500\nmax_late_cycles = 1000\n{extra}",
        dir.display()
    );
    std::fs::write(&cfg, text).expect("the test's directory is writable");
    cfg
}

/// A log cut anywhere is consistent: the five topics carry the same samples (same count,
/// same stamps), the cycles count up from 0 without a hole, stamps rise, values are finite.
#[allow(dead_code)] // not every test binary reads logs or kills processes
pub(crate) fn check_consistent(log: &LogContents, what: &str) {
    let n = log.cycles.len();
    assert!(
        [log.joint_states.len(), log.joint_commands.len(), log.base_wrench.len(), log.external_wrench.len()]
            .iter()
            .all(|&m| m == n),
        "{what}: topics of unequal length"
    );
    assert_eq!(log.samples().len(), n, "{what}: a sample's five messages differ in stamp");
    assert!(log.gaps.is_empty(), "{what}: holes {:?}", log.gaps);
    let first = log.cycles.first().map_or(0, |c| c.cycle);
    for (k, c) in log.cycles.iter().enumerate() {
        assert_eq!(c.cycle, first + k as u64, "{what}: cycle numbers");
    }
    assert!(log.cycles.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns), "{what}: stamps");
    assert!(
        log.joint_states.iter().all(|j| j.position.iter().chain(&j.velocity).all(|v| v.is_finite())),
        "{what}: a non-finite joint state"
    );
}

/// kraken-ctl started with the configuration `cfg`, logging to `log`, for `seconds`, its
/// output captured for the test to read when it ends.
#[allow(dead_code)] // not every test binary runs kraken-ctl live
pub(crate) fn run_logging(cfg: &Path, log: &Path, seconds: &str) -> Child {
    Command::new(kraken_ctl())
        .arg("--config")
        .arg(cfg)
        .arg("--log")
        .arg(log)
        .args(["--duration", seconds])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("kraken-ctl starts")
}

/// Wait (at most 30 s) until the file at `path` holds `bytes` bytes.
#[allow(dead_code)] // not every test binary reads logs or kills processes
pub(crate) fn wait_for(path: &Path, bytes: u64) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::metadata(path).map_or(0, |m| m.len()) < bytes {
        assert!(Instant::now() < deadline, "{} never reached {bytes} bytes", path.display());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// SIGKILL `child` and reap it.
#[allow(dead_code)] // not every test binary reads logs or kills processes
pub(crate) fn kill(mut child: Child) {
    child.kill().unwrap();
    child.wait().unwrap();
}

/// A secret file in `dir` (a login, a user dictionary): only its owner may read it, as
/// host-cli demands.
#[allow(dead_code)] // only the tests across the tether log in
pub(crate) fn secret(dir: &Path, name: &str, text: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt as _;
    let p = dir.join(name);
    std::fs::write(&p, text).expect("the test's directory is writable");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).expect("a file of ours");
    p
}
