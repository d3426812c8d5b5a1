"""autopilot.geodetic against pyproj (issue 25, item 1): geodetic <-> ECEF against EPSG:4979 ->
EPSG:4978, geodetic <-> local NED against PROJ's ``cart`` + ``topocentric`` pipeline (ENU, turned
to NED here), at origins on the equator, at 45 N, 60 S, across the dateline and near the pole's
bound, for points up to 50 km away and 0-6000 m deep: agreement within 1 mm. And every refusal
of make_origin, degE7 and the conversions."""

from __future__ import annotations

import ast
import math
import pathlib

import numpy as np
import pytest

pyproj = pytest.importorskip("pyproj")

from autopilot import geodetic as g  # noqa: E402
from autopilot.geodetic import GeoOrigin, make_origin  # noqa: E402

TOL_M = 1.0e-3
#: origins (lat, lon, alt): the equator, 45 N, 60 S, either side of the dateline, the
#: latitude bound, a deep and a high one
ORIGINS = [(0.0, 0.0, 0.0), (45.0, 7.0, 0.0), (-60.0, -70.5, 0.0), (0.3, 179.99, 0.0),
           (-12.0, -179.99, 25.0), (89.9, 30.0, 0.0), (-89.9, -100.0, 0.0),
           (35.5, 140.0, -11000.0), (10.0, -45.0, 9000.0)]
RANGES_M = [0.0, 1.0, 100.0, 1.0e3, 1.0e4, 5.0e4]
BEARINGS_DEG = list(range(0, 360, 30))
DEPTHS_M = [0.0, 1.0, 10.0, 1000.0, 6000.0, -100.0]


def _grid() -> np.ndarray:
    """(n, e, d) [m]: every range x bearing x depth."""
    pts = [(r * math.cos(math.radians(b)), r * math.sin(math.radians(b)), d)
           for r in RANGES_M for b in BEARINGS_DEG for d in DEPTHS_M]
    return np.array(pts)


def _topocentric(o: GeoOrigin):
    return pyproj.Transformer.from_pipeline(
        "+proj=pipeline +step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={o.lat_deg!r} +lon_0={o.lon_deg!r} "
        f"+h_0={o.alt_m!r}")


def _metres(lat_a, lon_a, h_a, lat_b, lon_b, h_b) -> float:
    """An upper bound of the distance [m] between two nearby geodetic points."""
    dlon = (lon_a - lon_b + 180.0) % 360.0 - 180.0
    return (abs(lat_a - lat_b) * 111_700.0
            + abs(dlon) * 111_700.0 * math.cos(math.radians(lat_a)) + abs(h_a - h_b))


TO_ECEF = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)


def test_geodetic_to_ecef_and_back_against_epsg_4978() -> None:
    rng = np.random.default_rng(25)
    n = 3000
    lat = np.concatenate([rng.uniform(-90.0, 90.0, n), [90.0, -90.0, 0.0, 89.999, -45.0]])
    lon = np.concatenate([rng.uniform(-180.0, 180.0, n), [0.0, 123.0, -180.0, 179.9999, 180.0]])
    h = np.concatenate([rng.uniform(-12000.0, 10000.0, n), [0.0, -6000.0, 0.0, 100.0, -11000.0]])
    xs, ys, zs = TO_ECEF.transform(lon, lat, h)
    worst_fwd = worst_inv = 0.0
    for i in range(lat.size):
        x, y, z = g.geodetic_to_ecef(float(lat[i]), float(lon[i]), float(h[i]))
        worst_fwd = max(worst_fwd, math.dist((x, y, z), (xs[i], ys[i], zs[i])))
        la, lo, hh = g.ecef_to_geodetic(float(xs[i]), float(ys[i]), float(zs[i]))
        assert -180.0 <= lo < 180.0
        worst_inv = max(worst_inv, _metres(la, lo, hh, lat[i], lon[i], h[i]))
    assert worst_fwd < 1.0e-6, worst_fwd
    assert worst_inv < 1.0e-6, worst_inv


@pytest.mark.parametrize("lat0,lon0,alt0", ORIGINS)
def test_ned_against_pyproj_topocentric(lat0: float, lon0: float, alt0: float) -> None:
    o = make_origin(lat0, lon0, alt0)
    tf = _topocentric(o)
    ned = _grid()
    # pyproj: NED -> geodetic (the inverse of cart + topocentric; ENU in)
    lon_p, lat_p, h_p = tf.transform(ned[:, 1], ned[:, 0], -ned[:, 2], direction="INVERSE")
    worst_geo = worst_ned = worst_trip = 0.0
    for i, (n, e, d) in enumerate(ned):
        lat, lon, h = g.ned_to_geodetic(o, n, e, d)
        assert -180.0 <= lon < 180.0, lon
        worst_geo = max(worst_geo, _metres(lat, lon, h, lat_p[i], lon_p[i], h_p[i]))
        back = g.geodetic_to_ned(o, lat, lon, h)
        worst_trip = max(worst_trip, math.dist(back, (n, e, d)))
    # pyproj: geodetic -> NED, from pyproj's own geodetic points
    e_p, n_p, u_p = tf.transform(lon_p, lat_p, h_p)
    for i in range(ned.shape[0]):
        mine = g.geodetic_to_ned(o, float(lat_p[i]), float(lon_p[i]), float(h_p[i]))
        worst_ned = max(worst_ned, math.dist(mine, (n_p[i], e_p[i], -u_p[i])))
    assert worst_geo < TOL_M, worst_geo
    assert worst_ned < TOL_M, worst_ned
    assert worst_trip < 1.0e-6, worst_trip


def test_the_origin_is_the_origin() -> None:
    for lat0, lon0, alt0 in ORIGINS:
        o = make_origin(lat0, lon0, alt0)
        lat, lon, h = g.ned_to_geodetic(o, 0.0, 0.0, 0.0)
        assert _metres(lat, lon, h, lat0, lon0, alt0) < 1.0e-6
        assert max(map(abs, g.geodetic_to_ned(o, lat0, lon0, alt0))) < 1.0e-6
        # straight down is down: the depth only changes the height
        lat, lon, h = g.ned_to_geodetic(o, 0.0, 0.0, 6000.0)
        assert _metres(lat, lon, h, lat0, lon0, alt0 - 6000.0) < 1.0e-6


def test_across_the_dateline() -> None:
    o = make_origin(0.3, 179.99, 0.0)
    lat, lon, _ = g.ned_to_geodetic(o, 0.0, 5000.0, 0.0)  # 5 km east: across 180
    assert -180.0 <= lon < -179.9, lon
    lat, lon, _ = g.ned_to_geodetic(o, 0.0, -5000.0, 0.0)
    assert 179.9 < lon < 179.99, lon
    # a point given east of the dateline, or as lon + 360, is the same point
    a = g.geodetic_to_ned(o, 0.31, -179.97, 0.0)
    b = g.geodetic_to_ned(o, 0.31, 180.03, 0.0)
    assert math.dist(a, b) < 1.0e-6
    assert 0.0 < a[1] < 5000.0 and 0.0 < a[0]
    # east of the dateline on the origin's side
    o2 = make_origin(-12.0, -179.99, 0.0)
    _, lon, _ = g.ned_to_geodetic(o2, 0.0, -50_000.0, 3000.0)
    assert 179.0 < lon < 180.0, lon


def test_longitude_wrap() -> None:
    assert g.wrap_lon_deg(180.0) == -180.0
    assert g.wrap_lon_deg(-180.0) == -180.0
    assert g.wrap_lon_deg(540.0) == -180.0
    assert g.wrap_lon_deg(190.0) == pytest.approx(-170.0)
    assert g.wrap_lon_deg(-190.0) == pytest.approx(170.0)
    assert g.wrap_lon_deg(-1e-300) == -1e-300
    assert g.wrap_lon_deg(-180.0 - 1e-13) == pytest.approx(180.0 - 1e-13, abs=1e-14)
    assert g.wrap_lon_deg(-180.0 - 1e-13) < 180.0
    for x in (-180.0 - 1e-14, 180.0, 359.999999999, -1e6, 1e6 + 0.5, 7.25e20):
        assert -180.0 <= g.wrap_lon_deg(x) < 180.0, x
    assert make_origin(10.0, 180.0).lon_deg == -180.0
    with pytest.raises(ValueError):
        g.wrap_lon_deg(math.inf)


def test_make_origin_accepts_the_bounds_and_numbers() -> None:
    assert make_origin(45, 7) == GeoOrigin(45.0, 7.0, 0.0)
    assert type(make_origin(45, 7).lat_deg) is float
    for lat in (-89.9, 89.9, 0.0):
        for lon in (-180.0, 179.999999, 0.0):
            for alt in (-12000.0, 10000.0, 0.0):
                o = make_origin(lat, lon, alt)
                assert (o.lat_deg, o.alt_m) == (lat, alt)
    assert make_origin(np.float64(1.5), np.float32(2.5), np.int64(3)) == GeoOrigin(1.5, 2.5, 3.0)


@pytest.mark.parametrize("args,words", [
    ((math.nan, 0.0), "latitude must be finite"),
    ((0.0, math.inf), "longitude must be finite"),
    ((0.0, 0.0, -math.inf), "altitude must be finite"),
    ((90.5, 0.0), "outside [-90, 90]"),
    ((-91.0, 0.0), "outside [-90, 90]"),
    ((89.95, 0.0), "degenerate near the poles"),
    ((-90.0, 0.0), "degenerate near the poles"),
    ((0.0, 180.0001), "outside [-180, 180]"),
    ((0.0, -181.0), "outside [-180, 180]"),
    ((0.0, 0.0, 10000.5), "outside [-12000, 10000]"),
    ((0.0, 0.0, -12001.0), "outside [-12000, 10000]"),
    (("45", 0.0), "real number, not str"),
    ((True, 0.0), "real number, not bool"),
    ((0.0, False), "real number, not bool"),
    ((0.0, 0.0, None), "real number, not NoneType"),
    ((0.0, 1 + 2j), "real number, not complex"),
])
def test_make_origin_refusals(args, words: str) -> None:
    with pytest.raises(ValueError) as err:
        make_origin(*args)
    msg = str(err.value)
    assert words in msg, msg
    assert "\n" not in msg


def test_conversions_refuse_non_finite_input() -> None:
    o = make_origin(45.0, 7.0)
    bad = (math.nan, math.inf, -math.inf)
    for b in bad:
        for args in ((b, 0.0, 0.0), (0.0, b, 0.0), (0.0, 0.0, b)):
            for fn in (g.ned_to_geodetic, g.geodetic_to_ned):
                with pytest.raises(ValueError) as err:
                    fn(o, *args)
                assert "\n" not in str(err.value)
            with pytest.raises(ValueError):
                g.geodetic_to_ecef(*args)
            with pytest.raises(ValueError):
                g.ecef_to_geodetic(*(6.4e6 if a == 0.0 else a for a in args))
        # an origin built by hand, bypassing make_origin
        with pytest.raises(ValueError, match="origin latitude"):
            g.ned_to_geodetic(GeoOrigin(b, 0.0, 0.0), 1.0, 2.0, 3.0)
        with pytest.raises(ValueError, match="origin altitude"):
            g.geodetic_to_ned(GeoOrigin(0.0, 0.0, b), 1.0, 2.0, 3.0)
        with pytest.raises(ValueError):
            g.degE7(b)
    with pytest.raises(ValueError, match="outside"):
        g.geodetic_to_ned(o, 90.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="centre"):
        g.ecef_to_geodetic(1000.0, 0.0, 0.0)


def test_deg_e7() -> None:
    assert g.degE7(45.1234567) == 451234567
    assert g.degE7(-45.1234567) == -451234567
    assert g.degE7(179.99999995) == 1799999999 or g.degE7(179.99999995) == 1800000000
    assert g.degE7(1e-8) == 0 and g.degE7(6e-8) == 1 and g.degE7(-6e-8) == -1
    assert g.degE7(300.0) == 2**31 - 1 and g.degE7(-300.0) == -(2**31)
    assert g.degE7(1e300) == 2**31 - 1
    assert isinstance(g.degE7(1.0), int)
    for v in (0, 1, -1, 451234567, -1800000000, 2**31 - 1, -(2**31)):
        assert g.degE7(g.from_degE7(v)) == v
    assert g.from_degE7(451234567) == 45.1234567
    for bad in (2**31, -(2**31) - 1, 1.5, "1", True, None):
        with pytest.raises(ValueError):
            g.from_degE7(bad)
    with pytest.raises(ValueError):
        g.degE7("1")


def test_pure_standard_library() -> None:
    """The flight software must not depend on pyproj: the module imports only the standard
    library."""
    src = pathlib.Path(g.__file__).read_text()
    mods = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Import):
            mods |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module.split(".")[0])
    assert mods <= {"__future__", "functools", "math", "numbers", "typing"}, mods
