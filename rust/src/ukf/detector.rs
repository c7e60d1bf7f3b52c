//! Detection of a change in the parameters from the filter's innovations.
//!
//! A filter whose model is right sees innovations `ν_k` that are white with
//! covariance `S_k`. A jump `Δη` of the parameters at an unknown time `k₀`
//! (a grasped payload, a lost part) adds to every later innovation a bias
//! `Γ_k Δη`, whose *signature* `Γ_k` follows from the filter's own linearized
//! dynamics (Willsky and Jones, *A generalized likelihood ratio approach to the
//! detection and estimation of jumps in linear systems*, IEEE TAC 1976): with
//! `e = [e_v; e_η]` the error a unit jump leaves in the filter's `[v, η]`,
//!
//! ```text
//! e⁻_k = J_k e_{k−1}      (J = ∂(process)/∂[v, η], e_{k₀−1} = [0; I])
//! Γ_k  = H e⁻_k           (the velocity rows)
//! e_k  = e⁻_k − K_k Γ_k   (the filter's own correction, which absorbs part of the jump)
//! ```
//!
//! Given the onset `k₀`, the generalized likelihood ratio of "a jump `Δη`" against
//! "none" is maximized by `Δη̂ = C⁻¹ d` with `d = Σ Γᵀ S⁻¹ ν`, `C = Σ Γᵀ S⁻¹ Γ`, and
//! `2 log LR = dᵀ C⁻¹ d`, which is `χ²(nθ)` under no change (at most `χ²` of the
//! rank of `C` when a parameter is not excited; the `χ²(nθ)` threshold is then
//! conservative). A bank of channels started at staggered onsets covers the
//! unknown `k₀`. `J_k` is the filter's statistical linearization of the
//! process, read from its sigma points (`J L = D` with `D` the central
//! differences of the propagated points); `K_k` is the filter's gain.
//!
//! Alongside, the sum of the last `W` normalized innovations squared is
//! `χ²(W ny)` under no change: a test against any inconsistency, whatever its
//! direction (an unmodelled disturbance, a wrong noise level), that needs no
//! signature. A measurement the gate rejects enters it capped at the gate's
//! threshold (capping only lowers the sum, so the false-alarm bound stands): a
//! lone outlier barely moves it, a run of rejections after a large change
//! raises it within a few measurements.
//!
//! Why a GLR and not a CUSUM on the NIS: the NIS discards the direction of the
//! bias. A jump that biases one channel by `b σ` per measurement raises the NIS
//! by `b²` in `ny` channels of noise, and a CUSUM on it needs of the order of
//! `ln(ARL₀) · 2 ny / b⁴` measurements; the GLR, matched to the direction the
//! parameters can move the innovations, needs of the order of
//! `χ²_nθ(1 − 1/ARL₀) / b²`.
//!
//! **False-alarm rate.** At each accepted measurement the detector runs
//! `channels + 1` tests, each at level `1 / (ARL₀ (channels + 1))`; by the union
//! bound the probability of an alarm per measurement under no change is at most
//! `1 / ARL₀`, i.e. at most one false alarm per `ARL₀` measurements on average
//! (fewer in practice: overlapping windows are correlated, and the filter's
//! process noise makes `S` conservative).
//!
//! On an alarm the filter re-opens its parameter covariance (adds its prior
//! covariance back, see [`super::Ukf`]), records the event, and the detector
//! restarts and holds off for a while so that the filter's own re-learning
//! transient is not taken for a second change.

use super::chi2::chi2_quantile;
use crate::error::{FimError, Result};
use nalgebra::{DMatrix, DVector, Dyn};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Default mean number of measurements between false alarms (one hour at 10 Hz).
pub const DEFAULT_FALSE_ALARM_INTERVAL: f64 = 36_000.0;
/// Default window length (measurements) of the NIS test and of each GLR channel.
pub const DEFAULT_DETECTOR_WINDOW: usize = 50;
/// Default number of GLR channels (staggered onsets within the window).
pub const DEFAULT_CHANNELS: usize = 10;

/// Settings of the change detector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorOptions {
    /// Mean number of measurements between false alarms, `ARL₀` (> 1).
    pub false_alarm_interval: f64,
    /// Window length `W` (measurements, ≥ 2).
    pub window: usize,
    /// Number of GLR channels (≥ 1, ≤ `window`).
    pub channels: usize,
    /// Measurements after an alarm (or a parameter reset) during which no
    /// alarm is raised (default `window`).
    pub holdoff: Option<usize>,
}

impl Default for DetectorOptions {
    fn default() -> Self {
        Self {
            false_alarm_interval: DEFAULT_FALSE_ALARM_INTERVAL,
            window: DEFAULT_DETECTOR_WINDOW,
            channels: DEFAULT_CHANNELS,
            holdoff: None,
        }
    }
}

/// Which test raised an alarm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Test {
    /// The GLR for a parameter jump.
    Glr,
    /// The windowed NIS chi-square test.
    Nis,
}

impl Test {
    pub fn name(self) -> &'static str {
        match self {
            Test::Glr => "glr",
            Test::Nis => "nis",
        }
    }
}

/// A detected change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChangeEvent {
    /// Index of the measurement update that raised it (0-based count of updates).
    pub update: usize,
    pub test: Test,
    pub statistic: f64,
    pub threshold: f64,
    /// Measurements back to the estimated onset: the alarming GLR channel's
    /// start plus the channels' stagger, the run of rejected measurements that
    /// raised the NIS test, or the NIS window.
    pub onset: usize,
    /// Estimated jump of the filter's parameter coordinates `Δη̂` (GLR only; empty otherwise).
    pub jump: Vec<f64>,
}

/// The detector's statistics after the last accepted measurement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectorState {
    /// Largest GLR statistic over the channels.
    pub glr: f64,
    pub glr_threshold: f64,
    /// Sum of the NIS in the window and its threshold (NaN until the window is full).
    pub nis_sum: f64,
    pub nis_threshold: f64,
    /// Measurements until alarms are raised again (0: armed).
    pub holdoff: usize,
}

/// One GLR channel: the signature of a unit jump since its onset and the sums.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Channel {
    age: usize,
    /// `e` of a unit jump (n × nθ).
    e: DMatrix<f64>,
    d: DVector<f64>,
    c: DMatrix<f64>,
}

impl Channel {
    fn new(n: usize, np: usize, age: usize) -> Self {
        let mut e = DMatrix::zeros(n, np);
        e.view_mut((n - np, 0), (np, np)).fill_with_identity();
        Self {
            age,
            e,
            d: DVector::zeros(np),
            c: DMatrix::zeros(np, np),
        }
    }

    fn restart(&mut self) {
        let (n, np) = self.e.shape();
        *self = Self::new(n, np, 0);
    }

    /// `2 log LR = dᵀ C⁻¹ d` and `Δη̂ = C⁻¹ d` (C regularized relative to its diagonal).
    fn statistic(&self) -> (f64, DVector<f64>) {
        let np = self.d.len();
        let scale = DVector::from_fn(np, |i, _| {
            let c = self.c[(i, i)];
            if c > 0.0 {
                c.sqrt().recip()
            } else {
                0.0
            }
        });
        let mut c = self.c.component_mul(&(&scale * scale.transpose()));
        for i in 0..np {
            c[(i, i)] += 1e-9 + if scale[i] == 0.0 { 1.0 } else { 0.0 };
        }
        let d = self.d.component_mul(&scale);
        match c.cholesky() {
            Some(ch) => {
                let x = ch.solve(&d);
                (d.dot(&x), x.component_mul(&scale))
            }
            None => (0.0, DVector::zeros(np)),
        }
    }
}

/// The bank of GLR channels and the NIS window of one filter.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Detector {
    opts: DetectorOptions,
    ny: usize,
    channels: Vec<Channel>,
    nis: VecDeque<f64>,
    glr_threshold: f64,
    nis_threshold: f64,
    holdoff: usize,
    state: DetectorState,
}

impl Detector {
    /// A detector for a filter of `n = ny + nθ` states with `ny` measured.
    pub fn new(opts: &DetectorOptions, ny: usize, np: usize) -> Result<Self> {
        check_options(opts)?;
        let n = ny + np;
        let level = 1.0 / (opts.false_alarm_interval * (opts.channels + 1) as f64);
        let glr_threshold = chi2_quantile(1.0 - level, np)?;
        let nis_threshold = chi2_quantile(1.0 - level, opts.window * ny)?;
        let stagger = opts.window / opts.channels;
        let channels = (0..opts.channels)
            .map(|i| Channel::new(n, np, opts.window - 1 - i * stagger))
            .collect();
        let holdoff = holdoff_of(opts);
        Ok(Self {
            opts: opts.clone(),
            ny,
            channels,
            nis: VecDeque::with_capacity(opts.window),
            glr_threshold,
            nis_threshold,
            holdoff,
            state: DetectorState {
                glr: 0.0,
                glr_threshold,
                nis_sum: f64::NAN,
                nis_threshold,
                holdoff,
            },
        })
    }

    pub fn options(&self) -> &DetectorOptions {
        &self.opts
    }

    pub fn state(&self) -> DetectorState {
        self.state
    }

    /// Propagate every channel's signature through the velocity rows `jv`
    /// (ny × n) of the filter's process Jacobian: `e_v ← J_v e` (the parameter
    /// rows of the Jacobian are the identity).
    pub fn predict(&mut self, jv: &DMatrix<f64>) {
        let ny = self.ny;
        for ch in &mut self.channels {
            let ev = jv * &ch.e;
            ch.e.rows_mut(0, ny).copy_from(&ev);
        }
    }

    /// Account for one accepted measurement: innovation `nu`, the factor of its
    /// covariance `chol`, the gain `kt = Kᵀ` (ny × n). Returns an alarm, if any.
    pub fn update(
        &mut self,
        update: usize,
        nu: &DVector<f64>,
        nis: f64,
        chol: &nalgebra::Cholesky<f64, Dyn>,
        kt: &DMatrix<f64>,
    ) -> Option<ChangeEvent> {
        let ny = self.ny;
        let s_inv_nu = chol.solve(nu);
        let mut best = (0.0, 0, DVector::zeros(0));
        for ch in &mut self.channels {
            let gamma = ch.e.rows(0, ny).into_owned();
            let w = chol.solve(&gamma);
            ch.d += gamma.tr_mul(&s_inv_nu);
            ch.c += gamma.tr_mul(&w);
            ch.e -= kt.tr_mul(&gamma);
            ch.age += 1;
            let (stat, jump) = ch.statistic();
            if stat > best.0 {
                best = (stat, ch.age, jump);
            }
        }
        for ch in &mut self.channels {
            if ch.age >= self.opts.window {
                ch.restart();
            }
        }
        self.push_nis(nis);
        let nis_sum = self.nis_sum();
        self.holdoff = self.holdoff.saturating_sub(1);
        self.state = DetectorState {
            glr: best.0,
            glr_threshold: self.glr_threshold,
            nis_sum,
            nis_threshold: self.nis_threshold,
            holdoff: self.holdoff,
        };
        if self.holdoff > 0 {
            return None;
        }
        let stagger = self.opts.window / self.opts.channels;
        let event = if best.0 > self.glr_threshold {
            Some(ChangeEvent {
                update,
                test: Test::Glr,
                statistic: best.0,
                threshold: self.glr_threshold,
                // The jump came at most a stagger before the channel's start.
                onset: best.1 + stagger,
                jump: best.2.as_slice().to_vec(),
            })
        } else if nis_sum > self.nis_threshold {
            Some(ChangeEvent {
                update,
                test: Test::Nis,
                statistic: nis_sum,
                threshold: self.nis_threshold,
                // The GLR channel that fits best dates the change better than the window.
                onset: (best.1 + stagger).min(self.opts.window),
                jump: Vec::new(),
            })
        } else {
            None
        };
        if event.is_some() {
            self.restart();
        }
        event
    }

    /// Account for a measurement the filter's gate rejected: it enters the NIS
    /// window capped at the gate's threshold `cap` (so a lone gross outlier
    /// adds no more than a borderline measurement, while a run of rejections,
    /// the mark of a prediction gone wrong, soon raises the NIS test). The GLR
    /// channels skip it, as the filter does. Returns an alarm, if any.
    pub fn gated(&mut self, update: usize, nis: f64, cap: f64) -> Option<ChangeEvent> {
        self.push_nis(nis.min(cap));
        let nis_sum = self.nis_sum();
        self.holdoff = self.holdoff.saturating_sub(1);
        self.state.nis_sum = nis_sum;
        self.state.holdoff = self.holdoff;
        // NaN (window not yet full) is no alarm.
        let exceeded = nis_sum > self.nis_threshold;
        if self.holdoff > 0 || !exceeded {
            return None;
        }
        self.restart();
        Some(ChangeEvent {
            update,
            test: Test::Nis,
            statistic: nis_sum,
            threshold: self.nis_threshold,
            onset: self.opts.window,
            jump: Vec::new(),
        })
    }

    fn push_nis(&mut self, nis: f64) {
        if self.nis.len() == self.opts.window {
            self.nis.pop_front();
        }
        self.nis.push_back(nis);
    }

    /// Sum of the NIS window, NaN until it is full.
    fn nis_sum(&self) -> f64 {
        if self.nis.len() == self.opts.window {
            self.nis.iter().sum()
        } else {
            f64::NAN
        }
    }

    /// Forget everything (after an alarm or a parameter reset) and hold off.
    pub fn restart(&mut self) {
        let stagger = self.opts.window / self.opts.channels;
        for (i, ch) in self.channels.iter_mut().enumerate() {
            ch.restart();
            ch.age = self.opts.window.saturating_sub(1 + i * stagger);
        }
        self.nis.clear();
        self.holdoff = holdoff_of(&self.opts);
        self.state.holdoff = self.holdoff;
    }
}

fn holdoff_of(opts: &DetectorOptions) -> usize {
    opts.holdoff.unwrap_or(opts.window)
}

fn check_options(opts: &DetectorOptions) -> Result<()> {
    let arl = opts.false_alarm_interval;
    if !(arl.is_finite() && arl > 1.0) {
        return Err(FimError::value(
            "false_alarm_interval",
            "a finite number of measurements above 1",
            arl,
        ));
    }
    if opts.window < 2 {
        return Err(FimError::value(
            "window",
            "at least 2 measurements",
            opts.window,
        ));
    }
    if opts.channels == 0 || opts.channels > opts.window {
        return Err(FimError::value(
            "channels",
            format!("between 1 and the window ({})", opts.window),
            opts.channels,
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_checked() {
        let bad = |o: DetectorOptions| Detector::new(&o, 3, 2).is_err();
        let d = DetectorOptions::default();
        assert!(bad(DetectorOptions {
            false_alarm_interval: 0.5,
            ..d.clone()
        }));
        assert!(bad(DetectorOptions {
            window: 1,
            ..d.clone()
        }));
        assert!(bad(DetectorOptions {
            channels: 0,
            ..d.clone()
        }));
        assert!(bad(DetectorOptions {
            channels: 51,
            ..d.clone()
        }));
        assert!(!bad(d));
    }

    #[test]
    fn a_channel_estimates_a_jump_it_is_matched_to() {
        // ν = Γ Δη exactly, Γ = [1, 0; 0, 2; 1, 1], S = I, no correction:
        // Δη̂ = Δη and the statistic grows linearly with the count.
        let (ny, np) = (3, 2);
        let opts = DetectorOptions {
            window: 20,
            channels: 1,
            holdoff: Some(1000),
            ..Default::default()
        };
        let mut det = Detector::new(&opts, ny, np).unwrap();
        det.restart();
        det.channels[0].age = 0;
        let mut j = DMatrix::zeros(ny, ny + np);
        j[(0, 3)] = 1.0;
        j[(1, 4)] = 2.0;
        j[(2, 3)] = 1.0;
        j[(2, 4)] = 1.0;
        let s = DMatrix::<f64>::identity(ny, ny).cholesky().unwrap();
        let kt = DMatrix::zeros(ny, ny + np);
        let jump = [0.3, -0.2];
        for k in 0..5 {
            det.predict(&j);
            let nu = DVector::from_vec(vec![0.3, -0.4, 0.1]);
            det.update(k, &nu, nu.norm_squared(), &s, &kt);
            let (stat, est) = det.channels[0].statistic();
            assert!((est[0] - jump[0]).abs() < 1e-6 && (est[1] - jump[1]).abs() < 1e-6);
            assert!((stat - (k + 1) as f64 * nu.norm_squared()).abs() < 1e-6 * stat);
        }
    }
}
