"""Bad input on both ports, a dead plant (sensor failsafe) and a dead autopilot."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.params import PARAM_TABLE
from autopilot.record import read_log_csv as read_csv
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from tests.support.sil_util import CASE_I, PY, Peer, autopilot_argv, wait_file

H = 1.0 / 200.0



def _junk(mav):
    """Bad datagrams of every kind (as byte strings)."""
    good = codec.odometry_message(10**9, 1.0, 2.0, 0.0, 1.5, 0.0, 0.0).pack(mav)
    bad_crc = bytearray(good)
    bad_crc[15] ^= 0x55
    unknown = bytearray(good)
    unknown[7:10] = (0x33, 0x33, 0x7E)
    noise = bytes(b for b in os.urandom(80) if b not in (0xFD, 0xFE))[:40]  # no frame start
    return [noise, bytes(bad_crc), good[:30], bytes(unknown), b"\xfd", b"\xfe\x09"]


def _answers(peer, tu, timeout=2.0):
    m, seen = peer.wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS"
                            and m.time_usec == tu, timeout)
    return m


def test_bad_input_on_autopilot_ports_counted_and_dropped(tmp_path, procs):
    gcs = Peer(255, 190)
    ap = procs.start(autopilot_argv(tmp_path, "--arm", "--timeout=5", "--sensor-timeout=1",
                                    f"--gcs-target=127.0.0.1:{gcs.port}"))
    ports = wait_file(tmp_path / "ready.json", proc=ap)
    plant_addr = ("127.0.0.1", ports["plant_port"])
    gcs_addr = ("127.0.0.1", ports["gcs_port"])
    plant = Peer()
    cmds = []

    def sample(k, **kw):
        vals = dict(x=-4.0 + 1.5 * k * H, z=15.0, theta=0.0, u=1.5, w=0.0, q=0.0)
        vals.update(kw)
        tu = codec.time_usec_of(k, H)
        plant.send([codec.fin_status_message(tu, 0.0), codec.odometry_message(tu, **vals)],
                   plant_addr)
        return tu

    for k in range(60):
        tu = sample(k)
        a = _answers(plant, tu)
        assert a is not None, f"no answer at step {k}"
        cmds.append(a.controls[0])
        if k % 10 == 5:  # a burst of junk on both ports between samples
            for j in _junk(plant.mav):
                plant.raw(j, plant_addr)
                gcs.raw(j, gcs_addr)
    # NaN / Inf fields from the plant: refused, answered with the held command, core untouched
    for k, kw in ((60, {"x": math.nan}), (61, {"q": math.inf}), (62, {"theta": math.nan})):
        a = _answers(plant, sample(k, **kw))
        assert a is not None and math.isfinite(a.controls[0])
        assert a.controls[0] == cmds[-1]
    # time repeated (re-answered with the same command) and going backwards by less than
    # TIME_JUMP_S (stale: dropped, not stepped; answered with the held command, so a plant a
    # little behind is not left waiting: docs/failsafes.md, Time jumps)
    a = _answers(plant, sample(59))
    assert a is not None and a.controls[0] == cmds[-1]
    a = _answers(plant, sample(30), timeout=1.0)
    assert a is not None and a.controls[0] == cmds[-1]
    for k in range(63, 80):
        a = _answers(plant, sample(k))
        assert a is not None and math.isfinite(a.controls[0])
        cmds.append(a.controls[0])
    # a foreign source with a perfectly valid sample: dropped
    intruder = Peer()
    intruder.send(codec.odometry_message(codec.time_usec_of(500, H), 0, 0, 0, 1.5, 0, 0),
                  plant_addr)
    # GCS: a NaN PARAM_SET is refused
    gcs.send(M.MAVLink_param_set_message(1, 1, b"GUID_K2", math.nan, M.MAV_PARAM_TYPE_REAL32),
             gcs_addr)
    pv, seen = gcs.wait_for(lambda m: m.get_type() == "PARAM_VALUE", 2.0)
    assert pv is not None and pv.param_value == PARAM_TABLE["GUID_K2"].default  # unchanged
    st, seen = gcs.wait_for(lambda m: m.get_type() == "SYS_STATUS" and m.errors_count4 > 0, 3.0)
    assert st is not None, "SYS_STATUS must show the bad input"
    assert st.errors_count1 > 0 and st.errors_count2 > 0 and st.errors_count3 > 0
    plant.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_POWEROFF, 3),
               plant_addr)
    assert ap.wait(10) == 0, ap.communicate()
    assert all(math.isfinite(c) for c in cmds)
    s = json.loads((tmp_path / "summary.json").read_text())
    bad = s["link"]["plant"]["bad"]
    assert bad["garbage"] >= 6 and bad["bad_crc"] >= 6 and bad["truncated"] >= 12
    assert bad["unknown_id"] >= 6 and bad["invalid"] >= 3 and bad["time"] >= 2
    assert bad["unexpected"] >= 1
    assert s["link"]["gcs"]["bad_total"] >= 30
    assert s["link"]["plant"]["repeated_samples"] == 1
    assert s["steps"] == 77 and s["rejected_inputs"] == 0 and s["finite"]
    assert s["runtime"]["nan_commands_blocked"] == 0
    _, data = read_csv(tmp_path / "log.csv")
    assert np.isfinite(data[:, 7]).all()  # delta_c


def test_bad_input_on_plant_port(tmp_path, procs):
    auto = Peer(1, 1)
    pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--duration=0.2",
                      f"--autopilot=127.0.0.1:{auto.port}", f"--out={tmp_path}", "--timeout=3"])
    k = 0
    while k < 40:
        m, _ = auto.wait_for(lambda m: m.get_type() == "ODOMETRY", 3.0)
        assert m is not None, pl.communicate()
        addr = auto.last_addr
        for j in _junk(auto.mav):
            auto.raw(j, addr)
        auto.send(codec.actuator_message(m.time_usec, math.nan, True, True), addr)  # refused
        auto.send(codec.actuator_message(m.time_usec + 5000, 0.1, True, True), addr)  # wrong time
        auto.send(codec.actuator_message(m.time_usec, 0.05, True, True), addr)
        k += 1
    assert pl.wait(10) == 0, pl.communicate()
    s = json.loads((tmp_path / "plant_summary.json").read_text())
    bad = s["link"]["bad"]
    assert s["steps"] == 40
    assert bad["garbage"] >= 40 and bad["bad_crc"] >= 40 and bad["truncated"] >= 80
    assert bad["unknown_id"] >= 40 and bad["invalid"] == 40 and bad["time"] == 40
    _, rows = read_csv(tmp_path / "plant.csv")
    assert np.all(rows[:, 8] == np.float32(0.05))


def test_fuzzed_sil_still_reproduces_the_reference(tmp_path, procs):
    """Junk from a foreign process on both autopilot ports during a lockstep run changes
    nothing: every frame is counted and dropped and log.csv equals the in-process run.
    (The fuzzer starts once the plant is locked on: the first valid sample's source is the
    plant, a documented limitation of the unauthenticated plant link.)"""
    sil = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=20", "--no-plots",
                       "--speed=10", f"--out={tmp_path}"])
    ports = wait_file(tmp_path / "ports.json", proc=sil)
    time.sleep(0.5)
    stop = threading.Event()
    fuzz = Peer(1, 1)
    sent = [0]

    def run_fuzz():
        rnd = random.Random(1)
        targets = [("127.0.0.1", ports["plant_port"]), ("127.0.0.1", ports["gcs_port"])]
        junk = _junk(fuzz.mav)
        nan_odo = fuzz.pack(codec.odometry_message(5000, math.nan, 0, 0, 1.5, 0, 0))
        back = fuzz.pack(codec.odometry_message(0, 0, 0, 0, 1.5, 0, 0))
        while not stop.is_set():
            for t in targets:
                fuzz.raw(rnd.choice(junk + [nan_odo, back]), t)
                sent[0] += 1
            time.sleep(0.0005)

    th = threading.Thread(target=run_fuzz, daemon=True)
    th.start()
    try:
        rc = sil.wait(90)
    finally:
        stop.set()
        th.join(2)
    assert rc == 0, sil.communicate()
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["bad_input"]["total"] > 100 and sent[0] > 100
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                     duration_s=20.0)))
    _, data = read_csv(tmp_path / "log.csv")
    assert np.array_equal(data, ref.data, equal_nan=True)


def test_killing_the_plant_engages_the_sensor_failsafe(tmp_path, procs):
    gcs = Peer(255, 190)
    ap = procs.start(autopilot_argv(tmp_path / "ap", "--arm", "--timeout=3",
                                    "--sensor-timeout=0.3", f"--gcs-target=127.0.0.1:{gcs.port}"))
    ports = wait_file(tmp_path / "ap" / "ready.json", proc=ap)
    pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--duration=60", "--speed=1",
                      f"--autopilot=127.0.0.1:{ports['plant_port']}"])
    m, _ = gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT" and m.system_status ==
                        M.MAV_STATE_ACTIVE, 10.0)
    assert m is not None
    time.sleep(0.5)
    os.killpg(pl.pid, signal.SIGKILL)
    t_kill = time.monotonic()
    txt, seen = gcs.wait_for(lambda m: m.get_type() == "STATUSTEXT" and "failsafe" in m.text, 2.0)
    assert txt is not None and txt.severity == M.MAV_SEVERITY_CRITICAL
    assert time.monotonic() - t_kill < 0.3 + 0.5
    hb, _ = gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT", 2.0)
    assert hb.system_status == M.MAV_STATE_CRITICAL
    fin, _ = gcs.wait_for(lambda m: m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "FIN_CMD",
                          2.0)
    assert fin is not None and fin.value == 0.0
    st, _ = gcs.wait_for(lambda m: m.get_type() == "SYS_STATUS", 2.0)
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    rc = ap.wait(10)
    assert rc == 3
    err = ap.communicate()[1]
    assert "no valid data from the plant" in err and "is auv-plant running?" in err
    assert time.monotonic() - t_kill < 3.0 + 2.0
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    assert s["runtime"]["failsafe_events"] == 1 and s["runtime"]["failsafe_at_end"]
    assert any("sensor failsafe" in e["text"] for e in s["events"])


def test_killing_the_autopilot_stops_the_plant(tmp_path, procs):
    ap = procs.start(autopilot_argv(tmp_path / "ap", "--arm", "--timeout=30"))
    ports = wait_file(tmp_path / "ap" / "ready.json", proc=ap)
    pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--duration=60", "--speed=2",
                      "--timeout=1.5", f"--autopilot=127.0.0.1:{ports['plant_port']}",
                      f"--out={tmp_path / 'pl'}"])
    time.sleep(1.5)
    assert pl.poll() is None
    os.killpg(ap.pid, signal.SIGKILL)
    t = time.monotonic()
    assert pl.wait(6) == 3
    assert time.monotonic() - t < 1.5 + 1.5
    assert "no answer from the autopilot" in pl.communicate()[1]
    s = json.loads((tmp_path / "pl" / "plant_summary.json").read_text())
    assert "no answer" in s["exit_reason"] and 0 < s["steps"] < 12000


def test_sil_exits_when_a_child_is_killed(tmp_path, procs):
    sil = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=60", "--speed=1",
                       "--no-plots", f"--out={tmp_path}"])
    ports = wait_file(tmp_path / "ports.json", proc=sil)
    time.sleep(1.0)
    os.kill(ports["autopilot_pid"], signal.SIGKILL)
    t = time.monotonic()
    rc = sil.wait(10)
    assert rc == 1 and time.monotonic() - t < 5
    err = sil.communicate()[1]
    assert "auv-autopilot was killed by SIGKILL" in err
    for pid in (ports["autopilot_pid"], ports["plant_pid"]):
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["sil"]["ok"] is False and "SIGKILL" in s["sil"]["reason"]


_ = mavutil  # pymavlink's reader is used in the other SIL tests
