//! Criterion benches of the core kernels on the paper's 6DoF setup
//! (RigidBody6, N = 40, dt = 1 s), and the rollout and information cost of the
//! free flyer with full inertial parameters (`RigidBody6Full`, 10 parameters).

use common::{spec, start};
use criterion::{criterion_group, criterion_main, Criterion};
use fimrs::{ForceFrame, InfoSpec, Model, RigidBody6, RigidBody6Full};
use std::hint::black_box;

mod common;

fn setup() -> (RigidBody6, Vec<f64>, Vec<f64>, Vec<f64>, InfoSpec) {
    let model = RigidBody6::new(ForceFrame::Inertial);
    let (x0, u) = start();
    let theta = vec![9.7, 7.0, 7.0, 10.0];
    (model, x0, u, theta, spec(4))
}

/// The full model on the same start and inputs: the paper's truth with a centre of
/// mass 5 cm off the origin and small products of inertia.
fn setup_full() -> (RigidBody6Full, Vec<f64>, Vec<f64>, Vec<f64>, InfoSpec) {
    let (x0, u) = start();
    let theta = vec![9.7, 0.05, -0.03, 0.02, 7.0, 7.0, 10.0, 0.2, -0.1, 0.15];
    let model = RigidBody6Full::new(ForceFrame::Inertial);
    (model, x0, u, theta, spec(10))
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

fn full_inertia(c: &mut Criterion) {
    let (model, x0, u, theta, spec) = setup_full();
    c.bench_function("full inertia: rollout with derivatives N=40", |b| {
        b.iter(|| model.rollout(black_box(&x0), &u, &theta, 1.0, 1).unwrap())
    });
    c.bench_function("full inertia: info_cost value N=40", |b| {
        b.iter(|| {
            model
                .info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, false)
                .unwrap()
        })
    });
    c.bench_function("full inertia: info_cost with gradient N=40", |b| {
        b.iter(|| {
            model
                .info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, true)
                .unwrap()
        })
    });
}

criterion_group!(benches, kernels, full_inertia);
criterion_main!(benches);
