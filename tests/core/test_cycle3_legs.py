"""Issue 25: the 3-D cycle flies per-leg altitudes (autopilot.cycle3.Cycle3Config.altitudes).

A WaypointPath of three 45 m legs (two 90 deg corners, 10 m fillets) flown with the
altitudes ((-inf, 5), (s_wp1, 8), (s_wp2, 4)) m above the seabed (``RunSpec3.altitudes``), over
a flat and a rough seabed with ArduSub's ranges: on each leg's second half the true altitude is
within 0.5 m of that leg's, the climb and the descent between the legs are flown within the
online path's slope limit SB_SLOPE_DEG (the vehicle's flight-path angle a few degrees beyond it,
the pitch far inside FS_PITCH_DEG, no failsafe), without overshoot, and without collision (flown
by the compiled 3-D loop, sim_plant.compiled.loop3); Python flies it bit for bit as the C core.
Plus the configuration's own rules (the altitude's configs, bad tables refused, no altitudes =
today's cycle)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import core
from autopilot.core3d import Measurement3, make_config3
from autopilot.cycle3 import Cycle3Config, Cycle3Input, cycle3, initial_cycle3_state
from autopilot.params import Params
from autopilot.path_waypoints import WaypointPath
from autopilot.record3 import LOG3_COLUMNS
from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle
from sim_plant.closed_loop3 import RunSpec3, run3
from sim_plant.models.rangers import ARDUSUB_OUTLIERS
from sim_plant.models.seabed2d import make_seabed2d
from tests.support.compiled import run_compiled3

COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}
PATH = WaypointPath(((0.0, 0.0), (45.0, 0.0), (45.0, 45.0), (0.0, 45.0)), 10.0)
SW = PATH.s_wp
ALTS = ((-math.inf, 5.0), (SW[1], 8.0), (SW[2], 4.0))
PARAMS = {"SB_ENABLE": 1, "SB_ALT_M": 5.0}
P = Params(PARAMS)


#: the bit-for-bit check's duration [s]: past both switches (s_wp[2] at about 67 s)
BITS_S = 75.0


def _spec(seabed: str, step_fn=None, duration_s: float | None = None) -> RunSpec3:
    return RunSpec3(PATH, params=PARAMS, seabed=make_seabed2d(seabed), rangers=ARDUSUB_OUTLIERS,
                    altitudes=ALTS, step_fn=step_fn, duration_s=duration_s)


@pytest.fixture(scope="module")
def flown() -> dict:
    """The legs flown by the compiled 3-D loop (the vehicle is what the tests below check; the
    Python cycle flies them in test_python_flies_the_legs_bit_for_bit_as_the_compiled_loop)."""
    fly = run_compiled3()
    return {sb: fly(_spec(sb)) for sb in ("flat2d", "rough2d")}


@pytest.mark.parametrize("seabed", ["flat2d", "rough2d"])
def test_each_leg_settles_at_its_own_altitude(flown, seabed) -> None:
    res = flown[seabed]
    d = res.data
    s, alt = d[:, COL["s_h"]], d[:, COL["alt_true"]]
    assert s[-1] > SW[3]  # the whole path flown
    for a, b, want in ((0.0, SW[1], 5.0), (SW[1], SW[2], 8.0), (SW[2], SW[3], 4.0)):
        half = (s >= 0.5 * (a + b)) & (s < b)
        assert half.sum() > 2000
        err = np.abs(alt[half] - want)
        assert err.max() < 0.5, (seabed, want, err.max())
    # the climb starts at the leg's start, not before: at 5 m up to the switch
    k1 = int(np.argmax(s >= SW[1]))
    assert abs(alt[k1] - 5.0) < 0.25
    # the altitude changes without overshoot: between the legs' values, 0.3 m of tracking
    # (0.5 m above: the rough seabed's rises are climbed at the vehicle's 26 deg climb limit,
    # autopilot.trim; measured 8.39 m on rough2d, 8.23 m with the 15 deg limit of before)
    k2 = int(np.argmax(s >= SW[2]))
    assert 4.7 < alt[k1:k2].min() and alt[k1:k2].max() < 8.5
    assert alt[k2:].max() < 8.5 and alt[k2:].min() > 3.7
    summ = res.summary
    assert summ["collisions"] == 0 and summ["failsafe_events"] == []


@pytest.mark.parametrize("seabed", ["flat2d", "rough2d"])
def test_the_climb_and_descent_stay_within_the_pitch_limits(flown, seabed) -> None:
    d = flown[seabed].data
    z, xi, theta = d[:, COL["z"]], d[:, COL["xi_true"]], d[:, COL["theta"]]
    # the online path's slope (its tangent angle v_d) within SB_SLOPE_DEG
    v_d = d[:, COL["v_d"]]
    assert math.degrees(np.nanmax(np.abs(v_d))) <= P.sb_slope_deg + 1e-9
    # the vehicle's flight-path angle over 1 s: a few degrees beyond the path's limit
    k = 200
    gamma = np.degrees(np.arctan2(-(z[k:] - z[:-k]), xi[k:] - xi[:-k]))
    assert np.max(np.abs(gamma)) < P.sb_slope_deg + 5.0
    # the pitch far inside the envelope (FS_PITCH_DEG 70 deg): no PITCH failsafe
    assert math.degrees(np.max(np.abs(theta))) < 30.0 < P.fs_pitch_deg


def test_python_flies_the_legs_bit_for_bit_as_the_compiled_loop() -> None:
    """The Python cycle and core (run3, autopilot.core.step) fly the legs as the C core does:
    the same rows as the compiled loop (itself byte-equal to run3 with the C core,
    tests/sim/test_compiled_loop3.py), over rough2d, both switches included."""
    c = run_compiled3()(_spec("rough2d", duration_s=BITS_S))
    py = run3(_spec("rough2d", duration_s=BITS_S))
    s = py.data[:, COL["s_h"]]
    assert s[-1] > SW[2]  # both switches flown
    assert py.data.shape == c.data.shape
    assert np.array_equal(py.data, c.data, equal_nan=True)


# --- the configuration ---------------------------------------------------------------------

V6 = load_vehicle6()


def _c3(params: Params = P):
    return make_config3(params, PATH, V6.vertical, yaw_plane_vehicle(V6))


def test_each_distinct_altitude_has_one_vertical_config() -> None:
    c3 = _c3()
    alts = ((-math.inf, 5.0), (50.0, 8.0), (90.0, 5.0), (120.0, 8.0))
    made = []

    def mk(cfg):
        made.append(cfg.params.sb_alt_m)
        return core.step

    cc = Cycle3Config(c3, altitudes=alts, make_step=mk)
    assert cc.alt_s == (50.0, 90.0, 120.0)
    v = cc.alt_vert
    assert v[0] is cc.vert and v[2] is cc.vert  # SB_ALT_M's own: the run's configuration
    assert v[1] is v[3] and v[1].core.params.sb_alt_m == 8.0
    assert made == [8.0]  # one step function per distinct altitude other than SB_ALT_M
    # everything but SB_ALT_M (and what derives from it) is the run's
    over = v[1].core.params.as_dict()
    assert over == {**c3.vert.params.as_dict(), "SB_ALT_M": 8.0}
    assert v[1].core.path is c3.vert.path and v[1].core.h == c3.vert.h


def test_no_altitudes_or_sb_off_is_todays_cycle() -> None:
    c3 = _c3()
    assert Cycle3Config(c3).alt_s == () and Cycle3Config(c3).alt_vert == ()
    off = _c3(Params({"SB_ENABLE": 0}))
    cc = Cycle3Config(off, altitudes=ALTS)  # a depth path: the altitudes are not flown
    assert cc.alt_s == () and cc.alt_vert == ()


@pytest.mark.parametrize("alts, match", [
    (((0.0, 5.0),), "first s_h0 must be -inf"),
    (((-math.inf, 5.0), (50.0, 8.0), (40.0, 4.0)), "not finite and sorted"),
    (((-math.inf, 5.0), (math.nan, 8.0)), "not finite and sorted"),
    (((-math.inf, math.nan),), "not finite"),
    (((-math.inf, 5.0), (50.0,)), "is not"),
    (((-math.inf, 5.0), (50.0, 500.0)), "SB_ALT_M"),  # beyond its bounds: ParamError
])
def test_a_malformed_altitude_table_is_refused(alts, match) -> None:
    with pytest.raises(ValueError, match=match):
        Cycle3Config(_c3(), altitudes=alts)


def test_a_c_step_without_its_factory_is_refused() -> None:
    def other_step(*a, **k):  # a stand-in for a C step made for the run's configuration
        return core.step(*a, **k)

    with pytest.raises(ValueError, match="make_step"):
        Cycle3Config(_c3(), step_v=other_step, altitudes=ALTS)
    Cycle3Config(_c3(), step_v=other_step, altitudes=((-math.inf, 5.0),))  # SB_ALT_M only: fine


def test_the_leg_is_picked_by_the_virtual_target_before_the_step() -> None:
    """The vertical cycle flown at a step is the entry of hst.s before it: a step whose target
    starts just before s_h0 flies the previous leg's, the next one the new leg's."""
    c3 = _c3()
    seen = []

    def mk(cfg):
        def step(cfg_, *a, **k):
            seen.append(cfg_.params.sb_alt_m)
            return core.step(cfg_, *a, **k)
        return step

    def base_step(cfg_, *a, **k):
        seen.append(cfg_.params.sb_alt_m)
        return core.step(cfg_, *a, **k)

    cc = Cycle3Config(c3, step_v=base_step, altitudes=((-math.inf, 5.0), (0.02, 8.0)),
                      make_step=mk)
    cs = initial_cycle3_state(c3)
    for k in range(20):
        m = Measurement3(k * 0.005, 1.25 * k * 0.005, 0.0, 20.0, 0.0, 0.0, 0.0, 1.25, 0.0, 0.0,
                         0.0, 0.0, 0.0)
        s_before = cs.horiz.s
        cs, _ = cycle3(cc, cs, Cycle3Input(m))
        assert seen[-1] == (8.0 if s_before >= 0.02 else 5.0)
    assert seen[0] == 5.0 and seen[-1] == 8.0
