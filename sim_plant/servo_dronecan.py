"""The simulated fin servo as a DroneCAN node (``auv-servo --protocol dronecan``;
docs/dronecan.md): the same :class:`~sim_plant.servo_node.ServoModel` as the DBC profile,
behind ArrayCommand / Status / NodeStatus.

* It acts on the ArrayCommand entries for its actuator id with COMMAND_TYPE_POSITION [rad]
  (other entries and types are counted and ignored). The first node that commands it owns it;
  commands from another node are refused and counted as a conflict (``foreign_cmd``) unless the
  owner was silent for the command timeout (then the new node owns it: a restarted autopilot
  may come back with another id).
* Status (its actuator id, position = the fin angle [rad], speed = its rate [rad/s], force 0,
  power_rating_pct from the motor current) every ``period`` in real time; in lockstep one per
  command (below). NodeStatus at 1 Hz: health and mode from the model's state
  (docs/dronecan.md), vendor code = STATE | fault bits << 8.
* Lockstep (no clock of its own): command transfer ids step the model by h each: d = (tid -
  last) mod 32; d = 0 re-sends the last Status (a retransmission), 1 <= d <= 16 integrates d - 1
  held steps and then this one, d > 16 is refused (``stale``). The Status answering the command
  of transfer id k mod 32 has transfer id (k + 1) mod 32 and the angle at t_{k+1}; NodeStatus
  goes out before it whenever a simulated second is crossed, so every node sees the same frames
  at the same step (deterministic logs).
* Faults as the DBC profile (``--fault``): ``silent`` stops every frame (Status and
  NodeStatus), the others act on the fin; reported (``--report-faults``) as health ERROR /
  CRITICAL instead of fault bits.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from typing import Any

from autopilot.runtime import dronecan_codec as dc

from .servo_node import (
    HEARTBEAT_PERIOD_S,
    STATE_DISABLED,
    STATE_SAFE,
    STATE_TIMEOUT,
    ServoModel,
    put,
    run_lockstep_loop,
    run_realtime_loop,
)

__all__ = ["DronecanServoNode", "health_of", "STEP_WINDOW"]

#: the largest transfer-id step a lockstep command may make (a larger one is stale)
STEP_WINDOW = dc.STEP_WINDOW


def health_of(m: ServoModel) -> tuple[int, int, int]:
    """(health, mode, vendor code) of the model's state (docs/dronecan.md's table)."""
    bits = m.fault_bits()
    vendor = (m.state & 0x03) | (bits << 8)
    if m.state == STATE_SAFE:
        health = dc.HEALTH_CRITICAL
    elif bits:
        health = dc.HEALTH_ERROR
    elif m.state == STATE_TIMEOUT:
        health = dc.HEALTH_WARNING
    else:
        health = dc.HEALTH_OK
    mode = dc.MODE_INITIALIZATION if (m.state == STATE_DISABLED and m.t_cmd is None) \
        else dc.MODE_OPERATIONAL
    return health, mode, vendor


class DronecanServoNode:
    """The servo model on a python-can bus speaking DroneCAN (module docstring).

    Args:
        bus: anything with ``send(msg)`` and ``recv(timeout)`` (a python-can bus, or the
            in-process wire of :mod:`sim_plant.servo_chain`).
        model: the servo model it drives.
        period_s: the Status period in real time; the control period h in lockstep [s].
        lockstep: step on the command transfers (module docstring) instead of a clock.
        node_id: its node id (1-125); actuator_id: the actuator it answers for.
        log: a python-can Listener given every frame sent and received.
    """

    def __init__(self, bus, model: ServoModel, *, period_s: float, lockstep: bool,
                 node_id: int = 20, actuator_id: int = 1, log=None) -> None:
        dc.check_int("node id", node_id, 1, 125)
        dc.check_int("actuator id", actuator_id, 0, 255)
        self.bus = bus
        self.model = model
        self.period = period_s
        self.lockstep = lockstep
        self.node_id = node_id
        self.actuator_id = actuator_id
        self.log = log
        self.rx = dc.Receiver(accept=(dc.ARRAY_COMMAND_ID, dc.STATUS_ID, dc.NODE_STATUS_ID))
        self.stats: Counter[str] = Counter()
        self.owner: int | None = None
        self.t_owner: float | None = None  # the guard's clock of the owner's last command
        self.last_tid: int | None = None
        self.tid_status = 0
        self.tid_ns = 0
        self.t_ns_next = 0.0
        self.last_status: list | None = None
        self.t_first: float | None = None
        self.t_origin = time.monotonic()
        self.conflict = False
        self._echo: deque[tuple[int, bytes]] = deque(maxlen=16)  # our latest frames (echoes)

    # --- frames -----------------------------------------------------------------------------
    def _send(self, frames: list) -> None:
        for msg in frames:
            put(self, msg)

    def _status_frames(self, tid: int, stamp: float) -> list:
        m = self.model
        pos = math.radians(max(-180.0, min(180.0, m.x)))
        speed = math.radians(m.speed)
        pct = max(0, min(100, int(round(100.0 * m.current_a() / 8.0))))
        return dc.encode_status(self.actuator_id, pos, speed, self.node_id, tid, stamp,
                                power_rating_pct=pct)

    def _publish_status(self, stamp: float, tid: int | None = None) -> None:
        if tid is None:
            tid = self.tid_status
        frames = self._status_frames(tid, stamp)
        self.tid_status = (tid + 1) % 32
        self.last_status = frames
        if self.model.fault("silent") is not None:
            self.stats["tx_suppressed"] += 1
            return
        self._send(frames)

    def _publish_node_status(self, stamp: float) -> None:
        m = self.model
        health, mode, vendor = health_of(m)
        up = max(0, int(math.floor(m.t + 1e-9)))
        frames = dc.encode_node_status(up, health, mode, self.node_id, self.tid_ns, stamp,
                                       vendor_code=vendor)
        self.tid_ns = (self.tid_ns + 1) % 32
        if m.fault("silent") is not None:
            return
        self._send(frames)

    # --- receiving --------------------------------------------------------------------------
    def _receive(self, msg, stamp: float, now: float):
        """Decode one frame; the position command [rad] for this servo (and the command's
        transfer id), or None (refused, not ours, or a conflict; counted)."""
        if self.log is not None:
            msg.timestamp = stamp
            self.log(msg)
        self.stats["rx"] += 1
        if getattr(msg, "is_extended_id", False) and \
                int(getattr(msg, "arbitration_id", 0)) & 0x7F == self.node_id:
            key = (int(msg.arbitration_id), bytes(msg.data))
            if key in self._echo:  # our own frame looped back by the interface
                self._echo.remove(key)
                self.stats["echo"] += 1
            else:
                self._conflict("own_id")  # a second node with this servo's id
            return None
        obj = self.rx.feed(msg)
        if obj is None:
            return None
        if isinstance(obj, dc.ActuatorStatus):
            if obj.actuator_id == self.actuator_id:
                self._conflict("foreign_status")  # another node reports this actuator
            return None
        if isinstance(obj, dc.NodeStatus):
            return None
        mine = [c for c in obj.commands if c.actuator_id == self.actuator_id]
        if not mine:
            self.stats["not_mine"] += 1
            return None
        c = mine[0]
        if c.command_type != dc.COMMAND_TYPE_POSITION:
            self.stats["wrong_command_type"] += 1
            return None
        if self.owner is not None and obj.source != self.owner:
            quiet = self.t_owner is None or now - self.t_owner > self.model.cfg.cmd_timeout_s
            if not quiet:
                self._conflict("foreign_cmd")
                return None
            self.stats["owner_changed"] += 1
            self.last_tid = None
        self.owner = obj.source
        self.t_owner = now
        return c.value, obj.transfer_id

    def _conflict(self, reason: str) -> None:
        self.stats["conflict_" + reason] += 1
        self.conflict = True

    def handle_lockstep(self, msg, now: float) -> bool:
        """One received frame in lockstep (``now``: the guard's clock [s]); True when a
        command was taken and answered (NodeStatus when a second is crossed, then Status)."""
        h = self.period
        got = self._receive(msg, self.model.t, now)
        if got is None:
            return False
        value, tid = got
        m = self.model
        if self.last_tid is None:
            t_k = m.t
        else:
            d = (tid - self.last_tid) % 32
            if d == 0:  # the same transfer again: answer it again
                self.stats["retransmissions"] += 1
                if self.last_status is not None and m.fault("silent") is None:
                    self._send(self.last_status)
                return False
            if d > STEP_WINDOW:
                self.stats["stale"] += 1
                return False
            t_k = m.t + (d - 1) * h  # the steps whose commands were lost, held
        self.last_tid = tid
        m.command(t_k, math.degrees(value), True)
        m.advance(t_k + h)
        self.stats["steps"] += 1
        if m.t >= self.t_ns_next - 1e-9:
            self._publish_node_status(m.t)
            self.t_ns_next = (math.floor(m.t / HEARTBEAT_PERIOD_S + 1e-9) + 1) * HEARTBEAT_PERIOD_S
        self._publish_status(m.t, (tid + 1) % 32)
        return True

    # --- clocks -----------------------------------------------------------------------------
    def run_lockstep(self, duration: float | None, stall_timeout: float) -> int:
        return run_lockstep_loop(self, duration, stall_timeout)

    def run_realtime(self, duration: float | None) -> int:
        return run_realtime_loop(self, duration)

    def publish_period(self, stamp: float, node_status: bool) -> None:
        """Real time, each period: NodeStatus when one is due (1 Hz), then Status."""
        if node_status:
            self._publish_node_status(stamp)
        self._publish_status(stamp)

    def take_command(self, got, t: float) -> None:
        """Real time: an accepted position command [rad] acted upon at model time t [s]."""
        self.model.command(t, math.degrees(got[0]), True)

    def summary(self) -> dict[str, Any]:
        m = self.model
        health, mode, _ = health_of(m)
        return {
            "protocol": "dronecan", "node_id": self.node_id, "actuator_id": self.actuator_id,
            "state": m.state, "angle_deg": m.x, "t": m.t, "owner": self.owner,
            "health": dc.HEALTH_NAMES[health], "mode": dc.MODE_NAMES.get(mode, str(mode)),
            "rx_counters": dict(self.rx.counters), "stats": dict(self.stats),
            "conflict": self.conflict,
        }

