"""The autopilot process's loop: it gathers inputs, calls the control cycle, publishes outputs.

:class:`Autopilot` puts together the plant port (:mod:`.plant_port`), the ground-station port
(:mod:`.gcs_port`), the CAN servo link (:mod:`.servo_link`, optional), the recorder
(:mod:`.recorder`) and the one control cycle (:func:`autopilot.cycle.cycle`). Two clocks:

* **lockstep** (:meth:`Autopilot.run_lockstep`, the SIL default, as PX4's lockstep): one cycle
  per plant sample, on the sample's time t = k h (k = round(time_usec / (h 1e6)), so t is
  computed exactly as the in-process loop does), answered at once with HIL_ACTUATOR_CONTROLS
  echoing the sample's time_usec. Deterministic and as fast as the round trip allows.
* **real time** (:meth:`Autopilot.run_realtime`): a monotonic-clock loop at CTRL_RATE_HZ that
  runs the cycle on the newest sample received since the last tick; a tick with none new runs
  the cycle without a sample (the supervisor on the held command: its SENSOR trigger sees
  *missing* data too). The core integrates over the **measured** period since its last step, clamped to
  [0.5 h, 2 h] (as PX4's rate controllers do; clamps are counted), so a skipped tick does not
  slow the adaptation down. Overruns (work that ends after the next deadline, or ticks
  skipped), the wake-up lateness and the period are reported as percentiles (p50, p99, max).
  The wait sleeps until ``SPIN_S`` before the deadline and spins the rest, and the cyclic
  garbage collector is off during the loop (the heap is frozen at start): both keep the period
  jitter well under a millisecond on a loaded 2-core machine.

Start-up handshake: before anything has arrived from a plant, the autopilot waits for it without
a timeout (fin neutral, no failsafe, an event says it waits): a peer that is still starting (a
slow import in a User-Mode Linux guest) cannot make it give up. From the first datagram on,
the sensor failsafe (no valid sample for ``sensor_timeout`` wall seconds: fin neutral,
STATUSTEXT, HEARTBEAT CRITICAL) and, in lockstep, the stall exit (none for ``stall_timeout``:
:class:`Stalled`, exit status 3 with a one-line reason) apply. The harness (``auv-sil``) bounds
the start-up of its children itself.

Clocks (docs/failsafes.md, "Clocks"): every time the supervisor compares (navigation age, servo
status age, the GCS heartbeat's age, debounces) is on **one** clock, the control clock: in
lockstep the simulation time t = k h of the samples (k from time_usec, less the offset a
confirmed time jump leaves, :mod:`.plant_port`), in real time the autopilot's own monotonic clock
(s since the process started), never the peer's time stamp. In real time the log's ``t`` column
stays the sample's time stamp (what the SIL merge matches with the plant's rows); the cycle's
own time is the control clock. After a resynchronisation the first step integrates over the
nominal period h, not the jump.

Log rows go to disk as they are made (:mod:`.recorder`: buffered, flushed at least every
``FLUSH_S`` of wall time), so a SIGKILL loses at most the last second.

Bottom following (SB_ENABLE): the plant port collects the DISTANCE_SENSOR readings that come
with a sample (:mod:`.plant_port`); the step decodes them at the sample's time on the plant's
clock (lockstep: t = k h, exactly as the in-process loop does; real time: the sample's time
stamp, so a reading's age is counted from the sample it came with, an age within the 1 ms
step of time_boot_ms below 0 taken as 0) into a
:class:`autopilot.ranges.RangeCollector` and hands the tick's (r, age) to the cycle. The
mode machine's transitions (``CycleOutput.bottom_events``) go out as STATUSTEXT and into the
events; the summary gets :func:`autopilot.record.bottom_summary` of the process's own log
(``altitude_basis`` "estimated": the process knows no true seabed).

Ground station (docs/gcs.md, "Flooding and limits"): :meth:`GcsPort.tick` once per control
tick (real time: after the step; lockstep: at each service of the GCS port, at most every
``LOCKSTEP_POLL_S``) sends that tick's share of the parameter stream and opens a new receive
budget in packets and bytes; once it is spent the GCS socket is left out of the wait until the
next tick, so no GCS input can lengthen a tick or make the wait spin. Parameter changes asked at
run time are checked (``reset`` and ``armed_lock`` rows while armed, GCS_ARMED_EDIT) and every
one, accepted or refused, is recorded (:meth:`Autopilot.set_param`; summary.json
``param_changes``).

Arming: the fin is held at neutral (0 rad) until armed (``--arm`` or the GCS), and whenever the
sensor failsafe is on. ``status`` >= 10 in the log are runtime states (:mod:`autopilot.cycle`).
"""

from __future__ import annotations

import gc
import json
import math
import os
import select
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from autopilot import core
from autopilot.cycle import CycleConfig, CycleInput, ServoReport, cycle, initial_cycle_state
from autopilot.params import PARAM_TABLE, ParamError, Params
from autopilot.ranges import RangeCollector
from autopilot.supervisor import action_of, clear_latched
from autopilot.vehicle import Vehicle

from .gcs_port import GcsCommands, GcsPort, GcsStatus
from .mavlink_codec import (
    AUTOPILOT_COMPID,
    AUTOPILOT_SYSID,
    PLANT_COMPID,
    PLANT_SYSID,
    Sample,
    mavlink,
    time_usec_of,
)
from .plant_port import PlantPort
from .recorder import Recorder
from .safe_io import safe_write_quiet
from .tlog import Tlog, resolve_epoch
from .udp import UdpEndpoint, is_loopback

__all__ = ["Autopilot", "RuntimeConfig", "Stalled", "EXIT_STALL", "LinkWrapper",
           "measured_period", "gcs_bind_warning"]

EXIT_STALL = 3
#: lockstep: longest block on the plant port [s]; GCS port / sensor checks at least this often
LOCKSTEP_WAIT_S = 0.005
LOCKSTEP_POLL_S = 0.001
#: real time: the last part of each wait is spun, not slept [s]
SPIN_S = 0.0015
#: the measured period given to the core is clamped to [DT_MIN, DT_MAX] x h
DT_MIN, DT_MAX = 0.5, 2.0
#: parameter changes kept for summary.json (the first half and the last half of them)
MAX_PARAM_CHANGES = 200
#: parameter changes logged as events, at most (all are counted)
MAX_PARAM_EVENTS = 1000

#: ``wrap_links(plant_endpoint, can_bus_or_None, clock) -> (endpoint, bus)``: composition hook
#: of a harness (fault injection in the SIL); ``clock()`` is the autopilot's time [s].
LinkWrapper = Callable[[UdpEndpoint, object, Callable[[], float]], tuple]


def measured_period(now: float, last: float | None, h: float) -> tuple[float | None, bool]:
    """The period [s] the core integrates over in real time: the time since its last step,
    clamped to [DT_MIN h, DT_MAX h] (None at the first step: the nominal h); and whether it
    was clamped."""
    if last is None:
        return None, False
    dt = now - last
    lo, hi = DT_MIN * h, DT_MAX * h
    if dt < lo:
        return lo, True
    if dt > hi:
        return hi, True
    return dt, False


def gcs_bind_warning(host: str, signed: bool) -> str:
    """The warning of a GCS socket other hosts can reach without signing ("" otherwise): bound
    to an address that is not loopback (0.0.0.0 or an interface's) and no signing key."""
    if signed or is_loopback(host):
        return ""
    return (f"GCS port bound to {host} without --signing-key: any host that reaches it can "
            f"command the vehicle (use --signing-key FILE, --gcs-require-signing)")


class Stalled(RuntimeError):
    """No plant data for longer than the stall timeout."""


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


@dataclass
class RuntimeConfig:
    params: Mapping[str, float] = field(default_factory=dict)  # includes CTRL_TYPE
    vehicle: Vehicle | None = None
    disturbance: float = 1.0
    duration_s: float = 0.0  # 0: until the plant says it is done (or a signal)
    clock: str = "lockstep"
    host: str = "127.0.0.1"  # the plant port's address
    gcs_host: str = "127.0.0.1"  # the GCS port's (auv-autopilot --gcs-bind: another machine's GCS)
    plant_port: int = 14560
    gcs_port: int = 14550
    plant_sysid: int = PLANT_SYSID  # the plant's MAVLink ids (plant_port: the binding)
    plant_compid: int = PLANT_COMPID
    plant_signing_key: bytes | None = None  # MAVLink 2 signing of the plant link
    gcs_targets: tuple = ()
    arm: bool = False
    sensor_timeout: float = 0.5  # s of wall time without a valid sample -> failsafe
    stall_timeout: float = 5.0  # s (lockstep): exit 3; 0 = never
    telemetry_hz: float = 10.0
    out: str | None = None
    ready_file: str | None = None
    progress_file: str | None = None  # {t, steps, wall} rewritten twice a second (auv-sil)
    signing_key: bytes | None = None
    scenario_info: dict = field(default_factory=dict)
    servo: bool = False  # the fin is a CAN servo (autopilot.runtime.servo_link)
    servo_protocol: str = "dbc"  # "dbc" (fin_servo.dbc) or "dronecan" (docs/dronecan.md)
    can_interface: str | None = None  # python-can interface (None: its config, else socketcan)
    can_channel: str | None = None  # (None: python-can's config, else vcan0)
    can_key: bytes | None = None  # CAN authentication key (docs/can-security.md); None: off
    core_impl: str = "python"  # "python" or "c" (the C core through autopilot.ccore)
    rt_priority: int = 0  # real time: SCHED_FIFO priority of the process (0: the default policy)
    tlog_epoch_s: int | None = None  # lockstep: tlog stamp = epoch + simulated time (.tlog;
    # None: SOURCE_DATE_EPOCH, else the start time); real time: the wall clock, this unused


class Autopilot:
    def __init__(self, rc: RuntimeConfig, wrap_links: LinkWrapper | None = None) -> None:
        self.rc = rc
        self.params = Params(dict(rc.params))
        self.lockstep = rc.clock == "lockstep"
        self._make_step = None
        if rc.core_impl == "c":
            from autopilot.ccore import make_c_step  # raises OSError without the C library

            self._make_step = make_c_step
        elif rc.core_impl != "python":
            raise ValueError(f"unknown core {rc.core_impl!r}: python or c")
        self._configure(self.params)
        self.cs = initial_cycle_state(self.cfg)
        self.h = self.cfg.h
        self.rec = Recorder(rc.out)
        out = self.rec.out
        self.t_usec = 0  # lockstep: control time [us] of the last sample (tlog, telemetry clock);
        # real time: the last sample's time stamp (the fault window's clock)
        self.t_off_usec = 0  # lockstep: time_usec - control time, set by a confirmed time jump
        self._resynced = False  # real time: the next step integrates over h (after a resync)
        self.wall0 = self.rec.wall0  # the loop's and the events' wall clock
        # lockstep: stamps = epoch + simulated time (_tlog_clock); real time: the wall clock
        self.tlog_epoch_s = resolve_epoch(rc.tlog_epoch_s) if self.lockstep else None
        self.tlog = Tlog(out / "autopilot.tlog" if out else None,
                         (self.tlog_epoch_s or 0) * 1_000_000)
        clock = self._tlog_clock
        try:
            plant_ep = UdpEndpoint(rc.host, rc.plant_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                   self.tlog, clock)
        except OSError as exc:
            raise OSError(f"plant port: {exc}") from None
        try:
            gcs_ep = UdpEndpoint(rc.gcs_host, rc.gcs_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                 self.tlog, clock)
        except OSError as exc:
            plant_ep.close()
            raise OSError(f"GCS port: {exc}") from None
        if rc.plant_signing_key is not None:
            plant_ep.enable_signing(rc.plant_signing_key)
        bus = None
        self.can_log = None
        if rc.servo:
            import can

            from .safe_io import safe_listener
            from .servo_link import open_bus

            if out:
                self.can_log = safe_listener(can.Logger, out / "can.log")  # full disk: counted
            bus = open_bus(rc.can_interface, rc.can_channel)
        if wrap_links is not None:
            plant_ep, bus = wrap_links(plant_ep, bus, lambda: self.t_usec * 1e-6)
        self.servo = None
        if rc.servo and rc.servo_protocol == "dronecan":
            from .dronecan_link import DronecanLink

            p = self.params
            self.servo = DronecanLink(bus, lockstep=self.lockstep, log=self.can_log,
                                      node_id=int(p.dc_node_id),
                                      servo_node_id=int(p.dc_srv_node_id),
                                      actuator_id=int(p.dc_act_id), cmd_hz=float(p.dc_cmd_hz),
                                      command_type=int(p.dc_cmd_type),
                                      unitless_deg=float(p.dc_cmd_scale_deg),
                                      log_epoch_s=self.tlog_epoch_s, armed=lambda: self.armed)
        elif rc.servo:
            from .servo_link import ServoLink

            self.servo = ServoLink(bus, lockstep=self.lockstep, log=self.can_log,
                                   key=rc.can_key, log_epoch_s=self.tlog_epoch_s)
        self.plant = PlantPort(plant_ep, lockstep=self.lockstep, on_sample=self._on_sample,
                               on_invalid=self._on_invalid, on_repeat=self._on_repeat,
                               warn=self._warn, on_resync=self._on_resync,
                               sysid=rc.plant_sysid, compid=rc.plant_compid, h=self.h)
        self.plant.set_beam_tilt(math.radians(self.params.sb_dvl_tilt_deg))
        self.ranges = RangeCollector()  # the range readings of a step (bottom following)
        self.gcs = GcsPort(gcs_ep, self._gcs_status, GcsCommands(
            arm=self.arm, disarm=self.disarm, set_param=self.set_param,
            get_param=lambda n: self.params[n], heard=self._gcs_heard,
            event=lambda sev, text: self.rec.event(self._now(), sev, text)),
            rc.gcs_targets, rc.telemetry_hz, rc.signing_key)
        self.stats = LoopStats()
        self.surface_bases: list[str] = []  # summary.json failsafe.surface_basis
        #: the parameter changes asked at run time (:meth:`set_param`)
        self.param_changes: dict = {"accepted": 0, "refused": 0, "first": [],
                                    "last": deque(maxlen=MAX_PARAM_CHANGES // 2)}
        self.armed = False
        self.nav_lost = False  # the runtime's sensor failsafe
        self.last_sample: Sample | None = None
        self.last_valid_wall = time.monotonic()
        self.contact_wall: float | None = None  # wall time the plant was first heard
        self.last_answer = 0.0
        self.cmd = 0.0
        self.done = False
        self.done_reason = ""
        self._fs_sched: dict[str, int] = {}
        self.pending: Sample | None = None
        self.sup_active: frozenset = frozenset()
        self.gcs_t: float | None = None
        self.step_k = 0
        self._gcs_served = False  # real time: the GCS port was serviced in this tick's wait
        self._progress_next = 0.0
        warn = gcs_bind_warning(rc.gcs_host, rc.signing_key is not None)
        if warn:
            self.event(mavlink.MAV_SEVERITY_WARNING, warn)
        if rc.arm:
            self.armed = True
            self.event(mavlink.MAV_SEVERITY_INFO, "armed at start (--arm)")
        self.event(mavlink.MAV_SEVERITY_INFO,
                   f"autopilot up: {core.CONTROLLERS[self.cfg.ctrl]} at "
                   f"{self.params.ctrl_rate_hz:g} Hz, {rc.clock}, {rc.core_impl} core")

    def _configure(self, params: Params) -> None:
        self.cfg = core.make_config(params, None, self.rc.vehicle, self.rc.disturbance)
        step = core.step if self._make_step is None else self._make_step(self.cfg)
        self.cc = CycleConfig(self.cfg, step, supervise=True)
        if getattr(self, "plant", None) is not None:  # the DVL beams' geometry it checks
            self.plant.set_beam_tilt(math.radians(params.sb_dvl_tilt_deg))

    # --- bookkeeping -------------------------------------------------------------------
    def _tlog_clock(self) -> int:
        """Lockstep: the simulated time [us] (the tlog adds the epoch); real time: wall clock."""
        if self.lockstep:
            return self.t_usec
        return int(time.time() * 1e6)

    def event(self, severity: int, text: str) -> None:
        self.rec.event(self._now(), severity, text)

    def say(self, severity: int, text: str, key: str | None = None, interval: float = 0.0):
        self.gcs.statustext(severity, text, key, interval)

    def _warn(self, kind: str, text: str) -> None:
        self.say(mavlink.MAV_SEVERITY_WARNING, text, key=kind, interval=1.0)

    def load(self) -> float:
        el = time.monotonic() - self.wall0
        return self.stats.busy_s / el if el > 0 else 0.0

    def _gcs_heard(self) -> None:
        self.gcs_t = self._now()

    def _gcs_status(self) -> GcsStatus:
        d = self.cs.last_diag
        p = self.params
        action = max((int(action_of(p, tr)) for tr in self.sup_active), default=0)
        return GcsStatus(self.armed, self.nav_lost, self.nav_lost or bool(self.sup_active),
                         int(p.ctrl_type), self.plant.decoder.counts,
                         self.plant.decoder.datagrams, self.plant.dropped,
                         None if self.lockstep else self.load(), self.last_sample, self.cmd,
                         self.plant.fin_angle, d, self.cs.core.s, int(p.sb_enable), action)

    def write_ready(self) -> None:
        """The ready file (``{plant_port, gcs_port, pid}``), once both ports are bound."""
        if not self.rc.ready_file:
            return
        info = {"plant_port": self.plant.ep.port, "gcs_port": self.gcs.ep.port,
                "pid": os.getpid()}
        tmp = self.rc.ready_file + ".tmp"
        with open(tmp, "w") as f:
            json.dump(info, f)
        os.replace(tmp, self.rc.ready_file)

    def _progress(self) -> None:
        now = time.monotonic()
        if now < self._progress_next or not self.rc.progress_file:
            return
        self._progress_next = now + 0.5
        text = json.dumps({"t": self.t_usec * 1e-6, "steps": self.stats.steps,
                           "wall": now - self.wall0})
        safe_write_quiet(self.rc.progress_file, text)  # display only: a full disk skips it

    # --- arming, parameters --------------------------------------------------------------
    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if not force and (self.nav_lost or self.last_sample is None):
            return False, "no fresh sensor data"
        self.armed = True
        self.say(mavlink.MAV_SEVERITY_NOTICE, "armed")
        sup, evs = clear_latched(self.cs.sup, self._now())
        self.cs = self.cs._replace(sup=sup)
        for e in evs:  # re-arming is the operator's explicit recovery of latched failsafes
            self._sup_event(e)
        return True, ""

    def disarm(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self.say(mavlink.MAV_SEVERITY_NOTICE, f"disarmed ({why}): fin neutral")

    def set_param(self, name: str, value: float, source: str = "",
                  deny: str | None = None) -> tuple[bool, str]:
        """A parameter change asked at run time (a ground station: ``source`` its address and
        MAVLink ids; a mode change: the mode). Returns (accepted, text). Refused: an unknown
        name, a value the table refuses, CTRL_RATE_HZ, a ``reset`` row while armed, an
        ``armed_lock`` row while armed unless GCS_ARMED_EDIT = 1 (docs/gcs.md, "Parameters"),
        or ``deny`` (a reason given by the port, e.g. an unsigned PARAM_SET under
        GCS_REQ_SIGN). Every change, accepted or refused, is recorded (:meth:`_param_change`)."""
        d = PARAM_TABLE.get(name)
        if d is None:
            return False, f"unknown parameter {name!r}"
        old = self.params[name]
        ok, text = self._try_set(d, name, value, old, deny)
        self._param_change(name, old, value, source, ok, "" if ok else text)
        return ok, text

    def _param_change(self, name: str, old: float, new: float, source: str, ok: bool,
                      why: str) -> None:
        """Record one parameter change (the event log and summary.json ``param_changes``:
        the first and the last MAX_PARAM_CHANGES / 2 of them, and the totals)."""
        try:
            new_v = float(new)
        except (TypeError, ValueError):
            new_v = math.nan
        if old == new_v and ok:
            return  # setting the value it has (a GCS re-sending its table): no change
        rec = {"t": self._now(), "name": name, "old": old,
               "new": new_v if math.isfinite(new_v) else repr(new_v),
               "source": source or "runtime", "accepted": ok}
        if not ok:
            rec["reason"] = why
        pc = self.param_changes
        pc["accepted" if ok else "refused"] += 1
        if len(pc["first"]) < MAX_PARAM_CHANGES // 2:
            pc["first"].append(rec)
        else:
            pc["last"].append(rec)
        if pc["accepted"] + pc["refused"] <= MAX_PARAM_EVENTS:
            verdict = "set" if ok else f"refused ({why})"
            self.event(mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING,
                       f"param {name} {old:g} -> {new_v:g} {verdict} from "
                       f"{rec['source']}"[:200])

    def param_change_list(self) -> list[dict]:
        """The recorded parameter changes, in order (summary.json ``param_changes``)."""
        return self.param_changes["first"] + list(self.param_changes["last"])

    def _try_set(self, d, name: str, value: float, old: float,
                 deny: str | None) -> tuple[bool, str]:
        try:
            v = d.check(value)
            if deny:
                return False, f"{name}: {deny}"
            if name == "CTRL_RATE_HZ" and v != old:
                return False, "CTRL_RATE_HZ is set at start only (the plant shares the period)"
            if d.reset and v != old and self.armed:  # a mid-flight re-initialisation: no
                return False, f"{name} re-initialises the adaptive state: disarm first"
            if d.armed_lock and v != old and self.armed and not self.params.gcs_armed_edit:
                return False, (f"{name} is a safety parameter: disarm first "
                               f"(or GCS_ARMED_EDIT = 1 before arming)")
            new = self.params.replace(**{name: v})
        except ParamError as exc:
            return False, str(exc)
        text = ""
        self.params = new
        self._configure(new)
        if d.reset and v != old:
            self.cs = self.cs._replace(core=core.initial_state(self.cfg, s0=self.cs.core.s),
                                       last_diag=None)
            text = f"{name} = {v:g}: adaptive estimates reset"
            if name == "CTRL_TYPE":
                text = f"controller {core.CONTROLLERS[int(v)]}: estimates reset"
        return True, text

    # --- the plant port's callbacks ------------------------------------------------------
    def _on_sample(self, smp: Sample) -> None:
        self.last_valid_wall = time.monotonic()
        if self.nav_lost:
            self.nav_lost = False
            self.say(mavlink.MAV_SEVERITY_NOTICE, "sensor data back: failsafe cleared")
        self.pending = smp
        if self.lockstep:
            self.step(smp)

    def _on_invalid(self, tu: int, addr) -> None:
        """An invalid sample from the plant itself (lockstep): the cycle runs without a sample
        (the supervisor on the held command) and the answer keeps the protocol going."""
        self.stats.answered_invalid += 1
        k = int(round((tu - self.t_off_usec) / (self.h * 1e6)))
        o = self._cycle(CycleInput(None, armed=self.armed, nav_ok=not self.nav_lost,
                                   servo=self._servo_report(k * self.h),
                                   gcs_link=self.gcs.targets_known(), gcs_t=self.gcs_t,
                                   held_cmd=self.cmd, t=k * self.h), k * self.h, k)
        self.plant.answer(tu, o.command, self.armed, addr)

    def _on_repeat(self, tu: int, addr) -> None:
        self.plant.answer(tu, self.last_answer, self.armed, addr)

    def _on_resync(self, old_usec: int, new_usec: int) -> None:
        """A time jump confirmed by the plant port: the sample of ``new_usec`` is the new time
        base. Lockstep: the control time goes on by one period (t = k h stays continuous, the
        supervisor's ages are unchanged); real time: the next step integrates over h."""
        if self.lockstep:
            self.t_off_usec = new_usec - (self.t_usec + time_usec_of(1, self.h))
        self._resynced = True

    # --- one control step ------------------------------------------------------------------
    def _servo_report(self, t: float) -> ServoReport | None:
        servo = self.servo
        if servo is None:
            return None
        servo.poll(t)
        return ServoReport(servo.t_status, servo.fin_angle_rad or 0.0, servo.fault,
                           servo.conflict)

    def _cycle(self, inp: CycleInput, t: float, k: int):
        """Run the cycle and publish what it decided (events, disarm, the servo command)."""
        self.cs, o = cycle(self.cc, self.cs, inp)
        dec = o.decision
        for e in dec.events:
            self._sup_event(e)
        if dec.events:  # what SURFACE flies on (autopilot.fallback.surface_basis), each once
            b = self.cs.sup.surface_basis
            if b and b not in self.surface_bases:
                self.surface_bases.append(b)
        for e in o.bottom_events:
            self._bottom_event(e)
        if dec.active != self.sup_active:
            self.sup_active = dec.active
            self.gcs.send(self.gcs.heartbeat())
        if o.disarm:
            self.disarm("failsafe: " + ", ".join(sorted(tr.name for tr in dec.active)))
        if o.nan_blocked:
            self.stats.nan_blocked += 1
        if self.servo is not None:
            self.servo.send_command(o.command, t, step=k, enable=True)
        self.step_k = k + 1
        return o

    def step(self, smp: Sample, dt: float | None = None, now: float | None = None) -> None:
        """One cycle on a valid sample; ``dt`` [s]: the measured period (real time) or None;
        ``now`` [s]: real time, the control clock at this tick (None: read it)."""
        pc = time.thread_time  # CPU time: excludes the time the peer preempts this process
        c0 = pc()
        h = self.h
        tu = smp.time_usec
        port = self.plant
        if self.lockstep:
            tc = tu - self.t_off_usec
            k = int(round(tc / (h * 1e6)))
            t = k * h
            self.t_usec = tc
        else:
            t = self._now() if now is None else now
            k = self.step_k
            self.t_usec = tu
            if self._resynced:
                dt, self._resynced = None, False
        self.last_sample = smp
        m = core.Measurement(t, smp.x, smp.z, smp.theta, smp.u, smp.w, smp.q)
        rng = None
        if port.range_msgs:  # the readings that came with this sample, on the plant's clock
            if not self.lockstep:
                t_ref = tu * 1e-6
            elif self.t_off_usec == 0:
                t_ref = t
            else:
                t_ref = round(tu / (h * 1e6)) * h
            rng = port.take_ranges(t_ref, self.ranges, ms_slack=not self.lockstep)
        o = self._cycle(CycleInput(m, port.fin_angle, self.armed, not self.nav_lost, dt,
                                   self._servo_report(t), self.gcs.targets_known(), self.gcs_t,
                                   ranges=rng), t, k)
        c1 = pc()
        cmd = o.command
        self.cmd = cmd
        self.last_answer = cmd
        row = o.row
        if not self.lockstep:  # the log's t: the sample's time stamp (module doc, "Clocks")
            row = row._replace(t=tu * 1e-6)
        # the row first: a stop (SIGTERM) between the two never leaves a command sent without
        # its row in the log
        self.rec.row(row)
        port.answer(tu, cmd, self.armed)
        c2 = pc()
        self.gcs.telemetry(self.t_usec if self.lockstep else self._wall_us())
        c3 = pc()
        tm = self.stats.timing
        tm["core"] += c1 - c0
        tm["send"] += c2 - c1  # the row (buffered) and the answer
        tm["log_telemetry"] += c3 - c2
        self.stats.steps += 1
        self.stats.busy_s += c3 - c0

    def _supervise_only(self, t: float) -> None:
        """Real time, a tick without a new sample: the cycle without a sample at control time
        ``t`` [s] (the supervisor on the held command; no row)."""
        o = self._cycle(CycleInput(None, armed=self.armed, nav_ok=not self.nav_lost,
                                   servo=self._servo_report(t),
                                   gcs_link=self.gcs.targets_known(), gcs_t=self.gcs_t,
                                   held_cmd=self.cmd, t=t), t, self.step_k)
        self.cmd = o.command

    def _now(self) -> float:
        """The control clock [s]: lockstep, the control time of the last sample (t = k h);
        real time, the autopilot's monotonic clock since it started."""
        return self.t_usec * 1e-6 if self.lockstep else time.monotonic() - self.wall0

    def _sup_event(self, text: str) -> None:
        self.stats.sup_events.append(text)
        sev = (mavlink.MAV_SEVERITY_CRITICAL if text.startswith("FAILSAFE")
               else mavlink.MAV_SEVERITY_NOTICE)
        self.say(sev, text[:100])

    def _bottom_event(self, text: str) -> None:
        self.stats.bottom_events.append(text)
        sev = (mavlink.MAV_SEVERITY_NOTICE if " -> TRACK " in text
               else mavlink.MAV_SEVERITY_WARNING)
        self.say(sev, text[:100])

    def _wall_us(self) -> int:
        return int((time.monotonic() - self.wall0) * 1e6)

    # --- failsafe / stall ------------------------------------------------------------------
    def check_sensors(self) -> None:
        """The runtime's wall-clock sensor watchdog and the lockstep stall; also flushes the
        log (at least every FLUSH_S). Raises :class:`Stalled`."""
        self.rec.maybe_flush()
        if self.contact_wall is None:
            if not self.plant.heard:
                return  # waiting for the plant: no failsafe and no stall before first contact
            self.contact_wall = time.monotonic()
            if self.last_sample is None:
                self.last_valid_wall = self.contact_wall
        age = time.monotonic() - self.last_valid_wall
        if not self.nav_lost and age > self.rc.sensor_timeout:
            self.nav_lost = True
            self.stats.nav_failsafes += 1
            self.cmd = 0.0
            self.plant.release()  # a restarted plant may lock on again
            what = "no valid sensor data" if self.last_sample is not None else "no sensor data yet"
            # (the address only: the plant's ids stay bound, plant_port)
            self.say(mavlink.MAV_SEVERITY_CRITICAL,
                     f"sensor failsafe: {what} for {age:.2f} s; fin neutral")
            self.gcs.send(self.gcs.heartbeat())
        if self.nav_lost:
            # wall-clock telemetry while the plant (and so the simulation time) is gone
            self.gcs.telemetry(self._wall_us(), self._fs_sched, ("HEARTBEAT", "SYS_STATUS", "FIN"))
        st = self.rc.stall_timeout
        if self.lockstep and st > 0 and age > st:
            lt = self.plant.last_time_usec
            last = f"last sample t = {lt * 1e-6:.3f} s" if lt >= 0 else "no sample ever received"
            raise Stalled(
                f"no valid data from the plant on UDP port {self.plant.ep.port} for {age:.1f} s "
                f"({last}); is auv-plant running?"
            )

    def _service(self, timeout: float, gcs: bool = True) -> None:
        """Wait up to ``timeout`` s for input on either port (the plant's only without ``gcs``)
        and handle what came."""
        # the GCS socket only while its tick's budget lasts (a flood cannot make the wait spin)
        socks = (self.plant.ep.sock, self.gcs.ep.sock) if gcs and self.gcs.rx_open else \
            (self.plant.ep.sock,)
        r, _, _ = select.select(socks, [], [], max(0.0, timeout))
        if not r:
            return
        pc = time.thread_time
        for s in r:
            if s is self.plant.ep.sock:
                c0 = pc()
                b0 = self.stats.busy_s
                for msgs, addr in self.plant.ep.recv():
                    self.plant.messages(msgs, addr)
                own = (pc() - c0) - (self.stats.busy_s - b0)  # receive + decode + checks, not the step
                self.stats.timing["decode"] += own
                self.stats.busy_s += own
            else:
                self._service_gcs()

    def _service_gcs(self) -> None:
        """Handle what waits on the GCS port (non-blocking)."""
        self._gcs_served = True
        self.gcs.poll()

    def _announce_wait(self) -> None:
        self.event(mavlink.MAV_SEVERITY_INFO,
                   f"waiting for the plant on UDP port {self.plant.ep.port}")

    # --- loops -----------------------------------------------------------------------------
    def run_lockstep(self) -> None:
        """Block on the plant port (one recvfrom per sample, SO_RCVTIMEO, no select); the GCS
        port and the sensor/stall checks are serviced every ``LOCKSTEP_POLL_S`` of wall time and
        whenever the plant is silent for the receive timeout."""
        mono = time.monotonic
        pc = time.thread_time
        self._announce_wait()
        gc.collect()
        gc.freeze()  # the start-up heap (modules, tables) is never scanned again
        self.last_valid_wall = mono()
        tick = min(0.1, self.rc.sensor_timeout / 4)
        ep = self.plant.ep
        ep.set_recv_timeout(min(tick, LOCKSTEP_WAIT_S))
        recv_wait = ep.recv_wait_raw
        handle = self.plant.datagram
        port = self.plant
        timing = self.stats.timing
        n_steps = int(round(self.rc.duration_s / self.h)) if self.rc.duration_s > 0 else None
        next_poll = 0.0
        while not self.done:
            c0 = pc()
            b0 = self.stats.busy_s
            got = recv_wait()
            if got is not None:
                handle(got[0], got[1])
                own = (pc() - c0) - (self.stats.busy_s - b0)  # receive + decode + checks, not the step
                timing["decode"] += own
                self.stats.busy_s += own
                if port.done:
                    self.done = True
                    self.done_reason = "plant finished the scenario"
            if n_steps is not None and self.stats.steps >= n_steps:
                self.done = True
                self.done_reason = "scenario duration reached"
                break
            now = mono()
            if got is None or now >= next_poll:
                next_poll = now + LOCKSTEP_POLL_S
                self.gcs.tick()  # lockstep: a GCS tick per poll (at most every LOCKSTEP_POLL_S)
                self._service_gcs()
                self.check_sensors()
                self._progress()
        self._linger()

    def _linger(self, seconds: float = 1.0) -> None:
        """After the last step, answer re-sent samples until the plant's end-of-run heartbeat
        (at most ``seconds``), so a lost last answer cannot stall the plant."""
        end = time.monotonic() + seconds
        self.plant.done = False
        while not self.plant.done and time.monotonic() < end:
            self.gcs.tick()
            self._service(0.02)
        self.done = True

    def _wait_until(self, deadline: float) -> None:
        """Service the ports until ``deadline`` (monotonic s): select() until SPIN_S before it,
        then spin (a select timeout wakes up to a scheduler tick late)."""
        mono = time.monotonic
        while True:
            left = deadline - mono()
            if left <= 0:
                return
            if left > SPIN_S:
                self._service(left - SPIN_S)
            else:  # the spin before the deadline: no GCS work there (it could make the step
                # late) unless the tick had no other chance (a period shorter than SPIN_S)
                self._service(0.0, gcs=not self._gcs_served)

    def _set_rt_priority(self) -> int:
        """SCHED_FIFO at ``rt_priority`` (as an autopilot runs on its vehicle); 0 when not asked
        or refused (the refusal is an event and one line on stderr, the loop still runs)."""
        prio = self.rc.rt_priority
        if prio <= 0:
            return 0
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except (OSError, AttributeError) as exc:
            text = f"real-time priority {prio} refused ({exc}); running at the default policy"
            print(f"auv-autopilot: warning: {text}", file=sys.stderr, flush=True)
            self.event(mavlink.MAV_SEVERITY_WARNING, text)
            return 0
        return prio

    def run_realtime(self) -> None:
        h = self.h
        self.pending = None
        last_used = -1
        lateness: list[float] = []
        periods: list[float] = []
        overruns = 0
        overrun_at: list[float] = []  # wall s since the loop started (the first 20)
        skipped = 0
        held = 0
        unsampled = 0  # ticks the supervisor ran without a sample
        n_limit = int(round(self.rc.duration_s / h)) if self.rc.duration_s > 0 else None
        self._announce_wait()
        rt_prio = self._set_rt_priority()
        gc.collect()
        gc.freeze()  # what exists now is never scanned again
        gc_was = gc.isenabled()
        gc.disable()  # no collector pause inside the loop (the loop makes no reference cycles)
        start = time.monotonic()
        self.last_valid_wall = start
        nxt = start + h
        last_wake = None
        last_step_wake = None
        ticks = 0
        try:
            while not self.done and (n_limit is None or ticks < n_limit):
                self._wait_until(nxt)
                wake = time.monotonic()
                lateness.append(wake - nxt)
                if last_wake is not None:
                    periods.append(wake - last_wake)
                last_wake = wake
                ticks += 1
                self.check_sensors()
                smp = self.pending
                now = wake - self.wall0  # the control clock
                if smp is not None and smp.time_usec != last_used and not self.nav_lost:
                    last_used = smp.time_usec
                    dt, clamped = measured_period(wake, last_step_wake, h)
                    self.stats.dt_clamped += clamped
                    last_step_wake = wake
                    self.step(smp, dt, now)
                else:
                    held += 1
                    if self.nav_lost:
                        self.cmd = 0.0
                    if self.contact_wall is not None:  # after first contact: supervise
                        unsampled += 1
                        self._supervise_only(now)
                    self.gcs.telemetry(self._wall_us())
                if self.plant.done:
                    self.done = True
                    self.done_reason = "plant finished the scenario"
                self.gcs.tick()  # this tick's parameter stream share; a new receive budget
                self._gcs_served = False
                self._progress()
                nxt += h
                end = time.monotonic()
                if end > nxt:  # the work of this tick ran past the next deadline
                    missed = int((end - nxt) / h) + 1
                    overruns += 1
                    if len(overrun_at) < 20:
                        overrun_at.append(round(end - start, 4))
                    skipped += missed - 1
                    nxt += (missed - 1) * h
        finally:
            if gc_was:
                gc.enable()
            gc.unfreeze()
        lat = np.array(lateness) * 1e6
        per = np.array(periods) * 1e6
        pct = lambda a: ({"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),  # noqa: E731
                          "max": float(a.max())} if len(a) else {})
        self.stats.realtime = {
            "ticks": ticks,
            "overruns": overruns,
            "ticks_skipped": skipped,
            "overrun_at_wall_s": overrun_at,
            "ticks_without_new_sample": held,
            "supervised_without_sample": unsampled,
            "dt_clamped": self.stats.dt_clamped,
            "sched_fifo_priority": rt_prio,
            "wake_lateness_us": pct(lat),
            "period_us": pct(per),
            "period_jitter_us": pct(np.abs(per - h * 1e6)) if len(per) else {},
            "wall_s": time.monotonic() - start,
        }

    # --- outputs ---------------------------------------------------------------------------
    def summary(self, wall: float, exit_reason: str) -> dict:
        st = self.cs.core
        p = self.cfg.params
        bottom = (p, st.sb, self.stats.bottom_events) if p.sb_enable else None
        out = self.rec.summary(self.h, st.rejected, st.nonfinite, p.fin_dc_max_deg,
                               bottom=bottom)
        n = self.stats.steps
        out["runtime"] = {
            "clock": self.rc.clock,
            "core": self.rc.core_impl,
            "wall_s": wall,
            "rtf": (n * self.h / wall) if (wall > 0 and self.lockstep) else None,
            "armed_at_end": self.armed,
            "failsafe_events": self.stats.nav_failsafes,
            "failsafe_at_end": self.nav_lost,
            "nan_commands_blocked": self.stats.nan_blocked,
            "exit_reason": exit_reason,
            "plant_port": self.plant.ep.port,
            "gcs_port": self.gcs.ep.port,
            "signing": self.gcs.signing,
            "plant_signing": self.plant.decoder.signing is not None,
        }
        if n:
            out["timing_us_per_step"] = {k: v / n * 1e6 for k, v in self.stats.timing.items()}
        if self.stats.realtime:
            out["realtime"] = self.stats.realtime
        dg = self.gcs.ep.decoder
        plant = self.plant.stats()
        plant.update(invalid_samples_answered=self.stats.answered_invalid)
        out["link"] = {
            "plant": plant,
            "gcs": {"datagrams": dg.datagrams, "packets": dg.packets, "bad": dict(dg.counts),
                    "bad_total": dg.bad_total, "received_messages": self.gcs.received,
                    "sent": dict(sorted(self.gcs.sent_counts.items())),
                    "tlog_only": dict(sorted(self.gcs.logged_counts.items())),
                    "telemetry_hz": dict(self.gcs.rates),
                    "signing_refused": dict(self.gcs.signing_refused),
                    "send_errors": self.gcs.ep.send_errors, "last_error": dg.last_error,
                    "rx_limit": dict(self.gcs.rx_limit),
                    "param_stream": self.gcs.params_out.stats(),
                    "ftp": {**self.gcs.services.ftp.counts,
                            "dropped_rate": self.gcs.services.ftp_dropped}},
        }
        out["param_changes"] = self.param_change_list()
        out["param_changes_total"] = {"accepted": self.param_changes["accepted"],
                                      "refused": self.param_changes["refused"]}
        out["failsafe"] = {"events": self.stats.sup_events[-200:],
                           "active_at_end": sorted(tr.name for tr in self.sup_active),
                           "transitions": self.cs.sup.transitions,
                           # what SURFACE flew on, in order (None: no surface action); a basis
                           # other than navigation names the hardware abort it needs
                           "surface_basis": "; ".join(self.surface_bases) or None}
        if self.servo is not None:
            out["servo"] = self.servo.stats()
        out["tlog_messages"] = self.tlog.count
        out["tlog_epoch_s"] = self.tlog_epoch_s  # lockstep; None: wall-clock stamps (real time)
        return out

    def write(self, wall: float, exit_reason: str) -> None:
        """Close the tlog, write log.csv and summary.json (the log first: a failure while
        summarising loses no row)."""
        self.tlog.close()
        if not self.rec.out:
            return
        try:
            summ = self.summary(wall, exit_reason)
        except Exception as exc:  # noqa: BLE001 - the log must be written whatever happens
            summ = {"summary_error": repr(exc)}
        summ["scenario"] = dict(self.rc.scenario_info)
        self.rec.write(summ)

    def close(self) -> None:
        self.rec.close()
        self.plant.ep.close()
        self.gcs.ep.close()
        if self.servo is not None:
            self.servo.close()
        if self.can_log is not None:
            self.can_log.stop()
