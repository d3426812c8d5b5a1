"""Range readings as the link carries them: MAVLink ``DISTANCE_SENSOR`` fields (cm, ms) to the
core's seabed input (:class:`autopilot.seabed.RangeInput`), and back for a simulated sensor.

One reading per message: ``id`` is the beam (0 the altimeter, 1-4 the DVL beams fore,
starboard, aft, port, 5 the DVL's altitude: its shortest beam, vertical, 6 the forward-looking
sonar: its first return along the body x axis), ``orientation``
MAV_SENSOR_ROTATION_PITCH_270 (25, down) for the altimeter and the DVL's altitude,
MAV_SENSOR_ROTATION_CUSTOM (100, the direction in ``quaternion``) for a DVL beam and
MAV_SENSOR_ROTATION_NONE (0, forward) for the forward sonar (its message's ``vertical_fov``, a
MAVLink 2 extension, the cone's full width 2w [rad] where the sender fills it), ``current_distance`` [cm] within [``min_distance``, ``max_distance``] and
``signal_quality`` 0 (unknown) or 2-100 for a return; a reading outside its own min/max, or of
signal quality 1 (invalid), is "no return" (ArduPilot's and PX4's reading of the field).
``time_boot_ms`` is the measurement time on the autopilot's clock (the plant's simulated time in
lockstep); its age at the control tick is what the core uses to place the reading.

Pure functions: the in-process simulator encodes its readings with :func:`encode` and decodes
them with :func:`decode`, exactly as ``auv-plant`` and the autopilot's plant port do, so the
two runs see the same numbers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .seabed import N_BEAMS

#: the DVL's own altitude (its shortest beam times cos(tilt)): a down-looking reading that
#: stands in for the altimeter at a tick without an altimeter reading (a vehicle with a DVL
#: only); with the altimeter it is counted and not used (it is made of beams 1-4, which the
#: estimator has)
DVL_ALTITUDE_ID = N_BEAMS
#: the forward-looking sonar (MAV_SENSOR_ROTATION_NONE): its first return along the body x axis,
#: kept apart from the beams (RangeInput.fwd_r, fwd_age)
FORWARD_ID = N_BEAMS + 1

__all__ = ["LinkReading", "encode", "decode", "RangeCollector", "ORIENT_DOWN", "ORIENT_CUSTOM",
           "ORIENT_FORWARD", "QUALITY_INVALID", "beam_orientation", "DVL_ALTITUDE_ID",
           "FORWARD_ID", "set_forward_fov"]

#: MAV_SENSOR_ORIENTATION values
ORIENT_DOWN = 25  # MAV_SENSOR_ROTATION_PITCH_270
ORIENT_CUSTOM = 100  # MAV_SENSOR_ROTATION_CUSTOM
ORIENT_FORWARD = 0  # MAV_SENSOR_ROTATION_NONE
#: signal_quality of an invalid reading (no return)
QUALITY_INVALID = 1
_U16 = 65535
_NAN = math.nan


class LinkReading(NamedTuple):
    """The DISTANCE_SENSOR fields of one reading (units as the message: ms, cm, cm^2)."""

    time_boot_ms: int
    min_distance: int  # cm
    max_distance: int  # cm
    current_distance: int  # cm
    ident: int  # beam 0-4, 5 the DVL's altitude, 6 the forward sonar
    orientation: int
    covariance: int  # cm^2, 255 unknown
    signal_quality: int  # 0 unknown, 1 invalid, 100 perfect


def beam_orientation(ident: int) -> int:
    """The orientation field of beam ``ident``: 25 (down) for 0 and 5, 0 (forward) for 6, 100
    (custom) for the DVL beams 1-4."""
    if ident == FORWARD_ID:
        return ORIENT_FORWARD
    return ORIENT_DOWN if ident in (0, DVL_ALTITUDE_ID) else ORIENT_CUSTOM


def _cm(v: float) -> int:
    c = int(round(v * 100.0))
    return 0 if c < 0 else (_U16 if c > _U16 else c)


def encode(ident: int, t_meas: float, range_m: float | None, r_min_m: float, r_max_m: float,
           noise_sd_m: float = 0.0) -> LinkReading:
    """The message fields of a reading measured at t_meas [s] (None range: no return, sent as
    max_distance + 1 cm with signal quality 1)."""
    mn, mx = _cm(r_min_m), _cm(r_max_m)
    if range_m is None or not math.isfinite(range_m):
        cur, qual = min(mx + 1, _U16), QUALITY_INVALID
    else:
        cur, qual = _cm(range_m), 100
    cov = min(254, int(round((noise_sd_m * 100.0) ** 2))) if noise_sd_m > 0 else 255
    ms = int(round(t_meas * 1000.0)) & 0xFFFFFFFF
    return LinkReading(ms, mn, mx, cur, ident, beam_orientation(ident), cov, qual)


def set_forward_fov(msg: object, half_width_rad: float) -> object:
    """``msg`` (a DISTANCE_SENSOR message of the forward sonar) with its field of view set to the
    cone's full width 2w [rad] (w = ``half_width_rad``): ``vertical_fov`` and, the cone being
    round, ``horizontal_fov``, each only if the message has the field (MAVLink 2 extensions;
    a message without them is returned as it is). Returns ``msg``."""
    for name in ("vertical_fov", "horizontal_fov"):
        if hasattr(msg, name):
            setattr(msg, name, 2.0 * float(half_width_rad))
    return msg


def decode(msg: LinkReading | object, t_ctrl: float) -> tuple[int, float, float] | None:
    """(beam, range [m] (0: no return), age [s]) of a DISTANCE_SENSOR at control time t_ctrl
    [s]; None when the message is not one of ours (beam id out of 0 .. :data:`FORWARD_ID`, an
    orientation that is not the beam's: a forward reading not of orientation 0, an
    orientation-0 reading of another id, or a field that is not a number): the caller counts
    and drops it. Works on a :class:`LinkReading` or a pymavlink message (same field names)."""
    try:
        ident = int(msg.id if hasattr(msg, "id") else msg.ident)
        cur = int(msg.current_distance)
        mn = int(msg.min_distance)
        mx = int(msg.max_distance)
        qual = int(msg.signal_quality) if hasattr(msg, "signal_quality") else 0
        orient = int(msg.orientation)
        ms = int(msg.time_boot_ms)
    except (AttributeError, TypeError, ValueError, OverflowError):  # (an infinite field)
        return None
    if not 0 <= ident <= FORWARD_ID or orient != beam_orientation(ident):
        return None
    age = t_ctrl - ms / 1000.0
    if qual == QUALITY_INVALID or cur < mn or cur > mx:
        return ident, 0.0, age
    return ident, cur / 100.0, age


class RangeCollector:
    """The readings of one control tick, per beam (the newest wins; an older one replaced is
    counted in ``superseded``): ``take()`` returns the tick's (r, age, fwd_r, fwd_age) and
    clears. The DVL's altitude (:data:`DVL_ALTITUDE_ID`) goes in the altimeter's place when the
    tick has no altimeter reading (``dvl_altitude_used``), else it is counted in
    ``dvl_altitude_unused``. The forward sonar's reading (:data:`FORWARD_ID`) is kept apart:
    ``fwd_r`` [m] (NaN: none this tick; <= 0: no return), ``fwd_age`` [s]; ``forward`` counts
    the forward readings taken."""

    __slots__ = ("_r", "_a", "_any", "_dvl", "_fwd", "superseded", "dvl_altitude_used",
                 "dvl_altitude_unused", "forward")

    def __init__(self) -> None:
        self._r = [math.nan] * N_BEAMS
        self._a = [0.0] * N_BEAMS
        self._any = False
        self._dvl: tuple[float, float] | None = None
        self._fwd: tuple[float, float] | None = None
        self.superseded = 0
        self.dvl_altitude_used = 0
        self.dvl_altitude_unused = 0
        self.forward = 0

    def add(self, ident: int, r: float, age: float) -> None:
        """One decoded reading (:func:`decode`'s beam, range [m], age [s]) of this tick."""
        if ident == FORWARD_ID:
            if self._fwd is not None:
                self.superseded += 1
            self._fwd = (r, age)
            self._any = True
            return
        if ident == DVL_ALTITUDE_ID:
            if self._dvl is not None:
                self.superseded += 1
            self._dvl = (r, age)
            self._any = True
            return
        if self._r[ident] == self._r[ident]:
            self.superseded += 1
        self._r[ident] = r
        self._a[ident] = age
        self._any = True

    def take(self) -> tuple[tuple[float, ...], tuple[float, ...], float, float] | None:
        """(r, age, fwd_r, fwd_age) of the tick (the fields of
        :class:`autopilot.seabed.RangeInput` after its mode; fwd_r NaN and fwd_age 0 without a
        forward reading), or None when no reading came."""
        if not self._any:
            return None
        fwd_r, fwd_age = _NAN, 0.0
        if self._fwd is not None:
            fwd_r, fwd_age = self._fwd
            self._fwd = None
            self.forward += 1
        if self._dvl is not None:
            if self._r[0] != self._r[0]:  # no altimeter reading at this tick
                self._r[0], self._a[0] = self._dvl
                self.dvl_altitude_used += 1
            else:
                self.dvl_altitude_unused += 1
            self._dvl = None
        out = (tuple(self._r), tuple(self._a), fwd_r, fwd_age)
        self._r = [math.nan] * N_BEAMS
        self._a = [0.0] * N_BEAMS
        self._any = False
        return out
