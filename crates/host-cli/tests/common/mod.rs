//! What the end-to-end tests of host-cli share: the binaries and running them.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The host-cli binary under test.
pub(crate) fn host_cli() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-cli"))
}

/// The kraken-ctl binary of this workspace, built now if needed (it is another package's
/// binary, so cargo does not build it for this package's tests), with the profile this
/// test was built with (the directory it runs from: `debug` is the dev profile).
pub(crate) fn kraken_ctl() -> PathBuf {
    let path = Path::new(env!("CARGO_BIN_EXE_host-cli")).with_file_name("kraken-ctl");
    let profile = match path.parent().and_then(Path::file_name).and_then(|d| d.to_str()) {
        Some("debug") | None => "dev".to_owned(),
        Some(other) => other.to_owned(),
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--locked", "--profile", &profile, "-p", "kraken-ctl", "--bin", "kraken-ctl"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("cargo runs");
    assert!(status.success() && path.exists(), "cannot build kraken-ctl at {}", path.display());
    path
}

/// Run `cmd`: success, stdout, stderr.
pub(crate) fn run(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
