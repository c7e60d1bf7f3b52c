//! A model whose dynamics are a [`Tape`]: a user's casadi expression, run by the
//! same kernels as the built-in models.
//!
//! The dimensions and the description are run-time values, checked once at
//! construction. The states `f` does not depend on are found from the tape
//! (they are the cyclic states of the rollout); a tape that selects between
//! branches gets a dense derivative pattern (see [`Model::dense_pattern`]). The
//! kernels are monomorphized for a few dual widths and for each parameter
//! count up to [`MAXP`], and the model picks the matching one at run time.

use super::tape::Tape;
use super::{Model, Scalar, MAXD, MAXN, MAXP};
use crate::error::{FimError, Result};
use crate::fisher::InfoSpec;
use crate::gauss_newton::GaussNewton;
use crate::sensitivity::{seeded_columns, Rollout};
use crate::ukf::PhysicalParameters;
use std::any::Any;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Largest `nx − |cyclic| + nu` of a tape model for the Gauss-Newton kernel.
pub const MAX_GAUSS_NEWTON_COLUMNS: usize = 32;

/// What a tape model is, besides its tape (all indices 0-based).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Description {
    pub name: String,
    pub state_names: Vec<String>,
    pub input_names: Vec<String>,
    pub param_names: Vec<String>,
    /// Indices of the measured states (the velocities, linear ones first).
    pub measured: Vec<usize>,
    /// First of four scalar-last quaternion components, if any.
    pub quaternion: Option<usize>,
    pub angles: Vec<usize>,
    pub positions: Vec<usize>,
    /// Indices of the parameters that must be positive (log coordinates).
    pub positive: Vec<usize>,
    /// `(name, a)`: `aᵀθ ≥ 0`.
    pub constraints: Vec<(String, Vec<f64>)>,
}

#[derive(Debug)]
struct Inner {
    tape: Tape,
    desc: Description,
    positive: Vec<bool>,
    cyclic: Vec<usize>,
    dense: bool,
    id: u64,
}

/// A model `ẋ = f(x, u, θ)` given by a tape (cheap to clone: shared).
#[derive(Clone, Debug)]
pub struct TapeModel(Arc<Inner>);

static NEXT_ID: AtomicU64 = AtomicU64::new(1 << 32);

fn check_indices(what: &str, idx: &[usize], n: usize, of: &str) -> Result<()> {
    for (k, &i) in idx.iter().enumerate() {
        if i >= n {
            return Err(FimError::value(
                format!("{what}[{k}]"),
                format!("an index of the {n} {of}"),
                i,
            ));
        }
        if idx[..k].contains(&i) {
            return Err(FimError::value(
                what,
                "distinct indices",
                format!("{i} twice"),
            ));
        }
    }
    Ok(())
}

fn check_names(what: &str, names: &[String], n: usize) -> Result<()> {
    if names.len() != n {
        return Err(FimError::shape(what, format!("{n} names"), names.len()));
    }
    Ok(())
}

impl TapeModel {
    /// A model from its tape (sizes `[nx, nu, nθ]`, output `nx`) and description.
    pub fn new(tape: Tape, desc: Description) -> Result<Self> {
        let [nx, nu, np] = tape.sizes();
        if tape.n_out() != nx {
            return Err(FimError::shape(
                "xdot",
                format!("nx = {nx} entries (one per state)"),
                tape.n_out(),
            ));
        }
        for (what, n, max) in [("nx", nx, MAXN), ("nu", nu, MAXN), ("ntheta", np, MAXP)] {
            if n == 0 || n > max {
                return Err(FimError::value(what, format!("1 to {max}"), n));
            }
        }
        check_names("state_names", &desc.state_names, nx)?;
        check_names("input_names", &desc.input_names, nu)?;
        check_names("param_names", &desc.param_names, np)?;
        Self::check_layout(&desc, nx, np)?;
        let used = tape.used_inputs();
        let cyclic: Vec<usize> = (0..nx).filter(|&i| !used[0][i]).collect();
        let mut positive = vec![false; np];
        desc.positive.iter().for_each(|&i| positive[i] = true);
        let model = Self(Arc::new(Inner {
            dense: tape.has_branches(),
            tape,
            desc,
            positive,
            cyclic,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }));
        let d = seeded_columns(&model);
        if d > MAXD {
            return Err(FimError::value(
                "model",
                format!(
                    "at most {MAXD} derivative directions per interval \
                     (nx - states f does not depend on + nu + ntheta)"
                ),
                d,
            ));
        }
        Ok(model)
    }

    /// Index lists in range and consistent with each other.
    fn check_layout(desc: &Description, nx: usize, np: usize) -> Result<()> {
        check_indices("measured", &desc.measured, nx, "states")?;
        if desc.measured.is_empty() {
            return Err(FimError::value(
                "measured",
                "at least one measured state",
                "none",
            ));
        }
        check_indices("angles", &desc.angles, nx, "states")?;
        check_indices("positions", &desc.positions, nx, "states")?;
        check_indices("positive", &desc.positive, np, "parameters")?;
        if let Some(q) = desc.quaternion {
            if q + 4 > nx {
                return Err(FimError::value(
                    "quaternion",
                    format!(
                        "the first of 4 consecutive states, at most nx - 4 = {}",
                        nx - 4
                    ),
                    q,
                ));
            }
            let quat: Vec<usize> = (q..q + 4).collect();
            for (what, idx) in [("measured", &desc.measured), ("angles", &desc.angles)] {
                if let Some(i) = idx.iter().find(|i| quat.contains(i)) {
                    return Err(FimError::value(
                        what,
                        format!("no quaternion state (x[{q}..{}])", q + 4),
                        i,
                    ));
                }
            }
        }
        for (k, (name, a)) in desc.constraints.iter().enumerate() {
            if a.len() != np || a.iter().any(|c| !c.is_finite()) {
                return Err(FimError::shape(
                    format!("constraints[{k}] ({name})"),
                    format!("{np} finite coefficients"),
                    format!("{a:?}"),
                ));
            }
        }
        Ok(())
    }

    /// The tape.
    pub fn tape(&self) -> &Tape {
        &self.0.tape
    }
    /// The description.
    pub fn description(&self) -> &Description {
        &self.0.desc
    }
}

/// Pairs of scratch buffers of the tape sweeps, one pair per scalar type and
/// thread, reused across calls.
#[inline(always)]
fn with_scratch<T: Scalar, R>(body: impl FnOnce(&mut Vec<T>, &mut Vec<T>) -> R) -> R {
    thread_local! {
        static POOL: RefCell<Vec<Box<dyn Any>>> = const { RefCell::new(Vec::new()) };
    }
    let taken = POOL.with(|p| {
        let mut p = p.borrow_mut();
        let at = p.iter().position(|b| b.is::<(Vec<T>, Vec<T>)>());
        at.map(|i| p.swap_remove(i))
    });
    let mut bufs: Box<(Vec<T>, Vec<T>)> = match taken {
        Some(b) => b.downcast().expect("checked type"),
        None => Box::new((Vec::new(), Vec::new())),
    };
    let (work, adj) = &mut *bufs;
    let out = body(work, adj);
    POOL.with(|p| p.borrow_mut().push(bufs));
    out
}

/// `$call` with the const `$p` bound to the run-time parameter count `$np`.
macro_rules! with_params {
    ($np:expr, |$p:ident| $call:expr) => {
        match $np {
            1 => {
                const $p: usize = 1;
                $call
            }
            2 => {
                const $p: usize = 2;
                $call
            }
            3 => {
                const $p: usize = 3;
                $call
            }
            4 => {
                const $p: usize = 4;
                $call
            }
            5 => {
                const $p: usize = 5;
                $call
            }
            6 => {
                const $p: usize = 6;
                $call
            }
            7 => {
                const $p: usize = 7;
                $call
            }
            8 => {
                const $p: usize = 8;
                $call
            }
            9 => {
                const $p: usize = 9;
                $call
            }
            10 => {
                const $p: usize = 10;
                $call
            }
            11 => {
                const $p: usize = 11;
                $call
            }
            12 => {
                const $p: usize = 12;
                $call
            }
            13 => {
                const $p: usize = 13;
                $call
            }
            14 => {
                const $p: usize = 14;
                $call
            }
            15 => {
                const $p: usize = 15;
                $call
            }
            16 => {
                const $p: usize = 16;
                $call
            }
            n => unreachable!("ntheta = {n} is checked at construction"),
        }
    };
}

impl Model for TapeModel {
    fn nx(&self) -> usize {
        self.0.tape.sizes()[0]
    }
    fn nu(&self) -> usize {
        self.0.tape.sizes()[1]
    }
    fn np(&self) -> usize {
        self.0.tape.sizes()[2]
    }
    fn name(&self) -> &str {
        &self.0.desc.name
    }
    fn state_name(&self, i: usize) -> &str {
        &self.0.desc.state_names[i]
    }
    fn input_name(&self, j: usize) -> &str {
        &self.0.desc.input_names[j]
    }
    fn param_name(&self, l: usize) -> &str {
        &self.0.desc.param_names[l]
    }
    fn measured(&self) -> &[usize] {
        &self.0.desc.measured
    }
    fn quaternion(&self) -> Option<usize> {
        self.0.desc.quaternion
    }
    fn angles(&self) -> &[usize] {
        &self.0.desc.angles
    }
    fn positions(&self) -> &[usize] {
        &self.0.desc.positions
    }
    fn cyclic(&self) -> &[usize] {
        &self.0.cyclic
    }
    fn is_positive(&self, l: usize) -> bool {
        self.0.positive[l]
    }
    fn dense_pattern(&self) -> bool {
        self.0.dense
    }
    fn structure(&self) -> u64 {
        self.0.id
    }

    #[inline(always)]
    fn f<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T]) {
        with_scratch::<T, _>(|work, _| self.0.tape.eval([x, u, theta], xdot, work));
    }

    #[inline]
    fn vjp<T: Scalar>(
        &self,
        x: &[T],
        u: &[T],
        theta: &[T],
        lambda: &[T],
        gx: &mut [T],
        gu: &mut [T],
        gtheta: &mut [T],
    ) {
        with_scratch::<T, _>(|work, adj| {
            self.0
                .tape
                .vjp([x, u, theta], lambda, [gx, gu, gtheta], work, adj)
        });
    }

    fn record_len(&self) -> usize {
        self.0.tape.len()
    }

    #[inline(always)]
    fn f_record<T: Scalar>(&self, x: &[T], u: &[T], theta: &[T], xdot: &mut [T], record: &mut [T]) {
        self.0.tape.forward_into([x, u, theta], record);
        self.0.tape.outputs_of(record, xdot);
    }

    #[inline(always)]
    fn vjp_record<T: Scalar>(
        &self,
        record: &[T],
        _x: &[T],
        _u: &[T],
        _theta: &[T],
        lambda: &[T],
        grads: [&mut [T]; 3],
        adj: &mut [T],
    ) {
        self.0.tape.reverse(record, lambda, grads, adj);
    }

    fn rollout(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
    ) -> Result<Rollout> {
        use crate::sensitivity::rollout;
        match seeded_columns(self) {
            0..=16 => rollout::<Self, 16>(self, x0, u, theta, dt, substeps),
            17..=32 => rollout::<Self, 32>(self, x0, u, theta, dt, substeps),
            _ => rollout::<Self, MAXD>(self, x0, u, theta, dt, substeps),
        }
    }

    fn info_cost(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &InfoSpec,
        with_gradient: bool,
    ) -> Result<(f64, Option<Vec<f64>>)> {
        with_params!(self.np(), |P| crate::fisher::info_cost::<Self, P>(
            self,
            x0,
            u,
            theta,
            dt,
            substeps,
            spec,
            with_gradient
        ))
    }

    fn info_gauss_newton(
        &self,
        x0: &[f64],
        u: &[f64],
        theta: &[f64],
        dt: f64,
        substeps: usize,
        spec: &InfoSpec,
    ) -> Result<GaussNewton> {
        let cols = self.nx() - self.cyclic().len() + self.nu();
        if cols > MAX_GAUSS_NEWTON_COLUMNS {
            return Err(FimError::value(
                "model",
                format!(
                    "at most {MAX_GAUSS_NEWTON_COLUMNS} state and input directions \
                     (nx - states f does not depend on + nu) for the Gauss-Newton curvature"
                ),
                cols,
            ));
        }
        with_params!(self.np(), |P| crate::gauss_newton::info_gauss_newton::<
            Self,
            P,
            MAX_GAUSS_NEWTON_COLUMNS,
        >(
            self, x0, u, theta, dt, substeps, spec
        ))
    }
}

impl PhysicalParameters for TapeModel {
    fn n_constraints(&self) -> usize {
        self.0.desc.constraints.len()
    }
    fn constraint(&self, k: usize) -> (&str, &[f64]) {
        let (name, a) = &self.0.desc.constraints[k];
        (name, a)
    }
}
