//! What the end-to-end tests share: the workspace's binaries, built with this test's
//! profile, and running them.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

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
            .args(["build", "--locked", "--profile", &profile, "-p", "kraken-ctl", "-p", "kraken-host-cli"])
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
