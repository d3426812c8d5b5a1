"""Issue 25 item 3: a survey mission flown by the 3-D autopilot, checked on what the vehicle does.

The 10-item WPL survey (tests/data/survey.waypoints: home, 8 waypoints at 5 m above the seabed
with ArduSub's 2 m acceptance radius, NAV_LAND) flown in lockstep over rough2d with ArduSub's
range model and a 0.2 m/s cross current: every waypoint passed within its radius, the legs at
their altitude, no collision, and at the end the dive ends: the vehicle surfaces. The survey is
flown by the compiled 3-D loop (sim_plant.compiled.loop3, byte-equal to run3 with the C core:
tests/sim/test_compiled_loop3.py), the RTL mission by the Python one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.flight_config import FlightConfig
from autopilot.mission import MissionError
from autopilot.mission_flight import mission_flight, read_mission_file, turn_radius
from autopilot.params import Params
from autopilot.record3 import LOG3_COLUMNS
from autopilot.supervisor import SupervisorInput, SupervisorState, Trigger, supervise
from sim_plant.closed_loop3 import RunSpec3, run3
from sim_plant.models.current import Current
from sim_plant.models.rangers import ARDUSUB_OUTLIERS
from sim_plant.models.seabed2d import make_seabed2d
from tests.support.compiled import run_compiled3

DATA = Path(__file__).resolve().parents[1] / "data"
WPL = DATA / "survey.waypoints"
COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}


@pytest.fixture(scope="module")
def flown():
    """The survey flown by the compiled 3-D loop (the vehicle's figures are what this file
    checks; the Python loop flies the RTL mission below)."""
    fc = FlightConfig(model="6dof", mission=str(WPL))
    mf = fc.mission_flight()
    res = run_compiled3()(RunSpec3(mf.path, params=fc.core_params(),
                                    seabed=make_seabed2d("rough2d"), rangers=ARDUSUB_OUTLIERS,
                                    current=Current(0.2, 90.0), end_s=mf.end_s, mission=mf))
    return mf, res


def test_every_waypoint_is_passed_within_its_acceptance_radius(flown) -> None:
    mf, res = flown
    rep = res.summary["mission"]
    assert [w["seq"] for w in rep["waypoints"]] == list(range(1, 9))
    for w in rep["waypoints"]:
        assert w["acceptance_m"] == 2.0
        assert w["reached"] and w["closest_m"] <= 2.0, w
    # the fillets are the radius that passes a 90 deg corner within 2 m: 2 / (sqrt 2 - 1)
    assert mf.path.radius_m == pytest.approx(2.0 / (math.sqrt(2.0) - 1.0), abs=1e-3)
    # ... and the vehicle reached them in order
    ts = [w["t_s"] for w in rep["waypoints"]]
    assert ts == sorted(ts)


def test_the_legs_follow_the_seabed_without_collision(flown) -> None:
    _, res = flown
    s, rep = res.summary, res.summary["mission"]
    assert s["collisions"] == 0 and s["min_altitude_m"] > 4.0
    # the first leg holds the approach from 5 m above the set-point; the others are flown at it
    for lg in rep["legs"][1:]:
        assert lg["altitude_error_rms_m"] < 0.25 and lg["altitude_error_max_m"] < 0.6, lg
    assert s["cross_track_error_max_m"] < 3.0


def test_the_mission_end_surfaces_the_vehicle(flown) -> None:
    _, res = flown
    d, s = res.data, res.summary
    ev = s["failsafe_events"]
    assert ev[0].startswith("MISSION END at t=") and "SURFACE" in ev[0]
    assert any(e.startswith("SURFACED") for e in ev)
    assert not any(e.startswith("FAILSAFE") for e in ev)  # the end is no fault
    t_end = s["mission"]["end_t_s"]
    assert t_end is not None
    # the vehicle was at depth at the end, and at the surface at the last row, climbing all
    # the way (no loop)
    z = d[:, COL["z"]]
    k = int(np.searchsorted(d[:, COL["t"]], t_end))
    assert z[k] > 15.0 and z[-1] < 1.0
    assert np.all(np.diff(z[k + 2000:]) < 0.01)


def test_a_radius_the_fin_cannot_fly_is_refused_in_one_line() -> None:
    items = read_mission_file(WPL)
    tight = [it._replace(param2=0.5) if it.seq == 3 else it for it in items]
    with pytest.raises(MissionError, match=r"^item 3: a turn of 90 deg .* MIS_TURN_MIN_M"):
        mission_flight(tight, None, Params({}))
    # the radius rule itself: the largest R within every acceptance radius
    mf = mission_flight(items, None, Params({"MIS_TURN_R_M": 3.5, "MIS_TURN_MIN_M": 3.0}))
    assert mf.path.radius_m == 3.5
    assert turn_radius(mf.plan, 50.0, 3.0, 5.0) == pytest.approx(2.0 / (math.sqrt(2) - 1), abs=1e-3)


def test_one_vertical_mode_per_mission_and_bad_files_get_one_line(tmp_path) -> None:
    items = read_mission_file(WPL)
    mixed = [it._replace(frame=6, z=-10.0) if it.seq == 5 else it for it in items]
    with pytest.raises(MissionError, match="mixes altitude-above-seabed and depth legs"):
        mission_flight(mixed, None, Params({}))
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tnan\t10.5\t0\t1\n")
    from autopilot.flight_config import ScenarioError

    with pytest.raises(ScenarioError) as ei:
        FlightConfig(model="6dof", mission=str(bad))
    assert "\n" not in str(ei.value) and str(bad) in str(ei.value)
    with pytest.raises(ScenarioError, match="needs model"):
        FlightConfig(mission=str(WPL))


def test_mission_end_is_a_trigger_of_its_own() -> None:
    p = Params({})
    st = SupervisorState()
    base = dict(t=1.0, armed=True, sensor_t=1.0, lateral=True)
    st, dec = supervise(p, st, SupervisorInput(**base))
    assert dec.action == 0 and Trigger.MISSION_END not in dec.active
    st, dec = supervise(p, st, SupervisorInput(**{**base, "t": 1.005, "mission_end": True}))
    assert Trigger.MISSION_END in dec.active and dec.action == 2  # SURFACE (FS_ACT_MIS)
    assert dec.events[0].startswith("MISSION END at t=1.005s: action SURFACE")
    # off the path by design afterwards: no HEIGHT or XTRACK failsafe
    st, dec = supervise(p, st, SupervisorInput(**{**base, "t": 1.01, "mission_end": True,
                                                   "z_e": -50.0, "y_e": 80.0}))
    assert dec.active == frozenset({Trigger.MISSION_END}) and dec.events == ()
    # FS_ACT_MIS = 1: neutral instead
    _, dec = supervise(Params({"FS_ACT_MIS": 1}), SupervisorState(),
                       SupervisorInput(**{**base, "mission_end": True}))
    assert dec.action == 1


def test_rtl_surfaces_and_returns_home(tmp_path) -> None:
    """NAV_RETURN_TO_LAUNCH is ArduSub's "surface and return": the dive ends where the return
    starts (MISSION_END, the surface), the horizontal law flies the leg home at the surface,
    then circles there (autopilot.mission RTL_LOITER_S). Checked on the vehicle: at the surface
    on the way home, within the acceptance radius of home, then near it (the circles).
    Flown by the Python 3-D loop (run3, the C core's step): this file's run of the Python
    closed loop on a mission."""
    from autopilot import ccore
    from autopilot.geodetic import degE7, ned_to_geodetic
    from autopilot.mission import MissionItem
    from sim_plant.models.seabed2d import make_seabed2d as seabed
    from tests.support.cbuild import require_c_core
    from tests.support.missions import ORIGIN

    require_c_core(module=False)

    def wp(seq: int, n: float, e: float) -> MissionItem:
        lat, lon, _ = ned_to_geodetic(ORIGIN, n, e, 0.0)
        return MissionItem(seq, 10, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, degE7(lat), degE7(lon), 5.0, 0)

    items = [MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, degE7(ORIGIN.lat_deg),
                         degE7(ORIGIN.lon_deg), 0.0, 0),
             wp(1, 20.0, 0.0), wp(2, 60.0, 0.0), wp(3, 60.0, 40.0), wp(4, 20.0, 40.0),
             MissionItem(5, 2, 20, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0)]
    p = Params({"SB_ENABLE": 1, "SB_ALT_M": 5.0})
    mf = mission_flight(items, ORIGIN, p)
    assert mf.plan.seqs[-1] == 5 and math.isfinite(mf.plan.return_s)
    assert mf.end_s == mf.plan.return_s < mf.path.length
    res = run3(RunSpec3(mf.path, params={"SB_ENABLE": 1, "SB_ALT_M": 5.0},
                        seabed=seabed("rough2d"), rangers=ARDUSUB_OUTLIERS, end_s=mf.end_s, mission=mf,
                        duration_s=215.0, step_fn=ccore.make_c_step))
    d = res.data
    t, x, y, z = (d[:, COL[k]] for k in ("t", "x", "y", "z"))
    ev = res.summary["failsafe_events"]
    assert any(e.startswith("MISSION END") for e in ev) and any(e.startswith("SURFACED")
                                                                for e in ev), ev
    home = np.hypot(x, y)
    k = int(np.argmin(home))
    assert home[k] <= p.mis_acc_r_m, home[k]  # home reached ...
    assert z[k] <= p.fs_surf_z_m + 0.1, z[k]  # ... at the surface
    after = t > t[k] + 5.0
    assert after.any() and home[after].max() < 3.0 * mf.path.radius_m  # circling there
    assert res.summary["mission"]["waypoints_reached"] == 4
