"""What the autopilot process reports: its loop's counters, summary.json and its files.

:class:`LoopStats` are the counters and CPU timing the loop keeps; :func:`summary` is the
process's summary.json (the recorder's figures of the log, then ``runtime``,
``timing_us_per_step``, ``realtime``, ``link`` (``link.gcs.mission``: the held mission, the
origin, the mission protocol's counters), ``param_changes``, ``failsafe``, ``servo``, the
tlog's). The keys are read by scripts and the SIL's merge: they do not change with the code's
names (the navigation link stays ``plant``). :func:`write` writes log.csv and summary.json at
the end, :func:`write_ready` the ready file (``auv-sil`` waits for it), :func:`progress` the
progress file, :func:`gcs_status` the ground station's snapshot, :func:`load` the CPU load.
Each takes the loop (:class:`autopilot.runtime.loop.Autopilot`, whose methods they are).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from autopilot.supervisor import action_of

from .gcs_port import GcsStatus
from .safe_io import safe_write_quiet

if TYPE_CHECKING:
    from .loop import Autopilot

__all__ = ["LoopStats", "summary", "write", "write_ready", "progress", "load", "gcs_status"]


def _timing() -> dict[str, float]:
    return {"decode": 0.0, "core": 0.0, "send": 0.0, "log_telemetry": 0.0}


@dataclass
class LoopStats:
    """The loop's counters and CPU timing (summary.json: runtime, timing_us_per_step, link)."""

    steps: int = 0  # cycles run on a sample
    busy_s: float = 0.0  # CPU s of decode + cycle + send + log (the load)
    timing: dict[str, float] = field(default_factory=_timing)  # CPU s by part
    answered_invalid: int = 0  # lockstep: invalid samples of the plant answered
    nan_blocked: int = 0  # non-finite commands replaced by 0 (never expected)
    nav_failsafes: int = 0  # times the sensor failsafe engaged
    dt_clamped: int = 0  # real time: measured periods clamped to [0.5 h, 2 h]
    sup_events: list[str] = field(default_factory=list)  # the supervisor's event texts
    bottom_events: list[str] = field(default_factory=list)  # the bottom-following mode's
    realtime: dict = field(default_factory=dict)  # real-time loop figures


def load(ap: Autopilot) -> float:
    """The loop's CPU load: busy s over the wall s since start."""
    el = time.monotonic() - ap.wall0
    return ap.stats.busy_s / el if el > 0 else 0.0


def gcs_status(ap: Autopilot) -> GcsStatus:
    """The snapshot the ground-station port reports from (HEARTBEAT, SYS_STATUS, ...).

    The mission's part is the flight code's, set on the loop: ``ap.auto_mode`` (bool: the
    held mission is flown, AUTO), ``ap.guided_mode`` (a single target, GUIDED) and
    ``ap.mission_state`` (MISSION_STATE, 0: the port's own);
    a loop without them is not in AUTO (:class:`.gcs_telemetry.GcsStatus`)."""
    d = ap.cs.last_diag
    p = ap.params
    action = max((int(action_of(p, tr)) for tr in ap.sup_active), default=0)
    nav = ap.nav
    return GcsStatus(ap.armed, ap.nav_lost, ap.nav_lost or bool(ap.sup_active),
                     int(p.ctrl_type), nav.decoder.counts, nav.decoder.datagrams,
                     nav.dropped, None if ap.lockstep else ap.load(), ap.last_sample,
                     ap.cmd, nav.fin_angle, d, ap.cs.core.s, int(p.sb_enable), action,
                     bool(getattr(ap, "auto_mode", False)),
                     int(getattr(ap, "mission_state", 0)),
                     bool(getattr(ap, "guided_mode", False)))


def summary(ap: Autopilot, wall: float, exit_reason: str) -> dict:
    """summary.json of ``ap`` after ``wall`` s of wall time, ending for ``exit_reason``."""
    st = ap.cs.core
    p = ap.cfg.params
    stats = ap.stats
    bottom = (p, st.sb, stats.bottom_events) if p.sb_enable else None
    rej, nonf, lateral = st.rejected, st.nonfinite, None
    cs3 = getattr(ap, "cs3", None)
    if cs3 is not None:  # the 3-D autopilot (loop3): both planes' counts, the lateral figures
        rej, nonf = rej + cs3.horiz.rejected, nonf + cs3.horiz.nonfinite
        lateral = (p.h_fin_dc_max_deg, p.sb_alt_m if p.sb_enable else None)
    out = ap.rec.summary(ap.h, rej, nonf, p.fin_dc_max_deg, bottom=bottom, lateral=lateral)
    if cs3 is not None:
        out["model"] = "6dof"
        out["path_length_m"] = ap.rc.path3d.length
    n = stats.steps
    out["runtime"] = {
        "clock": ap.rc.clock,
        "core": ap.rc.core_impl,
        "wall_s": wall,
        "rtf": (n * ap.h / wall) if (wall > 0 and ap.lockstep) else None,
        "armed_at_end": ap.armed,
        "failsafe_events": stats.nav_failsafes,
        "failsafe_at_end": ap.nav_lost,
        "nan_commands_blocked": stats.nan_blocked,
        "exit_reason": exit_reason,
        "plant_port": ap.nav.ep.port,
        "gcs_port": ap.gcs.ep.port,
        "signing": ap.gcs.signing,
        "plant_signing": ap.nav.decoder.signing is not None,
    }
    if n:
        out["timing_us_per_step"] = {k: v / n * 1e6 for k, v in stats.timing.items()}
    if stats.realtime:
        out["realtime"] = stats.realtime
    gcs = ap.gcs
    dg = gcs.ep.decoder
    nav = ap.nav.stats()
    nav.update(invalid_samples_answered=stats.answered_invalid)
    out["link"] = {
        "plant": nav,
        "gcs": {"datagrams": dg.datagrams, "packets": dg.packets, "bad": dict(dg.counts),
                "bad_total": dg.bad_total, "received_messages": gcs.received,
                "sent": dict(sorted(gcs.sent_counts.items())),
                "tlog_only": dict(sorted(gcs.logged_counts.items())),
                "telemetry_hz": dict(gcs.rates),
                "signing_refused": dict(gcs.signing_refused),
                "send_errors": gcs.ep.send_errors, "last_error": dg.last_error,
                "rx_limit": dict(gcs.rx_limit),
                "param_stream": gcs.params_out.stats(),
                "ftp": {**gcs.services.ftp.counts,
                        "dropped_rate": gcs.services.ftp_dropped},
                "mission": gcs.mission.summary()},
    }
    cmdr = ap.commander
    out["param_changes"] = cmdr.param_change_list()
    out["param_changes_total"] = {"accepted": cmdr.param_changes["accepted"],
                                  "refused": cmdr.param_changes["refused"]}
    out["failsafe"] = {"events": stats.sup_events[-200:],
                       "active_at_end": sorted(tr.name for tr in ap.sup_active),
                       "transitions": ap.cs.sup.transitions,
                       # what SURFACE flew on, in order (None: no surface action); a basis
                       # other than navigation names the hardware abort it needs
                       "surface_basis": "; ".join(ap.surface_bases) or None}
    if ap.servo is not None:
        out["servo"] = ap.servo.stats()
    out["tlog_messages"] = ap.tlog.count
    out["tlog_epoch_s"] = ap.tlog_epoch_s  # lockstep; None: wall-clock stamps (real time)
    return out


def write_ready(ap: Autopilot) -> None:
    """The ready file (``{plant_port, gcs_port, pid}``), once both ports are bound.
    Raises OSError when it cannot be written."""
    if not ap.rc.ready_file:
        return
    info = {"plant_port": ap.nav.ep.port, "gcs_port": ap.gcs.ep.port, "pid": os.getpid()}
    tmp = ap.rc.ready_file + ".tmp"
    with open(tmp, "w") as f:
        json.dump(info, f)
    os.replace(tmp, ap.rc.ready_file)


def progress(ap: Autopilot) -> None:
    """Rewrite the progress file (``{t, steps, wall}``) at most twice a second."""
    now = time.monotonic()
    if now < ap.progress_next or not ap.rc.progress_file:
        return
    ap.progress_next = now + 0.5
    text = json.dumps({"t": ap.t_usec * 1e-6, "steps": ap.stats.steps,
                       "wall": now - ap.wall0})
    safe_write_quiet(ap.rc.progress_file, text)  # display only: a full disk skips it


def write(ap: Autopilot, wall: float, exit_reason: str) -> None:
    """Close the tlog, write log.csv and summary.json (the log first: a failure while
    summarising loses no row)."""
    ap.tlog.close()
    if not ap.rec.out:
        return
    try:
        summ = summary(ap, wall, exit_reason)
    except Exception as exc:  # noqa: BLE001 - the log must be written whatever happens
        summ = {"summary_error": repr(exc)}
    summ["scenario"] = dict(ap.rc.scenario_info)
    ap.rec.write(summ)
