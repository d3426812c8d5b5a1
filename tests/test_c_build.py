"""The C reference's own build targets, run from pytest so the one test command covers them:
cmocka unit tests (plain and under ASan + UBSan) and the Cortex-M4F report with its size goals.
Each skips with the reason when its tool is absent (firmware_c/setup.sh installs them)."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess

import pytest

FW = pathlib.Path(__file__).resolve().parents[1] / "firmware_c"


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
    print(f"M4F: flash {flash} B (goal < 16384), RAM {ram} B incl. worst stack chain {chain} B "
          f"(goal < 4096)")
    assert flash < 16 * 1024 and ram < 4 * 1024
