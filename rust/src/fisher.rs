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
//! The `nθ` reverse sweeps run together, lane `j` of [`Lanes`] carrying sweep `j`.

use crate::error::{FimError, Result};
use crate::integrate::{prepare_theta, rk4_in, rk4_vjp_in, Stages, RK4_VJP_WORK, RK4_WORK};
use crate::interrupt::Poll;
use crate::jet::Jet;
use crate::lanes::Lanes;
use crate::model::{Model, MAXN, MAXP, MAX_PREPARED};
use crate::sensitivity::check_horizon;
use nalgebra::{DMatrix, SMatrix, SVector};

/// Largest `measurements x parameters` product (stack buffers of the FIM kernel).
pub(crate) const MAXMP: usize = 256;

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
        assert!(
            m * np <= MAXMP,
            "measurements x parameters exceeds the kernel's buffers"
        );
        let sig = crate::error::check_spd("Sigma", sigma, m)?;
        let sigma_inv = sig
            .cholesky()
            .ok_or_else(|| {
                FimError::not_pd("Sigma", "a matrix whose Cholesky factorization failed")
            })?
            .inverse();
        let prior = match prior {
            // A prior information may be singular (some parameters unknown), but must
            // be symmetric positive semi-definite.
            Some(p) => crate::error::check_psd("prior_information", p, np)?,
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

    /// `Σ⁻¹ C φ` into `out` (row-major `m x nθ`, at least `m nθ` long).
    #[inline(always)]
    pub(crate) fn weighted_rows(&self, phi: &[f64], np: usize, out: &mut [f64]) {
        let m = self.measured.len();
        let sinv = self.sigma_inv.as_slice(); // symmetric: column-major = row-major
        for r in 0..m {
            let o = &mut out[r * np..(r + 1) * np];
            o.iter_mut().for_each(|v| *v = 0.0);
            for (q, &row) in self.measured.iter().enumerate() {
                let a = sinv[r * m + q];
                for (oj, cj) in o.iter_mut().zip(&phi[row * np..(row + 1) * np]) {
                    *oj += a * cj;
                }
            }
        }
    }

    /// Adds `w φᵀ M φ` to the row-major `nθ x nθ` buffer `f` (`φ` is row-major `nx x nθ`).
    pub fn add_increment(&self, phi: &[f64], np: usize, w: f64, f: &mut [f64]) {
        let mut rows = [0.0; MAXMP];
        self.add_increment_with(phi, np, w, f, &mut rows);
    }

    /// [`Self::add_increment`] with a caller-owned buffer of at least `m nθ` values.
    #[inline(always)]
    pub(crate) fn add_increment_with(
        &self,
        phi: &[f64],
        np: usize,
        w: f64,
        f: &mut [f64],
        rows: &mut [f64],
    ) {
        self.weighted_rows(phi, np, rows);
        for (r, &row) in self.measured.iter().enumerate() {
            let (c, t) = (&phi[row * np..(row + 1) * np], &rows[r * np..(r + 1) * np]);
            for i in 0..np {
                let ci = w * c[i];
                for (fij, tj) in f[i * np..(i + 1) * np].iter_mut().zip(t) {
                    *fij += ci * tj;
                }
            }
        }
    }

    /// `G = c M φ S` (row-major `nx x nθ`, zero outside the measured rows);
    /// `rows` is scratch of at least `m nθ` values.
    #[inline(always)]
    fn m_phi_s<const P: usize>(
        &self,
        phi: &[f64],
        s: &SMatrix<f64, P, P>,
        c: f64,
        g: &mut [f64],
        rows: &mut [f64],
    ) {
        g.iter_mut().for_each(|v| *v = 0.0);
        self.weighted_rows(phi, P, rows);
        // row r of (Σ⁻¹ C φ) S as axpys over the rows of S (the columns of Sᵀ)
        let st = s.transpose();
        let st = st.as_slice();
        for (r, &dst) in self.measured.iter().enumerate() {
            let mut acc = [0.0; P];
            for l in 0..P {
                let a = rows[r * P + l];
                let row_l = &st[l * P..(l + 1) * P];
                for j in 0..P {
                    acc[j] += a * row_l[j];
                }
            }
            for j in 0..P {
                g[dst * P + j] = c * acc[j];
            }
        }
    }

    /// Criterion value of `F` and its gradient `∂crit/∂F` (symmetric).
    ///
    /// With scaling `D` the criterion is taken of `F̃ = D F D`; with a mask `S`
    /// (selector `E`) of the marginal covariance `Σ_S = (F̃⁻¹)_SS`, so that
    /// unselected (nuisance) parameters still count as unknown.
    #[inline(always)]
    pub fn criterion_and_gradient<const P: usize>(
        &self,
        f: &SMatrix<f64, P, P>,
    ) -> Result<(f64, SMatrix<f64, P, P>)> {
        let mut d = SVector::<f64, P>::repeat(1.0);
        if let Some(sc) = &self.scale {
            d.copy_from_slice(sc);
        }
        let ft: [[f64; P]; P] =
            std::array::from_fn(|i| std::array::from_fn(|j| d[i] * f[(i, j)] * d[j]));
        let sigma =
            spd_inverse(&ft).ok_or_else(|| self.not_positive_definite(ft.as_flattened()))?;
        let e = SVector::<f64, P>::from_fn(|i, _| match &self.mask {
            Some(mk) if !mk[i] => 0.0,
            _ => 1.0,
        });
        if self.criterion == Criterion::A {
            // tr(E Σ E), gradient −D Σ E Σ D, without nalgebra's out-of-line products.
            let value = (0..P).map(|i| e[i] * sigma[i][i]).sum();
            // (row i of Σ E Σ as axpys over the rows of Σ: plain loops, which
            // vectorize; an iterator sum per entry stayed out of line)
            let mut grad = SMatrix::<f64, P, P>::zeros();
            for i in 0..P {
                let mut acc = [0.0; P];
                for l in 0..P {
                    let a = sigma[i][l] * e[l];
                    for j in 0..P {
                        acc[j] += a * sigma[l][j];
                    }
                }
                for j in 0..=i {
                    grad[(i, j)] = -d[i] * acc[j] * d[j];
                    grad[(j, i)] = grad[(i, j)];
                }
            }
            return Ok((value, grad));
        }
        let sigma = SMatrix::<f64, P, P>::from_fn(|i, j| sigma[i][j]);
        let es = SMatrix::<f64, P, P>::from_fn(|i, j| e[i] * sigma[(i, j)] * e[j]);
        let (value, inner) = match self.criterion {
            Criterion::A => unreachable!("the A-criterion returned above"),
            Criterion::D => {
                // Σ̂ = E Σ E + (I − E): det Σ̂ = det Σ_S, and Σ̂⁻¹ restricted to S is Σ_S⁻¹.
                let hat = es + SMatrix::<f64, P, P>::from_diagonal(&e.map(|v| 1.0 - v));
                let c = hat.cholesky().ok_or_else(|| {
                    FimError::numerical("Fisher information", "selected covariance is singular")
                })?;
                let logdet = 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
                let inv = c.inverse();
                let inner = SMatrix::<f64, P, P>::from_fn(|i, j| e[i] * inv[(i, j)] * e[j]);
                (logdet, inner)
            }
            Criterion::E => {
                // (nalgebra's static eigensolver needs a literal dimension)
                let eig = DMatrix::from_column_slice(P, P, es.as_slice()).symmetric_eigen();
                let imax = eig.eigenvalues.imax();
                let v =
                    SVector::<f64, P>::from_column_slice(eig.eigenvectors.column(imax).as_slice());
                (eig.eigenvalues[imax], v * v.transpose())
            }
        };
        let wt = -(sigma * inner * sigma);
        Ok((
            value,
            SMatrix::<f64, P, P>::from_fn(|i, j| d[i] * wt[(i, j)] * d[j]),
        ))
    }
}

/// The inverse of a symmetric positive definite matrix through its Cholesky
/// factor `L` (`Σ = L⁻ᵀ L⁻¹`); `None` when a pivot is not positive (or NaN).
/// Plain loops, inlined into the vectorized kernels.
#[inline(always)]
fn spd_inverse<const P: usize>(a: &[[f64; P]; P]) -> Option<[[f64; P]; P]> {
    let mut l = [[0.0; P]; P];
    for j in 0..P {
        let d = a[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        l[j][j] = d.sqrt();
        for i in j + 1..P {
            let s = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            l[i][j] = s / l[j][j];
        }
    }
    // M = L⁻¹ (lower triangular), by forward substitution column by column
    let mut m = [[0.0; P]; P];
    for j in 0..P {
        m[j][j] = 1.0 / l[j][j];
        for i in j + 1..P {
            let s: f64 = (j..i).map(|k| l[i][k] * m[k][j]).sum();
            m[i][j] = -s / l[i][i];
        }
    }
    let mut sigma = [[0.0; P]; P];
    for i in 0..P {
        for j in 0..=i {
            let v: f64 = (i..P).map(|k| m[k][i] * m[k][j]).sum();
            sigma[i][j] = v;
            sigma[j][i] = v;
        }
    }
    Some(sigma)
}

impl InfoSpec {
    /// Why the (scaled) Fisher information `f` has no Cholesky factor.
    fn not_positive_definite(&self, f: &[f64]) -> FimError {
        if f.iter().any(|v| !v.is_finite()) {
            return FimError::numerical(
                "Fisher information",
                "F is not finite: the sensitivities or the noise weighting overflowed",
            );
        }
        if self.prior.iter().all(|&v| v == 0.0) {
            return not_positive_definite();
        }
        let ev = self.prior.clone().symmetric_eigenvalues();
        FimError::numerical(
            "Fisher information",
            format!(
                "F is not positive definite although prior information was given (its \
                 eigenvalues span {:.3e} to {:.3e}): the prior is singular or too small against \
                 the data's information to survive rounding",
                ev.min(),
                ev.max()
            ),
        )
    }
}

/// The sensitivities of a propagation that overflowed: a numerical error that
/// names the first node, rather than a Fisher information that "is not positive
/// definite" for no visible reason.
pub(crate) fn check_propagation(phi: &[f64], per_node: usize) -> Result<()> {
    match phi.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(FimError::numerical(
            "Fisher information",
            format!(
                "the parameter sensitivities became non-finite at node {}: the propagation \
                 overflowed (inputs or rates far beyond the model's scale?)",
                i / per_node
            ),
        )),
    }
}

/// The error of a Fisher information that is not positive definite.
pub(crate) fn not_positive_definite() -> FimError {
    FimError::numerical(
        "Fisher information",
        "F is not positive definite (no or too little prior information, and too little \
         excitation?)",
    )
}

/// The accumulated FIM stack `F_1..F_N` (flat row-major `N x nθ x nθ`) from a
/// rollout's `φ` (flat `(N+1, nx, nθ)`).
pub fn fim_stack(phi: &[f64], n: usize, nx: usize, np: usize, spec: &InfoSpec) -> Vec<f64> {
    // The prior is symmetric, so DMatrix's column-major order is also row-major.
    let mut f: Vec<f64> = spec.prior.as_slice().to_vec();
    let mut out = Vec::with_capacity(n * np * np);
    for k in 1..=n {
        let phik = &phi[k * nx * np..(k + 1) * nx * np];
        spec.add_increment(phik, np, spec.weights[k - 1], &mut f);
        out.extend_from_slice(&f);
    }
    out
}

/// Information cost `J(U)` and, if `with_gradient`, `∂J/∂U` (flat `N x nu`).
/// `P` must equal the model's `nθ`. Dispatches to an AVX2/FMA build at run time
/// where the CPU has it (the `P` lanes of the reverse sweep vectorize).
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
    crate::simd::dispatch!(info_cost_impl::<M, P>(
        model,
        x0,
        u,
        theta,
        dt,
        substeps,
        spec,
        with_gradient
    ))
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn info_cost_impl<M: Model, const P: usize>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    spec: &InfoSpec,
    with_gradient: bool,
) -> Result<(f64, Option<Vec<f64>>)> {
    assert_eq!(P, model.np(), "dual dimension must be the parameter count");
    let n = check_horizon(model, x0, u, theta, dt, substeps)?;
    if spec.weights.len() != n {
        return Err(FimError::shape(
            "weights",
            format!("length N = {n}"),
            spec.weights.len(),
        ));
    }
    let (nx, nu) = (model.nx(), model.nu());
    type D<const P: usize> = Jet<P>;
    let zero = D::<P>::constant(0.0);
    // Forward: x_k and φ_k together (θ-directional duals), stages recorded.
    let mut td = [zero; MAXN];
    for j in 0..P {
        td[j] = D::<P>::variable(theta[j], j);
    }
    let mut prep = [zero; MAXP + MAX_PREPARED];
    let td = prepare_theta(model, &td[..P], &mut prep);
    let mut xd = [zero; MAXN];
    for i in 0..nx {
        xd[i] = D::<P>::constant(x0[i]);
    }
    let mut ud = [zero; MAXN];
    let cap = if with_gradient {
        4 * substeps * n * (nx + model.record_len())
    } else {
        0
    };
    let mut stages: Stages<D<P>> = Vec::with_capacity(cap);
    let mut phi = vec![0.0; (n + 1) * nx * P];
    let mut y = [zero; MAXN];
    let mut poll = Poll::new();
    let mut work = vec![zero; RK4_WORK * nx];
    for k in 0..n {
        poll.tick()?;
        for j in 0..nu {
            ud[j] = D::<P>::constant(u[k * nu + j]);
        }
        let rec = if with_gradient {
            Some(&mut stages)
        } else {
            None
        };
        rk4_in(
            model,
            &xd[..nx],
            &ud[..nu],
            td,
            dt,
            substeps,
            &mut y[..nx],
            rec,
            &mut work,
        );
        for i in 0..nx {
            let at = ((k + 1) * nx + i) * P;
            phi[at..at + P].copy_from_slice(&y[i].eps);
        }
        xd[..nx].copy_from_slice(&y[..nx]);
    }
    check_propagation(&phi, nx * P)?;
    // F_i and ∂J/∂F_i
    let mut rows = vec![0.0; spec.measured.len() * P];
    let mut f = SMatrix::<f64, P, P>::from_fn(|i, j| spec.prior[(i, j)]);
    let mut dfs = vec![SMatrix::<f64, P, P>::zeros(); n];
    let mut value = 0.0;
    for k in 1..=n {
        let phik = &phi[k * nx * P..(k + 1) * nx * P];
        // f is symmetric, so the column-major buffer takes the row-major increment.
        spec.add_increment_with(phik, P, spec.weights[k - 1], f.as_mut_slice(), &mut rows);
        if spec.accumulate == Accumulate::Sum || k == n {
            let (v, g) = spec.criterion_and_gradient(&f)?;
            value += v;
            dfs[k - 1] = g;
        }
    }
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
    let mut g = vec![0.0; (n + 1) * nx * P];
    let mut s = SMatrix::<f64, P, P>::zeros();
    for k in (1..=n).rev() {
        s += dfs[k - 1];
        let c = 2.0 * spec.weights[k - 1];
        let (lo, hi) = (k * nx * P, (k + 1) * nx * P);
        spec.m_phi_s(&phi[lo..hi], &s, c, &mut g[lo..hi], &mut rows);
    }
    // Reverse sweeps, one per parameter j, differentiated forward in θ_j, run
    // in groups of `SWEEP_LANES` on `Lanes` (lane l of group `first` carrying
    // sweep `first + l`): a narrow group keeps its values in vector registers.
    // A remainder of one or two sweeps runs as a narrow group of two, not as a
    // group of four with idle lanes (P = 10: 4 + 4 + 2).
    let mut grad = vec![0.0; n * nu];
    let mut first = 0;
    while first < P {
        if P - first <= 2 {
            reverse_sweeps::<M, P, 2>(model, &stages, &g, u, theta, dt, substeps, first, &mut grad);
            first += 2;
        } else {
            reverse_sweeps::<M, P, SWEEP_LANES>(
                model, &stages, &g, u, theta, dt, substeps, first, &mut grad,
            );
            first += SWEEP_LANES;
        }
    }
    if let Some(i) = grad.iter().position(|g| !g.is_finite()) {
        return Err(FimError::numerical(
            "information cost gradient",
            format!(
                "dJ/dU[{}, {}] is {} although J = {value:e} is finite: the information matrix \
                 is too ill-conditioned for the derivative of its inverse to be representable \
                 (tiny prior information and too little excitation?)",
                i / nu,
                i % nu,
                grad[i]
            ),
        ));
    }
    Ok((value, Some(grad)))
}

/// Lanes per group of reverse sweeps in [`info_cost`]: four doubles fill an
/// AVX2 register, and a value of [`Lanes`]`<4>` (real and dual parts) fits
/// in two, where one of `Lanes<10>` spilled to memory at every operation
/// (measured 2.5x slower on the full-inertia model).
const SWEEP_LANES: usize = 4;

/// The reverse sweeps `first..first + G` (those beyond `P` run as zero lanes)
/// of the information gradient, added into `grad` (flat `N x nu`). `stages`
/// are the forward pass's RK4 stages on θ-directional duals (each state with the
/// model's record of `f` there, see [`Stages`]), `g` holds
/// `G_k = ∂J/∂φ_k` (flat `(N+1, nx, P)`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn reverse_sweeps<M: Model, const P: usize, const G: usize>(
    model: &M,
    stages: &Stages<Jet<P>>,
    g: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    first: usize,
    grad: &mut [f64],
) {
    let (nx, nu) = (model.nx(), model.nu());
    let n = grad.len() / nu;
    let lanes = G.min(P - first);
    // each interval's 4 M stage states with the model's records of f there
    let per = 4 * substeps * (nx + model.record_len());
    let zero = Lanes::<G>::splat(0.0);
    let mut tl = [zero; MAXN];
    for l in 0..P {
        tl[l] = Lanes::splat(theta[l]);
    }
    for l in 0..lanes {
        tl[first + l].eps[l] = 1.0;
    }
    let mut prep = [zero; MAXP + MAX_PREPARED];
    let tl = prepare_theta(model, &tl[..P], &mut prep);
    let mut st = vec![zero; per];
    let mut work = vec![zero; RK4_VJP_WORK * nx + model.record_len()];
    let mut lam = [zero; MAXN];
    let mut ul = [zero; MAXN];
    let (mut gu, mut gt) = ([zero; MAXN], [zero; MAXN]); // gt: ∂/∂θ, unused
    for k in (0..n).rev() {
        for i in 0..nx {
            let at = ((k + 1) * nx + i) * P + first;
            for l in 0..lanes {
                lam[i].re[l] += g[at + l];
            }
        }
        for (dst, src) in st.iter_mut().zip(&stages[k * per..(k + 1) * per]) {
            dst.re = [src.re; G];
            // (a copy of constant length when the group is full: a call to
            // memmove per value otherwise)
            if lanes == G {
                dst.eps.copy_from_slice(&src.eps[first..first + G]);
            } else {
                dst.eps[..lanes].copy_from_slice(&src.eps[first..first + lanes]);
            }
        }
        for l in 0..nu {
            ul[l] = Lanes::splat(u[k * nu + l]);
        }
        gu[..nu].iter_mut().for_each(|v| *v = zero);
        rk4_vjp_in(
            model,
            &st,
            &ul[..nu],
            tl,
            dt,
            substeps,
            &mut lam[..nx],
            &mut gu[..nu],
            &mut gt[..P],
            &mut work,
        );
        for l in 0..nu {
            grad[k * nu + l] += gu[l].eps[..lanes].iter().sum::<f64>();
        }
    }
}
