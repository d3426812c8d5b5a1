"""The simulated fin servo as a DroneCAN node (``auv-servo --protocol dronecan``;
docs/dronecan.md): the same :class:`~sim_plant.models.servo_model.ServoModel` as the DBC profile,
behind ArrayCommand / Status / NodeStatus.

* It acts on the ArrayCommand entries for its actuator id of the command type it is configured
  for (``command_type``, ``auv-servo --command-type``): COMMAND_TYPE_POSITION [rad] (default)
  or COMMAND_TYPE_UNITLESS [-1, 1] times ``unitless_deg``. Other entries are counted and
  ignored; a command of another type is refused (``wrong_command_type``): the servo acts as
  without a command (it times out to its safe angle; lockstep still steps on the transfer and
  answers), and reports health WARNING in NodeStatus while such commands come, so a mismatched
  configuration is seen (the autopilot's SERVO_FOLLOW), never flown on a misread angle. The first node that commands it owns it;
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
* GetNodeInfo and RestartNode (:mod:`autopilot.runtime.dronecan_node`): name
  "org.auv.fin_servo"; a restart (right magic number, and not while commanded: no command
  for the command timeout) resets its state as a power cycle does (no command, no owner,
  uptime 0; the fin stays where it is).
* Faults as the DBC profile (``--fault``): ``silent`` stops every frame (Status and
  NodeStatus), the others act on the fin; reported (``--report-faults``) as health ERROR /
  CRITICAL instead of fault bits.
* A 3-D vehicle's servo (``rudder_actuator_id`` and ``rudder_model``, issue 24): the rudder
  pair is a second actuator of the same node with its own model and faults, commanded by the
  ArrayCommand's entry for its id (the elevator's entry clocks the node, as before). Each
  actuator has its Status (the rudder's after the elevator's; lockstep: the same transfer id
  (k + 1) mod 32, the step's, told apart by actuator id; real time: the next transfer id). One
  NodeStatus: health the worse of the two, vendor code = elevator STATE | SAFE bit |
  elevator fault bits (low nibble) << 8 | rudder fault bits << 12. A rudder ``silent`` fault
  stops the rudder's Status only; a second commander latches SAFE on both.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter, deque
from typing import Any

from autopilot.runtime import dronecan_codec as dc
from autopilot.runtime import dronecan_node as dn

from ..models.servo_model import STATE_DISABLED, STATE_SAFE, STATE_TIMEOUT, ServoModel
from .servo_base import (
    HEARTBEAT_PERIOD_S,
    SafeClock,
    log_stamp,
    put,
    run_lockstep_loop,
    run_realtime_loop,
    safe_summary,
)

__all__ = ["DronecanServoNode", "health_of", "STEP_WINDOW", "VENDOR_CONFLICT_SAFE"]

_log = logging.getLogger(__name__)
#: NodeStatus vendor code bit: SAFE latched on a second commander (docs/dronecan.md)
VENDOR_CONFLICT_SAFE = 0x04
#: what ``_receive`` gives for a command frame once SAFE is latched (not acted upon)
SAFE = object()

#: the largest transfer-id step a lockstep command may make (a larger one is stale)
STEP_WINDOW = dc.STEP_WINDOW


def health_of(m: ServoModel) -> tuple[int, int, int]:
    """(health, mode, vendor code) of the model's state (docs/dronecan.md's table)."""
    bits = m.fault_bits()
    vendor = (m.state & 0x03) | (bits << 8)
    if m.conflict_safe is not None:
        vendor = STATE_SAFE | VENDOR_CONFLICT_SAFE | (bits << 8)
    if m.state == STATE_SAFE or m.conflict_safe is not None:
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
            in-process wire of :mod:`sim_plant.models.servo_chain`).
        model: the servo model it drives.
        period_s: the Status period in real time; the control period h in lockstep [s].
        lockstep: step on the command transfers (module docstring) instead of a clock.
        node_id: its node id (1-125); actuator_id: the actuator it answers for.
        log: a python-can Listener given every frame sent and received.
        command_type: the command type it takes (COMMAND_TYPE_POSITION or _UNITLESS);
            unitless_deg: the fin angle [deg] UNITLESS +1 means (> 0).
        rudder_actuator_id, rudder_model: a 3-D vehicle's rudder pair (module docstring);
            both or neither.
    Raises ValueError on an id, command type or scale out of range.
    """

    def __init__(self, bus, model: ServoModel, *, period_s: float, lockstep: bool,
                 node_id: int = 20, actuator_id: int = 1, log=None,
                 command_type: int = dc.COMMAND_TYPE_POSITION,
                 unitless_deg: float = 30.0, rudder_actuator_id: int | None = None,
                 rudder_model: ServoModel | None = None) -> None:
        dc.check_int("node id", node_id, 1, 125)
        dc.check_int("actuator id", actuator_id, 0, 255)
        if (rudder_actuator_id is None) != (rudder_model is None):
            raise ValueError("a rudder needs both its actuator id and its model")
        if rudder_actuator_id is not None and dc.check_int(
                "rudder actuator id", rudder_actuator_id, 0, 255) == actuator_id:
            raise ValueError(f"the elevator and the rudder cannot share actuator id {actuator_id}")
        self.rudder_actuator_id = rudder_actuator_id
        self.rudder_model = rudder_model
        self._rudder_value: float | None = None  # rad, the rudder's entry of the last command
        self.command_type, self.unitless_deg = dc.check_command_type(command_type, unitless_deg)
        self.t_wrong_type: float | None = None  # model time of the last wrong-type command
        self.t_up0 = 0.0  # model time of the (re)start: uptime's origin
        self.log_epoch_s: float | None = None  # lockstep: the CAN log's epoch
        self.bus = bus
        self.model = model
        self.period = period_s
        self.lockstep = lockstep
        self.node_id = node_id
        self.actuator_id = actuator_id
        self.log = log
        self.rx = dc.Receiver(accept=(dc.ARRAY_COMMAND_ID, dc.STATUS_ID, dc.NODE_STATUS_ID),
                              node_id=node_id, services=dn.SERVICES)
        name = "org.auv.fin_servo"
        self.services = dn.NodeServices(dn.NodeInfo(name, dn.unique_id(name, node_id)), node_id,
                                        self._status_fields, restart=self._may_restart,
                                        after_restart=self._restart)
        self._now = 0.0  # the guard's clock of the frame being handled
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
        # a second commander (docs/dronecan.md): the last command's value and wall time
        # (lockstep), the owner's last (tid, value, time) in real time, SAFE's lockstep clock
        self.last_value: float | None = None
        self.t_last_ok: float | None = None
        self.rt_last: tuple[int, float, float] | None = None
        self.rt_reason = ""
        self.safe_clock: SafeClock | None = None
        self.tid_cadence: int | None = None  # the last transfer id that came in cadence (d = 1)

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
        lock = tid is not None
        if tid is None:
            tid = self.tid_status
        frames = self._status_frames(tid, stamp)
        self.tid_status = (tid + 1) % 32
        self.last_status = frames
        if self.model.fault("silent") is not None:
            self.stats["tx_suppressed"] += 1
            frames = []
        rm = self.rudder_model
        if rm is not None:  # the rudder's Status: the step's transfer id in lockstep
            rtid = tid if lock else self.tid_status
            if not lock:
                self.tid_status = (rtid + 1) % 32
            pos = math.radians(max(-180.0, min(180.0, rm.x)))
            pct = max(0, min(100, int(round(100.0 * rm.current_a() / 8.0))))
            rframes = dc.encode_status(int(self.rudder_actuator_id or 0), pos,
                                       math.radians(rm.speed), self.node_id, rtid, stamp,
                                       power_rating_pct=pct)
            if rm.fault("silent") is not None:
                self.stats["rudder_tx_suppressed"] += 1
            else:
                frames = frames + rframes
            self.last_status = frames
        if frames:
            self._send(frames)

    def _status_fields(self) -> tuple[int, int, int, int]:
        """(uptime [s], health, mode, vendor code) now: health_of the model, WARNING while
        commands of another type than its own come (within a NodeStatus period and the
        command timeout of the last one)."""
        m = self.model
        health, mode, vendor = health_of(m)
        rm = self.rudder_model
        if rm is not None:  # one node, two actuators: the worse health, both pairs' bits
            rh, _rmode, _rv = health_of(rm)
            health = max(health, rh)
            vendor = (vendor & 0x07) | ((m.fault_bits() & 0x0F) << 8) \
                | ((rm.fault_bits() & 0x0F) << 12)
        if (self.t_wrong_type is not None and m.t - self.t_wrong_type
                <= HEARTBEAT_PERIOD_S + m.cfg.cmd_timeout_s + 1e-9):
            health = max(health, dc.HEALTH_WARNING)
        return max(0, int(math.floor(m.t - self.t_up0 + 1e-9))), health, mode, vendor

    def _may_restart(self) -> bool:
        """RestartNode is refused while the servo is being commanded (a command within the
        command timeout): a restart in flight would drop the fin's command."""
        return self.t_owner is None or self._now - self.t_owner > self.model.cfg.cmd_timeout_s

    def _restart(self) -> None:
        """RestartNode accepted: its state as after a power cycle (no command, no owner, the
        command timeout's SAFE cleared, uptime 0); the fin stays where it is. The SAFE latched
        on a second commander (``model.conflict_safe``) is kept: a frame on the bus must not
        clear it, only a real power cycle (a new process) does."""
        m = self.model
        m.state, m.cmd, m.t_cmd, m.oc_since = STATE_DISABLED, 0.0, None, None
        m.disabled_since_safe = False
        self.owner = self.t_owner = self.last_tid = self.t_wrong_type = None
        self.t_up0 = m.t
        self.stats["restarts"] += 1

    def _publish_node_status(self, stamp: float) -> None:
        m = self.model
        up, health, mode, vendor = self._status_fields()
        frames = dc.encode_node_status(up, health, mode, self.node_id, self.tid_ns, stamp,
                                       vendor_code=vendor)
        self.tid_ns = (self.tid_ns + 1) % 32
        if m.fault("silent") is not None:
            return
        self._send(frames)

    # --- receiving --------------------------------------------------------------------------
    def _receive(self, msg, stamp: float, now: float):
        """Decode one frame; the position command [rad] for this servo (and the command's
        transfer id), or None (refused, not ours, or a conflict; counted). In lockstep a
        command of another type than this servo's gives (None, transfer id): it clocks the
        model but is not acted upon."""
        if self.log is not None:
            from autopilot.runtime.canlog import log_frame

            log_frame(self.log, msg, rx=True, stamp=log_stamp(self, stamp))
        self._now = now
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
        if isinstance(obj, dc.ServiceRequest):  # GetNodeInfo, RestartNode to this node
            if self.model.fault("silent") is None:
                self._send(self.services.answer(obj, stamp))
            return None
        if isinstance(obj, dc.ActuatorStatus):
            if obj.actuator_id in (self.actuator_id, self.rudder_actuator_id):
                self._conflict("foreign_status")  # another node reports this actuator
            return None
        if isinstance(obj, dc.NodeStatus):
            return None
        mine = [c for c in obj.commands if c.actuator_id == self.actuator_id]
        if not mine:
            self.stats["not_mine"] += 1
            return None
        c = mine[0]
        rmine = [r for r in obj.commands if r.actuator_id == self.rudder_actuator_id]
        self._rudder_value = None
        if rmine and rmine[0].command_type == self.command_type:
            rv = rmine[0].value
            self._rudder_value = math.radians(max(-1.0, min(1.0, rv)) * self.unitless_deg) \
                if rv is not None and self.command_type == dc.COMMAND_TYPE_UNITLESS else rv
        elif rmine:
            self.stats["rudder_wrong_command_type"] += 1
        if self.owner is not None and obj.source != self.owner:
            quiet = self.t_owner is None or now - self.t_owner > self.model.cfg.cmd_timeout_s
            if not quiet:
                self._conflict("foreign_cmd")
                return self._second_commander("foreign_cmd", obj.transfer_id)
            self.stats["owner_changed"] += 1
            self.last_tid = None
        if not self.lockstep and self._rt_conflict(obj.transfer_id, c.value, now):
            return self._second_commander(self.rt_reason, obj.transfer_id)
        self.owner = obj.source
        self.t_owner = now
        if self.model.conflict_safe is not None:  # SAFE: no command is acted upon
            return SAFE, obj.transfer_id
        if c.command_type != self.command_type:  # configured for another type: not acted on
            self.stats["wrong_command_type"] += 1
            self.t_wrong_type = self.model.t
            return (None, obj.transfer_id) if self.lockstep else None
        if c.command_type == dc.COMMAND_TYPE_UNITLESS:
            return math.radians(max(-1.0, min(1.0, c.value)) * self.unitless_deg), \
                obj.transfer_id
        return c.value, obj.transfer_id

    def _conflict(self, reason: str) -> None:
        self.stats["conflict_" + reason] += 1
        self.conflict = True

    def _second_commander(self, reason: str, tid: int):
        """A second commander (``reason``: foreign_cmd, same_tid, stale): SAFE is latched
        (once armed, ``on_conflict`` "safe"); the frame then only clocks the lockstep model
        ((SAFE, transfer id)); None when SAFE is not latched (the frame refused)."""
        m = self.model
        if self.rudder_model is not None:
            self.rudder_model.latch_conflict(m.t, reason)  # one node: both actuators SAFE
        if m.latch_conflict(m.t, reason):
            # anchored at the last transfer that came in cadence (d = 1): a forged jump
            # (transfer id + 16 with our node id) does not move the anchor
            anchor = self.tid_cadence if self.tid_cadence is not None else tid
            self.safe_clock = SafeClock(32, STEP_WINDOW, anchor)
            _log.warning("second commander on the bus (%s): SAFE latched at t = %.3f s, fin "
                         "to %.1f deg", reason, m.t, m.cfg.conflict_angle_deg)
            self._publish_node_status(m.t)  # CRITICAL at once, not at the next second
        if m.conflict_safe is None:
            return None
        self.stats["safe_ignored"] += 1
        return SAFE, tid

    def _rt_conflict(self, tid: int, value: float, now: float) -> bool:
        """Real time: the owner's transfer ids must go up: the same transfer id with another
        value, or one more than STEP_WINDOW behind/ahead, within the command timeout of the
        last command, is a second node using the owner's id (``rt_reason``)."""
        last = self.rt_last
        self.rt_last = (tid, value, now)
        if last is None or now - last[2] > self.model.cfg.cmd_timeout_s:
            return False
        d = (tid - last[0]) % 32
        if d == 0 and value != last[1]:
            self.rt_reason = "same_tid"
        elif d > STEP_WINDOW:
            self.rt_reason = "stale"
        else:
            return False
        self._conflict(self.rt_reason)
        return True

    def handle_lockstep(self, msg, now: float) -> bool:
        """One received frame in lockstep (``now``: the guard's clock [s]); True when a
        command was taken and answered (NodeStatus when a second is crossed, then Status)."""
        h = self.period
        got = self._receive(msg, self.model.t, now)
        if got is None:
            return False
        value, tid = got
        m = self.model
        if value is SAFE:
            return self._safe_step(tid)
        if self.last_tid is None:
            t_k = m.t
        else:
            d = (tid - self.last_tid) % 32
            if d == 0:  # the same transfer again: answer it again
                if value is not None and self.last_value is not None \
                        and value != self.last_value:  # another command, the same transfer
                    self._conflict("same_tid")
                    got = self._second_commander("same_tid", tid)
                    return got is not None and self._safe_step(tid)
                self.stats["retransmissions"] += 1
                if self.last_status is not None and m.fault("silent") is None:
                    self._send(self.last_status)
                return False
            if d > STEP_WINDOW:
                self.stats["stale"] += 1
                if self.t_last_ok is not None and now - self.t_last_ok \
                        <= m.cfg.cmd_timeout_s:  # the owner's id, jumping: a second node
                    self._conflict("stale")
                    got = self._second_commander("stale", tid)
                    return got is not None and self._safe_step(tid)
                return False
            t_k = m.t + (d - 1) * h  # the steps whose commands were lost, held
        if self.last_tid is None or (tid - self.last_tid) % 32 == 1 \
                or self.tid_cadence is None:
            self.tid_cadence = tid
        self.last_tid = tid
        self.last_value = value
        self.t_last_ok = now
        if value is not None:  # (None: a command of another type, not acted upon)
            m.command(t_k, math.degrees(value), True)
        m.advance(t_k + h)
        self._step_rudder(t_k, t_k + h)
        return self._answer_step(tid)

    def _safe_step(self, tid: int) -> bool:
        """Lockstep in SAFE: the frame of transfer id ``tid`` clocks the model if
        :class:`~sim_plant.processes.servo_base.SafeClock` takes it (then answered as any step)."""
        n = self.safe_clock.take(tid) if self.safe_clock is not None else None
        if n is None:
            return False
        m = self.model
        m.advance(m.t + n * self.period)
        if self.rudder_model is not None:
            self.rudder_model.advance(m.t)
        self.stats["safe_steps"] += 1
        return self._answer_step(tid)

    def _step_rudder(self, t_k: float, t_end: float) -> None:
        """The rudder's model over [t_k, t_end] [s] with the command's rudder entry (none:
        it holds its last, and times out to its safe angle as the elevator would)."""
        rm = self.rudder_model
        if rm is None:
            return
        if self._rudder_value is not None and rm.conflict_safe is None:
            rm.command(max(t_k, rm.t), math.degrees(self._rudder_value), True)
        rm.advance(max(t_end, rm.t))

    def _answer_step(self, tid: int) -> bool:
        """A lockstep step of transfer id ``tid`` was taken: counted, NodeStatus when its
        second is due, and the Status answering it (transfer id ``tid`` + 1)."""
        m = self.model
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
        if self.rudder_model is not None:
            self.rudder_model.advance(max(self.model.t, self.rudder_model.t))
        if node_status:
            self._publish_node_status(stamp)
        self._publish_status(stamp)

    def take_command(self, got, t: float) -> None:
        """Real time: an accepted position command [rad] acted upon at model time t [s]
        (in SAFE the model only advances)."""
        if got[0] is SAFE or got[0] is None:
            self.model.advance(max(t, self.model.t))
            if self.rudder_model is not None:
                self.rudder_model.advance(max(t, self.rudder_model.t))
            return
        self.model.command(t, math.degrees(got[0]), True)
        self._step_rudder(t, t)

    def summary(self) -> dict[str, Any]:
        m = self.model
        health, mode, _ = health_of(m)
        return {
            "protocol": "dronecan", "node_id": self.node_id, "actuator_id": self.actuator_id,
            "state": m.state, "angle_deg": m.x, "t": m.t, "owner": self.owner,
            "health": dc.HEALTH_NAMES[health], "mode": dc.MODE_NAMES.get(mode, str(mode)),
            "command_type": dc.COMMAND_TYPES[self.command_type],
            "unitless_deg": self.unitless_deg, "services": dict(self.services.counts),
            "rx_counters": dict(self.rx.counters), "stats": dict(self.stats),
            "conflict": self.conflict, "safe": safe_summary(m),
            **({} if self.rudder_model is None else {"rudder": {
                "actuator_id": self.rudder_actuator_id, "state": self.rudder_model.state,
                "angle_deg": self.rudder_model.x, "safe": safe_summary(self.rudder_model)}}),
        }

