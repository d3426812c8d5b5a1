#!/bin/sh
# Install what the C reference core needs (Debian/Ubuntu), idempotently and small:
#   libcmocka-dev      C unit-test runner
#   gcc-arm-none-eabi  Cortex-M4F cross build (make m4-report) + libnewlib for its libm
#   valgrind           callgrind instruction counts (tools/bench_c.py)
#   qemu-system-arm    the firmware on an emulated Cortex-M4F board (mps2-an386): make pil,
#                      auv-sil --autopilot pil, tools/bench_pil.py
# Set AUV_SETUP_CLANG=1 to add clang and its libFuzzer runtime (target `make fuzz`).
# Does nothing when everything is already present; never removes anything.
set -eu
need=""
[ -f /usr/include/cmocka.h ] || need="$need libcmocka-dev"
command -v arm-none-eabi-gcc >/dev/null 2>&1 || need="$need gcc-arm-none-eabi libnewlib-arm-none-eabi"
command -v valgrind >/dev/null 2>&1 || need="$need valgrind"
command -v qemu-system-arm >/dev/null 2>&1 || need="$need qemu-system-arm"
command -v make >/dev/null 2>&1 || need="$need make"
command -v gcc >/dev/null 2>&1 || need="$need gcc libc6-dev"
if [ "${AUV_SETUP_CLANG:-0}" = "1" ]; then
    # clang + its libFuzzer/sanitizer runtime (package name differs across releases)
    if ! echo 'int LLVMFuzzerTestOneInput(const char *d, unsigned long n) { (void)d; (void)n; return 0; }' \
        | clang -fsanitize=fuzzer -x c - -o /dev/null >/dev/null 2>&1; then
        rt=libclang-rt-dev
        if command -v apt-cache >/dev/null 2>&1 && ! apt-cache show libclang-rt-dev >/dev/null 2>&1; then
            rt=$(apt-cache search --names-only '^libclang-rt-[0-9]+-dev$' 2>/dev/null | awk '{print $1}' | sort -V | tail -1)
        fi
        need="$need clang $rt"
    fi
fi
if [ -z "$need" ]; then
    echo "firmware_c/setup.sh: all C tools present"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "firmware_c/setup.sh: apt-get not available; missing:$need" >&2
    exit 1
fi
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
echo "firmware_c/setup.sh: installing$need"
$SUDO apt-get update -qq
# shellcheck disable=SC2086
$SUDO apt-get install -y -qq --no-install-recommends $need
