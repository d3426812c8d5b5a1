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

The terms beyond the paper, all four on (input filters, gain schedule, anti-windup, prior of
w1; TERMS): the same Case I and Case II state 2 runs give byte-identical log.csv lines (the one
formatting of every log writer, record.format_log_rows) from the Python and the C double core;
the float build is held to the run's figures as above.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

from autopilot.params import preset_values
from autopilot.record import format_log_rows
from sim_plant.closed_loop import RunSpec, run
from sim_plant.studies.paper import CASE_II_STATES
from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

TOL = 1e-9
CASE_I = [("saturated", (-4.0, 15.0, 0.0)), ("unsaturated", (-4.0, 15.0, 0.0)),
          ("backstepping", (-4.0, 15.0, 0.0))]
# Case II from state 1 is Case I saturated; the other three states of Table II:
CASE_II_CHAOTIC = [("saturated", (-12.0, 16.0, 0.15)), ("saturated", (8.0, 17.0, 0.0)),
                   ("saturated", (6.0, 18.0, -0.15))]
ALL = CASE_I + CASE_II_CHAOTIC
#: the four terms beyond the paper on: anti-windup, prior of w1, gain schedule, input filters
#: the paper's law (the table's paper preset): the runs below fly it unless told otherwise
PAPER = preset_values("paper")
TERMS = {**PAPER, "ROB_AW": 1, "ADAP_W1_PRIOR": 1, "ADAP_ETA1": 1.0, "GS_ZE_M": 1.0,
         "GS_K_FRAC": 0.3, "FLT_Z_S": 0.3, "FLT_W_S": 0.3, "FLT_TH_S": 0.1, "FLT_Q_S": 0.05}
#: the product's default law (the field preset: the table's defaults)
FIELD: dict = {}
TERMS_CASES = CASE_I + CASE_II_CHAOTIC[:1]

_py_runs: dict = {}


def py_run(ctrl, init, params=None):
    params = PAPER if params is None else params
    key = (ctrl, init, tuple(sorted(params.items())))
    if key not in _py_runs:
        _py_runs[key] = run(RunSpec(controller=ctrl, initial=init, params=params))
    return _py_runs[key]


def c_run(ctrl, init, real="double", params=None):
    return run(RunSpec(controller=ctrl, initial=init,
                       params=PAPER if params is None else params,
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
    rq = run(RunSpec(controller=ctrl, initial=init, params=PAPER,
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


@pytest.mark.parametrize("ctrl,init", TERMS_CASES, ids=[f"{c}{i}" for c, i in TERMS_CASES])
def test_terms_beyond_the_paper_byte_identical_logs(ctrl, init):
    rp = py_run(ctrl, init, TERMS)
    rc = c_run(ctrl, init, params=TERMS)
    assert rc.data.shape == rp.data.shape == (12000, len(rp.columns))
    lp, lc = format_log_rows(rp.data), format_log_rows(rc.data)
    if lp != lc:
        d = excess(rc.data, rp.data)
        raise AssertionError("log.csv lines differ: " + _fmt(rp, rc, d))
    assert rp.summary["nonfinite_updates"] == rc.summary["nonfinite_updates"] == 0
    print(f"\n{ctrl} {init} with {TERMS}: {len(lp)} bytes of log.csv identical, settle "
          f"{rp.summary['settle_time_s']} s")


@pytest.mark.parametrize("ctrl,init", TERMS_CASES, ids=[f"{c}{i}" for c, i in TERMS_CASES])
def test_terms_beyond_the_paper_float_build(ctrl, init):
    rp = py_run(ctrl, init, TERMS)
    rf = c_run(ctrl, init, real="float", params=TERMS)
    sp, sf = rp.summary, rf.summary
    print(f"\nfloat {ctrl}{init} with the four terms: settle {sf['settle_time_s']} vs "
          f"{sp['settle_time_s']} s, peak {sf['max_abs_delta_c_deg']:.6g} vs "
          f"{sp['max_abs_delta_c_deg']:.6g} deg, IAE {sf['iae_z_e']:.5g} vs {sp['iae_z_e']:.5g}")
    _summary_close(sp, sf, 0.05, 1e-4, 0.02)
    assert abs(sf["final_z_e"]) < 0.05


@pytest.mark.parametrize("init", CASE_II_STATES, ids=[f"state{i}" for i in range(1, 5)])
def test_field_preset_is_byte_identical(init):
    """The product's default law (field preset), Python against the C double build: the same
    log.csv bytes from each Case II state."""
    rp = py_run("saturated", init, FIELD)
    rc = c_run("saturated", init, params=FIELD)
    lp, lc = format_log_rows(rp.data), format_log_rows(rc.data)
    if lp != lc:
        raise AssertionError("log.csv lines differ: " + _fmt(rp, rc, excess(rc.data, rp.data)))
    assert rp.summary["settle_time_s"] is not None
