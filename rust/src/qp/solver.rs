//! A Clarabel QP of fixed sparsity, created on the first solve and updated
//! in place afterwards.
//!
//! The problem is Clarabel's standard form with two cones:
//!
//! ```text
//! minimize    ½ zᵀ P z + qᵀ z
//! subject to  A_eq z  = b_eq        (zero cone)
//!             A_in z <= b_in        (nonnegative cone on b_in − A_in z)
//! ```
//!
//! Data updates need presolve off and no dropped structural zeros; both are
//! fixed in [`QpSettings::clarabel`].

use super::pattern::CscPattern;
use crate::error::{FimError, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};

/// The Clarabel options of the SQP subproblems.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings {
    /// Gap, feasibility and KKT-ratio tolerance.
    pub tol: f64,
    /// Interior-point iteration cap.
    pub max_iter: u32,
    /// The solver of the groups whose only inequalities are the input bounds.
    pub solver: QpSolver,
}

/// Which interior-point method solves a group's QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpSolver {
    /// Clarabel on the sparse KKT system (every group).
    #[default]
    Clarabel,
    /// The Riccati-based method of [`super::riccati`] for groups with input
    /// bounds only (Clarabel for groups with keep-out or optional blocks).
    Riccati,
}

impl std::str::FromStr for QpSolver {
    type Err = FimError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "clarabel" => Ok(QpSolver::Clarabel),
            "riccati" => Ok(QpSolver::Riccati),
            _ => Err(FimError::value(
                "qp_solver",
                "'clarabel' or 'riccati'",
                format!("{s:?}"),
            )),
        }
    }
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tol: 1e-6,
            max_iter: 100,
            solver: QpSolver::Clarabel,
        }
    }
}

impl QpSettings {
    /// Clarabel settings: quiet, no presolve, no zero dropping (both would
    /// forbid data updates) and no iterative refinement (about 30% of the
    /// solve on these QPs, without effect at the SQP's tolerances).
    pub fn clarabel(&self) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            iterative_refinement_enable: false,
            max_iter: self.max_iter,
            tol_gap_abs: self.tol,
            tol_gap_rel: self.tol,
            tol_feas: self.tol,
            tol_ktratio: self.tol,
            ..DefaultSettings::default()
        }
    }
}

/// The outcome of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Solved or almost solved, with a finite solution.
    pub ok: bool,
    /// Interior-point iterations.
    pub iterations: u32,
    /// `½ zᵀ P z + qᵀ z` at the solution (NaN unless `ok`).
    pub objective: f64,
}

impl QpOutcome {
    /// The outcome of a QP whose optimum is known to be `z = 0`.
    pub fn zero() -> Self {
        Self {
            status: SolverStatus::Solved,
            ok: true,
            iterations: 0,
            objective: 0.0,
        }
    }
}

/// The values of one QP: CSC values of `P` and `A`, and the vectors `q`, `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct QpValues {
    /// CSC values of the upper triangle of `P`.
    pub p: Vec<f64>,
    /// Linear term.
    pub q: Vec<f64>,
    /// CSC values of `A`.
    pub a: Vec<f64>,
    /// Right-hand side, `b_eq` then `b_in`.
    pub b: Vec<f64>,
}

/// A convex QP of fixed structure solved repeatedly with Clarabel. It owns
/// its value buffers: fill them through [`FixedQp::values_mut`], then call
/// [`FixedQp::solve`].
pub struct FixedQp {
    p: CscPattern,
    a: CscPattern,
    n_eq: usize,
    n_in: usize,
    settings: QpSettings,
    values: QpValues,
    solver: Option<DefaultSolver<f64>>,
}

impl FixedQp {
    /// A QP with `P` (upper triangle) and `A = [A_eq; A_in]` of the given
    /// patterns, `n_eq` equality rows first and then `n_in` inequality rows.
    ///
    /// # Errors
    /// Patterns of mismatched size, or a `P` entry below the diagonal.
    pub fn new(
        p: CscPattern,
        a: CscPattern,
        n_eq: usize,
        n_in: usize,
        settings: QpSettings,
    ) -> Result<Self> {
        if p.m != p.n || a.n != p.n || a.m != n_eq + n_in {
            return Err(FimError::shape(
                "QP patterns",
                format!("P {0}x{0}, A {1}x{0}", p.n, n_eq + n_in),
                format!("P {}x{}, A {}x{}", p.m, p.n, a.m, a.n),
            ));
        }
        for j in 0..p.n {
            if p.rowval[p.colptr[j]..p.colptr[j + 1]]
                .iter()
                .any(|&i| i > j)
            {
                return Err(FimError::value(
                    "P pattern",
                    "the upper triangle (row <= col)",
                    format!("an entry below the diagonal in column {j}"),
                ));
            }
        }
        let values = QpValues {
            p: vec![0.0; p.nnz()],
            q: vec![0.0; p.n],
            a: vec![0.0; a.nnz()],
            b: vec![0.0; a.m],
        };
        Ok(Self {
            p,
            a,
            n_eq,
            n_in,
            settings,
            values,
            solver: None,
        })
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.p.n
    }

    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.a.m
    }

    /// The pattern of `P`.
    pub fn p_pattern(&self) -> &CscPattern {
        &self.p
    }

    /// The pattern of `A`.
    pub fn a_pattern(&self) -> &CscPattern {
        &self.a
    }

    /// Whether the Clarabel solver exists (it is created on the first solve).
    pub fn is_set_up(&self) -> bool {
        self.solver.is_some()
    }

    /// The current values.
    pub fn values(&self) -> &QpValues {
        &self.values
    }

    /// The patterns of `P` and `A` and the value buffers to fill.
    pub fn values_mut(&mut self) -> (&CscPattern, &CscPattern, &mut QpValues) {
        (&self.p, &self.a, &mut self.values)
    }

    /// Solve with the current values. A QP that Clarabel cannot solve is an
    /// outcome with `ok == false`; non-finite data is an error.
    ///
    /// # Errors
    /// Non-finite values, or a setup or data update that Clarabel refuses.
    pub fn solve(&mut self) -> Result<QpOutcome> {
        let v = &self.values;
        for (what, x) in [("P", &v.p), ("q", &v.q), ("A", &v.a), ("b", &v.b)] {
            crate::error::check_finite(&format!("QP data {what}"), x)?;
        }
        let solver = match self.solver.as_mut() {
            Some(s) => {
                s.update_data(&v.p, &v.q, &v.a, &v.b)
                    .map_err(|e| FimError::numerical("Clarabel data update", e))?;
                s
            }
            None => {
                let s = Self::create(&self.p, &self.a, self.n_eq, self.n_in, &self.settings, v)?;
                self.solver.insert(s)
            }
        };
        solver.solve();
        let sol = &solver.solution;
        let ok = matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) && sol.x.iter().all(|v| v.is_finite());
        Ok(QpOutcome {
            status: sol.status,
            ok,
            iterations: sol.iterations,
            objective: if ok { sol.obj_val } else { f64::NAN },
        })
    }

    /// The primal solution of the last solve (zeros before the first).
    pub fn x(&self) -> &[f64] {
        self.solver.as_ref().map_or(&[], |s| &s.solution.x)
    }

    fn create(
        p: &CscPattern,
        a: &CscPattern,
        n_eq: usize,
        n_in: usize,
        settings: &QpSettings,
        v: &QpValues,
    ) -> Result<DefaultSolver<f64>> {
        let csc = |pat: &CscPattern, nz: &[f64]| {
            CscMatrix::new(
                pat.m,
                pat.n,
                pat.colptr.clone(),
                pat.rowval.clone(),
                nz.to_vec(),
            )
        };
        let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(2);
        if n_eq > 0 {
            cones.push(ZeroConeT(n_eq));
        }
        if n_in > 0 {
            cones.push(NonnegativeConeT(n_in));
        }
        DefaultSolver::new(
            &csc(p, &v.p),
            &v.q,
            &csc(a, &v.a),
            &v.b,
            &cones,
            settings.clarabel(),
        )
        .map_err(|e| FimError::numerical("Clarabel setup", e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½(6 z0² + 4 z1²) − z0 − 4 z1  s.t.  z0 − 2 z1 = 0, |z| <= 1
    /// (Clarabel's own QP example): the optimum is z = (3/7, 3/14).
    fn example() -> FixedQp {
        example_tol(QpSettings::default().tol)
    }

    fn example_tol(tol: f64) -> FixedQp {
        let p = CscPattern::from_triplets(2, 2, &[0, 1], &[0, 1]).unwrap();
        let rows = [0, 0, 1, 2, 3, 4];
        let cols = [0, 1, 0, 1, 0, 1];
        let a = CscPattern::from_triplets(5, 2, &rows, &cols).unwrap();
        let settings = QpSettings {
            tol,
            max_iter: 100,
            ..QpSettings::default()
        };
        let mut qp = FixedQp::new(p, a, 1, 4, settings).unwrap();
        set(&mut qp, &[-1.0, -4.0], &[0.0, 1.0, 1.0, 1.0, 1.0]);
        qp
    }

    fn set(qp: &mut FixedQp, q: &[f64], b: &[f64]) {
        let (pp, pa, v) = qp.values_mut();
        let mut w = pp.scatter(&mut v.p);
        [6.0, 4.0].iter().for_each(|&x| w.push(x));
        let mut w = pa.scatter(&mut v.a);
        [1.0, -2.0, 1.0, 1.0, -1.0, -1.0]
            .iter()
            .for_each(|&x| w.push(x));
        v.q.copy_from_slice(q);
        v.b.copy_from_slice(b);
    }

    #[test]
    fn tiny_qp_has_its_known_solution() {
        let mut qp = example();
        let out = qp.solve().unwrap();
        assert!(out.ok, "{:?}", out.status);
        let (z0, z1) = (3.0 / 7.0, 3.0 / 14.0);
        assert!((qp.x()[0] - z0).abs() < 1e-6 && (qp.x()[1] - z1).abs() < 1e-6);
        let obj = 3.0 * z0 * z0 + 2.0 * z1 * z1 - z0 - 4.0 * z1;
        assert!((out.objective - obj).abs() < 1e-6);
    }

    #[test]
    fn updated_solve_equals_fresh_solve() {
        // the updated solver keeps the first data's equilibration: both agree to the
        // tolerance, here tight, and with the optimum z = (-3/14, -3/28)
        let (q2, b2) = ([2.0, -1.0], [0.0, 0.5, 0.5, 0.5, 0.5]);
        let mut qp = example_tol(1e-10);
        qp.solve().unwrap();
        set(&mut qp, &q2, &b2);
        let upd = qp.solve().unwrap();
        let mut fresh = example_tol(1e-10);
        set(&mut fresh, &q2, &b2);
        let new = fresh.solve().unwrap();
        assert!(upd.ok && new.ok);
        assert!((upd.objective - new.objective).abs() < 1e-9);
        assert!((upd.objective + 126.0 / 784.0).abs() < 1e-9);
        let z = [-3.0 / 14.0, -3.0 / 28.0];
        for i in 0..2 {
            assert!((qp.x()[i] - fresh.x()[i]).abs() < 1e-8);
            assert!((qp.x()[i] - z[i]).abs() < 1e-8);
        }
    }

    #[test]
    fn infeasible_qp_is_not_ok() {
        let mut qp = example();
        // z0 <= -1 and z0 >= 1
        set(&mut qp, &[-1.0, -4.0], &[0.0, -1.0, 1.0, -1.0, 1.0]);
        let out = qp.solve().unwrap();
        assert!(!out.ok && out.objective.is_nan(), "{:?}", out.status);
    }

    #[test]
    fn non_finite_data_is_an_error() {
        let mut qp = example();
        qp.values_mut().2.q[0] = f64::NAN;
        assert!(qp.solve().is_err());
    }
}
