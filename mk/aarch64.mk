# aarch64 (NEON) targets of wheelleg, included from the Makefile (`include mk/aarch64.mk`).
#
#   make aarch64-install   the Debian packages below, when any is missing (root, apt-get)
#   make aarch64-test      terrain-core's lib, integration and doc tests built for aarch64 and
#                          run under qemu-user: every dispatch level there (Scalar and Neon)
#   make aarch64-clippy    clippy -D warnings on terrain-core for aarch64 (all targets)
#
# The cross toolchain is Debian's: `rustc-web` (bookworm-security: 1.89 or newer is needed) with
# the aarch64 standard library `libstd-rust-web-dev:arm64` (Multi-Arch: same, so it installs
# beside the host's), the aarch64 C linker and libc, and qemu's user-mode emulator. The build
# uses that compiler (AARCH64_RUSTC) through the usual cargo, in a target dir of its own so that
# it never invalidates the host builds. The test binaries run under qemu, so their timings say
# nothing about an aarch64 CPU. The binaries run on the arm64 libc6 that dpkg installs in the
# multiarch paths (/lib/ld-linux-aarch64.so.1), so the runner has no `-L` prefix: with
# `-L /usr/aarch64-linux-gnu` the cross package's loader would load the other build of libc.so.6
# (found through /etc/ld.so.cache) and the mismatch hangs the first thread spawn.
#
# The doc tests go through the same runner (cargo runs a cross target's doc tests since 1.89);
# they need Debian's rustdoc (AARCH64_RUSTDOC), the one that knows the arm64 standard library.
#
# Tests run in release mode (a debug build under qemu is many times slower); proptest's case
# count is AARCH64_PROPTEST_CASES (proptest's default, 256, unless set).

CARGO ?= cargo
AARCH64_TRIPLE := aarch64-unknown-linux-gnu
AARCH64_RUSTC ?= /usr/bin/rustc
AARCH64_RUSTDOC ?= /usr/bin/rustdoc
AARCH64_CLIPPY ?= /usr/bin/cargo-clippy
AARCH64_TARGET_DIR ?= target/aarch64
AARCH64_PROPTEST_CASES ?= 256
AARCH64_PACKAGES := rustc-web libstd-rust-web-dev:arm64 rust-web-clippy gcc-aarch64-linux-gnu \
	libc6-dev-arm64-cross libc6:arm64 qemu-user
# terrain-core's integration tests (tests/*.rs), each a `--test` of its own.
AARCH64_TESTS := $(basename $(notdir $(wildcard crates/terrain-core/tests/*.rs)))
# apt-get and dpkg need root: sudo when not root.
AARCH64_SUDO := $(if $(filter 0,$(shell id -u)),,sudo)
AARCH64_ENV := RUSTC=$(AARCH64_RUSTC) RUSTDOC=$(AARCH64_RUSTDOC) CARGO_TARGET_DIR=$(AARCH64_TARGET_DIR) \
	CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc \
	CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER=qemu-aarch64

.PHONY: aarch64-install aarch64-test aarch64-clippy

# Installs only when a package is missing: adds the arm64 architecture to dpkg, updates the
# package lists once and installs the lot; then checks that the compiler is new enough.
aarch64-install:
	@missing=""; for p in $(AARCH64_PACKAGES); do \
		dpkg-query -W -f='$${Status}\n' "$$p" 2>/dev/null | grep -q '^install ok installed$$' \
			|| missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
		echo "aarch64: installing$$missing"; \
		dpkg --print-foreign-architectures | grep -qx arm64 || $(AARCH64_SUDO) dpkg --add-architecture arm64; \
		$(AARCH64_SUDO) apt-get update && $(AARCH64_SUDO) env DEBIAN_FRONTEND=noninteractive \
			apt-get install -y $(AARCH64_PACKAGES) \
			|| exit 1; \
	fi
	@v=$$($(AARCH64_RUSTC) --version | awk '{print $$2}'); \
	case "$$v" in 1.[0-9].*|1.[0-7][0-9].*|1.8[0-8].*) \
		echo "aarch64: $(AARCH64_RUSTC) is $$v, 1.89 or newer is needed (bookworm-security's rustc-web)"; \
		exit 1;; esac; \
	echo "aarch64: $(AARCH64_RUSTC) $$v"

aarch64-test: aarch64-install
	$(AARCH64_ENV) PROPTEST_CASES=$(AARCH64_PROPTEST_CASES) $(CARGO) test -p terrain-core \
		--target $(AARCH64_TRIPLE) --release --lib $(addprefix --test ,$(AARCH64_TESTS))
	$(AARCH64_ENV) $(CARGO) test -p terrain-core --target $(AARCH64_TRIPLE) --release --doc

aarch64-clippy: aarch64-install
	$(AARCH64_ENV) $(AARCH64_CLIPPY) clippy -p terrain-core --target $(AARCH64_TRIPLE) \
		--all-targets -- -D warnings
