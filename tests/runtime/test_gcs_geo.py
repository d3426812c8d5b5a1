"""autopilot.runtime.gcs_geo (issue 25, item 1): every builder's message packs with pymavlink,
decodes back, and carries the expected values (lat/lon against autopilot.geodetic, units cm,
mm, cdeg); snapshots full of NaN, +-inf and values beyond every field's range pack without
error; parse_set_gps_global_origin's refusals."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot import geodetic
from autopilot.geodetic import GeoOrigin, make_origin
from autopilot.runtime import gcs_geo as gg
from autopilot.runtime.gcs_geo import NavSnapshot
from autopilot.runtime.mavlink_codec import f32, mavlink

ORIGIN = make_origin(43.2951, 5.3721, 0.0)  # off Marseille
DATELINE = make_origin(-16.5, 179.99, 12.5)
UINT16_MAX = 65535
INT32_MAX = 2**31 - 1


def _snap(**kw) -> NavSnapshot:
    base = dict(t_boot_ms=123456, x_m=1234.5, y_m=-876.25, z_m=250.0, vx=1.2, vy=-0.7, vz=0.15,
                phi=0.02, theta=-0.1, psi=math.radians(250.0), p=0.01, q=-0.02, r=0.03,
                u_m_s=1.5, altitude_m=12.34)
    base.update(kw)
    return NavSnapshot(**base)


def _round_trip(msg):
    """``msg`` packed by pymavlink and decoded back (the same type)."""
    mav = mavlink.MAVLink(None, 1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    buf = msg.pack(mav)
    out = mavlink.MAVLink(None, 255, 190).decode(bytearray(buf))
    assert out.get_type() == msg.get_type()
    return out


def _all(origin: GeoOrigin, s: NavSnapshot, time_usec=1_700_000_000_000_000):
    return [gg.global_position_int(origin, s), gg.gps_global_origin(origin, time_usec),
            gg.home_position(origin, time_usec), gg.attitude(s), gg.local_position_ned(s),
            gg.vfr_hud(s), gg.distance_sensor_down(s, 30, 5000)]


@pytest.mark.parametrize("origin", [ORIGIN, DATELINE])
def test_global_position_int(origin: GeoOrigin) -> None:
    for x, y, z in [(1234.5, -876.25, 250.0), (0.0, 0.0, 0.0), (-40_000.0, 30_000.0, 6000.0),
                    (10.0, 2500.0, -0.5)]:
        s = _snap(x_m=x, y_m=y, z_m=z)
        m = _round_trip(gg.global_position_int(origin, s))
        lat, lon, _ = geodetic.ned_to_geodetic(origin, x, y, z)
        assert m.lat == round(lat * 1e7) and m.lon == round(lon * 1e7)
        assert abs(geodetic.from_degE7(m.lat) - lat) <= 0.5e-7
        assert m.alt == round(origin.alt_m * 1000 - z * 1000)
        assert m.relative_alt == round(-z * 1000)
        assert (m.vx, m.vy, m.vz) == (120, -70, 15)
        assert m.hdg == 25000
        assert m.time_boot_ms == 123456
    # underwater: negative alt and relative_alt (ArduSub)
    m = _round_trip(gg.global_position_int(ORIGIN, _snap(z_m=250.0)))
    assert m.alt == -250_000 and m.relative_alt == -250_000


def test_global_position_int_across_the_dateline() -> None:
    m = _round_trip(gg.global_position_int(DATELINE, _snap(x_m=0.0, y_m=5000.0, z_m=10.0)))
    assert -1_800_000_000 <= m.lon < -1_799_000_000, m.lon
    m = _round_trip(gg.global_position_int(DATELINE, _snap(x_m=0.0, y_m=-5000.0, z_m=10.0)))
    assert 1_799_000_000 < m.lon < 1_799_900_000, m.lon


@pytest.mark.parametrize("psi_deg,cdeg", [(0.0, 0), (90.0, 9000), (-90.0, 27000), (359.996, 0),
                                          (359.994, 35999), (720.5, 50), (-0.004, 0),
                                          (-0.006, 35999), (1e6, round(1e6 * 100) % 36000)])
def test_heading(psi_deg: float, cdeg: int) -> None:
    s = _snap(psi=math.radians(psi_deg))
    assert _round_trip(gg.global_position_int(ORIGIN, s)).hdg == cdeg
    hud = _round_trip(gg.vfr_hud(s))
    assert 0 <= hud.heading <= 359
    assert hud.heading == round(psi_deg) % 360 or abs(psi_deg) > 1e5


def test_gps_global_origin_and_home_position() -> None:
    o = make_origin(-33.8568, 151.2153, -21.5)
    t = 1_700_000_123_456_789
    m = _round_trip(gg.gps_global_origin(o, t))
    assert (m.latitude, m.longitude, m.altitude, m.time_usec) == (-338568000, 1512153000,
                                                                  -21500, t)
    h = _round_trip(gg.home_position(o, t))
    assert (h.latitude, h.longitude, h.altitude, h.time_usec) == (-338568000, 1512153000,
                                                                  -21500, t)
    assert (h.x, h.y, h.z) == (0.0, 0.0, 0.0)
    assert list(h.q) == [1.0, 0.0, 0.0, 0.0]
    assert (h.approach_x, h.approach_y, h.approach_z) == (0.0, 0.0, 0.0)
    # time clamps into uint64, NaN -> 0
    assert _round_trip(gg.gps_global_origin(o, 2**70)).time_usec == 2**64 - 1
    assert _round_trip(gg.home_position(o, -5)).time_usec == 0
    assert _round_trip(gg.home_position(o, math.nan)).time_usec == 0


def test_attitude_and_local_position() -> None:
    s = _snap(psi=math.radians(250.0))
    a = _round_trip(gg.attitude(s))
    assert a.time_boot_ms == 123456
    assert (a.roll, a.pitch) == (f32(0.02), f32(-0.1))
    assert a.yaw == f32(math.radians(250.0) - 2 * math.pi)  # wrapped into [-pi, pi]
    assert (a.rollspeed, a.pitchspeed, a.yawspeed) == (f32(0.01), f32(-0.02), f32(0.03))
    lp = _round_trip(gg.local_position_ned(s))
    assert (lp.x, lp.y, lp.z) == (f32(1234.5), f32(-876.25), f32(250.0))
    assert (lp.vx, lp.vy, lp.vz) == (f32(1.2), f32(-0.7), f32(0.15))
    assert _round_trip(gg.attitude(_snap(psi=7 * math.pi + 0.1))).yaw == pytest.approx(
        -math.pi + 0.1, abs=1e-6)


def test_vfr_hud() -> None:
    s = _snap(u_m_s=1.5, vx=3.0, vy=-4.0, vz=0.25, z_m=80.0, psi=math.radians(123.4))
    m = _round_trip(gg.vfr_hud(s))
    assert m.airspeed == 1.5 and m.groundspeed == 5.0
    assert m.heading == 123 and m.throttle == 0
    assert m.alt == -80.0 and m.climb == -0.25


def test_distance_sensor_down() -> None:
    for alt, cm in [(12.34, 1234), (0.1, 30), (-3.0, 30), (50.0, 5000), (1e9, 5000),
                    (math.inf, 5001), (-math.inf, 5001), (math.nan, 5001)]:
        m = _round_trip(gg.distance_sensor_down(_snap(altitude_m=alt), 30, 5000))
        assert m.current_distance == cm, alt
        assert (m.min_distance, m.max_distance) == (30, 5000)
        assert m.orientation == mavlink.MAV_SENSOR_ROTATION_PITCH_270
        assert m.type == mavlink.MAV_DISTANCE_SENSOR_UNKNOWN
        assert m.covariance == 255
        assert m.signal_quality == (1 if not math.isfinite(alt) else 0)
        assert m.time_boot_ms == 123456
    m = _round_trip(gg.distance_sensor_down(_snap(altitude_m=math.nan), 0, gg.DISTANCE_MAX_CM))
    assert m.current_distance == UINT16_MAX
    for lo, hi in [(-1, 10), (10, 5), (0, UINT16_MAX), (0.0, 10), (0, True), (0, "10")]:
        with pytest.raises(ValueError) as err:
            gg.distance_sensor_down(_snap(), lo, hi)
        assert "\n" not in str(err.value)


#: every float a snapshot field might hold that a message field cannot carry as it is
BAD = [math.nan, math.inf, -math.inf, 1e39, -1e39, 1e300, -1e300, 3e9, -3e9, 2**80, -(2**80)]


def test_bad_snapshots_pack() -> None:
    fields = NavSnapshot._fields[:-1]
    for name, v in itertools.product(fields, BAD):
        for origin in (ORIGIN, DATELINE):
            for msg in _all(origin, _snap(**{name: v})):
                _round_trip(msg)
    for v in BAD:
        for msg in _all(ORIGIN, NavSnapshot(*([v] * 15)), time_usec=v):
            _round_trip(msg)


def test_unknown_values() -> None:
    nan = _snap(**{k: math.nan for k in NavSnapshot._fields[:-1]})
    m = _round_trip(gg.global_position_int(ORIGIN, nan))
    assert (m.time_boot_ms, m.lat, m.lon, m.alt, m.relative_alt, m.vx, m.vy, m.vz) == (0,) * 8
    assert m.hdg == UINT16_MAX
    assert _round_trip(gg.global_position_int(ORIGIN, _snap(psi=math.inf))).hdg == UINT16_MAX
    # an unknown depth: no position either
    m = _round_trip(gg.global_position_int(ORIGIN, _snap(z_m=math.nan)))
    assert (m.lat, m.lon, m.alt, m.relative_alt) == (0, 0, 0, 0)
    # out of range: clamped
    m = _round_trip(gg.global_position_int(ORIGIN, _snap(vx=400.0, vy=-math.inf, z_m=-3e9)))
    assert (m.vx, m.vy, m.relative_alt, m.alt) == (32767, -32768, INT32_MAX, INT32_MAX)
    assert _round_trip(gg.attitude(_snap(t_boot_ms=2**40))).time_boot_ms == 2**32 - 1
    a = _round_trip(gg.attitude(nan))
    assert all(math.isnan(getattr(a, k)) for k in ("roll", "pitch", "yaw", "rollspeed"))
    assert _round_trip(gg.local_position_ned(_snap(x_m=1e39))).x == math.inf
    h = _round_trip(gg.vfr_hud(nan))
    assert h.heading == 0 and math.isnan(h.airspeed) and math.isnan(h.alt)
    # an origin built by hand, bypassing make_origin: unknown fields, no exception
    bad = GeoOrigin(math.nan, math.inf, math.nan)
    g = _round_trip(gg.gps_global_origin(bad, 1))
    assert (g.latitude, g.longitude, g.altitude) == (0, 0, 0)
    m = _round_trip(gg.global_position_int(bad, _snap()))
    assert (m.lat, m.lon, m.alt) == (0, 0, 0)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                          st.integers(-(2**70), 2**70)), min_size=15, max_size=15),
       st.integers(0, 2**16 - 2), st.integers(0, 2**16 - 2))
def test_any_snapshot_packs(values, a: int, b: int) -> None:
    s = NavSnapshot(*values)
    lo, hi = min(a, b), max(a, b)
    for origin in (ORIGIN, DATELINE):
        for msg in _all(origin, s, time_usec=values[0]):
            _round_trip(msg)
        _round_trip(gg.distance_sensor_down(s, lo, hi))


def _set_origin(lat_e7: int, lon_e7: int, alt_mm: int):
    return mavlink.MAVLink_set_gps_global_origin_message(1, lat_e7, lon_e7, alt_mm, 0)


def test_parse_set_gps_global_origin() -> None:
    m = _round_trip(_set_origin(432951000, 53721000, -2500))
    assert gg.parse_set_gps_global_origin(m) == GeoOrigin(43.2951, 5.3721, -2.5)
    m = _round_trip(_set_origin(-899000000, 1800000000, 0))
    assert gg.parse_set_gps_global_origin(m) == GeoOrigin(-89.9, -180.0, 0.0)  # wrapped
    # the origin it sets is the one GPS_GLOBAL_ORIGIN then reports
    o = gg.parse_set_gps_global_origin(_round_trip(_set_origin(-338568000, 1512153000, 7000)))
    g = _round_trip(gg.gps_global_origin(o, 0))
    assert (g.latitude, g.longitude, g.altitude) == (-338568000, 1512153000, 7000)


@pytest.mark.parametrize("lat,lon,alt,words", [
    (900000001, 0, 0, "outside [-90, 90]"),
    (-2**31, 0, 0, "outside [-90, 90]"),
    (899000001, 0, 0, "degenerate near the poles"),
    (0, 1800000001, 0, "outside [-180, 180]"),
    (0, -2**31, 0, "outside [-180, 180]"),
    (0, 0, 10_000_001, "outside [-12000, 10000]"),
    (0, 0, -2**31, "outside [-12000, 10000]"),
])
def test_parse_set_gps_global_origin_refusals(lat, lon, alt, words: str) -> None:
    with pytest.raises(ValueError) as err:
        gg.parse_set_gps_global_origin(_round_trip(_set_origin(lat, lon, alt)))
    msg = str(err.value)
    assert msg.startswith("SET_GPS_GLOBAL_ORIGIN refused: ") and words in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("field,value,words", [
    ("latitude", math.nan, "latitude must be an integer"),
    ("longitude", math.inf, "longitude must be an integer"),
    ("altitude", math.nan, "altitude must be an integer"),
    ("latitude", 45.0e7, "latitude must be an integer"),
    ("latitude", True, "latitude must be an integer"),
    ("latitude", 2**31, "outside the int32 range"),
    ("altitude", -(2**31) - 1, "outside the int32 range"),
])
def test_parse_refuses_hand_built_fields(field: str, value, words: str) -> None:
    m = _set_origin(0, 0, 0)
    setattr(m, field, value)
    with pytest.raises(ValueError) as err:
        gg.parse_set_gps_global_origin(m)
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_parse_refuses_another_message() -> None:
    with pytest.raises(ValueError, match="not a SET_GPS_GLOBAL_ORIGIN message: GPS_GLOBAL_ORIGIN"):
        gg.parse_set_gps_global_origin(mavlink.MAVLink_gps_global_origin_message(0, 0, 0, 0))
