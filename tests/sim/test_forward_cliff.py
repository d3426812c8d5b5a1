"""Issue 27 item 3, the vehicle: the seabed study's hardest cliff, a 2 m cliff (``step``) at a
2 m set-point, is hit in every sensor condition with the down-looking beams alone (they see it
1.15 m ahead); with the forward-looking sonar (a 20 deg cone on the body x axis, 5 Hz, 30 m)
the vehicle climbs before it in every condition: no collision (measured: it clears the edge by
0.85 m with dropouts, 1.14-1.97 m in the other conditions)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.rangers import ForwardSonar
from sim_plant.models.seabed import make_seabed
from sim_plant.studies.seabed_study import CONDITIONS, condition_model

SONAR = ForwardSonar(half_width_rad=math.radians(10.0))


def _spec(condition: str, forward: bool) -> RunSpec:
    rg = dataclasses.replace(condition_model(condition), forward=forward, forward_sonar=SONAR)
    # level 2 m above the flat 25 m bottom; the cliff (up to 23 m) at x = 50 m
    return RunSpec(initial=(-4.0, 23.0, 0.0), duration_s=48.0,
                   params={"SB_ENABLE": 1, "SB_ALT_M": 2.0}, seabed=make_seabed("step"),
                   rangers=rg, supervise=True)


def _fly(condition: str, forward: bool):
    from tests.support.compiled import run_compiled

    return run_compiled()(_spec(condition, forward))


@pytest.mark.parametrize("condition", CONDITIONS)
def test_the_forward_sonar_climbs_before_the_cliff(condition) -> None:
    s = _fly(condition, True).summary
    assert s["collisions"] == 0, (condition, s["bottom_events"])
    assert s["min_altitude_all_m"] > 0.5, condition


def test_without_it_the_down_looking_beams_see_the_cliff_too_late() -> None:
    assert _fly("noise", False).summary["collisions"] >= 1


def test_the_compiled_loop_flies_it_as_python() -> None:
    py = run(_spec("ardusub", True))
    assert np.array_equal(py.data, _fly("ardusub", True).data, equal_nan=True)
