//! The NMPC's SQP subproblem: sparse QPs of fixed structure solved with
//! Clarabel and updated in place.
//!
//! * [`pattern`]: triplet patterns in compressed-column storage;
//! * [`solver`]: a Clarabel QP created on its first solve and updated after;
//! * [`assembly`]: the stacked arrays of an iteration from a rollout;
//! * [`data`]: dimensions, structural patterns and per-iteration data;
//! * [`horizon`]: one decoupled group of error states and inputs;
//! * [`riccati`]: a Riccati-based interior-point method for groups with input
//!   bounds only;
//! * [`stage`]: all the groups of one NMPC in one call.

pub mod assembly;
pub mod data;
pub mod horizon;
pub mod pattern;
pub mod riccati;
pub mod solver;
pub mod stage;

pub use assembly::{Attitude, ErrorKind, Linearization, Objective, QpArrays};
pub use data::{BlockData, Blocks, Patterns, QpData, StageDims};
pub use horizon::HorizonQp;
pub use pattern::CscPattern;
pub use riccati::{GroupPattern, RiccatiQp};
pub use solver::{FixedQp, QpOutcome, QpSettings, QpSolver, QpValues};
pub use stage::{QpStage, StageOutcome};
