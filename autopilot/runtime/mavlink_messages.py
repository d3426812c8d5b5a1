"""The messages of the plant link, shared by the autopilot runtime and the simulated plant
(``sim_plant``): system/component ids, the pymavlink message builders, the float32 rounding
of the link and the validation of what is received (a part of :mod:`.mavlink_codec`).

Message choices of the plant link (the SIL "simulator interface"):

* plant -> autopilot, once per control period, in one datagram:

  - ``ACTUATOR_OUTPUT_STATUS``: ``time_usec`` = the sample time, ``active`` = 1,
    ``actuator[0]`` = the actual fin angle delta [rad] (the fin's position feedback; float32).
  - ``ODOMETRY`` (the lockstep trigger, packed last): ``frame_id`` MAV_FRAME_LOCAL_NED,
    ``child_frame_id`` MAV_FRAME_BODY_FRD, ``x``, ``z`` the earth-frame position (``y`` = 0: the
    vertical plane is the NED x-z plane, heading north), ``q`` = [cos(theta/2), 0,
    sin(theta/2), 0] (w, x, y, z: a pure pitch), ``vx`` = u and ``vz`` = w the body velocities
    (BODY_FRD child frame), ``pitchspeed`` = q, covariances unknown (first element NaN, as the
    message definition says). ``time_usec`` = the simulation time in integer microseconds.

  ODOMETRY is used because it is the one common message that carries a complete, time-stamped
  navigation sample in a single packet: position, attitude, *body-frame* velocities (what the
  controller needs: u, w) and body rates, all float32. The alternatives split the sample
  (ATTITUDE + LOCAL_POSITION_NED: two packets, Euler angles, earth-frame velocities) or quantise
  it (HIL_STATE_QUATERNION: int32 lat/lon in 1e-7 deg, velocities in cm/s). PX4 takes
  external-navigation and mocap data through ODOMETRY as well.

* autopilot -> plant: ``HIL_ACTUATOR_CONTROLS`` as PX4's simulator interface carries actuator
  values: ``controls[0]`` = delta_c [rad] (float32), ``time_usec`` echoes the sample it answers
  (lockstep: the plant integrates only once the answer to its sample is in), ``mode`` has
  MAV_MODE_FLAG_SAFETY_ARMED when armed, ``flags`` HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP in lockstep.

* plant -> autopilot, with a seabed (bottom following): one ``DISTANCE_SENSOR`` per range
  reading delivered at that period, in the sample's datagram BEFORE the ACTUATOR_OUTPUT_STATUS
  and the ODOMETRY (so the autopilot has them when the sample triggers its cycle). The fields
  are :func:`autopilot.ranges.encode`'s (``id`` the beam: 0 the altimeter, 1-4 the DVL's
  fore, starboard, aft, port beams, 5 the DVL's altitude, 6 the forward-looking sonar with
  ``orientation`` MAV_SENSOR_ROTATION_NONE and its fan's ``vertical_fov``, issue 27;
  ``time_boot_ms`` the measurement time on the plant's
  clock; cm; ``signal_quality`` 1 for no return), ``type`` MAV_DISTANCE_SENSOR_ULTRASOUND
  (acoustic), ``horizontal_fov`` = ``vertical_fov`` = :data:`RANGE_FOV_RAD` (3 deg beams),
  ``orientation`` MAV_SENSOR_ROTATION_PITCH_270 (down) for the altimeter with a zero
  quaternion, MAV_SENSOR_ROTATION_CUSTOM for a DVL beam with ``quaternion``
  = :func:`beam_quaternion` (w, x, y, z: the rotation of the sensor's forward axis onto the
  beam's direction in the body frame FRD).

* plant -> autopilot: ``HEARTBEAT`` at start (MAV_STATE_ACTIVE) and at the end of the scenario
  (MAV_STATE_POWEROFF), so a runtime started without ``--duration`` knows the run is over.

The float32 rounding of the link is exposed as :func:`float32_measurement` and
:func:`float32_command`, so the in-process closed loop can fly through exactly the encoding the
processes use (``sim_plant.link`` re-exports them).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from autopilot.core import Measurement
from autopilot.params import SHARED

__all__ = [
    "mavlink",
    "AUTOPILOT_SYSID", "AUTOPILOT_COMPID", "PLANT_SYSID", "PLANT_COMPID", "Sample",
    "F32_MAX", "f32", "float32_measurement", "float32_command", "theta_to_quat",
    "quat_to_theta", "odometry_message", "fin_status_message", "sample_from_odometry",
    "sample_from_fields", "actuator_message", "command_from_actuator", "command_from_value",
    "time_usec_of", "RANGE_FOV_RAD", "beam_quaternion", "quaternion_forward",
    "distance_sensor_message",
]

AUTOPILOT_SYSID = 1
AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
#: The simulated plant speaks as a separate system (a "simulator" peer, as PX4's gazebo bridge).
PLANT_SYSID = 1
PLANT_COMPID = mavlink.MAV_COMP_ID_USER1

_F32 = struct.Struct("<f")
_NAN = float("nan")
#: Largest finite float32; values beyond are sent as +-inf (and then refused by the receiver).
F32_MAX = 3.4028234663852886e38


def f32(x: float) -> float:
    """``x`` rounded to the nearest float32 (as packed by pymavlink), returned as a float."""
    try:
        return _F32.unpack(_F32.pack(x))[0]
    except OverflowError:
        return math.copysign(math.inf, x)


def theta_to_quat(theta: float) -> list[float]:
    """Quaternion [w, x, y, z] of a pure pitch ``theta`` [rad] (float64)."""
    return [math.cos(0.5 * theta), 0.0, math.sin(0.5 * theta), 0.0]


def quat_to_theta(q) -> float:
    """Pitch [rad] in (-pi, pi] of a quaternion [w, x, y, z]: the angle of the body x axis in
    the vertical x-z plane of the path, atan2(-R31, R11) = atan2(2(wy - xz), w^2 + x^2 - y^2 - z^2).

    The full circle: the Euler (ZYX) pitch asin(-R31) folds at +-90 deg (a vehicle at 172 deg
    nose-up, upside down, reads 8 deg), which hides a loop from the supervisor. The x axis of
    LOCAL_NED is along the path (a vertical-plane autopilot), so R11 < 0 is a vehicle pointing
    backwards: past the vertical, not yawed."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * y - x * z), w * w + x * x - y * y - z * z)


def float32_measurement(m: Measurement) -> Measurement:
    """The measurement as the autopilot receives it through ODOMETRY (t is carried exactly,
    in integer microseconds, and rebuilt as k h by the runtime)."""
    q = [f32(v) for v in theta_to_quat(m.theta)]
    return Measurement(
        m.t, f32(m.x), f32(m.z), quat_to_theta(q), f32(m.u), f32(m.w), f32(m.q)
    )


def float32_command(delta_c: float) -> float:
    """The fin command as the plant receives it through HIL_ACTUATOR_CONTROLS.controls[0]."""
    return f32(delta_c)


def time_usec_of(k: int, h: float) -> int:
    """Integer microseconds of control instant k (t = k h)."""
    return int(round(k * h * 1e6))


def odometry_message(time_usec: int, x: float, z: float, theta: float, u: float, w: float,
                     q: float):
    cov = [_NAN] + [0.0] * 20
    return mavlink.MAVLink_odometry_message(
        time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
        x, 0.0, z, theta_to_quat(theta), u, 0.0, w, 0.0, q, 0.0, cov, cov, 0,
        mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100,
    )


def fin_status_message(time_usec: int, delta: float):
    return mavlink.MAVLink_actuator_output_status_message(time_usec, 1, [delta] + [0.0] * 31)


def actuator_message(time_usec: int, delta_c: float, armed: bool, lockstep: bool):
    mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    flags = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP if lockstep else 0
    return mavlink.MAVLink_hil_actuator_controls_message(
        time_usec, [delta_c] + [0.0] * 15, mode, flags
    )


#: the beam width sent as horizontal_fov and vertical_fov [rad] (acoustic beams of 2-4 deg)
RANGE_FOV_RAD = math.radians(3.0)

_DS_TYPE = mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND
_Q_ZERO = (0.0, 0.0, 0.0, 0.0)


_cos, _sin = math.cos, math.sin


def beam_quaternion(tilt_rad: float, azimuth_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the rotation that takes the body's forward axis onto a beam of tilt b
    from the body's down axis and azimuth a about it (0 forward, pi/2 starboard), whose
    direction in the body frame FRD is (sin b cos a, sin b sin a, cos b): yaw a, then pitch
    b - pi/2 (ZYX Euler angles, roll 0)."""
    hp, hy = 0.5 * (tilt_rad - 0.5 * math.pi), 0.5 * azimuth_rad
    cp, sp, cy, sy = _cos(hp), _sin(hp), _cos(hy), _sin(hy)
    return (cp * cy, -sp * sy, sp * cy, cp * sy)


def quaternion_forward(q) -> tuple[float, float, float]:
    """The body-frame direction of the sensor's forward axis under the rotation q = (w, x, y,
    z) (normalised; the first column of its rotation matrix). A zero or non-finite q gives
    NaNs."""
    w, x, y, z = (float(v) for v in q)
    n = w * w + x * x + y * y + z * z
    if not (n > 0.0 and math.isfinite(n)):
        return (_NAN, _NAN, _NAN)
    return ((w * w + x * x - y * y - z * z) / n, 2.0 * (x * y + w * z) / n,
            2.0 * (x * z - w * y) / n)


def distance_sensor_message(reading, quaternion=_Q_ZERO):
    """The DISTANCE_SENSOR of an :class:`autopilot.ranges.LinkReading` with the beam's
    ``quaternion`` (zeros for a non-custom orientation). Not a hot-path message (a few per
    second): packed and decoded by pymavlink (its ``id`` is an instance field, which
    :class:`FastCodec` does not do)."""
    r = reading
    return mavlink.MAVLink_distance_sensor_message(
        r.time_boot_ms, r.min_distance, r.max_distance, r.current_distance, _DS_TYPE, r.ident,
        r.orientation, r.covariance, RANGE_FOV_RAD, RANGE_FOV_RAD, list(quaternion),
        r.signal_quality)


class Sample(NamedTuple):
    """A decoded, validated navigation sample."""

    time_usec: int
    x: float
    z: float
    theta: float
    u: float
    w: float
    q: float


#: Limits beyond which a field is refused as implausible (a sensor gone mad): shared.toml [link]
#: (the firmware on mps2-an386 checks the same numbers, auv_shared_gen.h AUV_LINK_*).
_LIMITS = {"pos": SHARED.link["POS_MAX"], "vel": SHARED.link["VEL_MAX"],
           "rate": SHARED.link["RATE_MAX"]}
#: Largest |norm^2 - 1| of the attitude quaternion (shared.toml link.QUAT_NORM2_TOL).
_QUAT_NORM2_TOL = SHARED.link["QUAT_NORM2_TOL"]


def sample_from_odometry(msg) -> tuple[Sample | None, str]:
    """Validate an ODOMETRY message; return (sample, "") or (None, reason)."""
    q = msg.q
    return sample_from_fields(msg.time_usec, msg.x, msg.y, msg.z, q[0], q[1], q[2], q[3],
                              msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed,
                              msg.yawspeed, msg.frame_id, msg.child_frame_id)


def sample_from_fields(time_usec, x, y, z, qw, qx, qy, qz, vx, vy, vz, rs, qr, ys, frame_id,
                       child_frame_id) -> tuple[Sample | None, str]:
    """:func:`sample_from_odometry` of the ODOMETRY fields (the decoder's fast path)."""
    if frame_id != _LOCAL_NED or child_frame_id != _BODY_FRD:
        return None, f"frames {frame_id}/{child_frame_id} not LOCAL_NED/BODY_FRD"
    # One sum is finite iff every term is (a float32 field cannot overflow it; if a sum of
    # huge float64 values does, the terms are checked one by one).
    if not _isfinite(x + y + z + qw + qx + qy + qz + vx + vy + vz + rs + qr + ys):
        for v in (x, y, z, qw, qx, qy, qz, vx, vy, vz, rs, qr, ys):
            if not _isfinite(v):
                return None, "non-finite field"
    if abs(x) > _POS_LIMIT or abs(z) > _POS_LIMIT:
        return None, "position out of range"
    if max(abs(vx), abs(vz)) > _VEL_LIMIT or abs(qr) > _RATE_LIMIT:
        return None, "velocity or rate out of range"
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    if abs(n2 - 1.0) > _QUAT_NORM2_TOL:
        return None, f"quaternion norm^2 {n2:.4g} is not 1"
    # quat_to_theta(msg.q), inlined: the full-circle pitch in the path's vertical plane
    th = _atan2(2.0 * (qw * qy - qx * qz), qw * qw + qx * qx - qy * qy - qz * qz)
    return Sample(int(time_usec), x, z, th, vx, vz, qr), ""


_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
_BODY_FRD = mavlink.MAV_FRAME_BODY_FRD
_POS_LIMIT, _VEL_LIMIT, _RATE_LIMIT = _LIMITS["pos"], _LIMITS["vel"], _LIMITS["rate"]
_isfinite = math.isfinite
_atan2 = math.atan2


def command_from_actuator(msg) -> tuple[float | None, str]:
    """Validate a HIL_ACTUATOR_CONTROLS message; return (delta_c, "") or (None, reason).

    Any finite command is taken (the plant's fin limit clamps it, as in the in-process loop)."""
    return command_from_value(msg.controls[0])


def command_from_value(v: float) -> tuple[float | None, str]:
    """:func:`command_from_actuator` of the value of ``controls[0]``."""
    if not math.isfinite(v):
        return None, "non-finite fin command"
    return v, ""
