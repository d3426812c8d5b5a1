"""A 3-D vehicle whose rudder servo fails surfaces (issue 24): the in-process 3-D loop with both
fin pairs behind CAN servos (:mod:`sim_plant.models.servo_chain`, the DBC and the DroneCAN
profile, one servo model per pair), a fault on the rudder pair only.

* a rudder jammed at +20 deg from t = 12 s (a hidden fault: RUDDER_FOLLOW; with the servo's
  fault bits reported: RUDDER_FAULT first). The supervisor's SURFACE action commands the rudder
  neutral, but a jammed rudder cannot be neutralised: the vehicle turns on at the jam's yaw rate
  while it climbs. What is asserted is what it does: it reaches the surface (z <= FS_SURF_Z_M)
  within a bounded time, its pitch stays within FS_PITCH_DEG, its roll within FS_ROLL_DEG, it
  never hits anything (open water, z >= 0), and it circles (the heading turns more than a full
  turn after the jam): the track is a climbing circle, not the survey line;
* a rudder servo that stops reporting at t = 12 s (``silent``): RUDDER_SILENT, then the same
  surfacing (the rudder itself still obeys the neutral command).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.params import Params
from autopilot.path3d import Lawnmower
from sim_plant.closed_loop3 import RunSpec3, run3
from sim_plant.models.servo_model import Fault, ServoConfig

T_FAULT = 12.0
#: the survey lines' depth [m]: shallow, so that the surfacing is short
DEPTH_M = 10.0
#: the vehicle is at the surface within this long after the fault [s] (it flies from 10 m
#: depth at the SURFACE action's climb)
SURFACE_WITHIN_S = 60.0
P = Params({})


def _fly(protocol: str, fault: Fault, report: bool = False):
    res = run3(RunSpec3(Lawnmower(2, 60.0, 45.0, 20.0, DEPTH_M),
                        servo=ServoConfig(report_faults=report), servo_faults=(fault,),
                        servo_protocol=protocol, duration_s=T_FAULT + SURFACE_WITHIN_S + 2.0))
    cols = list(res.columns)
    return res, {name: res.data[:, cols.index(name)] for name in
                 ("t", "z", "theta", "phi", "psi", "rudder", "rudder_c")}


def _assert_surfaces(res, c) -> None:
    t, z = c["t"], c["z"]
    up = np.flatnonzero(z <= P.fs_surf_z_m)
    assert up.size, f"never surfaced: z min {z.min():.2f} m"
    t_up = t[up[0]]
    assert T_FAULT < t_up <= T_FAULT + SURFACE_WITHIN_S, t_up
    assert any(e.startswith("SURFACED") for e in res.summary["failsafe_events"])
    assert np.all(np.isfinite(res.data[:, :8])), "a NaN in the state or the commands"
    assert np.all(z >= 0.0), "above the water: the plant left its domain"
    assert np.degrees(np.abs(c["theta"])).max() <= P.fs_pitch_deg, "pitch beyond FS_PITCH_DEG"
    assert np.degrees(np.abs(c["phi"])).max() <= P.fs_roll_deg, "roll beyond FS_ROLL_DEG"
    assert not res.summary.get("collision_t"), "a collision"
    assert not any("COLLISION" in e for e in res.summary.get("bottom_events", []))


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
@pytest.mark.parametrize("report", [False, True], ids=["hidden", "fault_bits"])
def test_jammed_rudder_surfaces_the_vehicle_while_it_circles(protocol: str, report: bool) -> None:
    res, c = _fly(protocol, Fault("jam", 20.0, T_FAULT, pair="rudder"), report)
    ev = res.summary["failsafe_events"]
    first = next(e for e in ev if e.startswith("FAILSAFE"))
    want = "RUDDER_FAULT" if report else "RUDDER_FOLLOW"
    assert want in first and "action SURFACE" in first, ev
    t_trip = float(first.split("t=")[1].split("s")[0])
    assert T_FAULT <= t_trip <= T_FAULT + 2.0, first  # within the NodeStatus period / FS_SRV_ERR_S
    _assert_surfaces(res, c)
    after = c["t"] > t_trip + 1.0
    assert np.all(np.abs(c["rudder_c"][after]) < 1e-12), "SURFACE commands the rudder neutral"
    late = c["t"] > T_FAULT + 2.0  # the true rudder: jammed at +20 deg whatever it is told
    assert np.allclose(np.degrees(c["rudder"][late]), 20.0, atol=0.01)
    # ... but the jammed rudder turns the vehicle on: more than a full circle while it climbs
    psi = np.unwrap(c["psi"][c["t"] >= T_FAULT])
    assert abs(psi[-1] - psi[0]) > 2 * math.pi, math.degrees(psi[-1] - psi[0])


@pytest.mark.parametrize("protocol", ["dbc", "dronecan"])
def test_silent_rudder_servo_is_rudder_silent_and_surfaces(protocol: str) -> None:
    res, c = _fly(protocol, Fault("silent", None, T_FAULT, pair="rudder"))
    ev = res.summary["failsafe_events"]
    first = next(e for e in ev if e.startswith("FAILSAFE"))
    assert "RUDDER_SILENT" in first and "action SURFACE" in first, ev
    t_trip = float(first.split("t=")[1].split("s")[0])
    assert T_FAULT < t_trip <= T_FAULT + P.fs_srv_tmo_s + 0.05, first
    _assert_surfaces(res, c)
    # the elevator's servo is healthy: no SERVO_* trigger
    assert not any("SERVO_" in e for e in ev), ev
