"""The autopilot process's loop: it gathers inputs, calls the control cycle, publishes outputs.

:class:`Autopilot` puts together the navigation port (:mod:`.nav_port`: the INS/DVL on a
vehicle, the plant in the SIL), the ground-station port (:mod:`.gcs_port`), the CAN fin servo
(:mod:`.fin_servo`, optional), the recorder (:mod:`.recorder`), the commander (:mod:`.commander`:
arming, parameters, modes) and the one control cycle (:func:`autopilot.cycle.cycle`). The
control step is written here once (:meth:`Autopilot.step` on a sample,
:meth:`Autopilot.idle_tick` without one); the two clocks that run it, lockstep and real time,
are the runners of :mod:`.runners` (:meth:`Autopilot.run_lockstep`,
:meth:`Autopilot.run_realtime`; the start-up handshake, the sensor failsafe and the
ground station's ticks are theirs); summary.json is :mod:`.report`'s.

Clocks (docs/failsafes.md, "Clocks"): every time the supervisor compares (navigation age, servo
status age, the GCS heartbeat's age, debounces) is on **one** clock, the control clock: in
lockstep the simulation time t = k h of the samples (k from time_usec, less the offset a
confirmed time jump leaves, :mod:`.nav_port`), in real time the autopilot's own monotonic clock
(s since the process started), never the peer's time stamp. In real time the log's ``t`` column
stays the sample's time stamp (what the SIL merge matches with the plant's rows); the cycle's
own time is the control clock. After a resynchronisation the first step integrates over the
nominal period h, not the jump.

Log rows go to disk as they are made (:mod:`.recorder`: buffered, flushed at least every
``FLUSH_S`` of wall time), so a SIGKILL loses at most the last second.

Bottom following (SB_ENABLE): the navigation port collects the DISTANCE_SENSOR readings that
come with a sample (:mod:`.nav_ranges`); the step decodes them at the sample's time on the
source's clock (lockstep: t = k h, exactly as the in-process loop does; real time: the sample's
time stamp, so a reading's age is counted from the sample it came with, an age within the 1 ms
step of time_boot_ms below 0 taken as 0) into a :class:`autopilot.ranges.RangeCollector` and
hands the tick's (r, age) to the cycle. The mode machine's transitions
(``CycleOutput.bottom_events``) go out as STATUSTEXT and into the events; the summary gets
:func:`autopilot.record.bottom_summary` of the process's own log (``altitude_basis``
"estimated": the process knows no true seabed).

Parameter changes asked at run time are checked and recorded by the commander
(:meth:`.Commander.set_param`).

Arming: the fin is held at neutral (0 rad) until armed (``--arm`` or the GCS), and whenever the
sensor failsafe is on. ``status`` >= 10 in the log are runtime states (:mod:`autopilot.cycle`).
"""

from __future__ import annotations

import time

from autopilot import core
from autopilot.cycle import CycleConfig, CycleInput, ServoReport, cycle, initial_cycle_state
from autopilot.params import Params
from autopilot.ranges import RangeCollector
from autopilot.supervisor import clear_latched

from . import report
from .commander import MAX_PARAM_CHANGES, MAX_PARAM_EVENTS, Commander
from .config import EXIT_STALL, LinkWrapper, RuntimeConfig, Stalled, gcs_bind_warning
from .fin_servo import FinServo
from .gcs_port import GcsCommands, GcsPort
from .links import open_links
from .mavlink_codec import Sample, mavlink, time_usec_of
from .nav_port import NavPort
from .recorder import Recorder
from .report import LoopStats
from .runners import DT_MAX, DT_MIN, LockstepRunner, RealtimeRunner, measured_period
from .tlog import Tlog, resolve_epoch

__all__ = ["Autopilot", "RuntimeConfig", "Stalled", "EXIT_STALL", "LinkWrapper",
           "measured_period", "gcs_bind_warning", "LoopStats", "DT_MIN", "DT_MAX",
           "MAX_PARAM_CHANGES", "MAX_PARAM_EVENTS"]


class Autopilot:
    """One autopilot process's loop (module doc). Raises OSError when a port cannot be bound
    or the CAN bus opened, ValueError on an unknown core or a servo setting its profile
    refuses, :class:`autopilot.params.ParamError` on bad parameters."""

    def __init__(self, rc: RuntimeConfig, wrap_links: LinkWrapper | None = None) -> None:
        self.rc = rc
        params = Params(dict(rc.params))
        self.lockstep = rc.clock == "lockstep"
        self._make_step = None
        if rc.core_impl == "c":
            from autopilot.ccore import make_c_step  # raises OSError without the C library

            self._make_step = make_c_step
        elif rc.core_impl != "python":
            raise ValueError(f"unknown core {rc.core_impl!r}: python or c")
        self.commander = Commander(
            params, now=self._now, say=self.say, event=self.event,
            nav_fresh=lambda: not (self.nav_lost or self.last_sample is None),
            on_arm=self._clear_latched, apply=self._apply_params)
        self._configure(params)
        self.cs = initial_cycle_state(self.cfg)
        self.h = self.cfg.h
        self.rec = Recorder(rc.out, three_d=rc.model == "6dof")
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
        links = open_links(rc, tlog=self.tlog, clock=self._tlog_clock, out=out,
                           params=self.params, lockstep=self.lockstep,
                           log_epoch_s=self.tlog_epoch_s, wrap_links=wrap_links,
                           t_clock=lambda: self.t_usec * 1e-6,
                           armed=lambda: self.commander.armed)
        self.servo: FinServo | None = links.servo
        self.can_log = links.can_log
        gcs_ep = links.gcs_ep
        self.nav = NavPort(links.nav_ep, lockstep=self.lockstep, on_sample=self._on_sample,
                           on_invalid=self._on_invalid, on_repeat=self._on_repeat,
                           warn=self._warn, on_resync=self._on_resync,
                           sysid=rc.plant_sysid, compid=rc.plant_compid, h=self.h,
                           dvl_tilt_rad=self.params.derived.sb_dvl_tilt_rad,
                           three_d=rc.model == "6dof")
        self.ranges = RangeCollector()  # the range readings of a step (bottom following)
        cmdr = self.commander
        # the commander's, delegated (what the ground station and the tests call)
        self.arm, self.disarm, self.set_param = cmdr.arm, cmdr.disarm, cmdr.set_param
        self.param_change_list = cmdr.param_change_list
        self.gcs = GcsPort(gcs_ep, self._gcs_status, GcsCommands(
            arm=cmdr.arm, disarm=cmdr.disarm, set_param=cmdr.set_param,
            get_param=lambda n: cmdr.params[n], heard=self._gcs_heard,
            event=lambda sev, text: self.rec.event(self._now(), sev, text),
            fly=getattr(self, "_fly", None)),
            rc.gcs_targets, rc.telemetry_hz, rc.signing_key, mission_store=rc.mission_store,
            mission_items=rc.mission_items, origin=rc.origin)
        self.stats = LoopStats()
        self.surface_bases: list[str] = []  # summary.json failsafe.surface_basis
        self.nav_lost = False  # the runtime's sensor failsafe
        self.last_sample: Sample | None = None
        self.last_valid_wall = time.monotonic()
        self.contact_wall: float | None = None  # wall time the plant was first heard
        self.last_answer = 0.0
        self.cmd = 0.0
        self.done = False
        self.done_reason = ""
        self.fs_sched: dict[str, int] = {}
        self.pending: Sample | None = None
        self.sup_active: frozenset = frozenset()
        self.gcs_t: float | None = None
        self.step_k = 0
        self.gcs_served = False  # real time: the GCS port was serviced in this tick's wait
        self.progress_next = 0.0  # monotonic s: the progress file's next rewrite
        warn = gcs_bind_warning(rc.gcs_host, rc.signing_key is not None)
        if warn:
            self.event(mavlink.MAV_SEVERITY_WARNING, warn)
        if rc.arm:
            cmdr.arm_at_start()
        self.event(mavlink.MAV_SEVERITY_INFO,
                   f"autopilot up: {core.CONTROLLERS[self.cfg.ctrl]} at "
                   f"{self.params.ctrl_rate_hz:g} Hz, {rc.clock}, {rc.core_impl} core")

    # --- the commander's (arming, parameters): delegated ------------------------------------
    @property
    def params(self) -> Params:
        """The parameters flown now (the commander's)."""
        return self.commander.params

    @property
    def armed(self) -> bool:
        """Whether the vehicle is armed (the commander's)."""
        return self.commander.armed

    @armed.setter
    def armed(self, value: bool) -> None:
        self.commander.armed = value

    def _configure(self, params: Params) -> None:
        self.cfg = core.make_config(params, None, self.rc.vehicle, self.rc.disturbance)
        step = core.step if self._make_step is None else self._make_step(self.cfg)
        self.cc = CycleConfig(self.cfg, step, supervise=True)
        if getattr(self, "nav", None) is not None:  # the DVL beams' geometry it checks
            self.nav.set_beam_tilt(params.derived.sb_dvl_tilt_rad)

    def _apply_params(self, params: Params, reset: bool) -> None:
        """The commander's accepted change: fly ``params``; ``reset``: new adaptive state."""
        self._configure(params)
        if reset:
            self.cs = self.cs._replace(core=core.initial_state(self.cfg, s0=self.cs.core.s),
                                       last_diag=None)

    def _clear_latched(self) -> None:
        """Re-arming is the operator's explicit recovery of latched failsafes."""
        sup, evs = clear_latched(self.cs.sup, self._now())
        self.cs = self.cs._replace(sup=sup)
        for e in evs:
            self._sup_event(e)

    # --- bookkeeping -------------------------------------------------------------------
    def _tlog_clock(self) -> int:
        """Lockstep: the simulated time [us] (the tlog adds the epoch); real time: wall clock."""
        if self.lockstep:
            return self.t_usec
        return int(time.time() * 1e6)

    def event(self, severity: int, text: str) -> None:
        """An event of the process's log at the control clock's time."""
        self.rec.event(self._now(), severity, text)

    def say(self, severity: int, text: str, key: str | None = None, interval: float = 0.0):
        """A STATUSTEXT (rate-limited per ``key`` to one per ``interval`` s)."""
        self.gcs.statustext(severity, text, key, interval)

    def _warn(self, kind: str, text: str) -> None:
        self.say(mavlink.MAV_SEVERITY_WARNING, text, key=kind, interval=1.0)

    def _gcs_heard(self) -> None:
        self.gcs_t = self._now()

    # --- the navigation port's callbacks ---------------------------------------------------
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
        o = self._held_cycle(k * self.h, k)
        self.nav.answer(tu, o.command, self.armed, addr)

    def _on_repeat(self, tu: int, addr) -> None:
        self.nav.answer(tu, self.last_answer, self.armed, addr)

    def _on_resync(self, old_usec: int, new_usec: int) -> None:
        """A time jump confirmed by the navigation port: the sample of ``new_usec`` is the new
        time base. Lockstep: the control time goes on by one period (t = k h stays continuous,
        the supervisor's ages are unchanged); real time: the next step integrates over h."""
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
        """Run the cycle and publish what it decided (:meth:`_publish`)."""
        self.cs, o = cycle(self.cc, self.cs, inp)
        return self._publish(o, t, k)

    def _publish(self, o, t: float, k: int):
        """What a cycle's output ``o`` decided: events, disarm, the servo command."""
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
            self._send_servo(o, t, k)
        self.step_k = k + 1
        return o

    def _send_servo(self, o, t: float, k: int) -> None:
        """The CAN servo's command of step ``k`` at ``t`` [s]: the elevator pair's."""
        self.servo.send_command(o.command, t, step=k, enable=True)

    def step(self, smp: Sample, dt: float | None = None, now: float | None = None) -> None:
        """One cycle on a valid sample; ``dt`` [s]: the measured period (real time) or None;
        ``now`` [s]: real time, the control clock at this tick (None: read it)."""
        pc = time.thread_time  # CPU time: excludes the time the peer preempts this process
        c0 = pc()
        h = self.h
        tu = smp.time_usec
        port = self.nav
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
        rng = None
        if port.range_msgs:  # the readings that came with this sample, on the source's clock
            if not self.lockstep:
                t_ref = tu * 1e-6
            elif self.t_off_usec == 0:
                t_ref = t
            else:
                t_ref = round(tu / (h * 1e6)) * h
            rng = port.take_ranges(t_ref, self.ranges, ms_slack=not self.lockstep)
        o = self._cycle(self._sample_input(smp, t, dt, rng), t, k)
        c1 = pc()
        cmd = o.command
        self.cmd = cmd
        self.last_answer = cmd
        row = o.row
        if not self.lockstep:  # the log's t: the sample's time stamp (module doc, "Clocks")
            row = (tu * 1e-6, *row[1:]) if type(row) is tuple else row._replace(t=tu * 1e-6)
        # the row first: a stop (SIGTERM) between the two never leaves a command sent without
        # its row in the log
        self.rec.row(row)
        port.answer(tu, cmd, self.armed)
        c2 = pc()
        self.gcs.telemetry(self.t_usec if self.lockstep else self.wall_us())
        c3 = pc()
        tm = self.stats.timing
        tm["core"] += c1 - c0
        tm["send"] += c2 - c1  # the row (buffered) and the answer
        tm["log_telemetry"] += c3 - c2
        self.stats.steps += 1
        self.stats.busy_s += c3 - c0

    def _sample_input(self, smp: Sample, t: float, dt: float | None, rng) -> CycleInput:
        """The cycle's input of a valid sample at control time ``t`` [s]."""
        m = core.Measurement(t, smp.x, smp.z, smp.theta, smp.u, smp.w, smp.q)
        return CycleInput(m, self.nav.fin_angle, self.armed, not self.nav_lost, dt,
                          self._servo_report(t), self.gcs.targets_known(), self.gcs_t,
                          ranges=rng)

    def idle_tick(self, now: float) -> bool:
        """Real time, a tick without a new sample at control time ``now`` [s]: the held
        command (0 under the sensor failsafe), after first contact the supervisor on it, the
        telemetry. Returns whether the supervisor ran."""
        if self.nav_lost:
            self.cmd = 0.0
        supervised = self.contact_wall is not None  # after first contact: supervise
        if supervised:
            self.cmd = self._held_cycle(now, self.step_k).command
        self.gcs.telemetry(self.wall_us())
        return supervised

    def _held_cycle(self, t: float, k: int):
        """The cycle without a sample at control time ``t`` [s], step ``k``: the supervisor on
        the held command (no row); its output."""
        return self._cycle(CycleInput(None, armed=self.armed, nav_ok=not self.nav_lost,
                                      servo=self._servo_report(t),
                                      gcs_link=self.gcs.targets_known(), gcs_t=self.gcs_t,
                                      held_cmd=self.cmd, t=t), t, k)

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

    def wall_us(self) -> int:
        """The wall clock [us] since the loop started (telemetry without a sample)."""
        return int((time.monotonic() - self.wall0) * 1e6)

    def service_gcs(self) -> None:
        """Handle what waits on the GCS port (non-blocking)."""
        self.gcs_served = True
        self.gcs.poll()

    _service_gcs = service_gcs  # (the name the tests call)

    # --- the clocks (runners), outputs -----------------------------------------------------
    def run_lockstep(self) -> None:
        """Fly on the lockstep clock (:class:`.runners.LockstepRunner`). Raises Stalled."""
        LockstepRunner(self).run()

    def run_realtime(self) -> None:
        """Fly on the real-time clock (:class:`.runners.RealtimeRunner`)."""
        RealtimeRunner(self).run()

    # the outputs are report's functions of the loop (as methods: self is the loop)
    summary = report.summary
    load = report.load
    _gcs_status = report.gcs_status
    write = report.write
    write_ready = report.write_ready
    progress = report.progress

    def close(self) -> None:
        """Close the recorder, both ports, the servo link and the CAN log."""
        self.rec.close()
        self.nav.ep.close()
        self.gcs.ep.close()
        if self.servo is not None:
            self.servo.close()
        if self.can_log is not None:
            self.can_log.stop()
