"""Writers that survive a full disk: logging degrades, the flight goes on (issue #22 item 7).

Every log writer of the processes (the autopilot's ``log.csv``, its tlog, its CAN log, its
``summary.json``; the plant's and the servo's files) goes through one of these. When a write
fails with an ``OSError`` (ENOSPC: the file system is full; EFBIG: the file size limit,
RLIMIT_FSIZE; EIO; EDQUOT; ...) the writer

* stops writing that file (no retry: a full disk stays full, and every retry costs a system
  call on the control loop's time);
* keeps what is on disk well formed: an append log (:class:`SafeAppend`) is cut back to its
  last whole record (``ftruncate``, which needs no free block), so a reader sees whole lines
  or whole tlog entries only;
* counts what it drops from then on (records: rows, messages, frames, lines; and bytes);
* says so **once**: one line on stderr (``PROG: warning: FILE: No space left on device
  (ENOSPC): stopped writing it; ... dropped from now on are counted``) and a call of the
  process's notifier (:func:`set_notifier`: the autopilot's recorder makes it an event of the
  run, in ``summary.json`` ``events``).

What was dropped is in :func:`dropped_report` (per file: ``error``, ``dropped_<unit>``,
``dropped_bytes``, ``written_<unit>``), which the autopilot's summary carries as
``logging.dropped``. Nothing here raises on a write error; only programming errors propagate.
"""

from __future__ import annotations

import atexit
import errno
import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path as FsPath
from typing import Any

__all__ = ["WriteGuard", "SafeAppend", "SafeText", "GuardedListener", "safe_listener",
           "ReservedFile", "RESERVE_BYTES", "safe_write_quiet", "set_prog",
           "safe_write_text", "dropped_report", "set_notifier", "prog_name", "say"]

log = logging.getLogger(__name__)

#: the process's file guards (a process has a handful of files; tests make more: capped)
_GUARDS: list[WriteGuard] = []
_MAX_GUARDS = 1000
#: called once per file that fails, with its path and the one line said (the autopilot: a
#: recorder event)
_notifier: Callable[[str, str], None] | None = None

#: the program's name its messages start with, as its entry point set it (:func:`set_prog`)
_prog: str | None = None


def prog_name() -> str:
    """The running program's name as its messages start (``auv-autopilot``, ...): the one its
    entry point set (:func:`set_prog`), else the console script's name, else ``auv``."""
    if _prog:
        return _prog
    name = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ""
    return name if name.startswith("auv-") else "auv"


def say(text: str) -> None:
    """One line on stderr, never raising (stderr itself may be a file on the full disk)."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        log.debug("stderr not writable: %s", text)


def set_prog(name: str) -> None:
    """Name the running program (its entry point calls this: ``auv-plant``, ...) for the lines
    said here."""
    global _prog
    _prog = name


def set_notifier(fn: Callable[[str, str], None] | None) -> None:
    """Set the process's notifier: called (once per failing file) with the file's path and the
    line said."""
    global _notifier
    _notifier = fn


def _errname(exc: OSError) -> str:
    code = errno.errorcode.get(exc.errno or 0, "")
    return f"{exc.strerror or exc}" + (f" ({code})" if code else "")


class WriteGuard:
    """The state of one output file: writing, or stopped at its first error, and what was
    dropped since [records of ``unit``, bytes]. ``path``: the file (as said and reported)."""

    def __init__(self, path: str | os.PathLike, unit: str = "records") -> None:
        self.path = str(path)
        self.unit = unit
        self.error: str | None = None  # the first error ("No space left on device (ENOSPC)")
        self.dropped = 0  # records
        self.dropped_bytes = 0
        self.written = 0  # records written (on disk)
        if len(_GUARDS) >= _MAX_GUARDS:
            del _GUARDS[: _MAX_GUARDS // 2]
        _GUARDS.append(self)

    @property
    def failed(self) -> bool:
        return self.error is not None

    def fail(self, exc: OSError, lost: int = 0, lost_bytes: int = 0) -> None:
        """The first write error: stop, count ``lost`` records (``lost_bytes``), say it once."""
        self.drop(lost, lost_bytes)
        if self.error is not None:
            return
        self.error = _errname(exc)
        if self.unit == "bytes":  # a small file written whole (safe_write_text)
            text = f"{prog_name()}: warning: {self.path}: {self.error}: not written"
        else:
            text = (f"{prog_name()}: warning: {self.path}: {self.error}: stopped writing it "
                    f"after {self.written} {self.unit}; {self.unit} dropped from now on are "
                    "counted (summary: logging.dropped); the flight goes on")
        say(text)
        if _notifier is not None:
            try:
                _notifier(self.path, text)
            except Exception:  # noqa: BLE001 - a notifier must not stop a writer
                log.exception("disk notifier failed")

    def drop(self, n: int, n_bytes: int) -> None:
        self.dropped += int(n)
        self.dropped_bytes += int(n_bytes)

    def report(self) -> dict[str, Any]:
        return {"error": self.error, f"dropped_{self.unit}": self.dropped,
                "dropped_bytes": self.dropped_bytes, f"written_{self.unit}": self.written}


def dropped_report(under: str | os.PathLike | None = None) -> dict[str, dict]:
    """{file: :meth:`WriteGuard.report`} of the files that failed (only those under the folder
    ``under`` if given: one process's output folder); {} when nothing was dropped."""
    base = os.path.abspath(under) + os.sep if under is not None else None
    out: dict[str, dict] = {}
    for g in _GUARDS:
        if not g.failed:
            continue
        p = os.path.abspath(g.path)
        if base is not None and not p.startswith(base):
            continue
        out[os.path.relpath(p, base) if base else g.path] = g.report()
    return out


class SafeAppend:
    """An append-only file of whole records on a raw file descriptor (no hidden buffer: the
    caller batches). :meth:`write` writes one batch of ``n`` records with ``os.write`` (looping
    on short writes); on an error the file is cut back to the end of its last whole record (the
    last ``sep`` written, e.g. a line's newline; with ``sep`` None: the end of the last whole
    batch), closed, and every later batch is counted as dropped. Opening it never raises
    either (the file is then dropped whole)."""

    def __init__(self, path: str | os.PathLike, unit: str = "records",
                 sep: bytes | None = b"\n") -> None:
        self.guard = WriteGuard(path, unit)
        self.sep = sep
        self.size = 0  # bytes of whole batches on disk
        try:
            self.fd: int | None = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC
                                          | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            self.fd = None
            self.guard.fail(exc)

    @property
    def failed(self) -> bool:
        return self.guard.failed

    def write(self, data: bytes, n: int = 1) -> bool:
        """Append ``data`` (``n`` whole records). False when it was dropped (counted)."""
        fd = self.fd
        if fd is None:
            self.guard.drop(n, len(data))
            return False
        view = memoryview(data)
        done = 0
        try:
            while done < len(data):
                done += os.write(fd, view[done:])
        except OSError as exc:
            keep, kept = 0, 0  # the whole records of the batch that went to disk
            if self.sep is not None and done:
                keep = data.rfind(self.sep, 0, done) + 1
                kept = data.count(self.sep, 0, keep)
            try:  # cut a partial record off (shrinking a file needs no free block)
                os.ftruncate(fd, self.size + keep)
            except OSError:
                log.debug("ftruncate of %s failed", self.guard.path)
                keep, kept = 0, 0
            self.size += keep
            self.guard.written += kept
            self._close_fd()
            self.guard.fail(exc, n - kept, len(data) - keep)
            return False
        self.size += len(data)
        self.guard.written += n
        return True

    def _close_fd(self) -> None:
        if self.fd is not None:
            try:
                os.close(self.fd)
            except OSError:
                log.debug("close of %s failed", self.guard.path)
            self.fd = None

    def close(self) -> None:
        """Close the file (idempotent, never raises)."""
        self._close_fd()


class SafeText:
    """A text file written in whole lines through :class:`SafeAppend`, buffered up to
    ``buffer`` bytes, usable as ``with SafeText(path) as f: f.write(...)`` in place of
    ``open(path, "w")``. Records are lines (``unit``)."""

    def __init__(self, path: str | os.PathLike, unit: str = "lines",
                 buffer: int = 1 << 16) -> None:
        self._out = SafeAppend(path, unit)
        self._buf: list[str] = []
        self._n = 0
        self._limit = buffer

    def write(self, text: str) -> int:
        self._buf.append(text)
        self._n += len(text)
        if self._n >= self._limit:
            self.flush()
        return len(text)

    def flush(self) -> None:
        if self._buf:
            data = "".join(self._buf)
            self._buf, self._n = [], 0
            self._out.write(data.encode(), data.count("\n"))

    def close(self) -> None:
        self.flush()
        self._out.close()

    def __enter__(self) -> SafeText:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def safe_write_text(path: str | os.PathLike, text: str) -> bool:
    """Write a small file whole, atomically (``path.tmp``, then renamed). On an error the
    temporary file is removed (no 0-byte ``.tmp`` is left), the error said once, and False
    returned; the old file, if any, stays."""
    p = FsPath(path)
    tmp = p.with_name(p.name + ".tmp")
    g = WriteGuard(p, "bytes")
    try:
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, p)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            log.debug("cannot remove %s", tmp)
        g.fail(exc, len(text), len(text))
        return False
    g.written = len(text)
    return True


#: bytes kept on disk from the start for the summary written at the end (:class:`ReservedFile`)
RESERVE_BYTES = 1 << 17


class ReservedFile:
    """Room kept on disk for a small file written at the end of the run (the summary), so a
    disk filled by the logs during the run can still take it: ``path.tmp`` is made at once
    with ``os.posix_fallocate`` of ``nbytes`` (the blocks are the file's: writing within them
    needs no free space); :meth:`write` writes the text into it, cuts it to size and renames it
    to ``path``. Without the room (no space even at the start, a file system without fallocate)
    or for a longer text, the text is written the ordinary way. Killed before the end, a
    ``path.tmp`` of ``nbytes`` zeros is left."""

    def __init__(self, path: str | os.PathLike, nbytes: int = RESERVE_BYTES) -> None:
        self.path = FsPath(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.nbytes = int(nbytes)
        self.reserved = False
        self.closed = False  # written (or released): the room is no more
        atexit.register(self.release)  # a process that never writes it gives the room back
        try:
            fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
            try:
                os.posix_fallocate(fd, 0, self.nbytes)
                self.reserved = True
            finally:
                os.close(fd)
        except (OSError, AttributeError):
            self._unlink()

    def _unlink(self) -> None:
        try:
            self.tmp.unlink(missing_ok=True)
        except OSError:
            log.debug("cannot remove %s", self.tmp)

    def write(self, text: str) -> None:
        """Write ``path`` (atomically: ``path.tmp``, renamed). Raises OSError (the disk took it
        neither in the room kept nor otherwise); ``path.tmp`` is removed first."""
        data = text.encode()
        self.closed = True
        if self.reserved and len(data) <= self.nbytes:
            try:
                fd = os.open(self.tmp, os.O_WRONLY | os.O_CLOEXEC)
                try:
                    view, done = memoryview(data), 0
                    while done < len(data):
                        done += os.write(fd, view[done:])
                    os.ftruncate(fd, len(data))
                finally:
                    os.close(fd)
                os.replace(self.tmp, self.path)
                self.reserved = False
                return
            except OSError:
                log.debug("the room kept for %s failed; writing it the ordinary way", self.path)
        try:
            with open(self.tmp, "wb") as f:
                f.write(data)
            os.replace(self.tmp, self.path)
        except OSError:
            self._unlink()
            raise

    def release(self) -> None:
        """Give the room back if the file was not written (idempotent; at exit too)."""
        if not self.closed:
            self.closed = True
            if self.reserved:
                self.reserved = False
                self._unlink()


def safe_write_quiet(path: str | os.PathLike, text: str) -> bool:
    """Write a small, often rewritten file whole (``path.tmp``, renamed) whose loss does not
    matter (the autopilot's progress file, for display): on an error the ``.tmp`` is removed and
    False returned, silently (it would be said every 0.5 s)."""
    tmp = f"{os.fspath(path)}.tmp"
    try:
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, path)
        return True
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        return False


class GuardedListener:
    """A python-can listener (``can.Logger``) by composition: ``self(msg)`` writes the frame
    through the inner listener until a write fails (an ``OSError``, or the ``ValueError`` of a
    closed file), then counts the frames dropped. The frames the inner writer still held in its
    file buffer when the error came are lost with it (at most its buffer, 8 KiB)."""

    def __init__(self, inner: Any, path: str | os.PathLike) -> None:
        self.inner = inner
        self.guard = WriteGuard(path, "frames")

    def __call__(self, msg: Any) -> None:
        self.on_message_received(msg)

    def on_message_received(self, msg: Any) -> None:
        if self.inner is None:
            self.guard.drop(1, 0)
            return
        try:
            self.inner(msg)
        except (OSError, ValueError) as exc:
            self._stop_inner()
            self.guard.fail(exc if isinstance(exc, OSError) else OSError(errno.EIO, str(exc)), 1)
            return
        self.guard.written += 1

    def _stop_inner(self) -> None:
        inner, self.inner = self.inner, None
        if inner is not None:
            try:
                inner.stop()
            except (OSError, ValueError):
                log.debug("stop of the CAN log failed")

    def stop(self) -> None:
        """Flush and close the inner writer; a failure then is said and counted, not raised."""
        inner, self.inner = self.inner, None
        if inner is None:
            return
        try:
            inner.stop()
        except (OSError, ValueError) as exc:
            self.guard.fail(exc if isinstance(exc, OSError) else OSError(errno.EIO, str(exc)))


def safe_listener(factory: Callable[[str], Any], path: str | os.PathLike) -> GuardedListener:
    """``factory(path)`` (e.g. ``can.Logger``) wrapped in a :class:`GuardedListener`; if it
    cannot even be made (the file cannot be created) the log is dropped whole, said once."""
    try:
        inner = factory(str(path))
    except OSError as exc:
        g = GuardedListener(None, path)
        g.guard.fail(exc)
        return g
    return GuardedListener(inner, path)
