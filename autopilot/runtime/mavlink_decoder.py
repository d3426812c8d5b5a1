"""Datagram decoding of the MAVLink links (a part of :mod:`.mavlink_codec`): every frame of
one UDP datagram decoded, bad input counted by kind (:class:`BadInput`) and dropped.

Every datagram is decoded on its own (:class:`DatagramDecoder`), never as a byte stream: a
truncated packet cannot swallow the next datagram. Bad input is counted by kind and dropped.
The hot-path messages are decoded by :mod:`.mavlink_hotpath` (the plant's sample datagram and
the autopilot's command even without message objects: :meth:`DatagramDecoder.decode_sample`,
:meth:`DatagramDecoder.decode_command`), the rest by pymavlink; on a signed plant link every
frame is verified by :class:`.mavlink_signing.LinkSigning`.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

from .mavlink_hotpath import ACTUATOR_CODEC, FAST_CODECS, FIN_STATUS_CODEC, ODOMETRY_CODEC, x25crc16
from .mavlink_signing import SIGNATURE_LEN, LinkSigning, _crc_extra

__all__ = ["BadInput", "DatagramDecoder"]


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
