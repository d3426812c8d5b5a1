"""Units are converted once (issue 23 item 5): the core modules read the derived quantities of
the parameter table (``Params.derived``, :func:`autopilot.params.derive`) instead of converting
a parameter where it is used, and the derived values follow a parameter change."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from autopilot import bottom, core, fallback, seabed, supervisor
from autopilot.params import PARAM_TABLE, Derived, Params, derive

ROOT = Path(__file__).resolve().parents[2]
#: the core's modules: no unit conversion of a parameter, no period computed from the rate
CORE_FILES = ("core", "fallback", "bottom", "supervisor", "seabed", "cycle", "guidance",
              "fuzzy", "path", "vehicle", "ranges")


def _is_param_ref(node: ast.AST) -> bool:
    """An expression that reads a parameter: ``p.x``, ``cfg.params.x``, ``p["X"]``, or a
    name / attribute ending in ``_deg`` or ``_hz`` (a parameter's unit suffix)."""
    for n in ast.walk(node):
        if isinstance(n, ast.Attribute):
            if n.attr.endswith(("_deg", "_hz")) and n.attr.lower() == n.attr and \
                    n.attr.upper() in PARAM_TABLE:
                return True
            if isinstance(n.value, ast.Name) and n.value.id in ("p", "params", "pp"):
                return True
            if isinstance(n.value, ast.Attribute) and n.value.attr == "params":
                return True
        if isinstance(n, ast.Subscript) and isinstance(n.slice, ast.Constant) and \
                isinstance(n.slice.value, str) and n.slice.value.upper() in PARAM_TABLE:
            return True
    return False


def _conversions(path: Path) -> list[str]:
    """Every ``math.radians(<parameter>)`` / ``radians(...)`` / ``math.degrees`` of a
    parameter, and every ``<number> / <...>ctrl_rate_hz`` in the file."""
    out = []
    for n in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(n, ast.Call):
            f = n.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if name in ("radians", "tan", "degrees") and n.args and _is_param_ref(n.args[0]):
                out.append(f"{path.name}:{n.lineno} {name}({ast.unparse(n.args[0])})")
        if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Div):
            if "ctrl_rate_hz" in ast.unparse(n.right).lower():
                out.append(f"{path.name}:{n.lineno} {ast.unparse(n)}")
    return out


@pytest.mark.parametrize("mod", CORE_FILES)
def test_no_conversion_left_in_the_core(mod: str) -> None:
    path = ROOT / "autopilot" / f"{mod}.py"
    assert _conversions(path) == [], "convert once in autopilot.params.derive"


def test_the_scan_finds_a_conversion(tmp_path: Path) -> None:
    """The scan itself: the forms the core used to write are found."""
    f = tmp_path / "m.py"
    f.write_text("import math\n"
                 "a = math.radians(p.fin_dc_max_deg)\n"
                 "b = math.tan(math.radians(p.sb_slope_deg))\n"
                 "c = 1.0 / p.ctrl_rate_hz\n"
                 "d = 1.0 / float(cfg.params.ctrl_rate_hz)\n"
                 "e = math.radians(30.0)\n")
    found = _conversions(f)
    assert sorted(s.split()[0] for s in found) == ["m.py:2", "m.py:3", "m.py:3", "m.py:4",
                                                  "m.py:5"]


def test_derived_values_are_the_conversions() -> None:
    """Each derived value is the expression it replaces, bit for bit."""
    p = Params()
    d = p.derived
    assert isinstance(d, Derived)
    assert d.h == 1.0 / p.ctrl_rate_hz
    assert d.fin_dc_max_rad == math.radians(p.fin_dc_max_deg)
    assert d.fs_pitch_rad == math.radians(p.fs_pitch_deg)
    assert d.fs_srv_err_rad == math.radians(p.fs_srv_err_deg)
    assert d.fs_surf_ptch_rad == math.radians(p.fs_surf_ptch_deg)
    assert d.fs_surf_trim_rad == math.radians(p.fs_surf_trim_deg)
    assert d.sb_climb_rad == math.radians(p.sb_climb_deg)
    assert d.sb_steep_tan == math.tan(math.radians(p.sb_steep_deg))
    assert d.sb_slope_tan == math.tan(math.radians(p.sb_slope_deg))
    b = math.radians(p.sb_dvl_tilt_deg)
    assert (d.sb_dvl_tilt_rad, d.sb_dvl_sin, d.sb_dvl_cos) == (b, math.sin(b), math.cos(b))
    assert d.sb_dvl_tan == math.tan(math.radians(p.sb_dvl_tilt_deg))
    sb, cb = math.sin(b), math.cos(b)
    assert d.beam_dirs == ((0.0, 1.0), (sb, cb), (0.0, cb), (-sb, cb), (0.0, cb))
    assert len(d.beam_dirs) == seabed.N_BEAMS
    assert derive(p.as_dict()) == d


CHANGES = {
    "CTRL_RATE_HZ": ("h", lambda v: 1.0 / v, 50.0),
    "FIN_DC_MAX_DEG": ("fin_dc_max_rad", math.radians, 12.5),
    "FS_PITCH_DEG": ("fs_pitch_rad", math.radians, 45.0),
    "FS_SRV_ERR_DEG": ("fs_srv_err_rad", math.radians, 7.0),
    "FS_SURF_PTCH_DEG": ("fs_surf_ptch_rad", math.radians, 25.0),
    "FS_SURF_TRIM_DEG": ("fs_surf_trim_rad", math.radians, 3.0),
    "SB_CLIMB_DEG": ("sb_climb_rad", math.radians, 18.0),
    "SB_STEEP_DEG": ("sb_steep_tan", lambda v: math.tan(math.radians(v)), 25.0),
    "SB_SLOPE_DEG": ("sb_slope_tan", lambda v: math.tan(math.radians(v)), 8.0),
    "SB_DESC_DEG": ("sb_desc_tan", lambda v: math.tan(math.radians(v)), 25.0),
    "SB_DVL_TILT_DEG": ("sb_dvl_tilt_rad", math.radians, 20.0),
}


@pytest.mark.parametrize("name", sorted(CHANGES))
def test_derived_follow_a_change(name: str) -> None:
    """A run-time change (the runtime's set_param makes ``params.replace(NAME=v)``) moves the
    derived value with it, and leaves the others as they were."""
    attr, conv, v = CHANGES[name]
    p = Params()
    d = PARAM_TABLE[name]
    v = min(max(v, d.min), d.max)
    assert v != p[name]
    new = p.replace(**{name: v})
    assert getattr(new.derived, attr) == conv(v)
    assert getattr(new.derived, attr) != getattr(p.derived, attr)
    assert getattr(p.derived, attr) == conv(p[name])  # the old set is unchanged
    # the climb cap and the STEEP threshold both set STEEP's exit, tan(min(SB_SLOPE_DEG,
    # 0.8 SB_STEEP_DEG)) (issue 27)
    also = {"sb_steep_exit_tan"} if name in ("SB_SLOPE_DEG", "SB_STEEP_DEG") else set()
    if also:
        want = math.tan(math.radians(min(new["SB_SLOPE_DEG"], 0.8 * new["SB_STEEP_DEG"])))
        assert new.derived.sb_steep_exit_tan == want
    others = [f for f in Derived.__slots__ if f != attr and not f.startswith("sb_dvl")
              and f != "beam_dirs" and f not in also]
    for f in others:
        assert getattr(new.derived, f) == getattr(p.derived, f), f


def test_a_change_reaches_the_laws() -> None:
    """The laws read the new values: the fallback's fin limit, the supervisor's pitch limit,
    the seabed's beam geometry and slope limit, the core's period and fin limit."""
    p = Params()
    big = fallback.pitch_loop(p, 3.0, 0.0, 0.0, -1.0)  # a large error: at the fin limit
    assert big == math.radians(p.fin_dc_max_deg)
    p2 = p.replace(FIN_DC_MAX_DEG=10.0)
    assert fallback.pitch_loop(p2, 3.0, 0.0, 0.0, -1.0) == math.radians(10.0)
    cfg = core.make_config(p2.replace(CTRL_RATE_HZ=100.0))
    assert (cfg.h, cfg.dc_max) == (0.01, math.radians(10.0))

    inp = supervisor.SupervisorInput(t=0.0, armed=True, sensor_t=0.0, theta=math.radians(50))
    st, dec = supervisor.supervise(p, supervisor.SupervisorState(), inp)
    assert supervisor.Trigger.PITCH not in dec.active  # 50 deg < FS_PITCH_DEG (70)
    st, dec = supervisor.supervise(p.replace(FS_PITCH_DEG=45.0), supervisor.SupervisorState(),
                                   inp)
    assert supervisor.Trigger.PITCH in dec.active

    p3 = p.replace(SB_DVL_TILT_DEG=20.0)
    assert seabed.beam_dirs(p3)[1] == (math.sin(math.radians(20.0)),
                                       math.cos(math.radians(20.0)))
    # the climb limit SB_SLOPE_DEG (z_d' < 0: z down), the descent limit SB_DESC_DEG (the
    # target far below, so that the braking curve does not bind)
    sb = seabed.initial(10.0)._replace(z1=0.0, z2=-1.0)
    m = math.tan(math.radians(p.replace(SB_SLOPE_DEG=5.0).sb_slope_deg))
    assert seabed.advance(p.replace(SB_SLOPE_DEG=5.0), sb, -1.0, 10.0).z1 == -m
    sb = seabed.initial(10.0)._replace(z1=0.0, z2=1.0, zt=1000.0)
    md = math.tan(math.radians(p.replace(SB_DESC_DEG=5.0).sb_desc_deg))
    assert seabed.advance(p.replace(SB_DESC_DEG=5.0), sb, 1.0, 10.0).z1 == md

    theta = math.radians(12.0)  # 3 deg below the climb pitch: nose-up fin (negative), unclipped
    fin = bottom.close_fin(p.replace(SB_CLIMB_DEG=15.0), theta, 0.0, -1.0)
    assert fin == pytest.approx(p.fs_pitch_kp * (theta - math.radians(15.0)))
