"""The dive's track for GIS tools: a GeoJSON FeatureCollection (RFC 7946) and a KML 2.2 document.

The samples are parallel 1-D arrays: latitude, longitude [deg, WGS-84], depth [m, positive
down, from the depth sensor: below the sea surface], altitude [m above the seabed; NaN: no
estimate] and time [s]. Pure formatting (json, xml.etree, numpy); :func:`write_geojson` is the
one function that touches a file.

* A sample is placed when its latitude, longitude, depth and time are finite; the others are
  dropped from the geometry and counted (``n_dropped_nonfinite``). A missing altitude does not
  drop a sample (its per-vertex altitude is null). A finite latitude outside [-90, 90] or
  longitude outside [-180, 180] is refused (degE7 or radians passed by mistake).
* The track is decimated to at most ``max_points`` (:data:`MAX_TRACK_POINTS`) vertices, evenly
  in sample index, the first and last placed samples kept (``decimated``, ``n_points``).
* Positions are ``[longitude, latitude, elevation]`` (RFC 7946 order), rounded to 1e-7 deg
  (1.1 cm) and 1 mm; elevation = -depth [m]. RFC 7946 defines the third element as the height
  above the WGS 84 ellipsoid: this one is relative to the sea surface (the depth sensor's
  zero), the geoid-ellipsoid separation (about +40 m off southern Norway) is not applied; the
  properties say so (``vertical_reference``). KML's ``altitudeMode`` "absolute" is relative to
  sea level, which this elevation is.
* Time and altitude of each vertex are the track's properties ``t_s`` and ``altitude_m``,
  arrays parallel to the coordinates (RFC 7946 positions SHOULD NOT carry more than three
  elements).
* Waypoints: mission items (anything with the fields seq, frame, command, x, y, z of
  ``autopilot.mission_files.Item``); the positioned ones (global frame, a command with a
  location: x, y in degE7) become Point features ``[longitude, latitude]`` with their seq,
  command and z (whose reference depends on the frame: ``z_reference``); the others (DO_*
  commands) are skipped.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import numpy as np

from .mission_files import command_name, positioned

__all__ = ["MAX_TRACK_POINTS", "KML_NAMESPACE", "track_geojson", "write_geojson", "track_kml"]

#: the most vertices the track's LineString gets
MAX_TRACK_POINTS = 5000
KML_NAMESPACE = "http://www.opengis.net/kml/2.2"
_VERTICAL_REFERENCE = ("elevation = -depth: metres above the sea surface (the depth sensor's "
                       "zero), not above the WGS 84 ellipsoid")
_UNITS = {
    "coordinates": "[longitude deg, latitude deg, elevation m] (WGS-84)",
    "elevation": "m, positive up, = -depth",
    "t_s": "s",
    "altitude_m": "m above the seabed (null: no estimate)",
    "depth_max_m": "m, positive down",
    "depth_min_m": "m, positive down",
    "altitude_min_m": "m above the seabed",
}
_Z_REFERENCE = {0: "above mean sea level", 5: "above mean sea level", 3: "above home",
                6: "above home", 10: "above terrain (the seabed)",
                11: "above terrain (the seabed)"}


class _Track(NamedTuple):
    """The placed (finite) samples, decimated, and the figures over all placed samples."""

    lon: list[float]
    lat: list[float]
    elev: list[float]
    t: list[float]
    alt: list[float | None]
    stats: dict[str, Any]


def _arrays(lat_deg: Any, lon_deg: Any, depth_m: Any, altitude_m: Any,
            t_s: Any) -> list[np.ndarray]:
    named = {"lat_deg": lat_deg, "lon_deg": lon_deg, "depth_m": depth_m,
             "altitude_m": altitude_m, "t_s": t_s}
    out = []
    for name, v in named.items():
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: not an array of numbers") from None
        if a.ndim != 1:
            raise ValueError(f"{name}: {a.ndim}-D, a 1-D array of samples is needed")
        out.append(a)
    lengths = [len(a) for a in out]
    if len(set(lengths)) != 1:
        shown = ", ".join(f"{n} {k}" for n, k in zip(named, lengths, strict=True))
        raise ValueError(f"the sample arrays differ in length: {shown}")
    return out


def _clean(a: np.ndarray, decimals: int) -> list[float]:
    """Rounded, -0.0 made 0.0, as Python floats."""
    return (np.round(a, decimals) + 0.0).tolist()


def _prepare(lat_deg: Any, lon_deg: Any, depth_m: Any, altitude_m: Any, t_s: Any,
             max_points: int) -> _Track:
    """:raises ValueError: arrays not 1-D numbers of one length, a latitude / longitude out of
    range, max_points < 2."""
    if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 2:
        raise ValueError(f"max_points = {max_points!r}: an integer >= 2 is needed")
    lat, lon, depth, alt, t = _arrays(lat_deg, lon_deg, depth_m, altitude_m, t_s)
    placed = np.isfinite(lat) & np.isfinite(lon) & np.isfinite(depth) & np.isfinite(t)
    for name, a, lim in (("lat_deg", lat, 90.0), ("lon_deg", lon, 180.0)):
        bad = np.flatnonzero(placed & (np.abs(a) > lim))
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"{name}[{i}] = {float(a[i])!r} outside [-{lim:g}, {lim:g}] "
                             f"(degrees are expected)")
    idx = np.flatnonzero(placed)
    n_placed = len(idx)
    alt_placed = alt[idx]
    alt_ok = alt_placed[np.isfinite(alt_placed)]
    every = idx
    decimated = n_placed > max_points
    if decimated:
        idx = idx[np.unique(np.round(np.linspace(0, n_placed - 1, max_points)).astype(int))]
    stats: dict[str, Any] = {
        "n_samples": len(lat),
        "n_dropped_nonfinite": len(lat) - n_placed,
        "n_points": len(idx),
        "decimated": bool(decimated),
        "t_start_s": float(t[idx[0]]) if n_placed else None,
        "t_end_s": float(t[idx[-1]]) if n_placed else None,
        "depth_max_m": float(np.max(depth[every])) if n_placed else None,
        "depth_min_m": float(np.min(depth[every])) if n_placed else None,
        "altitude_min_m": float(np.min(alt_ok)) if len(alt_ok) else None,
    }
    a = alt[idx]
    return _Track(_clean(lon[idx], 7), _clean(lat[idx], 7), _clean(0.0 - depth[idx], 3),
                  _clean(t[idx], 3),
                  [None if not math.isfinite(v) else v for v in _clean(a, 3)], stats)


def _waypoints(waypoints: Iterable[Any] | None) -> list[dict[str, Any]]:
    """The positioned waypoints as {seq, lon, lat, ...}.

    :raises ValueError: an item without the mission item fields."""
    out: list[dict[str, Any]] = []
    for i, w in enumerate(waypoints or ()):
        try:
            seq, frame, command, x, y, z = (int(w.seq), int(w.frame), int(w.command), w.x,
                                            w.y, float(w.z))
        except (AttributeError, TypeError, ValueError):
            raise ValueError(f"waypoints[{i}]: not a mission item (seq, frame, command, x, y, "
                             f"z)") from None
        if not positioned(frame, command):
            continue
        lat, lon = x / 1e7, y / 1e7                     # x, y: latitude, longitude [degE7]
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            raise ValueError(f"waypoints[{i}]: x, y = {x!r}, {y!r} is no latitude, longitude "
                             f"in degE7")
        out.append({"seq": seq, "lat": round(lat, 7), "lon": round(lon, 7),
                    "command": command, "frame": frame, "z": z})
    return out


def _properties(track: _Track, properties: Mapping[str, Any] | None) -> dict[str, Any]:
    ours: dict[str, Any] = {"kind": "track", **track.stats, "t_s": track.t,
                            "altitude_m": track.alt, "units": dict(_UNITS),
                            "vertical_reference": _VERTICAL_REFERENCE}
    for k in properties or {}:
        if k in ours:
            raise ValueError(f"properties: {k!r} is one of the track's own properties")
    return {**ours, **dict(properties or {})}


def track_geojson(lat_deg: Any, lon_deg: Any, depth_m: Any, altitude_m: Any, t_s: Any, *,
                  waypoints: Iterable[Any] | None = None,
                  properties: Mapping[str, Any] | None = None,
                  max_points: int = MAX_TRACK_POINTS) -> dict[str, Any]:
    """The track (and waypoints) as a GeoJSON FeatureCollection (module docstring: what is
    placed, decimation, coordinates).

    :param lat_deg: latitude [deg, WGS-84], one per sample (array-like).
    :param lon_deg: longitude [deg, WGS-84].
    :param depth_m: depth [m, positive down].
    :param altitude_m: altitude above the seabed [m]; NaN where unknown.
    :param t_s: time [s].
    :param waypoints: mission items whose positioned ones become Point features.
    :param properties: added to the track feature's properties (JSON values; NaN is written
        null by :func:`write_geojson`).
    :param max_points: the most vertices of the track (>= 2).
    :returns: ``{"type": "FeatureCollection", "features": [track, waypoint...]}``; the track
        feature's geometry is a LineString (null with fewer than 2 placed samples), its
        ``bbox`` [min lon, min lat, min elev, max lon, max lat, max elev] (omitted when the
        longitudes span more than 180 deg, an antimeridian crossing), its properties the
        figures, per-vertex ``t_s`` and ``altitude_m`` and their ``units``.
    :raises ValueError: one line: arrays of different lengths, not 1-D or not numbers, a
        latitude / longitude out of range, a waypoint that is not a mission item, a property
        key the track feature already has, max_points < 2.
    """
    track = _prepare(lat_deg, lon_deg, depth_m, altitude_m, t_s, max_points)
    props = _properties(track, properties)
    wps = _waypoints(waypoints)
    feature: dict[str, Any] = {"type": "Feature", "geometry": None, "properties": props}
    if len(track.lon) >= 2:
        feature["geometry"] = {"type": "LineString", "coordinates": [
            [lo, la, el] for lo, la, el in zip(track.lon, track.lat, track.elev, strict=True)]}
        if max(track.lon) - min(track.lon) <= 180.0:
            feature["bbox"] = [min(track.lon), min(track.lat), min(track.elev),
                               max(track.lon), max(track.lat), max(track.elev)]
    features = [feature]
    for w in wps:
        features.append({"type": "Feature",
                         "geometry": {"type": "Point", "coordinates": [w["lon"], w["lat"]]},
                         "properties": {"kind": "home" if w["seq"] == 0 else "waypoint",
                                        "seq": w["seq"], "command": w["command"],
                                        "command_name": command_name(w["command"]),
                                        "frame": w["frame"], "z_m": w["z"],
                                        "z_reference": _Z_REFERENCE.get(w["frame"], "")}})
    return {"type": "FeatureCollection", "features": features}


def _json_ready(v: Any) -> Any:
    """``v`` with NaN / inf as None, numpy scalars and arrays as Python values."""
    if isinstance(v, Mapping):
        return {k: _json_ready(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return _json_ready(v.tolist())
    if isinstance(v, list | tuple):
        return [_json_ready(x) for x in v]
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_geojson(path: str | os.PathLike[str], fc: Mapping[str, Any]) -> None:
    """Write ``fc`` (:func:`track_geojson`'s) to ``path`` as GeoJSON text (UTF-8): NaN and inf
    become null first (JSON has no NaN; ``allow_nan=False``).

    :raises TypeError: a value JSON cannot hold.
    :raises OSError: the file cannot be written.
    """
    text = json.dumps(_json_ready(fc), allow_nan=False)
    with open(path, "w", encoding="utf-8") as f:
        f.write(text + "\n")


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    e = ET.SubElement(parent, tag)
    if text is not None:
        e.text = text
    return e


def _data(parent: ET.Element, values: Mapping[str, Any]) -> None:
    ext = _sub(parent, "ExtendedData")
    for k, v in values.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        d = _sub(ext, "Data")
        d.set("name", str(k))
        _sub(d, "value", v if isinstance(v, str) else json.dumps(_json_ready(v)))


def track_kml(lat_deg: Any, lon_deg: Any, depth_m: Any, altitude_m: Any, t_s: Any, *,
              waypoints: Iterable[Any] | None = None,
              properties: Mapping[str, Any] | None = None, name: str = "AUV track",
              max_points: int = MAX_TRACK_POINTS) -> str:
    """The track (and waypoints) as a KML 2.2 document: a Placemark with a LineString,
    ``altitudeMode`` absolute, coordinates ``lon,lat,elev`` (elev = -depth [m]); a Placemark
    with a Point (``lon,lat``) per positioned waypoint, in a Folder "waypoints". The track's
    figures and ``properties`` are its ExtendedData (the per-vertex times and altitudes are not
    in the KML). Arguments as :func:`track_geojson`; ``name`` is the Document's name.

    :returns: the document's text (XML, UTF-8 declared).
    :raises ValueError: as :func:`track_geojson`.
    """
    track = _prepare(lat_deg, lon_deg, depth_m, altitude_m, t_s, max_points)
    props = {k: v for k, v in _properties(track, properties).items()
             if k not in ("t_s", "altitude_m", "units")}
    wps = _waypoints(waypoints)
    root = ET.Element("kml", {"xmlns": KML_NAMESPACE})
    doc = _sub(root, "Document")
    _sub(doc, "name", name)
    pm = _sub(doc, "Placemark")
    _sub(pm, "name", "track")
    _sub(pm, "description", f"{track.stats['n_points']} points of {track.stats['n_samples']} "
                            f"samples; {_VERTICAL_REFERENCE}")
    _data(pm, props)
    if len(track.lon) >= 2:
        ls = _sub(pm, "LineString")
        _sub(ls, "altitudeMode", "absolute")
        _sub(ls, "coordinates", " ".join(
            f"{lo:.7f},{la:.7f},{el:.3f}"
            for lo, la, el in zip(track.lon, track.lat, track.elev, strict=True)))
    if wps:
        folder = _sub(doc, "Folder")
        _sub(folder, "name", "waypoints")
        for w in wps:
            p = _sub(folder, "Placemark")
            _sub(p, "name", "home" if w["seq"] == 0 else f"WP {w['seq']}")
            _data(p, {"seq": w["seq"], "command": w["command"],
                      "command_name": command_name(w["command"]), "frame": w["frame"],
                      "z_m": w["z"], "z_reference": _Z_REFERENCE.get(w["frame"], "")})
            pt = _sub(p, "Point")
            _sub(pt, "coordinates", f"{w['lon']:.7f},{w['lat']:.7f}")
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"
