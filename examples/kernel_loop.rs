//! Runs one kernel many times (for instruction counting with callgrind):
//! `cargo run --release --example kernel_loop -- rollout|info|infograd [reps]`.

use fimrs::{Accumulate, Criterion, ForceFrame, InfoSpec, Model, RigidBody6};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("rollout");
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let n = 40;
    let model = RigidBody6::new(ForceFrame::Inertial);
    let mut x0 = vec![0.0; 13];
    x0[6] = 1.0;
    x0[0] = 1.0;
    let u: Vec<f64> = (0..n * 6)
        .map(|i| 0.1 * ((i as f64) * 0.37).sin())
        .collect();
    let theta = [9.7, 7.0, 7.0, 10.0];
    let sigma: Vec<f64> = (0..36)
        .map(|i| if i % 7 == 0 { 1e-4 } else { 0.0 })
        .collect();
    let prior: Vec<f64> = (0..16)
        .map(|i| if i % 5 == 0 { 1.0 } else { 0.0 })
        .collect();
    let spec = InfoSpec::new(
        RigidBody6::default().measured(),
        4,
        n,
        &sigma,
        Some(&prior),
        &[10.0],
        Criterion::A,
        Accumulate::Sum,
        None,
        None,
    )
    .unwrap();
    let mut acc = 0.0;
    for _ in 0..reps {
        acc += match which {
            "rollout" => model.rollout(&x0, &u, &theta, 1.0, 1).unwrap().phi[100],
            "info" => {
                model
                    .info_cost(&x0, &u, &theta, 1.0, 1, &spec, false)
                    .unwrap()
                    .0
            }
            _ => model
                .info_cost(&x0, &u, &theta, 1.0, 1, &spec, true)
                .unwrap()
                .1
                .unwrap()[7],
        };
    }
    println!("{acc}");
}
