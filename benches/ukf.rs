//! Criterion bench of the UKF on the paper's 6DoF free flyer: one predict +
//! update of RigidBody6 (10 filter states, 21 sigma points, 84 RK4 stages).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use fimrs::ukf::{RigidBody6Ukf, UkfOptions};
use fimrs::{ForceFrame, RigidBody6};
use std::hint::black_box;

fn diag(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = v[i];
    }
    m
}

fn paper_filter(frame: ForceFrame) -> RigidBody6Ukf {
    RigidBody6Ukf::new(
        RigidBody6::new(frame),
        &[6.0, 5.0, 5.0, 7.0],
        &diag(&[5.76, 4.0, 4.0, 7.84]),
        &diag(&[0.002f64.powi(2); 6]),
        &UkfOptions {
            velocity0: Some(vec![0.01, -0.02, 0.0, 0.05, -0.03, 0.02]),
            ..Default::default()
        },
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let (s, co) = (0.25f64.sin(), 0.25f64.cos());
    let pose = [
        0.1,
        -0.2,
        0.3,
        s / 3f64.sqrt(),
        s / 3f64.sqrt(),
        s / 3f64.sqrt(),
        co,
    ];
    let u = [0.5, -0.3, 0.2, 0.1, -0.05, 0.08];
    let y = [0.012, -0.021, 0.001, 0.051, -0.029, 0.021];
    for (name, frame) in [
        (
            "ukf/rigid_body6_inertial/predict_update",
            ForceFrame::Inertial,
        ),
        ("ukf/rigid_body6_body/predict_update", ForceFrame::Body),
    ] {
        let base = paper_filter(frame);
        // A fresh copy per iteration (not timed), so repeated identical data cannot drift
        // the filter somewhere unrepresentative.
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || base.clone(),
                |f| {
                    f.predict(black_box(&u), 0.1, black_box(&pose)).unwrap();
                    black_box(f.update(black_box(&y)).unwrap());
                },
                BatchSize::SmallInput,
            )
        });
    }
    let base = paper_filter(ForceFrame::Inertial);
    c.bench_function("ukf/rigid_body6_inertial/predict", |b| {
        b.iter_batched_ref(
            || base.clone(),
            |f| f.predict(black_box(&u), 0.1, black_box(&pose)).unwrap(),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
