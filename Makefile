# wheelleg: the two set-up commands are `make demo` and `make test`.
CARGO ?= cargo

.PHONY: demo test lint rust-test bench-build long-run fmt

include mk/python.mk
include mk/fuzz.mk
include mk/aarch64.mk
include mk/avx512.mk

## The main job on the built-in default (no hardware): the digital twin's closed loop on solid
## ground then a sand dune with the four-leg gait. Builds .venv and the package (py-build), prints
## the timeline and writes out/: sim.gif, sim_detection.png, sim_timeline.png, sim_timeline.csv.
## Rust only: `cargo run --release -p rover-sim --example sim`.
demo: py-build
	$(VENV_PY) -m wheelleg sim --out out/

## Every test: formatting, lints and rustdoc warnings, Rust tests (doc tests included), benches
## build, the 100,000-frame long run of the twin, the Python package built with pip into .venv
## with its lints, stubs and pytest suite, every fuzz target for 30 seconds, terrain-core's
## tests built for aarch64 and run under qemu-user (the NEON level), and its dispatch tests on
## an emulated AVX-512 CPU (Bochs). The last two install their Debian packages themselves.
test: lint rust-test bench-build long-run py-check fuzz-smoke aarch64-test avx512-ci

lint:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets --all-features -- -D warnings
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps --all-features

rust-test:
	$(CARGO) test --workspace --all-features

bench-build:
	$(CARGO) bench --workspace --no-run

## The closed loop for 100,000 frames with a bounded timeline streamed to a file, once in one lap
## and once restarted every 10,000 frames (the drivers restarted on the same emulators, each lap's
## timeline handed to the next): each exits non-zero unless every frame, verdict and command is
## accounted for and the resident memory at the end is within 5 % of its value after warm-up
## (docs/reliability.md, "Long run" and "Restarts").
long-run:
	$(CARGO) run --release -p rover-sim --example long_run
	$(CARGO) run --release -p rover-sim --example long_run -- --restart-every 10000

fmt:
	$(CARGO) fmt --all
