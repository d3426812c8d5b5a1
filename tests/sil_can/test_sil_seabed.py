"""Bottom following in the SIL: ``auv-plant`` sends the range readings as DISTANCE_SENSOR,
``auv-autopilot`` flies them; in lockstep the merged log is the in-process run's, bit for bit,
and two runs are byte-identical; bad DISTANCE_SENSOR input (unknown beam, wrong orientation or
quaternion, invalid distances, foreign ids or address, a flood) is counted by kind and dropped
without changing a command; a contact with the seabed ends the run as a collision."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS, read_log_csv
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.cli import spec_from_scenario
from sim_plant.closed_loop import run
from sim_plant.link import link_scenario
from sim_plant.scenario import Scenario
from tests.support.sil_util import CASE_I, PY, Procs, wait_file

DUR = 20.0
BF = ["--seabed=paper", "--altitude=5", "--range-noise=0.1"]
SIL = [PY, "-m", "sim_plant.processes.sil", *CASE_I, *BF, f"--duration={DUR:g}"]


def _ref(**kw) -> object:
    """The in-process run through the link's encoding (what the lockstep SIL must equal)."""
    sc = Scenario(controller="saturated", initial=(-4.0, 15.0, 0.0), **kw)
    return run(link_scenario(spec_from_scenario(sc)))


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("silsb")
    outs = []
    for i, extra in enumerate(([], ["--no-plots"])):
        out = d / f"run{i}"
        # one tlog epoch for both runs (the default is each run's start time)
        r = subprocess.run([*SIL, f"--out={out}", "--tlog-epoch=1767225600", *extra],
                           capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, r.stderr
        outs.append((out, r.stdout))
    return outs


def test_sil_with_a_seabed_equals_the_in_process_run(two_runs):
    out, stdout = two_runs[0]
    ref = _ref(duration_s=DUR, seabed="paper", altitude_m=5.0, ranges={"noise": 0.1})
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG_COLUMNS
    assert data.shape == ref.data.shape == (int(DUR * 200), len(LOG_COLUMNS))
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    # bottom following really ran: the mode, the estimate, the truth
    assert np.isfinite(data[:, c["bf_mode"]]).all()
    assert np.isfinite(data[-100:, c["alt_hat"]]).all()
    assert np.isfinite(data[:, c["b_true"]]).all() and np.isfinite(data[:, c["alt_true"]]).all()
    assert np.array_equal(data, ref.data, equal_nan=True)  # bit for bit
    s = json.loads((out / "summary.json").read_text())
    for k in ("altitude_error_rms_m", "altitude_error_max_m", "min_altitude_m", "collisions",
              "mode_time_s", "outliers_rejected", "readings_accepted", "approach_end_s"):
        assert s[k] == ref.summary[k], k
    assert s["altitude_basis"] == "true" and s["collisions"] == 0
    assert s["readings_accepted"] > 0 and s["bad_input"]["total"] == 0
    # the autopilot received every DISTANCE_SENSOR the plant sent, and used them
    pl = json.loads((out / "plant" / "plant_summary.json").read_text())
    ap = json.loads((out / "autopilot" / "summary.json").read_text())
    rr = ap["link"]["plant"]["ranges"]
    sent = pl["link"]["distance_sensor_sent"]
    # altimeter 10 Hz; 4 DVL beams and the DVL's altitude (its shortest beam) at 5 Hz
    assert sent == int(DUR * 10) + 5 * int(DUR * 5)
    assert rr["received"] == rr["used"] == sent, rr
    assert all(rr[k] == 0 for k in ("bad_beam", "bad_orientation", "invalid", "foreign",
                                    "flood", "orphan", "with_sample_not_flown")), rr
    # the autopilot's own summary: the bottom figures on its estimate
    assert ap["altitude_basis"] == "estimated" and ap["readings_accepted"] == s["readings_accepted"]
    assert ap["scenario"]["altitude_m"] == 5.0
    # plant.csv carries the true seabed; the text summary prints the bottom line; the plot
    assert (out / "plant" / "plant.csv").read_text().splitlines()[0].endswith(",seabed")
    assert "bottom (true altitude, set-point 5 m)" in stdout and "collisions 0" in stdout
    assert f"{sent} DISTANCE_SENSOR sent by the plant" in stdout
    assert (out / "seabed.png").stat().st_size > 1000


def test_two_lockstep_runs_with_a_seabed_are_byte_identical(two_runs):
    (a, _), (b, _) = two_runs
    for f in ("log.csv", "autopilot/log.csv", "plant/plant.csv", "autopilot/autopilot.tlog",
              "plant/plant.tlog"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_the_tlog_has_the_distance_sensors_before_each_sample(two_runs):
    """The plant's datagrams: DISTANCE_SENSOR frames (altimeter down with a zero quaternion,
    the DVL beams custom with their direction) before ACTUATOR_OUTPUT_STATUS + ODOMETRY."""
    from pymavlink import mavutil

    out, _ = two_runs[0]
    conn = mavutil.mavlink_connection(str(out / "plant" / "plant.tlog"))
    seen, order = {}, []
    while (m := conn.recv_match()) is not None:
        t = m.get_type()
        order.append(t)
        if t == "DISTANCE_SENSOR" and m.id not in seen:
            seen[m.id] = m
    assert sorted(seen) == [0, 1, 2, 3, 4, 5]
    for i in (0, 5):  # the altimeter, the DVL's altitude: down, no quaternion
        assert seen[i].orientation == M.MAV_SENSOR_ROTATION_PITCH_270
        assert list(seen[i].quaternion) == [0.0, 0.0, 0.0, 0.0]
    tilt = math.radians(30.0)
    for j, az in zip((1, 2, 3, 4), (0.0, 90.0, 180.0, 270.0), strict=True):
        assert seen[j].orientation == M.MAV_SENSOR_ROTATION_CUSTOM
        d = codec.quaternion_forward(seen[j].quaternion)
        a = math.radians(az)
        want = (math.sin(tilt) * math.cos(a), math.sin(tilt) * math.sin(a), math.cos(tilt))
        assert max(abs(u - v) for u, v in zip(d, want, strict=True)) < 1e-6
        assert abs(seen[j].horizontal_fov - math.radians(3.0)) < 1e-6
    # the first datagram: every beam measures at t = 0, then the sample
    i = order.index("ODOMETRY")
    assert order[:i] == ["HEARTBEAT"] + ["DISTANCE_SENSOR"] * 6 + ["ACTUATOR_OUTPUT_STATUS"]


# --- bad DISTANCE_SENSOR input between a real plant and a real autopilot ----------------------
_DS = M.MAVLINK_MSG_ID_DISTANCE_SENSOR


def _frames(data: bytes):
    i, n = 0, len(data)
    while i < n and data[i] == 0xFD:
        ln = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        yield data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16), data[i:i + ln]
        i += ln


def _ds(mav, ident: int, orient: int, q=(0.0, 0.0, 0.0, 0.0), mn: int = 10, mx: int = 5000):
    b = M.MAVLink_distance_sensor_message(1000, mn, mx, 700, 1, ident, orient, 255, 0.05, 0.05,
                                          list(q), 100).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return b


class Proxy:
    """Between auv-plant and auv-autopilot: forwards every datagram; with ``inject`` prepends
    bad DISTANCE_SENSOR frames to each datagram that carries readings and, every ``every``
    such datagram, sends a flood datagram (no sample) and foreign ones. Counts what it sent."""

    def __init__(self, ap_port: int, inject: bool, every: int = 10) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.ap = ("127.0.0.1", ap_port)
        self.plant = None
        self.inject, self.every = inject, every
        self.mav = M.MAVLink(None, codec.PLANT_SYSID, codec.PLANT_COMPID)
        self.foreign_mav = M.MAVLink(None, 7, codec.PLANT_COMPID)
        self.other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the plant's ids
        self.other.bind(("127.0.0.1", 0))
        self.sent = dict.fromkeys(("with_readings", "bad_beam", "bad_orientation", "invalid",
                                   "flood", "flood_datagrams", "foreign"), 0)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _bad(self) -> bytes:
        mav, s = self.mav, self.sent
        fore = codec.beam_quaternion(math.radians(30.0), 0.0)
        out = [_ds(mav, 9, 25),  # unknown beam
               _ds(mav, 0, 100, fore),  # the altimeter, custom
               _ds(mav, 1, 25),  # a DVL beam, "down"
               _ds(mav, 2, 100, fore),  # the starboard beam with the fore beam's direction
               _ds(mav, 0, 25, mn=500, mx=100)]  # min > max
        s["bad_beam"] += 1
        s["bad_orientation"] += 3
        s["invalid"] += 1
        return b"".join(out)

    def _extras(self) -> None:
        s = self.sent
        flood = b"".join(_ds(self.mav, 0, 25) for _ in range(30))
        self.sock.sendto(flood, self.ap)  # no sample after them: a flood, then orphans
        s["flood"] += 30
        s["flood_datagrams"] += 1
        self.sock.sendto(_ds(self.foreign_mav, 0, 25), self.ap)  # foreign ids
        self.other.sendto(_ds(self.mav, 0, 25), self.ap)  # the plant's ids, another address
        s["foreign"] += 2

    def _run(self) -> None:
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            if addr == self.ap:
                if self.plant is not None:
                    self.sock.sendto(data, self.plant)
                continue
            self.plant = addr
            has = any(mid == _DS for mid, _ in _frames(data))
            if self.inject and has:
                self.sent["with_readings"] += 1
                data = self._bad() + data
            self.sock.sendto(data, self.ap)
            if self.inject and has and self.sent["with_readings"] % self.every == 0:
                self._extras()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)
        self.sock.close()
        self.other.close()


def _fly_through_proxy(tmp: Path, scen: Path, inject: bool) -> tuple[Path, dict]:
    procs = Procs()
    proxy = None
    try:
        ap = procs.start([PY, "-m", "autopilot.runtime.main", f"--scenario={scen}",
                          "--clock=lockstep", "--plant-port=0", "--gcs-port=0", "--arm",
                          f"--ready-file={tmp / 'ready.json'}", f"--out={tmp / 'autopilot'}"])
        ports = wait_file(tmp / "ready.json", 60, ap)
        proxy = Proxy(ports["plant_port"], inject)
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", f"--scenario={scen}",
                          "--clock=lockstep", f"--autopilot=127.0.0.1:{proxy.port}",
                          f"--out={tmp / 'plant'}"])
        assert pl.wait(120) == 0, pl.communicate()
        assert ap.wait(30) == 0, ap.communicate()
        return tmp / "autopilot", dict(proxy.sent)
    finally:
        if proxy is not None:
            proxy.close()
        procs.close()


def test_bad_distance_sensors_are_counted_and_dropped(tmp_path):
    scen = Scenario(controller="saturated", initial=(-4.0, 15.0, 0.0), duration_s=5.0,
                    seabed="paper", altitude_m=5.0, ranges={"noise": 0.1}).save(
                        tmp_path / "scenario.toml")
    (tmp_path / "clean").mkdir()
    (tmp_path / "bad").mkdir()
    clean, _ = _fly_through_proxy(tmp_path / "clean", scen, inject=False)
    bad, sent = _fly_through_proxy(tmp_path / "bad", scen, inject=True)
    assert sent["with_readings"] == 50 and sent["flood_datagrams"] == 5, sent  # 10 Hz, 5 s
    # not one command changed: the autopilot's log (every command, every term) is the same
    assert (bad / "log.csv").read_bytes() == (clean / "log.csv").read_bytes()
    rc = json.loads((clean / "summary.json").read_text())["link"]["plant"]
    rb = json.loads((bad / "summary.json").read_text())["link"]["plant"]
    c, b = rc["ranges"], rb["ranges"]
    assert c["used"] == b["used"] > 0 and c["used"] == c["received"]
    assert b["bad_beam"] == sent["bad_beam"] and b["invalid"] == sent["invalid"], b
    assert b["bad_orientation"] == sent["bad_orientation"], b
    n_fl = sent["flood_datagrams"]
    assert b["flood"] == 10 * n_fl and b["orphan"] == 20 * n_fl, b  # MAX_RANGES = 20 kept
    assert b["foreign"] == sent["foreign"] and rb["foreign"] >= sent["foreign"], b
    assert b["with_sample_not_flown"] == 0 and b["superseded"] == 0
    # and as bad input of the plant port (invalid: beam, orientation, distances, flood;
    # unexpected: foreign, orphans (one per datagram))
    assert rb["bad"]["invalid"] == (sent["bad_beam"] + sent["bad_orientation"] + sent["invalid"]
                                    + 10 * n_fl), rb["bad"]
    assert rb["bad"]["unexpected"] == sent["foreign"] + n_fl, rb["bad"]
    assert rc["bad_total"] == 0


# --- collisions -------------------------------------------------------------------------------
def test_a_contact_with_the_seabed_ends_the_run_as_a_collision(tmp_path):
    """The paper's path (known, no bottom following) runs into a 45 deg slope rising to 17 m:
    the plant ends the run at the contact, both children exit 0, the SIL reports one collision,
    and the merged log is still the in-process run's."""
    out = tmp_path / "c"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--seabed=slope45", "--duration=40",
                        "--no-plots", "--quiet", f"--out={out}"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["collisions"] == 1 and 30.0 < s["collision_t_s"] < 33.0, s["collision_t_s"]
    assert s["bottom_events"][-1].startswith("COLLISION at t=")
    assert "collisions 1 at" in r.stdout
    pl = json.loads((out / "plant" / "plant_summary.json").read_text())
    assert pl["collisions"] == 1 and pl["collision"]["t_s"] == s["collision_t_s"]
    assert pl["exit_reason"].startswith("collision with the seabed")
    assert pl["collision"]["z_m"] + 0.095 >= pl["collision"]["seabed_m"]
    ref = _ref(duration_s=40.0, seabed="slope45")
    assert ref.summary["collisions"] == 1
    _, data = read_log_csv(out / "log.csv")
    assert np.array_equal(data, ref.data, equal_nan=True)
    assert ref.summary["bottom_events"] == s["bottom_events"]
