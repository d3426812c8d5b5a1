"""tools/gen_c_params.py: the committed C header is generated from params.toml."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "tools" / "gen_c_params.py"
HEADER = ROOT / "firmware_c" / "include" / "auv_params_gen.h"


def test_committed_header_is_up_to_date():
    r = subprocess.run([sys.executable, str(GEN), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_check_fails_when_table_and_header_differ(tmp_path):
    toml = (ROOT / "autopilot" / "data" / "params.toml").read_text()
    changed = toml.replace("default = 12.5", "default = 12.75", 1)
    assert changed != toml
    p = tmp_path / "params.toml"
    p.write_text(changed)
    r = subprocess.run([sys.executable, str(GEN), "--check", "--params", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "out of date" in r.stderr
    # and a stale header is detected against the real table
    h = tmp_path / "auv_params_gen.h"
    h.write_text(HEADER.read_text().replace("AUV_R(12.5)", "AUV_R(12.75)"))
    r = subprocess.run([sys.executable, str(GEN), "--check", "--header", str(h)],
                       capture_output=True, text=True)
    assert r.returncode == 1


def test_header_lists_every_parameter():
    sys.path.insert(0, str(ROOT))
    from autopilot.params import PARAM_TABLE

    text = HEADER.read_text()
    for i, name in enumerate(PARAM_TABLE):
        assert f"AUV_P_{name} = {i}," in text
        assert f"X({name}, " in text
