"""The minimum-time approach (sim_plant/studies/min_time.py, issue 11, item 3): the CasADi model is the
plant's, the band at the closest point is the product's (7) at x_e = 0, and on a coarse grid
state 1 of Case II converges below the law's settle time and is verified on the plant."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.path import SinusoidPath
from autopilot.vehicle import load_vehicle
from sim_plant.models.plant import Plant
from sim_plant.studies.min_time import (
    Band,
    band_errors,
    geometric_settle_time,
    law_guess,
    load_bounds,
    min_time_approach,
)
from sim_plant.studies.paper import CASE_II_STATES
from tests.support.require import needs_module

ca = needs_module("casadi", "casadi not installed (pip install '.[study]' or '.[test]')",
                  module=True)

from sim_plant.studies.min_time import casadi_band, casadi_rhs  # noqa: E402

VEH = load_vehicle()
PATH = SinusoidPath()


def test_casadi_rhs_is_the_plants():
    """(1), (3), (39) and the fin lag in CasADi symbols = Plant.deriv at random states."""
    rng = np.random.default_rng(11)
    for scale in (1.0, 0.0, 2.5):
        plant = Plant(VEH, disturbance_scale=scale)
        f = casadi_rhs(VEH, scale)
        for _ in range(200):
            y = rng.uniform(-1.0, 1.0, 7) * [50.0, 30.0, 1.5, 1.0, 2.0, 2.0, 0.6]
            y[1] = abs(y[1])
            y[3] = VEH.u0 + y[3]  # surge near u0 (the model holds for any u)
            t = rng.uniform(0.0, 100.0)
            c = rng.uniform(-0.6, 0.6)
            want = np.array(plant.deriv(t, tuple(y), c))
            got = np.array(f(t, y, c)).ravel()
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_casadi_band_is_guidance_at_x_e_zero():
    """The NLP's band (3 Newton steps) = the product's (7) with the target slid to x_e = 0."""
    rng = np.random.default_rng(3)
    b = casadi_band(PATH, VEH.u0)
    for _ in range(100):
        x = rng.uniform(-30.0, 60.0)
        zp = PATH.z0 + PATH.b * math.sin(PATH.omega * x / PATH.a)
        z = zp + rng.uniform(-1.0, 1.0)
        th, w = rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)
        ze, ve = (float(v) for v in b([x, z, th, w, 0.0, 0.0]))
        ze0, ve0, _ = band_errors(PATH, x, z, th, VEH.u0, w)
        assert ze == pytest.approx(ze0, abs=1e-10)
        assert ve == pytest.approx(ve0, abs=1e-10)


@pytest.fixture(scope="module")
def state1():
    guess, law = law_guess(CASE_II_STATES[0])
    res = min_time_approach(CASE_II_STATES[0], n_intervals=25, guess=guess)
    return res, law


def test_law_band_is_the_geometric_band(state1):
    """The law's logged settle time (its own target) = the geometric band's (x_e -> 0)."""
    _, law = state1
    col = {c: i for i, c in enumerate(law.columns)}
    d = law.data
    geo = geometric_settle_time(PATH, d[:, col["t"]],
                                d[:, [col[k] for k in ("x", "z", "theta", "w")]], VEH.u0)
    assert geo == pytest.approx(law.summary["settle_time_s"], abs=0.011)


def test_state1_coarse_grid(state1):
    res, law = state1
    assert res.success, res.status
    assert np.all(np.abs(res.controls) <= VEH.fin_max_rad + 1e-8)
    assert res.T < law.summary["settle_time_s"]  # 18.85 s here
    assert 10.0 < res.T < 18.0
    assert np.all(res.states[:, 1] >= 0.0)


@pytest.mark.parametrize("mode", ["grid", "200Hz"])
def test_state1_verified_on_plant(state1, mode):
    """The optimal commands flown open loop on the Plant enter the band by ~T and hold it."""
    res, _ = state1
    v = res.verification[mode]
    assert v.held, v.summary()
    assert v.max_violation < 0.0
    assert v.max_abs_z_e_m < Band().z_m and v.max_abs_v_e_deg < 1.0
    assert v.entry_time_s is not None and v.entry_time_s <= res.T + 0.02
    assert np.all(np.abs(v.cmd) <= VEH.fin_max_rad + 1e-8)
    if mode == "grid":
        assert v.max_state_gap < 1e-4  # the NLP's RK4 and the plant's agree at the nodes


def test_load_bounds(tmp_path):
    doc = {"states": [{"state": i, "initial": list(s), "T_min_s": 10.0 + i,
                       "verified_entry_s": 10.0 + i, "law_settle_s": 20.0, "ratio": 1.5,
                       "extra": 0} for i, s in enumerate(CASE_II_STATES, 1)]}
    p = tmp_path / "bound.json"
    p.write_text(json.dumps(doc))
    b = load_bounds(p)
    assert sorted(b) == [1, 2, 3, 4]
    assert b[2]["T_min_s"] == 12.0 and "extra" not in b[2]
