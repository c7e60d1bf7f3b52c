//! # Unscented Kalman filter for mass and inertia
//!
//! Joint estimation of a model's velocities and parameters from measured
//! velocities, with the pose supplied by independent sensor fusion (the
//! paper's Implementation section). The filter state is
//!
//! ```text
//! z = [v, η],   θ = g(η)
//! ```
//!
//! with `v` the measured (velocity) states in [`Model::MEASURED`](crate::model::Model::MEASURED) order and
//! `η = log θ` (see below). RigidBody6:
//! `v = [v, ω]`, `θ = [m, Ixx, Iyy, Izz]`, 10 states; Planar3: `v = [vx, vy,
//! ωz]`, `θ = [m, Izz]`, 5 states.
//!
//! **Process.** Over an interval `dt` with input `u` and the known pose `p` at
//! its start, each sigma point `(v, η)` is mapped by the model's own RK4 (with
//! substeps) from the state assembled from `p` and `v`, with `θ = g(η)`; the
//! new velocities are read off, and `η` is kept (a random walk). Additive
//! process noise per predict call: `Q` is given in physical coordinates
//! `[v, θ]` and mapped to `[v, η]` at the current mean, `T⁻¹ Q T⁻ᵀ`.
//!
//! **Measurement.** `y = v + w`, `w ~ N(0, R)`. The measurement is linear in
//! the filter state (`H = [I 0]`), so the unscented transform of `h` is exact
//! and the update is computed in closed form: `S = P_vv + R`, `K = P Hᵀ S⁻¹`,
//! Joseph-form covariance `P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ`. This is the
//! same as passing sigma points redrawn from the predicted `(z̄, P)` through
//! `h`, which is what `filterpy`'s `UnscentedKalmanFilter` does.
//!
//! **Sigma points.** Van der Merwe's scaled set, see [`MerweWeights`]. The
//! defaults (α = 1, β = 2, κ = 0) have no negative weight. The transform is
//! evaluated in its centred form, which never forms the large negative centre
//! weight of small α and is positive semi-definite (plus `Q`) whenever
//! `β ≥ α²`, in particular for the defaults.
//!
//! **Physical consistency.** The filter estimates `η = log θ`, so the mean,
//! every sigma point the dynamics see and every estimate handed out has
//! `m > 0` and `I > 0` by construction. The triangle inequalities of the
//! principal inertias (`Ixx + Iyy ≥ Izz`, cyclic) are enforced by projecting
//! the updated mean onto the one violated inequality, in closed form and in
//! the metric of the filter's covariance; see [`PhysicalParameters`] for the
//! mechanism and for why a parametrization that builds the inequalities in
//! (log principal second moments) was rejected: it made the filter invent
//! information about unexcited axes. The prior is matched as a log-normal,
//! `P_η,ij = log(1 + P_θ,ij / (θ₀,i θ₀,j))`, and the parameter covariance is
//! reported through the inverse map, `P_θ,ij = θ_i θ_j (exp P_η,ij − 1)`, so a
//! fresh filter reports exactly its prior and a wide one (σ many times θ₀)
//! keeps its sigma points reasonable bodies; both maps are the delta method
//! to first order, which maps the process noise `Q` at the current mean. NEES
//! is computed in filter coordinates, where the filter's Gaussian lives.
//!
//! **Robustness.** Every operation computes the new mean and covariance on the
//! side, symmetrizes the covariance, and commits only if everything is finite
//! and a Cholesky factorization succeeds; otherwise it returns
//! [`FimError::Numerical`] and the filter is exactly as before. Invalid
//! arguments (wrong length, NaN/inf, non-unit pose quaternion, bad `dt`) are
//! rejected before anything is computed. A chi-square gate on the normalized
//! innovation squared (NIS), on by default ([`DEFAULT_GATE`]), rejects gross
//! outliers; the rejection is reported in the returned [`Innovation`] and
//! leaves the state unchanged. A run of rejections re-acquires (see
//! [`UkfOptions::reacquire`]), no accepted update may change a parameter by
//! more than [`MAX_PARAMETER_FACTOR`], and a windowed [`Monitor`] tests the
//! innovations for consistency with the noise model. Long batches and
//! predicts with many substeps poll for interruption ([`crate::interrupt`]).

mod chi2;
mod consistency;
mod detector;
pub mod log_cholesky;
mod physical;
mod replay;
mod sigma;
mod snapshot;

pub use chi2::{chi2_cdf, chi2_quantile};
pub use consistency::{binomial_tail, Consistency, Monitor, ALARM, DEFAULT_WINDOW};
pub use detector::{
    ChangeEvent, Detector, DetectorOptions, DetectorState, Test, DEFAULT_CHANNELS,
    DEFAULT_DETECTOR_WINDOW, DEFAULT_FALSE_ALARM_INTERVAL,
};
pub use physical::{
    chart_jacobian, pseudo_inertia_violation, to_eta, to_theta, PhysicalParameters,
    PSEUDO_INERTIA_TEXT,
};
pub use sigma::{MerweWeights, DEFAULT_ALPHA, DEFAULT_BETA, DEFAULT_KAPPA};

use crate::error::{check_finite, check_len, check_psd, check_spd, FimError, Result};
use crate::integrate::{check_dt, rk4_interruptible};
use crate::interrupt::Poll;
use crate::model::{
    quaternion, Model, Planar3, RigidBody6, RigidBody6Full, MAXN, QUATERNION_TOLERANCE,
};
use nalgebra::{DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};

/// The UKF of the 6DoF free flyer: `z = [v, ω, η]` (10), `y = [v, ω]` (6).
pub type RigidBody6Ukf = Ukf<RigidBody6>;
/// The UKF of the free flyer with full inertial parameters: `z = [v, ω, η]`
/// (16), `y = [v, ω]` (6); `η` the log-Cholesky coordinates of the
/// pseudo-inertia (see [`log_cholesky`]).
pub type RigidBody6FullUkf = Ukf<RigidBody6Full>;
/// The UKF of the planar free flyer: `z = [vx, vy, ωz, η]` (5), `y` (3).
pub type Planar3Ukf = Ukf<Planar3>;

/// Default velocity process noise as a fraction of `R` (per predict call).
///
/// Not smaller, although the model is exact: a Gaussian filter on the bilinear
/// gyroscopic coupling `(Izz − Iyy) ωy ωz` linearizes at its noisy estimate of
/// a zero rate and gains information the data do not hold. In the paper's 6DoF
/// setup without torque about z (σ = 5 mm/s, 0.005 rad/s, 100 s at 10 Hz,
/// rates ≈ 0.1 rad/s) σ(Izz) fell to 58 % of its prior with `1e-4 R` and stays
/// at 99 % with `1e-2 R`, while the excited parameters still reach 0.5–6 %.
pub const DEFAULT_Q_VELOCITY: f64 = 1e-2;
/// Default parameter random walk: standard deviation per predict call
/// relative to `θ₀` (a 0.001 % step: about 0.03 % after 1,000 steps).
pub const DEFAULT_Q_THETA_RELATIVE: f64 = 1e-5;
/// Default innovation gate: the χ² probability of the acceptance region. A
/// consistent filter rejects one measurement in 10,000 (NIS above 27.9 for six
/// channels, 21.1 for three); a gross outlier (a glitch of tens of σ on one
/// channel) is rejected and leaves the filter as it was.
pub const DEFAULT_GATE: f64 = 0.9999;
/// Default number of consecutive gated measurements after which the filter
/// trusts the sensor over its own prediction (see [`UkfOptions::reacquire`]).
pub const DEFAULT_REACQUIRE: usize = 10;
/// No single accepted update may change a parameter by more than this factor
/// (`|Δ log θ_i| ≤ ln 1e8`). Only an update far outside the gate can (a
/// 10⁴-σ glitch with the gate disabled); it fails with a numerical error and
/// leaves the filter unchanged rather than leaving `θ ≈ 1e-258` behind.
pub const MAX_PARAMETER_FACTOR: f64 = 1e8;

/// No single accepted update may move a parameter of either sign (one the
/// filter estimates in plain coordinates) by more than this many of its
/// standard deviations before the update; like [`MAX_PARAMETER_FACTOR`] for
/// the log parameters, only a gross outlier with the gate disabled can.
pub const MAX_PARAMETER_SIGMAS: f64 = 1e4;

/// Optional settings of [`Ukf::new`]; `Default` gives the documented defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct UkfOptions {
    /// Initial velocity estimate (default zeros).
    pub velocity0: Option<Vec<f64>>,
    /// Initial velocity covariance, row-major (default `R`).
    pub p_velocity0: Option<Vec<f64>>,
    /// Joint process noise of `[v, θ]` (physical), row-major `n × n`,
    /// symmetric positive semi-definite (default
    /// `diag(DEFAULT_Q_VELOCITY · R, (DEFAULT_Q_THETA_RELATIVE · θ₀)²)`).
    pub q: Option<Vec<f64>>,
    pub alpha: f64,
    pub beta: f64,
    pub kappa: f64,
    /// RK4 substeps per predict interval.
    pub substeps: usize,
    /// Innovation gate: the chi-square probability of the acceptance region
    /// (default [`DEFAULT_GATE`]); `None` accepts every measurement.
    pub gate: Option<f64>,
    /// Re-acquisition: after this many consecutive gated measurements the
    /// next one that fails the gate is taken as evidence that the prediction,
    /// not the sensor, is wrong (a wrong initial velocity, an unmodelled
    /// push): the velocity rows and columns of the covariance are scaled by
    /// `√(NIS/ny)` so that the measurement is consistent, and it is used. The
    /// parameters then move no more than a typical measurement moves them.
    /// `None` never re-acquires. Default [`DEFAULT_REACQUIRE`].
    pub reacquire: Option<usize>,
    /// Length of the consistency monitor's window (measurements, ≥ 1).
    pub nis_window: usize,
    /// Change detection on the innovations (see [`Detector`]); `None` assumes
    /// constant parameters.
    pub detector: Option<DetectorOptions>,
}

impl Default for UkfOptions {
    fn default() -> Self {
        Self {
            velocity0: None,
            p_velocity0: None,
            q: None,
            alpha: DEFAULT_ALPHA,
            beta: DEFAULT_BETA,
            kappa: DEFAULT_KAPPA,
            substeps: 1,
            gate: Some(DEFAULT_GATE),
            reacquire: Some(DEFAULT_REACQUIRE),
            nis_window: DEFAULT_WINDOW,
            detector: None,
        }
    }
}

/// Outcome of one measurement update.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Innovation {
    /// Normalized innovation squared `νᵀ S⁻¹ ν` (χ² with `ny` dof if consistent).
    pub nis: f64,
    /// `log N(y; ȳ, S)`.
    pub log_likelihood: f64,
    /// `false` if the gate rejected the measurement (state unchanged).
    pub accepted: bool,
    /// `true` if the updated mean was projected onto a triangle inequality.
    pub projected: bool,
    /// `true` if the measurement failed the gate but was used to re-acquire
    /// (see [`UkfOptions::reacquire`]).
    pub reacquired: bool,
}

/// Estimates after each step of [`Ukf::batch`], flat row-major buffers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct History {
    pub steps: usize,
    /// Joint mean `[v, θ]` after each step, `steps × n`.
    pub x: Vec<f64>,
    /// Joint covariance (delta method), `steps × n × n`.
    pub p: Vec<f64>,
    pub nis: Vec<f64>,
    pub log_likelihood: Vec<f64>,
    pub accepted: Vec<bool>,
}

/// Unscented Kalman filter on `z = [v, η]` for model `M`, with `n = ny + nθ`
/// filter states and `ny` measured velocities (the model's run-time dimensions).
#[derive(Clone, Debug)]
pub struct Ukf<M: PhysicalParameters> {
    model: M,
    /// `ny`, `nθ`, `n = ny + nθ`, number of pose states.
    ny: usize,
    np: usize,
    n: usize,
    npose: usize,
    z: DVector<f64>,
    p: DMatrix<f64>,
    /// Lower Cholesky factor of `p` (the sigma points of the next predict).
    l: DMatrix<f64>,
    /// Process noise of `[v, θ]` (physical coordinates).
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    weights: MerweWeights,
    substeps: usize,
    /// `(probability, NIS threshold)`.
    gate: Option<(f64, f64)>,
    last: Option<Innovation>,
    n_gated: usize,
    n_projected: usize,
    n_updates: usize,
    n_reacquired: usize,
    /// Consecutive measurements rejected by the gate up to now.
    run_gated: usize,
    reacquire: Option<usize>,
    monitor: Monitor,
    pose_idx: Vec<usize>,
    /// The covariance of `η` added back when a change is detected (the prior's,
    /// or the last [`Ukf::reset_parameters`]'s).
    p_eta_reopen: DMatrix<f64>,
    detector: Option<Detector>,
    events: Vec<ChangeEvent>,
    /// The last steps, to re-filter from a detected change's onset (with a detector).
    history: Option<replay::StepLog>,
}

/// The bookkeeping a replay must not change.
type Counters = (
    usize,
    usize,
    usize,
    usize,
    usize,
    Monitor,
    Option<Innovation>,
);

/// Prefix the `what` of an error with the batch step it happened at.
fn at_step(e: FimError, k: usize) -> FimError {
    let tag = |w: String| format!("step {k}: {w}");
    match e {
        FimError::Shape {
            what,
            expected,
            got,
        } => FimError::Shape {
            what: tag(what),
            expected,
            got,
        },
        FimError::NonFinite { what, index, value } => FimError::NonFinite {
            what: tag(what),
            index,
            value,
        },
        FimError::Value {
            what,
            expected,
            got,
        } => FimError::Value {
            what: tag(what),
            expected,
            got,
        },
        FimError::NotPositiveDefinite {
            what,
            expected,
            got,
        } => FimError::NotPositiveDefinite {
            what: tag(what),
            expected,
            got,
        },
        FimError::Numerical { what, reason } => FimError::Numerical {
            what: tag(what),
            reason,
        },
        FimError::Interrupted => FimError::Interrupted,
    }
}

impl<M: PhysicalParameters> Ukf<M> {
    /// A filter with prior `θ ~ (theta0, p_theta0)` (physical coordinates,
    /// row-major `nθ × nθ`), measurement noise `r` (row-major `ny × ny`) and
    /// the options in `opts`.
    pub fn new(
        model: M,
        theta0: &[f64],
        p_theta0: &[f64],
        r: &[f64],
        opts: &UkfOptions,
    ) -> Result<Self> {
        let (ny, np) = (model.measured().len(), model.np());
        let n = ny + np;
        model.check_physical("theta0", theta0)?;
        let p_theta = check_spd("P_theta0", p_theta0, np)?;
        let r = check_spd("R", r, ny)?;
        let weights = MerweWeights::new(n, opts.alpha, opts.beta, opts.kappa)?;
        Self::check_options(opts)?;
        let v0 = match &opts.velocity0 {
            Some(v) => {
                check_len("velocity0", v, ny)?;
                check_finite("velocity0", v)?;
                v.clone()
            }
            None => vec![0.0; ny],
        };
        let p_v0 = match &opts.p_velocity0 {
            Some(p) => check_spd("P_velocity0", p, ny)?,
            None => r.clone(),
        };
        let q = match &opts.q {
            Some(q) => check_psd("Q", q, n)?,
            None => {
                let mut q = DMatrix::zeros(n, n);
                q.view_mut((0, 0), (ny, ny))
                    .copy_from(&(&r * DEFAULT_Q_VELOCITY));
                for i in 0..np {
                    let scale = if model.is_positive(i) {
                        theta0[i]
                    } else {
                        p_theta[(i, i)].sqrt()
                    };
                    q[(ny + i, ny + i)] = (DEFAULT_Q_THETA_RELATIVE * scale).powi(2);
                }
                q
            }
        };
        let gate = match opts.gate {
            Some(g) => Some((g, chi2_quantile(g, ny)?)),
            None => None,
        };

        // Prior in filter coordinates: η₀ = g⁻¹(θ₀), P_η the log-normal match.
        let mut z = DVector::zeros(n);
        z.rows_mut(0, ny).copy_from_slice(&v0);
        to_eta(&model, theta0, &mut z.as_mut_slice()[ny..]);
        let mut p = DMatrix::zeros(n, n);
        p.view_mut((0, 0), (ny, ny)).copy_from(&p_v0);
        let p_eta = prior_eta(&model, theta0, &p_theta)?;
        p.view_mut((ny, ny), (np, np)).copy_from(&p_eta);
        let (z, p, l) = Self::finalize(z, p, "UKF prior")?;
        let pose_idx = model.pose_indices();
        let detector = match &opts.detector {
            Some(d) => Some(Detector::new(d, ny, np)?),
            None => None,
        };
        let history = opts
            .detector
            .as_ref()
            .map(|d| replay::StepLog::new(d.window + d.window / d.channels + 2));
        Ok(Self {
            ny,
            np,
            n,
            npose: pose_idx.len(),
            model,
            z,
            p,
            l,
            q,
            r,
            weights,
            substeps: opts.substeps,
            gate,
            last: None,
            n_gated: 0,
            n_projected: 0,
            n_updates: 0,
            n_reacquired: 0,
            run_gated: 0,
            reacquire: opts.reacquire,
            monitor: Monitor::new(opts.nis_window),
            pose_idx,
            p_eta_reopen: p_eta,
            detector,
            events: Vec::new(),
            history,
        })
    }

    /// Validate the scalar options.
    fn check_options(opts: &UkfOptions) -> Result<()> {
        if opts.substeps == 0 {
            return Err(FimError::value("substeps", "at least 1", opts.substeps));
        }
        if opts.nis_window == 0 {
            return Err(FimError::value("nis_window", "at least 1", opts.nis_window));
        }
        if opts.reacquire == Some(0) {
            return Err(FimError::value(
                "reacquire",
                "at least 1 consecutive gated measurement, or None",
                0,
            ));
        }
        if let Some(g) = opts.gate {
            if !(g.is_finite() && g > 0.0 && g < 1.0) {
                return Err(FimError::value(
                    "gate",
                    "a chi-square probability in (0, 1), e.g. 0.999, or None",
                    g,
                ));
            }
        }
        Ok(())
    }

    /// Symmetrize, check finiteness and factorize; the triple to commit.
    fn finalize(
        z: DVector<f64>,
        p: DMatrix<f64>,
        what: &str,
    ) -> Result<(DVector<f64>, DMatrix<f64>, DMatrix<f64>)> {
        if z.iter().chain(p.iter()).any(|a| !a.is_finite()) {
            return Err(FimError::numerical(
                what,
                "the mean or covariance is not finite (the dynamics overflowed?)",
            ));
        }
        let mut p = p;
        let n = p.nrows();
        for j in 0..n {
            for i in 0..j {
                let a = 0.5 * (p[(i, j)] + p[(j, i)]);
                p[(i, j)] = a;
                p[(j, i)] = a;
            }
        }
        match p.clone().cholesky() {
            Some(c) => Ok((z, p, c.unpack())),
            None => {
                let ev = p.symmetric_eigenvalues().min();
                Err(FimError::numerical(
                    what,
                    format!(
                        "the covariance lost positive definiteness (smallest eigenvalue {ev:.3e}); \
                         the filter state is unchanged"
                    ),
                ))
            }
        }
    }

    /// Validate a pose and scatter it into a full state (velocities zero).
    fn pose_state(&self, pose: &[f64]) -> Result<[f64; MAXN]> {
        check_len("pose", pose, self.npose)?;
        check_finite("pose", pose)?;
        let mut x = [0.0; MAXN];
        for (k, &i) in self.pose_idx.iter().enumerate() {
            x[i] = pose[k];
        }
        if let Some(iq) = self.model.quaternion() {
            let n = quaternion::norm(&x[iq..iq + 4]);
            if (n - 1.0).abs() > QUATERNION_TOLERANCE {
                let kq = self.pose_idx.iter().position(|&i| i == iq).unwrap_or(iq);
                return Err(FimError::value(
                    format!("pose: quaternion pose[{kq}..{}]", kq + 4),
                    format!("unit norm (within {QUATERNION_TOLERANCE:e})"),
                    format!("norm {n}"),
                ));
            }
            x[iq..iq + 4].iter_mut().for_each(|a| *a /= n);
        }
        Ok(x)
    }

    /// The process map of one sigma point: RK4 from `(pose, v)` with `θ = g(η)`,
    /// written into `next`.
    #[inline]
    fn process(
        &self,
        s: &[f64],
        x0: &[f64; MAXN],
        u: &[f64],
        dt: f64,
        poll: &mut Poll,
        next: &mut [f64],
    ) -> Result<()> {
        let (nx, ny, np) = (self.model.nx(), self.ny, self.np);
        let mut x = *x0;
        for (k, &i) in self.model.measured().iter().enumerate() {
            x[i] = s[k];
        }
        let mut theta = [0.0; MAXN];
        to_theta(&self.model, &s[ny..], &mut theta[..np]);
        let mut out = [0.0; MAXN];
        rk4_interruptible(
            &self.model,
            &x[..nx],
            u,
            &theta[..np],
            dt,
            self.substeps,
            &mut out[..nx],
            poll,
        )?;
        next.copy_from_slice(s);
        for (k, &i) in self.model.measured().iter().enumerate() {
            next[k] = out[i];
        }
        Ok(())
    }

    /// Time update over `dt` with input `u` (held constant) and the pose at the
    /// start of the interval (`[r, q]` for RigidBody6, `[px, py, ψ]` for
    /// Planar3; a quaternion within the tolerance of unit norm is normalized).
    pub fn predict(&mut self, u: &[f64], dt: f64, pose: &[f64]) -> Result<()> {
        self.predict_polled(u, dt, pose, &mut Poll::new())
    }

    /// [`Ukf::predict`] counting its work on a caller's interrupt poll (a
    /// batch polls across its steps, so it stops within one polling period).
    fn predict_polled(&mut self, u: &[f64], dt: f64, pose: &[f64], poll: &mut Poll) -> Result<()> {
        self.model.check_input("u", u)?;
        check_dt(dt, self.substeps)?;
        let x0 = self.pose_state(pose)?;
        self.record_predict(u, dt, pose);
        let n = self.n;
        let w = self.weights;
        let c = w.scale().sqrt();
        // Columns: χ₀, then χ₀ ± c Lⱼ.
        let mut chi = DMatrix::<f64>::zeros(n, 2 * n + 1);
        let mut sigma = vec![0.0; n];
        sigma.copy_from_slice(self.z.as_slice());
        self.process(&sigma, &x0, u, dt, poll, chi.column_mut(0).as_mut_slice())?;
        for j in 0..n {
            for sign in [1.0, -1.0] {
                for i in 0..n {
                    sigma[i] = self.z[i] + sign * c * self.l[(i, j)];
                }
                let col = if sign > 0.0 { 1 + j } else { 1 + n + j };
                self.process(&sigma, &x0, u, dt, poll, chi.column_mut(col).as_mut_slice())?;
            }
        }
        if self.detector.is_some() {
            let j = self.process_jacobian(&chi, c)?;
            if let Some(det) = self.detector.as_mut() {
                det.predict(&j);
            }
        }
        // The unscented transform in its centred form (see `MerweWeights`): with
        // dᵢ = χᵢ − χ₀ and e = Wᵢ Σ dᵢ, mean = χ₀ + e and P = Wᵢ Σ dᵢdᵢᵀ + (β − α²) eeᵀ.
        let chi0 = chi.column(0).into_owned();
        let mut e = DVector::zeros(n);
        for j in 1..=2 * n {
            let mut col = chi.column_mut(j);
            col -= &chi0;
            e += &col;
        }
        e *= w.wi;
        let mut p = self.q_filter();
        let d = chi.columns(1, 2 * n);
        add_product(&mut p, w.wi, 2 * n, |i, c| d[(i, c)], |c, j| d[(j, c)]);
        p.ger(w.beta - w.alpha * w.alpha, &e, &e, 1.0);
        e += &chi0;
        let (z, p, l) = Self::finalize(e, p, "UKF predict")?;
        self.z = z;
        self.p = p;
        self.l = l;
        Ok(())
    }

    /// The velocity rows of the filter's statistical linearization of the
    /// process, `J_v = D_v L⁻¹`, with `D_v` the central differences
    /// `(χ₊ⱼ − χ₋ⱼ) / 2c` of the propagated sigma points' velocities (columns
    /// `1..=n` and `n+1..=2n` of `chi`) and `L` the factor they were drawn with.
    fn process_jacobian(&self, chi: &DMatrix<f64>, c: f64) -> Result<DMatrix<f64>> {
        let (n, ny) = (self.n, self.ny);
        let dt = DMatrix::from_fn(n, ny, |j, i| {
            (chi[(i, 1 + j)] - chi[(i, 1 + n + j)]) / (2.0 * c)
        });
        let jt = self
            .l
            .tr_solve_lower_triangular(&dt)
            .ok_or_else(|| FimError::numerical("UKF predict", "singular covariance factor"))?;
        Ok(jt.transpose())
    }

    /// Measurement update with measured velocities `y` (in the model's
    /// `measured` order). Returns the innovation statistics; if the gate
    /// rejects `y` the state is unchanged and `accepted` is `false`.
    pub fn update(&mut self, y: &[f64]) -> Result<Innovation> {
        self.update_with(y, None)
    }

    /// [`Ukf::update`] with this measurement's own noise covariance `r`
    /// (`ny x ny`, symmetric positive definite; `None`: the filter's `R`),
    /// e.g. the covariance an odometry message carries. The filter's `R` is
    /// unchanged.
    ///
    /// # Errors
    /// A wrong-size or non-finite `y`, an `r` that is not SPD (the filter is
    /// then unchanged), or the numerical failures of [`Ukf::update`].
    pub fn update_with_covariance(&mut self, y: &[f64], r: Option<&[f64]>) -> Result<Innovation> {
        let r = r.map(|r| check_spd("R", r, self.ny)).transpose()?;
        self.update_with(y, r)
    }

    /// The update with an optional, already checked, measurement covariance.
    fn update_with(&mut self, y: &[f64], r: Option<DMatrix<f64>>) -> Result<Innovation> {
        check_len("y", y, self.ny)?;
        check_finite("y", y)?;
        self.record_measurement(y, r.as_ref());
        let default = r.map(|r| std::mem::replace(&mut self.r, r));
        let measured = self.measure(y);
        if let Some(d) = default {
            self.r = d;
        }
        let (innovation, alarm) = measured?;
        if let Some(event) = alarm {
            self.respond(event);
        }
        Ok(innovation)
    }

    /// Replace the measurement noise covariance `R` (`ny x ny`, symmetric
    /// positive definite) used by later updates.
    ///
    /// # Errors
    /// An `r` of the wrong size, not finite or not SPD (nothing changes).
    pub fn set_r(&mut self, r: &[f64]) -> Result<()> {
        self.r = check_spd("R", r, self.ny)?;
        Ok(())
    }

    /// The update proper with the current `R`: the innovation and the
    /// detector's alarm, if any (not yet responded to).
    fn measure(&mut self, y: &[f64]) -> Result<(Innovation, Option<ChangeEvent>)> {
        let ny = self.ny;
        let run_before = self.run_gated;
        let nu = DVector::from_fn(ny, |i, _| y[i] - self.z[i]);
        let chol = self.innovation_factor(&self.p)?;
        let nis = nu.dot(&chol.solve(&nu));
        let log_likelihood =
            -0.5 * (nis + ny as f64 * (2.0 * std::f64::consts::PI).ln() + chol.ln_determinant());
        let exceeded = self.gate.is_some_and(|(_, t)| nis > t);
        let reacquired = exceeded && self.reacquire.is_some_and(|r| self.run_gated + 1 >= r);
        let mut innovation = Innovation {
            nis,
            log_likelihood,
            accepted: !exceeded || reacquired,
            projected: false,
            reacquired,
        };
        let mut alarm: Option<ChangeEvent>;
        if !innovation.accepted {
            self.n_gated += 1;
            self.run_gated += 1;
            let (update, cap) = (self.n_updates, self.gate.map_or(f64::INFINITY, |g| g.1));
            alarm = self
                .detector
                .as_mut()
                .and_then(|d| d.gated(update, nis, cap));
            if let Some(event) = alarm.as_mut() {
                // The run of rejections began with the change.
                event.onset = self.run_gated + 1;
            }
        } else {
            // Re-acquisition: scale the velocity rows and columns by √(NIS/ny).
            let scaled;
            let (p, chol) = if reacquired {
                let mut d = DVector::repeat(self.n, 1.0);
                d.rows_mut(0, ny).fill((nis / ny as f64).sqrt());
                scaled = self.p.component_mul(&(&d * d.transpose()));
                let chol = self.innovation_factor(&scaled)?;
                (&scaled, chol)
            } else {
                (&self.p, chol)
            };
            let (z, p, l, projected, kt) = self.corrected(p, &chol, &nu)?;
            innovation.projected = projected;
            self.z = z;
            self.p = p;
            self.l = l;
            self.n_projected += projected as usize;
            self.n_reacquired += reacquired as usize;
            self.run_gated = 0;
            let update = self.n_updates;
            alarm = self
                .detector
                .as_mut()
                .and_then(|d| d.update(update, &nu, nis, &chol, &kt));
            if let Some(event) = alarm.as_mut().filter(|_| run_before > 0) {
                // Accepted after a run of rejections: the run began with the change.
                event.onset = run_before + 1;
            }
        }
        self.n_updates += 1;
        self.monitor.record(nis, exceeded);
        self.last = Some(innovation);
        Ok((innovation, alarm))
    }

    /// Cholesky factor of the innovation covariance `S = P_vv + R` of `p`.
    fn innovation_factor(&self, p: &DMatrix<f64>) -> Result<nalgebra::Cholesky<f64, Dyn>> {
        let ny = self.ny;
        let s = p.view((0, 0), (ny, ny)) + &self.r;
        s.cholesky().ok_or_else(|| {
            FimError::numerical(
                "UKF update",
                "the innovation covariance S = P_vv + R is not positive definite; \
                 the filter state is unchanged",
            )
        })
    }

    /// The Kalman correction of `(z, p)` by innovation `nu` (Joseph form, `chol`
    /// the factor of its `S`), projected and checked; nothing is committed.
    #[allow(clippy::type_complexity)]
    fn corrected(
        &self,
        p: &DMatrix<f64>,
        chol: &nalgebra::Cholesky<f64, Dyn>,
        nu: &DVector<f64>,
    ) -> Result<(DVector<f64>, DMatrix<f64>, DMatrix<f64>, bool, DMatrix<f64>)> {
        let ny = self.ny;
        // Kᵀ = S⁻¹ P_zyᵀ = S⁻¹ P[0..ny, :] (P symmetric, H = [I 0]).
        let mut kt = p.rows(0, ny).into_owned();
        chol.solve_mut(&mut kt);
        let mut z = self.z.clone();
        for i in 0..self.n {
            z[i] += (0..ny).map(|q| kt[(q, i)] * nu[q]).sum::<f64>();
        }
        // Joseph form P⁺ = A P Aᵀ + K R Kᵀ with A = I − K H: A P = P − K P[0..ny, :],
        // (A P) Aᵀ = A P − (A P)[:, 0..ny] Kᵀ. Small products as plain loops (a
        // general matrix product packs its operands, which costs more than the
        // arithmetic at these sizes).
        let mut ap = p.clone();
        add_product(&mut ap, -1.0, ny, |i, q| kt[(q, i)], |q, j| p[(q, j)]);
        let mut p = ap.clone();
        add_product(&mut p, -1.0, ny, |i, q| ap[(i, q)], |q, j| kt[(q, j)]);
        let mut rk = DMatrix::zeros(ny, self.n);
        add_product(&mut rk, 1.0, ny, |q, s| self.r[(q, s)], |s, j| kt[(s, j)]);
        add_product(&mut p, 1.0, ny, |i, q| kt[(q, i)], |q, j| rk[(q, j)]);
        self.check_parameter_step(&z)?;
        let projected = self.project(&mut z, &p);
        let (z, p, l) = Self::finalize(z, p, "UKF update")?;
        Ok((z, p, l, projected, kt))
    }

    fn counters(&self) -> Counters {
        (
            self.n_gated,
            self.n_projected,
            self.n_updates,
            self.n_reacquired,
            self.run_gated,
            self.monitor.clone(),
            self.last,
        )
    }

    fn set_counters(&mut self, c: Counters) {
        (
            self.n_gated,
            self.n_projected,
            self.n_updates,
            self.n_reacquired,
            self.run_gated,
            self.monitor,
            self.last,
        ) = c;
    }

    /// Re-open the parameter covariance after a detected change: add the
    /// re-open covariance to the `η` block (positive definite plus positive
    /// definite stays so).
    fn reopen(&mut self) {
        let (ny, np) = (self.ny, self.np);
        let mut p = self.p.clone();
        let mut block = p.view_mut((ny, ny), (np, np));
        block += &self.p_eta_reopen;
        if let Ok((z, p, l)) = Self::finalize(self.z.clone(), p, "UKF re-open") {
            self.z = z;
            self.p = p;
            self.l = l;
        }
    }

    /// Restart the parameter covariance at the current mean, as an announced
    /// change does: the re-open covariance, uncorrelated with the velocities.
    fn restart_parameters(&mut self) {
        let (ny, np) = (self.ny, self.np);
        let mut p = self.p.clone();
        p.view_mut((0, ny), (ny, np)).fill(0.0);
        p.view_mut((ny, 0), (np, ny)).fill(0.0);
        p.view_mut((ny, ny), (np, np)).copy_from(&self.p_eta_reopen);
        match Self::finalize(self.z.clone(), p, "UKF restart") {
            Ok((z, p, l)) => (self.z, self.p, self.l) = (z, p, l),
            Err(_) => self.reopen(),
        }
    }

    /// An announced change of the parameters (a grasp, a tool change): the
    /// parameter estimate becomes `theta` (kept when `None`) with covariance
    /// `p_theta` (physical coordinates, row-major `nθ × nθ`), uncorrelated with
    /// the velocities; the velocity estimate is kept. The change detector
    /// restarts and `p_theta` becomes the covariance it re-opens with. On an
    /// error nothing changes.
    pub fn reset_parameters(&mut self, theta: Option<&[f64]>, p_theta: &[f64]) -> Result<()> {
        let (ny, np) = (self.ny, self.np);
        let theta = match theta {
            Some(t) => t.to_vec(),
            None => self.theta(),
        };
        self.model.check_physical("theta", &theta)?;
        let p_theta = check_spd("P_theta", p_theta, np)?;
        let p_eta = prior_eta(&self.model, &theta, &p_theta)?;
        let mut z = self.z.clone();
        to_eta(&self.model, &theta, &mut z.as_mut_slice()[ny..]);
        let mut p = self.p.clone();
        p.view_mut((0, ny), (ny, np)).fill(0.0);
        p.view_mut((ny, 0), (np, ny)).fill(0.0);
        p.view_mut((ny, ny), (np, np)).copy_from(&p_eta);
        let (z, p, l) = Self::finalize(z, p, "UKF reset_parameters")?;
        self.z = z;
        self.p = p;
        self.l = l;
        self.p_eta_reopen = p_eta;
        if let Some(d) = self.detector.as_mut() {
            d.restart();
        }
        Ok(())
    }

    /// An announced change of unknown size: the parameter standard deviations
    /// (in the filter's coordinates) grow by `√factor`, their correlations kept
    /// (the parameter rows and columns of the covariance are scaled). `factor`
    /// must be finite and at least 1. The change detector restarts.
    pub fn inflate_parameters(&mut self, factor: f64) -> Result<()> {
        if !(factor.is_finite() && factor >= 1.0) {
            return Err(FimError::value(
                "factor",
                "a finite covariance factor of at least 1",
                factor,
            ));
        }
        let (ny, n) = (self.ny, self.n);
        let d = DVector::from_fn(n, |i, _| if i < ny { 1.0 } else { factor.sqrt() });
        let p = self.p.component_mul(&(&d * d.transpose()));
        let (z, p, l) = Self::finalize(self.z.clone(), p, "UKF inflate_parameters")?;
        self.z = z;
        self.p = p;
        self.l = l;
        if let Some(det) = self.detector.as_mut() {
            det.restart();
        }
        Ok(())
    }

    /// Changes the detector found, in order.
    pub fn events(&self) -> &[ChangeEvent] {
        &self.events
    }

    /// The change detector, if enabled.
    pub fn detector(&self) -> Option<&Detector> {
        self.detector.as_ref()
    }

    /// Refuse an update that would change a positive parameter by more than
    /// [`MAX_PARAMETER_FACTOR`], or move a parameter of either sign by more
    /// than [`MAX_PARAMETER_SIGMAS`] of its standard deviation before the update.
    fn check_parameter_step(&self, z: &DVector<f64>) -> Result<()> {
        let limit = MAX_PARAMETER_FACTOR.ln();
        for i in 0..self.np {
            let k = self.ny + i;
            let step = z[k] - self.z[k];
            let positive = self.model.is_positive(i) && self.model.elementwise();
            let sigma = self.p[(k, k)].sqrt();
            let too_far = if positive {
                step.abs() > limit
            } else {
                step.abs() > MAX_PARAMETER_SIGMAS * sigma
            };
            if step.is_nan() || too_far {
                let by = if positive {
                    format!("by a factor of {:.3e}", step.exp())
                } else {
                    format!("by {:.3e} standard deviations", step / sigma)
                };
                return Err(FimError::numerical(
                    "UKF update",
                    format!(
                        "the measurement would change {} {by} in one update \
                         (an outlier far outside the noise model; enable the innovation gate); \
                         the filter state is unchanged",
                        if self.model.elementwise() {
                            self.model.param_name(i).to_string()
                        } else {
                            format!("parameter coordinate {i}")
                        },
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The parameter covariance `P_θ` of filter coordinates `(z, p)`, row-major
    /// (the inverse of the prior's map, see [`log_normal_prior`]).
    fn physical_parameter_cov(&self, z: &DVector<f64>, p: &DMatrix<f64>) -> Vec<f64> {
        let (ny, np) = (self.ny, self.np);
        if !self.model.elementwise() {
            let j = chart_jacobian(&self.model, &z.as_slice()[ny..]);
            let pt = &j * p.view((ny, ny), (np, np)) * j.transpose();
            return pt.transpose().as_slice().to_vec();
        }
        let mut theta = [0.0; MAXN];
        to_theta(&self.model, &z.as_slice()[ny..], &mut theta[..np]);
        let mut out = vec![0.0; np * np];
        for i in 0..np {
            for k in 0..np {
                let pe = p[(ny + i, ny + k)];
                out[i * np + k] = match (self.model.is_positive(i), self.model.is_positive(k)) {
                    (true, true) => theta[i] * theta[k] * pe.exp_m1(),
                    (true, false) => theta[i] * pe,
                    (false, true) => pe * theta[k],
                    (false, false) => pe,
                };
            }
        }
        out
    }

    /// Project the parameter part of `z` onto a violated constraint (see
    /// [`PhysicalParameters::project`]); `true` if it moved.
    fn project(&self, z: &mut DVector<f64>, p: &DMatrix<f64>) -> bool {
        let (ny, np) = (self.ny, self.np);
        if self.model.n_constraints() == 0 {
            return false;
        }
        let mut theta = [0.0; MAXN];
        to_theta(&self.model, &z.as_slice()[ny..], &mut theta[..np]);
        if self.model.check_physical("theta", &theta[..np]).is_ok() {
            return false;
        }
        let mut p_theta = vec![0.0; np * np];
        for i in 0..np {
            let ti = if self.model.is_positive(i) {
                theta[i]
            } else {
                1.0
            };
            for k in 0..np {
                let tk = if self.model.is_positive(k) {
                    theta[k]
                } else {
                    1.0
                };
                p_theta[i * np + k] = ti * p[(ny + i, ny + k)] * tk;
            }
        }
        match self.model.project(&theta[..np], &p_theta[..np * np]) {
            Some(t) => {
                to_eta(&self.model, &t[..np], &mut z.as_mut_slice()[ny..]);
                true
            }
            None => false,
        }
    }

    /// Run `steps` predict + update pairs over recorded arrays (row-major):
    /// inputs `steps × nu`, poses `steps × npose` (each at the start of its
    /// interval), measurements `steps × ny` (each at the end), and `dt` of
    /// length 1 or `steps`. All or nothing: on any error the filter is
    /// unchanged and the error names the step.
    pub fn batch(
        &mut self,
        steps: usize,
        u: &[f64],
        poses: &[f64],
        y: &[f64],
        dt: &[f64],
    ) -> Result<History> {
        let shape = |what: &str, v: &[f64], cols: usize| -> Result<()> {
            if v.len() != steps * cols {
                return Err(FimError::shape(
                    what,
                    format!("{steps} x {cols} values"),
                    format!("{} values", v.len()),
                ));
            }
            check_finite(what, v)
        };
        let (n, ny, nu, npose) = (self.n, self.ny, self.model.nu(), self.npose);
        shape("U", u, nu)?;
        shape("poses", poses, npose)?;
        shape("Y", y, ny)?;
        if dt.len() != 1 && dt.len() != steps {
            return Err(FimError::shape(
                "dt",
                format!("a scalar or {steps} values"),
                format!("{} values", dt.len()),
            ));
        }
        let mut f = self.clone();
        let mut h = History {
            steps,
            x: Vec::with_capacity(steps * n),
            p: Vec::with_capacity(steps * n * n),
            nis: Vec::with_capacity(steps),
            log_likelihood: Vec::with_capacity(steps),
            accepted: Vec::with_capacity(steps),
        };
        let mut poll = Poll::new();
        for k in 0..steps {
            poll.tick()?;
            let dtk = if dt.len() == 1 { dt[0] } else { dt[k] };
            f.predict_polled(
                &u[k * nu..(k + 1) * nu],
                dtk,
                &poses[k * npose..(k + 1) * npose],
                &mut poll,
            )
            .map_err(|e| at_step(e, k))?;
            let inn = f
                .update(&y[k * ny..(k + 1) * ny])
                .map_err(|e| at_step(e, k))?;
            h.x.extend_from_slice(f.x().as_slice());
            h.p.extend(f.p().transpose().iter());
            h.nis.push(inn.nis);
            h.log_likelihood.push(inn.log_likelihood);
            h.accepted.push(inn.accepted);
        }
        *self = f;
        Ok(h)
    }

    /// The diagonal of `T = ∂[v, θ]/∂[v, η]` at the current mean: `1` for the
    /// velocities and the plain parameters, `θ_i` for the log ones.
    fn to_physical(&self) -> DVector<f64> {
        let mut d = DVector::repeat(self.n, 1.0);
        for i in 0..self.np {
            if self.model.is_positive(i) {
                d[self.ny + i] = self.z[self.ny + i].exp();
            }
        }
        d
    }

    /// `T = ∂[v, θ]/∂[v, η]` at the current mean (any chart).
    fn to_physical_matrix(&self) -> DMatrix<f64> {
        let (ny, np) = (self.ny, self.np);
        let mut t = DMatrix::identity(self.n, self.n);
        if self.model.elementwise() {
            t.set_diagonal(&self.to_physical());
        } else {
            let j = chart_jacobian(&self.model, &self.z.as_slice()[ny..]);
            t.view_mut((ny, ny), (np, np)).copy_from(&j);
        }
        t
    }

    /// The process noise in the filter's coordinates, `T⁻¹ Q T⁻ᵀ` at the
    /// current mean (a diagonal scaling for an elementwise chart).
    fn q_filter(&self) -> DMatrix<f64> {
        let n = self.n;
        let mut q = self.q.clone();
        if self.model.elementwise() {
            let t = self.to_physical();
            for j in 0..n {
                for i in 0..n {
                    q[(i, j)] /= t[i] * t[j];
                }
            }
            return q;
        }
        match self.to_physical_matrix().lu().try_inverse() {
            Some(ti) => &ti * q * ti.transpose(),
            None => q,
        }
    }

    /// Joint mean in physical coordinates, `[v, θ]` with `θ = g(η̂)`.
    pub fn x(&self) -> DVector<f64> {
        let mut x = self.z.clone();
        let ny = self.ny;
        to_theta(
            &self.model,
            &self.z.as_slice()[ny..],
            &mut x.as_mut_slice()[ny..],
        );
        x
    }

    /// Joint covariance in physical coordinates: `T P Tᵀ` (the delta method),
    /// except the parameter block, which inverts the prior's map: between log
    /// parameters the log-normal covariance `θ_i θ_j (exp P_η,ij − 1)` (so that a
    /// fresh filter reports exactly its prior; equal to the delta method to first
    /// order, and positive semi-definite).
    pub fn p(&self) -> DMatrix<f64> {
        if !self.model.elementwise() {
            let t = self.to_physical_matrix();
            return &t * &self.p * t.transpose();
        }
        let d = self.to_physical();
        let mut p = self.p.component_mul(&(&d * d.transpose()));
        let (ny, np) = (self.ny, self.np);
        let pt = self.physical_parameter_cov(&self.z, &self.p);
        for i in 0..np {
            for k in 0..np {
                p[(ny + i, ny + k)] = pt[i * np + k];
            }
        }
        p
    }

    /// Parameter estimate `θ̂ = g(η̂)` (always physical).
    pub fn theta(&self) -> Vec<f64> {
        self.x().as_slice()[self.ny..].to_vec()
    }

    /// Marginal parameter covariance `P_θ`, row-major `nθ × nθ`.
    pub fn p_theta(&self) -> Vec<f64> {
        self.physical_parameter_cov(&self.z, &self.p)
    }

    /// Mean the filter propagates, `[v, η]`.
    pub fn filter_mean(&self) -> &DVector<f64> {
        &self.z
    }

    /// Covariance the filter propagates (of `[v, η]`).
    pub fn filter_cov(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Normalized estimation error squared of a true joint state `[v, θ]`
    /// (physical), computed in filter coordinates where the filter's Gaussian lives.
    pub fn nees(&self, x_true: &[f64]) -> Result<f64> {
        let ny = self.ny;
        check_len("x_true", x_true, self.n)?;
        check_finite("x_true", x_true)?;
        self.model
            .check_physical("x_true parameters", &x_true[ny..])?;
        let mut z = DVector::from_column_slice(x_true);
        to_eta(&self.model, &x_true[ny..], &mut z.as_mut_slice()[ny..]);
        let e = z - &self.z;
        let w = self
            .l
            .solve_lower_triangular(&e)
            .ok_or_else(|| FimError::numerical("nees", "singular covariance factor"))?;
        Ok(w.norm_squared())
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// Filter dimension `n = ny + nθ`.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of measured velocities.
    pub fn ny(&self) -> usize {
        self.ny
    }
    /// Number of pose states the filter is given.
    pub fn npose(&self) -> usize {
        self.npose
    }
    /// Sigma-point weights.
    pub fn weights(&self) -> &MerweWeights {
        &self.weights
    }
    /// Process noise of `[v, θ]` (physical coordinates).
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }
    /// Measurement noise covariance.
    pub fn r(&self) -> &DMatrix<f64> {
        &self.r
    }
    /// RK4 substeps per predict.
    pub fn substeps(&self) -> usize {
        self.substeps
    }
    /// Gate probability and its NIS threshold `χ²_ny⁻¹(gate)`.
    pub fn gate(&self) -> Option<(f64, f64)> {
        self.gate
    }
    /// Statistics of the last update (gated or not), `None` before the first.
    pub fn last(&self) -> Option<Innovation> {
        self.last
    }
    /// Number of measurements the gate has rejected.
    pub fn n_gated(&self) -> usize {
        self.n_gated
    }
    /// Number of updates whose mean was projected onto a constraint.
    pub fn n_projected(&self) -> usize {
        self.n_projected
    }
    /// Number of measurement updates attempted (accepted or gated).
    pub fn n_updates(&self) -> usize {
        self.n_updates
    }
    /// Number of gated measurements used to re-acquire.
    pub fn n_reacquired(&self) -> usize {
        self.n_reacquired
    }
    /// Consecutive gated measurements before re-acquisition, if enabled.
    pub fn reacquire(&self) -> Option<usize> {
        self.reacquire
    }
    /// The consistency monitor's verdict on its window.
    pub fn consistency(&self) -> Consistency {
        self.monitor.verdict(self.ny, self.gate.map(|g| g.0))
    }
    /// The consistency monitor's window length.
    pub fn nis_window(&self) -> usize {
        self.monitor.window()
    }
}

/// `c += α A B` for small matrices given entry by entry (`A` is `rows(c) × inner`,
/// `B` is `inner × cols(c)`), column by column into the column-major buffer.
#[inline(always)]
fn add_product(
    c: &mut DMatrix<f64>,
    alpha: f64,
    inner: usize,
    a: impl Fn(usize, usize) -> f64,
    b: impl Fn(usize, usize) -> f64,
) {
    let (m, n) = c.shape();
    let cs = c.as_mut_slice();
    for j in 0..n {
        let col = &mut cs[j * m..(j + 1) * m];
        for k in 0..inner {
            let bkj = alpha * b(k, j);
            if bkj != 0.0 {
                for (i, cij) in col.iter_mut().enumerate() {
                    *cij += a(i, k) * bkj;
                }
            }
        }
    }
}

/// The covariance of the filter's parameter coordinates `η` of a prior
/// `(θ₀, P_θ)`: [`log_normal_prior`] for an elementwise chart, the delta method
/// `J⁻¹ P_θ J⁻ᵀ` (`J = dθ/dη` at `η₀`) for a model's own chart.
fn prior_eta<M: PhysicalParameters>(
    model: &M,
    theta0: &[f64],
    p_theta: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    if model.elementwise() {
        return log_normal_prior(model, theta0, p_theta);
    }
    let np = theta0.len();
    let mut eta = [0.0; MAXN];
    to_eta(model, theta0, &mut eta[..np]);
    let j = chart_jacobian(model, &eta[..np]);
    let ji = j.lu().try_inverse().ok_or_else(|| {
        FimError::numerical(
            "P_theta",
            "the parameter chart is singular at theta (a degenerate body)",
        )
    })?;
    let p = &ji * p_theta * ji.transpose();
    Ok((&p + p.transpose()) * 0.5)
}

/// The covariance of the filter's parameter coordinates `η` whose `θ` has
/// covariance `P_θ` about `θ₀`. Between two log parameters the log-normal
/// match about the median `θ₀`: `P_η,ij = log(1 + P_θ,ij / (θ₀,i θ₀,j))`;
/// between a log and a plain parameter the delta method `P_θ,ij / θ₀,i`;
/// between plain parameters `P_θ,ij`.
///
/// The delta method (`P_θ,ij / (θ₀,i θ₀,j)`) is the log-normal map's first-order
/// term and agrees for narrow priors, but it maps a wide one (σ = 30 kg about
/// 12 kg) to a log spread of 2.5, whose sigma points are bodies of 5 g and 33 t;
/// the log-normal map gives 1.4 and keeps the first predict well posed even for
/// σ = 1000 θ₀.
fn log_normal_prior<M: Model>(
    model: &M,
    theta0: &[f64],
    p_theta: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let np = theta0.len();
    let mut p_eta = DMatrix::zeros(np, np);
    for i in 0..np {
        for k in 0..np {
            let pik = p_theta[(i, k)];
            p_eta[(i, k)] = match (model.is_positive(i), model.is_positive(k)) {
                (true, true) => {
                    let c = pik / (theta0[i] * theta0[k]);
                    if c <= -1.0 {
                        return Err(FimError::value(
                            format!("P_theta0[{i}, {k}]"),
                            format!(
                                "a covariance above -theta0[{i}] * theta0[{k}] = {} \
                                 (a log-normal prior)",
                                -theta0[i] * theta0[k]
                            ),
                            pik,
                        ));
                    }
                    c.ln_1p()
                }
                (true, false) => pik / theta0[i],
                (false, true) => pik / theta0[k],
                (false, false) => pik,
            };
        }
    }
    if p_eta.clone().cholesky().is_none() {
        return Err(FimError::not_pd(
            "P_theta0 in log coordinates",
            "a wide prior with strong negative correlations, whose log-normal covariance \
             log(1 + P_ij / (theta_i theta_j)) is not positive definite",
        ));
    }
    Ok(p_eta)
}
