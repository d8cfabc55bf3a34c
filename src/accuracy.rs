//! Accuracy against run time of the constrained solvers: which method, at which tolerances,
//! reaches a given accuracy fastest (this decides the default solver and its tolerances).
//!
//! One problem (Fig. 2's grain: n = 3 colpi, A_ap/A0 = 1/3, Psi = inf, gamma = 7000, f = 0.01),
//! two measurements:
//!
//! - **one step near closing** ([`step_study`]): the converged shape at Delta V/V0 = 0.29 of a
//!   tight Newton pathway (kkt 1e-9, vol 1e-12, [`pathway::run`]) is the start of the step to
//!   0.30, solved by every solver at every tolerance level of [`StepSpec::settings`]. Each solve
//!   is timed (solver construction included: a fresh Newton solver does its first
//!   factorization inside the solve) and its shape is re-measured here, independently of the
//!   solver's report: kkt (relative stationarity residual, [`crate::solve::constrained`]),
//!   vol_err = |V - Vt|/V0 and |E - E_ref|/E_ref against a very tight Newton solve of the same
//!   step (kkt 1e-10) from the same start;
//! - **the pathway** ([`pathway_study`]): the forward sweep (default 0:0.30:0.01) per solver and
//!   tolerance level, with the predictor and retry of [`pathway::run`] (mirrored by
//!   [`capped_pathway`], which adds the iteration caps and a wall-time budget), total wall
//!   time against the worst and median per-step kkt and vol_err, and the energy error per step
//!   and at the last volume against a tight Newton pathway (kkt 1e-9, vol 1e-12).
//!
//! First-order methods can be very slow to reach tight tolerances: every solve is capped
//! ([`Caps`]) and a capped solve is recorded with `converged = false`, whatever its numbers.
//! `target_met` says whether the measured kkt and vol_err reach the accuracy target
//! ([`Target`], default kkt <= 1e-6 and vol_err <= 1e-8), independently of the solver's own
//! verdict. Errors that are not finite (a solver that diverged) are written as
//! [`NON_FINITE`], never as NaN.

use crate::aperture::{ApertureSpec, Psi};
use crate::error::{Error, Result};
use crate::model::{Material, Model, Workspace};
use crate::pathway::{self, PathwayOptions};
use crate::solve::constrained::{residuals, ConstrainedReport};
use crate::solve::newton::{Newton, NewtonOptions};
use crate::solve::penalty::{Inner, PenaltyOptions};
use crate::solve::{SolverKind, Stop, Tolerances, VolumeSolver};
use crate::study::{self, MeshInput};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Stand-in for an error that is not a finite number (a diverged solve): CSVs hold no NaN.
pub const NON_FINITE: f64 = 1e300;

/// Every solver, in the order used for tables and colours.
pub const SOLVERS: [SolverKind; 4] = [
    SolverKind::Newton,
    SolverKind::CgPenalty,
    SolverKind::CgAugmented,
    SolverKind::LbfgsAugmented,
];

/// The CSV / CLI name of a solver (`newton`, `cg_penalty`, ...).
pub fn solver_name(kind: SolverKind) -> &'static str {
    match kind {
        SolverKind::Newton => "newton",
        SolverKind::CgPenalty => "cg_penalty",
        SolverKind::CgAugmented => "cg_augmented",
        SolverKind::LbfgsAugmented => "lbfgs_augmented",
    }
}

/// The grain and material of the study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Problem {
    pub apertures: ApertureSpec,
    pub material: Material,
}

impl Default for Problem {
    /// Fig. 2's grain: n = 3, A_ap/A0 = 1/3, Psi = inf, gamma = 7000, f = 0.01.
    fn default() -> Self {
        Problem {
            apertures: ApertureSpec::Colpi {
                n: 3,
                area: 1.0 / 3.0,
                psi: Psi(f64::INFINITY),
            },
            material: Material {
                gamma: 7000.0,
                f: 0.01,
            },
        }
    }
}

impl Problem {
    /// The model on the sphere mesh of size (R0/a)^2 = `r2` (seed [`study::MESH_SEED`]), and
    /// the flat rest positions.
    pub fn model(&self, r2: f64) -> Result<(Model, Vec<f64>)> {
        let (rest, topo, _, _) = study::rest_mesh(
            &MeshInput::Sphere {
                r2,
                seed: study::MESH_SEED,
                symmetry: None,
            },
            &self.apertures,
        )?;
        let model = Model::new(&rest, &topo, self.material)?;
        Ok((model, rest.flat().to_vec()))
    }
}

/// Limits that keep every solve (and pathway) finite in time.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Caps {
    /// Newton iterations per solve (default 200, the solver's own default).
    pub newton_iterations: usize,
    /// CG_DESCENT / L-BFGS iterations per penalty stage (default 20000, the solver's own).
    pub first_order_iterations: usize,
    /// Penalty / multiplier stages per solve (default 12, the solver's own).
    pub max_stages: usize,
    /// Wall-time budget of one pathway in seconds: when exceeded after a step the sweep stops
    /// and the pathway is recorded as not converged (default: none).
    pub pathway_seconds: f64,
    /// Stop a pathway after this many consecutive unconverged steps (0: never; default 3, as
    /// [`PathwayOptions`]).
    pub stop_after_failures: usize,
}

impl Default for Caps {
    fn default() -> Self {
        Caps {
            newton_iterations: NewtonOptions::default().max_iterations,
            first_order_iterations: PenaltyOptions::default().max_iterations,
            max_stages: PenaltyOptions::default().max_stages,
            pathway_seconds: f64::INFINITY,
            stop_after_failures: PathwayOptions::default().stop_after_failures,
        }
    }
}

/// The accuracy a result must reach to count (`target_met`).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Target {
    pub kkt: f64,
    pub vol_err: f64,
}

impl Default for Target {
    /// kkt <= 1e-6 and vol_err <= 1e-8.
    fn default() -> Self {
        Target {
            kkt: 1e-6,
            vol_err: 1e-8,
        }
    }
}

impl Target {
    /// True if both measures are at or below the target.
    pub fn met(&self, kkt: f64, vol_err: f64) -> bool {
        kkt <= self.kkt && vol_err <= self.vol_err
    }
}

/// One solver at one tolerance level.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Setting {
    pub solver: SolverKind,
    pub tolerances: Tolerances,
}

/// Tolerance levels of one solver: the default grids of the study.
///
/// - Newton and the augmented-Lagrangian methods: kkt = t, volume = t/100 (the ratio of the
///   target 1e-6 / 1e-8), t in `kkt_levels`;
/// - the penalty method (whose lever is its volume tolerance): volume = v in `vol_levels`,
///   kkt = 10 v.
pub fn levels(kind: SolverKind, kkt_levels: &[f64], vol_levels: &[f64]) -> Vec<Setting> {
    match kind {
        SolverKind::CgPenalty => vol_levels
            .iter()
            .map(|&v| Setting {
                solver: kind,
                tolerances: Tolerances {
                    kkt: 10.0 * v,
                    volume: v,
                },
            })
            .collect(),
        _ => kkt_levels
            .iter()
            .map(|&t| Setting {
                solver: kind,
                tolerances: Tolerances {
                    kkt: t,
                    volume: t / 100.0,
                },
            })
            .collect(),
    }
}

/// The one-step grid: kkt 1e-2..1e-8 (Newton), 1e-2..1e-6 (augmented methods), penalty
/// vol_tol 1e-3..1e-7, for the solvers in `solvers`.
pub fn default_step_settings(solvers: &[SolverKind]) -> Vec<Setting> {
    let newton = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8];
    let first_order = [1e-2, 1e-3, 1e-4, 1e-5, 1e-6];
    let penalty = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7];
    grid(solvers, &newton, &first_order, &penalty)
}

/// The pathway grid: kkt 1e-4, 1e-6, 1e-8 (Newton), 1e-3, 1e-6 (augmented methods), penalty
/// vol_tol 1e-3, 1e-5 (the SI's).
pub fn default_pathway_settings(solvers: &[SolverKind]) -> Vec<Setting> {
    grid(solvers, &[1e-4, 1e-6, 1e-8], &[1e-3, 1e-6], &[1e-3, 1e-5])
}

fn grid(
    solvers: &[SolverKind],
    newton: &[f64],
    first_order: &[f64],
    penalty: &[f64],
) -> Vec<Setting> {
    solvers
        .iter()
        .flat_map(|&k| match k {
            SolverKind::Newton => levels(k, newton, &[]),
            SolverKind::CgPenalty => levels(k, &[], penalty),
            _ => levels(k, first_order, &[]),
        })
        .collect()
}

/// The solver of `setting` with the iteration caps of `caps`: the same construction as
/// [`VolumeSolver::new`] (same methods, same defaults otherwise).
pub fn make_solver<'m>(
    model: &'m Model,
    setting: &Setting,
    caps: &Caps,
) -> Result<VolumeSolver<'m>> {
    let tol = setting.tolerances;
    check_tolerances(&tol)?;
    let pen = |inner, augmented| PenaltyOptions {
        inner,
        augmented,
        kkt_tol: tol.kkt,
        vol_tol: tol.volume,
        max_iterations: caps.first_order_iterations,
        max_stages: caps.max_stages,
        ..Default::default()
    };
    Ok(match setting.solver {
        SolverKind::Newton => VolumeSolver::Newton(Box::new(Newton::new(
            model,
            NewtonOptions {
                kkt_tol: tol.kkt,
                vol_tol: tol.volume,
                max_iterations: caps.newton_iterations,
                max_iterations_moving: caps.newton_iterations,
                ..Default::default()
            },
        )?)),
        SolverKind::CgPenalty => VolumeSolver::Penalty(model, pen(Inner::CgDescent, false), None),
        SolverKind::CgAugmented => VolumeSolver::Penalty(model, pen(Inner::CgDescent, true), None),
        SolverKind::LbfgsAugmented => VolumeSolver::Penalty(model, pen(Inner::Lbfgs, true), None),
    })
}

fn check_tolerances(t: &Tolerances) -> Result<()> {
    for (name, v) in [("kkt tolerance", t.kkt), ("volume tolerance", t.volume)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::param(name, v, "must be finite and > 0"));
        }
    }
    Ok(())
}

/// A shape's accuracy measured independently of the solver that produced it.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Measured {
    pub kkt: f64,
    pub vol_err: f64,
    /// Elastic energy (stretching + bending).
    pub energy: f64,
}

/// Measure the shape `x` against the target volume `v_target`; non-finite values become
/// [`NON_FINITE`].
pub fn measure(model: &Model, x: &[f64], v_target: f64) -> Measured {
    let mut g = vec![0.0; model.dim()];
    let mut gv = vec![0.0; model.dim()];
    let mut ws = Workspace::new(model);
    let (kkt, vol_err, _, e) = residuals(model, x, v_target, &mut g, &mut gv, &mut ws);
    Measured {
        kkt: finite_or_huge(kkt),
        vol_err: finite_or_huge(vol_err),
        energy: finite_or_huge(e.total()),
    }
}

fn finite_or_huge(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        NON_FINITE
    }
}

/// |e - e_ref| / |e_ref| (or [`NON_FINITE`] if that is not a finite number).
pub fn relative_error(e: f64, e_ref: f64) -> f64 {
    finite_or_huge((e - e_ref).abs() / e_ref.abs())
}

/// Median of the finite values (0 if there are none).
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn worst(values: &[f64]) -> f64 {
    values.iter().copied().fold(0.0, f64::max)
}

/// A summary of one reference solve or pathway (for the study's JSON record).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reference {
    /// Which start it was solved from (see [`step_study`]); empty for pathway steps.
    #[serde(default)]
    pub start: String,
    pub tolerances: Tolerances,
    pub converged: bool,
    pub stop: Stop,
    pub kkt: f64,
    pub vol_err: f64,
    pub energy: f64,
    pub seconds: f64,
    pub iterations: usize,
}

impl Reference {
    fn from_report(tolerances: Tolerances, r: &ConstrainedReport, m: &Measured) -> Self {
        Reference {
            start: String::new(),
            tolerances,
            converged: r.converged,
            stop: r.stop,
            kkt: m.kkt,
            vol_err: m.vol_err,
            energy: m.energy,
            seconds: r.seconds,
            iterations: r.iterations,
        }
    }
}

/// What the one-step study computes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepSpec {
    pub problem: Problem,
    /// Mesh size (R0/a)^2.
    pub r2: f64,
    /// Delta V/V0 of the start shape (default 0.29) and of the step (default 0.30).
    pub from: f64,
    pub to: f64,
    /// Volume step of the pathway that produces the start shape (default 0.01).
    pub path_step: f64,
    /// Newton tolerances of that pathway (default kkt 1e-9, volume 1e-12).
    pub start_tolerances: Tolerances,
    /// Newton tolerances of the reference solve of the step (default kkt 1e-10, volume 1e-13).
    pub reference: Tolerances,
    pub settings: Vec<Setting>,
    pub caps: Caps,
    pub target: Target,
}

impl StepSpec {
    /// The default step study at mesh size `r2` for `solvers`.
    pub fn new(r2: f64, solvers: &[SolverKind]) -> Self {
        StepSpec {
            problem: Problem::default(),
            r2,
            from: 0.29,
            to: 0.30,
            path_step: 0.01,
            start_tolerances: Tolerances {
                kkt: 1e-9,
                volume: 1e-12,
            },
            reference: Tolerances {
                kkt: 1e-10,
                volume: 1e-13,
            },
            settings: default_step_settings(solvers),
            caps: Caps::default(),
            target: Target::default(),
        }
    }
}

/// One row of `step.csv`: one solver at one tolerance level on the step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// Solver name ([`solver_name`]).
    pub solver: String,
    pub kkt_tol: f64,
    pub vol_tol: f64,
    /// Wall time of construction and solve.
    pub seconds: f64,
    /// Measured at the returned shape (not taken from the solver's report).
    pub kkt: f64,
    pub vol_err: f64,
    pub energy: f64,
    /// |E - E_ref| / E_ref.
    pub energy_rel_err: f64,
    /// The solver's own verdict (false for every capped or stalled solve).
    pub converged: bool,
    pub stop: Stop,
    pub target_met: bool,
    pub iterations: usize,
    pub evaluations: usize,
    pub r2: f64,
    /// The step: Delta V/V0 of the start shape and of the target.
    pub dv_from: f64,
    pub dv_to: f64,
}

/// Result of [`step_study`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepStudy {
    pub spec: StepSpec,
    pub vertices: usize,
    /// The start shape's pathway: all steps converged, its last step, wall time.
    pub start_all_converged: bool,
    pub start: Reference,
    pub start_seconds: f64,
    pub reference: Reference,
    pub rows: Vec<StepRow>,
}

/// Run the one-step study; `progress` gets one line per solve.
///
/// Every setting starts from the converged shape at `spec.from`. So does the reference; should
/// it not converge (Newton can stall on a pure volume jump from a stationary shape on coarse
/// meshes: the line search after the full normal step fails), it is retried from the start the
/// pathway's predictor would give (the linear extrapolation of the shapes at `from - path_step`
/// and `from`), and the record says which start the reference came from.
pub fn step_study(spec: &StepSpec, mut progress: impl FnMut(&str)) -> Result<StepStudy> {
    if !(spec.from >= 0.0 && spec.to > spec.from && spec.to < 1.0 && spec.path_step > 0.0) {
        return Err(Error::param(
            "step",
            format!(
                "{} -> {} (pathway step {})",
                spec.from, spec.to, spec.path_step
            ),
            "need 0 <= from < to < 1 and a positive pathway step",
        ));
    }
    let (model, x_rest) = spec.problem.model(spec.r2)?;
    progress(&format!(
        "step study: r2 = {}, {} vertices; start pathway 0..{} (Newton kkt {:e})",
        spec.r2, model.n_vertices, spec.from, spec.start_tolerances.kkt
    ));
    let n = (spec.from / spec.path_step + 1e-9).floor() as usize;
    let mut dv: Vec<f64> = (0..=n)
        .map(|k| pathway::round12(k as f64 * spec.path_step))
        .collect();
    if dv.last().is_some_and(|&v| (v - spec.from).abs() > 1e-9) {
        dv.push(spec.from);
    }
    let t = Instant::now();
    let path = pathway::run(
        &model,
        &x_rest,
        &PathwayOptions {
            dv,
            solver: SolverKind::Newton,
            tolerances: spec.start_tolerances,
            save: vec![spec.from - spec.path_step, spec.from],
            stop_after_failures: 0,
            ..Default::default()
        },
        false,
        |_, _, _| {},
    )?;
    let start_seconds = t.elapsed().as_secs_f64();
    let shape_at = |v: f64| {
        path.shapes
            .iter()
            .find(|(_, d, _)| (d - v).abs() < 1e-9)
            .map(|(_, _, x)| x.clone())
    };
    let (x_start, last) = match (shape_at(spec.from), path.steps.last()) {
        (Some(x), Some(s)) => (x, s),
        _ => {
            return Err(Error::Numerical(
                "start pathway kept no shape at the start volume".into(),
            ))
        }
    };
    // The pathway's predictor start for the step (fallback start of the reference).
    let x_extrapolated = shape_at(spec.from - spec.path_step).map(|xp| {
        let t = (spec.to - spec.from) / spec.path_step;
        x_start
            .iter()
            .zip(&xp)
            .map(|(b, a)| b + t * (b - a))
            .collect::<Vec<f64>>()
    });
    let v_from = model.v0 * (1.0 - spec.from);
    let start = Reference::from_report(
        spec.start_tolerances,
        &last.report,
        &measure(&model, &x_start, v_from),
    );
    let start_all_converged = path.unconverged().is_empty();
    progress(&format!(
        "start shape: {} steps in {:.1} s, all converged {}, last kkt {:.1e}",
        path.steps.len(),
        start_seconds,
        start_all_converged,
        start.kkt
    ));

    let v_target = model.v0 * (1.0 - spec.to);
    let solve = |x0: &[f64],
                 setting: &Setting,
                 caps: &Caps|
     -> Result<(ConstrainedReport, Measured, f64)> {
        let mut x = x0.to_vec();
        let t = Instant::now();
        let mut solver = make_solver(&model, setting, caps)?;
        let report = solver.solve(&mut x, v_target)?;
        let seconds = t.elapsed().as_secs_f64();
        Ok((report, measure(&model, &x, v_target), seconds))
    };
    let ref_setting = Setting {
        solver: SolverKind::Newton,
        tolerances: spec.reference,
    };
    let (rr, rm, _) = solve(&x_start, &ref_setting, &spec.caps)?;
    let mut reference = Reference::from_report(spec.reference, &rr, &rm);
    reference.start = "converged".into();
    if let (false, Some(xe)) = (reference.converged, &x_extrapolated) {
        progress(&format!(
            "reference from the converged start did not converge ({:?}, kkt {:.2e}, vol_err {:.2e}); \
             retrying from the extrapolated start",
            reference.stop, reference.kkt, reference.vol_err
        ));
        let (rr, rm, _) = solve(xe, &ref_setting, &spec.caps)?;
        let retry = Reference::from_report(spec.reference, &rr, &rm);
        if retry.converged {
            reference = Reference {
                start: "extrapolated".into(),
                ..retry
            };
        }
    }
    progress(&format!(
        "reference ({} start): converged {} ({:?}), kkt {:.2e}, vol_err {:.2e}, E {:.12}, {:.1} s",
        reference.start,
        reference.converged,
        reference.stop,
        reference.kkt,
        reference.vol_err,
        reference.energy,
        reference.seconds
    ));

    let mut rows = Vec::new();
    for s in &spec.settings {
        let (r, m, seconds) = solve(&x_start, s, &spec.caps)?;
        let row = StepRow {
            solver: solver_name(s.solver).into(),
            kkt_tol: s.tolerances.kkt,
            vol_tol: s.tolerances.volume,
            seconds,
            kkt: m.kkt,
            vol_err: m.vol_err,
            energy: m.energy,
            energy_rel_err: relative_error(m.energy, reference.energy),
            converged: r.converged,
            stop: r.stop,
            target_met: spec.target.met(m.kkt, m.vol_err),
            iterations: r.iterations,
            evaluations: r.evaluations,
            r2: spec.r2,
            dv_from: spec.from,
            dv_to: spec.to,
        };
        progress(&format!(
            "step {:<16} kkt_tol {:.0e} vol_tol {:.0e}: {:8.2} s  kkt {:.2e}  vol_err {:.2e}  dE/E {:.2e}  {:?}",
            row.solver, row.kkt_tol, row.vol_tol, row.seconds, row.kkt, row.vol_err,
            row.energy_rel_err, row.stop
        ));
        rows.push(row);
    }
    Ok(StepStudy {
        spec: spec.clone(),
        vertices: model.n_vertices,
        start_all_converged,
        start,
        start_seconds,
        reference,
        rows,
    })
}

/// One solved volume of [`capped_pathway`].
#[derive(Clone, Debug)]
pub struct CappedStep {
    pub dv: f64,
    pub report: ConstrainedReport,
    /// Measured at the returned shape.
    pub measured: Measured,
}

/// Result of [`capped_pathway`].
#[derive(Clone, Debug)]
pub struct CappedPathway {
    pub steps: Vec<CappedStep>,
    /// Wall time of the whole sweep (solver construction included).
    pub seconds: f64,
    /// False if the sweep stopped before the last volume (budget or repeated failures).
    pub complete: bool,
}

/// The forward sweep of [`pathway::run`] (same predictor, same retry from the previous
/// solution after an unconverged step, same stop after `caps.stop_after_failures` consecutive
/// failures) with the solver of `setting` capped by `caps`, and a wall-time budget
/// `caps.pathway_seconds` checked after every step.
pub fn capped_pathway(
    model: &Model,
    x0: &[f64],
    dv: &[f64],
    setting: &Setting,
    caps: &Caps,
) -> Result<CappedPathway> {
    pathway::check_volumes(dv)?;
    model.check_shape(x0)?;
    let start = Instant::now();
    let mut solver = make_solver(model, setting, caps)?;
    let mut x = x0.to_vec();
    let mut prev: Option<(f64, Vec<f64>)> = None;
    let mut last: Option<(f64, Vec<f64>)> = None;
    let mut failures = 0;
    let mut steps = Vec::with_capacity(dv.len());
    let mut complete = true;
    for (k, &d) in dv.iter().enumerate() {
        if let (Some((v1, x1)), Some((v2, x2))) = (&prev, &last) {
            let t = (d - v2) / (v2 - v1);
            if t.is_finite() && t.abs() <= 2.0 {
                for ((xi, a), b) in x.iter_mut().zip(x1).zip(x2) {
                    *xi = b + t * (b - a);
                }
            }
        }
        let v_target = model.v0 * (1.0 - d);
        let mut report = solver.solve(&mut x, v_target)?;
        if let (false, Some((_, xl))) = (report.converged, &last) {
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
                "{}: non-finite shape at Delta V/V0 = {d}",
                solver_name(setting.solver)
            )));
        }
        failures = if report.converged { 0 } else { failures + 1 };
        steps.push(CappedStep {
            dv: d,
            measured: measure(model, &x, v_target),
            report,
        });
        prev = last.take();
        last = Some((d, x.clone()));
        let more = k + 1 < dv.len();
        let too_many = caps.stop_after_failures > 0 && failures >= caps.stop_after_failures;
        if more && (too_many || start.elapsed().as_secs_f64() > caps.pathway_seconds) {
            complete = false;
            break;
        }
    }
    Ok(CappedPathway {
        steps,
        seconds: start.elapsed().as_secs_f64(),
        complete,
    })
}

/// What the pathway study computes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathwaySpec {
    pub problem: Problem,
    /// Mesh size (R0/a)^2.
    pub r2: f64,
    /// Target Delta V/V0 values (default 0:0.30:0.01).
    pub dv: Vec<f64>,
    /// Newton tolerances of the reference pathway (default kkt 1e-9, volume 1e-12).
    pub reference: Tolerances,
    pub settings: Vec<Setting>,
    pub caps: Caps,
    pub target: Target,
}

impl PathwaySpec {
    /// The default pathway study at mesh size `r2` for `solvers`.
    pub fn new(r2: f64, solvers: &[SolverKind]) -> Self {
        PathwaySpec {
            problem: Problem::default(),
            r2,
            dv: (0..=30)
                .map(|k| pathway::round12(k as f64 * 0.01))
                .collect(),
            reference: Tolerances {
                kkt: 1e-9,
                volume: 1e-12,
            },
            settings: default_pathway_settings(solvers),
            caps: Caps::default(),
            target: Target::default(),
        }
    }
}

/// One row of `pathway.csv`: one solver at one tolerance level over the whole sweep. The
/// per-step measures skip nothing but the energy ones skip volumes whose reference energy is
/// zero (the rest shape).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathwayRow {
    pub solver: String,
    pub kkt_tol: f64,
    pub vol_tol: f64,
    /// Total wall time of the sweep.
    pub seconds: f64,
    /// Worst per-step kkt and vol_err.
    pub kkt: f64,
    pub vol_err: f64,
    /// Median per-step kkt and vol_err.
    pub kkt_median: f64,
    pub vol_err_median: f64,
    /// |E - E_ref| / E_ref at the last volume solved (`last_dv`).
    pub energy_rel_err: f64,
    /// Worst and median per-step |E - E_ref| / E_ref.
    pub energy_rel_err_worst: f64,
    pub energy_rel_err_median: f64,
    /// Every step converged and the sweep reached the last volume.
    pub converged: bool,
    /// Every step met the accuracy target.
    pub target_met: bool,
    pub steps: usize,
    pub steps_converged: usize,
    pub last_dv: f64,
    /// Summed over the steps.
    pub iterations: usize,
    pub evaluations: usize,
    pub r2: f64,
}

/// One step of one pathway (`pathway_steps.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathwayStepRow {
    pub solver: String,
    pub kkt_tol: f64,
    pub vol_tol: f64,
    pub dv: f64,
    pub seconds: f64,
    pub kkt: f64,
    pub vol_err: f64,
    pub energy: f64,
    pub energy_ref: f64,
    pub energy_rel_err: f64,
    pub converged: bool,
    pub stop: Stop,
    pub iterations: usize,
    pub evaluations: usize,
}

/// Result of [`pathway_study`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathwayStudy {
    pub spec: PathwaySpec,
    pub vertices: usize,
    /// The reference pathway: all steps converged, worst kkt and vol_err, wall time.
    pub reference_all_converged: bool,
    pub reference_worst_kkt: f64,
    pub reference_worst_vol_err: f64,
    pub reference_seconds: f64,
    /// Reference energies, one per volume of `spec.dv`.
    pub reference_energy: Vec<f64>,
    pub rows: Vec<PathwayRow>,
    pub step_rows: Vec<PathwayStepRow>,
}

/// Run the pathway study; `progress` gets one line per pathway.
pub fn pathway_study(spec: &PathwaySpec, mut progress: impl FnMut(&str)) -> Result<PathwayStudy> {
    pathway::check_volumes(&spec.dv)?;
    let (model, x_rest) = spec.problem.model(spec.r2)?;
    progress(&format!(
        "pathway study: r2 = {}, {} vertices, {} volumes; reference Newton kkt {:e}",
        spec.r2,
        model.n_vertices,
        spec.dv.len(),
        spec.reference.kkt
    ));
    let reference = capped_pathway(
        &model,
        &x_rest,
        &spec.dv,
        &Setting {
            solver: SolverKind::Newton,
            tolerances: spec.reference,
        },
        &Caps {
            pathway_seconds: f64::INFINITY,
            stop_after_failures: 0,
            ..spec.caps
        },
    )?;
    let e_ref: Vec<f64> = reference.steps.iter().map(|s| s.measured.energy).collect();
    let ref_kkt: Vec<f64> = reference.steps.iter().map(|s| s.measured.kkt).collect();
    let ref_vol: Vec<f64> = reference.steps.iter().map(|s| s.measured.vol_err).collect();
    let reference_all_converged =
        reference.complete && reference.steps.iter().all(|s| s.report.converged);
    progress(&format!(
        "reference pathway: {:.1} s, all converged {}, worst kkt {:.1e}",
        reference.seconds,
        reference_all_converged,
        worst(&ref_kkt)
    ));
    let e_scale = e_ref.iter().copied().fold(0.0, f64::max);
    let mut rows = Vec::new();
    let mut step_rows = Vec::new();
    for s in &spec.settings {
        let p = capped_pathway(&model, &x_rest, &spec.dv, s, &spec.caps)?;
        let name = solver_name(s.solver).to_string();
        let mut e_err = Vec::new();
        for (st, &er) in p.steps.iter().zip(&e_ref) {
            let rel = if er.abs() > 1e-12 * e_scale && er != 0.0 {
                let r = relative_error(st.measured.energy, er);
                e_err.push(r);
                r
            } else {
                0.0
            };
            step_rows.push(PathwayStepRow {
                solver: name.clone(),
                kkt_tol: s.tolerances.kkt,
                vol_tol: s.tolerances.volume,
                dv: st.dv,
                seconds: st.report.seconds,
                kkt: st.measured.kkt,
                vol_err: st.measured.vol_err,
                energy: st.measured.energy,
                energy_ref: er,
                energy_rel_err: rel,
                converged: st.report.converged,
                stop: st.report.stop,
                iterations: st.report.iterations,
                evaluations: st.report.evaluations,
            });
        }
        let kkt: Vec<f64> = p.steps.iter().map(|s| s.measured.kkt).collect();
        let vol: Vec<f64> = p.steps.iter().map(|s| s.measured.vol_err).collect();
        let steps_converged = p.steps.iter().filter(|s| s.report.converged).count();
        let row = PathwayRow {
            solver: name,
            kkt_tol: s.tolerances.kkt,
            vol_tol: s.tolerances.volume,
            seconds: p.seconds,
            kkt: worst(&kkt),
            vol_err: worst(&vol),
            kkt_median: median(&kkt),
            vol_err_median: median(&vol),
            energy_rel_err: e_err.last().copied().unwrap_or(0.0),
            energy_rel_err_worst: worst(&e_err),
            energy_rel_err_median: median(&e_err),
            converged: p.complete && steps_converged == p.steps.len(),
            target_met: p.complete
                && p.steps
                    .iter()
                    .all(|s| spec.target.met(s.measured.kkt, s.measured.vol_err)),
            steps: p.steps.len(),
            steps_converged,
            last_dv: p.steps.last().map_or(0.0, |s| s.dv),
            iterations: p.steps.iter().map(|s| s.report.iterations).sum(),
            evaluations: p.steps.iter().map(|s| s.report.evaluations).sum(),
            r2: spec.r2,
        };
        progress(&format!(
            "pathway {:<16} kkt_tol {:.0e} vol_tol {:.0e}: {:8.1} s  {}/{} conv  worst kkt {:.1e} vol_err {:.1e}  dE/E(last {}) {:.1e}",
            row.solver, row.kkt_tol, row.vol_tol, row.seconds, row.steps_converged, row.steps,
            row.kkt, row.vol_err, row.last_dv, row.energy_rel_err
        ));
        rows.push(row);
    }
    Ok(PathwayStudy {
        spec: spec.clone(),
        vertices: model.n_vertices,
        reference_all_converged,
        reference_worst_kkt: worst(&ref_kkt),
        reference_worst_vol_err: worst(&ref_vol),
        reference_seconds: reference.seconds,
        reference_energy: e_ref,
        rows,
        step_rows,
    })
}

/// Write rows as CSV (via a temporary file and a rename), creating the directory.
pub fn write_rows<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::io(path, std::io::Error::other(e.to_string())))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    crate::render::figure::write_atomic(path, &bytes)
}

/// Read CSV rows (any subset of the written columns, by header name).
pub fn read_rows<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    let mut r =
        csv::Reader::from_path(path).map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    r.deserialize()
        .map(|row| row.map_err(|e| Error::io(path, std::io::Error::other(e))))
        .collect()
}

/// Write a value as pretty JSON (via a temporary file and a rename).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut s = serde_json::to_string_pretty(value)
        .map_err(|e| Error::Numerical(format!("{}: {e}", path.display())))?;
    s.push('\n');
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    crate::render::figure::write_atomic(path, s.as_bytes())
}

/// The fastest row per solver that met the target, as (solver, seconds, kkt_tol, vol_tol);
/// solvers that never met it are left out.
pub fn fastest_to_target<'a>(
    rows: impl IntoIterator<Item = (&'a str, f64, f64, f64, bool)>,
) -> Vec<(String, f64, f64, f64)> {
    let mut best: Vec<(String, f64, f64, f64)> = Vec::new();
    for (solver, seconds, kkt_tol, vol_tol, met) in rows {
        if !met {
            continue;
        }
        match best.iter_mut().find(|b| b.0 == solver) {
            Some(b) if seconds < b.1 => *b = (solver.to_string(), seconds, kkt_tol, vol_tol),
            Some(_) => {}
            None => best.push((solver.to_string(), seconds, kkt_tol, vol_tol)),
        }
    }
    best.sort_by(|a, b| a.1.total_cmp(&b.1));
    best
}

/// What `pollen accuracy` computes: either study may be skipped.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StudyOptions {
    pub step: Option<StepSpec>,
    pub pathway: Option<PathwaySpec>,
}

/// The JSON record `study.json` written beside the CSVs: specs, references, machine load.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StudyRecord {
    pub pollen_version: String,
    pub git_revision: String,
    /// Rayon threads and the 1-minute load average at the start and end (timings are wall
    /// times on a shared machine).
    pub threads: usize,
    pub load_start: Option<f64>,
    pub load_end: Option<f64>,
    pub step: Option<StepStudyRecord>,
    pub pathway: Option<PathwayStudyRecord>,
}

/// [`StepStudy`] without its rows (they are in `step.csv`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepStudyRecord {
    pub spec: StepSpec,
    pub vertices: usize,
    pub start_all_converged: bool,
    pub start: Reference,
    pub start_seconds: f64,
    pub reference: Reference,
}

/// [`PathwayStudy`] without its rows (they are in `pathway.csv` and `pathway_steps.csv`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PathwayStudyRecord {
    pub spec: PathwaySpec,
    pub vertices: usize,
    pub reference_all_converged: bool,
    pub reference_worst_kkt: f64,
    pub reference_worst_vol_err: f64,
    pub reference_seconds: f64,
    pub reference_energy: Vec<f64>,
}

fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Run the studies of `o` and write `out/step.csv`, `out/pathway.csv`,
/// `out/pathway_steps.csv` and `out/study.json` (each study's files as soon as it is done).
/// Returns the summary table ([`summary`]).
pub fn run_study(o: &StudyOptions, out: &Path, mut progress: impl FnMut(&str)) -> Result<String> {
    let mut record = StudyRecord {
        pollen_version: env!("CARGO_PKG_VERSION").into(),
        git_revision: crate::rundir::GIT_REV.into(),
        threads: rayon::current_num_threads(),
        load_start: load_average(),
        load_end: None,
        step: None,
        pathway: None,
    };
    let mut step_rows = Vec::new();
    let mut path_rows = Vec::new();
    if let Some(spec) = &o.step {
        let s = step_study(spec, &mut progress)?;
        write_rows(&out.join("step.csv"), &s.rows)?;
        step_rows = s.rows;
        record.step = Some(StepStudyRecord {
            spec: s.spec,
            vertices: s.vertices,
            start_all_converged: s.start_all_converged,
            start: s.start,
            start_seconds: s.start_seconds,
            reference: s.reference,
        });
        record.load_end = load_average();
        write_json(&out.join("study.json"), &record)?;
    }
    if let Some(spec) = &o.pathway {
        let p = pathway_study(spec, &mut progress)?;
        write_rows(&out.join("pathway.csv"), &p.rows)?;
        write_rows(&out.join("pathway_steps.csv"), &p.step_rows)?;
        path_rows = p.rows;
        record.pathway = Some(PathwayStudyRecord {
            spec: p.spec,
            vertices: p.vertices,
            reference_all_converged: p.reference_all_converged,
            reference_worst_kkt: p.reference_worst_kkt,
            reference_worst_vol_err: p.reference_worst_vol_err,
            reference_seconds: p.reference_seconds,
            reference_energy: p.reference_energy,
        });
        record.load_end = load_average();
        write_json(&out.join("study.json"), &record)?;
    }
    let target = o
        .step
        .as_ref()
        .map(|s| s.target)
        .or(o.pathway.as_ref().map(|p| p.target))
        .unwrap_or_default();
    Ok(summary(&step_rows, &path_rows, &target))
}

/// A plain-text table of every row, then the fastest setting per solver that met `target`
/// (measured kkt and vol_err; pathways: at every step) and its ratio to the fastest overall.
pub fn summary(step: &[StepRow], pathway: &[PathwayRow], target: &Target) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let fastest = |rows: Vec<(&str, f64, f64, f64, bool)>, s: &mut String, what: &str| {
        let best = fastest_to_target(rows);
        let _ = writeln!(
            s,
            "fastest to kkt <= {:e} and vol_err <= {:e} ({what}):",
            target.kkt, target.vol_err
        );
        let t0 = best.first().map_or(1.0, |b| b.1);
        for (solver, seconds, kt, vt) in &best {
            let _ = writeln!(
                s,
                "  {solver:<16} {seconds:9.2} s  (x{:.1})  at kkt_tol {kt:.0e}, vol_tol {vt:.0e}",
                seconds / t0
            );
        }
        for k in SOLVERS {
            let name = solver_name(k);
            if !best.iter().any(|b| b.0 == name) {
                let _ = writeln!(s, "  {name:<16} never met the target");
            }
        }
    };
    if !step.is_empty() {
        let _ = writeln!(
            s,
            "one step (r2 = {}):\n  {:<16} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>5} {:>8}",
            step[0].r2,
            "solver",
            "kkt_tol",
            "vol_tol",
            "seconds",
            "kkt",
            "vol_err",
            "dE/E",
            "conv",
            "iter"
        );
        for r in step {
            let _ = writeln!(
                s,
                "  {:<16} {:>8.0e} {:>8.0e} {:>9.2} {:>9.2e} {:>9.2e} {:>9.2e} {:>5} {:>8}",
                r.solver,
                r.kkt_tol,
                r.vol_tol,
                r.seconds,
                r.kkt,
                r.vol_err,
                r.energy_rel_err,
                r.converged,
                r.iterations
            );
        }
        fastest(
            step.iter()
                .map(|r| {
                    (
                        r.solver.as_str(),
                        r.seconds,
                        r.kkt_tol,
                        r.vol_tol,
                        r.target_met,
                    )
                })
                .collect(),
            &mut s,
            "one step",
        );
    }
    if !pathway.is_empty() {
        let _ =
            writeln!(
            s,
            "pathway (r2 = {}):\n  {:<16} {:>8} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
            pathway[0].r2, "solver", "kkt_tol", "vol_tol", "seconds", "kkt max", "kkt med",
            "vol max", "vol med", "dE/E end", "conv"
        );
        for r in pathway {
            let _ = writeln!(
                s,
                "  {:<16} {:>8.0e} {:>8.0e} {:>9.1} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>3}/{:<3}",
                r.solver, r.kkt_tol, r.vol_tol, r.seconds, r.kkt, r.kkt_median, r.vol_err,
                r.vol_err_median, r.energy_rel_err, r.steps_converged, r.steps
            );
        }
        fastest(
            pathway
                .iter()
                .map(|r| {
                    (
                        r.solver.as_str(),
                        r.seconds,
                        r.kkt_tol,
                        r.vol_tol,
                        r.target_met,
                    )
                })
                .collect(),
            &mut s,
            "pathway, every step",
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const R2: f64 = 20.0;

    fn tol(kkt: f64) -> Tolerances {
        Tolerances {
            kkt,
            volume: kkt / 100.0,
        }
    }

    fn spec(caps: Caps) -> StepSpec {
        let settings = [SolverKind::Newton, SolverKind::LbfgsAugmented]
            .iter()
            .flat_map(|&solver| {
                [1e-3, 1e-7].map(|k| Setting {
                    solver,
                    tolerances: tol(k),
                })
            })
            .collect();
        // From the rest shape: on so coarse a mesh Newton stalls on a pure volume jump from a
        // stressed stationary shape (see `step_study`), which this test is not about.
        StepSpec {
            from: 0.0,
            to: 0.01,
            settings,
            caps,
            ..StepSpec::new(R2, &[])
        }
    }

    #[test]
    fn step_study_rows_are_finite_ordered_and_flagged() {
        let study = step_study(&spec(Caps::default()), |_| {}).expect("study");
        assert!(study.start_all_converged);
        assert!(study.reference.converged, "{:?}", study.reference);
        assert_eq!(study.rows.len(), 4);
        for r in &study.rows {
            for v in [r.seconds, r.kkt, r.vol_err, r.energy, r.energy_rel_err] {
                assert!((0.0..NON_FINITE).contains(&v), "{r:?}");
            }
            assert_eq!(r.converged, r.stop == Stop::Converged, "{r:?}");
            assert_eq!(r.target_met, Target::default().met(r.kkt, r.vol_err));
            if r.solver == "newton" && r.converged {
                // Newton's verdict is exactly its tolerances (measured independently here).
                assert!(r.kkt <= r.kkt_tol && r.vol_err <= r.vol_tol, "{r:?}");
            }
        }
        let newton: Vec<&StepRow> = study.rows.iter().filter(|r| r.solver == "newton").collect();
        assert!(newton.iter().all(|r| r.converged), "{newton:?}");
        assert!(newton[1].kkt_tol < newton[0].kkt_tol);
        assert!(newton[1].kkt <= newton[0].kkt, "{newton:?}");
        // Tight Newton reproduces the reference energy.
        assert!(newton[1].energy_rel_err < 1e-8, "{newton:?}");

        // Capped at two iterations per stage, the first-order rows cannot converge, and say so.
        let capped = step_study(
            &spec(Caps {
                first_order_iterations: 2,
                max_stages: 2,
                ..Caps::default()
            }),
            |_| {},
        )
        .expect("capped study");
        let lbfgs: Vec<&StepRow> = capped
            .rows
            .iter()
            .filter(|r| r.solver == "lbfgs_augmented")
            .collect();
        assert_eq!(lbfgs.len(), 2);
        for r in lbfgs {
            assert!(!r.converged && r.stop != Stop::Converged, "{r:?}");
            assert!(r.iterations <= 4 && r.kkt.is_finite(), "{r:?}");
        }
    }

    /// Same sweep as [`pathway::run`]. (Iteration counts may differ: Newton's refactorization
    /// policy is timing-based.)
    #[test]
    fn capped_pathway_is_pathway_run_with_default_caps() {
        let (model, x0) = Problem::default().model(R2).expect("model");
        let dv: Vec<f64> = (0..=4).map(|k| pathway::round12(k as f64 * 0.01)).collect();
        let setting = Setting {
            solver: SolverKind::Newton,
            tolerances: Tolerances::default(),
        };
        let mine = capped_pathway(&model, &x0, &dv, &setting, &Caps::default()).expect("capped");
        let theirs = pathway::run(
            &model,
            &x0,
            &PathwayOptions {
                dv: dv.clone(),
                ..Default::default()
            },
            false,
            |_, _, _| {},
        )
        .expect("pathway");
        assert!(mine.complete);
        assert_eq!(mine.steps.len(), theirs.steps.len());
        for (a, b) in mine.steps.iter().zip(&theirs.steps) {
            let (ea, eb) = (a.report.energy.total(), b.report.energy.total());
            // Equal up to the rounding of parallel reductions.
            assert!(
                (ea - eb).abs() <= 1e-9 * eb.abs().max(1e-12),
                "{ea} vs {eb}"
            );
            assert!((a.measured.energy - ea).abs() <= 1e-12 * ea.abs().max(1e-12));
        }

        // A zero budget stops after the first step and marks the sweep incomplete.
        let cut = capped_pathway(
            &model,
            &x0,
            &dv,
            &setting,
            &Caps {
                pathway_seconds: 0.0,
                ..Caps::default()
            },
        )
        .expect("cut");
        assert!(!cut.complete && cut.steps.len() == 1);
    }

    #[test]
    fn pathway_study_summarizes_every_setting() {
        let spec = PathwaySpec {
            dv: (0..=3).map(|k| pathway::round12(k as f64 * 0.01)).collect(),
            settings: vec![
                Setting {
                    solver: SolverKind::Newton,
                    tolerances: tol(1e-4),
                },
                Setting {
                    solver: SolverKind::CgAugmented,
                    tolerances: tol(1e-3),
                },
            ],
            ..PathwaySpec::new(R2, &[])
        };
        let study = pathway_study(&spec, |_| {}).expect("study");
        assert!(study.reference_all_converged);
        assert_eq!(study.rows.len(), 2);
        assert_eq!(study.step_rows.len(), 8);
        for r in &study.rows {
            assert_eq!(r.steps, 4);
            assert!(
                r.kkt >= r.kkt_median && r.vol_err >= r.vol_err_median,
                "{r:?}"
            );
            assert!(r.energy_rel_err_worst >= r.energy_rel_err_median);
            assert_eq!(r.converged, r.steps_converged == r.steps);
            assert!(r.seconds > 0.0 && r.energy_rel_err.is_finite());
        }
        // Rows round-trip through the CSV.
        let dir = std::env::temp_dir().join(format!("pollen-accuracy-{}", std::process::id()));
        let path = dir.join("pathway.csv");
        write_rows(&path, &study.rows).expect("write");
        let back: Vec<PathwayRow> = read_rows(&path).expect("read");
        assert_eq!(back, study.rows);
        let table = summary(&[], &study.rows, &Target::default());
        assert!(table.contains("pathway (r2 = 20)") && table.contains("cg_augmented"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn helpers() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
        assert_eq!(relative_error(1.1, 1.0), 0.10000000000000009);
        assert_eq!(relative_error(1.0, 0.0), NON_FINITE);
        let best = fastest_to_target(vec![
            ("a", 3.0, 1e-6, 1e-8, true),
            ("a", 2.0, 1e-5, 1e-7, false),
            ("b", 1.0, 1e-6, 1e-8, true),
            ("a", 2.5, 1e-7, 1e-9, true),
        ]);
        assert_eq!(best.len(), 2);
        assert_eq!((best[0].0.as_str(), best[1].1), ("b", 2.5));
        let g = default_step_settings(&SOLVERS);
        assert_eq!(g.len(), 7 + 5 + 5 + 5);
        assert_eq!(default_pathway_settings(&SOLVERS).len(), 3 + 2 + 2 + 2);
        let pen: Vec<&Setting> = g
            .iter()
            .filter(|s| s.solver == SolverKind::CgPenalty)
            .collect();
        assert_eq!(pen[0].tolerances.volume, 1e-3);
        assert!((pen[0].tolerances.kkt - 1e-2).abs() < 1e-15);
        assert!(make_solver(
            &Problem::default().model(R2).expect("model").0,
            &Setting {
                solver: SolverKind::Newton,
                tolerances: Tolerances {
                    kkt: 0.0,
                    volume: 1e-8
                }
            },
            &Caps::default()
        )
        .is_err());
    }
}
