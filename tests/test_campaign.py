"""auv-campaign: deterministic draws, replay of one run alone, local and Dask executors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sim_plant.campaign import draw, fly_one, run_study, write_report, write_table


def test_draws_are_deterministic_and_independent_of_other_indices() -> None:
    assert draw(7, 3) == draw(7, 3)
    assert draw(7, 3) != draw(7, 4) and draw(7, 3) != draw(8, 3)
    d = draw(1, 0)
    assert -30 <= d.x0 <= 30 and 1 <= d.z0 <= 50 and -1.2 <= d.theta0 <= 1.2
    assert all(0.7 <= f <= 1.3 for f in d.factors.values())


def test_study_rows_and_report(tmp_path) -> None:
    rows = run_study(3, 3, workers=2, duration=20.0)
    assert [(r["index"], r["variant"]) for r in rows] == [
        (i, v) for i in range(3) for v in ("paper", "bounded")
    ]
    assert all(r["finite"] for r in rows)
    # same rows when flown one by one in this process
    assert rows[2] == fly_one((3, 1, "paper", 20.0))
    write_table(rows, tmp_path / "runs.csv")
    rep = write_report(rows, tmp_path, 3, 3).read_text()
    assert "| paper | 3 |" in rep and "Where it stops converging" in rep
    assert (tmp_path / "region.png").stat().st_size > 10_000


def test_replay_command_reproduces_the_row(tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "sim_plant.campaign", "replay", "--seed", "3",
                        "--index", "1", "--variant", "bounded", "--duration", "20",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    row = json.loads((tmp_path / "campaign_row.json").read_text())
    assert row == fly_one((3, 1, "bounded", 20.0))
    assert (tmp_path / "log.csv").exists()


def test_dask_local_cluster_gives_the_same_rows() -> None:
    pytest.importorskip("dask.distributed", reason="dask[distributed] not installed")
    rows = run_study(3, 2, variants=("paper",), workers=2, dask_local=True, duration=10.0)
    assert rows == run_study(3, 2, variants=("paper",), workers=1, duration=10.0)


def test_region_grid_and_report(tmp_path) -> None:
    from sim_plant.campaign import region_study, write_region

    rows = region_study(2, 2, workers=2, duration=15.0)
    assert len(rows) == 4 and all(r["finite"] for r in rows)
    text = write_region(rows, tmp_path, 2, 2).read_text()
    assert "points converge within 60 s" in text and (tmp_path / "region_map.png").exists()
