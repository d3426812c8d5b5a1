"""MAVLink 2 signing of the plant link in the hand-written codec (autopilot.runtime.mavlink_codec
LinkSigning, FastCodec.frame_signed, DatagramDecoder.decode_sample_signed / decode): checked
against pymavlink's own signing (same bytes out; each side accepts the other's frames), and
the refusals (unsigned, wrong key, replayed, stale new stream, corrupted) counted."""

from __future__ import annotations

import os

import pytest

from autopilot.runtime import mavlink_codec as codec

M = codec.mavlink
KEY = bytes(range(32))
TS = 123_456_789_000  # a signing timestamp [10 us]


def _signing(ts: int = TS, key: bytes = KEY, link_id: int = 3) -> codec.LinkSigning:
    """A LinkSigning whose next timestamp is ``ts`` (its clock reads before the epoch)."""
    s = codec.LinkSigning(key, link_id, clock=lambda: 0.0)
    s.timestamp = ts - 1
    return s


def _pymav(sysid: int, compid: int, ts: int = TS, key: bytes = KEY, link_id: int = 3):
    mav = M.MAVLink(None, sysid, compid)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = ts
    mav.signing.sign_outgoing = True
    return mav


def _pym_sample(mav, tu: int) -> bytes:
    out = b""
    for m in (codec.fin_status_message(tu, 0.02),
              codec.odometry_message(tu, -4.0, 15.0, 0.03, 1.25, 0.01, 0.002)):
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def _decoder(ts: int = TS) -> codec.DatagramDecoder:
    d = codec.DatagramDecoder(M.MAVLink(None, 1, 1))
    d.signing = _signing(ts)
    return d


@pytest.mark.parametrize("name", ["odometry", "fin", "actuator"])
def test_fast_signed_frames_are_pymavlinks_bytes(name: str) -> None:
    args = {"odometry": (codec.ODOMETRY_CODEC, codec.odometry_message(
                             5_000, -4.0, 15.0, 0.1, 1.25, 0.0, 0.0),
                         codec.odometry_payload(5_000, -4.0, 15.0, 0.1, 1.25, 0.0, 0.0)),
            "fin": (codec.FIN_STATUS_CODEC, codec.fin_status_message(5_000, -0.2),
                    codec.fin_status_payload(5_000, -0.2)),
            "actuator": (codec.ACTUATOR_CODEC, codec.actuator_message(5_000, 0.3, True, True),
                         codec.actuator_payload(5_000, 0.3, True, True))}
    c, msg, payload = args[name]
    mav = _pymav(1, 25)
    mav.seq = 17
    want = msg.pack(mav)
    got = c.frame_signed(payload, 17, 1, 25, _signing())
    assert got == want and len(got) == len(c.frame(payload, 17, 1, 25)) + 13


def test_sign_frame_of_a_pymavlink_message_is_pymavlinks_signed_frame() -> None:
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_ACTIVE, 3)
    unsigned = hb.pack(M.MAVLink(None, 1, 25))
    hb2 = M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_ACTIVE, 3)
    assert _signing().sign_frame(unsigned) == hb2.pack(_pymav(1, 25))
    with pytest.raises(ValueError):
        _signing().sign_frame(b"\xfe" + unsigned[1:])


def test_decoder_accepts_pymavlink_signed_samples_on_both_paths() -> None:
    data = _pym_sample(_pymav(1, 25), 10_000)
    plain = codec.DatagramDecoder(M.MAVLink(None, 1, 1)).decode_sample(
        _pym_sample(M.MAVLink(None, 1, 25), 10_000))
    d = _decoder()
    assert d.decode_sample(data) is None  # the unsigned fast path never takes a signed frame
    hot = d.decode_sample_signed(data)
    assert hot is not None and hot[1:3] == plain[1:3] and hot[4] == plain[4]
    assert hot[0] + hot[3] == data
    assert d.bad_total == 0 and d.signing.counts["signed_ok"] == 2
    # the general path: a fresh datagram (the same one again is a replay)
    d2 = _decoder()
    msgs = d2.decode(data)
    assert [m.get_type() for m in msgs] == ["ACTUATOR_OUTPUT_STATUS", "ODOMETRY"]
    assert msgs[1].time_usec == 10_000 and bytes(msgs[1]._msgbuf) == data[len(msgs[0]._msgbuf):]
    assert d2.bad_total == 0


def test_pymavlink_accepts_what_the_codec_signs() -> None:
    sg = _signing()
    frame = codec.ACTUATOR_CODEC.frame_signed(codec.actuator_payload(5_000, 0.3, True, True),
                                              0, 1, 1, sg)
    rx = M.MAVLink(None, 1, 25)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = TS - 100
    rx.signing.allow_unsigned_callback = lambda _m, _i: False
    m = rx.decode(bytearray(frame))
    assert m.get_type() == "HIL_ACTUATOR_CONTROLS" and rx.signing.goodsig_count == 1
    d = _decoder(TS - 100)
    hot = d.decode_command_signed(frame)
    assert hot is not None and hot[1] == 5_000 and hot[2] == pytest.approx(0.3)


def test_unsigned_wrongly_signed_replayed_stale_and_corrupt_frames_are_refused() -> None:
    d = _decoder()
    sg = d.signing
    # unsigned
    assert d.decode_sample_signed(_pym_sample(M.MAVLink(None, 1, 25), 1)) is None
    assert d.decode(_pym_sample(M.MAVLink(None, 1, 25), 1)) == []
    assert sg.counts["unsigned"] == 1 and d.counts["bad_signature"] == 1
    # another key
    bad = _pym_sample(_pymav(1, 25, key=os.urandom(32)), 2)
    assert d.decode_sample_signed(bad) is None and d.decode(bad) == []
    assert sg.counts["bad_signature"] == 1 and d.counts["bad_signature"] == 2
    # genuine, then the same bytes again (a replay), then an older genuine datagram
    mav = _pymav(1, 25, ts=TS + 10)
    first = _pym_sample(mav, 3)
    second = _pym_sample(mav, 4)
    assert d.decode_sample_signed(second) is not None
    assert d.decode_sample_signed(second) is None and d.decode(second) == []
    assert d.decode_sample_signed(first) is None and d.decode(first) == []
    assert sg.counts["replayed"] == 2 and d.counts["bad_signature"] == 4
    # a new stream (another compid) more than a minute behind: refused as replayed
    old = _pym_sample(_pymav(1, 26, ts=TS - 7_000_000), 5)
    assert d.decode(old) == [] and sg.counts["replayed"] == 3
    # one flipped bit: bad CRC (noise), not a signature refusal
    corrupt = bytearray(_pym_sample(mav, 6))
    corrupt[20] ^= 0x10
    assert d.decode(bytes(corrupt)) == [] and d.counts["bad_crc"] == 1
    assert d.counts["bad_signature"] == 5  # unchanged by the corrupt datagram


def test_a_forged_future_timestamp_does_not_lock_the_genuine_stream_out() -> None:
    """pymavlink records a frame's timestamp before checking its signature; this link checks
    the signature first, so a forgery far in the future changes nothing."""
    d = _decoder()
    forged = bytearray(_pym_sample(_pymav(1, 25, ts=TS + 10**9, key=os.urandom(32)), 1))
    assert d.decode(bytes(forged)) == []
    genuine = _pym_sample(_pymav(1, 25, ts=TS + 5), 2)
    assert d.decode_sample_signed(genuine) is not None
    # pymavlink, for the record, is locked out by the same forgery
    rx = M.MAVLink(None, 1, 1)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = TS
    rx.signing.allow_unsigned_callback = lambda _m, _i: False
    n1 = 12 + forged[1] + 13
    with pytest.raises(M.MAVError):
        rx.decode(forged[:n1])
    with pytest.raises(M.MAVError):
        rx.decode(bytearray(genuine[:12 + genuine[1] + 13]))


def test_resign_gives_fresh_timestamps_that_are_accepted() -> None:
    sg = _signing()
    d = _decoder(TS - 10)
    fin = codec.FIN_STATUS_CODEC.frame_signed(codec.fin_status_payload(7, 0.0), 0, 1, 25, sg)
    odo = codec.ODOMETRY_CODEC.frame_signed(
        codec.odometry_payload(7, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0), 1, 1, 25, sg)
    dg = fin + odo
    assert d.decode_sample_signed(dg) is not None
    assert d.decode_sample_signed(dg) is None  # the same bytes: a replay
    again = sg.resign(dg)
    assert again != dg and len(again) == len(dg)
    assert d.decode_sample_signed(again) is not None
    with pytest.raises(ValueError):
        codec.LinkSigning(b"short")
