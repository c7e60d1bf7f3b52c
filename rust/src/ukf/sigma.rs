//! Van der Merwe's scaled sigma points: weights and their validation.
//!
//! With `λ = α² (n + κ) − n` the `2n + 1` points are `z̄` and
//! `z̄ ± √(n + λ) Lᵢ` (`Lᵢ` the columns of the lower Cholesky factor of `P`),
//! weighted by
//!
//! ```text
//! W₀ᵐ = λ / (n + λ),   W₀ᶜ = W₀ᵐ + 1 − α² + β,   Wᵢᵐ = Wᵢᶜ = 1 / (2 (n + λ))
//! ```
//!
//! (Van der Merwe, *Sigma-Point Kalman Filters for Probabilistic Inference in
//! Dynamic State-Space Models*, 2004, eq. 3.11). As α → 0 the centre weight
//! behaves like `1 − 1/α²`: for n = 10 and α = 10⁻³ it is about −10⁶, and the
//! mean and covariance become differences of huge, nearly equal sums. The
//! default here, α = 1 with κ = 0, gives `λ = 0`: no negative weight at all.
//!
//! The filter evaluates the transform in an algebraically identical centred
//! form. With `dᵢ = χᵢ − χ₀` (`i ≥ 1`) and `e = Wᵢ Σ dᵢ`, using
//! `Σ Wᵐ = 1` and `2n Wᵢ = 1 − W₀ᵐ`:
//!
//! ```text
//! z̄ = χ₀ + e,        P = Wᵢ Σᵢ dᵢ dᵢᵀ + (β − α²) e eᵀ
//! ```
//!
//! The centre weight has cancelled: nothing of order `1/α²` multiplies a
//! point, so tiny α costs no precision beyond the differences `dᵢ`, and `P` is
//! positive semi-definite whenever `β ≥ α²` (always for `β = 2`, `α ≤ 1`).
//! Only `β < α²` together with `κ < 0` can make it indefinite.

use crate::error::{FimError, Result};
use serde::{Deserialize, Serialize};

/// Default α: with κ = 0 every weight is non-negative (see the module docs).
pub const DEFAULT_ALPHA: f64 = 1.0;
/// Default β: optimal for Gaussian priors.
pub const DEFAULT_BETA: f64 = 2.0;
/// Default κ.
pub const DEFAULT_KAPPA: f64 = 0.0;

/// The three distinct weights of the scaled sigma-point set of dimension `n`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MerweWeights {
    pub n: usize,
    pub alpha: f64,
    pub beta: f64,
    pub kappa: f64,
    /// `λ = α² (n + κ) − n`.
    pub lambda: f64,
    /// Mean weight of the centre point, `W₀ᵐ`.
    pub wm0: f64,
    /// Covariance weight of the centre point, `W₀ᶜ`.
    pub wc0: f64,
    /// Weight of every other point, `Wᵢᵐ = Wᵢᶜ`.
    pub wi: f64,
}

impl MerweWeights {
    /// Validated weights: `0 < α ≤ 1`, `β ≥ 0` and `n + κ > 0`, all finite.
    pub fn new(n: usize, alpha: f64, beta: f64, kappa: f64) -> Result<Self> {
        if n == 0 {
            return Err(FimError::value("n", "a positive state dimension", n));
        }
        if !(alpha.is_finite() && alpha > 0.0 && alpha <= 1.0) {
            return Err(FimError::value("alpha", "a finite value in (0, 1]", alpha));
        }
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(FimError::value("beta", "a finite value >= 0", beta));
        }
        let nf = n as f64;
        if !(kappa.is_finite() && nf + kappa > 0.0) {
            return Err(FimError::value(
                "kappa",
                format!("a finite value with n + kappa > 0 (n = {n})"),
                kappa,
            ));
        }
        let lambda = alpha * alpha * (nf + kappa) - nf;
        let scale = nf + lambda;
        let wm0 = lambda / scale;
        Ok(Self {
            n,
            alpha,
            beta,
            kappa,
            lambda,
            wm0,
            wc0: wm0 + 1.0 - alpha * alpha + beta,
            wi: 0.5 / scale,
        })
    }

    /// Defaults (α = 1, β = 2, κ = 0) for dimension `n`.
    pub fn default_for(n: usize) -> Self {
        Self::new(n, DEFAULT_ALPHA, DEFAULT_BETA, DEFAULT_KAPPA).expect("defaults are valid")
    }

    /// `n + λ = α² (n + κ)`: the sigma points sit at `±√(n + λ)` standard deviations.
    pub fn scale(&self) -> f64 {
        self.n as f64 + self.lambda
    }

    /// Number of sigma points, `2n + 1`.
    pub fn count(&self) -> usize {
        2 * self.n + 1
    }

    /// Mean weights `Wᵐ` in point order (centre first).
    pub fn wm(&self) -> Vec<f64> {
        std::iter::once(self.wm0)
            .chain(std::iter::repeat_n(self.wi, 2 * self.n))
            .collect()
    }

    /// Covariance weights `Wᶜ` in point order (centre first).
    pub fn wc(&self) -> Vec<f64> {
        std::iter::once(self.wc0)
            .chain(std::iter::repeat_n(self.wi, 2 * self.n))
            .collect()
    }

    /// `Σ |Wᵢᵐ|`: 1 when no mean weight is negative, about `2/α²` for tiny α.
    /// It bounds how much rounding in the propagated points is amplified in the mean.
    pub fn amplification(&self) -> f64 {
        self.wm0.abs() + 2.0 * self.n as f64 * self.wi.abs()
    }
}
