"""The mission model (issue 25): MAVLink mission items, their validation, and the plan flown from
them (the 3-D path, per-leg vertical modes and speeds, loiters, the end). Pure: no I/O.

Items are MISSION_ITEM_INT's fields (:class:`MissionItem`). The meaning follows ArduSub's:

* **seq 0 is home** (ArduPilot's convention): any MAV_CMD_NAV_WAYPOINT in a global frame; the
  flight ignores it (:func:`check_home`; :attr:`Plan.home_ned` keeps its position for RTL).
* **MAV_CMD_NAV_WAYPOINT** (16): x, y = latitude, longitude [degE7] in every global frame (the
  non-_INT frames 0, 3, 10 included: MISSION_ITEM_INT carries degE7 whatever the frame).
  The frame gives the vertical mode of the leg that ends at it (the item flown to, as
  ArduPilot's):

  - MAV_FRAME_GLOBAL_TERRAIN_ALT(_INT) (10, 11): z = altitude above the seabed [m], within
    SB_ALT_M's bounds in the parameter table ([1, 50] m): mode ``"altitude"``, the vertical
    plane follows the seabed (SB_ENABLE = 1, SB_ALT_M = z);
  - MAV_FRAME_GLOBAL(_INT) (0, 5), MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) (3, 6): z = altitude
    relative to the surface [m], negative below it (ArduSub's: home is at the surface, so the
    AMSL and relative frames are the same datum): z <= 0, depth = -z <= MAX_DEPTH_M (a
    REMUS 100's rating): mode ``"depth"``.

  param1 (hold time) must be 0: a torpedo cannot hold position (use NAV_LOITER_TIME, which
  says what it does); param2 (acceptance radius [m]) >= 0, 0 = the caller's default; param3
  (pass radius: the fillet of radius ``turn_radius_m`` replaces it) and param4 (yaw: a
  torpedo flies its course; MAVLink's NaN = unchanged) are ignored.
* **MAV_CMD_DO_CHANGE_SPEED** (178): param1 speed type 0 (SPEED_TYPE_AIRSPEED: speed through
  the water, what the propeller sets) or 1 (SPEED_TYPE_GROUNDSPEED: speed over ground, as the
  DVL measures it); param2 speed [m/s] in (0, MAX_SPEED_M_S] (REMUS 100 cruise about
  1.5 m/s), or MAVLink's -1 (no change, its type ignored) / -2 (back to the default speed,
  through the water); params 3-7 ignored.
  Frames: MAV_FRAME_MISSION (2) or a global one. It applies from the next leg on (ArduPilot
  runs a DO item once the navigation item before it is done).
* **MAV_CMD_NAV_LOITER_TIME** (19): param1 seconds in [0, MAX_LOITER_S]; the vehicle holds the
  depth (or altitude) in force for that long. A torpedo cannot stop: it flies N = ceil(param1 v
  / (2 pi R)) full circles of the fillets' radius R (v: the speed in force, the default before
  any DO_CHANGE_SPEED) once it has passed the loiter's position, then the mission goes on
  (:class:`autopilot.path_waypoints.WaypointPath`'s loops). Its position: x = y = 0
  (ArduPilot's "here"): at the navigation item before it (its waypoint); otherwise the loiter's
  own position, flown to as a waypoint first (on the vertical mode in force: z is ignored).
  params 2-4 ignored. As ArduPilot's: the loiter item is current during its circles and
  reached when they end (:attr:`Plan.marks`).
* **MAV_CMD_NAV_RETURN_TO_LAUNCH** (20): surface and return to home (``"rtl"``; the return is
  the executive's, :attr:`Plan.home_ned`). Frames: 2 or a global one.
* **MAV_CMD_NAV_LAND** (21): surface (``"land"``), where the mission's last navigation item left
  the vehicle when x = y = 0, else at its own position (flown to first, as ArduSub's surface).
* A mission's last item is NAV_LAND or RTL: that is its end; otherwise ``"end"``: the vehicle
  holds the last leg's depth (or altitude) and course beyond the last waypoint (the path goes on
  straight) until the executive decides.

Anything else is MAV_MISSION_UNSUPPORTED. ``current`` and ``autocontinue`` are ignored (as
ArduPilot's missions do). :func:`build_plan` turns a checked list into a :class:`Plan`; resumed
at an item (``resume_seq``) from the vehicle's position (``start_ned``), the path's first vertex
is the vehicle's position, not an item (its seq is :data:`START_SEQ`, never reported).
"""

from __future__ import annotations

import bisect
import math
import numbers
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from .params import PARAM_TABLE
from .path3d import DEFAULT_DEPTH_M, Path3DError
from .path_waypoints import MAX_COORD_M, MIN_LEG_M, WaypointError, WaypointPath

__all__ = ["MissionItem", "MissionError", "Leg", "Loiter", "Plan", "check_item", "check_home",
           "check_mission", "build_plan", "item_from_message", "MAX_ITEMS", "MAX_DEPTH_M",
           "MAX_SPEED_M_S", "MAX_LOITER_S", "ALT_MIN_M", "ALT_MAX_M", "TERRAIN_FRAMES",
           "SURFACE_FRAMES", "GLOBAL_FRAMES", "COMMAND_FRAMES", "SUPPORTED_COMMANDS",
           "START_SEQ", "loiter_laps"]

# --- MAVLink numbers (common.xml; pure core: no pymavlink here, tests/house/test_purity.py) ---
# The values are fixed by MAVLink's common.xml; tests/core/test_mission.py checks each against
# pymavlink's dialects.v20.common of the same name.

# MAV_MISSION_RESULT
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_UNSUPPORTED_FRAME = 2
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID = 5
MAV_MISSION_INVALID_PARAM1 = 6
MAV_MISSION_INVALID_PARAM2 = 7
MAV_MISSION_INVALID_PARAM5_X = 10
MAV_MISSION_INVALID_PARAM6_Y = 11
MAV_MISSION_INVALID_PARAM7 = 12
MAV_MISSION_INVALID_SEQUENCE = 13
# MAV_MISSION_TYPE
MAV_MISSION_TYPE_MISSION = 0
# MAV_CMD
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_CHANGE_SPEED = 178
# MAV_FRAME
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_LOCAL_ENU = 4
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
MAV_FRAME_LOCAL_FLU = 21
# SPEED_TYPE (DO_CHANGE_SPEED's param1)
SPEED_TYPE_AIRSPEED = 0
SPEED_TYPE_GROUNDSPEED = 1

#: MAVLink names of the MAV_MISSION_RESULT values returned here (for messages)
_RESULT_NAMES: dict[int, str] = {
    MAV_MISSION_ACCEPTED: "MAV_MISSION_ACCEPTED",
    MAV_MISSION_UNSUPPORTED_FRAME: "MAV_MISSION_UNSUPPORTED_FRAME",
    MAV_MISSION_UNSUPPORTED: "MAV_MISSION_UNSUPPORTED",
    MAV_MISSION_NO_SPACE: "MAV_MISSION_NO_SPACE",
    MAV_MISSION_INVALID: "MAV_MISSION_INVALID",
    MAV_MISSION_INVALID_PARAM1: "MAV_MISSION_INVALID_PARAM1",
    MAV_MISSION_INVALID_PARAM2: "MAV_MISSION_INVALID_PARAM2",
    MAV_MISSION_INVALID_PARAM5_X: "MAV_MISSION_INVALID_PARAM5_X",
    MAV_MISSION_INVALID_PARAM6_Y: "MAV_MISSION_INVALID_PARAM6_Y",
    MAV_MISSION_INVALID_PARAM7: "MAV_MISSION_INVALID_PARAM7",
    MAV_MISSION_INVALID_SEQUENCE: "MAV_MISSION_INVALID_SEQUENCE",
}
#: MAVLink names of the supported commands (for messages; any other: "command N")
_COMMAND_NAMES: dict[int, str] = {
    MAV_CMD_NAV_WAYPOINT: "MAV_CMD_NAV_WAYPOINT",
    MAV_CMD_NAV_LOITER_TIME: "MAV_CMD_NAV_LOITER_TIME",
    MAV_CMD_NAV_RETURN_TO_LAUNCH: "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    MAV_CMD_NAV_LAND: "MAV_CMD_NAV_LAND",
    MAV_CMD_DO_CHANGE_SPEED: "MAV_CMD_DO_CHANGE_SPEED",
}
#: MAVLink names of the MAV_FRAME values (the reserved 13-19 and unknown ones: "frame N")
_FRAME_NAMES: dict[int, str] = {
    MAV_FRAME_GLOBAL: "MAV_FRAME_GLOBAL",
    MAV_FRAME_LOCAL_NED: "MAV_FRAME_LOCAL_NED",
    MAV_FRAME_MISSION: "MAV_FRAME_MISSION",
    MAV_FRAME_GLOBAL_RELATIVE_ALT: "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    MAV_FRAME_LOCAL_ENU: "MAV_FRAME_LOCAL_ENU",
    MAV_FRAME_GLOBAL_INT: "MAV_FRAME_GLOBAL_INT",
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT",
    MAV_FRAME_LOCAL_OFFSET_NED: "MAV_FRAME_LOCAL_OFFSET_NED",
    MAV_FRAME_BODY_NED: "MAV_FRAME_BODY_NED",
    MAV_FRAME_BODY_OFFSET_NED: "MAV_FRAME_BODY_OFFSET_NED",
    MAV_FRAME_GLOBAL_TERRAIN_ALT: "MAV_FRAME_GLOBAL_TERRAIN_ALT",
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "MAV_FRAME_GLOBAL_TERRAIN_ALT_INT",
    MAV_FRAME_BODY_FRD: "MAV_FRAME_BODY_FRD",
    MAV_FRAME_LOCAL_FRD: "MAV_FRAME_LOCAL_FRD",
    MAV_FRAME_LOCAL_FLU: "MAV_FRAME_LOCAL_FLU",
}

#: Most items a mission may hold (home included); more: MAV_MISSION_NO_SPACE.
MAX_ITEMS: int = 100
#: Deepest waypoint [m] (a REMUS 100 is rated to 100 m).
MAX_DEPTH_M: float = 100.0
#: Fastest DO_CHANGE_SPEED [m/s] (REMUS 100: cruise about 1.5 m/s, about 2.5 m/s at most).
MAX_SPEED_M_S: float = 2.5
#: Longest NAV_LOITER_TIME [s].
MAX_LOITER_S: float = 3600.0
#: A terrain-frame waypoint's altitude bounds [m]: SB_ALT_M's in the parameter table.
ALT_MIN_M: float = PARAM_TABLE["SB_ALT_M"].min
ALT_MAX_M: float = PARAM_TABLE["SB_ALT_M"].max

#: The seq of a plan's start vertex (the vehicle's position when a flight resumes): no item.
START_SEQ: int = -1
#: How far behind a resumed item a start vertex goes when the vehicle is on the item and the
#: item is the last vertex (a path needs two) [m]: along the leg into the item, else north.
_START_BACK_M: float = 1.0

#: Frames whose z is the altitude above the seabed.
TERRAIN_FRAMES = frozenset((MAV_FRAME_GLOBAL_TERRAIN_ALT, MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
#: Frames whose z is the altitude relative to the surface (negative below it).
SURFACE_FRAMES = frozenset((MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT,
                            MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
GLOBAL_FRAMES = TERRAIN_FRAMES | SURFACE_FRAMES
#: The frames each supported command may use.
COMMAND_FRAMES: dict[int, frozenset[int]] = {
    MAV_CMD_NAV_WAYPOINT: GLOBAL_FRAMES,
    MAV_CMD_NAV_LOITER_TIME: GLOBAL_FRAMES,
    MAV_CMD_NAV_LAND: GLOBAL_FRAMES,
    MAV_CMD_NAV_RETURN_TO_LAUNCH: GLOBAL_FRAMES | {MAV_FRAME_MISSION},
    MAV_CMD_DO_CHANGE_SPEED: GLOBAL_FRAMES | {MAV_FRAME_MISSION},
}
#: The MAV_CMD values :func:`check_item` accepts (:data:`COMMAND_FRAMES`' keys), ascending.
SUPPORTED_COMMANDS: tuple[int, ...] = tuple(sorted(COMMAND_FRAMES))

_OK = MAV_MISSION_ACCEPTED
_WP = MAV_CMD_NAV_WAYPOINT
_LOITER = MAV_CMD_NAV_LOITER_TIME
_LAND = MAV_CMD_NAV_LAND
_RTL = MAV_CMD_NAV_RETURN_TO_LAUNCH
_SPEED = MAV_CMD_DO_CHANGE_SPEED
_TERMINAL = {_LAND: "land", _RTL: "rtl"}
_SPEED_TYPES = (SPEED_TYPE_AIRSPEED, SPEED_TYPE_GROUNDSPEED)
_SPEED_NO_CHANGE = -1.0
_SPEED_DEFAULT = -2.0
_LAT_MAX = 900_000_000
_LON_MAX = 1_800_000_000


class MissionError(ValueError):
    """A mission that cannot be built into a plan (one line, naming the item seq).
    ``short_leg``: the path's leg too short for its fillets at the radius tried (a smaller
    radius may fit it: :class:`autopilot.path_waypoints.WaypointError`), None otherwise."""

    def __init__(self, message: str, short_leg: int | None = None) -> None:
        super().__init__(message)
        self.short_leg = short_leg


class MissionItem(NamedTuple):
    """One mission item: MISSION_ITEM_INT's fields (less the target ids). x, y: latitude,
    longitude [degE7] in the global frames; z [m] (module doc); params as the command defines."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int


def item_from_message(m: object) -> MissionItem:
    """The item of a MISSION_ITEM_INT message (or any object with its fields; mission_type 0
    when absent, as MAVLink 1's)."""
    return MissionItem(m.seq, m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2,
                       m.param3, m.param4, m.x, m.y, m.z, getattr(m, "mission_type", 0))


def _real(v: object) -> bool:
    """v is a finite real number (not a bool)."""
    return (not isinstance(v, bool) and isinstance(v, numbers.Real)
            and math.isfinite(float(v)))


def _int(v: object) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Integral)


def _command_name(cmd: object) -> str:
    """"command N (its MAVLink name)" for a supported command, else "command N"."""
    name = _COMMAND_NAMES.get(cmd) if _int(cmd) else None
    return f"command {cmd!r}" + (f" ({name})" if name is not None else "")


def _frame_name(frame: object) -> str:
    name = _FRAME_NAMES.get(frame) if _int(frame) else None
    return f"frame {frame!r}" + (f" ({name})" if name is not None else "")


def _check_position(it: MissionItem) -> tuple[int, str]:
    """x, y: a finite latitude / longitude [degE7] within [-90e7, 90e7] / [-180e7, 180e7]."""
    if not _real(it.x) or abs(it.x) > _LAT_MAX:
        return (MAV_MISSION_INVALID_PARAM5_X,
                f"latitude x = {it.x!r} degE7 is not a number in [-90e7, 90e7]")
    if not _real(it.y) or abs(it.y) > _LON_MAX:
        return (MAV_MISSION_INVALID_PARAM6_Y,
                f"longitude y = {it.y!r} degE7 is not a number in [-180e7, 180e7]")
    return (_OK, "")


def _located(it: MissionItem) -> bool:
    """A LOITER_TIME / LAND with a position of its own (x = y = 0: "here", ArduPilot's)."""
    return not (it.x == 0 and it.y == 0)


def _check_waypoint(it: MissionItem) -> tuple[int, str]:
    if not _real(it.param1) or it.param1 != 0:
        return (MAV_MISSION_INVALID_PARAM1,
                f"NAV_WAYPOINT hold time param1 = {it.param1!r} s: must be 0 (a torpedo cannot "
                "hold position; use NAV_LOITER_TIME)")
    if not _real(it.param2) or it.param2 < 0:
        return (MAV_MISSION_INVALID_PARAM2,
                f"NAV_WAYPOINT acceptance radius param2 = {it.param2!r} m: must be >= 0")
    r = _check_position(it)
    if r[0] != _OK:
        return r
    z = it.z
    if it.frame in TERRAIN_FRAMES:
        if not _real(z) or not ALT_MIN_M <= z <= ALT_MAX_M:
            return (MAV_MISSION_INVALID_PARAM7,
                    f"altitude above the seabed z = {z!r} m is not in [{ALT_MIN_M:g}, "
                    f"{ALT_MAX_M:g}] (SB_ALT_M's bounds)")
    elif not _real(z) or not -MAX_DEPTH_M <= z <= 0.0:
        return (MAV_MISSION_INVALID_PARAM7,
                f"altitude z = {z!r} m relative to the surface is not in [-{MAX_DEPTH_M:g}, 0] "
                f"(below the surface: negative; at most {MAX_DEPTH_M:g} m deep)")
    return (_OK, "")


def _check_speed(it: MissionItem) -> tuple[int, str]:
    if not _real(it.param1) or it.param1 not in _SPEED_TYPES:
        return (MAV_MISSION_INVALID_PARAM1,
                f"DO_CHANGE_SPEED speed type param1 = {it.param1!r}: 0 (through the water) or 1 "
                "(over ground)")
    v = it.param2
    if not _real(v) or not (0.0 < v <= MAX_SPEED_M_S or v in (_SPEED_NO_CHANGE, _SPEED_DEFAULT)):
        return (MAV_MISSION_INVALID_PARAM2,
                f"DO_CHANGE_SPEED speed param2 = {v!r} m/s is not in (0, {MAX_SPEED_M_S:g}] "
                "(or -1: no change, -2: the default)")
    return (_OK, "")


def _check_loiter(it: MissionItem) -> tuple[int, str]:
    if not _real(it.param1) or not 0.0 <= it.param1 <= MAX_LOITER_S:
        return (MAV_MISSION_INVALID_PARAM1,
                f"NAV_LOITER_TIME param1 = {it.param1!r} s is not in [0, {MAX_LOITER_S:g}]")
    return _check_position(it) if _located(it) else (_OK, "")


def _check_land(it: MissionItem) -> tuple[int, str]:
    return _check_position(it) if _located(it) else (_OK, "")


_CHECKS: dict[int, Callable[[MissionItem], tuple[int, str]]] = {
    _WP: _check_waypoint, _SPEED: _check_speed, _LOITER: _check_loiter, _LAND: _check_land,
    _RTL: lambda it: (_OK, ""),
}


def _held_item(item) -> tuple[MissionItem | None, tuple[int, str]]:
    """(the item as a MissionItem, ()) when it is one of the mission type held, else (None, its
    refusal: MAV_MISSION_INVALID and the reason)."""
    try:
        it = MissionItem(*item)
    except TypeError:
        return None, (MAV_MISSION_INVALID, f"{item!r} is not a mission item of 13 fields")
    if it.mission_type != MAV_MISSION_TYPE_MISSION:
        return None, (MAV_MISSION_INVALID, f"mission_type {it.mission_type!r}: only "
                      "MAV_MISSION_TYPE_MISSION (0) is held")
    return it, (MAV_MISSION_ACCEPTED, "")


def check_item(item: MissionItem) -> tuple[int, str]:
    """Check one mission item (not home: :func:`check_home`) against the module doc's meaning.

    Returns:
        (MAV_MISSION_RESULT value, one-line reason); (MAV_MISSION_ACCEPTED, "") when fine. In
        this order: a mission_type other than MAV_MISSION_TYPE_MISSION: MAV_MISSION_INVALID; a
        command not supported: MAV_MISSION_UNSUPPORTED (its number: "command N"); a
        frame the command may not use (:data:`COMMAND_FRAMES`): MAV_MISSION_UNSUPPORTED_FRAME;
        a parameter the command uses that is not finite or out of range:
        MAV_MISSION_INVALID_PARAM1 / PARAM2 / PARAM5_X / PARAM6_Y / PARAM7.
    """
    it, why = _held_item(item)
    if it is None:
        return why
    frames = COMMAND_FRAMES.get(it.command) if _int(it.command) else None
    if frames is None:
        return (MAV_MISSION_UNSUPPORTED, f"{_command_name(it.command)} is not supported")
    if not _int(it.frame) or it.frame not in frames:
        return (MAV_MISSION_UNSUPPORTED_FRAME,
                f"{_frame_name(it.frame)} is not allowed for {_command_name(it.command)}")
    return _CHECKS[it.command](it)


def check_home(item: MissionItem) -> tuple[int, str]:
    """Check item 0, home: a NAV_WAYPOINT in a global frame with a valid latitude / longitude
    (its z and params are not used). Returns as :func:`check_item`: MAV_MISSION_INVALID (not a
    mission item, a mission_type other than MISSION, or not a NAV_WAYPOINT),
    MAV_MISSION_UNSUPPORTED_FRAME, MAV_MISSION_INVALID_PARAM5_X / PARAM6_Y."""
    it, why = _held_item(item)
    if it is None:
        return why
    if it.command != _WP:
        return (MAV_MISSION_INVALID,
                f"home (seq 0) is {_command_name(it.command)}: it must be a NAV_WAYPOINT")
    if not _int(it.frame) or it.frame not in GLOBAL_FRAMES:
        return (MAV_MISSION_UNSUPPORTED_FRAME,
                f"home (seq 0): {_frame_name(it.frame)} is not a global frame")
    return _check_position(it)


def check_mission(items: Iterable[MissionItem]) -> tuple[int, str, int]:
    """Check a whole mission: (MAV_MISSION_RESULT value, one-line reason, index of the first
    bad item or -1); (MAV_MISSION_ACCEPTED, "", -1) when fine.

    The rules, in order: not empty (MAV_MISSION_INVALID); at most MAX_ITEMS items
    (MAV_MISSION_NO_SPACE, index MAX_ITEMS: the first that does not fit); per item in order:
    its seq is its index, 0..n-1, no duplicate (MAV_MISSION_INVALID_SEQUENCE), item 0 passes
    :func:`check_home`, every other :func:`check_item`, and none follows a NAV_LAND or
    NAV_RETURN_TO_LAUNCH (it would never be flown: MAV_MISSION_INVALID); at least one
    NAV_WAYPOINT after home (MAV_MISSION_INVALID, index -1).
    """
    try:
        its = list(items)
    except TypeError:
        return (MAV_MISSION_INVALID, f"{items!r} is not a list of items", -1)
    n = len(its)
    if n == 0:
        return (MAV_MISSION_INVALID, "empty mission: not even home (seq 0)", -1)
    if n > MAX_ITEMS:
        return (MAV_MISSION_NO_SPACE, f"{n} items: at most {MAX_ITEMS} (home included)",
                MAX_ITEMS)
    seen: set[int] = set()
    terminal = -1
    waypoints = 0
    for i, it in enumerate(its):
        seq = getattr(it, "seq", None)
        if not _int(seq):
            return (MAV_MISSION_INVALID_SEQUENCE, f"item {i}: seq {seq!r} is not an integer", i)
        if seq in seen:
            return (MAV_MISSION_INVALID_SEQUENCE, f"item {i}: seq {seq} is a duplicate", i)
        if seq != i:
            return (MAV_MISSION_INVALID_SEQUENCE, f"item {i}: seq {seq}, expected {i}", i)
        seen.add(seq)
        r, why = check_home(it) if i == 0 else check_item(it)
        if r != _OK:
            return (r, f"item {i}: {why}", i)
        if terminal >= 0:
            return (MAV_MISSION_INVALID, f"item {i} follows the mission's end (item "
                    f"{terminal}, {_command_name(its[terminal].command)}): never flown", i)
        if i > 0 and it.command in _TERMINAL:
            terminal = i
        if i > 0 and it.command == _WP:
            waypoints += 1
    if waypoints == 0:
        return (MAV_MISSION_INVALID, "no NAV_WAYPOINT after home (seq 0)", -1)
    return (_OK, "", -1)


class Leg(NamedTuple):
    """One leg of a plan: flown to the item ``seq`` over the arc lengths [s0, s1) [m]. s0 is
    ``path.leg_starts`` of its start vertex: s_wp there, or the end of the loops there (a
    NAV_LOITER_TIME's circles are flown on the leg that led to them, in its vertical mode);
    s1 is the next leg's s0 (the last leg's: the path's length).

    ``mode``: "altitude" (``value_m`` above the seabed: SB_ENABLE = 1, SB_ALT_M = value_m) or
    "depth" (``value_m`` deep: the path's depth profile); ``speed_m_s`` [m/s] of
    ``speed_type`` (0: through the water, 1: over ground)."""

    seq: int
    mode: str
    value_m: float
    speed_m_s: float
    speed_type: int
    s0: float
    s1: float


class Loiter(NamedTuple):
    """A NAV_LOITER_TIME: item ``seq``, held for ``duration_s`` [s] by ``laps`` full circles
    (:func:`loiter_laps`) flown from the arc length ``s`` [m] (where the path leaves its vertex)
    over ``length_m`` [m] (laps 2 pi R): it ends at s + length_m, where it began."""

    seq: int
    s: float
    duration_s: float
    laps: int = 0
    length_m: float = 0.0


def loiter_laps(duration_s: float, speed_m_s: float, radius_m: float) -> int:
    """The full circles of radius ``radius_m`` [m] that last at least ``duration_s`` [s] at
    ``speed_m_s`` [m/s]: ceil(duration v / (2 pi R)) (0 for a duration of 0; a rounding of
    1e-9 circle is not a circle more)."""
    return max(0, math.ceil(duration_s * speed_m_s / (2.0 * math.pi * radius_m) - 1e-9))


@dataclass(frozen=True)
class Plan:
    """What a mission flies (see :func:`build_plan`).

    ``path``: the :class:`WaypointPath` through the mission's positions after home (its
    vertices: every NAV_WAYPOINT, and a NAV_LOITER_TIME / NAV_LAND with a position of its own;
    resumed from the vehicle's position: that first, seq :data:`START_SEQ`, not an item);
    ``seqs``, ``positions`` [(n, e) m], ``acceptance_m`` (param2, 0: the caller's default):
    per vertex. ``home_ned`` [m]: home's position (for RTL). ``approach``: the run-up to the
    first vertex (s < s_wp[0] = 0; the vehicle's start is not a waypoint); ``legs``: per leg k
    (vertex k to k + 1); ``loiters``; ``terminal``: "land", "rtl" or "end", and
    ``terminal_seq``: its item (for "end": the last item flown, the last vertex's or a loiter's
    there). ``marks``: ((s [m], seq), ...) in flight order, one per item flown (the start vertex
    has none): item seq is current until the virtual target passes s, and reached then; a
    vertex's s is its s_wp, a loiter's the end of its circles (ArduPilot: the loiter item is
    current while it waits, and reached when the wait ends). Derived when not given.
    """

    path: WaypointPath
    home_ned: tuple[float, float]
    seqs: tuple[int, ...]
    positions: tuple[tuple[float, float], ...]
    acceptance_m: tuple[float, ...]
    approach: Leg
    legs: tuple[Leg, ...]
    loiters: tuple[Loiter, ...]
    terminal: str
    terminal_seq: int
    marks: tuple[tuple[float, int], ...] = ()
    #: an RTL flown back home: the arc length [m] where the return starts (the dive's end);
    #: inf: no return on the path (the vehicle surfaces where the mission ends)
    return_s: float = math.inf
    _mark_s: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.marks:
            object.__setattr__(self, "marks", _marks(self.seqs, self.path.s_wp, self.loiters))
        object.__setattr__(self, "_mark_s", tuple(m[0] for m in self.marks))

    @staticmethod
    def _finite(s: float) -> float:
        if not math.isfinite(s):
            raise ValueError(f"arc length s = {s!r} is not finite")
        return s

    def item_at(self, s: float) -> int:
        """The seq of the item current at the arc length s [m]: the first of :attr:`marks`
        whose s is not yet passed (s <= its s; a loiter during its circles), ``terminal_seq``
        beyond the last; never the start vertex. Raises ValueError: s not finite."""
        j = bisect.bisect_left(self._mark_s, self._finite(s))
        return self.marks[j][1] if j < len(self.marks) else self.terminal_seq

    def leg_at(self, s: float) -> Leg:
        """The leg being flown at s [m] (s0 < s <= s1, the leg of the item flown to):
        ``approach`` up to the first leg's s0, the last leg beyond the end. Raises ValueError:
        s not finite."""
        j = bisect.bisect_left(self.path.leg_starts, self._finite(s))
        if j == 0:
            return self.approach
        return self.legs[min(j, len(self.legs)) - 1]

    def reached(self, s_prev: float, s_new: float) -> list[int]:
        """The seqs of the items reached from s_prev to s_new [m] (a mark's s with s_prev <= s
        < s_new: consecutive calls never report one twice), in order; [] when s does not
        advance; never the start vertex. For MISSION_ITEM_REACHED (the acceptance radius is
        the caller's: :meth:`within_radius`). Raises ValueError: s not finite."""
        a = bisect.bisect_left(self._mark_s, self._finite(s_prev))
        b = bisect.bisect_left(self._mark_s, self._finite(s_new))
        if s_new <= s_prev:
            return []
        return [q for _, q in self.marks[a:b]]

    def within_radius(self, seq: int, x: float, y: float, radius_m: float) -> bool:
        """Whether (x, y) [m, NED] is within ``radius_m`` [m] of the position of vertex item
        ``seq``. Raises ValueError: seq is not an item with a vertex of the path (the start
        vertex is none), or radius_m is not a finite number >= 0."""
        items = [q for q in self.seqs if q != START_SEQ]
        if not _int(seq) or seq == START_SEQ or seq not in items:
            raise ValueError(f"item {seq!r} has no position on the path "
                             f"(vertices: {items})")
        k = self.seqs.index(seq)
        if not _real(radius_m) or radius_m < 0:
            raise ValueError(f"radius {radius_m!r} m is not a number >= 0")
        n, e = self.positions[k]
        return math.hypot(x - n, y - e) <= radius_m


def _marks(seqs: Sequence[int], s_wp: Sequence[float], loiters: Sequence[Loiter]
           ) -> tuple[tuple[float, int], ...]:
    """The plan's marks (:class:`Plan`): per vertex item its s_wp, per loiter the end of its
    circles (a located loiter's vertex has no mark of its own), in flight order (equal s: the
    vertex before the loiter at it)."""
    own = {lo.seq for lo in loiters}
    out = [(float(s), q) for q, s in zip(seqs, s_wp, strict=True)
           if q != START_SEQ and q not in own]
    out += [(lo.s + lo.length_m, lo.seq) for lo in loiters]
    return tuple(sorted(out, key=lambda m: m[0]))  # stable: a vertex before its loiters


def _ned(to_ned: Callable[[float, float], tuple[float, float]], it: MissionItem
         ) -> tuple[float, float]:
    try:
        n, e = to_ned(it.x * 1e-7, it.y * 1e-7)
    except (TypeError, ValueError, ArithmeticError) as exc:
        raise MissionError(f"item {it.seq}: its position could not be converted: {exc}") from None
    if not (_real(n) and _real(e)):
        raise MissionError(f"item {it.seq}: its position converts to ({n!r}, {e!r}) m, not "
                           "finite")
    return (float(n), float(e))


class _Vertices(NamedTuple):
    """Per vertex: seq, position (n, e) [m], acceptance radius [m], (mode, value) and (speed,
    type) of the leg that ends at it; per loiter (seq, vertex index, duration [s], the speed in
    force [m/s])."""

    seqs: list[int]
    pos: list[tuple[float, float]]
    acc: list[float]
    modes: list[tuple[str, float]]
    speeds: list[tuple[float, int]]
    loiters: list[tuple[int, int, float, float]]


def _vertices(its: list[MissionItem], to_ned: Callable[[float, float], tuple[float, float]],
              default_speed_m_s: float) -> _Vertices:
    """The vertices of a checked mission (build_plan's design)."""
    speed, stype = float(default_speed_m_s), int(SPEED_TYPE_AIRSPEED)
    v = _Vertices([], [], [], [], [], [])
    for it in its[1:]:
        c = it.command
        if c == _SPEED:
            if it.param2 == _SPEED_DEFAULT:
                speed, stype = float(default_speed_m_s), int(SPEED_TYPE_AIRSPEED)
            elif it.param2 != _SPEED_NO_CHANGE:
                speed, stype = float(it.param2), int(it.param1)
            continue
        if c == _RTL:
            continue
        if c == _WP:
            mode = (("altitude", float(it.z)) if it.frame in TERRAIN_FRAMES
                    else ("depth", 0.0 - float(it.z)))
            p = _ned(to_ned, it)
        else:  # LOITER_TIME, LAND: at their own position, or at the vertex before
            if not v.seqs:
                raise MissionError(f"item {it.seq}: {_command_name(c)} before the first "
                                   "NAV_WAYPOINT: its depth is not known")
            mode = v.modes[-1]
            p = _ned(to_ned, it) if _located(it) else v.pos[-1]
            if math.hypot(p[0] - v.pos[-1][0], p[1] - v.pos[-1][1]) < MIN_LEG_M:
                # at the vertex before: a loiter there, a land at the mission's end
                if c == _LOITER:
                    v.loiters.append((it.seq, len(v.pos) - 1, float(it.param1), speed))
                continue
        v.seqs.append(it.seq)
        v.pos.append(p)
        v.acc.append(float(it.param2) if c == _WP else 0.0)
        v.modes.append(mode)
        v.speeds.append((speed, stype))
        if c == _LOITER:
            v.loiters.append((it.seq, len(v.pos) - 1, float(it.param1), speed))
    return v


def _resumed(v: _Vertices, k0: int, start: tuple[float, float] | None) -> _Vertices:
    """The vertices from vertex k0 on (the loiters at them), after a start vertex at
    ``start`` (seq START_SEQ, the mode and speed of the leg to vertex k0) when given, or, with
    vertex k0 alone, one _START_BACK_M behind it (along the leg into it, else north): a path
    needs two."""
    out = _Vertices(v.seqs[k0:], v.pos[k0:], v.acc[k0:], v.modes[k0:], v.speeds[k0:],
                    [(q, k - k0, d, sp) for q, k, d, sp in v.loiters if k >= k0])
    if start is None and len(out.pos) > 1:
        return out
    if start is None:
        (n1, e1) = v.pos[k0]
        ux, uy = 1.0, 0.0
        if k0 > 0:
            n0, e0 = v.pos[k0 - 1]
            d = math.hypot(n1 - n0, e1 - e0)
            ux, uy = (n1 - n0) / d, (e1 - e0) / d
        start = (n1 - _START_BACK_M * ux, e1 - _START_BACK_M * uy)
    return _Vertices([START_SEQ, *out.seqs], [start, *out.pos], [0.0, *out.acc],
                     [out.modes[0], *out.modes], [out.speeds[0], *out.speeds],
                     [(q, k + 1, d, sp) for q, k, d, sp in out.loiters])


#: how long an RTL's vehicle circles home at the surface after its return [s]
RTL_LOITER_S = 600.0


def _with_return(v: _Vertices, home: tuple[float, float], seq: int,
                 turn_radius_m: float) -> _Vertices:
    """A NAV_RETURN_TO_LAUNCH flown (ArduSub's "surface and return"): home (n, e) [m] as the
    last vertex, item ``seq`` (current while the vehicle returns), and circles there for
    RTL_LOITER_S; the dive ends where the return starts (the caller's end_s, the supervisor's
    MISSION_END: the vehicle surfaces on the way home). ``v`` unchanged when the return is not
    a leg the path can fly (home within MIN_LEG_M of the last position, a turn to it sharper
    than the path's limit, a leg too short for its fillets): the vehicle surfaces where it is,
    as before."""
    if not v.pos:
        return v
    n, e = v.pos[-1]
    if math.hypot(home[0] - n, home[1] - e) < 2.0 * MIN_LEG_M + 2.0 * turn_radius_m:
        return v
    out = _Vertices([*v.seqs, seq], [*v.pos, home], [*v.acc, 0.0], [*v.modes, v.modes[-1]],
                    [*v.speeds, v.speeds[-1]],
                    [*v.loiters, (seq, len(v.pos), RTL_LOITER_S, v.speeds[-1][0])])
    try:
        _waypoint_path(out, turn_radius_m)
    except WaypointError:
        return v
    return out


def _waypoint_path(v: _Vertices, turn_radius_m: float) -> WaypointPath:
    """The path of vertices ``v`` (build_plan's design). Raises WaypointError (a
    Path3DError)."""
    depths = _leg_depths(v.modes)  # the approach's, then per leg
    r = turn_radius_m if _real(turn_radius_m) and turn_radius_m > 0 else 1.0
    loops = tuple((k, loiter_laps(d, sp, r)) for _, k, d, sp in v.loiters)
    return WaypointPath(tuple(v.pos), turn_radius_m, depths[1:] if len(depths) > 1
                        else DEFAULT_DEPTH_M, depths[0], loops)


def build_plan(items: Sequence[MissionItem],
               to_ned: Callable[[float, float], tuple[float, float]],
               turn_radius_m: float, default_speed_m_s: float,
               resume_seq: int | None = None,
               start_ned: tuple[float, float] | None = None,
               rtl_return: bool = True) -> Plan:
    """The plan of a mission (module doc for the items' meaning).

    ``to_ned(lat_deg, lon_deg) -> (n_m, e_m)``: the caller's geodetic conversion to the local
    NED frame; ``turn_radius_m`` [m]: the fillets' (and the loiter circles') radius;
    ``default_speed_m_s`` [m/s]: the speed before any DO_CHANGE_SPEED (through the water).
    ``resume_seq``: fly the mission from that item on (the first vertex whose seq is at least
    it: an item with no position of its own resumes at the next one; the loiters before that
    vertex are not flown, the DO_CHANGE_SPEEDs before it are in force); ``start_ned`` (n, e)
    [m]: the vehicle's position, the path's first vertex (seq :data:`START_SEQ`, no item:
    never current nor reached), its leg to the resumed item in that item's vertical mode and
    speed. When the vehicle is too close to the item for that leg (the path's geometry refuses
    it at the start or the item: coincident, a leg shorter than its fillet, a turn over 150
    deg), the plan starts at the item itself, as without ``start_ned`` (the approach runs
    straight before it). A start_ned without resume_seq resumes at the first item.
    ``rtl_return``: a last NAV_RETURN_TO_LAUNCH flies back home (:func:`_with_return`: home a
    vertex of item RTL's seq, then circles there; the plan's ``return_s`` the arc length where
    the return starts); False: the vehicle surfaces where it is (the return not flown).

    Design: home (seq 0) is not flown. The path's vertices are the positions after home
    (NAV_WAYPOINTs; a NAV_LOITER_TIME or NAV_LAND with a position of its own that is not the
    vertex before it); the first must be a NAV_WAYPOINT; the vehicle's start is not one (the
    path goes on straight before it: ``approach``). Leg k's vertical mode is its END item's
    (the item flown to, as ArduPilot), a LOITER / LAND vertex carrying the mode in force; its
    speed is the one in force when the leg starts (DO_CHANGE_SPEED applies from the next leg
    on). The path's per-leg depths are the depth legs' (an altitude leg gets the nearest depth
    leg's, before it, else after it, else DEFAULT_DEPTH_M: unused, the seabed path replaces
    it); the depth before the first vertex is the first vertex's (the approach's). A loiter
    with no position holds at the vertex before it. Each loiter is :func:`loiter_laps` full
    circles of ``turn_radius_m`` at the speed in force when it is reached, flown where the
    path leaves its vertex (:class:`WaypointPath`'s loops); its vertex's later s_wp move on by
    their length.

    Raises:
        MissionError (one line, naming the item seq): the list fails :func:`check_mission`;
            the default speed is not in (0, MAX_SPEED_M_S]; a position does not convert to
            finite metres; a loiter or land position before the first NAV_WAYPOINT; the path
            geometry is refused (the Path3DError's text: fewer than 2 vertices, coincident
            vertices, a leg too short for its fillets, a turn over 150 deg, too many
            segments, a depth change too steep for its leg); ``resume_seq`` is not an item of
            the mission (an integer in [0, len(items) - 1]) or there is no position from it
            on; ``start_ned`` is not two finite numbers within MAX_COORD_M.
    """
    items = list(items)
    r, why, _ = check_mission(items)
    if r != _OK:
        name = _RESULT_NAMES.get(r, f"MAV_MISSION_RESULT {r}")
        raise MissionError(f"mission refused ({name}): {why}")
    if not _real(default_speed_m_s) or not 0.0 < default_speed_m_s <= MAX_SPEED_M_S:
        raise MissionError(f"default speed {default_speed_m_s!r} m/s is not in "
                           f"(0, {MAX_SPEED_M_S:g}]")
    its = [MissionItem(*it) for it in items]
    home = _ned(to_ned, its[0])
    v = _vertices(its, to_ned, default_speed_m_s)
    if rtl_return and its[-1].command == _RTL:
        v = _with_return(v, home, its[-1].seq, turn_radius_m)
    if start_ned is not None:
        try:
            sn, se = start_ned
        except (TypeError, ValueError):
            sn = se = None
        if not (_real(sn) and _real(se)):
            raise MissionError(f"resume: the vehicle's position {start_ned!r} is not two finite "
                               "numbers (north, east) [m]")
        if max(abs(sn), abs(se)) > MAX_COORD_M:
            raise MissionError(f"resume: the vehicle's position ({sn:g}, {se:g}) m is beyond "
                               f"{MAX_COORD_M:g} m of the origin")
        start_ned = (float(sn), float(se))
        if resume_seq is None:
            resume_seq = 0
    if resume_seq is not None:
        if not _int(resume_seq) or not 0 <= resume_seq < len(its):
            raise MissionError(f"resume at item {resume_seq!r}: not an item of the mission "
                               f"(0 to {len(its) - 1})")
        k0 = next((k for k, q in enumerate(v.seqs) if q >= resume_seq), None)
        if k0 is None:
            raise MissionError(f"resume at item {resume_seq}: nothing to fly after it (no "
                               "position from it on)")
        v_try = _resumed(v, k0, start_ned)
        try:
            path = _waypoint_path(v_try, turn_radius_m)
        except WaypointError as exc:
            # the vehicle's own leg (leg 0) or its corner at the item: too close for it. Any
            # other leg that no longer holds its fillets (the new corner at the item takes
            # tangent length from the leg after it) is the radius's: raised, the caller
            # lowers the radius (autopilot.mission_flight)
            own = exc.short_leg in (None, 0)
            if start_ned is None or exc.index not in (0, 1) or not own:
                raise _path_error(exc, v_try.seqs) from None
            # too close for a leg from the vehicle: start at the item itself
            v_try = _resumed(v, k0, None)
            try:
                path = _waypoint_path(v_try, turn_radius_m)
            except WaypointError as exc2:
                raise _path_error(exc2, v_try.seqs) from None
        v = v_try
    else:
        try:
            path = _waypoint_path(v, turn_radius_m)
        except WaypointError as exc:
            raise _path_error(exc, v.seqs) from None
    seqs, modes, speeds = v.seqs, v.modes, v.speeds
    starts = path.leg_starts
    ends = (*starts[1:], path.length)
    first = next(q for q in seqs if q != START_SEQ)
    approach = Leg(first, modes[0][0], modes[0][1], speeds[0][0], speeds[0][1], -math.inf,
                   starts[0])
    legs = tuple(Leg(seqs[k + 1], modes[k + 1][0], modes[k + 1][1], speeds[k + 1][0],
                     speeds[k + 1][1], starts[k], ends[k]) for k in range(len(seqs) - 1))
    # each loop's length as the path's segment has it (so s + length_m is its span's end)
    loiters = tuple(Loiter(q, a, d, laps, 2.0 * math.pi * path.radius_m * laps)
                    for (q, _, d, _), (_, laps), (a, _) in
                    zip(v.loiters, path.loops, path.loop_spans, strict=True))
    marks = _marks(seqs, path.s_wp, loiters)
    last = its[-1]
    terminal = _TERMINAL.get(last.command, "end")
    term_seq = last.seq if terminal != "end" else marks[-1][1]
    return_s = (legs[-1].s0 if terminal == "rtl" and legs and seqs[-1] == last.seq
                else math.inf)
    return Plan(path, home, tuple(seqs), tuple(v.pos), tuple(v.acc), approach, legs, loiters,
                terminal, term_seq, marks, return_s)


def _path_error(exc: Path3DError, seqs: Sequence[int]) -> MissionError:
    """The MissionError of a path's refusal, naming the item of the vertex it names."""
    k = getattr(exc, "index", -1)
    if 0 <= k < len(seqs):
        where = ("resume: the vehicle's position" if seqs[k] == START_SEQ
                 else f"item {seqs[k]}")
    else:
        where = "mission"
    return MissionError(f"{where}: {exc}", getattr(exc, "short_leg", None))


def _leg_depths(modes: list[tuple[str, float]]) -> tuple[float, ...]:
    """Per vertex (the leg ending there; vertex 0: the approach) the path's depth [m]: a
    depth vertex's own; an altitude one's the nearest depth vertex's (before it, else after
    it), else DEFAULT_DEPTH_M (unused: the seabed path replaces it)."""
    out: list[float | None] = [v if m == "depth" else None for m, v in modes]
    last: float | None = None
    for k, v in enumerate(out):
        if v is None:
            out[k] = last
        else:
            last = v
    nxt: float | None = None
    for k in range(len(out) - 1, -1, -1):
        if modes[k][0] == "depth":
            nxt = modes[k][1]
        elif out[k] is None:
            out[k] = nxt
    return tuple(DEFAULT_DEPTH_M if v is None else v for v in out)
