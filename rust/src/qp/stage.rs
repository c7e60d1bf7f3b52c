//! All the groups of one NMPC's SQP subproblem, solved in one call.

use super::data::{Patterns, QpData, StageDims};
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
            .map(|(sx, su)| HorizonQp::new(dims, pat, sx, su, settings))
            .collect::<Result<_>>()?;
        Ok(Self { dims, groups })
    }

    /// The stage's dimensions.
    pub fn dims(&self) -> StageDims {
        self.dims
    }

    /// The groups.
    pub fn groups(&self) -> &[HorizonQp] {
        &self.groups
    }

    /// Solve every group with the data of one SQP iteration. Groups are
    /// solved in order; the first failure stops the stage.
    ///
    /// # Errors
    /// Data of the wrong size, non-finite data, or a Clarabel setup/update
    /// failure.
    pub fn solve(&mut self, d: &QpData<'_>) -> Result<StageOutcome> {
        d.check(&self.dims)?;
        let mut du = vec![0.0; self.dims.horizon * self.dims.nu];
        let mut total = StageOutcome {
            du: Vec::new(),
            objective: 0.0,
            iterations: 0,
            ok: true,
            status: SolverStatus::Solved,
        };
        for g in &mut self.groups {
            let QpOutcome {
                status,
                ok,
                iterations,
                objective,
            } = g.solve(d, &mut du)?;
            total.iterations += iterations;
            if !ok {
                du.fill(0.0);
                total.ok = false;
                total.status = status;
                total.objective = f64::NAN;
                break;
            }
            total.objective += objective;
        }
        total.du = du;
        Ok(total)
    }
}
