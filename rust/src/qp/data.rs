//! Dimensions, sparsity patterns and per-iteration data of the SQP subproblem.

use crate::error::{FimError, Result};

/// Sizes shared by every group of one NMPC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageDims {
    /// Horizon `N` (number of intervals).
    pub horizon: usize,
    /// Error-state dimension `ne`.
    pub ne: usize,
    /// Input dimension `nu`.
    pub nu: usize,
    /// Number of keep-out spheres `S`.
    pub n_keep_out: usize,
}

/// Structural patterns (row-major booleans) shared by every group.
#[derive(Debug, Clone, PartialEq)]
pub struct Patterns {
    /// Stage Hessian of the error state, `ne x ne`.
    pub hx: Vec<bool>,
    /// Input Hessian, `nu x nu`.
    pub hu: Vec<bool>,
    /// Error-state dynamics `Ã`, `ne x ne`.
    pub a: Vec<bool>,
    /// Input matrix `B̃`, `ne x nu`.
    pub b: Vec<bool>,
    /// Error-state indices of the position (used by the keep-out rows).
    pub pos: Vec<usize>,
}

impl Patterns {
    /// Check the pattern sizes and the position indices against `dims`.
    ///
    /// # Errors
    /// A pattern of the wrong size or a position index outside `0..ne`.
    pub fn check(&self, dims: &StageDims) -> Result<()> {
        let (ne, nu) = (dims.ne, dims.nu);
        for (what, len, want, shape) in [
            ("Hx_pat", self.hx.len(), ne * ne, (ne, ne)),
            ("Hu_pat", self.hu.len(), nu * nu, (nu, nu)),
            ("A_pat", self.a.len(), ne * ne, (ne, ne)),
            ("B_pat", self.b.len(), ne * nu, (ne, nu)),
        ] {
            if len != want {
                return Err(FimError::shape(
                    what,
                    format!("{}x{} entries", shape.0, shape.1),
                    format!("{len} entries"),
                ));
            }
        }
        check_indices("pos", &self.pos, ne)
    }
}

/// The optional blocks appended after the base variables and rows of every
/// group (the base layout is unchanged when they are off):
///
/// * `lift_rank = r`: variables `w` (after the stage variables) with `P = I`
///   and equality rows `w_j − Σ_{k,i} L[k, i, j] δu_{k,i} = 0` after the
///   dynamics rows;
/// * `rate_limits`: rows `±(δu_k − δu_{k−1}) <= ±bound` after the keep-out
///   rows (no `δu_{−1}` term at `k = 0`);
/// * `soft`: error-state indices with soft bounds: slacks `s >= 0` (after
///   `w`) with a linear cost and rows `δx − s <= hi`, `−δx − s <= −lo`,
///   `−s <= 0` after the rate rows.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Blocks {
    /// Rank `r` of the lifted input Hessian `L Lᵀ` (0: none).
    pub lift_rank: usize,
    /// Rows bounding the input rates.
    pub rate_limits: bool,
    /// Soft-bounded error-state indices (empty: none).
    pub soft: Vec<usize>,
}

impl Blocks {
    /// No optional block.
    pub fn is_empty(&self) -> bool {
        self.lift_rank == 0 && !self.rate_limits && self.soft.is_empty()
    }

    /// Check the soft indices against `dims`.
    ///
    /// # Errors
    /// A soft index outside `0..ne` or repeated.
    pub fn check(&self, dims: &StageDims) -> Result<()> {
        check_indices("soft", &self.soft, dims.ne)
    }
}

/// Check that `idx` holds distinct indices below `n`.
pub fn check_indices(what: &str, idx: &[usize], n: usize) -> Result<()> {
    for (k, &i) in idx.iter().enumerate() {
        if i >= n || idx[..k].contains(&i) {
            return Err(FimError::value(
                what,
                format!("distinct indices in 0..{n}"),
                format!("{idx:?}"),
            ));
        }
    }
    Ok(())
}

/// The stacked arrays of one SQP iteration (row-major, C order), for every
/// group at once; the groups pick their own entries.
#[derive(Debug, Clone, Copy)]
pub struct QpData<'a> {
    /// Stage Hessians of `δx_1..δx_N`, `(N, ne, ne)`.
    pub hx: &'a [f64],
    /// Their linear terms, `(N, ne)`.
    pub h: &'a [f64],
    /// Input Hessian (the same at every stage), `(nu, nu)`.
    pub hu: &'a [f64],
    /// Input linear terms, `(N, nu)`.
    pub g: &'a [f64],
    /// Error-state dynamics `Ã_k`, `(N, ne, ne)`.
    pub at: &'a [f64],
    /// Input matrices `B̃_k`, `(N, ne, nu)`.
    pub bt: &'a [f64],
    /// Lower bounds of `δu`, `(N, nu)`.
    pub lo: &'a [f64],
    /// Upper bounds of `δu`, `(N, nu)`.
    pub hi: &'a [f64],
    /// Keep-out normals `n_{s,k}`, `(S, N, ne)` (empty when `S = 0`).
    pub ko_normals: &'a [f64],
    /// Keep-out offsets `d_{s,k}`, `(S, N)` (empty when `S = 0`).
    pub ko_rhs: &'a [f64],
    /// Data of the optional [`Blocks`].
    pub blocks: BlockData<'a>,
}

/// The data of the optional [`Blocks`] (row-major; empty when unused).
#[derive(Debug, Clone, Copy, Default)]
pub struct BlockData<'a> {
    /// Factor `L` of the lifted input Hessian, `(N, nu, r)` (empty: zeros).
    pub lift: &'a [f64],
    /// Lower bounds of `δu_k − δu_{k−1}`, `(N, nu)`.
    pub rate_lo: &'a [f64],
    /// Upper bounds of `δu_k − δu_{k−1}`, `(N, nu)`.
    pub rate_hi: &'a [f64],
    /// Soft lower bounds of `δx_k`, `(N, ne)`.
    pub soft_lo: &'a [f64],
    /// Soft upper bounds of `δx_k`, `(N, ne)`.
    pub soft_hi: &'a [f64],
    /// Penalty per soft-bounded error state, `(ne,)`.
    pub soft_weight: &'a [f64],
}

impl BlockData<'_> {
    /// Check every length against `dims` and `blocks` (the lift may be
    /// empty; data of blocks that are off is ignored).
    ///
    /// # Errors
    /// An array of the wrong length.
    pub fn check(&self, dims: &StageDims, blocks: &Blocks) -> Result<()> {
        let StageDims {
            horizon: n, ne, nu, ..
        } = *dims;
        let r = blocks.lift_rank;
        let mut want = Vec::new();
        if r > 0 && !self.lift.is_empty() {
            want.push(("lift", self.lift.len(), n * nu * r));
        }
        if blocks.rate_limits {
            want.push(("rate_lo", self.rate_lo.len(), n * nu));
            want.push(("rate_hi", self.rate_hi.len(), n * nu));
        }
        if !blocks.soft.is_empty() {
            want.push(("soft_lo", self.soft_lo.len(), n * ne));
            want.push(("soft_hi", self.soft_hi.len(), n * ne));
            want.push(("soft_weight", self.soft_weight.len(), ne));
        }
        for (what, len, want) in want {
            if len != want {
                return Err(FimError::shape(
                    what,
                    format!("{want} entries"),
                    format!("{len} entries"),
                ));
            }
        }
        Ok(())
    }
}

impl QpData<'_> {
    /// Check every length against `dims`.
    ///
    /// # Errors
    /// An array of the wrong length.
    pub fn check(&self, dims: &StageDims) -> Result<()> {
        let StageDims {
            horizon: n,
            ne,
            nu,
            n_keep_out: s,
        } = *dims;
        for (what, len, want) in [
            ("H", self.hx.len(), n * ne * ne),
            ("h", self.h.len(), n * ne),
            ("Hu", self.hu.len(), nu * nu),
            ("g", self.g.len(), n * nu),
            ("At", self.at.len(), n * ne * ne),
            ("Bt", self.bt.len(), n * ne * nu),
            ("lo", self.lo.len(), n * nu),
            ("hi", self.hi.len(), n * nu),
            ("ko_normals", self.ko_normals.len(), s * n * ne),
            ("ko_rhs", self.ko_rhs.len(), s * n),
        ] {
            if len != want {
                return Err(FimError::shape(
                    what,
                    format!("{want} entries"),
                    format!("{len} entries"),
                ));
            }
        }
        Ok(())
    }
}
