//! Python class `fimrs.UKF` over the core filter of each model.

use super::convert::{array, read, square, vector, IntoPyResult, Substeps};
use super::detection::PyChangeDetector;
use super::models::AnyModel;
use crate::model::Model;
use crate::model::TapeModel;
use crate::model::MAXN;
use crate::ukf::{
    Consistency, History, Planar3Ukf, RigidBody6FullUkf, RigidBody6Ukf, Ukf, UkfOptions, ALARM,
    DEFAULT_ALPHA, DEFAULT_GATE, DEFAULT_REACQUIRE, DEFAULT_WINDOW,
};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};

/// The core filter behind a `fimrs.UKF`.
#[derive(Clone)]
pub(super) enum AnyUkf {
    RigidBody6(RigidBody6Ukf),
    RigidBody6Full(RigidBody6FullUkf),
    Planar3(Planar3Ukf),
    Tape(Ukf<TapeModel>),
}

/// Run `$body` with `$f` bound to the concrete filter.
macro_rules! with_ukf {
    ($any:expr, |$f:ident| $body:expr) => {
        match $any {
            AnyUkf::RigidBody6($f) => $body,
            AnyUkf::RigidBody6Full($f) => $body,
            AnyUkf::Planar3($f) => $body,
            AnyUkf::Tape($f) => $body,
        }
    };
}
pub(super) use with_ukf;

/// Unscented Kalman filter for the velocities and the mass and inertia
/// parameters of a model, from measured velocities and a known pose.
///
/// The joint state is ``x = [v, theta]``: the model's measured (velocity)
/// states in ``model.measured`` order, then its parameters (RigidBody6:
/// ``[v, w, m, Ixx, Iyy, Izz]``, 10 states, or with ``inertia="full"``
/// ``[v, w, m, c, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``, 16 states; Planar3:
/// ``[vx, vy, wz, m, Izz]``, 5 states). ``predict`` propagates every sigma point with the model's RK4
/// from the given pose and the point's velocities; the parameters follow a
/// random walk. ``update`` uses ``y = v + w``, ``w ~ N(0, R)``.
///
/// Parameters
/// ----------
/// model : RigidBody6 or Planar3
///     The dynamics model.
/// theta0 : array_like, shape (ntheta,)
///     Initial parameter estimate. Must be physical: positive, and for
///     RigidBody6 the triangle inequalities ``Ixx + Iyy >= Izz`` (cyclic); with
///     ``inertia="full"`` an inertia about the centre of mass that is positive
///     definite with eigenvalues satisfying them (``model.check_physical``).
/// P_theta0 : array_like, shape (ntheta, ntheta)
///     Prior covariance of ``theta`` (symmetric positive definite).
/// velocity0 : array_like, shape (ny,), optional
///     Initial velocity estimate (default zeros).
/// P_velocity0 : array_like, shape (ny, ny), optional
///     Initial velocity covariance (default ``R``).
/// Q : array_like, shape (n, n), optional
///     Process noise of the joint state ``[v, theta]`` added per ``predict``
///     call (symmetric positive semi-definite). Default
///     ``diag(1e-2 * R, (1e-5 * theta0)**2)``.
/// R : array_like, shape (ny, ny)
///     Measurement noise covariance (symmetric positive definite). Required.
/// alpha, beta, kappa : float, optional
///     Van der Merwe sigma-point parameters, ``0 < alpha <= 1``, ``beta >= 0``,
///     ``n + kappa > 0``. The default ``alpha=1, kappa=0`` has no negative
///     weight (tiny alpha gives a centre weight near ``1 - 1/alpha**2``).
/// substeps : int, optional
///     RK4 substeps per ``predict`` interval.
/// gate : float or None, optional
///     Innovation gate: a measurement whose NIS exceeds the chi-square
///     quantile of this probability (``ny`` degrees of freedom) is rejected
///     and leaves the filter unchanged. Default 0.9999: a consistent filter
///     rejects one measurement in 10,000, and a gross outlier (a glitch of
///     tens of sigma on one channel) is rejected. None accepts every
///     measurement.
/// reacquire : int or None, optional
///     After this many consecutive gated measurements (default 10), the next
///     one that fails the gate is taken as evidence that the prediction, not
///     the sensor, is wrong (a wrong initial velocity, an unmodelled push):
///     the velocity rows and columns of the covariance are scaled by
///     ``sqrt(NIS / ny)`` and the measurement is used; the parameters move no
///     more than an ordinary measurement moves them. None never re-acquires.
/// nis_window : int, optional
///     Window (measurements) of the consistency monitor, see ``consistency``.
/// detector : ChangeDetector or None, optional
///     Detect unannounced parameter changes on the innovations; on an alarm
///     the parameter covariance is re-opened and the event recorded in
///     ``events`` (see ``ChangeDetector``). None (default) assumes constant
///     parameters; announced changes use ``reset_parameters`` or
///     ``inflate_parameters``.
///
/// Notes
/// -----
/// Physical consistency: the filter runs on ``[v, eta]`` with
/// ``eta = log(theta)``, so every sigma point and every estimate has positive
/// mass and inertias. The prior is matched as a log-normal:
/// ``P_eta = log(1 + P_theta0 / outer(theta0, theta0))`` (elementwise), and
/// ``P_theta`` is reported through the inverse map, so that a fresh filter
/// reports exactly ``theta0, P_theta0``; this keeps wide priors (a standard
/// deviation many times the guess) well posed. No single update may change a
/// parameter by more than a factor 1e8 (possible only far outside the gate):
/// such an update raises ``NumericalError`` and changes nothing.
///
/// After an update whose mean violates a triangle inequality of the principal
/// inertias, the mean is projected onto it in the metric of the filter's
/// covariance (closed form; ``n_projected`` counts them). ``Q`` is mapped to
/// the filter's coordinates by the delta method at the current mean;
/// ``x_filter`` and ``P_filter`` expose the filter's own coordinates.
///
/// Faults: ``update`` raises ``FimrsError`` for a non-finite or wrongly
/// shaped ``y`` and leaves the filter unchanged. A dropped or corrupted
/// measurement is skipped by not calling ``update`` (``predict`` alone
/// carries the estimate forward), e.g.
/// ``if np.isfinite(y).all(): ukf.update(y)``.
///
/// The measurement is linear, so the update is the exact closed form
/// (``S = P_vv + R``, Joseph-form covariance), identical to filterpy's UKF,
/// which redraws sigma points after ``predict``. Every operation either
/// succeeds or leaves the filter unchanged: invalid arguments raise
/// ``FimrsError`` (a ``ValueError``), a covariance that is not positive
/// definite raises ``NumericalError``.
///
/// References
/// ----------
/// R. van der Merwe, "Sigma-Point Kalman Filters for Probabilistic Inference
/// in Dynamic State-Space Models", PhD thesis, 2004.
/// D. Simon, T. L. Chia, "Kalman filtering with state equality constraints",
/// IEEE Trans. Aerospace and Electronic Systems, 2002.
#[pyclass(name = "UKF", module = "fimrs._core")]
pub struct PyUkf {
    pub(super) inner: AnyUkf,
    model: Py<PyAny>,
}

/// The filter of `model` in the state `state` (the bytes of `UKF.__reduce__`).
#[pyfunction]
#[pyo3(name = "_restore_ukf")]
pub fn restore_ukf(model: &Bound<'_, PyAny>, state: &[u8]) -> PyResult<PyUkf> {
    let inner = match AnyModel::from_py(model)? {
        AnyModel::RigidBody6(m) => AnyUkf::RigidBody6(Ukf::restore(m, state).py()?),
        AnyModel::RigidBody6Full(m) => AnyUkf::RigidBody6Full(Ukf::restore(m, state).py()?),
        AnyModel::Planar3(m) => AnyUkf::Planar3(Ukf::restore(m, state).py()?),
        AnyModel::Tape(m) => AnyUkf::Tape(Ukf::restore(m, state).py()?),
    };
    Ok(PyUkf {
        inner,
        model: model.clone().unbind(),
    })
}

/// Dimensions of a model's filter: `(nu, npose, ny, ntheta)`.
fn dims(any: &AnyModel) -> (usize, usize, usize, usize) {
    let (nx, nu, np) = any.dims();
    let ny = any.measured().len();
    (nu, nx - ny, ny, np)
}

impl PyUkf {
    pub(super) fn dims(&self) -> (usize, usize, usize, usize) {
        with_ukf!(&self.inner, |f| (
            f.model().nu(),
            f.npose(),
            f.ny(),
            f.n() - f.ny()
        ))
    }
}

fn matrix<'py>(py: Python<'py>, m: &nalgebra::DMatrix<f64>) -> Bound<'py, PyArrayDyn<f64>> {
    array(
        py,
        m.transpose().iter().copied().collect(),
        &[m.nrows(), m.ncols()],
    )
}

/// Read a length-`out.len()` float vector into `out`. Contiguous float64
/// arrays take a fast path (the per-step calls are this binding's hot path);
/// everything else, including every error, goes through [`vector`].
fn read_into(obj: &Bound<'_, PyAny>, what: &str, out: &mut [f64]) -> PyResult<()> {
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let ro = a.readonly();
        if let Ok(v) = ro.as_slice() {
            if v.len() == out.len() && v.iter().all(|x| x.is_finite()) {
                out.copy_from_slice(v);
                return Ok(());
            }
        }
    }
    out.copy_from_slice(&vector(obj, what, out.len())?);
    Ok(())
}

/// A count option (>= 1) as `usize`, with an error naming it otherwise.
fn count(v: i64, what: &str) -> PyResult<usize> {
    if v < 1 {
        return Err(super::convert::FimrsError::new_err(format!(
            "{what}: expected an integer >= 1, got {v}"
        )));
    }
    Ok(v as usize)
}

fn optional<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    f: impl FnOnce(&Bound<'py, PyAny>) -> PyResult<Vec<f64>>,
) -> PyResult<Option<Vec<f64>>> {
    match obj {
        Some(o) if !o.is_none() => Ok(Some(f(o)?)),
        _ => Ok(None),
    }
}

#[pymethods]
impl PyUkf {
    #[new]
    #[pyo3(signature = (model, theta0, P_theta0, *, velocity0=None, P_velocity0=None, Q=None,
        R, alpha=DEFAULT_ALPHA, beta=2.0, kappa=0.0, substeps=Substeps(1), gate=Some(DEFAULT_GATE),
        reacquire=Some(DEFAULT_REACQUIRE as i64), nis_window=DEFAULT_WINDOW as i64,
        detector=None))]
    #[pyo3(
        text_signature = "(model, theta0, P_theta0, *, velocity0=None, P_velocity0=None, Q=None, R, alpha=1.0, beta=2.0, kappa=0.0, substeps=1, gate=0.9999, reacquire=10, nis_window=100, detector=None)"
    )]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn py_new(
        model: &Bound<'_, PyAny>,
        theta0: &Bound<'_, PyAny>,
        P_theta0: &Bound<'_, PyAny>,
        velocity0: Option<&Bound<'_, PyAny>>,
        P_velocity0: Option<&Bound<'_, PyAny>>,
        Q: Option<&Bound<'_, PyAny>>,
        R: &Bound<'_, PyAny>,
        alpha: f64,
        beta: f64,
        kappa: f64,
        substeps: Substeps,
        gate: Option<f64>,
        reacquire: Option<i64>,
        nis_window: i64,
        detector: Option<PyRef<'_, PyChangeDetector>>,
    ) -> PyResult<Self> {
        let any = AnyModel::from_py(model)?;
        let (_, _, ny, np) = dims(&any);
        let n = ny + np;
        let theta0 = vector(theta0, "theta0", np)?;
        let p_theta0 = square(P_theta0, "P_theta0", np)?;
        let r = square(R, "R", ny)?;
        let opts = UkfOptions {
            velocity0: optional(velocity0, |o| vector(o, "velocity0", ny))?,
            p_velocity0: optional(P_velocity0, |o| square(o, "P_velocity0", ny))?,
            q: optional(Q, |o| square(o, "Q", n))?,
            alpha,
            beta,
            kappa,
            substeps: substeps.0,
            gate,
            reacquire: reacquire.map(|r| count(r, "reacquire")).transpose()?,
            nis_window: count(nis_window, "nis_window")?,
            detector: detector.map(|d| d.0.clone()),
        };
        let inner = match any {
            AnyModel::RigidBody6(m) => {
                AnyUkf::RigidBody6(RigidBody6Ukf::new(m, &theta0, &p_theta0, &r, &opts).py()?)
            }
            AnyModel::RigidBody6Full(m) => AnyUkf::RigidBody6Full(
                RigidBody6FullUkf::new(m, &theta0, &p_theta0, &r, &opts).py()?,
            ),
            AnyModel::Planar3(m) => {
                AnyUkf::Planar3(Planar3Ukf::new(m, &theta0, &p_theta0, &r, &opts).py()?)
            }
            AnyModel::Tape(m) => AnyUkf::Tape(Ukf::new(m, &theta0, &p_theta0, &r, &opts).py()?),
        };
        Ok(Self {
            inner,
            model: model.clone().unbind(),
        })
    }

    /// Time update over one interval.
    ///
    /// Parameters
    /// ----------
    /// u : array_like, shape (nu,)
    ///     Input, held constant over the interval.
    /// dt : float
    ///     Interval length (s), positive.
    /// pose : array_like, shape (nx - ny,)
    ///     The known pose at the start of the interval: ``[r, q]`` (7) for
    ///     RigidBody6 with a unit quaternion ``(x, y, z, w)``, ``[px, py, psi]``
    ///     for Planar3.
    #[pyo3(text_signature = "($self, u, dt, pose)")]
    fn predict(&mut self, u: &Bound<'_, PyAny>, dt: f64, pose: &Bound<'_, PyAny>) -> PyResult<()> {
        let (nu, npose, _, _) = self.dims();
        let (mut ub, mut pb) = ([0.0; MAXN], [0.0; MAXN]);
        read_into(u, "u", &mut ub[..nu])?;
        read_into(pose, "pose", &mut pb[..npose])?;
        with_ukf!(&mut self.inner, |f| f.predict(&ub[..nu], dt, &pb[..npose])).py()
    }

    /// Measurement update with measured velocities.
    ///
    /// Parameters
    /// ----------
    /// y : array_like, shape (ny,)
    ///     Measured velocities in ``model.measured`` order.
    /// R : array_like, shape (ny, ny), optional
    ///     This measurement's own noise covariance (symmetric positive
    ///     definite), e.g. the covariance a ROS odometry message carries;
    ///     default the filter's ``R``, which it does not change. A rejected
    ///     ``R`` raises ``FimrsError`` and leaves the filter unchanged.
    ///
    /// Returns
    /// -------
    /// bool
    ///     True if the measurement was used, False if the gate rejected it
    ///     (the state is then unchanged; ``nis`` and ``log_likelihood`` still
    ///     describe it).
    #[pyo3(signature = (y, R=None), text_signature = "($self, y, R=None)")]
    #[allow(non_snake_case)]
    fn update(&mut self, y: &Bound<'_, PyAny>, R: Option<&Bound<'_, PyAny>>) -> PyResult<bool> {
        let (_, _, ny, _) = self.dims();
        let mut yb = [0.0; MAXN];
        read_into(y, "y", &mut yb[..ny])?;
        let r = optional(R, |o| square(o, "R", ny))?;
        let inn = with_ukf!(&mut self.inner, |f| f
            .update_with_covariance(&yb[..ny], r.as_deref()))
        .py()?;
        Ok(inn.accepted)
    }

    /// Run ``predict(U[k], dt[k], poses[k])`` then ``update(Y[k])`` for every
    /// step of a recorded sequence, without the GIL.
    ///
    /// All or nothing: on error (the message names the step) the filter is
    /// unchanged; on success it ends in the state after the last step.
    ///
    /// Parameters
    /// ----------
    /// U : array_like, shape (K, nu)
    /// poses : array_like, shape (K, nx - ny)
    ///     Pose at the start of each interval.
    /// Y : array_like, shape (K, ny)
    ///     Measurement at the end of each interval.
    /// dt : float or array_like, shape (K,)
    ///
    /// Returns
    /// -------
    /// UKFHistory
    ///     Estimates and covariances after each step.
    #[pyo3(text_signature = "($self, U, poses, Y, dt)")]
    #[allow(non_snake_case)]
    fn batch_filter(
        &mut self,
        py: Python<'_>,
        U: &Bound<'_, PyAny>,
        poses: &Bound<'_, PyAny>,
        Y: &Bound<'_, PyAny>,
        dt: &Bound<'_, PyAny>,
    ) -> PyResult<PyUkfHistory> {
        let (nu, npose, ny, np) = self.dims();
        let (y, shape) = read(Y, "Y", &[None, Some(ny)])?;
        let k = shape[0];
        let (u, _) = read(U, "U", &[Some(k), Some(nu)])?;
        let (poses, _) = read(poses, "poses", &[Some(k), Some(npose)])?;
        let dt = match dt.extract::<f64>() {
            Ok(v) => vec![v],
            Err(_) => vector(dt, "dt", k)?,
        };
        let inner = &mut self.inner;
        let h = py
            .detach(|| with_ukf!(inner, |f| f.batch(k, &u, &poses, &y, &dt)))
            .py()?;
        Ok(PyUkfHistory::new(py, h, ny, np))
    }

    /// Normalized estimation error squared of a true joint state.
    ///
    /// Parameters
    /// ----------
    /// x_true : array_like, shape (n,)
    ///     True ``[v, theta]`` (physical).
    ///
    /// Returns
    /// -------
    /// float
    ///     ``e^T P^-1 e`` in filter coordinates (chi-square with n degrees of
    ///     freedom for a consistent filter).
    #[pyo3(text_signature = "($self, x_true)")]
    fn nees(&self, x_true: &Bound<'_, PyAny>) -> PyResult<f64> {
        let (_, _, ny, np) = self.dims();
        let x = vector(x_true, "x_true", ny + np)?;
        with_ukf!(&self.inner, |f| f.nees(&x)).py()
    }

    /// An independent copy of the filter.
    fn copy(&self, py: Python<'_>) -> Self {
        Self {
            inner: self.inner.clone(),
            model: self.model.clone_ref(py),
        }
    }

    fn __copy__(&self, py: Python<'_>) -> Self {
        self.copy(py)
    }

    /// Pickles as its model and a snapshot of its complete state (estimate,
    /// covariance, noise, gate and counters, consistency monitor, change
    /// detector, events and replay log): the unpickled filter continues
    /// exactly where this one stopped.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let me = slf.borrow();
        let state = PyBytes::new(py, &with_ukf!(&me.inner, |f| f.snapshot()));
        let restore = py.import("fimrs._core")?.getattr("_restore_ukf")?;
        let args = PyTuple::new(py, [me.model.bind(py).clone(), state.into_any()])?;
        PyTuple::new(py, [restore, args.into_any()])
    }

    /// Parameter estimate ``theta``, shape (ntheta,); always physical.
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let t = with_ukf!(&self.inner, |f| f.theta());
        let n = t.len();
        array(py, t, &[n])
    }

    /// Marginal covariance of ``theta``, shape (ntheta, ntheta).
    #[getter(P_theta)]
    fn p_theta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let (_, _, _, np) = self.dims();
        array(py, with_ukf!(&self.inner, |f| f.p_theta()), &[np, np])
    }

    /// Standard deviations of ``theta``, shape (ntheta,).
    #[getter]
    fn theta_std<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let (_, _, _, np) = self.dims();
        let p = with_ukf!(&self.inner, |f| f.p_theta());
        array(py, (0..np).map(|i| p[i * np + i].sqrt()).collect(), &[np])
    }

    /// Velocity estimate ``v`` (the measured states, in ``model.measured``
    /// order), shape (ny,): the first ``ny`` entries of ``x``.
    #[getter]
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let (_, _, ny, _) = self.dims();
        with_ukf!(&self.inner, |f| array(
            py,
            f.x().as_slice()[..ny].to_vec(),
            &[ny]
        ))
    }

    /// Covariance of ``velocity``, shape (ny, ny).
    #[getter(P_velocity)]
    fn p_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let (_, _, ny, _) = self.dims();
        with_ukf!(&self.inner, |f| matrix(
            py,
            &f.p().view((0, 0), (ny, ny)).into_owned()
        ))
    }

    /// Joint mean ``[v, theta]``, shape (n,).
    #[getter]
    fn x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| {
            let x = f.x();
            array(py, x.as_slice().to_vec(), &[x.len()])
        })
    }

    /// Joint covariance of ``[v, theta]``, shape (n, n) (delta method from
    /// the filter coordinates).
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| matrix(py, &f.p()))
    }

    /// Mean in the filter's coordinates ``[v, eta]``, shape (n,).
    #[getter]
    fn x_filter<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| {
            let z = f.filter_mean();
            array(py, z.as_slice().to_vec(), &[z.len()])
        })
    }

    /// Covariance in the filter's coordinates ``[v, eta]``, shape (n, n).
    #[getter(P_filter)]
    fn p_filter<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| matrix(py, f.filter_cov()))
    }

    /// Normalized innovation squared of the last update (NaN before the first).
    #[getter]
    fn nis(&self) -> f64 {
        with_ukf!(&self.inner, |f| f.last()).map_or(f64::NAN, |i| i.nis)
    }

    /// Log-likelihood ``log N(y; y_pred, S)`` of the last update (NaN before the first).
    #[getter]
    fn log_likelihood(&self) -> f64 {
        with_ukf!(&self.inner, |f| f.last()).map_or(f64::NAN, |i| i.log_likelihood)
    }

    /// Whether the gate rejected the last measurement.
    #[getter]
    fn gated(&self) -> bool {
        with_ukf!(&self.inner, |f| f.last()).is_some_and(|i| !i.accepted)
    }

    /// Number of measurements rejected by the gate so far.
    #[getter]
    fn n_gated(&self) -> usize {
        with_ukf!(&self.inner, |f| f.n_gated())
    }

    /// Number of updates whose mean was projected onto a triangle inequality.
    #[getter]
    fn n_projected(&self) -> usize {
        with_ukf!(&self.inner, |f| f.n_projected())
    }

    /// Number of measurement updates attempted (accepted or gated).
    #[getter]
    fn n_updates(&self) -> usize {
        with_ukf!(&self.inner, |f| f.n_updates())
    }

    /// Number of gated measurements used to re-acquire (see ``reacquire``).
    #[getter]
    fn n_reacquired(&self) -> usize {
        with_ukf!(&self.inner, |f| f.n_reacquired())
    }

    /// Whether the last measurement failed the gate and was used to re-acquire.
    #[getter]
    fn reacquired(&self) -> bool {
        with_ukf!(&self.inner, |f| f.last()).is_some_and(|i| i.reacquired)
    }

    /// Consecutive gated measurements after which the filter re-acquires, or None.
    #[getter]
    fn reacquire(&self) -> Option<usize> {
        with_ukf!(&self.inner, |f| f.reacquire())
    }

    /// Length of the consistency monitor's window (measurements).
    #[getter]
    fn nis_window(&self) -> usize {
        with_ukf!(&self.inner, |f| f.nis_window())
    }

    /// Consistency of the filter's noise model over its last ``nis_window``
    /// measurements.
    ///
    /// Returns
    /// -------
    /// dict
    ///     ``count`` (measurements in the window), ``nis_mean`` (mean NIS of
    ///     those that passed the gate; ``ny`` when consistent) and
    ///     ``nis_expected`` (``ny``), ``nis_p_value`` (two-sided test of their
    ///     NIS sum against chi-square with ``m * ny`` degrees of freedom),
    ///     ``gated_fraction`` and ``gated_expected`` (``1 - gate``),
    ///     ``gated_p_value`` (one-sided binomial test: too many gated),
    ///     ``alarm`` (the p-value threshold, 1e-3) and ``consistent`` (both
    ///     p-values at or above it). NaN entries mean no measurement passed.
    ///
    /// Notes
    /// -----
    /// A measurement noise larger than ``R`` shows as ``nis_mean > ny`` and a
    /// high gated fraction; a smaller one as ``nis_mean < ny``. The monitor
    /// reports; it does not change the filter.
    #[pyo3(text_signature = "($self)")]
    fn consistency<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (_, _, ny, _) = self.dims();
        let c: Consistency = with_ukf!(&self.inner, |f| f.consistency());
        let gate = with_ukf!(&self.inner, |f| f.gate()).map(|g| g.0);
        let d = PyDict::new(py);
        d.set_item("count", c.count)?;
        d.set_item("nis_mean", c.nis_mean)?;
        d.set_item("nis_expected", ny as f64)?;
        d.set_item("nis_p_value", c.nis_p_value)?;
        d.set_item("gated_fraction", c.gated_fraction)?;
        d.set_item("gated_expected", gate.map_or(0.0, |g| 1.0 - g))?;
        d.set_item("gated_p_value", c.gated_p_value)?;
        d.set_item("alarm", ALARM)?;
        d.set_item("consistent", c.consistent)?;
        Ok(d)
    }

    /// Gate probability, or None.
    #[getter]
    fn gate(&self) -> Option<f64> {
        with_ukf!(&self.inner, |f| f.gate()).map(|g| g.0)
    }

    /// NIS threshold of the gate (chi-square quantile), or None.
    #[getter]
    fn gate_threshold(&self) -> Option<f64> {
        with_ukf!(&self.inner, |f| f.gate()).map(|g| g.1)
    }

    /// Sigma-point mean weights, shape (2n + 1,), centre first.
    #[getter(Wm)]
    fn wm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let w = with_ukf!(&self.inner, |f| f.weights().wm());
        let n = w.len();
        array(py, w, &[n])
    }

    /// Sigma-point covariance weights, shape (2n + 1,), centre first.
    #[getter(Wc)]
    fn wc<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let w = with_ukf!(&self.inner, |f| f.weights().wc());
        let n = w.len();
        array(py, w, &[n])
    }

    #[getter]
    fn alpha(&self) -> f64 {
        with_ukf!(&self.inner, |f| f.weights().alpha)
    }
    #[getter]
    fn beta(&self) -> f64 {
        with_ukf!(&self.inner, |f| f.weights().beta)
    }
    #[getter]
    fn kappa(&self) -> f64 {
        with_ukf!(&self.inner, |f| f.weights().kappa)
    }
    #[getter]
    fn substeps(&self) -> usize {
        with_ukf!(&self.inner, |f| f.substeps())
    }

    /// Process noise of ``[v, theta]``, shape (n, n).
    #[getter(Q)]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| matrix(py, f.q()))
    }

    /// Measurement noise covariance, shape (ny, ny), of every update that
    /// is not given its own; settable (symmetric positive definite, else
    /// ``FimrsError`` and no change).
    #[getter(R)]
    fn r<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        with_ukf!(&self.inner, |f| matrix(py, f.r()))
    }

    #[setter(R)]
    fn set_r(&mut self, r: &Bound<'_, PyAny>) -> PyResult<()> {
        let (_, _, ny, _) = self.dims();
        let r = square(r, "R", ny)?;
        with_ukf!(&mut self.inner, |f| f.set_r(&r)).py()
    }

    /// The model.
    #[getter]
    fn model(&self, py: Python<'_>) -> Py<PyAny> {
        self.model.clone_ref(py)
    }

    /// Joint state dimension ``n = ny + ntheta``.
    #[getter]
    fn dim_x(&self) -> usize {
        let (_, _, ny, np) = self.dims();
        ny + np
    }

    /// Measurement dimension ``ny``.
    #[getter]
    fn dim_y(&self) -> usize {
        self.dims().2
    }

    fn __repr__(&self) -> String {
        let (name, theta) = with_ukf!(&self.inner, |f| (f.model().name().to_string(), f.theta()));
        format!("UKF(model={name}, theta={theta:?})")
    }
}

/// Estimates after each step of ``UKF.batch_filter``.
#[pyclass(name = "UKFHistory", module = "fimrs._core", frozen)]
pub struct PyUkfHistory {
    #[pyo3(get)]
    x: Py<PyArrayDyn<f64>>,
    #[pyo3(get, name = "P")]
    p: Py<PyArrayDyn<f64>>,
    #[pyo3(get)]
    theta: Py<PyArrayDyn<f64>>,
    #[pyo3(get, name = "P_theta")]
    p_theta: Py<PyArrayDyn<f64>>,
    #[pyo3(get)]
    theta_std: Py<PyArrayDyn<f64>>,
    #[pyo3(get)]
    nis: Py<PyArrayDyn<f64>>,
    #[pyo3(get)]
    log_likelihood: Py<PyArrayDyn<f64>>,
    #[pyo3(get)]
    accepted: Py<PyAny>,
    #[pyo3(get)]
    steps: usize,
}

impl PyUkfHistory {
    fn new(py: Python<'_>, h: History, ny: usize, np: usize) -> Self {
        let (k, n) = (h.steps, ny + np);
        let mut theta = Vec::with_capacity(k * np);
        let mut p_theta = Vec::with_capacity(k * np * np);
        let mut std = Vec::with_capacity(k * np);
        for s in 0..k {
            theta.extend_from_slice(&h.x[s * n + ny..(s + 1) * n]);
            let p = &h.p[s * n * n..(s + 1) * n * n];
            for i in ny..n {
                p_theta.extend_from_slice(&p[i * n + ny..(i + 1) * n]);
                std.push(p[i * n + i].sqrt());
            }
        }
        let accepted = numpy::PyArray1::from_vec(py, h.accepted)
            .into_any()
            .unbind();
        Self {
            x: array(py, h.x, &[k, n]).unbind(),
            p: array(py, h.p, &[k, n, n]).unbind(),
            theta: array(py, theta, &[k, np]).unbind(),
            p_theta: array(py, p_theta, &[k, np, np]).unbind(),
            theta_std: array(py, std, &[k, np]).unbind(),
            nis: array(py, h.nis, &[k]).unbind(),
            log_likelihood: array(py, h.log_likelihood, &[k]).unbind(),
            accepted,
            steps: k,
        }
    }
}

#[pymethods]
impl PyUkfHistory {
    fn __len__(&self) -> usize {
        self.steps
    }
    fn __repr__(&self) -> String {
        format!("UKFHistory(steps={})", self.steps)
    }
}
