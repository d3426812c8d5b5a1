"""From a mission to what the 3-D autopilot flies (issue 25 item 3): the path, the vertical
plane's source, where the dive ends. Pure (a mission file is read by the caller's runner; this
module turns its items and a geodetic origin into the flight's configuration).

* **The origin.** The local NED frame's origin (:class:`autopilot.geodetic.GeoOrigin`): the
  one given (``--origin``, SET_GPS_GLOBAL_ORIGIN), else the mission's home (item 0, at the
  surface), as a vehicle with no GNSS fix under water takes its launch point.
* **The path.** :func:`autopilot.mission.build_plan`: the mission's positions after home joined
  by fillets (:class:`autopilot.path_waypoints.WaypointPath`), flown by both planes' laws
  unchanged (the horizontal one on the curve, the vertical one along it). A fillet of radius R
  at a corner turning by D passes the waypoint at R (1 / cos(D/2) - 1); the radius is the
  largest up to ``MIS_TURN_R_M`` for which every waypoint is passed within its acceptance
  radius (param2, 0: ``MIS_ACC_R_M``), so "reached" holds by construction; a mission that
  needs a turn tighter than ``MIS_TURN_MIN_M`` is refused in one line.
* **The vertical plane.** Every leg at an altitude above the seabed (frames 10, 11: ArduSub's
  terrain frames): bottom following, SB_ENABLE = 1, each leg at its own altitude
  (:attr:`MissionFlight.altitudes`: from the leg's start, ``Leg.s0``, on: ArduPilot's rule,
  the item flown to sets it; ``altitude_m`` is the approach's). Every leg at a depth (frames
  0, 3, 5, 6): the path's depth profile, SB_ENABLE = 0. Altitude and depth legs mixed in one
  mission are refused in one line.
* **NAV_LOITER_TIME** is flown: full circles of the fillets' radius where the path leaves the
  loiter's position (:func:`autopilot.mission.build_plan`, its laps
  :func:`autopilot.mission.loiter_laps` at the speed in force), in the vertical mode in force;
  the loiter item is current during them and reached when they end (ArduPilot's).
* **Resume** (``mission_flight(..., resume=(seq, n, e))``): the same mission flown from item
  seq on, from the vehicle's position (the path's first vertex, no item). **GUIDED**
  (:func:`guided_flight`): from the vehicle to one target, then circles through it.
* **The end.** A mission whose last item is NAV_LAND or NAV_RETURN_TO_LAUNCH ends the dive
  when the horizontal virtual target passes the last position (``end_s``: the supervisor's
  MISSION_END, action FS_ACT_MIS, the surface by default); the return of RTL is not flown
  (the vehicle surfaces where it is). A mission that ends on a waypoint flies on along the
  last leg's line.
* **Not flown:** DO_CHANGE_SPEED (the autopilot commands the fins only; its speed is the
  plant's): accepted, held in the plan (the loiters' laps use it) and named in
  :attr:`MissionFlight.notes`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from .geodetic import GeoOrigin, degE7, from_degE7, geodetic_to_ned, make_origin
from .mission import (
    ALT_MAX_M,
    ALT_MIN_M,
    MAV_CMD_NAV_LOITER_TIME,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAX_DEPTH_M,
    MAX_LOITER_S,
    START_SEQ,
    MissionError,
    MissionItem,
    Plan,
    build_plan,
)
from .params import Params
from .path_waypoints import MAX_COORD_M

__all__ = ["MissionFlight", "mission_flight", "mission_origin", "turn_radius",
           "read_mission_file", "guided_flight", "mission_report", "DEFAULT_SPEED_M_S",
           "GUIDED_HERE_M"]

#: a mission file's size limit [bytes] (a 100-item plan is about 30 kB)
MAX_FILE_BYTES = 2_000_000

#: the speed a plan assumes before any DO_CHANGE_SPEED [m/s]: REMUS 100's cruise (u0 of the
#: vehicle file is the plant's)
DEFAULT_SPEED_M_S = 1.5
_CMD_CHANGE_SPEED = 178
#: GUIDED: a target this close to the vehicle [m] is "here": the circles start at the target on
#: course north (a leg this short would set their course by the degE7 rounding of the target)
GUIDED_HERE_M = 1.0


class MissionFlight(NamedTuple):
    """What a mission flies: ``plan`` (:class:`autopilot.mission.Plan`), its ``path``
    (the WaypointPath), ``altitude_m`` (bottom following, the approach's altitude [m]; None:
    the path's depths), ``end_s`` [m] (the horizontal path parameter where the dive ends; inf:
    it does not), ``origin`` (the local frame's), ``notes`` (what is held but not flown),
    ``items`` (the mission's items, checked: what the ground station holds of it) and
    ``altitudes``: ((s_h0 [m], altitude [m]), ...), sorted by s_h0, the altitude above the
    seabed flown from the horizontal path parameter s_h0 on: first (-inf, ``altitude_m``), then
    one entry per leg whose altitude differs from the one before, at its ``Leg.s0`` (the
    :class:`autopilot.cycle3.Cycle3Config` ``altitudes`` format); () for a depth mission."""

    plan: Plan
    path: object
    altitude_m: float | None
    end_s: float
    origin: GeoOrigin
    notes: tuple[str, ...]
    items: tuple[MissionItem, ...] = ()
    altitudes: tuple[tuple[float, float], ...] = ()


def read_mission_file(path: str | os.PathLike) -> list[MissionItem]:
    """The items of a mission file: a QGroundControl ``.plan`` (JSON) by its suffix or its
    first character, else QGC WPL 110 text (:mod:`autopilot.mission_files`). Raises
    MissionFileError (one line): unreadable, too large, or malformed."""
    from .mission_files import MissionFileError, read_qgc_plan, read_wpl

    p = Path(path)
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise MissionFileError(f"cannot read {p}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise MissionFileError(f"{p}: larger than {MAX_FILE_BYTES} bytes: not a mission file")
    if p.suffix.lower() == ".plan" or raw.lstrip()[:1] == b"{":
        return list(read_qgc_plan(raw))
    return list(read_wpl(raw))


def mission_origin(items: Sequence[MissionItem], origin: GeoOrigin | None) -> GeoOrigin:
    """``origin``, else the mission's home (item 0) at the surface. Raises MissionError (one
    line): no origin and no home with a valid position."""
    if origin is not None:
        return origin
    if not items:
        raise MissionError("no origin: the mission is empty (give --origin LAT,LON)")
    home = items[0]
    try:
        return make_origin(from_degE7(int(home.x)), from_degE7(int(home.y)), 0.0)
    except (ValueError, TypeError) as exc:
        raise MissionError(f"no origin: the mission's home (item 0) is not a place ({exc}); "
                           "give --origin LAT,LON") from None


def turn_radius(plan: Plan, r_max_m: float, r_min_m: float, acc_default_m: float) -> float:
    """The fillets' radius [m] (module doc): the largest R <= r_max_m with which every corner
    passes its waypoint within its acceptance radius (``plan.acceptance_m``, 0:
    acc_default_m). Raises MissionError (one line): a corner needs R < r_min_m."""
    r = r_max_m
    for seq, turn, acc in zip(plan.seqs, plan.path.turns, plan.acceptance_m, strict=True):
        a = acc if acc > 0.0 else acc_default_m
        miss = 1.0 / math.cos(0.5 * abs(turn)) - 1.0  # the corner's offset per metre of R
        if miss > 0.0 and a / miss < r:
            r = a / miss
            if r < r_min_m:
                raise MissionError(
                    f"item {seq}: a turn of {math.degrees(abs(turn)):.0f} deg passes within its "
                    f"acceptance radius {a:g} m only with a fillet of {r:.2f} m, tighter than "
                    f"MIS_TURN_MIN_M = {r_min_m:g} m")
    return r


def mission_flight(items: Sequence[MissionItem], origin: GeoOrigin | None, params: Params,
                   resume: tuple[int, float, float] | None = None) -> MissionFlight:
    """The flight of ``items`` (module doc) in the frame of ``origin`` (None: the home's),
    with the parameters' MIS_TURN_R_M, MIS_TURN_MIN_M and MIS_ACC_R_M.

    ``resume`` = (seq, north_m, east_m): the same mission resumed at item seq (a non-position
    item: the next item with a position) from the vehicle at (north_m, east_m) [m]
    (:func:`autopilot.mission.build_plan`'s resume_seq and start_ned: the path's first vertex
    is the vehicle's position, no item). The turn radius rule (:func:`turn_radius`) holds for
    every waypoint left; when the corner at the resumed item cannot meet it, or the vehicle is
    too close to the item for a leg, the flight starts at the item itself.

    Raises MissionError (one line): the items are refused
    (:func:`autopilot.mission.check_mission`, :func:`build_plan`), there is no origin, no turn
    radius passes every waypoint within its acceptance radius, the mission mixes altitude and
    depth legs, or ``resume`` is not (an item's seq, two finite numbers) or has nothing to fly
    after its item."""
    items = list(items)
    org = mission_origin(items, origin)
    seq = start = None
    if resume is not None:
        try:
            seq, rn, re_ = resume
        except (TypeError, ValueError):
            raise MissionError(f"resume = {resume!r} is not (seq, north_m, east_m)") from None
        start = (rn, re_)

    def to_ned(lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = geodetic_to_ned(org, lat_deg, lon_deg, org.alt_m)
        return n, e

    rtl_return = True

    def build(r_m: float, start_ned: tuple[float, float] | None) -> Plan:
        return build_plan(items, to_ned, r_m, DEFAULT_SPEED_M_S, seq, start_ned, rtl_return)

    try:
        return _flight(items, org, params, build, start)
    except MissionError:
        if items[-1].command != MAV_CMD_NAV_RETURN_TO_LAUNCH:
            raise
        rtl_return = False  # an RTL's return the radius rule cannot fly: surface where it is
        return _flight(items, org, params, build, start)


def _flight(items, org, params, build, start) -> MissionFlight:
    """mission_flight's body: the plan by ``build(radius, start)``, its radius, its vertical
    plane, its end (module doc)."""

    r_max = params.mis_turn_r_m
    try:
        plan = build(r_max, start)
    except MissionError as exc:
        if exc.short_leg is None:
            raise
        # a leg too short for two fillets of MIS_TURN_R_M: the largest radius every leg holds
        # (the turns do not depend on the radius; the smallest radius refuses what none fits)
        plan = build(params.mis_turn_min_m, start)
        r_max = min(r_max, _leg_radius(plan.path) * (1.0 - 1e-9))
        plan = build(r_max, start)
    if plan.seqs[0] != START_SEQ:  # too close for a leg from the vehicle: from the item
        start = None
    try:
        r = turn_radius(plan, r_max, params.mis_turn_min_m, params.mis_acc_r_m)
    except MissionError:
        if start is None:
            raise
        # the new corner at the resumed item is too tight: start at the item itself
        start = None
        plan = build(r_max, None)
        r = turn_radius(plan, r_max, params.mis_turn_min_m, params.mis_acc_r_m)
    if r < r_max:
        plan = build(r, start)
    legs = (plan.approach, *plan.legs)
    modes = {lg.mode for lg in legs}
    altitudes: tuple[tuple[float, float], ...] = ()
    if modes == {"altitude"}:
        altitude: float | None = plan.approach.value_m
        alts = [(-math.inf, plan.approach.value_m)]
        for lg in plan.legs:
            if lg.value_m != alts[-1][1]:
                alts.append((lg.s0, lg.value_m))
        altitudes = tuple(alts)
    elif modes == {"depth"}:
        altitude = None
    else:
        raise MissionError("the mission mixes altitude-above-seabed and depth legs: one "
                           "vertical mode per mission is flown")
    end_s = (plan.return_s if math.isfinite(plan.return_s)
             else plan.path.length if plan.terminal in ("land", "rtl") else math.inf)
    notes = []
    for it in items[1:]:
        if it.command == _CMD_CHANGE_SPEED:
            notes.append(f"item {it.seq}: DO_CHANGE_SPEED held, not flown (the autopilot "
                         "commands the fins; the speed is the plant's)")
    if plan.terminal == "rtl" and math.isfinite(plan.return_s):
        notes.append(f"item {plan.terminal_seq}: RETURN_TO_LAUNCH surfaces and returns home at "
                     f"the surface ({plan.path.length - plan.return_s:.0f} m with the circles "
                     "there)")
    elif plan.terminal == "rtl":
        notes.append(f"item {plan.terminal_seq}: RETURN_TO_LAUNCH surfaces where the vehicle "
                     "is (no return leg fits: home too close, or the turn to it too sharp)")
    return MissionFlight(plan, plan.path, altitude, end_s, org, tuple(notes),
                         tuple(MissionItem(*it) for it in items), altitudes)


def _leg_radius(path) -> float:
    """The largest fillet radius [m] with which every leg of ``path`` (a WaypointPath) holds
    its two fillets: min over the legs k of L_k / (tan(|D_k| / 2) + tan(|D_k+1| / 2)), the
    tangent lengths of path_waypoints' check (inf with no corner)."""
    wps, turns = path.waypoints, path.turns
    r = math.inf
    for k in range(len(wps) - 1):
        need = math.tan(0.5 * abs(turns[k])) + math.tan(0.5 * abs(turns[k + 1]))
        if need > 0.0:
            length = math.hypot(wps[k + 1][0] - wps[k][0], wps[k + 1][1] - wps[k][1])
            r = min(r, length / need)
    return r


def _num(v: object) -> bool:
    return (not isinstance(v, bool) and isinstance(v, (int, float))
            and math.isfinite(float(v)))


def guided_flight(target_lat_deg: float, target_lon_deg: float, vertical: tuple[str, float],
                  origin: GeoOrigin, start_ned: tuple[float, float], params: Params,
                  duration_s: float = 3600.0) -> MissionFlight:
    """GUIDED's path (ArduSub's GUIDED: one target): from the vehicle at ``start_ned`` (n, e)
    [m, in ``origin``'s frame] straight to the target (latitude, longitude [deg]), then full
    circles of radius MIS_TURN_R_M through the target, tangent to that leg there (starboard),
    lasting at least ``duration_s`` [s] at DEFAULT_SPEED_M_S. ``vertical``: ("altitude", m
    above the seabed, in [ALT_MIN_M, ALT_MAX_M]) or ("depth", m, in [0, MAX_DEPTH_M]).

    It is the mission (home at the origin, NAV_WAYPOINT 1 at the target in the vertical's
    frame, NAV_LOITER_TIME 2 there for duration_s) resumed at item 1 from the vehicle
    (:func:`mission_flight`): ``plan.seqs`` = (START_SEQ, 1), two segments (the leg, the
    circles); with the target within GUIDED_HERE_M of the vehicle (a target "here"), the
    circles start at the target on course north (after a start vertex 1 m behind it, no item).
    ``end_s`` = inf (the vehicle circles until the executive decides).

    Raises MissionError (one line): a latitude outside [-90, 90] or longitude outside [-180,
    180] deg, a vertical mode other than "altitude" / "depth" or its value out of range, a
    start not two finite numbers within MAX_COORD_M, a duration not in (0, MAX_LOITER_S] s or
    no origin; NaN anywhere is out of range."""
    if not isinstance(origin, GeoOrigin):
        raise MissionError(f"GUIDED: origin {origin!r} is not a GeoOrigin (the local frame "
                           "needs one)")
    if not _num(target_lat_deg) or not -90.0 <= target_lat_deg <= 90.0:
        raise MissionError(f"GUIDED: target latitude {target_lat_deg!r} deg is not in "
                           "[-90, 90]")
    if not _num(target_lon_deg) or not -180.0 <= target_lon_deg <= 180.0:
        raise MissionError(f"GUIDED: target longitude {target_lon_deg!r} deg is not in "
                           "[-180, 180]")
    try:
        mode, value = vertical
    except (TypeError, ValueError):
        mode, value = None, None
    if mode == "altitude":
        if not _num(value) or not ALT_MIN_M <= value <= ALT_MAX_M:
            raise MissionError(f"GUIDED: altitude {value!r} m above the seabed is not in "
                               f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}]")
        frame, z = MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, float(value)
    elif mode == "depth":
        if not _num(value) or not 0.0 <= value <= MAX_DEPTH_M:
            raise MissionError(f"GUIDED: depth {value!r} m is not in [0, {MAX_DEPTH_M:g}]")
        frame, z = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0.0 - float(value)
    else:
        raise MissionError(f"GUIDED: vertical {vertical!r} is not (\"altitude\", m) or "
                           "(\"depth\", m)")
    try:
        sn, se = start_ned
    except (TypeError, ValueError):
        sn = se = None
    if not (_num(sn) and _num(se)) or max(abs(sn), abs(se)) > MAX_COORD_M:
        raise MissionError(f"GUIDED: the vehicle's position {start_ned!r} is not two finite "
                           f"numbers (north, east) [m] within {MAX_COORD_M:g} m")
    if not _num(duration_s) or not 0.0 < duration_s <= MAX_LOITER_S:
        raise MissionError(f"GUIDED: duration {duration_s!r} s is not in (0, "
                           f"{MAX_LOITER_S:g}]")
    lat, lon = degE7(target_lat_deg), degE7(target_lon_deg)
    home = MissionItem(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                       degE7(origin.lat_deg), degE7(origin.lon_deg), 0.0, 0)
    target = MissionItem(1, frame, MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, math.nan, lat,
                         lon, z, 0)
    wait = MissionItem(2, frame, MAV_CMD_NAV_LOITER_TIME, 0, 1, float(duration_s), 0.0, 0.0,
                       math.nan, 0, 0, 0.0, 0)
    # the target as the plan has it (its degE7, as build_plan converts it)
    tn, te, _ = geodetic_to_ned(origin, lat * 1e-7, lon * 1e-7, origin.alt_m)
    if math.hypot(tn - sn, te - se) < GUIDED_HERE_M:
        sn, se = tn, te  # here: no leg (build_plan's start 1 m behind, north)
    return mission_flight((home, target, wait), origin, params,
                          resume=(1, float(sn), float(se)))


def mission_report(mf: MissionFlight, rows, columns: Sequence[str], acc_default_m: float,
                   alt_setpoint_m: float | None) -> dict:
    """The mission's figures of a 3-D log (rows: (n, len(columns)) array; columns the log's,
    autopilot.record3.LOG3_COLUMNS): ``end_t_s`` (the first row whose horizontal path parameter
    s_h reached ``mf.end_s``; None: not reached or no end), per waypoint (``waypoints``: seq,
    north/east [m], acceptance radius [m], the closest approach [m] and its time [s] up to the
    end, ``reached`` within the radius; the start vertex of a resumed flight is no waypoint),
    ``waypoints_reached`` / ``waypoints``, and per leg (``legs``: seq flown to, s range [m],
    mode and value, the true altitude error RMS / max [m] on its rows before the end: against
    the leg's own altitude (``value_m``) for an altitude leg, against ``alt_setpoint_m`` for a
    depth leg when given (a depth mission flown over a seabed at a set-point; None: no
    figures for depth legs). A loiter's circles are rows of the leg that led to them."""
    import numpy as np

    col = {c: i for i, c in enumerate(columns)}
    plan = mf.plan
    out: dict = {"end_s_m": None if math.isinf(mf.end_s) else float(mf.end_s),
                 "terminal": plan.terminal, "turn_radius_m": float(mf.path.radius_m),
                 "notes": list(mf.notes)}
    if len(rows) == 0:
        out.update(end_t_s=None, waypoints=[], waypoints_reached=0, legs=[])
        return out
    t, s_h = rows[:, col["t"]], rows[:, col["s_h"]]
    x, y = rows[:, col["x"]], rows[:, col["y"]]
    done = np.flatnonzero(s_h >= mf.end_s)
    k_end = int(done[0]) if len(done) else len(t)
    out["end_t_s"] = float(t[k_end]) if len(done) else None
    wps = []
    home_seq = plan.terminal_seq if math.isfinite(plan.return_s) else None
    for seq, (n, e), acc in zip(plan.seqs, plan.positions, plan.acceptance_m, strict=True):
        if seq == START_SEQ or seq == home_seq:  # an RTL's home: flown after the dive's end
            continue
        a = acc if acc > 0.0 else acc_default_m
        dist = np.hypot(x[:k_end] - n, y[:k_end] - e)
        ok = np.isfinite(dist)
        if not ok.any():
            wps.append({"seq": int(seq), "north_m": n, "east_m": e, "acceptance_m": a,
                        "closest_m": None, "t_s": None, "reached": False})
            continue
        k = int(np.nanargmin(np.where(ok, dist, np.inf)))
        wps.append({"seq": int(seq), "north_m": float(n), "east_m": float(e),
                    "acceptance_m": float(a), "closest_m": float(dist[k]),
                    "t_s": float(t[k]), "reached": bool(dist[k] <= a)})
    out["waypoints"] = wps
    out["waypoints_reached"] = sum(w["reached"] for w in wps)
    legs = []
    alt = rows[:k_end, col["alt_true"]] if "alt_true" in col else None
    for lg in plan.legs:
        sel = (s_h[:k_end] >= lg.s0) & (s_h[:k_end] < lg.s1)
        d = {"seq": int(lg.seq), "s0_m": float(lg.s0), "s1_m": float(lg.s1),
             "mode": lg.mode, "value_m": float(lg.value_m)}
        target = lg.value_m if lg.mode == "altitude" else alt_setpoint_m
        if alt is not None and target is not None:
            e = alt[sel] - target
            e = e[np.isfinite(e)]
            d["altitude_error_rms_m"] = float(np.sqrt(np.mean(e * e))) if len(e) else None
            d["altitude_error_max_m"] = float(np.max(np.abs(e))) if len(e) else None
        legs.append(d)
    out["legs"] = legs
    return out
