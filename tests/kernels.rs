//! Core kernels against finite differences and dual-number Jacobians.
#![allow(clippy::needless_range_loop)]

use fimrs::model::MAXN;
use fimrs::{
    Accumulate, Criterion, ForceFrame, InfoSpec, Model, Planar3, RigidBody6, RigidBody6Full,
};
use nalgebra::{Const, U1};
use num_dual::DualSVec64;

/// Full inertial parameters: mass, an off-origin centre of mass, products of inertia.
const FULL: [f64; 10] = [9.7, 0.12, -0.07, 0.05, 7.0, 7.5, 10.0, 0.4, -0.3, 0.25];

fn rb_state() -> Vec<f64> {
    let (s, c) = (0.3f64.sin(), 0.3f64.cos());
    let n = (1.0f64 + 4.0 + 9.0).sqrt();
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

/// λᵀ J of `f` from a 23-direction dual Jacobian, against the model's `vjp`.
fn check_vjp<M: Model, const D: usize>(model: &M, x: &[f64], u: &[f64], th: &[f64]) {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let seed = |re: f64, i: usize| DualSVec64::<D>::from_re(re).derivative(i);
    let xd: Vec<_> = (0..nx).map(|i| seed(x[i], i)).collect();
    let ud: Vec<_> = (0..nu).map(|i| seed(u[i], nx + i)).collect();
    let td: Vec<_> = (0..np).map(|i| seed(th[i], nx + nu + i)).collect();
    let mut out = vec![DualSVec64::<D>::from_re(0.0); nx];
    model.f(&xd, &ud, &td, &mut out);
    let lam: Vec<f64> = (0..nx).map(|i| ((i * 7 % 5) as f64) - 1.7).collect();
    let mut expect = vec![0.0; D];
    for i in 0..nx {
        let g = out[i].eps.unwrap_generic(Const::<D>, U1);
        for c in 0..D {
            expect[c] += lam[i] * g[c];
        }
    }
    let (mut gx, mut gu, mut gt) = (vec![0.0; nx], vec![0.0; nu], vec![0.0; np]);
    model.vjp(x, u, th, &lam, &mut gx, &mut gu, &mut gt);
    let got: Vec<f64> = gx.into_iter().chain(gu).chain(gt).collect();
    for c in 0..D {
        assert!(
            (got[c] - expect[c]).abs() < 1e-12 * (1.0 + expect[c].abs()),
            "component {c}: {} vs {}",
            got[c],
            expect[c]
        );
    }
    let _ = MAXN;
    // f must not depend on the states the rollout treats as cyclic
    for i in 0..nx {
        let g = out[i].eps.unwrap_generic(Const::<D>, U1);
        for &c in model.cyclic() {
            assert_eq!(g[c], 0.0, "f[{i}] depends on cyclic state {c}");
        }
    }
}

#[test]
fn vjp_matches_dual_jacobian() {
    let x = rb_state();
    let u = [0.3, -0.1, 0.2, 0.05, -0.04, 0.02];
    let th = [9.7, 7.0, 7.5, 10.0];
    check_vjp::<_, 23>(&RigidBody6::new(ForceFrame::Inertial), &x, &u, &th);
    check_vjp::<_, 23>(&RigidBody6::new(ForceFrame::Body), &x, &u, &th);
    for frame in [ForceFrame::Inertial, ForceFrame::Body] {
        check_vjp::<_, 29>(&RigidBody6Full::new(frame), &x, &u, &FULL);
    }
    check_vjp::<_, 11>(
        &Planar3,
        &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        &[0.3, -0.2, 0.1],
        &[9.7, 10.0],
    );
}

fn info_gradient_fd<M: Model>(
    model: &M,
    x0: &[f64],
    th: &[f64],
    n: usize,
    crit: Criterion,
    acc: Accumulate,
) {
    let nu = model.nu();
    let u: Vec<f64> = (0..n * nu)
        .map(|i| 0.2 * ((i as f64) * 0.7).sin())
        .collect();
    let m = model.measured().len();
    let mut sigma = vec![0.0; m * m];
    for i in 0..m {
        sigma[i * m + i] = 1e-2;
    }
    let np = model.np();
    let mut prior = vec![0.0; np * np];
    for i in 0..np {
        prior[i * np + i] = 0.5;
    }
    let spec = InfoSpec::new(
        model.measured(),
        np,
        n,
        &sigma,
        Some(&prior),
        &[],
        crit,
        acc,
        None,
        None,
    )
    .unwrap();
    let (_, g) = model.info_cost(x0, &u, th, 1.0, 2, &spec, true).unwrap();
    let g = g.unwrap();
    for idx in 0..n * nu {
        let h = 1e-5;
        let mut up = u.clone();
        up[idx] += h;
        let mut um = u.clone();
        um[idx] -= h;
        let fp = model
            .info_cost(x0, &up, th, 1.0, 2, &spec, false)
            .unwrap()
            .0;
        let fm = model
            .info_cost(x0, &um, th, 1.0, 2, &spec, false)
            .unwrap()
            .0;
        let fd = (fp - fm) / (2.0 * h);
        let scale = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(
            (fd - g[idx]).abs() < 1e-5 * scale,
            "{crit:?} {acc:?} idx {idx}: adjoint {} vs fd {}",
            g[idx],
            fd
        );
    }
}

#[test]
fn info_gradient_matches_finite_differences() {
    for crit in [Criterion::A, Criterion::D, Criterion::E] {
        for acc in [Accumulate::Sum, Accumulate::Terminal] {
            info_gradient_fd(
                &RigidBody6::new(ForceFrame::Body),
                &rb_state(),
                &[9.7, 7.0, 7.5, 10.0],
                6,
                crit,
                acc,
            );
            info_gradient_fd(
                &RigidBody6Full::new(ForceFrame::Inertial),
                &rb_state(),
                &FULL,
                6,
                crit,
                acc,
            );
            info_gradient_fd(
                &Planar3,
                &[0.1, 0.2, 0.3, 0.0, 0.0, 0.0],
                &[9.7, 10.0],
                6,
                crit,
                acc,
            );
        }
    }
}

/// The compressed (coloured) Jet rollout against a full num-dual Jacobian of the
/// RK4 step, for both force frames, Planar3 and several substep counts.
fn check_rollout<M: Model, const D: usize>(model: &M, x0: &[f64], th: &[f64]) {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let n = 5;
    let u: Vec<f64> = (0..n * nu)
        .map(|i| 0.3 * ((i as f64) * 1.3).cos())
        .collect();
    for substeps in [1, 3] {
        let r = model.rollout(x0, &u, th, 0.7, substeps).unwrap();
        for k in 0..n {
            let seed = |re: f64, i: usize| DualSVec64::<D>::from_re(re).derivative(i);
            let xd: Vec<_> = (0..nx).map(|i| seed(r.x[k * nx + i], i)).collect();
            let ud: Vec<_> = (0..nu).map(|j| seed(u[k * nu + j], nx + j)).collect();
            let td: Vec<_> = (0..np).map(|l| seed(th[l], nx + nu + l)).collect();
            let mut y = vec![DualSVec64::<D>::from_re(0.0); nx];
            fimrs::rk4(model, &xd, &ud, &td, 0.7, substeps, &mut y, None);
            for i in 0..nx {
                let g = y[i].eps.unwrap_generic(Const::<D>, U1);
                let row = k * nx + i;
                for c in 0..nx {
                    let got = r.a[row * nx + c];
                    assert!(
                        (got - g[c]).abs() <= 1e-13 * (1.0 + g[c].abs()),
                        "A[{k}][{i},{c}]"
                    );
                }
                for j in 0..nu {
                    let got = r.b[row * nu + j];
                    assert!(
                        (got - g[nx + j]).abs() <= 1e-13 * (1.0 + g[nx + j].abs()),
                        "B"
                    );
                }
                for l in 0..np {
                    let got = r.theta_jac[row * np + l];
                    let want = g[nx + nu + l];
                    assert!((got - want).abs() <= 1e-13 * (1.0 + want.abs()), "Θ");
                }
            }
        }
    }
}

#[test]
fn compressed_rollout_matches_full_dual_jacobian() {
    let th6 = [9.7, 7.0, 7.5, 10.0];
    check_rollout::<_, 23>(&RigidBody6::new(ForceFrame::Inertial), &rb_state(), &th6);
    check_rollout::<_, 23>(&RigidBody6::new(ForceFrame::Body), &rb_state(), &th6);
    for frame in [ForceFrame::Inertial, ForceFrame::Body] {
        check_rollout::<_, 29>(&RigidBody6Full::new(frame), &rb_state(), &FULL);
    }
    check_rollout::<_, 11>(&Planar3, &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], &[9.7, 10.0]);
}
