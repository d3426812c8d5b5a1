"""Vehicle files (issue 10, item 4): physically impossible or malformed coefficients give one
line naming the field and exit status 2, never a run with a negative mass."""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import pytest

from autopilot.vehicle import VehicleError, load_vehicle

SRC = resources.files("autopilot").joinpath("data", "remus100.toml").read_text()


def _with(key: str, value: str) -> str:
    """The REMUS 100 file with ``key``'s value replaced (the first ``key = { value = ...``)."""
    new, n = re.subn(rf"(?m)^({re.escape(key)}\s*=\s*{{\s*value\s*=\s*)[^,]+", rf"\g<1>{value}",
                     SRC, count=1)
    assert n == 1, key
    return new


BAD = [
    ("m", "-30.48", "m"),
    ("m", "0.0", "m"),
    ("W", "-1.0", "W"),
    ("B", "0.0", "B"),
    ("I_yy", "-3.45", "I_yy"),
    ("u0", "0.0", "u0"),
    ("u0", "-1.25", "u0"),
    ("lambda_s", "-0.1", "lambda_s"),
    ("fin_max_deg", "0.0", "fin_max_deg"),
    ("fin_max_deg", "91.0", "fin_max_deg"),
    ("fin_max_deg", "-30.0", "fin_max_deg"),
    ("Z_wdot", "40.0", "Z_wdot"),  # m - Z_wdot = -9.5 kg
    ("M_qdot", "5.0", "M_qdot"),  # I_yy - M_qdot = -1.55 kg m^2
    ("M_uudelta", "6.15", "M_uudelta"),  # g_q > 0: the fin pitches the wrong way
    ("d_amp", "-0.1", "d_amp"),
    ("m", "nan", "m"),
    ("Z_ww", "inf", "Z_ww"),
    ("m", '"heavy"', "m"),
    ("m", "true", "m"),
]


@pytest.mark.parametrize("key, value, field", BAD)
def test_bad_coefficient_names_the_field(tmp_path: Path, key: str, value: str,
                                         field: str) -> None:
    f = tmp_path / "v.toml"
    f.write_text(_with(key, value))
    with pytest.raises(VehicleError) as e:
        load_vehicle(f)
    msg = str(e.value)
    assert re.search(rf"\b{re.escape(field)}\b", msg) and str(f) in msg and "\n" not in msg, msg


@pytest.mark.parametrize("text, what", [
    ("[coefficients]\nm = { value = 30.0 }\n", "missing"),
    (SRC + "\n[extra]\nfoo = { value = 1.0 }\n", "extra"),
    (SRC.replace("I_yy     =", "I_yyy    ="), "I_yy"),
    (SRC.replace('unit = "kg",          desc = "mass"', 'unit = "kg", vaule = 3'), "vaule"),
    (SRC.replace('name = "REMUS 100 (Yu et al., Table I)"', "name = 3"), "name"),
    ("not toml ===", "not valid TOML"),
])
def test_malformed_file_is_one_line(tmp_path: Path, text: str, what: str) -> None:
    f = tmp_path / "v.toml"
    f.write_text(text)
    with pytest.raises(VehicleError, match=re.escape(what)):
        load_vehicle(f)


def test_the_packaged_vehicle_and_legal_edges_load(tmp_path: Path) -> None:
    v = load_vehicle()
    assert v.m == 30.48 and v.name.startswith("REMUS 100")
    f = tmp_path / "v.toml"
    f.write_text(_with("fin_max_deg", "90.0").replace("value = 0.1,", "value = 0.0,", 1))
    e = load_vehicle(f)
    assert e.lambda_s == 0.0 and e.fin_max_rad == pytest.approx(1.5707963267948966)


@pytest.mark.parametrize("prog", ["auv-sil", "auv-sim"])
def test_the_commands_refuse_a_negative_mass(tmp_path: Path, prog: str, capsys) -> None:
    from sim_plant import cli
    from sim_plant.processes import sil

    f = tmp_path / "v.toml"
    f.write_text(_with("m", "-30.48"))
    out = tmp_path / "o"
    if prog == "auv-sil":
        rc = sil.main(["--duration=1", f"--vehicle={f}", "--no-plots", f"--out={out}"])
    else:
        rc = cli.main(["run", "--duration=1", f"--vehicle={f}", f"--out={out}"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: ") and "m = -30.48" in lines[0], err
    assert not (out / "log.csv").exists()
