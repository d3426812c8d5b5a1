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
* Without fresh navigation (the SENSOR trigger: the position x, the depth z or the pitch
  theta frozen, or no valid sample, for FS_SENS_TMO_S; :mod:`autopilot.cycle`) each action flies on
  what is still fresh (``att``: the attitude; ``depth``: the depth; :func:`surface_basis`
  names the case):

  - attitude fresh (only the position, or position and depth, froze): the same pitch loop on
    theta, q; SURFACE's set pitch scheduled on the depth if it is fresh, else the full climb
    pitch FS_SURF_PTCH_DEG to the surface (no level-off without a depth: the water surface
    stops it);
  - attitude stale: open loop. NEUTRAL holds the fin at its trim, the mean fin angle of
    closed-loop flight (a first-order low-pass, time constant FS_TRIM_TAU_S, of the expected
    fin angle while navigation was fresh, under the core's law or this module's pitch loop;
    :func:`trim_update`); SURFACE holds the trim plus the nose-up margin FS_SURF_TRIM_DEG
    (limited to the fin's range), scaled by the share of the climb pitch FS_SURF_PTCH_DEG the
    vehicle lacked at its last fresh pitch (whole at level or nose-down, none at the climb
    pitch or beyond: at 2x (39) the disturbance pitches it up against a nose-down trim, and a
    margin on top loops it), and with a fresh depth scheduled as the set pitch (down to a
    quarter over the last FS_SURF_BLEND_M, 0 at FS_SURF_Z_M: level off on the trim). The trim alone holds the flight of a moment ago (path following: it
    went down from 21.4 m to 27.3 m in issue 22); the margin makes it climb. No fixed angle is
    safe for every disturbance: with Table I the fin that holds level pitch is -24 deg at no
    disturbance and +47 deg (beyond the limit) at twice (39); a fin of 0 dives the undisturbed
    vehicle at -35 deg and -15 deg (the old surfacing fin) loops the disturbed one.
    Open loop has no guarantee: a real vehicle needs a hardware abort (drop weight) beside it.

The pitch error is wrapped to (-pi, pi], and the measured pitch is the full-circle pitch
(:func:`autopilot.runtime.mavlink_codec.quat_to_theta`), so a vehicle past the vertical is
brought back the short way.
"""

from __future__ import annotations

import math

from .params import Params

__all__ = ["pitch_set", "pitch_loop", "surface_fin", "neutral_fin", "trim_update",
           "surface_basis", "BASIS_NAV", "BASIS_OPEN_LOOP"]

#: what SURFACE flies on (:func:`surface_basis`); the first: full navigation
BASIS_NAV = "closed-loop pitch loop on the navigation"
#: the open-loop case without attitude nor depth (the summary's words, docs/failsafes.md)
BASIS_OPEN_LOOP = "open-loop trim+margin, no attitude/depth: needs hardware abort (drop weight)"

_PI, _TWO_PI = math.pi, 2.0 * math.pi
#: the smallest share of the climb pitch kept until surfaced (the pitch loop's steady error
#: must not stop the climb short of the surface)
_F_MIN = 0.25


def pitch_set(p: Params, z: float) -> float:
    """The surface action's set pitch [rad, nose-up positive] at depth z [m, down]: the climb
    pitch FS_SURF_PTCH_DEG, going linearly to 0 over the last FS_SURF_BLEND_M of depth."""
    th = p.derived.fs_surf_ptch_rad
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
    lim = p.derived.fin_dc_max_rad
    d = -fin_up * (p.fs_pitch_kp * e + p.fs_pitch_kd * q)
    return lim if d > lim else (-lim if d < -lim else d)


def _held(p: Params, trim: float) -> float:
    lim = p.derived.fin_dc_max_rad
    if not math.isfinite(trim):
        return 0.0
    return lim if trim > lim else (-lim if trim < -lim else trim)


def surface_basis(fresh: bool, att: bool | None = None, depth: bool | None = None) -> str:
    """What SURFACE flies on (module doc), in words: ``fresh`` the whole navigation, ``att``
    the attitude (theta, q), ``depth`` the depth z (None: as ``fresh``)."""
    att = fresh if att is None else att
    depth = fresh if depth is None else depth
    if fresh:
        return BASIS_NAV
    if att:
        return ("attitude pitch loop, depth levels off (position lost)" if depth else
                "attitude pitch loop, no depth: climbs to the surface (position, depth lost)")
    if depth:
        return "open-loop trim+margin, depth levels off (attitude lost): no guarantee"
    return BASIS_OPEN_LOOP


def surface_fin(p: Params, fresh: bool, theta: float, q: float, z: float,
                fin_up: float = -1.0, trim: float = 0.0, att: bool | None = None,
                depth: bool | None = None) -> float:
    """Fin angle [rad] of the SURFACE action at measured theta [rad], q [rad/s], z [m] (module
    doc). ``fresh``: the whole navigation; ``att``, ``depth``: the attitude, the depth alone
    (None: as ``fresh``); ``trim`` [rad]: the fin of closed-loop flight. Never raises."""
    att = fresh if att is None else att
    depth = fresh if depth is None else depth
    if att:
        th_set = pitch_set(p, z) if depth else p.derived.fs_surf_ptch_rad
        return pitch_loop(p, theta, q, th_set, fin_up)
    # the margin makes up the pitch the vehicle lacked of the climb pitch at its last fresh
    # attitude theta: whole at level or nose-down, none once it was climbing at the climb pitch
    # or beyond (the disturbance pitching it up against a nose-down trim: a nose-up margin on
    # top of that loops it at 2x (39))
    th_c = p.derived.fs_surf_ptch_rad
    lack = 1.0 - theta / th_c if math.isfinite(theta) else 1.0
    margin = p.derived.fs_surf_trim_rad * (1.0 if lack > 1.0 else (lack if lack > 0.0
                                                                    else 0.0))
    if depth:  # level off on the trim near the surface (the same schedule as the set pitch)
        margin *= pitch_set(p, z) / th_c
    return _held(p, trim + fin_up * margin)


def neutral_fin(p: Params, fresh: bool, theta: float, q: float, fin_up: float = -1.0,
                trim: float = 0.0, att: bool | None = None) -> float:
    """Fin angle [rad] of the NEUTRAL action (level pitch) at theta [rad], q [rad/s]; the trim
    ``trim`` [rad] without a fresh attitude (``att``; None: as ``fresh``). Never raises."""
    if not (fresh if att is None else att):
        return _held(p, trim)
    return pitch_loop(p, theta, q, 0.0, fin_up)


def trim_update(p: Params, trim: float, fin: float, dt: float) -> float:
    """The trim [rad] after dt [s] of normal flight with the expected fin angle ``fin`` [rad]:
    trim + (fin - trim) * dt / max(FS_TRIM_TAU_S, dt) (a first-order low-pass, Euler)."""
    tau = p.fs_trim_tau_s
    a = dt / tau if tau > dt else 1.0
    out = trim + (fin - trim) * a
    return out if math.isfinite(out) else trim
