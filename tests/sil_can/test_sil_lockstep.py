"""auv-sil in lockstep reproduces the in-process closed loop through the link's encoding, and
is deterministic (byte-identical log.csv and autopilot.tlog)."""

from __future__ import annotations

import json
import os
import subprocess

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.record import LOG_COLUMNS
from autopilot.record import read_log_csv as read_csv
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from tests.support.sil_util import CASE_I, PY

SIL = [PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=60"]
EPOCH = 1767225600  # 2026-01-01 UTC: both runs' tlog epoch (the default is the start time)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("sil")
    outs = []
    for i, extra in enumerate((["--gcs-target=127.0.0.1:9"], ["--no-plots", "--gcs-target=127.0.0.1:9"])):
        out = d / f"run{i}"
        r = subprocess.run([*SIL, f"--out={out}", *extra], capture_output=True, text=True,
                           timeout=120, env=dict(os.environ, SOURCE_DATE_EPOCH=str(EPOCH)))
        assert r.returncode == 0, r.stderr
        outs.append((out, r.stdout))
    return outs


def test_sil_equals_in_process_run(two_runs):
    out, stdout = two_runs[0]
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                     duration_s=60.0)))
    cols, data = read_csv(out / "log.csv")
    assert tuple(cols) == LOG_COLUMNS
    assert data.shape == ref.data.shape == (12000, len(LOG_COLUMNS))
    assert np.array_equal(np.isnan(data), np.isnan(ref.data))
    diff = np.nan_to_num(np.abs(data - ref.data))
    assert diff.max() <= 1e-6, f"max difference {diff.max()}"
    # In fact the processes reproduce the encoded in-process run bit for bit.
    assert np.array_equal(data, ref.data, equal_nan=True)
    s = json.loads((out / "summary.json").read_text())
    assert s["settle_time_s"] == ref.summary["settle_time_s"]
    assert s["bad_input"]["total"] == 0 and s["finite"]
    assert "settle" in stdout and "real time" in stdout
    for f in ("path.png", "errors.png", "fin.png"):
        assert (out / f).stat().st_size > 1000


def test_two_lockstep_runs_are_byte_identical(two_runs):
    (a, _), (b, _) = two_runs
    assert (a / "log.csv").read_bytes() == (b / "log.csv").read_bytes()
    assert (a / "autopilot" / "log.csv").read_bytes() == (b / "autopilot" / "log.csv").read_bytes()
    # Epoch + simulation time stamps every tlog entry and telemetry is scheduled on simulation
    # time: with the same epoch, identical tlogs.
    assert (a / "autopilot" / "autopilot.tlog").read_bytes() == \
        (b / "autopilot" / "autopilot.tlog").read_bytes()
    assert (a / "plant" / "plant.tlog").read_bytes() == (b / "plant" / "plant.tlog").read_bytes()


def test_tlog_read_back(two_runs):
    out, _ = two_runs[0]
    conn = mavutil.mavlink_connection(str(out / "autopilot" / "autopilot.tlog"))
    counts: dict[str, int] = {}
    last_t = -1.0
    while (m := conn.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        assert m._timestamp - EPOCH >= last_t
        last_t = m._timestamp - EPOCH  # stamps: epoch + simulation time
    assert counts["ODOMETRY"] == 12000 and counts["HIL_ACTUATOR_CONTROLS"] == 12000
    assert counts["ACTUATOR_OUTPUT_STATUS"] == 12000
    assert 59 <= counts["HEARTBEAT"] <= 63  # 1 Hz to the GCS target + the plant's two
    assert 595 <= counts["ATTITUDE"] <= 601  # 10 Hz of simulation time
    assert abs(last_t - 60.0) < 0.01


def test_sil_with_the_c_core_equals_the_in_process_c_run(tmp_path):
    """auv-autopilot --core c flies the C core in the process: the SIL equals auv-sim run
    --core c through the link's encoding, bit for bit, and the scenario file handed to the
    children is the run's."""
    from autopilot.ccore import make_c_step
    from sim_plant.scenario import Scenario as ScenarioFile

    out = tmp_path / "c"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=5", "--core=c",
                        "--no-plots", "--quiet", f"--out={out}"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    sc = link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                duration_s=5.0))
    sc.step_fn = make_c_step
    ref = run(sc)
    _, data = read_csv(out / "log.csv")
    assert np.array_equal(data, ref.data, equal_nan=True)
    s = json.loads((out / "summary.json").read_text())
    assert s["runtime"]["core"] == "c"
    f = ScenarioFile.load(out / "scenario.toml")
    assert f.controller == "saturated" and f.initial == (-4.0, 15.0, 0.0) and f.duration_s == 5.0
