//! Folding pathways: sweeps of the target volume, each step started from the previous shape
//! (extrapolated from the last two: pathways are smooth between transitions), optionally
//! jittered, optionally followed by the backward (rehydrating) sweep; where both sweeps solved
//! the same volume the lower energy is marked as the pathway and the difference is the
//! hysteresis.

use crate::error::{Error, Result};
use crate::model::Model;
use crate::rng::Rng;
use crate::solve::constrained::ConstrainedReport;
use crate::solve::{SolverKind, Tolerances, VolumeSolver};
use serde::{Deserialize, Serialize};

/// Sweep direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Drying: Delta V/V0 increasing.
    Forward,
    /// Rehydrating: Delta V/V0 decreasing from the last forward shape.
    Backward,
}

impl Direction {
    /// Name used in file names and CSV.
    pub fn name(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Backward => "backward",
        }
    }
}

/// What a pathway computes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathwayOptions {
    /// Target Delta V/V0 values of the first sweep: increasing (a forward, drying sweep) or
    /// decreasing (a backward sweep started from a dried shape, as the phase diagrams' branch
    /// search does near its target volume).
    pub dv: Vec<f64>,
    /// Also sweep back from the last forward shape.
    pub backward: bool,
    /// Jitter before each step: every vertex displaced uniformly in a cube of edge jitter * a.
    pub jitter: f64,
    /// Seed of the jitter.
    pub seed: u64,
    /// Extrapolate each start shape from the last two solutions.
    pub predictor: bool,
    /// Solver and tolerances.
    pub solver: SolverKind,
    pub tolerances: Tolerances,
    /// Delta V/V0 values whose shapes are kept (matched to the sweep within 1e-9).
    pub save: Vec<f64>,
    /// Stop the forward sweep after this many consecutive unconverged steps (0: never).
    pub stop_after_failures: usize,
}

impl Default for PathwayOptions {
    fn default() -> Self {
        PathwayOptions {
            dv: (0..=35).map(|k| k as f64 * 0.01).collect(),
            backward: false,
            jitter: 0.0,
            seed: 1,
            predictor: true,
            solver: SolverKind::Newton,
            tolerances: Tolerances::default(),
            save: Vec::new(),
            stop_after_failures: 3,
        }
    }
}

/// One solved volume.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step {
    pub direction: Direction,
    /// Target Delta V/V0.
    pub dv: f64,
    pub report: ConstrainedReport,
    /// Lowest energy among the sweeps at this volume (set by [`Pathway::mark_branches`]).
    pub on_pathway: bool,
    /// This step's energy minus the other sweep's at the same volume (0 if only one).
    pub hysteresis: f64,
}

/// A computed pathway: steps in order of computation and the shapes asked for.
#[derive(Clone, Debug, Default)]
pub struct Pathway {
    pub steps: Vec<Step>,
    /// (direction, dv, flat positions) for every saved volume.
    pub shapes: Vec<(Direction, f64, Vec<f64>)>,
    /// Positions of every step (kept only when `keep_all` was requested).
    pub all_shapes: Vec<Vec<f64>>,
}

impl Pathway {
    /// Steps that did not converge.
    pub fn unconverged(&self) -> Vec<&Step> {
        self.steps.iter().filter(|s| !s.report.converged).collect()
    }

    /// Mark, at every volume solved in both directions, the lower-energy step as the pathway.
    fn mark_branches(&mut self) {
        let n = self.steps.len();
        for i in 0..n {
            self.steps[i].on_pathway = true;
            self.steps[i].hysteresis = 0.0;
        }
        for i in 0..n {
            for j in 0..n {
                let (a, b) = (&self.steps[i], &self.steps[j]);
                if a.direction == Direction::Forward
                    && b.direction == Direction::Backward
                    && (a.dv - b.dv).abs() < 1e-9
                {
                    let (ea, eb) = (a.report.energy.total(), b.report.energy.total());
                    let (ca, cb) = (a.report.converged, b.report.converged);
                    // Prefer a converged step; among equals the lower energy.
                    let a_wins = (ca && !cb) || (ca == cb && ea <= eb);
                    self.steps[i].on_pathway = a_wins;
                    self.steps[j].on_pathway = !a_wins;
                    self.steps[i].hysteresis = ea - eb;
                    self.steps[j].hysteresis = eb - ea;
                }
            }
        }
    }
}

/// Validate a list of target volumes: finite, in [0, 1), increasing.
pub fn check_volumes(dv: &[f64]) -> Result<()> {
    check_monotone(dv, true)
}

/// Validate a list of target volumes: finite, in [0, 1), strictly increasing (`increasing`) or
/// strictly decreasing.
fn check_monotone(dv: &[f64], increasing: bool) -> Result<()> {
    if dv.is_empty() {
        return Err(Error::param("dv", "[]", "no target volumes"));
    }
    for w in dv.windows(2) {
        let ok = if increasing { w[1] > w[0] } else { w[1] < w[0] };
        if !ok {
            return Err(Error::param(
                "dv",
                format!("{:?}", dv),
                if increasing {
                    "target volumes must increase"
                } else {
                    "target volumes must all increase or all decrease"
                },
            ));
        }
    }
    if let Some(v) = dv
        .iter()
        .find(|v| !(v.is_finite() && **v >= 0.0 && **v < 1.0))
    {
        return Err(Error::param("dv", v, "Delta V/V0 must lie in [0, 1)"));
    }
    Ok(())
}

/// Parse "start:stop:step" (inclusive of stop within rounding) or a comma list.
pub fn parse_volumes(s: &str) -> std::result::Result<Vec<f64>, String> {
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() == 3 {
        let p: Vec<f64> = parts
            .iter()
            .map(|t| {
                t.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("bad number '{t}' in '{s}'"))
            })
            .collect::<std::result::Result<_, _>>()?;
        let (a, b, h) = (p[0], p[1], p[2]);
        if !(h > 0.0) || b < a {
            return Err(format!("'{s}': need start <= stop and step > 0"));
        }
        let n = ((b - a) / h + 1e-9).floor() as usize;
        // Round to the step's decimals so that file names and matching are clean.
        Ok((0..=n).map(|k| round12(a + k as f64 * h)).collect())
    } else {
        s.split(',')
            .map(|t| {
                t.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("bad number '{t}' in '{s}'"))
            })
            .collect()
    }
}

/// Round to 12 decimals (clean volume labels).
pub fn round12(v: f64) -> f64 {
    (v * 1e12).round() / 1e12
}

/// Format a volume for file names: shortest decimal that round-trips after [`round12`].
pub fn dv_label(v: f64) -> String {
    format!("{}", round12(v))
}

/// Run a pathway from the shape `x0`. `progress` is called after every step.
pub fn run(
    model: &Model,
    x0: &[f64],
    o: &PathwayOptions,
    keep_all: bool,
    mut progress: impl FnMut(&Step, usize, usize),
) -> Result<Pathway> {
    // A decreasing list is a backward sweep from `x0` (one volume is a forward "sweep").
    let first = if o.dv.len() > 1 && o.dv[1] < o.dv[0] {
        check_monotone(&o.dv, false)?;
        if o.backward {
            return Err(Error::param(
                "backward",
                true,
                "a decreasing volume list is already a backward sweep",
            ));
        }
        Direction::Backward
    } else {
        check_volumes(&o.dv)?;
        Direction::Forward
    };
    model.check_shape(x0)?;
    if !(o.jitter.is_finite() && o.jitter >= 0.0 && o.jitter < 1.0) {
        return Err(Error::param(
            "jitter",
            o.jitter,
            "jitter must lie in [0, 1) edge lengths",
        ));
    }
    let mut solver = VolumeSolver::new(model, o.solver, o.tolerances)?;
    let mut rng = Rng::new(o.seed);
    let mut path = Pathway::default();
    let mut sweep: Vec<(Direction, f64)> = o.dv.iter().map(|&v| (first, v)).collect();
    if o.backward {
        sweep.extend(o.dv.iter().rev().skip(1).map(|&v| (Direction::Backward, v)));
    }
    let total = sweep.len();
    let mut x = x0.to_vec();
    // The last two solutions of the current direction, for the predictor.
    let mut prev: Option<(f64, Vec<f64>)> = None;
    let mut last: Option<(f64, Vec<f64>)> = None;
    let mut failures = 0;
    let mut dir = first;
    for (idx, &(d, dv)) in sweep.iter().enumerate() {
        if d != dir {
            dir = d;
            prev = None;
            failures = 0;
        }
        if o.predictor {
            if let (Some((v1, x1)), Some((v2, x2))) = (&prev, &last) {
                let t = (dv - v2) / (v2 - v1);
                if t.is_finite() && t.abs() <= 2.0 {
                    for ((xi, a), b) in x.iter_mut().zip(x1).zip(x2) {
                        *xi = b + t * (b - a);
                    }
                }
            }
        }
        if o.jitter > 0.0 {
            let h = 0.5 * o.jitter * model.a;
            for xi in x.iter_mut() {
                *xi += rng.range(-h, h);
            }
            solver.invalidate();
        }
        let v_target = model.v0 * (1.0 - dv);
        let mut report = solver.solve(&mut x, v_target)?;
        if let (false, true, Some((_, xl))) = (report.converged, o.predictor, &last) {
            // Retry from the previous solution without extrapolation.
            let mut xr = xl.clone();
            solver.invalidate();
            let mut retry = solver.solve(&mut xr, v_target)?;
            retry.seconds += report.seconds;
            retry.iterations += report.iterations;
            retry.evaluations += report.evaluations;
            if retry.converged || retry.kkt < report.kkt {
                x = xr;
                report = retry;
            }
        }
        if !x.iter().all(|c| c.is_finite()) {
            return Err(Error::Numerical(format!(
                "non-finite shape at Delta V/V0 = {dv}"
            )));
        }
        let step = Step {
            direction: d,
            dv,
            report,
            on_pathway: true,
            hysteresis: 0.0,
        };
        progress(&step, idx + 1, total);
        if step.report.converged {
            failures = 0;
        } else {
            failures += 1;
        }
        if o.save.iter().any(|s| (s - dv).abs() < 1e-9) {
            path.shapes.push((d, dv, x.clone()));
        }
        if keep_all {
            path.all_shapes.push(x.clone());
        }
        path.steps.push(step);
        prev = last.take();
        last = Some((dv, x.clone()));
        if o.stop_after_failures > 0 && failures >= o.stop_after_failures && d == first {
            break;
        }
    }
    path.mark_branches();
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volume_lists_parse_and_validate() {
        let v = parse_volumes("0:0.35:0.01").unwrap();
        assert_eq!(v.len(), 36);
        assert_eq!(v[35], 0.35);
        assert_eq!(dv_label(v[7]), "0.07");
        assert_eq!(parse_volumes("0.16,0.35").unwrap(), vec![0.16, 0.35]);
        assert!(parse_volumes("0:x:0.1").is_err());
        assert!(check_volumes(&[0.1, 0.05]).is_err());
        assert!(check_volumes(&[0.1, 1.2]).is_err());
        assert!(check_monotone(&[0.3, 0.2, 0.1], false).is_ok());
        assert!(check_monotone(&[0.3, 0.2, 0.25], false).is_err());
    }

    #[test]
    fn a_decreasing_volume_list_is_a_backward_sweep() {
        let (m, t) = crate::model::testutil::sphere_with_topology(2);
        let model = Model::new(
            &m,
            &t,
            crate::model::Material {
                gamma: 300.0,
                f: 1.0,
            },
        )
        .unwrap();
        let fwd = PathwayOptions {
            dv: vec![0.0, 0.05, 0.1],
            save: vec![0.1],
            ..Default::default()
        };
        let p = run(&model, m.flat(), &fwd, false, |_, _, _| {}).unwrap();
        let back = PathwayOptions {
            dv: vec![0.08, 0.05],
            ..Default::default()
        };
        let q = run(&model, &p.shapes[0].2, &back, false, |_, _, _| {}).unwrap();
        assert!(q.steps.iter().all(|s| s.direction == Direction::Backward));
        assert_eq!(q.steps.len(), 2);
        // A homogeneous shell has one branch: the backward energy at 0.05 is the forward one.
        let (ef, eb) = (
            p.steps[1].report.energy.total(),
            q.steps[1].report.energy.total(),
        );
        assert!(q.steps[1].report.converged);
        assert!((ef - eb).abs() <= 1e-6 * ef, "{ef} vs {eb}");
        let both = PathwayOptions {
            backward: true,
            ..back
        };
        assert!(run(&model, &p.shapes[0].2, &both, false, |_, _, _| {}).is_err());
    }
}
