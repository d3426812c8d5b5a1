"""Three-dimensional paths: a horizontal curve (x_d(s), y_d(s)) parameterised by its arc length s
[m], and a depth profile z_d(s) along it (issue 24; the paper's future work, Section V).

The 3-D autopilot (:mod:`autopilot.core3d`) flies the two planes with the paper's law each:

* the **horizontal plane** follows :meth:`Path3D.horizontal`, a :class:`autopilot.path.Path`
  whose second coordinate is y (east): the mirror of the vertical plane (z' = y, theta' = -psi;
  :mod:`autopilot.core3d`). Its tangent angle (5) is v_d = -chi_d, the path's course with the
  sign of the mirror, and its curvature (6) the horizontal curvature;
* the **vertical plane** follows :meth:`Path3D.vertical`, the depth profile over the
  along-track distance xi: x_d(s) = s, z_d(s) (the paper's p_d(s) = [x_d, z_d], with x the
  distance along the horizontal path instead of a straight x).

Paths:

* :class:`Lawnmower`: ``LEGS`` legs of ``LENGTH_M``, the first along +x from the origin, the
  next alternating (-x, +x, ...), ``SPACING_M`` apart towards +y, joined by turns of
  ``RADIUS_M``: a 90 deg arc, a straight of SPACING - 2 RADIUS along +y, a 90 deg arc (the
  spacing must be at least twice the radius). A survey line pattern.
* :class:`Helix`: a circle of radius R about (cx, cy), flown clockwise seen from above
  (starboard turns) or anticlockwise, descending (or climbing) at a constant flight-path angle.

The curves are C1 (tangent continuous) with piecewise-constant curvature; beyond the ends they
continue straight along the end tangents (the guidance never runs off a path). Frames: NED, x
north, y east, z down [m]; courses chi clockwise from +x [rad].
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from .params import SHARED

__all__ = ["Path3D", "Segment", "Lawnmower", "Helix", "HorizontalPath", "DepthProfile",
           "Path3DError", "parse_path3d", "MAX_SEGMENTS", "DEFAULT_DEPTH_M"]

#: Most segments a path may have (the C mirror's fixed array: no heap).
MAX_SEGMENTS: int = SHARED.limits["P3_MAX_SEG"]
#: The depth of a path without a seabed to follow [m]: the paper's path depth z0 of (40).
DEFAULT_DEPTH_M: float = SHARED.sinusoid["z0"]

_tnew = tuple.__new__


class Path3DError(ValueError):
    """A path specification is malformed or geometrically impossible (one line)."""


class Segment(NamedTuple):
    """One piece of the horizontal curve, from arc length s0 [m] over ``length`` [m].

    kind 0, a straight: from (x0, y0) [m] at course chi0 [rad]. kind 1, an arc: from (x0, y0)
    at course chi0 about the centre (cx, cy) [m], radius ``radius`` [m], turning ``turn``
    (+1 clockwise seen from above, a starboard turn; -1 anticlockwise). ``label``: the leg or
    turn it belongs to (even: leg 0, 2, 4 ...; odd: the turn after a leg)."""

    kind: int
    s0: float
    length: float
    x0: float
    y0: float
    chi0: float
    cx: float
    cy: float
    radius: float
    turn: float
    label: int


def _point(sg: Segment, sig: float) -> tuple[float, float, float, float, float, float]:
    """(x, y, x', y', x'', y'') of segment ``sg`` at the arc length ``sig`` [m] from its start."""
    if sg.kind == 0:
        c, s = math.cos(sg.chi0), math.sin(sg.chi0)
        return (sg.x0 + c * sig, sg.y0 + s * sig, c, s, 0.0, 0.0)
    k = sg.turn / sg.radius
    chi = sg.chi0 + k * sig
    c, s = math.cos(chi), math.sin(chi)
    r = sg.turn * sg.radius
    return (sg.cx + r * s, sg.cy - r * c, c, s, -k * s, k * c)


class Path3D(Protocol):
    """Interface of a 3-D path: its segments (the horizontal curve) and depth profile."""

    @property
    def segments(self) -> tuple[Segment, ...]: ...

    @property
    def length(self) -> float: ...

    def depth(self, s: float) -> tuple[float, float, float]:
        """(z_d, z_d', z_d'') at the arc length s [m, -, 1/m]."""
        ...


class HorizontalPath(NamedTuple):
    """The horizontal curve of a 3-D path as an :class:`autopilot.path.Path` in (x, y): the
    horizontal plane's path in the mirror of :mod:`autopilot.core3d`."""

    segments: tuple[Segment, ...]
    starts: tuple[float, ...]

    def locate(self, s: float) -> int:
        """The index of the segment that holds arc length s (the first before 0, the last
        beyond the end)."""
        i = bisect.bisect_right(self.starts, s) - 1
        return 0 if i < 0 else i

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        """(x_d, y_d, x_d', y_d', x_d'', y_d'') at s [m]; straight beyond the ends."""
        sgs = self.segments
        i = self.locate(s)
        sg = sgs[i]
        sig = s - sg.s0
        if sig < 0.0 or (i == len(sgs) - 1 and sig > sg.length):
            # beyond an end: the tangent line at that end
            at = 0.0 if sig < 0.0 else sg.length
            x, y, dx, dy, _, _ = _point(sg, at)
            d = sig - at
            return (x + dx * d, y + dy * d, dx, dy, 0.0, 0.0)
        return _point(sg, sig)


class DepthProfile(NamedTuple):
    """The vertical plane's path: x_d(s) = s (the along-track distance), z_d(s) = z0 + tan(g) s
    (a constant flight-path angle g; 0: constant depth)."""

    z0: float
    slope: float  # dz_d/ds, tan of the flight-path angle (positive: descending)

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        return (s, self.z0 + self.slope * s, 1.0, self.slope, 0.0, 0.0)


def _checked(name: str, v: float, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise Path3DError(f"{name} = {v!r} is not a finite number")
    if not lo <= v <= hi:
        raise Path3DError(f"{name} = {v:g} is outside [{lo:g}, {hi:g}]")
    return float(v)


@dataclass(frozen=True)
class Lawnmower:
    """Survey lines (see the module doc). Units m; ``depth_m``: the depth of the lines (the
    bottom-following set-point replaces it when the vehicle follows the seabed).

    Raises:
        Path3DError: a value not finite or out of range, fewer than 1 leg, more legs than
            MAX_SEGMENTS allows, or a spacing under twice the radius.
    """

    legs: int
    leg_m: float
    spacing_m: float
    radius_m: float
    depth_m: float = DEFAULT_DEPTH_M
    segments: tuple[Segment, ...] = field(init=False, repr=False)
    length: float = field(init=False)

    def __post_init__(self) -> None:
        if isinstance(self.legs, bool) or not isinstance(self.legs, int):
            raise Path3DError(f"legs = {self.legs!r} is not an integer")
        n_max = (MAX_SEGMENTS + 3) // 4
        if not 1 <= self.legs <= n_max:
            raise Path3DError(f"legs = {self.legs} is outside [1, {n_max}]")
        L = _checked("leg length", self.leg_m, 1.0, 1e5)
        S = _checked("spacing", self.spacing_m, 0.0, 1e5)
        R = _checked("radius", self.radius_m, 1.0, 1e4)
        _checked("depth", self.depth_m, 0.0, 1e4)
        if self.legs > 1 and S < 2.0 * R:
            raise Path3DError(f"spacing {S:g} m is under twice the turn radius ({2 * R:g} m): "
                              "the turn cannot join the legs")
        segs: list[Segment] = []
        s = 0.0
        x, y = 0.0, 0.0
        for i in range(self.legs):
            chi = 0.0 if i % 2 == 0 else math.pi
            segs.append(Segment(0, s, L, x, y, chi, 0.0, 0.0, 0.0, 0.0, 2 * i))
            s += L
            x += L if i % 2 == 0 else -L
            if i == self.legs - 1:
                break
            # the turn: clockwise (+1) after a +x leg, anticlockwise (-1) after a -x leg
            turn = 1.0 if i % 2 == 0 else -1.0
            q = 0.5 * math.pi * R
            # first arc: course chi -> pi/2, centre R to the +y side
            segs.append(Segment(1, s, q, x, y, chi, x, y + R, R, turn, 2 * i + 1))
            s += q
            y += R
            x += R if i % 2 == 0 else -R
            gap = S - 2.0 * R
            if gap > 0.0:
                segs.append(Segment(0, s, gap, x, y, 0.5 * math.pi, 0.0, 0.0, 0.0, 0.0,
                                    2 * i + 1))
                s += gap
                y += gap
            # second arc: course pi/2 -> the next leg's
            cx = x - R if i % 2 == 0 else x + R
            segs.append(Segment(1, s, q, x, y, 0.5 * math.pi, cx, y, R, turn, 2 * i + 1))
            s += q
            x, y = cx, y + R
        object.__setattr__(self, "segments", tuple(segs))
        object.__setattr__(self, "length", s)

    def depth(self, s: float) -> tuple[float, float, float]:
        return (self.depth_m, 0.0, 0.0)

    def horizontal(self) -> HorizontalPath:
        return HorizontalPath(self.segments, tuple(sg.s0 for sg in self.segments))

    def vertical(self) -> DepthProfile:
        return DepthProfile(self.depth_m, 0.0)


@dataclass(frozen=True)
class Helix:
    """A helix: a circle of ``radius_m`` about (cx, cy) [m] entered at (0, 0) on course
    ``chi0_deg`` [deg], turning ``turn`` (+1 clockwise seen from above, -1 anticlockwise),
    ``turns`` full circles, from ``depth_m`` at a flight-path angle ``gamma_deg`` [deg]
    (positive: descending)."""

    radius_m: float
    turns: float = 1.0
    gamma_deg: float = 0.0
    depth_m: float = DEFAULT_DEPTH_M
    turn: float = 1.0
    chi0_deg: float = 0.0
    segments: tuple[Segment, ...] = field(init=False, repr=False)
    length: float = field(init=False)

    def __post_init__(self) -> None:
        R = _checked("radius", self.radius_m, 1.0, 1e4)
        n = _checked("turns", self.turns, 0.01, 1000.0)
        _checked("flight-path angle", self.gamma_deg, -45.0, 45.0)
        _checked("depth", self.depth_m, 0.0, 1e4)
        if self.turn not in (1.0, -1.0):
            raise Path3DError(f"turn = {self.turn!r} must be +1 or -1")
        chi = math.radians(_checked("course", self.chi0_deg, -360.0, 360.0))
        # the centre: R to starboard (turn +1) or port of the entry point
        cx, cy = -self.turn * R * math.sin(chi), self.turn * R * math.cos(chi)
        ln = 2.0 * math.pi * R * n
        object.__setattr__(self, "segments",
                           (Segment(1, 0.0, ln, 0.0, 0.0, chi, cx, cy, R, self.turn, 1),))
        object.__setattr__(self, "length", ln)

    def depth(self, s: float) -> tuple[float, float, float]:
        t = math.tan(math.radians(self.gamma_deg))
        return (self.depth_m + t * s, t, 0.0)

    def horizontal(self) -> HorizontalPath:
        return HorizontalPath(self.segments, (0.0,))

    def vertical(self) -> DepthProfile:
        return DepthProfile(self.depth_m, math.tan(math.radians(self.gamma_deg)))


def parse_path3d(spec: str, depth_m: float = DEFAULT_DEPTH_M) -> Lawnmower | Helix:
    """A path from its command-line form: ``lawnmower:LEGS,LENGTH_M,SPACING_M,RADIUS_M`` or
    ``helix:RADIUS_M,TURNS[,GAMMA_DEG]``.

    Raises:
        Path3DError: an unknown kind, a wrong number of fields, a field that is not a number
            (LEGS: an integer), or a geometry the path refuses.
    """
    kind, _, rest = str(spec).strip().partition(":")
    fields_ = [f.strip() for f in rest.split(",")] if rest else []

    def nums(n_min: int, n_max: int, form: str) -> list[float]:
        if not n_min <= len(fields_) <= n_max:
            raise Path3DError(f"path {spec!r}: expected {form}")
        out = []
        for f in fields_:
            try:
                v = float(f)
            except ValueError:
                raise Path3DError(f"path {spec!r}: {f!r} is not a number ({form})") from None
            out.append(v)
        return out

    if kind == "lawnmower":
        form = "lawnmower:LEGS,LENGTH_M,SPACING_M,RADIUS_M"
        legs, L, S, R = nums(4, 4, form)
        if legs != int(legs):
            raise Path3DError(f"path {spec!r}: LEGS = {fields_[0]} is not an integer")
        return Lawnmower(int(legs), L, S, R, depth_m)
    if kind == "helix":
        form = "helix:RADIUS_M,TURNS[,GAMMA_DEG]"
        v = nums(2, 3, form)
        return Helix(v[0], v[1], v[2] if len(v) > 2 else 0.0, depth_m)
    raise Path3DError(f"path {spec!r}: unknown kind {kind!r} (lawnmower:LEGS,LENGTH_M,"
                      "SPACING_M,RADIUS_M or helix:RADIUS_M,TURNS[,GAMMA_DEG])")
