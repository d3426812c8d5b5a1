"""The seabed study flies the compiled engine (``--engine compiled``, the default) and the
Python reference (``--engine python``) to the same rows: three seabed kinds (a sinusoid,
knots with vertical cliffs, a spectral sum) x two sensor conditions (exact ranges, ArduSub's
outliers), 25 s (issue 26, item 2)."""

from __future__ import annotations

import io
import math

import pytest

from sim_plant.studies import seabed_study as st

pytest.importorskip("scipy")

FAMS = ("paper", "step", "rough")
CONDS = ("clean", "ardusub")
DUR_S = 25.0


def _csv(results: list[dict]) -> list[str]:
    buf = io.StringIO()
    st.write_csv_rows(buf, results)
    return buf.getvalue().splitlines()


@pytest.fixture(scope="module")
def both():
    todo = [st.Job(f, c, 5.0, DUR_S) for f in FAMS for c in CONDS]
    out = {}
    for eng in st.ENGINES:
        stats: dict = {}
        out[eng] = (st.study(todo, 1, eng, stats), stats)
    return out


def test_rows_identical_between_engines(both):
    (rc, sc), (rp, sp) = both["compiled"], both["python"]
    assert sc == {"engine": "compiled", "engine_fallbacks": 0}
    assert sp == {"engine": "python", "engine_fallbacks": 0}
    assert [r["_engine"] for r in rc] == ["compiled"] * len(rc)
    assert _csv(rc) == _csv(rp)
    for a, b in zip(rc, rp, strict=True):
        # every figure exact, but over the spectral sum (b_true within 1e-12 m: np.dot's order)
        for k in st.FIELDS:
            if a["family"] == "rough" and isinstance(a[k], float):
                assert math.isclose(a[k], b[k], rel_tol=0, abs_tol=1e-9), k
            else:
                assert a[k] == b[k], (a["family"], a["condition"], k)
        assert (a["_z"] == b["_z"]).all()  # z(t): the same bits


def test_vehicle_follows_in_both(both):
    """The behaviour the rows state: no collision, the true altitude above half the set-point,
    30 m of track in 25 s, outliers gated only in the ArduSub condition."""
    for r in both["compiled"][0]:
        assert r["collisions"] == 0
        assert r["min_altitude_all_m"] > 2.5, (r["family"], r["condition"])
        assert 25.0 < r["x_end_m"] < 30.0
        assert (r["rej_GATE"] > 0) == (r["condition"] == "ardusub")


def test_refused_job_flown_in_python_and_counted(monkeypatch):
    from sim_plant.compiled import loop

    def refuse(spec):
        raise loop.NotCompiled("test: refused")

    monkeypatch.setattr(loop, "run_compiled", refuse)
    stats: dict = {}
    res = st.study([st.Job("flat", "clean", 5.0, 10.0)], 1, "compiled", stats)
    assert stats == {"engine": "compiled", "engine_fallbacks": 1}
    assert res[0]["_engine"] == "python" and res[0]["collisions"] == 0
    with pytest.raises(ValueError, match="unknown engine"):
        st.study([], 1, "numba")


def test_engine_option(tmp_path):
    with pytest.raises(SystemExit):
        st.main(["--engine", "numba", "--out", str(tmp_path)])
