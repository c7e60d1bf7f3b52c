//! Python classes for the models and their rollouts.

use super::convert::{array, read, vector, FimrsError, IntoPyResult, Substeps};
use super::tape::PyTape;
use crate::integrate;
use crate::model::tape_model::Description;
use crate::model::{ForceFrame, Model, Planar3, RigidBody6, RigidBody6Full, TapeModel};
use crate::sensitivity::{propagate, Rollout};
use crate::ukf::PhysicalParameters;
use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// A concrete model behind the Python classes.
#[derive(Clone, Debug)]
pub enum AnyModel {
    RigidBody6(RigidBody6),
    RigidBody6Full(RigidBody6Full),
    Planar3(Planar3),
    Tape(TapeModel),
}

/// Run `$body` with `$m` bound to the concrete model and `$M` to its type.
#[macro_export]
macro_rules! dispatch {
    ($any:expr, |$m:ident: $M:ident| $body:expr) => {
        match $any {
            $crate::python::models::AnyModel::RigidBody6($m) => {
                #[allow(dead_code)]
                type $M = $crate::model::RigidBody6;
                $body
            }
            $crate::python::models::AnyModel::RigidBody6Full($m) => {
                #[allow(dead_code)]
                type $M = $crate::model::RigidBody6Full;
                $body
            }
            $crate::python::models::AnyModel::Planar3($m) => {
                #[allow(dead_code)]
                type $M = $crate::model::Planar3;
                $body
            }
            $crate::python::models::AnyModel::Tape($m) => {
                #[allow(dead_code)]
                type $M = $crate::model::TapeModel;
                $body
            }
        }
    };
}
#[allow(unused_imports)]
pub use dispatch;

impl AnyModel {
    /// Extract the model from a Python `RigidBody6` or `Planar3` object.
    pub fn from_py(obj: &Bound<'_, PyAny>) -> PyResult<Self> {
        if let Ok(m) = obj.cast::<PyRigidBody6>() {
            return Ok(m.get().0.into());
        }
        if let Ok(m) = obj.cast::<PyPlanar3>() {
            return Ok(AnyModel::Planar3(m.get().0));
        }
        if let Ok(m) = obj.cast::<PyTapeModel>() {
            return Ok(AnyModel::Tape(m.get().model.clone()));
        }
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default();
        Err(FimrsError::new_err(format!(
            "model: expected a fimrs model (fimrs.RigidBody6, fimrs.Planar3, \
             fimrs.CasadiModel or another fimrs._core.TapeModel), got {ty}"
        )))
    }

    pub fn dims(&self) -> (usize, usize, usize) {
        dispatch!(self, |m: M| (m.nx(), m.nu(), m.np()))
    }

    pub fn measured(&self) -> &[usize] {
        dispatch!(self, |m: M| m.measured())
    }
}

/// Result of `model.rollout`: the trajectory and the exact derivatives of the
/// discrete RK4 map.
#[pyclass(name = "Rollout", module = "fimrs._core", frozen)]
pub struct PyRollout {
    /// `(N, nx, nu, nθ)`.
    pub dims: (usize, usize, usize, usize),
    pub model: AnyModel,
    #[pyo3(get)]
    pub dt: f64,
    #[pyo3(get)]
    pub substeps: usize,
    x: Py<PyArrayDyn<f64>>,
    a: Py<PyArrayDyn<f64>>,
    b: Py<PyArrayDyn<f64>>,
    theta_jac: Py<PyArrayDyn<f64>>,
    phi: Py<PyArrayDyn<f64>>,
}

impl PyRollout {
    /// The `φ` array (for the information computations).
    pub fn phi_array(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.phi.clone_ref(py)
    }

    fn new(py: Python<'_>, r: Rollout, model: AnyModel, dt: f64, substeps: usize) -> Self {
        // The buffers move into numpy (no copy).
        let (n, nx, nu, np) = (r.n, r.nx, r.nu, r.np);
        Self {
            x: array(py, r.x, &[n + 1, nx]).unbind(),
            a: array(py, r.a, &[n, nx, nx]).unbind(),
            b: array(py, r.b, &[n, nx, nu]).unbind(),
            theta_jac: array(py, r.theta_jac, &[n, nx, np]).unbind(),
            phi: array(py, r.phi, &[n + 1, nx, np]).unbind(),
            dims: (n, nx, nu, np),
            model,
            dt,
            substeps,
        }
    }
}

#[pymethods]
impl PyRollout {
    /// States `x_0..x_N`, shape `(N+1, nx)`.
    #[getter]
    fn x(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.x.clone_ref(py)
    }
    /// `A_k = ∂x_{k+1}/∂x_k`, shape `(N, nx, nx)`.
    #[getter(A)]
    fn a(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.a.clone_ref(py)
    }
    /// `B_k = ∂x_{k+1}/∂u_k`, shape `(N, nx, nu)`.
    #[getter(B)]
    fn b(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.b.clone_ref(py)
    }
    /// `Θ_k = ∂x_{k+1}/∂θ` through one interval, shape `(N, nx, ntheta)`.
    #[getter]
    fn theta_jac(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.theta_jac.clone_ref(py)
    }
    /// Sensitivities `φ_k = ∂x_k/∂θ` from `x_0`, shape `(N+1, nx, ntheta)`.
    #[getter]
    fn phi(&self, py: Python<'_>) -> Py<PyArrayDyn<f64>> {
        self.phi.clone_ref(py)
    }
    /// Number of intervals `N`.
    #[getter(N)]
    fn n(&self) -> usize {
        self.dims.0
    }
    fn __len__(&self) -> usize {
        self.dims.0
    }
    fn __repr__(&self) -> String {
        format!(
            "Rollout(N={}, nx={}, nu={}, ntheta={}, dt={}, substeps={})",
            self.dims.0, self.dims.1, self.dims.2, self.dims.3, self.dt, self.substeps
        )
    }
}

/// Shared methods of the model classes (the same signatures on each); `$m` is
/// the field holding the Rust model.
macro_rules! model_methods {
    ($py_ty:ident, $m:tt) => {
        #[pymethods]
        impl $py_ty {
            /// State dimension.
            #[getter]
            fn nx(&self) -> usize {
                self.$m.nx()
            }
            /// Input dimension.
            #[getter]
            fn nu(&self) -> usize {
                self.$m.nu()
            }
            /// Parameter dimension.
            #[getter]
            fn ntheta(&self) -> usize {
                self.$m.np()
            }
            #[getter]
            fn state_names(&self) -> Vec<String> {
                (0..self.$m.nx())
                    .map(|i| self.$m.state_name(i).to_string())
                    .collect()
            }
            #[getter]
            fn input_names(&self) -> Vec<String> {
                (0..self.$m.nu())
                    .map(|i| self.$m.input_name(i).to_string())
                    .collect()
            }
            #[getter]
            fn param_names(&self) -> Vec<String> {
                (0..self.$m.np())
                    .map(|i| self.$m.param_name(i).to_string())
                    .collect()
            }
            /// Indices of the measured (velocity) states: the rows of `C`.
            #[getter]
            fn measured(&self) -> Vec<usize> {
                self.$m.measured().to_vec()
            }
            /// Indices of the pose (non-measured) states.
            #[getter]
            fn pose_indices(&self) -> Vec<usize> {
                self.$m.pose_indices()
            }
            /// Index of the first of the four components ``(x, y, z, w)`` of the
            /// state's unit quaternion, or None.
            #[getter]
            fn quaternion(&self) -> Option<usize> {
                self.$m.quaternion()
            }
            /// Indices of the states that are angles (their error wraps at ±π).
            #[getter]
            fn angles(&self) -> Vec<usize> {
                self.$m.angles().to_vec()
            }
            /// Indices of the position states (keep-out spheres act on them).
            #[getter]
            fn positions(&self) -> Vec<usize> {
                self.$m.positions().to_vec()
            }
            /// Indices of the parameters that must be positive (estimated in log
            /// coordinates): all of them for masses and inertias.
            #[getter]
            fn positive(&self) -> Vec<usize> {
                (0..self.$m.np())
                    .filter(|&i| self.$m.is_positive(i))
                    .collect()
            }
            /// Linear physical constraints ``a @ theta >= 0`` beyond positivity, as
            /// ``(name, a)`` pairs (the triangle inequalities of principal inertias).
            #[getter]
            fn constraints(&self) -> Vec<(String, Vec<f64>)> {
                (0..self.$m.n_constraints())
                    .map(|k| {
                        let (n, a) = self.$m.constraint(k);
                        (n.to_string(), a.to_vec())
                    })
                    .collect()
            }
            /// The model's name (``"RigidBody6"``, ``"Planar3"``, a user model's).
            #[getter]
            fn name(&self) -> String {
                self.$m.name().to_string()
            }

            /// Raise ``FimrsError`` unless ``theta`` is a physical parameter vector:
            /// finite, positive where ``positive`` says, the ``constraints`` hold,
            /// and (RigidBody6 with ``inertia="full"``) a physical inertia tensor.
            fn check_physical(&self, theta: &Bound<'_, PyAny>) -> PyResult<()> {
                let th = vector(theta, "theta", self.$m.np())?;
                self.$m.check_physical("theta", &th).py()
            }
            /// Why ``theta`` is not physical (what was expected, then what was
            /// found), or None if it is; the text of ``check_physical``'s error.
            fn physical_violation(&self, theta: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
                let th = vector(theta, "theta", self.$m.np())?;
                Ok(match self.$m.check_physical("theta", &th) {
                    Ok(()) => None,
                    Err(crate::error::FimError::Value { expected, got, .. }) => {
                        Some(format!("{expected} ({got})"))
                    }
                    Err(e) => Some(e.to_string()),
                })
            }

            /// Continuous dynamics `f(x, u, θ)`, shape `(nx,)`.
            fn f<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
                theta: &Bound<'py, PyAny>,
            ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
                let m = &self.$m;
                let x = vector(x, "x", m.nx())?;
                let u = vector(u, "u", m.nu())?;
                let th = vector(theta, "theta", m.np())?;
                m.check_state("x", &x).py()?;
                m.check_input("u", &u).py()?;
                m.check_theta(&th).py()?;
                let mut out = vec![0.0; m.nx()];
                m.f(&x, &u, &th, &mut out);
                if let Some(i) = out.iter().position(|v| !v.is_finite()) {
                    return Err(crate::error::FimError::numerical(
                        "f",
                        format!(
                            "xdot[{i}] ({}) is {}: {}",
                            m.state_name(i),
                            out[i],
                            crate::integrate::non_finite_hint(out[i])
                        ),
                    ))
                    .py();
                }
                Ok(array(py, out, &[m.nx()]))
            }

            /// One RK4 interval of length ``dt`` for simulation.
            ///
            /// Parameters
            /// ----------
            /// x : array_like, shape (nx,)
            ///     State; a quaternion within ``QUATERNION_TOLERANCE`` of unit norm.
            /// u : array_like, shape (nu,)
            /// theta : array_like, shape (ntheta,)
            /// dt : float
            /// substeps : int
            /// renormalize : bool
            ///     Normalize the quaternion before and after the step (simulation). With
            ///     False the step is the plain RK4 map that ``rollout`` differentiates.
            ///
            /// Returns
            /// -------
            /// ndarray, shape (nx,)
            #[pyo3(signature = (x, u, theta, dt, substeps=Substeps(1), renormalize=true))]
            #[pyo3(text_signature = "($self, x, u, theta, dt, substeps=1, renormalize=True)")]
            #[allow(clippy::too_many_arguments)]
            fn step<'py>(
                &self,
                py: Python<'py>,
                x: &Bound<'py, PyAny>,
                u: &Bound<'py, PyAny>,
                theta: &Bound<'py, PyAny>,
                dt: f64,
                substeps: Substeps,
                renormalize: bool,
            ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
                let m = &self.$m;
                let x = vector(x, "x", m.nx())?;
                let u = vector(u, "u", m.nu())?;
                let th = vector(theta, "theta", m.np())?;
                let out = integrate::step(m, &x, &u, &th, dt, substeps.0, renormalize).py()?;
                Ok(array(py, out, &[m.nx()]))
            }

            /// Plain RK4 propagation over a horizon: states `(N+1, nx)`.
            #[pyo3(signature = (x0, U, theta, dt, substeps=Substeps(1)))]
            #[pyo3(text_signature = "($self, x0, U, theta, dt, substeps=1)")]
            #[allow(non_snake_case)]
            fn propagate<'py>(
                &self,
                py: Python<'py>,
                x0: &Bound<'py, PyAny>,
                U: &Bound<'py, PyAny>,
                theta: &Bound<'py, PyAny>,
                dt: f64,
                substeps: Substeps,
            ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
                let m = self.$m.clone();
                let x0 = vector(x0, "x0", m.nx())?;
                let (u, shape) = read(U, "U", &[None, Some(m.nu())])?;
                let th = vector(theta, "theta", m.np())?;
                let nx = m.nx();
                let x = py
                    .detach(|| propagate(&m, &x0, &u, &th, dt, substeps.0))
                    .py()?;
                Ok(array(py, x, &[shape[0] + 1, nx]))
            }

            /// Rollout with the exact derivatives of the discrete RK4 map.
            ///
            /// Parameters
            /// ----------
            /// x0 : array_like, shape (nx,)
            /// U : array_like, shape (N, nu)
            ///     Inputs, held constant over each interval.
            /// theta : array_like, shape (ntheta,)
            /// dt : float
            /// substeps : int
            ///     RK4 substeps per interval.
            ///
            /// Returns
            /// -------
            /// Rollout
            ///     ``x (N+1, nx)``, ``A (N, nx, nx)``, ``B (N, nx, nu)``,
            ///     ``theta_jac (N, nx, ntheta)``, ``phi (N+1, nx, ntheta)`` with
            ///     ``phi[k+1] = A[k] @ phi[k] + theta_jac[k]``, ``phi[0] = 0``: the
            ///     discrete form of the sensitivity equation ``phi' = f_x phi + f_theta``.
            ///     The quaternion is not re-normalized inside the horizon, so these are
            ///     the derivatives of exactly the map that produced ``x``.
            #[pyo3(signature = (x0, U, theta, dt, substeps=Substeps(1)))]
            #[pyo3(text_signature = "($self, x0, U, theta, dt, substeps=1)")]
            #[allow(non_snake_case)]
            fn rollout(
                &self,
                py: Python<'_>,
                x0: &Bound<'_, PyAny>,
                U: &Bound<'_, PyAny>,
                theta: &Bound<'_, PyAny>,
                dt: f64,
                substeps: Substeps,
            ) -> PyResult<PyRollout> {
                let m = self.$m.clone();
                let x0 = vector(x0, "x0", m.nx())?;
                let (u, _) = read(U, "U", &[None, Some(m.nu())])?;
                let th = vector(theta, "theta", m.np())?;
                let r = py.detach(|| m.rollout(&x0, &u, &th, dt, substeps.0)).py()?;
                Ok(PyRollout::new(py, r, m.into(), dt, substeps.0))
            }
        }
    };
}

impl From<RigidBody6> for AnyModel {
    fn from(m: RigidBody6) -> Self {
        AnyModel::RigidBody6(m)
    }
}
impl From<RigidBody6Full> for AnyModel {
    fn from(m: RigidBody6Full) -> Self {
        AnyModel::RigidBody6Full(m)
    }
}
impl From<RigidBodyKind> for AnyModel {
    fn from(m: RigidBodyKind) -> Self {
        match m {
            RigidBodyKind::Principal(m) => m.into(),
            RigidBodyKind::Full(m) => m.into(),
        }
    }
}
impl From<Planar3> for AnyModel {
    fn from(m: Planar3) -> Self {
        AnyModel::Planar3(m)
    }
}
impl From<TapeModel> for AnyModel {
    fn from(m: TapeModel) -> Self {
        AnyModel::Tape(m)
    }
}

/// The inertia models behind `fimrs.RigidBody6`: principal inertias or the full
/// inertial parameters; each delegates to its own monomorphized kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RigidBodyKind {
    Principal(RigidBody6),
    Full(RigidBody6Full),
}

/// Run `$body` with `$m` bound to the model inside a [`RigidBodyKind`].
macro_rules! each_kind {
    ($s:expr, |$m:ident| $body:expr) => {
        match $s {
            RigidBodyKind::Principal($m) => $body,
            RigidBodyKind::Full($m) => $body,
        }
    };
}

impl RigidBodyKind {
    fn force_frame(&self) -> ForceFrame {
        each_kind!(self, |m| m.force_frame)
    }
}

impl Model for RigidBodyKind {
    fn nx(&self) -> usize {
        each_kind!(self, |m| m.nx())
    }
    fn nu(&self) -> usize {
        each_kind!(self, |m| m.nu())
    }
    fn np(&self) -> usize {
        each_kind!(self, |m| m.np())
    }
    fn name(&self) -> &str {
        each_kind!(self, |m| m.name())
    }
    fn state_name(&self, i: usize) -> &str {
        each_kind!(self, |m| m.state_name(i))
    }
    fn input_name(&self, j: usize) -> &str {
        each_kind!(self, |m| m.input_name(j))
    }
    fn param_name(&self, l: usize) -> &str {
        each_kind!(self, |m| m.param_name(l))
    }
    fn measured(&self) -> &[usize] {
        each_kind!(self, |m| m.measured())
    }
    fn quaternion(&self) -> Option<usize> {
        each_kind!(self, |m| m.quaternion())
    }
    fn angles(&self) -> &[usize] {
        each_kind!(self, |m| m.angles())
    }
    fn positions(&self) -> &[usize] {
        each_kind!(self, |m| m.positions())
    }
    fn cyclic(&self) -> &[usize] {
        each_kind!(self, |m| m.cyclic())
    }
    fn is_positive(&self, l: usize) -> bool {
        each_kind!(self, |m| m.is_positive(l))
    }
    fn structure(&self) -> u64 {
        each_kind!(self, |m| m.structure())
    }
    fn f<T: crate::model::Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        each_kind!(self, |m| m.f(x, u, theta, xdot))
    }
    fn vjp<T: crate::model::Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        each_kind!(self, |m| m.vjp(x, u, theta, lambda, gx, gu, gtheta))
    }
    fn rollout(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
    ) -> crate::error::Result<Rollout> {
        each_kind!(self, |m| m.rollout(x0, u, theta, dt, substeps))
    }
    fn info_cost(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &crate::fisher::InfoSpec,
        with_gradient: bool,
    ) -> crate::error::Result<(f64, Option<Vec<f64>>)> {
        each_kind!(self, |m| m.info_cost(
            x0,
            u,
            theta,
            dt,
            substeps,
            spec,
            with_gradient
        ))
    }
    fn info_gauss_newton(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &crate::fisher::InfoSpec,
    ) -> crate::error::Result<crate::gauss_newton::GaussNewton> {
        each_kind!(self, |m| m
            .info_gauss_newton(x0, u, theta, dt, substeps, spec))
    }
}

impl PhysicalParameters for RigidBodyKind {
    fn n_constraints(&self) -> usize {
        each_kind!(self, |m| m.n_constraints())
    }
    fn constraint(&self, k: usize) -> (&str, &[f64]) {
        each_kind!(self, |m| m.constraint(k))
    }
    fn constraint_text(&self) -> (&str, &str) {
        each_kind!(self, |m| m.constraint_text())
    }
    fn check_physical(&self, what: &str, theta: &[f64]) -> crate::error::Result<()> {
        each_kind!(self, |m| m.check_physical(what, theta))
    }
    fn project(&self, theta: &[f64], p_theta: &[f64]) -> Option<[f64; crate::model::MAXP]> {
        each_kind!(self, |m| m.project(theta, p_theta))
    }
}

/// The paper's 6DoF free flyer: state `[r, q(x,y,z,w), v, ω]`, input `[F, τ]`,
/// parameters `[m, Ixx, Iyy, Izz]` (`inertia="principal"`) or
/// `[m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` (`inertia="full"`: the centre
/// of mass relative to the body origin and the inertia tensor about it).
#[pyclass(
    name = "RigidBody6",
    module = "fimrs._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyRigidBody6(pub RigidBodyKind);

#[pymethods]
impl PyRigidBody6 {
    #[new]
    #[pyo3(signature = (force_frame="inertial", inertia="principal"))]
    fn py_new(force_frame: &str, inertia: &str) -> PyResult<Self> {
        let frame = match force_frame {
            "inertial" => ForceFrame::Inertial,
            "body" => ForceFrame::Body,
            other => {
                return Err(FimrsError::new_err(format!(
                    "force_frame: expected 'inertial' or 'body', got {other:?}"
                )))
            }
        };
        let kind = match inertia {
            "principal" => RigidBodyKind::Principal(RigidBody6::new(frame)),
            "full" => RigidBodyKind::Full(RigidBody6Full::new(frame)),
            other => {
                return Err(FimrsError::new_err(format!(
                    "inertia: expected 'principal' or 'full', got {other:?}"
                )))
            }
        };
        Ok(Self(kind))
    }
    /// `"inertial"` (`v̇ = F/m`) or `"body"` (`v̇ = R(q)F/m`).
    #[getter]
    fn force_frame(&self) -> &'static str {
        match self.0.force_frame() {
            ForceFrame::Inertial => "inertial",
            ForceFrame::Body => "body",
        }
    }
    /// `"principal"` (`θ = [m, Ixx, Iyy, Izz]`) or `"full"` (`θ = [m, cx, cy, cz,
    /// Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`).
    #[getter]
    fn inertia(&self) -> &'static str {
        match self.0 {
            RigidBodyKind::Principal(_) => "principal",
            RigidBodyKind::Full(_) => "full",
        }
    }
    fn __repr__(&self) -> String {
        match self.0 {
            RigidBodyKind::Principal(_) => {
                format!("RigidBody6(force_frame={:?})", self.force_frame())
            }
            RigidBodyKind::Full(_) => format!(
                "RigidBody6(force_frame={:?}, inertia={:?})",
                self.force_frame(),
                self.inertia()
            ),
        }
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyRigidBody6>()
            .map(|o| o.get().0 == self.0)
            .unwrap_or(false)
    }
    fn __hash__(&self) -> u64 {
        let full = matches!(self.0, RigidBodyKind::Full(_)) as u64;
        1 + (self.0.force_frame() == ForceFrame::Body) as u64 + 4 * full
    }
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let args = PyTuple::new(py, [slf.get().force_frame(), slf.get().inertia()])?;
        PyTuple::new(py, [slf.get_type().into_any(), args.into_any()])
    }
}
model_methods!(PyRigidBody6, 0);

/// The paper's 3DoF planar free flyer: state `[px, py, ψ, vx, vy, ωz]`, input
/// `[Fx, Fy, τz]`, parameters `[m, Izz]`.
#[pyclass(name = "Planar3", module = "fimrs._core", frozen, skip_from_py_object)]
#[derive(Clone)]
pub struct PyPlanar3(pub Planar3);

#[pymethods]
impl PyPlanar3 {
    #[new]
    fn py_new() -> Self {
        Self(Planar3)
    }
    fn __repr__(&self) -> &'static str {
        "Planar3()"
    }
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyPlanar3>().is_ok()
    }
    fn __hash__(&self) -> u64 {
        3
    }
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        PyTuple::new(
            py,
            [slf.get_type().into_any(), PyTuple::empty(py).into_any()],
        )
    }
}
model_methods!(PyPlanar3, 0);

/// A model whose dynamics ``xdot = f(x, u, theta)`` are a :class:`Tape` (read
/// from a casadi expression), run by the same Rust kernels as the built-in
/// models: ``f``, ``step``, ``propagate``, ``rollout`` (exact derivatives),
/// ``fisher_information``, ``info_cost`` (exact adjoint gradient: the tape's
/// reverse sweep), ``info_gauss_newton``, the :class:`UKF` and the NMPC.
///
/// :class:`fimrs.CasadiModel` builds one from casadi symbols; this class takes
/// a tape that is already built.
///
/// Parameters
/// ----------
/// tape : Tape
///     Sizes ``(nx, nu, ntheta)`` and ``nx`` outputs.
/// measured : sequence of int
///     Indices of the measured states (the velocities: one linear velocity per
///     position axis first, then the angular ones).
/// quaternion : int or None
///     First of four consecutive states ``(x, y, z, w)`` of a unit quaternion.
/// angles : sequence of int
///     States whose error wraps at ±π.
/// positions : sequence of int
///     The position states (keep-out spheres act on them), in axis order.
/// positive : sequence of int or None
///     The parameters that must be positive (estimated in log coordinates);
///     None: all of them.
/// constraints : sequence of (str, sequence of float)
///     Linear physical constraints ``a @ theta >= 0`` beyond positivity.
/// name : str
/// state_names, input_names, param_names : sequence of str or None
///     Default ``x0, x1, ...``, ``u0, ...``, ``theta0, ...``.
///
/// Notes
/// -----
/// Limits: ``nx <= 32``, ``nu <= 32``, ``ntheta <= 16``, and ``nx`` less the
/// states ``f`` does not depend on, plus ``nu + ntheta``, at most 64 (32 without
/// ``ntheta`` for the Gauss-Newton curvature).
#[pyclass(name = "TapeModel", module = "fimrs._core", frozen, subclass)]
pub struct PyTapeModel {
    pub model: TapeModel,
    tape: Py<PyTape>,
}

fn default_names(given: Option<Vec<String>>, prefix: &str, n: usize) -> Vec<String> {
    given.unwrap_or_else(|| (0..n).map(|i| format!("{prefix}{i}")).collect())
}

#[pymethods]
impl PyTapeModel {
    #[new]
    #[pyo3(signature = (
        tape, measured, quaternion=None, angles=Vec::new(), positions=Vec::new(), positive=None,
        constraints=Vec::new(), name="TapeModel".to_string(), state_names=None, input_names=None,
        param_names=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        tape: Bound<'_, PyTape>,
        measured: Vec<usize>,
        quaternion: Option<usize>,
        angles: Vec<usize>,
        positions: Vec<usize>,
        positive: Option<Vec<usize>>,
        constraints: Vec<(String, Vec<f64>)>,
        name: String,
        state_names: Option<Vec<String>>,
        input_names: Option<Vec<String>>,
        param_names: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let t = tape.get().tape.clone();
        let [nx, nu, np] = t.sizes();
        let desc = Description {
            name,
            state_names: default_names(state_names, "x", nx),
            input_names: default_names(input_names, "u", nu),
            param_names: default_names(param_names, "theta", np),
            measured,
            quaternion,
            angles,
            positions,
            positive: positive.unwrap_or_else(|| (0..np).collect()),
            constraints,
        };
        Ok(Self {
            model: TapeModel::new(t, desc).py()?,
            tape: tape.unbind(),
        })
    }

    /// The tape of ``f``.
    #[getter]
    fn tape(&self, py: Python<'_>) -> Py<PyTape> {
        self.tape.clone_ref(py)
    }

    /// States ``f`` does not depend on (their columns of ``A`` are unit vectors).
    #[getter]
    fn cyclic(&self) -> Vec<usize> {
        self.model.cyclic().to_vec()
    }

    fn __repr__(&self) -> String {
        let m = &self.model;
        format!(
            "TapeModel(name={:?}, nx={}, nu={}, ntheta={})",
            m.name(),
            m.nx(),
            m.nu(),
            m.np()
        )
    }

    /// Pickles as a plain ``TapeModel`` with the same tape and description.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let d = self.model.description();
        let args = (
            self.tape.clone_ref(py),
            d.measured.clone(),
            d.quaternion,
            d.angles.clone(),
            d.positions.clone(),
            d.positive.clone(),
            d.constraints.clone(),
            d.name.clone(),
            d.state_names.clone(),
            d.input_names.clone(),
            d.param_names.clone(),
        )
            .into_pyobject(py)?;
        let cls = py.get_type::<PyTapeModel>();
        PyTuple::new(py, [cls.into_any(), args.into_any()])
    }
}
model_methods!(PyTapeModel, model);
