//! Gauss-Newton residuals of the A-criterion against the information cost and
//! against central differences of the residuals themselves.
#![allow(clippy::needless_range_loop)]

use fimrs::{Accumulate, Criterion, ForceFrame, InfoSpec, Model, Planar3, RigidBody6};

fn rb_state() -> Vec<f64> {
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

fn spec<M: Model>(model: &M, n: usize, acc: Accumulate, scaled_masked: bool) -> InfoSpec {
    let (m, p) = (model.measured().len(), model.np());
    let mut sigma = vec![0.0; m * m];
    for i in 0..m {
        sigma[i * (m + 1)] = 1e-3 * (1.0 + i as f64);
    }
    sigma[1] = 2e-4;
    sigma[m] = 2e-4;
    let mut prior = vec![0.0; p * p];
    for i in 0..p {
        prior[i * (p + 1)] = 0.5 + i as f64;
    }
    let weights: Vec<f64> = (0..n).map(|k| 1.0 + 0.1 * k as f64).collect();
    let scale: Vec<f64> = (0..p).map(|i| 0.1 + 0.05 * i as f64).collect();
    let mask: Vec<bool> = (0..p).map(|i| i != 0).collect();
    InfoSpec::new(
        model.measured(),
        p,
        n,
        &sigma,
        Some(&prior),
        &weights,
        Criterion::A,
        acc,
        scaled_masked.then_some(&scale[..]),
        scaled_masked.then_some(&mask[..]),
    )
    .unwrap()
}

fn inputs<M: Model>(model: &M, n: usize) -> Vec<f64> {
    (0..n * model.nu())
        .map(|i| 0.3 * ((i as f64) * 0.77 + 0.2).sin())
        .collect()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn check<M: Model>(model: &M, x0: &[f64], theta: &[f64]) {
    let (n, dt, nu) = (7, 0.9, model.nu());
    for acc in [Accumulate::Sum, Accumulate::Terminal] {
        for sm in [false, true] {
            for substeps in [1, 2] {
                let sp = spec(model, n, acc, sm);
                let u = inputs(model, n);
                let gn = model
                    .info_gauss_newton(x0, &u, theta, dt, substeps, &sp)
                    .unwrap();
                let (v, g) = model
                    .info_cost(x0, &u, theta, dt, substeps, &sp, true)
                    .unwrap();
                let g = g.unwrap();
                let ctx = format!(
                    "{} {acc:?} scaled/masked {sm} substeps {substeps}",
                    model.name()
                );
                assert!((gn.value - v).abs() < 1e-12 * v.abs(), "value {ctx}");
                assert!(rel(&gn.gradient, &g) < 1e-10, "gradient {ctx}");
                // Jacobian against central differences of the residuals
                let nr = gn.residuals.len();
                let h = 1e-6;
                for c in 0..n * nu {
                    let (mut up, mut um) = (u.clone(), u.clone());
                    up[c] += h;
                    um[c] -= h;
                    let rp = model
                        .info_gauss_newton(x0, &up, theta, dt, substeps, &sp)
                        .unwrap()
                        .residuals;
                    let rm = model
                        .info_gauss_newton(x0, &um, theta, dt, substeps, &sp)
                        .unwrap()
                        .residuals;
                    let fd: Vec<f64> = (0..nr).map(|r| (rp[r] - rm[r]) / (2.0 * h)).collect();
                    let col: Vec<f64> = (0..nr).map(|r| gn.jacobian[r * n * nu + c]).collect();
                    let scale = gn.jacobian.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let err = col
                        .iter()
                        .zip(&fd)
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                    assert!(err < 1e-6 * scale, "column {c}: {err:e} {ctx}");
                }
            }
        }
    }
}

#[test]
fn residuals_reproduce_the_information_cost_and_its_gradient() {
    let th = [9.7, 7.0, 7.5, 10.0];
    check(&RigidBody6::new(ForceFrame::Inertial), &rb_state(), &th);
    check(&RigidBody6::new(ForceFrame::Body), &rb_state(), &th);
    check(&Planar3, &[0.1, 0.2, 0.3, 0.04, 0.05, 0.06], &[9.7, 10.0]);
}

#[test]
fn only_the_a_criterion_has_these_residuals() {
    let mut sp = spec(&Planar3, 3, Accumulate::Sum, false);
    sp.criterion = Criterion::D;
    let err = Planar3
        .info_gauss_newton(&[0.0; 6], &[0.1; 9], &[9.7, 10.0], 1.0, 1, &sp)
        .unwrap_err();
    assert!(err.to_string().contains("criterion"), "{err}");
}
