"""sim_plant.studies.feasibility: the trim fin that holds path (40), against hand-worked values and the
closed loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.path import SinusoidPath
from autopilot.vehicle import load_vehicle
from sim_plant.studies.feasibility import (
    FIN_MARGIN_FRAC,
    assess,
    check_against_closed_loop,
    f_q,
    f_w,
    trim_at,
    trim_profile,
)

V = load_vehicle()


def test_vectorised_terms_are_the_vehicle_model() -> None:
    rng = np.random.default_rng(5)
    w, q, th, dw, dq = rng.uniform(-1, 1, (5, 50))
    for i in range(50):
        assert f_w(V, 1.25, w[i], q[i], th[i], dw[i]) == pytest.approx(
            V.f_w(1.25, w[i], q[i], th[i], dw[i]), rel=1e-12, abs=1e-12)
        assert f_q(V, 1.25, w[i], q[i], th[i], dq[i]) == pytest.approx(
            V.f_q(1.25, w[i], q[i], th[i], dq[i]), rel=1e-12, abs=1e-12)


def test_level_path_trim_is_the_static_balance_of_3() -> None:
    """On a level path (b = 0: gamma = 0, q = 0) the trim is the static balance of (3): heave
    f_w(w, theta = alpha) = 0, then delta = -f_q / g_q; solved here by scalar bisection on the
    Vehicle's own methods."""
    from scipy.optimize import brentq

    S, u = 1.3, V.u0
    tr = trim_profile(V, S, SinusoidPath(b=0.0))
    for j, d in enumerate(tr.d):
        dw, dq = V.disturbance(0.0, S)
        dw, dq = dw * d / V.d(0.0), dq * d / V.d(0.0)
        w = brentq(lambda w_, dw=dw: V.f_w(u, w_, 0.0, math.atan2(w_, u), dw), -1.0, 1.0,
                   xtol=1e-14)
        delta = -V.f_q(u, w, 0.0, math.atan2(w, u), dq) / V.g_q(u)
        assert np.allclose(tr.w[j], w, atol=1e-9)
        assert np.allclose(tr.delta[j], delta, atol=1e-8)


def test_trim_scales_with_the_inverse_fin_effectiveness() -> None:
    """The fin acts on pitch only: the heave trim does not depend on M_uudelta and the fin
    scales as 1 / M_uudelta."""
    a = trim_profile(V, 1.0)
    b = trim_profile(V.scaled({"M_uudelta": 0.7}), 1.0)
    assert np.allclose(b.w, a.w, atol=1e-12)
    assert np.allclose(b.delta, a.delta / 0.7, rtol=1e-9)


def test_grid_is_converged() -> None:
    a = trim_profile(V, 1.5)
    b = trim_profile(V, 1.5, n_s=720, periods=3)
    assert abs(np.max(np.abs(a.delta_c)) - np.max(np.abs(b.delta_c))) < math.radians(0.01)


def test_nominal_trim_is_the_fin_the_closed_loop_holds() -> None:
    """Nominal vehicle, (39) x1, Case I: the saturated law's settled fin (1 s mean) follows the
    trim at its own s(t), d(t) within a degree (measured: 0.5 deg rms, 1.1 deg max)."""
    ck = check_against_closed_loop(duration_s=120.0)
    assert ck["settle_time_s"] is not None and ck["settle_time_s"] < 40.0
    assert abs(ck["mean_err_deg"]) < 0.3
    assert ck["rms_err_deg"] < 1.0
    assert ck["max_err_deg"] < 2.0
    assert 7.0 < ck["trim_lo_deg"] < 10.0 and 20.0 < ck["trim_hi_deg"] < 23.0


def test_trim_beyond_the_limit_is_what_an_unlimited_fin_holds() -> None:
    """At 2x (39) the nominal vehicle needs 34-50 deg; with the limit lifted to 89 deg the
    saturated law flies the path holding that fin (so the verdict 'infeasible at 30 deg' is the
    vehicle's, not the law's)."""
    veh = replace(V, fin_max_rad=math.radians(89.0))
    ck = check_against_closed_loop(veh, disturbance=2.0, duration_s=120.0,
                                   params={"FIN_DC_MAX_DEG": 89.0})
    assert ck["trim_lo_deg"] > 30.0 and ck["trim_hi_deg"] > 45.0
    assert ck["rms_err_deg"] < 1.0 and ck["max_err_deg"] < 2.5


def test_weak_fin_at_twice_the_disturbance_is_infeasible() -> None:
    f = assess(V.scaled({"M_uudelta": 0.7}), 2.0)
    assert not f.feasible and "trim fin" in f.reason
    assert f.trim_lo_deg > f.fin_max_deg  # beyond the limit everywhere on the path, not just once
    assert f.trim_max_deg > 60.0


def test_nominal_verdicts_and_margin() -> None:
    for S in (0.0, 0.5, 1.0):
        f = assess(V, S)
        assert f.feasible and f.reason == "" and f.trim_max_deg <= f.allowed_deg
    f = assess(V, 1.2)  # 28.1 deg: within the limit, not within the margin
    assert not f.feasible and f.allowed_deg < f.trim_max_deg < f.fin_max_deg
    assert f.allowed_deg == pytest.approx((1 - FIN_MARGIN_FRAC) * 30.0)
    assert assess(V, 1.2, margin_frac=0.0).feasible
    assert not assess(V, 1.0, fin_rate_limit=math.radians(0.1)).feasible  # slew too slow


def test_trim_at_interpolates_the_grid() -> None:
    tr = trim_profile(V, 1.0)
    assert trim_at(tr, tr.s[7], tr.d[2]) == pytest.approx(tr.delta[2, 7])
    assert trim_at(tr, tr.s[7] + tr.period, tr.d[2]) == pytest.approx(tr.delta[2, 7])
    mid = trim_at(tr, 0.5 * (tr.s[7] + tr.s[8]), 0.5 * (tr.d[1] + tr.d[2]))
    assert mid == pytest.approx(tr.delta[1:3, 7:9].mean())
