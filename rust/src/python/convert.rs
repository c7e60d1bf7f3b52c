//! numpy ↔ Rust conversion with shape checks, and error mapping.

use crate::error::FimError;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayDyn, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;

// The module path is the importable one, so that the exceptions pickle (a
// failing run in a worker process must reach the parent with its real error).
pyo3::create_exception!(
    fimrs._core,
    FimrsError,
    PyValueError,
    "Invalid input to fimrs (wrong shape, non-finite or non-physical value)."
);
pyo3::create_exception!(
    fimrs._core,
    NumericalError,
    FimrsError,
    "A numerical failure of a well-posed fimrs computation (e.g. a covariance lost positive definiteness)."
);

thread_local! {
    /// The exception a signal handler raised while a core loop polled for it.
    static PENDING: std::cell::RefCell<Option<PyErr>> = const { std::cell::RefCell::new(None) };
}

/// The core's interrupt hook: run Python's signal handlers (Ctrl-C raises
/// `KeyboardInterrupt` there) and keep what they raised for [`to_py`].
pub fn interrupt_hook() -> bool {
    Python::attach(|py| match py.check_signals() {
        Ok(()) => false,
        Err(e) => {
            PENDING.with(|p| *p.borrow_mut() = Some(e));
            true
        }
    })
}

/// Map a core error to the matching Python exception.
pub fn to_py(e: FimError) -> PyErr {
    match e {
        FimError::Numerical { .. } => NumericalError::new_err(e.to_string()),
        FimError::Interrupted => PENDING
            .with(|p| p.borrow_mut().take())
            .unwrap_or_else(|| PyKeyboardInterrupt::new_err("interrupted")),
        _ => FimrsError::new_err(e.to_string()),
    }
}

/// A substep count: an integer >= 1, rejected with a `FimrsError` naming
/// `substeps` otherwise (a negative count would be a bare `OverflowError`).
#[derive(Clone, Copy, Debug)]
pub struct Substeps(pub usize);

impl<'a, 'py> FromPyObject<'a, 'py> for Substeps {
    type Error = PyErr;

    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        let bad = || {
            let got = obj
                .repr()
                .map_or_else(|_| "?".to_string(), |r| r.to_string());
            FimrsError::new_err(format!("substeps: expected an integer >= 1, got {got}"))
        };
        if obj.is_instance_of::<pyo3::types::PyBool>() {
            return Err(bad());
        }
        match obj.extract::<i64>() {
            Ok(v) if v >= 1 => Ok(Substeps(v as usize)),
            _ => Err(bad()),
        }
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
