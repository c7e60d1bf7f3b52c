//! Python class `fimrs.ChangeDetector` and the change-related methods of `fimrs.UKF`.

use super::convert::{square, vector, IntoPyResult};
use super::ukf::{with_ukf, AnyUkf, PyUkf};
use crate::ukf::{
    ChangeEvent, DetectorOptions, DEFAULT_CHANNELS, DEFAULT_DETECTOR_WINDOW,
    DEFAULT_FALSE_ALARM_INTERVAL,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// Detection of an unannounced change of the parameters from the innovations.
///
/// Pass one to ``fimrs.UKF(..., detector=...)``. After every accepted
/// measurement the filter runs two tests on its innovation sequence:
///
/// * a generalized likelihood ratio (GLR) for a jump of the parameters at an
///   unknown time: the jump's signature on the innovations follows the
///   filter's own linearized dynamics and gain (read from its sigma points),
///   and ``channels`` onsets staggered over ``window`` measurements cover the
///   unknown time; the statistic is chi-square with ``ntheta`` degrees of
///   freedom when nothing changed;
/// * the sum of the last ``window`` normalized innovations squared against
///   chi-square with ``window * ny`` degrees of freedom: any inconsistency,
///   whatever its direction.
///
/// The GLR is the matched test: it uses the direction in which the
/// parameters can move the innovations, where a test on the NIS alone (a
/// CUSUM on it, say) sees only their size and needs far more measurements for
/// the same false-alarm rate. Each test runs at level
/// ``1 / (false_alarm_interval * (channels + 1))``, so by the union bound a
/// filter whose model is right raises at most one false alarm per
/// ``false_alarm_interval`` measurements on average.
///
/// On an alarm the filter adds its prior parameter covariance (or that of the
/// last ``reset_parameters``) back to the parameters' covariance, records the
/// event in ``UKF.events``, and the detector restarts and holds off for
/// ``holdoff`` measurements while the filter re-learns.
///
/// Parameters
/// ----------
/// false_alarm_interval : float, optional
///     Mean number of measurements between false alarms (default 36000: one
///     an hour at 10 Hz).
/// window : int, optional
///     Window of the NIS test and longest onset the GLR looks back (default 50).
/// channels : int, optional
///     Number of staggered GLR onsets within the window (default 10).
/// holdoff : int or None, optional
///     Measurements after an alarm or an announced change without alarms
///     (default ``window``).
///
/// References
/// ----------
/// A. S. Willsky, H. L. Jones, "A generalized likelihood ratio approach to the
/// detection and estimation of jumps in linear systems", IEEE Trans.
/// Automatic Control, 1976.
#[pyclass(
    name = "ChangeDetector",
    module = "fimrs._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyChangeDetector(pub DetectorOptions);

#[pymethods]
impl PyChangeDetector {
    #[new]
    #[pyo3(signature = (*, false_alarm_interval=DEFAULT_FALSE_ALARM_INTERVAL,
        window=DEFAULT_DETECTOR_WINDOW as i64, channels=DEFAULT_CHANNELS as i64, holdoff=None),
        text_signature = "(*, false_alarm_interval=36000.0, window=50, channels=10, holdoff=None)")]
    fn py_new(
        false_alarm_interval: f64,
        window: i64,
        channels: i64,
        holdoff: Option<i64>,
    ) -> PyResult<Self> {
        let count = |v: i64, what: &str| -> PyResult<usize> {
            usize::try_from(v).map_err(|_| {
                pyo3::exceptions::PyValueError::new_err(format!(
                    "{what}: expected a non-negative integer, got {v}"
                ))
            })
        };
        let opts = DetectorOptions {
            false_alarm_interval,
            window: count(window, "window")?,
            channels: count(channels, "channels")?,
            holdoff: holdoff.map(|h| count(h, "holdoff")).transpose()?,
        };
        // Validate now (dimensions do not matter for the checks).
        crate::ukf::Detector::new(&opts, 1, 1).py()?;
        Ok(Self(opts))
    }

    #[getter]
    fn false_alarm_interval(&self) -> f64 {
        self.0.false_alarm_interval
    }
    #[getter]
    fn window(&self) -> usize {
        self.0.window
    }
    #[getter]
    fn channels(&self) -> usize {
        self.0.channels
    }
    /// Measurements without alarms after an alarm or an announced change.
    #[getter]
    fn holdoff(&self) -> usize {
        self.0.holdoff.unwrap_or(self.0.window)
    }
    fn __repr__(&self) -> String {
        format!(
            "ChangeDetector(false_alarm_interval={}, window={}, channels={}, holdoff={})",
            self.0.false_alarm_interval,
            self.0.window,
            self.0.channels,
            self.holdoff()
        )
    }
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let py = slf.py();
        let kw = PyDict::new(py);
        let o = &slf.get().0;
        kw.set_item("false_alarm_interval", o.false_alarm_interval)?;
        kw.set_item("window", o.window)?;
        kw.set_item("channels", o.channels)?;
        kw.set_item("holdoff", o.holdoff)?;
        let ctor = py
            .import("functools")?
            .getattr("partial")?
            .call((slf.get_type(),), Some(&kw))?;
        pyo3::types::PyTuple::new(
            py,
            [ctor.into_any(), pyo3::types::PyTuple::empty(py).into_any()],
        )
    }
}

fn event_dict<'py>(py: Python<'py>, e: &ChangeEvent) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("update", e.update)?;
    d.set_item("test", e.test.name())?;
    d.set_item("statistic", e.statistic)?;
    d.set_item("threshold", e.threshold)?;
    d.set_item("onset", e.onset)?;
    d.set_item("jump", e.jump.clone())?;
    Ok(d)
}

#[pymethods]
impl PyUkf {
    /// An announced change of the parameters (a grasp, a tool change).
    ///
    /// The parameter estimate becomes ``theta`` (kept when None) with
    /// covariance ``P_theta``, uncorrelated with the velocities, whose
    /// estimate is kept. A change detector restarts, and ``P_theta`` is the
    /// covariance it re-opens with from then on.
    ///
    /// Parameters
    /// ----------
    /// theta : array_like, shape (ntheta,), optional
    ///     New estimate (physical), or None to keep the current one.
    /// P_theta : array_like, shape (ntheta, ntheta)
    ///     Its covariance (symmetric positive definite), mapped to the filter's
    ///     coordinates as the prior is.
    ///
    /// Raises
    /// ------
    /// FimrsError
    ///     A wrong shape, a non-physical ``theta``, a covariance that is not
    ///     positive definite; the filter is then unchanged.
    #[pyo3(signature = (theta=None, *, P_theta))]
    #[allow(non_snake_case)]
    fn reset_parameters(
        &mut self,
        theta: Option<&Bound<'_, PyAny>>,
        P_theta: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let np = self.dims().3;
        let theta = theta.map(|t| vector(t, "theta", np)).transpose()?;
        let p = square(P_theta, "P_theta", np)?;
        with_ukf!(&mut self.inner, |f| f
            .reset_parameters(theta.as_deref(), &p))
        .py()
    }

    /// An announced change of unknown size: the parameters' standard
    /// deviations (in the filter's coordinates) grow by ``sqrt(factor)``,
    /// their correlations kept. A change detector restarts.
    ///
    /// Parameters
    /// ----------
    /// factor : float
    ///     Covariance factor, finite and at least 1.
    #[pyo3(text_signature = "($self, factor)")]
    fn inflate_parameters(&mut self, factor: f64) -> PyResult<()> {
        with_ukf!(&mut self.inner, |f| f.inflate_parameters(factor)).py()
    }

    /// The changes the detector found, in order: dicts with ``update`` (index
    /// of the measurement update, counting gated ones), ``test`` (``"glr"`` or
    /// ``"nis"``), ``statistic``, ``threshold``, ``onset`` (measurements since
    /// the onset the alarm points at) and ``jump`` (the GLR's estimate of the
    /// jump in the filter's parameter coordinates, log for positive
    /// parameters; empty for the NIS test). Empty without a detector.
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let events: Vec<ChangeEvent> = with_ukf!(&self.inner, |f| f.events().to_vec());
        let list = PyList::empty(py);
        for e in &events {
            list.append(event_dict(py, e)?)?;
        }
        Ok(list)
    }

    /// The change detector's settings, or None.
    #[getter]
    fn detector(&self) -> Option<PyChangeDetector> {
        with_ukf!(&self.inner, |f| f
            .detector()
            .map(|d| PyChangeDetector(d.options().clone())))
    }

    /// The detector's statistics after the last accepted measurement, or None
    /// without a detector: ``glr`` (largest GLR statistic) and
    /// ``glr_threshold``, ``nis_sum`` (NaN until the window is full) and
    /// ``nis_threshold``, ``holdoff`` (measurements until it is armed again).
    #[getter]
    fn detector_state<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let state = with_ukf!(&self.inner, |f| f.detector().map(|d| d.state()));
        let Some(s) = state else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("glr", s.glr)?;
        d.set_item("glr_threshold", s.glr_threshold)?;
        d.set_item("nis_sum", s.nis_sum)?;
        d.set_item("nis_threshold", s.nis_threshold)?;
        d.set_item("holdoff", s.holdoff)?;
        Ok(Some(d))
    }
}
