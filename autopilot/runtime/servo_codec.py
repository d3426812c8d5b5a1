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
"""

from __future__ import annotations

import math
from collections import Counter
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
]

CMD_ID = 0x201
STATUS_ID = 0x181
HEARTBEAT_ID = 0x701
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


def encode(obj: Command | Status | Heartbeat) -> tuple[int, bytes]:
    """(arbitration id, data) of a frame object."""
    if isinstance(obj, Command):
        return CMD_ID, encode_command(obj)
    if isinstance(obj, Status):
        return STATUS_ID, encode_status(obj)
    if isinstance(obj, Heartbeat):
        return HEARTBEAT_ID, encode_heartbeat(obj)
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
        self.lost = 0
        self._stale_run = 0

    def reset(self) -> None:
        self.last = None
        self._stale_run = 0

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

    def decode(self, frame: Any) -> Command | Status | Heartbeat | None:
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
        if self.check_counter:
            verdict = self.trackers[fid].check(int(sig["COUNTER"]))
            if verdict != "ok":
                return self._refuse(verdict)
            self.counters["lost"] = sum(t.lost for t in self.trackers.values())
        self.counters["ok"] += 1
        self.last_reason = "ok"
        return _to_obj(fid, sig)


def _angle(v: float) -> float:
    # the decoded value is raw * 0.01; give the nearest decimal of the 0.01 grid
    return round(v, 2)


def _to_obj(fid: int, s: dict[str, Any]) -> Command | Status | Heartbeat:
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
    return Heartbeat(int(s["UPTIME"]), round(s["CURRENT"], 2), int(s["TEMPERATURE"]),
                     round(s["SUPPLY_VOLTAGE"], 1), int(s["FW_VERSION"]), int(s["COUNTER"]))
