"""The compiled closed loop in 3-D (sim_plant.compiled.loop3, issue 26 item 1) against the Python
3-D closed loop (sim_plant.closed_loop3.run3 with the C core's step, ``step_fn=make_c_step``).

Byte-equal: every one of the 75 columns (autopilot.record3.LOG3_COLUMNS; NaN compared as NaN)
and the summary (by repr), on a lawnmower with the field preset in a cross current, a helix, a
random-walk current, a profile seabed with bottom following on, a collision, the supervisor's
ROLL, XTRACK, DEPTH, MISSION_END and MISSION_HOLD, a diverging plant (the same PlantError), the
3-D range beams over a knot profile, the rough2d plane waves and a bilinear grid (every error of
the range model), per-leg altitudes, and a mission over rough2d (its figures).
One stated tolerance: a spectral seabed (``rough``) sums its sinusoids with ``np.dot`` in Python
and in order in C, so b_true and alt_true agree within 1e-12 m there (as the 2-D loop's).
And one check on the vehicle the compiled loop flies (the Python tests' bounds).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.ccore import make_c_step
from autopilot.path3d import Helix, Lawnmower
from autopilot.record3 import LOG3_COLUMNS
from autopilot.vehicle6 import load_vehicle6
from sim_plant.closed_loop3 import RunResult3, RunSpec3, run3
from sim_plant.models.current import Current
from sim_plant.models.plant import PlantError
from sim_plant.models.rangers import ARDUSUB_OUTLIERS, Beam, RangeSensorModel
from sim_plant.models.seabed import make_seabed
from sim_plant.models.seabed2d import Seabed2D, example_grid, make_seabed2d
from tests.support import require as _require
from tests.support.cbuild import require_c_core

require_c_core()  # the reference flies libauvcore_double.so (make -C firmware_c shared)

from sim_plant.compiled import loop, loop3  # noqa: E402

try:
    loop3._lib()
except loop.CompiledUnavailable as exc:  # no compiler: skip locally, fail in CI
    _require.missing(str(exc), module=True)

COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}
SHORT = Lawnmower(2, 60.0, 45.0, 20.0)  # tests/sim/test_closed_loop3.py's
DATA = Path(__file__).resolve().parents[1] / "data"


class _Field:
    """An analytic field that is not PlaneWaves (the compiled loop refuses it)."""

    slope_deg_max = 0.0

    def __call__(self, x: float, y: float) -> float:
        return 25.0

    def array(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        return np.full(np.broadcast(xs, ys).shape, 25.0)


def _pair(sc: RunSpec3) -> tuple[RunResult3, RunResult3]:
    """(Python 3-D closed loop with the C core, compiled 3-D loop) of one spec."""
    return run3(replace(sc, step_fn=make_c_step)), loop3.run_compiled3(sc)


def _differing(a: np.ndarray, b: np.ndarray) -> list[str]:
    """The columns whose doubles are not the same bits (NaN against NaN counts as equal)."""
    assert a.shape == b.shape
    same = (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))
    return [LOG3_COLUMNS[j] for j in range(a.shape[1]) if not same[:, j].all()]


def _assert_equal(sc: RunSpec3) -> RunResult3:
    py, c = _pair(sc)
    assert _differing(py.data, c.data) == []
    assert repr(c.summary) == repr(py.summary)
    return c


@pytest.fixture(scope="module")
def lawnmower() -> tuple[RunResult3, RunResult3]:
    """The survey lines and their turn in a 0.2 m/s cross current, the field preset."""
    return _pair(RunSpec3(SHORT, current=Current(0.2, 90.0), duration_s=70.0))


def test_a_lawnmower_in_a_cross_current_is_byte_equal(lawnmower) -> None:
    py, c = lawnmower
    assert c.data.shape == (14000, len(LOG3_COLUMNS))
    assert _differing(py.data, c.data) == []
    assert repr(c.summary) == repr(py.summary)


def test_the_compiled_vehicle_flies_the_lines_and_holds_the_depth(lawnmower) -> None:
    """The vehicle of the compiled run (tests/sim/test_closed_loop3.py's bounds): decimetres
    off the line in the cross current, the path's 20 m depth after the approach, a calm roll,
    into the turn (the heading 60 deg round)."""
    d, s = lawnmower[1].data, lawnmower[1].summary
    assert s["cross_track_error_max_m"] < 0.5 and s["cross_track_error_rms_m"] < 0.15
    assert s["max_abs_roll_deg"] < 20.0
    t, z = d[:, COL["t"]], d[:, COL["z"]]
    assert np.max(np.abs(z[t > 30.0] - 20.0)) < 0.3
    assert abs(d[-1, COL["psi"]] - d[0, COL["psi"]]) > math.radians(60.0)
    assert np.max(np.abs(d[t > 5.0, COL["y_e_true"]])) < 0.5
    assert s["failsafe_events"] == []


@pytest.mark.parametrize("sc", [
    RunSpec3(Helix(15.0, 1.0, 5.0), duration_s=20.0),
    RunSpec3(SHORT, current=Current(0.3, 45.0, 0.05, 5.0, 7), duration_s=20.0),
    RunSpec3(SHORT, controller="backstepping", couple=False, k_prop=False, fin_rate_limit=0.5,
             duration_s=10.0),
], ids=["helix", "random-walk current", "backstepping uncoupled slew-limited"])
def test_other_paths_currents_and_options_are_byte_equal(sc: RunSpec3) -> None:
    _assert_equal(sc)


@pytest.mark.parametrize(("sc", "first"), [
    (RunSpec3(SHORT, params={"FS_ROLL_DEG": 2.0}, duration_s=10.0), "FAILSAFE ROLL"),
    (RunSpec3(SHORT, params={"FS_XTRACK_M": 1.0}, initial=(0.0, 8.0, 15.0, 0.0, 0.0),
              duration_s=10.0), "FAILSAFE XTRACK"),
    (RunSpec3(SHORT, params={"FS_DEPTH_MAX_M": 14.0}, duration_s=10.0), "FAILSAFE DEPTH"),
    (RunSpec3(Lawnmower(1, 30.0, 45.0, 20.0), end_s=25.0, duration_s=40.0), "MISSION END"),
    (RunSpec3(SHORT, hold=True, duration_s=10.0), "MISSION HOLD"),
], ids=["roll", "xtrack", "depth", "mission-end", "hold"])
def test_the_supervisors_3d_triggers_are_byte_equal(sc: RunSpec3, first: str) -> None:
    c = _assert_equal(sc)
    ev = c.summary["failsafe_events"]
    assert ev and ev[0].startswith(first)
    if first == "MISSION END":  # the vehicle climbs to the surface after the mission's end
        t, z = c.data[:, COL["t"]], c.data[:, COL["z"]]
        assert z[-1] < z[t >= 20.0][0] - 5.0


def test_a_seabed_with_bottom_following_on_is_byte_equal() -> None:
    sb = Seabed2D.from_profile(make_seabed("step"))
    c = _assert_equal(RunSpec3(SHORT, seabed=sb, params={"SB_ENABLE": 1}, duration_s=15.0))
    at = c.data[:, COL["alt_true"]]
    assert np.isfinite(at).all() and c.summary["altitude_setpoint_m"] is not None


def test_a_collision_ends_both_runs_at_the_same_step() -> None:
    sb = Seabed2D.from_profile(make_seabed("slope20"))
    c = _assert_equal(RunSpec3(Lawnmower(2, 60.0, 45.0, 20.0, depth_m=24.0), seabed=sb,
                               duration_s=30.0))
    assert c.summary["collision_t_s"] == pytest.approx(len(c.data) * 0.005)
    assert c.summary["bottom_events"][-1].startswith("COLLISION at t=")


def test_a_spectral_seabed_is_equal_within_the_stated_tolerance() -> None:
    sc = RunSpec3(SHORT, seabed=Seabed2D.from_profile(make_seabed("rough")), duration_s=5.0)
    py, c = _pair(sc)
    assert set(_differing(py.data, c.data)) <= {"b_true", "alt_true"}
    for name in ("b_true", "alt_true"):
        assert np.max(np.abs(py.data[:, COL[name]] - c.data[:, COL[name]])) < 1e-12


def test_a_diverging_plant_raises_the_same_plant_error() -> None:
    bad = load_vehicle6().scaled({"Y_vv": -1e3, "N_vv": -1e3})  # negative sway damping
    sc = RunSpec3(SHORT, vehicle6=bad, disturbance=0.0, duration_s=5.0)
    with pytest.raises(PlantError, match="diverged") as e_py:
        run3(replace(sc, step_fn=make_c_step))
    with pytest.raises(PlantError, match="diverged") as e_c:
        loop3.run_compiled3(sc)
    assert str(e_c.value) == str(e_py.value)


# --- the range beams in 3-D, the grid and analytic seabeds, per-leg altitudes --------------

BF = {"SB_ENABLE": 1, "SB_ALT_M": 5.0}
#: every part of the range model at once: noise, dropouts, ArduSub's outliers, latency, a lost
#: window (the altimeter and the DVL, its altitude)
ALL_ERRORS = RangeSensorModel(noise_sd_m=0.1, dropout_p=0.1, outlier_rate_hz=0.5,
                              latency_s=0.12, lost=((8.0, 10.5),), seed=3)


def _grid() -> Seabed2D:
    return Seabed2D.from_grid(*example_grid())


@pytest.mark.parametrize(("seabed", "rangers"), [
    (lambda: Seabed2D.from_profile(make_seabed("step")), ALL_ERRORS),
    (lambda: make_seabed2d("rough2d"), ARDUSUB_OUTLIERS),
    (_grid, ALL_ERRORS),
], ids=["profile step", "rough2d plane waves", "grid"])
def test_the_3d_beams_over_every_seabed_kind_are_byte_equal(seabed, rangers) -> None:
    """Bottom following on the 3-D beams (rangers3.cast3 at the whole pose: roll and yaw in the
    cross current and the turn), over a knot profile (its crossings), the analytic rough2d
    (30 plane waves) and a bilinear grid (the grid lines crossed): every row, the readings
    accepted and rejected, the modes and events; and the vehicle follows the bottom."""
    sc = RunSpec3(Lawnmower(2, 60.0, 45.0, 20.0, depth_m=24.0), current=Current(0.2, 90.0),
                  seabed=seabed(), rangers=rangers, params=BF, duration_s=20.0)
    c = _assert_equal(sc)
    s, d = c.summary, c.data
    assert s["collisions"] == 0 and s["readings_accepted"] > 100
    t, alt, psi = d[:, COL["t"]], d[:, COL["alt_true"]], d[:, COL["psi"]]
    assert np.isfinite(alt).all() and np.min(alt[t > 12.0]) > 2.5  # half the set-point
    assert np.max(np.abs(psi)) > math.radians(5.0)  # crabbing: the beams' yaw is not 0


def test_per_leg_altitudes_are_byte_equal_and_each_leg_is_flown_at_its_own() -> None:
    """Three altitudes (cycle3's Cycle3Config.altitudes: one vertical configuration each, the
    state carried over): byte-equal, and the vehicle climbs to the second leg's 7 m and comes
    down to the third's 4 m."""
    alts = ((-math.inf, 5.0), (20.0, 7.0), (40.0, 4.0))
    c = _assert_equal(RunSpec3(SHORT, seabed=make_seabed2d("flat2d"), rangers=ARDUSUB_OUTLIERS,
                               params=BF, altitudes=alts, duration_s=50.0))
    d = c.data
    s, alt = d[:, COL["s_h"]], d[:, COL["alt_true"]]
    assert abs(alt[s < 20.0][-1] - 5.0) < 0.3
    assert abs(alt[s < 40.0][-1] - 7.0) < 0.3 and abs(alt[-1] - 4.0) < 0.3


def test_a_legs_close_event_is_worded_with_its_own_set_point() -> None:
    """A climb from 5 m to a 9 m leg over the step: CLOSE (the altitude below SB_CLOSE_FRAC of
    the leg's 9 m, not of SB_ALT_M's 5 m), byte-equal and worded as the Python cycle words it."""
    c = _assert_equal(RunSpec3(SHORT, seabed=Seabed2D.from_profile(make_seabed("step")),
                               rangers=ARDUSUB_OUTLIERS, params=BF, duration_s=20.0,
                               altitudes=((-math.inf, 5.0), (10.0, 9.0), (25.0, 3.0))))
    frac = c.summary["bottom_events"][0]
    assert frac.startswith("BOTTOM TRACK -> CLOSE") and frac.endswith("< 5.40 m"), frac


def test_a_mission_with_its_end_over_rough2d_is_byte_equal() -> None:
    """The survey mission's first 40 s (WaypointPath, rough2d, ArduSub's ranges, the cross
    current), its MISSION_END brought forward to 30 m: the mission's figures are equal too."""
    from autopilot.flight_config import FlightConfig

    fc = FlightConfig(model="6dof", mission=str(DATA / "survey.waypoints"))
    mf = fc.mission_flight()
    c = _assert_equal(RunSpec3(mf.path, params=fc.core_params(), seabed=make_seabed2d("rough2d"),
                               rangers=ARDUSUB_OUTLIERS, current=Current(0.2, 90.0), end_s=30.0,
                               mission=mf, duration_s=40.0))
    assert c.summary["failsafe_events"][0].startswith("MISSION END")
    assert c.summary["mission"]["waypoints"]


@pytest.mark.parametrize(("kw", "what"), [
    ({"rangers": RangeSensorModel(beams=(Beam(6, 0.0, 0.0, 0.1, 50.0),))}, "range beams"),
    ({"seabed": Seabed2D("f", func=_Field())}, "seabed field"),
    ({"plant_factory": lambda *a, **k: None}, "plant_factory"),
])
def test_what_is_not_compiled_is_refused_up_front(kw: dict, what: str) -> None:
    with pytest.raises(loop3.NotCompiled, match=what):
        loop3.run_compiled3(RunSpec3(SHORT, duration_s=1.0, **kw))
