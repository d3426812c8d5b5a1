"""The telemetry log of a MAVLink port (pymavlink's tlog format)."""

from __future__ import annotations

import os
import struct

__all__ = ["Tlog"]


class Tlog:
    """A pymavlink-format telemetry log: an 8-byte big-endian microsecond timestamp before each
    raw packet (readable by ``mavutil.mavlink_connection('x.tlog')``)."""

    def __init__(self, path: str | os.PathLike | None) -> None:
        self._f = open(path, "wb", buffering=1 << 16) if path else None  # noqa: SIM115
        self._q = struct.Struct(">Q")
        self.count = 0

    def write(self, t_usec: int, raw: bytes) -> None:
        if self._f is not None:
            self._f.write(self._q.pack(max(0, int(t_usec))) + raw)
            self.count += 1

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
