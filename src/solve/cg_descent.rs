//! Hager-Zhang nonlinear conjugate gradient (CG_DESCENT), and the Hager-Zhang line search shared
//! with [`super::lbfgs`].
//!
//! References: W. W. Hager and H. Zhang, "A new conjugate gradient method with guaranteed descent
//! and an efficient line search", SIAM J. Optim. 16 (2005) 170-192; and "Algorithm 851:
//! CG_DESCENT, a conjugate gradient method with guaranteed descent", ACM TOMS 32 (2006) 113-137.
//! This is an independent implementation from the papers' descriptions.
//!
//! # Method
//!
//! Iterates `x_{k+1} = x_k + alpha_k d_k`, `d_0 = -g_0`, and
//! `d_{k+1} = -g_{k+1} + beta_k d_k` with the Hager-Zhang choice (computed by `hz_beta`)
//!
//! ```text
//! y_k      = g_{k+1} - g_k
//! beta^N_k = (y_k - 2 d_k |y_k|^2 / (d_k.y_k)) . g_{k+1} / (d_k.y_k)
//! eta_k    = -1 / (|d_k| min(eta, |g_k|))            (|.| = Euclidean norm, eta = 0.01)
//! beta_k   = max(beta^N_k, eta_k)
//! ```
//!
//! The direction is reset to steepest descent `d = -g` whenever `d_k.y_k <= 0`, `beta` is not
//! finite, or the new direction is not a descent direction (`g.d >= 0`).
//!
//! # Line search (shared with L-BFGS)
//!
//! With `phi(alpha) = f(x_k + alpha d_k)`, a step is accepted when either
//!
//! * (T1, standard Wolfe) `phi(alpha) - phi(0) <= delta alpha phi'(0)` and
//!   `phi'(alpha) >= sigma phi'(0)`, or
//! * (T2, approximate Wolfe, only when allowed) `(2 delta - 1) phi'(0) >= phi'(alpha) >=
//!   sigma phi'(0)` and `phi(alpha) <= phi(0) + epsilon_k`, with `epsilon_k = epsilon |f(x_k)|`
//!   (the 2005 paper's choice; the 2006 paper uses the running average `C_k` below instead).
//!
//! Every evaluated trial point is tested against these conditions, and the first one that passes
//! is accepted. The search is the 2005/2006 procedure: `bracket` (expansion by `rho = 5` until
//! `phi' >= 0` or `phi > phi(0) + epsilon_k`), then repeated `secant^2` steps, with a bisection
//! `update` whenever an interval fails to shrink by the factor `gamma = 0.66`; the `update`
//! procedure splits with `theta = 0.5` when the value rises above `phi(0) + epsilon_k` while the
//! slope is still negative. (In `bracket`, that splitting starts from the last expansion point
//! that was still good rather than from 0; both satisfy the preconditions of the split.)
//!
//! Approximate Wolfe is controlled by [`WolfeMode`]. The default ([`WolfeMode::Adaptive`]) is the
//! 2006 paper's switch: only T1 is used until `|f_{k+1} - f_k| <= omega C_k` (`omega = 1e-3`),
//! where `C_k` is the running average `Q_{k+1} = 1 + Delta Q_k`, `C_{k+1} = C_k + (|f_{k+1}| -
//! C_k) / Q_{k+1}` (`Delta = 0.7`, `Q_0 = 0`, `C_0 = |f_0|`); from then on T2 is also accepted.
//! As in the authors' code, a failed standard-Wolfe search also switches on approximate Wolfe
//! (permanently) and is retried.
//!
//! Initial trial step (2006 paper, I0-I2): for the first iteration (or after a restart forced by a
//! failed search) `psi0 |x|_inf / |d|_inf` (`psi0 = 0.01`), or `psi0 |f| / |phi'(0)|` if `x = 0`,
//! or 1 if also `f = 0`. Afterwards, if the quad step is enabled, `phi` is evaluated at
//! `psi1 alpha_{k-1}` (`psi1 = 0.1`); if that does not increase `phi` and the quadratic
//! interpolating `phi(0), phi'(0)` and that value is strictly convex, its minimizer is the trial
//! step; otherwise `psi2 alpha_{k-1}` (`psi2 = 2`). The quad step is skipped after an iteration
//! whose relative change of `f` was below `quad_cutoff = 1e-12` (as in the authors' code), since
//! the interpolation is then dominated by rounding. L-BFGS uses the unit step instead after its
//! first iteration.
//!
//! # The non-finite domain
//!
//! A trial point whose value or directional derivative is not finite is treated as lying outside
//! the domain with value `+inf`: in `bracket` and `update` it becomes the upper end of the
//! `theta`-splitting loop, so the step is halved back towards the last good point until a finite
//! point is found. It is never accepted. Bracket endpoints are always finite points.
//!
//! # Failures and stalls
//!
//! Each line search has at most `max_line_search_evals` evaluations (including the quad-step
//! probe). If it ends without an acceptable point: (1) if approximate Wolfe was not yet allowed
//! (and the mode permits it), it is switched on and the search retried; (2) else, if some trial
//! point decreased `f`, the best such point is taken (reported as [`StepKind::Fallback`]);
//! (3) else, if the direction was not steepest descent, the method restarts with `d = -g`
//! (L-BFGS: `-gamma g` with its memory cleared) and retries; (4) else the solve returns
//! [`Stop::Stalled`]. The solve also returns `Stalled` after `stall_iterations` consecutive
//! iterations without a strict decrease of `f`.
//!
//! # Stopping and the residual
//!
//! The solve stops with [`Stop::Converged`] when `||g||_inf <= max(gtol, gtol_rel * gtol_scale)`
//! (checked at `x_0` and after every iteration); `gtol_scale` is supplied by the caller (e.g. a
//! typical force magnitude or `||g_0||_inf`). [`SolveReport::residual`] is `||g||_inf`, the
//! largest absolute gradient component at the returned point, **not normalized** (same units as
//! `f` per unit of `x`). `Stop::MaxIterations` is returned when `max_iterations` iterations were
//! done or when the optional time limit is exceeded (checked once per iteration). `Stop::NonFinite`
//! is returned only if the starting point itself has a non-finite value or gradient.
//! [`SolveReport::evaluations`] counts every `value_grad` call. The returned `x` is always the
//! last accepted iterate.
//!
//! # Options and defaults ([`Options`])
//!
//! | field | default | meaning |
//! |---|---|---|
//! | `max_iterations` | 10 000 | cap on accepted steps |
//! | `gtol` | 1e-8 | absolute tolerance on `\|\|g\|\|_inf` |
//! | `gtol_rel`, `gtol_scale` | 0, 1 | relative tolerance and its caller-given scale |
//! | `max_line_search_evals` | 50 | evaluations per line search (quad probe included) |
//! | `time_limit_seconds` | none | wall-time cap (reported as `MaxIterations`) |
//! | `stall_iterations` | 50 | consecutive non-decreasing iterations before `Stalled` (0 = off) |
//! | `wolfe` | `Adaptive` | approximate-Wolfe policy |
//! | `eta` | 0.01 | CG lower-bound parameter |
//! | `memory` | 10 | L-BFGS pairs |
//! | `line_search` | see [`LineSearchParams`] | delta 0.1, sigma 0.9, epsilon 1e-6, theta 0.5, gamma 0.66, rho 5, psi0 0.01, psi1 0.1, psi2 2, quad step on, quad_cutoff 1e-12, omega 1e-3, Delta 0.7 |
//!
//! # Memory
//!
//! All work vectors (four of length `n` for the driver, plus the L-BFGS history) are allocated
//! once before the iteration loop; the loop itself does not allocate.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{Objective, SolveReport, Stop};

/// When the line search may accept the approximate Wolfe conditions (T2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WolfeMode {
    /// Standard Wolfe first; switch to approximate Wolfe permanently when the objective stops
    /// changing (`|f_{k+1} - f_k| <= omega C_k`) or when a standard-Wolfe search fails (default).
    #[default]
    Adaptive,
    /// Always accept approximate Wolfe points as well.
    Always,
    /// Never accept approximate Wolfe points (standard Wolfe only).
    StandardOnly,
}

/// Constants of the Hager-Zhang line search (defaults are the papers' values).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LineSearchParams {
    /// Sufficient-decrease constant `delta` (default 0.1).
    pub delta: f64,
    /// Curvature constant `sigma` (default 0.9).
    pub sigma: f64,
    /// `epsilon` in `epsilon_k = epsilon |f_k|`, the allowed increase for approximate Wolfe and
    /// the bracketing level (default 1e-6).
    pub epsilon: f64,
    /// Split fraction `theta` in `update` (default 0.5).
    pub theta: f64,
    /// Required interval shrink factor `gamma` per secant^2 step (default 0.66).
    pub gamma: f64,
    /// Bracket expansion factor `rho` (default 5).
    pub rho: f64,
    /// First-step factor `psi0` (default 0.01).
    pub psi0: f64,
    /// Quad-step probe factor `psi1` (default 0.1).
    pub psi1: f64,
    /// Step growth factor `psi2` when no quad step (default 2).
    pub psi2: f64,
    /// Use the quadratic-interpolation initial step (default true).
    pub quad_step: bool,
    /// Skip the quad step when `|f_{k+1} - f_k| <= quad_cutoff |f_k|` (default 1e-12).
    pub quad_cutoff: f64,
    /// `omega` in the approximate-Wolfe switch `|f_{k+1} - f_k| <= omega C_k` (default 1e-3).
    pub omega: f64,
    /// Decay `Delta` of the running average `C_k` of `|f|` (default 0.7).
    pub average_decay: f64,
}

impl Default for LineSearchParams {
    fn default() -> Self {
        Self {
            delta: 0.1,
            sigma: 0.9,
            epsilon: 1e-6,
            theta: 0.5,
            gamma: 0.66,
            rho: 5.0,
            psi0: 0.01,
            psi1: 0.1,
            psi2: 2.0,
            quad_step: true,
            quad_cutoff: 1e-12,
            omega: 1e-3,
            average_decay: 0.7,
        }
    }
}

/// Options shared by [`cg_descent`] and [`super::lbfgs::lbfgs`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Options {
    /// Maximum number of outer iterations (accepted steps) (default 10_000).
    pub max_iterations: usize,
    /// Absolute gradient tolerance: converged when `||g||_inf <= gtol` (default 1e-8).
    pub gtol: f64,
    /// Relative gradient tolerance: converged when `||g||_inf <= gtol_rel * gtol_scale`
    /// (default 0, i.e. off). The effective tolerance is `max(gtol, gtol_rel * gtol_scale)`.
    pub gtol_rel: f64,
    /// Caller-supplied scale for `gtol_rel`, e.g. a typical force or `||g_0||_inf` (default 1).
    pub gtol_scale: f64,
    /// Maximum objective evaluations per line search, including the quad-step probe
    /// (default 50).
    pub max_line_search_evals: usize,
    /// Wall-time limit in seconds, checked once per iteration; exceeding it returns
    /// `Stop::MaxIterations` (default None).
    pub time_limit_seconds: Option<f64>,
    /// Return `Stop::Stalled` after this many consecutive iterations without a strict decrease
    /// of `f`; 0 disables (default 50).
    pub stall_iterations: usize,
    /// When approximate Wolfe steps are accepted (default [`WolfeMode::Adaptive`]).
    pub wolfe: WolfeMode,
    /// Line-search constants.
    pub line_search: LineSearchParams,
    /// CG only: `eta` in the lower bound `eta_k` on beta (default 0.01).
    pub eta: f64,
    /// L-BFGS only: number of stored correction pairs `m` (default 10).
    pub memory: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_iterations: 10_000,
            gtol: 1e-8,
            gtol_rel: 0.0,
            gtol_scale: 1.0,
            max_line_search_evals: 50,
            time_limit_seconds: None,
            stall_iterations: 50,
            wolfe: WolfeMode::Adaptive,
            line_search: LineSearchParams::default(),
            eta: 0.01,
            memory: 10,
        }
    }
}

impl Options {
    /// The effective gradient tolerance `max(gtol, gtol_rel * gtol_scale)`.
    pub fn tolerance(&self) -> f64 {
        self.gtol.max(self.gtol_rel * self.gtol_scale)
    }
}

/// How an accepted step was accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    /// Standard Wolfe conditions (T1) hold.
    Wolfe,
    /// Approximate Wolfe conditions (T2) hold.
    ApproxWolfe,
    /// No Wolfe point found; the best decreasing trial point was taken.
    Fallback,
}

/// Per-iteration information passed to the monitor of [`cg_descent_monitored`] /
/// [`super::lbfgs::lbfgs_monitored`]; enough to check the Wolfe conditions of every step.
#[derive(Clone, Copy, Debug)]
pub struct StepInfo<'a> {
    /// Number of completed iterations (1 for the first step).
    pub iteration: usize,
    /// Accepted step length.
    pub alpha: f64,
    /// `phi(0) = f(x_k)`.
    pub phi0: f64,
    /// `phi'(0) = g_k . d_k`.
    pub dphi0: f64,
    /// `phi(alpha) = f(x_{k+1})`.
    pub phi: f64,
    /// `phi'(alpha) = g_{k+1} . d_k`.
    pub dphi: f64,
    /// `epsilon_k` used by this line search.
    pub eps_k: f64,
    /// Whether approximate Wolfe was allowed in the accepting search.
    pub approx_allowed: bool,
    /// How the step was accepted.
    pub kind: StepKind,
    /// Evaluations spent on this step (quad probe, retries and re-evaluation included).
    pub evaluations: usize,
    /// `||g_{k+1}||_inf`.
    pub grad_inf: f64,
    /// Whether the next direction is a restart (steepest descent).
    pub restarted: bool,
    /// The new iterate `x_{k+1}`.
    pub x: &'a [f64],
}

/// Hager-Zhang CG_DESCENT: minimizes `obj` starting from `x`, leaving the final iterate in `x`.
/// See the module docs for the algorithm, the tolerances and the meaning of the report.
///
/// # Panics
/// If `x.len() != obj.dim()`.
pub fn cg_descent<O: Objective + ?Sized>(
    obj: &mut O,
    x: &mut [f64],
    opts: &Options,
) -> SolveReport {
    cg_descent_monitored(obj, x, opts, |_| {})
}

/// [`cg_descent`] with a monitor called after every accepted step.
pub fn cg_descent_monitored<O, M>(
    obj: &mut O,
    x: &mut [f64],
    opts: &Options,
    monitor: M,
) -> SolveReport
where
    O: Objective + ?Sized,
    M: FnMut(&StepInfo<'_>),
{
    let mut rule = HzCg { eta: opts.eta };
    minimize(obj, x, opts, &mut rule, monitor)
}

/// The Hager-Zhang beta with its lower bound, from the scalar products of one step:
/// `dy = d_k.y_k`, `yy = |y_k|^2`, `yg = y_k.g_{k+1}`, `dg = d_k.g_{k+1}`, `d_norm = |d_k|`,
/// `g_old_norm = |g_k|`. Returns `max(beta^N, eta_k)` with
/// `beta^N = (yg - 2 yy dg / dy) / dy` and `eta_k = -1 / (d_norm min(eta, g_old_norm))`.
/// The caller must check `dy > 0` and the finiteness of the result.
pub(crate) fn hz_beta(
    dy: f64,
    yy: f64,
    yg: f64,
    dg: f64,
    d_norm: f64,
    g_old_norm: f64,
    eta: f64,
) -> f64 {
    let beta_n = (yg - 2.0 * yy * dg / dy) / dy;
    let eta_k = -1.0 / (d_norm * eta.min(g_old_norm));
    beta_n.max(eta_k)
}

// ---------------------------------------------------------------------------------------------
// Small vector helpers.

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `slope < 0`, false for NaN.
#[inline]
fn is_descent(slope: f64) -> bool {
    slope < 0.0
}

#[inline]
pub(crate) fn inf_norm(a: &[f64]) -> f64 {
    // NaN-propagating: a NaN component makes the norm NaN.
    a.iter().fold(0.0_f64, |m, &v| {
        if v.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(v.abs())
        }
    })
}

// ---------------------------------------------------------------------------------------------
// The Hager-Zhang line search.

/// A point on the search line: step, value, directional derivative. Non-finite points are stored
/// with `f = +inf`, `g = NaN`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Pt {
    pub a: f64,
    pub f: f64,
    pub g: f64,
}

impl Pt {
    fn valid(&self) -> bool {
        self.f.is_finite()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum LsStatus {
    Wolfe,
    ApproxWolfe,
    Failed,
}

/// Result of one line search.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LsOutcome {
    pub status: LsStatus,
    /// The accepted point, or (if `Failed`) the best finite trial point (or `a = 0` if none).
    pub point: Pt,
    /// Whether `point` was the last point evaluated (so the trial buffers hold it).
    pub point_is_last: bool,
    pub evals: usize,
}

enum Done {
    Accept(Pt, LsStatus),
    Fail,
}

struct HzSearch<'p, F> {
    phi: F,
    p: &'p LineSearchParams,
    phi0: f64,
    dphi0: f64,
    fmax: f64,
    approx: bool,
    max_evals: usize,
    evals: usize,
    best: Pt,
    last_a: f64,
}

impl<F: FnMut(f64) -> (f64, f64)> HzSearch<'_, F> {
    fn wolfe(&self, p: &Pt) -> Option<LsStatus> {
        let curv = p.g >= self.p.sigma * self.dphi0;
        if curv && p.f - self.phi0 <= self.p.delta * p.a * self.dphi0 {
            return Some(LsStatus::Wolfe);
        }
        if self.approx && curv && (2.0 * self.p.delta - 1.0) * self.dphi0 >= p.g && p.f <= self.fmax
        {
            return Some(LsStatus::ApproxWolfe);
        }
        None
    }

    fn probe(&mut self, a: f64) -> Result<Pt, Done> {
        if self.evals >= self.max_evals || a <= 0.0 || !a.is_finite() {
            return Err(Done::Fail);
        }
        let (f, g) = (self.phi)(a);
        self.evals += 1;
        self.last_a = a;
        if !f.is_finite() || !g.is_finite() {
            return Ok(Pt {
                a,
                f: f64::INFINITY,
                g: f64::NAN,
            });
        }
        let p = Pt { a, f, g };
        if f < self.best.f {
            self.best = p;
        }
        match self.wolfe(&p) {
            Some(s) => Err(Done::Accept(p, s)),
            None => Ok(p),
        }
    }

    /// `update(a, b, c)` of the 2005 paper (U0-U3). `a`, `b` finite with `phi'(a) < 0`,
    /// `phi(a) <= fmax`, `phi'(b) >= 0`.
    fn update(&mut self, a: Pt, b: Pt, c: f64) -> Result<(Pt, Pt), Done> {
        if !(c > a.a && c < b.a) {
            return Ok((a, b));
        }
        let pc = self.probe(c)?;
        if pc.valid() && pc.g >= 0.0 {
            return Ok((a, pc));
        }
        if pc.valid() && pc.f <= self.fmax {
            return Ok((pc, b));
        }
        self.split(a, pc)
    }

    /// U3: `a` good (`phi' < 0`, `phi <= fmax`), `b` bad (`phi' < 0` and `phi > fmax`, or
    /// non-finite). Splits with `theta` until a point with `phi' >= 0` is found.
    fn split(&mut self, mut a: Pt, mut b: Pt) -> Result<(Pt, Pt), Done> {
        loop {
            if b.a - a.a <= f64::EPSILON * b.a {
                return Err(Done::Fail);
            }
            let d = (1.0 - self.p.theta) * a.a + self.p.theta * b.a;
            let pd = self.probe(d)?;
            if pd.valid() && pd.g >= 0.0 {
                return Ok((a, pd));
            }
            if pd.valid() && pd.f <= self.fmax {
                a = pd;
            } else {
                b = pd;
            }
        }
    }

    /// `bracket(c)` (B0-B3).
    fn bracket(&mut self, mut c: f64) -> Result<(Pt, Pt), Done> {
        let mut good = Pt {
            a: 0.0,
            f: self.phi0,
            g: self.dphi0,
        };
        loop {
            let pc = self.probe(c)?;
            if !pc.valid() {
                return self.split(good, pc);
            }
            if pc.g >= 0.0 {
                return Ok((good, pc));
            }
            if pc.f > self.fmax {
                return self.split(good, pc);
            }
            good = pc;
            c *= self.p.rho;
        }
    }

    fn secant(a: &Pt, b: &Pt) -> f64 {
        (a.a * b.g - b.a * a.g) / (b.g - a.g)
    }

    /// `secant^2(a, b)` (S1-S4).
    fn secant2(&mut self, a: Pt, b: Pt) -> Result<(Pt, Pt), Done> {
        let c = Self::secant(&a, &b);
        let (na, nb) = self.update(a, b, c)?;
        let cbar = if c == nb.a {
            Self::secant(&b, &nb)
        } else if c == na.a {
            Self::secant(&a, &na)
        } else {
            return Ok((na, nb));
        };
        self.update(na, nb, cbar)
    }

    fn search(&mut self, c: f64) -> Result<(), Done> {
        let (mut a, mut b) = self.bracket(c)?;
        loop {
            let width = b.a - a.a;
            if width <= f64::EPSILON * b.a {
                return Err(Done::Fail);
            }
            let (mut na, mut nb) = self.secant2(a, b)?;
            if nb.a - na.a > self.p.gamma * width {
                let mid = 0.5 * (na.a + nb.a);
                (na, nb) = self.update(na, nb, mid)?;
            }
            a = na;
            b = nb;
        }
    }
}

/// Runs the Hager-Zhang line search on `phi(alpha) -> (value, derivative)` from the trial step
/// `c`. `phi0`, `dphi0 < 0` are the value and slope at 0, `eps_k` the approximate-Wolfe
/// allowance, `approx` whether T2 may be accepted.
#[allow(clippy::too_many_arguments)]
pub(crate) fn hz_line_search<F: FnMut(f64) -> (f64, f64)>(
    phi: F,
    phi0: f64,
    dphi0: f64,
    eps_k: f64,
    c: f64,
    approx: bool,
    params: &LineSearchParams,
    max_evals: usize,
) -> LsOutcome {
    let mut s = HzSearch {
        phi,
        p: params,
        phi0,
        dphi0,
        fmax: phi0 + eps_k,
        approx,
        max_evals,
        evals: 0,
        best: Pt {
            a: 0.0,
            f: phi0,
            g: dphi0,
        },
        last_a: f64::NAN,
    };
    let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
    let (status, point) = match s.search(c) {
        Err(Done::Accept(p, st)) => (st, p),
        Err(Done::Fail) | Ok(()) => (LsStatus::Failed, s.best),
    };
    LsOutcome {
        status,
        point,
        point_is_last: point.a == s.last_a,
        evals: s.evals,
    }
}

// ---------------------------------------------------------------------------------------------
// The generic driver shared by CG_DESCENT and L-BFGS.

/// Data of one accepted step handed to a [`DirectionRule`].
pub(crate) struct StepCtx<'a> {
    pub x_old: &'a [f64],
    pub x_new: &'a [f64],
    pub g_old: &'a [f64],
    pub g_new: &'a [f64],
    /// `g_old . d` (`phi'(0)`).
    pub dphi0: f64,
    /// `g_new . d` (`phi'(alpha)`).
    pub dphi: f64,
}

/// How a method chooses its search direction.
pub(crate) trait DirectionRule {
    /// Forget curvature information and write the restart direction (`-H0 g`) into `d`.
    fn restart(&mut self, g: &[f64], d: &mut [f64]);
    /// After an accepted step: `d` holds the old direction; overwrite it with the new one.
    /// Returning false requests a restart.
    fn next_direction(&mut self, step: &StepCtx<'_>, d: &mut [f64]) -> bool;
    /// Whether the first trial step should be 1 (a scaled quasi-Newton direction) rather than
    /// the CG_DESCENT initial-step rule.
    fn unit_step(&self) -> bool {
        false
    }
}

/// The CG_DESCENT direction rule.
struct HzCg {
    eta: f64,
}

impl DirectionRule for HzCg {
    fn restart(&mut self, g: &[f64], d: &mut [f64]) {
        for (di, gi) in d.iter_mut().zip(g) {
            *di = -gi;
        }
    }

    fn next_direction(&mut self, s: &StepCtx<'_>, d: &mut [f64]) -> bool {
        let (mut yy, mut yg, mut dd, mut gg_old) = (0.0, 0.0, 0.0, 0.0);
        for ((&go, &gn), &di) in s.g_old.iter().zip(s.g_new).zip(d.iter()) {
            let y = gn - go;
            yy += y * y;
            yg += y * gn;
            dd += di * di;
            gg_old += go * go;
        }
        let dy = s.dphi - s.dphi0;
        if dy.is_nan() || dy <= 0.0 {
            return false;
        }
        let beta = hz_beta(dy, yy, yg, s.dphi, dd.sqrt(), gg_old.sqrt(), self.eta);
        if !beta.is_finite() {
            return false;
        }
        for (di, &gn) in d.iter_mut().zip(s.g_new) {
            *di = -gn + beta * *di;
        }
        true
    }
}

/// Generic descent driver: line search, acceptance, retries, stopping, reporting.
pub(crate) fn minimize<O, R, M>(
    obj: &mut O,
    x: &mut [f64],
    opts: &Options,
    rule: &mut R,
    mut monitor: M,
) -> SolveReport
where
    O: Objective + ?Sized,
    R: DirectionRule,
    M: FnMut(&StepInfo<'_>),
{
    let n = x.len();
    assert_eq!(
        n,
        obj.dim(),
        "x has length {n} but the objective has dimension {}",
        obj.dim()
    );
    let start = Instant::now();
    let ls = &opts.line_search;
    let tol = opts.tolerance();

    let mut g = vec![0.0; n];
    let mut d = vec![0.0; n];
    let mut xt = vec![0.0; n];
    let mut gt = vec![0.0; n];

    let mut f = obj.value_grad(x, &mut g);
    let mut evals = 1usize;
    let mut ginf = inf_norm(&g);
    let mut iterations = 0usize;

    let report = |stop: Stop, iterations: usize, evals: usize, f: f64, ginf: f64| SolveReport {
        iterations,
        evaluations: evals,
        seconds: start.elapsed().as_secs_f64(),
        residual: ginf,
        value: f,
        stop,
    };

    if !f.is_finite() || !ginf.is_finite() {
        return report(Stop::NonFinite, 0, evals, f, ginf);
    }

    rule.restart(&g, &mut d);
    let mut dphi0 = dot(&g, &d);
    let mut d_is_restart = true;
    let mut approx = opts.wolfe == WolfeMode::Always;
    let mut q_avg = 0.0_f64;
    let mut c_avg = f.abs();
    let mut alpha_prev: Option<f64> = None;
    let mut quad_ok = true;
    let mut no_decrease = 0usize;

    loop {
        if ginf <= tol {
            return report(Stop::Converged, iterations, evals, f, ginf);
        }
        if iterations >= opts.max_iterations {
            return report(Stop::MaxIterations, iterations, evals, f, ginf);
        }
        if let Some(limit) = opts.time_limit_seconds {
            if start.elapsed().as_secs_f64() > limit {
                return report(Stop::MaxIterations, iterations, evals, f, ginf);
            }
        }
        if !is_descent(dphi0) {
            rule.restart(&g, &mut d);
            dphi0 = dot(&g, &d);
            d_is_restart = true;
            if !is_descent(dphi0) {
                return report(Stop::Stalled, iterations, evals, f, ginf);
            }
        }

        let eps_k = ls.epsilon * f.abs();
        let mut step_evals = 0usize;
        // Line search with retries; ends with the accepted point in (xt, gt).
        let (pt, kind) = loop {
            let x_ro: &[f64] = x;
            let d_ro: &[f64] = &d;
            let mut phi = |alpha: f64| -> (f64, f64) {
                for ((t, &xi), &di) in xt.iter_mut().zip(x_ro).zip(d_ro) {
                    *t = xi + alpha * di;
                }
                let v = obj.value_grad(&xt, &mut gt);
                (v, dot(&gt, d_ro))
            };

            // Initial trial step.
            let mut probe_evals = 0usize;
            let c = if rule.unit_step() {
                1.0
            } else if let Some(ap) = alpha_prev {
                let mut c = ls.psi2 * ap;
                if ls.quad_step && quad_ok {
                    let r = ls.psi1 * ap;
                    let (fr, _) = phi(r);
                    probe_evals += 1;
                    if fr.is_finite() && fr <= f {
                        let curv = (fr - f - dphi0 * r) / (r * r);
                        if curv > 0.0 {
                            c = -dphi0 / (2.0 * curv);
                        }
                    }
                }
                c
            } else {
                let xinf = inf_norm(x_ro);
                let dinf = inf_norm(d_ro);
                if xinf > 0.0 && dinf > 0.0 {
                    ls.psi0 * xinf / dinf
                } else if f != 0.0 {
                    ls.psi0 * f.abs() / dphi0.abs()
                } else {
                    1.0
                }
            };

            let budget = opts
                .max_line_search_evals
                .saturating_sub(probe_evals)
                .max(1);
            let out = hz_line_search(&mut phi, f, dphi0, eps_k, c, approx, ls, budget);
            step_evals += probe_evals + out.evals;
            match out.status {
                LsStatus::Wolfe => break (out.point, StepKind::Wolfe),
                LsStatus::ApproxWolfe => break (out.point, StepKind::ApproxWolfe),
                LsStatus::Failed => {}
            }
            if !approx && opts.wolfe == WolfeMode::Adaptive {
                approx = true;
                continue;
            }
            if out.point.f < f && out.point.a > 0.0 {
                if !out.point_is_last {
                    let _ = phi(out.point.a);
                    step_evals += 1;
                }
                break (out.point, StepKind::Fallback);
            }
            if !d_is_restart {
                rule.restart(&g, &mut d);
                dphi0 = dot(&g, &d);
                d_is_restart = true;
                alpha_prev = None;
                if dphi0 < 0.0 {
                    continue;
                }
            }
            evals += step_evals;
            return report(Stop::Stalled, iterations, evals, f, ginf);
        };
        evals += step_evals;

        let f_new = pt.f;
        let dphi0_step = dphi0;
        let approx_step = approx;
        let ok = rule.next_direction(
            &StepCtx {
                x_old: x,
                x_new: &xt,
                g_old: &g,
                g_new: &gt,
                dphi0,
                dphi: pt.g,
            },
            &mut d,
        );
        x.copy_from_slice(&xt);
        std::mem::swap(&mut g, &mut gt);
        let mut restarted = false;
        if ok {
            dphi0 = dot(&g, &d);
        }
        if !ok || !is_descent(dphi0) {
            rule.restart(&g, &mut d);
            dphi0 = dot(&g, &d);
            restarted = true;
        }
        d_is_restart = restarted;
        ginf = inf_norm(&g);
        iterations += 1;

        let change = (f_new - f).abs();
        if opts.wolfe == WolfeMode::Adaptive && !approx && change <= ls.omega * c_avg {
            approx = true;
        }
        q_avg = 1.0 + q_avg * ls.average_decay;
        c_avg += (f_new.abs() - c_avg) / q_avg;
        quad_ok = change > ls.quad_cutoff * f.abs();
        if f_new < f {
            no_decrease = 0;
        } else {
            no_decrease += 1;
        }
        monitor(&StepInfo {
            iteration: iterations,
            alpha: pt.a,
            phi0: f,
            dphi0: dphi0_step,
            phi: f_new,
            dphi: pt.g,
            eps_k,
            approx_allowed: approx_step,
            kind,
            evaluations: step_evals,
            grad_inf: ginf,
            restarted,
            x,
        });
        f = f_new;
        alpha_prev = Some(pt.a);
        if opts.stall_iterations > 0 && no_decrease >= opts.stall_iterations {
            return report(Stop::Stalled, iterations, evals, f, ginf);
        }
    }
}

/// Test problems shared by the CG and L-BFGS tests.
#[cfg(test)]
pub(crate) mod testfns {
    use super::{LineSearchParams, StepInfo, StepKind};
    use crate::solve::Objective;

    /// Extended Rosenbrock (More-Garbow-Hillstrom): `sum 100 (x_{2i} - x_{2i-1}^2)^2 +
    /// (1 - x_{2i-1})^2`, minimum 0 at all ones; standard start `(-1.2, 1, -1.2, 1, ...)`.
    pub struct Rosenbrock {
        pub n: usize,
        pub evals: usize,
    }

    impl Rosenbrock {
        pub fn new(n: usize) -> Self {
            assert!(n % 2 == 0);
            Self { n, evals: 0 }
        }
        pub fn start(&self) -> Vec<f64> {
            (0..self.n)
                .map(|i| if i % 2 == 0 { -1.2 } else { 1.0 })
                .collect()
        }
    }

    impl Objective for Rosenbrock {
        fn dim(&self) -> usize {
            self.n
        }
        fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            self.evals += 1;
            let mut f = 0.0;
            for i in (0..self.n).step_by(2) {
                let (a, b) = (x[i], x[i + 1]);
                let t = b - a * a;
                let u = 1.0 - a;
                f += 100.0 * t * t + u * u;
                g[i] = -400.0 * a * t - 2.0 * u;
                g[i + 1] = 200.0 * t;
            }
            f
        }
    }

    /// `0.5 sum lambda_i x_i^2` with `lambda_i` log-spaced in `[1, cond]`.
    pub struct Quadratic {
        pub lambda: Vec<f64>,
    }

    impl Quadratic {
        pub fn new(n: usize, cond: f64) -> Self {
            let lambda = (0..n)
                .map(|i| cond.powf(i as f64 / (n - 1) as f64))
                .collect();
            Self { lambda }
        }
    }

    impl Objective for Quadratic {
        fn dim(&self) -> usize {
            self.lambda.len()
        }
        fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            let mut f = 0.0;
            for ((gi, &xi), &l) in g.iter_mut().zip(x).zip(&self.lambda) {
                *gi = l * xi;
                f += 0.5 * l * xi * xi;
            }
            f
        }
    }

    /// `sum (x_i + 1)^2 - mu ln x_i`, NaN if any `x_i <= 0`. Minimizer
    /// `x* = (-1 + sqrt(1 + 2 mu)) / 2` in every coordinate.
    pub struct Barrier {
        pub n: usize,
        pub mu: f64,
        pub nonfinite: usize,
    }

    impl Barrier {
        pub fn xstar(&self) -> f64 {
            (-1.0 + (1.0 + 2.0 * self.mu).sqrt()) / 2.0
        }
    }

    impl Objective for Barrier {
        fn dim(&self) -> usize {
            self.n
        }
        fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            if x.iter().any(|&v| v <= 0.0) {
                self.nonfinite += 1;
                g.fill(f64::NAN);
                return f64::NAN;
            }
            let mut f = 0.0;
            for (gi, &xi) in g.iter_mut().zip(x) {
                f += (xi + 1.0).powi(2) - self.mu * xi.ln();
                *gi = 2.0 * (xi + 1.0) - self.mu / xi;
            }
            f
        }
    }

    /// `sum (x_i - c)^2` on the open box `lo < x_i < hi`, `+inf` outside.
    pub struct BoxedQuadratic {
        pub n: usize,
        pub c: f64,
        pub lo: f64,
        pub hi: f64,
        pub nonfinite: usize,
    }

    impl Objective for BoxedQuadratic {
        fn dim(&self) -> usize {
            self.n
        }
        fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
            if x.iter().any(|&v| v <= self.lo || v >= self.hi) {
                self.nonfinite += 1;
                g.fill(0.0);
                return f64::INFINITY;
            }
            let mut f = 0.0;
            for (gi, &xi) in g.iter_mut().zip(x) {
                f += (xi - self.c).powi(2);
                *gi = 2.0 * (xi - self.c);
            }
            f
        }
    }

    /// Checks that every accepted step satisfies T1, or T2 when it was allowed, and that the
    /// reported `phi` is the objective at the new iterate.
    pub(crate) fn check_wolfe_steps<O: Objective>(obj: &mut O, steps: &[StoredStep]) {
        let p = LineSearchParams::default();
        let mut g = vec![0.0; obj.dim()];
        for s in steps {
            assert!(s.alpha > 0.0);
            assert!(
                s.dphi0 < 0.0,
                "not a descent direction at step {}",
                s.iteration
            );
            let t1 = s.phi - s.phi0 <= p.delta * s.alpha * s.dphi0 && s.dphi >= p.sigma * s.dphi0;
            let t2 = (2.0 * p.delta - 1.0) * s.dphi0 >= s.dphi
                && s.dphi >= p.sigma * s.dphi0
                && s.phi <= s.phi0 + s.eps_k;
            match s.kind {
                StepKind::Wolfe => assert!(t1, "step {} not Wolfe: {s:?}", s.iteration),
                StepKind::ApproxWolfe => {
                    assert!(
                        s.approx_allowed && t2,
                        "step {} not approx Wolfe: {s:?}",
                        s.iteration
                    )
                }
                StepKind::Fallback => panic!("fallback step {} on a smooth problem", s.iteration),
            }
            assert_eq!(obj.value_grad(&s.x, &mut g), s.phi);
        }
    }

    #[derive(Debug)]
    pub(crate) struct StoredStep {
        pub iteration: usize,
        pub alpha: f64,
        pub phi0: f64,
        pub dphi0: f64,
        pub phi: f64,
        pub dphi: f64,
        pub eps_k: f64,
        pub approx_allowed: bool,
        pub kind: StepKind,
        pub x: Vec<f64>,
    }

    pub(crate) fn store(steps: &mut Vec<StoredStep>) -> impl FnMut(&StepInfo<'_>) + '_ {
        |s| {
            steps.push(StoredStep {
                iteration: s.iteration,
                alpha: s.alpha,
                phi0: s.phi0,
                dphi0: s.dphi0,
                phi: s.phi,
                dphi: s.dphi,
                eps_k: s.eps_k,
                approx_allowed: s.approx_allowed,
                kind: s.kind,
                x: s.x.to_vec(),
            })
        }
    }

    /// A first-order solver as the shared checks call it (`cg_descent` or `lbfgs`).
    pub(crate) type Solver<O> =
        fn(&mut O, &mut [f64], &super::Options) -> crate::solve::SolveReport;

    /// The barrier problem, whose line searches meet non-finite trial values: converges to the
    /// minimizer.
    pub(crate) fn check_barrier_with_nan_region(name: &str, solve: Solver<Barrier>) {
        let mut p = Barrier {
            n: 10,
            mu: 0.1,
            nonfinite: 0,
        };
        let mut x: Vec<f64> = (1..=10).map(|i| i as f64).collect();
        let opts = super::Options {
            gtol: 1e-9,
            ..super::Options::default()
        };
        let r = solve(&mut p, &mut x, &opts);
        eprintln!("{name} barrier: {r:?}, non-finite trials {}", p.nonfinite);
        assert_eq!(r.stop, crate::solve::Stop::Converged);
        let xs = p.xstar();
        assert!(x.iter().all(|&v| (v - xs).abs() < 1e-8), "x = {x:?}");
    }

    /// Infimum on the boundary of the domain, where the gradient never vanishes: the solver
    /// must stop unconverged with a finite, lower value and an iterate inside the domain.
    pub(crate) fn check_minimizer_outside_domain(name: &str, solve: Solver<BoxedQuadratic>) {
        let mut p = BoxedQuadratic {
            n: 3,
            c: 2.0,
            lo: -1.0,
            hi: 1.0,
            nonfinite: 0,
        };
        let mut x = vec![0.0; 3];
        let f0 = 3.0 * 4.0;
        let opts = super::Options {
            max_iterations: 500,
            ..super::Options::default()
        };
        let r = solve(&mut p, &mut x, &opts);
        eprintln!(
            "{name} min outside domain: {r:?}, non-finite trials {}",
            p.nonfinite
        );
        assert_ne!(r.stop, crate::solve::Stop::Converged);
        assert!(r.value.is_finite() && r.value < f0);
        assert!(x.iter().all(|&v| v.abs() < 1.0));
    }

    /// An iteration limit of `k` on Rosenbrock: reported as such after exactly `k` iterations.
    pub(crate) fn check_max_iterations(solve: Solver<Rosenbrock>, k: usize) {
        let mut p = Rosenbrock::new(2);
        let mut x = p.start();
        let opts = super::Options {
            max_iterations: k,
            ..super::Options::default()
        };
        let r = solve(&mut p, &mut x, &opts);
        assert_eq!(r.stop, crate::solve::Stop::MaxIterations);
        assert_eq!(r.iterations, k);
        assert!(!r.converged());
    }
}

#[cfg(test)]
mod tests {
    use super::testfns::*;
    use super::*;

    fn max_err_to_one(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn beta_matches_hand_computation() {
        // d = (1, 0), g_k = (-1, 0), g_{k+1} = (0.5, 1): y = (1.5, 1), d.y = 1.5, |y|^2 = 3.25,
        // y.g_{k+1} = 1.75, d.g_{k+1} = 0.5.
        // beta^N = (1.75 - 2 * 3.25 * 0.5 / 1.5) / 1.5 = (7/4 - 13/6) / (3/2) = -5/18;
        // eta_k = -1 / (1 * min(0.01, 1)) = -100, so beta = -5/18.
        let (d, go, gn) = ([1.0, 0.0], [-1.0, 0.0], [0.5, 1.0]);
        let y = [gn[0] - go[0], gn[1] - go[1]];
        let b = hz_beta(
            dot(&d, &y),
            dot(&y, &y),
            dot(&y, &gn),
            dot(&d, &gn),
            dot(&d, &d).sqrt(),
            dot(&go, &go).sqrt(),
            0.01,
        );
        assert!((b - (-5.0 / 18.0)).abs() < 1e-15, "beta = {b}");
        // Lower bound active: beta^N = (0 - 2 * 100 * 1 / 1) / 1 = -200,
        // eta_k = -1 / (10 * min(0.01, 1e-3)) = -100.
        let b = hz_beta(1.0, 100.0, 0.0, 1.0, 10.0, 1e-3, 0.01);
        assert_eq!(b, -100.0);
        // eta_k with |g_k| > eta: -1 / (10 * 0.01) = -10 > beta^N = -200.
        let b = hz_beta(1.0, 100.0, 0.0, 1.0, 10.0, 5.0, 0.01);
        assert!((b + 10.0).abs() < 1e-12);
    }

    #[test]
    fn line_search_exact_on_parabola() {
        // phi(a) = (a - 2)^2: phi(0) = 4, phi'(0) = -4.
        let params = LineSearchParams::default();
        let phi = |a: f64| ((a - 2.0) * (a - 2.0), 2.0 * (a - 2.0));
        let out = hz_line_search(phi, 4.0, -4.0, 4e-6, 0.01, false, &params, 50);
        assert_eq!(out.status, LsStatus::Wolfe);
        assert!(out.point.f - 4.0 <= 0.1 * out.point.a * -4.0);
        assert!(out.point.g >= 0.9 * -4.0);
        assert!(out.point_is_last);
    }

    #[test]
    fn line_search_shrinks_out_of_nan_region() {
        // phi = (a - 1)^2 for a < 1.2, NaN beyond; first trial far out.
        let params = LineSearchParams::default();
        let phi = |a: f64| {
            if a < 1.2 {
                ((a - 1.0).powi(2), 2.0 * (a - 1.0))
            } else {
                (f64::NAN, f64::NAN)
            }
        };
        let out = hz_line_search(phi, 1.0, -2.0, 1e-6, 100.0, true, &params, 50);
        assert_ne!(out.status, LsStatus::Failed);
        assert!(out.point.a < 1.2 && out.point.f < 1.0);
    }

    #[test]
    fn rosenbrock_2d() {
        let mut p = Rosenbrock::new(2);
        let mut x = p.start();
        let opts = Options {
            gtol: 1e-10,
            ..Options::default()
        };
        let r = cg_descent(&mut p, &mut x, &opts);
        eprintln!("cg rosenbrock 2d: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        assert!(max_err_to_one(&x) < 1e-6, "x = {x:?}");
        assert_eq!(r.evaluations, p.evals);
        assert!(r.residual <= 1e-10);
    }

    #[test]
    fn rosenbrock_extended_100() {
        let mut p = Rosenbrock::new(100);
        let mut x = p.start();
        let opts = Options {
            gtol: 1e-10,
            ..Options::default()
        };
        let r = cg_descent(&mut p, &mut x, &opts);
        eprintln!("cg rosenbrock n=100: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        assert!(max_err_to_one(&x) < 1e-6);
    }

    /// Steepest descent with exact line search on the diagonal quadratic, for comparison.
    fn steepest_descent_gradinf(q: &Quadratic, x: &mut [f64], iters: usize) -> f64 {
        let mut g: Vec<f64> = x.iter().zip(&q.lambda).map(|(xi, l)| l * xi).collect();
        for _ in 0..iters {
            let gg = dot(&g, &g);
            let gag: f64 = g.iter().zip(&q.lambda).map(|(gi, l)| l * gi * gi).sum();
            let a = gg / gag;
            for ((xi, gi), l) in x.iter_mut().zip(g.iter_mut()).zip(&q.lambda) {
                *xi -= a * *gi;
                *gi = l * *xi;
            }
        }
        inf_norm(&g)
    }

    #[test]
    fn ill_conditioned_quadratic_beats_steepest_descent() {
        let n = 1000;
        let mut q = Quadratic::new(n, 1e6);
        let mut x = vec![1.0; n];
        let g0 = 1e6; // ||g_0||_inf = lambda_max * 1
        let opts = Options {
            gtol: 0.0,
            gtol_rel: 1e-10,
            gtol_scale: g0,
            max_iterations: 20_000,
            ..Options::default()
        };
        let r = cg_descent(&mut q, &mut x, &opts);
        eprintln!("cg quadratic cond 1e6 n=1000: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        assert!(r.residual <= 1e-10 * g0);
        // Steepest descent (with *exact* line search) given 10x the iterations is still far off.
        let mut xs = vec![1.0; n];
        let sd = steepest_descent_gradinf(&q, &mut xs, 10 * r.iterations);
        eprintln!(
            "steepest descent after {} iterations: ||g||_inf = {sd:e}",
            10 * r.iterations
        );
        assert!(sd > 1e3 * r.residual, "sd {sd} vs cg {}", r.residual);
    }

    #[test]
    fn approximate_wolfe_handles_roundoff_limited_objective() {
        // Rosenbrock plus a large constant: near the minimizer the decrease of f is far below
        // the rounding level of f, so the sufficient-decrease test of standard Wolfe cannot be
        // verified, while the approximate Wolfe conditions (slope-based) still can.
        struct Offset(Rosenbrock);
        impl Objective for Offset {
            fn dim(&self) -> usize {
                self.0.dim()
            }
            fn value_grad(&mut self, x: &[f64], g: &mut [f64]) -> f64 {
                1e4 + self.0.value_grad(x, g)
            }
        }
        let opts = Options {
            gtol: 1e-10,
            ..Options::default()
        };
        let mut p = Offset(Rosenbrock::new(2));
        let mut x = p.0.start();
        let mut steps = Vec::new();
        let r = cg_descent_monitored(&mut p, &mut x, &opts, store(&mut steps));
        let approx = steps
            .iter()
            .filter(|s| s.kind == StepKind::ApproxWolfe)
            .count();
        eprintln!("cg offset rosenbrock (adaptive): {r:?}, {approx} approximate Wolfe steps");
        assert_eq!(r.stop, Stop::Converged);
        assert!(max_err_to_one(&x) < 1e-6);
        assert!(approx > 0);
        check_wolfe_steps(&mut p, &steps);

        let mut x = p.0.start();
        let strict = Options {
            wolfe: WolfeMode::StandardOnly,
            ..opts
        };
        let r = cg_descent(&mut p, &mut x, &strict);
        eprintln!("cg offset rosenbrock (standard Wolfe only): {r:?}");
        assert_ne!(r.stop, Stop::Converged);
    }

    #[test]
    fn barrier_with_nan_region() {
        check_barrier_with_nan_region("cg", cg_descent);
    }

    #[test]
    fn trial_steps_outside_domain_are_shrunk() {
        // The first trial step psi0 |x|_inf / |g|_inf = 0.01 * 1000 / 0.2 = 50 is a hundred times
        // the minimizing step 0.5 and lands far outside the domain x < 1000.15.
        let mut p = BoxedQuadratic {
            n: 5,
            c: 1000.1,
            lo: 999.0,
            hi: 1000.15,
            nonfinite: 0,
        };
        let mut x = vec![1000.0; 5];
        let r = cg_descent(&mut p, &mut x, &Options::default());
        eprintln!(
            "cg boxed quadratic: {r:?}, non-finite trials {}",
            p.nonfinite
        );
        assert_eq!(r.stop, Stop::Converged);
        assert!(
            p.nonfinite > 0,
            "the test should exercise the non-finite path"
        );
        assert!(x.iter().all(|&v| (v - 1000.1).abs() < 1e-8));
    }

    #[test]
    fn minimizer_outside_domain_does_not_crash() {
        check_minimizer_outside_domain("cg", cg_descent);
    }

    #[test]
    fn non_finite_start_reports_non_finite() {
        let mut p = Barrier {
            n: 2,
            mu: 0.1,
            nonfinite: 0,
        };
        let mut x = vec![-1.0, 1.0];
        let r = cg_descent(&mut p, &mut x, &Options::default());
        assert_eq!(r.stop, Stop::NonFinite);
        assert_eq!(r.iterations, 0);
    }

    #[test]
    fn every_step_satisfies_wolfe() {
        for n in [2, 100] {
            let mut p = Rosenbrock::new(n);
            let mut x = p.start();
            let mut steps = Vec::new();
            let opts = Options {
                gtol: 1e-10,
                ..Options::default()
            };
            let r = cg_descent_monitored(&mut p, &mut x, &opts, store(&mut steps));
            assert_eq!(r.stop, Stop::Converged);
            assert_eq!(steps.len(), r.iterations);
            let approx = steps
                .iter()
                .filter(|s| s.kind == StepKind::ApproxWolfe)
                .count();
            eprintln!("n={n}: {} steps, {approx} approximate Wolfe", steps.len());
            check_wolfe_steps(&mut p, &steps);
        }
        // And with approximate Wolfe always allowed.
        let mut p = Rosenbrock::new(2);
        let mut x = p.start();
        let mut steps = Vec::new();
        let opts = Options {
            gtol: 1e-10,
            wolfe: WolfeMode::Always,
            ..Options::default()
        };
        let r = cg_descent_monitored(&mut p, &mut x, &opts, store(&mut steps));
        assert_eq!(r.stop, Stop::Converged);
        check_wolfe_steps(&mut p, &steps);
    }

    #[test]
    fn max_iterations_is_reported() {
        check_max_iterations(cg_descent, 5);
    }

    #[test]
    fn zero_time_limit_stops() {
        let mut p = Rosenbrock::new(2);
        let mut x = p.start();
        let opts = Options {
            time_limit_seconds: Some(0.0),
            ..Options::default()
        };
        let r = cg_descent(&mut p, &mut x, &opts);
        assert_eq!(r.stop, Stop::MaxIterations);
    }

    #[test]
    fn options_round_trip_through_serde() {
        let o = Options {
            memory: 7,
            ..Options::default()
        };
        let s = serde_json::to_string(&o).unwrap();
        let back: Options = serde_json::from_str(&s).unwrap();
        assert_eq!(o, back);
        let partial: Options = serde_json::from_str(r#"{"gtol": 1e-5}"#).unwrap();
        assert_eq!(partial.gtol, 1e-5);
        assert_eq!(partial.max_iterations, Options::default().max_iterations);
    }
}
