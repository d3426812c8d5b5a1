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
    servo_fault = ["stuck@14"]   # with --servo: auv-servo --fault (also --servo-fault);
                                 #   3-D: "rudder:jam=20@30" hits the rudder pair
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
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot.flight_config import MAX_DURATION_S
from autopilot.params import ParamError
from autopilot.runtime.recorder import check_not_source
from autopilot.runtime.tlog import resolve_epoch
from autopilot.vehicle import VehicleError

from ..models.plant import PlantError
from ..run_spec import UsageError, scenario_warnings, spec3_from_scenario, spec_from_scenario
from ..scenario import Scenario, add_scenario_args, scenario_from_args
from .harness.fault_table import apply_scenario_file
from .harness.faults import (
    CAN_OPTS,
    UDP_OPTS,
    add_link_fault_args,
    can_config_from_args,
    parse_window,
    udp_config_from_args,
)
from .sil_merge import collect, write_run
from .sil_summary import print_summary
from .sil_supervise import Stop, parse_kill, run_sil

__all__ = ["main", "build_parser", "lock_out", "LOCK_NAME", "check_args", "faults_table"]

#: The lock file auv-sil holds (fcntl.flock, exclusive) in its output folder for a whole run;
#: it contains the pid of the run that holds it.
LOCK_NAME = ".auv-sil.lock"


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auv-sil", description=__doc__.split("\n\n")[0])
    add_scenario_args(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--autopilot", choices=("runtime", "pil"), default="runtime",
                   help="runtime: auv-autopilot (Python); pil: the C core as firmware on an "
                        "emulated Cortex-M4F (QEMU mps2-an386, sim_plant.processes.pil)")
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


def check_pil_args(a: argparse.Namespace, scen: Scenario) -> None:
    """``--autopilot pil`` flies what the firmware has (:mod:`sim_plant.processes.pil`): lockstep, the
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
        real = check_not_source(out, "--out", extra=(FsPath(__file__).resolve().parents[1],))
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


def _check_3d_args(a: argparse.Namespace, scen: Scenario) -> None:
    """``--model 6dof``: what the 3-D SIL does not fly yet, and the two-pair servo's ids.
    Raises UsageError (one line)."""
    if scen.servo and scen.servo_protocol == "dronecan":
        from autopilot.params import Params

        p = Params(scen.core_params())
        if int(p.dc_act_id) == int(p.dc_act_id_r):
            raise UsageError(f"DC_ACT_ID and DC_ACT_ID_R are both {int(p.dc_act_id)}: the "
                             "elevator and the rudder pair need their own actuator ids")
    opts = {"kill": "--kill", "sensor_freeze": "--sensor-freeze"}
    given = [flag for name, flag in opts.items() if getattr(a, name, None)]
    if given:
        raise UsageError(f"--model 6dof: {', '.join(given)} not in the 3-D SIL yet")


def _check_servo_faults(a: argparse.Namespace, scen: Scenario) -> None:
    """The servo faults (``--servo-fault`` / ``[faults] servo_fault``: auv-servo ``--fault``,
    ``[PAIR:]KIND[=VALUE][@T]``) as auv-servo takes them: a rudder fault needs the 3-D vehicle's
    rudder pair. Raises UsageError (one line)."""
    from ..models.servo_model import parse_fault

    for f in a.servo_fault:
        try:
            fault = parse_fault(str(f))
        except ValueError as exc:
            raise UsageError(f"--servo-fault {f}: {exc}") from None
        if fault.pair == "rudder" and scen.model != "6dof":
            raise UsageError(f"--servo-fault {f}: a rudder fault needs the rudder pair "
                             "(--model 6dof)")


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
    if scen.model == "6dof":  # the 3-D autopilot against the 6-DOF plant (issue 24)
        _check_3d_args(a, scen)
        sc = spec3_from_scenario(scen)  # (--servo: both fin pairs on the CAN servo)
    else:
        sc = spec_from_scenario(scen)
    _check_servo_faults(a, scen)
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
        # doubtful but flyable: one line each, below (the 2-D seabed's checks)
        warnings = scenario_warnings(scen) if scen.model != "6dof" else []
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
            print_summary(a, sc, summ, [], info)
        return 1
    if status != 0:
        if summ is not None:
            print(summ["failsafe_summary"], file=sys.stderr)
            print(f"auv-sil: partial logs in {a.out}", file=sys.stderr)
        return status
    if summ is None:
        print(f"auv-sil: error: {info.get('logs', 'the children wrote no logs')}", file=sys.stderr)
        return 1
    print_summary(a, sc, summ, files, info)
    return 0


if __name__ == "__main__":
    sys.exit(main())
