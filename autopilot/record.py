"""The record of a run: the log row, the summary figures and the files.

:class:`LogRow` is one row of ``log.csv`` per control step; its fields *are* the columns (SI
units, rad). Every runner (the in-process loop ``auv-sim run``, the autopilot process, the SIL
merge) gets its rows from :func:`autopilot.cycle.cycle` and writes them with
:func:`write_log_csv`; :func:`summarise` computes the ``summary.json`` figures from them.

What :func:`autopilot.cycle.cycle` fills (the first :data:`N_CYCLE_COLUMNS` fields) is what the
autopilot knows: the measured state, the fin angle the fin reports, the command sent to the fin
(after the supervisor) and every term of the law. The last fields are filled by the runner:
the measured state again (``x_meas`` ... ``q_meas``) and the guidance errors (7) of the *true*
state (``z_e_true``, ``v_e_true``) at the row's virtual target s. The autopilot knows no truth:
:func:`measured_row` completes its rows with NaN true errors. (Where the truth is known, the
simulator overlays it: :func:`sim_plant.analysis.with_truth`.)

The summary's error figures (settle time, IAE, final errors, the fin window) are computed on the
measured errors (``error_basis``); the simulator's summary puts them on the true errors where
its log has them (:func:`sim_plant.analysis.summarise`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from itertools import chain
from pathlib import Path as FsPath
from typing import NamedTuple

import numpy as np

from .seabed import MODE_NAMES, REJECT

__all__ = ["LogRow", "LOG_COLUMNS", "LOG_HEADER", "N_CYCLE_COLUMNS", "SETTLE_Z_M",
           "SETTLE_V_RAD", "SETTLE_HOLD_S", "measured_row", "rows_array", "settle_time",
           "summarise", "format_log_rows", "write_log_csv",
           "read_log_csv", "write_summary", "bottom_summary"]

_NAN = math.nan


class _LogFields(NamedTuple):
    """The fields of :class:`LogRow`: the columns of log.csv, in order."""

    t: float  # s, control time of the step
    x: float  # m
    z: float  # m, depth (positive down)
    theta: float  # rad, pitch
    w: float  # m/s, heave (body)
    q: float  # rad/s, pitch rate
    delta: float  # rad, fin angle (reported by the fin; the true one where known)
    delta_c: float  # rad, fin command sent (after the supervisor)
    x_e: float  # m, along-path error (5)
    z_e: float  # m, cross-path error (5)
    v_e: float  # rad, (6)
    q_e: float  # rad/s, (8)
    s: float  # path parameter used at this step
    u: float  # m/s, surge (body)
    v_v: float  # rad, LOS angle (7)
    q_d: float  # rad/s, virtual control (11)
    s_dot: float  # (10)
    A: float  # (18)
    delta_0: float  # (21) / (9)
    delta_1A: float  # (21) / (9)
    E_sgn: float  # E_hat sgn(q_e) (21), (33)
    comp: float  # truncation compensator (33)
    delta_ca: float  # unsaturated command (31)
    saturated: float  # 1.0 when (30) clipped the command
    E_hat: float  # estimate of the bound E (22), (34)
    w0_norm: float  # |w0_hat|
    w1_norm: float  # |w1_hat|
    w2_norm: float  # |w2_hat|
    status: float  # autopilot.core STATUS_* (0-2), or a runtime state (autopilot.cycle, >= 10)
    x_d: float  # m, the path point at s (the online path's with SB_ENABLE); NaN before a step
    z_d: float  # m
    v_d: float  # rad, the path's tangent angle (5) at s
    bf_mode: float  # bottom-following mode (SHARED.bf_mode; autopilot.bottom); NaN: SB_ENABLE 0
    alt_hat: float  # m, estimated altitude above the seabed (NaN: no estimate, or off)
    b_hat: float  # m, estimated seabed depth under the vehicle (NaN: no estimate, or off)
    sb_rejected: float  # range readings rejected so far, all reasons (NaN: off)
    x_meas: float = _NAN  # m, the measured state the autopilot was given
    z_meas: float = _NAN  # m
    theta_meas: float = _NAN  # rad
    w_meas: float = _NAN  # m/s
    q_meas: float = _NAN  # rad/s
    z_e_true: float = _NAN  # m, (7) of the true state at the row's s; NaN: truth not known
    v_e_true: float = _NAN  # rad, (7) of the true state at the row's s; NaN: truth not known
    b_true: float = _NAN  # m, the true seabed depth under the vehicle; NaN: not known / none
    alt_true: float = _NAN  # m, the true altitude b_true - z; NaN: not known / no seabed


class LogRow(_LogFields):
    """One control step. The first 13 fields are the state and the guidance errors (5)-(8)
    (the state: the true one where known, see the module doc). :func:`autopilot.cycle.cycle`
    fills the fields up to ``sb_rejected`` (its row is that long), the runner the last nine
    (:func:`measured_row`; the simulator's ``with_truth``); ``_make`` and ``_replace`` complete
    a cycle's row as :func:`measured_row` does."""

    __slots__ = ()

    @classmethod
    def _make(cls, iterable: Iterable[float]) -> LogRow:
        vals = tuple(iterable)
        if len(vals) == N_CYCLE_COLUMNS:  # a cycle's row (e.g. through _replace)
            vals = (*vals, vals[1], vals[2], vals[3], vals[4], vals[5], _NAN, _NAN, _NAN, _NAN)
        return super()._make(vals)


#: Columns of log.csv, in order.
LOG_COLUMNS: tuple[str, ...] = LogRow._fields
#: The first line of log.csv.
LOG_HEADER = ",".join(LOG_COLUMNS) + "\n"

#: The fields :func:`autopilot.cycle.cycle` fills (t ... status); the rest are the runner's.
N_CYCLE_COLUMNS = LOG_COLUMNS.index("x_meas")
_I_TRUE = LOG_COLUMNS.index("z_e_true")
_I_XD = LOG_COLUMNS.index("x_d")

#: Settle band: |z_e| < SETTLE_Z_M and |v_e| < SETTLE_V_RAD to the end of the run ...
SETTLE_Z_M = 0.05
SETTLE_V_RAD = math.radians(1.0)
#: ... and held for at least SETTLE_HOLD_S [s] before the end (else the run is not settled)
SETTLE_HOLD_S = 5.0

_tnew = tuple.__new__


def measured_row(row: Sequence[float]) -> LogRow:
    """The autopilot's row of a cycle completed where the truth is not known (the autopilot
    process): the measured state copied into ``x_meas`` ... ``q_meas``, the true errors NaN. A
    row already complete is returned as it is."""
    if len(row) == len(LOG_COLUMNS):
        return row if type(row) is LogRow else _tnew(LogRow, row)
    return _tnew(LogRow, (*row[:N_CYCLE_COLUMNS], row[1], row[2], row[3], row[4], row[5],
                          _NAN, _NAN, _NAN, _NAN))


def rows_array(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """(steps, len(LOG_COLUMNS)) float array of the rows."""
    n = len(LOG_COLUMNS)
    return np.fromiter(chain.from_iterable(rows), dtype=float,
                       count=len(rows) * n).reshape(-1, n)


#: a command reversal counts when the command turns back by more than this [deg]
REVERSAL_DEG = 5.0


def fin_metrics(t: np.ndarray, dc: np.ndarray, delta: np.ndarray, h: float, t_from: float,
                limit_deg: float) -> dict:
    """How hard the fin works from ``t_from`` [s] on (after the approach): command reversals
    of more than REVERSAL_DEG per second, command and fin travel [deg/s], the peak fin rate
    [deg/s] (between two rows, h [s] apart) and the share of rows with the command at its
    limit ``limit_deg`` [deg] (within 0.01 deg). Non-finite values are left out. An empty
    window gives None figures."""
    sel = t >= t_from - 1e-9
    c = np.degrees(dc[sel])
    f = np.degrees(delta[sel])
    c, f = c[np.isfinite(c)], f[np.isfinite(f)]
    span = len(c) * h
    if len(c) < 2 or span <= 0:
        return {"from_s": float(t_from), "window_s": 0.0, "cmd_reversals_per_s": None,
                "cmd_travel_deg_s": None, "fin_travel_deg_s": None, "peak_fin_rate_deg_s": None,
                "cmd_at_limit_share": None}
    # reversals with hysteresis: a turn back by more than REVERSAL_DEG from the last extreme
    # (the first direction taken is not a reversal)
    rev, sgn = 0, 0
    hi = lo = float(c[0])
    r = REVERSAL_DEG
    for v in c[1:].tolist():
        if v > hi:
            hi = v
        if v < lo:
            lo = v
        if sgn >= 0 and hi - v > r:  # turned down from a maximum
            rev += sgn > 0
            sgn, lo = -1, v
        elif sgn <= 0 and v - lo > r:  # turned up from a minimum
            rev += sgn < 0
            sgn, hi = 1, v
    df = np.abs(np.diff(f)) if len(f) > 1 else np.zeros(1)
    return {"from_s": float(t_from), "window_s": float(span),
            "cmd_reversals_per_s": rev / span,
            "cmd_travel_deg_s": float(np.sum(np.abs(np.diff(c)))) / span,
            "fin_travel_deg_s": float(np.sum(df)) / span,
            "peak_fin_rate_deg_s": float(np.max(df)) / h,
            "cmd_at_limit_share": float(np.mean(np.abs(c) >= limit_deg - 0.01))}


def settle_time(t: np.ndarray, z_e: np.ndarray, v_e: np.ndarray, h: float,
                z_tol: float = SETTLE_Z_M, v_tol: float = SETTLE_V_RAD) -> float | None:
    """The first time t [s] after which |z_e| < z_tol [m] and |v_e| < v_tol [rad] (the settle
    band by default) hold to the end of the run (the last row's t + h), if they hold there for
    at least SETTLE_HOLD_S [s]; else None (never inside at the end, or entered too late to
    tell: a run that enters the band in its last 0.03 s has not settled). NaN errors are
    outside."""
    if not len(t):
        return None
    inside = (np.abs(z_e) < z_tol) & (np.abs(v_e) < v_tol)
    if not inside[-1]:
        return None
    bad = np.nonzero(~inside)[0]
    idx = 0 if len(bad) == 0 else int(bad[-1]) + 1
    if float(t[-1]) + h - float(t[idx]) < SETTLE_HOLD_S - 1e-9:
        return None
    return float(t[idx])


def summarise(rows: np.ndarray, h: float, rejected: int | None = None,
              nonfinite: int | None = None, fin_limit_deg: float = 30.0,
              errors: tuple[str, np.ndarray, np.ndarray] | None = None) -> dict:
    """The ``summary.json`` figures of a log (rows as :func:`rows_array`; h [s] the period).

    The error figures are on the measured errors (``z_e``, ``v_e``: what the autopilot knows),
    or on ``errors`` = (basis, z_e, v_e) where the caller knows better (the simulator's true
    errors: :func:`sim_plant.analysis.summarise`); ``error_basis`` names the basis.

    settle_time_s: :func:`settle_time` on that basis (the first time after which |z_e| < 0.05 m
    and |v_e| < 1 deg hold to the end, held for at least SETTLE_HOLD_S = 5 s; None if not);
    settle_time_measured_s: the same on the measured errors; iae_z_e [m s], final_z_e [m],
    final_v_e [rad] on the basis; max_abs_delta_c_deg, max_abs_delta_deg; finite (no NaN or
    Inf anywhere; NaN true errors mean "truth not known" and do not count). ``rejected`` /
    ``nonfinite``: the core's counters. ``fin``: :func:`fin_metrics` after the approach (from
    the settle time of the basis; not settled: over the second half of the run), with the
    command limit ``fin_limit_deg`` [deg]."""
    col = {c: i for i, c in enumerate(LOG_COLUMNS)}
    if len(rows) == 0:
        return {"steps": 0, "duration_s": 0.0, "rate_hz": float(1.0 / h), "settle_time_s": None,
                "settle_time_measured_s": None, "error_basis": "measured", "finite": True}
    t = rows[:, col["t"]]
    z_m = rows[:, col["z_e"]]
    v_m = rows[:, col["v_e"]]
    dc = rows[:, col["delta_c"]]
    basis, z_e, v_e = ("measured", z_m, v_m) if errors is None else errors
    # the true errors' NaN is "not known"; an Inf there, or a NaN anywhere else, is not finite
    # so is the NaN of the path point before the first step and of the bottom-following
    # columns when they are off (or have no estimate yet)
    finite = bool(np.isfinite(rows[:, :_I_XD]).all()
                  and np.isfinite(rows[:, N_CYCLE_COLUMNS:_I_TRUE]).all()
                  and not np.isinf(rows[:, _I_XD:N_CYCLE_COLUMNS]).any()
                  and not np.isinf(rows[:, _I_TRUE:]).any())
    settle = settle_time(t, z_e, v_e, h)
    out = {
        "steps": int(len(rows)),
        "duration_s": float(len(rows) * h),
        "rate_hz": float(1.0 / h),
        "error_basis": basis,
        "settle_time_s": settle,
        "settle_time_measured_s": settle if basis == "measured" else settle_time(t, z_m, v_m, h),
        "settle_tolerance": {"z_e_m": SETTLE_Z_M, "v_e_deg": 1.0, "hold_s": SETTLE_HOLD_S},
        "max_abs_delta_c_deg": float(np.degrees(np.nanmax(np.abs(dc)))) if len(dc) else 0.0,
        "max_abs_delta_deg": float(np.degrees(np.nanmax(np.abs(rows[:, col["delta"]])))),
        "iae_z_e": float(np.nansum(np.abs(z_e)) * h),
        "final_z_e": float(z_e[-1]),
        "final_v_e": float(v_e[-1]),
        "finite": finite,
        "fin": fin_metrics(t, dc, rows[:, col["delta"]], h,
                           settle if settle is not None else float(t[0] + 0.5 * len(t) * h),
                           fin_limit_deg),
    }
    if rejected is not None:
        out["rejected_inputs"] = int(rejected)
    if nonfinite is not None:
        out["nonfinite_updates"] = int(nonfinite)
    return out


#: bottom following: the approach ends when the altitude error first enters +-APPROACH_ALT_M [m]
APPROACH_ALT_M = 0.5
#: ... and the altitude error's settle band [m] (held to the end, at least SETTLE_HOLD_S)
SETTLE_ALT_M = 0.25


def bottom_summary(rows: np.ndarray, h: float, params: object, sb_state: object,
                   events: Sequence[str] = (), collision_t: float | None = None) -> dict:
    """The bottom-following figures of a log: on the true altitude (``alt_true``) where the log
    has it, else the estimated one (``altitude_basis``); the set-point SB_ALT_M of ``params``.

    altitude_error_rms_m / altitude_error_max_m (max |error|) and min_altitude_m from the end
    of the approach (``approach_end_s``: the first time |altitude error| <= APPROACH_ALT_M;
    None: never, and the figures are over the whole run); min_altitude_all_m over the whole run;
    altitude_settle_s: the first time after which |error| < SETTLE_ALT_M holds to the end (at
    least SETTLE_HOLD_S); collisions (0 or 1: contact ends the run) and collision_t_s;
    mode_time_s per mode (the log's bf_mode); outliers_rejected per reason and
    readings_accepted (the core's counters, ``sb_state`` its SeabedState); bottom_events."""
    col = {c: i for i, c in enumerate(LOG_COLUMNS)}
    t = rows[:, col["t"]] if len(rows) else np.zeros(0)
    alt_t = rows[:, col["alt_true"]] if len(rows) else np.zeros(0)
    known = bool(len(alt_t)) and bool(np.isfinite(alt_t).all())
    alt = alt_t if known else (rows[:, col["alt_hat"]] if len(rows) else np.zeros(0))
    alt_set = float(params.sb_alt_m)
    err = alt - alt_set
    inside = np.abs(err) <= APPROACH_ALT_M
    t_app = float(t[int(np.argmax(inside))]) if inside.any() else None
    after = (t >= t_app - 1e-9) if t_app is not None else np.ones(len(t), bool)
    ea = err[after]
    ea = ea[np.isfinite(ea)]
    aa = alt[after]
    aa = aa[np.isfinite(aa)]
    fin_alt = alt[np.isfinite(alt)]
    mode = rows[:, col["bf_mode"]] if len(rows) else np.zeros(0)
    modes = {}
    for v, name in enumerate(MODE_NAMES):
        modes[name] = float(np.count_nonzero(mode == v) * h)
    rej = tuple(getattr(sb_state, "rejected", ()) or (0,) * len(REJECT))
    return {
        "sb_enable": bool(params.sb_enable),  # the path from the sensors (else the known one)
        "altitude_basis": "true" if known else "estimated",
        "altitude_setpoint_m": alt_set,
        "approach_end_s": t_app,
        "altitude_error_rms_m": float(np.sqrt(np.mean(ea * ea))) if len(ea) else None,
        "altitude_error_max_m": float(np.max(np.abs(ea))) if len(ea) else None,
        "min_altitude_m": float(np.min(aa)) if len(aa) else None,
        "min_altitude_all_m": float(np.min(fin_alt)) if len(fin_alt) else None,
        "altitude_settle_s": settle_time(t, np.where(np.isfinite(err), err, np.inf),
                                         np.zeros(len(t)), h, SETTLE_ALT_M, math.inf),
        "collisions": 0 if collision_t is None else 1,
        "collision_t_s": collision_t,
        "mode_time_s": modes,
        "outliers_rejected": {name: int(rej[i]) for name, i in REJECT.items()},
        "readings_accepted": int(getattr(sb_state, "accepted", 0) or 0),
        "bottom_events": list(events),
    }


def format_log_rows(rows: Iterable[Sequence[float]]) -> str:
    """The lines of ``log.csv`` for ``rows``: floats by ``repr`` (shortest round trip), comma
    separated, each line ending in a newline (the one formatting of every log writer)."""
    return "".join([",".join(map(repr, map(float, r))) + "\n" for r in rows])


def write_log_csv(path: str | FsPath, rows: Iterable[Sequence[float]],
                  columns: Sequence[str] | None = None) -> None:
    """``log.csv``: the header (``columns``; None: LOG_COLUMNS, a 2-D log), then one line per
    row (:func:`format_log_rows`), so the same run gives a byte-identical file. Written to ``path.tmp`` then renamed: a crash mid-write
    never leaves a truncated log in place of the last good one. (The autopilot process
    streams its log instead: :class:`autopilot.runtime.recorder.Recorder`, same bytes.)"""
    p = FsPath(path)
    tmp = p.with_name(p.name + ".tmp")
    with open(tmp, "w", newline="\n") as f:
        f.write(LOG_HEADER if columns is None else ",".join(columns) + "\n")
        for r in rows:
            f.write(",".join(map(repr, map(float, r))) + "\n")
    tmp.replace(p)


def read_log_csv(path: str | FsPath) -> tuple[list[str], np.ndarray]:
    """(header, rows) of a CSV log of floats. A last line without its newline (a log cut by a
    kill while it was being written) is ignored. Raises OSError, ValueError on a malformed
    file."""
    with open(path) as f:
        header = f.readline().strip().split(",")
        rows = [[float(v) for v in line.split(",")] for line in f
                if line.strip() and line.endswith("\n")]
    return header, np.array(rows, dtype=float).reshape(-1, len(header))


def summary_text(summary: Mapping) -> str:
    """The text of ``summary.json``: sorted keys, 2-space indent, a final newline. Raises
    ValueError / TypeError on a summary JSON cannot hold."""
    return json.dumps(summary, indent=2, sort_keys=True) + "\n"


def write_summary(path: str | FsPath, summary: Mapping) -> None:
    """``summary.json`` (sorted keys, 2-space indent), written atomically as the log. Raises
    OSError (a full disk, ...): the temporary file is removed first (no 0-byte ``.tmp`` is
    left), an old ``path`` stays; ValueError on a summary JSON cannot hold."""
    p = FsPath(path)
    tmp = p.with_name(p.name + ".tmp")
    text = summary_text(summary)
    try:
        tmp.write_text(text)
        tmp.replace(p)
    except OSError:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise
