//! Python entry points for the Fisher information and the information cost.

use super::convert::{array, read, scalar_or_vector, square, FimrsError, IntoPyResult, Substeps};
use super::models::{AnyModel, PyRollout};
use crate::dispatch;
use crate::fisher::{fim_stack, Accumulate, Criterion, InfoSpec};
use crate::model::Model;
use numpy::PyArrayDyn;
use pyo3::prelude::*;

/// Optional weights: `None` (all ones), a scalar, or a length-`n` vector.
fn weights(obj: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Vec<f64>> {
    match obj {
        None => Ok(vec![1.0; n]),
        Some(o) if o.is_none() => Ok(vec![1.0; n]),
        Some(o) => scalar_or_vector(o, "weights", n),
    }
}

fn prior(obj: Option<&Bound<'_, PyAny>>, np: usize) -> PyResult<Option<Vec<f64>>> {
    match obj {
        Some(o) if !o.is_none() => Ok(Some(square(o, "prior_information", np)?)),
        _ => Ok(None),
    }
}

/// The validated arguments shared by the information-cost entry points.
struct InfoArgs {
    any: AnyModel,
    x0: Vec<f64>,
    u: Vec<f64>,
    theta: Vec<f64>,
    n: usize,
    nu: usize,
    spec: InfoSpec,
}

impl InfoArgs {
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn read(
        model: &Bound<'_, PyAny>,
        x0: &Bound<'_, PyAny>,
        U: &Bound<'_, PyAny>,
        theta: &Bound<'_, PyAny>,
        Sigma: &Bound<'_, PyAny>,
        prior_information: Option<&Bound<'_, PyAny>>,
        criterion: &str,
        accumulate: &str,
        weights: Option<&Bound<'_, PyAny>>,
        scale: Option<&Bound<'_, PyAny>>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let any = AnyModel::from_py(model)?;
        let (nx, nu, np) = any.dims();
        let measured = any.measured();
        let x0 = super::convert::vector(x0, "x0", nx)?;
        let (u, shape) = read(U, "U", &[None, Some(nu)])?;
        let n = shape[0];
        let th = super::convert::vector(theta, "theta", np)?;
        let sigma = square(Sigma, "Sigma", measured.len())?;
        let p = prior(prior_information, np)?;
        let w = self::weights(weights, n)?;
        let scale = match scale {
            Some(s) if !s.is_none() => Some(super::convert::vector(s, "scale", np)?),
            _ => None,
        };
        let mask: Option<Vec<bool>> = match mask {
            Some(m) if !m.is_none() => {
                let v: Vec<bool> = m.extract().map_err(|_| {
                    FimrsError::new_err(format!("mask: expected a sequence of {np} booleans"))
                })?;
                Some(v)
            }
            _ => None,
        };
        let crit: Criterion = criterion.parse().py()?;
        let acc: Accumulate = accumulate.parse().py()?;
        let spec = InfoSpec::new(
            measured,
            np,
            n,
            &sigma,
            p.as_deref(),
            &w,
            crit,
            acc,
            scale.as_deref(),
            mask.as_deref(),
        )
        .py()?;
        Ok(Self {
            any,
            x0,
            u,
            theta: th,
            n,
            nu,
            spec,
        })
    }
}

/// Accumulated Fisher information of the parameters along a rollout.
///
/// ``F_i = prior + sum_{k=1..i} w_k phi_k^T C^T Sigma^-1 C phi_k`` where ``C`` selects
/// the model's measured states (``model.measured``: the velocities).
///
/// Parameters
/// ----------
/// rollout : Rollout
///     From ``model.rollout``.
/// Sigma : array_like, shape (m, m)
///     Measurement noise covariance (symmetric positive definite), m = len(model.measured).
/// prior_information : array_like, shape (ntheta, ntheta), optional
///     Prior information (e.g. the estimator's ``inv(P_theta)``); symmetric PSD. Zero if None.
/// weights : float or array_like, shape (N,), optional
///     Measurement weights ``w_k`` (measurements per interval). Ones if None.
///
/// Returns
/// -------
/// ndarray, shape (N, ntheta, ntheta)
///     ``F_1..F_N``.
#[pyfunction]
#[pyo3(signature = (rollout, Sigma, prior_information=None, weights=None))]
#[allow(non_snake_case)]
pub fn fisher_information<'py>(
    py: Python<'py>,
    rollout: &Bound<'py, PyRollout>,
    Sigma: &Bound<'py, PyAny>,
    prior_information: Option<&Bound<'py, PyAny>>,
    weights: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let r = rollout.get();
    let measured = r.model.measured();
    let (n, nx, _, np) = r.dims;
    let sigma = square(Sigma, "Sigma", measured.len())?;
    let p = prior(prior_information, np)?;
    let w = self::weights(weights, n)?;
    let spec = InfoSpec::new(
        measured,
        np,
        n,
        &sigma,
        p.as_deref(),
        &w,
        Criterion::A,
        Accumulate::Sum,
        None,
        None,
    )
    .py()?;
    // φ as the user sees it (a caller may have written to the array: use it as is)
    let phi: Vec<f64> = read(
        r.phi_array(py).bind(py).as_any(),
        "rollout.phi",
        &[Some(n + 1), Some(nx), Some(np)],
    )?
    .0;
    let flat = fim_stack(&phi, n, nx, np, &spec);
    Ok(array(py, flat, &[n, np, np]))
}

/// Information cost of an input sequence and its exact gradient.
///
/// ``value = sum_{i=1..N} crit(F_i)`` (``accumulate="sum"``, the paper's cost) or
/// ``crit(F_N)`` (``"terminal"``), with ``F_i`` as in :func:`fisher_information`.
/// The gradient ``d value / dU`` is computed in Rust by one forward pass and one
/// reverse (adjoint) sweep per parameter, differentiated forward in that parameter:
/// exact, O(N), no finite differences.
///
/// Parameters
/// ----------
/// model : RigidBody6 or Planar3
/// x0 : array_like, shape (nx,)
/// U : array_like, shape (N, nu)
/// theta : array_like, shape (ntheta,)
///     Parameters at which the sensitivities are evaluated (all > 0).
/// dt : float
///     Interval length [s].
/// Sigma : array_like, shape (m, m)
///     Measurement noise covariance of the measured states.
/// prior_information : array_like, shape (ntheta, ntheta), optional
///     Prior information, e.g. ``inv(P_theta)``. Without it the FIM must become
///     positive definite from the motion alone.
/// criterion : {"A", "D", "E"}
///     A: trace of the covariance bound ``F^-1``; D: log det of it (``-log det F``);
///     E: its largest eigenvalue (the gradient of a repeated eigenvalue is that of
///     one eigenvector: a subgradient).
/// accumulate : {"sum", "terminal"}
/// substeps : int
///     RK4 substeps per interval.
/// weights : float or array_like, shape (N,), optional
///     Measurement weights ``w_k`` (e.g. ``dt / dt_meas``).
/// scale : array_like, shape (ntheta,), optional
///     ``D`` in ``F~ = D F D``; ``1 / theta`` makes the criterion relative uncertainty.
/// mask : sequence of bool, shape (ntheta,), optional
///     Parameters that count: the criterion is taken of their marginal covariance
///     ``(F^-1)_SS`` (the others remain unknown nuisance parameters).
/// gradient : bool
///     Compute the gradient (otherwise ``None`` is returned for it).
///
/// Returns
/// -------
/// value : float
/// grad : ndarray, shape (N, nu), or None
///
/// Raises
/// ------
/// FimrsError
///     Bad shapes, non-finite values, non-positive parameters, Sigma not SPD.
/// NumericalError
///     An ``F_i`` is not positive definite (no prior and too little excitation).
#[pyfunction]
#[pyo3(signature = (model, x0, U, theta, dt, Sigma, prior_information=None, criterion="A",
    accumulate="sum", substeps=Substeps(1), *, weights=None, scale=None, mask=None, gradient=true))]
#[pyo3(
    text_signature = "(model, x0, U, theta, dt, Sigma, prior_information=None, criterion='A', accumulate='sum', substeps=1, *, weights=None, scale=None, mask=None, gradient=True)"
)]
#[allow(non_snake_case, clippy::too_many_arguments)]
pub fn info_cost<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    x0: &Bound<'py, PyAny>,
    U: &Bound<'py, PyAny>,
    theta: &Bound<'py, PyAny>,
    dt: f64,
    Sigma: &Bound<'py, PyAny>,
    prior_information: Option<&Bound<'py, PyAny>>,
    criterion: &str,
    accumulate: &str,
    substeps: Substeps,
    weights: Option<&Bound<'py, PyAny>>,
    scale: Option<&Bound<'py, PyAny>>,
    mask: Option<&Bound<'py, PyAny>>,
    gradient: bool,
) -> PyResult<(f64, Option<Bound<'py, PyArrayDyn<f64>>>)> {
    let args = InfoArgs::read(
        model,
        x0,
        U,
        theta,
        Sigma,
        prior_information,
        criterion,
        accumulate,
        weights,
        scale,
        mask,
    )?;
    let InfoArgs {
        any,
        x0,
        u,
        theta: th,
        n,
        nu,
        spec,
    } = args;
    let (value, grad) = py
        .detach(|| {
            dispatch!(any, |m: M| m
                .info_cost(&x0, &u, &th, dt, substeps.0, &spec, gradient))
        })
        .py()?;
    Ok((value, grad.map(|g| array(py, g, &[n, nu]))))
}

/// Gauss-Newton model of the A-criterion information cost.
///
/// With ``F~_i = D F_i D`` (``F_i`` as in :func:`fisher_information`) and its
/// Cholesky factor ``L_i``, ``tr(F~_i^-1) = ||L_i^-1||_F^2``. The residuals are
/// ``r_i = vech(L_i^-1)`` (the lower triangle, row by row), stacked over the
/// stages that count, so that ``r @ r`` is the information cost of
/// :func:`info_cost` with ``criterion="A"``, ``2 J^T r`` its gradient and
/// ``2 J^T J`` a positive semi-definite (Gauss-Newton) model of its Hessian.
/// With a mask the parameters are ordered unselected first, selected last; then
/// the marginal covariance of the selected ones is ``Z_i^T Z_i``, ``Z_i`` the
/// trailing block of ``L_i^-1``, and ``r_i = vech(Z_i)`` (``s (s + 1) / 2``
/// residuals per stage for ``s`` selected parameters).
///
/// The Jacobian is exact: the second derivatives of the RK4 map that
/// ``d phi_k / d u_j`` needs come from one evaluation of the step per interval on
/// nested dual numbers, then a forward recursion carries all input columns.
///
/// Parameters
/// ----------
/// model : RigidBody6 or Planar3
/// x0 : array_like, shape (nx,)
/// U : array_like, shape (N, nu)
/// theta : array_like, shape (ntheta,)
///     Parameters at which the sensitivities are evaluated (all > 0).
/// dt : float
///     Interval length [s].
/// Sigma : array_like, shape (m, m)
///     Measurement noise covariance of the measured states.
/// prior_information : array_like, shape (ntheta, ntheta), optional
///     Prior information, e.g. ``inv(P_theta)``.
/// accumulate : {"sum", "terminal"}
///     Residuals of every ``F_1..F_N`` (the paper's cost) or of ``F_N`` only.
/// substeps : int
///     RK4 substeps per interval.
/// weights : float or array_like, shape (N,), optional
///     Measurement weights ``w_k``.
/// scale : array_like, shape (ntheta,), optional
///     ``D`` in ``F~ = D F D``.
/// mask : sequence of bool, shape (ntheta,), optional
///     Parameters that count (their marginal covariance is used).
///
/// Returns
/// -------
/// value : float
///     ``r @ r``, the A-criterion information cost.
/// grad : ndarray, shape (N, nu)
///     ``2 J^T r``, its gradient with respect to ``U``.
/// residuals : ndarray, shape (n_r,)
///     ``n_r = N s (s + 1) / 2`` for ``"sum"``, ``s (s + 1) / 2`` for ``"terminal"``.
/// jacobian : ndarray, shape (n_r, N * nu)
///     ``d residuals / d U`` with ``U`` flattened row by row; zero where a
///     stage precedes the input (causality).
///
/// Raises
/// ------
/// FimrsError
///     Bad shapes, non-finite values, non-positive parameters, Sigma not SPD.
/// NumericalError
///     An ``F_i`` is not positive definite (no prior and too little excitation).
#[pyfunction]
#[pyo3(signature = (model, x0, U, theta, dt, Sigma, prior_information=None, accumulate="sum",
    substeps=Substeps(1), *, weights=None, scale=None, mask=None))]
#[pyo3(
    text_signature = "(model, x0, U, theta, dt, Sigma, prior_information=None, accumulate='sum', substeps=1, *, weights=None, scale=None, mask=None)"
)]
#[allow(non_snake_case, clippy::too_many_arguments, clippy::type_complexity)]
pub fn info_gauss_newton<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    x0: &Bound<'py, PyAny>,
    U: &Bound<'py, PyAny>,
    theta: &Bound<'py, PyAny>,
    dt: f64,
    Sigma: &Bound<'py, PyAny>,
    prior_information: Option<&Bound<'py, PyAny>>,
    accumulate: &str,
    substeps: Substeps,
    weights: Option<&Bound<'py, PyAny>>,
    scale: Option<&Bound<'py, PyAny>>,
    mask: Option<&Bound<'py, PyAny>>,
) -> PyResult<(
    f64,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
)> {
    let InfoArgs {
        any,
        x0,
        u,
        theta,
        n,
        nu,
        spec,
    } = InfoArgs::read(
        model,
        x0,
        U,
        theta,
        Sigma,
        prior_information,
        "A",
        accumulate,
        weights,
        scale,
        mask,
    )?;
    let gn = py
        .detach(|| {
            dispatch!(any, |m: M| m
                .info_gauss_newton(&x0, &u, &theta, dt, substeps.0, &spec))
        })
        .py()?;
    let nr = gn.residuals.len();
    Ok((
        gn.value,
        array(py, gn.gradient, &[n, nu]),
        array(py, gn.residuals, &[nr]),
        array(py, gn.jacobian, &[nr, n * nu]),
    ))
}
