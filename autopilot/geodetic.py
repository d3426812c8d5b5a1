"""The geodetic origin of the local NED frame, and exact conversions between the local frame and
WGS-84 latitude, longitude and ellipsoid height. Pure math, standard library only (the flight
software does not depend on pyproj; ``tests/runtime/test_geodetic.py`` checks this module
against it).

The local frame is the tangent plane at the origin: x north, y east, z down (NED) along the
ellipsoid normal at the origin, in metres. For an AUV the origin is at the sea surface, so z is
the depth. Conversions go through Earth-centred, Earth-fixed (ECEF) coordinates on WGS-84
(NIMA TR8350.2, 3rd ed., 2000, table 3.1: a = 6378137.0 m, f = 1/298.257223563):

* geodetic -> ECEF (TR8350.2 ch. 4; Groves, *Principles of GNSS, Inertial, and Multisensor
  Integrated Navigation Systems*, 2nd ed., 2013, sec. 2.4), with e2 = f (2 - f) and the
  prime-vertical radius of curvature N(lat) = a / sqrt(1 - e2 sin^2 lat)::

      X = (N + h) cos(lat) cos(lon),  Y = (N + h) cos(lat) sin(lon),  Z = (N (1 - e2) + h) sin(lat)

* ECEF <-> NED at the origin (lat0, lon0) (Groves 2013, sec. 2.4; Farrell, *Aided
  Navigation*, 2008, ch. 2): the rotation C_e^n, with dX = X - X0 (ECEF of the origin)::

      n = -sin(lat0) cos(lon0) dX - sin(lat0) sin(lon0) dY + cos(lat0) dZ
      e = -sin(lon0) dX + cos(lon0) dY
      d = -cos(lat0) cos(lon0) dX - cos(lat0) sin(lon0) dY - sin(lat0) dZ

  and the transpose (the matrix is orthonormal) back.

* ECEF -> geodetic: Heikkinen's closed form (M. Heikkinen, "Geschlossene Formeln zur Berechnung
  räumlicher geodätischer Koordinaten aus rechtwinkligen Koordinaten", Z. Vermess. 107, 1982,
  207-211, as given by J. Zhu, "Conversion of Earth-centered Earth-fixed coordinates to geodetic
  coordinates", IEEE Trans. Aerosp. Electron. Syst. 30(3), 1994, 957-961), with b = a (1 - f),
  e2 = f (2 - f), ep2 = (a^2 - b^2) / b^2, p = sqrt(X^2 + Y^2)::

      F = 54 b^2 Z^2,  G = p^2 + (1 - e2) Z^2 - e2 (a^2 - b^2),  c = e2^2 F p^2 / G^3
      s = cbrt(1 + c + sqrt(c^2 + 2 c)),  P = F / (3 (s + 1/s + 1)^2 G^2),  Q = sqrt(1 + 2 e2^2 P)
      r0 = -P e2 p / (1 + Q) + sqrt(a^2/2 (1 + 1/Q) - P (1 - e2) Z^2 / (Q (1 + Q)) - P p^2 / 2)
      U = sqrt((p - e2 r0)^2 + Z^2),  V = sqrt((p - e2 r0)^2 + (1 - e2) Z^2)
      z0 = b^2 Z / (a V),  h = U (1 - b^2 / (a V)),  lat = atan2(Z + ep2 z0, p),  lon = atan2(Y, X)

  It is exact (no iteration, no truncated series) everywhere but close to the Earth's centre
  (refused within 100 km of it); in float64 it round-trips with geodetic -> ECEF to ~1e-8 m
  from -12 km to +10 km of height at any latitude, far under the 1 mm this module promises
  within 100 km of the origin (``tests/runtime/test_geodetic.py``).

Heights are WGS-84 ellipsoid heights, not heights above mean sea level (no geoid model here:
the geoid is within about +-100 m of the ellipsoid). Longitudes are wrapped into [-180, 180).
Every function raises ``ValueError`` (one line) on a non-finite input.
"""

from __future__ import annotations

import functools
import math
import numbers
from typing import NamedTuple

__all__ = [
    "WGS84_A_M", "WGS84_F", "GeoOrigin", "make_origin", "ned_to_geodetic", "geodetic_to_ned",
    "geodetic_to_ecef", "ecef_to_geodetic", "degE7", "from_degE7", "wrap_lon_deg",
    "MAX_ABS_LAT_DEG", "ALT_MIN_M", "ALT_MAX_M",
]

#: WGS-84 semi-major axis [m] and flattening [-] (NIMA TR8350.2 table 3.1)
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
_A = WGS84_A_M
_B = _A * (1.0 - WGS84_F)  # semi-minor axis [m]
_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared [-]
_EP2 = (_A * _A - _B * _B) / (_B * _B)  # second eccentricity squared [-]

#: the origin's latitude bound [deg]: the tangent plane (and its north/east axes) is degenerate
#: at the poles
MAX_ABS_LAT_DEG = 89.9
#: the origin's altitude bounds [m] (the deepest trench is ~11 km, 10 km is far above any sea)
ALT_MIN_M = -12000.0
ALT_MAX_M = 10000.0
_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1


class GeoOrigin(NamedTuple):
    """The geodetic position of the local NED frame's origin (build it with
    :func:`make_origin`, which checks it)."""

    lat_deg: float  #: latitude, WGS-84 [deg], |lat| <= 89.9
    lon_deg: float  #: longitude, WGS-84 [deg], in [-180, 180)
    alt_m: float  #: WGS-84 ellipsoid height [m] (for an AUV: the sea surface)


def _real(name: str, x: object) -> float:
    """``x`` as a finite float; ``ValueError`` for a non-number (bool and str included) or a
    non-finite value."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise ValueError(f"{name} must be a real number, not {type(x).__name__} {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


def _finite(**values: float) -> None:
    """``ValueError`` naming the first non-finite (or non-numeric) value."""
    for name, v in values.items():
        _real(name, v)


def wrap_lon_deg(lon_deg: float) -> float:
    """``lon_deg`` wrapped into [-180, 180) [deg]; ``ValueError`` if it is not finite."""
    v = _real("longitude", lon_deg)
    if -180.0 <= v < 180.0:
        return v
    w = math.fmod(v + 180.0, 360.0)
    if w < 0.0:
        w += 360.0
    w -= 180.0
    return -180.0 if w >= 180.0 else w  # a tiny negative w + 360.0 can round to 360.0


def make_origin(lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> GeoOrigin:
    """A checked :class:`GeoOrigin`: latitude [deg] in [-89.9, 89.9], longitude [deg] in
    [-180, 180] (wrapped into [-180, 180)), ellipsoid height [m] in [-12000, 10000].

    Raises ``ValueError`` (one line) for a non-number (a str, a bool, None), a non-finite value,
    or a value out of its range (a latitude beyond +-89.9 deg: the tangent plane is degenerate
    near the poles)."""
    lat = _real("latitude", lat_deg)
    lon = _real("longitude", lon_deg)
    alt = _real("altitude", alt_m)
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"latitude {lat!r} deg is outside [-90, 90]")
    if abs(lat) > MAX_ABS_LAT_DEG:
        raise ValueError(f"latitude {lat!r} deg is beyond +-{MAX_ABS_LAT_DEG} deg: the local "
                         f"tangent plane (north/east axes) is degenerate near the poles")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"longitude {lon!r} deg is outside [-180, 180]")
    if not ALT_MIN_M <= alt <= ALT_MAX_M:
        raise ValueError(f"altitude {alt!r} m is outside [{ALT_MIN_M:g}, {ALT_MAX_M:g}]")
    return GeoOrigin(lat, wrap_lon_deg(lon), alt)


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """ECEF (X, Y, Z) [m] of a WGS-84 latitude [deg], longitude [deg], ellipsoid height [m].

    Raises ``ValueError`` for a non-finite input or a latitude outside [-90, 90]."""
    _finite(latitude=lat_deg, longitude=lon_deg, altitude=alt_m)
    if not -90.0 <= lat_deg <= 90.0:
        raise ValueError(f"latitude {lat_deg!r} deg is outside [-90, 90]")
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl = math.sin(lat), math.cos(lat)
    n_m = _A / math.sqrt(1.0 - _E2 * sl * sl)  # prime-vertical radius of curvature
    r_m = (n_m + alt_m) * cl
    return r_m * math.cos(lon), r_m * math.sin(lon), (n_m * (1.0 - _E2) + alt_m) * sl


def ecef_to_geodetic(x_m: float, y_m: float, z_m: float) -> tuple[float, float, float]:
    """WGS-84 (latitude [deg], longitude [deg] in [-180, 180), ellipsoid height [m]) of an ECEF
    point [m] (Heikkinen's closed form, module docstring).

    Raises ``ValueError`` for a non-finite input or a point within 100 km of the Earth's centre
    (where the closed form does not hold)."""
    _finite(x=x_m, y=y_m, z=z_m)
    p2 = x_m * x_m + y_m * y_m
    p = math.sqrt(p2)
    if math.hypot(p, z_m) < 1.0e5:
        raise ValueError(f"ECEF point ({x_m!r}, {y_m!r}, {z_m!r}) m is within 100 km of the "
                         f"Earth's centre")
    z2 = z_m * z_m
    a2, b2 = _A * _A, _B * _B
    f = 54.0 * b2 * z2
    g = p2 + (1.0 - _E2) * z2 - _E2 * (a2 - b2)
    c = _E2 * _E2 * f * p2 / (g * g * g)
    s = math.cbrt(1.0 + c + math.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * _E2 * _E2 * pp)
    r0 = (-pp * _E2 * p / (1.0 + q)
          + math.sqrt(max(0.0, 0.5 * a2 * (1.0 + 1.0 / q)
                          - pp * (1.0 - _E2) * z2 / (q * (1.0 + q)) - 0.5 * pp * p2)))
    t = p - _E2 * r0
    u = math.sqrt(t * t + z2)
    v = math.sqrt(t * t + (1.0 - _E2) * z2)
    z0 = b2 * z_m / (_A * v)
    h = u * (1.0 - b2 / (_A * v))
    lat = math.degrees(math.atan2(z_m + _EP2 * z0, p))
    lon = wrap_lon_deg(math.degrees(math.atan2(y_m, x_m)))
    return lat, lon, h


def _frame(origin: GeoOrigin) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """(ECEF of the origin [m], the ECEF->NED rotation's rows flattened, row-major);
    ``ValueError`` for a non-finite field or a latitude outside [-90, 90]."""
    lat_deg, lon_deg, alt_m = origin
    return _frame_of(_real("origin latitude", lat_deg), _real("origin longitude", lon_deg),
                     _real("origin altitude", alt_m))


@functools.lru_cache(maxsize=16)
def _frame_of(lat_deg: float, lon_deg: float,
              alt_m: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    x0 = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sp, cp, sl, cl = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    rot = (-sp * cl, -sp * sl, cp,
           -sl, cl, 0.0,
           -cp * cl, -cp * sl, -sp)
    return x0, rot


def ned_to_geodetic(origin: GeoOrigin, n_m: float, e_m: float,
                    d_m: float) -> tuple[float, float, float]:
    """WGS-84 (latitude [deg], longitude [deg] in [-180, 180), ellipsoid height [m]) of the
    point (n, e, d) [m] of the local NED frame at ``origin``: ECEF = ECEF(origin) + R^T (n, e, d).

    Raises ``ValueError`` for a non-finite input (the origin's fields included)."""
    _finite(n=n_m, e=e_m, d=d_m)
    (x0, y0, z0), r = _frame(origin)
    x = x0 + r[0] * n_m + r[3] * e_m + r[6] * d_m
    y = y0 + r[1] * n_m + r[4] * e_m + r[7] * d_m
    z = z0 + r[2] * n_m + r[5] * e_m + r[8] * d_m
    return ecef_to_geodetic(x, y, z)


def geodetic_to_ned(origin: GeoOrigin, lat_deg: float, lon_deg: float,
                    alt_m: float) -> tuple[float, float, float]:
    """The local NED position (n, e, d) [m] at ``origin`` of a WGS-84 latitude [deg], longitude
    [deg], ellipsoid height [m]: R (ECEF(point) - ECEF(origin)).

    Raises ``ValueError`` for a non-finite input (the origin's fields included) or a latitude
    outside [-90, 90]."""
    (x0, y0, z0), r = _frame(origin)
    x, y, z = geodetic_to_ecef(lat_deg, lon_deg, alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    return (r[0] * dx + r[1] * dy + r[2] * dz,
            r[3] * dx + r[4] * dy + r[5] * dz,
            r[6] * dx + r[7] * dy + r[8] * dz)


def degE7(x_deg: float) -> int:
    """``x_deg`` [deg] in MAVLink's degE7 (1e-7 deg): the nearest integer to x * 1e7 (ties to
    even), clamped to the int32 range. Raises ``ValueError`` if ``x_deg`` is not finite."""
    v = _real("angle", x_deg)
    return max(_INT32_MIN, min(_INT32_MAX, round(v * 1.0e7)))


def from_degE7(v_degE7: int) -> float:
    """The inverse of :func:`degE7`: degE7 (1e-7 deg) -> deg (float). Raises ``ValueError``
    for a non-integer (a bool included) or a value outside int32."""
    if isinstance(v_degE7, bool) or not isinstance(v_degE7, numbers.Integral):
        raise ValueError(f"degE7 value must be an integer, not {type(v_degE7).__name__} "
                         f"{v_degE7!r}")
    v = int(v_degE7)
    if not _INT32_MIN <= v <= _INT32_MAX:
        raise ValueError(f"degE7 value {v} is outside the int32 range")
    return v / 1.0e7
