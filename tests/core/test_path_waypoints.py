"""The waypoint path of issue 25 (autopilot.path_waypoints): straight legs through horizontal
waypoints, filleted corners. Checked: C1 joins, arc lengths, curvature and turn sign, the
waypoints' arc lengths, the depth profile and its blends, every refusal, the loops of a
NAV_LOITER_TIME (full circles back to their start, the later s_wp moved on), and that the 3-D
core takes it as it takes a Lawnmower."""

from __future__ import annotations

import math

import pytest

from autopilot import core
from autopilot.core3d import Measurement3, initial_state3, make_config3, step3
from autopilot.params import Params
from autopilot.path import path_frame
from autopilot.path3d import MAX_SEGMENTS, DepthProfile, Lawnmower, Path3DError, _point
from autopilot.path_waypoints import (
    MAX_DEPTH_CURV,
    MAX_DEPTH_SLOPE_DEG,
    MAX_LOOPS,
    MAX_TURN_DEG,
    LegDepths,
    WaypointError,
    WaypointPath,
    loop_turn,
    turn_angle,
)
from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle
from tests.support.paths import joints as _joints

#: QGroundControl's survey pattern: 100 m transects 20 m apart (5 transects, 10 waypoints)
SURVEY = [(0.0, 0.0), (100.0, 0.0), (100.0, 20.0), (0.0, 20.0), (0.0, 40.0), (100.0, 40.0),
          (100.0, 60.0), (0.0, 60.0), (0.0, 80.0), (100.0, 80.0)]
#: a mixed path: starboard and port turns of several sizes, a collinear waypoint
MIXED = [(0.0, 0.0), (80.0, 10.0), (120.0, 70.0), (100.0, 130.0), (40.0, 150.0), (-20.0, 170.0),
         (-60.0, 120.0)]




# --- geometry ---------------------------------------------------------------------------------

@pytest.mark.parametrize("wps, R", [(SURVEY, 8.0), (MIXED, 12.0), (MIXED, 1.0)])
def test_the_filleted_path_is_c1_at_every_joint(wps, R) -> None:
    p = WaypointPath(wps, R)
    assert _joints(p) < 1e-9
    # the first segment starts at the first waypoint on the first leg's course; the last
    # ends at the last waypoint
    first, last = p.segments[0], p.segments[-1]
    assert (first.x0, first.y0) == (wps[0][0], wps[0][1])
    assert first.chi0 == pytest.approx(math.atan2(wps[1][1] - wps[0][1], wps[1][0] - wps[0][0]))
    end = _point(last, last.length)
    assert end[:2] == pytest.approx(wps[-1], abs=1e-9)
    # unit speed everywhere (arc-length parameterised)
    hp = p.horizontal()
    for k in range(200):
        d = hp.derivs(p.length * k / 199)
        assert math.hypot(d[2], d[3]) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("wps, R", [(SURVEY, 8.0), (MIXED, 12.0)])
def test_arc_lengths_add_up(wps, R) -> None:
    p = WaypointPath(wps, R)
    assert sum(sg.length for sg in p.segments) == pytest.approx(p.length, abs=1e-9)
    assert p.segments[0].s0 == 0.0
    # the legs less the tangent lengths cut for the fillets, plus the arcs R |Delta|
    legs = sum(math.dist(a, b) for a, b in zip(wps, wps[1:], strict=False))
    cut = sum(2.0 * R * math.tan(abs(d) / 2.0) - R * abs(d) for d in p.turns)
    assert p.length == pytest.approx(legs - cut, abs=1e-9)
    hp = p.horizontal()
    assert hp.starts == tuple(sg.s0 for sg in p.segments)


def test_curvature_is_one_over_r_on_arcs_with_the_turn_sign() -> None:
    R = 12.0
    p = WaypointPath(MIXED, R)
    hp = p.horizontal()
    arcs = [sg for sg in p.segments if sg.kind == 1]
    assert arcs and all(sg.radius == R for sg in arcs)
    for sg in arcs:
        for f in (0.05, 0.5, 0.95):
            s = sg.s0 + f * sg.length
            _, _, dx, dy, ddx, ddy = hp.derivs(s)
            # the signed curvature chi' = x' y'' - y' x'' (clockwise from +x positive)
            assert dx * ddy - dy * ddx == pytest.approx(sg.turn / R, rel=1e-12)
            # the same from the course's change, by finite differences
            h = 1e-4
            c0, c1 = hp.derivs(s - h), hp.derivs(s + h)
            dchi = turn_angle(math.atan2(c0[3], c0[2]), math.atan2(c1[3], c1[2])) / (2 * h)
            assert dchi == pytest.approx(sg.turn / R, rel=1e-6)
            # the mirror's curvature (6), as the horizontal plane's law sees it
            assert path_frame(hp, s).kappa == pytest.approx(-sg.turn / R, rel=1e-9)
    for sg in p.segments:
        if sg.kind == 0:
            assert hp.derivs(sg.s0 + 0.5 * sg.length)[4:] == (0.0, 0.0)


def test_turn_sign_matches_segment_turn_starboard_positive() -> None:
    # north then east: a turn to starboard (clockwise seen from above): +1; then north: port
    p = WaypointPath([(0.0, 0.0), (50.0, 0.0), (50.0, 50.0), (100.0, 50.0)], 10.0)
    arcs = [sg for sg in p.segments if sg.kind == 1]
    assert [sg.turn for sg in arcs] == [1.0, -1.0]
    assert p.turns == pytest.approx((0.0, math.pi / 2, -math.pi / 2, 0.0))
    # the first arc's centre is R to starboard (east) of its start
    assert (arcs[0].cx, arcs[0].cy) == pytest.approx((40.0, 10.0))
    assert turn_angle(0.0, math.pi / 2) > 0 and turn_angle(math.pi / 2, 0.0) < 0
    assert turn_angle(3.0, -3.0) == pytest.approx(2 * math.pi - 6.0)


def test_the_qgc_survey_pattern_builds() -> None:
    R = 8.0
    p = WaypointPath(SURVEY, R, 12.0)
    # 9 legs, 8 quarter-turn fillets
    assert len(p.segments) == 17
    assert [sg.label for sg in p.segments] == list(range(17))
    assert [sg.kind for sg in p.segments] == [0, 1] * 8 + [0]
    assert [sg.turn for sg in p.segments if sg.kind == 1] == [1.0, 1.0, -1.0, -1.0] * 2
    # transects 100 - 8 (one end) or 100 - 16 m, the 20 m cross legs 20 - 16 = 4 m
    straights = [sg.length for sg in p.segments if sg.kind == 0]
    assert straights == pytest.approx([92.0, 4.0, 84.0, 4.0, 84.0, 4.0, 84.0, 4.0, 92.0])
    assert p.length == pytest.approx(5 * 100 + 4 * 20 - 8 * (2 * R - R * math.pi / 2))
    assert p.depth(0.0) == (12.0, 0.0, 0.0) and p.vertical() == DepthProfile(12.0, 0.0)


@pytest.mark.parametrize("wps, R", [(SURVEY, 8.0), (MIXED, 12.0)])
def test_s_wp_is_the_closest_point_of_each_waypoint(wps, R) -> None:
    p = WaypointPath(wps, R)
    hp = p.horizontal()
    assert p.s_wp[0] == 0.0 and p.s_wp[-1] == p.length
    assert all(a < b for a, b in zip(p.s_wp, p.s_wp[1:], strict=False))
    for i, (wx, wy) in enumerate(wps):
        x, y = hp.derivs(p.s_wp[i])[:2]
        d = math.hypot(x - wx, y - wy)
        # R (sec(Delta / 2) - 1) from an interior corner (0 for a collinear one)
        assert d == pytest.approx(R * (1.0 / math.cos(p.turns[i] / 2.0) - 1.0), abs=1e-9)
        # and no point of the curve near it is closer
        for ds in (-2.0, -0.5, -0.01, 0.01, 0.5, 2.0):
            x2, y2 = hp.derivs(p.s_wp[i] + ds)[:2]
            assert math.hypot(x2 - wx, y2 - wy) >= d - 1e-12
        # an interior waypoint's s_wp is its arc's middle
        if 0 < i < len(wps) - 1 and p.turns[i] != 0.0:
            arc = [sg for sg in p.segments if sg.kind == 1 and sg.label == 2 * i - 1][0]
            assert p.s_wp[i] == pytest.approx(arc.s0 + 0.5 * arc.length, abs=1e-12)
        assert p.leg_at(p.s_wp[i]) == min(i, len(wps) - 2)


def test_a_collinear_waypoint_has_no_arc_and_lies_on_the_path() -> None:
    p = WaypointPath([(0.0, 0.0), (30.0, 40.0), (60.0, 80.0)], 10.0)
    assert [sg.kind for sg in p.segments] == [0, 0]
    assert [sg.label for sg in p.segments] == [0, 2]
    assert p.s_wp == pytest.approx((0.0, 50.0, 100.0))
    assert p.horizontal().derivs(50.0)[:2] == pytest.approx((30.0, 40.0))


def test_straight_beyond_both_ends() -> None:
    p = WaypointPath(MIXED, 12.0)
    hp = p.horizontal()
    x, y, dx, dy, ddx, ddy = hp.derivs(-10.0)
    c0 = p.segments[0].chi0
    assert (x, y) == pytest.approx((-10.0 * math.cos(c0), -10.0 * math.sin(c0)))
    assert (dx, dy, ddx, ddy) == pytest.approx((math.cos(c0), math.sin(c0), 0.0, 0.0))
    xe, ye, dxe, dye = hp.derivs(p.length)[:4]
    assert hp.derivs(p.length + 7.0)[:2] == pytest.approx((xe + 7.0 * dxe, ye + 7.0 * dye))


def test_labels_leg_k_is_2k_and_the_turn_after_it_2k_plus_1() -> None:
    p = WaypointPath(MIXED, 12.0)
    hp = p.horizontal()
    for k in range(len(MIXED) - 1):
        mid = 0.5 * (p.s_wp[k] + p.s_wp[k + 1])
        sg = p.segments[hp.locate(mid)]
        assert sg.label in (2 * k, 2 * k + 1, 2 * k - 1)
    for sg in p.segments:
        if sg.kind == 1:
            # the arc of waypoint i (label 2i - 1) turns by its Delta_i
            i = (sg.label + 1) // 2
            assert sg.length == pytest.approx(12.0 * abs(p.turns[i]))
        else:
            assert sg.label % 2 == 0


# --- depth ------------------------------------------------------------------------------------

def test_per_leg_depths_blend_c1_at_the_start_of_each_leg() -> None:
    wps = [(0.0, 0.0), (150.0, 0.0), (150.0, 150.0), (300.0, 150.0)]
    p = WaypointPath(wps, 10.0, (10.0, 20.0, 15.0), approach_depth_m=12.0)
    prof = p.vertical()
    assert isinstance(prof, LegDepths)
    assert p.leg_depths == (10.0, 20.0, 15.0) and p.approach_depth_m == 12.0
    tan_max = math.tan(math.radians(MAX_DEPTH_SLOPE_DEG))
    # before the start: the approach depth; at each waypoint: the depth of the leg that ends
    # there (what the item flown to asked for); settled later in the leg
    assert p.depth(-5.0) == (12.0, 0.0, 0.0)
    assert p.depth(0.0)[0] == 12.0
    assert p.depth(p.s_wp[1])[0] == pytest.approx(10.0)
    assert p.depth(p.s_wp[2])[0] == pytest.approx(20.0)
    assert p.depth(p.length)[0] == 15.0 and p.depth(p.length + 50.0) == (15.0, 0.0, 0.0)
    for k in range(3):
        w = prof.blends[k]
        assert w > 0 and prof.depth(p.s_wp[k] + w + 1e-9) == (p.leg_depths[k], 0.0, 0.0)
    # C1 everywhere: z and z' continuous (fine sampling), |z'| and |z''| bounded
    n = 20000
    prev = None
    for j in range(n + 1):
        s = -10.0 + (p.length + 20.0) * j / n
        z, dz, ddz = p.depth(s)
        assert abs(dz) <= tan_max + 1e-12 and abs(ddz) <= MAX_DEPTH_CURV + 1e-12
        if prev is not None:
            step = (p.length + 20.0) / n
            assert abs(z - prev[0]) <= tan_max * step + 1e-9
            assert abs(dz - prev[1]) <= MAX_DEPTH_CURV * step + 1e-9
        prev = (z, dz)
        # derivs is the vertical plane's path: x_d = s
        assert prof.derivs(s) == (s, z, 1.0, dz, 0.0, ddz)
    # z' from finite differences of z
    s = p.s_wp[1] + 0.3 * prof.blends[1]
    h = 1e-5
    assert p.depth(s)[1] == pytest.approx((p.depth(s + h)[0] - p.depth(s - h)[0]) / (2 * h),
                                          rel=1e-6)


def test_one_depth_is_a_depth_profile_the_c_core_flies() -> None:
    p = WaypointPath(MIXED, 12.0, 25.0)
    assert p.vertical() == DepthProfile(25.0, 0.0)
    assert p.leg_depths == (25.0,) * (len(MIXED) - 1) and p.approach_depth_m == 25.0
    assert p.depth(37.0) == (25.0, 0.0, 0.0)
    assert isinstance(WaypointPath(MIXED, 12.0, 25.0, 24.0).vertical(), LegDepths)


def test_a_depth_change_too_steep_for_its_leg_is_refused() -> None:
    wps = [(0.0, 0.0), (100.0, 0.0), (200.0, 0.0)]
    WaypointPath(wps, 10.0, (10.0, 25.0))  # 15 m over 100 m: fits (w = 84 m)
    with pytest.raises(WaypointError, match=r"^waypoint 1: the depth change 10 -> 60 m") as ei:
        WaypointPath(wps, 10.0, (10.0, 60.0))
    assert ei.value.index == 1


# --- refusals ---------------------------------------------------------------------------------

@pytest.mark.parametrize("wps, R, depth, index, pattern", [
    ([], 8.0, 10.0, -1, r"0 waypoint\(s\): a path needs at least 2"),
    ([(0.0, 0.0)], 8.0, 10.0, 0, r"1 waypoint\(s\): a path needs at least 2"),
    ([(0.0, 0.0), (math.nan, 5.0)], 8.0, 10.0, 1, r"^waypoint 1 = \(nan, 5.0\): not finite"),
    ([(0.0, 0.0), (10.0, 5.0), (20.0, math.inf)], 8.0, 10.0, 2, r"^waypoint 2 .*not finite"),
    ([(0.0, 0.0), ("10", 5.0)], 8.0, 10.0, 1, r"^waypoint 1 .*not finite numbers"),
    ([(0.0, 0.0), (1.0,)], 8.0, 10.0, 1, r"^waypoint 1 = \(1.0,\) is not an \(x, y\) pair"),
    ([(0.0, 0.0), (2e7, 0.0)], 8.0, 10.0, 1, r"^waypoint 1 .* is beyond"),
    ([(0.0, 0.0), (50.0, 0.0), (50.0, 0.0), (100.0, 0.0)], 8.0, 10.0, 2,
     r"^waypoint 2 coincides with waypoint 1"),
    # a 90 deg turn at R = 8 cuts 8 m from both legs: a 10 m leg between two turns is short
    ([(0.0, 0.0), (50.0, 0.0), (50.0, 10.0), (0.0, 10.0)], 8.0, 10.0, 2,
     r"^waypoint 2: leg 1 \(waypoints 1 to 2\) is 10.000 m, shorter than its fillets' 16.000"),
    ([(0.0, 0.0), (5.0, 0.0), (5.0, 50.0)], 8.0, 10.0, 1, r"^waypoint 1: leg 0 .* 5.000 m"),
    # 160 deg: sharper than 150
    ([(0.0, 0.0), (100.0, 0.0),
      (100.0 + 100.0 * math.cos(math.radians(160)), 100.0 * math.sin(math.radians(160)))],
     8.0, 10.0, 1, r"^waypoint 1: a turn of 160.0 deg is sharper than 150 deg"),
    # a reversal (180 deg) needs two waypoints
    ([(0.0, 0.0), (100.0, 0.0), (0.0, 0.0)], 8.0, 10.0, 1, r"^waypoint 1: a turn of 180.0 deg"),
    ([(0.0, 0.0), (100.0, 0.0)], 0.5, 10.0, -1, r"^turn radius = 0.5 is not a number"),
    ([(0.0, 0.0), (100.0, 0.0)], math.nan, 10.0, -1, r"^turn radius = nan"),
    ([(0.0, 0.0), (100.0, 0.0)], 8.0, -1.0, 1, r"^waypoint 1: the depth of leg 0 = -1.0"),
    ([(0.0, 0.0), (100.0, 0.0)], 8.0, (5.0, 6.0), -1, r"^2 depths for 1 legs"),
])
def test_every_refusal_of_the_geometry(wps, R, depth, index, pattern) -> None:
    with pytest.raises(Path3DError, match=pattern) as ei:
        WaypointPath(wps, R, depth)
    assert isinstance(ei.value, WaypointError) and ei.value.index == index
    assert "\n" not in str(ei.value)


def test_the_turn_limit_is_inclusive_at_150_deg() -> None:
    a = math.radians(MAX_TURN_DEG - 1e-9)
    p = WaypointPath([(0.0, 0.0), (200.0, 0.0), (200.0 + 200.0 * math.cos(a),
                                                   200.0 * math.sin(a))], 8.0)
    assert p.turns[1] == pytest.approx(math.radians(150.0)) and _joints(p) < 1e-9
    # port (anticlockwise) the same
    p = WaypointPath([(0.0, 0.0), (200.0, 0.0), (200.0 + 200.0 * math.cos(a),
                                                   -200.0 * math.sin(a))], 8.0)
    assert p.turns[1] == pytest.approx(-math.radians(150.0))
    assert [sg.turn for sg in p.segments if sg.kind == 1] == [-1.0]


def test_a_leg_exactly_as_long_as_its_fillets_has_no_straight() -> None:
    # two 90 deg turns at R = 8 on a 16 m leg: the arcs meet
    p = WaypointPath([(0.0, 0.0), (50.0, 0.0), (50.0, 16.0), (0.0, 16.0)], 8.0)
    assert [sg.kind for sg in p.segments] == [0, 1, 1, 0]
    assert _joints(p) < 1e-9


def _staircase(n: int) -> list[tuple[float, float]]:
    pts = [(0.0, 0.0)]
    for i in range(1, n):
        x, y = pts[-1]
        pts.append((x + 50.0, y) if i % 2 else (x, y + 50.0))
    return pts


def test_more_segments_than_max_segments_is_refused() -> None:
    # n waypoints with n - 2 turns: 2 n - 3 segments
    n_ok = (MAX_SEGMENTS + 3) // 2
    assert len(WaypointPath(_staircase(n_ok), 8.0).segments) == 2 * n_ok - 3 <= MAX_SEGMENTS
    with pytest.raises(Path3DError, match=rf"^waypoint {n_ok}: the path has {2 * n_ok - 1} "
                       rf"segments, more than {MAX_SEGMENTS}") as ei:
        WaypointPath(_staircase(n_ok + 1), 8.0)
    assert ei.value.index == n_ok


def test_it_is_frozen_and_normalises_its_input() -> None:
    p = WaypointPath([[0, 0], [100, 0]], 8)
    assert p.waypoints == ((0.0, 0.0), (100.0, 0.0)) and p.radius_m == 8.0
    assert isinstance(p.waypoints[1][0], float)
    with pytest.raises(AttributeError):
        p.radius_m = 9.0  # type: ignore[misc]
    assert p == WaypointPath([(0.0, 0.0), (100.0, 0.0)], 8.0)


# --- the 3-D core flies it as a Lawnmower -----------------------------------------------------

def test_it_offers_what_lawnmower_offers_and_the_3d_core_takes_it() -> None:
    lm = Lawnmower(2, 100.0, 20.0, 8.0, 12.0)
    # the lawnmower's turns lie beyond its 100 m lines: corners at x = 108 m
    wp = WaypointPath([(0.0, 0.0), (108.0, 0.0), (108.0, 20.0), (0.0, 20.0)], 8.0, 12.0)
    for name in ("segments", "length"):
        assert hasattr(wp, name)
    for name in ("depth", "horizontal", "vertical"):
        assert callable(getattr(wp, name))
    # the same survey lines: the same length and the same curve (the lawnmower's turn is two
    # quarter arcs and a straight of 20 - 16 m, as the fillets are)
    assert wp.length == pytest.approx(lm.length, abs=1e-9)
    hw, hl = wp.horizontal(), lm.horizontal()
    for k in range(101):
        s = lm.length * k / 100
        assert hw.derivs(s) == pytest.approx(hl.derivs(s), abs=1e-9)
    v6 = load_vehicle6()
    c3 = make_config3(Params(), wp, v6.vertical, yaw_plane_vehicle(v6))
    st = initial_state3(c3)
    m = Measurement3(0.0, 0.0, 0.5, 12.5, 0.0, 0.0, 0.0, 1.25, 0.0, 0.0, 0.0, 0.0, 0.0)
    st, out = step3(c3, st, m)
    assert out.status == core.STATUS_OK
    assert math.isfinite(out.elevator) and math.isfinite(out.rudder)


# --- loops (NAV_LOITER_TIME flown) ------------------------------------------------------------

def _at(p: WaypointPath, s: float) -> tuple[float, float, float]:
    """(x, y, course) of p's curve at s."""
    d = p.horizontal().derivs(s)
    return d[0], d[1], math.atan2(d[3], d[2])


@pytest.mark.parametrize("wps, R, loops", [
    (SURVEY, 8.0, ((0, 2), (3, 1), (3, 2), (9, 3))),
    (MIXED, 12.0, ((1, 1), (2, 4), (5, 1), (6, 1))),
])
def test_loops_are_full_circles_back_to_their_start_and_move_later_waypoints_on(
        wps, R, loops) -> None:
    bare = WaypointPath(wps, R)
    p = WaypointPath(wps, R, loops=loops)
    assert p.loops == loops and len(p.segments) == len(bare.segments) + len(loops)
    assert _joints(p) < 1e-9  # C1 at every joint, the loops' included
    lap = 2.0 * math.pi * R
    assert p.length == pytest.approx(bare.length + lap * sum(n for _, n in loops), abs=1e-9)
    for (i, n), (a, b) in zip(loops, p.loop_spans, strict=True):
        sg = p.segments[p.horizontal().locate(0.5 * (a + b))]
        assert sg.kind == 1 and sg.s0 == a and sg.length == pytest.approx(n * lap)
        assert b == a + sg.length and sg.radius == R and sg.label == 2 * i - 1
        # it starts where the curve leaves the waypoint: at the fillet's end (the waypoint
        # itself at an end), on the outgoing leg's course (the last leg's at the last one)
        j = min(i, len(wps) - 2)
        chi_out = math.atan2(wps[j + 1][1] - wps[j][1], wps[j + 1][0] - wps[j][0])
        tan = R * math.tan(0.5 * abs(p.turns[i]))
        want = (wps[i][0] + tan * math.cos(chi_out), wps[i][1] + tan * math.sin(chi_out))
        x0, y0, c0 = _at(p, a)
        assert (x0, y0) == pytest.approx(want, abs=1e-9)
        assert math.remainder(c0 - chi_out, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        # ... and comes back to that point on that course after n circles
        x1, y1, c1 = _at(p, b)
        assert (x1, y1) == pytest.approx((x0, y0), abs=1e-9)
        assert math.remainder(c1 - c0, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        # it is a circle: every point R from its centre, its course turning by n 2 pi
        for f in (0.1, 0.25, 0.5, 0.9):
            x, y, _ = _at(p, a + f * (b - a))
            assert math.hypot(x - sg.cx, y - sg.cy) == pytest.approx(R, abs=1e-9)
        assert sg.turn * (b - a) / R == pytest.approx(sg.turn * n * 2.0 * math.pi)
        # toward the next corner's side, starboard without one
        nxt = [d for d in p.turns[i + 1:] if d != 0.0]
        assert sg.turn == (math.copysign(1.0, nxt[0]) if nxt else 1.0) == loop_turn(p.turns, i)
    # every waypoint's s_wp moves on by the loops before it (those at it come after it)
    for i in range(len(wps)):
        before = sum(n for k, n in loops if k < i) * lap
        assert p.s_wp[i] == pytest.approx(bare.s_wp[i] + before, abs=1e-9)
    # a leg's depth begins after the loops at its first waypoint
    for k in range(len(wps) - 1):
        at = [b for (i, _), (_, b) in zip(loops, p.loop_spans, strict=True) if i == k]
        assert p.leg_starts[k] == (at[-1] if at else p.s_wp[k])
        assert p.leg_at(p.leg_starts[k] + 1e-6) == k


def test_a_loop_holds_the_depth_of_the_leg_that_led_to_it() -> None:
    wps = [(0.0, 0.0), (100.0, 0.0), (200.0, 0.0), (300.0, 0.0)]
    p = WaypointPath(wps, 10.0, (10.0, 14.0, 20.0), 10.0, loops=((1, 2), (2, 0)))
    (a, b), (c, d) = p.loop_spans
    assert c == d == p.s_wp[2]  # no circle: nothing flown, the span is empty
    assert len(p.segments) == 4
    for f in (0.0, 0.3, 0.99):
        assert p.depth(a + f * (b - a)) == (10.0, 0.0, 0.0)
    z, dz, _ = p.depth(b + 5.0)
    assert 10.0 < z < 14.0 and dz > 0.0  # the blend to leg 1's depth starts after the loops
    assert p.leg_starts == (0.0, b, p.s_wp[2]) and p.profile.starts == p.leg_starts


def test_a_loop_at_a_collinear_waypoint_and_beyond_the_end() -> None:
    p = WaypointPath([(0.0, 0.0), (50.0, 0.0), (100.0, 0.0), (100.0, -50.0)], 10.0,
                     loops=((1, 1),))
    a, b = p.loop_spans[0]
    assert a == p.s_wp[1] == 50.0 and _at(p, a)[:2] == pytest.approx((50.0, 0.0))
    # the next corner turns to port (north, then west): so does the loop
    assert p.turns[2] < 0.0 and p.segments[1].turn == -1.0
    # a loop at the end: the path still goes on straight beyond it, along the last leg
    q = WaypointPath([(0.0, 0.0), (50.0, 0.0)], 5.0, loops=((1, 1),))
    assert q.length == pytest.approx(50.0 + 10.0 * math.pi)
    x, y, c = _at(q, q.length + 10.0)
    assert (x, y, c) == pytest.approx((60.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("loops, pattern", [
    (((2, 1),), r"^loop \(2, 1\): not \(a waypoint index in \[0, 1\]"),
    (((0, -1),), r"^loop \(0, -1\): not"),
    (((0, MAX_LOOPS + 1),), r"^loop .*full circles in \[0, 10000\]"),
    (((0, 1.0),), r"^loop \(0, 1.0\): not"),
    (((1, 1), (0, 1)), r"^loop \(0, 1\) at waypoint 0 comes after one at waypoint 1"),
    ((1, 2), r"^loops = \(1, 2\) is not a sequence"),
])
def test_bad_loops_are_refused(loops, pattern) -> None:
    with pytest.raises(WaypointError, match=pattern):
        WaypointPath([(0.0, 0.0), (50.0, 0.0)], 5.0, loops=loops)


def test_loops_count_against_max_segments() -> None:
    n_ok = (MAX_SEGMENTS + 3) // 2  # 2 n - 3 segments: one short of the limit at most
    wps = _staircase(n_ok)
    room = MAX_SEGMENTS - (2 * n_ok - 3)
    WaypointPath(wps, 8.0, loops=tuple((1, 1) for _ in range(room)))
    with pytest.raises(WaypointError, match=r"segments, more than"):
        WaypointPath(wps, 8.0, loops=tuple((1, 1) for _ in range(room + 1)))
