"""The simulated vehicle: the paper's vertical-plane REMUS model (1)-(3), fin lag, fin limit,
constant surge (Assumption 2) and the disturbances (39), integrated with classical RK4 while the
fin command is held over each control period (zero-order hold).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.vehicle import Vehicle

__all__ = ["PlantState", "Plant", "PlantError"]


class PlantError(ValueError):
    """An initial state or plant option is invalid (non-finite, out of range)."""


class PlantState(NamedTuple):
    """x, z [m] (earth frame, z down), theta [rad], u, w [m/s], q [rad/s], delta [rad]."""

    x: float
    z: float
    theta: float
    u: float
    w: float
    q: float
    delta: float


#: Bounds on an initial state that a user may give (beyond them the scenario is refused).
INITIAL_BOUNDS = {
    "x": (-1e5, 1e5),
    "z": (-1e4, 1e4),
    "theta": (-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3),
    "w": (-5.0, 5.0),
    "q": (-5.0, 5.0),
}


@dataclass(frozen=True)
class Plant:
    """RK4 integrator of the vehicle model.

    Args:
        vehicle: coefficients of (3).
        disturbance_scale: multiplies (39); 0 turns the disturbances off.
        fin_limit: apply the mechanical fin limit +-fin_max to the command (a real fin).
        max_substep: the control period is split into RK4 steps of at most this [s].
    """

    vehicle: Vehicle
    disturbance_scale: float = 1.0
    fin_limit: bool = True
    max_substep: float = 0.01

    def __post_init__(self) -> None:
        if not math.isfinite(self.disturbance_scale) or not 0.0 <= self.disturbance_scale <= 100:
            raise PlantError(f"disturbance scale {self.disturbance_scale} not in [0, 100]")
        if not (self.max_substep > 0 and math.isfinite(self.max_substep)):
            raise PlantError("max_substep must be positive")

    def initial(
        self, x: float, z: float, theta: float, w: float = 0.0, q: float = 0.0
    ) -> PlantState:
        """The state at t = 0 with u = u0 (Assumption 2) and the fin at neutral.

        Raises:
            PlantError: a value is non-finite or outside INITIAL_BOUNDS.
        """
        for name, v in (("x", x), ("z", z), ("theta", theta), ("w", w), ("q", q)):
            if not math.isfinite(v):
                raise PlantError(f"initial {name} = {v} is not finite")
            lo, hi = INITIAL_BOUNDS[name]
            if not lo <= v <= hi:
                raise PlantError(f"initial {name} = {v:g} is outside [{lo:g}, {hi:g}]")
        return PlantState(x, z, theta, self.vehicle.u0, w, q, 0.0)

    def deriv(self, t: float, s: PlantState | tuple, delta_cmd: float) -> tuple:
        """Time derivative of the state: (1), (3) and the fin lag of (3)."""
        veh = self.vehicle
        x, z, th, u, w, q, de = s
        dw, dq = veh.disturbance(t, self.disturbance_scale)
        ct, st = math.cos(th), math.sin(th)
        x_dot = u * ct + w * st  # (1)
        z_dot = -u * st + w * ct  # (1)
        w_dot = veh.f_w(u, w, q, th, dw)  # (3)
        q_dot = veh.f_q(u, w, q, th, dq) + veh.g_q(u) * de  # (3)
        lam = veh.lambda_s
        de_dot = (delta_cmd - de) / lam if lam > 0 else 0.0  # delta_c = lambda delta_dot + delta
        return (x_dot, z_dot, q, 0.0, w_dot, q_dot, de_dot)  # u_dot = 0, Assumption 2

    def clamp_command(self, delta_c: float) -> float:
        """The command the fin actually receives [rad] (limited when ``fin_limit``)."""
        if not math.isfinite(delta_c):
            return 0.0
        if self.fin_limit:
            lim = self.vehicle.fin_max_rad
            return lim if delta_c > lim else (-lim if delta_c < -lim else delta_c)
        return delta_c

    def advance(self, t: float, s: PlantState, delta_c: float, dt: float) -> PlantState:
        """Integrate from t over dt [s] with the command held (RK4, substeps <= max_substep)."""
        cmd = self.clamp_command(delta_c)
        if self.vehicle.lambda_s <= 0:
            s = s._replace(delta=cmd)
        n = max(1, math.ceil(dt / self.max_substep - 1e-9))
        hs = dt / n
        y = tuple(s)
        for i in range(n):
            ti = t + i * hs
            k1 = self.deriv(ti, y, cmd)
            y2 = tuple(a + 0.5 * hs * b for a, b in zip(y, k1))
            k2 = self.deriv(ti + 0.5 * hs, y2, cmd)
            y3 = tuple(a + 0.5 * hs * b for a, b in zip(y, k2))
            k3 = self.deriv(ti + 0.5 * hs, y3, cmd)
            y4 = tuple(a + hs * b for a, b in zip(y, k3))
            k4 = self.deriv(ti + hs, y4, cmd)
            y = tuple(
                a + hs / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)
            )
        if self.vehicle.lambda_s <= 0:
            y = y[:6] + (cmd,)
        return PlantState(*y)
