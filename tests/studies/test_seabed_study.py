"""The seabed study (sim_plant/studies/seabed_study.py, tools/seabed_study.py): the --quick grid (paper,
step x clean, ardusub x 5 m, 30 s, plus the paper's known-path comparison) runs, writes runs.csv
and report.md with the expected columns and sections, and is deterministic: the same CSV twice,
and with 1 or 2 workers."""

from __future__ import annotations

import csv
import math

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("scipy")

from sim_plant.studies import seabed_study as st  # noqa: E402


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    a = tmp_path_factory.mktemp("q2")
    b = tmp_path_factory.mktemp("q1")
    assert st.main(["--quick", "--workers", "2", "--out", str(a)]) == 0
    assert st.main(["--quick", "--workers", "1", "--no-plots", "--out", str(b)]) == 0
    return a, b


def _rows(d):
    with open(d / "runs.csv") as f:
        return list(csv.DictReader(f))


def test_quick_grid_columns_and_rows(quick):
    a, _ = quick
    rows = _rows(a)
    with open(a / "runs.csv") as f:
        assert tuple(f.readline().strip().split(",")) == st.FIELDS
    for col in ("family", "condition", "altitude_m", "altitude_error_rms_m",
                "altitude_error_max_m", "min_altitude_m", "min_altitude_all_m",
                "altitude_settle_s", "collisions", "collision_t_s", "mode_TRACK_s",
                "mode_STEEP_s", "mode_CLOSE_s", "mode_HOLD_s", "mode_CLIMB_s", "rej_GATE",
                "readings_accepted", "reaction_m", "verdict"):
        assert col in rows[0], col
    keys = [(r["family"], r["condition"], r["altitude_m"], r["path"]) for r in rows]
    # the grid in its order, then the paper comparison (online + known, 0.1 m noise)
    assert keys == [("paper", "clean", "5.0000", "online"), ("paper", "ardusub", "5.0000", "online"),
                    ("step", "clean", "5.0000", "online"), ("step", "ardusub", "5.0000", "online"),
                    ("paper", "noise", "5.0000", "online"), ("paper", "noise", "5.0000", "known")]
    for r in rows:
        assert math.isclose(float(r["duration_s"]), 30.0)
        assert r["collisions"] in ("0", "1")
        assert r["verdict"] in st._SHORT
        # 30 s at 1.25 m/s from x = -4 m
        assert 30.0 < float(r["x_end_m"]) < 36.0, r["x_end_m"]
    by = {k: r for k, r in zip(keys, rows, strict=True)}
    # the reaction is measured against the clean run: 0 for the clean run itself, small but
    # non-zero with ArduSub's outliers, none for the known path
    assert float(by[("paper", "clean", "5.0000", "online")]["reaction_m"]) == 0.0
    re_ = float(by[("paper", "ardusub", "5.0000", "online")]["reaction_m"])
    assert 0.0 < re_ < 0.5, re_
    assert by[("paper", "noise", "5.0000", "known")]["reaction_m"] == ""
    # ArduSub's outliers are gated; exact ranges are never
    assert int(by[("paper", "ardusub", "5.0000", "online")]["rej_GATE"]) > 10
    assert int(by[("paper", "clean", "5.0000", "online")]["rej_GATE"]) == 0
    # the known path (40) over the paper seabed is exactly 5 m up: it settles (the study's
    # figures of a run that does not depend on the seabed estimator)
    k = by[("paper", "noise", "5.0000", "known")]
    assert k["verdict"] == "followed"
    assert k["altitude_settle_s"] != "" and float(k["altitude_settle_s"]) < 25.0
    assert float(k["min_altitude_all_m"]) > 4.5
    assert float(k["mode_TRACK_s"]) == 0.0  # bf_mode is NaN with SB_ENABLE 0
    # the online path: no collision on the paper seabed, the mode times add up to the run
    for r in rows[:2]:
        assert r["collisions"] == "0"
        assert float(r["min_altitude_all_m"]) > 2.5
        tot = sum(float(r[f"mode_{m}_s"]) for m in ("TRACK", "HOLD", "CLIMB", "STEEP", "CLOSE"))
        assert math.isclose(tot, 30.0, abs_tol=0.01), tot


def test_quick_report(quick):
    a, _ = quick
    rep = (a / "report.md").read_text()
    assert "tools/seabed_study.py --out" in rep
    for sec in ("## The paper's seabed, path known vs path unknown",
                "## Verdict per family x altitude", "## ArduSub's outliers: the reaction"):
        assert sec in rep, sec
    assert "(a) path known (40)" in rep and "(b) path from the sensors" in rep
    for png in ("paper_known_vs_online.png", "path_paper.png", "alt_error_5m.png"):
        assert (a / png).stat().st_size > 5000, png
        assert f"({png})" in rep
    # figures are only referenced when written
    assert "path_step.png" not in rep


def test_deterministic_and_independent_of_workers(quick, tmp_path):
    a, b = quick
    assert (a / "runs.csv").read_text() == (b / "runs.csv").read_text()
    assert st.main(["--quick", "--workers", "2", "--no-plots", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "runs.csv").read_text() == (a / "runs.csv").read_text()


def test_verdict_rules():
    base = {"collisions": 0, "mode_STEEP_s": 0.0, "mode_CLOSE_s": 0.0, "altitude_m": 2.0,
            "min_altitude_all_m": 1.5}
    assert st.verdict(base) == "followed"
    assert st.verdict({**base, "min_altitude_all_m": 0.9}) == "low"
    assert st.verdict({**base, "mode_STEEP_s": 0.1}) == "climbed early"
    assert st.verdict({**base, "mode_CLOSE_s": 0.1}) == "too close"
    assert st.verdict({**base, "mode_STEEP_s": 1.0, "mode_CLOSE_s": 0.1}) == \
        "climbed early + too close"
    assert st.verdict({**base, "collisions": 1, "mode_CLOSE_s": 3.0}) == "collision"


def test_trim_matches_the_vehicle_facts():
    """The trim the report quotes: 3-10 deg climbing at 15 deg, 21-28 deg diving, under
    0.9-1.1 x (39)."""
    up = [st.trim_fin_deg(15.0, d) for d in (0.9, 1.1)]
    down = [st.trim_fin_deg(-15.0, d) for d in (0.9, 1.1)]
    assert 3.0 < min(up) < max(up) < 10.5
    assert 20.5 < min(down) < max(down) < 28.0


def test_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        st.main(["--conditions", "fog", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        st.main(["--families", "nowhere.csv", "--out", str(tmp_path)])
    with pytest.raises(ValueError):
        st.condition_model("fog")
