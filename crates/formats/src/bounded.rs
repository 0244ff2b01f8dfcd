//! Reading a file the programs exchange with a size limit: refused by its size before it is
//! read, and read at most one byte past the limit (a pipe or a growing file has no honest
//! size), so no reader allocates what a corrupt or hostile file asks for.

use std::io::Read as _;
use std::path::Path;

/// The text of `path`, at most `limit` bytes; `what` names the kind of file in the refusal
/// ("a truth file").
///
/// # Errors
/// The I/O error (not found, not UTF-8, ...), or one of kind
/// [`std::io::ErrorKind::FileTooLarge`] saying the size and the limit.
pub fn read_text(path: &Path, limit: usize, what: &str) -> std::io::Result<String> {
    let too_large = |bytes: u64| {
        std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("{bytes} bytes: larger than the {limit} bytes {what} may have"),
        )
    };
    let file = std::fs::File::open(path)?;
    let size = file.metadata()?.len();
    if size > limit as u64 {
        return Err(too_large(size));
    }
    let mut text = String::new();
    file.take(limit as u64 + 1).read_to_string(&mut text)?;
    if text.len() > limit {
        return Err(too_large(text.len() as u64));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::read_text;

    #[test]
    fn a_file_past_its_limit_is_refused_by_its_size_and_one_within_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.txt");
        std::fs::write(&path, "0123456789").unwrap();
        assert_eq!(read_text(&path, 10, "a file").unwrap(), "0123456789");
        let e = read_text(&path, 9, "a test file").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::FileTooLarge);
        assert_eq!(e.to_string(), "10 bytes: larger than the 9 bytes a test file may have");
        let missing = read_text(&dir.path().join("none"), 9, "a file").unwrap_err();
        assert_eq!(missing.kind(), std::io::ErrorKind::NotFound);
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert_eq!(read_text(&path, 9, "a file").unwrap_err().kind(), std::io::ErrorKind::InvalidData);
    }
}
