//! A structure-exploiting interior-point solver for one group's QP when its
//! only inequalities are the input bounds: Mehrotra's predictor-corrector on
//! the box constraints, each Newton step an equality-constrained LQ problem
//! solved by a Riccati recursion, so one iteration costs `O(N (ns³ + ni³))`
//! flops on small dense blocks, in preallocated buffers, instead of a sparse
//! factorization of the whole KKT system.
//!
//! The group's QP (see [`super::horizon`]) is
//!
//! ```text
//! min  Σ_{k<N} ½ δu_kᵀ R δu_k + r_kᵀ δu_k + Σ_{k=1..N} ½ δx_kᵀ Q_k δx_k + q_kᵀ δx_k
//! s.t. δx_{k+1} = A_k δx_k + B_k δu_k,   δx_0 = 0,   lo_k <= δu_k <= hi_k
//! ```
//!
//! The states are eliminated exactly (a forward simulation of the inputs), so
//! only the bounds carry primal residuals: slacks `s_l = δu − lo`,
//! `s_u = hi − δu` with multipliers `z_l, z_u`. The Newton step of the
//! barrier KKT system is the LQ problem with `R + diag(z_l/s_l + z_u/s_u)`
//! and the current residuals as linear terms; the predictor and the corrector
//! share one factorization (the gains `K_k` and the Cholesky factors of
//! `G_k = R̄_k + B_kᵀ P_{k+1} B_k`).
//!
//! Termination (the semantics of [`super::QpSettings`]): bound residuals at
//! most `tol (1 + max |bound|)`, reduced dual residual at most
//! `tol (1 + max |gradient|)` and complementarity gap at most
//! `tol (1 + |objective|)`.
//!
//! Reference: S. J. Wright, "Interior point methods for optimal control of
//! discrete time systems", J. Optim. Theory Appl. 77 (1993); G. Frison and
//! J. B. Jørgensen, "Efficient implementation of the Riccati recursion for
//! solving linear-quadratic control problems", IEEE CCA 2013.

use super::data::{QpData, StageDims};
use super::solver::QpOutcome;
use crate::error::{check_finite, Result};
use clarabel::solver::SolverStatus;

/// Fraction of the distance to the boundary a step may travel.
const STEP_TO_BOUNDARY: f64 = 0.99;
/// The most inputs a group may have (the models' maximum).
const MAX_INPUTS: usize = crate::model::MAXN;

/// Block sizes of a group: compile-time constants for the common groups (so
/// that the small dense loops unroll and lose their bounds checks) or
/// run-time values for any other.
trait Dims: Copy {
    fn ns(self) -> usize;
    fn ni(self) -> usize;
}

/// `ns` states and `ni` inputs known at compile time.
#[derive(Clone, Copy)]
struct Fixed<const NS: usize, const NI: usize>;

impl<const NS: usize, const NI: usize> Dims for Fixed<NS, NI> {
    #[inline(always)]
    fn ns(self) -> usize {
        NS
    }
    #[inline(always)]
    fn ni(self) -> usize {
        NI
    }
}

/// Sizes known at run time.
#[derive(Clone, Copy)]
struct Runtime {
    ns: usize,
    ni: usize,
}

impl Dims for Runtime {
    #[inline(always)]
    fn ns(self) -> usize {
        self.ns
    }
    #[inline(always)]
    fn ni(self) -> usize {
        self.ni
    }
}

/// `$self.$method(dims, args...)` with the group's sizes as constants when
/// they are those of the built-in models' groups: a position axis with its
/// velocity (2, 1), attitude with rates (6, 3), a coupled rigid body (12, 6).
macro_rules! with_dims {
    ($self:ident, $method:ident($($arg:expr),*)) => {
        match ($self.ns, $self.ni) {
            (2, 1) => $self.$method(Fixed::<2, 1>, $($arg),*),
            (6, 3) => $self.$method(Fixed::<6, 3>, $($arg),*),
            (12, 6) => $self.$method(Fixed::<12, 6>, $($arg),*),
            (ns, ni) => $self.$method(Runtime { ns, ni }, $($arg),*),
        }
    };
}

/// A group's pattern entries `(local row, local column, flat index)`.
#[derive(Debug, Clone, Default)]
pub struct GroupPattern {
    /// Upper triangle of the node Hessian `H_k` (`ne x ne` flat indices).
    pub hx: Vec<(usize, usize, usize)>,
    /// Upper triangle of the input Hessian (`nu x nu`).
    pub hu: Vec<(usize, usize, usize)>,
    /// `Ã_k` (`ne x ne`).
    pub a: Vec<(usize, usize, usize)>,
    /// `B̃_k` (`ne x nu`).
    pub b: Vec<(usize, usize, usize)>,
}

/// `out (m x n) = a (m x k) · b (k x n)`, row-major.
#[inline(always)]
fn mm(out: &mut [f64], a: &[f64], b: &[f64], m: usize, k: usize, n: usize) {
    for i in 0..m {
        let o = &mut out[i * n..(i + 1) * n];
        o.fill(0.0);
        for l in 0..k {
            let ail = a[i * k + l];
            if ail != 0.0 {
                for (oj, bj) in o.iter_mut().zip(&b[l * n..(l + 1) * n]) {
                    *oj += ail * bj;
                }
            }
        }
    }
}

/// `out (m x n) += aᵀ · b` with `a (k x m)`, `b (k x n)`, row-major.
#[inline(always)]
fn mtm_add(out: &mut [f64], a: &[f64], b: &[f64], m: usize, k: usize, n: usize) {
    for l in 0..k {
        let brow = &b[l * n..(l + 1) * n];
        for i in 0..m {
            let ali = a[l * m + i];
            if ali != 0.0 {
                for (oj, bj) in out[i * n..(i + 1) * n].iter_mut().zip(brow) {
                    *oj += ali * bj;
                }
            }
        }
    }
}

/// `out (m) = a (m x n) · x + c · out`.
#[inline(always)]
fn mv(out: &mut [f64], a: &[f64], x: &[f64], m: usize, n: usize, c: f64) {
    for i in 0..m {
        let s: f64 = a[i * n..(i + 1) * n]
            .iter()
            .zip(x)
            .map(|(p, q)| p * q)
            .sum();
        out[i] = c * out[i] + s;
    }
}

/// `out (n) += aᵀ · x` with `a (m x n)`.
#[inline(always)]
fn mtv_add(out: &mut [f64], a: &[f64], x: &[f64], m: usize, n: usize) {
    for i in 0..m {
        let xi = x[i];
        if xi != 0.0 {
            for (oj, aj) in out.iter_mut().zip(&a[i * n..(i + 1) * n]) {
                *oj += xi * aj;
            }
        }
    }
}

/// In-place lower Cholesky factor of the symmetric `n x n` matrix `g`
/// (row-major; the upper triangle is left as is). False if not positive
/// definite.
#[inline(always)]
fn cholesky(g: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = g[j * n + j];
        for l in 0..j {
            d -= g[j * n + l] * g[j * n + l];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        g[j * n + j] = d;
        for i in j + 1..n {
            let mut s = g[i * n + j];
            for l in 0..j {
                s -= g[i * n + l] * g[j * n + l];
            }
            g[i * n + j] = s / d;
        }
    }
    true
}

/// Solve `L Lᵀ y = b` in place with the factor of [`cholesky`].
#[inline(always)]
fn chol_solve(l: &[f64], b: &mut [f64], n: usize) {
    for i in 0..n {
        let mut s = b[i];
        for j in 0..i {
            s -= l[i * n + j] * b[j];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for j in i + 1..n {
            s -= l[j * n + i] * b[j];
        }
        b[i] = s / l[i * n + i];
    }
}

/// The primal-dual iterate or a direction: inputs, slacks and multipliers of
/// both bounds, `(N, ni)` flat.
#[derive(Debug, Clone)]
struct Point {
    u: Vec<f64>,
    sl: Vec<f64>,
    su: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
}

impl Point {
    fn zeros(len: usize) -> Self {
        let z = vec![0.0; len];
        Self {
            u: z.clone(),
            sl: z.clone(),
            su: z.clone(),
            zl: z.clone(),
            zu: z,
        }
    }
}

/// One group's box-constrained LQ problem and the solver's workspace.
#[derive(Debug, Clone)]
pub struct RiccatiQp {
    n: usize,
    ns: usize,
    ni: usize,
    sx: Vec<usize>,
    su: Vec<usize>,
    pattern: GroupPattern,
    /// `A_k (ns x ns)`, `B_k (ns x ni)`, `Q_{k+1}`, `q_{k+1}` at index `k`.
    a: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
    qv: Vec<f64>,
    r: Vec<f64>,
    rv: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per stage: the Cholesky factor of `G_k`, the gain `K_k` and
    /// `H_k = B_kᵀ P_{k+1} A_k`.
    l: Vec<f64>,
    gain: Vec<f64>,
    hxu: Vec<f64>,
    /// Scratch: `P`, `P B`, `P A`, the next `P`, states, node gradients,
    /// feed-forward terms and short vectors.
    p: Vec<f64>,
    pb: Vec<f64>,
    pa: Vec<f64>,
    pn: Vec<f64>,
    x: Vec<f64>,
    qbar: Vec<f64>,
    ff: Vec<f64>,
    vs: Vec<f64>,
    vs2: Vec<f64>,
}

impl RiccatiQp {
    /// The solver of the group `(sx, su)` of a stage of size `dims`, reading
    /// the entries of the group's patterns: `hx` and `hu` upper triangles
    /// (mirrored), `a` and `b` in full.
    pub fn new(dims: StageDims, sx: &[usize], su: &[usize], pattern: GroupPattern) -> Self {
        let (n, ns, ni) = (dims.horizon, sx.len(), su.len());
        Self {
            n,
            ns,
            ni,
            sx: sx.to_vec(),
            su: su.to_vec(),
            pattern,
            a: vec![0.0; n * ns * ns],
            b: vec![0.0; n * ns * ni],
            q: vec![0.0; n * ns * ns],
            qv: vec![0.0; n * ns],
            r: vec![0.0; ni * ni],
            rv: vec![0.0; n * ni],
            lo: vec![0.0; n * ni],
            hi: vec![0.0; n * ni],
            l: vec![0.0; n * ni * ni],
            gain: vec![0.0; n * ni * ns],
            hxu: vec![0.0; n * ni * ns],
            p: vec![0.0; ns * ns],
            pb: vec![0.0; ns * ni],
            pa: vec![0.0; ns * ns],
            pn: vec![0.0; ns * ns],
            x: vec![0.0; n * ns],
            qbar: vec![0.0; n * ns],
            ff: vec![0.0; n * ni],
            vs: vec![0.0; ns],
            vs2: vec![0.0; ns],
        }
    }

    /// Copy the group's entries of the stage data `d` (entries outside the
    /// patterns stay zero, as in the Clarabel QP).
    fn fill(&mut self, d: &QpData<'_>, dims: &StageDims) {
        let (ne, nu, ns, ni) = (dims.ne, dims.nu, self.ns, self.ni);
        let pat = &self.pattern;
        for k in 0..self.n {
            let (at, bt, hx) = (
                &d.at[k * ne * ne..],
                &d.bt[k * ne * nu..],
                &d.hx[k * ne * ne..],
            );
            let q = &mut self.q[k * ns * ns..(k + 1) * ns * ns];
            for &(r, c, e) in &pat.hx {
                q[r * ns + c] = hx[e];
                q[c * ns + r] = hx[e];
            }
            for &(r, c, e) in &pat.a {
                self.a[k * ns * ns + r * ns + c] = at[e];
            }
            for &(r, c, e) in &pat.b {
                self.b[k * ns * ni + r * ni + c] = bt[e];
            }
            for (i, &ri) in self.sx.iter().enumerate() {
                self.qv[k * ns + i] = d.h[k * ne + ri];
            }
            for (j, &cj) in self.su.iter().enumerate() {
                self.rv[k * ni + j] = d.g[k * nu + cj];
                self.lo[k * ni + j] = d.lo[k * nu + cj];
                self.hi[k * ni + j] = d.hi[k * nu + cj];
            }
        }
        for &(r, c, e) in &pat.hu {
            self.r[r * ni + c] = d.hu[e];
            self.r[c * ni + r] = d.hu[e];
        }
    }

    /// Solve the group's QP with the data `d`, writing its inputs into `du`
    /// (`(N, nu)`, the group's columns only). A QP the method cannot solve
    /// is an outcome with `ok == false`.
    ///
    /// # Errors
    /// Non-finite data (as the Clarabel groups: `P`, `q`, `A` or `b`).
    pub fn solve(
        &mut self,
        d: &QpData<'_>,
        dims: &StageDims,
        tol: f64,
        max_iter: u32,
        du: &mut [f64],
    ) -> Result<QpOutcome> {
        self.fill(d, dims);
        let blocks = [
            ("P", &self.q),
            ("P", &self.r),
            ("q", &self.qv),
            ("q", &self.rv),
            ("A", &self.a),
            ("A", &self.b),
            ("b", &self.lo),
            ("b", &self.hi),
        ];
        for (what, x) in blocks {
            check_finite(&format!("QP data {what}"), x)?;
        }
        let (nu, ni) = (dims.nu, self.ni);
        if self.zero_is_optimal() {
            // as the Clarabel groups: no linear term and a box around zero, the
            // step stays exactly zero (an idle input channel is seen as idle)
            for k in 0..self.n {
                self.su.iter().for_each(|&c| du[k * nu + c] = 0.0);
            }
            return Ok(QpOutcome::zero());
        }
        let Some((pt, iterations, status)) =
            crate::simd::dispatch!(with_dims!(self, interior_point(tol, max_iter)))
        else {
            return Ok(QpOutcome {
                status: SolverStatus::NumericalError,
                ok: false,
                iterations: 0,
                objective: f64::NAN,
            });
        };
        for k in 0..self.n {
            for (j, &c) in self.su.iter().enumerate() {
                du[k * nu + c] = pt.u[k * ni + j];
            }
        }
        let objective = with_dims!(self, objective(&pt.u));
        let ok = status == SolverStatus::Solved && objective.is_finite();
        Ok(QpOutcome {
            status,
            ok,
            iterations,
            objective: if ok { objective } else { f64::NAN },
        })
    }

    /// No linear term and `lo <= 0 <= hi`: `δu = 0` is the optimum.
    fn zero_is_optimal(&self) -> bool {
        self.rv.iter().chain(&self.qv).all(|&v| v == 0.0)
            && self
                .lo
                .iter()
                .zip(&self.hi)
                .all(|(&l, &h)| l <= 0.0 && h >= 0.0)
    }

    /// The states of the inputs `u` into `self.x` (`x[k]` is `δx_{k+1}`).
    fn states<D: Dims>(&mut self, d: D, u: &[f64]) {
        let (ns, ni) = (d.ns(), d.ni());
        for k in 0..self.n {
            let (prev, cur) = self.x.split_at_mut(k * ns);
            let xk = &mut cur[..ns];
            if k == 0 {
                xk.fill(0.0);
            } else {
                mv(
                    xk,
                    &self.a[k * ns * ns..(k + 1) * ns * ns],
                    &prev[(k - 1) * ns..],
                    ns,
                    ns,
                    0.0,
                );
            }
            mv(
                xk,
                &self.b[k * ns * ni..(k + 1) * ns * ni],
                &u[k * ni..],
                ns,
                ni,
                1.0,
            );
        }
    }

    /// `½ zᵀ P z + qᵀ z` at the inputs `u`.
    fn objective<D: Dims>(&mut self, d: D, u: &[f64]) -> f64 {
        self.states(d, u);
        let (ns, ni) = (d.ns(), d.ni());
        let mut f = 0.0;
        for k in 0..self.n {
            let uk = &u[k * ni..(k + 1) * ni];
            let xk = &self.x[k * ns..(k + 1) * ns];
            let qk = &self.q[k * ns * ns..(k + 1) * ns * ns];
            f += quad(&self.r, uk) + dot(&self.rv[k * ni..], uk);
            f += quad(qk, xk) + dot(&self.qv[k * ns..], xk);
        }
        f
    }

    /// The reduced gradient `∇_u f` into `grad` (one adjoint sweep) and the
    /// node gradients `Q_k x_k + q_k` into `self.qbar`.
    fn gradient<D: Dims>(&mut self, d: D, u: &[f64], grad: &mut [f64]) {
        self.states(d, u);
        let (n, ns, ni) = (self.n, d.ns(), d.ni());
        for k in 0..n {
            let qb = &mut self.qbar[k * ns..(k + 1) * ns];
            qb.copy_from_slice(&self.qv[k * ns..(k + 1) * ns]);
            mv(
                qb,
                &self.q[k * ns * ns..(k + 1) * ns * ns],
                &self.x[k * ns..(k + 1) * ns],
                ns,
                ns,
                1.0,
            );
        }
        self.vs.copy_from_slice(&self.qbar[(n - 1) * ns..]); // λ_N
        for k in (0..n).rev() {
            let gk = &mut grad[k * ni..(k + 1) * ni];
            gk.copy_from_slice(&self.rv[k * ni..(k + 1) * ni]);
            mv(gk, &self.r, &u[k * ni..(k + 1) * ni], ni, ni, 1.0);
            mtv_add(
                gk,
                &self.b[k * ns * ni..(k + 1) * ns * ni],
                &self.vs,
                ns,
                ni,
            );
            if k > 0 {
                self.costate_step(k, ns);
                std::mem::swap(&mut self.vs, &mut self.vs2);
            }
        }
    }

    /// `vs2 = q̄_{k−1} + A_kᵀ vs`: one step of the adjoint (costate) recursion, shared
    /// by the reduced gradient and the LQ step.
    #[inline(always)]
    fn costate_step(&mut self, k: usize, ns: usize) {
        self.vs2.copy_from_slice(&self.qbar[(k - 1) * ns..k * ns]);
        mtv_add(
            &mut self.vs2,
            &self.a[k * ns * ns..(k + 1) * ns * ns],
            &self.vs,
            ns,
            ns,
        );
    }

    /// Factor the LQ problem with `R + diag(dg_k)` at every stage; false if a
    /// `G_k` is not positive definite.
    fn factor<D: Dims>(&mut self, d: D, dg: &[f64]) -> bool {
        let (n, ns, ni) = (self.n, d.ns(), d.ni());
        self.p.copy_from_slice(&self.q[(n - 1) * ns * ns..]);
        for k in (0..n).rev() {
            let a = &self.a[k * ns * ns..(k + 1) * ns * ns];
            let b = &self.b[k * ns * ni..(k + 1) * ns * ni];
            mm(&mut self.pb, &self.p, b, ns, ns, ni);
            let g = &mut self.l[k * ni * ni..(k + 1) * ni * ni];
            g.copy_from_slice(&self.r);
            for i in 0..ni {
                g[i * ni + i] += dg[k * ni + i];
            }
            mtm_add(g, b, &self.pb, ni, ns, ni);
            if !cholesky(g, ni) {
                return false;
            }
            let h = &mut self.hxu[k * ni * ns..(k + 1) * ni * ns];
            h.fill(0.0);
            mtm_add(h, &self.pb, a, ni, ns, ns);
            // K_k = −G⁻¹ H, column by column
            let gain = &mut self.gain[k * ni * ns..(k + 1) * ni * ns];
            let mut buf = [0.0; MAX_INPUTS];
            let col = &mut buf[..ni];
            for j in 0..ns {
                for i in 0..ni {
                    col[i] = -h[i * ns + j];
                }
                chol_solve(g, col, ni);
                for i in 0..ni {
                    gain[i * ns + j] = col[i];
                }
            }
            if k > 0 {
                mm(&mut self.pa, &self.p, a, ns, ns, ns);
                self.pn
                    .copy_from_slice(&self.q[(k - 1) * ns * ns..k * ns * ns]);
                mtm_add(&mut self.pn, a, &self.pa, ns, ns, ns);
                mtm_add(&mut self.pn, h, gain, ns, ni, ns);
                for i in 0..ns {
                    for j in 0..i {
                        let s = 0.5 * (self.pn[i * ns + j] + self.pn[j * ns + i]);
                        self.pn[i * ns + j] = s;
                        self.pn[j * ns + i] = s;
                    }
                }
                std::mem::swap(&mut self.p, &mut self.pn);
            }
        }
        true
    }

    /// The LQ step for the input linear terms `rho` (the node terms are
    /// `self.qbar`) with the last factorization, into `du`.
    fn lq_step<D: Dims>(&mut self, d: D, rho: &[f64], du: &mut [f64]) {
        let (n, ns, ni) = (self.n, d.ns(), d.ni());
        self.vs.copy_from_slice(&self.qbar[(n - 1) * ns..]);
        for k in (0..n).rev() {
            let f = &mut self.ff[k * ni..(k + 1) * ni];
            f.copy_from_slice(&rho[k * ni..(k + 1) * ni]);
            mtv_add(f, &self.b[k * ns * ni..(k + 1) * ns * ni], &self.vs, ns, ni);
            chol_solve(&self.l[k * ni * ni..(k + 1) * ni * ni], f, ni);
            f.iter_mut().for_each(|v| *v = -*v);
            if k > 0 {
                self.costate_step(k, ns);
                mtv_add(
                    &mut self.vs2,
                    &self.hxu[k * ni * ns..(k + 1) * ni * ns],
                    &self.ff[k * ni..(k + 1) * ni],
                    ni,
                    ns,
                );
                std::mem::swap(&mut self.vs, &mut self.vs2);
            }
        }
        self.vs.fill(0.0); // δx_0
        for k in 0..n {
            let uk = &mut du[k * ni..(k + 1) * ni];
            uk.copy_from_slice(&self.ff[k * ni..(k + 1) * ni]);
            mv(
                uk,
                &self.gain[k * ni * ns..(k + 1) * ni * ns],
                &self.vs,
                ni,
                ns,
                1.0,
            );
            mv(
                &mut self.vs2,
                &self.a[k * ns * ns..(k + 1) * ns * ns],
                &self.vs,
                ns,
                ns,
                0.0,
            );
            mv(
                &mut self.vs2,
                &self.b[k * ns * ni..(k + 1) * ns * ni],
                uk,
                ns,
                ni,
                1.0,
            );
            std::mem::swap(&mut self.vs, &mut self.vs2);
        }
    }

    /// The starting point: the unconstrained minimizer (lightly regularized),
    /// slacks at least a hundredth of the box, unit multipliers.
    fn start<D: Dims>(&mut self, d: D) -> Option<Point> {
        let len = self.n * d.ni();
        if !self.factor(d, &vec![1e-8; len]) {
            return None;
        }
        let mut pt = Point::zeros(len);
        let mut grad = vec![0.0; len];
        self.gradient(d, &pt.u, &mut grad);
        let mut u = vec![0.0; len];
        self.lq_step(d, &grad, &mut u);
        for e in 0..len {
            let floor = 1e-2 * (1.0 + (self.hi[e] - self.lo[e]).abs());
            pt.sl[e] = (u[e] - self.lo[e]).max(floor);
            pt.su[e] = (self.hi[e] - u[e]).max(floor);
            pt.zl[e] = 1.0;
            pt.zu[e] = 1.0;
        }
        pt.u = u;
        Some(pt)
    }

    /// Mehrotra's predictor-corrector; `(point, iterations, status)`, or
    /// `None` if a Newton system could not be factored.
    fn interior_point<D: Dims>(
        &mut self,
        d: D,
        tol: f64,
        max_iter: u32,
    ) -> Option<(Point, u32, SolverStatus)> {
        let len = self.n * d.ni();
        let m = (2 * len) as f64;
        let mut pt = self.start(d)?;
        let bound_scale = 1.0
            + self
                .lo
                .iter()
                .chain(&self.hi)
                .fold(0.0_f64, |a, &b| a.max(b.abs()));
        let (mut grad, mut dg, mut rho) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        let (mut rpl, mut rpu) = (vec![0.0; len], vec![0.0; len]);
        let (mut aff, mut dir) = (Point::zeros(len), Point::zeros(len));
        for it in 0..=max_iter {
            self.gradient(d, &pt.u, &mut grad);
            for e in 0..len {
                rpl[e] = pt.sl[e] - pt.u[e] + self.lo[e];
                rpu[e] = pt.su[e] + pt.u[e] - self.hi[e];
            }
            let gap = dot(&pt.sl, &pt.zl) + dot(&pt.su, &pt.zu);
            let mu = gap / m;
            let rd = (0..len)
                .map(|e| (grad[e] - pt.zl[e] + pt.zu[e]).abs())
                .fold(0.0, f64::max);
            let gscale = 1.0 + grad.iter().fold(0.0_f64, |a, &b| a.max(b.abs()));
            let rp = rpl.iter().chain(&rpu).fold(0.0_f64, |a, &b| a.max(b.abs()));
            if rp <= tol * bound_scale && rd <= tol * gscale {
                let f = self.objective(d, &pt.u);
                if gap <= tol * (1.0 + f.abs()) {
                    return Some((pt, it, SolverStatus::Solved));
                }
            }
            if it == max_iter {
                return Some((pt, it, SolverStatus::MaxIterations));
            }
            for e in 0..len {
                dg[e] = pt.zl[e] / pt.sl[e] + pt.zu[e] / pt.su[e];
            }
            if !self.factor(d, &dg) {
                return None;
            }
            // predictor (complementarity target 0), then the corrector
            self.direction(d, &pt, &rpl, &rpu, None, 0.0, &mut rho, &mut aff);
            let a_aff = max_step(&pt, &aff);
            let mu_aff = (0..len)
                .map(|e| {
                    (pt.sl[e] + a_aff * aff.sl[e]) * (pt.zl[e] + a_aff * aff.zl[e])
                        + (pt.su[e] + a_aff * aff.su[e]) * (pt.zu[e] + a_aff * aff.zu[e])
                })
                .sum::<f64>()
                / m;
            let sigma = (mu_aff / mu).powi(3).clamp(0.0, 1.0);
            self.direction(
                d,
                &pt,
                &rpl,
                &rpu,
                Some(&aff),
                sigma * mu,
                &mut rho,
                &mut dir,
            );
            let alpha = (STEP_TO_BOUNDARY * max_step(&pt, &dir)).min(1.0);
            for e in 0..len {
                pt.u[e] += alpha * dir.u[e];
                pt.sl[e] += alpha * dir.sl[e];
                pt.su[e] += alpha * dir.su[e];
                pt.zl[e] += alpha * dir.zl[e];
                pt.zu[e] += alpha * dir.zu[e];
            }
        }
        unreachable!("the loop returns at it == max_iter")
    }

    /// The Newton direction toward complementarity `target` (less the
    /// predictor's second-order term `Δs Δz` when `aff` is given), into `out`.
    ///
    /// With `t = target − s z − Δs_aff Δz_aff`, the LQ's input linear term is
    /// `R u + r − z_l + z_u − c`, `c = (t_l + z_l rp_l)/s_l − (t_u + z_u rp_u)/s_u`
    /// (its states carry `self.qbar`), so its reduced gradient is `rd − c`.
    #[allow(clippy::too_many_arguments)]
    fn direction<D: Dims>(
        &mut self,
        d: D,
        pt: &Point,
        rpl: &[f64],
        rpu: &[f64],
        aff: Option<&Point>,
        target: f64,
        rho: &mut [f64],
        out: &mut Point,
    ) {
        let (n, ni) = (self.n, d.ni());
        let corr = |e: usize| aff.map_or((0.0, 0.0), |a| (a.sl[e] * a.zl[e], a.su[e] * a.zu[e]));
        for k in 0..n {
            let rk = &mut rho[k * ni..(k + 1) * ni];
            rk.copy_from_slice(&self.rv[k * ni..(k + 1) * ni]);
            mv(rk, &self.r, &pt.u[k * ni..(k + 1) * ni], ni, ni, 1.0);
            for j in 0..ni {
                let e = k * ni + j;
                let (cl, cu) = corr(e);
                let tl = target - pt.sl[e] * pt.zl[e] - cl;
                let tu = target - pt.su[e] * pt.zu[e] - cu;
                let c = (tl + pt.zl[e] * rpl[e]) / pt.sl[e] - (tu + pt.zu[e] * rpu[e]) / pt.su[e];
                rk[j] += -pt.zl[e] + pt.zu[e] - c;
            }
        }
        self.lq_step(d, rho, &mut out.u);
        for e in 0..n * ni {
            let (cl, cu) = corr(e);
            let tl = target - pt.sl[e] * pt.zl[e] - cl;
            let tu = target - pt.su[e] * pt.zu[e] - cu;
            out.sl[e] = out.u[e] - rpl[e];
            out.su[e] = -out.u[e] - rpu[e];
            out.zl[e] = (tl - pt.zl[e] * out.sl[e]) / pt.sl[e];
            out.zu[e] = (tu - pt.zu[e] * out.su[e]) / pt.su[e];
        }
    }
}

#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `½ xᵀ M x` for the `n x n` row-major `m`, `n = x.len()`.
#[inline(always)]
fn quad(m: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for i in 0..n {
        s += x[i] * dot(&m[i * n..(i + 1) * n], x);
    }
    0.5 * s
}

/// The largest `α <= 1` keeping every slack and multiplier non-negative.
fn max_step(pt: &Point, d: &Point) -> f64 {
    let mut a = 1.0_f64;
    for (v, dv) in [
        (&pt.sl, &d.sl),
        (&pt.su, &d.su),
        (&pt.zl, &d.zl),
        (&pt.zu, &d.zu),
    ] {
        for (x, dx) in v.iter().zip(dv) {
            if *dx < 0.0 {
                a = a.min(-x / dx);
            }
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::{BlockData, HorizonQp, Patterns, QpSettings};

    /// A reproducible uniform sequence in [-1, 1) (xorshift).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
        fn vec(&mut self, n: usize, scale: f64) -> Vec<f64> {
            (0..n).map(|_| scale * self.next()).collect()
        }
    }

    /// Random stage data: stable-ish dynamics, PSD node Hessians (some
    /// singular), a positive definite input Hessian and boxes around zero.
    fn problem(seed: u64, n: usize, ne: usize, nu: usize, box_scale: f64) -> Vec<Vec<f64>> {
        let mut rng = Rng(seed);
        let mut at = rng.vec(n * ne * ne, 0.1);
        for k in 0..n {
            for i in 0..ne {
                at[k * ne * ne + i * ne + i] += 1.0;
            }
        }
        let bt = rng.vec(n * ne * nu, 0.5);
        let mut hx = vec![0.0; n * ne * ne];
        for k in 0..n {
            let m = rng.vec(ne * ne, 1.0);
            let rank = if k % 3 == 0 { ne / 2 } else { ne }; // some singular Q_k
            for i in 0..ne {
                for j in 0..ne {
                    hx[k * ne * ne + i * ne + j] = (0..rank)
                        .map(|r| m[r * ne + i] * m[r * ne + j])
                        .sum::<f64>();
                }
            }
        }
        let mut hu = vec![0.0; nu * nu];
        let m = rng.vec(nu * nu, 0.1);
        for i in 0..nu {
            for j in 0..nu {
                hu[i * nu + j] = (0..nu).map(|r| m[r * nu + i] * m[r * nu + j]).sum::<f64>();
            }
            hu[i * nu + i] += 0.02;
        }
        let h = rng.vec(n * ne, 2.0);
        let g = rng.vec(n * nu, 1.0);
        let lo: Vec<f64> = (0..n * nu)
            .map(|_| -box_scale * (0.1 + rng.next().abs()))
            .collect();
        let hi: Vec<f64> = (0..n * nu)
            .map(|_| box_scale * (0.1 + rng.next().abs()))
            .collect();
        vec![hx, h, hu, g, at, bt, lo, hi]
    }

    /// Every entry of the group's blocks (upper triangles of the Hessians).
    fn full_pattern(ne: usize, nu: usize, sx: &[usize], su: &[usize]) -> GroupPattern {
        let entries = |ri: &[usize], ci: &[usize], ncols: usize, upper: bool| {
            let mut out = Vec::new();
            for (r, &i) in ri.iter().enumerate() {
                for (c, &j) in ci.iter().enumerate() {
                    if !upper || r <= c {
                        out.push((r, c, i * ncols + j));
                    }
                }
            }
            out
        };
        GroupPattern {
            hx: entries(sx, sx, ne, true),
            hu: entries(su, su, nu, true),
            a: entries(sx, sx, ne, false),
            b: entries(sx, su, nu, false),
        }
    }

    fn data(v: &[Vec<f64>]) -> QpData<'_> {
        QpData {
            hx: &v[0],
            h: &v[1],
            hu: &v[2],
            g: &v[3],
            at: &v[4],
            bt: &v[5],
            lo: &v[6],
            hi: &v[7],
            ko_normals: &[],
            ko_rhs: &[],
            blocks: BlockData::default(),
        }
    }

    #[test]
    fn riccati_matches_clarabel_on_random_box_constrained_groups() {
        for (seed, n, ne, nu, box_scale) in [
            (1, 10, 4, 2, 0.3),
            (2, 40, 6, 3, 0.5),
            (3, 40, 3, 1, 10.0), // bounds inactive
            (4, 25, 2, 2, 0.02), // most bounds active
            (5, 40, 6, 3, 1.0),
            (6, 40, 2, 1, 0.5),
            (7, 30, 12, 6, 0.5),
        ] {
            let dims = StageDims {
                horizon: n,
                ne,
                nu,
                n_keep_out: 0,
            };
            let v = problem(seed, n, ne, nu, box_scale);
            let d = data(&v);
            let full = |r: usize, c: usize| vec![true; r * c];
            let pat = Patterns {
                hx: full(ne, ne),
                hu: full(nu, nu),
                a: full(ne, ne),
                b: full(ne, nu),
                pos: vec![],
            };
            let (sx, su): (Vec<usize>, Vec<usize>) = ((0..ne).collect(), (0..nu).collect());
            let tight = QpSettings {
                tol: 1e-10,
                max_iter: 200,
                ..QpSettings::default()
            };
            let mut clarabel = HorizonQp::new(dims, &pat, &sx, &su, tight).unwrap();
            let mut du_c = vec![0.0; n * nu];
            let oc = clarabel.solve(&d, &mut du_c).unwrap();
            assert!(oc.ok, "{seed}: clarabel {:?}", oc.status);
            let mut ric = RiccatiQp::new(dims, &sx, &su, full_pattern(ne, nu, &sx, &su));
            let mut du_r = vec![0.0; n * nu];
            let or = ric.solve(&d, &dims, 1e-10, 200, &mut du_r).unwrap();
            assert!(
                or.ok,
                "{seed}: riccati {:?} after {}",
                or.status, or.iterations
            );
            let err = du_c
                .iter()
                .zip(&du_r)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-6, "{seed}: |du| differs by {err}");
            let rel = (oc.objective - or.objective).abs() / (1.0 + oc.objective.abs());
            assert!(
                rel < 1e-9,
                "{seed}: objectives {} vs {}",
                oc.objective,
                or.objective
            );
            assert!(or.iterations <= 30, "{seed}: {} iterations", or.iterations);
            for k in 0..n * nu {
                assert!(du_r[k] >= v[6][k] - 1e-9 && du_r[k] <= v[7][k] + 1e-9);
            }
        }
    }

    #[test]
    fn compile_time_and_run_time_block_sizes_give_the_same_iterates() {
        for (seed, ne, nu) in [(11, 2, 1), (12, 6, 3), (13, 12, 6)] {
            let n = 30;
            let dims = StageDims {
                horizon: n,
                ne,
                nu,
                n_keep_out: 0,
            };
            let v = problem(seed, n, ne, nu, 0.3);
            let d = data(&v);
            let (sx, su): (Vec<usize>, Vec<usize>) = ((0..ne).collect(), (0..nu).collect());
            let mut ric = RiccatiQp::new(dims, &sx, &su, full_pattern(ne, nu, &sx, &su));
            ric.fill(&d, &dims);
            let mut other = ric.clone();
            let fixed = with_dims!(ric, interior_point(1e-10, 200)).unwrap();
            let runtime = other
                .interior_point(Runtime { ns: ne, ni: nu }, 1e-10, 200)
                .unwrap();
            assert_eq!(fixed.1, runtime.1, "{seed}: iteration counts");
            let err = fixed
                .0
                .u
                .iter()
                .zip(&runtime.0.u)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err <= 1e-13, "{seed}: iterates differ by {err}");
        }
    }

    #[test]
    fn non_finite_data_is_an_error() {
        let (n, ne, nu) = (5, 2, 1);
        let dims = StageDims {
            horizon: n,
            ne,
            nu,
            n_keep_out: 0,
        };
        let mut v = problem(11, n, ne, nu, 0.3);
        v[7][2] = f64::NAN;
        let (sx, su): (Vec<usize>, Vec<usize>) = ((0..ne).collect(), (0..nu).collect());
        let mut du = vec![0.0; n * nu];
        let err = RiccatiQp::new(dims, &sx, &su, full_pattern(ne, nu, &sx, &su))
            .solve(&data(&v), &dims, 1e-8, 100, &mut du)
            .unwrap_err();
        assert!(
            err.to_string().contains("QP data b must be finite"),
            "{err}"
        );
    }

    #[test]
    fn zero_linear_terms_give_an_exact_zero_step() {
        let (n, ne, nu) = (8, 3, 2);
        let dims = StageDims {
            horizon: n,
            ne,
            nu,
            n_keep_out: 0,
        };
        let mut v = problem(9, n, ne, nu, 0.3);
        v[1].fill(0.0);
        v[3].fill(0.0);
        let (sx, su): (Vec<usize>, Vec<usize>) = ((0..ne).collect(), (0..nu).collect());
        let mut du = vec![1.0; n * nu];
        let out = RiccatiQp::new(dims, &sx, &su, full_pattern(ne, nu, &sx, &su)).solve(
            &data(&v),
            &dims,
            1e-8,
            100,
            &mut du,
        );
        let out = out.unwrap();
        assert!(out.ok && out.iterations == 0 && out.objective == 0.0);
        assert!(du.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn a_group_of_some_inputs_and_states_reads_only_its_entries() {
        // two decoupled copies: the group (sx, su) = ({1, 3}, {1}) of a stage
        // whose other entries are garbage must equal the same problem alone
        let (n, ne, nu) = (12, 4, 2);
        let dims = StageDims {
            horizon: n,
            ne,
            nu,
            n_keep_out: 0,
        };
        let mut v = problem(7, n, ne, nu, 0.4);
        // decouple: states {1, 3} depend only on each other and input 1
        for k in 0..n {
            for i in 0..ne {
                for j in 0..ne {
                    if (i % 2 == 1) != (j % 2 == 1) {
                        v[4][k * ne * ne + i * ne + j] = 0.0;
                        v[0][k * ne * ne + i * ne + j] = 0.0;
                    }
                }
                for j in 0..nu {
                    if (i % 2 == 1) != (j == 1) {
                        v[5][k * ne * nu + i * nu + j] = 0.0;
                    }
                }
            }
        }
        v[2][1] = 0.0;
        v[2][2] = 0.0;
        let d = data(&v);
        let mut du = vec![0.0; n * nu];
        let out = RiccatiQp::new(dims, &[1, 3], &[1], full_pattern(ne, nu, &[1, 3], &[1]))
            .solve(&d, &dims, 1e-10, 100, &mut du)
            .unwrap();
        assert!(out.ok);
        assert!(
            (0..n).all(|k| du[k * nu] == 0.0),
            "the other input is untouched"
        );
        let pat = Patterns {
            hx: (0..ne * ne).map(|e| (e / ne) % 2 == (e % ne) % 2).collect(),
            hu: vec![true, false, false, true],
            a: (0..ne * ne).map(|e| (e / ne) % 2 == (e % ne) % 2).collect(),
            b: (0..ne * nu)
                .map(|e| ((e / nu) % 2 == 1) == (e % nu == 1))
                .collect(),
            pos: vec![],
        };
        let tight = QpSettings {
            tol: 1e-10,
            max_iter: 200,
            ..QpSettings::default()
        };
        let mut c = HorizonQp::new(dims, &pat, &[1, 3], &[1], tight).unwrap();
        let mut du_c = vec![0.0; n * nu];
        assert!(c.solve(&d, &mut du_c).unwrap().ok);
        let err = du
            .iter()
            .zip(&du_c)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "{err}");
    }
}
