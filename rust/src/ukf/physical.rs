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
use crate::model::{Model, Planar3, RigidBody6, MAXN};

/// A model whose parameters the UKF estimates as physically consistent values.
pub trait PhysicalParameters: Model {
    /// Linear constraints `aᵀθ ≥ 0` beyond positivity, each of length `nθ`.
    const CONSTRAINTS: &'static [&'static [f64]];
    /// Names of the constraints (error messages).
    const CONSTRAINT_NAMES: &'static [&'static str];

    /// Check that `θ` is physical: finite, strictly positive, constraints hold.
    fn check_physical(what: &str, theta: &[f64]) -> Result<()> {
        check_len(what, theta, Self::NP)?;
        check_finite(what, theta)?;
        for (i, &t) in theta.iter().enumerate() {
            if t <= 0.0 {
                return Err(FimError::value(
                    format!("{what}[{i}] ({})", Self::PARAM_NAMES[i]),
                    "a strictly positive value",
                    t,
                ));
            }
        }
        for (a, name) in Self::CONSTRAINTS.iter().zip(Self::CONSTRAINT_NAMES) {
            let v = dot(a, theta);
            if v < 0.0 {
                return Err(FimError::value(
                    what,
                    format!("principal inertias with {name} (triangle inequality)"),
                    format!("{name} violated by {}", -v),
                ));
            }
        }
        Ok(())
    }

    /// Project `θ̂` onto the violated constraint, if any, in the metric of
    /// `P_θ` (row-major); returns `None` when `θ̂` is physical.
    fn project(theta: &[f64], p_theta: &[f64]) -> Option<[f64; MAXN]> {
        let n = Self::NP;
        let a = Self::CONSTRAINTS.iter().find(|a| dot(a, theta) < 0.0)?;
        let mut pa = [0.0; MAXN];
        for i in 0..n {
            pa[i] = (0..n).map(|k| p_theta[i * n + k] * a[k]).sum();
        }
        let apa = dot(a, &pa[..n]);
        // Aim a hair inside, so that rounding cannot leave aᵀθ* < 0.
        let target = 1e-12 * theta.iter().map(|t| t.abs()).sum::<f64>();
        let step = (target - dot(a, theta)) / apa;
        let mut out = [0.0; MAXN];
        for i in 0..n {
            out[i] = theta[i] + pa[i] * step;
        }
        let ok = apa > 0.0
            && out[..n].iter().all(|&t| t > 0.0 && t.is_finite())
            && Self::CONSTRAINTS.iter().all(|c| dot(c, &out[..n]) >= 0.0);
        if !ok {
            // Degenerate metric: move only the coordinate the constraint bounds
            // from above (coefficient −1) onto the boundary; it stays positive.
            out[..n].copy_from_slice(theta);
            let k = a.iter().position(|&c| c < 0.0)?;
            let bound: f64 = (0..n).filter(|&j| j != k).map(|j| a[j] * theta[j]).sum();
            out[k] = bound * (1.0 - 1e-12);
        }
        Some(out)
    }
}

/// `η = log θ` (the filter's coordinates).
pub fn to_eta(theta: &[f64], eta: &mut [f64]) {
    for (e, t) in eta.iter_mut().zip(theta) {
        *e = t.ln();
    }
}

/// `θ = exp η`.
pub fn to_theta(eta: &[f64], theta: &mut [f64]) {
    for (t, e) in theta.iter_mut().zip(eta) {
        *t = e.exp();
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl PhysicalParameters for RigidBody6 {
    const CONSTRAINTS: &'static [&'static [f64]] = &[
        &[0.0, 1.0, 1.0, -1.0],
        &[0.0, 1.0, -1.0, 1.0],
        &[0.0, -1.0, 1.0, 1.0],
    ];
    const CONSTRAINT_NAMES: &'static [&'static str] =
        &["Ixx + Iyy >= Izz", "Ixx + Izz >= Iyy", "Iyy + Izz >= Ixx"];
}

impl PhysicalParameters for Planar3 {
    const CONSTRAINTS: &'static [&'static [f64]] = &[];
    const CONSTRAINT_NAMES: &'static [&'static str] = &[];
}
