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
  terrain frames): bottom following, SB_ENABLE = 1 and SB_ALT_M that altitude. Every leg at a
  depth (frames 0, 3, 5, 6): the path's depth profile, SB_ENABLE = 0. One altitude for the
  whole mission today: legs at different altitudes, or altitude and depth legs mixed, are
  refused in one line (a per-leg SB_ALT_M is not flown yet; the plan holds it).
* **The end.** A mission whose last item is NAV_LAND or NAV_RETURN_TO_LAUNCH ends the dive
  when the horizontal virtual target passes the last position (``end_s``: the supervisor's
  MISSION_END, action FS_ACT_MIS, the surface by default); the return of RTL is not flown
  (the vehicle surfaces where it is). A mission that ends on a waypoint flies on along the
  last leg's line.
* **Not flown:** DO_CHANGE_SPEED (the autopilot commands the fins only; its speed is the
  plant's), NAV_LOITER_TIME's wait (the vehicle passes the loiter position): both are
  accepted, held in the plan and named in :attr:`MissionFlight.notes`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from .geodetic import GeoOrigin, from_degE7, geodetic_to_ned, make_origin
from .mission import MissionError, MissionItem, Plan, build_plan
from .params import Params

__all__ = ["MissionFlight", "mission_flight", "mission_origin", "turn_radius",
           "read_mission_file", "DEFAULT_SPEED_M_S"]

#: a mission file's size limit [bytes] (a 100-item plan is about 30 kB)
MAX_FILE_BYTES = 2_000_000

#: the speed a plan assumes before any DO_CHANGE_SPEED [m/s]: REMUS 100's cruise (u0 of the
#: vehicle file is the plant's)
DEFAULT_SPEED_M_S = 1.5
_CMD_LOITER_TIME, _CMD_CHANGE_SPEED = 19, 178


class MissionFlight(NamedTuple):
    """What a mission flies: ``plan`` (:class:`autopilot.mission.Plan`), its ``path``
    (the WaypointPath), ``altitude_m`` (bottom following at this altitude [m]; None: the
    path's depths), ``end_s`` [m] (the horizontal path parameter where the dive ends; inf:
    it does not), ``origin`` (the local frame's), ``notes`` (what is held but not flown) and
    ``items`` (the mission's items, checked: what the ground station holds of it)."""

    plan: Plan
    path: object
    altitude_m: float | None
    end_s: float
    origin: GeoOrigin
    notes: tuple[str, ...]
    items: tuple[MissionItem, ...] = ()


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


def mission_flight(items: Sequence[MissionItem], origin: GeoOrigin | None,
                   params: Params) -> MissionFlight:
    """The flight of ``items`` (module doc) in the frame of ``origin`` (None: the home's),
    with the parameters' MIS_TURN_R_M, MIS_TURN_MIN_M and MIS_ACC_R_M. Raises MissionError
    (one line): the items are refused (:func:`autopilot.mission.check_mission`,
    :func:`build_plan`), there is no origin, no turn radius passes every waypoint within its
    acceptance radius, or the legs' vertical modes are not one altitude or all depths."""
    items = list(items)
    org = mission_origin(items, origin)

    def to_ned(lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = geodetic_to_ned(org, lat_deg, lon_deg, org.alt_m)
        return n, e

    plan = build_plan(items, to_ned, params.mis_turn_r_m, DEFAULT_SPEED_M_S)
    r = turn_radius(plan, params.mis_turn_r_m, params.mis_turn_min_m, params.mis_acc_r_m)
    if r < params.mis_turn_r_m:
        plan = build_plan(items, to_ned, r, DEFAULT_SPEED_M_S)
    legs = (plan.approach, *plan.legs)
    modes = {lg.mode for lg in legs}
    if modes == {"altitude"}:
        alts = sorted({lg.value_m for lg in legs})
        if len(alts) > 1:
            raise MissionError("the legs ask for different altitudes above the seabed ("
                               + ", ".join(f"{a:g}" for a in alts) + " m): one altitude per "
                               "mission is flown today")
        altitude: float | None = alts[0]
    elif modes == {"depth"}:
        altitude = None
    else:
        raise MissionError("the mission mixes altitude-above-seabed and depth legs: one "
                           "vertical mode per mission is flown today")
    end_s = plan.path.length if plan.terminal in ("land", "rtl") else math.inf
    notes = []
    for it in items[1:]:
        if it.command == _CMD_CHANGE_SPEED:
            notes.append(f"item {it.seq}: DO_CHANGE_SPEED held, not flown (the autopilot "
                         "commands the fins; the speed is the plant's)")
        elif it.command == _CMD_LOITER_TIME:
            notes.append(f"item {it.seq}: NAV_LOITER_TIME's wait not flown (the vehicle "
                         "passes its position)")
    if plan.terminal == "rtl":
        notes.append(f"item {plan.terminal_seq}: RETURN_TO_LAUNCH surfaces where the vehicle "
                     "is (the return at the surface is not flown)")
    return MissionFlight(plan, plan.path, altitude, end_s, org, tuple(notes),
                         tuple(MissionItem(*it) for it in items))


def mission_report(mf: MissionFlight, rows, columns: Sequence[str], acc_default_m: float,
                   alt_setpoint_m: float | None) -> dict:
    """The mission's figures of a 3-D log (rows: (n, len(columns)) array; columns the log's,
    autopilot.record3.LOG3_COLUMNS): ``end_t_s`` (the first row whose horizontal path parameter
    s_h reached ``mf.end_s``; None: not reached or no end), per waypoint (``waypoints``: seq,
    north/east [m], acceptance radius [m], the closest approach [m] and its time [s] up to the
    end, ``reached`` within the radius), ``waypoints_reached`` / ``waypoints``, and per leg
    (``legs``: seq flown to, s range [m], the true altitude error RMS / max [m] against
    alt_setpoint_m on its rows before the end; None without a set-point)."""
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
    for seq, (n, e), acc in zip(plan.seqs, plan.positions, plan.acceptance_m, strict=True):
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
    err = None
    if alt_setpoint_m is not None and "alt_true" in col:
        err = rows[:k_end, col["alt_true"]] - alt_setpoint_m
    for lg in plan.legs:
        sel = (s_h[:k_end] >= lg.s0) & (s_h[:k_end] < lg.s1)
        d = {"seq": int(lg.seq), "s0_m": float(lg.s0), "s1_m": float(lg.s1),
             "mode": lg.mode, "value_m": float(lg.value_m)}
        if err is not None:
            e = err[sel]
            e = e[np.isfinite(e)]
            d["altitude_error_rms_m"] = float(np.sqrt(np.mean(e * e))) if len(e) else None
            d["altitude_error_max_m"] = float(np.max(np.abs(e))) if len(e) else None
        legs.append(d)
    out["legs"] = legs
    return out
