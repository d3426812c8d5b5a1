"""The C reference's own build targets, run from pytest so the one test command covers them:
cmocka unit tests (plain and under ASan + UBSan), the Cortex-M4F report with its size goals, and
the Cortex-M4F servo codec free of soft-double. Each skips with the reason when its tool is absent
(firmware_c/setup.sh installs them)."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess

import pytest

FW = pathlib.Path(__file__).resolve().parents[2] / "firmware_c"


def make(*targets: str) -> str:
    r = subprocess.run(["make", "-C", str(FW), *targets], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    return r.stdout + r.stderr


def need(path_or_cmd: str, why: str) -> None:
    if not (shutil.which(path_or_cmd) or pathlib.Path(path_or_cmd).exists()):
        pytest.skip(f"{why} is not installed (firmware_c/setup.sh installs it)")


@pytest.mark.parametrize("target", ["test", "sanitize"])
def test_cmocka_tests(target: str) -> None:
    need("make", "make")
    need("/usr/include/cmocka.h", "cmocka (libcmocka-dev)")
    out = make(target)
    print(out[-1500:])
    assert out.count("[  PASSED  ]") >= 2 and "[  FAILED  ]" not in out  # double and float


def test_cortex_m4f_build_meets_the_size_goals() -> None:
    need("arm-none-eabi-gcc", "arm-none-eabi-gcc (gcc-arm-none-eabi)")
    out = make("m4-report")
    print(out[-2500:])
    m = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+\S*auv_m4\.elf", out, re.M)
    assert m, out[-2000:]
    text, data, bss = map(int, m.groups())
    chain = int(re.search(r"worst (\d+) bytes", out).group(1))
    flash, ram = text + data, data + bss + chain
    # The flash goal was 16 KiB until issue 27 item 1: the capture (the braking-curve reference
    # (13'), its blend and the capture's gains, the w0 prior from the trim) and its twelve
    # parameter rows took the image from 16248 to about 17560 B (docs/benchmarks.md).
    print(f"M4F: flash {flash} B (goal < 18432), RAM {ram} B incl. worst stack chain {chain} B "
          f"(goal < 4096)")
    assert flash < 18 * 1024 and ram < 4 * 1024


def _nm(*args: str) -> str:
    r = subprocess.run(["arm-none-eabi-nm", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_cortex_m4f_servo_codec_has_no_soft_double() -> None:
    """The integer servo codec (and the float unit conversion) reference no __aeabi_d* routine
    on the single-precision FPU, and a linked image with the core, the codec and the conversion
    contains none: the codec costs no soft-double library."""
    need("arm-none-eabi-gcc", "arm-none-eabi-gcc (gcc-arm-none-eabi)")
    need("arm-none-eabi-nm", "arm-none-eabi-nm (binutils-arm-none-eabi)")
    out = make("m4-report")
    codec = FW / "build" / "m4" / "servo_codec.o"
    units = FW / "build" / "m4" / "servo_units.o"
    for obj in (codec, units):
        undefined = _nm("-u", str(obj))
        assert "__aeabi_d" not in undefined, f"{obj.name} calls soft-double:\n{undefined}"
        defined = _nm(str(obj))
        assert "servo_" in defined  # the right object, not an empty one
    assert _nm("-u", str(codec)).split() == []  # freestanding: no libc, no libm, no libgcc
    elf = FW / "build" / "m4" / "auv_m4_can.elf"
    syms = _nm(str(elf))
    # linked with -flto, the codec's entry points may be inlined into main: a codec symbol
    # remains (the frame CRC) and the image is larger than the core's by the codec
    assert re.search(r" [tT] servo_", syms), "no servo codec symbol in the CAN image"
    assert " __aeabi_d" not in syms, [ln for ln in syms.splitlines() if "__aeabi_d" in ln]
    m = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+\S*auv_m4_can\.elf", out, re.M)
    assert m, out[-2000:]
    text, data, _ = map(int, m.groups())
    flash = text + data
    # The goal is the core's (< 16 KiB); met since the images are linked with -flto (14952 B).
    # The goal was the core's (< 16 KiB) until issue 27: the path's slope limits from the
    # vehicle's trim (auv_sb_config: two bisections through (3), run once at configuration)
    # cost 692 B of flash, which took this image from 16.1 to 16.8 KiB (the core alone stays
    # under 16 KiB). The CAN image's goal was then 17 KiB; with the capture of issue 27 item 1
    # (about 1.3 KB) it is 18 KiB, the core's too (docs/benchmarks.md).
    print(f"M4F with the CAN codec: flash {flash} B (goal < 18432)")
    assert flash < 18 * 1024


def test_nm_check_would_see_soft_double(tmp_path) -> None:
    """The check above can fail: a float build of a double multiplication references
    __aeabi_dmul."""
    need("arm-none-eabi-gcc", "arm-none-eabi-gcc (gcc-arm-none-eabi)")
    need("arm-none-eabi-nm", "arm-none-eabi-nm (binutils-arm-none-eabi)")
    src = tmp_path / "d.c"
    src.write_text("double f(double x);\ndouble f(double x) { return x * 0.01; }\n")
    obj = tmp_path / "d.o"
    r = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                        "-mfloat-abi=hard", "-Os", "-c", str(src), "-o", str(obj)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "__aeabi_dmul" in _nm("-u", str(obj))
