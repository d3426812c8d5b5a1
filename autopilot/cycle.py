"""ONE control cycle, shared by every runner: measurement in; command, supervisor decision and a
typed log row out. Pure: no I/O, no clock.

``cycle(cc, state, inp) -> (state', CycleOutput)``. The in-process simulator (``auv-sim run``,
``sim_plant.closed_loop``), the autopilot process (``auv-autopilot``, lockstep and real time)
and the firmware's reports all go through it, so they cannot drift apart. One cycle:

1. the core's step (guidance (5)-(13) and the selected fin law; ``autopilot.core.step``), when
   the vehicle is armed and navigation is valid; otherwise the fin is neutral (0 rad) and the
   row's status says why (``STATUS_DISARMED``, ``STATUS_NAV_LOST``);
2. the failsafe supervisor (``autopilot.supervisor``) on what the autopilot knows: the
   freshness of navigation (a sample bit-identical to the previous one is a frozen sensor, not
   a fresh one; so is each of its groups, the position x, the depth z, the pitch theta,
   bit-identical while the sample's own rates say it moved: the navigation is fresh only while
   all three are, and the actions fly on the groups still fresh), the servo's report, the core's health, the
   envelope, the ground-station link; its override replaces the command (status
   ``STATUS_SUPERVISOR``);
3. the expected fin angle of a healthy servo under this command (:func:`fin_reference`, for
   the servo monitor of the next cycle);
4. the log row (:class:`autopilot.record.LogRow`): the measured state, the fin angle the fin
   reports, the command actually sent, every term of the law, the status.

With no valid sample at a tick (``inp.meas`` None: an invalid sample the lockstep protocol must
still answer) the supervisor runs on the held command and no row is written.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from . import core
from . import seabed as _sb
from .bottom import CLOSE, BottomState, bottom_mode, close_fin
from .fallback import trim_update
from .record import LogRow
from .supervisor import (
    Action,
    Decision,
    SupervisorInput,
    SupervisorState,
    fin_reference,
    supervise,
)

__all__ = ["CycleConfig", "CycleState", "CycleInput", "CycleOutput", "ServoReport", "cycle",
           "initial_cycle_state", "STATUS_DISARMED", "STATUS_NAV_LOST", "STATUS_SUPERVISOR"]

#: Runtime states in the log's ``status`` column (the core's own are 0-2).
STATUS_DISARMED = 10  # not armed: fin neutral, the core not stepped
STATUS_NAV_LOST = 11  # the runtime's sensor failsafe (no valid sample): fin neutral
STATUS_SUPERVISOR = 12  # the failsafe supervisor overrides the command (neutral or surface)

_NAN = math.nan
_NAN4 = (_NAN,) * 4
_NAN15 = (_NAN,) * 15
_ZERO6 = (0.0,) * 6
_NAN_BEAMS = (_NAN,) * _sb.N_BEAMS
_ZERO_BEAMS = (0.0,) * _sb.N_BEAMS
_NO_DECISION = Decision(Action.NONE, None, (), frozenset())
#: SupervisorInput's lateral fields of a 2-D vehicle (the 3-D triggers off)
_NO_LATERAL = (False, 0.0, 0.0, False, None, 0.0, 0.0, False, False, False)
#: the hot path builds its NamedTuples with tuple.__new__ (the generated __new__ is a Python
#: function: ~1 us for 29 fields); the fields are the same, in the same order
_tnew = tuple.__new__
_abs, _max_reduce, _w_norms = np.abs, np.maximum.reduce, core.w_norms


@dataclass(frozen=True)
class CycleConfig:
    """What is constant between parameter changes: the core's configuration, the step function
    (``autopilot.core.step`` or the C core's, same signature) and whether the failsafe supervisor
    runs (off for the paper's open-loop-of-safety reproduction)."""

    core: core.CoreConfig
    step: Callable = core.step
    supervise: bool = True

    #: sign of a nose-up fin, -sgn(g_q) of (3): -1 with Table I (M_uu_delta < 0); derived
    fin_up: float = field(init=False, default=-1.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "fin_up", 1.0 if self.core.vehicle.M_uudelta > 0 else -1.0)


class ServoReport(NamedTuple):
    """The servo link's view for the supervisor: time [s] of its last valid status (None:
    never), the angle it reports [rad], and whether it reports a fault."""

    t_status: float | None
    angle_rad: float
    fault: bool
    conflict: bool = False  # the link saw two senders of one frame id (latched by the link)


class CycleInput(NamedTuple):
    """One tick's inputs. ``meas``: the navigation sample at control time meas.t [s] (None: no
    valid sample, see the module doc); ``fin_meas``: the fin angle the fin reports [rad] (for the
    log); ``dt``: the measured period [s] (real time) or None (the nominal h); ``t``: the
    control time [s] when ``meas`` is None."""

    meas: core.Measurement | None
    fin_meas: float = 0.0
    armed: bool = True
    nav_ok: bool = True
    dt: float | None = None
    servo: ServoReport | None = None
    gcs_link: bool = False
    gcs_t: float | None = None
    held_cmd: float = 0.0  # rad, the command held when meas is None
    t: float = 0.0
    #: the range readings delivered at this tick: (r, age, fwd_r, fwd_age), r and age each a
    #: tuple of SB_N_BEAMS floats (r [m]: NaN no reading, <= 0 no return; age [s]), fwd_r [m],
    #: fwd_age [s] the forward sonar's (NaN: none), as autopilot.seabed.RangeInput
    #: (autopilot.ranges.RangeCollector.take); an (r, age) pair is taken as no forward reading
    ranges: tuple | None = None
    #: the horizontal plane's view for the supervisor's 3-D triggers (autopilot.cycle3): the
    #: tuple (True, phi [rad], y_e [m], rudder_link, rudder_t [s], rudder expected [rad],
    #: rudder reported [rad], rudder fault, mission end, mission hold) of SupervisorInput's
    #: last fields; None: a 2-D vehicle
    lateral: tuple | None = None


class CycleState(NamedTuple):
    core: core.CoreState
    sup: SupervisorState
    last_diag: core.Diagnostics | None  # the law's terms of the last step taken
    sensor_t: float | None  # control time of the last fresh valid sample [s]
    prev_vals: tuple | None  # (x, z, theta, u, w, q) of the last sample (frozen-sensor check)
    fin_ref: float  # expected fin angle of a healthy servo [rad]
    fin_trim: float = 0.0  # rad, low-passed fin_ref of normal flight (autopilot.fallback)
    bf: BottomState = BottomState()  # the bottom-following mode machine (SB_ENABLE)
    #: control time [s] of the last sample in which the position x / the depth z / the pitch
    #: theta was not frozen (changed, or its rate says it did not move; None: never);
    #: sensor_t is the oldest of the three
    pos_t: float | None = None
    depth_t: float | None = None
    att_t: float | None = None


class CycleOutput(NamedTuple):
    command: float  # rad, what goes to the fin (always finite)
    status: int  # the row's status
    decision: Decision  # the supervisor's (events, active triggers, action)
    row: LogRow | None  # None when inp.meas is None
    disarm: bool  # the supervisor's action is DISARM: the runtime disarms
    nan_blocked: bool  # the command was non-finite and was replaced by 0 (never expected)
    bottom_events: tuple[str, ...] = ()  # the bottom-following mode's transitions (SB_ENABLE)


def initial_cycle_state(cfg: core.CoreConfig, s0: float = 0.0) -> CycleState:
    """Zero estimates, s = s0, a fresh supervisor, neutral expected fin."""
    return CycleState(core.initial_state(cfg, s0), SupervisorState(), None, None, None, 0.0, 0.0)


def _sb_cols(t: _sb.SeabedTerms | None) -> tuple[float, float, float]:
    """The log's alt_hat, b_hat, sb_rejected of the estimator's terms (NaN: off)."""
    if t is None:
        return (_NAN, _NAN, _NAN)
    return (t[1], t[0], float(sum(t[10])))  # alt_hat, b_under, rejected


#: the smallest change over one period that a sample's own rates must predict before an
#: unchanged position or depth [m] / pitch [rad] counts as frozen: above the float32 link's
#: resolution (7.6e-6 m at 100 m, 2.4e-7 rad at pi), so a vehicle at rest in a noise-free
#: simulation (its pitch converged bit for bit) is not taken for a frozen sensor. At 200 Hz:
#: 4 mm/s of depth rate, 0.01 deg/s of pitch rate
_MOVE_M = 2e-5
_MOVE_RAD = 1e-6


def _moved(vals: tuple, group: int, h: float) -> bool:
    """The sample (x, z, theta, u, w, q) says its group 0 (x), 1 (z) or 2 (theta) moved over the
    period h [s] by more than _MOVE_M / _MOVE_RAD: by the kinematics (1),
    x_dot = u cos(theta) + w sin(theta), z_dot = -u sin(theta) + w cos(theta), theta_dot = q."""
    _, _, th, u, w, q = vals
    if group == 2:
        return abs(q) * h > _MOVE_RAD
    c, s = math.cos(th), math.sin(th)
    rate = u * c + w * s if group == 0 else -u * s + w * c
    return abs(rate) * h > _MOVE_M


def _finite(vals: tuple) -> bool:
    for v in vals:
        if not math.isfinite(v):
            return False
    return True


def cycle(cc: CycleConfig, cs: CycleState, inp: CycleInput) -> tuple[CycleState, CycleOutput]:
    """One control cycle (see the module doc). Never raises on odd inputs; the command is
    always finite."""
    # (the NamedTuples are unpacked once: a field read by name costs as much as an unpack)
    cfg = cc.core
    m, fin_meas, armed, nav_ok, dt, srv, gcs_link, gcs_t, held_cmd, t_in, ranges, lat = inp
    st, sup, last_diag, sensor_t, prev_vals, fin_ref, fin_trim, bf, pos_t, depth_t, att_t = cs
    s_logged = st.s
    out = None
    sb_on = cfg.params.sb_enable
    mode = _NAN
    bev: tuple[str, ...] = ()
    if m is None:
        t = t_in
        cmd = held_cmd
        status = core.STATUS_OK
    else:
        t = m.t
        if sb_on:
            if not st.sb and armed and nav_ok:
                s_logged = m.x  # the online path's first step puts s at the vehicle's x
            # the bottom-following mode from the estimator's terms of the last step
            bf, mode, bev = bottom_mode(cfg.params, bf, t,
                                        last_diag[10] if last_diag is not None else None)
        if armed and nav_ok:
            if sb_on:
                # ranges: RangeCollector.take()'s (r, age, fwd_r, fwd_age); an (r, age) pair
                # (no forward sonar) gets the RangeInput's defaults (fwd_r NaN, fwd_age 0)
                rng = (_sb.RangeInput(mode, _NAN_BEAMS, _ZERO_BEAMS) if ranges is None
                       else _tnew(_sb.RangeInput, (mode, *ranges)) if len(ranges) == 4
                       else _sb.RangeInput(mode, *ranges))
                st, out = cc.step(cfg, st, m, dt, rng)
            elif dt is None:
                st, out = cc.step(cfg, st, m)
            else:
                st, out = cc.step(cfg, st, m, dt)
            cmd, status, diag = out
            if diag is not None:
                last_diag = diag
        else:
            cmd, status = 0.0, STATUS_DISARMED if not armed else STATUS_NAV_LOST
        if cc.supervise:  # navigation freshness, for the supervisor's SENSOR trigger
            vals = m[1:]  # x, z, theta, u, w, q
            if vals != prev_vals and _finite(vals):  # bit-identical to the last: frozen
                # per group (position x, depth z, attitude theta): a group bit-identical to the
                # last sample while the others move is frozen if the sample's own rates say it
                # moved (_moved); a depth at or above the water surface (z <= 0) counts as
                # fresh (the surface holds it there)
                if pos_t is None or depth_t is None or att_t is None:  # the first valid one
                    pos_t = depth_t = att_t = t
                else:
                    h = cfg.h
                    if vals[0] != prev_vals[0] or not _moved(vals, 0, h):
                        pos_t = t
                    if vals[1] != prev_vals[1] or vals[1] <= 0.0 or not _moved(vals, 1, h):
                        depth_t = t
                    if vals[2] != prev_vals[2] or not _moved(vals, 2, h):
                        att_t = t
                sensor_t = min(pos_t, depth_t, att_t)
            prev_vals = vals
    if mode == CLOSE and armed and nav_ok:
        # the bottom is too close: climb at SB_CLIMB_DEG (the supervisor may override it)
        cmd = close_fin(cfg.params, m.theta, m.q, cc.fin_up)
        status = STATUS_SUPERVISOR
    nan_blocked = not math.isfinite(cmd)
    if nan_blocked:  # the core guarantees a finite command; checked again here
        cmd = 0.0
    dec = _NO_DECISION
    disarm = False
    if cc.supervise:
        W = st.W
        est = float(_max_reduce(_abs(W), None)) if W.size else 0.0
        # the state the supervisor sees: this sample's (prev_vals was just set to it), or the
        # last valid one's (m None)
        sv = prev_vals or _ZERO6  # x, z, theta, u, w, q
        sup, dec = supervise(cfg.params, sup, _tnew(SupervisorInput, (
            t, armed, sensor_t, sv[2], sv[1],  # theta, z
            last_diag[0][8] if last_diag is not None else 0.0,  # g.z_e
            out[1] if out is not None else 0,  # the core's status
            max(est, abs(st.E_hat)),
            srv is not None,
            srv[0] if srv is not None else None,
            fin_ref,
            srv[1] if srv is not None else 0.0,
            srv[2] if srv is not None else False,
            srv[3] if srv is not None else False,
            gcs_link, gcs_t,
            sv[5],  # q
            cc.fin_up, fin_trim, att_t, depth_t, *(lat or _NO_LATERAL))))
        action, override = dec[0], dec[1]
        if action == Action.DISARM and armed:
            disarm = True
            cmd = 0.0
        elif armed and override is not None:
            cmd = override
            status = STATUS_SUPERVISOR
        elif not armed:
            cmd = 0.0
        # the expected fin angle feeds the supervisor's servo monitor, and its mean while the
        # fin is under closed-loop control (armed, fresh navigation: the core's law or the
        # fallback's pitch loop) the trim the fallback holds without navigation
        fin_ref = fin_reference(fin_ref, cmd, cfg.h, cfg.params.fin_lambda_s, cfg.dc_max)
        if armed and sensor_t == t:
            fin_trim = trim_update(cfg.params, fin_trim, fin_ref, cfg.h)
    row = None
    if m is not None:
        mt, mx, mz, mth, mu, mw, mq = m
        if last_diag is None:
            row = _tnew(LogRow, (mt, mx, mz, mth, mw, mq, fin_meas, cmd, *_NAN4, s_logged,
                                 *_NAN15, float(status), _NAN, _NAN, _NAN, float(mode),
                                 _NAN, _NAN, _NAN))
        else:
            g, A, d0, d1A, e_sgn, comp, dca, sat, e_hat, W = last_diag[:10]
            norms = _w_norms(W)
            # g: x_e 7, z_e 8, v_e 9, s_dot 10, v_v 11, q_d 16, q_e 17 (autopilot.guidance)
            row = _tnew(LogRow, (mt, mx, mz, mth, mw, mq, fin_meas, cmd,
                                 g[7], g[8], g[9], g[17], s_logged, mu, g[11], g[16], g[10],
                                 A, d0, d1A, e_sgn, comp, dca, float(sat), e_hat, *norms,
                                 float(status), g[0], g[1], g[2], float(mode),
                                 *_sb_cols(last_diag[10])))
    new = _tnew(CycleState, (st, sup, last_diag, sensor_t, prev_vals, fin_ref, fin_trim, bf,
                             pos_t, depth_t, att_t))
    return new, _tnew(CycleOutput, (cmd, status, dec, row, disarm, nan_blocked, bev))
