"""The mission plan flown (issue 25, autopilot.mission_flight): per-leg altitudes above the seabed
(``MissionFlight.altitudes``), NAV_LOITER_TIME flown as full circles, a mission resumed at an item
from the vehicle's position, and GUIDED's path to one target. Checked on the geometry (C1 joints,
s_wp, the circles' length and their return to their start point and course, item_at / reached)
and, for the loiter, the resume and GUIDED, on a short in-process flight (what the vehicle
does: its closest approaches, its heading's laps)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.geodetic import degE7, make_origin, ned_to_geodetic
from autopilot.mission import START_SEQ, Leg, MissionError, MissionItem
from autopilot.mission_flight import (
    DEFAULT_SPEED_M_S,
    GUIDED_HERE_M,
    guided_flight,
    mission_flight,
    mission_report,
)
from autopilot.params import Params
from autopilot.path_waypoints import WaypointPath
from autopilot.record3 import LOG3_COLUMNS
from tests.support.paths import joints as _joints

ORG = make_origin(59.0, 10.5)
TERRAIN, REL = 11, 6
COL = {c: i for i, c in enumerate(LOG3_COLUMNS)}
P = Params({})


def ll(n: float, e: float) -> tuple[int, int]:
    """(n, e) [m] at ORG -> (lat, lon) [degE7]."""
    la, lo, _ = ned_to_geodetic(ORG, n, e, 0.0)
    return degE7(la), degE7(lo)


def wp(seq: int, n: float, e: float, z: float, frame: int = REL, radius: float = 0.0
       ) -> MissionItem:
    x, y = ll(n, e)
    return MissionItem(seq, frame, 16, 0, 1, 0.0, radius, 0.0, math.nan, x, y, z, 0)


def home() -> MissionItem:
    x, y = ll(0.0, 0.0)
    return MissionItem(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, x, y, 0.0, 0)


def loiter(seq: int, t: float, frame: int = REL) -> MissionItem:
    """NAV_LOITER_TIME "here" (x = y = 0: at the waypoint before) for t [s]."""
    return MissionItem(seq, frame, 19, 0, 1, t, 0.0, 0.0, math.nan, 0, 0, 0.0, 0)


def speed(seq: int, v: float) -> MissionItem:
    return MissionItem(seq, 2, 178, 0, 1, 0.0, v, -1.0, 0.0, 0, 0, 0.0, 0)


def joints(path: WaypointPath) -> float:
    """The largest jump of (x, y, x', y') over the joints of the path's segments."""
    return _joints(path)


def at(path: WaypointPath, s: float) -> tuple[float, float, float]:
    """(x, y, course) of the path at s."""
    d = path.horizontal().derivs(s)
    return d[0], d[1], math.atan2(d[3], d[2])


def marks_seen(plan, s_lo: float, s_hi: float, n: int = 997) -> list[int]:
    cuts = np.linspace(s_lo, s_hi, n)
    return [q for a, b in zip(cuts[:-1], cuts[1:], strict=True) for q in plan.reached(a, b)]


# --- per-leg altitudes ------------------------------------------------------------------------

def test_legs_at_different_altitudes_are_flown_from_each_leg_start() -> None:
    its = [home(), wp(1, 0, 0, 5.0, TERRAIN), wp(2, 100, 0, 5.0, TERRAIN),
           wp(3, 100, 30, 8.0, TERRAIN), wp(4, 0, 30, 8.0, TERRAIN), loiter(5, 30.0, TERRAIN),
           wp(6, 0, 60, 4.0, TERRAIN)]
    mf = mission_flight(its, ORG, P)
    legs = mf.plan.legs
    assert [(lg.seq, lg.value_m) for lg in legs] == [(2, 5.0), (3, 8.0), (4, 8.0), (6, 4.0)]
    # ArduPilot's rule: the item flown to sets the altitude, from the leg's start on; the
    # loiter's circles (at item 4) are flown at 8 m, the leg to item 6 begins after them
    lo = mf.plan.loiters[0]
    assert legs[3].s0 == lo.s + lo.length_m > mf.path.s_wp[3]
    assert mf.altitudes == ((-math.inf, 5.0), (legs[1].s0, 8.0), (legs[3].s0, 4.0))
    assert mf.altitudes[1][0] == mf.path.s_wp[1]
    assert mf.altitude_m == 5.0  # the approach's
    assert [a for a, _ in mf.altitudes] == sorted(a for a, _ in mf.altitudes)
    # one altitude: one entry; a depth mission: none
    flat = mission_flight([home(), wp(1, 0, 0, 6.0, TERRAIN), wp(2, 100, 0, 6.0, TERRAIN)],
                          ORG, P)
    assert flat.altitudes == ((-math.inf, 6.0),) and flat.altitude_m == 6.0
    deep = mission_flight([home(), wp(1, 0, 0, -10.0), wp(2, 100, 0, -12.0)], ORG, P)
    assert deep.altitudes == () and deep.altitude_m is None
    # the approach's altitude differs from the first leg's: the change at the first waypoint
    up = mission_flight([home(), wp(1, 0, 0, 5.0, TERRAIN), wp(2, 100, 0, 7.0, TERRAIN)],
                        ORG, P)
    assert up.altitudes == ((-math.inf, 5.0), (0.0, 7.0))
    # altitude and depth legs mixed: refused in one line
    with pytest.raises(MissionError) as ei:
        mission_flight([home(), wp(1, 0, 0, 5.0, TERRAIN), wp(2, 100, 0, -10.0)], ORG, P)
    assert "mixes altitude-above-seabed and depth legs" in str(ei.value)
    assert "\n" not in str(ei.value)


def _rows(mf, alt_of) -> np.ndarray:
    """Log rows along the path (x, y on it, s_h = s) with alt_true = alt_of(s)."""
    s = np.linspace(0.0, mf.path.length, 2001)
    hp = mf.path.horizontal()
    d = np.full((len(s), len(LOG3_COLUMNS)), np.nan)
    d[:, COL["t"]] = s / 1.5
    d[:, COL["s_h"]] = s
    xy = np.array([hp.derivs(v)[:2] for v in s])
    d[:, COL["x"]], d[:, COL["y"]] = xy[:, 0], xy[:, 1]
    d[:, COL["alt_true"]] = [alt_of(v) for v in s]
    return d


def test_the_report_takes_each_leg_s_own_altitude() -> None:
    its = [home(), wp(1, 0, 0, 5.0, TERRAIN), wp(2, 100, 0, 5.0, TERRAIN),
           wp(3, 100, 30, 8.0, TERRAIN), wp(4, 0, 30, 4.0, TERRAIN)]
    mf = mission_flight(its, ORG, P)
    # a vehicle 0.1 m above each leg's own altitude
    rows = _rows(mf, lambda s: mf.plan.leg_at(s).value_m + 0.1)
    for setpoint in (None, 5.0):  # a single set-point does not replace the legs' own
        rep = mission_report(mf, rows, LOG3_COLUMNS, 5.0, setpoint)
        assert [lg["value_m"] for lg in rep["legs"]] == [5.0, 8.0, 4.0]
        for lg in rep["legs"]:
            assert lg["altitude_error_rms_m"] == pytest.approx(0.1, abs=1e-9), lg
            assert lg["altitude_error_max_m"] == pytest.approx(0.1, abs=1e-9)
        assert rep["waypoints_reached"] == 4
    # a depth mission over a seabed at one set-point: that set-point (None: no figure)
    deep = mission_flight([home(), wp(1, 0, 0, -10.0), wp(2, 100, 0, -10.0)], ORG, P)
    rows = _rows(deep, lambda s: 6.5)
    rep = mission_report(deep, rows, LOG3_COLUMNS, 5.0, 6.0)
    assert rep["legs"][0]["altitude_error_rms_m"] == pytest.approx(0.5)
    assert "altitude_error_rms_m" not in mission_report(deep, rows, LOG3_COLUMNS, 5.0,
                                                        None)["legs"][0]


# --- NAV_LOITER_TIME flown --------------------------------------------------------------------

LOITER_ITEMS = [home(), wp(1, 0, 0, -10.0), wp(2, 40, 0, -10.0), loiter(3, 40.0),
                wp(4, 40, 40, -10.0)]
LOITER_PARAMS = Params({"MIS_TURN_R_M": 6.0})


def test_a_loiter_is_full_circles_then_the_path_goes_on_as_before() -> None:
    mf = mission_flight(LOITER_ITEMS, ORG, LOITER_PARAMS)
    bare = mission_flight(LOITER_ITEMS[:3] + [LOITER_ITEMS[4]._replace(seq=3)], ORG,
                          LOITER_PARAMS)
    p, path, R = mf.plan, mf.path, mf.path.radius_m
    assert R == 6.0 and not any("LOITER" in n for n in mf.notes)  # no "not flown" note
    (lo,) = p.loiters
    # n = ceil(t v / (2 pi R)) laps at the default speed: 40 s at 1.5 m/s on 6 m: 2 laps
    n = math.ceil(40.0 * DEFAULT_SPEED_M_S / (2.0 * math.pi * R))
    assert (lo.seq, lo.laps, n) == (3, 2, 2)
    assert lo.length_m == pytest.approx(n * 2.0 * math.pi * R)
    # one arc segment, C1 everywhere, from the fillet's end at item 2 on the next leg's
    # course, back to that point and course; starboard (no corner after it)
    loops = [sg for sg in path.segments if sg.kind == 1 and sg.length > 2.0 * math.pi * R - 1]
    assert len(loops) == 1 and loops[0].s0 == lo.s and loops[0].turn == 1.0
    assert len(path.segments) == len(bare.path.segments) + 1 and joints(path) < 1e-9
    x0, y0, c0 = at(path, lo.s)
    fillet_end = bare.path.horizontal().derivs(bare.path.segments[1].s0
                                               + bare.path.segments[1].length)
    assert (x0, y0) == pytest.approx(fillet_end[:2], abs=1e-9)
    assert c0 == pytest.approx(math.pi / 2, abs=1e-3)  # east: the leg to item 4
    x1, y1, c1 = at(path, lo.s + lo.length_m)
    assert (x1, y1, c1) == pytest.approx((x0, y0, c0), abs=1e-9)
    # the path after the circles is the path before, moved on by their length
    assert path.s_wp[:2] == bare.path.s_wp[:2]
    assert path.s_wp[2] == pytest.approx(bare.path.s_wp[2] + lo.length_m, abs=1e-9)
    assert path.length == pytest.approx(bare.path.length + lo.length_m, abs=1e-9)
    for f in (0.2, 0.5, 0.9):
        sb = bare.path.s_wp[1] + f * (bare.path.length - bare.path.s_wp[1])
        if sb > lo.s:
            assert at(path, sb + lo.length_m) == pytest.approx(at(bare.path, sb), abs=1e-9)
    # item 2 is reached at its s_wp; the loiter (3) is current during its circles and reached
    # when they end; then item 4
    assert p.item_at(path.s_wp[1]) == 2 and p.item_at(path.s_wp[1] + 1e-6) == 3
    assert p.item_at(lo.s + 0.5 * lo.length_m) == 3
    assert p.item_at(lo.s + lo.length_m) == 3 and p.item_at(lo.s + lo.length_m + 1e-6) == 4
    assert marks_seen(p, -5.0, path.length + 5.0) == [1, 2, 3, 4]
    # during the circles: the leg to item 2 and its vertical mode (depth 10 m held)
    assert p.leg_at(lo.s + 1.0).seq == 2 and path.depth(lo.s + 1.0)[0] == 10.0


def test_a_loiter_s_laps_use_the_speed_in_force_and_a_loiter_at_the_end() -> None:
    fast = [home(), wp(1, 0, 0, -10.0), speed(2, 2.5), wp(3, 40, 0, -10.0), loiter(4, 40.0)]
    mf = mission_flight(fast, ORG, LOITER_PARAMS)
    (lo,) = mf.plan.loiters
    assert lo.laps == math.ceil(40.0 * 2.5 / (2.0 * math.pi * 6.0)) == 3
    # at the last vertex: from the vertex itself, along the last leg, starboard; the mission
    # ends with the loiter: it is the last item current
    assert lo.s == mf.path.s_wp[-1] and at(mf.path, lo.s)[:2] == pytest.approx(
        mf.plan.positions[-1], abs=1e-9)
    assert mf.path.segments[-1].turn == 1.0 and mf.path.length == lo.s + lo.length_m
    assert mf.plan.terminal == "end" and mf.plan.terminal_seq == 4
    assert mf.plan.item_at(mf.path.length + 50.0) == 4
    # a wait of 0 s: no circle
    zero = mission_flight(fast[:4] + [loiter(4, 0.0)], ORG, LOITER_PARAMS)
    assert zero.plan.loiters[0].laps == 0 and len(zero.path.segments) == 1


def test_the_vehicle_flies_the_loiter_s_laps() -> None:
    """Flown: the vehicle passes item 2 within its radius, then turns n = 2 full circles
    (its heading unwraps by n 360 deg and the corner's 90) and passes item 4 within its
    radius."""
    from sim_plant.closed_loop3 import RunSpec3, run3

    mf = mission_flight(LOITER_ITEMS, ORG, LOITER_PARAMS)
    (lo,) = mf.plan.loiters
    res = run3(RunSpec3(path=mf.path, end_s=mf.end_s, mission=mf,
                        params={"MIS_TURN_R_M": 6.0},
                        initial=(-10.0, 0.0, 10.0, 0.0, 0.0), duration_s=145.0))
    d = res.data
    x, y, psi, s_h = (d[:, COL[c]] for c in ("x", "y", "psi", "s_h"))
    assert s_h[-1] > mf.path.s_wp[-1]  # the vehicle got past the last waypoint
    rep = res.summary["mission"]
    assert [w["seq"] for w in rep["waypoints"]] == [1, 2, 4]
    assert all(w["reached"] for w in rep["waypoints"]), rep["waypoints"]
    # the laps: from the leg to item 2 (before its corner) to the leg to item 4 (after the
    # circles), the heading turns by the corner's 90 deg and n full circles
    k0 = int(np.searchsorted(s_h, mf.path.s_wp[1] - 15.0))
    k1 = int(np.searchsorted(s_h, lo.s + lo.length_m + 15.0))
    turned = math.degrees(psi[k1] - psi[k0])
    assert turned >= lo.laps * 360.0, turned
    assert turned == pytest.approx(lo.laps * 360.0 + 90.0, abs=10.0)
    # the circles were flown where they are: around their centre at about R
    loop = next(sg for sg in mf.path.segments if sg.s0 == lo.s)
    sel = (s_h > lo.s + 10.0) & (s_h < lo.s + lo.length_m - 10.0)
    r = np.hypot(x[sel] - loop.cx, y[sel] - loop.cy)
    assert np.all(np.abs(r - 6.0) < 1.5), (r.min(), r.max())
    assert res.summary["failsafe_events"] == []


# --- resume from an item ----------------------------------------------------------------------

RESUME_ITEMS = [home(), wp(1, 0, 0, -10.0), speed(2, 2.0), wp(3, 40, 0, -10.0),
                wp(4, 40, 40, -12.0), wp(5, 0, 40, -12.0), wp(6, 0, 80, -12.0)]


def test_resume_flies_from_the_vehicle_to_the_item_then_the_same_mission() -> None:
    full = mission_flight(RESUME_ITEMS, ORG, P)
    mf = mission_flight(RESUME_ITEMS, ORG, P, resume=(4, 40.0, 10.0))
    p, path = mf.plan, mf.path
    # vertex 0 is the vehicle's position, no item; then item 4 and the rest, unchanged
    assert p.seqs == (START_SEQ, 4, 5, 6) and p.positions[0] == (40.0, 10.0)
    assert p.positions[1:] == full.plan.positions[2:]
    assert path.waypoints[0] == (40.0, 10.0) and joints(path) < 1e-9
    # the first leg: a straight from the vehicle towards item 4 (east), in item 4's mode and
    # at the speed in force there (the DO_CHANGE_SPEED before it)
    first = path.segments[0]
    assert first.kind == 0 and (first.x0, first.y0) == (40.0, 10.0)
    assert first.chi0 == pytest.approx(math.atan2(p.positions[1][1] - 10.0,
                                                  p.positions[1][0] - 40.0))
    assert p.legs[0] == Leg(4, "depth", 12.0, 2.0, 0, 0.0, path.s_wp[1])
    assert p.approach.seq == 4 and p.approach.value_m == 12.0
    # the legs after it: the same items, modes, values and speeds as the mission's
    strip = [(lg.seq, lg.mode, lg.value_m, lg.speed_m_s) for lg in p.legs[1:]]
    assert strip == [(lg.seq, lg.mode, lg.value_m, lg.speed_m_s) for lg in full.plan.legs[2:]]
    assert mf.end_s == full.end_s == math.inf and mf.altitudes == ()
    # the start vertex is never current nor reached, nor a waypoint with a radius
    assert p.item_at(-10.0) == 4 and p.item_at(0.0) == 4
    assert marks_seen(p, -5.0, path.length + 5.0) == [4, 5, 6]
    with pytest.raises(ValueError, match="no position on the path"):
        p.within_radius(START_SEQ, 40.0, 10.0, 5.0)
    rep = mission_report(mf, _rows(mf, lambda s: math.nan), LOG3_COLUMNS, 5.0, None)
    assert [w["seq"] for w in rep["waypoints"]] == [4, 5, 6]
    # the turn radius rule holds at every item left (the new corner at item 4 included)
    R = path.radius_m
    for q, d in zip(p.seqs, path.turns, strict=True):
        if q != START_SEQ:
            assert R * (1.0 / math.cos(0.5 * d) - 1.0) <= P.mis_acc_r_m + 1e-9


def test_resume_at_an_item_without_a_position_and_too_close_and_its_refusals() -> None:
    # a DO_CHANGE_SPEED (2): the next item with a position (3)
    mf = mission_flight(RESUME_ITEMS, ORG, P, resume=(2, -30.0, 5.0))
    assert mf.plan.seqs == (START_SEQ, 3, 4, 5, 6)
    assert mf.plan.legs[0].speed_m_s == 2.0  # the change is in force on the first leg
    # too close to item 4 for a leg before its fillet (10 m of tangent): from item 4 itself,
    # the approach straight before it, as a mission's start
    close = mission_flight(RESUME_ITEMS, ORG, P, resume=(4, 40.0, 35.0))
    assert close.plan.seqs == (4, 5, 6) and close.plan.approach.s1 == 0.0
    # a corner at item 4 too tight for its acceptance radius: from item 4 itself too
    # (a 135 deg turn there needs R = 5 / (sec 67.5 deg - 1) = 3.1 m < MIS_TURN_MIN_M)
    sharp = mission_flight(RESUME_ITEMS, ORG, P, resume=(4, 18.0, 18.0))
    assert sharp.plan.seqs == (4, 5, 6) and sharp.path.radius_m == P.mis_turn_r_m
    # on the last item: a start vertex 1 m behind it along the leg into it (a path needs 2)
    last = mission_flight(RESUME_ITEMS, ORG, P, resume=(6, 0.0, 80.0))
    assert last.plan.seqs == (START_SEQ, 6)
    assert last.plan.positions[0] == pytest.approx((0.0, 79.0), abs=0.02)
    assert last.plan.item_at(0.0) == 6
    for resume, words in [((7, 0.0, 0.0), "resume at item 7: not an item of the mission"),
                          ((-1, 0.0, 0.0), "resume at item -1: not an item"),
                          ((True, 0.0, 0.0), "not an item"),
                          ((3, math.nan, 0.0), "the vehicle's position (nan, 0.0)"),
                          ((3, 2e7, 0.0), "beyond 1e+07 m of the origin"),
                          ((3, 0.0), "is not (seq, north_m, east_m)")]:
        with pytest.raises(MissionError) as ei:
            mission_flight(RESUME_ITEMS, ORG, P, resume=resume)
        assert words in str(ei.value) and "\n" not in str(ei.value)
    land_here = RESUME_ITEMS + [MissionItem(7, 6, 21, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0)]
    with pytest.raises(MissionError, match=r"^resume at item 7: nothing to fly after it"):
        mission_flight(land_here, ORG, P, resume=(7, 0.0, 0.0))


def test_the_vehicle_resumes_from_where_it_is() -> None:
    """Flown from the vehicle at (40, 10) m resumed at item 4: it runs the straight to item 4
    (within 1 m of that line), then passes every waypoint after it within its radius, in
    order, and never an earlier one's."""
    from sim_plant.closed_loop3 import RunSpec3, run3

    mf = mission_flight(RESUME_ITEMS, ORG, P, resume=(4, 40.0, 10.0))
    res = run3(RunSpec3(path=mf.path, end_s=mf.end_s, mission=mf,
                        initial=(40.0, 10.0, 12.0, 0.0, math.pi / 2), duration_s=85.0))
    d = res.data
    x, y, s_h = (d[:, COL[c]] for c in ("x", "y", "s_h"))
    rep = res.summary["mission"]
    assert [w["seq"] for w in rep["waypoints"]] == [4, 5, 6]
    assert all(w["reached"] for w in rep["waypoints"]), rep["waypoints"]
    ts = [w["t_s"] for w in rep["waypoints"]]
    assert ts == sorted(ts)
    # the first leg: on the line from the start to item 4's fillet
    first = mf.path.segments[0]
    sel = s_h < first.length
    assert np.max(np.abs(x[sel] - 40.0)) < 1.0 and np.all(np.diff(y[sel]) > -0.01)
    # the items reached in order along the virtual target's s (the start never)
    got = [q for a, b in zip(s_h[:-1], s_h[1:], strict=True) for q in mf.plan.reached(a, b)]
    assert got == [4, 5, 6]
    assert res.summary["failsafe_events"] == []


# --- GUIDED -----------------------------------------------------------------------------------

def test_guided_goes_to_the_target_then_circles_through_it() -> None:
    lat, lon, _ = ned_to_geodetic(ORG, 55.0, 20.0, 0.0)
    g = guided_flight(lat, lon, ("depth", 10.0), ORG, (5.0, -3.0), P, duration_s=600.0)
    p, path, R = g.plan, g.path, g.path.radius_m
    assert p.seqs == (START_SEQ, 1) and p.positions[0] == (5.0, -3.0)
    assert p.positions[1] == pytest.approx((55.0, 20.0), abs=0.02)  # degE7: to the cm
    assert len(path.segments) == 2 and joints(path) < 1e-9
    assert g.end_s == math.inf and g.altitude_m is None and g.altitudes == ()
    # the circles: from the target on the leg's course, starboard, through the target,
    # at least 600 s long at the default speed
    (lo,) = p.loiters
    leg, loop = path.segments
    assert R == P.mis_turn_r_m and loop.kind == 1 and loop.turn == 1.0
    assert lo.s == loop.s0 == path.s_wp[1] and lo.length_m == loop.length
    assert lo.length_m >= 600.0 * DEFAULT_SPEED_M_S
    assert lo.length_m - 2.0 * math.pi * R < 600.0 * DEFAULT_SPEED_M_S
    assert (loop.x0, loop.y0) == p.positions[1] and loop.chi0 == leg.chi0
    for k in range(4):
        assert at(path, lo.s + k * 2.0 * math.pi * R)[:2] == pytest.approx(p.positions[1],
                                                                            abs=1e-6)
    assert p.item_at(0.0) == 1 and p.item_at(lo.s + 10.0) == 2  # the wait
    assert path.depth(lo.s + 1.0)[0] == 10.0  # the depth held during the wait
    # at an altitude: bottom following there
    a = guided_flight(lat, lon, ("altitude", 5.0), ORG, (5.0, -3.0), P)
    assert a.altitude_m == 5.0 and a.altitudes == ((-math.inf, 5.0),)
    assert a.plan.loiters[0].length_m >= 3600.0 * DEFAULT_SPEED_M_S
    assert len(a.path.segments) == 2
    # the target where the vehicle is (within GUIDED_HERE_M): circles from the target on
    # course north, whatever the centimetres between them
    for start in ((0.0, 0.0), (0.4, -0.3)):
        here = guided_flight(ORG.lat_deg, ORG.lon_deg, ("depth", 5.0), ORG, start, P)
        (lo,) = here.plan.loiters
        assert at(here.path, lo.s) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
        assert here.plan.seqs == (START_SEQ, 1) and here.plan.positions[0] == pytest.approx(
            (-1.0, 0.0), abs=1e-6)
    assert GUIDED_HERE_M == 1.0
    far = guided_flight(ORG.lat_deg, ORG.lon_deg, ("depth", 5.0), ORG, (0.0, 1.5), P)
    assert far.plan.positions[0] == (0.0, 1.5)  # 1.5 m: a leg, west, then the circles
    assert at(far.path, far.plan.loiters[0].s)[2] == pytest.approx(-math.pi / 2, abs=1e-2)


@pytest.mark.parametrize("args, words", [
    ((math.nan, 10.5, ("depth", 5.0), (0.0, 0.0)), "target latitude nan deg"),
    ((91.0, 10.5, ("depth", 5.0), (0.0, 0.0)), "target latitude 91.0 deg is not in"),
    ((59.0, 181.0, ("depth", 5.0), (0.0, 0.0)), "target longitude 181.0 deg"),
    ((59.0, 10.5, ("speed", 5.0), (0.0, 0.0)), "vertical ('speed', 5.0) is not"),
    ((59.0, 10.5, ("altitude", 0.5), (0.0, 0.0)), "altitude 0.5 m above the seabed"),
    ((59.0, 10.5, ("altitude", math.nan), (0.0, 0.0)), "altitude nan m"),
    ((59.0, 10.5, ("depth", 101.0), (0.0, 0.0)), "depth 101.0 m is not in [0, 100]"),
    ((59.0, 10.5, "depth", (0.0, 0.0)), "vertical 'depth' is not"),
    ((59.0, 10.5, ("depth", 5.0), (math.inf, 0.0)), "the vehicle's position (inf, 0.0)"),
    ((59.0, 10.5, ("depth", 5.0), None), "the vehicle's position None"),
    ((59.0, 10.5, ("depth", 5.0), (2e7, 0.0)), "within 1e+07 m"),
])
def test_guided_refuses_bad_input_in_one_line(args, words) -> None:
    with pytest.raises(MissionError) as ei:
        guided_flight(*args[:3], ORG, args[3], P)
    assert words in str(ei.value) and "\n" not in str(ei.value)
    assert str(ei.value).startswith("GUIDED: ")


def test_guided_refuses_a_bad_duration_and_origin() -> None:
    for dur in (0.0, -1.0, math.nan, 3601.0):
        with pytest.raises(MissionError, match=r"^GUIDED: duration"):
            guided_flight(59.0, 10.5, ("depth", 5.0), ORG, (0.0, 0.0), P, duration_s=dur)
    with pytest.raises(MissionError, match=r"^GUIDED: origin None"):
        guided_flight(59.0, 10.5, ("depth", 5.0), None, (0.0, 0.0), P)


def test_the_vehicle_circles_through_the_guided_target() -> None:
    """Flown: from (0, 0) to a target 30 m north-east at 10 m depth, then the circles: the
    vehicle passes within 2 m of the target on arrival and again after a full circle, its
    heading unwrapping by more than 360 deg after the first pass."""
    from sim_plant.closed_loop3 import RunSpec3, run3

    lat, lon, _ = ned_to_geodetic(ORG, 30.0, 10.0, 0.0)
    g = guided_flight(lat, lon, ("depth", 10.0), ORG, (0.0, 0.0), P, duration_s=120.0)
    res = run3(RunSpec3(path=g.path, end_s=g.end_s, mission=g,
                        initial=(0.0, 0.0, 10.0, 0.0, math.atan2(10.0, 30.0)),
                        duration_s=100.0))
    d = res.data
    x, y, psi, t = (d[:, COL[c]] for c in ("x", "y", "psi", "t"))
    tn, te = g.plan.positions[1]
    dist = np.hypot(x - tn, y - te)
    near = dist < 2.0
    # passes: runs of rows within 2 m, separated by at least a quarter of a circle's time
    starts = np.flatnonzero(near[1:] & ~near[:-1]) + 1
    passes = [t[k] for k in starts]
    assert len(passes) >= 2 and passes[1] - passes[0] > 30.0, passes
    k0, k1 = int(starts[0]), int(starts[1])
    assert abs(math.degrees(psi[k1] - psi[k0])) > 330.0
    assert abs(math.degrees(psi[-1] - psi[k0])) > 360.0
    assert res.summary["failsafe_events"] == []


def test_short_legs_and_a_resume_lower_the_radius_instead_of_failing() -> None:
    """A 12 m crossing cannot hold two fillets of MIS_TURN_R_M = 10 m: the flight takes the
    largest radius every leg holds (then the acceptance rule's 4.83 m), it does not refuse the
    mission. A resume whose new corner at the item takes the next 20 m leg's tangent length
    keeps its leg from the vehicle (a smaller radius), it does not fall back to starting at
    the item (whose approach line may be 80 m from the vehicle: an XTRACK failsafe at once)."""
    from autopilot.geodetic import make_origin
    from autopilot.mission_files import read_wpl
    from autopilot.mission_flight import mission_flight
    from autopilot.params import Params

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    items = read_wpl((root / "data" / "survey_small.waypoints").read_text())
    mf = mission_flight(items, None, Params({}))
    assert abs(mf.path.radius_m - 4.83) < 0.01 and len(mf.plan.seqs) == 8
    # the 100 m survey of the restart test, resumed at item 2 from (34.2, 0.5)
    from tests.support.missions import ORIGIN

    assert ORIGIN == make_origin(59.0, 10.5)
    import tempfile

    from tests.support.missions import write_mission
    with tempfile.TemporaryDirectory() as d:
        p = __import__("pathlib").Path(d) / "m.waypoints"
        write_mission(p, ((20.0, 0.0), (120.0, 0.0), (120.0, 20.0), (20.0, 20.0)))
        big = read_wpl(p.read_text())
    res = mission_flight(big, None, Params({}), resume=(2, 34.2, 0.5))
    assert res.plan.seqs[0] == -1 and res.plan.seqs[1:] == (2, 3, 4)
    assert 4.5 <= res.path.radius_m < 10.0
