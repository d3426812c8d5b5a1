"""The 3-D survey study (sim_plant.studies.survey3d) in its quick form: the mission, the
uncoupled ablation and two perturbed scenarios on a short lawnmower; the report's figures are
computed and the success criterion is applied (the 100-scenario study is docs/survey3d)."""

from __future__ import annotations

import json
import math

import pytest

from sim_plant.studies import survey3d as s3


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    """The quick study (4 short runs, 2 workers) into a temporary directory."""
    out = tmp_path_factory.mktemp("survey3d")
    res = s3.run_study(out, campaign=2, workers=2, quick=True, plots=False)
    return out, res


def test_quick_study_writes_its_report_and_figures(quick: tuple) -> None:
    out, res = quick
    rows = res["rows"]
    assert [r["kind"] for r in rows] == ["mission", "ablation", "scenario", "scenario"]
    # the compiled 3-D loop flies by default (the quick study's ablation is the uncoupled
    # plant, couple=False, which it flies; a plant variant, plant_factory, would go to run3)
    assert [r["engine"] for r in rows] == ["compiled"] * 4
    mis = rows[0]
    for key in ("xtrack_legs_rms_m", "xtrack_legs_max_m", "alt_rms_legs_m", "alt_max_legs_m",
                "alt_rms_turns_m", "alt_max_turns_m", "min_alt_m", "max_roll_deg",
                "elev_rev_s", "elev_travel_deg_s", "rud_rev_s", "rud_travel_deg_s"):
        assert mis[key] is not None and math.isfinite(mis[key]), key
    assert mis["collisions"] == 0 and mis["min_alt_m"] > s3.MIN_ALT_M
    assert mis["roll_limit_deg"] == 45.0 and mis["max_roll_deg"] < 45.0
    assert "-m v p [heave, m/s^2]" in mis["terms"]
    text = (out / "report.md").read_text()
    assert "## 1. The mission" in text and "## 2. The turns' cost" in text
    assert "## 3. Perturbed vehicles" in text and "--replay" in text
    assert (out / "runs.csv").read_text().count("\n") == 5
    assert json.loads((out / "results.json").read_text())["stats"]["n"] == 2


def test_success_criterion_is_applied(quick: tuple) -> None:
    _, res = quick
    for r in res["rows"]:
        ok, why = s3.judge(r)
        assert r["success"] is ok and r["why"] == why
        assert ok == (r["finite"] and r["s_h_end_m"] >= r["path_length_m"] - s3.END_TOL_M
                      and r["collisions"] == 0 and r["min_alt_m"] > s3.MIN_ALT_M
                      and r["failsafes"] == 0 and r["xtrack_max_m"] < s3.XTRACK_MAX_M)
    st = res["stats"]
    sc = [r for r in res["rows"] if r["kind"] == "scenario"]
    assert st["success"] == sum(r["success"] for r in sc)
    assert st["feasible"] == sum(bool(r["feasible"]) for r in sc)


def test_judge_names_each_failure() -> None:
    good = {"finite": True, "s_h_end_m": 100.0, "path_length_m": 100.0, "collisions": 0,
            "min_alt_m": 4.0, "failsafes": 0, "failsafe_events": "", "xtrack_max_m": 0.5}
    assert s3.judge(good) == (True, "")
    for over, word in (({"s_h_end_m": 90.0}, "end"), ({"collisions": 1}, "collision"),
                       ({"min_alt_m": 2.4}, "min altitude"), ({"failsafes": 1}, "failsafe"),
                       ({"xtrack_max_m": 5.0}, "cross-track"), ({"finite": False}, "finite")):
        ok, why = s3.judge({**good, **over})
        assert not ok and word in why


def test_draws_are_seeded_and_the_autopilot_keeps_the_nominal_model() -> None:
    d = s3.draw(24, 3)
    assert d == s3.draw(24, 3) and d != s3.draw(24, 4)
    for c in (*s3.VERT_COEFFS, *s3.LAT_COEFFS):
        assert 0.8 <= d.factors[c] <= 1.2
    for c in s3.FIN_COEFFS:
        assert 0.7 <= d.factors[c] <= 1.3
    spec = s3.scenario_spec(d, s3.QUICK_PATH)
    assert spec.model6 is s3.nominal() and spec.vehicle6 != s3.nominal()
    assert spec.vehicle6.N_uudr == pytest.approx(s3.nominal().N_uudr * d.factors["N_uudr"])


def test_drop_plant_removes_exactly_the_named_term() -> None:
    from sim_plant.models.plant6 import Plant6

    v6 = s3.nominal()
    st = Plant6(v6).initial(0.0, 0.0, 20.0, 0.05, 0.3, phi=0.2)._replace(v=0.1, p=0.05, r=-0.1)
    full = Plant6(v6).deriv(0.0, st, (0.0, 0.1))
    drop = s3.DropPlant6(v6, drop=frozenset({"m_vp"})).deriv(0.0, st, (0.0, 0.1))
    m = v6.vertical.m
    assert drop[8] - full[8] == pytest.approx(m * st.v * st.p / (m - v6.vertical.Z_wdot))
    assert drop[:8] == full[:8] and drop[9:] == full[9:]
    unc = Plant6(v6, couple=False).deriv(0.0, st, (0.0, 0.1))
    every = frozenset(t for ts, _ in s3.TERM_GROUPS.values() for t in ts)
    allgone = s3.DropPlant6(v6, drop=every).deriv(0.0, st, (0.0, 0.1))
    for i in (2, 4, 8, 10):  # z_dot, theta_dot, w_dot, q_dot: as couple=False
        assert allgone[i] == pytest.approx(unc[i], rel=1e-12, abs=1e-12)
