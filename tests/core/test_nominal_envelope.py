"""Issue 22 item 3: the default supervisor lets the default law (field preset, saturated (30)-(34))
fly its own nominal approach from every Case II state at disturbance 0, 1 and 2, judged on the
vehicle (true theta(t), z(t)), in process (sim_plant.closed_loop, the supervisor on: what
auv-sil runs); and the PITCH limit still trips on a genuinely runaway pitch.

Before the fix (FS_PITCH_DEG = 45 deg) PITCH tripped on the nominal approach at disturbance 0
from states 1-3 (4.23 s, 4.77 s, 4.23 s: the approach dives to 52-62 deg nose-down with the fin
at its nose-up limit) and at disturbance 2 from every state (9.2-9.7 s: the disturbance pitches
the vehicle up to 55.6 deg with the fin at its nose-down limit). FS_PITCH_DEG is now set from
the vehicle's envelope (docs/failsafes.md, "PITCH: the limit from the envelope").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from autopilot.vehicle import load_vehicle
from sim_plant.closed_loop import RunSpec, run
from sim_plant.processes.servo_node import Fault, ServoConfig
from sim_plant.studies.feasibility import assess
from sim_plant.studies.paper import CASE_II_STATES

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
P = Params({})
#: the envelope's margin the limit must keep above the worst nominal pitch [deg]
MARGIN_DEG = 5.0


def fly(state, dist: float, duration: float = 60.0, **kw):
    res = run(RunSpec(controller="saturated", initial=state, duration_s=duration,
                      disturbance=dist, supervise=True, **kw))
    return res.data, res.summary


@pytest.mark.parametrize("dist", [0.0, 1.0])
@pytest.mark.parametrize("state", CASE_II_STATES, ids=[f"state{i}" for i in range(1, 5)])
def test_nominal_approach_trips_nothing_and_settles(state, dist):
    """Disturbance 0 and 1 (the path is feasible: the trim fin lies within the limit): no
    failsafe event at all, the run settles (true errors), and the largest pitch of the approach
    stays MARGIN_DEG below FS_PITCH_DEG."""
    d, s = fly(state, dist)
    assert s["failsafe_events"] == []
    assert s["settle_time_s"] is not None
    th_max = math.degrees(float(np.max(np.abs(d[:, C["theta"]]))))
    assert th_max + MARGIN_DEG <= P.fs_pitch_deg, th_max


@pytest.mark.parametrize("state", CASE_II_STATES, ids=[f"state{i}" for i in range(1, 5)])
def test_twice_the_disturbance_no_pitch_trip_height_surfaces(state):
    """Disturbance 2: no law can hold path (40) with this fin (the trim fin is 34-50 deg, beyond
    the 30 deg limit: sim_plant.studies.feasibility), so the run cannot settle; the disturbance pitches
    the vehicle up with the fin at its nose-down limit and it rises above the path. PITCH must
    not trip on that (the pitch stays MARGIN_DEG inside the limit); HEIGHT does (the vehicle is
    FS_HEIGHT_M above the path), and SURFACE brings it up without a loop."""
    assert not assess(load_vehicle(), 2.0).feasible
    d, s = fly(state, 2.0)
    ev = s["failsafe_events"]
    assert not any(e.startswith("FAILSAFE PITCH") for e in ev), ev
    assert ev[0].startswith("FAILSAFE HEIGHT"), ev
    assert any(e.startswith("SURFACED") for e in ev), ev
    th_max = math.degrees(float(np.max(np.abs(d[:, C["theta"]]))))
    assert th_max + MARGIN_DEG <= P.fs_pitch_deg, th_max


def test_runaway_pitch_still_trips():
    """A genuinely runaway pitch: the fin sticks at its nose-down limit at 2 s (docs/faults.md
    servo fault ``stuck@2``, disturbance 0, Case I: the law holds +30 deg then). The vehicle
    pitches down past FS_PITCH_DEG and PITCH trips on the first step beyond it."""
    d, s = fly((-4.0, 15.0, 0.0), 0.0, duration=12.0, servo=ServoConfig(),
               servo_faults=(Fault("stuck", None, 2.0),))
    ev = [e for e in s["failsafe_events"] if e.startswith("FAILSAFE PITCH")]
    assert ev, s["failsafe_events"]
    t_trip = float(ev[0].split("t=")[1].split("s")[0])
    th = np.abs(d[:, C["theta_meas"]])
    k = int(np.flatnonzero(th > math.radians(P.fs_pitch_deg))[0])
    assert abs(d[k, C["t"]] - t_trip) < 1e-9
