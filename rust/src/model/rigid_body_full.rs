//! The 6DoF free flyer with full inertial parameters.
//!
//! State and input as [`RigidBody6`](super::RigidBody6): `x = [r(3), q(4), v(3), ω(3)]`
//! with `r`, `v` the position and world-frame velocity of the body origin `O`
//! (where thrust and torque act and whose velocity is measured), `q` scalar last,
//! `ω` the body rate; `u = [F(3), τ(3)]`, `F` in the world frame
//! ([`ForceFrame::Inertial`]) or the body frame ([`ForceFrame::Body`]), `τ` the
//! torque about `O` in body axes. Parameters
//! `θ = [m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`: the mass, the centre of
//! mass `c` relative to `O` in body axes, and the inertia tensor `I_C` about the
//! centre of mass in body axes by its entries (`Ixy` is the `(0, 1)` entry,
//! `−∫xy dm`, as MuJoCo's `fullinertia` and Pinocchio have it).
//!
//! Newton-Euler about `O`, with `a = Rᵀ v̇` the body-frame acceleration of `O`,
//! `F_b = Rᵀ F` (or `F`) and `I_O = I_C − m [c]ײ`:
//!
//! ```text
//! F_b = m a + m ω̇ × c + m ω × (ω × c)
//! τ   = I_O ω̇ + ω × (I_O ω) + m c × a
//! ```
//!
//! Eliminating `a`: `I_C ω̇ = τ − c × F_b − ω × (I_O ω) + m c × (ω × (ω × c))`.
//! By the Jacobi identity `m ω × ([c]ײ ω) + m c × (ω × (ω × c)) = 0`, so this is
//! Euler's equation about the centre of mass with the moment of `F_b` moved
//! there,
//!
//! ```text
//! I_C ω̇ = τ − c × F_b − ω × (I_C ω),    a = F_b / m − ω × (ω × c) + c × ω̇,
//! ṙ = v,    q̇ = ½ q ⊗ (ω, 0),    v̇ = F / m + R (c × ω̇ − ω × (ω × c))
//! ```
//!
//! (`F / m` is `R F_b / m` written without the round trip through the body frame,
//! so that with `c = 0` and no products of inertia the map is the principal
//! model's to rounding.)

use super::quaternion::{conj, load, matrix, mul, mul_pure, rotate_grad_q};
use super::scalar::{Factor, Fixed};
use super::vec3::{
    add, cross, cross_factor, dot, factor_cross, factor_sym_mul, load3, mat_mul, mat_t_mul, neg,
    sub, sym_inverse, sym_mul, sym_outer,
};
use super::{ForceFrame, Model, Scalar, MAXP, MAX_PREPARED};
use crate::integrate::prepare_theta;

/// 6DoF rigid body with uncertain mass, centre of mass and full inertia tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RigidBody6Full {
    pub force_frame: ForceFrame,
}

impl RigidBody6Full {
    pub fn new(force_frame: ForceFrame) -> Self {
        Self { force_frame }
    }
}

impl Default for RigidBody6Full {
    fn default() -> Self {
        Self::new(ForceFrame::Inertial)
    }
}

/// Indices of the positive parameters: `m`, `Ixx`, `Iyy`, `Izz`.
pub const POSITIVE: [usize; 4] = [0, 4, 5, 6];

/// Number of parameters.
const NP: usize = 10;
/// Values derived from `θ` alone, once per RK4 interval: `I_C⁻¹` (six entries,
/// the layout of the tensor) and `1/m`.
const PREPARED: usize = 7;

/// The parameters of one evaluation: centre of mass and inertia entries, and
/// the prepared `I_C⁻¹` and `1/m` (the mass enters only through `1/m`); on the
/// model's scalar, or [`Fixed`] when no derivative is taken in `θ`.
struct Params<P> {
    c: [P; 3],
    inertia: [P; 6],
    inv_inertia: [P; 6],
    inv_m: P,
}

impl<P: Copy> Params<P> {
    /// From `θ` followed by its prepared values ([`Model::prepare`]).
    #[inline(always)]
    fn load(theta: &[P]) -> Self {
        let t = &theta[..NP + PREPARED];
        Self {
            c: [t[1], t[2], t[3]],
            inertia: [t[4], t[5], t[6], t[7], t[8], t[9]],
            inv_inertia: [t[10], t[11], t[12], t[13], t[14], t[15]],
            inv_m: t[16],
        }
    }
}

impl Params<Fixed> {
    /// From plain `θ` and its prepared values, as [`Fixed`] factors.
    #[inline(always)]
    fn fixed(theta: &[f64]) -> Self {
        let p = Params::load(theta);
        Self {
            c: p.c.map(Fixed),
            inertia: p.inertia.map(Fixed),
            inv_inertia: p.inv_inertia.map(Fixed),
            inv_m: Fixed(p.inv_m),
        }
    }
}

/// The intermediate values of `f` that its VJP reuses.
struct Forward<T> {
    /// The matrix of `rotate(q, ·)`, `R(q)` for a unit `q`.
    r: [[T; 3]; 3],
    /// Force in the body frame `F_b`.
    fb: [T; 3],
    /// Force in the world frame.
    fw: [T; 3],
    /// `I_C ω`.
    h: [T; 3],
    /// `ω̇`.
    wd: [T; 3],
    /// `ω × c`.
    s: [T; 3],
    /// `c × ω̇ − ω × (ω × c)`, the body-frame acceleration of `O` less `F_b / m`.
    a_rel: [T; 3],
}

impl RigidBody6Full {
    /// Forward pass of the translational and rotational dynamics.
    #[inline(always)]
    fn forward<T: Scalar, P: Factor<T>>(
        &self,
        q: &[T; 4],
        w: &[T; 3],
        u: &[T],
        p: &Params<P>,
    ) -> Forward<T> {
        let r = matrix(q);
        let f = load3(&u[..3]);
        let (fb, fw) = match self.force_frame {
            ForceFrame::Inertial => (mat_t_mul(&r, &f), f),
            ForceFrame::Body => (f, mat_mul(&r, &f)),
        };
        let h = factor_sym_mul(&p.inertia, w);
        let b = sub(
            &sub(&load3(&u[3..6]), &factor_cross(&p.c, &fb)),
            &cross(w, &h),
        );
        let wd = factor_sym_mul(&p.inv_inertia, &b);
        let s = cross_factor(w, &p.c);
        let a_rel = sub(&factor_cross(&p.c, &wd), &cross(w, &s));
        Forward {
            r,
            fb,
            fw,
            h,
            wd,
            s,
            a_rel,
        }
    }
}

impl RigidBody6Full {
    /// `ẋ = f(x, u, θ)` at the loaded parameters.
    #[inline(always)]
    fn eval<T: Scalar, P: Factor<T>>(&self, x: &[T], u: &[T], p: &Params<P>, xdot: &mut [T]) {
        let q = load(&x[3..7]);
        let w = load3(&x[10..13]);
        xdot[..3].copy_from_slice(&x[7..10]);
        let qd = mul_pure(&q, &w);
        for i in 0..4 {
            xdot[3 + i] = qd[i] * 0.5;
        }
        let fwd = self.forward(&q, &w, u, p);
        let ra = mat_mul(&fwd.r, &fwd.a_rel);
        for i in 0..3 {
            xdot[7 + i] = p.inv_m.times(fwd.fw[i]) + ra[i];
            xdot[10 + i] = fwd.wd[i];
        }
    }
}

impl Model for RigidBody6Full {
    super::static_description! {
        name: "RigidBody6",
        states: ["rx", "ry", "rz", "qx", "qy", "qz", "qw", "vx", "vy", "vz", "wx", "wy", "wz"],
        inputs: ["Fx", "Fy", "Fz", "tx", "ty", "tz"],
        params: ["m", "cx", "cy", "cz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"],
        measured: [7, 8, 9, 10, 11, 12],
        quaternion: Some(3),
        angles: [],
        positions: [0, 1, 2],
        cyclic: [0, 1, 2],
    }

    super::dual_kernels!(26, 10);

    fn is_positive(&self, l: usize) -> bool {
        POSITIVE.contains(&l)
    }

    const MAX_LANES: usize = 13;

    const PREPARED: usize = PREPARED;

    #[inline(always)]
    fn prepare<T: Scalar>(&self, theta: &[T], prepared: &mut [T]) {
        prepared[..6].copy_from_slice(&sym_inverse(&[
            theta[4], theta[5], theta[6], theta[7], theta[8], theta[9],
        ]));
        prepared[6] = theta[0].recip();
    }

    fn structure(&self) -> u64 {
        2 + self.force_frame as u64
    }

    #[inline(always)]
    fn f<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        let mut buf = [T::zero(); MAXP + MAX_PREPARED];
        self.f_prepared(x, u, prepare_theta(self, theta, &mut buf), xdot);
    }

    #[inline(always)]
    fn vjp<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        let mut buf = [T::zero(); MAXP + MAX_PREPARED];
        let theta = prepare_theta(self, theta, &mut buf);
        self.vjp_prepared(x, u, theta, lambda, gx, gu, gtheta);
    }

    #[inline(always)]
    fn f_prepared<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        self.eval(x, u, &Params::load(theta), xdot);
    }

    #[inline(always)]
    fn f_fixed<T: Scalar>(&self, x: &[T], u: &[T], theta: &[f64], xdot: &mut [T]) {
        self.eval(x, u, &Params::fixed(theta), xdot);
    }

    #[inline(always)]
    fn vjp_prepared<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        let q = load(&x[3..7]);
        let w = load3(&x[10..13]);
        let p = Params::load(theta);
        let fwd = self.forward(&q, &w, u, &p);
        for i in 0..3 {
            gx[7 + i] += lambda[i];
        }
        attitude_vjp(&q, &w, &lambda[3..7], gx);
        let mut g = Grad::<T>::default();
        let abar = self.velocity_vjp(&q, u, &p, &fwd, &load3(&lambda[7..10]), &mut g);
        let wd_bar = add(
            &load3(&lambda[10..13]),
            &offset_vjp(&w, &p, &fwd, &abar, &mut g),
        );
        let fb_bar = rotation_vjp(&w, &p, &fwd, &wd_bar, &mut g);
        self.body_force_vjp(&q, &fwd.r, u, &fb_bar, &mut g);
        for i in 0..4 {
            gx[3 + i] += g.q[i];
        }
        for i in 0..3 {
            gx[10 + i] += g.w[i];
            gu[i] += g.f[i];
            gu[3 + i] += g.tau[i];
            gtheta[1 + i] += g.c[i];
        }
        gtheta[0] += g.m;
        for i in 0..6 {
            gtheta[4 + i] += g.inertia[i];
        }
    }
}

/// Adjoints accumulated by the stages of the VJP.
struct Grad<T> {
    q: [T; 4],
    w: [T; 3],
    /// Of the force input `u[0..3]`.
    f: [T; 3],
    tau: [T; 3],
    m: T,
    c: [T; 3],
    inertia: [T; 6],
}

impl<T: Scalar> Default for Grad<T> {
    fn default() -> Self {
        let z = T::zero();
        Self {
            q: [z; 4],
            w: [z; 3],
            f: [z; 3],
            tau: [z; 3],
            m: z,
            c: [z; 3],
            inertia: [z; 6],
        }
    }
}

#[inline(always)]
fn add_to<T: Scalar, const N: usize>(acc: &mut [T; N], v: &[T; N]) {
    for i in 0..N {
        acc[i] += v[i];
    }
}

/// `q̇ = ½ q ⊗ ω̃`: `∂/∂q` is right-multiplication by `ω̃` (transpose: by `ω̃*`),
/// `∂/∂ω̃` left-multiplication by `q` (transpose: by `q*`).
#[inline(always)]
fn attitude_vjp<T: Scalar>(q: &[T; 4], w: &[T; 3], lq: &[T], gx: &mut [T]) {
    let lq = load(lq);
    let gq = mul_pure(&lq, &neg(w));
    let gw = mul(&conj(q), &lq);
    for i in 0..4 {
        gx[3 + i] += gq[i] * 0.5;
    }
    for i in 0..3 {
        gx[10 + i] += gw[i] * 0.5;
    }
}

/// `a_rel = c × ω̇ − ω × s`, `s = ω × c`: adds the adjoints of `c` and `ω`
/// and returns that of `ω̇`. (For `z = a × b`: `ā = b × z̄`, `b̄ = z̄ × a`.)
#[inline(always)]
fn offset_vjp<T: Scalar>(
    w: &[T; 3],
    p: &Params<T>,
    fwd: &Forward<T>,
    abar: &[T; 3],
    g: &mut Grad<T>,
) -> [T; 3] {
    add_to(&mut g.c, &cross(&fwd.wd, abar));
    let wd_bar = cross(abar, &p.c);
    let tbar = neg(abar);
    add_to(&mut g.w, &cross(&fwd.s, &tbar));
    let sbar = cross(&tbar, w);
    add_to(&mut g.w, &cross(&p.c, &sbar));
    add_to(&mut g.c, &cross(&sbar, w));
    wd_bar
}

/// `ω̇ = I_C⁻¹ b`, `b = τ − c × F_b − ω × h`, `h = I_C ω`: from the adjoint of
/// `ω̇`, adds those of `τ`, `c`, `ω`, `I_C` and returns that of `F_b`.
///
/// The solve: `b̄ = I_C⁻¹ ω̇̄` and `Ī_C = −b̄ ω̇ᵀ`; the product: `ω̄ = I_C h̄`,
/// `Ī_C = h̄ ωᵀ`; each symmetrized into the six entries by [`sym_outer`].
#[inline(always)]
fn rotation_vjp<T: Scalar>(
    w: &[T; 3],
    p: &Params<T>,
    fwd: &Forward<T>,
    wd_bar: &[T; 3],
    g: &mut Grad<T>,
) -> [T; 3] {
    let bbar = sym_mul(&p.inv_inertia, wd_bar);
    add_to(&mut g.tau, &bbar);
    let ebar = neg(&bbar);
    add_to(&mut g.c, &cross(&fwd.fb, &ebar));
    let fb_bar = cross(&ebar, &p.c);
    add_to(&mut g.w, &cross(&fwd.h, &ebar));
    let hbar = cross(&ebar, w);
    add_to(&mut g.w, &sym_mul(&p.inertia, &hbar));
    let di = sub6(&sym_outer(&hbar, w), &sym_outer(&bbar, &fwd.wd));
    add_to(&mut g.inertia, &di);
    fb_bar
}

#[inline(always)]
fn sub6<T: Scalar>(a: &[T; 6], b: &[T; 6]) -> [T; 6] {
    let mut out = *a;
    for i in 0..6 {
        out[i] -= b[i];
    }
    out
}

impl RigidBody6Full {
    /// `v̇ = F_w / m + R(q) a_rel`: adds the adjoints of `q`, `m` and the force
    /// input through `F_w`; returns the adjoint of `a_rel`.
    #[inline(always)]
    fn velocity_vjp<T: Scalar>(
        &self,
        q: &[T; 4],
        u: &[T],
        p: &Params<T>,
        fwd: &Forward<T>,
        lv: &[T; 3],
        g: &mut Grad<T>,
    ) -> [T; 3] {
        let inv_m = p.inv_m;
        let abar = mat_t_mul(&fwd.r, lv);
        g.m -= dot(lv, &fwd.fw) * inv_m * inv_m;
        // λ·R(q)v has q-gradient rotate_grad_q(q, v, λ): one for R a_rel (+ R F / m)
        let rotated = match self.force_frame {
            ForceFrame::Inertial => {
                add_to(&mut g.f, &[lv[0] * inv_m, lv[1] * inv_m, lv[2] * inv_m]);
                fwd.a_rel
            }
            ForceFrame::Body => {
                add_to(
                    &mut g.f,
                    &[abar[0] * inv_m, abar[1] * inv_m, abar[2] * inv_m],
                );
                let f = load3(&u[..3]);
                add(&fwd.a_rel, &[f[0] * inv_m, f[1] * inv_m, f[2] * inv_m])
            }
        };
        add_to(&mut g.q, &rotate_grad_q(q, &rotated, lv));
        abar
    }

    /// `F_b = R(q)ᵀ F` (inertial) or `F` (body): adds the adjoints of `q` and
    /// the force input from that of `F_b` (`F̄_bᵀ Rᵀ F = Fᵀ R F̄_b`).
    #[inline(always)]
    fn body_force_vjp<T: Scalar>(
        &self,
        q: &[T; 4],
        r: &[[T; 3]; 3],
        u: &[T],
        fb_bar: &[T; 3],
        g: &mut Grad<T>,
    ) {
        match self.force_frame {
            ForceFrame::Inertial => {
                let f = load3(&u[..3]);
                add_to(&mut g.q, &rotate_grad_q(q, fb_bar, &f));
                add_to(&mut g.f, &mat_mul(r, fb_bar));
            }
            ForceFrame::Body => add_to(&mut g.f, fb_bar),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::quaternion::rotate;
    use crate::model::vec3::sym_solve;
    use crate::model::RigidBody6;
    use nalgebra::{Const, U1};
    use num_dual::DualSVec64;

    const TH: [f64; 10] = [9.7, 0.05, -0.03, 0.08, 7.0, 7.5, 10.0, 0.3, -0.2, 0.4];
    const U: [f64; 6] = [0.3, -0.1, 0.2, 0.05, -0.04, 0.02];

    fn state() -> Vec<f64> {
        let (s, c) = (0.3f64.sin(), 0.3f64.cos());
        let n = 14f64.sqrt();
        vec![
            0.4,
            -0.2,
            0.1,
            s / n,
            2.0 * s / n,
            3.0 * s / n,
            c,
            0.05,
            -0.02,
            0.03,
            0.1,
            -0.2,
            0.15,
        ]
    }

    fn frames() -> [ForceFrame; 2] {
        [ForceFrame::Inertial, ForceFrame::Body]
    }

    /// λᵀ J from a 29-direction dual Jacobian, against the hand-written VJP.
    #[test]
    fn vjp_matches_dual_jacobian() {
        const D: usize = 29;
        let seed = |re: f64, i: usize| DualSVec64::<D>::from_re(re).derivative(i);
        // a non-unit quaternion: the VJP must be of the polynomial map
        let mut x = state();
        x[3..7].iter_mut().for_each(|q| *q *= 1.01);
        for frame in frames() {
            let model = RigidBody6Full::new(frame);
            let xd: Vec<_> = (0..13).map(|i| seed(x[i], i)).collect();
            let ud: Vec<_> = (0..6).map(|i| seed(U[i], 13 + i)).collect();
            let td: Vec<_> = (0..10).map(|i| seed(TH[i], 19 + i)).collect();
            let mut out = vec![DualSVec64::<D>::from_re(0.0); 13];
            model.f(&xd, &ud, &td, &mut out);
            let lam: Vec<f64> = (0..13).map(|i| ((i * 7 % 5) as f64) - 1.7).collect();
            let mut expect = [0.0; D];
            for i in 0..13 {
                let g = out[i].eps.unwrap_generic(Const::<D>, U1);
                for c in 0..D {
                    expect[c] += lam[i] * g[c];
                }
                for c in 0..3 {
                    assert_eq!(g[c], 0.0, "f[{i}] depends on the position {c}");
                }
            }
            let (mut gx, mut gu, mut gt) = (vec![0.0; 13], vec![0.0; 6], vec![0.0; 10]);
            model.vjp(&x, &U, &TH, &lam, &mut gx, &mut gu, &mut gt);
            let got: Vec<f64> = gx.into_iter().chain(gu).chain(gt).collect();
            for c in 0..D {
                let err = (got[c] - expect[c]).abs();
                assert!(
                    err < 1e-12 * (1.0 + expect[c].abs()),
                    "{frame:?} {c}: {err:e}"
                );
            }
        }
    }

    /// Fixed parameters give the values and state derivatives of parameters
    /// lifted to constants (the products are the same, less the zero terms).
    #[test]
    fn fixed_parameters_equal_constant_ones() {
        use crate::jet::Jet;
        const D: usize = 19;
        let x = state();
        for frame in frames() {
            let model = RigidBody6Full::new(frame);
            let xd: Vec<Jet<D>> = (0..13).map(|i| Jet::variable(x[i], i)).collect();
            let ud: Vec<Jet<D>> = (0..6).map(|j| Jet::variable(U[j], 13 + j)).collect();
            let mut buf = [0.0; MAXP + MAX_PREPARED];
            let tf = prepare_theta(&model, &TH, &mut buf);
            let lifted: Vec<Jet<D>> = tf.iter().map(|&t| Jet::constant(t)).collect();
            let (mut a, mut b) = (vec![Jet::constant(0.0); 13], vec![Jet::constant(0.0); 13]);
            model.f_fixed(&xd, &ud, tf, &mut a);
            model.f_prepared(&xd, &ud, &lifted, &mut b);
            assert_eq!(a, b, "{frame:?}");
            assert!(a[10].eps.iter().any(|&e| e != 0.0));
        }
    }

    fn principal_theta(th: &[f64; 10]) -> [f64; 4] {
        [th[0], th[4], th[5], th[6]]
    }

    fn embedded(th4: &[f64; 4]) -> [f64; 10] {
        [th4[0], 0.0, 0.0, 0.0, th4[1], th4[2], th4[3], 0.0, 0.0, 0.0]
    }

    /// `c = 0` and no products: the principal model's `f` and rollout.
    #[test]
    fn without_offset_and_products_equals_principal() {
        let th4 = principal_theta(&TH);
        let th10 = embedded(&th4);
        let u: Vec<f64> = (0..6 * 5).map(|i| 0.3 * (i as f64 * 0.7).sin()).collect();
        for frame in frames() {
            let (full, prin) = (RigidBody6Full::new(frame), RigidBody6::new(frame));
            let (mut a, mut b) = (vec![0.0; 13], vec![0.0; 13]);
            full.f(&state(), &U, &th10, &mut a);
            prin.f(&state(), &U, &th4, &mut b);
            for i in 0..13 {
                assert!((a[i] - b[i]).abs() <= 1e-14 * (1.0 + b[i].abs()), "f[{i}]");
            }
            let rf = full.rollout(&state(), &u, &th10, 0.7, 2).unwrap();
            let rp = prin.rollout(&state(), &u, &th4, 0.7, 2).unwrap();
            let close = |p: &[f64], q: &[f64]| {
                p.iter()
                    .zip(q)
                    .all(|(p, q)| (p - q).abs() <= 1e-14 * (1.0 + q.abs()))
            };
            assert!(close(&rf.x, &rp.x) && close(&rf.a, &rp.a) && close(&rf.b, &rp.b));
            // Θ and φ: the principal parameters' columns
            let cols = |t: &[f64]| -> Vec<f64> {
                t.chunks(10)
                    .flat_map(|r| [r[0], r[4], r[5], r[6]])
                    .collect()
            };
            assert!(close(&cols(&rf.theta_jac), &rp.theta_jac));
            assert!(close(&cols(&rf.phi), &rp.phi));
        }
    }

    /// The elimination as first written, with `I_O = I_C − m [c]ײ`:
    /// `I_C ω̇ = τ − c × F_b − ω × (I_O ω) + m c × (ω × (ω × c))`.
    #[test]
    fn euler_about_the_centre_of_mass_is_the_newton_euler_elimination() {
        let x = state();
        let model = RigidBody6Full::new(ForceFrame::Body);
        let mut xd = vec![0.0; 13];
        model.f(&x, &U, &TH, &mut xd);
        let mut buf = [0.0; MAXP + MAX_PREPARED];
        let p = Params::load(prepare_theta(&model, &TH, &mut buf));
        let (w, c, m) = (load3(&x[10..13]), p.c, TH[0]);
        let fb = load3(&U[..3]);
        let cc = |v: &[f64; 3]| cross(&c, &cross(&c, v));
        let io_w = sub(&sym_mul(&p.inertia, &w), &cc(&w).map(|v| v * m));
        let wcc = cross(&c, &cross(&w, &cross(&w, &c))).map(|v| v * m);
        let rhs = add(
            &sub(&sub(&load3(&U[3..6]), &cross(&c, &fb)), &cross(&w, &io_w)),
            &wcc,
        );
        let wd = sym_solve(&p.inertia, &rhs);
        for i in 0..3 {
            assert!((wd[i] - xd[10 + i]).abs() < 1e-14, "ω̇[{i}]");
        }
        // and both Newton-Euler equations about O hold with a = Rᵀ v̇
        let q = load(&x[3..7]);
        let a = rotate(&conj(&q), &xd[7..10]);
        let wdv = load3(&xd[10..13]);
        let force = add(&add(&a, &cross(&wdv, &c)), &cross(&w, &cross(&w, &c))).map(|v| v * m);
        let io = |v: &[f64; 3]| sub(&sym_mul(&p.inertia, v), &cc(v).map(|e| e * m));
        let torque = add(
            &add(&io(&wdv), &cross(&w, &io(&w))),
            &cross(&c, &a).map(|v| v * m),
        );
        for i in 0..3 {
            assert!((force[i] - fb[i]).abs() < 1e-13, "force {i}");
            assert!((torque[i] - U[3 + i]).abs() < 1e-13, "torque {i}");
        }
    }

    #[test]
    fn positive_parameters_and_structure() {
        let m = RigidBody6Full::default();
        let pos: Vec<usize> = (0..10).filter(|&l| m.is_positive(l)).collect();
        assert_eq!(pos, POSITIVE);
        let s = [
            RigidBody6::new(ForceFrame::Inertial).structure(),
            RigidBody6::new(ForceFrame::Body).structure(),
            RigidBody6Full::new(ForceFrame::Inertial).structure(),
            RigidBody6Full::new(ForceFrame::Body).structure(),
        ];
        assert_eq!(s, [0, 1, 2, 3]);
    }

    #[test]
    fn physical_check_names_the_violation() {
        use crate::ukf::PhysicalParameters;
        let m = RigidBody6Full::default();
        assert!(m.check_physical("theta", &TH).is_ok());
        // a thin plate is on the boundary and accepted
        let plate = [1.0, 0.3, 0.0, 0.0, 5.0, 5.0, 10.0, 0.0, 0.0, 0.0];
        assert!(m.check_physical("theta", &plate).is_ok());
        let mut bad = TH;
        bad[7] = 8.0; // |Ixy| > sqrt(Ixx Iyy): not positive definite
        let e = m.check_physical("theta", &bad).unwrap_err().to_string();
        assert!(e.contains("not positive definite"), "{e}");
        let tri = [1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 3.0, 0.0, 0.0, 0.0];
        let e = m.check_physical("theta", &tri).unwrap_err().to_string();
        assert!(e.contains("triangle inequality"), "{e}");
        assert!(
            e.starts_with("theta: expected a physical rigid body"),
            "{e}"
        );
        let mut neg = TH;
        neg[0] = -1.0;
        assert!(m.check_physical("theta", &neg).is_err());
        assert!(m.project(&bad, &[0.0; 100]).is_none());
    }
}
