//! Limited-memory BFGS with the Hager-Zhang line search.
//!
//! The direction is `d_k = -H_k g_k`, with `H_k` applied by the two-loop recursion (Nocedal,
//! Math. Comp. 35 (1980) 773; Liu & Nocedal, Math. Prog. 45 (1989) 503) over the last `m`
//! correction pairs `s_i = x_{i+1} - x_i`, `y_i = g_{i+1} - g_i` (`m = Options::memory`,
//! default 10) and the initial matrix `H0 = gamma I`, `gamma = s.y / y.y` of the newest pair
//! (`gamma = 1` before the first pair). A pair is stored only if `s.y > eps_mach * y.y`
//! (curvature condition; the Wolfe curvature condition guarantees it for accepted Wolfe and
//! approximate-Wolfe steps, so only fallback steps can be skipped).
//!
//! The line search, its constants, the non-finite-domain handling, the retry/stall logic, the
//! stopping test and the meaning of [`SolveReport::residual`] (`||g||_inf`, unnormalized) are
//! exactly those of [`super::cg_descent`] (same code, same [`Options`]); the only differences are
//! that after the first iteration the initial trial step is `alpha = 1`, that a restart clears
//! the correction pairs (keeping `gamma`) and sets `d = -gamma g`, and that `Options::eta` is
//! ignored.

use super::cg_descent::{minimize, DirectionRule, Options, StepCtx, StepInfo};
use super::{Objective, SolveReport};

/// L-BFGS: minimizes `obj` from `x`, leaving the final iterate in `x`. Uses `opts.memory`
/// correction pairs; see the module docs.
///
/// # Panics
/// If `x.len() != obj.dim()` or `opts.memory == 0`.
pub fn lbfgs<O: Objective + ?Sized>(obj: &mut O, x: &mut [f64], opts: &Options) -> SolveReport {
    lbfgs_monitored(obj, x, opts, |_| {})
}

/// [`lbfgs`] with a monitor called after every accepted step.
pub fn lbfgs_monitored<O, M>(obj: &mut O, x: &mut [f64], opts: &Options, monitor: M) -> SolveReport
where
    O: Objective + ?Sized,
    M: FnMut(&StepInfo<'_>),
{
    let mut rule = Lbfgs::new(x.len(), opts.memory);
    minimize(obj, x, opts, &mut rule, monitor)
}

/// The L-BFGS history and two-loop recursion (ring buffer of `m` pairs, allocated once).
struct Lbfgs {
    n: usize,
    m: usize,
    s: Vec<f64>,
    y: Vec<f64>,
    rho: Vec<f64>,
    coef: Vec<f64>,
    /// Slot the next pair is written to.
    head: usize,
    /// Number of stored pairs.
    len: usize,
    /// `s.y / y.y` of the newest accepted pair, if any.
    gamma: Option<f64>,
}

impl Lbfgs {
    fn new(n: usize, m: usize) -> Self {
        assert!(m > 0, "L-BFGS memory must be positive");
        Self {
            n,
            m,
            s: vec![0.0; n * m],
            y: vec![0.0; n * m],
            rho: vec![0.0; m],
            coef: vec![0.0; m],
            head: 0,
            len: 0,
            gamma: None,
        }
    }

    /// `d = -H g` by the two-loop recursion.
    fn apply(&mut self, g: &[f64], d: &mut [f64]) {
        let n = self.n;
        d.copy_from_slice(g);
        for k in 0..self.len {
            let i = (self.head + self.m - 1 - k) % self.m;
            let s = &self.s[i * n..(i + 1) * n];
            let y = &self.y[i * n..(i + 1) * n];
            let a = self.rho[i] * super::cg_descent::dot(s, d);
            self.coef[i] = a;
            for (q, &yj) in d.iter_mut().zip(y) {
                *q -= a * yj;
            }
        }
        let gamma = self.gamma.unwrap_or(1.0);
        for q in d.iter_mut() {
            *q *= gamma;
        }
        for k in (0..self.len).rev() {
            let i = (self.head + self.m - 1 - k) % self.m;
            let s = &self.s[i * n..(i + 1) * n];
            let y = &self.y[i * n..(i + 1) * n];
            let b = self.rho[i] * super::cg_descent::dot(y, d);
            let c = self.coef[i] - b;
            for (r, &sj) in d.iter_mut().zip(s) {
                *r += c * sj;
            }
        }
        for r in d.iter_mut() {
            *r = -*r;
        }
    }
}

impl DirectionRule for Lbfgs {
    fn restart(&mut self, g: &[f64], d: &mut [f64]) {
        self.len = 0;
        self.head = 0;
        let gamma = self.gamma.unwrap_or(1.0);
        for (di, gi) in d.iter_mut().zip(g) {
            *di = -gamma * gi;
        }
    }

    fn next_direction(&mut self, st: &StepCtx<'_>, d: &mut [f64]) -> bool {
        let n = self.n;
        let slot = self.head;
        let (mut sy, mut yy) = (0.0, 0.0);
        {
            let s = &mut self.s[slot * n..(slot + 1) * n];
            let y = &mut self.y[slot * n..(slot + 1) * n];
            for j in 0..n {
                let sj = st.x_new[j] - st.x_old[j];
                let yj = st.g_new[j] - st.g_old[j];
                s[j] = sj;
                y[j] = yj;
                sy += sj * yj;
                yy += yj * yj;
            }
        }
        if sy.is_finite() && yy.is_finite() && sy > f64::EPSILON * yy && yy > 0.0 {
            self.rho[slot] = 1.0 / sy;
            self.head = (self.head + 1) % self.m;
            self.len = (self.len + 1).min(self.m);
            self.gamma = Some(sy / yy);
        } else if self.len == self.m {
            // The skipped pair overwrote the oldest slot: drop it from the history.
            self.len -= 1;
        }
        self.apply(st.g_new, d);
        d.iter().all(|v| v.is_finite())
    }

    fn unit_step(&self) -> bool {
        self.gamma.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::cg_descent::testfns::*;
    use crate::solve::cg_descent::{cg_descent, StepKind};
    use crate::solve::Stop;

    fn max_err_to_one(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn two_loop_satisfies_secant_equation() {
        // f = 0.5 x.A x, A = diag(1, 4). After storing pairs, H y = s must hold for the newest
        // pair (the BFGS secant equation), and H must be positive definite.
        let mut l = Lbfgs::new(2, 5);
        let a = [1.0, 4.0];
        let xs = [[1.0, 1.0], [0.5, 0.2], [0.1, 0.3]];
        let mut d = [0.0; 2];
        for w in xs.windows(2) {
            let g_old = [a[0] * w[0][0], a[1] * w[0][1]];
            let g_new = [a[0] * w[1][0], a[1] * w[1][1]];
            let st = StepCtx {
                x_old: &w[0],
                x_new: &w[1],
                g_old: &g_old,
                g_new: &g_new,
                dphi0: 0.0,
                dphi: 0.0,
            };
            assert!(l.next_direction(&st, &mut d));
        }
        assert_eq!(l.len, 2);
        let s = [xs[2][0] - xs[1][0], xs[2][1] - xs[1][1]];
        let y = [a[0] * s[0], a[1] * s[1]];
        l.apply(&y, &mut d); // d = -H y
        assert!(
            (d[0] + s[0]).abs() < 1e-14 && (d[1] + s[1]).abs() < 1e-14,
            "d = {d:?}"
        );
        for g in [[1.0, 0.0], [0.0, 1.0], [3.0, -2.0]] {
            l.apply(&g, &mut d);
            assert!(g[0] * d[0] + g[1] * d[1] < 0.0);
        }
        // With m = 1 only the newest pair is kept.
        let mut l1 = Lbfgs::new(2, 1);
        for w in xs.windows(2) {
            let g_old = [a[0] * w[0][0], a[1] * w[0][1]];
            let g_new = [a[0] * w[1][0], a[1] * w[1][1]];
            let st = StepCtx {
                x_old: &w[0],
                x_new: &w[1],
                g_old: &g_old,
                g_new: &g_new,
                dphi0: 0.0,
                dphi: 0.0,
            };
            assert!(l1.next_direction(&st, &mut d));
        }
        assert_eq!(l1.len, 1);
        l1.apply(&y, &mut d);
        assert!((d[0] + s[0]).abs() < 1e-14 && (d[1] + s[1]).abs() < 1e-14);
    }

    #[test]
    fn rosenbrock_2d() {
        let mut p = Rosenbrock::new(2);
        let mut x = p.start();
        let mut steps = Vec::new();
        let opts = Options {
            gtol: 1e-10,
            ..Options::default()
        };
        let r = lbfgs_monitored(&mut p, &mut x, &opts, store(&mut steps));
        eprintln!("lbfgs rosenbrock 2d: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        assert!(max_err_to_one(&x) < 1e-6, "x = {x:?}");
        check_wolfe_steps(&mut p, &steps);
    }

    #[test]
    fn rosenbrock_extended_100() {
        let mut p = Rosenbrock::new(100);
        let mut x = p.start();
        let mut steps = Vec::new();
        let opts = Options {
            gtol: 1e-10,
            ..Options::default()
        };
        let r = lbfgs_monitored(&mut p, &mut x, &opts, store(&mut steps));
        eprintln!("lbfgs rosenbrock n=100: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        assert!(max_err_to_one(&x) < 1e-6);
        check_wolfe_steps(&mut p, &steps);
        let unit = steps.iter().filter(|s| s.alpha == 1.0).count();
        eprintln!("  {unit} of {} steps took the unit step", steps.len());
        assert!(steps.iter().all(|s| s.kind != StepKind::Fallback));
    }

    #[test]
    fn ill_conditioned_quadratic() {
        let n = 1000;
        let mut q = Quadratic::new(n, 1e6);
        let g0 = 1e6;
        let opts = Options {
            gtol: 0.0,
            gtol_rel: 1e-10,
            gtol_scale: g0,
            max_iterations: 20_000,
            ..Options::default()
        };
        let mut x = vec![1.0; n];
        let r = lbfgs(&mut q, &mut x, &opts);
        eprintln!("lbfgs quadratic cond 1e6 n=1000: {r:?}");
        assert_eq!(r.stop, Stop::Converged);
        let mut x = vec![1.0; n];
        let rc = cg_descent(&mut q, &mut x, &opts);
        eprintln!(
            "  (cg_descent: {} iterations, {} evaluations)",
            rc.iterations, rc.evaluations
        );
    }

    #[test]
    fn barrier_with_nan_region() {
        check_barrier_with_nan_region("lbfgs", lbfgs);
    }

    #[test]
    fn minimizer_outside_domain_does_not_crash() {
        check_minimizer_outside_domain("lbfgs", lbfgs);
    }

    #[test]
    fn max_iterations_is_reported() {
        check_max_iterations(lbfgs, 3);
    }
}
