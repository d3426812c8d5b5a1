"""tools/gen_c_params.py: the committed C headers are generated from params.toml (and the default
vehicle from remus100.toml) and from shared.toml, and hold the values Python uses."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GEN = ROOT / "tools" / "gen_c_params.py"
HEADER = ROOT / "firmware_c" / "include" / "auv_params_gen.h"


def test_committed_header_is_up_to_date():
    r = subprocess.run([sys.executable, str(GEN), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_check_fails_when_table_and_header_differ(tmp_path):
    toml = (ROOT / "autopilot" / "data" / "params.toml").read_text()
    changed = toml.replace("default = 13.5", "default = 13.75", 1)
    assert changed != toml
    p = tmp_path / "params.toml"
    p.write_text(changed)
    r = subprocess.run([sys.executable, str(GEN), "--check", "--params", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "out of date" in r.stderr
    # and a stale header is detected against the real table
    h = tmp_path / "auv_params_gen.h"
    h.write_text(HEADER.read_text().replace("AUV_R(13.5)", "AUV_R(13.75)"))
    r = subprocess.run([sys.executable, str(GEN), "--check", "--header", str(h)],
                       capture_output=True, text=True)
    assert r.returncode == 1


def test_header_lists_every_parameter():
    from autopilot.params import PARAM_TABLE

    text = HEADER.read_text()
    for i, name in enumerate(PARAM_TABLE):
        assert f"AUV_P_{name} = {i}," in text
        assert f"X({name}, " in text


# ---- the shared table (autopilot/data/shared.toml -> auv_shared_gen.h) ----------------------
SHARED_TOML = ROOT / "autopilot" / "data" / "shared.toml"
SHARED_HEADER = ROOT / "firmware_c" / "include" / "auv_shared_gen.h"


def _c_defines(text: str) -> dict[str, str]:
    """#define NAME VALUE and enum NAME = VALUE of a header."""
    out = {m[1]: m[2] for m in re.finditer(r"^#define (\w+) +(\S+)", text, re.M)}
    out |= {m[1]: m[2] for m in re.finditer(r"^    (\w+) = (\d+),? /\*\*<", text, re.M)}
    return out


def test_check_fails_when_shared_table_and_header_differ(tmp_path):
    toml = SHARED_TOML.read_text()
    changed = toml.replace("[error.CAN_BAD_CRC]\ncode = 16", "[error.CAN_BAD_CRC]\ncode = 20", 1)
    assert changed != toml
    p = tmp_path / "shared.toml"
    p.write_text(changed)
    r = subprocess.run([sys.executable, str(GEN), "--check", "--shared", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "auv_shared_gen.h is out of date" in r.stderr
    # the vehicle field order is in both headers: moving a field makes both stale
    moved = toml.replace('W = { unit = "N", from = "coefficients.W", desc = "weight" }\n', "", 1)
    moved = moved.replace("[vehicle]\n", '[vehicle]\nW = { unit = "N", from = "coefficients.W", '
                          'desc = "weight" }\n', 1)
    assert moved != toml
    p.write_text(moved)
    r = subprocess.run([sys.executable, str(GEN), "--check", "--shared", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert "auv_params_gen.h is out of date" in r.stderr
    assert "auv_shared_gen.h is out of date" in r.stderr
    # a stale committed header against the real table
    h = tmp_path / "auv_shared_gen.h"
    h.write_text(SHARED_HEADER.read_text().replace("#define AUV_MAX_RULES 256",
                                                   "#define AUV_MAX_RULES 255"))
    r = subprocess.run([sys.executable, str(GEN), "--check", "--shared-header", str(h)],
                       capture_output=True, text=True)
    assert r.returncode == 1


def test_shared_header_has_the_python_values():
    """The generated C constants are the ones Python uses, read back from the header."""
    from autopilot import ccore, core, params
    from autopilot.fuzzy import CLIP_SIGMAS
    from autopilot.path import PATH_EPS, SinusoidPath
    from autopilot.runtime import servo_codec
    from autopilot.vehicle import Vehicle

    d = _c_defines(SHARED_HEADER.read_text())
    assert int(d["AUV_STATUS_OK"]) == core.STATUS_OK == 0
    assert int(d["AUV_STATUS_REJECTED_INPUT"]) == core.STATUS_REJECTED_INPUT
    assert int(d["AUV_STATUS_NONFINITE_UPDATE"]) == core.STATUS_NONFINITE_UPDATE
    for code, msg in ccore.ERRORS.items():
        if code:
            name = next(n for n, c in ccore.ERROR_CODES.items() if c == code)
            assert int(d[f"AUV_E_{name}"]) == code, (name, msg)
    for reason, code in servo_codec.REASON_CODES.items():
        assert code in ccore.ERRORS and code > 0, reason
    assert set(servo_codec.REJECT_REASONS) == set(servo_codec.REASON_CODES)
    assert int(d["AUV_MAX_RULES"]) == int(d["AUV_MAX_RULES_TABLE"]) == params.MAX_RULES
    assert params.MAX_RULES == ccore.AUV_MAX_RULES == 256
    assert int(d["AUV_N_FUZZY_INPUTS"]) == params.N_FUZZY_INPUTS == ccore.N_FUZZY_INPUTS
    assert int(d["AUV_HIST_LEN"]) == ccore.HIST_LEN
    assert int(d["AUV_N_W"]) == ccore.N_W == 3
    assert d["AUV_CLIP_SIGMAS"] == f"AUV_R({CLIP_SIGMAS!r})"
    assert d["AUV_PATH_EPS"] == f"AUV_R({PATH_EPS!r})"
    p = SinusoidPath()
    for k in ("a", "z0", "b", "omega"):
        assert d[f"AUV_PATH_SINUSOID_{k.upper()}"] == f"AUV_R({getattr(p, k)!r})"
    order = re.findall(r"^    X\((\w+)\) /\*", SHARED_HEADER.read_text(), re.M)
    assert tuple(order) == tuple(f.name for f in dataclasses.fields(Vehicle))[1:]
    assert tuple(order) == ccore.VEHICLE_FIELDS
    assert int(d["AUV_N_VEHICLE_FIELDS"]) == len(order) == 25
    # the seabed estimator's sizes and enums (autopilot.seabed)
    from autopilot import seabed

    assert int(d["AUV_SB_N_BEAMS"]) == seabed.N_BEAMS == ccore.SB_N_BEAMS
    assert int(d["AUV_SB_N_CELLS"]) == seabed.N_CELLS == ccore.SB_N_CELLS
    assert int(d["AUV_SB_LOOKBACK"]) == seabed.LOOKBACK
    assert int(d["AUV_SB_N_REJECT"]) == seabed.N_REJECT == int(d["AUV_SB_REJECT_COUNT"])
    for name, v in seabed.REJECT.items():
        assert int(d[f"AUV_SB_REJECT_{name}"]) == v, name
    for name, v in seabed.MODE.items():
        assert int(d[f"AUV_BF_{name}"]) == v, name
    assert int(d["AUV_BF_COUNT"]) == len(seabed.MODE)


def test_shared_table_is_validated():
    from autopilot.params import parse_shared

    raw = tomllib.loads(SHARED_TOML.read_text())
    parse_shared(raw)
    dup = tomllib.loads(SHARED_TOML.read_text().replace("code = 16", "code = 13", 1))
    with pytest.raises(RuntimeError, match="unique"):
        parse_shared(dup)
    bad_reason = tomllib.loads(SHARED_TOML.read_text().replace(
        'bad_crc = "CAN_BAD_CRC"', 'bad_crc = "CAN_NO_SUCH"', 1))
    with pytest.raises(RuntimeError, match="no error"):
        parse_shared(bad_reason)
