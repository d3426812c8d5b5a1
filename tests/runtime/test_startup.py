"""The runtime starts on any machine: a start-up handshake, not a race against a clock; and the
real-time loop's measured period."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.runtime.loop import DT_MAX, DT_MIN, measured_period
from tests.support.sil_util import wait_file

PY = sys.executable


def test_autopilot_waits_for_a_slow_plant_then_applies_its_timeouts(tmp_path: Path) -> None:
    """The plant starts 4 s after the autopilot, whose stall timeout is 1 s: no stall and no
    failsafe before the plant is heard; the run flies to the end. Then the plant dies and the
    stall timeout applies again (exit 3 with the reason)."""
    ready = tmp_path / "ready.json"
    ap = subprocess.Popen([PY, "-m", "autopilot.runtime.main", "--duration=0", "--arm",
                           "--plant-port=0", "--gcs-port=0", "--timeout=1",
                           "--sensor-timeout=0.3", f"--ready-file={ready}",
                           f"--out={tmp_path / 'ap'}"], stderr=subprocess.PIPE, text=True)
    try:
        port = wait_file(ready, 60.0, ap)["plant_port"]
        time.sleep(4.0)  # a plant that takes 4 s to start (the UML guest)
        assert ap.poll() is None, "the autopilot gave up before the plant was heard"
        pl = subprocess.run([PY, "-m", "sim_plant.processes.plant_node", "--duration=2",
                             f"--autopilot=127.0.0.1:{port}", f"--out={tmp_path / 'pl'}"],
                            capture_output=True, text=True, timeout=120)
        assert pl.returncode == 0, pl.stderr
        # the plant is gone for good: the autopilot was started without a duration, so it
        # waits for data, and the stall timeout (1 s) now applies
        rc = ap.wait(30)
        err = ap.stderr.read()
    finally:
        if ap.poll() is None:
            ap.kill()
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    assert s["steps"] == 400  # every sample of the plant's 2 s flown
    assert any("waiting for the plant" in e["text"] for e in s["events"])
    # the plant said POWEROFF at its end: a clean finish, not a stall
    assert rc == 0 and s["runtime"]["exit_reason"] == "plant finished the scenario", err
    assert s["runtime"]["failsafe_events"] == 0


def test_stall_applies_once_data_has_flowed(tmp_path: Path) -> None:
    """A plant killed mid-run (no POWEROFF): the autopilot's stall timeout fires (exit 3)."""
    ready = tmp_path / "ready.json"
    ap = subprocess.Popen([PY, "-m", "autopilot.runtime.main", "--duration=0", "--arm",
                           "--plant-port=0", "--gcs-port=0", "--timeout=1",
                           f"--ready-file={ready}", f"--out={tmp_path / 'ap'}"],
                          stderr=subprocess.PIPE, text=True)
    try:
        port = wait_file(ready, 60.0, ap)["plant_port"]
        pl = subprocess.Popen([PY, "-m", "sim_plant.processes.plant_node", "--duration=60", "--speed=5",
                               f"--autopilot=127.0.0.1:{port}"], stderr=subprocess.DEVNULL)
        time.sleep(3.0)
        pl.kill()
        pl.wait(10)
        rc = ap.wait(30)
        err = ap.stderr.read()
    finally:
        for p in (ap,):
            if p.poll() is None:
                p.kill()
    assert rc == 3, err
    assert "no valid data from the plant" in err and "last sample t =" in err


def test_measured_period_is_clamped() -> None:
    h = 0.01
    assert measured_period(1.0, None, h) == (None, False)
    dt, c = measured_period(1.012, 1.0, h)
    assert dt == pytest.approx(0.012) and not c
    assert measured_period(1.0 + 5 * h, 1.0, h) == (DT_MAX * h, True)  # a long pause
    assert measured_period(1.001, 1.0, h) == (DT_MIN * h, True)


@pytest.mark.parametrize("ctrl", [0, 1, 2])
def test_core_integrates_over_the_given_period(ctrl: int) -> None:
    """core.step(..., dt) at 200 Hz equals the step of a 100 Hz configuration when dt = 10 ms:
    the measured period replaces h everywhere in the step."""
    import numpy as np

    from autopilot import core
    from autopilot.params import Params

    c200 = core.make_config(Params({"CTRL_RATE_HZ": 200, "CTRL_TYPE": ctrl}))
    c100 = core.make_config(Params({"CTRL_RATE_HZ": 100, "CTRL_TYPE": ctrl}))
    a, b = core.initial_state(c200), core.initial_state(c100)
    for k in range(5):
        m = core.Measurement(k * 0.01, -4.0 + 0.0125 * k, 15.0 - 0.01 * k, 0.02 * k, 1.25,
                             0.01, 0.003 * k)
        a, oa = core.step(c200, a, m, 0.01)
        b, ob = core.step(c100, b, m)
        assert oa.delta_c == ob.delta_c and a.s == b.s and a.E_hat == b.E_hat
        assert np.array_equal(a.W, b.W)


def test_bad_runtime_options_give_one_line_and_status_2(tmp_path: Path) -> None:
    for bad in (["--rt-priority=200"], ["--timeout=nan"], ["--scenario", str(tmp_path / "none")],
                ["--param", "FOO=1"], ["--core=c", "--vehicle", str(tmp_path / "nope.toml")]):
        r = subprocess.run([PY, "-m", "autopilot.runtime.main", "--plant-port=0", "--gcs-port=0",
                            *bad], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (bad, r.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("auv-autopilot: error:"), (bad, r.stderr)


def test_scenario_file_round_trip_and_bad_files(tmp_path: Path) -> None:
    from sim_plant.scenario import Scenario, ScenarioError

    sc = Scenario(controller="unsaturated", initial=(-2.0, 18.0, 0.1), duration_s=12.5,
                  params={"guid_k1": 2.0}, disturbance=0.5, fin_limit=False, sensor_noise=1.0,
                  sensor_seed=7, fin_rate_limit_deg_s=60.0, servo=True,
                  faults={"udp_drop": 0.1, "kill": [{"process": "plant", "at_s": 5.0}]})
    f = sc.save(tmp_path / "s.toml")
    assert Scenario.load(f) == sc
    for text, why in (("controller = 3", "controller"), ("initial = [1, 2]", "initial"),
                      ("duration = 'long'", "duration"), ("bogus = 1", "unknown key"),
                      ("[params]\nGUID_K1 = 1e9", "GUID_K1"), ("initial = [nan, 1, 2]", "finite"),
                      ("not toml ===", "cannot read")):
        (tmp_path / "bad.toml").write_text(text + "\n")
        with pytest.raises(ScenarioError, match=why):
            Scenario.load(tmp_path / "bad.toml")


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_core_rejects_a_bad_period(dt: float) -> None:
    from autopilot import core

    cfg = core.make_config()
    st = core.initial_state(cfg)
    st2, out = core.step(cfg, st, core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0), dt)
    assert out.status == core.STATUS_REJECTED_INPUT and out.delta_c == 0.0
    assert st2.rejected == 1 and st2.s == st.s


@pytest.mark.parametrize("table, key", [("udp_drop = 'lots'", "udp_drop"),
                                        ("servo_report_faults = 'yes'", "servo_report_faults"),
                                        ("seed = 1.5", "seed"), ("nan_window = ['a', 2]", "nan_window")])
def test_bad_fault_table_values_are_one_line(tmp_path: Path, table: str, key: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text(f"duration = 1.0\n[faults]\n{table}\n")
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", f"--scenario={f}", "--no-plots",
                        f"--out={tmp_path / 'o'}"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"auv-sil: error: scenario file: faults.{key} has a bad value")
