"""auv-sim paper: every Section IV claim is evaluated, every figure is written."""

from __future__ import annotations

import re

import pytest

from sim_plant.paper import reproduce


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return out, reproduce(out).read_text()


def test_report_checks_every_claim(paper) -> None:
    out, text = paper
    claims = [ln for ln in text.splitlines() if ln.startswith("| ") and ("| met |" in ln or "| **not met** |" in ln)]
    names = " ".join(claims)
    for key in ("stays within +-30 deg", "converges from all four states",
                "unsaturated command leaves +-30 deg in the first 10 s",
                "backstepping command shakes", "delta lags delta_c", "14.8 s"):
        assert key in names, key
    # the hard guarantees of the saturated law hold here
    assert re.search(r"stays within \+-30 deg[^|]*\| met \|", text)
    assert re.search(r"converges from all four states[^|]*\| met \|", text)
    assert re.search(r"delta lags delta_c[^|]*\| met \|", text)
    assert "## Where this differs from the paper" in text


def test_figures_and_run_logs_exist(paper) -> None:
    out, text = paper
    for n in (6, 7, 8, 9, 10, 11, 12):
        figs = list(out.glob(f"fig{n:02d}_*.png"))
        assert figs, n
        assert all(f.stat().st_size > 10_000 for f in figs)
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert len(runs) == 14 and all((out / "runs" / r / "log.csv").exists() for r in runs)
