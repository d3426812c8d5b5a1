"""The surfacing study: every failsafe trigger, fired over the campaign's range of initial states
and disturbances, judged on what the vehicle does (z(t), theta(t)), in process.

Each case flies the saturated law with the supervisor on (``sim_plant.closed_loop``) and fires
one trigger at a time ``t_fire`` through a path a real run has:

| trigger | injection |
|---|---|
| SENSOR | the navigation freezes at t_fire (every channel held: a frozen sensor) |
| SERVO_FOLLOW | the servo slows to 10 deg/s at t_fire without saying so (the monitor finds it) |
| SERVO_FAULT | the servo slows to 10 deg/s at t_fire and says so (fault bits) |
| SERVO_SILENT | the servo stops reporting at t_fire (the plant then holds the fin: immobile) |
| SERVO_CONFLICT | a second sender forges one far-step FIN_CMD (+30 deg) at t_fire |
| CORE | FS_EST_MAX set to 1 at t_fire (the adaptive estimates exceed it) |
| PITCH | FS_PITCH_DEG set to 1 at t_fire (starts up to 1.2 rad = 69 deg: inside the default 70) |
| DEPTH | FS_DEPTH_MAX_M set to 0.1 at t_fire |
| HEIGHT | FS_HEIGHT_M set to 0.1 at t_fire (fires once the vehicle is above the path) |
| GCS | the ground station's heartbeats stop at t_fire, FS_GCS_TMO_S = 1 s |

Parameters set mid-run are what a ground station's PARAM_SET does. The verdict
(:func:`judge`), with the stated times:

* **never loops**: |theta(t)| < 90 deg over the whole run (true pitch, unwrapped);
* **SURFACE** (with navigation): z <= FS_SURF_Z_M within ``surface_time_bound(z)`` = 30 s +
  (z + 5 m) / 0.2 m/s of the action's start, z the depth then, and z <= 2 m from then on;
* **NEUTRAL** (with navigation): |theta| <= 10 deg over the last 20 s of the run; or, beyond
  about 1.3x the disturbance (39), where no fin angle holds level pitch, nose-up over the last
  20 s and shallower than at the action's start (the disturbance pitches it up: it climbs), or
  at the surface;
* **no navigation** (SENSOR, default action NEUTRAL): the fin holds its trim (SURFACE: the trim
  plus FS_SURF_TRIM_DEG nose-up, docs/failsafes.md); never loops once the trim is learnt
  (navigation lost after 3 FS_TRIM_TAU_S = 15 s of flight); lost earlier: reported, not judged
  (without attitude no fin law can hold this vehicle: its pitch is unstable open loop at the
  nominal disturbance; a real vehicle aborts by hardware: drop weight, propulsion off);
* **fin immobile** (SERVO_SILENT, stuck): no fin law can act; reported, not judged
  (a real vehicle drops its ascent weight; not in the model).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from autopilot.params import Params
from autopilot.record import LOG_COLUMNS

from ..closed_loop import RunSpec, run
from ..models.sensors import SensorModel
from ..models.servo_model import Fault, ServoConfig

__all__ = ["TRIGGERS", "Case", "Outcome", "cases", "fly", "judge", "surface_time_bound"]

TRIGGERS = ("SENSOR", "SERVO_FOLLOW", "SERVO_FAULT", "SERVO_SILENT", "SERVO_CONFLICT", "CORE",
            "PITCH", "DEPTH", "HEIGHT", "GCS")
#: triggers after which the fin cannot move: reported, not judged
FIN_IMMOBILE = frozenset({"SERVO_SILENT"})
_C = {c: i for i, c in enumerate(LOG_COLUMNS)}
_P = Params({})
#: the slowest climb of the surface action over 0-2x the disturbance (39) with Table I [m/s]
#: (no disturbance: the fin saturates nose-up at 5-10 deg pitch, about 0.22 m/s from 50 m)
CLIMB_MIN_M_S = 0.2
SURFACE_SETTLE_S = 30.0  # s, allowance for turning to the climb pitch
#: the slowest fin [deg/s] the fallback's pitch loop is stated for (at 3 deg/s it loops at 2x
#: the disturbance: docs/failsafes.md)
SLOW_FIN_DPS = 10.0
#: after surfacing the vehicle stays within this of the surface [m]
SURFACE_HOLD_M = 2.0
#: closed-loop flight [s] after which the trim is learnt (3 FS_TRIM_TAU_S: 95 %)
TRIM_LEARNT_S = 3.0 * _P.fs_trim_tau_s


PULL_UP_M = 5.0  # m, depth lost pulling up from the steepest dive of the range (69 deg)


def surface_time_bound(z_m: float) -> float:
    """The stated time [s] to reach FS_SURF_Z_M from depth z_m [m] once SURFACE acts:
    30 s + (z + 5 m) / 0.2 m/s."""
    return SURFACE_SETTLE_S + (max(z_m, 0.0) + PULL_UP_M) / CLIMB_MIN_M_S


@dataclass(frozen=True)
class Case:
    trigger: str
    x0: float  # m
    z0: float  # m
    theta0: float  # rad
    disturbance: float  # scale of (39)
    t_fire: float  # s
    duration_s: float = 340.0

    def spec(self) -> RunSpec:
        """The in-process run of this case."""
        t = self.t_fire
        kw: dict = {}
        params: dict = {}
        changes: tuple = ()
        if self.trigger == "SENSOR":
            kw["sensors"] = SensorModel(freeze_after_s=t)
        elif self.trigger == "SERVO_FOLLOW":
            kw["servo"] = ServoConfig()
            kw["servo_faults"] = (Fault("slow", SLOW_FIN_DPS, t),)
        elif self.trigger == "SERVO_FAULT":
            kw["servo"] = ServoConfig(report_faults=True)
            kw["servo_faults"] = (Fault("slow", 10.0, t),)
        elif self.trigger == "SERVO_SILENT":
            kw["servo"] = ServoConfig()
            kw["servo_faults"] = (Fault("silent", None, t),)
        elif self.trigger == "SERVO_CONFLICT":
            from ..processes.harness.faults import CanSpoof

            kw["servo"] = ServoConfig()
            kw["servo_faults"] = (CanSpoof("far_step", at_s=t),)
        elif self.trigger == "CORE":
            changes = ((t, {"FS_EST_MAX": 1.0}),)
        elif self.trigger == "PITCH":
            changes = ((t, {"FS_PITCH_DEG": 1.0}),)
        elif self.trigger == "DEPTH":
            changes = ((t, {"FS_DEPTH_MAX_M": 0.1}),)
        elif self.trigger == "HEIGHT":
            changes = ((t, {"FS_HEIGHT_M": 0.1}),)
        elif self.trigger == "GCS":
            params["FS_GCS_TMO_S"] = 1.0
            kw["gcs_until_s"] = t
        else:
            raise ValueError(f"unknown trigger {self.trigger!r}")
        return RunSpec(controller="saturated", initial=(self.x0, self.z0, self.theta0),
                       duration_s=self.duration_s, disturbance=self.disturbance,
                       params=params, param_changes=changes, supervise=True, **kw)


@dataclass
class Outcome:
    case: Case
    t_fire: float | None  # s, the trigger's FAILSAFE event (None: it never fired)
    action: str  # the most severe action taken
    t_action: float | None  # s, when that action started
    z_action: float  # m, depth then
    t_surfaced: float | None  # s, first z <= FS_SURF_Z_M at or after t_action
    max_abs_theta_deg: float
    z_max_after_m: float  # deepest after the trigger
    z_end_m: float
    theta_end_deg: float
    verdict: str  # "ok", "not judged: ..." or "FAIL: ..."
    t: np.ndarray | None = None  # s (kept for plots)
    z: np.ndarray | None = None  # m
    theta: np.ndarray | None = None  # rad

    @property
    def ok(self) -> bool:
        return not self.verdict.startswith("FAIL")


_SEVERITY = {"NONE": 0, "NEUTRAL": 1, "SURFACE": 2, "DISARM": 3}


def _events(ev: list[str], trigger: str) -> tuple[float | None, float | None, str,
                                                 float | None]:
    """Time of the first FAILSAFE event, of the trigger's own, the most severe action and
    when it started."""
    t_first = t_own = None
    best, t_best = "NONE", None
    for e in ev:
        if not e.startswith("FAILSAFE "):
            continue
        t = float(e.split("t=")[1].split("s")[0])
        act = e.rsplit("action ", 1)[1]
        if t_first is None:
            t_first = t
        if t_own is None and e.split()[1] == trigger:
            t_own = t
        if _SEVERITY.get(act, 0) > _SEVERITY[best]:
            best, t_best = act, t
    return t_first, t_own, best, t_best


def judge(case: Case, t: np.ndarray, z: np.ndarray, theta: np.ndarray,
          events: list[str], keep: bool = False) -> Outcome:
    """The verdict of one run (module doc) from the true z(t) [m] and theta(t) [rad]."""
    t_fire, t_own, action, t_act = _events(events, case.trigger)
    max_th = float(np.degrees(np.max(np.abs(theta))))
    z_surf = _P.fs_surf_z_m
    t_surf = None
    z_act = math.nan
    if t_act is not None:
        i0 = int(np.searchsorted(t, t_act))
        z_act = float(z[min(i0, len(z) - 1)])
        hit = np.nonzero(z[i0:] <= z_surf)[0]
        if hit.size:
            t_surf = float(t[i0 + hit[0]])
    after = t >= (t_fire if t_fire is not None else t[-1])
    z_max_after = float(np.max(z[after])) if after.any() else math.nan
    verdict = "ok"
    loop = f" (|theta| reached {max_th:.0f} deg)" if max_th >= 90.0 else ""
    if t_fire is None:
        verdict = "FAIL: the trigger never fired"
    elif case.trigger in FIN_IMMOBILE:
        verdict = "not judged: the fin cannot move" + loop
    elif case.trigger == "SENSOR" and t_own is not None and t_own < TRIM_LEARNT_S:
        verdict = "not judged: navigation lost before the trim was learnt" + loop
    elif loop:
        verdict = "FAIL: loop" + loop
    elif case.trigger == "SENSOR":  # no navigation: the trim held; never loops
        if t_own is None:
            verdict = "FAIL: SENSOR never fired"
    elif action == "SURFACE":
        bound = surface_time_bound(z_act)
        if t_surf is None:
            verdict = f"FAIL: not surfaced (z_end {z[-1]:.1f} m)"
        elif t_surf - t_act > bound:
            verdict = f"FAIL: surfaced after {t_surf - t_act:.0f} s > {bound:.0f} s"
        elif float(np.max(z[t >= t_surf])) > SURFACE_HOLD_M:
            verdict = f"FAIL: left the surface (z {float(np.max(z[t >= t_surf])):.1f} m)"
    elif action == "NEUTRAL":
        last = t >= t[-1] - 20.0
        level = float(np.degrees(np.max(np.abs(theta[last]))))
        climbing = bool(np.all(theta[last] > 0.0)) and z[-1] < z_act  # nose-up, going up
        if level > 10.0 and not climbing and not (t_surf is not None
                                                  and z[-1] <= SURFACE_HOLD_M):
            verdict = f"FAIL: neutral not level (|theta| {level:.0f} deg in the last 20 s)"
    out = Outcome(case, t_fire, action, t_act, z_act, t_surf, max_th, z_max_after,
                  float(z[-1]), float(np.degrees(theta[-1])), verdict)
    if keep:
        out.t, out.z, out.theta = t, z, theta
    return out


def fly(case: Case, keep: bool = False) -> Outcome:
    """Fly one case and judge it (``keep``: keep t, z, theta for plots)."""
    res = run(case.spec())
    d = res.data
    t, z, th = d[:, _C["t"]], d[:, _C["z"]], d[:, _C["theta"]]  # in process: the true state
    return judge(case, t, z, th, res.summary.get("failsafe_events", []), keep)


def cases(n_random: int, seed: int = 1, triggers: tuple[str, ...] = TRIGGERS,
          duration_s: float = 340.0) -> Iterator[Case]:
    """Per trigger: the 8 corners of the campaign's range (z0 in {1, 50} m, theta0 in
    {-1.2, 1.2} rad, disturbance in {0, 2}; x0 = 0, fired at 4 s), then ``n_random`` draws
    (x0 in [-30, 30] m, z0 in [1, 50] m, theta0 in [-1.2, 1.2] rad, disturbance in [0, 2],
    fired at t in [0.5, 40] s), from numpy's default_rng([seed, trigger index])."""
    for j, trig in enumerate(triggers):
        for z0 in (1.0, 50.0):
            for th0 in (-1.2, 1.2):
                for dist in (0.0, 2.0):
                    yield Case(trig, 0.0, z0, th0, dist, 4.0, duration_s)
        rng = np.random.default_rng([seed, j])
        for _ in range(n_random):
            yield Case(trig, float(rng.uniform(-30, 30)), float(rng.uniform(1, 50)),
                       float(rng.uniform(-1.2, 1.2)), float(rng.uniform(0, 2)),
                       float(rng.uniform(0.5, 40)), duration_s)
