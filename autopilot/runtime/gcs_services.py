"""The small services a ground station expects of an autopilot (MAVProxy, QGroundControl).

:class:`GcsServices` answers what :class:`.gcs_port.GcsPort` hands it (docs/gcs.md, "What
MAVProxy asks for"); each answer goes to the sender only:

=============================  ===============================================================
request                        answer
=============================  ===============================================================
FILE_TRANSFER_PROTOCOL         MAVLink FTP (:mod:`.mavftp`): ``@PARAM/param.pck`` (every
                               parameter, ArduPilot's packed format), NAK for the rest
TIMESYNC with tc1 = 0          TIMESYNC tc1 = our time [ns], ts1 = the request's ts1
SYSTEM_TIME                    our SYSTEM_TIME: time_unix_usec 0 (no trusted UTC: no GNSS
                               under water), time_boot_ms (at most one answer per second)
MAV_CMD_GET_HOME_POSITION,     HOME_POSITION: the local origin the vehicle started from
REQUEST_MESSAGE 242            (x = y = z = 0 of LOCAL_POSITION_NED; latitude, longitude,
                               altitude: the geodetic origin, 0 (unknown) without one)
REQUEST_MESSAGE 2              SYSTEM_TIME
REQUEST_MESSAGE 49             GPS_GLOBAL_ORIGIN (no origin: FAILED)
REQUEST_MESSAGE 435            AVAILABLE_MODES, one per mode (param2 = 0) or the one asked
                               (param2 = its 1-based index; beyond: DENIED) (:data:`MODES`)
REQUEST_MESSAGE 436            CURRENT_MODE
MISSION_* (all types)          the mission protocol (:mod:`.gcs_mission`,
                               :class:`.mission_server.MissionServer`): a mission is held,
                               uploaded, downloaded, stored; fence and rally: none
SET_GPS_GLOBAL_ORIGIN          the geodetic origin set (:mod:`.gcs_mission`): GPS_GLOBAL_ORIGIN
                               and HOME_POSITION to every GCS
MAV_CMD_DO_SET_MISSION_CURRENT the current item set: MISSION_CURRENT to every GCS
=============================  ===============================================================

Times are the monotonic clock since the autopilot process started (:func:`boot_us`): the
"time since boot" a ground station gets, within the start-up time of the telemetry's clock in
real time. In lockstep it is wall time, not the simulated time of the telemetry's time_boot_ms
(these answers only go to a live ground station, whose arrival times a lockstep log cannot fix
anyway; no lockstep tlog without a station holds them).

AVAILABLE_MODES and CURRENT_MODE are messages of development.xml (435, 436), not of
pymavlink 2.4.50's common.xml: they are built from its ``development`` dialect and packed on the
GCS link like any other message (CRC extra of their own); a station with the common dialect
only (MAVProxy's ardupilotmega) sees them as unknown and ignores them.

Missions and the origin are :mod:`.gcs_mission`'s (:attr:`GcsServices.mission`).
"""

from __future__ import annotations

import logging
import math
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from pymavlink.dialects.v20 import development as dev

from autopilot.params import PARAM_TABLE

from .gcs_mission import GcsMission
from .mavftp import PARAM_FILE, FtpServer, encode_param_pck
from .mavlink_codec import AUTOPILOT_SYSID, BadInput, mavlink
from .vehicle_modes import (
    SUB_ALT_HOLD,
    SUB_AUTO,
    SUB_GUIDED,
    SUB_STABILIZE,
    SUB_SURFACE,
    SUB_SURFTRAK,
    vehicle_mode,
)

if TYPE_CHECKING:  # the port hands itself over at run time: no import circle
    from .gcs_port import GcsPort

__all__ = ["GcsServices", "ModeInfo", "MODES", "MODES_3D", "SERVICE_IDS", "boot_us", "FTP_BYTES_PER_S"]

log = logging.getLogger(__name__)
M = mavlink



def _process_start_ns() -> int:
    """CLOCK_MONOTONIC [ns] at which this process started: Linux's /proc/self/stat field 22
    (clock ticks since boot, the monotonic clock's origin there); elsewhere, or if it does not
    fit, the time this module was loaded (the GCS port's first message)."""
    now = time.monotonic_ns()
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        start = int(fields[19]) * 1_000_000_000 // os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return now
    return start if 0 <= start <= now else now


_T0_NS = _process_start_ns()
#: FTP reply bytes a second at most, over all clients (a burst request is answered by up to
#: 16 packets: this bounds what a flood of them can make the vehicle send); the parameter file
#: is about 1 kB. Requests over it are dropped (counted); the client's retry gets them.
FTP_BYTES_PER_S = 32768.0
#: the FTP byte bucket's depth [bytes]
FTP_BURST_BYTES = 8192.0
#: answers to a GCS's SYSTEM_TIME at most this often [s]
SYSTEM_TIME_ANSWER_S = 1.0


def boot_us() -> int:
    """The time since the autopilot process started [us] (its monotonic clock)."""
    return (time.monotonic_ns() - _T0_NS) // 1000


class ModeInfo(NamedTuple):
    """One mode of this autopilot as AVAILABLE_MODES describes it."""

    custom_mode: int  # ArduSub's number (HEARTBEAT custom_mode)
    standard_mode: int  # MAV_STANDARD_MODE
    properties: int  # MAV_MODE_PROPERTY bits
    name: str


_NOT_SELECTABLE = dev.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
#: the modes, in AVAILABLE_MODES order (mode_index = position + 1). ALT_HOLD (the configured
#: depth path) is automatic, not the stick-driven ALTITUDE_HOLD of MAV_STANDARD_MODE (which the
#: enum also keeps to multicopters and fixed wings): non-standard, as SURFTRAK. SURFACE, the
#: surfacing failsafe, takes the vehicle to safety (the surface): SAFE_RECOVERY ("return").
#: SURFACE and STABILIZE are the supervisor's failsafe actions: not user selectable.
MODES: tuple[ModeInfo, ...] = (
    ModeInfo(SUB_ALT_HOLD, M.MAV_STANDARD_MODE_NON_STANDARD, 0, "ALT_HOLD"),
    ModeInfo(SUB_SURFTRAK, M.MAV_STANDARD_MODE_NON_STANDARD, 0, "SURFTRAK"),
    ModeInfo(SUB_SURFACE, M.MAV_STANDARD_MODE_SAFE_RECOVERY, _NOT_SELECTABLE, "SURFACE"),
    ModeInfo(SUB_STABILIZE, M.MAV_STANDARD_MODE_NON_STANDARD, _NOT_SELECTABLE, "STABILIZE"),
)

#: the 3-D vehicle's modes (a vehicle that flies missions and targets, issue 25): MODES, then
#: AUTO (the held mission: MAV_STANDARD_MODE_MISSION) and GUIDED (a single target)
MODES_3D: tuple[ModeInfo, ...] = MODES + (
    ModeInfo(SUB_AUTO, M.MAV_STANDARD_MODE_MISSION, 0, "AUTO"),
    ModeInfo(SUB_GUIDED, M.MAV_STANDARD_MODE_NON_STANDARD, 0, "GUIDED"),
)

#: the messages :meth:`GcsServices.handle` answers
SERVICE_IDS = frozenset((
    M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, M.MAVLINK_MSG_ID_TIMESYNC,
    M.MAVLINK_MSG_ID_SYSTEM_TIME)) | GcsMission.IDS


class GcsServices:
    """The answers of the module docstring's table, for one :class:`GcsPort`."""

    def __init__(self, port: GcsPort) -> None:
        self.port = port
        #: the mission and the origin (the port's ``mission_cfg``: --mission-store, --mission,
        #: --origin). Raises ValueError when --mission's items are not held
        self.mission = GcsMission(port, **getattr(port, "mission_cfg", {}), time_us=boot_us)
        self.ftp = FtpServer({PARAM_FILE: self.param_file})
        self._ftp_tokens = FTP_BURST_BYTES
        self._ftp_t = time.monotonic()
        self.ftp_dropped = 0  # requests dropped over FTP_BYTES_PER_S
        self._system_time_t = -1e9

    @property
    def modes(self) -> tuple[ModeInfo, ...]:
        """The vehicle's modes: :data:`MODES_3D` when the runtime flies missions and targets
        (its commands have ``fly``: the 3-D autopilot), else :data:`MODES`."""
        return MODES_3D if getattr(self.port.cmd, "fly", None) is not None else MODES

    # --- messages --------------------------------------------------------------------------
    def handle(self, m, addr) -> bool:
        """Answer ``m`` if it is one of :data:`SERVICE_IDS`: True if it was."""
        mid = m.get_msgId()
        if mid not in SERVICE_IDS:
            return False
        if mid in GcsMission.IDS:
            self.mission.handle(m, addr)
        elif mid == M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
            self.file_transfer(m, addr)
        elif mid == M.MAVLINK_MSG_ID_TIMESYNC:
            if m.tc1 == 0:  # a request (tc1 != 0: an answer to someone else's request)
                self.port.send(M.MAVLink_timesync_message(max(1, boot_us() * 1000), m.ts1),
                               [addr])
        elif mid == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            now = time.monotonic()
            if now - self._system_time_t >= SYSTEM_TIME_ANSWER_S:
                self._system_time_t = now
                self.port.send(self.system_time(), [addr])
        return True

    def file_transfer(self, m, addr) -> None:
        """A FILE_TRANSFER_PROTOCOL request to us: the FTP server's replies, to the sender
        (target = its system and component), within :data:`FTP_BYTES_PER_S`."""
        if m.target_system != AUTOPILOT_SYSID or m.target_component not in (
                0, self.port.ep.mav.srcComponent):
            return  # FTP is addressed to one system (0 is not a broadcast here)
        now = time.monotonic()
        self._ftp_tokens = min(FTP_BURST_BYTES,
                               self._ftp_tokens + (now - self._ftp_t) * FTP_BYTES_PER_S)
        self._ftp_t = now
        if self._ftp_tokens <= 0:
            self.ftp_dropped += 1
            self.port.statustext(M.MAV_SEVERITY_WARNING,
                                 f"FTP: over {FTP_BYTES_PER_S / 1024:g} kB/s, "
                                 f"{self.ftp_dropped} requests dropped", key="ftp_rate",
                                 min_interval=5.0)
            return
        src = (m.get_srcSystem(), m.get_srcComponent())
        malformed = self.ftp.counts.get("malformed", 0)
        replies = self.ftp.handle((addr, *src), m.payload)
        if self.ftp.counts.get("malformed", 0) != malformed:  # bad input of the GCS port
            self.port.ep.decoder.bad(BadInput.INVALID, "FILE_TRANSFER_PROTOCOL: not an FTP "
                                     "packet (size beyond 239)")
        if not replies:
            return
        self._ftp_tokens -= sum(len(r) for r in replies)
        self.port.send([M.MAVLink_file_transfer_protocol_message(0, *src, list(r))
                        for r in replies], [addr])

    def param_file(self, query: str) -> bytes:
        """``@PARAM/param.pck``: every parameter's current value, in PARAM_VALUE index order;
        ``withdefaults=1`` adds the table's defaults (the ``field`` preset)."""
        get = self.port.cmd.get_param
        rows = [(n, float(get(n)), d.type == "int") for n, d in PARAM_TABLE.items()]
        defaults = None
        if "withdefaults=1" in query.split("&"):
            defaults = {n: float(d.default) for n, d in PARAM_TABLE.items()}
        return encode_param_pck(rows, defaults)

    # --- commands --------------------------------------------------------------------------
    def command(self, cmd: int, p, addr) -> int | None:
        """The MAV_RESULT of a command this module answers (its message sent first), or None
        if it is not one of them."""
        if cmd == M.MAV_CMD_GET_HOME_POSITION:
            self.port.send(self.home_position(), [addr])
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self.mission.command(cmd, p, addr)
        if cmd != M.MAV_CMD_REQUEST_MESSAGE:
            return None
        if not all(math.isfinite(v) for v in p[:2]):
            return None  # not a message id this module knows (the port answers UNSUPPORTED)
        res = self.mission.command(cmd, p, addr)  # GPS_GLOBAL_ORIGIN
        if res is not None:
            return res
        want = int(p[0])
        if want == M.MAVLINK_MSG_ID_HOME_POSITION:
            self.port.send(self.home_position(), [addr])
        elif want == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            self.port.send(self.system_time(), [addr])
        elif want == dev.MAVLINK_MSG_ID_AVAILABLE_MODES:
            index = int(p[1]) if float(p[1]).is_integer() else -1
            if index == 0:
                self.port.send([self.available_mode(i) for i in range(len(self.modes))],
                               [addr])
            elif 1 <= index <= len(self.modes):
                self.port.send(self.available_mode(index - 1), [addr])
            else:
                self.port.statustext(M.MAV_SEVERITY_WARNING,
                                     f"AVAILABLE_MODES: no mode {index} (1..{len(self.modes)})")
                return M.MAV_RESULT_DENIED
        elif want == dev.MAVLINK_MSG_ID_CURRENT_MODE:
            self.port.send(self.current_mode(), [addr])
        else:
            return None
        return M.MAV_RESULT_ACCEPTED

    # --- messages built --------------------------------------------------------------------
    def system_time(self) -> Any:
        return M.MAVLink_system_time_message(0, (boot_us() // 1000) & 0xFFFFFFFF)

    def home_position(self) -> Any:
        """The local origin (LOCAL_POSITION_NED's 0, 0, 0) at the geodetic origin; without one
        (no GNSS) latitude, longitude and altitude 0; q = identity (level, heading north);
        time_usec = now since boot."""
        home = self.mission.home_position()
        if home is not None:
            return home
        return M.MAVLink_home_position_message(0, 0, 0, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                               0.0, 0.0, 0.0, boot_us())

    def available_mode(self, i: int) -> Any:
        """AVAILABLE_MODES of :attr:`modes` [i] (0-based; the message's index is 1-based)."""
        mi = self.modes[i]
        return dev.MAVLink_available_modes_message(len(self.modes), i + 1, mi.standard_mode,
                                                   mi.custom_mode, mi.properties,
                                                   mi.name.encode())

    def current_mode(self) -> Any:
        """CURRENT_MODE: the mode the vehicle is in, and the one asked for (the path source:
        a failsafe action is not asked for)."""
        ap = self.port.status()
        cur = vehicle_mode(ap)
        std = next((mi.standard_mode for mi in self.modes if mi.custom_mode == cur),
                   M.MAV_STANDARD_MODE_NON_STANDARD)
        intended = SUB_SURFTRAK if ap.sb_enable else SUB_ALT_HOLD
        return dev.MAVLink_current_mode_message(std, cur, intended)
