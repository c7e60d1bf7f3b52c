//! Rollout with the exact derivatives of the discrete RK4 map.
//!
//! For each interval `k` the RK4 step is evaluated once on dual numbers seeded
//! in all `nx + nu + nθ` directions, which gives `A_k = ∂x_{k+1}/∂x_k`,
//! `B_k = ∂x_{k+1}/∂u_k` and `Θ_k = ∂x_{k+1}/∂θ` exactly (internal numerical
//! differentiation). The parameter sensitivities follow the discrete form of
//! the paper's sensitivity equation `φ' = f_x φ + f_θ`:
//! `φ_{k+1} = A_k φ_k + Θ_k`, `φ_0 = 0`.
//!
//! Inside a horizon the quaternion is *not* re-normalized, so the returned
//! derivatives are those of exactly the map that produced `x`.

use crate::error::{FimError, Result};
use crate::integrate::{check_dt, rk4};
use crate::jet::Jet;
use crate::model::{Model, MAXN};
use nalgebra::DMatrix;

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
    /// `φ_k` as an `nx x nθ` matrix.
    pub fn phi_k(&self, k: usize) -> DMatrix<f64> {
        let s = self.nx * self.np;
        DMatrix::from_row_slice(self.nx, self.np, &self.phi[k * s..(k + 1) * s])
    }
}

/// Validate `x0`, `U` (flat, `N x nu`), `θ`, `dt`; returns `N`.
pub fn check_horizon<M: Model>(
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<usize> {
    M::check_state("x0", x0)?;
    M::check_theta(theta)?;
    check_dt(dt, substeps)?;
    if u.len() % M::NU != 0 || u.is_empty() {
        return Err(FimError::shape(
            "U",
            format!("shape (N, {}) with N >= 1", M::NU),
            format!("{} values", u.len()),
        ));
    }
    crate::error::check_finite("U", u)?;
    Ok(u.len() / M::NU)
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
    let n = check_horizon::<M>(x0, u, theta, dt, substeps)?;
    let nx = M::NX;
    let mut x = vec![0.0; (n + 1) * nx];
    x[..nx].copy_from_slice(x0);
    for k in 0..n {
        let (head, tail) = x.split_at_mut((k + 1) * nx);
        rk4(
            model,
            &head[k * nx..],
            &u[k * M::NU..(k + 1) * M::NU],
            theta,
            dt,
            substeps,
            &mut tail[..nx],
            None,
        );
    }
    Ok(x)
}

/// Rollout with derivatives. `D` must equal `nx − |CYCLIC| + nu + nθ` of the model.
///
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
    crate::simd::dispatch!(rollout_impl::<M, D>(model, x0, u, theta, dt, substeps))
}

#[inline(always)]
fn rollout_impl<M: Model, const D: usize>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
) -> Result<Rollout> {
    let (nx, nu, np) = (M::NX, M::NU, M::NP);
    let nc = M::CYCLIC.len();
    assert_eq!(
        D,
        nx - nc + nu + np,
        "dual dimension must be nx - |CYCLIC| + nu + np"
    );
    // dual direction of each state (None: cyclic, its column of A is a unit vector)
    let mut dir = [None; MAXN];
    let mut next = 0;
    for i in 0..nx {
        if !M::CYCLIC.contains(&i) {
            dir[i] = Some(next);
            next += 1;
        }
    }
    let (du, dp) = (nx - nc, nx - nc + nu);
    let n = check_horizon::<M>(x0, u, theta, dt, substeps)?;
    let mut out = Rollout {
        n,
        nx,
        nu,
        np,
        x: vec![0.0; (n + 1) * nx],
        a: vec![0.0; n * nx * nx],
        b: vec![0.0; n * nx * nu],
        theta_jac: vec![0.0; n * nx * np],
        phi: vec![0.0; (n + 1) * nx * np],
    };
    out.x[..nx].copy_from_slice(x0);
    let seed = |re: f64, i: usize| Jet::<D>::variable(re, i);
    let mut td = [Jet::<D>::constant(0.0); MAXN];
    for (j, &t) in theta.iter().enumerate() {
        td[j] = seed(t, dp + j);
    }
    let mut xd = [Jet::<D>::constant(0.0); MAXN];
    let mut ud = [Jet::<D>::constant(0.0); MAXN];
    let mut yd = [Jet::<D>::constant(0.0); MAXN];
    for k in 0..n {
        for i in 0..nx {
            let re = out.x[k * nx + i];
            xd[i] = dir[i].map_or(Jet::<D>::constant(re), |d| seed(re, d));
        }
        for j in 0..nu {
            ud[j] = seed(u[k * nu + j], du + j);
        }
        rk4(
            model,
            &xd[..nx],
            &ud[..nu],
            &td[..np],
            dt,
            substeps,
            &mut yd[..nx],
            None,
        );
        for i in 0..nx {
            out.x[(k + 1) * nx + i] = yd[i].re;
            let g = &yd[i].eps;
            let row = k * nx + i;
            for l in 0..nx {
                out.a[row * nx + l] = match dir[l] {
                    Some(d) => g[d],
                    None => (l == i) as u8 as f64,
                };
            }
            out.b[row * nu..(row + 1) * nu].copy_from_slice(&g[du..dp]);
            out.theta_jac[row * np..(row + 1) * np].copy_from_slice(&g[dp..]);
        }
        // φ_{k+1} = A_k φ_k + Θ_k
        for i in 0..nx {
            for j in 0..np {
                let mut s = out.theta_jac[(k * nx + i) * np + j];
                for l in 0..nx {
                    s += out.a[(k * nx + i) * nx + l] * out.phi[(k * nx + l) * np + j];
                }
                out.phi[((k + 1) * nx + i) * np + j] = s;
            }
        }
    }
    Ok(out)
}
