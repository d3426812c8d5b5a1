"""The MAVLink/UDP link of the software-in-the-loop simulation, as seen from ``sim_plant``.

The wire format (message choices, float32 fields, datagram decoding, tlog) lives in
:mod:`autopilot.runtime.mavlink_codec` (the socket in :mod:`autopilot.runtime.udp`, the tlog in
:mod:`autopilot.runtime.tlog`), shared by both ends; this module re-exports what the plant and the
in-process closed loop need. ``float32_measurement`` / ``float32_command`` are the ``encode`` /
``encode_cmd`` hooks of :class:`sim_plant.closed_loop.RunSpec` that reproduce the link exactly.
"""

from __future__ import annotations

from autopilot.runtime.mavlink_codec import (
    PLANT_COMPID,
    PLANT_SYSID,
    BadInput,
    DatagramDecoder,
    command_from_actuator,
    f32,
    fin_status_message,
    float32_command,
    float32_commands,
    float32_measurement,
    float32_measurement3,
    mavlink,
    odometry_message,
    time_usec_of,
)
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint, parse_hostport

__all__ = [
    "PLANT_COMPID", "PLANT_SYSID", "BadInput", "DatagramDecoder", "Tlog", "UdpEndpoint",
    "command_from_actuator", "f32", "fin_status_message", "float32_command",
    "float32_measurement", "mavlink", "odometry_message", "parse_hostport", "time_usec_of",
    "link_scenario", "link_scenario3", "float32_measurement3", "float32_commands",
]


def link_scenario(sc):
    """``sc`` with the link's encoders set (the in-process reference of a SIL run)."""
    sc.encode = float32_measurement
    sc.encode_cmd = float32_command
    return sc


def link_scenario3(sc):
    """A 3-D run (:class:`sim_plant.closed_loop3.RunSpec3`) with the 6-DOF link's encoders set
    (the float32 ODOMETRY fields and quaternion, both float32 commands: the in-process
    reference of a 3-D SIL run)."""
    sc.encode = float32_measurement3
    sc.encode_cmd = float32_commands
    return sc
