"""The 3-D SIL (issue 24): ``auv-sil --model 6dof`` (auv-autopilot flying cycle3, auv-plant the
6-DOF plant, the full pose in ODOMETRY, both fin pairs on the link) in lockstep equals the
in-process ``closed_loop3.run3`` of the same scenario through the link's float32 encoding,
byte for byte; a malformed 6-DOF ODOMETRY is counted and dropped and the vehicle flies on."""

from __future__ import annotations

import json
import math
import subprocess
import time

import numpy as np
import pytest

from autopilot.record import read_log_csv
from autopilot.record3 import LOG3_COLUMNS
from autopilot.runtime import mavlink_codec as codec
from sim_plant.closed_loop3 import run3
from sim_plant.link import link_scenario3
from sim_plant.run_spec import spec3_from_scenario
from sim_plant.scenario import Scenario
from tests.support.sil_util import PY, Peer, wait_file

PATH = "lawnmower:2,40,25,10"
SIL = [PY, "-m", "sim_plant.processes.sil", "--model=6dof", f"--path={PATH}", "--duration=40"]
BOTTOM = ["--seabed=rough2d", "--altitude=5", "--range-model=ardusub"]
M = codec.mavlink


def _reference(bottom: bool):
    kw = {"model": "6dof", "path": PATH, "duration_s": 40.0}
    if bottom:
        kw.update(seabed="rough2d", altitude_m=5.0, ranges={"model": "ardusub"})
    return run3(link_scenario3(spec3_from_scenario(Scenario(**kw))))


@pytest.mark.parametrize("bottom, core", [(False, "c"), (True, "python")],
                         ids=["path-c-core", "rough2d-altitude5"])
def test_3d_sil_equals_the_in_process_run3(tmp_path, bottom: bool, core: str) -> None:
    """The SIL's merged log equals the in-process run3 (the Python core) byte for byte; on the
    path alone auv-autopilot flies the C core (``--core c``): C equals Python in 3-D through the
    whole chain."""
    out = tmp_path / "sil"
    extra = [*(BOTTOM if bottom else ["--no-plots"]), f"--core={core}"]
    t0 = time.monotonic()
    r = subprocess.run([*SIL, *extra, f"--out={out}"], capture_output=True, text=True,
                       timeout=120)
    wall_sil = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    t0 = time.monotonic()
    ref = _reference(bottom)
    wall_ref = time.monotonic() - t0
    cols, data = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG3_COLUMNS
    assert data.shape == ref.data.shape == (8000, len(LOG3_COLUMNS))
    assert np.array_equal(data, ref.data, equal_nan=True)  # bit for bit
    s = json.loads((out / "summary.json").read_text())
    assert s["model"] == "6dof" and s["cross_track_basis"] == "true"
    for k in ("cross_track_error_rms_m", "cross_track_error_max_m", "max_abs_roll_deg",
              "cross_track_error_legs_max_m", "cross_track_error_turns_max_m", "iae_z_e"):
        assert s[k] == ref.summary[k], k
    assert s["bad_input"]["total"] == 0 and s["runtime"]["nan_commands_blocked"] == 0
    assert "cross-track error RMS" in r.stdout and "failsafe: none" in r.stdout
    if bottom:
        assert s["collisions"] == 0 and s["altitude_error_rms_legs_m"] is not None
        assert "bottom (true altitude" in r.stdout
        for f in ("map.png", "view3d.png", "altitude_along_track.png", "fins3d.png"):
            assert (out / f).stat().st_size > 1000
    print(f"3-D SIL {wall_sil:.2f} s wall vs in-process run3 {wall_ref:.2f} s")


def test_3d_sil_takes_the_can_servo_of_both_pairs(tmp_path) -> None:
    """``--servo`` with ``--model 6dof`` is no longer refused: the in-process reference gets
    the CAN servo of both pairs and auv-servo is started with the rudder pair (the flights:
    tests/sil_can/test_sil_3d_servo.py)."""
    from sim_plant.processes.sil import build_parser, check_args
    from sim_plant.processes.sil_supervise import servo_argv

    argv = [*SIL[3:], "--servo", "--servo-protocol=dronecan", f"--out={tmp_path / 'x'}"]
    a = build_parser().parse_args(argv)
    scen, sc = check_args(a, argv)
    assert sc.servo is not None and sc.servo_protocol == "dronecan"
    sv = servo_argv(a, scen, tmp_path, 40.0)
    assert "--pairs=2" in sv and "--rudder-actuator-id=2" in sv and "--duration=40.0" in sv


H = 1.0 / 200.0


def _sample(peer: Peer, k: int, bad: str = "") -> bytes:
    """Fin status and a 6-DOF ODOMETRY of sample k on the first leg (``bad``: nan_q,
    nonunit_q, nan_y: that field malformed)."""
    tu = codec.time_usec_of(k, H)
    x, y = 1.5 * k * H, 2.0  # 2 m off the first leg: the rudder steers back
    msg = codec.odometry6_message(tu, x, y, 17.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    if bad == "nan_q":
        msg.q = [math.nan] * 4
    elif bad == "nonunit_q":
        msg.q = [0.9, 0.1, 0.1, 0.1]
    elif bad == "nan_y":
        msg.y = math.nan
    return peer.pack(codec.fin_status2_message(tu, 0.0, 0.0)) + peer.pack(msg)


def test_malformed_6dof_odometry_is_counted_and_dropped(tmp_path, procs) -> None:
    out = tmp_path / "ap"
    ap = procs.start([PY, "-m", "autopilot.runtime.main", "--model=6dof", f"--path={PATH}",
                      "--duration=0.5", "--plant-port=0", "--gcs-port=0", "--arm",
                      "--timeout=30", f"--ready-file={out / 'ready.json'}", f"--out={out}"])
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    plant = Peer()
    bad = {20: "nan_q", 21: "nonunit_q", 22: "nan_y"}
    answers = {}
    for k in range(103):  # 100 valid samples: --duration 0.5 s of steps
        plant.raw(_sample(plant, k, bad.get(k, "")), addr)
        tu = codec.time_usec_of(k, H)
        m, _ = plant.wait_for(lambda m, tu=tu: m.get_type() == "HIL_ACTUATOR_CONTROLS"
                              and m.time_usec == tu, 2.0)
        assert m is not None, k  # every sample is answered, the malformed ones too
        answers[k] = (m.controls[0], m.controls[1])
    assert ap.wait(30) == 0, ap.stderr.read()
    assert all(math.isfinite(c) for v in answers.values() for c in v)
    assert any(abs(v[1]) > 0 for k, v in answers.items() if k > 30)  # the rudder flies
    s = json.loads((out / "summary.json").read_text())
    link = s["link"]["plant"]
    assert link["bad"]["invalid"] == 3 and link["invalid_samples_answered"] == 3
    assert s["runtime"]["nan_commands_blocked"] == 0 and s["model"] == "6dof"
    cols, rows = read_log_csv(out / "log.csv")
    assert tuple(cols) == LOG3_COLUMNS and len(rows) == 100  # the three dropped: no row
    assert np.isfinite(rows[:, cols.index("rudder_c")]).all()
    assert np.isfinite(rows[:, cols.index("delta_c")]).all()
