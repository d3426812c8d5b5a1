"""The MAVLink 2 side of the plant link, shared by the autopilot runtime and the simulated plant
(``sim_plant``): message ids, message builders, the hot-path codec, datagram decoding, validation.
The socket is :mod:`autopilot.runtime.udp`, the telemetry log :mod:`autopilot.runtime.tlog`.

This module is the link's one import path; the parts, one job each:

* :mod:`.mavlink_messages`: the messages of the plant link and what each field carries (the
  message choices of the SIL "simulator interface"), the ids, the pymavlink message builders,
  the float32 rounding of the link (:func:`float32_measurement`, :func:`float32_command`) and
  the validation of a received sample or command (:func:`sample_from_odometry`, ...);
* :mod:`.mavlink_hotpath`: the hot-path codec (:class:`FastCodec`: ODOMETRY,
  ACTUATOR_OUTPUT_STATUS, HIL_ACTUATOR_CONTROLS framed and parsed without pymavlink's generic
  code) and MAVLink's X.25 CRC at C speed (:func:`x25crc16`, the ``fastcrc`` package);
* :mod:`.mavlink3d`: the 6-DOF plant's fields of the same messages (the full pose and body
  velocities in ODOMETRY, both fin pairs in ACTUATOR_OUTPUT_STATUS and HIL_ACTUATOR_CONTROLS),
  the quaternion <-> Euler conversion, the 6-DOF validation and float32 rounding;
* :mod:`.mavlink_signing`: MAVLink 2 signing of the plant link (:class:`LinkSigning`);
* :mod:`.mavlink_decoder`: datagram decoding (:class:`DatagramDecoder`), bad input counted by
  kind (:class:`BadInput`).

Signing (optional, ``--plant-signing-key FILE``): :mod:`.mavlink_signing` says how it works.

Every datagram is decoded on its own (:class:`DatagramDecoder`), never as a byte stream: a
truncated packet cannot swallow the next datagram. Bad input is counted by kind and dropped.

The float32 rounding of the link is exposed as :func:`float32_measurement` and
:func:`float32_command`, so the in-process closed loop can fly through exactly the encoding the
processes use (``sim_plant.link`` re-exports them).
"""

from __future__ import annotations

from .mavlink3d import (
    Sample3,
    actuator2_message,
    actuator2_payload,
    euler_to_quat,
    fin_status2_message,
    fin_status2_payload,
    float32_commands,
    float32_measurement3,
    odometry6_message,
    odometry6_payload,
    quat_to_euler,
    sample3_from_fields,
    sample3_from_odometry,
    second_actuator,
    second_control,
)
from .mavlink_decoder import BadInput, DatagramDecoder
from .mavlink_hotpath import (
    ACTUATOR_CODEC,
    FAST_CODECS,
    FIN_STATUS_CODEC,
    ODOMETRY_CODEC,
    FastCodec,
    actuator_payload,
    encode_actuator,
    encode_fin_status,
    encode_message,
    encode_odometry,
    fin_status_payload,
    odometry_payload,
    x25crc16,
)
from .mavlink_messages import (
    AUTOPILOT_COMPID,
    AUTOPILOT_SYSID,
    F32_MAX,
    PLANT_COMPID,
    PLANT_SYSID,
    RANGE_FOV_RAD,
    Sample,
    actuator_message,
    beam_quaternion,
    command_from_actuator,
    command_from_value,
    distance_sensor_message,
    f32,
    fin_status_message,
    float32_command,
    float32_measurement,
    mavlink,
    odometry_message,
    quat_to_theta,
    quaternion_forward,
    sample_from_fields,
    sample_from_odometry,
    theta_to_quat,
    time_usec_of,
)
from .mavlink_signing import SIGNATURE_LEN, SIGNING_EPOCH_S, LinkSigning

__all__ = [
    "mavlink",
    "AUTOPILOT_SYSID", "AUTOPILOT_COMPID", "PLANT_SYSID", "PLANT_COMPID",
    "BadInput", "DatagramDecoder", "Sample",
    "f32", "float32_measurement", "float32_command", "theta_to_quat", "quat_to_theta",
    "odometry_message", "fin_status_message", "sample_from_odometry", "sample_from_fields",
    "actuator_message", "command_from_actuator", "command_from_value", "time_usec_of",
    "FastCodec", "FAST_CODECS", "ODOMETRY_CODEC", "FIN_STATUS_CODEC", "ACTUATOR_CODEC",
    "x25crc16", "encode_message", "encode_odometry", "encode_fin_status", "encode_actuator",
    "odometry_payload", "fin_status_payload", "actuator_payload",
    "LinkSigning", "SIGNING_EPOCH_S", "SIGNATURE_LEN",
    "RANGE_FOV_RAD", "beam_quaternion", "quaternion_forward", "distance_sensor_message",
    "F32_MAX",
    "Sample3", "euler_to_quat", "quat_to_euler", "float32_measurement3", "float32_commands",
    "sample3_from_fields", "sample3_from_odometry", "odometry6_payload", "odometry6_message",
    "fin_status2_payload", "fin_status2_message", "actuator2_payload", "actuator2_message",
    "second_actuator", "second_control",
]
