#!/usr/bin/env bash
# Runs terrain-core's dispatch tests at the AVX-512 level on an emulated CPU (issue #7).
#
# The development machines have no AVX-512, so `Dispatch::available()` skips the AVX-512
# kernels there. This script builds the terrain-core test binaries statically (run-time
# dispatch, no `-C target-cpu`), packs them with busybox into an initramfs, boots a Debian
# kernel on Bochs emulating a Skylake-X core (AVX-512 F, BW, VL) and runs them in the guest
# with WHEELLEG_REQUIRE_AVX512=1, so that a guest without AVX-512 fails instead of skipping
# the level. It exits non-zero unless every binary passes.
#
# Everything comes from Debian packages (apt-get; root or sudo), installed here: bochs,
# bochs-term, bochsbios, vgabios, busybox-static, isolinux, xorriso, cpio, procps and the
# kernel linux-image-cloud-amd64 depends on (downloaded, not installed).
#
# Environment (all optional):
#   AVX512_EMU_WORK      scratch directory (default: $CARGO_TARGET_DIR or target, /avx512-emu)
#   AVX512_EMU_TESTS     test binaries to run, in order (default below); `terrain_core` is the
#                        crate's unit tests
#   AVX512_EMU_ARGS      arguments of every test binary (default: --test-threads=1)
#   AVX512_EMU_CASES     PROPTEST_CASES in the guest (default 16; `full`: each test's own
#                        count, 40-96, which about doubles the emulated time)
#   AVX512_EMU_TIMEOUT   seconds before the emulator is stopped as hung (default 3600)
#   AVX512_EMU_NO_APT=1  skip apt-get (the packages must be installed already)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
guest_files=$root/scripts/avx512-emu
target_dir=${CARGO_TARGET_DIR:-$root/target}
work=${AVX512_EMU_WORK:-$target_dir/avx512-emu}
tests=${AVX512_EMU_TESTS:-"dispatch kernels convert_dispatch denoise labels_bands terrain_core"}
test_args=${AVX512_EMU_ARGS:-"--test-threads=1"}
timeout_s=${AVX512_EMU_TIMEOUT:-3600}
cases=${AVX512_EMU_CASES:-16}
cargo=${CARGO:-cargo}
triple=x86_64-unknown-linux-gnu
t_start=$(date +%s)

step() { echo "avx512-emu: $* ($(($(date +%s) - t_start)) s)"; }
die() { echo "avx512-emu: FAIL: $*" >&2; exit 1; }

as_root() {
    if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
        die "apt-get needs root or sudo (or set AVX512_EMU_NO_APT=1 with the packages installed)"
    fi
}

mkdir -p "$work"
work=$(cd "$work" && pwd)
rm -rf "$work/root" "$work/iso" "$work/kernel" "$work"/*.deb
mkdir -p "$work/root" "$work/iso/isolinux" "$work/kernel"

# 1. Debian packages, and the kernel of linux-image-cloud-amd64 (LZ4-compressed and with few
# built-in drivers, it boots in about a minute on Bochs; the generic kernel is XZ).
if [ "${AVX512_EMU_NO_APT:-0}" != 1 ]; then
    step "installing the emulator and guest packages"
    apt=(env DEBIAN_FRONTEND=noninteractive apt-get -q -y -o DPkg::Lock::Timeout=600)
    as_root "${apt[@]}" update >/dev/null
    as_root "${apt[@]}" install --no-install-recommends \
        bochs bochs-term bochsbios vgabios busybox-static isolinux syslinux-common xorriso cpio \
        procps \
        >/dev/null
fi
kpkg=$(apt-cache depends linux-image-cloud-amd64 | sed -n 's/^ *Depends: \(linux-image-[^ ]*\).*/\1/p' |
    head -n 1)
[ -n "$kpkg" ] || die "no kernel package behind linux-image-cloud-amd64 (apt-get update?)"
step "downloading $kpkg"
(cd "$work" && apt-get -q download "$kpkg" 2>&1 | grep -v '^W: Download is performed unsandboxed' || true)
deb=$(ls "$work"/linux-image-*.deb 2>/dev/null | head -n 1)
[ -f "$deb" ] || die "apt-get download $kpkg gave no .deb"
dpkg-deb -x "$deb" "$work/kernel"
vmlinuz=$(ls "$work"/kernel/boot/vmlinuz-* | head -n 1)
for f in bochs busybox xorriso cpio script readelf ps; do
    command -v "$f" >/dev/null || die "$f is not installed"
done
busybox=$(command -v busybox)
# An ELF file with no program interpreter (statically linked).
file_is_static() {
    local headers
    headers=$(LC_ALL=C readelf -l "$1" 2>/dev/null) || return 1
    ! grep -q 'program interpreter' <<<"$headers"
}
isolinux_bin=/usr/lib/ISOLINUX/isolinux.bin
ldlinux=/usr/lib/syslinux/modules/bios/ldlinux.c32
[ -f "$isolinux_bin" ] && [ -f "$ldlinux" ] || die "isolinux files missing"

# 2. The test binaries: static glibc, release code with debug assertions and overflow checks
# (natively a tenth of the debug profile's CPU time for these tests), dispatching at run time.
# The explicit --target keeps RUSTFLAGS off build scripts and proc-macros.
step "building the terrain-core test binaries (static)"
json=$work/cargo-build.json
(cd "$root" && RUSTFLAGS="-C target-feature=+crt-static" \
    CARGO_PROFILE_RELEASE_DEBUG_ASSERTIONS=true CARGO_PROFILE_RELEASE_OVERFLOW_CHECKS=true \
    CARGO_PROFILE_RELEASE_DEBUG=0 \
    "$cargo" test -p terrain-core --tests --release --no-run --target "$triple" \
    --message-format=json-render-diagnostics >"$json") || die "cargo build of the tests failed"

mkdir -p "$work/root/bin" "$work/root/proc" "$work/root/sys" "$work/root/dev" \
    "$work/root/tmp" "$work/root/tests"
cp "$busybox" "$work/root/bin/busybox"
file_is_static "$work/root/bin/busybox" || die "$busybox is not static (install busybox-static)"
for t in $tests; do
    # The artifact line of test target $t (its `name`) carries its `executable`.
    exe=$(grep '"reason":"compiler-artifact"' "$json" | grep "\"name\":\"$t\"" |
        grep -o '"executable":"[^"]*"' | tail -n 1 | cut -d'"' -f4)
    [ -n "$exe" ] && [ -x "$exe" ] || die "no test binary for $t"
    file_is_static "$exe" || die "$exe is not statically linked"
    cp "$exe" "$work/root/tests/$t"
    echo "$t $test_args" >>"$work/root/tests/plan"
done
{
    echo "WHEELLEG_REQUIRE_AVX512=1"
    echo "RUST_BACKTRACE=1"
    echo "HOME=/tmp"
    echo "TMPDIR=/tmp"
    [ "$cases" = full ] || echo "PROPTEST_CASES=$cases"
} >"$work/root/tests/env"
cp "$guest_files/init" "$work/root/init"
chmod +x "$work/root/init"

# 3. A bootable ISO image: isolinux, the kernel and the initramfs (uncompressed: the emulated
# guest would spend longer unpacking than Bochs spends reading it).
step "making the boot image"
(cd "$work/root" && find . | LC_ALL=C sort | cpio -o -H newc --quiet) >"$work/iso/initrd.cpio"
cp "$vmlinuz" "$work/iso/vmlinuz"
cp "$isolinux_bin" "$ldlinux" "$work/iso/isolinux/"
# clearcpuid=xsaves,xsavec: Bochs 2.7 reports the standard XSAVE size (2688) as the compacted
# one (CPUID 0xD.1 EBX) of its AVX-512 models, and Linux then disables XSAVE, and with it AVX
# and AVX-512, for the inconsistency; in the standard format the sizes agree. The rest only
# saves emulated time (no self-tests, calibration or unused serial ports).
cmdline="console=ttyS0,115200 quiet rdinit=/init panic=-1 clearcpuid=xsaves,xsavec"
cmdline="$cmdline mitigations=off 8250.nr_uarts=1 random.trust_cpu=on audit=0 lpj=1000000"
cmdline="$cmdline cryptomgr.notests"
cat >"$work/iso/isolinux/isolinux.cfg" <<EOF
default guest
prompt 0
timeout 0
label guest
  kernel /vmlinuz
  append initrd=/initrd.cpio $cmdline
EOF
xorriso -as mkisofs -quiet -o "$work/boot.iso" -b isolinux/isolinux.bin -c isolinux/boot.cat \
    -no-emul-boot -boot-load-size 4 -boot-info-table "$work/iso" 2>/dev/null ||
    die "xorriso failed"

# 4. Bochs on a pseudo-terminal (`script`), nice'd: it keeps one core busy. The serial log is
# polled for the verdict; a kernel panic or the timeout stops the emulator.
step "booting the guest on Bochs (corei7_skylake_x); the serial console goes to $work/serial.log"
cp "$guest_files/bochsrc" "$guest_files/debugger.rc" "$work/"
rm -f "$work/serial.log" "$work/bochs.log" "$work/bochs.lock"
(cd "$work" && BXSHARE=/usr/share/bochs TERM=vt100 exec nice -n 10 script -qec \
    "bochs -q -f bochsrc -rc debugger.rc" /dev/null >"$work/bochs-console.log" 2>&1 </dev/null) &
emu=$!
# Every process under the emulator's `script` (bochs and anything it started), deepest last.
descendants() {
    local p
    for p in $(ps -o pid= --ppid "$1" 2>/dev/null); do
        echo "$p"
        descendants "$p"
    done
}
stop_emu() {
    local pids
    pids="$emu $(descendants "$emu")"
    # shellcheck disable=SC2086
    kill $pids 2>/dev/null || true
    sleep 2
    # shellcheck disable=SC2086
    kill -9 $pids 2>/dev/null || true
}
trap stop_emu EXIT
trap 'exit 130' INT TERM
# Prints the guest's console lines after line `shown` (complete lines only, long ones cut), each
# with the host seconds since the emulator started, and sets `shown` to the last one printed.
shown=0
emu_start=$(date +%s)
show_serial() {
    local n
    [ -f "$work/serial.log" ] || return 0
    n=$(wc -l <"$work/serial.log")
    if [ "$n" -gt "$shown" ]; then
        sed -n "$((shown + 1)),${n}p" "$work/serial.log" | tr -d '\r' | cut -c 1-300 |
            sed "s/^/  guest $(($(date +%s) - emu_start)) s| /"
        shown=$n
    fi
}
verdict_of_serial() {
    [ -f "$work/serial.log" ] || return 0
    tr -d '\r' <"$work/serial.log" | grep -o 'WHEELLEG-AVX512-EMU: .*' | tail -n 1 || true
}
verdict=""
deadline=$(($(date +%s) + timeout_s))
while kill -0 "$emu" 2>/dev/null; do
    sleep 2
    show_serial
    verdict=$(verdict_of_serial)
    if grep -qs 'Kernel panic' "$work/serial.log"; then
        verdict=${verdict:-"WHEELLEG-AVX512-EMU: FAIL: guest kernel panic"}
        break
    fi
    if [ "$(date +%s)" -gt "$deadline" ]; then
        verdict=${verdict:-"WHEELLEG-AVX512-EMU: FAIL: timeout after $timeout_s s"}
        break
    fi
done
sleep 1
stop_emu
trap - EXIT
show_serial
[ -n "$verdict" ] || verdict=$(verdict_of_serial)
step "done"
case "$verdict" in
    "WHEELLEG-AVX512-EMU: PASS") echo "avx512-emu: PASS (every test binary passed at the AVX-512 level)" ;;
    "") die "the guest gave no verdict (see $work/serial.log and $work/bochs.log)" ;;
    *) die "${verdict#WHEELLEG-AVX512-EMU: FAIL: } (see $work/serial.log)" ;;
esac
