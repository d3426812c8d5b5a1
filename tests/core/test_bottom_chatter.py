"""Issue 27 item 4 (and issue 24's elevator): a quiet fin over a noisy seabed estimate.

The README's main job (bottom following over the paper's seabed at 5 m, ArduSub's range model:
0.1 m noise and 0.2/s outliers, the CAN servo's model) in process: after the approach the fin
makes fewer than 0.5 command reversals > 5 deg per second and travels less than 5 deg/s
(issue 11's goals), and the altitude settles no later than before the fix (22.0 s). Before the
generator's target was low-passed along s (``SB_TGT_TAU_M``) it made 0.63 reversals/s and
7.1 deg/s of fin travel (now 0.20/s, 3.7 deg/s); with ``SB_TGT_TAU_M=0`` it still does (the
last test).
"""

from __future__ import annotations

import dataclasses

import pytest

from autopilot.record import LOG_COLUMNS, fin_metrics
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.rangers import ARDUSUB_OUTLIERS
from sim_plant.models.seabed import make_seabed
from sim_plant.processes.servo_node import ServoConfig

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
CASE_I = (-4.0, 15.0, 0.0)
#: the main job's altitude settle before this fix [s]
SETTLE_BEFORE_S = 22.005


def _main_job(seed: int, params: dict | None = None):
    rg = dataclasses.replace(ARDUSUB_OUTLIERS, seed=seed)
    prm = {"SB_ENABLE": 1, "SB_ALT_M": 5.0, **(params or {})}
    return run(RunSpec(initial=CASE_I, duration_s=60.0, params=prm, seabed=make_seabed("paper"),
                       rangers=rg, servo=ServoConfig(), supervise=True))


def _fin_after_approach(res) -> dict:
    """The fin's figures from 30 s on (the main job's approach ends at 22 s)."""
    d = res.data
    return fin_metrics(d[:, C["t"]], d[:, C["delta_c"]], d[:, C["delta"]],
                       d[1, C["t"]] - d[0, C["t"]], 30.0, 30.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_elevator_is_quiet_over_ardusub_range_noise(seed) -> None:
    res = _main_job(seed)
    s, f = res.summary, _fin_after_approach(res)
    assert f["window_s"] == pytest.approx(30.0)
    assert f["cmd_reversals_per_s"] < 0.5, f
    assert f["fin_travel_deg_s"] < 5.0 and f["cmd_travel_deg_s"] < 5.0, f
    # ... without slowing the altitude's settle or losing the seabed
    assert s["altitude_settle_s"] is not None and s["altitude_settle_s"] <= SETTLE_BEFORE_S, s
    assert s["collisions"] == 0 and s["min_altitude_m"] > 4.7
    assert s["altitude_error_rms_m"] < 0.12


def test_without_the_target_filter_it_chatters_as_before() -> None:
    f = _fin_after_approach(_main_job(0, {"SB_TGT_TAU_M": 0.0, "SB_CURV": 0.05}))
    assert f["cmd_reversals_per_s"] > 0.5 and f["fin_travel_deg_s"] > 5.0, f
