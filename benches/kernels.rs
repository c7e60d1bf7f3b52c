//! Criterion benches of the core kernels on the paper's 6DoF setup
//! (RigidBody6, N = 40, dt = 1 s).

use criterion::{criterion_group, criterion_main, Criterion};
use fimrs::{Accumulate, Criterion as Crit, ForceFrame, InfoSpec, Model, RigidBody6};
use std::hint::black_box;

const N: usize = 40;

fn setup() -> (RigidBody6, Vec<f64>, Vec<f64>, Vec<f64>, InfoSpec) {
    let model = RigidBody6::new(ForceFrame::Inertial);
    let (s, c) = (0.5f64.sin(), 0.5f64.cos());
    let x0 = vec![
        1.0,
        -0.5,
        0.5,
        s / 2f64.sqrt(),
        s / 2f64.sqrt(),
        0.0,
        c,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    let u: Vec<f64> = (0..N * 6)
        .map(|i| 0.1 * ((i as f64) * 0.37).sin())
        .collect();
    let theta = vec![9.7, 7.0, 7.0, 10.0];
    let mut sigma = vec![0.0; 36];
    for i in 0..6 {
        sigma[i * 7] = 1e-4;
    }
    let mut prior = vec![0.0; 16];
    for i in 0..4 {
        prior[i * 5] = 1.0;
    }
    let spec = InfoSpec::new(
        RigidBody6::default().measured(),
        4,
        N,
        &sigma,
        Some(&prior),
        &[10.0],
        Crit::A,
        Accumulate::Sum,
        None,
        None,
    )
    .unwrap();
    (model, x0, u, theta, spec)
}

fn kernels(c: &mut Criterion) {
    let (model, x0, u, theta, spec) = setup();
    c.bench_function("step (RigidBody6)", |b| {
        b.iter(|| fimrs::step(&model, black_box(&x0), &u[..6], &theta, 1.0, 1, true).unwrap())
    });
    c.bench_function("propagate N=40", |b| {
        b.iter(|| fimrs::propagate(&model, black_box(&x0), &u, &theta, 1.0, 1).unwrap())
    });
    c.bench_function("rollout with derivatives N=40", |b| {
        b.iter(|| model.rollout(black_box(&x0), &u, &theta, 1.0, 1).unwrap())
    });
    c.bench_function("info_cost value N=40", |b| {
        b.iter(|| {
            model
                .info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, false)
                .unwrap()
        })
    });
    c.bench_function("info_cost with gradient N=40", |b| {
        b.iter(|| {
            model
                .info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, true)
                .unwrap()
        })
    });
    c.bench_function("info_gauss_newton N=40", |b| {
        b.iter(|| {
            model
                .info_gauss_newton(black_box(&x0), &u, &theta, 1.0, 1, &spec)
                .unwrap()
        })
    });
}

criterion_group!(benches, kernels);
criterion_main!(benches);
