"""Bad scenario files (issue 10, item 3): every wrong type, unknown key (top level and in the
``[params]``, ``[faults]`` and ``kill`` tables) or out-of-bounds value gives one line naming the
key and exit status 2 from every command that reads a scenario (auv-sil, auv-sim run,
auv-plant, auv-autopilot), never a traceback and never a silently accepted file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sim_plant.scenario import Scenario, ScenarioError

PY = sys.executable

#: (file text, what the one line must name)
BAD = [
    ('duration = "long"', "duration"),
    ("initial = 5", "initial"),
    ('initial = ["1", 2, 3]', "initial"),
    ("initial = [1, 2, 3, 4]", "initial"),
    ("durration = 99", "durration"),
    ('fin_limit = "no"', "fin_limit"),
    ("servo = 1", "servo"),
    ("disturbance = true", "disturbance"),
    ('fin_rate_limit = "fast"', "fin_rate_limit"),
    ("fin_rate_limit = nan", "fin_rate_limit"),
    ("sensor_noise = [1]", "sensor_noise"),
    ("sensor_seed = -1", "sensor_seed"),
    ("sensor_seed = 1.5", "sensor_seed"),
    ('sensor_noise_model = "pink"', "sensor_noise_model"),
    ("sensor_noise_model = 1", "sensor_noise_model"),
    ('rate = "x"', "rate"),
    ("vehicle = 3", "vehicle"),
    ("controller = 3", "controller"),
    ("params = 3", "params"),
    ("faults = 3", "faults"),
    ("[extra]\nx = 1", "extra"),
    ('[params]\nGUID_K1 = "2"', "GUID_K1"),
    ("[params]\nGUID_K1 = true", "GUID_K1"),
    ("[params]\nGUID_KK = 1", "GUID_KK"),
    ("[params.GUID_K1]\nvalue = 2", "GUID_K1"),
    ("[faults]\nudp_dorp = 0.1", "faults.udp_dorp"),
    ("[faults]\nudp_window = [1]", "faults.udp_window"),
    ("[faults]\nservo_fault = 3", "faults.servo_fault"),
    ("[faults]\nkill = 5", "faults.kill"),
    ('[faults]\nkill = [{process = "plant", at = 5.0}]', "faults.kill[0].at"),
    ('[faults]\nkill = [{process = "plant", at_s = "soon"}]', "faults.kill[0].at_s"),
    ("duration = 1e-9", "duration"),
    ("duration = -1.0", "duration"),
    ("duration = nan", "duration"),
    ("duration = inf", "duration"),
    ("duration = 1e300", "duration"),
]


def _file(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "s.toml"
    # a short run: a file wrongly accepted by a command flies 1 s, not 60
    f.write_text(("" if text.startswith("duration") else "duration = 1.0\n") + text + "\n")
    return f


def _one_line(err: str, prog: str, key: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), err
    assert key in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("text, key", BAD)
def test_scenario_load_names_the_key(tmp_path: Path, text: str, key: str) -> None:
    with pytest.raises(ScenarioError) as e:
        Scenario.load(_file(tmp_path, text))
    msg = str(e.value)
    assert key in msg and "\n" not in msg, msg
    assert str(tmp_path / "s.toml") in msg  # and the file


@pytest.mark.parametrize("text, key", BAD)
def test_auv_sil_and_auv_sim_refuse_the_file(tmp_path: Path, text: str, key: str, capsys) -> None:
    from sim_plant import cli
    from sim_plant.processes import sil

    f = _file(tmp_path, text)
    rc = sil.main([f"--scenario={f}", "--no-plots", "--quiet", f"--out={tmp_path / 'sil'}"])
    _one_line(capsys.readouterr().err, "auv-sil", key)
    assert rc == 2
    assert not (tmp_path / "sil" / "scenario.toml").exists()  # refused before anything ran
    rc = cli.main(["run", f"--scenario={f}", f"--out={tmp_path / 'sim'}"])
    _one_line(capsys.readouterr().err, "auv-sim", key)
    assert rc == 2
    assert not (tmp_path / "sim").exists()


@pytest.mark.parametrize("text, key", [
    ('duration = "long"', "duration"), ("initial = 5", "initial"),
    ("durration = 99", "durration"), ('fin_limit = "no"', "fin_limit"),
    ('[params]\nGUID_K1 = "2"', "GUID_K1"), ("[faults]\nudp_dorp = 0.1", "faults.udp_dorp"),
    ('[faults]\nkill = [{process = "plant", at = 5.0}]', "faults.kill[0].at"),
])
@pytest.mark.parametrize("prog, argv", [
    ("auv-plant", ["-m", "sim_plant.processes.plant_node", "--autopilot=127.0.0.1:9", "--timeout=1"]),
    ("auv-autopilot", ["-m", "autopilot.runtime.main", "--plant-port=0", "--gcs-port=0"]),
])
def test_the_children_refuse_the_file(tmp_path: Path, text: str, key: str, prog: str,
                                      argv: list[str]) -> None:
    f = _file(tmp_path, text)
    r = subprocess.run([PY, *argv, f"--scenario={f}", f"--out={tmp_path / 'o'}"],
                       capture_output=True, text=True, timeout=30)
    _one_line(r.stderr, prog, key)
    assert r.returncode == 2


def test_good_files_still_load(tmp_path: Path) -> None:
    """The checks refuse only what is wrong: every [faults] kind, ints for floats, duration 0
    (the autopilot's "until the plant stops") and exactly one control period."""
    f = tmp_path / "ok.toml"
    f.write_text('controller = "unsaturated"\ninitial = [-4, 15, 0]\nduration = 0.005\n'
                 "disturbance = 0\nfin_rate_limit = inf\nsensor_seed = 3\nrate = 200\n"
                 "[params]\nGUID_K1 = 2\n"
                 "[faults]\nseed = 2.0\nudp_drop = 0.1\nudp_window = [1, 2.5]\n"
                 'sensor_freeze = 3.0\nservo_fault = "stuck@14"\nservo_report_faults = true\n'
                 'kill = [{process = "plant", at_s = 5, restart_after_s = 1.0}]\n')
    sc = Scenario.load(f)
    assert sc.duration_s == 0.005 and sc.initial == (-4.0, 15.0, 0.0)
    assert sc.params["GUID_K1"] == 2.0 and sc.faults["udp_window"] == [1, 2.5]
    assert Scenario.load(sc.save(tmp_path / "again.toml")) == sc
    assert Scenario(duration_s=0.0).duration_s == 0.0
    with pytest.raises(ScenarioError, match="one control period"):
        Scenario(duration_s=0.004)  # 200 Hz: h = 5 ms
    assert Scenario(duration_s=0.02, params={"CTRL_RATE_HZ": 50}).duration_s == 0.02


def test_fault_keys_are_the_harness_keys() -> None:
    from sim_plant.processes.harness.fault_table import FAULT_KEYS
    from sim_plant.scenario import FAULT_TYPES

    assert set(FAULT_TYPES) == set(FAULT_KEYS)


def test_preset_key_selects_the_table_preset_and_params_go_on_top(tmp_path) -> None:
    from autopilot.params import Params, preset_values
    from sim_plant.scenario import Scenario, ScenarioError

    sc = Scenario()
    assert sc.preset == "field" and Params(sc.core_params()) == Params({"CTRL_TYPE": 2})
    f = tmp_path / "s.toml"
    f.write_text('preset = "paper"\n[params]\nGUID_K1 = 2.0\n')
    sc = Scenario.load(f)
    p = Params(sc.core_params())
    assert p == Params({**preset_values("paper"), "GUID_K1": 2.0, "CTRL_TYPE": 2})
    assert p.ctrl_k3 == 12.5 and p.rob_aw == 0
    assert Scenario.from_dict(sc.to_dict()) == sc  # written back with its preset
    for bad in ('preset = "fast"\n', "preset = 3\n"):
        f.write_text(bad)
        with pytest.raises(ScenarioError, match="preset"):
            Scenario.load(f)


def test_preset_option_on_the_command_line(tmp_path) -> None:
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "sim_plant.cli", "run", "--preset", "nope",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown preset 'nope'" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
