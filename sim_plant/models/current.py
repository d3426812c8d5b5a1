"""A horizontal ocean current: a constant velocity in the earth frame plus an optional slow,
bounded random walk, a deterministic function of time.

Earth frame NED: x north, y east, z down. ``direction_deg`` is the direction the water flows TO,
clockwise from +x (north): 0 flows north (+x), 90 east (+y). The current has no vertical part.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from .plant import PlantError

__all__ = ["Current", "CURRENT_MAX_M_S"]

#: Largest current speed accepted [m/s] (the REMUS 100 cruises at 1.25 m/s; 5 m/s is beyond the
#: strongest tidal streams).
CURRENT_MAX_M_S = 5.0

#: The walk's knots are generated in blocks of this many (lazily, as t grows).
_BLOCK = 64


@dataclass(frozen=True)
class Current:
    """A current of ``speed_m_s`` [m/s] flowing to ``direction_deg`` [deg] (clockwise from +x,
    NED), plus a random walk of its two horizontal components.

    The walk: knots every ``walk_tau_s`` [s], starting at 0 at t = 0; from one knot to the next
    each component (north, east) changes by a Gaussian step of standard deviation
    ``walk_sd_m_s`` [m/s], reflected at +-``walk_max_m_s`` (None: 3 walk_sd_m_s), so it is
    bounded; the velocity is linear between knots (continuous, so the RK4 stages of a plant see a
    well-defined value at any t). The steps come from ``random.Random(seed).random()`` (whose
    sequence Python keeps stable across versions) through Box-Muller: two runs with the same seed
    are bit-identical. ``walk_sd_m_s = 0`` (the default): a constant current.

    Raises:
        PlantError (a ValueError): a field is not a finite number; speed_m_s negative or above
            CURRENT_MAX_M_S; walk_sd_m_s or walk_max_m_s negative; walk_tau_s not positive;
            speed_m_s + sqrt(2) walk_max_m_s (the largest speed the walk can reach) above
            CURRENT_MAX_M_S; seed not an integer.
    """

    speed_m_s: float = 0.0
    direction_deg: float = 0.0
    walk_sd_m_s: float = 0.0
    walk_tau_s: float = 20.0
    seed: int = 0
    walk_max_m_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "direction_deg", "walk_sd_m_s", "walk_tau_s", "walk_max_m_s"):
            v = getattr(self, name)
            if v is None and name == "walk_max_m_s":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PlantError(f"current {name} = {v!r} is not a finite number")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise PlantError(f"current seed = {self.seed!r} is not an integer")
        if self.speed_m_s < 0:
            raise PlantError(f"current speed {self.speed_m_s:g} m/s must not be negative")
        if self.speed_m_s > CURRENT_MAX_M_S:
            raise PlantError(f"current speed {self.speed_m_s:g} m/s is above "
                             f"{CURRENT_MAX_M_S:g} m/s")
        if self.walk_sd_m_s < 0:
            raise PlantError(f"current walk_sd_m_s = {self.walk_sd_m_s:g} must not be negative")
        if not self.walk_tau_s > 0:
            raise PlantError(f"current walk_tau_s = {self.walk_tau_s:g} s must be positive")
        if self.walk_max_m_s is not None and self.walk_max_m_s < 0:
            raise PlantError(f"current walk_max_m_s = {self.walk_max_m_s:g} must not be negative")
        top = self.speed_m_s + math.sqrt(2.0) * self.walk_bound
        if top > CURRENT_MAX_M_S:
            raise PlantError(f"current speed {self.speed_m_s:g} m/s with its walk (up to "
                             f"{top:.3g} m/s) may exceed {CURRENT_MAX_M_S:g} m/s")
        d = math.radians(self.direction_deg)
        object.__setattr__(self, "_base", (self.speed_m_s * math.cos(d),
                                           self.speed_m_s * math.sin(d)))
        object.__setattr__(self, "_knots", [(0.0, 0.0)])
        object.__setattr__(self, "_rng", random.Random(self.seed))

    @property
    def walk_bound(self) -> float:
        """The bound on each walk component [m/s] (walk_max_m_s, or 3 walk_sd_m_s)."""
        return 3.0 * self.walk_sd_m_s if self.walk_max_m_s is None else float(self.walk_max_m_s)

    @property
    def is_constant(self) -> bool:
        """True when the current does not vary (no walk)."""
        return self.walk_sd_m_s == 0.0 or self.walk_bound == 0.0

    def _extend(self, k: int) -> list[tuple[float, float]]:
        """The knot list, generated at least up to index k."""
        knots: list[tuple[float, float]] = self.__dict__["_knots"]
        rng: random.Random = self.__dict__["_rng"]
        sd, bound = self.walk_sd_m_s, self.walk_bound
        while len(knots) <= k:
            for _ in range(_BLOCK):
                # Box-Muller from the stable random() stream: two standard normals
                u1 = 1.0 - rng.random()  # (0, 1]
                u2 = rng.random()
                rad = math.sqrt(-2.0 * math.log(u1))
                g1, g2 = rad * math.cos(2.0 * math.pi * u2), rad * math.sin(2.0 * math.pi * u2)
                n0, e0 = knots[-1]
                knots.append((_reflect(n0 + sd * g1, bound), _reflect(e0 + sd * g2, bound)))
        return knots

    def velocity_ned(self, t: float) -> tuple[float, float, float]:
        """The water's velocity over ground at t [s]: (north, east, down) [m/s] (down is 0).
        Before t = 0 the walk's first knot (0) holds.

        Raises:
            PlantError: t is not finite.
        """
        bx, by = self.__dict__["_base"]
        if self.is_constant:
            return (bx, by, 0.0)
        if not math.isfinite(t):
            raise PlantError(f"current at t = {t!r}: t is not finite")
        if t <= 0.0:
            return (bx, by, 0.0)
        s = t / self.walk_tau_s
        k = int(s)
        f = s - k
        knots = self._extend(k + 1)
        n0, e0 = knots[k]
        n1, e1 = knots[k + 1]
        return (bx + n0 + f * (n1 - n0), by + e0 + f * (e1 - e0), 0.0)


def _reflect(v: float, bound: float) -> float:
    """v folded into [-bound, bound] by reflection at its ends."""
    if bound <= 0.0:
        return 0.0
    period = 4.0 * bound
    v = (v + bound) % period  # in [0, 4 bound)
    if v > 2.0 * bound:
        v = period - v
    return v - bound
