"""The CAN servo path in process (sim_plant.models.servo_chain): quantisation, servo model, and the
servo failsafes seen by the supervisor with the expected-angle monitor."""

from __future__ import annotations

import math

import pytest

from autopilot.params import preset_values
from autopilot.supervisor import fin_reference
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.servo_chain import ServoChain
from sim_plant.processes.servo_node import Fault, ServoConfig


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
    assert abs(b["final_z_e"] - a["final_z_e"]) < 0.002 and abs(b["final_z_e"]) < 0.03


@pytest.mark.parametrize("kind,trig,latest", [("stuck", "SERVO_FOLLOW", 1.5),
                                              ("silent", "SERVO_SILENT", 0.25),
                                              ("slow", "SERVO_FOLLOW", 1.5)])
def test_servo_faults_raise_their_failsafe_in_time(kind, trig, latest) -> None:
    """The supervisor's latency once the command disagrees with the fin: the paper's law,
    whose command moves at once (a smooth law's command may agree with a fin stuck near the
    trim for a while: test_stuck_fin_is_found_before_the_vehicle_strays)."""
    t0 = 30.0
    r = run(RunSpec(duration_s=40.0, servo=ServoConfig(), servo_faults=(Fault(kind, None if kind != "slow" else 5.0, t0),),
                     supervise=True, params=preset_values("paper")))
    ev = [e for e in r.summary["failsafe_events"] if f"FAILSAFE {trig}" in e]
    assert ev, r.summary["failsafe_events"]
    t = float(ev[0].split("t=")[1].split("s")[0])
    assert t0 < t <= t0 + latest


def test_healthy_servo_raises_nothing_even_when_the_command_chatters() -> None:
    r = run(RunSpec(duration_s=60.0, servo=ServoConfig(), supervise=True))
    assert r.summary["failsafe_events"] == []


# --- a second sender on the servo bus (docs/can-security.md) -----------------------------------

def _z(r):
    return r.data[:, r.columns.index("z")]


@pytest.mark.parametrize("kind", ["far_step", "replay"])
def test_one_spoofed_far_step_command_mid_run_leaves_the_vehicle_on_its_path(kind) -> None:
    """The probe's case at vehicle level: one forged FIN_CMD (STEP 10**6 ahead, +30 deg, the
    genuine sender's next counter; or a replay of the genuine command of 5 steps before) at
    15 s of Case I. The servo refuses it, the fin keeps following the genuine commands: z(t)
    is the unspoofed run's, bit for bit. Supervised, SERVO_CONFLICT fires at the next step.
    (Before: the servo took STEP 10**6 and refused every genuine command after it, the fin at
    +30 deg: the vehicle dove.)"""
    from sim_plant.processes.harness.faults import CanSpoof

    # the command guard alone (--on-conflict refuse); the default SAFE latch on a second
    # commander is tests/sil_can/test_can_takeover.py's
    refuse = ServoConfig(on_conflict="refuse")
    base = run(RunSpec(duration_s=30.0, servo=refuse))
    spoof = CanSpoof(kind, at_s=15.0)
    r = run(RunSpec(duration_s=30.0, servo=refuse, servo_faults=(spoof,)))
    assert (_z(r) == _z(base)).all()
    assert (r.data[:, r.columns.index("delta")] == base.data[:, base.columns.index("delta")]).all()
    s = run(RunSpec(duration_s=16.0, servo=ServoConfig(), servo_faults=(spoof,), supervise=True))
    ev = [e for e in s.summary["failsafe_events"] if "FAILSAFE SERVO_CONFLICT" in e]
    assert ev, s.summary["failsafe_events"]
    t = float(ev[0].split("t=")[1].split("s")[0])
    assert 15.0 <= t <= 15.0 + 0.0051, ev


def test_chain_counts_the_forged_frames_and_recovers_from_a_same_step_forgery() -> None:
    """Directly on the chain: a burst of 3 forged far-step frames, then 3 same-step forgeries
    (each wins its one step: unauthenticated, indistinguishable), then a forged status with
    a fault bit. Every genuine command after them is accepted again; every forgery counted."""
    from sim_plant.processes.harness.faults import CanSpoof

    h = 0.005
    spoofs = (CanSpoof("far_step", at_s=0.5, count=3), CanSpoof("same_step", at_s=1.0, count=3,
                                                                 angle_deg=-20.0),
              CanSpoof("status_fault", at_s=1.5))
    ch = ServoChain(ServoConfig(on_conflict="refuse"), h, spoofs)  # the guard alone
    angles = []
    for k in range(400):
        a = ch.step(k, math.radians(5.0))
        assert a is not None, k
        angles.append(math.degrees(a))
    g = ch.node.guard.counts
    assert ch.forged == 7
    assert g["far_step"] == 3 and g["same_seq"] == 3 and g["foreign_status"] == 1
    assert g["conflicts"] == 7 and g["adopted"] == 0
    assert ch.autopilot.conflict
    st = ch.autopilot.stats()
    assert st["conflict_foreign_cmd"] == 6 and st["conflict_status_counter"] == 1, st
    # the same-step forgeries moved the fin for 3 steps at most; it is back on 5 deg after
    assert max(abs(x - 5.0) for x in angles[300:]) < 0.05
    assert ch.node.summary()["stats"]["steps"] == 400


def test_stuck_fin_is_found_before_the_vehicle_strays() -> None:
    """The field law (smooth command): a fin stuck at t0 holds the trim of that instant; once the
    path turns, the command leaves the stuck fin and SERVO_FOLLOW latches (surface action)
    while the vehicle is still within 1 m of the path (true errors)."""
    t0 = 30.0
    r = run(RunSpec(duration_s=120.0, servo=ServoConfig(), supervise=True,
                    servo_faults=(Fault("stuck", None, t0),)))
    ev = [e for e in r.summary["failsafe_events"] if "FAILSAFE SERVO_FOLLOW" in e]
    assert ev, r.summary["failsafe_events"]
    t = float(ev[0].split("t=")[1].split("s")[0])
    cols = list(r.columns)
    d = r.data
    k = int(round(t / (d[1, 0] - d[0, 0])))
    assert t > t0 and abs(d[k, cols.index("z_e_true")]) < 1.0, (t, d[k, cols.index("z_e_true")])
