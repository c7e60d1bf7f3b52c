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
mod physical;
mod sigma;

pub use chi2::{chi2_cdf, chi2_quantile};
pub use consistency::{binomial_tail, Consistency, Monitor, ALARM, DEFAULT_WINDOW};
pub use physical::{to_eta, to_theta, PhysicalParameters};
pub use sigma::{MerweWeights, DEFAULT_ALPHA, DEFAULT_BETA, DEFAULT_KAPPA};

use crate::error::{check_finite, check_len, check_psd, check_spd, FimError, Result};
use crate::integrate::{check_dt, rk4_interruptible};
use crate::interrupt::Poll;
use crate::model::{quaternion, Planar3, RigidBody6, MAXN, QUATERNION_TOLERANCE};
use nalgebra::{DMatrix, SMatrix, SVector};

/// The UKF of the 6DoF free flyer: `z = [v, ω, η]` (10), `y = [v, ω]` (6).
pub type RigidBody6Ukf = Ukf<RigidBody6, 10, 6>;
/// The UKF of the planar free flyer: `z = [vx, vy, ωz, η]` (5), `y` (3).
pub type Planar3Ukf = Ukf<Planar3, 5, 3>;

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

const MAX_SIGMA: usize = 2 * MAXN + 1;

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
        }
    }
}

/// Outcome of one measurement update.
#[derive(Clone, Copy, Debug, PartialEq)]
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

/// Unscented Kalman filter on `z = [v, η]` for model `M`, with `N = ny + nθ`
/// filter states and `NY` measured velocities (checked at compile time).
#[derive(Clone, Debug)]
pub struct Ukf<M: PhysicalParameters, const N: usize, const NY: usize> {
    model: M,
    z: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    /// Lower Cholesky factor of `p` (the sigma points of the next predict).
    l: SMatrix<f64, N, N>,
    /// Process noise of `[v, θ]` (physical coordinates).
    q: SMatrix<f64, N, N>,
    r: SMatrix<f64, NY, NY>,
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
    pose_idx: [usize; MAXN],
}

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

impl<M: PhysicalParameters, const N: usize, const NY: usize> Ukf<M, N, NY> {
    const NP: usize = N - NY;
    const NPOSE: usize = M::NX - NY;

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
        const {
            assert!(
                NY == M::MEASURED.len(),
                "NY must be the number of measured states"
            );
            assert!(N == NY + M::NP, "N must be ny + ntheta");
            assert!(N <= MAXN, "filter dimension exceeds MAXN");
        }
        let np = Self::NP;
        M::check_physical("theta0", theta0)?;
        let p_theta = check_spd("P_theta0", p_theta0, np)?;
        let r = check_spd("R", r, NY)?;
        let weights = MerweWeights::new(N, opts.alpha, opts.beta, opts.kappa)?;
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
        let v0 = match &opts.velocity0 {
            Some(v) => {
                check_len("velocity0", v, NY)?;
                check_finite("velocity0", v)?;
                v.clone()
            }
            None => vec![0.0; NY],
        };
        let p_v0 = match &opts.p_velocity0 {
            Some(p) => check_spd("P_velocity0", p, NY)?,
            None => r.clone(),
        };
        let q = match &opts.q {
            Some(q) => SMatrix::<f64, N, N>::from_iterator(check_psd("Q", q, N)?.iter().copied()),
            None => {
                let mut q = SMatrix::<f64, N, N>::zeros();
                for i in 0..NY {
                    for j in 0..NY {
                        q[(i, j)] = DEFAULT_Q_VELOCITY * r[(i, j)];
                    }
                }
                for i in 0..np {
                    q[(NY + i, NY + i)] = (DEFAULT_Q_THETA_RELATIVE * theta0[i]).powi(2);
                }
                q
            }
        };
        let gate = match opts.gate {
            Some(g) => {
                if !(g.is_finite() && g > 0.0 && g < 1.0) {
                    return Err(FimError::value(
                        "gate",
                        "a chi-square probability in (0, 1), e.g. 0.999, or None",
                        g,
                    ));
                }
                Some((g, chi2_quantile(g, NY)?))
            }
            None => None,
        };

        // Prior in filter coordinates: η₀ = log θ₀, P_η the log-normal match.
        let mut eta = [0.0; MAXN];
        to_eta(theta0, &mut eta[..np]);
        let p_eta = log_normal_prior(theta0, &p_theta)?;

        let mut z = SVector::<f64, N>::zeros();
        let mut p = SMatrix::<f64, N, N>::zeros();
        for i in 0..NY {
            z[i] = v0[i];
            for k in 0..NY {
                p[(i, k)] = p_v0[(i, k)];
            }
        }
        for i in 0..np {
            z[NY + i] = eta[i];
            for k in 0..np {
                p[(NY + i, NY + k)] = p_eta[(i, k)];
            }
        }
        let (z, p, l) = Self::finalize(z, p, "UKF prior")?;

        let mut pose_idx = [0; MAXN];
        for (k, i) in (0..M::NX).filter(|i| !M::MEASURED.contains(i)).enumerate() {
            pose_idx[k] = i;
        }
        Ok(Self {
            model,
            z,
            p,
            l,
            q,
            r: SMatrix::<f64, NY, NY>::from_iterator(r.iter().copied()),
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
        })
    }

    /// Symmetrize, check finiteness and factorize; the triple to commit.
    fn finalize(
        z: SVector<f64, N>,
        p: SMatrix<f64, N, N>,
        what: &str,
    ) -> Result<(SVector<f64, N>, SMatrix<f64, N, N>, SMatrix<f64, N, N>)> {
        if z.iter().chain(p.iter()).any(|a| !a.is_finite()) {
            return Err(FimError::numerical(
                what,
                "the mean or covariance is not finite (the dynamics overflowed?)",
            ));
        }
        let p = (p + p.transpose()) * 0.5;
        match p.cholesky() {
            Some(c) => Ok((z, p, c.unpack())),
            None => {
                let ev = DMatrix::from_iterator(N, N, p.iter().copied())
                    .symmetric_eigenvalues()
                    .min();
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
        check_len("pose", pose, Self::NPOSE)?;
        check_finite("pose", pose)?;
        let mut x = [0.0; MAXN];
        for (k, &i) in self.pose_idx[..Self::NPOSE].iter().enumerate() {
            x[i] = pose[k];
        }
        if let Some(iq) = M::QUATERNION {
            let n = quaternion::norm(&x[iq..iq + 4]);
            if (n - 1.0).abs() > QUATERNION_TOLERANCE {
                let kq = self.pose_idx[..Self::NPOSE]
                    .iter()
                    .position(|&i| i == iq)
                    .unwrap_or(iq);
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

    /// The process map of one sigma point: RK4 from `(pose, v)` with `θ = g(η)`.
    #[inline]
    fn process(
        &self,
        s: &SVector<f64, N>,
        x0: &[f64; MAXN],
        u: &[f64],
        dt: f64,
        poll: &mut Poll,
    ) -> Result<SVector<f64, N>> {
        let (nx, np) = (M::NX, Self::NP);
        let mut x = *x0;
        for (k, &i) in M::MEASURED.iter().enumerate() {
            x[i] = s[k];
        }
        let mut theta = [0.0; MAXN];
        to_theta(&s.as_slice()[NY..], &mut theta[..np]);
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
        let mut next = *s;
        for (k, &i) in M::MEASURED.iter().enumerate() {
            next[k] = out[i];
        }
        Ok(next)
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
        M::check_input("u", u)?;
        check_dt(dt, self.substeps)?;
        let x0 = self.pose_state(pose)?;
        let w = self.weights;
        let c = w.scale().sqrt();
        let mut chi = [SVector::<f64, N>::zeros(); MAX_SIGMA];
        chi[0] = self.process(&self.z, &x0, u, dt, poll)?;
        for j in 0..N {
            let d = self.l.column(j) * c;
            chi[1 + j] = self.process(&(self.z + d), &x0, u, dt, poll)?;
            chi[1 + N + j] = self.process(&(self.z - d), &x0, u, dt, poll)?;
        }
        // The unscented transform in its centred form (see `MerweWeights`): with
        // dᵢ = χᵢ − χ₀ and e = Wᵢ Σ dᵢ, mean = χ₀ + e and P = Wᵢ Σ dᵢdᵢᵀ + (β − α²) eeᵀ.
        let chi0 = chi[0];
        for s in &mut chi[1..2 * N + 1] {
            *s -= chi0;
        }
        let d = &chi[1..2 * N + 1];
        let mut e = SVector::<f64, N>::zeros();
        for di in d {
            e += di;
        }
        e *= w.wi;
        let t = self.to_physical();
        let mut p = self.q.component_div(&(t * t.transpose()));
        for di in d {
            p.ger(w.wi, di, di, 1.0);
        }
        p.ger(w.beta - w.alpha * w.alpha, &e, &e, 1.0);
        let (z, p, l) = Self::finalize(chi0 + e, p, "UKF predict")?;
        self.z = z;
        self.p = p;
        self.l = l;
        Ok(())
    }

    /// Measurement update with measured velocities `y` (in `M::MEASURED`
    /// order). Returns the innovation statistics; if the gate rejects `y` the
    /// state is unchanged and `accepted` is `false`.
    pub fn update(&mut self, y: &[f64]) -> Result<Innovation> {
        check_len("y", y, NY)?;
        check_finite("y", y)?;
        let nu = SVector::<f64, NY>::from_column_slice(y) - self.z.fixed_rows::<NY>(0);
        let chol = self.innovation_factor(&self.p)?;
        let nis = nu.dot(&chol.solve(&nu));
        let log_likelihood =
            -0.5 * (nis + NY as f64 * (2.0 * std::f64::consts::PI).ln() + chol.ln_determinant());
        let exceeded = self.gate.is_some_and(|(_, t)| nis > t);
        let reacquired = exceeded && self.reacquire.is_some_and(|r| self.run_gated + 1 >= r);
        let mut innovation = Innovation {
            nis,
            log_likelihood,
            accepted: !exceeded || reacquired,
            projected: false,
            reacquired,
        };
        if !innovation.accepted {
            self.n_gated += 1;
            self.run_gated += 1;
        } else {
            // Re-acquisition: scale the velocity rows and columns by √(NIS/ny).
            let (p, chol) = if reacquired {
                let mut d = SVector::<f64, N>::repeat(1.0);
                d.fixed_rows_mut::<NY>(0).fill((nis / NY as f64).sqrt());
                let p = self.p.component_mul(&(d * d.transpose()));
                let chol = self.innovation_factor(&p)?;
                (p, chol)
            } else {
                (self.p, chol)
            };
            let (z, p, l, projected) = self.corrected(&p, &chol, &nu)?;
            innovation.projected = projected;
            self.z = z;
            self.p = p;
            self.l = l;
            self.n_projected += projected as usize;
            self.n_reacquired += reacquired as usize;
            self.run_gated = 0;
        }
        self.n_updates += 1;
        self.monitor.record(nis, exceeded);
        self.last = Some(innovation);
        Ok(innovation)
    }

    /// Cholesky factor of the innovation covariance `S = P_vv + R` of `p`.
    fn innovation_factor(
        &self,
        p: &SMatrix<f64, N, N>,
    ) -> Result<nalgebra::Cholesky<f64, nalgebra::Const<NY>>> {
        let s = p.fixed_view::<NY, NY>(0, 0) + self.r;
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
        p: &SMatrix<f64, N, N>,
        chol: &nalgebra::Cholesky<f64, nalgebra::Const<NY>>,
        nu: &SVector<f64, NY>,
    ) -> Result<(
        SVector<f64, N>,
        SMatrix<f64, N, N>,
        SMatrix<f64, N, N>,
        bool,
    )> {
        let pxz: SMatrix<f64, N, NY> = p.fixed_columns::<NY>(0).into_owned();
        let k = chol.solve(&pxz.transpose()).transpose();
        let mut z = self.z + k * nu;
        let mut a = SMatrix::<f64, N, N>::identity();
        let mut a_v = a.fixed_columns_mut::<NY>(0);
        a_v -= k;
        let p = a * p * a.transpose() + k * self.r * k.transpose();
        self.check_parameter_step(&z)?;
        let projected = Self::project(&mut z, &p);
        let (z, p, l) = Self::finalize(z, p, "UKF update")?;
        Ok((z, p, l, projected))
    }

    /// Refuse an update that would change a parameter by more than
    /// [`MAX_PARAMETER_FACTOR`].
    fn check_parameter_step(&self, z: &SVector<f64, N>) -> Result<()> {
        let limit = MAX_PARAMETER_FACTOR.ln();
        for i in 0..Self::NP {
            let step = z[NY + i] - self.z[NY + i];
            if step.is_nan() || step.abs() > limit {
                return Err(FimError::numerical(
                    "UKF update",
                    format!(
                        "the measurement would change {} by a factor of {:.3e} in one update \
                         (an outlier far outside the noise model; enable the innovation gate); \
                         the filter state is unchanged",
                        M::PARAM_NAMES[i],
                        step.exp()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Project the parameter part of `z` onto a violated triangle inequality
    /// (see [`PhysicalParameters::project`]); `true` if it moved.
    fn project(z: &mut SVector<f64, N>, p: &SMatrix<f64, N, N>) -> bool {
        let np = Self::NP;
        let mut theta = [0.0; MAXN];
        to_theta(&z.as_slice()[NY..], &mut theta[..np]);
        let mut p_theta = [0.0; MAXN * MAXN];
        for i in 0..np {
            for k in 0..np {
                p_theta[i * np + k] = theta[i] * p[(NY + i, NY + k)] * theta[k];
            }
        }
        match M::project(&theta[..np], &p_theta[..np * np]) {
            Some(t) => {
                to_eta(&t[..np], &mut z.as_mut_slice()[NY..]);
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
        shape("U", u, M::NU)?;
        shape("poses", poses, Self::NPOSE)?;
        shape("Y", y, NY)?;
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
            x: Vec::with_capacity(steps * N),
            p: Vec::with_capacity(steps * N * N),
            nis: Vec::with_capacity(steps),
            log_likelihood: Vec::with_capacity(steps),
            accepted: Vec::with_capacity(steps),
        };
        let np = Self::NPOSE;
        let mut poll = Poll::new();
        for k in 0..steps {
            poll.tick()?;
            let dtk = if dt.len() == 1 { dt[0] } else { dt[k] };
            f.predict_polled(
                &u[k * M::NU..(k + 1) * M::NU],
                dtk,
                &poses[k * np..(k + 1) * np],
                &mut poll,
            )
            .map_err(|e| at_step(e, k))?;
            let inn = f
                .update(&y[k * NY..(k + 1) * NY])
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

    /// The diagonal of `T = ∂[v, θ]/∂[v, η] = diag(I, θ)` at the current mean.
    fn to_physical(&self) -> SVector<f64, N> {
        let mut d = SVector::<f64, N>::repeat(1.0);
        to_theta(&self.z.as_slice()[NY..], &mut d.as_mut_slice()[NY..]);
        d
    }

    /// Joint mean in physical coordinates, `[v, θ]` with `θ = g(η̂)`.
    pub fn x(&self) -> SVector<f64, N> {
        let mut x = self.z;
        to_theta(&self.z.as_slice()[NY..], &mut x.as_mut_slice()[NY..]);
        x
    }

    /// Joint covariance in physical coordinates: `T P Tᵀ` with `T = diag(I, θ)`
    /// (the delta method), except the parameter block, which is the log-normal
    /// covariance `θ_i θ_j (exp P_η,ij − 1)` (the inverse of the prior's map, so
    /// that a fresh filter reports exactly its prior; equal to the delta method
    /// to first order, and positive semi-definite).
    pub fn p(&self) -> SMatrix<f64, N, N> {
        let d = self.to_physical();
        let mut p = self.p.component_mul(&(d * d.transpose()));
        for i in NY..N {
            for k in NY..N {
                p[(i, k)] = d[i] * d[k] * self.p[(i, k)].exp_m1();
            }
        }
        p
    }

    /// Parameter estimate `θ̂ = g(η̂)` (always physical).
    pub fn theta(&self) -> Vec<f64> {
        self.x().as_slice()[NY..].to_vec()
    }

    /// Marginal parameter covariance `P_θ`, row-major `nθ × nθ`.
    pub fn p_theta(&self) -> Vec<f64> {
        let p = self.p();
        let np = Self::NP;
        (0..np * np)
            .map(|i| p[(NY + i / np, NY + i % np)])
            .collect()
    }

    /// Mean the filter propagates, `[v, η]`.
    pub fn filter_mean(&self) -> &SVector<f64, N> {
        &self.z
    }

    /// Covariance the filter propagates (of `[v, η]`).
    pub fn filter_cov(&self) -> &SMatrix<f64, N, N> {
        &self.p
    }

    /// Normalized estimation error squared of a true joint state `[v, θ]`
    /// (physical), computed in filter coordinates where the filter's Gaussian lives.
    pub fn nees(&self, x_true: &[f64]) -> Result<f64> {
        check_len("x_true", x_true, N)?;
        check_finite("x_true", x_true)?;
        M::check_physical("x_true parameters", &x_true[NY..])?;
        let mut z = SVector::<f64, N>::from_column_slice(x_true);
        to_eta(&x_true[NY..], &mut z.as_mut_slice()[NY..]);
        let e = z - self.z;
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
    /// Sigma-point weights.
    pub fn weights(&self) -> &MerweWeights {
        &self.weights
    }
    /// Process noise of `[v, θ]` (physical coordinates).
    pub fn q(&self) -> &SMatrix<f64, N, N> {
        &self.q
    }
    /// Measurement noise covariance.
    pub fn r(&self) -> &SMatrix<f64, NY, NY> {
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
    /// Number of updates whose mean was projected onto a triangle inequality.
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
        self.monitor.verdict(NY, self.gate.map(|g| g.0))
    }
    /// The consistency monitor's window length.
    pub fn nis_window(&self) -> usize {
        self.monitor.window()
    }
}

/// The covariance of `η = log θ` whose log-normal `θ` has covariance `P_θ`
/// about the median `θ₀`: `P_η,ij = log(1 + P_θ,ij / (θ₀,i θ₀,j))`.
///
/// The delta method (`P_θ,ij / (θ₀,i θ₀,j)`) is its first-order term and
/// agrees for narrow priors, but it maps a wide one (σ = 30 kg about 12 kg) to
/// a log spread of 2.5, whose sigma points are bodies of 5 g and 33 t; the
/// log-normal map gives 1.4 and keeps the first predict well posed even for
/// σ = 1000 θ₀.
fn log_normal_prior(theta0: &[f64], p_theta: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let np = theta0.len();
    let mut p_eta = DMatrix::zeros(np, np);
    for i in 0..np {
        for k in 0..np {
            let c = p_theta[(i, k)] / (theta0[i] * theta0[k]);
            if c <= -1.0 {
                return Err(FimError::value(
                    format!("P_theta0[{i}, {k}]"),
                    format!(
                        "a covariance above -theta0[{i}] * theta0[{k}] = {} (a log-normal prior)",
                        -theta0[i] * theta0[k]
                    ),
                    p_theta[(i, k)],
                ));
            }
            p_eta[(i, k)] = c.ln_1p();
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
