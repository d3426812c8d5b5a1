"""Issue 27 item 2, the vehicle: over a seafloor shaped like ArduSub's terrain-following
autotest (``terrace``: a 22 deg rise, a 45 deg drop, a 27 deg drop) at a 10 m set-point with
ArduSub's range model, the path's limits come from the vehicle (climb 26.2 deg, descent 15.8
deg for the nominal vehicle: autopilot.trim). Where the terrain is within them the altitude
stays within +-1.5 m; after each drop the path descends at the descent limit and the vehicle
is back in the band; the estimate follows the 45 deg drop without a lag of metres
(docs/seabed/terrace/report.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import core
from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec
from sim_plant.models.rangers import ARDUSUB_OUTLIERS
from sim_plant.models.seabed import make_seabed

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
ALT = 10.0
PARAMS = {"SB_ENABLE": 1, "SB_ALT_M": ALT}


@pytest.fixture(scope="module")
def flown():
    from tests.support.compiled import run_compiled

    spec = RunSpec(initial=(-4.0, 40.0, 0.0), duration_s=260.0, params=PARAMS,
                   seabed=make_seabed("terrace"), rangers=ARDUSUB_OUTLIERS, supervise=True)
    return run_compiled()(spec)


def test_within_the_band_where_the_terrain_is_within_the_limits(flown) -> None:
    d = flown.data
    x, e = d[:, C["x"]], d[:, C["alt_true"]] - ALT
    assert flown.summary["collisions"] == 0
    flyable = (x > 10.0) & (x < 120.0)  # the flat, the 22 deg rise, the plateau
    assert np.abs(e[flyable]).max() < 1.5  # measured 0.59 m (2.74 m with 15 deg limits)


@pytest.mark.parametrize("x0, x1, x_next", [(120.0, 130.0, 180.0), (180.0, 195.7, 320.0)])
def test_after_each_drop_it_descends_at_the_limit_and_recovers(flown, x0, x1, x_next) -> None:
    d = flown.data
    x, e, zd = d[:, C["x"]], d[:, C["alt_true"]] - ALT, d[:, C["z_d"]]
    desc = core.make_config(Params(PARAMS)).sb_lim.desc
    m = (x > x0) & (x < x_next)
    slope = np.diff(zd[m]) / np.diff(x[m])
    # the path's descent reaches the vehicle's limit and not beyond it
    assert 0.9 * desc < np.percentile(slope, 99) <= 1.02 * desc
    back = np.flatnonzero((x > x1) & (x < x_next) & (np.abs(e) < 1.5))
    assert back.size
    xb = x[back[0]]
    # no sooner than the descent limit allows, nor much later: the drop's depth at the limit
    depth = 10.0 if x0 == 120.0 else 8.0
    assert xb < x1 + 1.6 * (depth - 1.5) / desc
    tail = (x > xb) & (x < x_next - 5.0)
    assert np.abs(e[tail]).max() < 1.5


def test_the_estimate_follows_the_drop_without_a_lag_of_metres(flown) -> None:
    d = flown.data
    x = d[:, C["x"]]
    for x0, x1, worst in ((119.0, 132.0, 1.0), (179.0, 197.0, 0.6)):
        m = (x > x0) & (x < x1)
        lag = d[m, C["b_true"]] - d[m, C["b_hat"]]
        # measured 0.84 m and 0.37 m (the 45 and 27 deg drops; 4.5 m at the 45 deg drop when
        # the gate's run compared with its first reading): under a metre, a step down is
        # taken as a step, not held as a dropout
        assert lag.max() < worst
        assert np.mean(np.abs(lag)) < 0.3
        assert math.isfinite(float(lag.mean()))
