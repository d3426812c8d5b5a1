"""The parameter table: one source, bounds enforced."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import pytest

from autopilot.params import PARAM_TABLE, ParamError, Params, parse_assignment


def test_table_rows_are_complete_and_defaults_inside_bounds() -> None:
    raw = tomllib.loads(resources.files("autopilot").joinpath("data/params.toml").read_text())
    assert set(raw) - {"presets"} == set(PARAM_TABLE)
    for name, d in PARAM_TABLE.items():
        assert len(name) <= 16 and d.unit and d.desc
        assert d.min <= d.default <= d.max
        assert d.type in ("float", "int")


def test_presets_are_named_and_checked() -> None:
    from autopilot.params import DEFAULT_PRESET, PRESETS, preset_values

    assert {"paper", "field"} <= set(PRESETS) and DEFAULT_PRESET in PRESETS
    assert preset_values("field") == {}  # the field preset is the defaults
    for name in PRESETS:
        vals = preset_values(name)
        Params(vals)  # every preset value is inside its row's bounds
        assert all(vals[k] != PARAM_TABLE[k].default for k in vals)
    with pytest.raises(ParamError, match="unknown preset"):
        preset_values("nope")


def test_bounds_and_types_are_enforced() -> None:
    with pytest.raises(ParamError, match="outside"):
        Params({"GUID_K1": 0.0})
    with pytest.raises(ParamError, match="not finite"):
        Params({"ADAP_ETA1": math.nan})
    with pytest.raises(ParamError, match="integer"):
        Params({"CTRL_TYPE": 1.5})
    with pytest.raises(ParamError, match="unknown"):
        Params({"K1": 1.0})
    with pytest.raises(ParamError, match="rules"):
        Params({"FZ_N_MF": 3, "FZ_IN_MASK": 63})  # 3^6 = 729 > 256
    with pytest.raises(ParamError):
        parse_assignment(["GUID_K1"])
    assert parse_assignment(["guid_k1=2", "CTRL_TYPE=1"]) == {"GUID_K1": 2.0, "CTRL_TYPE": 1.0}


def test_params_are_immutable_and_replace_validates() -> None:
    p = Params()
    with pytest.raises(AttributeError):
        p.guid_k1 = 3.0  # type: ignore[misc]
    q = p.replace(guid_k1=3.0)
    assert q.guid_k1 == 3.0 and p.guid_k1 == 1.5
    with pytest.raises(ParamError):
        p.replace(guid_k1=-3.0)
