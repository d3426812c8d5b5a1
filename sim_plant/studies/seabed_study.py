"""The seabed study: the bottom-following autopilot (SB_ENABLE = 1) flown over every seabed family
x range-sensor condition x altitude set-point, in process, judged on the true altitude.

Each run (:class:`Job`) flies ``sim_plant.closed_loop.run`` with the supervisor on over
``make_seabed(family)``, starting level at x = -4 m, 5 m above its set-point over the seabed
(z = b(-4) - altitude - 5), for ``duration`` s (210 s: x from -4 m to about 260 m at 1.25 m/s, every family's features).
The sensor conditions (:func:`condition_model`, all seeded 0, so conditions share their draws):

| condition | range sensors |
|---|---|
| clean | exact ranges |
| noise | 0.1 m Gaussian (altimeter-grade) |
| ardusub | ArduSub's bundle 2: 0.1 m noise + 0.2 outliers/s of N(5 m, 2 m) added |
| dropouts | 0.1 m noise + 30 % dropouts + 0.15 s latency |
| lost | 0.1 m noise + no return at all for 10 s from t = 60 s |

Per run: the summary figures of ``autopilot.record.bottom_summary``, seconds per mode,
rejections per reason, and the *reaction* to the sensor condition: max |z(t) - z_clean(t)| [m]
against the same family and altitude flown with clean ranges (over their common time span). In
the lost condition, HOLD's depth hold (max |z - z at HOLD entry| over HOLD) and CLIMB's climb
rate (-dz/dt over CLIMB).

The verdict (:func:`verdict`) per family x altitude x condition: ``collision``; else
``climbed early`` (STEEP engaged) / ``too close`` (CLOSE engaged), with the minimum altitude;
else ``followed`` when the minimum true altitude over the run is at least half the set-point;
else ``low`` (below half the set-point and CLOSE never engaged).

``--range-forward`` flies every job with the forward-looking sonar fitted
(``RangeSensorModel.forward``: sim_plant.models.rangers.ForwardSonar's defaults, 6 deg cone,
5 Hz, 0.5-30 m, under the condition's noise, dropouts, latency, outliers and lost window);
each row's ``forward`` says whether it was (1) or not (0). Both engines fly it (the compiled
loop's forward readings are the Python loop's, bit for bit).

Beside the grid, the paper's seabed at 5 m with 0.1 m noise is flown on the known path (40)
(params {}: today's mode, the path known, ``path = known`` in runs.csv) next to the online path.

Results do not depend on ``--workers`` (the runs are independent and deterministic; the table is
written in grid order).

Engines (``--engine``, ENGINES; issue 26): ``compiled`` (the default:
sim_plant.compiled.loop.run_compiled, the whole closed loop in C) or ``python``
(sim_plant.closed_loop.run, the reference); the rows are the same (runs.csv byte-equal; over a
SpectralSum seabed the raw floats within 1e-12 m, docs/compiled.md). A job the compiled engine
refuses (NotCompiled) is flown in Python and counted (``engine_fallbacks``).

``--random N`` flies N random seabeds (sim_plant/models/seabed_random.py: draw i of
``--random-seed`` for i from ``--random-start``) instead of the families, each under the
conditions x set-points given (default: noise, 5 m, 120 s), in batches of seabeds, the rows
streamed to runs.csv (FIELDS + RANDOM_FIELDS, no traces kept); report.md then states the goal
(min true altitude >= half the set-point in >= 99.9 % of the feasible runs) with the
Clopper-Pearson bound, the tail quantiles (sim_plant/studies/tails.py), the failures by verdict
and the worst 10 runs, each with its replay command.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import io
import json
import math
import multiprocessing as mp
import re
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from autopilot import core
from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from autopilot.seabed import MODE, MODE_NAMES, REJECT

from .. import plots
from ..closed_loop import RunSpec
from ..models.rangers import ARDUSUB_OUTLIERS, RangeSensorModel
from ..models.seabed import HULL_RADIUS_M, SEABED_NAMES, Seabed, make_seabed
from ..models.seabed_random import draw_random, draw_seabed, random_name
from .engines import DEFAULT_ENGINE, ENGINES, check_engine, fly
from .resources import Progress, peak_rss

__all__ = ["FAMILIES", "CONDITIONS", "ALTITUDES", "FIELDS", "ENGINES", "DEFAULT_ENGINE", "Job",
           "RANDOM_FIELDS", "condition_model", "jobs", "random_jobs", "check_engine", "fly", "fly_job",
           "fly_seabed", "random_study", "verdict", "trim_fin_deg", "study", "main"]

FAMILIES: tuple[str, ...] = SEABED_NAMES
#: The engines that fly a job: the compiled closed loop (C) and the Python reference.
CONDITIONS: tuple[str, ...] = ("clean", "noise", "ardusub", "dropouts", "lost")
ALTITUDES: tuple[float, ...] = (2.0, 5.0, 10.0)
#: the quick grid (tests): 2 families x 2 conditions x 1 altitude, 30 s
QUICK = {"families": ("paper", "step"), "conditions": ("clean", "ardusub"), "altitudes": (5.0,),
         "duration": 30.0}
X0_M = -4.0
START_ABOVE_M = 5.0  # the start is this far above the set-point altitude
LOST_WINDOW_S = (60.0, 70.0)
#: the comparison of the paper's seabed: altitude, condition
PAPER_ALT_M, PAPER_COND = 5.0, "noise"
#: the issue's claims on the paper's seabed
CLAIM_SETTLE_M, CLAIM_MIN_ALT_M = 0.25, 2.5
#: the outlier claim: the reaction to ArduSub's outliers [m]
CLAIM_REACTION_M = 0.5
FIG_DPI = 80
#: the steady-state figures are over t >= this [s]
STEADY_FROM_S = 40.0
_DECIM = 10  # traces kept for the figures: every 10th step (20 Hz)
_C = {c: i for i, c in enumerate(LOG_COLUMNS)}
_P = Params({})
#: the nominal vehicle's climb and descent limits of the path [deg] (autopilot.trim: from its
#: trim; SB_SLOPE_DEG and SB_DESC_DEG are their caps)
_SB_LIM = core.make_config(_P).sb_lim
_CLIMB_DEG = math.degrees(math.atan(_SB_LIM.climb))
_DESC_DEG = math.degrees(math.atan(_SB_LIM.desc))
_TAN30 = _P.derived.sb_dvl_tan
_RISE = re.compile(r"terrain rises (-?[0-9.]+) deg")
_TRACE_COLS = ("t", "x", "z", "z_d", "b_hat", "b_true", "alt_true", "bf_mode")


def condition_model(name: str) -> RangeSensorModel:
    """The range sensor model of a condition (module doc). Raises ValueError on an unknown one."""
    if name == "clean":
        return RangeSensorModel()
    if name == "noise":
        return RangeSensorModel(noise_sd_m=0.1)
    if name == "ardusub":
        return ARDUSUB_OUTLIERS
    if name == "dropouts":
        return RangeSensorModel(noise_sd_m=0.1, dropout_p=0.3, latency_s=0.15)
    if name == "lost":
        return RangeSensorModel(noise_sd_m=0.1, lost=(LOST_WINDOW_S,))
    raise ValueError(f"unknown condition {name!r} (one of {', '.join(CONDITIONS)})")


#: the full study flies each run this long [s]: x to about 260 m, past every family's features
FULL_DURATION_S = 210.0


@dataclass(frozen=True)
class Job:
    """One run: the seabed (a family of FAMILIES, or a random draw), the sensor condition, the
    altitude set-point [m], the duration [s], the path (online or known) and whether the
    forward-looking sonar is fitted."""

    family: str  # a FAMILIES name, or the random draw's name (RandomSeabed.name)
    condition: str
    altitude: float  # m, SB_ALT_M
    duration_s: float = 120.0
    path: str = "online"  # "online": SB_ENABLE 1; "known": the paper's path (40), params {}
    draw: tuple[int, int] | None = None  # (seed, index) of a random seabed (seabed_random)
    forward: bool = False  # the forward-looking sonar fitted (--range-forward)

    def seabed(self) -> Seabed:
        """The job's seabed: ``make_seabed(family)``, or draw ``index`` of ``seed``
        (:func:`sim_plant.models.seabed_random.draw_seabed`)."""
        if self.draw is not None:
            return draw_seabed(*self.draw)[2]
        return make_seabed(self.family)

    def spec(self) -> RunSpec:
        sb = self.seabed()
        z0 = sb.depth(X0_M) - self.altitude - START_ABOVE_M
        params = ({"SB_ENABLE": 1, "SB_ALT_M": self.altitude} if self.path == "online" else {})
        rg = condition_model(self.condition)
        if self.forward:
            rg = dataclasses.replace(rg, forward=True)
        return RunSpec(initial=(X0_M, z0, 0.0), duration_s=self.duration_s, params=params,
                       seabed=sb, rangers=rg, supervise=True)


def jobs(families: Sequence[str], conditions: Sequence[str], altitudes: Sequence[float],
         duration_s: float, forward: bool = False) -> list[Job]:
    """The grid in its order (family, then altitude, then condition), then the paper
    comparison's runs not already in it (the online and the known path, 5 m, noise); every
    job with the forward sonar when ``forward``."""
    out = [Job(f, c, float(a), duration_s, forward=forward) for f in families
           for a in altitudes for c in conditions]
    for path in ("online", "known"):
        j = Job("paper", PAPER_COND, PAPER_ALT_M, duration_s, path, forward=forward)
        if j not in out:
            out.append(j)
    return out


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where mask is True."""
    m = np.concatenate(([False], mask, [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def fly_job(job: Job, engine: str = DEFAULT_ENGINE) -> dict:
    """Fly one job with ``engine`` (:func:`fly`): its figures (a flat dict; ``_engine`` the
    engine that flew it), the true z(t) (for the reaction) and, for the noise condition and the
    known path, traces for the figures.

    Raises:
        ValueError: an unknown engine; as :func:`fly`."""
    res, by = fly(job.spec(), engine)
    d, s = res.data, res.summary
    t, x, z = d[:, _C["t"]], d[:, _C["x"]], d[:, _C["z"]]
    alt = d[:, _C["alt_true"]]
    mode = d[:, _C["bf_mode"]]
    i_min = int(np.nanargmin(alt))
    r: dict = {
        "_engine": by,
        "family": job.family, "condition": job.condition, "altitude_m": job.altitude,
        "path": job.path, "forward": job.forward, "duration_s": job.duration_s,
        "t_end_s": float(t[-1]), "x_end_m": float(x[-1]),
        "approach_end_s": s["approach_end_s"],
        "altitude_error_rms_m": s["altitude_error_rms_m"],
        "altitude_error_max_m": s["altitude_error_max_m"],
        "min_altitude_m": s["min_altitude_m"],
        "min_altitude_all_m": s["min_altitude_all_m"],
        "min_altitude_x_m": float(x[i_min]), "min_altitude_t_s": float(t[i_min]),
        "altitude_settle_s": s["altitude_settle_s"],
        "collisions": s["collisions"], "collision_t_s": s["collision_t_s"],
        "collision_x_m": float(x[-1]) if s["collisions"] else None,
        # the fin's peak rate [deg/s] (autopilot.record's fin metrics; random mode's column)
        "peak_fin_rate_dps": (s.get("fin") or {}).get("peak_fin_rate_deg_s"),
    }
    for name in MODE_NAMES:
        r[f"mode_{name}_s"] = s["mode_time_s"][name]
    for name in REJECT:
        r[f"rej_{name}"] = s["outliers_rejected"][name]
    r["readings_accepted"] = s["readings_accepted"]
    r["bottom_events"] = len(s["bottom_events"])
    # the steady state: from STEADY_FROM_S on (the approach's transient over)
    e = alt[t >= STEADY_FROM_S] - job.altitude
    e = e[np.isfinite(e)]
    r["steady_rms_m"] = float(np.sqrt(np.mean(e * e))) if len(e) else None
    r["steady_max_m"] = float(np.max(np.abs(e))) if len(e) else None
    # the lost condition: HOLD's depth hold, CLIMB's climb
    hold = _segments(mode == MODE["HOLD"])
    climb = _segments(mode == MODE["CLIMB"])
    h = float(t[1] - t[0]) if len(t) > 1 else 0.0
    r["hold_entry_t_s"] = r["hold_s"] = r["hold_dev_m"] = r["hold_zd_dev_m"] = None
    r["climb_entry_t_s"] = r["climb_s"] = r["climb_rate_m_s"] = r["climb_rate_max_m_s"] = None
    if hold:
        a, b = hold[0]
        r["hold_entry_t_s"] = float(t[a])
        r["hold_s"] = (b - a) * h
        r["hold_dev_m"] = float(np.max(np.abs(z[a:b] - z[a])))
        zd = d[a:b, _C["z_d"]]
        r["hold_zd_dev_m"] = float(np.max(np.abs(zd - zd[0])))
    if climb:
        a, b = climb[0]
        r["climb_entry_t_s"] = float(t[a])
        r["climb_s"] = (b - a) * h
        if b - a > 1:
            r["climb_rate_m_s"] = float(-(z[b - 1] - z[a]) / (t[b - 1] - t[a]))
    # STEEP: where it first engaged, the steepest rise it was entered on
    steep = _segments(mode == MODE["STEEP"])
    r["steep_entry_x_m"] = float(x[steep[0][0]]) if steep else None
    rises = [float(m_.group(1)) for e in s["bottom_events"]
             for m_ in [_RISE.search(e)] if m_]
    r["steep_rise_max_deg"] = max(rises) if rises else None
    # CLOSE: the pitch and the flight path angle it climbs at (medians over CLOSE, from 1 s
    # after entry), the path's distance from the vehicle when it ends
    close = _segments(mode == MODE["CLOSE"])
    r["close_theta_deg"] = r["close_gamma_deg"] = r["close_exit_gap_m"] = None
    r["close_exit_path_alt_m"] = None
    if close:
        th = d[:, _C["theta"]]
        k1 = max(int(round(1.0 / h)), 1) if h > 0 else 1
        idx = np.concatenate([np.arange(a + k1, b - 1) for a, b in close if b - 1 > a + k1]
                             or [np.zeros(0, int)]).astype(int)
        if len(idx):
            gam = np.degrees(np.arctan2(-(z[idx + 1] - z[idx]), x[idx + 1] - x[idx]))
            r["close_theta_deg"] = float(np.degrees(np.median(th[idx])))
            r["close_gamma_deg"] = float(np.median(gam))
        b = close[0][1]
        r["close_exit_path_alt_m"] = None
        if b < len(z):
            r["close_exit_gap_m"] = float(d[b, _C["z_d"]] - z[b])
            r["close_exit_path_alt_m"] = float(d[b, _C["b_true"]] - d[b, _C["z_d"]])
    if climb:
        a, b = climb[0]
        k5 = max(int(round(0.5 / h)), 1) if h > 0 else 1
        if b - a > k5:
            r["climb_rate_max_m_s"] = float(np.max(-(z[a + k5:b] - z[a:b - k5])) / (k5 * h))
    r["events"] = list(s["bottom_events"])
    r["_z"] = z.astype(np.float64)
    if job.condition == PAPER_COND or job.path == "known":
        r["_trace"] = {c: d[::_DECIM, _C[c]].copy() for c in _TRACE_COLS}
    return r


def verdict(r: dict) -> str:
    """followed / climbed early (STEEP) / too close (CLOSE) / low / collision (module doc)."""
    if r["collisions"]:
        return "collision"
    steep, close = r["mode_STEEP_s"] > 0.0, r["mode_CLOSE_s"] > 0.0
    if steep and close:
        return "climbed early + too close"
    if steep:
        return "climbed early"
    if close:
        return "too close"
    m = r["min_altitude_all_m"]
    if m is not None and m < 0.5 * r["altitude_m"]:
        return "low"
    return "followed"


_SHORT = {"followed": "ok", "climbed early": "STEEP", "too close": "CLOSE",
          "climbed early + too close": "STEEP+CLOSE", "low": "LOW", "collision": "**HIT**"}


# ---- vehicle facts ------------------------------------------------------------------------------

def trim_fin_deg(gamma_deg: float, d: float) -> float:
    """The steady fin [deg] that flies a straight path of slope gamma_deg (positive: climbing)
    at u0 under d x the nominal disturbance (39): f_w = 0 solved for w (theta = gamma +
    atan2(w, u0)), then delta = -f_q / g_q."""
    from scipy.optimize import brentq

    from autopilot.vehicle import load_vehicle

    v = load_vehicle()
    u, g = v.u0, math.radians(gamma_deg)
    dw, dq = v.a_w * d, v.a_q * d
    w = brentq(lambda w: v.f_w(u, w, 0.0, g + math.atan2(w, u), dw), -3.0, 3.0)
    return math.degrees(-v.f_q(u, w, 0.0, g + math.atan2(w, u), dq) / v.g_q(u))


def _trim_range(gamma_deg: float) -> tuple[float, float]:
    vals = [trim_fin_deg(gamma_deg, d) for d in (0.9, 1.1)]
    return min(vals), max(vals)


_SLOPE = re.compile(r"slope([0-9.]+)$")


def _foot_x(fam: str) -> float | None:
    """x [m] where the family's first rise starts (None: no single feature)."""
    if _SLOPE.match(fam):
        return 30.0
    if fam == "step":
        return 50.0
    if fam == "ridge":
        return 70.0 - 4.0 / math.tan(math.radians(12.0))
    return None


def _why(fam: str, alt: float, r: dict, slope_deg: float, clean: dict | None = None) -> str:
    """The why of a verdict that is not simply 'followed', from the numbers."""
    lim = _CLIMB_DEG
    look = alt * _TAN30
    u0 = 1.25
    tau = float(getattr(_P, "sb_curv_tau_m", 0.0))  # the curvature's low-pass along s [m]
    # m of track to reach the slope limit from level (about: the low-pass delays the ramp)
    ramp = math.tan(math.radians(lim)) / _P.sb_curv + tau
    parts = []
    m = _SLOPE.match(fam)
    if m:
        n = float(m.group(1))
        c_lo, c_hi = _trim_range(min(n, lim))
        if n > lim:
            gain = 8.0 * math.tan(math.radians(lim)) / math.tan(math.radians(n))
            parts.append(f"terrain {n:g} deg > the path's {lim:.1f} deg limit: over the 8 m rise "
                         f"({8.0 / math.tan(math.radians(n)):.1f} m of track) a {lim:.1f} deg path "
                         f"gains only {gain:.1f} m, {8.0 - gain:.1f} m short unless it climbs "
                         f"early; the fore beam sees {look:.2f} m ahead ({look / u0:.1f} s)")
            t_lo, t_hi = _trim_range(n)
            parts.append(f"flying {n:g} deg would need {t_lo:.0f}-{t_hi:.0f} deg of trim "
                         f"climbing (the descent at {n:g} deg "
                         f"{_trim_range(-n)[0]:.0f}-{_trim_range(-n)[1]:.0f} deg of 30)")
        else:
            d_lo, d_hi = _trim_range(-n)
            parts.append(f"terrain {n:g} deg <= the {lim:.1f} deg limit (trim {c_lo:.0f}-"
                         f"{c_hi:.0f} deg climbing, {d_lo:.0f}-{d_hi:.0f} deg diving, of 30); "
                         f"the path reaches its slope only after {ramp:.1f} m (SB_CURV)")
    elif fam == "step":
        need = max(0.0, 2.0 + HULL_RADIUS_M - alt)
        parts.append(f"2 m cliff at {alt:g} m altitude: the fore beam sees it {look:.2f} m "
                     f"({look / u0:.1f} s) ahead; the path needs {ramp:.1f} m to reach its "
                     f"{lim:.1f} deg slope (SB_CURV {_P.sb_curv:g}/m"
                     + (f", SB_CURV_TAU_M {tau:g} m" if tau else "")
                     + f": about {0.5 * _P.sb_curv * max(look - tau, 0.0) ** 2:.2f}"
                     f" m gained over {look:.2f} m) and {2.0 / math.tan(math.radians(lim)):.1f} m "
                     f"to climb 2 m at {lim:.1f} deg; it must climb {need:.2f} m before the cliff"
                     " to clear it")
    elif fam == "ridge":
        parts.append(f"12 deg flanks (<= {lim:.1f} deg), 4 m high")
    else:
        parts.append(f"max slope {slope_deg:.1f} deg")
    mn = r["min_altitude_all_m"]
    s = (f"min altitude {mn:.2f} m at x = {r['min_altitude_x_m']:.1f} m"
         if mn is not None else "no altitude")
    if r["mode_STEEP_s"] > 0:
        s += f"; STEEP {r['mode_STEEP_s']:.1f} s"
        foot = _foot_x(fam)
        if r["steep_entry_x_m"] is not None:
            s += f", first at x = {r['steep_entry_x_m']:.1f} m"
            if foot is not None:
                dd = foot - r["steep_entry_x_m"]
                s += (f" ({dd:.1f} m before the foot at {foot:.1f} m)" if dd >= 0 else
                      f" ({-dd:.1f} m past the foot at {foot:.1f} m)")
        if r["steep_rise_max_deg"] is not None:
            s += f", on an estimated rise of up to {r['steep_rise_max_deg']:.1f} deg"
    if r["mode_CLOSE_s"] > 0:
        s += f"; CLOSE {r['mode_CLOSE_s']:.1f} s"
        if r["close_gamma_deg"] is not None:
            s += (f" (pitch {r['close_theta_deg']:.1f} deg, climbing at "
                  f"{r['close_gamma_deg']:.1f} deg)")
    if r["collisions"]:
        s += f"; collision at t = {r['collision_t_s']:.1f} s, x = {r['collision_x_m']:.2f} m"
    if clean is not None and clean is not r:
        s += (f"; with exact ranges: {clean['verdict']}, min altitude "
              f"{_n(clean['min_altitude_all_m'])} m")
    return "; ".join(parts) + ". Measured: " + s


# ---- the study ----------------------------------------------------------------------------------

FIELDS: tuple[str, ...] = (
    "family", "condition", "altitude_m", "path", "forward", "duration_s", "t_end_s", "x_end_m",
    "approach_end_s", "altitude_error_rms_m", "altitude_error_max_m", "min_altitude_m",
    "min_altitude_all_m", "min_altitude_x_m", "min_altitude_t_s", "altitude_settle_s",
    "steady_rms_m", "steady_max_m", "collisions", "collision_t_s", "collision_x_m",
    *(f"mode_{n}_s" for n in MODE_NAMES), *(f"rej_{n}" for n in REJECT),
    "readings_accepted", "bottom_events", "reaction_m", "reaction_t_s",
    "hold_entry_t_s", "hold_s", "hold_dev_m", "hold_zd_dev_m", "climb_entry_t_s", "climb_s",
    "climb_rate_m_s", "climb_rate_max_m_s", "steep_entry_x_m", "steep_rise_max_deg",
    "close_theta_deg", "close_gamma_deg", "close_exit_gap_m", "close_exit_path_alt_m",
    "reaction_vs_noise_m", "verdict")


def _fmt(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        return f"{v:.4f}"
    return str(v)


def _reactions(results: list[dict]) -> None:
    """reaction_m, reaction_t_s: max |z - z_clean| against the family/altitude's clean run;
    reaction_vs_noise_m: max |z - z_noise| against its 0.1 m noise run (the conditions share
    their noise draws: what the outliers, dropouts, latency or loss add to the noise)."""
    clean = {(r["family"], r["altitude_m"]): r for r in results
             if r["condition"] == "clean" and r["path"] == "online"}
    noise = {(r["family"], r["altitude_m"]): r for r in results
             if r["condition"] == "noise" and r["path"] == "online"}
    for r in results:
        c = clean.get((r["family"], r["altitude_m"]))
        r["reaction_m"] = r["reaction_t_s"] = r["reaction_vs_noise_m"] = None
        nz = noise.get((r["family"], r["altitude_m"]))
        if nz is not None and r["path"] == "online" and r["condition"] not in ("clean",):
            n = min(len(r["_z"]), len(nz["_z"]))
            dzn = r["_z"][:n] - nz["_z"][:n]
            i = int(np.argmax(np.abs(dzn)))
            r["reaction_vs_noise_m"] = float(abs(dzn[i]))
            r["_rvn"] = (float(dzn[i]), i * r["t_end_s"] / max(len(r["_z"]) - 1, 1))
        if c is None or r["path"] != "online":
            continue
        n = min(len(r["_z"]), len(c["_z"]))
        dz = np.abs(r["_z"][:n] - c["_z"][:n])
        i = int(np.argmax(dz))
        h = r["t_end_s"] / max(len(r["_z"]) - 1, 1)
        r["reaction_m"] = float(dz[i])
        r["reaction_t_s"] = i * h


def write_csv_rows(stream: TextIO, results: Iterable[dict], header: bool = True,
                   fields: Sequence[str] = FIELDS) -> None:
    """Write the rows (``fields``, formatted as runs.csv) to a text stream, the header first
    unless ``header`` is False."""
    w = csv.writer(stream, lineterminator="\n")
    if header:
        w.writerow(fields)
    for r in results:
        w.writerow([_fmt(r.get(f)) for f in fields])


def write_csv(path: Path, results: list[dict]) -> None:
    """runs.csv: the header and one row per run (:func:`write_csv_rows`)."""
    buf = io.StringIO()
    write_csv_rows(buf, results)
    path.write_text(buf.getvalue())


def study(job_list: list[Job], workers: int, engine: str = DEFAULT_ENGINE,
          stats: dict | None = None) -> list[dict]:
    """Fly the jobs with ``engine`` (``workers`` processes; 1: in this process), in the list's
    order. ``stats`` (a dict) gets ``engine`` and ``engine_fallbacks`` (jobs the compiled
    engine refused, flown in Python).

    Raises:
        ValueError: an unknown engine (before any run)."""
    check_engine(engine)
    f = functools.partial(fly_job, engine=engine)
    if workers <= 1:
        results = [f(j) for j in job_list]
    else:
        with mp.get_context("fork").Pool(workers) as pool:
            results = pool.map(f, job_list, chunksize=1)
    _reactions(results)
    for r in results:
        r["verdict"] = verdict(r)
    if stats is not None:
        stats.update(engine=engine,
                     engine_fallbacks=sum(r["_engine"] != engine for r in results))
    return results


# ---- random seabeds (--random N) ----------------------------------------------------------------

#: The extra columns of runs.csv in random mode (``params``: the draw's parameters, JSON).
RANDOM_FIELDS: tuple[str, ...] = ("seed", "index", "random_family", "feasible", "max_rise_deg",
                                  "params", "peak_fin_rate_dps")
#: Random mode's defaults: the 0.1 m noise condition, 5 m, 120 s (x to about 146 m: every
#: family's features start by x = 60 m; sim_plant/models/seabed_random.py).
RANDOM_DEFAULTS = {"conditions": ("noise",), "altitudes": (5.0,), "duration": 120.0}
#: The goal of issue 26: min true altitude >= GOAL_FRAC x the set-point in >= GOAL_OK of the
#: feasible runs.
GOAL_FRAC, GOAL_OK = 0.5, 0.999

_random_draw = functools.lru_cache(maxsize=16)(draw_random)


def random_jobs(n: int, seed: int, start: int, conditions: Sequence[str],
                altitudes: Sequence[float], duration_s: float,
                forward: bool = False) -> list[list[Job]]:
    """The jobs of random seabeds ``start`` .. ``start + n - 1`` of ``seed``, grouped per
    seabed (its altitudes, then conditions, as :func:`jobs`); each job's family is the draw's
    name (``r<seed>-<index>-<family>``); with the forward sonar when ``forward``.

    Raises:
        ValueError: n < 0, or seed or start negative."""
    if n < 0:
        raise ValueError(f"--random {n}: not >= 0")
    return [[Job(random_name(seed, i), c, float(a), duration_s, "online", (seed, i), forward)
             for a in altitudes for c in conditions] for i in range(start, start + n)]


def fly_seabed(group: Sequence[Job], engine: str = DEFAULT_ENGINE) -> list[dict]:
    """Fly the jobs of one random seabed (:func:`random_jobs`) with ``engine``: their rows,
    the reactions within the group (against its clean / noise runs when they are in it), the
    verdicts and RANDOM_FIELDS; the traces and event texts dropped, so that a study of many
    seabeds keeps rows only.

    Raises:
        ValueError: an unknown engine; as :func:`fly`."""
    rows = [fly_job(j, engine) for j in group]
    _reactions(rows)
    for r, j in zip(rows, group, strict=True):
        assert j.draw is not None
        d = _random_draw(*j.draw)
        r["verdict"] = verdict(r)
        r.update(seed=d.seed, index=d.index, random_family=d.family, feasible=d.feasible,
                 max_rise_deg=d.max_rise_deg,
                 params=json.dumps({k: round(v, 6) for k, v in d.params.items()},
                                   sort_keys=True))
        for k in ("_z", "_trace", "_rvn", "events"):
            r.pop(k, None)
    return rows


def random_study(groups: list[list[Job]], workers: int, engine: str = DEFAULT_ENGINE,
                 stream: TextIO | None = None, stats: dict | None = None,
                 progress: Progress | None = None) -> list[dict]:
    """Fly the random seabeds' groups (:func:`fly_seabed`; ``workers`` processes, batches of
    seabeds) in order, each row written to ``stream`` (runs.csv: FIELDS + RANDOM_FIELDS, the
    header first) as it comes. ``stats`` gets ``engine``, ``engine_fallbacks``, ``seabeds``.
    ``progress`` is told each seabed flown.

    Raises:
        ValueError: an unknown engine (before any run)."""
    check_engine(engine)
    f = functools.partial(fly_seabed, engine=engine)
    fields = FIELDS + RANDOM_FIELDS
    if stream is not None:
        write_csv_rows(stream, [], fields=fields)
    rows: list[dict] = []

    def take(it: Iterable[list[dict]]) -> None:
        for g in it:
            rows.extend(g)
            if stream is not None:
                write_csv_rows(stream, g, header=False, fields=fields)
            if progress is not None:
                progress.update(1)

    if workers <= 1:
        take(map(f, groups))
    else:
        chunk = max(1, min(32, len(groups) // (4 * workers)))
        with mp.get_context("fork").Pool(workers) as pool:
            take(pool.imap(f, groups, chunksize=chunk))
    if stats is not None:
        stats.update(engine=engine, seabeds=len(groups),
                     engine_fallbacks=sum(r["_engine"] != engine for r in rows))
    return rows


def _worst_key(r: dict) -> float:
    """The worst-runs order (higher is worse): -(min true altitude / set-point); no altitude
    at all is the worst."""
    m = r["min_altitude_all_m"]
    return -(m / r["altitude_m"]) if m is not None else math.inf


def replay_worst(rows: list[dict], duration: float, k: int = 10,
                 engine: str = "python") -> list[dict]:
    """Fly the ``k`` worst runs of a random study again, alone, with ``engine`` (the Python
    reference by default) and compare every runs.csv field (FIELDS + RANDOM_FIELDS, as
    written): per run its ``row`` (the study's), ``replayed`` (the replay's row) and ``differ``
    (the fields whose written values differ; [] when the replay gives the same figures)."""
    from . import tails

    out = []
    for r in tails.worst_runs(rows, _worst_key, k):
        job = Job(random_name(r["seed"], r["index"]), r["condition"], float(r["altitude_m"]),
                  duration, "online", (r["seed"], r["index"]), bool(r.get("forward")))
        rr = fly_seabed([job], engine)[0]
        differ = [f for f in FIELDS + RANDOM_FIELDS if _fmt(r.get(f)) != _fmt(rr.get(f))]
        out.append({"row": r, "replayed": rr, "differ": differ})
    return out


def _goal_fail(r: dict) -> bool:
    """The run breaks the goal: a collision, or min true altitude < GOAL_FRAC x the set-point
    (no altitude at all counts as a failure)."""
    m = r["min_altitude_all_m"]
    return bool(r["collisions"]) or m is None or not m >= GOAL_FRAC * r["altitude_m"]


def _replay(r: dict, duration: float) -> str:
    return (f".venv/bin/python tools/seabed_study.py --random 1 --random-seed {r['seed']} "
            f"--random-start {r['index']} --conditions {r['condition']} --altitudes "
            f"{r['altitude_m']:g} --duration {duration:g} --engine python"
            + (" --range-forward" if r.get("forward") else "") + " --out /tmp/replay")


def _random_report(rows: list[dict], a: argparse.Namespace, wall: float, stats: dict,
                   replays: list[dict] | None = None) -> str:
    """report.md of random mode: the families' verdicts, the goal over the feasible runs with
    the Clopper-Pearson bound, the tail quantiles, the failure taxonomy and the worst runs."""
    n_sb = stats["seabeds"]
    L = ["# Bottom following over random seabeds", "",
         f"Reproduce: `.venv/bin/python tools/seabed_study.py --random {a.random} --random-seed "
         f"{a.random_seed} --random-start {a.random_start} --conditions {','.join(a._conds)} "
         f"--altitudes {','.join(f'{x:g}' for x in a._alts)} --duration {a.duration:g} "
         f"--engine {a.engine} --out {a.out}`. {n_sb} seabeds, {len(rows)} runs of "
         f"{a.duration:g} s, {wall:.1f} s wall with {a.workers} workers ({a.engine} engine, "
         f"{stats['engine_fallbacks']} runs flown in python instead; "
         f"{n_sb / wall if wall > 0 else math.nan:.1f} seabeds/s), on code {a.code_version}.",
         "", "Seabeds: sim_plant/models/seabed_random.py (families x parameters, draw i of seed "
         "s from SeedSequence(s).spawn). Feasible: no rise steeper than the random families'"
         f" SLOPE_LIMIT_DEG over the window flown (the path's climb limit is now the "
         f"vehicle's, {_CLIMB_DEG:.1f} deg). Verdicts as the fixed study's.", "",
         "| family | runs | feasible | " + " | ".join(_SHORT) + " |",
         "|---|---|---|" + "---|" * len(_SHORT)]
    fams = sorted({r["random_family"] for r in rows})
    for f in fams:
        rs = [r for r in rows if r["random_family"] == f]
        L.append(f"| {f} | {len(rs)} | {sum(bool(r['feasible']) for r in rs)} | "
                 + " | ".join(str(sum(r["verdict"] == v for r in rs)) for v in _SHORT) + " |")
    feas = [r for r in rows if r["feasible"]]
    fails = [r for r in feas if _goal_fail(r)]
    L += ["", "## The goal", "",
          f"Min true altitude >= {GOAL_FRAC:g} x the set-point (and no collision) in at least "
          f"{100 * GOAL_OK:g} % of the feasible runs."]
    try:
        from . import tails
    except ImportError:  # the tails module is not there: the counts only
        tails = None
    if feas:
        ok = 1.0 - len(fails) / len(feas)
        line = (f"{len(feas) - len(fails)} of {len(feas)} feasible runs ({100 * ok:.3f} %): "
                f"goal {'met' if ok >= GOAL_OK else '**not met**'}")
        if tails is not None:
            fr = tails.failure_rate(len(fails), len(feas))
            line += (f"; failure rate {100 * fr.rate:.3f} %, 95 % Clopper-Pearson interval "
                     f"[{100 * fr.lo:.3f}, {100 * fr.hi:.3f}] %")
        L += ["", line + "."]
    else:
        L += ["", "No feasible run."]
    if tails is not None and rows:
        metrics = [tails.Metric("min_altitude_all_m", "min true altitude [m]", "low"),
                   tails.Metric("altitude_settle_s", "altitude settle time [s]", "high",
                                math.inf),
                   tails.Metric("altitude_error_max_m", "max altitude error after the "
                                "approach [m]", "high"),
                   tails.Metric("steady_max_m", f"max altitude error from t = "
                                f"{STEADY_FROM_S:g} s [m]", "high"),
                   tails.Metric("peak_fin_rate_dps", "peak fin rate [deg/s]", "high")]
        L += ["", "## Tails", "", "Empirical quantiles oriented to the bad tail "
              "(sim_plant/studies/tails.py).", ""]
        L += tails.quantile_table({"feasible": feas, "all": rows}, metrics)
        allfail = [r for r in rows if _goal_fail(r)]
        tax = tails.taxonomy((f"{r['verdict']}, {'feasible' if r['feasible'] else 'infeasible'}"
                              for r in allfail), lambda s_: s_)
        L += ["", "Failures (goal broken) by verdict: "
              + ("; ".join(f"{k}: {v}" for k, v in tax.items()) or "none") + ".", "",
              "## The worst 10 runs (lowest min altitude / set-point)", "",
              "| seabed | feasible | condition | set-point [m] | min altitude [m] | verdict | "
              "params | replay |", "|---|---|---|---|---|---|---|---|"]
        for r in tails.worst_runs(rows, _worst_key):
            L.append(f"| {r['family']} | {int(bool(r['feasible']))} | {r['condition']} | "
                     f"{r['altitude_m']:g} | {_n(r['min_altitude_all_m'])} | {r['verdict']} | "
                     f"`{r['params']}` | `{_replay(r, a.duration)}` |")
    if replays:
        same = sum(not x["differ"] for x in replays)
        L += ["", f"## The worst {len(replays)} runs replayed alone in the Python engine", "",
              f"Each worst run flown again alone by `sim_plant.closed_loop.run` (the reference): "
              f"{same} of {len(replays)} give the same figures in every runs.csv field "
              f"({len(FIELDS + RANDOM_FIELDS)} fields, as written).", "",
              "| seabed | min altitude [m], study | min altitude [m], replay | altitude error "
              "max [m], study | replay | fields that differ |", "|---|---|---|---|---|---|"]
        for x in replays:
            r, rr = x["row"], x["replayed"]
            L.append(f"| {r['family']} | {_n(r['min_altitude_all_m'], '.4f')} | "
                     f"{_n(rr['min_altitude_all_m'], '.4f')} | "
                     f"{_n(r['altitude_error_max_m'], '.4f')} | "
                     f"{_n(rr['altitude_error_max_m'], '.4f')} | "
                     f"{', '.join(x['differ']) or 'none'} |")
    if "peak_rss_bound_mib" in stats:
        L += ["", f"Memory: peak resident {stats['peak_rss_parent_mib']:.0f} MiB in the main "
              f"process, {stats['peak_rss_worker_mib']:.0f} MiB in the largest worker; at most "
              f"{stats['peak_rss_bound_mib']:.0f} MiB at once with {a.workers} workers (rows "
              "streamed to runs.csv as they come)."]
    L.append("")
    return "\n".join(L)


# ---- report -------------------------------------------------------------------------------------

def _n(v: object, f: str = ".2f") -> str:
    return "-" if v is None else format(v, f)


def _code_version() -> str:
    """git HEAD of the tree this module is in, '+ uncommitted changes' when autopilot/ or
    sim_plant/ differ from it; 'unknown' without git."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                              capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "autopilot", "sim_plant"],
                               cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + (" + uncommitted changes in autopilot/ or sim_plant/"
                                  if dirty.stdout.strip() else "")


def _coverage(fams: Sequence[str], x_end: float) -> str:
    """Which families' features (knots) lie beyond x_end [m]."""
    out = []
    for f in fams:
        sb = make_seabed(f)
        if not sb.knots:
            continue
        beyond = [x for x in sb.xs if x > x_end]
        if beyond:
            out.append(f"{f} from x = {beyond[0]:.0f} m (of {sb.xs[0]:.0f}-{sb.xs[-1]:.0f} m)")
    return ("; not reached: " + ", ".join(out)) if out else "; every feature of the seabeds is inside"


_EV_T = re.compile(r"BOTTOM (\w+) -> (\w+) at t=([0-9.]+)s")


def _observations(on: list[dict], get: dict) -> list[str]:
    """What the runs show about the modes, from the numbers (only what occurred)."""
    L = ["## Observations on the autopilot's modes", ""]
    steep_deg = _P.sb_steep_deg
    # (a) STEEP on terrain no steeper than SB_STEEP_DEG
    mild = [r for r in on if r["mode_STEEP_s"] > 0
            and make_seabed(r["family"]).slope_deg_max < steep_deg]
    if mild:
        by_alt: dict[float, list[dict]] = {}
        for r in mild:
            by_alt.setdefault(r["altitude_m"], []).append(r)
        txt = "; ".join(
            f"{alt:g} m: " + ", ".join(
                f"{r['family']}/{r['condition']} ({r['steep_rise_max_deg']:.1f} deg, "
                f"{r['mode_STEEP_s']:.1f} s)" for r in rs)
            for alt, rs in sorted(by_alt.items()))
        L += [f"- **STEEP on terrain below SB_STEEP_DEG = {steep_deg:g} deg** ({len(mild)} runs; "
              "family/condition (steepest estimated rise, time in STEEP)): " + txt + ". The rise "
              "is measured between the cell under the vehicle and the cell of the estimate at "
              f"x + SB_LOOK_M = {_P.sb_look_m:g} m, which is the furthest cell the fore beam has "
              f"reached ({2 * _TAN30:.2f} m ahead at 2 m, {5 * _TAN30:.2f} m at 5 m), at least 2 "
              f"cells ({2 * _P.sb_cell_m:g} m) apart: on a 1 m baseline a 0.1 m error of each "
              "fresh cell is a rise error of about 0.14 m / 1 m = 8 deg (1 sd). How long STEEP "
              "then lasts is its exit rule's (autopilot/bottom.py)."]
    # (b) CLOSE's climb vs the terrain
    cl = [r for r in on if r["mode_CLOSE_s"] > 0 and r["close_gamma_deg"] is not None]
    if cl:
        worst = min(cl, key=lambda r: r["min_altitude_all_m"] or math.inf)
        cfam = sorted({r["family"] for r in cl})
        L += [f"- **CLOSE climbs at about {np.median([r['close_gamma_deg'] for r in cl]):.1f} deg"
              f"** (median flight path angle over CLOSE, {len(cl)} runs; pitch "
              f"{np.median([r['close_theta_deg'] for r in cl]):.1f} deg): SB_CLIMB_DEG = "
              f"{_P.sb_climb_deg:g} deg is a pitch, and the angle of attack (about 3 deg at "
              "u0 = 1.25 m/s) makes the flight path shallower than the pitch (CLOSE engaged on "
              f"{', '.join(cfam)}; max slopes "
              f"{', '.join(f'{make_seabed(f).slope_deg_max:.0f}' for f in cfam)} deg): on a "
              "steeper terrain CLOSE keeps losing altitude until the top. "
              f"Worst {worst['family']}/{worst['condition']} at "
              f"{worst['altitude_m']:g} m, {worst['mode_CLOSE_s']:.1f} s in CLOSE, min altitude "
              f"{worst['min_altitude_all_m']:.2f} m at x = {worst['min_altitude_x_m']:.1f} m "
              f"(hull radius {HULL_RADIUS_M:g} m)."]
        gaps = [r["close_exit_gap_m"] for r in cl if r["close_exit_gap_m"] is not None]
        palt = [r["close_exit_path_alt_m"] for r in cl if r["close_exit_path_alt_m"] is not None]
        if gaps:
            L += [f"- **The path is left behind in CLOSE**: the path generator keeps climbing at "
                  f"its {_CLIMB_DEG:.1f} deg while the fin climbs the vehicle faster, so at "
                  f"CLOSE's end the path is {min(gaps):.2f}-{max(gaps):.2f} m below the vehicle "
                  "(z_d - z) and TRACK resumes from that cross-track error, the path itself "
                  f"then {min(palt):.2f}-{max(palt):.2f} m above the seabed (b - z_d): the "
                  "guidance is told to go back down towards the bottom CLOSE just climbed away "
                  "from (the path is not re-anchored at the vehicle's depth)."]
    # (c), (d) collisions
    hits = [r for r in on if r["collisions"]]
    if hits:
        early_exit = []
        for r in hits:
            for e in r["events"]:
                m = _EV_T.search(e)
                if m and m.group(1) == "STEEP" and m.group(2) == "TRACK" \
                        and 0.0 <= r["collision_t_s"] - float(m.group(3)) <= 2.0:
                    early_exit.append((r, float(m.group(3))))
                    break
        no_close = [r for r in hits if r["mode_CLOSE_s"] == 0.0]
        fams = sorted({f"{r['family']} at {r['altitude_m']:g} m" for r in hits})
        L += [f"- **Collisions**: {len(hits)} runs ({', '.join(fams)}; conditions "
              f"{', '.join(sorted({r['condition'] for r in hits}))})."]
        if no_close:
            L += [f"  CLOSE never engaged before {len(no_close)} of them: it reads the altitude "
                  "estimated UNDER the vehicle, which stays at the set-point up to the cliff "
                  "face; only STEEP looks ahead."]
        if early_exit:
            r, te = early_exit[0]
            L += [f"  In {len(early_exit)} of them STEEP was left ('rise over') less than 2 s "
                  f"before the contact (e.g. {r['family']}/{r['condition']} at "
                  f"{r['altitude_m']:g} m: STEEP -> TRACK at t = {te:.2f} s, contact at "
                  f"{r['collision_t_s']:.2f} s): the rise needs its two estimates at least 2 "
                  "cells apart, and once the fore beam's hits on the cliff face are within 1 m "
                  "of the vehicle's cell the rise reads 0. (Holding STEEP would not have saved "
                  "these: see the why column, the climb needed vs what the path can gain in the "
                  "look-ahead.)"]
    if len(L) == 2:
        L.append("- nothing beyond the verdicts.")
    L.append("")
    return L


def _report(results: list[dict], a: argparse.Namespace, fams: Sequence[str],
            conds: Sequence[str], alts: Sequence[float], wall: float, figs: set[str]) -> str:
    on = [r for r in results if r["path"] == "online"]
    alts = [float(x) for x in alts]
    x_end = max(r["x_end_m"] for r in on)
    get = {(r["family"], r["condition"], r["altitude_m"], r["path"]): r for r in results}
    fwd = getattr(a, "range_forward", False)
    cmd = ("`.venv/bin/python tools/seabed_study.py"
           + (" --range-forward" if fwd else "") + f" --out {a.out}`"
           + (f" (here with --duration {a.duration:g}"
              + (", --quick" if a.quick else "") + ")"
              if a.quick or a.duration != FULL_DURATION_S else ""))
    L = ["# Seabed study: bottom following from the vehicle's own ranges", "",
         f"Reproduce: {cmd}. {len(results)} runs of {a.duration:g} s, {wall:.0f} s wall with "
         f"{a.workers} workers, on code {a.code_version}. Runs, conditions and verdicts: `sim_plant/studies/seabed_study.py`; "
         "the table of every run: `runs.csv`. All altitudes are the TRUE altitude b(x) - z; "
         "the start is level at x = -4 m, 5 m above the set-point; 'after the approach' is from "
         "the first time |altitude error| <= 0.5 m (`autopilot.record.bottom_summary`).", "",
         f"Families: {', '.join(fams)}. Conditions: {', '.join(conds)}. Set-points: "
         f"{', '.join(f'{x:g}' for x in alts)} m. In {a.duration:g} s the vehicle flies x = -4 "
         f"to about {x_end:.0f} m" + _coverage(fams, x_end) + ".", ""]
    if fwd:
        L += ["Every run carries the forward-looking sonar (`--range-forward`: a 6 deg cone, "
              "5 Hz, 0.5-30 m, under each condition's errors).", ""]
    # ---- paper known vs unknown
    k = get.get(("paper", PAPER_COND, PAPER_ALT_M, "known"))
    o = get.get(("paper", PAPER_COND, PAPER_ALT_M, "online"))
    if k is not None and o is not None:
        L += ["## The paper's seabed, path known vs path unknown", "",
              "The paper seabed (b = 25 + 1.5 sin(x/15)) at a 5 m set-point with 0.1 m Gaussian "
              "range noise: (a) the autopilot flying the known path (40) (params {}, SB_ENABLE "
              "0: z_d = 20 + 1.5 sin(x/15), exactly 5 m above this seabed; its altitude error "
              "is the known path's tracking error), (b) the online path built from its "
              "altimeter and DVL beams (SB_ENABLE 1, SB_ALT_M 5).", "",
              "| | settle to +-0.25 m [s] | approach end [s] | RMS after approach [m] | "
              "max after approach [m] | min altitude after approach [m] | "
              f"RMS / max from t = {STEADY_FROM_S:g} s [m] | collisions |",
              "|---|---|---|---|---|---|---|---|"]
        for lab, r in (("(a) path known (40)", k), ("(b) path from the sensors", o)):
            L.append(f"| {lab} | {_n(r['altitude_settle_s'], '.1f')} | "
                     f"{_n(r['approach_end_s'], '.1f')} | {_n(r['altitude_error_rms_m'], '.3f')} | "
                     f"{_n(r['altitude_error_max_m'], '.3f')} | {_n(r['min_altitude_m'], '.2f')} | "
                     f"{_n(r['steady_rms_m'], '.3f')} / {_n(r['steady_max_m'], '.3f')} | "
                     f"{r['collisions']} |")
        L += ["", "The approach ends at the first |error| <= 0.5 m, so the max after it is about "
              "0.5 m by construction while the error is still converging; the last column is "
              "the steady state."]
        L.append("")
        for lab, r in (("path known", k), ("path from the sensors", o)):
            st = r["altitude_settle_s"]
            mn = r["min_altitude_m"]
            c1 = st is not None
            c2 = mn is not None and mn > CLAIM_MIN_ALT_M
            L.append(f"- {lab}: 'the altitude error settles within +-{CLAIM_SETTLE_M} m': "
                     f"**{'holds' if c1 else 'does not hold'}**"
                     + (f" (from t = {st:.1f} s to the end)" if c1 else "")
                     + f"; 'min altitude > {CLAIM_MIN_ALT_M} m after the approach': "
                     f"**{'holds' if c2 else 'does not hold'}** ({_n(mn)} m).")
        if "paper_known_vs_online.png" in figs:
            L += ["", "![paper: known vs online](paper_known_vs_online.png)"]
        L.append("")
    # ---- verdicts
    L += ["## Verdict per family x altitude", "",
          "Verdict (0.1 m noise): **followed** (no collision, min altitude >= half the "
          "set-point, neither STEEP nor CLOSE), **climbed early** (STEEP engaged), **too close** "
          "(CLOSE engaged), **low** (below half the set-point without CLOSE), **collision**. "
          "Min altitude over the whole run; errors after the approach.", "",
          "| family | max slope [deg] | set-point [m] | verdict | min altitude [m] | "
          "RMS / max error [m] | settle [s] | STEEP / CLOSE [s] | why (not simply followed) |",
          "|---|---|---|---|---|---|---|---|---|"]
    noise_c = "noise" if "noise" in conds else conds[0]
    for f in fams:
        slope = make_seabed(f).slope_deg_max
        for alt in alts:
            r = get.get((f, noise_c, alt, "online"))
            if r is None:
                continue
            why = ("" if r["verdict"] == "followed" else
                   _why(f, alt, r, slope, get.get((f, "clean", alt, "online"))))
            L.append(f"| {f} | {slope:.1f} | {alt:g} | {r['verdict']} | "
                     f"{_n(r['min_altitude_all_m'])} | {_n(r['altitude_error_rms_m'])} / "
                     f"{_n(r['altitude_error_max_m'])} | {_n(r['altitude_settle_s'], '.1f')} | "
                     f"{r['mode_STEEP_s']:.1f} / {r['mode_CLOSE_s']:.1f} | {why} |")
    L += ["", "Verdict in every condition (ok = followed; STEEP, CLOSE = engaged; LOW; "
          "**HIT** = collision), with the min altitude [m]:", "",
          "| family | set-point [m] | " + " | ".join(conds) + " |",
          "|---|---|" + "---|" * len(conds)]
    for f in fams:
        for alt in alts:
            cells = []
            for c in conds:
                r = get.get((f, c, alt, "online"))
                cells.append("-" if r is None else
                             f"{_SHORT[r['verdict']]} {_n(r['min_altitude_all_m'])}")
            L.append(f"| {f} | {alt:g} | " + " | ".join(cells) + " |")
    # vehicle facts
    L += ["", "Vehicle facts used above: the path's climb is limited to the vehicle's "
          f"{_CLIMB_DEG:.1f} deg and its descent to {_DESC_DEG:.1f} deg (autopilot.trim: its "
          f"trim with SB_FIN_MRG_DEG = {_P.sb_fin_mrg_deg:g} deg of fin left and SB_PITCH_MX_DEG"
          f" = {_P.sb_pitch_mx_deg:g} deg), its curvature to SB_CURV = {_P.sb_curv:g}/m (level"
          f" to {_CLIMB_DEG:.1f} deg takes {_SB_LIM.climb / _P.sb_curv:.1f}"
          " m of track" + (f", plus the curvature's low-pass SB_CURV_TAU_M = "
                           f"{getattr(_P, 'sb_curv_tau_m', 0.0):g} m"
                           if getattr(_P, "sb_curv_tau_m", 0.0) else "") + "); the steady fin trim of a straight path at u0 = 1.25 m/s under "
          "0.9-1.1 x the disturbance (39) (fin limit 30 deg):", "",
          "| path slope [deg] | trim climbing [deg] | trim diving [deg] |", "|---|---|---|"]
    for g in (5.0, 10.0, 12.0, 15.0, 20.0):
        c_lo, c_hi = _trim_range(g)
        d_lo, d_hi = _trim_range(-g)
        L.append(f"| {g:g} | {c_lo:.1f} to {c_hi:.1f} | {d_lo:.1f} to {d_hi:.1f} |")
    L += ["", "The fore DVL beam (30 deg Janus) sees altitude x tan(30 deg) ahead: "
          + ", ".join(f"{x * _TAN30:.2f} m at {x:g} m" for x in alts) + ".", ""]
    # ---- outliers
    if "ardusub" in conds and "clean" in conds:
        L += ["## ArduSub's outliers: the reaction", "",
              "Reaction = max |z(t) - z_clean(t)| [m] of the true depth against the same family"
              " and altitude flown with exact ranges (it includes the 0.1 m noise's own "
              "effect: the `noise` column is the reference without outliers). Claim: "
              f"<= {CLAIM_REACTION_M} m with ArduSub's outliers.", "",
              "The last column but one attributes it: max |z_ardusub - z_noise|, against the "
              "run with the same 0.1 m noise draws and no outliers (what the outliers alone "
              "add).", "",
              "| family | set-point [m] | reaction, noise [m] | reaction, ardusub [m] | at t [s] "
              "| outliers gated | ardusub vs noise [m] | claim |",
              "|---|---|---|---|---|---|---|---|"]
        worst = worst_own = None
        n_fail = 0
        for f in fams:
            for alt in alts:
                r = get.get((f, "ardusub", alt, "online"))
                rn = get.get((f, "noise", alt, "online"))
                if r is None or r["reaction_m"] is None:
                    continue
                ok = r["reaction_m"] <= CLAIM_REACTION_M
                n_fail += not ok
                if worst is None or r["reaction_m"] > worst["reaction_m"]:
                    worst = r
                note = ""
                if r["collisions"] or get[(f, "clean", alt, "online")]["collisions"]:
                    note = " (a collision ends a run: compared over the common span)"
                L.append(f"| {f} | {alt:g} | {_n(rn['reaction_m'] if rn else None, '.3f')} | "
                         f"{r['reaction_m']:.3f} | {r['reaction_t_s']:.1f} | {r['rej_GATE']} | "
                         f"{_n(r['reaction_vs_noise_m'], '.3f')} | "
                         f"{'holds' if ok else '**does not hold**'}{note} |")
                worst_own = (r if worst_own is None or (r["reaction_vs_noise_m"] or 0.0)
                             > (worst_own["reaction_vs_noise_m"] or 0.0) else worst_own)
        if worst is not None:
            L += ["", f"Worst: {worst['family']} at {worst['altitude_m']:g} m, "
                  f"{worst['reaction_m']:.3f} m at t = {worst['reaction_t_s']:.1f} s; the claim "
                  f"fails in {n_fail} of the cases."]
            fails = [r for r in on if r["condition"] == "ardusub" and r["reaction_m"] is not None
                     and r["reaction_m"] > CLAIM_REACTION_M]
            for r in fails:
                rn = get.get((r["family"], "noise", r["altitude_m"], "online"))
                if rn is not None and rn["reaction_m"] is not None:
                    L.append(f"{r['family']} at {r['altitude_m']:g} m: the noise alone gives "
                             f"{rn['reaction_m']:.3f} m (its run: {rn['verdict']}; exact "
                             f"ranges: {get[(r['family'], 'clean', r['altitude_m'], 'online')]['verdict']}); "
                             f"the outliers add at most {_n(r['reaction_vs_noise_m'], '.3f')} m "
                             "to the noise's trajectory.")
            if worst_own is not None:
                sg, tw = worst_own.get("_rvn", (0.0, math.nan))
                L.append(f"Largest effect of the outliers alone (ardusub vs noise): "
                         f"{worst_own['family']} at {worst_own['altitude_m']:g} m, "
                         f"{_n(worst_own['reaction_vs_noise_m'], '.3f')} m at t = {tw:.1f} s, "
                         f"the run with outliers {'shallower (further from the bottom)' if sg < 0 else 'deeper (closer to the bottom)'}"
                         " than the one without.")
        L.append("")
    # ---- other conditions' reactions
    others = [c for c in conds if c not in ("clean",)]
    if "clean" in conds and others:
        L += ["Reaction [m] in every condition:", "",
              "| family | set-point [m] | " + " | ".join(others) + " |",
              "|---|---|" + "---|" * len(others)]
        for f in fams:
            for alt in alts:
                cells = []
                for c in others:
                    r = get.get((f, c, alt, "online"))
                    cells.append("-" if r is None else _n(r["reaction_m"], ".3f"))
                L.append(f"| {f} | {alt:g} | " + " | ".join(cells) + " |")
        L.append("")
    # ---- bottom lost
    if "lost" in conds:
        L += ["## Bottom lost: HOLD and CLIMB", "",
              f"No return from any beam for t in [{LOST_WINDOW_S[0]:g}, {LOST_WINDOW_S[1]:g}) s."
              f" HOLD after SB_LOST_S = {_P.sb_lost_s:g} s, CLIMB after a further SB_HOLD_S = "
              f"{_P.sb_hold_s:g} s. Held depth: max |z - z at HOLD entry| over HOLD (and the "
              "path's own, max |z_d - z_d at entry|); the climb: -dz/dt over CLIMB (the path "
              f"climbs at {_CLIMB_DEG:.1f} deg: u0 sin({_CLIMB_DEG:.1f} deg) = "
              f"{1.25 * math.sin(math.radians(_CLIMB_DEG)):.2f} m/s).", "",
              "| family | set-point [m] | HOLD at [s] | HOLD [s] | depth held to [m] | path "
              "held to [m] | CLIMB at [s] | CLIMB [s] | climb rate, mean / max [m/s] | "
              "min altitude [m] | reaction [m] | verdict |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for f in fams:
            for alt in alts:
                r = get.get((f, "lost", alt, "online"))
                if r is None:
                    continue
                L.append(f"| {f} | {alt:g} | {_n(r['hold_entry_t_s'], '.2f')} | "
                         f"{_n(r['hold_s'], '.2f')} | {_n(r['hold_dev_m'], '.3f')} | "
                         f"{_n(r['hold_zd_dev_m'], '.3f')} | {_n(r['climb_entry_t_s'], '.2f')} | "
                         f"{_n(r['climb_s'], '.2f')} | {_n(r['climb_rate_m_s'], '.3f')} / "
                         f"{_n(r['climb_rate_max_m_s'], '.3f')} | "
                         f"{_n(r['min_altitude_all_m'])} | {_n(r['reaction_m'])} | "
                         f"{r['verdict']} |")
        cs = [r["climb_s"] for r in on if r["condition"] == "lost" and r["climb_s"]]
        rates = [r["climb_rate_m_s"] for r in on if r["condition"] == "lost"
                 and r["climb_rate_m_s"] is not None] or [math.nan]
        v_climb = 1.25 * math.sin(math.radians(_CLIMB_DEG))
        if cs:
            ramp = (_SB_LIM.climb / _P.sb_curv
                    + float(getattr(_P, "sb_curv_tau_m", 0.0)))
            L += ["", f"CLIMB lasts {min(cs):.2f}-{max(cs):.2f} s here (until the return at "
                  f"{LOST_WINDOW_S[1]:g} s), less than the {ramp / 1.25:.1f} s ({ramp:.1f} m) the "
                  f"path needs to reach its {_CLIMB_DEG:.1f} deg slope from level (SB_CURV = "
                  f"{_P.sb_curv:g}/m, about): the climb is still accelerating when the bottom returns, "
                  f"so its mean rate is {100 * float(np.median(rates)) / v_climb:.0f} % (median) of "
                  f"{v_climb:.2f} m/s. The depth held in HOLD moves by "
                  "what the path generator (critically damped, 2/SB_WN = "
                  f"{2 / _P.sb_wn:.1f} m) needs to stop the slope the path had when the bottom "
                  "was lost (largest on the slopes and the ridge, which the vehicle was "
                  "climbing or descending at t = 60 s). The reaction in this condition is the "
                  "climb plus the way back down to the set-point after the return."]
        L.append("")
    L += _observations(on, get)
    # ---- figures
    if figs:
        L += ["## Figures", "",
              "Seabed (true), estimate b_hat (under the vehicle), path z_d and vehicle z "
              "against x, at 5 m with 0.1 m noise; modes shaded (orange STEEP, red CLOSE, "
              "olive HOLD, purple CLIMB).", ""]
        for f in fams:
            if f"path_{f}.png" in figs:
                L.append(f"![{f}](path_{f}.png)")
        L += ["", "Altitude error against time, 0.1 m noise, one figure per set-point:", ""]
        for alt in alts:
            if f"alt_error_{alt:g}m.png" in figs:
                L.append(f"![{alt:g} m](alt_error_{alt:g}m.png)")
        L.append("")
    # ---- events of the non-followed runs
    L += ["## Mode events of the runs not simply followed (0.1 m noise)", ""]
    for f in fams:
        for alt in alts:
            r = get.get((f, noise_c, alt, "online"))
            if r is None or r["verdict"] == "followed":
                continue
            L.append(f"- {f}, {alt:g} m: " + "; ".join(r["events"][:8])
                     + (" ..." if len(r["events"]) > 8 else ""))
    L.append("")
    return "\n".join(L)


def _main_random(a: argparse.Namespace, out: Path, conds: tuple[str, ...],
                 alts: tuple[float, ...]) -> int:
    """--random N: fly, stream runs.csv, write report.md (random mode), print one line."""
    a._conds, a._alts = conds, alts
    groups = random_jobs(a.random, a.random_seed, a.random_start, conds, alts, a.duration,
                         a.range_forward)
    stats: dict = {}
    t0 = time.monotonic()
    prog = Progress(len(groups), "seabeds", "seabed_study")
    with open(out / "runs.csv", "w") as fh:
        rows = random_study(groups, a.workers, a.engine, fh, stats, prog)
    wall = time.monotonic() - t0
    stats.update(peak_rss(a.workers))
    replays = replay_worst(rows, a.duration, a.replay_worst) if a.replay_worst > 0 else []
    (out / "report.md").write_text(_random_report(rows, a, wall, stats, replays))
    feas = [r for r in rows if r["feasible"]]
    n_fail = sum(_goal_fail(r) for r in feas)
    print(f"{a.random} random seabeds, {len(rows)} runs in {wall:.1f} s ({a.workers} workers, "
          f"{a.engine} engine, {stats['engine_fallbacks']} flown in python instead; "
          f"{a.random / wall if wall > 0 else math.nan:.2f} seabeds/s); {n_fail} of "
          f"{len(feas)} feasible runs below {GOAL_FRAC:g} x the set-point or hit; "
          f"worst {len(replays)} replayed in python: "
          f"{sum(not x['differ'] for x in replays)} with the same figures; peak memory <= "
          f"{stats['peak_rss_bound_mib']:.0f} MiB; report: {out / 'report.md'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="docs/seabed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None, help="each run [s] (default 210)")
    ap.add_argument("--quick", action="store_true",
                    help="small grid: paper, step x clean, ardusub x 5 m, 30 s")
    ap.add_argument("--families", default=None, help="comma list of " + ",".join(FAMILIES))
    ap.add_argument("--altitudes", default=None, help="comma list [m] (default 2,5,10)")
    ap.add_argument("--conditions", default=None, help="comma list of " + ",".join(CONDITIONS))
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE,
                    help="compiled: the closed loop in C (sim_plant.compiled.loop, default); "
                         "python: sim_plant.closed_loop.run, the reference (the same rows)")
    ap.add_argument("--code-version", default=None,
                    help="the code the runs flew, for the report (default: git HEAD of this tree "
                         "and whether autopilot/ or sim_plant/ have uncommitted changes)")
    ap.add_argument("--random", type=int, default=None, metavar="N",
                    help="fly N random seabeds (sim_plant/models/seabed_random.py) instead of "
                         "the families (default then: noise, 5 m, 120 s; no figures)")
    ap.add_argument("--random-seed", type=int, default=0, help="the random seabeds' seed")
    ap.add_argument("--random-start", type=int, default=0,
                    help="the first random seabed's index (a replay: --random 1 --random-start I)")
    ap.add_argument("--range-forward", action="store_true",
                    help="fly every job with the forward-looking sonar (6 deg cone, 5 Hz, "
                    "0.5-30 m; each row's forward column)")
    ap.add_argument("--replay-worst", type=int, default=10, metavar="K",
                    help="random mode: replay the K worst runs alone in the Python engine and "
                         "compare their figures (default 10; 0: none)")
    a = ap.parse_args(argv)
    if a.replay_worst < 0:
        ap.error("--replay-worst >= 0")
    if a.random is not None and (a.families or a.quick):
        ap.error("--random N flies random seabeds: not with --families or --quick")
    if a.random is not None and (a.random < 1 or a.random_seed < 0 or a.random_start < 0):
        ap.error("--random >= 1, --random-seed >= 0, --random-start >= 0")
    if a.code_version is None:
        a.code_version = _code_version()
    base = QUICK if a.quick else {"families": FAMILIES, "conditions": CONDITIONS,
                                  "altitudes": ALTITUDES, "duration": FULL_DURATION_S}
    if a.random is not None:
        base = {"families": (), **RANDOM_DEFAULTS}
    fams = tuple(s.strip() for s in a.families.split(",")) if a.families else base["families"]
    conds = (tuple(s.strip() for s in a.conditions.split(",")) if a.conditions
             else base["conditions"])
    try:
        alts = (tuple(float(s) for s in a.altitudes.split(",")) if a.altitudes
                else base["altitudes"])
    except ValueError:
        ap.error(f"--altitudes {a.altitudes!r}: not a comma list of numbers")
    if a.duration is None:
        a.duration = base["duration"]
    bad = [c for c in conds if c not in CONDITIONS]
    if bad:
        ap.error(f"unknown conditions {bad} (one of {', '.join(CONDITIONS)})")
    for f in fams:
        try:
            make_seabed(f)
        except ValueError as e:
            ap.error(f"--families: {f!r}: {e}")
    if a.workers < 1 or not 10.0 <= a.duration <= 3600.0 or not all(0 < x <= 40 for x in alts):
        ap.error("--workers >= 1, --duration in [10, 3600] s, altitudes in (0, 40] m")
    out = Path(a.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        ap.error(f"--out {out}: {e.strerror}")
    if a.random is not None:
        return _main_random(a, out, conds, alts)
    todo = jobs(fams, conds, alts, a.duration, a.range_forward)
    t0 = time.monotonic()
    stats: dict = {}
    results = study(todo, a.workers, a.engine, stats)
    wall = time.monotonic() - t0
    write_csv(out / "runs.csv", results)
    figs: set[str] = set()
    if not a.no_plots:
        get = {(r["family"], r["condition"], r["altitude_m"], r["path"]): r for r in results}
        for f in fams:
            r = get.get((f, PAPER_COND, 5.0, "online"))
            if r is not None:
                plots.seabed_family(r, out / f"path_{f}.png", FIG_DPI)
                figs.add(f"path_{f}.png")
        for alt in alts:
            rs = [get[(f, PAPER_COND, alt, "online")] for f in fams
                  if (f, PAPER_COND, alt, "online") in get]
            if rs:
                plots.seabed_alt_error(rs, alt, out / f"alt_error_{alt:g}m.png", CLAIM_SETTLE_M, FIG_DPI)
                figs.add(f"alt_error_{alt:g}m.png")
        k = get.get(("paper", PAPER_COND, PAPER_ALT_M, "known"))
        o = get.get(("paper", PAPER_COND, PAPER_ALT_M, "online"))
        if k is not None and o is not None:
            plots.seabed_known_vs_online(k, o, out / "paper_known_vs_online.png", PAPER_ALT_M,
                                             CLAIM_SETTLE_M, FIG_DPI)
            figs.add("paper_known_vs_online.png")
    (out / "report.md").write_text(_report(results, a, fams, conds, alts, wall, figs))
    n_hit = sum(r["collisions"] for r in results)
    print(f"{len(results)} runs in {wall:.0f} s ({a.workers} workers, {a.engine} engine, "
          f"{stats['engine_fallbacks']} flown in python instead); {n_hit} collisions; "
          f"report: {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
