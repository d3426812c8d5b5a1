"""A run's summary as the commands print it (``auv-sim run``, ``auv-sil``): the settle time, the
bottom-following figures, the failsafe events, one line each.

A module of its own so that both commands share it without importing each other (no import
circle: tests/house/test_import_graph.py); :mod:`sim_plant.cli` and :mod:`sim_plant.processes.sil` re-export
their names.
"""

from __future__ import annotations

import math
import re

__all__ = ["settle_text", "bottom_text", "failsafe_line"]


def settle_text(s: dict) -> str:
    """The settle time of a summary as printed: "18.85 s", "never", and the measured one beside
    it when the figures are on the true state and the two differ. For bottom following (the
    summary has the altitude figures) the altitude error's settle time (+-0.25 m): the path
    errors (7) of an online path that moves with the estimate are not the run's figure."""
    def fmt(v: float | None) -> str:
        return "never" if v is None else f"{v:.2f} s"

    if "altitude_settle_s" in s and s.get("sb_enable"):
        return f"{fmt(s.get('altitude_settle_s'))} (altitude within +-0.25 m)"

    out = fmt(s.get("settle_time_s"))
    if s.get("error_basis", "measured") != "measured" and \
            s.get("settle_time_measured_s") != s.get("settle_time_s"):
        out += f" (true state; measured {fmt(s.get('settle_time_measured_s'))})"
    return out


def bottom_text(s: dict) -> str | None:
    """The bottom-following figures of a summary as printed (None without them)."""
    if "altitude_error_rms_m" not in s:
        return None

    def f(v, unit="m", fmt=".3f"):
        return "n/a" if v is None else f"{v:{fmt}} {unit}"

    modes = ", ".join(f"{k} {v:.2f} s" for k, v in (s.get("mode_time_s") or {}).items() if v)
    rej = s.get("outliers_rejected") or {}
    coll = s.get("collisions", 0)
    ct = s.get("collision_t_s")
    return (f"bottom ({s.get('altitude_basis', '?')} altitude, set-point "
            f"{s.get('altitude_setpoint_m', math.nan):g} m): altitude error settled within "
            f"+-0.25 m at {f(s.get('altitude_settle_s'), 's', '.2f').replace('n/a', 'never')}, RMS "
            f"{f(s.get('altitude_error_rms_m'))}, max {f(s.get('altitude_error_max_m'))} (from "
            f"{f(s.get('approach_end_s'), 's', '.2f')}), min altitude "
            f"{f(s.get('min_altitude_m'))} (whole run {f(s.get('min_altitude_all_m'))}), "
            f"collisions {coll}{f' at {ct:.3f} s' if ct is not None else ''}; modes "
            f"{modes or 'none'}; readings accepted {s.get('readings_accepted', 0)}, rejected "
            f"{sum(rej.values())} ({', '.join(f'{k} {v}' for k, v in rej.items() if v) or 'none'})")


def failsafe_line(summ: dict) -> str:
    """``failsafe: PITCH at 3.905 s -> SURFACE; RECOVERED SENSOR at 6.500 s`` or
    ``failsafe: none``: every event of the supervisor (its triggers, recoveries and operator
    clears, ``summ["failsafe"]["events"]``) and of the runtime's sensor-loss failsafe (the
    ``sensor failsafe`` / ``sensor data back`` events), in time order [s of control time]."""
    evs: list[tuple[float, str]] = []
    for e in summ.get("failsafe", {}).get("events", []):
        m = _SUP_EVENT.match(e)
        if not m:
            b = _BASIS_EVENT.match(e)  # SURFACE BASIS at t=...s: what the action flies on
            evs.append((float(b.group(1)), f"SURFACE on {b.group(2)} at {float(b.group(1)):.3f} s")
                       if b else (math.inf, e))
            continue
        kind, trig, by, t, act = m.groups()
        t_s = float(t)
        if kind == "FAILSAFE":
            evs.append((t_s, f"{trig} at {t_s:.3f} s -> {act}"))
        else:
            evs.append((t_s, f"{kind} {trig}{by or ''} at {t_s:.3f} s"))
    for e in summ.get("events", []):
        text, t_s = str(e.get("text", "")), float(e.get("t", math.nan))
        if text.startswith("sensor failsafe"):
            evs.append((t_s, f"SENSOR LOSS (runtime) at {t_s:.3f} s -> NEUTRAL"))
        elif text.startswith("sensor data back"):
            evs.append((t_s, f"RECOVERED SENSOR LOSS (runtime) at {t_s:.3f} s"))
    evs.sort(key=lambda x: x[0] if math.isfinite(x[0]) else math.inf)
    return "failsafe: " + ("; ".join(t for _, t in evs) if evs else "none")


#: ``FAILSAFE PITCH at t=3.905s: action SURFACE``, ``RECOVERED SENSOR at t=6.500s``,
#: ``CLEARED HEIGHT by operator at t=9.000s`` (autopilot.supervisor)
_SUP_EVENT = re.compile(r"^(FAILSAFE|RECOVERED|CLEARED) (\S+)( by operator)? at t=([-0-9.e+]+)s"
                        r"(?:: action (\S+))?")
#: ``SURFACE BASIS at t=20.005s: open-loop trim+margin, ...`` (autopilot.supervisor)
_BASIS_EVENT = re.compile(r"^SURFACE BASIS at t=([-0-9.e+]+)s: (.*)$")


def lateral_text(s: dict) -> str:
    """The horizontal plane's line of a 3-D run's summary (cross-track error after the
    approach, legs and turns, the roll, the rudder's work)."""

    def f(k: str, fmt: str = ".3f") -> str:
        v = s.get(k)
        return "n/a" if v is None else format(v, fmt)

    rd = s.get("rudder") or {}
    rev, trav = rd.get("cmd_reversals_per_s"), rd.get("fin_travel_deg_s")
    rud = ("n/a" if rev is None else f"{rev:.2f} reversals/s, travel {trav:.2f} deg/s")
    return (f"cross-track error RMS {f('cross_track_error_rms_m')} m, max "
            f"{f('cross_track_error_max_m')} m (legs max {f('cross_track_error_legs_max_m')}, "
            f"turns max {f('cross_track_error_turns_max_m')}); max |roll| "
            f"{f('max_abs_roll_deg', '.1f')} deg; rudder {rud}")
