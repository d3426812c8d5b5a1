"""Issue 22, item 1: one GCS datagram must not stall the control loop.

Before, every PARAM_REQUEST_LIST was answered at once inside the control step with the whole
table, and the per-tick limit counted datagrams, not the MAVLink packets in them: one 3.9 KB
datagram of 300 requests gave a 512 ms tick and a SENSOR failsafe, one 39 KB datagram of 3000
requests no command for 5 s. Now the parameter stream is paced per tick and coalesced per
requester (autopilot/runtime/param_stream.py) and the receive work per tick is bounded in
packets and bytes (docs/gcs.md, "Flooding and limits")."""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np

from autopilot.params import PARAM_TABLE
from autopilot.record import read_log_csv
from autopilot.runtime.mavlink_codec import mavlink
from autopilot.runtime.param_stream import PER_TICK, ParamStream
from autopilot.runtime.udp import frames_within
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from tests.support.sil_util import CASE_I, Peer, Procs, autopilot_argv, sil_under_attack, wait_file

N_PARAMS = len(PARAM_TABLE)


def _requests(n: int, msg=None) -> bytes:
    """One datagram of ``n`` PARAM_REQUEST_LIST (13 bytes each) from sys 255 comp 190."""
    mav = mavlink.MAVLink(None, 255, 190)
    msg = msg or mavlink.MAVLink_param_request_list_message(1, 0)
    out = []
    for _ in range(n):
        out.append(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
    return b"".join(out)


# --- units: the budget's pieces ------------------------------------------------------------
def test_frames_within_cuts_at_the_packet_and_byte_budget():
    data = _requests(300)
    assert len(data) == 3900
    assert frames_within(data, 16, 4096) == (16 * 13, 16)
    assert frames_within(data, 1000, 100) == (7 * 13, 7)
    assert frames_within(data, 1000, 100_000) == (3900, 300)
    assert frames_within(b"\x00" * 10 + data[:13], 5, 4096) == (23, 1)  # garbage kept
    assert frames_within(b"\x00" * 5000, 5, 4096) == (4096, 0)
    big = mavlink.MAVLink_statustext_message(6, b"x" * 50, 0, 0).pack(
        mavlink.MAVLink(None, 1, 1))
    assert frames_within(big, 5, 10) == (len(big), 1)  # the first frame is always whole


def test_param_stream_coalesces_and_paces():
    ps = ParamStream(list(PARAM_TABLE), per_tick=PER_TICK)
    for _ in range(300):
        ps.request_list("a")
    ps.request_read("a", "GUID_K1")
    ps.request_read("a", "GUID_K1")
    got = []
    ticks = 0
    while ps.pending:
        out = ps.take()
        assert len(out) <= PER_TICK
        got += out
        ticks += 1
    assert got[0] == ("a", "GUID_K1")  # reads first
    assert [n for _, n in got[1:]] == list(PARAM_TABLE)  # one whole table, not 300
    assert ps.lists_coalesced == 299 and ps.reads_coalesced == 1
    assert ticks == -(-(N_PARAMS + 1) // PER_TICK)
    for i in range(10):  # bounded streams, round-robin
        ps.request_list(i)
    assert len(ps.streams) == 4 and ps.evicted == 6
    assert {r for r, _ in ps.take()} == {6, 7, 8, 9}


# --- the autopilot process: one datagram, bounded answer -----------------------------------
def test_one_datagram_of_requests_gets_one_paced_table(tmp_path):
    """auv-autopilot (waiting for its plant, so it only services the GCS): one datagram of 300
    PARAM_REQUEST_LIST gets the table once (before: 300 times, 23400 PARAM_VALUE, an
    amplification of 235), each reply datagram at most a tick's share; a 39 KB datagram of 3000
    is cut to the tick's budget and counted."""
    procs = Procs()
    p = procs.start(autopilot_argv(tmp_path))
    peer = Peer(255, 190)
    try:
        ports = wait_file(tmp_path / "ready.json", proc=p)
        addr = ("127.0.0.1", ports["gcs_port"])
        data = _requests(300)
        peer.raw(data, addr)
        values: list = []
        sizes: list[int] = []
        end = time.monotonic() + 1.5
        peer.sock.settimeout(0.05)
        while time.monotonic() < end:
            try:
                dgram, _ = peer.sock.recvfrom(65535)
            except TimeoutError:
                continue
            msgs = [m for m in peer.dec.decode(dgram) if m.get_type() == "PARAM_VALUE"]
            if msgs:
                sizes.append(len(msgs))
                values += msgs
        out_bytes = sum(len(m.get_msgbuf()) for m in values)
        assert len(values) == N_PARAMS, f"{len(values)} PARAM_VALUE for one datagram"
        assert sorted(m.param_index for m in values) == list(range(N_PARAMS))
        assert max(sizes) <= PER_TICK
        # no amplification: one table (4218 B since issue 27's twelve rows) for 3900 B of
        # requests, against 235x before; the table's size, not the requests', bounds it
        assert out_bytes / len(data) < 1.25
        peer.raw(_requests(3000), addr)  # 39 KB
        peer.recv(0.5)
        p.send_signal(signal.SIGTERM)
        p.communicate(timeout=10)
    finally:
        peer.close()
        procs.close()
    s = json.loads((tmp_path / "summary.json").read_text())
    lim = s["link"]["gcs"]["rx_limit"]
    assert lim["datagrams_cut"] == 2 and lim["bytes_dropped"] == 3900 - 16 * 13 + 39000 - 16 * 13
    assert s["link"]["gcs"]["param_stream"]["lists_coalesced"] == 2 * 15


def test_one_tick_of_a_39kb_datagram_is_bounded():
    """The work of one tick on the worst datagram is bounded (thread CPU time, in process):
    before, handling one 39 KB datagram of 3000 requests took about a second."""
    from autopilot.runtime.loop import Autopilot, RuntimeConfig

    ap = Autopilot(RuntimeConfig(plant_port=0, gcs_port=0))
    peer = Peer(255, 190)
    try:
        addr = ("127.0.0.1", ap.gcs.ep.port)
        peer.raw(_requests(3000), addr)
        peer.raw(_requests(300), addr)
        time.sleep(0.05)
        worst = 0.0
        for _ in range(40):  # 40 ticks: the table goes out, nothing else
            c0 = time.thread_time()
            ap.gcs.tick()
            ap._service_gcs()
            worst = max(worst, time.thread_time() - c0)
        got = [m for m in peer.recv(0.2) if m.get_type() == "PARAM_VALUE"]
    finally:
        peer.close()
        ap.close()
    # the second request came while the stream ran: one more turn from where it was
    assert {m.param_index for m in got} == set(range(N_PARAMS))
    assert len(got) <= N_PARAMS + PER_TICK
    assert worst < 0.005, f"a tick took {worst * 1e3:.1f} ms of CPU"


# --- the vehicle: a flood during a lockstep flight changes nothing --------------------------
def _flood(addr, stop: threading.Event, sent: list) -> None:
    peer = Peer(255, 190)
    big, small = _requests(3000), _requests(300)
    read_all = _requests(200, mavlink.MAVLink_param_request_read_message(1, 0, b"", 3))
    try:
        while not stop.is_set():
            for d in (big, small, read_all):
                peer.raw(d, addr)
                sent.append(len(d))
            end = time.monotonic() + 0.02  # drain its answers, for 20 ms at most
            while time.monotonic() < end:
                try:
                    peer.sock.recvfrom(65535)
                except TimeoutError:
                    break
    finally:
        peer.close()


def test_flood_leaves_the_lockstep_flight_unchanged(tmp_path):
    """auv-sil, lockstep paced at real time, 3 s of Case I, flooded from its start with 39 KB
    datagrams of PARAM_REQUEST_LIST, 3.9 KB ones and PARAM_REQUEST_READ storms: log.csv is
    byte for byte the in-process run's, no failsafe (before: the sensor failsafe fired and the
    autopilot stalled)."""
    rc, stdout, stderr, sent = sil_under_attack(
        [*CASE_I, "--duration=3", "--speed=1", "--no-plots", "--quiet"], tmp_path, _flood)
    assert rc == 0, stderr
    assert "failsafe: none" in stdout, stdout
    assert sum(sent) > 1_000_000  # the flood really ran: > 1 MB
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                    duration_s=3.0)))
    _cols, data = read_log_csv(tmp_path / "log.csv")
    assert np.array_equal(data, ref.data, equal_nan=True)
    s = json.loads((tmp_path / "autopilot" / "summary.json").read_text())
    assert s["runtime"]["failsafe_events"] == 0 and s["failsafe"]["events"] == []
    assert s["link"]["gcs"]["rx_limit"]["bytes_dropped"] > 0


def test_flood_in_real_time_causes_no_failsafe(tmp_path):
    """The same flood against auv-sil in real time, 3 s: the flight completes with no failsafe
    and the GCS port's receive budget did the dropping (before: no command to the plant for
    seconds, a SENSOR failsafe, the autopilot killed). The overrun count against the same run
    without the attack is measured by tools/attacks/gcs.py (machine noise is too large here)."""
    rc, stdout, stderr, sent = sil_under_attack(
        [*CASE_I, "--duration=3", "--clock=realtime", "--no-plots", "--quiet"], tmp_path, _flood)
    assert rc == 0, stderr
    assert "failsafe: none" in stdout, stdout
    assert sum(sent) > 1_000_000
    s = json.loads((tmp_path / "autopilot" / "summary.json").read_text())
    assert s["runtime"]["failsafe_events"] == 0 and s["failsafe"]["events"] == []
    lim = s["link"]["gcs"]["rx_limit"]
    assert lim["bytes_dropped"] > 0 and lim["ticks_at_limit"] > 0
    # before, one 3.9 KB datagram skipped 100 ticks; this flood sends hundreds of them (a few
    # skipped ticks are this shared machine's noise)
    assert s["realtime"]["ticks_skipped"] <= 20, s["realtime"]
