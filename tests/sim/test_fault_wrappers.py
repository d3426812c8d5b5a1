"""Link fault injection by composition (sim_plant/processes/harness): FaultyEndpoint around a real
UdpEndpoint pair on 127.0.0.1, FaultyBus over python-can's ``virtual`` interface, the harness's
autopilot node with a stand-in runtime, and the rule that the flight software has none of it."""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import can
import pytest

from autopilot.runtime import servo_codec as sc
from autopilot.runtime.mavlink_codec import odometry_message
from autopilot.runtime.servo_link import ServoLink
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint
from sim_plant.processes.harness import autopilot_node
from sim_plant.processes.harness.faults import (
    CanFaultConfig,
    FaultyBus,
    FaultyEndpoint,
    UdpFaultConfig,
    make_link_wrapper,
)

ROOT = Path(__file__).resolve().parents[2]

#: The decisions of the fault injectors this replaced (autopilot/runtime/faults.py, UdpFaults and
#: CanFaults, as of commit cd4178d), recorded with those classes: one token per datagram/frame,
#: "x" dropped, "." sent as is, else "+"-joined: "c<bit>" corrupted at that bit, "2" duplicated,
#: "d" delayed. The same seed must keep giving the same faults (the lockstep logs of fault runs
#: stay byte-identical).
UDP_REF_CFG = UdpFaultConfig(drop=0.2, dup=0.15, corrupt=0.15, delay_ms=5.0, delay_share=0.15,
                             seed=42)
UDP_REF = ("c26 2 x d . x . x 2 . . 2 x . 2 . . . x . 2 . . c50 x 2 d d . . . c56+2 x c54 . d d "
           "x x c25 x x x . x c40 x 2 c80+2 . x x c62+d . d . . d c67+d x").split()
UDP_REF_COUNTS = {"seen": 60, "dropped": 17, "corrupted": 9, "duplicated": 9, "delayed": 9}
CAN_REF_CFG = CanFaultConfig(drop=0.2, dup=0.2, corrupt=0.2, seed=42)
CAN_REF = (". . . . . . x 2 . x x 2 . 2 c52 x . 2 . c29 2 c54 . c41 2 c39 c49+2 2 c61 2 x . x x "
           "c21 . . . . . x x . . . x 2 . x c23 2 . c59 . . x . x c59+2 x").split()
CAN_REF_COUNTS = {"seen": 60, "dropped": 14, "corrupted": 11, "duplicated": 12}


def _flip(data: bytes, bit: int) -> bytes:
    b = bytearray(data)
    b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


def _expected(data: bytes, token: str) -> list[bytes]:
    """What arrives for one datagram/frame of the reference."""
    if token == "x":
        return []
    out = data
    for part in token.split("+"):
        if part.startswith("c"):
            out = _flip(out, int(part[1:]))
    return [out] * (2 if "2" in token.split("+") else 1)


# --- UDP ---------------------------------------------------------------------------------------
@pytest.fixture
def pair():
    """A sender and a receiver UdpEndpoint on 127.0.0.1 (no tlog)."""
    eps = [UdpEndpoint("127.0.0.1", 0, 1, 1, Tlog(None)) for _ in range(2)]
    for e in eps:
        e.set_recv_timeout(0.05)  # SO_RCVTIMEO: no receive in here blocks for ever
    yield eps
    for e in eps:
        e.close()


def _drain(ep: UdpEndpoint, settle_s: float = 0.05) -> list[bytes]:
    """Every datagram waiting at ``ep`` (waits up to settle_s for the last one)."""
    out = []
    ep.set_recv_timeout(settle_s)
    while (got := ep.recv_wait_raw()) is not None:
        out.append(got[0])
    return out


def _udp_tokens(fe: FaultyEndpoint, payloads, addr) -> list[str]:
    """Send the payloads through ``fe``; the token of each from its counters (bits: none)."""
    toks = []
    for d in payloads:
        before = dict(fe.counts)
        fe.sendto(d, addr)
        dc = {k: fe.counts[k] - before[k] for k in before}
        if dc["dropped"]:
            toks.append("x")
            continue
        t = ["c"] if dc["corrupted"] else []
        t += ["2"] if dc["duplicated"] else []
        t += ["d"] if dc["delayed"] else []
        toks.append("+".join(t) or ".")
    return toks


def _strip_bits(tokens):
    return ["+".join("c" if p.startswith("c") else p for p in t.split("+")) for t in tokens]


def test_same_seed_gives_the_recorded_udp_decisions(pair) -> None:
    tx, rx = pair
    addr = ("127.0.0.1", rx.port)
    payloads = [i.to_bytes(2, "big") + bytes(14) for i in range(60)]
    fe = FaultyEndpoint(tx, UDP_REF_CFG, lambda: 1.0)
    toks = _udp_tokens(fe, payloads, addr)
    assert toks == _strip_bits(UDP_REF)
    assert fe.counts == UDP_REF_COUNTS
    time.sleep(UDP_REF_CFG.delay_ms * 1e-3 + 0.01)
    fe.set_recv_timeout(0.001)
    assert fe.recv_wait_raw() is None  # pumps the delayed ones (nothing comes back to tx)
    assert not fe.held
    got = _drain(rx)
    want = [x for d, t in zip(payloads, UDP_REF, strict=True) for x in _expected(d, t)]
    assert sorted(got) == sorted(want)  # the same datagrams, with the recorded bit flips
    prompt = [x for d, t in zip(payloads, UDP_REF, strict=True) if "d" not in t.split("+")
              for x in _expected(d, t)]
    assert [g for g in got if g in prompt] == prompt  # loopback keeps the order of the others
    # a second run with the same seed decides the same; another seed does not
    again = FaultyEndpoint(tx, UDP_REF_CFG, lambda: 1.0)
    assert _udp_tokens(again, payloads, addr) == toks
    other = FaultyEndpoint(tx, UdpFaultConfig(**{**UDP_REF_CFG.__dict__, "seed": 43}), lambda: 1.0)
    assert _udp_tokens(other, payloads, addr) != toks


def test_drop_share_and_counts(pair) -> None:
    tx, rx = pair
    addr = ("127.0.0.1", rx.port)
    fe = FaultyEndpoint(tx, UdpFaultConfig(drop=0.3, seed=1), lambda: 0.0)
    n = 2000
    got = []
    for i in range(n):
        assert fe.sendto(i.to_bytes(4, "big"), addr) is True  # a drop is not the sender's error
        if i % 100 == 99:
            got += _drain(rx, 0.005)
    got += _drain(rx)
    c = fe.counts
    assert c["seen"] == n and c["dropped"] + len(got) == n
    assert 0.25 < c["dropped"] / n < 0.35
    assert tx.sent == len(got) and fe.sent == tx.sent  # the endpoint's counters, read through
    assert len(set(got)) == len(got)


def test_corrupted_datagrams_are_refused_by_the_crc(pair) -> None:
    tx, rx = pair
    addr = ("127.0.0.1", rx.port)
    fe = FaultyEndpoint(tx, UdpFaultConfig(corrupt=1.0, seed=5), lambda: 0.0)
    n = 200
    for k in range(n):
        fe.send(odometry_message(k * 5000, 1.0, 2.0, 0.1, 1.5, 0.0, 0.0), addr)  # packed by tx
    assert fe.counts["corrupted"] == n
    msgs = []
    rx.set_recv_timeout(0.05)
    while (got := rx.recv_wait()) is not None:
        msgs += got[0]
    assert msgs == []  # not one single-bit error got through the X.25 CRC
    assert rx.decoder.datagrams == n and rx.decoder.bad_total >= n
    assert tx.mav.seq == n % 256  # send() packed through the inner endpoint


def test_duplicates_arrive_twice(pair) -> None:
    tx, rx = pair
    fe = FaultyEndpoint(tx, UdpFaultConfig(dup=1.0, seed=2), lambda: 0.0)
    for i in range(20):
        fe.sendto(bytes([i]) * 8, ("127.0.0.1", rx.port))
    got = _drain(rx)
    assert got == [bytes([i]) * 8 for i in range(20) for _ in range(2)]
    assert fe.counts["duplicated"] == 20


@pytest.mark.parametrize("way", ["recv_wait_raw", "recv_wait", "recv", "sendto"])
def test_delayed_datagrams_are_sent_by_the_next_call_after_their_time(pair, way) -> None:
    tx, rx = pair
    addr = ("127.0.0.1", rx.port)
    fe = FaultyEndpoint(tx, UdpFaultConfig(delay_ms=30.0, delay_share=1.0, seed=3), lambda: 0.0)
    fe.set_recv_timeout(0.001)  # the endpoint's own method, through the wrapper
    for i in range(5):
        fe.sendto(bytes([i]) * 4, addr)
    assert fe.counts["delayed"] == 5 and len(fe.held) == 5
    assert _drain(rx, 0.01) == []  # held
    due = fe.next_due()
    assert due is not None and due > time.monotonic()
    fe.pump()  # not due yet: nothing
    assert _drain(rx, 0.005) == [] and len(fe.held) == 5
    time.sleep(max(0.0, due - time.monotonic()) + 0.005)
    if way == "recv":
        it = fe.recv()  # pumps at the call, before the first iteration
        assert not fe.held
        assert list(it) == []
    elif way == "sendto":
        fe.cfg = UdpFaultConfig(seed=3)  # a plain datagram after the delayed ones
        fe.sendto(b"next", addr)
    else:
        assert getattr(fe, way)() is None
    assert not fe.held and fe.next_due() is None
    got = _drain(rx)
    assert got[:5] == [bytes([i]) * 4 for i in range(5)]
    assert got[5:] == ([b"next"] if way == "sendto" else [])


def test_outside_the_window_nothing_happens(pair) -> None:
    tx, rx = pair
    addr = ("127.0.0.1", rx.port)
    now = [0.0]
    cfg = UdpFaultConfig(drop=1.0, window=(10.0, 20.0), seed=4)
    fe = FaultyEndpoint(tx, cfg, lambda: now[0])
    state = fe.rng.getstate()
    for t in (0.0, 9.999, 20.001, 100.0):
        now[0] = t
        fe.sendto(b"ok", addr)
    assert fe.counts["seen"] == 0 and fe.rng.getstate() == state  # not even a draw
    assert _drain(rx) == [b"ok"] * 4
    for t in (10.0, 15.0, 20.0):
        now[0] = t
        fe.sendto(b"lost", addr)
    assert fe.counts == {"seen": 3, "dropped": 3, "corrupted": 0, "duplicated": 0, "delayed": 0}
    assert _drain(rx, 0.01) == []


def test_endpoint_attributes_are_the_inner_endpoints(pair) -> None:
    tx, _ = pair
    fe = FaultyEndpoint(tx, UdpFaultConfig(drop=0.5), lambda: 0.0)
    assert fe.port == tx.port and fe.sock is tx.sock and fe.decoder is tx.decoder
    assert fe.now_usec() == 0 and fe.clock is tx.clock  # the endpoint's tlog clock, not ours
    fe.send_errors = 7  # written through as well
    assert tx.send_errors == 7 and "send_errors" not in fe.__dict__
    with pytest.raises(AttributeError):
        _ = fe.no_such_attribute


# --- CAN ---------------------------------------------------------------------------------------
@pytest.fixture
def vbus():
    name = f"fw{threading.get_ident()}-{id(object())}"
    buses = [can.Bus(interface="virtual", channel=name) for _ in range(2)]
    yield buses
    for b in buses:
        b.shutdown()


def _cmd_frame(i: int) -> can.Message:
    data = sc.encode_command(sc.Command(float(i % 20), True, i & 0xF, i, True))
    return can.Message(arbitration_id=sc.CMD_ID, data=data, is_extended_id=False,
                       timestamp=i * 0.005)


def _recv_all(bus) -> list[can.Message]:
    out = []
    while (m := bus.recv(timeout=0.05)) is not None:
        out.append(m)
    return out


def test_faulty_bus_gives_the_recorded_can_decisions(vbus) -> None:
    fb = FaultyBus(vbus[0], CAN_REF_CFG)
    assert isinstance(fb, can.BusABC)
    frames = [_cmd_frame(i) for i in range(60)]
    for m in frames:
        fb.send(m)
    assert fb.counts == CAN_REF_COUNTS
    got = [bytes(m.data) for m in _recv_all(vbus[1])]
    want = [x for m, t in zip(frames, CAN_REF, strict=True) for x in _expected(bytes(m.data), t)]
    assert got == want


def test_faulty_bus_counts_and_the_servo_refuses_corrupted_commands(vbus) -> None:
    fb = FaultyBus(vbus[0], CanFaultConfig(drop=0.1, dup=0.1, corrupt=0.2, seed=9))
    n = 1000
    for i in range(n):
        fb.send(_cmd_frame(i))
    c = fb.counts
    assert c["seen"] == n
    for k, p in (("dropped", 0.1), ("corrupted", 0.2 * 0.9), ("duplicated", 0.1 * 0.9)):
        assert abs(c[k] / n - p) < 0.04, (k, c)
    rx = _recv_all(vbus[1])
    assert len(rx) == n - c["dropped"] + c["duplicated"]
    dec = sc.Decoder(accept=[sc.CMD_ID], check_counter=False)
    ok = [dec.decode(m) for m in rx]
    assert dec.counters["bad_crc"] >= c["corrupted"]  # a duplicated corrupted frame: twice
    assert dec.refused() == dec.counters["bad_crc"]  # CRC-8 catches every single-bit flip
    assert sum(x is not None for x in ok) == len(rx) - dec.counters["bad_crc"]


def test_faulty_bus_window_uses_the_frame_time_or_the_clock(vbus) -> None:
    fb = FaultyBus(vbus[0], CanFaultConfig(drop=1.0, window=(1.0, 2.0)))
    for i in range(600):  # timestamps 0 .. 3 s: only [1, 2] s is dropped
        fb.send(_cmd_frame(i))
    assert fb.counts["seen"] == fb.counts["dropped"] == 201
    assert len(_recv_all(vbus[1])) == 399
    fb2 = FaultyBus(vbus[1], CanFaultConfig(drop=1.0, window=(1.0, 2.0)), clock=lambda: 1.5)
    fb2.send(_cmd_frame(0))
    assert fb2.counts["dropped"] == 1
    fb2.shutdown()  # shuts vbus[1] down too (the fixture's second shutdown is a no-op)


def test_servo_link_on_a_faulty_bus(vbus) -> None:
    """The runtime's ServoLink uses a FaultyBus as any bus: sends through it, polls through
    it (BusABC.recv -> _recv_internal -> the inner bus), closes it."""
    inner = can.Bus(interface="virtual", channel=vbus[0].channel_id)
    fb = FaultyBus(inner, CanFaultConfig(drop=0.5, seed=1))
    assert fb.channel_info == inner.channel_info and fb.state == inner.state
    assert fb.protocol == inner.protocol
    link = ServoLink(fb, lockstep=True)
    for k in range(100):
        link.send_command(math.radians(5.0), k * 0.01, step=k)
    assert link.sent == 100 and link.send_errors == 0
    got = _recv_all(vbus[1])
    assert len(got) == 100 - fb.counts["dropped"]
    st = sc.Status(4.5, 5.0, sc.STATE_ENABLED, 0, 0, 1)
    vbus[1].send(can.Message(arbitration_id=sc.STATUS_ID, data=sc.encode_status(st),
                             is_extended_id=False))
    time.sleep(0.01)
    assert link.poll(1.0) == [st] and link.t_status == 1.0
    assert fb.recv(timeout=0.0) is None
    link.close()
    assert fb._is_shutdown and inner._is_shutdown


# --- composition: wrap_links and the harness's autopilot node -----------------------------------
def test_make_link_wrapper_wraps_only_what_is_configured(pair, vbus) -> None:
    tx, _ = pair
    wrap, counts = make_link_wrapper(UdpFaultConfig(), CanFaultConfig())
    assert wrap(tx, vbus[0], lambda: 0.0) == (tx, vbus[0])
    assert counts() == {"udp_sent": None, "can_sent": None}
    wrap, counts = make_link_wrapper(UdpFaultConfig(drop=0.1), CanFaultConfig(dup=0.1))
    ep, bus = wrap(tx, None, lambda: 0.0)  # no servo: no bus
    assert isinstance(ep, FaultyEndpoint) and ep.inner is tx and bus is None
    assert counts() == {"udp_sent": dict.fromkeys(UDP_REF_COUNTS, 0), "can_sent": None}
    wrap, counts = make_link_wrapper(None, CanFaultConfig(dup=1.0))
    ep, bus = wrap(tx, vbus[0], lambda: 0.0)
    assert ep is tx and isinstance(bus, FaultyBus) and bus.inner is vbus[0]
    bus.send(_cmd_frame(0))
    assert counts()["can_sent"] == {"seen": 1, "dropped": 0, "corrupted": 0, "duplicated": 1}


def test_autopilot_node_passes_the_rest_on_and_writes_the_counts(tmp_path, pair) -> None:
    tx, rx = pair
    seen = {}

    def fake_main(argv, *, wrap_links=None):
        seen["argv"] = list(argv)
        ep, bus = wrap_links(tx, None, lambda: 1.0)
        seen["ep"] = ep
        for i in range(50):
            ep.sendto(bytes([i]), ("127.0.0.1", rx.port))
        return 3

    out = tmp_path / "ap"
    argv = ["--controller", "saturated", "--udp-drop", "0.2", "--clock=lockstep",
            "--fault-seed=6", f"--out={out}", "--can-dup", "0.5", "--param", "A=1"]
    assert autopilot_node.main(argv, run=fake_main) == 3
    assert seen["argv"] == ["--controller", "saturated", "--clock=lockstep", f"--out={out}",
                            "--param", "A=1"]
    ep = seen["ep"]
    assert isinstance(ep, FaultyEndpoint) and ep.cfg.seed == 7  # seed + 1: not the plant's
    assert ep.cfg.drop == 0.2
    f = json.loads((out / "faults.json").read_text())
    assert f == {"udp_sent": ep.counts, "can_sent": None}  # no servo: no bus to wrap
    assert f["udp_sent"]["seen"] == 50 and f["udp_sent"]["dropped"] > 0


def test_autopilot_node_reads_the_scenario_faults_and_refuses_bad_ones(tmp_path, capsys) -> None:
    scen = tmp_path / "s.toml"
    scen.write_text("duration = 2.0\n[faults]\nseed = 4\nudp_dup = 0.1\ncan_drop = 0.3\n")
    cfgs = {}

    def fake_main(argv, *, wrap_links=None):
        cfgs["argv"] = argv
        return 0

    import sim_plant.processes.harness.faults as hf

    assert autopilot_node.main([f"--scenario={scen}", "--udp-dup", "0.2"], run=fake_main) == 0
    assert cfgs["argv"] == [f"--scenario={scen}"]  # the runtime reads the scenario as well
    a, _ = autopilot_node.build_parser().parse_known_args(["--udp-dup", "0.2"])
    autopilot_node._apply_scenario_faults(a, str(scen), ["--udp-dup", "0.2"])
    assert hf.udp_config_from_args(a, 1) == UdpFaultConfig(dup=0.2, seed=5)  # the option wins
    assert hf.can_config_from_args(a) == CanFaultConfig(drop=0.3, seed=4)
    assert not (tmp_path / "faults.json").exists()  # no --out: nothing written
    assert autopilot_node.main(["--udp-drop", "1.5"], run=fake_main) == 2
    assert "auv-autopilot: error: udp drop must be a share" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[faults]\nudp_nope = 1\n")
    assert autopilot_node.main([f"--scenario={bad}"], run=fake_main) == 2
    assert "unknown key faults.udp_nope" in capsys.readouterr().err


# --- the rule: the flight software has no fault injection --------------------------------------
def test_flight_software_has_no_fault_injection() -> None:
    pkg = ROOT / "autopilot"
    assert not list(pkg.rglob("faults.py")) and not list(pkg.rglob("faults"))
    for f in pkg.rglob("*.py"):
        text = f.read_text()
        assert "send_hook" not in text, f
        assert "install_udp_faults" not in text and "CanFaults" not in text, f
    import importlib.util

    assert importlib.util.find_spec("autopilot.runtime.faults") is None
    from autopilot.runtime import servo_link

    assert not hasattr(servo_link, "ServoMonitor") and not hasattr(ServoLink(None), "send_hook")
