//! The exceptions of the module.

use pyo3::prelude::*;

pyo3::create_exception!(
    kraken,
    KrakenError,
    pyo3::exceptions::PyValueError,
    "Bad input to kraken: a wrong shape, a NaN, a bad URDF, a corrupt log, a bad setting."
);

pyo3::create_exception!(
    kraken,
    CommandRefused,
    KrakenError,
    "The controller refused a command (not allowed in its phase, or out of range); nothing changed."
);

/// A [`KrakenError`] with `msg`.
pub fn err(msg: impl Into<String>) -> PyErr {
    KrakenError::new_err(msg.into())
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("KrakenError", m.py().get_type::<KrakenError>())?;
    m.add("CommandRefused", m.py().get_type::<CommandRefused>())?;
    Ok(())
}
