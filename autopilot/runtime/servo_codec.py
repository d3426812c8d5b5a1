"""Codec of the fin-servo CAN protocol (``autopilot/data/fin_servo.dbc``): pure, no sockets.

The DBC is the one definition of the protocol; frames are encoded and decoded with cantools
from it. This module lives in the runtime, not in the core, because ``import cantools`` imports
python-can (and with it ``socket``): the core must stay free of both (tests/test_purity.py).

Frames (standard 11-bit ids, DLC 8, little-endian, reserved bits 0):

=============  =====  ==================  =====================================================
frame          id     direction           signals
=============  =====  ==================  =====================================================
FIN_CMD        0x201  autopilot -> servo  CMD_ANGLE int16 0.01 deg [-180, 180], ENABLE,
                                          LOCKSTEP, COUNTER 4 bit, STEP uint32, CRC
FIN_STATUS     0x181  servo -> autopilot  MEAS_ANGLE, TRACKED_CMD int16 0.01 deg [-180, 180],
                                          STATE 2 bit, COUNTER, FAULT_STUCK/OFFSET/
                                          OVERCURRENT/SLOW/ANY, STEP_LSB, CRC
FIN_HEARTBEAT  0x701  servo -> autopilot  UPTIME s, CURRENT 0.05 A, TEMPERATURE degC,
                                          SUPPLY_VOLTAGE 0.1 V, FW_VERSION, COUNTER, CRC
=============  =====  ==================  =====================================================

Byte 7 of every frame is a CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the id
(two bytes, low first) and bytes 0-6, so a frame copied onto another id fails its CRC too.

Encoding refuses (``ValueError``) a non-finite value, a value outside the DBC range and a
counter outside 0-15; an angle is rounded to the nearest 0.01 deg (ties to even, as Python's
``round``). Decoding (:class:`Decoder`) takes any object with python-can's ``Message``
attributes and refuses, each counted by reason in ``Decoder.counters``: error frames, remote
frames, CAN FD frames, extended ids, ids it does not accept, a DLC other than 8, a bad CRC,
reserved bits set, values outside the DBC range, and a repeated or stale rolling counter
(:class:`CounterTracker`).

Security frames (docs/can-security.md; a healthy link without a key never carries them):

=============  =====  ==================  =====================================================
FIN_ALERT      0x281  servo -> autopilot  CONFLICTS, AUTH_FAILS uint16, CMD_CONFLICT,
                                          STATUS_CONFLICT, AUTH_ON, ADOPTIONS, COUNTER, CRC
FIN_CMD_AUTH   0x301  autopilot -> servo  FRESHNESS uint32, MAC uint32 (optional, a key)
FIN_SRV_AUTH   0x381  servo -> autopilot  FRESHNESS uint32, MAC uint32 (optional, a key)
=============  =====  ==================  =====================================================

Authentication (off by default, AUTOSAR SecOC style): with a key each protected frame is
followed by an authenticator frame: FRESHNESS = the low 32 bits of the sender's 64-bit
freshness value (+1 per authenticated frame), MAC = the first 4 bytes of HMAC-SHA256(k,
"AUVCAN1" | id (2 bytes, low first) | the 8 data bytes | the 64-bit freshness, little-endian),
k = HMAC-SHA256(key file's 32 bytes, "AUV fin-servo CAN SecOC v1") (a MAVLink signing key file
can be reused without the two protocols sharing a key). :class:`Signer` makes them,
:class:`Verifier` checks them (the full freshness reconstructed from the last accepted one).
The existing frame layouts are unchanged (the C codec, tests/vectors/can_frames.txt).
"""

from __future__ import annotations

import hashlib
import hmac
import math
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import cantools

from ..params import SHARED

__all__ = [
    "CMD_ID", "STATUS_ID", "HEARTBEAT_ID", "DLC", "ANGLE_RES_DEG", "ANGLE_MAX_DEG",
    "STATE_DISABLED", "STATE_ENABLED", "STATE_SAFE", "STATE_TIMEOUT", "STATE_NAMES",
    "FAULT_STUCK", "FAULT_OFFSET", "FAULT_OVERCURRENT", "FAULT_SLOW", "FAULT_ANY",
    "Command", "Status", "Heartbeat", "crc8", "database", "dbc_path",
    "encode_command", "encode_status", "encode_heartbeat", "encode",
    "CounterTracker", "Decoder", "REJECT_REASONS", "REASON_CODES",
    "ALERT_ID", "CMD_AUTH_ID", "SRV_AUTH_ID", "AUTH_IDS", "Alert", "encode_alert",
    "AUTH_REASONS", "can_mac", "derive_can_key", "Signer", "Verifier",
]

CMD_ID = 0x201
STATUS_ID = 0x181
HEARTBEAT_ID = 0x701
ALERT_ID = 0x281
CMD_AUTH_ID = 0x301
SRV_AUTH_ID = 0x381
#: the authenticator frame of each direction
AUTH_IDS = (CMD_AUTH_ID, SRV_AUTH_ID)
DLC = 8
ANGLE_RES_DEG = 0.01
ANGLE_MAX_DEG = 180.0

STATE_DISABLED, STATE_ENABLED, STATE_SAFE, STATE_TIMEOUT = 0, 1, 2, 3
STATE_NAMES = ("DISABLED", "ENABLED", "SAFE", "TIMEOUT")

#: Fault bits of FIN_STATUS byte 5 (``Status.faults``).
FAULT_STUCK = 0x01
FAULT_OFFSET = 0x02
FAULT_OVERCURRENT = 0x04
FAULT_SLOW = 0x08
FAULT_ANY = 0x80
_FAULT_SIGNALS = (
    ("FAULT_STUCK", FAULT_STUCK), ("FAULT_OFFSET", FAULT_OFFSET),
    ("FAULT_OVERCURRENT", FAULT_OVERCURRENT), ("FAULT_SLOW", FAULT_SLOW),
    ("FAULT_ANY", FAULT_ANY),
)

#: Error code of every reason a frame can be refused for, in the order the decoder checks
#: (autopilot/data/shared.toml [can_reject]; the C decoder returns -code, servo_codec.h).
REASON_CODES: Mapping[str, int] = SHARED.can_reject
#: Every reason a frame can be refused for (keys of Decoder.counters, plus "ok" and "lost").
REJECT_REASONS: tuple[str, ...] = tuple(REASON_CODES)

#: Reserved bits per id (mask over the 7 payload bytes, byte 0 = least significant).
_RESERVED = {
    CMD_ID: 0x0C << 16,  # byte 2 bits 2-3
    STATUS_ID: (0x0C << 32) | (0x70 << 40),  # byte 4 bits 2-3, byte 5 bits 4-6
    HEARTBEAT_ID: 0x0F << 48,  # byte 6 bits 0-3
    ALERT_ID: (0xF8 << 32) | (0x0F << 48),  # byte 4 bits 3-7, byte 6 bits 0-3
}


def dbc_path():
    """The packaged DBC (an importlib.resources Traversable)."""
    return resources.files("autopilot").joinpath("data", "fin_servo.dbc")


@lru_cache(maxsize=1)
def database() -> cantools.database.can.Database:
    """The protocol database, loaded once from the packaged DBC."""
    return cantools.database.load_string(dbc_path().read_text(), database_format="dbc",
                                         strict=True)


def crc8(data: bytes | bytearray) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, no reflection, xorout 0xFF (check 0x4B)."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def _crc_of(frame_id: int, payload7: bytes | bytearray) -> int:
    return crc8(bytes((frame_id & 0xFF, frame_id >> 8)) + bytes(payload7[:7]))


@dataclass(frozen=True)
class Command:
    """FIN_CMD. ``angle_deg`` is the fin command delta_c [deg]."""

    angle_deg: float
    enable: bool = True
    counter: int = 0
    step: int = 0
    lockstep: bool = False


@dataclass(frozen=True)
class Status:
    """FIN_STATUS. Angles [deg]; ``state`` one of STATE_*; ``faults`` the FAULT_* bits."""

    meas_deg: float
    tracked_deg: float
    state: int = STATE_DISABLED
    faults: int = 0
    counter: int = 0
    step_lsb: int = 0

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]


@dataclass(frozen=True)
class Heartbeat:
    """FIN_HEARTBEAT: uptime [s], motor current [A], temperature [degC], supply [V]."""

    uptime_s: int = 0
    current_a: float = 0.0
    temperature_c: int = 20
    voltage_v: float = 24.0
    fw_version: int = 1
    counter: int = 0


@dataclass(frozen=True)
class Alert:
    """FIN_ALERT: the servo's report of what it refused as coming from a second sender.

    ``conflicts`` / ``auth_fails`` / ``adoptions`` are saturating counts (16, 16, 8 bits);
    ``cmd_conflict`` / ``status_conflict`` are latched flags; ``auth_on``: the servo checks
    authenticators."""

    conflicts: int = 0
    auth_fails: int = 0
    cmd_conflict: bool = False
    status_conflict: bool = False
    auth_on: bool = False
    adoptions: int = 0
    counter: int = 0

    @property
    def conflict(self) -> bool:
        """The servo saw a second sender (of commands or of its own status frames)."""
        return self.cmd_conflict or self.status_conflict


def _finite(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{name} = {v!r} is not a number")
    if not math.isfinite(v):
        raise ValueError(f"{name} = {v} is not finite")
    return float(v)


def _int_in(name: str, v: int, lo: int, hi: int) -> int:
    if isinstance(v, bool):
        v = int(v)
    if not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name} = {v!r} is not an integer in [{lo}, {hi}]")
    return v


def _encode(frame_id: int, signals: dict[str, Any]) -> bytes:
    msg = database().get_message_by_frame_id(frame_id)
    for s in msg.signals:
        v = signals.get(s.name, 0)
        if s.scale != 1 or s.is_float:
            v = _finite(s.name, v)
        else:
            v = _int_in(s.name, v, int(s.minimum), int(s.maximum))
        if not s.minimum <= v <= s.maximum:
            raise ValueError(f"{msg.name}.{s.name} = {v!r} is outside "
                             f"[{s.minimum:g}, {s.maximum:g}] {s.unit or ''}".rstrip())
        signals[s.name] = v
    signals["CRC"] = 0
    try:
        data = bytearray(msg.encode(signals, scaling=True, strict=True))
    except (cantools.database.EncodeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{msg.name}: {exc}") from exc
    data[7] = _crc_of(frame_id, data)
    return bytes(data)


def encode_command(c: Command) -> bytes:
    """The 8 data bytes of FIN_CMD. Raises ValueError on a value outside the DBC."""
    return _encode(CMD_ID, {
        "CMD_ANGLE": c.angle_deg, "ENABLE": int(bool(c.enable)),
        "LOCKSTEP": int(bool(c.lockstep)), "COUNTER": c.counter, "STEP": c.step,
    })


def encode_status(s: Status) -> bytes:
    """The 8 data bytes of FIN_STATUS (FAULT_ANY is set whenever another fault bit is)."""
    faults = _int_in("faults", s.faults, 0, 0xFF)
    if faults & ~(FAULT_STUCK | FAULT_OFFSET | FAULT_OVERCURRENT | FAULT_SLOW | FAULT_ANY):
        raise ValueError(f"faults = {faults:#x} has undefined bits")
    if faults & 0x0F:
        faults |= FAULT_ANY
    sig: dict[str, Any] = {
        "MEAS_ANGLE": s.meas_deg, "TRACKED_CMD": s.tracked_deg, "STATE": s.state,
        "COUNTER": s.counter, "STEP_LSB": s.step_lsb,
    }
    for name, bit in _FAULT_SIGNALS:
        sig[name] = 1 if faults & bit else 0
    return _encode(STATUS_ID, sig)


def encode_heartbeat(h: Heartbeat) -> bytes:
    """The 8 data bytes of FIN_HEARTBEAT."""
    return _encode(HEARTBEAT_ID, {
        "UPTIME": h.uptime_s, "CURRENT": h.current_a, "TEMPERATURE": h.temperature_c,
        "SUPPLY_VOLTAGE": h.voltage_v, "FW_VERSION": h.fw_version, "COUNTER": h.counter,
    })


def encode_alert(a: Alert) -> bytes:
    """The 8 data bytes of FIN_ALERT (counts saturate at their field's maximum)."""
    return _encode(ALERT_ID, {
        "CONFLICTS": min(0xFFFF, _int_in("conflicts", a.conflicts, 0, 1 << 62)),
        "AUTH_FAILS": min(0xFFFF, _int_in("auth_fails", a.auth_fails, 0, 1 << 62)),
        "CMD_CONFLICT": int(bool(a.cmd_conflict)), "STATUS_CONFLICT": int(bool(a.status_conflict)),
        "AUTH_ON": int(bool(a.auth_on)),
        "ADOPTIONS": min(0xFF, _int_in("adoptions", a.adoptions, 0, 1 << 62)),
        "COUNTER": a.counter,
    })


def encode(obj: Command | Status | Heartbeat | Alert) -> tuple[int, bytes]:
    """(arbitration id, data) of a frame object."""
    if isinstance(obj, Command):
        return CMD_ID, encode_command(obj)
    if isinstance(obj, Status):
        return STATUS_ID, encode_status(obj)
    if isinstance(obj, Heartbeat):
        return HEARTBEAT_ID, encode_heartbeat(obj)
    if isinstance(obj, Alert):
        return ALERT_ID, encode_alert(obj)
    raise TypeError(f"cannot encode {type(obj).__name__}")


class CounterTracker:
    """The 4-bit rolling counter of one frame id, as AUTOSAR E2E's counter check.

    Let d = (counter - last) mod 16 for the last accepted counter. d = 0: a repeat, refused.
    1 <= d <= ``max_delta``: accepted, d - 1 frames lost. d > max_delta: a stale (old, or
    reordered) frame, refused. After ``resync_after`` consecutive stale frames (a sender that
    restarted its counter) the tracker accepts the next and follows it. :meth:`reset` forgets the
    last counter (after a timeout the next frame is accepted whatever its counter).
    """

    def __init__(self, max_delta: int = 7, resync_after: int = 3) -> None:
        if not 1 <= max_delta <= 14:
            raise ValueError("max_delta must be in [1, 14]")
        self.max_delta = max_delta
        self.resync_after = resync_after
        self.last: int | None = None
        #: the last accepted counter before ``last`` (None before two were accepted)
        self.prev: int | None = None
        self.lost = 0
        self._stale_run = 0

    def reset(self) -> None:
        self.last = None
        self.prev = None
        self._stale_run = 0

    def continues_prev(self, counter: int) -> bool:
        """Whether ``counter`` (refused by :meth:`check`) is fresh after ``prev``: the frame
        continues the stream that was followed before the last accepted frame (two sources
        interleaved; a caller may :meth:`follow` it)."""
        return self.prev is not None and 1 <= (counter - self.prev) % 16 <= self.max_delta

    def follow(self, counter: int) -> None:
        """Accept ``counter`` although :meth:`check` refused it (see :meth:`continues_prev`)."""
        self.prev, self.last, self._stale_run = self.last, counter, 0

    def check(self, counter: int) -> str:
        """'ok', 'repeated_counter' or 'stale_counter'; the tracker follows accepted ones."""
        if self.last is None:
            self.last = counter
            return "ok"
        d = (counter - self.last) % 16
        if d == 0:
            return "repeated_counter"
        if d > self.max_delta:
            self._stale_run += 1
            if self._stale_run <= self.resync_after:
                return "stale_counter"
        else:
            self.lost += d - 1
        self._stale_run = 0
        self.prev = self.last
        self.last = counter
        return "ok"


class Decoder:
    """Validating decoder of received frames.

    Args:
        accept: the ids this node consumes (others are counted as ``unknown_id``).
        check_counter: apply the rolling-counter check (one :class:`CounterTracker` per id).

    ``decode(frame)`` returns a :class:`Command`, :class:`Status` or :class:`Heartbeat`, or None
    when the frame is refused; ``counters[reason]`` counts refusals (REJECT_REASONS), ``ok`` the
    accepted frames, ``lost`` the frames missed according to the counters.
    """

    def __init__(self, accept=(STATUS_ID, HEARTBEAT_ID), check_counter: bool = True) -> None:
        self.accept = frozenset(accept)
        self.check_counter = check_counter
        self.trackers = {i: CounterTracker() for i in self.accept}
        self.counters: Counter[str] = Counter({r: 0 for r in (*REJECT_REASONS, "ok", "lost")})
        self.last_reason = "ok"
        self._db = database()

    def _refuse(self, reason: str) -> None:
        self.counters[reason] += 1
        self.last_reason = reason

    def reset_counters(self) -> None:
        """Forget the last counter of every id (e.g. after the sender was silent)."""
        for t in self.trackers.values():
            t.reset()

    def refused(self) -> int:
        return sum(self.counters[r] for r in REJECT_REASONS)

    def decode(self, frame: Any) -> Command | Status | Heartbeat | Alert | None:
        """:meth:`validate`, then :meth:`finish`: the frame object, or None (counted)."""
        obj = self.validate(frame)
        if obj is None:
            return None
        return self.finish(int(frame.arbitration_id), obj)

    def validate(self, frame: Any) -> Command | Status | Heartbeat | Alert | None:
        """Every check but the rolling counter: the frame object (not yet counted as ``ok``),
        or None, the refusal counted by reason. A caller that authenticates frames first
        (:class:`Verifier`) calls :meth:`finish` only on the authenticated ones, so a forged
        frame cannot move the counter state."""
        if getattr(frame, "is_error_frame", False):
            return self._refuse("error_frame")
        if getattr(frame, "is_remote_frame", False):
            return self._refuse("remote_frame")
        if getattr(frame, "is_fd", False):
            return self._refuse("fd_frame")
        if getattr(frame, "is_extended_id", False):
            return self._refuse("extended_id")
        fid = int(frame.arbitration_id)
        if fid not in self.accept:
            return self._refuse("unknown_id")
        data = bytes(frame.data)
        dlc = getattr(frame, "dlc", len(data))
        if dlc != DLC or len(data) != DLC:
            return self._refuse("wrong_length")
        if data[7] != _crc_of(fid, data):
            return self._refuse("bad_crc")
        if int.from_bytes(data[:7], "little") & _RESERVED[fid]:
            return self._refuse("reserved_bits")
        msg = self._db.get_message_by_frame_id(fid)
        try:
            sig = msg.decode(data, decode_choices=False, scaling=True)
        except Exception:  # cantools raises its own DecodeError types
            return self._refuse("wrong_length")
        for s in msg.signals:
            v = sig[s.name]
            if not (math.isfinite(v) and s.minimum <= v <= s.maximum):
                return self._refuse("out_of_range")
        return _to_obj(fid, sig)

    def finish(self, fid: int, obj: Any) -> Any:
        """The rolling-counter check (if on) of a validated frame object; ``ok`` counted."""
        if self.check_counter:
            verdict = self.trackers[fid].check(int(obj.counter))
            if verdict != "ok":
                return self._refuse(verdict)
            self.counters["lost"] = sum(t.lost for t in self.trackers.values())
        self.counters["ok"] += 1
        self.last_reason = "ok"
        return obj


def _angle(v: float) -> float:
    # the decoded value is raw * 0.01; give the nearest decimal of the 0.01 grid
    return round(v, 2)


def _to_obj(fid: int, s: dict[str, Any]) -> Command | Status | Heartbeat | Alert:
    if fid == CMD_ID:
        return Command(_angle(s["CMD_ANGLE"]), bool(s["ENABLE"]), int(s["COUNTER"]),
                       int(s["STEP"]), bool(s["LOCKSTEP"]))
    if fid == STATUS_ID:
        faults = 0
        for name, bit in _FAULT_SIGNALS:
            if s[name]:
                faults |= bit
        return Status(_angle(s["MEAS_ANGLE"]), _angle(s["TRACKED_CMD"]), int(s["STATE"]),
                      faults, int(s["COUNTER"]), int(s["STEP_LSB"]))
    if fid == ALERT_ID:
        return Alert(int(s["CONFLICTS"]), int(s["AUTH_FAILS"]), bool(s["CMD_CONFLICT"]),
                     bool(s["STATUS_CONFLICT"]), bool(s["AUTH_ON"]), int(s["ADOPTIONS"]),
                     int(s["COUNTER"]))
    return Heartbeat(int(s["UPTIME"]), round(s["CURRENT"], 2), int(s["TEMPERATURE"]),
                     round(s["SUPPLY_VOLTAGE"], 1), int(s["FW_VERSION"]), int(s["COUNTER"]))


# --- authentication (SecOC style; docs/can-security.md) ------------------------------------------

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
