"""The ground-station link of the autopilot runtime (MAVProxy / QGroundControl usable).

Telemetry (to every GCS peer heard from in the last 30 s, as ``udpin``, and to ``--gcs-target``
addresses, as PX4's ``udp remote 14550``), on the runtime's clock (simulation time in lockstep,
so a lockstep run with a fixed target gives an identical tlog; wall time otherwise):

==========================  =====  ==============================================================
message                     rate   content
==========================  =====  ==============================================================
HEARTBEAT                   1 Hz   MAV_TYPE_SUBMARINE, MAV_AUTOPILOT_GENERIC, base_mode
                                   CUSTOM_MODE_ENABLED | AUTO_ENABLED | SAFETY_ARMED (when armed),
                                   custom_mode = CTRL_TYPE (0 backstepping, 1 unsaturated,
                                   2 saturated), system_status STANDBY (disarmed) / ACTIVE (armed) /
                                   CRITICAL (sensor failsafe)
SYS_STATUS                  1 Hz   load = busy fraction of the control loop (permille; 0 in
                                   lockstep, where the loop runs flat out and the tlog must
                                   not depend on the machine);
                                   errors_count1 = plant-port frames undecodable (garbage,
                                   truncated, bad CRC, unknown id), errors_count2 = plant-port
                                   samples invalid (non-finite, out of range, wrong frame, foreign
                                   source), errors_count3 = plant-port samples with time repeated
                                   or going backwards, errors_count4 = bad input on the GCS port
                                   (all kinds), errors_comm = their sum, drop_rate_comm = dropped /
                                   received datagrams on the plant port [c%]
ATTITUDE                    10 Hz  pitch = theta, pitchspeed = q (roll = yaw = 0)
LOCAL_POSITION_NED          10 Hz  x, z and the earth-frame velocity of (1) (y = 0)
NAMED_VALUE_FLOAT FIN_CMD   10 Hz  fin command delta_c sent [rad]
NAMED_VALUE_FLOAT FIN_ANG   10 Hz  fin angle delta reported by the plant [rad]
NAMED_VALUE_FLOAT Z_E, V_E  10 Hz  guidance errors z_e [m], v_e [rad]
DEBUG_FLOAT_ARRAY GUID_ERR  10 Hz  array_id 1: x_e, z_e, v_e, q_e, s, v_v, q_d, E_hat
STATUSTEXT                  event  arming, failsafe, parameter refusals, bad input (rate-limited)
==========================  =====  ==============================================================

Parameter protocol over :data:`autopilot.params.PARAM_TABLE` (PARAM_REQUEST_LIST,
PARAM_REQUEST_READ, PARAM_SET -> PARAM_VALUE). Values are float32 on the wire; integer parameters
are sent as MAV_PARAM_TYPE_INT32 with the value cast to float (C-cast encoding, as ArduPilot;
AUTOPILOT_VERSION says MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST). A received float32 is
read as its shortest decimal (0.01f -> 0.01). A value outside the bounds, non-integer for an
integer parameter, or a change of CTRL_RATE_HZ at run time is refused: the reply is the unchanged
current value and a STATUSTEXT says why.

Commands (COMMAND_LONG or COMMAND_INT, the same set, answered with COMMAND_ACK; COMMAND_INT's
x, y, z are taken as param5-7): MAV_CMD_COMPONENT_ARM_DISARM (arming is
DENIED without fresh sensor data), MAV_CMD_DO_SET_MODE (param1 with CUSTOM_MODE_ENABLED, param2 =
controller 0/1/2), MAV_CMD_REQUEST_MESSAGE / MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
(AUTOPILOT_VERSION, HEARTBEAT, SYS_STATUS, PROTOCOL-free); anything else: UNSUPPORTED. SET_MODE
is also taken.

Missions: none are held. MISSION_REQUEST_LIST (any mission_type) gets MISSION_COUNT 0 with
that mission_type, addressed to the requester; an upload (MISSION_COUNT) gets MISSION_ACK
MAV_MISSION_UNSUPPORTED with its mission_type. So QGroundControl and MAVProxy do not retry.

Signing (optional, ``--signing-key FILE``): outgoing packets are signed and every unsigned or
badly signed packet is refused (counted as bad_signature) before it is looked at.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path as FsPath
from typing import Any, NamedTuple

import numpy as np

from autopilot.params import PARAM_TABLE

from .mavlink_codec import AUTOPILOT_SYSID, BadInput, mavlink
from .udp import UdpEndpoint

__all__ = ["GcsPort", "GcsStatus", "GcsCommands", "load_signing_key", "TELEMETRY"]

PEER_TIMEOUT_S = 30.0
MAX_PEERS = 4
#: name -> rate [Hz] (the fast group's rate is set by --telemetry-hz)
TELEMETRY = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 10.0, "LOCAL_POSITION_NED": 10.0,
             "FIN": 10.0, "GUID": 10.0}
_NAMES = list(PARAM_TABLE)
_INDEX = {n: i for i, n in enumerate(_NAMES)}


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


class GcsCommands(NamedTuple):
    """What a ground station may do, as callbacks into the runtime."""

    arm: Callable[[bool], tuple[bool, str]]  # (force) -> (ok, why not)
    disarm: Callable[[str], None]  # (reason)
    set_param: Callable[[str, float], tuple[bool, str]]  # (name, value) -> (ok, text)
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
        for k in ("ATTITUDE", "LOCAL_POSITION_NED", "FIN", "GUID"):
            self.rates[k] = fast_hz
        self.due: dict[str, int] = {}
        self._next_due = -(1 << 62)  # earliest due time in self.due (telemetry's fast exit)
        self.sent_counts: dict[str, int] = {}
        self.received = 0
        self._text_last: dict[str, float] = {}
        self._text_id = 0
        self.signing = signing_key is not None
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

    def send(self, msgs, dests=None) -> None:
        dests = self.destinations() if dests is None else dests
        if not dests:
            return
        if not isinstance(msgs, (list, tuple)):
            msgs = (msgs,)
        for m in msgs:
            name = m.get_type()
            self.sent_counts[name] = self.sent_counts.get(name, 0) + 1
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
            int(ap.ctrl_type), status, 3,
        )

    def sys_status(self, ap: GcsStatus | None = None):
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
            data = [g.x_e, g.z_e, g.v_e, g.q_e, ap.s, g.v_v, g.q_d, d.E_hat]
            return [
                mavlink.MAVLink_named_value_float_message(ms, b"Z_E", g.z_e),
                mavlink.MAVLink_named_value_float_message(ms, b"V_E", g.v_e),
                mavlink.MAVLink_debug_float_array_message(
                    ms * 1000, b"GUID_ERR", 1, data + [0.0] * (58 - len(data))),
            ]
        return []

    def telemetry(self, now_us: int, schedule: dict[str, int] | None = None,
                  keys=None) -> None:
        """Send what is due at ``now_us`` on the caller's clock (``schedule``: due times)."""
        own = schedule is None and keys is None
        if own and (now_us < self._next_due or not (self.targets or self.peers)):
            return  # nothing due yet / nobody to send to: what the full pass would conclude
        dests = self.destinations()
        if not dests:
            return
        due = self.due if schedule is None else schedule
        ms = int(now_us // 1000) & 0xFFFFFFFF
        out = []
        snap = None
        for key in keys or self.rates:
            nxt = due.get(key)
            if nxt is not None and now_us < nxt:
                continue
            period = int(round(1e6 / self.rates[key]))
            due[key] = now_us + period if nxt is None or now_us - nxt >= period else nxt + period
            if snap is None:
                snap = self.status()
            if key == "HEARTBEAT":
                out.append(self.heartbeat(snap))
            elif key == "SYS_STATUS":
                out.append(self.sys_status(snap))
            else:
                out.extend(self.fast(key, ms, snap))
        if own:  # every key has a due time now: the earliest one gates the next call
            self._next_due = min(due.values())
        if out:
            self.send(out, dests)

    # --- receiving ---------------------------------------------------------------------
    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, AUTOPILOT_SYSID) and tc in (0, self.ep.mav.srcComponent)

    def param_value(self, name: str):
        d = PARAM_TABLE[name]
        ptype = mavlink.MAV_PARAM_TYPE_INT32 if d.type == "int" else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(
            name.encode(), float(self.cmd.get_param(name)), ptype, len(_NAMES), _INDEX[name])

    def handle(self, msgs, addr) -> None:
        if addr not in self.targets:
            if addr not in self.peers and len(self.peers) >= MAX_PEERS:
                oldest = min(self.peers, key=self.peers.get)
                del self.peers[oldest]
            self.peers[addr] = time.monotonic()
        for m in msgs:
            self.received += 1
            try:
                self._handle(m, addr)
            except Exception as exc:  # noqa: BLE001 - never let a GCS message kill the loop
                self.ep.decoder.bad(BadInput.INVALID, f"{m.get_type()}: {exc!r}")

    def _handle(self, m, addr) -> None:
        mid = m.get_msgId()
        M = mavlink
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if m.type == M.MAV_TYPE_GCS:  # a ground station is there (FS_GCS_TMO_S)
                self.heard_any = True
                self.cmd.heard()
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(m):
                for n in _NAMES:
                    self.send(self.param_value(n), [addr])
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if not self._for_us(m):
                return
            name = _NAMES[m.param_index] if 0 <= m.param_index < len(_NAMES) else (
                m.param_id if m.param_index < 0 else None)
            if name in PARAM_TABLE:
                self.send(self.param_value(name), [addr])
            else:
                self.statustext(M.MAV_SEVERITY_WARNING,
                                f"unknown parameter {m.param_id!r} / index {m.param_index}")
            return
        if mid == M.MAVLINK_MSG_ID_PARAM_SET:
            if not self._for_us(m):
                return
            name = m.param_id
            if name not in PARAM_TABLE:
                self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET: unknown parameter {name!r}")
                return
            ok, text = self.cmd.set_param(name, _f32_shortest(m.param_value))
            if not ok:
                self.statustext(M.MAV_SEVERITY_WARNING, f"PARAM_SET refused: {text}")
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
        if mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            if self._for_us(m):  # no missions of any type: the list is empty
                self.send(M.MAVLink_mission_count_message(
                    m.get_srcSystem(), m.get_srcComponent(), 0, m.mission_type), [addr])
            return
        if mid == M.MAVLINK_MSG_ID_MISSION_COUNT:
            if self._for_us(m):  # an upload: refused at once (no GCS retries)
                self.send(M.MAVLink_mission_ack_message(
                    m.get_srcSystem(), m.get_srcComponent(), M.MAV_MISSION_UNSUPPORTED,
                    m.mission_type), [addr])
            return
        if mid == M.MAVLINK_MSG_ID_SET_MODE:
            if m.target_system in (0, AUTOPILOT_SYSID):
                res = self.set_mode(m.base_mode, m.custom_mode)
                self.send(M.MAVLink_command_ack_message(
                    M.MAVLINK_MSG_ID_SET_MODE, res, 0, 0, m.get_srcSystem(),
                    m.get_srcComponent()), [addr])
            return
        # Everything else a GCS may send (REQUEST_DATA_STREAM, SYSTEM_TIME, ...) is ignored.

    def set_mode(self, base_mode: float, custom: float) -> int:
        M = mavlink
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.statustext(M.MAV_SEVERITY_WARNING, "set mode: only custom modes 0/1/2")
            return M.MAV_RESULT_DENIED
        ok, text = self.cmd.set_param("CTRL_TYPE", custom)
        if not ok:
            self.statustext(M.MAV_SEVERITY_WARNING, f"set mode refused: {text}")
            return M.MAV_RESULT_DENIED
        self.send(self.param_value("CTRL_TYPE"))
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
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
            cmd == M.MAV_CMD_REQUEST_MESSAGE and int(p[0]) == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        ):
            self.send(self.autopilot_version(), [addr])
            return M.MAV_RESULT_ACCEPTED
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
        M = mavlink
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        return M.MAVLink_autopilot_version_message(
            caps, 0x00010000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18)
