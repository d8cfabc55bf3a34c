//! The volume-constrained problem, min E(x) subject to V(x) = V_target, and the report every
//! constrained solve returns whatever the method.
//!
//! Stationarity residual (the `kkt` column of pathway.csv): with the least-squares multiplier
//! mu = (grad E . grad V)/|grad V|^2,
//!     kkt = |grad E - mu grad V|_2 / (|grad E|_2 + |mu| |grad V|_2 + f_floor),
//! a relative measure (0 at a constrained stationary point, 1 for a gradient with no component
//! balanced by the constraint). f_floor = 1e-9 sqrt(sum_i (eps_i l0_i)^2), the force of a
//! uniform strain of 1e-9, keeps it meaningful at the stress-free rest shape (where both
//! gradients are rounding noise). Volume error: vol_err = |V - V_target| / V0.

use super::Stop;
use crate::model::{EnergyParts, Model, Workspace};
use serde::{Deserialize, Serialize};

/// What a constrained solve reports.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ConstrainedReport {
    /// Solver name.
    pub method: String,
    /// Outer iterations (Newton steps or CG/L-BFGS iterations summed over penalty stages).
    pub iterations: usize,
    /// Gradient evaluations (including those inside Hessian-vector products).
    pub evaluations: usize,
    /// Wall time in seconds.
    pub seconds: f64,
    /// Relative stationarity residual (module docs).
    pub kkt: f64,
    /// |V - V_target| / V0.
    pub vol_err: f64,
    /// Lagrange multiplier mu (the pressure difference, in units of rho_ex / length^3).
    pub mu: f64,
    /// Elastic energy parts at the returned shape.
    pub energy: EnergyParts,
    /// Penalty energy lambda (V - V_target)^2 at the returned shape (0 for exact-constraint
    /// methods).
    pub penalty: f64,
    /// True if both tolerances were met.
    pub converged: bool,
    /// Why the solve stopped.
    pub stop: Stop,
    /// Sparse factorizations done (Newton-type methods).
    pub factorizations: usize,
    /// Inner conjugate-gradient iterations (Newton-type methods).
    pub cg_iterations: usize,
    /// Where the time went (seconds): factorizations, preconditioner solves, gradient
    /// evaluations (including Hessian-vector products). Zero where not applicable.
    #[serde(default)]
    pub time_factor: f64,
    #[serde(default)]
    pub time_solve: f64,
    #[serde(default)]
    pub time_gradient: f64,
    /// Self-contact energy E_c at the returned shape (units of rho_ex, [`crate::contact`]): 0
    /// without contact and while no pair of non-adjacent elements is within the barrier range.
    /// The minimized objective is `energy.total() + e_contact`; `energy` stays elastic only.
    #[serde(default)]
    pub e_contact: f64,
    /// Pairs of non-adjacent elements within the barrier range at the returned shape.
    #[serde(default)]
    pub contact_pairs: usize,
    /// Seconds spent in the contact term (evaluations, collision checks, list rebuilds); part of
    /// `seconds`. Measured by the Newton solver only (0 for the penalty methods).
    #[serde(default)]
    pub time_contact: f64,
    /// Trial steps that the collision check ([`crate::contact::Contact::max_safe_step`])
    /// shortened or the guarded line search rejected.
    #[serde(default)]
    pub safe_step_cuts: usize,
    /// Verlet-list rebuilds (grid searches within dhat + skin) and collision checks that
    /// searched swept boxes during the solve: the contact term's work in machine-independent
    /// units (about 25 ms and 85 ms each at the paper's resolution, `contact` module docs).
    #[serde(default)]
    pub contact_rebuilds: usize,
    #[serde(default)]
    pub contact_swept_checks: usize,
}

impl ConstrainedReport {
    /// The minimized objective at the returned shape: elastic energy plus contact energy
    /// (units of rho_ex).
    pub fn objective(&self) -> f64 {
        self.energy.total() + self.e_contact
    }
}

/// Residuals of a shape: (kkt, vol_err, mu, energy), computing gradients into the buffers.
pub fn residuals(
    model: &Model,
    x: &[f64],
    v_target: f64,
    g: &mut [f64],
    gv: &mut [f64],
    ws: &mut Workspace,
) -> (f64, f64, f64, EnergyParts) {
    let e = model.energy_grad(x, g, ws);
    let v = model.volume_grad(x, gv);
    let (kkt, mu) = kkt_residual(model, g, gv, v);
    (kkt, (v - v_target).abs() / model.v0, mu, e)
}

/// The relative stationarity residual and least-squares multiplier from the two gradients.
pub fn kkt_residual(model: &Model, g: &[f64], gv: &[f64], volume: f64) -> (f64, f64) {
    let gg = dot(g, g);
    let vv = dot(gv, gv);
    let gvv = dot(g, gv);
    let mu = if vv > 0.0 { gvv / vv } else { 0.0 };
    let r2 = (gg - 2.0 * mu * gvv + mu * mu * vv).max(0.0);
    // Recompute directly when cancellation would make r2 inaccurate.
    let r = if r2 < 1e-8 * gg {
        g.iter()
            .zip(gv)
            .map(|(a, b)| {
                let t = a - mu * b;
                t * t
            })
            .sum::<f64>()
            .sqrt()
    } else {
        r2.sqrt()
    };
    let _ = volume;
    let floor = 1e-9 * model.force_scale();
    (r / (gg.sqrt() + mu.abs() * vv.sqrt() + floor), mu)
}

/// Euclidean dot product.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
