"""The 6-DOF plant link (issue 24, autopilot.runtime.mavlink3d): the quaternion <-> Euler
conversion against pymavlink's Quaternion (to 1e-12, at the gimbal lock too), the 6-DOF
ODOMETRY / fin status / command frames against pymavlink's packing, the decoder's checks (every
bad field counted with its reason), the float32 hook equal to what the decoder returns."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.quaternion import Quaternion, QuaternionBase

from autopilot.core3d import Measurement3
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink3d import GIMBAL_EPS

M = codec.mavlink


def _mav():
    return M.MAVLink(None, srcSystem=codec.PLANT_SYSID, srcComponent=codec.PLANT_COMPID)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def test_euler_to_quat_equals_pymavlink() -> None:
    rng = random.Random(24)
    for _ in range(2000):
        e = (rng.uniform(-math.pi, math.pi), rng.uniform(-1.55, 1.55),
             rng.uniform(-math.pi, math.pi))
        q = codec.euler_to_quat(*e)
        ref = Quaternion(list(e)).q
        assert np.max(np.abs(np.array(q) - ref)) <= 1e-12
        back = codec.quat_to_euler(*q)
        ref_e = Quaternion(list(q)).euler
        assert np.max(np.abs(np.array(back) - ref_e)) <= 1e-12
        assert max(abs(_wrap(b - a)) for a, b in zip(e, back, strict=True)) <= 1e-12


def test_a_pure_pitch_is_the_2d_links_quaternion() -> None:
    for th in (-1.2, -0.3, 0.0, 0.25, 1.4):
        assert codec.euler_to_quat(0.0, th, 0.0) == tuple(codec.theta_to_quat(th))
        assert codec.quat_to_euler(*codec.theta_to_quat(th)) == (0.0, pytest.approx(th, abs=1e-15),
                                                                 0.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("d", [0.0, 1e-13, 1e-9, 1e-6])
def test_the_gimbal_lock_edges(sign: float, d: float) -> None:
    """At and near theta = +-90 deg: the rotation is reproduced (the DCM to 1e-12), and at the
    lock itself phi = 0 with psi the rotation's heading (pymavlink's rule)."""
    rng = random.Random(int(d * 1e15) + int(sign))
    for _ in range(50):
        phi, psi = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)
        th = sign * (0.5 * math.pi - d)
        q = codec.euler_to_quat(phi, th, psi)
        e = codec.quat_to_euler(*q)
        assert all(math.isfinite(v) for v in e)
        dcm_in = QuaternionBase(list(q)).dcm
        dcm_out = QuaternionBase(list(codec.euler_to_quat(*e))).dcm
        assert np.max(np.abs(dcm_in - dcm_out)) <= 1e-12 + 2 * d
        if abs(2.0 * (q[1] * q[3] - q[0] * q[2])) >= 1.0 - GIMBAL_EPS:
            assert e[0] == 0.0 and e[1] == sign * 0.5 * math.pi
            want = psi - phi if sign > 0 else psi + phi
            assert abs(_wrap(e[2] - want)) <= 1e-6


def _odometry6(k: int, **over) -> bytes:
    st = dict(x=10.0, y=-3.0, z=15.0, phi=0.1, theta=-0.2, psi=2.5, u=1.5, v=0.05, w=-0.02,
              p=0.01, q=-0.02, r=0.03)
    st.update(over)
    mav = _mav()
    tu = codec.time_usec_of(k, 0.005)
    return (codec.fin_status2_message(tu, 0.01, -0.02).pack(mav)
            + codec.odometry6_message(tu, *st.values()).pack(mav))


def test_6dof_frames_equal_pymavlink_and_decode_back() -> None:
    from autopilot.runtime.mavlink_hotpath import ACTUATOR_CODEC, FIN_STATUS_CODEC, ODOMETRY_CODEC

    mav, tu = _mav(), 123_000
    state = (10.0, -3.0, 15.0, 0.1, -0.2, 2.5, 1.5, 0.05, -0.02, 0.01, -0.02, 0.03)
    odo = codec.odometry6_message(tu, *state)
    assert ODOMETRY_CODEC.frame(codec.odometry6_payload(tu, *state), 0, 1, 25) == \
        odo.pack(_mav())
    fin = codec.fin_status2_message(tu, 0.01, -0.02)
    assert FIN_STATUS_CODEC.frame(codec.fin_status2_payload(tu, 0.01, -0.02), 0, 1, 25) == \
        fin.pack(_mav())
    act = codec.actuator2_message(tu, 0.1, -0.25, True, True)
    frame = ACTUATOR_CODEC.frame(codec.actuator2_payload(tu, 0.1, -0.25, True, True), 0, 1, 1)
    assert frame == act.pack(M.MAVLink(None, 1, 1))
    assert codec.second_control(frame) == codec.f32(-0.25)
    assert codec.second_control(ACTUATOR_CODEC.frame(
        codec.actuator2_payload(tu, 0.1, 0.0, False, False), 0, 1, 1)) == 0.0  # truncated
    dec = codec.DatagramDecoder(mav)
    hot = dec.decode_sample(_odometry6(3))
    assert hot is not None
    fin_frame, _, v, _, fields = hot
    assert v == codec.f32(0.01) and codec.second_actuator(fin_frame) == codec.f32(-0.02)
    smp, why = codec.sample3_from_fields(*fields)
    assert why == "" and smp is not None
    m = codec.float32_measurement3(Measurement3(0.015, *state))
    assert (smp.x, smp.y, smp.z, smp.phi, smp.theta, smp.psi, smp.u, smp.v, smp.w, smp.p,
            smp.q, smp.r) == tuple(m[1:])  # the in-process hook is the link, bit for bit
    msgs = codec.DatagramDecoder(mav, fast=False).decode(_odometry6(3))
    assert codec.sample3_from_odometry(msgs[1]) == (smp, "")


@pytest.mark.parametrize(("over", "why"), [
    ({"y": math.nan}, "non-finite field y"),
    ({"phi": math.nan}, "non-finite field q[0]"),
    ({"v": math.inf}, "non-finite field vy"),
    ({"r": math.nan}, "non-finite field yawspeed"),
    ({"y": 2e7}, "position out of range"),
    ({"v": 200.0}, "velocity out of range"),
    ({"p": 150.0}, "rate out of range"),
])
def test_bad_6dof_fields_are_refused_with_a_reason(over: dict, why: str) -> None:
    _, _, _, _, fields = codec.DatagramDecoder(_mav()).decode_sample(_odometry6(1, **over))
    smp, reason = codec.sample3_from_fields(*fields)
    assert smp is None and reason == why


def test_a_non_unit_quaternion_is_refused() -> None:
    f = list(codec.DatagramDecoder(_mav()).decode_sample(_odometry6(1))[4])
    f[3:7] = [0.9, 0.1, 0.1, 0.1]
    smp, reason = codec.sample3_from_fields(*f)
    assert smp is None and reason.startswith("quaternion norm^2")
    f[3:7] = [0.0, 0.0, 0.0, 0.0]
    assert codec.sample3_from_fields(*f)[0] is None
    f[3:7] = [1.0, 0.0, 0.0, 0.0]
    f[14] = M.MAV_FRAME_BODY_NED
    assert "frames" in codec.sample3_from_fields(*f)[1]
