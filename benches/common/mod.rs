//! The setup the criterion benches share: the paper-6dof start, a smooth input
//! sequence over N = 40 intervals and the A-criterion's specification.

use fimrs::{Accumulate, Criterion as Crit, InfoSpec, Model, RigidBody6};

pub const N: usize = 40;

pub fn start() -> (Vec<f64>, Vec<f64>) {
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
    (x0, u)
}

/// The A-criterion over the horizon, `Σ = 1e-4 I`, unit prior information, ten
/// measurements per interval, for `np` parameters.
pub fn spec(np: usize) -> InfoSpec {
    let mut sigma = vec![0.0; 36];
    for i in 0..6 {
        sigma[i * 7] = 1e-4;
    }
    let mut prior = vec![0.0; np * np];
    for i in 0..np {
        prior[i * (np + 1)] = 1.0;
    }
    InfoSpec::new(
        RigidBody6::default().measured(),
        np,
        N,
        &sigma,
        Some(&prior),
        &[10.0],
        Crit::A,
        Accumulate::Sum,
        None,
        None,
    )
    .unwrap()
}
