"""Survey missions from the ground station (issue 25): the mission protocol, the geodetic
origin, the map's telemetry and the mission store on the GCS link (docs/gcs.md, "Missions").

Against a running ``auv-autopilot`` (lockstep, a real ``auv-plant`` paced at real time), a
pymavlink script does what QGroundControl does on connecting (heartbeat, AUTOPILOT_VERSION,
the parameter list, the download of each mission type), uploads the 10 items of
``tests/data/survey.waypoints`` and downloads them back equal; every malformed upload gets its
MISSION_ACK and leaves the held (and stored) mission as it was; SET_GPS_GLOBAL_ORIGIN, then
GLOBAL_POSITION_INT is LOCAL_POSITION_NED placed on that origin (within 1e-7 deg); the current
item set, the autopilot restarted on the same ``--mission-store``: the mission and the current
item are back. In process (a :class:`GcsPort` on loopback): armed in AUTO nothing changes, the
resume flag on disk, MISSION_CURRENT's states, a corrupt store, the 6-DOF telemetry, the
command line's refusals, the mission flown held by the ground station."""

from __future__ import annotations

import json
import logging
import math
import signal
import time
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import pytest

from autopilot import geodetic
from autopilot.mission import MissionItem
from autopilot.mission_files import read_wpl
from autopilot.params import PARAM_TABLE
from autopilot.runtime import main as ap_main
from autopilot.runtime.gcs_port import GcsCommands, GcsPort, GcsStatus
from autopilot.runtime.mavlink_codec import (
    AUTOPILOT_COMPID,
    AUTOPILOT_SYSID,
    Sample3,
    euler_to_quat,
    mavlink,
)
from autopilot.runtime.mission_store import MissionStore
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint
from tests.support.mission_gcs import GCS_COMP, GCS_SYS, Gcs, download, item_msg, upload
from tests.support.sil_util import CASE_I, PY, Procs, autopilot_argv, wait_file

M = mavlink
ROOT = Path(__file__).resolve().parents[2]
SURVEY = ROOT / "tests" / "data" / "survey.waypoints"
ITEMS = [MissionItem(*it) for it in read_wpl(SURVEY.read_bytes())]
MISSION, FENCE, RALLY = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE,
                         M.MAV_MISSION_TYPE_RALLY)


def expected(current: int = 0) -> list[MissionItem]:
    """The survey as a download gives it back: ``current`` 1 on the current item only."""
    return [it._replace(current=int(it.seq == current)) for it in ITEMS]


def stored(path: Path) -> list[tuple]:
    got = MissionStore(path).load()
    return [] if got is None else [tuple(t) for t in got.items]


# --- against a running auv-autopilot -----------------------------------------------------------
class Vehicle:
    """``auv-autopilot`` (lockstep, ``--mission-store``) with ``auv-plant`` at real time."""

    def __init__(self, out: Path, store: Path, plant_s: float | None = 60.0) -> None:
        self.procs = Procs()
        self.out = out
        self.ap = self.procs.start(autopilot_argv(out, f"--mission-store={store}"))
        ready = wait_file(out / "ready.json", 30.0, self.ap)
        self.gcs_port = ready["gcs_port"]
        self.plant = None
        if plant_s:
            self.plant = self.procs.start([
                PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--speed=1",
                f"--duration={plant_s}", f"--autopilot=127.0.0.1:{ready['plant_port']}",
                f"--out={out / 'plant'}"])

    def stop(self) -> tuple[int, str]:
        """SIGTERM to the autopilot (it writes its summary), the plant killed."""
        self.ap.send_signal(signal.SIGTERM)
        try:
            _, err = self.ap.communicate(timeout=20)
        finally:
            self.procs.close()
        return self.ap.returncode, err


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gcs_mission")
    store = tmp / "mission.json"
    v = Vehicle(tmp / "run1", store)
    gcs = Gcs(v.gcs_port)
    v.tmp, v.store, v.gcs = tmp, store, gcs
    yield v
    gcs.close()
    v.procs.close()


def test_qgroundcontrol_connection_sequence(vehicle):
    """What QGroundControl does on connecting gets every answer: HEARTBEAT, AUTOPILOT_VERSION
    (MISSION_INT), the whole parameter list, the download of each mission type (none held
    yet: MISSION_COUNT 0 of that type), HOME_POSITION (no origin: 0, 0), GPS_GLOBAL_ORIGIN
    (none: FAILED), MISSION_CURRENT (no mission)."""
    gcs = vehicle.gcs
    hb = gcs.ask(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
                 "HEARTBEAT", cond=lambda m: m.get_srcSystem() == 1, timeout=10.0)
    assert hb is not None and hb.type == M.MAV_TYPE_SUBMARINE
    seen: list = []
    ack = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                 M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0,
                                                 0, 0, 0), "COMMAND_ACK", seen=seen)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    (ver,) = [m for m in seen + gcs.collect(0.2) if m.get_type() == "AUTOPILOT_VERSION"]
    assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    gcs.tx(M.MAVLink_param_request_list_message(1, 1))
    got: dict[int, str] = {}
    gcs.until(lambda m: m.get_type() == "PARAM_VALUE" and (
        got.__setitem__(m.param_index, m.param_id) or len(got) == m.param_count), 5.0)
    assert sorted(got) == list(range(len(PARAM_TABLE)))
    for mtype in (MISSION, FENCE, RALLY):
        assert download(gcs, mtype) == (0, []), mtype
    home = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0,
                                                  0, 0, 0, 0), "HOME_POSITION")
    assert (home.latitude, home.longitude) == (0, 0)
    ack = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                                 M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0,
                                                 0, 0), "COMMAND_ACK",
                  cond=lambda m: m.command == M.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == M.MAV_RESULT_FAILED
    mc = gcs.until(lambda m: m.get_type() == "MISSION_CURRENT", 3.0)
    assert (mc.total, mc.mission_state, mc.mission_mode) == (0xFFFF, M.MISSION_STATE_NO_MISSION,
                                                             2)


def test_upload_then_download_equal(vehicle):
    """The 10 items of survey.waypoints uploaded (MISSION_ACK ACCEPTED), downloaded equal; the
    store holds them; fence and rally still none; MISSION_CURRENT: 10 items, not started."""
    gcs = vehicle.gcs
    ack, _, requested = upload(gcs, ITEMS)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED, ack
    assert (ack.target_system, ack.target_component, ack.mission_type) == (GCS_SYS, GCS_COMP,
                                                                          MISSION)
    assert requested == list(range(10))
    assert download(gcs) == (10, expected())
    assert stored(vehicle.store) == [tuple(it._replace(current=0)) for it in ITEMS]
    for mtype in (FENCE, RALLY):
        assert download(gcs, mtype) == (0, [])
    mc = gcs.until(lambda m: m.get_type() == "MISSION_CURRENT", 3.0)
    assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (
        0, 10, M.MISSION_STATE_NOT_STARTED, 2)


def _nan_x(seq: int):
    it = ITEMS[seq]
    return M.MAVLink_mission_item_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID, it.seq, it.frame,
                                          it.command, 0, 1, 0.0, 2.0, 0.0, 0.0, math.nan,
                                          it.y * 1e-7, it.z, MISSION)


def _with(seq: int, **change):
    """The survey with item ``seq`` changed."""
    return [it._replace(**change) if it.seq == seq else it for it in ITEMS]


MALFORMED = {
    # name: (items, answer(seq) or None, count or None, the vehicle's MISSION_ACK)
    "unknown command": (_with(5, command=31000), None, None, M.MAV_MISSION_UNSUPPORTED),
    "bad frame": (_with(2, frame=M.MAV_FRAME_LOCAL_NED), None, None,
                  M.MAV_MISSION_UNSUPPORTED_FRAME),
    "NaN latitude (legacy MISSION_ITEM)": (ITEMS, lambda s: [_nan_x(s) if s == 4 else
                                                             item_msg(ITEMS[s])], None,
                                           M.MAV_MISSION_INVALID_PARAM5_X),
    "NaN altitude": (_with(3, z=math.nan), None, None, M.MAV_MISSION_INVALID_PARAM7),
    "too many items": (ITEMS, None, 101, M.MAV_MISSION_NO_SPACE),
    "interrupted upload": (ITEMS, lambda s: [] if s >= 3 else [item_msg(ITEMS[s])], None,
                           M.MAV_MISSION_OPERATION_CANCELLED),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_upload_leaves_the_mission(vehicle, case):
    """Each malformed upload gets its MISSION_ACK (an interrupted one: OPERATION_CANCELLED
    after the re-requests, ~6 s) and the mission is the survey still, held and stored."""
    items, answer, count, want = MALFORMED[case]
    ack, seen, requested = upload(vehicle.gcs, items, answer, count)
    assert ack is not None and ack.type == want, (case, ack)
    assert (ack.target_system, ack.target_component, ack.mission_type) == (GCS_SYS, GCS_COMP,
                                                                          MISSION)
    if case == "interrupted upload":
        assert requested.count(3) >= 5, requested  # re-requested before giving up
    assert download(vehicle.gcs) == (10, expected()), case
    assert stored(vehicle.store) == [tuple(it._replace(current=0)) for it in ITEMS]


def test_wrong_sequence_and_duplicates(vehicle):
    """An item of another seq than the one requested is re-requested (and a GCS that keeps
    sending wrong items has its upload cancelled: OPERATION_CANCELLED, the mission
    unchanged); an item sent twice (a retransmission) is taken once: ACCEPTED, 10 items."""
    gcs = vehicle.gcs
    wrong = {"n": 0}

    def off_by_one(seq):
        wrong["n"] += 1
        return [item_msg(ITEMS[(seq + 1) % 10])] if wrong["n"] <= 3 else []

    ack, _, requested = upload(gcs, ITEMS, off_by_one)
    assert requested[:3] == [0, 0, 0] and ack.type == M.MAV_MISSION_OPERATION_CANCELLED, (
        requested, ack)
    assert download(gcs) == (10, expected())
    ack, _, requested = upload(gcs, ITEMS, lambda s: [item_msg(ITEMS[s])] * (2 if s == 3 else 1))
    assert ack.type == M.MAV_MISSION_ACCEPTED and requested[:5] == [0, 1, 2, 3, 4], requested
    assert download(gcs) == (10, expected())
    assert stored(vehicle.store) == [tuple(it._replace(current=0)) for it in ITEMS]


def test_origin_then_global_position(vehicle):
    """SET_GPS_GLOBAL_ORIGIN sets the origin (GPS_GLOBAL_ORIGIN and HOME_POSITION answer);
    a bad one is refused (STATUSTEXT, bad input) and leaves it; GLOBAL_POSITION_INT is then
    LOCAL_POSITION_NED of the same time placed on it: lat, lon within 1e-7 deg."""
    gcs = vehicle.gcs
    lat7, lon7, alt_mm = 590_000_000, 105_000_000, 12_000
    seen: list = []
    o = gcs.ask(M.MAVLink_set_gps_global_origin_message(AUTOPILOT_SYSID, lat7, lon7, alt_mm),
                "GPS_GLOBAL_ORIGIN", seen=seen)
    assert (o.latitude, o.longitude, o.altitude) == (lat7, lon7, alt_mm)
    home = gcs.until(lambda m: m.get_type() == "HOME_POSITION", 2.0) or next(
        m for m in seen if m.get_type() == "HOME_POSITION")
    assert (home.latitude, home.longitude, home.altitude) == (lat7, lon7, alt_mm)
    t = gcs.ask(M.MAVLink_set_gps_global_origin_message(AUTOPILOT_SYSID, 950_000_000, lon7, 0),
                "STATUSTEXT", cond=lambda m: "SET_GPS_GLOBAL_ORIGIN refused" in m.text)
    assert t is not None and "latitude" in t.text
    o = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                               M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0,
                                               0), "GPS_GLOBAL_ORIGIN")
    assert (o.latitude, o.longitude) == (lat7, lon7)  # the bad one changed nothing
    origin = geodetic.make_origin(59.0, 10.5, 12.0)
    msgs = gcs.collect(3.5)
    gpi = {m.time_boot_ms: m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"}
    lpn = {m.time_boot_ms: m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"}
    pairs = sorted(set(gpi) & set(lpn))
    assert len(gpi) >= 8 and len(pairs) >= 2, (len(gpi), len(lpn), pairs)
    for ms in pairs:
        g, p = gpi[ms], lpn[ms]
        lat, lon, _ = geodetic.ned_to_geodetic(origin, p.x, p.y, p.z)
        assert abs(g.lat * 1e-7 - lat) <= 1e-7 and abs(g.lon * 1e-7 - lon) <= 1e-7, (ms, g, p)
        assert abs(g.relative_alt + p.z * 1000) <= 1 and abs(g.alt - (12000 - p.z * 1000)) <= 1


def test_current_item_survives_a_restart(vehicle):
    """MISSION_SET_CURRENT and DO_SET_MISSION_CURRENT set the current item (MISSION_CURRENT
    answers); an autopilot restarted on the same --mission-store holds the same mission with
    the same current item. The first run's summary counts what happened."""
    gcs = vehicle.gcs
    mc = gcs.ask(M.MAVLink_mission_set_current_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID, 4),
                 "MISSION_CURRENT", cond=lambda m: m.seq == 4)
    assert (mc.total, mc.mission_state, mc.mission_mode) == (10, M.MISSION_STATE_NOT_STARTED, 2)
    seen: list = []
    ack = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 3,
                                                 0, 0, 0, 0, 0, 0), "COMMAND_ACK", seen=seen)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.until(lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 3, 2.0)
    ack = gcs.ask(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 10,
                                                 0, 0, 0, 0, 0, 0), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_DENIED  # no item 10
    end = time.monotonic() + 3.0  # the current item is stored within a second
    while MissionStore(vehicle.store).load().current != 3 and time.monotonic() < end:
        time.sleep(0.1)
    assert download(gcs) == (10, expected(current=3))
    rc, err = vehicle.stop()
    assert rc == 1 and "Traceback" not in err, err
    s = json.loads((vehicle.out / "summary.json").read_text())
    m = s["link"]["gcs"]["mission"]
    assert (m["items"], m["current"], m["origin"]) == (10, 3, [59.0, 10.5, 12.0]), m
    assert m["uploads_accepted"] == 2 and m["timeouts"] == 2 and m["duplicates"] >= 1, m
    assert m["wrong_seq"] >= 3 and m["internal_errors"] == 0, m
    assert s["link"]["gcs"]["bad"]["invalid"] >= 1  # the refused origin
    # the restart: the same store, no plant (the GCS port answers while it waits)
    again = Vehicle(vehicle.tmp / "run2", vehicle.store, plant_s=None)
    gcs2 = Gcs(again.gcs_port)
    try:
        assert download(gcs2) == (10, expected(current=3))
    finally:
        gcs2.close()
        again.stop()


# --- in process: a GcsPort on loopback ---------------------------------------------------------
class Rig:
    """A :class:`GcsPort` with a settable status and a :class:`Gcs` peer."""

    def __init__(self, fly=None, **mission) -> None:
        self.values = {n: float(d.default) for n, d in PARAM_TABLE.items()}
        self.events: list[str] = []
        self.ep = UdpEndpoint("127.0.0.1", 0, AUTOPILOT_SYSID, AUTOPILOT_COMPID, Tlog(None, 0),
                              lambda: 0)
        self.status = GcsStatus(False, False, False, 2, defaultdict(int), 0, 0, None, None, 0.0,
                                0.0, None, 0.0)
        cmds = GcsCommands(arm=lambda force: (False, "test"), disarm=lambda why: None,
                           set_param=lambda *a, **k: (True, ""),
                           get_param=lambda n: self.values[n], heard=lambda: None,
                           event=lambda sev, text: self.events.append(text), fly=fly)
        self.port = GcsPort(self.ep, lambda: self.status, cmds, **mission)
        self.gcs = Gcs(self.ep.port)
        self.gcs.poll = self._poll

    def _poll(self) -> None:
        self.port.poll()
        self.port.tick()

    def set(self, **kw) -> None:
        self.status = self.status._replace(**kw)

    def close(self) -> None:
        self.gcs.close()
        self.ep.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_armed_in_auto_nothing_changes(tmp_path):
    """Armed in AUTO (the mission being flown) an upload, a clear and a new origin are refused
    (MISSION_ACK DENIED and the reason); disarmed, or armed outside AUTO, they are taken."""
    r = Rig(mission_store=str(tmp_path / "m.json"), mission_items=ITEMS)
    try:
        r.set(armed=True, auto_mode=True)
        seen: list = []
        ack = r.gcs.ask(M.MAVLink_mission_count_message(1, 1, 3, MISSION), "MISSION_ACK",
                        seen=seen)
        assert ack.type == M.MAV_MISSION_DENIED
        text = "".join(m.text for m in seen + r.gcs.collect(0.1) if m.get_type() == "STATUSTEXT")
        assert "mission change denied: mission running: disarm or leave AUTO first" in text
        ack = r.gcs.ask(M.MAVLink_mission_clear_all_message(1, 1, MISSION), "MISSION_ACK")
        assert ack.type == M.MAV_MISSION_DENIED
        t = r.gcs.ask(M.MAVLink_set_gps_global_origin_message(1, 590_000_000, 105_000_000, 0),
                      "STATUSTEXT", cond=lambda m: "origin not changed" in m.text)
        assert t is not None and r.port.mission.origin is None
        assert len(r.port.mission.server.items) == 10
        assert stored(tmp_path / "m.json") == [tuple(it._replace(current=0)) for it in ITEMS]
        r.set(auto_mode=False)  # armed, not in AUTO: the mission may change
        req = r.gcs.ask(M.MAVLink_mission_count_message(1, 1, 3, MISSION), "MISSION_REQUEST_INT")
        assert req.seq == 0
    finally:
        r.close()


def test_resume_pending_is_armed_in_auto_at_save(tmp_path):
    """The store's resume_pending is whether the vehicle was armed in AUTO when it was written:
    arming into AUTO writes True (a restart then holds the mission, its current item and
    resume_pending), leaving AUTO writes False."""
    store = tmp_path / "m.json"
    r = Rig(mission_store=str(store), mission_items=ITEMS)
    try:
        assert MissionStore(store).load().resume_pending is False
        r.port.mission.set_current(5)
        r.set(armed=True, auto_mode=True)
        r.port.telemetry(1_000_000)  # a snapshot: armed in AUTO seen
        got = MissionStore(store).load()
        assert (got.resume_pending, got.current) == (True, 5)
        back = Rig(mission_store=str(store))
        try:
            srv = back.port.mission.server
            assert (len(srv.items), srv.current, srv.resume_pending) == (10, 5, True)
        finally:
            back.close()
        r.set(auto_mode=False)
        r.port.telemetry(2_000_000)
        assert MissionStore(store).load().resume_pending is False
    finally:
        r.close()


def test_mission_current_states_and_progress(rig):
    """MISSION_CURRENT: NO_MISSION without items; NOT_STARTED, then ACTIVE armed in AUTO
    (mission_mode 1), the flight code's state when it gives one; set_current and reached
    (the flight code's progress) reach every GCS."""
    mis = rig.port.mission
    m = mis.mission_current(rig.status)
    assert (m.seq, m.total, m.mission_state, m.mission_mode) == (
        0, 0xFFFF, M.MISSION_STATE_NO_MISSION, 2)
    assert upload(rig.gcs, ITEMS)[0].type == M.MAV_MISSION_ACCEPTED
    notice = [t for t in rig.events if "no geodetic origin yet" in t]
    assert notice, rig.events  # held, but it cannot be flown without an origin
    assert mis.mission_current(rig.status).mission_state == M.MISSION_STATE_NOT_STARTED
    rig.set(armed=True, auto_mode=True)
    m = mis.mission_current(rig.status)
    assert (m.total, m.mission_state, m.mission_mode) == (10, M.MISSION_STATE_ACTIVE, 1)
    rig.set(mission_state=M.MISSION_STATE_PAUSED)
    assert mis.mission_current(rig.status).mission_state == M.MISSION_STATE_PAUSED
    mis.reached(2)
    assert mis.set_current(3) and not mis.set_current(10)
    got = rig.gcs.collect(0.2)
    assert [m.seq for m in got if m.get_type() == "MISSION_ITEM_REACHED"] == [2]
    cur = [m for m in got if m.get_type() == "MISSION_CURRENT"]
    assert [(m.seq, m.mission_state, m.mission_mode) for m in cur] == [
        (3, M.MISSION_STATE_PAUSED, 1)]
    with pytest.raises(ValueError):
        mis.reached(10)


def test_corrupt_store_one_warning_no_mission(tmp_path, caplog):
    """A corrupt mission file: one warning naming it, no mission held, the file kept aside
    (FILE.bad); the port works (an upload is stored anew)."""
    store = tmp_path / "m.json"
    store.write_text('{"version": 1, "items": [[0, 3, 16')
    with caplog.at_level(logging.WARNING):
        r = Rig(mission_store=str(store))
    try:
        warnings = [rec for rec in caplog.records if rec.levelno >= logging.WARNING]
        assert len(warnings) == 1 and "corrupt mission file" in warnings[0].getMessage()
        assert r.port.mission.server.items == () and (tmp_path / "m.json.bad").exists()
        assert upload(r.gcs, ITEMS)[0].type == M.MAV_MISSION_ACCEPTED
        assert len(stored(store)) == 10
    finally:
        r.close()


def test_map_telemetry_of_a_6dof_sample(rig):
    """The 3-D loop's sample: ATTITUDE roll, pitch, yaw and their rates; LOCAL_POSITION_NED y
    and the body velocity rotated into NED; VFR_HUD; GLOBAL_POSITION_INT only with an origin;
    DISTANCE_SENSOR only with an altitude estimate (alt_hat)."""
    smp = Sample3(1, 100.0, -20.0, 30.0, 0.1, -0.05, 2.0, 1.5, 0.1, -0.05, 0.01, 0.02, 0.03)
    rig.set(sample=smp)
    rig.gcs.tx(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 0, 0, 0, 0, 3))  # a peer now
    rig.gcs.collect(0.05)
    keys = ("ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD", "GLOBAL_POSITION_INT",
            "DISTANCE_SENSOR")

    def send() -> dict:
        rig.port.telemetry(5_000_000, schedule={}, keys=keys)
        return {m.get_type(): m for m in rig.gcs.collect(0.1)}

    got = send()
    a = got["ATTITUDE"]
    assert (a.roll, a.pitch, a.yaw) == pytest.approx((0.1, -0.05, 2.0), abs=1e-7)
    assert (a.rollspeed, a.pitchspeed, a.yawspeed) == pytest.approx((0.01, 0.02, 0.03), abs=1e-7)
    p = got["LOCAL_POSITION_NED"]
    assert (p.x, p.y, p.z) == (100.0, -20.0, 30.0)
    q = euler_to_quat(0.1, -0.05, 2.0)  # the body velocity rotated by q: q u q*
    u = (0.0, 1.5, 0.1, -0.05)
    mul = lambda a, b: (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],  # noqa: E731
                        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])
    ned = mul(mul(q, u), (q[0], -q[1], -q[2], -q[3]))[1:]
    assert (p.vx, p.vy, p.vz) == pytest.approx(ned, abs=1e-6)
    h = got["VFR_HUD"]
    assert (h.heading, h.alt) == (round(math.degrees(2.0)), pytest.approx(-30.0))
    assert "GLOBAL_POSITION_INT" not in got and "DISTANCE_SENSOR" not in got
    rig.gcs.ask(M.MAVLink_set_gps_global_origin_message(1, 590_000_000, 105_000_000, 0),
                "GPS_GLOBAL_ORIGIN")
    rig.set(diag=SimpleNamespace(sb=SimpleNamespace(alt_hat=7.5)))
    got = send()
    g = got["GLOBAL_POSITION_INT"]
    lat, lon, _ = geodetic.ned_to_geodetic(rig.port.mission.origin, 100.0, -20.0, 30.0)
    assert (g.lat, g.lon, g.relative_alt) == (round(lat * 1e7), round(lon * 1e7), -30000)
    d = got["DISTANCE_SENSOR"]
    assert (d.current_distance, d.min_distance, d.max_distance) == (
        750, round(rig.values["SB_R_MIN_M"] * 100), round(rig.values["SB_R_MAX_M"] * 100))


def test_origin_refusals_and_signing(rig):
    """SET_GPS_GLOBAL_ORIGIN for another system: ignored; a bad one: STATUSTEXT and bad input;
    unsigned with GCS_REQ_SIGN = 1: refused."""
    bad = rig.ep.decoder.bad_total
    rig.gcs.tx(M.MAVLink_set_gps_global_origin_message(7, 590_000_000, 105_000_000, 0))
    rig.gcs.collect(0.1)
    assert rig.port.mission.origin is None and rig.ep.decoder.bad_total == bad
    t = rig.gcs.ask(M.MAVLink_set_gps_global_origin_message(1, 0, 1_900_000_000, 0),
                    "STATUSTEXT")
    assert "SET_GPS_GLOBAL_ORIGIN refused" in t.text and rig.ep.decoder.bad_total == bad + 1
    rig.values["GCS_REQ_SIGN"] = 1.0
    t = rig.gcs.ask(M.MAVLink_set_gps_global_origin_message(1, 590_000_000, 105_000_000, 0),
                    "STATUSTEXT")
    assert "unsigned SET_GPS_GLOBAL_ORIGIN" in t.text and rig.port.mission.origin is None


@pytest.mark.parametrize("args, says", [
    (["--model=6dof", f"--mission={ROOT / 'tests/data/survey.plan'}"], "206"),
    (["--model=6dof", "--mission=/nonexistent/survey.waypoints"], "cannot read"),
    (["--origin=95,0"], "latitude"),
    (["--origin=north,east"], "origin"),
    (["--mission-store=/nonexistent/dir/m.json"], "--mission-store"),
])
def test_command_line_refusals_are_one_line(args, says, capsys):
    """A mission the vehicle would refuse, an unreadable one, a bad origin, a store in no
    directory: one line on stderr, exit status 2, no traceback."""
    rc = ap_main.main(["--plant-port=0", "--gcs-port=0", *args])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and says in err, err
    assert err.startswith("auv-autopilot: error: ") and "Traceback" not in err


def test_the_mission_flown_is_the_mission_held(tmp_path):
    """``--model 6dof --mission FILE``: the ground station holds the mission flown, on the
    flight's origin (the mission's home without --origin); with --mission-store it is stored,
    and a restart with the same mission keeps its current item."""
    from autopilot.runtime.loop3 import Autopilot3

    def a_args(mission: Path) -> list[str]:
        return ["--plant-port=0", "--gcs-port=0", "--model=6dof", f"--mission={mission}"]

    a = ap_main.build_parser().parse_args([*a_args(SURVEY),
                                           f"--mission-store={tmp_path / 'm.json'}"])
    rc = ap_main.config_from_args(a)
    assert rc.origin == geodetic.make_origin(59.0, 10.5, 0.0)
    ap = Autopilot3(rc)
    try:
        mis = ap.gcs.mission
        assert [tuple(i._replace(current=0)) for i in mis.server.items] == [
            tuple(i._replace(current=0)) for i in ITEMS]
        assert mis.origin == rc.origin and len(stored(tmp_path / "m.json")) == 10
        h = mis.home_position()
        assert (h.latitude, h.longitude) == (590_000_000, 105_000_000)
        assert mis.set_current(4)
    finally:
        ap.close()
    # restarted with the same command line (after a crash): the stored mission is the one
    # flown, so it is kept with its progress; another --mission replaces it (current 0)
    ap = Autopilot3(ap_main.config_from_args(a))
    try:
        assert (len(ap.gcs.mission.server.items), ap.gcs.mission.server.current) == (10, 4)
    finally:
        ap.close()
    other = tmp_path / "other.waypoints"
    other.write_text(SURVEY.read_text().replace("5.000000\t1\n", "6.000000\t1\n"))
    a2 = ap_main.build_parser().parse_args([*a_args(other),
                                            f"--mission-store={tmp_path / 'm.json'}"])
    ap = Autopilot3(ap_main.config_from_args(a2))
    try:
        srv = ap.gcs.mission.server
        assert (len(srv.items), srv.current, srv.items[1].z) == (10, 0, 6.0)
    finally:
        ap.close()



def test_mode_auto_goes_to_the_flight_and_the_heartbeat_says_auto(tmp_path):
    """DO_SET_MODE AUTO / GUIDED (ArduSub's 3, 4) and MISSION_START go to the flight's modes
    (GcsCommands.fly: the 3-D autopilot's, autopilot/runtime/mission_modes.py): ACCEPTED when
    it takes them, DENIED with its reason in a STATUSTEXT when it refuses, UNSUPPORTED by a
    vehicle without them. Armed in AUTO the HEARTBEAT's custom_mode is AUTO; a failsafe's (or
    the mission end's) surfacing says SURFACE."""
    from autopilot.runtime.vehicle_modes import SUB_AUTO, SUB_GUIDED, vehicle_mode

    flag = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    r = Rig()
    try:
        assert r.port.set_mode(flag, SUB_AUTO) == M.MAV_RESULT_UNSUPPORTED
        assert any("3-D vehicle" in e for e in r.events), r.events
    finally:
        r.close()
    asked: list = []

    def fly(what, arg):
        asked.append((what, arg))
        return (what != "guided", "no position yet")

    r = Rig(fly=fly, mission_items=read_wpl(SURVEY.read_text()))
    try:
        assert r.port.set_mode(flag, SUB_AUTO) == M.MAV_RESULT_ACCEPTED
        assert r.port.set_mode(flag, SUB_GUIDED) == M.MAV_RESULT_DENIED
        assert any(e == "GUIDED refused: no position yet" for e in r.events), r.events
        assert r.port.command(M.MAV_CMD_MISSION_START, (2, 0, 0, 0, 0, 0, 0), None) == \
            M.MAV_RESULT_ACCEPTED
        assert asked == [("auto", None), ("guided", None), ("start", (2, 0))]
        r.set(armed=True, auto_mode=True)
        assert vehicle_mode(r.status) == SUB_AUTO
        r.set(auto_mode=False, guided_mode=True)
        assert vehicle_mode(r.status) == SUB_GUIDED
        r.set(action=2)  # a failsafe's surfacing (MISSION_END's too) says SURFACE
        assert vehicle_mode(r.status) == 9
    finally:
        r.close()


def test_the_origin_survives_a_restart_with_the_mission(tmp_path):
    """SET_GPS_GLOBAL_ORIGIN is stored with the held mission (--mission-store), so that an
    autopilot restarted mid-mission without --origin places the stored mission where it was
    (not on its home); with --origin given, that one is used and a warning names the stored
    one when they differ."""
    from autopilot.geodetic import make_origin

    store = tmp_path / "m.json"
    r = Rig(mission_store=str(store), mission_items=ITEMS)
    try:
        assert r.port.mission.origin is None
        t = r.gcs.ask(M.MAVLink_set_gps_global_origin_message(1, 590_010_000, 105_020_000,
                                                              3_000),
                      "STATUSTEXT", cond=lambda m: m.text.startswith("origin "))
        assert t is not None
    finally:
        r.close()
    assert json.loads(store.read_text())["origin"] == pytest.approx([59.001, 10.502, 3.0])
    again = Rig(mission_store=str(store))
    try:
        o = again.port.mission.origin
        assert o is not None and (o.lat_deg, o.lon_deg, o.alt_m) == pytest.approx(
            (59.001, 10.502, 3.0))
        assert len(again.port.mission.server.items) == 10
    finally:
        again.close()
    other = Rig(mission_store=str(store), origin=make_origin(59.0, 10.5))
    try:
        assert other.port.mission.origin == make_origin(59.0, 10.5)
        assert any("differs from --origin" in e for e in other.events), other.events
    finally:
        other.close()
