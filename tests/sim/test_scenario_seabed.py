"""The seabed, altitude and range sensor options and scenario keys: every bad value is one line
naming it and exit status 2 (auv-sim run, auv-sil, auv-plant, auv-autopilot), the [ranges]
table round-trips through TOML, and the options make the same run as the file."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from sim_plant.scenario import Scenario, ScenarioError

PY = sys.executable


def _one_line(err: str, prog: str, *words: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), err
    for w in words:
        assert w in lines[0], err
    assert "Traceback" not in err


def _bad_csv(tmp_path: Path) -> Path:
    f = tmp_path / "bad.csv"
    f.write_text("x,depth\n0,20\n1,deep\n0,21\n")
    return f


#: (options, words the one line names); every command that simulates refuses them
BAD_OPTIONS = [
    (["--seabed=paper", "--altitude=0.5"], ["altitude", "[1, 50]"]),
    (["--seabed=paper", "--altitude=nan"], ["altitude"]),
    (["--seabed=paper", "--altitude=60"], ["altitude"]),
    (["--seabed=paper", "--range-noise=-0.1"], ["ranges.noise", "--range-noise"]),
    (["--seabed=paper", "--range-noise=inf"], ["--range-noise"]),
    (["--seabed=paper", "--range-outliers=-1"], ["--range-outliers"]),
    (["--seabed=paper", "--range-outlier-sd=-2"], ["--range-outlier-sd"]),
    (["--seabed=paper", "--range-outlier-mean=nan"], ["--range-outlier-mean"]),
    (["--seabed=paper", "--range-dropout=1.5"], ["--range-dropout", "[0, 1]"]),
    (["--seabed=paper", "--range-latency=-0.1"], ["--range-latency"]),
    (["--seabed=paper", "--range-rate-alt=500"], ["--range-rate-alt", "control rate"]),
    (["--seabed=paper", "--range-rate-dvl=0"], ["--range-rate-dvl"]),
    (["--seabed=paper", "--range-seed=-1"], ["--range-seed"]),
    (["--seabed=paper", "--range-lost=5,1"], ["--range-lost"]),
    (["--seabed=paper", "--range-lost=x"], ["--range-lost"]),
    (["--seabed=paper", "--range-model=sonar"], ["--range-model", "ardusub"]),
    (["--seabed=papr"], ["papr", "neither"]),
    (["--seabed=slope50"], ["slope50", "(0, 45]"]),
    (["--seabed=paper", "--seabed-seed=-3"], ["seabed_seed"]),
    (["--altitude=5"], ["--altitude needs --seabed"]),
    (["--param=SB_ENABLE=1"], ["SB_ENABLE = 1 needs --seabed"]),
    (["--range-noise=0.1"], ["need --seabed"]),
    (["--seabed=paper", "--altitude=5", "--param=SB_ENABLE=0"], ["altitude", "SB_ENABLE"]),
    (["--seabed=paper", "--altitude=5", "--param=SB_ALT_M=4"], ["altitude", "SB_ALT_M"]),
    (["--seabed=paper", "--initial=0,26,0"], ["initial state", "seabed"]),
]


@pytest.mark.parametrize("opts, words", BAD_OPTIONS)
def test_auv_sim_and_auv_sil_refuse_bad_options(tmp_path: Path, opts, words, capsys) -> None:
    from sim_plant import cli
    from sim_plant.processes import sil

    rc = cli.main(["run", "--duration=1", *opts, f"--out={tmp_path / 'sim'}"])
    _one_line(capsys.readouterr().err, "auv-sim", *words)
    assert rc == 2 and not (tmp_path / "sim").exists()
    rc = sil.main(["--duration=1", "--no-plots", "--quiet", *opts, f"--out={tmp_path / 'sil'}"])
    _one_line(capsys.readouterr().err, "auv-sil", *words)
    assert rc == 2 and not (tmp_path / "sil" / "scenario.toml").exists()


def test_a_seabed_file_that_does_not_parse_is_one_line(tmp_path: Path, capsys) -> None:
    from sim_plant import cli

    f = _bad_csv(tmp_path)
    rc = cli.main(["run", "--duration=1", f"--seabed={f}", f"--out={tmp_path / 'o'}"])
    _one_line(capsys.readouterr().err, "auv-sim", str(f), ":3:", "and 1 more")
    assert rc == 2
    rc = cli.main(["run", "--duration=1", f"--seabed={tmp_path / 'none.csv'}",
                   f"--out={tmp_path / 'o'}"])
    _one_line(capsys.readouterr().err, "auv-sim", "none.csv")
    assert rc == 2


@pytest.mark.parametrize("prog, argv", [
    ("auv-plant", ["-m", "sim_plant.processes.plant_node", "--autopilot=127.0.0.1:9", "--timeout=1"]),
    ("auv-autopilot", ["-m", "autopilot.runtime.main", "--plant-port=0", "--gcs-port=0"]),
])
@pytest.mark.parametrize("opts, words", [
    (["--seabed=paper", "--altitude=0.5"], ["altitude"]),
    (["--seabed=paper", "--range-dropout=2"], ["--range-dropout"]),
    (["--seabed=paper", "--range-lost=3"], ["--range-lost"]),
])
def test_the_children_refuse_bad_options(tmp_path: Path, prog, argv, opts, words) -> None:
    r = subprocess.run([PY, *argv, "--duration=1", *opts, f"--out={tmp_path / 'o'}"],
                       capture_output=True, text=True, timeout=60)
    _one_line(r.stderr, prog, *words)
    assert r.returncode == 2


def test_auv_plant_needs_a_seabed_for_bottom_following_and_parses_the_file(tmp_path) -> None:
    base = [PY, "-m", "sim_plant.processes.plant_node", "--autopilot=127.0.0.1:9", "--timeout=1",
            "--duration=1", f"--out={tmp_path / 'o'}"]
    r = subprocess.run([*base, "--altitude=5"], capture_output=True, text=True, timeout=60)
    _one_line(r.stderr, "auv-plant", "--altitude needs --seabed")
    assert r.returncode == 2
    r = subprocess.run([*base, f"--seabed={_bad_csv(tmp_path)}"], capture_output=True,
                       text=True, timeout=60)
    _one_line(r.stderr, "auv-plant", "bad.csv:3:")
    assert r.returncode == 2


def test_auv_autopilot_takes_an_altitude_without_a_seabed() -> None:
    """The real vehicle has a real seabed: bottom following needs no simulated one."""
    from autopilot.runtime.main import build_parser, config_from_args

    rc = config_from_args(build_parser().parse_args(["--altitude=7.5", "--plant-port=0",
                                                     "--gcs-port=0"]))
    assert rc.params["SB_ENABLE"] == 1 and rc.params["SB_ALT_M"] == 7.5
    assert rc.scenario_info["altitude_m"] == 7.5
    rc = config_from_args(build_parser().parse_args(["--plant-port=0", "--gcs-port=0"]))
    assert "SB_ENABLE" not in rc.params and "altitude_m" not in rc.scenario_info


#: (file text, what the one line must name)
BAD_FILES = [
    ("seabed = 3", "seabed"),
    ('seabed = ""', "seabed"),
    ("seabed_seed = -1", "seabed_seed"),
    ("seabed_seed = 1.5", "seabed_seed"),
    ('altitude = "5"', "altitude"),
    ("altitude = true", "altitude"),
    ("altitude = 0.2", "altitude"),
    ("ranges = 3", "ranges"),
    ("[ranges]\nnois = 0.1", "ranges.nois"),
    ('[ranges]\nnoise = "x"', "ranges.noise"),
    ("[ranges]\nnoise = true", "ranges.noise"),
    ("[ranges]\ndropout = -0.5", "ranges.dropout"),
    ("[ranges]\nlost = [1, 2]", "ranges.lost"),
    ("[ranges]\nlost = [[2, 1]]", "ranges.lost"),
    ("[ranges]\nlost = [[1, 2, 3]]", "ranges.lost"),
    ("[ranges]\nseed = 2.5", "ranges.seed"),
    ("[ranges]\nmodel = 1", "ranges.model"),
    ('[ranges]\nmodel = "sonar"', "ranges.model"),
    ("[ranges]\nrate_dvl = 1000", "ranges.rate_dvl"),
    ("altitude = 5\n[params]\nSB_ENABLE = 0", "SB_ENABLE"),
]


@pytest.mark.parametrize("text, key", BAD_FILES)
def test_bad_scenario_keys_name_the_key(tmp_path: Path, text: str, key: str, capsys) -> None:
    from sim_plant import cli

    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\nseabed = "paper"\n' + text + "\n"
                 if not text.startswith("seabed") else "duration = 1.0\n" + text + "\n")
    with pytest.raises(ScenarioError) as e:
        Scenario.load(f)
    msg = str(e.value)
    assert key in msg and "\n" not in msg and str(f) in msg, msg
    rc = cli.main(["run", f"--scenario={f}", f"--out={tmp_path / 'sim'}"])
    _one_line(capsys.readouterr().err, "auv-sim", key)
    assert rc == 2


def test_the_ranges_table_round_trips_and_equals_the_options(tmp_path: Path) -> None:
    from sim_plant import cli
    from sim_plant.models.rangers import ARDUSUB_OUTLIERS

    csv = tmp_path / "bottom.csv"
    csv.write_text("x,depth\n0,25\n100,20\n")
    f = tmp_path / "s.toml"
    f.write_text('duration = 2.0\nseabed = "bottom.csv"\naltitude = 4\nseabed_seed = 3\n'
                 '[ranges]\nmodel = "ardusub"\nnoise = 0.2\ndropout = 0.1\nlatency = 0.05\n'
                 "rate_alt = 20\nrate_dvl = 10\nseed = 4\nlost = [[1, 1.5], [3, 4]]\n"
                 "outlier_mean = 3\n")
    sc = Scenario.load(f)
    assert sc.seabed == str(csv.resolve())  # relative to the scenario file
    assert sc.altitude_m == 4.0 and sc.seabed_seed == 3
    assert sc.core_params()["SB_ENABLE"] == 1 and sc.core_params()["SB_ALT_M"] == 4.0
    assert sc.ranges["lost"] == [[1.0, 1.5], [3.0, 4.0]] and sc.ranges["seed"] == 4
    again = Scenario.load(sc.save(tmp_path / "again.toml"))
    assert again == sc and Scenario.from_dict(sc.to_dict()) == sc
    # the command line's options make the same scenario
    a = cli.build_parser().parse_args([
        "run", "--out=x", "--duration=2", f"--seabed={csv}", "--altitude=4", "--seabed-seed=3",
        "--range-model=ardusub", "--range-noise=0.2", "--range-dropout=0.1",
        "--range-latency=0.05", "--range-rate-alt=20", "--range-rate-dvl=10", "--range-seed=4",
        "--range-lost=1,1.5", "--range-lost=3,4", "--range-outlier-mean=3"])
    from sim_plant import scenario

    assert scenario.scenario_from_args(a) == sc
    # options given explicitly win over the file
    a = cli.build_parser().parse_args(["run", "--out=x", f"--scenario={f}", "--range-noise=0.3"])
    assert scenario.scenario_from_args(a).ranges["noise"] == 0.3
    # the model: the preset, the keys on top
    spec = cli.spec_from_scenario(sc)
    m = spec.rangers
    assert dataclasses.replace(ARDUSUB_OUTLIERS, noise_sd_m=0.2, dropout_p=0.1, latency_s=0.05,
                               rate_hz_alt=20.0, rate_hz_dvl=10.0, seed=4,
                               lost=((1.0, 1.5), (3.0, 4.0)), outlier_mean_m=3.0) == m
    assert spec.seabed.depth(50.0) == 22.5 and spec.params["SB_ENABLE"] == 1


def test_without_a_seabed_the_scenario_file_is_unchanged(tmp_path: Path) -> None:
    """No new key is written for a scenario without a seabed (auv-sil's scenario.toml)."""
    text = Scenario().to_toml()
    for key in ("seabed", "altitude", "ranges"):
        assert key not in text
    sc = Scenario(seabed="rough", seabed_seed=2, ranges={"model": "altimeter"})
    assert "seabed_seed = 2" in sc.to_toml() and Scenario.load(sc.save(tmp_path / "r.toml")) == sc
    from sim_plant.cli import spec_from_scenario

    spec = spec_from_scenario(sc)
    assert spec.seabed.name == "rough(seed=2)" and spec.rangers.noise_sd_m == 0.1
    assert spec.params.get("SB_ENABLE", 0) == 0  # a seabed alone: the known path
