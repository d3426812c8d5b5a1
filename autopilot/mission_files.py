"""Mission files a lab already has: QGC WPL 110 text (MAVProxy's ``wp load`` / ``wp save``) and
QGroundControl ``.plan`` JSON, read into mission items (and WPL written from them).

Pure parsing and formatting: no file, socket or pymavlink here (the core's purity rule,
tests/house/test_purity.py); the callers read and write the files.

The item is :class:`autopilot.mission.MissionItem` (the fields of MISSION_ITEM_INT, in its
order; :data:`Item` is an alias of it, kept for the callers that name it so): ``x`` / ``y`` are
int, ``z`` and the params float; current and autocontinue 0 or 1; mission_type 0
(MAV_MISSION_TYPE_MISSION).

**What x and y hold** (decided per item, the same in both formats):

* *positioned*: a global frame (:data:`GLOBAL_FRAMES`: MAV_FRAME_GLOBAL, _GLOBAL_RELATIVE_ALT,
  _GLOBAL_INT, _GLOBAL_RELATIVE_ALT_INT, _GLOBAL_TERRAIN_ALT, _GLOBAL_TERRAIN_ALT_INT) and a
  command that has a location (:data:`LOCATION_COMMANDS`, pymavlink's ``has_location`` of the
  ardupilotmega dialect, which MAVProxy uses): x, y = latitude, longitude [degE7], rounded to
  the nearest from the file's degrees (MAVProxy truncates, ``int(deg * 1e7)``, which can land
  1e-7 deg low). Latitude must be in [-90, 90], longitude in [-180, 180].
* otherwise (a command without a location, in any frame; any command in MAV_FRAME_MISSION,
  which "is not a coordinate frame"): x, y are the integer params 5 and 6 (as MAVProxy and
  ArduPilot send them); a non-integer value in the file is refused, not truncated.
* a command with a location in a local frame (MAV_FRAME_LOCAL_NED, _BODY_*, ...) is refused:
  the mission holds positions as latitude / longitude. A reserved or unknown frame is refused.

z [m] must be finite and params 1-4 finite or NaN (MAVLink's "unused / default", e.g. a
waypoint's yaw param4; QGroundControl and MAVProxy write ``nan`` for it), never inf, and all
within float32 (MISSION_ITEM_INT's type).

**QGC WPL 110** (:func:`read_wpl`, :func:`write_wpl`; pymavlink's ``mavwp.MAVWPLoader`` is the
reference): the header ``QGC WPL 110``, then one item a line, ``seq current frame command p1 p2
p3 p4 x y z autocontinue`` separated by tabs (any whitespace is read, as MAVWPLoader does), x / y
in degrees. As in MAVWPLoader: blank lines and ``#`` comment lines are skipped (comments are not
kept), CR LF line ends are read, and an item 0 with command 0 (Mission Planner's home) becomes
MAV_CMD_NAV_WAYPOINT. Stricter than MAVWPLoader: seq must count 0, 1, 2 ... (MAVWPLoader
renumbers silently), current and autocontinue must be 0 or 1, inf is refused, NaN too except
in params 1-4 (``nan``, any case, a sign ignored: read as NaN), at most :data:`MAX_ITEMS` items.
:func:`write_wpl` writes MAVWPLoader.save's format exactly (``%f``: 6 decimals, so a latitude
keeps 1e-6 deg, 0.11 m, of its degE7; a NaN param is ``nan``), hence a file MAVProxy wrote reads
back and writes out byte for byte, comments (and a command-0 home) aside (a QGC-written WPL, 18
significant digits, is read but not written back identically).

**QGroundControl .plan** (:func:`read_qgc_plan`; QGC's "Plan File Format" and
MissionController::_loadJsonMissionFileV2): ``fileType`` "Plan", ``version`` 1, ``mission``
``version`` 2 with ``plannedHomePosition`` [lat deg, lon deg, alt m AMSL], which becomes item 0
(MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, as QGC sends it to ArduPilot), and ``items``:

* ``SimpleItem``: ``frame``, ``command``, ``autoContinue`` (bool), ``params`` [p1..p4, x, y, z]
  (7 values; the older 4 params + ``coordinate`` [lat, lon, alt] is read too), ``doJumpId``
  (optional). QGC writes ``null`` for a NaN param (JSON has no NaN; MAVLink's NaN is "unset",
  e.g. a waypoint's yaw, "keep heading"): in params 1-4 null is read as NaN, what QGC itself
  uploads (a param that must be a number, e.g. a waypoint's acceptance radius, is then refused
  by the mission's check with its reason); null latitude, longitude or altitude of a
  positioned item is refused, null x / y / z of any other item is 0.
* ``ComplexItem`` of ``complexItemType`` ``"survey"`` or ``"CorridorScan"``
  (:data:`COMPLEX_ITEM_TYPES`): the SimpleItems QGC generated and stored in
  ``TransectStyleComplexItem.Items``, in order (the polygon is not re-planned). Other complex
  types (StructureScan, fwLandingPattern, vtolLandingPattern) store no items and are refused.
* MAV_CMD_DO_JUMP's param1 in a plan is the target's ``doJumpId``; it becomes the target's seq
  (QGC does the same when it loads: targets are the top-level SimpleItems).

Items are numbered 0 (home) .. n-1; current is 0; ``geoFence`` and ``rallyPoints`` are ignored.

Every refusal is a :class:`MissionFileError` (a ValueError) of one line naming where: ``line N``
of a WPL file (or of the JSON, for a syntax error), the JSON path in a plan
(``mission.items[2].params[4]``), ``item N`` for :func:`write_wpl`.
"""

from __future__ import annotations

import json
import math
import numbers
import re
from collections.abc import Collection, Iterable, Sequence
from typing import Any, NamedTuple

from .mission import MissionItem

__all__ = [
    "Item",
    "MissionFileError",
    "MAX_ITEMS",
    "WPL_HEADER",
    "GLOBAL_FRAMES",
    "LOCATION_COMMANDS",
    "COMPLEX_ITEM_TYPES",
    "positioned",
    "command_name",
    "read_wpl",
    "write_wpl",
    "read_qgc_plan",
    "drop_unsupported",
]

#: the most items a mission holds (home included): longer files are refused
MAX_ITEMS = 100
WPL_HEADER = "QGC WPL 110"
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_JUMP = 177
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_MISSION_TYPE_MISSION = 0

#: MAV_FRAME values whose x / y are latitude / longitude
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
_LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
_FRAME_NAMES = {
    0: "MAV_FRAME_GLOBAL", 1: "MAV_FRAME_LOCAL_NED", 2: "MAV_FRAME_MISSION",
    3: "MAV_FRAME_GLOBAL_RELATIVE_ALT", 4: "MAV_FRAME_LOCAL_ENU", 5: "MAV_FRAME_GLOBAL_INT",
    6: "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT", 7: "MAV_FRAME_LOCAL_OFFSET_NED",
    8: "MAV_FRAME_BODY_NED", 9: "MAV_FRAME_BODY_OFFSET_NED", 10: "MAV_FRAME_GLOBAL_TERRAIN_ALT",
    11: "MAV_FRAME_GLOBAL_TERRAIN_ALT_INT", 12: "MAV_FRAME_BODY_FRD", 20: "MAV_FRAME_LOCAL_FRD",
    21: "MAV_FRAME_LOCAL_FLU",
}

#: MAV_CMD values with a location (pymavlink 2.4.50 ardupilotmega ``has_location``; a test
#: checks this against pymavlink): MAVProxy scales x / y of exactly these by 1e7
LOCATION_COMMANDS = frozenset({
    16, 17, 18, 19, 21, 22, 23, 24, 25, 31, 34, 35, 36, 80, 81, 82, 84, 85, 94, 179, 188, 189,
    192, 195, 201, 252, 4001, 4501, 5000, 5001, 5002, 5003, 5004, 5100, 30001, 31000, 31001,
    31002, 31003, 31004, 31005, 31006, 31007, 31008, 31009, 43003,
})

#: names of the commands mission files usually hold (for messages; others: "MAV_CMD n")
_COMMAND_NAMES = {
    16: "MAV_CMD_NAV_WAYPOINT", 17: "MAV_CMD_NAV_LOITER_UNLIM", 18: "MAV_CMD_NAV_LOITER_TURNS",
    19: "MAV_CMD_NAV_LOITER_TIME", 20: "MAV_CMD_NAV_RETURN_TO_LAUNCH", 21: "MAV_CMD_NAV_LAND",
    22: "MAV_CMD_NAV_TAKEOFF", 31: "MAV_CMD_NAV_LOITER_TO_ALT", 82: "MAV_CMD_NAV_SPLINE_WAYPOINT",
    84: "MAV_CMD_NAV_VTOL_TAKEOFF", 85: "MAV_CMD_NAV_VTOL_LAND", 93: "MAV_CMD_NAV_DELAY",
    112: "MAV_CMD_CONDITION_DELAY", 113: "MAV_CMD_CONDITION_CHANGE_ALT",
    114: "MAV_CMD_CONDITION_DISTANCE", 115: "MAV_CMD_CONDITION_YAW", 177: "MAV_CMD_DO_JUMP",
    178: "MAV_CMD_DO_CHANGE_SPEED", 179: "MAV_CMD_DO_SET_HOME", 181: "MAV_CMD_DO_SET_RELAY",
    183: "MAV_CMD_DO_SET_SERVO", 189: "MAV_CMD_DO_LAND_START", 201: "MAV_CMD_DO_SET_ROI",
    203: "MAV_CMD_DO_DIGICAM_CONTROL", 205: "MAV_CMD_DO_MOUNT_CONTROL",
    206: "MAV_CMD_DO_SET_CAM_TRIGG_DIST", 530: "MAV_CMD_SET_CAMERA_MODE",
    2000: "MAV_CMD_IMAGE_START_CAPTURE", 2001: "MAV_CMD_IMAGE_STOP_CAPTURE",
}

#: complexItemType values whose generated items the plan stores (and this module expands)
COMPLEX_ITEM_TYPES = ("survey", "CorridorScan")

_FLOAT32_MAX = 3.4028234663852886e38
_INT32 = (-(2**31), 2**31 - 1)


#: The mission item the readers give and :func:`write_wpl` takes: an alias of
#: :class:`autopilot.mission.MissionItem` (the same class: ``Item is MissionItem``), kept for
#: the callers that import ``Item`` from here. x, y: latitude, longitude [degE7] of a
#: positioned item (global frame, a command with a location), else the integer params 5, 6.
Item = MissionItem


class MissionFileError(ValueError):
    """A mission file (or item list) refused: one line naming where and what."""


def positioned(frame: int, command: int) -> bool:
    """True when the item's x / y are latitude / longitude [degE7]: a global frame and a
    command with a location."""
    return frame in GLOBAL_FRAMES and command in LOCATION_COMMANDS


def command_name(command: int) -> str:
    """The MAV_CMD name of ``command`` ("MAV_CMD n" for one not in this module's table)."""
    return _COMMAND_NAMES.get(command, f"MAV_CMD {command}")


def _frame_name(frame: int) -> str:
    return _FRAME_NAMES.get(frame, "reserved or unknown")


def _show(text: str, limit: int = 40) -> str:
    """``text`` quoted for a one-line message, cut to ``limit`` characters."""
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _decode(text: str | bytes) -> str:
    """``text``, or the bytes decoded as UTF-8 (a leading BOM dropped).

    :raises MissionFileError: bytes that are not UTF-8 (the line and byte named)."""
    if isinstance(text, bytes | bytearray):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as exc:
            line = text.count(b"\n", 0, exc.start) + 1
            col = exc.start - (text.rfind(b"\n", 0, exc.start) + 1) + 1
            raise MissionFileError(f"line {line}: not UTF-8 text (byte 0x{text[exc.start]:02x} "
                                   f"at column {col})") from None
    elif not isinstance(text, str):
        raise MissionFileError(f"expected the file's text (str or bytes), got "
                               f"{type(text).__name__}")
    return text.removeprefix("\ufeff")


def _encode_xy(frame: int, command: int, x: float, y: float, where: str,
               xname: str = "x", yname: str = "y") -> tuple[int, int]:
    """x, y as MISSION_ITEM_INT holds them (module docstring: degE7 or integer params).

    :raises MissionFileError: an unknown frame, a located command in a local frame, a latitude /
        longitude out of range, a non-integer or out-of-int32 integer param."""
    if frame not in GLOBAL_FRAMES and frame not in _LOCAL_FRAMES and frame != MAV_FRAME_MISSION:
        raise MissionFileError(f"{where}: frame {frame} is not a MAV_FRAME this module knows "
                               f"(reserved or unknown)")
    if positioned(frame, command):
        if not -90.0 <= x <= 90.0:
            raise MissionFileError(f"{where}: latitude {x!r} deg outside [-90, 90]")
        if not -180.0 <= y <= 180.0:
            raise MissionFileError(f"{where}: longitude {y!r} deg outside [-180, 180]")
        return round(x * 1e7), round(y * 1e7)
    if command in LOCATION_COMMANDS and frame in _LOCAL_FRAMES:
        raise MissionFileError(f"{where}: command {command} ({command_name(command)}) in local "
                               f"frame {frame} ({_frame_name(frame)}): only global frames "
                               f"{sorted(GLOBAL_FRAMES)} hold a position")
    out = []
    for v, name in ((x, xname), (y, yname)):
        if v != math.floor(v):
            raise MissionFileError(
                f"{where}: {name} = {v!r} is not an integer: command {command} "
                f"({command_name(command)}) in frame {frame} has no position, its params 5 and "
                f"6 are integers")
        if not _INT32[0] <= v <= _INT32[1]:
            raise MissionFileError(f"{where}: {name} = {v!r} outside int32")
        out.append(int(v))
    return out[0], out[1]


def _decode_xy(item: Any) -> tuple[float, float]:
    """x, y as a file holds them: degrees of a positioned item, else the integer params."""
    if positioned(item.frame, item.command):
        return item.x / 1e7, item.y / 1e7
    return float(item.x), float(item.y)


def _check_float(v: float, where: str, name: str, nan: bool = False) -> float:
    """``v`` when finite (or NaN, with ``nan``) and within float32.

    :raises MissionFileError: inf, NaN (without ``nan``), beyond float32."""
    if not math.isfinite(v) and not (nan and math.isnan(v)):
        raise MissionFileError(f"{where}: {name} is {v!r}: not finite")
    if abs(v) > _FLOAT32_MAX:
        raise MissionFileError(f"{where}: {name} = {v!r} overflows float32")
    return v


# --- QGC WPL 110 --------------------------------------------------------------------------------

_WPL_FIELDS = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4",
               "x (latitude)", "y (longitude)", "z (altitude)", "autocontinue")
_INT_RE = re.compile(r"[+-]?\d+")
_FLOAT_RE = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE_RE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_NAN_RE = re.compile(r"[+-]?nan", re.IGNORECASE)
#: the field indices of params 1-4, where NaN ("unused / default") is read
_WPL_PARAMS = range(4, 8)
#: (field index, lowest, highest) of the integer fields
_WPL_INTS = ((0, 0, 65535), (1, 0, 1), (2, 0, 255), (3, 0, 65535), (11, 0, 1))


def _wpl_int(tok: str, where: str, i: int, lo: int, hi: int) -> int:
    if not _INT_RE.fullmatch(tok):
        raise MissionFileError(f"{where}: {_WPL_FIELDS[i]} {_show(tok)} is not an integer")
    v = int(tok)
    if not lo <= v <= hi:
        raise MissionFileError(f"{where}: {_WPL_FIELDS[i]} {v} outside [{lo}, {hi}]")
    return v


def _wpl_float(tok: str, where: str, i: int) -> float:
    if i in _WPL_PARAMS and _NAN_RE.fullmatch(tok):
        return math.nan                 # MAVLink's "unused / default" (MAVWPLoader: float())
    if _NONFINITE_RE.fullmatch(tok):
        raise MissionFileError(f"{where}: {_WPL_FIELDS[i]} is {tok}: not finite")
    if not _FLOAT_RE.fullmatch(tok):
        raise MissionFileError(f"{where}: {_WPL_FIELDS[i]} {_show(tok)} is not a number")
    return _check_float(float(tok), where, _WPL_FIELDS[i])


def read_wpl(text: str | bytes) -> list[Item]:
    """The items of a QGC WPL 110 file (module docstring: the format, x / y).

    :param text: the file's text, or its bytes (UTF-8).
    :returns: the items, seq 0 .. n-1 (item 0: home), mission_type 0.
    :raises MissionFileError: one line naming the line: bytes not UTF-8, an empty file, a
        header other than ``QGC WPL 110``, no items, a line of other than 12 fields, a field
        that is not a number (an integer for seq, current, frame, command, autocontinue), inf,
        NaN other than in params 1-4, a value out of its range (module docstring), seq not counting from 0, more than
        :data:`MAX_ITEMS` items.
    """
    text = _decode(text)
    lines = re.split(r"\r\n|\r|\n", text)
    if not text.strip():
        raise MissionFileError(f"line 1: empty file (expected the header {WPL_HEADER!r})")
    header = lines[0].strip()
    if header != WPL_HEADER:
        m = re.fullmatch(r"QGC WPL (?:PB )?(\S+)", header)
        if m:
            raise MissionFileError(f"line 1: unsupported format {_show(header)}: only "
                                   f"{WPL_HEADER!r} (home at seq 0) is read")
        raise MissionFileError(f"line 1: not a QGC WPL file: header {_show(header)}, expected "
                               f"{WPL_HEADER!r}")
    items: list[Item] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        where = f"line {lineno}"
        if len(items) == MAX_ITEMS:
            raise MissionFileError(f"{where}: more than {MAX_ITEMS} mission items (the most a "
                                   f"mission holds)")
        a = s.split()
        if len(a) != 12:
            raise MissionFileError(f"{where}: {len(a)} fields, expected 12 (seq current frame "
                                   f"command p1 p2 p3 p4 x y z autocontinue)")
        ints = {i: _wpl_int(a[i], where, i, lo, hi) for i, lo, hi in _WPL_INTS}
        fl = {i: _wpl_float(a[i], where, i) for i in range(4, 11)}
        seq, frame, command = ints[0], ints[2], ints[3]
        if seq != len(items):
            raise MissionFileError(f"{where}: seq {seq} out of order (expected {len(items)})")
        if seq == 0 and command == 0:
            command = MAV_CMD_NAV_WAYPOINT      # Mission Planner's home, as MAVWPLoader reads it
        x, y = _encode_xy(frame, command, fl[8], fl[9], where)
        items.append(Item(seq, frame, command, ints[1], ints[11], fl[4], fl[5], fl[6], fl[7],
                          x, y, fl[10], MAV_MISSION_TYPE_MISSION))
    if not items:
        raise MissionFileError(f"line 1: {WPL_HEADER!r} but no mission items")
    return items


def _check_item(it: Any, index: int) -> None:
    """:raises MissionFileError: ``it`` is not an item :func:`read_wpl` would give at
    ``index``."""
    where = f"item {index}"
    try:
        fields = {f: getattr(it, f) for f in Item._fields}
    except AttributeError as exc:
        raise MissionFileError(f"{where}: not a mission item ({exc})") from None
    for f, lo, hi in (("seq", index, index), ("current", 0, 1), ("frame", 0, 255),
                      ("command", 0, 65535), ("autocontinue", 0, 1),
                      ("mission_type", MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_MISSION),
                      ("x", *_INT32), ("y", *_INT32)):
        v = fields[f]
        if not isinstance(v, numbers.Integral):
            raise MissionFileError(f"{where}: {f} = {v!r} is not an integer")
        if not lo <= v <= hi:
            want = f"{lo}" if lo == hi else f"in [{lo}, {hi}]"
            raise MissionFileError(f"{where}: {f} = {v} (expected {want})")
    for f in ("param1", "param2", "param3", "param4", "z"):
        v = fields[f]
        if not isinstance(v, numbers.Real):
            raise MissionFileError(f"{where}: {f} = {v!r} is not a number")
        _check_float(float(v), where, f, nan=f != "z")
    _encode_xy(it.frame, it.command, *_decode_xy(it), where)


def write_wpl(items: Iterable[Item]) -> str:
    """The QGC WPL 110 text of ``items``, exactly as MAVWPLoader.save writes it (``%f``; a NaN
    param 1-4 is ``nan``).

    :param items: mission items (any objects with :class:`Item`'s fields), seq 0 .. n-1.
    :returns: the file's text (``\\n`` line ends), which :func:`read_wpl` and MAVProxy's
        ``wp load`` read back.
    :raises MissionFileError: no items, more than :data:`MAX_ITEMS`, or an item :func:`read_wpl`
        would refuse (seq not its index, a value out of range, inf, NaN in x / y / z,
        mission_type not 0).
    """
    items = list(items)
    if not items:
        raise MissionFileError("no mission items to write")
    if len(items) > MAX_ITEMS:
        raise MissionFileError(f"{len(items)} mission items: more than {MAX_ITEMS} (the most a "
                               f"mission holds)")
    out = [WPL_HEADER + "\n"]
    for i, it in enumerate(items):
        _check_item(it, i)
        x, y = _decode_xy(it)
        out.append(f"{it.seq:d}\t{it.current:d}\t{it.frame:d}\t{it.command:d}\t"
                   f"{it.param1:f}\t{it.param2:f}\t{it.param3:f}\t{it.param4:f}\t"
                   f"{x:f}\t{y:f}\t{it.z:f}\t{it.autocontinue:d}\n")
    return "".join(out)


# --- QGroundControl .plan -----------------------------------------------------------------------

def _jtype(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    return {str: "a string", list: "an array", dict: "an object"}.get(type(v), "a number")


def _need(obj: dict, key: str, path: str) -> Any:
    if key not in obj:
        raise MissionFileError(f"{path}: missing {key!r}")
    return obj[key]


def _jnum(v: Any, path: str, null: float | None = None, what: str = "a number") -> float:
    """A JSON number as float; ``null`` stands for JSON null (None: null refused)."""
    if v is None:
        if null is None:
            raise MissionFileError(f"{path}: null where {what} is needed")
        return null
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionFileError(f"{path}: {_jtype(v)} where {what} is needed")
    try:
        f = float(v)
    except OverflowError:
        raise MissionFileError(f"{path}: a {len(str(abs(v)))}-digit integer overflows "
                               f"float32") from None
    return _check_float(f, path, "value")


def _jint(v: Any, path: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionFileError(f"{path}: {_jtype(v)} where an integer is needed")
    if isinstance(v, float) and (not math.isfinite(v) or v != math.floor(v)):
        raise MissionFileError(f"{path}: {v!r} is not an integer")
    if not lo <= v <= hi:
        raise MissionFileError(f"{path}: {int(v)} outside [{lo}, {hi}]")
    return int(v)


class _Raw(NamedTuple):
    """A plan's SimpleItem before numbering."""

    path: str
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    do_jump_id: int | None
    top_level: bool


def _plan_simple(obj: Any, path: str, top_level: bool) -> _Raw:
    """One SimpleItem (module docstring: null params).

    :raises MissionFileError: not an object, not a SimpleItem, a field missing or of the wrong
        type, a null position of a positioned item, a value out of range."""
    if not isinstance(obj, dict):
        raise MissionFileError(f"{path}: {_jtype(obj)} where a mission item object is needed")
    kind = _need(obj, "type", path)
    if kind != "SimpleItem":
        raise MissionFileError(f"{path}.type: {_show(str(kind))} where 'SimpleItem' is needed")
    frame = _jint(_need(obj, "frame", path), f"{path}.frame", 0, 255)
    command = _jint(_need(obj, "command", path), f"{path}.command", 0, 65535)
    auto = _need(obj, "autoContinue", path)
    if not isinstance(auto, bool):
        raise MissionFileError(f"{path}.autoContinue: {_jtype(auto)} where true/false is needed")
    jump_id = None
    if "doJumpId" in obj:
        jump_id = _jint(obj["doJumpId"], f"{path}.doJumpId", -(2**31), 2**31 - 1)
    params = _need(obj, "params", path)
    ppath = [f"{path}.params[{i}]" for i in range(7)]
    if isinstance(params, list) and len(params) == 4 and "coordinate" in obj:
        coord = obj["coordinate"]                       # the older format: 4 params + coordinate
        if not isinstance(coord, list) or len(coord) != 3:
            raise MissionFileError(f"{path}.coordinate: expected [latitude, longitude, altitude]")
        params = [*params, *coord]
        ppath[4:] = [f"{path}.coordinate[{i}]" for i in range(3)]
    if not isinstance(params, list) or len(params) != 7:
        n = len(params) if isinstance(params, list) else _jtype(params)
        raise MissionFileError(f"{path}.params: {n} where 7 values (p1..p4, x, y, z) are needed")
    p = tuple(_jnum(params[i], ppath[i], null=math.nan) for i in range(4))
    located = positioned(frame, command)
    names = ("latitude", "longitude", "altitude") if located else ("x", "y", "z")
    xyz = [_jnum(params[4 + i], ppath[4 + i], null=None if located else 0.0,
                 what=f"a number ({names[i]} of command {command}, {command_name(command)})")
           for i in range(3)]
    x, y = _encode_xy(frame, command, xyz[0], xyz[1], path, f"x ({ppath[4]})", f"y ({ppath[5]})")
    return _Raw(path, frame, command, int(auto), p, x, y, xyz[2], jump_id, top_level)


def _plan_complex(obj: dict, path: str) -> list[_Raw]:
    """The generated SimpleItems of a survey / corridor scan, in order.

    :raises MissionFileError: another complexItemType, no TransectStyleComplexItem.Items."""
    ctype = _need(obj, "complexItemType", path)
    if ctype not in COMPLEX_ITEM_TYPES:
        raise MissionFileError(
            f"{path}.complexItemType: {_show(str(ctype))} is not supported (supported: "
            f"{', '.join(COMPLEX_ITEM_TYPES)}: the types that store their generated items)")
    tpath = f"{path}.TransectStyleComplexItem"
    tsci = obj.get("TransectStyleComplexItem")
    if not isinstance(tsci, dict):
        raise MissionFileError(f"{tpath}: missing (a {ctype} from an older QGroundControl: "
                               f"open and save it in a current one)")
    inner = tsci.get("Items")
    if not isinstance(inner, list) or not inner:
        raise MissionFileError(f"{tpath}.Items: missing or empty (the {ctype}'s generated "
                               f"items: open and save the plan in QGroundControl)")
    return [_plan_simple(sub, f"{tpath}.Items[{j}]", False) for j, sub in enumerate(inner)]


def _reject_constant(name: str) -> float:
    raise MissionFileError(f"non-standard JSON value {name} (QGroundControl writes null for "
                           f"NaN)")


def read_qgc_plan(text: str | bytes, *, max_items: int | None = MAX_ITEMS) -> list[Item]:
    """The items of a QGroundControl ``.plan`` file (module docstring: what is read, nulls).

    :param text: the file's text, or its bytes (UTF-8).
    :param max_items: refuse more items than this, home included (None: any number; for
        dropping the unsupported ones first, :func:`drop_unsupported`).
    :returns: home (item 0, from plannedHomePosition) and the mission's items, seq 0 .. n-1,
        complex items expanded; MAV_CMD_DO_JUMP param1 = the target's seq.
    :raises MissionFileError: one line: bytes not UTF-8, a JSON syntax error (its line and
        column) or NaN / Infinity literal, fileType not "Plan", version not 1, mission version
        not 2, no items, an item type other than SimpleItem / a supported ComplexItem, a field
        missing or not a number, null where a number is needed, a value out of range, a DO_JUMP
        to no item's doJumpId, more than ``max_items`` items.
    """
    text = _decode(text)
    if not text.strip():
        raise MissionFileError("line 1: empty file (expected a QGroundControl plan, JSON)")
    if text.lstrip().startswith("QGC WPL"):
        raise MissionFileError("line 1: a QGC WPL text file, not a QGroundControl plan (JSON): "
                               "read it with read_wpl")
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"line {exc.lineno} column {exc.colno}: JSON syntax error: "
                               f"{exc.msg}") from None
    except MissionFileError as exc:
        m = re.search(r"-?\b(?:NaN|Infinity)\b", text)
        line = text.count("\n", 0, m.start()) + 1 if m else 1
        raise MissionFileError(f"line {line}: {exc}") from None
    except (ValueError, RecursionError) as exc:        # a >4300-digit integer, deep nesting
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MissionFileError(f"JSON not readable: {msg}") from None
    if not isinstance(doc, dict):
        raise MissionFileError(f"top level: {_jtype(doc)} where the plan object is needed")
    ftype = doc.get("fileType", "missing")
    if ftype != "Plan":
        shown = ftype if ftype == "missing" else _show(str(ftype))
        raise MissionFileError(f"fileType: {shown} where 'Plan' is needed (not a "
                               f"QGroundControl plan file)")
    version = doc.get("version", "missing")
    if isinstance(version, bool) or version != 1:
        raise MissionFileError(f"version: {version}: only plan file version 1 is read")
    mission = _need(doc, "mission", "plan")
    if not isinstance(mission, dict):
        raise MissionFileError(f"mission: {_jtype(mission)} where an object is needed")
    mversion = mission.get("version", "missing")
    if isinstance(mversion, bool) or mversion != 2:
        raise MissionFileError(f"mission.version: {mversion}: only mission version 2 is read")

    home = _need(mission, "plannedHomePosition", "mission")
    hpath = "mission.plannedHomePosition"
    if not isinstance(home, list) or len(home) != 3:
        raise MissionFileError(f"{hpath}: expected [latitude, longitude, altitude]")
    hll = [_jnum(home[i], f"{hpath}[{i}]", what=f"a number ({n})")
           for i, n in enumerate(("latitude", "longitude", "altitude"))]
    hx, hy = _encode_xy(MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, hll[0], hll[1], hpath)

    rows = _need(mission, "items", "mission")
    if not isinstance(rows, list) or not rows:
        raise MissionFileError("mission.items: no mission items")
    raws: list[_Raw] = []
    for i, obj in enumerate(rows):
        path = f"mission.items[{i}]"
        if isinstance(obj, dict) and obj.get("type") == "ComplexItem":
            raws += _plan_complex(obj, path)
        elif isinstance(obj, dict) and obj.get("type") not in (None, "SimpleItem"):
            raise MissionFileError(f"{path}.type: {_show(str(obj['type']))} is not an item type "
                                   f"(SimpleItem, ComplexItem)")
        else:
            raws.append(_plan_simple(obj, path, True))
    n = len(raws) + 1
    if max_items is not None and n > max_items:
        raise MissionFileError(f"mission.items: {n} mission items with home: more than "
                               f"{max_items} (the most a mission holds)")

    targets: dict[int, list[int]] = {}
    for seq, r in enumerate(raws, start=1):
        if r.top_level and r.do_jump_id is not None:
            targets.setdefault(r.do_jump_id, []).append(seq)
    items = [Item(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0, hx, hy,
                  hll[2], MAV_MISSION_TYPE_MISSION)]
    for seq, r in enumerate(raws, start=1):
        p1 = r.params[0]
        if r.command == MAV_CMD_DO_JUMP:
            want = p1
            if want != math.floor(want) or len(targets.get(int(want), ())) != 1:
                why = "of no" if not targets.get(int(want)) else "of more than one"
                raise MissionFileError(f"{r.path}.params[0]: DO_JUMP target doJumpId {want:g} "
                                       f"is the doJumpId {why} top-level SimpleItem")
            p1 = float(targets[int(want)][0])
        items.append(Item(seq, r.frame, r.command, 0, r.autocontinue, p1, *r.params[1:], r.x,
                          r.y, r.z, MAV_MISSION_TYPE_MISSION))
    return items


# --- unsupported commands ------------------------------------------------------------------------

def drop_unsupported(items: Sequence[Item],
                     supported_commands: Collection[int]) -> tuple[list[Item], list[str]]:
    """``items`` without those whose command is not in ``supported_commands``, renumbered.

    Item 0 (home) is always kept. A kept MAV_CMD_DO_JUMP is re-aimed at its target's new seq;
    when the target itself is dropped, at the first kept item after it (where the mission would
    have gone on from the dropped one).

    :param items: seq 0 .. n-1 (as the readers give them).
    :param supported_commands: the MAV_CMD values the autopilot executes.
    :returns: (the kept items, seq 0 .. m-1; one line per dropped item or re-aimed jump, saying
        which (old seq), its command and params).
    :raises MissionFileError: items not numbered 0 .. n-1, a kept DO_JUMP whose target is not an
        item or has no kept item at or after it.
    """
    items = list(items)
    for i, it in enumerate(items):
        if it.seq != i:
            raise MissionFileError(f"item {i}: seq {it.seq} (expected {i})")
    supported = frozenset(supported_commands)
    keep = [i for i, it in enumerate(items) if i == 0 or it.command in supported]
    new_seq = {old: new for new, old in enumerate(keep)}
    notes: list[str] = []
    for i, it in enumerate(items):
        if i not in new_seq:
            notes.append(f"seq {i}: dropped command {it.command} ({command_name(it.command)}): "
                         f"not supported (params {it.param1:g}, {it.param2:g}, {it.param3:g}, "
                         f"{it.param4:g})")
    out = []
    for old in keep:
        it = items[old]._replace(seq=new_seq[old])
        if it.command == MAV_CMD_DO_JUMP:
            tgt = it.param1
            if tgt != math.floor(tgt) or not 0 <= tgt < len(items):
                raise MissionFileError(f"seq {old}: DO_JUMP to seq {tgt:g}, which is no item")
            later = [k for k in keep if k >= tgt]
            if not later:
                raise MissionFileError(f"seq {old}: DO_JUMP to seq {tgt:g}, which is dropped "
                                       f"with every item after it")
            if later[0] != tgt:
                notes.append(f"seq {old}: DO_JUMP re-aimed from seq {tgt:g} (dropped) to old "
                             f"seq {later[0]} (now {new_seq[later[0]]})")
            it = it._replace(param1=float(new_seq[later[0]]))
        out.append(it)
    return out, notes
