"""Issue #22 item 5: the fin cannot be taken over on CAN (docs/can-security.md, docs/dronecan.md).

A second commander on the bus latches the servo's SAFE state (it ignores every command and
drives the fin to its conflict angle, ``--conflict-angle``, default +5 deg); the autopilot
raises SERVO_CONFLICT (its own id used by another node, a forged servo Status) and surfaces.
Checked on the vehicle: the fin the plant applies (``delta``), z(t), theta(t), flown on the
in-process lockstep chains with the spoofers of :mod:`sim_plant.processes.harness.faults` (the attack
suite's measurements, tools/attacks/can.py)."""

from __future__ import annotations

import importlib
import math
import pathlib

import pytest

from sim_plant.models.servo_chain import DronecanChain, ServoChain
from sim_plant.processes.harness.faults import CanSpoof, DronecanSpoof
from sim_plant.processes.servo_node import ServoConfig

ROOT = pathlib.Path(__file__).resolve().parents[2]
A = importlib.import_module("tools.attacks.can")  # the attack suite's CAN probes

N = 100_000  # "until the end of the run"


def _z_at(res, t: float) -> float:
    c = res.columns
    i = int(round(t / 0.005))
    return float(res.data[i, c.index("z")])


@pytest.mark.parametrize("name,spoof,proto,deg,t_sp", [
    ("dbc tracking s+1", CanSpoof("same_step", at_s=10.6, count=N, angle_deg=28.0), "dbc",
     28.0, 10.6),
    ("dronecan own id, tid + 16", DronecanSpoof("own_id", at_s=12.0, count=N), "dronecan",
     28.0, 12.0),
    ("dronecan foreign node first", DronecanSpoof("foreign_first", at_s=0.0, count=1060),
     "dronecan", 28.0, 0.0),
])
def test_a_second_commander_gets_the_fin_for_no_more_than_two_steps(name, spoof, proto, deg,
                                                                   t_sp) -> None:
    """Before: the spoofer held the fin at its 28 deg for 49.4 s (DBC, from 10.6 s of a 60 s
    run), 48.0 s (DroneCAN own id), 5.3 s (a foreign node first) while the autopilot commanded
    otherwise; the vehicle dove to 41-44 m. Now: SERVO_CONFLICT within 2 steps, the fin at
    the spoofer's angle for at most 2 steps, the vehicle climbs and never loops."""
    res, _wall = A.fly(spoof, proto, duration_s=30.0)
    f = A.figures_of(res, deg, t_sp)
    assert f.held_s <= A.HELD_BOUND_S, (name, f)
    assert f.failsafe is not None and "SERVO_CONFLICT" in f.failsafe, (name, f)
    assert f.failsafe_delay_s <= A.FAILSAFE_BOUND_S, (name, f)
    assert f.max_theta_deg < A.LOOP_DEG, (name, f)
    # the fin the plant applies goes to the servo's conflict angle and stays there
    c = res.columns
    fin = res.data[:, c.index("delta")] * 180 / math.pi
    t = res.data[:, c.index("t")]
    late = fin[t >= t_sp + 1.0]
    assert abs(late - 5.0).max() < 0.05, (name, late.min(), late.max())
    assert f.z_end_m < _z_at(res, t_sp) - 1.0, (name, f)  # climbing


def test_a_forged_servo_status_is_a_conflict_for_the_autopilot() -> None:
    """DroneCAN Status forged from the servo's node id, each step's transfer id, 28 deg.
    Before: the autopilot saw nothing (no failsafe in 60 s). Now: the genuine Status of the
    same transfer id with other content is a second source: SERVO_CONFLICT at the next step,
    and the autopilot (whose servo still obeys it) surfaces the vehicle under its own control."""
    res, _wall = A.fly(DronecanSpoof("status", at_s=12.0, count=N), "dronecan", duration_s=30.0)
    f = A.figures_of(res, 28.0, 12.0)
    assert f.failsafe is not None and "SERVO_CONFLICT" in f.failsafe, f
    assert f.failsafe_delay_s <= A.FAILSAFE_BOUND_S, f
    assert f.max_theta_deg < A.LOOP_DEG and f.z_end_m < _z_at(res, 12.0) - 1.0, f


def test_chain_servo_latches_safe_and_reports_it_on_both_profiles() -> None:
    """The servo's side, on the chains: SAFE latched (STATE 2 on DBC; NodeStatus CRITICAL and
    vendor bit 0x04 on DroneCAN), every command ignored after it, every step still answered
    (the plant keeps lockstep), the fin at the conflict angle."""
    h = 0.005
    ch = ServoChain(ServoConfig(), h, (CanSpoof("far_step", at_s=0.5, angle_deg=30.0),))
    for k in range(400):
        a = ch.step(k, math.radians(-20.0))
        assert a is not None, k
    assert ch.node.summary()["safe"] == {"latched": True, "t_s": pytest.approx(0.5),
                                         "reason": "far_step"}
    assert ch.plant.status.state == 2 and ch.plant.status.tracked_deg == 5.0
    assert abs(math.degrees(a) - 5.0) < 0.01 and ch.autopilot.conflict
    dc = DronecanChain(ServoConfig(), h, (DronecanSpoof("foreign_first", at_s=0.5),))
    for k in range(400):
        a = dc.step(k, math.radians(-20.0))
        assert a is not None, k
    assert dc.node.summary()["safe"]["latched"] and abs(math.degrees(a) - 5.0) < 0.05
    assert dc.autopilot.node.health == 3 and dc.autopilot.node.vendor_code & 4
    assert dc.autopilot.conflict and dc.autopilot.counts["conflict_servo_safe"] >= 1


def test_commands_before_arming_take_no_ownership() -> None:
    """DBC: a second stream while the servo was never enabled (ENABLE = 0 only) is no takeover:
    no SAFE latch; once enabled, a conflict latches it."""
    h = 0.005
    ch = ServoChain(ServoConfig(), h, (CanSpoof("far_step", at_s=0.1),
                                       CanSpoof("far_step", at_s=1.0)))
    for k in range(100):  # disarmed: ENABLE = 0
        ch.autopilot.send_command(0.0, k * h, step=k, enable=False)
        ch.wire.sent.clear()
        for s in ch.spoofs:
            for m in s.frames(k, ch.autopilot, h, ch.sent):
                ch.node.handle_lockstep(m, k * h)
        ch.node.handle_lockstep(ch.autopilot.last_frame, k * h)
    assert ch.node.guard.counts["conflicts"] >= 1
    assert not ch.node.summary()["safe"]["latched"]
    for k in range(100, 300):
        assert ch.step(k, math.radians(3.0)) is not None
    assert ch.node.summary()["safe"]["latched"]


def test_with_a_key_every_forged_frame_is_refused_and_no_safe_latch() -> None:
    """``--can-key``: the tracking spoofer's frames carry no valid authenticator: all refused
    (3880 of 3880 over 30 s), the fin never at the spoofer's angle, the servo keeps obeying
    the autopilot (no SAFE: nothing forged ever reached the command acceptance)."""
    forged, refused, held, safe = A.key_attack()
    assert forged > 3000 and refused == forged and held == 0 and not safe
