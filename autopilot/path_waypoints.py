"""A 3-D path through horizontal waypoints: straight legs joined by tangent arcs (issue 25).

:class:`WaypointPath` is a :class:`autopilot.path3d.Path3D` with the interface of
:class:`autopilot.path3d.Lawnmower` (``segments``, ``length``, :meth:`~WaypointPath.depth`,
:meth:`~WaypointPath.horizontal`, :meth:`~WaypointPath.vertical`), so the 3-D autopilot
(:mod:`autopilot.core3d`) and the closed loop (:mod:`sim_plant.closed_loop3`) fly it unchanged.

Horizontal curve (frames as :mod:`autopilot.path3d`: NED, x north, y east [m]; courses chi
clockwise from +x [rad]). Waypoints P_0 .. P_{n-1}; leg k runs from P_k to P_{k+1}, length
L_k = |P_{k+1} - P_k|, unit direction u_k, course chi_k = atan2(u_k,y, u_k,x). At each interior
waypoint P_i (0 < i < n-1) the turn is

    Delta_i = wrap(chi_i - chi_{i-1})  in (-pi, pi]   (> 0: clockwise seen from above, starboard)

and the corner is replaced by a fillet: the arc of radius R tangent to both legs. Its tangent
length T_i = R tan(|Delta_i| / 2) is cut from the end of leg i-1 and from the start of leg i; the
arc runs from A_i = P_i - T_i u_{i-1} to B_i = P_i + T_i u_i, length R |Delta_i|, about the
centre C_i = A_i + R n_i (n_i the unit normal to u_{i-1} on the turn's side), with
``Segment.turn`` = sign(Delta_i) (+1 starboard). What is left of leg k is a straight of
L_k - T_k - T_{k+1} (T_0 = T_{n-1} = 0; a straight of zero length is left out, as is the arc of a
collinear waypoint). The curve is C1 (point and tangent continuous), arc-length parameterised
(|p'| = 1), with curvature 0 on the straights and sign(Delta_i) / R on the arcs
(chi' = turn / R); beyond both ends it continues straight along the end tangents
(:class:`autopilot.path3d.HorizontalPath`).

``s_wp[i]`` is the arc length of the point of the curve closest to P_i: 0 and ``length`` for the
first and last waypoints, the arc's middle (at distance R (sec(Delta_i / 2) - 1) from P_i) for an
interior one. Segment labels follow Lawnmower's: leg k's straight is 2k, the turn after leg k
(the arc at P_{k+1}) is 2k + 1.

Loops (a NAV_LOITER_TIME flown by a vehicle that cannot stop, issue 25): ``loops`` asks for N
full circles of radius R at waypoint P_i. They start where the curve leaves P_i: at the end
B_i of its fillet (at P_i itself for the first and the last waypoint and a collinear one), on
the course chi_i of the outgoing leg (chi_{n-2} at the last waypoint), so the loop is tangent
to the curve at both of its ends (it starts and ends at the same point on the same course: C1).
It turns toward the side of the next corner after P_i (sign(Delta_j) of the first j > i with
Delta_j != 0), starboard (+1) when there is none. One arc segment of length 2 pi R N (chi = chi0
+ turn sig / R: an arc may hold many circles; the C core flies it as any arc), labelled as the
turn at P_i (2i - 1; -1 at P_0). Every later piece, and s_wp of every later waypoint, moves on by
that length; N = 0 adds nothing. ``loop_spans`` gives each loop's [start, end) arc length.

Depth profile (used when the vertical plane flies the path; with SB_ENABLE = 1 the online
seabed path replaces it): a constant depth z_k per leg. Leg k's depth holds from its start
a_k = ``leg_starts[k]`` (s_wp[k], the middle of the turn onto it, or the end of the loops at P_k:
a loop is flown at the depth of the leg that led to it) to a_{k+1}; a change z_{k-1} -> z_k is
blended at the **start** of leg k, over [a_k, a_k + w_k], by the C1 smoothstep

    z(s) = z_{k-1} + dz (3 t^2 - 2 t^3),  t = (s - a_k) / w_k,  dz = z_k - z_{k-1}
    z'   = 6 dz t (1 - t) / w_k            (largest 1.5 |dz| / w_k, at t = 1/2)
    z''  = 6 dz (1 - 2 t) / w_k^2          (largest 6 |dz| / w_k^2, at the blend's ends)

with w_k = max(1.5 |dz| / tan(MAX_DEPTH_SLOPE_DEG), sqrt(6 |dz| / MAX_DEPTH_CURV)): the slope
stays within MAX_DEPTH_SLOPE_DEG (the seabed path's SB_SLOPE_DEG default) and the curvature
within MAX_DEPTH_CURV. So the vehicle is at z_{k-1} when it reaches P_k (the depth the item it
flew to asked for, as ArduPilot's waypoints) and settles on z_k early in leg k; so does leg 0
from the approach depth (the depth before the first waypoint, if given). The blend must
fit in its leg (w_k <= s_wp[k+1] - a_k), else the path is refused. The depth profile is a
:class:`autopilot.path3d.DepthProfile` (which the C core also flies) when all legs have one
depth, otherwise a :class:`LegDepths` (the Python core's: it has ``derivs``).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from .path3d import (
    DEFAULT_DEPTH_M,
    MAX_SEGMENTS,
    DepthProfile,
    HorizontalPath,
    Path3DError,
    Segment,
)

__all__ = ["WaypointPath", "WaypointError", "LegDepths", "MAX_TURN_DEG", "MIN_LEG_M",
           "MAX_COORD_M", "MAX_DEPTH_SLOPE_DEG", "MAX_DEPTH_CURV", "MAX_LOOPS", "turn_angle",
           "loop_turn"]

#: Sharpest turn at a waypoint [deg]: a reversal needs two waypoints (two turns of 90 deg).
MAX_TURN_DEG: float = 150.0
#: Shortest leg [m]: two consecutive waypoints closer than this are the same waypoint.
MIN_LEG_M: float = 1e-3
#: Largest |x|, |y| of a waypoint [m] (a local frame, not the globe).
MAX_COORD_M: float = 1e7
#: Steepest slope of a depth change between legs [deg] (SB_SLOPE_DEG's default).
MAX_DEPTH_SLOPE_DEG: float = 15.0
#: Largest |z''| of a depth change between legs [1/m] (under SB_CURV's default, 0.06 1/m).
MAX_DEPTH_CURV: float = 0.05
#: Most full circles of one loop (a 3600 s NAV_LOITER_TIME at 2.5 m/s on a 4.5 m radius: 319).
MAX_LOOPS: int = 10_000
#: Slack on a leg's length against its fillets [m] (rounding of R tan(turn / 2)).
_FIT_TOL_M: float = 1e-9
#: An arc or a straight shorter than this is left out [m].
_MIN_PIECE_M: float = 1e-9


class WaypointError(Path3DError):
    """A waypoint geometry the path refuses (one line); ``index``: the waypoint it names (-1:
    none in particular); ``short_leg``: the leg k too short for its fillets at this radius (a
    smaller radius may fit it), None for any other refusal."""

    def __init__(self, message: str, index: int = -1, short_leg: int | None = None) -> None:
        super().__init__(message)
        self.index = index
        self.short_leg = short_leg


def turn_angle(chi_in: float, chi_out: float) -> float:
    """The turn from course chi_in to chi_out [rad], wrapped to (-pi, pi]; > 0 clockwise seen
    from above (starboard), the sign of ``Segment.turn``."""
    d = math.remainder(chi_out - chi_in, 2.0 * math.pi)
    return math.pi if d == -math.pi else d


def loop_turn(turns: Sequence[float], i: int) -> float:
    """The turn of a loop at waypoint i (module doc): sign(Delta_j) of the first corner j > i
    (``turns``: per waypoint, 0 at the ends and at a collinear one), +1 (starboard) if none."""
    for d in turns[i + 1:]:
        if d != 0.0:
            return 1.0 if d > 0.0 else -1.0
    return 1.0


def _number(v: object) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


class LegDepths(NamedTuple):
    """The vertical plane's path of a :class:`WaypointPath` with per-leg depths (module doc):
    x_d(s) = s, z_d(s) constant per leg, blended by a smoothstep at a leg's start.

    ``starts``: per leg where its depth begins [m] (``WaypointPath.leg_starts``: s_wp[k], or the
    end of the loops at its first waypoint); ``depths``: per leg [m];
    ``blends``: per leg the blend length w_k [m] (0: none); ``before``: the depth before the
    start (s < 0) [m], from which leg 0 blends."""

    starts: tuple[float, ...]
    depths: tuple[float, ...]
    blends: tuple[float, ...]
    before: float

    def depth(self, s: float) -> tuple[float, float, float]:
        """(z_d, z_d', z_d'') at s [m, -, 1/m]: ``before`` before the start, the last leg's
        beyond the end."""
        k = bisect.bisect_right(self.starts, s) - 1
        if k < 0:
            return (self.before, 0.0, 0.0)
        z = self.depths[k]
        w = self.blends[k]
        t = (s - self.starts[k]) / w if w > 0.0 else 1.0
        if t >= 1.0:
            return (z, 0.0, 0.0)
        z_a = self.depths[k - 1] if k > 0 else self.before
        dz = z - z_a
        return (z_a + dz * t * t * (3.0 - 2.0 * t), 6.0 * dz * t * (1.0 - t) / w,
                6.0 * dz * (1.0 - 2.0 * t) / (w * w))

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        """(x_d, z_d, x_d', z_d', x_d'', z_d'') at s: an :class:`autopilot.path.Path`."""
        z, dz, ddz = self.depth(s)
        return (s, z, 1.0, dz, 0.0, ddz)


def _blend_length(dz: float) -> float:
    """The blend w [m] of a depth change dz [m] (module doc); 0 for no change."""
    a = abs(dz)
    if a == 0.0:
        return 0.0
    return max(1.5 * a / math.tan(math.radians(MAX_DEPTH_SLOPE_DEG)),
               math.sqrt(6.0 * a / MAX_DEPTH_CURV))


@dataclass(frozen=True)
class WaypointPath:
    """Straight legs through ``waypoints`` [(x_m, y_m), ...] (NED, x north, y east), each
    interior corner filleted by an arc of ``radius_m`` (see the module doc). ``depth_m``: one
    depth [m] for every leg, or one per leg (len(waypoints) - 1 values).

    ``approach_depth_m`` is set to the depth in force before the start (leg 0's when not
    given). ``loops``: ((waypoint index i, full circles N), ...) in flight order (i
    non-decreasing; several at one waypoint are flown one after the other): N circles of radius
    R at P_i (module doc). Derived: ``segments`` (the horizontal curve), ``length`` [m],
    ``s_wp`` (per waypoint the arc length of its closest point [m]), ``turns`` (per waypoint its
    turn Delta_i [rad], 0 at the ends), ``leg_depths`` (per leg [m]), ``profile``
    (:class:`LegDepths`), ``loop_spans`` (per loop its (start, end) arc length [m]: it starts
    and ends at one point on one course), ``leg_starts`` (per leg k the arc length where its
    depth begins [m]: s_wp[k], or the end of the loops at P_k).

    Raises:
        WaypointError (a Path3DError), one line naming the waypoint index: fewer than 2
            waypoints; a coordinate not a finite number or beyond MAX_COORD_M; two
            consecutive waypoints closer than MIN_LEG_M; a turn sharper than MAX_TURN_DEG; a
            leg shorter than its fillets' tangent lengths T_k + T_{k+1}; more than
            MAX_SEGMENTS segments; a radius outside [1, 1e4] m, a depth outside [0, 1e4] m or
            a depth list of the wrong length; a depth change whose blend does not fit its leg;
            a loop whose waypoint is not one of the path's, whose circle count is not an
            integer in [0, MAX_LOOPS], or out of flight order.
    """

    waypoints: tuple[tuple[float, float], ...]
    radius_m: float
    depth_m: float | tuple[float, ...] = DEFAULT_DEPTH_M
    #: the depth before the first waypoint [m] (the run-up to it), blended into leg 0's at the
    #: start of leg 0; None: leg 0's
    approach_depth_m: float | None = None
    #: ((waypoint index, full circles), ...): the loops (module doc); () none
    loops: tuple[tuple[int, int], ...] = ()
    segments: tuple[Segment, ...] = field(init=False, repr=False)
    length: float = field(init=False)
    s_wp: tuple[float, ...] = field(init=False, repr=False)
    turns: tuple[float, ...] = field(init=False, repr=False)
    leg_depths: tuple[float, ...] = field(init=False, repr=False)
    profile: LegDepths = field(init=False, repr=False)
    loop_spans: tuple[tuple[float, float], ...] = field(init=False, repr=False)
    leg_starts: tuple[float, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pts = _points(self.waypoints)
        n = len(pts)
        R = self.radius_m
        if not _number(R) or not 1.0 <= R <= 1e4:
            raise WaypointError(f"turn radius = {R!r} is not a number in [1, 10000] m")
        R = float(R)
        depths = _depths(self.depth_m, n - 1)
        loops = _loops(self.loops, n)
        # the legs: lengths, directions, courses
        lens, dirs, chis = [], [], []
        for k in range(n - 1):
            dx, dy = pts[k + 1][0] - pts[k][0], pts[k + 1][1] - pts[k][1]
            L = math.hypot(dx, dy)
            if L < MIN_LEG_M:
                raise WaypointError(f"waypoint {k + 1} coincides with waypoint {k} "
                                    f"({L:.3g} m apart, under {MIN_LEG_M:g} m)", k + 1)
            lens.append(L)
            dirs.append((dx / L, dy / L))
            chis.append(math.atan2(dy, dx))
        # the turns and their tangent lengths
        turns = [0.0] * n
        tans = [0.0] * n
        for i in range(1, n - 1):
            d = turn_angle(chis[i - 1], chis[i])
            if abs(d) > math.radians(MAX_TURN_DEG):
                raise WaypointError(f"waypoint {i}: a turn of {math.degrees(d):.1f} deg is "
                                    f"sharper than {MAX_TURN_DEG:g} deg (a reversal needs two "
                                    "waypoints)", i)
            if R * abs(d) <= _MIN_PIECE_M:  # collinear (to rounding): no arc
                d = 0.0
            turns[i] = d
            tans[i] = R * math.tan(0.5 * abs(d))
        for k in range(n - 1):
            need = tans[k] + tans[k + 1]
            if lens[k] < need - _FIT_TOL_M:
                bad = k + 1 if tans[k + 1] >= tans[k] else k
                raise WaypointError(f"waypoint {bad}: leg {k} (waypoints {k} to {k + 1}) is "
                                    f"{lens[k]:.3f} m, shorter than its fillets' {need:.3f} m "
                                    f"at radius {R:g} m", bad, k)
        segs: list[Segment] = []
        s_wp = [0.0] * n
        starts = [0.0] * n  # per waypoint: where the curve leaves it (after its loops)
        spans: list[tuple[float, float]] = []
        s = 0.0
        todo = list(loops)

        def fly_loops(i: int, px: float, py: float, chi: float) -> None:
            """The loops at waypoint i from (px, py) on course chi, at s."""
            nonlocal s
            if not (todo and todo[0][0] == i):
                starts[i] = s_wp[i]  # no loop: the leg's depth begins at s_wp
                return
            turn = loop_turn(turns, i)
            r = turn * R
            cx, cy = px - r * math.sin(chi), py + r * math.cos(chi)
            while todo and todo[0][0] == i:
                laps = todo.pop(0)[1]
                ln = 2.0 * math.pi * R * laps
                if laps > 0:
                    segs.append(Segment(1, s, ln, px, py, chi, cx, cy, R, turn, 2 * i - 1))
                spans.append((s, s + ln))
                s += ln
            starts[i] = s

        fly_loops(0, pts[0][0], pts[0][1], chis[0])
        for k in range(n - 1):
            (ux, uy), chi = dirs[k], chis[k]
            x0, y0 = pts[k][0] + tans[k] * ux, pts[k][1] + tans[k] * uy
            ls = max(0.0, lens[k] - tans[k] - tans[k + 1])
            if ls > _MIN_PIECE_M:
                segs.append(Segment(0, s, ls, x0, y0, chi, 0.0, 0.0, 0.0, 0.0, 2 * k))
                s += ls
            i = k + 1
            if i == n - 1:
                s_wp[i] = s
                fly_loops(i, pts[i][0], pts[i][1], chi)
                break
            d = turns[i]
            la = R * abs(d)
            if d == 0.0:  # collinear: no arc, the waypoint is on the curve
                s_wp[i] = s
                fly_loops(i, pts[i][0], pts[i][1], chi)
                continue
            turn = 1.0 if d > 0.0 else -1.0
            ax, ay = pts[i][0] - tans[i] * ux, pts[i][1] - tans[i] * uy
            # the centre: R to starboard (turn +1) or port of the arc's start
            # (Segment's point: (cx + r sin chi, cy - r cos chi), r = turn R)
            r = turn * R
            cx, cy = ax - r * math.sin(chi), ay + r * math.cos(chi)
            segs.append(Segment(1, s, la, ax, ay, chi, cx, cy, R, turn, 2 * k + 1))
            s_wp[i] = s + 0.5 * la
            s += la
            # the loops start at the fillet's end B_i, on the outgoing course
            fly_loops(i, pts[i][0] + tans[i] * dirs[i][0], pts[i][1] + tans[i] * dirs[i][1],
                      chis[i])
        if len(segs) > MAX_SEGMENTS:
            # the waypoint whose leg or turn is the first segment beyond the limit
            bad = segs[MAX_SEGMENTS].label // 2 + 1
            raise WaypointError(f"waypoint {bad}: the path has {len(segs)} segments, more "
                                f"than {MAX_SEGMENTS} ({n} waypoints)", bad)
        before = depths[0] if self.approach_depth_m is None else self.approach_depth_m
        if not _number(before) or not 0.0 <= before <= 1e4:
            raise WaypointError(f"waypoint 0: the approach depth = {before!r} is not a number "
                                "in [0, 10000] m", 0)
        before = float(before)
        blends = [0.0] * (n - 1)
        for k in range(n - 1):
            z_a = depths[k - 1] if k > 0 else before
            w = _blend_length(depths[k] - z_a)
            room = s_wp[k + 1] - starts[k]
            if w > room + _FIT_TOL_M:
                raise WaypointError(f"waypoint {k}: the depth change {z_a:g} -> "
                                    f"{depths[k]:g} m needs {w:.1f} m of leg {k}, which has "
                                    f"{room:.1f} m (slope <= {MAX_DEPTH_SLOPE_DEG:g} deg)", k)
            blends[k] = w
        object.__setattr__(self, "waypoints", pts)
        object.__setattr__(self, "radius_m", R)
        object.__setattr__(self, "segments", tuple(segs))
        object.__setattr__(self, "length", s)
        object.__setattr__(self, "s_wp", tuple(s_wp))
        object.__setattr__(self, "turns", tuple(turns))
        object.__setattr__(self, "leg_depths", depths)
        object.__setattr__(self, "approach_depth_m", before)
        object.__setattr__(self, "loops", loops)
        object.__setattr__(self, "loop_spans", tuple(spans))
        object.__setattr__(self, "leg_starts", tuple(starts[:-1]))
        object.__setattr__(self, "profile",
                           LegDepths(tuple(starts[:-1]), depths, tuple(blends), before))

    def depth(self, s: float) -> tuple[float, float, float]:
        """(z_d, z_d', z_d'') at the arc length s [m, -, 1/m] (module doc)."""
        return self.profile.depth(s)

    def horizontal(self) -> HorizontalPath:
        """The horizontal curve as a :class:`autopilot.path3d.HorizontalPath`."""
        return HorizontalPath(self.segments, tuple(sg.s0 for sg in self.segments))

    def vertical(self) -> DepthProfile | LegDepths:
        """The vertical plane's path: a DepthProfile (z0, slope 0) when every leg has the same
        depth, else the :class:`LegDepths` profile."""
        d = self.leg_depths
        if all(z == d[0] for z in d) and self.approach_depth_m == d[0]:
            return DepthProfile(d[0], 0.0)
        return self.profile

    def leg_at(self, s: float) -> int:
        """The leg k whose span [leg_starts[k], leg_starts[k+1]) holds s (0 before the start,
        the last beyond the end; a loop belongs to the leg that led to it)."""
        k = bisect.bisect_right(self.leg_starts, s) - 1
        return min(max(k, 0), len(self.waypoints) - 2)


def _points(wps: Iterable[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    try:
        raw = list(wps)
    except TypeError:
        raise WaypointError(f"waypoints = {wps!r} is not a sequence of (x, y)") from None
    if len(raw) < 2:
        raise WaypointError(f"{len(raw)} waypoint(s): a path needs at least 2", len(raw) - 1)
    out = []
    for i, p in enumerate(raw):
        try:
            x, y = p
        except (TypeError, ValueError):
            raise WaypointError(f"waypoint {i} = {p!r} is not an (x, y) pair", i) from None
        if not (_number(x) and _number(y)):
            raise WaypointError(f"waypoint {i} = ({x!r}, {y!r}): not finite numbers", i)
        if abs(x) > MAX_COORD_M or abs(y) > MAX_COORD_M:
            raise WaypointError(f"waypoint {i} = ({x:g}, {y:g}) m is beyond "
                                f"{MAX_COORD_M:g} m", i)
        out.append((float(x), float(y)))
    return tuple(out)


def _depths(depth_m: object, n_legs: int) -> tuple[float, ...]:
    if isinstance(depth_m, (list, tuple)):
        if len(depth_m) != n_legs:
            raise WaypointError(f"{len(depth_m)} depths for {n_legs} legs")
        ds = tuple(depth_m)
    else:
        ds = (depth_m,) * n_legs
    for k, z in enumerate(ds):
        if not _number(z) or not 0.0 <= z <= 1e4:
            raise WaypointError(f"waypoint {k + 1}: the depth of leg {k} = {z!r} is not a "
                                "number in [0, 10000] m", k + 1)
    return tuple(float(z) for z in ds)


def _loops(loops: object, n: int) -> tuple[tuple[int, int], ...]:
    try:
        raw = [tuple(lp) for lp in loops]  # type: ignore[union-attr]
    except TypeError:
        raise WaypointError(f"loops = {loops!r} is not a sequence of (waypoint, circles)") \
            from None
    out: list[tuple[int, int]] = []
    for lp in raw:
        ok = len(lp) == 2 and all(not isinstance(v, bool) and isinstance(v, int) for v in lp)
        if not ok or not 0 <= lp[0] < n or not 0 <= lp[1] <= MAX_LOOPS:
            raise WaypointError(f"loop {lp!r}: not (a waypoint index in [0, {n - 1}], full "
                                f"circles in [0, {MAX_LOOPS}])")
        if out and lp[0] < out[-1][0]:
            raise WaypointError(f"loop {lp!r} at waypoint {lp[0]} comes after one at waypoint "
                                f"{out[-1][0]}: loops go in flight order", lp[0])
        out.append((int(lp[0]), int(lp[1])))
    return tuple(out)
