"""Issue 25: a restart mid-mission. The stored mission and its current item come back, the
vehicle is held safe until the ground station says to go on, then it resumes at that item.

The SIL in lockstep: ``auv-autopilot --model 6dof --mission F --arm --mission-store S`` flies
a survey of four waypoints (100 m legs) 5 m over rough2d, ArduSub's 2 m radius, NAV_LAND, with ``auv-plant``. A second after item 2 became current in the store
(the vehicle on the first leg), the autopilot is
killed (SIGKILL: a crash, nothing written on the way out). The plant keeps re-sending its
sample; a second autopilot with the same command line binds the same port and answers.

Checked on the vehicle (the plant's true track) and on what the station sees:
* held: MISSION_CURRENT says item 2 and PAUSED, no MISSION_ITEM_REACHED, the vehicle rises to
  the surface (MISSION HOLD, SURFACED) and stays there while nobody says go;
* MISSION_START: the vehicle dives back, passes waypoints 2, 3 and 4 (in that order) within
  their 2 m radius, is back at 5 m above the seabed on the last leg, and the mission ends the
  dive (MISSION END); no collision with the seabed.
Without the hold (the same run, no MISSION_START), the vehicle would fly on at once: the
assertions on the surfaced interval before the resume fail.
"""

from __future__ import annotations

import csv
import json
import signal
import time

import numpy as np

from autopilot.params import Params
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.scenario import Scenario
from tests.support.mission_gcs import Gcs, listen_until_done
from tests.support.missions import write_mission
from tests.support.sil_util import PY, Procs, autopilot_argv, wait_file

#: the survey: 100 m legs 20 m apart, so that after the resume from the surface the vehicle has
#: the track to dive back to its 5 m (at the path's 15 deg, 19 m of depth take 71 m)
CORNERS = ((20.0, 0.0), (120.0, 0.0), (120.0, 20.0), (20.0, 20.0))
SEQ_KILL = 2  # the item current when the first autopilot dies (on the first survey leg)


def _store_current(path) -> int:
    try:
        return int(json.loads(path.read_text())["current"])
    except (OSError, ValueError, KeyError):
        return -1


def _wait(pred, timeout: float, what: str, proc=None) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: process ended with {proc.returncode}")
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def test_restart_mid_mission_holds_then_resumes(tmp_path) -> None:
    wpl = tmp_path / "short.waypoints"
    write_mission(wpl, CORNERS)
    store = tmp_path / "mission.json"
    scen = Scenario(model="6dof", mission=str(wpl), seabed="rough2d",
                    ranges={"model": "ardusub"}, duration_s=275.0)
    plant_scen = scen.save(tmp_path / "plant.toml")
    common = ("--model=6dof", "--altitude=5", "--arm", f"--mission={wpl}",
              f"--mission-store={store}", "--duration=2000", "--timeout=60")
    out1, out2 = tmp_path / "ap1", tmp_path / "ap2"
    procs = Procs()
    try:
        ap1 = procs.start(autopilot_argv(out1, *common))
        port = wait_file(out1 / "ready.json", 30.0, ap1)["plant_port"]
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node",
                          f"--scenario={plant_scen}", f"--autopilot=127.0.0.1:{port}",
                          "--timeout=60", f"--out={tmp_path / 'plant'}"])
        _wait(lambda: _store_current(store) >= SEQ_KILL, 120.0, "item 2 current", ap1)
        time.sleep(1.0)  # into the first leg (the vehicle starts on waypoint 1), not past it
        assert _store_current(store) == SEQ_KILL
        ap1.send_signal(signal.SIGKILL)
        ap1.wait(10)
        assert json.loads(store.read_text())["resume_pending"] is True
        ap2 = procs.start(autopilot_argv(out2, *common, f"--plant-port={port}"))
        ready2 = wait_file(out2 / "ready.json", 30.0, ap2)
        gcs = Gcs(ready2["gcs_port"])
        seen: list = []
        try:
            hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
            gcs.tx(hb)

            def surfaced(m) -> bool:
                if m.get_type() == "HEARTBEAT":
                    return False
                return m.get_type() == "STATUSTEXT" and "SURFACED" in m.text

            end = time.monotonic() + 90.0
            got = None
            while got is None and time.monotonic() < end:
                gcs.tx(hb)
                got = gcs.until(surfaced, 1.0, seen)
            assert got is not None, "the held vehicle never surfaced"
            seen += gcs.collect(1.0)  # held: nobody says go
            ack = gcs.ask(M.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0), "COMMAND_ACK",
                cond=lambda m: m.command == M.MAV_CMD_MISSION_START, timeout=5.0, seen=seen)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            listen_until_done(gcs, pl)
        finally:
            gcs.close()
        assert pl.wait(timeout=120) == 0
        assert ap2.wait(timeout=90) == 0
    finally:
        procs.close()

    # --- what the station saw while the vehicle was held ------------------------------------
    cur = [m for m in seen if m.get_type() == "MISSION_CURRENT"]
    assert cur, "no MISSION_CURRENT while held"
    assert {(m.seq, m.mission_state) for m in cur} == {(SEQ_KILL, M.MISSION_STATE_PAUSED)}
    assert not [m for m in seen if m.get_type() == "MISSION_ITEM_REACHED"]

    # --- the vehicle ------------------------------------------------------------------------
    summ = json.loads((out2 / "summary.json").read_text())
    said = " | ".join(e.get("text", str(e)) if isinstance(e, dict) else str(e)
                      for e in summ.get("events", []))
    assert f"mission paused at item {SEQ_KILL} after a restart" in said, said  # at start
    assert f"mission resumed at item {SEQ_KILL}" in said, said
    t_of = {e["text"].split(" at ")[0]: e["t"] for e in summ["events"] if isinstance(e, dict)}
    events = summ["failsafe"]["events"]
    assert events[0].startswith("MISSION HOLD"), events
    assert not [e for e in events if e.startswith("FAILSAFE")], events
    assert any(e.startswith("MISSION END") for e in events), events
    rows = list(csv.DictReader((tmp_path / "plant" / "plant.csv").open()))
    t = np.array([float(r["t"]) for r in rows])
    x = np.array([float(r["x"]) for r in rows])
    y = np.array([float(r["y"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    alt = np.array([float(r["seabed"]) for r in rows]) - z  # true altitude [m]
    t_hold, t_res = t_of["MISSION HOLD"], t_of["mission resumed"]
    assert t_hold < t_res
    held = (t >= t_hold) & (t < t_res)
    surf_z = Params({}).fs_surf_z_m
    at_surface = held & (z <= surf_z)
    assert at_surface.any(), f"the held vehicle never surfaced (min z {z[held].min():.2f} m)"
    # held at the surface while nobody said go (the wall second the station waited)
    assert t[at_surface][-1] - t[at_surface][0] >= 2.0
    assert np.nanmin(alt) > 0.5, np.nanmin(alt)  # no collision
    # resumed: the remaining waypoints passed within 2 m, in order, after the start
    after = t >= t_res
    t_pass = []
    for n, e in CORNERS[SEQ_KILL - 1:]:
        d = np.where(after, np.hypot(x - n, y - e), np.inf)
        k = int(np.argmin(d))
        assert d[k] <= 2.0, ((n, e), float(d[k]))
        t_pass.append(t[k])
    assert t_pass == sorted(t_pass), t_pass
    # back at its 5 m above the seabed on the second half of the last leg
    leg = (t > 0.5 * (t_pass[-2] + t_pass[-1])) & (t <= t_pass[-1])
    assert abs(float(np.median(alt[leg])) - 5.0) < 1.0, float(np.median(alt[leg]))
