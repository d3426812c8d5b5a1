"""The range sensors in 3-D: the altimeter and Janus DVL beams (and, with
``RangeSensorModel.forward``, the forward-looking sonar's rays: the 2-D stream's
:class:`~sim_plant.models.rangers.ForwardSonar`, cast here through the whole attitude, so its
cone lies in the body's vertical plane and rolls with it) over a seabed b(x, y).

Frames: NED, x north, y east, z DOWN positive [m]; roll phi, pitch theta (nose up positive), yaw
psi [rad]. A beam of tilt b from body z and azimuth a (0 forward, pi/2 starboard) points along
u = (sin b cos a, sin b sin a, cos b) in body axes and along R(phi, theta, psi) u in NED, with
R = Rz(psi) Ry(theta) Rx(phi) the zyx-Euler body-to-NED rotation (Fossen's convention).

Positive roll (starboard down) swings the starboard beam towards the vertical: over a flat
bottom at altitude H, the starboard beam's range is H / cos(b - phi), the port beam's
H / cos(b + phi), the fore/aft beams' H / (cos b cos phi) at zero pitch.

With phi = psi = 0 over an extruded seabed (:meth:`Seabed2D.from_profile`) everything here
equals its 1-D counterpart in :mod:`sim_plant.models.rangers` bit for bit:
:func:`beam_direction3` vs :func:`~sim_plant.models.rangers.beam_direction`, :func:`cast3` vs
:func:`~sim_plant.models.rangers.cast` (same march, knots, bisection and interpolation, in the
same arithmetic order) and :class:`RangeStream3` vs :class:`~sim_plant.models.rangers.RangeStream`
(the same random streams, draws and reading logic).
"""

from __future__ import annotations

import math

import numpy as np

from sim_plant.models.rangers import (
    MARCH_STEP_M,
    TOL_M,
    Beam,
    RangeSensorModel,
    RangeStream,
    Reading,
)
from sim_plant.models.seabed2d import Seabed2D

__all__ = ["RangeStream3", "beam_direction3", "cast3", "stream3"]

_CHUNK = 256  # samples per march chunk (as rangers; the result does not depend on it)


def beam_direction3(phi: float, theta: float, psi: float, beam: Beam) -> tuple[float, float, float]:
    """The beam's unit direction (dx, dy, dz) in NED at roll ``phi``, pitch ``theta``, yaw
    ``psi`` [rad]: R(phi, theta, psi) (sin b cos a, sin b sin a, cos b), zyx Euler.

    Applied as roll, then pitch, then yaw; with phi = psi = 0, (dx, dz) is bit-identical to
    ``rangers.beam_direction(theta, beam)`` (the same products and sums in the same order; the
    roll and yaw terms multiply by exactly 0.0 and 1.0).
    """
    sb, cb = math.sin(beam.tilt_rad), math.cos(beam.tilt_rad)
    fwd = sb * math.cos(beam.azimuth_rad)
    stbd = sb * math.sin(beam.azimuth_rad)
    sf, cf = math.sin(phi), math.cos(phi)
    vy = cf * stbd - sf * cb  # roll about body x
    vz = sf * stbd + cf * cb
    st, ct = math.sin(theta), math.cos(theta)
    vx = ct * fwd + st * vz  # pitch about y
    dz = -st * fwd + ct * vz
    sp, cp = math.sin(psi), math.cos(psi)
    return cp * vx - sp * vy, sp * vx + cp * vy, dz  # yaw about z


def _crossings(seabed2d: Seabed2D, x: float, y: float, dx: float, dy: float,
               r_max: float) -> np.ndarray | None:
    """The ranges [m] in (0, r_max) where the ray crosses a knot's x (profile) or a grid line
    (grid), None when there are none (an analytic seabed, or no line within reach)."""
    if seabed2d.profile is not None:
        s = seabed2d.profile
        if not (s.knots and dx != 0.0):
            return None
        xa = s.xs_array
        x_end = x + dx * r_max
        lo, hi = (x, x_end) if dx > 0 else (x_end, x)
        inside = xa[(xa > lo) & (xa < hi)]
        return (inside - x) / dx if inside.size else None
    g = seabed2d.grid
    if g is None:
        return None
    parts = []
    for p0, d, axis in ((x, dx, g.xs), (y, dy, g.ys)):
        if d == 0.0:
            continue
        p_end = p0 + d * r_max
        lo, hi = (p0, p_end) if d > 0 else (p_end, p0)
        inside = axis[(axis > lo) & (axis < hi)]
        if inside.size:
            parts.append((inside - p0) / d)
    return np.concatenate(parts) if parts else None


def cast3(seabed2d: Seabed2D, x: float, y: float, z: float, phi: float, theta: float,
          psi: float, beam: Beam) -> float | None:
    """Slant range [m] from (x, y, z) [m] along ``beam`` at attitude (phi, theta, psi) [rad] to
    the seabed b(x, y).

    0.0 when (x, y, z) is at or below the bottom; None when the beam points upward (dz < 0) or
    does not reach the bottom within ``beam.r_max_m``. The ray is marched in steps of at most
    :data:`~sim_plant.models.rangers.MARCH_STEP_M`, with the points where it crosses a knot's x
    (extruded knot profile) or a grid line (grid) added, so no cliff or cell is skipped; the
    first bracket is bisected to :data:`~sim_plant.models.rangers.TOL_M` and the range
    interpolated linearly within it (exact on a plane; within a bilinear cell the error is of
    order curvature x TOL_M^2). Over ``Seabed2D.from_profile(s)`` with phi = psi = 0 the result
    is ``rangers.cast(s, x, z, theta, beam)`` exactly.
    """
    b0 = seabed2d.depth(x, y)
    if z >= b0:
        return 0.0
    dx, dy, dz = beam_direction3(phi, theta, psi, beam)
    if dz < 0.0:
        return None
    r_max = beam.r_max_m
    n = max(1, math.ceil(r_max / MARCH_STEP_M))
    grid = np.linspace(0.0, r_max, n + 1)
    extra = _crossings(seabed2d, x, y, dx, dy, r_max)
    if extra is not None:
        grid = np.union1d(grid, extra)
    g_prev, r_prev = z - b0, 0.0
    for start in range(1, grid.size, _CHUNK):
        r = grid[start:start + _CHUNK]
        g = z + dz * r - seabed2d.depth_array(x + dx * r, y + dy * r)
        hit = np.flatnonzero(g >= 0.0)
        if hit.size:
            i = int(hit[0])
            if i:
                r_prev, g_prev = float(r[i - 1]), float(g[i - 1])
            return _refine3(seabed2d, x, y, z, dx, dy, dz, r_prev, g_prev, float(r[i]),
                            float(g[i]))
        r_prev, g_prev = float(r[-1]), float(g[-1])
    return None


def _refine3(seabed2d: Seabed2D, x: float, y: float, z: float, dx: float, dy: float,
             dz: float, lo: float, g_lo: float, hi: float, g_hi: float) -> float:
    """Bisect g(r) = z + dz r - b(x + dx r, y + dy r) on [lo, hi] (g_lo < 0 <= g_hi) to TOL_M,
    then interpolate linearly within the last bracket (as rangers._refine)."""
    while hi - lo > TOL_M:
        mid = 0.5 * (lo + hi)
        g = z + dz * mid - seabed2d.depth(x + dx * mid, y + dy * mid)
        if g >= 0.0:
            hi, g_hi = mid, g
        else:
            lo, g_lo = mid, g
    return lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)


class RangeStream3(RangeStream):
    """The readings of a :class:`RangeSensorModel` over a :class:`Seabed2D`, one call per
    control step: ``stream(t, x, y, z, phi, theta, psi)`` with the TRUE state at t = k h [s]
    (positions [m], attitude [rad]) returns the readings delivered at this step, sorted by
    (t_meas, ident): rates, latency, noise, dropouts, outliers, lost windows and the DVL
    altitude (DVL_ALTITUDE_ID: the shortest DVL beam's range x cos(tilt), as RangeStream: the
    body-frame vertical, not corrected for roll or pitch) exactly as
    :class:`~sim_plant.models.rangers.RangeStream`, whose scheduling it inherits; only the true
    range comes from :func:`cast3`. Same model and seed -> the same random draws, so with
    phi = psi = 0 over an extruded seabed the readings equal RangeStream's.

    Raises:
        ValueError: at construction, h not finite and > 0 or a rate above 1 / h; at a call, t
            not finite or earlier than the previous call's.
    """

    def __init__(self, model: RangeSensorModel, seabed2d: Seabed2D, h: float) -> None:
        super().__init__(model, seabed2d, h)  # type: ignore[arg-type]  # self.seabed unused
        self.seabed2d = seabed2d
        self._pose3 = (0.0, 0.0, 0.0)  # (y [m], phi, psi [rad]) of the current call

    def __call__(self, t: float, x: float, y: float, z: float,  # type: ignore[override]
                 phi: float, theta: float, psi: float) -> list[Reading]:
        self._pose3 = (y, phi, psi)
        return super().__call__(t, x, z, theta)

    def _true_range(self, beam: Beam, x: float, z: float, theta: float) -> float | None:
        """The true slant range [m] of ``beam`` from the whole pose over b(x, y) (cast3; the
        draws and the noise logic are RangeStream's own)."""
        y, phi, psi = self._pose3
        return cast3(self.seabed2d, x, y, z, phi, theta, psi, beam)


def stream3(model: RangeSensorModel, seabed2d: Seabed2D, h: float) -> RangeStream3:
    """A 3-D reading stream of ``model`` over ``seabed2d`` for the control period ``h`` [s].

    Raises:
        ValueError: h not finite and > 0, or a rate above the control rate 1 / h.
    """
    return RangeStream3(model, seabed2d, h)
