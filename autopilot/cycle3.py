"""ONE control cycle of the 3-D autopilot (issue 24): both planes, one supervisor, one log row.

``cycle3(cc, state, inp) -> (state', Cycle3Output)``, pure like :func:`autopilot.cycle.cycle`,
which it is built on: the vertical plane IS today's cycle (its law, the bottom-following modes,
the failsafe supervisor, the fallback's NEUTRAL and SURFACE on the elevator), given the
along-track distance xi in place of x (:mod:`autopilot.core3d`). Around it:

1. the horizontal plane's step (:func:`autopilot.core3d.horizontal_step`: the paper's law on
   the rudder pair, mirrored), when armed with valid navigation; it gives xi;
2. the vertical cycle on (t, xi, z, theta, u, w, q), its supervisor told the horizontal plane's
   view (roll, cross-track error, the rudder servo's report: the 3-D triggers ROLL, XTRACK,
   RUDDER_*; :mod:`autopilot.supervisor`);
3. the rudder command: the law's, neutral (0) under any supervisor action, disarmed or without
   navigation (a vehicle that surfaces or holds level does so on a straight course, it does not
   circle), the held one when the tick has no valid sample; always finite;
4. the row: the 2-D cycle's columns (x the north position, xi in its own column) and
   :data:`autopilot.record3.LATERAL_COLUMNS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from . import core
from .core3d import Core3Config, Measurement3, along_track, horizontal_step
from .cycle import CycleConfig, CycleInput, CycleOutput, CycleState, ServoReport, cycle
from .cycle import initial_cycle_state as _initial_2d
from .supervisor import Action, Trigger, fin_reference

__all__ = ["Cycle3Config", "Cycle3State", "Cycle3Input", "Cycle3Output", "cycle3",
           "initial_cycle3_state"]

_NAN = math.nan
_tnew = tuple.__new__
_Measurement = core.Measurement
_NAN_LAT = (_NAN,) * 13  # chi_e ... h_w1_norm without a horizontal step


#: the supervisor's active set when only the mission's end acts
_ONLY_MISSION_END = frozenset({Trigger.MISSION_END})


@dataclass(frozen=True)
class Cycle3Config:
    """The two planes' core configuration (:class:`autopilot.core3d.Core3Config`), their step
    functions (Python's or the C core's) and whether the supervisor runs."""

    core: Core3Config
    step_v: Callable = core.step
    step_h: Callable = core.step
    supervise: bool = True
    #: the horizontal path parameter s_h [m] at which the mission ends the dive (its last item
    #: NAV_LAND or NAV_RETURN_TO_LAUNCH: autopilot.mission.Plan.end_s); beyond it the
    #: supervisor's MISSION_END (FS_ACT_MIS, the surface). inf: no such end (a path flown on)
    end_s: float = math.inf
    vert: CycleConfig = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "vert", CycleConfig(self.core.vert, self.step_v,
                                                     self.supervise))


class Cycle3State(NamedTuple):
    vert: CycleState
    horiz: core.CoreState
    psi_u: float  # rad, unwrapped heading (NaN: none yet)
    xi: float  # m, last along-track distance (NaN: none yet)
    diag_h: core.Diagnostics | None  # the horizontal law's terms of its last step
    rudder_ref: float  # rad, the expected angle of a healthy rudder servo


class Cycle3Input(NamedTuple):
    """One tick's inputs: as :class:`autopilot.cycle.CycleInput`, with the 3-D measurement, the
    rudder's reported angle [rad] and its servo report, the held rudder command [rad]."""

    meas: Measurement3 | None
    fin_meas: float = 0.0
    rudder_meas: float = 0.0
    armed: bool = True
    nav_ok: bool = True
    dt: float | None = None
    servo: ServoReport | None = None
    rudder_servo: ServoReport | None = None
    gcs_link: bool = False
    gcs_t: float | None = None
    held_cmd: float = 0.0
    held_rudder: float = 0.0
    t: float = 0.0
    ranges: tuple | None = None


class Cycle3Output(NamedTuple):
    command: float  # rad, the elevator pair's command (always finite)
    rudder: float  # rad, the rudder pair's command (always finite)
    status: int
    decision: object  # the supervisor's Decision
    row: tuple | None  # the 3-D cycle's row (N_CYCLE3_COLUMNS values); None without a sample
    disarm: bool
    nan_blocked: bool
    bottom_events: tuple[str, ...]
    vert: CycleOutput  # the vertical cycle's own output


def initial_cycle3_state(cfg: Core3Config, s_h0: float = 0.0,
                         s_v0: float | None = None) -> Cycle3State:
    """Zero estimates; the horizontal virtual target at s_h0 [m], the vertical at s_v0 (None:
    s_h0)."""
    return Cycle3State(_initial_2d(cfg.vert, s_h0 if s_v0 is None else s_v0),
                       core.initial_state(cfg.horiz, s_h0), _NAN, _NAN, None, 0.0)


def cycle3(cc: Cycle3Config, cs: Cycle3State, inp: Cycle3Input
           ) -> tuple[Cycle3State, Cycle3Output]:
    """One control cycle of both planes (see the module doc). Never raises on odd inputs."""
    (m, fin_meas, rudder_meas, armed, nav_ok, dt, srv, rsrv, gcs_link, gcs_t, held_cmd,
     held_rudder, t_in, ranges) = inp
    vcs, hst, psi_u, xi, diag_h, rudder_ref = cs
    c3 = cc.core
    s_h = hst.s
    rud = held_rudder
    mv = None
    h_status = _NAN
    if m is not None:
        if armed and nav_ok:
            hst, oh, psi_u, xi = horizontal_step(c3, hst, psi_u, xi, m, dt, cc.step_h)
            if oh[2] is not None:
                diag_h = oh[2]
            rud = -oh[0]
            h_status = float(oh[1])
        else:
            rud = 0.0
            if math.isfinite(m.x) and math.isfinite(m.y):
                xi = along_track(c3.path, s_h, m.x, m.y)
        mv = _tnew(_Measurement, (m.t, xi, m.z, m.theta, m.u, m.w, m.q))
    g_h = diag_h[0] if diag_h is not None else None
    lat = None
    if cc.supervise:
        lat = (True, m.phi if m is not None else 0.0, g_h[8] if g_h is not None else 0.0,
               rsrv is not None, rsrv[0] if rsrv is not None else None, rudder_ref,
               rsrv[1] if rsrv is not None else 0.0, rsrv[2] if rsrv is not None else False,
               s_h >= cc.end_s)
    vcs, vo = cycle(cc.vert, vcs, CycleInput(mv, fin_meas, armed, nav_ok, dt, srv, gcs_link,
                                              gcs_t, held_cmd, t_in, ranges, lat))
    dec = vo.decision
    if not armed or vo.disarm or (dec[0] != Action.NONE and dec[3] != _ONLY_MISSION_END):
        # any supervisor action: the rudder neutral. The mission's end alone keeps the
        # horizontal law on the path's straight beyond its end: the vehicle surfaces on the
        # last leg's line (a neutral rudder under the heel of the propeller's torque circles)
        rud = 0.0
    nan_blocked = vo.nan_blocked
    if not math.isfinite(rud):
        rud, nan_blocked = 0.0, True
    hcfg = c3.horiz
    if cc.supervise:
        rudder_ref = fin_reference(rudder_ref, rud, hcfg.h, hcfg.params.fin_lambda_s,
                                   hcfg.dc_max)
    row = None
    if vo.row is not None:
        r2 = vo.row
        row2 = (r2[0], m.x, *r2[2:])  # x: the north position (the vertical plane's is xi)
        if g_h is not None:
            # g: x_d 0, z_d (y_d) 1, z_e (y_e) 8, v_e 9, q_d 16, q_e 17 (autopilot.guidance);
            # the mirror undone: chi_e = -v_e, r_d = -q_d, r_e = -q_e, rudder = -delta
            seg = c3.path.segments[c3.path.locate(s_h)].label
            lat_cols = (g_h[8], -g_h[9], -g_h[16], -g_h[17], s_h, g_h[0], g_h[1], float(seg),
                        float(diag_h[7]), h_status, -diag_h[6], diag_h[8],
                        float(core.w_norms(diag_h[9])[1]))
        else:
            lat_cols = _NAN_LAT
        row = (*row2, m.y, m.phi, psi_u if psi_u == psi_u else m.psi, m.v, m.p, m.r,
               rudder_meas, rud, xi, *lat_cols)
    new = _tnew(Cycle3State, (vcs, hst, psi_u, xi, diag_h, rudder_ref))
    return new, _tnew(Cycle3Output, (vo.command, rud, vo.status, dec, row, vo.disarm,
                                     nan_blocked, vo.bottom_events, vo))
