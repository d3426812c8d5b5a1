"""sim_plant.studies.tails: empirical quantiles oriented to the bad tail, the Clopper-Pearson
interval against scipy's exact binomial interval and hand-computed cases, the taxonomy, the
worst runs and the Markdown table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from sim_plant.studies.tails import (
    QUANTILES,
    Metric,
    clopper_pearson,
    failure_rate,
    quantile_table,
    tail_quantiles,
    taxonomy,
    worst_runs,
)


def test_quantiles_are_order_statistics_of_the_bad_tail() -> None:
    x = list(range(1, 1001))  # 1 .. 1000
    hi = tail_quantiles(x, "high")
    assert hi["n"] == 1000 and hi["left_out"] == 0 and hi["worst"] == 1000
    assert hi["q"] == {0.5: 500, 0.9: 900, 0.99: 990, 0.999: 999}
    # low is worse (a min altitude): the value that a fraction q of the runs stay at or above
    lo = tail_quantiles(x, "low")
    assert lo["q"] == {0.5: 501, 0.9: 101, 0.99: 11, 0.999: 2} and lo["worst"] == 1
    for q, v in lo["q"].items():
        assert np.mean(np.array(x) >= v) >= q
    rng = np.random.default_rng(5)
    y = rng.normal(size=777)
    got = tail_quantiles(y, "high")["q"]
    assert got == dict(zip(QUANTILES, np.quantile(y, QUANTILES, method="inverted_cdf"),
                           strict=True))
    # under 1,000 runs the 99.9 % figure is the worst run's
    assert got[0.999] == y.max()


def test_missing_values_are_left_out_or_stand_for_never() -> None:
    vals = [1.0, None, 2.0, float("nan"), 3.0]
    t = tail_quantiles(vals, "high")
    assert t["n"] == 3 and t["left_out"] == 2 and t["q"][0.5] == 2.0
    never = tail_quantiles([10.0] * 998 + [None, None], "high", missing=math.inf)
    assert never["q"][0.99] == 10.0 and never["q"][0.999] == math.inf
    assert tail_quantiles([], "low")["q"][0.5] is None
    with pytest.raises(ValueError, match="worse"):
        tail_quantiles([1.0], "up")
    with pytest.raises(ValueError, match="levels"):
        tail_quantiles([1.0], "high", levels=(0.0,))


@pytest.mark.parametrize("k,n", [(0, 1), (1, 1), (0, 100), (100, 100), (3, 100), (7, 20),
                                 (1, 1000), (50, 100_000)])
def test_clopper_pearson_equals_scipys_exact_interval(k: int, n: int) -> None:
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = clopper_pearson(k, n)
    assert lo == pytest.approx(ci.low, rel=1e-9, abs=1e-15)
    assert hi == pytest.approx(ci.high, rel=1e-9, abs=1e-15)
    ci90 = binomtest(k, n).proportion_ci(confidence_level=0.9, method="exact")
    assert clopper_pearson(k, n, 0.9) == pytest.approx((ci90.low, ci90.high), rel=1e-9,
                                                       abs=1e-15)


def test_clopper_pearson_hand_computed_cases() -> None:
    # k = 0: [0, 1 - (alpha/2)^(1/n)]; k = n: [(alpha/2)^(1/n), 1]
    assert clopper_pearson(0, 100) == pytest.approx((0.0, 1 - 0.025 ** (1 / 100)), rel=1e-12)
    assert clopper_pearson(100, 100) == pytest.approx((0.025 ** (1 / 100), 1.0), rel=1e-12)
    assert clopper_pearson(0, 100)[1] == pytest.approx(0.03622, abs=5e-6)  # "rule of 3.7"
    # k = 3 of 100: the tabulated exact interval [0.62 %, 8.52 %]
    lo, hi = clopper_pearson(3, 100)
    assert lo == pytest.approx(0.00623, abs=5e-6) and hi == pytest.approx(0.08518, abs=5e-6)
    # the bounds hold their tail probabilities: P(X >= 3 | lo) = P(X <= 3 | hi) = 2.5 %
    from scipy.stats import binom

    assert binom.sf(2, 100, lo) == pytest.approx(0.025, rel=1e-9)
    assert binom.cdf(3, 100, hi) == pytest.approx(0.025, rel=1e-9)
    fr = failure_rate(3, 100)
    assert (fr.k, fr.n, fr.rate, fr.lo, fr.hi) == (3, 100, 0.03, lo, hi)
    for bad in ((-1, 10), (11, 10), (0, 0)):
        with pytest.raises(ValueError):
            clopper_pearson(*bad)
    with pytest.raises(ValueError, match="confidence"):
        clopper_pearson(1, 10, 1.0)


def test_taxonomy_and_worst_runs() -> None:
    reasons = ["limit cycle a", "steady offset b", "limit cycle c", "x"]
    assert taxonomy(reasons, lambda r: r.split(" ")[0]) == {"limit": 2, "steady": 1, "x": 1}
    rows = [{"i": 0, "e": 1.0}, {"i": 1, "e": math.inf}, {"i": 2, "e": 3.0},
            {"i": 3, "e": float("nan")}, {"i": 4, "e": 3.0}]
    assert [r["i"] for r in worst_runs(rows, lambda r: r["e"], 4)] == [1, 3, 2, 4]
    assert worst_runs(rows, lambda r: r["e"], 0) == []
    with pytest.raises(ValueError):
        worst_runs(rows, lambda r: r["e"], -1)


def test_quantile_table_skips_absent_metrics_and_escapes_pipes() -> None:
    groups = {"a": [{"m": float(v), "s": None} for v in range(10)], "b": [{"m": 1.0, "s": 5.0}]}
    lines = quantile_table(groups, [Metric("m", "max |z| [m]"), Metric("alt", "min alt", "low"),
                                    Metric("s", "settle [s]", "high", missing=math.inf)])
    assert lines[0].startswith("| metric | worse | group | runs | p50 | p90 | p99 | p99.9 |")
    assert "| max \\|z\\| [m] | high | a | 10 | 4 | 8 | 9 | 9 | 9 |" in lines
    assert not any("min alt" in ln for ln in lines)
    assert "| settle [s] | high | a | 10 | never | never | never | never | never |" in lines
    assert "| settle [s] | high | b | 1 | 5 | 5 | 5 | 5 | 5 |" in lines
