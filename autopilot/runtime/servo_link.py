"""The autopilot's side of the fin-servo CAN link: command out, status in, servo monitor.

What the runtime calls (times are the runtime's clock: simulation time in lockstep,
``time.monotonic()`` in real time; nothing here sleeps or reads a clock):

    bus = open_bus()                                   # python-can's way: socketcan vcan0 default
    link = ServoLink(bus, ServoMonitor(MonitorConfig()), lockstep=True, period_s=h)
    every control step k at time t:
        link.send_command(delta_c_rad, t, step=k)      # FIN_CMD, counter rolling, CRC
        link.poll(t)                                   # drain FIN_STATUS / FIN_HEARTBEAT, never blocks
        # lockstep only, when the next plant step needs the servo's angle:
        st = link.wait_step(k + 1, t, wall_timeout_s=0.5) # blocks on the socket, bounded
        flags = link.update(t)                         # MonitorFlags: .failsafe, .reasons
    link.close()

``link.fin_angle_rad`` is the last measured fin angle, ``link.stats()`` the counters (sent,
clipped, refused frames by reason, lost frames) for summary.json / SYS_STATUS.

Servo monitor (:class:`ServoMonitor`, pure: it is fed times and decoded frames) raises:

* ``silent``: no valid FIN_STATUS for ``silent_timeout_s`` (from the first command on);
* ``not_following``: |command - measured| > ``follow_threshold_deg`` continuously for more than
  ``follow_time_s`` while the servo is enabled, as DUNE's ServoPositionMonitor (a position-error
  trigger with a detection delay). The command is the one sent, clipped to the fin limit
  ``fin_limit_deg``; the delay must exceed the servo's slowest legitimate full swing (with the
  lag lambda = 0.1 s alone a 60 deg step is inside 5 deg after 0.25 s);
* ``servo_fault``: the servo reports a fault bit; ``servo_timeout``: the servo says it has had no
  valid command (STATE TIMEOUT); ``servo_safe``: it latched its self-protection (STATE SAFE).

``MonitorFlags.failsafe`` is any of them. Flags clear when their condition clears (``latch``
False, the default) or stay set until :meth:`ServoMonitor.clear` (``latch`` True); every change
is appended to ``events`` as (time, flag, on, reason) for the runtime's log and STATUSTEXT.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import can

from . import servo_codec as sc

__all__ = ["open_bus", "MonitorConfig", "MonitorFlags", "ServoMonitor", "ServoLink"]


def open_bus(interface: str | None = None, channel: str | None = None, **kwargs: Any) -> can.BusABC:
    """A python-can Bus chosen the python-can way.

    Explicit arguments first, then python-can's configuration (CAN_INTERFACE, CAN_CHANNEL,
    CAN_BITRATE, CAN_CONFIG environment variables, ~/.canrc, can.ini, ...); with neither,
    ``socketcan`` on ``vcan0``.
    """
    given = {k: v for k, v in dict(interface=interface, channel=channel, **kwargs).items()
             if v is not None}
    try:
        cfg = can.util.load_config(config=dict(given))
    except can.CanInterfaceNotImplementedError:
        if "interface" in given:
            raise
        cfg = {"interface": "socketcan"}
        given["interface"] = "socketcan"
    if cfg.get("interface") == "socketcan" and cfg.get("channel") is None:
        given["channel"] = "vcan0"
    return can.Bus(**given)


@dataclass(frozen=True)
class MonitorConfig:
    """Thresholds of the servo monitor (s, deg)."""

    silent_timeout_s: float = 0.25
    follow_threshold_deg: float = 5.0
    follow_time_s: float = 0.5
    fin_limit_deg: float = 30.0
    latch: bool = False

    def __post_init__(self) -> None:
        for name in ("silent_timeout_s", "follow_threshold_deg", "follow_time_s",
                     "fin_limit_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v} must be positive and finite")


@dataclass(frozen=True)
class MonitorFlags:
    silent: bool = False
    not_following: bool = False
    servo_fault: bool = False
    servo_timeout: bool = False
    servo_safe: bool = False
    reasons: tuple[str, ...] = ()

    @property
    def failsafe(self) -> bool:
        return (self.silent or self.not_following or self.servo_fault or self.servo_timeout
                or self.servo_safe)


_FLAG_NAMES = ("silent", "not_following", "servo_fault", "servo_timeout", "servo_safe")


@dataclass
class ServoMonitor:
    """Silent-servo and not-following-servo detection (see the module docstring)."""

    cfg: MonitorConfig = field(default_factory=MonitorConfig)

    def __post_init__(self) -> None:
        self.events: list[tuple[float, str, bool, str]] = []
        self._flags = dict.fromkeys(_FLAG_NAMES, False)
        self._reasons: dict[str, str] = {}
        self._t_first_cmd: float | None = None
        self._cmd_deg: float | None = None
        self._enabled = False
        self._t_status: float | None = None
        self._status: sc.Status | None = None
        self._err_since: float | None = None
        self.max_error_deg = 0.0

    # --- inputs ---------------------------------------------------------------------------
    def on_command(self, now: float, angle_deg: float, enable: bool = True) -> None:
        """A command was sent at ``now`` (the angle as encoded)."""
        if self._t_first_cmd is None:
            self._t_first_cmd = now
        lim = self.cfg.fin_limit_deg
        self._cmd_deg = min(lim, max(-lim, angle_deg))
        if enable and not self._enabled:
            self._err_since = None
        self._enabled = enable

    def on_status(self, now: float, status: sc.Status) -> None:
        """A valid FIN_STATUS was received at ``now``."""
        self._t_status = now
        self._status = status
        if self._cmd_deg is None or not self._enabled:
            self._err_since = None
            return
        err = abs(self._cmd_deg - status.meas_deg)
        if err > self.cfg.follow_threshold_deg:
            if self._err_since is None:
                self._err_since = now
        else:
            self._err_since = None

    def clear(self) -> None:
        """Clear latched flags (their conditions are evaluated again at the next update)."""
        for k in _FLAG_NAMES:
            self._flags[k] = False
        self._reasons.clear()

    # --- evaluation -----------------------------------------------------------------------
    def update(self, now: float) -> MonitorFlags:
        c = self.cfg
        cond: dict[str, str | None] = dict.fromkeys(_FLAG_NAMES)
        if self._t_first_cmd is not None:
            ref = self._t_status if self._t_status is not None else self._t_first_cmd
            if now - ref > c.silent_timeout_s:
                since = "the last valid status" if self._t_status is not None else "the first command"
                cond["silent"] = (f"no valid status for {now - ref:.3f} s since {since} "
                                  f"(> {c.silent_timeout_s:g} s)")
        st = self._status
        if st is not None and self._enabled and self._cmd_deg is not None:
            err = abs(self._cmd_deg - st.meas_deg)
            self.max_error_deg = max(self.max_error_deg, err)
            if self._err_since is not None and now - self._err_since > c.follow_time_s:
                cond["not_following"] = (
                    f"|command - measured| = {err:.2f} deg > {c.follow_threshold_deg:g} deg for "
                    f"{now - self._err_since:.3f} s (> {c.follow_time_s:g} s)")
        if st is not None and cond["silent"] is None:
            if st.faults:
                names = [n for n, b in (("stuck", sc.FAULT_STUCK), ("offset", sc.FAULT_OFFSET),
                                        ("overcurrent", sc.FAULT_OVERCURRENT),
                                        ("slow", sc.FAULT_SLOW)) if st.faults & b]
                cond["servo_fault"] = "servo reports fault " + ",".join(names or ["any"])
            if st.state == sc.STATE_TIMEOUT and self._enabled:
                cond["servo_timeout"] = "servo reports command timeout (going to its safe angle)"
            if st.state == sc.STATE_SAFE:
                cond["servo_safe"] = "servo latched its self-protection (SAFE)"
        for k in _FLAG_NAMES:
            on = cond[k] is not None
            if on and not self._flags[k]:
                self._flags[k] = True
                self._reasons[k] = cond[k]  # type: ignore[assignment]
                self.events.append((now, k, True, cond[k]))  # type: ignore[arg-type]
            elif not on and self._flags[k] and not c.latch:
                self._flags[k] = False
                self.events.append((now, k, False, self._reasons.pop(k, "")))
            elif on:
                self._reasons[k] = cond[k]  # type: ignore[assignment]
        return MonitorFlags(**self._flags,
                            reasons=tuple(self._reasons[k] for k in _FLAG_NAMES
                                          if self._flags[k]))


class ServoLink:
    """Command sender, status reader and monitor of one fin servo on a python-can bus.

    Args:
        bus: a python-can Bus (``open_bus()``), or None to only encode (``last_frame``).
        monitor: the servo monitor (None: a default one).
        lockstep: set the LOCKSTEP bit and expect one status per command (step k -> k + 1).
        log: an optional python-can Listener (e.g. ``can.Logger("x.log")``) given every frame
            sent and received.
    """

    def __init__(self, bus: can.BusABC | None, monitor: ServoMonitor | None = None, *,
                 lockstep: bool = False, log: can.Listener | None = None) -> None:
        self.bus = bus
        self.monitor = monitor or ServoMonitor()
        self.lockstep = lockstep
        self.log = log
        self.decoder = sc.Decoder(accept=(sc.STATUS_ID, sc.HEARTBEAT_ID))
        self.counter = 0
        self.sent = 0
        self.clipped = 0
        self.nonfinite = 0
        self.send_errors = 0
        self.last_cmd_deg = 0.0
        self.last_frame: can.Message | None = None
        self.status: sc.Status | None = None
        self.heartbeat: sc.Heartbeat | None = None
        self.t_status: float | None = None
        #: fault injection hook (autopilot.runtime.faults.CanFaults.send): replaces bus.send
        self.send_hook = None

    @property
    def fin_angle_rad(self) -> float | None:
        """The last measured fin angle [rad] (None before the first status)."""
        return None if self.status is None else math.radians(self.status.meas_deg)

    def send_command(self, angle_rad: float, now: float, *, step: int = 0,
                     enable: bool = True) -> sc.Command:
        """Send FIN_CMD for the control step ``step`` at time ``now``.

        The angle is clipped to the protocol range (+-180 deg, counted in ``clipped``); a
        non-finite angle is replaced by the last one sent (counted in ``nonfinite``).
        """
        if isinstance(angle_rad, (int, float)) and math.isfinite(angle_rad):
            deg = math.degrees(angle_rad)
            if abs(deg) > sc.ANGLE_MAX_DEG:
                deg = math.copysign(sc.ANGLE_MAX_DEG, deg)
                self.clipped += 1
        else:
            deg = self.last_cmd_deg
            self.nonfinite += 1
        cmd = sc.Command(round(deg, 2), enable, self.counter, int(step) & 0xFFFFFFFF,
                         self.lockstep)
        data = sc.encode_command(cmd)
        msg = can.Message(arbitration_id=sc.CMD_ID, data=data, is_extended_id=False,
                          timestamp=now)
        self.last_frame = msg
        if self.bus is not None:
            try:
                (self.send_hook or self.bus.send)(msg)
            except can.CanError:
                self.send_errors += 1
        if self.log is not None:
            self.log(msg)
        self.counter = (self.counter + 1) & 0x0F
        self.sent += 1
        self.last_cmd_deg = cmd.angle_deg
        self.monitor.on_command(now, cmd.angle_deg, enable)
        return cmd

    def handle(self, msg: can.Message, now: float) -> sc.Status | sc.Heartbeat | None:
        """Decode one received frame and feed the monitor (for a caller that reads the bus)."""
        if self.log is not None:
            if self.lockstep:  # stamp with the simulation time: a run logs the same every time
                msg.timestamp = now
            self.log(msg)
        obj = self.decoder.decode(msg)
        if isinstance(obj, sc.Status):
            self.status = obj
            self.t_status = now
            self.monitor.on_status(now, obj)
        elif isinstance(obj, sc.Heartbeat):
            self.heartbeat = obj
        return obj

    def poll(self, now: float) -> list[sc.Status]:
        """Drain every frame waiting on the bus without blocking; the valid statuses in order."""
        out: list[sc.Status] = []
        if self.bus is None:
            return out
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return out
            obj = self.handle(msg, now)
            if isinstance(obj, sc.Status):
                out.append(obj)

    def wait_step(self, step: int, now: float, wall_timeout_s: float) -> sc.Status | None:
        """Lockstep: read until the status of ``step`` (STEP_LSB = step mod 256) arrives.

        Blocks on the socket only, at most ``wall_timeout_s`` of wall time in all; None if it
        did not come. ``now`` is the (simulation) time given to the monitor for these frames.
        """
        if self.bus is None:
            return None
        want = step & 0xFF
        deadline = time.monotonic() + wall_timeout_s
        while True:
            left = deadline - time.monotonic()
            msg = self.bus.recv(timeout=max(0.0, left))
            if msg is None:
                return None
            obj = self.handle(msg, now)
            if isinstance(obj, sc.Status) and obj.step_lsb == want:
                return obj
            if left <= 0:
                return None

    def update(self, now: float) -> MonitorFlags:
        return self.monitor.update(now)

    def stats(self) -> dict[str, Any]:
        d: dict[str, Any] = {"sent": self.sent, "clipped": self.clipped,
                             "nonfinite": self.nonfinite, "send_errors": self.send_errors}
        d.update({f"rx_{k}": v for k, v in self.decoder.counters.items()})
        d["max_error_deg"] = self.monitor.max_error_deg
        return d

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
