//! Python class `fimrs.QpStage`: every QP group of one NMPC, updated and
//! solved in one call on numpy views of the stacked arrays.

use super::convert::{array, read, scalar_or_vector, square, vector, FimrsError, IntoPyResult};
use super::models::AnyModel;
use crate::model::Model;
use crate::qp::{
    Attitude, BlockData, Blocks, ErrorKind, Linearization, Objective, Patterns, QpData, QpSettings,
    QpSolver, QpStage, StageDims, StageOutcome,
};
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLikeDyn};
use numpy::{PyUntypedArrayMethods, ToPyArray};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// `(dU, objective, iterations, ok, status)` of one stage solve.
type SolveResult<'py> = (Bound<'py, PyArray2<f64>>, f64, u32, bool, String);

/// `(dU, objective, iterations, ok, status, gradient)` of an assembled solve.
type StepResult<'py> = (
    Bound<'py, PyArray2<f64>>,
    f64,
    u32,
    bool,
    String,
    Bound<'py, PyArray2<f64>>,
);

/// One group's `(sx, su)` as integer arrays.
type GroupIndices<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>);

/// A shape as Python prints it: `(40, 12)`, `(6,)`.
fn shape_str(s: &[usize]) -> String {
    match s {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A float64 view of an array argument: no copy for a C-contiguous float64
/// array, one conversion for anything else.
struct Input<'py> {
    arr: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    copy: Option<Vec<f64>>,
}

impl<'py> Input<'py> {
    fn new(obj: &Bound<'py, PyAny>, what: &str, shape: &[usize]) -> PyResult<Self> {
        let arr: PyArrayLikeDyn<'py, f64, AllowTypeChange> = obj.extract().map_err(|_| {
            let ty = obj
                .get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default();
            FimrsError::new_err(format!("{what}: expected an array of floats, got {ty}"))
        })?;
        if arr.shape() != shape {
            return Err(FimrsError::new_err(format!(
                "{what}: expected shape {}, got {}",
                shape_str(shape),
                shape_str(arr.shape())
            )));
        }
        let copy = match arr.as_slice() {
            Ok(_) => None,
            Err(_) => Some(arr.as_array().iter().copied().collect()),
        };
        Ok(Self { arr, copy })
    }

    fn slice(&self) -> &[f64] {
        match &self.copy {
            Some(v) => v,
            None => self.arr.as_slice().expect("checked contiguous"),
        }
    }
}

/// A boolean pattern of the given shape (`None`: any extent), row-major.
fn pattern(
    obj: &Bound<'_, PyAny>,
    what: &str,
    shape: [Option<usize>; 2],
) -> PyResult<(Vec<bool>, Vec<usize>)> {
    let (v, s) = read(obj, what, &shape)?;
    Ok((v.iter().map(|&x| x != 0.0).collect(), s))
}

/// An optional argument that is neither absent nor `None`.
fn given<'a, 'py>(o: Option<&'a Bound<'py, PyAny>>) -> Option<&'a Bound<'py, PyAny>> {
    o.filter(|o| !o.is_none())
}

/// Non-negative integer indices.
fn indices(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<usize>> {
    obj.extract::<Vec<usize>>().map_err(|_| {
        FimrsError::new_err(format!(
            "{what}: expected a sequence of non-negative integers"
        ))
    })
}

/// An optional array argument: checked against `shape` when `needed`
/// (then it must be given), ignored otherwise.
fn optional<'py>(
    obj: Option<&Bound<'py, PyAny>>,
    what: &str,
    shape: &[usize],
    needed: bool,
    why: &str,
) -> PyResult<Option<Input<'py>>> {
    if !needed {
        return Ok(None);
    }
    match given(obj) {
        Some(o) => Input::new(o, what, shape).map(Some),
        None => Err(FimrsError::new_err(format!("{what}: required {why}"))),
    }
}

/// The slice of an optional input (empty when absent).
fn opt_slice<'a>(i: &'a Option<Input<'_>>) -> &'a [f64] {
    i.as_ref().map_or(&[], |i| i.slice())
}

/// The Python result tuple of a stage outcome.
fn result(py: Python<'_>, n: usize, nu: usize, out: StageOutcome) -> SolveResult<'_> {
    let du = Array2::from_shape_vec((n, nu), out.du)
        .expect("dU has N x nu entries")
        .into_pyarray(py);
    (
        du,
        out.objective,
        out.iterations,
        out.ok,
        format!("{:?}", out.status),
    )
}

/// The SQP subproblem of one NMPC iteration: all its decoupled groups of
/// error states and inputs, each a sparse Clarabel QP of fixed structure.
///
/// Group ``(sx, su)`` has the stage-interleaved variables
/// ``z = [δu_0, δx_1, δu_1, δx_2, …, δu_{N-1}, δx_N]`` restricted to its
/// error-state indices ``sx`` and input indices ``su`` (``δx_0 = 0``)::
///
///     minimize   Σ_k ½ δx_kᵀ H_k δx_k + h_kᵀ δx_k + ½ δu_kᵀ H_u δu_k + g_kᵀ δu_k
///     subject to δx_{k+1} = Ã_k δx_k + B̃_k δu_k
///                lo_k <= δu_k <= hi_k
///                −n_{s,k}ᵀ δr_k <= d_{s,k}        (linearized keep-out s, k = 1..N)
///
/// The sparsity is fixed at construction from the boolean patterns; each
/// :meth:`solve` writes the new values into the compressed-column arrays
/// and updates Clarabel's data in place (the solver of a group is created on
/// its first solve, so its equilibration sees real data).
///
/// Parameters
/// ----------
/// horizon : int
///     Number of intervals ``N``.
/// groups : sequence of (array_like of int, array_like of int)
///     The groups' error-state indices ``sx`` and input indices ``su``; an
///     input belongs to at most one group.
/// Hx_pat : array_like of bool, shape (ne, ne)
///     Pattern of the stage Hessians ``H_k`` (the diagonal is always kept).
/// Hu_pat : array_like of bool, shape (nu, nu)
///     Pattern of ``H_u`` (the diagonal is always kept).
/// A_pat : array_like of bool, shape (ne, ne)
///     Pattern of ``Ã_k``.
/// B_pat : array_like of bool, shape (ne, nu)
///     Pattern of ``B̃_k``.
/// pos : array_like of int
///     Error-state indices of the position (the keep-out rows use them).
/// n_keep_out : int, optional
///     Number of keep-out spheres ``S``; groups without position states
///     have no keep-out rows.
/// tol : float, optional
///     Clarabel's gap, feasibility and KKT-ratio tolerance.
/// max_iter : int, optional
///     Clarabel's iteration cap.
/// lift_rank : int, optional
///     Rank ``r`` of a low-rank input Hessian ``L Lᵀ`` lifted as ``w = Lᵀ δU``
///     with cost ``½ |w|²``: ``r`` variables after the stage variables and
///     ``r`` equality rows ``w_j − Σ_{k,i} L[k, i, j] δu_{k,i} = 0`` after the
///     dynamics rows (``L`` restricted to the group's inputs).
/// rate_limits : bool, optional
///     Rows ``rate_lo_k <= δu_k − δu_{k−1} <= rate_hi_k`` (``δu_{−1} = 0``)
///     after the keep-out rows.
/// soft : array_like of int, optional
///     Error-state indices with soft bounds: a slack ``s >= 0`` per stage
///     and soft state of a group (after ``w``), with the linear cost
///     ``soft_weight``, and the rows ``δx − s <= soft_hi``,
///     ``−δx − s <= −soft_lo``, ``−s <= 0`` after the rate rows.
/// parallel : bool, optional
///     Solve the groups on two threads (split by size; the results do not
///     depend on it). Also settable as the attribute ``parallel``.
/// solver : {"clarabel", "riccati"}, optional
///     The interior-point method of the groups whose only inequalities are
///     their input bounds: Clarabel on the sparse KKT system, or a
///     Mehrotra predictor-corrector whose Newton steps are Riccati
///     recursions (the same tolerance semantics; groups with keep-out rows or
///     optional blocks always use Clarabel).
///
/// Notes
/// -----
/// Clarabel runs without presolve, zero dropping, chordal decomposition
/// and iterative refinement. A group whose linear terms are all zero and
/// whose bounds admit ``z = 0`` is not solved: ``z = 0`` is its optimum and
/// its steps stay exactly zero.
#[pyclass(name = "QpStage", module = "fimrs._core")]
pub struct PyQpStage {
    inner: QpStage,
}

impl PyQpStage {
    /// The objective of the last `set_objective`, or the error that none was set.
    fn objective(&self) -> PyResult<&Objective> {
        self.inner.objective().ok_or_else(|| {
            FimrsError::new_err("QpStage: expected an objective (set_objective), got none")
        })
    }
}

#[pymethods]
impl PyQpStage {
    #[new]
    #[pyo3(signature = (horizon, groups, Hx_pat, Hu_pat, A_pat, B_pat, pos, n_keep_out=0, *, tol=1e-6, max_iter=100, lift_rank=0, rate_limits=false, soft=None, parallel=true, solver="clarabel"))]
    #[pyo3(
        text_signature = "(horizon, groups, Hx_pat, Hu_pat, A_pat, B_pat, pos, n_keep_out=0, *, tol=1e-06, max_iter=100, lift_rank=0, rate_limits=False, soft=None, parallel=True, solver='clarabel')"
    )]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn py_new(
        horizon: usize,
        groups: &Bound<'_, PyAny>,
        Hx_pat: &Bound<'_, PyAny>,
        Hu_pat: &Bound<'_, PyAny>,
        A_pat: &Bound<'_, PyAny>,
        B_pat: &Bound<'_, PyAny>,
        pos: &Bound<'_, PyAny>,
        n_keep_out: usize,
        tol: f64,
        max_iter: u32,
        lift_rank: usize,
        rate_limits: bool,
        soft: Option<&Bound<'_, PyAny>>,
        parallel: bool,
        solver: &str,
    ) -> PyResult<Self> {
        if horizon == 0 {
            return Err(FimrsError::new_err(
                "horizon: expected a positive integer, got 0",
            ));
        }
        if !(tol.is_finite() && tol > 0.0) {
            return Err(FimrsError::new_err(format!(
                "tol: expected a positive number, got {tol}"
            )));
        }
        let (hx, s) = pattern(Hx_pat, "Hx_pat", [None, None])?;
        let ne = s[0];
        if s[1] != ne {
            return Err(FimrsError::new_err(format!(
                "Hx_pat: expected a square pattern, got shape {}",
                shape_str(&s)
            )));
        }
        let (hu, s) = pattern(Hu_pat, "Hu_pat", [None, None])?;
        let nu = s[0];
        if s[1] != nu {
            return Err(FimrsError::new_err(format!(
                "Hu_pat: expected a square pattern, got shape {}",
                shape_str(&s)
            )));
        }
        let (a, _) = pattern(A_pat, "A_pat", [Some(ne), Some(ne)])?;
        let (b, _) = pattern(B_pat, "B_pat", [Some(ne), Some(nu)])?;
        let pat = Patterns {
            hx,
            hu,
            a,
            b,
            pos: indices(pos, "pos")?,
        };
        let mut defs = Vec::new();
        for (i, g) in groups.try_iter()?.enumerate() {
            let g = g?;
            let pair = g.cast::<PyTuple>().ok().filter(|t| t.len() == 2);
            let Some(t) = pair else {
                return Err(FimrsError::new_err(format!(
                    "groups[{i}]: expected a pair (sx, su)"
                )));
            };
            defs.push((
                indices(&t.get_item(0)?, &format!("groups[{i}] sx"))?,
                indices(&t.get_item(1)?, &format!("groups[{i}] su"))?,
            ));
        }
        let dims = StageDims {
            horizon,
            ne,
            nu,
            n_keep_out,
        };
        let settings = QpSettings {
            tol,
            max_iter,
            solver: solver.parse::<QpSolver>().py()?,
        };
        let blocks = Blocks {
            lift_rank,
            rate_limits,
            soft: match given(soft) {
                Some(s) => indices(s, "soft")?,
                None => Vec::new(),
            },
        };
        let mut inner = QpStage::with_blocks(dims, &pat, &defs, settings, blocks).py()?;
        inner.set_parallel(parallel);
        Ok(Self { inner })
    }

    /// Solve every group's QP for the input steps of one SQP iteration.
    ///
    /// Parameters
    /// ----------
    /// H : ndarray, shape (N, ne, ne)
    ///     Stage Hessians of ``δx_1..δx_N``.
    /// h : ndarray, shape (N, ne)
    ///     Their linear terms.
    /// Hu : ndarray, shape (nu, nu)
    ///     Input Hessian (the same at every stage).
    /// g : ndarray, shape (N, nu)
    ///     Input linear terms.
    /// At : ndarray, shape (N, ne, ne)
    ///     Error-state dynamics ``Ã_k``.
    /// Bt : ndarray, shape (N, ne, nu)
    ///     Input matrices ``B̃_k``.
    /// lo, hi : ndarray, shape (N, nu)
    ///     Finite bounds of ``δu``.
    /// ko_normals : ndarray, shape (S, N, ne), optional
    ///     Keep-out normals ``n_{s,k}`` (only their position entries are
    ///     used); required when ``n_keep_out > 0``, ignored otherwise.
    /// ko_rhs : ndarray, shape (S, N), optional
    ///     Keep-out offsets ``d_{s,k}``; as ``ko_normals``.
    /// lift : ndarray, shape (N, nu, r), optional
    ///     Factor ``L`` of the lifted input Hessian (with ``lift_rank = r``;
    ///     absent: zero); ignored without a lift.
    /// rate_lo, rate_hi : ndarray, shape (N, nu), optional
    ///     Bounds of ``δu_k − δu_{k−1}``; required with ``rate_limits``,
    ///     ignored otherwise.
    /// soft_lo, soft_hi : ndarray, shape (N, ne), optional
    ///     Soft bounds of ``δx_k`` (only the ``soft`` entries are used);
    ///     required with ``soft`` indices, ignored otherwise.
    /// soft_weight : ndarray, shape (ne,), optional
    ///     Penalty per soft-bounded error state; as ``soft_lo``.
    ///
    /// Returns
    /// -------
    /// dU : ndarray, shape (N, nu)
    ///     Input steps (zeros unless ``ok``; inputs in no group stay zero).
    /// objective : float
    ///     Sum over the groups of ``½ zᵀ P z + qᵀ z`` (NaN unless ``ok``).
    /// iterations : int
    ///     Interior-point iterations summed over the groups.
    /// ok : bool
    ///     Every group solved (Clarabel ``Solved`` or ``AlmostSolved``).
    /// status : str
    ///     ``"Solved"``, or Clarabel's status of the first failed group
    ///     (e.g. ``"PrimalInfeasible"``).
    ///
    /// Raises
    /// ------
    /// FimrsError
    ///     An array of the wrong shape or with non-finite entries.
    #[pyo3(signature = (H, h, Hu, g, At, Bt, lo, hi, ko_normals=None, ko_rhs=None, lift=None, rate_lo=None, rate_hi=None, soft_lo=None, soft_hi=None, soft_weight=None))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        H: &Bound<'py, PyAny>,
        h: &Bound<'py, PyAny>,
        Hu: &Bound<'py, PyAny>,
        g: &Bound<'py, PyAny>,
        At: &Bound<'py, PyAny>,
        Bt: &Bound<'py, PyAny>,
        lo: &Bound<'py, PyAny>,
        hi: &Bound<'py, PyAny>,
        ko_normals: Option<&Bound<'py, PyAny>>,
        ko_rhs: Option<&Bound<'py, PyAny>>,
        lift: Option<&Bound<'py, PyAny>>,
        rate_lo: Option<&Bound<'py, PyAny>>,
        rate_hi: Option<&Bound<'py, PyAny>>,
        soft_lo: Option<&Bound<'py, PyAny>>,
        soft_hi: Option<&Bound<'py, PyAny>>,
        soft_weight: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<SolveResult<'py>> {
        let StageDims {
            horizon: n,
            ne,
            nu,
            n_keep_out: s,
        } = self.inner.dims();
        let hx = Input::new(H, "H", &[n, ne, ne])?;
        let hl = Input::new(h, "h", &[n, ne])?;
        let huu = Input::new(Hu, "Hu", &[nu, nu])?;
        let gg = Input::new(g, "g", &[n, nu])?;
        let at = Input::new(At, "At", &[n, ne, ne])?;
        let bt = Input::new(Bt, "Bt", &[n, ne, nu])?;
        let lo = Input::new(lo, "lo", &[n, nu])?;
        let hi = Input::new(hi, "hi", &[n, nu])?;
        let ko = if s > 0 {
            let (Some(kn), Some(kd)) = (
                ko_normals.filter(|o| !o.is_none()),
                ko_rhs.filter(|o| !o.is_none()),
            ) else {
                return Err(FimrsError::new_err(format!(
                    "ko_normals, ko_rhs: required with {s} keep-out spheres"
                )));
            };
            Some((
                Input::new(kn, "ko_normals", &[s, n, ne])?,
                Input::new(kd, "ko_rhs", &[s, n])?,
            ))
        } else {
            None
        };
        let blocks = self.inner.blocks();
        let r = blocks.lift_rank;
        let lift = match given(lift) {
            Some(l) if r > 0 => Some(Input::new(l, "lift", &[n, nu, r])?),
            _ => None,
        };
        let rate = blocks.rate_limits;
        let why = "with rate_limits";
        let rate_lo = optional(rate_lo, "rate_lo", &[n, nu], rate, why)?;
        let rate_hi = optional(rate_hi, "rate_hi", &[n, nu], rate, why)?;
        let soft = !blocks.soft.is_empty();
        let why = "with soft indices";
        let soft_lo = optional(soft_lo, "soft_lo", &[n, ne], soft, why)?;
        let soft_hi = optional(soft_hi, "soft_hi", &[n, ne], soft, why)?;
        let soft_weight = optional(soft_weight, "soft_weight", &[ne], soft, why)?;
        let data = QpData {
            hx: hx.slice(),
            h: hl.slice(),
            hu: huu.slice(),
            g: gg.slice(),
            at: at.slice(),
            bt: bt.slice(),
            lo: lo.slice(),
            hi: hi.slice(),
            ko_normals: ko.as_ref().map_or(&[], |k| k.0.slice()),
            ko_rhs: ko.as_ref().map_or(&[], |k| k.1.slice()),
            blocks: BlockData {
                lift: opt_slice(&lift),
                rate_lo: opt_slice(&rate_lo),
                rate_hi: opt_slice(&rate_hi),
                soft_lo: opt_slice(&soft_lo),
                soft_hi: opt_slice(&soft_hi),
                soft_weight: opt_slice(&soft_weight),
            },
        };
        let stage = &mut self.inner;
        let out = py.detach(|| stage.solve(&data)).py()?;
        Ok(result(py, n, nu, out))
    }

    /// Set the objective that :meth:`assemble` builds the QP data from.
    ///
    /// Parameters
    /// ----------
    /// model : model
    ///     The dynamics; its description (``quaternion``, ``angles``,
    ///     ``positions``) selects the error-state coordinates.
    /// goal : array_like, shape (nx,)
    ///     Goal state.
    /// Q : array_like, shape (ne, ne)
    ///     Error weight.
    /// R : array_like, shape (nu, nu)
    ///     Input weight.
    /// u_min, u_max : array_like, shape (nu,)
    ///     Input bounds.
    /// Q_terminal : array_like, shape (ne, ne), optional
    ///     Extra weight of the last error.
    /// centers : array_like, shape (S, npos), optional
    ///     Keep-out centers (required when ``n_keep_out > 0``).
    /// radii : array_like, shape (S,), optional
    ///     Keep-out radii.
    /// X_ref : array_like, shape (N, nx), optional
    ///     Targets of the nodes ``x_1..x_N`` (default: the goal).
    /// U_ref : array_like, shape (N, nu), optional
    ///     Input reference (default: zero).
    /// attitude_error : {"rotvec", "quaternion"}, optional
    ///     The attitude error of a model with a quaternion: the rotation
    ///     vector of the error quaternion or its vector part.
    #[pyo3(signature = (model, goal, Q, R, u_min, u_max, Q_terminal=None, centers=None, radii=None, *, X_ref=None, U_ref=None, attitude_error="rotvec"))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn set_objective(
        &mut self,
        model: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        Q: &Bound<'_, PyAny>,
        R: &Bound<'_, PyAny>,
        u_min: &Bound<'_, PyAny>,
        u_max: &Bound<'_, PyAny>,
        Q_terminal: Option<&Bound<'_, PyAny>>,
        centers: Option<&Bound<'_, PyAny>>,
        radii: Option<&Bound<'_, PyAny>>,
        X_ref: Option<&Bound<'_, PyAny>>,
        U_ref: Option<&Bound<'_, PyAny>>,
        attitude_error: &str,
    ) -> PyResult<()> {
        let d = self.inner.dims();
        let attitude = match attitude_error {
            "rotvec" => Attitude::RotationVector,
            "quaternion" => Attitude::VectorPart,
            other => {
                return Err(FimrsError::new_err(format!(
                    "attitude_error: expected one of ('rotvec', 'quaternion'), got '{other}'"
                )))
            }
        };
        let (kind, pos) = error_kind(&AnyModel::from_py(model)?, attitude)?;
        let (nx, ne) = kind.dims();
        let (centers, radii) = match (given(centers), given(radii)) {
            (Some(c), Some(r)) => (
                read(c, "centers", &[Some(d.n_keep_out), Some(pos.len())])?.0,
                vector(r, "radii", d.n_keep_out)?,
            ),
            _ if d.n_keep_out == 0 => (Vec::new(), Vec::new()),
            _ => {
                return Err(FimrsError::new_err(format!(
                    "centers, radii: required with {} keep-out spheres",
                    d.n_keep_out
                )))
            }
        };
        let reference = |o: Option<&Bound<'_, PyAny>>, what: &str, m: usize| match given(o) {
            Some(a) => Ok(read(a, what, &[Some(d.horizon), Some(m)])?.0),
            None => Ok::<_, PyErr>(Vec::new()),
        };
        let obj = Objective {
            kind,
            goal: vector(goal, "goal", nx)?,
            targets: reference(X_ref, "X_ref", nx)?,
            u_ref: reference(U_ref, "U_ref", d.nu)?,
            q: square(Q, "Q", ne)?,
            q_terminal: match given(Q_terminal) {
                Some(qt) => square(qt, "Q_terminal", ne)?,
                None => Vec::new(),
            },
            r: square(R, "R", d.nu)?,
            u_min: scalar_or_vector(u_min, "u_min", d.nu)?,
            u_max: scalar_or_vector(u_max, "u_max", d.nu)?,
            centers,
            radii,
            pos,
        };
        self.inner.set_objective(obj).py()
    }

    /// Assemble the QP data of one SQP iteration from a rollout (Gauss-Newton
    /// tracking terms in error-state coordinates, input terms, bounds
    /// intersected with the trust region, linearized keep-out half-spaces,
    /// and the reduced gradient); :meth:`solve_assembled` solves it.
    ///
    /// Parameters
    /// ----------
    /// x : ndarray, shape (N+1, nx)
    ///     The rollout's states.
    /// A, B : ndarray, shapes (N, nx, nx), (N, nx, nu)
    ///     Its discrete Jacobians.
    /// U : ndarray, shape (N, nu)
    ///     The inputs of the rollout.
    /// g_info : ndarray, shape (N, nu)
    ///     Weighted gradient of the information cost.
    /// rho : float
    ///     Proximal weight ``ρ`` (``H_u = 2 (R + ρ I)``).
    /// trust : float
    ///     Trust region as a fraction of the input range.
    #[pyo3(signature = (x, A, B, U, g_info, rho, trust))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn assemble(
        &mut self,
        x: &Bound<'_, PyAny>,
        A: &Bound<'_, PyAny>,
        B: &Bound<'_, PyAny>,
        U: &Bound<'_, PyAny>,
        g_info: &Bound<'_, PyAny>,
        rho: f64,
        trust: f64,
    ) -> PyResult<()> {
        let d = self.inner.dims();
        let obj = self.objective()?;
        let nx = obj.kind.nx;
        let (n, nu) = (d.horizon, d.nu);
        let x = Input::new(x, "x", &[n + 1, nx])?;
        let a = Input::new(A, "A", &[n, nx, nx])?;
        let b = Input::new(B, "B", &[n, nx, nu])?;
        let u = Input::new(U, "U", &[n, nu])?;
        let g = Input::new(g_info, "g_info", &[n, nu])?;
        let lin = Linearization {
            x: x.slice(),
            a: a.slice(),
            b: b.slice(),
            u: u.slice(),
            g_info: g.slice(),
            rho,
            trust,
        };
        self.inner.assemble(&lin).py()
    }

    /// :meth:`assemble` then :meth:`solve_assembled` in one call.
    ///
    /// Returns
    /// -------
    /// dU, objective, iterations, ok, status
    ///     As :meth:`solve`; ``status`` is ``"NonFiniteData"`` (and ``ok``
    ///     False, nothing solved) when the assembled data is not finite.
    /// gradient : ndarray, shape (N, nu)
    ///     The reduced gradient ``∇_U J`` of the QP model at ``δU = 0``.
    #[pyo3(signature = (x, A, B, U, g_info, rho, trust))]
    #[allow(non_snake_case, clippy::too_many_arguments)]
    fn solve_at<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        A: &Bound<'py, PyAny>,
        B: &Bound<'py, PyAny>,
        U: &Bound<'py, PyAny>,
        g_info: &Bound<'py, PyAny>,
        rho: f64,
        trust: f64,
    ) -> PyResult<StepResult<'py>> {
        self.assemble(x, A, B, U, g_info, rho, trust)?;
        let d = self.inner.dims();
        let grad = Array2::from_shape_vec((d.horizon, d.nu), self.inner.arrays().grad.clone())
            .expect("the gradient has N x nu entries")
            .into_pyarray(py);
        if !self.inner.arrays().is_finite() {
            let du = Array2::zeros((d.horizon, d.nu)).into_pyarray(py);
            return Ok((du, f64::NAN, 0, false, "NonFiniteData".into(), grad));
        }
        let (du, value, its, ok, status) = self.solve_assembled(py)?;
        Ok((du, value, its, ok, status, grad))
    }

    /// The tracking cost ``Σ_k e_kᵀ Q e_k + Δu_kᵀ R Δu_k`` (+ the terminal
    /// term) of the objective at states ``X (N+1, nx)`` and inputs
    /// ``U (N, nu)``: ``e_k`` the error of ``x_{k+1}`` to its target,
    /// ``Δu_k = u_k − u_ref,k``.
    #[pyo3(signature = (X, U))]
    #[allow(non_snake_case)]
    fn tracking(&self, X: &Bound<'_, PyAny>, U: &Bound<'_, PyAny>) -> PyResult<f64> {
        let d = self.inner.dims();
        let obj = self.objective()?;
        let x = Input::new(X, "X", &[d.horizon + 1, obj.kind.nx])?;
        let u = Input::new(U, "U", &[d.horizon, d.nu])?;
        self.inner.tracking(x.slice(), u.slice()).py()
    }

    /// The reduced gradient of the last :meth:`assemble`, ``(N, nu)``.
    #[getter]
    fn reduced_gradient<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let d = self.inner.dims();
        array(py, self.inner.arrays().grad.clone(), &[d.horizon, d.nu]).into_any()
    }

    /// Whether the groups are solved on two threads.
    #[getter]
    fn get_parallel(&self) -> bool {
        self.inner.parallel()
    }

    #[setter]
    fn set_parallel(&mut self, parallel: bool) {
        self.inner.set_parallel(parallel);
    }

    /// Solve the data of the last :meth:`assemble`; returns as :meth:`solve`.
    fn solve_assembled<'py>(&mut self, py: Python<'py>) -> PyResult<SolveResult<'py>> {
        let d = self.inner.dims();
        let stage = &mut self.inner;
        let out = py.detach(|| stage.solve_assembled()).py()?;
        Ok(result(py, d.horizon, d.nu, out))
    }

    /// The arrays of the last :meth:`assemble`, in the argument order of
    /// :meth:`solve` (the keep-out pair is ``None`` without spheres).
    #[getter]
    fn assembled<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let d = self.inner.dims();
        let (n, ne, nu, s) = (d.horizon, d.ne, d.nu, d.n_keep_out);
        let a = self.inner.arrays();
        let arr = |v: &Vec<f64>, shape: &[usize]| array(py, v.clone(), shape).into_any();
        let mut items = vec![
            arr(&a.hx, &[n, ne, ne]),
            arr(&a.h, &[n, ne]),
            arr(&a.hu, &[nu, nu]),
            arr(&a.g, &[n, nu]),
            arr(&a.at, &[n, ne, ne]),
            arr(&a.bt, &[n, ne, nu]),
            arr(&a.lo, &[n, nu]),
            arr(&a.hi, &[n, nu]),
        ];
        if s > 0 {
            items.push(arr(&a.ko_normals, &[s, n, ne]));
            items.push(arr(&a.ko_rhs, &[s, n]));
        } else {
            items.push(py.None().into_bound(py));
            items.push(py.None().into_bound(py));
        }
        PyTuple::new(py, items)
    }

    /// The groups as ``(error-state indices, input indices)``.
    #[getter]
    fn groups<'py>(&self, py: Python<'py>) -> Vec<GroupIndices<'py>> {
        let arr = |v: &[usize]| {
            v.iter()
                .map(|&i| i as i64)
                .collect::<Vec<_>>()
                .to_pyarray(py)
        };
        self.inner
            .groups()
            .iter()
            .map(|g| (arr(g.sx()), arr(g.su())))
            .collect()
    }

    /// Number of intervals ``N``.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.dims().horizon
    }

    /// Error-state dimension ``ne``.
    #[getter]
    fn ne(&self) -> usize {
        self.inner.dims().ne
    }

    /// Input dimension ``nu``.
    #[getter]
    fn nu(&self) -> usize {
        self.inner.dims().nu
    }

    /// Number of keep-out spheres ``S``.
    #[getter]
    fn n_keep_out(&self) -> usize {
        self.inner.dims().n_keep_out
    }

    /// Rank ``r`` of the lifted input Hessian (0: none).
    #[getter]
    fn lift_rank(&self) -> usize {
        self.inner.blocks().lift_rank
    }

    /// Whether the groups have input-rate rows.
    #[getter]
    fn rate_limits(&self) -> bool {
        self.inner.blocks().rate_limits
    }

    /// The soft-bounded error-state indices.
    #[getter]
    fn soft<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let s = &self.inner.blocks().soft;
        s.iter()
            .map(|&i| i as i64)
            .collect::<Vec<_>>()
            .to_pyarray(py)
    }

    /// ``(variables, constraint rows)`` of every group's QP.
    #[getter]
    fn sizes(&self) -> Vec<(usize, usize)> {
        self.inner
            .groups()
            .iter()
            .map(|g| (g.n_variables(), g.n_constraints()))
            .collect()
    }

    fn __repr__(&self) -> String {
        let d = self.inner.dims();
        let b = self.inner.blocks();
        format!(
            "QpStage(horizon={}, ne={}, nu={}, groups={}, n_keep_out={}, lift_rank={}, rate_limits={}, soft={:?}, parallel={})",
            d.horizon,
            d.ne,
            d.nu,
            self.inner.groups().len(),
            d.n_keep_out,
            b.lift_rank,
            if b.rate_limits { "True" } else { "False" },
            b.soft,
            if self.inner.parallel() { "True" } else { "False" }
        )
    }
}

/// The error-state maths of a model (its quaternion, angles and attitude
/// error) and its position indices.
fn error_kind(any: &AnyModel, attitude: Attitude) -> PyResult<(ErrorKind, Vec<usize>)> {
    crate::dispatch!(any, |m: M| {
        let nx = m.nx();
        if nx > 64 {
            return Err(FimrsError::new_err(format!(
                "model: the Rust QP assembly supports up to 64 states, got {nx}"
            )));
        }
        let kind = ErrorKind {
            nx,
            quaternion: m.quaternion(),
            angles: m.angles().iter().map(|&i| 1u64 << i).sum(),
            attitude,
        };
        let q = kind.quaternion;
        let tangent = |i: usize| match q {
            Some(q) if i >= q => i - 1,
            _ => i,
        };
        Ok((kind, m.positions().iter().map(|&i| tangent(i)).collect()))
    })
}
