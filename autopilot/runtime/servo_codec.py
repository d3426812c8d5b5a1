"""Codec of the fin-servo CAN protocol (``autopilot/data/fin_servo.dbc``): pure, no sockets.

The DBC is the one definition of the protocol; frames are encoded and decoded with cantools
from it. This module lives in the runtime, not in the core, because ``import cantools`` imports
python-can (and with it ``socket``): the core must stay free of both (tests/house/test_purity.py).

The frames, their ids and signals: :mod:`.servo_frames` (the table there).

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

A 3-D vehicle's rudder pair (issue 24) has RUD_CMD 0x202 and RUD_STATUS 0x182: FIN_CMD's and
FIN_STATUS's layouts on ids of their own (own counters; the CRC's data id tells them apart).

Authentication (off by default, AUTOSAR SecOC style): with a key each protected frame is
followed by an authenticator frame: FRESHNESS = the low 32 bits of the sender's 64-bit
freshness value (+1 per authenticated frame), MAC = the first 4 bytes of HMAC-SHA256(k,
"AUVCAN1" | id (2 bytes, low first) | the 8 data bytes | the 64-bit freshness, little-endian),
k = HMAC-SHA256(key file's 32 bytes, "AUV fin-servo CAN SecOC v1") (a MAVLink signing key file
can be reused without the two protocols sharing a key). :class:`Signer` makes them,
:class:`Verifier` checks them (the full freshness reconstructed from the last accepted one).
The existing frame layouts are unchanged (the C codec, tests/vectors/can_frames.txt).

This module is the protocol's one import path; the parts live in :mod:`.servo_frames` (ids,
frame objects, CRC, encoding), :mod:`.servo_decoder` (the validating decoder, the rolling
counters) and :mod:`.servo_auth` (the authenticators).
"""

from __future__ import annotations

from .servo_auth import AUTH_REASONS, MAC_BYTES, Signer, Verifier, can_mac, derive_can_key
from .servo_decoder import CounterTracker, Decoder
from .servo_frames import (
    ALERT_ID,
    ANGLE_MAX_DEG,
    ANGLE_RES_DEG,
    AUTH_IDS,
    CMD_AUTH_ID,
    CMD_ID,
    CMD_IDS,
    DLC,
    FAULT_ANY,
    FAULT_OFFSET,
    FAULT_OVERCURRENT,
    FAULT_SLOW,
    FAULT_STUCK,
    HEARTBEAT_ID,
    REASON_CODES,
    REJECT_REASONS,
    RUD_CMD_ID,
    RUD_STATUS_ID,
    SRV_AUTH_ID,
    STATE_DISABLED,
    STATE_ENABLED,
    STATE_NAMES,
    STATE_SAFE,
    STATE_TIMEOUT,
    STATUS_ID,
    STATUS_IDS,
    Alert,
    Command,
    Heartbeat,
    RudderCommand,
    RudderStatus,
    Status,
    _crc_of,  # noqa: F401 (re-exported: tools/fuzz_can.py, tests use it)
    crc8,
    database,
    dbc_path,
    encode,
    encode_alert,
    encode_command,
    encode_heartbeat,
    encode_status,
)

__all__ = [
    "CMD_ID", "STATUS_ID", "HEARTBEAT_ID", "DLC", "ANGLE_RES_DEG", "ANGLE_MAX_DEG",
    "STATE_DISABLED", "STATE_ENABLED", "STATE_SAFE", "STATE_TIMEOUT", "STATE_NAMES",
    "FAULT_STUCK", "FAULT_OFFSET", "FAULT_OVERCURRENT", "FAULT_SLOW", "FAULT_ANY",
    "Command", "Status", "Heartbeat", "crc8", "database", "dbc_path",
    "encode_command", "encode_status", "encode_heartbeat", "encode",
    "CounterTracker", "Decoder", "REJECT_REASONS", "REASON_CODES",
    "ALERT_ID", "CMD_AUTH_ID", "SRV_AUTH_ID", "AUTH_IDS", "Alert", "encode_alert",
    "AUTH_REASONS", "can_mac", "derive_can_key", "Signer", "Verifier",
    "MAC_BYTES", "RUD_CMD_ID", "RUD_STATUS_ID", "CMD_IDS", "STATUS_IDS",
    "RudderCommand", "RudderStatus",
]
