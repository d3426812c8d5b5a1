"""The ground-station link of the autopilot runtime (MAVProxy / QGroundControl usable).

The protocol as a ground station sees it is described in docs/gcs.md; in short:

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
ATTITUDE                    10 Hz  pitch = theta, pitchspeed = q (roll = yaw = 0)
LOCAL_POSITION_NED          10 Hz  x, z and the earth-frame velocity of (1) (y = 0)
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

SYS_STATUS has no geofence: MAV_SYS_STATUS_GEOFENCE is not present, not enabled and healthy
(MAVProxy reads a clear health bit as "fence breach").

Modes: the mode is what the vehicle does (above); the control law is the parameter CTRL_TYPE,
not a mode. A mode the vehicle is in: ACCEPTED; ALT_HOLD <-> SURFTRAK sets SB_ENABLE (a reset
parameter): DENIED while armed, ACCEPTED disarmed; every other mode UNSUPPORTED, with a
STATUSTEXT. AVAILABLE_MODES / CURRENT_MODE on request (:data:`.gcs_services.MODES`).

The small services, by :mod:`.gcs_services` (:attr:`GcsPort.services`): MAVLink FTP of the
parameter file ``@PARAM/param.pck`` (:mod:`.mavftp`), TIMESYNC, SYSTEM_TIME, and the missions:
none are held (MISSION_REQUEST_LIST: MISSION_COUNT 0 of its mission_type; an upload: MISSION_ACK
UNSUPPORTED; MISSION_CLEAR_ALL: ACCEPTED; MISSION_SET_CURRENT: MISSION_CURRENT with no mission;
MISSION_REQUEST_INT: INVALID_SEQUENCE). So QGroundControl and MAVProxy do not retry.

Signing (optional, ``--signing-key FILE``): outgoing packets are signed and every unsigned or
badly signed packet is refused (counted as bad_signature, and per source: UDP address and the
header's system/component) before it is looked at; its sender is not a peer and gets nothing.
The count is in SYS_STATUS errors_count4, NAMED_VALUE_INT SIG_REFUSE and summary.json
(``link.gcs.signing_refused``); a STATUSTEXT to the signed GCS at most every
:data:`SIGNING_TEXT_S` s names the source. GCS_REQ_SIGN = 1 refuses every unsigned command
(PARAM_SET, COMMAND_LONG/INT, SET_MODE, mission writes: :data:`COMMAND_IDS`) with a refusal
reply; without a key that makes the link read-only.

Flooding (docs/gcs.md, "Flooding and limits"): the port's work per control tick is bounded. The
loop calls :meth:`GcsPort.tick` once per tick: it sends at most a few PARAM_VALUE of the
parameter stream (:mod:`.param_stream`: one stream per requester, repeated requests coalesce)
and opens a new receive budget: :data:`RX_PACKETS_PER_TICK` MAVLink packets (a datagram counts
at least one) and :data:`RX_BYTES_PER_TICK` bytes (the part of a datagram beyond it is dropped
and counted), of which at most :data:`HEAVY_PER_TICK` are handled messages other than the cheap
ones of :data:`LIGHT_IDS` (a PARAM_SET re-configures the core: about 0.4 ms); decoded messages
over that wait for the next tick, and no datagram is read meanwhile (it waits in the socket).
"""

from __future__ import annotations

import functools
import hashlib
import math
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path as FsPath
from typing import Any, NamedTuple

import numpy as np

from autopilot.params import PARAM_TABLE, ParamError

from .mavlink_codec import AUTOPILOT_SYSID, BadInput, mavlink
from .param_stream import ParamStream, per_tick_for
from .udp import UdpEndpoint
from .vehicle_modes import (  # noqa: F401 (re-exported: the modes live there, gcs_services reads them too)
    SUB_ACRO,
    SUB_ALT_HOLD,
    SUB_MANUAL,
    SUB_MODES,
    SUB_STABILIZE,
    SUB_SURFACE,
    SUB_SURFTRAK,
    mode_name,
    vehicle_mode,
)

__all__ = ["GcsPort", "GcsStatus", "GcsCommands", "load_signing_key", "TELEMETRY",
           "MESSAGE_KEYS", "DATA_STREAMS", "SUB_MODES", "vehicle_mode", "max_rate_hz"]

PEER_TIMEOUT_S = 30.0
MAX_PEERS = 4
#: rate key -> default rate [Hz] (the fast group's rate is set by --telemetry-hz); SIG_REFUSE
#: only with signing
TELEMETRY = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "SIG_REFUSE": 1.0, "ATTITUDE": 10.0,
             "LOCAL_POSITION_NED": 10.0, "FIN": 10.0, "GUID": 10.0, "GUID_ERR": 10.0}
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
}
#: REQUEST_DATA_STREAM: ArduPilot's stream ids -> rate keys (HEARTBEAT is in no stream; the
#: streams not listed hold nothing this autopilot sends). RAW_CONTROLLER: the controller's own
#: values (fin command and angle, guidance errors).
DATA_STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "SIG_REFUSE"),
    mavlink.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED",),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_RAW_CONTROLLER: ("FIN", "GUID", "GUID_ERR"),
}
DATA_STREAMS[mavlink.MAV_DATA_STREAM_ALL] = tuple(k for v in DATA_STREAMS.values() for k in v)

#: a STATUSTEXT on refused unsigned packets at most this often [s]
SIGNING_TEXT_S = 5.0
MAX_REFUSED_SOURCES = 16
_NAMES = list(PARAM_TABLE)
_INDEX = {n: i for i, n in enumerate(_NAMES)}
#: the receive budget of one control tick: MAVLink packets (a datagram counts at least one) ...
RX_PACKETS_PER_TICK = 16
#: ... and bytes (the rest of a datagram beyond it is dropped and counted)
RX_BYTES_PER_TICK = 4096
#: messages other than LIGHT_IDS handled per tick (PARAM_SET, COMMAND_*, SET_MODE, ...)
HEAVY_PER_TICK = 2
#: cheap messages: handled without a reply, or queued (the parameter stream)
LIGHT_IDS = frozenset((
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ, mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
    mavlink.MAVLINK_MSG_ID_TIMESYNC))
#: the commands GCS_REQ_SIGN = 1 refuses unsigned (everything that changes the vehicle)
COMMAND_IDS = frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in (
    "PARAM_SET", "COMMAND_LONG", "COMMAND_INT", "SET_MODE", "MISSION_COUNT", "MISSION_ITEM",
    "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_WRITE_PARTIAL_LIST", "SETUP_SIGNING", "PARAM_MAP_RC")
    if hasattr(mavlink, f"MAVLINK_MSG_ID_{n}"))
#: a STATUSTEXT on over-budget input / unsigned commands refused at most this often [s]
LIMIT_TEXT_S = 1.0


def source_of(addr, m=None) -> str:
    """``HOST:PORT`` of a UDP address, with the MAVLink header's ``sys S comp C`` of ``m``."""
    host = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
    if m is None:
        return host
    return f"{host} sys {m.get_srcSystem()} comp {m.get_srcComponent()}"


def load_signing_key(path: str) -> bytes:
    """A 32-byte key from a file: 32 raw bytes, 64 hex digits, or a passphrase (SHA-256 of it,
    as MAVProxy's ``signing setup PASSPHRASE``)."""
    raw = FsPath(path).read_bytes()
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", "replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    if not text:
        raise ValueError(f"signing key file {path} is empty")
    return hashlib.sha256(text.encode()).digest()


def _f32_shortest(v: float) -> float:
    """A float32 value as the shortest decimal that maps to it (0.01f -> 0.01)."""
    if not math.isfinite(v):
        return v
    return float(np.format_float_scientific(np.float32(v), unique=True))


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


def max_rate_hz(ctrl_rate_hz: float) -> float:
    """The fastest telemetry rate [Hz]: MAX_TELEMETRY_HZ, never above the control rate (the
    loop sends telemetry from its step)."""
    return min(MAX_TELEMETRY_HZ, float(ctrl_rate_hz))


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


class GcsPort:
    """The ground-station port: telemetry from :class:`GcsStatus` snapshots, the parameter and
    command protocols through :class:`GcsCommands`. It knows nothing else of the runtime."""

    def __init__(self, ep: UdpEndpoint, status: Callable[[], GcsStatus], commands: GcsCommands,
                 targets=(), fast_hz: float = 10.0, signing_key: bytes | None = None) -> None:
        self.status = status
        self.cmd = commands
        self.heard_any = False
        self.ep = ep
        self.targets = list(targets)
        self.peers: dict[tuple, float] = {}
        self.rates = dict(TELEMETRY)
        for k in FAST_KEYS:
            self.rates[k] = fast_hz
        if signing_key is None:
            del self.rates["SIG_REFUSE"]
        self.default_rates = dict(self.rates)
        self.logged_counts: dict[str, int] = {}  # packed into the tlog only (no destination)
        #: refused packets (no or bad signature) by source "host:port sys S comp C"
        self.signing_refused: dict[str, int] = {}
        self.due: dict[str, int] = {}
        self._next_due = -(1 << 62)  # earliest due time in self.due (telemetry's fast exit)
        self.sent_counts: dict[str, int] = {}
        self.received = 0
        self._text_last: dict[str, float] = {}
        self._text_id = 0
        self.signing = signing_key is not None
        self._refused_seen = 0
        #: the parameter stream (PARAM_VALUE paced per tick, :meth:`tick`)
        self.params_out = ParamStream(_NAMES, per_tick_for(len(_NAMES),
                                                           commands.get_param("CTRL_RATE_HZ")))
        self._inbox: deque = deque()  # (message, addr) decoded, waiting for the heavy budget
        self._rx_packets = self._rx_bytes = self._rx_heavy = 0  # this tick's
        self._rx_limited = False  # this tick's budget ran out (counted once)
        self._last_refusal: tuple | None = None  # (name, value) of the last PARAM_SET refused
        #: what the receive budget left out (summary.json ``link.gcs.rx_limit``)
        self.rx_limit = {"packets_per_tick": RX_PACKETS_PER_TICK,
                         "bytes_per_tick": RX_BYTES_PER_TICK, "heavy_per_tick": HEAVY_PER_TICK,
                         "ticks_at_limit": 0, "datagrams_cut": 0, "bytes_dropped": 0,
                         "messages_deferred": 0, "unsigned_refused": 0}
        if signing_key is not None:
            s = ep.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = 0
            # 10 us units since 2015-01-01 (MAVLink signing timestamp)
            s.timestamp = int((time.time() - 1420070400) * 1e5)
            s.allow_unsigned_callback = lambda _mav, _msgid: False

    def targets_known(self) -> bool:
        """A ground station is configured or has spoken (the GCS-lost failsafe applies)."""
        return bool(self.targets) or self.heard_any

    # --- sending -----------------------------------------------------------------------
    def destinations(self) -> list:
        now = time.monotonic()
        for a in [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT_S]:
            del self.peers[a]
        return self.targets + [a for a in self.peers if a not in self.targets]

    def send(self, msgs, dests=None, log_only: bool = False) -> None:
        """Pack ``msgs`` (each into the tlog) and send them to ``dests`` (None: every
        destination). With no destination nothing is packed, unless ``log_only`` (telemetry):
        then the messages go into the tlog only."""
        dests = self.destinations() if dests is None else dests
        if not dests and not log_only:
            return
        if not isinstance(msgs, (list, tuple)):
            msgs = (msgs,)
        counts = self.sent_counts if dests else self.logged_counts
        for m in msgs:
            name = m.get_type()
            counts[name] = counts.get(name, 0) + 1
        data = b"".join(self.ep.pack(m) for m in msgs)
        for d in dests:
            self.ep.sendto(data, d)

    def statustext(self, severity: int, text: str, key: str | None = None,
                   min_interval: float = 0.0) -> None:
        """Send a STATUSTEXT (chunked beyond 50 characters); also logged by the runtime."""
        if key is not None and min_interval > 0:
            now = time.monotonic()
            if now - self._text_last.get(key, -1e9) < min_interval:
                return
            self._text_last[key] = now
        self.cmd.event(severity, text)
        if len(text) <= 50:
            self.send(mavlink.MAVLink_statustext_message(severity, text.encode(), 0, 0))
            return
        self._text_id = self._text_id % 65535 + 1
        chunks = [text[i:i + 50] for i in range(0, len(text), 50)]
        self.send([
            mavlink.MAVLink_statustext_message(severity, c.encode(), self._text_id, i)
            for i, c in enumerate(chunks)
        ])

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

    def fast(self, key: str, ms: int, ap: GcsStatus):
        smp = ap.sample
        if key == "ATTITUDE":
            if smp is None:
                return []
            return [mavlink.MAVLink_attitude_message(ms, 0.0, smp.theta, 0.0, 0.0, smp.q, 0.0)]
        if key == "LOCAL_POSITION_NED":
            if smp is None:
                return []
            ct, st = math.cos(smp.theta), math.sin(smp.theta)
            return [mavlink.MAVLink_local_position_ned_message(
                ms, smp.x, 0.0, smp.z, smp.u * ct + smp.w * st, 0.0, -smp.u * st + smp.w * ct)]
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

    # --- receiving ---------------------------------------------------------------------
    def tick(self) -> None:
        """Once per control tick (the loop): send this tick's share of the parameter stream (at
        most ``params_out.per_tick`` PARAM_VALUE, one datagram per requester) and open a new
        receive budget for :meth:`poll`."""
        if self.params_out.pending:
            by_addr: dict = {}
            for addr, name in self.params_out.take():
                by_addr.setdefault(addr, []).append(self.param_value(name))
            for addr, msgs in by_addr.items():
                self.send(msgs, [addr])
        self._rx_packets = self._rx_bytes = self._rx_heavy = 0
        self._rx_limited = False
        if self._inbox:  # deferred last tick: handled now, not when the next datagram comes
            self._drain()

    @property
    def rx_open(self) -> bool:
        """This tick's receive budget is not spent: :meth:`poll` would read the socket (the
        loop leaves the socket out of its wait otherwise, so a flood cannot make it spin)."""
        if self._inbox:
            return self._rx_heavy < HEAVY_PER_TICK
        return self._rx_packets < RX_PACKETS_PER_TICK and self._rx_bytes < RX_BYTES_PER_TICK

    def _at_limit(self) -> None:
        if not self._rx_limited:
            self._rx_limited = True
            self.rx_limit["ticks_at_limit"] += 1

    def poll(self) -> None:
        """Handle what waits on the GCS port (non-blocking) within this tick's budget (module
        doc, "Flooding"): each datagram's messages, the bad input (a rate-limited STATUSTEXT)
        and, with signing, the refused packets by source. What is over the budget waits in the
        socket (whole datagrams) or in the inbox (decoded messages), or, the rest of a datagram
        beyond the byte or packet budget, is dropped and counted (``rx_limit``)."""
        self._drain()
        ep = self.ep
        dec = ep.decoder
        while not self._inbox:
            if self._rx_packets >= RX_PACKETS_PER_TICK or self._rx_bytes >= RX_BYTES_PER_TICK:
                self._at_limit()
                return
            got = ep.recv_limited(RX_PACKETS_PER_TICK - self._rx_packets,
                                  RX_BYTES_PER_TICK - self._rx_bytes)
            if got is None:
                return
            msgs, addr, used, dropped = got
            self._rx_packets += max(1, len(msgs))
            self._rx_bytes += used
            if dropped:
                self._at_limit()
                self.rx_limit["datagrams_cut"] += 1
                self.rx_limit["bytes_dropped"] += dropped
                self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                f"GCS link: over the per-tick budget, {dropped} bytes of a "
                                f"datagram from {source_of(addr)} dropped", key="rx_limit",
                                min_interval=LIMIT_TEXT_S)
            if addr is None:
                continue
            refused = dec.counts[BadInput.BAD_SIGNATURE]
            if msgs:
                self.handle(msgs, addr)
            if self.signing and refused != self._refused_seen:
                self._refused(refused - self._refused_seen, addr, dec.refused_src)
                self._refused_seen = refused
            elif not msgs and dec.last_error:
                self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                f"GCS link: {dec.last_error}"[:100], key="gcs", min_interval=1.0)

    def _refused(self, n: int, addr, src) -> None:
        host = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
        key = f"{host} sys {src[0]} comp {src[1]}" if src else host
        if key not in self.signing_refused and len(self.signing_refused) >= MAX_REFUSED_SOURCES:
            key = "other"
        self.signing_refused[key] = self.signing_refused.get(key, 0) + n
        total = self.ep.decoder.counts[BadInput.BAD_SIGNATURE]
        self.statustext(mavlink.MAV_SEVERITY_WARNING,
                        f"signing: {total} unsigned/bad-signature packets refused, "
                        f"last from {key}", key="signing", min_interval=SIGNING_TEXT_S)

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

    def handle(self, msgs, addr) -> None:
        """The messages of one datagram from ``addr``: the sender becomes a peer, the messages
        are handled in order within this tick's budget (the rest wait for the next tick)."""
        if addr not in self.targets:
            if addr not in self.peers and len(self.peers) >= MAX_PEERS:
                oldest = min(self.peers, key=self.peers.get)
                del self.peers[oldest]
            self.peers[addr] = time.monotonic()
        self._inbox.extend((m, addr) for m in msgs)
        self._drain()

    def _drain(self) -> None:
        """Handle the decoded messages waiting, until the tick's heavy budget is spent."""
        inbox = self._inbox
        while inbox:
            m, addr = inbox[0]
            if m.get_msgId() not in LIGHT_IDS:
                if self._rx_heavy >= HEAVY_PER_TICK:
                    self._at_limit()
                    self.rx_limit["messages_deferred"] += 1
                    return
                self._rx_heavy += 1
            inbox.popleft()
            self.received += 1
            try:
                self._handle(m, addr)
            except Exception as exc:  # noqa: BLE001 - never let a GCS message kill the loop
                self.ep.decoder.bad(BadInput.INVALID, f"{m.get_type()}: {exc!r}")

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
                else:  # x, y: int32 (position commands: degE7); as floats for the rest
                    p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
                res = self.command(m.command, p, addr)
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

    def command(self, cmd: int, p, addr) -> int:
        M = mavlink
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

    @functools.cached_property
    def services(self):
        """The small services (:class:`.gcs_services.GcsServices`: FTP, TIMESYNC,
        SYSTEM_TIME, HOME_POSITION, missions, AVAILABLE_MODES), made on first use."""
        from .gcs_services import GcsServices  # on first use: the FTP server, the modes table

        return GcsServices(self)
