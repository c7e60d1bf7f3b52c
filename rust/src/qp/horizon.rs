//! One decoupled group of error states and inputs of the SQP subproblem.
//!
//! Variables `z = [δu_0, δx_1, δu_1, δx_2, …, δu_{N-1}, δx_N]`
//! (stage-interleaved, `δx_0 = 0`), restricted to the group's error-state
//! indices `sx` and input indices `su`:
//!
//! ```text
//! minimize   Σ_k ½ δx_kᵀ H_k δx_k + h_kᵀ δx_k + ½ δu_kᵀ H_u δu_k + g_kᵀ δu_k
//! subject to δx_{k+1} = Ã_k δx_k + B̃_k δu_k
//!            lo_k <= δu_k <= hi_k
//!            −n_{s,k}ᵀ δr_k <= d_{s,k}        (linearized keep-out s, k = 1..N)
//! ```
//!
//! with the optional [`Blocks`] (lifted low-rank input Hessian, rate limits,
//! soft state bounds) appended after these variables and rows.
//!
//! The triplets of `P` and `A` are generated once, in a fixed order; every
//! solve writes the values in the same order straight into the CSC arrays.

use super::data::{check_indices, Blocks, Patterns, QpData, StageDims};
use super::pattern::{CscPattern, Scatter};
use super::riccati::{GroupPattern, RiccatiQp};
use super::solver::{FixedQp, QpOutcome, QpSettings, QpSolver};
use crate::error::Result;

/// Entries of a pattern restricted to rows `ri` and columns `ci`: local
/// `(row, col)` pairs and the flat index into the full row-major matrix.
fn sub_pattern(
    pat: &[bool],
    ncols: usize,
    ri: &[usize],
    ci: &[usize],
    upper: bool,
) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for (r, &i) in ri.iter().enumerate() {
        for (c, &j) in ci.iter().enumerate() {
            if pat[i * ncols + j] && (!upper || r <= c) {
                out.push((r, c, i * ncols + j));
            }
        }
    }
    out
}

/// A pattern with its diagonal set (every variable gets a `P` entry).
fn with_diagonal(pat: &[bool], n: usize) -> Vec<bool> {
    let mut p = pat.to_vec();
    (0..n).for_each(|i| p[i * n + i] = true);
    p
}

/// The SQP subproblem of one group, built once and updated in place.
pub struct HorizonQp {
    dims: StageDims,
    sx: Vec<usize>,
    su: Vec<usize>,
    /// Flat indices of the group's entries in `H_k`, `H_u`, `Ã_k`, `B̃_k`.
    hx: Vec<usize>,
    hu: Vec<usize>,
    a: Vec<usize>,
    b: Vec<usize>,
    /// Full error-state indices of the group's position states.
    pos: Vec<usize>,
    n_keep_out: usize,
    /// Rank of the lifted input Hessian (0: none).
    lift_rank: usize,
    rate_limits: bool,
    /// Full error-state indices of the group's soft-bounded states (in `sx`
    /// order).
    soft: Vec<usize>,
    qp: FixedQp,
    /// The Riccati solver, when the settings ask for it and the group's only
    /// inequalities are its input bounds.
    riccati: Option<RiccatiQp>,
    settings: QpSettings,
}

impl HorizonQp {
    /// The group `(sx, su)` of a stage of size `dims` and structure `pat`.
    /// The keep-out rows are dropped when the group holds no position state.
    ///
    /// # Errors
    /// Bad patterns or indices (out of range, repeated).
    pub fn new(
        dims: StageDims,
        pat: &Patterns,
        sx: &[usize],
        su: &[usize],
        settings: QpSettings,
    ) -> Result<Self> {
        Self::with_blocks(dims, pat, sx, su, settings, &Blocks::default())
    }

    /// As [`HorizonQp::new`], with the optional `blocks`; the soft rows are
    /// those of the soft indices in `sx`.
    ///
    /// # Errors
    /// Bad patterns or indices (out of range, repeated).
    pub fn with_blocks(
        dims: StageDims,
        pat: &Patterns,
        sx: &[usize],
        su: &[usize],
        settings: QpSettings,
        blocks: &Blocks,
    ) -> Result<Self> {
        pat.check(&dims)?;
        blocks.check(&dims)?;
        check_indices("sx", sx, dims.ne)?;
        check_indices("su", su, dims.nu)?;
        let (ne, nu) = (dims.ne, dims.nu);
        let hx = sub_pattern(&with_diagonal(&pat.hx, ne), ne, sx, sx, true);
        let hu = sub_pattern(&with_diagonal(&pat.hu, nu), nu, su, su, true);
        let a = sub_pattern(&pat.a, ne, sx, sx, false);
        let b = sub_pattern(&pat.b, nu, sx, su, false);
        let pos_local: Vec<usize> = (0..sx.len())
            .filter(|&i| pat.pos.contains(&sx[i]))
            .collect();
        let n_keep_out = if pos_local.is_empty() {
            0
        } else {
            dims.n_keep_out
        };
        let soft_local: Vec<usize> = (0..sx.len())
            .filter(|&i| blocks.soft.contains(&sx[i]))
            .collect();
        let layout = Layout {
            n: dims.horizon,
            ns: sx.len(),
            ni: su.len(),
            n_keep_out,
            r: blocks.lift_rank,
            rate: blocks.rate_limits,
            soft_local: soft_local.clone(),
        };
        let p_pat = layout.p_pattern(&hx, &hu)?;
        let a_pat = layout.a_pattern(&a, &b, &pos_local)?;
        debug_assert_eq!(a_pat.n, layout.nv());
        let qp = FixedQp::new(p_pat, a_pat, layout.n_eq(), layout.n_in(), settings)?;
        let bounds_only = n_keep_out == 0 && blocks.is_empty();
        let riccati = (settings.solver == QpSolver::Riccati && bounds_only).then(|| {
            let pattern = GroupPattern {
                hx: hx.clone(),
                hu: hu.clone(),
                a: a.clone(),
                b: b.clone(),
            };
            RiccatiQp::new(dims, sx, su, pattern)
        });
        let flat = |v: &[(usize, usize, usize)]| v.iter().map(|e| e.2).collect();
        Ok(Self {
            dims,
            sx: sx.to_vec(),
            su: su.to_vec(),
            hx: flat(&hx),
            hu: flat(&hu),
            a: flat(&a),
            b: flat(&b),
            pos: pos_local.iter().map(|&i| sx[i]).collect(),
            n_keep_out,
            lift_rank: blocks.lift_rank,
            rate_limits: blocks.rate_limits,
            soft: soft_local.iter().map(|&i| sx[i]).collect(),
            qp,
            riccati,
            settings,
        })
    }

    /// The group's error-state indices.
    pub fn sx(&self) -> &[usize] {
        &self.sx
    }

    /// The group's input indices.
    pub fn su(&self) -> &[usize] {
        &self.su
    }

    /// Number of QP variables.
    pub fn n_variables(&self) -> usize {
        self.qp.n()
    }

    /// Number of QP constraint rows.
    pub fn n_constraints(&self) -> usize {
        self.qp.m()
    }

    /// Solve with the data of one SQP iteration (checked by the caller
    /// against the stage's dimensions) and write the group's input steps
    /// into their entries of `du` (`(N, nu)`, row-major; left as they are
    /// when the QP fails).
    ///
    /// When `q = 0` and `b >= 0`, `z = 0` is feasible and optimal (`P` is
    /// positive semi-definite): the QP is not solved and the steps are
    /// exactly zero.
    ///
    /// # Errors
    /// Non-finite data or a Clarabel setup/update failure.
    pub fn solve(&mut self, d: &QpData<'_>, du: &mut [f64]) -> Result<QpOutcome> {
        if let Some(ric) = &mut self.riccati {
            let s = self.settings;
            return ric.solve(d, &self.dims, s.tol, s.max_iter, du);
        }
        self.fill(d);
        let v = self.qp.values();
        let zero = v.q.iter().all(|&x| x == 0.0) && v.b[self.n_eq()..].iter().all(|&x| x >= 0.0);
        let out = if zero {
            QpOutcome::zero()
        } else {
            self.qp.solve()?
        };
        if out.ok {
            let (nb, nu) = (self.su.len() + self.sx.len(), self.dims.nu);
            let x = self.qp.x();
            for k in 0..self.dims.horizon {
                for (j, &c) in self.su.iter().enumerate() {
                    du[k * nu + c] = if zero { 0.0 } else { x[k * nb + j] };
                }
            }
        }
        Ok(out)
    }

    /// Number of soft-bounded error states of the group.
    pub fn n_soft(&self) -> usize {
        self.soft.len()
    }

    fn n_eq(&self) -> usize {
        self.dims.horizon * self.sx.len() + self.lift_rank
    }

    /// Write `P`, `q`, `A`, `b` in the triplet order of [`Layout`].
    fn fill(&mut self, d: &QpData<'_>) {
        let StageDims {
            horizon: n, ne, nu, ..
        } = self.dims;
        let (ns, ni) = (self.sx.len(), self.su.len());
        let (pp, pa, v) = self.qp.values_mut();
        let mut w = pp.scatter(&mut v.p);
        for k in 0..n {
            push_all(&mut w, &d.hx[k * ne * ne..], &self.hx, 1.0);
        }
        for _ in 0..n {
            push_all(&mut w, d.hu, &self.hu, 1.0);
        }
        let r = self.lift_rank;
        (0..r).for_each(|_| w.push(1.0));
        debug_assert_eq!(w.written(), pp.nnz());
        let nsb = self.soft.len();
        let bd = &d.blocks;
        for k in 0..n {
            let qk = &mut v.q[k * (ni + ns)..(k + 1) * (ni + ns)];
            for (j, &c) in self.su.iter().enumerate() {
                qk[j] = d.g[k * nu + c];
            }
            for (i, &r) in self.sx.iter().enumerate() {
                qk[ni + i] = d.h[k * ne + r];
            }
        }
        let (q_w, q_s) = v.q[n * (ni + ns)..].split_at_mut(r);
        q_w.fill(0.0);
        for k in 0..n {
            for (j, &c) in self.soft.iter().enumerate() {
                q_s[k * nsb + j] = bd.soft_weight[c];
            }
        }
        let mut w = pa.scatter(&mut v.a);
        (0..n * ns).for_each(|_| w.push(1.0));
        for k in 1..n {
            push_all(&mut w, &d.at[k * ne * ne..], &self.a, -1.0);
        }
        for k in 0..n {
            push_all(&mut w, &d.bt[k * ne * nu..], &self.b, -1.0);
        }
        if r > 0 {
            (0..r).for_each(|_| w.push(1.0));
            for j in 0..r {
                for k in 0..n {
                    for &c in &self.su {
                        // an absent lift is zero (as −0.0, the negated zero)
                        let l = bd.lift.get((k * nu + c) * r + j).copied().unwrap_or(0.0);
                        w.push(-l);
                    }
                }
            }
        }
        (0..n * ni).for_each(|_| w.push(1.0));
        (0..n * ni).for_each(|_| w.push(-1.0));
        for s in 0..self.n_keep_out {
            for k in 0..n {
                let nrm = &d.ko_normals[(s * n + k) * ne..];
                self.pos.iter().for_each(|&p| w.push(-nrm[p]));
            }
        }
        if self.rate_limits {
            for sign in [1.0, -1.0] {
                (0..n * ni).for_each(|_| w.push(sign));
                (0..(n - 1) * ni).for_each(|_| w.push(-sign));
            }
        }
        if nsb > 0 {
            (0..n * nsb).for_each(|_| w.push(1.0));
            (0..4 * n * nsb).for_each(|_| w.push(-1.0));
        }
        debug_assert_eq!(w.written(), pa.nnz());
        let (b_eq, rest) = v.b.split_at_mut(n * ns + r);
        b_eq.fill(0.0);
        let (b_hi, rest) = rest.split_at_mut(n * ni);
        let (b_lo, rest) = rest.split_at_mut(n * ni);
        let (b_ko, rest) = rest.split_at_mut(self.n_keep_out * n);
        let su = &self.su;
        let by_input = |dst: &mut [f64], src: &[f64], sign: f64| {
            for k in 0..n {
                for (j, &c) in su.iter().enumerate() {
                    dst[k * ni + j] = sign * src[k * nu + c];
                }
            }
        };
        by_input(b_hi, d.hi, 1.0);
        by_input(b_lo, d.lo, -1.0);
        b_ko.copy_from_slice(&d.ko_rhs[..self.n_keep_out * n]);
        let rest = if self.rate_limits {
            let (r_hi, rest) = rest.split_at_mut(n * ni);
            let (r_lo, rest) = rest.split_at_mut(n * ni);
            by_input(r_hi, bd.rate_hi, 1.0);
            by_input(r_lo, bd.rate_lo, -1.0);
            rest
        } else {
            rest
        };
        if nsb > 0 {
            let (s_hi, rest) = rest.split_at_mut(n * nsb);
            let (s_lo, s_zero) = rest.split_at_mut(n * nsb);
            for k in 0..n {
                for (j, &c) in self.soft.iter().enumerate() {
                    s_hi[k * nsb + j] = bd.soft_hi[k * ne + c];
                    s_lo[k * nsb + j] = -bd.soft_lo[k * ne + c];
                }
            }
            s_zero.fill(0.0);
        } else {
            debug_assert!(rest.is_empty());
        }
    }
}

/// Push `sign * m[e]` for every flat index `e` of `entries`.
#[inline]
fn push_all(w: &mut Scatter<'_>, m: &[f64], entries: &[usize], sign: f64) {
    entries.iter().for_each(|&e| w.push(sign * m[e]));
}

/// Variable and row numbering of a group: stage `k` holds `δu_k` at
/// `k nb .. k nb + ni` and `δx_{k+1}` after it, then come the `r` lifted
/// variables `w` and the `N nsb` slacks (stage-major); rows are the dynamics
/// (`ns` per stage), the `r` lifted rows, the upper and lower input bounds,
/// the keep-out rows (`N` per sphere), the upper and lower rate rows, then
/// the three soft blocks (upper, lower, slack sign).
struct Layout {
    n: usize,
    ns: usize,
    ni: usize,
    n_keep_out: usize,
    r: usize,
    rate: bool,
    /// Local indices (in `sx`) of the soft-bounded states.
    soft_local: Vec<usize>,
}

impl Layout {
    fn nsb(&self) -> usize {
        self.soft_local.len()
    }
    /// Number of variables.
    fn nv(&self) -> usize {
        self.n * self.nb() + self.r + self.n * self.nsb()
    }
    fn wcol(&self, j: usize) -> usize {
        self.n * self.nb() + j
    }
    fn scol(&self, k: usize, j: usize) -> usize {
        self.n * self.nb() + self.r + k * self.nsb() + j
    }

    fn nb(&self) -> usize {
        self.ns + self.ni
    }
    fn uoff(&self, k: usize) -> usize {
        k * self.nb()
    }
    fn xoff(&self, k: usize) -> usize {
        k * self.nb() + self.ni
    }
    fn n_eq(&self) -> usize {
        self.n * self.ns + self.r
    }
    /// Inequality rows before the rate rows.
    fn n_in_base(&self) -> usize {
        2 * self.n * self.ni + self.n_keep_out * self.n
    }
    fn n_rate(&self) -> usize {
        if self.rate {
            2 * self.n * self.ni
        } else {
            0
        }
    }
    fn n_in(&self) -> usize {
        self.n_in_base() + self.n_rate() + 3 * self.n * self.nsb()
    }

    /// `H_k` on `δx_{k+1}` for every stage, then `H_u` on every `δu_k`.
    fn p_pattern(
        &self,
        hx: &[(usize, usize, usize)],
        hu: &[(usize, usize, usize)],
    ) -> Result<CscPattern> {
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        for k in 0..self.n {
            for &(r, c, _) in hx {
                rows.push(self.xoff(k) + r);
                cols.push(self.xoff(k) + c);
            }
        }
        for k in 0..self.n {
            for &(r, c, _) in hu {
                rows.push(self.uoff(k) + r);
                cols.push(self.uoff(k) + c);
            }
        }
        for j in 0..self.r {
            rows.push(self.wcol(j));
            cols.push(self.wcol(j));
        }
        let nv = self.nv();
        CscPattern::from_triplets(nv, nv, &rows, &cols)
    }

    /// Identity of `δx_{k+1}`, `−Ã_k` (k >= 1), `−B̃_k`, the lifted rows
    /// (`w`, then `−L` row by row), the two bound blocks, the keep-out
    /// normals on the position states, the two rate blocks (`δu_k`, then
    /// `δu_{k−1}`) and the three soft blocks (`δx`, then `s`).
    fn a_pattern(
        &self,
        a: &[(usize, usize, usize)],
        b: &[(usize, usize, usize)],
        pos_local: &[usize],
    ) -> Result<CscPattern> {
        let (n, ns, ni) = (self.n, self.ns, self.ni);
        let (mut rows, mut cols) = (Vec::new(), Vec::new());
        let mut add = |r: usize, c: usize| {
            rows.push(r);
            cols.push(c);
        };
        for k in 0..n {
            (0..ns).for_each(|i| add(k * ns + i, self.xoff(k) + i));
        }
        for k in 1..n {
            a.iter()
                .for_each(|&(r, c, _)| add(k * ns + r, self.xoff(k - 1) + c));
        }
        for k in 0..n {
            b.iter()
                .for_each(|&(r, c, _)| add(k * ns + r, self.uoff(k) + c));
        }
        (0..self.r).for_each(|j| add(n * ns + j, self.wcol(j)));
        for j in 0..self.r {
            for k in 0..n {
                (0..ni).for_each(|i| add(n * ns + j, self.uoff(k) + i));
            }
        }
        for block in 0..2 {
            let r0 = self.n_eq() + block * n * ni;
            for k in 0..n {
                (0..ni).for_each(|j| add(r0 + k * ni + j, self.uoff(k) + j));
            }
        }
        let ko0 = self.n_eq() + 2 * n * ni;
        for s in 0..self.n_keep_out {
            for k in 0..n {
                pos_local
                    .iter()
                    .for_each(|&p| add(ko0 + s * n + k, self.xoff(k) + p));
            }
        }
        if self.rate {
            for sign in 0..2 {
                let r0 = self.n_eq() + self.n_in_base() + sign * n * ni;
                for k in 0..n {
                    (0..ni).for_each(|i| add(r0 + k * ni + i, self.uoff(k) + i));
                }
                for k in 1..n {
                    (0..ni).for_each(|i| add(r0 + k * ni + i, self.uoff(k - 1) + i));
                }
            }
        }
        let nsb = self.nsb();
        let s0 = self.n_eq() + self.n_in_base() + self.n_rate();
        for block in 0..3 {
            let r0 = s0 + block * n * nsb;
            if block < 2 {
                for k in 0..n {
                    for (j, &p) in self.soft_local.iter().enumerate() {
                        add(r0 + k * nsb + j, self.xoff(k) + p);
                    }
                }
            }
            for k in 0..n {
                (0..nsb).for_each(|j| add(r0 + k * nsb + j, self.scol(k, j)));
            }
        }
        CscPattern::from_triplets(self.n_eq() + self.n_in(), self.nv(), &rows, &cols)
    }
}
