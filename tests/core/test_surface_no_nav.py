"""Issue 22 item 4: SURFACE without (some of) the navigation still takes the vehicle up, on what it
still has, judged on the vehicle (true z(t), theta(t)), in process (sim_plant.closed_loop with
the sensor model's freeze fault, the supervisor on):

* nothing fresh (every channel frozen, the issue's ``--sensor-freeze 20 --param FS_ACT_SENS=2``
  at disturbance 1): the held trim plus the nose-up margin FS_SURF_TRIM_DEG, open loop; the
  summary says so and names the hardware abort a real vehicle needs (a drop weight);
* only the position froze (x), or position and depth (x, z): the pitch loop on the attitude,
  levelling off on the depth when it is fresh;
* only the attitude froze (theta, q): the trim plus the margin, levelled off on the depth.

Before the fix: the issue's scenario went from 21.4 m at the trip to 27.3 m at 60 s (the fin held
the trim of path following: +19 deg); a frozen position alone tripped nothing (the sample as a
whole still changed) and the law flew on the frozen x.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.sensors import SensorModel

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
P = Params({})
NO_LOOP = math.radians(60.0)  # |theta| stays below this after the trip: no loop (issue 22)
#: at 2x (39) the disturbance pitches the vehicle up to 68 deg against the nose-down fin limit
#: whatever the fin law (docs/failsafes.md); still far from the vertical
NO_LOOP_2X = math.radians(75.0)


def fly(dist: float, t_freeze: float, duration: float, channels=None,
        initial=(-4.0, 15.0, 0.0)):
    res = run(RunSpec(controller="saturated", initial=initial, duration_s=duration,
                      disturbance=dist, supervise=True, params={"FS_ACT_SENS": 2},
                      sensors=SensorModel(freeze_after_s=t_freeze, freeze_channels=channels)))
    d = res.data
    return d[:, C["t"]], d[:, C["z"]], d[:, C["theta"]], res.summary


def t_event(summary, prefix: str) -> float:
    e = next(e for e in summary["failsafe_events"] if e.startswith(prefix))
    return float(e.split("t=")[1].split("s")[0])


def test_issue_scenario_climbs_on_trim_and_margin():
    """The issue's run: every channel frozen at 20 s, FS_ACT_SENS = 2, disturbance 1. SENSOR at
    20.505 s; from then the vehicle goes up: never more than 0.5 m below the trip depth, at 60 s
    at least 4 m above it, no loop; the summary names the basis and the hardware abort."""
    t, z, th, s = fly(1.0, 20.0, 60.0)
    t0 = t_event(s, "FAILSAFE SENSOR")
    assert abs(t0 - (20.0 + P.fs_sens_tmo_s + 0.005)) < 1e-9
    k0 = int(np.searchsorted(t, t0))
    z0 = z[k0]
    assert np.max(z[k0:]) < z0 + 0.5, (z0, np.max(z[k0:]))
    assert z[-1] < z0 - 4.0, (z0, z[-1])
    assert np.max(np.abs(th[k0:])) < NO_LOOP
    basis = s["failsafe_surface_basis"]
    assert "open-loop trim+margin" in basis and "drop weight" in basis, basis


@pytest.mark.parametrize("dist", [0.0, 1.0, 2.0])
@pytest.mark.parametrize("initial", [(-4.0, 15.0, 0.0), (6.0, 18.0, -0.15)],
                         ids=["case1", "case2_state4"])
def test_no_navigation_goes_up_without_looping(dist, initial):
    """Every channel frozen at 20 s (the trim learnt: 3 FS_TRIM_TAU_S of flight) from Case I and
    the deepest Case II state at 0-2x (39), 100 s: the vehicle never goes more than 1 m below the
    trip depth, ends 3 m above it or at the surface (the 2x runs are at the surface already:
    HEIGHT surfaced them), and never loops (|theta| < 60 deg after the trip; < 75 deg at 2x)."""
    t, z, th, s = fly(dist, 20.0, 100.0, initial=initial)
    k0 = int(np.searchsorted(t, t_event(s, "FAILSAFE SENSOR")))
    z0 = z[k0]
    assert np.max(z[k0:]) < z0 + 1.0, (z0, np.max(z[k0:]))
    assert z[-1] < max(z0 - 3.0, P.fs_surf_z_m), (z0, z[-1])
    bound = NO_LOOP_2X if dist > 1.5 else NO_LOOP
    assert np.max(np.abs(th[k0:])) < bound, np.degrees(np.max(np.abs(th[k0:])))


@pytest.mark.parametrize("channels,basis", [
    (("x",), "attitude pitch loop, depth"),
    (("x", "z"), "attitude pitch loop, no depth"),
])
def test_position_lost_attitude_flies_the_climb(channels, basis):
    """Only the position (x) froze, or position and depth: SENSOR trips (before the fix: nothing
    tripped, the law flew on the frozen x); SURFACE flies its pitch loop on the fresh attitude
    and reaches FS_SURF_Z_M within the stated 30 s + (z + 5 m) / 0.2 m/s, no loop."""
    t, z, th, s = fly(1.0, 20.0, 100.0, channels=channels)  # surfaced at 76-82 s
    t0 = t_event(s, "FAILSAFE SENSOR")
    assert abs(t0 - (20.0 + P.fs_sens_tmo_s + 0.005)) < 1e-9
    k0 = int(np.searchsorted(t, t0))
    hit = np.flatnonzero(z[k0:] <= P.fs_surf_z_m)
    assert hit.size, z[-1]
    assert t[k0 + hit[0]] - t0 <= 30.0 + (z[k0] + 5.0) / 0.2
    assert np.max(np.abs(th[k0:])) < NO_LOOP
    assert basis in s["failsafe_surface_basis"], s["failsafe_surface_basis"]


def test_attitude_lost_depth_levels_off_the_open_loop_climb():
    """Only the attitude froze (theta, q): the trim plus the margin, open loop; the fresh depth
    takes the margin away near the surface. The vehicle goes up to within FS_SURF_BLEND_M of the
    surface and never loops."""
    t, z, th, s = fly(1.0, 20.0, 120.0, channels=("theta", "q"))  # 3 m deep at 103 s
    k0 = int(np.searchsorted(t, t_event(s, "FAILSAFE SENSOR")))
    assert np.max(z[k0:]) < z[k0] + 1.0
    assert np.min(z[k0:]) <= P.fs_surf_blend_m, np.min(z[k0:])
    assert np.max(np.abs(th[k0:])) < NO_LOOP
    assert "open-loop trim+margin, depth" in s["failsafe_surface_basis"]


def test_a_vehicle_at_rest_is_not_a_frozen_sensor():
    """No disturbance, exact sensors: SURFACE (DEPTH at 3.9 s) holds the vehicle level at the
    surface from 66 s, where its pitch converges bit for bit (theta, q constant). That is not a
    frozen attitude (the rate q says it does not move): no SENSOR event in 130 s. (Before the
    rates were consulted a bit-identical pitch alone tripped SENSOR from 104 s on, every few
    seconds.)"""
    res = run(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0), duration_s=130.0,
                      disturbance=0.0, supervise=True, params={"FS_DEPTH_MAX_M": 16.0}))
    ev = res.summary["failsafe_events"]
    assert any(e.startswith("SURFACED") for e in ev), ev
    assert not any("SENSOR" in e or "BASIS" in e for e in ev), ev
