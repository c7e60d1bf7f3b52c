//! The SQP subproblem's stacked arrays from a rollout: Gauss-Newton tracking
//! terms in error-state coordinates, the input terms, the bounds, the
//! linearized keep-out half-spaces and the reduced gradient; and the tracking
//! cost of a trajectory.
//!
//! Error-state coordinates ([`ErrorKind`]): a model with a scalar-last unit
//! quaternion at `x[q..q+4]` has `nx − 1` error states, the attitude
//! perturbed on the right, `δq = G(q) δϑ`, `G(q) = ½ L(q)[:, :3]`; its
//! attitude error to a target is the rotation vector `Log(q_e)` (or the
//! vector part of `q_e`) of `q_e = s·(q_g* ⊗ q)`, with the sign `s` that makes
//! the scalar part non-negative. Every other state is a plain difference, the
//! angle states wrapped to `(−π, π]`. A model without a quaternion is its own
//! error state.

use super::data::{BlockData, QpData, StageDims};
use crate::error::{FimError, Result};

/// The attitude error of a model with a quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attitude {
    /// The rotation vector `Log(q_e) = θ a` (geodesic distance on SO(3)).
    RotationVector,
    /// The vector part `vec(q_e) = sin(θ/2) a`.
    VectorPart,
}

/// The error-state maths of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorKind {
    /// Number of states.
    pub nx: usize,
    /// First index of the scalar-last unit quaternion, if any.
    pub quaternion: Option<usize>,
    /// Bit mask of the state indices whose error wraps at ±π.
    pub angles: u64,
    /// The quaternion's attitude error.
    pub attitude: Attitude,
}

impl ErrorKind {
    /// `(nx, ne)`.
    pub fn dims(self) -> (usize, usize) {
        (self.nx, self.nx - usize::from(self.quaternion.is_some()))
    }

    /// State index of error-state index `i` outside the attitude block.
    fn full(self, i: usize) -> usize {
        match self.quaternion {
            Some(q) if i >= q => i + 1,
            _ => i,
        }
    }

    /// Whether error-state index `i` is in the attitude block.
    fn in_attitude(self, i: usize) -> bool {
        self.quaternion.is_some_and(|q| (q..q + 3).contains(&i))
    }
}

/// The fixed terms of the NMPC's objective and constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    /// The model's error-state maths.
    pub kind: ErrorKind,
    /// Goal state, `nx`.
    pub goal: Vec<f64>,
    /// Targets of the nodes `x_1..x_N`, `(N, nx)` (empty: the goal).
    pub targets: Vec<f64>,
    /// Input reference, `(N, nu)` (empty: zero).
    pub u_ref: Vec<f64>,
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
        let n = dims.horizon;
        let opt = |v: &Vec<f64>, len: usize| if v.is_empty() { 0 } else { len };
        let qt = opt(&self.q_terminal, ne * ne);
        if dims.ne != ne {
            return Err(FimError::shape("error state", ne, dims.ne));
        }
        for (what, len, want) in [
            ("goal", self.goal.len(), nx),
            ("targets", self.targets.len(), opt(&self.targets, n * nx)),
            ("U_ref", self.u_ref.len(), opt(&self.u_ref, n * nu)),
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

    /// The target of node `k + 1` (`x_{k+1}`).
    fn target(&self, k: usize) -> &[f64] {
        let nx = self.kind.nx;
        if self.targets.is_empty() {
            &self.goal
        } else {
            &self.targets[k * nx..(k + 1) * nx]
        }
    }

    /// The input reference of stage `k` (zeros: none).
    fn input_error(&self, k: usize, uk: &[f64], du: &mut [f64]) {
        let nu = uk.len();
        for i in 0..nu {
            du[i] = uk[i] - self.u_ref.get(k * nu + i).copied().unwrap_or(0.0);
        }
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
    /// The reduced gradient `∇_U J` of the QP model at `δU = 0`, `(N, nu)`.
    pub grad: Vec<f64>,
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
            grad: vec![0.0; n * nu],
        }
    }

    /// Whether every array is finite.
    pub fn is_finite(&self) -> bool {
        [
            &self.hx,
            &self.h,
            &self.hu,
            &self.g,
            &self.at,
            &self.bt,
            &self.lo,
            &self.hi,
            &self.ko_normals,
            &self.ko_rhs,
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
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

/// `(k, θ)` with `Log(q_e) = k·vec(q_e)` and `θ = 2 atan2(|v|, w)`, `w >= 0`;
/// scale-invariant in `q_e` (the rollout does not re-normalize).
fn log_scale(qe: &[f64; 4]) -> (f64, f64) {
    const SMALL: f64 = 1e-6;
    let v2 = qe[0] * qe[0] + qe[1] * qe[1] + qe[2] * qe[2];
    let (n, w) = (v2.sqrt(), qe[3]);
    let theta = 2.0 * n.atan2(w);
    let k = if n < SMALL * w.max(SMALL) {
        2.0 / w * (1.0 - v2 / (3.0 * w * w))
    } else {
        theta / n
    };
    (k, theta)
}

/// `J_r⁻¹(φ) = I + ½[φ]× + c(θ)[φ]×²`, `c = 1/θ² − cot(θ/2)/(2θ)`.
fn inverse_right_jacobian(phi: &[f64; 3], theta: f64) -> [[f64; 3]; 3] {
    let c = if theta < 1e-4 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        1.0 / (theta * theta) - 1.0 / (2.0 * theta * (0.5 * theta).tan())
    };
    let (a, b, d) = (phi[0], phi[1], phi[2]);
    let sk = [[0.0, -d, b], [d, 0.0, -a], [-b, a, 0.0]];
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let s2: f64 = (0..3).map(|m| sk[i][m] * sk[m][j]).sum();
            f64::from(u8::from(i == j)) + 0.5 * sk[i][j] + c * s2
        })
    })
}

/// Error `e` of state `x` to `target` and, if `jac` is given, its Jacobian
/// `E = ∂e/∂δx` (row-major `ne x ne`).
fn error(kind: ErrorKind, x: &[f64], target: &[f64], e: &mut [f64], jac: Option<&mut [f64]>) {
    let ne = e.len();
    for i in (0..ne).filter(|&i| !kind.in_attitude(i)) {
        let f = kind.full(i);
        e[i] = x[f] - target[f];
        if kind.angles >> f & 1 == 1 {
            e[i] = e[i].sin().atan2(e[i].cos());
        }
    }
    let mut block = [[0.0; 3]; 3];
    if let Some(q) = kind.quaternion {
        let qg = &target[q..q + 4];
        let lg = quat_left(&[-qg[0], -qg[1], -qg[2], qg[3]]);
        let qx = &x[q..q + 4];
        let raw: [f64; 4] = std::array::from_fn(|i| (0..4).map(|j| lg[i][j] * qx[j]).sum());
        let s = if raw[3] >= 0.0 { 1.0 } else { -1.0 };
        let qe = raw.map(|v| s * v);
        match kind.attitude {
            Attitude::RotationVector => {
                let (k, theta) = log_scale(&qe);
                let phi = [k * qe[0], k * qe[1], k * qe[2]];
                e[q..q + 3].copy_from_slice(&phi);
                block = inverse_right_jacobian(&phi, theta);
            }
            Attitude::VectorPart => {
                e[q..q + 3].copy_from_slice(&qe[..3]);
                let lq = quat_left(qx);
                for (i, row) in block.iter_mut().enumerate() {
                    for (j, b) in row.iter_mut().enumerate() {
                        *b = 0.5 * s * (0..4).map(|m| lg[i][m] * lq[m][j]).sum::<f64>();
                    }
                }
            }
        }
    }
    if let Some(jac) = jac {
        jac.fill(0.0);
        (0..ne).for_each(|i| jac[i * ne + i] = 1.0);
        if let Some(q) = kind.quaternion {
            for (i, row) in block.iter().enumerate() {
                jac[(q + i) * ne + q..(q + i) * ne + q + 3].copy_from_slice(row);
            }
        }
    }
}

/// `Ã = T⁺_{k+1} A T_k`, `B̃ = T⁺_{k+1} B` of one interval of a model with
/// its quaternion at `x[q..q+4]` (`T`: `δq = ½ L(q_k)[:, :3] δϑ`; `T⁺`:
/// `δϑ = 2 (L(q)ᵀ δq)[:3] / |q|²`).
#[allow(clippy::too_many_arguments)]
fn tangent(
    kind: ErrorKind,
    q: usize,
    x0: &[f64],
    x1: &[f64],
    a: &[f64],
    b: &[f64],
    nu: usize,
    at: &mut [f64],
    bt: &mut [f64],
) {
    let (nx, ne) = kind.dims();
    let l0 = quat_left(&x0[q..q + 4]);
    let l1 = quat_left(&x1[q..q + 4]);
    let n1: f64 = x1[q..q + 4].iter().map(|v| v * v).sum();
    let g = |m: usize, j: usize| 0.5 * l0[m][j];
    let gp = |i: usize, m: usize| 2.0 * l1[m][i] / n1;
    // AT = A T_k (nx x ne)
    let mut atk = vec![0.0; nx * ne];
    for r in 0..nx {
        for c in 0..ne {
            atk[r * ne + c] = if kind.in_attitude(c) {
                (0..4).map(|m| a[r * nx + q + m] * g(m, c - q)).sum()
            } else {
                a[r * nx + kind.full(c)]
            };
        }
    }
    for r in 0..ne {
        for c in 0..ne {
            at[r * ne + c] = if kind.in_attitude(r) {
                (0..4).map(|m| gp(r - q, m) * atk[(q + m) * ne + c]).sum()
            } else {
                atk[kind.full(r) * ne + c]
            };
        }
        for c in 0..nu {
            bt[r * nu + c] = if kind.in_attitude(r) {
                (0..4).map(|m| gp(r - q, m) * b[(q + m) * nu + c]).sum()
            } else {
                b[kind.full(r) * nu + c]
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

/// `eᵀ W e` (row-major `W`).
fn quadratic(w: &[f64], e: &[f64]) -> f64 {
    let n = e.len();
    (0..n)
        .map(|i| e[i] * (0..n).map(|j| w[i * n + j] * e[j]).sum::<f64>())
        .sum()
}

/// Check array lengths: `(name, length, expected)`.
fn check_lengths(items: &[(&str, usize, usize)]) -> Result<()> {
    for &(what, len, want) in items {
        if len != want {
            return Err(FimError::shape(
                what,
                format!("{want} entries"),
                format!("{len} entries"),
            ));
        }
    }
    Ok(())
}

/// The tracking cost `Σ_k e_kᵀ Q e_k + Δu_kᵀ R Δu_k` (+ the terminal term) of
/// the states `x` (`(N+1, nx)`) and inputs `u` (`(N, nu)`), with `e_k` the
/// error of `x_{k+1}` to its target and `Δu_k = u_k − u_ref,k`.
///
/// # Errors
/// Arrays of the wrong length.
pub fn tracking(obj: &Objective, dims: &StageDims, x: &[f64], u: &[f64]) -> Result<f64> {
    let (nx, ne) = obj.kind.dims();
    let (n, nu) = (dims.horizon, dims.nu);
    check_lengths(&[("X", x.len(), (n + 1) * nx), ("U", u.len(), n * nu)])?;
    let (mut e, mut du) = (vec![0.0; ne], vec![0.0; nu]);
    let mut total = 0.0;
    for k in 0..n {
        error(
            obj.kind,
            &x[(k + 1) * nx..(k + 2) * nx],
            obj.target(k),
            &mut e,
            None,
        );
        total += quadratic(&obj.q, &e);
        if k + 1 == n && !obj.q_terminal.is_empty() {
            total += quadratic(&obj.q_terminal, &e);
        }
        obj.input_error(k, &u[k * nu..(k + 1) * nu], &mut du);
        total += quadratic(&obj.r, &du);
    }
    Ok(total)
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
    check_lengths(&[
        ("x", lin.x.len(), (n + 1) * nx),
        ("A", lin.a.len(), n * nx * nx),
        ("B", lin.b.len(), n * nx * nu),
        ("U", lin.u.len(), n * nu),
        ("g_info", lin.g_info.len(), n * nu),
    ])?;
    let (mut e, mut jac) = (vec![0.0; ne], vec![0.0; ne * ne]);
    out.hx.fill(0.0);
    out.h.fill(0.0);
    for k in 0..n {
        let xk1 = &lin.x[(k + 1) * nx..(k + 2) * nx];
        error(obj.kind, xk1, obj.target(k), &mut e, Some(&mut jac));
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
        match obj.kind.quaternion {
            None => {
                at.copy_from_slice(a);
                bt.copy_from_slice(b);
            }
            Some(q) => {
                let xk = &lin.x[k * nx..(k + 1) * nx];
                tangent(obj.kind, q, xk, xk1, a, b, nu, at, bt);
            }
        }
    }
    input_terms(obj, lin, nu, out);
    keep_out(obj, dims, lin.x, nx, out);
    reduced_gradient(n, ne, nu, out);
    Ok(())
}

/// `H_u = 2 (R + ρ I)`, `g_k = 2 R Δu_k + g_info,k` and the input-step bounds
/// (bounds intersected with the trust region).
fn input_terms(obj: &Objective, lin: &Linearization<'_>, nu: usize, out: &mut QpArrays) {
    for i in 0..nu {
        for j in 0..nu {
            let eye = if i == j { lin.rho } else { 0.0 };
            out.hu[i * nu + j] = 2.0 * (obj.r[i * nu + j] + eye);
        }
    }
    let mut du = vec![0.0; nu];
    for k in 0..lin.u.len() / nu {
        let uk = &lin.u[k * nu..(k + 1) * nu];
        obj.input_error(k, uk, &mut du);
        for i in 0..nu {
            let ur: f64 = (0..nu).map(|j| du[j] * obj.r[j * nu + i]).sum();
            out.g[k * nu + i] = 2.0 * ur + lin.g_info[k * nu + i];
            let delta = lin.trust * (obj.u_max[i] - obj.u_min[i]);
            out.lo[k * nu + i] = (obj.u_min[i] - uk[i]).max(-delta);
            out.hi[k * nu + i] = (obj.u_max[i] - uk[i]).min(delta);
        }
    }
}

/// `∇_U J` of the QP model at `δU = 0` by one adjoint sweep: `λ_N = h_N`,
/// `λ_k = h_k + Ã_kᵀ λ_{k+1}`, `∇_{u_k} J = g_k + B̃_kᵀ λ_{k+1}`.
fn reduced_gradient(n: usize, ne: usize, nu: usize, out: &mut QpArrays) {
    let mut lam = out.h[(n - 1) * ne..n * ne].to_vec();
    let mut next = vec![0.0; ne];
    for k in (0..n).rev() {
        let bt = &out.bt[k * ne * nu..(k + 1) * ne * nu];
        for c in 0..nu {
            let v: f64 = (0..ne).map(|r| bt[r * nu + c] * lam[r]).sum();
            out.grad[k * nu + c] = out.g[k * nu + c] + v;
        }
        if k > 0 {
            let at = &out.at[k * ne * ne..(k + 1) * ne * ne];
            for (c, nc) in next.iter_mut().enumerate() {
                let v: f64 = (0..ne).map(|r| at[r * ne + c] * lam[r]).sum();
                *nc = out.h[(k - 1) * ne + c] + v;
            }
            std::mem::swap(&mut lam, &mut next);
        }
    }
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

    /// RigidBody6's layout: `[r, q, v, ω]`.
    fn rigid_body(attitude: Attitude) -> ErrorKind {
        ErrorKind {
            nx: 13,
            quaternion: Some(3),
            angles: 0,
            attitude,
        }
    }

    #[test]
    fn planar_heading_error_wraps() {
        let (mut e, mut jac) = ([0.0; 6], [0.0; 36]);
        let x = [1.0, 2.0, 1.5 * std::f64::consts::PI, 0.1, 0.2, 0.3];
        let planar = ErrorKind {
            nx: 6,
            quaternion: None,
            angles: 1 << 2,
            attitude: Attitude::RotationVector,
        };
        error(planar, &x, &[0.0; 6], &mut e, Some(&mut jac));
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
        let kind = rigid_body(Attitude::RotationVector);
        tangent(kind, 3, &x0, &x0, &a, &b, 1, &mut at, &mut bt);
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
        error(
            rigid_body(Attitude::VectorPart),
            &x,
            &goal,
            &mut e,
            Some(&mut jac),
        );
        assert!((e[5] - 0.6).abs() < 1e-12);
        // ∂e/∂δϑ = ½ s (L(q_g*) L(q))[:3, :3]: here s = −1 and L(q) has w = −0.8
        assert!((jac[3 * 12 + 3] - 0.4).abs() < 1e-12);
        // the rotation vector of the same attitude: angle 2 atan2(0.6, 0.8) about z
        error(
            rigid_body(Attitude::RotationVector),
            &x,
            &goal,
            &mut e,
            Some(&mut jac),
        );
        let theta = 2.0 * 0.6f64.atan2(0.8);
        assert!((e[5] - theta).abs() < 1e-12 && e[3].abs() < 1e-15);
        // J_r⁻¹ about z: the z row is e_z, the x-y block is (θ/2) cot(θ/2) I + ½[φ]×
        let c = 0.5 * theta / (0.5 * theta).tan();
        assert!((jac[5 * 12 + 5] - 1.0).abs() < 1e-12);
        assert!((jac[3 * 12 + 3] - c).abs() < 1e-12);
        assert!((jac[3 * 12 + 4] + 0.5 * theta).abs() < 1e-12);
    }

    #[test]
    fn a_quaternion_inside_the_state_shifts_the_later_states() {
        // states [a, q (4), b, c] with a wrapped angle c: ne = 6
        let kind = ErrorKind {
            nx: 7,
            quaternion: Some(1),
            angles: 1 << 6,
            attitude: Attitude::RotationVector,
        };
        let x = [1.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.5 * std::f64::consts::PI];
        let mut target = [0.0; 7];
        target[4] = 1.0;
        let mut e = [0.0; 6];
        error(kind, &x, &target, &mut e, None);
        assert_eq!(&e[..5], &[1.0, 0.0, 0.0, 0.0, 2.0]);
        assert!((e[5] + 0.5 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn reduced_gradient_of_a_scalar_integrator() {
        // δx_{k+1} = δx_k + 2 δu_k over N = 2, h = (1, 3), g = (0.5, 0.25):
        // λ_2 = 3, λ_1 = 1 + 3; ∇u_1 = 0.25 + 2·3, ∇u_0 = 0.5 + 2·4
        let d = StageDims {
            horizon: 2,
            ne: 1,
            nu: 1,
            n_keep_out: 0,
        };
        let mut out = QpArrays::new(&d);
        out.h.copy_from_slice(&[1.0, 3.0]);
        out.g.copy_from_slice(&[0.5, 0.25]);
        out.at.copy_from_slice(&[1.0, 1.0]);
        out.bt.copy_from_slice(&[2.0, 2.0]);
        reduced_gradient(2, 1, 1, &mut out);
        assert_eq!(out.grad, vec![8.5, 6.25]);
    }
}
