//! The tape of RigidBody6's casadi twin against the hand-written model: `f` on
//! floats, `f` on the rollout's dual numbers (20 directions), and the VJP.
//! Fixtures from `benches/make_tape_fixtures.py`.

use criterion::{criterion_group, criterion_main, Criterion};
use fimrs::jet::Jet;
use fimrs::model::tape::Tape;
use fimrs::{ForceFrame, Model, RigidBody6};
use std::hint::black_box;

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

criterion_group!(benches, bench);
criterion_main!(benches);
