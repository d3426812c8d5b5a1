"""The autopilot runtime: all I/O around the pure core.

One :class:`Autopilot` owns two UDP endpoints (the plant port and the ground-station port), the
core's configuration and state, arming, the sensor failsafe and the logs. Two clocks:

* **lockstep** (:meth:`Autopilot.run_lockstep`, the SIL default, as PX4's lockstep): one core
  step per plant sample, on the sample's time t = k h (k = round(time_usec / (h 1e6)), so t is
  computed exactly as the in-process loop does), answered at once with HIL_ACTUATOR_CONTROLS
  echoing the sample's time_usec. Deterministic and as fast as the round trip allows. With no
  valid sample for ``sensor_timeout`` s the sensor failsafe engages (fin neutral, STATUSTEXT,
  HEARTBEAT MAV_STATE_CRITICAL); with none for ``stall_timeout`` s the runtime exits with status
  3 and a one-line reason: it never hangs.
* **real time** (:meth:`Autopilot.run_realtime`): a monotonic-clock loop at CTRL_RATE_HZ that
  steps the core on the newest sample received since the last tick (none new: the command is
  held), counts overruns (work that ends after the next deadline, or ticks skipped) and records
  the wake-up lateness and the period, reported as percentiles (p50, p99, max), as ArduPilot's
  PM message reports its loop.

Arming: the fin is held at neutral (0 rad) until armed (``--arm`` or the GCS), and whenever the
sensor failsafe is on. Samples on the plant port are checked in this order: decodable (else
counted as garbage / truncated / bad_crc / unknown_id), an ODOMETRY or ACTUATOR_OUTPUT_STATUS
(else unexpected), fields finite and in range (else invalid), from the plant (the source of the
first valid sample; a foreign source is counted as unexpected; the lock is released after a
failsafe), time strictly increasing (a repeat is re-answered with the same command, lockstep's
retransmission; a repeat or a step back is counted as time). Only then does the core see it.
In lockstep an invalid sample from the plant itself is answered with the held command so the
loop does not deadlock, but the core never sees it. A command is always finite.

Log rows (``log.csv``, the columns of :data:`sim_plant.closed_loop.LOG_COLUMNS`) hold what the
autopilot knows: the measured state, the fin angle reported by the plant, the command and the
core's terms. ``status`` >= 10 are runtime states: 10 disarmed, 11 sensor failsafe (fin neutral).
"""

from __future__ import annotations

import json
import math
import os
import select
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from autopilot import core
from autopilot.params import PARAM_TABLE, ParamError, Params
from autopilot.supervisor import (
    Action,
    SupervisorInput,
    SupervisorState,
    clear_latched,
    fin_reference,
    supervise,
)
from autopilot.vehicle import Vehicle

from .gcs import GroundLink
from .mavlink_codec import (
    AUTOPILOT_COMPID,
    AUTOPILOT_SYSID,
    BadInput,
    Sample,
    mavlink,
    sample_from_fields,
    sample_from_odometry,
)
from .tlog import Tlog
from .udp import UdpEndpoint

__all__ = ["Autopilot", "RuntimeConfig", "Stalled", "STATUS_DISARMED", "STATUS_FAILSAFE",
           "STATUS_SUPERVISOR", "EXIT_STALL"]

STATUS_DISARMED = 10
STATUS_FAILSAFE = 11
#: the failsafe supervisor overrides the fin command (its action: neutral or surface)
STATUS_SUPERVISOR = 12
EXIT_STALL = 3
_NAN = float("nan")
_NAN4, _NAN15 = (_NAN,) * 4, (_NAN,) * 15
#: SupervisorInput's servo fields without a servo (its defaults)
_NO_SERVO = (False, None, 0.0, 0.0, False)
#: lockstep: longest block on the plant port [s]; GCS port / sensor checks at least this often
#: wall seconds without any sample yet before the sensor failsafe (the peer may be starting)
STARTUP_GRACE_S = 10.0
LOCKSTEP_WAIT_S = 0.005
LOCKSTEP_POLL_S = 0.001


class Stalled(RuntimeError):
    """No plant data for longer than the stall timeout."""


@dataclass
class RuntimeConfig:
    params: Mapping[str, float] = field(default_factory=dict)  # includes CTRL_TYPE
    vehicle: Vehicle | None = None
    disturbance: float = 1.0
    duration_s: float = 0.0  # 0: until the plant says it is done (or a signal)
    clock: str = "lockstep"
    host: str = "127.0.0.1"
    plant_port: int = 14560
    gcs_port: int = 14550
    gcs_targets: tuple = ()
    arm: bool = False
    sensor_timeout: float = 0.5  # s of wall time without a valid sample -> failsafe
    stall_timeout: float = 5.0  # s (lockstep): exit 3; 0 = never
    telemetry_hz: float = 10.0
    out: str | None = None
    ready_file: str | None = None
    signing_key: bytes | None = None
    controller_name: str = ""
    scenario_info: dict = field(default_factory=dict)
    servo: bool = False  # the fin is a CAN servo (autopilot.runtime.servo_link)
    can_interface: str | None = None  # python-can interface (None: python-can's config, else socketcan)
    can_channel: str | None = None  # (None: python-can's config, else vcan0)
    udp_faults: object = None  # autopilot.runtime.faults.UdpFaultConfig (docs/faults.md)
    can_faults: object = None  # autopilot.runtime.faults.CanFaultConfig


class Autopilot:
    def __init__(self, rc: RuntimeConfig) -> None:
        self.rc = rc
        self.params = Params(dict(rc.params))
        self.vehicle = rc.vehicle
        self.cfg = core.make_config(self.params, None, rc.vehicle, rc.disturbance)
        self.st = core.initial_state(self.cfg)
        self.h = self.cfg.h
        self.lockstep = rc.clock == "lockstep"
        self.out = FsPath(rc.out) if rc.out else None
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
        self.t_usec = 0  # tlog / telemetry clock in lockstep: time of the last sample
        self.wall0 = time.monotonic()
        self.tlog = Tlog(self.out / "autopilot.tlog" if self.out else None)
        clock = self._tlog_clock
        self.plant_ep = UdpEndpoint(rc.host, rc.plant_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                    self.tlog, clock)
        self.gcs_ep = UdpEndpoint(rc.host, rc.gcs_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                  self.tlog, clock)
        self.gcs = GroundLink(self, self.gcs_ep, rc.gcs_targets, rc.telemetry_hz,
                              rc.signing_key)
        self.armed = False
        self.failsafe = False
        self.failsafe_events = 0
        self.plant_addr = None
        self.last_plant_addr = None
        self.last_sample: Sample | None = None
        self.last_valid_wall = time.monotonic()
        self.last_time_usec = -1
        self.last_answer = 0.0
        self.fin_angle = 0.0
        self.fin_usec = -1
        self.cmd = 0.0
        self.last_diag = None
        self._rows: list[tuple] = []
        #: log rows not yet in _rows: (row head, diagnostics or None, status); the W norms of a
        #: row are computed when the rows are read (the core's W arrays are never modified)
        self._log: list[tuple] = []
        self.events: list[dict] = []
        self.plant_dropped = 0
        self.repeats = 0
        self.answered_invalid = 0
        self.nan_guard = 0
        self.gaps = 0
        self.done = False
        self.done_reason = ""
        self.busy = 0.0
        self.timing = {"decode": 0.0, "core": 0.0, "send": 0.0, "log_telemetry": 0.0}
        self.timed_steps = 0
        self.rt: dict = {}
        self._fs_sched: dict[str, int] = {}
        self.pending: Sample | None = None
        # failsafe supervisor (autopilot.supervisor), evaluated on the control clock
        self.sup = SupervisorState()
        self.sup_active: frozenset = frozenset()
        self.sup_action = Action.NONE
        self.sup_events: list[str] = []
        self.sensor_valid_t: float | None = None  # control time of the last fresh valid sample
        self.prev_vals: tuple | None = None
        self.fin_ref = 0.0  # expected fin angle of a healthy servo [rad]
        self.gcs_t: float | None = None
        self.step_k = 0
        self.servo = None
        self.can_log = None
        if rc.servo:
            import can

            from .servo_link import ServoLink, open_bus

            if self.out:
                self.can_log = can.Logger(str(self.out / "can.log"))
            self.servo = ServoLink(open_bus(rc.can_interface, rc.can_channel),
                                   lockstep=self.lockstep, log=self.can_log)
        self.udp_faults = self.can_faults = None
        if rc.udp_faults is not None or rc.can_faults is not None:
            from .faults import CanFaults, install_udp_faults

            if rc.udp_faults is not None:
                self.udp_faults = install_udp_faults(self.plant_ep, rc.udp_faults,
                                                     lambda: self.t_usec * 1e-6)
            if rc.can_faults is not None and self.servo is not None:
                self.can_faults = CanFaults(rc.can_faults, self.servo.bus.send)
                self.servo.send_hook = self.can_faults.send
        if rc.arm:
            self.armed = True
            self.event(mavlink.MAV_SEVERITY_INFO, "armed at start (--arm)")
        self.event(mavlink.MAV_SEVERITY_INFO,
                   f"autopilot up: {core.CONTROLLERS[self.cfg.ctrl]} at "
                   f"{self.params.ctrl_rate_hz:g} Hz, {rc.clock}")

    # --- bookkeeping -------------------------------------------------------------------
    def _tlog_clock(self) -> int:
        if self.lockstep:
            return self.t_usec
        return int(time.time() * 1e6)

    def event(self, severity: int, text: str) -> None:
        self.events.append({"t": self.t_usec * 1e-6, "wall": round(time.monotonic() - self.wall0, 6),
                            "severity": int(severity), "text": text})

    def say(self, severity: int, text: str, key: str | None = None, interval: float = 0.0):
        self.gcs.statustext(severity, text, key, interval)

    def plant_counts(self) -> dict[str, int]:
        return self.plant_ep.decoder.counts

    def load(self) -> float:
        el = time.monotonic() - self.wall0
        return self.busy / el if el > 0 else 0.0

    def write_ready(self) -> None:
        if not self.rc.ready_file:
            return
        info = {"plant_port": self.plant_ep.port, "gcs_port": self.gcs_ep.port,
                "pid": os.getpid()}
        tmp = self.rc.ready_file + ".tmp"
        with open(tmp, "w") as f:
            json.dump(info, f)
        os.replace(tmp, self.rc.ready_file)

    # --- arming, parameters --------------------------------------------------------------
    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if not force and (self.failsafe or self.last_sample is None):
            return False, "no fresh sensor data"
        self.armed = True
        self.say(mavlink.MAV_SEVERITY_NOTICE, "armed")
        self.sup, evs = clear_latched(self.sup, self._now())
        for e in evs:  # re-arming is the operator's explicit recovery of latched failsafes
            self._sup_event(e)
        return True, ""

    def disarm(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self.say(mavlink.MAV_SEVERITY_NOTICE, f"disarmed ({why}): fin neutral")

    def set_param(self, name: str, value: float) -> tuple[bool, str]:
        d = PARAM_TABLE.get(name)
        if d is None:
            return False, f"unknown parameter {name!r}"
        try:
            v = d.check(value)
            old = self.params[name]
            if name == "CTRL_RATE_HZ" and v != old:
                return False, "CTRL_RATE_HZ is set at start only (the plant shares the period)"
            new = self.params.replace(**{name: v})
        except ParamError as exc:
            return False, str(exc)
        text = ""
        self.params = new
        self.cfg = core.make_config(new, None, self.vehicle, self.rc.disturbance)
        if d.reset and v != old:
            self.st = core.initial_state(self.cfg, s0=self.st.s)
            self.last_diag = None
            text = f"{name} = {v:g}: adaptive estimates reset"
            if name == "CTRL_TYPE":
                text = f"controller {core.CONTROLLERS[int(v)]}: estimates reset"
        return True, text

    # --- plant samples -------------------------------------------------------------------
    def _drop(self, kind: str, why: str) -> None:
        self.plant_ep.decoder.bad(kind, why)
        self.plant_dropped += 1
        self.say(mavlink.MAV_SEVERITY_WARNING, f"plant link: {kind} ({why})", key=kind,
                 interval=1.0)

    def handle_plant(self, msgs, addr) -> None:
        dec = self.plant_ep.decoder
        before = dec.bad_total
        for m in msgs:
            mid = m.get_msgId()
            if mid == mavlink.MAVLINK_MSG_ID_ODOMETRY:
                self._odometry(m, addr)
            elif mid == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
                self._fin_status(m.actuator[0], m.time_usec, addr)
            elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                if m.system_status == mavlink.MAV_STATE_POWEROFF and addr == self.last_plant_addr:
                    self.done = True
                    self.done_reason = "plant finished the scenario"
            else:
                self._drop(BadInput.UNEXPECTED, m.get_type())
        if not msgs and dec.bad_total > before:
            self.plant_dropped += 1
            self.say(mavlink.MAV_SEVERITY_WARNING, f"plant link: {dec.last_error}"[:100],
                     key="decode", interval=1.0)

    def plant_datagram(self, data: bytes, addr) -> None:
        """Decode, log and handle one datagram of the plant port: the sample datagram by the
        decoder's fast path (no message objects), anything else as :meth:`handle_plant`."""
        ep = self.plant_ep
        hot = ep.decoder.decode_sample(data)
        if hot is None:
            self.handle_plant(ep.decode_logged(data), addr)
            return
        fin_frame, ftu, v, odo_frame, o = hot
        t = ep.now_usec()
        w = ep.tlog.write
        w(t, fin_frame)
        w(t, odo_frame)
        self._fin_status(v, ftu, addr)
        smp, why = sample_from_fields(*o)
        self._sample(smp, why, o[0], addr)

    def _fin_status(self, v: float, time_usec: int, addr) -> None:
        if addr != self.plant_addr and self.plant_addr is not None:
            self._drop(BadInput.UNEXPECTED, "fin status from a foreign source")
        elif not math.isfinite(v) or abs(v) > math.pi:
            self._drop(BadInput.INVALID, "fin angle non-finite or out of range")
        elif time_usec >= self.fin_usec:
            self.fin_angle, self.fin_usec = v, int(time_usec)

    def _odometry(self, m, addr) -> None:
        smp, why = sample_from_odometry(m)
        self._sample(smp, why, m.time_usec, addr)

    def _sample(self, smp: Sample | None, why: str, tu: int, addr) -> None:
        tu = int(tu)
        if self.plant_addr is not None and addr != self.plant_addr:
            self._drop(BadInput.UNEXPECTED if smp else BadInput.INVALID,
                       f"sample from foreign source {addr[0]}:{addr[1]}" if smp else why)
            return
        if smp is None:
            self._drop(BadInput.INVALID, why)
            plant = self.plant_addr is not None or (addr == self.last_plant_addr and self.failsafe)
            if self.lockstep and plant and tu > self.last_time_usec:
                # The plant itself sent it: answer with the held command (no deadlock).
                self.answered_invalid += 1
                k = int(round(tu / (self.h * 1e6)))
                self._answer(tu, self._supervised(k * self.h, k, None, self.cmd, None)[0], addr)
            return
        if tu <= self.last_time_usec:
            if tu == self.last_time_usec:
                self.repeats += 1
                self._drop(BadInput.TIME, f"repeated time {tu} us")
                if self.lockstep:  # (also after a failsafe released the lock: same plant)
                    self._answer(tu, self.last_answer,
                                 addr if addr == self.last_plant_addr else None)
            else:
                self._drop(BadInput.TIME, f"time back to {tu} us from {self.last_time_usec} us")
            return
        if self.plant_addr is None:
            self.plant_addr = self.last_plant_addr = addr
        self.last_valid_wall = time.monotonic()
        if self.failsafe:
            self.failsafe = False
            self.say(mavlink.MAV_SEVERITY_NOTICE, "sensor data back: failsafe cleared")
        self.pending = smp
        if self.lockstep:
            self.step(smp)

    def _answer(self, tu: int, cmd: float, addr=None) -> None:
        to = self.plant_addr if self.plant_addr is not None else addr
        if to is not None:
            ep = self.plant_ep  # HIL_ACTUATOR_CONTROLS by the fast codec (== actuator_message)
            ep.sendto(ep.pack_actuator(tu, cmd, self.armed, self.lockstep), to)

    # --- one control step ------------------------------------------------------------------
    def step(self, smp: Sample) -> None:
        pc = time.thread_time  # CPU time: excludes the time the peer preempts this process
        c0 = pc()
        h = self.h
        if self.lockstep:
            k = int(round(smp.time_usec / (h * 1e6)))
            t = k * h
            if self.last_time_usec >= 0 and smp.time_usec - self.last_time_usec > 1.5 * h * 1e6:
                self.gaps += 1
        else:
            t = smp.time_usec * 1e-6
        self.last_time_usec = smp.time_usec
        self.t_usec = smp.time_usec
        self.last_sample = smp
        m = core.Measurement(t, smp.x, smp.z, smp.theta, smp.u, smp.w, smp.q)
        s_logged = self.st.s
        if self.armed and not self.failsafe:
            self.st, out = core.step(self.cfg, self.st, m)
            cmd, status = out.delta_c, out.status
            if out.diag is not None:
                self.last_diag = out.diag
        else:
            cmd, status = 0.0, STATUS_DISARMED if not self.armed else STATUS_FAILSAFE
        if not math.isfinite(cmd):  # the core guarantees it; the runtime checks again
            self.nan_guard += 1
            cmd = 0.0
        vals = (smp.x, smp.z, smp.theta, smp.u, smp.w, smp.q)
        if vals != self.prev_vals:  # bit-identical to the last sample: a frozen sensor
            self.sensor_valid_t = t
        self.prev_vals = vals
        k = int(round(t / h)) if self.lockstep else self.step_k
        cmd, over = self._supervised(t, k, m, cmd, out if self.armed and not self.failsafe else None)
        if over:
            status = STATUS_SUPERVISOR
        c1 = pc()
        self.cmd = cmd
        self.last_answer = cmd
        self._answer(smp.time_usec, cmd)
        c2 = pc()
        self._log_row(m, cmd, s_logged, status)
        self.gcs.telemetry(self.t_usec if self.lockstep else self._wall_us())
        c3 = pc()
        tm = self.timing
        tm["core"] += c1 - c0
        tm["send"] += c2 - c1
        tm["log_telemetry"] += c3 - c2
        self.timed_steps += 1
        self.busy += c3 - c0

    def _now(self) -> float:
        return self.t_usec * 1e-6 if self.lockstep else time.monotonic() - self.wall0

    def _sup_event(self, text: str) -> None:
        self.sup_events.append(text)
        sev = (mavlink.MAV_SEVERITY_CRITICAL if text.startswith("FAILSAFE")
               else mavlink.MAV_SEVERITY_NOTICE)
        self.say(sev, text[:100])

    def _supervised(self, t: float, k: int, m, cmd: float, out) -> tuple[float, bool]:
        """Run the failsafe supervisor at control time t, apply its action to ``cmd``, send the
        command to the CAN servo (when there is one); (command, overridden)."""
        servo = self.servo
        if servo is not None:
            servo.poll(t)
            stt = servo.status
            srv = (True, servo.t_status, self.fin_ref, servo.fin_angle_rad or 0.0,
                   bool(stt is not None and stt.faults))
        else:
            srv = _NO_SERVO
        st = self.st
        est = float(np.abs(st.W).max()) if st.W.size else 0.0
        d = self.last_diag
        inp = SupervisorInput(
            t, self.armed, self.sensor_valid_t,
            m.theta if m is not None else 0.0, m.z if m is not None else 0.0,
            d.g.z_e if d is not None else 0.0, out.status if out is not None else 0,
            max(est, abs(st.E_hat)), *srv, self.gcs.targets_known(), self.gcs_t)
        self.sup, dec = supervise(self.params, self.sup, inp)
        for e in dec.events:
            self._sup_event(e)
        if dec.active != self.sup_active:
            self.sup_active = dec.active
            self.gcs.send(self.gcs.heartbeat())
        self.sup_action = dec.action
        over = False
        if dec.action == Action.DISARM and self.armed:
            self.disarm("failsafe: " + ", ".join(sorted(tr.name for tr in dec.active)))
        if self.armed and dec.fin_override is not None:
            cmd, over = dec.fin_override, True
        elif not self.armed:
            cmd = 0.0
        self.fin_ref = fin_reference(self.fin_ref, cmd, self.h, self.params.fin_lambda_s,
                                     self.cfg.dc_max)
        if servo is not None:
            servo.send_command(cmd, t, step=k, enable=True)
        self.step_k = k + 1
        return cmd, over

    def _log_row(self, m, cmd, s_logged, status) -> None:
        d = self.last_diag
        if d is None:
            # u .. w2_norm: 15 (was 14: rows one short, summary crashed)
            self._log.append(((m.t, m.x, m.z, m.theta, m.w, m.q, self.fin_angle, cmd,
                               *_NAN4, s_logged, *_NAN15, float(status)), None, None))
        else:
            g = d.g
            self._log.append(((m.t, m.x, m.z, m.theta, m.w, m.q, self.fin_angle, cmd,
                               g.x_e, g.z_e, g.v_e, g.q_e, s_logged, m.u, g.v_v, g.q_d, g.s_dot,
                               d.A, d.delta_0, d.delta_1A, d.E_sgn, d.comp, d.delta_ca,
                               float(d.saturated), d.E_hat), d, float(status)))

    @property
    def rows(self) -> list[tuple]:
        """The log rows (``log.csv``), one per step."""
        log = self._log
        if log:
            rows = self._rows
            for head, d, status in log:
                rows.append(head if d is None else (*head, *d.w_norms, status))
            log.clear()
        return self._rows

    def _wall_us(self) -> int:
        return int((time.monotonic() - self.wall0) * 1e6)

    # --- failsafe / stall ------------------------------------------------------------------
    def check_sensors(self) -> None:
        age = time.monotonic() - self.last_valid_wall
        # Before the first sample the peer may still be starting (a process start takes a
        # second or more on a loaded host or in the UML guest): the first failsafe waits
        # STARTUP_GRACE_S; once data has flowed, sensor_timeout applies.
        limit = self.rc.sensor_timeout
        if self.last_sample is None:
            limit = max(limit, STARTUP_GRACE_S)
        if not self.failsafe and age > limit:
            self.failsafe = True
            self.failsafe_events += 1
            self.cmd = 0.0
            self.plant_addr = None  # a restarted plant may lock on again
            what = "no valid sensor data" if self.last_sample is not None else "no sensor data yet"
            self.say(mavlink.MAV_SEVERITY_CRITICAL,
                     f"sensor failsafe: {what} for {age:.2f} s; fin neutral")
            self.gcs.send(self.gcs.heartbeat())
        if self.failsafe:
            # wall-clock telemetry while the plant (and so the simulation time) is gone
            self.gcs.telemetry(self._wall_us(), self._fs_sched, ("HEARTBEAT", "SYS_STATUS", "FIN"))
        st = self.rc.stall_timeout
        if self.lockstep and st > 0 and age > st:
            last = (f"last sample t = {self.last_time_usec * 1e-6:.3f} s"
                    if self.last_time_usec >= 0 else "no sample ever received")
            raise Stalled(
                f"no valid data from the plant on UDP port {self.plant_ep.port} for {age:.1f} s "
                f"({last}); is auv-plant running?"
            )

    def _service(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for input on either port and handle what came."""
        socks = (self.plant_ep.sock, self.gcs_ep.sock)
        r, _, _ = select.select(socks, [], [], max(0.0, timeout))
        if not r:
            return
        pc = time.thread_time
        for s in r:
            if s is self.plant_ep.sock:
                c0 = pc()
                b0 = self.busy
                for msgs, addr in self.plant_ep.recv():
                    self.handle_plant(msgs, addr)
                own = (pc() - c0) - (self.busy - b0)  # receive + decode + checks, not the step
                self.timing["decode"] += own
                self.busy += own
            else:
                self._service_gcs()

    def _service_gcs(self) -> None:
        """Handle what waits on the GCS port (non-blocking)."""
        for msgs, addr in self.gcs_ep.recv():
            if msgs:
                self.gcs.handle(msgs, addr)
            elif self.gcs_ep.decoder.last_error:
                self.gcs.statustext(mavlink.MAV_SEVERITY_WARNING,
                                    f"GCS link: {self.gcs_ep.decoder.last_error}"[:100],
                                    key="gcs", min_interval=1.0)

    def _steps_done(self) -> bool:
        if self.rc.duration_s > 0:
            n = int(round(self.rc.duration_s / self.h))
            return self.timed_steps >= n
        return False

    # --- loops -----------------------------------------------------------------------------
    def run_lockstep(self) -> None:
        """Block on the plant port (one recvfrom per sample, SO_RCVTIMEO, no select); the GCS
        port and the sensor/stall checks are serviced every ``LOCKSTEP_POLL_S`` of wall time and
        whenever the plant is silent for the receive timeout."""
        mono = time.monotonic
        pc = time.thread_time
        self.last_valid_wall = mono()
        tick = min(0.1, self.rc.sensor_timeout / 4)
        ep = self.plant_ep
        ep.set_recv_timeout(min(tick, LOCKSTEP_WAIT_S))
        recv_wait = ep.recv_wait_raw
        handle = self.plant_datagram
        timing = self.timing
        n_steps = int(round(self.rc.duration_s / self.h)) if self.rc.duration_s > 0 else None
        next_poll = 0.0
        pump = self.udp_faults.pump if self.udp_faults is not None else None
        while not self.done:
            c0 = pc()
            b0 = self.busy
            if pump is not None:
                pump()
            got = recv_wait()
            if got is not None:
                handle(got[0], got[1])
                own = (pc() - c0) - (self.busy - b0)  # receive + decode + checks, not the step
                timing["decode"] += own
                self.busy += own
            if n_steps is not None and self.timed_steps >= n_steps:
                self.done = True
                self.done_reason = "scenario duration reached"
                break
            now = mono()
            if got is None or now >= next_poll:
                next_poll = now + LOCKSTEP_POLL_S
                self._service_gcs()
                self.check_sensors()
        self._linger()

    def _linger(self, seconds: float = 1.0) -> None:
        """After the last step, answer re-sent samples until the plant's end-of-run heartbeat
        (at most ``seconds``), so a lost last answer cannot stall the plant."""
        end = time.monotonic() + seconds
        self.done = False
        while not self.done and time.monotonic() < end:
            self._service(0.02)
        self.done = True

    def run_realtime(self) -> None:
        h = self.h
        self.pending = None
        last_used = -1
        lateness: list[float] = []
        periods: list[float] = []
        overruns = 0
        skipped = 0
        held = 0
        n_limit = int(round(self.rc.duration_s / h)) if self.rc.duration_s > 0 else None
        start = time.monotonic()
        self.last_valid_wall = start
        nxt = start + h
        last_wake = None
        ticks = 0
        while not self.done and (n_limit is None or ticks < n_limit):
            while True:
                now = time.monotonic()
                if now >= nxt:
                    break
                self._service(nxt - now)
            wake = time.monotonic()
            if self.udp_faults is not None:
                self.udp_faults.pump()
            lateness.append(wake - nxt)
            if last_wake is not None:
                periods.append(wake - last_wake)
            last_wake = wake
            ticks += 1
            self.check_sensors()
            smp = self.pending
            if smp is not None and smp.time_usec != last_used and not self.failsafe:
                last_used = smp.time_usec
                self.step(smp)
            else:
                held += 1
                if self.failsafe:
                    self.cmd = 0.0
                self.gcs.telemetry(self._wall_us())
            nxt += h
            end = time.monotonic()
            if end > nxt:  # the work of this tick ran past the next deadline
                missed = int((end - nxt) / h) + 1
                overruns += 1
                skipped += missed - 1
                nxt += (missed - 1) * h
        lat = np.array(lateness) * 1e6
        per = np.array(periods) * 1e6
        pct = lambda a: ({"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),  # noqa: E731
                          "max": float(a.max())} if len(a) else {})
        self.rt = {
            "ticks": ticks,
            "overruns": overruns,
            "ticks_skipped": skipped,
            "ticks_without_new_sample": held,
            "wake_lateness_us": pct(lat),
            "period_us": pct(per),
            "period_jitter_us": pct(np.abs(per - h * 1e6)) if len(per) else {},
            "wall_s": time.monotonic() - start,
        }

    # --- outputs ---------------------------------------------------------------------------
    def summary(self, wall: float, exit_reason: str) -> dict:
        from sim_plant.closed_loop import LOG_COLUMNS, summarise

        rows = np.array(self.rows, dtype=float).reshape(-1, len(LOG_COLUMNS))
        out: dict = {}
        if len(rows):
            out.update(summarise(LOG_COLUMNS, rows, self.h, self.st))
        else:
            out.update({"steps": 0, "rate_hz": 1.0 / self.h})
        n = self.timed_steps
        out["runtime"] = {
            "clock": self.rc.clock,
            "wall_s": wall,
            "rtf": (n * self.h / wall) if (wall > 0 and self.lockstep) else None,
            "armed_at_end": self.armed,
            "failsafe_events": self.failsafe_events,
            "failsafe_at_end": self.failsafe,
            "nan_commands_blocked": self.nan_guard,
            "exit_reason": exit_reason,
            "plant_port": self.plant_ep.port,
            "gcs_port": self.gcs_ep.port,
            "signing": self.gcs.signing,
        }
        if n:
            out["timing_us_per_step"] = {k: v / n * 1e6 for k, v in self.timing.items()}
        if self.rt:
            out["realtime"] = self.rt
        dp, dg = self.plant_ep.decoder, self.gcs_ep.decoder
        out["link"] = {
            "plant": {"datagrams": dp.datagrams, "packets": dp.packets, "bad": dict(dp.counts),
                      "bad_total": dp.bad_total, "dropped_datagrams_or_samples": self.plant_dropped,
                      "repeated_samples": self.repeats,
                      "invalid_samples_answered": self.answered_invalid,
                      "time_gaps": self.gaps, "sent": self.plant_ep.sent,
                      "send_errors": self.plant_ep.send_errors, "last_error": dp.last_error},
            "gcs": {"datagrams": dg.datagrams, "packets": dg.packets, "bad": dict(dg.counts),
                    "bad_total": dg.bad_total, "received_messages": self.gcs.received,
                    "sent": dict(sorted(self.gcs.sent_counts.items())),
                    "send_errors": self.gcs_ep.send_errors, "last_error": dg.last_error},
        }
        out["failsafe"] = {"events": self.sup_events[-200:],
                           "active_at_end": sorted(tr.name for tr in self.sup_active),
                           "transitions": self.sup.transitions}
        if self.servo is not None:
            out["servo"] = self.servo.stats()
        if self.udp_faults is not None or self.can_faults is not None:
            out["faults"] = {
                "udp_sent": dict(self.udp_faults.counts) if self.udp_faults else None,
                "can_sent": dict(self.can_faults.counts) if self.can_faults else None}
        out["events"] = self.events[-200:]
        out["tlog_messages"] = self.tlog.count
        return out

    def write(self, wall: float, exit_reason: str) -> None:
        self.tlog.close()
        if not self.out:
            return
        from sim_plant.closed_loop import LOG_COLUMNS

        with open(self.out / "log.csv", "w", newline="\n") as f:
            f.write(",".join(LOG_COLUMNS) + "\n")
            for r in self.rows:
                f.write(",".join(map(repr, r)) + "\n")
        summ = self.summary(wall, exit_reason)
        summ["scenario"] = dict(self.rc.scenario_info)
        (self.out / "summary.json").write_text(json.dumps(summ, indent=2, sort_keys=True) + "\n")

    def close(self) -> None:
        self.plant_ep.close()
        self.gcs_ep.close()
        if self.servo is not None:
            self.servo.close()
        if self.can_log is not None:
            self.can_log.stop()

