"""The ground station's telemetry (a part of :mod:`.gcs_port`): the status snapshot
(:class:`GcsStatus`), the messages made from it, their schedule and their rates.

Telemetry (to every GCS peer heard from in the last 30 s, as ``udpin``, and to ``--gcs-target``
addresses, as PX4's ``udp remote 14550``), on the runtime's clock (simulation time in lockstep,
so a lockstep run with a fixed target gives an identical tlog; wall time otherwise). With no
destination at all the messages are still packed at their rates and written to the tlog (not
sent): the tlog always holds the telemetry.

==========================  =====  ==============================================================
message (rate key)          rate   content
==========================  =====  ==============================================================
HEARTBEAT                   1 Hz   MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, base_mode
                                   CUSTOM_MODE_ENABLED | AUTO_ENABLED | SAFETY_ARMED (when armed),
                                   custom_mode = what the vehicle does, in ArduSub's numbers
                                   (:func:`vehicle_mode`: 2 ALT_HOLD = the configured depth path,
                                   21 SURFTRAK = bottom following, 9 SURFACE = the surfacing
                                   failsafe, 0 STABILIZE = the level-pitch failsafe), system_status
                                   STANDBY (disarmed) / ACTIVE (armed) / CRITICAL (failsafe)
SYS_STATUS                  1 Hz   load = busy fraction of the control loop (permille; 0 in
                                   lockstep, where the loop runs flat out and the tlog must
                                   not depend on the machine);
                                   errors_count1 = plant-port frames undecodable (garbage,
                                   truncated, bad CRC, unknown id), errors_count2 = plant-port
                                   samples invalid (non-finite, out of range, wrong frame, foreign
                                   source), errors_count3 = plant-port samples with time repeated
                                   or going backwards, errors_count4 = bad input on the GCS port
                                   (all kinds, refused unsigned packets included), errors_comm =
                                   their sum, drop_rate_comm = dropped / received datagrams on the
                                   plant port [c%]
NAMED_VALUE_INT SIG_REFUSE  1 Hz   (signing only) packets refused on the GCS port for a missing
   (SIG_REFUSE)                    or bad signature, since start
ATTITUDE                    10 Hz  roll, pitch, yaw and their rates: the 6-DOF sample's phi,
                                   theta, psi, p, q, r (3-D loop); the vertical plane's theta, q
                                   (roll = yaw = 0, their rates 0)
LOCAL_POSITION_NED          10 Hz  x, y, z and the NED velocity (the body velocity u, v, w
                                   rotated by phi, theta, psi; vertical plane: y = vy = 0, the
                                   earth-frame velocity of (1))
GLOBAL_POSITION_INT         3 Hz   (with a geodetic origin only) lat, lon of LOCAL_POSITION_NED's
                                   x, y, z at the origin (:mod:`autopilot.geodetic`), alt, depth
                                   as relative_alt, the NED velocity, hdg (:mod:`.gcs_geo`)
VFR_HUD                     10 Hz  airspeed = u, groundspeed, heading = psi, throttle 0, alt = -z
                                   (depth as a negative altitude, as ArduSub), climb = -vz
DISTANCE_SENSOR             3 Hz   the estimated altitude above the seabed (the seabed terms'
                                   alt_hat of the last step, bottom following only; none sent
                                   while unknown), min / max = SB_R_MIN_M / SB_R_MAX_M
MISSION_CURRENT             1 Hz   seq, total, mission_state, mission_mode of the held mission
                                   (:mod:`.gcs_mission`)
NAMED_VALUE_FLOAT FIN_CMD,  10 Hz  fin command delta_c sent, fin angle delta reported [rad]
  FIN_ANG (FIN)
NAMED_VALUE_FLOAT Z_E, V_E  10 Hz  guidance errors z_e [m], v_e [rad]
  (GUID)
DEBUG_FLOAT_ARRAY GUID_ERR  10 Hz  array_id 1: x_e, z_e, v_e, q_e, s, v_v, q_d, E_hat
  (GUID_ERR)
STATUSTEXT                  event  arming, failsafe, parameter refusals, bad input (rate-limited)
==========================  =====  ==============================================================

Rates, per message (for every GCS at once: the autopilot has one telemetry schedule):
MAV_CMD_SET_MESSAGE_INTERVAL (param1 message id, param2 interval [us]: -1 stop, 0 default) and
MAV_CMD_GET_MESSAGE_INTERVAL (answered with MESSAGE_INTERVAL: -1 stopped, 0 not sent by this
autopilot); legacy REQUEST_DATA_STREAM by ArduPilot's stream ids (:data:`DATA_STREAMS`).
NAMED_VALUE_FLOAT (251) sets FIN and GUID together. At most :func:`max_rate_hz` (50 Hz, and
never above CTRL_RATE_HZ: telemetry goes out from the control step); a faster interval is
DENIED, a faster data stream rate is cut to the bound (REQUEST_DATA_STREAM has no answer; a
STATUSTEXT says so). HEARTBEAT cannot be stopped.

SYS_STATUS has no geofence: MAV_SYS_STATUS_GEOFENCE is not present, not enabled and healthy
(MAVProxy reads a clear health bit as "fence breach").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

from . import gcs_geo
from .gcs_geo import DISTANCE_MAX_CM, NavSnapshot
from .mavlink_codec import BadInput, Sample3, mavlink
from .vehicle_modes import vehicle_mode

__all__ = ["GcsStatus", "GcsTelemetry", "TELEMETRY", "FAST_KEYS", "MAX_TELEMETRY_HZ",
           "MESSAGE_KEYS", "DATA_STREAMS", "max_rate_hz", "nav_snapshot"]

#: rate key -> default rate [Hz] (the fast group's rate is set by --telemetry-hz); SIG_REFUSE
#: only with signing. The map's messages at ArduSub's default stream rates (SRn_POSITION 3 Hz,
#: SRn_EXTRA2 10 Hz, SRn_EXTRA3 3 Hz); MISSION_CURRENT with SYS_STATUS (EXTENDED_STATUS) at 1 Hz
TELEMETRY = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "SIG_REFUSE": 1.0, "ATTITUDE": 10.0,
             "LOCAL_POSITION_NED": 10.0, "FIN": 10.0, "GUID": 10.0, "GUID_ERR": 10.0,
             "GLOBAL_POSITION_INT": 3.0, "VFR_HUD": 10.0, "DISTANCE_SENSOR": 3.0,
             "MISSION_CURRENT": 1.0}
FAST_KEYS = ("ATTITUDE", "LOCAL_POSITION_NED", "FIN", "GUID", "GUID_ERR")
#: the telemetry rate bound [Hz] (also never above CTRL_RATE_HZ: :func:`max_rate_hz`)
MAX_TELEMETRY_HZ = 50.0
#: MAVLink message id -> the rate keys that send it (SET/GET_MESSAGE_INTERVAL)
MESSAGE_KEYS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: ("HEARTBEAT",),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: ("SYS_STATUS",),
    mavlink.MAVLINK_MSG_ID_ATTITUDE: ("ATTITUDE",),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: ("LOCAL_POSITION_NED",),
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: ("FIN", "GUID"),
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT: ("SIG_REFUSE",),
    mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY: ("GUID_ERR",),
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: ("GLOBAL_POSITION_INT",),
    mavlink.MAVLINK_MSG_ID_VFR_HUD: ("VFR_HUD",),
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: ("DISTANCE_SENSOR",),
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: ("MISSION_CURRENT",),
}
#: REQUEST_DATA_STREAM: ArduPilot's stream ids -> rate keys, as ArduPilot's GCS_MAVLink stream
#: tables put the messages (HEARTBEAT is in no stream; the streams not listed hold nothing this
#: autopilot sends). RAW_CONTROLLER: the controller's own values (fin command and angle,
#: guidance errors).
DATA_STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "SIG_REFUSE", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("DISTANCE_SENSOR",),
    mavlink.MAV_DATA_STREAM_RAW_CONTROLLER: ("FIN", "GUID", "GUID_ERR"),
}
DATA_STREAMS[mavlink.MAV_DATA_STREAM_ALL] = tuple(k for v in DATA_STREAMS.values() for k in v)
#: the rate keys of the map's messages (:mod:`.gcs_geo`'s builders of a NavSnapshot)
_MAP_KEYS = frozenset(("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "VFR_HUD",
                       "DISTANCE_SENSOR"))


class GcsStatus(NamedTuple):
    """What the ground station is told: a snapshot the loop builds when telemetry is due."""

    armed: bool
    nav_lost: bool  # the runtime's sensor failsafe (no valid navigation)
    critical: bool  # nav_lost or a supervisor trigger active
    ctrl_type: int  # CTRL_TYPE (custom mode)
    plant_bad: Mapping[str, int]  # bad input on the plant port by kind (BadInput)
    plant_datagrams: int
    plant_dropped: int  # datagrams or samples dropped on the plant port
    load: float | None  # busy fraction of the control loop; None in lockstep (tlog reproducible)
    sample: Any  # the last valid navigation sample (mavlink_codec.Sample) or None
    cmd: float  # rad, fin command sent
    fin_angle: float  # rad, fin angle reported
    diag: Any  # autopilot.core.Diagnostics of the last step or None
    s: float  # path parameter
    sb_enable: int = 0  # SB_ENABLE: bottom following (the path source)
    action: int = 0  # the supervisor's action of the active triggers (supervisor.Action)
    #: the flight code flies the held mission (AUTO): MISSION_CURRENT mission_mode 1 (else 2);
    #: armed in AUTO, the mission cannot change (uploads, clear, the origin: refused)
    auto_mode: bool = False
    #: MISSION_STATE the flight code reports (ACTIVE, PAUSED, COMPLETE, ...); 0 (UNKNOWN): the
    #: port's own: NO_MISSION without items, ACTIVE armed in AUTO, NOT_STARTED otherwise
    mission_state: int = 0
    #: the flight code flies to a single target (GUIDED: HEARTBEAT custom_mode 4)
    guided_mode: bool = False


def max_rate_hz(ctrl_rate_hz: float) -> float:
    """The fastest telemetry rate [Hz]: MAX_TELEMETRY_HZ, never above the control rate (the
    loop sends telemetry from its step)."""
    return min(MAX_TELEMETRY_HZ, float(ctrl_rate_hz))


def nav_snapshot(smp: Any, ms: int, diag: Any = None) -> NavSnapshot | None:
    """The map's :class:`.gcs_geo.NavSnapshot` of a navigation sample at ``ms`` [ms since boot]
    (None without a sample): a 6-DOF :class:`.mavlink_codec.Sample3` as it is (the NED velocity
    is the body velocity rotated by phi, theta, psi), the vertical plane's sample with y = 0,
    roll = yaw = 0. ``altitude_m``: the seabed terms' alt_hat of ``diag`` (NaN without)."""
    if smp is None:
        return None
    sb = getattr(diag, "sb", None)
    alt = math.nan if sb is None else sb.alt_hat
    if isinstance(smp, Sample3):
        cf, sf = math.cos(smp.phi), math.sin(smp.phi)
        ct, st = math.cos(smp.theta), math.sin(smp.theta)
        cp, sp = math.cos(smp.psi), math.sin(smp.psi)
        u, v, w = smp.u, smp.v, smp.w  # R = Rz(psi) Ry(theta) Rx(phi), body -> NED
        vx = ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w
        vy = ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w
        vz = -st * u + sf * ct * v + cf * ct * w
        return NavSnapshot(ms, smp.x, smp.y, smp.z, vx, vy, vz, smp.phi, smp.theta, smp.psi,
                           smp.p, smp.q, smp.r, u, alt)
    ct, st = math.cos(smp.theta), math.sin(smp.theta)
    return NavSnapshot(ms, smp.x, 0.0, smp.z, smp.u * ct + smp.w * st, 0.0,
                       -smp.u * st + smp.w * ct, 0.0, smp.theta, 0.0, 0.0, smp.q, 0.0, smp.u, alt)


class GcsTelemetry:
    """The telemetry of the ground-station port and its rates
    (a part of :class:`.gcs_port.GcsPort`, which holds the state these methods use: the
    endpoint ``ep``, the callbacks ``cmd``, ``status``, and the counters it sets up)."""

    _nav_memo: tuple | None = None  # (snapshot, ms, its NavSnapshot): :meth:`_nav`

    # --- telemetry ---------------------------------------------------------------------
    def heartbeat(self, ap: GcsStatus | None = None):
        ap = ap or self.status()
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if ap.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.critical:
            status = mavlink.MAV_STATE_CRITICAL
        elif ap.armed:
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_GENERIC, base,
            vehicle_mode(ap), status, 3,
        )

    def sys_status(self, ap: GcsStatus | None = None):
        """SYS_STATUS (module docstring's table; the geofence: not present, healthy)."""
        ap = ap or self.status()
        c = ap.plant_bad
        e1 = c[BadInput.GARBAGE] + c[BadInput.TRUNCATED] + c[BadInput.BAD_CRC] + \
            c[BadInput.UNKNOWN_ID] + c[BadInput.BAD_SIGNATURE]
        e2 = c[BadInput.INVALID] + c[BadInput.UNEXPECTED]
        e3 = c[BadInput.TIME]
        e4 = self.ep.decoder.bad_total
        sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_AHRS
                   | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
        health = sensors
        if ap.nav_lost:
            health &= ~(mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_AHRS)
        enabled = sensors if ap.armed else (sensors & ~mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
        # no geofence: not present, not enabled, and healthy (not breached): MAVProxy's fence
        # module reads a clear health bit as "fence breach" whatever the other two say
        health |= mavlink.MAV_SYS_STATUS_GEOFENCE
        dg = max(1, ap.plant_datagrams)
        drop = min(10000, int(10000 * ap.plant_dropped / dg))
        sat = lambda v: min(int(v), 65535)  # noqa: E731
        return mavlink.MAVLink_sys_status_message(
            sensors, enabled, health, 0 if ap.load is None else min(1000, int(1000 * ap.load)),
            65535, -1, -1,
            drop, sat(e1 + e2 + e3 + e4), sat(e1), sat(e2), sat(e3), sat(e4), 0, 0, 0,
        )

    def _nav(self, ms: int, ap: GcsStatus) -> NavSnapshot | None:
        """The snapshot's :func:`nav_snapshot` (made once per snapshot and time)."""
        memo = self._nav_memo
        if memo is None or memo[0] is not ap or memo[1] != ms:
            memo = self._nav_memo = (ap, ms, nav_snapshot(ap.sample, ms, ap.diag))
        return memo[2]

    def fast(self, key: str, ms: int, ap: GcsStatus):
        if key == "MISSION_CURRENT":
            return [self.services.mission.mission_current(ap)]
        if key in _MAP_KEYS:
            nav = self._nav(ms, ap)
            if nav is None:
                return []
            if key == "ATTITUDE":
                return [gcs_geo.attitude(nav)]
            if key == "LOCAL_POSITION_NED":
                return [gcs_geo.local_position_ned(nav)]
            if key == "VFR_HUD":
                return [gcs_geo.vfr_hud(nav)]
            if key == "GLOBAL_POSITION_INT":
                origin = self.services.mission.origin
                return [] if origin is None else [gcs_geo.global_position_int(origin, nav)]
            if not math.isfinite(nav.altitude_m):  # DISTANCE_SENSOR: unknown, not sent
                return []
            lo, hi = (min(DISTANCE_MAX_CM, max(0, round(self.cmd.get_param(n) * 100.0)))
                      for n in ("SB_R_MIN_M", "SB_R_MAX_M"))
            return [gcs_geo.distance_sensor_down(nav, min(lo, hi), hi)]
        if key == "FIN":
            return [mavlink.MAVLink_named_value_float_message(ms, b"FIN_CMD", ap.cmd),
                    mavlink.MAVLink_named_value_float_message(ms, b"FIN_ANG", ap.fin_angle)]
        if key == "GUID":
            d = ap.diag
            if d is None:
                return []
            g = d.g
            return [
                mavlink.MAVLink_named_value_float_message(ms, b"Z_E", g.z_e),
                mavlink.MAVLink_named_value_float_message(ms, b"V_E", g.v_e),
            ]
        if key == "GUID_ERR":
            d = ap.diag
            if d is None:
                return []
            g = d.g
            data = [g.x_e, g.z_e, g.v_e, g.q_e, ap.s, g.v_v, g.q_d, d.E_hat]
            return [mavlink.MAVLink_debug_float_array_message(
                ms * 1000, b"GUID_ERR", 1, data + [0.0] * (58 - len(data)))]
        if key == "SIG_REFUSE":
            n = min(self.ep.decoder.counts[BadInput.BAD_SIGNATURE], 2**31 - 1)
            return [mavlink.MAVLink_named_value_int_message(ms, b"SIG_REFUSE", n)]
        return []

    def telemetry(self, now_us: int, schedule: dict[str, int] | None = None,
                  keys=None) -> None:
        """Send what is due at ``now_us`` on the caller's clock (``schedule``: due times)."""
        own = schedule is None and keys is None
        if own and now_us < self._next_due:
            return  # nothing due yet: what the full pass would conclude
        dests = self.destinations()  # none: into the tlog only (the tlog holds the telemetry)
        due = self.due if schedule is None else schedule
        ms = int(now_us // 1000) & 0xFFFFFFFF
        out = []
        snap = None
        rates = self.rates
        for key in keys or rates:
            rate = rates.get(key, 0.0)
            if rate <= 0.0:  # stopped (SET_MESSAGE_INTERVAL -1, REQUEST_DATA_STREAM stop)
                due.pop(key, None)
                continue
            nxt = due.get(key)
            if nxt is not None and now_us < nxt:
                continue
            period = int(round(1e6 / rate))
            due[key] = now_us + period if nxt is None or now_us - nxt >= period else nxt + period
            if snap is None:
                snap = self.status()
                self.services.mission.observe(snap)  # armed in AUTO or not (the resume flag)
            if key == "HEARTBEAT":
                out.append(self.heartbeat(snap))
            elif key == "SYS_STATUS":
                out.append(self.sys_status(snap))
            else:
                out.extend(self.fast(key, ms, snap))
        if own:  # every running key has a due time now: the earliest one gates the next call
            self._next_due = min(due.values(), default=now_us + 1_000_000)
        if out:  # the own schedule (the runtime's clock) goes into the tlog even unsent; the
            # wall-clock failsafe schedule does not (a lockstep tlog must not depend on it)
            self.send(out, dests, log_only=schedule is None)

    # --- telemetry rates ---------------------------------------------------------------
    def max_rate(self) -> float:
        return max_rate_hz(self.cmd.get_param("CTRL_RATE_HZ"))

    def set_rate(self, keys, hz: float) -> None:
        """Set the rate [Hz] of ``keys`` (0: stopped); they are due at once."""
        for k in keys:
            if k in self.rates:
                self.rates[k] = float(hz)
                self.due.pop(k, None)
        self._next_due = -(1 << 62)

    def set_message_interval(self, msg_id: int, interval_us: float) -> int:
        M = mavlink
        keys = [k for k in MESSAGE_KEYS.get(msg_id, ()) if k in self.rates]
        if not keys:
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"message interval: message {msg_id} is not telemetry here")
            return M.MAV_RESULT_DENIED
        name = M.mavlink_map[msg_id].msgname
        if interval_us == 0:
            for k in keys:
                self.set_rate((k,), self.default_rates[k])
            return M.MAV_RESULT_ACCEPTED
        if interval_us < 0:
            if keys == ["HEARTBEAT"]:
                self.statustext(M.MAV_SEVERITY_WARNING, "HEARTBEAT cannot be stopped")
                return M.MAV_RESULT_DENIED
            self.set_rate(keys, 0.0)
            return M.MAV_RESULT_ACCEPTED
        hz = 1e6 / interval_us
        bound = self.max_rate()
        if not math.isfinite(hz) or hz > bound * (1 + 1e-9):
            self.statustext(M.MAV_SEVERITY_WARNING,
                            f"{name} at {hz:.4g} Hz refused: at most {bound:g} Hz "
                            f"(interval >= {int(math.ceil(1e6 / bound))} us)")
            return M.MAV_RESULT_DENIED
        self.set_rate(keys, hz)
        return M.MAV_RESULT_ACCEPTED

    def message_interval(self, msg_id: int):
        """MESSAGE_INTERVAL of ``msg_id``: -1 stopped, 0 not telemetry of this autopilot."""
        keys = [k for k in MESSAGE_KEYS.get(msg_id, ()) if k in self.rates]
        if not keys:
            us = 0
        else:
            hz = max(self.rates[k] for k in keys)
            us = -1 if hz <= 0 else int(round(1e6 / hz))
        return mavlink.MAVLink_message_interval_message(msg_id, us)

    def request_data_stream(self, stream: int, rate_hz: int, start: int) -> None:
        """Legacy REQUEST_DATA_STREAM (ArduPilot's streams, :data:`DATA_STREAMS`): start at
        ``rate_hz`` (cut to the bound) or stop (start_stop 0 or rate 0, as ArduPilot)."""
        keys = [k for k in DATA_STREAMS.get(stream, ()) if k in self.rates]
        if not keys:
            return  # a stream with nothing of this autopilot in it
        hz = float(rate_hz) if start else 0.0
        bound = self.max_rate()
        if hz > bound:
            self.statustext(mavlink.MAV_SEVERITY_WARNING,
                            f"data stream {stream} at {hz:g} Hz: cut to {bound:g} Hz (the bound)",
                            key="stream_bound", min_interval=5.0)
            hz = bound
        self.set_rate(keys, max(0.0, hz))
