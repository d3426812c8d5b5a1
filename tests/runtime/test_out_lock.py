"""The output lock has no holes (issue #22 item 8).

Before: ``auv-sil`` locked only its own ``--out`` folder (``DIR/.auv-sil.lock``), so
``--out D/autopilot`` inside a running run's folder was accepted and corrupted the first run
(1000 of 1600 rows), and ``--out ""`` wrote into the current folder, the source package
included. Now ``--out`` equal to, inside or containing a folder a running run holds, an empty
``--out``, the repository itself and its package folders are refused: one line
``auv-sil: error: ...``, exit 2, nothing written. auv-autopilot and auv-sim share the source-tree
check (autopilot.runtime.recorder.check_not_source)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from autopilot.runtime.main import main as autopilot_main
from autopilot.runtime.recorder import check_not_source, check_output_dir
from sim_plant.cli import main as sim_main
from sim_plant.processes import sil

REPO = Path(__file__).resolve().parents[2]


def _one_error_line(err: str, prog: str = "auv-sil") -> str:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


def test_out_inside_equal_or_containing_a_running_run_is_refused(tmp_path, capsys):
    run = tmp_path / "runs" / "first"
    fd = sil.lock_out(run)  # the first run holds its folder for its whole life
    (run / "log.csv").write_text("the first run's rows\n")
    try:
        for out in (run / "autopilot", run / "a" / "b", run, tmp_path / "runs", tmp_path):
            assert sil.main(["--duration=0.1", f"--out={out}", "--no-plots"]) == 2, out
            line = _one_error_line(capsys.readouterr().err)
            assert "in use by auv-sil pid" in line, line
        assert not (run / "autopilot").exists() and not (run / "a").exists()
        assert (run / "log.csv").read_text() == "the first run's rows\n"  # untouched
    finally:
        os.close(fd)
    fd = sil.lock_out(run / "autopilot")  # the run is over: the folder is free again
    os.close(fd)


def test_empty_out_is_refused_and_nothing_is_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert sil.main(["--duration=0.1", "--out=", "--no-plots"]) == 2
    assert "--out" in _one_error_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("rel", [".", "autopilot", "autopilot/runtime", "sim_plant",
                                 "sim_plant/processes/harness", ".git"])
def test_the_source_tree_is_refused(rel, monkeypatch, capsys):
    monkeypatch.chdir(REPO)
    before = sorted(p.name for p in (REPO / rel).iterdir()) if (REPO / rel).is_dir() else None
    with pytest.raises(ValueError, match="source"):
        check_not_source(rel, "--out", extra=(REPO / "sim_plant",))
    assert sil.main(["--duration=0.1", f"--out={rel}", "--no-plots"]) == 2
    _one_error_line(capsys.readouterr().err)
    after = sorted(p.name for p in (REPO / rel).iterdir()) if (REPO / rel).is_dir() else None
    assert after == before and not (REPO / rel / sil.LOCK_NAME).exists()


def test_autopilot_and_sim_share_the_source_check(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(REPO)
    with pytest.raises(ValueError):
        check_output_dir("", "--out")
    with pytest.raises(ValueError):
        check_output_dir("autopilot", "--out")
    assert autopilot_main(["--out=autopilot/runtime", "--duration=0.1"]) == 2
    _one_error_line(capsys.readouterr().err, "auv-autopilot")
    assert sim_main(["run", "--duration=0.1", "--out=sim_plant"]) == 2
    _one_error_line(capsys.readouterr().err, "auv-sim")
    assert not (REPO / "sim_plant" / "log.csv").exists()
    check_not_source(tmp_path / "fine", "--out")  # anywhere else is fine
