"""The plant is bound by its MAVLink system and component ids as well as its address.

Issue 10 item 2: while the plant was silent long enough for the sensor failsafe to release the
plant lock, a foreign UDP sender captured it (the lock was by address only) and the genuine
plant's samples were refused until it exited. Now a sample, fin status or heartbeat is taken only
from the expected sysid/compid (``--plant-sysid``, ``--plant-compid``; defaults those auv-plant
sends), whatever the address; every refusal is counted (``link.plant.foreign``) and reported once
per sender (STATUSTEXT, rate-limited)."""

from __future__ import annotations

import json
import math
import os
import signal
import time

import numpy as np
import pytest

from autopilot.runtime import mavlink_codec as codec
from tests.support.sil_util import Peer, autopilot_argv, wait_file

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


# --- in process (issue 23 item 8): the compid is checked on samples ON the timeline ----------
# The process test above spoofs compid 77 with a sample 10 s ahead, which the timeline refuses
# anyway; here the spoof's samples are each the next step of the plant's own timeline, from the
# plant's own address, so only the ids tell them apart.


class _ManualClock:
    """The autopilot's monotonic clock [s], advanced one period per datagram."""

    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def _port_rig():
    """A NavPort on a real UDP endpoint; what it flies (on_sample: time, x) and answers
    (on_repeat / on_invalid) is recorded."""
    from autopilot.runtime.nav_port import NavPort
    from autopilot.runtime.tlog import Tlog
    from autopilot.runtime.udp import UdpEndpoint

    clock = _ManualClock()
    ep = UdpEndpoint("127.0.0.1", 0, codec.AUTOPILOT_SYSID, codec.AUTOPILOT_COMPID, Tlog(None),
                     lambda: 0)
    rec: dict[str, list] = {"flown": [], "answered": []}
    port = NavPort(ep, lockstep=True, h=H, clock=clock,
                     on_sample=lambda s: rec["flown"].append((s.time_usec, s.x)),
                     on_invalid=lambda tu, a: rec["answered"].append(("invalid", tu)),
                     on_repeat=lambda tu, a: rec["answered"].append(("repeat", tu)),
                     warn=lambda k, t: None)
    return ep, port, clock, rec


def _odometry_only(mav, k: int, x: float, fin: float = 0.0) -> bytes:
    """An ODOMETRY alone (not the hot sample pair: pymavlink's path in NavPort.messages)."""
    tu = codec.time_usec_of(k, H)
    b = codec.odometry_message(tu, x, 15.0, 0.0, 1.25, 0.0, 0.0).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return b


def _pair(mav, k: int, x: float, fin: float = 0.2) -> bytes:
    """The sample pair (fin status ``fin`` [rad], ODOMETRY at x [m]) of step k."""
    tu = codec.time_usec_of(k, H)
    out = b""
    for m in (codec.fin_status_message(tu, fin), codec.odometry_message(tu, x, 15.0, 0.0, 1.25,
                                                                          0.0, 0.0)):
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def test_a_same_sysid_other_compid_sender_on_the_timeline_is_not_flown():
    """From the plant's address, with the plant's sysid and a time that is the next step of the
    plant's timeline, a sender with another compid (here 77, and the autopilot's own compid) is
    neither flown nor answered, by either decode path (the hot sample pair, a lone ODOMETRY),
    and its fin status is not taken; the genuine plant's samples go on being flown, every one,
    with the plant's positions."""
    ep, port, clock, rec = _port_rig()
    addr = ("127.0.0.1", 40001)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    spoofs = [M.MAVLink(None, codec.PLANT_SYSID, c) for c in (77, codec.PLANT_COMPID + 1)]
    try:
        want = []
        for k in range(60):
            x = -4.0 + 1.25 * k * H
            if k >= 10 and k % 2 == 0:  # a spoofed next step, before the plant's own
                for sp in spoofs:
                    n = len(rec["flown"])
                    clock.t += 0.1 * H
                    port.datagram((_pair if k % 4 else _odometry_only)(sp, k, 99.0, -0.3),
                                  addr)
                    assert len(rec["flown"]) == n, ("spoof flown", k, sp.srcComponent)
                    assert abs(port.fin_angle - 0.2) < 1e-6  # the plant's, not the spoof's -0.3
            clock.t += H
            port.datagram(_pair(plant, k, x), addr)
            want.append((codec.time_usec_of(k, H), float(np.float32(x))))  # (float32 fields)
        assert rec["flown"] == want  # every plant sample, in order, none of the spoof's
        assert rec["answered"] == []  # nothing re-answered: the spoof got no held command
        assert port.foreign == 2 * 25 and port.plant_addr == addr
        assert port.foreign_senders == {("127.0.0.1", 40001, codec.PLANT_SYSID, c): 25
                                        for c in (77, codec.PLANT_COMPID + 1)}
        assert all(x != 99.0 for _, x in rec["flown"])
    finally:
        ep.close()


def test_time_gaps_are_counted_beyond_one_and_a_half_periods():
    """Lockstep: a sample more than 1.5 h after the last accepted one is a time gap (counted),
    one 1.2 h after is not."""
    ep, port, clock, rec = _port_rig()
    addr = ("127.0.0.1", 40003)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    try:
        tu = 0
        for k in range(5):
            clock.t += H
            port.datagram(_pair(plant, k, -4.0), addr)
        assert port.time_gaps == 0
        for step, gap in ((1.2, 0), (1.4, 0), (1.6, 1), (2.0, 2), (1.0, 2)):
            tu = port.last_time_usec + int(step * H * 1e6)
            clock.t += step * H
            m = codec.odometry_message(tu, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)
            port.datagram(m.pack(plant), addr)
            plant.seq = (plant.seq + 1) % 256
            assert rec["flown"][-1][0] == tu and port.time_gaps == gap, (step, port.time_gaps)
    finally:
        ep.close()


def test_the_plants_poweroff_heartbeat_counts_only_from_the_plant():
    """HEARTBEAT POWEROFF ends the run only from the plant's ids and its address."""
    ep, port, clock, rec = _port_rig()
    addr = ("127.0.0.1", 40004)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_POWEROFF, 3)
    try:
        clock.t += H
        port.datagram(_pair(plant, 0, -4.0), addr)
        for other in (("127.0.0.1", 40005), ("127.0.0.2", 40004), ("127.0.0.1", 40003)):
            port.datagram(hb.pack(plant), other)
            plant.seq = (plant.seq + 1) % 256
            assert not port.done, other
        port.datagram(hb.pack(M.MAVLink(None, codec.PLANT_SYSID, 77)), addr)
        assert not port.done
        port.datagram(hb.pack(plant), addr)
        assert port.done
    finally:
        ep.close()


def test_range_readings_through_the_port_in_lockstep():
    """DISTANCE_SENSOR before the sample of their datagram are taken by it (the altimeter's
    range, the DVL's altitude in its place only when the altimeter is missing), counted per
    kind; readings whose sample is not flown (re-sent) or that follow the ODOMETRY are dropped
    and counted; nothing of ranges is in the stats before the first one arrives."""
    from autopilot import ranges

    ep, port, clock, rec = _port_rig()
    col = ranges.RangeCollector()
    taken: list = []
    port.on_sample = lambda s: (rec["flown"].append((s.time_usec, s.x)),
                                taken.append(port.take_ranges(s.time_usec * 1e-6, col)))
    addr = ("127.0.0.1", 40006)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)

    def ds(ident: int, k: int, r: float) -> bytes:
        b = codec.distance_sensor_message(
            ranges.encode(ident, k * H, r, 0.3, 50.0)).pack(plant)
        plant.seq = (plant.seq + 1) % 256
        return b

    try:
        clock.t += H
        port.datagram(_pair(plant, 0, -4.0), addr)
        assert "ranges" not in port.stats() and taken == [None]
        # the altimeter and the DVL's altitude: the altimeter's range is taken
        clock.t += H
        port.datagram(ds(0, 1, 5.0) + ds(ranges.DVL_ALTITUDE_ID, 1, 5.5) + _pair(plant, 1, -4.0),
                      addr)
        r, age, fwd_r, _ = taken[-1]
        assert fwd_r != fwd_r  # NaN: no forward sonar reading
        assert r[0] == 5.0 and age[0] == 0.0
        rc = port.stats()["ranges"]
        assert (rc["received"], rc["used"], rc["dvl_altitude_used"],
                rc["dvl_altitude_unused"]) == (2, 2, 0, 1), rc
        # the DVL's altitude alone stands in for the altimeter
        clock.t += H
        port.datagram(ds(ranges.DVL_ALTITUDE_ID, 2, 5.5) + _pair(plant, 2, -4.0), addr)
        assert taken[-1][0][0] == 5.5
        rc = port.stats()["ranges"]
        assert (rc["used"], rc["dvl_altitude_used"], rc["dvl_altitude_unused"]) == (3, 1, 1), rc
        # the sample re-sent (not flown): its reading is dropped, not kept for the next
        clock.t += H
        n = len(taken)
        port.datagram(ds(0, 2, 9.0) + _pair(plant, 2, -4.0), addr)
        assert len(taken) == n and port.stats()["ranges"]["with_sample_not_flown"] == 1
        assert port.range_msgs == []
        # a reading after the ODOMETRY: an orphan
        clock.t += H
        port.datagram(_pair(plant, 3, -4.0) + ds(0, 3, 5.0), addr)
        rc = port.stats()["ranges"]
        assert rc["orphan"] == 1 and taken[-1] is None and port.range_msgs == []
        # more than MAX_RANGES before a sample: the rest is refused as a flood
        from autopilot.runtime.nav_port import MAX_RANGES

        clock.t += H
        port.datagram(b"".join(ds(0, 4, 5.0) for _ in range(MAX_RANGES + 2))
                      + _pair(plant, 4, -4.0), addr)
        rc = port.stats()["ranges"]
        assert rc["flood"] == 2 and rc["superseded"] == MAX_RANGES - 1, rc
    finally:
        ep.close()


def test_range_readings_refused_for_beam_orientation_and_direction():
    """A DISTANCE_SENSOR with a beam id outside 0-5 or the wrong orientation is refused; a DVL
    beam's quaternion is taken when it is the configured beam direction (within 5 deg), refused
    when not; in real time an age in (-1 ms, 0) is taken as 0 (the ms rounding)."""
    from autopilot import ranges

    ep, port, clock, rec = _port_rig()
    port.lockstep = False  # real time: the readings wait for the next step
    col = ranges.RangeCollector()
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    addr = ("127.0.0.1", 40007)

    def msg(ident: int, orient: int | None = None, q=(0.0, 0.0, 0.0, 0.0)) -> bytes:
        lr = ranges.encode(max(0, min(ident, 6)), 0.0, 5.0, 0.3, 50.0)
        lr = lr._replace(ident=ident, orientation=lr.orientation if orient is None else orient)
        b = codec.distance_sensor_message(lr, q).pack(plant)
        plant.seq = (plant.seq + 1) % 256
        return b

    try:
        clock.t += H
        port.datagram(_pair(plant, 0, -4.0), addr)
        tilt = math.radians(30.0)
        good_q = codec.beam_quaternion(tilt, 0.0)  # beam 1: forward
        bad_q = codec.beam_quaternion(tilt + math.radians(8.0), 0.0)
        for data in (msg(0), msg(7), msg(0, ranges.ORIENT_CUSTOM), msg(1, ranges.ORIENT_DOWN),
                     msg(1, q=good_q), msg(1, q=bad_q), msg(3, q=good_q),
                     msg(2, q=codec.beam_quaternion(tilt, 0.5 * math.pi)),  # starboard
                     msg(4, q=codec.beam_quaternion(tilt, 1.5 * math.pi))):  # 4: port side
            port.datagram(data, addr)
        rc = port.range_counts
        assert rc["received"] == 9 and rc["bad_beam"] == 1, rc
        assert rc["bad_orientation"] == 4, rc  # two orientations, two directions
        assert [m.id for m, _ in port.range_msgs] == [0, 1, 2, 4]
        port.range_msgs.clear()
        # real time: 0.4 ms "younger" than its sample is now, -1.5 ms is refused later (STALE)
        port.datagram(msg(0), addr)
        out = port.take_ranges(-0.0004, col, ms_slack=True)
        assert out is not None and out[1][0] == 0.0
        port.datagram(msg(0), addr)
        out = port.take_ranges(-0.0004, col)
        assert out is not None and out[1][0] == pytest.approx(-0.0004)
    finally:
        ep.close()


def test_an_invalid_sample_on_the_timeline_is_answered_a_jump_is_not():
    """Lockstep: an invalid (NaN) sample from the plant, later than the last valid one and
    within the time bound, is handed to on_invalid (answered with the held command); one far
    ahead of the timeline is not."""
    ep, port, clock, rec = _port_rig()
    addr = ("127.0.0.1", 40008)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    try:
        for k in range(3):
            clock.t += H
            port.datagram(_pair(plant, k, -4.0), addr)
        clock.t += H
        tu = codec.time_usec_of(3, H)
        port.datagram(codec.odometry_message(tu, math.nan, 15.0, 0.0, 1.25, 0.0, 0.0)
                      .pack(plant), addr)
        plant.seq = (plant.seq + 1) % 256
        assert rec["answered"] == [("invalid", tu)] and len(rec["flown"]) == 3
        far = codec.time_usec_of(3 + 2000, H)  # 10 s ahead
        port.datagram(codec.odometry_message(far, math.nan, 15.0, 0.0, 1.25, 0.0, 0.0)
                      .pack(plant), addr)
        assert rec["answered"] == [("invalid", tu)]
    finally:
        ep.close()


def test_a_time_jump_is_answered_from_the_second_candidate_and_flown_when_confirmed():
    """Lockstep: a jump 10 s ahead is reported once; its first sample is not answered (a lone
    outlier), the next ones are (the held command, so the plant goes on), and the
    TIME_RESYNC_N-th consistent one is flown."""
    from autopilot.runtime.nav_port import TIME_RESYNC_N

    ep, port, clock, rec = _port_rig()
    addr = ("127.0.0.1", 40009)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    warned: list[str] = []
    port.warn = lambda k, t: warned.append(t)
    try:
        for k in range(1, 6):
            clock.t += H
            port.datagram(_pair(plant, k, -4.0), addr)
        base = 2000
        for j in range(TIME_RESYNC_N):
            clock.t += H
            port.datagram(_pair(plant, base + j, -4.0), addr)
            tus = [tu for _, tu in rec["answered"]]
            assert tus == [codec.time_usec_of(base + i, H) for i in range(1, min(j + 1,
                                                                             TIME_RESYNC_N - 1))
                           ], (j, tus)
        assert rec["flown"][-1][0] == codec.time_usec_of(base + TIME_RESYNC_N - 1, H)
        assert len([w for w in warned if "time jump +" in w]) == 1, warned
        assert port.stats()["time_jumps"]["detected"] == 1
    finally:
        ep.close()
