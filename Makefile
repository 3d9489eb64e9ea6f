# pilqr — the two commands: `make demo` and `make test`. Both install what they need first.
SHELL := /bin/bash
.DEFAULT_GOAL := help

# Debian packages the workspace needs (the physics backends link libbullet and libode; bindgen needs libclang).
DEB_PACKAGES := libbullet-dev libode-dev libclang-dev pkg-config clang
FUZZ_SECONDS ?= 30

.PHONY: help deps toolchain demo test lint reproduce bench fuzz valgrind mujoco-reference mujoco-speed

help:
	@echo "make demo   - run the main job on built-in defaults"
	@echo "make test   - formatting, clippy, rustdoc without warnings and the whole test suite, numeric crates again without AVX-512 and without SIMD (what CI runs)"
	@echo "make lint   - formatting, clippy and rustdoc only"
	@echo "make reproduce - the paper's comparisons on every task and engine, 5 seeds, into docs/RESULTS.md (hours; resumes where it stopped); QUICK=1: 1 seed, 3 iterations, ODE, into runs/reproduce-quick"
	@echo "make bench  - criterion benchmarks (benches/)"
	@echo "make fuzz   - every cargo-fuzz target for FUZZ_SECONDS (default $(FUZZ_SECONDS)) each"
	@echo "make valgrind - leak check: 1,000 worlds per engine (ODE, Bullet) created, stepped and dropped under valgrind"
	@echo "make mujoco-reference - MuJoCo (PyPI, throw-away venv) reference trajectories for the engines' yardstick tests"
	@echo "make mujoco-speed - MuJoCo's own time per pusher episode, the yardstick of the engines' speed"

# Install the Debian packages that are missing (apt-get, through sudo when not root).
deps:
	@missing=""; \
	for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  sudo=""; [ "$$(id -u)" -ne 0 ] && sudo="sudo"; \
	  echo "installing Debian packages:$$missing"; \
	  $$sudo apt-get update -qq && \
	  $$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing; \
	fi

toolchain:
	@command -v cargo >/dev/null || { echo "cargo not found: install a Rust toolchain (rustup, Rust >= 1.89)"; exit 1; }

demo: deps toolchain
	cargo run --release -p pilqr-cli --bin pilqr -- compare --task pusher

lint: toolchain
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	# The API documentation builds without a warning (broken or ambiguous links included).
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps

# Crates whose results go through the dense kernels: tested again with the AVX-512 paths off
# (PILQR_SIMD=portable), so that an AVX-512 machine tests both, and with no explicit SIMD
# (PILQR_SIMD=scalar, the fallback of other targets); every SIMD level gives the same bits, and
# dense's own tests compare all the levels the CPU has. Each run takes seconds. `plot` joins
# only so that the features resolved for this package set match the workspace's (plotters turns
# on num-traits' defaults; without it faer's whole stack is built a second time).
NUMERIC_CRATES := -p dense -p lingauss -p cost -p dynfit -p kl-lqr -p pi2 -p pilqr -p gps -p plot

test: deps lint
	cargo test --workspace --exclude pilqr-benches
	PILQR_SIMD=portable cargo test $(NUMERIC_CRATES)
	PILQR_SIMD=scalar cargo test $(NUMERIC_CRATES)
	# The checked-in ODE bindings against a fresh bindgen run on the installed libode.
	cargo test -p ode-sys --features bindgen --test bindings
	# The checked-in bindings of the Bullet shim (ffi/bullet/pilqr_bullet.h) against a fresh bindgen run.
	cargo test -p bullet-sys --features bindgen --test bindings

# The paper's comparisons (pilqr reproduce): every task on every engine at the paper's budgets,
# 5 seeds, docs/RESULTS.md and its figures from them. Not part of `make test`. QUICK=1 is the
# end-to-end check (1 seed, 3 iterations, ODE only, into runs/reproduce-quick).
reproduce: deps toolchain
	cargo run --release -p pilqr-cli --bin pilqr -- reproduce $(if $(QUICK),--quick)

bench: deps toolchain
	cargo bench -p pilqr-benches

fuzz: deps toolchain
	FUZZ_SECONDS=$(FUZZ_SECONDS) bash fuzz/run.sh

# Leak check of both physics backends (scripts/valgrind-worlds.sh); installs valgrind when missing.
valgrind: deps toolchain
	@command -v valgrind >/dev/null || { \
	  sudo=""; [ "$$(id -u)" -ne 0 ] && sudo="sudo"; \
	  echo "installing Debian package: valgrind"; \
	  $$sudo apt-get update -qq && \
	  $$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends valgrind; \
	}
	bash scripts/valgrind-worlds.sh

# MuJoCo reference trajectories for the yardstick tests (crates/tasks/tests/it/mujoco_yardstick.rs):
# a throw-away venv with MuJoCo and NumPy from PyPI, the exporter (crates/tasks/examples/export_mjcf.rs),
# and scripts/mujoco_reference.py, which checks MuJoCo's mass matrices against ours and writes
# crates/tasks/tests/data/mujoco/. MUJOCO_INTEGRATOR = rk4 (default) or euler. Tests never need it.
MUJOCO_VENV ?= target/mujoco-venv
MUJOCO_INTEGRATOR ?= rk4
.PHONY: mujoco-reference
mujoco-reference: deps toolchain
	@test -x $(MUJOCO_VENV)/bin/python || python3 -m venv $(MUJOCO_VENV)
	$(MUJOCO_VENV)/bin/pip install -q --upgrade mujoco numpy
	$(MUJOCO_VENV)/bin/python scripts/mujoco_reference.py --integrator $(MUJOCO_INTEGRATOR)

# MuJoCo's own time per pusher episode (scripts/mujoco_speed.py), the yardstick of the backends'
# speed (benches/README.md): uses the venv and the export of `make mujoco-reference`. MUJOCO_H =
# physics step (default 0.01, as the reference agent ran it).
MUJOCO_H ?= 0.01
.PHONY: mujoco-speed
mujoco-speed:
	@test -x $(MUJOCO_VENV)/bin/python && test -f target/mujoco-export/pusher-0.json || $(MAKE) mujoco-reference
	$(MUJOCO_VENV)/bin/python scripts/mujoco_speed.py --h $(MUJOCO_H)
