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

A 3-D autopilot's recorder (``three_d``) writes the 3-D row (:func:`autopilot.record3.
measured_row3`, the header :data:`autopilot.record3.LOG3_COLUMNS`) and its summary adds the
horizontal plane's figures (:func:`autopilot.record3.lateral_summary`, on the measured errors).

Events are the STATUSTEXT texts with their control and wall times. :meth:`Recorder.write`
completes the log first and writes the summary second (atomically), so a failure while
summarising loses no log row.

A full disk (issue #22 item 7) does not stop the process: ``log.csv`` is written through
:class:`autopilot.runtime.safe_io.SafeAppend` (on ENOSPC, EFBIG or EIO it is cut back to its last
whole row and closed, the rows dropped from then on are counted, the loss is said once on stderr
and as an event of the run), the summary is then of the rows on disk, and ``summary.json`` is
written last, best effort: it carries ``logging`` = {``dropped``: {file: what was dropped, for
every file of the output folder that failed: log.csv, autopilot.tlog, can.log}, ``rows_flown``:
the rows the control loop made}; if it cannot be written either, one line says so on stderr,
no ``summary.json.tmp`` is left, and nothing raises.
"""

from __future__ import annotations

import os
import time
from collections import deque
from pathlib import Path as FsPath

from autopilot.record import (
    LOG_COLUMNS,
    LOG_HEADER,
    LogRow,
    bottom_summary,
    format_log_rows,
    measured_row,
    read_log_csv,
    rows_array,
    summarise,
    summary_text,
)
from autopilot.record3 import LOG3_COLUMNS, lateral_summary, measured_row3

from . import safe_io

__all__ = ["Recorder", "FLUSH_S", "FLUSH_ROWS", "check_output_dir", "check_output_file",
           "check_not_source"]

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


#: the flight software's package folder (``autopilot/``) and, in a source checkout, the
#: repository it is in (the folder with pyproject.toml)
_PKG_DIR = FsPath(__file__).resolve().parents[1]
_REPO_DIR = _PKG_DIR.parent if (_PKG_DIR.parent / "pyproject.toml").is_file() else None


def _inside(p: FsPath, d: FsPath) -> bool:
    return p == d or d in p.parents


def check_not_source(path: str | os.PathLike, option: str,
                     extra: tuple[str | os.PathLike, ...] = ()) -> FsPath:
    """``path`` as an output folder: not empty, not the repository (a source checkout) and not
    in one of its package folders (a folder with ``__init__.py`` at its top: ``autopilot/``,
    ``sim_plant/``) or ``.git``, nor in the installed ``autopilot`` package or the ``extra``
    folders (a runner's own package). Returns the resolved path. Raises ValueError with one
    line (an empty ``--out`` would write into the current folder: the source tree, if run
    there)."""
    if not str(path).strip():
        raise ValueError(f"{option} is empty: give an output folder (an empty one would write "
                         "into the current folder)")
    p = FsPath(os.path.realpath(path))
    pkgs = [_PKG_DIR, *(FsPath(os.path.realpath(e)) for e in extra)]
    if _REPO_DIR is not None:
        if p == _REPO_DIR:
            raise ValueError(f"{option} {path}: is the source tree ({_REPO_DIR}): give an output "
                             "folder of its own (e.g. out/run)")
        pkgs += [_REPO_DIR / ".git"]
        try:
            pkgs += [d for d in _REPO_DIR.iterdir() if (d / "__init__.py").is_file()]
        except OSError:
            pass
    for d in pkgs:
        if _inside(p, d):
            raise ValueError(f"{option} {path}: is in the source package {d}: give an output "
                             "folder outside the source tree's packages (e.g. out/run)")
    return p


def check_output_dir(path: str | os.PathLike, option: str) -> FsPath:
    """The output folder of ``option`` made (parents too) and checked writable. Raises
    ValueError with a one-line reason (empty, the source tree: :func:`check_not_source`; not a
    directory, cannot be made, read-only)."""
    check_not_source(path, option)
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

    def __init__(self, out: str | FsPath | None, three_d: bool = False) -> None:
        self.out = FsPath(out) if out else None
        self.three_d = three_d
        self._complete = measured_row3 if three_d else measured_row
        self._width = len(LOG3_COLUMNS) if three_d else None  # None: rows_array's (2-D)
        self.rows: list[LogRow] = []  # without an output folder only
        #: the last MAX_EVENTS events (bounded: a long flight or a chatty link cannot grow the
        #: process's memory); every event is counted in events_total
        self.events: deque[dict] = deque(maxlen=MAX_EVENTS)
        self.events_total = 0
        self.wall0 = time.monotonic()
        self.n_rows = 0
        self._buf: list[LogRow] = []
        self._log: safe_io.SafeAppend | None = None
        self._next_flush = self.wall0 + FLUSH_S
        self._last_t = 0.0  # control time of the last row [s] (the time of a disk event)
        if self.out:
            self.out.mkdir(parents=True, exist_ok=True)
            self.log_path = self.out / "log.csv"
            safe_io.set_notifier(self._disk_event)
            # room for the summary, kept from the start: a disk the logs fill still takes it
            self._summary_room = safe_io.ReservedFile(self.out / "summary.json")
            self._log = safe_io.SafeAppend(self.log_path, "rows")
            header = ",".join(LOG3_COLUMNS) + "\n" if three_d else LOG_HEADER
            self._log.write(header.encode(), 0)

    def _disk_event(self, path: str, text: str) -> None:
        """A file of the output folder stopped on a write error (safe_io's notifier): an event
        of the run at the last row's control time."""
        if self.out is not None and os.path.abspath(path).startswith(
                os.path.abspath(self.out) + os.sep):
            self.event(self._last_t, 4, text[:200])  # MAV_SEVERITY_WARNING

    def row(self, row: LogRow) -> None:
        """Record one cycle's row (completed by :func:`autopilot.record.measured_row`, 3-D
        :func:`autopilot.record3.measured_row3`)."""
        row = self._complete(row)
        self.n_rows += 1
        self._last_t = row[0]
        if self._log is None:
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
        if self._buf and self._log is not None:
            self._log.write(format_log_rows(self._buf).encode(), len(self._buf))
            self._buf = []

    def event(self, t: float, severity: int, text: str) -> None:
        """An event at control time t [s] (wall time since start recorded beside it)."""
        self.events.append({"t": t, "wall": round(time.monotonic() - self.wall0, 6),
                            "severity": int(severity), "text": text})
        self.events_total += 1

    def _array(self, rows):
        """The rows as an (n, columns) array."""
        if self._width is None:
            return rows_array(rows)
        import numpy as np

        return np.array(rows, dtype=float).reshape(-1, self._width)

    def summary(self, h: float, rejected: int, nonfinite: int,
                fin_limit_deg: float = 30.0, bottom: tuple | None = None,
                lateral: tuple | None = None) -> dict:
        """The figures of :func:`autopilot.record.summarise` of the rows so far (with an output
        folder: of the log on disk, read back; the floats round-trip exactly); with ``bottom``
        = (params, the core's SeabedState, the bottom events) also those of
        :func:`autopilot.record.bottom_summary` (on the estimated altitude: no truth here);
        3-D with ``lateral`` = (rudder limit [deg], altitude set-point [m] or None) those of
        :func:`autopilot.record3.lateral_summary`."""
        if not self.out:
            rows = self._array(self.rows)
        else:
            self.flush()
            rows = self._read_back()
        rows2 = rows[:, :len(LOG_COLUMNS)] if self.three_d else rows
        out = summarise(rows2, h, rejected, nonfinite, fin_limit_deg)
        if bottom is not None:
            out.update(bottom_summary(rows2, h, *bottom))
        if lateral is not None and self.three_d:
            out.update(lateral_summary(rows, h, *lateral))
        return out

    def _read_back(self):
        """The rows on disk: the whole batches written (a log stopped by a full disk is cut
        back to its last whole row; only that many bytes are read)."""
        lg = self._log
        if lg is None or lg.guard.written == 0:
            return self._array([])
        if not lg.failed:
            return read_log_csv(self.log_path)[1]
        try:
            with open(self.log_path, "rb") as f:
                data = f.read(lg.size)
        except OSError:
            return self._array([])
        lines = data.decode().splitlines()[1:]
        return self._array([[float(v) for v in ln.split(",")] for ln in lines if ln])

    def dropped(self) -> dict:
        """``logging`` of the summary: what the process's files under the output folder dropped
        (safe_io), and the rows the loop made."""
        return {"dropped": safe_io.dropped_report(self.out) if self.out else {},
                "rows_flown": self.n_rows}

    def close(self) -> None:
        """Write the buffered rows and close the log (idempotent; never raises on a full
        disk)."""
        if self._log is not None:
            try:
                self.flush()
            finally:
                self._log.close()

    def write(self, summary: dict) -> None:
        """Complete ``log.csv``, then write ``summary.json`` into the output folder (nothing
        without one)."""
        if not self.out:
            return
        self.close()
        summary = dict(summary)
        summary["logging"] = self.dropped()
        summary["events"] = list(self.events)
        summary["events_total"] = self.events_total
        try:
            self._summary_room.write(summary_text(summary))
        except (OSError, ValueError, TypeError) as exc:  # best effort, last: the log is whole
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            safe_io.say(f"{safe_io.prog_name()}: warning: {self.out / 'summary.json'}: not "
                        f"written: {why} (log.csv is complete up to what the disk took)")
