"""Issue 11: a fin command a real servo can fly, checked on what the vehicle and its fin do.

The product's default law (the table's ``field`` preset) against the paper's (``paper``):

* the main job's scenario (Case I through the CAN servo's model) with typical, band-limited
  navigation noise: after the approach, under 0.5 command reversals > 5 deg per second, fin
  travel under 5 deg/s, the fin never faster than 60 deg/s; the same with white noise of the
  same sigmas (band-limited noise must not hide chatter);
* the paper's law under the same noise chatters (the metric sees it);
* the four Case II states settle within 20 s (true state, band held 5 s) with the command
  within +-30 deg: on the nominal vehicle and with a 60 deg/s servo;
* on vehicles with every hydrodynamic coefficient +-20 % and fin effectiveness 0.7-1.3 that
  can be trimmed within the fin limit (sim_plant.studies.feasibility) they settle too, within +-30 deg;
  within 20 s unless the vehicle's trim is within NEAR_MARGIN_DEG of the feasibility margin,
  where the fin has little authority left for the approach: there within SLOW_MAX_S
  (docs/fin-command.md: 121 of 140 random-draw runs within 20 s, the rest 20.3-24.3 s, 1.08-1.97 times
  the vehicle's own minimum-time bound; the fin x0.7 / coefficients x0.8 corner 25.6 s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.params import preset_values
from autopilot.record import LOG_COLUMNS, fin_metrics
from autopilot.vehicle import load_vehicle
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.sensors import SensorModel
from sim_plant.processes.servo_node import ServoConfig
from sim_plant.studies.feasibility import assess
from sim_plant.studies.paper import CASE_II_STATES

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
CASE_I = (-4.0, 15.0, 0.0)
COEFFS = ("M_qdot", "M_ww", "M_qq", "M_uq", "M_uw", "Z_wdot", "Z_ww", "Z_qq", "Z_uw", "Z_uq")
SETTLE_MAX_S = 20.0
#: a vehicle whose trim is within this of the feasibility margin (27 deg) may take longer ...
NEAR_MARGIN_DEG = 5.5
#: ... but no longer than this [s]
SLOW_MAX_S = 26.0


def _after_approach(res, t_from: float) -> dict:
    d = res.data
    return fin_metrics(d[:, C["t"]], d[:, C["delta_c"]], d[:, C["delta"]],
                       d[1, C["t"]] - d[0, C["t"]], t_from, 30.0)


@pytest.fixture(scope="module")
def main_job_settle() -> float:
    """The approach of the main job's scenario ends here (noise-free, the same servo)."""
    s = run(RunSpec(initial=CASE_I, servo=ServoConfig())).summary["settle_time_s"]
    assert s is not None and s < SETTLE_MAX_S
    return s


@pytest.mark.parametrize("kind,seed", [("gauss-markov", 0), ("gauss-markov", 1),
                                       ("gauss-markov", 2), ("white", 0)])
def test_main_job_fin_does_not_chatter_with_typical_noise(main_job_settle, kind, seed) -> None:
    res = run(RunSpec(initial=CASE_I, servo=ServoConfig(),
                      sensors=SensorModel(noise_scale=1.0, seed=seed, kind=kind)))
    f = _after_approach(res, main_job_settle)
    assert f["window_s"] > 35.0
    assert f["cmd_reversals_per_s"] < 0.5, f
    assert f["fin_travel_deg_s"] < 5.0, f
    assert f["peak_fin_rate_deg_s"] < 60.0, f
    # the vehicle still follows the path (true errors)
    late = res.data[:, C["t"]] >= main_job_settle
    assert np.nanmax(np.abs(res.data[late, C["z_e_true"]])) < 0.2


def test_the_paper_law_chatters_under_the_same_noise(main_job_settle) -> None:
    res = run(RunSpec(initial=CASE_I, servo=ServoConfig(), params=preset_values("paper"),
                      sensors=SensorModel(noise_scale=1.0, seed=0)))
    f = _after_approach(res, main_job_settle)
    assert f["cmd_reversals_per_s"] > 5.0 and f["fin_travel_deg_s"] > 50.0, f


@pytest.mark.parametrize("servo", [None, ServoConfig(rate_limit_dps=60.0)],
                         ids=["plant lag", "60 deg/s CAN servo"])
@pytest.mark.parametrize("state", CASE_II_STATES, ids=[f"state{i}" for i in range(1, 5)])
def test_case_ii_settles_within_20_s(state, servo) -> None:
    s = run(RunSpec(initial=state, servo=servo)).summary
    assert s["error_basis"] == "true" and s["finite"]
    assert s["settle_time_s"] is not None and s["settle_time_s"] < SETTLE_MAX_S, s["settle_time_s"]
    assert s["max_abs_delta_c_deg"] <= 30.0 + 1e-9
    assert s["fin"]["cmd_reversals_per_s"] < 0.5  # no chatter after the approach either


def _vehicles() -> list[tuple[str, object]]:
    nom = load_vehicle()
    out = []
    for fe in (0.7, 1.0, 1.3):
        for sg in (-1, 0, 1):
            out.append((f"fin x{fe} coeffs {1 + 0.2 * sg:.1f}",
                        dataclasses.replace(nom, **{k: getattr(nom, k) * (1 + 0.2 * sg)
                                                    for k in COEFFS},
                                            M_uudelta=nom.M_uudelta * fe)))
    rng = np.random.default_rng(2026)  # the draws of docs/fin-command.md's 40, the first 12
    for i in range(12):
        f = {k: float(rng.uniform(0.8, 1.2)) for k in COEFFS}
        fe = float(rng.uniform(0.7, 1.3))
        out.append((f"draw {i}", dataclasses.replace(
            nom, **{k: getattr(nom, k) * v for k, v in f.items()}, M_uudelta=nom.M_uudelta * fe)))
    return out


VEHICLES = _vehicles()


@pytest.mark.parametrize("name,veh", VEHICLES, ids=[n for n, _ in VEHICLES])
def test_perturbed_vehicles_settle(name, veh) -> None:
    """The autopilot keeps its nominal model (w1 prior from Table I): only the plant changes."""
    feas = assess(veh, 1.0)
    if not feas.feasible:
        # no law can hold the path: the trim needs more than the fin has (with margin)
        assert feas.trim_max_deg > feas.allowed_deg
        return
    for state in CASE_II_STATES:
        s = run(RunSpec(initial=state, vehicle=veh, model=load_vehicle())).summary
        assert s["finite"] and s["max_abs_delta_c_deg"] <= 30.0 + 1e-9
        t = s["settle_time_s"]
        assert t is not None, (name, state)
        if t >= SETTLE_MAX_S:
            assert feas.trim_max_deg > feas.allowed_deg - NEAR_MARGIN_DEG, (name, state, t)
            assert t < SLOW_MAX_S, (name, state, t)


def test_every_preset_is_finite_after_a_bad_first_sample() -> None:
    """The input filters start from the first accepted sample: a NaN first one is rejected
    (its row has no law terms), never filtered into the state; every later row and every
    command is finite."""
    for preset in ("paper", "field"):
        res = run(RunSpec(initial=CASE_I, duration_s=2.0, params=preset_values(preset),
                          encode=lambda m: m._replace(q=math.nan) if m.t == 0.0 else m))
        d = res.data
        assert res.summary["rejected_inputs"] == 1
        assert np.isfinite(d[:, C["delta_c"]]).all()
        # (the bottom-following columns are NaN: SB_ENABLE is 0)
        assert np.isfinite(d[1:, :C["bf_mode"]]).all()
        assert np.isfinite(d[1:, C["x_meas"]:C["z_e_true"]]).all()
