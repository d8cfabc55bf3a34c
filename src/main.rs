//! `pollen`: the command-line front end. Each subcommand parses its arguments into a library
//! spec and calls the library; errors are reported once, as one line, with a non-zero exit.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use pollen::aperture::{parse_fraction, ApertureSpec, Psi};
use pollen::contact::ContactOptions;
use pollen::mesh::{ply, sphere, Topology};
use pollen::model::{Material, Model, Workspace};
use pollen::pathway::{parse_volumes, MinVolumeOptions, PathwayOptions};
use pollen::solve::precond::{Cholesky, Ordering, Precision};
use pollen::solve::{SolverKind, Tolerances};
use pollen::study::{self, FoldSpec, MeshInput};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "pollen",
    version,
    about = "Elastic model of pollen-grain infolding (harmomegathy)"
)]
struct Cli {
    /// Less output (no per-step progress).
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Build a sphere triangulation and print its statistics.
    Mesh {
        /// (R0/a)^2, a the mean edge length.
        #[arg(long, default_value_t = 592.4)]
        r2: f64,
        #[arg(long, default_value_t = study::MESH_SEED)]
        seed: u64,
        /// Make the sphere k-fold symmetric about z.
        #[arg(long, default_value_t = 1)]
        symmetry: u32,
        /// Write the mesh here (binary PLY).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print statistics as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Energy parts and volume of a shape, labels taken from the rest mesh.
    Energy {
        #[arg(long)]
        rest: PathBuf,
        #[arg(long)]
        shape: PathBuf,
        #[arg(long)]
        gamma: f64,
        #[arg(long)]
        f: f64,
        #[arg(long)]
        json: bool,
    },
    /// Fold a grain along a volume pathway and write a run directory.
    Fold(FoldArgs),
    /// Recompute the shape descriptors and regimes of a run directory (no solving).
    Analyze {
        /// Run directory written by `pollen fold`.
        dir: PathBuf,
    },
    /// Regimes of fold runs at one volume, checked against expected ones (exit status 1 if one
    /// differs): prints one line per run with the criteria behind its regime.
    Regime {
        /// Delta V/V0 of the forward step to read.
        #[arg(long, default_value_t = 0.35)]
        dv: f64,
        /// Run directories, each optionally with the expected regime: DIR or DIR=closed|open|asymmetric.
        #[arg(required = true)]
        runs: Vec<String>,
    },
    /// Draw the mesh figure (triangulation with coordination, edge-length histogram) from a PLY.
    FigureMesh {
        /// Mesh file (PLY) written by `pollen mesh`.
        #[arg(long)]
        mesh: PathBuf,
        /// Output stem: writes STEM.svg, STEM.png and the provenance sidecar STEM.json.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw Fig. 2 (sizes, elongation, energy along a pathway, with shape insets) from a run.
    FigureFig2 {
        #[arg(long)]
        run: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw Fig. 5 (several pathways compared) from run directories.
    FigureFig5 {
        /// Run directories, in the paper's order (regular, open, asymmetric).
        #[arg(long, required = true)]
        run: Vec<PathBuf>,
        /// Vertical marker at this Delta V/V0 (the paper marks 0.18).
        #[arg(long)]
        mark_dv: Option<f64>,
        #[arg(long, default_value = "")]
        mark_label: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw a phase diagram (cross-sections on the (f, gamma) grid) from a phase CSV stem.
    FigurePhase {
        /// Stem of the phase data: `data/phase_n3` reads data/phase_n3.csv and
        /// data/phase_n3_sections.csv.
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "")]
        title: String,
        /// Figure name recorded in the provenance sidecar (fig3, s-phase-n2, ...).
        #[arg(long)]
        name: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw Fig. 4 (regimes for several n) from phase CSV stems, in panel order.
    FigureFig4 {
        #[arg(long, required = true)]
        data: Vec<PathBuf>,
        /// Draw each point's forward branch (the pathway from the sphere alone) instead of its
        /// answer (the lowest state found).
        #[arg(long)]
        forward: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the SI strain map (edges coloured by (l - l0)/l0, two viewpoints) from a run.
    FigureSStrain {
        #[arg(long)]
        run: PathBuf,
        /// Volumes Delta V/V0 to draw (the nearest saved shape of each).
        #[arg(long, value_delimiter = ',', default_value = "0.16,0.35")]
        dv: Vec<f64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the SI aperture-area figure (pathways, closure against the ellipsoid estimate).
    FigureSArea {
        /// Run directories (colpi), e.g. A_ap/A0 = 0.25, 1/3, 0.41.
        #[arg(long, required = true)]
        run: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the SI aperture-shape figure (Psi from colpus to pore: grains, sections, shapes).
    FigureSApertureShape {
        /// Run directories, colpus first.
        #[arg(long, required = true)]
        run: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw the SI convergence figure (energies on several meshes, C3 branch, sections at 0.35).
    FigureSConvergence {
        /// Run directories, coarsest mesh first; a sibling DIR_c3 holds a C3-symmetric branch.
        #[arg(long, required = true)]
        run: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Mesh-convergence table of a convergence stage: OUT (CSV), OUT with .json (continuum
    /// limit, assumptions) and .md (the report's table); --report splices the table into a file.
    ConvergenceTable {
        /// The convergence stage directory (run directories r<r2>, r<r2>_seed, r<r2>_c3).
        #[arg(long, default_value = "data/convergence")]
        data: PathBuf,
        #[arg(long, default_value = "data/convergence.csv")]
        out: PathBuf,
        /// Replace the generated block of this markdown file (between its convergence-table
        /// markers) with the table.
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Draw the discretization error against run time (s-mesh-error) from convergence tables.
    FigureSMeshError {
        /// convergence.csv files, one per solver; the first gives the reference limit.
        #[arg(long, required = true)]
        table: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// (Re)write the ParaView files of a run directory: shapes/*.vtp, rest.vtp, pathway.pvd.
    ExportVtk {
        /// Run directory written by `pollen fold` or `pollen run`.
        dir: PathBuf,
    },
    /// Run a pipeline stage: every fold of a scene file, skipping up-to-date runs.
    Run {
        /// Scene file (pipeline/*.toml).
        scene: PathBuf,
        /// Quick mode: the scene's [quick] overrides (coarse mesh, coarse volume steps).
        #[arg(long)]
        quick: bool,
        /// Data directory (default: data, or data/quick in quick mode).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Phase scenes only: solve just the grid points with gamma >= this (the cheap part of
        /// a diagram first); the diagram's CSV is written only once every point is done, until
        /// then `<scene>_partial.csv` (see `phase-collect`).
        #[arg(long)]
        gamma_min: Option<f64>,
    },
    /// Collect the finished points of a phase scene without solving: the diagram's CSVs when
    /// every point is done, else `<scene>_partial.{csv,json}` naming the missing points (drawn
    /// by `figure-phase --data <data>/<scene>_partial`).
    PhaseCollect(PhaseSceneArgs),
    /// Neighbour continuation of a phase diagram: every finished point restarted from the
    /// answers of its grid neighbours (one constrained solve each), a lower answer adopted;
    /// then the diagram is collected as `phase-collect` does. `pollen run` does this itself
    /// (scene key `[refine] rounds`).
    PhaseRefine {
        #[command(flatten)]
        at: PhaseSceneArgs,
        /// Rounds (default: the scene's `[refine] rounds`).
        #[arg(long)]
        rounds: Option<usize>,
        #[arg(long)]
        quiet: bool,
    },
    /// Re-read a phase diagram's answers with this binary's shape analysis: every done point
    /// read by an older analysis (`analysis_version` below the current one) gets its answer
    /// shape (its `answer.ply`, or that branch solved again and checked against the recorded
    /// energy), its answer fields read again and, in a scene with the minimum-volume search,
    /// the continuation run again; energies and branches stay as recorded. Then the diagram
    /// is collected as `phase-collect` does. Resumable; points it cannot re-read are named.
    PhaseReread {
        #[command(flatten)]
        at: PhaseSceneArgs,
        /// Re-read each point's forward branch instead (the `forward_*` columns): its forward
        /// pathway solved again from the sphere, checked against the recorded forward energy.
        #[arg(long)]
        forward: bool,
        #[arg(long)]
        quiet: bool,
    },
    /// Stability suite: extreme and stiff folds, each checked independently of the solver
    /// (residuals, lowest tangent eigenvalue, NaN-free outputs), and the buckling of the
    /// homogeneous shell against the thin-shell estimate. Writes cases.csv, steps.csv,
    /// buckling.csv, table.md, stability.json; exit status 1 if a case shows a bug.
    Stability {
        /// Stability scene.
        #[arg(default_value = "pipeline/stability.toml")]
        scene: PathBuf,
        /// Quick mode: the scene's [quick] subset on coarse meshes.
        #[arg(long)]
        quick: bool,
        /// Only these cases (comma list; the buckling study only if the list names "buckling").
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        /// Output directory (default data/stability, or data/quick/stability with --quick).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Plan a phase sweep as a Slurm job array: plan.json, tasks.tsv, sweep.sbatch, submit.sh.
    Plan(PlanArgs),
    /// Run one array task of a planned sweep; points already done are skipped.
    RunTask {
        /// Sweep directory written by `pollen plan`.
        dir: PathBuf,
        /// Array task index (in the script: $SLURM_ARRAY_TASK_ID).
        #[arg(long)]
        index: usize,
    },
    /// Merge a sweep's results into the diagram's CSVs, or list its missing and failed points
    /// (and exit non-zero).
    Collect {
        /// Sweep directory written by `pollen plan`.
        dir: PathBuf,
    },
    /// Solver accuracy against run time (writes the CSVs), or with --figure its figure.
    Accuracy(AccuracyArgs),
    /// Time energy+gradient, Hessian assembly and the preconditioner (analysis, factorization,
    /// one solve, for each ordering and precision) on a mesh.
    Bench {
        #[arg(long, default_value_t = 592.4)]
        r2: f64,
        #[arg(long, default_value_t = 200)]
        repeats: usize,
    },
}

/// `pollen plan`: a phase scene as a Slurm array (see src/sweep.rs).
/// A phase scene and where its data live (`phase-collect`, `phase-refine`).
#[derive(clap::Args)]
struct PhaseSceneArgs {
    /// Phase scene file (pipeline/phase_n<k>.toml).
    scene: PathBuf,
    #[arg(long)]
    quick: bool,
    /// Data directory (default: data, or data/quick in quick mode).
    #[arg(long)]
    data: Option<PathBuf>,
}

impl PhaseSceneArgs {
    /// The scene and its plan in the chosen mode and data directory.
    fn plan(&self) -> Result<(pollen::phase::PhaseScene, pollen::phase::PhasePlan)> {
        let sc = pollen::phase::PhaseScene::read(&self.scene)?;
        let data = self
            .data
            .clone()
            .unwrap_or_else(|| PathBuf::from(if self.quick { "data/quick" } else { "data" }));
        let plan = sc.plan(&self.scene, self.quick, &data)?;
        Ok((sc, plan))
    }
}

#[derive(clap::Args)]
struct PlanArgs {
    /// Phase scene file (pipeline/phase_n*.toml).
    scene: PathBuf,
    /// Quick mode: the scene's [quick] overrides (coarse mesh, small grid).
    #[arg(long)]
    quick: bool,
    /// Sweep directory to write (results already in it are kept).
    #[arg(long)]
    out: PathBuf,
    /// Points per array task.
    #[arg(long, default_value_t = 1)]
    chunk: usize,
    /// Array tasks running at once (sbatch --array=...%N).
    #[arg(long)]
    max_running: Option<usize>,
    /// Rayon threads per task. The values depend on it: a local `pollen run` agrees with the
    /// sweep when it runs with as many threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// CPUs per task (default: --threads).
    #[arg(long)]
    cpus_per_task: Option<usize>,
    /// Wall-time limit per task (Slurm format).
    #[arg(long, default_value = "01:00:00")]
    time: String,
    /// Memory per task (Slurm --mem).
    #[arg(long, default_value = "2G")]
    mem: String,
    #[arg(long)]
    partition: Option<String>,
    #[arg(long)]
    account: Option<String>,
    /// Job name (default pollen-<scene>).
    #[arg(long)]
    job_name: Option<String>,
    /// A further sbatch option for the script, e.g. --sbatch=--qos=short (repeatable).
    #[arg(long = "sbatch", allow_hyphen_values = true)]
    sbatch: Vec<String>,
    /// The pollen binary as the compute nodes see it (default: this one).
    #[arg(long)]
    pollen: Option<PathBuf>,
}

#[derive(clap::Args)]
struct FoldArgs {
    /// Number of apertures (0 = homogeneous shell).
    #[arg(long, default_value_t = 3)]
    n: usize,
    /// Aperture area fraction A_ap/A0 (decimal or ratio, e.g. 1/3).
    #[arg(long, default_value = "1/3", value_parser = parse_fraction)]
    area: f64,
    /// Aperture shape Psi (inf = colpus, 1 = pore).
    #[arg(long, default_value = "inf")]
    psi: Psi,
    /// FvK number gamma = eps_ex R0^2 / rho_ex.
    #[arg(long)]
    gamma: f64,
    /// Aperture softness f.
    #[arg(long)]
    f: f64,
    /// Target volumes: start:stop:step or a comma list of Delta V/V0.
    #[arg(long, default_value = "0:0.35:0.01", value_parser = parse_volume_list)]
    dv: VolumeList,
    /// Also sweep back (rehydrate) from the last shape.
    #[arg(long)]
    backward: bool,
    /// Jitter before each step, in units of the mean edge length (cube edge).
    #[arg(long, default_value_t = 0.0)]
    jitter: f64,
    /// Seed of the jitter.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Start from this shape (PLY, same topology) instead of the rest sphere.
    #[arg(long)]
    seed_shape: Option<PathBuf>,
    /// Sphere mesh size (R0/a)^2.
    #[arg(long, default_value_t = 592.4, conflicts_with = "mesh")]
    r2: f64,
    /// Use this rest mesh (PLY) instead of building a sphere.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Seed of the sphere mesh.
    #[arg(long, default_value_t = study::MESH_SEED)]
    mesh_seed: u64,
    /// Build the sphere k-fold symmetric about z (pollen::mesh::sphere::build_symmetric).
    #[arg(long, conflicts_with = "mesh")]
    mesh_symmetry: Option<u32>,
    /// Restrict every solve to shapes with the mesh's k-fold symmetry (the symmetric branch,
    /// followed even where it is unstable; newton only). Needs --mesh-symmetry.
    #[arg(long, requires = "mesh_symmetry")]
    symmetric: bool,
    /// Delta V/V0 values whose shapes are written.
    #[arg(long, value_delimiter = ',')]
    save: Vec<f64>,
    /// newton (default), cg-penalty (the paper's), cg-augmented, lbfgs-augmented.
    #[arg(long, default_value = "newton")]
    solver: SolverKind,
    /// Relative stationarity tolerance.
    #[arg(long, default_value_t = 1e-6)]
    kkt_tol: f64,
    /// Volume tolerance |V - Vt|/V0.
    #[arg(long, default_value_t = 1e-10)]
    vol_tol: f64,
    /// Do not extrapolate start shapes from the last two solutions.
    #[arg(long)]
    no_predictor: bool,
    /// Switch the self-contact term off (the paper's Eq. 1 alone: past closure the shell can
    /// pass through itself).
    #[arg(long)]
    no_contact: bool,
    /// Switch the area barrier off (the paper's Eq. 1 alone: a very soft, compressed aperture
    /// can then crush a triangle, where the energy is not smooth; see pollen::model::barrier).
    #[arg(long)]
    no_area_barrier: bool,
    /// Area-barrier threshold: faces below this fraction of their rest area are pushed back.
    #[arg(long, default_value_t = pollen::model::barrier::DEFAULT_AREA_BARRIER)]
    area_barrier: f64,
    /// Contact pairs within this many rings of each other are excluded (see pollen::contact).
    #[arg(long, default_value_t = ContactOptions::default().exclude_rings)]
    contact_exclude_rings: usize,
    /// Contact barrier range dhat in mean edge lengths a.
    #[arg(long, default_value_t = ContactOptions::default().dhat_over_a)]
    contact_dhat: f64,
    /// Go on past the last volume of --dv, halving the step after each failed one, until a step
    /// of --min-step cannot converge; the smallest volume reached goes to run.json and stdout.
    #[arg(long)]
    to_min_volume: bool,
    /// Smallest step of the --to-min-volume search (Delta V/V0).
    #[arg(long, default_value_t = 1e-3, requires = "to_min_volume")]
    min_step: f64,
    /// Largest Delta V/V0 the --to-min-volume search tries.
    #[arg(long, default_value_t = 0.9, requires = "to_min_volume")]
    max_dv: f64,
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct AccuracyArgs {
    /// Draw figures/s-accuracy from the CSVs in --data instead of computing them.
    #[arg(long)]
    figure: bool,
    /// Directory holding step.csv and pathway.csv (with --figure).
    #[arg(long, default_value = "data/accuracy")]
    data: PathBuf,
    /// Output: the CSV directory (default data/accuracy), or with --figure the figure stem
    /// (default figures/s-accuracy).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Mesh size (R0/a)^2 of the one-step study.
    #[arg(long, default_value_t = 592.4)]
    r2_step: f64,
    /// Mesh size (R0/a)^2 of the pathway study.
    #[arg(long, default_value_t = 200.0)]
    r2_pathway: f64,
    /// Solvers to compare (comma list).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "newton,cg-penalty,cg-augmented,lbfgs-augmented"
    )]
    solvers: Vec<SolverKind>,
    /// Skip the one-step study.
    #[arg(long)]
    skip_step: bool,
    /// Skip the pathway study.
    #[arg(long)]
    skip_pathway: bool,
    /// CG_DESCENT / L-BFGS iterations per penalty stage.
    #[arg(long, default_value_t = 20_000)]
    max_iterations: usize,
    /// Wall-time budget of one pathway in seconds (exceeded: recorded as not converged).
    #[arg(long, default_value_t = 120.0)]
    pathway_seconds: f64,
}

fn accuracy(a: AccuracyArgs, quiet: bool) -> Result<()> {
    use pollen::accuracy as acc;
    if a.figure {
        let out = a.out.unwrap_or_else(|| PathBuf::from("figures/s-accuracy"));
        let fig = pollen::render::accuracy_fig::write_accuracy_figure(&a.data, &out)?;
        println!("{}", fig.png_path.display());
        return Ok(());
    }
    let caps = acc::Caps {
        first_order_iterations: a.max_iterations,
        pathway_seconds: a.pathway_seconds,
        ..Default::default()
    };
    let o = acc::StudyOptions {
        step: (!a.skip_step).then(|| acc::StepSpec {
            caps,
            ..acc::StepSpec::new(a.r2_step, &a.solvers)
        }),
        pathway: (!a.skip_pathway).then(|| acc::PathwaySpec {
            caps,
            ..acc::PathwaySpec::new(a.r2_pathway, &a.solvers)
        }),
    };
    let out = a.out.unwrap_or_else(|| PathBuf::from("data/accuracy"));
    let table = acc::run_study(&o, &out, |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })?;
    print!("{table}");
    Ok(())
}

/// A list of target volumes as one clap value.
#[derive(Clone, Debug)]
struct VolumeList(Vec<f64>);

fn parse_volume_list(s: &str) -> std::result::Result<VolumeList, String> {
    parse_volumes(s).map(VolumeList)
}

fn main() {
    let cli = Cli::parse();
    // faer's sequential kernels beat its rayon ones for our Hessian (see solve::precond).
    faer::set_global_parallelism(faer::Par::Seq);
    // Run the command on a rayon worker thread: parallel kernels called from inside the pool
    // (`rayon::join` on a worker) start in microseconds, while calls from outside it are
    // injected and wait on a sleeping worker, which measured 0.45-0.76 ms instead of 0.40 ms per
    // energy+gradient evaluation at (R0/a)^2 = 592.4 on this 2-core machine.
    if let Err(e) = rayon::scope(|_| run(cli)) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Mesh {
            r2,
            seed,
            symmetry,
            out,
            json,
        } => {
            let t = Instant::now();
            let mesh = sphere::build_symmetric(r2, 1.0, seed, symmetry)?;
            let topo = Topology::new(&mesh)?;
            let stats = mesh.stats(&topo);
            if let Some(p) = &out {
                if let Some(dir) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
                }
                ply::write(p, &mesh, ply::PlyFormat::BinaryLittleEndian)?;
            }
            if json {
                let mut v = serde_json::to_value(&stats)?;
                v["seconds"] = serde_json::json!(t.elapsed().as_secs_f64());
                println!("{v}");
            } else {
                println!(
                    "V {}  E {}  F {}  V-E+F {}",
                    stats.vertices, stats.edges, stats.faces, stats.euler
                );
                let hist: Vec<String> = stats
                    .coordination
                    .iter()
                    .map(|(k, c)| format!("{k}:{c}"))
                    .collect();
                println!("coordination {}", hist.join(" "));
                println!(
                    "edge min/a {:.4}  max/a {:.4}",
                    stats.edge_min, stats.edge_max
                );
                println!(
                    "R0/a {:.4}  (R0/a)^2 {:.2} (requested {r2})",
                    stats.r0_over_a, stats.r2
                );
            }
        }
        Cmd::Energy {
            rest,
            shape,
            gamma,
            f,
            json,
        } => {
            let rest_mesh = ply::read(&rest)?;
            let topo = Topology::new(&rest_mesh).with_context(|| format!("{}", rest.display()))?;
            let s = ply::read(&shape)?;
            if s.n_vertices() != rest_mesh.n_vertices() || s.faces != rest_mesh.faces {
                bail!(
                    "{}: {} vertices / {} faces, but the rest mesh {} has {} / {} (or other faces)",
                    shape.display(),
                    s.n_vertices(),
                    s.faces.len(),
                    rest.display(),
                    rest_mesh.n_vertices(),
                    rest_mesh.faces.len()
                );
            }
            let model = Model::new(&rest_mesh, &topo, Material { gamma, f })?;
            model.check_shape(s.flat())?;
            let e = model.energy(s.flat());
            let v = model.volume(s.flat());
            if json {
                println!(
                    "{}",
                    serde_json::json!({"e_stretch": e.stretch, "e_bend": e.bend,
                        "energy": e.elastic(), "e_barrier": e.barrier,
                        "volume": v, "v_over_v0": v / model.v0})
                );
            } else {
                println!(
                    "E_stretch {:.10}  E_bend {:.10}  E {:.10}  E_barrier {:.3e}",
                    e.stretch,
                    e.bend,
                    e.elastic(),
                    e.barrier
                );
                println!("V {:.10}  V/V0 {:.10}", v, v / model.v0);
            }
        }
        Cmd::Fold(a) => {
            let spec = FoldSpec {
                apertures: if a.n == 0 {
                    ApertureSpec::None
                } else {
                    ApertureSpec::Colpi {
                        n: a.n,
                        area: a.area,
                        psi: a.psi,
                    }
                },
                material: Material {
                    gamma: a.gamma,
                    f: a.f,
                },
                mesh: match a.mesh {
                    Some(p) => MeshInput::File(p),
                    None => MeshInput::Sphere {
                        r2: a.r2,
                        seed: a.mesh_seed,
                        symmetry: a.mesh_symmetry,
                    },
                },
                pathway: PathwayOptions {
                    dv: a.dv.0,
                    backward: a.backward,
                    jitter: a.jitter,
                    seed: a.seed,
                    predictor: !a.no_predictor,
                    solver: a.solver,
                    tolerances: Tolerances {
                        kkt: a.kkt_tol,
                        volume: a.vol_tol,
                    },
                    save: a.save,
                    contact: (!a.no_contact).then_some(ContactOptions {
                        exclude_rings: a.contact_exclude_rings,
                        dhat_over_a: a.contact_dhat,
                        ..Default::default()
                    }),
                    to_min_volume: a.to_min_volume.then_some(MinVolumeOptions {
                        min_step: a.min_step,
                        max_dv: a.max_dv,
                        ..Default::default()
                    }),
                    area_barrier: (!a.no_area_barrier).then_some(a.area_barrier),
                    symmetry: a.symmetric.then_some(a.mesh_symmetry).flatten(),
                    ..Default::default()
                },
                seed_shape: a.seed_shape,
                out: a.out,
            };
            let quiet = cli.quiet;
            let (info, results) = study::fold(&spec, |s, i, n| {
                let r = &s.report;
                if !r.converged {
                    eprintln!(
                        "warning: {} dv={} did not converge ({:?}, kkt {:.2e}, vol_err {:.2e})",
                        s.direction.name(),
                        s.dv,
                        r.stop,
                        r.kkt,
                        r.vol_err
                    );
                }
                if !quiet {
                    eprintln!(
                        "[{i}/{n}] {} dv={:.4} E={:.6} it={} cg={} fact={} kkt={:.1e} {:.2}s",
                        s.direction.name(),
                        s.dv,
                        r.energy.total(),
                        r.iterations,
                        r.cg_iterations,
                        r.factorizations,
                        r.kkt,
                        r.seconds
                    );
                }
            })?;
            if !info.all_converged {
                eprintln!(
                    "warning: {} step(s) did not converge: {:?}",
                    info.unconverged.len(),
                    info.unconverged
                );
            }
            println!("{} ({:.1} s)", spec.out.display(), info.wall_seconds);
            if let Some(c) = &results.contact {
                match c.first_contact_dv {
                    Some(dv) => println!(
                        "contact from dv = {dv}: max E_c {:.4e}, max {} pairs, min distance {} a",
                        c.max_e_contact,
                        c.max_pairs,
                        c.min_distance_a
                            .map_or("-".to_string(), |d| format!("{d:.4}"))
                    ),
                    None => println!("contact: never within the barrier range"),
                }
            }
            if let Some(m) = &results.min_volume {
                println!(
                    "minimum volume: dv = {} (V/V0 = {}), {} extra steps, stopped by {:?}: {}",
                    m.dv_min,
                    m.v_min_over_v0,
                    m.extra_steps,
                    m.stopped_by,
                    m.why_stopped()
                );
            }
        }
        Cmd::Analyze { dir } => {
            // `{e}`, not the error chain: the message already holds the cause, once.
            let report = pollen::analyze::analyze_dir(&dir).map_err(|e| anyhow::anyhow!("{e}"))?;
            println!("{}", report.summary());
        }
        Cmd::Regime { dv, runs } => regimes(dv, &runs)?,
        Cmd::FigureMesh { mesh, out } => {
            let m = ply::read(&mesh)?;
            let topo = Topology::new(&m).with_context(|| format!("{}", mesh.display()))?;
            let fig = pollen::render::mesh_figure(&m, &topo, &out)?;
            let stats = m.stats(&topo);
            pollen::render::Provenance::new("mesh")
                .input(&mesh)?
                .parameters(serde_json::to_value(&stats)?)
                .output(&fig)
                .write(&out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureFig2 { run, out } => {
            let fig = pollen::render::fig2(&run, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureFig5 {
            run,
            mark_dv,
            mark_label,
            out,
        } => {
            let runs: Vec<(&str, &std::path::Path)> =
                run.iter().map(|p| ("", p.as_path())).collect();
            let opts = pollen::render::Fig5Options {
                mark_dv,
                mark_label,
                inset_run: None,
            };
            let fig = pollen::render::fig5_with(&runs, &out, &opts)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::PhaseRefine { at, rounds, quiet } => {
            let (sc, plan) = at.plan()?;
            refine_phase(&at.scene, &plan, rounds.unwrap_or(sc.refine.rounds), quiet)?;
        }
        Cmd::PhaseReread { at, forward, quiet } => {
            let (_, plan) = at.plan()?;
            reread_phase(&at.scene, &plan, forward, quiet)?;
        }
        Cmd::PhaseCollect(at) => {
            let (sc, plan) = at.plan()?;
            let rep = pollen::phase::collect_partial(&at.scene, &plan)?;
            let missing: Vec<String> = rep.missing.iter().map(|p| p.name()).collect();
            eprintln!(
                "{}: {}/{} points done{}",
                sc.name,
                rep.done,
                rep.points,
                if missing.is_empty() {
                    String::new()
                } else {
                    format!("; missing {}", missing.join(" "))
                }
            );
            let split: Vec<String> = rep
                .branch_seconds
                .iter()
                .map(|(k, s)| format!("{k} {s:.0} s"))
                .collect();
            eprintln!(
                "  point time {:.0} s (mean {:.0} s per point): {}",
                rep.point_seconds,
                rep.point_seconds / rep.done as f64,
                split.join(", ")
            );
            warn_stale(&rep.stale);
            println!("{}", rep.csv.display());
        }
        Cmd::FigurePhase {
            data,
            title,
            name,
            out,
        } => {
            let fig = pollen::render::phase_figs::phase_grid_figure(&data, &title, &name, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureFig4 { data, forward, out } => {
            let stems: Vec<(String, &std::path::Path)> = data
                .iter()
                .map(|p| {
                    let n = p
                        .file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .trim_start_matches("phase_n")
                        .trim_end_matches("_partial")
                        .to_string();
                    (format!("n = {n}"), p.as_path())
                })
                .collect();
            use pollen::render::phase_figs::{regime_map_figure, MapView};
            let (view, name) = if forward {
                (MapView::Forward, "s-forward")
            } else {
                (MapView::Answer, "fig4")
            };
            let fig = regime_map_figure(&stems, view, name, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureSStrain { run, dv, out } => {
            let fig = pollen::render::strain_fig::strain_figure(&run, &dv, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureSArea { run, out } => {
            let runs: Vec<&std::path::Path> = run.iter().map(|p| p.as_path()).collect();
            let fig = pollen::render::area_fig::area_figure(&runs, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureSApertureShape { run, out } => {
            let runs: Vec<&std::path::Path> = run.iter().map(|p| p.as_path()).collect();
            let fig = pollen::render::aperture_shape_fig::aperture_shape_figure(&runs, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::FigureSConvergence { run, out } => {
            let runs: Vec<&std::path::Path> = run.iter().map(|p| p.as_path()).collect();
            let fig = pollen::render::convergence_fig::convergence_figure(&runs, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::ConvergenceTable { data, out, report } => {
            let (w, md) = pollen::convergence::run_table(&data, &out, report.as_deref())?;
            print!("{md}");
            println!(
                "{} ({}, {})",
                w.csv.display(),
                w.json.display(),
                w.markdown.display()
            );
        }
        Cmd::FigureSMeshError { table, out } => {
            let paths = pollen::render::mesh_error_fig::as_paths(&table);
            let fig = pollen::render::mesh_error_fig::mesh_error_figure(&paths, &out)?;
            println!("{}", fig.svg_path.display());
        }
        Cmd::ExportVtk { dir } => {
            let e = pollen::vtk::export_dir(&dir)?;
            println!(
                "{} ({} shapes, {} timesteps)",
                e.pvd.display(),
                e.shapes.len(),
                e.timesteps.len()
            );
        }
        Cmd::Accuracy(a) => accuracy(a, cli.quiet)?,
        Cmd::Stability {
            scene,
            quick,
            only,
            out,
        } => stability(&scene, quick, &only, out, cli.quiet)?,
        Cmd::Bench { r2, repeats } => bench(r2, repeats)?,
        Cmd::Run {
            scene,
            quick,
            data,
            gamma_min,
        } => run_scene(&scene, quick, data, gamma_min, cli.quiet)?,
        Cmd::Plan(a) => plan_sweep(a)?,
        Cmd::RunTask { dir, index } => run_task(&dir, index, cli.quiet)?,
        Cmd::Collect { dir } => collect(&dir)?,
    }
    Ok(())
}

/// `pollen stability`: run the suite, print the table, fail if a case shows a bug.
fn stability(
    path: &std::path::Path,
    quick: bool,
    only: &[String],
    out: Option<PathBuf>,
    quiet: bool,
) -> Result<()> {
    use pollen::stability::{run_suite, StabilityScene};
    let scene = StabilityScene::read(path)?;
    let out = out.unwrap_or_else(|| {
        PathBuf::from(if quick {
            "data/quick/stability"
        } else {
            "data/stability"
        })
    });
    let report = run_suite(&scene, path, quick, only, &out, |line| {
        if !quiet {
            eprintln!("{line}");
        }
    })?;
    for f in &report.files {
        println!("{}", f.display());
    }
    let failures = report.failures();
    if !failures.is_empty() {
        bail!(
            "{} case(s) show a bug or a failed expectation: {}",
            failures.len(),
            failures
                .iter()
                .map(|r| format!("{} ({}: {})", r.case, r.status, r.message))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(())
}

/// `pollen regime`: print the regime of each run at `dv` and fail if one differs from the
/// expected one.
fn regimes(dv: f64, runs: &[String]) -> Result<()> {
    let mut wrong = Vec::new();
    for spec in runs {
        let (dir, expect) = match spec.rsplit_once('=') {
            Some((d, e)) => (d, Some(e)),
            None => (spec.as_str(), None),
        };
        let row = match pollen::analyze::forward_row(std::path::Path::new(dir), dv) {
            Ok(r) => r,
            Err(e) => {
                // A pathway that stopped before dv (unconverged steps) has no regime there.
                println!("{dir} dv={dv}: no regime ({e})");
                wrong.push(format!("{dir}: no row at dv = {dv}"));
                continue;
            }
        };
        let regime = row.regime.map(|r| r.as_str()).unwrap_or("");
        let verdict = match expect {
            Some(e) if e == regime => "as expected",
            Some(e) => {
                wrong.push(format!("{dir}: {regime}, expected {e}"));
                "DIFFERS"
            }
            None => "",
        };
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.3}"));
        println!(
            "{dir} dv={dv}: {regime} {verdict} (converged {}, n_closed {}, min rim gap {} a, \
             cn {}, mirror {}, concave exine {}, e_contact {:.3e}, intersections {})",
            row.converged,
            row.n_closed.map_or("-".into(), |n| n.to_string()),
            opt(row.min_gap_a),
            opt(row.cn),
            opt(row.mirror),
            opt(row.exine_concave_fraction),
            row.e_contact,
            row.intersections.map_or("-".into(), |n| n.to_string()),
        );
    }
    if !wrong.is_empty() {
        bail!("{} regime(s) differ: {}", wrong.len(), wrong.join("; "));
    }
    Ok(())
}

/// `pollen run`: fold every run of a scene whose stamp changed, then mark the stage done.
fn run_scene(
    path: &std::path::Path,
    quick: bool,
    data: Option<PathBuf>,
    gamma_min: Option<f64>,
    quiet: bool,
) -> Result<()> {
    use pollen::scene::{stamp, up_to_date, Scene};
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    if pollen::phase::is_phase_scene(&text) {
        return run_phase(path, quick, data, gamma_min, quiet);
    }
    if gamma_min.is_some() {
        bail!(
            "{}: --gamma-min applies to phase-diagram scenes only",
            path.display()
        );
    }
    let scene = Scene::read(path)?;
    let data = data.unwrap_or_else(|| PathBuf::from(if quick { "data/quick" } else { "data" }));
    let runs = scene.resolve(path, quick, &data)?;
    let stage = data.join(&scene.name);
    std::fs::create_dir_all(&stage).with_context(|| format!("{}", stage.display()))?;
    let done = stage.join(".done");
    let _ = std::fs::remove_file(&done);
    let mut summary = Vec::new();
    for (k, (name, spec)) in runs.iter().enumerate() {
        let st = stamp(spec);
        if up_to_date(spec, &st) {
            if !quiet {
                eprintln!("[{}/{}] {name}: up to date", k + 1, runs.len());
            }
            summary.push(format!("{name} {st} cached"));
            continue;
        }
        let bar = if quiet {
            indicatif::ProgressBar::hidden()
        } else {
            let b = indicatif::ProgressBar::new(spec.pathway.dv.len() as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(format!("[{}/{}] {name}", k + 1, runs.len()));
            b
        };
        let (info, _) = study::fold(spec, |s, i, n| {
            bar.set_length(n as u64);
            bar.set_position(i as u64);
            bar.set_message(format!("dv={} {:.2}s/step", s.dv, s.report.seconds));
            if !s.report.converged {
                bar.suspend(|| {
                    eprintln!(
                        "warning: {name} {} dv={} did not converge ({:?}, kkt {:.2e})",
                        s.direction.name(),
                        s.dv,
                        s.report.stop,
                        s.report.kkt
                    )
                });
            }
        })
        .with_context(|| format!("scene {} run {name}", path.display()))?;
        bar.finish_and_clear();
        pollen::rundir::write_atomic(&spec.out.join("stamp"), format!("{st}\n").as_bytes())?;
        eprintln!(
            "[{}/{}] {name}: {:.1} s{}",
            k + 1,
            runs.len(),
            info.wall_seconds,
            if info.all_converged {
                String::new()
            } else {
                format!(", UNCONVERGED: {:?}", info.unconverged)
            }
        );
        summary.push(format!("{name} {st} computed"));
    }
    pollen::rundir::write_atomic(&done, (summary.join("\n") + "\n").as_bytes())?;
    Ok(())
}

/// `pollen run` for a phase-diagram scene: every grid point with its branch search, two at a
/// time, resumable; then the diagram's CSVs.
fn run_phase(
    path: &std::path::Path,
    quick: bool,
    data: Option<PathBuf>,
    gamma_min: Option<f64>,
    quiet: bool,
) -> Result<()> {
    use pollen::phase::{self, PhaseScene};
    let scene = PhaseScene::read(path)?;
    let data = data.unwrap_or_else(|| PathBuf::from(if quick { "data/quick" } else { "data" }));
    let plan = scene.plan(path, quick, &data)?;
    let done = plan.out.join(".done");
    let _ = std::fs::remove_file(&done);
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(plan.points.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} points {msg} ({elapsed}, eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_prefix(scene.name.clone());
        b
    };
    let progress = |name: &str, event: phase::Progress, k: usize, _: usize| {
        bar.set_position(k as u64);
        match event {
            phase::Progress::Solved(r) => {
                let line = format!(
                    "{name}: {} elongation {:.3} E {:.3} branches {} ({}){} {:.0} s",
                    r.regime,
                    r.elongation,
                    r.energy,
                    r.n_branches,
                    r.branch,
                    if r.converged { "" } else { " UNCONVERGED" },
                    r.seconds
                );
                bar.set_message(line.clone());
                bar.suspend(|| eprintln!("  {line}"));
            }
            phase::Progress::UpToDate => bar.set_message(format!("{name}: up to date")),
            phase::Progress::Branch(b) if !quiet => {
                let line = format!("{name}: {b}");
                bar.set_message(line.clone());
                bar.suspend(|| eprintln!("    {line}"));
            }
            phase::Progress::Branch(_) => {}
        }
    };
    if let Some(g) = gamma_min {
        let start = std::time::Instant::now();
        let (computed, rep) = phase::run_subset(path, &plan, g, progress)
            .with_context(|| format!("phase scene {}", path.display()))?;
        bar.finish_and_clear();
        eprintln!(
            "{}: gamma >= {g}: {computed} points computed in {:.1} s; diagram {}/{} done -> {}",
            scene.name,
            start.elapsed().as_secs_f64(),
            rep.done,
            rep.points,
            rep.csv.display()
        );
        if rep.missing.is_empty() {
            std::fs::create_dir_all(&plan.out)?;
            pollen::rundir::write_atomic(&done, format!("{}\n", rep.csv.display()).as_bytes())?;
        }
        return Ok(());
    }
    let rep = phase::run(path, &plan, progress)
        .with_context(|| format!("phase scene {}", path.display()))?;
    bar.finish_and_clear();
    eprintln!(
        "{}: {} points ({} computed, {} up to date) in {:.1} s -> {}",
        scene.name,
        rep.points,
        rep.computed,
        rep.cached,
        rep.seconds,
        rep.csv.display()
    );
    warn_stale(&rep.stale);
    if scene.refine.rounds > 0 {
        refine_phase(path, &plan, scene.refine.rounds, quiet)?;
    }
    std::fs::create_dir_all(&plan.out)?;
    pollen::rundir::write_atomic(&done, format!("{}\n", rep.csv.display()).as_bytes())?;
    Ok(())
}

/// Say which points of a diagram were read by an older analysis than this binary's.
fn warn_stale(stale: &[String]) {
    if !stale.is_empty() {
        eprintln!(
            "warning: {} points were read by an older shape analysis than this binary's \
             (version {}); `pollen phase-reread` brings them up to date: {}",
            stale.len(),
            pollen::analysis::VERSION,
            stale.join(" ")
        );
    }
}

/// Re-read a phase diagram ([`pollen::reread`]), with a line per point and a summary.
fn reread_phase(
    path: &std::path::Path,
    plan: &pollen::phase::PhasePlan,
    forward: bool,
    quiet: bool,
) -> Result<()> {
    use pollen::reread::Outcome;
    let describe = |o: &Outcome| match o {
        Outcome::Reread {
            regime: (a, b),
            min_volume_regime: (ma, mb),
            recomputed,
        } => {
            let end = match (ma, mb) {
                (Some(ma), Some(mb)) => format!(", minimum-volume end {ma} -> {mb}"),
                (None, None) => String::new(),
                (ma, mb) => format!(", minimum-volume end {ma:?} -> {mb:?}"),
            };
            format!(
                "{a} -> {b}{end}{}",
                match (*recomputed, forward) {
                    (true, true) => " (forward pathway solved again)",
                    (true, false) => " (answer solved again)",
                    (false, _) => "",
                }
            )
        }
        Outcome::Stale(why) => format!("NOT re-read: {why}"),
    };
    let progress = |e: pollen::reread::Event| {
        if !quiet {
            eprintln!(
                "  {}: {} in {:.0} s",
                e.point,
                describe(e.outcome),
                e.seconds
            );
        }
    };
    let rep = if forward {
        pollen::reread::reread_forward(path, plan, progress)
    } else {
        pollen::reread::reread(path, plan, progress)
    }
    .with_context(|| format!("re-reading phase scene {}", path.display()))?;
    let changed = rep
        .points
        .iter()
        .filter(|(_, o)| match o {
            Outcome::Reread {
                regime,
                min_volume_regime,
                ..
            } => regime.0 != regime.1 || min_volume_regime.0 != min_volume_regime.1,
            Outcome::Stale(_) => false,
        })
        .count();
    let left: Vec<&str> = rep
        .points
        .iter()
        .filter(|(_, o)| matches!(o, Outcome::Stale(_)))
        .map(|(p, _)| p.as_str())
        .collect();
    eprintln!(
        "re-read {} {}of {} done points in {:.1} s ({} already current); {} changed regime{}",
        rep.points.len() - left.len(),
        if forward { "forward branches " } else { "" },
        rep.done,
        rep.seconds,
        rep.current,
        changed,
        if left.is_empty() {
            String::new()
        } else {
            format!("; left stale: {}", left.join(" "))
        }
    );
    warn_stale(&rep.collected.stale);
    println!("{}", rep.collected.csv.display());
    Ok(())
}

/// Neighbour continuation of a phase diagram ([`pollen::refine`]), with a line per solve and a
/// summary.
fn refine_phase(
    path: &std::path::Path,
    plan: &pollen::phase::PhasePlan,
    rounds: usize,
    quiet: bool,
) -> Result<()> {
    use pollen::refine::Event;
    let progress = |e: Event| match e {
        _ if quiet => {}
        Event::Answer {
            point,
            recovered: true,
            seconds,
            ..
        } => eprintln!("  answer shape of {point} recomputed in {seconds:.0} s"),
        Event::Answer {
            point,
            resumed,
            recorded,
            reached,
            seconds,
            ..
        } => eprintln!(
            "  answer shape of {point} NOT recovered{} in {seconds:.0} s: its branch {}, \
             recorded E {recorded:.6} (it seeds no neighbour)",
            if resumed {
                " (read from an earlier run's checkpoint)"
            } else {
                ""
            },
            match reached {
                Some(e) => format!(
                    "reaches E {e:.6} ({:+.1e} relative)",
                    (e - recorded) / recorded.abs().max(1.0)
                ),
                None => "does not reach the diagram's volume".into(),
            }
        ),
        Event::Solve {
            point,
            from,
            branch: b,
            resumed,
        } => eprintln!(
            "  refine {point} from {from}: E {:.4}{} {} {:.0} s{}",
            b.energy,
            if pollen::phase::admissible(b) {
                ""
            } else {
                " (not admissible)"
            },
            b.regime,
            b.seconds,
            if resumed {
                " (read back from its checkpoint)"
            } else {
                ""
            }
        ),
    };
    let (rep, collected) = pollen::refine::refine(path, plan, rounds, progress)
        .with_context(|| format!("refining phase scene {}", path.display()))?;
    eprintln!(
        "refine{}: {} solves in {} rounds, {:.1} s; {}{}{}",
        if rep.cached {
            " (up to date: the refinement of these search results is on disk)"
        } else {
            ""
        },
        rep.solves,
        rep.rounds,
        rep.seconds,
        rep.changes(),
        if rep.recovered.is_empty() {
            String::new()
        } else {
            format!(
                "; {} lost answer shapes recomputed in {:.1} s",
                rep.recovered.len(),
                rep.recover_seconds
            )
        },
        if rep.without_answer.is_empty() {
            String::new()
        } else {
            format!(
                "; {} converged points have no answer shape to seed from ({})",
                rep.without_answer.len(),
                rep.without_answer.join(" ")
            )
        }
    );
    for (p, b, old, new) in &rep.improved {
        let why = if new >= old {
            ", the earlier answer unconverged"
        } else {
            ""
        };
        eprintln!("  {p}: {old:.4} -> {new:.4} ({b}{why})");
    }
    println!("{}", collected.csv.display());
    Ok(())
}

/// `pollen plan`: write a sweep directory for a phase scene.
fn plan_sweep(a: PlanArgs) -> Result<()> {
    use pollen::sweep::{SweepOptions, SweepPlan};
    let pollen_bin = match a.pollen {
        Some(p) => p,
        None => std::env::current_exe()
            .and_then(|p| p.canonicalize())
            .context("locating this pollen binary (pass --pollen)")?,
    };
    let opts = SweepOptions {
        chunk: a.chunk,
        max_running: a.max_running,
        threads: a.threads,
        cpus_per_task: a.cpus_per_task,
        time: a.time,
        mem: a.mem,
        partition: a.partition,
        account: a.account,
        job_name: a.job_name,
        extra: a.sbatch,
        pollen: pollen_bin,
    };
    let plan = SweepPlan::from_scene(&a.scene, a.quick, opts)?;
    plan.write(&a.out)?;
    let waves: Vec<String> = plan
        .wave_ranges()
        .iter()
        .map(|(x, y)| format!("{x}-{y}"))
        .collect();
    eprintln!(
        "{}{}: {} points in {} array tasks (waves: tasks {}); submit with {}",
        plan.scene,
        if plan.quick { " (quick)" } else { "" },
        plan.points.len(),
        plan.tasks.len(),
        waves.join(", then "),
        a.out.join("submit.sh").display()
    );
    println!("{}", a.out.join("sweep.sbatch").display());
    Ok(())
}

/// `pollen run-task`: one array task; exits non-zero if a point failed.
fn run_task(dir: &std::path::Path, index: usize, quiet: bool) -> Result<()> {
    use pollen::sweep::{self, FailPoint, Outcome, TaskEvent, TaskOptions, FAIL_ENV};
    let opts = TaskOptions {
        fail: std::env::var(FAIL_ENV)
            .map(|v| FailPoint::parse_list(&v))
            .unwrap_or_default(),
    };
    let rep = sweep::run_task(dir, index, &opts, &|event| match event {
        TaskEvent::Branch { point, id, branch } if !quiet => {
            eprintln!("  {point} ({id}): {branch}")
        }
        TaskEvent::Branch { .. } => {}
        TaskEvent::Point(st) => match st.outcome {
            Outcome::Done if !quiet => {
                eprintln!("{} ({}): done in {:.1} s", st.point, st.id, st.seconds)
            }
            Outcome::Done => {}
            Outcome::Failed => eprintln!(
                "{} ({}): FAILED after {:.1} s: {}",
                st.point,
                st.id,
                st.seconds,
                st.error.as_deref().unwrap_or("")
            ),
        },
    })
    .with_context(|| format!("task {index} of {}", dir.display()))?;
    if !quiet && !rep.skipped.is_empty() {
        eprintln!("done before, skipped: {}", rep.skipped.join(" "));
    }
    eprintln!(
        "task {index}: {} computed, {} skipped, {} failed in {:.1} s",
        rep.computed.len(),
        rep.skipped.len(),
        rep.failed.len(),
        rep.seconds
    );
    if !rep.failed.is_empty() {
        let names: Vec<&str> = rep.failed.iter().map(|(n, _)| n.as_str()).collect();
        bail!(
            "task {index}: {} point(s) failed: {}",
            names.len(),
            names.join(" ")
        );
    }
    Ok(())
}

/// `pollen collect`: the diagram's CSVs, or the gaps on stdout and a non-zero exit.
fn collect(dir: &std::path::Path) -> Result<()> {
    let rep = pollen::sweep::collect(dir)?;
    println!(
        "{}: {} of {} points done (wall time {:.1} s from the first point's start to the last \
         one's end; {:.1} s of point time)",
        rep.scene, rep.done, rep.points, rep.sweep_seconds, rep.point_seconds
    );
    if let Some(r) = &rep.refined {
        println!(
            "refine: {} solves in {} rounds, {:.1} s; {}",
            r.solves,
            r.rounds,
            r.seconds,
            r.changes()
        );
    }
    for g in &rep.gaps {
        match &g.error {
            Some(e) => println!("failed  task {}  {}  {}: {e}", g.task, g.point, g.id),
            None => println!("missing task {}  {}  {}", g.task, g.point, g.id),
        }
    }
    match &rep.csv {
        Some(csv) => println!("{}", csv.display()),
        None => {
            let tasks: Vec<String> = rep.gap_tasks().iter().map(|t| t.to_string()).collect();
            println!(
                "to fill the gaps (done points are skipped): {}/submit.sh  (tasks {})",
                dir.display(),
                tasks.join(",")
            );
            let failed = rep.gaps.iter().filter(|g| g.error.is_some()).count();
            bail!(
                "{}: {} point(s) failed and {} missing; no CSV written",
                dir.display(),
                failed,
                rep.gaps.len() - failed
            );
        }
    }
    Ok(())
}

/// Median wall time of `f` over `repeats` calls, in seconds.
fn median(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[t.len() / 2]
}

fn bench(r2: f64, repeats: usize) -> Result<()> {
    let spec = ApertureSpec::Colpi {
        n: 3,
        area: 1.0 / 3.0,
        psi: Psi(f64::INFINITY),
    };
    let (rest, topo, _, _) = study::rest_mesh(
        &MeshInput::Sphere {
            r2,
            seed: study::MESH_SEED,
            symmetry: None,
        },
        &spec,
    )?;
    let model = Model::new(
        &rest,
        &topo,
        Material {
            gamma: 7000.0,
            f: 0.01,
        },
    )?;
    let mut rng = pollen::rng::Rng::new(3);
    let x: Vec<f64> = rest
        .flat()
        .iter()
        .map(|c| c + 0.01 * model.a * rng.range(-1.0, 1.0))
        .collect();
    let mut g = vec![0.0; model.dim()];
    let threads = rayon::current_num_threads();
    let mut ws1 = Workspace::with_chunks(&model, 1);
    let mut wsn = Workspace::new(&model);
    let serial = median(repeats, || {
        model.energy_grad(&x, &mut g, &mut ws1);
    });
    let parallel = median(repeats, || {
        model.energy_grad(&x, &mut g, &mut wsn);
    });
    let mut h = model.hessian_pattern();
    let hess = median(5, || {
        model.assemble_hessian(&x, pollen::model::HessianKind::Exact, &mut h)
    });
    let psd = median(5, || {
        model.assemble_hessian(&x, pollen::model::HessianKind::Psd, &mut h)
    });
    // The preconditioner as Newton uses it: the Gauss-Newton Hessian with a small shift,
    // analysed with each fill-reducing ordering, factorized in each precision, and one
    // right-hand side solved (the solutions of both orderings are compared, so that a wrong
    // ordering shows).
    h.add_diagonal(1e-3 * h.max_diagonal());
    let rhs: Vec<f64> = (0..model.dim()).map(|_| rng.range(-1.0, 1.0)).collect();
    let mut precond = serde_json::Map::new();
    let auto = Cholesky::new(&h, Precision::Single)?.ordering();
    precond.insert("auto_chooses".into(), format!("{auto:?}").into());
    for precision in [Precision::Single, Precision::Double] {
        let mut reference: Option<Vec<f64>> = None;
        for ordering in [Ordering::Amd, Ordering::NestedDissection] {
            let analysis = Instant::now();
            let mut chol = Cholesky::with_ordering(&h, precision, ordering)?;
            let analysis = analysis.elapsed().as_secs_f64();
            let factor = median(5, || chol.factorize(&h).expect("shifted PSD Hessian"));
            let mut z = rhs.clone();
            let solve = median(repeats.min(200), || {
                z.copy_from_slice(&rhs);
                chol.solve_in_place(&mut z)
            });
            let mut entry = serde_json::json!({
                "analysis_ms": analysis * 1e3, "factor_values": chol.factor_len(),
                "factorize_ms": factor * 1e3, "solve_ms": solve * 1e3,
            });
            match &reference {
                None => reference = Some(z),
                Some(zr) => {
                    let scale = zr.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let diff = z
                        .iter()
                        .zip(zr)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    entry["max_rel_diff_to_amd"] = (diff / scale).into();
                }
            }
            precond.insert(format!("{ordering:?}_{precision:?}").to_lowercase(), entry);
        }
    }
    println!(
        "{}",
        serde_json::json!({
            "vertices": model.n_vertices, "r2": r2, "threads": threads,
            "energy_grad_serial_ms": serial * 1e3, "energy_grad_parallel_ms": parallel * 1e3,
            "hessian_exact_ms": hess * 1e3, "hessian_psd_ms": psd * 1e3,
            "preconditioner": precond,
        })
    );
    Ok(())
}
