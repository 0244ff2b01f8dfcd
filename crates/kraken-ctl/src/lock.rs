//! One controller per card: an exclusive `flock` on a file named after each device.
//!
//! A run takes the lock of each device it drives before the device is opened, its log
//! created or its services offered.
//!
//! The files are `<lock dir>/kraken-ctl.<device>.lock` with `<device>` `pci-<address>` for
//! a JR3 or Q8 card and `sim-<instance>` for the simulated arm of a telemetry instance. The
//! holder writes its pid into the file; the kernel releases the lock when the holder's
//! process ends, however it ends, so a crash leaves no stale lock (only a stale pid in a
//! file nobody holds, overwritten by the next owner).

use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Where the lock files go unless `hal.lock_dir` or [`LOCK_DIR_ENV`] says otherwise.
pub(crate) const DEFAULT_LOCK_DIR: &str = "/run/lock";

/// The environment variable naming the lock directory when `hal.lock_dir` is not given.
pub(crate) const LOCK_DIR_ENV: &str = "KRAKEN_LOCK_DIR";

/// The lock directory: `configured` (`hal.lock_dir`), else `$KRAKEN_LOCK_DIR`, else
/// [`DEFAULT_LOCK_DIR`].
pub(crate) fn lock_dir(configured: Option<&Path>) -> PathBuf {
    match (configured, std::env::var_os(LOCK_DIR_ENV)) {
        (Some(dir), _) => dir.to_owned(),
        (None, Some(env)) if !env.is_empty() => PathBuf::from(env),
        _ => PathBuf::from(DEFAULT_LOCK_DIR),
    }
}

/// A device held by this process; the lock goes with the value (or the process).
#[derive(Debug)]
pub(crate) struct DeviceLock {
    _file: File,
}

/// The lock file's name of `device` (`pci-0000:04:00.0`, `sim-default`).
fn file_name(device: &str) -> String {
    let safe: String = device
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || "-_.:".contains(c) { c } else { '_' })
        .collect();
    format!("kraken-ctl.{safe}.lock")
}

/// Take `device`'s lock in `dir` without waiting, for `what` (the configuration key that
/// names the device, for the messages).
///
/// # Errors
/// Another process holds it (naming its pid and the file), or the file cannot be created
/// or written (naming the directory and how to choose another).
pub(crate) fn take(dir: &Path, device: &str, what: &str) -> Result<DeviceLock> {
    let path = dir.join(file_name(device));
    let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).with_context(
        || {
            format!(
                "{what}: cannot create the lock file {} (set hal.lock_dir or {LOCK_DIR_ENV} to a writable directory)",
                path.display()
            )
        },
    )?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = match text.trim().parse::<u32>() {
                Ok(pid) => format!("kraken-ctl pid {pid}"),
                Err(_) => "another kraken-ctl (pid not yet written)".to_owned(),
            };
            bail!(
                "{what}: {device} is in use by {holder} (lock {}); stop that one first, one controller drives a card",
                path.display()
            );
        }
        Err(TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("{what}: cannot lock {}", path.display()));
        }
    }
    let pid = std::process::id();
    file.set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| writeln!(file, "{pid}"))
        .and_then(|()| file.flush())
        .with_context(|| format!("{what}: cannot write the pid into {}", path.display()))?;
    Ok(DeviceLock { _file: file })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_naming_the_first_pid_and_the_lock_goes_with_the_value() {
        let dir = tempfile::tempdir().unwrap();
        let first = take(dir.path(), "pci-0000:04:00.0", "hal.q8_pci").unwrap();
        let text = std::fs::read_to_string(dir.path().join("kraken-ctl.pci-0000:04:00.0.lock")).unwrap();
        assert_eq!(text, format!("{}\n", std::process::id()));
        // flock locks belong to the open file: a second open in this process conflicts too.
        let err = take(dir.path(), "pci-0000:04:00.0", "hal.q8_pci").unwrap_err().to_string();
        assert!(
            err.contains(&format!("in use by kraken-ctl pid {}", std::process::id()))
                && err.contains("hal.q8_pci"),
            "{err}"
        );
        // Another device is free.
        let _other = take(dir.path(), "sim-default", "telemetry.instance").unwrap();
        drop(first);
        take(dir.path(), "pci-0000:04:00.0", "hal.q8_pci").unwrap();
    }

    #[test]
    fn a_missing_directory_says_which_key_to_set() {
        let err = take(Path::new("/nonexistent/kraken"), "sim-x", "telemetry.instance").unwrap_err();
        let msg = format!("{err:#}");
        assert!(
            msg.contains("/nonexistent/kraken/kraken-ctl.sim-x.lock") && msg.contains("hal.lock_dir"),
            "{msg}"
        );
    }

    #[test]
    fn names_keep_only_safe_characters() {
        assert_eq!(file_name("sim-a/b"), "kraken-ctl.sim-a_b.lock");
    }
}
