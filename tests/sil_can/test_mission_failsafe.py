"""Issue 25 item 3: "the failsafes end a mission safely and say so". A failsafe while the vehicle
flies a mission in AUTO interrupts the mission: the supervisor surfaces the vehicle, one
STATUSTEXT says which item was interrupted and why, MISSION_CURRENT says PAUSED; a recoverable
trigger that clears lets the vehicle fly its mission again, and that is said too.

``auv-sil --model 6dof --mission`` (lockstep, --speed 3) with FS_GCS_TMO_S = 1: the station's
heartbeats stop for 1.5 s of wall time (the GCS failsafe, action SURFACE), then resume (RECOVERED
after FS_RECOVER_S). Checked: the texts, MISSION_CURRENT PAUSED while it acts (the station's
own view, it keeps listening while it is silent), the vehicle rising while it acts (the
autopilot's log: depth decreasing), then diving back on its mission (ACTIVE again)."""

from __future__ import annotations

import json
import time

import numpy as np

from autopilot.runtime.mavlink_codec import mavlink as M
from tests.support.mission_gcs import Gcs
from tests.support.missions import write_mission
from tests.support.sil_util import PY, Procs, wait_file


def test_a_failsafe_interrupts_the_mission_and_says_so(tmp_path) -> None:
    wpl = tmp_path / "short.waypoints"
    write_mission(wpl)
    out = tmp_path / "sil"
    procs = Procs()
    seen: list = []
    try:
        p = procs.start([PY, "-m", "sim_plant.processes.sil", "--model=6dof", f"--mission={wpl}",
                         "--seabed=rough2d", "--duration=24", "--speed=3", "--no-plots",
                         "--quiet", "--param=FS_GCS_TMO_S=1", f"--out={out}"])
        ports = wait_file(out / "ports.json", proc=p)
        gcs = Gcs(ports["gcs_port"])
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
        t0 = time.monotonic()
        try:
            while p.poll() is None and time.monotonic() - t0 < 60:
                el = time.monotonic() - t0
                if not 2.5 <= el < 4.0:
                    gcs.tx(hb)
                gcs.until(lambda m: False, 0.1, seen)
        finally:
            gcs.close()
        assert p.wait(30) == 0
    finally:
        procs.close()
    ap = json.loads((out / "autopilot" / "summary.json").read_text())
    said = [e["text"] for e in ap["events"] if isinstance(e, dict)]
    t_of = {e["text"]: e["t"] for e in ap["events"] if isinstance(e, dict)}
    fs = [t for t in said if t.startswith("FAILSAFE GCS")]
    stop = [t for t in said if t.startswith("mission interrupted at item ")]
    back = [t for t in said if t.startswith("mission goes on at item ")]
    assert fs and stop and back, said
    assert "failsafe GCS, action SURFACE" in stop[0], stop
    t_stop, t_back = t_of[stop[0]], t_of[back[0]]
    assert t_stop < t_back
    # the station saw PAUSED while it acted, ACTIVE before and after
    states = [m.mission_state for m in seen if m.get_type() == "MISSION_CURRENT"]
    assert M.MISSION_STATE_PAUSED in states, states
    k = states.index(M.MISSION_STATE_PAUSED)
    assert M.MISSION_STATE_ACTIVE in states[:k] and M.MISSION_STATE_ACTIVE in states[k:], states
    # the vehicle: rising while the failsafe acts, then diving back to its mission's altitude
    log = np.genfromtxt(out / "autopilot" / "log.csv", delimiter=",", names=True)
    t, z = log["t"], log["z"]
    acting = (t > t_stop + 1.0) & (t < t_back)
    assert acting.sum() > 10 and np.polyfit(t[acting], z[acting], 1)[0] < -0.1  # climbing
    again = t > t_back + 2.0
    assert again.sum() > 10 and np.polyfit(t[again], z[again], 1)[0] > 0.1  # diving back
