//! The SQP subproblem's stacked arrays from a rollout: Gauss-Newton tracking
//! terms in error-state coordinates, the input terms, the bounds and the
//! linearized keep-out half-spaces.
//!
//! Error-state coordinates: RigidBody6 (state `[r, q (x, y, z, w), v, ω]`)
//! uses 12 values `[δr, δϑ, δv, δω]` with the attitude perturbed on the
//! right, `δq = G(q) δϑ`, `G(q) = ½ L(q)[:, :3]`; its error to the goal is
//! `[r − r_g, s·vec(q_g* ⊗ q), v − v_g, ω − ω_g]` with the sign `s` that makes
//! the scalar part non-negative. A model without a quaternion (Planar3) is its
//! own error state, with the errors of its angle states wrapped to `(−π, π]`.

use super::data::{BlockData, QpData, StageDims};
use crate::error::{FimError, Result};

/// The error-state maths of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// 13 states, 12 error states, attitude quaternion at `3..7`.
    RigidBody6,
    /// Its own error state (`nx` states, e.g. Planar3), with the states in
    /// the bit mask `angles` wrapped to `(−π, π]`.
    Plain { nx: usize, angles: u64 },
}

impl ErrorKind {
    /// `(nx, ne)`.
    pub fn dims(self) -> (usize, usize) {
        match self {
            ErrorKind::RigidBody6 => (13, 12),
            ErrorKind::Plain { nx, .. } => (nx, nx),
        }
    }
}

/// The fixed terms of the NMPC's objective and constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// The model's error-state maths.
    pub kind: ErrorKind,
    /// Goal state, `nx`.
    pub goal: Vec<f64>,
    /// Error weight, `ne x ne` row-major.
    pub q: Vec<f64>,
    /// Extra weight of the last error, `ne x ne` (empty: none).
    pub q_terminal: Vec<f64>,
    /// Input weight, `nu x nu`.
    pub r: Vec<f64>,
    /// Lower input bounds, `nu`.
    pub u_min: Vec<f64>,
    /// Upper input bounds, `nu`.
    pub u_max: Vec<f64>,
    /// Keep-out centers, `(S, npos)`.
    pub centers: Vec<f64>,
    /// Keep-out radii, `S`.
    pub radii: Vec<f64>,
    /// Indices of the position in the state and the error state.
    pub pos: Vec<usize>,
}

impl Objective {
    /// Check every size against `dims`.
    ///
    /// # Errors
    /// A size that does not match the model and the stage.
    pub fn check(&self, dims: &StageDims) -> Result<()> {
        let (nx, ne) = self.kind.dims();
        let (nu, s, np) = (dims.nu, dims.n_keep_out, self.pos.len());
        let qt = if self.q_terminal.is_empty() {
            0
        } else {
            ne * ne
        };
        if dims.ne != ne {
            return Err(FimError::shape("error state", ne, dims.ne));
        }
        for (what, len, want) in [
            ("goal", self.goal.len(), nx),
            ("Q", self.q.len(), ne * ne),
            ("Q_terminal", self.q_terminal.len(), qt),
            ("R", self.r.len(), nu * nu),
            ("u_min", self.u_min.len(), nu),
            ("u_max", self.u_max.len(), nu),
            ("keep-out centers", self.centers.len(), s * np),
            ("keep-out radii", self.radii.len(), s),
        ] {
            if len != want {
                return Err(FimError::shape(
                    what,
                    format!("{want} entries"),
                    format!("{len} entries"),
                ));
            }
        }
        super::data::check_indices("pos", &self.pos, ne)
    }
}

/// The rollout and iterate an SQP iteration linearizes at.
#[derive(Debug, Clone, Copy)]
pub struct Linearization<'a> {
    /// States `x_0..x_N`, `(N+1, nx)`.
    pub x: &'a [f64],
    /// Discrete Jacobians `A_k`, `(N, nx, nx)`.
    pub a: &'a [f64],
    /// Discrete Jacobians `B_k`, `(N, nx, nu)`.
    pub b: &'a [f64],
    /// Inputs, `(N, nu)`.
    pub u: &'a [f64],
    /// Weighted gradient of the information cost, `(N, nu)`.
    pub g_info: &'a [f64],
    /// Proximal weight `ρ`.
    pub rho: f64,
    /// Trust region as a fraction of the input range.
    pub trust: f64,
}

/// Owned stacked arrays of one SQP iteration; the fields are those of
/// [`QpData`].
#[derive(Debug, Clone, Default, PartialEq)]
#[allow(missing_docs)]
pub struct QpArrays {
    pub hx: Vec<f64>,
    pub h: Vec<f64>,
    pub hu: Vec<f64>,
    pub g: Vec<f64>,
    pub at: Vec<f64>,
    pub bt: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub ko_normals: Vec<f64>,
    pub ko_rhs: Vec<f64>,
}

impl QpArrays {
    /// Zeroed arrays of a stage.
    pub fn new(d: &StageDims) -> Self {
        let (n, ne, nu, s) = (d.horizon, d.ne, d.nu, d.n_keep_out);
        Self {
            hx: vec![0.0; n * ne * ne],
            h: vec![0.0; n * ne],
            hu: vec![0.0; nu * nu],
            g: vec![0.0; n * nu],
            at: vec![0.0; n * ne * ne],
            bt: vec![0.0; n * ne * nu],
            lo: vec![0.0; n * nu],
            hi: vec![0.0; n * nu],
            ko_normals: vec![0.0; s * n * ne],
            ko_rhs: vec![0.0; s * n],
        }
    }

    /// Borrowed view.
    pub fn data(&self) -> QpData<'_> {
        QpData {
            hx: &self.hx,
            h: &self.h,
            hu: &self.hu,
            g: &self.g,
            at: &self.at,
            bt: &self.bt,
            lo: &self.lo,
            hi: &self.hi,
            ko_normals: &self.ko_normals,
            ko_rhs: &self.ko_rhs,
            blocks: BlockData::default(),
        }
    }
}

/// Left-multiplication matrix `L(q)` (`q ⊗ p = L(q) p`, scalar last), row-major.
fn quat_left(q: &[f64]) -> [[f64; 4]; 4] {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    [[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]]
}

/// Full-state index of RigidBody6 error-state index `i` (not the attitude).
const RB_FULL: [usize; 12] = [
    0,
    1,
    2,
    usize::MAX,
    usize::MAX,
    usize::MAX,
    7,
    8,
    9,
    10,
    11,
    12,
];

/// Error `e` and Jacobian `E = ∂e/∂δx` (row-major `ne x ne`) of state `x`.
fn error(kind: ErrorKind, x: &[f64], goal: &[f64], e: &mut [f64], jac: &mut [f64]) {
    let ne = e.len();
    jac.fill(0.0);
    (0..ne).for_each(|i| jac[i * ne + i] = 1.0);
    match kind {
        ErrorKind::Plain { nx, angles } => {
            for i in 0..nx {
                e[i] = x[i] - goal[i];
                if angles >> i & 1 == 1 {
                    e[i] = e[i].sin().atan2(e[i].cos());
                }
            }
        }
        ErrorKind::RigidBody6 => {
            let qg = &goal[3..7];
            let lg = quat_left(&[-qg[0], -qg[1], -qg[2], qg[3]]);
            let q = &x[3..7];
            let qe: [f64; 4] = std::array::from_fn(|i| (0..4).map(|j| lg[i][j] * q[j]).sum());
            let s = if qe[3] >= 0.0 { 1.0 } else { -1.0 };
            for i in (0..3).chain(6..12) {
                e[i] = x[RB_FULL[i]] - goal[RB_FULL[i]];
            }
            let lq = quat_left(q);
            for i in 0..3 {
                e[3 + i] = s * qe[i];
                for j in 0..3 {
                    let v: f64 = (0..4).map(|m| lg[i][m] * lq[m][j]).sum();
                    jac[(3 + i) * ne + 3 + j] = 0.5 * s * v;
                }
            }
        }
    }
}

/// `Ã = T⁺_{k+1} A T_k`, `B̃ = T⁺_{k+1} B` of one RigidBody6 interval.
fn rb6_tangent(
    x0: &[f64],
    x1: &[f64],
    a: &[f64],
    b: &[f64],
    nu: usize,
    at: &mut [f64],
    bt: &mut [f64],
) {
    const NX: usize = 13;
    let l0 = quat_left(&x0[3..7]);
    let l1 = quat_left(&x1[3..7]);
    let n1: f64 = x1[3..7].iter().map(|v| v * v).sum();
    // G = ½ L(q_k)[:, :3] (4x3), G⁺ = 2 L(q_{k+1})ᵀ[:3, :] / |q|² (3x4)
    let g = |m: usize, j: usize| 0.5 * l0[m][j];
    let gp = |i: usize, m: usize| 2.0 * l1[m][i] / n1;
    // AT = A T_k (13 x 12)
    let mut atk = [[0.0; 12]; NX];
    for r in 0..NX {
        for c in 0..12 {
            atk[r][c] = if (3..6).contains(&c) {
                (0..4).map(|m| a[r * NX + 3 + m] * g(m, c - 3)).sum()
            } else {
                a[r * NX + RB_FULL[c]]
            };
        }
    }
    for r in 0..12 {
        for c in 0..12 {
            at[r * 12 + c] = if (3..6).contains(&r) {
                (0..4).map(|m| gp(r - 3, m) * atk[3 + m][c]).sum()
            } else {
                atk[RB_FULL[r]][c]
            };
        }
        for c in 0..nu {
            bt[r * nu + c] = if (3..6).contains(&r) {
                (0..4).map(|m| gp(r - 3, m) * b[(3 + m) * nu + c]).sum()
            } else {
                b[RB_FULL[r] * nu + c]
            };
        }
    }
}

/// Add `2 Eᵀ W E` to `hx` and `2 Eᵀ Wᵀ e` to `h` (row-major `ne x ne`).
fn gauss_newton(w: &[f64], jac: &[f64], e: &[f64], hx: &mut [f64], h: &mut [f64]) {
    let ne = e.len();
    // WE = W E, then Eᵀ (WE)
    let mut we = vec![0.0; ne * ne];
    for i in 0..ne {
        for m in 0..ne {
            let wim = w[i * ne + m];
            if wim != 0.0 {
                for j in 0..ne {
                    we[i * ne + j] += wim * jac[m * ne + j];
                }
            }
        }
    }
    for i in 0..ne {
        for m in 0..ne {
            let emi = jac[m * ne + i];
            if emi != 0.0 {
                for j in 0..ne {
                    hx[i * ne + j] += 2.0 * emi * we[m * ne + j];
                }
                // (Wᵀ e)_m, as numpy's 2 (W E)ᵀ e
                h[i] += 2.0 * emi * (0..ne).map(|j| w[j * ne + m] * e[j]).sum::<f64>();
            }
        }
    }
}

/// Write the stacked arrays of the iterate `lin` into `out`.
///
/// # Errors
/// Arrays of the wrong length.
pub fn assemble(
    obj: &Objective,
    dims: &StageDims,
    lin: &Linearization<'_>,
    out: &mut QpArrays,
) -> Result<()> {
    let (nx, ne) = obj.kind.dims();
    let (n, nu) = (dims.horizon, dims.nu);
    for (what, len, want) in [
        ("x", lin.x.len(), (n + 1) * nx),
        ("A", lin.a.len(), n * nx * nx),
        ("B", lin.b.len(), n * nx * nu),
        ("U", lin.u.len(), n * nu),
        ("g_info", lin.g_info.len(), n * nu),
    ] {
        if len != want {
            return Err(FimError::shape(
                what,
                format!("{want} entries"),
                format!("{len} entries"),
            ));
        }
    }
    let (mut e, mut jac) = (vec![0.0; ne], vec![0.0; ne * ne]);
    out.hx.fill(0.0);
    out.h.fill(0.0);
    for k in 0..n {
        let xk1 = &lin.x[(k + 1) * nx..(k + 2) * nx];
        error(obj.kind, xk1, &obj.goal, &mut e, &mut jac);
        let hx = &mut out.hx[k * ne * ne..(k + 1) * ne * ne];
        let h = &mut out.h[k * ne..(k + 1) * ne];
        gauss_newton(&obj.q, &jac, &e, hx, h);
        if k + 1 == n && !obj.q_terminal.is_empty() {
            gauss_newton(&obj.q_terminal, &jac, &e, hx, h);
        }
        let at = &mut out.at[k * ne * ne..(k + 1) * ne * ne];
        let bt = &mut out.bt[k * ne * nu..(k + 1) * ne * nu];
        let a = &lin.a[k * nx * nx..(k + 1) * nx * nx];
        let b = &lin.b[k * nx * nu..(k + 1) * nx * nu];
        match obj.kind {
            ErrorKind::Plain { .. } => {
                at.copy_from_slice(a);
                bt.copy_from_slice(b);
            }
            ErrorKind::RigidBody6 => {
                let xk = &lin.x[k * nx..(k + 1) * nx];
                rb6_tangent(xk, xk1, a, b, nu, at, bt);
            }
        }
    }
    for i in 0..nu {
        for j in 0..nu {
            let eye = if i == j { lin.rho } else { 0.0 };
            out.hu[i * nu + j] = 2.0 * (obj.r[i * nu + j] + eye);
        }
    }
    for k in 0..n {
        let uk = &lin.u[k * nu..(k + 1) * nu];
        for i in 0..nu {
            let ur: f64 = (0..nu).map(|j| uk[j] * obj.r[j * nu + i]).sum();
            out.g[k * nu + i] = 2.0 * ur + lin.g_info[k * nu + i];
            let delta = lin.trust * (obj.u_max[i] - obj.u_min[i]);
            out.lo[k * nu + i] = (obj.u_min[i] - uk[i]).max(-delta);
            out.hi[k * nu + i] = (obj.u_max[i] - uk[i]).min(delta);
        }
    }
    keep_out(obj, dims, lin.x, nx, out);
    Ok(())
}

/// Linearized keep-out half-spaces `n·(r + δr − c) >= radius (1 + 1e-6)`,
/// which lie outside the spheres.
fn keep_out(obj: &Objective, dims: &StageDims, x: &[f64], nx: usize, out: &mut QpArrays) {
    let (n, ne, np) = (dims.horizon, dims.ne, obj.pos.len());
    out.ko_normals.fill(0.0);
    for s in 0..dims.n_keep_out {
        let c = &obj.centers[s * np..(s + 1) * np];
        for k in 0..n {
            let xk1 = &x[(k + 1) * nx..(k + 2) * nx];
            let d: Vec<f64> = obj.pos.iter().zip(c).map(|(&p, ci)| xk1[p] - ci).collect();
            let dist = d.iter().map(|v| v * v).sum::<f64>().sqrt();
            let nrm = &mut out.ko_normals[(s * n + k) * ne..(s * n + k + 1) * ne];
            for (i, &p) in obj.pos.iter().enumerate() {
                nrm[p] = if dist < 1e-12 {
                    if i == 0 {
                        1.0
                    } else {
                        0.0
                    }
                } else {
                    d[i] / dist.max(1e-12)
                };
            }
            let proj: f64 = obj.pos.iter().zip(&d).map(|(&p, di)| nrm[p] * di).sum();
            out.ko_rhs[s * n + k] = proj - obj.radii[s] * (1.0 + 1e-6);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_heading_error_wraps() {
        let (mut e, mut jac) = ([0.0; 6], [0.0; 36]);
        let x = [1.0, 2.0, 1.5 * std::f64::consts::PI, 0.1, 0.2, 0.3];
        let planar = ErrorKind::Plain {
            nx: 6,
            angles: 1 << 2,
        };
        error(planar, &x, &[0.0; 6], &mut e, &mut jac);
        assert!((e[2] + 0.5 * std::f64::consts::PI).abs() < 1e-12);
        assert_eq!((e[0], e[5]), (1.0, 0.3));
        assert!((0..6).all(|i| jac[i * 6 + i] == 1.0) && jac.iter().sum::<f64>() == 6.0);
    }

    #[test]
    fn rigid_body_identity_jacobian_maps_to_identity() {
        // A = I between unit quaternions: T⁺ T = I in error-state coordinates
        let mut x0 = [0.0; 13];
        let h = std::f64::consts::FRAC_1_SQRT_2;
        x0[3..7].copy_from_slice(&[0.0, 0.0, h, h]);
        let mut a = [0.0; 169];
        (0..13).for_each(|i| a[i * 13 + i] = 1.0);
        let b = [0.5; 13];
        let (mut at, mut bt) = ([0.0; 144], [0.0; 12]);
        rb6_tangent(&x0, &x0, &a, &b, 1, &mut at, &mut bt);
        for r in 0..12 {
            for c in 0..12 {
                let want = if r == c { 1.0 } else { 0.0 };
                assert!((at[r * 12 + c] - want).abs() < 1e-12, "({r},{c})");
            }
        }
        assert!(bt[..3].iter().chain(&bt[6..]).all(|&v| v == 0.5));
    }

    #[test]
    fn rigid_body_error_sign_makes_the_scalar_part_positive() {
        let mut goal = [0.0; 13];
        goal[6] = 1.0;
        let mut x = goal;
        x[3..7].copy_from_slice(&[0.0, 0.0, -0.6, -0.8]); // q and −q: the same attitude
        let (mut e, mut jac) = ([0.0; 12], [0.0; 144]);
        error(ErrorKind::RigidBody6, &x, &goal, &mut e, &mut jac);
        assert!((e[5] - 0.6).abs() < 1e-12);
        // ∂e/∂δϑ = ½ s (L(q_g*) L(q))[:3, :3]: here s = −1 and L(q) has w = −0.8
        assert!((jac[3 * 12 + 3] - 0.4).abs() < 1e-12);
    }
}
