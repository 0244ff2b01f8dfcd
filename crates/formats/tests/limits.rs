//! Every file reader of the crate refuses a file past its limit by its size, before reading
//! it, naming the path (a sparse file: nothing of it is allocated or read).

use kraken_formats::{excitation, hydro, identification, truth};
use std::path::Path;

fn oversized(dir: &Path, name: &str, limit: usize) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::File::create(&path).unwrap().set_len(limit as u64 + 1).unwrap();
    path
}

#[test]
fn every_reader_refuses_a_file_past_its_limit_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: [(&str, String); 4] = [
        (
            "excite.toml",
            excitation::ExcitationFile::load(&oversized(
                d,
                "excite.toml",
                excitation::MAX_EXCITATION_FILE_BYTES,
            ))
            .unwrap_err()
            .to_string(),
        ),
        (
            "RESULT.json",
            identification::IdentificationResult::load(&oversized(
                d,
                "RESULT.json",
                identification::MAX_RESULT_FILE_BYTES,
            ))
            .unwrap_err()
            .to_string(),
        ),
        (
            "arm.hydro.toml",
            hydro::HydroFile::load(&oversized(d, "arm.hydro.toml", hydro::MAX_HYDRO_FILE_BYTES))
                .unwrap_err()
                .to_string(),
        ),
        (
            "run.truth.json",
            truth::TruthFile::load(&oversized(d, "run.truth.json", truth::MAX_TRUTH_FILE_BYTES))
                .unwrap_err()
                .to_string(),
        ),
    ];
    for (name, e) in cases {
        assert!(e.contains(name) && e.contains("bytes: larger than the"), "{name}: {e}");
    }
}
