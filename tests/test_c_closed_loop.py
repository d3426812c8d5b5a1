"""The C core flying the paper's Case I and Case II through the Python plant
(sim_plant.closed_loop.run with RunSpec.step_fn = autopilot.ccore.make_c_step), 60 s at the
default 200 Hz, compared with the Python core.

Double build, tolerance |c - py| <= 1e-9 max(1, |py|) on every logged column at every step
(the max(1, .) scaling only matters for the unsaturated controller, whose commands reach 1e6).

Case I (saturated, unsaturated, backstepping from (-4, 15, 0)) and Case II (the saturated
controller from the four states of Table II): the whole 60 s, every column, every step. This holds
because both cores round every operation the same way: the Python core sums the dot products
w_i . xi left to right (np.cumsum) as the C loop does, instead of numpy's BLAS ``W @ xi``, whose
order depends on the CPU. It has to: the saturated loop chatters against the limit, and a 1-ulp
change of one command moves the Python run's own fin angle by O(0.1 rad) within the run
(test_python_core_itself_is_ulp_sensitive), so any rounding difference would show.

Float build (the Cortex-M4F arithmetic; measurements rounded to float32 on the way in): float32
has 24 bits (6e-8 relative), the chattering loop amplifies this to O(1) differences in the fin
angle after a few seconds, so the float build is held to the run's figures instead of the
trajectory: settling time within 0.05 s (10 control steps) of the double build, peak |delta_c|
within 1e-4 relative, IAE of z_e within 2 %, every value finite, nothing rejected.
"""

from __future__ import annotations

import math
import shutil
from functools import partial

import numpy as np
import pytest

from sim_plant.closed_loop import RunSpec, run

if shutil.which("make") is None or (shutil.which("cc") is None and shutil.which("gcc") is None):
    pytest.skip("no C compiler / make: the C core cannot be built", allow_module_level=True)

from autopilot import ccore  # noqa: E402

TOL = 1e-9
CASE_I = [("saturated", (-4.0, 15.0, 0.0)), ("unsaturated", (-4.0, 15.0, 0.0)),
          ("backstepping", (-4.0, 15.0, 0.0))]
# Case II from state 1 is Case I saturated; the other three states of Table II:
CASE_II_CHAOTIC = [("saturated", (-12.0, 16.0, 0.15)), ("saturated", (8.0, 17.0, 0.0)),
                   ("saturated", (6.0, 18.0, -0.15))]
ALL = CASE_I + CASE_II_CHAOTIC

_py_runs: dict = {}


def py_run(ctrl, init):
    key = (ctrl, init)
    if key not in _py_runs:
        _py_runs[key] = run(RunSpec(controller=ctrl, initial=init))
    return _py_runs[key]


def c_run(ctrl, init, real="double"):
    return run(RunSpec(controller=ctrl, initial=init,
                        step_fn=partial(ccore.make_c_step, real=real)))


def excess(c, p):
    """Per-row worst (|c - p| - TOL max(1, |p|)) and the (row, col) of the worst element."""
    d = np.abs(c - p) - TOL * np.maximum(1.0, np.abs(p))
    d = np.where((c == p) | (np.isnan(c) & np.isnan(p)), -1.0, d)
    return d


def _fmt(res_p, res_c, d):
    r, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return (f"worst step {r} column {res_p.columns[j]}: C {res_c.data[r, j]!r} vs Python "
            f"{res_p.data[r, j]!r}")


@pytest.mark.parametrize("ctrl,init", CASE_I + CASE_II_CHAOTIC,
                         ids=[f"{c}{i}" for c, i in CASE_I + CASE_II_CHAOTIC])
def test_full_run_within_1e9(ctrl, init):
    rp = py_run(ctrl, init)
    rc = c_run(ctrl, init)
    assert rc.data.shape == rp.data.shape == (12000, len(rp.columns))
    d = excess(rc.data, rp.data)
    scaled = np.abs(rc.data - rp.data) / np.maximum(1.0, np.abs(rp.data))
    print(f"\n{ctrl} {init}: max scaled |C - Py| over 60 s = {np.nanmax(scaled):.3e}")
    assert (d <= 0).all(), _fmt(rp, rc, d)


def _summary_close(sp, sc, settle_tol, peak_rtol, iae_rtol):
    assert sc["finite"] and sp["finite"]
    assert sc["rejected_inputs"] == 0 and sc["nonfinite_updates"] == sp["nonfinite_updates"]
    assert (sp["settle_time_s"] is None) == (sc["settle_time_s"] is None)
    if sp["settle_time_s"] is not None:
        assert abs(sc["settle_time_s"] - sp["settle_time_s"]) <= settle_tol + 1e-12
    assert abs(sc["max_abs_delta_c_deg"] - sp["max_abs_delta_c_deg"]) <= (
        peak_rtol * sp["max_abs_delta_c_deg"] + 1e-9)
    assert abs(sc["iae_z_e"] - sp["iae_z_e"]) <= iae_rtol * sp["iae_z_e"]


def test_python_core_itself_is_ulp_sensitive():
    """Why both cores must round alike: the Python core against itself with the fin command
    nudged by one ulp (RunSpec.encode_cmd) departs by more than 1e-3 rad in the fin angle."""
    ctrl, init = CASE_II_CHAOTIC[0]
    rp = py_run(ctrl, init)
    rq = run(RunSpec(controller=ctrl, initial=init,
                      encode_cmd=lambda c: math.nextafter(c, math.inf)))
    j = rp.columns.index("delta")
    dev = float(np.max(np.abs(rp.data[:, j] - rq.data[:, j])))
    print(f"\nPython vs Python with a 1-ulp command nudge: max |d delta| = {dev:.3e} rad")
    assert dev > 1e-3


@pytest.mark.parametrize("ctrl,init", ALL, ids=[f"{c}{i}" for c, i in ALL])
def test_float_build(ctrl, init):
    rp = py_run(ctrl, init)
    rf = c_run(ctrl, init, real="float")
    sp, sf = rp.summary, rf.summary
    cols = [rp.columns.index(c) for c in ("z", "theta", "q", "delta")]
    dz = np.abs(rf.data[:, cols] - rp.data[:, cols]).max(axis=0)
    print(f"\nfloat {ctrl}{init}: settle {sf['settle_time_s']} vs {sp['settle_time_s']} s, peak "
          f"{sf['max_abs_delta_c_deg']:.6g} vs {sp['max_abs_delta_c_deg']:.6g} deg, IAE "
          f"{sf['iae_z_e']:.5g} vs {sp['iae_z_e']:.5g}; max |d| z,theta,q,delta = "
          + ", ".join(f"{v:.2e}" for v in dz))
    _summary_close(sp, sf, 0.05, 1e-4, 0.02)
    assert abs(sf["final_z_e"]) < 0.05
