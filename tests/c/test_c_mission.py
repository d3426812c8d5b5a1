"""Issue 25: the C core flies a mission's path (autopilot.path_waypoints: straights and fillets)
bit for bit as the Python core: the survey of tests/data/survey.waypoints, its first two legs
over rough2d with ArduSub's ranges, every log row identical, and the mission's end (the
supervisor's MISSION_END) at the same step."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402
from autopilot.flight_config import FlightConfig  # noqa: E402
from sim_plant.closed_loop3 import RunSpec3, run3  # noqa: E402
from sim_plant.models.rangers import ARDUSUB_OUTLIERS  # noqa: E402
from sim_plant.models.seabed2d import make_seabed2d  # noqa: E402

WPL = Path(__file__).resolve().parents[1] / "data" / "survey.waypoints"


def test_the_c_core_flies_the_mission_bit_for_bit() -> None:
    fc = FlightConfig(model="6dof", mission=str(WPL))
    mf = fc.mission_flight()
    end = mf.plan.path.s_wp[2]  # a shorter dive: it ends at the third waypoint

    def spec(step_fn=None) -> RunSpec3:
        return RunSpec3(mf.path, params=fc.core_params(), seabed=make_seabed2d("rough2d"),
                        rangers=ARDUSUB_OUTLIERS, end_s=end, mission=mf, duration_s=130.0,
                        step_fn=step_fn)

    py = run3(spec())
    c = run3(spec(ccore.make_c_step))
    assert py.data.shape == c.data.shape
    assert np.array_equal(py.data, c.data, equal_nan=True)
    ev = py.summary["failsafe_events"]
    assert ev[0].startswith("MISSION END") and ev == c.summary["failsafe_events"]
