//! `import kraken`: the Kraken arm stack from Python (pyo3, built by maturin).
//!
//! One Rust module per area, each registering its own classes and functions, so that
//! later areas (identification) slot in beside them:
//!
//! - [`dynamics`]: `kraken.Robot` (URDF or built-in model; RNEA, base wrench,
//!   regressors, mass matrix, gravity, FK, Jacobian; single or stacked states).
//! - [`log`]: `kraken.read_mcap` (the MCAP log as numpy arrays per topic).
//! - [`control`]: `kraken.Controller` (the 500 Hz cycle stepped from Python) and
//!   `kraken.SimArm` (the project's simulated arm, steppable).
//! - [`identify`]: `kraken.Identification` (a `host-cli identify` result: base
//!   parameters, offset, predictions) and `kraken.identify` (the same fit from arrays).
//! - [`errors`]: `kraken.KrakenError` (a `ValueError`) and `kraken.CommandRefused`.

use pyo3::prelude::*;

pub mod arrays;
pub mod control;
pub mod dynamics;
pub mod errors;
pub mod identify;
pub mod log;

/// The extension module `kraken._kraken`, re-exported by `kraken/__init__.py`.
#[pymodule]
fn _kraken(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The workspace version (python/Cargo.toml takes it from the root), which is also the
    // wheel's (pyproject.toml: dynamic version from Cargo) and the binaries' `--version`.
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    dynamics::register(m)?;
    log::register(m)?;
    control::register(m)?;
    identify::register(m)?;
    Ok(())
}
