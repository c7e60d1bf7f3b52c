//! Python entry points for linear feedback about a plan.

use super::convert::{array, read, vector, IntoPyResult, Substeps};
use super::models::AnyModel;
use crate::dispatch;
use crate::model::Model;
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// Feedback gains ``K_k`` (``du_k = K_k dx_k``) of an unconstrained LQ problem.
///
/// Backward Riccati recursion on ``sum_k 1/2 dx_{k+1}^T H_k dx_{k+1} + 1/2 du_k^T Hu du_k``
/// subject to ``dx_{k+1} = At_k dx_k + Bt_k du_k``.
///
/// Parameters
/// ----------
/// H : array_like, shape (N, ne, ne)
///     State weights (``H[k]`` weighs ``dx_{k+1}``).
/// Hu : array_like, shape (nu, nu)
///     Input weight.
/// At : array_like, shape (N, ne, ne)
/// Bt : array_like, shape (N, ne, nu)
///     The linear dynamics.
///
/// Returns
/// -------
/// ndarray, shape (N, nu, ne)
///
/// Raises
/// ------
/// FimrsError
///     Inconsistent shapes or non-finite values.
/// NumericalError
///     ``Hu + Bt^T S Bt`` is singular.
#[pyfunction]
#[pyo3(signature = (H, Hu, At, Bt))]
#[allow(non_snake_case)]
pub fn lqr_gains<'py>(
    py: Python<'py>,
    H: &Bound<'py, PyAny>,
    Hu: &Bound<'py, PyAny>,
    At: &Bound<'py, PyAny>,
    Bt: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (bt, shape) = read(Bt, "Bt", &[None, None, None])?;
    let (n, ne, nu) = (shape[0], shape[1], shape[2]);
    let (h, _) = read(H, "H", &[Some(n), Some(ne), Some(ne)])?;
    let (hu, _) = read(Hu, "Hu", &[Some(nu), Some(nu)])?;
    let (at, _) = read(At, "At", &[Some(n), Some(ne), Some(ne)])?;
    let k = py
        .detach(|| crate::feedback::lqr_gains(n, ne, nu, &h, &hu, &at, &bt))
        .py()?;
    Ok(array(py, k, &[n, nu, ne]))
}

/// ``u_j = clip(U_j + K_j (x_j - X_ref_j), u_min, u_max)`` flown on the model from ``x``.
///
/// ``x_{j+1}`` is the model's step from ``x_j`` with ``theta`` (quaternion re-normalized);
/// ``-`` is the planner's state difference (the attitude's tangent coordinates
/// ``2 s vec(q_ref* q) / |q_ref|^2`` with the short-way sign ``s``, wrapped angles, plain
/// differences otherwise).
///
/// Parameters
/// ----------
/// model : RigidBody6 or Planar3 or TapeModel
/// x : array_like, shape (nx,)
/// U : array_like, shape (N, nu)
///     Feed-forward inputs.
/// K : array_like, shape (N, nu, ne)
///     Gains on the error state.
/// X_ref : array_like, shape (N, nx)
///     The reference of ``x_j``.
/// theta : array_like, shape (ntheta,)
/// dt : float
/// u_min, u_max : array_like, shape (nu,)
/// substeps : int, optional
///
/// Returns
/// -------
/// ndarray, shape (N, nu)
///     The inputs applied.
///
/// Raises
/// ------
/// FimrsError
///     Bad shapes or values.
/// NumericalError
///     A step of the model overflows.
#[pyfunction]
#[pyo3(signature = (model, x, U, K, X_ref, theta, dt, u_min, u_max, substeps=Substeps(1)))]
#[pyo3(text_signature = "(model, x, U, K, X_ref, theta, dt, u_min, u_max, substeps=1)")]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn fly_closed_loop<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    U: &Bound<'py, PyAny>,
    K: &Bound<'py, PyAny>,
    X_ref: &Bound<'py, PyAny>,
    theta: &Bound<'py, PyAny>,
    dt: f64,
    u_min: &Bound<'py, PyAny>,
    u_max: &Bound<'py, PyAny>,
    substeps: Substeps,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let any = AnyModel::from_py(model)?;
    let (nx, nu, np) = any.dims();
    let ne = nx - usize::from(dispatch!(&any, |m: M| m.quaternion()).is_some());
    let x0 = vector(x, "x", nx)?;
    let (u, shape) = read(U, "U", &[None, Some(nu)])?;
    let n = shape[0];
    let (k, _) = read(K, "K", &[Some(n), Some(nu), Some(ne)])?;
    let (xref, _) = read(X_ref, "X_ref", &[Some(n), Some(nx)])?;
    let th = vector(theta, "theta", np)?;
    let lo = vector(u_min, "u_min", nu)?;
    let hi = vector(u_max, "u_max", nu)?;
    let out = py
        .detach(|| {
            dispatch!(&any, |m: M| crate::feedback::fly_closed_loop(
                m, &x0, &u, &k, &xref, &th, dt, substeps.0, &lo, &hi
            ))
        })
        .py()?;
    Ok(array(py, out, &[n, nu]))
}
