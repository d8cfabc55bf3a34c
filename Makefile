# pollen: the study's pipeline. `make figures` regenerates every figure (paper resolution),
# `make test` runs formatting, lints and all tests. Stages call the Rust binary; each target
# depends on the binary and on the data it reads, so only what changed is recomputed.

CARGO ?= cargo
BIN := target/release/pollen
SOURCES := $(shell find src -name '*.rs') Cargo.toml build.rs $(wildcard Cargo.lock)
R2 ?= 592.4
QUIET ?= --quiet

.PHONY: figures test check bench clean-data paper

figures: figures/mesh.png figures/fig2-data

$(BIN): $(SOURCES)
	$(CARGO) build --release
	@touch $@

# Stage: mesh (paper resolution) and its figure.
data/mesh/mesh-$(R2).ply: $(BIN)
	$(BIN) mesh --r2 $(R2) --out $@ --json > data/mesh/mesh-$(R2).json

figures/mesh.png: data/mesh/mesh-$(R2).ply $(BIN)
	$(BIN) figure-mesh --mesh $< --out figures/mesh

# Stage: tricolpate pathway of Fig. 2 (gamma = 7000, f = 0.01, n = 3, A_ap/A0 = 1/3).
data/fig2/run.json: $(BIN)
	$(BIN) $(QUIET) fold --n 3 --area 1/3 --psi inf --gamma 7000 --f 0.01 --dv 0:0.35:0.01 \
		--r2 $(R2) --save 0.05,0.16,0.25,0.35 --out data/fig2

figures/fig2-data: data/fig2/run.json
	@echo "Fig. 2 data: data/fig2/pathway.csv"

check:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --all-targets -- -D warnings

test: check
	$(CARGO) test

bench: $(BIN)
	$(BIN) bench --r2 $(R2)
