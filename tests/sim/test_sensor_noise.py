"""The sensor noise models (issue 11, item 1): the band-limited first-order Gauss-Markov model
(the default) has the stated one-sigma per channel from its first sample and the lag-1
autocorrelation exp(-h / tau); it is deterministic per seed; the white model is still white
and is the noise of before (the same numbers from the same seed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.core import Measurement
from sim_plant.models.sensors import TYPICAL_NOISE_STD, TYPICAL_NOISE_TAU_S, SensorModel
from sim_plant.scenario import Scenario, ScenarioError

H = 0.005  # s, the default control period (200 Hz)
ZERO = (0.0,) * 6


def _errors(model: SensorModel, n: int, h: float = H) -> np.ndarray:
    """(n, 6) errors of ``n`` successive samples of an exact zero state."""
    s = model.stream(h)
    return np.array([s(Measurement(k * h, *ZERO))[1:] for k in range(n)])


def _lag1(e: np.ndarray) -> float:
    e = e - e.mean()
    return float(np.dot(e[:-1], e[1:]) / np.dot(e, e))


@pytest.mark.parametrize("ch", range(6))
def test_gauss_markov_std_and_lag1_correlation_per_channel(ch: int) -> None:
    """A long sample per channel, at h = tau / 5 (a = 0.82: its correlation is measurable
    for the slow channels too): std within 5 % of sigma, lag-1 autocorrelation within 0.02 of
    exp(-h / tau)."""
    tau = TYPICAL_NOISE_TAU_S[ch]
    h = tau / 5.0
    e = _errors(SensorModel(noise_scale=1.0, seed=11 + ch), 40_000, h)[:, ch]
    sigma = TYPICAL_NOISE_STD[ch]
    assert np.std(e) == pytest.approx(sigma, rel=0.05)
    assert _lag1(e) == pytest.approx(math.exp(-h / tau), abs=0.02)


def test_gauss_markov_at_the_control_period() -> None:
    """At h = 5 ms: the gyro rate q (tau 30 ms) has lag-1 correlation exp(-1/6) = 0.85 and the
    stated std, scaled by noise_scale; the slow channels are nearly constant from sample to
    sample (correlation 0.990 to 0.9998)."""
    e = _errors(SensorModel(noise_scale=2.0, seed=5), 60_000)
    q = e[:, 5]
    assert np.std(q) == pytest.approx(2.0 * TYPICAL_NOISE_STD[5], rel=0.05)
    assert _lag1(q) == pytest.approx(math.exp(-H / TYPICAL_NOISE_TAU_S[5]), abs=0.01)
    for ch in range(5):
        assert _lag1(e[:, ch]) == pytest.approx(math.exp(-H / TYPICAL_NOISE_TAU_S[ch]), abs=0.005)


def test_gauss_markov_is_stationary_from_the_first_sample() -> None:
    """Across 3000 seeds, the error of the first sample and of the 20th already has the stated
    std on every channel (no start-up transient from zero), and the correlation between them is
    exp(-19 h / tau)."""
    n_seeds, k = 3000, 20
    first, later = [], []
    for seed in range(n_seeds):
        e = _errors(SensorModel(noise_scale=1.0, seed=seed), k)
        first.append(e[0])
        later.append(e[-1])
    first, later = np.array(first), np.array(later)
    sigma = np.array(TYPICAL_NOISE_STD)
    np.testing.assert_allclose(first.std(axis=0) / sigma, 1.0, atol=0.06)
    np.testing.assert_allclose(later.std(axis=0) / sigma, 1.0, atol=0.06)
    for ch in range(6):
        r = np.corrcoef(first[:, ch], later[:, ch])[0, 1]
        assert r == pytest.approx(math.exp(-(k - 1) * H / TYPICAL_NOISE_TAU_S[ch]), abs=0.05)


@pytest.mark.parametrize("kind", ["gauss-markov", "white"])
def test_deterministic_per_seed(kind: str) -> None:
    a = _errors(SensorModel(noise_scale=1.0, seed=3, kind=kind), 500)
    b = _errors(SensorModel(noise_scale=1.0, seed=3, kind=kind), 500)
    c = _errors(SensorModel(noise_scale=1.0, seed=4, kind=kind), 500)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_white_is_white_and_the_noise_of_before() -> None:
    """The white model: every channel's std sigma, lag-1 autocorrelation about 0, and exactly
    the numbers of the model before issue 11 (sigma times one standard_normal(6) draw of
    PCG64(seed) per sample, added to the state plus bias)."""
    m = SensorModel(noise_scale=1.0, seed=9, kind="white", bias=(0.1, 0, 0, 0, 0, -0.2))
    e = _errors(m, 40_000)
    sigma = np.array(TYPICAL_NOISE_STD)
    rng = np.random.Generator(np.random.PCG64(9))
    old = np.array([np.zeros(6) + np.array(m.bias) + sigma * rng.standard_normal(6)
                    for _ in range(40_000)])
    assert np.array_equal(e, old)
    for ch in range(6):
        x = e[:, ch] - m.bias[ch]
        assert np.std(x) == pytest.approx(sigma[ch], rel=0.03)
        assert abs(_lag1(x)) < 0.02


def test_the_model_needs_the_period_and_a_known_kind() -> None:
    with pytest.raises(ValueError, match="period"):
        SensorModel(noise_scale=1.0).stream()
    SensorModel(noise_scale=1.0, kind="white").stream()  # white needs no period
    SensorModel().stream()  # no noise: no period needed (a freeze only)
    with pytest.raises(ValueError, match="noise model"):
        SensorModel(kind="pink")


def test_freeze_still_holds_the_last_value() -> None:
    s = SensorModel(noise_scale=1.0, seed=1, freeze_after_s=0.01).stream(H)
    out = [s(Measurement(k * H, float(k), *ZERO[1:])) for k in range(6)]
    assert out[2][1:] == out[5][1:] and out[5].t == 5 * H
    assert out[0][1:] != out[1][1:]


def test_scenario_key_and_option() -> None:
    """``sensor_noise_model`` in a scenario (default gauss-markov), round trip through TOML,
    and the in-process run made from it gets the model."""
    from sim_plant.cli import spec_from_scenario

    assert Scenario().sensor_noise_model == "gauss-markov"
    sc = Scenario(sensor_noise=1.0, sensor_noise_model="white", duration_s=1.0)
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert spec_from_scenario(sc).sensors.kind == "white"
    assert spec_from_scenario(sc.replace(sensor_noise_model="gauss-markov")).sensors.kind \
        == "gauss-markov"
    for bad in ("pink", 1, None):
        with pytest.raises(ScenarioError, match="sensor_noise_model"):
            Scenario(sensor_noise_model=bad)


def test_cli_option_reaches_the_run(tmp_path) -> None:
    """``auv-sim run --sensor-noise-model white`` flies white noise, the default the
    Gauss-Markov noise: the same seed gives different logs; a bad name is one line, status 2."""
    from sim_plant import cli

    base = ["run", "--duration", "0.5", "--sensor-noise", "1", "--sensor-seed", "2"]
    assert cli.main([*base, "--out", str(tmp_path / "gm")]) == 0
    assert cli.main([*base, "--sensor-noise-model", "white", "--out", str(tmp_path / "w")]) == 0
    assert cli.main([*base, "--sensor-noise-model", "gauss-markov",
                     "--out", str(tmp_path / "gm2")]) == 0
    gm = (tmp_path / "gm" / "log.csv").read_bytes()
    assert gm == (tmp_path / "gm2" / "log.csv").read_bytes()
    assert gm != (tmp_path / "w" / "log.csv").read_bytes()
    assert cli.main([*base, "--sensor-noise-model", "pink", "--out", str(tmp_path / "p")]) == 2
