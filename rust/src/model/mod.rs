//! Dynamics models behind one trait.
//!
//! Each model writes its continuous dynamics `f(x, u, θ)` once, generic over the
//! scalar type, so that the same code runs on `f64` and on `num-dual` numbers
//! (forward-mode derivatives). Each model also provides the vector-Jacobian
//! product of `f` (reverse mode), hand-derived and tested against the dual
//! Jacobian, which the adjoint of the information gradient needs.

pub mod planar3;
pub mod quaternion;
pub mod rigid_body6;
pub mod rigid_body_full;
pub mod scalar;
pub mod tape;
pub mod tape_model;
pub mod vec3;

use crate::error::{check_finite, check_len, FimError, Result};

pub use planar3::Planar3;
pub use rigid_body6::{ForceFrame, RigidBody6};
pub use rigid_body_full::RigidBody6Full;
pub use tape_model::TapeModel;

/// Implements the const-generic kernels of [`Model`] for a model whose dual
/// dimensions are `nx − |CYCLIC| + nu + nθ = $d` and `nθ = $p`.
macro_rules! dual_kernels {
    ($d:literal, $p:literal) => {
        fn rollout(
            &self,
            x0: &[f64],
            u: &[f64],
            theta: &[f64],
            dt: f64,
            substeps: usize,
        ) -> $crate::error::Result<$crate::sensitivity::Rollout> {
            $crate::sensitivity::rollout::<Self, $d>(self, x0, u, theta, dt, substeps)
        }

        fn info_cost(
            &self,
            x0: &[f64],
            u: &[f64],
            theta: &[f64],
            dt: f64,
            substeps: usize,
            spec: &$crate::fisher::InfoSpec,
            with_gradient: bool,
        ) -> $crate::error::Result<(f64, Option<Vec<f64>>)> {
            $crate::fisher::info_cost::<Self, $p>(
                self,
                x0,
                u,
                theta,
                dt,
                substeps,
                spec,
                with_gradient,
            )
        }

        fn info_gauss_newton(
            &self,
            x0: &[f64],
            u: &[f64],
            theta: &[f64],
            dt: f64,
            substeps: usize,
            spec: &$crate::fisher::InfoSpec,
        ) -> $crate::error::Result<$crate::gauss_newton::GaussNewton> {
            $crate::gauss_newton::info_gauss_newton::<Self, $p, { $d - $p }>(
                self, x0, u, theta, dt, substeps, spec,
            )
        }
    };
}
pub(crate) use dual_kernels;

/// Implements the description methods of [`Model`] from constants (the
/// built-in models).
macro_rules! static_description {
    (
        name: $name:literal,
        states: [$($s:literal),* $(,)?],
        inputs: [$($i:literal),* $(,)?],
        params: [$($p:literal),* $(,)?],
        measured: [$($m:literal),* $(,)?],
        quaternion: $q:expr,
        angles: [$($a:literal),* $(,)?],
        positions: [$($r:literal),* $(,)?],
        cyclic: [$($c:literal),* $(,)?] $(,)?
    ) => {
        #[inline(always)]
        fn nx(&self) -> usize {
            [$($s),*].len()
        }
        #[inline(always)]
        fn nu(&self) -> usize {
            [$($i),*].len()
        }
        #[inline(always)]
        fn np(&self) -> usize {
            [$($p),*].len()
        }
        fn name(&self) -> &str {
            $name
        }
        fn state_name(&self, i: usize) -> &str {
            [$($s),*][i]
        }
        fn input_name(&self, j: usize) -> &str {
            [$($i),*][j]
        }
        fn param_name(&self, l: usize) -> &str {
            [$($p),*][l]
        }
        #[inline(always)]
        fn measured(&self) -> &[usize] {
            &[$($m),*]
        }
        #[inline(always)]
        fn quaternion(&self) -> Option<usize> {
            $q
        }
        #[inline(always)]
        fn angles(&self) -> &[usize] {
            &[$($a),*]
        }
        #[inline(always)]
        fn positions(&self) -> &[usize] {
            &[$($r),*]
        }
        #[inline(always)]
        fn cyclic(&self) -> &[usize] {
            &[$($c),*]
        }
    };
}
pub(crate) use static_description;

/// Largest state or input dimension of any model (stack buffers).
pub const MAXN: usize = 32;
/// Largest parameter dimension of any model.
pub const MAXP: usize = 16;
/// Most values derived from `θ` alone that a model prepares per interval
/// ([`Model::PREPARED`]).
pub const MAX_PREPARED: usize = 16;
/// Largest number of seeded derivative directions of one interval,
/// `nx − |cyclic| + nu + nθ`.
pub const MAXD: usize = 64;

pub use scalar::Scalar;

/// Accepted deviation of a state quaternion from unit norm, `| |q| - 1 |`.
///
/// Within it, simulation (`step`) re-normalizes; beyond it, the state is
/// rejected. The differentiated maps (`f`, `rollout`) use the state as given.
pub const QUATERNION_TOLERANCE: f64 = 1e-3;

/// A dynamics model with uncertain parameters `θ`.
///
/// The dimensions and the description are run-time values (a model read from a
/// casadi expression has them); the built-in models return constants, which
/// the compiler folds into their monomorphized kernels.
pub trait Model: Clone + Send + Sync + 'static {
    /// State dimension (at most [`MAXN`]).
    fn nx(&self) -> usize;
    /// Input dimension (at most [`MAXN`]).
    fn nu(&self) -> usize;
    /// Parameter dimension (at most [`MAXP`]).
    fn np(&self) -> usize;
    /// Model name as exposed to Python.
    fn name(&self) -> &str;
    /// Name of state `i`.
    fn state_name(&self, i: usize) -> &str;
    /// Name of input `j`.
    fn input_name(&self, j: usize) -> &str;
    /// Name of parameter `l`.
    fn param_name(&self, l: usize) -> &str;
    /// Indices of the states that are measured (the velocities).
    fn measured(&self) -> &[usize];
    /// Index of the first of four quaternion components `(x, y, z, w)`, if any.
    fn quaternion(&self) -> Option<usize>;
    /// States that are angles, whose error wraps at ±π (e.g. a planar heading).
    fn angles(&self) -> &[usize];
    /// The position states (the ones keep-out spheres act on), in axis order.
    fn positions(&self) -> &[usize];
    /// States that `f` does not depend on (positions of a free flyer): their
    /// columns of `A_k` are unit vectors, so the rollout does not seed them.
    fn cyclic(&self) -> &[usize];
    /// Whether parameter `l` must be strictly positive (a mass, a length, an
    /// inertia: estimated in log coordinates). All of them by default.
    fn is_positive(&self, _l: usize) -> bool {
        true
    }
    /// Whether the derivative sparsity must be taken as dense. Generic-point
    /// probing finds the structural pattern of an analytic `f` exactly; a model
    /// whose `f` selects between branches (`min`, `max`, comparisons) may have
    /// derivatives that vanish at the probe and not elsewhere, so it says so.
    fn dense_pattern(&self) -> bool {
        false
    }
    /// Most dual lanes the rollout evaluates at once: a Jacobian with more
    /// (compressed) columns is computed in several passes over the same step
    /// on narrower duals. Pays for a hand-written model with many columns, whose
    /// narrow duals stay in registers (the 10-parameter free flyer: two passes
    /// of 13 lanes take half the time of one of 26); not for a tape, whose cost
    /// is per instruction. Unlimited by default. (A constant, so that a model
    /// without a limit compiles the one-sweep rollout alone.)
    const MAX_LANES: usize = usize::MAX;

    /// Continuous dynamics `ẋ = f(x, u, θ)`.
    fn f<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]);

    /// Vector-Jacobian product of `f`: accumulates `λᵀ ∂f/∂x`, `λᵀ ∂f/∂u`,
    /// `λᵀ ∂f/∂θ` into `gx`, `gu`, `gtheta`.
    #[allow(clippy::too_many_arguments)]
    fn vjp<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    );

    /// How many values derived from `θ` alone (an inverse inertia, `1/m`) the
    /// model computes once per RK4 interval with [`Self::prepare`], instead of
    /// at every stage inside `f` and `vjp` (at most [`MAX_PREPARED`]); none by
    /// default. The integrator then hands [`Self::f_prepared`],
    /// [`Self::vjp_prepared`], [`Self::f_record`] and [`Self::vjp_record`] a
    /// `theta` of `np + PREPARED` values: `θ` followed by the prepared ones.
    const PREPARED: usize = 0;

    /// The [`Self::PREPARED`] values derived from `theta` (of `np` values),
    /// written into `prepared`.
    #[inline(always)]
    fn prepare<T: Scalar>(&self, _theta: &[T], _prepared: &mut [T]) {}

    /// `f` at a `theta` followed by its [`Self::prepare`]d values.
    #[inline(always)]
    fn f_prepared<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        self.f(x, u, theta, xdot);
    }

    /// [`Self::f_prepared`] with `theta` (followed by its prepared values) plain
    /// numbers while `x` and `u` carry derivatives: the rollout's sweeps that
    /// seed no parameter direction. A model overrides it to multiply by the
    /// parameters as [`scalar::Fixed`] factors (one product per derivative
    /// part instead of two); the default lifts them to `T`.
    #[inline(always)]
    fn f_fixed<T: Scalar>(&self, x: &[T], u: &[T], theta: &[f64], xdot: &mut [T]) {
        let mut lifted = [T::zero(); MAXP + MAX_PREPARED];
        for (l, &t) in lifted.iter_mut().zip(theta) {
            *l = T::from(t);
        }
        self.f_prepared(x, u, &lifted[..theta.len()], xdot);
    }

    /// `vjp` at a `theta` followed by its [`Self::prepare`]d values; `gtheta`
    /// has the `np` entries of `θ` (the prepared values are not parameters).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn vjp_prepared<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        self.vjp(x, u, theta, lambda, gx, gu, gtheta);
    }

    /// How many values [`Self::f_record`] keeps of one evaluation of `f` for a
    /// vector-Jacobian product at the same point ([`Self::vjp_record`]); zero
    /// (the default) when the model keeps none and its `vjp` recomputes what it
    /// needs. A tape keeps the value of every instruction, so that the reverse
    /// sweeps of the information gradient do not interpret the tape forward
    /// again at every stage.
    fn record_len(&self) -> usize {
        0
    }

    /// [`Self::f_prepared`], keeping its intermediate values in `record`
    /// ([`Self::record_len`] values).
    #[inline(always)]
    fn f_record<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        xdot: &mut [T],
        _record: &mut [T],
    ) {
        self.f_prepared(x, u, theta, xdot);
    }

    /// [`Self::vjp_prepared`] at the point whose [`Self::f_record`] kept `_record` (on
    /// the same scalars, or on any whose values and derivatives the caller
    /// carried over); `_adj` is scratch of [`Self::record_len`] values, all zero
    /// on entry and left so.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn vjp_record<T: Scalar>(
        &self,
        _record: &[T],
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        grads: [&mut [T]; 3],
        _adj: &mut [T],
    ) {
        let [gx, gu, gtheta] = grads;
        self.vjp_prepared(x, u, theta, lambda, gx, gu, gtheta);
    }

    /// Rollout with exact discrete derivatives (see [`crate::sensitivity`]).
    fn rollout(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
    ) -> Result<crate::sensitivity::Rollout>;

    /// Information cost and optionally its input gradient (see [`crate::fisher`]).
    #[allow(clippy::too_many_arguments)]
    fn info_cost(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &crate::fisher::InfoSpec,
        with_gradient: bool,
    ) -> Result<(f64, Option<Vec<f64>>)>;

    /// Gauss-Newton residuals of the A-criterion information cost and their
    /// input Jacobian (see [`crate::gauss_newton`]).
    fn info_gauss_newton(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &crate::fisher::InfoSpec,
    ) -> Result<crate::gauss_newton::GaussNewton>;

    /// Distinguishes instances whose Jacobian sparsity differs (e.g. the force
    /// frame of [`RigidBody6`]); the rollout caches its colouring by it.
    fn structure(&self) -> u64 {
        0
    }

    /// Indices of the non-measured (pose) states, in order.
    fn pose_indices(&self) -> Vec<usize> {
        (0..self.nx())
            .filter(|i| !self.measured().contains(i))
            .collect()
    }

    /// Validate parameters: finite, and strictly positive where the model says so.
    fn check_theta(&self, theta: &[f64]) -> Result<()> {
        check_len("theta", theta, self.np())?;
        check_finite("theta", theta)?;
        for (i, &t) in theta.iter().enumerate() {
            if t <= 0.0 && self.is_positive(i) {
                return Err(FimError::value(
                    format!("theta[{i}] ({})", self.param_name(i)),
                    "a strictly positive value",
                    t,
                ));
            }
        }
        Ok(())
    }

    /// Validate an input vector.
    fn check_input(&self, what: &str, u: &[f64]) -> Result<()> {
        check_len(what, u, self.nu())?;
        check_finite(what, u)
    }

    /// Validate a state: length, finite, quaternion within tolerance of unit norm.
    fn check_state(&self, what: &str, x: &[f64]) -> Result<()> {
        check_len(what, x, self.nx())?;
        check_finite(what, x)?;
        if let Some(iq) = self.quaternion() {
            let n = quaternion::norm(&x[iq..iq + 4]);
            if (n - 1.0).abs() > QUATERNION_TOLERANCE {
                return Err(FimError::value(
                    format!("{what}: quaternion x[{iq}..{}]", iq + 4),
                    format!("unit norm (within {QUATERNION_TOLERANCE:e})"),
                    format!("norm {n}"),
                ));
            }
        }
        Ok(())
    }

    /// Re-normalize the quaternion of a state in place (no-op without one).
    fn normalize(&self, x: &mut [f64]) {
        if let Some(iq) = self.quaternion() {
            let n = quaternion::norm(&x[iq..iq + 4]);
            x[iq..iq + 4].iter_mut().for_each(|a| *a /= n);
        }
    }
}
