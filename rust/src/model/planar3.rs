//! The paper's 3DoF planar free flyer (its excitation figure).
//!
//! State `x = [px, py, ψ, vx, vy, ωz]`, input `u = [Fx, Fy, τz]` (inertial-frame
//! force), parameters `θ = [m, Izz]`: `ṗ = v`, `ψ̇ = ωz`, `v̇ = F/m`, `ω̇z = τz/Izz`.

use super::{Model, Scalar};

/// Planar rigid body with uncertain mass and yaw inertia.
#[derive(Clone, Copy, Debug, Default)]
pub struct Planar3;

impl Model for Planar3 {
    super::static_description! {
        name: "Planar3",
        states: ["px", "py", "psi", "vx", "vy", "wz"],
        inputs: ["Fx", "Fy", "tz"],
        params: ["m", "Izz"],
        measured: [3, 4, 5],
        quaternion: None,
        angles: [2],
        positions: [0, 1],
        cyclic: [0, 1, 2],
    }

    super::dual_kernels!(8, 2);

    #[inline(always)]
    fn f<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        xdot[0] = x[3];
        xdot[1] = x[4];
        xdot[2] = x[5];
        xdot[3] = u[0] / theta[0];
        xdot[4] = u[1] / theta[0];
        xdot[5] = u[2] / theta[1];
    }

    #[inline(always)]
    fn vjp<T: Scalar>(
        &self,
        _x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        for i in 0..3 {
            gx[3 + i] += lambda[i];
        }
        let inv_m = theta[0].recip();
        let inv_i = theta[1].recip();
        gu[0] += lambda[3] * inv_m;
        gu[1] += lambda[4] * inv_m;
        gu[2] += lambda[5] * inv_i;
        gtheta[0] -= (lambda[3] * u[0] + lambda[4] * u[1]) * inv_m * inv_m;
        gtheta[1] -= lambda[5] * u[2] * inv_i * inv_i;
    }
}
