"""Issue 25: the C core flies a mission's path (autopilot.path_waypoints: straights and fillets)
bit for bit as the Python core: the survey of tests/data/survey.waypoints, its first two legs
over rough2d with ArduSub's ranges, every log row identical, and the mission's end (the
supervisor's MISSION_END) at the same step; and with a NAV_LOITER_TIME's circle (one arc
segment of 2 pi R)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402
from autopilot.flight_config import FlightConfig  # noqa: E402
from autopilot.params import Params  # noqa: E402
from sim_plant.closed_loop3 import RunSpec3, run3  # noqa: E402
from sim_plant.models.rangers import ARDUSUB_OUTLIERS  # noqa: E402
from sim_plant.models.seabed2d import make_seabed2d  # noqa: E402

WPL = Path(__file__).resolve().parents[1] / "data" / "survey.waypoints"


def test_the_c_core_flies_the_mission_bit_for_bit() -> None:
    fc = FlightConfig(model="6dof", mission=str(WPL))
    mf = fc.mission_flight()
    end = mf.plan.path.s_wp[2]  # a shorter dive: it ends at the third waypoint

    _both_cores_equal(fc, mf, end, 130.0)


def _both_cores_equal(fc, mf, end: float, duration_s: float):
    """Fly ``mf`` until its dive ends at ``end`` [m] with the Python and the C core: every log
    row identical, MISSION END first among the same events. Returns the Python run."""
    def spec(step_fn=None) -> RunSpec3:
        return RunSpec3(mf.path, params=fc.core_params(), seabed=make_seabed2d("rough2d"),
                        rangers=ARDUSUB_OUTLIERS, end_s=end, mission=mf,
                        duration_s=duration_s, step_fn=step_fn)

    py = run3(spec())
    c = run3(spec(ccore.make_c_step))
    assert py.data.shape == c.data.shape
    assert np.array_equal(py.data, c.data, equal_nan=True)
    ev = py.summary["failsafe_events"]
    assert ev[0].startswith("MISSION END") and ev == c.summary["failsafe_events"]
    return py


def test_the_c_core_flies_a_loiter_s_circles_bit_for_bit() -> None:
    """NAV_LOITER_TIME flown (issue 25): the survey with a 20 s loiter at its first waypoint
    (one full circle of the fillets' radius from there: one arc segment of 2 pi R, labelled
    -1) flown by both cores until 10 m past the circle's end: every log row identical, the
    circle flown (the heading unwraps by a full turn)."""
    from autopilot.mission import MissionItem
    from autopilot.mission_flight import mission_flight
    from autopilot.record3 import LOG3_COLUMNS

    fc = FlightConfig(model="6dof", mission=str(WPL))
    items = list(fc.mission_flight().items)
    wait = MissionItem(2, items[1].frame, 19, 0, 1, 20.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0)
    items = items[:2] + [wait] + [it._replace(seq=it.seq + 1) for it in items[2:]]
    mf = mission_flight(items, None, Params(fc.core_params()))
    (lo,) = mf.plan.loiters
    assert lo.seq == 2 and lo.laps == 1 and lo.s == 0.0
    assert mf.path.segments[0] == mf.path.segments[0]._replace(kind=1, length=lo.length_m,
                                                               label=-1)
    end = lo.s + lo.length_m + 10.0
    py = _both_cores_equal(fc, mf, end, 45.0)
    psi = py.data[:, LOG3_COLUMNS.index("psi")]
    assert abs(psi[-1] - psi[0]) > math.radians(330.0)
