//! The filter's response to a detected change: re-open at the estimated onset
//! and re-filter the measurements since.
//!
//! Between a parameter jump and its detection the filter has seen the most
//! informative measurements of the new body (the innovations that revealed it)
//! with a covariance that trusted the old one: it rejected some at its gate and
//! bent others into its velocity estimate. Re-opening the covariance only at
//! the alarm throws those measurements away. The filter therefore keeps the
//! last steps (its state before each predict, the predict's arguments and the
//! measurement), and on an alarm it goes back to the state before the onset the
//! detector points at, re-opens the parameter covariance there, and runs the
//! stored steps again. The replay costs at most the detector's window of
//! predict + update pairs, once per alarm.

use super::{ChangeEvent, PhysicalParameters, Ukf};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// One stored step: the filter before its predict, the predict's arguments and
/// the measurement that followed (`None` until it arrives, or if it never did).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct Step {
    z: DVector<f64>,
    p: DMatrix<f64>,
    l: DMatrix<f64>,
    u: Vec<f64>,
    dt: f64,
    pose: Vec<f64>,
    y: Option<Vec<f64>>,
    /// The measurement's own noise covariance (`None`: the filter's `R`).
    r: Option<DMatrix<f64>>,
}

/// The last steps of a filter with a change detector.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(super) struct StepLog {
    steps: VecDeque<Step>,
    capacity: usize,
    /// Re-filtering in progress: record nothing.
    replaying: bool,
}

impl StepLog {
    pub(super) fn new(capacity: usize) -> Self {
        Self {
            steps: VecDeque::with_capacity(capacity + 1),
            capacity,
            replaying: false,
        }
    }
}

impl<M: PhysicalParameters> Ukf<M> {
    /// Store the filter before a predict with its arguments (detector only).
    pub(super) fn record_predict(&mut self, u: &[f64], dt: f64, pose: &[f64]) {
        let Some(h) = self.history.as_mut() else {
            return;
        };
        if h.replaying {
            return;
        }
        if h.steps.len() == h.capacity {
            h.steps.pop_front();
        }
        h.steps.push_back(Step {
            z: self.z.clone(),
            p: self.p.clone(),
            l: self.l.clone(),
            u: u.to_vec(),
            dt,
            pose: pose.to_vec(),
            y: None,
            r: None,
        });
    }

    /// Store the measurement of the newest step.
    pub(super) fn record_measurement(&mut self, y: &[f64], r: Option<&DMatrix<f64>>) {
        if let Some(step) = self
            .history
            .as_mut()
            .filter(|h| !h.replaying)
            .and_then(|h| h.steps.back_mut())
        {
            step.y = Some(y.to_vec());
            step.r = r.cloned();
        }
    }

    /// Respond to a detected change: go back `onset` steps (as far as the
    /// history reaches), re-open the parameter covariance there and re-filter
    /// the stored steps; the event is recorded. If re-filtering fails, the
    /// covariance is re-opened where the filter stands.
    pub(super) fn respond(&mut self, event: ChangeEvent) {
        let onset = event.onset;
        self.events.push(event);
        let steps: Vec<Step> = match self.history.as_mut() {
            Some(h) if !h.steps.is_empty() => {
                let start = h.steps.len().saturating_sub(onset.max(1));
                h.steps.drain(..).skip(start).collect()
            }
            _ => Vec::new(),
        };
        let Some(first) = steps.first() else {
            return self.reopen();
        };
        let saved = (self.z.clone(), self.p.clone(), self.l.clone());
        let counters = self.counters();
        let detector = self.detector.take();
        (self.z, self.p, self.l) = (first.z.clone(), first.p.clone(), first.l.clone());
        self.restart_parameters();
        if let Some(h) = self.history.as_mut() {
            h.replaying = true;
        }
        let ok = steps.iter().all(|s| {
            self.predict(&s.u, s.dt, &s.pose).is_ok()
                && s.y
                    .as_ref()
                    .is_none_or(|y| self.update_with(y, s.r.clone()).is_ok())
        });
        if let Some(h) = self.history.as_mut() {
            h.replaying = false;
        }
        self.detector = detector;
        self.set_counters(counters);
        if !ok {
            (self.z, self.p, self.l) = saved;
            self.reopen();
        }
    }
}
