//! The UKF core: sigma-point weights, the physical parametrization, exactness
//! of the transforms on linear steps, robustness (errors leave the filter
//! unchanged), gating, the batch entry point, and physical consistency from a
//! poor start.

use fimrs::ukf::{
    chi2_cdf, chi2_quantile, to_eta, to_theta, MerweWeights, PhysicalParameters, Planar3Ukf,
    RigidBody6Ukf, UkfOptions,
};
use fimrs::{FimError, ForceFrame, Planar3, RigidBody6};
use nalgebra::{DMatrix, DVector};

/// splitmix64 + Box-Muller: a seeded normal generator without dependencies.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

fn diag(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = v[i];
    }
    m
}

const TRUTH: [f64; 4] = [9.7, 7.0, 7.0, 10.0];
const IDENTITY_POSE: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];

fn rb_filter(opts: &UkfOptions) -> RigidBody6Ukf {
    RigidBody6Ukf::new(
        RigidBody6::new(ForceFrame::Inertial),
        &[6.0, 5.0, 5.0, 7.0],
        &diag(&[4.0, 2.0, 2.0, 4.0]),
        &diag(&[1e-4; 6]),
        opts,
    )
    .unwrap()
}

/// Bitwise snapshot of everything observable.
fn snapshot(f: &RigidBody6Ukf) -> (Vec<f64>, Vec<f64>, Option<fimrs::ukf::Innovation>, usize) {
    (
        f.filter_mean().as_slice().to_vec(),
        f.filter_cov().as_slice().to_vec(),
        f.last(),
        f.n_gated(),
    )
}

#[test]
fn default_weights_are_well_conditioned_and_tiny_alpha_is_not() {
    let w = MerweWeights::default_for(10);
    let (wm, wc) = (w.wm(), w.wc());
    assert_eq!(wm.len(), 21);
    assert!((wm.iter().sum::<f64>() - 1.0).abs() < 1e-15);
    assert!(wm.iter().chain(&wc).all(|&a| (0.0..=2.0).contains(&a)));
    assert_eq!(w.amplification(), 1.0);
    assert_eq!(w.scale(), 10.0);

    // α = 1e-3: W₀ᵐ = 1 − 1/α² ≈ −1e6, and the rounding amplification follows.
    let tiny = MerweWeights::new(10, 1e-3, 2.0, 0.0).unwrap();
    assert!((tiny.wm0 - (1.0 - 1e6)).abs() < 1e-3, "{}", tiny.wm0);
    assert!(tiny.wm0 < -9.9e5 && tiny.wc0 < -9.9e5);
    assert!(tiny.amplification() > 1.9e6);
    assert!((tiny.wm().iter().sum::<f64>() - 1.0).abs() < 1e-6);
}

#[test]
fn weight_parameters_are_validated() {
    for (a, b, k) in [
        (0.0, 2.0, 0.0),
        (-0.5, 2.0, 0.0),
        (1.5, 2.0, 0.0),
        (f64::NAN, 2.0, 0.0),
        (1.0, -1.0, 0.0),
        (1.0, f64::INFINITY, 0.0),
        (1.0, 2.0, -10.0),
        (1.0, 2.0, f64::NAN),
    ] {
        let e = MerweWeights::new(10, a, b, k).unwrap_err();
        assert!(matches!(e, FimError::Value { .. }), "{e}");
    }
    assert!(MerweWeights::new(10, 1.0, 2.0, -9.5).is_ok());
}

#[test]
fn chi2_quantiles_match_tables() {
    // scipy.stats.chi2.ppf
    for (p, k, x) in [
        (0.95, 1, 3.841_458_820_694_124),
        (0.99, 6, 16.811_893_829_770_93),
        (0.999, 3, 16.266_236_196_238_13),
        (0.5, 10, 9.341_817_765_591_97),
        (0.025, 500, 439.935_991_261_874_6),
        (0.975, 500, 563.851_529_344_285_2),
    ] {
        let q = chi2_quantile(p, k).unwrap();
        assert!((q - x).abs() < 1e-9 * x, "p {p} k {k}: {q} vs {x}");
        assert!((chi2_cdf(x, k) - p).abs() < 1e-12);
    }
    assert!(chi2_quantile(1.0, 3).is_err());
    assert!(chi2_quantile(0.5, 0).is_err());
}

/// `η = log θ` round trip.
fn check_parametrization(theta: &[f64]) {
    let mut eta = vec![0.0; theta.len()];
    to_eta(&RigidBody6::default(), theta, &mut eta);
    let mut back = vec![0.0; theta.len()];
    to_theta(&RigidBody6::default(), &eta, &mut back);
    for i in 0..theta.len() {
        assert!((back[i] - theta[i]).abs() < 1e-13 * theta[i]);
        assert_eq!(eta[i], theta[i].ln());
    }
}

#[test]
fn parametrization_and_projection_keep_parameters_physical() {
    check_parametrization(&TRUTH);
    check_parametrization(&[9.7, 10.0]);
    // Non-physical θ are rejected with the violated inequality named; a flat
    // body (equality) is physical.
    let e = RigidBody6::default()
        .check_physical("theta0", &[1.0, 1.0, 1.0, 2.5])
        .unwrap_err();
    assert!(e.to_string().contains("Ixx + Iyy >= Izz"), "{e}");
    assert!(RigidBody6::default()
        .check_physical("theta0", &[1.0, 1.0, 1.0, 2.0])
        .is_ok());
    assert!(RigidBody6::default()
        .check_physical("theta0", &[-1.0, 1.0, 1.0, 1.0])
        .is_err());
    assert_eq!(
        RigidBody6::default().project(&TRUTH, &diag(&[1.0; 4])),
        None
    );
    // Projection: onto the boundary, positive, and along P a (the metric's normal).
    let mut rng = Rng(7);
    let mut projected = 0;
    for _ in 0..2000 {
        let th: Vec<f64> = (0..4).map(|_| (0.8 * rng.normal()).exp()).collect();
        let b = DMatrix::from_fn(4, 4, |_, _| rng.normal());
        let p = &b * b.transpose() + DMatrix::identity(4, 4) * 0.1;
        let prow: Vec<f64> = p.transpose().iter().copied().collect();
        let Some(out) = RigidBody6::default().project(&th, &prow) else {
            RigidBody6::default().check_physical("theta", &th).unwrap();
            continue;
        };
        projected += 1;
        RigidBody6::default()
            .check_physical("projected", &out[..4])
            .unwrap();
        let rb = RigidBody6::default();
        let a = (0..3)
            .map(|k| rb.constraint(k).1)
            .find(|a| a.iter().zip(&th).map(|(x, y)| x * y).sum::<f64>() < 0.0)
            .unwrap();
        let on_boundary: f64 = a.iter().zip(&out[..4]).map(|(x, y)| x * y).sum();
        assert!(on_boundary.abs() < 1e-9 * th.iter().sum::<f64>());
        let pa = &p * DVector::from_column_slice(a);
        let step = DVector::from_column_slice(&out[..4]) - DVector::from_column_slice(&th);
        let fallback = out[..4].iter().any(|_| {
            (step.normalize() - pa.normalize()).norm() > 1e-6
                && (step.normalize() + pa.normalize()).norm() > 1e-6
        });
        if fallback {
            // Only the coordinate bounded from above moved.
            let moved = (0..4).filter(|&i| (out[i] - th[i]).abs() > 0.0).count();
            assert_eq!(moved, 1);
        }
    }
    assert!(projected > 100, "{projected}");
}

#[test]
fn prior_and_outputs_round_trip_through_the_log_normal_map() {
    let p0 = [
        4.0, 0.5, 0.1, 0.0, 0.5, 2.0, 0.3, 0.2, 0.1, 0.3, 2.0, 0.4, 0.0, 0.2, 0.4, 4.0,
    ];
    let f = RigidBody6Ukf::new(
        RigidBody6::default(),
        &[6.0, 5.0, 5.0, 7.0],
        &p0,
        &diag(&[1e-4; 6]),
        &UkfOptions::default(),
    )
    .unwrap();
    let th = f.theta();
    for (a, b) in th.iter().zip([6.0, 5.0, 5.0, 7.0]) {
        assert!((a - b).abs() < 1e-13 * b);
    }
    for (a, b) in f.p_theta().iter().zip(p0) {
        assert!((a - b).abs() < 1e-12 * 4.0, "{a} vs {b}");
    }
}

#[test]
fn predict_is_exact_on_a_linear_step() {
    // Planar3 with u = 0: v⁺ = v, η⁺ = η, so P⁻ = P + Q_z exactly; the UT adds nothing.
    let q = diag(&[1e-4, 2e-4, 3e-4, 1e-2, 4e-2]);
    let opts = UkfOptions {
        velocity0: Some(vec![0.1, -0.2, 0.05]),
        q: Some(q.clone()),
        ..Default::default()
    };
    let mut f = Planar3Ukf::new(
        Planar3,
        &[10.0, 2.0],
        &diag(&[4.0, 0.25]),
        &diag(&[1e-3; 3]),
        &opts,
    )
    .unwrap();
    let (z0, p0) = (f.filter_mean().clone(), f.filter_cov().clone());
    f.predict(&[0.0; 3], 0.5, &[1.0, 2.0, 0.3]).unwrap();
    // Q in filter coordinates: the θ block divided by θ² (d log θ = dθ / θ).
    let qz = [1e-4, 2e-4, 3e-4, 1e-2 / 100.0, 4e-2 / 4.0];
    for i in 0..5 {
        assert!((f.filter_mean()[i] - z0[i]).abs() < 1e-15);
        for j in 0..5 {
            let expect = p0[(i, j)] + if i == j { qz[i] } else { 0.0 };
            assert!((f.filter_cov()[(i, j)] - expect).abs() < 1e-15, "({i},{j})");
        }
    }
}

#[test]
fn update_is_the_kalman_update_with_h_selecting_velocities() {
    let mut f = rb_filter(&UkfOptions::default());
    f.predict(&[1.0, -0.5, 0.2, 0.1, 0.05, -0.1], 0.5, &IDENTITY_POSE)
        .unwrap();
    let (z, p) = (
        DVector::from_column_slice(f.filter_mean().as_slice()),
        DMatrix::from_column_slice(10, 10, f.filter_cov().as_slice()),
    );
    let y = [0.04, -0.03, 0.01, 0.004, 0.003, -0.004];
    let mut h = DMatrix::zeros(6, 10);
    for i in 0..6 {
        h[(i, i)] = 1.0;
    }
    let r = DMatrix::from_row_slice(6, 6, &diag(&[1e-4; 6]));
    let s = &h * &p * h.transpose() + &r;
    let k = &p * h.transpose() * s.clone().try_inverse().unwrap();
    let nu = DVector::from_column_slice(&y) - &h * &z;
    let z_post = &z + &k * &nu;
    let p_post = &p - &k * &s * k.transpose();
    let nis = (nu.transpose() * s.clone().try_inverse().unwrap() * &nu)[0];
    let ll = -0.5 * (nis + s.determinant().ln() + 6.0 * (2.0 * std::f64::consts::PI).ln());

    let inn = f.update(&y).unwrap();
    assert!(inn.accepted);
    assert!((inn.nis - nis).abs() < 1e-10 * nis);
    assert!((inn.log_likelihood - ll).abs() < 1e-10 * ll.abs());
    for i in 0..10 {
        assert!((f.filter_mean()[i] - z_post[i]).abs() < 1e-12 * (1.0 + z_post[i].abs()));
        for j in 0..10 {
            let scale = (p_post[(i, i)] * p_post[(j, j)]).sqrt();
            assert!((f.filter_cov()[(i, j)] - p_post[(i, j)]).abs() < 1e-10 * scale);
        }
    }
}

#[test]
fn estimates_stay_physical_from_a_poor_start_with_weak_excitation() {
    // A flat plate (Izz = Ixx + Iyy, on the boundary of the physical set), a guess
    // far from it, weak torques and heavy noise: every estimate must be physical,
    // which here needs the projection again and again.
    let model = RigidBody6::new(ForceFrame::Body);
    let truth = [5.0, 2.0, 3.0, 5.0];
    let mut f = RigidBody6Ukf::new(
        model,
        &[2.5, 4.0, 1.5, 3.0],
        &diag(&[4.0, 4.0, 1.0, 4.0]),
        &diag(&[0.02f64.powi(2); 6]),
        &UkfOptions::default(),
    )
    .unwrap();
    let mut rng = Rng(11);
    let mut x = vec![0.0; 13];
    x[6] = 1.0;
    let dt = 0.2;
    for _ in 0..1500 {
        let u: Vec<f64> = (0..6).map(|_| 0.05 * rng.normal()).collect();
        let pose = x[..7].to_vec();
        f.predict(&u, dt, &pose).unwrap();
        x = fimrs::step(&model, &x, &u, &truth, dt, 2, true).unwrap();
        let y: Vec<f64> = (7..13).map(|i| x[i] + 0.02 * rng.normal()).collect();
        f.update(&y).unwrap();
        RigidBody6::default()
            .check_physical("estimate", &f.theta())
            .unwrap();
        let p = DMatrix::from_row_slice(4, 4, &f.p_theta());
        assert!(p.cholesky().is_some());
    }
    assert!(f.n_projected() >= 5, "{}", f.n_projected());
    let th = f.theta();
    assert!((th[3] - th[1] - th[2]).abs() < 0.2 * th[3], "{th:?}");
}

#[test]
fn numerical_failure_leaves_the_filter_exactly_as_it_was() {
    // β < α² with κ < 0: P = Wᵢ Σ dᵢdᵢᵀ − (α² − β) eeᵀ is indefinite when the process is
    // more curved than sloped along a sigma direction (here v⁺ = v + dt F e^{−η_m}
    // with a wide mass prior).
    let opts = UkfOptions {
        beta: 0.0,
        kappa: -9.9,
        ..Default::default()
    };
    let mut f = RigidBody6Ukf::new(
        RigidBody6::default(),
        &[6.0, 5.0, 5.0, 7.0],
        &diag(&[15.0f64.powi(2), 2.0, 2.0, 4.0]),
        &diag(&[1e-4; 6]),
        &opts,
    )
    .unwrap();
    let before = snapshot(&f);
    let e = f
        .predict(&[5.0, 5.0, 5.0, 2.0, 2.0, 2.0], 1.0, &IDENTITY_POSE)
        .unwrap_err();
    assert!(matches!(e, FimError::Numerical { .. }), "{e}");
    assert!(e.to_string().contains("positive definite"), "{e}");
    assert_eq!(snapshot(&f), before);

    // Overflow in the dynamics: a non-finite prediction is refused the same way.
    let opts = UkfOptions {
        velocity0: Some(vec![0.0, 0.0, 0.0, 1e155, 1e155, 1e155]),
        ..Default::default()
    };
    let mut f = RigidBody6Ukf::new(
        RigidBody6::default(),
        &[6.0, 5.0, 5.0, 7.0],
        &diag(&[4.0, 2.0, 2.0, 4.0]),
        &diag(&[1e-4; 6]),
        &opts,
    )
    .unwrap();
    let before = snapshot(&f);
    let e = f.predict(&[0.0; 6], 1.0, &IDENTITY_POSE).unwrap_err();
    assert!(matches!(e, FimError::Numerical { .. }), "{e}");
    assert_eq!(snapshot(&f), before);
}

#[test]
fn bad_arguments_are_rejected_and_change_nothing() {
    let mut f = rb_filter(&UkfOptions::default());
    f.predict(&[1.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    f.update(&[0.01; 6]).unwrap();
    let before = snapshot(&f);
    let u = [0.1; 6];
    let cases: Vec<(&str, FimError)> = vec![
        ("y length", f.update(&[0.0; 5]).unwrap_err()),
        (
            "y nan",
            f.update(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]).unwrap_err(),
        ),
        ("y inf", f.update(&[f64::INFINITY; 6]).unwrap_err()),
        (
            "u length",
            f.predict(&[0.0; 5], 0.1, &IDENTITY_POSE).unwrap_err(),
        ),
        (
            "u nan",
            f.predict(&[f64::NAN; 6], 0.1, &IDENTITY_POSE).unwrap_err(),
        ),
        ("dt zero", f.predict(&u, 0.0, &IDENTITY_POSE).unwrap_err()),
        (
            "dt nan",
            f.predict(&u, f64::NAN, &IDENTITY_POSE).unwrap_err(),
        ),
        ("pose length", f.predict(&u, 0.1, &[0.0; 6]).unwrap_err()),
        (
            "pose quaternion",
            f.predict(&u, 0.1, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.1])
                .unwrap_err(),
        ),
        ("nees length", f.nees(&[1.0; 9]).unwrap_err()),
    ];
    for (what, e) in &cases {
        assert!(!matches!(e, FimError::Numerical { .. }), "{what}: {e}");
        assert_eq!(snapshot(&f), before, "{what}");
    }
    let msg = |i: usize| cases[i].1.to_string();
    assert_eq!(msg(0), "y: expected length 6, got length 5");
    assert!(msg(1).contains("y must be finite") && msg(1).contains("index 2"));
    assert!(msg(8).contains("pose[3..7]") && msg(8).contains("norm 1.1"));
}

#[test]
fn gate_rejects_outliers_reports_it_and_keeps_the_state() {
    let opts = UkfOptions {
        gate: Some(0.999),
        ..Default::default()
    };
    let mut f = rb_filter(&opts);
    let (_, threshold) = f.gate().unwrap();
    assert!((threshold - 22.457_744_484_825_3).abs() < 1e-8);
    f.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    let inn = f.update(&[0.005, 0.0, -0.005, 0.0, 0.01, 0.0]).unwrap();
    assert!(inn.accepted && inn.nis < threshold);
    let before = snapshot(&f);
    let inn = f.update(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(!inn.accepted && inn.nis > threshold);
    assert_eq!(f.n_gated(), 1);
    assert_eq!(f.last(), Some(inn));
    let after = snapshot(&f);
    assert_eq!((&after.0, &after.1), (&before.0, &before.1));
    // Without a gate the same outlier is used.
    let mut g = rb_filter(&UkfOptions {
        gate: None,
        ..Default::default()
    });
    g.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    g.update(&[0.005, 0.0, -0.005, 0.0, 0.01, 0.0]).unwrap();
    assert!(g.update(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap().accepted);
    assert!(g.filter_mean()[0] > 0.1);
}

#[test]
fn batch_equals_step_by_step_and_is_all_or_nothing() {
    let model = RigidBody6::new(ForceFrame::Body);
    let mut rng = Rng(3);
    let k = 50;
    let (mut u, mut poses, mut y) = (vec![], vec![], vec![]);
    let mut x = vec![0.0; 13];
    x[6] = 1.0;
    for _ in 0..k {
        let uk: Vec<f64> = (0..6).map(|_| rng.normal()).collect();
        poses.extend_from_slice(&x[..7]);
        x = fimrs::step(&model, &x, &uk, &TRUTH, 0.1, 1, true).unwrap();
        y.extend((7..13).map(|i| x[i] + 0.01 * rng.normal()));
        u.extend(uk);
    }
    let mk = || {
        RigidBody6Ukf::new(
            model,
            &[6.0, 5.0, 5.0, 7.0],
            &diag(&[4.0, 2.0, 2.0, 4.0]),
            &diag(&[1e-4; 6]),
            &UkfOptions::default(),
        )
        .unwrap()
    };
    let mut a = mk();
    let h = a.batch(k, &u, &poses, &y, &[0.1]).unwrap();
    let mut b = mk();
    for s in 0..k {
        b.predict(&u[6 * s..6 * s + 6], 0.1, &poses[7 * s..7 * s + 7])
            .unwrap();
        let inn = b.update(&y[6 * s..6 * s + 6]).unwrap();
        assert_eq!(h.nis[s], inn.nis);
        assert_eq!(&h.x[10 * s..10 * s + 10], b.x().as_slice());
    }
    assert_eq!(a.filter_mean(), b.filter_mean());
    assert_eq!(a.filter_cov(), b.filter_cov());

    // A bad quaternion at step 30: error names the step, nothing changes.
    let mut bad = poses.clone();
    bad[7 * 30 + 6] = 2.0;
    let mut c = mk();
    let before = snapshot(&c);
    let e = c.batch(k, &u, &bad, &y, &[0.1]).unwrap_err();
    assert!(e.to_string().starts_with("step 30: pose"), "{e}");
    assert_eq!(snapshot(&c), before);
    let e = c.batch(k, &u, &poses, &y[1..], &[0.1]).unwrap_err();
    assert!(matches!(e, FimError::Shape { .. }), "{e}");
}

#[test]
fn monte_carlo_nees_and_nis_are_consistent() {
    // Truth drawn from the filter's own prior and process model (constant θ,
    // velocity process noise Q_vv): average NEES ≈ n and NIS ≈ ny.
    let (runs, steps, n, ny) = (50, 80, 10, 6);
    let model = RigidBody6::default();
    let sv = 0.01;
    let qv = 0.002f64.powi(2);
    let mut q = diag(&[qv; 10]);
    for i in 6..10 {
        q[i * 10 + i] = 0.0;
    }
    let opts = UkfOptions {
        q: Some(q),
        p_velocity0: Some(diag(&[sv * sv; 6])),
        ..Default::default()
    };
    let theta0 = [9.0, 7.5, 6.5, 10.5];
    let p_theta0 = diag(&[
        0.8f64.powi(2),
        0.6f64.powi(2),
        0.6f64.powi(2),
        0.8f64.powi(2),
    ]);
    let r = diag(&[sv * sv; 6]);
    let mut nees = vec![0.0; steps];
    let mut nis = vec![0.0; steps];
    let mut rng = Rng(2024);
    for _ in 0..runs {
        let mut f = RigidBody6Ukf::new(model, &theta0, &p_theta0, &r, &opts).unwrap();
        // Truth ~ the filter's prior, in the filter's coordinates.
        let l = f.filter_cov().clone().cholesky().unwrap().unpack();
        let (zt, th) = loop {
            let xi: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
            let zt = f.filter_mean() + &l * nalgebra::DVector::from_column_slice(&xi);
            let mut th = [0.0; 4];
            to_theta(&RigidBody6::default(), &zt.as_slice()[6..], &mut th);
            if RigidBody6::default().check_physical("truth", &th).is_ok() {
                break (zt, th);
            }
        };
        let mut x = vec![0.0; 13];
        x[6] = 1.0;
        x[7..13].copy_from_slice(&zt.as_slice()[..6]);
        for k in 0..steps {
            let u: Vec<f64> = (0..6).map(|_| 2.0 * rng.normal()).collect();
            let pose = x[..7].to_vec();
            f.predict(&u, 0.1, &pose).unwrap();
            x = fimrs::step(&model, &x, &u, &th, 0.1, 1, true).unwrap();
            for xi in &mut x[7..13] {
                *xi += qv.sqrt() * rng.normal();
            }
            let y: Vec<f64> = (7..13).map(|i| x[i] + sv * rng.normal()).collect();
            nis[k] += f.update(&y).unwrap().nis / runs as f64;
            let truth: Vec<f64> = x[7..13].iter().chain(&th).copied().collect();
            nees[k] += f.nees(&truth).unwrap() / runs as f64;
        }
    }
    let bounds = |dof: usize| {
        (
            chi2_quantile(0.025, runs * dof).unwrap() / runs as f64,
            chi2_quantile(0.975, runs * dof).unwrap() / runs as f64,
        )
    };
    let inside = |v: &[f64], (lo, hi): (f64, f64)| {
        v.iter().filter(|&&a| a >= lo && a <= hi).count() as f64 / v.len() as f64
    };
    let (bn, by) = (bounds(n), bounds(ny));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    eprintln!(
        "NEES mean {:.3} in {:?}: {:.2} of steps; NIS mean {:.3} in {:?}: {:.2}",
        mean(&nees),
        bn,
        inside(&nees, bn),
        mean(&nis),
        by,
        inside(&nis, by)
    );
    assert!(bn.0 <= mean(&nees) && mean(&nees) <= bn.1);
    assert!(by.0 <= mean(&nis) && mean(&nis) <= by.1);
    assert!(inside(&nees, bn) >= 0.85 && inside(&nis, by) >= 0.85);
}

#[test]
fn default_gate_rejects_a_gross_outlier_and_reacquires_after_a_run_of_them() {
    let mut f = rb_filter(&UkfOptions::default());
    assert_eq!(f.gate().map(|g| g.0), Some(fimrs::ukf::DEFAULT_GATE));
    f.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    f.update(&[0.005, 0.0, -0.005, 0.0, 0.01, 0.0]).unwrap();
    let reacquire = fimrs::ukf::DEFAULT_REACQUIRE;
    // A sustained offset of 1 m/s: the first `reacquire - 1` are rejected...
    for k in 0..reacquire - 1 {
        f.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
        let before = snapshot(&f);
        let inn = f.update(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(!inn.accepted && !inn.reacquired, "step {k}");
        assert_eq!(snapshot(&f).0, before.0);
    }
    // ... then the filter trusts the sensor: the velocity jumps, the parameters barely move.
    f.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    let theta = f.theta();
    let inn = f.update(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(inn.accepted && inn.reacquired);
    assert_eq!(f.n_reacquired(), 1);
    assert!((f.x()[0] - 1.0).abs() < 0.05, "{}", f.x()[0]);
    for (a, b) in f.theta().iter().zip(&theta) {
        assert!((a / b - 1.0).abs() < 0.05, "{a} vs {b}");
    }
    // and the next consistent measurement passes the gate again
    f.predict(&[0.0; 6], 0.1, &IDENTITY_POSE).unwrap();
    assert!(f.update(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap().accepted);
    let c = f.consistency();
    assert_eq!(c.count, reacquire + 2);
    assert!(!c.consistent && c.gated_p_value < 1e-20, "{c:?}");
}

#[test]
fn an_update_that_would_wreck_the_parameters_is_refused_without_a_gate() {
    let mut f = rb_filter(&UkfOptions {
        gate: None,
        ..Default::default()
    });
    let u = [0.5, 0.0, 0.0, 0.2, 0.1, 0.0];
    for _ in 0..5 {
        f.predict(&u, 0.1, &IDENTITY_POSE).unwrap();
        f.update(&[0.005, 0.0, 0.0, 0.002, 0.001, 0.0]).unwrap();
    }
    let before = snapshot(&f);
    let e = f.update(&[50.0; 6]).unwrap_err();
    assert!(matches!(e, fimrs::FimError::Numerical { .. }), "{e}");
    assert!(e.to_string().contains("factor"), "{e}");
    assert_eq!(snapshot(&f), before);
    f.predict(&u, 0.1, &IDENTITY_POSE).unwrap();
}

#[test]
fn wide_priors_start_and_report_exactly_the_prior() {
    for sd in [30.0, 100.0, 1000.0] {
        let theta0 = [12.0, 5.0, 5.0, 7.0];
        let p0 = diag(&[sd * sd; 4]);
        let mut f = RigidBody6Ukf::new(
            RigidBody6::new(ForceFrame::Inertial),
            &theta0,
            &p0,
            &diag(&[2.5e-5; 6]),
            &UkfOptions::default(),
        )
        .unwrap();
        for (a, b) in f.p_theta().iter().zip(&p0) {
            assert!((a - b).abs() <= 1e-9 * sd * sd, "{a} vs {b}");
        }
        let u = [0.5, 0.0, 0.0, 0.2, 0.1, 0.3];
        for _ in 0..20 {
            f.predict(&u, 0.1, &IDENTITY_POSE).unwrap();
            f.update(&[0.0; 6]).unwrap();
        }
        assert!(f.theta().iter().all(|t| t.is_finite() && *t > 0.0));
    }
}
