"""auv-sim paper: every Section IV claim is evaluated, every figure is written."""

from __future__ import annotations

import re

import pytest

from sim_plant.studies.paper import reproduce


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
    assert len(runs) == 18 and all((out / "runs" / r / "log.csv").exists() for r in runs)


def test_report_numbers_come_from_the_logs(paper) -> None:
    """Issue 11: the text's figures are computed from this run's logs, and the minimum-time
    bound is a row of the report beside the three laws."""
    out, text = paper
    assert "## The physical limit" in text
    assert re.search(r"\| 1 \| 15\.5\d \| 18\.85 \|", text), "bound and paper law, state 1"
    assert "A(0) = -94.1 rad/s" in text and "q_d(0) = -7.50 rad/s" in text
    m = re.search(r"reaches (\S+) deg with the mechanical limit and (\S+) deg with the ideal", text)
    assert m and float(m.group(1)) > 1e4 and float(m.group(2)) > 1e4
    m = re.search(r"at a cost of ([+-]\d+\.\d+) to ([+-]\d+\.\d+) s of settle time", text)
    assert m and 0.0 < float(m.group(1)) <= float(m.group(2)) < 2.0
    assert "thousands" not in text and "about 0.3 s" not in text
