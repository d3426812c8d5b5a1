"""Line-of-sight guidance of the paper: path-frame errors (7), virtual target (10), LOS angle (13),
guidance pitch rate (11) and its error (12). Pure functions on floats, SI units, angles in rad.

Beyond the paper, :func:`brake_reference` (13'): a braking-curve reference flight-path angle that
respects the fin's authority (issue 27 item 1, docs/fin-command.md), selected by ``brk_a > 0``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .path import Path, path_frame

__all__ = ["Guidance", "brake_reference", "guidance", "sinc", "wrap_pi"]

_TWO_PI = 2.0 * math.pi
_DEG = math.pi / 180.0  # rad per deg (the C core's AUV_PI / 180)
_BRK_U_EPS = 1e-9  # m/s, brake_reference's floor on U (guidance() floors it at u_min first)


def wrap_pi(a: float) -> float:
    """Wrap an angle to [-pi, pi) [rad]."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % _TWO_PI - math.pi


def sinc(x: float) -> float:
    """sin(x)/x with its limit 1 at 0 (series below 1e-4, exact to double precision)."""
    if abs(x) < 1e-4:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


def brake_reference(
    z_e: float, z_e_dot: float, U: float, U_dot: float, a: float, v_max_deg: float, k: float,
) -> tuple[float, float]:
    """The braking-curve reference (13') and its exact time derivative: (v_v [rad], v_v_dot
    [rad/s]).

    The reference closing rate r [m/s] (the rate at which z_e [m] should fall, z_e_dot = -r on a
    straight path, (8)) is the shape of ArduPilot's sqrt_controller: r = z_e / k inside
    |z_e| <= a k^2, sign(z_e) sqrt(2 a (|z_e| - a k^2 / 2)) outside (C1 at the joint: both
    a k and slope 1/k there), capped at U sin(v_max). Then v_v = asin(r / U), which equals the
    LOS angle (13), atan(z_e / (k U)), to first order in z_e for k = k_los (asin is taken as
    atan2(rho, sqrt(1 - rho^2)), the C core's expression). v_v_dot is its
    exact derivative by the chain rule through z_e_dot (8) and U_dot; it jumps where the cap
    is reached (the reference's slope in z_e goes to 0 there).

    ``a`` [m/s^2] > 0 (the closing deceleration the fin can give), ``v_max_deg`` [deg] in
    (0, 90) (the steepest reference flight-path angle), ``k`` [s] > 0, ``U`` [m/s] > 0 (the
    caller floors it at u_min; here it is floored at 1e-9). Finite for every finite input (|r / U| <= sin(v_max) < 1: no
    asin domain error); a NaN input gives NaN, never an exception.
    """
    if U < _BRK_U_EPS:
        U = _BRK_U_EPS
    K = 1.0 / k
    zj = a * k * k  # |z_e| [m] where the linear part meets the sqrt curve
    az = abs(z_e)
    # |r| and its slopes on |z_e|, then the sign of z_e (the same bits as on z_e itself)
    if az <= zj:
        r = K * az
        drdz = K
    else:
        r = math.sqrt(2.0 * a * (az - 0.5 * zj))
        drdz = a / r
    sm = math.sin(v_max_deg * _DEG)
    rmax = U * sm
    drdU = 0.0
    if r > rmax:
        r, drdz, drdU = rmax, 0.0, sm
    if z_e < 0.0:
        r, drdU = -r, -drdU
    rho = r / U  # |rho| <= sin(v_max) < 1 (up to rounding); NaN only from a NaN input
    c = math.sqrt(1.0 - rho * rho) if -1.0 <= rho <= 1.0 else math.nan  # cos(v_v)
    v_v = math.atan2(rho, c)  # asin(rho), as the C core computes it
    r_dot = drdz * z_e_dot + drdU * U_dot
    v_v_dot = (r_dot - rho * U_dot) / (U * c) if c > 0.0 else 0.0  # d/dt asin(r / U)
    return v_v, v_v_dot


class Guidance(NamedTuple):
    """Guidance quantities at one instant (SI, rad)."""

    x_d: float  # m, target point on the path
    z_d: float  # m
    v_d: float  # rad, path tangent angle (5)
    kappa: float  # 1/m, curvature (6)
    norm_dp: float  # |p_d'|
    U: float  # m/s, resultant speed (floored at U_min)
    alpha: float  # rad, angle of attack
    x_e: float  # m, along-path error (7)
    z_e: float  # m, cross-path error (7), positive below the path
    v_e: float  # rad, elevation-angle error (7)
    s_dot: float  # 1/s, virtual-target law (10)
    v_v: float  # rad, LOS angle (13)
    z_e_dot: float  # m/s, from (8)
    v_v_dot: float  # rad/s, time derivative of (13)
    alpha_dot: float  # rad/s
    sinc_term: float  # rad/s, z_e U (sin v_e - sin v_v)/(v_e - v_v) of (11)
    q_d: float  # rad/s, guidance pitch rate (11)
    q_e: float  # rad/s, pitch-rate error (12)


_tnew = tuple.__new__  # builds the Guidance NamedTuple without its Python-level __new__


def guidance(
    path: Path,
    s: float,
    x: float,
    z: float,
    theta: float,
    u: float,
    w: float,
    q: float,
    u_dot: float,
    w_dot: float,
    k1: float,
    k2: float,
    k_los: float,
    u_min: float,
    brk_a: float = 0.0,
    brk_vmax_deg: float = 30.0,
    brk_k: float = 13.5,
    cap: float = 1.0,
) -> Guidance:
    """Evaluate (5)-(13) for the vehicle state (x, z, theta, u, w, q) and path parameter s.

    ``u_dot`` and ``w_dot`` [m/s^2] give alpha_dot and U_dot for (11) (from the model or an
    estimate; the caller decides). U is floored at ``u_min`` [m/s] where it divides.
    (sin v_e - sin v_v)/(v_e - v_v) is evaluated as cos((v_e+v_v)/2) sinc((v_e-v_v)/2), exact
    and finite at v_e = v_v.

    ``brk_a`` [m/s^2] > 0 with the capture's weight ``cap`` >= 1 replaces the LOS angle (13)
    and its derivative by the braking-curve reference (:func:`brake_reference` with
    ``brk_vmax_deg`` [deg], ``brk_k`` [s]); 0 < cap < 1 blends them, cap (13') + (1 - cap)
    (13); ``brk_a`` = 0 (the default, the paper preset) or cap <= 0 is (13) exactly, operation
    for operation.
    """
    pp = path_frame(path, s)
    U = math.hypot(u, w)
    if U < u_min:
        U = u_min
    alpha = math.atan2(w, u)
    v = theta - alpha  # elevation angle, Section II-A
    dx = x - pp.x_d
    dz = z - pp.z_d
    cd = math.cos(pp.v_d)
    sd = math.sin(pp.v_d)
    x_e = dx * cd - dz * sd  # (7)
    z_e = dx * sd + dz * cd  # (7)
    v_e = wrap_pi(v - pp.v_d)  # (7)
    s_dot = (k1 * x_e + U * math.cos(v_e)) / pp.norm_dp  # (10)
    sp = s_dot * pp.norm_dp
    z_e_dot = pp.kappa * x_e * sp - U * math.sin(v_e)  # (8)
    U_dot = (u * u_dot + w * w_dot) / U
    alpha_dot = (u * w_dot - w * u_dot) / (U * U)
    if brk_a > 0.0 and cap >= 1.0:
        v_v, v_v_dot = brake_reference(z_e, z_e_dot, U, U_dot, brk_a, brk_vmax_deg, brk_k)  # (13')
    else:
        kU = k_los * U
        v_v = math.atan2(z_e, kU)  # (13), atan(z_e/(kU)) with kU > 0
        v_v_dot = k_los * (U * z_e_dot - z_e * U_dot) / (kU * kU + z_e * z_e)  # d/dt of (13)
        if brk_a > 0.0 and cap > 0.0:
            # the capture's blend: cap x (13') + (1 - cap) x (13)
            vb, vbd = brake_reference(z_e, z_e_dot, U, U_dot, brk_a, brk_vmax_deg, brk_k)
            v_v = v_v + cap * (vb - v_v)
            v_v_dot = v_v_dot + cap * (vbd - v_v_dot)
    dv = v_e - v_v
    sinc_term = z_e * U * math.cos(0.5 * (v_e + v_v)) * sinc(0.5 * dv)
    q_d = v_v_dot + sinc_term - k2 * dv + alpha_dot + pp.kappa * sp  # (11)
    q_e = q - q_d  # (12)
    return _tnew(Guidance, (
        pp.x_d, pp.z_d, pp.v_d, pp.kappa, pp.norm_dp, U, alpha, x_e, z_e, v_e, s_dot, v_v,
        z_e_dot, v_v_dot, alpha_dot, sinc_term, q_d, q_e,
    ))
