//! Minimizers behind one interface, and the convergence report every solve returns.

pub mod cg_descent;
pub mod constrained;
pub mod lbfgs;
pub mod newton;
pub mod ordering;
pub mod penalty;
pub mod precond;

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

/// The constrained solvers a pathway can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Projected Newton-CG with a reused Cholesky preconditioner ([`newton`]); the default.
    #[default]
    Newton,
    /// The paper's method: CG_DESCENT on E + lambda (V - Vt)^2 with lambda raised ([`penalty`]).
    CgPenalty,
    /// CG_DESCENT on the augmented Lagrangian.
    CgAugmented,
    /// L-BFGS on the augmented Lagrangian.
    LbfgsAugmented,
}

impl std::str::FromStr for SolverKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "newton" => Ok(SolverKind::Newton),
            "cg-penalty" | "cg_penalty" => Ok(SolverKind::CgPenalty),
            "cg-augmented" | "cg_augmented" => Ok(SolverKind::CgAugmented),
            "lbfgs-augmented" | "lbfgs_augmented" => Ok(SolverKind::LbfgsAugmented),
            _ => Err(format!(
                "unknown solver '{s}' (newton, cg-penalty, cg-augmented, lbfgs-augmented)"
            )),
        }
    }
}

/// Tolerances shared by every constrained solver.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Tolerances {
    /// Relative stationarity residual (see [`constrained`]).
    pub kkt: f64,
    /// |V - V_target| / V0.
    pub volume: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            kkt: 1e-6,
            volume: 1e-10,
        }
    }
}

/// One constrained solver instance bound to a model (keeps factorizations between solves) and,
/// optionally, a self-contact term ([`VolumeSolver::set_contact`]; none when built).
pub enum VolumeSolver<'m> {
    Newton(Box<newton::Newton<'m>>),
    /// A penalty method with its options and its contact term (if any).
    Penalty(
        &'m crate::model::Model,
        penalty::PenaltyOptions,
        Option<Box<crate::contact::Contact>>,
    ),
}

impl<'m> VolumeSolver<'m> {
    /// Build the solver of `kind` with tolerances `tol`.
    pub fn new(
        model: &'m crate::model::Model,
        kind: SolverKind,
        tol: Tolerances,
    ) -> crate::Result<Self> {
        let pen = |inner, augmented| penalty::PenaltyOptions {
            inner,
            augmented,
            kkt_tol: tol.kkt,
            vol_tol: tol.volume,
            ..Default::default()
        };
        Ok(match kind {
            SolverKind::Newton => VolumeSolver::Newton(Box::new(newton::Newton::new(
                model,
                newton::NewtonOptions {
                    kkt_tol: tol.kkt,
                    vol_tol: tol.volume,
                    ..Default::default()
                },
            )?)),
            SolverKind::CgPenalty => {
                VolumeSolver::Penalty(model, pen(penalty::Inner::CgDescent, false), None)
            }
            SolverKind::CgAugmented => {
                VolumeSolver::Penalty(model, pen(penalty::Inner::CgDescent, true), None)
            }
            SolverKind::LbfgsAugmented => {
                VolumeSolver::Penalty(model, pen(penalty::Inner::Lbfgs, true), None)
            }
        })
    }

    /// Minimize E subject to V = v_target from (and overwriting) `x`.
    pub fn solve(
        &mut self,
        x: &mut [f64],
        v_target: f64,
    ) -> crate::Result<constrained::ConstrainedReport> {
        match self {
            VolumeSolver::Newton(n) => n.solve(x, v_target),
            VolumeSolver::Penalty(model, o, c) => {
                Ok(penalty::solve(model, x, v_target, o, c.as_deref_mut()))
            }
        }
    }

    /// Add (Some) or remove (None) the self-contact term of the minimized energy.
    pub fn set_contact(&mut self, contact: Option<crate::contact::Contact>) {
        match self {
            VolumeSolver::Newton(n) => n.set_contact(contact),
            VolumeSolver::Penalty(_, _, c) => *c = contact.map(Box::new),
        }
    }

    /// The self-contact term, if any.
    pub fn contact_mut(&mut self) -> Option<&mut crate::contact::Contact> {
        match self {
            VolumeSolver::Newton(n) => n.contact_mut(),
            VolumeSolver::Penalty(_, _, c) => c.as_deref_mut(),
        }
    }

    /// Tell the solver the shape jumped (seeding, jitter): cached factorizations are stale.
    pub fn invalidate(&mut self) {
        if let VolumeSolver::Newton(n) = self {
            n.invalidate();
        }
    }
}
