"""Fin metrics in every summary (autopilot.record.fin_metrics): hand-made signals with known
figures, and the paper's saturated law on Case I, whose command after the approach switches
between the limits (issue 11 measured 13.7-14.1 reversals/s on Case II)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.params import preset_values
from autopilot.record import REVERSAL_DEG, fin_metrics
from sim_plant.closed_loop import RunSpec, run

H = 0.01
T = np.arange(0.0, 10.0, H)


def test_square_wave_between_the_limits():
    """+-30 deg at 1 Hz for 10 s: 19 switches, the first sets the direction, so 18
    reversals (1.8/s); 19 x 60 deg of travel (114 deg/s); the peak rate one switch per row;
    always at the limit."""
    dc = np.radians(30.0 * np.sign(np.sin(2 * np.pi * T + 1e-9)))
    m = fin_metrics(T, dc, dc, H, 0.0, 30.0)
    assert m["cmd_reversals_per_s"] == pytest.approx(1.8)
    assert m["cmd_travel_deg_s"] == pytest.approx(114.0)
    assert m["fin_travel_deg_s"] == pytest.approx(114.0)
    assert m["peak_fin_rate_deg_s"] == pytest.approx(60.0 / H)
    assert m["cmd_at_limit_share"] == 1.0
    assert m["window_s"] == pytest.approx(10.0)


def test_small_wiggles_are_not_reversals_and_the_window_starts_late():
    """A 2 deg peak-to-peak sine (below the 5 deg hysteresis) and a ramp: no reversal; a window
    from 5 s covers half the rows; the fin lagging behind changes only the fin figures."""
    assert REVERSAL_DEG == 5.0
    dc = np.radians(1.0 * np.sin(2 * np.pi * 3 * T))
    m = fin_metrics(T, dc, 0.5 * dc, H, 5.0, 30.0)
    assert m["cmd_reversals_per_s"] == 0.0 and m["window_s"] == pytest.approx(5.0)
    assert m["fin_travel_deg_s"] == pytest.approx(0.5 * m["cmd_travel_deg_s"])
    assert m["cmd_at_limit_share"] == 0.0
    ramp = fin_metrics(T, np.radians(T), np.radians(T), H, 0.0, 30.0)
    assert ramp["cmd_reversals_per_s"] == 0.0
    assert ramp["cmd_travel_deg_s"] == pytest.approx(1.0, rel=0.01)  # 1 deg/s
    empty = fin_metrics(T, np.radians(T), np.radians(T), H, 99.0, 30.0)
    assert empty["cmd_reversals_per_s"] is None and empty["window_s"] == 0.0


def test_nonfinite_rows_are_left_out():
    dc = np.radians(np.where(T < 5, 10.0, -10.0))
    dc[::7] = math.nan
    m = fin_metrics(T, dc, dc, H, 0.0, 30.0)
    assert all(v is None or math.isfinite(v) for v in m.values())
    assert m["cmd_reversals_per_s"] == 0.0  # one step down: the first direction


def test_case_i_summary_has_the_fin_figures_of_the_chattering_law():
    """The paper's saturated law on Case I (60 s): settled, and after the settle time its
    command chatters between the limits (the defect issue 11 asks to remove): many reversals,
    hundreds of deg/s of travel. The summary is JSON-serialisable."""
    res = run(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0), duration_s=60.0,
                      params=preset_values("paper")))
    s = res.summary
    f = s["fin"]
    assert s["settle_time_s"] is not None and f["from_s"] == s["settle_time_s"]
    assert f["window_s"] == pytest.approx(60.0 - s["settle_time_s"], abs=0.01)
    assert f["cmd_reversals_per_s"] > 5.0
    assert f["cmd_travel_deg_s"] > 300.0
    assert 0.0 < f["cmd_at_limit_share"] <= 1.0
    json.dumps(s)
