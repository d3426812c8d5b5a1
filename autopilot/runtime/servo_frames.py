"""The fin-servo CAN frames as the DBC defines them (``autopilot/data/fin_servo.dbc``): ids,
frame objects, the CRC and the encoder. Pure, no sockets (a part of :mod:`.servo_codec`).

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
FIN_ALERT      0x281  servo -> autopilot  CONFLICTS, AUTH_FAILS uint16, CMD_CONFLICT,
                                          STATUS_CONFLICT, AUTH_ON, ADOPTIONS, COUNTER, CRC
RUD_CMD        0x202  autopilot -> servo  3-D: the rudder pair's command, FIN_CMD's layout
RUD_STATUS     0x182  servo -> autopilot  3-D: the rudder pair's status, FIN_STATUS's layout
=============  =====  ==================  =====================================================

(the authenticator frames FIN_CMD_AUTH 0x301 and FIN_SRV_AUTH 0x381: :mod:`.servo_auth`.)

Byte 7 of every frame is a CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the id
(two bytes, low first) and bytes 0-6, so a frame copied onto another id fails its CRC too.

Encoding refuses (``ValueError``) a non-finite value, a value outside the DBC range and a
counter outside 0-15; an angle is rounded to the nearest 0.01 deg (ties to even, as Python's
``round``). Decoding is :mod:`.servo_decoder`.
"""

from __future__ import annotations

import math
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
    "REJECT_REASONS", "REASON_CODES",
    "ALERT_ID", "CMD_AUTH_ID", "SRV_AUTH_ID", "AUTH_IDS", "Alert", "encode_alert",
    "RUD_CMD_ID", "RUD_STATUS_ID", "CMD_IDS", "STATUS_IDS", "RudderCommand", "RudderStatus",
]

CMD_ID = 0x201
STATUS_ID = 0x181
HEARTBEAT_ID = 0x701
ALERT_ID = 0x281
CMD_AUTH_ID = 0x301
SRV_AUTH_ID = 0x381
#: the authenticator frame of each direction
AUTH_IDS = (CMD_AUTH_ID, SRV_AUTH_ID)
#: 3-D vehicle (issue 24): the rudder pair's command and status (FIN_CMD's, FIN_STATUS's layout)
RUD_CMD_ID = 0x202
RUD_STATUS_ID = 0x182
#: the command and the status id of each fin pair: (elevator, rudder)
CMD_IDS = (CMD_ID, RUD_CMD_ID)
STATUS_IDS = (STATUS_ID, RUD_STATUS_ID)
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
_RESERVED[RUD_CMD_ID] = _RESERVED[CMD_ID]
_RESERVED[RUD_STATUS_ID] = _RESERVED[STATUS_ID]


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
class RudderCommand(Command):
    """RUD_CMD (3-D): the rudder pair's command, FIN_CMD's fields."""


@dataclass(frozen=True)
class RudderStatus(Status):
    """RUD_STATUS (3-D): the rudder pair's status, FIN_STATUS's fields."""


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


def encode_command(c: Command, frame_id: int = CMD_ID) -> bytes:
    """The 8 data bytes of FIN_CMD (``frame_id`` RUD_CMD_ID: of RUD_CMD, the rudder pair's).
    Raises ValueError on a value outside the DBC or an id that is not a command's."""
    if frame_id not in CMD_IDS:
        raise ValueError(f"{frame_id:#x} is not a command id")
    return _encode(frame_id, {
        "CMD_ANGLE": c.angle_deg, "ENABLE": int(bool(c.enable)),
        "LOCKSTEP": int(bool(c.lockstep)), "COUNTER": c.counter, "STEP": c.step,
    })


def encode_status(s: Status, frame_id: int = STATUS_ID) -> bytes:
    """The 8 data bytes of FIN_STATUS (``frame_id`` RUD_STATUS_ID: of RUD_STATUS, the rudder
    pair's); FAULT_ANY is set whenever another fault bit is. Raises ValueError."""
    if frame_id not in STATUS_IDS:
        raise ValueError(f"{frame_id:#x} is not a status id")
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
    return _encode(frame_id, sig)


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
    """(arbitration id, data) of a frame object (RudderCommand / RudderStatus: RUD_*)."""
    if isinstance(obj, RudderCommand):
        return RUD_CMD_ID, encode_command(obj, RUD_CMD_ID)
    if isinstance(obj, Command):
        return CMD_ID, encode_command(obj)
    if isinstance(obj, RudderStatus):
        return RUD_STATUS_ID, encode_status(obj, RUD_STATUS_ID)
    if isinstance(obj, Status):
        return STATUS_ID, encode_status(obj)
    if isinstance(obj, Heartbeat):
        return HEARTBEAT_ID, encode_heartbeat(obj)
    if isinstance(obj, Alert):
        return ALERT_ID, encode_alert(obj)
    raise TypeError(f"cannot encode {type(obj).__name__}")
