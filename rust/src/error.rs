//! Typed errors for bad setup and numerical failure.

use thiserror::Error;

/// Everything that can go wrong in the fimrs core.
///
/// `Input*` variants are caller mistakes (shapes, values); `Numerical` is a
/// failure of a well-posed computation (e.g. a covariance that lost positive
/// definiteness). The Python layer maps the first kind to `ValueError`
/// subclasses and the second to `fimrs.NumericalError`.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FimError {
    /// An array had the wrong length or shape.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    /// A value was NaN or infinite.
    #[error("{what} must be finite, got {value} at index {index}")]
    NonFinite {
        what: String,
        index: usize,
        value: f64,
    },
    /// A value outside its admissible range (non-positive mass, bad option, ...).
    #[error("{what}: expected {expected}, got {got}")]
    Value {
        what: String,
        expected: String,
        got: String,
    },
    /// A matrix that must be symmetric positive (semi-)definite is not.
    #[error("{what}: expected {expected}, got {got}")]
    NotPositiveDefinite {
        what: String,
        expected: String,
        got: String,
    },
    /// A numerical failure of a computation whose inputs were valid.
    #[error("numerical failure in {what}: {reason}")]
    Numerical { what: String, reason: String },
    /// The host asked a long computation to stop (Ctrl-C); nothing was committed.
    #[error("interrupted")]
    Interrupted,
}

/// Result alias used across the crate.
pub type Result<T> = std::result::Result<T, FimError>;

impl FimError {
    pub fn shape(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        FimError::Shape {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }
    pub fn value(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        FimError::Value {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }
    /// Not symmetric positive definite; `got` says what was found.
    pub fn not_pd(what: impl Into<String>, got: impl ToString) -> Self {
        Self::matrix(what, "a symmetric positive definite matrix", got)
    }
    /// Not symmetric positive semi-definite; `got` says what was found.
    pub fn not_psd(what: impl Into<String>, got: impl ToString) -> Self {
        Self::matrix(what, "a symmetric positive semi-definite matrix", got)
    }
    fn matrix(what: impl Into<String>, expected: &str, got: impl ToString) -> Self {
        FimError::NotPositiveDefinite {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }
    pub fn numerical(what: impl Into<String>, reason: impl ToString) -> Self {
        FimError::Numerical {
            what: what.into(),
            reason: reason.to_string(),
        }
    }
}

/// Check that `v` has length `n`.
pub fn check_len(what: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() != n {
        return Err(FimError::shape(
            what,
            format!("length {n}"),
            format!("length {}", v.len()),
        ));
    }
    Ok(())
}

/// Check that every entry of `v` is finite.
pub fn check_finite(what: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|a| !a.is_finite()) {
        Some(index) => Err(FimError::NonFinite {
            what: what.into(),
            index,
            value: v[index],
        }),
        None => Ok(()),
    }
}

/// Check a row-major `n x n` matrix: shape, finite, symmetric (to 1e-9 of its
/// largest entry). Returns the symmetrized matrix.
pub fn check_symmetric(what: &str, a: &[f64], n: usize) -> Result<nalgebra::DMatrix<f64>> {
    if a.len() != n * n {
        return Err(FimError::shape(
            what,
            format!("{n}x{n} matrix"),
            format!("{} entries", a.len()),
        ));
    }
    check_finite(what, a)?;
    let m = nalgebra::DMatrix::from_row_slice(n, n, a);
    let scale = m.amax().max(f64::MIN_POSITIVE);
    for i in 0..n {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                return Err(FimError::matrix(
                    what,
                    "a symmetric matrix",
                    format!(
                        "entry ({i},{j}) = {} but ({j},{i}) = {}",
                        m[(i, j)],
                        m[(j, i)]
                    ),
                ));
            }
        }
    }
    Ok((&m + m.transpose()) * 0.5)
}

/// Check a row-major `n x n` matrix for symmetry and positive definiteness.
pub fn check_spd(what: &str, a: &[f64], n: usize) -> Result<nalgebra::DMatrix<f64>> {
    let sym = check_symmetric(what, a, n)?;
    if nalgebra::Cholesky::new(sym.clone()).is_none() {
        let ev = sym.symmetric_eigenvalues().min();
        return Err(FimError::not_pd(
            what,
            format!("smallest eigenvalue {ev:.3e}"),
        ));
    }
    Ok(sym)
}

/// Check a row-major `n x n` matrix for symmetry and positive semi-definiteness
/// (eigenvalues down to `-1e-12` of the largest entry are taken as zero).
pub fn check_psd(what: &str, a: &[f64], n: usize) -> Result<nalgebra::DMatrix<f64>> {
    let sym = check_symmetric(what, a, n)?;
    let ev = sym.clone().symmetric_eigenvalues().min();
    if ev < -1e-12 * sym.amax() {
        return Err(FimError::not_psd(
            what,
            format!("smallest eigenvalue {ev:.3e}"),
        ));
    }
    Ok(sym)
}
