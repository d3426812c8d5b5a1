"""The compiled closed loop (sim_plant.compiled, issue 26) against the Python closed loop
(sim_plant.closed_loop.run with the C core's step, ``step_fn=make_c_step``).

Byte-equal: every one of the 45 log columns (autopilot.record.LOG_COLUMNS; the compiled loop
produces them all) and the summary, on the four Case II states (noise off), the campaign's noisy
field-preset runs, white noise with a frozen channel, backstepping, seabeds given by knots or a
sinusoid (b_true, alt_true, the collision that ends the run), a diverging plant (the same
PlantError), the failsafe supervisor's triggers and actions (the same events) and bottom
following (SB_ENABLE = 1) with the range sensors of the seabed study's conditions. One stated tolerance: a spectral seabed (``rough``) sums its sinusoids with
``np.dot`` (BLAS, its own order of additions) in Python and in order in C, so b_true and
alt_true agree within 1e-12 m there (seen: 3.6e-15 m) and every other column is byte-equal
(the range readings too: the link rounds them to cm).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.ccore import make_c_step
from autopilot.params import preset_values
from autopilot.path import StraightPath
from autopilot.record import LOG_COLUMNS
from autopilot.vehicle import load_vehicle
from sim_plant.closed_loop import RunResult, RunSpec, run
from sim_plant.models.plant import PlantError
from sim_plant.models.rangers import Beam, RangeSensorModel
from sim_plant.models.seabed import make_seabed
from sim_plant.models.sensors import SensorModel
from sim_plant.studies.campaign import draw, scenario_of
from sim_plant.studies.paper import CASE_II_STATES
from sim_plant.studies.seabed_study import Job
from tests.support import require as _require
from tests.support.cbuild import require_c_core

require_c_core()  # the reference flies libauvcore_double.so (make -C firmware_c shared)

from sim_plant.compiled import loop  # noqa: E402

try:
    loop.library()
except loop.CompiledUnavailable as exc:  # no compiler: skip locally, fail in CI
    _require.missing(str(exc), module=True)

_COL = {c: i for i, c in enumerate(LOG_COLUMNS)}


def _pair(sc: RunSpec) -> tuple[RunResult, RunResult]:
    """(Python closed loop with the C core, compiled loop) of one spec."""
    return run(replace(sc, step_fn=make_c_step)), loop.run_compiled(sc)


def _differing(a: np.ndarray, b: np.ndarray) -> list[str]:
    """The columns whose doubles are not the same bits (NaN payloads included)."""
    assert a.shape == b.shape
    same = a.view(np.int64) == b.view(np.int64)
    return [LOG_COLUMNS[j] for j in range(a.shape[1]) if not same[:, j].all()]


def _assert_same(a: RunResult, b: RunResult) -> None:
    assert _differing(a.data, b.data) == []
    assert repr(a.summary) == repr(b.summary)
    assert b.columns == LOG_COLUMNS


@pytest.mark.parametrize("state", CASE_II_STATES)
def test_case_ii_states_are_byte_equal_and_converge(state: tuple[float, float, float]) -> None:
    a, b = _pair(RunSpec(controller="saturated", initial=state, duration_s=60.0,
                         params=preset_values("paper")))
    _assert_same(a, b)
    d = b.data
    assert d.shape == (12000, len(LOG_COLUMNS))
    assert d[0, _COL["z"]] == state[1]
    # the vehicle reaches the path (40) and stays on it: true cross-path error z_e(t)
    assert np.max(np.abs(d[d[:, 0] >= 40.0, _COL["z_e_true"]])) < 0.05


def test_noisy_field_preset_runs_are_byte_equal() -> None:
    """The campaign's scenarios (field preset, Gauss-Markov noise, drawn vehicle, slew limit):
    the noise drawn in bulk equals the stream drawn sample by sample."""
    for i in (1,):
        sc = scenario_of(draw(11, i), "field")
        assert sc.sensors is not None and sc.sensors.noise_scale > 0
        a, b = _pair(sc)
        _assert_same(a, b)
        meas = b.data[:, _COL["z_meas"]] - b.data[:, _COL["z"]]
        assert 0 < np.std(meas) < 0.1  # the noise is there, of the suite's size (0.02 m x scale)


def test_the_python_core_flies_the_same_rows() -> None:
    """The campaign's engine today (closed_loop.run with the Python core): the same bits too
    on this scenario (autopilot.ccore: the C core equals the Python one but for the order of
    the fuzzy dot products, which did not show here)."""
    sc = replace(scenario_of(draw(11, 2), "field"), duration_s=20.0)
    a, b = run(sc), loop.run_compiled(sc)
    _assert_same(a, b)


def test_white_noise_bias_and_frozen_channel_are_byte_equal() -> None:
    sens = SensorModel(noise_scale=1.0, seed=5, kind="white", bias=(0.1, 0.05, 0.0, 0.0, 0.0, 0.0),
                       freeze_after_s=10.0, freeze_channels=("z",))
    a, b = _pair(RunSpec(duration_s=20.0, sensors=sens))
    _assert_same(a, b)
    zm = b.data[b.data[:, 0] >= 10.0, _COL["z_meas"]]
    assert np.all(zm == zm[0])  # the depth channel is held from 10 s on


def test_every_channel_frozen_holds_the_exact_sample() -> None:
    sens = SensorModel(noise_scale=1.0, seed=5, freeze_after_s=5.0)
    a, b = _pair(RunSpec(duration_s=10.0, sensors=sens))
    _assert_same(a, b)


@pytest.mark.parametrize("kw", [
    {"params": {"CTRL_RATE_HZ": 20.0}, "sensors": SensorModel(noise_scale=1.0, seed=2)},
    {"vehicle": replace(load_vehicle(), lambda_s=0.0)},
    {"model": load_vehicle().scaled({"M_uq": 1.2}), "disturbance": 0.5},
    {"path": StraightPath(), "fin_rate_limit": 0.5},
], ids=["20Hz-5-substeps", "no-fin-lag", "model-not-plant", "straight-slew"])
def test_plant_and_path_variants_are_byte_equal(kw: dict) -> None:
    a, b = _pair(RunSpec(duration_s=10.0, **kw))
    _assert_same(a, b)


def test_a_missing_compiler_is_one_line(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    monkeypatch.setattr(loop, "BUILD_DIR", tmp_path)
    monkeypatch.setattr(loop.shutil, "which", lambda _name: None)
    with pytest.raises(loop.CompiledUnavailable, match="needs a C compiler") as err:
        loop.build()
    assert "\n" not in str(err.value)


def test_backstepping_is_byte_equal() -> None:
    a, b = _pair(RunSpec(controller="backstepping", duration_s=20.0,
                         params=preset_values("paper")))
    _assert_same(a, b)
    assert np.all(b.data[:, _COL["w0_norm"]] == 0.0)


@pytest.mark.parametrize("name", ["paper", "step"])
def test_seabed_of_knots_or_a_sinusoid_is_byte_equal(name: str) -> None:
    a, b = _pair(RunSpec(duration_s=20.0, params=preset_values("paper"),
                         seabed=make_seabed(name)))
    _assert_same(a, b)
    alt = b.data[:, _COL["alt_true"]]
    assert np.all(np.isfinite(alt)) and np.min(alt) > 2.0  # the path stays above the bottom


def test_collision_ends_the_run_at_the_same_step() -> None:
    """slope20: the seabed rises 8 m at 20 deg into the paper's path: the hull touches it."""
    a, b = _pair(RunSpec(duration_s=40.0, params=preset_values("paper"),
                         seabed=make_seabed("slope20")))
    _assert_same(a, b)
    t_c = b.summary["collision_t_s"]
    assert t_c is not None and b.summary["collisions"] == 1
    assert len(b.data) == round(t_c / 0.005) < 8000
    last = b.data[-1]
    assert last[_COL["alt_true"]] < 0.3  # at the bottom when the run ends


def test_spectral_seabed_within_the_stated_tolerance() -> None:
    a, b = _pair(RunSpec(duration_s=10.0, params=preset_values("paper"),
                         seabed=make_seabed("rough", seed=3)))
    bad = _differing(a.data, b.data)
    assert set(bad) <= {"b_true", "alt_true"}
    for c in ("b_true", "alt_true"):
        np.testing.assert_allclose(b.data[:, _COL[c]], a.data[:, _COL[c]], rtol=0, atol=1e-12)


def test_a_diverging_plant_raises_the_same_plant_error() -> None:
    sc = RunSpec(controller="unsaturated", duration_s=30.0, params=preset_values("paper"),
                 fin_limit=False)
    with pytest.raises(PlantError) as py_err:
        run(replace(sc, step_fn=make_c_step))
    with pytest.raises(PlantError) as c_err:
        loop.run_compiled(sc)
    assert str(c_err.value) == str(py_err.value)


@pytest.mark.parametrize("change", [
    {"gcs_until_s": 5.0},
    {"param_changes": ((1.0, {"GUID_K2": 4.0}),)},
    {"encode_cmd": float},
    {"encode": lambda m: m},
    {"rangers": RangeSensorModel(beams=(Beam(7, 0.0, 0.0, 0.1, 100.0),))},
])
def test_what_it_does_not_fly_is_refused(change: dict) -> None:
    with pytest.raises(loop.NotCompiled, match="does not fly"):
        loop.run_compiled(RunSpec(duration_s=1.0, seabed=make_seabed("flat"), **change))


@pytest.mark.parametrize("family, condition, duration, events", [
    # (STEEP only above SB_STEEP_DEG, 28 deg since issue 27: the step's cliff and the 20 deg
    # slope are met in TRACK, then CLOSE)
    ("step", "lost", 65.0, ["TRACK -> CLOSE", "CLOSE -> TRACK", "TRACK -> HOLD"]),
    ("slope20", "dropouts", 46.0, ["TRACK -> CLOSE", "CLOSE -> TRACK"]),
    ("paper", "ardusub", 30.0, []),
])
def test_bottom_following_is_byte_equal(family: str, condition: str, duration: float,
                                        events: list[str]) -> None:
    """The seabed study's runs (SB_ENABLE = 1, the range sensors through the link's encoding,
    the supervisor on): the same rows, modes, readings accepted and rejected."""
    sc = replace(Job(family, condition, 5.0).spec(), duration_s=duration)
    a, b = _pair(sc)
    _assert_same(a, b)
    got = [e.split(" at ")[0].removeprefix("BOTTOM ") for e in b.summary["bottom_events"]]
    assert got == events
    assert b.summary["readings_accepted"] > 100
    # the vehicle follows the bottom: never below half the set-point, near it at the end
    assert b.summary["min_altitude_all_m"] > 2.5
    assert abs(b.data[-1, _COL["alt_true"]] - 5.0) < 1.0


def test_bottom_following_over_a_spectral_seabed_within_the_tolerance() -> None:
    sc = replace(Job("rough", "noise", 5.0).spec(), duration_s=15.0)
    a, b = _pair(sc)
    assert set(_differing(a.data, b.data)) <= {"b_true", "alt_true"}
    for c in ("b_true", "alt_true"):
        np.testing.assert_allclose(b.data[:, _COL[c]], a.data[:, _COL[c]], rtol=0, atol=1e-12)
    assert b.summary["readings_accepted"] == a.summary["readings_accepted"] > 0


_SUP = dict(supervise=True, duration_s=12.0)


@pytest.mark.parametrize("kw, first", [
    ({"initial": (-4.0, 5.0, 0.0), "duration_s": 20.0},
     "FAILSAFE HEIGHT at t=0.000s: action SURFACE"),
    ({"params": {"FS_DEPTH_MAX_M": 19.0}}, "FAILSAFE DEPTH at t=8.685s: action SURFACE"),
    ({"params": {"FS_PITCH_DEG": 15.0}, "initial": (-4.0, 15.0, 0.5)},
     "FAILSAFE PITCH at t=0.000s: action SURFACE"),
    ({"params": {**preset_values("paper"), "FS_EST_MAX": 1.0}},
     "FAILSAFE CORE at t=0.000s: action NEUTRAL"),
    ({"sensors": SensorModel(noise_scale=1.0, seed=3, freeze_after_s=10.0,
                             freeze_channels=("x",))},
     "FAILSAFE SENSOR at t=10.505s: action NEUTRAL"),
    ({"params": {"FS_ACT_SENS": 2}, "sensors": SensorModel(
        noise_scale=1.0, seed=3, freeze_after_s=10.0, freeze_channels=("z",))},
     "FAILSAFE SENSOR at t=10.505s: action SURFACE"),
    ({"params": {"FS_ACT_SENS": 3}, "sensors": SensorModel(freeze_after_s=10.0)},
     "FAILSAFE SENSOR at t=10.505s: action DISARM"),
], ids=["height", "depth", "pitch", "core", "sensor-x", "sensor-z-surface", "disarm"])
def test_supervised_runs_are_byte_equal(kw: dict, first: str) -> None:
    """The supervisor's triggers (SENSOR, CORE, PITCH, DEPTH, HEIGHT) and actions (NEUTRAL,
    SURFACE and its bases, DISARM): the same rows, events and surface bases."""
    a, b = _pair(RunSpec(**{**_SUP, **kw}))
    _assert_same(a, b)
    ev = b.summary["failsafe_events"]
    assert ev[0] == first
    t_on = float(first.split("t=")[1].split("s")[0])
    after = b.data[b.data[:, 0] >= t_on + 0.01]
    if "DISARM" in first:
        assert np.all(after[:, _COL["delta_c"]] == 0.0)
    else:
        assert np.all(after[:, _COL["status"]] == 12.0)  # STATUS_SUPERVISOR: the override flies
    if first.endswith("SURFACE") and "HEIGHT" in first:
        assert "SURFACED at t=18.360s: z = 0.50 m" in ev  # the vehicle reached the surface
        assert b.data[-1, _COL["z"]] < 0.6


def test_a_quiet_supervised_noisy_run_is_byte_equal() -> None:
    a, b = _pair(replace(scenario_of(draw(11, 2), "field"), supervise=True, duration_s=20.0))
    _assert_same(a, b)
    assert b.summary["failsafe_events"] == [] and b.summary["failsafe_surface_basis"] is None


def test_pairwise_sum_is_numpys() -> None:
    rng = np.random.default_rng(1)
    for n in (*range(1, 40), 127, 128, 129, 255, 256, 300):
        x = rng.standard_normal(n) ** 2 * 10.0 ** rng.uniform(-8, 8, n)
        assert loop.np_sum(x) == np.add.reduce(x), n


def test_seabed_depth_is_the_profiles() -> None:
    for name in ("paper", "ridge", "step", "slope7.5"):
        sb = make_seabed(name)
        for x in (-50.0, 0.0, 30.0, 30.0005, 50.0, 70.0, 119.9995, 120.0, 1e4):
            assert loop.seabed_depth(sb, x) == sb.depth(x), (name, x)
    sb = make_seabed("rough", seed=2)
    assert loop.seabed_depth(sb, 12.3) == pytest.approx(sb.depth(12.3), abs=1e-12)
    assert math.isfinite(loop.seabed_depth(sb, 12.3))
