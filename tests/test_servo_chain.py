"""The CAN servo path in process (sim_plant.servo_chain): quantisation, servo model, and the
servo failsafes seen by the supervisor with the expected-angle monitor."""

from __future__ import annotations

import math

import pytest

from autopilot.supervisor import fin_reference
from sim_plant.closed_loop import RunSpec, run
from sim_plant.servo_chain import ServoChain
from sim_plant.servo_node import Fault, ServoConfig


def test_chain_quantises_to_the_protocol_grid_and_lags() -> None:
    ch = ServoChain(ServoConfig(lambda_s=0.1, limit_deg=30.0), 0.005)
    a = ch.step(0, math.radians(10.0))
    exact = 10.0 * (1 - math.exp(-0.05))
    assert math.degrees(a) == pytest.approx(round(exact, 2), abs=1e-9)
    # the command itself goes out on the 0.01 deg grid
    assert ch.autopilot.last_cmd_deg == 10.0
    ch.step(1, math.radians(12.3456))
    assert ch.autopilot.last_cmd_deg == 12.35


def test_fin_reference_is_the_exact_lag() -> None:
    x = fin_reference(0.0, 0.2, 0.1, 0.1, 0.5)
    assert x == pytest.approx(0.2 * (1 - math.exp(-1)), rel=1e-15)
    assert fin_reference(0.0, 3.0, 10.0, 0.1, 0.5) == pytest.approx(0.5)


def test_in_process_servo_flies_case_i_like_the_plant_lag() -> None:
    a = run(RunSpec(duration_s=60.0)).summary
    b = run(RunSpec(duration_s=60.0, servo=ServoConfig())).summary
    assert b["finite"] and abs(b["settle_time_s"] - a["settle_time_s"]) < 0.1
    assert abs(b["final_z_e"]) < 0.01


@pytest.mark.parametrize("kind,trig,latest", [("stuck", "SERVO_FOLLOW", 1.5),
                                              ("silent", "SERVO_SILENT", 0.25),
                                              ("slow", "SERVO_FOLLOW", 1.5)])
def test_servo_faults_raise_their_failsafe_in_time(kind, trig, latest) -> None:
    t0 = 30.0
    r = run(RunSpec(duration_s=40.0, servo=ServoConfig(), servo_faults=(Fault(kind, None if kind != "slow" else 5.0, t0),),
                     supervise=True))
    ev = [e for e in r.summary["failsafe_events"] if f"FAILSAFE {trig}" in e]
    assert ev, r.summary["failsafe_events"]
    t = float(ev[0].split("t=")[1].split("s")[0])
    assert t0 < t <= t0 + latest


def test_healthy_servo_raises_nothing_even_when_the_command_chatters() -> None:
    r = run(RunSpec(duration_s=60.0, servo=ServoConfig(), supervise=True))
    assert r.summary["failsafe_events"] == []
