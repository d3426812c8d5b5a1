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

**Per-leg altitudes** (issue 25, ``Cycle3Config.altitudes``): a mission's legs may follow the
seabed at different altitudes. Each distinct altitude has its own vertical
:class:`~autopilot.cycle.CycleConfig`, built once (``__post_init__``), whose parameters are the
run's with ``SB_ALT_M`` that altitude (so everything that reads it reads the leg's: the online
path's target ``b_hat(s + SB_LOOK_M) - SB_ALT_M``, the bottom-following modes' CLOSE and STEEP
thresholds, the supervisor's HEIGHT on that path), and its step function (Python's, or the C
core's made for it by ``make_step``). Each step flies the entry whose ``s_h0`` is at or before
the horizontal virtual target's s (before the step): a bisection on a precomputed tuple. The
vertical cycle's state (the seabed estimator, the online path's generator, the supervisor, the
adaptive estimates) carries over the switch, so the change of altitude is flown by the
generator's own limits (the target's low-pass SB_TGT_TAU_M, the curvature SB_CURV, the slope
SB_SLOPE_DEG, :mod:`autopilot.seabed`). With no altitudes the step is today's, bit for bit.

**A held mission** (``Cycle3Config.hold``): the supervisor's MISSION_HOLD acts at once while
armed (FS_ACT_MIS, the surface by default) and the rudder is neutral: a paused vehicle surfaces
and does not fly the path (the propeller's heel circles it near where it was: within about 6 m
in tests/sil_can/test_mission_restart.py). It is not cleared by itself: the runner resumes
with a new configuration (``hold=False``) and a fresh cycle state.
"""

from __future__ import annotations

import math
from bisect import bisect_right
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
    functions (Python's or the C core's) and whether the supervisor runs; a mission's end, its
    per-leg altitudes and whether it is held (the module doc).

    Raises:
        ValueError: ``altitudes`` malformed (not ((s_h0 [m], altitude [m]), ...) sorted by
            s_h0 with the first s_h0 = -inf, or an altitude that is not finite), an altitude
            outside SB_ALT_M's bounds (:class:`autopilot.params.ParamError`), an altitude
            other than SB_ALT_M with a ``step_v`` other than :func:`autopilot.core.step` and
            no ``make_step`` (the legs would fly another core than the rest), or ``hold``
            without the supervisor (nothing would hold).
    """

    core: Core3Config
    step_v: Callable = core.step
    step_h: Callable = core.step
    supervise: bool = True
    #: the horizontal path parameter s_h [m] at which the mission ends the dive (its last item
    #: NAV_LAND or NAV_RETURN_TO_LAUNCH: autopilot.mission.Plan.end_s); beyond it the
    #: supervisor's MISSION_END (FS_ACT_MIS, the surface). inf: no such end (a path flown on)
    end_s: float = math.inf
    #: per-leg altitudes above the seabed: ((s_h0 [m], altitude [m]), ...) sorted by s_h0, the
    #: first s_h0 = -inf; from s_h0 on (the horizontal virtual target's s) the vertical plane
    #: follows the seabed at that altitude (autopilot.mission_flight.MissionFlight.altitudes).
    #: Used with SB_ENABLE 1 only (with 0 the vertical plane flies the path's depths). ():
    #: SB_ALT_M throughout
    altitudes: tuple[tuple[float, float], ...] = ()
    #: makes a vertical step function for a core configuration (the C core's factory, e.g.
    #: ``lambda cfg: autopilot.ccore.make_c_step(cfg)``), for the altitudes other than
    #: SB_ALT_M; None: :func:`autopilot.core.step`
    make_step: Callable | None = None
    #: the mission is held (paused): the supervisor's MISSION_HOLD at once while armed
    #: (FS_ACT_MIS, the surface by default), the rudder neutral, HEIGHT and XTRACK off
    hold: bool = False
    vert: CycleConfig = field(init=False)
    #: the s_h0 [m] of the altitudes after the first (bisected each step); () without altitudes
    alt_s: tuple[float, ...] = field(init=False, default=())
    #: the vertical cycle configuration of each altitude entry (len(alt_s) + 1 of them)
    alt_vert: tuple[CycleConfig, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        vert = CycleConfig(self.core.vert, self.step_v, self.supervise)
        object.__setattr__(self, "vert", vert)
        if self.hold and not self.supervise:
            raise ValueError("a held mission needs the supervisor (supervise=True)")
        alts = self.altitudes
        if not alts or not self.core.vert.params.sb_enable:
            return
        _check_altitudes(alts)
        base = self.core.vert
        by_alt: dict[float, CycleConfig] = {float(base.params.sb_alt_m): vert}
        cfgs = []
        for _, alt in alts:
            a = float(alt)
            if a not in by_alt:
                if self.make_step is None and self.step_v is not core.step:
                    raise ValueError(f"altitude {a:g} m: a step_v other than core.step needs "
                                     "make_step for the legs' configurations")
                ccfg = core.make_config(base.params.replace(SB_ALT_M=a), base.path,
                                        base.vehicle, base.disturbance_scale)
                step = core.step if self.make_step is None else self.make_step(ccfg)
                by_alt[a] = CycleConfig(ccfg, step, self.supervise)
            cfgs.append(by_alt[a])
        object.__setattr__(self, "alt_s", tuple(float(s0) for s0, _ in alts[1:]))
        object.__setattr__(self, "alt_vert", tuple(cfgs))


def _check_altitudes(alts: tuple) -> None:
    """Raises ValueError unless ``alts`` is ((s_h0 [m], altitude [m]), ...), sorted by s_h0,
    the first s_h0 -inf, the others finite, every altitude finite."""
    prev = -math.inf
    for k, e in enumerate(alts):
        try:
            s0, alt = (float(v) for v in e)
        except (TypeError, ValueError):
            raise ValueError(f"altitudes[{k}] is not (s_h0 [m], altitude [m]): {e!r}") from None
        if k == 0:
            if s0 != -math.inf:
                raise ValueError(f"altitudes[0]: the first s_h0 must be -inf, not {s0!r}")
        elif not (math.isfinite(s0) and s0 >= prev):
            raise ValueError(f"altitudes[{k}]: s_h0 {s0!r} m is not finite and sorted "
                             f"(after {prev!r})")
        if not math.isfinite(alt):
            raise ValueError(f"altitudes[{k}]: altitude {alt!r} m is not finite")
        prev = s0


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
               s_h >= cc.end_s, cc.hold)
    alt_s = cc.alt_s  # per-leg altitudes: the entry of the virtual target's s (before the step)
    vc = cc.vert if not alt_s else cc.alt_vert[bisect_right(alt_s, s_h)]
    vcs, vo = cycle(vc, vcs, CycleInput(mv, fin_meas, armed, nav_ok, dt, srv, gcs_link, gcs_t,
                                        held_cmd, t_in, ranges, lat))
    dec = vo.decision
    if not armed or vo.disarm or (dec[0] != Action.NONE and dec[3] != _ONLY_MISSION_END):
        # any supervisor action: the rudder neutral (MISSION_HOLD's too: a held vehicle does
        # not fly the path). The mission's end alone keeps the horizontal law on the path's
        # straight beyond its end: the vehicle surfaces on the last leg's line (a neutral
        # rudder under the heel of the propeller's torque circles)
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
