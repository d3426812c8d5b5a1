"""The mission protocol server (autopilot/runtime/mission_server.py) driven by a fake ground
station: real pymavlink messages, packed by the peer and decoded as the GCS port would hand them
over; every answer is packed by the vehicle and decoded by the peer (so each is also proven to be
a valid frame). A fake clock drives the timeouts."""

from __future__ import annotations

import errno
import json
import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from autopilot.runtime.mission_server import (
    DUPLICATE_HOLDOFF_S,
    MAX_RETRIES,
    REQUEST_TIMEOUT_S,
    UINT16_MAX,
    MissionServer,
)
from autopilot.runtime.mission_store import FileOps, MissionStore

VEHICLE = (1, 1)
NAN = math.nan


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class Peer:
    """A ground station: (sysid, compid) at ``addr``; packs what it sends, decodes answers."""

    def __init__(self, sysid: int = 255, compid: int = 190, addr=("10.0.0.2", 14550)) -> None:
        self.sysid, self.compid, self.addr = sysid, compid, addr
        self.mav = M.MAVLink(None, sysid, compid)
        self.rx = M.MAVLink(None, 0, 0)  # decodes what the vehicle sent

    def wire(self, msg):
        """``msg`` as the vehicle's decoder hands it over (srcSystem / srcComponent ours)."""
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        got = M.MAVLink(None, *VEHICLE).decode(bytearray(frame))
        assert got.get_srcSystem() == self.sysid
        return got


def accept_all(items):
    return M.MAV_MISSION_ACCEPTED, "", -1


def refuse_item(k, result=M.MAV_MISSION_INVALID_PARAM7, reason="depth beyond 300 m"):
    def check(items):
        return (result, reason, k) if len(items) > k else (M.MAV_MISSION_ACCEPTED, "", -1)
    return check


class Bench:
    """The server with a fake clock, its sent messages and STATUSTEXTs collected."""

    def __init__(self, check=accept_all, store=None, max_items=100,
                 allow=lambda: (True, "")) -> None:
        self.clock = Clock()
        self.sent: list = []
        self.texts: list[tuple[int, str]] = []
        self.checked: list[list] = []
        self.check = check
        self.vmav = M.MAVLink(None, *VEHICLE)
        self.server = MissionServer(self._send, self.clock, self._check, store=store,
                                    statustext=lambda s, t: self.texts.append((s, t)),
                                    sysid=VEHICLE[0], compid=VEHICLE[1], max_items=max_items,
                                    allow_upload=allow)

    def _check(self, items):
        self.checked.append(list(items))
        return self.check(items)

    def _send(self, msg, dests) -> None:
        assert isinstance(dests, list) and len(dests) == 1
        self.sent.append((msg, dests[0]))

    def to(self, peer: Peer, msg) -> list:
        """Deliver ``msg`` from ``peer``; the answers (decoded by the peer) it caused."""
        assert self.server.handle(peer.wire(msg), peer.addr) is True
        return self.take(peer)

    def tick(self, dt: float, peer: Peer) -> list:
        self.clock.advance(dt)
        self.server.update()
        return self.take(peer)

    def take(self, peer: Peer) -> list:
        out = []
        for msg, addr in self.sent:
            assert addr == peer.addr, (msg, addr)
            frame = msg.pack(self.vmav)
            out.append(peer.rx.decode(bytearray(frame)))
        self.sent.clear()
        return out


def item(seq: int, *, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=M.MAV_CMD_NAV_WAYPOINT,
         current=0, p=(0.0, 2.0, 0.0, NAN), x=None, y=None, z=None, mission_type=0,
         target=VEHICLE):
    x = 473977418 + 1000 * seq if x is None else x
    y = 85455939 - 700 * seq if y is None else y
    z = -(10.0 + 0.5 * seq) if z is None else z
    return M.MAVLink_mission_item_int_message(*target, seq, frame, command, current, 1, *p, x, y,
                                              z, mission_type)


def fields(m) -> tuple:
    """An item message's 13 fields, NaN made comparable."""
    names = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
             "param4", "x", "y", "z", "mission_type")
    return tuple("nan" if isinstance(getattr(m, n), float) and math.isnan(getattr(m, n))
                 else getattr(m, n) for n in names)


def only(msgs: list, kind: str):
    assert len(msgs) == 1 and msgs[0].get_type() == kind, msgs
    return msgs[0]


def ack(msgs: list, result: int, mtype: int = 0, to: Peer | None = None):
    a = only(msgs, "MISSION_ACK")
    assert (a.type, a.mission_type) == (result, mtype), (a.type, a.mission_type)
    if to is not None:
        assert (a.target_system, a.target_component) == (to.sysid, to.compid)
    return a


def request(msgs: list, seq: int, kind: str = "MISSION_REQUEST_INT", to: Peer | None = None):
    r = only(msgs, kind)
    assert (r.seq, r.mission_type) == (seq, 0)
    if to is not None:
        assert (r.target_system, r.target_component) == (to.sysid, to.compid)
    return r


def upload(b: Bench, peer: Peer, items: list, mtype: int = 0) -> list:
    """A well-behaved ground station's upload; the last answer (the ACK)."""
    out = b.to(peer, M.MAVLink_mission_count_message(*VEHICLE, len(items), mtype))
    for _ in range(len(items) + 1):
        if out[0].get_type() == "MISSION_ACK":
            return out
        r = request(out, out[0].seq, to=peer)
        out = b.to(peer, items[r.seq])
    return out


def download(b: Bench, peer: Peer, legacy: bool = False) -> list:
    c = only(b.to(peer, M.MAVLink_mission_request_list_message(*VEHICLE, 0)), "MISSION_COUNT")
    assert (c.target_system, c.target_component, c.mission_type) == (peer.sysid, peer.compid, 0)
    got = []
    for seq in range(c.count):
        if legacy:
            got.append(only(b.to(peer, M.MAVLink_mission_request_message(*VEHICLE, seq, 0)),
                            "MISSION_ITEM"))
        else:
            got.append(only(b.to(peer, M.MAVLink_mission_request_int_message(*VEHICLE, seq, 0)),
                            "MISSION_ITEM_INT"))
    assert b.to(peer, M.MAVLink_mission_ack_message(*VEHICLE, M.MAV_MISSION_ACCEPTED, 0)) == []
    return got


def ten() -> list:
    return [item(i, current=1 if i == 3 else 0) for i in range(10)]


# --- upload, download ----------------------------------------------------------------------
def test_upload_of_ten_then_download_field_by_field():
    b, gcs = Bench(), Peer()
    items = ten()
    ack(upload(b, gcs, items), M.MAV_MISSION_ACCEPTED, to=gcs)
    s = b.server
    assert len(s.items) == 10 and s.version == 1 and s.current == 0
    assert [it.current for it in s.items] == [0] * 10  # the uploaded current flag is ignored
    assert len(b.checked) == 1 and len(b.checked[0]) == 10
    got = download(b, gcs)
    sent = [fields(gcs.rx.decode(bytearray(m.pack(gcs.mav)))) for m in items]
    for i, (g, want) in enumerate(zip(got, sent, strict=True)):
        assert (g.target_system, g.target_component) == (gcs.sysid, gcs.compid)
        want = want[:3] + ((1 if i == 0 else 0),) + want[4:]  # current: the vehicle's own
        assert fields(g) == want, i
    c = s.counters
    assert c["uploads_accepted"] == 1 and c["re_requests"] == 0 and c["internal_errors"] == 0
    assert c["downloads"] == 1 and c["items_sent"] == 10
    assert b.texts == []


def test_count_zero_clears_and_new_upload_replaces():
    b, gcs = Bench(), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    ack(upload(b, gcs, [item(0), item(1)]), M.MAV_MISSION_ACCEPTED)
    assert len(b.server.items) == 2 and b.server.version == 2
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 0, 0)), M.MAV_MISSION_ACCEPTED)
    assert b.server.items == () and b.server.version == 3


def test_request_beyond_the_mission_is_invalid_sequence():
    b, gcs = Bench(), Peer()
    ack(b.to(gcs, M.MAVLink_mission_request_int_message(*VEHICLE, 0, 0)),
        M.MAV_MISSION_INVALID_SEQUENCE)
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    ack(b.to(gcs, M.MAVLink_mission_request_int_message(*VEHICLE, 10, 0)),
        M.MAV_MISSION_INVALID_SEQUENCE)
    ack(b.to(gcs, M.MAVLink_mission_request_message(*VEHICLE, 65535, 0)),
        M.MAV_MISSION_INVALID_SEQUENCE)


# --- out of order, duplicates, timeouts ------------------------------------------------------
def test_wrong_seq_re_requests_the_expected_one():
    b, gcs = Bench(), Peer()
    items = ten()[:3]
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    request(b.to(gcs, items[2]), 0)  # ahead: the expected one again
    request(b.to(gcs, items[0]), 1)
    request(b.to(gcs, item(7)), 1)
    request(b.to(gcs, items[1]), 2)
    ack(b.to(gcs, items[2]), M.MAV_MISSION_ACCEPTED)
    c = b.server.counters
    assert c["wrong_seq"] == 2 and c["re_requests"] == 2 and c["duplicates"] == 0
    assert [it.seq for it in b.server.items] == [0, 1, 2]


def test_duplicate_re_requests_unless_just_requested():
    b, gcs = Bench(), Peer()
    items = ten()[:3]
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    request(b.to(gcs, items[0]), 1)
    # the repeat arrives right after our request for 1: that request is on its way
    assert b.to(gcs, items[0]) == []
    b.clock.advance(DUPLICATE_HOLDOFF_S + 0.05)
    request(b.to(gcs, items[0]), 1)  # later: our request may be lost, re-request it
    request(b.to(gcs, items[1]), 2)
    ack(b.to(gcs, items[2]), M.MAV_MISSION_ACCEPTED)
    c = b.server.counters
    assert c["duplicates"] == 2 and c["re_requests"] == 1 and c["wrong_seq"] == 0
    assert c["uploads_accepted"] == 1 and len(b.server.items) == 3


def _held_two(b: Bench, gcs: Peer) -> tuple:
    ack(upload(b, gcs, [item(0, x=1), item(1, x=2)]), M.MAV_MISSION_ACCEPTED)
    return b.server.items, b.server.version


def test_timeout_re_sends_five_times_then_cancels_and_keeps_the_mission():
    b, gcs = Bench(), Peer()
    before, version = _held_two(b, gcs)
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    request(b.to(gcs, item(0)), 1)
    assert b.tick(REQUEST_TIMEOUT_S * 0.9, gcs) == []
    b.clock.advance(-REQUEST_TIMEOUT_S * 0.9)  # (back to the request's time)
    for _ in range(MAX_RETRIES):
        assert b.tick(REQUEST_TIMEOUT_S * 0.5, gcs) == []
        request(b.tick(REQUEST_TIMEOUT_S * 0.5, gcs), 1, to=gcs)
    assert b.tick(REQUEST_TIMEOUT_S * 0.5, gcs) == []
    ack(b.tick(REQUEST_TIMEOUT_S * 0.5, gcs), M.MAV_MISSION_OPERATION_CANCELLED, to=gcs)
    assert b.server.items == before and b.server.version == version
    assert not b.server.uploading
    assert len(b.texts) == 1 and "timed out at item 1" in b.texts[0][1]
    c = b.server.counters
    assert c["timeouts"] == 1 and c["re_requests"] == MAX_RETRIES
    assert b.tick(10.0, gcs) == []  # nothing more


def test_interrupted_upload_leaves_the_mission_and_frees_the_link():
    b, gcs, other = Bench(), Peer(), Peer(254, 1, ("10.0.0.3", 14550))
    before, version = _held_two(b, gcs)
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 5, 0)), 0)
    request(b.to(gcs, item(0)), 1)
    request(b.to(gcs, item(1)), 2)
    for _ in range(MAX_RETRIES):  # the station went away
        request(b.tick(REQUEST_TIMEOUT_S, gcs), 2)
    ack(b.tick(REQUEST_TIMEOUT_S, gcs), M.MAV_MISSION_OPERATION_CANCELLED)
    assert b.server.items == before and b.server.version == version
    assert b.to(gcs, item(2)) == []  # late: dropped, counted
    assert b.server.counters["unexpected"] == 1
    ack(upload(b, other, ten()[:4]), M.MAV_MISSION_ACCEPTED, to=other)  # not busy any more
    assert len(b.server.items) == 4


def test_wrong_items_cannot_hold_the_transaction():
    b, gcs = Bench(), Peer()
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    answers = []
    for _ in range(40):  # a wrong item every 0.2 s: each is re-requested, but no progress
        b.clock.advance(0.2)
        answers += b.to(gcs, item(2))
        b.server.update()
        answers += b.take(gcs)
        if not b.server.uploading:
            break
    assert answers[-1].get_type() == "MISSION_ACK"
    assert answers[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    assert b.clock.t - 1000.0 <= (MAX_RETRIES + 1) * REQUEST_TIMEOUT_S + 0.2 + 1e-9


def test_clock_stepping_back_does_not_stall_or_fire():
    b, gcs = Bench(), Peer()
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 2, 0)), 0)
    assert b.tick(-50.0, gcs) == []
    request(b.tick(REQUEST_TIMEOUT_S, gcs), 0)


# --- refusals ----------------------------------------------------------------------------
def test_too_many_items_no_space():
    b, gcs = Bench(max_items=5), Peer()
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 6, 0)), M.MAV_MISSION_NO_SPACE,
        to=gcs)
    assert not b.server.uploading and "only 5" in b.texts[0][1]
    ack(upload(b, gcs, ten()[:5]), M.MAV_MISSION_ACCEPTED)


def test_refused_item_gets_its_ack_and_the_mission_stays():
    b, gcs = Bench(check=refuse_item(3)), Peer()
    before, version = _held_two(b, gcs)
    ack(upload(b, gcs, ten()), M.MAV_MISSION_INVALID_PARAM7, to=gcs)
    assert b.server.items == before and b.server.version == version
    assert b.texts[-1] == (M.MAV_SEVERITY_WARNING, "mission item 3: depth beyond 300 m")
    assert b.server.counters["uploads_refused"] == 1


def test_a_broken_check_refuses_with_error():
    def boom(items):
        raise RuntimeError("bug")
    b, gcs = Bench(check=boom), Peer()
    ack(upload(b, gcs, ten()[:2]), M.MAV_MISSION_ERROR)
    assert b.server.items == () and b.server.counters["internal_errors"] == 1


def test_denied_while_the_vehicle_may_not_change_its_mission():
    state = {"ok": True}
    b, gcs = Bench(allow=lambda: (state["ok"], "armed in AUTO")), Peer()
    before, version = _held_two(b, gcs)
    state["ok"] = False
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), M.MAV_MISSION_DENIED)
    assert b.texts[-1] == (M.MAV_SEVERITY_WARNING, "mission change denied: armed in AUTO")
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, 0)), M.MAV_MISSION_DENIED)
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 0, 0)), M.MAV_MISSION_DENIED)
    # allowed at the start, no longer at the end (armed meanwhile)
    state["ok"] = True
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
    state["ok"] = False
    ack(b.to(gcs, item(0)), M.MAV_MISSION_DENIED)
    assert b.server.items == before and b.server.version == version


def test_busy_second_peer_denied_first_goes_on():
    b = Bench()
    a, other = Peer(255, 190, ("10.0.0.2", 14550)), Peer(254, 190, ("10.0.0.3", 14550))
    twin = Peer(255, 190, ("10.0.0.9", 14550))  # a second station with the same ids
    items = ten()[:3]
    request(b.to(a, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    request(b.to(a, items[0]), 1)
    ack(b.to(other, M.MAVLink_mission_count_message(*VEHICLE, 2, 0)), M.MAV_MISSION_DENIED,
        to=other)
    ack(b.to(twin, M.MAVLink_mission_count_message(*VEHICLE, 2, 0)), M.MAV_MISSION_DENIED)
    ack(b.to(other, items[1]), M.MAV_MISSION_DENIED, to=other)
    ack(b.to(other, M.MAVLink_mission_request_list_message(*VEHICLE, 0)), M.MAV_MISSION_DENIED)
    ack(b.to(other, M.MAVLink_mission_clear_all_message(*VEHICLE, 0)), M.MAV_MISSION_DENIED)
    ack(b.to(other, M.MAVLink_mission_write_partial_list_message(*VEHICLE, 0, 0, 0)),
        M.MAV_MISSION_DENIED)
    assert sum("busy" in t for _, t in b.texts) == 1  # said once a second at most
    request(b.to(a, items[1]), 2)
    ack(b.to(a, items[2]), M.MAV_MISSION_ACCEPTED, to=a)
    assert b.server.counters["busy_denied"] == 6  # the download too


def test_same_peer_new_count_restarts():
    b, gcs = Bench(), Peer()
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 5, 0)), 0)
    request(b.to(gcs, item(0)), 1)
    ack(upload(b, gcs, ten()[:2]), M.MAV_MISSION_ACCEPTED)
    assert len(b.server.items) == 2 and b.server.counters["restarts"] == 1


def test_peer_cancels_with_mission_ack():
    b, gcs, other = Bench(), Peer(), Peer(254, 1, ("10.0.0.3", 14550))
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 5, 0)), 0)
    assert b.to(gcs, M.MAVLink_mission_ack_message(
        *VEHICLE, M.MAV_MISSION_OPERATION_CANCELLED, 0)) == []
    assert not b.server.uploading and b.server.counters["uploads_cancelled"] == 1
    ack(upload(b, other, ten()[:1]), M.MAV_MISSION_ACCEPTED)


# --- fence, rally, other types ---------------------------------------------------------------
@pytest.mark.parametrize("mtype", [M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY])
def test_fence_and_rally_honest_answers(mtype):
    b, gcs = Bench(), Peer()
    before, version = _held_two(b, gcs)
    c = only(b.to(gcs, M.MAVLink_mission_request_list_message(*VEHICLE, mtype)), "MISSION_COUNT")
    assert (c.count, c.mission_type) == (0, mtype)
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 0, mtype)), M.MAV_MISSION_ACCEPTED,
        mtype)
    ack(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, mtype)),
        M.MAV_MISSION_UNSUPPORTED, mtype, to=gcs)
    ack(b.to(gcs, M.MAVLink_mission_request_int_message(*VEHICLE, 0, mtype)),
        M.MAV_MISSION_INVALID_SEQUENCE, mtype)
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, mtype)), M.MAV_MISSION_ACCEPTED,
        mtype)
    ack(b.to(gcs, M.MAVLink_mission_write_partial_list_message(*VEHICLE, 0, 0, mtype)),
        M.MAV_MISSION_UNSUPPORTED, mtype)
    assert b.server.items == before and b.server.version == version
    assert not b.server.uploading


def test_unknown_mission_type_unsupported():
    b, gcs = Bench(), Peer()
    for msg in (M.MAVLink_mission_request_list_message(*VEHICLE, 7),
                M.MAVLink_mission_count_message(*VEHICLE, 2, 7),
                M.MAVLink_mission_request_int_message(*VEHICLE, 0, 7),
                M.MAVLink_mission_clear_all_message(*VEHICLE, 7),
                M.MAVLink_mission_count_message(*VEHICLE, 2, M.MAV_MISSION_TYPE_ALL)):
        ack(b.to(gcs, msg), M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
    assert not b.server.uploading


# --- clear, set current ----------------------------------------------------------------------
def test_clear_all_mission_and_all():
    b, gcs = Bench(), Peer()
    _held_two(b, gcs)
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, 0)), M.MAV_MISSION_ACCEPTED,
        to=gcs)
    assert b.server.items == () and b.server.version == 2
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, 0)), M.MAV_MISSION_ACCEPTED)
    assert b.server.version == 2  # nothing changed
    _held_two(b, gcs)
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, M.MAV_MISSION_TYPE_ALL)),
        M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_ALL)
    assert b.server.items == () and b.server.version == 4
    assert only(b.to(gcs, M.MAVLink_mission_request_list_message(*VEHICLE, 0)),
                "MISSION_COUNT").count == 0


def test_set_current_in_and_out_of_range():
    b, gcs = Bench(), Peer()
    cur = only(b.to(gcs, M.MAVLink_mission_set_current_message(*VEHICLE, 0)), "MISSION_CURRENT")
    assert (cur.seq, cur.total, cur.mission_state) == (0, UINT16_MAX, M.MISSION_STATE_NO_MISSION)
    assert "no such item" in b.texts[-1][1]
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    cur = only(b.to(gcs, M.MAVLink_mission_set_current_message(*VEHICLE, 4)), "MISSION_CURRENT")
    assert (cur.seq, cur.total, cur.mission_state) == (4, 10, M.MISSION_STATE_NOT_STARTED)
    assert b.server.current == 4 and b.server.version == 1
    assert [g.current for g in download(b, gcs)] == [0, 0, 0, 0, 1, 0, 0, 0, 0, 0]
    b.clock.advance(5.0)
    n_texts = len(b.texts)
    cur = only(b.to(gcs, M.MAVLink_mission_set_current_message(*VEHICLE, 10)),
               "MISSION_CURRENT")
    assert (cur.seq, cur.total) == (4, 10) and b.server.current == 4
    assert len(b.texts) == n_texts + 1 and "MISSION_SET_CURRENT 10" in b.texts[-1][1]


def test_flight_code_api():
    b, gcs = Bench(), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    s = b.server
    assert s.set_current(7) and s.current == 7
    assert not s.set_current(10) and not s.set_current(-1) and s.current == 7
    m = s.mission_current(M.MISSION_STATE_ACTIVE, 1)
    assert (m.seq, m.total, m.mission_state, m.mission_mode) == (7, 10, M.MISSION_STATE_ACTIVE, 1)
    m = s.mission_current()  # the last state and mode given
    assert (m.mission_state, m.mission_mode) == (M.MISSION_STATE_ACTIVE, 1)
    m.pack(M.MAVLink(None, 1, 1))
    r = s.item_reached(7)
    assert r.get_type() == "MISSION_ITEM_REACHED" and r.seq == 7
    with pytest.raises(ValueError):
        s.item_reached(10)
    with pytest.raises(TypeError):
        s.items[0] = None  # read-only


# --- partial write -----------------------------------------------------------------------
def test_partial_write_accepted():
    b, gcs = Bench(), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    b.server.set_current(6)
    before = b.server.items
    request(b.to(gcs, M.MAVLink_mission_write_partial_list_message(*VEHICLE, 3, 5, 0)), 3)
    request(b.to(gcs, item(3, x=33)), 4)
    request(b.to(gcs, item(4, x=44)), 5)
    ack(b.to(gcs, item(5, x=55)), M.MAV_MISSION_ACCEPTED)
    after = b.server.items
    assert [it.x for it in after[3:6]] == [33, 44, 55]
    assert after[:3] == before[:3] and after[6:] == before[6:]
    assert b.server.version == 2 and b.server.current == 6
    assert len(b.checked[-1]) == 10  # the check saw the whole new mission
    request(b.to(gcs, M.MAVLink_mission_write_partial_list_message(*VEHICLE, 8, -1, 0)), 8)
    request(b.to(gcs, item(8, x=88)), 9)
    ack(b.to(gcs, item(9, x=99)), M.MAV_MISSION_ACCEPTED)
    assert [it.x for it in b.server.items[8:]] == [88, 99]


def test_partial_write_refused():
    b, gcs = Bench(), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    before = b.server.items
    for start, end in ((8, 12), (5, 3), (10, -1), (-2, 3)):
        ack(b.to(gcs, M.MAVLink_mission_write_partial_list_message(*VEHICLE, start, end, 0)),
            M.MAV_MISSION_ERROR)
    b.check = refuse_item(4, M.MAV_MISSION_INVALID_PARAM1, "speed beyond 3 m/s")
    request(b.to(gcs, M.MAVLink_mission_write_partial_list_message(*VEHICLE, 4, 4, 0)), 4)
    ack(b.to(gcs, item(4, x=1)), M.MAV_MISSION_INVALID_PARAM1)
    assert b.server.items == before and b.server.version == 1
    assert b.texts[-1][1] == "mission item 4: speed beyond 3 m/s"


# --- legacy MISSION_ITEM / MISSION_REQUEST -------------------------------------------------------
def _legacy(seq, frame, x, y, z=-12.5):
    return M.MAVLink_mission_item_message(*VEHICLE, seq, frame, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                          0.0, 2.0, 0.0, NAN, x, y, z, 0)


def test_legacy_upload_and_download():
    b, gcs = Bench(), Peer()
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 3, 0)), 0)
    lat, lon = 47.3977418, 8.5455939
    out = b.to(gcs, _legacy(0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, lat, lon))
    request(out, 1, kind="MISSION_REQUEST")  # the peer speaks legacy: so do we
    request(b.to(gcs, _legacy(1, M.MAV_FRAME_LOCAL_NED, 12.25, -3.5)), 2, "MISSION_REQUEST")
    ack(b.to(gcs, _legacy(2, M.MAV_FRAME_MISSION, 7.0, 3.0)), M.MAV_MISSION_ACCEPTED)
    its = b.server.items
    f32 = M.MAVLink(None, 0, 0)  # what float32 made of the coordinates on the wire
    m0 = f32.decode(bytearray(_legacy(0, 3, lat, lon).pack(M.MAVLink(None, 9, 9))))
    assert (its[0].x, its[0].y) == (round(m0.x * 1e7), round(m0.y * 1e7))
    assert abs(its[0].x - 473977418) < 100 and abs(its[0].y - 85455939) < 100
    assert (its[1].x, its[1].y) == (122500, -35000)  # local: metres * 1e4
    assert (its[2].x, its[2].y) == (7, 3)
    legacy = download(b, gcs, legacy=True)
    assert legacy[0].x == pytest.approx(lat, abs=1e-5) and legacy[1].x == 12.25
    assert (legacy[2].x, legacy[2].y) == (7.0, 3.0)
    ints = download(b, gcs)  # and the same mission with MISSION_ITEM_INT
    assert [(g.x, g.y) for g in ints] == [(it.x, it.y) for it in its]


def test_legacy_nan_coordinates_refused():
    b, gcs = Bench(), Peer()
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 2, 0)), 0)
    ack(b.to(gcs, _legacy(0, M.MAV_FRAME_GLOBAL, NAN, 8.5)), M.MAV_MISSION_INVALID_PARAM5_X)
    assert b.server.items == () and b.server.counters["bad_items"] == 1
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
    ack(b.to(gcs, _legacy(0, M.MAV_FRAME_GLOBAL, 47.0, math.inf)),
        M.MAV_MISSION_INVALID_PARAM6_Y)
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
    ack(b.to(gcs, _legacy(0, M.MAV_FRAME_MISSION, 3e9, 0.0)), M.MAV_MISSION_INVALID_PARAM5_X)


# --- NaN and malformed input --------------------------------------------------------------------
def test_nan_params_are_kept_inf_refused():
    b, gcs = Bench(), Peer()
    ack(upload(b, gcs, [item(0, p=(NAN, NAN, NAN, NAN), z=NAN)]), M.MAV_MISSION_ACCEPTED)
    assert all(math.isnan(v) for v in b.server.items[0][5:9])  # "unused": check_mission's
    assert math.isnan(b.server.items[0].z)
    before = b.server.items
    for k, result in enumerate((M.MAV_MISSION_INVALID_PARAM1, M.MAV_MISSION_INVALID_PARAM2,
                                M.MAV_MISSION_INVALID_PARAM3, M.MAV_MISSION_INVALID_PARAM4)):
        p = [0.0] * 4
        p[k] = math.inf if k % 2 else -math.inf
        request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
        ack(b.to(gcs, item(0, p=tuple(p))), result)
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
    ack(b.to(gcs, item(0, z=math.inf)), M.MAV_MISSION_INVALID_PARAM7)
    assert b.server.items == before and b.server.counters["bad_items"] == 5


def _raw(msg, **bad):
    """``msg`` as if decoded from sys 255 comp 190, with fields no decoder makes."""
    m = M.MAVLink(None, 1, 1).decode(bytearray(msg.pack(M.MAVLink(None, 255, 190))))
    for k, v in bad.items():
        setattr(m, k, v)
    return m


def test_malformed_fields_are_answered_or_counted_never_raised():
    b, gcs = Bench(), Peer()
    _held_two(b, gcs)
    s, addr = b.server, gcs.addr
    cases = [
        (M.MAVLink_mission_request_list_message(*VEHICLE, 0), {"mission_type": "x"}, None),
        (M.MAVLink_mission_count_message(*VEHICLE, 3, 0), {"count": -1}, M.MAV_MISSION_ERROR),
        (M.MAVLink_mission_count_message(*VEHICLE, 3, 0), {"count": 2.5}, M.MAV_MISSION_ERROR),
        (M.MAVLink_mission_count_message(*VEHICLE, 3, 0), {"mission_type": 300}, None),
        (M.MAVLink_mission_request_int_message(*VEHICLE, 0, 0), {"seq": None},
         M.MAV_MISSION_INVALID_SEQUENCE),
        (M.MAVLink_mission_request_int_message(*VEHICLE, 0, 0), {"seq": True},
         M.MAV_MISSION_INVALID_SEQUENCE),
        (M.MAVLink_mission_write_partial_list_message(*VEHICLE, 0, 1, 0), {"start_index": "0"},
         M.MAV_MISSION_ERROR),
        (M.MAVLink_mission_clear_all_message(*VEHICLE, 0), {"mission_type": -1}, None),
    ]
    for msg, bad, result in cases:
        assert s.handle(_raw(msg, **bad), addr) is True
        out = b.take(gcs)
        if result is None:
            assert out == [], (msg, bad)
        else:
            ack(out, result)
    assert s.handle(_raw(M.MAVLink_mission_set_current_message(*VEHICLE, 0), seq=1.0),
                    addr) is True
    assert only(b.take(gcs), "MISSION_CURRENT").seq == 0
    # malformed items during an upload: a bad seq is re-requested, a bad field refused
    request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
    s.handle(_raw(item(0), seq="0"), addr)
    request(b.take(gcs), 0)
    for bad, result in (({"frame": 256}, M.MAV_MISSION_UNSUPPORTED_FRAME),
                        ({"command": None}, M.MAV_MISSION_INVALID),
                        ({"param3": "1"}, M.MAV_MISSION_INVALID_PARAM3),
                        ({"param1": 1e39}, M.MAV_MISSION_INVALID_PARAM1),
                        ({"x": 1 << 31}, M.MAV_MISSION_INVALID_PARAM5_X),
                        ({"y": 0.5}, M.MAV_MISSION_INVALID_PARAM6_Y)):
        request(b.to(gcs, M.MAVLink_mission_count_message(*VEHICLE, 1, 0)), 0)
        assert s.handle(_raw(item(0), **bad), addr) is True
        ack(b.take(gcs), result)
    assert len(s.items) == 2
    c = s.counters
    assert c["internal_errors"] == 0 and c["malformed"] >= 5


def test_not_for_us_and_not_mission_messages():
    b, gcs = Bench(), Peer()
    assert b.to(gcs, M.MAVLink_mission_request_list_message(2, 1, 0)) == []
    assert b.to(gcs, M.MAVLink_mission_count_message(1, 5, 3, 0)) == []
    assert b.server.counters["not_for_us"] == 2 and not b.server.uploading
    # broadcast targets are ours
    only(b.to(gcs, M.MAVLink_mission_request_list_message(0, 0, 0)), "MISSION_COUNT")
    assert b.server.handle(gcs.wire(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)),
                           gcs.addr) is False
    assert b.server.handle(object(), gcs.addr) is False


#: any value a field might hold in a message not made by a decoder
_junk = st.one_of(st.integers(-(1 << 40), 1 << 40), st.floats(allow_nan=True), st.none(),
                  st.booleans(), st.text(max_size=3))
_MSGS = [M.MAVLink_mission_request_list_message(*VEHICLE, 0),
         M.MAVLink_mission_count_message(*VEHICLE, 3, 0),
         item(0), item(1), item(2),
         _legacy(0, 3, 47.0, 8.0),
         M.MAVLink_mission_request_int_message(*VEHICLE, 0, 0),
         M.MAVLink_mission_request_message(*VEHICLE, 1, 0),
         M.MAVLink_mission_ack_message(*VEHICLE, 0, 0),
         M.MAVLink_mission_clear_all_message(*VEHICLE, 0),
         M.MAVLink_mission_set_current_message(*VEHICLE, 1),
         M.MAVLink_mission_write_partial_list_message(*VEHICLE, 0, 1, 0)]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(_MSGS) - 1), st.dictionaries(
    st.sampled_from(["seq", "count", "mission_type", "frame", "x", "y", "z", "param1", "type",
                     "start_index", "end_index", "current", "target_system"]), _junk,
    max_size=3), st.floats(0, 2.5)), max_size=30))
def test_fuzz_never_raises_and_answers_are_valid_frames(steps):
    b, gcs = Bench(), Peer()
    for i, bad, dt in steps:
        msg = _raw(_MSGS[i], **{k: v for k, v in bad.items() if hasattr(_MSGS[i], k)})
        assert b.server.handle(msg, gcs.addr) is True
        b.clock.advance(dt)
        b.server.update()
        b.take(gcs)  # every answer packs and decodes
    assert b.server.counters["internal_errors"] == 0
    assert len(b.server.items) <= 100


# --- the store ---------------------------------------------------------------------------
class FullDisk(FileOps):
    def write(self, fd, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_store_failure_error_and_mission_unchanged(tmp_path, caplog):
    path = tmp_path / "mission.json"
    ops = FileOps()
    store = MissionStore(path, ops)
    b, gcs = Bench(store=store), Peer()
    before, version = _held_two(b, gcs)
    on_disk = path.read_bytes()
    store.ops = FullDisk()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ERROR, to=gcs)
    assert b.server.items == before and b.server.version == version
    assert path.read_bytes() == on_disk
    assert b.texts[-1][0] == M.MAV_SEVERITY_ERROR and "not saved" in b.texts[-1][1]
    ack(b.to(gcs, M.MAVLink_mission_clear_all_message(*VEHICLE, 0)), M.MAV_MISSION_ERROR)
    assert b.server.items == before
    store.ops = ops
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    assert len(json.loads(path.read_text())["items"]) == 10


def test_store_keeps_the_mission_across_a_restart(tmp_path):
    path = tmp_path / "mission.json"
    b, gcs = Bench(store=MissionStore(path)), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    b.server.set_current(5)
    b.server.set_resume_pending(True)
    held = b.server.items
    again = Bench(store=MissionStore(path))
    s = again.server
    assert [fields(x) for x in s.items] == [fields(x) for x in held]
    assert (s.current, s.resume_pending, s.version) == (5, True, 0)
    # a mission the check now refuses is not held at start-up (the file stays)
    refused = Bench(store=MissionStore(path), check=refuse_item(2))
    assert refused.server.items == () and path.exists()
    # too long for this server: not held either
    assert Bench(store=MissionStore(path), max_items=9).server.items == ()
    # a new upload starts over: current 0, no resume pending
    ack(upload(again, gcs, ten()[:3]), M.MAV_MISSION_ACCEPTED)
    got = MissionStore(path).load()
    assert got is not None and len(got.items) == 3 and got.current == 0
    assert got.resume_pending is False


class CountingStore:
    """A store by composition: counts its saves, fails them when ``ok`` is False."""

    path = "counting-store"

    def __init__(self) -> None:
        self.saves: list[tuple[int, int, bool]] = []
        self.ok = True

    def load(self):
        return None

    def save(self, items, current, resume_pending) -> bool:
        self.saves.append((len(items), current, resume_pending))
        return self.ok


def test_a_flood_of_set_current_is_not_a_flood_of_writes():
    store = CountingStore()
    b, gcs = Bench(store=store), Peer()
    ack(upload(b, gcs, ten()), M.MAV_MISSION_ACCEPTED)
    assert store.saves == [(10, 0, False)]
    for i in range(50):
        b.clock.advance(0.01)
        only(b.to(gcs, M.MAVLink_mission_set_current_message(*VEHICLE, 1 + i % 2)),
             "MISSION_CURRENT")
        b.server.update()
    assert len(store.saves) == 1 + 1  # the first change at once, the rest waits
    b.clock.advance(1.0)
    b.server.update()
    assert store.saves[-1] == (10, b.server.current, False) and len(store.saves) == 3
    b.clock.advance(5.0)
    b.server.update()
    assert len(store.saves) == 3  # nothing new to store


def test_with_the_flight_code_check():
    from autopilot import mission
    b, gcs = Bench(check=mission.check_mission), Peer()
    home = item(0, frame=M.MAV_FRAME_GLOBAL_INT, p=(0.0, 0.0, 0.0, NAN), z=0.0)
    legs = [item(i, p=(0.0, 0.0, 0.0, NAN), z=-10.0) for i in (1, 2)]
    ack(upload(b, gcs, [home, *legs]), M.MAV_MISSION_ACCEPTED)
    deep = item(2, p=(0.0, 0.0, 0.0, NAN), z=-5000.0)
    ack(upload(b, gcs, [home, legs[0], deep]), M.MAV_MISSION_INVALID_PARAM7)
    assert b.texts[-1][1].startswith("mission item 2: altitude z = -5000")
    assert len(b.server.items) == 3 and b.server.items[2].z == -10.0
