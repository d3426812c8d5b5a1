"""The 3-D autopilot core: the paper's law in both planes, one pure step (issue 24).

The paper's introduction gives the way: the virtual-target LOS guidance "reduces the pitch and
heave errors or the yaw and sway errors by only using a pair of control surfaces". So the
horizontal plane flies the **same** law as the vertical one (:func:`autopilot.core.step`:
guidance (5)-(13), the saturated fuzzy-adaptive law (30)-(34), the field preset's
protections: anti-windup, the w1 prior, the input filters) on its mirror image:

    (x, z, theta, u, w, q, delta)  <-  (x, y, -psi, u, v, -r, -delta_r)

with the horizontal curve of the path (:meth:`autopilot.path3d.Lawnmower.horizontal`) as its
p_d(s) = [x_d(s), y_d(s)]. Under the mirror the kinematics (1) are the horizontal ones
(x_dot = u cos psi - v sin psi, y_dot = u sin psi + v cos psi, psi_dot = r), the tangent angle
(5) is minus the path's course, the LOS angle (13) minus the LOS course (Breivik and Fossen
2005: chi_los = chi_d - atan(y_e / Delta), Delta = k U), and the model's g of (3) is the
rudder's g_r = N_uudr u^2 / (I_zz - N_rdot) < 0 (:func:`autopilot.vehicle6.yaw_plane_vehicle`).
The heading is unwrapped (the mirror's theta filters must not see a jump of 2 pi).

The vertical plane flies the depth profile (:meth:`~autopilot.path3d.Lawnmower.vertical`) or,
with ``SB_ENABLE``, the seabed's online path, over the **along-track distance** xi instead of
x: xi = s_h + x_e,h, the horizontal virtual target's arc length plus the along-path error (7)
of the measured position at it (:func:`along_track`). Its measurement is (t, xi, z, theta, u, w, q): in straight flight exactly the
vertical plane of today's autopilot. Both planes share this one step, :func:`step3`; the cycle
(:mod:`autopilot.cycle3`) logs both in one row.

Pure, deterministic, no I/O. The horizontal step runs first (its xi feeds the vertical step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from . import core
from . import seabed as _sb
from .guidance import wrap_pi
from .params import Params
from .path import path_frame
from .path3d import HorizontalPath
from .vehicle import Vehicle

__all__ = ["Measurement3", "Core3Config", "Core3State", "Step3Output", "horizontal_params",
           "make_config3", "initial_state3", "step3", "horizontal_step", "along_track", "unwrap",
           "HORIZONTAL_ROWS"]

#: The rows of the horizontal plane (H_*) and the vertical row each stands for.
HORIZONTAL_ROWS = {"H_GUID_K1": "GUID_K1", "H_GUID_K2": "GUID_K2", "H_CTRL_K3": "CTRL_K3",
                   "H_GUID_K_LOS": "GUID_K_LOS", "H_FIN_DC_MAX_DEG": "FIN_DC_MAX_DEG",
                   "H_FLT_W_S": "FLT_W_S"}

_tnew = tuple.__new__
_Measurement = core.Measurement


class Measurement3(NamedTuple):
    """Navigation at one control instant: t [s]; x, y, z [m] NED (z down); phi, theta, psi
    [rad] (roll, pitch, yaw); u, v, w [m/s] body velocity over ground; p, q, r [rad/s]."""

    t: float
    x: float
    y: float
    z: float
    phi: float
    theta: float
    psi: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float


@dataclass(frozen=True)
class Core3Config:
    """The two planes' configurations (``vert``: the path's depth profile or the online path;
    ``horiz``: the horizontal curve, the mirrored yaw model) and the horizontal curve."""

    vert: core.CoreConfig
    horiz: core.CoreConfig
    path: HorizontalPath


class Core3State(NamedTuple):
    vert: core.CoreState
    horiz: core.CoreState
    psi_u: float  # rad, the unwrapped heading of the last accepted step (NaN: none yet)
    xi: float  # m, the along-track distance of the last step (NaN: none yet)


class Step3Output(NamedTuple):
    elevator: float  # rad, the elevator pair's command
    rudder: float  # rad, the rudder pair's command
    status: int  # the worse (larger) of the two planes' core status
    diag_v: core.Diagnostics | None
    diag_h: core.Diagnostics | None
    xi: float  # m, the along-track distance the vertical plane flew on
    status_h: int


def horizontal_params(p: Params) -> Params:
    """The horizontal plane's parameter set: the vertical one with every H_* row in place of
    the row it stands for, no seabed estimator (the seabed is the vertical plane's) and no
    capture (GUID_BRK_A: its rows are measured on the pitch model; issue 27)."""
    over = p.as_dict()
    for h, v in HORIZONTAL_ROWS.items():
        over[v] = over[h]
    over["SB_ENABLE"] = 0
    over["GUID_BRK_A"] = 0.0
    return Params(over)


def make_config3(params: Params, path3, vehicle: Vehicle, yaw_vehicle: Vehicle,
                 disturbance_scale: float = 1.0) -> Core3Config:
    """Both planes' configurations from one parameter set and a 3-D path (autopilot.path3d).
    ``vehicle``: the vertical-plane model (Table I); ``yaw_vehicle``: the horizontal plane's
    mirror (autopilot.vehicle6.yaw_plane_vehicle)."""
    hp = path3.horizontal()
    vert = core.make_config(params, path3.vertical(), vehicle, disturbance_scale)
    horiz = core.make_config(horizontal_params(params), hp, yaw_vehicle, 0.0)
    return Core3Config(vert, horiz, hp)


def initial_state3(cfg: Core3Config, s_h0: float = 0.0, s_v0: float | None = None
                   ) -> Core3State:
    """Zero estimates; the horizontal virtual target at s_h0 [m], the vertical one at s_v0
    (None: s_h0, the vehicle starts on the line)."""
    return Core3State(core.initial_state(cfg.vert, s_h0 if s_v0 is None else s_v0),
                      core.initial_state(cfg.horiz, s_h0), math.nan, math.nan)


def unwrap(psi_prev: float, psi: float) -> float:
    """The heading psi [rad] unwrapped next to the previous one (NaN previous: psi itself)."""
    if psi_prev != psi_prev:
        return psi
    return psi_prev + wrap_pi(psi - psi_prev)


def along_track(path: HorizontalPath, s: float, x: float, y: float) -> float:
    """xi = s + x_e [m]: the arc length s of the horizontal virtual target plus the along-path
    error (7) of (x, y) at it (the horizontal path has |p_d'| = 1)."""
    pp = path_frame(path, s)
    return _along(s, pp.x_d, pp.z_d, pp.v_d, x, y)


def _along(s: float, x_d: float, y_d: float, v_d: float, x: float, y: float) -> float:
    """s + the along-path error (7) of (x, y) at the path point (x_d, y_d), tangent v_d [rad]."""
    cd, sd = math.cos(v_d), math.sin(v_d)
    return s + ((x - x_d) * cd - (y - y_d) * sd)


def horizontal_step(cfg: Core3Config, st_h: core.CoreState, psi_prev: float, xi_prev: float,
                    m: Measurement3, dt: float | None = None, step_h=core.step
                    ) -> tuple[core.CoreState, core.StepOutput, float, float]:
    """The horizontal plane's step on the mirror of ``m`` and the along-track distance xi it
    gives the vertical plane: (state', output (the mirrored command: the rudder is minus it),
    the unwrapped heading [rad], xi [m]: :func:`along_track` of the measured position at the
    virtual target before the step; the last xi when the position is not finite). A rejected
    or refused step keeps the heading."""
    # a non-finite heading goes to the step as it is (rejected there), never as the last one
    psi_u = unwrap(psi_prev, m.psi) if math.isfinite(m.psi) else m.psi
    mh = _tnew(_Measurement, (m.t, m.x, m.y, -psi_u, m.u, m.v, -m.r))
    sh0 = st_h.s
    if dt is None:
        hst, oh = step_h(cfg.horiz, st_h, mh)
    else:
        hst, oh = step_h(cfg.horiz, st_h, mh, dt)
    if math.isfinite(m.x) and math.isfinite(m.y):
        # at the target of this step, on the measured position (the vertical plane's own
        # filters then see it once, as they see x in 2-D); a step taken has just evaluated the
        # path's frame at s_h (its guidance's x_d, z_d, v_d): not evaluated again
        d = oh[2]
        if d is None:
            xi = along_track(cfg.path, sh0, m.x, m.y)
        else:
            g = d[0]
            xi = _along(sh0, g[0], g[1], g[2], m.x, m.y)
    else:
        xi = xi_prev
    return hst, oh, (psi_u if oh[1] == core.STATUS_OK else psi_prev), xi


def step3(cfg: Core3Config, st: Core3State, m: Measurement3, dt: float | None = None,
          rng: _sb.RangeInput | None = None, step_v=core.step, step_h=core.step
          ) -> tuple[Core3State, Step3Output]:
    """One control period of both planes (see the module doc). ``step_v`` / ``step_h``: the
    step functions (:func:`autopilot.core.step`, or the C core's of the same signature).
    Never raises on bad data: a non-finite measurement is rejected by both planes (their
    commands held); the commands are always finite."""
    hst, oh, psi_u, xi = horizontal_step(cfg, st.horiz, st.psi_u, st.xi, m, dt, step_h)
    mv = _tnew(_Measurement, (m.t, xi, m.z, m.theta, m.u, m.w, m.q))
    if cfg.vert.params.sb_enable:
        vst, ov = step_v(cfg.vert, st.vert, mv, dt, rng)
    elif dt is None:
        vst, ov = step_v(cfg.vert, st.vert, mv)
    else:
        vst, ov = step_v(cfg.vert, st.vert, mv, dt)
    new = _tnew(Core3State, (vst, hst, psi_u, xi))
    return new, _tnew(Step3Output, (ov[0], -oh[0], max(ov[1], oh[1]), ov[2], oh[2], xi, oh[1]))
