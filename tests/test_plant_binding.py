"""The plant is bound by its MAVLink system and component ids as well as its address.

Issue 10 item 2: while the plant was silent long enough for the sensor failsafe to release the
plant lock, a foreign UDP sender captured it (the lock was by address only) and the genuine
plant's samples were refused until it exited. Now a sample, fin status or heartbeat is taken only
from the expected sysid/compid (``--plant-sysid``, ``--plant-compid``; defaults those auv-plant
sends), whatever the address; every refusal is counted (``link.plant.foreign``) and reported once
per sender (STATUSTEXT, rate-limited)."""

from __future__ import annotations

import json
import os
import signal
import time

from _sil_util import Peer, autopilot_argv, wait_file

from autopilot.runtime import mavlink_codec as codec

M = codec.mavlink
H = 1.0 / 200.0



def sample(mav, k: int) -> bytes:
    tu = codec.time_usec_of(k, H)
    out = b""
    for m in (codec.fin_status_message(tu, 0.0),
              codec.odometry_message(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0)):
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def answered(peer: Peer, k: int, timeout: float = 1.0) -> bool:
    """The autopilot answered sample k (HIL_ACTUATOR_CONTROLS echoing its time) to ``peer``."""
    tu = codec.time_usec_of(k, H)
    m, _ = peer.wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu,
                         timeout)
    return m is not None


def test_a_foreign_sender_cannot_capture_the_plant_lock(tmp_path, procs):
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--sensor-timeout=0.3", "--timeout=30"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    plant = Peer()  # sysid 1, compid MAV_COMP_ID_USER1: what auv-plant sends
    k = 0
    for k in range(50):
        plant.raw(sample(plant.mav, k), addr)
        assert answered(plant, k), k
    time.sleep(0.8)  # the plant is silent: the sensor failsafe engages and releases the lock
    intruder = Peer(42, 200)  # another address and other ids
    for j in range(5):
        intruder.raw(sample(intruder.mav, 1000 + j), addr)
    # the same address as the plant but other ids (a second component behind the same socket)
    spoof = M.MAVLink(None, 1, 77)
    plant.raw(sample(spoof, 2000), addr)
    assert not answered(intruder, 1004, 0.3)
    for k in range(50, 100):  # the genuine plant comes back: it is taken at once
        plant.raw(sample(plant.mav, k), addr)
        assert answered(plant, k), f"the genuine plant was locked out at sample {k}"
    plant.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_POWEROFF,
                                           3), addr)
    assert ap.wait(20) == 0, ap.communicate()
    s = json.loads((out / "summary.json").read_text())
    pl = s["link"]["plant"]
    assert s["steps"] == 100
    assert pl["foreign"] == 6, pl
    assert pl["foreign_senders"] == 2 and pl["bad"]["unexpected"] >= 6
    texts = [e["text"] for e in s["events"]]
    refused = [t for t in texts if "foreign sender" in t]
    assert any("sysid 42 compid 200" in t for t in refused), texts
    assert any("sysid 1 compid 77" in t for t in refused), texts
    assert len(refused) == 2  # once per sender, not once per datagram
    intruder.close()
    plant.close()


def test_configured_plant_ids_are_the_only_ones_taken(tmp_path, procs):
    """``--plant-sysid 7 --plant-compid 9``: a sender with the default plant ids is foreign."""
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--timeout=30", "--plant-sysid=7",
                                    "--plant-compid=9"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    default = Peer()
    default.raw(sample(default.mav, 0), addr)
    assert not answered(default, 0, 0.5)
    nav = Peer(7, 9)
    for k in range(1, 21):
        nav.raw(sample(nav.mav, k), addr)
        assert answered(nav, k), k
    os.killpg(ap.pid, signal.SIGTERM)
    ap.wait(10)
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 20 and s["link"]["plant"]["foreign"] == 1
    default.close()
    nav.close()


def test_bad_plant_ids_are_refused_at_start(tmp_path):
    import subprocess

    for bad in ("--plant-sysid=0", "--plant-sysid=256", "--plant-compid=-1", "--plant-compid=x"):
        r = subprocess.run(autopilot_argv(tmp_path, bad), capture_output=True, text=True,
                           timeout=60)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1, (bad, r.stderr)
        assert lines[0].startswith("auv-autopilot: error:"), (bad, r.stderr)
