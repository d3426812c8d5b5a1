"""The forward-looking sonar's link (issue 27 item 3): DISTANCE_SENSOR id 6, orientation 0
(MAV_SENSOR_ROTATION_NONE), its cone's width in ``vertical_fov``; the collector keeps it apart
(RangeInput.fwd_r, fwd_age); the navigation port counts and drops a spoofed or malformed one;
and the SIL carries it: a lockstep ``auv-sil --range-forward`` run over the ``step`` seabed is
the in-process run bit for bit, every forward reading the plant sent taken by the autopilot."""

from __future__ import annotations

import json
import math
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot import ranges
from autopilot.record import LOG_COLUMNS, read_log_csv
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.closed_loop import run
from sim_plant.link import link_scenario
from sim_plant.run_spec import spec_from_scenario
from sim_plant.scenario import Scenario
from tests.support.sil_util import CASE_I, PY

H = 0.005
W = math.radians(3.0)


def test_encode_decode_round_trip_orientation_0() -> None:
    lr = ranges.encode(ranges.FORWARD_ID, 1.234, 12.345, 0.5, 30.0, 0.1)
    assert (lr.ident, lr.orientation) == (6, ranges.ORIENT_FORWARD) == (6, 0)
    assert (lr.min_distance, lr.max_distance, lr.current_distance) == (50, 3000, 1234)
    assert (lr.time_boot_ms, lr.covariance, lr.signal_quality) == (1234, 100, 100)
    ident, r, age = ranges.decode(lr, 1.5)
    assert (ident, r) == (6, 12.34) and age == pytest.approx(0.266)
    # no return: max + 1 cm, quality 1 -> range 0
    lr0 = ranges.encode(6, 1.0, None, 0.5, 30.0)
    assert lr0.signal_quality == ranges.QUALITY_INVALID
    assert ranges.decode(lr0, 1.0) == (6, 0.0, 0.0)
    # beyond its own max (a spoofed distance) is "no return", never a range
    assert ranges.decode(lr._replace(current_distance=3500), 1.234)[1] == 0.0
    assert ranges.beam_orientation(6) == 0 and ranges.beam_orientation(0) == 25


@pytest.mark.parametrize("change", [
    {"orientation": ranges.ORIENT_DOWN},  # a forward reading of another orientation
    {"orientation": ranges.ORIENT_CUSTOM},
    {"ident": 0},  # an orientation-0 reading of another id
    {"ident": ranges.DVL_ALTITUDE_ID},
    {"ident": 3},
    {"ident": 7},  # out of the ids
    {"ident": -1},
    {"current_distance": math.nan},  # malformed fields
    {"time_boot_ms": math.inf},
    {"min_distance": "x"},
])
def test_a_spoofed_or_malformed_forward_reading_is_not_decoded(change: dict) -> None:
    lr = ranges.encode(6, 1.0, 10.0, 0.5, 30.0)._asdict()
    lr.update(change)
    assert ranges.decode(SimpleNamespace(**lr), 1.0) is None


def test_the_collector_keeps_the_forward_reading_apart() -> None:
    col = ranges.RangeCollector()
    assert col.take() is None
    col.add(6, 12.0, 0.1)  # a tick with only the forward reading
    r, age, fr, fa = col.take()
    assert all(v != v for v in r) and age == (0.0,) * 5 and (fr, fa) == (12.0, 0.1)
    col.add(0, 5.0, 0.0)
    col.add(6, 11.0, 0.2)
    col.add(6, 10.5, 0.0)  # the newest wins, the older counted
    r, age, fr, fa = col.take()
    assert r[0] == 5.0 and (fr, fa) == (10.5, 0.0) and col.superseded == 1
    col.add(1, 5.5, 0.0)
    r, _, fr, fa = col.take()
    assert r[1] == 5.5 and fr != fr and fa == 0.0 and col.forward == 2


def test_the_message_carries_the_cone_width_in_vertical_fov() -> None:
    mav = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    lr = ranges.encode(6, 2.0, 17.5, 0.5, 30.0, 0.1)
    msg = ranges.set_forward_fov(codec.distance_sensor_message(lr), W)
    got = mav.parse_char(msg.pack(mav))
    assert (got.id, got.orientation, got.current_distance) == (6, 0, 1750)
    assert got.vertical_fov == pytest.approx(2 * W, rel=1e-6)
    assert got.horizontal_fov == pytest.approx(2 * W, rel=1e-6)
    assert ranges.decode(got, 2.0) == (6, 17.5, 0.0)
    bare = SimpleNamespace(id=6)  # a message without the extension fields: left as it is
    assert ranges.set_forward_fov(bare, W) is bare and not hasattr(bare, "vertical_fov")


# ---- the navigation port -------------------------------------------------------------------------

class _Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def _pair(mav, k: int, x: float) -> bytes:
    tu = codec.time_usec_of(k, H)
    out = b""
    for m in (codec.fin_status_message(tu, 0.0),
              codec.odometry_message(tu, x, 15.0, 0.0, 1.25, 0.0, 0.0)):
        out += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return out


def test_the_port_takes_a_forward_reading_and_drops_spoofed_ones() -> None:
    """A good forward reading reaches the collector's fwd_r (counted ``forward_used``); one of
    another orientation, an orientation-0 reading of another id, an id beyond 6 and one with
    min > max are counted by kind and dropped, as bad input, without a crash."""
    from autopilot.runtime.nav_port import NavPort
    from autopilot.runtime.tlog import Tlog
    from autopilot.runtime.udp import UdpEndpoint

    clock = _Clock()
    ep = UdpEndpoint("127.0.0.1", 0, codec.AUTOPILOT_SYSID, codec.AUTOPILOT_COMPID, Tlog(None),
                     lambda: 0)
    col = ranges.RangeCollector()
    taken: list = []
    port = NavPort(ep, lockstep=True, h=H, clock=clock,
                   on_sample=lambda s: taken.append(port.take_ranges(s.time_usec * 1e-6, col)),
                   on_invalid=lambda tu, a: None, on_repeat=lambda tu, a: None,
                   warn=lambda k, t: None)
    plant = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
    addr = ("127.0.0.1", 40016)

    def ds(k: int, r: float, **change) -> bytes:
        lr = ranges.encode(6, k * H, r, 0.5, 30.0)._replace(**change)
        b = ranges.set_forward_fov(codec.distance_sensor_message(lr), W).pack(plant)
        plant.seq = (plant.seq + 1) % 256
        return b

    try:
        clock.t += H
        port.datagram(_pair(plant, 0, -4.0), addr)
        clock.t += H
        port.datagram(ds(1, 12.0) + ds(1, 9.0, orientation=ranges.ORIENT_DOWN)
                      + ds(1, 9.0, ident=0) + ds(1, 9.0, ident=5) + ds(1, 9.0, ident=7)
                      + ds(1, 9.0, min_distance=4000) + _pair(plant, 1, -4.0), addr)
        r, age, fr, fa = taken[-1]
        assert (fr, fa) == (12.0, 0.0) and all(v != v for v in r)
        rc = port.stats()["ranges"]
        assert (rc["received"], rc["used"], rc["forward_used"]) == (6, 1, 1), rc
        assert (rc["bad_orientation"], rc["bad_beam"], rc["invalid"]) == (3, 1, 1), rc
        assert port.stats()["bad_total"] >= 5  # each one bad input too
    finally:
        ep.close()


# ---- the SIL ------------------------------------------------------------------------------------

DUR = 4.0
SC = dict(controller="saturated", initial=(15.0, 23.0, 0.0), duration_s=DUR, seabed="step",
          altitude_m=2.0, ranges={"noise": 0.1, "forward": True})


def test_the_sil_carries_the_forward_readings(tmp_path) -> None:
    """auv-sil --range-forward in lockstep: the merged log is the in-process run's bit for bit;
    the plant sent 5 Hz of forward readings and the autopilot took every one into RangeInput
    (``forward_used``), none refused."""
    out = tmp_path / "sil"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I[:1], "--initial=15,23,0",
                        "--seabed=step", "--altitude=2", "--range-noise=0.1", "--range-forward",
                        f"--duration={DUR:g}", "--no-plots", f"--out={out}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    ref = run(link_scenario(spec_from_scenario(Scenario(**SC))))
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG_COLUMNS
    assert np.array_equal(data, ref.data, equal_nan=True)
    ap = json.loads((out / "autopilot" / "summary.json").read_text())
    pl = json.loads((out / "plant" / "plant_summary.json").read_text())
    rr = ap["link"]["plant"]["ranges"]
    n_fwd = int(DUR * 5)
    assert pl["link"]["distance_sensor_sent"] == int(DUR * 10) + 5 * int(DUR * 5) + n_fwd
    assert rr["received"] == rr["used"] == pl["link"]["distance_sensor_sent"], rr
    assert rr["forward_used"] == n_fwd, rr
    assert all(rr[k] == 0 for k in ("bad_beam", "bad_orientation", "invalid", "foreign",
                                    "flood", "orphan", "with_sample_not_flown")), rr
