"""The simulated vehicle: the paper's vertical-plane REMUS model (1)-(3), fin lag, fin limit,
constant surge (Assumption 2) and the disturbances (39), integrated with classical RK4 while the
fin command is held over each control period (zero-order hold).

The water surface is at z = 0 (z down): the vehicle cannot fly above it. A step that would take
z above 0 ends at z = 0 (an inelastic surface: the vehicle broaches and is held there while its
kinematics push it up; pitch, velocities and the fin go on as the model says). An initial depth
above the surface is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.vehicle import Vehicle

__all__ = ["PlantState", "Plant", "PlantError", "STATE_MAX"]

#: |state| beyond this (any component, SI units: m, rad, m/s, rad/s) is not a vehicle any more:
#: the integration diverged (a near-singular or absurd model). Far above anything physical and
#: far below float32's 3.4e38, so the MAVLink link's float32 fields can always carry a state.
STATE_MAX = 1e30


class PlantError(ValueError):
    """An initial state or plant option is invalid (non-finite, out of range), or the
    integration diverged (:meth:`Plant.advance`: a state not finite or beyond STATE_MAX)."""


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
    "z": (0.0, 1e4),  # z = 0 is the water surface (z down)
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
        fin_rate_limit: largest fin rate [rad/s] (a servo's slew limit); inf = none.
    """

    vehicle: Vehicle
    disturbance_scale: float = 1.0
    fin_limit: bool = True
    max_substep: float = 0.01
    fin_rate_limit: float = math.inf

    def __post_init__(self) -> None:
        if not self.fin_rate_limit > 0:
            raise PlantError(f"fin rate limit {self.fin_rate_limit} must be positive")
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
        return self._rhs(t, s, delta_cmd)

    @property
    def _rhs(self):
        rhs = self.__dict__.get("_rhs_fn")
        if rhs is None:
            rhs = _make_rhs(self.vehicle, self.disturbance_scale, self.fin_rate_limit)
            object.__setattr__(self, "_rhs_fn", rhs)
        return rhs

    def clamp_command(self, delta_c: float) -> float:
        """The command the fin actually receives [rad] (limited when ``fin_limit``)."""
        if not math.isfinite(delta_c):
            return 0.0
        if self.fin_limit:
            lim = self.vehicle.fin_max_rad
            return lim if delta_c > lim else (-lim if delta_c < -lim else delta_c)
        return delta_c

    def advance(self, t: float, s: PlantState, delta_c: float, dt: float,
                fin_end: float | None = None) -> PlantState:
        """Integrate from t over dt [s] with the command held (RK4, substeps <= max_substep).

        ``fin_end`` [rad]: the fin is driven by an external servo (CAN) that reported this
        angle at t + dt: the fin then goes linearly from s.delta to it, and delta_c, the lag
        and the limit of this model are not used.

        Raises PlantError (one line, never OverflowError or a math domain error) when the
        state leaves the finite range: a component not finite or beyond STATE_MAX.
        """
        try:
            y = self._advance(t, s, delta_c, dt, fin_end)
        except (OverflowError, ValueError) as exc:  # cos(inf): the state had diverged
            raise PlantError(f"the vehicle's state diverged at t = {t:.3f} s ({exc}): the "
                             "model is numerically unstable (check the vehicle file)") from None
        lim = STATE_MAX
        for v in y:
            if not -lim <= v <= lim:
                raise PlantError(f"the vehicle's state diverged at t = {t + dt:.3f} s (x, z, "
                                 f"theta, u, w, q, delta = {', '.join(f'{c:.3g}' for c in y)}): "
                                 "the model is numerically unstable (check the vehicle file)")
        return y

    def _advance(self, t: float, s: PlantState, delta_c: float, dt: float,
                 fin_end: float | None) -> PlantState:
        """:meth:`advance` without the divergence check."""
        cmd = self.clamp_command(delta_c)
        rhs = self._rhs
        if fin_end is not None:
            rate = (fin_end - s.delta) / dt
            base = rhs

            def fin_rhs(t_, y, c_):  # the fin follows the servo's line
                return base(t_, y, c_)[:6] + (rate,)

            rhs = fin_rhs
        elif self.vehicle.lambda_s <= 0:
            s = s._replace(delta=cmd)
        n = max(1, math.ceil(dt / self.max_substep - 1e-9))
        hs = dt / n
        y0, y1, y2, y3, y4, y5, y6 = s
        hh = 0.5 * hs
        h6 = hs / 6.0
        for i in range(n):
            ti = t + i * hs
            a0, a1, a2, a3, a4, a5, a6 = rhs(ti, (y0, y1, y2, y3, y4, y5, y6), cmd)
            b0, b1, b2, b3, b4, b5, b6 = rhs(ti + hh, (
                y0 + hh * a0, y1 + hh * a1, y2 + hh * a2, y3 + hh * a3, y4 + hh * a4,
                y5 + hh * a5, y6 + hh * a6), cmd)
            c0, c1, c2, c3, c4, c5, c6 = rhs(ti + hh, (
                y0 + hh * b0, y1 + hh * b1, y2 + hh * b2, y3 + hh * b3, y4 + hh * b4,
                y5 + hh * b5, y6 + hh * b6), cmd)
            d0, d1, d2, d3, d4, d5, d6 = rhs(ti + hs, (
                y0 + hs * c0, y1 + hs * c1, y2 + hs * c2, y3 + hs * c3, y4 + hs * c4,
                y5 + hs * c5, y6 + hs * c6), cmd)
            y0 += h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            y1 += h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            y2 += h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            y3 += h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            y4 += h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
            y5 += h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
            y6 += h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
            if y1 < 0.0:  # the water surface: the vehicle broaches and stays at z = 0
                y1 = 0.0
        y = (y0, y1, y2, y3, y4, y5, y6)
        if fin_end is not None:
            y = y[:6] + (fin_end,)
        elif self.vehicle.lambda_s <= 0:
            y = y[:6] + (cmd,)
        return _tnew(PlantState, y)  # tuple.__new__: the NamedTuple without its Python __new__


_tnew = tuple.__new__


def _make_rhs(veh: Vehicle, scale: float, rate_limit: float = math.inf):
    """A fast closure evaluating the same equations as Vehicle.f_w / f_q / g_q (3), the
    kinematics (1), the fin lag and the disturbances (39); tests check it against them."""
    m = veh.m
    inv_w = 1.0 / (m - veh.Z_wdot)
    inv_q = 1.0 / (veh.I_yy - veh.M_qdot)
    mzg = m * veh.z_G
    mxg = m * veh.x_G
    Zuq, Zuw, Zww, Zqq, WB = veh.Z_uq, veh.Z_uw, veh.Z_ww, veh.Z_qq, veh.W - veh.B
    Muq, Muw, Mww, Mqq = veh.M_uq, veh.M_uw, veh.M_ww, veh.M_qq
    xGW, zGW = veh.x_G * veh.W, veh.z_G * veh.W
    Mud = veh.M_uudelta
    aw, aq = veh.a_w * scale, veh.a_q * scale
    damp, dom = veh.d_amp, veh.d_omega
    lam = veh.lambda_s
    cos, sin = math.cos, math.sin

    def rhs(t: float, s, cmd: float) -> tuple:
        x, z, th, u, w, q, de = s
        d = 1.0 + damp * sin(dom * t)
        ct, st = cos(th), sin(th)
        aw_ = abs(w)
        aq_ = abs(q)
        w_dot = (
            mzg * q * q + m * u * q + Zuq * u * q + Zuw * u * w + Zww * w * aw_
            + Zqq * q * aq_ + WB * ct
        ) * inv_w + aw * d
        q_dot = (
            -mxg * u * q - mzg * w * q + Muq * u * q + Muw * u * w + Mww * w * aw_
            + Mqq * q * aq_ - xGW * ct - zGW * st
        ) * inv_q + aq * d + Mud * u * u * inv_q * de
        de_dot = (cmd - de) / lam if lam > 0 else 0.0
        if de_dot > rate_limit:
            de_dot = rate_limit
        elif de_dot < -rate_limit:
            de_dot = -rate_limit
        return (u * ct + w * st, -u * st + w * ct, q, 0.0, w_dot, q_dot, de_dot)

    return rhs
