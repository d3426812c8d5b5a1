"""Samples a little behind the plant's timeline are stale, never a new time base (issue #22
item 10).

Before: ten plant samples 0.5 s behind the timeline were taken as a run of time-jump candidates
and the fifth resynchronised the time base *backwards*, against docs/failsafes.md ("behind by
less [than 1 s]: a stale sample, counted as time, no event"): a backwards resync lets replayed
samples in. Now (autopilot/runtime/nav_port.py, docs/failsafes.md "Clocks"): behind by at most
TIME_JUMP_S is stale: dropped, counted (``time``, ``time_jumps.stale_dropped``), no event,
never part of a resync run; behind by more is a time jump (event; TIME_RESYNC_N consistent
samples resynchronise); ahead beyond the bound, the same. In process, on a real UDP endpoint."""

from __future__ import annotations

from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.nav_port import TIME_JUMP_S, TIME_RESYNC_N, NavPort
from autopilot.runtime.tlog import Tlog
from autopilot.runtime.udp import UdpEndpoint

H = 1.0 / 200.0
ADDR = ("127.0.0.1", 40000)


class _Clock:
    """The autopilot's monotonic clock [s], advanced by hand (one period per sample)."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class _Rig:
    def __init__(self, lockstep: bool = True) -> None:
        self.clock = _Clock()
        self.ep = UdpEndpoint("127.0.0.1", 0, codec.AUTOPILOT_SYSID, codec.AUTOPILOT_COMPID,
                              Tlog(None), lambda: 0)
        self.flown: list[int] = []
        self.resyncs: list[tuple[int, int]] = []
        self.warned: list[str] = []
        self.port = NavPort(self.ep, lockstep=lockstep, h=H, clock=self.clock,
                              on_sample=lambda s: self.flown.append(s.time_usec),
                              on_invalid=lambda tu, a: None, on_repeat=lambda tu, a: None,
                              warn=lambda k, t: self.warned.append(t),
                              on_resync=lambda o, n: self.resyncs.append((o, n)))
        self.mav = codec.mavlink.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)

    def send(self, tu: int) -> None:
        k = tu / (H * 1e6)
        data = b""
        for m in (codec.fin_status_message(tu, 0.0),
                  codec.odometry_message(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0)):
            data += m.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
        self.clock.t += H
        self.port.datagram(data, ADDR)

    def close(self) -> None:
        self.ep.close()


def test_ten_samples_half_a_second_behind_are_stale_and_the_base_stays():
    r = _Rig()
    try:
        for k in range(1000, 1200):
            r.send(codec.time_usec_of(k, H))
        line = r.port.last_time_usec
        for k in range(1100, 1110):  # ten samples 0.5 s behind (replayed, reordered)
            r.send(codec.time_usec_of(k, H))
        assert r.port.last_time_usec == line  # the time base did not move backwards
        assert r.resyncs == [] and len(r.flown) == 200  # none flown, no resync
        tj = r.port.stats()["time_jumps"]
        assert tj["stale_dropped"] == 10 and tj["detected"] == 0 and tj["resyncs"] == 0, tj
        assert r.port.decoder.counts["time"] == 10
        assert not [w for w in r.warned if "time jump" in w or "resynchronised" in w]
        r.send(codec.time_usec_of(1200, H))  # the genuine timeline goes on
        assert r.flown[-1] == codec.time_usec_of(1200, H) and r.resyncs == []
    finally:
        r.close()


def test_a_clock_stepping_back_more_than_the_bound_still_resynchronises():
    r = _Rig()
    try:
        for k in range(1000, 1100):
            r.send(codec.time_usec_of(k, H))
        for k in range(100, 110):  # back by 4.5 s: a time jump, confirmed by 5 samples
            r.send(codec.time_usec_of(k, H))
        tj = r.port.stats()["time_jumps"]
        assert tj["detected"] == 1 and tj["resyncs"] == 1 and tj["stale_dropped"] == 0, tj
        assert r.resyncs and r.resyncs[0][1] == codec.time_usec_of(100 + TIME_RESYNC_N - 1, H)
        assert r.flown[-1] == codec.time_usec_of(109, H)
    finally:
        r.close()


def test_a_sample_just_over_the_bound_behind_is_a_jump_not_stale():
    r = _Rig()
    try:
        for k in range(1000, 1400):
            r.send(codec.time_usec_of(k, H))
        back = int(round((TIME_JUMP_S + 0.1) / H))
        r.send(codec.time_usec_of(1400 - back, H))
        tj = r.port.stats()["time_jumps"]
        assert tj["detected"] == 1 and tj["stale_dropped"] == 0, tj
        assert any("time jump -1.095" in w for w in r.warned), r.warned
    finally:
        r.close()
