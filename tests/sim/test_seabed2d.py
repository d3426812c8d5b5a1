"""The 2-D seabed b(x, y) (sim_plant/models/seabed2d.py) and the 3-D range beams over it
(sim_plant/models/rangers3.py): extrusion of the 1-D families bit for bit, bilinear grids,
grid CSV files and their every malformation, rough2d, contact, and beam geometry with roll,
pitch and yaw against the 1-D casts and the analytic ranges."""

from __future__ import annotations

import dataclasses
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from sim_plant.models.rangers import (
    ARDUSUB_OUTLIERS,
    DEFAULT_BEAMS,
    MARCH_STEP_M,
    RangeSensorModel,
    beam_direction,
    cast,
)
from sim_plant.models.rangers3 import RangeStream3, beam_direction3, cast3, stream3
from sim_plant.models.seabed import MAX_DEPTH_M, Seabed, SeabedError, make_seabed
from sim_plant.models.seabed2d import (
    MAX_LISTED_MISSING,
    ROUGH2D_REF_X_M,
    ROUGH2D_REF_Y_M,
    Seabed2D,
    contact2d,
    example_grid,
    is_grid_csv,
    load_grid_csv,
    load_grid_netcdf,
    make_seabed2d,
    rough_field,
    write_grid_csv,
)

ALT, FORE, STBD, AFT, PORT = DEFAULT_BEAMS
JANUS = math.radians(30.0)
TOL = 2e-4  # m: bisection to 1e-4 plus the interpolation
FAMILIES = ("paper", "flat", "slope10", "ridge", "step", "rough")


# ---- Seabed2D sources ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", FAMILIES)
def test_extruded_profile_is_bit_identical(name: str) -> None:
    s1 = make_seabed(name)
    s2 = Seabed2D.from_profile(s1)
    xs = np.linspace(-50.0, 400.0, 1801)
    for x in xs[::37].tolist():
        for y in (-1e3, -3.5, 0.0, 42.0):
            assert s2.depth(x, y) == s1.depth(x)
    ys = np.linspace(-20.0, 20.0, xs.size)
    assert np.array_equal(s2.depth_array(xs, ys), s1.depth_array(xs))
    # broadcasting: a column of x against a row of y
    out = s2.depth_array(xs[:, None], ys[None, :5])
    assert out.shape == (xs.size, 5)
    assert np.array_equal(out, np.repeat(s1.depth_array(xs)[:, None], 5, axis=1))
    assert s2.slope_deg_max == s1.slope_deg_max and s2.bounds is None and s2.kind == "profile"
    assert make_seabed2d(name).depth(12.3, 4.0) == s1.depth(12.3)


def test_source_must_be_exactly_one() -> None:
    with pytest.raises(SeabedError, match="exactly one"):
        Seabed2D("none")
    s = make_seabed("flat")
    with pytest.raises(SeabedError, match="exactly one"):
        Seabed2D("two", profile=s, func=rough_field(0))


def _plane(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 30.0 - 0.07 * x + 0.03 * y


def test_bilinear_exact_at_nodes_and_on_planes_and_constant_beyond() -> None:
    xs = np.array([0.0, 3.0, 10.0, 11.5, 40.0])  # uneven spacing
    ys = np.array([-20.0, -2.0, 5.0, 9.0])
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    rng = np.random.default_rng(3)
    d = 20.0 + rng.uniform(0.0, 5.0, X.shape)
    g = Seabed2D.from_grid(xs, ys, d)
    for i, x in enumerate(xs.tolist()):
        for j, y in enumerate(ys.tolist()):
            assert g.depth(x, y) == d[i, j]
    assert np.array_equal(g.depth_array(X, Y), d)
    # beyond the edges: the nearest edge value
    assert g.depth(-100.0, -100.0) == d[0, 0] and g.depth(1e6, 1e6) == d[-1, -1]
    assert g.depth(xs[2], 1e3) == d[2, -1] and g.depth(-5.0, ys[1]) == d[0, 1]
    assert g.depth(5.0, 50.0) == pytest.approx(g.depth(5.0, ys[-1]), abs=0.0)
    assert g.bounds == ((0.0, 40.0), (-20.0, 9.0)) and g.kind == "grid"
    # a plane is reproduced exactly (to rounding) anywhere inside, scalar == array
    p = Seabed2D.from_grid(xs, ys, _plane(X, Y))
    qx = rng.uniform(0.0, 40.0, 500)
    qy = rng.uniform(-20.0, 9.0, 500)
    arr = p.depth_array(qx, qy)
    np.testing.assert_allclose(arr, _plane(qx, qy), rtol=0.0, atol=1e-12)
    assert [p.depth(a, b) for a, b in zip(qx.tolist(), qy.tolist(), strict=True)] == arr.tolist()
    assert p.slope_deg_max == pytest.approx(math.degrees(math.atan(math.hypot(0.07, 0.03))),
                                            rel=1e-12)


def test_bilinear_midcell_and_slope_max() -> None:
    g = Seabed2D.from_grid([0.0, 2.0], [0.0, 1.0], [[10.0, 12.0], [14.0, 20.0]])
    assert g.depth(1.0, 0.5) == pytest.approx((10 + 12 + 14 + 20) / 4, abs=1e-14)
    # gradient at the corner (2, 1): d/dx = (20 - 12) / 2, d/dy = (20 - 14) / 1
    assert g.slope_deg_max == pytest.approx(math.degrees(math.atan(math.hypot(4.0, 6.0))))


@pytest.mark.parametrize(("xs", "ys", "d", "msg"), [
    ([0.0], [0.0, 1.0], [[1.0, 1.0]], "at least 2"),
    ([0.0, 0.0], [0.0, 1.0], [[1.0, 1.0], [1.0, 1.0]], "strictly increasing"),
    ([0.0, 1.0], [1.0, 0.0], [[1.0, 1.0], [1.0, 1.0]], "strictly increasing"),
    ([0.0, math.nan], [0.0, 1.0], [[1.0, 1.0], [1.0, 1.0]], "not finite"),
    ([0.0, 1.0], [0.0, 1.0], [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]], "shape"),
    ([0.0, 1.0], [0.0, 1.0], [[1.0, math.inf], [1.0, 1.0]], "not finite"),
    ([0.0, 1.0], [0.0, 1.0], [[1.0, 0.0], [1.0, 1.0]], "not > 0"),
    ([0.0, 1.0], [0.0, 1.0], [[1.0, 2 * MAX_DEPTH_M], [1.0, 1.0]], "deepest ocean"),
])
def test_from_grid_rejects(xs: list, ys: list, d: list, msg: str) -> None:
    with pytest.raises(SeabedError, match=msg) as e:
        Seabed2D.from_grid(xs, ys, d)
    assert len(str(e.value).splitlines()) == 1


def test_contact2d() -> None:
    p = Seabed2D.from_grid([-100.0, 100.0], [-100.0, 100.0], [[30.0, 20.0], [30.0, 20.0]])
    b = p.depth(0.0, 50.0)  # 22.5
    assert b == pytest.approx(22.5)
    assert not contact2d(p, 0.0, 50.0, b - 0.2)
    assert contact2d(p, 0.0, 50.0, b - 0.05)
    assert contact2d(p, 0.0, 50.0, b - 0.2, clearance_m=0.2)
    assert not contact2d(p, 0.0, -50.0, b - 0.05)  # deeper there (27.5 m)


# ---- rough2d --------------------------------------------------------------------------------------

def test_rough2d_rms_slope_and_determinism() -> None:
    s = make_seabed2d("rough2d")
    f = s.func
    assert f is not None and s.kind == "analytic" and s.bounds is None
    gx = np.arange(ROUGH2D_REF_X_M[0], ROUGH2D_REF_X_M[1] + 0.5, 1.0)
    gy = np.arange(ROUGH2D_REF_Y_M[0], ROUGH2D_REF_Y_M[1] + 0.5, 1.0)
    b = s.depth_array(gx[:, None], gy[None, :])
    assert b.shape == (gx.size, gy.size)
    assert math.sqrt(float(np.mean((b - 25.0) ** 2))) == pytest.approx(0.5, rel=1e-9)
    assert 5.0 < s.slope_deg_max < 15.0 and s.slope_deg_max < f.slope_bound_deg
    # scalar == array to rounding
    for x, y in ((0.0, 0.0), (123.4, -56.7), (-1e4, 3e3)):
        assert s.depth(x, y) == pytest.approx(float(s.depth_array(np.array(x), np.array(y))),
                                              abs=1e-12)
    # deterministic per seed, different across seeds; rms override
    assert rough_field.__wrapped__(0) == f
    assert make_seabed2d("rough2d", seed=1).depth(5.0, 5.0) != s.depth(5.0, 5.0)
    s8 = make_seabed2d("rough2d:0.8", seed=2)
    assert math.sqrt(float(np.mean((s8.depth_array(gx[:, None], gy[None, :]) - 25.0) ** 2))) \
        == pytest.approx(0.8, rel=1e-9)
    for bad in ("rough2d:abc", "rough2d:-1", "rough2d:nan", "rough2d:30"):
        with pytest.raises(SeabedError) as e:
            make_seabed2d(bad)
        assert len(str(e.value).splitlines()) == 1
    with pytest.raises(SeabedError, match="seed"):
        make_seabed2d("rough2d", seed=-1)


def test_flat2d_and_unknown_names() -> None:
    f = make_seabed2d("flat2d")
    assert f.name == "flat2d" and f.depth(-7.0, 99.0) == 25.0 and f.slope_deg_max == 0.0
    with pytest.raises(SeabedError, match="cannot read"):
        make_seabed2d("no_such_seabed_name")


# ---- grid CSV -------------------------------------------------------------------------------------

def test_grid_csv_round_trip_and_any_row_order(tmp_path: Path) -> None:
    xs, ys, d = example_grid()
    assert (xs[0], xs[-1], ys[0], ys[-1], xs.size, ys.size) == (0.0, 200.0, -60.0, 60.0, 41, 25)
    p = tmp_path / "seabed_grid_example.csv"
    write_grid_csv(p, xs, ys, d)
    assert is_grid_csv(p)
    g = load_grid_csv(p)
    assert np.array_equal(g.grid.xs, xs) and np.array_equal(g.grid.ys, ys)
    assert np.array_equal(g.grid.depths, d)
    assert 10.0 < g.slope_deg_max < 12.0
    # shuffled rows, comments, blank lines and spaces
    lines = p.read_text().splitlines()
    rows = lines[1:]
    np.random.default_rng(0).shuffle(rows)
    q = tmp_path / "shuffled.csv"
    q.write_text("# a comment\n\n x , y , depth \n" + "\n".join(rows) + "\n# end\n")
    g2 = make_seabed2d(str(q))
    assert g2.kind == "grid" and np.array_equal(g2.grid.depths, d)
    # a 1-D x,depth CSV is not a grid CSV: make_seabed2d extrudes it
    r = tmp_path / "profile.csv"
    r.write_text("x,depth\n0,20\n10,22\n")
    assert not is_grid_csv(r) and not is_grid_csv(tmp_path / "missing.csv")
    assert make_seabed2d(str(r)).depth(5.0, 1e3) == 21.0


_GOOD = ["x,y,depth", "0,0,20", "0,5,21", "10,0,22", "10,5,23"]


def _bad(tmp_path: Path, lines: list[str]) -> list[str]:
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(SeabedError) as e:
        load_grid_csv(p)
    return str(e.value).splitlines()


@pytest.mark.parametrize(("edit", "line", "msg"), [
    (lambda ls: ["x,depth,y"] + ls[1:], 1, "header is 'x,depth,y'; expected 'x,y,depth'"),
    (lambda ls: ls[:2] + ["0,5"] + ls[3:], 3, "2 fields in '0,5'; expected x,y,depth"),
    (lambda ls: ls[:2] + ["0,5,deep"] + ls[3:], 3, "is not three numbers"),
    (lambda ls: ls[:2] + ["0,5,nan"] + ls[3:], 3, "is not finite"),
    (lambda ls: ls[:2] + ["inf,5,21"] + ls[3:], 3, "is not finite"),
    (lambda ls: ls[:2] + ["0,5,0"] + ls[3:], 3, "depth 0 m is not > 0"),
    (lambda ls: ls[:2] + ["0,5,1e308"] + ls[3:], 3, "deeper than the deepest ocean"),
    (lambda ls: ls + ["0.0,5.0,21"], 6, "duplicate point x = 0, y = 5 m (first on line 3)"),
])
def test_grid_csv_each_problem_one_line(tmp_path: Path, edit, line: int, msg: str) -> None:
    lines = edit(list(_GOOD))
    got = _bad(tmp_path, lines)
    assert got[0].startswith(f"{tmp_path / 'bad.csv'}:{line}: ")
    assert msg in got[0]
    # a broken row also leaves its grid point missing (reported on its own line)
    assert len(got) <= 2


def test_grid_csv_missing_point_too_few_no_header_unreadable(tmp_path: Path) -> None:
    got = _bad(tmp_path, _GOOD[:3] + _GOOD[4:])
    assert got == [f"{tmp_path / 'bad.csv'}: grid point x = 10, y = 0 m is missing (the points' "
                   "2 x by 2 y values must all be present)"]
    got = _bad(tmp_path, ["x,y,depth", "0,0,20", "10,0,22"])
    assert len(got) == 1 and "2 point(s) with 2 distinct x and 1 distinct y" in got[0]
    assert "at least 2 x 2" in got[0]
    got = _bad(tmp_path, [])
    assert len(got) == 1 and "no header; expected 'x,y,depth'" in got[0]
    got = _bad(tmp_path, ["x,y,depth"])
    assert len(got) == 1 and "0 point(s)" in got[0]
    with pytest.raises(SeabedError, match="cannot read the seabed file") as e:
        load_grid_csv(tmp_path / "nope.csv")
    assert len(str(e.value).splitlines()) == 1


def test_grid_csv_all_problems_and_the_missing_cap(tmp_path: Path) -> None:
    got = _bad(tmp_path, ["x,y,depth", "0,0,20", "0,0,20", "0,5,abc", "10,0,-1", "10,5,23"])
    assert len(got) == 3 + 2  # duplicate, non-number, depth <= 0; then (0, 5), (10, 0) missing
    assert ":3: duplicate" in got[0] and ":4: " in got[1] and ":5: " in got[2]
    # a scatter, not a grid: the first MAX_LISTED_MISSING missing points, then a count
    rows = ["x,y,depth"] + [f"{i},{i},20" for i in range(6)]
    got = _bad(tmp_path, rows)
    assert len(got) == MAX_LISTED_MISSING + 1
    assert got[-1].endswith(f"and {36 - 6 - MAX_LISTED_MISSING} more grid points are missing")


# ---- NetCDF (xarray is optional) ------------------------------------------------------------------

def test_netcdf_needs_xarray(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "xarray", None)  # import xarray -> ImportError
    with pytest.raises(SeabedError) as e:
        make_seabed2d(str(tmp_path / "bathy.nc"))
    assert str(e.value) == "reading NetCDF needs xarray: pip install xarray"


class _FakeDA:
    """The few DataArray members load_grid_netcdf uses (dims, ndim, name, values,
    transpose, [dim].values), for a test without xarray."""

    def __init__(self, name: str, dims: tuple[str, ...], values: np.ndarray,
                 coords: dict[str, np.ndarray]) -> None:
        self.name, self.dims, self.values, self.coords = name, dims, values, coords
        self.ndim = values.ndim

    def transpose(self, *dims: str) -> _FakeDA:
        order = [self.dims.index(d) for d in dims]
        return _FakeDA(self.name, tuple(dims), np.transpose(self.values, order), self.coords)

    def __getitem__(self, dim: str) -> types.SimpleNamespace:
        return types.SimpleNamespace(values=self.coords[dim])


def test_netcdf_reader_logic_with_a_stand_in(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    xs, ys, d = example_grid()
    # CF order (northing, easting) with a descending first axis and no variable named depth
    da = _FakeDA("elevation_down", ("northing", "easting"), d.T[::-1, :].copy(),
                 {"northing": ys[::-1].copy(), "easting": xs})
    ds = types.SimpleNamespace(data_vars={"crs": _FakeDA("crs", (), np.array(0.0), {}),
                                          "elevation_down": da})
    fake = types.SimpleNamespace(load_dataset=lambda p: ds)
    monkeypatch.setitem(sys.modules, "xarray", fake)
    g = load_grid_netcdf(tmp_path / "b.nc")
    assert np.array_equal(g.grid.xs, xs) and np.array_equal(g.grid.ys, ys)
    assert np.array_equal(g.grid.depths, d)
    # a "depth" variable with dims named x, y in (x, y) order
    ds2 = _Mapping({"depth": _FakeDA("depth", ("x", "y"), d, {"x": xs, "y": ys})})
    fake.load_dataset = lambda p: ds2
    assert np.array_equal(load_grid_netcdf(tmp_path / "c.nc").grid.depths, d)


class _Mapping:
    def __init__(self, data_vars: dict) -> None:
        self.data_vars = data_vars

    def __getitem__(self, k: str) -> _FakeDA:
        return self.data_vars[k]


# ---- beam geometry ------------------------------------------------------------------------------

def test_beam_direction3_reduces_to_beam_direction_bit_for_bit() -> None:
    for th in (-0.6, -0.2, 0.0, 0.05, 0.3, 1.0):
        for b in DEFAULT_BEAMS:
            dx, dy, dz = beam_direction3(0.0, th, 0.0, b)
            assert (dx, dz) == beam_direction(th, b)
            assert dy == pytest.approx(math.sin(b.tilt_rad) * math.sin(b.azimuth_rad), abs=1e-15)


def test_beam_direction3_is_a_rotation() -> None:
    rng = np.random.default_rng(1)
    for phi, th, psi in rng.uniform(-1.0, 1.0, (20, 3)).tolist():
        cf, sf, ct, st, cp, sp = (math.cos(phi), math.sin(phi), math.cos(th), math.sin(th),
                                  math.cos(psi), math.sin(psi))
        R = np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                      [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                      [-st, ct * sf, ct * cf]])  # Fossen (2.18)
        for b in DEFAULT_BEAMS:
            sb = math.sin(b.tilt_rad)
            u = np.array([sb * math.cos(b.azimuth_rad), sb * math.sin(b.azimuth_rad),
                          math.cos(b.tilt_rad)])
            np.testing.assert_allclose(beam_direction3(phi, th, psi, b), R @ u, atol=1e-15)
    # yaw 90 deg turns the fore beam east, roll 90 deg (starboard down) the altimeter west
    dx, dy, dz = beam_direction3(0.0, 0.0, math.pi / 2, FORE)
    assert (dx, dy, dz) == pytest.approx((0.0, math.sin(JANUS), math.cos(JANUS)), abs=1e-15)
    assert beam_direction3(math.pi / 2, 0.0, 0.0, ALT) == pytest.approx((0.0, -1.0, 0.0),
                                                                        abs=1e-15)


@pytest.mark.parametrize("name", FAMILIES + ("slope20",))
def test_cast3_equals_cast_over_extruded_families(name: str) -> None:
    s1 = make_seabed(name)
    s2 = Seabed2D.from_profile(s1)
    n = 0
    for x in (0.0, 37.0, 49.5, 62.0, 119.9, 150.0):
        for z in (18.0, 21.5, 23.9):
            for th in (-0.35, -0.1, 0.0, 0.12, 0.4):
                for b in DEFAULT_BEAMS:
                    r1 = cast(s1, x, z, th, b)
                    assert cast3(s2, x, -4.2, z, 0.0, th, 0.0, b) == r1
                    n += r1 is not None
    assert n > 300


def test_cast3_conventions() -> None:
    f = make_seabed2d("flat2d")
    assert cast3(f, 0.0, 0.0, 25.0, 0.0, 0.0, 0.0, ALT) == 0.0  # at the bottom
    assert cast3(f, 0.0, 0.0, 26.0, 0.3, 0.0, 0.0, FORE) == 0.0  # below it
    assert cast3(f, 0.0, 0.0, 20.0, 0.0, -1.2, 0.0, AFT) is None  # nose down 69 deg: aft up
    assert cast3(f, 0.0, 0.0, 20.0, 1.2, 0.0, 0.0, PORT) is None  # port beam points up
    assert cast3(f, 0.0, 0.0, -40.0, 0.0, 0.0, 0.0, FORE) is None  # 65 m to go, r_max 50 m
    alt = cast3(f, 0.0, 0.0, -40.0, 0.0, 0.0, 0.0, ALT)
    assert alt == pytest.approx(65.0, abs=TOL)


def test_cross_slope_starboard_and_port_see_different_ranges() -> None:
    a = math.radians(8.0)  # b(x, y) = 25 - y tan a: shallower to the east (starboard)
    p = Seabed2D.from_grid([-500.0, 500.0], [-100.0, 100.0],
                           [[25.0 + 100 * math.tan(a), 25.0 - 100 * math.tan(a)]] * 2)
    H, sb, cb = 5.0, math.sin(JANUS), math.cos(JANUS)
    r = {b.ident: cast3(p, 10.0, 0.0, 20.0, 0.0, 0.0, 0.0, b) for b in DEFAULT_BEAMS}
    assert r[STBD.ident] == pytest.approx(H / (cb + sb * math.tan(a)), abs=TOL)
    assert r[PORT.ident] == pytest.approx(H / (cb - sb * math.tan(a)), abs=TOL)
    assert r[PORT.ident] - r[STBD.ident] > 0.5
    for b in (FORE, AFT):
        assert r[b.ident] == pytest.approx(H / cb, abs=TOL)
    assert r[ALT.ident] == pytest.approx(H, abs=TOL)
    # yawed 90 deg (heading east) the fore beam looks up the slope, the aft beam down it
    assert cast3(p, 10.0, 0.0, 20.0, 0.0, 0.0, math.pi / 2, FORE) == pytest.approx(
        r[STBD.ident], abs=TOL)
    assert cast3(p, 10.0, 0.0, 20.0, 0.0, 0.0, math.pi / 2, AFT) == pytest.approx(
        r[PORT.ident], abs=TOL)
    # rolled port down by the slope angle the altimeter lies along the plane's normal: the
    # perpendicular distance H cos a
    assert cast3(p, 10.0, 0.0, 20.0, -a, 0.0, 0.0, ALT) == pytest.approx(H * math.cos(a),
                                                                          abs=TOL)


@pytest.mark.parametrize("phi", [-0.3, -0.1, 0.05, 0.2, 0.4])
def test_roll_over_a_flat_bottom(phi: float) -> None:
    f = make_seabed2d("flat2d")
    H = 5.0
    r = {b.ident: cast3(f, 3.0, -8.0, 25.0 - H, phi, 0.0, 0.7, b) for b in DEFAULT_BEAMS}
    assert r[STBD.ident] == pytest.approx(H / math.cos(JANUS - phi), abs=TOL)
    assert r[PORT.ident] == pytest.approx(H / math.cos(JANUS + phi), abs=TOL)
    for b in (FORE, AFT):
        assert r[b.ident] == pytest.approx(H / (math.cos(JANUS) * math.cos(phi)), abs=TOL)
    assert r[ALT.ident] == pytest.approx(H / math.cos(phi), abs=TOL)


def test_cast3_over_a_grid_lands_on_the_surface() -> None:
    xs, ys, d = example_grid()
    g = Seabed2D.from_grid(xs, ys, d)
    rng = np.random.default_rng(5)
    for _ in range(40):
        x, y = rng.uniform(0.0, 200.0), rng.uniform(-60.0, 60.0)
        phi, th, psi = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0)
        z = g.depth(x, y) - rng.uniform(2.0, 15.0)
        for b in DEFAULT_BEAMS:
            r = cast3(g, x, y, z, phi, th, psi, b)
            assert r is not None
            dx, dy, dz = beam_direction3(phi, th, psi, b)
            assert z + dz * r - g.depth(x + dx * r, y + dy * r) == pytest.approx(0.0, abs=1e-6)
            # nothing above the surface before the hit, sampled finer than the march
            rr = np.arange(0.0, r - TOL, MARCH_STEP_M / 4)
            assert np.all(z + dz * rr < g.depth_array(x + dx * rr, y + dy * rr))


# ---- the reading stream ---------------------------------------------------------------------------

def _trajectory(n: int) -> list[tuple[float, float, float]]:
    k = np.arange(n) * 0.05
    return list(zip((1.5 * k).tolist(), (21.0 + 1.5 * np.sin(k / 3)).tolist(),
                    (0.15 * np.sin(k)).tolist(), strict=True))


@pytest.mark.parametrize("model", [
    RangeSensorModel(),
    dataclasses.replace(ARDUSUB_OUTLIERS, dropout_p=0.1, latency_s=0.12, seed=7,
                        lost=((3.0, 4.5),)),
    RangeSensorModel(noise_sd_m=0.3, altimeter=False, rate_hz_dvl=20.0, rate_hz_alt=20.0),
])
def test_stream3_equals_stream_over_an_extruded_seabed(model: RangeSensorModel) -> None:
    s1 = make_seabed("rough", seed=3)
    h = 0.05
    a, b = model.stream(s1, h), stream3(model, Seabed2D.from_profile(s1), h)
    assert isinstance(b, RangeStream3)
    out1, out3 = [], []
    for k, (x, z, th) in enumerate(_trajectory(200)):
        out1 += a(k * h, x, z, th)
        out3 += b(k * h, x, 12.5, z, 0.0, th, 0.0)
    assert len(out1) > 300
    assert out3 == out1
    assert any(r.range_m is None for r in out1) == (model.dropout_p > 0)


def test_stream3_roll_and_errors() -> None:
    h = 0.1
    s = stream3(RangeSensorModel(), make_seabed2d("flat2d"), h)
    out = {r.ident: r.range_m for r in s(0.0, 0.0, 0.0, 20.0, 0.25, 0.0, 0.0)}
    assert out[STBD.ident] == pytest.approx(5.0 / math.cos(JANUS - 0.25), abs=TOL)
    assert out[PORT.ident] == pytest.approx(5.0 / math.cos(JANUS + 0.25), abs=TOL)
    with pytest.raises(ValueError, match="earlier"):
        s(-1.0, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="above the control rate"):
        stream3(RangeSensorModel(rate_hz_alt=50.0), make_seabed2d("flat2d"), 0.1)


def test_seabed_keeps_its_1d_type() -> None:
    # the extrusion wraps the very object: no copy, so names and slopes are the 1-D ones
    s1 = make_seabed("ridge")
    assert Seabed2D.from_profile(s1).profile is s1 and isinstance(s1, Seabed)
