# pollen: the study's pipeline.
#   make figures   every figure at the paper's resolution (the main job)
#   make quick     the same figures on coarse meshes with coarse volume steps (figures/quick/)
#   make test      rustfmt --check, clippy -D warnings, all tests (what CI runs)
# Each stage is `pollen run pipeline/<scene>.toml`; a run whose stamp (scene spec + version) is
# unchanged is skipped, so a second `make figures` recomputes nothing. `make -j2` runs
# independent stages on both cores.

CARGO ?= cargo
BIN := target/release/pollen
SOURCES := $(shell find src -name '*.rs') Cargo.toml build.rs $(wildcard Cargo.lock)
R2 ?= 592.4
QUIET ?= --quiet

ifeq ($(QUICK),1)
MODE := --quick
DATA := data/quick
FIG := figures/quick
MESH_R2 := 60
else
MODE :=
DATA := data
FIG := figures
MESH_R2 := $(R2)
endif

FIGURES := $(FIG)/mesh.png $(FIG)/fig2.png $(FIG)/fig5.png

.PHONY: figures quick test check bench stages convergence area aperture-shape validate-regimes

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

# Data stages whose figures are still to come.
convergence: $(DATA)/convergence/.done
area: $(DATA)/area/.done
aperture-shape: $(DATA)/aperture_shape/.done
$(DATA)/%/.done: pipeline/%.toml $(BIN)
	$(BIN) $(QUIET) run $< $(MODE) --data $(DATA)

# Regime classification of the Fig. 5 cases and a homogeneous shell at Delta V/V0 = 0.35
# (paper: closed, open, asymmetric, asymmetric). Paper resolution, about 4 pathways; not in CI.
validate-regimes: $(DATA)/regimes/.done
	$(BIN) regime --dv 0.35 $(DATA)/regimes/g10000_f0.01=closed $(DATA)/regimes/g1000_f0.01=open \
		$(DATA)/regimes/g7000_f0.1=asymmetric $(DATA)/regimes/g7000_f1=asymmetric

check:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

test: check
	$(CARGO) test

bench: $(BIN)
	$(BIN) bench --r2 $(R2)
