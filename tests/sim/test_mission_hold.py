"""Issue 25: a held (paused) mission surfaces the vehicle (autopilot.cycle3.Cycle3Config.hold,
the supervisor's MISSION_HOLD, RunSpec3.hold).

The 10-item survey of tests/data/survey.waypoints (5 m above rough2d, ArduSub's ranges) is
flown for 30 s; then the same mission is flown on from that state, held (a second run from the
first one's last state, hold=True; both by the compiled 3-D loop, sim_plant.compiled.loop3): MISSION_HOLD at once (action FS_ACT_MIS, the surface),
the rudder command 0 on every row (the vehicle does not fly the path: it circles under the
propeller's heel), the vehicle climbing all the way from ~20 m to z <= FS_SURF_Z_M within 65 s
(the SURFACE action's climb at FS_SURF_PTCH_DEG), no collision, no FAILSAFE."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.flight_config import FlightConfig
from autopilot.params import Params
from autopilot.record3 import LOG3_COLUMNS
from sim_plant.closed_loop3 import RunSpec3
from sim_plant.models.rangers import ARDUSUB_OUTLIERS
from sim_plant.models.seabed2d import make_seabed2d
from tests.support.compiled import run_compiled3

WPL = Path(__file__).resolve().parents[1] / "data" / "survey.waypoints"
COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}
#: the bound on the surfacing from ~20 m [s]
SURFACE_WITHIN_S = 65.0


@pytest.fixture(scope="module")
def held():
    """Both flights by the compiled 3-D loop (what the vehicle does is what this file checks;
    the Python cycle's hold is compared with it in tests/sim/test_compiled_loop3.py)."""
    fc = FlightConfig(model="6dof", mission=str(WPL))
    mf = fc.mission_flight()
    sb = make_seabed2d("rough2d")
    fly = run_compiled3()

    def spec(**kw) -> RunSpec3:
        return RunSpec3(mf.path, params=fc.core_params(), seabed=sb, rangers=ARDUSUB_OUTLIERS,
                        end_s=mf.end_s, mission=mf, **kw)

    before = fly(spec(duration_s=30.0))
    last = before.data[-1]
    init = tuple(float(last[COL[c]]) for c in ("x", "y", "z", "theta", "psi"))
    after = fly(spec(duration_s=70.0, initial=init, hold=True))
    return Params(fc.core_params()), before, after


def test_the_vehicle_was_flying_the_mission_at_5_m(held) -> None:
    _, before, _ = held
    d = before.data
    assert abs(d[-1, COL["alt_true"]] - 5.0) < 0.3 and d[-1, COL["z"]] > 15.0
    assert np.any(d[:, COL["rudder_c"]] != 0.0)  # the rudder law flew the path
    assert before.summary["failsafe_events"] == []


def test_a_held_mission_surfaces_with_the_rudder_neutral(held) -> None:
    p, _, after = held
    d, s = after.data, after.summary
    t, z = d[:, COL["t"]], d[:, COL["z"]]
    ev = s["failsafe_events"]
    assert ev[0] == "MISSION HOLD at t=0.000s: action SURFACE"
    assert not any(e.startswith("FAILSAFE") for e in ev)  # a hold is no fault
    assert any(e.startswith("SURFACED") for e in ev)
    # the rudder neutral on every row of the hold (the command and the fin itself)
    assert np.all(d[:, COL["rudder_c"]] == 0.0) and np.all(d[:, COL["rudder"]] == 0.0)
    # surfaced within the bound, climbing all the way after the first 10 s (no loop, no dive)
    up = np.flatnonzero(z <= p.fs_surf_z_m)
    assert up.size and t[up[0]] <= SURFACE_WITHIN_S, t[up[0]] if up.size else None
    assert np.all(np.diff(z[2000:up[0]]) < 0.0)
    assert np.all(z[up[0]:] <= p.fs_surf_z_m + 0.05)  # and stays at the surface
    # no collision; never closer to the seabed than where the hold began
    assert s["collisions"] == 0
    assert np.nanmin(d[:, COL["alt_true"]]) >= d[0, COL["alt_true"]] - 0.1
    # the path is not flown: ~85 m swum, and within 30 m of where the hold began (it circles
    # under the propeller's heel)
    swum = 70.0 * 1.25
    dist = math.hypot(d[-1, COL["x"]] - d[0, COL["x"]], d[-1, COL["y"]] - d[0, COL["y"]])
    assert dist < 30.0 < swum
