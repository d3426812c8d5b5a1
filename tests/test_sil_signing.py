"""MAVLink 2 signing on the GCS link (``--signing-key FILE``): a signed pymavlink client reads
parameters and arms; an unsigned or wrongly signed COMMAND_LONG is refused before it is parsed:
counted as ``bad_signature`` and dropped, and **no COMMAND_ACK is sent** (the autopilot does not
know an unauthenticated sender; it is not even registered as a GCS peer)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pytest
from _sil_util import Peer, Procs, autopilot_argv, wait_file

from autopilot.runtime import mavlink_codec as codec

M = codec.mavlink
KEY = bytes(range(32))
H = 1.0 / 200.0


@pytest.fixture
def procs():
    p = Procs()
    yield p
    p.close()


def _client(key: bytes | None, sysid: int) -> Peer:
    """A pymavlink MAVLink 2 client on a UDP socket; with a key it signs what it sends and
    verifies what it receives (unsigned or badly signed answers would be dropped)."""
    c = Peer(sysid, 190)
    if key is not None:
        for mav in (c.mav, c.dec.mav):
            mav.signing.secret_key = key
            mav.signing.link_id = 1
            mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        c.mav.signing.sign_outgoing = True
        c.dec.mav.signing.allow_unsigned_callback = lambda _mav, _msgid: False
    return c


def _recv(c: Peer, type_, timeout, cond=None):
    m, _ = c.wait_for(lambda m: m.get_type() == type_ and (cond is None or cond(m)), timeout)
    return m


def _arm():
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                          1, 0, 0, 0, 0, 0, 0)


def test_signed_gcs_link(tmp_path, procs):
    keyfile = tmp_path / "key.hex"
    keyfile.write_text(KEY.hex() + "\n")
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--timeout=30", f"--signing-key={keyfile}"))
    ports = wait_file(out / "ready.json", proc=ap)
    gport = ports["gcs_port"]
    # a fake plant paced at real time (fresh sensor data for arming; simulation time for the
    # telemetry schedule), in a thread
    plant = Peer()
    plant.sock.settimeout(0.0)
    plant_addr = ("127.0.0.1", ports["plant_port"])
    stop = threading.Event()

    def feed():
        k = 0
        while not stop.is_set():
            tu = codec.time_usec_of(k, H)
            plant.send([codec.fin_status_message(tu, 0.0),
                        codec.odometry_message(tu, -4.0 + 1.5 * k * H, 15.0, 0.0, 1.5, 0.0, 0.0)],
                       plant_addr)
            plant.recv(0.0)  # drain the answers (not checked here)
            k += 1
            time.sleep(H / 2)  # ~2x real time: HEARTBEAT (1 Hz of simulation time) every ~0.5 s

    th = threading.Thread(target=feed, daemon=True)
    th.start()

    gaddr = ("127.0.0.1", gport)
    good = _client(KEY, 255)
    good.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
              gaddr)
    hb = _recv(good, "HEARTBEAT", 3.0, cond=lambda m: m.get_srcSystem() == 1)
    assert hb is not None and hb.get_signed()  # the autopilot signs what it sends
    good.send(M.MAVLink_param_request_read_message(1, 1, b"GUID_K1", -1), gaddr)
    pv = _recv(good, "PARAM_VALUE", 3.0, cond=lambda m: m.param_id == "GUID_K1")
    assert pv is not None and pv.param_value == pytest.approx(1.5) and pv.get_signed()

    unsigned = _client(None, 254)
    wrong = _client(os.urandom(32), 253)
    for bad in (unsigned, wrong):
        bad.send(_arm(), gaddr)
        got = bad.recv(1.0)
        assert got == [] and bad.dec.datagrams == 0  # refused: no ACK, nothing at all
    hb, seen = good.wait_for(lambda m: m.get_type() == "HEARTBEAT", 3.0)
    assert hb is not None, [m.get_type() for m in seen]
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # not armed

    good.send(_arm(), gaddr)
    ack = _recv(good, "COMMAND_ACK", 3.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED and ack.get_signed()
    hb = _recv(good, "HEARTBEAT", 3.0,
               cond=lambda m: m.get_srcSystem() == 1 and m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None

    stop.set()
    th.join(2)
    os.killpg(ap.pid, signal.SIGTERM)
    ap.wait(10)
    assert (out / "summary.json").exists(), ap.communicate()
    s = json.loads((out / "summary.json").read_text())
    assert s["runtime"]["signing"] is True
    gcs = s["link"]["gcs"]
    assert gcs["bad"]["bad_signature"] >= 2, gcs
    assert good.dec.bad_total == 0  # everything the autopilot sent was correctly signed
    assert gcs["sent"].get("COMMAND_ACK") == 1  # only the signed command was answered
    assert s["runtime"]["armed_at_end"]
    for c in (good, unsigned, wrong):
        c.close()
    plant.close()
