//! Linear feedback about a plan: the gains of an unconstrained LQ problem, and
//! a plan flown closed loop on the model with them.
//!
//! The planner uses both on every real-time step whose shifted warm start no
//! longer fits the state the robot reached (the shifted plan flown closed loop
//! about its predicted states), and for the globalization's feedback guess (the
//! goal's LQR flown from the current state).
//!
//! Error coordinates are those of the planner: a model with a scalar-last
//! quaternion at `x[q..q+4]` has `nx − 1` of them, the attitude difference
//! `δϑ = 2 s·vec(q_ref* ⊗ q)/|q_ref|²` with the short-way sign `s` (that of the
//! scalar part), the angle states wrapped to `[−π, π]`, plain differences
//! otherwise.

use crate::error::{FimError, Result};
use crate::integrate;
use crate::model::Model;
use nalgebra::{DMatrix, DMatrixView};

/// Gains `K_k` (`δu_k = K_k δx_k`, row-major `(n, nu, ne)`) of the LQ problem
/// `Σ ½ δx_{k+1}ᵀ H_k δx_{k+1} + ½ δu_kᵀ H_u δu_k` subject to
/// `δx_{k+1} = Ã_k δx_k + B̃_k δu_k`, by the backward Riccati recursion.
///
/// `h`: `(n, ne, ne)`, `hu`: `(nu, nu)`, `at`: `(n, ne, ne)`, `bt`: `(n, ne, nu)`.
///
/// # Errors
/// Wrong lengths, non-finite data, or a singular `H_u + B̃ᵀ S B̃`.
pub fn lqr_gains(
    n: usize,
    ne: usize,
    nu: usize,
    h: &[f64],
    hu: &[f64],
    at: &[f64],
    bt: &[f64],
) -> Result<Vec<f64>> {
    for (what, data, want) in [
        ("H", h, n * ne * ne),
        ("Hu", hu, nu * nu),
        ("At", at, n * ne * ne),
        ("Bt", bt, n * ne * nu),
    ] {
        if data.len() != want {
            return Err(FimError::shape(what, format!("{want} entries"), data.len()));
        }
        crate::error::check_finite(what, data)?;
    }
    // block k of a stack of row-major r x c matrices
    let view = |s: &[f64], k: usize, r: usize, c: usize| -> DMatrix<f64> {
        DMatrixView::from_slice(&s[k * r * c..(k + 1) * r * c], c, r).transpose()
    };
    let hu = view(hu, 0, nu, nu);
    let mut s = view(h, n.saturating_sub(1), ne, ne);
    let mut gains = vec![0.0; n * nu * ne];
    for k in (0..n).rev() {
        let (a, b) = (view(at, k, ne, ne), view(bt, k, ne, nu));
        let sb = &s * &b;
        let quu = &hu + b.transpose() * &sb;
        let qux = sb.transpose() * &a;
        let kk = -quu
            .lu()
            .solve(&qux)
            .filter(|m: &DMatrix<f64>| m.iter().all(|v| v.is_finite()))
            .ok_or_else(|| FimError::Numerical {
                what: "lqr_gains".into(),
                reason: format!("H_u + B̃ᵀ S B̃ is singular at interval {k}"),
            })?;
        for (r, row) in gains[k * nu * ne..(k + 1) * nu * ne]
            .chunks_mut(ne)
            .enumerate()
        {
            for (c, g) in row.iter_mut().enumerate() {
                *g = kk[(r, c)];
            }
        }
        if k > 0 {
            let next = view(h, k - 1, ne, ne) + a.transpose() * &s * &a + qux.transpose() * &kk;
            s = (&next + next.transpose()) * 0.5;
        }
    }
    Ok(gains)
}

/// `x ⊖ x_ref` in the planner's error coordinates (see the module docs);
/// `d` has `nx − 1` entries with a quaternion, `nx` without.
pub fn state_difference(
    quaternion: Option<usize>,
    angles: &[usize],
    x: &[f64],
    xref: &[f64],
    d: &mut [f64],
) {
    let nx = x.len();
    match quaternion {
        None => {
            for i in 0..nx {
                d[i] = x[i] - xref[i];
            }
        }
        Some(q) => {
            for i in (0..nx).filter(|i| !(q..q + 4).contains(i)) {
                d[if i < q { i } else { i - 1 }] = x[i] - xref[i];
            }
            let (qx, qy, qz, qw) = (x[q], x[q + 1], x[q + 2], x[q + 3]);
            let (rx, ry, rz, rw) = (xref[q], xref[q + 1], xref[q + 2], xref[q + 3]);
            // vec(r* ⊗ q) = r_w q_v − q_w r_v − r_v × q_v, scalar part r_w q_w + r_v·q_v
            let vec = [
                rw * qx - qw * rx - (ry * qz - rz * qy),
                rw * qy - qw * ry - (rz * qx - rx * qz),
                rw * qz - qw * rz - (rx * qy - ry * qx),
            ];
            let sign = if rw * qw + rx * qx + ry * qy + rz * qz >= 0.0 {
                1.0
            } else {
                -1.0
            };
            let scale = 2.0 * sign / (rx * rx + ry * ry + rz * rz + rw * rw);
            for i in 0..3 {
                d[q + i] = scale * vec[i];
            }
        }
    }
    for &a in angles {
        let i = match quaternion {
            Some(q) if a > q => a - 1,
            _ => a,
        };
        d[i] = d[i].sin().atan2(d[i].cos());
    }
}

/// `u_j = clip(U_j + K_j (x_j ⊖ X_ref,j), u_min, u_max)` flown on the model
/// from `x0` (`x_{j+1}` the model's step from `x_j` with `theta`, the
/// quaternion re-normalized): the inputs, row-major `(n, nu)`.
///
/// `u`: `(n, nu)`, `k`: `(n, nu, ne)`, `xref`: `(n, nx)`, `u_min`, `u_max`:
/// `(nu,)`.
///
/// # Errors
/// Wrong lengths, or a step of the model that overflows.
#[allow(clippy::too_many_arguments)]
pub fn fly_closed_loop<M: Model>(
    model: &M,
    x0: &[f64],
    u: &[f64],
    k: &[f64],
    xref: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    u_min: &[f64],
    u_max: &[f64],
) -> Result<Vec<f64>> {
    let (nx, nu) = (model.nx(), model.nu());
    let ne = nx - usize::from(model.quaternion().is_some());
    let n = u.len() / nu.max(1);
    for (what, len, want) in [
        ("x", x0.len(), nx),
        ("U", u.len(), n * nu),
        ("K", k.len(), n * nu * ne),
        ("X_ref", xref.len(), n * nx),
        ("u_min", u_min.len(), nu),
        ("u_max", u_max.len(), nu),
    ] {
        if len != want {
            return Err(FimError::shape(what, format!("{want} entries"), len));
        }
    }
    if let Some(i) = (0..nu).find(|&i| u_min[i] > u_max[i]) {
        return Err(FimError::value(
            "u_min, u_max",
            "u_min <= u_max",
            format!("u_min[{i}] = {} > u_max[{i}] = {}", u_min[i], u_max[i]),
        ));
    }
    let mut out = u.to_vec();
    let mut xj = x0.to_vec();
    let mut d = vec![0.0; ne];
    for j in 0..n {
        state_difference(
            model.quaternion(),
            model.angles(),
            &xj,
            &xref[j * nx..(j + 1) * nx],
            &mut d,
        );
        let uj = &mut out[j * nu..(j + 1) * nu];
        for (i, ui) in uj.iter_mut().enumerate() {
            let row = &k[(j * nu + i) * ne..(j * nu + i + 1) * ne];
            let fb: f64 = row.iter().zip(&d).map(|(g, e)| g * e).sum();
            let v = *ui + fb;
            if !v.is_finite() {
                return Err(FimError::Numerical {
                    what: "fly_closed_loop".into(),
                    reason: format!("the feedback input {i} at interval {j} is {v}"),
                });
            }
            *ui = v.clamp(u_min[i], u_max[i]);
        }
        xj = integrate::step(model, &xj, uj, theta, dt, substeps, true)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ForceFrame, Planar3, RigidBody6};

    /// A double integrator per axis: the Riccati gains of a long horizon reach
    /// the stationary DARE gain (a scalar case solved by hand).
    #[test]
    fn scalar_gain_reaches_the_stationary_riccati_solution() {
        let (n, a, b, q, r) = (200, 1.0, 0.5, 2.0, 0.3);
        let h = vec![q; n];
        let k = lqr_gains(n, 1, 1, &h, &[r], &vec![a; n], &vec![b; n]).unwrap();
        // s = q + a² s − (a b s)² / (r + b² s): the fixed point by iteration
        let mut s = q;
        for _ in 0..10_000 {
            s = q + a * a * s - (a * b * s).powi(2) / (r + b * b * s);
        }
        let stationary = -(b * s * a) / (r + b * b * s);
        assert!(
            (k[0] - stationary).abs() < 1e-12,
            "{} vs {stationary}",
            k[0]
        );
        // the last interval sees only the terminal weight
        let last = -(b * q * a) / (r + b * b * q);
        assert!((k[n - 1] - last).abs() < 1e-15);
    }

    #[test]
    fn singular_input_weight_is_a_numerical_error() {
        let e = lqr_gains(2, 1, 1, &[0.0, 0.0], &[0.0], &[1.0, 1.0], &[1.0, 1.0]).unwrap_err();
        assert!(matches!(e, FimError::Numerical { .. }), "{e}");
        let e = lqr_gains(2, 1, 1, &[0.0], &[1.0], &[1.0, 1.0], &[1.0, 1.0]).unwrap_err();
        assert!(e.to_string().starts_with("H: expected 2 entries"), "{e}");
    }

    #[test]
    fn quaternion_difference_is_the_short_way_tangent() {
        let half = 0.2f64;
        let mut x = vec![0.0; 13];
        x[6] = 1.0;
        let mut r = x.clone();
        r[5] = half.sin();
        r[6] = half.cos();
        let mut d = vec![0.0; 12];
        state_difference(Some(3), &[], &x, &r, &mut d);
        assert!((d[5] + 2.0 * half.sin()).abs() < 1e-15, "{d:?}");
        // the same rotation with the other sign of the quaternion
        x[6] = -1.0;
        let mut d2 = vec![0.0; 12];
        state_difference(Some(3), &[], &x, &r, &mut d2);
        assert!((d2[5] - d[5]).abs() < 1e-15);
        // angles wrap
        let mut e = vec![0.0; 6];
        let y = [0.0, 0.0, 3.0, 0.0, 0.0, 0.0];
        let yr = [0.0, 0.0, -3.0, 0.0, 0.0, 0.0];
        state_difference(None, &[2], &y, &yr, &mut e);
        assert!((e[2] - (6.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-14);
    }

    #[test]
    fn zero_gains_fly_the_open_loop_plan_clipped() {
        let model = RigidBody6::new(ForceFrame::Inertial);
        let mut x0 = vec![0.0; 13];
        x0[6] = 1.0;
        let u: Vec<f64> = (0..18).map(|i| 0.3 * (i as f64).sin()).collect();
        let k = vec![0.0; 3 * 6 * 12];
        let xref: Vec<f64> = (0..3).flat_map(|_| x0.clone()).collect();
        let lim = (vec![-0.2; 6], vec![0.2; 6]);
        let th = [9.0, 5.0, 6.0, 7.0];
        let out = fly_closed_loop(&model, &x0, &u, &k, &xref, &th, 1.0, 1, &lim.0, &lim.1).unwrap();
        for (o, v) in out.iter().zip(&u) {
            assert_eq!(*o, v.clamp(-0.2, 0.2));
        }
        // a reference without a valid quaternion gives no silent clipping of NaN
        let e = fly_closed_loop(&model, &x0, &u, &k, &[0.0; 39], &th, 1.0, 1, &lim.0, &lim.1)
            .unwrap_err();
        assert!(matches!(e, FimError::Numerical { .. }), "{e}");
        let planar = Planar3;
        let e = fly_closed_loop(
            &planar, &[0.0; 6], &u, &k, &xref, &th, 1.0, 1, &lim.0, &lim.1,
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("K: expected"), "{e}");
    }
}
