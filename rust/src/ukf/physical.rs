//! Physically consistent parameters: log coordinates plus a projected mean.
//!
//! The filter runs on `η = log θ` and hands out `θ = exp η`. Every `η ∈ ℝ^{nθ}`
//! is a positive mass and positive inertias, so the mean, every sigma point
//! and every sample of the filter's Gaussian has `m > 0`, `I > 0`; the
//! parameter random walk is multiplicative and a prior `P_θ` maps to the
//! relative covariance `diag(θ)⁻¹ P_θ diag(θ)⁻¹`.
//!
//! Principal inertias must also satisfy the triangle inequalities
//! `Ixx + Iyy ≥ Izz` (and cyclic), linear constraints `aᵀθ ≥ 0`. After an
//! update whose mean violates one, the mean is projected onto it in the
//! metric of the filter's own covariance (estimate projection, Simon & Chia,
//! *Kalman filtering with state equality constraints*, IEEE TAES 2002):
//!
//! ```text
//! θ* = argmin (θ − θ̂)ᵀ P_θ⁻¹ (θ − θ̂)  s.t.  aᵀθ = 0   ⇒   θ* = θ̂ − P_θ a (aᵀθ̂) / (aᵀ P_θ a)
//! ```
//!
//! At most one triangle inequality can fail at a time (two would force an
//! inertia ≤ 0), and on the boundary of one the others hold strictly, so one
//! closed-form step suffices. The covariance is left as it is (conservative).
//!
//! Why not a parametrization that satisfies the triangle inequalities by
//! construction (the log of the principal second moments `Σx = (Iyy + Izz −
//! Ixx)/2`, ..., i.e. the log-Cholesky pseudo-inertia of Rucker & Wensing,
//! RA-L 2022)? It mixes every inertia into every coordinate. In the paper's
//! setup without torque about z (rates near 1 rad/s, velocity process noise
//! `1e-4 R`) it made the filter shrink σ(Izz) to 5 % of its prior, against 23 %
//! in log θ, where the unexcited parameter stays on a coordinate axis. Both
//! are spurious information from the bilinear gyroscopic coupling; the
//! default velocity process noise (see `DEFAULT_Q_VELOCITY`) and the tests on
//! unexcited axes deal with the rest.

use crate::error::{check_finite, check_len, FimError, Result};
use crate::model::{Model, Planar3, RigidBody6, RigidBody6Full, MAXP};

/// A model whose parameters the UKF estimates as physically consistent values.
///
/// Parameters the model calls positive ([`Model::is_positive`]) are estimated
/// in log coordinates; the others (an offset, a coefficient of either sign) in
/// plain coordinates. `constraints` are linear, `aᵀθ ≥ 0`, beyond positivity.
pub trait PhysicalParameters: Model {
    /// Number of linear constraints `aᵀθ ≥ 0` beyond positivity.
    fn n_constraints(&self) -> usize;
    /// Constraint `k`: its name (error messages) and `a`, of length `nθ`.
    fn constraint(&self, k: usize) -> (&str, &[f64]);
    /// What the constrained parameters are and what kind of constraint they
    /// obey, for error messages.
    fn constraint_text(&self) -> (&str, &str) {
        ("physical parameters", "constraint")
    }

    /// Check that `θ` is physical: finite, positive where required, constraints hold.
    fn check_physical(&self, what: &str, theta: &[f64]) -> Result<()> {
        check_len(what, theta, self.np())?;
        check_finite(what, theta)?;
        for (i, &t) in theta.iter().enumerate() {
            if t <= 0.0 && self.is_positive(i) {
                return Err(FimError::value(
                    format!("{what}[{i}] ({})", self.param_name(i)),
                    "a strictly positive value",
                    t,
                ));
            }
        }
        for k in 0..self.n_constraints() {
            let (name, a) = self.constraint(k);
            let v = dot(a, theta);
            if v < 0.0 {
                let text = self.constraint_text();
                return Err(FimError::value(
                    what,
                    format!("{} with {name} ({})", text.0, text.1),
                    format!("{name} violated by {}", -v),
                ));
            }
        }
        Ok(())
    }

    /// Project `θ̂` onto the violated constraints, if any, in the metric of
    /// `P_θ` (row-major); returns `None` when `θ̂` is physical.
    ///
    /// One closed-form step per violated constraint, repeated (cyclic
    /// projections) until all hold: for the triangle inequalities of principal
    /// inertias one step suffices, since at most one can fail at a time and on
    /// the boundary of one the others hold strictly.
    fn project(&self, theta: &[f64], p_theta: &[f64]) -> Option<[f64; MAXP]> {
        let n = self.np();
        let violated =
            |t: &[f64]| (0..self.n_constraints()).find(|&k| dot(self.constraint(k).1, t) < 0.0);
        let mut out = [0.0; MAXP];
        out[..n].copy_from_slice(theta);
        let mut k = violated(theta)?;
        for _ in 0..4 * self.n_constraints().max(1) {
            out = self.project_one(&out[..n], p_theta, self.constraint(k).1);
            match violated(&out[..n]) {
                Some(next) => k = next,
                None => return Some(out),
            }
        }
        Some(out)
    }

    /// One projection of `θ` onto `aᵀθ = 0` (a hair inside).
    fn project_one(&self, theta: &[f64], p_theta: &[f64], a: &[f64]) -> [f64; MAXP] {
        let n = self.np();
        let mut pa = [0.0; MAXP];
        for i in 0..n {
            pa[i] = (0..n).map(|k| p_theta[i * n + k] * a[k]).sum();
        }
        let apa = dot(a, &pa[..n]);
        // Aim a hair inside, so that rounding cannot leave aᵀθ* < 0.
        let target = 1e-12 * theta.iter().map(|t| t.abs()).sum::<f64>();
        let step = (target - dot(a, theta)) / apa;
        let mut out = [0.0; MAXP];
        for i in 0..n {
            out[i] = theta[i] + pa[i] * step;
        }
        let ok = apa > 0.0
            && (0..n).all(|i| out[i].is_finite() && (out[i] > 0.0 || !self.is_positive(i)))
            && dot(a, &out[..n]) >= 0.0;
        if !ok {
            // Degenerate metric: move only the coordinate the constraint bounds
            // from above (coefficient −1) onto the boundary; it stays positive.
            out[..n].copy_from_slice(theta);
            if let Some(k) = a.iter().position(|&c| c < 0.0) {
                let bound: f64 = (0..n).filter(|&j| j != k).map(|j| a[j] * theta[j]).sum();
                out[k] = bound / -a[k] * (1.0 - 1e-12);
            }
        }
        out
    }
}

/// The filter's coordinates: `η_i = log θ_i` for a positive parameter, `θ_i`
/// otherwise.
pub fn to_eta<M: Model>(model: &M, theta: &[f64], eta: &mut [f64]) {
    for (i, (e, t)) in eta.iter_mut().zip(theta).enumerate() {
        *e = if model.is_positive(i) { t.ln() } else { *t };
    }
}

/// The inverse of [`to_eta`]: `θ_i = exp η_i` or `η_i`.
pub fn to_theta<M: Model>(model: &M, eta: &[f64], theta: &mut [f64]) {
    for (i, (t, e)) in theta.iter_mut().zip(eta).enumerate() {
        *t = if model.is_positive(i) { e.exp() } else { *e };
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

const TRIANGLE: [(&str, [f64; 4]); 3] = [
    ("Ixx + Iyy >= Izz", [0.0, 1.0, 1.0, -1.0]),
    ("Ixx + Izz >= Iyy", [0.0, 1.0, -1.0, 1.0]),
    ("Iyy + Izz >= Ixx", [0.0, -1.0, 1.0, 1.0]),
];

impl PhysicalParameters for RigidBody6 {
    fn n_constraints(&self) -> usize {
        TRIANGLE.len()
    }
    fn constraint(&self, k: usize) -> (&str, &[f64]) {
        (TRIANGLE[k].0, &TRIANGLE[k].1)
    }
    fn constraint_text(&self) -> (&str, &str) {
        ("principal inertias", "triangle inequality")
    }
}

impl PhysicalParameters for Planar3 {
    fn n_constraints(&self) -> usize {
        0
    }
    fn constraint(&self, _k: usize) -> (&str, &[f64]) {
        unreachable!("Planar3 has no constraints")
    }
}

/// What a physical full inertia is, for error messages.
pub const PSEUDO_INERTIA_TEXT: &str = "a physical rigid body: the inertia about the centre of \
     mass positive definite with eigenvalues satisfying the triangle inequalities \
     (a positive semi-definite second moment ½ tr(I_C) 1 − I_C)";

/// Relative slack of the triangle inequality of the eigenvalues of `I_C` (their
/// computed sum carries rounding; a flat body sits on the boundary).
const TRIANGLE_SLACK: f64 = 1e-12;

/// Why `θ = [m, c, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` of [`RigidBody6Full`] is not
/// a physical rigid body, or `None` if it is: the one place that decides.
///
/// A rigid body has `m > 0` and a second moment about its centre of mass
/// `Σ_C = ½ tr(I_C) 1 − I_C ⪰ 0`, i.e. eigenvalues `λ₁ ≤ λ₂ ≤ λ₃` of `I_C` with
/// `λ₁ > 0` and `λ₁ + λ₂ ≥ λ₃` (the principal triangle inequalities, equality
/// for a flat body). With `m > 0`, `Σ_C ≻ 0` is equivalent to a positive
/// definite pseudo-inertia `[[Σ_C + m c cᵀ, m c], [m cᵀ, m]]` (its Schur
/// complement); the boundary is accepted, as for the principal model. The
/// centre of mass `c` may be anything.
pub fn pseudo_inertia_violation(theta: &[f64]) -> Option<String> {
    let [xx, yy, zz, xy, xz, yz] = [theta[4], theta[5], theta[6], theta[7], theta[8], theta[9]];
    let i_c = nalgebra::Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let mut l: Vec<f64> = i_c.symmetric_eigenvalues().iter().copied().collect();
    l.sort_by(f64::total_cmp);
    let shown = format!(
        "eigenvalues of I_C {:.6e}, {:.6e}, {:.6e}",
        l[0], l[1], l[2]
    );
    if l[0] <= 0.0 {
        return Some(format!("{shown} (not positive definite)"));
    }
    if l[0] + l[1] < l[2] - TRIANGLE_SLACK * (l[0] + l[1] + l[2]) {
        return Some(format!(
            "{shown} (triangle inequality violated: {:.6e} + {:.6e} < {:.6e})",
            l[0], l[1], l[2]
        ));
    }
    None
}

impl PhysicalParameters for RigidBody6Full {
    fn n_constraints(&self) -> usize {
        0
    }
    fn constraint(&self, _k: usize) -> (&str, &[f64]) {
        unreachable!("RigidBody6Full has no linear constraints")
    }
    fn constraint_text(&self) -> (&str, &str) {
        ("a rigid body", "pseudo-inertia")
    }

    /// Finite, `m > 0`, and a physical inertia about the centre of mass (see
    /// [`pseudo_inertia_violation`]).
    fn check_physical(&self, what: &str, theta: &[f64]) -> Result<()> {
        check_len(what, theta, self.np())?;
        check_finite(what, theta)?;
        if theta[0] <= 0.0 {
            return Err(FimError::value(
                format!("{what}[0] (m)"),
                "a strictly positive value",
                theta[0],
            ));
        }
        match pseudo_inertia_violation(theta) {
            None => Ok(()),
            Some(got) => Err(FimError::value(what, PSEUDO_INERTIA_TEXT, got)),
        }
    }
}
