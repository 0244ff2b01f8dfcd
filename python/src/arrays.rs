//! numpy in and out: checked inputs (shape, finiteness) and C-ordered outputs.

use crate::errors::err;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArrayDyn, PyArrayLikeDyn, PyArrayMethods, PyUntypedArrayMethods,
};
use pyo3::prelude::*;

/// An input converted to `f64`, copied into a C-ordered (row-major) buffer, whatever the
/// memory order, strides or byte order of the array it came from.
pub struct Input {
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its values, row-major.
    pub data: Vec<f64>,
}

/// Convert `obj` (a numpy array, list, tuple...) to `f64` values, naming it `name` in errors.
pub fn input(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Input> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> =
        obj.extract().map_err(|e| err(format!("{name}: expected an array of numbers ({e})")))?;
    let shape = arr.shape().to_vec();
    // NOTE: `as_slice` also succeeds for a Fortran-ordered array (it is contiguous), and
    // its memory order is not row order: only a C-contiguous array is copied as memory.
    // Everything else goes through the logical (row-major) iterator.
    let data = match arr.as_slice() {
        Ok(s) if arr.is_c_contiguous() => s.to_vec(),
        _ => arr.as_array().iter().copied().collect(),
    };
    Ok(Input { shape, data })
}

/// An error if any value of `input` is NaN or infinite, naming the first.
pub fn check_finite(name: &str, input: &Input) -> PyResult<()> {
    if let Some(i) = input.data.iter().position(|v| !v.is_finite()) {
        let mut idx = Vec::with_capacity(input.shape.len());
        let mut rest = i;
        for d in input.shape.iter().rev() {
            idx.push(rest % d.max(&1));
            rest /= d.max(&1);
        }
        idx.reverse();
        return Err(err(format!("{name}{idx:?} is {}: inputs must be finite", input.data[i])));
    }
    Ok(())
}

/// A 1-D input of exactly `len` finite values.
pub fn vector(name: &str, obj: &Bound<'_, PyAny>, len: usize) -> PyResult<Vec<f64>> {
    let v = input(name, obj)?;
    if v.shape != [len] {
        return Err(err(format!("{name}: expected shape ({len},), got {}", shape_str(&v.shape))));
    }
    check_finite(name, &v)?;
    Ok(v.data)
}

/// `(3,)` for `[3]`.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

/// A numpy array of `shape` from row-major `data`.
pub fn output<'py>(
    py: Python<'py>,
    shape: Vec<usize>,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let a =
        ArrayD::from_shape_vec(IxDyn(&shape), data).map_err(|e| err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// A 1-D numpy array.
pub fn vec1<'py>(py: Python<'py>, data: &[f64]) -> Bound<'py, numpy::PyArray1<f64>> {
    numpy::PyArray1::from_slice(py, data)
}

/// A `rows x cols` numpy array from row-major `data`.
pub fn mat2<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
    numpy::PyArray1::from_vec(py, data).reshape([rows, cols])
}
