"""The two clocks of the autopilot process: small runners around the one control step.

The control step (:meth:`autopilot.runtime.loop.Autopilot.step`, the cycle on a sample, and
:meth:`~autopilot.runtime.loop.Autopilot.idle_tick`, a tick without one) is written once, in
the loop; a runner only decides when it runs and measures how well it kept time:

* **lockstep** (:class:`LockstepRunner`, the SIL default, as PX4's lockstep): one cycle per
  navigation sample, on the sample's time t = k h (k = round(time_usec / (h 1e6)), so t is
  computed exactly as the in-process loop does), answered at once with HIL_ACTUATOR_CONTROLS
  echoing the sample's time_usec. Deterministic and as fast as the round trip allows. It
  blocks on the navigation port (one recvfrom per sample, SO_RCVTIMEO, no select); the GCS
  port and the sensor/stall checks are serviced every ``LOCKSTEP_POLL_S`` of wall time and
  whenever the source is silent for the receive timeout.
* **real time** (:class:`RealtimeRunner`): a monotonic-clock loop at CTRL_RATE_HZ that runs
  the cycle on the newest sample received since the last tick; a tick with none new runs the
  cycle without a sample (the supervisor on the held command: its SENSOR trigger sees
  *missing* data too). The core integrates over the **measured** period since its last step,
  clamped to [DT_MIN h, DT_MAX h] (:func:`measured_period`, as PX4's rate controllers do;
  clamps are counted), so a skipped tick does not slow the adaptation down. Overruns (work
  that ends after the next deadline, or ticks skipped), the wake-up lateness and the period
  are reported as percentiles (p50, p99, max; summary.json ``realtime``). The wait sleeps
  until ``SPIN_S`` before the deadline and spins the rest, and the cyclic garbage collector is
  off during the loop (the heap is frozen at start): both keep the period jitter well under a
  millisecond on a loaded 2-core machine.

Start-up handshake: before anything has arrived from a plant, the autopilot waits for it without
a timeout (fin neutral, no failsafe, an event says it waits): a peer that is still starting (a
slow import in a User-Mode Linux guest) cannot make it give up. From the first datagram on,
the sensor failsafe (no valid sample for ``sensor_timeout`` wall seconds: fin neutral,
STATUSTEXT, HEARTBEAT CRITICAL) and, in lockstep, the stall exit (none for ``stall_timeout``:
:class:`autopilot.runtime.config.Stalled`, exit status 3 with a one-line reason) apply. The
harness (``auv-sil``) bounds the start-up of its children itself.

Ground station (docs/gcs.md, "Flooding and limits"):
:meth:`autopilot.runtime.gcs_port.GcsPort.tick` once per control tick (real time: after the
step; lockstep: at each service of the GCS port, at most every ``LOCKSTEP_POLL_S``) sends that tick's share of the parameter stream and opens a new receive
budget in packets and bytes; once it is spent the GCS socket is left out of the wait until the
next tick, so no GCS input can lengthen a tick or make the wait spin.
"""

from __future__ import annotations

import gc
import logging
import os
import select
import sys
import time
from typing import TYPE_CHECKING

import numpy as np

from .config import Stalled
from .mavlink_codec import mavlink

if TYPE_CHECKING:
    from .loop import Autopilot

__all__ = ["LockstepRunner", "RealtimeRunner", "measured_period", "DT_MIN", "DT_MAX",
           "LOCKSTEP_WAIT_S", "LOCKSTEP_POLL_S", "SPIN_S"]

log = logging.getLogger(__name__)

#: lockstep: longest block on the navigation port [s]; GCS port / sensor checks at least this
#: often
LOCKSTEP_WAIT_S = 0.005
LOCKSTEP_POLL_S = 0.001
#: real time: the last part of each wait is spun, not slept [s]
SPIN_S = 0.0015
#: the measured period given to the core is clamped to [DT_MIN, DT_MAX] x h
DT_MIN, DT_MAX = 0.5, 2.0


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


def _n_steps(ap: Autopilot) -> int | None:
    """The steps (lockstep) or ticks (real time) of the scenario's duration (None: no limit)."""
    return int(round(ap.rc.duration_s / ap.h)) if ap.rc.duration_s > 0 else None


class _Runner:
    """What both clocks share: the sensor watchdog and the stall, servicing the ports, the
    start-up event. ``ap`` is the loop whose step the runner runs."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap

    def announce_wait(self) -> None:
        """The event that the loop waits for the navigation source."""
        ap = self.ap
        ap.event(mavlink.MAV_SEVERITY_INFO, f"waiting for the plant on UDP port {ap.nav.ep.port}")

    def check_sensors(self) -> None:
        """The runtime's wall-clock sensor watchdog and the lockstep stall; also flushes the
        log (at least every FLUSH_S). Raises :class:`autopilot.runtime.config.Stalled`."""
        ap = self.ap
        ap.rec.maybe_flush()
        if ap.contact_wall is None:
            if not ap.nav.heard:
                return  # waiting for the plant: no failsafe and no stall before first contact
            ap.contact_wall = time.monotonic()
            if ap.last_sample is None:
                ap.last_valid_wall = ap.contact_wall
        age = time.monotonic() - ap.last_valid_wall
        if not ap.nav_lost and age > ap.rc.sensor_timeout:
            ap.nav_lost = True
            ap.stats.nav_failsafes += 1
            ap.cmd = 0.0
            ap.nav.release()  # a restarted plant may lock on again
            what = "no valid sensor data" if ap.last_sample is not None else "no sensor data yet"
            # (the address only: the source's ids stay bound, nav_port)
            ap.say(mavlink.MAV_SEVERITY_CRITICAL,
                   f"sensor failsafe: {what} for {age:.2f} s; fin neutral")
            ap.gcs.send(ap.gcs.heartbeat())
        if ap.nav_lost:
            # wall-clock telemetry while the plant (and so the simulation time) is gone
            ap.gcs.telemetry(ap.wall_us(), ap.fs_sched, ("HEARTBEAT", "SYS_STATUS", "FIN"))
        st = ap.rc.stall_timeout
        if ap.lockstep and st > 0 and age > st:
            lt = ap.nav.last_time_usec
            last = f"last sample t = {lt * 1e-6:.3f} s" if lt >= 0 else "no sample ever received"
            raise Stalled(
                f"no valid data from the plant on UDP port {ap.nav.ep.port} for {age:.1f} s "
                f"({last}); is auv-plant running?"
            )

    def service(self, timeout: float, gcs: bool = True) -> None:
        """Wait up to ``timeout`` s for input on either port (the navigation port's only
        without ``gcs``) and handle what came."""
        ap = self.ap
        nav = ap.nav
        nav_sock = nav.ep.sock
        # the GCS socket only while its tick's budget lasts (a flood cannot make the wait spin)
        socks = (nav_sock, ap.gcs.ep.sock) if gcs and ap.gcs.rx_open else (nav_sock,)
        r, _, _ = select.select(socks, [], [], max(0.0, timeout))
        if not r:
            return
        pc = time.thread_time
        stats = ap.stats
        for s in r:
            if s is nav_sock:
                c0 = pc()
                b0 = stats.busy_s
                for msgs, addr in nav.ep.recv():
                    nav.messages(msgs, addr)
                own = (pc() - c0) - (stats.busy_s - b0)  # receive + decode + checks, not the step
                stats.timing["decode"] += own
                stats.busy_s += own
            else:
                ap.service_gcs()


class LockstepRunner(_Runner):
    """The lockstep clock: a step per navigation sample (module doc). Raises
    :class:`autopilot.runtime.config.Stalled` from the stall check."""

    def run(self) -> None:
        """Fly until the source finishes, the duration is reached or a stall; then linger."""
        ap = self.ap
        mono = time.monotonic
        pc = time.thread_time
        self.announce_wait()
        gc.collect()
        gc.freeze()  # the start-up heap (modules, tables) is never scanned again
        ap.last_valid_wall = mono()
        tick = min(0.1, ap.rc.sensor_timeout / 4)
        ep = ap.nav.ep
        ep.set_recv_timeout(min(tick, LOCKSTEP_WAIT_S))
        recv_wait = ep.recv_wait_raw
        handle = ap.nav.datagram
        port = ap.nav
        stats = ap.stats
        timing = stats.timing
        n_steps = _n_steps(ap)
        next_poll = 0.0
        while not ap.done:
            c0 = pc()
            b0 = stats.busy_s
            got = recv_wait()
            if got is not None:
                handle(got[0], got[1])
                own = (pc() - c0) - (stats.busy_s - b0)  # receive + decode + checks, not the step
                timing["decode"] += own
                stats.busy_s += own
                if port.done:
                    ap.done = True
                    ap.done_reason = "plant finished the scenario"
            if n_steps is not None and stats.steps >= n_steps:
                ap.done = True
                ap.done_reason = "scenario duration reached"
                break
            now = mono()
            if got is None or now >= next_poll:
                next_poll = now + LOCKSTEP_POLL_S
                ap.gcs.tick()  # lockstep: a GCS tick per poll (at most every LOCKSTEP_POLL_S)
                ap.service_gcs()
                self.check_sensors()
                ap.progress()
        self.linger()

    def linger(self, seconds: float = 1.0) -> None:
        """After the last step, answer re-sent samples until the source's end-of-run heartbeat
        (at most ``seconds``), so a lost last answer cannot stall the plant."""
        ap = self.ap
        end = time.monotonic() + seconds
        ap.nav.done = False
        while not ap.nav.done and time.monotonic() < end:
            ap.gcs.tick()
            self.service(0.02)
        ap.done = True


class RealtimeRunner(_Runner):
    """The real-time clock: a tick every h on the monotonic clock (module doc); its figures
    go to ``ap.stats.realtime``."""

    def wait_until(self, deadline: float) -> None:
        """Service the ports until ``deadline`` (monotonic s): select() until SPIN_S before it,
        then spin (a select timeout wakes up to a scheduler tick late)."""
        ap = self.ap
        mono = time.monotonic
        while True:
            left = deadline - mono()
            if left <= 0:
                return
            if left > SPIN_S:
                self.service(left - SPIN_S)
            else:  # the spin before the deadline: no GCS work there (it could make the step
                # late) unless the tick had no other chance (a period shorter than SPIN_S)
                self.service(0.0, gcs=not ap.gcs_served)

    def set_rt_priority(self) -> int:
        """SCHED_FIFO at ``rt_priority`` (as an autopilot runs on its vehicle); 0 when not asked
        or refused (the refusal is an event and one line on stderr, the loop still runs)."""
        ap = self.ap
        prio = ap.rc.rt_priority
        if prio <= 0:
            return 0
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        except (OSError, AttributeError) as exc:
            text = f"real-time priority {prio} refused ({exc}); running at the default policy"
            print(f"auv-autopilot: warning: {text}", file=sys.stderr, flush=True)
            ap.event(mavlink.MAV_SEVERITY_WARNING, text)
            return 0
        return prio

    def run(self) -> None:
        """Tick every h until done or the duration's ticks; the figures into
        ``ap.stats.realtime``."""
        ap = self.ap
        h = ap.h
        stats = ap.stats
        ap.pending = None
        last_used = -1
        lateness: list[float] = []
        periods: list[float] = []
        overruns = 0
        overrun_at: list[float] = []  # wall s since the loop started (the first 20)
        skipped = 0
        held = 0
        unsampled = 0  # ticks the supervisor ran without a sample
        n_limit = _n_steps(ap)
        self.announce_wait()
        rt_prio = self.set_rt_priority()
        gc.collect()
        gc.freeze()  # what exists now is never scanned again
        gc_was = gc.isenabled()
        gc.disable()  # no collector pause inside the loop (the loop makes no reference cycles)
        start = time.monotonic()
        ap.last_valid_wall = start
        nxt = start + h
        last_wake = None
        last_step_wake = None
        ticks = 0
        try:
            while not ap.done and (n_limit is None or ticks < n_limit):
                self.wait_until(nxt)
                wake = time.monotonic()
                lateness.append(wake - nxt)
                if last_wake is not None:
                    periods.append(wake - last_wake)
                last_wake = wake
                ticks += 1
                self.check_sensors()
                smp = ap.pending
                now = wake - ap.wall0  # the control clock
                if smp is not None and smp.time_usec != last_used and not ap.nav_lost:
                    last_used = smp.time_usec
                    dt, clamped = measured_period(wake, last_step_wake, h)
                    stats.dt_clamped += clamped
                    last_step_wake = wake
                    ap.step(smp, dt, now)
                else:
                    held += 1
                    unsampled += ap.idle_tick(now)
                if ap.nav.done:
                    ap.done = True
                    ap.done_reason = "plant finished the scenario"
                ap.gcs.tick()  # this tick's parameter stream share; a new receive budget
                ap.gcs_served = False
                ap.progress()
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
        stats.realtime = {
            "ticks": ticks,
            "overruns": overruns,
            "ticks_skipped": skipped,
            "overrun_at_wall_s": overrun_at,
            "ticks_without_new_sample": held,
            "supervised_without_sample": unsampled,
            "dt_clamped": stats.dt_clamped,
            "sched_fifo_priority": rt_prio,
            "wake_lateness_us": _pct(lat),
            "period_us": _pct(per),
            "period_jitter_us": _pct(np.abs(per - h * 1e6)) if len(per) else {},
            "wall_s": time.monotonic() - start,
        }
        log.debug("real time: %d ticks, %d overruns", ticks, overruns)


def _pct(a: np.ndarray) -> dict[str, float]:
    """p50, p99 and max of ``a`` ({} when empty)."""
    return ({"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
             "max": float(a.max())} if len(a) else {})
