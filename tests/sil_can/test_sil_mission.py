"""Issue 25: a mission flown through the SIL (auv-plant, auv-autopilot, MAVLink/UDP, lockstep)
equals the in-process run of the same scenario byte for byte, and the mission's figures and
its end (MISSION_END, the surfacing) are the same: a short survey (4 waypoints 5 m above
rough2d, ArduSub's 2 m acceptance radius, NAV_LAND) written as a WPL file as MAVProxy writes it."""

from __future__ import annotations

import json
import subprocess

import numpy as np

from autopilot.record import read_log_csv
from autopilot.record3 import LOG3_COLUMNS
from sim_plant.link import link_scenario3
from sim_plant.run_spec import spec3_from_scenario
from sim_plant.scenario import Scenario
from tests.support.missions import write_mission
from tests.support.sil_util import PY


def test_a_mission_through_the_sil_equals_the_in_process_run(tmp_path) -> None:
    wpl = tmp_path / "short.waypoints"
    write_mission(wpl)
    out = tmp_path / "sil"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--model=6dof", f"--mission={wpl}",
                        "--seabed=rough2d", "--range-model=ardusub", "--no-plots",
                        f"--out={out}"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    ref = spec3_from_scenario(Scenario(model="6dof", mission=str(wpl), seabed="rough2d",
                                       ranges={"model": "ardusub"}))
    from sim_plant.closed_loop3 import run3

    res = run3(link_scenario3(ref))
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG3_COLUMNS and data.shape == res.data.shape
    assert np.array_equal(data, res.data, equal_nan=True)  # bit for bit
    s = json.loads((out / "summary.json").read_text())
    assert s["mission"] == json.loads(json.dumps(res.summary["mission"]))
    m = s["mission"]
    assert m["waypoints_reached"] == 4 and all(w["reached"] for w in m["waypoints"])
    ev = s["failsafe_events"]
    assert ev[0].startswith("MISSION END") and any(e.startswith("SURFACED") for e in ev)
    assert s["collisions"] == 0
    assert (out / "track.geojson").is_file() and (out / "track.kml").is_file()
    assert "MISSION END" in r.stdout
