//! Rollout with the exact derivatives of the discrete RK4 map.
//!
//! For each interval `k` the RK4 step is evaluated once on dual numbers seeded
//! in the `nx + nu + nθ` directions (less the cyclic states, and compressed by
//! column colouring), which gives `A_k = ∂x_{k+1}/∂x_k`, `B_k = ∂x_{k+1}/∂u_k`
//! and `Θ_k = ∂x_{k+1}/∂θ` exactly (internal numerical differentiation). The parameter sensitivities follow the discrete form of
//! the paper's sensitivity equation `φ' = f_x φ + f_θ`:
//! `φ_{k+1} = A_k φ_k + Θ_k`, `φ_0 = 0`.
//!
//! Inside a horizon the quaternion is *not* re-normalized, so the returned
//! derivatives are those of exactly the map that produced `x`.

use crate::error::{FimError, Result};
use crate::integrate::{
    check_dt, prepare_theta, rk4, rk4_fixed, rk4_in, rk4_interruptible, RK4_WORK,
};
use crate::interrupt::Poll;
use crate::jet::Jet;
use crate::model::{Model, MAXN, MAXP, MAX_PREPARED};

/// A trajectory with its discrete derivatives. Arrays are flat, row-major.
#[derive(Clone, Debug)]
pub struct Rollout {
    pub n: usize,
    pub nx: usize,
    pub nu: usize,
    pub np: usize,
    /// `(N+1, nx)` states.
    pub x: Vec<f64>,
    /// `(N, nx, nx)` state Jacobians.
    pub a: Vec<f64>,
    /// `(N, nx, nu)` input Jacobians.
    pub b: Vec<f64>,
    /// `(N, nx, nθ)` one-interval parameter Jacobians.
    pub theta_jac: Vec<f64>,
    /// `(N+1, nx, nθ)` sensitivities `∂x_k/∂θ` from `x_0`.
    pub phi: Vec<f64>,
}

impl Rollout {
    /// A rollout of `n` intervals that starts at `x0`, every other entry zero.
    fn from_start(x0: &[f64], n: usize, nu: usize, np: usize) -> Self {
        let nx = x0.len();
        let mut x = vec![0.0; (n + 1) * nx];
        x[..nx].copy_from_slice(x0);
        Self {
            n,
            nx,
            nu,
            np,
            x,
            a: vec![0.0; n * nx * nx],
            b: vec![0.0; n * nx * nu],
            theta_jac: vec![0.0; n * nx * np],
            phi: vec![0.0; (n + 1) * nx * np],
        }
    }
}

/// Validate `x0`, `U` (flat, `N x nu`), `θ`, `dt`; returns `N`.
pub fn check_horizon<M: Model>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<usize> {
    model.check_state("x0", x0)?;
    model.check_theta(theta)?;
    check_dt(dt, substeps)?;
    let nu = model.nu();
    if u.len() % nu != 0 || u.is_empty() {
        return Err(FimError::shape(
            "U",
            format!("shape (N, {nu}) with N >= 1"),
            format!("{} values", u.len()),
        ));
    }
    crate::error::check_finite("U", u)?;
    Ok(u.len() / nu)
}

/// Plain RK4 propagation over a horizon (no derivatives, no re-normalization):
/// `(N+1) * nx` states.
pub fn propagate<M: Model>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<Vec<f64>> {
    let n = check_horizon(model, x0, u, theta, dt, substeps)?;
    let (nx, nu) = (model.nx(), model.nu());
    let mut x = vec![0.0; (n + 1) * nx];
    x[..nx].copy_from_slice(x0);
    let mut poll = Poll::new();
    for k in 0..n {
        let (head, tail) = x.split_at_mut((k + 1) * nx);
        rk4_interruptible(
            model,
            &head[k * nx..],
            &u[k * nu..(k + 1) * nu],
            theta,
            dt,
            substeps,
            &mut tail[..nx],
            &mut poll,
        )?;
    }
    crate::integrate::check_trajectory(&x, nx)?;
    Ok(x)
}

/// Number of seeded columns of the one-interval Jacobian `[A B Θ]`:
/// `nx − |cyclic| + nu + nθ`.
pub fn seeded_columns<M: Model>(model: &M) -> usize {
    model.nx() - model.cyclic().len() + model.nu() + model.np()
}

/// Seeded columns of the one-interval Jacobian `[A B Θ]`: the non-cyclic states,
/// then the inputs, then the parameters (`D` in all).
struct Columns {
    /// Column of each state (`None`: cyclic, its column of `A` is a unit vector).
    state: [Option<usize>; MAXN],
    /// First input column, first parameter column.
    du: usize,
    dp: usize,
}

impl Columns {
    fn of<M: Model>(model: &M) -> Self {
        let mut state = [None; MAXN];
        let mut next = 0;
        for (i, s) in state.iter_mut().enumerate().take(model.nx()) {
            if !model.cyclic().contains(&i) {
                *s = Some(next);
                next += 1;
            }
        }
        Self {
            state,
            du: next,
            dp: next + model.nu(),
        }
    }
}

/// Structural sparsity of `[A B Θ]` (seeded columns): union of the patterns at
/// two generic points, so that no structural non-zero is missed by accident.
fn pattern<M: Model, const D: usize>(model: &M, dt: f64, substeps: usize) -> [[bool; D]; MAXN] {
    let cols = Columns::of(model);
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let mut pat = [[false; D]; MAXN];
    if model.dense_pattern() {
        for row in pat.iter_mut().take(nx) {
            row[..cols.dp + np].iter_mut().for_each(|p| *p = true);
        }
        return pat;
    }
    for (a, b) in [(0.37, 0.113), (-0.61, 0.071)] {
        let v = |i: usize| a + b * (i as f64 + 1.0).sqrt();
        let mut x = [Jet::<D>::constant(0.0); MAXN];
        for i in 0..nx {
            x[i] = cols.state[i].map_or(Jet::constant(v(i)), |c| Jet::variable(v(i), c));
        }
        let u: Vec<Jet<D>> = (0..nu)
            .map(|j| Jet::variable(v(20 + j), cols.du + j))
            .collect();
        let th: Vec<Jet<D>> = (0..np)
            .map(|l| Jet::variable(1.5 + 0.5 * v(40 + l).abs(), cols.dp + l))
            .collect();
        let mut y = [Jet::<D>::constant(0.0); MAXN];
        rk4(model, &x[..nx], &u, &th, dt, substeps, &mut y[..nx], None);
        for i in 0..nx {
            for c in 0..D {
                pat[i][c] |= y[i].eps[c] != 0.0;
            }
        }
    }
    pat
}

/// Greedy column colouring (Curtis, Powell, Reid): columns whose non-zero rows
/// are disjoint share one dual lane. Returns each column's lane and the count.
fn colouring<const D: usize>(pat: &[[bool; D]; MAXN], nx: usize) -> ([usize; D], usize) {
    let mut lane = [0; D];
    let mut used: Vec<[bool; MAXN]> = Vec::new();
    for c in 0..D {
        let rows: Vec<usize> = (0..nx).filter(|&i| pat[i][c]).collect();
        match used.iter().position(|u| rows.iter().all(|&i| !u[i])) {
            Some(g) => {
                lane[c] = g;
                rows.iter().for_each(|&i| used[g][i] = true);
            }
            None => {
                let mut u = [false; MAXN];
                rows.iter().for_each(|&i| u[i] = true);
                lane[c] = used.len();
                used.push(u);
            }
        }
    }
    (lane, used.len())
}

/// Key of a sparsity pattern: model type and structure, `dt`, substeps.
type PatternKey = (std::any::TypeId, u64, u64, usize);

thread_local! {
    /// Recently used patterns (flattened `MAXN x D`), so that a planner calling the
    /// rollout every iteration does not recompute them.
    static PATTERNS: std::cell::RefCell<Vec<(PatternKey, Vec<bool>)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// The sparsity pattern and its colouring, from the per-thread cache.
#[allow(clippy::type_complexity)]
fn cached_colouring<M: Model, const D: usize>(
    model: &M,
    dt: f64,
    substeps: usize,
) -> ([[bool; D]; MAXN], [usize; D], usize) {
    let key = (
        std::any::TypeId::of::<M>(),
        model.structure(),
        dt.to_bits(),
        substeps,
    );
    let hit = PATTERNS.with(|c| {
        c.borrow()
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, p)| p.clone())
    });
    let pat = match hit {
        Some(flat) => {
            let mut pat = [[false; D]; MAXN];
            for (i, row) in pat.iter_mut().enumerate() {
                row.copy_from_slice(&flat[i * D..(i + 1) * D]);
            }
            pat
        }
        None => {
            let pat = pattern::<M, D>(model, dt, substeps);
            PATTERNS.with(|c| {
                let mut c = c.borrow_mut();
                if c.len() >= 16 {
                    c.remove(0);
                }
                c.push((key, pat.iter().flatten().copied().collect()));
            });
            pat
        }
    };
    let (lane, lanes) = colouring(&pat, model.nx());
    (pat, lane, lanes)
}

/// Rollout with derivatives. `D` must be at least `nx − |cyclic| + nu + nθ` of
/// the model (the built-in models use exactly that; a model with run-time
/// dimensions the next of a few widths).
///
/// The Jacobian of each interval is computed in compressed form: columns with
/// disjoint rows (e.g. the three velocity axes with inertial forces) share a
/// dual lane, which the structural sparsity pattern then separates again
/// (RigidBody6 with inertial forces: 13 lanes for 20 columns; Planar3: 3 for 8).
/// On x86-64 CPUs with AVX2 and FMA (detected at run time) a copy of the kernel
/// compiled for them runs; elsewhere the portable build.
pub fn rollout<M: Model, const D: usize>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<Rollout> {
    assert!(
        D >= seeded_columns(model),
        "dual dimension must be at least nx - |cyclic| + nu + np"
    );
    check_horizon(model, x0, u, theta, dt, substeps)?;
    let (pat, lane, lanes) = cached_colouring::<M, D>(model, dt, substeps);
    // (a constant condition first: a model without a limit compiles no sweeps)
    let width = if M::MAX_LANES < usize::MAX && lanes > M::MAX_LANES {
        M::MAX_LANES
    } else {
        lanes
    };
    rollout_in_sweeps::<M, D>(model, &pat, &lane, lanes, width, x0, u, theta, dt, substeps)
}

/// The rollout in sweeps over the horizon of at most `width` of the `lanes`
/// compressed columns each (one sweep unless the model limits its dual width,
/// see [`Model::MAX_LANES`]; column `c` in sweep `lane / width`, at slot
/// `lane % width`); the last sweep also advances the sensitivities. A sweep
/// that seeds no parameter column (the full-inertia model's first: states and
/// forces) runs the model with its parameters plain numbers
/// ([`Model::f_fixed`]), 0.85-0.87 of the time of the rollout with them as
/// constant duals.
#[allow(clippy::too_many_arguments)]
fn rollout_in_sweeps<M: Model, const D: usize>(
    model: &M,
    pat: &[[bool; D]; MAXN],
    lane: &[usize; D],
    lanes: usize,
    width: usize,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<Rollout> {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let n = u.len() / nu;
    let mut out = Rollout::from_start(x0, n, nu, np);
    let width = width.max(1);
    // (at least one sweep: it also propagates the states)
    let passes = lanes.div_ceil(width).max(1);
    for pass in 0..passes {
        let mut slot = [None; D];
        for c in 0..seeded_columns(model) {
            if lane[c] / width == pass {
                slot[c] = Some(lane[c] % width);
            }
        }
        macro_rules! with_lanes {
            ($c:expr) => {
                crate::simd::dispatch!(jacobian_sweep::<M, D, $c>(
                    model,
                    pat,
                    &slot,
                    pass == 0,
                    pass + 1 == passes,
                    u,
                    theta,
                    dt,
                    substeps,
                    Jacobians {
                        x: &mut out.x,
                        a: &mut out.a,
                        b: &mut out.b,
                        theta_jac: &mut out.theta_jac,
                        phi: &mut out.phi,
                    },
                ))
            };
        }
        match width {
            0..=4 => with_lanes!(4),
            5..=8 => with_lanes!(8),
            9..=13 => with_lanes!(13),
            14..=18 => with_lanes!(18),
            19..=32 if D > 32 => with_lanes!(32),
            _ => with_lanes!(D),
        }?;
    }
    crate::integrate::check_trajectory(&out.x, nx)?;
    Ok(out)
}

/// The arrays a sweep of the rollout writes (separate borrows, so that the
/// compiler knows they do not alias).
struct Jacobians<'a> {
    x: &'a mut [f64],
    a: &'a mut [f64],
    b: &'a mut [f64],
    theta_jac: &'a mut [f64],
    phi: &'a mut [f64],
}

/// One sweep of the rollout: the states from `out.x[0]` and the Jacobian
/// entries of the columns seeded in this sweep (`slot[c]`: the dual lane of
/// column `c`, `None` if another sweep computes it); the first sweep also
/// writes the unit columns of `A` of the cyclic states, and the last one
/// advances `φ` once an interval's `A` and `Θ` are complete (while they are in
/// cache).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn jacobian_sweep<M: Model, const D: usize, const C: usize>(
    model: &M,
    pat: &[[bool; D]; MAXN],
    slot: &[Option<usize>; D],
    first: bool,
    last: bool,
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    out: Jacobians<'_>,
) -> Result<()> {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let n = u.len() / nu;
    let cols = Columns::of(model);
    let (du, dp) = (cols.du, cols.dp);
    let seed = |re: f64, col: usize| match slot[col] {
        Some(s) => Jet::<C>::variable(re, s),
        None => Jet::<C>::constant(re),
    };
    // entry (row, col) of the Jacobian from the compressed tangents
    let entry = |g: &[f64; C], row: usize, s: usize, col: usize| {
        if pat[row][col] {
            g[s]
        } else {
            0.0
        }
    };
    let mut td = [Jet::<C>::constant(0.0); MAXN];
    for (j, &t) in theta.iter().enumerate() {
        td[j] = seed(t, dp + j);
    }
    let mut prep = [Jet::<C>::constant(0.0); MAXP + MAX_PREPARED];
    let td = prepare_theta(model, &td[..np], &mut prep);
    // a sweep that seeds no parameter multiplies by them as plain numbers (only
    // a model that limits its lanes has such sweeps: a constant test first)
    let fixed = M::MAX_LANES < usize::MAX && (0..np).all(|l| slot[dp + l].is_none());
    let mut prep_fixed = [0.0; MAXP + MAX_PREPARED];
    let tf = prepare_theta(model, theta, &mut prep_fixed);
    let mut xd = [Jet::<C>::constant(0.0); MAXN];
    let mut ud = [Jet::<C>::constant(0.0); MAXN];
    let mut yd = [Jet::<C>::constant(0.0); MAXN];
    let mut work = vec![Jet::<C>::constant(0.0); RK4_WORK * nx];
    let mut poll = Poll::new();
    for k in 0..n {
        poll.tick()?;
        for i in 0..nx {
            let re = out.x[k * nx + i];
            xd[i] = cols.state[i].map_or(Jet::<C>::constant(re), |c| seed(re, c));
        }
        for j in 0..nu {
            ud[j] = seed(u[k * nu + j], du + j);
        }
        let (x, u, y) = (&xd[..nx], &ud[..nu], &mut yd[..nx]);
        if fixed {
            rk4_fixed(model, x, u, tf, dt, substeps, y, &mut work);
        } else {
            rk4_in(model, x, u, td, dt, substeps, y, None, &mut work);
        }
        for i in 0..nx {
            out.x[(k + 1) * nx + i] = yd[i].re;
            let g = &yd[i].eps;
            let row = k * nx + i;
            for l in 0..nx {
                match cols.state[l] {
                    Some(c) => {
                        if let Some(s) = slot[c] {
                            out.a[row * nx + l] = entry(g, i, s, c);
                        }
                    }
                    None if first => out.a[row * nx + l] = (l == i) as u8 as f64,
                    None => {}
                }
            }
            for j in 0..nu {
                if let Some(s) = slot[du + j] {
                    out.b[row * nu + j] = entry(g, i, s, du + j);
                }
            }
            for l in 0..np {
                if let Some(s) = slot[dp + l] {
                    out.theta_jac[row * np + l] = entry(g, i, s, dp + l);
                }
            }
        }
        if last {
            sensitivity_step(out.a, out.theta_jac, out.phi, nx, np, k);
        }
    }
    Ok(())
}

/// `φ_{k+1} = A_k φ_k + Θ_k` (row-wise axpys: independent accumulators, and
/// the structural zeros of `A_k` skipped).
#[inline(always)]
fn sensitivity_step(a: &[f64], theta_jac: &[f64], phi: &mut [f64], nx: usize, np: usize, k: usize) {
    let (head, tail) = phi.split_at_mut((k + 1) * nx * np);
    let phi_k = &head[k * nx * np..];
    for i in 0..nx {
        let row = k * nx + i;
        let acc = &mut tail[i * np..(i + 1) * np];
        acc.copy_from_slice(&theta_jac[row * np..(row + 1) * np]);
        for (l, &a) in a[row * nx..(row + 1) * nx].iter().enumerate() {
            if a != 0.0 {
                for (s, p) in acc.iter_mut().zip(&phi_k[l * np..(l + 1) * np]) {
                    *s += a * p;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ForceFrame, RigidBody6Full};

    /// The sweeps of a lane-limited model give one sweep of all lanes bit for bit
    /// (each dual lane's arithmetic does not depend on the other lanes).
    #[test]
    fn sweeps_equal_one_wide_sweep() {
        for frame in [ForceFrame::Inertial, ForceFrame::Body] {
            let model = RigidBody6Full::new(frame);
            let (s, c) = (0.4f64.sin(), 0.4f64.cos());
            let mut x0 = vec![0.3, -0.2, 0.1, s * 0.6, s * 0.8, 0.0, c, 0.05, 0.0, -0.02];
            x0.extend([0.1, -0.05, 0.2]);
            let u: Vec<f64> = (0..6 * 7).map(|i| 0.4 * (0.9 * i as f64).sin()).collect();
            let th = [9.7, 0.05, -0.03, 0.08, 7.0, 7.5, 10.0, 0.3, -0.2, 0.4];
            let (dt, sub) = (0.5, 2);
            let (pat, lane, lanes) = cached_colouring::<RigidBody6Full, 26>(&model, dt, sub);
            assert!(lanes > RigidBody6Full::MAX_LANES, "{lanes} lanes");
            let wide = rollout_in_sweeps::<RigidBody6Full, 26>(
                &model, &pat, &lane, lanes, lanes, &x0, &u, &th, dt, sub,
            )
            .unwrap();
            let swept = rollout::<RigidBody6Full, 26>(&model, &x0, &u, &th, dt, sub).unwrap();
            assert_eq!(swept.x, wide.x);
            assert_eq!(swept.a, wide.a);
            assert_eq!(swept.b, wide.b);
            assert_eq!(swept.theta_jac, wide.theta_jac);
            assert_eq!(swept.phi, wide.phi);
        }
    }
}
