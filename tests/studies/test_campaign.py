"""auv-campaign: deterministic draws, presets read at run time, replay of one run alone, local and
Dask executors, the feasibility split and failure reasons of the report."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from autopilot.params import PRESETS
from sim_plant.studies import campaign
from sim_plant.studies.campaign import (
    COEFFS,
    TableWriter,
    draw,
    error_columns,
    failure_reason,
    fly_one,
    iter_study,
    main,
    read_table,
    run_study,
    scenario_of,
    write_report,
    write_table,
)


def test_draws_are_deterministic_and_independent_of_other_indices() -> None:
    assert draw(7, 3) == draw(7, 3)
    assert draw(7, 3) != draw(7, 4) and draw(7, 3) != draw(8, 3)
    d = draw(1, 0)
    assert -30 <= d.x0 <= 30 and 1 <= d.z0 <= 50 and -1.2 <= d.theta0 <= 1.2
    assert all(0.7 <= f <= 1.3 for f in d.factors.values())


def test_preset_values_are_read_when_the_run_is_flown(monkeypatch) -> None:
    """The field preset is still being designed: its values come from the table at run time."""
    from autopilot.params import preset_values

    for p in PRESETS:
        assert scenario_of(draw(1, 0), p).params == preset_values(p)
    assert scenario_of(draw(1, 0), "bounded").params == dict(campaign.BOUNDED)
    with pytest.raises(ValueError, match="unknown preset"):
        campaign.variant_values("nope")
    monkeypatch.setattr(campaign, "preset_values",
                        lambda name: {"ROB_SGN_BL": 0.05} if name == "field" else {})
    assert scenario_of(draw(1, 0), "field").params == {"ROB_SGN_BL": 0.05}


def test_error_columns_prefer_the_true_errors() -> None:
    assert error_columns(("t", "z_e", "v_e")) == ("z_e", "v_e", "measured")
    assert error_columns(("t", "z_e", "v_e", "z_e_true", "v_e_true"))[2] == "true"


def test_tiny_campaign_end_to_end_for_both_presets(tmp_path) -> None:
    assert main(["run", "--n", "4", "--workers", "1", "--duration", "20",
                 "--out", str(tmp_path)]) == 0
    rows = read_table(tmp_path / "runs.csv")
    assert [(r["index"], r["preset"]) for r in rows] == [
        (i, p) for i in range(4) for p in PRESETS]
    assert all(r["finite"] for r in rows)
    # feasibility belongs to the scenario, not the preset
    for i in range(4):
        fs = {(r["feasible"], r["trim_max_deg"]) for r in rows if r["index"] == i}
        assert len(fs) == 1
    # same rows when flown one by one in this process
    assert rows[3] == fly_one((1, 1, rows[3]["preset"], 20.0))
    rep = (tmp_path / "report.md").read_text()
    for p in PRESETS:
        assert f"| {p} | 4 |" in rep
    assert "success among feasible" in rep and "## Feasibility" in rep
    assert "Check of the trim against the closed loop" in rep
    assert (tmp_path / "region.png").stat().st_size > 10_000
    assert (tmp_path / "trim.png").stat().st_size > 10_000
    # the worst feasible runs replayed alone in the Python engine give the same rows
    summ = json.loads((tmp_path / "summary.json").read_text())
    n_feas = sum(r["feasible"] for r in rows)
    assert summ["worst_replayed"] == min(10, n_feas) > 0
    assert summ["worst_replayed_same"] == summ["worst_replayed"]
    k = summ["worst_replayed"]
    assert f"{k} of {k} give the same row" in rep
    # the peak memory is stated: the main process holds the rows
    assert 20 < summ["peak_rss_parent_mib"] <= summ["peak_rss_bound_mib"] < 2048
    assert "peak memory" in rep


def test_runs_csv_streamed_row_by_row_is_write_tables(tmp_path) -> None:
    """TableWriter (the run's streamed runs.csv) writes write_table's bytes, and iter_study
    yields the rows one by one in (index, preset) order as run_study returns them."""
    stats: dict = {}
    it = iter_study(1, 2, ("field",), workers=1, duration=10.0, stats=stats)
    first = next(it)
    assert stats["batches"] >= 1 and first[0]["index"] == 0
    rows = [first[0]] + [r for r, _ in it]
    assert rows == run_study(1, 2, ("field",), workers=1, duration=10.0)
    write_table(rows, tmp_path / "a.csv")
    w = TableWriter(tmp_path / "b.csv")
    for r in rows:
        w.write(r)
    w.close()
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def _row(i: int, preset: str, feasible: bool, success: bool, reason: str = "") -> dict:
    d = draw(1, i)
    return {
        "index": i, "seed": 1, "preset": preset, "preset_values": "{}",
        "x0": d.x0, "z0": d.z0, "theta0": d.theta0, "disturbance": d.disturbance,
        "noise": d.noise, "lag_s": d.lag_s, "rate_dps": d.rate_dps,
        **{f"f_{c}": d.factors[c] for c in COEFFS},
        "feasible": feasible, "trim_lo_deg": 5.0, "trim_hi_deg": 20.0 if feasible else 40.0,
        "trim_max_deg": 20.0 if feasible else 40.0,
        "infeasible_why": "" if feasible else "trim fin 40.0 deg > 27.0 deg",
        "errors": "true", "success": success, "settle_s": 20.0 + i if success else None,
        "reason": reason, "iae_z_e": 1.0, "max_abs_z_e_last10s": 0.01, "max_w1_norm": 2.0,
        "finite": True,
    }


def test_report_splits_feasible_and_infeasible(tmp_path) -> None:
    rows = []
    for p in ("paper", "field"):
        rows += [_row(0, p, True, True), _row(1, p, True, p == "field",
                                              "" if p == "field" else "limit cycle |z_e| up to 0.31 m"),
                 _row(2, p, True, True), _row(3, p, False, False, "leaves the envelope: x"),
                 _row(4, p, False, p == "paper")]
    write_table(rows, tmp_path / "runs.csv")
    assert read_table(tmp_path / "runs.csv") == rows
    rep = write_report(rows, tmp_path, 1, 5, check=False).read_text()
    # raw 2/5 and 2 of 3 feasible for paper (one infeasible success); 3/5, 3/3 for field
    assert "| paper | 5 | 3/5 (60.0 %) | 2 | 2/3 (66.7 %) | 1 |" in rep
    assert "| field | 5 | 3/5 (60.0 %) | 2 | 3/3 (100.0 %) | 0 |" in rep
    assert "2 of 5 scenarios are infeasible" in rep
    fails = rep.split("## Failures among the feasible scenarios")[1].split("##")[0]
    assert "limit cycle \\|z_e\\| up to 0.31 m" in fails  # pipes escaped in the table
    assert "| 1 | paper |" in fails and "| 3 |" not in fails  # infeasible failures not listed
    assert "1 runs: limit cycle 1" in fails


def test_failure_reasons() -> None:
    t = np.arange(0.0, 60.0, 0.05)
    flat = np.zeros_like(t)
    z0 = 10.0 * np.exp(-t / 5.0)
    assert failure_reason(t, z0, flat, flat, flat + 20, False, None, 60.0) == "non-finite"
    assert "leaves the envelope: |z_e| up to 25" in failure_reason(
        t, 5 + t / 3, flat, flat, flat + 20, True, None, 60.0)
    assert "|theta| up to 120 deg" in failure_reason(
        t, z0, flat, math.radians(120) * np.sin(t), flat + 20, True, None, 60.0)
    assert failure_reason(t, z0, flat, flat, flat + 20, True, 57.0, 60.0).startswith(
        "settles after the window: in band from 57.0 s")
    slow = 20.0 * np.exp(-t / 30.0)
    assert failure_reason(t, slow, flat, flat, flat + 20, True, None, 60.0).startswith(
        "still approaching")
    cyc = 0.4 * np.sin(t)
    assert failure_reason(t, cyc, flat, flat, flat + 20, True, None, 60.0).startswith(
        "limit cycle |z_e| up to 0.40 m")
    assert failure_reason(t, flat + 0.5, flat, flat, flat + 20, True, None, 60.0).startswith(
        "steady offset")
    assert failure_reason(t, flat, 0.1 * np.sin(t), flat, flat + 20, True, None, 60.0).startswith(
        "|v_e| up to 5.7 deg")
    top = np.where(t > 3, 20.0, 0.0)
    assert failure_reason(t, cyc, flat, flat, top, True, None, 60.0).startswith(
        "broaches the surface at 0 s")


def test_replay_command_reproduces_the_row(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "sim_plant.studies.campaign", "replay", "--seed", "3",
                        "--index", "1", "--preset", "field", "--duration", "20",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    row = json.loads((tmp_path / "campaign_row.json").read_text())
    assert row == fly_one((3, 1, "field", 20.0))
    assert (tmp_path / "log.csv").exists()


def test_unknown_preset_is_refused(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--n", "1", "--presets", "paper,nope", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "unknown preset 'nope'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown preset"):
        run_study(1, 1, variants=("nope",))


def test_dask_local_cluster_gives_the_same_rows() -> None:
    pytest.importorskip("dask.distributed", reason="dask[distributed] not installed")
    rows = run_study(3, 2, variants=("paper",), workers=2, dask_local=True, duration=10.0)
    assert rows == run_study(3, 2, variants=("paper",), workers=1, duration=10.0)


def test_region_grid_and_report(tmp_path) -> None:
    from sim_plant.studies.campaign import region_study, write_region

    rows = region_study(2, 2, workers=2, duration=15.0)
    assert len(rows) == 4 and all(r["finite"] for r in rows)
    text = write_region(rows, tmp_path, 2, 2).read_text()
    assert "points converge within 60 s" in text and (tmp_path / "region_map.png").exists()
