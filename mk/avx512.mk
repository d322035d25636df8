# The AVX-512 kernels of terrain-core on an emulated CPU, included from the Makefile
# (`include mk/avx512.mk`).
#
#   make avx512-emu      build the terrain-core test binaries statically, boot them in a Debian
#                        kernel on Bochs emulating a Skylake-X core (AVX-512 F, BW, VL) and run
#                        them there with WHEELLEG_REQUIRE_AVX512=1; fails unless all pass
#   make avx512-ci       the same on the binaries that hold the AVX-512 kernels' tests
#                        (dispatch, kernels, labels_bands) with 8 proptest cases: `make test`
#
# The machines this is developed on have no AVX-512, so the ordinary test run skips that
# level; this target runs it. It installs its Debian packages itself (apt-get, root or sudo:
# set AVX512_EMU_NO_APT=1 to skip that). Scratch files go to AVX512_EMU_WORK; the guest's
# console is AVX512_EMU_WORK/serial.log. See scripts/avx512-emu.sh for the other settings
# (AVX512_EMU_TESTS, AVX512_EMU_CASES, AVX512_EMU_TIMEOUT).

AVX512_EMU_WORK ?= target/avx512-emu

.PHONY: avx512-emu avx512-ci

avx512-emu:
	AVX512_EMU_WORK=$(AVX512_EMU_WORK) CARGO=$(CARGO) scripts/avx512-emu.sh

avx512-ci:
	AVX512_EMU_WORK=$(AVX512_EMU_WORK) CARGO=$(CARGO) AVX512_EMU_TESTS="dispatch kernels labels_bands" \
		AVX512_EMU_CASES=8 AVX512_EMU_TIMEOUT=2400 scripts/avx512-emu.sh
