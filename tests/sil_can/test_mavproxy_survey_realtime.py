"""Issue 25, "What it must show", first bullet: a real MAVProxy on the network uploads a 10-item
survey (tests/data/survey_small.waypoints: home, a lawnmower of eight NAV_WAYPOINTs 5 m above
the seabed, ArduSub's 2 m radius, NAV_LAND), starts it as an operator does, and reads
MISSION_CURRENT as the vehicle flies it in real time.

``auv-autopilot --model 6dof --altitude 5 --clock realtime`` (no ``--mission``, not armed: the
survey comes from MAVProxy) and ``auv-plant`` on the monotonic clock (as ``auv-sil --clock
realtime`` runs them), over rough2d with ArduSub's ranges; MAVProxy 1.8 (its default modules,
non-interactive on a pipe: :class:`tests.support.mavproxy.Session`) on the GCS port:

1. ``wp load FILE``: "Loaded 10 waypoints", "Sent all 10 waypoints", MISSION_ACK ACCEPTED.
2. the start (:data:`STARTS`): ``long MISSION_START 0 0`` (MAV_CMD_MISSION_START; ``mode AUTO``,
   the other way, is flown in lockstep by test_mission_upload_flown.py), COMMAND_ACK ACCEPTED, before the plant
   runs (the mission is flown from its start: the vehicle starts on waypoint 1, as the
   lockstep run does); then the plant is started and ``arm throttle`` is sent every 0.3 s
   until ACCEPTED (DENIED until the plant's samples are in: "no fresh sensor data"), and
   MAVProxy shows ARMED and ``Mode AUTO`` (the HEARTBEAT's).
3. MAVProxy's wp module prints ``waypoint N`` on every change of MISSION_CURRENT.seq
   (MAVProxy/modules/mavproxy_wp.py, ``mavlink_packet``; the autopilot sends MISSION_CURRENT
   at once on a change, besides its 1 Hz stream): the items go 1, 2, 3, 4 in that order, each
   change at the wall time of the lockstep run's (:data:`LOCKSTEP_CHANGE_S`) within
   :data:`TOL_S`; ``status MISSION_CURRENT`` then says ACTIVE, in mission mode.
4. after the run, the vehicle: the plant's true track (plant/plant.csv) passes waypoints 1-3
   within their 2 m radius, at the lockstep run's times within :data:`TOL_S`; so does the
   track the ground station's map drew (the autopilot's tlog: GLOBAL_POSITION_INT), and the
   tlog holds MISSION_ITEM_REACHED 1, 2, 3. (Waypoint 1 is where the plant starts: the
   crossings of waypoints 2 and 3, 1.2-1.4 m and 0.5-0.6 m, are the real checks.)

Measured (2 cores, the machine shared, each variant alone): 37-38.5 s of wall time each, the
changes to items 3 and 4 within 0.3 s of the lockstep run's, closest approaches 1.18-1.36 m
(waypoint 2) and 0.54-0.57 m (waypoint 3).

MAVProxy missing: a skip, a failure under AUV_CI_STRICT=1.
"""

from __future__ import annotations

import csv
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.geodetic import geodetic_to_ned, make_origin
from autopilot.mission_files import read_wpl, write_wpl
from autopilot.mission_flight import mission_flight, read_mission_file
from autopilot.params import Params
from sim_plant.scenario import Scenario
from tests.support.mavproxy import MAVPROXY, Session
from tests.support.missions import (
    SURVEY_SMALL_CORNERS,
    SURVEY_SMALL_RADIUS_M,
    survey_small_items,
)
from tests.support.require import needs_tool
from tests.support.sil_util import PY, Procs, autopilot_argv, wait_file
from tools.plot_tlog import series

SURVEY = Path(__file__).resolve().parents[2] / "tests" / "data" / "survey_small.waypoints"

#: The lockstep in-process run of the same survey (the vehicle armed at t = 0 on waypoint 1):
#:   .venv/bin/auv-sim run --model 6dof --mission tests/data/survey_small.waypoints \
#:       --seabed rough2d --range-model ardusub --out OUT
#: the time [s] MISSION_CURRENT.seq becomes each item (its plan's item_at(s_h) on log.csv), and
#: the vehicle's closest approach to waypoints 1-3 [s] and [m] (summary.json ``mission``)
LOCKSTEP_CHANGE_S = {2: 0.005, 3: 19.46, 4: 28.205}
LOCKSTEP_CLOSEST = {1: (0.0, 0.0), 2: (19.595, 1.354), 3: (28.51, 0.585)}
#: Tolerance [s] of a change's time after the mission's start (the "waypoint 2" line, the first
#: armed cycle) against the lockstep run's. What differs in real time: the plant runs from its
#: start, the arm comes a fraction of a second later (MAVProxy's round trip and the first
#: cycles), and the vehicle has coasted that far along leg 1 with neutral fins, so the virtual
#: target reaches each waypoint earlier by up to that delay; the core integrates over measured
#: periods (clamped); MAVProxy reads and prints within tens of ms. 2 s is about 2.5 m of track at
#: 1.25 m/s, well under the 9-22 m between the changes: a wrong item or a stalled target fails.
TOL_S = 2.0
#: simulated seconds of the real-time plant: the change to item 4 (28.2 s) with its tolerance
#: and the closest approach to waypoint 3 (28.5 s), plus the start's delay
PLANT_S = 33.0
#: the operator's start of the survey, as MAVProxy commands (the plant starts between them)
#: (``mode AUTO``, the other way, is flown in lockstep by tests/sil_can/
#: test_mission_upload_flown.py; one real-time flight keeps the CI budget)
STARTS = {
    "mission_start": ("long MISSION_START 0 0", r"Got COMMAND_ACK: MISSION_START: ACCEPTED"),
}
#: the last item whose change to current is checked: 1, 2, 3, 4 (waypoints 1-3 passed)
LAST_SEQ = 4
#: the autopilot's geodetic origin (--origin): the survey's home (and ORIGIN of
#: tests/support/missions.py), so the plant's frame (the mission's home) is the autopilot's
ORIGIN_ARG = "59.0,10.5"


def test_survey_small_file_is_the_helpers_and_flyable() -> None:
    """tests/data/survey_small.waypoints is :func:`survey_small_items` as MAVProxy writes it,
    10 items, and the flight code accepts it with the default parameters (its 12 m crossings
    hold two fillets only below MIS_TURN_R_M = 10 m): 4.83 m turns, every
    waypoint a vertex, bottom following at 5 m, NAV_LAND ends it."""
    text = SURVEY.read_text()
    assert text == write_wpl(survey_small_items())
    items = read_mission_file(SURVEY)
    assert len(items) == 10 and read_wpl(text) == items
    mf = mission_flight(items, None, Params({}))
    assert mf.plan.seqs == tuple(range(1, 9))
    assert mf.path.radius_m == pytest.approx(4.83, abs=0.01)
    assert mf.altitude_m == 5.0 and mf.plan.terminal == "land" and not mf.notes
    for (n, e), (pn, pe) in zip(SURVEY_SMALL_CORNERS, mf.plan.positions, strict=True):
        assert abs(pn - n) < 0.1 and abs(pe - e) < 0.1  # the WPL file's 1e-6 deg


def _plant_track(plant_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t [s, the plant's clock], x, y [m, NED] of the plant's true track (plant.csv)."""
    with (plant_dir / "plant.csv").open() as f:
        rows = list(csv.DictReader(f))
    return tuple(np.array([float(r[k]) for r in rows]) for k in ("t", "x", "y"))


@pytest.mark.parametrize("start", sorted(STARTS))
def test_mavproxy_flies_the_survey_in_real_time(tmp_path, start) -> None:
    """The module doc's steps 1-5, the survey started by ``STARTS[start]``."""
    needs_tool(MAVPROXY, f"MAVProxy is not installed ({MAVPROXY}): pip install MAVProxy")
    t0 = time.monotonic()
    scen = Scenario(model="6dof", mission=str(SURVEY), seabed="rough2d",
                    ranges={"model": "ardusub"}, duration_s=PLANT_S)
    plant_scen = scen.save(tmp_path / "plant.toml")
    out = tmp_path / "ap"
    procs = Procs()
    mp = None
    try:
        ap = procs.start(autopilot_argv(out, "--model=6dof", "--altitude=5", "--clock=realtime",
                                        f"--origin={ORIGIN_ARG}", "--duration=150"))
        ready = wait_file(out / "ready.json", 30.0, ap)
        mp = Session([PY, MAVPROXY, f"--master=udpout:127.0.0.1:{ready['gcs_port']}",
                      f"--state-basedir={tmp_path / 'mavproxy'}", "--aircraft=auv",
                      "--source-system=255"])
        mp.expect(r"Detected vehicle 1:1", timeout=30)
        mp.expect(r"Received \d+ parameters", timeout=30)
        loaded = i = mp.send(f"wp load {SURVEY}")  # (no "waypoint N" before: no mission, seq 0)
        mp.expect(r"Loaded 10 waypoints from", i, timeout=10)
        mp.expect(r"Sent all 10 waypoints", i, timeout=15)
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", i, timeout=10)
        cmd, ack = STARTS[start]
        i = mp.send(cmd)
        mp.expect(ack, i, timeout=10)
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", f"--scenario={plant_scen}",
                          "--clock=realtime", f"--autopilot=127.0.0.1:{ready['plant_port']}",
                          f"--out={tmp_path / 'plant'}"])
        # the operator arms once the vehicle's navigation is in (DENIED before: no fresh data)
        _, k_arm = mp.repeat("arm throttle", r"COMPONENT_ARM_DISARM: ACCEPTED", timeout=30,
                             every=0.3)
        t_arm = mp.times[k_arm]
        mp.expect(rf"(^|> )waypoint {LAST_SEQ}$", k_arm, timeout=PLANT_S + 10)
        i = mp.send("status MISSION_CURRENT")
        mc = mp.expect(r"MISSION_CURRENT \{seq : (\d+), total : (\d+), mission_state : (\d+), "
                       r"mission_mode : (\d+)", i)
        assert pl.wait(PLANT_S + 30) == 0, pl.communicate()
        assert ap.wait(30) == 0, ap.communicate()
        mp.close()
    finally:
        if mp is not None:
            mp.close()
        procs.close()
    wall = time.monotonic() - t0
    changes = mp.seq_lines("waypoint", loaded)
    # MAVProxy read the items in order: 1 (held, disarmed), 2 from the first armed cycle, 3, 4
    seqs = [q for q, _ in changes]
    assert seqs[:LAST_SEQ] == list(range(1, LAST_SEQ + 1)), (seqs, mp.lines[-80:])
    when = {q: t for q, t in changes[::-1]}  # the first time each was printed
    assert -0.5 <= when[2] - t_arm <= 1.5, when[2] - t_arm  # the arm starts the survey
    late = {q: (when[q] - when[2]) - (LOCKSTEP_CHANGE_S[q] - LOCKSTEP_CHANGE_S[2])
            for q in range(3, LAST_SEQ + 1)}
    assert all(abs(v) <= TOL_S for v in late.values()), late
    # the operator's view of the start: ARMED, and the HEARTBEAT's mode AUTO (ArduSub's 3)
    after = "\n".join(mp.lines[k_arm:])
    assert "ARMED" in after and re.search(r"(^|> )Mode AUTO$", after, re.M), mp.lines[k_arm:]
    # MISSION_CURRENT as MAVProxy holds it then: item 4 of 10, ACTIVE, in mission mode (AUTO)
    assert tuple(int(g) for g in mc.groups()) == (LAST_SEQ, 10, 3, 1), mc.group(0)
    assert not any("Got MISSION_ACK" in ln and "ACCEPTED" not in ln for ln in mp.lines)
    # the vehicle: its true track passes waypoints 1..LAST_SEQ-1 within the radius, on time
    t, x, y = _plant_track(tmp_path / "plant")
    assert t[-1] >= PLANT_S - 0.5, t[-1]
    closest = {}
    for q in range(1, LAST_SEQ):
        n, e = SURVEY_SMALL_CORNERS[q - 1]
        d = np.hypot(x - n, y - e)
        k = int(np.argmin(d))
        closest[q] = (float(t[k]), float(d[k]))
        assert d[k] <= SURVEY_SMALL_RADIUS_M, (q, closest[q])
        assert abs(t[k] - LOCKSTEP_CLOSEST[q][0]) <= TOL_S, (q, closest[q], LOCKSTEP_CLOSEST[q])
    # ... and so does what the ground station's map showed: the autopilot's tlog
    # (GLOBAL_POSITION_INT back to the local frame), which also holds MISSION_ITEM_REACHED
    tlog = str(out / "autopilot.tlog")
    _, lat = series(tlog, "GLOBAL_POSITION_INT.lat")
    _, lon = series(tlog, "GLOBAL_POSITION_INT.lon")
    org = make_origin(*(float(v) for v in ORIGIN_ARG.split(",")))
    ne = np.array([geodetic_to_ned(org, a * 1e-7, b * 1e-7, 0.0)[:2] for a, b in zip(lat, lon,
                                                                                 strict=True)])
    for q in range(1, LAST_SEQ):
        n, e = SURVEY_SMALL_CORNERS[q - 1]
        assert np.min(np.hypot(ne[:, 0] - n, ne[:, 1] - e)) <= SURVEY_SMALL_RADIUS_M, q
    _, reached = series(tlog, "MISSION_ITEM_REACHED.seq")
    assert [int(v) for v in reached][:LAST_SEQ - 1] == list(range(1, LAST_SEQ)), reached
    summ = json.loads((out / "summary.json").read_text())
    m = summ["link"]["gcs"]["mission"]
    assert (m["items"], m["uploads_accepted"], m["internal_errors"]) == (10, 1, 0), m
    assert summ["link"]["gcs"]["bad_total"] == 0, summ["link"]["gcs"]["bad"]
    assert not summ["failsafe"]["events"], summ["failsafe"]["events"]
    rt = summ["realtime"]
    print(f"\n{start}: wall {wall:.1f} s; changes vs lockstep [s]: "
          + ", ".join(f"{q}: {v:+.3f}" for q, v in late.items()) + "; closest (t s, m): "
          + ", ".join(f"{q}: ({v[0]:.2f}, {v[1]:.3f})" for q, v in closest.items())
          + f"; overruns {rt['overruns']} of {rt['ticks']} ticks")
    assert wall < 90, f"{wall:.1f} s"  # about 40 s (the flight: PLANT_S)
