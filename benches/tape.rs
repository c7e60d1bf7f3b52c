//! The tape of RigidBody6's casadi twin against the hand-written model: `f` on
//! floats, `f` on the rollout's dual numbers (20 directions), the VJP, and the
//! information cost with its gradient over N = 40 (the kernel whose ratio to
//! the built-in model is the largest) and the rollout with its derivatives.
//! Fixtures from
//! `benches/make_tape_fixtures.py`.

use common::{spec, start};
use criterion::{criterion_group, criterion_main, Criterion};
use fimrs::jet::Jet;
use fimrs::model::tape::Tape;
use fimrs::model::tape_model::Description;
use fimrs::{ForceFrame, Model, RigidBody6, TapeModel};
use std::hint::black_box;

mod common;

fn load(name: &str) -> Tape {
    let path = format!(
        "{}/benches/data/{name}.tape.json",
        env!("CARGO_MANIFEST_DIR")
    );
    Tape::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn bench(c: &mut Criterion) {
    let model = RigidBody6::new(ForceFrame::Inertial);
    let tape = load("rigid_body6_inertial");
    let x = [
        0.1, 0.2, 0.3, 0.2, 0.1, 0.05, 0.97, 0.1, 0.0, -0.1, 0.2, -0.1, 0.3,
    ];
    let u = [0.1, -0.2, 0.3, 0.05, -0.04, 0.02];
    let th = [9.7, 7.0, 7.0, 10.0];
    let mut out = [0.0; 13];
    let mut work = Vec::new();
    let mut adj = Vec::new();
    let mut g = c.benchmark_group("f_rigid_body6");
    g.bench_function("built_in_f64", |b| {
        b.iter(|| model.f(black_box(&x), &u, &th, &mut out))
    });
    g.bench_function("tape_f64", |b| {
        b.iter(|| tape.eval([black_box(&x[..]), &u, &th], &mut out, &mut work))
    });
    let seed = |v: &[f64], off: usize| -> Vec<Jet<20>> {
        v.iter()
            .enumerate()
            .map(|(i, &r)| Jet::variable(r, (off + i) % 20))
            .collect()
    };
    let (xd, ud, td) = (seed(&x, 0), seed(&u, 10), seed(&th, 16));
    let mut outd = vec![Jet::<20>::constant(0.0); 13];
    let mut workd = Vec::new();
    g.bench_function("built_in_jet20", |b| {
        b.iter(|| model.f(black_box(&xd), &ud, &td, &mut outd))
    });
    g.bench_function("tape_jet20", |b| {
        b.iter(|| tape.eval([black_box(&xd[..]), &ud, &td], &mut outd, &mut workd))
    });
    let lam = [0.3; 13];
    let (mut gx, mut gu, mut gt) = ([0.0; 13], [0.0; 6], [0.0; 4]);
    g.bench_function("built_in_vjp_f64", |b| {
        b.iter(|| model.vjp(black_box(&x), &u, &th, &lam, &mut gx, &mut gu, &mut gt))
    });
    g.bench_function("tape_vjp_f64", |b| {
        b.iter(|| {
            tape.vjp(
                [black_box(&x[..]), &u, &th],
                &lam,
                [&mut gx, &mut gu, &mut gt],
                &mut work,
                &mut adj,
            )
        })
    });
    g.finish();
}

/// RigidBody6's description, for its tape as a model.
fn description(model: &RigidBody6) -> Description {
    let names = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>();
    Description {
        name: "RigidBody6 tape".into(),
        state_names: names(13, &|i| model.state_name(i).into()),
        input_names: names(6, &|j| model.input_name(j).into()),
        param_names: names(4, &|l| model.param_name(l).into()),
        measured: model.measured().to_vec(),
        quaternion: model.quaternion(),
        positions: model.positions().to_vec(),
        positive: (0..4).collect(),
        ..Description::default()
    }
}

fn info_cost(c: &mut Criterion) {
    let model = RigidBody6::new(ForceFrame::Inertial);
    let tape = TapeModel::new(load("rigid_body6_inertial"), description(&model)).unwrap();
    let (x0, u) = start();
    let theta = [9.7, 7.0, 7.0, 10.0];
    let spec = spec(4);
    let mut g = c.benchmark_group("info_cost_rigid_body6_N40");
    g.bench_function("built_in", |b| {
        b.iter(|| model.info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, true))
    });
    g.bench_function("tape", |b| {
        b.iter(|| tape.info_cost(black_box(&x0), &u, &theta, 1.0, 1, &spec, true))
    });
    g.finish();
    let mut g = c.benchmark_group("rollout_rigid_body6_N40");
    g.bench_function("built_in", |b| {
        b.iter(|| model.rollout(black_box(&x0), &u, &theta, 1.0, 1))
    });
    g.bench_function("tape", |b| {
        b.iter(|| tape.rollout(black_box(&x0), &u, &theta, 1.0, 1))
    });
    g.finish();
}

criterion_group!(benches, bench, info_cost);
criterion_main!(benches);
