"""auv-sil's process supervision: the children's command lines, starting them, watching them
to the end of the run (a child that dies or stalls stops the run; a killed plant is restarted
from its saved state), stopping them (:mod:`sim_plant.processes.sil` is the command)."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path as FsPath

from ..run_spec import UsageError
from ..scenario import Scenario
from .harness.faults import CAN_OPTS, UDP_OPTS

__all__ = ["SilError", "Stop", "parse_kill", "die_with_parent", "Child", "load_json",
           "autopilot_argv", "pil_argv", "plant_argv", "servo_argv", "run_sil", "STARTUP_S"]


class SilError(RuntimeError):
    """A child died, stalled or could not start."""


class Stop(Exception):
    pass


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


def _can_argv(a: argparse.Namespace, prefix: str = "--can-") -> list[str]:
    out = []
    if a.can_interface:
        out.append(f"{prefix}interface={a.can_interface}")
    if a.can_channel:
        out.append(f"{prefix}channel={a.can_channel}")
    return out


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


def load_json(p: FsPath) -> dict:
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
        p = load_json(self.path)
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
    mod = "sim_plant.processes.harness.autopilot_node" if faults else "autopilot.runtime.main"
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
    """The firmware bridge's command line (``--autopilot pil``: :mod:`sim_plant.processes.pil`), the
    same ready, progress and output files as auv-autopilot's."""
    argv = [sys.executable, "-m", "sim_plant.processes.pil", f"--scenario={scen_file}",
            f"--plant-port={a.plant_port}", f"--timeout={a.timeout!r}",
            f"--out={out / 'autopilot'}", f"--ready-file={out / 'autopilot_ready.json'}",
            f"--progress-file={out / 'autopilot_progress.json'}"]
    if getattr(a, "tlog_epoch", None) is not None:
        argv.append(f"--tlog-epoch={a.tlog_epoch}")
    return argv


def plant_argv(a: argparse.Namespace, scen_file: FsPath, out: FsPath, plant_port: int) -> list[str]:
    """auv-plant's command line (without the fault options: ``pl_extra`` of :func:`run_sil`)."""
    argv = [sys.executable, "-m", "sim_plant.processes.plant_node", f"--scenario={scen_file}",
            f"--clock={a.clock}", f"--autopilot=127.0.0.1:{plant_port}",
            f"--speed={a.speed!r}", f"--timeout={a.timeout!r}", f"--out={out / 'plant'}",
            *_can_argv(a)]
    if a.plant_signing_key:
        argv.append(f"--signing-key={os.path.abspath(a.plant_signing_key)}")
    if getattr(a, "tlog_epoch", None) is not None:  # the autopilot's epoch (check_args)
        argv.append(f"--tlog-epoch={a.tlog_epoch}")
    return argv


def servo_argv(a: argparse.Namespace, scen: Scenario, out: FsPath,
               duration_s: float | None = None) -> list[str]:
    """auv-servo's command line (with ``--servo``): the vehicle's fin lag and limit, the
    scenario's slew limit; a 3-D scenario (``model = "6dof"``) both fin pairs (``--pairs 2``,
    the rudder's model the elevator's; DroneCAN: the rudder's actuator id DC_ACT_ID_R).
    ``duration_s``: the run's simulated duration (None: the scenario's). Raises
    VehicleError."""
    h = 1.0 / scen.rate_hz()
    veh = scen.load_vehicle()
    dur_s = scen.duration_s if duration_s is None else duration_s
    sv_dir = out / "servo"
    argv = [sys.executable, "-m", "sim_plant.processes.servo_node", f"--clock={a.clock}",
            f"--period={h!r}", f"--lambda={veh.lambda_s!r}",
            f"--limit={math.degrees(veh.fin_max_rad)!r}",
            f"--rate-limit={scen.fin_rate_limit_deg_s!r}", f"--timeout={a.servo_timeout!r}",
            f"--duration={dur_s!r}", f"--stall-timeout={a.timeout!r}",
            f"--log={sv_dir / 'can.log'}", f"--summary={sv_dir / 'summary.json'}",
            f"--ready-file={sv_dir / 'ready.json'}", *_can_argv(a, "--")]
    argv += [f"--fault={f}" for f in a.servo_fault]
    if a.servo_report_faults:
        argv.append("--report-faults")
    three_d = scen.model == "6dof"
    if three_d:
        argv.append("--pairs=2")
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
        if three_d:
            argv.append(f"--rudder-actuator-id={int(p.dc_act_id_r)}")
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
    if getattr(spec, "duration_s", 0.0) is None:  # a 6-DOF run flying its path (closed_loop3)
        from ..closed_loop3 import run_duration_s

        dur = run_duration_s(spec, spec.vehicle6.vertical.u0)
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
            sv = Child("auv-servo", servo_argv(a, scen, out, dur), out / "servo.log")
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
        ports = load_json(out / "autopilot_ready.json")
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
