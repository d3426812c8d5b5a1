"""``auv-plant``: the simulated vehicle (:class:`sim_plant.plant.Plant`) as a MAVLink/UDP process.

    auv-plant --autopilot 127.0.0.1:PORT [scenario options] [--clock lockstep|realtime] --out DIR

Each control period k (t_k = k h, ``time_usec`` = round(t_k 1e6)) it sends one datagram with
ACTUATOR_OUTPUT_STATUS (actuator[0] = the actual fin angle delta [rad]) and ODOMETRY (frame
MAV_FRAME_LOCAL_NED, child MAV_FRAME_BODY_FRD: x, z; quaternion of theta; body velocities u, w;
pitch rate q) to the autopilot, and takes the fin command from HIL_ACTUATOR_CONTROLS
(controls[0] = delta_c [rad]) whose ``time_usec`` echoes the sample it answers. See
:mod:`autopilot.runtime.wire` for why these messages.

Clocks:

* ``lockstep`` (default, as PX4's lockstep SITL): the plant waits for the answer to sample k
  before integrating over [t_k, t_k + h]; the sample is re-sent every ``--resend`` s while no
  answer comes, and after ``--timeout`` s without an answer the plant exits with status 3 and a
  one-line reason. ``--speed F`` paces the simulated time at F x real time (0: as fast as
  possible).
* ``realtime``: the plant integrates on the monotonic clock at the control rate with the latest
  command received (zero-order hold), never waiting; no command for ``--timeout`` s: exit 3.

Outputs in ``--out DIR``: ``plant.csv`` (the true state of every step, float64 repr),
``plant_summary.json`` (link counters, timing), ``plant.tlog`` (every message sent and received;
the simulation time is the tlog timestamp in lockstep, so two runs give identical logs).

Bad input on the plant's port (garbage, bad CRC, truncated frames, unknown ids, non-finite
commands, answers for another sample) is counted by kind in plant_summary.json and dropped.
Exit status: 0 done, 2 bad usage, 3 peer stalled, 1 other error.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot.core import Measurement
from autopilot.params import ParamError, Params
from autopilot.vehicle import VehicleError, load_vehicle

from .cli import UsageError, add_scenario_args, scenario_from_args
from .link import (
    PLANT_COMPID,
    PLANT_SYSID,
    BadInput,
    Tlog,
    UdpEndpoint,
    command_from_actuator,
    mavlink,
    parse_hostport,
    time_usec_of,
)
from .plant import Plant, PlantError

__all__ = ["main", "build_parser", "PLANT_COLUMNS"]

PLANT_COLUMNS = ("t", "x", "z", "theta", "u", "w", "q", "delta", "delta_c_applied",
                 "cmd_time_usec")
EXIT_STALL = 3


class Stalled(RuntimeError):
    """The peer stopped answering."""


class Stop(Exception):
    """A termination signal arrived."""


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def add_scenario_file_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario", default=None, metavar="FILE",
        help="TOML file with scenario keys (controller, initial = [x, z, theta], duration, rate, "
        "vehicle, disturbance, fin_limit, [params]); command-line options given explicitly win",
    )


def apply_scenario_file(a: argparse.Namespace, argv: Sequence[str]) -> None:
    """Fill ``a`` from ``a.scenario`` (TOML) for the options not given on the command line."""
    if not getattr(a, "scenario", None):
        return
    import tomllib

    try:
        raw = tomllib.loads(FsPath(a.scenario).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise UsageError(f"cannot read scenario file {a.scenario}: {exc}") from exc
    given = {s.split("=")[0] for s in argv if s.startswith("--")}
    simple = {"controller": "controller", "duration": "duration", "rate": "rate",
              "vehicle": "vehicle", "disturbance": "disturbance"}
    for key, dest in simple.items():
        if key in raw and f"--{key}" not in given:
            setattr(a, dest, raw[key])
    if "initial" in raw and "--initial" not in given:
        a.initial = ",".join(str(float(v)) for v in raw["initial"])
    if "fin_limit" in raw and "--no-fin-limit" not in given:
        a.no_fin_limit = not bool(raw["fin_limit"])
    params = [f"{k}={v}" for k, v in raw.get("params", {}).items()]
    a.param = params + list(a.param)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auv-plant", description=__doc__.split("\n\n")[0])
    add_scenario_args(p)
    add_scenario_file_arg(p)
    p.add_argument("--autopilot", required=True, metavar="HOST:PORT",
                   help="the autopilot's plant port")
    p.add_argument("--port", type=int, default=0, help="own UDP port (0: any free port)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speed", type=float, default=0.0,
                   help="lockstep: simulated seconds per wall second (0: as fast as possible)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="seconds without an answer before giving up (exit 3)")
    p.add_argument("--resend", type=float, default=0.25,
                   help="lockstep: re-send an unanswered sample after this many seconds")
    p.add_argument("--out", default=None, help="output folder (plant.csv, plant.tlog, summary)")
    p.add_argument("--can-interface", default=None,
                   help="with --servo: python-can interface (default: python-can's config, "
                   "else socketcan)")
    p.add_argument("--can-channel", default=None,
                   help="with --servo: python-can channel (default: python-can's config, else vcan0)")
    p.add_argument("--servo-wait", type=float, default=0.5,
                   help="with --servo, lockstep: wall s to wait for the servo's status of a step")
    return p


class PlantNode:
    def __init__(self, a: argparse.Namespace, sc) -> None:
        over = dict(sc.params)
        self.params = Params(over)
        self.h = 1.0 / self.params.ctrl_rate_hz
        self.n = int(round(sc.duration_s / self.h))
        vehicle = sc.vehicle or load_vehicle()
        self.plant = Plant(vehicle, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                           fin_rate_limit=sc.fin_rate_limit)
        self.ps = self.plant.initial(*sc.initial)
        self.sense = sc.sensors.stream() if sc.sensors is not None else None
        # --servo: the fin angle comes from the CAN servo's FIN_STATUS frames (a real servo can
        # stand in): in lockstep the plant waits for the status of step k + 1 and moves the fin
        # linearly to it over [t_k, t_k+1]; in real time it moves it to the newest status.
        self.servo = None
        self.servo_missed = 0
        self.servo_waiting = True
        if getattr(a, "servo", False):
            from autopilot.runtime.servo_link import ServoLink, open_bus

            self.servo = ServoLink(open_bus(a.can_interface, a.can_channel),
                                   lockstep=a.clock == "lockstep")
        self.sc = sc
        self.a = a
        self.target = parse_hostport(a.autopilot)
        self.out = FsPath(a.out) if a.out else None
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
        self.t_usec = 0
        self.wall_start = time.monotonic()
        self.lockstep = a.clock == "lockstep"
        tlog = Tlog(self.out / "plant.tlog" if self.out else None)
        clock = (lambda: self.t_usec) if self.lockstep else (lambda: int(time.time() * 1e6))
        self.ep = UdpEndpoint("127.0.0.1", a.port, PLANT_SYSID, PLANT_COMPID, tlog, clock)
        self.rows: list[tuple] = []
        self.k = 0
        self.resends = 0
        self.dup_answers = 0
        self.late_answers = 0
        self.timing = {"pack_send": 0.0, "decode": 0.0, "integrate": 0.0, "cpu_other": 0.0,
                       "step_wall": 0.0}
        self.max_wait = 0.0
        self.cmd = 0.0
        self.cmd_usec = -1
        self.reason = ""

    # --- messages ----------------------------------------------------------------------
    def heartbeat(self, state: int):
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, state, 3
        )

    def _fin_end(self, k: int, t_next: float) -> float | None:
        """The servo's angle for the end of step k [rad] (None: no servo; the last angle if
        its status did not come: the fin stays)."""
        sv = self.servo
        if sv is None:
            return None
        if self.lockstep:
            st = sv.wait_step(k + 1, t_next, self.a.servo_wait if self.servo_waiting else 0.0)
            self.servo_waiting = st is not None  # do not wait step after step for a dead servo
            if st is None:
                self.servo_missed += 1
                return self.ps.delta
            return math.radians(st.meas_deg)
        sv.poll(t_next)
        ang = sv.fin_angle_rad
        return self.ps.delta if ang is None else ang

    def sample_datagram(self, tu: int) -> bytes:
        """ACTUATOR_OUTPUT_STATUS + ODOMETRY (the fast codec: the bytes of
        ``fin_status_message`` / ``odometry_message`` packed by pymavlink); the navigation
        fields through the scenario's sensor model."""
        ps = self.ps
        if self.sense is not None:
            m = self.sense(Measurement(self.k * self.h, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q))
            ps = ps._replace(x=m.x, z=m.z, theta=m.theta, u=m.u, w=m.w, q=m.q)
        ep = self.ep
        return (ep.pack_fin_status(tu, ps.delta)
                + ep.pack_odometry(tu, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q))

    def _take(self, msgs, want_usec: int | None) -> bool:
        """Handle received messages; True when the answer to ``want_usec`` (lockstep) came."""
        got = False
        dec = self.ep.decoder
        for m in msgs:
            mid = m.get_msgId()
            if mid == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                v, why = command_from_actuator(m)
                if v is None:
                    dec.bad(BadInput.INVALID, why)
                    continue
                tu = int(m.time_usec)
                if want_usec is not None:  # lockstep: only the answer to this sample
                    if tu == want_usec:
                        if not got:
                            self.cmd, self.cmd_usec, got = v, tu, True
                        else:
                            self.dup_answers += 1
                    elif tu < want_usec and tu == self.cmd_usec:
                        self.dup_answers += 1  # answer to a re-sent sample, already used
                    else:
                        dec.bad(BadInput.TIME, f"answer for {tu} us while at {want_usec} us")
                else:  # real time: newest command that answers a sample already sent
                    if tu <= self.cmd_usec or tu > self.t_usec:
                        dec.bad(BadInput.TIME, f"command for {tu} us (last {self.cmd_usec})")
                    else:
                        if tu < self.t_usec:
                            self.late_answers += 1
                        self.cmd, self.cmd_usec = v, tu
                        got = True
            elif mid in (mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_STATUSTEXT):
                pass
            else:
                dec.bad(BadInput.UNEXPECTED, m.get_type())
        return got

    # --- lockstep ----------------------------------------------------------------------
    def run_lockstep(self) -> None:
        a = self.a
        ep = self.ep
        h = self.h
        pc = time.thread_time  # CPU time of this process: excludes time preempted by the peer
        wc = time.perf_counter
        mono = time.monotonic
        tm = self.timing
        target = self.target
        take = self._take
        sendto = ep.sendto
        # Blocking recvfrom with SO_RCVTIMEO (no select); the resend and stall deadlines are
        # checked whenever it returns without the answer.
        ep.set_recv_timeout(min(0.02, a.resend, a.timeout))
        recv_wait = ep.recv_wait
        advance = self.plant.advance
        clamp = self.plant.clamp_command
        rows_append = self.rows.append
        ep.send(self.heartbeat(mavlink.MAV_STATE_ACTIVE), target)
        t0 = mono()
        for k in range(self.n):
            self.k = k
            t = k * h
            tu = time_usec_of(k, h)
            self.t_usec = tu
            if a.speed > 0:
                delay = t0 + t / a.speed - mono()
                if delay > 0:
                    time.sleep(delay)
            w0 = wc()
            c0 = pc()
            dgram = self.sample_datagram(tu)
            sendto(dgram, target)
            c1 = pc()
            tm["pack_send"] += c1 - c0
            waited_from = mono()
            next_resend = waited_from + a.resend
            stall_at = waited_from + a.timeout
            dec_t = 0.0
            while True:
                d0 = pc()
                got = recv_wait()
                if got is not None and take(got[0], tu):
                    dec_t += pc() - d0
                    break
                dec_t += pc() - d0
                now = mono()
                if now >= stall_at:
                    raise Stalled(
                        f"no answer from the autopilot at {target[0]}:{target[1]} "
                        f"for {a.timeout:g} s (t = {t:.3f} s, step {k}/{self.n}); "
                        "is auv-autopilot running?"
                    )
                if now >= next_resend:
                    self.resends += 1
                    ep.tlog.write(tu, dgram)
                    sendto(dgram, target)
                    next_resend = now + a.resend
            c2 = pc()
            tm["decode"] += dec_t
            w = wc() - w0
            if w > self.max_wait:
                self.max_wait = w
            ps = self.ps
            cmd = self.cmd
            rows_append((t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q, ps.delta, clamp(cmd),
                         float(self.cmd_usec)))
            self.ps = advance(t, ps, cmd, h, self._fin_end(k, t + h))
            c3 = pc()
            tm["integrate"] += c3 - c2
            tm["step_wall"] += wc() - w0
            tm["cpu_other"] += (c3 - c0) - (c1 - c0) - dec_t - (c3 - c2)
        self.k = self.n
        self.t_usec = time_usec_of(self.n, h)
        ep.send(self.heartbeat(mavlink.MAV_STATE_POWEROFF), target)

    # --- real time ---------------------------------------------------------------------
    def run_realtime(self) -> None:
        a = self.a
        ep = self.ep
        sock = ep.sock
        h = self.h
        ep.send(self.heartbeat(mavlink.MAV_STATE_ACTIVE), self.target)
        start = time.monotonic()
        last_cmd_wall = start
        self.late = []
        for k in range(self.n):
            self.k = k
            deadline = start + k * h
            while True:
                now = time.monotonic()
                r, _, _ = select.select([sock], [], [], max(0.0, deadline - now))
                if r:
                    for msgs, _addr in ep.recv():
                        if self._take(msgs, None):
                            last_cmd_wall = time.monotonic()
                if time.monotonic() >= deadline:
                    break
            now = time.monotonic()
            self.late.append(now - deadline)
            if now - last_cmd_wall > a.timeout:
                raise Stalled(
                    f"no command from the autopilot at {self.target[0]}:{self.target[1]} for "
                    f"{a.timeout:g} s (t = {k * h:.3f} s); is auv-autopilot running?"
                )
            t = k * h
            tu = time_usec_of(k, h)
            self.t_usec = tu
            ps = self.ps
            self.rows.append((t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q, ps.delta,
                              self.plant.clamp_command(self.cmd), float(self.cmd_usec)))
            ep.sendto(self.sample_datagram(tu), self.target)
            self.ps = self.plant.advance(t, ps, self.cmd, h, self._fin_end(k, t + h))
        self.t_usec = time_usec_of(self.n, h)
        ep.send(self.heartbeat(mavlink.MAV_STATE_POWEROFF), self.target)

    # --- outputs -----------------------------------------------------------------------
    def summary(self, wall: float) -> dict:
        steps = len(self.rows)
        dec = self.ep.decoder
        out = {
            "clock": self.a.clock,
            "steps": steps,
            "steps_planned": self.n,
            "rate_hz": 1.0 / self.h,
            "wall_s": wall,
            "sim_s": steps * self.h,
            "rtf": (steps * self.h / wall) if wall > 0 else None,
            "port": self.ep.port,
            "link": {
                "datagrams": dec.datagrams,
                "packets": dec.packets,
                "bad": dict(dec.counts),
                "bad_total": dec.bad_total,
                "last_error": dec.last_error,
                "sent": self.ep.sent,
                "send_errors": self.ep.send_errors,
                "resends": self.resends,
                "duplicate_answers": self.dup_answers,
                "late_commands": self.late_answers,
            },
            "exit_reason": self.reason,
        }
        if self.servo is not None:
            out["servo"] = dict(self.servo.stats(), missed_status=self.servo_missed)
        if self.lockstep and steps:
            out["timing_us_per_step"] = {k: v / steps * 1e6 for k, v in self.timing.items()}
            out["timing_us_per_step"]["max_step_wall"] = self.max_wait * 1e6
        if not self.lockstep and getattr(self, "late", None):
            import numpy as np

            lat = np.abs(np.array(self.late)) * 1e6
            out["tick_lateness_us"] = {
                "p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
                "max": float(lat.max()),
            }
        return out

    def write(self, wall: float) -> None:
        self.ep.tlog.close()
        if not self.out:
            return
        with open(self.out / "plant.csv", "w", newline="\n") as f:
            f.write(",".join(PLANT_COLUMNS) + "\n")
            for r in self.rows:
                f.write(",".join(map(repr, r)) + "\n")
        (self.out / "plant_summary.json").write_text(
            json.dumps(self.summary(wall), indent=2, sort_keys=True) + "\n"
        )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    try:
        apply_scenario_file(a, argv)
        sc = scenario_from_args(a)
        if not (a.timeout > 0 and math.isfinite(a.timeout)):
            raise UsageError("--timeout must be positive")
        if not (a.resend > 0 and math.isfinite(a.resend)):
            raise UsageError("--resend must be positive")
        if not (a.speed >= 0 and math.isfinite(a.speed)):
            raise UsageError("--speed must be >= 0")
        node = PlantNode(a, sc)
    except (UsageError, ParamError, VehicleError, PlantError, ValueError, OSError) as exc:
        print(f"auv-plant: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    w0 = time.monotonic()
    status = 0
    try:
        if node.lockstep:
            node.run_lockstep()
        else:
            node.run_realtime()
        node.reason = "done"
    except Stalled as exc:
        node.reason = str(exc)
        print(f"auv-plant: error: {exc}", file=sys.stderr)
        status = EXIT_STALL
    except Stop as exc:
        node.reason = f"stopped by {exc}"
        print(f"auv-plant: stopped by {exc} at step {node.k}/{node.n}", file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        node.write(time.monotonic() - w0)
        node.ep.close()
        if node.servo is not None:
            node.servo.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
