"""The random-seabed generator (sim_plant/models/seabed_random.py) and the seabed study's
``--random N``: draws deterministic per (seed, index), the families' parameters in their
ranges, feasible where the study's notion says so, every draw flown by the compiled engine,
the same rows as the Python engine (issue 26, item 3)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from sim_plant.models import seabed_random as sr
from sim_plant.models.seabed import HULL_RADIUS_M, Seabed, Sinusoid, SpectralSum
from sim_plant.studies import seabed_study as st

pytest.importorskip("scipy")

N_FLOWN = 20
FLY_S = 20.0


def test_deterministic_per_seed_and_index():
    a, b = sr.draw_random(7, 3), sr.draw_random(7, 3)
    assert a == b and a.seabed == b.seabed and a.name == "r7-3-" + a.family
    # the index-th child of SeedSequence(seed).spawn: what draw_random's generator is
    child = np.random.SeedSequence(7).spawn(4)[3]
    g = np.random.Generator(np.random.PCG64(child))
    assert sr.RANDOM_FAMILIES[int(g.integers(0, len(sr.RANDOM_FAMILIES)))] == a.family
    assert sr.random_family(7, 3) == a.family and sr.random_name(7, 3) == a.name
    # independent of the other draws and of the order; different draws differ
    later = [sr.draw_random(7, i) for i in (5, 3, 0)]
    assert later[1] == a
    assert len({repr(sr.draw_random(7, i).params) for i in range(30)}) == 30
    assert sr.draw_random(8, 3).params != a.params
    with pytest.raises(ValueError):
        sr.draw_random(-1, 0)


def test_families_and_parameter_ranges():
    draws = [sr.draw_random(1, i) for i in range(240)]
    assert {d.family for d in draws} == set(sr.RANDOM_FAMILIES)
    x = np.linspace(*sr.WINDOW_M, 3001)
    for d in draws:
        rng = sr.RANGES[d.family]
        for k, (lo, hi) in rng.items():
            v = d.params[k]
            if k == "amp_m":  # capped by the slope limit
                cap = math.tan(math.radians(sr.SLOPE_LIMIT_DEG)) * d.params["wavelength_m"] / (
                    2 * math.pi)
                assert lo * 0 <= v <= min(hi, cap) + 1e-12, (d.name, k, v)
            elif k == "rms_m":  # halved until feasible
                assert lo * 0.5 ** d.params["rms_halved"] - 1e-12 <= v <= hi, (d.name, v)
            else:
                assert lo <= v <= hi, (d.name, k, v)
        sb = d.seabed
        assert isinstance(sb, Seabed)
        assert sb.knots or isinstance(sb.func, (Sinusoid, SpectralSum))
        b = sb.depth_array(x)
        # the relief bound: below the surface at 10 m set-point, far above FS_DEPTH_MAX_M
        assert np.all(np.abs(b - sr.BASE_DEPTH_M) <= sr.MAX_RELIEF_M + 2.0), d.name
        assert b.min() - 10.0 - HULL_RADIUS_M > 5.0
        # feasibility: the study's notion (no rise steeper than SB_SLOPE_DEG)
        assert d.feasible == (d.max_rise_deg <= sr.SLOPE_LIMIT_DEG + 1e-9)
        if d.family in ("ramp", "ridge", "cliff", "sinusoid", "rough", "swell+rough"):
            assert d.feasible, d.name
        if d.family == "step":
            assert d.feasible == (d.params["sign"] == -1)
            assert d.max_rise_deg in (0.0, 90.0)
        if d.family == "cliff":
            assert b[-1] > b[0] + 0.9  # a drop-off: deeper after it
    # a feasible draw exists in every family but the ones made of a step up
    assert sum(d.feasible for d in draws) > 0.7 * len(draws)


@pytest.fixture(scope="module")
def flown():
    """The first N_FLOWN draws of seed 0, flown FLY_S s at 5 m with 0.1 m noise, compiled."""
    groups = st.random_jobs(N_FLOWN, 0, 0, ("noise",), (5.0,), FLY_S)
    stats: dict = {}
    rows = st.random_study(groups, 1, "compiled", None, stats)
    return groups, rows, stats


def test_every_draw_flown_by_the_compiled_engine(flown):
    groups, rows, stats = flown
    assert stats == {"engine": "compiled", "seabeds": N_FLOWN, "engine_fallbacks": 0}
    assert len(rows) == N_FLOWN
    for r in rows:
        assert r["_engine"] == "compiled"
        assert math.isclose(r["t_end_s"], FLY_S, abs_tol=0.01), r["family"]
        assert r["collisions"] == 0, r["family"]
        # the vehicle flew its track and stayed off the bottom
        assert 20.0 < r["x_end_m"] < 25.0
        assert r["min_altitude_all_m"] > 2.5, r["family"]


def test_three_draws_identical_to_the_python_engine(flown):
    groups, rows, _ = flown
    # one of knots, one of a sinusoid or spectral sum, one more: the first of each kind
    kinds: dict[str, int] = {}
    for i, g in enumerate(groups):
        sb = g[0].seabed()
        kinds.setdefault("knots" if sb.knots else type(sb.func).__name__, i)
    pick = sorted(kinds.values())[:3]
    assert len(pick) == 3
    py = st.random_study([groups[i] for i in pick], 1, "python")
    for i, p in zip(pick, py, strict=True):
        c = rows[i]
        assert p["_engine"] == "python"
        for k in st.FIELDS + st.RANDOM_FIELDS:
            # a SpectralSum's b_true: within 1e-12 m (np.dot's order, docs/compiled.md)
            if isinstance(c[k], float) and c["random_family"] in ("rough", "swell+rough"):
                assert math.isclose(c[k], p[k], rel_tol=0, abs_tol=1e-9), (c["family"], k)
            else:
                assert c[k] == p[k], (c["family"], k)


def test_random_command(tmp_path):
    assert st.main(["--random", "3", "--random-start", "5", "--duration", "10", "--workers", "1",
                    "--out", str(tmp_path)]) == 0
    with open(tmp_path / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["family"] for r in rows] == [sr.random_name(0, i) for i in (5, 6, 7)]
    assert set(st.RANDOM_FIELDS) <= set(rows[0])
    rep = (tmp_path / "report.md").read_text()
    for sec in ("## The goal", "Clopper-Pearson", "## The worst 10 runs", "--random-start 5",
                "peak fin rate [deg/s]", "Memory: peak resident"):
        assert sec in rep, sec
    # the worst runs (all 3 here) flown again alone in the Python engine: the same figures
    assert "3 of 3 give the same figures in every runs.csv field" in rep, rep
    assert all(r["peak_fin_rate_dps"] not in ("", None) and float(r["peak_fin_rate_dps"]) > 0
               for r in rows)
    with pytest.raises(SystemExit):
        st.main(["--random", "2", "--families", "step", "--out", str(tmp_path)])
