"""MAVLink 2 signing of the plant link (a part of :mod:`.mavlink_codec`).

Signing (optional, ``auv-autopilot --plant-signing-key FILE``, ``auv-plant --signing-key FILE``):
:class:`LinkSigning` signs every outgoing frame and verifies every incoming one per the MAVLink 2
signing spec (SHA-256 of key + frame, truncated to 48 bits; a timestamp in 10 us units since
2015-01-01 strictly increasing per stream (link id, sysid, compid)), on the hot path too
(:meth:`DatagramDecoder.decode_sample_signed`, :meth:`FastCodec.frame_signed`). Unsigned,
badly signed and replayed frames are refused (counted as ``bad_signature``, by reason in
:attr:`LinkSigning.counts`).
"""

from __future__ import annotations

import hashlib
import time

from pymavlink.dialects.v20 import common as mavlink

from .mavlink_hotpath import _CRC16, x25crc16

__all__ = ["LinkSigning", "SIGNING_EPOCH_S", "SIGNATURE_LEN"]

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
