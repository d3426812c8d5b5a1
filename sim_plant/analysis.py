"""The simulator's analysis of a run: the truth overlay of the log and the summary on it.

The autopilot knows only what it measures (:mod:`autopilot.record`: its rows, completed by
``measured_row`` with NaN true errors; its summary on the measured errors). The simulator knows
the true state: :func:`with_truth` replaces a row's state columns by the true state, keeps the
measured state in ``x_meas`` ... ``q_meas`` and computes the guidance errors (7) of the true
state (``z_e_true``, ``v_e_true``) at the row's virtual target s, and the true seabed and
altitude (``b_true``, ``alt_true``): that is how ``auv-sim run`` and the SIL's merged log are
made, in one place. :func:`summarise` puts the summary's error figures (settle time, IAE, final
errors, the fin window) on the true errors where the log has them (``error_basis``), since with
noisy sensors the measured errors alone leave the settle band; the measured settle time is
reported beside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from autopilot import record
from autopilot.guidance import guidance, wrap_pi
from autopilot.path import Path
from autopilot.record import LOG_COLUMNS, N_CYCLE_COLUMNS, LogRow

__all__ = ["with_truth", "true_errors", "summarise"]

_NAN = math.nan
_I_XD = LOG_COLUMNS.index("x_d")
_tnew = tuple.__new__


def true_errors(path: Path, s: float, x: float, z: float, theta: float, u: float,
                w: float) -> tuple[float, float]:
    """(z_e [m], v_e [rad]) of (7) for the state (x, z [m], theta [rad], u, w [m/s]) relative
    to the virtual target ``s`` on ``path``: :func:`autopilot.guidance.guidance`'s own
    figures (they depend on neither the gains nor q, u_dot, w_dot, given here as 0 and 1)."""
    try:
        g = guidance(path, s, x, z, theta, u, w, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1e-3)
    except (ValueError, OverflowError):  # a non-finite s (math.sin(inf)): not known
        return _NAN, _NAN
    return g[8], g[9]


def with_truth(row: Sequence[float], x: float, z: float, theta: float, u: float, w: float,
               q: float, delta: float, *, path: Path | None,
               seabed: Callable[[float], float] | None = None) -> LogRow:
    """The row with the true state [m, rad, m/s, rad/s] in place of the measured one, the
    measured state kept in ``x_meas`` ... ``q_meas``, and the true errors ``z_e_true``,
    ``v_e_true`` (:func:`true_errors` at the row's s on ``path``, the run's path). ``row``: a
    cycle's row, or an autopilot log's complete row (its state columns are the measured ones).
    ``u`` is replaced only in a row with the law's terms (before the first step it stays NaN).
    ``path`` None (the online path of bottom following, known only to the autopilot): the
    errors (7) from the row's own path point (x_d, z_d, v_d), NaN before the first step.
    ``seabed``: b(x) [m] of the simulated seabed, for ``b_true`` and ``alt_true``."""
    has_law = row[14] == row[14]  # v_v is NaN only in a row without a law term
    if path is not None:
        ze, ve = true_errors(path, row[12], x, z, theta, u, w)
    else:
        ze, ve = _errors_at(row[_I_XD], row[_I_XD + 1], row[_I_XD + 2], x, z, theta, u, w)
    if seabed is None:
        bt = at = _NAN
    else:
        bt = seabed(x)
        at = bt - z
    return _tnew(LogRow, (row[0], x, z, theta, w, q, delta, *row[7:13],
                          u if has_law else row[13], *row[14:N_CYCLE_COLUMNS],
                          row[1], row[2], row[3], row[4], row[5], ze, ve, bt, at))


def _errors_at(x_d: float, z_d: float, v_d: float, x: float, z: float, theta: float, u: float,
               w: float) -> tuple[float, float]:
    """(z_e, v_e) of (7) at the path point (x_d, z_d) with tangent angle v_d, as
    :func:`autopilot.guidance.guidance` computes them (NaN point: NaN errors)."""
    if not (x_d == x_d and z_d == z_d and v_d == v_d):
        return _NAN, _NAN
    alpha = math.atan2(w, u)
    cd, sd = math.cos(v_d), math.sin(v_d)
    ze = (x - x_d) * sd + (z - z_d) * cd
    return ze, wrap_pi(theta - alpha - v_d)


def summarise(rows: np.ndarray, h: float, rejected: int | None = None,
              nonfinite: int | None = None, fin_limit_deg: float = 30.0) -> dict:
    """The ``summary.json`` figures of a log (:func:`autopilot.record.summarise`), its error
    figures on the true errors (``z_e_true``, ``v_e_true``) where the log has them, else on the
    measured ones (``z_e``, ``v_e``): ``error_basis`` says which, "true", "measured" (the
    autopilot process's own log) or "mixed" (a SIL run whose plant was killed: the rows of a
    life without a plant log have no truth)."""
    if len(rows) == 0:
        return record.summarise(rows, h, rejected, nonfinite, fin_limit_deg)
    col = {c: i for i, c in enumerate(LOG_COLUMNS)}
    z_m = rows[:, col["z_e"]]
    v_m = rows[:, col["v_e"]]
    z_t = rows[:, col["z_e_true"]]
    v_t = rows[:, col["v_e_true"]]
    known = ~(np.isnan(z_t) & np.isnan(v_t))
    if known.all():
        errors = ("true", z_t, v_t)
    elif not known.any():
        errors = ("measured", z_m, v_m)
    else:
        errors = ("mixed", np.where(known, z_t, z_m), np.where(known, v_t, v_m))
    return record.summarise(rows, h, rejected, nonfinite, fin_limit_deg, errors)
