"""Time jumps on the plant link (issue 10 item 4): an event and a stated resynchronisation.

Before: time had to be strictly increasing, so one sample stamped 1 h ahead made every later
genuine sample "a step back" and blinded the autopilot for the rest of the run, with no event.
Now (autopilot/runtime/nav_port.py, docs/failsafes.md "Clocks"): a sample more than
TIME_JUMP_S ahead of the timeline (beyond the time elapsed on the autopilot's own clock) or
behind it is a candidate; a lone one is dropped (counted) and the genuine timeline goes on; one
confirmed by TIME_RESYNC_N consecutive consistent samples becomes the new time base, and in
lockstep the control time goes on by one period (t = k h stays continuous, dt = h)."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS, read_log_csv
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.nav_port import TIME_JUMP_S, TIME_RESYNC_N
from tests.support.sil_util import Peer, autopilot_argv, wait_file

M = codec.mavlink
H = 1.0 / 200.0
HOUR_US = 3_600_000_000
C = {c: i for i, c in enumerate(LOG_COLUMNS)}



def send(peer: Peer, addr, tu: int) -> None:
    k = tu / (H * 1e6)
    out = b""
    for m in (codec.fin_status_message(tu, 0.0),
              codec.odometry_message(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0)):
        out += m.pack(peer.mav)
        peer.mav.seq = (peer.mav.seq + 1) % 256
    peer.raw(out, addr)


def answer(peer: Peer, tu: int, timeout: float = 1.0):
    m, _ = peer.wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu,
                         timeout)
    return m


def lockstep_send(peer: Peer, addr, tu: int) -> bool:
    """As auv-plant in lockstep: send, and re-send once if no answer came within 0.3 s."""
    send(peer, addr, tu)
    if answer(peer, tu, 0.3) is not None:
        return True
    send(peer, addr, tu)
    return answer(peer, tu, 1.0) is not None


def start(tmp_path, procs):
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--timeout=30"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    return out, ap, addr, Peer()


def finish(ap, out, plant):
    os.killpg(ap.pid, signal.SIGTERM)
    ap.wait(10)
    plant.close()
    s = json.loads((out / "summary.json").read_text())
    _, rows = read_log_csv(out / "log.csv")
    return s, rows


def test_one_sample_an_hour_ahead_is_dropped_and_the_timeline_goes_on(tmp_path, procs):
    out, ap, addr, plant = start(tmp_path, procs)
    for k in range(100):
        assert lockstep_send(plant, addr, codec.time_usec_of(k, H)), k
    send(plant, addr, codec.time_usec_of(99, H) + HOUR_US)  # the outlier
    assert answer(plant, codec.time_usec_of(99, H) + HOUR_US, 0.3) is None
    missed = [k for k in range(100, 200) if not lockstep_send(plant, addr, codec.time_usec_of(k, H))]
    s, rows = finish(ap, out, plant)
    assert missed == [], f"genuine samples refused after the outlier: {missed[:5]}..."
    assert s["steps"] == 200
    tj = s["link"]["plant"]["time_jumps"]
    assert tj["detected"] == 1 and tj["outliers_dropped"] == 1 and tj["resyncs"] == 0, tj
    assert any("time jump" in e["text"] and "+3600" in e["text"] for e in s["events"])
    assert np.allclose(np.diff(rows[:, C["t"]]), H)


def test_a_confirmed_jump_becomes_the_new_time_base(tmp_path, procs):
    """The plant's clock jumps 1 h ahead and stays there: after TIME_RESYNC_N consistent
    samples it is the new time base; the control time goes on by one period."""
    out, ap, addr, plant = start(tmp_path, procs)
    for k in range(100):
        assert lockstep_send(plant, addr, codec.time_usec_of(k, H))
    for k in range(100, 200):
        assert lockstep_send(plant, addr, codec.time_usec_of(k, H) + HOUR_US), k
    s, rows = finish(ap, out, plant)
    tj = s["link"]["plant"]["time_jumps"]
    assert tj["detected"] == 1 and tj["resyncs"] == 1, tj
    assert s["steps"] == 200 - (TIME_RESYNC_N - 1)  # the unconfirmed candidates not flown
    t = rows[:, C["t"]]
    assert np.allclose(np.diff(t), H) and t[-1] == pytest.approx((len(t) - 1) * H)
    texts = [e["text"] for e in s["events"]]
    assert any("time base resynchronised" in x for x in texts), texts
    # no failsafe from the jump: the supervisor's clock stayed continuous
    assert not [e for e in s["failsafe"]["events"] if "SENSOR" in e], s["failsafe"]["events"]


def test_a_clock_stepping_back_is_an_event_and_resynchronised(tmp_path, procs):
    out, ap, addr, plant = start(tmp_path, procs)
    for k in range(1000, 1100):
        assert lockstep_send(plant, addr, codec.time_usec_of(k, H))
    for k in range(100, 200):  # the navigation clock went back by 4.995 s
        assert lockstep_send(plant, addr, codec.time_usec_of(k, H)), k
    s, rows = finish(ap, out, plant)
    tj = s["link"]["plant"]["time_jumps"]
    assert tj["detected"] == 1 and tj["resyncs"] == 1, tj
    assert s["steps"] == 200 - (TIME_RESYNC_N - 1)
    assert np.allclose(np.diff(rows[:, C["t"]]), H)
    assert any("time jump" in e["text"] and "-4.995" in e["text"] for e in s["events"])


def test_bounds_are_stated() -> None:
    assert TIME_JUMP_S == 1.0 and TIME_RESYNC_N == 5
