"""Issue 27 item 2: the online path's descent limit apart from its climb limit. Over a 10 m
drop-off at a 5 m set-point, with the whole fin given to the trim (SB_FIN_MRG_DEG = 0: the
vehicle's own descent limit is then 23.2 deg, autopilot.trim), a 35 deg cap (the vehicle's
limit applies) brings the vehicle back to its set-point sooner than a 15 deg cap; the C core
flies it bit for bit as Python.

The generator brakes: its z2 command is no steeper than the sqrt braking curve (the slope the
curvature bound SB_CURV can still level off from), so the vehicle levels off without
undershooting (2.8 m above the bottom at 35 deg without the curve)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.seabed import Seabed
from sim_plant.studies.seabed_study import condition_model

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
DROP = Seabed(xs=(0.0, 40.0, 40.001, 200.0), depths=(30.0, 30.0, 40.0, 40.0), name="drop10")


def _spec(desc_deg: float) -> RunSpec:
    return RunSpec(initial=(-4.0, 23.0, 0.0), duration_s=110.0,
                   params={"SB_ENABLE": 1, "SB_ALT_M": 5.0, "SB_DESC_DEG": desc_deg,
                           "SB_FIN_MRG_DEG": 0.0},
                   seabed=DROP, rangers=condition_model("noise"), supervise=True)


def _back_x(res) -> float:
    """x [m] where the true altitude is first back within 0.5 m of 5 m after the drop."""
    d = res.data
    x, e = d[:, C["x"]], d[:, C["alt_true"]] - 5.0
    i = np.flatnonzero((x > 40.0) & (np.abs(e) < 0.5))
    return float(x[i[0]])


@pytest.fixture(scope="module")
def flown() -> dict:
    from tests.support.compiled import run_compiled

    fly = run_compiled()
    return {d: fly(_spec(d)) for d in (15.0, 35.0)}


def test_a_steeper_descent_limit_recovers_sooner(flown) -> None:
    assert _back_x(flown[35.0]) < _back_x(flown[15.0]) - 8.0


def test_the_braking_curve_levels_off_without_undershoot(flown) -> None:
    d = flown[35.0].data
    after = d[:, C["x"]] > 40.0
    assert d[after, C["alt_true"]].min() > 4.25  # 2.8 m without the braking curve
    for res in flown.values():
        assert res.summary["collisions"] == 0
        assert not res.summary["failsafe_events"]


def test_the_c_core_flies_the_descent_limit_as_python(flown) -> None:
    py = run(replace(_spec(35.0)))
    assert np.array_equal(py.data, flown[35.0].data, equal_nan=True)
