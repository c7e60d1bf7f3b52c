//! The paper's 3DoF planar free flyer (its excitation figure).
//!
//! State `x = [px, py, ψ, vx, vy, ωz]`, input `u = [Fx, Fy, τz]` (inertial-frame
//! force), parameters `θ = [m, Izz]`: `ṗ = v`, `ψ̇ = ωz`, `v̇ = F/m`, `ω̇z = τz/Izz`.

use super::{Model, Scalar};

/// Planar rigid body with uncertain mass and yaw inertia.
#[derive(Clone, Copy, Debug, Default)]
pub struct Planar3;

impl Model for Planar3 {
    const NX: usize = 6;
    const NU: usize = 3;
    const NP: usize = 2;
    const NAME: &'static str = "Planar3";
    const STATE_NAMES: &'static [&'static str] = &["px", "py", "psi", "vx", "vy", "wz"];
    const INPUT_NAMES: &'static [&'static str] = &["Fx", "Fy", "tz"];
    const PARAM_NAMES: &'static [&'static str] = &["m", "Izz"];
    const MEASURED: &'static [usize] = &[3, 4, 5];
    const QUATERNION: Option<usize> = None;

    const CYCLIC: &'static [usize] = &[0, 1, 2];
    const ANGLES: &'static [usize] = &[2];
    const POSITIONS: &'static [usize] = &[0, 1];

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
