"""autopilot/track_export.py: the dive's track as GeoJSON (RFC 7946) and KML 2.2."""

from __future__ import annotations

import json
import math
import pathlib
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from autopilot.mission_files import read_qgc_plan, read_wpl
from autopilot.track_export import (
    KML_NAMESPACE,
    MAX_TRACK_POINTS,
    track_geojson,
    track_kml,
    write_geojson,
)

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
NS = {"k": KML_NAMESPACE}


def _dive(n: int = 600) -> tuple[np.ndarray, ...]:
    """A dive off the fjord's shore: 0.1 s samples heading north-east, depth 0 -> 30 m."""
    t = np.arange(n) * 0.1
    lat = 59.0 + 1e-6 * t
    lon = 10.5 + 2e-6 * t
    depth = np.minimum(30.0, 0.5 * t)
    alt = 20.0 - 0.1 * t
    return lat, lon, depth, alt, t


def _strict_json(text: str):
    def no_constant(name: str):
        raise AssertionError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=no_constant)


def test_geojson_is_an_rfc7946_feature_collection() -> None:
    lat, lon, depth, alt, t = _dive()
    wps = read_wpl((DATA / "survey.waypoints").read_text())
    fc = track_geojson(lat, lon, depth, alt, t, waypoints=wps, properties={"vehicle": "REMUS"})
    fc = _strict_json(json.dumps(fc, allow_nan=False))          # plain JSON, no NaN in it
    assert fc["type"] == "FeatureCollection" and "crs" not in fc
    track, *points = fc["features"]
    for f in fc["features"]:
        assert set(f) >= {"type", "geometry", "properties"} and f["type"] == "Feature"
    geom = track["geometry"]
    assert geom["type"] == "LineString" and len(geom["coordinates"]) == len(t)
    c = np.array(geom["coordinates"])
    assert c.shape == (len(t), 3)
    np.testing.assert_allclose(c[:, 0], lon, atol=6e-8)           # [longitude, latitude, elev]
    np.testing.assert_allclose(c[:, 1], lat, atol=6e-8)
    np.testing.assert_allclose(c[:, 2], -depth, atol=6e-4)        # elevation = -depth
    assert c[0, 2] == 0.0 and math.copysign(1.0, c[0, 2]) == 1.0   # not -0.0
    assert track["bbox"] == [c[:, 0].min(), c[:, 1].min(), c[:, 2].min(),
                             c[:, 0].max(), c[:, 1].max(), c[:, 2].max()]
    p = track["properties"]
    assert p["kind"] == "track" and p["vehicle"] == "REMUS"
    assert (p["n_samples"], p["n_points"], p["n_dropped_nonfinite"], p["decimated"]) == \
        (len(t), len(t), 0, False)
    assert p["t_s"] == pytest.approx(t.tolist()) and p["altitude_m"] == pytest.approx(alt)
    assert (p["t_start_s"], p["t_end_s"]) == (0.0, pytest.approx(t[-1]))
    assert (p["depth_max_m"], p["depth_min_m"]) == (pytest.approx(depth.max()), 0.0)
    assert p["altitude_min_m"] == pytest.approx(alt.min())
    assert {"coordinates", "elevation", "t_s", "altitude_m"} <= set(p["units"])
    assert "WGS 84 ellipsoid" in p["vertical_reference"]
    assert len(points) == 10                                  # home, 8 waypoints, NAV_LAND
    for w, f in zip(wps, points, strict=True):
        assert f["geometry"] == {"type": "Point", "coordinates": [w.y / 1e7, w.x / 1e7]}
        assert f["properties"]["seq"] == w.seq and f["properties"]["command"] == w.command
    assert points[0]["properties"]["kind"] == "home"
    assert points[1]["properties"]["z_reference"] == "above terrain (the seabed)"
    assert points[1]["properties"]["command_name"] == "MAV_CMD_NAV_WAYPOINT"


def test_waypoints_without_position_are_skipped() -> None:
    items = read_qgc_plan((DATA / "survey.plan").read_text())
    fc = track_geojson(*_dive(10), waypoints=items)
    seqs = [f["properties"]["seq"] for f in fc["features"][1:]]
    assert seqs == [it.seq for it in items if it.command == 16]     # no 178, 206, 20 points
    with pytest.raises(ValueError, match=r"^waypoints\[1\]: not a mission item"):
        track_geojson(*_dive(10), waypoints=[items[0], (1, 2)])
    with pytest.raises(ValueError, match=r"^waypoints\[0\]: x, y = 2000000000"):
        track_geojson(*_dive(10), waypoints=[items[0]._replace(x=2_000_000_000)])


def test_nonfinite_samples_are_dropped_and_counted(tmp_path: pathlib.Path) -> None:
    lat, lon, depth, alt, t = _dive(20)
    lat[0] = np.nan
    lon[5] = np.inf
    depth[7] = -np.inf
    t[19] = np.nan
    alt[3] = np.nan                                      # no altitude: still placed
    fc = track_geojson(lat, lon, depth, alt, t, properties={"note": math.nan})
    p = fc["features"][0]["properties"]
    assert (p["n_samples"], p["n_dropped_nonfinite"], p["n_points"]) == (20, 4, 16)
    coords = fc["features"][0]["geometry"]["coordinates"]
    assert coords[0][1] == pytest.approx(lat[1]) and coords[-1][1] == pytest.approx(lat[18])
    assert p["altitude_m"][2] is None and p["t_s"][0] == pytest.approx(0.1)
    assert (p["t_start_s"], p["t_end_s"]) == (pytest.approx(0.1), pytest.approx(1.8))
    path = tmp_path / "dive.geojson"
    write_geojson(path, fc)
    back = _strict_json(path.read_text())
    assert back["features"][0]["properties"]["note"] is None
    assert back["features"][0]["properties"]["altitude_m"][2] is None
    alt[:] = np.nan
    fc = track_geojson(lat, lon, depth, alt, t)
    assert fc["features"][0]["properties"]["altitude_min_m"] is None


def test_write_geojson_makes_numpy_and_nan_plain_json(tmp_path: pathlib.Path) -> None:
    fc = track_geojson(*_dive(5), properties={"gain": np.float32(0.5), "ids": np.arange(3),
                                              "bad": [np.nan, np.inf, 1.0]})
    path = tmp_path / "a.geojson"
    write_geojson(path, fc)
    p = _strict_json(path.read_text(encoding="utf-8"))["features"][0]["properties"]
    assert (p["gain"], p["ids"], p["bad"]) == (0.5, [0, 1, 2], [None, None, 1.0])
    with pytest.raises(TypeError):
        write_geojson(tmp_path / "b.geojson", {"type": "FeatureCollection", "x": object()})


def test_decimation_keeps_first_and_last() -> None:
    lat, lon, depth, alt, t = _dive(12001)
    fc = track_geojson(lat, lon, depth, alt, t)
    f = fc["features"][0]
    coords, p = f["geometry"]["coordinates"], f["properties"]
    assert len(coords) == MAX_TRACK_POINTS == p["n_points"] and p["decimated"] is True
    assert p["n_samples"] == 12001
    assert p["t_s"][0] == 0.0 and p["t_s"][-1] == pytest.approx(1200.0)
    assert coords[-1][1] == pytest.approx(lat[-1])
    assert np.all(np.diff(p["t_s"]) > 0)
    steps = np.diff(np.round(np.array(p["t_s"]) * 10).astype(int))
    assert steps.min() >= 2 and steps.max() <= 3                    # evenly spread
    assert p["depth_max_m"] == 30.0                                  # over every sample
    small = track_geojson(lat, lon, depth, alt, t, max_points=2)["features"][0]
    assert [c[1] for c in small["geometry"]["coordinates"]] == \
        [pytest.approx(lat[0]), pytest.approx(lat[-1])]
    whole = track_geojson(*_dive(MAX_TRACK_POINTS))["features"][0]["properties"]
    assert (whole["n_points"], whole["decimated"]) == (MAX_TRACK_POINTS, False)


def test_fewer_than_two_points_give_no_geometry() -> None:
    lat, lon, depth, alt, t = _dive(3)
    lat[1:] = np.nan
    f = track_geojson(lat, lon, depth, alt, t)["features"][0]
    assert f["geometry"] is None and "bbox" not in f and f["properties"]["n_points"] == 1
    empty = track_geojson([], [], [], [], [])["features"][0]
    assert empty["geometry"] is None and empty["properties"]["t_start_s"] is None
    root = ET.fromstring(track_kml(lat, lon, depth, alt, t))
    assert root.find(".//k:LineString", NS) is None
    assert root.find(".//k:Placemark/k:name", NS).text == "track"


def test_bbox_is_left_out_across_the_antimeridian() -> None:
    lat, lon, depth, alt, t = _dive(4)
    lon[:] = [179.9999, 179.99995, -179.99995, -179.9999]
    f = track_geojson(lat, lon, depth, alt, t)["features"][0]
    assert "bbox" not in f and len(f["geometry"]["coordinates"]) == 4


@pytest.mark.parametrize(("args", "kw", "what"), [
    ((np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(3), np.zeros(3)), {},
     "the sample arrays differ in length: lat_deg 3, lon_deg 4, depth_m 3, altitude_m 3, t_s 3"),
    ((np.zeros(3),) * 4 + (np.zeros(2),), {}, "t_s 2"),
    ((np.zeros((3, 2)),) + (np.zeros(3),) * 4, {}, "lat_deg: 2-D"),
    ((["a", "b"],) + (np.zeros(2),) * 4, {}, "lat_deg: not an array of numbers"),
    ((np.array([59.0, 590000000.0]),) + (np.zeros(2),) * 4, {},
     "lat_deg[1] = 590000000.0 outside [-90, 90]"),
    ((np.zeros(2), np.array([0.0, 200.0])) + (np.zeros(2),) * 3, {},
     "lon_deg[1] = 200.0 outside [-180, 180]"),
    ((np.zeros(2),) * 5, {"max_points": 1}, "max_points = 1"),
    ((np.zeros(2),) * 5, {"properties": {"n_points": 3}}, "'n_points' is one of the track's"),
])
def test_refusals_are_one_line_value_errors(args, kw, what: str) -> None:
    for fn in (track_geojson, track_kml):
        with pytest.raises(ValueError) as ei:
            fn(*args, **kw)
        assert what in str(ei.value) and "\n" not in str(ei.value), str(ei.value)


def test_kml_parses_and_holds_the_track() -> None:
    lat, lon, depth, alt, t = _dive(12001)
    lat[10] = np.nan
    wps = read_wpl((DATA / "survey.waypoints").read_text())
    text = track_kml(lat, lon, depth, alt, t, waypoints=wps, name="dive 3 <fjord> & co",
                     properties={"vehicle": "REMUS 100", "gain": math.nan})
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n')
    root = ET.fromstring(text.encode())
    assert root.tag == f"{{{KML_NAMESPACE}}}kml"
    doc = root.find("k:Document", NS)
    assert doc.find("k:name", NS).text == "dive 3 <fjord> & co"
    track = doc.find("k:Placemark", NS)
    ls = track.find("k:LineString", NS)
    assert ls.find("k:altitudeMode", NS).text == "absolute"
    tuples = ls.find("k:coordinates", NS).text.split()
    assert len(tuples) == MAX_TRACK_POINTS
    first = [float(v) for v in tuples[0].split(",")]
    last = [float(v) for v in tuples[-1].split(",")]
    assert first == [pytest.approx(lon[0]), pytest.approx(lat[0]), 0.0]     # lon,lat,elev
    assert last == [pytest.approx(lon[-1]), pytest.approx(lat[-1]), -30.0]
    data = {d.get("name"): d.find("k:value", NS).text
            for d in track.findall("k:ExtendedData/k:Data", NS)}
    assert (data["n_samples"], data["n_dropped_nonfinite"], data["decimated"]) == \
        ("12001", "1", "true")
    assert data["vehicle"] == "REMUS 100" and data["gain"] == "null"
    assert "t_s" not in data
    folder = doc.find("k:Folder", NS)
    assert folder.find("k:name", NS).text == "waypoints"
    marks = folder.findall("k:Placemark", NS)
    assert len(marks) == len(wps)
    assert [m.find("k:name", NS).text for m in marks][:2] == ["home", "WP 1"]
    lon1, lat1 = (float(v) for v in marks[1].find("k:Point/k:coordinates", NS).text.split(","))
    assert (lon1, lat1) == (pytest.approx(wps[1].y / 1e7), pytest.approx(wps[1].x / 1e7))
    # the same placed samples and decimation as the GeoJSON
    fc = track_geojson(lat, lon, depth, alt, t)
    gj = fc["features"][0]["geometry"]["coordinates"]
    assert [[float(v) for v in s.split(",")] for s in tuples[::500]] == \
        [pytest.approx(c, abs=1e-9) for c in gj[::500]]
