"""Issue 25: GUIDED, a single target, in ArduSub's meaning for a flight-style AUV: the vehicle
flies to the target and circles over it (it cannot hover): circles of the loiter radius through
the target (autopilot.mission_flight.guided_flight), so its down-looking sensors pass over the
target once a lap, at its altitude above the seabed.

The SIL in lockstep: ``auv-autopilot --model 6dof --arm --origin`` flies its default survey
line 5 m over rough2d (no mission). A pymavlink station watches GLOBAL_POSITION_INT, then
sends what QGroundControl's "Go to location" sends (COMMAND_INT DO_REPOSITION, the terrain
frame, CHANGE_MODE) for a target 40 m east and 30 m north of the vehicle; once the vehicle
circles it, what MAVProxy's ``guided LAT LON ALT`` sends (MISSION_ITEM_INT with current = 2)
for a second target. Checked on the vehicle (the plant's true track): it passes over each
target within 2 m and ends circling the second (through it, 2 R across), 5 m above the
seabed, with no collision; the HEARTBEAT says
GUIDED (4). A DO_REPOSITION without CHANGE_MODE outside GUIDED is DENIED, and so is mode AUTO
with no mission held.
"""

from __future__ import annotations

import csv
import json
import time

import numpy as np

from autopilot.geodetic import degE7, from_degE7, geodetic_to_ned, ned_to_geodetic
from autopilot.params import Params
from autopilot.runtime.mavlink_codec import mavlink as M
from sim_plant.scenario import Scenario
from tests.support.mission_gcs import Gcs, listen_until_done
from tests.support.missions import ORIGIN
from tests.support.sil_util import PY, Procs, autopilot_argv, wait_file

R_M = Params({}).mis_turn_r_m  # the loiter radius (the fillet radius)


def _reposition(lat: float, lon: float, flags: int):
    return M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0,
        0, degE7(lat), degE7(lon), 5.0)


def test_guided_flies_to_each_target_and_circles_it(tmp_path) -> None:
    scen = Scenario(model="6dof", seabed="rough2d", ranges={"model": "ardusub"},
                    duration_s=210.0)
    plant_scen = scen.save(tmp_path / "plant.toml")
    out = tmp_path / "ap"
    procs = Procs()
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    targets: list[tuple[float, float]] = []  # NED [m] in ORIGIN's frame
    modes: list[int] = []
    try:
        ap = procs.start(autopilot_argv(out, "--model=6dof", "--altitude=5", "--arm",
                                        f"--origin={ORIGIN.lat_deg},{ORIGIN.lon_deg}",
                                        "--duration=2000"))
        ready = wait_file(out / "ready.json", 30.0, ap)
        gcs = Gcs(ready["gcs_port"])
        gcs.tx(hb)
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node",
                          f"--scenario={plant_scen}", f"--autopilot=127.0.0.1:"
                          f"{ready['plant_port']}", f"--out={tmp_path / 'plant'}"])
        try:
            def position(cond=None):
                end = time.monotonic() + 60.0
                while time.monotonic() < end:
                    gcs.tx(hb)
                    m = gcs.until(lambda m: m.get_type() == "GLOBAL_POSITION_INT"
                                  and m.time_boot_ms > 20_000, 1.0)
                    if m is not None:
                        n, e, _ = geodetic_to_ned(ORIGIN, from_degE7(m.lat),
                                                  from_degE7(m.lon), 0.0)
                        if cond is None or cond(n, e):
                            return n, e
                raise AssertionError("no position from the vehicle")

            n0, e0 = position()
            # AUTO without a mission held: DENIED, and the station is told why
            texts: list = []
            no = gcs.ask(M.MAVLink_command_long_message(
                1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 3, 0, 0,
                0, 0, 0), "COMMAND_ACK", timeout=5.0, seen=texts)
            assert no is not None and no.result == M.MAV_RESULT_DENIED
            texts += gcs.collect(0.3)
            assert any(m.get_type() == "STATUSTEXT" and m.text == "AUTO refused: no mission held"
                       for m in texts), [getattr(m, "text", "") for m in texts]
            a = (n0 + 30.0, e0 + 40.0)
            lat, lon, _ = ned_to_geodetic(ORIGIN, *a, 0.0)
            (deny,) = [gcs.ask(_reposition(lat, lon, 0), "COMMAND_ACK", timeout=5.0)]
            assert deny is not None and deny.result == M.MAV_RESULT_DENIED
            ack = gcs.ask(_reposition(lat, lon, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
                          "COMMAND_ACK", timeout=5.0)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            targets.append(a)
            hbs: list = []
            gcs.until(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 4, 5.0, hbs)
            modes += [m.custom_mode for m in hbs if m.get_type() == "HEARTBEAT"]
            # over A (the map's position within 3 m of it), then the second target
            position(lambda n, e: np.hypot(n - a[0], e - a[1]) < 3.0)
            b = (a[0] - 35.0, a[1] + 20.0)
            lat, lon, _ = ned_to_geodetic(ORIGIN, *b, 0.0)
            item = M.MAVLink_mission_item_int_message(
                1, 1, 0, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 2, 0, 0,
                0, 0, 0, degE7(lat), degE7(lon), 5.0, 0)
            mack = gcs.ask(item, "MISSION_ACK", timeout=5.0)
            assert mack is not None and mack.type == M.MAV_MISSION_ACCEPTED
            targets.append(b)
            listen_until_done(gcs, pl)
        finally:
            gcs.close()
        assert pl.wait(timeout=120) == 0
        assert ap.wait(timeout=90) == 0
    finally:
        procs.close()
    assert 4 in modes, modes

    rows = list(csv.DictReader((tmp_path / "plant" / "plant.csv").open()))
    t = np.array([float(r["t"]) for r in rows])
    x = np.array([float(r["x"]) for r in rows])
    y = np.array([float(r["y"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    alt = np.array([float(r["seabed"]) for r in rows]) - z
    assert np.nanmin(alt) > 0.5, np.nanmin(alt)  # no collision
    (a, b) = targets
    da = np.hypot(x - a[0], y - a[1])
    db = np.hypot(x - b[0], y - b[1])
    assert float(np.min(da)) < 2.0, float(np.min(da))  # over A
    # B: the last 60 s circle through B (a lap is 2 pi R / u = 42 s): over it, at most 2 R
    # away, 5 m above the seabed
    last = t >= t[-1] - 60.0
    assert float(np.min(db[last])) < 2.0, float(np.min(db[last]))
    assert 2 * R_M - 2.5 < float(np.max(db[last])) < 2 * R_M + 2.5, float(np.max(db[last]))
    assert abs(float(np.median(alt[last])) - 5.0) < 1.0, float(np.median(alt[last]))
    # circling: the course turns through a full circle in that minute
    psi = np.unwrap(np.array([float(r["psi"]) for r in rows])[last])
    assert abs(psi[-1] - psi[0]) > 2 * np.pi, psi[-1] - psi[0]
    summ = json.loads((out / "summary.json").read_text())
    assert not [e for e in summ["failsafe"]["events"] if e.startswith("FAILSAFE")]
