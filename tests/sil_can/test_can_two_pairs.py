"""Both fin pairs of a 3-D vehicle over CAN (issue 24), at the link level on python-can's
virtual bus: the autopilot's link (``rudder=True`` / ``rudder_actuator_id``) commands the
elevator and the rudder, the simulated servo node answers each with its own model, both are
reported; a spoofed rudder status is counted and latched as a conflict (as the elevator's);
malformed frames are counted and dropped, never acted upon."""

from __future__ import annotations

import math
import uuid

import can
import pytest

from autopilot.runtime import dronecan_codec as dc
from autopilot.runtime import servo_codec as sc
from autopilot.runtime.dronecan_link import DronecanLink
from autopilot.runtime.fin_servo import FinServo, servo_reports
from autopilot.runtime.servo_link import ServoLink
from sim_plant.models.servo_model import ServoConfig, ServoModel
from sim_plant.processes.servo_dronecan import DronecanServoNode
from sim_plant.processes.servo_node import ServoNode

H = 0.005


def _buses(n: int) -> list[can.BusABC]:
    ch = f"two-pairs-{uuid.uuid4().hex}"
    return [can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
            for _ in range(n)]


def _serve(node, bus: can.BusABC, now: float) -> None:
    """The servo node handles every frame waiting on its bus (lockstep; python-can's virtual
    bus delivers a frame into the other buses' queues within send(), so none is in flight)."""
    while (msg := bus.recv(timeout=0.0)) is not None:
        node.handle_lockstep(msg, now)


def _links(protocol: str):
    ap_bus, srv_bus, spoof_bus = _buses(3)
    elev, rud = ServoModel(ServoConfig()), ServoModel(ServoConfig())
    if protocol == "dbc":
        link: FinServo = ServoLink(ap_bus, lockstep=True, rudder=True)
        node = ServoNode(srv_bus, elev, period_s=H, lockstep=True, rudder_model=rud)
    else:
        link = DronecanLink(ap_bus, lockstep=True, node_id=10, servo_node_id=20, actuator_id=1,
                            rudder_actuator_id=2)
        node = DronecanServoNode(srv_bus, elev, period_s=H, lockstep=True, node_id=20,
                                 actuator_id=1, rudder_actuator_id=2, rudder_model=rud)
    return link, node, srv_bus, spoof_bus, (elev, rud)


def _fly(link, node, srv_bus, steps: int, e_deg: float, r_deg: float):
    got = (None, None)
    for k in range(steps):
        t = k * H
        link.poll(t)
        link.send_pair(math.radians(e_deg), math.radians(r_deg), t, step=k)
        _serve(node, srv_bus, t)
        got = link.wait_pair(k + 1, t + H, 0.5)
    return got


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_two_actuators_commanded_and_reported(protocol: str) -> None:
    link, node, srv_bus, spoof_bus, (elev, rud) = _links(protocol)
    try:
        e, r = _fly(link, node, srv_bus, 200, 4.0, -7.0)  # 1 s: 10 servo lags
        assert e is not None and r is not None
        assert elev.x == pytest.approx(4.0, abs=0.1) and rud.x == pytest.approx(-7.0, abs=0.1)
        rep = link.rudder_report()
        assert rep is not None and rep.t_status == pytest.approx(200 * H)
        assert math.degrees(rep.fin_angle_rad) == pytest.approx(rud.x, abs=0.02)
        assert math.degrees(link.fin_angle_rad) == pytest.approx(elev.x, abs=0.02)
        srv, rsrv = servo_reports(link)
        assert not (srv.fault or rsrv.fault or srv.conflict or rsrv.conflict)
        assert link.conflict is False
        st = link.stats()
        assert st["sent"] == 200 and st["rudder_conflict_status_tid" if protocol == "dronecan"
                                        else "rudder_conflict_status_counter"] == 0
        # a non-finite rudder angle: the rudder's last one, counted
        link.send_pair(math.radians(4.0), math.nan, 200 * H, step=200)
        assert link.stats()["nonfinite"] == 1
    finally:
        link.close()
        srv_bus.shutdown()
        spoof_bus.shutdown()


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_spoofed_rudder_status_is_counted_and_latched(protocol: str) -> None:
    link, node, srv_bus, spoof_bus, (_elev, rud) = _links(protocol)
    try:
        _fly(link, node, srv_bus, 200, 2.0, 3.0)
        before = link.rudder_report()
        t = 200 * H
        if protocol == "dbc":  # a stale counter right after the servo's: a second source
            last = link.rudder_status
            forged = sc.RudderStatus(25.0, 25.0, sc.STATE_ENABLED, 0, (last.counter - 3) % 16,
                                     last.step_lsb)
            spoof_bus.send(can.Message(arbitration_id=sc.RUD_STATUS_ID,
                                       data=sc.encode_status(forged, sc.RUD_STATUS_ID),
                                       is_extended_id=False))
            reason = "rudder_conflict_status_stale"
        else:  # the rudder's Status from a second node id
            for m in dc.encode_status(2, math.radians(25.0), 0.0, 33, 5, t):
                spoof_bus.send(m)
            reason = "rudder_conflict_foreign_status"
        assert link.poll(t) == []  # refused: not acted upon
        rep = link.rudder_report()
        assert rep.fin_angle_rad == before.fin_angle_rad  # the forged 25 deg not taken
        assert rep.conflict and link.conflict  # latched, as the elevator's would be
        assert link.stats()[reason] == 1
        assert servo_reports(link)[1].conflict
        assert rud.x == pytest.approx(3.0, abs=0.2)
    finally:
        link.close()
        srv_bus.shutdown()
        spoof_bus.shutdown()


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_malformed_rudder_frames_are_counted_and_dropped(protocol: str) -> None:
    link, node, srv_bus, spoof_bus, _models = _links(protocol)
    try:
        _fly(link, node, srv_bus, 10, 1.0, 1.0)
        before = link.rudder_report()
        t = 10 * H
        if protocol == "dbc":
            good = bytearray(sc.encode_status(sc.RudderStatus(9.0, 9.0), sc.RUD_STATUS_ID))
            bad_crc = bytes(good[:7]) + bytes(((good[7] + 1) & 0xFF,))
            elev_copy = sc.encode_status(sc.Status(9.0, 9.0))  # FIN_STATUS bytes on 0x182
            for data in (bad_crc, bytes(good[:5]), elev_copy):
                spoof_bus.send(can.Message(arbitration_id=sc.RUD_STATUS_ID, data=data,
                                           is_extended_id=False))
            spoof_bus.send(can.Message(arbitration_id=sc.RUD_STATUS_ID, is_remote_frame=True,
                                       is_extended_id=False, dlc=8))
        else:
            frames = dc.encode_status(2, math.radians(9.0), 0.0, 20, 3, t)
            spoof_bus.send(frames[1])  # a continuation without its start
            spoof_bus.send(can.Message(arbitration_id=frames[0].arbitration_id, data=b"",
                                       is_extended_id=True))
            spoof_bus.send(can.Message(arbitration_id=frames[0].arbitration_id,
                                       data=frames[0].data, is_extended_id=False))
        assert link.poll(t) == []
        assert link.rudder_report() == before  # nothing acted upon, nothing latched
        st = link.stats()
        assert link.conflict is False
        if protocol == "dbc":
            assert st["rx_bad_crc"] == 2 and st["rx_wrong_length"] == 1
            assert st["rx_remote_frame"] == 1
        else:
            assert st["rx_bad_transfer"] >= 1 and st["rx_empty"] == 1
            assert st["rx_standard_id"] == 1
    finally:
        link.close()
        srv_bus.shutdown()
        spoof_bus.shutdown()


def test_one_pair_links_are_unchanged() -> None:
    """A 2-D vehicle's links: one command per step, no rudder report, send_pair counted."""
    for link in (ServoLink(None, lockstep=True), DronecanLink(None, lockstep=True)):
        assert link.rudder_report() is None
        assert servo_reports(link)[1] is None
        link.send_pair(0.01, 0.02, 0.0, step=0)
        assert link.stats()["rudder_unsent"] == 1
    dl = DronecanLink(None, lockstep=True)
    dl.send_command(0.01, 0.0, step=0)
    got = dc.Receiver(accept=(dc.ARRAY_COMMAND_ID,)).feed(dl.last_frames[-1])
    assert got is not None and len(got.commands) == 1
