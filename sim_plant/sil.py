"""``auv-sil``: software in the loop: ``auv-autopilot`` and ``auv-plant`` as two processes on
MAVLink/UDP (127.0.0.1), run to the end of the scenario, then merged logs, a summary and plots.

    auv-sil --controller saturated --initial=-4,15,0 --duration 60 --out DIR

The children run in their own process groups; their stderr goes to ``DIR/autopilot.log`` and
``DIR/plant.log``. Ports are chosen by the autopilot binding port 0 (``--plant-port`` /
``--gcs-port`` to fix them) and written to ``DIR/ports.json`` together with the children's pids.
If a child dies or stalls, the other is stopped (SIGTERM, then SIGKILL after 3 s) and auv-sil
exits 1 with the reason; SIGINT/SIGTERM stops both children, and if auv-sil itself dies (even by
SIGKILL) the kernel sends them SIGTERM (PR_SET_PDEATHSIG). Bad input (an option, the scenario or
vehicle file, an unusable ``--out``, an unreadable key file) is one line and exit 2, and so is an
``--out`` folder in use: a run holds ``fcntl.flock`` on ``DIR/.auv-sil.lock`` (it holds the pid)
from its start to its end and lists DIR in the user's registry of running runs
(``$TMPDIR/auv-sil-runs-UID``); a second run on DIR, inside it (a lock up the tree) or
containing it (the registry) exits 2 with ``DIR is in use by auv-sil pid N`` (``... is inside /
contains D, which is in use ...``), and so does an empty ``--out`` (it would write into the
current folder), the repository itself, or a folder in one of its packages or ``.git``
(:func:`autopilot.runtime.recorder.check_not_source`, shared with auv-sim and auv-autopilot).
The output files are written to a temporary file and renamed; if one cannot be written (a full
disk) one line names it (no ``.tmp`` is left), the children's exits and the summary are printed
anyway, exit 1. A full disk under the children does not stop the flight
(:mod:`autopilot.runtime.safe_io`): the summary's ``logging`` says what the autopilot dropped per
file, and a ``logging: ...`` line is printed, even with ``--quiet``. Without matplotlib (a
flight-only install) the plots are skipped with one line, ``plots need the sim extra``.
A completed run prints its summary line and ``failsafe: TRIGGER at T s -> ACTION; RECOVERED
TRIGGER at T s`` (or ``failsafe: none``), even with ``--quiet``; exit 0. Doubtful scenarios that
still fly (a range latency making every reading STALE, an altitude set-point deeper than the
water) get one ``auv-sil: warning: ...`` line each.

In ``DIR``: ``log.csv`` (the columns of ``auv-sim run``: the plant's true state from
``plant/plant.csv``, everything else from the autopilot's ``autopilot/log.csv``; in lockstep it
equals the in-process run flown through the link's float32 encoding), ``summary.json`` (the
figures of ``auv-sim run`` plus the link counters of both processes, timing, real-time loop
statistics, the reason of the end), ``path.png``, ``errors.png``, ``fin.png``, and the children's
own outputs and .tlog files in ``autopilot/`` and ``plant/``. In lockstep both tlogs are stamped
with one epoch + simulated time: ``--tlog-epoch SECONDS|now``, else ``SOURCE_DATE_EPOCH``, else
the run's start time (whole seconds; ``sil.tlog_epoch_s`` in summary.json); in real time with
the wall clock. log.csv keeps simulated time.

Bottom following: ``--seabed NAME|FILE`` gives the plant a seabed (collisions, the range
sensors of ``--range-*`` as DISTANCE_SENSOR to the autopilot), ``--altitude M`` turns the
autopilot's bottom following on (both through the scenario file). The merged log then has the
true seabed and altitude (``b_true``, ``alt_true``; with bottom following the true errors are
taken from the log's own online path point), the summary the bottom figures (altitude error,
minimum altitude, mode times, readings accepted and rejected, ``collisions`` from the plant: a
contact ends the run, both children exit 0), the text summary a ``bottom`` line and the range
readings' counters, and ``seabed.png`` the true seabed, the estimate, the path and the vehicle
against x and the altitude against t.

Fault injection (all off by default; details and measured failsafe times in docs/faults.md),
as options or as a ``[faults]`` table of the ``--scenario`` file (same names, ``_`` for ``-``)::

    [faults]
    seed = 1                 # --fault-seed: random.Random(seed) decides every fault
    udp_drop = 0.1           # share of the datagrams each side sends that are dropped,
    udp_dup = 0.01           #   duplicated,
    udp_corrupt = 0.01       #   corrupted (one bit flipped: refused by the CRC),
    udp_delay_ms = 20        #   delayed by this many wall ms ...
    udp_delay_share = 0.05   #   ... this share of them
    udp_window = [2.0, 5.0]  # only in this window of simulated time [s] (default: always)
    resend = 0.002           # the plant's lockstep resend interval (default 0.002 s with UDP
                             #   faults: a lost datagram costs one resend, not 0.25 s)
    can_drop = 0.1           # with --servo: share of the autopilot's FIN_CMD frames dropped,
    can_dup = 0.0            #   duplicated,
    can_corrupt = 0.0        #   corrupted (refused by the servo's CRC); can_window = [t0, t1]
    sensor_freeze = [3.0, 4.5]  # navigation fields frozen from 3 s (to 4.5 s; one number: for
                                #   good, through SensorModel.freeze_after_s)
    nan_window = [3.0, 4.0]  # the plant sends NaN navigation fields in [3, 4) s
    servo_fault = ["stuck@14"]   # with --servo: auv-servo --fault (also --servo-fault)
    servo_report_faults = true   # auv-servo --report-faults (the FAULT_* bits)
    kill = [{process = "plant", at_s = 5.0, restart_after_s = 1.0}]  # or at_wall_s; --kill

A killed plant (SIGKILL; at ``at_s`` of simulated time the plant kills itself just before
sending that sample, at ``at_wall_s`` auv-sil kills it) is restarted ``restart_after_s`` wall
seconds later (more than ``--sensor-timeout``: the autopilot takes a new plant only after its
sensor failsafe released the lock). The restarted plant resumes the state it saved in
``DIR/plant_state.bin`` before its last sample (step k), integrates the downtime with the fin
command at neutral, and goes on at simulated time k h + restart_after_s, so the autopilot's
time checks (strictly increasing time) stay valid. Its outputs go to ``DIR/plant_r1/``; the
merged log keeps the autopilot's measured state for the rows of the killed life.
"""

from __future__ import annotations

import argparse
import errno
import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path as FsPath

import numpy as np

from autopilot.params import ParamError, Params
from autopilot.path import Path, SinusoidPath
from autopilot.record import (
    LOG_COLUMNS,
    LogRow,
    read_log_csv,
    rows_array,
    summarise,
    with_truth,
    write_summary,
)
from autopilot.runtime.recorder import check_not_source
from autopilot.runtime.tlog import resolve_epoch
from autopilot.scenario import MAX_DURATION_S, Scenario, add_scenario_args, scenario_from_args
from autopilot.vehicle import VehicleError

from .closed_loop import RunResult, write_outputs
from .harness.faults import (
    CAN_OPTS,
    UDP_OPTS,
    add_link_fault_args,
    can_config_from_args,
    parse_window,
    udp_config_from_args,
)
from .plant import PlantError
from .plant_node import apply_scenario_file
from .run_spec import UsageError, scenario_warnings, spec_from_scenario
from .summary_text import bottom_text, failsafe_line, settle_text

__all__ = ["main", "build_parser", "merge_logs", "plot_run", "lock_out", "failsafe_line",
           "autopilot_argv", "plant_argv", "servo_argv"]

#: said once (stderr) when matplotlib is missing: a flight-only install, ``pip install .``
PLOTS_NEED_SIM = "plots need the sim extra (pip install '.[sim]'); the run goes on without them"

#: The lock file auv-sil holds (fcntl.flock, exclusive) in its output folder for a whole run;
#: it contains the pid of the run that holds it.
LOCK_NAME = ".auv-sil.lock"

class SilError(RuntimeError):
    """A child died, stalled or could not start."""


class Stop(Exception):
    pass


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auv-sil", description=__doc__.split("\n\n")[0])
    add_scenario_args(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--autopilot", choices=("runtime", "pil"), default="runtime",
                   help="runtime: auv-autopilot (Python); pil: the C core as firmware on an "
                        "emulated Cortex-M4F (QEMU mps2-an386, sim_plant.pil)")
    p.add_argument("--core", choices=("python", "c"), default="python",
                   help="the core auv-autopilot flies (python, or the C99 mirror)")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="real time: auv-autopilot's loop at SCHED_FIFO priority N (0: off)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speed", type=float, default=0.0,
                   help="lockstep: pace the plant at this many simulated s per wall s (0: max)")
    p.add_argument("--tlog-epoch", default=None, metavar="SECONDS|now",
                   help="lockstep: both tlogs are stamped this epoch (whole s since 1970) + "
                   "simulated time (default: $SOURCE_DATE_EPOCH if set, else the start time)")
    p.add_argument("--no-arm", action="store_true", help="start disarmed (arm from a GCS)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--plant-port", type=int, default=0, help="autopilot's plant port (0: free)")
    p.add_argument("--gcs-port", type=int, default=0, help="autopilot's GCS port (0: free)")
    p.add_argument("--gcs-bind", default="127.0.0.1", metavar="ADDR",
                   help="IPv4 address of the autopilot's GCS socket (auv-autopilot --gcs-bind; "
                   "0.0.0.0 for a GCS on another machine)")
    p.add_argument("--gcs-target", action="append", default=[], metavar="HOST:PORT",
                   help="push the autopilot's telemetry here too (e.g. 127.0.0.1:14550)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="s a child may wait for its peer before giving up")
    p.add_argument("--sensor-timeout", type=float, default=0.5)
    p.add_argument("--telemetry-hz", type=float, default=10.0)
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing of the autopilot's GCS link (auv-autopilot --signing-key)")
    p.add_argument("--gcs-require-signing", action="store_true",
                   help="refuse every unsigned GCS command (auv-autopilot --gcs-require-signing; "
                   "needs --signing-key)")
    p.add_argument("--plant-signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing of the plant link: auv-autopilot --plant-signing-key "
                   "and auv-plant --signing-key")
    p.add_argument("--can-key", default=None, metavar="FILE",
                   help="the CAN link's key: auv-autopilot --can-key (and auv-servo --can-key "
                   "with --servo)")
    p.add_argument("--wall-timeout", type=float, default=None,
                   help="abort after this many wall seconds (default: from duration and speed)")
    p.add_argument("--quiet", action="store_true", help="print only the one-line summary")
    p.add_argument("--can-interface", default=None,
                   help="with --servo: python-can interface for all three nodes")
    p.add_argument("--can-channel", default=None,
                   help="with --servo: python-can channel (default vcan0)")
    p.add_argument("--servo-fault", action="append", default=[], metavar="KIND[=VALUE][@T]",
                   help="with --servo: inject a servo fault (auv-servo --fault), e.g. stuck@20")
    p.add_argument("--servo-timeout", type=float, default=0.2,
                   help="with --servo: the servo's own command timeout [s] (then its safe angle)")
    p.add_argument("--servo-report-faults", action="store_true",
                   help="with --servo: the servo reports its faults (auv-servo --report-faults)")
    add_link_fault_args(p)
    g = p.add_argument_group("more faults (docs/faults.md)")
    g.add_argument("--resend", type=float, default=None,
                   help="the plant's lockstep resend interval [s] (default 0.25; 0.002 with "
                   "UDP faults)")
    g.add_argument("--sensor-freeze", default=None, metavar="T0[,T1]",
                   help="the plant's navigation fields frozen from T0 (to T1) [s]")
    g.add_argument("--nan-window", default=None, metavar="T0,T1",
                   help="the plant sends NaN navigation fields for T0 <= t < T1 [s]")
    g.add_argument("--kill", action="append", default=[], metavar="plant@T[+R]",
                   help="SIGKILL the plant at simulated time T (plant@wT: T wall s after start), "
                   "restart it R wall s later (resuming its state at time T + R)")
    return p


def parse_kill(spec) -> dict:
    """``plant@5.0+1.0`` / ``plant@w2+1`` or a scenario-file table -> {process, at_s | at_wall_s,
    restart_after_s (None: no restart)}. Raises UsageError."""
    if isinstance(spec, dict):
        d = dict(spec)
    else:
        proc, _, rest = str(spec).partition("@")
        at, _, rs = rest.partition("+")
        d = {"process": proc}
        if at.startswith("w"):
            d["at_wall_s"] = at[1:]
        else:
            d["at_s"] = at
        if rs:
            d["restart_after_s"] = rs
    unknown = set(d) - {"process", "at_s", "at_wall_s", "restart_after_s"}
    if unknown:
        raise UsageError(f"kill: unknown keys {sorted(unknown)}")
    if d.get("process") != "plant":
        raise UsageError(f"kill: only process = \"plant\" can be killed and restarted, got "
                         f"{d.get('process')!r}")
    try:
        out = {"process": "plant",
               "at_s": float(d["at_s"]) if "at_s" in d else None,
               "at_wall_s": float(d["at_wall_s"]) if "at_wall_s" in d else None,
               "restart_after_s": (float(d["restart_after_s"]) if d.get("restart_after_s")
                                   is not None else None)}
    except (TypeError, ValueError) as exc:
        raise UsageError(f"kill: bad number in {spec!r}") from exc
    if (out["at_s"] is None) == (out["at_wall_s"] is None):
        raise UsageError(f"kill: give exactly one of at_s, at_wall_s in {spec!r}")
    for k in ("at_s", "at_wall_s", "restart_after_s"):
        if out[k] is not None and not (math.isfinite(out[k]) and out[k] >= 0):
            raise UsageError(f"kill: {k} must be >= 0 in {spec!r}")
    return out


def faults_table(a: argparse.Namespace) -> dict:
    """The ``[faults]`` table of the run's scenario file from auv-sil's fault options (after
    the ``--scenario`` file's own table was applied to them): what the children read."""
    t: dict = {}
    for n in (*UDP_OPTS, *CAN_OPTS):
        if getattr(a, n):
            t[n] = float(getattr(a, n))
    for n in ("udp_window", "can_window", "nan_window", "sensor_freeze"):
        v = getattr(a, n, None)
        if v:
            t[n] = [float(x) for x in str(v).split(",")]
    if a.fault_seed:
        t["fault_seed"] = int(a.fault_seed)
    if a.servo_fault:
        t["servo_fault"] = list(a.servo_fault)
    if a.servo_report_faults:
        t["servo_report_faults"] = True
    return t


def _can_argv(a: argparse.Namespace, prefix: str = "--can-") -> list[str]:
    out = []
    if a.can_interface:
        out.append(f"{prefix}interface={a.can_interface}")
    if a.can_channel:
        out.append(f"{prefix}channel={a.can_channel}")
    return out


def merge_logs(ap_csv: FsPath, plant_csv, keep_unmatched: bool = False,
               path: Path | None = None, online_path: bool = False,
               seabed: Callable[[float], float] | None = None) -> np.ndarray:
    """LOG_COLUMNS rows: the autopilot's rows with the plant's true state at the same t and the
    true guidance errors on ``path``, the run's path (default: the paper's (40))
    (:func:`autopilot.record.with_truth`, as the in-process loop makes its rows); with
    ``online_path`` (bottom following: the path is the autopilot's own) the true errors from
    the row's path point. ``b_true`` / ``alt_true``: from the plant.csv ``seabed`` column where
    it has one, else from ``seabed`` (b(x) [m]), else NaN.

    ``plant_csv``: one plant.csv or a list (a killed and restarted plant: one per life). Rows
    without a plant row are dropped, or with ``keep_unmatched`` kept with the autopilot's
    measured state and NaN true errors (the rows of a killed plant's life: it had no time to
    write its log)."""
    ah, arows = read_log_csv(ap_csv)
    if isinstance(plant_csv, (list, tuple)):
        parts = [read_log_csv(p) for p in plant_csv]
        ph = parts[0][0]
        prows = np.vstack([r for _, r in parts])
    else:
        ph, prows = read_log_csv(plant_csv)
    if ah == [""]:
        raise SilError(f"{ap_csv}: empty (the autopilot could write none of it: a full disk? "
                       "see autopilot.log)")
    if tuple(ah) != LOG_COLUMNS:
        raise SilError(f"{ap_csv}: unexpected columns")
    if not {"t", "x", "z", "theta", "u", "w", "q", "delta"} <= set(ph):
        raise SilError(f"{plant_csv}: empty or cut short (the plant could not write it: a full "
                       "disk? see plant.log)")
    pi = [ph.index(c) for c in ("x", "z", "theta", "u", "w", "q", "delta")]
    # matched on the integer microsecond of the sample (time_usec): in real time the autopilot's
    # t = time_usec * 1e-6 and the plant's t = k * h differ in the last bit
    it = ph.index("t")
    ib = ph.index("seabed") if "seabed" in ph else None
    path = None if online_path else (path if path is not None else SinusoidPath())
    by_t = {round(r[it] * 1e6): r for r in prows.tolist()}
    out = []
    for r in arows.tolist():
        row = LogRow._make(r)
        p = by_t.get(round(row.t * 1e6))
        if p is None:
            if keep_unmatched:
                out.append(row)
            continue
        sb = seabed if ib is None else (lambda _x, b=p[ib]: b)
        out.append(with_truth(row, *(p[i] for i in pi), path=path, seabed=sb))
    return rows_array(out)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get ``sig`` when auv-sil dies, even by SIGKILL
    (Linux ``prctl(PR_SET_PDEATHSIG)``; kept across exec). It exits at once if auv-sil already
    died between the fork and the prctl (then ``getppid()`` is no longer auv-sil's pid). None
    where prctl does not exist. The children's SIGTERM handlers stop them cleanly."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before the fork
    parent = os.getpid()

    def preexec() -> None:
        if prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0 or os.getppid() != parent:
            os._exit(1)

    return preexec


class Child:
    """One child process (its own session, so it can be stopped as a group), its stdout and
    stderr in ``log``; it gets SIGTERM if auv-sil dies (:func:`die_with_parent`). Raises
    OSError (the log cannot be created, the program cannot be started)."""

    def __init__(self, name: str, argv: list[str], log: FsPath) -> None:
        self.name = name
        self.log_path = log
        self._log = open(log, "w")  # noqa: SIM115
        try:
            self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                         start_new_session=True, preexec_fn=die_with_parent())
        except BaseException:
            self._log.close()
            raise

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self):
        return self.proc.poll()

    def tail(self) -> str:
        try:
            lines = [ln for ln in self.log_path.read_text().splitlines() if ln.strip()]
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def describe_exit(self) -> str:
        rc = self.proc.returncode
        if rc is None:
            return f"{self.name} is still running"
        how = f"was killed by {signal.Signals(-rc).name}" if rc < 0 else f"exited with status {rc}"
        t = self.tail()
        return f"{self.name} {how}" + (f": {t}" if t else "")

    def stop(self, grace: float = 3.0) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(5)
        self._log.close()


def plot_run(rows: np.ndarray, out: FsPath, path=None, title: str = "",
             alt_set: float | None = None) -> list[FsPath]:
    """path.png (path vs desired path: the log's own x_d, z_d with bottom following),
    errors.png (z_e, v_e: measured, and true where the log has them), fin.png (delta_c, delta),
    and seabed.png where the log has a seabed (:func:`plot_seabed`; ``alt_set`` [m] the
    altitude set-point)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = path or SinusoidPath()
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    t = rows[:, c["t"]]
    s = rows[:, c["s"]]
    if np.isfinite(rows[:, c["bf_mode"]]).any():  # bottom following: the online path
        xd, zd = rows[:, c["x_d"]], rows[:, c["z_d"]]
    else:
        xd = np.array([path.derivs(v)[0] for v in s])
        zd = np.array([path.derivs(v)[1] for v in s])
    files = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(xd, zd, "k--", label="desired path p_d(s)")
    ax.plot(rows[:, c["x"]], rows[:, c["z"]], "b", label="vehicle")
    ax.invert_yaxis()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z (depth) [m]")
    ax.set_title(f"{title} path")
    ax.legend()
    ax.grid(True)
    files.append(out / "path.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    z_t, v_t = rows[:, c["z_e_true"]], rows[:, c["v_e_true"]]
    has_true = bool(np.isfinite(z_t).any())
    a1.plot(t, rows[:, c["z_e"]], color="tab:blue", alpha=0.5 if has_true else 1.0,
            label="measured (the autopilot's)")
    a2.plot(t, np.degrees(rows[:, c["v_e"]]), color="tab:blue", alpha=0.5 if has_true else 1.0)
    if has_true:
        a1.plot(t, z_t, color="k", lw=1.0, label="true state")
        a2.plot(t, np.degrees(v_t), color="k", lw=1.0)
        a1.legend(loc="upper right")
    a1.set_ylabel("z_e [m]")
    a1.grid(True)
    a2.set_ylabel("v_e [deg]")
    a2.set_xlabel("t [s]")
    a2.grid(True)
    a1.set_title(f"{title} guidance errors")
    files.append(out / "errors.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.degrees(rows[:, c["delta_c"]]), label="command delta_c")
    ax.plot(t, np.degrees(rows[:, c["delta"]]), label="fin angle delta")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[deg]")
    ax.set_title(f"{title} fin")
    ax.legend()
    ax.grid(True)
    files.append(out / "fin.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    if np.isfinite(rows[:, c["b_true"]]).any() or np.isfinite(rows[:, c["b_hat"]]).any():
        files.append(plot_seabed(rows, out / "seabed.png", title, alt_set))
    return files


def plot_seabed(rows: np.ndarray, file: FsPath, title: str = "",
                alt_set: float | None = None) -> FsPath:
    """seabed.png: above, against x (depth axis down), the true seabed (b_true), its estimate
    (b_hat), the path (z_d) and the vehicle (z); below, against t, the altitude, true
    (alt_true) and estimated (alt_hat), with the set-point ``alt_set`` [m]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    col = lambda n: rows[:, c[n]]  # noqa: E731
    x, t = col("x"), col("t")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5))
    for name, style, label in (("b_true", dict(color="saddlebrown", lw=2.0), "true seabed"),
                               ("b_hat", dict(color="tab:orange", lw=1.0), "estimated seabed"),
                               ("z_d", dict(color="k", ls="--", lw=1.0), "path z_d"),
                               ("z", dict(color="tab:blue", lw=1.2), "vehicle z")):
        v = col(name)
        if np.isfinite(v).any():
            a1.plot(x, v, label=label, **style)
    a1.invert_yaxis()
    a1.set_xlabel("x [m]")
    a1.set_ylabel("depth [m]")
    a1.set_title(f"{title} seabed and path")
    a1.legend(loc="best", fontsize="small")
    a1.grid(True)
    for name, style, label in (("alt_true", dict(color="k", lw=1.2), "true altitude"),
                               ("alt_hat", dict(color="tab:orange", lw=1.0),
                                "estimated altitude")):
        v = col(name)
        if np.isfinite(v).any():
            a2.plot(t, v, label=label, **style)
    if alt_set is not None:
        a2.axhline(alt_set, color="tab:green", ls=":", label=f"set-point {alt_set:g} m")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("altitude [m]")
    a2.legend(loc="best", fontsize="small")
    a2.grid(True)
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return file


def _load_json(p: FsPath) -> dict:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return {}


#: a child must say it is ready (its ready file) within this many wall seconds while it is
#: alive (imports take seconds in the User-Mode Linux guest); a dead child fails at once
STARTUP_S = 120.0


def _wait_ready(child: Child, path: FsPath, what: str) -> None:
    """The start-up handshake: wait for ``path`` while the child is alive."""
    deadline = time.monotonic() + STARTUP_S
    while not path.exists():
        if child.poll() is not None:
            raise SilError(child.describe_exit())
        if time.monotonic() > deadline:
            raise SilError(f"{child.name} did not {what} within {STARTUP_S:g} s")
        time.sleep(0.01)


def _say(a, text: str) -> None:
    if not a.quiet:
        print(f"auv-sil: {text}", file=sys.stderr, flush=True)


class Progress:
    """``t = 12.3 / 60 s, x41 real time`` on one terminal line, from the autopilot's progress
    file (nothing when stderr is not a terminal)."""

    def __init__(self, a, path: FsPath, duration: float) -> None:
        self.on = not a.quiet and sys.stderr.isatty()
        self.path, self.duration = path, duration
        self.next = 0.0
        self.shown = False

    def update(self) -> None:
        now = time.monotonic()
        if not self.on or now < self.next:
            return
        self.next = now + 0.5
        p = _load_json(self.path)
        if "t" in p and p.get("wall"):
            sys.stderr.write(f"\r  t = {p['t']:.1f} / {self.duration:g} s simulated, "
                             f"x{p['t'] / p['wall']:.1f} real time  ")
            sys.stderr.flush()
            self.shown = True

    def end(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def autopilot_argv(a: argparse.Namespace, scen_file: FsPath, out: FsPath,
                   faults: bool) -> list[str]:
    """auv-autopilot's command line (through the fault harness's launcher if ``faults``)."""
    mod = "sim_plant.harness.autopilot_node" if faults else "autopilot.runtime.main"
    argv = [sys.executable, "-m", mod, f"--scenario={scen_file}", f"--clock={a.clock}",
            f"--plant-port={a.plant_port}", f"--gcs-port={a.gcs_port}",
            f"--gcs-bind={a.gcs_bind}",
            f"--timeout={a.timeout!r}", f"--sensor-timeout={a.sensor_timeout!r}",
            f"--telemetry-hz={a.telemetry_hz!r}", f"--out={out / 'autopilot'}",
            f"--ready-file={out / 'autopilot_ready.json'}",
            f"--progress-file={out / 'autopilot_progress.json'}", f"--core={a.core}"]
    if getattr(a, "tlog_epoch", None) is not None:  # one epoch for both tlogs (check_args)
        argv.append(f"--tlog-epoch={a.tlog_epoch}")
    if a.rt_priority:
        argv.append(f"--rt-priority={a.rt_priority}")
    argv += [f"--gcs-target={t}" for t in a.gcs_target]
    if not a.no_arm:
        argv.append("--arm")
    if a.signing_key:
        argv.append(f"--signing-key={os.path.abspath(a.signing_key)}")
    if getattr(a, "gcs_require_signing", False):
        argv.append("--gcs-require-signing")
    if a.plant_signing_key:
        argv.append(f"--plant-signing-key={os.path.abspath(a.plant_signing_key)}")
    if a.can_key:
        argv.append(f"--can-key={os.path.abspath(a.can_key)}")
    return argv + _can_argv(a)


def pil_argv(a: argparse.Namespace, scen_file: FsPath, out: FsPath) -> list[str]:
    """The firmware bridge's command line (``--autopilot pil``: :mod:`sim_plant.pil`), the
    same ready, progress and output files as auv-autopilot's."""
    argv = [sys.executable, "-m", "sim_plant.pil", f"--scenario={scen_file}",
            f"--plant-port={a.plant_port}", f"--timeout={a.timeout!r}",
            f"--out={out / 'autopilot'}", f"--ready-file={out / 'autopilot_ready.json'}",
            f"--progress-file={out / 'autopilot_progress.json'}"]
    if getattr(a, "tlog_epoch", None) is not None:
        argv.append(f"--tlog-epoch={a.tlog_epoch}")
    return argv


def check_pil_args(a: argparse.Namespace, scen: Scenario) -> None:
    """``--autopilot pil`` flies what the firmware has (:mod:`sim_plant.pil`): lockstep, the
    parameter table's defaults, no CAN servo, no signing, no ground station, no fault
    injection. Raises UsageError with one line naming what is not in the firmware."""
    from .pil import check_pil_params

    if a.clock != "lockstep":
        raise UsageError("--autopilot pil flies lockstep only (--clock lockstep)")
    opts = {"signing_key": "--signing-key", "plant_signing_key": "--plant-signing-key",
            "gcs_require_signing": "--gcs-require-signing", "can_key": "--can-key", "gcs_target": "--gcs-target", "no_arm": "--no-arm",
            "kill": "--kill", "servo_fault": "--servo-fault", "nan_window": "--nan-window",
            "sensor_freeze": "--sensor-freeze", "rt_priority": "--rt-priority"}
    opts.update({n: "--" + n.replace("_", "-") for n in UDP_OPTS + CAN_OPTS})
    given = [flag for name, flag in opts.items() if getattr(a, name, None)]
    if given:
        raise UsageError(f"--autopilot pil: the firmware has no {', '.join(given)} (not in "
                         "the firmware: see firmware_c/targets/mps2-an386/README.md)")
    try:
        check_pil_params(scen)
    except ValueError as exc:
        raise UsageError(f"--autopilot pil: {exc}") from None


def plant_argv(a: argparse.Namespace, scen_file: FsPath, out: FsPath, plant_port: int) -> list[str]:
    """auv-plant's command line (without the fault options: ``pl_extra`` of :func:`run_sil`)."""
    argv = [sys.executable, "-m", "sim_plant.plant_node", f"--scenario={scen_file}",
            f"--clock={a.clock}", f"--autopilot=127.0.0.1:{plant_port}",
            f"--speed={a.speed!r}", f"--timeout={a.timeout!r}", f"--out={out / 'plant'}",
            *_can_argv(a)]
    if a.plant_signing_key:
        argv.append(f"--signing-key={os.path.abspath(a.plant_signing_key)}")
    if getattr(a, "tlog_epoch", None) is not None:  # the autopilot's epoch (check_args)
        argv.append(f"--tlog-epoch={a.tlog_epoch}")
    return argv


def servo_argv(a: argparse.Namespace, scen: Scenario, out: FsPath) -> list[str]:
    """auv-servo's command line (with ``--servo``): the vehicle's fin lag and limit, the
    scenario's slew limit. Raises VehicleError."""
    h = 1.0 / scen.rate_hz()
    veh = scen.load_vehicle()
    sv_dir = out / "servo"
    argv = [sys.executable, "-m", "sim_plant.servo_node", f"--clock={a.clock}",
            f"--period={h!r}", f"--lambda={veh.lambda_s!r}",
            f"--limit={math.degrees(veh.fin_max_rad)!r}",
            f"--rate-limit={scen.fin_rate_limit_deg_s!r}", f"--timeout={a.servo_timeout!r}",
            f"--duration={scen.duration_s!r}", f"--stall-timeout={a.timeout!r}",
            f"--log={sv_dir / 'can.log'}", f"--summary={sv_dir / 'summary.json'}",
            f"--ready-file={sv_dir / 'ready.json'}", *_can_argv(a, "--")]
    argv += [f"--fault={f}" for f in a.servo_fault]
    if a.servo_report_faults:
        argv.append("--report-faults")
    if a.can_key:
        argv.append(f"--can-key={os.path.abspath(a.can_key)}")
    if a.clock == "lockstep" and getattr(a, "tlog_epoch", None) is not None:
        argv.append(f"--tlog-epoch={a.tlog_epoch}")  # the CAN log's stamps: the tlogs' epoch
    if scen.servo_protocol == "dronecan":  # the servo's ids and command type: the autopilot's
        from autopilot.params import Params  # parameters (a real servo is configured to match)

        p = Params(scen.core_params())
        argv += ["--protocol=dronecan", f"--node-id={int(p.dc_srv_node_id)}",
                 f"--actuator-id={int(p.dc_act_id)}",
                 f"--command-type={'unitless' if int(p.dc_cmd_type) == 0 else 'position'}",
                 f"--unitless-deg={float(p.dc_cmd_scale_deg)!r}"]
    return argv


def run_sil(a: argparse.Namespace, scen: Scenario, spec) -> tuple[int, dict]:
    """Start the children, watch them to the end of the run, stop them. The output folder is
    made and locked by :func:`lock_out` before. Returns (status: 0 done, 1 a child died,
    stalled or could not start, or a file could not be written; info for the summary, with
    ``children``: each child's exit). Raises nothing but KeyboardInterrupt-like BaseExceptions."""
    out = FsPath(a.out)
    ready = out / "ports.json"
    progress_file = out / "autopilot_progress.json"
    dur = scen.duration_s
    udp_faults = any(getattr(a, n) for n in UDP_OPTS)
    can_faults = bool(scen.servo) and any(getattr(a, n) for n in CAN_OPTS)
    kills = [parse_kill(k) for k in a.kill]
    pl_extra = []
    resend = a.resend if a.resend is not None else (0.002 if udp_faults else None)
    if resend is not None:
        pl_extra.append(f"--resend={resend!r}")
    if can_faults:  # a dropped command gets no status: do not wait 0.5 s for it
        pl_extra.append("--servo-wait=0.02")
    state_file = out / "plant_state.bin"
    if kills:
        pl_extra.append(f"--state-file={state_file}")
        if kills[0]["at_s"] is not None:
            pl_extra.append(f"--kill-at={kills[0]['at_s']!r}")
    children: list[Child] = []
    dead: list[Child] = []  # plants killed by the fault injection
    kill_log: list[dict] = []
    t0 = time.monotonic()
    status, reason = 0, "done"
    ports: dict = {}
    progress = None
    try:
        for f in (ready, out / "log.csv", out / "summary.json", progress_file,
                  out / "autopilot_ready.json"):
            f.unlink(missing_ok=True)
        if kills:
            state_file.unlink(missing_ok=True)
        # the scenario goes to every child as one file, not re-encoded into argv
        scen_file = scen.save(out / "scenario.toml")
        ap_argv = (pil_argv(a, scen_file, out) if a.autopilot == "pil"
                   else autopilot_argv(a, scen_file, out, udp_faults or can_faults))
        if scen.servo:  # the fin servo on CAN, first, so it listens before the first command
            sv_dir = out / "servo"
            sv_dir.mkdir(exist_ok=True)
            (sv_dir / "ready.json").unlink(missing_ok=True)
            sv = Child("auv-servo", servo_argv(a, scen, out), out / "servo.log")
            children.append(sv)
            _say(a, f"started auv-servo (pid {sv.pid}) on CAN")
            _wait_ready(sv, sv_dir / "ready.json", "come up on the bus")
            _say(a, "auv-servo ready")
        ap_name = "auv-pil" if a.autopilot == "pil" else "auv-autopilot"
        ap = Child(ap_name, ap_argv, out / "autopilot.log")
        children.append(ap)
        _say(a, f"started {ap_name} (pid {ap.pid})" + (
            ": the firmware in QEMU mps2-an386" if a.autopilot == "pil" else ""))
        _wait_ready(ap, out / "autopilot_ready.json",
                    "boot the firmware" if a.autopilot == "pil" else "bind its ports")
        ports = _load_json(out / "autopilot_ready.json")
        if a.autopilot == "pil":
            _say(a, f"firmware up (QEMU pid {ports.get('qemu_pid')}): plant UDP port "
                    f"{ports.get('plant_port')} bridged to its UART")
        else:
            gcs_host = "127.0.0.1" if a.gcs_bind == "0.0.0.0" else a.gcs_bind
            other = (f", or udpout:<this host's address>:{ports.get('gcs_port')}"
                     if a.gcs_bind == "0.0.0.0" else "")
            _say(a, f"auv-autopilot ready: plant UDP port {ports.get('plant_port')}, GCS UDP "
                    f"port {ports.get('gcs_port')}, GCS listening on {a.gcs_bind}:"
                    f"{ports.get('gcs_port')} (a GCS can connect: udpout:{gcs_host}:"
                    f"{ports.get('gcs_port')}{other})")
        pl_argv = plant_argv(a, scen_file, out, ports["plant_port"])
        pl = Child("auv-plant", pl_argv + pl_extra, out / "plant.log")
        children.append(pl)
        _say(a, f"started auv-plant (pid {pl.pid}): {dur:g} s of simulated time, {a.clock}")
        progress = Progress(a, progress_file, dur)
        ports.update({"autopilot_pid": ap.pid, "plant_pid": pl.pid, "sil_pid": os.getpid()})
        ready.write_text(json.dumps(ports) + "\n")
        if a.wall_timeout is not None:
            wall_limit = a.wall_timeout
        else:
            pace = dur / a.speed if a.speed > 0 else 0.0
            real = dur if a.clock == "realtime" else 0.0
            wall_limit = STARTUP_S + 2.0 * max(pace, real) + dur
            if a.autopilot == "pil":  # QEMU's UART: about x0.3 real time (docs/pil.md)
                wall_limit = STARTUP_S + 2.0 * max(pace, real) + 10.0 * dur
        finished_at = {}
        restart_at = None
        pl_t0 = time.monotonic()
        while True:
            now = time.monotonic()
            if kills and kills[0]["at_wall_s"] is not None and now - pl_t0 >= kills[0]["at_wall_s"]:
                if pl.poll() is None:
                    os.killpg(pl.pid, signal.SIGKILL)
                    pl.proc.wait(5)
            for c in list(children):
                rc = c.poll()
                if rc is not None and c.name not in finished_at:
                    if c is pl and kills and rc == -signal.SIGKILL:  # the injected kill
                        k = kills.pop(0)
                        kill_log.append(dict(k, wall_s=round(now - t0, 3)))
                        children.remove(c)
                        dead.append(c)
                        if k["restart_after_s"] is not None:
                            restart_at = (now + k["restart_after_s"], k["restart_after_s"])
                        continue
                    finished_at[c.name] = now
                    if rc != 0:
                        raise SilError(c.describe_exit())
            if restart_at is not None and now >= restart_at[0]:
                # the restarted plant resumes the state it saved at the step of the kill, at
                # that time + the downtime (time keeps increasing for the autopilot)
                from .plant_node import read_state

                kc, _ = read_state(str(state_file))
                h = 1.0 / scen.rate_hz()
                n_r = len(kill_log)
                argv_r = [x for x in pl_argv + pl_extra if not x.startswith(("--out=",
                                                                             "--kill-at="))]
                argv_r += [f"--out={out / f'plant_r{n_r}'}", f"--resume={state_file}",
                           f"--start-at={kc * h + restart_at[1]!r}"]
                if kills and kills[0]["at_s"] is not None:
                    argv_r.append(f"--kill-at={kills[0]['at_s']!r}")
                pl = Child(f"auv-plant (restart {n_r})", argv_r, out / f"plant_r{n_r}.log")
                children.append(pl)
                pl_t0 = time.monotonic()
                kill_log[-1]["restarted_at_sim_s"] = kc * h + restart_at[1]
                restart_at = None
                ports[f"plant_r{n_r}_pid"] = pl.pid
                ready.write_text(json.dumps(ports) + "\n")
                continue
            if len(finished_at) == len(children) and restart_at is None:
                break
            if finished_at and now - min(finished_at.values()) > a.timeout + 3.0:
                alive = [c.name for c in children if c.poll() is None]
                raise SilError(f"{', '.join(alive)} did not finish {a.timeout + 3.0:g} s after "
                               "its peer did (stalled)")
            if now - t0 > wall_limit:
                raise SilError(f"run did not finish within {wall_limit:g} wall seconds")
            progress.update()
            time.sleep(0.01)
    except SilError as exc:
        status, reason = 1, str(exc)
    except Stop as exc:
        status, reason = 1, f"auv-sil stopped by {exc}"
    except OSError as exc:  # a file of the run (full disk, ...) or a child that cannot start
        status, reason = 1, f"{exc.filename or 'auv-sil'}: {exc.strerror or exc}"
    finally:
        if progress is not None:
            progress.end()
        for c in reversed(children + dead):
            c.stop()
    wall = time.monotonic() - t0
    info = {"ok": status == 0, "reason": reason, "wall_s": wall, "clock": a.clock,
            "autopilot": a.autopilot,
            "tlog_epoch_s": a.tlog_epoch if a.clock == "lockstep" else None,
            "ports": ports, "children": {c.name: c.describe_exit() for c in children + dead}}
    if a.kill:
        info["kills"] = kill_log
    return status, info


def collect(a, sc, info: dict) -> tuple[dict | None, np.ndarray]:
    """The run's summary and merged rows from the children's outputs (nothing is written).
    (None, empty) when the children left no usable logs (``info["logs"]`` says why)."""
    out = FsPath(a.out)
    ap_sum = _load_json(out / "autopilot" / "summary.json")
    pl_dirs = [out / "plant"] + sorted((d for d in out.glob("plant_r*") if d.is_dir()),
                                     key=lambda d: int(d.name[7:]))
    pl_dirs = [d for d in pl_dirs if (d / "plant.csv").exists()]
    pl_sum = _load_json((pl_dirs[-1] if pl_dirs else out / "plant") / "plant_summary.json")
    apc = out / "autopilot" / "log.csv"
    empty = np.empty((0, len(LOG_COLUMNS)))
    if not (apc.exists() and pl_dirs):
        info["logs"] = "the children wrote no logs"
        return None, empty
    pp = Params(dict(sc.params))
    online = bool(pp.sb_enable)
    depth = sc.seabed.depth if sc.seabed is not None else None
    try:
        if a.kill:
            rows = merge_logs(apc, [d / "plant.csv" for d in pl_dirs], keep_unmatched=True,
                              path=sc.path, online_path=online, seabed=depth)
        else:
            rows = merge_logs(apc, pl_dirs[0] / "plant.csv", path=sc.path, online_path=online,
                              seabed=depth)
    except (OSError, ValueError, SilError) as exc:  # a log cut short (a full disk, a kill)
        info["logs"] = f"the children's logs cannot be merged: {exc}"
        return None, empty
    h = 1.0 / pp.ctrl_rate_hz
    if len(rows):
        summ = summarise(rows, h, fin_limit_deg=pp.fin_dc_max_deg)
    else:
        summ = {"steps": 0}
    for k in ("rejected_inputs", "nonfinite_updates"):
        if k in ap_sum:
            summ[k] = ap_sum[k]
    sim_s = len(rows) * h
    info["rtf"] = sim_s / info["wall_s"] if info["wall_s"] > 0 else None
    ap_link, pl_link = ap_sum.get("link", {}), pl_sum.get("link", {})
    summ["sil"] = info
    summ["link"] = {"autopilot": ap_link, "plant": pl_link}
    summ["bad_input"] = {
        "autopilot_plant_port": ap_link.get("plant", {}).get("bad", {}),
        "autopilot_gcs_port": ap_link.get("gcs", {}).get("bad", {}),
        "plant_port": pl_link.get("bad", {}),
        "total": sum(ap_link.get(p, {}).get("bad_total", 0) for p in ("plant", "gcs"))
        + pl_link.get("bad_total", 0),
    }
    summ["runtime"] = ap_sum.get("runtime", {})
    summ["timing_us_per_step"] = {"autopilot": ap_sum.get("timing_us_per_step", {}),
                                  "plant": pl_sum.get("timing_us_per_step", {})}
    if "realtime" in ap_sum:
        summ["realtime"] = ap_sum["realtime"]
    if "tick_lateness_us" in pl_sum:
        summ["plant_tick_lateness_us"] = pl_sum["tick_lateness_us"]
    summ["events"] = ap_sum.get("events", [])
    summ["failsafe"] = ap_sum.get("failsafe", {})
    summ["logging"] = _logging_of(out, ap_sum, pl_sum)
    if "param_changes" in ap_sum:  # every run-time parameter change, accepted or refused
        summ["param_changes"] = ap_sum["param_changes"]
        summ["param_changes_total"] = ap_sum.get("param_changes_total", {})
    if ap_sum.get("autopilot") == "pil":  # the firmware's own figures (sim_plant.pil)
        summ["firmware"] = ap_sum.get("firmware", {})
        summ["bridge"] = ap_sum.get("bridge", {})
    ap_faults = _load_json(out / "autopilot" / "faults.json")  # the harness's wrappers
    if ap_faults or "faults" in pl_sum:
        summ["faults"] = {"autopilot": ap_faults or None, "plant": pl_sum.get("faults")}
    if sc.servo is not None:
        summ["servo"] = {"autopilot_link": ap_sum.get("servo", {}),
                         "plant_link": pl_sum.get("servo", {}),
                         "node": _load_json(out / "servo" / "summary.json")}
    if sc.seabed is not None or online:
        summ.update(_bottom(rows, h, pp, ap_sum, pl_sum))
    summ["failsafe_summary"] = failsafe_line(summ)
    return summ, rows


def _logging_of(out: FsPath, ap_sum: dict, pl_sum: dict) -> dict:
    """``logging`` of the run's summary (issue #22 item 7): what the autopilot's files dropped on
    a full disk (its summary's ``logging.dropped``, per file), the rows its loop made
    (``autopilot_rows_flown``), the steps the plant flew, and whether the autopilot's
    summary.json could be written at all."""
    ap = ap_sum.get("logging") or {}
    return {"autopilot": ap.get("dropped", {}), "autopilot_rows_flown": ap.get("rows_flown"),
            "plant_steps": pl_sum.get("steps"),
            "autopilot_summary_written": (out / "autopilot" / "summary.json").exists()}


def logging_line(summ: dict) -> str | None:
    """``logging: the autopilot's disk was full: log.csv stopped after 74 of 400 rows (File too
    large (EFBIG)), ...; the plant flew 400 steps`` or None when nothing was dropped."""
    lg = summ.get("logging") or {}
    parts = []
    for name, d in sorted((lg.get("autopilot") or {}).items()):
        unit = next((k[8:] for k in d if k.startswith("written_")), "records")
        parts.append(f"{name} stopped after {d.get('written_' + unit)} {unit}, "
                     f"{d.get('dropped_' + unit)} dropped ({d.get('error')})")
    if not lg.get("autopilot_summary_written", True):
        parts.append("its summary.json could not be written (see autopilot.log)")
    if not parts:
        return None
    return (f"logging: the autopilot's disk was full: {'; '.join(parts)}; the autopilot made "
            f"{lg.get('autopilot_rows_flown', '?')} rows, the plant flew "
            f"{lg.get('plant_steps', '?')} steps")


def _bottom(rows: np.ndarray, h: float, pp: Params, ap_sum: dict, pl_sum: dict) -> dict:
    """The bottom figures of the merged log (:func:`autopilot.record.bottom_summary`, on the
    true altitude): the estimator's counters and the mode's events from the autopilot's
    summary, the collision from the plant's (with the in-process loop's event text)."""
    from types import SimpleNamespace

    from autopilot.record import bottom_summary
    from autopilot.seabed import N_REJECT, REJECT

    rej = [0] * N_REJECT
    for name, n in (ap_sum.get("outliers_rejected") or {}).items():
        if name in REJECT:
            rej[REJECT[name]] = int(n)
    sb = SimpleNamespace(rejected=tuple(rej), accepted=int(ap_sum.get("readings_accepted", 0)))
    events = list(ap_sum.get("bottom_events", []))
    col = pl_sum.get("collision")
    t_col = None
    if col:
        t_col = float(col["t_s"])
        events.append(f"COLLISION at t={t_col:.3f}s: x = {col['x_m']:.2f} m, z = "
                      f"{col['z_m']:.2f} m, seabed {col['seabed_m']:.2f} m")
    out = bottom_summary(rows, h, pp, sb, events, t_col)
    out["range_readings"] = {"sent_by_plant": pl_sum.get("link", {}).get("distance_sensor_sent"),
                             "autopilot": ap_sum.get("link", {}).get("plant", {}).get("ranges")}
    return out


def write_run(a, sc, summ: dict | None, rows: np.ndarray, info: dict) -> list[FsPath]:
    """``log.csv``, ``summary.json`` (each written to a temporary file, then renamed: a full disk
    never leaves a truncated or empty file in their place), then the plots. Without a summary
    (no usable logs) ``summary.json`` has only ``{"sil": info}``. Returns the plot files.
    Raises OSError (a full disk, ...): what was written before stays."""
    out = FsPath(a.out)
    if summ is None:
        write_summary(out / "summary.json", {"sil": info})
        return []
    log_csv = out / "log.csv"  # removed at the start of the run (run_sil)
    try:
        write_outputs(RunResult(sc, LOG_COLUMNS, rows, summ), out)
    except OSError as exc:  # log.csv first, then summary.json (closed_loop.write_outputs)
        try:  # a merged log cut short by the full disk is no log: no .tmp is left
            (out / "log.csv.tmp").unlink(missing_ok=True)
        except OSError:
            pass
        failed = summ_file = out / "summary.json"
        if not log_csv.exists():  # the log failed: the summary alone, if it can be written
            failed = log_csv
            try:
                write_summary(summ_file, dict(summ, outputs_error=f"{log_csv}: {exc}"))
            except OSError:
                pass
        raise OSError(exc.errno, exc.strerror, str(exc.filename or failed)) from None
    if not a.no_plots and len(rows):
        try:
            alt = Params(dict(sc.params)).sb_alt_m if "altitude_error_rms_m" in summ else None
            return plot_run(rows, out, sc.path, title=f"{sc.controller} SIL:", alt_set=alt)
        except ImportError:  # a flight-only install (no sim extra): the run goes on
            print(f"auv-sil: {PLOTS_NEED_SIM}", file=sys.stderr)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(exc.filename or out / "*.png")) from None
    return []


def param_changes_text(summ: dict, show: int = 8) -> str:
    """``parameter changes: 1 accepted, 6 refused: FS_PITCH_DEG 45 -> 30 at 0.000 s from
    127.0.0.1:40000 sys 255 comp 190; ...`` (the first ``show`` of them), or "" when the run had
    none (or its autopilot does not record them)."""
    tot = summ.get("param_changes_total")
    if not tot or not (tot.get("accepted") or tot.get("refused")):
        return ""
    items = []
    for c in summ.get("param_changes", [])[:show]:
        verdict = "" if c.get("accepted") else " REFUSED"
        new = c.get("new")
        new = f"{new:g}" if isinstance(new, (int, float)) else str(new)
        items.append(f"{c.get('name')} {c.get('old', math.nan):g} -> {new}{verdict} at "
                     f"{c.get('t', math.nan):.3f} s from {c.get('source')}")
    more = len(summ.get("param_changes", [])) - show
    tail = f"; ... {more} more in summary.json" if more > 0 else ""
    return (f"parameter changes: {tot.get('accepted', 0)} accepted, {tot.get('refused', 0)} "
            f"refused: " + "; ".join(items) + tail)


def _print_summary(a, sc, summ: dict, files, info) -> None:
    settle = settle_text(summ)
    bad = summ["bad_input"]
    il = "PIL" if info.get("autopilot") == "pil" else "SIL"
    if summ.get("steps"):
        line = (
            f"{sc.controller} {il} ({info['clock']}): {summ['steps']} steps at "
            f"{summ['rate_hz']:g} Hz in {info['wall_s']:.2f} s wall (x{info.get('rtf') or 0:.1f} "
            f"real time), settle {settle}, max |delta_c| {summ['max_abs_delta_c_deg']:.4g} deg, "
            f"IAE(z_e) {summ['iae_z_e']:.3f} m s, final z_e {summ['final_z_e']:.2e} m, bad input "
            f"{bad['total']} -> {a.out}"
        )
    else:
        line = (f"{sc.controller} {il} ({info['clock']}): 0 steps in {info['wall_s']:.2f} s wall, "
                f"bad input {bad['total']} -> {a.out}")
    print(line)
    print(summ["failsafe_summary"])  # even with --quiet: the run's failsafe events, or none
    ll = logging_line(summ)
    if ll:
        print(ll)  # even with --quiet: the run's log is not whole
    bt = bottom_text(summ)
    if bt:
        print(bt)  # even with --quiet: collisions are the run's outcome
    pt = param_changes_text(summ)
    if pt:
        print(pt)  # even with --quiet: a parameter changed in flight is the run's story too
    if a.quiet:
        return
    rr = summ.get("range_readings")
    if rr is not None:
        ar = rr.get("autopilot") or {}
        refused = {k: v for k, v in ar.items() if v and k not in ("received", "used",
                                                                    "superseded")}
        print(f"  range readings: {rr.get('sent_by_plant')} DISTANCE_SENSOR sent by the plant, "
              f"{ar.get('received', 0)} received and {ar.get('used', 0)} used by the autopilot, "
              f"refused or dropped {refused or 'none'}")
    fw = summ.get("firmware")
    if fw is not None:
        c = fw.get("counters", {})
        mean = fw.get("step_ticks_mean")
        print(f"  firmware (QEMU mps2-an386): {c.get('RX_SAMPLE', 0)} samples stepped, "
              f"repeats {c.get('RX_REPEAT', 0)}, watchdog trips {c.get('WDG_TRIPS', 0)}, "
              f"stack high-water {fw.get('stack_max_bytes')} B, auv_step "
              f"{'?' if mean is None else f'{mean:.0f}'} SysTick ticks mean, max "
              f"{fw.get('step_ticks_max')} (QEMU on host time: not the target's; its "
              "instructions: tools/bench_pil.py)")
    rt = summ.get("runtime", {})
    fs = summ.get("failsafe", {})
    print(f"  autopilot: {rt.get('exit_reason', '?')}; sensor-loss failsafes "
          f"{rt.get('failsafe_events', 0)}, supervisor events {len(fs.get('events', []))}"
          f"{' ' + str(fs['events'][:3]) if fs.get('events') else ''}, armed at end "
          f"{rt.get('armed_at_end')}")
    fm = summ.get("fin") or {}
    if fm.get("cmd_reversals_per_s") is not None:
        print(f"  fin after the approach (from {fm['from_s']:.2f} s): "
              f"{fm['cmd_reversals_per_s']:.1f} command reversals/s, command travel "
              f"{fm['cmd_travel_deg_s']:.0f} deg/s, fin travel {fm['fin_travel_deg_s']:.0f} "
              f"deg/s, peak fin rate {fm['peak_fin_rate_deg_s']:.0f} deg/s, at the limit "
              f"{100 * fm['cmd_at_limit_share']:.0f} % of the time")
    if "servo" in summ:
        sv = summ["servo"]["autopilot_link"]
        print(f"  CAN servo: {sv.get('sent', 0)} commands sent, {sv.get('rx_ok', 0)} frames "
              f"accepted, {sum(v for k, v in sv.items() if k.startswith('rx_') and k not in ('rx_ok', 'rx_lost'))}"
              " refused; logs autopilot/can.log, servo/can.log")
    for port, counts in (("autopilot plant port", bad["autopilot_plant_port"]),
                         ("autopilot GCS port", bad["autopilot_gcs_port"]),
                         ("plant port", bad["plant_port"])):
        nz = {k: v for k, v in counts.items() if v}
        print(f"  bad input on {port}: {nz or 'none'}")
    tm = summ.get("timing_us_per_step", {})
    if tm.get("plant"):
        print("  per step [us]: plant " + ", ".join(f"{k} {v:.1f}" for k, v in tm["plant"].items())
              + "; autopilot " + ", ".join(f"{k} {v:.1f}" for k, v in tm["autopilot"].items()))
    if "realtime" in summ:
        r = summ["realtime"]
        print(f"  real-time loop: {r['ticks']} ticks, overruns {r['overruns']}, wake lateness "
              f"p50/p99/max {r['wake_lateness_us'].get('p50', 0):.0f}/"
              f"{r['wake_lateness_us'].get('p99', 0):.0f}/{r['wake_lateness_us'].get('max', 0):.0f}"
              " us")
    if files:
        print("  plots: " + ", ".join(f.name for f in files))


def _readable_file(path: str, opt: str) -> None:
    """Raises UsageError unless ``path`` is a file auv-sil can open for reading."""
    p = FsPath(path)
    if p.is_dir():
        raise UsageError(f"{opt} {path}: is a folder, not a key file")
    try:
        with open(p, "rb") as f:
            f.read(1)
    except OSError as exc:
        raise UsageError(f"{opt} {path}: cannot read it: {exc.strerror or exc}") from None


def _registry() -> FsPath:
    """The folder where running runs list their output folders (one file per run; per user)."""
    import tempfile

    return FsPath(tempfile.gettempdir()) / f"auv-sil-runs-{os.getuid()}"


def _holder(lock: FsPath) -> str | None:
    """The pid in ``lock`` (a run's lock file) if a running run holds it, else None."""
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                return os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _running_runs() -> list[tuple[FsPath, str]]:
    """(output folder, pid) of every running run of this user (:func:`_registry`); entries of
    runs that have ended are removed."""
    runs = []
    try:
        entries = list(_registry().glob("*.run"))
    except OSError:
        return runs
    for e in entries:
        try:
            d = FsPath(e.read_text().strip())
        except OSError:
            continue
        pid = _holder(d / LOCK_NAME)
        if pid is None:
            try:  # the run ended (or died): its entry is stale
                e.unlink(missing_ok=True)
            except OSError:
                pass
            continue
        runs.append((d, pid))
    return runs


def _nested_in_use(out: FsPath) -> str | None:
    """Why ``out`` (resolved) cannot be used because it is inside or contains another running
    run's folder (None: it can). Its own folder (equal) is the flock's job."""
    for d in out.parents:  # a run's lock up the tree (any user's, any registry)
        pid = _holder(d / LOCK_NAME)
        if pid is not None:
            return f"{out} is inside {d}, which is in use by auv-sil pid {pid}"
    for d, pid in _running_runs():
        if out in d.parents:
            return f"{out} contains {d}, which is in use by auv-sil pid {pid}"
    return None


def _register(out: FsPath) -> FsPath | None:
    """List ``out`` as a running run's folder (best effort: None if the registry cannot be
    written; the lock up the tree still protects the folders inside it)."""
    import hashlib

    reg = _registry()
    try:
        reg.mkdir(mode=0o700, exist_ok=True)
        name = hashlib.sha1(str(out).encode()).hexdigest()
        tmp = reg / f"{name}.{os.getpid()}.tmp"
        tmp.write_text(f"{out}\n")
        entry = reg / f"{name}.run"
        os.replace(tmp, entry)
        return entry
    except OSError:
        return None


def lock_out(out: str | FsPath) -> int:
    """Check, make and lock the output folder for this run: ``fcntl.flock`` (exclusive, not
    waiting) on ``out/.auv-sil.lock``, which then holds this process's pid; the folder is
    listed in the user's registry of running runs (:func:`_registry`) for as long. Returns the
    lock's file descriptor: the lock lasts while it is open (it is not inherited by the
    children, and the kernel drops it when auv-sil dies). Raises UsageError: ``out`` is empty,
    the source tree or in one of its packages (:func:`autopilot.runtime.recorder.
    check_not_source`), not a folder, cannot be made or written (a read-only folder, /proc, a
    full disk), or in use: ``DIR is in use by auv-sil pid N`` (another run holds it), or it is
    inside or contains a folder another running run holds (nothing is made then)."""
    try:
        real = check_not_source(out, "--out", extra=(FsPath(__file__).resolve().parent,))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = FsPath(out)
    why = _nested_in_use(real)
    if why:
        raise UsageError(why)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot make the folder: {exc.strerror or exc}") from None
    try:
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write in the folder: {exc.strerror or exc}") \
            from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        pid = ""
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            for _ in range(50):  # the holder writes its pid just after locking
                pid = os.pread(fd, 32, 0).decode(errors="replace").strip()
                if pid:
                    break
                time.sleep(0.01)
        os.close(fd)
        if pid or exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            raise UsageError(f"{out} is in use by auv-sil pid {pid or '?'}") from None
        raise UsageError(f"--out {out}: cannot lock the folder: {exc.strerror or exc}") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError as exc:
        os.close(fd)
        raise UsageError(f"--out {out}: cannot write in the folder: {exc.strerror or exc}") \
            from None
    entry = _register(real)
    why = _nested_in_use(real)  # again, now listed: two runs starting at once, nested
    if why:
        if entry is not None:
            entry.unlink(missing_ok=True)
        os.close(fd)
        raise UsageError(why)
    return fd


def check_args(a: argparse.Namespace, argv: Sequence[str]) -> tuple[Scenario, object]:
    """The run's scenario and in-process spec from the command line, every option checked.
    Raises UsageError, ScenarioError (a ValueError), ParamError, VehicleError, PlantError,
    ValueError, OSError."""
    apply_scenario_file(a, argv)  # the file's [faults] table onto the fault options
    scen = scenario_from_args(a)
    scen = scen.replace(faults=faults_table(a))
    if not scen.duration_s > 0:  # the scenario refused nan, inf, < one period and > a day
        raise UsageError(f"--duration must be at least one control period "
                         f"({1.0 / scen.rate_hz():g} s) and at most {MAX_DURATION_S:g} s, got "
                         f"{scen.duration_s:g}")
    sc = spec_from_scenario(scen)
    for name in ("timeout", "sensor_timeout", "telemetry_hz"):
        v = getattr(a, name)
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be positive")
    if not (math.isfinite(a.speed) and a.speed >= 0):
        raise UsageError("--speed must be >= 0")
    a.tlog_epoch = resolve_epoch(a.tlog_epoch)  # one epoch for both children's tlogs
    if a.wall_timeout is not None and not (math.isfinite(a.wall_timeout) and a.wall_timeout > 0):
        raise UsageError(f"--wall-timeout must be positive [s], got {a.wall_timeout}")
    for opt in ("signing_key", "plant_signing_key", "can_key"):
        if getattr(a, opt):
            _readable_file(getattr(a, opt), f"--{opt.replace('_', '-')}")
    if a.gcs_require_signing and not a.signing_key:
        raise UsageError("--gcs-require-signing needs --signing-key FILE")
    udp_config_from_args(a)
    can_config_from_args(a)
    for w in (a.nan_window, a.sensor_freeze if a.sensor_freeze and "," in a.sensor_freeze
              else None):
        if w:
            parse_window(w)
    kills = [parse_kill(k) for k in a.kill]
    if len(kills) > 1 and any(k["at_s"] is None for k in kills):
        raise UsageError("kill: several kills need simulated times (at_s)")
    for k in kills:
        if k["restart_after_s"] is not None and k["restart_after_s"] <= a.sensor_timeout:
            raise UsageError("kill: restart_after_s must exceed --sensor-timeout (the "
                             "autopilot takes a new plant only after its sensor failsafe)")
    if a.autopilot == "pil":
        check_pil_args(a, scen)
    return scen, sc


def main(argv: Sequence[str] | None = None) -> int:
    """auv-sil. Exit status: 0 the run completed (its summary printed, failsafe events
    included); 1 a child died or stalled, the run was stopped, or its outputs could not be
    written (a full disk: one line names the file, the children's exits are printed anyway);
    2 bad input (an option, the scenario or vehicle file, the ``--out`` folder, a key file) or
    the ``--out`` folder is in use by another auv-sil."""
    from autopilot.runtime.safe_io import set_prog

    set_prog("auv-sil")
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    try:
        scen, sc = check_args(a, argv)
        if a.core == "c" and a.autopilot == "runtime":  # the child's C core, before it starts
            from autopilot.ccore import load

            load()  # CCoreUnavailable (an OSError): not built or stale, one line, exit 2
        warnings = scenario_warnings(scen)  # doubtful but flyable: one line each, below
        lock = lock_out(a.out)  # (an empty --out is refused, not taken as ".")
    except (UsageError, ParamError, VehicleError, PlantError, ValueError, OSError) as exc:
        print(f"auv-sil: error: {exc}", file=sys.stderr)
        return 2
    for w in warnings:
        print(f"auv-sil: warning: {w}", file=sys.stderr)
    try:
        return _run(a, scen, sc)
    finally:
        os.close(lock)


def _run(a: argparse.Namespace, scen: Scenario, sc) -> int:
    old = (signal.signal(signal.SIGTERM, _on_signal), signal.signal(signal.SIGINT, _on_signal))
    try:
        status, info = run_sil(a, scen, sc)
    finally:
        signal.signal(signal.SIGTERM, old[0])
        signal.signal(signal.SIGINT, old[1])
    if status != 0:  # first, so that nothing after can lose it
        print(f"auv-sil: error: {info['reason']}", file=sys.stderr, flush=True)
    summ, rows = collect(a, sc, info)
    try:
        files = write_run(a, sc, summ, rows, info)
    except OSError as exc:
        where = exc.filename or a.out
        print(f"auv-sil: error: cannot write the run's outputs: {where}: "
              f"{exc.strerror or exc} (exit 1; what was written before stays)", file=sys.stderr)
        print("auv-sil: children: " + "; ".join(info["children"].values()), file=sys.stderr)
        if summ is not None:
            _print_summary(a, sc, summ, [], info)
        return 1
    if status != 0:
        if summ is not None:
            print(summ["failsafe_summary"], file=sys.stderr)
            print(f"auv-sil: partial logs in {a.out}", file=sys.stderr)
        return status
    if summ is None:
        print(f"auv-sil: error: {info.get('logs', 'the children wrote no logs')}", file=sys.stderr)
        return 1
    _print_summary(a, sc, summ, files, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
