"""Hostile input files: one line and exit 2, never a traceback (issue #22 item 9).

Before: a scenario or vehicle TOML with deeply nested arrays raised RecursionError; a
near-singular vehicle (I_yy - M_qdot = 1e-7) flew until the plant raised OverflowError (packing a
1e39 state into float32); a seabed depth of 1e308 was flown. Now: the TOML readers turn any
exception of the parser into ScenarioError / VehicleError; the vehicle's heave-pitch mass matrix
must be well conditioned (autopilot.vehicle.MASS_MIN_SHARE); the plant stops on a state beyond
any physical one (PlantError, never OverflowError); seabed depths are bounded by the deepest
ocean (sim_plant.models.seabed.MAX_DEPTH_M). Two warnings (one line each, the run goes on): a range
latency that makes every reading STALE, an altitude set-point deeper than the water."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from autopilot.vehicle import DEFAULT_VEHICLE_FILE, VehicleError, load_vehicle
from sim_plant.cli import main as sim_main
from sim_plant.models.plant import Plant, PlantError, PlantState
from sim_plant.models.seabed import Seabed, SeabedError, load_seabed_csv
from sim_plant.processes import sil
from sim_plant.scenario import Scenario, ScenarioError

DATA = Path(__file__).resolve().parents[2] / "autopilot" / "data"


def _one_error(capsys, prog: str) -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


def _deep(tmp_path: Path, n: int = 100_000) -> Path:
    p = tmp_path / "deep.toml"
    p.write_text("x = " + "[" * n + "]" * n + "\n")
    return p


def test_deeply_nested_scenario_and_vehicle_files(tmp_path, capsys):
    p = _deep(tmp_path)
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        Scenario.load(p)
    with pytest.raises(VehicleError, match="not valid TOML"):
        load_vehicle(p)
    for argv, prog in ((["run", f"--scenario={p}", f"--out={tmp_path / 'a'}"], "auv-sim"),
                       (["run", f"--vehicle={p}", f"--out={tmp_path / 'b'}"], "auv-sim")):
        assert sim_main(argv) == 2
        _one_error(capsys, prog)
    assert sil.main([f"--scenario={p}", f"--out={tmp_path / 'c'}"]) == 2
    _one_error(capsys, "auv-sil")
    assert sil.main([f"--vehicle={p}", f"--out={tmp_path / 'd'}"]) == 2
    _one_error(capsys, "auv-sil")


def _vehicle(tmp_path: Path, **values: float) -> Path:
    text = (DATA / DEFAULT_VEHICLE_FILE).read_text()
    for key, v in values.items():
        text, n = re.subn(rf"^({key}\s*=\s*\{{\s*value\s*=\s*)[-0-9.e+]+", rf"\g<1>{v!r}",
                          text, flags=re.M)
        assert n == 1, key
    p = tmp_path / "veh.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("values, what", [
    ({"M_qdot": 3.45 - 1e-7}, "I_yy - M_qdot"),  # the issue's vehicle
    ({"Z_wdot": 30.48 - 1e-6}, "m - Z_wdot"),
    ({"x_G": 0.8325}, "determinant"),  # each term fine, the coupled matrix singular
])
def test_near_singular_vehicle_is_refused_before_flying(tmp_path, capsys, values, what):
    p = _vehicle(tmp_path, **values)
    with pytest.raises(VehicleError, match=re.escape(what)):
        load_vehicle(p)
    assert sil.main([f"--vehicle={p}", "--duration=1", f"--out={tmp_path / 'sil'}"]) == 2
    assert what in _one_error(capsys, "auv-sil")
    assert not (tmp_path / "sil" / "log.csv").exists()


def test_table_i_passes_the_mass_matrix_check():
    v = load_vehicle()
    assert v.I_yy - v.M_qdot > 0 and v.m - v.Z_wdot > 0


def test_plant_stops_on_a_diverged_state_not_overflow():
    plant = Plant(load_vehicle())
    s = PlantState(0.0, 10.0, 0.0, 1.25, 1e200, 1e200, 0.0)
    with pytest.raises(PlantError, match="diverged"):
        for k in range(10):
            s = plant.advance(k * 0.005, s, 0.0, 0.005)
    ok = plant.advance(0.0, PlantState(0.0, 10.0, 0.0, 1.25, 0.0, 0.0, 0.0), 0.1, 0.005)
    assert all(math.isfinite(v) for v in ok)


def test_seabed_depth_beyond_the_deepest_ocean(tmp_path, capsys):
    with pytest.raises(SeabedError, match="11000"):
        Seabed("deep", (0.0, 100.0), (1e308, 1e308))
    p = tmp_path / "deep.csv"
    p.write_text("x,depth\n0,25\n100,1e308\n")
    with pytest.raises(SeabedError, match="11000"):
        load_seabed_csv(p)
    assert sim_main(["run", f"--seabed={p}", "--altitude=5", "--duration=0.1",
                     f"--out={tmp_path / 'a'}"]) == 2
    _one_error(capsys, "auv-sim")
    assert sil.main([f"--seabed={p}", "--altitude=5", "--duration=0.1",
                     f"--out={tmp_path / 'b'}"]) == 2
    _one_error(capsys, "auv-sil")


def _warnings(err: str, prog: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith(f"{prog}: warning: ")]


def test_warning_for_a_range_latency_that_makes_every_reading_stale(tmp_path, capsys):
    assert sim_main(["run", "--seabed=flat", "--altitude=5", "--range-latency=0.5",
                     "--duration=0.2", f"--out={tmp_path / 'a'}"]) == 0
    w = _warnings(capsys.readouterr().err, "auv-sim")
    assert len(w) == 1 and "--range-latency" in w[0] and "SB_MAX_AGE_S" in w[0], w
    assert (tmp_path / "a" / "log.csv").exists()  # the run went on
    assert sim_main(["run", "--seabed=flat", "--altitude=5", "--range-latency=0.1",
                     "--duration=0.2", f"--out={tmp_path / 'b'}"]) == 0
    assert _warnings(capsys.readouterr().err, "auv-sim") == []


def test_warning_for_a_set_point_deeper_than_the_water(tmp_path, capsys):
    assert sim_main(["run", "--seabed=flat", "--altitude=30", "--initial=0,1,0",
                     "--duration=0.2", f"--out={tmp_path / 'a'}"]) == 0
    w = _warnings(capsys.readouterr().err, "auv-sim")
    assert len(w) == 1 and "deeper than the water" in w[0], w
    assert (tmp_path / "a" / "log.csv").exists()


def test_auv_sil_says_the_warnings_and_flies(tmp_path, capsys):
    out = tmp_path / "sil"
    assert sil.main(["--seabed=flat", "--altitude=5", "--range-latency=0.5", "--duration=0.2",
                     f"--out={out}", "--no-plots", "--quiet"]) == 0
    w = _warnings(capsys.readouterr().err, "auv-sil")
    assert len(w) == 1 and "STALE" in w[0], w
    assert (out / "log.csv").exists()
