"""What a ground station may ask (a part of :mod:`.gcs_port`): the parameter protocol, the
commands, the modes, the callbacks into the runtime (:class:`GcsCommands`).

Parameter protocol over :data:`autopilot.params.PARAM_TABLE` (PARAM_REQUEST_LIST,
PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE). Values are float32 on the wire; integer parameters
are sent as MAV_PARAM_TYPE_INT32 with the value cast to float (C-cast encoding, as ArduPilot;
AUTOPILOT_VERSION says MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST). A received float32 is
read as its shortest decimal (0.01f -> 0.01). A value outside the bounds or non-integer for an
integer parameter (PARAM_ERROR VALUE_OUT_OF_RANGE), a change of CTRL_RATE_HZ at run time or of
a ``reset = true`` parameter (CTRL_TYPE, SB_ENABLE, ...) or, unless GCS_ARMED_EDIT = 1, of an
``armed_lock = true`` one (FS_*, FIN_DC_MAX_DEG, SB_ALT_M, ...) while armed (PERMISSION_DENIED) is
refused: the reply is PARAM_ERROR (common.xml id 345, work in progress there), then the
unchanged current value in PARAM_VALUE, and a STATUSTEXT says why. An unknown name or index
(PARAM_SET or PARAM_REQUEST_READ) gets PARAM_ERROR DOES_NOT_EXIST and a STATUSTEXT.

Commands (COMMAND_LONG or COMMAND_INT, the same set, answered with COMMAND_ACK; COMMAND_INT's
x, y, z are taken as param5-7): MAV_CMD_COMPONENT_ARM_DISARM (arming is DENIED without fresh
sensor data), MAV_CMD_DO_SET_MODE (and SET_MODE: :meth:`GcsPort.set_mode`), SET/GET_MESSAGE_
INTERVAL, MAV_CMD_REQUEST_MESSAGE / MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES (AUTOPILOT_VERSION:
MAVLINK2, COMMAND_INT, FTP, MISSION_INT, PARAM_FLOAT, PARAM_ENCODE_C_CAST; HEARTBEAT,
SYS_STATUS; and, by :mod:`.gcs_services`, SYSTEM_TIME, HOME_POSITION, AVAILABLE_MODES,
CURRENT_MODE), MAV_CMD_GET_HOME_POSITION (HOME_POSITION: the local origin, no GNSS); anything
else: UNSUPPORTED.

Modes: the mode is what the vehicle does (HEARTBEAT custom_mode, :mod:`.gcs_telemetry`); the
control law is the parameter CTRL_TYPE, not a mode. A mode the vehicle is in: ACCEPTED;
ALT_HOLD <-> SURFTRAK sets SB_ENABLE (a reset parameter): DENIED while armed, ACCEPTED
disarmed; every other mode UNSUPPORTED, with a STATUSTEXT. AVAILABLE_MODES / CURRENT_MODE on
request (:data:`.gcs_services.MODES`).

The small services, by :mod:`.gcs_services` (:attr:`GcsPort.services`): MAVLink FTP of the
parameter file ``@PARAM/param.pck`` (:mod:`.mavftp`), TIMESYNC, SYSTEM_TIME, and the mission
protocol and the geodetic origin (:mod:`.gcs_mission`: one mission held, uploaded, downloaded,
stored; SET_GPS_GLOBAL_ORIGIN, MAV_CMD_DO_SET_MISSION_CURRENT, REQUEST_MESSAGE 49).

GCS_REQ_SIGN = 1 refuses every unsigned command (PARAM_SET, COMMAND_LONG/INT, SET_MODE,
mission writes: :data:`COMMAND_IDS`) with a refusal reply (the signing: :mod:`.gcs_signing`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from autopilot.params import PARAM_TABLE, ParamError

from .gcs_receive import LIMIT_TEXT_S, source_of
from .mavlink_codec import AUTOPILOT_SYSID, mavlink
from .vehicle_modes import SUB_ALT_HOLD, SUB_AUTO, SUB_GUIDED, SUB_SURFTRAK, mode_name, vehicle_mode

__all__ = ["GcsCommands", "GcsCommandHandler", "GuidedTarget", "COMMAND_IDS"]

_NAMES = list(PARAM_TABLE)
_INDEX = {n: i for i, n in enumerate(_NAMES)}
#: the commands GCS_REQ_SIGN = 1 refuses unsigned (everything that changes the vehicle)
COMMAND_IDS = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in (
    "PARAM_SET", "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "MISSION_COUNT", "MISSION_ITEM",
    "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_WRITE_PARTIAL_LIST", "SETUP_SIGNING", "PARAM_MAP_RC")
    if hasattr(mavlink, f"MAVLINK_MSG_ID_{n}"))


def _f32_shortest(v: float) -> float:
    """A float32 value as the shortest decimal that maps to it (0.01f -> 0.01)."""
    if not math.isfinite(v):
        return v
    return float(np.format_float_scientific(np.float32(v), unique=True))


class GcsCommands(NamedTuple):
    """What a ground station may do, as callbacks into the runtime."""

    arm: Callable[[bool], tuple[bool, str]]  # (force) -> (ok, why not)
    disarm: Callable[[str], None]  # (reason)
    #: (name, value[, source, deny]) -> (ok, text); ``source``: who asks (recorded in the
    #: parameter changes), ``deny``: a reason to refuse it whatever the value (recorded too)
    set_param: Callable[..., tuple[bool, str]]
    get_param: Callable[[str], float]
    heard: Callable[[], None]  # a GCS HEARTBEAT arrived (the GCS-lost failsafe's clock)
    event: Callable[[int, str], None]  # (severity, text): every STATUSTEXT is also logged
    #: the flight's modes (issue 25; the 3-D autopilot's, None: a vehicle without them):
    #: ``fly(what, arg) -> (ok, why not)`` with what "auto" (DO_SET_MODE AUTO, arg None),
    #: "start" (MAV_CMD_MISSION_START, arg (first, last)), "guided" (arg None: loiter where the
    #: vehicle is; else :class:`GuidedTarget`)
    fly: Callable[[str, object], tuple[bool, str]] | None = None


class GuidedTarget(NamedTuple):
    """A GUIDED target as a ground station sends it: latitude, longitude [deg] and the
    altitude's frame (MAV_FRAME) and value z [m] (NaN: keep the vehicle's vertical mode)."""

    lat_deg: float
    lon_deg: float
    frame: int
    z_m: float


class GcsCommandHandler:
    """The parameter protocol, the commands and the modes of the ground-station port
    (a part of :class:`.gcs_port.GcsPort`, which holds the state these methods use: the
    endpoint ``ep``, the callbacks ``cmd``, ``status``, and the counters it sets up)."""

    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, AUTOPILOT_SYSID) and tc in (0, self.ep.mav.srcComponent)

    def param_error(self, m, addr, error: int, name: str | None = None, index: int = -1) -> None:
        """PARAM_ERROR (common.xml 345) to the sender of ``m``."""
        pid = (name if name is not None else m.param_id)[:16]
        self.send(mavlink.MAVLink_param_error_message(
            m.get_srcSystem(), m.get_srcComponent(), pid.encode(), int(index), int(error)),
            [addr])

    def param_value(self, name: str):
        d = PARAM_TABLE[name]
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if d.type == "int" else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(
            name.encode(), float(self.cmd.get_param(name)), ptype, len(_NAMES), _INDEX[name])

    def _unsigned_refused(self, m, addr) -> bool:
        """GCS_REQ_SIGN = 1 and ``m`` is an unsigned command (:data:`COMMAND_IDS`): refused
        with its refusal reply (PARAM_ERROR PERMISSION_DENIED and the unchanged PARAM_VALUE,
        COMMAND_ACK DENIED, MISSION_ACK DENIED), a rate-limited STATUSTEXT, counted; a refused
        PARAM_SET is recorded as a parameter change refused. True if refused."""
        M = mavlink
        mid = m.get_msgId()
        if mid not in COMMAND_IDS or getattr(m, "_signed", False) or \
                not self.cmd.get_param("GCS_REQ_SIGN"):
            return False
        self.rx_limit["unsigned_refused"] += 1
        src = source_of(addr, m)
        self.statustext(M.MAV_SEVERITY_WARNING,
                        f"unsigned {m.get_type()} from {src} refused: GCS_REQ_SIGN = 1"[:100],
                        key="unsigned", min_interval=LIMIT_TEXT_S)
        ss, sc = m.get_srcSystem(), m.get_srcComponent()
        if mid == M.MAVLINK_MSG_ID_PARAM_SET:
            name = m.param_id
            if name in PARAM_TABLE:
                self.cmd.set_param(name, _f32_shortest(m.param_value), src,
                                   "unsigned: GCS_REQ_SIGN = 1")
                self.param_error(m, addr, M.MAV_PARAM_ERROR_PERMISSION_DENIED, name,
                                 _INDEX[name])
                self.send(self.param_value(name), [addr])
            else:
                self.param_error(m, addr, M.MAV_PARAM_ERROR_PERMISSION_DENIED)
        elif mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            self.send(M.MAVLink_command_ack_message(m.command, M.MAV_RESULT_DENIED, 0, 0, ss, sc),
                      [addr])
        elif mid == M.MAVLINK_MSG_ID_SET_MODE:
            self.send(M.MAVLink_command_ack_message(M.MAVLINK_MSG_ID_SET_MODE,
                                                    M.MAV_RESULT_DENIED, 0, 0, ss, sc), [addr])
        elif mid != M.MAVLINK_MSG_ID_SETUP_SIGNING:  # mission writes
            self.send(M.MAVLink_mission_ack_message(ss, sc, M.MAV_MISSION_DENIED,
                                                    getattr(m, "mission_type", 0)), [addr])
        return True

    def _handle(self, m, addr) -> None:
        mid = m.get_msgId()
        M = mavlink
        if mid in COMMAND_IDS and self._unsigned_refused(m, addr):
            return
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if m.type == M.MAV_TYPE_GCS:  # a ground station is there (FS_GCS_TMO_S)
                self.heard_any = True
                self.cmd.heard()
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(m):  # the requester's one stream (re)starts: paced by tick()
                self.params_out.request_list(addr)
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if not self._for_us(m):
                return
            name = _NAMES[m.param_index] if 0 <= m.param_index < len(_NAMES) else (
                m.param_id if m.param_index < 0 else None)
            if name in PARAM_TABLE:
                self.params_out.request_read(addr, name)  # answered by tick()
            else:
                self.param_error(m, addr, M.MAV_PARAM_ERROR_DOES_NOT_EXIST, m.param_id,
                                 max(-1, min(32767, m.param_index)))
                self.statustext(M.MAV_SEVERITY_WARNING,
                                f"unknown parameter {m.param_id!r} / index {m.param_index}",
                                key="param_unknown", min_interval=LIMIT_TEXT_S)
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_SET:
            if not self._for_us(m):
                return
            name = m.param_id
            if name not in PARAM_TABLE:
                self.param_error(m, addr, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
                self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {name!r}",
                                key="param_unknown", min_interval=LIMIT_TEXT_S)
                return
            value = _f32_shortest(m.param_value)
            try:
                PARAM_TABLE[name].check(value)
                error = M.MAV_PARAM_ERROR_PERMISSION_DENIED  # if refused: not now (armed, ...)
            except ParamError:
                error = M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
            ok, text = self.cmd.set_param(name, value, source_of(addr, m))
            if not ok:
                self.param_error(m, addr, error, name, _INDEX[name])
                # the same refusal repeated (a flood, a station's retries) is said once per
                # LIMIT_TEXT_S; every one is recorded by set_param
                self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET refused: {text}",
                                key="refused_repeat"
                                if self._last_refusal == (name, value) else None,
                                min_interval=LIMIT_TEXT_S)
                self._last_refusal = (name, value)
            elif text:
                self.statustext(M.MAV_SEVERITY_INFO, text)
            self.send(self.param_value(name))  # to every GCS (all keep their tables in sync)
            if addr not in self.destinations():
                self.send(self.param_value(name), [addr])
            return
        if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            if self._for_us(m):
                if mid == M.MAVLINK_MSG_ID_COMMAND_LONG:
                    p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
                    frame = None
                else:  # x, y: int32 (position commands: degE7); as floats for the rest
                    p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
                    frame = int(m.frame)
                res = self.command(m.command, p, addr, frame)
                self.send(M.MAVLink_command_ack_message(
                    m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent()), [addr])
            return
        if mid == M.MAVLINK_MSG_ID_SET_MODE:
            if m.target_system in (0, AUTOPILOT_SYSID):
                res = self.set_mode(m.base_mode, m.custom_mode)
                self.send(M.MAVLink_command_ack_message(
                    M.MAVLINK_MSG_ID_SET_MODE, res, 0, 0, m.get_srcSystem(),
                    m.get_srcComponent()), [addr])
            return
        if mid == M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM:
            if self._for_us(m):
                self.request_data_stream(m.req_stream_id, m.req_message_rate, m.start_stop)
            return
        if self.services.handle(m, addr):  # FTP, TIMESYNC, SYSTEM_TIME, missions
            return
        # Everything else a GCS may send is ignored.

    def set_mode(self, base_mode: float, custom: float) -> int:
        """DO_SET_MODE / SET_MODE: the mode the vehicle is in is ACCEPTED; ALT_HOLD <->
        SURFTRAK is SB_ENABLE (refused while armed: a reset parameter); anything else is
        UNSUPPORTED. The control law is CTRL_TYPE, never a mode."""
        M = mavlink
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.statustext(M.MAV_SEVERITY_WARNING,
                            "set mode: custom modes only (ALT_HOLD 2, SURFTRAK 21)")
            return M.MAV_RESULT_DENIED
        if not math.isfinite(custom) or custom != int(custom) or not 0 <= custom < 2**32:
            self.statustext(M.MAV_SEVERITY_WARNING, f"set mode: bad custom mode {custom!r}")
            return M.MAV_RESULT_DENIED
        want = int(custom)
        cur = vehicle_mode(self.status())
        if want == cur:
            return M.MAV_RESULT_ACCEPTED
        if want in (SUB_AUTO, SUB_GUIDED):  # the flight's modes (docs/missions.md)
            return self._fly("auto" if want == SUB_AUTO else "guided", None, mode_name(want))
        if want not in (SUB_ALT_HOLD, SUB_SURFTRAK):
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"mode {mode_name(want)} unsupported (law: CTRL_TYPE)")
            return M.MAV_RESULT_UNSUPPORTED
        if cur not in (SUB_ALT_HOLD, SUB_SURFTRAK):  # a failsafe action flies the vehicle
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"mode {mode_name(want)} refused: failsafe {mode_name(cur)} active "
                            f"(re-arming clears latched failsafes)")
            return M.MAV_RESULT_DENIED
        ok, text = self.cmd.set_param("SB_ENABLE", 1.0 if want == SUB_SURFTRAK else 0.0)
        if not ok:
            self.statustext(M.MAV_SEVERITY_WARNING, f"mode {mode_name(want)} refused: {text}")
            return M.MAV_RESULT_DENIED
        self.send(self.param_value("SB_ENABLE"))
        self.send(self.heartbeat())
        return M.MAV_RESULT_ACCEPTED

    def _fly(self, what: str, arg: object, name: str) -> int:
        """A flight mode asked (:attr:`GcsCommands.fly`): ACCEPTED, else DENIED with a
        STATUSTEXT naming why; UNSUPPORTED by a vehicle without them (the 2-D autopilot)."""
        M = mavlink
        fly = getattr(self.cmd, "fly", None)
        if fly is None:
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"{name} unsupported: a 3-D vehicle flies missions (--model 6dof)")
            return M.MAV_RESULT_UNSUPPORTED
        ok, why = fly(what, arg)
        if not ok:
            self.statustext(M.MAV_SEVERITY_WARNING, f"{name} refused: {why}"[:150])
            return M.MAV_RESULT_DENIED
        self.send(self.heartbeat())
        return M.MAV_RESULT_ACCEPTED

    def _reposition(self, p, frame: int | None) -> int:
        """MAV_CMD_DO_REPOSITION (192): a GUIDED target (param5/6 latitude, longitude: degrees
        in COMMAND_LONG, degE7 in COMMAND_INT; param7 the altitude in ``frame``, MAV_FRAME_GLOBAL
        for COMMAND_LONG). Outside GUIDED it needs param2's CHANGE_MODE flag (ArduPilot's rule)."""
        M = mavlink
        flags = p[1]
        in_guided = vehicle_mode(self.status()) == SUB_GUIDED
        change = (math.isfinite(flags) and flags == int(flags)
                  and int(flags) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE)
        if not (in_guided or change):
            self.statustext(M.MAV_SEVERITY_WARNING, "DO_REPOSITION refused: not in GUIDED and "
                            "param2 has no CHANGE_MODE flag")
            return M.MAV_RESULT_DENIED
        lat, lon = p[4], p[5]
        if frame is None:
            frame = M.MAV_FRAME_GLOBAL
        elif frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                       M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_FRAME_GLOBAL,
                       M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT):
            lat, lon = lat * 1e-7, lon * 1e-7  # COMMAND_INT: degE7
        else:
            self.statustext(M.MAV_SEVERITY_WARNING, f"DO_REPOSITION refused: frame {frame} is "
                            "not a global frame")
            return M.MAV_RESULT_DENIED
        return self._fly("guided", GuidedTarget(float(lat), float(lon), int(frame),
                                                float(p[6])), "GUIDED")

    def command(self, cmd: int, p, addr, frame: int | None = None) -> int:
        """The MAV_RESULT of command ``cmd`` (params ``p``; ``frame``: COMMAND_INT's, None for
        COMMAND_LONG), its answers sent."""
        M = mavlink
        if cmd == M.MAV_CMD_MISSION_START:
            return self._fly("start", (p[0], p[1]), "MISSION_START")
        if cmd == M.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, frame)
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                ok, text = self.cmd.arm(p[1] == 21196.0)
                if not ok:
                    self.statustext(M.MAV_SEVERITY_WARNING, f"arming denied: {text}")
                    return M.MAV_RESULT_DENIED
                return M.MAV_RESULT_ACCEPTED
            if p[0] == 0.0:
                self.cmd.disarm("GCS command")
                return M.MAV_RESULT_ACCEPTED
            return M.MAV_RESULT_DENIED
        if cmd == M.MAV_CMD_DO_SET_MODE:
            return self.set_mode(p[0], p[1])
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.set_message_interval(int(p[0]), p[1])
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            self.send(self.message_interval(int(p[0])), [addr])
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
            cmd == M.MAV_CMD_REQUEST_MESSAGE and int(p[0]) == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        ):
            self.send(self.autopilot_version(), [addr])
            return M.MAV_RESULT_ACCEPTED
        res = self.services.command(cmd, p, addr)  # home, time, modes (gcs_services)
        if res is not None:
            return res
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            want = int(p[0])
            if want == M.MAVLINK_MSG_ID_HEARTBEAT:
                self.send(self.heartbeat(), [addr])
            elif want == M.MAVLINK_MSG_ID_SYS_STATUS:
                self.send(self.sys_status(), [addr])
            else:
                return M.MAV_RESULT_UNSUPPORTED
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    def autopilot_version(self):
        """AUTOPILOT_VERSION: the capabilities that are true (MAVLink 2, COMMAND_INT, FTP: the
        parameter file, MISSION_INT: the mission answers, float parameters, C-cast)."""
        M = mavlink
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_FTP
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
        return M.MAVLink_autopilot_version_message(
            caps, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18)
