//! Newton's method for the volume-constrained shell: projected, preconditioned conjugate
//! gradients on the exact Hessian, with a sparse Cholesky preconditioner that is reused over many
//! iterations and volume steps.
//!
//! One iteration at shape x with least-squares multiplier mu and constraint violation
//! c = V(x) - V_target:
//! 1. normal step d_n = -c w / (grad V . w), w = M grad V, which restores the linearized volume;
//! 2. tangential step: truncated CG (Steihaug-Toint) on min_d 1/2 d.Hd + (grad L + H d_n).d
//!    subject to grad V . d = 0, where H = hess E - mu hess V is the exact Hessian of the
//!    Lagrangian, applied to vectors by central differences of the analytic gradient (relative
//!    error ~1e-10, far below the inner tolerance), and the preconditioner
//!    M = R (P^-1 - w w^T / (grad V . w)) R keeps every iterate on the constraint's tangent
//!    space and orthogonal to the six rigid-body motions (R, the Euclidean projection). P is the
//!    Cholesky factor of the positive semidefinite Gauss-Newton Hessian plus a tiny shift.
//!    Negative curvature (near buckling) stops CG and is followed to the step bound, so saddles are
//!    left rather than converged to;
//! 3. backtracking line search on the merit E - mu c + sigma/2 c^2, with every vertex's
//!    displacement capped at `max_step` a; non-finite trial energies (collapsed triangles) halve
//!    the step.
//!
//! # Self-contact
//!
//! With a [`Contact`] term ([`Newton::set_contact`]) E is the elastic energy plus the barrier
//! E_c everywhere: in the gradient (so in the stationarity residual), in the Hessian-vector
//! products (differences of the full gradient), in the merit, and, as its positive
//! semidefinite Gauss-Newton diagonal blocks, in the preconditioner. Every trial point is
//! reached from the current iterate by two certified straight steps: the normal step is scaled
//! back to what [`Contact::max_safe_step`] allows from x, and the line search along the
//! tangential step starts at the certified fraction from x + d_n, so no iterate passes
//! non-adjacent elements through each other. While no pair is within the barrier range the
//! term is exactly 0, its gradient and diagonal blocks are not touched and the certified
//! fractions are 1 (unless a step would close a gap by 90 %), so the iterates are bit for bit
//! those without contact. The term keeps its own Verlet list and rebuilds it when a vertex has
//! moved farther than half the skin.
//!
//! # Symmetry
//!
//! For a model restricted to a rotational symmetry ([`Model::with_symmetry`]) the start shape,
//! every accepted iterate and every preconditioned vector are projected onto the symmetric
//! fields S. The Lagrangian's Hessian at a symmetric shape commutes with S, so CG with the
//! preconditioner S M S runs inside the symmetric subspace: Newton steps, and negative curvature
//! directions within the subspace, are followed there; asymmetric buckling modes are not seen.
//!
//! The factorization (about 0.8 s at paper resolution) is refreshed only when an inner solve
//! needed more than `refactor_cg` iterations (about half the cost of a factorization in
//! preconditioner solves) or the line search failed with a stale factor.
//! Converged when kkt <= kkt_tol and vol_err <= vol_tol (see [`super::constrained`]).

use super::constrained::{dot, kkt_residual, ConstrainedReport};
use super::precond::{Cholesky, Precision};
use super::Stop;
use crate::contact::Contact;
use crate::error::Result;
use crate::model::{EnergyParts, HessianKind, Model, SparseSym, Workspace};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Asymmetry (largest |x_sigma(v) - R x_v|, R0 units) above which a symmetry-restricted solve
/// projects its iterate back onto the symmetric shapes (module docs, # Symmetry).
const SYMMETRY_DRIFT: f64 = 1e-12;

/// Tolerances and limits of the Newton solver.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NewtonOptions {
    /// Relative stationarity residual to reach (default 1e-6).
    pub kkt_tol: f64,
    /// |V - V_target|/V0 to reach (default 1e-10).
    pub vol_tol: f64,
    /// Newton iterations allowed per solve (default 200), unless the solve is still moving
    /// (see `max_iterations_moving`).
    pub max_iterations: usize,
    /// Newton iterations allowed in all to a solve that is still moving at `max_iterations`:
    /// its objective fell by more than `stall_energy_drop` (relative) over the last
    /// `stall_window` iterations, so it is following a snap to another state rather than
    /// crawling (default 1000; equal to `max_iterations`: no extension). Measured case: the
    /// gamma = 1000, f = 0.01 tricolpate step 0.34 -> 0.35 at (R0/a)^2 = 592.4 slides from the
    /// forward branch (E/rho_ex 5.26, kkt 0.3 at 200 iterations, energy falling) into a
    /// contact- and barrier-held state with one colpus closed, which it reaches after 498
    /// iterations (E/rho_ex 4.6665, kkt 1.3e-7). A solve that converges within
    /// `max_iterations` is untouched.
    pub max_iterations_moving: usize,
    /// CG iterations allowed per Newton iteration (default 300).
    pub max_cg: usize,
    /// Refactorize the preconditioner when an inner solve took more CG iterations (default 20).
    pub refactor_cg: usize,
    /// Largest displacement of any vertex in one iteration, in units of the mean edge length a
    /// (default 0.5).
    pub max_step: f64,
    /// Largest relative inner residual at which CG stops (forcing term: the inner solve is
    /// stopped when |res|_M <= clamp(sqrt(max(kkt, vol_err)), 1e-6, forcing) |res0|_M;
    /// default 0.1).
    pub forcing: f64,
    /// Factorize the exact Hessian (num-dual hinge blocks, ~0.5 s more per refresh at paper
    /// resolution) instead of the cheap near-exact one. Measured at (R0/a)^2 = 200: no fewer CG
    /// iterations, so off by default.
    pub exact_preconditioner: bool,
    /// Precision of the stored Cholesky factor (default single: see [`super::precond`]).
    pub precond_precision: Precision,
    /// Stop as stalled when, over this many iterations, max(kkt, vol_err) has not halved and
    /// the objective has not dropped by more than `stall_energy_drop` (relative) either
    /// (default 50; 0: never). The converged solves of the paper-resolution pathways take at
    /// most 37 iterations in all (Fig. 2 pathway), so a window of 50 only cuts solves that
    /// were going to hit `max_iterations`; the energy condition keeps a solve that is moving to
    /// another branch (residual high, energy falling steadily) from being cut.
    pub stall_window: usize,
    /// Relative objective drop over `stall_window` iterations that counts as progress
    /// (default 1e-4: the transition of gamma 300, f 0.07 at Delta V/V0 = 0.30 on
    /// (R0/a)^2 = 200 drops 2e-3 per 50 iterations while its residual stays near 0.4).
    pub stall_energy_drop: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            kkt_tol: 1e-6,
            vol_tol: 1e-10,
            max_iterations: 200,
            max_iterations_moving: 1000,
            max_cg: 300,
            refactor_cg: 20,
            max_step: 0.5,
            forcing: 0.1,
            exact_preconditioner: false,
            precond_precision: Precision::Single,
            stall_window: 50,
            stall_energy_drop: 1e-4,
        }
    }
}

/// Newton solver state: buffers, the Hessian pattern and the reusable factorization.
pub struct Newton<'m> {
    model: &'m Model,
    pub options: NewtonOptions,
    ws: Workspace,
    hess: SparseSym,
    chol: Cholesky,
    /// The factorization is older than the current shape's last refresh request.
    stale: bool,
    have_factor: bool,
    factorizations: usize,
    evaluations: usize,
    rigid: Vec<Vec<f64>>,
    buf: Buffers,
    /// Print one line per iteration to stderr (set by POLLEN_TRACE=1).
    trace: bool,
    /// Time spent in factorizations, preconditioner solves and gradients (cumulative).
    t_factor: f64,
    t_solve: std::cell::Cell<f64>,
    t_grad: f64,
    /// The self-contact term, if any (module docs).
    contact: Option<Contact>,
    /// Time spent in the contact term (cumulative).
    t_contact: f64,
    /// Trial steps shortened by the collision check (cumulative).
    cuts: usize,
}

struct Buffers {
    g: Vec<f64>,
    gv: Vec<f64>,
    r: Vec<f64>,
    w: Vec<f64>,
    d: Vec<f64>,
    dt: Vec<f64>,
    res: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    hp: Vec<f64>,
    xt: Vec<f64>,
    gp: Vec<f64>,
    gm: Vec<f64>,
    gvp: Vec<f64>,
    rhs: Vec<f64>,
}

impl<'m> Newton<'m> {
    /// A solver for `model` (does the symbolic analysis of the Hessian pattern).
    pub fn new(model: &'m Model, options: NewtonOptions) -> Result<Newton<'m>> {
        let hess = model.hessian_pattern();
        let chol = Cholesky::new(&hess, options.precond_precision)?;
        let n = model.dim();
        let v = || vec![0.0; n];
        Ok(Newton {
            model,
            options,
            ws: Workspace::new(model),
            hess,
            chol,
            stale: true,
            have_factor: false,
            factorizations: 0,
            evaluations: 0,
            rigid: vec![v(); 6],
            trace: std::env::var_os("POLLEN_TRACE").is_some(),
            t_factor: 0.0,
            t_solve: std::cell::Cell::new(0.0),
            t_grad: 0.0,
            contact: None,
            t_contact: 0.0,
            cuts: 0,
            buf: Buffers {
                g: v(),
                gv: v(),
                r: v(),
                w: v(),
                d: v(),
                dt: v(),
                res: v(),
                z: v(),
                p: v(),
                hp: v(),
                xt: v(),
                gp: v(),
                gm: v(),
                gvp: v(),
                rhs: v(),
            },
        })
    }

    /// Ask for a fresh factorization at the next iteration (e.g. after a large jump in shape).
    pub fn invalidate(&mut self) {
        self.stale = true;
    }

    /// Add (Some) or remove (None) the self-contact term (module docs). It must belong to this
    /// solver's mesh (same number of vertices).
    pub fn set_contact(&mut self, contact: Option<Contact>) {
        self.contact = contact;
    }

    /// The self-contact term, if any.
    pub fn contact_mut(&mut self) -> Option<&mut Contact> {
        self.contact.as_mut()
    }

    /// Contact energy at `x` with its gradient added into `g` (0 without contact).
    fn contact_grad(contact: &mut Option<Contact>, t: &mut f64, x: &[f64], g: &mut [f64]) -> f64 {
        match contact {
            Some(c) => {
                let s = Instant::now();
                let e = c.energy_grad(x, g);
                *t += s.elapsed().as_secs_f64();
                e
            }
            None => 0.0,
        }
    }

    /// Contact energy at `x` (0 without contact).
    fn contact_energy(&mut self, x: &[f64]) -> f64 {
        match &mut self.contact {
            Some(c) => {
                let s = Instant::now();
                let e = c.energy(x);
                self.t_contact += s.elapsed().as_secs_f64();
                e
            }
            None => 0.0,
        }
    }

    /// The largest fraction in [0, 1] of the step `d` from `x` the collision check certifies
    /// (1 without contact).
    fn safe_fraction(&mut self, x: &[f64], d: &[f64]) -> f64 {
        match &mut self.contact {
            Some(c) => {
                let s = Instant::now();
                let a = c.max_safe_step(x, d);
                self.t_contact += s.elapsed().as_secs_f64();
                if a < 1.0 {
                    self.cuts += 1;
                }
                a
            }
            None => 1.0,
        }
    }

    /// Factorize P = H_pre(x) - mu hess V(x) + delta I, with H_pre the cheap near-exact Hessian
    /// ([`HessianKind::Preconditioner`]) and the smallest delta in 1e-8, 1e-5, 1e-3, 1e-1 times
    /// the largest diagonal entry for which the Cholesky factorization succeeds; falls back to
    /// the positive semidefinite Gauss-Newton matrix.
    fn refactor(&mut self, x: &[f64], mu: f64) -> Result<()> {
        let t = Instant::now();
        let r = self.refactor_inner(x, mu);
        self.t_factor += t.elapsed().as_secs_f64();
        r
    }

    fn refactor_inner(&mut self, x: &[f64], mu: f64) -> Result<()> {
        let kind = if self.options.exact_preconditioner {
            HessianKind::Exact
        } else {
            HessianKind::Preconditioner
        };
        self.model.assemble_hessian(x, kind, &mut self.hess);
        self.model.add_volume_hessian(x, -mu, &mut self.hess);
        if let Some(c) = &mut self.contact {
            let s = Instant::now();
            c.add_hessian_diagonal(x, &mut self.hess);
            self.t_contact += s.elapsed().as_secs_f64();
        }
        let scale = self.hess.max_diagonal();
        let mut added = 0.0;
        let mut done = false;
        for rel in [1e-8, 1e-5, 1e-3, 1e-1] {
            self.hess.add_diagonal(rel * scale - added);
            added = rel * scale;
            self.factorizations += 1;
            if self.chol.factorize(&self.hess).is_ok() {
                done = true;
                break;
            }
        }
        if !done {
            self.model
                .assemble_hessian(x, HessianKind::Psd, &mut self.hess);
            if let Some(c) = &mut self.contact {
                c.add_hessian_diagonal(x, &mut self.hess);
            }
            let shift = 1e-8 * self.hess.max_diagonal();
            self.hess.add_diagonal(shift);
            self.chol.factorize(&self.hess)?;
            self.factorizations += 1;
        }
        self.stale = false;
        self.have_factor = true;
        Ok(())
    }

    /// Orthonormal basis of the six rigid motions at shape x (translations, rotations about the
    /// centroid), by modified Gram-Schmidt.
    fn rigid_basis(&mut self, x: &[f64]) {
        let nv = x.len() / 3;
        let mut c = [0.0; 3];
        for p in x.chunks(3) {
            for d in 0..3 {
                c[d] += p[d] / nv as f64;
            }
        }
        for (k, b) in self.rigid.iter_mut().enumerate() {
            for (i, p) in x.chunks(3).enumerate() {
                let q = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                let v = match k {
                    0 => [1.0, 0.0, 0.0],
                    1 => [0.0, 1.0, 0.0],
                    2 => [0.0, 0.0, 1.0],
                    3 => [0.0, -q[2], q[1]],
                    4 => [q[2], 0.0, -q[0]],
                    _ => [-q[1], q[0], 0.0],
                };
                b[3 * i..3 * i + 3].copy_from_slice(&v);
            }
        }
        for k in 0..6 {
            for j in 0..k {
                let (head, tail) = self.rigid.split_at_mut(k);
                let proj = dot(&tail[0], &head[j]);
                for (a, b) in tail[0].iter_mut().zip(&head[j]) {
                    *a -= proj * b;
                }
            }
            let nrm = dot(&self.rigid[k], &self.rigid[k]).sqrt();
            for a in self.rigid[k].iter_mut() {
                *a /= nrm;
            }
        }
    }

    fn remove_rigid(rigid: &[Vec<f64>], v: &mut [f64]) {
        for b in rigid {
            let p = dot(v, b);
            for (a, bb) in v.iter_mut().zip(b) {
                *a -= p * bb;
            }
        }
    }

    /// z = S R P^-1 R v (in place), S the projection onto symmetric fields when the model is
    /// restricted to a symmetry (identity otherwise).
    fn precondition(&self, v: &mut [f64]) {
        let t = Instant::now();
        Self::remove_rigid(&self.rigid, v);
        self.chol.solve_in_place(v);
        Self::remove_rigid(&self.rigid, v);
        if let Some(sym) = &self.model.symmetry {
            sym.project(v);
        }
        self.t_solve
            .set(self.t_solve.get() + t.elapsed().as_secs_f64());
    }

    /// Project `x` onto the model's symmetric shapes if it is off them by more than
    /// [`SYMMETRY_DRIFT`] R0. A shape symmetric to rounding is left alone: projecting it would
    /// only trade one rounding error for another, and at the exact rest shape (gradient exactly
    /// 0) it would create a residual that no step can remove.
    fn symmetrize(model: &Model, x: &mut [f64]) {
        if let Some(sym) = &model.symmetry {
            if sym.asymmetry(x) > SYMMETRY_DRIFT * model.r0 {
                sym.project(x);
            }
        }
    }

    /// hp = H v for the Lagrangian E - mu V at x, by central differences of the gradient.
    /// Returns false if a trial point had a non-finite energy.
    fn hess_vec(&mut self, x: &[f64], mu: f64, v: &[f64], which: HvTarget) -> bool {
        let vmax = v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let out = match which {
            HvTarget::Hp => &mut self.buf.hp,
            HvTarget::Z => &mut self.buf.z,
        };
        if vmax == 0.0 {
            out.fill(0.0);
            return true;
        }
        let h = 1e-5 * self.model.a / vmax;
        let t = Instant::now();
        let b = &mut self.buf;
        for ((t, xi), vi) in b.xt.iter_mut().zip(x).zip(v) {
            *t = xi + h * vi;
        }
        let ep = self
            .model
            .energy_grad(&b.xt, &mut b.gp, &mut self.ws)
            .total()
            + Self::contact_grad(&mut self.contact, &mut self.t_contact, &b.xt, &mut b.gp);
        self.model.volume_grad(&b.xt, &mut b.gvp);
        for (gp, gv) in b.gp.iter_mut().zip(&b.gvp) {
            *gp -= mu * gv;
        }
        for ((t, xi), vi) in b.xt.iter_mut().zip(x).zip(v) {
            *t = xi - h * vi;
        }
        let em = self
            .model
            .energy_grad(&b.xt, &mut b.gm, &mut self.ws)
            .total()
            + Self::contact_grad(&mut self.contact, &mut self.t_contact, &b.xt, &mut b.gm);
        self.model.volume_grad(&b.xt, &mut b.gvp);
        self.evaluations += 2;
        self.t_grad += t.elapsed().as_secs_f64();
        let out = match which {
            HvTarget::Hp => &mut b.hp,
            HvTarget::Z => &mut b.z,
        };
        for (((o, gp), gm), gv) in out.iter_mut().zip(&b.gp).zip(&b.gm).zip(&b.gvp) {
            *o = (gp - (gm - mu * gv)) / (2.0 * h);
        }
        ep.is_finite() && em.is_finite()
    }

    /// Minimize E subject to V = v_target, starting from (and overwriting) `x`.
    pub fn solve(&mut self, x: &mut [f64], v_target: f64) -> Result<ConstrainedReport> {
        let start = Instant::now();
        let model = self.model;
        let o = self.options.clone();
        self.evaluations = 0;
        let fact0 = self.factorizations;
        let (tf0, ts0, tg0) = (self.t_factor, self.t_solve.get(), self.t_grad);
        let (tc0, cuts0) = (self.t_contact, self.cuts);
        let (rb0, sw0) = self
            .contact
            .as_ref()
            .map_or((0, 0), |c| (c.rebuilds(), c.swept_checks()));
        let mut cg_total = 0usize;
        let sigma = model.volume_stiffness();
        let mut it = 0usize;
        let mut fails = 0usize;
        let mut history: Vec<f64> = Vec::new();
        let mut objective: Vec<f64> = Vec::new();
        let noise = merit_noise(model);
        Self::symmetrize(model, x);
        let (stop, kkt, vol_err, mu, energy, e_contact) = loop {
            let e = model.energy_grad(x, &mut self.buf.g, &mut self.ws);
            let ec = Self::contact_grad(&mut self.contact, &mut self.t_contact, x, &mut self.buf.g);
            self.evaluations += 1;
            let v = model.volume_grad(x, &mut self.buf.gv);
            let c = v - v_target;
            let (kkt, mu) = kkt_residual(model, &self.buf.g, &self.buf.gv, v);
            let vol_err = c.abs() / model.v0;
            if !(e.total() + ec).is_finite() {
                break (Stop::NonFinite, kkt, vol_err, mu, e, ec);
            }
            if kkt <= o.kkt_tol && vol_err <= o.vol_tol {
                break (Stop::Converged, kkt, vol_err, mu, e, ec);
            }
            if it >= o.max_iterations {
                // Past the cap only while the objective is still falling (`max_iterations_moving`).
                let w = o.stall_window;
                let falling = w > 0
                    && objective.len() >= w
                    && fell(
                        objective[objective.len() - w],
                        e.total() + ec,
                        o.stall_energy_drop,
                    );
                if !falling || it >= o.max_iterations_moving {
                    break (Stop::MaxIterations, kkt, vol_err, mu, e, ec);
                }
            }
            // Stagnation: the residual has not halved over the last `stall_window` iterations
            // (a crushed aperture triangle makes the energy non-smooth there and Newton crawls
            // with kkt ~ 1; see MODEL-NOTES 6). Reported as stalled, never as converged.
            history.push(kkt.max(vol_err));
            objective.push(e.total() + ec);
            if o.stall_window > 0 && history.len() > o.stall_window {
                let k = history.len() - 1 - o.stall_window;
                let past = history[k..history.len() - 1]
                    .iter()
                    .fold(f64::INFINITY, |a, &b| a.min(b));
                let old = history[k];
                let moving = fell(objective[k], e.total() + ec, o.stall_energy_drop);
                if kkt.max(vol_err) > 0.5 * old && past >= 0.5 * old && !moving {
                    break (Stop::Stalled, kkt, vol_err, mu, e, ec);
                }
            }
            if self.stale || !self.have_factor {
                self.refactor(x, mu)?;
            }
            self.rigid_basis(x);
            for ((r, g), gv) in self.buf.r.iter_mut().zip(&self.buf.g).zip(&self.buf.gv) {
                *r = g - mu * gv;
            }
            // Normal step.
            self.buf.w.copy_from_slice(&self.buf.gv);
            let mut w = std::mem::take(&mut self.buf.w);
            self.precondition(&mut w);
            self.buf.w = w;
            let s = dot(&self.buf.gv, &self.buf.w);
            let mut d = std::mem::take(&mut self.buf.d);
            for (di, wi) in d.iter_mut().zip(&self.buf.w) {
                *di = -c / s * wi;
            }
            // Tangential right-hand side b = -(r + H d_n).
            let mut ok = self.hess_vec(x, mu, &d, HvTarget::Hp);
            let mut res = std::mem::take(&mut self.buf.res);
            for ((b, r), hp) in res.iter_mut().zip(&self.buf.r).zip(&self.buf.hp) {
                *b = -(r + hp);
            }
            self.buf.rhs.copy_from_slice(&res);
            // Projected preconditioned CG.
            let (cg_iters, negative) = if ok {
                // Forcing from the whole first-order residual (stationarity and feasibility):
                // far from the constraint an accurate tangential step is wasted work.
                self.projected_cg(x, mu, &mut res, kkt.max(vol_err), &mut ok)
            } else {
                (0, false)
            };
            self.buf.res = res;
            cg_total += cg_iters;
            // Refresh the factorization when the last inner solve needed more CG iterations than
            // `refactor_cg`. A count, not a measured time, so that results do not depend on the
            // machine's load (determinism); the default approximates half the measured cost ratio
            // of a factorization to a preconditioner solve at paper resolution (~0.8 s / ~20 ms).
            if cg_iters > o.refactor_cg {
                self.stale = true;
            }
            // Composite step: the normal step d_n (in `d`) is taken in full (it only restores the
            // linearized volume and is small); the tangential step is capped so that no vertex
            // moves more than max_step a, and the line search scales it alone.
            let cap = o.max_step * model.a;
            let vmax = |v: &[f64]| {
                v.chunks(3)
                    .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
                    .fold(0.0, f64::max)
            };
            let dnmax = vmax(&d);
            if dnmax > cap {
                for di in d.iter_mut() {
                    *di *= cap / dnmax;
                }
            }
            let dtmax = vmax(&self.buf.dt);
            let capped = dtmax > cap;
            if capped {
                for ti in self.buf.dt.iter_mut() {
                    *ti *= cap / dtmax;
                }
            }
            // Collision check of the normal step from x (scaled back if it is not certified).
            let safe_n = self.safe_fraction(x, &d);
            if safe_n < 1.0 {
                for di in d.iter_mut() {
                    *di *= safe_n;
                }
            }
            // Slope of the quadratic model along d_t at x + d_n: -(b . d_t) with b the CG
            // right-hand side; negative unless d_t is a negative-curvature direction of the
            // wrong sign, which is then flipped.
            let mut slope = -dot(&self.buf.rhs, &self.buf.dt);
            if slope > 0.0 {
                for ti in self.buf.dt.iter_mut() {
                    *ti = -*ti;
                }
                slope = -slope;
            }
            let merit = |e: f64, c: f64| e - mu * c + 0.5 * sigma * c * c;
            for ((t, xi), di) in self.buf.xt.iter_mut().zip(x.iter()).zip(&d) {
                *t = xi + di;
            }
            let mut base = std::mem::take(&mut self.buf.gp);
            base.copy_from_slice(&self.buf.xt);
            let eb = model.energy(&base).total() + self.contact_energy(&base);
            self.evaluations += 1;
            let phib = merit(eb, model.volume(&base) - v_target);
            // Below the merit's rounding noise (relative 1e-13, or the absolute floor of
            // `merit_noise`) the Armijo test compares rounding errors: the step is then taken
            // as the model gives it, and the KKT residual of the next iteration judges it.
            let tiny = slope.abs() <= (1e-13 * phib.abs().max(1e-300)).max(noise);
            // The tangential line search starts at the fraction of d_t certified from the base.
            let dt = std::mem::take(&mut self.buf.dt);
            let mut alpha = if ok && eb.is_finite() {
                self.safe_fraction(&base, &dt)
            } else {
                1.0
            };
            self.buf.dt = dt;
            let mut accepted = false;
            // Merit change of the last tangential trial (for the trace).
            let mut last_dphi = f64::NAN;
            if ok && eb.is_finite() && alpha > 0.0 {
                for _ in 0..30 {
                    for ((t, bi), ti) in self.buf.xt.iter_mut().zip(&base).zip(&self.buf.dt) {
                        *t = bi + alpha * ti;
                    }
                    let xt = std::mem::take(&mut self.buf.xt);
                    let et = model.energy(&xt).total() + self.contact_energy(&xt);
                    self.buf.xt = xt;
                    self.evaluations += 1;
                    if et.is_finite() {
                        let phit = merit(et, model.volume(&self.buf.xt) - v_target);
                        last_dphi = phit - phib;
                        if tiny || phit <= phib + 1e-4 * alpha * slope {
                            accepted = true;
                            break;
                        }
                        alpha *= 0.5;
                    } else {
                        alpha *= 0.25;
                    }
                }
            }
            // Restoration: if no tangential step was acceptable but the normal step alone
            // restored the volume (the linearization of a large volume jump can make the
            // tangential model poor), take the normal step and linearize again there.
            let cb = model.volume(&base) - v_target;
            if !accepted && ok && eb.is_finite() && cb.abs() < 0.9 * c.abs() {
                self.buf.xt.copy_from_slice(&base);
                accepted = true;
                alpha = 0.0;
            }
            self.buf.gp = base;
            self.buf.d = d;
            if self.trace {
                let (rebuilds, swept) = self
                    .contact
                    .as_ref()
                    .map_or((0, 0), |c| (c.rebuilds(), c.swept_checks()));
                eprintln!(
                    "  newton it {it}: kkt {kkt:.2e} vol {vol_err:.2e} cg {cg_iters} neg {negative} \
                     alpha {alpha:.3} slope {slope:.3e} merit {phib:.6e} dmerit {last_dphi:.3e} \
                     capped {capped} accepted {accepted} contact {ec:.3e} \
                     list rebuilds {rebuilds} swept checks {swept}"
                );
            }
            if accepted {
                x.copy_from_slice(&self.buf.xt);
                // Every step is symmetric already; this only removes rounding drift.
                Self::symmetrize(model, x);
                fails = 0;
            } else {
                fails += 1;
                if fails > 2 {
                    break (Stop::Stalled, kkt, vol_err, mu, e, ec);
                }
                self.stale = true;
            }
            it += 1;
        };
        Ok(ConstrainedReport {
            method: "newton".into(),
            iterations: it,
            evaluations: self.evaluations,
            seconds: start.elapsed().as_secs_f64(),
            kkt,
            vol_err,
            mu,
            energy,
            penalty: 0.0,
            converged: stop == Stop::Converged,
            stop,
            factorizations: self.factorizations - fact0,
            cg_iterations: cg_total,
            time_factor: self.t_factor - tf0,
            time_solve: self.t_solve.get() - ts0,
            time_gradient: self.t_grad - tg0,
            e_contact,
            contact_pairs: self.contact.as_ref().map_or(0, |c| c.active_pairs()),
            time_contact: self.t_contact - tc0,
            safe_step_cuts: self.cuts - cuts0,
            contact_rebuilds: self.contact.as_ref().map_or(0, |c| c.rebuilds()) - rb0,
            contact_swept_checks: self.contact.as_ref().map_or(0, |c| c.swept_checks()) - sw0,
        })
    }

    /// Truncated projected PCG for the tangential step; result in `buf.dt`. `res` holds the
    /// right-hand side on entry. Returns (iterations, negative curvature met).
    fn projected_cg(
        &mut self,
        x: &[f64],
        mu: f64,
        res: &mut [f64],
        kkt: f64,
        ok: &mut bool,
    ) -> (usize, bool) {
        let o = self.options.clone();
        let eta = kkt.sqrt().clamp(1e-6, self.options.forcing);
        self.buf.dt.fill(0.0);
        let mut z = std::mem::take(&mut self.buf.z);
        z.copy_from_slice(res);
        self.precondition_tangent(&mut z);
        let mut p = std::mem::take(&mut self.buf.p);
        p.copy_from_slice(&z);
        let mut rz = dot(res, &z);
        let rz0 = rz;
        let mut negative = false;
        let mut iters = 0;
        if rz0 > 0.0 {
            for j in 0..o.max_cg {
                iters = j + 1;
                if !self.hess_vec(x, mu, &p, HvTarget::Hp) {
                    *ok = j > 0;
                    break;
                }
                let curv = dot(&p, &self.buf.hp);
                if curv <= 0.0 {
                    // Negative curvature (Steihaug-Toint): go along p, in the descending sense,
                    // to the step bound; the caller caps the step at max_step a and the line
                    // search shortens it if the energy does not drop.
                    negative = true;
                    let vmax = |v: &[f64]| {
                        v.chunks(3)
                            .map(|q| (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt())
                            .fold(0.0, f64::max)
                    };
                    let bound = o.max_step * self.model.a;
                    let room = (bound - vmax(&self.buf.dt)).max(0.25 * bound);
                    let sign = if dot(&self.buf.rhs, &p) >= 0.0 {
                        1.0
                    } else {
                        -1.0
                    };
                    let tau = sign * room / vmax(&p);
                    for (t, pi) in self.buf.dt.iter_mut().zip(&p) {
                        *t += tau * pi;
                    }
                    break;
                }
                let alpha = rz / curv;
                for ((t, pi), (r, hp)) in self
                    .buf
                    .dt
                    .iter_mut()
                    .zip(&p)
                    .zip(res.iter_mut().zip(&self.buf.hp))
                {
                    *t += alpha * pi;
                    *r -= alpha * hp;
                }
                z.copy_from_slice(res);
                self.precondition_tangent(&mut z);
                let rz_new = dot(res, &z);
                if rz_new <= eta * eta * rz0 {
                    break;
                }
                let beta = rz_new / rz;
                for (pi, zi) in p.iter_mut().zip(&z) {
                    *pi = zi + beta * *pi;
                }
                rz = rz_new;
            }
        }
        self.buf.z = z;
        self.buf.p = p;
        (iters, negative)
    }

    /// z = M v: preconditioner projected onto the tangent space of the volume constraint.
    fn precondition_tangent(&self, v: &mut [f64]) {
        self.precondition(v);
        let s = dot(&self.buf.gv, &self.buf.w);
        let t = dot(&self.buf.gv, v) / s;
        for (a, w) in v.iter_mut().zip(&self.buf.w) {
            *a -= t * w;
        }
    }
}

#[derive(Clone, Copy)]
enum HvTarget {
    Hp,
    #[allow(dead_code)]
    Z,
}

/// Absolute rounding noise of the merit function (rho_ex units): each hinge's 1 - cos(theta -
/// theta0) is the difference of two numbers near 1, so it carries an absolute error of about
/// `f64::EPSILON rho_h` whatever its size, and the sum over N_h hinges one of about
/// `EPSILON sqrt(N_h) rho_max`; ten times that. Measured on the first step of the Psi = 1 pore
/// pathway at (R0/a)^2 = 592.4 (E/rho_ex 0.107, 25872 hinges): the merit's change along the
/// Newton direction scattered by +-2e-13 for step lengths down to 1e-7, against 3.6e-13 here,
/// while the model's predicted decrease of the whole step was 8e-14; the Armijo test then failed
/// at random and the solve stalled at kkt 1.8e-6 (tolerance 1e-6).
fn merit_noise(model: &Model) -> f64 {
    let rho_max = model.rho.iter().copied().fold(0.0, f64::max);
    10.0 * f64::EPSILON * (model.hinges.len() as f64).sqrt() * rho_max
}

/// Whether an objective fell from `e_old` to `e_now` by more than `drop` relative to
/// `max(|e_old|, 1)`: the energy condition shared by the stall test (a solve still moving is
/// not stalled) and the cap extension (`max_iterations_moving`).
fn fell(e_old: f64, e_now: f64, drop: f64) -> bool {
    e_old - e_now > drop * e_old.abs().max(1.0)
}

/// Energy parts at a shape (convenience for reports).
pub fn energy_at(model: &Model, x: &[f64]) -> EnergyParts {
    model.energy(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::{label, ApertureSpec, Psi};
    use crate::mesh::Topology;
    use crate::model::testutil::sphere;
    use crate::model::Material;

    /// Three colpi (A_ap/A0 = 1/3) on the level-3 octahedral sphere, gamma 1000, f 0.05: the
    /// rest positions and the model.
    fn tricolpate() -> (Vec<f64>, Model) {
        let mut m = sphere(3);
        let geom = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        }
        .build()
        .unwrap();
        label(&mut m, geom.as_ref());
        let t = Topology::new(&m).unwrap();
        let material = Material {
            gamma: 1000.0,
            f: 0.05,
        };
        let model = Model::new(&m, &t, material).unwrap();
        (m.flat().to_vec(), model)
    }

    #[test]
    fn newton_follows_a_short_pathway_to_tight_tolerance() {
        let (mut x, model) = tricolpate();
        let mut newton = Newton::new(&model, NewtonOptions::default()).unwrap();
        for k in 1..=6 {
            let dv = 0.05 * k as f64;
            let rep = newton.solve(&mut x, model.v0 * (1.0 - dv)).unwrap();
            eprintln!("{dv:.2} {rep:?}");
            assert!(rep.converged, "dv {dv}: {rep:?}");
            assert!(rep.kkt <= 1e-6 && rep.vol_err <= 1e-10);
            assert!(rep.energy.total() > 0.0);
        }
    }

    /// A solve still moving downhill at `max_iterations` goes on to `max_iterations_moving`
    /// along exactly the trajectory it would have followed without the cap; one whose objective
    /// is not falling (by the `stall_energy_drop` test) stops at the cap.
    #[test]
    fn a_solve_still_falling_at_the_cap_goes_on() {
        let (mut x, model) = tricolpate();
        let v_target = model.v0 * 0.9;
        // A relaxed shape at the target volume, shaken: the solve back is downhill all along.
        let rep = Newton::new(&model, NewtonOptions::default())
            .unwrap()
            .solve(&mut x, v_target)
            .unwrap();
        assert!(rep.converged, "{rep:?}");
        let mut rng = crate::rng::Rng::new(7);
        let h = 0.2 * model.a;
        for xi in x.iter_mut() {
            *xi += rng.range(-h, h);
        }
        let options = |cap: usize, moving: usize, drop: f64| NewtonOptions {
            max_iterations: cap,
            max_iterations_moving: moving,
            stall_window: 2,
            stall_energy_drop: drop,
            ..Default::default()
        };
        let run = |o: NewtonOptions| {
            let mut y = x.clone();
            let rep = Newton::new(&model, o)
                .unwrap()
                .solve(&mut y, v_target)
                .unwrap();
            (rep, y)
        };
        let (free, y_free) = run(options(200, 200, 0.0));
        assert!(free.converged, "{free:?}");
        assert!(free.iterations >= 4, "too easy to test the cap: {free:?}");
        let (capped, _) = run(options(2, 2, 0.0));
        assert_eq!((capped.stop, capped.iterations), (Stop::MaxIterations, 2));
        let (extended, y_ext) = run(options(2, 1000, 0.0));
        assert!(extended.converged, "{extended:?}");
        assert_eq!(extended.iterations, free.iterations);
        assert_eq!(y_ext, y_free, "the extension changed the trajectory");
        // No relative drop counts as falling: the cap holds.
        let (held, _) = run(options(2, 1000, 1e9));
        assert_eq!((held.stop, held.iterations), (Stop::MaxIterations, 2));
    }
}
