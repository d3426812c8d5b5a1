"""One clock for every supervisor timeout (issue 10 item 4), real time.

In real time the supervisor's clock is the autopilot's own monotonic clock (lockstep: the
simulation time t = k h). Before: the GCS-lost failsafe compared the sample's time stamp (the
navigation source's clock) with the heartbeats' arrival on the autopilot's monotonic clock, so a
source stamping epoch times fired GCS at once, for good; and the supervisor ran only when a
sample arrived, so its SENSOR trigger never fired on *missing* data. Now it also runs on every
tick without a sample. Short runs (a few seconds), with margins for a loaded 2-core machine."""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from autopilot.record import LOG_COLUMNS, read_log_csv
from autopilot.runtime import mavlink_codec as codec
from tests.support.sil_util import Peer, autopilot_argv, wait_file

M = codec.mavlink
C = {c: i for i, c in enumerate(LOG_COLUMNS)}
RATE = 100.0



def feeder(addr, stop: threading.Event, until: float | None = None, stamp=time.time):
    """A navigation source at RATE Hz stamping ``stamp()`` [s] (epoch times by default), in a
    thread; it stops at ``until`` (monotonic) or on ``stop``."""
    peer = Peer()
    peer.sock.settimeout(0.0)
    t0 = time.monotonic()

    def run():
        while not stop.is_set() and (until is None or time.monotonic() < until):
            tu = int(stamp() * 1e6)
            x = -4.0 + 1.25 * (time.monotonic() - t0)  # moving: not a frozen sensor
            peer.send([codec.fin_status_message(tu, 0.0),
                       codec.odometry_message(tu, x, 15.0, 0.0, 1.25, 0.0, 0.0)], addr)
            peer.recv(0.0)
            time.sleep(1.0 / RATE)
        peer.close()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def realtime_autopilot(out, procs, *extra):
    ap = procs.start(autopilot_argv(out, "--clock=realtime", "--arm", f"--param=CTRL_RATE_HZ={RATE:g}",
                                    "--sensor-timeout=5", *extra))
    ports = wait_file(out / "ready.json", 60.0, ap)
    return ap, ("127.0.0.1", ports["plant_port"]), ("127.0.0.1", ports["gcs_port"])


def test_gcs_failsafe_uses_the_autopilots_clock_not_the_samples(tmp_path, procs):
    """Samples stamped with epoch times, heartbeats at 5 Hz for 2 s, then none: the GCS
    failsafe (FS_GCS_TMO_S = 1) must fire about 1 s after the last heartbeat, not at once."""
    out = tmp_path / "ap"
    ap, paddr, gaddr = realtime_autopilot(out, procs, "--param=FS_GCS_TMO_S=1", "--duration=4.5")
    stop = threading.Event()
    gcs = Peer(255, 190)
    th = feeder(paddr, stop)
    t_end = time.monotonic() + 2.0
    hb_stop = 0.0
    while time.monotonic() < t_end:
        gcs.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0,
                                             3), gaddr)
        hb_stop = time.time()  # epoch, the samples' clock: compared with the log's t below
        gcs.recv(0.2)
    assert ap.wait(30) == 0, ap.communicate()
    stop.set()
    th.join(2)
    gcs.close()
    s = json.loads((out / "summary.json").read_text())
    _, rows = read_log_csv(out / "log.csv")
    t, st = rows[:, C["t"]], rows[:, C["status"]]
    over = t[st == 12]  # supervisor override rows (t: the sample's time stamp, epoch s)
    gcs_events = [e for e in s["failsafe"]["events"] if "GCS" in e]
    assert gcs_events and gcs_events[0].startswith("FAILSAFE GCS"), s["failsafe"]["events"]
    # (the last heartbeat arrived after hb_stop; a row's t is its sample's stamp, a tick or two
    # before the tick that ran it)
    assert len(over) > 0 and over.min() >= hb_stop + 0.8, (over.min() - hb_stop)
    assert over.min() <= hb_stop + 2.0  # and it did fire, about 1 s after the last heartbeat
    assert (st[t < hb_stop] < 10).all()  # flown by the law while heartbeats came


def test_sensor_failsafe_fires_on_missing_data_in_real_time(tmp_path, procs):
    """The source stops after 1 s: with no sample at all, the supervisor (run on the timer tick)
    enters SENSOR after FS_SENS_TMO_S = 0.5 s of its own clock."""
    out = tmp_path / "ap"
    ap, paddr, _ = realtime_autopilot(out, procs, "--duration=3")
    stop = threading.Event()
    th = feeder(paddr, stop, until=time.monotonic() + 1.0)
    assert ap.wait(30) == 0, ap.communicate()
    stop.set()
    th.join(2)
    s = json.loads((out / "summary.json").read_text())
    fs = s["failsafe"]["events"]
    sensor = [e for e in fs if e.startswith("FAILSAFE SENSOR")]
    assert sensor, fs
    assert "SENSOR" in s["failsafe"]["active_at_end"]
    # the supervisor's time is the autopilot's clock (s since its start), not epoch seconds
    t_fs = float(sensor[0].split("t=")[1].split("s")[0])
    assert 0.0 < t_fs < 1e6
    assert s["realtime"]["supervised_without_sample"] > 50


def test_lockstep_supervisor_clock_is_simulation_time(tmp_path, procs):
    """Lockstep: the supervisor's events are stamped t = k h (simulation time)."""
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--timeout=30", "--param=FS_PITCH_DEG=1"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    plant = Peer()
    h = 1.0 / 200.0
    for k in range(40):
        tu = codec.time_usec_of(k, h)
        theta = 0.05 if k >= 20 else 0.0  # 2.9 deg > FS_PITCH_DEG from step 20
        plant.send([codec.fin_status_message(tu, 0.0),
                    codec.odometry_message(tu, -4.0, 15.0, theta, 1.25, 0.0, 0.0)], addr)
        m, _ = plant.wait_for(lambda m, tu=tu: m.get_type() == "HIL_ACTUATOR_CONTROLS"
                              and m.time_usec == tu, 2.0)
        assert m is not None
    plant.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0, M.MAV_STATE_POWEROFF,
                                           3), addr)
    assert ap.wait(20) == 0
    plant.close()
    s = json.loads((out / "summary.json").read_text())
    assert [e for e in s["failsafe"]["events"] if e.startswith("FAILSAFE PITCH at t=0.100s")]
    _, rows = read_log_csv(out / "log.csv")
    assert np.allclose(rows[:, C["t"]], np.arange(40) * h)
