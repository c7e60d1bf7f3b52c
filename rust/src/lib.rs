//! # fimrs: information-aware planning kernels
//!
//! Rigid-body models with uncertain parameters `θ` (mass, principal inertias),
//! RK4 propagation with the exact derivatives of the discrete map, the
//! parameter sensitivities `φ_k = ∂x_k/∂θ`, the Fisher information matrix
//!
//! ```text
//! F_i = F_prior + Σ_{k=1..i} w_k φ_kᵀ Cᵀ Σ⁻¹ C φ_k
//! ```
//!
//! its optimality criteria (A: `tr F⁻¹`, the paper's; D; E) with their exact
//! input gradient, and the Unscented Kalman Filter that estimates `θ` online.
//! Reference: Albee, Ekal, Ventura, Linares, *Combining Parameter
//! Identification and Trajectory Optimization: Real-time Planning for
//! Information Gain*, ASTRA 2019.
//!
//! The core does not depend on Python; the `python` feature adds the pyo3
//! bindings (`fimrs._core`).

// Index loops over small state/parameter dimensions read closest to the math.
#![allow(clippy::needless_range_loop)]

pub mod error;
pub mod feedback;
pub mod fisher;
pub mod gauss_newton;
pub mod hyper;
pub mod integrate;
pub mod interrupt;
pub mod jet;
pub mod lanes;
pub mod model;
pub mod qp;
pub mod sensitivity;
mod simd;
pub mod ukf;

#[cfg(feature = "python")]
mod python;

pub use error::{FimError, Result};
pub use fisher::{fim_stack, info_cost, Accumulate, Criterion, InfoSpec};
pub use gauss_newton::{info_gauss_newton, GaussNewton};
pub use integrate::{rk4, rk4_vjp, step};
pub use model::{ForceFrame, Model, Planar3, RigidBody6, RigidBody6Full, TapeModel};
pub use sensitivity::{propagate, rollout, Rollout};
