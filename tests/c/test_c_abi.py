"""The ctypes mirrors of autopilot/ccore.py against the C library's own layout table
(auv_abi_layout in firmware_c/src/auv_abi.c: offsetof and sizeof of every member of every public
struct), field by field, for the double and the float build. A size check alone would miss two
members swapped, or padding moved."""

from __future__ import annotations

import ctypes as ct

import pytest

from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

BUILDS = ["double", "float"]


@pytest.fixture(scope="module", params=BUILDS)
def lib(request) -> ccore.CLib:
    try:
        return ccore.load(request.param)
    except ccore.CCoreUnavailable as exc:  # pragma: no cover - build environment broken
        pytest.fail(str(exc))


def _fields(cls: type[ct.Structure]) -> list[str]:
    return [name for name, *_ in cls._fields_]


def test_every_mirrored_field_has_the_c_offset_and_size(lib: ccore.CLib) -> None:
    layout = ccore.c_layout(lib.lib)
    checked = 0
    for key, cls in lib.S.items():
        cname = ccore.C_STRUCT_NAMES[key]
        c = layout[cname]
        assert c[""] == (0, ct.sizeof(cls)), f"sizeof({cname}) in the {lib.real} build"
        for name in _fields(cls):
            desc = getattr(cls, name)
            assert (desc.offset, desc.size) == c[name], (
                f"{lib.real} {cname}.{name}: ctypes offset {desc.offset} size {desc.size}, "
                f"C offsetof {c[name][0]} sizeof {c[name][1]}")
            checked += 1
        assert sorted(_fields(cls)) == sorted(n for n in c if n), f"{cname}: members differ"
    assert checked >= 119


def test_every_public_c_struct_is_mirrored(lib: ccore.CLib) -> None:
    layout = ccore.c_layout(lib.lib)
    assert set(layout) == set(ccore.C_STRUCT_NAMES.values())
    assert ccore.abi_mismatches(lib.S, layout) == []


def test_the_two_builds_differ_only_by_the_real_type() -> None:
    """The float build is not the double one with another name: its reals are 4 bytes."""
    d = ccore.c_layout(ccore.load("double").lib)
    f = ccore.c_layout(ccore.load("float").lib)
    assert d["auv_measurement"][""][1] == 7 * 8 and f["auv_measurement"][""][1] == 7 * 4
    assert d["auv_state"]["W"][1] == 2 * f["auv_state"]["W"][1]
    assert d["servo_cmd_t"] == f["servo_cmd_t"]  # the codec has no real type


def test_a_wrong_mirror_is_detected(lib: ccore.CLib) -> None:
    """The check fails for two members swapped (same size), and for a missing member."""
    real_t = lib.real_t
    state = lib.S["State"]
    fields = list(state._fields_)
    i, j = _fields(state).index("s"), _fields(state).index("E_hat")
    fields[i], fields[j] = fields[j], fields[i]
    Swapped = type("Swapped", (ct.Structure,), {"_fields_": fields})
    assert ct.sizeof(Swapped) == ct.sizeof(state)
    layout = ccore.c_layout(lib.lib)
    bad = ccore.abi_mismatches({"State": Swapped}, layout)
    assert any("auv_state.s:" in b for b in bad) and any("auv_state.E_hat:" in b for b in bad)

    Short = type("Short", (ct.Structure,), {
        "_fields_": [(n, real_t) for n in ("t", "x", "z", "theta", "u", "w")]})  # no q
    bad = ccore.abi_mismatches({"Meas": Short}, layout)
    assert any("sizeof(auv_measurement)" in b for b in bad)
    assert any("auv_measurement.q: C member missing" in b for b in bad)
