"""The 3-D image (issue 24 item 5): the firmware on QEMU mps2-an386 flies both planes
(``auv_step3`` on the 6-DOF ODOMETRY, both commands; firmware_c/targets/mps2-an386/main3d.inc)
through ``auv-sil --autopilot pil --model 6dof``, held to the host's float build flown in process
(``run3`` through the 6-DOF link's float32 encoding, ``make_c_step(real="float")``) by the 2-D
PIL's tolerance (tools/pil_equivalence.py: peak command and IAE(z_e) within 1 %, the depth
within 0.02 m at every step; and here the cross-track position y within 0.02 m, cross-track RMS
within 1 %); the lawnmower the image builds from its four numbers equals
autopilot/path3d.py's bit for bit (lawnmower.c built for the host)."""

from __future__ import annotations

import ctypes as ct
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from autopilot.path3d import MAX_SEGMENTS, Lawnmower
from autopilot.record import read_log_csv
from autopilot.record3 import LOG3_COLUMNS
from tests.support.require import needs_tool
from tests.support.sil_util import PY

ROOT = Path(__file__).resolve().parents[2]
TARGET = ROOT / "firmware_c" / "targets" / "mps2-an386"
PATH = "lawnmower:2,40,25,10"
DURATION_S = 5.0  # ~17 s of wall time through QEMU's UART
TOL = {"peak_share": 0.01, "iae_share": 0.01, "depth_m": 0.02, "xtrack_m": 0.02}

#: auv-sil (sim_plant.processes.sil) as this interpreter runs it
SIL = "import sys; import sim_plant.processes.sil as sil; sys.exit(sil.main(sys.argv[1:]))"


class _Seg(ct.Structure):
    _fields_ = [(n, ct.c_double) for n in
                ("s0", "length", "x0", "y0", "chi0", "cx", "cy", "radius", "turn")] + [
        ("kind", ct.c_int32), ("label", ct.c_int32)]


def test_the_image_builds_the_lawnmower_bit_for_bit(tmp_path):
    needs_tool("gcc", "no host C compiler")
    so = tmp_path / "liblm.so"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic",
                    "-Wconversion", "-Wdouble-promotion", "-Wfloat-equal", "-ffp-contract=off",
                    "-O2", "-fPIC", "-shared", str(TARGET / "lawnmower.c"), "-o", str(so)],
                   check=True)
    lib = ct.CDLL(str(so))
    emit_t = ct.CFUNCTYPE(None, ct.c_void_p, ct.c_int32, ct.POINTER(_Seg))
    lib.pil_lawnmower.argtypes = [ct.c_int32, ct.c_double, ct.c_double, ct.c_double,
                                  ct.c_double, ct.c_int32, emit_t, ct.c_void_p,
                                  ct.POINTER(ct.c_double)]
    for args in [(2, 40, 25, 10), (4, 100, 50, 20), (5, 33.3, 20.0, 10.0), (1, 7.1, 0, 3),
                 (16, 1e5, 1e5, 1e4), (3, 40, 20, 10), (7, 123.456, 78.9, 12.34)]:
        p = Lawnmower(*args)
        got: list[tuple] = []
        cb = emit_t(lambda _c, i, g, got=got: got.append(
            (g[0].kind, *(getattr(g[0], f) for f in
                          ("s0", "length", "x0", "y0", "chi0", "cx", "cy", "radius", "turn")),
             g[0].label)))
        ln = ct.c_double()
        n = lib.pil_lawnmower(args[0], *map(float, args[1:]), 20.0, MAX_SEGMENTS, cb, None,
                              ct.byref(ln))
        assert n == len(p.segments) and ln.value == p.length, args
        assert got == [tuple(sg) for sg in p.segments], args
    # what Lawnmower refuses, the image refuses (-1, nothing emitted)
    for bad in [(0, 40, 25, 10), (17, 40, 25, 10), (2, 40, 15, 10), (2, 0.5, 25, 10),
                (2, float("nan"), 25, 10), (2, 40, 25, float("inf"))]:
        got = []
        cb = emit_t(lambda _c, i, g, got=got: got.append(i))
        assert lib.pil_lawnmower(bad[0], *map(float, bad[1:]), 20.0, MAX_SEGMENTS, cb, None,
                                 None) == -1 and got == [], bad


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    needs_tool("qemu-system-arm", "qemu-system-arm is not installed (firmware_c/setup.sh)")
    needs_tool("arm-none-eabi-gcc", "arm-none-eabi-gcc is not installed (firmware_c/setup.sh)")
    out = tmp_path_factory.mktemp("pil3") / "run"
    r = subprocess.run([PY, "-c", SIL, "--autopilot=pil", "--model=6dof", f"--path={PATH}",
                        f"--duration={DURATION_S}", f"--out={out}", "--no-plots"],
                       capture_output=True, text=True, timeout=240,
                       env=dict(os.environ, SOURCE_DATE_EPOCH="1767225600"))
    assert r.returncode == 0, r.stderr + r.stdout
    return out, r.stdout


def _reference():
    from autopilot.ccore import make_c_step
    from sim_plant.closed_loop3 import run3
    from sim_plant.link import link_scenario3
    from sim_plant.run_spec import spec3_from_scenario
    from sim_plant.scenario import Scenario

    sp = spec3_from_scenario(Scenario(model="6dof", path=PATH, duration_s=DURATION_S))
    sp.step_fn = lambda cfg: make_c_step(cfg, real="float")
    return run3(link_scenario3(sp))


def test_the_3d_firmware_flies_within_tolerance_of_the_host_float_build(flight):
    out, stdout = flight
    assert "PIL (lockstep)" in stdout and "failsafe: none" in stdout, stdout
    ref = _reference()
    cols, d = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG3_COLUMNS and d.shape == ref.data.shape
    c = {n: i for i, n in enumerate(LOG3_COLUMNS)}
    assert np.max(np.abs(d[:, c["z"]] - ref.data[:, c["z"]])) <= TOL["depth_m"]
    assert np.max(np.abs(d[:, c["y"]] - ref.data[:, c["y"]])) <= TOL["xtrack_m"]
    s = json.loads((out / "summary.json").read_text())
    r = ref.summary

    def rel(a, b):
        return abs(a - b) / abs(b) if b else abs(a - b)

    assert rel(s["max_abs_delta_c_deg"], r["max_abs_delta_c_deg"]) <= TOL["peak_share"]
    assert rel(s["iae_z_e"], r["iae_z_e"]) <= TOL["iae_share"]
    assert rel(s["cross_track_error_rms_m"], r["cross_track_error_rms_m"]) <= TOL["peak_share"]
    assert s.get("settle_time_s") is None and r.get("settle_time_s") is None
    # both planes flew: the rudder commanded, every sample stepped, nothing refused
    assert np.isfinite(d[:, c["rudder_c"]]).all() and np.abs(d[:, c["rudder_c"]]).max() > 0
    fw = s["firmware"]
    assert fw["counters"]["RX_SAMPLE"] == d.shape[0] and s["bad_input"]["total"] == 0
    assert fw["image"].endswith("auv_pil3.elf") and 0 < fw["stack_max_bytes"] < 4096


def test_a_helix_is_refused_in_one_line(tmp_path):
    r = subprocess.run([PY, "-m", "sim_plant.processes.pil", "--scenario=/nonexistent"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    from sim_plant.processes.pil import check_pil_params
    from sim_plant.scenario import Scenario

    with pytest.raises(ValueError, match="lawnmower paths only"):
        check_pil_params(Scenario(model="6dof", path="helix:15,2", duration_s=1.0))
    with pytest.raises(ValueError, match="float32"):
        check_pil_params(Scenario(model="6dof", path="lawnmower:2,40.1,25,10", duration_s=1.0))
    check_pil_params(Scenario(model="6dof", path=PATH, duration_s=1.0))
