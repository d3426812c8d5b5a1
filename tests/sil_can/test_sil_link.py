"""The wire format of the SIL link: CRC, float32 encoding, datagram decoding, tlog."""

from __future__ import annotations

import math
import os

import fastcrc.crc16
import pytest
from pymavlink import mavutil
from pymavlink.generator.mavcrc import x25crc_slow

from autopilot.core import Measurement
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import BadInput, DatagramDecoder, mavlink
from autopilot.runtime.tlog import Tlog


def _mav(sysid=1):
    return mavlink.MAVLink(None, sysid, 1)


def test_pymavlink_crc_is_fastcrc():
    """pymavlink's own CRC (every frame it packs or decodes) runs on fastcrc, not on its
    pure-Python fallback; no class of ours replaces it."""
    assert mavlink.mcrf4xx is fastcrc.crc16.mcrf4xx
    assert mavlink.x25crc is mavlink._x25crc_fast
    for n in range(0, 300, 3):
        data = os.urandom(n)
        c = mavlink.x25crc(data)
        assert c.crc == x25crc_slow(data).crc == codec.x25crc16(data)
        c.accumulate(b"\x2a")
        ref = x25crc_slow(data)
        ref.accumulate(b"\x2a")
        assert c.crc == ref.crc


def test_float32_measurement_is_the_odometry_path():
    m = Measurement(1.25, 12.3456789, 15.000001, 0.123456789, 1.5123, -0.0345, 0.0123456)
    enc = codec.float32_measurement(m)
    msg = _mav().decode(bytearray(codec.odometry_message(1250000, m.x, m.z, m.theta, m.u, m.w,
                                                         m.q).pack(_mav())))
    smp, why = codec.sample_from_odometry(msg)
    assert why == ""
    assert (enc.x, enc.z, enc.theta, enc.u, enc.w, enc.q) == (smp.x, smp.z, smp.theta, smp.u,
                                                              smp.w, smp.q)
    assert enc.t == m.t and abs(enc.theta - m.theta) < 1e-6
    assert codec.float32_command(0.1) == mavlink.MAVLink(None).decode(bytearray(
        codec.actuator_message(0, 0.1, True, True).pack(_mav()))).controls[0]


def test_time_usec_grid():
    for rate in (100.0, 200.0, 137.0):
        h = 1.0 / rate
        for k in (0, 1, 999, 12345):
            tu = codec.time_usec_of(k, h)
            assert int(round(tu / (h * 1e6))) == k


def _odo(tu=1000, **kw):
    vals = dict(x=1.0, z=2.0, theta=0.1, u=1.5, w=0.0, q=0.0)
    vals.update(kw)
    return codec.odometry_message(tu, **vals)


def test_decoder_counts_and_drops_bad_frames():
    mav = _mav()
    good = _odo().pack(mav)
    dec = DatagramDecoder(_mav(250))
    assert [m.get_type() for m in dec.decode(good + good)] == ["ODOMETRY", "ODOMETRY"]
    assert dec.decode(b"\x01\x02hello" + good)[0].get_type() == "ODOMETRY"
    assert dec.counts[BadInput.GARBAGE] == 1
    assert dec.decode(good[:-5]) == []
    assert dec.counts[BadInput.TRUNCATED] == 1
    bad = bytearray(good)
    bad[20] ^= 0xFF
    assert dec.decode(bytes(bad)) == []
    assert dec.counts[BadInput.BAD_CRC] == 1
    unknown = bytearray(good)
    unknown[7:10] = (0xEE, 0xEE, 0x7F)  # message id 0x7FEEEE: not in the dialect
    assert dec.decode(bytes(unknown)) == []
    assert dec.counts[BadInput.UNKNOWN_ID] == 1
    assert dec.decode(b"\xfd\x05") == []
    assert dec.counts[BadInput.TRUNCATED] == 2
    for _ in range(200):  # random bytes never raise
        dec.decode(os.urandom(int.from_bytes(os.urandom(1), "big")))
    assert dec.decode(good)[0].get_type() == "ODOMETRY"


@pytest.mark.parametrize("field,value", [("x", math.nan), ("z", math.inf), ("u", -math.inf),
                                         ("q", math.nan), ("theta", math.nan)])
def test_nonfinite_samples_are_refused(field, value):
    msg = _mav().decode(bytearray(_odo(**{field: value}).pack(_mav())))
    smp, why = codec.sample_from_odometry(msg)
    assert smp is None and why


def test_nonfinite_command_refused():
    msg = _mav().decode(bytearray(codec.actuator_message(5, math.nan, True, True).pack(_mav())))
    v, why = codec.command_from_actuator(msg)
    assert v is None and why


def test_tlog_readable_by_pymavlink(tmp_path):
    log = Tlog(tmp_path / "x.tlog")
    mav = _mav()
    for k in range(5):
        log.write(k * 5000, _odo(tu=k * 5000).pack(mav))
        log.write(k * 5000, codec.actuator_message(k * 5000, 0.01 * k, True, True).pack(mav))
    log.close()
    conn = mavutil.mavlink_connection(str(tmp_path / "x.tlog"))
    types = []
    while (m := conn.recv_match()) is not None:
        types.append(m.get_type())
        assert m._timestamp == pytest.approx(int(m.time_usec) * 1e-6)
    assert types == ["ODOMETRY", "HIL_ACTUATOR_CONTROLS"] * 5
