"""The CAN bus as both servo links use it: opening a python-can bus the python-can way, draining
and waiting on it with a bounded wall time, and the CAN key file (moved out of
:mod:`.servo_link`, which re-exports every name).
"""

from __future__ import annotations

import time
from typing import Any

import can

__all__ = ["open_bus", "load_can_key", "drain", "wait_for"]


def drain(bus: can.BusABC | None, handle, now: float, kind: type) -> list:
    """Every frame waiting on ``bus`` through ``handle(msg, now)`` without blocking; the
    results that are ``kind`` instances, in order (a link's poll; [] without a bus)."""
    out: list = []
    if bus is None:
        return out
    while True:
        msg = bus.recv(timeout=0.0)
        if msg is None:
            return out
        obj = handle(msg, now)
        if isinstance(obj, kind):
            out.append(obj)


def wait_for(bus: can.BusABC | None, handle, now: float, wall_timeout_s: float, want):
    """Frames through ``handle(msg, now)`` until a result ``want(obj)`` accepts; blocks on the
    socket only, at most ``wall_timeout_s`` of wall time in all; None if none came (or no
    bus)."""
    if bus is None:
        return None
    deadline = time.monotonic() + wall_timeout_s
    while True:
        left = deadline - time.monotonic()
        msg = bus.recv(timeout=max(0.0, left))
        if msg is None:
            return None
        obj = handle(msg, now)
        if want(obj):
            return obj
        if left <= 0:
            return None


def load_can_key(path: str) -> bytes:
    """The CAN authentication key from a key file, MAVLink signing's convention
    (:func:`autopilot.runtime.gcs_port.load_signing_key`): 32 raw bytes, 64 hex digits, or a
    passphrase (its SHA-256). Raises OSError if the file cannot be read, ValueError if it is
    empty. (The CAN key is derived from these bytes, servo_codec.derive_can_key, so one file
    may serve both links without them sharing a key.)"""
    from .gcs_port import load_signing_key

    try:
        return load_signing_key(path)
    except ValueError as exc:
        raise ValueError(str(exc).replace("signing key", "CAN key")) from None


def open_bus(interface: str | None = None, channel: str | None = None, **kwargs: Any) -> can.BusABC:
    """A python-can Bus chosen the python-can way.

    Explicit arguments first, then python-can's configuration (CAN_INTERFACE, CAN_CHANNEL,
    CAN_BITRATE, CAN_CONFIG environment variables, ~/.canrc, can.ini, ...); with neither,
    ``socketcan`` on ``vcan0``.
    """
    given = {k: v for k, v in dict(interface=interface, channel=channel, **kwargs).items()
             if v is not None}
    try:
        cfg = can.util.load_config(config=dict(given))
    except can.CanInterfaceNotImplementedError:
        if "interface" in given:
            raise
        cfg = {"interface": "socketcan"}
        given["interface"] = "socketcan"
    if cfg.get("interface") == "socketcan" and cfg.get("channel") is None:
        given["channel"] = "vcan0"
    return can.Bus(**given)
