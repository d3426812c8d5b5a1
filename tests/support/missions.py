"""A short survey mission for the tests (issue 25): home at 59 N 10.5 E, four waypoints 5 m
above the seabed with ArduSub's 2 m acceptance radius (a 40 m leg, a 20 m crossing, a 40 m
leg), NAV_LAND; written as a QGC WPL 110 file as MAVProxy writes it."""

from __future__ import annotations

from autopilot.geodetic import degE7, make_origin, ned_to_geodetic
from autopilot.mission import MissionItem
from autopilot.mission_files import write_wpl

ORIGIN = make_origin(59.0, 10.5)
CORNERS = ((20.0, 0.0), (60.0, 0.0), (60.0, 20.0), (20.0, 20.0))


def write_mission(path) -> None:
    items = [MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, degE7(ORIGIN.lat_deg),
                         degE7(ORIGIN.lon_deg), 0.0, 0)]
    for k, (n, e) in enumerate(CORNERS, start=1):
        lat, lon, _ = ned_to_geodetic(ORIGIN, n, e, 0.0)
        items.append(MissionItem(k, 10, 16, 0, 1, 0.0, 2.0, 0.0, 0.0, degE7(lat), degE7(lon),
                                 5.0, 0))
    lat, lon, _ = ned_to_geodetic(ORIGIN, *CORNERS[-1], 0.0)
    items.append(MissionItem(5, 3, 21, 0, 1, 0.0, 0.0, 0.0, 0.0, degE7(lat), degE7(lon), 0.0, 0))
    path.write_text(write_wpl(items))
