"""The DroneCAN servo profile in process (docs/dronecan.md): the frames against pydronecan's own
node-level API, the receiver's refusals, the autopilot's link (offline, health, conflicts), and
the failsafes on what the vehicle does, the same on both profiles."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys

import can
import dronecan
import numpy as np
import pytest
from dronecan import transport

from autopilot.params import Params, preset_values
from autopilot.runtime import dronecan_codec as dc
from autopilot.runtime.dronecan_link import DronecanLink
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.servo_chain import DronecanChain
from sim_plant.processes.servo_dronecan import DronecanServoNode, health_of
from sim_plant.processes.servo_node import Fault, ServoConfig, ServoModel

ACT = dronecan.uavcan.equipment.actuator


def _transfer(frames: list[can.Message]) -> transport.Transfer:
    """pydronecan's own reassembly of our frames (as a pydronecan node receives them)."""
    tm = transport.TransferManager()
    got = None
    for m in frames:
        got = tm.receive_frame(transport.Frame(m.arbitration_id, m.data)) or got
    assert got is not None
    tr = transport.Transfer()
    tr.from_frames(got)
    return tr


def test_array_command_is_pydronecans() -> None:
    frames = dc.encode_array_command([(1, 0.25)], source=10, transfer_id=7)
    assert len(frames) == 1 and frames[0].is_extended_id
    tr = _transfer(frames)
    assert (tr.data_type_id, tr.source_node_id, tr.transfer_id, tr.transfer_priority) == \
        (1010, 10, 7, dc.PRIO_COMMAND)
    c = tr.payload.commands[0]
    assert (c.actuator_id, c.command_type) == (1, ACT.Command().COMMAND_TYPE_POSITION)
    assert c.command_value == pytest.approx(0.25, abs=1e-4)
    ref = transport.Transfer(payload=ACT.ArrayCommand(commands=[ACT.Command(
        actuator_id=1, command_type=1, command_value=0.25)]), source_node_id=10, transfer_id=7,
        transfer_priority=1).to_frames()
    assert [bytes(f.bytes) for f in ref] == [bytes(m.data) for m in frames]


def test_status_is_a_two_frame_transfer_with_its_crc() -> None:
    frames = dc.encode_status(1, 0.1, -0.5, source=20, transfer_id=31)
    assert len(frames) == 2
    tails = [m.data[-1] for m in frames]
    assert tails[0] & 0xC0 == 0x80 and tails[1] & 0xC0 == 0x40  # SOT, then EOT
    assert tails[0] & 0x20 == 0 and tails[1] & 0x20 == 0x20  # the toggle
    assert all(t & 0x1F == 31 for t in tails)
    tr = _transfer(frames)  # pydronecan checks the CRC
    assert tr.payload.position == pytest.approx(0.1, abs=1e-4)
    assert tr.payload.speed == pytest.approx(-0.5, abs=1e-3)
    bad = [can.Message(arbitration_id=frames[0].arbitration_id, is_extended_id=True,
                       data=bytes([frames[0].data[0] ^ 1]) + bytes(frames[0].data[1:])),
           frames[1]]
    rx = dc.Receiver()
    assert [rx.feed(m) for m in bad] == [None, None] and rx.counters["bad_transfer"] == 1
    rx2 = dc.Receiver()
    got = [rx2.feed(m) for m in frames]
    assert got[0] is None and got[1].position == dc.f16(0.1) and got[1].source == 20


def test_receiver_counts_and_drops_bad_frames() -> None:
    rx = dc.Receiver(accept=(dc.ARRAY_COMMAND_ID, dc.STATUS_ID, dc.NODE_STATUS_ID))
    good = dc.encode_status(1, 0.2, 0.0, source=20, transfer_id=3)
    cases = [
        can.Message(arbitration_id=0x201, data=bytes(8), is_extended_id=False),  # DBC frame
        can.Message(arbitration_id=good[0].arbitration_id, data=b"", is_extended_id=True),
        can.Message(arbitration_id=good[0].arbitration_id | 0x80, data=bytes([0xC0]),
                    is_extended_id=True),  # a service frame
        can.Message(arbitration_id=good[0].arbitration_id & ~0x7F, data=bytes([0xC0]),
                    is_extended_id=True),  # anonymous
        can.Message(arbitration_id=(16 << 24) | (1030 << 8) | 20, data=bytes([0xC0]),
                    is_extended_id=True),  # a type this profile does not use
        good[1],  # a continuation without its start
        can.Message(arbitration_id=good[0].arbitration_id, data=bytes([0xC0]),
                    is_extended_id=True),  # a single-frame Status with no payload
        can.Message(arbitration_id=good[0].arbitration_id, is_error_frame=True),
    ]
    for m in cases:
        assert rx.feed(m) is None
    c = rx.counters
    assert (c["standard_id"], c["empty"], c["service"], c["anonymous"], c["unknown_type"],
            c["bad_transfer"], c["bad_payload"], c["error_frame"]) == (1, 1, 1, 1, 1, 1, 1, 1)
    nan = dc.encode_status(1, 0.0, 0.0, source=20, transfer_id=4)
    raw = bytearray(transport.Transfer(payload=ACT.Status(actuator_id=1, position=float("nan")),
                                       source_node_id=20, transfer_id=4,
                                       transfer_priority=16).to_frames()[0].bytes)
    assert rx.feed(can.Message(arbitration_id=nan[0].arbitration_id, data=bytes(raw),
                               is_extended_id=True)) is None
    tr = transport.Transfer(payload=ACT.Status(actuator_id=1, position=float("nan")),
                            source_node_id=20, transfer_id=4, transfer_priority=16)
    got = [rx.feed(can.Message(arbitration_id=f.message_id, data=bytes(f.bytes),
                               is_extended_id=True)) for f in tr.to_frames()]
    assert got == [None, None] and c["not_finite"] == 1
    # a flood of start frames that never end holds at most max_partial transfers
    for tid in range(32):
        for src in range(1, 20):
            rx.feed(can.Message(arbitration_id=(16 << 24) | (1011 << 8) | src,
                                data=bytes([1, 2, 3, 4, 5, 6, 7, 0x80 | tid]),
                                is_extended_id=True))
    assert len(rx._partial) <= rx.max_partial
    assert [type(rx.feed(m)).__name__ for m in good] == ["NoneType", "ActuatorStatus"]


def test_encoders_refuse_bad_values() -> None:
    for bad in (float("nan"), float("inf"), "1", None):
        with pytest.raises(ValueError):
            dc.encode_array_command([(1, bad)], 10, 0)
    with pytest.raises(ValueError):
        dc.encode_array_command([], 10, 0)
    with pytest.raises(ValueError):
        dc.encode_status(1, 0.0, 0.0, source=0, transfer_id=0)
    with pytest.raises(ValueError):
        dc.encode_node_status(0, 4, 0, 10, 0)
    with pytest.raises(ValueError):
        DronecanLink(None, node_id=20, servo_node_id=20)


def test_link_reports_offline_health_and_conflicts() -> None:
    lk = DronecanLink(None, lockstep=True)
    lk.send_command(0.1, 0.0, step=0)
    assert not lk.fault
    lk.send_command(0.1, 3.1, step=1)  # no NodeStatus from the servo for 3 s: offline
    assert lk.offline() and lk.fault and lk.stats()["went_offline"] == 1
    for m in dc.encode_node_status(3, dc.HEALTH_OK, dc.MODE_OPERATIONAL, 20, 0):
        lk.handle(m, 3.2)
    assert not lk.fault
    for m in dc.encode_node_status(4, dc.HEALTH_ERROR, dc.MODE_OPERATIONAL, 20, 1):
        lk.handle(m, 4.0)
    assert lk.fault  # the servo says ERROR
    for m in dc.encode_node_status(5, dc.HEALTH_OK, dc.MODE_MAINTENANCE, 20, 2):
        lk.handle(m, 5.0)
    assert lk.fault and not lk.conflict
    for m in dc.encode_status(1, 0.3, 0.0, source=21, transfer_id=0):  # another node
        lk.handle(m, 5.0)
    assert lk.conflict and lk.stats()["conflict_foreign_status"] == 1 and lk.status is None
    lk2 = DronecanLink(None)
    lk2.send_command(0.0, 0.0)
    for m in dc.encode_array_command([(1, 0.5)], source=11, transfer_id=0):
        lk2.handle(m, 0.1)
    assert lk2.conflict and lk2.stats()["conflict_foreign_cmd"] == 1
    lk3 = DronecanLink(None)
    for m in dc.encode_node_status(1, 0, 0, source=10, transfer_id=0):  # our own id
        lk3.handle(m, 0.0)
    assert lk3.conflict and lk3.stats()["conflict_own_id"] == 1


def test_link_sends_at_most_the_command_rate_in_real_time() -> None:
    lk = DronecanLink(None, cmd_hz=50.0)
    sent = [lk.send_command(0.01 * k, k * 0.005) for k in range(200)]  # 1 s at 200 Hz
    assert sum(v is not None for v in sent) == 50 and lk.skipped == 150
    assert lk.send_command(float("nan"), 1.0) == lk.last_cmd_rad and lk.nonfinite == 1


def test_servo_node_health_follows_its_state() -> None:
    m = ServoModel(ServoConfig(report_faults=True), (Fault("stuck", None, 1.0),))
    assert health_of(m)[:2] == (dc.HEALTH_OK, dc.MODE_INITIALIZATION)
    m.command(0.0, 10.0, True)
    m.advance(0.1)
    assert health_of(m)[:2] == (dc.HEALTH_OK, dc.MODE_OPERATIONAL)
    m.advance(0.5)  # no command for the 0.2 s timeout: the fin at its safe angle
    assert health_of(m)[:2] == (dc.HEALTH_WARNING, dc.MODE_OPERATIONAL)
    m.command(1.2, 10.0, True)
    m.advance(1.3)
    h, _, vendor = health_of(m)
    assert h == dc.HEALTH_ERROR and vendor >> 8 & 0x01  # FAULT_STUCK in the vendor code


def test_lockstep_servo_answers_each_transfer_and_resends_a_repeat() -> None:
    class Wire:
        def __init__(self):
            self.sent = []

        def send(self, m, timeout=None):
            self.sent.append(m)

    w = Wire()
    node = DronecanServoNode(w, ServoModel(ServoConfig()), period_s=0.005, lockstep=True)
    cmd = dc.encode_array_command([(1, 0.1)], 10, 5)
    assert node.handle_lockstep(cmd[0], 0.0)
    st = [m for m in w.sent if (m.arbitration_id >> 8) & 0xFFFF == dc.STATUS_ID]
    assert len(st) == 2 and st[-1].data[-1] & 0x1F == 6  # the Status of step k + 1
    n = len(w.sent)
    assert not node.handle_lockstep(cmd[0], 0.0)  # the same transfer: answered again
    assert len(w.sent) == n + 2 and node.stats["retransmissions"] == 1
    assert not node.handle_lockstep(dc.encode_array_command([(1, 0.1)], 10, 30)[0], 0.0)
    assert node.stats["stale"] == 1  # 25 transfers ahead: refused
    # ... and, 0 s after the owner's last command, a second node using its id: SAFE latched
    assert node.stats["conflict_stale"] == 1 and node.summary()["safe"]["latched"]
    assert not node.handle_lockstep(dc.encode_array_command([(2, 0.1)], 10, 6)[0], 0.0)
    assert node.stats["not_mine"] == 1
    # another node: a conflict; in SAFE its transfer (the next in cadence) still clocks the
    # lockstep model, the command itself ignored
    assert node.handle_lockstep(dc.encode_array_command([(1, 0.1)], 11, 6)[0], 0.001)
    assert node.conflict and node.stats["conflict_foreign_cmd"] == 1
    assert node.model.tracked() == 5.0


def test_chain_rounds_to_float16_and_lags() -> None:
    ch = DronecanChain(ServoConfig(lambda_s=0.1, limit_deg=30.0), 0.005)
    a = ch.step(0, math.radians(10.0))
    exact = dc.f16(math.radians(10.0)) * (1 - math.exp(-0.05))
    assert a == pytest.approx(dc.f16(exact), abs=1e-12)
    assert ch.autopilot.last_cmd_rad == dc.f16(math.radians(10.0))
    ids = Params({"DC_NODE_ID": 30, "DC_SRV_NODE_ID": 31, "DC_ACT_ID": 4})
    ch2 = DronecanChain(ServoConfig(), 0.005, params=ids)
    assert ch2.step(0, 0.1) is not None and ch2.node.node_id == 31
    assert ch2.autopilot.last_frames[-1].arbitration_id & 0x7F == 30


def test_dronecan_flies_case_i_as_the_dbc_servo() -> None:
    a = run(RunSpec(duration_s=30.0, servo=ServoConfig())).summary
    b = run(RunSpec(duration_s=30.0, servo=ServoConfig(), servo_protocol="dronecan")).summary
    assert b["finite"] and abs(b["settle_time_s"] - a["settle_time_s"]) < 0.1
    assert abs(b["final_z_e"] - a["final_z_e"]) < 0.002


def _event_t(events: list[str], trig: str) -> float | None:
    for e in events:
        if f"FAILSAFE {trig}" in e:
            return float(e.split("t=")[1].split("s")[0])
    return None


# stuck: the paper's law, whose command moves at once (and chatters: the two profiles' grids,
# 0.01 deg and float16, then part the trajectories by tenths of a metre); silent: the field law
@pytest.mark.parametrize("kind,trig,latest,preset,dt_tol,z_tol", [
    ("stuck", "SERVO_FOLLOW", 1.5, "paper", 0.2, 0.5),
    ("silent", "SERVO_SILENT", 0.25, "field", 0.005, 0.05)])
def test_servo_faults_and_failsafes_are_the_same_on_both_profiles(kind, trig, latest, preset,
                                                                  dt_tol, z_tol) -> None:
    """A fault at 30 s: the failsafe comes within the supervisor's latency on both profiles and
    at nearly the same time, and the vehicle does the same on both: depth and pitch close to
    the end, no NaN command. (Neither fin can surface the vehicle here: a stuck fin cannot
    move, and the plant holds the last reported angle of a silent one, docs/failsafes.md.)"""
    t0 = 30.0
    runs, times = {}, {}
    for protocol in ("dbc", "dronecan"):
        r = run(RunSpec(duration_s=45.0, servo=ServoConfig(), servo_protocol=protocol,
                        servo_faults=(Fault(kind, None, t0),), supervise=True,
                        params=preset_values(preset)))
        t = _event_t(r.summary["failsafe_events"], trig)
        assert t is not None and t0 < t <= t0 + latest, (protocol, r.summary["failsafe_events"])
        assert np.isfinite(r.data[:, list(r.columns).index("delta_c")]).all()
        runs[protocol], times[protocol] = r, t
    assert abs(times["dbc"] - times["dronecan"]) <= dt_tol + 1e-9, times
    cols = list(runs["dbc"].columns)
    for name, tol in (("z", z_tol), ("theta", math.radians(10 * z_tol))):
        a, b = (runs[p].data[:, cols.index(name)] for p in ("dbc", "dronecan"))
        assert a.shape == b.shape and np.abs(a - b).max() < tol, (name, np.abs(a - b).max())


def test_servo_reporting_its_fault_raises_servo_fault_on_dronecan() -> None:
    """--report-faults: the stuck fin's health goes ERROR in NodeStatus (the next simulated
    second after the onset, when the servo publishes it): SERVO_FAULT latches; on the DBC
    profile the fault bit comes in the next FIN_STATUS."""
    t0 = 2.0
    out = {}
    for protocol in ("dbc", "dronecan"):
        r = run(RunSpec(duration_s=6.0, servo=ServoConfig(report_faults=True),
                        servo_protocol=protocol, servo_faults=(Fault("stuck", None, t0),),
                        supervise=True))
        out[protocol] = _event_t(r.summary["failsafe_events"], "SERVO_FAULT")
    assert out["dbc"] is not None and t0 <= out["dbc"] <= t0 + 0.02
    assert out["dronecan"] is not None and t0 <= out["dronecan"] <= t0 + 1.0 + 0.02, out


@pytest.mark.parametrize("bad,why", [
    (["--can-key={key}"], "no authentication"),
    (["--param", "DC_SRV_NODE_ID=10"], "own DroneCAN node ids"),
    (["--param", "DC_CMD_HZ=50", "--clock=lockstep"], "one ArrayCommand per control step"),
    (["--param", "DC_ACT_ID=0"], "DC_ACT_ID")])
def test_dronecan_bad_configuration_is_one_line_and_exit_2(tmp_path, bad, why) -> None:
    """A CAN key (the DBC profile's), one node id for both, a lockstep command rate below the
    control rate, actuator id 0 (ids are 1-based): one line, exit 2, before any bus."""
    key = tmp_path / "key"
    key.write_text("ab" * 32)
    r = subprocess.run([sys.executable, "-m", "autopilot.runtime.main", "--servo",
                        "--servo-protocol=dronecan", "--plant-port=0", "--gcs-port=0",
                        *(b.format(key=key) for b in bad)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert why in r.stderr, r.stderr


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_realtime_chain_on_an_echoing_bus_sees_no_second_sender(tmp_path, protocol) -> None:
    """Real time, the three processes on python-can's udp_multicast bus (which loops every
    node's frames back to it, unlike SocketCAN): a node's own frames coming back are counted
    as echoes, not as a second sender, so no SERVO_CONFLICT; the servo answers (no
    SERVO_SILENT before the run's last moments) on both profiles."""
    # a group alone does not keep other runs out: python-can's socket binds the port on every
    # address, and Linux then hands it every joined group's datagrams on that port; a port of
    # its own (python-can's CAN_CONFIG) does
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "CAN_CONFIG": json.dumps({"port": port})}
    r = subprocess.run([sys.executable, "-m", "sim_plant.processes.sil", "--servo",
                        f"--servo-protocol={protocol}", "--clock=realtime", "--duration=5",
                        "--can-interface=udp_multicast", "--can-channel=239.74.163.2",
                        "--no-plots", "--quiet", f"--out={tmp_path}"],
                       capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    ev = s["failsafe"]["events"]
    assert not [e for e in ev if "SERVO_CONFLICT" in e], ev
    late = [e for e in ev if "SERVO_SILENT" in e and float(e.split("t=")[1].split("s")[0]) < 4.5]
    assert not late, ev
    ap = s["servo"]["autopilot_link"]
    assert not ap["conflict"] and ap["sent"] > 500
    assert ap.get("echo", ap.get("echoes", 0)) > 0  # the bus did loop our frames back


@pytest.mark.parametrize("gap_s, conflict", [(0.118, False), (0.001, True)])
def test_a_gap_the_queue_dropped_is_not_a_second_servo(gap_s, conflict) -> None:
    """Real time, the link's socket queue overflowed while the node could not read (start-up,
    a CPU stall: what failed CI on a loaded machine): 22 Statuses were dropped, the link reads
    the next one right after the last queued one, 23 transfer ids on. The interface stamped
    it 118 ms after the last (the servo's stream went on): no conflict. The same jump stamped
    1 ms after the last is a second node with the servo's id."""
    lk = DronecanLink(None)
    t_bus = 100.0
    for tid in range(6):
        t_bus += 0.005
        for m in dc.encode_status(1, 0.1, 0.0, source=20, transfer_id=tid, timestamp=t_bus):
            lk.handle(m, 0.005 * tid)
    for m in dc.encode_status(1, 0.1, 0.0, source=20, transfer_id=28, timestamp=t_bus + gap_s):
        lk.handle(m, 0.03)  # processed one tick later on the node's own clock
    assert lk.conflict is conflict and lk.stats()["conflict_status_tid"] == int(conflict)
