"""The autopilot's side of the fin-servo CAN link: command out, status in.

What the runtime calls (times are the runtime's clock: simulation time in lockstep,
``time.monotonic()`` in real time; nothing here sleeps or reads a clock):

    bus = open_bus()                                   # python-can's way: socketcan vcan0 default
    link = ServoLink(bus, lockstep=True)
    every control step k at time t:
        link.poll(t)                                   # drain FIN_STATUS / FIN_HEARTBEAT, never blocks
        link.send_command(delta_c_rad, t, step=k)      # FIN_CMD, counter rolling, CRC
        # lockstep only, when the next plant step needs the servo's angle:
        st = link.wait_step(k + 1, t, wall_timeout_s=0.5) # blocks on the socket, bounded
    link.close()

``link.status`` / ``link.t_status`` are the last valid FIN_STATUS and the time it was received,
``link.fin_angle_rad`` the last measured fin angle, ``link.stats()`` the counters (sent,
clipped, refused frames by reason, lost frames) for summary.json / SYS_STATUS. Watching the
servo (silent, not following, fault bits) is the failsafe supervisor's job
(:mod:`autopilot.supervisor`), fed from these.
"""

from __future__ import annotations

import math
import time
from typing import Any

import can

from . import servo_codec as sc

__all__ = ["open_bus", "ServoLink"]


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


class ServoLink:
    """Command sender and status reader of one fin servo on a python-can bus.

    Args:
        bus: a python-can Bus (``open_bus()``, or any :class:`can.BusABC`), or None to only
            encode (``last_frame``).
        lockstep: set the LOCKSTEP bit and expect one status per command (step k -> k + 1).
        log: an optional python-can Listener (e.g. ``can.Logger("x.log")``) given every frame
            sent and received.
    """

    def __init__(self, bus: can.BusABC | None, *, lockstep: bool = False,
                 log: can.Listener | None = None) -> None:
        self.bus = bus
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
        #: a second sender of one frame id was seen (latched; the supervisor's SERVO_CONFLICT)
        self.conflict = False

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
                self.bus.send(msg)
            except can.CanError:
                self.send_errors += 1
        if self.log is not None:
            self.log(msg)
        self.counter = (self.counter + 1) & 0x0F
        self.sent += 1
        self.last_cmd_deg = cmd.angle_deg
        return cmd

    def handle(self, msg: can.Message, now: float) -> sc.Status | sc.Heartbeat | None:
        """Decode one received frame (for a caller that reads the bus); ``now`` is the time
        of reception (``t_status`` of a valid status, the log's timestamp in lockstep)."""
        if self.log is not None:
            if self.lockstep:  # stamp with the simulation time: a run logs the same every time
                msg.timestamp = now
            self.log(msg)
        obj = self.decoder.decode(msg)
        if isinstance(obj, sc.Status):
            self.status = obj
            self.t_status = now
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
        did not come. ``now`` is the (simulation) time of reception of these frames.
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

    def stats(self) -> dict[str, Any]:
        d: dict[str, Any] = {"sent": self.sent, "clipped": self.clipped,
                             "nonfinite": self.nonfinite, "send_errors": self.send_errors}
        d.update({f"rx_{k}": v for k, v in self.decoder.counters.items()})
        return d

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
