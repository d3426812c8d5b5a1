"""Failsafe supervisor: a small pure state machine beside the control law (beyond the paper).

``supervise(params, state, inp) -> (state', decision)``. It watches the inputs the runtime gathers
(sensor freshness and validity, servo status, core health, the envelope, the ground-station
link), raises triggers after their timeouts, picks the most severe action of the active
triggers, and reports every transition as an event text (for STATUSTEXT and the logs).

| trigger | condition | parameter(s) | default action | recovery |
|---|---|---|---|---|
| SENSOR | no valid navigation sample for FS_SENS_TMO_S | FS_SENS_TMO_S | FS_ACT_SENS = neutral | auto, after FS_RECOVER_S of valid data |
| SERVO_SILENT | no valid servo status for FS_SRV_TMO_S | FS_SRV_TMO_S | FS_ACT_SRV = surface | auto, after FS_RECOVER_S of status |
| SERVO_FOLLOW | abs(expected - measured fin angle) > FS_SRV_ERR_DEG for FS_SRV_ERR_S | FS_SRV_ERR_DEG, FS_SRV_ERR_S | FS_ACT_SRV | latched: operator clear |
| SERVO_FAULT | the servo reports a fault bit (two consecutive statuses) | - | FS_ACT_SRV | latched |
| CORE | non-finite update, or an estimate beyond FS_EST_MAX | FS_EST_MAX | FS_ACT_CORE = neutral | latched |
| PITCH | abs(theta) > FS_PITCH_DEG | FS_PITCH_DEG | FS_ACT_ENV = surface | latched |
| DEPTH | z > FS_DEPTH_MAX_M | FS_DEPTH_MAX_M | FS_ACT_ENV | latched |
| HEIGHT | -z_e > FS_HEIGHT_M (too far above the path) | FS_HEIGHT_M | FS_ACT_ENV | latched |
| GCS | armed, no GCS heartbeat for FS_GCS_TMO_S (0 = off) | FS_GCS_TMO_S | FS_ACT_GCS = surface | auto |
| SERVO_CONFLICT | a second sender of one servo frame id (spoofer or misconfigured node) | - | FS_ACT_SRV | latched |
| ROLL | 3-D: abs(phi) > FS_ROLL_DEG | FS_ROLL_DEG | FS_ACT_ENV | latched |
| XTRACK | 3-D: abs(y_e) > FS_XTRACK_M (off the survey line) | FS_XTRACK_M | FS_ACT_ENV | latched |
| RUDDER_SILENT | 3-D: no valid rudder status for FS_SRV_TMO_S | FS_SRV_TMO_S | FS_ACT_SRV | auto |
| RUDDER_FOLLOW | 3-D: the rudder off its expected angle by FS_SRV_ERR_DEG for FS_SRV_ERR_S | FS_SRV_ERR_DEG, FS_SRV_ERR_S | FS_ACT_SRV | latched |
| RUDDER_FAULT | 3-D: the rudder servo reports a fault bit (two consecutive statuses) | - | FS_ACT_SRV | latched |
| MISSION_END | 3-D: armed, the horizontal virtual target past the end of a mission that ends the dive (NAV_LAND, RTL) | - | FS_ACT_MIS = surface | latched |
| MISSION_HOLD | 3-D: armed, the mission held (paused: autopilot.cycle3.Cycle3Config.hold) | - | FS_ACT_MIS | latched (the runner resumes with a new cycle state) |

The five 3-D triggers watch the horizontal plane (autopilot.cycle3); their actions are the
vertical plane's (the elevator flies NEUTRAL or SURFACE; the rudder goes neutral).

The two mission triggers are no faults: their events say ``MISSION END at t=...s: action ...``
and ``MISSION HOLD at t=...s: action ...`` (not FAILSAFE), and while either is active HEIGHT and
XTRACK are off (the vehicle leaves its path by design). After MISSION_END alone the rudder keeps
the horizontal law (the vehicle surfaces on the last leg's line); under MISSION_HOLD it is
neutral, as under any other action (autopilot.cycle3).

"Expected" is the fin angle a healthy servo would have: the commands passed through the nominal
lag FIN_LAMBDA_S and limit FIN_DC_MAX_DEG (:func:`fin_reference`). Comparing the measured angle
with the raw command instead would flag a healthy servo whenever the command moves faster than
the lag allows (the paper's saturated law switches between the limits after convergence).

Actions by severity: NONE (report only) < NEUTRAL (hold level pitch) < SURFACE (climb at
FS_SURF_PTCH_DEG, level off at the surface; ``SURFACED at t=...`` once z <= FS_SURF_Z_M)
< DISARM (fin 0, the runtime disarms; re-arm needed). NEUTRAL and SURFACE are closed loops on
the measured pitch, pitch rate and depth (:mod:`autopilot.fallback`); without fresh navigation
they fly on what is still fresh (the attitude ``att_t``, the depth ``depth_t``: the pitch loop on
the attitude, else the fin's trim, the low-passed fin of normal flight, SURFACE adding the
nose-up margin FS_SURF_TRIM_DEG), and SURFACE says what it flies on once it is not the whole
navigation (``SURFACE BASIS at t=...s: ...``, :func:`autopilot.fallback.surface_basis`;
``SupervisorState.surface_basis``). FS_PITCH_DEG (70 deg) is set from the vehicle's envelope
(docs/failsafes.md). Times are the runtime's clock in s (simulation time in lockstep,
monotonic time in real time); nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import IntEnum
from types import MappingProxyType
from typing import NamedTuple

from .fallback import BASIS_NAV, neutral_fin, surface_basis, surface_fin
from .params import SHARED, Params

__all__ = ["Trigger", "Action", "SupervisorInput", "SupervisorState", "Decision", "supervise",
           "clear_latched", "RECOVERABLE", "fin_reference"]


class Trigger(IntEnum):
    SENSOR = 0
    SERVO_SILENT = 1
    SERVO_FOLLOW = 2
    SERVO_FAULT = 3
    CORE = 4
    PITCH = 5
    DEPTH = 6
    HEIGHT = 7
    GCS = 8
    SERVO_CONFLICT = 9  # two sources on the servo link (commands or statuses): a spoofer
    ROLL = 10  # 3-D: the roll envelope
    XTRACK = 11  # 3-D: off the survey line
    RUDDER_SILENT = 12  # 3-D: the rudder servo's status stopped
    RUDDER_FOLLOW = 13  # 3-D: the rudder does not follow its command
    RUDDER_FAULT = 14  # 3-D: the rudder servo reports a fault
    MISSION_END = 15  # 3-D: the mission's last item flown, and it ends the dive (NAV_LAND, RTL)
    MISSION_HOLD = 16  # 3-D: the mission is held (paused): surface (FS_ACT_MIS), rudder neutral


class Action(IntEnum):
    NONE = 0
    NEUTRAL = 1
    SURFACE = 2
    DISARM = 3


#: Triggers that clear by themselves once their condition is gone for FS_RECOVER_S.
RECOVERABLE = frozenset({Trigger.SENSOR, Trigger.SERVO_SILENT, Trigger.GCS,
                         Trigger.RUDDER_SILENT})


class SupervisorInput(NamedTuple):
    """What the runtime knows at time t [s]. ``None`` times mean 'never received'; a servo or GCS
    time of None with ``servo_link``/``gcs_link`` False disables those triggers."""

    t: float
    armed: bool
    sensor_t: float | None  # time of the last valid navigation sample
    theta: float = 0.0  # rad, from the last valid sample
    z: float = 0.0  # m, depth
    z_e: float = 0.0  # m, cross-path error (negative: above the path)
    core_status: int = 0  # autopilot.core STATUS_* of the last step
    est_max: float = 0.0  # largest |estimate| in the core
    servo_link: bool = False
    servo_t: float | None = None  # time of the last valid servo status
    servo_cmd: float = 0.0  # rad, expected fin angle (fin_reference of the commands)
    servo_meas: float = 0.0  # rad, angle it reports
    servo_fault: bool = False
    servo_conflict: bool = False  # the servo link saw a second sender of one frame id
    gcs_link: bool = False
    gcs_t: float | None = None
    q: float = 0.0  # rad/s, pitch rate of the last valid sample (the fallback pitch loop)
    fin_up: float = -1.0  # sign of a nose-up fin, -sgn(g_q) of (3) (-1 with Table I)
    fin_trim: float = 0.0  # rad, the fin's trim in normal flight (held without navigation)
    #: time [s] of the last sample whose attitude (theta) / depth (z) was not frozen
    #: (autopilot.cycle): what the actions still fly on when the navigation as a whole is
    #: stale (autopilot.fallback).
    #: NaN: not told apart (as sensor_t); None: never
    att_t: float | None = math.nan
    depth_t: float | None = math.nan
    #: the horizontal plane of the 3-D autopilot (autopilot.cycle3); False: a 2-D vehicle, the
    #: five 3-D triggers are off
    lateral: bool = False
    phi: float = 0.0  # rad, roll of the last valid sample
    y_e: float = 0.0  # m, cross-track error (7) of the horizontal plane
    rudder_link: bool = False  # a rudder servo reports (its triggers are on)
    rudder_t: float | None = None  # time of the last valid rudder status
    rudder_cmd: float = 0.0  # rad, the rudder's expected angle (fin_reference of its commands)
    rudder_meas: float = 0.0  # rad, the angle it reports
    rudder_fault: bool = False
    #: the mission's last item is flown and it ends the dive (autopilot.mission: NAV_LAND,
    #: NAV_RETURN_TO_LAUNCH): MISSION_END, action FS_ACT_MIS (the surface by default)
    mission_end: bool = False
    #: the mission is held (paused; autopilot.cycle3.Cycle3Config.hold): MISSION_HOLD at once
    #: while armed, action FS_ACT_MIS (the surface by default)
    mission_hold: bool = False


class SupervisorState(NamedTuple):
    active: frozenset[Trigger] = frozenset()
    # debounce start / recovery timer per trigger (read-only: supervise() builds new dicts)
    cond_since: Mapping[Trigger, float] = MappingProxyType({})
    clear_since: Mapping[Trigger, float] = MappingProxyType({})
    start_t: float | None = None  # first call: ages of never-received data count from here
    transitions: int = 0
    surfaced: bool = False  # the surface action reached z <= FS_SURF_Z_M (reported once)
    #: what the surface action flies on now (autopilot.fallback.surface_basis; "" not yet)
    surface_basis: str = ""


class Decision(NamedTuple):
    action: Action
    fin_override: float | None  # rad; None: the core's command goes through
    events: tuple[str, ...]
    active: frozenset[Trigger]


_ACTION_PARAM = {
    Trigger.SENSOR: "fs_act_sens",
    Trigger.SERVO_SILENT: "fs_act_srv",
    Trigger.SERVO_FOLLOW: "fs_act_srv",
    Trigger.SERVO_FAULT: "fs_act_srv",
    Trigger.CORE: "fs_act_core",
    Trigger.PITCH: "fs_act_env",
    Trigger.DEPTH: "fs_act_env",
    Trigger.HEIGHT: "fs_act_env",
    Trigger.GCS: "fs_act_gcs",
    Trigger.SERVO_CONFLICT: "fs_act_srv",
    Trigger.ROLL: "fs_act_env",
    Trigger.XTRACK: "fs_act_env",
    Trigger.RUDDER_SILENT: "fs_act_srv",
    Trigger.RUDDER_FOLLOW: "fs_act_srv",
    Trigger.RUDDER_FAULT: "fs_act_srv",
    Trigger.MISSION_END: "fs_act_mis",
    Trigger.MISSION_HOLD: "fs_act_mis",
}


def fin_reference(x: float, cmd: float, dt: float, lam: float, limit: float) -> float:
    """Expected fin angle [rad] after dt [s] from x, the command cmd [rad] held: the exact
    solution of lam x_dot + x = clip(cmd, +-limit) (3); lam <= 0 [s] is no lag (the limited
    command). A non-finite command leaves x."""
    c = limit if cmd > limit else (-limit if cmd < -limit else cmd)
    if not math.isfinite(c):
        return x
    if lam <= 0.0:
        return c
    return c + (x - c) * math.exp(-dt / lam)


def action_of(p: Params, trig: Trigger) -> Action:
    return Action(int(getattr(p, _ACTION_PARAM[trig])))


def _age(t: float, since: float | None, start: float) -> float:
    return t - (start if since is None else since)


# the members as module constants (an enum class attribute lookup costs ~0.1 us)
(_SENSOR, _SERVO_SILENT, _SERVO_FOLLOW, _SERVO_FAULT, _CORE, _PITCH, _DEPTH, _HEIGHT, _GCS,
 _SERVO_CONFLICT) = (
    Trigger.SENSOR, Trigger.SERVO_SILENT, Trigger.SERVO_FOLLOW, Trigger.SERVO_FAULT, Trigger.CORE,
    Trigger.PITCH, Trigger.DEPTH, Trigger.HEIGHT, Trigger.GCS, Trigger.SERVO_CONFLICT)
_ROLL, _XTRACK, _RUDDER_SILENT, _RUDDER_FOLLOW, _RUDDER_FAULT, _MISSION_END, _MISSION_HOLD = (
    Trigger.ROLL, Trigger.XTRACK, Trigger.RUDDER_SILENT, Trigger.RUDDER_FOLLOW,
    Trigger.RUDDER_FAULT, Trigger.MISSION_END, Trigger.MISSION_HOLD)
#: the triggers that are the mission's own (no fault), with the word their event says
_MISSION_WORDS = {_MISSION_END: "MISSION END", _MISSION_HOLD: "MISSION HOLD"}
_NONE, _NEUTRAL, _SURFACE, _DISARM = Action.NONE, Action.NEUTRAL, Action.SURFACE, Action.DISARM
#: the core's status of a refused non-finite update (autopilot.core, shared.toml)
_NONFINITE_UPDATE = SHARED.status["NONFINITE_UPDATE"]
#: a debounce that any later step meets: the condition must hold on two consecutive steps [s]
_NEXT_STEP = 1e-9


def _fresh(p: Params, i: SupervisorInput, start: float) -> bool:
    """Navigation is fresh: a valid, changing sample within FS_SENS_TMO_S."""
    return i.sensor_t is not None and _age(i.t, i.sensor_t, start) <= p.fs_sens_tmo_s


def _chan_fresh(p: Params, t: float, chan_t: float | None) -> bool:
    """One channel group (attitude, depth) is fresh at t [s]: it changed within FS_SENS_TMO_S.
    ``chan_t`` None (never) or NaN (the group is not told apart: it goes with the navigation's
    sensor_t, whose freshness the caller ORs in) is not fresh on its own."""
    return chan_t is not None and t - chan_t <= p.fs_sens_tmo_s


def _conditions(p: Params, s: SupervisorState, i: SupervisorInput, start: float,
                fresh: bool) -> dict:
    """Raw condition of each trigger now, and the time it must have held (debounce) [s]."""
    c: dict[Trigger, tuple[bool, float]] = {}
    t = i.t
    c[_SENSOR] = (_age(t, i.sensor_t, start) > p.fs_sens_tmo_s, 0.0)
    if i.servo_link:
        c[_SERVO_SILENT] = (_age(t, i.servo_t, start) > p.fs_srv_tmo_s, 0.0)
        err = abs(i.servo_cmd - i.servo_meas)
        c[_SERVO_FOLLOW] = (
            not math.isfinite(err) or err > p.derived.fs_srv_err_rad, p.fs_srv_err_s
        )
        # a fault bit on two consecutive steps (one forged status between genuine ones, a
        # spoofer's, does not latch it; the forger is SERVO_CONFLICT's)
        c[_SERVO_FAULT] = (bool(i.servo_fault), _NEXT_STEP)
        c[_SERVO_CONFLICT] = (bool(i.servo_conflict), 0.0)
    c[_CORE] = (
        i.core_status == _NONFINITE_UPDATE or not math.isfinite(i.est_max)
        or i.est_max > p.fs_est_max, 0.0
    )
    c[_PITCH] = (fresh and abs(i.theta) > p.derived.fs_pitch_rad, 0.0)
    c[_DEPTH] = (fresh and i.z > p.fs_depth_max_m, 0.0)
    # the mission's end or hold surfaces the vehicle off its path: the path's errors are no
    # fault then (a hold acts at once: off from its first step on)
    ended = (_MISSION_END in s.active or _MISSION_HOLD in s.active
             or (i.mission_hold and i.lateral and i.armed))
    c[_HEIGHT] = (fresh and not ended and -i.z_e > p.fs_height_m, 0.0)
    if i.gcs_link and p.fs_gcs_tmo_s > 0:
        c[_GCS] = (i.armed and _age(t, i.gcs_t, start) > p.fs_gcs_tmo_s, 0.0)
    if i.lateral:  # the horizontal plane of the 3-D autopilot
        c[_ROLL] = (fresh and abs(i.phi) > p.derived.fs_roll_rad, 0.0)
        c[_XTRACK] = (fresh and not ended and abs(i.y_e) > p.fs_xtrack_m, 0.0)
        if i.rudder_link:
            c[_RUDDER_SILENT] = (_age(t, i.rudder_t, start) > p.fs_srv_tmo_s, 0.0)
            err = abs(i.rudder_cmd - i.rudder_meas)
            c[_RUDDER_FOLLOW] = (
                not math.isfinite(err) or err > p.derived.fs_srv_err_rad, p.fs_srv_err_s)
            c[_RUDDER_FAULT] = (bool(i.rudder_fault), _NEXT_STEP)
        if i.mission_end:
            c[_MISSION_END] = (i.armed, 0.0)
        if i.mission_hold:
            c[_MISSION_HOLD] = (i.armed, 0.0)
    return c


#: the decisions of a quiet step (no trigger on or pending), armed and disarmed
_QUIET_ARMED = Decision(Action.NONE, None, (), frozenset())
_QUIET_DISARMED = Decision(Action.NONE, 0.0, (), frozenset())


def supervise(
    p: Params, s: SupervisorState, i: SupervisorInput
) -> tuple[SupervisorState, Decision]:
    """One supervisor step at time i.t [s]. Pure; never raises on odd inputs."""
    start = i.t if s.start_t is None else s.start_t
    fresh = _fresh(p, i, start)
    cond = _conditions(p, s, i, start, fresh)
    if not (s.active or s.cond_since or s.clear_since):
        for on, _ in cond.values():
            if on:  # a condition on: the full step
                break
        else:  # all quiet, nothing pending: the state stays as it is (the common case)
            if s.start_t is None:
                s = SupervisorState(s.active, s.cond_since, s.clear_since, start, s.transitions,
                                    s.surfaced, s.surface_basis)
            return s, (_QUIET_ARMED if i.armed else _QUIET_DISARMED)
    active = set(s.active)
    cond_since = dict(s.cond_since)
    clear_since = dict(s.clear_since)
    events: list[str] = []
    for trig, (on, debounce) in cond.items():
        if on:
            clear_since.pop(trig, None)
            t0 = cond_since.setdefault(trig, i.t)
            if trig not in active and i.t - t0 >= debounce:
                active.add(trig)
                act = action_of(p, trig)
                word = _MISSION_WORDS.get(trig)
                if word is not None:  # not a fault: the end of the dive, or the hold, asked for
                    events.append(f"{word} at t={i.t:.3f}s: action {act.name}")
                else:
                    events.append(f"FAILSAFE {trig.name} at t={i.t:.3f}s: action {act.name}")
        else:
            cond_since.pop(trig, None)
            if trig in active and trig in RECOVERABLE:
                c0 = clear_since.setdefault(trig, i.t)
                if i.t - c0 >= p.fs_recover_s:
                    active.discard(trig)
                    clear_since.pop(trig, None)
                    events.append(f"RECOVERED {trig.name} at t={i.t:.3f}s")
    # triggers whose source went away entirely (e.g. servo link closed) keep their state
    act = _NONE
    for trig in active:
        act = max(act, action_of(p, trig))
    surfaced = s.surfaced
    basis = s.surface_basis
    # what is still fresh when the navigation as a whole is not (the attitude, the depth)
    att = fresh or _chan_fresh(p, i.t, i.att_t)
    depth = fresh or _chan_fresh(p, i.t, i.depth_t)
    if not i.armed:
        fin = 0.0
    elif act == _SURFACE:
        fin = surface_fin(p, fresh, i.theta, i.q, i.z, i.fin_up, i.fin_trim, att, depth)
        new_basis = surface_basis(fresh, att, depth)
        if new_basis != basis:  # said when it degrades, and when it comes back
            if basis or new_basis != BASIS_NAV:
                events.append(f"SURFACE BASIS at t={i.t:.3f}s: {new_basis}")
            basis = new_basis
        if depth and not surfaced and i.z <= p.fs_surf_z_m:
            surfaced = True
            events.append(f"SURFACED at t={i.t:.3f}s: z = {i.z:.2f} m")
    elif act == _NEUTRAL:
        fin = neutral_fin(p, fresh, i.theta, i.q, i.fin_up, i.fin_trim, att)
    elif act == _DISARM:
        fin = 0.0
    else:
        fin = None
    fa = frozenset(active)
    new = SupervisorState(fa, cond_since, clear_since, start, s.transitions + len(events),
                          surfaced, basis)
    return new, Decision(act, fin, tuple(events), fa)


def clear_latched(s: SupervisorState, t: float) -> tuple[SupervisorState, tuple[str, ...]]:
    """Operator recovery: drop the latched triggers (they re-assert at once if still true)."""
    latched = [tr for tr in s.active if tr not in RECOVERABLE]
    if not latched:
        return s, ()
    ev = tuple(f"CLEARED {tr.name} by operator at t={t:.3f}s" for tr in sorted(latched))
    keep = frozenset(tr for tr in s.active if tr in RECOVERABLE)
    cs = {k: v for k, v in s.cond_since.items() if k in keep}
    return SupervisorState(keep, cs, dict(s.clear_since), s.start_t,
                           s.transitions + len(ev), False, s.surface_basis), ev
