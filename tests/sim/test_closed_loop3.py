"""The 3-D closed loop on the vehicle (issue 24): the 6-DOF plant flown by both planes' laws.
Checked on what the vehicle does: its track, depth, roll, altitude; its reproduction of the
vertical plane; byte-identical logs run after run. The vehicle is flown by the compiled loops
(sim_plant.compiled: byte-equal to the Python loops with the C core, tests/sim/
test_compiled_loop*.py); the byte-identical log is the Python loop's against the compiled one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import core
from autopilot.params import Params
from autopilot.path import StraightPath
from autopilot.path3d import Lawnmower
from autopilot.record3 import LOG3_COLUMNS
from sim_plant.closed_loop import RunSpec
from sim_plant.closed_loop3 import RunSpec3, run3, write_outputs3
from sim_plant.models.current import Current

SHORT = Lawnmower(2, 60.0, 45.0, 20.0)  # the 20 m turns, shorter lines
COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}


def _compiled():
    """sim_plant.compiled's loops (``loop``: 2-D, ``loop3``: 3-D; byte-equal to the Python
    loops with the C core, tests/sim/test_compiled_loop*.py), their libraries built; a missing
    compiler skips (fails in CI)."""
    from tests.support import require
    from tests.support.cbuild import require_c_core

    require_c_core(module=False)
    from sim_plant.compiled import loop, loop3

    try:
        loop3._lib()
    except loop.CompiledUnavailable as exc:
        require.missing(str(exc))
    return loop, loop3


@pytest.fixture(scope="module")
def short_run():
    """The survey flown by the compiled 3-D loop (the vehicle is what the tests check)."""
    return _compiled()[1].run_compiled3(RunSpec3(SHORT, current=Current(0.2, 90.0)))


def test_the_vehicle_flies_the_survey_lines_and_the_turn(short_run) -> None:
    d, s = short_run.data, short_run.summary
    # the whole path flown (the run lasts 10 % longer than the path at u0: the vehicle goes on
    # along the last leg's line beyond its end, x < 0 at y = 45 m)
    assert d[-1, COL["s_h"]] > SHORT.length
    assert d[-1, COL["x"]] < 0.0 and abs(d[-1, COL["y"]] - 45.0) < 0.5
    # on the lines in a 0.2 m/s cross current: decimetres, not metres
    assert s["cross_track_error_max_m"] < 0.5 and s["cross_track_error_rms_m"] < 0.15
    assert s["max_abs_roll_deg"] < 20.0
    # the vertical plane holds the depth of the path (20 m) after its approach, turns included
    t = d[:, COL["t"]]
    z = d[:, COL["z"]]
    assert np.max(np.abs(z[t > 30.0] - 20.0)) < 0.3
    assert s["failsafe_events"] == []
    # the turn is a turn: the heading went through 180 deg
    psi = d[:, COL["psi"]]
    assert abs(psi[-1] - psi[0]) == pytest.approx(math.pi, abs=0.2)
    # both fins work calmly after the approach (issue 11's goals)
    assert s["rudder"]["cmd_reversals_per_s"] < 0.5 and s["rudder"]["fin_travel_deg_s"] < 5.0


def test_the_3d_log_is_byte_identical_run_after_run(tmp_path) -> None:
    """The Python 3-D loop (run3, the Python core) writes the same log.csv as the compiled one
    (the C core), and so run after run: this file's run of the Python loop (20 s of it)."""
    sc = RunSpec3(SHORT, current=Current(0.2, 90.0), duration_s=20.0)
    a = write_outputs3(_compiled()[1].run_compiled3(sc), tmp_path / "a") / "log.csv"
    b = write_outputs3(run3(sc), tmp_path / "b")
    assert a.read_bytes() == (b / "log.csv").read_bytes()
    assert a.read_text().splitlines()[0] == ",".join(LOG3_COLUMNS)


def test_the_vertical_plane_alone_reproduces_the_2d_run() -> None:
    """A straight +x leg, no lateral motion, no current, no propeller torque: the 6-DOF plant
    and the 3-D cycle fly Case I's depth approach as the 2-D loop does, to 1e-9 m (xi = s_h +
    (x - s_h) is x to rounding)."""
    loop, loop3 = _compiled()  # both compiled loops (each byte-equal to its Python loop)
    p3 = Lawnmower(1, 200.0, 0.0, 10.0, 20.0)
    r3 = loop3.run_compiled3(RunSpec3(p3, initial=(0.0, 0.0, 15.0, 0.0, 0.0), duration_s=60.0,
                                      k_prop=False))
    r2 = loop.run_compiled(RunSpec(initial=(0.0, 15.0, 0.0), duration_s=60.0,
                                   path=StraightPath(0.0, 20.0), supervise=True))
    d3, d2 = r3.data, r2.data
    for name in ("x", "z", "theta", "w", "q", "delta", "delta_c", "z_e"):
        i = COL[name]
        assert np.max(np.abs(d3[:, i] - d2[:, i])) < 1e-9, name
    for name in ("y", "phi", "psi", "v", "p", "r", "rudder_c"):
        assert np.all(d3[:, COL[name]] == 0.0), name


def test_without_the_rudder_law_the_propeller_torque_would_turn_it(short_run) -> None:
    """What the horizontal law does: the same start with the rudder held at 0 (a 2-D
    autopilot on the 6-DOF vehicle) turns off its course (the yaw plane is unstable and the
    propeller torque rolls it: it circles), the law holds it within decimetres."""
    from autopilot.vehicle6 import load_vehicle6
    from sim_plant.models.plant6 import Plant6

    v6 = load_vehicle6()
    pl = Plant6(v6, disturbance_scale=0.0)
    ps = pl.initial(0.0, 0.0, 20.0, 0.0, 0.0)
    cfg = core.make_config(Params(), StraightPath(0.0, 20.0), v6.vertical)
    st = core.initial_state(cfg)
    psi_max = 0.0
    for k in range(int(40.0 / cfg.h)):
        st, o = core.step(cfg, st, core.Measurement(k * cfg.h, ps.x, ps.z, ps.theta, ps.u,
                                                    ps.w, ps.q))
        ps = pl.advance(k * cfg.h, ps, (o.delta_c, 0.0), cfg.h)
        psi_max = max(psi_max, abs(ps.psi))
    assert psi_max > math.pi / 2  # it turned off its course: it circles
    legs = short_run.data[short_run.data[:, COL["seg"]] == 0.0]
    assert np.max(np.abs(legs[legs[:, COL["t"]] > 20.0, COL["y_e_true"]])) < 0.5


def test_both_fins_are_quiet_following_a_rough_seabed_through_a_turn() -> None:
    """Issue 24's fin goal on the survey's conditions (rough2d at 5 m, ArduSub's range model,
    the 0.2 m/s cross current), two shorter legs and their turn: after the approach both pairs
    make fewer than 0.5 command reversals per second and travel less than 5 deg/s (the elevator
    made 0.72/s and 8.4 deg/s before the generator's target was low-passed, SB_TGT_TAU_M)."""
    from autopilot.record import fin_metrics
    from sim_plant.models.rangers import ARDUSUB_OUTLIERS
    from sim_plant.models.seabed2d import make_seabed2d

    res = _compiled()[1].run_compiled3(RunSpec3(
        SHORT, current=Current(0.2, 90.0), seabed=make_seabed2d("rough2d"),
        rangers=ARDUSUB_OUTLIERS, params={"SB_ENABLE": 1, "SB_ALT_M": 5.0}))
    d, s = res.data, res.summary
    assert s["collisions"] == 0 and s["min_altitude_m"] > 4.5
    t = d[:, COL["t"]]
    h = t[1] - t[0]
    elev = fin_metrics(t, d[:, COL["delta_c"]], d[:, COL["delta"]], h, 20.0, 30.0)
    assert elev["window_s"] > 80.0
    assert elev["cmd_reversals_per_s"] < 0.5 and elev["fin_travel_deg_s"] < 5.0, elev
    assert s["rudder"]["cmd_reversals_per_s"] < 0.5 and s["rudder"]["fin_travel_deg_s"] < 5.0
