"""Studies judged on their tails (issue 26, item 3): empirical quantiles to 99.9 %, the worst
runs, a failure taxonomy and an exact confidence interval on the failure rate.

Pure numpy / scipy, no I/O: a study (``auv-campaign``, the seabed study) hands its rows (dicts)
and says which column is which and which way is worse; this module computes and formats.

Quantiles are empirical (numpy's ``inverted_cdf``: an order statistic, no interpolation), so a
run that never settles (``None`` settle time, counted as +inf) can be the 99.9 % figure, and
the figure is always the value of one run. For a metric where *low* is worse (min altitude) the
p-quantile reported is the value that a fraction p of the runs stay at or above (the (1 - p)
quantile of the values).

The failure rate's interval is the two-sided Clopper-Pearson one (Clopper and Pearson 1934):
for k failures in n runs at confidence 1 - alpha,
``lo = B(alpha/2; k, n - k + 1)`` (0 when k = 0) and ``hi = B(1 - alpha/2; k + 1, n - k)``
(1 when k = n), B(p; a, b) the p-quantile of the beta distribution: the same as
``scipy.stats.binomtest(k, n).proportion_ci(method="exact")``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import beta

__all__ = ["QUANTILES", "Metric", "FailureRate", "tail_quantiles", "clopper_pearson",
           "failure_rate", "taxonomy", "worst_runs", "quantile_table", "level_label"]

#: The quantile levels every study reports (fractions of the runs).
QUANTILES: tuple[float, ...] = (0.5, 0.9, 0.99, 0.999)


@dataclass(frozen=True)
class Metric:
    """A column of a study's rows judged by its tail.

    column: the row key; label: what it is, with its unit (e.g. "settle time [s]");
    worse: "high" or "low" (which tail is the bad one); missing: the value a ``None`` stands
    for (e.g. +inf for a run that never settles), or None to leave such runs out (counted)."""

    column: str
    label: str
    worse: str = "high"
    missing: float | None = None


@dataclass(frozen=True)
class FailureRate:
    """k failures in n runs: the rate k / n and its two-sided interval [lo, hi] at
    ``confidence`` (Clopper-Pearson)."""

    k: int
    n: int
    rate: float
    lo: float
    hi: float
    confidence: float


def level_label(q: float) -> str:
    """"p50", "p90", "p99", "p99.9" for 0.5, 0.9, 0.99, 0.999."""
    return "p" + f"{100 * q:.6g}"


def tail_quantiles(values: Iterable[float | None], worse: str = "high",
                   levels: Sequence[float] = QUANTILES,
                   missing: float | None = None) -> dict:
    """Empirical quantiles of ``values`` oriented to the bad tail.

    ``worse == "high"``: the level-q figure is the smallest value with at least a fraction q
    of the runs at or below it (``np.quantile(x, q, method="inverted_cdf")``). ``worse ==
    "low"``: the largest value with at least a fraction q of the runs at or above it. NaN
    values and ``None`` (when ``missing`` is None) are left out and counted in ``left_out``;
    with ``missing`` given, a ``None`` stands for that value (e.g. math.inf).

    Returns {"n": runs used, "left_out": runs left out, "q": {level: value or None},
    "worst": the worst value or None}; the figures are None when no run is left.

    Raises:
        ValueError: ``worse`` is not "high" or "low", or a level is outside (0, 1]."""
    if worse not in ("high", "low"):
        raise ValueError(f"worse must be 'high' or 'low', not {worse!r}")
    if any(not 0.0 < q <= 1.0 for q in levels):
        raise ValueError(f"quantile levels must be in (0, 1]: {tuple(levels)}")
    raw = [missing if v is None else v for v in values]
    kept = np.array([v for v in raw if v is not None and not math.isnan(v)], dtype=float)
    left_out = len(raw) - len(kept)
    if not len(kept):
        return {"n": 0, "left_out": left_out, "q": {q: None for q in levels}, "worst": None}
    x = kept if worse == "high" else -kept
    qs = np.quantile(x, list(levels), method="inverted_cdf")
    sign = 1.0 if worse == "high" else -1.0
    return {"n": len(kept), "left_out": left_out,
            "q": {q: float(sign * v) for q, v in zip(levels, qs, strict=True)},
            "worst": float(sign * x.max())}


def clopper_pearson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The two-sided Clopper-Pearson interval [lo, hi] on a binomial proportion from k successes
    (here: failures) in n trials at ``confidence`` (see the module's docstring for the formula).

    Raises:
        ValueError: n < 1, k outside [0, n], or confidence outside (0, 1)."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1 (k = {k}, n = {n})")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), not {confidence}")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def failure_rate(k: int, n: int, confidence: float = 0.95) -> FailureRate:
    """k failures in n runs with their Clopper-Pearson interval.

    Raises:
        ValueError: as :func:`clopper_pearson`."""
    lo, hi = clopper_pearson(k, n, confidence)
    return FailureRate(k=k, n=n, rate=k / n, lo=lo, hi=hi, confidence=confidence)


def taxonomy(reasons: Iterable[str], kind_of: Callable[[str], str]) -> dict[str, int]:
    """Counts of failures per kind (``kind_of(reason)``), most frequent first (ties by name)."""
    counts: dict[str, int] = {}
    for r in reasons:
        k = kind_of(r)
        counts[k] = counts.get(k, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def worst_runs(rows: Iterable[dict], key: Callable[[dict], float], k: int = 10) -> list[dict]:
    """The ``k`` rows with the largest ``key(row)`` (the worst first; ties keep the rows'
    order). ``key`` returns a float where higher is worse (+inf for the worst of all: a
    non-finite run); NaN counts as +inf.

    Raises:
        ValueError: k < 0."""
    if k < 0:
        raise ValueError(f"k must be >= 0, not {k}")
    scored = []
    for i, r in enumerate(rows):
        s = float(key(r))
        scored.append((-(math.inf if math.isnan(s) else s), i, r))
    scored.sort(key=lambda x: (x[0], x[1]))
    return [r for _, _, r in scored[:k]]


def _fmt(v: float | None, spec: str) -> str:
    if v is None:
        return "-"
    if math.isinf(v):
        return "never" if v > 0 else "-inf"
    return format(v, spec)


def quantile_table(groups: dict[str, Sequence[dict]], metrics: Sequence[Metric],
                   levels: Sequence[float] = QUANTILES, spec: str = ".3g") -> list[str]:
    """Markdown lines: one table row per (metric, group) with n, the quantiles at ``levels``
    (oriented to the bad tail, see :func:`tail_quantiles`) and the worst value. A metric no
    row of any group has is skipped. +inf is written "never"; a label's pipes are escaped."""
    lines = ["| metric | worse | group | runs | " + " | ".join(level_label(q) for q in levels)
             + " | worst |", "|---|---|---|---|" + "---|" * len(levels) + "---|"]
    for m in metrics:
        if not any(m.column in r for rs in groups.values() for r in rs):
            continue
        for g, rs in groups.items():
            tq = tail_quantiles((r.get(m.column) for r in rs), m.worse, levels, m.missing)
            runs = f"{tq['n']}" + (f" ({tq['left_out']} left out)" if tq["left_out"] else "")
            cells = [_fmt(tq["q"][q], spec) for q in levels]
            label = m.label.replace("|", "\\|")
            lines.append(f"| {label} | {m.worse} | {g} | {runs} | " + " | ".join(cells)
                         + f" | {_fmt(tq['worst'], spec)} |")
    return lines
