//! A tape model built from each built-in model's casadi twin runs every kernel
//! to the built-in model's numbers: rollout (x, A, B, Θ, φ), the information
//! cost and its gradient, the Gauss-Newton residuals and the UKF.

use fimrs::model::tape::Tape;
use fimrs::model::tape_model::{Description, TapeModel};
use fimrs::ukf::{Ukf, UkfOptions};
use fimrs::{Accumulate, Criterion, ForceFrame, InfoSpec, Model, Planar3, RigidBody6};

fn load(name: &str) -> Tape {
    let path = format!(
        "{}/benches/data/{name}.tape.json",
        env!("CARGO_MANIFEST_DIR")
    );
    Tape::from_json(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The tape model of `name` with the description of `model`.
fn twin<M: Model>(model: &M, name: &str) -> TapeModel {
    let names = |n: usize, f: &dyn Fn(usize) -> String| (0..n).map(f).collect::<Vec<_>>();
    let desc = Description {
        name: format!("{} (tape)", model.name()),
        state_names: names(model.nx(), &|i| model.state_name(i).into()),
        input_names: names(model.nu(), &|i| model.input_name(i).into()),
        param_names: names(model.np(), &|i| model.param_name(i).into()),
        measured: model.measured().to_vec(),
        quaternion: model.quaternion(),
        angles: model.angles().to_vec(),
        positions: model.positions().to_vec(),
        positive: (0..model.np()).collect(),
        constraints: Vec::new(),
    };
    TapeModel::new(load(name), desc).unwrap()
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1e-300f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn spec<M: Model>(model: &M, n: usize, criterion: Criterion) -> InfoSpec {
    let (m, p) = (model.measured().len(), model.np());
    let mut sigma = vec![0.0; m * m];
    (0..m).for_each(|i| sigma[i * (m + 1)] = 1e-3 * (1.0 + i as f64));
    let mut prior = vec![0.0; p * p];
    (0..p).for_each(|i| prior[i * (p + 1)] = 0.5 + i as f64);
    InfoSpec::new(
        model.measured(),
        p,
        n,
        &sigma,
        Some(&prior),
        &[],
        criterion,
        Accumulate::Sum,
        None,
        None,
    )
    .unwrap()
}

fn check<M: Model + fimrs::ukf::PhysicalParameters>(model: &M, name: &str, x0: &[f64], th: &[f64]) {
    let tape = twin(model, name);
    assert_eq!(tape.cyclic(), model.cyclic(), "{name}: cyclic states");
    let (n, dt) = (8, 0.4);
    let u: Vec<f64> = (0..n * model.nu())
        .map(|i| 0.3 * ((i as f64) * 1.3).cos())
        .collect();
    for substeps in [1, 3] {
        let a = model.rollout(x0, &u, th, dt, substeps).unwrap();
        let b = tape.rollout(x0, &u, th, dt, substeps).unwrap();
        for (what, x, y) in [
            ("x", &a.x, &b.x),
            ("A", &a.a, &b.a),
            ("B", &a.b, &b.b),
            ("theta_jac", &a.theta_jac, &b.theta_jac),
            ("phi", &a.phi, &b.phi),
        ] {
            assert!(rel(y, x) < 1e-12, "{name} {what}: {:e}", rel(y, x));
        }
        for crit in [Criterion::A, Criterion::D, Criterion::E] {
            let sp = spec(model, n, crit);
            let (va, ga) = model
                .info_cost(x0, &u, th, dt, substeps, &sp, true)
                .unwrap();
            let (vb, gb) = tape.info_cost(x0, &u, th, dt, substeps, &sp, true).unwrap();
            assert!((va - vb).abs() < 1e-12 * va.abs(), "{name} {crit:?} value");
            let (ga, gb) = (ga.unwrap(), gb.unwrap());
            assert!(
                rel(&gb, &ga) < 1e-12,
                "{name} {crit:?} gradient {:e}",
                rel(&gb, &ga)
            );
        }
        let sp = spec(model, n, Criterion::A);
        let ga = model
            .info_gauss_newton(x0, &u, th, dt, substeps, &sp)
            .unwrap();
        let gb = tape
            .info_gauss_newton(x0, &u, th, dt, substeps, &sp)
            .unwrap();
        assert!(
            rel(&gb.residuals, &ga.residuals) < 1e-12,
            "{name} residuals"
        );
        assert!(
            rel(&gb.jacobian, &ga.jacobian) < 1e-12,
            "{name} GN Jacobian"
        );
    }
    check_ukf(model, &tape, x0, th);
}

/// The same filter on the same data: the same estimates.
fn check_ukf<M: Model + fimrs::ukf::PhysicalParameters>(
    model: &M,
    tape: &TapeModel,
    x0: &[f64],
    th: &[f64],
) {
    let (ny, np) = (model.measured().len(), model.np());
    let guess: Vec<f64> = th.iter().map(|t| 1.2 * t).collect();
    let mut p_theta = vec![0.0; np * np];
    (0..np).for_each(|i| p_theta[i * (np + 1)] = (0.3 * th[i]).powi(2));
    let mut r = vec![0.0; ny * ny];
    (0..ny).for_each(|i| r[i * (ny + 1)] = 1e-6);
    let opts = UkfOptions::default();
    let mut fa = Ukf::new(model.clone(), &guess, &p_theta, &r, &opts).unwrap();
    let mut fb = Ukf::new(tape.clone(), &guess, &p_theta, &r, &opts).unwrap();
    let mut x = x0.to_vec();
    let pose = model.pose_indices();
    for k in 0..60 {
        let u: Vec<f64> = (0..model.nu())
            .map(|j| 0.4 * ((k * 7 + j) as f64 * 0.9).sin())
            .collect();
        let p: Vec<f64> = pose.iter().map(|&i| x[i]).collect();
        fa.predict(&u, 0.2, &p).unwrap();
        fb.predict(&u, 0.2, &p).unwrap();
        x = fimrs::step(model, &x, &u, th, 0.2, 2, true).unwrap();
        let y: Vec<f64> = model.measured().iter().map(|&i| x[i]).collect();
        let (ia, ib) = (fa.update(&y).unwrap(), fb.update(&y).unwrap());
        assert_eq!(ia.accepted, ib.accepted);
    }
    assert!(rel(&fb.theta(), &fa.theta()) < 1e-10, "UKF theta");
    assert!(rel(&fb.p_theta(), &fa.p_theta()) < 1e-9, "UKF P_theta");
}

#[test]
fn tape_models_of_the_built_in_models_reproduce_every_kernel() {
    let mut x = vec![
        0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.0, 0.05, -0.02, 0.01, 0.2, -0.1, 0.15,
    ];
    let n: f64 = x[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
    x[3..7].iter_mut().for_each(|v| *v /= n);
    let th = [9.7, 7.0, 7.5, 10.0];
    for (frame, name) in [
        (ForceFrame::Inertial, "rigid_body6_inertial"),
        (ForceFrame::Body, "rigid_body6_body"),
    ] {
        check(&RigidBody6::new(frame), name, &x, &th);
    }
    check(
        &Planar3,
        "planar3",
        &[0.1, -0.2, 0.4, 0.05, -0.03, 0.1],
        &[9.7, 0.8],
    );
}

#[test]
fn tape_model_descriptions_are_checked() {
    let desc = || Description {
        name: "p".into(),
        state_names: (0..6).map(|i| format!("x{i}")).collect(),
        input_names: (0..3).map(|i| format!("u{i}")).collect(),
        param_names: vec!["m".into(), "I".into()],
        measured: vec![3, 4, 5],
        positive: vec![0, 1],
        ..Default::default()
    };
    assert!(TapeModel::new(load("planar3"), desc()).is_ok());
    let bad = [
        Description {
            measured: vec![3, 6],
            ..desc()
        },
        Description {
            measured: vec![3, 3],
            ..desc()
        },
        Description {
            positive: vec![2],
            ..desc()
        },
        Description {
            quaternion: Some(3),
            ..desc()
        },
        Description {
            param_names: vec!["m".into()],
            ..desc()
        },
        Description {
            constraints: vec![("c".into(), vec![1.0])],
            ..desc()
        },
    ];
    for d in bad {
        let e = TapeModel::new(load("planar3"), d.clone()).unwrap_err();
        assert!(e.to_string().contains("expected"), "{d:?}: {e}");
    }
    // a tape whose output is not the state
    let rb = load("rigid_body6_body");
    assert!(TapeModel::new(rb, desc()).is_err());
}
