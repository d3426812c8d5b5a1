"""The mission and the geodetic origin on the ground-station link (issue 25): a part of
:mod:`.gcs_services`, its one user (docs/gcs.md, "Missions", "The geodetic origin").

:class:`GcsMission` puts the mission protocol (:class:`.mission_server.MissionServer`) on the
GCS port: its answers go to the sender through the port, its clock is the port's monotonic
clock (the one of its STATUSTEXT and peer timeouts), a mission is checked by
:func:`autopilot.mission.check_mission`, at most :data:`autopilot.mission.MAX_ITEMS` items.
A mission changes (upload, partial write, clear) unless the vehicle is **armed in AUTO**
(:attr:`.gcs_telemetry.GcsStatus.auto_mode`): then MISSION_ACK DENIED and the STATUSTEXT
"mission change denied: mission running: disarm or leave AUTO first".

Persistence (``--mission-store FILE``, :class:`.mission_store.MissionStore`): the held mission,
its current item and ``resume_pending`` survive a restart. ``resume_pending`` on disk is whether
the vehicle was armed in AUTO when the file was written (:class:`FlightStore`); the file is
rewritten at every arming into or out of AUTO (seen in the telemetry's snapshots), so after a
crash in flight the restarted autopilot holds the mission, the item it was flying and
``resume_pending`` True. A corrupt file: one warning, no mission (the store renames it
``FILE.bad``). The mission flown (``--mission FILE``, read and checked once by the flight
configuration: :attr:`autopilot.mission_flight.MissionFlight.items`) is uploaded at start
through the protocol itself, from an address that is no socket's: it replaces the stored
mission (current 0, no resume pending) and is stored; unless the store holds the same items
already: then the stored mission is kept with its current item and resume flag (a restart
with the same command line after a crash keeps the mission's progress).

The origin (``--origin``, else the home of the mission flown, else SET_GPS_GLOBAL_ORIGIN's;
:mod:`.gcs_geo`): where the local NED frame's 0, 0, 0 is on WGS-84. GLOBAL_POSITION_INT is
sent only with one; HOME_POSITION carries it. A mission's latitudes and longitudes are placed
on it by the flight code: a mission uploaded without one is held all the same (ArduPilot
stores it too) and a STATUSTEXT says that it cannot be flown before there is one.

The flight code's side (:attr:`.gcs_port.GcsPort.mission`): ``server.items`` / ``version`` /
``current`` / ``resume_pending`` to read; :meth:`GcsMission.set_current` (progress: stored, and
MISSION_CURRENT to every GCS) and :meth:`GcsMission.reached` (MISSION_ITEM_REACHED to every
GCS); AUTO and the mission's state through the loop's ``auto_mode`` and ``mission_state``
(:func:`.report.gcs_status`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from autopilot.geodetic import GeoOrigin, make_origin
from autopilot.mission import MAX_ITEMS, MissionItem, check_mission

from .gcs_geo import gps_global_origin, home_position, parse_set_gps_global_origin
from .gcs_receive import LIMIT_TEXT_S, source_of
from .mavlink_codec import AUTOPILOT_SYSID, BadInput, mavlink
from .mission_server import MissionServer
from .mission_store import FLOAT_FIELDS, MissionStore, as_float32

if TYPE_CHECKING:  # the port hands itself over at run time: no import circle
    from .gcs_port import GcsPort
    from .gcs_telemetry import GcsStatus

__all__ = ["GcsMission", "FlightStore", "RUNNING_TEXT"]

log = logging.getLogger(__name__)
M = mavlink

#: the reason a mission change is refused while the mission is being flown
RUNNING_TEXT = "mission running: disarm or leave AUTO first"
#: the "address" of the start-up mission (``--mission``): no socket's, never sent to
_LOCAL = ("--mission", 0)


def _result_name(result: int) -> str:
    e = M.enums["MAV_MISSION_RESULT"].get(result)
    return e.name if e is not None else str(result)


def _same_mission(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """``a`` and ``b`` are the same items as the wire carries them (floats as float32, NaN equal
    to NaN), ``current`` aside."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        for name, u, v in zip(MissionItem._fields, x, y, strict=True):
            if name in FLOAT_FIELDS:
                fu, fv = as_float32(u), as_float32(v)
                if not (fu == fv or (fu is not None and fv is not None and math.isnan(fu)
                                     and math.isnan(fv))):
                    return False
            elif name != "current" and u != v:
                return False
    return True


class FlightStore(MissionStore):
    """A :class:`.mission_store.MissionStore` whose ``resume_pending`` is the vehicle's state
    when the file is written: ``armed_auto()`` (armed in AUTO), whatever the caller passes, and
    whose origin is the geodetic origin then (``origin()``: a GeoOrigin or None). What it loads
    keeps the stored origin in :attr:`loaded_origin`."""

    def __init__(self, path: Path | str, armed_auto: Callable[[], bool],
                 origin: Callable[[], GeoOrigin | None] = lambda: None) -> None:
        super().__init__(path)
        self._armed_auto = armed_auto
        self._origin = origin
        self.loaded_origin: tuple[float, float, float] | None = None

    def save(self, items: Sequence[Sequence], current: int, resume_pending: bool,
             origin: Sequence[float] | None = None) -> bool:
        """:meth:`MissionStore.save` with resume_pending = armed in AUTO now and the origin
        now."""
        o = self._origin()
        return super().save(items, current, self._armed_auto(),
                            None if o is None else (o.lat_deg, o.lon_deg, o.alt_m))

    def load(self):
        """:meth:`MissionStore.load`, its origin kept in :attr:`loaded_origin`."""
        got = super().load()
        self.loaded_origin = None if got is None else got.origin
        return got


class GcsMission:
    """The mission protocol and the geodetic origin of one :class:`.gcs_port.GcsPort` (module
    docstring). ``store_path``: ``--mission-store`` (None: not kept on disk); ``items``:
    ``--mission``'s (uploaded at once); ``origin``: ``--origin``'s (None: none yet);
    ``time_us()``: the time since boot [us] of HOME_POSITION and GPS_GLOBAL_ORIGIN.
    Raises ValueError when ``items`` are refused (their check, or the store cannot hold them)."""

    IDS = MissionServer.IDS | {M.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN}

    def __init__(self, port: GcsPort, store_path: str | Path | None = None,
                 items: Sequence[MissionItem] = (), origin: GeoOrigin | None = None,
                 time_us: Callable[[], int] = lambda: 0) -> None:
        self.port = port
        self.origin = origin
        self._time_us = time_us
        self._building = True  # the loop is being built: not armed, no snapshot to read
        self._was_armed_auto = False
        self._local: list = []  # the start-up upload's answers
        self.store = (FlightStore(store_path, self.armed_auto, lambda: self.origin)
                      if store_path else None)
        self.server = MissionServer(
            self._send, time.monotonic, check_mission, self.store, port.statustext,
            AUTOPILOT_SYSID, port.ep.mav.srcComponent, MAX_ITEMS, self.allow_upload,
            port._for_us)
        st = self.store
        if st is not None and st.loaded_origin is not None and self.server.items:
            stored = make_origin(*st.loaded_origin)
            if self.origin is None:  # the mission stays where it was placed (a restart)
                self.origin = stored
                log.info("origin %.7f %.7f %g m from the mission store", *st.loaded_origin)
            elif stored != self.origin:
                port.cmd.event(M.MAV_SEVERITY_WARNING, "the mission store's origin "
                               f"{stored.lat_deg:.7f} {stored.lon_deg:.7f} differs from "
                               "--origin: the stored mission is placed on --origin")
        if st is not None and st.last_error:  # the store logged its one warning
            port.cmd.event(M.MAV_SEVERITY_WARNING,
                           f"mission store {st.path}: {st.last_error}: no mission held")
        if items and _same_mission(items, self.server.items):
            log.info("the stored mission is the one flown: held with its current item %d",
                     self.server.current)  # a restart keeps its progress (and resume flag)
        elif items:
            self._upload_local(items)
        self._version = self.server.version
        self._building = False

    # --- the vehicle's state ---------------------------------------------------------------
    def armed_auto(self) -> bool:
        """Armed in AUTO: the mission is being flown (False while the loop is being built)."""
        if self._building:
            return False
        ap = self.port.status()
        return bool(ap.armed and ap.auto_mode)

    def allow_upload(self) -> tuple[bool, str]:
        """The server's ``allow_upload``: refused armed in AUTO."""
        return (False, RUNNING_TEXT) if self.armed_auto() else (True, "")

    def observe(self, ap: GcsStatus) -> None:
        """A telemetry snapshot: an arming into or out of AUTO rewrites the store (its
        resume_pending)."""
        now = bool(ap.armed and ap.auto_mode)
        if now != self._was_armed_auto:
            self._was_armed_auto = now
            if self.server.items:
                self.server.set_resume_pending(now)

    def tick(self) -> None:
        """Once per control tick: the upload's clock (re-requests, timeouts), the current item
        kept; a new mission without an origin is said."""
        srv = self.server
        srv.update()
        if srv.version != self._version:
            self._version = srv.version
            if srv.items and self.origin is None:
                self.port.statustext(M.MAV_SEVERITY_NOTICE,
                                     f"mission of {len(srv.items)} items held: no geodetic "
                                     "origin yet (SET_GPS_GLOBAL_ORIGIN or --origin) to fly it")

    # --- messages, commands ----------------------------------------------------------------
    def handle(self, m: Any, addr: Any) -> None:
        """A mission message or SET_GPS_GLOBAL_ORIGIN (:attr:`IDS`). A MISSION_ITEM(_INT) with
        current = 2 is ArduPilot's GUIDED target (MAVProxy's ``guided LAT LON ALT``), not a
        part of an upload: :meth:`_guided_item`."""
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN:
            self._set_origin(m, addr)
        elif (mid in (M.MAVLINK_MSG_ID_MISSION_ITEM_INT, M.MAVLINK_MSG_ID_MISSION_ITEM)
              and getattr(m, "current", 0) == 2
              and getattr(m, "mission_type", 0) == M.MAV_MISSION_TYPE_MISSION):
            self._guided_item(m, addr)
        else:
            self.server.handle(m, addr)

    def _guided_item(self, m: Any, addr: Any) -> None:
        """A GUIDED target in a MISSION_ITEM(_INT) with current = 2 (ArduPilot's convention):
        a NAV_WAYPOINT's position (degE7 in MISSION_ITEM_INT, degrees in MISSION_ITEM) and
        altitude in its frame to the flight (:attr:`.gcs_commands.GcsCommands.fly`); MISSION_ACK
        ACCEPTED, else ERROR (UNSUPPORTED for another command) with a STATUSTEXT why."""
        from .gcs_commands import GuidedTarget

        port = self.port
        if getattr(m, "target_system", 0) not in (0, AUTOPILOT_SYSID):
            return
        fly = getattr(port.cmd, "fly", None)
        if m.command != M.MAV_CMD_NAV_WAYPOINT:
            result, why = M.MAV_MISSION_UNSUPPORTED, "a guided item must be a NAV_WAYPOINT"
        elif fly is None:
            result, why = M.MAV_MISSION_UNSUPPORTED, "a 3-D vehicle flies GUIDED (--model 6dof)"
        else:
            scale = 1e-7 if m.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM_INT else 1.0
            ok, why = fly("guided", GuidedTarget(float(m.x) * scale, float(m.y) * scale,
                                                 int(m.frame), float(m.z)))
            result = M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR
        if result != M.MAV_MISSION_ACCEPTED:
            port.statustext(M.MAV_SEVERITY_WARNING, f"GUIDED refused: {why}"[:150])
        self.port.send(M.MAVLink_mission_ack_message(
            m.get_srcSystem(), m.get_srcComponent(), result, M.MAV_MISSION_TYPE_MISSION), [addr])

    def command(self, cmd: int, p: Sequence[float], addr: Any) -> int | None:
        """The MAV_RESULT of REQUEST_MESSAGE GPS_GLOBAL_ORIGIN (49) or DO_SET_MISSION_CURRENT
        (param1 the seq), its message sent first; None for any other command."""
        port = self.port
        if cmd == M.MAV_CMD_REQUEST_MESSAGE and p[0] == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            if self.origin is None:
                port.statustext(M.MAV_SEVERITY_WARNING, "GPS_GLOBAL_ORIGIN: no geodetic origin"
                                " (SET_GPS_GLOBAL_ORIGIN or --origin)", key="no_origin",
                                min_interval=LIMIT_TEXT_S)
                return M.MAV_RESULT_FAILED
            port.send(gps_global_origin(self.origin, self._time_us()), [addr])
            return M.MAV_RESULT_ACCEPTED
        if cmd != M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return None
        seq = p[0]
        if not (math.isfinite(seq) and seq == int(seq) and self.set_current(int(seq))):
            port.statustext(M.MAV_SEVERITY_WARNING, f"DO_SET_MISSION_CURRENT {seq:g}: no such "
                            f"item ({len(self.server.items)} items)", key="set_current",
                            min_interval=LIMIT_TEXT_S)
            return M.MAV_RESULT_DENIED
        if addr not in port.destinations():
            port.send(self.mission_current(port.status()), [addr])
        return M.MAV_RESULT_ACCEPTED

    def _set_origin(self, m: Any, addr: Any) -> None:
        """SET_GPS_GLOBAL_ORIGIN to us: the origin set, GPS_GLOBAL_ORIGIN and HOME_POSITION to
        every GCS (ArduPilot answers with GPS_GLOBAL_ORIGIN; home is the origin here). Refused
        (a STATUSTEXT says why): unsigned with GCS_REQ_SIGN = 1, a bad position (bad input of
        the port), armed in AUTO (the mission is placed on it)."""
        port = self.port
        if getattr(m, "target_system", None) not in (0, AUTOPILOT_SYSID):
            return
        src = source_of(addr, m)
        if port.cmd.get_param("GCS_REQ_SIGN") and not getattr(m, "_signed", False):
            port.rx_limit["unsigned_refused"] += 1
            port.statustext(M.MAV_SEVERITY_WARNING, f"unsigned SET_GPS_GLOBAL_ORIGIN from {src} "
                            "refused: GCS_REQ_SIGN = 1"[:100], key="unsigned",
                            min_interval=LIMIT_TEXT_S)
            return
        try:
            origin = parse_set_gps_global_origin(m)
        except ValueError as exc:
            port.ep.decoder.bad(BadInput.INVALID, str(exc))
            port.statustext(M.MAV_SEVERITY_WARNING, str(exc)[:150], key="origin_bad",
                            min_interval=LIMIT_TEXT_S)
            return
        if self.armed_auto():
            port.statustext(M.MAV_SEVERITY_WARNING, f"origin not changed: {RUNNING_TEXT}")
            return
        self.origin = origin
        if self.server.items:  # the stored mission is placed on it from now on
            self.server.set_resume_pending(self.server.resume_pending)
        port.statustext(M.MAV_SEVERITY_INFO, f"origin {origin.lat_deg:.7f} {origin.lon_deg:.7f}"
                        f" {origin.alt_m:g} m set by {src}")
        t = self._time_us()
        msgs = [gps_global_origin(origin, t), home_position(origin, t)]
        port.send(msgs)
        if addr not in port.destinations():
            port.send(msgs, [addr])

    # --- what the telemetry and the flight code use ----------------------------------------
    def mission_current(self, ap: GcsStatus) -> Any:
        """MISSION_CURRENT: mission_state NO_MISSION without items, else the flight code's
        (``ap.mission_state``) or, unknown (0), ACTIVE armed in AUTO and NOT_STARTED
        otherwise; mission_mode 1 in AUTO, 2 not (suspended)."""
        if not self.server.items:
            state = M.MISSION_STATE_NO_MISSION
        elif ap.mission_state:
            state = int(ap.mission_state)
        else:
            state = (M.MISSION_STATE_ACTIVE if ap.armed and ap.auto_mode
                     else M.MISSION_STATE_NOT_STARTED)
        return self.server.mission_current(state, 1 if ap.auto_mode else 2)

    def set_current(self, seq: int) -> bool:
        """The flight code (or DO_SET_MISSION_CURRENT): item ``seq`` is current (stored;
        MISSION_CURRENT to every GCS and into the tlog). False if it is not in the mission."""
        if not self.server.set_current(seq):
            return False
        self.port.send(self.mission_current(self.port.status()), log_only=True)
        return True

    def reached(self, seq: int) -> None:
        """The flight code: item ``seq`` is reached: MISSION_ITEM_REACHED to every GCS (and the
        tlog). Raises ValueError if ``seq`` is not in the mission."""
        self.port.send(self.server.item_reached(seq), log_only=True)

    def home_position(self) -> Any | None:
        """HOME_POSITION at the origin, None without one."""
        return None if self.origin is None else home_position(self.origin, self._time_us())

    def summary(self) -> dict:
        """summary.json ``link.gcs.mission``: the held mission, the origin, the counters."""
        srv, o = self.server, self.origin
        return {"items": len(srv.items), "current": srv.current, "version": srv.version,
                "resume_pending": srv.resume_pending,
                "origin": None if o is None else [o.lat_deg, o.lon_deg, o.alt_m],
                "store": None if self.store is None else str(self.store.path),
                **srv.counters}

    # --- the start-up upload ---------------------------------------------------------------
    def _send(self, msg: Any, dests: list) -> None:
        """The server's send: to the port, the start-up upload's answers kept."""
        if dests == [_LOCAL]:
            self._local.append(msg)
        else:
            self.port.send(msg, dests)

    def _upload_local(self, items: Sequence[MissionItem]) -> None:
        """Upload ``items`` through the protocol (as a GCS would: MISSION_COUNT, then each
        MISSION_ITEM_INT). Raises ValueError unless it ends in MISSION_ACK ACCEPTED."""
        to = (AUTOPILOT_SYSID, self.port.ep.mav.srcComponent)
        mission = M.MAV_MISSION_TYPE_MISSION
        self._local.clear()
        self.server.handle(M.MAVLink_mission_count_message(*to, len(items), mission), _LOCAL)
        for it in items:
            it = MissionItem(*it)
            self.server.handle(M.MAVLink_mission_item_int_message(
                *to, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x, it.y, it.z, mission), _LOCAL)
        acks = [m for m in self._local if m.get_type() == "MISSION_ACK"]
        self._local.clear()
        if not acks or acks[-1].type != M.MAV_MISSION_ACCEPTED:
            why = _result_name(acks[-1].type) if acks else "no answer"
            raise ValueError(f"the mission of {len(items)} items is not held ({why})")
        log.info("mission of %d items uploaded at start", len(items))
