//! The complete state of a filter as bytes, so that a filter survives a process
//! restart (Python pickling) and continues bit for bit where it stopped.
//!
//! Everything but the model is stored: the mean and covariance in filter
//! coordinates with the Cholesky factor of the next predict, the noise
//! covariances, the sigma-point weights, the gate, the counters, the
//! consistency monitor, the change detector with its channels, the recorded
//! events and the replay log. The model is supplied on restore and must have
//! the dimensions and pose indices the state was taken with. The format is
//! postcard (serde), which keeps every `f64` exactly, NaN included; a version
//! number guards against restoring bytes written by an incompatible release.

use super::{ChangeEvent, Detector, Innovation, MerweWeights, Monitor, PhysicalParameters, Ukf};
use crate::error::{FimError, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Version of the snapshot layout; bumped whenever a field changes.
pub const SNAPSHOT_VERSION: u32 = 1;

/// Every field of [`Ukf`] except the model.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct State {
    version: u32,
    ny: usize,
    np: usize,
    n: usize,
    npose: usize,
    z: DVector<f64>,
    p: DMatrix<f64>,
    l: DMatrix<f64>,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    weights: MerweWeights,
    substeps: usize,
    gate: Option<(f64, f64)>,
    last: Option<Innovation>,
    n_gated: usize,
    n_projected: usize,
    n_updates: usize,
    n_reacquired: usize,
    run_gated: usize,
    reacquire: Option<usize>,
    monitor: Monitor,
    pose_idx: Vec<usize>,
    p_eta_reopen: DMatrix<f64>,
    detector: Option<Detector>,
    events: Vec<ChangeEvent>,
    history: Option<super::replay::StepLog>,
}

impl<M: PhysicalParameters> Ukf<M> {
    /// The filter's complete state (everything but the model) as bytes.
    pub fn snapshot(&self) -> Vec<u8> {
        let s = State {
            version: SNAPSHOT_VERSION,
            ny: self.ny,
            np: self.np,
            n: self.n,
            npose: self.npose,
            z: self.z.clone(),
            p: self.p.clone(),
            l: self.l.clone(),
            q: self.q.clone(),
            r: self.r.clone(),
            weights: self.weights,
            substeps: self.substeps,
            gate: self.gate,
            last: self.last,
            n_gated: self.n_gated,
            n_projected: self.n_projected,
            n_updates: self.n_updates,
            n_reacquired: self.n_reacquired,
            run_gated: self.run_gated,
            reacquire: self.reacquire,
            monitor: self.monitor.clone(),
            pose_idx: self.pose_idx.clone(),
            p_eta_reopen: self.p_eta_reopen.clone(),
            detector: self.detector.clone(),
            events: self.events.clone(),
            history: self.history.clone(),
        };
        // Serializing plain data into a Vec cannot fail.
        postcard::to_allocvec(&s).expect("a filter state serializes")
    }

    /// The filter of `model` in the state `bytes` (from [`Ukf::snapshot`]).
    ///
    /// Fails with a clear error, and builds nothing, if the bytes are not a
    /// snapshot of this version or were taken with a model of other dimensions.
    pub fn restore(model: M, bytes: &[u8]) -> Result<Self> {
        let s: State = postcard::from_bytes(bytes).map_err(|e| {
            FimError::value(
                "UKF state",
                format!("bytes of a fimrs UKF snapshot (version {SNAPSHOT_VERSION})"),
                format!("undecodable bytes ({e})"),
            )
        })?;
        if s.version != SNAPSHOT_VERSION {
            return Err(FimError::value(
                "UKF state version",
                SNAPSHOT_VERSION,
                s.version,
            ));
        }
        check_dims(&model, &s)?;
        Ok(Self {
            model,
            ny: s.ny,
            np: s.np,
            n: s.n,
            npose: s.npose,
            z: s.z,
            p: s.p,
            l: s.l,
            q: s.q,
            r: s.r,
            weights: s.weights,
            substeps: s.substeps,
            gate: s.gate,
            last: s.last,
            n_gated: s.n_gated,
            n_projected: s.n_projected,
            n_updates: s.n_updates,
            n_reacquired: s.n_reacquired,
            run_gated: s.run_gated,
            reacquire: s.reacquire,
            monitor: s.monitor,
            pose_idx: s.pose_idx,
            p_eta_reopen: s.p_eta_reopen,
            detector: s.detector,
            events: s.events,
            history: s.history,
        })
    }
}

/// The state's dimensions agree with the model's and with each other.
fn check_dims<M: PhysicalParameters>(model: &M, s: &State) -> Result<()> {
    let (ny, np) = (model.measured().len(), model.np());
    let dims = |ny: usize, np: usize| format!("ny = {ny}, ntheta = {np}");
    if s.ny != ny || s.np != np || s.n != ny + np {
        return Err(FimError::shape(
            "UKF state for this model",
            dims(ny, np),
            dims(s.ny, s.np),
        ));
    }
    let pose = model.pose_indices();
    if s.pose_idx != pose || s.npose != pose.len() {
        return Err(FimError::value(
            "UKF state pose indices",
            format!("{pose:?}"),
            format!("{:?}", s.pose_idx),
        ));
    }
    let n = s.n;
    let square = [
        ("z", s.z.len(), 1, n, 1),
        ("P", s.p.nrows(), s.p.ncols(), n, n),
        ("L", s.l.nrows(), s.l.ncols(), n, n),
        ("Q", s.q.nrows(), s.q.ncols(), n, n),
        ("R", s.r.nrows(), s.r.ncols(), ny, ny),
        (
            "P_eta",
            s.p_eta_reopen.nrows(),
            s.p_eta_reopen.ncols(),
            np,
            np,
        ),
    ];
    for (what, r, c, er, ec) in square {
        if (r, c) != (er, ec) {
            return Err(FimError::shape(
                format!("UKF state {what}"),
                format!("{er} x {ec}"),
                format!("{r} x {c}"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::RigidBody6;
    use crate::ukf::{DetectorOptions, UkfOptions};

    fn filter() -> Ukf<RigidBody6> {
        let opts = UkfOptions {
            detector: Some(DetectorOptions::default()),
            ..UkfOptions::default()
        };
        let mut p = vec![0.0; 16];
        for i in 0..4 {
            p[i * 5] = 1.0;
        }
        let mut r = vec![0.0; 36];
        for i in 0..6 {
            r[i * 7] = 1e-4;
        }
        let model = RigidBody6::default();
        Ukf::new(model, &[10.0, 5.0, 6.0, 7.0], &p, &r, &opts).unwrap()
    }

    /// A few predict/update steps, so that the monitor, the detector's
    /// channels and the replay log hold data.
    fn run(f: &mut Ukf<RigidBody6>, steps: usize, shift: f64) {
        let pose = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        for k in 0..steps {
            let u = [0.3, -0.2, 0.1, 0.01, 0.02, -0.01];
            f.predict(&u, 0.1, &pose).unwrap();
            let y: Vec<f64> = (0..6)
                .map(|i| 1e-3 * ((k + i) as f64).sin() + shift)
                .collect();
            f.update(&y).unwrap();
        }
    }

    #[test]
    fn round_trip_keeps_every_field() {
        let mut f = filter();
        run(&mut f, 7, 0.0);
        let mut g = Ukf::restore(RigidBody6::default(), &f.snapshot()).unwrap();
        assert_eq!(format!("{f:?}"), format!("{g:?}"));
        // and both continue identically
        run(&mut f, 5, 1e-3);
        run(&mut g, 5, 1e-3);
        assert_eq!(format!("{f:?}"), format!("{g:?}"));
    }

    #[test]
    fn garbage_and_wrong_model_are_errors() {
        let f = filter();
        assert!(Ukf::restore(RigidBody6::default(), &[1, 2, 3]).is_err());
        let bytes = f.snapshot();
        let planar = crate::model::Planar3;
        assert!(Ukf::restore(planar, &bytes).is_err());
    }
}
