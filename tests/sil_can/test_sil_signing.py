"""MAVLink 2 signing on the GCS link (``--signing-key FILE``): a signed pymavlink client reads
parameters and arms; an unsigned or wrongly signed COMMAND_LONG is refused before it is parsed:
counted as ``bad_signature`` and dropped, and **no COMMAND_ACK is sent** (the autopilot does not
know an unauthenticated sender; it is not even registered as a GCS peer).

And on the plant link (``auv-autopilot --plant-signing-key FILE``, ``auv-plant --signing-key
FILE``): a signed run flies exactly as the unsigned one; unsigned, wrongly signed and replayed
samples (and unsigned commands at the plant) are refused and counted, the genuine plant is
never locked out."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from autopilot.runtime import mavlink_codec as codec
from tests.support.sil_util import CASE_I, PY, Peer, autopilot_argv, wait_file

M = codec.mavlink
KEY = bytes(range(32))
H = 1.0 / 200.0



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


# --- the plant link (auv-autopilot --plant-signing-key, auv-plant --signing-key) ---------------

def _fly(tmp_path, name: str, key: Path | None) -> Path:
    """auv-autopilot + auv-plant in lockstep for 1.5 s, signed with ``key`` (or not)."""
    out = tmp_path / name
    ap_extra = [f"--plant-signing-key={key}"] if key else []
    pl_extra = [f"--signing-key={key}"] if key else []
    ap = subprocess.Popen(autopilot_argv(out / "ap", "--arm", "--timeout=30", *ap_extra),
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        port = wait_file(out / "ap" / "ready.json", 60.0, ap)["plant_port"]
        pl = subprocess.run([PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--duration=1.5",
                             f"--autopilot=127.0.0.1:{port}", f"--out={out / 'pl'}", *pl_extra],
                            capture_output=True, text=True, timeout=120)
        assert pl.returncode == 0, pl.stderr
        assert ap.wait(30) == 0, ap.communicate()
    finally:
        if ap.poll() is None:
            ap.kill()
    return out


def test_signed_plant_link_flies_as_the_unsigned_one(tmp_path):
    keyfile = tmp_path / "plant.key"
    keyfile.write_text("a passphrase for the plant link\n")
    plain = _fly(tmp_path, "plain", None)
    signed = _fly(tmp_path, "signed", keyfile)
    # the same run: the log does not depend on signing (the tlogs do: signing timestamps)
    assert (signed / "ap" / "log.csv").read_bytes() == (plain / "ap" / "log.csv").read_bytes()
    assert (signed / "pl" / "plant.csv").read_bytes() == (plain / "pl" / "plant.csv").read_bytes()
    s = json.loads((signed / "ap" / "summary.json").read_text())
    p = json.loads((signed / "pl" / "plant_summary.json").read_text())
    assert s["runtime"]["plant_signing"] is True and s["steps"] == 300
    assert s["link"]["plant"]["signing"]["signed_ok"] >= 600
    assert s["link"]["plant"]["bad_total"] == 0 and p["link"]["bad_total"] == 0
    assert p["link"]["signing"]["signed_ok"] >= 300
    # everything on the wire was signed: every frame of the plant's tlog has the signed flag
    tl = (signed / "pl" / "plant.tlog").read_bytes()
    i = n = 0
    while i < len(tl):
        f = tl[i + 8:]
        assert f[0] == 0xFD and f[2] & 1, f"unsigned frame in the tlog at {i}"
        i += 8 + 12 + f[1] + 13
        n += 1
    assert n > 900


def _signed_sample(sg: codec.LinkSigning, seq: int, k: int, sysid: int = 1,
                   compid: int = codec.PLANT_COMPID) -> bytes:
    tu = codec.time_usec_of(k, H)
    return (codec.FIN_STATUS_CODEC.frame_signed(codec.fin_status_payload(tu, 0.0), seq, sysid,
                                                compid, sg)
            + codec.ODOMETRY_CODEC.frame_signed(
                codec.odometry_payload(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0),
                seq + 1, sysid, compid, sg))


def test_signed_plant_link_refuses_unsigned_forged_and_replayed_samples(tmp_path, procs):
    keyfile = tmp_path / "plant.key"
    keyfile.write_bytes(KEY)
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--timeout=30", f"--plant-signing-key={keyfile}"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    plant = Peer()
    sg = codec.LinkSigning(KEY)
    forger = codec.LinkSigning(os.urandom(32))
    rx = codec.DatagramDecoder(M.MAVLink(None, 250, 1))
    rx.signing = codec.LinkSigning(KEY)
    n = 60
    for k in range(n):
        good = _signed_sample(sg, 2 * k % 256, k)
        plant.raw(good, addr)
        plant.sock.settimeout(2.0)
        data, _ = plant.sock.recvfrom(65535)
        msgs = rx.decode(data)  # the answer is signed with the key (else refused here)
        assert [m.get_type() for m in msgs] == ["HIL_ACTUATOR_CONTROLS"], (k, rx.counts)
        assert msgs[0].time_usec == codec.time_usec_of(k, H)
        # between two samples: the same bytes again (replay), an unsigned forged time jump,
        # a sample signed with another key
        plant.raw(good, addr)
        plant.send([codec.fin_status_message(codec.time_usec_of(k + 1, H) + 3_600_000_000, 0.0),
                    codec.odometry_message(codec.time_usec_of(k + 1, H) + 3_600_000_000,
                                           0.0, 0.0, 0.0, 1.0, 0.0, 0.0)], addr)
        plant.raw(_signed_sample(forger, 0, k + 1), addr)
    plant.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_POWEROFF,
                                           3), addr)  # unsigned: refused; SIGTERM ends it
    time.sleep(0.3)
    os.killpg(ap.pid, signal.SIGTERM)
    ap.wait(10)
    s = json.loads((out / "summary.json").read_text())
    pl = s["link"]["plant"]
    assert s["steps"] == n and s["link"]["plant"]["time_jumps"]["detected"] == 0
    assert pl["signing"]["replayed"] >= n - 1 and pl["signing"]["unsigned"] >= n, pl
    assert pl["signing"]["bad_signature"] >= n, pl
    assert pl["bad"]["bad_signature"] == sum(pl["signing"][r] for r in
                                             ("unsigned", "bad_signature", "replayed")), pl
    plant.close()


def test_signed_plant_refuses_unsigned_commands(tmp_path):
    keyfile = tmp_path / "plant.key"
    keyfile.write_bytes(KEY)
    auto = Peer(1, 1)  # an autopilot that does not sign
    pl = subprocess.Popen([PY, "-m", "sim_plant.processes.plant_node", *CASE_I, "--duration=0.2",
                           f"--autopilot=127.0.0.1:{auto.port}", f"--out={tmp_path}",
                           "--timeout=1.5", f"--signing-key={keyfile}"],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        m = None
        end = time.monotonic() + 30
        while m is None and time.monotonic() < end:
            data = None
            try:
                data, addr = auto.sock.recvfrom(65535)
            except TimeoutError:
                continue
            if data[0] == 0xFD and data[2] & 1:  # the plant signs what it sends
                dec = codec.DatagramDecoder(M.MAVLink(None, 250, 1))
                for msg in dec.decode(data):
                    if msg.get_type() == "ODOMETRY":
                        m = msg
        assert m is not None
        for _ in range(3):
            auto.send(codec.actuator_message(m.time_usec, 0.05, True, True), addr)
        assert pl.wait(30) == 3  # no accepted answer: the plant stalls
    finally:
        if pl.poll() is None:
            pl.kill()
    s = json.loads((tmp_path / "plant_summary.json").read_text())
    assert s["link"]["signing"]["unsigned"] >= 3 and s["link"]["bad"]["bad_signature"] >= 3
    assert s["steps"] == 0
    auto.close()
