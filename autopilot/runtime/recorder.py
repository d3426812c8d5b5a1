"""The autopilot process's recorder: its log rows, its events, and its output files.

Rows are the :class:`autopilot.record.LogRow` of every cycle, completed by
:func:`autopilot.record.measured_row` (the measured state in the ``*_meas`` columns, the true
errors NaN: the process does not know the truth; its summary's figures are on the measured
errors, ``error_basis = "measured"``). With an output folder they are
written to ``log.csv`` as the run goes: kept in a buffer and written (whole lines, one
``os.write`` per batch, so a kill cannot leave half a line) at least every :data:`FLUSH_S` of
wall time (:meth:`Recorder.maybe_flush`, called by the loop's periodic service) and every
:data:`FLUSH_ROWS` rows. A SIGKILL therefore loses at most the last second of rows; the file
is the same bytes as :func:`autopilot.record.write_log_csv` writes for the same rows (header,
``repr`` floats), so a run's complete log is unchanged. Without an output folder the rows are
kept in :attr:`Recorder.rows` (the in-process users: tests). The summary figures are computed at
the end from the log read back (the process keeps no row in memory).

Events are the STATUSTEXT texts with their control and wall times. :meth:`Recorder.write`
completes the log first and writes the summary second (atomically), so a failure while
summarising loses no log row.
"""

from __future__ import annotations

import os
import time
from pathlib import Path as FsPath

from autopilot.record import (
    LOG_HEADER,
    LogRow,
    bottom_summary,
    format_log_rows,
    measured_row,
    read_log_csv,
    rows_array,
    summarise,
    write_summary,
)

__all__ = ["Recorder", "FLUSH_S", "FLUSH_ROWS", "check_output_dir", "check_output_file"]

#: at most this many events are kept in summary.json (all of them go to the tlog as STATUSTEXT)
MAX_EVENTS = 200
#: s of wall time between two writes of the buffered rows, at most
FLUSH_S = 0.5
#: rows buffered before a write, at most
FLUSH_ROWS = 4096


def _probe(path: FsPath, what: str) -> None:
    """Create and remove ``path`` (a file that can be written). Raises ValueError."""
    try:
        with open(path, "w"):
            pass
        os.unlink(path)
    except OSError as exc:
        raise ValueError(f"{what}: cannot write {path}: {exc.strerror or exc}") from None


def check_output_dir(path: str | os.PathLike, option: str) -> FsPath:
    """The output folder of ``option`` made (parents too) and checked writable. Raises
    ValueError with a one-line reason (not a directory, cannot be made, read-only)."""
    p = FsPath(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option} {p}: exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{option} {p}: cannot make the directory: "
                         f"{exc.strerror or exc}") from None
    _probe(p / f".write-test-{os.getpid()}", option)
    return p


def check_output_file(path: str | os.PathLike, option: str) -> FsPath:
    """A file ``option`` will write (replaced through ``path.tmp``): not a directory, in an
    existing writable directory. Raises ValueError with a one-line reason."""
    p = FsPath(path)
    if p.is_dir():
        raise ValueError(f"{option} {p}: is a directory")
    parent = p.parent
    if not parent.is_dir():
        raise ValueError(f"{option} {p}: {parent} is not a directory")
    _probe(p.with_name(p.name + ".tmp"), option)
    return p


class Recorder:
    """Rows, events and output files of one autopilot process (see the module doc).
    Raises OSError when the output folder or its log cannot be made."""

    def __init__(self, out: str | FsPath | None) -> None:
        self.out = FsPath(out) if out else None
        self.rows: list[LogRow] = []  # without an output folder only
        self.events: list[dict] = []
        self.wall0 = time.monotonic()
        self.n_rows = 0
        self._buf: list[LogRow] = []
        self._fd: int | None = None
        self._next_flush = self.wall0 + FLUSH_S
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
            self.log_path = self.out / "log.csv"
            self._fd = os.open(self.log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            self._write(LOG_HEADER.encode())

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]

    def row(self, row: LogRow) -> None:
        """Record one cycle's row (completed by :func:`autopilot.record.measured_row`)."""
        row = measured_row(row)
        self.n_rows += 1
        if self._fd is None:
            self.rows.append(row)
            return
        buf = self._buf
        buf.append(row)
        if len(buf) >= FLUSH_ROWS:
            self.flush()

    def maybe_flush(self) -> None:
        """Write the buffered rows if FLUSH_S of wall time has passed since the last write."""
        if self._buf:
            now = time.monotonic()
            if now >= self._next_flush:
                self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Write the buffered rows now (whole lines, one system call)."""
        self._next_flush = (time.monotonic() if now is None else now) + FLUSH_S
        if self._buf and self._fd is not None:
            data = format_log_rows(self._buf).encode()
            self._buf = []
            self._write(data)

    def event(self, t: float, severity: int, text: str) -> None:
        """An event at control time t [s] (wall time since start recorded beside it)."""
        self.events.append({"t": t, "wall": round(time.monotonic() - self.wall0, 6),
                            "severity": int(severity), "text": text})

    def summary(self, h: float, rejected: int, nonfinite: int,
                fin_limit_deg: float = 30.0, bottom: tuple | None = None) -> dict:
        """The figures of :func:`autopilot.record.summarise` of the rows so far (with an output
        folder: of the log on disk, read back; the floats round-trip exactly); with ``bottom``
        = (params, the core's SeabedState, the bottom events) also those of
        :func:`autopilot.record.bottom_summary` (on the estimated altitude: no truth here)."""
        if not self.out:
            rows = rows_array(self.rows)
        else:
            self.flush()
            _, rows = read_log_csv(self.log_path)
        out = summarise(rows, h, rejected, nonfinite, fin_limit_deg)
        if bottom is not None:
            out.update(bottom_summary(rows, h, *bottom))
        return out

    def close(self) -> None:
        """Write the buffered rows and close the log (idempotent)."""
        if self._fd is not None:
            try:
                self.flush()
            finally:
                os.close(self._fd)
                self._fd = None

    def write(self, summary: dict) -> None:
        """Complete ``log.csv``, then write ``summary.json`` into the output folder (nothing
        without one)."""
        if not self.out:
            return
        self.close()
        summary = dict(summary)
        summary["events"] = self.events[-MAX_EVENTS:]
        write_summary(self.out / "summary.json", summary)
