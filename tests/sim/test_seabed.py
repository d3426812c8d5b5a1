"""The seabed profiles of the simulated plant (sim_plant/models/seabed.py): the named families' depths
and slopes, the CSV loader and its errors (file and line in every message), the seeded rough
profile (deterministic, 0.5 m RMS) and hull contact."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.params import SHARED
from sim_plant.models.seabed import (
    HULL_RADIUS_M,
    PAPER_ALTITUDE_M,
    ROUGH_REF_X_M,
    SEABED_NAMES,
    Seabed,
    SeabedError,
    contact,
    load_seabed_csv,
    make_seabed,
)


def _slope_deg(sb: Seabed, x0: float, x1: float) -> float:
    """Signed slope [deg] between two points, positive when the bottom rises (gets shallower)."""
    return math.degrees(math.atan2(sb.depth(x0) - sb.depth(x1), x1 - x0))


@pytest.mark.parametrize("name", SEABED_NAMES)
def test_every_family_builds_and_array_matches_scalar(name: str) -> None:
    sb = make_seabed(name)
    xs = np.linspace(-20.0, 300.0, 1601)
    arr = sb.depth_array(xs)
    assert arr.shape == xs.shape
    np.testing.assert_allclose(arr, [sb.depth(float(x)) for x in xs], rtol=0, atol=1e-9)
    assert np.all(arr > 0.0)
    assert 0.0 <= sb.slope_deg_max <= 90.0


def test_paper_is_the_papers_path_plus_5_m() -> None:
    sb = make_seabed("paper")
    for x in (0.0, 3.0, 11.7, 15 * math.pi / 2, 100.0, 471.2, -8.0):
        assert sb.depth(x) == pytest.approx(25.0 + 1.5 * math.sin(x / 15.0), abs=1e-12)
    s = SHARED.sinusoid
    for sv in np.linspace(0.0, 200.0, 41):
        x_d, z_d = s["a"] * sv, s["z0"] + s["b"] * math.sin(s["omega"] * sv)
        assert sb.depth(x_d) - z_d == pytest.approx(PAPER_ALTITUDE_M, abs=1e-12)
    assert sb.depth(15 * math.pi / 2) == pytest.approx(26.5)
    assert sb.slope_deg_max == pytest.approx(math.degrees(math.atan(0.1)))


def test_flat() -> None:
    sb = make_seabed("flat")
    assert [sb.depth(x) for x in (-1e4, 0.0, 37.5, 1e5)] == [25.0] * 4
    assert sb.slope_deg_max == 0.0


@pytest.mark.parametrize("deg", [5.0, 10.0, 15.0, 20.0, 7.5, 45.0])
def test_slope_family(deg: float) -> None:
    name = f"slope{deg:g}"
    sb = make_seabed(name)
    run = 8.0 / math.tan(math.radians(deg))
    assert sb.depth(0.0) == 25.0 and sb.depth(30.0) == 25.0
    assert _slope_deg(sb, 30.0 + 0.2 * run, 30.0 + 0.7 * run) == pytest.approx(deg)
    assert sb.depth(30.0 + run) == pytest.approx(17.0)
    assert sb.depth(30.0 + run + 20.0) == pytest.approx(17.0)
    assert sb.depth(30.0 + run + 40.0) == pytest.approx(17.0)
    x_fall = 30.0 + run + 40.0
    assert _slope_deg(sb, x_fall + 0.1 * run, x_fall + 0.9 * run) == pytest.approx(-deg)
    assert sb.depth(30.0 + 2 * run + 40.0) == pytest.approx(25.0)
    assert sb.depth(1e4) == 25.0
    assert sb.slope_deg_max == pytest.approx(deg)


@pytest.mark.parametrize("spec", ["slope0", "slope50", "slope45.5"])
def test_slope_out_of_range(spec: str) -> None:
    with pytest.raises(SeabedError, match=r"\(0, 45\]"):
        make_seabed(spec)


def test_ridge() -> None:
    sb = make_seabed("ridge")
    half = 4.0 / math.tan(math.radians(12.0))
    assert sb.depth(70.0) == pytest.approx(21.0)
    assert sb.depth(70.0 - half) == pytest.approx(25.0)
    assert sb.depth(70.0 + half) == pytest.approx(25.0)
    assert sb.depth(0.0) == 25.0 and sb.depth(200.0) == 25.0
    assert _slope_deg(sb, 60.0, 65.0) == pytest.approx(12.0)
    assert _slope_deg(sb, 75.0, 80.0) == pytest.approx(-12.0)
    assert sb.slope_deg_max == pytest.approx(12.0)


def test_step_cliffs() -> None:
    sb = make_seabed("step")
    assert sb.depth(49.99) == 25.0
    assert sb.depth(50.0) == 25.0
    assert sb.depth(50.002) == 23.0
    assert sb.depth(85.0) == 23.0
    assert sb.depth(120.0) == 23.0
    assert sb.depth(120.002) == 25.0
    # the cliff is vertical to a millimetre: half-way at 0.5 mm
    assert sb.depth(50.0005) == pytest.approx(24.0, abs=1e-6)
    assert sb.slope_deg_max == 90.0


def test_rough_deterministic_per_seed_and_half_metre_rms() -> None:
    x = np.arange(ROUGH_REF_X_M[0], ROUGH_REF_X_M[1], 0.05)
    a = make_seabed("rough", seed=3).depth_array(x)
    b = make_seabed("rough", seed=3).depth_array(x)
    c = make_seabed("rough", seed=4).depth_array(x)
    assert np.array_equal(a, b)
    assert make_seabed("rough", seed=3) == make_seabed("rough", seed=3)
    assert not np.allclose(a, c, atol=0.01)
    for seed in (0, 1, 4, 9):
        d = make_seabed("rough", seed=seed).depth_array(x) - 25.0
        assert math.sqrt(float(np.mean(d**2))) == pytest.approx(0.5, rel=0.10)
        assert abs(float(np.mean(d))) < 0.1
    # outside the reference window it is still about 0.5 m RMS (the scaling is not a fit)
    far = make_seabed("rough").depth_array(np.arange(1000.0, 3000.0, 0.05)) - 25.0
    assert math.sqrt(float(np.mean(far**2))) == pytest.approx(0.5, rel=0.25)


def test_rough_spectrum_and_max_slope() -> None:
    sb = make_seabed("rough", seed=0)
    p = sb.func
    assert p is not None
    lam = 2 * np.pi / np.array(p.ks)
    assert lam.min() == pytest.approx(4.0) and lam.max() == pytest.approx(200.0)
    assert len(p.ks) == 40
    ratio = np.array(p.amps) / lam  # amplitude proportional to the wavelength
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    # the reported max slope is what a finite difference over the window finds
    x = np.arange(ROUGH_REF_X_M[0], ROUGH_REF_X_M[1], 0.01)
    fd = np.abs(np.diff(sb.depth_array(x))) / 0.01
    assert math.degrees(math.atan(fd.max())) == pytest.approx(sb.slope_deg_max, abs=0.05)
    assert 5.0 < sb.slope_deg_max < 12.0


def test_rough_negative_seed() -> None:
    with pytest.raises(SeabedError, match="seed"):
        make_seabed("rough", seed=-1)


def test_contact() -> None:
    sb = make_seabed("flat")
    assert HULL_RADIUS_M == 0.095
    assert not contact(sb, 0.0, 24.0)
    assert not contact(sb, 0.0, 24.9)
    assert contact(sb, 0.0, 25.0 - HULL_RADIUS_M)
    assert contact(sb, 0.0, 25.5)
    assert not contact(sb, 0.0, 24.5, clearance_m=0.4)
    assert contact(sb, 0.0, 24.5, clearance_m=0.5)
    step = make_seabed("step")
    assert contact(step, 60.0, 22.95) and not contact(step, 40.0, 22.95)


# ---- CSV ------------------------------------------------------------------------------------------

def _write(tmp_path: Path, text: str, name: str = "bed.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_round_trip(tmp_path: Path) -> None:
    ridge = make_seabed("ridge")
    lines = ["x,depth"] + [f"{x!r},{d!r}" for x, d in zip(ridge.xs, ridge.depths, strict=True)]
    p = _write(tmp_path, "\n".join(lines) + "\n")
    sb = load_seabed_csv(p)
    assert sb.xs == ridge.xs and sb.depths == ridge.depths
    assert sb.slope_deg_max == pytest.approx(12.0)
    assert make_seabed(str(p)).xs == ridge.xs  # any other spec is a file
    for x in (0.0, 55.0, 70.0, 81.3, 500.0):
        assert sb.depth(x) == ridge.depth(x)


def test_csv_comments_blanks_and_whitespace(tmp_path: Path) -> None:
    p = _write(tmp_path, "# a survey line\n\n  x , depth  \n0, 20\n# mid\n\n10 ,22.5  # note\n")
    sb = load_seabed_csv(p)
    assert sb.xs == (0.0, 10.0) and sb.depths == (20.0, 22.5)
    assert sb.depth(5.0) == pytest.approx(21.25)
    assert sb.depth(-5.0) == 20.0 and sb.depth(50.0) == 22.5


@pytest.mark.parametrize(("text", "line", "what"), [
    ("x,z\n0,20\n1,21\n", 1, "header"),
    ("depth,x\n0,20\n1,21\n", 1, "header"),
    ("# c\nx,depth\n0,20\n1,abc\n", 4, "not two numbers"),
    ("x,depth\n0,20\n1,nan\n", 3, "not finite"),
    ("x,depth\n0,20\ninf,21\n", 3, "not finite"),
    ("x,depth\n0,20\n\n5,21\n5,22\n", 5, "strictly increasing"),
    ("x,depth\n0,20\n5,21\n4,22\n", 4, "strictly increasing"),
    ("x,depth\n0,20\n", 2, "at least 2"),
    ("x,depth\n0,20\n1,0\n", 3, "not > 0"),
    ("x,depth\n0,20\n1,-3\n", 3, "not > 0"),
    ("x,depth\n0,20,1\n1,21\n", 2, "fields"),
    ("# only a comment\n", 1, "no header"),
])
def test_csv_errors_name_file_and_line(tmp_path: Path, text: str, line: int, what: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(SeabedError) as exc:
        load_seabed_csv(p)
    msg = str(exc.value)
    assert f"{p}:{line}:" in msg
    assert what in msg


def test_csv_several_problems_one_line_each(tmp_path: Path) -> None:
    p = _write(tmp_path, "x,depth\n0,20\n1,abc\n2,nan\n3,21\n")
    with pytest.raises(SeabedError) as exc:
        load_seabed_csv(p)
    lines = str(exc.value).splitlines()
    assert [re.match(rf"{re.escape(str(p))}:(\d+): ", ln).group(1) for ln in lines] == ["3", "4"]


def test_csv_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "nope.csv"
    with pytest.raises(SeabedError, match="nope.csv"):
        load_seabed_csv(p)
    with pytest.raises(SeabedError, match="nope.csv"):
        make_seabed(str(p))


def test_direct_knots_validated() -> None:
    with pytest.raises(SeabedError, match="not > 0"):
        Seabed("bad", (0.0, 1.0), (20.0, -1.0))
    with pytest.raises(SeabedError, match="at least 2"):
        Seabed("bad", (0.0,), (20.0,))
    with pytest.raises(SeabedError, match="x = 1"):
        Seabed("bad", (0.0, 1.0, 1.0), (20.0, 21.0, 22.0))
    with pytest.raises(SeabedError, match="neither|knots"):
        Seabed("bad")
