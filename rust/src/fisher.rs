//! Fisher information of the parameters along a horizon, optimality criteria,
//! and the exact gradient of the information cost with respect to the inputs.
//!
//! With measured states `y = C x + w`, `w ~ N(0, Σ)`, `M = Cᵀ Σ⁻¹ C`:
//!
//! ```text
//! F_i = F_prior + Σ_{k=1..i} w_k φ_kᵀ M φ_k          (accumulated FIM)
//! J   = Σ_{i=1..N} crit(F_i)   or   crit(F_N)          (information cost)
//! ```
//!
//! The gradient `∂J/∂U` is computed by one forward pass (the RK4 step on dual
//! numbers in the θ directions, which yields `x_k` and `φ_k` together) and, per
//! parameter `j`, one reverse sweep differentiated forward in `θ_j`
//! ("forward over reverse"): since `φ_k = ∂x_k/∂θ`,
//! `∂J/∂U = Σ_j ∂/∂θ_j [ ∇_U Σ_k G_{k,j}ᵀ x_k ]` with `G_k = ∂J/∂φ_k` held fixed.

use crate::error::{FimError, Result};
use crate::integrate::{rk4, rk4_vjp, Stages};
use crate::model::{Model, MAXN};
use crate::sensitivity::check_horizon;
use nalgebra::{Const, DMatrix, U1};
use num_dual::{Dual64, DualSVec64};

/// Scalar optimality criterion of a FIM.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Criterion {
    /// A-optimality: `tr(Σ_S)`, the trace of the (selected) covariance bound `F⁻¹`.
    A,
    /// D-optimality: `log det Σ_S` (`= −log det F` when all parameters count).
    D,
    /// E-optimality: `λ_max(Σ_S)`.
    E,
}

impl std::str::FromStr for Criterion {
    type Err = FimError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "A" | "a" => Ok(Criterion::A),
            "D" | "d" => Ok(Criterion::D),
            "E" | "e" => Ok(Criterion::E),
            _ => Err(FimError::value(
                "criterion",
                "one of 'A', 'D', 'E'",
                format!("{s:?}"),
            )),
        }
    }
}

/// How the criterion is accumulated over the horizon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accumulate {
    /// `Σ_{i=1..N} crit(F_i)` (the paper's cost).
    Sum,
    /// `crit(F_N)`.
    Terminal,
}

impl std::str::FromStr for Accumulate {
    type Err = FimError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sum" => Ok(Accumulate::Sum),
            "terminal" => Ok(Accumulate::Terminal),
            _ => Err(FimError::value(
                "accumulate",
                "'sum' or 'terminal'",
                format!("{s:?}"),
            )),
        }
    }
}

/// The measurement model and prior of the information computation.
#[derive(Clone, Debug)]
pub struct InfoSpec {
    /// Measured state indices (rows of `C`).
    pub measured: Vec<usize>,
    /// `Σ⁻¹`, `m x m`.
    pub sigma_inv: DMatrix<f64>,
    /// Prior information `F_prior` (`nθ x nθ`); zero when absent.
    pub prior: DMatrix<f64>,
    /// Per-measurement weights `w_k`, `k = 1..N`.
    pub weights: Vec<f64>,
    pub criterion: Criterion,
    pub accumulate: Accumulate,
    /// Parameter scaling `D` (`F̃ = D F D`); `None` for none.
    pub scale: Option<Vec<f64>>,
    /// Parameters that count (the criterion uses the marginal covariance of these).
    pub mask: Option<Vec<bool>>,
}

impl InfoSpec {
    /// Build and validate a specification. `sigma` is row-major `m x m`,
    /// `prior` row-major `nθ x nθ` (or `None`), `weights` has length 1 (a
    /// constant) or `N` (or is empty for all ones).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        measured: &[usize],
        np: usize,
        n: usize,
        sigma: &[f64],
        prior: Option<&[f64]>,
        weights: &[f64],
        criterion: Criterion,
        accumulate: Accumulate,
        scale: Option<&[f64]>,
        mask: Option<&[bool]>,
    ) -> Result<Self> {
        let m = measured.len();
        let sig = crate::error::check_spd("Sigma", sigma, m)?;
        let sigma_inv = sig
            .cholesky()
            .ok_or_else(|| FimError::not_pd("Sigma", "Cholesky failed"))?
            .inverse();
        let prior = match prior {
            Some(p) => {
                // A prior information may be singular (some parameters unknown), but
                // must be symmetric positive semi-definite.
                if p.len() != np * np {
                    return Err(FimError::shape(
                        "prior_information",
                        format!("{np}x{np} matrix"),
                        format!("{} entries", p.len()),
                    ));
                }
                crate::error::check_finite("prior_information", p)?;
                let pm = DMatrix::from_row_slice(np, np, p);
                if (&pm - pm.transpose()).amax() > 1e-9 * pm.amax().max(f64::MIN_POSITIVE) {
                    return Err(FimError::not_pd("prior_information", "not symmetric"));
                }
                let ev = pm.clone().symmetric_eigenvalues().min();
                if ev < -1e-12 * pm.amax() {
                    return Err(FimError::not_pd(
                        "prior_information",
                        format!("smallest eigenvalue is {ev:.3e} (must be >= 0)"),
                    ));
                }
                pm
            }
            None => DMatrix::zeros(np, np),
        };
        crate::error::check_finite("weights", weights)?;
        let weights = match weights.len() {
            0 => vec![1.0; n],
            1 => vec![weights[0]; n],
            l if l == n => weights.to_vec(),
            l => {
                return Err(FimError::shape(
                    "weights",
                    format!("a scalar or length N = {n}"),
                    format!("length {l}"),
                ))
            }
        };
        if let Some(i) = weights.iter().position(|w| *w < 0.0) {
            return Err(FimError::value(
                format!("weights[{i}]"),
                "a non-negative weight",
                weights[i],
            ));
        }
        let scale = match scale {
            Some(s) => {
                crate::error::check_len("scale", s, np)?;
                crate::error::check_finite("scale", s)?;
                if let Some(i) = s.iter().position(|v| *v <= 0.0) {
                    return Err(FimError::value(
                        format!("scale[{i}]"),
                        "a positive value",
                        s[i],
                    ));
                }
                Some(s.to_vec())
            }
            None => None,
        };
        let mask = match mask {
            Some(mk) => {
                if mk.len() != np {
                    return Err(FimError::shape("mask", format!("length {np}"), mk.len()));
                }
                if !mk.iter().any(|b| *b) {
                    return Err(FimError::value(
                        "mask",
                        "at least one selected parameter",
                        "none",
                    ));
                }
                Some(mk.to_vec())
            }
            None => None,
        };
        Ok(Self {
            measured: measured.to_vec(),
            sigma_inv,
            prior,
            weights,
            criterion,
            accumulate,
            scale,
            mask,
        })
    }

    /// The information of one measurement, `φᵀ M φ` (`φ` is `nx x nθ`).
    fn increment(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let cphi = phi.select_rows(self.measured.iter());
        cphi.transpose() * &self.sigma_inv * cphi
    }

    /// `M φ` (`nx x nθ`, zero outside the measured rows).
    fn m_phi(&self, phi: &DMatrix<f64>) -> DMatrix<f64> {
        let cphi = phi.select_rows(self.measured.iter());
        let s = &self.sigma_inv * cphi;
        let mut out = DMatrix::zeros(phi.nrows(), phi.ncols());
        for (r, &i) in self.measured.iter().enumerate() {
            out.set_row(i, &s.row(r));
        }
        out
    }

    /// Criterion value of `F` and its gradient `∂crit/∂F` (symmetric).
    pub fn criterion_and_gradient(&self, f: &DMatrix<f64>) -> Result<(f64, DMatrix<f64>)> {
        let np = f.nrows();
        let d = match &self.scale {
            Some(s) => DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(s)),
            None => DMatrix::identity(np, np),
        };
        let ft = &d * f * &d;
        let chol = ft.clone().cholesky().ok_or_else(|| {
            FimError::numerical(
                "Fisher information",
                "F is not positive definite (no prior information and too little excitation?)",
            )
        })?;
        let sigma = chol.inverse();
        let sel: Vec<usize> = match &self.mask {
            Some(mk) => (0..np).filter(|&i| mk[i]).collect(),
            None => (0..np).collect(),
        };
        let ss = sigma.select_rows(sel.iter()).select_columns(sel.iter());
        // E: selector rows; Σ Eᵀ (·) E Σ maps a selected-block weight to ∂/∂F̃.
        let se = sigma.select_columns(sel.iter()); // Σ Eᵀ  (np x s)
        let (value, inner) = match self.criterion {
            Criterion::A => (ss.trace(), DMatrix::identity(sel.len(), sel.len())),
            Criterion::D => {
                let c = ss.clone().cholesky().ok_or_else(|| {
                    FimError::numerical("Fisher information", "selected covariance is singular")
                })?;
                let logdet = 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
                (logdet, c.inverse())
            }
            Criterion::E => {
                let eig = ss.clone().symmetric_eigen();
                let (imax, lmax) = eig.eigenvalues.iter().enumerate().fold(
                    (0, f64::NEG_INFINITY),
                    |a, (i, &v)| if v > a.1 { (i, v) } else { a },
                );
                let v = eig.eigenvectors.column(imax).into_owned();
                (lmax, &v * v.transpose())
            }
        };
        let wt = -(&se * inner * se.transpose());
        Ok((value, &d * wt * &d))
    }
}

/// The accumulated FIM stack `F_1..F_N` from a rollout's `φ` (flat `(N+1, nx, nθ)`).
pub fn fim_stack(
    phi: &[f64],
    n: usize,
    nx: usize,
    np: usize,
    spec: &InfoSpec,
) -> Vec<DMatrix<f64>> {
    let mut f = spec.prior.clone();
    let mut out = Vec::with_capacity(n);
    for k in 1..=n {
        let p = DMatrix::from_row_slice(nx, np, &phi[k * nx * np..(k + 1) * nx * np]);
        f += spec.increment(&p) * spec.weights[k - 1];
        out.push(f.clone());
    }
    out
}

/// Value of the information cost from a FIM stack, and `∂J/∂F_i` for each i.
fn cost_from_stack(stack: &[DMatrix<f64>], spec: &InfoSpec) -> Result<(f64, Vec<DMatrix<f64>>)> {
    let n = stack.len();
    let np = stack[0].nrows();
    let mut grads = vec![DMatrix::zeros(np, np); n];
    let mut value = 0.0;
    match spec.accumulate {
        Accumulate::Sum => {
            for (i, f) in stack.iter().enumerate() {
                let (v, g) = spec.criterion_and_gradient(f)?;
                value += v;
                grads[i] = g;
            }
        }
        Accumulate::Terminal => {
            let (v, g) = spec.criterion_and_gradient(&stack[n - 1])?;
            value = v;
            grads[n - 1] = g;
        }
    }
    Ok((value, grads))
}

/// Information cost `J(U)` and, if `with_gradient`, `∂J/∂U` (flat `N x nu`).
/// `P` must equal the model's `nθ`.
#[allow(clippy::too_many_arguments)]
pub fn info_cost<M: Model, const P: usize>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    spec: &InfoSpec,
    with_gradient: bool,
) -> Result<(f64, Option<Vec<f64>>)> {
    assert_eq!(P, M::NP, "dual dimension must be the parameter count");
    let n = check_horizon::<M>(x0, u, theta, dt, substeps)?;
    if spec.weights.len() != n {
        return Err(FimError::shape(
            "weights",
            format!("length N = {n}"),
            spec.weights.len(),
        ));
    }
    let (nx, nu) = (M::NX, M::NU);
    type D<const P: usize> = DualSVec64<P>;
    // Forward: x_k and φ_k together (θ-directional duals), stages recorded.
    let mut td = [D::<P>::from_re(0.0); MAXN];
    for j in 0..P {
        td[j] = D::<P>::from_re(theta[j]).derivative(j);
    }
    let mut xd = [D::<P>::from_re(0.0); MAXN];
    for i in 0..nx {
        xd[i] = D::<P>::from_re(x0[i]);
    }
    let mut ud = [D::<P>::from_re(0.0); MAXN];
    let mut stages: Stages<D<P>> =
        Vec::with_capacity(if with_gradient { 4 * substeps * n } else { 0 });
    let mut phi = vec![0.0; (n + 1) * nx * P];
    let mut y = [D::<P>::from_re(0.0); MAXN];
    for k in 0..n {
        for j in 0..nu {
            ud[j] = D::<P>::from_re(u[k * nu + j]);
        }
        let rec = if with_gradient {
            Some(&mut stages)
        } else {
            None
        };
        rk4(
            model,
            &xd[..nx],
            &ud[..nu],
            &td[..P],
            dt,
            substeps,
            &mut y[..nx],
            rec,
        );
        for i in 0..nx {
            let e = y[i].eps.unwrap_generic(Const::<P>, U1);
            phi[((k + 1) * nx + i) * P..((k + 1) * nx + i + 1) * P].copy_from_slice(e.as_slice());
        }
        xd[..nx].copy_from_slice(&y[..nx]);
    }
    let stack = fim_stack(&phi, n, nx, P, spec);
    let (value, dfs) = cost_from_stack(&stack, spec)?;
    if !value.is_finite() {
        return Err(FimError::numerical(
            "information cost",
            format!("value is {value}"),
        ));
    }
    if !with_gradient {
        return Ok((value, None));
    }
    // G_k = ∂J/∂φ_k = 2 w_k M φ_k S_k,  S_k = Σ_{i>=k} ∂J/∂F_i
    let mut g = vec![DMatrix::<f64>::zeros(nx, P); n + 1];
    let mut s = DMatrix::<f64>::zeros(P, P);
    for k in (1..=n).rev() {
        s += &dfs[k - 1];
        let p = DMatrix::from_row_slice(nx, P, &phi[k * nx * P..(k + 1) * nx * P]);
        g[k] = spec.m_phi(&p) * &s * (2.0 * spec.weights[k - 1]);
    }
    // Reverse sweeps, one per parameter, differentiated forward in θ_j.
    let per = 4 * substeps;
    let mut grad = vec![0.0; n * nu];
    let mut st_j: Vec<[Dual64; MAXN]> = vec![[Dual64::from_re(0.0); MAXN]; per];
    for j in 0..P {
        let mut tj = [Dual64::from_re(0.0); MAXN];
        for l in 0..P {
            tj[l] = Dual64::new(theta[l], if l == j { 1.0 } else { 0.0 });
        }
        let mut lam = [Dual64::from_re(0.0); MAXN];
        let mut uj = [Dual64::from_re(0.0); MAXN];
        for k in (0..n).rev() {
            for i in 0..nx {
                lam[i] += g[k + 1][(i, j)];
            }
            for (dst, src) in st_j.iter_mut().zip(&stages[k * per..(k + 1) * per]) {
                for i in 0..nx {
                    let e = src[i].eps.unwrap_generic(Const::<P>, U1);
                    dst[i] = Dual64::new(src[i].re, e[j]);
                }
            }
            for l in 0..nu {
                uj[l] = Dual64::from_re(u[k * nu + l]);
            }
            let mut gu = [Dual64::from_re(0.0); MAXN];
            let mut gt = [Dual64::from_re(0.0); MAXN];
            rk4_vjp(
                model,
                &st_j,
                &uj[..nu],
                &tj[..P],
                dt,
                substeps,
                &mut lam[..nx],
                &mut gu[..nu],
                &mut gt[..P],
            );
            for l in 0..nu {
                grad[k * nu + l] += gu[l].eps;
            }
        }
    }
    Ok((value, Some(grad)))
}
