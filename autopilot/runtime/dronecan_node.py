"""The DroneCAN node services both of this project's nodes answer (docs/dronecan.md): the
autopilot's :class:`~autopilot.runtime.dronecan_link.DronecanLink` and the simulated servo
(``sim_plant.processes.servo_dronecan``). Pure, no sockets: a request in (a
:class:`~autopilot.runtime.dronecan_codec.ServiceRequest` from the node's Receiver), the
response's frames out (pydronecan's DSDL types and transfer framing).

* ``uavcan.protocol.GetNodeInfo`` (1): the node's NodeStatus now, its software version (and
  VCS commit), hardware version, 128-bit unique id and name ("org.auv.autopilot",
  "org.auv.fin_servo"), what the DroneCAN GUI tool and ArduPilot's node list show.
* ``uavcan.protocol.RestartNode`` (5): ``ok = false`` unless ``magic_number`` is the DSDL's
  ``MAGIC_NUMBER`` (0xACCE551B1E) and the node's restart hook agrees (the autopilot refuses
  while armed); the response goes out before the node restarts, as the specification wants.

Requests are answered with the request's transfer id and priority, to the requesting node.
"""

from __future__ import annotations

import hashlib
import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import dronecan
from dronecan import transport

from . import dronecan_codec as dc

__all__ = ["NodeInfo", "NodeServices", "SERVICES", "RESTART_MAGIC", "unique_id",
           "encode_request", "decode_frames"]

log = logging.getLogger(__name__)

_P = dronecan.uavcan.protocol
#: the services a node of this project answers (dronecan_codec.Receiver's ``services``)
SERVICES = (dc.GET_NODE_INFO_ID, dc.RESTART_NODE_ID)
#: RestartNode's magic number (the DSDL's MAGIC_NUMBER, 0xACCE551B1E)
RESTART_MAGIC: int = int(_P.RestartNode.Request().MAGIC_NUMBER)
#: the software version both nodes report (major, minor)
SW_VERSION = (1, 0)


def unique_id(name: str, node_id: int) -> bytes:
    """A stable 128-bit unique id [16 bytes] for a simulated or software node: the first 16
    bytes of SHA-256 of its name and node id (never all zeros, which means "unknown"). A real
    board reports its MCU's id instead."""
    uid = hashlib.sha256(f"{name}/{int(node_id)}".encode()).digest()[:16]
    return uid if any(uid) else b"\x01" + uid[1:]


@dataclass(frozen=True)
class NodeInfo:
    """What GetNodeInfo reports: ``name`` (reversed domain name, [a-z0-9._-], 1-80
    characters), software ``sw_major.sw_minor`` (``vcs_commit``: 32 bits, 0 = not given),
    hardware ``hw_major.hw_minor``, ``uid`` (16 bytes). Raises ValueError on a bad field."""

    name: str
    uid: bytes
    sw_major: int = SW_VERSION[0]
    sw_minor: int = SW_VERSION[1]
    vcs_commit: int = 0
    hw_major: int = 1
    hw_minor: int = 0

    def __post_init__(self) -> None:
        ok = set("abcdefghijklmnopqrstuvwxyz0123456789._-")
        if not 1 <= len(self.name) <= 80 or not set(self.name) <= ok:
            raise ValueError(f"DroneCAN node name {self.name!r}: 1-80 of a-z 0-9 . - _")
        if len(self.uid) != 16:
            raise ValueError("a DroneCAN unique id is 16 bytes")
        for n in ("sw_major", "sw_minor", "hw_major", "hw_minor"):
            dc.check_int(n, getattr(self, n), 0, 255)
        dc.check_int("vcs_commit", self.vcs_commit, 0, 2**32 - 1)


class NodeServices:
    """Answers GetNodeInfo and RestartNode for one node.

    Args:
        info: what GetNodeInfo reports.
        node_id: the node's id (the responses' source).
        status: returns (uptime_sec, health, mode, vendor code) now.
        restart: called for a RestartNode request with the right magic number; True: the
            node restarts (after the response is sent: :meth:`answer` returns it, then calls
            ``after_restart``), False: refused (``ok = false``).
        after_restart: what the node does to restart, called once the response is framed.

    ``counts``: ``get_node_info``, ``restart`` (done), ``restart_refused`` (refused: wrong
    magic number or the node's hook), ``unknown_service``.
    """

    def __init__(self, info: NodeInfo, node_id: int,
                 status: Callable[[], tuple[int, int, int, int]],
                 restart: Callable[[], bool] | None = None,
                 after_restart: Callable[[], None] | None = None) -> None:
        self.info = info
        self.node_id = dc.check_int("node id", node_id, 1, 127)
        self.status = status
        self.restart = restart
        self.after_restart = after_restart
        self.counts: Counter[str] = Counter(
            {k: 0 for k in ("get_node_info", "restart", "restart_refused", "unknown_service")})

    def _node_info(self) -> Any:
        up, health, mode, vendor = self.status()
        i = self.info
        flags = _P.SoftwareVersion().OPTIONAL_FIELD_FLAG_VCS_COMMIT if i.vcs_commit else 0
        return _P.GetNodeInfo.Response(
            status=_P.NodeStatus(uptime_sec=int(up), health=int(health), mode=int(mode),
                                 sub_mode=0, vendor_specific_status_code=int(vendor)),
            software_version=_P.SoftwareVersion(major=i.sw_major, minor=i.sw_minor,
                                                optional_field_flags=flags,
                                                vcs_commit=i.vcs_commit, image_crc=0),
            hardware_version=_P.HardwareVersion(major=i.hw_major, minor=i.hw_minor,
                                                unique_id=list(i.uid),
                                                certificate_of_authenticity=[]),
            name=i.name)

    def answer(self, req: dc.ServiceRequest, timestamp: float = 0.0) -> list[can.Message]:
        """The response frames to ``req`` (empty for a service this node does not answer).
        A RestartNode that is accepted calls ``after_restart`` after the frames are made
        (the caller sends them at once: the node answers, then restarts)."""
        restart_now = False
        if req.service_id == dc.GET_NODE_INFO_ID:
            self.counts["get_node_info"] += 1
            resp = self._node_info()
        elif req.service_id == dc.RESTART_NODE_ID:
            magic = int(getattr(req.payload, "magic_number", -1))
            ok = magic == RESTART_MAGIC and self.restart is not None and bool(self.restart())
            self.counts["restart" if ok else "restart_refused"] += 1
            log.info("DroneCAN node %d: RestartNode from node %d: %s", self.node_id, req.source,
                     "accepted" if ok else "refused")
            resp = _P.RestartNode.Response(ok=ok)
            restart_now = ok
        else:
            self.counts["unknown_service"] += 1
            return []
        frames = dc.encode_service(resp, self.node_id, req.source, req.transfer_id,
                                   req.priority, timestamp)
        if restart_now and self.after_restart is not None:
            self.after_restart()
        return frames


def encode_request(payload: Any, source: int, dest: int, transfer_id: int,
                   priority: int = 30) -> list[can.Message]:
    """The frames of a service request (what a DroneCAN GUI tool sends; tests and tools):
    ``payload`` a pydronecan ``Request`` object. Raises ValueError as
    :func:`~autopilot.runtime.dronecan_codec.encode_service`."""
    return dc.encode_service(payload, source, dest, transfer_id, priority)


def decode_frames(frames: list[can.Message]) -> transport.Transfer:
    """pydronecan's reassembly of one complete transfer's frames (message or service).
    Raises ``transport.TransferError`` (or ValueError) on a broken transfer."""
    tr = transport.Transfer()
    tr.from_frames([transport.Frame(int(m.arbitration_id), bytes(m.data)) for m in frames])
    return tr
