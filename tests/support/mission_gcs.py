"""A ground station for the mission tests (issue 25): a UDP socket speaking MAVLink 2 as
QGroundControl or MAVProxy do, and the mission upload and download a station runs
(tests/runtime/test_gcs_mission.py, tests/sil_can/test_mission_upload_flown.py)."""

from __future__ import annotations

import socket
import time

from autopilot.mission import MissionItem
from autopilot.runtime.mavlink_codec import AUTOPILOT_COMPID, AUTOPILOT_SYSID, mavlink

M = mavlink
GCS_SYS, GCS_COMP = 255, 190
MISSION = M.MAV_MISSION_TYPE_MISSION


# --- a ground station: a UDP socket speaking MAVLink 2 ---------------------------------------
class Gcs:
    """A pymavlink ground station (system 255, component 190) on loopback."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.mav = M.MAVLink(None, GCS_SYS, GCS_COMP)
        self.mav.robust_parsing = True
        self.poll = None  # in process: the port's poll/tick, run while waiting
        self.buf: list = []  # read, not yet looked at

    def tx(self, *msgs) -> None:
        for m in msgs:
            self.sock.sendto(m.pack(self.mav), self.dest)
            self.mav.seq = (self.mav.seq + 1) % 256

    def _read(self) -> None:
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return
            self.buf.extend(m for m in self.mav.parse_buffer(data) or ()
                            if m.get_type() != "BAD_DATA")

    def drain(self) -> None:
        """Forget what came so far (it is not the answer to what is sent next)."""
        if self.poll is not None:
            self.poll()
        self._read()
        self.buf.clear()

    def until(self, pred, timeout: float = 3.0, seen: list | None = None):
        """The first message for which ``pred`` holds within ``timeout`` [s] (None); every
        message read meanwhile goes into ``seen`` (those after it stay for the next call)."""
        end = time.monotonic() + timeout
        while True:
            if self.poll is not None:
                self.poll()
            self._read()
            while self.buf:
                m = self.buf.pop(0)
                if seen is not None:
                    seen.append(m)
                if pred(m):
                    return m
            if time.monotonic() > end:
                return None
            time.sleep(0.002)

    def ask(self, msg, want: str, cond=None, timeout: float = 3.0, seen=None):
        self.drain()
        self.tx(msg)
        return self.until(lambda m: m.get_type() == want and (cond is None or cond(m)),
                          timeout, seen)

    def collect(self, seconds: float) -> list:
        out: list = []
        self.until(lambda m: False, seconds, out)
        return out

    def close(self) -> None:
        self.sock.close()


def item_msg(it: MissionItem):
    return M.MAVLink_mission_item_int_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID, *it)


def upload(gcs: Gcs, items, answer=None, count: int | None = None, timeout: float = 10.0):
    """Upload ``items`` as a GCS does: MISSION_COUNT, then each MISSION_REQUEST(_INT) answered
    by ``answer(seq)`` (a list of messages; default the item as MISSION_ITEM_INT; [] answers
    nothing). Returns (the vehicle's MISSION_ACK or None, every message seen, the seqs
    requested)."""
    answer = answer or (lambda seq: [item_msg(items[seq])])
    seen: list = []
    requested: list[int] = []
    gcs.drain()
    gcs.tx(M.MAVLink_mission_count_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                           len(items) if count is None else count, MISSION))
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.until(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST",
                                                 "MISSION_ACK"), end - time.monotonic(), seen)
        if m is None or m.get_type() == "MISSION_ACK":
            return m, seen, requested
        assert (m.target_system, m.target_component, m.mission_type) == (GCS_SYS, GCS_COMP,
                                                                        MISSION)
        requested.append(m.seq)
        gcs.tx(*answer(m.seq))
    return None, seen, requested


def download(gcs: Gcs, mtype: int = MISSION) -> tuple[int, list[MissionItem]]:
    """A download as QGroundControl does it: REQUEST_LIST, each REQUEST_INT, the final ACK.
    Returns (MISSION_COUNT's count, the items)."""
    c = gcs.ask(M.MAVLink_mission_request_list_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                                       mtype), "MISSION_COUNT",
                cond=lambda m: m.mission_type == mtype)
    assert c is not None, f"no MISSION_COUNT for mission type {mtype}"
    assert (c.target_system, c.target_component) == (GCS_SYS, GCS_COMP)
    items = []
    for seq in range(c.count):
        it = gcs.ask(M.MAVLink_mission_request_int_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                                           seq, mtype), "MISSION_ITEM_INT",
                     cond=lambda m, s=seq: m.seq == s)
        assert it is not None, f"no MISSION_ITEM_INT {seq}"
        items.append(MissionItem(it.seq, it.frame, it.command, it.current, it.autocontinue,
                                 it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                 it.mission_type))
    gcs.tx(M.MAVLink_mission_ack_message(AUTOPILOT_SYSID, AUTOPILOT_COMPID,
                                         M.MAV_MISSION_ACCEPTED, mtype))
    return c.count, items


def listen_until_done(gcs: Gcs, proc, timeout: float = 120.0, seen: list | None = None) -> None:
    """Keep ``gcs`` alive (a GCS heartbeat every 0.5 s, its messages read into ``seen``) until
    ``proc`` (the SIL's plant) ends or ``timeout`` [s] of wall time passes."""
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    t0 = time.monotonic()
    while proc.poll() is None and time.monotonic() - t0 < timeout:
        gcs.tx(hb)
        gcs.until(lambda m: False, 0.5, seen)
