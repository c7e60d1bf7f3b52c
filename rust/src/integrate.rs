//! Classic RK4 with `M` substeps per control interval, its reverse-mode
//! (vector-Jacobian) sweep, and the simulation step.
//!
//! The input is held constant over the interval (zero-order hold).

use crate::error::Result;
use crate::interrupt::Poll;
use crate::model::{Model, Scalar, MAXN, MAXP, MAX_PREPARED};

/// Stage inputs of one interval, `4 M` states of `nx` entries each, one after
/// the other (recorded for the reverse sweep), each followed by the model's
/// record of `f` at that stage ([`Model::record_len`] values, none for the
/// built-in models).
pub type Stages<T> = Vec<T>;

/// One RK4 interval of length `dt` with `substeps` substeps: writes `x⁺` into
/// `out`; if `stages` is given, the four stage states of each substep are
/// appended to it, each with the model's record of `f` there.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rk4<M: Model, T: Scalar>(
    model: &M,
    x: &[T],
    u: &[T],
    theta: &[T],
    dt: f64,
    substeps: usize,
    out: &mut [T],
    stages: Option<&mut Stages<T>>,
) {
    let mut work = [T::zero(); RK4_WORK * MAXN];
    let mut buf = [T::zero(); MAXP + MAX_PREPARED];
    let theta = prepare_theta(model, theta, &mut buf);
    rk4_in(model, x, u, theta, dt, substeps, out, stages, &mut work);
}

/// Scratch values per state of [`rk4_in`].
pub const RK4_WORK: usize = 6;

/// [`rk4`] with caller-owned scratch of at least `RK4_WORK · nx` values, so
/// that a loop over a horizon does not clear fresh stack arrays at every
/// interval (measurable for wide dual numbers), and with `theta` already
/// followed by the model's prepared values ([`prepare_theta`], once per loop).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rk4_in<M: Model, T: Scalar>(
    model: &M,
    x: &[T],
    u: &[T],
    theta: &[T],
    dt: f64,
    substeps: usize,
    out: &mut [T],
    stages: Option<&mut Stages<T>>,
    work: &mut [T],
) {
    let h = dt / substeps as f64;
    rk4_steps(model, x, u, theta, h, substeps, out, stages, work);
}

/// `count` RK4 steps of length `h` (the loop of [`rk4`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rk4_steps<M: Model, T: Scalar>(
    model: &M,
    x: &[T],
    u: &[T],
    theta: &[T],
    h: f64,
    count: usize,
    out: &mut [T],
    stages: Option<&mut Stages<T>>,
    work: &mut [T],
) {
    let eval = Recording {
        model,
        u,
        theta,
        stages,
    };
    rk4_loop(model.nx(), x, h, count, out, work, eval);
}

/// The evaluation of `f` at each RK4 stage (a trait with an always-inlined
/// method rather than a closure, which the compiler did not always inline:
/// measured 1.15-1.6x slower).
trait StageEval<T> {
    /// `k = f(stage, ·)`.
    fn eval(&mut self, stage: &[T], k: &mut [T]);
}

/// [`Model::f_prepared`], or [`Model::f_record`] appending each stage state and
/// its record to `stages`.
struct Recording<'a, M, T> {
    model: &'a M,
    u: &'a [T],
    theta: &'a [T],
    stages: Option<&'a mut Stages<T>>,
}

impl<M: Model, T: Scalar> StageEval<T> for Recording<'_, M, T> {
    #[inline(always)]
    fn eval(&mut self, stage: &[T], k: &mut [T]) {
        let (model, u, theta) = (self.model, self.u, self.theta);
        match self.stages.as_deref_mut() {
            Some(st) => {
                st.extend_from_slice(stage);
                let at = st.len();
                st.resize(at + model.record_len(), T::zero());
                model.f_record(stage, u, theta, k, &mut st[at..]);
            }
            None => model.f_prepared(stage, u, theta, k),
        }
    }
}

/// [`Model::f_fixed`].
struct FixedTheta<'a, M, T> {
    model: &'a M,
    u: &'a [T],
    theta: &'a [f64],
}

impl<M: Model, T: Scalar> StageEval<T> for FixedTheta<'_, M, T> {
    #[inline(always)]
    fn eval(&mut self, stage: &[T], k: &mut [T]) {
        self.model.f_fixed(stage, self.u, self.theta, k);
    }
}

/// [`rk4_in`] without a record, with the parameters (followed by their
/// prepared values) plain numbers while `x` and `u` carry derivatives
/// ([`Model::f_fixed`]): the same values, in fewer operations.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rk4_fixed<M: Model, T: Scalar>(
    model: &M,
    x: &[T],
    u: &[T],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    out: &mut [T],
    work: &mut [T],
) {
    let h = dt / substeps as f64;
    let eval = FixedTheta { model, u, theta };
    rk4_loop(model.nx(), x, h, substeps, out, work, eval);
}

/// `count` RK4 steps of length `h` of `n` states, `f` evaluated by `eval`
/// (the loop of [`rk4_steps`] and [`rk4_fixed`]).
#[inline(always)]
fn rk4_loop<T: Scalar>(
    n: usize,
    x: &[T],
    h: f64,
    count: usize,
    out: &mut [T],
    work: &mut [T],
    mut eval: impl StageEval<T>,
) {
    let (xs, rest) = work.split_at_mut(n);
    let (stage, rest) = rest.split_at_mut(n);
    let (k0, rest) = rest.split_at_mut(n);
    let (k1, rest) = rest.split_at_mut(n);
    let (k2, k3) = rest.split_at_mut(n);
    let k = [k0, k1, k2, &mut k3[..n]];
    xs.copy_from_slice(&x[..n]);
    let coef = [0.5 * h, 0.5 * h, h];
    for _ in 0..count {
        stage.copy_from_slice(xs);
        for s in 0..4 {
            if s > 0 {
                for i in 0..n {
                    stage[i] = xs[i] + k[s - 1][i] * coef[s - 1];
                }
            }
            eval.eval(stage, k[s]);
        }
        for i in 0..n {
            xs[i] += (k[0][i] + (k[1][i] + k[2][i]) * 2.0 + k[3][i]) * (h / 6.0);
        }
    }
    out[..n].copy_from_slice(xs);
}

/// `theta` followed by the model's [`Model::prepare`]d values (in `buf`, of at
/// least `np +` [`MAX_PREPARED`] values), or `theta` itself for a model that
/// prepares none: the `theta` of [`rk4_in`] and [`rk4_vjp_in`].
#[inline(always)]
pub fn prepare_theta<'a, M: Model, T: Scalar>(
    model: &M,
    theta: &'a [T],
    buf: &'a mut [T],
) -> &'a [T] {
    const {
        assert!(
            M::PREPARED <= MAX_PREPARED,
            "Model::PREPARED above MAX_PREPARED"
        )
    };
    if M::PREPARED == 0 {
        return theta;
    }
    let np = model.np();
    buf[..np].copy_from_slice(&theta[..np]);
    let (head, tail) = buf.split_at_mut(np);
    model.prepare(head, &mut tail[..M::PREPARED]);
    &buf[..np + M::PREPARED]
}

/// Substeps per interrupt poll of [`rk4_interruptible`].
const SUBSTEP_CHUNK: usize = 64;

/// [`rk4`] on plain floats that polls for an interrupt every few substeps, so
/// that an interval with millions of substeps can be stopped. Bit-identical to
/// [`rk4`]: the chunks share its step length.
#[allow(clippy::too_many_arguments)]
pub fn rk4_interruptible<M: Model>(
    model: &M,
    x: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    out: &mut [f64],
    poll: &mut Poll,
) -> Result<()> {
    if substeps <= SUBSTEP_CHUNK {
        rk4(model, x, u, theta, dt, substeps, out, None);
        return poll.tick();
    }
    let n = model.nx();
    let h = dt / substeps as f64;
    let mut buf = [0.0; MAXP + MAX_PREPARED];
    let theta = prepare_theta(model, theta, &mut buf);
    let mut xs = [0.0; MAXN];
    xs[..n].copy_from_slice(&x[..n]);
    let mut left = substeps;
    while left > 0 {
        let count = left.min(SUBSTEP_CHUNK);
        let start = xs;
        let mut work = [0.0; RK4_WORK * MAXN];
        rk4_steps(
            model,
            &start[..n],
            u,
            theta,
            h,
            count,
            &mut xs[..n],
            None,
            &mut work,
        );
        left -= count;
        poll.tick()?;
    }
    out[..n].copy_from_slice(&xs[..n]);
    Ok(())
}

/// Reverse sweep of [`rk4`] over one interval: on entry `lambda` is the adjoint
/// of `x⁺`; on exit it is the adjoint of `x`, and `gu`, `gtheta` have the
/// interval's contributions added.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rk4_vjp<M: Model, T: Scalar>(
    model: &M,
    stages: &[T],
    u: &[T],
    theta: &[T],
    dt: f64,
    substeps: usize,
    lambda: &mut [T],
    gu: &mut [T],
    gtheta: &mut [T],
) {
    let mut work = vec![T::zero(); RK4_VJP_WORK * MAXN + model.record_len()];
    let mut buf = [T::zero(); MAXP + MAX_PREPARED];
    let theta = prepare_theta(model, theta, &mut buf);
    rk4_vjp_in(
        model, stages, u, theta, dt, substeps, lambda, gu, gtheta, &mut work,
    );
}

/// Scratch values per state of [`rk4_vjp_in`].
pub const RK4_VJP_WORK: usize = 3;

/// [`rk4_vjp`] with caller-owned scratch of at least `RK4_VJP_WORK · nx +`
/// [`Model::record_len`] values, the last `record_len` of them zero (and left
/// so), and with `theta` already followed by the model's prepared values
/// ([`prepare_theta`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rk4_vjp_in<M: Model, T: Scalar>(
    model: &M,
    stages: &[T],
    u: &[T],
    theta: &[T],
    dt: f64,
    substeps: usize,
    lambda: &mut [T],
    gu: &mut [T],
    gtheta: &mut [T],
    work: &mut [T],
) {
    let n = model.nx();
    let h = dt / substeps as f64;
    let w = [h / 6.0, h / 3.0, h / 3.0, h / 6.0];
    let back = [0.0, 0.5 * h, 0.5 * h, h];
    // The adjoint of stage s's derivative is `λ⁺ w_s + back_{s+1} x̄_{s+1}`, with
    // `λ⁺` the substep's outgoing adjoint and `x̄_{s+1}` the state adjoint that
    // stage s + 1 returned.
    let r = model.record_len();
    let stride = n + r;
    let (lam_out, rest) = work.split_at_mut(n);
    let (kb, rest) = rest.split_at_mut(n);
    let (gx, adj) = rest.split_at_mut(n);
    let adj = &mut adj[..r];
    for sub in (0..substeps).rev() {
        lam_out.copy_from_slice(&lambda[..n]);
        for s in (0..4).rev() {
            for i in 0..n {
                kb[i] = lam_out[i] * w[s];
                if s < 3 {
                    kb[i] += gx[i] * back[s + 1];
                }
            }
            gx.iter_mut().for_each(|g| *g = T::zero());
            let at = (4 * sub + s) * stride;
            let (st, rec) = stages[at..at + stride].split_at(n);
            model.vjp_record(
                rec,
                st,
                u,
                theta,
                kb,
                [&mut *gx, &mut *gu, &mut *gtheta],
                adj,
            );
            for i in 0..n {
                lambda[i] += gx[i];
            }
        }
    }
}

/// One simulation interval: RK4 then quaternion re-normalization (when
/// `renormalize`). The input state's quaternion is normalized first if it is
/// within [`crate::model::QUATERNION_TOLERANCE`] and rejected otherwise.
pub fn step<M: Model>(
    model: &M,
    x: &[f64],
    u: &[f64],
    theta: &[f64],
    dt: f64,
    substeps: usize,
    renormalize: bool,
) -> Result<Vec<f64>> {
    model.check_state("x", x)?;
    model.check_input("u", u)?;
    model.check_theta(theta)?;
    check_dt(dt, substeps)?;
    let mut x0 = x.to_vec();
    if renormalize {
        model.normalize(&mut x0);
    }
    let mut out = vec![0.0; model.nx()];
    rk4_interruptible(
        model,
        &x0,
        u,
        theta,
        dt,
        substeps,
        &mut out,
        &mut Poll::new(),
    )?;
    check_trajectory(&out, model.nx())?;
    if renormalize {
        model.normalize(&mut out);
    }
    Ok(out)
}

/// What a non-finite value of the dynamics most likely means: a NaN is an
/// expression evaluated outside its domain, an infinity an overflow.
pub fn non_finite_hint(v: f64) -> &'static str {
    if v.is_nan() {
        "f is not defined there (a square root or logarithm of a negative number, 0/0?) \
         or inputs or rates far beyond the model's scale"
    } else {
        "inputs or rates far beyond the model's scale?"
    }
}

/// A propagation that overflowed (e.g. inputs or rates far beyond the model's
/// scale) or left the domain of `f` is a numerical error, never silently
/// non-finite output: reports the first interval whose state is not finite.
pub fn check_trajectory(x: &[f64], nx: usize) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(crate::error::FimError::numerical(
            "propagation",
            format!(
                "the state became non-finite ({}) at node {} (component {}): {}",
                x[i],
                i / nx,
                i % nx,
                non_finite_hint(x[i])
            ),
        )),
    }
}

/// Validate a time step and substep count.
pub fn check_dt(dt: f64, substeps: usize) -> Result<()> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(crate::error::FimError::value(
            "dt",
            "a finite positive time step",
            dt,
        ));
    }
    if substeps == 0 {
        return Err(crate::error::FimError::value(
            "substeps",
            "at least 1",
            substeps,
        ));
    }
    Ok(())
}
