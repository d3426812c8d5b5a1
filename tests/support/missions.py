"""A short survey mission for the tests (issue 25): home at 59 N 10.5 E, four waypoints 5 m
above the seabed with ArduSub's 2 m acceptance radius (a 40 m leg, a 20 m crossing, a 40 m
leg), NAV_LAND; written as a QGC WPL 110 file as MAVProxy writes it."""

from __future__ import annotations

from autopilot.geodetic import degE7, make_origin, ned_to_geodetic
from autopilot.mission import MissionItem
from autopilot.mission_files import write_wpl

ORIGIN = make_origin(59.0, 10.5)
CORNERS = ((20.0, 0.0), (60.0, 0.0), (60.0, 20.0), (20.0, 20.0))


def write_mission(path, corners=CORNERS) -> None:
    """Write the short survey (or one through ``corners`` [(n, e) m]) to ``path`` as WPL."""
    items = [MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, degE7(ORIGIN.lat_deg),
                         degE7(ORIGIN.lon_deg), 0.0, 0)]
    for k, (n, e) in enumerate(corners, start=1):
        lat, lon, _ = ned_to_geodetic(ORIGIN, n, e, 0.0)
        items.append(MissionItem(k, 10, 16, 0, 1, 0.0, 2.0, 0.0, 0.0, degE7(lat), degE7(lon),
                                 5.0, 0))
    lat, lon, _ = ned_to_geodetic(ORIGIN, *corners[-1], 0.0)
    items.append(MissionItem(len(items), 3, 21, 0, 1, 0.0, 0.0, 0.0, 0.0, degE7(lat), degE7(lon), 0.0, 0))
    path.write_text(write_wpl(items))


# --- the small survey flown in real time (tests/sil_can/test_mavproxy_survey_realtime.py) ----
#: its 10 items: home (seq 0) at ORIGIN, eight waypoints 5 m above the seabed (MAV_FRAME_GLOBAL_
#: TERRAIN_ALT, ArduSub's 2 m acceptance radius in param2): a lawnmower of four 25 m legs along
#: +N spaced 12 m to the east, each 180 deg turn two 90 deg corners (R = 4.83 m passes a corner
#: within 2 m, above MIS_TURN_MIN_M = 4.5 m), then NAV_LAND on the last waypoint
#: the waypoints (n, e) [m] in ORIGIN's local frame, seq 1..8
SURVEY_SMALL_CORNERS = ((20.0, 0.0), (45.0, 0.0), (45.0, 12.0), (20.0, 12.0),
                        (20.0, 24.0), (45.0, 24.0), (45.0, 36.0), (20.0, 36.0))
SURVEY_SMALL_ALT_M, SURVEY_SMALL_RADIUS_M = 5.0, 2.0


def survey_small_items() -> list[MissionItem]:
    """The small survey's 10 items (:data:`SURVEY_SMALL_CORNERS`): home, eight NAV_WAYPOINTs
    (frame 10, param2 2 m, z 5 m above the seabed), NAV_LAND (frame 3, at the last waypoint).
    Latitude and longitude [degE7] through :func:`autopilot.geodetic.ned_to_geodetic` from
    ORIGIN."""
    items = [MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, degE7(ORIGIN.lat_deg),
                         degE7(ORIGIN.lon_deg), 0.0, 0)]
    for k, (n, e) in enumerate(SURVEY_SMALL_CORNERS, start=1):
        lat, lon, _ = ned_to_geodetic(ORIGIN, n, e, 0.0)
        items.append(MissionItem(k, 10, 16, 0, 1, 0.0, SURVEY_SMALL_RADIUS_M, 0.0, 0.0,
                                 degE7(lat), degE7(lon), SURVEY_SMALL_ALT_M, 0))
    lat, lon, _ = ned_to_geodetic(ORIGIN, *SURVEY_SMALL_CORNERS[-1], 0.0)
    items.append(MissionItem(len(items), 3, 21, 0, 1, 0.0, 0.0, 0.0, 0.0, degE7(lat),
                             degE7(lon), 0.0, 0))
    return items


def write_survey_small(path) -> None:
    """Write :func:`survey_small_items` to ``path`` as QGC WPL 110 text (MAVProxy's
    ``wp save`` format; tests/data/survey_small.waypoints is this file). Raises OSError."""
    path.write_text(write_wpl(survey_small_items()))
