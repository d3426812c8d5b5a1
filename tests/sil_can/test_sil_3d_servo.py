"""The 3-D SIL with both fin pairs behind the CAN servo (issue 24): ``auv-sil --model 6dof
--servo`` starts auv-servo with ``--pairs 2`` (one node, the elevator's and the rudder's model),
auv-autopilot flies cycle3 on a two-pair link (``make_fin_servo(..., pairs=2)``: both pairs'
reports into the cycle, ``send_pair`` out) and auv-plant moves each pair's fin to the angle its
servo reported for the step (``plant_node6.PairFollower``). In lockstep the merged log equals the
in-process ``closed_loop3.run3`` with ``RunSpec3.servo`` (the CAN servo chains of both pairs,
through the link's float32 encoding) byte for byte, on both CAN profiles; a rudder jammed through
``--servo-fault rudder:jam=...`` trips RUDDER_FOLLOW and the vehicle surfaces without touching
the seabed.

The bus is python-can's ``udp_multicast`` (three processes, no kernel CAN needed; a port of the
test's own in CAN_CONFIG keeps other runs' frames out, as tests/sil_can/test_dronecan.py does).
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import time

import numpy as np
import pytest

from autopilot.params import Params
from autopilot.record import read_log_csv
from autopilot.record3 import LOG3_COLUMNS
from sim_plant.closed_loop3 import run3
from sim_plant.link import link_scenario3
from sim_plant.models.servo_model import Fault, ServoConfig
from sim_plant.run_spec import spec3_from_scenario
from sim_plant.scenario import Scenario
from tests.support.sil_util import PY

PATH = "lawnmower:2,40,25,10"
#: the equality runs: short lines, so that 20 s hold a leg, a turn and the next leg
SHORT = "lawnmower:2,15,25,10"
SHORT_S = 20.0
BUS = ["--can-interface=udp_multicast", "--can-channel=239.74.163.2"]
P = Params({})


def _env() -> dict:
    """The environment of a run on a udp_multicast port of its own."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        port = s.getsockname()[1]
    return {**os.environ, "CAN_CONFIG": json.dumps({"port": port})}


def _sil(out, *extra: str, duration: float = 40.0, path: str = PATH
         ) -> subprocess.CompletedProcess:
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--model=6dof", f"--path={path}",
                        f"--duration={duration:g}", "--servo", "--no-plots", *BUS, *extra,
                        f"--out={out}"], capture_output=True, text=True, timeout=120,
                       env=_env())
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def _servo_config() -> ServoConfig:
    """The servo auv-sil gives both pairs: the vehicle's fin lag and limit, no slew limit."""
    v = Scenario(model="6dof", path=PATH).load_vehicle()
    return ServoConfig(lambda_s=v.lambda_s, limit_deg=math.degrees(v.fin_max_rad))


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_3d_sil_with_the_can_servo_equals_run3(tmp_path, protocol: str) -> None:
    out = tmp_path / "sil"
    t0 = time.monotonic()
    r = _sil(out, f"--servo-protocol={protocol}", "--tlog-epoch=1767225600", path=SHORT,
             duration=SHORT_S)
    wall = time.monotonic() - t0
    spec = spec3_from_scenario(Scenario(model="6dof", path=SHORT, duration_s=SHORT_S))
    assert spec.servo is None
    spec.servo, spec.servo_protocol = _servo_config(), protocol
    ref = run3(link_scenario3(spec))
    # the scenario's --servo is that same servo on both pairs
    both = spec3_from_scenario(Scenario(model="6dof", path=SHORT, duration_s=SHORT_S,
                                        servo=True, servo_protocol=protocol))
    assert both.servo == spec.servo and both.servo_rudder is None
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG3_COLUMNS
    assert data.shape == ref.data.shape == (4000, len(LOG3_COLUMNS))
    assert np.array_equal(data, ref.data, equal_nan=True)  # bit for bit
    rud = data[:, cols.index("rudder")]
    assert np.ptp(rud) > math.radians(5.0)  # the rudder servo turned the vehicle
    s = json.loads((out / "summary.json").read_text())
    assert s["failsafe"]["events"] == [] == ref.summary["failsafe_events"]
    assert "failsafe: none" in r.stdout
    sv = s["servo"]
    ap, pl, node = sv["autopilot_link"], sv["plant_link"], sv["node"]
    assert ap["sent"] == 4000 and not ap["conflict"]
    assert pl["missed_status"] == 0 and pl["rudder_missed_status"] == 0, pl
    assert "rudder" in node and node["rudder"]["state"] != 0
    if protocol == "dbc":
        assert ap["rudder_conflict_foreign_cmd"] == 0 and ap["rudder_conflict_status_counter"] == 0
        sent = [ln for ln in (out / "servo" / "can.log").read_text().splitlines()
                if " 182#" in ln and ln.endswith(" T")]
        assert len(sent) == 4000  # the servo sent one RUD_STATUS a step
    else:
        assert ap["rudder_conflict_status_tid"] == 0 and node["rudder"]["actuator_id"] == 2
    print(f"3-D SIL with the {protocol} servo: {wall:.1f} s wall")


def test_jammed_rudder_through_the_sil_surfaces_the_vehicle(tmp_path) -> None:
    """A rudder jammed at +20 deg from t = 5 s (hidden: the servo reports no fault): the
    supervisor's RUDDER_FOLLOW trips within FS_SRV_ERR_S and a step, SURFACE brings the vehicle
    up to FS_SURF_Z_M over a flat seabed 25 m down (bottom following 18 m above it: the
    set-point 7 m), no collision; the run is run3's with that fault, byte for byte."""
    out = tmp_path / "sil"
    dur = 32.0
    r = _sil(out, "--servo-fault=rudder:jam=20@5", "--seabed=flat2d", "--altitude=18",
             duration=dur)
    cols, data = read_log_csv(out / "log.csv")
    s = json.loads((out / "summary.json").read_text())
    ev = s["failsafe"]["events"]
    first = next(e for e in ev if e.startswith("FAILSAFE"))
    assert "RUDDER_FOLLOW" in first and "action SURFACE" in first, ev
    t_trip = float(first.split("t=")[1].split("s")[0])
    assert 5.0 < t_trip <= 5.0 + P.fs_srv_err_s + 0.1, first
    assert not [e for e in ev if "SERVO_" in e and "RUDDER" not in e], ev  # elevator healthy
    t, z = data[:, 0], data[:, cols.index("z")]
    up = np.flatnonzero(z <= P.fs_surf_z_m)
    assert up.size, f"never surfaced: z min {z.min():.2f} m"
    assert t_trip < t[up[0]] < dur
    assert any(e.startswith("SURFACED") for e in ev), ev
    assert np.all(z >= 0.0) and np.all(np.isfinite(data[:, :8]))
    assert s["collisions"] == 0 and "COLLISION" not in r.stdout + r.stderr
    late = t > 5.0 + 2.0  # the true rudder: jammed at +20 deg whatever it is told
    assert np.allclose(np.degrees(data[late, cols.index("rudder")]), 20.0, atol=0.01)
    spec = spec3_from_scenario(Scenario(model="6dof", path=PATH, duration_s=dur, servo=True,
                                        seabed="flat2d", altitude_m=18.0))
    spec.servo_faults = (Fault("jam", 20.0, 5.0, pair="rudder"),)
    ref = run3(link_scenario3(spec))
    assert np.array_equal(data, ref.data, equal_nan=True)
    assert ref.summary["failsafe_events"] == ev


@pytest.mark.parametrize("argv, why", [
    (["sim_plant.processes.sil", "--servo", "--servo-fault=rudder:jam=20@5", "--duration=1"],
     "a rudder fault needs the rudder pair"),
    (["sim_plant.processes.sil", "--model=6dof", f"--path={PATH}", "--servo",
      "--servo-fault=rudder:wobble@5", "--duration=1"], "unknown fault"),
    (["sim_plant.processes.sil", "--model=6dof", f"--path={PATH}", "--servo",
      "--servo-protocol=dronecan", "--param=DC_ACT_ID_R=1", "--duration=1"], "DC_ACT_ID_R"),
    (["sim_plant.processes.servo_node", "--fault=rudder:stuck@1"], "--pairs 2"),
    (["sim_plant.processes.servo_node", "--pairs=2", "--protocol=dronecan",
      "--rudder-actuator-id=1"], "cannot share"),
    (["sim_plant.processes.servo_node", "--pairs=3"], "--pairs"),
])
def test_bad_two_pair_servo_input_is_one_line_and_exit_2(tmp_path, argv, why) -> None:
    if argv[0].endswith(".sil"):
        argv = [*argv, f"--out={tmp_path / 'o'}"]
    r = subprocess.run([PY, "-m", *argv], capture_output=True, text=True, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and why in lines[0], r.stderr
