"""What MAVProxy and QGroundControl expect of the GCS link (issue 22, items 11 and 12).

MAVLink FTP against the spec's byte layout (autopilot/runtime/mavftp.py) and the parameter file
as MAVProxy's own decoder reads it; then, in process, a :class:`GcsPort` on loopback with a
pymavlink peer: FTP download of ``@PARAM/param.pck``, the SYS_STATUS geofence bits as MAVProxy's
fence module reads them, ARMING_CHECK as its arm module reads it, HOME_POSITION, TIMESYNC,
SYSTEM_TIME, the mission answers, AUTOPILOT_VERSION's capabilities, AVAILABLE_MODES and
CURRENT_MODE (development.xml 435, 436). docs/gcs.md has the tables."""

from __future__ import annotations

import socket
import struct
import time
from collections import defaultdict

import pytest
from pymavlink.dialects.v20 import development as dev

from autopilot.params import PARAM_TABLE, ParamError
from autopilot.runtime import mavftp
from autopilot.runtime.gcs_port import GcsCommands, GcsPort, GcsStatus
from autopilot.runtime.mavftp import DATA_MAX, FtpError, FtpPacket, FtpServer, Op
from autopilot.runtime.mavlink_codec import AUTOPILOT_COMPID, AUTOPILOT_SYSID
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint
from tests.support.require import needs_module

M = dev  # development.xml includes common.xml: one dialect for every message here
GCS_SYS, GCS_COMP = 255, 190


def _param_ftp():
    return needs_module("MAVProxy.modules.lib.param_ftp", "MAVProxy is a test dependency")


# --- the FTP payload: the spec's byte layout --------------------------------------------------
def test_ftp_header_layout():
    """mavlink.io FTP: seq u16 LE at 0-1, session 2, opcode 3, size 4, req_opcode 5,
    burst_complete 6, padding 7, offset u32 LE at 8-11, data from 12; 251 bytes in all."""
    p = FtpPacket(0x1234, 7, Op.ACK, 3, Op.READ_FILE, 1, 0xA1B2C3D4, b"abc").pack()
    assert len(p) == 251
    assert p[:12] == bytes((0x34, 0x12, 7, 128, 3, 5, 1, 0, 0xD4, 0xC3, 0xB2, 0xA1))
    assert p[12:15] == b"abc" and p[15:] == bytes(236)
    q = FtpPacket.unpack(list(p))  # pymavlink gives the payload as a list of ints
    assert (q.seq, q.session, q.opcode, q.size, q.req_opcode, q.burst_complete, q.offset,
            q.data) == (0x1234, 7, 128, 3, 5, 1, 0xA1B2C3D4, b"abc")
    with pytest.raises(mavftp.FtpFormatError):
        FtpPacket.unpack(bytes(11))
    with pytest.raises(mavftp.FtpFormatError):
        FtpPacket.unpack(bytes((0, 0, 0, 4, 240)) + bytes(246))  # size beyond 239
    with pytest.raises(mavftp.FtpFormatError):
        FtpPacket(0, 0, Op.ACK, 0, data=bytes(240)).pack()


def _req(seq, session, opcode, data=b"", offset=0, size=None) -> bytes:
    return FtpPacket(seq, session, opcode, len(data) if size is None else size, 0, 0, offset,
                     data).pack()


def _pck(values=None, defaults=None) -> bytes:
    rows = [(n, float(d.default if values is None else values[n]), d.type == "int")
            for n, d in PARAM_TABLE.items()]
    return mavftp.encode_param_pck(rows, defaults)


def test_param_pck_decoded_by_mavproxy():
    """The file MAVProxy's param module decodes (its own ftp_param_decode): every parameter of
    the table, in index order, with its value (float32 / int32) and, withdefaults, its
    default."""
    pf = _param_ftp()
    values = {n: d.default for n, d in PARAM_TABLE.items()}
    values["GUID_K1"] = 2.5  # one value off its default: the default is carried beside it
    data = _pck(values, {n: d.default for n, d in PARAM_TABLE.items()})
    assert struct.unpack("<HHH", data[:6]) == (0x671C, len(PARAM_TABLE), len(PARAM_TABLE))
    pd = pf.ftp_param_decode(data)
    assert pd is not None
    assert [n.decode() for n, _, _ in pd.params] == list(PARAM_TABLE)
    for (name, v, ptype), (dname, dv, _) in zip(pd.params, pd.defaults, strict=True):
        d = PARAM_TABLE[name.decode()]
        assert ptype == (3 if d.type == "int" else 4), name
        assert v == pytest.approx(values[name.decode()], rel=1e-6), name
        assert dname == name and dv == pytest.approx(d.default, rel=1e-6), name
    plain = pf.ftp_param_decode(_pck(values))
    assert plain.defaults is None and len(plain.params) == len(PARAM_TABLE)
    for bad in ([("", 1.0, False)], [("X" * 17, 1.0, False)], [("A", float("nan"), False)]):
        with pytest.raises(ValueError):
            mavftp.encode_param_pck(bad)


def test_ftp_server_read_protocol():
    """OpenFileRO / BurstReadFile / ReadFile / TerminateSession as the spec says; every other
    opcode NAK UnknownCommand; bad requests NAK with their error; replies seq = request + 1,
    the request's session and opcode."""
    data = bytes(range(256)) * 3  # 768 bytes: 4 packets of 239 (last 51)
    srv = FtpServer({"@PARAM/param.pck": lambda q: data})
    c = ("peer", 255, 190)

    def one(payload):
        out = srv.handle(c, payload)
        assert len(out) == 1
        return FtpPacket.unpack(out[0])

    nak = one(_req(1, 3, Op.OPEN_FILE_RO, b"/nope"))
    assert (nak.seq, nak.session, nak.opcode, nak.req_opcode, nak.size, nak.data) == (
        2, 3, Op.NAK, Op.OPEN_FILE_RO, 1, bytes((FtpError.FILE_NOT_FOUND,)))
    assert one(_req(2, 3, Op.BURST_READ_FILE, size=239)).data[0] == FtpError.INVALID_SESSION
    ack = one(_req(3, 3, Op.OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1\0"))
    assert (ack.opcode, ack.size, ack.session) == (Op.ACK, 4, 3)
    assert struct.unpack("<I", ack.data)[0] == len(data)
    burst = [FtpPacket.unpack(p) for p in srv.handle(c, _req(4, 3, Op.BURST_READ_FILE,
                                                             size=DATA_MAX))]
    assert [p.offset for p in burst] == [0, 239, 478, 717]
    assert [p.seq for p in burst] == [5, 6, 7, 8]
    assert [p.burst_complete for p in burst] == [0, 0, 0, 1]
    assert all(p.opcode == Op.ACK and p.req_opcode == Op.BURST_READ_FILE for p in burst)
    assert b"".join(p.data for p in burst) == data
    rd = one(_req(9, 3, Op.READ_FILE, offset=700, size=100))
    assert (rd.opcode, rd.offset, rd.size, rd.data) == (Op.ACK, 700, 68, data[700:])
    assert one(_req(10, 3, Op.READ_FILE, offset=768, size=10)).data[0] == FtpError.EOF
    assert one(_req(10, 3, Op.READ_FILE, offset=768, size=10)).seq == 11  # a retry: same answer
    assert one(_req(11, 3, Op.BURST_READ_FILE, offset=768, size=239)).data[0] == FtpError.EOF
    assert one(_req(12, 4, Op.READ_FILE, size=10)).data[0] == FtpError.INVALID_SESSION
    assert one(_req(13, 3, Op.TERMINATE_SESSION)).opcode == Op.ACK
    assert one(_req(14, 3, Op.READ_FILE, size=10)).data[0] == FtpError.INVALID_SESSION
    for op in (Op.LIST_DIRECTORY, Op.CREATE_FILE, Op.WRITE_FILE, Op.REMOVE_FILE, Op.RENAME,
               Op.CALC_FILE_CRC32, 77):
        assert one(_req(20, 0, op, b"/x")).data[0] == FtpError.UNKNOWN_COMMAND, op
    assert one(_req(21, 0, Op.OPEN_FILE_RO, b"")).data[0] == FtpError.INVALID_DATA_SIZE
    bad = bytes((1, 0, 5, Op.OPEN_FILE_RO, 250)) + bytes(246)
    assert one(bad).data[0] == FtpError.INVALID_DATA_SIZE
    assert srv.handle(c, b"\x01\x02") == []  # no header: nothing to answer
    assert srv.handle(c, _req(22, 0, Op.NAK)) == []  # an ACK/NAK sent to the server
    assert one(_req(23, 0, Op.RESET_SESSIONS)).opcode == Op.ACK
    assert one(_req(24, 0, Op.NONE)).opcode == Op.ACK


# --- in process: a GcsPort and a pymavlink peer on loopback ----------------------------------
class Peer:
    """A ground station: a UDP socket with pymavlink's development dialect (MAVLink 2)."""

    def __init__(self, port_no: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port_no)
        self.mav = dev.MAVLink(None, GCS_SYS, GCS_COMP)
        self.mav.robust_parsing = True
        self.got: list = []

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)
        self.mav.seq = (self.mav.seq + 1) % 256

    def read(self) -> None:
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            self.got.extend(m for m in self.mav.parse_buffer(data) or ()
                            if m.get_type() != "BAD_DATA")


class Rig:
    def __init__(self) -> None:
        self.values = {n: float(d.default) for n, d in PARAM_TABLE.items()}
        self.events: list[str] = []
        self.ep = UdpEndpoint("127.0.0.1", 0, AUTOPILOT_SYSID, AUTOPILOT_COMPID, Tlog(None, 0),
                              lambda: 0)
        self.status = GcsStatus(False, False, False, 2, defaultdict(int), 0, 0, None, None, 0.0,
                                0.0, None, 0.0)
        cmds = GcsCommands(arm=lambda force: (False, "test"), disarm=lambda why: None,
                           set_param=self._set, get_param=lambda n: self.values[n],
                           heard=lambda: None, event=lambda sev, text: self.events.append(text))
        self.port = GcsPort(self.ep, lambda: self.status, cmds)
        self.peer = Peer(self.ep.port)

    def _set(self, name, value, *_a, **_k):
        self.values[name] = value
        return True, ""

    def ask(self, msg, want, n: int = 1, timeout: float = 2.0, quiet: float = 0.0) -> list:
        """Send ``msg``; the first ``n`` messages of type ``want`` (fewer at the timeout),
        after waiting ``quiet`` s more for anything beyond them."""
        self.peer.got.clear()
        self.peer.send(msg)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.port.poll()
            if hasattr(self.port, "tick"):
                self.port.tick()
            self.peer.read()
            if sum(m.get_type() == want for m in self.peer.got) >= n:
                break
            time.sleep(0.002)
        end = time.monotonic() + quiet
        while time.monotonic() < end:
            self.port.poll()
            self.peer.read()
            time.sleep(0.005)
        return [m for m in self.peer.got if m.get_type() == want]

    def close(self) -> None:
        self.peer.sock.close()
        self.ep.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _ftp(rig, seq, session, opcode, data=b"", offset=0, size=None, n=1, target=AUTOPILOT_SYSID):
    msg = M.MAVLink_file_transfer_protocol_message(
        0, target, AUTOPILOT_COMPID, list(_req(seq, session, opcode, data, offset, size)))
    wait_s = 1.0 if target == AUTOPILOT_SYSID else 0.3  # not for us: no answer is expected
    got = rig.ask(msg, "FILE_TRANSFER_PROTOCOL", n=n, timeout=wait_s)
    for m in got:
        assert (m.target_system, m.target_component) == (GCS_SYS, GCS_COMP)
    return [FtpPacket.unpack(m.payload) for m in got]


def test_ftp_param_file_through_the_port(rig):
    """MAVProxy's parameter download over the GCS port: open @PARAM/param.pck, one burst, the
    file decodes to every parameter with its current value. A request for another system gets
    nothing."""
    pf = _param_ftp()
    rig.values["GUID_K1"] = 2.0
    assert _ftp(rig, 0, 9, Op.OPEN_FILE_RO, b"@PARAM/param.pck", target=7) == []
    (ack,) = _ftp(rig, 0, 9, Op.OPEN_FILE_RO, b"@PARAM/param.pck?withdefaults=1")
    assert ack.opcode == Op.ACK and ack.session == 9
    size = struct.unpack("<I", ack.data)[0]
    packets = -(-size // DATA_MAX)
    burst = _ftp(rig, 1, 9, Op.BURST_READ_FILE, size=DATA_MAX, n=packets)
    assert len(burst) == packets and burst[-1].burst_complete == 1
    data = b"".join(p.data for p in sorted(burst, key=lambda p: p.offset))
    assert len(data) == size
    pd = pf.ftp_param_decode(data)
    assert pd is not None and len(pd.params) == len(PARAM_TABLE)
    got = {n.decode(): v for n, v, _ in pd.params}
    assert got["GUID_K1"] == 2.0 and got["CTRL_TYPE"] == 2
    assert dict((n.decode(), v) for n, v, _ in pd.defaults)["GUID_K1"] == 1.5
    (term,) = _ftp(rig, 2, 9, Op.TERMINATE_SESSION)
    assert term.opcode == Op.ACK and term.req_opcode == Op.TERMINATE_SESSION


def test_ftp_flood_is_bounded(rig):
    """A flood of BurstReadFile requests (each answered by up to 16 packets) cannot make the
    vehicle send more than FTP_BYTES_PER_S (plus the bucket's depth): the rest is dropped and
    counted, and a STATUSTEXT says so. A malformed FTP payload is bad input of the GCS port."""
    from autopilot.runtime import gcs_services as gs

    (ack,) = _ftp(rig, 0, 5, Op.OPEN_FILE_RO, b"@PARAM/param.pck")
    assert ack.opcode == Op.ACK
    t0 = time.monotonic()
    for k in range(80):
        rig.peer.send(M.MAVLink_file_transfer_protocol_message(
            0, AUTOPILOT_SYSID, AUTOPILOT_COMPID, list(_req(k + 1, 5, Op.BURST_READ_FILE,
                                                            size=DATA_MAX))))
    rig.peer.got.clear()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rig.port.poll()
        if hasattr(rig.port, "tick"):
            rig.port.tick()
        rig.peer.read()
        time.sleep(0.001)
    elapsed = time.monotonic() - t0
    sent = [m for m in rig.peer.got if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    bound = (gs.FTP_BURST_BYTES + gs.FTP_BYTES_PER_S * elapsed) / mavftp.PAYLOAD_LEN
    assert 0 < len(sent) <= bound + mavftp.BURST_MAX_PACKETS, (len(sent), bound)
    assert rig.port.services.ftp_dropped > 0
    assert any("FTP: over" in t for t in rig.events), rig.events
    bad = rig.ep.decoder.bad_total
    rig.ask(M.MAVLink_file_transfer_protocol_message(
        0, AUTOPILOT_SYSID, AUTOPILOT_COMPID, [1, 0, 5, Op.OPEN_FILE_RO, 250] + [0] * 246),
        "FILE_TRANSFER_PROTOCOL", timeout=0.5)
    assert rig.ep.decoder.bad_total == bad + 1


def test_sys_status_no_fence_no_false_breach(rig):
    """MAVProxy's fence module says "fence breach" when MAV_SYS_STATUS_GEOFENCE's health bit
    is clear (it starts from healthy): the vehicle has no fence, so the bit is not present, not
    enabled and healthy (not breached)."""
    geo = M.MAV_SYS_STATUS_GEOFENCE
    for armed in (False, True):
        rig.status = rig.status._replace(armed=armed)
        s = rig.port.sys_status()
        assert not s.onboard_control_sensors_present & geo
        assert not s.onboard_control_sensors_enabled & geo
        assert s.onboard_control_sensors_health & geo  # MAVProxy: healthy, no "fence breach"


def test_arming_check_parameter():
    """ARMING_CHECK = 1 (all checks: this autopilot's one, fresh navigation), so MAVProxy's
    all_checks_enabled is true and it does not say "Arming checks disabled"; 0 (no checks) is
    refused: the check cannot be switched off (force-arm, 21196, is the one-shot override)."""
    d = PARAM_TABLE["ARMING_CHECK"]
    assert d.type == "int" and d.default == 1
    mask = int(d.default)
    assert mask == 1  # MAVProxy mavproxy_arm.all_checks_enabled_ARMING_CHECK: 1 = all
    with pytest.raises(ParamError):
        d.check(0)


def test_home_position(rig):
    """MAV_CMD_GET_HOME_POSITION (MAVProxy's wp module polls it every 2 s until HOME_POSITION
    arrives) and REQUEST_MESSAGE 242: HOME_POSITION, the local origin (no GNSS), and
    COMMAND_ACK ACCEPTED."""
    for cmd, p1 in ((M.MAV_CMD_GET_HOME_POSITION, 0), (M.MAV_CMD_REQUEST_MESSAGE, 242)):
        (ack,) = rig.ask(M.MAVLink_command_long_message(1, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0),
                         "COMMAND_ACK")
        assert ack.command == cmd and ack.result == M.MAV_RESULT_ACCEPTED
        (h,) = [m for m in rig.peer.got if m.get_type() == "HOME_POSITION"]
        assert (h.latitude, h.longitude, h.x, h.y, h.z) == (0, 0, 0.0, 0.0, 0.0)
        assert list(h.q) == [1.0, 0.0, 0.0, 0.0]


def test_timesync_and_system_time(rig):
    """TIMESYNC with tc1 = 0 is answered with tc1 = our time [ns] and ts1 mirrored; one with
    tc1 != 0 (a response) is not. SYSTEM_TIME (received or REQUEST_MESSAGE 2) is answered with
    ours: time_unix_usec 0 (unknown), time_boot_ms."""
    (t,) = rig.ask(M.MAVLink_timesync_message(0, 123456789), "TIMESYNC")
    assert t.ts1 == 123456789 and t.tc1 > 0
    assert rig.ask(M.MAVLink_timesync_message(5, 1), "TIMESYNC", timeout=0.3) == []
    (s,) = rig.ask(M.MAVLink_system_time_message(1_700_000_000_000_000, 10), "SYSTEM_TIME")
    assert s.time_unix_usec == 0 and s.time_boot_ms >= 0
    (s2,) = rig.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 2, 0, 0,
                                                   0, 0, 0, 0), "SYSTEM_TIME")
    assert s2.time_unix_usec == 0 and s2.time_boot_ms >= s.time_boot_ms


def test_missions(rig):
    """No mission is held: CLEAR_ALL is ACCEPTED (its mission_type), SET_CURRENT gets
    MISSION_CURRENT with no mission (total UINT16_MAX), REQUEST_INT / REQUEST get
    INVALID_SEQUENCE (their mission_type); REQUEST_LIST COUNT 0; an upload (issue 25: missions
    are held) starts with the request of item 0 (tests/runtime/test_gcs_mission.py has the
    rest). Addressed to another system: nothing."""
    fence = M.MAV_MISSION_TYPE_FENCE
    (a,) = rig.ask(M.MAVLink_mission_clear_all_message(1, 1, fence), "MISSION_ACK")
    assert (a.type, a.mission_type, a.target_system, a.target_component) == (
        M.MAV_MISSION_ACCEPTED, fence, GCS_SYS, GCS_COMP)
    (c,) = rig.ask(M.MAVLink_mission_set_current_message(1, 1, 3), "MISSION_CURRENT")
    assert (c.seq, c.total, c.mission_state) == (0, 0xFFFF, M.MISSION_STATE_NO_MISSION)
    for msg in (M.MAVLink_mission_request_int_message(1, 1, 0, fence),
                M.MAVLink_mission_request_message(1, 1, 0, fence)):
        (a,) = rig.ask(msg, "MISSION_ACK")
        assert (a.type, a.mission_type) == (M.MAV_MISSION_INVALID_SEQUENCE, fence)
    (n,) = rig.ask(M.MAVLink_mission_request_list_message(1, 1, 2), "MISSION_COUNT")
    assert (n.count, n.mission_type) == (0, 2)
    (r,) = rig.ask(M.MAVLink_mission_count_message(1, 1, 3, 0), "MISSION_REQUEST_INT")
    assert (r.seq, r.mission_type, r.target_system) == (0, 0, GCS_SYS)
    assert rig.ask(M.MAVLink_mission_clear_all_message(7, 1, 0), "MISSION_ACK",
                   timeout=0.3) == []


def test_autopilot_version_capabilities(rig):
    """AUTOPILOT_VERSION says what is true: MAVLink 2, COMMAND_INT, FTP (the parameter file),
    MISSION_INT (the mission answers are the INT protocol's), PARAM_FLOAT, C-cast encoding."""
    (v,) = rig.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0,
                                                  0, 0, 0, 0), "AUTOPILOT_VERSION")
    for cap in ("MAVLINK2", "COMMAND_INT", "FTP", "MISSION_INT", "PARAM_FLOAT",
                "PARAM_ENCODE_C_CAST"):
        assert v.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{cap}"), cap


def test_available_and_current_modes(rig):
    """REQUEST_MESSAGE 435 (param2 0: all): one AVAILABLE_MODES per mode, 1-based indices, the
    ArduSub numbers and names, the failsafe modes not user selectable; param2 = 2: that one;
    beyond: DENIED. REQUEST_MESSAGE 436: CURRENT_MODE (ALT_HOLD, disarmed on the depth path)."""
    req = lambda i: M.MAVLink_command_long_message(  # noqa: E731
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 435, i, 0, 0, 0, 0, 0)
    modes = rig.ask(req(0), "AVAILABLE_MODES", n=4, quiet=0.05)
    assert [m.mode_index for m in modes] == [1, 2, 3, 4]
    assert {m.number_modes for m in modes} == {4}
    got = {m.mode_name: (m.custom_mode, m.standard_mode, m.properties) for m in modes}
    ns = M.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE
    assert got == {"ALT_HOLD": (2, 0, 0), "SURFTRAK": (21, 0, 0),
                   "SURFACE": (9, M.MAV_STANDARD_MODE_SAFE_RECOVERY, ns),
                   "STABILIZE": (0, 0, ns)}
    (one,) = rig.ask(req(2), "AVAILABLE_MODES", quiet=0.05)
    assert one.mode_index == 2 and one.mode_name == "SURFTRAK"
    for bad in (9, 2.5, -1):
        (ack,) = rig.ask(req(bad), "COMMAND_ACK")
        assert ack.result == M.MAV_RESULT_DENIED, bad
    (ack,) = rig.ask(req(float("nan")), "COMMAND_ACK")  # answered, not a crash
    assert ack.result == M.MAV_RESULT_UNSUPPORTED
    assert rig.ask(req(float("nan")), "AVAILABLE_MODES", timeout=0.2) == []
    (cm,) = rig.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 436, 0,
                                                   0, 0, 0, 0, 0), "CURRENT_MODE")
    assert (cm.custom_mode, cm.intended_custom_mode, cm.standard_mode) == (2, 2, 0)
