"""The 3-D autopilot's flight modes (issue 25): AUTO (the held mission), GUIDED (a single
target), the hold after a restart mid-mission, and the mission's progress, as a part of
:class:`.loop3.Autopilot3` (a mixin: it reads and sets the loop's path, configuration and
cycle state; the shared cycle :func:`autopilot.cycle3.cycle3` flies whatever it is given).

``mission_mode`` is what the flight code does with the held mission:

* ``"idle"``: not flown. The vehicle flies its configured path (``--path``, the flight
  configuration's). A mission a ground station uploads is held, not flown: ArduSub's rule, an
  upload does not start a mission.
* ``"auto"``: flying the held mission (HEARTBEAT AUTO when armed). Entered with ``--mission``
  (the command line asks for it: the flight configuration's path, as the in-process run
  flies it), with DO_SET_MODE AUTO, or with MAV_CMD_MISSION_START. A start by a ground
  station flies from where the vehicle is to the current item (ArduPilot's resume; item 1
  when none is current) and the rest of the mission
  (:func:`autopilot.mission_flight.mission_flight` with ``resume``). DO_SET_MISSION_CURRENT
  (or MISSION_SET_CURRENT) in AUTO flies to that item from where the vehicle is.
* ``"paused"``: held safe. An autopilot that starts with a stored mission whose
  ``resume_pending`` is set (it was armed in AUTO when it stopped: a restart mid-mission)
  does not fly on: the cycle's hold (:attr:`autopilot.cycle3.Cycle3Config.hold`: the
  supervisor's MISSION_HOLD, action FS_ACT_MIS, the surface by default, the rudder neutral),
  MISSION_CURRENT says PAUSED at the stored item, a STATUSTEXT says how to go on. DO_SET_MODE
  AUTO or MISSION_START resumes at the stored current item from where the vehicle is.
* ``"guided"``: flying to one target and circling it (:func:`autopilot.mission_flight.
  guided_flight`): DO_REPOSITION, a MISSION_ITEM with current = 2 (MAVProxy's ``guided``),
  or DO_SET_MODE GUIDED (circle where the vehicle is). HEARTBEAT GUIDED when armed.
* ``"complete"``: the mission's end (MISSION_END) was flown: MISSION_CURRENT COMPLETE; the
  supervisor surfaces the vehicle.

A mode is refused (``(False, why)``, the port says it in a STATUSTEXT) while a failsafe of
the supervisor acts (re-arming clears the latched ones), without a mission (AUTO; a mission is
placed on the geodetic origin, else on its home), without an origin (GUIDED), or without a
position yet for a resume or a target. A new path starts both
planes again on it (their adaptive states, the bottom follower) but keeps the supervisor's
state: its latched failsafes stay (only the mission's own MISSION_END / MISSION_HOLD go).

While in AUTO, a supervisor action other than the mission's own interrupts the mission: one
STATUSTEXT ("mission interrupted at item N: FAILSAFE ..."), MISSION_CURRENT PAUSED; when a
recoverable trigger clears, the vehicle flies its path again and a STATUSTEXT says so.
"""

from __future__ import annotations

import math
from typing import Any

from autopilot.cycle3 import initial_cycle3_state
from autopilot.mission import MissionError
from autopilot.supervisor import Action, Trigger

__all__ = ["MissionModes", "MISSION_STATE"]

#: MAVLink's MISSION_STATE (common.xml)
MISSION_STATE = {"active": 3, "paused": 4, "complete": 5}
#: MAV_SEVERITY
_SEV_WARNING, _SEV_NOTICE, _SEV_INFO = 4, 5, 6
#: the mission's own triggers (not faults)
_OWN = frozenset({Trigger.MISSION_END, getattr(Trigger, "MISSION_HOLD", Trigger.MISSION_END)})
#: MAV_FRAME: altitude above the terrain (ArduSub's terrain frames), the global ones (depth)
_TERRAIN_FRAMES = frozenset({10, 11})
_GLOBAL_FRAMES = frozenset({0, 3, 5, 6})


class MissionModes:
    """AUTO, GUIDED, the hold and the mission's progress of the 3-D loop (module doc). The
    loop (:class:`.loop3.Autopilot3`) provides rc, params, gcs, armed, last_sample, cs3, c3,
    _configure and say; this mixin's state is set by :meth:`_init_modes`."""

    mission_mode: str = "idle"
    mission_hold: bool = False  # the cycle's hold (Cycle3Config.hold)
    mission_state: int = 0  # MISSION_STATE for MISSION_CURRENT (0: the port's own)
    flight: Any = None  # the MissionFlight flown now (a mission's or GUIDED's), None: none

    # --- what the ground-station snapshot reads ---------------------------------------------
    @property
    def auto_mode(self) -> bool:
        """Flying the held mission (AUTO)."""
        return self.mission_mode == "auto"

    @property
    def guided_mode(self) -> bool:
        """Flying to a single target (GUIDED)."""
        return self.mission_mode == "guided"

    # --- start --------------------------------------------------------------------------------
    def _init_modes(self) -> None:
        """After the loop is built: AUTO with ``--mission``; held (paused) when the store says
        the vehicle was armed in AUTO when it stopped."""
        rc = self.rc
        srv = self.gcs.mission.server
        self._told_current = srv.current
        self._mission_seq = -1
        self._interrupted = False
        if rc.mission_flight is not None:
            self.mission_mode, self.flight = "auto", rc.mission_flight
        paused = bool(srv.resume_pending and srv.items)
        if paused:
            self.mission_mode, self.mission_hold = "paused", True
            self.mission_state = MISSION_STATE["paused"]
        self._configure(self.params)  # the flight's altitudes, the hold
        if paused:
            self.say(_SEV_WARNING, f"mission paused at item {srv.current} after a restart: "
                     "held at the surface; MISSION_START or mode AUTO resumes it")

    # --- the ground station's requests (GcsCommands.fly) ------------------------------------
    def _fly(self, what: str, arg: object) -> tuple[bool, str]:
        """A mode asked by a ground station (module doc): (accepted, why not)."""
        busy = self._failsafe_acting()
        if busy:
            return False, f"failsafe {busy} active (re-arming clears latched failsafes)"
        if what == "auto":
            if self.mission_mode == "auto":
                return True, ""
            return self._start_mission(None)
        if what == "start":
            first = arg[0] if isinstance(arg, tuple) and arg else 0.0
            if not (isinstance(first, (int, float)) and math.isfinite(first)
                    and first == int(first) and first >= 0):
                return False, f"first item {first!r} is not an item number"
            if int(first) == 0 and self.mission_mode == "auto":
                return True, ""  # flying it already (ArduSub accepts)
            return self._start_mission(int(first) or None)
        if what == "guided":
            return self._start_guided(arg)
        return False, f"unknown mode request {what!r}"

    def _failsafe_acting(self) -> str:
        """The names of the supervisor's active triggers other than the mission's own."""
        act = [tr.name for tr in self.cs3.vert.sup.active if tr not in _OWN]
        return ", ".join(sorted(act))

    def _position(self) -> tuple[float, float] | None:
        """The vehicle's north, east [m] of the last valid sample, None without one."""
        smp = self.last_sample
        if smp is None or not (math.isfinite(smp.x) and math.isfinite(smp.y)):
            return None
        return float(smp.x), float(smp.y)

    def _start_mission(self, seq: int | None) -> tuple[bool, str]:
        """Fly the held mission from the vehicle's position to item ``seq`` (None: the current
        item, 1 if none) and on; without a position yet (before the first sample) from its
        start."""
        from autopilot.mission_flight import mission_flight

        mis = self.gcs.mission
        items = list(mis.server.items)
        if not items:
            return False, "no mission held"
        if seq is not None and not 1 <= seq < len(items):
            return False, f"no item {seq} ({len(items)} items)"
        pos = self._position()
        paused = self.mission_mode == "paused"
        at = seq if seq is not None else max(1, mis.server.current)
        if pos is None and (paused or seq is not None):
            return False, "no position yet to resume from"
        try:
            if pos is None:
                mf = mission_flight(items, mis.origin, self.params)
            else:
                mf = mission_flight(items, mis.origin, self.params, resume=(at, *pos))
        except MissionError as exc:
            return False, f"mission not flyable: {exc}"
        self.rc.mission_flight = mf
        self.gcs_mission_version = mis.server.version  # this mission: flown now
        self._fly_path(mf, "auto")
        if mis.server.current != at and 1 <= at < len(items):
            mis.set_current(at)
        self._told_current = mis.server.current
        how = "resumed" if paused else "started"
        self.say(_SEV_INFO, f"mission {how} at item {at}: path of {mf.path.length:.0f} m, "
                 f"turns of {mf.path.radius_m:.1f} m")
        return True, ""

    def _start_guided(self, target: Any) -> tuple[bool, str]:
        """Fly to ``target`` (:class:`.gcs_commands.GuidedTarget`; None: where the vehicle is)
        and circle it, in the vehicle's vertical mode unless the target's frame says."""
        from autopilot.geodetic import ned_to_geodetic
        from autopilot.mission_flight import guided_flight

        mis = self.gcs.mission
        if mis.origin is None:
            return False, "no geodetic origin (SET_GPS_GLOBAL_ORIGIN or --origin)"
        pos = self._position()
        if pos is None:
            return False, "no position yet"
        p = self.params
        if target is None:
            lat, lon, _ = ned_to_geodetic(mis.origin, pos[0], pos[1], 0.0)
            frame, z = -1, math.nan
        else:
            lat, lon, frame, z = target
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return False, f"target {lat!r}, {lon!r} is not a position"
        if math.isfinite(z) and frame in _TERRAIN_FRAMES:
            vertical = ("altitude", float(z))
        elif math.isfinite(z) and frame in _GLOBAL_FRAMES:
            vertical = ("depth", -float(z))
        elif p.sb_enable:
            vertical = ("altitude", float(p.sb_alt_m))
        else:
            smp = self.last_sample
            vertical = ("depth", max(0.0, float(smp.z)))
        if (vertical[0] == "altitude") != bool(p.sb_enable):
            return False, (f"a target {'above the seabed' if p.sb_enable == 0 else 'at a depth'}"
                           f" needs SB_ENABLE {1 if p.sb_enable == 0 else 0}")
        try:
            gf = guided_flight(lat, lon, vertical, mis.origin, pos, p)
        except MissionError as exc:
            return False, str(exc)
        self._fly_path(gf, "guided")
        self.say(_SEV_INFO, f"GUIDED to {lat:.7f} {lon:.7f}, {vertical[0]} {vertical[1]:g} m: "
                 f"path of {gf.path.length:.0f} m, circles of {gf.path.radius_m:.1f} m")
        return True, ""

    def _fly_path(self, mf: Any, mode: str) -> None:
        """Fly ``mf``'s path from now on in ``mode``: both planes start again on it (the
        vertical target at the next sample's along-track distance); the supervisor's state
        kept but for the mission's own triggers."""
        rc = self.rc
        self.flight = mf
        rc.mission_end_s, rc.path3d = mf.end_s, mf.path
        self.mission_mode, self.mission_hold = mode, False
        self.mission_state = 0
        self._mission_seq = -1
        self._interrupted = False
        self._configure(self.params)
        sup = self.cs3.vert.sup
        keep = frozenset(tr for tr in sup.active if tr not in _OWN)
        sup = sup._replace(active=keep, surfaced=False, cond_since={
            k: v for k, v in sup.cond_since.items() if k not in _OWN})
        cs = initial_cycle3_state(self.c3, 0.0, 0.0)
        self.cs3 = cs._replace(vert=cs.vert._replace(sup=sup))
        self._xi_set = False

    # --- each cycle -----------------------------------------------------------------------
    def _mission_sync(self) -> None:
        """The ground station changed the held mission (an upload, a clear). Uploads are
        refused armed in AUTO; disarmed in AUTO the new mission is flown from its start;
        otherwise it is held until AUTO or MISSION_START (a STATUSTEXT says so)."""
        mis = self.gcs.mission
        self.gcs_mission_version = mis.server.version
        items = list(mis.server.items)
        self._told_current = mis.server.current
        if not items:
            return
        if self.mission_mode == "auto":
            ok, why = self._start_mission(None)
            if not ok:
                self.say(_SEV_WARNING, f"mission not flown: {why}"[:150])
            return
        self.say(_SEV_INFO, f"mission of {len(items)} items held: mode AUTO or MISSION_START "
                 "flies it")

    def _mission_cycle(self, s0: float, s1: float, dec: Any) -> None:
        """After a cycle (the horizontal path parameter s0 -> s1 [m], the supervisor's
        decision ``dec``): the progress of a mission flown (:meth:`_mission_progress`), a jump
        a ground station asked, an interruption by a failsafe said."""
        if self.mission_mode != "auto" or self.rc.mission_flight is None:
            return
        mis = self.gcs.mission
        if mis.server.current != self._told_current:  # DO_SET_MISSION_CURRENT in AUTO
            seq = mis.server.current
            self._told_current = seq
            if seq >= 1:
                ok, why = self._start_mission(seq)
                if not ok:
                    self.say(_SEV_WARNING, f"item {seq} not flown: {why}"[:150])
            return
        acting = dec[0] != Action.NONE and not set(dec[3]) <= _OWN
        if acting != self._interrupted:
            self._interrupted = acting
            seq = self._mission_seq if self._mission_seq >= 0 else mis.server.current
            if acting:
                names = ", ".join(sorted(tr.name for tr in dec[3] if tr not in _OWN))
                self.mission_state = MISSION_STATE["paused"]
                self.say(_SEV_WARNING, f"mission interrupted at item {seq}: failsafe {names}, "
                         f"action {Action(dec[0]).name}")
            else:
                self.mission_state = 0
                self.say(_SEV_NOTICE, f"mission goes on at item {seq}")
        self._mission_progress(s0, s1)

    def _mission_progress(self, s0: float, s1: float) -> None:
        """Each waypoint whose arc length the horizontal virtual target passed (s0 -> s1 [m])
        is MISSION_ITEM_REACHED, the item flown to MISSION_CURRENT; after the end the mission
        is COMPLETE. Nothing here steers: the path is the mission's."""
        if not (math.isfinite(s0) and math.isfinite(s1)):
            return
        plan = self.rc.mission_flight.plan
        mis = self.gcs.mission
        for seq in plan.reached(s0, s1):
            if seq >= 0:
                mis.reached(seq)
        seq = plan.item_at(s1)
        if seq != self._mission_seq and seq >= 0:
            self._mission_seq = seq
            mis.set_current(seq)
            self._told_current = mis.server.current
        if s1 >= self.rc.mission_end_s:
            self.mission_mode = "complete"
            self.mission_state = MISSION_STATE["complete"]
            self.say(_SEV_INFO, "mission complete")
