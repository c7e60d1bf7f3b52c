"""A Clarabel QP whose sparsity is fixed, built once and updated in place.

The problem is Clarabel's standard form restricted to two cones::

    minimize    ½ zᵀ P z + qᵀ z
    subject to  A_eq z  = b_eq          (ZeroCone)
                A_in z <= b_in          (NonnegativeCone on b_in − A_in z)

The caller describes ``P`` (upper triangle) and ``A`` once as coordinate triplets
(row and column indices, without duplicates) and afterwards passes only the values, in
the same triplet order. :class:`SparseQP` keeps the permutation from triplets to CSC
storage, creates the Clarabel solver on the first solve (so that its equilibration is
computed on real data), and on later solves calls ``solver.update(P=, q=, A=, b=)``
with value vectors only. Data updates need ``presolve_enable = False`` and finite
bounds (presolve would drop rows with infinite bounds and change the structure).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse

__all__ = ["QPResult", "SparseQP", "SOLVED"]

#: Clarabel statuses whose solution is used.
SOLVED = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)


@dataclass
class QPResult:
    """Outcome of one QP solve.

    Attributes
    ----------
    z : ndarray or None
        Primal solution (``None`` unless ``ok``).
    status : clarabel.SolverStatus
    ok : bool
        ``status`` is ``Solved`` or ``AlmostSolved`` and ``z`` is finite.
    iterations : int
        Interior-point iterations.
    solve_time : float
        Wall time of ``update`` + ``solve`` (s).
    objective : float
        ``½ zᵀ P z + qᵀ z`` at the solution (NaN unless ``ok``).
    """

    z: np.ndarray | None
    status: clarabel.SolverStatus
    ok: bool
    iterations: int
    solve_time: float
    objective: float = float("nan")


def _csc_pattern(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
    """CSC indices of a triplet pattern and the permutation ``data = values[perm]``."""
    ident = np.arange(1, rows.size + 1, dtype=float)
    m = sparse.coo_matrix((ident, (rows, cols)), shape=shape).tocsc()
    m.sort_indices()
    perm = m.data.astype(np.int64) - 1
    if perm.size != rows.size or np.unique(perm).size != perm.size:
        raise ValueError("SparseQP: duplicate triplets in the pattern")
    return m.indptr.copy(), m.indices.copy(), perm


class SparseQP:
    """A convex QP of fixed structure solved repeatedly with Clarabel.

    Parameters
    ----------
    n : int
        Number of variables.
    P_rows, P_cols : ndarray of int
        Triplet pattern of the upper triangle of ``P`` (``row <= col``).
    A_rows, A_cols : ndarray of int
        Triplet pattern of ``A = [A_eq; A_in]``.
    n_eq, n_in : int
        Numbers of equality and inequality rows (equalities first).
    tol : float, optional
        Clarabel's gap and feasibility tolerances.
    max_iter : int, optional
        Clarabel's iteration cap.
    """

    def __init__(
        self,
        n: int,
        P_rows: np.ndarray,
        P_cols: np.ndarray,
        A_rows: np.ndarray,
        A_cols: np.ndarray,
        n_eq: int,
        n_in: int,
        *,
        tol: float = 1e-6,
        max_iter: int = 100,
    ) -> None:
        if np.any(np.asarray(P_rows) > np.asarray(P_cols)):
            raise ValueError("SparseQP: P pattern must be upper triangular (row <= col)")
        self.n, self.n_eq, self.n_in = n, n_eq, n_in
        m = n_eq + n_in
        self._P_ptr, self._P_idx, self._P_perm = _csc_pattern(
            np.asarray(P_rows), np.asarray(P_cols), (n, n)
        )
        self._A_ptr, self._A_idx, self._A_perm = _csc_pattern(
            np.asarray(A_rows), np.asarray(A_cols), (m, n)
        )
        self._shape_A = (m, n)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False
        settings.input_sparse_dropzeros = False
        settings.chordal_decomposition_enable = False
        # Iterative refinement costs ~30% of the solve on these QPs and changes nothing at
        # the SQP's tolerances (measured in benches/bench_nmpc.py).
        settings.iterative_refinement_enable = False
        settings.max_iter = max_iter
        for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio"):
            setattr(settings, name, tol)
        self.settings = settings
        self._solver: clarabel.DefaultSolver | None = None
        self.solves = 0

    def solve(
        self,
        P_values: np.ndarray,
        q: np.ndarray,
        A_values: np.ndarray,
        b: np.ndarray,
    ) -> QPResult:
        """Solve with new values (triplet order) for ``P``, ``A`` and vectors ``q``, ``b``.

        ``b`` holds ``b_eq`` then ``b_in`` and must be finite.
        """
        t0 = time.perf_counter()
        Pd = np.ascontiguousarray(P_values[self._P_perm], dtype=float)
        Ad = np.ascontiguousarray(A_values[self._A_perm], dtype=float)
        q = np.ascontiguousarray(q, dtype=float)
        b = np.ascontiguousarray(b, dtype=float)
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(q))):
            raise ValueError("SparseQP: q and b must be finite")
        if self._solver is None:
            P = sparse.csc_matrix((Pd, self._P_idx, self._P_ptr), shape=(self.n, self.n))
            A = sparse.csc_matrix((Ad, self._A_idx, self._A_ptr), shape=self._shape_A)
            cones = []
            if self.n_eq:
                cones.append(clarabel.ZeroConeT(self.n_eq))
            if self.n_in:
                cones.append(clarabel.NonnegativeConeT(self.n_in))
            self._solver = clarabel.DefaultSolver(P, q, A, b, cones, self.settings)
        else:
            self._solver.update(P=Pd, q=q, A=Ad, b=b)
        sol = self._solver.solve()
        self.solves += 1
        status = sol.status
        z = np.asarray(sol.x)
        ok = status in SOLVED and z.shape == (self.n,) and bool(np.all(np.isfinite(z)))
        return QPResult(
            z=z if ok else None,
            status=status,
            ok=ok,
            iterations=int(sol.iterations),
            solve_time=time.perf_counter() - t0,
            objective=float(sol.obj_val) if ok else float("nan"),
        )


class HorizonQP:
    """The SQP subproblem of one decoupled group of error states and inputs.

    Variables ``z = [δu_0, δx_1, δu_1, δx_2, …, δu_{N-1}, δx_N]`` (stage-interleaved,
    ``δx_0 = 0``), restricted to the group's error-state indices ``sx`` and input indices
    ``su``::

        minimize   Σ_k ½ δx_kᵀ H_k δx_k + h_kᵀ δx_k + ½ δu_kᵀ H_u δu_k + g_kᵀ δu_k
        subject to δx_{k+1} = Ã_k δx_k + B̃_k δu_k
                   lo_k <= δu_k <= hi_k
                   −n_{s,k}ᵀ δr_k <= d_{s,k}        (linearized keep-out s, k = 1..N)

    The sparsity of ``H_k``, ``H_u``, ``Ã_k`` and ``B̃_k`` is given once as boolean
    patterns; :meth:`solve` takes the full stacked arrays and picks the group's entries.

    Parameters
    ----------
    N : int
        Horizon.
    sx, su : ndarray of int
        The group's error-state and input indices.
    Hx_pat, Hu_pat, A_pat, B_pat : ndarray of bool
        Patterns of the stage Hessians (``ne x ne``, ``nu x nu``) and of ``Ã``, ``B̃``.
    pos : ndarray of int
        Error-state indices of the position (the keep-out rows use them).
    n_keep_out : int
        Number of keep-out spheres (0 if the group has no position states).
    tol, max_iter :
        Clarabel settings.
    """

    def __init__(
        self,
        N: int,
        sx: np.ndarray,
        su: np.ndarray,
        Hx_pat: np.ndarray,
        Hu_pat: np.ndarray,
        A_pat: np.ndarray,
        B_pat: np.ndarray,
        pos: np.ndarray,
        n_keep_out: int,
        *,
        tol: float = 1e-6,
        max_iter: int = 100,
        lift_rank: int = 0,
        rate_limits: bool = False,
        soft: np.ndarray | None = None,
    ) -> None:
        self.N, self.sx, self.su = N, np.asarray(sx), np.asarray(su)
        ns, ni = self.sx.size, self.su.size
        nb = ns + ni
        self.nb, self.ns, self.ni = nb, ns, ni
        self.lift_rank = r = int(lift_rank)
        # soft-bounded error states of this group (local indices) and their slacks
        soft = np.array([], dtype=int) if soft is None else np.asarray(soft, dtype=int)
        self._soft_local = np.flatnonzero(np.isin(self.sx, soft))
        self._soft_global = self.sx[self._soft_local]
        nsb = self._soft_local.size
        self.rate_limits = bool(rate_limits)
        n = N * nb + r + N * nsb
        k = np.arange(N)

        def sub(pat, r_idx, c_idx, upper=False):
            p = pat[np.ix_(r_idx, c_idx)]
            if upper:
                p = np.triu(p)
            r, c = np.nonzero(p)
            return r, c, r_idx[r], c_idx[c]

        xoff = k * nb + ni  # δx_{k+1}
        uoff = k * nb  # δu_k
        # P: H_k on δx_{k+1} (k = 0..N-1 ↔ stage 1..N), H_u on δu_k
        hr, hc, self._hr, self._hc = sub(
            Hx_pat | np.eye(len(Hx_pat), dtype=bool), self.sx, self.sx, upper=True
        )
        ur, uc, self._ur, self._uc = sub(
            Hu_pat | np.eye(len(Hu_pat), dtype=bool), self.su, self.su, upper=True
        )
        wcol = N * nb + np.arange(r)  # the lifted variables w = Lᵀ δU
        P_rows = np.concatenate([(xoff[:, None] + hr).ravel(), (uoff[:, None] + ur).ravel(), wcol])
        P_cols = np.concatenate([(xoff[:, None] + hc).ravel(), (uoff[:, None] + uc).ravel(), wcol])
        # A: dynamics rows (ns per stage), then box rows, then keep-out rows
        ar, ac, self._ar, self._ac = sub(A_pat, self.sx, self.sx)
        br, bc, self._br, self._bc = sub(B_pat, self.sx, self.su)
        row = k * ns
        eye = np.arange(ns)
        rows = [
            (row[:, None] + eye).ravel(),
            (row[1:, None] + ar).ravel(),
            (row[:, None] + br).ravel(),
        ]
        cols = [
            (xoff[:, None] + eye).ravel(),
            (xoff[:-1, None] + ac).ravel(),
            (uoff[:, None] + bc).ravel(),
        ]
        ucols = (uoff[:, None] + np.arange(ni)).ravel()
        # lifted rows w_j − Σ L_ij δu_i = 0 (after the dynamics rows)
        rows += [N * ns + np.arange(r), np.repeat(N * ns + np.arange(r), N * ni)]
        cols += [wcol, np.tile(ucols, r)]
        n_eq = N * ns + r
        ub = n_eq + np.arange(N * ni)
        rows += [ub, ub + N * ni]
        cols += [ucols, ucols]
        self._pos_local = np.flatnonzero(np.isin(self.sx, pos))
        self.n_keep_out = n_keep_out if self._pos_local.size else 0
        ko0 = n_eq + 2 * N * ni
        for s in range(self.n_keep_out):
            rk = ko0 + s * N + k
            rows.append(np.repeat(rk, self._pos_local.size))
            cols.append((xoff[:, None] + self._pos_local).ravel())
        n_in = 2 * N * ni + self.n_keep_out * N
        if self.rate_limits:
            # ±(δu_k − δu_{k−1}) <= rhs, k = 0..N−1 (no δu_{−1})
            for sign in (0, 1):
                r0 = n_eq + n_in + sign * N * ni
                rk = r0 + np.arange(N * ni)
                rows += [rk, rk[ni:]]
                cols += [ucols, ucols[:-ni]]
            n_in += 2 * N * ni
        if nsb:
            # δx_{k,j} − s_{k,j} <= hi, −δx_{k,j} − s_{k,j} <= −lo, −s_{k,j} <= 0
            scol = N * nb + r + np.arange(N * nsb)
            xcols = (xoff[:, None] + self._soft_local).ravel()
            for block in range(3):
                rk = n_eq + n_in + block * N * nsb + np.arange(N * nsb)
                if block < 2:
                    rows.append(rk)
                    cols.append(xcols)
                rows.append(rk)
                cols.append(scol)
            n_in += 3 * N * nsb
        self.n_soft = nsb
        self.qp = SparseQP(
            n,
            P_rows,
            P_cols,
            np.concatenate(rows),
            np.concatenate(cols),
            n_eq,
            n_in,
            tol=tol,
            max_iter=max_iter,
        )
        self._box_vals = np.concatenate([np.ones(N * ni), -np.ones(N * ni)])
        self._eye_vals = np.ones(N * ns)
        self._b_eq = np.zeros(n_eq)
        self._w_vals = np.ones(r)
        self._rate_vals = np.concatenate(
            [np.ones(N * ni), -np.ones((N - 1) * ni), -np.ones(N * ni), np.ones((N - 1) * ni)]
        )
        ones = np.ones(N * nsb)
        self._soft_vals = np.concatenate([ones, -ones, -ones, -ones, -ones])

    def solve(
        self,
        H: np.ndarray,
        h: np.ndarray,
        Hu: np.ndarray,
        g: np.ndarray,
        At: np.ndarray,
        Bt: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        ko_normals: np.ndarray | None = None,
        ko_rhs: np.ndarray | None = None,
        lift: np.ndarray | None = None,
        rate_lo: np.ndarray | None = None,
        rate_hi: np.ndarray | None = None,
        soft_lo: np.ndarray | None = None,
        soft_hi: np.ndarray | None = None,
        soft_weight: np.ndarray | None = None,
    ) -> tuple[QPResult, np.ndarray | None]:
        """Solve for the group's input steps.

        Parameters
        ----------
        H : ndarray (N, ne, ne)
            Stage Hessians of ``δx_1..δx_N``.
        h : ndarray (N, ne)
            Their linear terms.
        Hu : ndarray (nu, nu)
            Input Hessian (the same at every stage).
        g : ndarray (N, nu)
            Input linear terms.
        At, Bt : ndarray (N, ne, ne), (N, ne, nu)
            Error-state dynamics.
        lo, hi : ndarray (N, nu)
            Bounds of ``δu`` (finite).
        ko_normals : ndarray (S, N, ne) or None
            Keep-out normals ``n_{s,k}`` (only their position entries are used).
        ko_rhs : ndarray (S, N) or None
            ``d_{s,k}``.
        lift : ndarray (N, nu, r) or None
            A low-rank input Hessian ``L Lᵀ`` (with ``lift_rank = r``), lifted as
            ``w = Lᵀ δU`` with cost ``½ |w|²`` so that the QP stays sparse.
        rate_lo, rate_hi : ndarray (N, nu) or None
            Bounds of ``δu_k − δu_{k−1}`` (``δu_{−1} = 0``), with ``rate_limits``.
        soft_lo, soft_hi : ndarray (N, ne) or None
            Soft bounds of ``δx_k`` (only the ``soft`` entries are used): each excess is
            a slack ``s >= 0`` with the linear cost ``soft_weight`` (exact penalty).
        soft_weight : ndarray (ne,) or None
            Penalty per soft-bounded error state.

        Returns
        -------
        result : QPResult
        du : ndarray (N, ni) or None
            The group's input steps (``None`` when the QP failed).
        """
        P_values = np.concatenate(
            [
                H[:, self._hr, self._hc].ravel(),
                np.tile(Hu[self._ur, self._uc], self.N),
                self._w_vals,
            ]
        )
        q = np.zeros(self.qp.n)
        qs = q[: self.N * self.nb].reshape(self.N, self.nb)
        qs[:, : self.ni] = g[:, self.su]
        qs[:, self.ni :] = h[:, self.sx]
        A_values = [
            self._eye_vals,
            -At[1:, self._ar, self._ac].ravel(),
            -Bt[:, self._br, self._bc].ravel(),
        ]
        if self.lift_rank:
            L = np.zeros((self.N, self.ni, self.lift_rank)) if lift is None else lift[:, self.su]
            A_values += [self._w_vals, -L.reshape(-1, self.lift_rank).T.ravel()]
        A_values.append(self._box_vals)
        b = [self._b_eq, hi[:, self.su].ravel(), -lo[:, self.su].ravel()]
        if self.n_keep_out:
            A_values.append(-ko_normals[:, :, self.sx[self._pos_local]].ravel())
            b.append(ko_rhs.ravel())
        if self.rate_limits:
            A_values.append(self._rate_vals)
            b += [rate_hi[:, self.su].ravel(), -rate_lo[:, self.su].ravel()]
        if self.n_soft:
            sg = self._soft_global
            A_values.append(self._soft_vals)
            b += [soft_hi[:, sg].ravel(), -soft_lo[:, sg].ravel(), np.zeros(self.N * self.n_soft)]
            q[self.N * self.nb + self.lift_rank :] = np.tile(soft_weight[sg], self.N)
        if not q.any() and all(np.all(bi >= 0.0) for bi in b[1:]):
            # z = 0 is feasible and P is PSD: 0 is optimal (an axis nothing drives stays
            # exactly at zero instead of at an interior-point approximation of it)
            zero = QPResult(np.zeros(self.qp.n), clarabel.SolverStatus.Solved, True, 0, 0.0, 0.0)
            return zero, np.zeros((self.N, self.ni))
        res = self.qp.solve(P_values, q, np.concatenate(A_values), np.concatenate(b))
        if not res.ok:
            return res, None
        return res, res.z[: self.N * self.nb].reshape(self.N, self.nb)[:, : self.ni]
