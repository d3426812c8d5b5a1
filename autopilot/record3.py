"""The log row of the 3-D autopilot (issue 24): today's columns, then the horizontal plane's.

A 3-D run's ``log.csv`` has every column of :data:`autopilot.record.LOG_COLUMNS`, in the same
order and meaning (the vertical plane: its guidance errors (7) are in the along-track frame, over
``xi``; ``x`` is the north position), then :data:`LATERAL_COLUMNS`: the lateral state, the rudder
pair, the horizontal plane's guidance and law terms (the mirror of :mod:`autopilot.core3d`
undone: y_e is the cross-track error, positive to starboard of the path; chi_e the course error;
r_d the guidance yaw rate), then the runner's :data:`LATERAL_RUNNER_COLUMNS` (the measured
lateral state, the true cross-track error where the truth is known). A 2-D run's log is
unchanged (its columns end at ``alt_true``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .record import LOG_COLUMNS, N_CYCLE_COLUMNS

__all__ = ["LATERAL_COLUMNS", "LATERAL_RUNNER_COLUMNS", "LOG3_COLUMNS", "N_CYCLE3_COLUMNS",
           "measured_row3", "is_3d"]

#: The horizontal plane's columns that the 3-D cycle fills (SI, rad).
LATERAL_COLUMNS: tuple[str, ...] = (
    "y",  # m, east
    "phi",  # rad, roll
    "psi",  # rad, yaw (unwrapped: continuous through the turns)
    "v",  # m/s, sway (body, over ground)
    "p",  # rad/s, roll rate
    "r",  # rad/s, yaw rate
    "rudder",  # rad, the rudder pair's angle (reported by the servo; the true one where known)
    "rudder_c",  # rad, the rudder command sent (after the supervisor)
    "xi",  # m, the along-track distance the vertical plane flew on (autopilot.core3d)
    "y_e",  # m, cross-track error (7), positive to starboard of the path
    "chi_e",  # rad, course error chi - chi_d (7)
    "r_d",  # rad/s, guidance yaw rate (11) mirrored
    "r_e",  # rad/s, yaw-rate error (12) mirrored
    "s_h",  # m, the horizontal virtual target's arc length
    "x_dh",  # m, the horizontal virtual target's point
    "y_dh",  # m
    "seg",  # the path segment's label at s_h (even: leg 0, 2, ...; odd: the turn after a leg)
    "h_saturated",  # 1.0 when the rudder law's saturation (30) clipped
    "h_status",  # the horizontal step's core status
    "h_delta_ca",  # rad, the rudder law's unsaturated command (31), mirrored back
    "h_E_hat",  # the horizontal law's bound estimate (34)
    "h_w1_norm",  # |w1_hat| of the horizontal law
)
#: The runner's lateral columns: the measured state, the true cross-track error (NaN unknown).
LATERAL_RUNNER_COLUMNS: tuple[str, ...] = (
    "y_meas", "phi_meas", "psi_meas", "v_meas", "p_meas", "r_meas", "y_e_true", "xi_true")
#: The columns of a 3-D log, in order.
LOG3_COLUMNS: tuple[str, ...] = LOG_COLUMNS + LATERAL_COLUMNS + LATERAL_RUNNER_COLUMNS
#: The 3-D cycle's row: the 2-D cycle's columns, then LATERAL_COLUMNS
N_CYCLE3_COLUMNS = N_CYCLE_COLUMNS + len(LATERAL_COLUMNS)

_NAN = math.nan
_I_Y = N_CYCLE_COLUMNS  # where the lateral columns start in a cycle's row


def measured_row3(row: Sequence[float]) -> tuple[float, ...]:
    """A 3-D cycle's row completed where the truth is not known (the autopilot process): the
    measured state copied into the ``*_meas`` columns, the true errors NaN."""
    v = tuple(row)
    lat = v[_I_Y:]
    return (*v[:_I_Y], v[1], v[2], v[3], v[4], v[5], _NAN, _NAN, _NAN, _NAN, *lat,
            *lat[:6], _NAN, _NAN)


def is_3d(columns: Sequence[str]) -> bool:
    """The log's columns are a 3-D log's (they hold the lateral columns)."""
    return "psi" in columns and "rudder_c" in columns


#: The approach ends when the vehicle is this close to the line [m] (|y_e|), as the altitude's
#: APPROACH_ALT_M does for the vertical plane
APPROACH_XTRACK_M = 1.0


def lateral_summary(rows, h: float, rudder_limit_deg: float = 30.0,
                    alt_setpoint_m: float | None = None) -> dict:
    """The horizontal plane's figures of a 3-D log (rows: an (n, len(LOG3_COLUMNS)) array):

    - ``cross_track_error_rms_m`` / ``cross_track_error_max_m``: |y_e| from the end of the
      lateral approach (``lateral_approach_end_s``: the first time |y_e| <= APPROACH_XTRACK_M)
      to the end of the run, over the whole path (legs and turns), on the true error where the
      log has it (``cross_track_basis``);
    - the same on the legs alone and in the turns alone (``*_legs_*``, ``*_turns_*``);
    - ``max_abs_roll_deg`` over the whole run;
    - with ``alt_setpoint_m``: the altitude error RMS and max on the legs and in the turns
      after the approach (``altitude_error_{rms,max}_{legs,turns}_m``, on alt_true where known);
    - ``rudder``: the rudder pair's :func:`autopilot.record.fin_metrics` after the approach.
    """
    import numpy as np

    from .record import fin_metrics

    col = {c: i for i, c in enumerate(LOG3_COLUMNS)}
    if len(rows) == 0:
        return {"cross_track_error_rms_m": None, "cross_track_error_max_m": None,
                "max_abs_roll_deg": None, "lateral_approach_end_s": None}
    t = rows[:, col["t"]]
    ye_t = rows[:, col["y_e_true"]]
    known = bool(np.isfinite(ye_t).all())
    ye = ye_t if known else rows[:, col["y_e"]]
    inside = np.abs(ye) <= APPROACH_XTRACK_M
    t_app = float(t[int(np.argmax(inside))]) if inside.any() else None
    after = (t >= t_app - 1e-9) if t_app is not None else np.ones(len(t), bool)
    seg = rows[:, col["seg"]]
    turn = np.isfinite(seg) & (np.mod(seg, 2.0) == 1.0)

    def rms_max(v):
        v = v[np.isfinite(v)]
        if not len(v):
            return None, None
        return float(np.sqrt(np.mean(v * v))), float(np.max(np.abs(v)))

    out: dict = {"cross_track_basis": "true" if known else "measured",
                 "lateral_approach_end_s": t_app}
    for name, sel in (("", after), ("_legs", after & ~turn), ("_turns", after & turn)):
        r, m = rms_max(ye[sel])
        out[f"cross_track_error{name}_rms_m"] = r
        out[f"cross_track_error{name}_max_m"] = m
    phi = rows[:, col["phi"]]
    out["max_abs_roll_deg"] = (float(np.degrees(np.nanmax(np.abs(phi))))
                               if np.isfinite(phi).any() else None)
    if alt_setpoint_m is not None:
        alt = rows[:, col["alt_true"]]
        if not np.isfinite(alt).all():
            alt = rows[:, col["alt_hat"]]
        err = alt - alt_setpoint_m
        ins = np.abs(err) <= 1.0
        ta = float(t[int(np.argmax(ins))]) if ins.any() else None
        aft = (t >= ta - 1e-9) if ta is not None else np.ones(len(t), bool)
        for name, sel in (("legs", aft & ~turn), ("turns", aft & turn)):
            r, m = rms_max(err[sel])
            out[f"altitude_error_rms_{name}_m"] = r
            out[f"altitude_error_max_{name}_m"] = m
    t_from = t_app if t_app is not None else float(t[0])
    out["rudder"] = fin_metrics(t, rows[:, col["rudder_c"]], rows[:, col["rudder"]], h, t_from,
                                rudder_limit_deg)
    return out
