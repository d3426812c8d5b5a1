"""The autopilot's side of a DroneCAN fin servo (docs/dronecan.md): ArrayCommand out, Status
and NodeStatus in. The same interface as :class:`autopilot.runtime.servo_link.ServoLink` (the
DBC profile), so the runtime, the plant and the in-process chain use either:

    link = DronecanLink(bus, lockstep=True, node_id=10, servo_node_id=20, actuator_id=1)
    every control step k at time t:
        link.poll(t)                              # drain Status / NodeStatus, never blocks
        link.send_command(delta_c_rad, t, step=k) # ArrayCommand (and NodeStatus at 1 Hz)
        st = link.wait_step(k + 1, t, 0.5)        # lockstep, the plant: the Status of step k + 1

Times are the runtime's clock (simulation time in lockstep, ``time.monotonic()`` in real time);
nothing here sleeps or reads a clock but :meth:`wait_step`'s wall-time bound.

What the supervisor gets (:attr:`t_status`, :attr:`fin_angle_rad`, :attr:`fault`,
:attr:`conflict`):

* ``t_status``: the time of the last valid Status of the fin's actuator from the servo node
  (``SERVO_SILENT``, ``SERVO_FOLLOW``);
* ``fault``: the servo node is offline (no NodeStatus for 3 s, the specification's offline
  timeout; counted from the first command before its first NodeStatus), or its health is ERROR
  or CRITICAL, or its mode is neither OPERATIONAL nor INITIALIZATION (``SERVO_FAULT``);
* ``conflict`` (latched, ``SERVO_CONFLICT``): a frame with this node's own id that it did not
  send (another node configured with our id; one of the last 16 frames we sent, byte for
  byte, is our own echoed back by the interface and only counted as ``echo``), an
  ArrayCommand for our actuator from another node once we command, a Status for our actuator
  from a node other than the servo's, or a NodeStatus from the servo's id whose uptime goes
  back while it is online (a second node with the servo's id).

A 3-D vehicle's link (``rudder_actuator_id``, DC_ACT_ID_R; issue 24) puts the rudder pair in
the same ArrayCommand (:meth:`DronecanLink.send_pair`: [elevator, rudder]) and reads its Status
(:meth:`DronecanLink.rudder_report`, its conflicts ``rudder_conflict_*``, latching ``conflict``
too). The node's health is one for both actuators: a fault is the rudder's when the servo's
vendor code names the rudder's fault bits alone (bits 12-15), the elevator's when it names the
elevator's alone (bits 8-11), both pairs' otherwise (offline, or health without bits).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import can

from . import dronecan_codec as dc
from . import dronecan_node as dn
from .can_bus import drain, wait_for
from .canlog import log_frame, rx_time, stamp_of
from .dronecan_pair import PairSide

__all__ = ["DronecanLink"]

_ANGLE_MAX_RAD = math.pi
#: how many of its latest frames a node recognises as its own when the interface echoes them
#: (python-can's udp_multicast, ``receive_own_messages``): such a frame is counted as ``echo``,
#: not as a second node with our id
_ECHO_N = 16
#: NodeStatus vendor code of the servo: bit 2 = SAFE latched on a second commander (with
#: STATE = 2 in bits 0-1; docs/dronecan.md)
SERVO_VENDOR_SAFE = 0x04


class DronecanLink(PairSide):
    """Command sender and status reader of one DroneCAN fin servo on a python-can bus (a
    :class:`autopilot.runtime.fin_servo.FinServo`).

    Args:
        bus: a python-can Bus, or None to only encode (``last_frames``) and be fed
            (:meth:`handle`).
        lockstep: one ArrayCommand per control step with transfer id = step mod 32; the
            servo's Status of step k + 1 has transfer id (k + 1) mod 32 (docs/dronecan.md).
        log: a python-can Listener given every frame sent and received.
        node_id: this node's id (DC_NODE_ID); servo_node_id: the servo's (DC_SRV_NODE_ID);
            actuator_id: the fin's (DC_ACT_ID, 1-based).
        cmd_hz: the command rate [Hz] in real time (0: every control step; DC_CMD_HZ). In
            lockstep every step is commanded (the convention needs it).
        reader: a node that never commands and never publishes (the plant's view of the bus).
        command_type: the ArrayCommand's command type (DC_CMD_TYPE): COMMAND_TYPE_POSITION
            (value in rad) or COMMAND_TYPE_UNITLESS (value = angle / ``unitless_deg``, clipped
            to [-1, 1]); unitless_deg: the fin angle [deg] UNITLESS +1 means
            (DC_CMD_SCALE_DEG, > 0).
        log_epoch_s: lockstep: the CAN log's stamps are this epoch [s] + simulated time (the
            tlogs'; :mod:`.canlog`); real time logs on the wall clock.
        armed: returns whether the vehicle is armed: a RestartNode request is refused while
            it is (None: always refused).
        rudder_actuator_id: a 3-D vehicle: the rudder pair's actuator id (DC_ACT_ID_R, not
            ``actuator_id``) on the same servo node; None: a one-pair link.
    Raises ValueError on an id, rate, command type or scale out of range.
    """

    def __init__(self, bus: can.BusABC | None, *, lockstep: bool = False,
                 log: can.Listener | None = None, node_id: int = 10, servo_node_id: int = 20,
                 actuator_id: int = 1, cmd_hz: float = 0.0, reader: bool = False,
                 command_type: int = dc.COMMAND_TYPE_POSITION, unitless_deg: float = 30.0,
                 log_epoch_s: float | None = None,
                 armed: Callable[[], bool] | None = None,
                 rudder_actuator_id: int | None = None) -> None:
        dc.check_int("DroneCAN node id", node_id, 1, 125)
        if rudder_actuator_id is not None and dc.check_int(
                "DroneCAN rudder actuator id", rudder_actuator_id, 0, 255) == actuator_id:
            raise ValueError(f"the elevator and the rudder cannot share actuator id {actuator_id}")
        self.rudder_actuator_id = rudder_actuator_id
        self.rudder_status: dc.ActuatorStatus | None = None
        self.rudder_t_status: float | None = None
        self.rudder_last_cmd_rad = 0.0
        self.rudder_unsent = 0  # send_pair on a one-pair link
        self.rudder_conflicts = {"foreign_status": 0, "status_tid": 0}
        self._st_last_r: tuple[int, tuple, float] | None = None  # the rudder's _st_last
        dc.check_int("DroneCAN servo node id", servo_node_id, 1, 125)
        dc.check_int("DroneCAN actuator id", actuator_id, 0, 255)
        if node_id == servo_node_id and not reader:
            raise ValueError(f"the autopilot and the servo cannot share DroneCAN node id {node_id}")
        if not (isinstance(cmd_hz, (int, float)) and math.isfinite(cmd_hz) and cmd_hz >= 0):
            raise ValueError(f"DroneCAN command rate must be >= 0 Hz, got {cmd_hz!r}")
        self.bus = bus
        self.lockstep = lockstep
        self.log = log
        self.node_id = node_id
        self.servo_node_id = servo_node_id
        self.actuator_id = actuator_id
        self.cmd_period = 1.0 / cmd_hz if cmd_hz > 0 else 0.0
        self.reader = reader
        self.command_type, deg = dc.check_command_type(command_type, unitless_deg)
        self.unitless_rad = math.radians(deg)
        self.log_epoch_s = log_epoch_s
        self.armed = armed
        self.restarts = 0
        self.rx = dc.Receiver(accept=(dc.ARRAY_COMMAND_ID, dc.STATUS_ID, dc.NODE_STATUS_ID),
                              node_id=None if reader else node_id, services=dn.SERVICES)
        name = "org.auv.autopilot"
        self.services = None if reader else dn.NodeServices(
            dn.NodeInfo(name, dn.unique_id(name, node_id)), node_id,
            lambda: (self._uptime(self.now), dc.HEALTH_OK, dc.MODE_OPERATIONAL, 0),
            restart=lambda: self.armed is not None and not self.armed(),
            after_restart=self._restart)
        self.tid_cmd = 0
        self.tid_ns = 0
        self.next_step = 0
        self.sent = 0
        self.skipped = 0  # real time: control steps not commanded (DC_CMD_HZ)
        self.clipped = 0
        self.nonfinite = 0
        self.send_errors = 0
        self.last_cmd_rad = 0.0
        self.t_last_cmd: float | None = None
        self.t0: float | None = None  # the first command's time (the uptime's origin)
        self.t_ns_next = 0.0
        self.last_frames: list[can.Message] = []
        self.status: dc.ActuatorStatus | None = None
        self.t_status: float | None = None
        self.node: dc.NodeStatus | None = None  # the servo's last NodeStatus
        self.t_node: float | None = None
        self.t_seen0: float | None = None  # the first time this link ran (offline origin)
        self.now = 0.0
        self.counts: dict[str, int] = {k: 0 for k in (
            "not_mine", "other_actuator", "conflict_own_id", "conflict_foreign_cmd",
            "conflict_foreign_status", "conflict_uptime", "went_offline", "echo",
            "conflict_status_tid", "conflict_servo_safe")}
        self.conflict = False
        self._offline_latched = False
        self._echo: deque[tuple[int, bytes]] = deque(maxlen=_ECHO_N)  # frames we sent lately
        #: the servo's last Status: (transfer id, content, time) (a second source with its id)
        self._st_last: tuple[int, tuple, float] | None = None
        self.live_s = 0.05

    # --- what the supervisor reads ------------------------------------------------------
    @property
    def fin_angle_rad(self) -> float | None:
        """The last measured fin angle [rad] (None before the first Status)."""
        return None if self.status is None else self.status.position

    def offline(self, now: float | None = None) -> bool:
        """The servo node published no NodeStatus for 3 s (before its first one: 3 s after
        this link first ran)."""
        now = self.now if now is None else now
        ref = self.t_node if self.t_node is not None else self.t_seen0
        return ref is not None and now - ref > dc.OFFLINE_TIMEOUT_S

    @property
    def fault(self) -> bool:
        """The servo is offline, or reports health ERROR/CRITICAL or a mode other than
        OPERATIONAL or INITIALIZATION (docs/dronecan.md); a 3-D link: not the rudder's alone."""
        return self._pair_fault(8)

    # --- sending ----------------------------------------------------------------------------
    def _send(self, frames: list[can.Message]) -> None:
        for msg in frames:
            if self.bus is not None:
                try:
                    self.bus.send(msg)
                except can.CanError:
                    self.send_errors += 1
            log_frame(self.log, msg, rx=False,
                      stamp=stamp_of(self.lockstep, self.now, self.log_epoch_s))
            self._echo.append((int(msg.arbitration_id), bytes(msg.data)))

    def send_command(self, angle_rad: float, now: float, *, step: int | None = None,
                     enable: bool = True) -> float | None:
        """Command the fin to ``angle_rad`` [rad] for control step ``step`` at time ``now``;
        the value sent (float16-rounded) [rad], or None when the command rate skipped this step.

        Clipped to +-pi (counted in ``clipped``); a non-finite angle is replaced by the last
        one sent (``nonfinite``). ``enable`` False sends nothing (DroneCAN has no enable: a
        servo without commands times out to its safe position). NodeStatus goes out first
        whenever a second of ``now`` is crossed."""
        return self._command(angle_rad, None, now, step, enable)

    def _command(self, angle_rad: float, rudder_rad: float | None, now: float,
                 step: int | None, enable: bool) -> float | None:
        """The ArrayCommand of one step: the elevator's entry, and the rudder's unless None."""
        if self.reader:
            raise RuntimeError("a reader link does not command")
        self._seen(now)
        if step is None:
            step = self.next_step
        self.next_step = int(step) + 1
        if self.t0 is None:
            self.t0 = now
        self.last_frames = []
        if now >= self.t_ns_next - 1e-9:
            self._publish_node_status(now)
        if not enable:
            return None
        if (not self.lockstep and self.cmd_period > 0 and self.t_last_cmd is not None
                and now - self.t_last_cmd < self.cmd_period - 1e-9):
            self.skipped += 1
            return None
        lim = _ANGLE_MAX_RAD if self.command_type == dc.COMMAND_TYPE_POSITION \
            else self.unitless_rad
        pairs = [(self.actuator_id, self._limit(angle_rad, self.last_cmd_rad, lim))]
        if rudder_rad is not None and self.rudder_actuator_id is not None:
            pairs.append((self.rudder_actuator_id,
                          self._limit(rudder_rad, self.rudder_last_cmd_rad, lim)))
        tid = (int(step) % 32) if self.lockstep else self.tid_cmd
        cmds, sent_all = [], []
        for act, a in pairs:
            if self.command_type == dc.COMMAND_TYPE_UNITLESS:  # [-1, 1] of the scale
                value = max(-1.0, min(1.0, a / self.unitless_rad))
                sent_all.append(dc.f16(value) * self.unitless_rad)
            else:
                value = a
                sent_all.append(dc.f16(a))
            cmds.append((act, value))
        sent = sent_all[0]
        if len(sent_all) > 1:
            self.rudder_last_cmd_rad = sent_all[1]
        frames = dc.encode_array_command(cmds, self.node_id, tid, now,
                                         command_type=self.command_type)
        self.tid_cmd = (tid + 1) % 32
        self.last_frames += frames
        self._send(frames)
        self.sent += 1
        self.t_last_cmd = now
        self.last_cmd_rad = sent
        return self.last_cmd_rad

    def _uptime(self, now: float) -> int:
        """Whole seconds since the first command (or the last restart) [s]."""
        return max(0, int(math.floor(now - (self.t0 if self.t0 is not None else now) + 1e-9)))

    def _restart(self) -> None:
        """RestartNode accepted (disarmed): the node's DroneCAN state starts again (uptime 0,
        NodeStatus at once); the flight software itself goes on (nothing to restart while
        disarmed but the node)."""
        self.restarts += 1
        self.t0 = self.now
        self.t_ns_next = self.now

    def _publish_node_status(self, now: float) -> None:
        up = self._uptime(now)
        frames = dc.encode_node_status(up, dc.HEALTH_OK, dc.MODE_OPERATIONAL, self.node_id,
                                       self.tid_ns, now)
        self.tid_ns = (self.tid_ns + 1) % 32
        self.t_ns_next = (math.floor(now + 1e-9) + 1.0)
        self.last_frames += frames
        self._send(frames)

    # --- receiving --------------------------------------------------------------------------
    def _seen(self, now: float) -> None:
        self.now = now
        if self.t_seen0 is None:
            self.t_seen0 = now
        if self.offline(now) and not self._offline_latched:
            self._offline_latched = True
            self.counts["went_offline"] += 1

    def _conflict(self, reason: str, rudder: bool = False) -> None:
        if rudder:
            self.rudder_conflicts[reason] += 1
        else:
            self.counts["conflict_" + reason] += 1
        self.conflict = True

    def handle(self, msg: can.Message, now: float) -> Any:
        """Decode one received frame at time ``now`` [s]; the object acted upon (an
        :class:`~autopilot.runtime.dronecan_codec.ActuatorStatus` of our actuator from the
        servo, or a servo NodeStatus), else None (refused or counted)."""
        log_frame(self.log, msg, rx=True,
                  stamp=stamp_of(self.lockstep, now, self.log_epoch_s, msg))
        self._seen(now)
        ext = getattr(msg, "is_extended_id", False)
        if ext and not self.reader and int(msg.arbitration_id) & 0x7F == self.node_id:
            key = (int(msg.arbitration_id), bytes(msg.data))
            if key in self._echo:  # our own frame looped back (an interface that echoes)
                self._echo.remove(key)
                self.counts["echo"] += 1
            else:
                self._conflict("own_id")  # someone else sends with our node id
            return None
        obj = self.rx.feed(msg)
        if obj is None:
            return None
        if isinstance(obj, dc.ServiceRequest):  # GetNodeInfo, RestartNode to us: answered
            if self.services is not None:
                self._send(self.services.answer(obj, now))
            return None
        if isinstance(obj, dc.ArrayCommand):
            if self.sent > 0 and any(c.actuator_id in (self.actuator_id, self.rudder_actuator_id)
                                     for c in obj.commands):
                self._conflict("foreign_cmd")
            return None
        if isinstance(obj, dc.ActuatorStatus):
            rud = obj.actuator_id == self.rudder_actuator_id
            if obj.actuator_id != self.actuator_id and not rud:
                self.counts["other_actuator"] += 1
                return None
            if obj.source != self.servo_node_id:
                self._conflict("foreign_status", rud)
                return None
            if self._status_conflict(obj, rx_time(self.lockstep, now, msg), rud):
                return None
            if rud:
                self.rudder_status, self.rudder_t_status = obj, now
                return obj
            self.status = obj
            self.t_status = now
            return obj
        if obj.source != self.servo_node_id:
            self.counts["not_mine"] += 1
            return None
        if self.node is not None and not self.offline(now) and obj.uptime_sec < self.node.uptime_sec:
            self._conflict("uptime")  # two nodes with the servo's id, or it restarted at once
        if obj.vendor_code & SERVO_VENDOR_SAFE and obj.vendor_code & 0x03 == 2 \
                and not self.counts["conflict_servo_safe"]:
            self._conflict("servo_safe")  # the servo latched SAFE on a second commander
        self.node = obj
        self.t_node = now
        self._offline_latched = False
        return obj

    def poll(self, now: float) -> list[dc.ActuatorStatus]:
        """Drain every frame waiting on the bus without blocking; the valid statuses in order."""
        self._seen(now)
        return drain(self.bus, self.handle, now, dc.ActuatorStatus)

    def wait_step(self, step: int, now: float, wall_timeout_s: float) -> dc.ActuatorStatus | None:
        """Lockstep: read until the servo's Status of ``step`` (transfer id = step mod 32)
        arrives; at most ``wall_timeout_s`` of wall time; None if it did not come."""
        want = step % 32
        return wait_for(self.bus, self.handle, now, wall_timeout_s,
                        lambda o: isinstance(o, dc.ActuatorStatus) and o.transfer_id == want
                        and o.actuator_id == self.actuator_id)

    def stats(self) -> dict[str, Any]:
        """Counters for summary.json: sent, skipped, clipped, non-finite, send errors, the
        receiver's refusals by reason (``rx_*``), the conflicts and the servo's health."""
        d: dict[str, Any] = {"protocol": "dronecan", "sent": self.sent, "skipped": self.skipped,
                             "clipped": self.clipped, "nonfinite": self.nonfinite,
                             "send_errors": self.send_errors}
        d.update({f"rx_{k}": v for k, v in self.rx.counters.items()})
        d.update(self.counts)
        if self.services is not None:
            d.update({f"svc_{k}": v for k, v in self.services.counts.items()})
        d["command_type"] = dc.COMMAND_TYPES[self.command_type]
        d["conflict"] = self.conflict
        n = self.node
        d["servo_health"] = dc.HEALTH_NAMES[n.health] if n is not None else None
        d["servo_mode"] = dc.MODE_NAMES.get(n.mode, str(n.mode)) if n is not None else None
        d["servo_offline"] = self.offline()
        if self.rudder_actuator_id is not None:  # a 3-D link (a 2-D link's summary as it was)
            d.update({f"rudder_conflict_{k}": v for k, v in self.rudder_conflicts.items()})
        if self.rudder_unsent:
            d["rudder_unsent"] = self.rudder_unsent
        return d

    def close(self) -> None:
        if self.bus is not None:
            self.bus.shutdown()
