"""The validating decoder of received fin-servo CAN frames and the rolling-counter check (a part
of :mod:`.servo_codec`; the frames are :mod:`.servo_frames`).

:class:`Decoder` takes any object with python-can's ``Message`` attributes and refuses, each
counted by reason in ``Decoder.counters``: error frames, remote frames, CAN FD frames, extended
ids, ids it does not accept, a DLC other than 8, a bad CRC, reserved bits set, values outside
the DBC range, and a repeated or stale rolling counter (:class:`CounterTracker`).
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from .servo_frames import (
    _FAULT_SIGNALS,
    _RESERVED,
    ALERT_ID,
    CMD_ID,
    DLC,
    HEARTBEAT_ID,
    REJECT_REASONS,
    RUD_CMD_ID,
    RUD_STATUS_ID,
    STATUS_ID,
    Alert,
    Command,
    Heartbeat,
    RudderCommand,
    RudderStatus,
    Status,
    _crc_of,
    database,
)

__all__ = ["CounterTracker", "Decoder"]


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
    if fid in (CMD_ID, RUD_CMD_ID):
        return (Command if fid == CMD_ID else RudderCommand)(_angle(s["CMD_ANGLE"]), bool(s["ENABLE"]), int(s["COUNTER"]),
                       int(s["STEP"]), bool(s["LOCKSTEP"]))
    if fid in (STATUS_ID, RUD_STATUS_ID):
        faults = 0
        for name, bit in _FAULT_SIGNALS:
            if s[name]:
                faults |= bit
        return (Status if fid == STATUS_ID else RudderStatus)(_angle(s["MEAS_ANGLE"]), _angle(s["TRACKED_CMD"]), int(s["STATE"]),
                      faults, int(s["COUNTER"]), int(s["STEP_LSB"]))
    if fid == ALERT_ID:
        return Alert(int(s["CONFLICTS"]), int(s["AUTH_FAILS"]), bool(s["CMD_CONFLICT"]),
                     bool(s["STATUS_CONFLICT"]), bool(s["AUTH_ON"]), int(s["ADOPTIONS"]),
                     int(s["COUNTER"]))
    return Heartbeat(int(s["UPTIME"]), round(s["CURRENT"], 2), int(s["TEMPERATURE"]),
                     round(s["SUPPLY_VOLTAGE"], 1), int(s["FW_VERSION"]), int(s["COUNTER"]))
