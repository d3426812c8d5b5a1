"""Line-of-sight guidance of the paper: path-frame errors (7), virtual target (10), LOS angle (13),
guidance pitch rate (11) and its error (12). Pure functions on floats, SI units, angles in rad.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .path import Path, path_frame

__all__ = ["Guidance", "guidance", "sinc", "wrap_pi"]

_TWO_PI = 2.0 * math.pi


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
) -> Guidance:
    """Evaluate (5)-(13) for the vehicle state (x, z, theta, u, w, q) and path parameter s.

    ``u_dot`` and ``w_dot`` [m/s^2] give alpha_dot and U_dot for (11) (from the model or an
    estimate; the caller decides). U is floored at ``u_min`` [m/s] where it divides.
    (sin v_e - sin v_v)/(v_e - v_v) is evaluated as cos((v_e+v_v)/2) sinc((v_e-v_v)/2), exact
    and finite at v_e = v_v.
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
    kU = k_los * U
    v_v = math.atan2(z_e, kU)  # (13), atan(z_e/(kU)) with kU > 0
    sp = s_dot * pp.norm_dp
    z_e_dot = pp.kappa * x_e * sp - U * math.sin(v_e)  # (8)
    U_dot = (u * u_dot + w * w_dot) / U
    alpha_dot = (u * w_dot - w * u_dot) / (U * U)
    v_v_dot = k_los * (U * z_e_dot - z_e * U_dot) / (kU * kU + z_e * z_e)  # d/dt of (13)
    dv = v_e - v_v
    sinc_term = z_e * U * math.cos(0.5 * (v_e + v_v)) * sinc(0.5 * dv)
    q_d = v_v_dot + sinc_term - k2 * dv + alpha_dot + pp.kappa * sp  # (11)
    q_e = q - q_d  # (12)
    return _tnew(Guidance, (
        pp.x_d, pp.z_d, pp.v_d, pp.kappa, pp.norm_dp, U, alpha, x_e, z_e, v_e, s_dot, v_v,
        z_e_dot, v_v_dot, alpha_dot, sinc_term, q_d, q_e,
    ))
