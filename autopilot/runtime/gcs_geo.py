"""The MAVLink messages a ground station's map needs (issue 25, item 1): the vehicle's global
position, its local frame's geodetic origin and home, attitude, local position, the HUD and
the altitude above the seabed. Pure builders of pymavlink message objects from a navigation
snapshot (:class:`NavSnapshot`) and the frame's origin (:class:`autopilot.geodetic.GeoOrigin`);
no socket, no clock, no state.

==========================  ======================================================================
message                     content
==========================  ======================================================================
GLOBAL_POSITION_INT         lat, lon = :func:`autopilot.geodetic.ned_to_geodetic` of (x, y, z)
                            [degE7] (0, 0 when the position is unknown: ArduPilot's "no
                            position", which QGroundControl ignores); alt = origin.alt_m * 1000 -
                            z * 1000 [mm] (negative underwater); relative_alt = -z [mm] (ArduSub
                            sends a negative relative_alt underwater); vx, vy, vz the NED velocity
                            [cm/s]; hdg = psi [cdeg] in 0..35999 (UINT16_MAX when unknown)
GPS_GLOBAL_ORIGIN           the origin [degE7, mm] and ``time_usec``
HOME_POSITION               the origin [degE7, mm], local (0, 0, 0), q = [1, 0, 0, 0] (level,
                            north), approach (0, 0, 0), ``time_usec``
ATTITUDE                    phi, theta, psi (wrapped into [-pi, pi]) [rad], p, q, r [rad/s]
LOCAL_POSITION_NED          x, y, z [m], vx, vy, vz [m/s]
VFR_HUD                     airspeed = u (speed through water), groundspeed = hypot(vx, vy)
                            [m/s], heading = psi [deg] in 0..359, throttle 0, alt = -z [m]
                            (ArduSub reports depth as a negative altitude), climb = -vz [m/s]
DISTANCE_SENSOR (down)      current_distance = altitude_m [cm] clamped to [min_cm, max_cm];
                            unknown altitude -> max_cm + 1 (out of range) with signal_quality 1
                            (invalid); type MAV_DISTANCE_SENSOR_UNKNOWN, id 0, orientation
                            MAV_SENSOR_ROTATION_PITCH_270, covariance UINT8_MAX (unknown), fov 0
==========================  ======================================================================

The distance sensor's "no reading": ArduPilot sends no DISTANCE_SENSOR before a rangefinder
has data; once it has, a reading beyond ``max_distance`` is its out-of-range-high state (its
serial drivers report a lost return as max + 100 cm, e.g. ``LIGHTWARE_OUT_OF_RANGE_ADD_CM``),
and its MAVLink rangefinder input reads any ``current_distance`` > ``max_distance`` as out of
range, as PX4 and :mod:`autopilot.ranges` do. This module sends max_cm + 1: out of range for
every reader, and signal_quality 1 (MAVLink's "invalid signal") says so once more.

Every builder survives NaN and +-inf in any snapshot field: every integer field is rounded and
clamped into its MAVLink type's range (so ``pack`` never raises), a NaN becoming the field's
"unknown" value (UINT16_MAX for ``hdg`` as the message definition says; 0 where the definition
names none); every float field is rounded to float32 (a finite value beyond float32 becomes
+-inf, which pymavlink packs; it raises on the finite value).

A ground station sets the origin with SET_GPS_GLOBAL_ORIGIN (superseded since 2025-04 by
MAV_CMD_DO_SET_GLOBAL_ORIGIN, still what QGroundControl and MAVProxy send):
:func:`parse_set_gps_global_origin` checks it (:func:`autopilot.geodetic.make_origin`).
"""

from __future__ import annotations

import math
import numbers
from typing import Any, NamedTuple

from autopilot.geodetic import GeoOrigin, degE7, from_degE7, make_origin, ned_to_geodetic

from .mavlink_codec import f32, mavlink

__all__ = ["NavSnapshot", "global_position_int", "gps_global_origin", "home_position",
           "attitude", "local_position_ned", "vfr_hud", "distance_sensor_down",
           "parse_set_gps_global_origin", "DISTANCE_MAX_CM"]

_INT16 = (-(2**15), 2**15 - 1)
_UINT16 = (0, 2**16 - 1)
_INT32 = (-(2**31), 2**31 - 1)
_UINT32 = (0, 2**32 - 1)
_UINT64 = (0, 2**64 - 1)
UINT8_MAX = 255
UINT16_MAX = _UINT16[1]
#: the largest max_cm of :func:`distance_sensor_down` (max_cm + 1, "no reading", must fit uint16)
DISTANCE_MAX_CM = UINT16_MAX - 1
#: signal_quality: 0 unknown, 1 invalid (no reading) (DISTANCE_SENSOR's definition)
_QUALITY_UNKNOWN = 0
_QUALITY_INVALID = 1
_Q_LEVEL_NORTH = [1.0, 0.0, 0.0, 0.0]
_Q_ZERO = [0.0, 0.0, 0.0, 0.0]


class NavSnapshot(NamedTuple):
    """The navigation state the map messages are made of (local NED frame at the origin)."""

    t_boot_ms: int  #: time since boot [ms]
    x_m: float  #: north [m]
    y_m: float  #: east [m]
    z_m: float  #: down [m] (the depth: the origin is at the sea surface)
    vx: float  #: north velocity [m/s]
    vy: float  #: east velocity [m/s]
    vz: float  #: down velocity [m/s]
    phi: float  #: roll [rad]
    theta: float  #: pitch [rad]
    psi: float  #: yaw (heading from north, clockwise) [rad]
    p: float  #: roll rate [rad/s]
    q: float  #: pitch rate [rad/s]
    r: float  #: yaw rate [rad/s]
    u_m_s: float  #: forward speed through the water [m/s]
    altitude_m: float  #: height above the seabed [m]; NaN unknown
    fin_cmd: Any = None  #: fin command (not sent by this module)


def _num(x: Any) -> float:
    """``x`` as a float (an int too large for a float -> +-inf)."""
    try:
        return float(x)
    except OverflowError:
        return math.inf if x > 0 else -math.inf


def _sat(x: Any, bounds: tuple[int, int], unknown: int) -> int:
    """``x`` rounded (ties to even) and clamped into ``bounds``; ``unknown`` for NaN (+-inf
    clamps to the bound)."""
    lo, hi = bounds
    if isinstance(x, numbers.Integral):
        return max(lo, min(hi, int(x)))
    v = _num(x)
    if math.isnan(v):
        return unknown
    if v >= hi:
        return hi
    if v <= lo:
        return lo
    return max(lo, min(hi, round(v)))


def _f(x: Any) -> float:
    """``x`` rounded to float32 (as pymavlink packs it; beyond float32 -> +-inf)."""
    return f32(_num(x))


def _angle(x: Any) -> float:
    """An angle [rad] wrapped into [-pi, pi] as float32; NaN when it is not finite."""
    v = _num(x)
    return f32(math.remainder(v, math.tau)) if math.isfinite(v) else math.nan


def _e7(x_deg: float) -> int:
    """degE7 of ``x_deg``; 0 when it is not finite."""
    try:
        return degE7(x_deg)
    except ValueError:
        return 0


def _deg_wrapped(rad: Any) -> float | None:
    """``rad`` in degrees within (-360, 360) (fmod first: no overflow); None if not finite."""
    v = _num(rad)
    return math.degrees(math.fmod(v, math.tau)) if math.isfinite(v) else None


def _hdg_cdeg(psi: Any) -> int:
    """Heading [cdeg] in 0..35999 (GLOBAL_POSITION_INT.hdg); UINT16_MAX if unknown."""
    d = _deg_wrapped(psi)
    return UINT16_MAX if d is None else round(d * 100.0) % 36000


def _origin_fields(origin: GeoOrigin) -> tuple[int, int, int]:
    """(latitude, longitude [degE7], altitude [mm]) of the origin (0 for a non-finite field)."""
    return (_e7(origin.lat_deg), _e7(origin.lon_deg),
            _sat(_num(origin.alt_m) * 1000.0, _INT32, 0))


def global_position_int(origin: GeoOrigin, s: NavSnapshot):
    """GLOBAL_POSITION_INT of ``s`` (module docstring). lat = lon = 0 when x, y, z or the origin
    is not finite; alt, relative_alt, vx, vy, vz 0 when NaN."""
    try:
        lat, lon, _h = ned_to_geodetic(origin, _num(s.x_m), _num(s.y_m), _num(s.z_m))
        lat_e7, lon_e7 = degE7(lat), degE7(lon)
    except (ValueError, ArithmeticError):
        lat_e7 = lon_e7 = 0
    z = _num(s.z_m)
    return mavlink.MAVLink_global_position_int_message(
        _sat(s.t_boot_ms, _UINT32, 0), lat_e7, lon_e7,
        _sat(_num(origin.alt_m) * 1000.0 - z * 1000.0, _INT32, 0),
        _sat(-z * 1000.0, _INT32, 0),
        _sat(_num(s.vx) * 100.0, _INT16, 0), _sat(_num(s.vy) * 100.0, _INT16, 0),
        _sat(_num(s.vz) * 100.0, _INT16, 0), _hdg_cdeg(s.psi))


def gps_global_origin(origin: GeoOrigin, time_usec: int):
    """GPS_GLOBAL_ORIGIN of ``origin``: latitude, longitude [degE7], altitude [mm], ``time_usec``
    [us] (clamped into uint64; NaN -> 0)."""
    lat, lon, alt = _origin_fields(origin)
    return mavlink.MAVLink_gps_global_origin_message(lat, lon, alt, _sat(time_usec, _UINT64, 0))


def home_position(origin: GeoOrigin, time_usec: int):
    """HOME_POSITION at ``origin`` [degE7, mm], local position (0, 0, 0) [m], q = [1, 0, 0, 0],
    approach (0, 0, 0) [m], ``time_usec`` [us] (clamped into uint64; NaN -> 0)."""
    lat, lon, alt = _origin_fields(origin)
    return mavlink.MAVLink_home_position_message(
        lat, lon, alt, 0.0, 0.0, 0.0, list(_Q_LEVEL_NORTH), 0.0, 0.0, 0.0,
        _sat(time_usec, _UINT64, 0))


def attitude(s: NavSnapshot):
    """ATTITUDE: roll, pitch, yaw [rad] wrapped into [-pi, pi] (NaN if not finite), body rates
    p, q, r [rad/s]."""
    return mavlink.MAVLink_attitude_message(
        _sat(s.t_boot_ms, _UINT32, 0), _angle(s.phi), _angle(s.theta), _angle(s.psi),
        _f(s.p), _f(s.q), _f(s.r))


def local_position_ned(s: NavSnapshot):
    """LOCAL_POSITION_NED: x, y, z [m], vx, vy, vz [m/s] (float32)."""
    return mavlink.MAVLink_local_position_ned_message(
        _sat(s.t_boot_ms, _UINT32, 0), _f(s.x_m), _f(s.y_m), _f(s.z_m),
        _f(s.vx), _f(s.vy), _f(s.vz))


def vfr_hud(s: NavSnapshot):
    """VFR_HUD: airspeed = u [m/s], groundspeed = hypot(vx, vy) [m/s], heading = psi [deg] in
    0..359 (0 if not finite), throttle 0 [%], alt = -z [m], climb = -vz [m/s]."""
    d = _deg_wrapped(s.psi)
    heading = 0 if d is None else round(d) % 360
    return mavlink.MAVLink_vfr_hud_message(
        _f(s.u_m_s), _f(math.hypot(_num(s.vx), _num(s.vy))), heading, 0,
        _f(-_num(s.z_m)), _f(-_num(s.vz)))


def distance_sensor_down(s: NavSnapshot, min_cm: int, max_cm: int):
    """DISTANCE_SENSOR of the height above the seabed ``s.altitude_m``: current_distance [cm]
    rounded and clamped to [min_cm, max_cm], signal_quality 0 (unknown); a non-finite altitude
    (no reading) -> max_cm + 1 (out of range) with signal_quality 1 (invalid).

    Raises ``ValueError`` (one line) unless 0 <= min_cm <= max_cm <= :data:`DISTANCE_MAX_CM`
    are integers (a configuration error, not a snapshot's)."""
    for name, v in (("min_cm", min_cm), ("max_cm", max_cm)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise ValueError(f"DISTANCE_SENSOR {name} must be an integer, not {v!r}")
    lo, hi = int(min_cm), int(max_cm)
    if not 0 <= lo <= hi <= DISTANCE_MAX_CM:
        raise ValueError(f"DISTANCE_SENSOR range [{lo}, {hi}] cm is not within "
                         f"0 <= min_cm <= max_cm <= {DISTANCE_MAX_CM}")
    alt = _num(s.altitude_m)
    if math.isfinite(alt):
        current, quality = _sat(alt * 100.0, (lo, hi), lo), _QUALITY_UNKNOWN
    else:
        current, quality = hi + 1, _QUALITY_INVALID
    return mavlink.MAVLink_distance_sensor_message(
        _sat(s.t_boot_ms, _UINT32, 0), lo, hi, current, mavlink.MAV_DISTANCE_SENSOR_UNKNOWN, 0,
        mavlink.MAV_SENSOR_ROTATION_PITCH_270, UINT8_MAX, 0.0, 0.0, list(_Q_ZERO), quality)


def _int_field(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise ValueError(f"{name} must be an integer, not {v!r}")
    return int(v)


def parse_set_gps_global_origin(msg) -> GeoOrigin:
    """The origin a SET_GPS_GLOBAL_ORIGIN message sets: latitude, longitude [degE7] and
    altitude [mm] checked by :func:`autopilot.geodetic.make_origin` (the caller checks
    ``target_system``).

    Raises ``ValueError`` (one line) for another message type, a non-integer or non-finite
    field, a value outside int32, or an origin :func:`make_origin` refuses."""
    kind = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
    if kind != "SET_GPS_GLOBAL_ORIGIN":
        raise ValueError(f"not a SET_GPS_GLOBAL_ORIGIN message: {kind}")
    try:
        lat = from_degE7(_int_field("latitude", msg.latitude))
        lon = from_degE7(_int_field("longitude", msg.longitude))
        alt_mm = _int_field("altitude", msg.altitude)
        if not _INT32[0] <= alt_mm <= _INT32[1]:
            raise ValueError(f"altitude {alt_mm} mm is outside the int32 range")
        return make_origin(lat, lon, alt_mm / 1000.0)
    except ValueError as exc:
        raise ValueError(f"SET_GPS_GLOBAL_ORIGIN refused: {exc}") from None
