//! Log-Cholesky coordinates of a rigid body's inertial parameters.
//!
//! Rucker and Wensing, *Smooth parameterization of rigid-body inertia*, RA-L
//! 2022. The pseudo-inertia `J = [[Σ, h], [hᵀ, m]]` (Σ the second moment
//! `∫ r rᵀ dm` about the body origin, `h = m c`) is positive definite exactly
//! when the body is physical, and `J = U Uᵀ` with
//!
//! ```text
//! U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]
//! ```
//!
//! so every real `η = [α, d1, d2, d3, s12, s23, s13, t1, t2, t3]` (Pinocchio's
//! `LogCholeskyParameters` order) is a physical body: `m = e^{2α}`, `c = t`, and
//! the second moment about the centre of mass `Σ_C = m Ū Ūᵀ` (Ū the upper-left
//! block of `U / e^α`), from which `I_C = tr(Σ_C) 1 − Σ_C`. The inverse is the
//! Cholesky factorization of `Σ_C / m` in reverse order (upper triangular).
//!
//! Parameters in the full layout `θ = [m, cx, cy, cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`.

use crate::model::Scalar;

/// `θ` of log-Cholesky coordinates `eta` (any real vector of length 10).
#[inline]
pub fn to_theta<T: Scalar>(eta: &[T], theta: &mut [T]) {
    let m = (eta[0] * 2.0).exp();
    let (u11, u22, u33) = (eta[1].exp(), eta[2].exp(), eta[3].exp());
    let (s12, s23, s13) = (eta[4], eta[5], eta[6]);
    // A = Ū Ūᵀ, Σ_C = m A.
    let a00 = u11 * u11 + s12 * s12 + s13 * s13;
    let a01 = s12 * u22 + s13 * s23;
    let a02 = s13 * u33;
    let a11 = u22 * u22 + s23 * s23;
    let a12 = s23 * u33;
    let a22 = u33 * u33;
    theta[0] = m;
    theta[1..4].copy_from_slice(&eta[7..10]);
    theta[4] = m * (a11 + a22);
    theta[5] = m * (a00 + a22);
    theta[6] = m * (a00 + a11);
    theta[7] = -(m * a01);
    theta[8] = -(m * a02);
    theta[9] = -(m * a12);
}

/// Log-Cholesky coordinates of a physical `θ` (the caller checks that it is:
/// a non-physical one gives NaN).
pub fn to_eta(theta: &[f64], eta: &mut [f64]) {
    let m = theta[0];
    let (ixx, iyy, izz) = (theta[4], theta[5], theta[6]);
    let half_trace = 0.5 * (ixx + iyy + izz);
    // A = Σ_C / m with Σ_C = ½ tr(I_C) 1 − I_C.
    let a00 = (half_trace - ixx) / m;
    let a11 = (half_trace - iyy) / m;
    let a22 = (half_trace - izz) / m;
    let (a01, a02, a12) = (-theta[7] / m, -theta[8] / m, -theta[9] / m);
    let u33 = a22.sqrt();
    let s23 = a12 / u33;
    let s13 = a02 / u33;
    let u22 = (a11 - s23 * s23).sqrt();
    let s12 = (a01 - s13 * s23) / u22;
    let u11 = (a00 - s12 * s12 - s13 * s13).sqrt();
    eta[0] = 0.5 * m.ln();
    eta[1] = u11.ln();
    eta[2] = u22.ln();
    eta[3] = u33.ln();
    eta[4] = s12;
    eta[5] = s23;
    eta[6] = s13;
    eta[7..10].copy_from_slice(&theta[1..4]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_principal_case() {
        // An Astrobee-like body with an offset and products.
        let theta = [9.6, 0.02, -0.05, 0.1, 0.15, 0.14, 0.16, 0.01, -0.005, 0.002];
        let mut eta = [0.0; 10];
        to_eta(&theta, &mut eta);
        let mut back = [0.0; 10];
        to_theta(&eta, &mut back);
        for i in 0..10 {
            assert!((back[i] - theta[i]).abs() < 1e-14, "{i}: {back:?}");
        }
        // Principal, centred: s = 0, t = 0.
        let theta = [2.0, 0.0, 0.0, 0.0, 3.0, 4.0, 5.0, 0.0, 0.0, 0.0];
        to_eta(&theta, &mut eta);
        assert!(eta[4..].iter().all(|&e| e == 0.0), "{eta:?}");
        // Σ_C = diag(3, 2, 1) → A = diag(1.5, 1, 0.5)
        assert!((eta[1] - 0.5 * 1.5f64.ln()).abs() < 1e-15);
        assert!((eta[3] - 0.5 * 0.5f64.ln()).abs() < 1e-15);
    }

    #[test]
    fn every_real_vector_is_a_physical_body() {
        let mut state = 12345u64;
        let mut rand = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 6.0 - 3.0
        };
        for _ in 0..1000 {
            let eta: Vec<f64> = (0..10).map(|_| rand()).collect();
            let mut t = [0.0; 10];
            to_theta(&eta, &mut t);
            let (ixx, iyy, izz) = (t[4], t[5], t[6]);
            assert!(t[0] > 0.0 && ixx > 0.0 && iyy > 0.0 && izz > 0.0);
            assert!(ixx + iyy > izz && ixx + izz > iyy && iyy + izz > ixx);
            let i = nalgebra::Matrix3::new(ixx, t[7], t[8], t[7], iyy, t[9], t[8], t[9], izz);
            assert!(i.cholesky().is_some(), "{t:?}");
        }
    }
}
