"""The telemetry log of a MAVLink port (pymavlink's tlog format), and the epoch of lockstep tlogs.

A tlog entry is an 8-byte big-endian timestamp [us since 1970-01-01 UTC] before each raw packet.
In real time the stamp is the wall clock. In lockstep it is ``epoch + simulated time``: the
epoch (:func:`resolve_epoch`, whole seconds) is the run's real start time by default, or fixed by
``--tlog-epoch SECONDS`` or by the environment's ``SOURCE_DATE_EPOCH`` (the reproducible-builds
convention), so MAVLink tools (mavlogdump.py, MAVExplorer) show the day of the run and two
lockstep runs of one scenario with the same epoch give byte-identical tlogs; the epoch is in the
runners' summaries as ``tlog_epoch_s``.
"""

from __future__ import annotations

import os
import re
import struct
import time
from collections.abc import Callable, Mapping

from .safe_io import SafeAppend

__all__ = ["Tlog", "resolve_epoch", "EPOCH_ENV", "MAX_EPOCH_S", "BUFFER_BYTES"]

#: the environment variable that fixes the lockstep tlog epoch (reproducible-builds.org)
EPOCH_ENV = "SOURCE_DATE_EPOCH"
#: the largest epoch taken [s]: 9999-12-31 23:59:59 UTC (what datetime, i.e. the tools, can show)
MAX_EPOCH_S = 253402300799
#: bytes of entries batched before one write (as the old file buffer)
BUFFER_BYTES = 1 << 16
_DIGITS = re.compile(r"[0-9]+")


def _epoch_of(text: str, what: str, alt: str = "") -> int:
    s = text.strip()
    if not _DIGITS.fullmatch(s) or int(s) > MAX_EPOCH_S:
        raise ValueError(f"{what} {text!r}: want whole seconds since 1970-01-01 UTC in "
                         f"[0, {MAX_EPOCH_S}]{alt}")
    return int(s)


def resolve_epoch(option: str | int | None = None, environ: Mapping[str, str] | None = None,
                  now: Callable[[], float] = time.time) -> int:
    """The epoch of lockstep tlogs [whole s since 1970]: ``option`` (``--tlog-epoch``: an
    integer, its text, or ``'now'``) if given, else ``SOURCE_DATE_EPOCH`` of ``environ``
    (default ``os.environ``) if set and not empty, else the current time. Raises ValueError
    (one line naming the option or the variable) on anything but whole seconds in
    [0, MAX_EPOCH_S]."""
    if option is not None:
        if isinstance(option, int) and not isinstance(option, bool):
            option = str(option)
        if str(option).strip().lower() == "now":
            return int(now())
        return _epoch_of(str(option), "--tlog-epoch", " or 'now'")
    env = os.environ if environ is None else environ
    val = env.get(EPOCH_ENV, "")
    if val.strip():
        return _epoch_of(val, EPOCH_ENV)
    return int(now())


class Tlog:
    """A pymavlink-format telemetry log: an 8-byte big-endian microsecond timestamp before each
    raw packet (readable by ``mavutil.mavlink_connection('x.tlog')``). ``offset_usec`` is added
    to every stamp written (lockstep: the epoch, the clock giving simulated time; 0 when the
    clock is the wall clock already).

    Entries are batched (up to :data:`BUFFER_BYTES`) and written whole through
    :class:`autopilot.runtime.safe_io.SafeAppend`: a full disk (ENOSPC, EFBIG, EIO) stops the
    log at its last whole entry, the messages dropped from then on are counted
    (:attr:`guard`: ``dropped`` messages, ``dropped_bytes``), said once, and nothing raises:
    the port that logs goes on. ``count`` is the messages handed to the log."""

    def __init__(self, path: str | os.PathLike | None, offset_usec: int = 0) -> None:
        self._out = SafeAppend(path, "messages", sep=None) if path else None
        self.guard = self._out.guard if self._out is not None else None
        self._buf = bytearray()
        self._n = 0  # entries in the buffer
        self._q = struct.Struct(">Q")
        self.offset_usec = int(offset_usec)
        self.count = 0

    def write(self, t_usec: int, raw: bytes) -> None:
        """Log one raw packet stamped ``t_usec`` [us] (+ the offset); never raises."""
        if self._out is not None:
            buf = self._buf
            buf += self._q.pack(max(0, int(t_usec) + self.offset_usec))
            buf += raw
            self._n += 1
            self.count += 1
            if len(buf) >= BUFFER_BYTES:
                self.flush()

    def flush(self) -> None:
        """Write the batched entries (whole entries, one system call)."""
        if self._out is not None and self._n:
            self._out.write(bytes(self._buf), self._n)
            self._buf.clear()
            self._n = 0

    def close(self) -> None:
        """Write what is batched and close the file (idempotent; never raises)."""
        if self._out is not None:
            self.flush()
            self._out.close()
            self._out = None
