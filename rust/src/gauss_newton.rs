//! Gauss-Newton model of the A-criterion information cost: residuals `r(U)` with
//! `Σ r² = J_info` and their exact Jacobian `J_r = ∂r/∂U`, so that `2 J_rᵀ r` is
//! the gradient and `2 J_rᵀ J_r` a positive semi-definite model of the Hessian.
//!
//! ## Residuals
//!
//! With `F̃_i = D F_i D` and the parameters ordered so that the unselected ones
//! (mask false) come first, `F̂_i = Π F̃_i Πᵀ = L_i L_iᵀ` (Cholesky). Then
//! `F̂⁻¹ = L⁻ᵀ L⁻¹`, and since `L⁻¹` is lower triangular the marginal covariance of
//! the selected (trailing) parameters is `Σ_S = (F̂⁻¹)_SS = Z_iᵀ Z_i`, `Z_i` the
//! trailing `|S| x |S|` block of `L_i⁻¹`. Hence
//!
//! ```text
//! tr Σ_S = ‖Z_i‖²_F,     r_i = vech(Z_i)   (|S|(|S|+1)/2 entries, row-major)
//! ```
//!
//! Without a mask, `Z_i = L_i⁻¹` and `r_i = vech(L_i⁻¹)`. The residuals are stacked
//! over the stages that count (`i = 1..N`, or `N` only for the terminal cost).
//!
//! ## Jacobian
//!
//! `dL⁻¹ = −Φ(L⁻¹ dF̂ L⁻ᵀ) L⁻¹` (`Φ`: lower triangle, halved diagonal) is linear in
//! `dF_i`, a map `T_i`; `dF_i = Σ_{k≤i} w_k (dφ_kᵀ M φ_k + φ_kᵀ M dφ_k)`.
//!
//! The derivatives `dφ_k/du_j` (`j < k`) are second derivatives of the RK4 map:
//! per interval, one evaluation of the RK4 step on [`Hyper`] numbers (inner
//! directions `θ`, carrying `φ_k`; outer directions the states and inputs that
//! matter, compressed by column colouring) gives `A_k`, `B_k` and the Jacobian of
//! `φ_{k+1} = A_k φ_k + Θ_k` with respect to `(x_k, u_k)`. A forward tangent
//! recursion then carries all input columns at once, restricted by structure to
//! the states `X` and sensitivity entries that the measured rows of `φ` depend
//! on (RigidBody6 with inertial forces: 3 states and 12 of 52 entries of `φ`),
//! and, by causality, to the columns of the inputs before the stage.

use crate::error::{FimError, Result};
use crate::fisher::{Accumulate, Criterion, InfoSpec};
use crate::hyper::Hyper;
use crate::integrate::rk4;
use crate::model::{Model, MAXN};
use crate::sensitivity::check_horizon;
use nalgebra::SMatrix;
use std::rc::Rc;

/// Residuals, their Jacobian, and the value and gradient they give.
#[derive(Clone, Debug)]
pub struct GaussNewton {
    /// `Σ r²`: the information cost.
    pub value: f64,
    /// `2 J_rᵀ r`, flat `N x nu`.
    pub gradient: Vec<f64>,
    /// `r`, stacked over the stages that count.
    pub residuals: Vec<f64>,
    /// `J_r`, row-major `len(r) x (N nu)`.
    pub jacobian: Vec<f64>,
}

/// What the FIM depends on, found from the structural sparsity of the step.
#[derive(Debug)]
struct Structure {
    /// Tangent states `X` (their `δx` enters the sensitivities that matter).
    xs: Vec<usize>,
    /// Sensitivity entries `(row, parameter)` that matter (rows the measured rows
    /// depend on, structurally non-zero).
    phis: Vec<(usize, usize)>,
    /// Outer lane of each state (`None`: not seeded) and of each input.
    state_lane: [Option<usize>; MAXN],
    input_lane: [usize; MAXN],
    /// Number of outer lanes after colouring.
    lanes: usize,
    /// Tangent recursion `δ' = G δ`: `(destination, source, coefficient)`.
    g_terms: Vec<(usize, usize, Coef)>,
    /// Input block `E`: `(destination, input, coefficient)`.
    e_terms: Vec<(usize, usize, Coef)>,
    /// `(tangent index, measured position q, parameter c)` of the measured entries.
    measured_phis: Vec<(usize, usize, usize)>,
}

/// Where a coefficient of the tangent recursion is read from the step's output.
#[derive(Clone, Copy, Debug)]
enum Coef {
    /// `1` (a cyclic state's column of `A`).
    One,
    /// `y[row].b[lane]`: first derivative.
    B { row: usize, lane: usize },
    /// `y[row].ab[lane][p]`: derivative of the sensitivity `φ[row, p]`.
    Ab { row: usize, p: usize, lane: usize },
}

impl Coef {
    #[inline(always)]
    fn read<const P: usize, const C: usize>(self, y: &[Hyper<P, C>]) -> f64 {
        match self {
            Coef::One => 1.0,
            Coef::B { row, lane } => y[row].b[lane],
            Coef::Ab { row, p, lane } => y[row].ab[lane][p],
        }
    }
}

/// Structural non-zeros of one step: `b` (first derivatives in the outer
/// columns: non-cyclic states, then inputs), `a` (`Θ`, and `φ` propagation),
/// `ab` (mixed), per output row.
struct StepPattern<const P: usize, const CM: usize> {
    b: [[bool; CM]; MAXN],
    a: [[bool; P]; MAXN],
    ab: [[[bool; P]; CM]; MAXN],
}

/// Generic value `i` of a pattern probe.
fn generic(a: f64, b: f64, i: usize) -> f64 {
    a + b * (i as f64 + 1.0).sqrt()
}

/// Outer columns per probe of [`step_pattern`] (the probe's dual width).
const PROBE: usize = 8;

/// Step pattern at two generic points, with `φ` generic on `phi_nz` (or zero),
/// outer seeds on all non-cyclic states and inputs (uncoloured), probed
/// [`PROBE`] outer columns at a time. A model that asks for a dense pattern
/// gets every entry.
fn step_pattern<M: Model, const P: usize, const CM: usize>(
    model: &M,
    dt: f64,
    substeps: usize,
    phi_nz: Option<&[[bool; P]; MAXN]>,
) -> StepPattern<P, CM> {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let noncyclic: Vec<usize> = (0..nx).filter(|i| !model.cyclic().contains(i)).collect();
    let ncol = noncyclic.len() + nu;
    let mut pat = StepPattern {
        b: [[false; CM]; MAXN],
        a: [[false; P]; MAXN],
        ab: [[[false; P]; CM]; MAXN],
    };
    if model.dense_pattern() {
        for i in 0..nx {
            pat.a[i] = [true; P];
            for c in 0..ncol {
                pat.b[i][c] = true;
                pat.ab[i][c] = [true; P];
            }
        }
        return pat;
    }
    for c0 in (0..ncol.max(1)).step_by(PROBE) {
        probe_columns(model, dt, substeps, phi_nz, &noncyclic, c0, &mut pat);
    }
    debug_assert_eq!(np, P);
    pat
}

/// Probe outer columns `c0 .. c0 + PROBE` of [`step_pattern`].
fn probe_columns<M: Model, const P: usize, const CM: usize>(
    model: &M,
    dt: f64,
    substeps: usize,
    phi_nz: Option<&[[bool; P]; MAXN]>,
    noncyclic: &[usize],
    c0: usize,
    pat: &mut StepPattern<P, CM>,
) {
    type H<const P: usize> = Hyper<P, PROBE>;
    let (nx, nu) = (model.nx(), model.nu());
    let ncol = noncyclic.len() + nu;
    let lane = |c: usize| (c >= c0 && c < c0 + PROBE).then(|| c - c0);
    for (s, t) in [(0.37, 0.113), (-0.61, 0.071)] {
        let mut x = [H::<P>::constant(0.0); MAXN];
        for i in 0..nx {
            x[i].re = generic(s, t, i);
            if let Some(nz) = phi_nz {
                for p in 0..P {
                    if nz[i][p] {
                        x[i].a[p] = generic(t, s, 60 + i * P + p);
                    }
                }
            }
        }
        for (c, &i) in noncyclic.iter().enumerate() {
            if let Some(l) = lane(c) {
                x[i].b[l] = 1.0;
            }
        }
        let mut u = [H::<P>::constant(0.0); MAXN];
        for j in 0..nu {
            u[j].re = generic(s, t, 20 + j);
            if let Some(l) = lane(noncyclic.len() + j) {
                u[j].b[l] = 1.0;
            }
        }
        let mut th = [H::<P>::constant(0.0); MAXN];
        for p in 0..P {
            th[p].re = 1.5 + 0.5 * generic(s, t, 40 + p).abs();
            th[p].a[p] = 1.0;
        }
        let mut y = [H::<P>::constant(0.0); MAXN];
        rk4(
            model,
            &x[..nx],
            &u[..nu],
            &th[..P],
            dt,
            substeps,
            &mut y[..nx],
            None,
        );
        for i in 0..nx {
            for p in 0..P {
                pat.a[i][p] |= y[i].a[p] != 0.0;
            }
            for c in c0..ncol.min(c0 + PROBE) {
                let l = c - c0;
                pat.b[i][c] |= y[i].b[l] != 0.0;
                for p in 0..P {
                    pat.ab[i][c][p] |= y[i].ab[l][p] != 0.0;
                }
            }
        }
    }
}

/// Smallest superset of `set` closed under "row `i` of `A` depends on state `l`".
fn closure(set: &mut [bool; MAXN], depends: impl Fn(usize, usize) -> bool, nx: usize) {
    loop {
        let mut grew = false;
        for i in 0..nx {
            if set[i] {
                for l in 0..nx {
                    if !set[l] && depends(i, l) {
                        set[l] = true;
                        grew = true;
                    }
                }
            }
        }
        if !grew {
            return;
        }
    }
}

impl Structure {
    fn of<M: Model, const P: usize, const CM: usize>(model: &M, dt: f64, substeps: usize) -> Self {
        let nx = model.nx();
        let noncyclic: Vec<usize> = (0..nx).filter(|i| !model.cyclic().contains(i)).collect();
        let col = |l: usize| noncyclic.iter().position(|&s| s == l);
        let first = step_pattern::<M, P, CM>(model, dt, substeps, None);
        let a_dep = |i: usize, l: usize| col(l).is_some_and(|c| first.b[i][c]);
        // structurally non-zero entries of φ_k = A φ_{k-1} + Θ
        let mut nz = first.a;
        loop {
            let mut grew = false;
            for i in 0..nx {
                for l in 0..nx {
                    if a_dep(i, l) {
                        for p in 0..P {
                            if nz[l][p] && !nz[i][p] {
                                nz[i][p] = true;
                                grew = true;
                            }
                        }
                    }
                }
            }
            if !grew {
                break;
            }
        }
        let mut rows = [false; MAXN];
        model.measured().iter().for_each(|&i| rows[i] = true);
        closure(&mut rows, a_dep, nx);
        let phis: Vec<(usize, usize)> = (0..nx)
            .flat_map(|i| (0..P).map(move |p| (i, p)))
            .filter(|&(i, p)| rows[i] && nz[i][p])
            .collect();
        // states whose tangent enters those entries (second derivatives), closed
        let full = step_pattern::<M, P, CM>(model, dt, substeps, Some(&nz));
        let mut xset = [false; MAXN];
        for (c, &l) in noncyclic.iter().enumerate() {
            xset[l] = phis.iter().any(|&(i, p)| full.ab[i][c][p]);
        }
        closure(&mut xset, a_dep, nx);
        let xs: Vec<usize> = (0..nx).filter(|&i| xset[i]).collect();
        Self::colour_and_terms::<M, P, CM>(model, &full, &noncyclic, &rows, xs, phis)
    }

    /// Colour the outer columns that are read (states in `R ∪ X`, inputs) and
    /// list the terms of the tangent recursion.
    fn colour_and_terms<M: Model, const P: usize, const CM: usize>(
        model: &M,
        pat: &StepPattern<P, CM>,
        noncyclic: &[usize],
        rows: &[bool; MAXN],
        xs: Vec<usize>,
        phis: Vec<(usize, usize)>,
    ) -> Self {
        let (nx, nu) = (model.nx(), model.nu());
        let nc = noncyclic.len();
        let read_x: Vec<usize> = (0..nx).filter(|&i| rows[i] || xs.contains(&i)).collect();
        // read rows of outer column c: x rows in R ∪ X, sensitivity entries in `phis`
        let read = |c: usize| -> Vec<usize> {
            let xr = read_x.iter().filter(|&&i| pat.b[i][c]).copied();
            let pr = phis
                .iter()
                .filter(|&&(i, p)| pat.ab[i][c][p])
                .map(|&(i, p)| MAXN + i * P + p);
            xr.chain(pr).collect()
        };
        let seeded: Vec<usize> = (0..nc)
            .filter(|&c| read_x.contains(&noncyclic[c]))
            .chain(nc..nc + nu)
            .collect();
        let mut lane_of = [usize::MAX; CM];
        let mut used: Vec<Vec<usize>> = Vec::new();
        for &c in &seeded {
            let r = read(c);
            match used.iter().position(|u| r.iter().all(|i| !u.contains(i))) {
                Some(g) => {
                    lane_of[c] = g;
                    used[g].extend(r);
                }
                None => {
                    lane_of[c] = used.len();
                    used.push(r);
                }
            }
        }
        let mut state_lane = [None; MAXN];
        for (c, &l) in noncyclic.iter().enumerate() {
            if lane_of[c] != usize::MAX {
                state_lane[l] = Some(lane_of[c]);
            }
        }
        let mut input_lane = [0; MAXN];
        input_lane[..nu].copy_from_slice(&lane_of[nc..nc + nu]);
        let nxs = xs.len();
        let tx = |s: usize| xs.iter().position(|&v| v == s);
        let tphi = |i: usize, p: usize| phis.iter().position(|&e| e == (i, p)).map(|t| nxs + t);
        // A[i, l] as a coefficient (None: structural zero)
        let a_coef = |i: usize, l: usize| -> Option<Coef> {
            match noncyclic.iter().position(|&s| s == l) {
                None => (i == l).then_some(Coef::One),
                Some(c) => pat.b[i][c].then(|| Coef::B {
                    row: i,
                    lane: lane_of[c],
                }),
            }
        };
        let mut g_terms = Vec::new();
        for (d, &s) in xs.iter().enumerate() {
            for (t, &l) in xs.iter().enumerate() {
                if let Some(cf) = a_coef(s, l) {
                    g_terms.push((d, t, cf));
                }
            }
        }
        for (e, &(i, p)) in phis.iter().enumerate() {
            let d = nxs + e;
            for (t, &(m, q)) in phis.iter().enumerate() {
                if q == p {
                    if let Some(cf) = a_coef(i, m) {
                        g_terms.push((d, nxs + t, cf));
                    }
                }
            }
            for (t, &s) in xs.iter().enumerate() {
                let c = noncyclic
                    .iter()
                    .position(|&v| v == s)
                    .expect("X is not cyclic");
                if pat.ab[i][c][p] {
                    let lane = lane_of[c];
                    g_terms.push((d, t, Coef::Ab { row: i, p, lane }));
                }
            }
        }
        let mut e_terms = Vec::new();
        for j in 0..nu {
            let (c, lane) = (nc + j, input_lane[j]);
            for &s in &xs {
                if pat.b[s][c] {
                    e_terms.push((tx(s).unwrap(), j, Coef::B { row: s, lane }));
                }
            }
            for &(i, p) in &phis {
                if pat.ab[i][c][p] {
                    e_terms.push((tphi(i, p).unwrap(), j, Coef::Ab { row: i, p, lane }));
                }
            }
        }
        let measured_phis = model
            .measured()
            .iter()
            .enumerate()
            .flat_map(|(q, &i)| (0..P).map(move |p| (q, i, p)))
            .filter_map(|(q, i, p)| tphi(i, p).map(|t| (t, q, p)))
            .collect();
        Self {
            xs,
            phis,
            state_lane,
            input_lane,
            lanes: used.len(),
            g_terms,
            e_terms,
            measured_phis,
        }
    }
}

/// Key of a structure: model type and structure, `dt`, substeps.
type StructureKey = (std::any::TypeId, u64, u64, usize);

thread_local! {
    /// Recently used structures, so that a planner calling every iteration does
    /// not recompute them.
    static STRUCTURES: std::cell::RefCell<Vec<(StructureKey, Rc<Structure>)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

fn cached_structure<M: Model, const P: usize, const CM: usize>(
    model: &M,
    dt: f64,
    substeps: usize,
) -> Rc<Structure> {
    let key = (
        std::any::TypeId::of::<M>(),
        model.structure(),
        dt.to_bits(),
        substeps,
    );
    if let Some(s) = STRUCTURES.with(|c| {
        c.borrow()
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, s)| s.clone())
    }) {
        return s;
    }
    let s = Rc::new(Structure::of::<M, P, CM>(model, dt, substeps));
    STRUCTURES.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() >= 16 {
            c.remove(0);
        }
        c.push((key, s.clone()));
    });
    s
}

/// Index of the symmetric pair `(α, β)`, `α ≤ β`, among `P(P+1)/2`.
#[inline(always)]
fn vech(p: usize, a: usize, b: usize) -> usize {
    let (a, b) = if a <= b { (a, b) } else { (b, a) };
    a * p - a * (a + 1) / 2 + b
}

/// Per-stage residuals `r_i = vech(Z_i)` and the map `T_i: vech(dF_i) → dr_i`.
struct StageResiduals<const P: usize> {
    /// Parameter order: unselected first, then selected.
    perm: [usize; P],
    /// First selected position `s0 = P − |S|`.
    s0: usize,
    /// Scaling `D`.
    d: [f64; P],
}

impl<const P: usize> StageResiduals<P> {
    fn new(spec: &InfoSpec) -> Self {
        let sel = |i: usize| spec.mask.as_ref().is_none_or(|m| m[i]);
        let mut perm = [0; P];
        let order: Vec<usize> = (0..P)
            .filter(|&i| !sel(i))
            .chain((0..P).filter(|&i| sel(i)))
            .collect();
        perm.copy_from_slice(&order);
        let mut d = [1.0; P];
        if let Some(s) = &spec.scale {
            d.copy_from_slice(s);
        }
        Self {
            perm,
            s0: (0..P).filter(|&i| !sel(i)).count(),
            d,
        }
    }

    /// Residuals per stage.
    fn count(&self) -> usize {
        let s = P - self.s0;
        s * (s + 1) / 2
    }

    /// Residual pairs `(a, b)`, `s0 ≤ b ≤ a`, in the permuted order.
    fn pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (self.s0..P).flat_map(move |a| (self.s0..=a).map(move |b| (a, b)))
    }

    /// `r_i` into `r` and `T_i` (row-major `count x P(P+1)/2`) into `t`.
    fn eval(&self, f: &SMatrix<f64, P, P>, r: &mut [f64], t: &mut [f64]) -> Result<()> {
        let (pm, d) = (&self.perm, &self.d);
        let fh = SMatrix::<f64, P, P>::from_fn(|a, b| d[pm[a]] * f[(pm[a], pm[b])] * d[pm[b]]);
        let chol = fh
            .cholesky()
            .ok_or_else(crate::fisher::not_positive_definite)?;
        let x = chol
            .l()
            .solve_lower_triangular(&SMatrix::<f64, P, P>::identity())
            .expect("a Cholesky factor is invertible");
        for (k, (a, b)) in self.pairs().enumerate() {
            r[k] = x[(a, b)];
        }
        let nv = P * (P + 1) / 2;
        let mut inv = [0; P]; // position of each parameter in the permuted order
        for (pos, &i) in pm.iter().enumerate() {
            inv[i] = pos;
        }
        for al in 0..P {
            for be in al..P {
                let e = vech(P, al, be);
                let (pa, pb, s) = (inv[al], inv[be], d[al] * d[be]);
                // W = X dF̂ Xᵀ for dF̂ = s (e_pa e_pbᵀ + e_pb e_paᵀ) (once if pa = pb)
                let w = |a: usize, c: usize| {
                    let v = x[(a, pa)] * x[(c, pb)];
                    if pa == pb {
                        s * v
                    } else {
                        s * (v + x[(a, pb)] * x[(c, pa)])
                    }
                };
                for (k, (a, b)) in self.pairs().enumerate() {
                    let mut acc = 0.0;
                    for c in b..=a {
                        let phi = if c == a { 0.5 * w(a, a) } else { w(a, c) };
                        acc += phi * x[(c, b)];
                    }
                    t[k * nv + e] = -acc;
                }
            }
        }
        Ok(())
    }
}

/// Gauss-Newton residuals of the A-criterion information cost and their exact
/// Jacobian with respect to the inputs (see the module documentation).
/// `P` must equal the model's `nθ` and `CM` its `nx − |CYCLIC| + nu`.
#[allow(clippy::too_many_arguments)]
pub fn info_gauss_newton<M: Model, const P: usize, const CM: usize>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    spec: &InfoSpec,
) -> Result<GaussNewton> {
    assert_eq!(P, model.np(), "inner dimension must be the parameter count");
    assert!(
        CM >= model.nx() - model.cyclic().len() + model.nu(),
        "CM must be at least nx - |cyclic| + nu"
    );
    if spec.criterion != Criterion::A {
        return Err(FimError::value(
            "criterion",
            "'A' (the Gauss-Newton residuals are those of the A-criterion)",
            format!("{:?}", spec.criterion),
        ));
    }
    let n = check_horizon(model, x0, u, theta, dt, substeps)?;
    if spec.weights.len() != n {
        return Err(FimError::shape(
            "weights",
            format!("length N = {n}"),
            spec.weights.len(),
        ));
    }
    let st = cached_structure::<M, P, CM>(model, dt, substeps);
    let args = (model, &*st, x0, u, theta, dt, substeps, spec);
    macro_rules! with_lanes {
        ($c:expr) => {{
            let (model, st, x0, u, theta, dt, substeps, spec) = args;
            crate::simd::dispatch!(gn_impl::<M, P, $c>(
                model, st, x0, u, theta, dt, substeps, spec
            ))
        }};
    }
    match st.lanes {
        0..=2 => with_lanes!(2),
        3..=4 => with_lanes!(4),
        5..=6 => with_lanes!(6),
        7..=8 => with_lanes!(8),
        9..=12 => with_lanes!(12),
        _ => with_lanes!(CM),
    }
}

/// Width of a column block of the tangent recursion (two AVX2 vectors).
const W: usize = 8;

/// A block of `W` input columns of one row.
type Block = [f64; W];

/// `y += c x` on a block (through locals, so that the block is one vector
/// operation rather than eight scalar read-modify-writes).
#[inline(always)]
fn axpy(y: &mut Block, c: f64, x: &Block) {
    let (xv, mut yv) = (*x, *y);
    for i in 0..W {
        yv[i] += c * xv[i];
    }
    *y = yv;
}

/// Column-blocked buffers of the tangent recursion, block `c` holding input
/// columns `c W .. (c+1) W`: the tangents `∂(δx_X, δφ)/∂U` (`nt` rows) and
/// `vech(∂F_i/∂U)` (`P(P+1)/2` rows), so that one block's work stays in L1.
struct Tangents {
    nt: usize,
    nv: usize,
    delta: Vec<Block>,
    df: Vec<Block>,
    scratch: Vec<Block>,
}

/// One stage's coefficients: the tangent map `G_k`, the input block `E_k`
/// (`(row, column, value)`), and `∂ vech(F_{k+1}) / ∂δ` (`(row, e, value)`).
struct StageMaps {
    g: Vec<f64>,
    e: Vec<(usize, usize, f64)>,
    dfc: Vec<(usize, usize, f64)>,
}

impl Tangents {
    /// Advance block `c` through stage `k` (`δ ← G_k δ`, then `E_k` into the
    /// columns of `u_k`), and add the stage's FIM increment to `∂F/∂U`.
    #[inline(always)]
    fn advance(&mut self, st: &Structure, maps: &StageMaps, c: usize) {
        let (nt, nv) = (self.nt, self.nv);
        let blk = &mut self.delta[c * nt..(c + 1) * nt];
        let tmp = &mut self.scratch[..nt];
        tmp.iter_mut().for_each(|b| *b = [0.0; W]);
        for (&(d, s, _), &g) in st.g_terms.iter().zip(&maps.g) {
            axpy(&mut tmp[d], g, &blk[s]);
        }
        for &(d, col, v) in &maps.e {
            if col / W == c {
                tmp[d][col % W] = v;
            }
        }
        blk.copy_from_slice(tmp);
        let df = &mut self.df[c * nv..(c + 1) * nv];
        for &(t, e, v) in &maps.dfc {
            axpy(&mut df[e], v, &blk[t]);
        }
    }
}

/// Columns of the inputs `u_0..u_{k}` in blocks.
#[inline(always)]
fn blocks(cols: usize) -> usize {
    cols.div_ceil(W)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gn_impl<M: Model, const P: usize, const C: usize>(
    model: &M,
    st: &Structure,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    spec: &InfoSpec,
) -> Result<GaussNewton> {
    let (nx, nu) = (model.nx(), model.nu());
    let n = u.len() / nu;
    let ncol = n * nu;
    let nt = st.xs.len() + st.phis.len();
    let nv = P * (P + 1) / 2;
    let res = StageResiduals::<P>::new(spec);
    let nres = res.count();
    let counts = |k: usize| spec.accumulate == Accumulate::Sum || k == n;
    let nrows = nres * (1..=n).filter(|&k| counts(k)).count();
    let mut out = GaussNewton {
        value: 0.0,
        gradient: vec![0.0; ncol],
        residuals: vec![0.0; nrows],
        jacobian: vec![0.0; nrows * ncol],
    };
    let nb = blocks(ncol);
    let mut tan = Tangents {
        nt,
        nv,
        delta: vec![[0.0; W]; nb * nt],
        df: vec![[0.0; W]; nb * nv],
        scratch: vec![[0.0; W]; nt],
    };
    let mut maps = StageMaps {
        g: vec![0.0; st.g_terms.len()],
        e: Vec::with_capacity(st.e_terms.len()),
        dfc: Vec::with_capacity(st.measured_phis.len() * P),
    };
    let mut grad = vec![[0.0; W]; nb];
    let mut tmat = vec![0.0; nres * nv];
    let zero = Hyper::<P, C>::constant(0.0);
    let mut th = [zero; MAXN];
    for p in 0..P {
        th[p] = Hyper::constant(theta[p]);
        th[p].a[p] = 1.0;
    }
    let (mut xh, mut uh, mut yh) = ([zero; MAXN], [zero; MAXN], [zero; MAXN]);
    for i in 0..nx {
        xh[i] = Hyper::constant(x0[i]);
    }
    let mut traj = x0.to_vec();
    let mut f = SMatrix::<f64, P, P>::from_fn(|i, j| spec.prior[(i, j)]);
    let mut phi = [0.0; MAXN * MAXN];
    let mut row = 0;
    for k in 0..n {
        for i in 0..nx {
            xh[i].b = [0.0; C];
            xh[i].ab = [[0.0; P]; C];
            if let Some(l) = st.state_lane[i] {
                xh[i].b[l] = 1.0;
            }
        }
        for j in 0..nu {
            uh[j] = Hyper::constant(u[k * nu + j]);
            uh[j].b[st.input_lane[j]] = 1.0;
        }
        rk4(
            model,
            &xh[..nx],
            &uh[..nu],
            &th[..P],
            dt,
            substeps,
            &mut yh[..nx],
            None,
        );
        traj.extend(yh[..nx].iter().map(|y| y.re));
        if yh[..nx].iter().any(|y| !y.re.is_finite()) {
            crate::integrate::check_trajectory(&traj, nx)?;
        }
        for i in 0..nx {
            xh[i] = Hyper::constant(yh[i].re);
            xh[i].a = yh[i].a;
            phi[i * P..(i + 1) * P].copy_from_slice(&yh[i].a);
        }
        // F_{k+1}, and the stage's maps: G_k, E_k, and ∂ vech(w φᵀMφ)/∂δφ
        let w = spec.weights[k];
        spec.add_increment(&phi[..nx * P], P, w, f.as_mut_slice());
        let y = &yh[..nx];
        for (g, &(_, _, cf)) in maps.g.iter_mut().zip(&st.g_terms) {
            *g = cf.read(y);
        }
        maps.e.clear();
        maps.e.extend(
            st.e_terms
                .iter()
                .map(|&(d, j, cf)| (d, k * nu + j, cf.read(y))),
        );
        let mut s = [0.0; crate::fisher::MAXMP];
        spec.weighted_rows(&phi[..nx * P], P, &mut s);
        maps.dfc.clear();
        for &(t, q, c) in &st.measured_phis {
            for e in 0..P {
                let v = w * s[q * P + e] * if e == c { 2.0 } else { 1.0 };
                maps.dfc.push((t, vech(P, c, e), v));
            }
        }
        let cols = (k + 1) * nu;
        let stage_counts = counts(k + 1);
        if stage_counts {
            res.eval(&f, &mut out.residuals[row..row + nres], &mut tmat)?;
        }
        for c in 0..blocks(cols) {
            tan.advance(st, &maps, c);
            if stage_counts {
                let df = &tan.df[c * nv..(c + 1) * nv];
                let width = W.min(cols - c * W);
                for r in 0..nres {
                    let mut v = [0.0; W];
                    for e in 0..nv {
                        axpy(&mut v, tmat[r * nv + e], &df[e]);
                    }
                    axpy(&mut grad[c], 2.0 * out.residuals[row + r], &v);
                    let at = (row + r) * ncol + c * W;
                    out.jacobian[at..at + width].copy_from_slice(&v[..width]);
                }
            }
        }
        if stage_counts {
            row += nres;
        }
    }
    out.value = out.residuals.iter().map(|r| r * r).sum();
    if !out.value.is_finite() {
        return Err(FimError::numerical(
            "information cost",
            format!("value is {}", out.value),
        ));
    }
    for (c, g) in out.gradient.chunks_mut(W).enumerate() {
        g.copy_from_slice(&grad[c][..g.len()]);
    }
    Ok(out)
}
