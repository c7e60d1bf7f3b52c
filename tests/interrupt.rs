//! Long computations stop when the host asks, and commit nothing.

use fimrs::interrupt::{set_hook, PERIOD};
use fimrs::model::{ForceFrame, RigidBody6};
use fimrs::ukf::{RigidBody6Ukf, UkfOptions};
use fimrs::FimError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

static STOP: AtomicBool = AtomicBool::new(false);

fn hook() -> bool {
    STOP.load(Ordering::Relaxed)
}

fn diag(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = v[i];
    }
    m
}

const X0: [f64; 13] = [
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
];
const THETA: [f64; 4] = [9.7, 7.0, 7.0, 10.0];

#[test]
fn long_calls_stop_when_asked_and_commit_nothing() {
    set_hook(hook);
    let model = RigidBody6::new(ForceFrame::Inertial);
    // Not asked: a short call runs to the end.
    let x = fimrs::step(&model, &X0, &[0.1; 6], &THETA, 1.0, 100_000, true).unwrap();
    assert!(x.iter().all(|v| v.is_finite()));

    STOP.store(true, Ordering::Relaxed);
    // Asked: calls that would take minutes stop within a few polling periods.
    let t0 = Instant::now();
    let e = fimrs::step(&model, &X0, &[0.1; 6], &THETA, 1.0, 1 << 36, true).unwrap_err();
    assert_eq!(e, FimError::Interrupted);
    let u = vec![0.0; 6 * 2_000_000];
    let e = fimrs::propagate(&model, &X0, &u, &THETA, 0.01, 40).unwrap_err();
    assert_eq!(e, FimError::Interrupted);
    assert!(t0.elapsed() < 40 * PERIOD, "{:?}", t0.elapsed());

    let mut f = RigidBody6Ukf::new(
        model,
        &THETA,
        &diag(&[1.0; 4]),
        &diag(&[1e-4; 6]),
        &UkfOptions {
            substeps: 200,
            ..Default::default()
        },
    )
    .unwrap();
    let before = (f.filter_mean().clone_owned(), f.filter_cov().clone_owned());
    let k = 100_000;
    let poses: Vec<f64> = (0..k).flat_map(|_| X0[..7].to_vec()).collect();
    let e = f
        .batch(k, &vec![0.0; 6 * k], &poses, &vec![0.0; 6 * k], &[0.1])
        .unwrap_err();
    assert_eq!(e, FimError::Interrupted);
    assert_eq!(
        (f.filter_mean().clone_owned(), f.filter_cov().clone_owned()),
        before
    );
    STOP.store(false, Ordering::Relaxed);
}
