"""Parameterised vertical-plane paths p_d(s) = [x_d(s), z_d(s)] (Section II-B of the paper).

A path supplies its point and first two derivatives with respect to the path parameter s; the
tangent angle (5), the curvature and |p_d'| follow from them in :func:`path_frame`. z is positive
down (depth), as in the paper's kinematics (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from .params import SHARED

__all__ = ["Path", "PathPoint", "SinusoidPath", "StraightPath", "path_frame", "PATH_EPS"]

#: |p_d'| is floored at this value where it divides (m per unit of s; shared.toml const.PATH_EPS).
PATH_EPS: float = SHARED.consts["PATH_EPS"]
_P40 = SHARED.sinusoid  # the defaults of (40), shared.toml [path.sinusoid]


#: NamedTuples of the hot path are built with tuple.__new__ (the generated __new__ is a Python
#: function call); same fields, same order
_tnew = tuple.__new__


class PathPoint(NamedTuple):
    """Geometry at one s: the point [m], its tangent angle v_d (5) [rad], curvature kappa [1/m]
    such that v_d_dot = kappa * s_dot * |p_d'| (6), and |p_d'| [m per unit s]."""

    x_d: float
    z_d: float
    v_d: float
    kappa: float
    norm_dp: float


class Path(Protocol):
    """Interface of a path: p_d(s) and its first and second derivatives in s."""

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        """Return (x_d, z_d, x_d', z_d', x_d'', z_d'') at s [m, m/unit s, m/unit s^2]."""
        ...


@dataclass(frozen=True)
class SinusoidPath:
    """The paper's path (40): x_d = a s, z_d = z0 + b sin(omega s). The defaults are the paper's
    values (a = 1.5, z0 = 20, b = 1.5, omega = 0.1), from autopilot/data/shared.toml."""

    a: float = _P40["a"]  # m per unit s
    z0: float = _P40["z0"]  # m
    b: float = _P40["b"]  # m
    omega: float = _P40["omega"]  # rad per unit s

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        sn = math.sin(self.omega * s)
        cs = math.cos(self.omega * s)
        return (
            self.a * s,
            self.z0 + self.b * sn,
            self.a,
            self.b * self.omega * cs,
            0.0,
            -self.b * self.omega * self.omega * sn,
        )


@dataclass(frozen=True)
class StraightPath:
    """A straight line through (x0, z0) with direction (cos g, -sin g): g > 0 climbs."""

    x0: float = 0.0
    z0: float = 20.0
    gamma: float = 0.0  # rad

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        c, sg = math.cos(self.gamma), math.sin(self.gamma)
        return (self.x0 + c * s, self.z0 - sg * s, c, -sg, 0.0, 0.0)


def path_frame(path: Path, s: float) -> PathPoint:
    """Tangent angle (5), curvature and |p_d'| of ``path`` at ``s``.

    v_d = -atan2(z_d', x_d') is (5) written with atan2 so that it holds in every quadrant;
    kappa = -(x_d' z_d'' - z_d' x_d'') / |p_d'|^3 is the curvature with the sign that makes (6)
    hold.
    """
    x_d, z_d, dx, dz, ddx, ddz = path.derivs(s)
    n2 = dx * dx + dz * dz
    norm = math.sqrt(n2)
    if norm < PATH_EPS:
        norm = PATH_EPS
    v_d = -math.atan2(dz, dx)  # (5)
    kappa = -(dx * ddz - dz * ddx) / (norm * norm * norm)  # (6)
    return _tnew(PathPoint, (x_d, z_d, v_d, kappa, norm))
