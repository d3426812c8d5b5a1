"""The mission model of issue 25 (autopilot.mission): items as MISSION_ITEM_INT's, every check's
result, whole-mission checks, the plan built from a survey (legs' modes and speeds, loiters, the
end, item_at / reached), and a short mission flown by the 3-D closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

import autopilot.mission as mission
from autopilot.mission import (
    ALT_MAX_M,
    ALT_MIN_M,
    MAX_DEPTH_M,
    MAX_ITEMS,
    SUPPORTED_COMMANDS,
    Leg,
    Loiter,
    MissionError,
    MissionItem,
    build_plan,
    check_home,
    check_item,
    check_mission,
    item_from_message,
)
from autopilot.params import PARAM_TABLE
from autopilot.path3d import DepthProfile
from autopilot.path_waypoints import LegDepths, WaypointPath

LAT0, LON0 = 42.0, -70.0
_K = 111_320.0  # m per degree of latitude (flat earth)
_KE = _K * math.cos(math.radians(LAT0))

TERRAIN = M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def to_ned(lat: float, lon: float) -> tuple[float, float]:
    """A flat earth about (LAT0, LON0) [deg] -> (n, e) [m]."""
    return ((lat - LAT0) * _K, (lon - LON0) * _KE)


def ll(n: float, e: float) -> tuple[int, int]:
    """(n, e) [m] -> (lat, lon) [degE7] on the same flat earth."""
    return (round((LAT0 + n / _K) * 1e7), round((LON0 + e / _KE) * 1e7))


def item(seq: int = 1, command: int = M.MAV_CMD_NAV_WAYPOINT, frame: int = REL,
         p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = math.nan,
         x: float = 420_000_000, y: float = -700_000_000, z: float = -10.0,
         mission_type: int = M.MAV_MISSION_TYPE_MISSION) -> MissionItem:
    return MissionItem(seq, frame, command, 0, 1, p1, p2, p3, p4, x, y, z, mission_type)


def wp(seq: int, n: float, e: float, z: float, frame: int = REL, radius: float = 0.0
       ) -> MissionItem:
    x, y = ll(n, e)
    return item(seq, frame=frame, p2=radius, x=x, y=y, z=z)


def home() -> MissionItem:
    x, y = ll(0.0, 0.0)
    return item(0, frame=M.MAV_FRAME_GLOBAL, x=x, y=y, z=12.5)  # z: AMSL, not used


def speed(seq: int, v: float, kind: float = 0.0) -> MissionItem:
    return item(seq, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, p1=kind, p2=v, p3=-1.0,
                p4=0.0, x=0, y=0, z=0.0)


def loiter(seq: int, t: float, n: float | None = None, e: float | None = None) -> MissionItem:
    x, y = (0, 0) if n is None else ll(n, e)
    return item(seq, M.MAV_CMD_NAV_LOITER_TIME, REL, p1=t, x=x, y=y, z=0.0)


def land(seq: int, n: float | None = None, e: float | None = None) -> MissionItem:
    x, y = (0, 0) if n is None else ll(n, e)
    return item(seq, M.MAV_CMD_NAV_LAND, REL, x=x, y=y, z=0.0)


def rtl(seq: int) -> MissionItem:
    return item(seq, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_FRAME_MISSION, x=0, y=0, z=0.0)


#: the survey's 8 waypoints (4 transects of 100 m, 20 m apart) and their altitudes [m]
SURVEY_NE = [(0.0, 0.0), (100.0, 0.0), (100.0, 20.0), (0.0, 20.0), (0.0, 40.0), (100.0, 40.0),
             (100.0, 60.0), (0.0, 60.0)]
SURVEY_ALT = [5.0, 5.0, 6.0, 6.0, 7.0, 7.0, 8.0, 8.0]


def survey_items() -> list[MissionItem]:
    """home + DO_CHANGE_SPEED 1.5 m/s + 8 terrain-altitude waypoints + NAV_LAND: 11 items."""
    its = [home(), speed(1, 1.5)]
    for i, ((n, e), a) in enumerate(zip(SURVEY_NE, SURVEY_ALT, strict=True)):
        its.append(wp(2 + i, n, e, a, TERRAIN, radius=3.0))
    its.append(land(10))
    return its


# --- items ------------------------------------------------------------------------------------

def test_mission_item_has_exactly_mission_item_int_fields() -> None:
    want = [f for f in M.MAVLink_mission_item_int_message.fieldnames
            if f not in ("target_system", "target_component")]
    assert list(MissionItem._fields) == want
    msg = M.MAVLink_mission_item_int_message(1, 1, 3, REL, 16, 0, 1, 0.0, 2.0, 0.0, math.nan,
                                             420_001_000, -700_002_000, -15.0, 0)
    it = item_from_message(msg)
    assert it[:3] == (3, REL, 16) and (it.x, it.y, it.z) == (420_001_000, -700_002_000, -15.0)
    assert check_item(it) == (M.MAV_MISSION_ACCEPTED, "")


OK = M.MAV_MISSION_ACCEPTED
WP = M.MAV_CMD_NAV_WAYPOINT


@pytest.mark.parametrize("it", [
    item(frame=TERRAIN, z=5.0),
    item(frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT, z=ALT_MIN_M),
    item(frame=TERRAIN, z=ALT_MAX_M),
    item(frame=REL, z=-10.0),
    item(frame=M.MAV_FRAME_GLOBAL_INT, z=0.0),
    item(frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT, z=-MAX_DEPTH_M),
    item(frame=M.MAV_FRAME_GLOBAL, z=-50.0),
    item(p2=2.5, p3=4.0, p4=90.0),  # acceptance radius; pass radius and yaw ignored
    item(x=-900_000_000, y=1_800_000_000),
    item(x=900_000_000, y=-1_800_000_000),
    speed(1, 1.5), speed(1, 2.5, 1.0), speed(1, 0.1), speed(1, -1.0), speed(1, -2.0),
    item(command=M.MAV_CMD_DO_CHANGE_SPEED, frame=REL, p1=0.0, p2=1.0),
    loiter(1, 0.0), loiter(1, 3600.0), loiter(1, 60.0, 10.0, 20.0),
    item(command=M.MAV_CMD_NAV_LOITER_TIME, frame=TERRAIN, p1=30.0, z=math.nan),
    rtl(1), item(command=M.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=REL, z=math.nan),
    land(1), land(1, 50.0, 60.0),
])
def test_check_item_accepts(it: MissionItem) -> None:
    assert check_item(it) == (OK, "")


@pytest.mark.parametrize("it, result, words", [
    # mission type
    (item(mission_type=M.MAV_MISSION_TYPE_FENCE), M.MAV_MISSION_INVALID, "mission_type 1"),
    (item(mission_type=M.MAV_MISSION_TYPE_RALLY), M.MAV_MISSION_INVALID, "MISSION"),
    # commands
    (item(command=M.MAV_CMD_NAV_TAKEOFF), M.MAV_MISSION_UNSUPPORTED,
     "command 22 is not supported"),
    (item(command=M.MAV_CMD_DO_JUMP, frame=M.MAV_FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED,
     "command 177 is not supported"),
    (item(command=31999), M.MAV_MISSION_UNSUPPORTED, "command 31999 is not supported"),
    (item(command=16.0), M.MAV_MISSION_UNSUPPORTED, "command 16.0"),
    # frames
    (item(frame=M.MAV_FRAME_LOCAL_NED), M.MAV_MISSION_UNSUPPORTED_FRAME,
     "frame 1 (MAV_FRAME_LOCAL_NED) is not allowed for command 16 (MAV_CMD_NAV_WAYPOINT)"),
    (item(frame=M.MAV_FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED_FRAME, "frame 2"),
    (item(frame=99), M.MAV_MISSION_UNSUPPORTED_FRAME, "frame 99 is not allowed"),
    (item(command=M.MAV_CMD_DO_CHANGE_SPEED, frame=M.MAV_FRAME_BODY_FRD, p2=1.0),
     M.MAV_MISSION_UNSUPPORTED_FRAME, "MAV_FRAME_BODY_FRD"),
    (item(command=M.MAV_CMD_NAV_LOITER_TIME, frame=M.MAV_FRAME_MISSION, p1=5.0),
     M.MAV_MISSION_UNSUPPORTED_FRAME, "MAV_CMD_NAV_LOITER_TIME"),
    (item(command=M.MAV_CMD_NAV_LAND, frame=M.MAV_FRAME_LOCAL_ENU),
     M.MAV_MISSION_UNSUPPORTED_FRAME, "MAV_CMD_NAV_LAND"),
    (item(command=M.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=M.MAV_FRAME_LOCAL_NED),
     M.MAV_MISSION_UNSUPPORTED_FRAME, "MAV_CMD_NAV_RETURN_TO_LAUNCH"),
    # NAV_WAYPOINT: hold time, acceptance radius
    (item(p1=5.0), M.MAV_MISSION_INVALID_PARAM1, "hold time param1 = 5.0 s: must be 0"),
    (item(p1=math.nan), M.MAV_MISSION_INVALID_PARAM1, "hold time param1 = nan"),
    (item(p2=-1.0), M.MAV_MISSION_INVALID_PARAM2, "acceptance radius param2 = -1.0 m"),
    (item(p2=math.inf), M.MAV_MISSION_INVALID_PARAM2, "acceptance radius param2 = inf"),
    # latitude, longitude
    (item(x=900_000_001), M.MAV_MISSION_INVALID_PARAM5_X, "latitude x = 900000001 degE7"),
    (item(x=-900_000_001), M.MAV_MISSION_INVALID_PARAM5_X, "latitude"),
    (item(x=math.nan), M.MAV_MISSION_INVALID_PARAM5_X, "latitude x = nan"),
    (item(y=1_800_000_001), M.MAV_MISSION_INVALID_PARAM6_Y, "longitude y = 1800000001"),
    (item(y=-math.inf), M.MAV_MISSION_INVALID_PARAM6_Y, "longitude y = -inf"),
    # z: above the seabed in the terrain frames, below the surface in the others
    (item(frame=TERRAIN, z=ALT_MIN_M - 0.01), M.MAV_MISSION_INVALID_PARAM7, "SB_ALT_M"),
    (item(frame=TERRAIN, z=ALT_MAX_M + 0.01), M.MAV_MISSION_INVALID_PARAM7,
     "altitude above the seabed z = 50.01 m is not in [1, 50]"),
    (item(frame=TERRAIN, z=-5.0), M.MAV_MISSION_INVALID_PARAM7, "above the seabed"),
    (item(frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT, z=math.nan), M.MAV_MISSION_INVALID_PARAM7,
     "z = nan"),
    (item(frame=REL, z=1.0), M.MAV_MISSION_INVALID_PARAM7, "below the surface: negative"),
    (item(frame=M.MAV_FRAME_GLOBAL, z=-MAX_DEPTH_M - 0.5), M.MAV_MISSION_INVALID_PARAM7,
     "at most 100 m deep"),
    (item(frame=REL, z=-math.inf), M.MAV_MISSION_INVALID_PARAM7, "z = -inf"),
    # DO_CHANGE_SPEED
    (speed(1, 0.0), M.MAV_MISSION_INVALID_PARAM2, "speed param2 = 0.0 m/s is not in (0, 2.5]"),
    (speed(1, 2.6), M.MAV_MISSION_INVALID_PARAM2, "speed param2 = 2.6"),
    (speed(1, -0.5), M.MAV_MISSION_INVALID_PARAM2, "-1: no change"),
    (speed(1, math.nan), M.MAV_MISSION_INVALID_PARAM2, "nan"),
    (speed(1, 1.0, 2.0), M.MAV_MISSION_INVALID_PARAM1, "speed type param1 = 2.0"),
    (speed(1, 1.0, math.nan), M.MAV_MISSION_INVALID_PARAM1, "speed type param1 = nan"),
    # NAV_LOITER_TIME
    (loiter(1, -1.0), M.MAV_MISSION_INVALID_PARAM1, "param1 = -1.0 s is not in [0, 3600]"),
    (loiter(1, 3600.5), M.MAV_MISSION_INVALID_PARAM1, "3600.5"),
    (loiter(1, math.inf), M.MAV_MISSION_INVALID_PARAM1, "inf"),
    (item(command=M.MAV_CMD_NAV_LOITER_TIME, p1=10.0, x=950_000_000, y=5),
     M.MAV_MISSION_INVALID_PARAM5_X, "latitude"),
    # NAV_LAND at a position of its own
    (item(command=M.MAV_CMD_NAV_LAND, x=5, y=1_900_000_000), M.MAV_MISSION_INVALID_PARAM6_Y,
     "longitude"),
    # not an item at all
    ((1, 2, 3), M.MAV_MISSION_INVALID, "not a mission item"),
])
def test_check_item_refuses_with_the_exact_result(it, result: int, words: str) -> None:
    r, why = check_item(it)
    assert r == result, (M.enums["MAV_MISSION_RESULT"][r].name, why)
    assert words in why and "\n" not in why


def test_the_local_mavlink_constants_are_pymavlinks() -> None:
    """mission.py is pure (no pymavlink): each of its MAVLink numbers, and each name in its
    message tables, is pymavlink's (common.xml) of the same name."""
    prefixes = ("MAV_MISSION_", "MAV_CMD_", "MAV_FRAME_", "SPEED_TYPE_")
    local = {k: v for k, v in vars(mission).items() if k.startswith(prefixes)}
    assert len(local) >= 30, sorted(local)
    for name, value in local.items():
        assert value == getattr(M, name), name
    for table, enum in ((mission._RESULT_NAMES, "MAV_MISSION_RESULT"),
                        (mission._COMMAND_NAMES, "MAV_CMD"), (mission._FRAME_NAMES, "MAV_FRAME")):
        for value, name in table.items():
            assert M.enums[enum][value].name == name and getattr(M, name) == value, name
    assert set(mission._COMMAND_NAMES) == set(SUPPORTED_COMMANDS)
    assert SUPPORTED_COMMANDS == tuple(sorted(mission.COMMAND_FRAMES))
    assert set(mission._RESULT_NAMES) >= {mission.MAV_MISSION_ACCEPTED,
                                          mission.MAV_MISSION_INVALID_SEQUENCE}


def test_the_altitude_bounds_are_sb_alt_m_s() -> None:
    row = PARAM_TABLE["SB_ALT_M"]
    assert (ALT_MIN_M, ALT_MAX_M) == (row.min, row.max)


def test_check_home() -> None:
    assert check_home(home()) == (OK, "")
    assert check_home(item(0, frame=TERRAIN, z=-999.0)) == (OK, "")  # z not used
    assert check_home(item(0, command=M.MAV_CMD_NAV_LAND))[0] == M.MAV_MISSION_INVALID
    assert check_home(item(0, frame=M.MAV_FRAME_MISSION))[0] == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert check_home(item(0, x=math.nan))[0] == M.MAV_MISSION_INVALID_PARAM5_X
    assert check_home(item(0, y=-1_800_000_001))[0] == M.MAV_MISSION_INVALID_PARAM6_Y
    assert check_home(item(0, mission_type=2))[0] == M.MAV_MISSION_INVALID
    assert check_home(None)[0] == M.MAV_MISSION_INVALID


# --- whole missions ---------------------------------------------------------------------------

def test_check_mission_accepts_the_survey() -> None:
    assert check_mission(survey_items()) == (OK, "", -1)
    assert check_mission(tuple(survey_items())) == (OK, "", -1)


def _renumber(its: list[MissionItem]) -> list[MissionItem]:
    return [it._replace(seq=i) for i, it in enumerate(its)]


@pytest.mark.parametrize("mutate, result, index, words", [
    (lambda its: its[:3] + [its[3]._replace(seq=7)] + its[4:], M.MAV_MISSION_INVALID_SEQUENCE,
     3, "item 3: seq 7, expected 3"),
    (lambda its: its[:4] + [its[4]._replace(seq=2)] + its[5:], M.MAV_MISSION_INVALID_SEQUENCE,
     4, "item 4: seq 2 is a duplicate"),
    (lambda its: its[:2] + its[3:], M.MAV_MISSION_INVALID_SEQUENCE, 2, "seq 3, expected 2"),
    (lambda its: [its[0]._replace(seq=1)] + its[1:], M.MAV_MISSION_INVALID_SEQUENCE, 0,
     "seq 1, expected 0"),
    (lambda its: its[:1] + [its[1]._replace(seq=1.0)] + its[2:],
     M.MAV_MISSION_INVALID_SEQUENCE, 1, "not an integer"),
    (lambda its: _renumber(its + [wp(0, 5.0, 5.0, -5.0)] * (MAX_ITEMS - len(its) + 1)),
     M.MAV_MISSION_NO_SPACE, MAX_ITEMS, "101 items: at most 100"),
    (lambda its: its[:5] + [its[5]._replace(z=math.nan)] + its[6:],
     M.MAV_MISSION_INVALID_PARAM7, 5, "item 5: altitude above the seabed z = nan"),
    (lambda its: its[:6] + [its[6]._replace(command=M.MAV_CMD_NAV_LOITER_TURNS)] + its[7:],
     M.MAV_MISSION_UNSUPPORTED, 6, "item 6: command 18 is not supported"),
    (lambda its: its[:7] + [its[7]._replace(frame=M.MAV_FRAME_LOCAL_NED)] + its[8:],
     M.MAV_MISSION_UNSUPPORTED_FRAME, 7, "item 7: frame 1"),
    (lambda its: [its[0]._replace(command=M.MAV_CMD_NAV_LAND)] + its[1:],
     M.MAV_MISSION_INVALID, 0, "home (seq 0)"),
    (lambda its: its + [wp(11, 0.0, 80.0, 5.0, TERRAIN)], M.MAV_MISSION_INVALID, 11,
     "item 11 follows the mission's end (item 10, command 21 (MAV_CMD_NAV_LAND))"),
    (lambda its: [its[0], rtl(1), wp(2, 0.0, 0.0, -5.0)], M.MAV_MISSION_INVALID, 2,
     "never flown"),
    (lambda its: [its[0], speed(1, 1.0), land(2)], M.MAV_MISSION_INVALID, -1,
     "no NAV_WAYPOINT after home"),
    (lambda its: [], M.MAV_MISSION_INVALID, -1, "empty mission"),
    (lambda its: its[:1], M.MAV_MISSION_INVALID, -1, "no NAV_WAYPOINT"),
    (lambda its: its[:3] + [its[3]._replace(mission_type=1)] + its[4:], M.MAV_MISSION_INVALID,
     3, "mission_type 1"),
])
def test_check_mission_refuses(mutate, result: int, index: int, words: str) -> None:
    r, why, i = check_mission(mutate(survey_items()))
    assert (r, i) == (result, index), (M.enums["MAV_MISSION_RESULT"][r].name, why)
    assert words in why and "\n" not in why


def test_check_mission_takes_exactly_max_items() -> None:
    its = _renumber(survey_items()[:-1] + [wp(0, 5.0 * k, 90.0, 6.0, TERRAIN)
                                           for k in range(MAX_ITEMS - 10)])
    assert len(its) == MAX_ITEMS and check_mission(its) == (OK, "", -1)
    assert check_mission(None) == (M.MAV_MISSION_INVALID, "None is not a list of items", -1)


# --- the plan ---------------------------------------------------------------------------------

def test_the_survey_plan_legs_modes_altitudes_speeds_and_the_end() -> None:
    plan = build_plan(survey_items(), to_ned, 8.0, 1.2)
    p = plan.path
    assert isinstance(p, WaypointPath) and len(p.waypoints) == 8 and len(p.segments) == 13
    # the vertices: the 8 waypoints (home and the vehicle's start are not), to the degE7's cm
    assert plan.seqs == tuple(range(2, 10))
    for got, want in zip(plan.positions, SURVEY_NE, strict=True):
        assert got == pytest.approx(want, abs=0.02)
    assert plan.positions == p.waypoints and plan.acceptance_m == (3.0,) * 8
    assert plan.home_ned == pytest.approx((0.0, 0.0), abs=0.02)
    # each leg: the altitude of its END waypoint, the speed set before the first waypoint
    assert len(plan.legs) == 7
    for k, lg in enumerate(plan.legs):
        assert lg == Leg(3 + k, "altitude", SURVEY_ALT[k + 1], 1.5, 0, p.s_wp[k], p.s_wp[k + 1])
    assert plan.approach == Leg(2, "altitude", 5.0, 1.5, 0, -math.inf, 0.0)
    assert plan.terminal == "land" and plan.terminal_seq == 10 and plan.loiters == ()
    # following the seabed: the path's depth profile is unused (one constant depth)
    assert isinstance(p.vertical(), DepthProfile)


def test_item_at_and_reached_on_the_survey() -> None:
    plan = build_plan(survey_items(), to_ned, 8.0, 1.2)
    s_wp = plan.path.s_wp
    assert plan.item_at(-50.0) == 2 and plan.item_at(0.0) == 2
    for k, s in enumerate(s_wp):
        # at a waypoint's s_wp: still that waypoint; just beyond it: the next item
        assert plan.item_at(s) == 2 + k
        assert plan.item_at(s + 1e-6) == (3 + k if k < 7 else 10)
        assert plan.leg_at(s + 1e-6) == plan.legs[min(k, 6)]
    assert plan.item_at(plan.path.length + 100.0) == 10
    assert plan.leg_at(-1.0) == plan.approach
    # reached: every waypoint once, in order, however s is cut up
    assert plan.reached(-1.0, plan.path.length + 1.0) == list(range(2, 10))
    cuts = np.linspace(-1.0, plan.path.length + 1.0, 777)
    got = [q for a, b in zip(cuts[:-1], cuts[1:], strict=True) for q in plan.reached(a, b)]
    assert got == list(range(2, 10))
    assert plan.reached(s_wp[3], s_wp[3]) == [] and plan.reached(s_wp[3] + 1, s_wp[3] - 1) == []
    assert plan.reached(s_wp[3] - 1e-9, s_wp[3] + 1e-9) == [5]
    with pytest.raises(ValueError, match="not finite"):
        plan.item_at(math.nan)
    # the acceptance radius: the caller's, with the vertex positions
    n, e = plan.positions[1]
    assert plan.within_radius(3, n + 2.0, e - 2.0, 3.0)
    assert not plan.within_radius(3, n + 2.5, e - 2.5, 3.0)
    with pytest.raises(ValueError, match="item 10 has no position"):
        plan.within_radius(10, 0.0, 0.0, 3.0)
    with pytest.raises(ValueError, match="radius"):
        plan.within_radius(3, 0.0, 0.0, -1.0)


def test_do_change_speed_applies_from_the_next_leg_on() -> None:
    its = [home(), wp(1, 0.0, 0.0, -10.0), speed(2, 2.0), wp(3, 100.0, 0.0, -10.0),
           wp(4, 200.0, 0.0, -10.0), speed(5, 1.0, 1.0), wp(6, 300.0, 0.0, -10.0),
           speed(7, -2.0, 1.0), wp(8, 400.0, 0.0, -10.0), speed(9, -1.0, 1.0),
           wp(10, 500.0, 0.0, -10.0)]
    plan = build_plan(its, to_ned, 10.0, 1.25)
    # -2: back to the default (through the water); -1: no change at all
    assert plan.approach.speed_m_s == 1.25 and plan.approach.speed_type == 0
    assert [(lg.seq, lg.speed_m_s, lg.speed_type) for lg in plan.legs] == [
        (3, 2.0, 0), (4, 2.0, 0), (6, 1.0, 1), (8, 1.25, 0), (10, 1.25, 0)]
    # a mission ending on a waypoint: "end", holding the last leg beyond it
    assert plan.terminal == "end" and plan.terminal_seq == 10
    assert plan.leg_at(plan.path.length + 10.0) == plan.legs[-1]
    assert plan.item_at(plan.path.length + 10.0) == 10


def test_depth_and_altitude_legs_and_the_path_depths() -> None:
    its = [home(), wp(1, 0.0, 0.0, -10.0), wp(2, 100.0, 0.0, -10.0),
           wp(3, 200.0, 0.0, 5.0, TERRAIN), wp(4, 300.0, 0.0, -20.0),
           wp(5, 400.0, 0.0, -20.0, M.MAV_FRAME_GLOBAL), rtl(6)]
    plan = build_plan(its, to_ned, 10.0, 1.25)
    assert [(lg.mode, lg.value_m) for lg in plan.legs] == [
        ("depth", 10.0), ("altitude", 5.0), ("depth", 20.0), ("depth", 20.0)]
    assert (plan.approach.mode, plan.approach.value_m) == ("depth", 10.0)
    # the altitude leg's path depth: the depth leg's before it (unused: the seabed path)
    p = plan.path
    assert p.leg_depths == (10.0, 10.0, 20.0, 20.0) and p.approach_depth_m == 10.0
    assert isinstance(p.vertical(), LegDepths)
    # at each waypoint the depth its item asked for; the change blended early in leg 2
    assert p.depth(p.s_wp[1])[0] == 10.0 and p.depth(p.s_wp[2])[0] == 10.0
    assert p.depth(p.s_wp[3])[0] == 20.0
    assert 10.0 < p.depth(p.s_wp[2] + 20.0)[0] < 20.0
    assert plan.terminal == "rtl" and plan.terminal_seq == 6
    # a depth of 0 (at the surface) is 0, not -0
    plan0 = build_plan([home(), wp(1, 0.0, 0.0, 0.0), wp(2, 100.0, 0.0, 0.0)], to_ned, 10.0, 1.0)
    assert math.copysign(1.0, plan0.legs[0].value_m) == 1.0


def test_loiters_and_a_located_land() -> None:
    its = [home(), wp(1, 0.0, 0.0, -10.0), wp(2, 100.0, 0.0, -10.0), loiter(3, 30.0),
           loiter(4, 45.0, 150.0, 30.0), wp(5, 200.0, 0.0, -12.0, radius=1.5),
           loiter(6, 10.0, 200.0, 0.0), land(7, 300.0, 10.0)]
    plan = build_plan(its, to_ned, 10.0, 1.25)
    # "here" (0, 0) at the waypoint before; a located loiter is flown to first (a vertex, on
    # the depth in force); one at the waypoint before's position is at that waypoint
    assert plan.seqs == (1, 2, 4, 5, 7)
    p = plan.path
    s_wp, spans = p.s_wp, p.loop_spans
    # flown: ceil(t v / (2 pi R)) full circles at 1.25 m/s on R = 10 m, from where the path
    # leaves the vertex (the fillet's end), each one segment of laps 2 pi R
    lap = 2.0 * math.pi * 10.0
    laps = [math.ceil(t * 1.25 / lap) for t in (30.0, 45.0, 10.0)]
    assert laps == [1, 1, 1] and p.loops == ((1, 1), (2, 1), (3, 1))
    assert plan.loiters == tuple(Loiter(q, a, t, n, n * lap) for q, t, n, (a, _) in
                                 zip((3, 4, 6), (30.0, 45.0, 10.0), laps, spans, strict=True))
    for lo, k in zip(plan.loiters, (1, 2, 3), strict=True):
        assert s_wp[k] < lo.s < s_wp[k + 1] and lo.length_m == pytest.approx(lap)
    assert [(lg.seq, lg.mode, lg.value_m) for lg in plan.legs] == [
        (2, "depth", 10.0), (4, "depth", 10.0), (5, "depth", 12.0), (7, "depth", 12.0)]
    # a leg begins where the loops at its first vertex end (they are flown on the leg before)
    assert [lg.s0 for lg in plan.legs] == [0.0, spans[0][1], spans[1][1], spans[2][1]]
    assert plan.acceptance_m == (0.0, 0.0, 0.0, 1.5, 0.0)
    assert plan.terminal == "land" and plan.terminal_seq == 7
    # a loiter is reached when its circles end; a located one (4) not before (ArduPilot's)
    assert plan.reached(-1.0, plan.path.length + 1.0) == [1, 2, 3, 4, 5, 6, 7]
    assert plan.marks == ((0.0, 1), (s_wp[1], 2), (spans[0][1], 3), (spans[1][1], 4),
                          (s_wp[3], 5), (spans[2][1], 6), (s_wp[4], 7))
    assert plan.item_at(s_wp[2]) == 4 and plan.item_at(spans[1][0] + 30.0) == 4
    assert plan.item_at(spans[1][1] + 1e-6) == 5
    # a land "here" is not a vertex
    plan2 = build_plan(its[:6] + [land(6)], to_ned, 10.0, 1.25)
    assert plan2.seqs == (1, 2, 4, 5) and plan2.terminal_seq == 6


@pytest.mark.parametrize("its, words", [
    ([home()], "mission refused (MAV_MISSION_INVALID): no NAV_WAYPOINT"),
    ([home(), wp(1, 0.0, 0.0, 3.0)], "(MAV_MISSION_INVALID_PARAM7): item 1"),
    ([home(), wp(1, 0.0, 0.0, -5.0)], "item 1: 1 waypoint(s): a path needs at least 2"),
    ([home(), wp(1, 0.0, 0.0, -5.0), wp(2, 50.0, 0.0, -5.0), wp(3, 50.0, 0.0, -5.0)],
     "item 3: waypoint 2 coincides with waypoint 1"),
    ([home(), wp(1, 0.0, 0.0, -5.0), wp(2, 50.0, 0.0, -5.0), wp(3, 50.0, 10.0, -5.0),
      wp(4, 0.0, 10.0, -5.0)], "item 3: waypoint 2: leg 1 (waypoints 1 to 2) is"),
    ([home(), wp(1, 0.0, 0.0, -5.0), wp(2, 100.0, 0.0, -5.0), wp(3, 0.0, 5.0, -5.0)],
     "item 2: waypoint 1: a turn of 177.1 deg is sharper than 150 deg"),
    ([home(), wp(1, 0.0, 0.0, -5.0), wp(2, 100.0, 0.0, -5.0), wp(3, 200.0, 0.0, -60.0)],
     "item 2: waypoint 1: the depth change 5 -> 60 m"),
    ([home(), loiter(1, 10.0, 5.0, 5.0), wp(2, 100.0, 0.0, -5.0)],
     "item 1: command 19 (MAV_CMD_NAV_LOITER_TIME) before the first NAV_WAYPOINT"),
])
def test_build_plan_refuses_with_the_item_seq(its, words: str) -> None:
    with pytest.raises(MissionError) as ei:
        build_plan(its, to_ned, 10.0, 1.25)
    assert words in str(ei.value) and "\n" not in str(ei.value)


def test_build_plan_refuses_bad_arguments() -> None:
    its = [home(), wp(1, 0.0, 0.0, -5.0), wp(2, 100.0, 0.0, -5.0)]
    with pytest.raises(MissionError, match=r"^default speed 0.0 m/s is not in \(0, 2.5\]"):
        build_plan(its, to_ned, 10.0, 0.0)
    with pytest.raises(MissionError, match=r"^mission: turn radius = 0.1"):
        build_plan(its, to_ned, 0.1, 1.0)
    with pytest.raises(MissionError, match=r"^item 0: its position converts to \(nan"):
        build_plan(its, lambda lat, lon: (math.nan, 0.0), 10.0, 1.0)

    def boom(lat: float, lon: float) -> tuple[float, float]:
        raise ValueError("outside the projection")

    with pytest.raises(MissionError, match="item 0: its position could not be converted: "
                       "outside the projection"):
        build_plan(its, boom, 10.0, 1.0)


# --- flown ------------------------------------------------------------------------------------

def test_a_short_mission_is_flown_through_its_waypoints() -> None:
    """Home + 3 waypoints at 15 m: the 3-D closed loop (core3d, unchanged) flies the plan's
    path from 15 m behind and 4 m beside its first waypoint; it passes within 2 m of each
    waypoint (the 31 deg corner's fillet at R = 15 m lies 0.8 m inside it), holds the depth,
    and the waypoints are reached in order along its virtual target's s."""
    from autopilot.record3 import LOG3_COLUMNS
    from sim_plant.closed_loop3 import RunSpec3, run3

    its = [home(), wp(1, 0.0, 0.0, -15.0), wp(2, 60.0, 0.0, -15.0), wp(3, 110.0, 30.0, -15.0)]
    plan = build_plan(its, to_ned, 15.0, 1.25)
    assert plan.path.vertical() == DepthProfile(15.0, 0.0)
    res = run3(RunSpec3(path=plan.path, initial=(-15.0, 4.0, 12.0, 0.0, 0.0),
                        duration_s=(plan.path.length + 25.0) / 1.25))
    col = {c: i for i, c in enumerate(LOG3_COLUMNS)}
    d = res.data
    x, y, z, t, s_h = (d[:, col[c]] for c in ("x", "y", "z", "t", "s_h"))
    for n, e in plan.positions:
        assert np.min(np.hypot(x - n, y - e)) < 2.0, (n, e)
    assert np.max(np.abs(z[t > 30.0] - 15.0)) < 0.3
    assert res.summary["failsafe_events"] == []
    got = [q for a, b in zip(s_h[:-1], s_h[1:], strict=True) for q in plan.reached(a, b)]
    assert got == [1, 2, 3]
    assert plan.item_at(s_h[-1]) == 3  # "end": the last waypoint, held beyond
