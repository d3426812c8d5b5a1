"""The 6-DOF side of the plant link (issue 24): the same three messages as the vertical plane's
(:mod:`.mavlink_messages`), with every field of the 3-D state and both fin pairs filled in (a
part of :mod:`.mavlink_codec`, its one import path).

* ``ODOMETRY`` (plant -> autopilot) from a ``model = "6dof"`` plant: ``x``, ``y``, ``z`` the NED
  position [m]; ``q`` = :func:`euler_to_quat` of (phi, theta, psi) (w, x, y, z; the body-to-NED
  rotation, zyx Euler angles as Fossen's and pymavlink's ``Quaternion``); ``vx``, ``vy``, ``vz``
  = u, v, w the body velocity over ground [m/s] (``Plant6.ground_velocity``: what a DVL in
  bottom track gives); ``rollspeed``, ``pitchspeed``, ``yawspeed`` = p, q, r [rad/s]. Frames,
  covariances, estimator and quality as the 2-D message. A 3-DOF plant sends what it always
  sent (:func:`autopilot.runtime.mavlink_hotpath.odometry_payload`: y = 0, a pure pitch).
* ``ACTUATOR_OUTPUT_STATUS`` (plant -> autopilot): ``active`` = 2, ``actuator[0]`` the
  elevator pair's angle, ``actuator[1]`` the rudder pair's [rad].
* ``HIL_ACTUATOR_CONTROLS`` (autopilot -> plant): ``controls[0]`` the elevator pair's command
  (as the 2-D link), ``controls[1]`` the rudder pair's [rad]. The channel is the pair's index
  in the core's output (the elevator pair 0, the rudder pair 1), so a 2-D link stays as it is
  and a plant reads its pairs in order. PX4's fixed-wing actuator group puts pitch on 1 and
  yaw on 2, ArduPilot's RC map rudder on channel 4: both give the rudder a channel of its own,
  as this does; following either number would have moved today's elevator off channel 0.

Validation of a received 6-DOF sample (:func:`sample3_from_fields`): the frames, every field
finite, position, velocity and rates within shared.toml's [link] limits (POS_MAX for x, y, z,
VEL_MAX for u, v, w, RATE_MAX for p, q, r), the quaternion's norm^2 within QUAT_NORM2_TOL of 1;
else (None, reason): the navigation port counts and drops it. :func:`float32_measurement3` is
the in-process loop's hook that rounds a measurement exactly as this link does (the float32
fields, the quaternion rebuilt into Euler angles by the same :func:`quat_to_euler`).
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from autopilot.core3d import Measurement3

from .mavlink_hotpath import ACTUATOR_CODEC, FIN_STATUS_CODEC, ODOMETRY_CODEC
from .mavlink_messages import _LIMITS, _QUAT_NORM2_TOL, f32, mavlink

__all__ = ["Sample3", "euler_to_quat", "quat_to_euler", "float32_measurement3",
           "float32_commands", "sample3_from_fields", "sample3_from_odometry",
           "odometry6_payload", "fin_status2_payload", "actuator2_payload",
           "odometry6_message", "fin_status2_message", "actuator2_message",
           "second_actuator", "second_control", "GIMBAL_EPS"]

_cos, _sin, _atan2, _asin = math.cos, math.sin, math.atan2, math.asin
_isfinite = math.isfinite
_NAN = float("nan")


class Sample3(NamedTuple):
    """A decoded, validated 6-DOF navigation sample: time_usec [us]; x, y, z [m] NED; phi,
    theta, psi [rad]; u, v, w [m/s] body over ground; p, q, r [rad/s]."""

    time_usec: int
    x: float
    y: float
    z: float
    phi: float
    theta: float
    psi: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float


def euler_to_quat(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the body-to-NED rotation of zyx Euler angles roll ``phi``, pitch
    ``theta``, yaw ``psi`` [rad] (R = Rz(psi) Ry(theta) Rx(phi); pymavlink's
    ``Quaternion([phi, theta, psi])``). With phi = psi = 0 it is
    :func:`autopilot.runtime.mavlink_messages.theta_to_quat` bit for bit."""
    hf, ht, hp = 0.5 * phi, 0.5 * theta, 0.5 * psi
    cf, sf, ct, st, cp, sp = _cos(hf), _sin(hf), _cos(ht), _sin(ht), _cos(hp), _sin(hp)
    return (cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
            cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp)


#: |sin theta| above 1 - GIMBAL_EPS is taken as the gimbal lock (theta = +-90 deg): roll and
#: yaw are then one angle; phi is set to 0 and the rotation's yaw returned (pymavlink's rule)
GIMBAL_EPS = 1e-12


def quat_to_euler(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """(phi, theta, psi) [rad] of a unit quaternion (w, x, y, z): phi, psi in (-pi, pi], theta
    in [-pi/2, pi/2] (zyx Euler: theta = asin(-R31), phi = atan2(R32, R33), psi = atan2(R21,
    R11)). At the gimbal lock (|R31| >= 1 - GIMBAL_EPS) phi = 0 and psi = the heading of the
    rotation, atan2(R23 - R12, R13 + R22) at +90 deg, atan2(-(R23 + R12), R22 - R13) at
    -90 deg. The quaternion is used as it is (the caller checked its norm)."""
    r31 = 2.0 * (qx * qz - qw * qy)
    if r31 <= -1.0 + GIMBAL_EPS or r31 >= 1.0 - GIMBAL_EPS:
        r12 = 2.0 * (qx * qy - qw * qz)
        r13 = 2.0 * (qw * qy + qx * qz)
        r22 = qw * qw - qx * qx + qy * qy - qz * qz
        r23 = 2.0 * (qy * qz - qw * qx)
        if r31 < 0.0:  # nose up, +90 deg
            return 0.0, 0.5 * math.pi, _atan2(r23 - r12, r13 + r22)
        return 0.0, -0.5 * math.pi, _atan2(-(r23 + r12), r22 - r13)
    theta = _asin(-r31)
    phi = _atan2(2.0 * (qw * qx + qy * qz), qw * qw - qx * qx - qy * qy + qz * qz)
    psi = _atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)
    return phi, theta, psi


def float32_measurement3(m: Measurement3) -> Measurement3:
    """The 6-DOF measurement as the autopilot receives it through ODOMETRY: every field
    float32, the attitude through the float32 quaternion and :func:`quat_to_euler` (t is
    carried exactly, in integer microseconds, and rebuilt as k h by the runtime)."""
    qw, qx, qy, qz = (f32(c) for c in euler_to_quat(m.phi, m.theta, m.psi))
    phi, theta, psi = quat_to_euler(qw, qx, qy, qz)
    return Measurement3(m.t, f32(m.x), f32(m.y), f32(m.z), phi, theta, psi, f32(m.u),
                        f32(m.v), f32(m.w), f32(m.p), f32(m.q), f32(m.r))


def float32_commands(cmd: tuple[float, float]) -> tuple[float, float]:
    """(elevator, rudder) [rad] as the plant receives them (controls[0], controls[1])."""
    return f32(cmd[0]), f32(cmd[1])


_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
_BODY_FRD = mavlink.MAV_FRAME_BODY_FRD
_POS, _VEL, _RATE = _LIMITS["pos"], _LIMITS["vel"], _LIMITS["rate"]


def sample3_from_fields(time_usec, x, y, z, qw, qx, qy, qz, vx, vy, vz, rs, ps, ys, frame_id,
                        child_frame_id) -> tuple[Sample3 | None, str]:
    """The 6-DOF sample of the ODOMETRY fields (the order of
    :func:`autopilot.runtime.mavlink_messages.sample_from_fields`), or (None, the reason)."""
    if frame_id != _LOCAL_NED or child_frame_id != _BODY_FRD:
        return None, f"frames {frame_id}/{child_frame_id} not LOCAL_NED/BODY_FRD"
    vals = (x, y, z, qw, qx, qy, qz, vx, vy, vz, rs, ps, ys)
    names = ("x", "y", "z", "q[0]", "q[1]", "q[2]", "q[3]", "vx", "vy", "vz", "rollspeed",
             "pitchspeed", "yawspeed")
    for name, v in zip(names, vals, strict=True):
        if not _isfinite(v):
            return None, f"non-finite field {name}"
    if max(abs(x), abs(y), abs(z)) > _POS:
        return None, "position out of range"
    if max(abs(vx), abs(vy), abs(vz)) > _VEL:
        return None, "velocity out of range"
    if max(abs(rs), abs(ps), abs(ys)) > _RATE:
        return None, "rate out of range"
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    if abs(n2 - 1.0) > _QUAT_NORM2_TOL:
        return None, f"quaternion norm^2 {n2:.4g} is not 1"
    phi, theta, psi = quat_to_euler(qw, qx, qy, qz)
    return Sample3(int(time_usec), x, y, z, phi, theta, psi, vx, vy, vz, rs, ps, ys), ""


def sample3_from_odometry(msg) -> tuple[Sample3 | None, str]:
    """:func:`sample3_from_fields` of a pymavlink ODOMETRY message."""
    q = msg.q
    return sample3_from_fields(msg.time_usec, msg.x, msg.y, msg.z, q[0], q[1], q[2], q[3],
                               msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed,
                               msg.yawspeed, msg.frame_id, msg.child_frame_id)


# --- builders (the hot-path payloads; the pymavlink messages for a signed link) ------------
_ODO_PACK = ODOMETRY_CODEC.payload.pack
_ODO_TAIL = ((_NAN,) + (0.0,) * 20) * 2 + (_LOCAL_NED, _BODY_FRD, 0,
                                           mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)
_FIN_PACK = FIN_STATUS_CODEC.payload.pack
_ZEROS30 = (0.0,) * 30
_ACT_PACK = ACTUATOR_CODEC.payload.pack
_ZEROS14 = (0.0,) * 14
_MODE_DISARMED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_MODE_ARMED = _MODE_DISARMED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


def odometry6_payload(time_usec: int, x: float, y: float, z: float, phi: float, theta: float,
                      psi: float, u: float, v: float, w: float, p: float, q: float,
                      r: float) -> bytes:
    """The full-size ODOMETRY payload of a 6-DOF state (module doc)."""
    return _ODO_PACK(time_usec, x, y, z, *euler_to_quat(phi, theta, psi), u, v, w, p, q, r,
                     *_ODO_TAIL)


def odometry6_message(time_usec: int, x: float, y: float, z: float, phi: float, theta: float,
                      psi: float, u: float, v: float, w: float, p: float, q: float, r: float):
    """The pymavlink ODOMETRY of :func:`odometry6_payload` (a signed link packs it)."""
    cov = [_NAN] + [0.0] * 20
    return mavlink.MAVLink_odometry_message(
        time_usec, _LOCAL_NED, _BODY_FRD, x, y, z, list(euler_to_quat(phi, theta, psi)), u, v,
        w, p, q, r, cov, cov, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)


def fin_status2_payload(time_usec: int, de: float, dr: float) -> bytes:
    """ACTUATOR_OUTPUT_STATUS with both pairs' angles [rad] (active = 2)."""
    return _FIN_PACK(time_usec, 2, de, dr, *_ZEROS30)


def fin_status2_message(time_usec: int, de: float, dr: float):
    return mavlink.MAVLink_actuator_output_status_message(time_usec, 2, [de, dr] + [0.0] * 30)


def actuator2_payload(time_usec: int, de_c: float, dr_c: float, armed: bool,
                      lockstep: bool) -> bytes:
    """HIL_ACTUATOR_CONTROLS with controls[0] = the elevator command, controls[1] = the
    rudder command [rad]."""
    return _ACT_PACK(time_usec, _LOCKSTEP if lockstep else 0, de_c, dr_c, *_ZEROS14,
                     _MODE_ARMED if armed else _MODE_DISARMED)


def actuator2_message(time_usec: int, de_c: float, dr_c: float, armed: bool, lockstep: bool):
    mode = _MODE_ARMED if armed else _MODE_DISARMED
    return mavlink.MAVLink_hil_actuator_controls_message(
        time_usec, [de_c, dr_c] + [0.0] * 14, mode, _LOCKSTEP if lockstep else 0)


_F = struct.Struct("<f")


def _payload_float(frame: bytes, offset: int) -> float:
    """The float32 at ``offset`` of a MAVLink 2 frame's payload (zero-truncation: 0.0)."""
    n = frame[1]
    if offset + 4 <= n:
        return _F.unpack_from(frame, 10 + offset)[0]
    part = bytes(frame[10 + offset:10 + n]) if offset < n else b""
    return _F.unpack((part + bytes(4))[:4])[0]


def second_actuator(fin_frame: bytes) -> float:
    """actuator[1] (the rudder pair's angle) of an ACTUATOR_OUTPUT_STATUS frame (its payload:
    time_usec u64, active u32, actuator[0] f32, actuator[1] f32, ...)."""
    return _payload_float(fin_frame, 16)


def second_control(act_frame: bytes) -> float:
    """controls[1] (the rudder command) of a HIL_ACTUATOR_CONTROLS frame (its payload:
    time_usec u64, flags u64, controls[0] f32, controls[1] f32, ...)."""
    return _payload_float(act_frame, 20)
