//! A windowed consistency monitor of the innovations.
//!
//! A filter whose noise model is right sees normalized innovations squared
//! (NIS) distributed as `χ²(ny)` and a gate that rejects a fraction `1 − g` of
//! the measurements. A wrong `R`, a wrong model or a changed parameter shows
//! as a NIS mean away from `ny` or as far more rejections than `1 − g`. Over
//! the last `W` measurements the monitor keeps:
//!
//! * the NIS of the measurements that passed the gate: their sum is `χ²(m ny)`
//!   for a consistent filter (`m` of them; the gate truncates the far tail,
//!   which moves the mean by less than 0.1 % at the default gate), tested
//!   two-sided;
//! * the number `k` that exceeded the gate, against `Binomial(W, 1 − g)`
//!   (one-sided: too many).
//!
//! The window is "inconsistent" when either p-value is below [`ALARM`]. The
//! statistic is for monitoring and reporting; it does not change the filter.

use super::chi2::{chi2_cdf, ln_gamma};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// p-value below which the window is reported inconsistent.
pub const ALARM: f64 = 1e-3;
/// Default window length (measurements).
pub const DEFAULT_WINDOW: usize = 100;

/// One measurement as the monitor remembers it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Entry {
    nis: f64,
    exceeded: bool,
}

/// The last `window` innovations of a filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Monitor {
    window: usize,
    entries: VecDeque<Entry>,
}

/// The monitor's verdict on its window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Consistency {
    /// Measurements in the window (at most the window length).
    pub count: usize,
    /// Mean NIS of the measurements in the window that passed the gate (NaN if none).
    pub nis_mean: f64,
    /// Two-sided p-value of their NIS sum against `χ²(m ny)` (NaN if none).
    pub nis_p_value: f64,
    /// Fraction of the window that exceeded the gate.
    pub gated_fraction: f64,
    /// One-sided p-value of that count against `Binomial(count, 1 − gate)`.
    pub gated_p_value: f64,
    /// Both p-values at or above [`ALARM`] (true for an empty window).
    pub consistent: bool,
}

impl Monitor {
    pub fn new(window: usize) -> Self {
        Self {
            window,
            entries: VecDeque::with_capacity(window),
        }
    }

    pub fn window(&self) -> usize {
        self.window
    }

    /// Record one measurement: its NIS and whether it exceeded the gate.
    pub fn record(&mut self, nis: f64, exceeded: bool) {
        if self.entries.len() == self.window {
            self.entries.pop_front();
        }
        self.entries.push_back(Entry { nis, exceeded });
    }

    /// The verdict for a filter with `ny` measured channels and gate
    /// probability `gate` (`None`: no gate, nothing can exceed it).
    pub fn verdict(&self, ny: usize, gate: Option<f64>) -> Consistency {
        let count = self.entries.len();
        let passed: Vec<f64> = self
            .entries
            .iter()
            .filter(|e| !e.exceeded)
            .map(|e| e.nis)
            .collect();
        let k = count - passed.len();
        let (nis_mean, nis_p_value) = if passed.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            let sum: f64 = passed.iter().sum();
            let cdf = chi2_cdf(sum, passed.len() * ny);
            (
                sum / passed.len() as f64,
                (2.0 * cdf.min(1.0 - cdf)).min(1.0),
            )
        };
        let gated_p_value = binomial_tail(k, count, gate.map_or(0.0, |g| 1.0 - g));
        let low = |p: f64| p < ALARM;
        Consistency {
            count,
            nis_mean,
            nis_p_value,
            gated_fraction: if count == 0 {
                0.0
            } else {
                k as f64 / count as f64
            },
            gated_p_value,
            consistent: !(low(nis_p_value)
                || low(gated_p_value)
                || (count > 0 && passed.is_empty())),
        }
    }
}

/// `P(X ≥ k)` for `X ~ Binomial(n, p)`.
pub fn binomial_tail(k: usize, n: usize, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    let ln_choose = |j: usize| {
        ln_gamma(n as f64 + 1.0) - ln_gamma(j as f64 + 1.0) - ln_gamma((n - j) as f64 + 1.0)
    };
    let term =
        |j: usize| (ln_choose(j) + j as f64 * p.ln() + (n - j) as f64 * (1.0 - p).ln()).exp();
    let tail: f64 = (k..=n).map(term).sum();
    tail.min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binomial_tail_matches_closed_forms() {
        // P(X >= 1) = 1 - (1-p)^n ≈ 0.01, to 1e-10 relative: the tail is a sum of
        // exp(ln Γ ...) terms, whose rounding differs between debug and release builds (a
        // p-value for a test at 1e-3 needs far less)
        let (n, p) = (100, 1e-4);
        let want = 1.0 - (1.0f64 - p).powi(100);
        assert!((binomial_tail(1, n, p) - want).abs() < 1e-10 * want);
        // P(X >= n) = p^n
        assert!((binomial_tail(3, 3, 0.5) - 0.125).abs() < 1e-12);
        assert!((binomial_tail(2, 3, 0.5) - 0.5).abs() < 1e-12);
        assert_eq!(binomial_tail(0, 10, 0.3), 1.0);
    }

    #[test]
    fn a_consistent_window_passes_and_a_scaled_one_fails() {
        let mut m = Monitor::new(50);
        // NIS exactly at its mean: consistent
        for _ in 0..50 {
            m.record(6.0, false);
        }
        let v = m.verdict(6, Some(0.9999));
        assert!(v.consistent && (v.nis_mean - 6.0).abs() < 1e-12, "{v:?}");
        // noise 5x the model's: NIS mean 25 ny
        for _ in 0..50 {
            m.record(150.0, false);
        }
        assert!(!m.verdict(6, Some(0.9999)).consistent);
        // most measurements gated
        let mut g = Monitor::new(50);
        for i in 0..50 {
            g.record(if i % 3 == 0 { 5.0 } else { 100.0 }, i % 3 != 0);
        }
        let v = g.verdict(6, Some(0.9999));
        assert!(
            !v.consistent && v.gated_fraction > 0.6 && v.gated_p_value < 1e-20,
            "{v:?}"
        );
    }
}
