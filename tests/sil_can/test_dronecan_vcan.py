"""The DroneCAN servo profile on a REAL SocketCAN bus (docs/dronecan.md), against pydronecan
nodes written here (its own Node, scheduler and python-can driver: an independent
implementation of the protocol):

* a pydronecan node commands ``auv-servo --protocol dronecan`` and reads its Status and
  NodeStatus;
* a pydronecan node is the fin servo, commanded by ``auv-autopilot`` flying ``auv-plant`` in
  real time;
* ``auv-sil --servo --servo-protocol dronecan`` (three processes, lockstep) equals the
  in-process run and is byte-identical run to run; a fault the servo reports raises
  SERVO_FAULT.

Skipped (with the reason) unless vcan0 exists; on a kernel without CAN, tests/sil_can/test_can_uml.py
runs this file inside tools/with-vcan (User-Mode Linux).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from autopilot.runtime import dronecan_codec as dc
from autopilot.vehicle import load_vehicle
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from sim_plant.processes.servo_node import ServoConfig
from tests.support.require import native_vcan_mark

HAVE_VCAN = os.path.exists("/sys/class/net/vcan0")
REASON = "no vcan0 (tests/sil_can/test_can_uml.py runs this file through tools/with-vcan)"
pytestmark = native_vcan_mark(None if HAVE_VCAN else REASON)
PY = sys.executable
H = 1.0 / 200.0


def _node(node_id: int):
    """A pydronecan node on vcan0 through pydronecan's own SocketCAN driver (raw socket, not
    python-can: its python-can driver calls ``flush_tx_buffer``, which python-can 4.6's
    socketcan bus does not implement)."""
    import dronecan
    from dronecan.driver.socketcan import SocketCAN

    return dronecan.node.Node(SocketCAN("vcan0"), node_id=node_id,
                              mode=dronecan.uavcan.protocol.NodeStatus().MODE_OPERATIONAL)


def _spin(node, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node.spin(0.01)


def _wait_file(path: Path, proc: subprocess.Popen, timeout: float = 20.0) -> dict:
    end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, f"exited {proc.returncode}"
        assert time.monotonic() < end, f"no {path}"
        time.sleep(0.02)
    return json.loads(path.read_text())


def test_pydronecan_node_commands_auv_servo_and_reads_its_status(tmp_path) -> None:
    import dronecan

    act = dronecan.uavcan.equipment.actuator
    sv = subprocess.Popen([PY, "-m", "sim_plant.processes.servo_node", "--protocol=dronecan",
                           "--clock=realtime", "--period=0.01", "--duration=6",
                           f"--ready-file={tmp_path / 'ready.json'}",
                           f"--summary={tmp_path / 'summary.json'}"])
    node = _node(10)
    try:
        _wait_file(tmp_path / "ready.json", sv)
        status: list[tuple[float, int, int, float]] = []
        health: list[tuple[float, int, int, int]] = []
        t0 = time.monotonic()
        node.add_handler(act.Status, lambda e: status.append(
            (time.monotonic() - t0, e.transfer.source_node_id, e.message.actuator_id,
             e.message.position)))
        node.add_handler(dronecan.uavcan.protocol.NodeStatus, lambda e: health.append(
            (time.monotonic() - t0, e.transfer.source_node_id, e.message.health,
             e.message.mode)))
        cmd = act.ArrayCommand(commands=[act.Command(
            actuator_id=1, command_type=act.Command().COMMAND_TYPE_POSITION,
            command_value=0.2)])
        handle = node.periodic(0.02, lambda: node.broadcast(cmd, priority=1))  # 50 Hz
        _spin(node, 2.0)
        handle.remove()
        t_stop = time.monotonic() - t0
        _spin(node, 1.5)
    finally:
        node.close()
        sv.terminate()
        sv.wait(10)
    mine = [s for s in status if s[1] == 20 and s[2] == 1]
    assert len(mine) > 100, len(status)  # 100 Hz Status
    late = [p for t, *_, p in mine if 1.0 < t < t_stop]
    assert late and all(abs(p - dc.f16(0.2)) < 2e-3 for p in late), late[:5]
    after = [p for t, *_, p in mine if t > t_stop + 1.0]  # command timeout: the safe angle 0
    assert after and all(abs(p) < 2e-3 for p in after), after[:5]
    srv = [h for h in health if h[1] == 20]
    assert 2 <= len(srv) <= 6, srv  # 1 Hz
    during = [h for h in srv if 0.5 < h[0] < t_stop]
    assert during and all(h[2] == dc.HEALTH_OK and h[3] == dc.MODE_OPERATIONAL for h in during)
    assert any(h[2] == dc.HEALTH_WARNING for h in srv if h[0] > t_stop + 0.3), srv
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["protocol"] == "dronecan" and s["owner"] == 10 and not s["conflict"]


def test_pydronecan_servo_is_commanded_by_the_autopilot(tmp_path) -> None:
    """auv-autopilot (--servo-protocol dronecan) flies auv-plant in lockstep; the fin servo is a
    pydronecan node here: it takes the ArrayCommand entries of actuator 1 and answers each
    with a Status of the fin after one control period of the vehicle's first-order lag. The
    lockstep convention (docs/dronecan.md: the answer to command k carries transfer id k + 1)
    comes from pydronecan's own transfer counter, primed by one Status at start-up. The plant
    reads the fin from that Status. The commands come from node 10 at every control step; the
    vehicle dives to its path (21 m) and no servo failsafe fires."""
    import dronecan

    act = dronecan.uavcan.equipment.actuator
    lam = load_vehicle().lambda_s
    node = _node(20)
    fin = {"x": 0.0}
    cmds: list[tuple[int, int, int, float]] = []

    def status() -> None:
        node.broadcast(act.Status(actuator_id=1, position=fin["x"], force=0.0, speed=0.0,
                                  power_rating_pct=127), priority=16)

    def on_cmd(e) -> None:
        for c in e.message.commands:
            if c.actuator_id == 1:
                cmds.append((e.transfer.source_node_id, e.transfer.transfer_id,
                             c.command_type, c.command_value))
                fin["x"] = c.command_value + (fin["x"] - c.command_value) * math.exp(-H / lam)
                status()

    node.add_handler(act.ArrayCommand, on_cmd)
    status()  # the servo's position at start-up (transfer id 0)
    ap_dir, pl_dir = tmp_path / "ap", tmp_path / "pl"
    common = ["--servo", "--servo-protocol=dronecan", "--clock=lockstep", "--duration=5",
              "--initial=-4,15,0"]
    ap = subprocess.Popen([PY, "-m", "autopilot.runtime.main", *common, "--arm",
                           "--plant-port=0", "--gcs-port=0",
                           f"--ready-file={tmp_path / 'ap.json'}", f"--out={ap_dir}"])
    pl = None
    try:
        port = None
        end = time.monotonic() + 20
        while port is None:
            node.spin(0.01)
            if (tmp_path / "ap.json").exists():
                port = json.loads((tmp_path / "ap.json").read_text())["plant_port"]
            assert time.monotonic() < end and ap.poll() is None
        pl = subprocess.Popen([PY, "-m", "sim_plant.processes.plant_node", *common,
                               f"--autopilot=127.0.0.1:{port}", f"--out={pl_dir}"])
        end = time.monotonic() + 120
        while pl.poll() is None:
            node.spin(0.002)
            assert time.monotonic() < end, "the plant did not finish"
        assert pl.returncode == 0
        assert ap.wait(20) == 0
    finally:
        node.close()
        for p in (ap, pl):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(5)
    s = json.loads((ap_dir / "summary.json").read_text())
    link = s["servo"]
    assert link["protocol"] == "dronecan" and link["rx_ok"] > 1000 and not link["conflict"]
    assert link["servo_health"] == "OK" and not link["servo_offline"]  # pydronecan's NodeStatus
    assert not [e for e in s["failsafe"]["events"] if "SERVO" in e], s["failsafe"]["events"]
    assert {c[0] for c in cmds} == {10} and {c[2] for c in cmds} == {1}
    assert len(cmds) == 5 * 200, len(cmds)  # one per control step
    assert [c[1] for c in cmds[:40]] == [k % 32 for k in range(40)]  # transfer id = step
    ap_log = np.loadtxt(ap_dir / "log.csv", delimiter=",", skiprows=1, ndmin=2)
    sent = np.array([dc.f16(v) for v in ap_log[:, 7]])  # delta_c as float16 carries it
    assert np.array_equal(sent, np.array([c[3] for c in cmds]))
    plant = np.genfromtxt(pl_dir / "plant.csv", delimiter=",", names=True)
    z = plant["z"]
    assert np.isfinite(z).all() and z[-1] > z[0] + 1.0, (z[0], z[-1])  # dives to the path
    z_e = ap_log[:, 9]  # the autopilot's depth error: 4.6 m at the start, closing
    assert abs(z_e[0]) > 4.0 and abs(z_e[-1]) < abs(z_e[0]) - 0.8, (z_e[0], z_e[-1])
    assert json.loads((pl_dir / "plant_summary.json").read_text())["servo"]["missed_status"] \
        == 0


def _sil(out: Path, *extra: str, duration: float = 10.0) -> dict:
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--servo", "--servo-protocol=dronecan",
                        "--controller=saturated", "--initial=-4,15,0", f"--duration={duration}",
                        "--no-plots", "--quiet", f"--out={out}", *extra],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((out / "summary.json").read_text())


def test_dronecan_chain_equals_in_process_and_is_byte_identical(tmp_path) -> None:
    s1 = _sil(tmp_path / "a", "--tlog-epoch=1767225600", duration=4.0)
    _sil(tmp_path / "b", "--tlog-epoch=1767225600", duration=4.0)
    a = (tmp_path / "a" / "log.csv").read_bytes()
    assert a == (tmp_path / "b" / "log.csv").read_bytes()
    for f in ("autopilot/can.log", "servo/can.log"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    veh = load_vehicle()
    ref = run(link_scenario(RunSpec(
        controller="saturated", initial=(-4.0, 15.0, 0.0), duration_s=4.0,
        servo=ServoConfig(lambda_s=veh.lambda_s, limit_deg=math.degrees(veh.fin_max_rad)),
        servo_protocol="dronecan")))
    data = np.loadtxt(tmp_path / "a" / "log.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data.shape == ref.data.shape
    diff = np.abs(data - ref.data)
    diff[np.isnan(data) & np.isnan(ref.data)] = 0.0
    print(f"max |DroneCAN SIL over vcan0 - in process| = {np.nanmax(diff):.3e}")
    assert np.nanmax(diff) == 0.0
    ap = s1["servo"]["autopilot_link"]
    assert ap["protocol"] == "dronecan" and ap["sent"] == 800
    assert sum(v for k, v in ap.items() if k.startswith("rx_") and k != "rx_ok") == 0
    assert ap["servo_health"] == "OK" and not ap["conflict"]
    assert s1["failsafe"]["events"] == []
    log = (tmp_path / "a" / "servo" / "can.log").read_text().splitlines()
    assert any("1003F314#" in ln for ln in log)  # Status 1011 from node 20, priority 16
    assert any("0103F20A#" in ln for ln in log)  # ArrayCommand 1010 from node 10, priority 1


def test_dronecan_servo_reporting_its_fault_raises_servo_fault(tmp_path) -> None:
    """--report-faults on DroneCAN: the stuck fin's health is ERROR in the next NodeStatus (the
    servo publishes it each simulated second): SERVO_FAULT latches within 1 s of the onset,
    and the vehicle does what the surface action says (the fin is stuck: it cannot climb, as
    on the DBC profile, docs/failsafes.md), with no NaN command."""
    s = _sil(tmp_path, "--servo-fault=stuck@2", "--servo-report-faults", duration=3.5)
    ev = [e for e in s["failsafe"]["events"] if e.startswith("FAILSAFE SERVO_FAULT")]
    assert ev, s["failsafe"]
    t = float(ev[0].split("t=")[1].split("s")[0])
    assert 2.0 <= t <= 3.0 + 2 * H
    assert s["finite"] and "SERVO_FAULT" in s["failsafe"]["active_at_end"]
    # ERROR (the stuck fault), then CRITICAL once the overcurrent protection latched (0.5 s)
    assert s["servo"]["autopilot_link"]["servo_health"] == "CRITICAL"


def test_ten_percent_of_dronecan_commands_dropped_in_lockstep(tmp_path) -> None:
    """The CAN faults work on this profile too: 10 % of the autopilot's frames dropped
    (seeded): the servo integrates a lost step with the command it held and answers the next
    transfer; the plant waits --servo-wait (0.02 s with CAN faults) for a missing Status and
    keeps the fin; the run completes without a servo failsafe (a one-step gap is far below
    FS_SRV_TMO_S)."""
    s = _sil(tmp_path, "--can-drop=0.1", "--fault-seed=1", duration=4.0)
    c = s["faults"]["autopilot"]["can_sent"]
    assert 800 <= c["seen"] <= 806 and 40 < c["dropped"] < 130, c  # + NodeStatus at 1 Hz
    assert s["steps"] == 800 and s["finite"]
    sv = s["servo"]["node"]["stats"]
    assert sv["steps"] + sv.get("stale", 0) <= 800
    assert s["servo"]["plant_link"]["missed_status"] >= 0.8 * (c["dropped"] - 5)
    assert not any(e.startswith("FAILSAFE SERVO") for e in s["failsafe"]["events"]), \
        s["failsafe"]["events"]
