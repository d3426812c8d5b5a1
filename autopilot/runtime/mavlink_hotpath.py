"""The hot-path MAVLink 2 codec of the plant link: the three messages of every lockstep step
(ODOMETRY, ACTUATOR_OUTPUT_STATUS, HIL_ACTUATOR_CONTROLS) framed and parsed without
pymavlink's generic code, and MAVLink's X.25 CRC at C speed (a part of
:mod:`.mavlink_codec`; tests/runtime/test_mavlink_codec.py checks it against pymavlink).
"""

from __future__ import annotations

import math
import struct
from operator import itemgetter
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink

if TYPE_CHECKING:  # frame_signed is handed a LinkSigning: no import at run time
    from .mavlink_signing import LinkSigning

__all__ = [
    "FastCodec", "FAST_CODECS", "ODOMETRY_CODEC", "FIN_STATUS_CODEC", "ACTUATOR_CODEC",
    "x25crc16", "encode_message", "encode_odometry", "encode_fin_status", "encode_actuator",
    "odometry_payload", "fin_status_payload", "actuator_payload",
]


# MAVLink's X.25 CRC (CRC-16/MCRF4XX) at C speed: the ``fastcrc`` package, which pymavlink uses
# for its own CRC when it is installed (``mavlink.mcrf4xx``, class ``mavlink.x25crc``). Without it
# pymavlink silently falls back to a pure-Python CRC (~35 us per ODOMETRY frame instead of
# ~0.1 us): refuse to run that slowly.
try:
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError as exc:
    raise ImportError(
        "autopilot.runtime needs the 'fastcrc' package (MAVLink's CRC at C speed, also used by "
        "pymavlink): pip install 'fastcrc>=0.5'") from exc
if getattr(mavlink, "mcrf4xx", None) is not _mcrf4xx:
    raise ImportError(
        "pymavlink does not use fastcrc for its CRC (mavlink.mcrf4xx is "
        f"{getattr(mavlink, 'mcrf4xx', None)!r}): install fastcrc where pymavlink can import it, "
        "or upgrade pymavlink (2.4.50 uses it)")


def x25crc16(buf: bytes) -> int:
    """MAVLink's X.25 CRC of ``buf`` (fastcrc's CRC-16/MCRF4XX, initial 0xFFFF: pymavlink's)."""
    return _mcrf4xx(buf, 0xFFFF)


# --- the hot-path codec ------------------------------------------------------------------
#
# The three messages of every lockstep step (ODOMETRY, ACTUATOR_OUTPUT_STATUS,
# HIL_ACTUATOR_CONTROLS) are framed and parsed here instead of by pymavlink's generic code:
# precompiled struct.Struct payloads, the message's CRC_EXTRA taken from pymavlink's dialect class
# at import time, MAVLink 2 framing with sequence numbers and payload zero-truncation, and the
# X.25 CRC in one C call (:func:`x25crc16`). The bytes are those of ``msg.pack(mav)`` and the
# decoded messages are instances of pymavlink's classes with the attributes its ``decode`` sets
# (tests/runtime/test_mavlink_codec.py checks both). Everything else (HEARTBEAT, the GCS link, signed
# frames) stays on pymavlink.

_V2_HEADER = struct.Struct("<BBBBBBBHB")
_Header = mavlink.MAVLink_header
_new = object.__new__
_CRC16 = struct.Struct("<H")


class FastCodec:
    """MAVLink 2 encoder/decoder of one message type of the common dialect (unsigned frames)."""

    __slots__ = ("cls", "msgid", "name", "crc_extra", "payload", "size", "_extra", "_id_lo",
                 "_id_hi", "_scalar_names", "_scalars", "_arrays", "_const", "_pack_order",
                 "_fieldnames")

    def __init__(self, cls) -> None:
        fmt = cls.unpacker.format
        if "s" in fmt or "c" in fmt or cls.instance_field is not None:
            raise ValueError(f"{cls.msgname}: char fields / instances are not supported")
        self.cls = cls
        self.msgid = cls.id
        self.name = cls.msgname
        self.crc_extra = cls.crc_extra
        self.payload = struct.Struct(fmt)
        self.size = self.payload.size
        self._extra = bytes((cls.crc_extra,))
        self._id_lo, self._id_hi = cls.id & 0xFFFF, cls.id >> 16
        self._fieldnames = cls.fieldnames
        # Where pymavlink's decode takes each field from the unpacked tuple (wire order):
        # scalars by index, arrays as lists of a slice; in the order of cls.fieldnames.
        lens = cls.lengths
        scalars, arrays = [], []
        for i, name in enumerate(cls.fieldnames):
            order = cls.orders[i]
            n, tip = lens[order], sum(lens[:order])
            if n == 1:
                scalars.append((name, tip))
            else:
                arrays.append((name, slice(tip, tip + n)))
        self._scalar_names = tuple(name for name, _ in scalars)
        idx = [tip for _, tip in scalars]
        #: t -> the tuple of the scalar fields (itemgetter returns a bare value for one index)
        self._scalars = (itemgetter(*idx) if len(idx) > 1 else
                         (lambda t, i=idx[0]: (t[i],)) if idx else (lambda t: ()))
        self._arrays = tuple(arrays)
        # the other attributes pymavlink's decode leaves on a message (besides _header,
        # _payload, _msgbuf and _crc, which are per frame)
        self._const = {"_fieldnames": cls.fieldnames, "_type": cls.msgname, "_signed": False,
                       "_link_id": None, "_instances": None, "_instance_field": None,
                       "_instance_offset": cls.instance_offset}
        self._pack_order = [(name, cls.array_lengths[j])
                            for j, name in enumerate(cls.ordered_fieldnames)]

    def frame(self, payload: bytes, seq: int, sysid: int, compid: int) -> bytes:
        """The MAVLink 2 frame of a full-size ``payload`` (trailing zero bytes removed, at
        least one byte kept, as pymavlink does)."""
        p = payload.rstrip(b"\0") or payload[:1]
        body = _V2_HEADER.pack(0xFD, len(p), 0, 0, seq, sysid, compid, self._id_lo,
                               self._id_hi) + p
        return body + _CRC16.pack(x25crc16(body[1:] + self._extra))

    def frame_signed(self, payload: bytes, seq: int, sysid: int, compid: int,
                     signing: LinkSigning) -> bytes:
        """:meth:`frame` signed by ``signing`` (incompat flag MAVLINK_IFLAG_SIGNED, then the
        13-byte signature block): the bytes pymavlink's ``pack`` gives with the same key,
        link id and timestamp."""
        p = payload.rstrip(b"\0") or payload[:1]
        body = _V2_HEADER.pack(0xFD, len(p), 1, 0, seq, sysid, compid, self._id_lo,
                               self._id_hi) + p
        return signing.sign(body + _CRC16.pack(x25crc16(body[1:] + self._extra)))

    def pack_fields(self, msg) -> bytes:
        """The full-size payload of a pymavlink message object of this type."""
        args = []
        for name, n in self._pack_order:
            v = getattr(msg, name)
            if n:
                args.extend(v[k] for k in range(n))
            else:
                args.append(v)
        return self.payload.pack(*args)

    def decode(self, buf):
        """Decode one unsigned frame (exactly its bytes); return (message, "") or (None, why)
        with pymavlink's error text for a bad CRC."""
        crc = buf[-2] | (buf[-1] << 8)
        crc2 = x25crc16(buf[1:-2] + self._extra)
        if crc != crc2:
            return None, (f"invalid MAVLink CRC in msgID {self.msgid} 0x{crc:04x} should be "
                          f"0x{crc2:04x}")  # pymavlink's text
        mlen = buf[1]
        size = self.size
        pl = buf[10:-2]
        if mlen < size:  # MAVLink 2 zero-truncation: restore the trailing zero bytes
            pl = bytes(pl) + bytes(size - mlen)
        elif mlen > size:
            pl = pl[:size]
        buf = bytearray(buf)
        t = self.payload.unpack(pl)
        d = self._const.copy()
        d.update(zip(self._scalar_names, self._scalars(t)))  # noqa: B905 - equal lengths
        for name, part in self._arrays:
            d[name] = list(t[part])
        d["_header"] = _Header(self.msgid, buf[2], buf[3], mlen, buf[4], buf[5], buf[6])
        d["_payload"] = buf[6:-2]
        d["_msgbuf"] = buf
        d["_crc"] = crc
        m = _new(self.cls)
        m.__dict__ = d
        return m, ""


ODOMETRY_CODEC = FastCodec(mavlink.MAVLink_odometry_message)
FIN_STATUS_CODEC = FastCodec(mavlink.MAVLink_actuator_output_status_message)
ACTUATOR_CODEC = FastCodec(mavlink.MAVLink_hil_actuator_controls_message)
#: message id -> codec of the hot-path messages (decoded without pymavlink)
FAST_CODECS = {c.msgid: c for c in (ODOMETRY_CODEC, FIN_STATUS_CODEC, ACTUATOR_CODEC)}

# The hand-written packers below list the fields in pymavlink's wire order: check it.
assert [n for n, _ in ODOMETRY_CODEC._pack_order] == [
    "time_usec", "x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed",
    "pose_covariance", "velocity_covariance", "frame_id", "child_frame_id", "reset_counter",
    "estimator_type", "quality"]
assert ODOMETRY_CODEC._pack_order[4][1] == 4 and ODOMETRY_CODEC._pack_order[11][1] == 21
assert FIN_STATUS_CODEC._pack_order == [("time_usec", 0), ("active", 0), ("actuator", 32)]
assert ACTUATOR_CODEC._pack_order == [("time_usec", 0), ("flags", 0), ("controls", 16),
                                      ("mode", 0)]

_NAN = float("nan")
_ODO_PACK = ODOMETRY_CODEC.payload.pack
_ODO_TAIL = ((_NAN,) + (0.0,) * 20) * 2 + (
    mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE,
    100)
_FIN_PACK = FIN_STATUS_CODEC.payload.pack
_ZEROS31 = (0.0,) * 31
_ACT_PACK = ACTUATOR_CODEC.payload.pack
_ZEROS15 = (0.0,) * 15
_MODE_DISARMED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_MODE_ARMED = _MODE_DISARMED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_FLAG_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP
_cos, _sin = math.cos, math.sin


def odometry_payload(time_usec: int, x: float, z: float, theta: float, u: float, w: float,
                     q: float) -> bytes:
    """The payload of :func:`odometry_message` (full size)."""
    ht = 0.5 * theta
    return _ODO_PACK(time_usec, x, 0.0, z, _cos(ht), 0.0, _sin(ht), 0.0, u, 0.0, w, 0.0, q, 0.0,
                     *_ODO_TAIL)


def fin_status_payload(time_usec: int, delta: float) -> bytes:
    """The payload of :func:`fin_status_message` (full size)."""
    return _FIN_PACK(time_usec, 1, delta, *_ZEROS31)


def actuator_payload(time_usec: int, delta_c: float, armed: bool, lockstep: bool) -> bytes:
    """The payload of :func:`actuator_message` (full size)."""
    return _ACT_PACK(time_usec, _FLAG_LOCKSTEP if lockstep else 0, delta_c, *_ZEROS15,
                     _MODE_ARMED if armed else _MODE_DISARMED)


def encode_odometry(seq: int, sysid: int, compid: int, *args) -> bytes:
    """``odometry_message(*args).pack(mav)`` for a MAVLink with this seq/sysid/compid."""
    return ODOMETRY_CODEC.frame(odometry_payload(*args), seq, sysid, compid)


def encode_fin_status(seq: int, sysid: int, compid: int, *args) -> bytes:
    return FIN_STATUS_CODEC.frame(fin_status_payload(*args), seq, sysid, compid)


def encode_actuator(seq: int, sysid: int, compid: int, *args) -> bytes:
    return ACTUATOR_CODEC.frame(actuator_payload(*args), seq, sysid, compid)


def encode_message(msg, seq: int, sysid: int, compid: int) -> bytes:
    """Any message of a hot-path type (every field as set on ``msg``), framed by the fast
    codec: equals ``msg.pack(mav)`` (unsigned MAVLink 2)."""
    c = FAST_CODECS[msg.id]
    return c.frame(c.pack_fields(msg), seq, sysid, compid)
