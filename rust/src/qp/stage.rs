//! All the groups of one NMPC's SQP subproblem, solved in one call.

use super::assembly::{assemble, tracking, Linearization, Objective, QpArrays};
use super::data::{Blocks, Patterns, QpData, StageDims};
use super::horizon::HorizonQp;
use super::solver::{QpOutcome, QpSettings};
use crate::error::{FimError, Result};
use clarabel::solver::SolverStatus;

/// The outcome of one SQP iteration's QPs.
#[derive(Debug, Clone, PartialEq)]
pub struct StageOutcome {
    /// Input steps `δU`, `(N, nu)` row-major (zeros unless `ok`; inputs in
    /// no group stay zero).
    pub du: Vec<f64>,
    /// Sum of the groups' objectives `½ zᵀ P z + qᵀ z` (NaN unless `ok`).
    pub objective: f64,
    /// Interior-point iterations summed over the groups solved.
    pub iterations: u32,
    /// Every group solved.
    pub ok: bool,
    /// `Solved`, or the status of the first group that failed.
    pub status: SolverStatus,
}

/// The decoupled groups of one NMPC, each a [`HorizonQp`] built once.
pub struct QpStage {
    dims: StageDims,
    groups: Vec<HorizonQp>,
    /// The optional blocks of every group.
    blocks: Blocks,
    /// The objective the stage assembles its data from, if set.
    objective: Option<Objective>,
    arrays: QpArrays,
    /// Solve the groups on two threads (when there are at least two).
    parallel: bool,
}

impl QpStage {
    /// The groups `(sx, su)` of a stage of size `dims` and structure `pat`.
    ///
    /// # Errors
    /// Bad patterns or indices, or an input index in two groups.
    pub fn new(
        dims: StageDims,
        pat: &Patterns,
        groups: &[(Vec<usize>, Vec<usize>)],
        settings: QpSettings,
    ) -> Result<Self> {
        Self::with_blocks(dims, pat, groups, settings, Blocks::default())
    }

    /// As [`QpStage::new`], with the optional `blocks` in every group.
    ///
    /// # Errors
    /// As [`QpStage::new`], or a bad soft index.
    pub fn with_blocks(
        dims: StageDims,
        pat: &Patterns,
        groups: &[(Vec<usize>, Vec<usize>)],
        settings: QpSettings,
        blocks: Blocks,
    ) -> Result<Self> {
        blocks.check(&dims)?;
        let mut seen = vec![false; dims.nu];
        for (_, su) in groups {
            for &j in su {
                if j < dims.nu && std::mem::replace(&mut seen[j], true) {
                    return Err(FimError::value(
                        "groups",
                        "each input index in at most one group",
                        format!("input {j} twice"),
                    ));
                }
            }
        }
        let groups = groups
            .iter()
            .map(|(sx, su)| HorizonQp::with_blocks(dims, pat, sx, su, settings, &blocks))
            .collect::<Result<_>>()?;
        Ok(Self {
            dims,
            groups,
            blocks,
            objective: None,
            arrays: QpArrays::default(),
            parallel: true,
        })
    }

    /// The stage's dimensions.
    pub fn dims(&self) -> StageDims {
        self.dims
    }

    /// The groups.
    pub fn groups(&self) -> &[HorizonQp] {
        &self.groups
    }

    /// The optional blocks of every group.
    pub fn blocks(&self) -> &Blocks {
        &self.blocks
    }

    /// The stage assembles its own data only without optional blocks.
    fn check_assembly(&self) -> Result<()> {
        if self.blocks.is_empty() {
            Ok(())
        } else {
            Err(FimError::value(
                "QpStage",
                "no lift, rate or soft blocks (the assembly does not build them)",
                format!("{:?}", self.blocks),
            ))
        }
    }

    /// Set the objective that [`QpStage::assemble`] uses.
    ///
    /// # Errors
    /// Sizes that do not match the stage.
    pub fn set_objective(&mut self, obj: Objective) -> Result<()> {
        self.check_assembly()?;
        obj.check(&self.dims)?;
        self.objective = Some(obj);
        self.arrays = QpArrays::new(&self.dims);
        Ok(())
    }

    /// Whether an objective is set.
    pub fn has_objective(&self) -> bool {
        self.objective.is_some()
    }

    /// The objective of [`QpStage::assemble`], if set.
    pub fn objective(&self) -> Option<&Objective> {
        self.objective.as_ref()
    }

    /// Solve the groups on two threads (`true`, the default) or in turn.
    /// The results are the same: each group is its own QP.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// Whether the groups are solved on two threads.
    pub fn parallel(&self) -> bool {
        self.parallel
    }

    /// The tracking cost of the objective at states `x` (`(N+1, nx)`) and
    /// inputs `u` (`(N, nu)`), see [`super::assembly::tracking`].
    ///
    /// # Errors
    /// No objective set, or arrays of the wrong length.
    pub fn tracking(&self, x: &[f64], u: &[f64]) -> Result<f64> {
        let Some(obj) = &self.objective else {
            return Err(no_objective());
        };
        tracking(obj, &self.dims, x, u)
    }

    /// Assemble the stage's own data at the iterate `lin`.
    ///
    /// # Errors
    /// No objective set, or arrays of the wrong length.
    pub fn assemble(&mut self, lin: &Linearization<'_>) -> Result<()> {
        self.check_assembly()?;
        let Some(obj) = &self.objective else {
            return Err(no_objective());
        };
        assemble(obj, &self.dims, lin, &mut self.arrays)
    }

    /// The data of the last [`QpStage::assemble`].
    pub fn arrays(&self) -> &QpArrays {
        &self.arrays
    }

    /// Solve every group with the data of the last [`QpStage::assemble`].
    ///
    /// # Errors
    /// As [`QpStage::solve`].
    pub fn solve_assembled(&mut self) -> Result<StageOutcome> {
        self.check_assembly()?;
        if self.objective.is_none() {
            return Err(no_objective());
        }
        let arrays = std::mem::take(&mut self.arrays);
        let out = self.solve(&arrays.data());
        self.arrays = arrays;
        out
    }

    /// Solve every group with the data of one SQP iteration: on two threads
    /// when [`QpStage::parallel`] (the groups split by size), else in turn.
    /// The outcome is that of the groups in order: the status of the first
    /// that failed, the iterations of all.
    ///
    /// # Errors
    /// Data of the wrong size, non-finite data, or a Clarabel setup/update
    /// failure.
    pub fn solve(&mut self, d: &QpData<'_>) -> Result<StageOutcome> {
        d.check(&self.dims)?;
        d.blocks.check(&self.dims, &self.blocks)?;
        let len = self.dims.horizon * self.dims.nu;
        let bins = self.bins();
        let (mut first, mut second): (Vec<_>, Vec<_>) = self
            .groups
            .iter_mut()
            .zip(&bins)
            .map(|(g, &b)| (b, g))
            .partition(|(b, _)| *b == 0);
        let run = |gs: &mut Vec<(usize, &mut HorizonQp)>| {
            let mut du = vec![0.0; len];
            let outs: Vec<_> = gs.iter_mut().map(|(_, g)| g.solve(d, &mut du)).collect();
            (outs, du)
        };
        let ((mut o1, mut du), (mut o2, du2)) = if second.is_empty() {
            (run(&mut first), (Vec::new(), Vec::new()))
        } else {
            std::thread::scope(|s| {
                let other = s.spawn(|| run(&mut second));
                let mine = run(&mut first);
                (mine, other.join().expect("a QP group's thread panicked"))
            })
        };
        drop((first, second));
        let nu = self.dims.nu;
        let mut outcomes = Vec::with_capacity(bins.len());
        for (g, &b) in self.groups.iter().zip(&bins) {
            if b == 1 {
                for k in 0..self.dims.horizon {
                    g.su()
                        .iter()
                        .for_each(|&c| du[k * nu + c] = du2[k * nu + c]);
                }
            }
            outcomes.push(if b == 0 { o1.remove(0) } else { o2.remove(0) });
        }
        combine(outcomes, du)
    }

    /// The thread (0 or 1) of each group: greedy by number of variables,
    /// largest first, onto the lighter thread; all on 0 unless parallel.
    fn bins(&self) -> Vec<usize> {
        let mut bins = vec![0; self.groups.len()];
        if !self.parallel || self.groups.len() < 2 {
            return bins;
        }
        let mut order: Vec<usize> = (0..self.groups.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(self.groups[i].n_variables()));
        let mut load = [0usize; 2];
        for i in order {
            let b = usize::from(load[1] < load[0]);
            bins[i] = b;
            load[b] += self.groups[i].n_variables();
        }
        bins
    }
}

/// The error of a stage used before [`QpStage::set_objective`].
fn no_objective() -> FimError {
    FimError::value("QpStage", "an objective (set_objective)", "none")
}

/// The stage's outcome from its groups' outcomes, in group order.
fn combine(outcomes: Vec<Result<QpOutcome>>, mut du: Vec<f64>) -> Result<StageOutcome> {
    let mut total = StageOutcome {
        du: Vec::new(),
        objective: 0.0,
        iterations: 0,
        ok: true,
        status: SolverStatus::Solved,
    };
    for out in outcomes {
        let QpOutcome {
            status,
            ok,
            iterations,
            objective,
        } = out?;
        total.iterations += iterations;
        if total.ok && !ok {
            total.ok = false;
            total.status = status;
            total.objective = f64::NAN;
        }
        total.objective += objective;
    }
    if !total.ok {
        du.fill(0.0);
    }
    total.du = du;
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::BlockData;

    /// Two decoupled scalar integrators `δx_{k+1} = δx_k + δu_k` over N = 2,
    /// cost `Σ ½·2 δx² − 2 δx + ½·2 δu²` on the first, zero data on the second.
    fn stage() -> QpStage {
        stage_with(Blocks::default())
    }

    fn stage_with(blocks: Blocks) -> QpStage {
        let dims = StageDims {
            horizon: 2,
            ne: 2,
            nu: 2,
            n_keep_out: 0,
        };
        let eye = vec![true, false, false, true];
        let pat = Patterns {
            hx: eye.clone(),
            hu: eye.clone(),
            a: eye.clone(),
            b: eye,
            pos: vec![],
        };
        let groups = [(vec![0], vec![0]), (vec![1], vec![1])];
        let settings = QpSettings {
            tol: 1e-10,
            max_iter: 100,
            ..QpSettings::default()
        };
        QpStage::with_blocks(dims, &pat, &groups, settings, blocks).unwrap()
    }

    #[test]
    fn decoupled_integrators_have_their_known_steps() {
        let diag = [2.0, 0.0, 0.0, 2.0];
        let stack = [diag, diag].concat();
        let eye2 = [1.0, 0.0, 0.0, 1.0];
        let eyes = [eye2, eye2].concat();
        let data = QpData {
            hx: &stack,
            h: &[-2.0, 0.0, -2.0, 0.0],
            hu: &diag,
            g: &[0.0; 4],
            at: &eyes,
            bt: &eyes,
            lo: &[-1.0; 4],
            hi: &[1.0; 4],
            ko_normals: &[],
            ko_rhs: &[],
            blocks: BlockData::default(),
        };
        // x1 = u0, x2 = u0 + u1: J = x1² − 2 x1 + x2² − 2 x2 + u0² + u1² is stationary
        // where 6 u0 + 2 u1 = 4 and 2 u0 + 4 u1 = 2 (inside the bounds)
        let (u0, u1) = (0.6, 0.2);
        let mut s = stage();
        let out = s.solve(&data).unwrap();
        assert!(out.ok, "{:?}", out.status);
        assert!((out.du[0] - u0).abs() < 1e-7 && (out.du[2] - u1).abs() < 1e-7);
        // the second group has q = 0 and b >= 0: exactly zero, no iterations spent
        assert_eq!((out.du[1], out.du[3]), (0.0, 0.0));
        let j = |a: f64, b: f64| a * a - 2.0 * a + (a + b).powi(2) - 2.0 * (a + b) + a * a + b * b;
        assert!((out.objective - j(u0, u1)).abs() < 1e-8);
        // a shorter vector is a shape error, not a panic
        let short = QpData {
            g: &[0.0; 3],
            ..data
        };
        assert!(s.solve(&short).is_err());
    }

    /// The data of [`decoupled_integrators_have_their_known_steps`].
    fn data<'a>(stack: &'a [f64], eyes: &'a [f64], diag: &'a [f64]) -> QpData<'a> {
        QpData {
            hx: stack,
            h: &[-2.0, 0.0, -2.0, 0.0],
            hu: diag,
            g: &[0.0; 4],
            at: eyes,
            bt: eyes,
            lo: &[-1.0; 4],
            hi: &[1.0; 4],
            ko_normals: &[],
            ko_rhs: &[],
            blocks: BlockData::default(),
        }
    }

    #[test]
    fn blocks_give_their_known_steps() {
        let diag = [2.0, 0.0, 0.0, 2.0];
        let stack = [diag, diag].concat();
        let eye2 = [1.0, 0.0, 0.0, 1.0];
        let eyes = [eye2, eye2].concat();
        let base = data(&stack, &eyes, &diag);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-7;
        // |δu_0| <= 0.5 binds: then 4 u1 = 1 (the rate u1 − u0 = −0.25 is inside)
        let rate = Blocks {
            rate_limits: true,
            ..Blocks::default()
        };
        let mut s = stage_with(rate);
        let d = QpData {
            blocks: BlockData {
                rate_lo: &[-0.5; 4],
                rate_hi: &[0.5; 4],
                ..BlockData::default()
            },
            ..base
        };
        let out = s.solve(&d).unwrap();
        assert!(out.ok && close(out.du[0], 0.5) && close(out.du[2], 0.25));
        assert!(s.solve(&base).is_err(), "rate bounds are required");
        // δx <= 0.3 with an exact penalty: both stages bind, u = (0.3, 0)
        let soft = Blocks {
            soft: vec![0],
            ..Blocks::default()
        };
        let mut s = stage_with(soft);
        assert_eq!(s.groups()[0].n_soft(), 1);
        assert_eq!(s.groups()[1].n_soft(), 0);
        let d = QpData {
            blocks: BlockData {
                soft_lo: &[-9.0; 4],
                soft_hi: &[0.3; 4],
                soft_weight: &[10.0, 0.0],
                ..BlockData::default()
            },
            ..base
        };
        let out = s.solve(&d).unwrap();
        assert!(out.ok && close(out.du[0], 0.3) && close(out.du[2], 0.0));
        // a rank-1 lift of δu_0 + δu_1 (L = 1 on input 0) adds ½ (u0 + u1)²:
        // 7 u0 + 3 u1 = 4 and 3 u0 + 5 u1 = 2
        let lift = Blocks {
            lift_rank: 1,
            ..Blocks::default()
        };
        let mut s = stage_with(lift);
        let d = QpData {
            blocks: BlockData {
                lift: &[1.0, 0.0, 1.0, 0.0],
                ..BlockData::default()
            },
            ..base
        };
        let out = s.solve(&d).unwrap();
        let (u0, u1) = (14.0 / 26.0, 2.0 / 26.0);
        assert!(
            out.ok && close(out.du[0], u0) && close(out.du[2], u1),
            "{:?}",
            out.du
        );
        // without the lift's data L = 0: the base steps
        let out = s.solve(&base).unwrap();
        assert!(out.ok && close(out.du[0], 0.6) && close(out.du[2], 0.2));
        // a stage with blocks does not assemble
        assert!(s.solve_assembled().is_err());
    }
}
