"""Authentication of the fin-servo CAN frames (docs/can-security.md; a part of
:mod:`.servo_codec`): the authenticator frames' MAC, :class:`Signer` and :class:`Verifier`.

=============  =====  ==================  =====================================================
FIN_CMD_AUTH   0x301  autopilot -> servo  FRESHNESS uint32, MAC uint32 (optional, a key)
FIN_SRV_AUTH   0x381  servo -> autopilot  FRESHNESS uint32, MAC uint32 (optional, a key)
=============  =====  ==================  =====================================================

Off by default, AUTOSAR SecOC style: with a key each protected frame is followed by an
authenticator frame: FRESHNESS = the low 32 bits of the sender's 64-bit freshness value (+1 per
authenticated frame), MAC = the first 4 bytes of HMAC-SHA256(k, "AUVCAN1" | id (2 bytes, low
first) | the 8 data bytes | the 64-bit freshness, little-endian), k = HMAC-SHA256(key file's 32
bytes, "AUV fin-servo CAN SecOC v1") (a MAVLink signing key file can be reused without the two
protocols sharing a key). :class:`Signer` makes them, :class:`Verifier` checks them (the full
freshness reconstructed from the last accepted one).
"""

from __future__ import annotations

import hashlib
import hmac
from collections import Counter, deque
from typing import Any

__all__ = ["AUTH_REASONS", "MAC_BYTES", "can_mac", "derive_can_key", "Signer", "Verifier"]

#: Reasons an authenticator check can refuse, counted by :class:`Verifier` (``auth_ok`` counts
#: the frames it let through).
AUTH_REASONS = ("auth_missing", "auth_bad_mac", "auth_replay", "auth_duplicate")
_MAC_LABEL = b"AUVCAN1"
MAC_BYTES = 4
_FV_MOD = 1 << 32


def derive_can_key(key: bytes) -> bytes:
    """The CAN authentication key [32 bytes] derived from a key file's 32 bytes (so the same
    file can sign MAVLink without the two protocols sharing a key). Raises ValueError unless
    ``key`` is 16 to 64 bytes."""
    if not isinstance(key, (bytes, bytearray)) or not 16 <= len(key) <= 64:
        raise ValueError("a CAN key must be 16 to 64 bytes")
    return hmac.new(bytes(key), b"AUV fin-servo CAN SecOC v1", hashlib.sha256).digest()


def can_mac(k: bytes, frame_id: int, data: bytes, fv: int) -> bytes:
    """The truncated MAC [4 bytes] of one frame: HMAC-SHA256(k, "AUVCAN1" | id (2 bytes, low
    first) | data (8 bytes) | fv (8 bytes, little-endian))[:4]; ``k`` from
    :func:`derive_can_key`."""
    msg = _MAC_LABEL + bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + bytes(data) \
        + (fv & ((1 << 64) - 1)).to_bytes(8, "little")
    return hmac.new(k, msg, hashlib.sha256).digest()[:MAC_BYTES]


class Signer:
    """Makes the authenticator frames of one sender.

    Args:
        key: the key file's bytes (:func:`derive_can_key` is applied).
        auth_id: the id of this sender's authenticator frames (CMD_AUTH_ID or SRV_AUTH_ID).
        fv0: the freshness value before the first frame (0: the first frame carries 1). A
            restarted sender must start above what it sent before (docs/can-security.md).
    """

    def __init__(self, key: bytes, auth_id: int, fv0: int = 0) -> None:
        self.k = derive_can_key(key)
        self.auth_id = auth_id
        self.fv = int(fv0)

    def sign(self, frame_id: int, data: bytes) -> bytes:
        """The 8 data bytes of the authenticator of (frame_id, data); the freshness + 1."""
        self.fv += 1
        return (self.fv % _FV_MOD).to_bytes(4, "little") + can_mac(self.k, frame_id, data,
                                                                   self.fv)


class Verifier:
    """Checks the authenticator frames of one sender; holds the frames waiting for theirs.

    A protected frame is held (:meth:`hold`) until the next authenticator frame; that one
    (:meth:`check`) authenticates the newest held frame its MAC verifies with, at the full
    freshness value reconstructed from the 32 bits carried: the value above the last accepted
    one with those low bits (within 2**31), else the one at or below it. Accepted only when
    the MAC verifies at a freshness value above the last accepted one. Counted in ``counts``:
    ``auth_ok``; ``auth_missing`` a held frame no authenticator came for (pushed out by
    ``max_pending`` newer ones, or left behind by an authenticated newer one);
    ``auth_bad_mac`` an authenticator that verifies no held frame (forged, corrupted, or the
    wrong key); ``auth_replay`` one that verifies at a freshness value at or below the last
    accepted (a recorded frame sent again); ``auth_duplicate`` the last accepted authenticator
    once more (a duplicated frame: harmless, not a replay). Before the first accepted frame
    the freshness is taken as it comes (high bits 0). Holding several frames means a forged
    unauthenticated frame sent between a genuine frame and its authenticator displaces
    nothing.
    """

    def __init__(self, key: bytes, max_pending: int = 4) -> None:
        self.k = derive_can_key(key)
        self.max_pending = max_pending
        self.pending: deque[tuple[int, bytes, Any]] = deque()
        self.last_fv: int | None = None
        self.last_auth: bytes | None = None
        self.counts: Counter[str] = Counter({r: 0 for r in ("auth_ok", *AUTH_REASONS)})

    def hold(self, frame_id: int, data: bytes, obj: Any) -> None:
        """A validated protected frame waiting for its authenticator."""
        self.pending.append((frame_id, bytes(data), obj))
        while len(self.pending) > self.max_pending:
            self.pending.popleft()
            self.counts["auth_missing"] += 1

    def _full(self, fv32: int) -> tuple[int, bool]:
        last = self.last_fv
        if last is None:
            return fv32, True
        d = (fv32 - last) % _FV_MOD
        if 0 < d < _FV_MOD // 2:
            return last + d, True
        return last - ((last - fv32) % _FV_MOD), False

    def check(self, auth_data: bytes) -> tuple[int, bytes, Any] | None:
        """The held (frame_id, data, obj) this authenticator frame authenticates, or None
        (the reason counted). Raises nothing on any 8 bytes; a wrong length counts as
        ``auth_bad_mac``."""
        auth_data = bytes(auth_data)
        if len(auth_data) != 8:
            self.counts["auth_bad_mac"] += 1
            return None
        if auth_data == self.last_auth:
            self.counts["auth_duplicate"] += 1
            return None
        full, fresh = self._full(int.from_bytes(auth_data[:4], "little"))
        tag = auth_data[4:]
        if full < 0:
            self.counts["auth_bad_mac"] += 1
            return None
        for i in range(len(self.pending) - 1, -1, -1):
            fid, data, obj = self.pending[i]
            if not hmac.compare_digest(can_mac(self.k, fid, data, full), tag):
                continue
            if not fresh:
                del self.pending[i]
                self.counts["auth_replay"] += 1
                return None
            # the frames held before it got no authenticator; copies of it are dropped
            for _ in range(i):
                f0, d0, _o = self.pending.popleft()
                if (f0, d0) != (fid, data):
                    self.counts["auth_missing"] += 1
            self.pending.popleft()
            self.last_fv = full
            self.last_auth = auth_data
            self.counts["auth_ok"] += 1
            return fid, data, obj
        self.counts["auth_bad_mac"] += 1
        return None

    def refused(self) -> int:
        return sum(self.counts[r] for r in AUTH_REASONS if r != "auth_duplicate")
