"""The held mission on disk: one small JSON file, rewritten whole and atomically (issue 25).

:class:`MissionStore` keeps the mission the ground station uploaded (the items of
MAV_MISSION_TYPE_MISSION), the current item and whether a resume is pending, so that a
restarted autopilot holds the same mission. The file::

    {"version": 1, "current": 0, "resume_pending": false, "origin": [59.0, 10.5, 0.0], "items": [
    [0, 3, 16, 0, 1, 0.0, 2.0, 0.0, null, 473977418, 85455939, 10.0, 0],
    ...]}

Each item is the 13 fields of MISSION_ITEM_INT in :data:`ITEM_FIELDS` order (seq, frame,
command, current, autocontinue, param1..param4, x, y, z, mission_type); a float field that is
NaN (MAVLink's "unused / default" value) is written ``null``, so the file is strict JSON.
``origin`` (optional; a file without it is read as before): the geodetic origin the mission's
positions are placed on, so that a restart mid-mission places them where they were.

Writing (:meth:`MissionStore.save`): ``path.tmp`` in the same directory, written, flushed,
fsynced, renamed over ``path`` (``os.replace``), then the directory fsynced: a reader, or a
restart after a power cut, finds the old file or the new one, never a mixture. A write that
fails (ENOSPC, EDQUOT, EIO, EROFS, ...) removes ``path.tmp``, leaves the old file as it was,
logs one warning line and returns False; nothing here raises on an I/O error.

Reading (:meth:`MissionStore.load`): no file is no mission (None, silently); a file that is not
exactly the format above (not JSON, not UTF-8, a ``version`` other than 1, an item of the wrong
length, a float or NaN where an integer belongs, a value beyond its MAVLink field's range, the
items out of order, ``current`` beyond the mission) is no mission either: one warning line
naming the file and the problem, and the file is renamed ``path.bad`` (kept for a post-mortem,
and not complained about again at the next start).
"""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

__all__ = ["MissionStore", "StoredMission", "FileOps", "ITEM_FIELDS", "INT_RANGES",
           "FLOAT_FIELDS", "FORMAT_VERSION", "MAX_FILE_BYTES", "check_item", "as_int",
           "as_float32", "short_repr"]

log = logging.getLogger(__name__)

#: the file format's version (the ``version`` key)
FORMAT_VERSION = 1
#: the fields of one item, MISSION_ITEM_INT's order (without its target_system/component)
ITEM_FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2",
               "param3", "param4", "x", "y", "z", "mission_type")
#: the integer fields and their MAVLink wire ranges (inclusive)
INT_RANGES: dict[str, tuple[int, int]] = {
    "seq": (0, 0xFFFF), "frame": (0, 0xFF), "command": (0, 0xFFFF), "current": (0, 0xFF),
    "autocontinue": (0, 0xFF), "x": (-(1 << 31), (1 << 31) - 1),
    "y": (-(1 << 31), (1 << 31) - 1), "mission_type": (0, 0xFF)}
#: the float fields (float32 on the wire)
FLOAT_FIELDS = frozenset(("param1", "param2", "param3", "param4", "z"))
#: a mission file longer than this is not read [bytes] (65535 items are about 10 MB)
MAX_FILE_BYTES = 16 << 20


class StoredMission(NamedTuple):
    """What :meth:`MissionStore.load` found: the items (tuples of :data:`ITEM_FIELDS`, in seq
    order, seq = index), the current item's seq, and whether a resume is pending."""

    items: tuple[tuple, ...]
    current: int
    resume_pending: bool
    #: the geodetic origin the mission was placed on: (lat [deg], lon [deg], alt [m]); None:
    #: not stored (a file without one, as before)
    origin: tuple[float, float, float] | None = None


class FileOps:
    """The operating-system calls :meth:`MissionStore.save` makes, one method each (the real
    ``os`` functions here; a test hands the store a subclass that fails where it wants)."""

    def open(self, path: str, flags: int, mode: int = 0o644) -> int:
        return os.open(path, flags, mode)

    def write(self, fd: int, data: bytes | memoryview) -> int:
        return os.write(fd, data)

    def fsync(self, fd: int) -> None:
        os.fsync(fd)

    def close(self, fd: int) -> None:
        os.close(fd)

    def replace(self, src: str, dst: str) -> None:
        os.replace(src, dst)

    def unlink(self, path: str) -> None:
        os.unlink(path)


def _errtext(exc: OSError) -> str:
    code = errno.errorcode.get(exc.errno or 0, "")
    return f"{exc.strerror or exc}" + (f" ({code})" if code else "")


def short_repr(v: Any, limit: int = 24) -> str:
    """``repr(v)`` cut to ``limit`` characters (a log line about a hostile value stays short)."""
    text = repr(v)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def as_int(v: Any, lo: int, hi: int) -> int | None:
    """``v`` if it is an integer (not a bool) within lo..hi, else None."""
    if isinstance(v, bool) or not isinstance(v, int):
        return None
    return v if lo <= v <= hi else None


def as_float32(v: Any) -> float | None:
    """``v`` (a float or an integer, not a bool) as the float32 the wire carries, NaN kept;
    None for a non-number, +-inf, or a value beyond float32's range."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        f = struct.unpack("<f", struct.pack("<f", float(v)))[0]
    except (OverflowError, struct.error):
        return None
    return None if math.isinf(f) else f


def check_item(item: Any, index: int | None = None) -> str | None:
    """Why ``item`` is not a storable mission item, or None if it is: a sequence of the 13
    :data:`ITEM_FIELDS`, integers (not bool, not float) within :data:`INT_RANGES`, numbers
    within float32's range or NaN (not +-inf); with ``index``, ``seq`` == ``index``."""
    if not isinstance(item, (list, tuple)):
        return f"not a list but {type(item).__name__}"
    if len(item) != len(ITEM_FIELDS):
        return f"{len(item)} fields, not {len(ITEM_FIELDS)}"
    for name, v in zip(ITEM_FIELDS, item, strict=True):
        if name in FLOAT_FIELDS:
            if as_float32(v) is None:
                return f"{name} {short_repr(v)} is not a float32 (nor NaN)"
        elif as_int(v, *INT_RANGES[name]) is None:
            return f"{name} {short_repr(v)} is not an integer within {INT_RANGES[name]}"
    if index is not None and item[0] != index:
        return f"seq {short_repr(item[0])} at position {index}"
    return None


def _origin_why(origin: object) -> str | None:
    """Why ``origin`` is not (lat [-90, 90] deg, lon [-180, 180] deg, alt [m], finite, |alt| <=
    1e5), None when it is."""
    if not (isinstance(origin, (list, tuple)) and len(origin) == 3):
        return f"origin is not [lat, lon, alt] ({short_repr(origin)})"
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
           for v in origin):
        return f"origin is not three finite numbers ({short_repr(origin)})"
    lat, lon, alt = origin
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and abs(alt) <= 1e5):
        return f"origin {short_repr(origin)} out of range"
    return None


def _encode(items: Sequence[Sequence], current: int, resume_pending: bool,
            origin: Sequence[float] | None = None) -> bytes:
    rows = []
    for it in items:
        row = [(None if math.isnan(v) else float(v)) if name in FLOAT_FIELDS else v
               for name, v in zip(ITEM_FIELDS, it, strict=True)]
        rows.append(json.dumps(row, allow_nan=False, separators=(", ", ": ")))
    doc: dict = {"version": FORMAT_VERSION, "current": current,
                 "resume_pending": resume_pending}
    if origin is not None:
        doc["origin"] = [float(v) for v in origin]
    head = json.dumps(doc)[:-1]
    body = "\n" + ",\n".join(rows) if rows else ""
    return f'{head}, "items": [{body}]}}\n'.encode()


def _decode(data: bytes) -> StoredMission | str:
    """The mission of a file's bytes, or the reason it is not one."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"not UTF-8 ({exc.reason} at byte {exc.start})"
    try:  # NaN / Infinity tokens are not JSON: read as floats, then refused by the checks
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        return f"not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})"
    except RecursionError:
        return "not JSON (nested too deeply)"
    except ValueError as exc:  # an integer of over 4300 digits
        return f"not JSON ({short_repr(str(exc), 60)})"
    if not isinstance(doc, dict):
        return f"not a JSON object but {type(doc).__name__}"
    extra = set(doc) - {"version", "items", "current", "resume_pending", "origin"}
    if extra:
        return f"unknown keys {short_repr(sorted(extra), 60)}"
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version != FORMAT_VERSION:
        return f"version {short_repr(version)}, not {FORMAT_VERSION}"
    items = doc.get("items")
    if not isinstance(items, list):
        return "no items list"
    out = []
    for i, raw in enumerate(items):
        if isinstance(raw, list) and len(raw) == len(ITEM_FIELDS):
            raw = [math.nan if (name in FLOAT_FIELDS and v is None) else v
                   for name, v in zip(ITEM_FIELDS, raw, strict=True)]
        why = check_item(raw, i)
        if why is not None:
            return f"item {i}: {why}"
        out.append(tuple(float(v) if name in FLOAT_FIELDS else v
                         for name, v in zip(ITEM_FIELDS, raw, strict=True)))
    current = doc.get("current")
    if isinstance(current, bool) or not isinstance(current, int):
        return f"current is not an integer ({short_repr(current)})"
    if not (0 <= current < len(out) or current == 0):
        return f"current {short_repr(current)} beyond the {len(out)} items"
    resume = doc.get("resume_pending")
    if not isinstance(resume, bool):
        return f"resume_pending is not true or false ({short_repr(resume)})"
    origin = doc.get("origin")
    if origin is not None:
        why = _origin_why(origin)
        if why is not None:
            return why
        origin = tuple(float(v) for v in origin)
    return StoredMission(tuple(out), current, resume, origin)


class MissionStore:
    """The mission file at ``path`` (its directory must exist; the file need not).

    ``ops``: the system calls :meth:`save` makes (:class:`FileOps`; a test's subclass injects
    failures)."""

    def __init__(self, path: Path | str, ops: FileOps | None = None) -> None:
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.bad = self.path.with_name(self.path.name + ".bad")
        self.ops = ops if ops is not None else FileOps()
        self.failures = 0  # saves that failed
        self.last_error: str | None = None  # the last save's or load's problem

    # --- writing ---------------------------------------------------------------------------
    def save(self, items: Sequence[Sequence], current: int, resume_pending: bool,
             origin: Sequence[float] | None = None) -> bool:
        """Write the mission (atomically: the old file or the new one survives a crash).

        ``items``: tuples of :data:`ITEM_FIELDS` with seq = their index; ``current``: a seq
        within them (0 when there are none); ``origin``: (lat [deg], lon [deg], alt [m]) the
        mission is placed on, or None. True when the new file is in place; False on an
        OS error (the old file is untouched, ``path.tmp`` removed, one warning logged). Raises
        ValueError (before touching the disk) for items or a current the file could not hold:
        a programming error, not an I/O one."""
        items = list(items)
        for i, it in enumerate(items):
            why = check_item(it, i)
            if why is not None:
                raise ValueError(f"mission item {i}: {why}")
        if isinstance(current, bool) or not isinstance(current, int) or not (
                0 <= current < len(items) or current == 0):
            raise ValueError(f"current {current!r} beyond the {len(items)} items")
        if origin is not None and _origin_why(list(origin)) is not None:
            raise ValueError(_origin_why(list(origin)))
        data = _encode(items, current, bool(resume_pending), origin)
        ops, tmp = self.ops, os.fspath(self.tmp)
        fd: int | None = None
        try:
            fd = ops.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
            view, done = memoryview(data), 0
            while done < len(data):
                n = ops.write(fd, view[done:])
                if n <= 0:
                    raise OSError(errno.EIO, "write wrote nothing")
                done += n
            ops.fsync(fd)
            fd_, fd = fd, None
            ops.close(fd_)
            ops.replace(tmp, os.fspath(self.path))
        except OSError as exc:
            if fd is not None:
                try:
                    ops.close(fd)
                except OSError:
                    log.debug("close of %s failed", tmp)
            try:
                ops.unlink(tmp)
            except FileNotFoundError:
                pass
            except OSError:
                log.debug("cannot remove %s", tmp)
            self.failures += 1
            self.last_error = _errtext(exc)
            log.warning("%s: %s: mission not saved (the previous file, if any, is kept)",
                        self.path, self.last_error)
            return False
        self._sync_dir()
        self.last_error = None
        return True

    def _sync_dir(self) -> None:
        """fsync the directory, so the rename survives a power cut. The new file is in place
        either way: a failure (a file system that cannot, an I/O error) is logged, not
        returned."""
        ops = self.ops
        try:
            fd = ops.open(os.fspath(self.path.parent) or ".", os.O_RDONLY | os.O_DIRECTORY, 0)
        except OSError as exc:
            log.warning("%s: directory not synced (%s): the new mission may not survive a "
                        "power cut", self.path, _errtext(exc))
            return
        try:
            ops.fsync(fd)
        except OSError as exc:
            if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
                log.warning("%s: directory not synced (%s): the new mission may not survive "
                            "a power cut", self.path, _errtext(exc))
        finally:
            try:
                ops.close(fd)
            except OSError:
                log.debug("close of %s's directory failed", self.path)

    # --- reading ---------------------------------------------------------------------------
    def load(self) -> StoredMission | None:
        """The stored mission, or None: no file (silently), a file that cannot be read, or one
        not of the module docstring's format (one warning line naming the file and the
        problem; a malformed file is renamed ``path.bad``). Never raises."""
        try:
            with open(self.path, "rb") as f:
                data = f.read(MAX_FILE_BYTES + 1)
        except FileNotFoundError:
            return None
        except OSError as exc:
            self.last_error = _errtext(exc)
            log.warning("%s: cannot read the mission file (%s): no mission loaded", self.path,
                        self.last_error)
            return None
        if len(data) > MAX_FILE_BYTES:
            got: StoredMission | str = f"longer than {MAX_FILE_BYTES} bytes"
        else:
            got = _decode(data)
        if isinstance(got, StoredMission):
            self.last_error = None
            return got
        self.last_error = got
        try:
            os.replace(self.path, self.bad)
            where = f"renamed {self.bad.name}"
        except OSError as exc:
            where = f"left in place: cannot rename it ({_errtext(exc)})"
        log.warning("%s: corrupt mission file: %s; %s; no mission loaded", self.path, got,
                    where)
        return None
