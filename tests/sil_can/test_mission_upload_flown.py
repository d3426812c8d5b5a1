"""Issue 25 item 3: a mission uploaded by a ground station is the mission the vehicle flies.

``auv-autopilot --model 6dof --arm`` starts on its default lawnmower; before the plant starts a
pymavlink GCS uploads the short survey of tests/support/missions.py (MISSION_COUNT, each
MISSION_REQUEST_INT answered, MISSION_ACK ACCEPTED); then ``auv-plant`` flies in lockstep
from the mission's first point over rough2d at 5 m. Checked on the vehicle: it passes every
waypoint within its acceptance radius, the mission ends the dive (MISSION END, SURFACED), and
the autopilot said it took the mission. An upload alone does not start it (ArduSub's rule):
the station sets mode AUTO."""

from __future__ import annotations

import json

import numpy as np

from autopilot.mission_flight import read_mission_file
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.scenario import Scenario
from tests.support.mission_gcs import Gcs, upload
from tests.support.missions import CORNERS, write_mission
from tests.support.sil_util import PY, Procs, autopilot_argv, wait_file

M_ACCEPTED = 0


def test_an_uploaded_mission_is_flown_and_ends_the_dive(tmp_path) -> None:
    wpl = tmp_path / "short.waypoints"
    write_mission(wpl)
    items = read_mission_file(wpl)
    scen = Scenario(model="6dof", mission=str(wpl), seabed="rough2d",
                    ranges={"model": "ardusub"}, duration_s=170.0)
    plant_scen = scen.save(tmp_path / "plant.toml")
    out = tmp_path / "ap"
    procs = Procs()
    try:
        ap = procs.start(autopilot_argv(out, "--model=6dof", "--altitude=5", "--arm",
                                        "--duration=170"))
        ready = wait_file(out / "ready.json", 30.0, ap)
        gcs = Gcs(ready["gcs_port"])
        try:
            ack, _, requested = upload(gcs, items)
            assert ack is not None and ack.type == M_ACCEPTED and requested == list(range(6))
            # held, not flown, until the station starts it (ArduSub's rule): mode AUTO
            mode = gcs.ask(M.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, 0, 0,
                0, 0, 0), "COMMAND_ACK")
            assert mode is not None and mode.result == M.MAV_RESULT_ACCEPTED
        finally:
            gcs.close()
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node",
                          f"--scenario={plant_scen}", f"--autopilot=127.0.0.1:"
                          f"{ready['plant_port']}", f"--out={tmp_path / 'plant'}"])
        assert pl.wait(timeout=120) == 0
        assert ap.wait(timeout=60) == 0
    finally:
        procs.close()
    summ = json.loads((out / "summary.json").read_text())
    events = summ["failsafe"]["events"]
    assert any(e.startswith("MISSION END") for e in events), events
    assert any(e.startswith("SURFACED") for e in events), events
    texts = " ".join(e.get("text", str(e)) if isinstance(e, dict) else str(e)
                     for e in summ.get("events", []))
    assert "mission of 6 items" in texts
    # the vehicle: the plant's true track passes every waypoint within 2 m
    import csv

    rows = list(csv.DictReader((tmp_path / "plant" / "plant.csv").open()))
    x = np.array([float(r["x"]) for r in rows])
    y = np.array([float(r["y"]) for r in rows])
    for n, e in CORNERS:
        assert np.min(np.hypot(x - n, y - e)) <= 2.0, (n, e)
