"""The autopilot process's recorder: its log rows, its events, and its output files.

Rows are the :class:`autopilot.record.LogRow` of every cycle, written as ``log.csv`` by
:func:`autopilot.record.write_log_csv` (the same writer as ``auv-sim run``); events are the
STATUSTEXT texts with their control and wall times. :meth:`Recorder.write` writes the log first
and the summary second, each atomically, so a failure while summarising loses no log row.
"""

from __future__ import annotations

import time
from pathlib import Path as FsPath

from autopilot.record import LogRow, rows_array, summarise, write_log_csv, write_summary

__all__ = ["Recorder"]

#: at most this many events are kept in summary.json (all of them go to the tlog as STATUSTEXT)
MAX_EVENTS = 200


class Recorder:
    def __init__(self, out: str | FsPath | None) -> None:
        self.out = FsPath(out) if out else None
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
        self.rows: list[LogRow] = []
        self.events: list[dict] = []
        self.wall0 = time.monotonic()

    def row(self, row: LogRow) -> None:
        self.rows.append(row)

    def event(self, t: float, severity: int, text: str) -> None:
        """An event at control time t [s] (wall time since start recorded beside it)."""
        self.events.append({"t": t, "wall": round(time.monotonic() - self.wall0, 6),
                            "severity": int(severity), "text": text})

    def summary(self, h: float, rejected: int, nonfinite: int) -> dict:
        """The figures of :func:`autopilot.record.summarise` of the rows so far."""
        return summarise(rows_array(self.rows), h, rejected, nonfinite)

    def write(self, summary: dict) -> None:
        """``log.csv`` then ``summary.json`` into the output folder (nothing without one)."""
        if not self.out:
            return
        write_log_csv(self.out / "log.csv", self.rows)
        summary = dict(summary)
        summary["events"] = self.events[-MAX_EVENTS:]
        write_summary(self.out / "summary.json", summary)
