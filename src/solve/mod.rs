//! Minimizers behind one interface, and the convergence report every solve returns.

pub mod cg_descent;
pub mod precond;
pub mod constrained;
pub mod newton;
pub mod lbfgs;

use serde::{Deserialize, Serialize};

/// A smooth objective on R^n: value and gradient computed together (fused, allocation-free).
pub trait Objective {
    /// Number of unknowns.
    fn dim(&self) -> usize;
    /// Value at `x`, with the gradient written into `grad` (same length as `x`).
    /// A non-finite return value means "outside the domain" (e.g. a collapsed triangle); line
    /// searches must treat it as a failed trial point and shrink the step.
    fn value_grad(&mut self, x: &[f64], grad: &mut [f64]) -> f64;
    /// Value only (defaults to `value_grad` with a scratch gradient).
    fn value(&mut self, x: &[f64]) -> f64 {
        let mut g = vec![0.0; x.len()];
        self.value_grad(x, &mut g)
    }
}

/// Why a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stop {
    /// The convergence criterion was met.
    Converged,
    /// The iteration cap was reached first.
    MaxIterations,
    /// No further decrease could be found (line search failed repeatedly).
    Stalled,
    /// A non-finite value appeared.
    NonFinite,
}

/// What a solve reports, whatever the method.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SolveReport {
    /// Iterations of the outer method.
    pub iterations: usize,
    /// Objective (value+gradient) evaluations.
    pub evaluations: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Final stationarity residual the solver stopped on (see the solver's docs for its
    /// normalization).
    pub residual: f64,
    /// Final objective value.
    pub value: f64,
    /// Why it stopped.
    pub stop: Stop,
}

impl SolveReport {
    /// True if the solve met its convergence criterion.
    pub fn converged(&self) -> bool {
        self.stop == Stop::Converged
    }
}
