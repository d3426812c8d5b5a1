"""The failsafe actions' flight laws (beyond the paper): what the fin does under NEUTRAL and
SURFACE. Pure; the supervisor (:mod:`autopilot.supervisor`) picks the action, this module flies
it.

Both are one pitch loop on the measured pitch theta [rad] and pitch rate q [rad/s]:

    delta = -sgn(g_q) * (KP * wrap(theta - theta_set) + KD * q),  limited to +-FIN_DC_MAX_DEG

(FS_PITCH_KP [rad/rad], FS_PITCH_KD [s]; g_q = M_uu_delta u^2 / (I_yy - M_qdot) of (3) is the
fin's pitch authority: negative with Table I, so a negative fin is nose-up). With Table I at
u0 = 1.25 m/s and the defaults (KP 4, KD 2 s) the loop's natural frequency is about 2.3 rad/s
with damping 0.6; it needs no model beyond the sign of g_q. It has no integrator: its steady
pitch error is the trim fin over KP (at level pitch and the nominal disturbance (39), about
17 deg / 4 = 4 deg).

* NEUTRAL holds level pitch: theta_set = 0. The depth then follows the vehicle's trim
  (REMUS 100 is 7 N buoyant: at level pitch it rises at about 0.2 m/s).
* SURFACE climbs: theta_set = FS_SURF_PTCH_DEG (nose-up, bounded to [5, 30] deg in the
  table: it cannot be set to dive), scheduled on the measured depth z [m]: over the last
  FS_SURF_BLEND_M of depth the set pitch goes linearly to 0, so the vehicle levels off as it
  reaches the surface and holds level there (the stated safe state: z <= FS_SURF_Z_M, level).
* Without fresh navigation (the SENSOR trigger: no valid, changing sample for FS_SENS_TMO_S)
  there is nothing to close the loop on: both hold the fin at its trim, the mean fin angle of
  closed-loop flight (a first-order low-pass, time constant FS_TRIM_TAU_S, of the expected fin
  angle while navigation was fresh, under the core's law or this module's pitch loop;
  :func:`trim_update`). No fixed angle is safe for every
  disturbance: with Table I the fin that holds level pitch is -24 deg at no disturbance and +47
  deg (beyond the limit) at twice (39); a fin of 0 dives the undisturbed vehicle at -35 deg and
  -15 deg (the old surfacing fin) loops the disturbed one. The trim is the fin that held the
  vehicle's attitude a moment ago.

The pitch error is wrapped to (-pi, pi], and the measured pitch is the full-circle pitch
(:func:`autopilot.runtime.mavlink_codec.quat_to_theta`), so a vehicle past the vertical is
brought back the short way.
"""

from __future__ import annotations

import math

from .params import Params

__all__ = ["pitch_set", "pitch_loop", "surface_fin", "neutral_fin", "trim_update"]

_PI, _TWO_PI = math.pi, 2.0 * math.pi
#: the smallest share of the climb pitch kept until surfaced (the pitch loop's steady error
#: must not stop the climb short of the surface)
_F_MIN = 0.25


def pitch_set(p: Params, z: float) -> float:
    """The surface action's set pitch [rad, nose-up positive] at depth z [m, down]: the climb
    pitch FS_SURF_PTCH_DEG, going linearly to 0 over the last FS_SURF_BLEND_M of depth."""
    th = math.radians(p.fs_surf_ptch_deg)
    blend = p.fs_surf_blend_m
    if not z < blend:  # also a non-finite z: climb
        return th
    if z <= p.fs_surf_z_m:  # surfaced: level
        return 0.0
    f = z / blend
    return th * (f if f > _F_MIN else _F_MIN)


def pitch_loop(p: Params, theta: float, q: float, theta_set: float, fin_up: float) -> float:
    """Fin angle [rad] of the pitch loop (module doc). ``fin_up`` is the sign of a nose-up fin,
    -sgn(g_q) (-1 with Table I). Non-finite inputs give 0 (neutral fin)."""
    e = theta - theta_set
    if not (math.isfinite(e) and math.isfinite(q)):
        return 0.0
    e = (e + _PI) % _TWO_PI - _PI  # wrap to [-pi, pi)
    lim = math.radians(p.fin_dc_max_deg)
    d = -fin_up * (p.fs_pitch_kp * e + p.fs_pitch_kd * q)
    return lim if d > lim else (-lim if d < -lim else d)


def _held(p: Params, trim: float) -> float:
    lim = math.radians(p.fin_dc_max_deg)
    if not math.isfinite(trim):
        return 0.0
    return lim if trim > lim else (-lim if trim < -lim else trim)


def surface_fin(p: Params, fresh: bool, theta: float, q: float, z: float,
                fin_up: float = -1.0, trim: float = 0.0) -> float:
    """Fin angle [rad] of the SURFACE action; the trim ``trim`` [rad] without fresh
    navigation."""
    if not fresh:
        return _held(p, trim)
    return pitch_loop(p, theta, q, pitch_set(p, z), fin_up)


def neutral_fin(p: Params, fresh: bool, theta: float, q: float, fin_up: float = -1.0,
                trim: float = 0.0) -> float:
    """Fin angle [rad] of the NEUTRAL action (level pitch); the trim without fresh
    navigation."""
    if not fresh:
        return _held(p, trim)
    return pitch_loop(p, theta, q, 0.0, fin_up)


def trim_update(p: Params, trim: float, fin: float, dt: float) -> float:
    """The trim [rad] after dt [s] of normal flight with the expected fin angle ``fin`` [rad]:
    trim + (fin - trim) * dt / max(FS_TRIM_TAU_S, dt) (a first-order low-pass, Euler)."""
    tau = p.fs_trim_tau_s
    a = dt / tau if tau > dt else 1.0
    out = trim + (fin - trim) * a
    return out if math.isfinite(out) else trim
