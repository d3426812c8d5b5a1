"""The DroneCAN (UAVCAN v0) frames of the fin servo (docs/dronecan.md): pure, no sockets.

The DSDL types, their serialisation, the transfer framing (tail byte, toggle, the multi-frame
transfer CRC seeded with the data type signature) and the reassembly are pydronecan's
(``dronecan.transport``); this module only turns python-can ``Message`` objects into its
``Frame`` objects and back, and validates what it hands on.

Messages (all 29-bit message frames, never anonymous, never services):

========================================  ====  ========  ==========================================
message                                   id    priority  use
========================================  ====  ========  ==========================================
uavcan.equipment.actuator.ArrayCommand    1010  1         autopilot -> servo: the fin command [rad]
uavcan.equipment.actuator.Status          1011  16        servo -> autopilot: the fin angle [rad]
uavcan.protocol.NodeStatus                341   20        both, 1 Hz: uptime, health, mode
========================================  ====  ========  ==========================================

Services (:mod:`.dronecan_node` answers them): ``uavcan.protocol.GetNodeInfo`` (1) and
``RestartNode`` (5) requests addressed to the node (a :class:`Receiver` given ``node_id`` and
``services`` returns them as :class:`ServiceRequest`); :func:`encode_service` frames the
response (or, for tests and tools, a request).

Decoding (:class:`Receiver`) refuses, each counted by reason in ``Receiver.counters``: error,
remote and CAN FD frames, 11-bit frames (the DBC profile's, or anything else), service frames
but the requests to this node of the services it answers (``service``; a request of another
service to it: ``unknown_type``), anonymous frames, data types this profile does not use, frames without data, transfers that
pydronecan's reassembly refuses (tail byte, toggle, transfer id, CRC), payloads that do not
deserialise, and values that are not finite where a number is needed (a NaN position or
command). A partial transfer whose end never comes is forgotten after ``max_partial`` newer
ones (a flood of start frames cannot grow memory).
"""

from __future__ import annotations

import math
from collections import Counter, OrderedDict
from dataclasses import dataclass
from typing import Any

import can
import dronecan
from dronecan import transport

from ..params import SHARED

__all__ = [
    "ARRAY_COMMAND_ID", "STATUS_ID", "NODE_STATUS_ID", "PRIO_COMMAND", "PRIO_STATUS",
    "PRIO_NODE_STATUS", "COMMAND_TYPE_UNITLESS", "COMMAND_TYPE_POSITION", "COMMAND_TYPES",
    "check_command_type",
    "POWER_UNKNOWN", "GET_NODE_INFO_ID", "RESTART_NODE_ID", "ServiceRequest", "encode_service",
    "HEALTH_OK", "HEALTH_WARNING", "HEALTH_ERROR", "HEALTH_CRITICAL", "HEALTH_NAMES",
    "MODE_OPERATIONAL", "MODE_INITIALIZATION", "MODE_MAINTENANCE", "MODE_SOFTWARE_UPDATE",
    "MODE_OFFLINE", "MODE_NAMES", "OFFLINE_TIMEOUT_S", "STEP_WINDOW",
    "ActuatorCommand", "ArrayCommand", "ActuatorStatus", "NodeStatus",
    "encode_array_command", "encode_status", "encode_node_status", "Receiver", "REASONS",
    "f16", "check_int",
]

_ACT = dronecan.uavcan.equipment.actuator
_NS = dronecan.uavcan.protocol.NodeStatus

#: the profile's constants, shared with the C codec (autopilot/data/shared.toml [dronecan])
_T = SHARED.dronecan
ARRAY_COMMAND_ID: int = _T["ARRAY_COMMAND_ID"]  # 1010
STATUS_ID: int = _T["STATUS_ID"]  # 1011
NODE_STATUS_ID: int = _T["NODE_STATUS_ID"]  # 341
#: transfer priorities (0 highest .. 31 lowest): ArduPilot's for actuator commands (one below
#: the highest), libuavcan's default for Status, pydronecan's default for NodeStatus
PRIO_COMMAND: int = _T["PRIO_COMMAND"]
PRIO_STATUS: int = _T["PRIO_STATUS"]
PRIO_NODE_STATUS: int = _T["PRIO_NODE_STATUS"]
#: uavcan.equipment.actuator.Command's COMMAND_TYPE_* this profile sends (DC_CMD_TYPE): UNITLESS
#: [-1, 1] (ArduPilot's and PX4's outputs, scaled by DC_CMD_SCALE_DEG), POSITION [rad]
COMMAND_TYPE_UNITLESS = 0
COMMAND_TYPE_POSITION = 1
COMMAND_TYPES = {COMMAND_TYPE_UNITLESS: "UNITLESS", COMMAND_TYPE_POSITION: "POSITION"}
#: the services both nodes answer (uavcan.protocol.GetNodeInfo, RestartNode; Python only, the
#: C codec has no services)
GET_NODE_INFO_ID = 1
RESTART_NODE_ID = 5
POWER_UNKNOWN = 127
HEALTH_OK, HEALTH_WARNING, HEALTH_ERROR, HEALTH_CRITICAL = 0, 1, 2, 3
HEALTH_NAMES = ("OK", "WARNING", "ERROR", "CRITICAL")
MODE_OPERATIONAL, MODE_INITIALIZATION, MODE_MAINTENANCE, MODE_SOFTWARE_UPDATE = 0, 1, 2, 3
MODE_OFFLINE = 7
MODE_NAMES = {0: "OPERATIONAL", 1: "INITIALIZATION", 2: "MAINTENANCE", 3: "SOFTWARE_UPDATE",
              7: "OFFLINE"}
#: a node silent (no NodeStatus) this long is offline [s] (the specification's
#: OFFLINE_TIMEOUT_MS = 3000)
OFFLINE_TIMEOUT_S = _T["OFFLINE_TIMEOUT_MS"] / 1000.0
#: lockstep: the largest transfer-id step of a command the servo integrates
STEP_WINDOW: int = _T["STEP_WINDOW"]

#: every reason a frame or transfer is refused (keys of Receiver.counters, with "ok")
REASONS = ("error_frame", "remote_frame", "fd_frame", "standard_id", "service", "anonymous",
           "unknown_type", "empty", "bad_transfer", "bad_payload", "not_finite")


@dataclass(frozen=True)
class ActuatorCommand:
    """One ``uavcan.equipment.actuator.Command``: ``value`` in the command type's unit
    (COMMAND_TYPE_POSITION: rad), as carried (float16)."""

    actuator_id: int
    command_type: int
    value: float


@dataclass(frozen=True)
class ArrayCommand:
    """A received ArrayCommand transfer: its commands, source node and transfer id."""

    commands: tuple[ActuatorCommand, ...]
    source: int
    transfer_id: int


@dataclass(frozen=True)
class ActuatorStatus:
    """A received ``uavcan.equipment.actuator.Status``: position [rad], force [N m], speed
    [rad/s] (float16 values), power_rating_pct (127: unknown)."""

    actuator_id: int
    position: float
    force: float
    speed: float
    power_rating_pct: int
    source: int
    transfer_id: int


@dataclass(frozen=True)
class ServiceRequest:
    """A received service request addressed to this node: the service's data type id, the
    request payload (pydronecan's object), the requesting node, the transfer id and priority
    the response must carry."""

    service_id: int
    payload: Any
    source: int
    transfer_id: int
    priority: int


@dataclass(frozen=True)
class NodeStatus:
    """A received ``uavcan.protocol.NodeStatus``: uptime [s], health, mode, sub mode, the
    vendor-specific status code."""

    uptime_sec: int
    health: int
    mode: int
    sub_mode: int
    vendor_code: int
    source: int
    transfer_id: int


def f16(x: float) -> float:
    """``x`` as a float16 carries it (pydronecan's conversion, libuavcan's rounding) [same
    unit]; non-finite stays non-finite."""
    return transport.f32_from_f16(transport.f16_from_f32(float(x)))


def check_int(name: str, v: Any, lo: int, hi: int) -> int:
    """``v`` if it is an int (not a bool) in [lo, hi], else ValueError naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name} = {v!r} is not an integer in [{lo}, {hi}]")
    return v


def check_command_type(command_type: Any, unitless_deg: Any) -> tuple[int, float]:
    """An ArrayCommand type (COMMAND_TYPES) and the fin angle [deg] that UNITLESS +1 means
    (finite, > 0), as (type, deg); else ValueError. The link and the servo node check the same
    settings (DC_CMD_TYPE, DC_CMD_SCALE_DEG; auv-servo --command-type, --unitless-deg)."""
    if command_type not in COMMAND_TYPES:
        raise ValueError(f"DroneCAN command type {command_type!r}: 0 (UNITLESS) or 1 (POSITION)")
    if isinstance(unitless_deg, bool) or not isinstance(unitless_deg, (int, float)) \
            or not math.isfinite(unitless_deg) or unitless_deg <= 0:
        raise ValueError(f"DroneCAN UNITLESS scale must be > 0 deg, got {unitless_deg!r}")
    return int(command_type), float(unitless_deg)


def _finite(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name} = {v!r} is not a finite number")
    return float(v)


def _frames(payload: Any, source: int, transfer_id: int, priority: int,
            timestamp: float) -> list[can.Message]:
    check_int("source node id", source, 1, 127)
    check_int("transfer id", transfer_id, 0, 31)
    check_int("priority", priority, 0, 31)
    tr = transport.Transfer(payload=payload, source_node_id=source, transfer_id=transfer_id,
                            transfer_priority=priority)
    return [can.Message(arbitration_id=f.message_id, data=bytes(f.bytes), is_extended_id=True,
                        timestamp=timestamp) for f in tr.to_frames()]


def encode_service(payload: Any, source: int, dest: int, transfer_id: int, priority: int,
                   timestamp: float = 0.0) -> list[can.Message]:
    """The frames of a service transfer (pydronecan's framing: a multi-frame one with its
    CRC): ``payload`` a pydronecan ``Request`` or ``Response`` object (its kind sets the
    request bit), from node ``source`` to node ``dest`` (1-127). Raises ValueError on a bad
    id, transfer id or priority, or a payload that is not a service's."""
    check_int("source node id", source, 1, 127)
    check_int("destination node id", dest, 1, 127)
    check_int("transfer id", transfer_id, 0, 31)
    check_int("priority", priority, 0, 31)
    if dronecan.is_request(payload):
        request = True
    elif dronecan.is_response(payload):
        request = False
    else:
        raise ValueError(f"not a service request or response: {type(payload).__name__}")
    tr = transport.Transfer(payload=payload, source_node_id=source, dest_node_id=dest,
                            transfer_id=transfer_id, transfer_priority=priority,
                            service_not_message=True, request_not_response=request)
    return [can.Message(arbitration_id=f.message_id, data=bytes(f.bytes), is_extended_id=True,
                        timestamp=timestamp) for f in tr.to_frames()]


def encode_array_command(commands: list[tuple[int, float]], source: int, transfer_id: int,
                         timestamp: float = 0.0,
                         command_type: int = COMMAND_TYPE_POSITION) -> list[can.Message]:
    """The frames of an ArrayCommand: ``commands`` = [(actuator_id, value)], 1 to 15, value
    finite (COMMAND_TYPE_POSITION: rad; COMMAND_TYPE_UNITLESS: [-1, 1], as given). Raises
    ValueError on a bad id, count, command type (0-255) or value."""
    if not 1 <= len(commands) <= 15:
        raise ValueError(f"an ArrayCommand carries 1 to 15 commands, got {len(commands)}")
    cmds = [_ACT.Command(actuator_id=check_int("actuator id", a, 0, 255),
                         command_type=check_int("command type", command_type, 0, 255),
                         command_value=_finite("command value", v)) for a, v in commands]
    return _frames(_ACT.ArrayCommand(commands=cmds), source, transfer_id, PRIO_COMMAND,
                   timestamp)


def encode_status(actuator_id: int, position: float, speed: float, source: int,
                  transfer_id: int, timestamp: float = 0.0, force: float = 0.0,
                  power_rating_pct: int = POWER_UNKNOWN) -> list[can.Message]:
    """The two frames of an actuator Status (8 payload bytes: a multi-frame transfer with its
    CRC). ``position`` [rad], ``speed`` [rad/s], ``force`` [N m] finite. Raises ValueError."""
    st = _ACT.Status(actuator_id=check_int("actuator id", actuator_id, 0, 255),
                     position=_finite("position", position), force=_finite("force", force),
                     speed=_finite("speed", speed),
                     power_rating_pct=check_int("power_rating_pct", power_rating_pct, 0, 127))
    return _frames(st, source, transfer_id, PRIO_STATUS, timestamp)


def encode_node_status(uptime_sec: int, health: int, mode: int, source: int, transfer_id: int,
                       timestamp: float = 0.0, vendor_code: int = 0,
                       sub_mode: int = 0) -> list[can.Message]:
    """The frame of a NodeStatus. Raises ValueError on a field outside its DSDL range."""
    ns = _NS(uptime_sec=check_int("uptime_sec", uptime_sec, 0, 2**32 - 1),
             health=check_int("health", health, 0, 3), mode=check_int("mode", mode, 0, 7),
             sub_mode=check_int("sub_mode", sub_mode, 0, 7),
             vendor_specific_status_code=check_int("vendor code", vendor_code, 0, 0xFFFF))
    return _frames(ns, source, transfer_id, PRIO_NODE_STATUS, timestamp)


_USED = {ARRAY_COMMAND_ID, STATUS_ID, NODE_STATUS_ID}
for _t, _id in ((_ACT.ArrayCommand, ARRAY_COMMAND_ID), (_ACT.Status, STATUS_ID), (_NS, NODE_STATUS_ID),
                (dronecan.uavcan.protocol.GetNodeInfo.Request, GET_NODE_INFO_ID),
                (dronecan.uavcan.protocol.RestartNode.Request, RESTART_NODE_ID)):
    if transport.get_dronecan_data_type(_t()).default_dtid != _id:  # the table against the DSDL
        raise RuntimeError(f"shared.toml [dronecan]: {_t} is not data type {_id}")
for _v, _n in ((COMMAND_TYPE_UNITLESS, "UNITLESS"), (COMMAND_TYPE_POSITION, "POSITION")):
    if getattr(_ACT.Command(), "COMMAND_TYPE_" + _n) != _v:
        raise RuntimeError(f"COMMAND_TYPE_{_n} is not {_v} in the DSDL")


class Receiver:
    """Reassembles and validates received frames (pydronecan's TransferManager and
    ``Transfer.from_frames``).

    ``feed(msg)`` returns an :class:`ArrayCommand`, :class:`ActuatorStatus` or
    :class:`NodeStatus` when ``msg`` completes a valid transfer, else None (an intermediate
    frame of a multi-frame transfer, or a refusal counted by reason in ``counters``).
    ``accept``: the data type ids this node consumes (others: ``unknown_type``).
    ``node_id`` and ``services``: a request of one of ``services`` (GET_NODE_INFO_ID,
    RESTART_NODE_ID) addressed to ``node_id`` completes as a :class:`ServiceRequest`; a request
    of another service to ``node_id`` is ``unknown_type``, every other service frame
    ``service`` (requests to other nodes, responses: this node asks nothing).
    """

    def __init__(self, accept: tuple[int, ...] = (STATUS_ID, NODE_STATUS_ID),
                 max_partial: int = 16, node_id: int | None = None,
                 services: tuple[int, ...] = ()) -> None:
        self.accept = frozenset(accept) & _USED
        self.node_id = node_id
        self.services = frozenset(services) & {GET_NODE_INFO_ID, RESTART_NODE_ID} \
            if node_id is not None else frozenset()
        self.counters: Counter[str] = Counter({r: 0 for r in (*REASONS, "ok")})
        self.max_partial = max_partial
        self._partial: OrderedDict[tuple, list[transport.Frame]] = OrderedDict()

    def refused(self) -> int:
        return sum(self.counters[r] for r in REASONS)

    def _refuse(self, reason: str) -> None:
        self.counters[reason] += 1

    def feed(self, msg: Any) -> ArrayCommand | ActuatorStatus | NodeStatus | ServiceRequest | None:
        if getattr(msg, "is_error_frame", False):
            return self._refuse("error_frame")
        if getattr(msg, "is_remote_frame", False):
            return self._refuse("remote_frame")
        if getattr(msg, "is_fd", False):
            return self._refuse("fd_frame")
        if not getattr(msg, "is_extended_id", False):
            return self._refuse("standard_id")
        mid = int(msg.arbitration_id) & 0x1FFFFFFF
        data = bytes(msg.data)
        if mid & 0x80:
            if not (mid & 0x8000 and (mid >> 8) & 0x7F == self.node_id
                    and self.node_id is not None):
                return self._refuse("service")  # a response, or a request to another node
            if (mid >> 16) & 0xFF not in self.services:
                return self._refuse("unknown_type")
        elif mid & 0x7F == 0:
            return self._refuse("anonymous")
        elif (mid >> 8) & 0xFFFF not in self.accept:
            return self._refuse("unknown_type")
        if not data:
            return self._refuse("empty")
        frame = transport.Frame(mid, data)
        key = frame.transfer_key
        tail = data[-1]
        if tail & 0x80:  # start of transfer: (re)start it
            self._partial.pop(key, None)
            self._partial[key] = []
            while len(self._partial) > self.max_partial:
                self._partial.popitem(last=False)
                self._refuse("bad_transfer")  # a transfer whose end never came
        got = self._partial.get(key)
        if got is None:
            return self._refuse("bad_transfer")  # a continuation without its start
        got.append(frame)
        if not tail & 0x40:
            if len(got) > 64:  # longer than any transfer this profile uses
                del self._partial[key]
                return self._refuse("bad_transfer")
            return None
        del self._partial[key]
        tr = transport.Transfer()
        try:
            tr.from_frames(got)
        except transport.TransferError:
            return self._refuse("bad_transfer")
        except Exception:  # pydronecan's unpacking of a short or odd payload
            return self._refuse("bad_payload")
        return self._to_obj(tr)

    def _to_obj(self, tr: transport.Transfer):
        p = tr.payload
        src, tid = int(tr.source_node_id), int(tr.transfer_id)
        if tr.service_not_message:
            if not src:
                return self._refuse("anonymous")
            self.counters["ok"] += 1
            return ServiceRequest(int(tr.data_type_id), p, src, tid, int(tr.transfer_priority))
        try:
            if tr.data_type_id == ARRAY_COMMAND_ID:
                cmds = tuple(ActuatorCommand(int(c.actuator_id), int(c.command_type),
                                             float(c.command_value)) for c in p.commands)
                if not cmds:
                    return self._refuse("bad_payload")
                if not all(math.isfinite(c.value) for c in cmds):
                    return self._refuse("not_finite")
                obj: Any = ArrayCommand(cmds, src, tid)
            elif tr.data_type_id == STATUS_ID:
                obj = ActuatorStatus(int(p.actuator_id), float(p.position), float(p.force),
                                     float(p.speed), int(p.power_rating_pct), src, tid)
                if not math.isfinite(obj.position):
                    return self._refuse("not_finite")
            else:
                obj = NodeStatus(int(p.uptime_sec), int(p.health), int(p.mode),
                                 int(p.sub_mode), int(p.vendor_specific_status_code), src, tid)
        except (AttributeError, TypeError, ValueError):
            return self._refuse("bad_payload")
        self.counters["ok"] += 1
        return obj
