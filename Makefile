# pollen: the study's pipeline.
#   make figures   every figure at the paper's resolution (the main job)
#   make quick     the same figures on coarse meshes with coarse volume steps (figures/quick/)
#   make test      rustfmt --check, clippy -D warnings, all tests (what CI runs)
#   make test-slurm  a quick phase sweep through a real single-node Slurm cluster (root; CI runs it)
# Each stage is `pollen run pipeline/<scene>.toml`; a run whose stamp (scene spec + version) is
# unchanged is skipped, so a second `make figures` recomputes nothing. `make -j2` runs
# independent stages on both cores.

CARGO ?= cargo
# Cargo's output directory (CARGO_TARGET_DIR when set, as cargo itself does).
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
BIN ?= $(TARGET_DIR)/release/pollen
# test-slurm uses the binary `cargo test` builds (opt-level 3 too): after `make test` it costs
# no build (a plain `cargo build` would rebuild the dependencies without the dev-dependencies'
# features).
DEV_BIN := $(TARGET_DIR)/debug/pollen
SOURCES := $(shell find src -name '*.rs') Cargo.toml build.rs $(wildcard Cargo.lock)
R2 ?= 592.4
QUIET ?= --quiet

ifeq ($(QUICK),1)
MODE := --quick
DATA := data/quick
FIG := figures/quick
MESH_R2 := 60
ACCURACY_ARGS := --r2-step 60 --r2-pathway 20 --pathway-seconds 10 --max-iterations 3000
else
MODE :=
DATA := data
FIG := figures
MESH_R2 := $(R2)
ACCURACY_ARGS :=
endif

FIGURES := $(FIG)/mesh.png $(FIG)/fig2.png $(FIG)/fig5.png \
	$(FIG)/fig3.png $(FIG)/fig4.png $(FIG)/s-forward.png $(FIG)/s-phase-n2.png $(FIG)/s-phase-n4.png \
	$(FIG)/s-strain.png $(FIG)/s-area.png $(FIG)/s-aperture-shape.png $(FIG)/s-convergence.png \
	$(FIG)/s-mesh-error.png $(FIG)/s-accuracy.png

.PHONY: figures quick test check bench stages convergence area aperture-shape phase fixtures validate-regimes stability test-slurm

# A recipe that fails removes its target, so a failed stage leaves nothing that looks complete.
.DELETE_ON_ERROR:

figures: $(FIGURES)

quick:
	$(MAKE) QUICK=1 figures

$(BIN): $(SOURCES)
	$(CARGO) build --release
	@touch $@

# Stage: mesh and its figure.
$(DATA)/mesh/mesh-$(MESH_R2).ply: $(BIN)
	@mkdir -p $(DATA)/mesh
	$(BIN) mesh --r2 $(MESH_R2) --out $@ --json > $(DATA)/mesh/mesh-$(MESH_R2).json

$(FIG)/mesh.png: $(DATA)/mesh/mesh-$(MESH_R2).ply
	@mkdir -p $(FIG)
	$(BIN) figure-mesh --mesh $< --out $(FIG)/mesh

# Stage: tricolpate pathways (Figs. 2 and 5).
$(DATA)/tricolpate/.done: pipeline/tricolpate.toml $(BIN)
	$(BIN) $(QUIET) run $< $(MODE) --data $(DATA)

$(FIG)/fig2.png: $(DATA)/tricolpate/.done
	@mkdir -p $(FIG)
	$(BIN) figure-fig2 --run $(DATA)/tricolpate/g7000_f0.01 --out $(FIG)/fig2

$(FIG)/fig5.png: $(DATA)/tricolpate/.done
	@mkdir -p $(FIG)
	$(BIN) figure-fig5 --run $(DATA)/tricolpate/g10000_f0.01 --run $(DATA)/tricolpate/g1000_f0.01 \
		--run $(DATA)/tricolpate/g7000_f0.1 --mark-dv 0.18 \
		--mark-label "paper: the f = 0.01 pathways part near 0.18" --out $(FIG)/fig5

# Stage: phase diagrams (one scene per n; resumable, points whose stamp is unchanged are kept).
PHASE_CSV := $(foreach k,1 2 3 4,$(DATA)/phase_n$(k).csv)
phase: $(PHASE_CSV)
$(DATA)/phase_n%.csv: pipeline/phase_n%.toml $(BIN)
	$(BIN) $(QUIET) run $< $(MODE) --data $(DATA)

$(FIG)/fig3.png: $(DATA)/phase_n3.csv
	@mkdir -p $(FIG)
	$(BIN) figure-phase --data $(DATA)/phase_n3 --name fig3 \
		--title "n = 3 at Delta V/V0 = 0.35: cross-sections, elongation, regime" --out $(FIG)/fig3

$(FIG)/s-phase-n%.png: $(DATA)/phase_n%.csv
	@mkdir -p $(FIG)
	$(BIN) figure-phase --data $(DATA)/phase_n$* --name s-phase-n$* \
		--title "n = $*: cross-sections, elongation, regime" --out $(FIG)/s-phase-n$*

$(FIG)/fig4.png: $(PHASE_CSV)
	@mkdir -p $(FIG)
	$(BIN) figure-fig4 $(foreach k,1 2 3 4,--data $(DATA)/phase_n$(k)) --out $(FIG)/fig4

# Fig. 4's panels drawn from each point's forward branch (the pathway from the sphere alone).
$(FIG)/s-forward.png: $(PHASE_CSV)
	@mkdir -p $(FIG)
	$(BIN) figure-fig4 --forward $(foreach k,1 2 3 4,--data $(DATA)/phase_n$(k)) --out $(FIG)/s-forward

# SI strain map: the gamma = 10000, f = 0.01 pathway of the tricolpate stage at the paper's
# volumes (quick mode draws the nearest saved shapes).
$(FIG)/s-strain.png: $(DATA)/tricolpate/.done
	@mkdir -p $(FIG)
	$(BIN) figure-s-strain --run $(DATA)/tricolpate/g10000_f0.01 --dv 0.16,0.35 --out $(FIG)/s-strain

# SI aperture-area series: A_ap/A0 = 0.25 and 0.41 (area stage) with the 1/3 pathway of Fig. 2,
# beside the SI's ellipsoid estimate of the closed grain.
$(FIG)/s-area.png: $(DATA)/area/.done $(DATA)/tricolpate/.done
	@mkdir -p $(FIG)
	$(BIN) figure-s-area --run $(DATA)/area/a0.25 --run $(DATA)/tricolpate/g7000_f0.01 \
		--run $(DATA)/area/a0.41 --out $(FIG)/s-area

# SI aperture-shape series: Psi from the colpus to the pore.
$(FIG)/s-aperture-shape.png: $(DATA)/aperture_shape/.done
	@mkdir -p $(FIG)
	$(BIN) figure-s-aperture-shape --run $(DATA)/aperture_shape/psi_inf \
		--run $(DATA)/aperture_shape/psi4 --run $(DATA)/aperture_shape/psi2 \
		--run $(DATA)/aperture_shape/psi1 --out $(FIG)/s-aperture-shape

# SI mesh convergence: the gamma = 7000, f = 0.1 pathway on four meshes (a C3-symmetric branch is
# drawn from a sibling run directory <run>_c3 and the C3-restricted one from <run>_sym when they exist).
$(FIG)/s-convergence.png: $(DATA)/convergence/.done
	@mkdir -p $(FIG)
	$(BIN) figure-s-convergence --run $(DATA)/convergence/r422.3 --run $(DATA)/convergence/r532.3 \
		--run $(DATA)/convergence/r592.4 --run $(DATA)/convergence/r1044.6 --out $(FIG)/s-convergence

# Mesh-convergence table (continuum limit of E/rho_ex at 0.35, each mesh's error; also .json and
# .md beside it) and the discretization error against run time. `pollen convergence-table
# --report paper/report.md` also splices the table into the report.
$(DATA)/convergence.csv: $(DATA)/convergence/.done
	$(BIN) convergence-table --data $(DATA)/convergence --out $@ > /dev/null

# The same forward pathways solved by L-BFGS (pipeline/convergence_lbfgs.toml): the figure's second
# curve, measured against the Newton table's limit (the first table).
$(DATA)/convergence_lbfgs.csv: $(DATA)/convergence_lbfgs/.done
	$(BIN) convergence-table --data $(DATA)/convergence_lbfgs --out $@ > /dev/null

$(FIG)/s-mesh-error.png: $(DATA)/convergence.csv $(DATA)/convergence_lbfgs.csv
	@mkdir -p $(FIG)
	$(BIN) figure-s-mesh-error --table $(DATA)/convergence.csv \
		--table $(DATA)/convergence_lbfgs.csv --out $(FIG)/s-mesh-error

# Solver accuracy against run time (one step and a pathway, every solver over its tolerances).
# The committed data/accuracy CSVs are drawn; they are computed only when absent (paper mode
# about 30 minutes; quick mode about a minute on coarse meshes).
$(DATA)/accuracy/step.csv: | $(BIN)
	$(BIN) $(QUIET) accuracy $(ACCURACY_ARGS) --out $(DATA)/accuracy

$(FIG)/s-accuracy.png: $(DATA)/accuracy/step.csv $(BIN)
	@mkdir -p $(FIG)
	$(BIN) accuracy --figure --data $(DATA)/accuracy --out $(FIG)/s-accuracy

# Data stages by name (make area, ...).
convergence: $(DATA)/convergence/.done
area: $(DATA)/area/.done
aperture-shape: $(DATA)/aperture_shape/.done
$(DATA)/%/.done: pipeline/%.toml $(BIN)
	$(BIN) $(QUIET) run $< $(MODE) --data $(DATA)

# The committed run directories of the figure snapshot tests (tests/fixtures, see
# src/render/fixtures.rs): regenerate after a change to the run-directory format, then review
# the snapshot diffs (cargo insta review, or INSTA_UPDATE=always make test).
fixtures:
	$(CARGO) test --lib render::fixtures::tests::regenerate_fixtures -- --ignored --nocapture

# Regime classification of the Fig. 5 cases and a homogeneous shell at Delta V/V0 = 0.35
# (paper: closed, open, asymmetric, asymmetric). Paper resolution, about 4 pathways; not in CI.
validate-regimes: $(DATA)/regimes/.done
	$(BIN) regime --dv 0.35 $(DATA)/regimes/g10000_f0.01=closed $(DATA)/regimes/g1000_f0.01=open \
		$(DATA)/regimes/g7000_f0.1=asymmetric $(DATA)/regimes/g7000_f1=asymmetric

# Stability suite (issue #7, section 3; src/stability.rs): stiff and extreme folds on coarse
# meshes, each checked independently of the solver, and the buckling of the homogeneous shell
# against the thin-shell estimate. Writes $(DATA)/stability/{cases,steps,buckling}.csv, table.md
# and stability.json; fails if a case shows a bug. `make test` runs the [quick] subset.
stability: $(DATA)/stability/table.md
$(DATA)/stability/table.md: pipeline/stability.toml $(BIN)
	$(BIN) $(QUIET) stability $< $(MODE) --out $(DATA)/stability

check:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

test: check
	$(CARGO) test

# Slurm job arrays (src/sweep.rs) on a real single-node cluster: installs slurmctld, slurmd and
# munge from Debian, runs the quick n = 3 sweep locally and as an array, compares, checks that a
# failed task is reported, stops every daemon it started (tests/slurm/run.sh).
test-slurm:
	$(CARGO) test --no-run --quiet
	bash tests/slurm/run.sh $(DEV_BIN)

bench: $(BIN)
	$(BIN) bench --r2 $(R2)
