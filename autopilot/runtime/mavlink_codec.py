"""The MAVLink 2 side of the plant link, shared by the autopilot runtime and the simulated plant
(``sim_plant``): message ids, message builders, the hot-path codec, datagram decoding, validation.
The socket is :mod:`autopilot.runtime.udp`, the telemetry log :mod:`autopilot.runtime.tlog`.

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
  fore, starboard, aft, port beams; ``time_boot_ms`` the measurement time on the plant's
  clock; cm; ``signal_quality`` 1 for no return), ``type`` MAV_DISTANCE_SENSOR_ULTRASOUND
  (acoustic), ``horizontal_fov`` = ``vertical_fov`` = :data:`RANGE_FOV_RAD` (3 deg beams),
  ``orientation`` MAV_SENSOR_ROTATION_PITCH_270 (down) for the altimeter with a zero
  quaternion, MAV_SENSOR_ROTATION_CUSTOM for a DVL beam with ``quaternion``
  = :func:`beam_quaternion` (w, x, y, z: the rotation of the sensor's forward axis onto the
  beam's direction in the body frame FRD).

* plant -> autopilot: ``HEARTBEAT`` at start (MAV_STATE_ACTIVE) and at the end of the scenario
  (MAV_STATE_POWEROFF), so a runtime started without ``--duration`` knows the run is over.

Signing (optional, ``auv-autopilot --plant-signing-key FILE``, ``auv-plant --signing-key FILE``):
:class:`LinkSigning` signs every outgoing frame and verifies every incoming one per the MAVLink 2
signing spec (SHA-256 of key + frame, truncated to 48 bits; a timestamp in 10 us units since
2015-01-01 strictly increasing per stream (link id, sysid, compid)), on the hot path too
(:meth:`DatagramDecoder.decode_sample_signed`, :meth:`FastCodec.frame_signed`). Unsigned,
badly signed and replayed frames are refused (counted as ``bad_signature``, by reason in
:attr:`LinkSigning.counts`).

Every datagram is decoded on its own (:class:`DatagramDecoder`), never as a byte stream: a
truncated packet cannot swallow the next datagram. Bad input is counted by kind and dropped.

The float32 rounding of the link is exposed as :func:`float32_measurement` and
:func:`float32_command`, so the in-process closed loop can fly through exactly the encoding the
processes use (``sim_plant.link`` re-exports them).
"""

from __future__ import annotations

import hashlib
import math
import struct
import time
from operator import itemgetter
from typing import NamedTuple

from pymavlink.dialects.v20 import common as mavlink

from autopilot.core import Measurement
from autopilot.params import SHARED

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
]

AUTOPILOT_SYSID = 1
AUTOPILOT_COMPID = mavlink.MAV_COMP_ID_AUTOPILOT1
#: The simulated plant speaks as a separate system (a "simulator" peer, as PX4's gazebo bridge).
PLANT_SYSID = 1
PLANT_COMPID = mavlink.MAV_COMP_ID_USER1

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


# --- the hot-path codec ------------------------------------------------------------------
#
# The three messages of every lockstep step (ODOMETRY, ACTUATOR_OUTPUT_STATUS,
# HIL_ACTUATOR_CONTROLS) are framed and parsed here instead of by pymavlink's generic code:
# precompiled struct.Struct payloads, the message's CRC_EXTRA taken from pymavlink's dialect class
# at import time, MAVLink 2 framing with sequence numbers and payload zero-truncation, and the
# X.25 CRC in one C call (:func:`x25crc16`). The bytes are those of ``msg.pack(mav)`` and the
# decoded messages are instances of pymavlink's classes with the attributes its ``decode`` sets
# (tests/test_mavlink_codec.py checks both). Everything else (HEARTBEAT, the GCS link, signed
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


#: MAVLink signing timestamps count 10 us units from this Unix time [s] (2015-01-01 00:00 UTC)
SIGNING_EPOCH_S = 1420070400
#: link id (1 byte) + timestamp (6 bytes) + signature (6 bytes)
SIGNATURE_LEN = 13
#: a new stream may start at most this far behind the link's own timestamp [10 us] (1 min, as
#: pymavlink and the MAVLink spec's suggestion)
_NEW_STREAM_SLACK = 6_000_000


def _crc_extra(msgid: int) -> int | None:
    cls = mavlink.mavlink_map.get(msgid)
    return None if cls is None else cls.crc_extra


class LinkSigning:
    """MAVLink 2 signing of one link (the plant link; the GCS link uses pymavlink's own).

    Outgoing: :meth:`sign` appends link id, timestamp and the 48-bit signature
    sha256(key + frame + link id + timestamp)[:6] to a frame whose incompat flags carry
    MAVLINK_IFLAG_SIGNED. The timestamp is the wall clock in 10 us units since 2015-01-01,
    and at least one more than the last one used (strictly increasing).

    Incoming: :meth:`check` verifies the signature first, then the timestamp: it must exceed the
    last one accepted on its stream (link id, sysid, compid), or, for a stream not seen before,
    be at most one minute behind this link's timestamp. Only a frame that passes both updates
    the stream (unlike pymavlink, which records the timestamp of a frame before checking its
    signature: a forged frame with a future timestamp would lock the genuine stream out).
    Refusals are counted by reason in :attr:`counts` (``unsigned``, ``bad_signature``,
    ``replayed``); the port counts them as :attr:`BadInput.BAD_SIGNATURE` too.
    Raises ValueError for a key that is not 32 bytes."""

    __slots__ = ("link_id", "timestamp", "streams", "counts", "_h0", "_clock")

    def __init__(self, key: bytes, link_id: int = 0, clock=time.time) -> None:
        if len(key) != 32:
            raise ValueError(f"a MAVLink signing key has 32 bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id {link_id} not in [0, 255]")
        self._h0 = hashlib.sha256(bytes(key))
        self._clock = clock
        self.link_id = link_id
        self.timestamp = int((clock() - SIGNING_EPOCH_S) * 1e5)
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts = {"signed_ok": 0, "unsigned": 0, "bad_signature": 0, "replayed": 0}

    def _next_timestamp(self) -> int:
        ts = int((self._clock() - SIGNING_EPOCH_S) * 1e5)
        if ts <= self.timestamp:
            ts = self.timestamp + 1
        self.timestamp = ts
        return ts

    def sign(self, frame: bytes) -> bytes:
        """``frame`` (a MAVLink 2 frame with the signed flag set and its CRC) + the signature
        block, with the next timestamp."""
        ts = self._next_timestamp()
        tail = bytes((self.link_id,)) + ts.to_bytes(6, "little")
        h = self._h0.copy()
        h.update(frame)
        h.update(tail)
        return frame + tail + h.digest()[:6]

    def sign_frame(self, frame: bytes) -> bytes:
        """An unsigned MAVLink 2 frame (pymavlink's ``pack``) signed: flag set, CRC recomputed,
        signature appended. A MAVLink 1 frame or an unknown id raises ValueError."""
        if frame[0] != 0xFD:
            raise ValueError("MAVLink 1 frames cannot be signed")
        extra = _crc_extra(frame[7] | (frame[8] << 8) | (frame[9] << 16))
        if extra is None:
            raise ValueError("unknown message id: no CRC_EXTRA")
        body = bytearray(frame[:-2])
        body[2] |= 1
        return self.sign(bytes(body) + _CRC16.pack(x25crc16(bytes(body[1:]) + bytes((extra,)))))

    def resign(self, data: bytes) -> bytes:
        """A datagram of signed frames re-signed with new timestamps (a lockstep re-send: the
        same bytes again would be refused as a replay). Frames that are not signed MAVLink 2
        frames are left as they are."""
        out = []
        i, n = 0, len(data)
        while i < n:
            if data[i] != 0xFD or n - i < 12:
                out.append(data[i:])
                break
            length = 12 + data[i + 1] + (SIGNATURE_LEN if data[i + 2] & 1 else 0)
            f = data[i:i + length]
            out.append(self.sign(f[:-SIGNATURE_LEN]) if f[2] & 1 and len(f) == length else f)
            i += length
        return b"".join(out)

    def _mac_ok(self, frame) -> bool:
        h = self._h0.copy()
        h.update(frame[:-6])
        return h.digest()[:6] == bytes(frame[-6:])

    def check(self, frame) -> str:
        """Verify one whole signed frame: "" (accepted, stream updated) or the reason
        (``bad_signature``, ``replayed``), counted."""
        return self.check_frames((frame,))

    def check_frames(self, frames, count: bool = True) -> str:
        """:meth:`check` of several frames of one datagram, all or none: the streams are
        updated only when every frame passes (refusals counted only with ``count``)."""
        for f in frames:
            if not self._mac_ok(f):
                if count:
                    self.counts["bad_signature"] += 1
                return "bad_signature"
        pending: dict[tuple[int, int, int], int] = {}
        streams = self.streams
        for f in frames:
            key = (f[-13], f[5], f[6])
            ts = int.from_bytes(f[-12:-6], "little")
            last = pending.get(key, streams.get(key))
            if (ts + _NEW_STREAM_SLACK < self.timestamp) if last is None else ts <= last:
                if count:
                    self.counts["replayed"] += 1
                return "replayed"
            pending[key] = ts
        streams.update(pending)
        top = max(pending.values())
        if top > self.timestamp:
            self.timestamp = top
        self.counts["signed_ok"] += len(frames)
        return ""

    def unsigned(self) -> str:
        """Count an unsigned frame on the signed link; its reason."""
        self.counts["unsigned"] += 1
        return "unsigned"


ODOMETRY_CODEC = FastCodec(mavlink.MAVLink_odometry_message)
FIN_STATUS_CODEC = FastCodec(mavlink.MAVLink_actuator_output_status_message)
ACTUATOR_CODEC = FastCodec(mavlink.MAVLink_hil_actuator_controls_message)
#: message id -> codec of the hot-path messages (decoded without pymavlink)
FAST_CODECS = {c.msgid: c for c in (ODOMETRY_CODEC, FIN_STATUS_CODEC, ACTUATOR_CODEC)}

#: the beam width sent as horizontal_fov and vertical_fov [rad] (acoustic beams of 2-4 deg)
RANGE_FOV_RAD = math.radians(3.0)

# The hand-written packers below list the fields in pymavlink's wire order: check it.
assert [n for n, _ in ODOMETRY_CODEC._pack_order] == [
    "time_usec", "x", "y", "z", "q", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed",
    "pose_covariance", "velocity_covariance", "frame_id", "child_frame_id", "reset_counter",
    "estimator_type", "quality"]
assert ODOMETRY_CODEC._pack_order[4][1] == 4 and ODOMETRY_CODEC._pack_order[11][1] == 21
assert FIN_STATUS_CODEC._pack_order == [("time_usec", 0), ("active", 0), ("actuator", 32)]
assert ACTUATOR_CODEC._pack_order == [("time_usec", 0), ("flags", 0), ("controls", 16),
                                      ("mode", 0)]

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


_DS_TYPE = mavlink.MAV_DISTANCE_SENSOR_ULTRASOUND
_Q_ZERO = (0.0, 0.0, 0.0, 0.0)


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


def _id3(msgid: int) -> bytes:
    return bytes((msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16))


_FIN_ID3, _ODO_ID3, _ACT_ID3 = (_id3(c.msgid) for c in (FIN_STATUS_CODEC, ODOMETRY_CODEC,
                                                         ACTUATOR_CODEC))
_FIN_EXTRA, _ODO_EXTRA, _ACT_EXTRA = (c._extra for c in (FIN_STATUS_CODEC, ODOMETRY_CODEC,
                                                         ACTUATOR_CODEC))
#: leading fields of the payloads (pymavlink's wire order, checked above)
_FIN_HEAD = struct.Struct("<QIf")  # time_usec, active, actuator[0]
_ODO_HEAD = struct.Struct("<Q13f")  # time_usec, x y z, q[4], vx vy vz, roll/pitch/yawspeed
_ODO_FRAMES = struct.Struct("<BB")  # frame_id, child_frame_id (offset 228)
_ACT_HEAD = struct.Struct("<QQf")  # time_usec, flags, controls[0]
assert ODOMETRY_CODEC.payload.format.startswith("<Qfff4fffffff21f21fBB")
_ZERO16, _ZERO20, _ZERO230 = bytes(16), bytes(20), bytes(230)


class BadInput:
    """Kinds of bad input counted on a port (keys of :attr:`DatagramDecoder.counts`)."""

    GARBAGE = "garbage"  # bytes that are not a MAVLink frame
    TRUNCATED = "truncated"  # a frame cut short
    BAD_CRC = "bad_crc"
    BAD_SIGNATURE = "bad_signature"  # missing/invalid signature on a signed link
    UNKNOWN_ID = "unknown_id"  # message id not in the common dialect
    INVALID = "invalid"  # a known message whose fields are non-finite / out of range
    TIME = "time"  # time going backwards or repeated
    UNEXPECTED = "unexpected"  # a valid message that this port does not take, or foreign sysid

    ALL = (GARBAGE, TRUNCATED, BAD_CRC, BAD_SIGNATURE, UNKNOWN_ID, INVALID, TIME, UNEXPECTED)


class DatagramDecoder:
    """Decode every MAVLink frame of one UDP datagram, counting and dropping bad ones.

    Each datagram is parsed on its own. Bytes before a frame start are garbage (counted once per
    run of bytes); a frame longer than the rest of the datagram is truncated (the rest dropped);
    a bad CRC or signature drops the rest of the datagram; an unknown message id is skipped.
    """

    def __init__(self, mav: mavlink.MAVLink, fast: bool = True) -> None:
        self.mav = mav
        #: hot-path message ids decoded by :class:`FastCodec` (unsigned frames, while the
        #: MAVLink object has no signing key); everything else goes to pymavlink
        self.fast = FAST_CODECS if fast else {}
        #: this module's signing of the link (the plant link), or None: every frame must then be
        #: signed and is verified by it (:meth:`decode`, :meth:`decode_sample_signed`)
        self.signing: LinkSigning | None = None
        self.counts: dict[str, int] = {k: 0 for k in BadInput.ALL}
        self.packets = 0  # good frames
        self.datagrams = 0
        self.last_error = ""
        #: (sysid, compid) of the header of the last frame refused for its signature
        self.refused_src: tuple[int, int] | None = None

    def bad(self, kind: str, detail: str = "") -> None:
        self.counts[kind] += 1
        self.last_error = f"{kind}: {detail}" if detail else kind

    @property
    def bad_total(self) -> int:
        return sum(self.counts.values())

    def decode_sample(self, data: bytes):
        """The plant's sample datagram (ACTUATOR_OUTPUT_STATUS + ODOMETRY, unsigned, valid
        CRCs) without message objects: (fin frame, time_usec, actuator[0], ODOMETRY frame,
        ODOMETRY fields for :func:`sample_from_fields`), counted as :meth:`decode` counts it.
        None for anything else, nothing counted: then :meth:`decode` it."""
        n = len(data)
        if n < 22 or data[0] != 0xFD or data[2] & 1 or data[7:10] != _FIN_ID3:
            return None
        la = 12 + data[1]
        if n < la + 12 or data[la] != 0xFD or data[la + 2] & 1 or \
                data[la + 7:la + 10] != _ODO_ID3 or la + 12 + data[la + 1] != n or \
                self.mav.signing.secret_key is not None or self.signing is not None:
            return None
        if (data[la - 2] | (data[la - 1] << 8)) != x25crc16(data[1:la - 2] + _FIN_EXTRA) or \
                (data[n - 2] | (data[n - 1] << 8)) != x25crc16(data[la + 1:n - 2] + _ODO_EXTRA):
            return None
        ftu, v, o = self._sample_fields(data, la)
        return data[:la], ftu, v, data[la:], o

    def decode_command(self, data: bytes):
        """The autopilot's HIL_ACTUATOR_CONTROLS datagram (one unsigned frame, valid CRC)
        without a message object: (frame, time_usec, controls[0]), counted as :meth:`decode`
        counts it. None for anything else, nothing counted: then :meth:`decode` it."""
        n = len(data)
        if n < 12 or data[0] != 0xFD or data[2] & 1 or data[7:10] != _ACT_ID3 or \
                12 + data[1] != n or self.mav.signing.secret_key is not None or \
                self.signing is not None or (data[n - 2] | (data[n - 1] << 8)) != x25crc16(data[1:n - 2] + _ACT_EXTRA):
            return None
        return self._command_fields(data)

    def _sample_fields(self, data: bytes, la: int):
        """(fin time_usec, actuator[0], ODOMETRY fields) of a checked sample datagram whose
        ODOMETRY frame starts at ``la`` (MAVLink 2 zero-truncated payloads padded back);
        counted as one datagram of two packets."""
        fl = data[1]
        if fl >= 16:
            ftu, _active, v = _FIN_HEAD.unpack_from(data, 10)
        else:
            ftu, _active, v = _FIN_HEAD.unpack_from(data[10:10 + fl] + _ZERO16[fl:])
        ol = data[la + 1]
        if ol >= 230:
            o = _ODO_HEAD.unpack_from(data, la + 10) + _ODO_FRAMES.unpack_from(data, la + 238)
        else:
            pl = data[la + 10:la + 10 + ol] + _ZERO230[ol:]
            o = _ODO_HEAD.unpack_from(pl) + _ODO_FRAMES.unpack_from(pl, 228)
        self.datagrams += 1
        self.packets += 2
        return ftu, v, o

    def _command_fields(self, data: bytes):
        """(frame, time_usec, controls[0]) of a checked HIL_ACTUATOR_CONTROLS datagram;
        counted as one datagram of one packet."""
        ml = data[1]
        if ml >= 20:
            tu, _flags, v = _ACT_HEAD.unpack_from(data, 10)
        else:
            tu, _flags, v = _ACT_HEAD.unpack_from(data[10:10 + ml] + _ZERO20[ml:])
        self.datagrams += 1
        self.packets += 1
        return data, tu, v

    def decode_sample_signed(self, data: bytes):
        """:meth:`decode_sample` of a signed sample datagram (both frames signed, valid CRCs,
        good signatures, fresh timestamps: :meth:`LinkSigning.check_frames`). None for
        anything else, nothing counted and no stream updated: then :meth:`decode` it (which
        counts the refusal)."""
        n = len(data)
        if n < 48 or data[0] != 0xFD or not data[2] & 1 or data[7:10] != _FIN_ID3:
            return None
        la = 25 + data[1]
        if n < la + 25 or data[la] != 0xFD or not data[la + 2] & 1 or \
                data[la + 7:la + 10] != _ODO_ID3 or la + 25 + data[la + 1] != n:
            return None
        ca, co = la - 13, n - 13  # the CRCs end where the signature blocks begin
        if (data[ca - 2] | (data[ca - 1] << 8)) != x25crc16(data[1:ca - 2] + _FIN_EXTRA) or \
                (data[co - 2] | (data[co - 1] << 8)) != x25crc16(data[la + 1:co - 2] + _ODO_EXTRA):
            return None
        fin, odo = data[:la], data[la:]
        if self.signing.check_frames((fin, odo), False):
            return None
        ftu, v, o = self._sample_fields(data, la)
        return fin, ftu, v, odo, o

    def decode_command_signed(self, data: bytes):
        """:meth:`decode_command` of a signed HIL_ACTUATOR_CONTROLS datagram (as
        :meth:`decode_sample_signed`)."""
        n = len(data)
        if n < 25 or data[0] != 0xFD or not data[2] & 1 or data[7:10] != _ACT_ID3 or \
                25 + data[1] != n or \
                (data[n - 15] | (data[n - 14] << 8)) != x25crc16(data[1:n - 15] + _ACT_EXTRA):
            return None
        if self.signing.check_frames((data,), False):
            return None
        return self._command_fields(data)

    def _signed_frame(self, data: bytes, i: int, length: int) -> str:
        """The signing verdict on the frame data[i:i + length] of a signed link: "" or the
        bad-input kind (bad CRC before the signature, so noise is told from forgery)."""
        sg = self.signing
        if data[i] != 0xFD or not data[i + 2] & 1:
            self.bad(BadInput.BAD_SIGNATURE, sg.unsigned())
            return BadInput.BAD_SIGNATURE
        frame = data[i:i + length]
        extra = _crc_extra(frame[7] | (frame[8] << 8) | (frame[9] << 16))
        if extra is not None and (frame[-15] | (frame[-14] << 8)) != \
                x25crc16(frame[1:-15] + bytes((extra,))):
            self.bad(BadInput.BAD_CRC, f"invalid MAVLink CRC in msgID {frame[7]}")
            return BadInput.BAD_CRC
        why = sg.check(frame)
        if why:
            self.bad(BadInput.BAD_SIGNATURE, why)
            return BadInput.BAD_SIGNATURE
        return ""

    def decode(self, data: bytes) -> list:
        self.datagrams += 1
        out = []
        n = len(data)
        i = 0
        fast = self.fast
        while i < n:
            b = data[i]
            if b == 0xFD:
                if n - i < 10:
                    self.bad(BadInput.TRUNCATED, f"{n - i} bytes of a v2 header")
                    break
                length = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
            elif b == 0xFE:
                if n - i < 6:
                    self.bad(BadInput.TRUNCATED, f"{n - i} bytes of a v1 header")
                    break
                length = 8 + data[i + 1]
            else:
                j = i + 1
                while j < n and data[j] not in (0xFD, 0xFE):
                    j += 1
                self.bad(BadInput.GARBAGE, f"{j - i} bytes")
                i = j
                continue
            if n - i < length:
                self.bad(BadInput.TRUNCATED, f"{n - i} of {length} bytes")
                break
            if self.signing is not None:
                if self._signed_frame(data, i, length):
                    break
                codec = fast.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
                if codec is not None:  # verified: the frame without its signature block
                    msg, why = codec.decode(data[i:i + length - SIGNATURE_LEN])
                    if msg is None:
                        self.bad(BadInput.BAD_CRC, why[:60])
                        break
                    msg._msgbuf = bytearray(data[i:i + length])
                    msg._signed = True
                    i += length
                    self.packets += 1
                    out.append(msg)
                    continue
            elif b == 0xFD and not data[i + 2] & 1:
                codec = fast.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
                if codec is not None and self.mav.signing.secret_key is None:
                    msg, why = codec.decode(data[i:i + length])
                    if msg is None:
                        self.bad(BadInput.BAD_CRC, why[:60])
                        break
                    i += length
                    self.packets += 1
                    out.append(msg)
                    continue
            buf = bytearray(data[i:i + length])
            try:
                msg = self.mav.decode(buf)
            except mavlink.MAVError as exc:
                text = str(exc)
                if "signature" in text:
                    self.refused_src = (buf[5], buf[6]) if b == 0xFD else (buf[3], buf[4])
                    self.bad(BadInput.BAD_SIGNATURE, text[:60])
                else:
                    self.bad(BadInput.BAD_CRC, text[:60])
                break
            except Exception as exc:  # noqa: BLE001 - a decoder bug must not kill the loop
                self.bad(BadInput.BAD_CRC, f"decode error {exc!r}"[:60])
                break
            i += length
            if isinstance(msg, mavlink.MAVLink_unknown):
                self.bad(BadInput.UNKNOWN_ID, f"id {msg.get_msgId()}")
                continue
            self.packets += 1
            out.append(msg)
        return out
