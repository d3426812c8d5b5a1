"""The vehicle's own limits on the online path's slope (beyond the paper; issue 27): the steady
trim of the autopilot's vehicle model (3) on a straight path of flight-path angle gamma, and
from it the steepest climb and descent the vehicle can fly. Pure, no I/O; mirrored in C
(``firmware_c/src/auv_seabed.c``, ``auv_sb_config``) with the same fixed iteration counts, so
the two give the same bits.

**The trim.** At the surge u0, pitch rate 0 and a disturbance (39) of scale d (its mean,
d(t) = 1), a straight path of flight-path angle gamma (positive climbing, theta = gamma +
alpha) is flown at the heave speed w where the heave equation (3) balances, f_w(u0, w, 0,
gamma + atan2(w, u0)) = 0 (bisection on [-3, 3] m/s, 60 halvings), and the fin holds the
pitch equation: delta = -f_q / g_q (positive nose-down).

**The limits** (:func:`slope_limits`). A slope is flyable while its trim fin is within
FIN_DC_MAX_DEG - SB_FIN_MRG_DEG and its trim pitch within SB_PITCH_MX_DEG; the steepest
flyable climb and descent are found by bisection (48 halvings of [0, the cap]), the caps being
SB_SLOPE_DEG (climb) and SB_DESC_DEG (descent). A descent is also held within the altitude
margin: the curvature bound SB_CURV levels a slope m off within m^2 / (2 SB_CURV) of depth,
which must fit in (1 - SB_CLOSE_FRAC) SB_ALT_M. With the paper's disturbance (39) pushing the
nose up, it is the descent that the fin limits in this model (the nominal vehicle: about 16 deg
at a 5 deg margin), and the climb that the pitch limit does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import Params
from .vehicle import Vehicle

__all__ = ["SlopeLimits", "level_fin", "trim", "slope_limits"]

_W_LO, _W_HI, _W_ITER = -3.0, 3.0, 60  # m/s, the heave-speed bracket and its halvings
_G_ITER = 48  # halvings of the slope bracket


class SlopeLimits(NamedTuple):
    """The path's slope limits (tan of the flight-path angles, both positive)."""

    climb: float  # -, z_d' >= -climb (z down)
    desc: float  # -, z_d' <= desc


def trim(v: Vehicle, gamma: float, d: float) -> tuple[float, float]:
    """(fin [rad], pitch [rad]) of the steady flight along a straight path of flight-path angle
    gamma [rad] (positive climbing) at u0 under d x the disturbance (39). NaN when the heave
    equation has no root in [-3, 3] m/s."""
    u = v.u0
    dw, dq = v.a_w * d, v.a_q * d
    lo, hi = _W_LO, _W_HI
    flo = v.f_w(u, lo, 0.0, gamma + math.atan2(lo, u), dw)
    fhi = v.f_w(u, hi, 0.0, gamma + math.atan2(hi, u), dw)
    if not (flo < 0.0) != (fhi < 0.0):
        return math.nan, math.nan
    for _ in range(_W_ITER):
        mid = 0.5 * (lo + hi)
        fm = v.f_w(u, mid, 0.0, gamma + math.atan2(mid, u), dw)
        if (fm < 0.0) == (flo < 0.0):
            lo, flo = mid, fm
        else:
            hi = mid
    w = 0.5 * (lo + hi)
    th = gamma + math.atan2(w, u)
    return -v.f_q(u, w, 0.0, th, dq) / v.g_q(u), th


def _flyable(v: Vehicle, gamma: float, d: float, fin_max: float, pitch_max: float) -> bool:
    fin, th = trim(v, gamma, d)
    return abs(fin) <= fin_max and abs(th) <= pitch_max  # NaN: not flyable


def _steepest(v: Vehicle, sign: float, cap: float, d: float, fin_max: float,
              pitch_max: float) -> float:
    """The steepest flight-path angle [rad] in [0, cap] up (sign 1) or down (-1) that is
    flyable, by bisection (0 when even level flight is not)."""
    if _flyable(v, sign * cap, d, fin_max, pitch_max):
        return cap
    lo, hi = 0.0, cap
    for _ in range(_G_ITER):
        mid = 0.5 * (lo + hi)
        if _flyable(v, sign * mid, d, fin_max, pitch_max):
            lo = mid
        else:
            hi = mid
    return lo


def slope_limits(p: Params, v: Vehicle, d: float = 1.0) -> SlopeLimits:
    """The online path's climb and descent limits (module doc) for the parameters p, the
    autopilot's vehicle model v and the disturbance scale d of (39). A limit is at least
    tan(0.5 deg): a vehicle that cannot trim any slope still gets a path that moves."""
    rad = math.radians
    fin_max = rad(p.fin_dc_max_deg - p.sb_fin_mrg_deg)
    pitch_max = rad(p.sb_pitch_mx_deg)
    h = rad(0.5)
    floor = math.sin(h) / math.cos(h)  # tan as sin / cos: as the C core (no tanf in the image)
    gc = _steepest(v, 1.0, rad(p.sb_slope_deg), d, fin_max, pitch_max)
    gd = _steepest(v, -1.0, rad(p.sb_desc_deg), d, fin_max, pitch_max)
    climb = math.sin(gc) / math.cos(gc)
    desc = math.sin(gd) / math.cos(gd)
    margin = math.sqrt(2.0 * p.sb_curv * p.sb_alt_m * (1.0 - p.sb_close_frac))
    if margin < desc:
        desc = margin
    return SlopeLimits(climb if climb > floor else floor, desc if desc > floor else floor)


def level_fin(v: Vehicle, d: float, fin_max: float) -> float:
    """The fin [rad] of steady level flight at u0 under d x (39) (:func:`trim` at gamma = 0),
    clamped to +-fin_max [rad]; 0 when there is no trim (the heave equation has no root)."""
    fin = trim(v, 0.0, d)[0]
    if not math.isfinite(fin):
        return 0.0
    return fin_max if fin > fin_max else (-fin_max if fin < -fin_max else fin)
