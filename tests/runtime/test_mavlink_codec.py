"""The hand-written hot-path codec (autopilot.runtime.mavlink_codec.FastCodec) against pymavlink:
the same bytes for the same message and sequence number, the same decoded fields, the same
rejections."""

from __future__ import annotations

import math
import os
import random
import struct
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.generator.mavcrc import x25crc_slow

from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import BadInput, DatagramDecoder, mavlink
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint

SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

u8 = st.integers(0, 255)
u32 = st.integers(0, 2**32 - 1)
u64 = st.integers(0, 2**64 - 1)
#: any double: finite, NaN, +-inf, beyond the float32 range (pymavlink raises OverflowError)
anyf = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.floats(width=32), st.sampled_from([0.0, -0.0, 1e39, -1e39, 3.4028235e38,
                                                       3.4028236e38, 1e-46, math.nan]))
#: mostly zeros, so that trailing zero bytes (MAVLink 2 truncation) are common
zf = st.one_of(st.just(0.0), st.just(0.0), anyf)


def _mav(seq, sysid, compid):
    m = mavlink.MAVLink(None, sysid, compid)
    m.seq = seq
    return m


def _both(ref_fn, fast_fn):
    """(ref bytes or exception type, fast bytes or exception type)."""
    out = []
    for fn in (ref_fn, fast_fn):
        try:
            out.append(fn())
        except (OverflowError, ValueError, struct.error) as exc:
            out.append(type(exc))
    return out


def _same_fields(ours, ref) -> None:
    """Every attribute pymavlink's decode leaves on a message, ours equal (NaN-aware)."""
    va, vb = vars(ours), vars(ref)
    assert va.keys() == vb.keys()
    for k in va:
        if k == "_header":
            assert vars(va[k]) == vars(vb[k])
        else:
            assert type(va[k]) is type(vb[k]), k
            assert repr(va[k]) == repr(vb[k]), k
    assert type(ours) is type(ref)
    assert ours.get_msgbuf() == ref.get_msgbuf() and ours.get_type() == ref.get_type()


def _ref_decode(frame: bytes):
    return mavlink.MAVLink(None, 250, 1).decode(bytearray(frame))


# --- CRC ---------------------------------------------------------------------------------------

@given(st.binary(max_size=300))
@SETTINGS
def test_crc_functions_equal_the_reference(data):
    ref = x25crc_slow(data).crc
    assert codec.x25crc16(data) == ref
    assert mavlink.x25crc(data).crc == ref  # pymavlink's own (fastcrc) path


def test_x25crc16_is_pymavlinks_crc_function():
    assert mavlink.x25crc is mavlink._x25crc_fast
    for n in (0, 1, 9, 57, 240, 280):
        data = os.urandom(n)
        assert codec.x25crc16(data) == mavlink.x25crc(data).crc == mavlink.mcrf4xx(data, 0xFFFF)


def test_missing_fastcrc_is_an_import_error():
    """Without fastcrc the codec refuses to load instead of running pymavlink's slow CRC."""
    code = ("import sys; sys.modules['fastcrc'] = None; sys.modules['fastcrc.crc16'] = None\n"
            "try:\n    import autopilot.runtime.mavlink_codec\n"
            "except ImportError as e:\n    print('ImportError:', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.startswith("ImportError:") and "fastcrc" in out


def test_crc_extra_is_pymavlinks():
    for cls in (mavlink.MAVLink_odometry_message, mavlink.MAVLink_actuator_output_status_message,
                mavlink.MAVLink_hil_actuator_controls_message):
        c = codec.FAST_CODECS[cls.id]
        assert c.crc_extra == cls.crc_extra and c.cls is cls
        assert c.payload.format == cls.unpacker.format and c.size == cls.unpacker.size
    assert set(codec.FAST_CODECS) == {mavlink.MAVLINK_MSG_ID_ODOMETRY,
                                     mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                                     mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS}


# --- the hot-path encoders ----------------------------------------------------------------------

@given(u8, u8, u8, u64, anyf, anyf, anyf, anyf, anyf, anyf)
@SETTINGS
def test_odometry_encoder_bytes(seq, sysid, compid, tu, x, z, theta, u, w, q):
    ref, fast = _both(
        lambda: codec.odometry_message(tu, x, z, theta, u, w, q).pack(_mav(seq, sysid, compid)),
        lambda: codec.encode_odometry(seq, sysid, compid, tu, x, z, theta, u, w, q))
    assert ref == fast
    if isinstance(ref, bytes):
        _same_fields(codec.ODOMETRY_CODEC.decode(fast)[0], _ref_decode(ref))


@given(u8, u8, u8, u64, zf)
@SETTINGS
def test_fin_status_encoder_bytes(seq, sysid, compid, tu, delta):
    ref, fast = _both(
        lambda: codec.fin_status_message(tu, delta).pack(_mav(seq, sysid, compid)),
        lambda: codec.encode_fin_status(seq, sysid, compid, tu, delta))
    assert ref == fast
    if isinstance(ref, bytes):
        _same_fields(codec.FIN_STATUS_CODEC.decode(fast)[0], _ref_decode(ref))


@given(u8, u8, u8, u64, zf, st.booleans(), st.booleans())
@SETTINGS
def test_actuator_encoder_bytes(seq, sysid, compid, tu, cmd, armed, lockstep):
    ref, fast = _both(
        lambda: codec.actuator_message(tu, cmd, armed, lockstep).pack(_mav(seq, sysid, compid)),
        lambda: codec.encode_actuator(seq, sysid, compid, tu, cmd, armed, lockstep))
    assert ref == fast
    if isinstance(ref, bytes):
        _same_fields(codec.ACTUATOR_CODEC.decode(fast)[0], _ref_decode(ref))


# --- every field free (encode_message) ---------------------------------------------------------

def _odometry(d):
    return mavlink.MAVLink_odometry_message(
        d(u64), d(u8), d(u8), d(zf), d(zf), d(zf), d(st.lists(zf, min_size=4, max_size=4)),
        d(zf), d(zf), d(zf), d(zf), d(zf), d(zf), d(st.lists(zf, min_size=21, max_size=21)),
        d(st.lists(zf, min_size=21, max_size=21)), d(st.sampled_from([0, 0, 7, 255])),
        d(st.sampled_from([0, 0, 1, 255])), d(st.integers(-128, 127)))


def _fin_status(d):
    return mavlink.MAVLink_actuator_output_status_message(
        d(st.sampled_from([0, 2**64 - 1]) | u64), d(st.sampled_from([0, 1]) | u32),
        d(st.lists(zf, min_size=32, max_size=32)))


def _actuator(d):
    return mavlink.MAVLink_hil_actuator_controls_message(
        d(st.sampled_from([0, 256]) | u64), d(st.lists(zf, min_size=16, max_size=16)),
        d(st.sampled_from([0, 0, 1, 129]) | u8), d(st.sampled_from([0, 0, 1]) | u64))


@pytest.mark.parametrize("make", [_odometry, _fin_status, _actuator])
@given(data=st.data(), seq=u8, sysid=u8, compid=u8)
@SETTINGS
def test_any_field_values_encode_and_decode_as_pymavlink(make, data, seq, sysid, compid):
    msg = make(data.draw)
    ref, fast = _both(lambda: msg.pack(_mav(seq, sysid, compid)),
                      lambda: codec.encode_message(msg, seq, sysid, compid))
    assert ref == fast
    if isinstance(ref, bytes):
        assert ref[1] == len(ref) - 12 >= 1  # truncated payload length, at least one byte
        ours, why = codec.FAST_CODECS[msg.id].decode(fast)
        assert why == ""
        _same_fields(ours, _ref_decode(ref))
        got = DatagramDecoder(mavlink.MAVLink(None, 250, 1)).decode(fast)
        assert len(got) == 1
        _same_fields(got[0], _ref_decode(ref))


def test_zero_truncation_edge_cases():
    mav = _mav(3, 1, 1)
    # all-zero payload: one zero byte is kept
    m = mavlink.MAVLink_actuator_output_status_message(0, 0, [0.0] * 32)
    b = m.pack(mav)
    assert b[1] == 1 and codec.encode_message(m, 3, 1, 1) == b
    _same_fields(codec.FIN_STATUS_CODEC.decode(b)[0], _ref_decode(b))
    # -0.0 is not a zero byte pattern at the end (0x80 in the last byte)
    m = mavlink.MAVLink_actuator_output_status_message(5, 1, [0.0] * 31 + [-0.0])
    b = m.pack(mav)
    assert b[1] == 140 and codec.encode_message(m, 3, 1, 1) == b
    # zeros inside the payload are kept, only the tail goes
    m = mavlink.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 0, 1)
    b = m.pack(mav)
    assert b[1] == 9 and codec.encode_message(m, 3, 1, 1) == b
    _same_fields(codec.ACTUATOR_CODEC.decode(b)[0], _ref_decode(b))
    # the plant's fin status with delta = 0: time + active only
    b = codec.encode_fin_status(0, 1, 1, 10, 0.0)
    assert b[1] == 9 and b == codec.fin_status_message(10, 0.0).pack(_mav(0, 1, 1))
    # a sender that does not truncate (MAVLink 2 allows it) and one that sends a longer payload
    # (a newer dialect's extension fields): decoded as pymavlink does
    for extra in (b"", b"\x00\x00\x07"):
        m = mavlink.MAVLink_hil_actuator_controls_message(7, [0.5] + [0.0] * 15, 0, 0)
        full = codec.ACTUATOR_CODEC.pack_fields(m) + extra
        hdr = bytes([0xFD, len(full), 0, 0, 9, 1, 1]) + m.id.to_bytes(3, "little")
        crc = codec.x25crc16(hdr[1:] + full + bytes([m.crc_extra]))
        frame = hdr + full + crc.to_bytes(2, "little")
        _same_fields(codec.ACTUATOR_CODEC.decode(frame)[0], _ref_decode(frame))


def test_codec_of_any_plain_message_decodes_as_pymavlink():
    """FastCodec builds a message's attributes from the dialect's metadata alone: any message
    without char fields (one scalar field or many, arrays anywhere) decodes as pymavlink's."""
    rng = random.Random(9)
    kinds = set()
    for cls in mavlink.mavlink_map.values():
        try:
            c = codec.FastCodec(cls)
        except ValueError:
            continue
        kinds.add(min(len(c._scalar_names), 2))
        for _ in range(3):
            frame = c.frame(rng.randbytes(c.size), 3, 1, 1)
            _same_fields(c.decode(frame)[0], _ref_decode(frame))
    assert kinds == {1, 2}


# --- rejection: the fast decoder counts exactly as the pymavlink path --------------------------

def _frames():
    mav = _mav(0, 1, 191)
    return [codec.odometry_message(10**6, 1.0, 2.0, 0.1, 1.5, 0.0, 0.0).pack(mav),
            codec.fin_status_message(10**6, 0.0).pack(mav),
            codec.actuator_message(10**6, 0.02, True, True).pack(mav),
            mavlink.MAVLink_heartbeat_message(12, 0, 0, 0, 4, 3).pack(mav)]


def _compare(datagrams) -> None:
    fast = DatagramDecoder(mavlink.MAVLink(None, 250, 1))
    slow = DatagramDecoder(mavlink.MAVLink(None, 250, 1), fast=False)
    assert fast.fast and not slow.fast
    for d in datagrams:
        a, b = fast.decode(d), slow.decode(d)
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same_fields(x, y)
        assert fast.counts == slow.counts and fast.last_error == slow.last_error
        assert fast.packets == slow.packets


@given(st.data())
@settings(max_examples=500, deadline=None)
def test_mutated_datagrams_rejected_as_before(data):
    frames = _frames()
    dgram = bytearray(b"".join(data.draw(st.lists(st.sampled_from(frames), min_size=1,
                                                   max_size=3))))
    how = data.draw(st.sampled_from(["flip", "cut", "id", "len", "garbage", "none"]))
    if how == "flip":
        i = data.draw(st.integers(0, len(dgram) - 1))
        dgram[i] ^= data.draw(st.integers(1, 255))
    elif how == "cut":
        dgram = dgram[:data.draw(st.integers(0, len(dgram) - 1))]
    elif how == "id":  # another (maybe unknown) message id
        dgram[7:10] = data.draw(st.binary(min_size=3, max_size=3))
    elif how == "len":
        dgram[1] = data.draw(u8)
    elif how == "garbage":
        dgram = bytearray(data.draw(st.binary(max_size=20))) + dgram
    _compare([bytes(dgram)])


def test_known_bad_frames():
    odo = _frames()[0]
    bad = bytearray(odo)
    bad[20] ^= 0xFF
    unknown = bytearray(odo)
    unknown[7:10] = (0xEE, 0xEE, 0x7F)
    _compare([bytes(bad), odo[:-5], bytes(unknown), b"\xfd\x05", b"\x01\x02hello" + odo,
              odo + odo, bytes(bad) + odo] + [os.urandom(n) for n in range(0, 120, 7)])
    dec = DatagramDecoder(mavlink.MAVLink(None, 250, 1))
    assert dec.decode(bytes(bad)) == []
    assert dec.counts[BadInput.BAD_CRC] == 1
    assert dec.last_error.startswith("bad_crc: invalid MAVLink CRC in msgID 331")


def test_signed_hot_frames_go_to_pymavlink():
    """A signed ODOMETRY (the plant link never signs) is decoded by pymavlink: accepted without
    a key, refused as bad_signature by a decoder that has one and no matching signature."""
    signer = _mav(4, 1, 191)
    signer.signing.secret_key = b"k" * 32
    signer.signing.sign_outgoing = True
    b = codec.odometry_message(10**6, 1.0, 2.0, 0.1, 1.5, 0.0, 0.0).pack(signer)
    assert b[2] & 1
    _compare([b])
    keyed = mavlink.MAVLink(None, 250, 1)
    keyed.signing.secret_key = b"x" * 32
    keyed.signing.allow_unsigned_callback = lambda _m, _i: False
    dec = DatagramDecoder(keyed)
    assert dec.decode(b) == [] and dec.counts[BadInput.BAD_SIGNATURE] == 1
    # an unsigned hot frame on a signed link is refused too (pymavlink's path)
    assert dec.decode(_frames()[0]) == [] and dec.counts[BadInput.BAD_SIGNATURE] == 2


# --- the endpoint: sequence numbers and the tlog ------------------------------------------------

def test_endpoint_fast_pack_equals_pymavlink_pack(tmp_path):
    a = UdpEndpoint("127.0.0.1", 0, 1, codec.PLANT_COMPID, Tlog(tmp_path / "a.tlog"),
                         lambda: 123)
    b = UdpEndpoint("127.0.0.1", 0, 1, codec.PLANT_COMPID, Tlog(tmp_path / "b.tlog"),
                         lambda: 123)
    try:
        for k in range(300):  # wraps the sequence number
            tu = k * 5000
            d = 0.01 * (k % 7) if k % 3 else 0.0
            assert a.pack_fin_status(tu, d) == b.pack(codec.fin_status_message(tu, d))
            assert a.pack_odometry(tu, k, 2.0, 0.1, 1.5, d, 0.0) == \
                b.pack(codec.odometry_message(tu, k, 2.0, 0.1, 1.5, d, 0.0))
            assert a.pack_actuator(tu, d, k % 2 == 0, k % 5 == 0) == \
                b.pack(codec.actuator_message(tu, d, k % 2 == 0, k % 5 == 0))
            if k % 50 == 0:  # pymavlink's own messages keep the shared sequence number
                hb = mavlink.MAVLink_heartbeat_message(12, 0, 0, 0, 4, 3)
                assert a.pack(hb) == b.pack(hb)
        assert a.mav.seq == b.mav.seq
    finally:
        a.tlog.close()
        b.tlog.close()
        a.close()
        b.close()
    assert (tmp_path / "a.tlog").read_bytes() == (tmp_path / "b.tlog").read_bytes()


def test_recv_wait_times_out_and_receives():
    ep = UdpEndpoint("127.0.0.1", 0, 1, 1, Tlog(None))
    tx = UdpEndpoint("127.0.0.1", 0, 1, codec.PLANT_COMPID, Tlog(None))
    try:
        ep.set_recv_timeout(0.01)
        assert ep.recv_wait() is None
        tx.sendto(tx.pack_fin_status(5, 0.1) + tx.pack_odometry(5, 1, 2, 0, 1.5, 0, 0),
                  ("127.0.0.1", ep.port))
        got = ep.recv_wait()
        assert got is not None
        assert [m.get_type() for m in got[0]] == ["ACTUATOR_OUTPUT_STATUS", "ODOMETRY"]
        assert got[1][1] == tx.port
        assert list(ep.recv()) == []  # the non-blocking drain returns at once
    finally:
        ep.close()
        tx.close()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nonfinite_fields_refused_by_the_fast_path(value):
    # (theta = +-inf raises ValueError in math.cos, in pymavlink's path as in the fast one)
    for field in ("x", "z", "u", "w", "q") + (("theta",) if math.isnan(value) else ()):
        vals = dict(x=1.0, z=2.0, theta=0.1, u=1.5, w=0.0, q=0.0)
        vals[field] = value
        b = codec.encode_odometry(0, 1, 1, 1000, *vals.values())
        m = DatagramDecoder(mavlink.MAVLink(None, 250, 1)).decode(b)[0]
        smp, why = codec.sample_from_odometry(m)
        assert smp is None and why
    huge = dict(x=1e38, z=2.0, theta=0.1, u=1.5, w=0.0, q=0.0)
    m = _ref_decode(codec.encode_odometry(0, 1, 1, 1000, *huge.values()))
    assert codec.sample_from_odometry(m) == (None, "position out of range")


def test_sample_from_odometry_overflowing_sum_of_finite_fields():
    """Finite float64 fields whose sum overflows: checked one by one, not called non-finite."""
    m = codec.odometry_message(1000, 1.0, 2.0, 0.1, 1.5, 0.0, 0.0)
    m.y = m.vy = 1.7e308
    assert not math.isfinite(m.y + m.vy)
    smp, why = codec.sample_from_odometry(m)
    assert smp is not None and why == ""


@pytest.mark.parametrize("deg", [-179.0, -172.0, -120.0, -91.0, -45.0, 0.0, 8.0, 89.0, 91.0,
                                 120.0, 172.0, 179.0])
def test_pitch_does_not_fold_at_90_deg(deg):
    """The quaternion of a pure pitch beyond 90 deg reads back as that pitch (asin of the
    quaternion read 8 deg at a true 172 deg: a loop the supervisor could not see), on both the
    message path and the decoder's fast path, through float32 as on the wire."""
    from autopilot.core import Measurement
    from autopilot.runtime.mavlink_codec import sample_from_fields

    th = math.radians(deg)
    q = [codec.f32(v) for v in codec.theta_to_quat(th)]
    assert codec.quat_to_theta(q) == pytest.approx(th, abs=1e-6)
    smp, why = sample_from_fields(1, 0.0, 0.0, 5.0, *q, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0,
                                  mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD)
    assert why == "" and smp.theta == pytest.approx(th, abs=1e-6)
    m = codec.float32_measurement(Measurement(0.0, 1.0, 2.0, th, 1.5, 0.0, 0.0))
    assert m.theta == pytest.approx(th, abs=1e-6)
