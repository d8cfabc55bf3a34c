//! The paper's method and its first-order relatives: minimize the penalized energy
//! E + lambda (V - V_target)^2 with a nonlinear CG (Hager-Zhang CG_DESCENT, as in the SI) or
//! L-BFGS, raising lambda until |V - V_target|/V0 is below the volume tolerance
//! (SI: "always less than 1e-5"), then checking that the penalty energy is negligible next to the
//! elastic energy. With `augmented = true` the multiplier is also updated
//! (mu <- mu - 2 lambda (V - V_target), method of multipliers), which reaches tight volume
//! tolerances without huge lambda.
//!
//! lambda is given in units of the shell's own volume stiffness
//! [`Model::volume_stiffness`] (the energy of a uniform dilation is about
//! stiffness/2 (dV)^2), so schedules carry over between meshes and gamma values.
//! After a failed line search the SI-style schedule does not raise lambda further
//! (MODEL-NOTES 7): the stage is retried once at the same lambda, then reported as stalled.
//!
//! With a self-contact term the penalized objective is wrapped in [`Guarded`]: the barrier is
//! added to value and gradient, and a trial point that the collision check does not certify as
//! reachable from the previous finite evaluation counts as outside the domain, so the line
//! searches shorten the step instead of passing the shell through itself. One wrapper serves
//! every stage (its chain of certified steps runs through the whole solve).

use super::constrained::{kkt_residual, ConstrainedReport};
use super::{cg_descent, lbfgs, Objective, Stop};
use crate::contact::{Contact, Guarded};
use crate::model::{Model, Workspace};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Which first-order minimizer runs each penalty stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Inner {
    CgDescent,
    Lbfgs,
}

/// Penalty-method options.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PenaltyOptions {
    pub inner: Inner,
    /// Initial lambda in units of the volume stiffness (default 10).
    pub lambda0: f64,
    /// Factor by which lambda grows between stages (default 10).
    pub growth: f64,
    /// Volume tolerance |V - V_target|/V0 (default 1e-5, the SI's).
    pub vol_tol: f64,
    /// Relative stationarity tolerance each stage aims for (default 1e-6).
    pub kkt_tol: f64,
    /// Largest number of stages (default 12).
    pub max_stages: usize,
    /// Update a Lagrange multiplier between stages (augmented Lagrangian).
    pub augmented: bool,
    /// Iterations allowed per stage (default 20000).
    pub max_iterations: usize,
}

impl Default for PenaltyOptions {
    fn default() -> Self {
        PenaltyOptions {
            inner: Inner::CgDescent,
            lambda0: 10.0,
            growth: 10.0,
            vol_tol: 1e-5,
            kkt_tol: 1e-6,
            max_stages: 12,
            augmented: false,
            max_iterations: 20_000,
        }
    }
}

/// E - mu (V - Vt) + lambda (V - Vt)^2 as an [`Objective`].
struct Penalized<'m> {
    model: &'m Model,
    ws: Workspace,
    gv: Vec<f64>,
    v_target: f64,
    lambda: f64,
    mu: f64,
    evaluations: usize,
}

impl Objective for Penalized<'_> {
    fn dim(&self) -> usize {
        self.model.dim()
    }
    fn value_grad(&mut self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluations += 1;
        let e = self.model.energy_grad(x, grad, &mut self.ws).total();
        let c = self.model.volume_grad(x, &mut self.gv) - self.v_target;
        let k = 2.0 * self.lambda * c - self.mu;
        for (g, gv) in grad.iter_mut().zip(&self.gv) {
            *g += k * gv;
        }
        e - self.mu * c + self.lambda * c * c
    }
}

/// The objective of the stages: the penalized energy, or it guarded by the contact term.
enum Stages<'c, 'm> {
    Plain(Penalized<'m>),
    Guarded(Guarded<'c, Penalized<'m>>),
}

impl<'m> Stages<'_, 'm> {
    /// The penalized energy (lambda, mu, buffers).
    fn pen(&mut self) -> &mut Penalized<'m> {
        match self {
            Stages::Plain(p) => p,
            Stages::Guarded(g) => &mut g.inner,
        }
    }

    /// What the minimizer sees.
    fn objective(&mut self) -> &mut dyn Objective {
        match self {
            Stages::Plain(p) => p,
            Stages::Guarded(g) => g,
        }
    }

    /// Add the contact gradient at `x` into `g`; returns (contact energy, active pairs).
    fn add_contact(&mut self, x: &[f64], g: &mut [f64]) -> (f64, usize) {
        match self {
            Stages::Plain(_) => (0.0, 0),
            Stages::Guarded(gd) => {
                let c = gd.contact();
                let e = c.energy_grad(x, g);
                (e, c.active_pairs())
            }
        }
    }
}

/// Minimize E (+ E_c with `contact`) subject to V = v_target by the penalty method, from (and
/// overwriting) `x`.
pub fn solve(
    model: &Model,
    x: &mut [f64],
    v_target: f64,
    o: &PenaltyOptions,
    contact: Option<&mut Contact>,
) -> ConstrainedReport {
    let start = Instant::now();
    let pen = Penalized {
        model,
        ws: Workspace::new(model),
        gv: vec![0.0; model.dim()],
        v_target,
        lambda: o.lambda0 * model.volume_stiffness(),
        mu: 0.0,
        evaluations: 0,
    };
    let (rebuilds0, swept0) = contact
        .as_ref()
        .map_or((0, 0), |c| (c.rebuilds(), c.swept_checks()));
    let mut obj = match contact {
        Some(c) => Stages::Guarded(Guarded::new(pen, c)),
        None => Stages::Plain(pen),
    };
    let mut g = vec![0.0; model.dim()];
    let mut iterations = 0;
    let mut stop = Stop::MaxIterations;
    let mut retried = false;
    let mut stage = 0;
    while stage < o.max_stages {
        let p = obj.pen();
        model.energy_grad(x, &mut g, &mut p.ws);
        let c = model.volume_grad(x, &mut p.gv) - v_target;
        let k = 2.0 * p.lambda * c - p.mu;
        for (gi, gv) in g.iter_mut().zip(&p.gv) {
            *gi += k * gv;
        }
        obj.add_contact(x, &mut g);
        let gscale = g
            .iter()
            .fold(0.0f64, |a, b| a.max(b.abs()))
            .max(1e-9 * model.force_scale());
        let opts = cg_descent::Options {
            max_iterations: o.max_iterations,
            gtol: o.kkt_tol * gscale.max(model.force_scale() * 1e-6),
            ..Default::default()
        };
        let rep = match o.inner {
            Inner::CgDescent => cg_descent::cg_descent(obj.objective(), x, &opts),
            Inner::Lbfgs => lbfgs::lbfgs(obj.objective(), x, &opts),
        };
        iterations += rep.iterations;
        let v = model.volume(x);
        let vol_err = (v - v_target).abs() / model.v0;
        match rep.stop {
            Stop::Converged => {
                retried = false;
                if vol_err <= o.vol_tol {
                    stop = Stop::Converged;
                    break;
                }
            }
            Stop::Stalled if !retried => {
                retried = true;
                continue;
            }
            other => {
                stop = other;
                break;
            }
        }
        let p = obj.pen();
        if o.augmented {
            p.mu -= 2.0 * p.lambda * (v - v_target);
        } else {
            p.lambda *= o.growth;
        }
        stage += 1;
    }
    let p = obj.pen();
    let energy = model.energy_grad(x, &mut g, &mut p.ws);
    let v = model.volume_grad(x, &mut p.gv);
    let (lambda, evaluations) = (p.lambda, p.evaluations);
    let (e_contact, contact_pairs) = obj.add_contact(x, &mut g);
    let (cuts, rebuilds, swept) = match &mut obj {
        Stages::Guarded(gd) => {
            let r = gd.rejected;
            let c = gd.contact();
            (r, c.rebuilds(), c.swept_checks())
        }
        Stages::Plain(_) => (0, 0, 0),
    };
    let (kkt, mu) = kkt_residual(model, &g, &obj.pen().gv, v);
    let c = v - v_target;
    let vol_err = c.abs() / model.v0;
    let converged = stop == Stop::Converged && vol_err <= o.vol_tol && kkt <= o.kkt_tol * 10.0;
    ConstrainedReport {
        method: match (o.inner, o.augmented) {
            (Inner::CgDescent, false) => "cg_penalty".into(),
            (Inner::CgDescent, true) => "cg_augmented".into(),
            (Inner::Lbfgs, false) => "lbfgs_penalty".into(),
            (Inner::Lbfgs, true) => "lbfgs_augmented".into(),
        },
        iterations,
        evaluations,
        seconds: start.elapsed().as_secs_f64(),
        kkt,
        vol_err,
        mu,
        energy,
        penalty: lambda * c * c,
        converged,
        stop: if converged {
            Stop::Converged
        } else if stop == Stop::Converged {
            Stop::Stalled
        } else {
            stop
        },
        factorizations: 0,
        cg_iterations: 0,
        time_factor: 0.0,
        time_solve: 0.0,
        time_gradient: 0.0,
        e_contact,
        contact_pairs,
        time_contact: 0.0,
        safe_step_cuts: cuts,
        contact_rebuilds: rebuilds - rebuilds0,
        contact_swept_checks: swept - swept0,
    }
}
