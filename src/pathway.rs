//! Folding pathways: sweeps of the target volume, each step started from the previous shape
//! (extrapolated from the last two: pathways are smooth between transitions), optionally
//! jittered, optionally followed by the backward (rehydrating) sweep; where both sweeps solved
//! the same volume the lower energy is marked as the pathway and the difference is the
//! hysteresis.
//!
//! # Self-contact
//!
//! With [`PathwayOptions::contact`] set (the default) the solver minimizes the elastic energy
//! plus the self-contact barrier of [`crate::contact`], and every move the pathway makes to a
//! shape outside the solver is collision checked as well: the predictor's extrapolation and the
//! jitter are scaled back to the fraction the collision check certifies from the
//! previous solution, so a start shape never has non-adjacent elements passed through each
//! other ([`Contact::max_safe_fraction`], which checks moves of any length). The start shape
//! itself must be free of self-intersections. While no pair of
//! non-adjacent elements comes within the barrier range everything is bit for bit as without
//! contact.
//!
//! # Minimum volume
//!
//! With [`PathwayOptions::to_min_volume`] the forward sweep goes on past its last requested
//! volume: from the last converged shape it tries Delta V/V0 + h (h = the last step of the
//! list), keeps h after a converged step, halves it after a failed one (restarting from the
//! last converged shape), and stops when h falls below `min_step` or Delta V/V0 would pass
//! `max_dv`. Converged extra steps are ordinary forward steps; the failed probes are kept in
//! [`MinVolumeReport::probes`] only. The smallest volume reached is
//! [`MinVolumeReport::dv_min`].
//!
//! [`run_until`] also takes a condition that sees the start shape of the search and every
//! converged shape of it ([`Verdict`]): it can end the search at a shape (the caller's notion
//! of "as far as the grain goes", e.g. every aperture closed) or reject a shape (e.g. one that
//! passed through itself), which then ends the search at the shape before. [`run`] has no
//! condition.

use crate::contact::{self_intersections, Contact, ContactOptions};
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
    /// Self-contact term of the minimized energy ([`crate::contact`]); None switches it off.
    /// Default on with [`ContactOptions::default`]; a run.json written before contact existed
    /// reads as None (those runs had none).
    #[serde(default)]
    pub contact: Option<ContactOptions>,
    /// Continue past the last requested volume until no smaller volume can be reached
    /// (module docs); None (default) stops at the last requested volume.
    #[serde(default)]
    pub to_min_volume: Option<MinVolumeOptions>,
    /// Threshold s_hat of the area barrier ([`crate::model::barrier`]) of the model the pathway
    /// runs on; None switches it off (the paper's bare Eq. 1). Default on with
    /// [`crate::model::barrier::DEFAULT_AREA_BARRIER`]; a run.json written before the barrier
    /// existed reads as None (those runs had none). [`run`] refuses a model built otherwise.
    #[serde(default)]
    pub area_barrier: Option<f64>,
    /// Restrict every solve to shapes with this k-fold rotational symmetry about z
    /// ([`Model::with_symmetry`]; the Newton solver only), to follow a symmetric branch past
    /// the point where it loses stability. None (default): free shapes. [`run`] refuses a
    /// model built otherwise. Not written when None, so older run.json files and stamps are
    /// unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub symmetry: Option<u32>,
}

/// The step-halving search for the minimum achievable volume (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MinVolumeOptions {
    /// First step in Delta V/V0; 0 (default) takes the last step of the requested volumes
    /// (0.01 if there is only one).
    pub step: f64,
    /// The search stops when the step would be smaller than this (default 1e-3, a tenth of the
    /// paper's volume step).
    pub min_step: f64,
    /// Never try beyond this Delta V/V0 (default 0.9).
    pub max_dv: f64,
}

impl Default for MinVolumeOptions {
    fn default() -> Self {
        MinVolumeOptions {
            step: 0.0,
            min_step: 1e-3,
            max_dv: 0.9,
        }
    }
}

impl MinVolumeOptions {
    /// Check the ranges.
    pub fn validate(&self) -> Result<()> {
        if !(self.step >= 0.0 && self.step < 1.0) {
            return Err(Error::param("step", self.step, "must lie in [0, 1)"));
        }
        if !(self.min_step > 0.0 && self.min_step < 1.0) {
            return Err(Error::param(
                "min_step",
                self.min_step,
                "must lie in (0, 1)",
            ));
        }
        if !(self.max_dv > 0.0 && self.max_dv < 1.0) {
            return Err(Error::param("max_dv", self.max_dv, "must lie in (0, 1)"));
        }
        Ok(())
    }
}

/// Why the minimum-volume search stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MinVolumeStop {
    /// A step of `min_step` (or less) from the last converged shape did not converge.
    MinStep,
    /// The next volume would pass `max_dv`.
    MaxDv,
    /// The requested sweep itself ended unconverged: there was no converged shape to go on from
    /// at its last volume.
    SweepFailed,
    /// The caller's condition ([`Verdict::Stop`]) held at the last converged shape, which is
    /// the end (the reason is [`MinVolumeReport::condition`]).
    Condition,
    /// The caller's condition rejected a converged shape ([`Verdict::Reject`]); the end is the
    /// converged shape before it (the reason is [`MinVolumeReport::condition`]; the rejected
    /// volume is the last probe).
    Rejected,
}

/// What the condition of [`run_until`] says of a shape of the minimum-volume search.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Go on.
    Continue,
    /// This shape is the end of the search (why).
    Stop(String),
    /// This shape is not acceptable: the end is the shape before it (why). At the search's start
    /// shape, which has no shape before it in the search, it acts as [`Verdict::Stop`].
    Reject(String),
}

/// One failed probe of the minimum-volume search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// Target Delta V/V0 tried.
    pub dv: f64,
    /// Step from the last converged volume.
    pub step: f64,
    /// Why the solve stopped, and its residuals.
    pub stop: crate::solve::Stop,
    pub kkt: f64,
    pub vol_err: f64,
}

/// Result of the minimum-volume search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MinVolumeReport {
    /// The largest Delta V/V0 with a converged shape: the minimum volume is (1 - dv_min) V0.
    pub dv_min: f64,
    /// V_min / V0 = 1 - dv_min.
    pub v_min_over_v0: f64,
    /// The step that failed last (below `min_step` when stopped by it).
    pub last_step: f64,
    pub stopped_by: MinVolumeStop,
    /// Why the caller's condition ended the search (`Condition`, `Rejected`); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub condition: Option<String>,
    /// Extra converged steps past the requested volumes.
    pub extra_steps: usize,
    /// Failed probes, in order.
    pub probes: Vec<Probe>,
}

impl MinVolumeReport {
    /// Why the search ended, in words for logs and tables. Only `MinStep` ends on a step that
    /// did not converge; `MaxDv` ends at the search's volume cap (a failed probe before it may
    /// have halved the step, and is in `probes`).
    pub fn why_stopped(&self) -> String {
        let condition = self.condition.as_deref().unwrap_or("-");
        match self.stopped_by {
            MinVolumeStop::MinStep => match self.probes.last() {
                Some(p) => format!(
                    "the step of {:.2e} to Delta V/V0 = {} did not converge ({:?}, kkt {:.1e}) \
                     and a step of {:.2e} is below the smallest allowed",
                    p.step, p.dv, p.stop, p.kkt, self.last_step
                ),
                None => format!(
                    "a step of {:.2e} is below the smallest allowed",
                    self.last_step
                ),
            },
            MinVolumeStop::MaxDv => format!(
                "the next step of {:.2e} would pass the search's largest Delta V/V0",
                self.last_step
            ),
            MinVolumeStop::SweepFailed => {
                "the requested sweep ended unconverged, so the search did not start".into()
            }
            MinVolumeStop::Condition => format!("the end condition held: {condition}"),
            MinVolumeStop::Rejected => {
                format!("the next converged shape was rejected: {condition}")
            }
        }
    }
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
            contact: Some(ContactOptions::default()),
            to_min_volume: None,
            area_barrier: Some(crate::model::barrier::DEFAULT_AREA_BARRIER),
            symmetry: None,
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
    /// This step's energy minus the other sweep's at the same volume (0 if only one);
    /// energies here are the minimized objective, elastic plus contact.
    pub hysteresis: f64,
    /// Smallest distance between non-adjacent elements in contact (within the barrier range)
    /// at the solution, over a; None without contact or while no pair is that close.
    #[serde(default)]
    pub contact_min_distance_a: Option<f64>,
}

/// A computed pathway: steps in order of computation and the shapes asked for.
#[derive(Clone, Debug, Default)]
pub struct Pathway {
    pub steps: Vec<Step>,
    /// (direction, dv, flat positions) for every saved volume.
    pub shapes: Vec<(Direction, f64, Vec<f64>)>,
    /// Positions of every step (kept only when `keep_all` was requested).
    pub all_shapes: Vec<Vec<f64>>,
    /// The minimum-volume search, if it was asked for.
    pub min_volume: Option<MinVolumeReport>,
    /// The contact term's lengths (None without contact).
    pub contact: Option<ContactGeometry>,
}

/// Lengths of a pathway's contact term.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactGeometry {
    /// Mean rest edge length a (mesh units).
    pub a: f64,
    /// Barrier range dhat (mesh units).
    pub dhat: f64,
    /// Smallest distance between non-excluded elements of the rest mesh over a (None if none
    /// is within 2 a).
    pub rest_clearance_a: Option<f64>,
}

/// Contact over a whole pathway (run.json `contact`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactSummary {
    #[serde(flatten)]
    pub geometry: ContactGeometry,
    /// First forward Delta V/V0 whose solution has a pair within the barrier range (None if
    /// the term never acted).
    pub first_contact_dv: Option<f64>,
    /// Largest contact energy of a step (units of rho_ex).
    pub max_e_contact: f64,
    /// Largest number of pairs within the barrier range at a solution.
    pub max_pairs: usize,
    /// Smallest distance of a pair in contact at a solution, over a (None if none).
    pub min_distance_a: Option<f64>,
    /// Seconds spent in the contact term, summed over the steps (Newton only).
    pub seconds: f64,
    /// Trial steps the collision check shortened, summed over the steps.
    pub safe_step_cuts: usize,
}

impl Pathway {
    /// The contact statistics of the pathway (None without contact).
    pub fn contact_summary(&self) -> Option<ContactSummary> {
        let geometry = self.contact?;
        let steps = &self.steps;
        Some(ContactSummary {
            geometry,
            first_contact_dv: steps
                .iter()
                .find(|s| s.direction == Direction::Forward && s.report.contact_pairs > 0)
                .map(|s| s.dv),
            max_e_contact: steps.iter().map(|s| s.report.e_contact).fold(0.0, f64::max),
            max_pairs: steps
                .iter()
                .map(|s| s.report.contact_pairs)
                .max()
                .unwrap_or(0),
            min_distance_a: steps
                .iter()
                .filter_map(|s| s.contact_min_distance_a)
                .reduce(f64::min),
            seconds: steps.iter().map(|s| s.report.time_contact).sum(),
            safe_step_cuts: steps.iter().map(|s| s.report.safe_step_cuts).sum(),
        })
    }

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
                    let (ea, eb) = (a.report.objective(), b.report.objective());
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

/// Run a pathway from the shape `x0`. `progress` is called after every step with the step, its
/// number and the number of steps planned (which grows during a minimum-volume search).
pub fn run(
    model: &Model,
    x0: &[f64],
    o: &PathwayOptions,
    keep_all: bool,
    progress: impl FnMut(&Step, usize, usize),
) -> Result<Pathway> {
    run_until(model, x0, o, keep_all, progress, |_, _| {
        Ok(Verdict::Continue)
    })
}

/// [`run`] with a condition on the minimum-volume search (module docs): `check(dv, x)` is
/// called with the search's start shape and with every shape it converges to, before that
/// shape is recorded; an error from it ends the run. Without `to_min_volume` it is never
/// called.
pub fn run_until(
    model: &Model,
    x0: &[f64],
    o: &PathwayOptions,
    keep_all: bool,
    mut progress: impl FnMut(&Step, usize, usize),
    mut check: impl FnMut(f64, &[f64]) -> Result<Verdict>,
) -> Result<Pathway> {
    if model.area_barrier != o.area_barrier {
        return Err(Error::Mismatch(format!(
            "the model's area barrier {:?} is not the pathway's {:?} (build the model with \
             Model::with_area_barrier)",
            model.area_barrier, o.area_barrier
        )));
    }
    let model_symmetry = model.symmetry.as_ref().map(|r| r.order() as u32);
    if model_symmetry != o.symmetry {
        return Err(Error::Mismatch(format!(
            "the model's symmetry restriction {model_symmetry:?} is not the pathway's {:?} \
             (build the model with Model::with_symmetry)",
            o.symmetry
        )));
    }
    if o.symmetry.is_some() && o.solver != SolverKind::Newton {
        return Err(Error::param(
            "solver",
            format!("{:?}", o.solver),
            "a symmetry-restricted pathway needs the newton solver (the others do not \
             project onto the symmetric shapes)",
        ));
    }
    // A decreasing list is a backward sweep from `x0` (one volume is a forward "sweep").
    let first = if o.dv.len() > 1 && o.dv[1] < o.dv[0] {
        check_monotone(&o.dv, false)?;
        if o.backward || o.to_min_volume.is_some() {
            return Err(Error::param(
                "dv",
                format!("{:?}", o.dv),
                "a decreasing volume list is already a backward sweep (no backward sweep or \
                 minimum-volume search after it)",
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
    if let Some(m) = &o.to_min_volume {
        m.validate()?;
    }
    crate::scene::check_tolerances(&o.tolerances).map_err(|reason| {
        Error::param(
            "tolerances",
            format!(
                "kkt {:e}, volume {:e}",
                o.tolerances.kkt, o.tolerances.volume
            ),
            reason,
        )
    })?;
    let mut solver = VolumeSolver::new(model, o.solver, o.tolerances)?;
    let mut path = Pathway::default();
    if let Some(co) = &o.contact {
        let contact = Contact::from_model(model, &model.x_rest, *co)?;
        let hits = self_intersections(&model.faces, x0);
        if !hits.is_empty() {
            return Err(Error::param(
                "seed shape",
                format!("{} intersecting face pairs", hits.len()),
                "the self-contact term needs a start shape free of self-intersections \
                 (switch contact off to fold it anyway)",
            ));
        }
        let clearance = contact.rest_clearance_over_a();
        path.contact = Some(ContactGeometry {
            a: contact.a(),
            dhat: contact.dhat(),
            rest_clearance_a: clearance.is_finite().then_some(clearance),
        });
        solver.set_contact(Some(contact));
    }
    let mut st = Sweep {
        model,
        o,
        solver,
        rng: Rng::new(o.seed),
        keep_all,
        x: x0.to_vec(),
        prev: None,
        last: None,
        total: o.dv.len() + if o.backward { o.dv.len() } else { 0 },
        done: 0,
    };
    let mut failures = 0;
    for &dv in &o.dv {
        let step = st.step(first, dv, &mut path, &mut progress)?;
        failures = if step { 0 } else { failures + 1 };
        if o.stop_after_failures > 0 && failures >= o.stop_after_failures {
            break;
        }
    }
    if let Some(m) = o.to_min_volume {
        path.min_volume = Some(st.min_volume(&m, &mut path, &mut progress, &mut check)?);
    }
    if o.backward {
        // From the last forward shape back through the requested volumes (the last one again
        // if the sweep went past it).
        let last_dv = path
            .steps
            .last()
            .map(|s| s.dv)
            .unwrap_or(o.dv[o.dv.len() - 1]);
        st.prev = None;
        for &dv in o.dv.iter().rev().filter(|&&v| v < last_dv - 1e-9) {
            st.step(Direction::Backward, dv, &mut path, &mut progress)?;
        }
    }
    path.mark_branches();
    Ok(path)
}

/// The state of a sweep: solver, current shape, the last two solutions for the predictor.
struct Sweep<'a, 'm> {
    model: &'m Model,
    o: &'a PathwayOptions,
    solver: VolumeSolver<'m>,
    rng: Rng,
    keep_all: bool,
    x: Vec<f64>,
    /// The last two solutions of the current direction (Delta V/V0, shape), for the predictor.
    prev: Option<(f64, Vec<f64>)>,
    last: Option<(f64, Vec<f64>)>,
    total: usize,
    done: usize,
}

impl Sweep<'_, '_> {
    /// Move `self.x` by `d` (flat), scaled back to the fraction the collision check certifies
    /// from `self.x` (all of it without contact). Exactly `x + d` when the whole move is safe.
    fn safe_move(&mut self, d: &[f64]) {
        let alpha = match self.solver.contact_mut() {
            Some(c) => c.max_safe_fraction(&self.x, d),
            None => 1.0,
        };
        if alpha >= 1.0 {
            for (xi, di) in self.x.iter_mut().zip(d) {
                *xi += di;
            }
        } else {
            for (xi, di) in self.x.iter_mut().zip(d) {
                *xi += alpha * di;
            }
        }
    }

    /// The start shape of a step to `dv`: the current shape, extrapolated from the last two
    /// solutions and jittered (both collision checked).
    fn start(&mut self, dv: f64) {
        if self.o.predictor {
            if let (Some((v1, x1)), Some((v2, x2))) = (&self.prev, &self.last) {
                let t = (dv - v2) / (v2 - v1);
                if t.is_finite() && t.abs() <= 2.0 {
                    // x = x2 + t (x2 - x1), written as a move from the last solution x2.
                    let predicted: Vec<f64> =
                        x1.iter().zip(x2).map(|(a, b)| b + t * (b - a)).collect();
                    self.x.copy_from_slice(x2);
                    let d: Vec<f64> = predicted.iter().zip(x2).map(|(p, b)| p - b).collect();
                    let alpha = match self.solver.contact_mut() {
                        Some(c) => c.max_safe_fraction(x2, &d),
                        None => 1.0,
                    };
                    if alpha >= 1.0 {
                        self.x = predicted;
                    } else {
                        for (xi, di) in self.x.iter_mut().zip(&d) {
                            *xi += alpha * di;
                        }
                    }
                }
            }
        }
        if self.o.jitter > 0.0 {
            let h = 0.5 * self.o.jitter * self.model.a;
            let d: Vec<f64> = (0..self.x.len()).map(|_| self.rng.range(-h, h)).collect();
            self.safe_move(&d);
            self.solver.invalidate();
        }
    }

    /// Solve from the current shape to `dv` (with the retry from the last solution); the shape
    /// is left in `self.x`.
    fn solve(&mut self, dv: f64) -> Result<ConstrainedReport> {
        let v_target = self.model.v0 * (1.0 - dv);
        let mut report = self.solver.solve(&mut self.x, v_target)?;
        if let (false, true, Some((_, xl))) = (report.converged, self.o.predictor, &self.last) {
            // Retry from the previous solution without extrapolation.
            let mut xr = xl.clone();
            self.solver.invalidate();
            let mut retry = self.solver.solve(&mut xr, v_target)?;
            retry.seconds += report.seconds;
            retry.iterations += report.iterations;
            retry.evaluations += report.evaluations;
            if retry.converged || retry.kkt < report.kkt {
                self.x = xr;
                report = retry;
            }
        }
        if !self.x.iter().all(|c| c.is_finite()) {
            return Err(Error::Numerical(format!(
                "non-finite shape at Delta V/V0 = {dv}"
            )));
        }
        Ok(report)
    }

    /// Record a solved step: progress, saved shapes, predictor history. Returns whether it
    /// converged.
    fn record(
        &mut self,
        d: Direction,
        dv: f64,
        report: ConstrainedReport,
        path: &mut Pathway,
        progress: &mut impl FnMut(&Step, usize, usize),
    ) -> bool {
        // Evaluated at the kept shape (the solver's last evaluation may belong to a discarded
        // attempt), so the distance matches the shape written out.
        let x = &self.x;
        let contact_min_distance_a = self.solver.contact_mut().and_then(|c| {
            c.energy(x);
            let m = c.stats().min_distance_over_a;
            (c.active_pairs() > 0 && m.is_finite()).then_some(m)
        });
        let mut report = report;
        if let Some(c) = self.solver.contact_mut() {
            report.e_contact = c.stats().energy;
            report.contact_pairs = c.active_pairs();
        }
        let step = Step {
            direction: d,
            dv,
            report,
            on_pathway: true,
            hysteresis: 0.0,
            contact_min_distance_a,
        };
        self.done += 1;
        progress(&step, self.done, self.total.max(self.done));
        let converged = step.report.converged;
        if self.o.save.iter().any(|s| (s - dv).abs() < 1e-9) {
            path.shapes.push((d, dv, self.x.clone()));
        }
        if self.keep_all {
            path.all_shapes.push(self.x.clone());
        }
        path.steps.push(step);
        self.prev = self.last.take();
        self.last = Some((dv, self.x.clone()));
        converged
    }

    /// One step of a sweep to `dv` in direction `d`. Returns whether it converged.
    fn step(
        &mut self,
        d: Direction,
        dv: f64,
        path: &mut Pathway,
        progress: &mut impl FnMut(&Step, usize, usize),
    ) -> Result<bool> {
        self.start(dv);
        let report = self.solve(dv)?;
        Ok(self.record(d, dv, report, path, progress))
    }

    /// The minimum-volume search (module docs), from the end of the forward sweep.
    fn min_volume(
        &mut self,
        m: &MinVolumeOptions,
        path: &mut Pathway,
        progress: &mut impl FnMut(&Step, usize, usize),
        check: &mut impl FnMut(f64, &[f64]) -> Result<Verdict>,
    ) -> Result<MinVolumeReport> {
        let dv = &self.o.dv;
        let mut h = if m.step > 0.0 {
            m.step
        } else if dv.len() >= 2 {
            dv[dv.len() - 1] - dv[dv.len() - 2]
        } else {
            0.01
        };
        let last_ok = path
            .steps
            .last()
            .filter(|s| s.direction == Direction::Forward && s.report.converged)
            .map(|s| s.dv);
        let mut report = MinVolumeReport {
            dv_min: last_ok.unwrap_or(f64::NAN),
            v_min_over_v0: 1.0 - last_ok.unwrap_or(f64::NAN),
            last_step: h,
            stopped_by: MinVolumeStop::SweepFailed,
            condition: None,
            extra_steps: 0,
            probes: Vec::new(),
        };
        let Some(mut dv_ok) = last_ok else {
            // No converged end shape: report the largest converged forward volume, if any.
            let best = path
                .steps
                .iter()
                .filter(|s| s.direction == Direction::Forward && s.report.converged)
                .map(|s| s.dv)
                .fold(0.0, f64::max);
            report.dv_min = best;
            report.v_min_over_v0 = 1.0 - best;
            return Ok(report);
        };
        let mut x_ok = self.x.clone();
        let mut verdict = check(dv_ok, &x_ok)?;
        loop {
            match std::mem::replace(&mut verdict, Verdict::Continue) {
                Verdict::Continue => {}
                Verdict::Stop(why) | Verdict::Reject(why) => {
                    report.stopped_by = MinVolumeStop::Condition;
                    report.condition = Some(why);
                    break;
                }
            }
            if h < m.min_step * (1.0 - 1e-9) {
                report.stopped_by = MinVolumeStop::MinStep;
                break;
            }
            let target = round12(dv_ok + h);
            if target > m.max_dv + 1e-12 {
                report.stopped_by = MinVolumeStop::MaxDv;
                break;
            }
            self.total = self.total.max(self.done + 1);
            self.start(target);
            let rep = self.solve(target)?;
            let v = if rep.converged {
                check(target, &self.x)?
            } else {
                Verdict::Continue
            };
            if let Verdict::Reject(why) = v {
                report.probes.push(Probe {
                    dv: target,
                    step: h,
                    stop: rep.stop,
                    kkt: rep.kkt,
                    vol_err: rep.vol_err,
                });
                self.x.copy_from_slice(&x_ok);
                report.stopped_by = MinVolumeStop::Rejected;
                report.condition = Some(why);
                break;
            }
            if rep.converged {
                verdict = v;
                self.record(Direction::Forward, target, rep, path, progress);
                dv_ok = target;
                x_ok.copy_from_slice(&self.x);
                report.extra_steps += 1;
            } else {
                report.probes.push(Probe {
                    dv: target,
                    step: h,
                    stop: rep.stop,
                    kkt: rep.kkt,
                    vol_err: rep.vol_err,
                });
                // Back to the last converged shape, without extrapolation from it.
                self.x.copy_from_slice(&x_ok);
                self.prev = None;
                self.solver.invalidate();
                h *= 0.5;
            }
            report.last_step = h;
        }
        report.dv_min = dv_ok;
        report.v_min_over_v0 = 1.0 - dv_ok;
        // The minimum-volume shape is always kept.
        if !path
            .shapes
            .iter()
            .any(|(d, v, _)| *d == Direction::Forward && (v - dv_ok).abs() < 1e-9)
        {
            path.shapes.push((Direction::Forward, dv_ok, x_ok));
        }
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aperture::{ApertureSpec, Psi};
    use crate::study::{rest_mesh, MeshInput};

    /// Only a search that ran out of step length is described as ending on an unconverged step;
    /// one stopped by the volume cap says so, even after a failed probe halved its step.
    #[test]
    fn the_stop_reason_names_the_cap_or_the_failed_step() {
        let probe = Probe {
            dv: 0.95,
            step: 0.05,
            stop: crate::solve::Stop::Stalled,
            kkt: 3e-3,
            vol_err: 0.0,
        };
        let mut m = MinVolumeReport {
            dv_min: 0.9,
            v_min_over_v0: 0.1,
            last_step: 0.025,
            stopped_by: MinVolumeStop::MaxDv,
            condition: None,
            extra_steps: 12,
            probes: vec![probe],
        };
        let cap = m.why_stopped();
        assert!(
            cap.contains("would pass") && !cap.contains("did not converge"),
            "{cap}"
        );
        m.stopped_by = MinVolumeStop::MinStep;
        let failed = m.why_stopped();
        assert!(
            failed.contains("to Delta V/V0 = 0.95 did not converge (Stalled"),
            "{failed}"
        );
        m.stopped_by = MinVolumeStop::Condition;
        m.condition = Some("the colpi closed".into());
        assert!(m.why_stopped().ends_with("the colpi closed"));
    }

    /// A tricolpate (A_ap/A0 = 1/3, pole-to-pole colpi) model on a coarse sphere.
    fn tricolpate(r2: f64, gamma: f64, f: f64) -> Model {
        let spec = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        let (rest, topo, _, _) = rest_mesh(
            &MeshInput::Sphere {
                r2,
                seed: 1,
                symmetry: None,
            },
            &spec,
        )
        .unwrap();
        Model::new(&rest, &topo, crate::model::Material { gamma, f }).unwrap()
    }

    #[test]
    fn a_symmetry_restricted_pathway_stays_on_the_symmetric_branch() {
        // Tricolpate, f = 0.1, gamma = 7000 (the convergence study's grain) on a coarse C3 mesh.
        // Free, the pathway leaves C3 symmetry (rounding noise grows along unstable modes);
        // restricted, every step converges (kkt measured in the full space, so each answer is a
        // stationary point of the full energy) and stays symmetric to rounding.
        let spec = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        let input = MeshInput::Sphere {
            r2: 30.0,
            seed: 1,
            symmetry: Some(3),
        };
        let (rest, topo, _, _) = rest_mesh(&input, &spec).unwrap();
        let material = crate::model::Material {
            gamma: 7000.0,
            f: 0.1,
        };
        let free = Model::new(&rest, &topo, material).unwrap();
        let rot = crate::mesh::symmetry::Rotation::detect(&rest, 3).unwrap();
        let restricted = free.clone().with_symmetry(Some(rot.clone())).unwrap();
        let dv = parse_volumes("0:0.3:0.05").unwrap();
        let o_free = PathwayOptions {
            dv: dv.clone(),
            ..Default::default()
        };
        let o_sym = PathwayOptions {
            dv,
            symmetry: Some(3),
            ..Default::default()
        };
        // Options and model must agree, and only Newton projects.
        assert!(run(&free, &free.x_rest, &o_sym, false, |_, _, _| {}).is_err());
        assert!(run(&restricted, &free.x_rest, &o_free, false, |_, _, _| {}).is_err());
        let lbfgs = PathwayOptions {
            solver: SolverKind::LbfgsAugmented,
            ..o_sym.clone()
        };
        let err = run(&restricted, &free.x_rest, &lbfgs, false, |_, _, _| {}).unwrap_err();
        assert!(err.to_string().contains("newton"), "{err}");
        let a = run(&free, &free.x_rest, &o_free, true, |_, _, _| {}).unwrap();
        let b = run(&restricted, &free.x_rest, &o_sym, true, |_, _, _| {}).unwrap();
        let worst = |p: &Pathway| {
            p.all_shapes
                .iter()
                .map(|x| rot.asymmetry(x))
                .fold(0.0, f64::max)
        };
        assert!(
            worst(&a) > 1e-6,
            "free pathway stayed symmetric: {}",
            worst(&a)
        );
        assert!(
            worst(&b) < 1e-12,
            "restricted pathway left C3: {}",
            worst(&b)
        );
        assert_eq!(b.steps.len(), 7);
        for s in &b.steps {
            assert!(s.report.converged, "{} {:?}", s.dv, s.report.stop);
        }
    }

    /// (all crossings, crossings of faces more than one ring apart) of the shape `x`.
    fn crossings(model: &Model, x: &[f64]) -> (usize, usize) {
        let hits = self_intersections(&model.faces, x);
        let mut adj: std::collections::HashSet<(u32, u32)> = Default::default();
        for e in &model.edges {
            adj.insert((e[0], e[1]));
            adj.insert((e[1], e[0]));
        }
        let beyond = hits
            .iter()
            .filter(|&&(f, g)| {
                let (f, g) = (model.faces[f as usize], model.faces[g as usize]);
                !f.iter().any(|&u| g.iter().any(|&w| adj.contains(&(u, w))))
            })
            .count();
        (hits.len(), beyond)
    }

    #[test]
    fn the_condition_ends_the_minimum_volume_search_where_it_says() {
        // A condition that stops at the first shape past 0.2 ends the search there; one that
        // rejects it ends the search at the shape before, and the rejected volume is the last
        // probe. The start shape (0.1) is shown to the condition first.
        let model = tricolpate(40.0, 1000.0, 0.1);
        let o = PathwayOptions {
            dv: parse_volumes("0:0.1:0.05").unwrap(),
            to_min_volume: Some(MinVolumeOptions {
                min_step: 0.01,
                max_dv: 0.5,
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut seen = Vec::new();
        let stop = run_until(
            &model,
            &model.x_rest,
            &o,
            false,
            |_, _, _| {},
            |dv, x| {
                assert_eq!(x.len(), model.x_rest.len());
                seen.push(dv);
                Ok(if dv > 0.2 {
                    Verdict::Stop(format!("past 0.2 at {dv}"))
                } else {
                    Verdict::Continue
                })
            },
        )
        .unwrap();
        let m = stop.min_volume.as_ref().unwrap();
        assert_eq!(seen.first(), Some(&0.1));
        assert_eq!(m.stopped_by, MinVolumeStop::Condition);
        assert_eq!(m.dv_min, 0.25, "{m:?}");
        assert_eq!(m.condition.as_deref(), Some("past 0.2 at 0.25"));
        assert_eq!(stop.steps.last().unwrap().dv, 0.25);
        assert!(stop.shapes.iter().any(|(_, v, _)| *v == 0.25));
        let reject = run_until(
            &model,
            &model.x_rest,
            &o,
            false,
            |_, _, _| {},
            |dv, _| {
                Ok(if dv > 0.2 {
                    Verdict::Reject("too far".into())
                } else {
                    Verdict::Continue
                })
            },
        )
        .unwrap();
        let r = reject.min_volume.as_ref().unwrap();
        assert_eq!(r.stopped_by, MinVolumeStop::Rejected);
        assert_eq!(r.dv_min, 0.2, "{r:?}");
        assert_eq!(r.probes.last().map(|p| p.dv), Some(0.25));
        assert_eq!(reject.steps.last().unwrap().dv, 0.2);
        // The kept end shape is the one solved at 0.2, not the rejected one.
        let (_, _, x_end) = reject.shapes.iter().find(|(_, v, _)| *v == 0.2).unwrap();
        let v_end = model.volume(x_end);
        assert!(
            (v_end / model.v0 - 0.8).abs() < 1e-8,
            "{}",
            v_end / model.v0
        );
        // A stop at the start shape ends the search before any extra step.
        let at_start = run_until(
            &model,
            &model.x_rest,
            &o,
            false,
            |_, _, _| {},
            |_, _| Ok(Verdict::Stop("at once".into())),
        )
        .unwrap();
        let s = at_start.min_volume.unwrap();
        assert_eq!((s.dv_min, s.extra_steps), (0.1, 0));
    }

    #[test]
    fn driven_past_closure_the_barrier_keeps_the_shell_from_passing_through_itself() {
        // Tricolpate, f = 0.01, gamma = 10000 on a coarse mesh, dried until all three colpi are
        // closed (Delta V/V0 = 0.45 at this resolution) and then on to the minimum volume.
        let model = tricolpate(60.0, 10000.0, 0.01);
        let on = PathwayOptions {
            dv: parse_volumes("0:0.45:0.05").unwrap(),
            to_min_volume: Some(MinVolumeOptions {
                min_step: 0.02,
                max_dv: 0.5,
                ..Default::default()
            }),
            ..Default::default()
        };
        let a = run(&model, &model.x_rest, &on, true, |_, _, _| {}).unwrap();
        let mut worst_one_ring = 0;
        for (s, x) in a.steps.iter().zip(&a.all_shapes) {
            let (all, beyond) = crossings(&model, x);
            eprintln!(
                "dv {}: converged {}, E_c {:.3e}, {} pairs, crossings {all} ({beyond} beyond one ring)",
                s.dv, s.report.converged, s.report.e_contact, s.report.contact_pairs
            );
            assert_eq!(beyond, 0, "dv {}: faces passed through each other", s.dv);
            assert!(s.report.e_contact.is_finite() && s.report.e_contact >= 0.0);
            worst_one_ring = worst_one_ring.max(all);
        }
        let summary = a.contact_summary().unwrap();
        assert!(
            summary.first_contact_dv.is_some_and(|v| v <= 0.45),
            "{summary:?}"
        );
        assert!(summary.max_e_contact > 0.0 && summary.max_pairs > 0);
        // The minimum-volume search stopped, reported the last converged volume and kept it.
        let m = a.min_volume.as_ref().expect("min volume report");
        eprintln!("{m:?}; one-ring crossings at most {worst_one_ring}");
        let last = a.steps.last().unwrap();
        assert!(m.dv_min >= 0.45 && m.dv_min <= 0.5);
        assert_eq!(last.dv, m.dv_min);
        assert!(last.report.converged);
        assert!(m.probes.iter().all(|p| p.dv > m.dv_min));
        assert!(match m.stopped_by {
            MinVolumeStop::MinStep => m.last_step < 0.02,
            MinVolumeStop::MaxDv => m.dv_min + m.last_step > 0.5,
            MinVolumeStop::SweepFailed | MinVolumeStop::Condition | MinVolumeStop::Rejected => {
                false
            }
        });
        assert!(a.shapes.iter().any(|(_, v, _)| *v == m.dv_min));
        // Without the term the same pathway passes faces through each other.
        let off = PathwayOptions {
            contact: None,
            to_min_volume: None,
            ..on
        };
        let b = run(&model, &model.x_rest, &off, true, |_, _, _| {}).unwrap();
        let beyond = crossings(&model, b.all_shapes.last().unwrap()).1;
        eprintln!(
            "without contact at dv {}: {beyond} crossings beyond one ring",
            b.steps.last().unwrap().dv
        );
        assert!(beyond > 0);
    }

    #[test]
    fn coarse_regimes_that_hold_at_low_resolution() {
        // Of the regime validation cases (make validate-regimes), the two asymmetric ones land
        // in their paper regime on a coarse mesh too ((R0/a)^2 = 100, steps of 0.05): gamma 7000
        // with f = 0.1 (C3 lost) and the homogeneous shell f = 1 (sunken exine). The other two
        // do not hold here: gamma 10000, f = 0.01 has one colpus closed (asymmetric; open at
        // the paper's resolution, closed in the paper) and gamma 1000, f = 0.01 stops
        // converging before 0.35 (as at the paper's resolution).
        let spec = ApertureSpec::Colpi {
            n: 3,
            area: 1.0 / 3.0,
            psi: Psi(f64::INFINITY),
        };
        let (rest, topo, _, _) = rest_mesh(
            &MeshInput::Sphere {
                r2: 100.0,
                seed: 1,
                symmetry: None,
            },
            &spec,
        )
        .unwrap();
        for f in [0.1, 1.0] {
            let model =
                Model::new(&rest, &topo, crate::model::Material { gamma: 7000.0, f }).unwrap();
            let o = PathwayOptions {
                dv: parse_volumes("0:0.35:0.05").unwrap(),
                ..Default::default()
            };
            let path = run(&model, &model.x_rest, &o, true, |_, _, _| {}).unwrap();
            let a = crate::analyze::analyze_pathway(&rest, &topo, &spec, &path, None).unwrap();
            let last = a.steps.last().unwrap();
            assert!(path.steps.last().unwrap().report.converged);
            assert_eq!(last.dv, 0.35);
            assert_eq!(
                last.regime(),
                crate::analysis::Regime::Asymmetric,
                "f = {f}: {:?}",
                last.classification
            );
            assert_eq!(last.descriptors.intersections, 0);
        }
    }

    #[test]
    fn contact_changes_nothing_before_it_acts() {
        // Fig. 2's shell on a coarse mesh up to Delta V/V0 = 0.2, where no pair of non-adjacent
        // elements is within the barrier range yet: every number and every coordinate must be
        // the same with and without the contact term (the collision checks certify every step
        // in full, so the iterates are identical).
        let model = tricolpate(60.0, 7000.0, 0.01);
        let on = PathwayOptions {
            dv: parse_volumes("0:0.2:0.05").unwrap(),
            jitter: 0.05,
            ..Default::default()
        };
        assert!(on.contact.is_some(), "contact is on by default");
        let off = PathwayOptions {
            contact: None,
            ..on.clone()
        };
        let a = run(&model, &model.x_rest, &on, true, |_, _, _| {}).unwrap();
        let b = run(&model, &model.x_rest, &off, true, |_, _, _| {}).unwrap();
        assert_eq!(a.steps.len(), b.steps.len());
        for ((sa, sb), (xa, xb)) in a
            .steps
            .iter()
            .zip(&b.steps)
            .zip(a.all_shapes.iter().zip(&b.all_shapes))
        {
            let (ra, rb) = (&sa.report, &sb.report);
            assert!(ra.converged, "dv {}: {ra:?}", sa.dv);
            assert_eq!(ra.e_contact, 0.0, "dv {}", sa.dv);
            assert_eq!(ra.contact_pairs, 0);
            assert_eq!(ra.safe_step_cuts, 0);
            assert_eq!(
                (ra.energy.stretch.to_bits(), ra.energy.bend.to_bits()),
                (rb.energy.stretch.to_bits(), rb.energy.bend.to_bits()),
                "dv {}: {} vs {}",
                sa.dv,
                ra.energy.total(),
                rb.energy.total()
            );
            assert_eq!(
                (ra.iterations, ra.kkt.to_bits()),
                (rb.iterations, rb.kkt.to_bits())
            );
            assert!(xa == xb, "dv {}: shapes differ", sa.dv);
        }
        let summary = a.contact_summary().expect("contact summary");
        assert_eq!(summary.first_contact_dv, None);
        assert_eq!(summary.max_e_contact, 0.0);
        assert!(b.contact_summary().is_none());
    }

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
