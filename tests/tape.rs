//! The tape of each built-in model's casadi twin (fixtures written by
//! `benches/make_tape_fixtures.py`) is the built-in model: the same `f`, the
//! same forward derivatives and the same vector-Jacobian product.

use fimrs::jet::Jet;
use fimrs::model::tape::Tape;
use fimrs::{ForceFrame, Model, Planar3, RigidBody6};

fn load(name: &str) -> Tape {
    let path = format!(
        "{}/benches/data/{name}.tape.json",
        env!("CARGO_MANIFEST_DIR")
    );
    Tape::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn point(n: usize, seed: f64) -> Vec<f64> {
    (0..n)
        .map(|i| 0.3 + 0.7 * ((i as f64 + seed) * 1.37).sin())
        .collect()
}

fn check<M: Model>(model: &M, tape: &Tape) {
    let (nx, nu, np) = (model.nx(), model.nu(), model.np());
    let mut x = point(nx, 0.0);
    if let Some(q) = model.quaternion() {
        let n: f64 = x[q..q + 4].iter().map(|v| v * v).sum::<f64>().sqrt();
        x[q..q + 4].iter_mut().for_each(|v| *v /= n);
    }
    let u = point(nu, 3.0);
    let th: Vec<f64> = point(np, 5.0).iter().map(|v| 5.0 + v).collect();
    // values
    let (mut a, mut b) = (vec![0.0; nx], vec![0.0; nx]);
    model.f(&x, &u, &th, &mut a);
    tape.eval([&x, &u, &th], &mut b, &mut Vec::new());
    for i in 0..nx {
        assert!(
            (a[i] - b[i]).abs() <= 1e-12 * (1.0 + a[i].abs()),
            "f[{i}] {} vs {}",
            a[i],
            b[i]
        );
    }
    // forward derivatives in every direction at once
    const D: usize = 32;
    let seed = |v: &[f64], off: usize| -> Vec<Jet<D>> {
        v.iter()
            .enumerate()
            .map(|(i, &r)| Jet::variable(r, off + i))
            .collect()
    };
    let (xd, ud, td) = (seed(&x, 0), seed(&u, nx), seed(&th, nx + nu));
    let (mut ad, mut bd) = (
        vec![Jet::<D>::constant(0.0); nx],
        vec![Jet::<D>::constant(0.0); nx],
    );
    model.f(&xd, &ud, &td, &mut ad);
    tape.eval([&xd, &ud, &td], &mut bd, &mut Vec::new());
    for i in 0..nx {
        for j in 0..nx + nu + np {
            let (p, q) = (ad[i].eps[j], bd[i].eps[j]);
            assert!(
                (p - q).abs() <= 1e-12 * (1.0 + p.abs()),
                "df[{i}]/d{j}: {p} vs {q}"
            );
        }
    }
    // reverse sweep against the model's own VJP
    let lam = point(nx, 7.0);
    let (mut gx, mut gu, mut gt) = (vec![0.0; nx], vec![0.0; nu], vec![0.0; np]);
    model.vjp(&x, &u, &th, &lam, &mut gx, &mut gu, &mut gt);
    let (mut hx, mut hu, mut ht) = (vec![0.0; nx], vec![0.0; nu], vec![0.0; np]);
    tape.vjp(
        [&x, &u, &th],
        &lam,
        [&mut hx, &mut hu, &mut ht],
        &mut Vec::new(),
        &mut Vec::new(),
    );
    for (g, h) in gx
        .iter()
        .chain(&gu)
        .chain(&gt)
        .zip(hx.iter().chain(&hu).chain(&ht))
    {
        assert!((g - h).abs() <= 1e-12 * (1.0 + g.abs()), "vjp {g} vs {h}");
    }
}

#[test]
fn the_built_in_models_casadi_twins_are_the_built_in_models() {
    check(
        &RigidBody6::new(ForceFrame::Inertial),
        &load("rigid_body6_inertial"),
    );
    check(
        &RigidBody6::new(ForceFrame::Body),
        &load("rigid_body6_body"),
    );
    check(&Planar3, &load("planar3"));
}
