"""issue #22 item 13: the ArrayCommand's command type (DC_CMD_TYPE) and its UNITLESS scaling
(DC_CMD_SCALE_DEG), checked on the fin angle the servo applies, not only on the bytes."""

from __future__ import annotations

import functools
import math

import dronecan
import numpy as np
import pytest
from dronecan import transport

from autopilot.params import Params
from autopilot.runtime import dronecan_codec as dc
from autopilot.runtime.dronecan_link import DronecanLink
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models import servo_chain
from sim_plant.models.servo_chain import DronecanChain
from sim_plant.processes.servo_node import ServoConfig

H = 0.005
ACT = dronecan.uavcan.equipment.actuator.Command()
#: float16 carries 11 significant bits: the relative step near a value v is at most 2^-11
F16_REL = 2.0 ** -11


def _decoded(frames) -> tuple[int, float]:
    """(command_type, command_value) of a one-command ArrayCommand, decoded by pydronecan."""
    tm = transport.TransferManager()
    got = None
    for m in frames:
        got = tm.receive_frame(transport.Frame(m.arbitration_id, m.data)) or got
    tr = transport.Transfer()
    tr.from_frames(got)
    c = tr.payload.commands[0]
    return int(c.command_type), float(c.command_value)


def test_command_type_constants_are_the_dsdl_ones() -> None:
    assert dc.COMMAND_TYPE_UNITLESS == ACT.COMMAND_TYPE_UNITLESS == 0
    assert dc.COMMAND_TYPE_POSITION == ACT.COMMAND_TYPE_POSITION == 1


def test_default_is_position_as_the_golden_logs_record() -> None:
    p = Params()
    assert int(p.dc_cmd_type) == dc.COMMAND_TYPE_POSITION and p.dc_cmd_scale_deg == 30.0


def test_unitless_frames_carry_the_angle_over_the_scale() -> None:
    """UNITLESS: value = angle / DC_CMD_SCALE_DEG, clipped to [-1, 1] (counted), as
    ArduPilot's and PX4's [-1, 1] outputs; pydronecan reads command_type 0."""
    link = DronecanLink(None, lockstep=True, command_type=dc.COMMAND_TYPE_UNITLESS,
                        unitless_deg=25.0)
    sent = link.send_command(math.radians(10.0), 0.0, step=0)
    typ, val = _decoded([m for m in link.last_frames if (m.arbitration_id >> 8) & 0xFFFF == 1010])
    assert typ == 0 and val == pytest.approx(10.0 / 25.0, rel=F16_REL)
    assert math.degrees(sent) == pytest.approx(10.0, rel=F16_REL)  # the value sent, in rad
    link.send_command(math.radians(40.0), H, step=1)  # beyond the scale: +1, counted
    typ, val = _decoded(link.last_frames)
    assert (typ, val, link.clipped) == (0, 1.0, 1)


@pytest.mark.parametrize("bad", [dict(command_type=2), dict(command_type=0, unitless_deg=0.0),
                                 dict(command_type=0, unitless_deg=math.nan)])
def test_bad_command_type_or_scale_is_refused(bad) -> None:
    with pytest.raises(ValueError):
        DronecanLink(None, lockstep=True, **bad)


@pytest.mark.parametrize("scale", [30.0, 20.0])
def test_unitless_servo_applies_the_commanded_angle(scale) -> None:
    """The in-process chain with DC_CMD_TYPE = 0: the angle the servo takes as its command
    (its model's ``cmd``) equals the autopilot's command to the float16 quantisation, over
    the whole range, and the fin gets there."""
    p = Params().replace(dc_cmd_type=0, dc_cmd_scale_deg=scale)
    ch = DronecanChain(ServoConfig(limit_deg=30.0), H, params=p)
    assert ch.node.command_type == dc.COMMAND_TYPE_UNITLESS and ch.node.unitless_deg == scale
    angles = np.linspace(-scale, scale, 41)
    for k, a in enumerate(angles):
        ch.step(k, math.radians(float(a)))
        assert ch.model.cmd == pytest.approx(min(30.0, max(-30.0, a)),
                                             abs=scale * F16_REL + 1e-9), (k, a)
    k0 = len(angles)
    for k in range(k0, k0 + 400):  # hold 12 deg for 2 s: the fin settles on it
        fin = ch.step(k, math.radians(12.0))
    assert math.degrees(fin) == pytest.approx(12.0, abs=0.02)
    assert ch.node.stats["wrong_command_type"] == 0


def test_unitless_flight_equals_position_flight_to_the_quantisation() -> None:
    """The vehicle: Case I flown with the DroneCAN servo commanded UNITLESS flies as with
    POSITION: the fin angles differ by the float16 quantisation only (0.015 deg)."""
    runs = {}
    for typ in (1, 0):
        runs[typ] = run(RunSpec(duration_s=2.0, servo=ServoConfig(), servo_protocol="dronecan",
                                params={"DC_CMD_TYPE": typ}, supervise=True))
        assert runs[typ].summary["failsafe_events"] == [], runs[typ].summary
    cols = list(runs[0].columns)
    d = np.abs(runs[0].data[:, cols.index("delta")] - runs[1].data[:, cols.index("delta")])
    assert np.degrees(d.max()) < 0.05, np.degrees(d.max())
    assert np.degrees(np.abs(runs[0].data[:, cols.index("delta")]).max()) > 5.0  # it moved


def test_servo_configured_for_position_refuses_unitless_and_the_autopilot_fails_safe(
        monkeypatch) -> None:
    """A mismatch (the autopilot sends UNITLESS, the servo expects POSITION) is not silently
    wrong: the servo takes no command of another type (counted ``wrong_command_type``; it
    holds its safe angle and reports health WARNING), the autopilot sees the fin not
    following and raises SERVO_FOLLOW; no NaN command."""
    monkeypatch.setattr(servo_chain, "DronecanChain",
                        functools.partial(DronecanChain, servo_command_type=1))
    seen = {}
    real_init = DronecanChain.__init__

    def spy(self, *a, **kw):
        real_init(self, *a, **kw)
        seen["chain"] = self

    monkeypatch.setattr(DronecanChain, "__init__", spy)
    r = run(RunSpec(duration_s=3.0, servo=ServoConfig(), servo_protocol="dronecan",
                    params={"DC_CMD_TYPE": 0}, supervise=True))
    ch = seen["chain"]
    assert ch.node.command_type == dc.COMMAND_TYPE_POSITION
    assert ch.node.stats["wrong_command_type"] == 600
    cols = list(r.columns)
    assert np.abs(r.data[:, cols.index("delta")]).max() == 0.0  # the fin never moved
    assert np.isfinite(r.data[:, cols.index("delta_c")]).all()
    ev = [e for e in r.summary["failsafe_events"] if "SERVO_FOLLOW" in e]
    assert ev, r.summary["failsafe_events"]
    assert ch.autopilot.node is not None and ch.autopilot.node.health == dc.HEALTH_WARNING
