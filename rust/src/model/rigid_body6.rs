//! The paper's 6DoF free flyer.
//!
//! State `x = [r(3), q(4), v(3), ω(3)]`, input `u = [F(3), τ(3)]`, parameters
//! `θ = [m, Ixx, Iyy, Izz]` (principal inertias, body frame):
//!
//! ```text
//! ṙ = v,   q̇ = ½ q ⊗ (ω, 0),   v̇ = F/m  (or R(q) F / m),   ω̇ = I⁻¹ (τ − ω × I ω)
//! ```

use super::quaternion::{conj, load, mul, pure, rotate};
use super::{Model, Scalar};

/// Frame in which the force input `F` is expressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceFrame {
    /// `v̇ = F / m` (the paper's equations).
    Inertial,
    /// `v̇ = R(q) F / m` (body-fixed thrusters).
    Body,
}

/// 6DoF rigid body with uncertain mass and principal inertias.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RigidBody6 {
    pub force_frame: ForceFrame,
}

impl RigidBody6 {
    pub fn new(force_frame: ForceFrame) -> Self {
        Self { force_frame }
    }
}

impl Default for RigidBody6 {
    fn default() -> Self {
        Self::new(ForceFrame::Inertial)
    }
}

impl Model for RigidBody6 {
    super::static_description! {
        name: "RigidBody6",
        states: ["rx", "ry", "rz", "qx", "qy", "qz", "qw", "vx", "vy", "vz", "wx", "wy", "wz"],
        inputs: ["Fx", "Fy", "Fz", "tx", "ty", "tz"],
        params: ["m", "Ixx", "Iyy", "Izz"],
        measured: [7, 8, 9, 10, 11, 12],
        quaternion: Some(3),
        angles: [],
        positions: [0, 1, 2],
        cyclic: [0, 1, 2],
    }

    super::dual_kernels!(20, 4);

    fn structure(&self) -> u64 {
        self.force_frame as u64
    }

    #[inline(always)]
    fn f<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        let q = load(&x[3..7]);
        let w = &x[10..13];
        let m = theta[0];
        let inertia = [theta[1], theta[2], theta[3]];
        // ṙ = v
        xdot[..3].copy_from_slice(&x[7..10]);
        // q̇ = ½ q ⊗ (ω, 0)
        let qd = mul(&q, &pure(w));
        for i in 0..4 {
            xdot[3 + i] = qd[i] * 0.5;
        }
        // v̇ = F/m or R(q)F/m
        let force = match self.force_frame {
            ForceFrame::Inertial => [u[0], u[1], u[2]],
            ForceFrame::Body => rotate(&q, &u[..3]),
        };
        for i in 0..3 {
            xdot[7 + i] = force[i] / m;
        }
        // ω̇ = I⁻¹ (τ − ω × Iω)
        let h = [inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]];
        let c = cross(w, &h);
        for i in 0..3 {
            xdot[10 + i] = (u[3 + i] - c[i]) / inertia[i];
        }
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
        let q = load(&x[3..7]);
        let w = &x[10..13];
        let m = theta[0];
        let inertia = [theta[1], theta[2], theta[3]];
        let half = T::from(0.5);
        // ṙ = v
        for i in 0..3 {
            gx[7 + i] += lambda[i];
        }
        // q̇ = ½ q ⊗ ω̃: ∂/∂q is right-multiplication by ω̃, whose transpose is by ω̃*;
        // ∂/∂ω̃ is left-multiplication by q, whose transpose is by q*.
        let lq = load(&lambda[3..7]);
        let gq = mul(&lq, &conj(&pure(w)));
        let gw = mul(&conj(&q), &lq);
        for i in 0..4 {
            gx[3 + i] += gq[i] * half;
        }
        for i in 0..3 {
            gx[10 + i] += gw[i] * half;
        }
        // v̇ = F/m or R(q)F/m
        let lv = &lambda[7..10];
        let inv_m = m.recip();
        match self.force_frame {
            ForceFrame::Inertial => {
                let mut dot = T::zero();
                for i in 0..3 {
                    gu[i] += lv[i] * inv_m;
                    dot += lv[i] * u[i];
                }
                gtheta[0] -= dot * inv_m * inv_m;
            }
            ForceFrame::Body => {
                // λ·(q F̃ q*) has gradient q* λ̃ q in F and −2 λ̃ ⊗ q ⊗ F̃ in q.
                let gf = rotate(&conj(&q), lv);
                let gqf = mul(&mul(&pure(lv), &q), &pure(&u[..3]));
                let rf = rotate(&q, &u[..3]);
                let mut dot = T::zero();
                for i in 0..3 {
                    gu[i] += gf[i] * inv_m;
                    dot += lv[i] * rf[i];
                }
                for i in 0..4 {
                    gx[3 + i] -= gqf[i] * inv_m * 2.0;
                }
                gtheta[0] -= dot * inv_m * inv_m;
            }
        }
        // ω̇_i = a_i / I_i with a = τ − ω × h, h = I ω
        let lw = &lambda[10..13];
        let h = [inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]];
        let c = cross(w, &h);
        let mut mu = [T::zero(); 3];
        for i in 0..3 {
            mu[i] = lw[i] / inertia[i];
            gu[3 + i] += mu[i];
            let a = u[3 + i] - c[i];
            gtheta[1 + i] -= mu[i] * a / inertia[i];
        }
        // c̄ = −μ; c = ω × h ⇒ ω̄ += h × c̄, h̄ = c̄ × ω
        let cbar = [-mu[0], -mu[1], -mu[2]];
        let wbar = cross(&h, &cbar);
        let hbar = cross(&cbar, w);
        for i in 0..3 {
            gx[10 + i] += wbar[i] + inertia[i] * hbar[i];
            gtheta[1 + i] += w[i] * hbar[i];
        }
    }
}

#[inline(always)]
fn cross<T: Scalar>(a: &[T], b: &[T]) -> [T; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
