//! numpy ↔ Rust conversion with shape checks, and error mapping.

use crate::error::FimError;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayDyn, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pyo3::create_exception!(
    _core,
    FimrsError,
    PyValueError,
    "Invalid input to fimrs (wrong shape, non-finite or non-physical value)."
);
pyo3::create_exception!(
    _core,
    NumericalError,
    FimrsError,
    "A numerical failure of a well-posed fimrs computation (e.g. a covariance lost positive definiteness)."
);

/// Map a core error to the matching Python exception.
pub fn to_py(e: FimError) -> PyErr {
    match e {
        FimError::Numerical { .. } => NumericalError::new_err(e.to_string()),
        _ => FimrsError::new_err(e.to_string()),
    }
}

/// Extension to turn core results into Python results.
pub trait IntoPyResult<T> {
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for crate::error::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// Read any array-like as a flat, C-ordered `Vec<f64>` and check its shape;
/// `None` in `shape` accepts any extent. Non-finite values are rejected.
pub fn read(
    obj: &Bound<'_, PyAny>,
    what: &str,
    shape: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let arr: PyArrayLikeDyn<'_, f64, AllowTypeChange> = obj.extract().map_err(|_| {
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default();
        FimrsError::new_err(format!("{what}: expected an array of floats, got {ty}"))
    })?;
    let got = arr.shape().to_vec();
    let fmt = |s: &[Option<usize>]| {
        let parts: Vec<String> = s
            .iter()
            .map(|d| d.map_or("N".to_string(), |v| v.to_string()))
            .collect();
        if parts.len() == 1 {
            format!("({},)", parts[0])
        } else {
            format!("({})", parts.join(", "))
        }
    };
    let ok = got.len() == shape.len()
        && got
            .iter()
            .zip(shape)
            .all(|(g, s)| s.is_none_or(|v| v == *g));
    if !ok {
        return Err(FimrsError::new_err(format!(
            "{what}: expected shape {}, got {:?}",
            fmt(shape),
            got
        )));
    }
    let data: Vec<f64> = arr.as_array().iter().copied().collect();
    crate::error::check_finite(what, &data).py()?;
    Ok((data, got))
}

/// Read a 1-D vector of length `n`.
pub fn vector(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<f64>> {
    Ok(read(obj, what, &[Some(n)])?.0)
}

/// Read an `n x n` matrix (row-major).
pub fn square(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<f64>> {
    Ok(read(obj, what, &[Some(n), Some(n)])?.0)
}

/// Wrap a flat row-major buffer as a numpy array of the given shape.
pub fn array<'py>(py: Python<'py>, data: Vec<f64>, shape: &[usize]) -> Bound<'py, PyArrayDyn<f64>> {
    ArrayD::from_shape_vec(IxDyn(shape), data)
        .expect("buffer length matches shape")
        .into_pyarray(py)
}

/// A 1-D float array, possibly given as a scalar (broadcast to `n`).
pub fn scalar_or_vector(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<f64>> {
    if let Ok(v) = obj.extract::<f64>() {
        crate::error::check_finite(what, &[v]).py()?;
        return Ok(vec![v; n]);
    }
    vector(obj, what, n)
}
