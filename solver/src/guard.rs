//! Typed reasons for stopping a run that has gone wrong.
//!
//! A run never panics on bad numbers and never keeps stepping on garbage: the integrator
//! checks its state after every step and returns a [`Diverged`] naming the first thing
//! that failed, the step and the time.

use serde::{Deserialize, Serialize};

/// Why a run was stopped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Divergence {
    /// A NaN or infinity appeared in the named quantity.
    NonFinite {
        /// Which quantity ("fluid velocity", "marker positions", ...).
        quantity: String,
    },
    /// The advective CFL number `max |u_d| Δt / h_d` exceeded the limit.
    CflExceeded {
        /// The CFL number reached.
        cfl: f64,
        /// The limit in force.
        limit: f64,
    },
    /// Two connected markers drifted further apart than the limit (in grid cells): the
    /// fluid would leak through the structure.
    MarkerSpacing {
        /// Largest connected-marker distance over the grid spacing.
        ratio: f64,
        /// The limit in force.
        limit: f64,
    },
    /// A finite element turned inside out (J ≤ 0).
    InvertedElement {
        /// Element index.
        element: usize,
        /// Its Jacobian determinant.
        jacobian: f64,
    },
    /// An adaptive run's stable step fell below the floor: the structure has stiffened
    /// (e.g. an element collapsing) until the run would never finish.
    StepCollapsed {
        /// The step the estimate asked for.
        dt: f64,
        /// The smallest step allowed.
        floor: f64,
    },
    /// The implicit coupling's Newton–Krylov solve did not reach its tolerance within
    /// its iteration limits (or met a non-finite value).
    ImplicitSolveFailed {
        /// Iterations spent (Newton, or Krylov when the Krylov limit was hit).
        iterations: usize,
        /// The residual left, in grid spacings.
        residual: f64,
    },
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Divergence::NonFinite { quantity } => write!(f, "non-finite value in {quantity}"),
            Divergence::CflExceeded { cfl, limit } => {
                write!(f, "CFL number {cfl:.3} above the limit {limit}")
            }
            Divergence::MarkerSpacing { ratio, limit } => write!(
                f,
                "connected markers {ratio:.2} grid cells apart (limit {limit})"
            ),
            Divergence::InvertedElement { element, jacobian } => {
                write!(f, "element {element} inverted (J = {jacobian:.3e})")
            }
            Divergence::StepCollapsed { dt, floor } => {
                write!(f, "stable step collapsed to {dt:.3e} (floor {floor:.3e})")
            }
            Divergence::ImplicitSolveFailed {
                iterations,
                residual,
            } => write!(
                f,
                "implicit solve failed after {iterations} iterations (residual {residual:.3e} h)"
            ),
        }
    }
}

/// A divergence with the step and time at which it was detected.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Diverged {
    /// What went wrong.
    pub reason: Divergence,
    /// The step count after which it was seen.
    pub step: u64,
    /// The simulated time after which it was seen.
    pub time: f64,
}

impl std::fmt::Display for Diverged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "diverged at step {} (t = {:.6}): {}",
            self.step, self.time, self.reason
        )
    }
}

impl std::error::Error for Diverged {}

/// Limits the guard enforces after each step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GuardLimits {
    /// Largest allowed advective CFL number.
    pub cfl: f64,
    /// Largest allowed distance between connected markers, in grid cells.
    pub marker_spacing: f64,
}

impl Default for GuardLimits {
    fn default() -> Self {
        // CFL 1 is far past where AB2 convection stays accurate, so reaching it means the run
        // is lost; connected markers 2 cells apart let fluid through a 4-point kernel.
        GuardLimits {
            cfl: 1.0,
            marker_spacing: 2.0,
        }
    }
}
