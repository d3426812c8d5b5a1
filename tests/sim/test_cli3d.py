"""``auv-sim run --model 6dof``: the issue's interface (--model, --path, --current, --seabed with a
grid CSV, the scenario keys) and one clear line for every bad value."""

from __future__ import annotations

import json

import pytest

from autopilot.record3 import LOG3_COLUMNS
from sim_plant.cli import main
from sim_plant.models.seabed2d import example_grid, write_grid_csv

SHORT = ["--model", "6dof", "--path", "lawnmower:2,30,25,10"]


def test_a_6dof_run_over_a_grid_seabed_writes_the_3d_log(tmp_path, capsys) -> None:
    grid = tmp_path / "grid.csv"
    write_grid_csv(grid, *example_grid())
    out = tmp_path / "out"
    rc = main(["run", *SHORT, "--current", "0.1,90", "--seabed", str(grid), "--altitude", "5",
               "--duration", "20", "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "cross-track error RMS" in text and "max |roll|" in text and "collisions 0" in text
    assert (out / "log.csv").read_text().splitlines()[0] == ",".join(LOG3_COLUMNS)
    s = json.loads((out / "summary.json").read_text())
    for key in ("cross_track_error_rms_m", "cross_track_error_max_m", "max_abs_roll_deg",
                "altitude_error_rms_m", "min_altitude_m"):
        assert s[key] is not None, key
    assert s["collisions"] == 0 and s["min_altitude_m"] > 2.5


def test_the_scenario_file_takes_the_3d_keys(tmp_path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('model = "6dof"\npath = "lawnmower:2,30,25,10"\ncurrent = [0.1, 45.0]\n'
                 'duration = 10.0\n')
    assert main(["run", "--scenario", str(f), "--out", str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["model"] == "6dof" and s["steps"] == 2000


@pytest.mark.parametrize("args, why", [
    (["--model", "6dof", "--path", "lawnmower:4,100,30,20"], "twice the turn radius"),
    (["--model", "6dof", "--path", "zigzag:1"], "unknown kind"),
    (["--path", "lawnmower:2,30,25,10"], "needs model"),
    (["--model", "6dof", "--current", "0.2"], "SPEED_M_S,DIRECTION_DEG"),
    (["--model", "6dof", "--current", "9,0"], "outside [0, 5]"),
    (["--current", "0.2,90"], "needs model"),
    (["--model", "6dof", "--seabed", "nowhere.csv"], "seabed"),
    (["--model", "6dof", "--sensor-noise", "1"], "2-D only"),
])
def test_bad_3d_options_get_one_line_and_exit_2(tmp_path, capsys, args, why) -> None:
    rc = main(["run", *args, "--duration", "5", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and why in err and len(err.splitlines()) == 1, err


def test_a_grid_csv_with_a_missing_point_is_refused_in_one_line(tmp_path, capsys) -> None:
    grid = tmp_path / "g.csv"
    grid.write_text("x,y,depth\n0,0,20\n10,0,20\n0,10,20\n")
    rc = main(["run", *SHORT, "--seabed", str(grid), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "seabed" in err and len(err.splitlines()) == 1, err
