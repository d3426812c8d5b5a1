"""issue #22 item 13: uavcan.protocol.GetNodeInfo (1) and RestartNode (5) answered by both
DroneCAN nodes (the autopilot's DronecanLink and the simulated servo), queried by a pydronecan
node as the DroneCAN GUI tool and ArduPilot's node list do, in process on python-can's virtual
bus (no vcan)."""

from __future__ import annotations

import math
import time
import uuid

import can
import dronecan
import pytest
from dronecan.driver.common import AbstractDriver, CANFrame

from autopilot.runtime import dronecan_codec as dc
from autopilot.runtime import dronecan_node as dn
from autopilot.runtime.dronecan_link import DronecanLink
from sim_plant.processes.servo_dronecan import DronecanServoNode
from sim_plant.processes.servo_node import ServoConfig, ServoModel

PROTO = dronecan.uavcan.protocol
MAGIC = PROTO.RestartNode.Request().MAGIC_NUMBER


class _VirtualDriver(AbstractDriver):
    """pydronecan's driver interface on a python-can virtual bus (pydronecan's own python-can
    driver calls ``flush_tx_buffer``, which python-can's virtual bus does not implement)."""

    def __init__(self, channel: str) -> None:
        super().__init__()
        self.bus = can.Bus(interface="virtual", channel=channel)

    def send(self, message_id, message, extended=False, canfd=False):
        self.bus.send(can.Message(arbitration_id=message_id, data=bytes(message),
                                  is_extended_id=extended))
        self._tx_hook(CANFrame(message_id, bytearray(message), extended))

    def receive(self, timeout=None):
        m = self.bus.recv(timeout=timeout or 0.0)
        if m is None:
            return None
        f = CANFrame(m.arbitration_id, bytearray(m.data), m.is_extended_id)
        self._rx_hook(f)
        return f

    def close(self):
        self.bus.shutdown()


class _Bench:
    """A pydronecan node (id 100, the GUI tool's usual id) with the autopilot's link (10) and
    the servo (20) on one virtual bus; ``ask`` sends a request and services the three nodes
    until the response comes."""

    def __init__(self, armed: bool = False) -> None:
        ch = f"svc-{uuid.uuid4().hex}"
        self.armed = armed
        self.link = DronecanLink(can.Bus(interface="virtual", channel=ch), lockstep=False,
                                 node_id=10, servo_node_id=20, armed=lambda: self.armed)
        self.model = ServoModel(ServoConfig(), ())
        self.servo = DronecanServoNode(can.Bus(interface="virtual", channel=ch), self.model,
                                       period_s=0.005, lockstep=False, node_id=20)
        self.gui = dronecan.node.Node(_VirtualDriver(ch), node_id=100)

    def _pump(self) -> None:
        self.link.poll(time.monotonic())
        while (m := self.servo.bus.recv(timeout=0.0)) is not None:
            got = self.servo._receive(m, time.time(), time.monotonic())
            if got is not None:  # what auv-servo's real-time loop does with a command
                self.servo.take_command(got, self.model.t)

    def ask(self, request, dest: int, timeout_s: float = 3.0):
        got = []
        self.gui.request(request, dest, lambda e: got.append(e), timeout=timeout_s)
        end = time.monotonic() + timeout_s + 0.5
        while not got and time.monotonic() < end:
            self.gui.spin(0.002)
            self._pump()
        assert got, "no callback"
        assert got[0] is not None, f"node {dest} did not answer"
        return got[0].response

    def close(self) -> None:
        self.gui.close()
        self.link.close()
        self.servo.bus.shutdown()


@pytest.fixture
def bench():
    b = _Bench()
    yield b
    b.close()


def test_get_node_info_names_both_nodes(bench) -> None:
    bench.link.send_command(math.radians(3.0), time.monotonic(), step=0)  # the servo commanded
    ap = bench.ask(PROTO.GetNodeInfo.Request(), 10)
    sv = bench.ask(PROTO.GetNodeInfo.Request(), 20)
    assert ap.name.decode() == "org.auv.autopilot"
    assert sv.name.decode() == "org.auv.fin_servo"
    for r in (ap, sv):
        assert (r.software_version.major, r.software_version.minor) != (0, 0)
        uid = bytes(r.hardware_version.unique_id)
        assert len(uid) == 16 and any(uid)
        assert r.status.health == dc.HEALTH_OK and r.status.mode in (
            dc.MODE_OPERATIONAL, dc.MODE_INITIALIZATION)
    assert bytes(ap.hardware_version.unique_id) != bytes(sv.hardware_version.unique_id)
    assert ap.status.mode == dc.MODE_OPERATIONAL
    assert bench.link.services.counts["get_node_info"] == 1
    assert bench.servo.services.counts["get_node_info"] == 1


def test_restart_node_as_the_spec_says(bench) -> None:
    """A wrong magic number: ok = false. The autopilot armed: ok = false (it does not restart
    in flight); disarmed: ok = true. The servo: ok = false while commanded (a command within
    its command timeout), then ok = true and it restarts (its model and ownership reset:
    INITIALIZATION again, uptime 0)."""
    bad = PROTO.RestartNode.Request(magic_number=MAGIC ^ 1)
    good = PROTO.RestartNode.Request(magic_number=MAGIC)
    assert not bench.ask(bad, 10).ok and not bench.ask(bad, 20).ok
    bench.armed = True
    assert not bench.ask(good, 10).ok
    assert bench.link.services.counts["restart_refused"] == 2
    bench.armed = False
    assert bench.ask(good, 10).ok
    assert bench.link.restarts == 1
    # the servo: commanded, then restarted
    bench.link.send_command(math.radians(3.0), time.monotonic(), step=0)
    bench._pump()
    assert bench.servo.owner == 10 and bench.model.t_cmd is not None
    assert not bench.ask(good, 20).ok  # commanded just now: not in flight
    time.sleep(bench.model.cfg.cmd_timeout_s + 0.05)
    assert bench.ask(good, 20).ok
    assert bench.servo.owner is None and bench.model.t_cmd is None
    sv = bench.ask(PROTO.GetNodeInfo.Request(), 20)
    assert sv.status.mode == dc.MODE_INITIALIZATION and sv.status.uptime_sec == 0


def test_requests_for_other_nodes_and_broken_requests_are_not_answered() -> None:
    """A request to another node id is not ours; a service frame with an unknown service id
    or a broken transfer is counted and dropped; a response frame (we ask nothing) too."""
    link = DronecanLink(None, lockstep=True, node_id=10)
    req = dn.encode_request(PROTO.GetNodeInfo.Request(), source=100, dest=11, transfer_id=3)
    for m in req:
        assert link.handle(m, 0.0) is None
    assert link.last_frames == [] and link.services.counts["get_node_info"] == 0
    # an unknown service (uavcan.protocol.param.GetSet, 11) to us: counted, not answered
    gs = dn.encode_request(PROTO.param.GetSet.Request(index=0), source=100, dest=10,
                           transfer_id=4)
    for m in gs:
        link.handle(m, 0.0)
    assert link.rx.counters["unknown_type"] >= 1
    # GetNodeInfo to us, its single frame with the wrong toggle: a broken transfer
    ok = dn.encode_request(PROTO.GetNodeInfo.Request(), source=100, dest=10, transfer_id=5)
    assert len(ok) == 1
    bad = can.Message(arbitration_id=ok[0].arbitration_id,
                      data=bytes(ok[0].data[:-1]) + bytes([ok[0].data[-1] | 0x20]),
                      is_extended_id=True)
    before = link.rx.counters["bad_transfer"]
    link.handle(bad, 0.0)
    assert link.rx.counters["bad_transfer"] == before + 1
    sent = []
    link._send = lambda frames: sent.extend(frames)  # what the link answers
    for m in ok:
        link.handle(m, 0.0)
    assert sent, "GetNodeInfo to us was not answered"
    resp = dn.decode_frames(sent)
    assert resp.payload.name.decode() == "org.auv.autopilot"
    assert (resp.source_node_id, resp.dest_node_id, resp.transfer_id) == (10, 100, 5)
    assert not resp.request_not_response and len(sent) > 1  # a multi-frame response


def test_reader_link_never_answers() -> None:
    """The plant's reader view of the bus has the autopilot's id but is not a node."""
    link = DronecanLink(None, lockstep=True, node_id=10, reader=True)
    sent = []
    link._send = lambda frames: sent.extend(frames)
    for m in dn.encode_request(PROTO.GetNodeInfo.Request(), source=100, dest=10,
                               transfer_id=1):
        link.handle(m, 0.0)
    assert sent == []
