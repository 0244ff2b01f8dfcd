//! Writing a file so that a crash or a full disk never leaves half of it: the whole text to
//! a temporary file beside it, synced, renamed over the target, and the directory synced.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically and durably: after a crash at any instant the file is
/// either the old one (or absent) or the new one, whole. The temporary file
/// (`.<name>.partial` in the same directory) is removed when anything fails.
///
/// # Errors
/// The I/O error, with the path it concerns.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), (PathBuf, std::io::Error)> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.partial"));
    let write = || -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        return Err((tmp, e));
    }
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err((path.to_owned(), e));
    }
    // The rename itself must survive a crash.
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| (dir.to_owned(), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_whole_and_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("result.json");
        write_atomically(&path, b"first").unwrap();
        write_atomically(&path, b"second, longer").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second, longer");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, ["result.json"], "no temporary file left");
        // A target that cannot be written (a directory in its place): the old content of
        // nothing is touched and the temporary file is gone.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir(&blocked).unwrap();
        let (_, e) = write_atomically(&blocked, b"x").unwrap_err();
        assert!(blocked.is_dir(), "{e}");
        assert!(!dir.path().join(".blocked.partial").exists());
    }
}
