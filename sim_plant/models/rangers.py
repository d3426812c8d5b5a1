"""The simulated range sensors: a down-looking altimeter, a 4-beam (Janus) DVL and, optionally, a
forward-looking single-beam sonar (:class:`ForwardSonar`).

Frames: x forward [m], z DOWN positive [m], pitch theta [rad] positive nose-up; body-to-world in
the vertical plane: body x -> world (cos th, -sin th), body z (down) -> world (sin th, cos th).
Roll is 0 and the seabed (:class:`sim_plant.models.seabed.Seabed`) is uniform across track, so only a
beam's vertical-plane components (dx, dz) decide where it hits.

A beam of tilt b from body z and azimuth a (0 forward, pi/2 starboard) points along
(sin b cos a, sin b sin a, cos b) in body axes, i.e. in the world vertical plane

    dx = cos th sin b cos a + sin th cos b,    dz = -sin th sin b cos a + cos th cos b.

Nose-up pitch swings the fore beam forward (its range over a flat bottom grows, 5 / cos(30 + th)
at 5 m altitude) and the aft beam towards the vertical (5 / cos(30 - th)).

:func:`cast` gives the true slant range; :class:`RangeSensorModel` turns it into timed readings
with rate, latency, noise, dropouts, outliers and "bottom lost" windows (:class:`RangeStream`).

The forward-looking sonar (issue 27 item 3; off by default: ``RangeSensorModel.forward``) looks
along the body x axis (MAVLink ``MAV_SENSOR_ROTATION_NONE``, ``DISTANCE_SENSOR`` id
:data:`FORWARD_ID` = 6). Its conical beam of vertical half-width w is modelled by its first
return: the shortest of K rays at depressions e_k = w k / (K - 1), k = 0 .. K-1, below the body
x axis (:func:`forward_rays`, :func:`cast_forward`). The rays above the axis are not cast: over a
height-field seabed b(x) a ray at elevation +e lies above the axis ray at every x ahead, so it
meets the bottom at a horizontal distance no shorter than the axis ray's and, level or nose-up,
never returns first. (Nose-down, on a face steeper than the rays, its slant range can be shorter
by the factor cos(theta) / cos(theta + w): 5 % at 10 deg nose-down with w = 10 deg; the
model leaves that out.)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim_plant.models.seabed import Seabed

__all__ = [
    "ALTIMETER_ID", "DVL_ALTITUDE_ID", "ALTIMETER_NOISE", "ARDUSUB_OUTLIERS", "Beam", "DEFAULT_BEAMS",
    "FORWARD_ID", "ForwardSonar", "MARCH_STEP_M", "RangeSensorModel", "RangeStream", "Reading",
    "TOL_M", "beam_direction", "cast", "cast_forward", "forward_rays",
]

#: Largest step [m] of the ray march, and the bisection tolerance [m] of the hit.
MARCH_STEP_M = 0.05
TOL_M = 1e-4
#: The beam id of the altimeter (it samples at ``rate_hz_alt``; every other beam is a DVL beam).
ALTIMETER_ID = 0
#: the DVL's own altitude: its shortest beam's range times cos(tilt), reported as one more
#: down-looking DISTANCE_SENSOR (as a DVL driver gives ArduSub and PX4 their altitude)
DVL_ALTITUDE_ID = 5
#: the forward-looking sonar (body x axis, MAV_SENSOR_ROTATION_NONE): autopilot.ranges.FORWARD_ID
FORWARD_ID = 6
_CHUNK = 256  # samples per march chunk


@dataclass(frozen=True)
class Beam:
    """One acoustic beam: ``ident``; ``tilt_rad`` from the body z (down) axis [rad];
    ``azimuth_rad`` about body z [rad] (0 forward, pi/2 starboard); valid slant ranges
    [``r_min_m``, ``r_max_m``] [m].

    Raises:
        ValueError: a value not finite, tilt outside [0, pi/2], r_min < 0 or r_max <= r_min.
    """

    ident: int
    tilt_rad: float
    azimuth_rad: float
    r_min_m: float
    r_max_m: float

    def __post_init__(self) -> None:
        vals = (self.tilt_rad, self.azimuth_rad, self.r_min_m, self.r_max_m)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"beam {self.ident}: tilt, azimuth and ranges must be finite")
        if not (0.0 <= self.tilt_rad <= math.pi / 2):
            raise ValueError(f"beam {self.ident}: tilt {self.tilt_rad!r} rad is not in [0, pi/2]")
        if not (0.0 <= self.r_min_m < self.r_max_m):
            raise ValueError(f"beam {self.ident}: range [{self.r_min_m:g}, {self.r_max_m:g}] m "
                             "needs 0 <= r_min < r_max")


_JANUS = math.radians(30.0)
#: Id 0: the altimeter (straight down, 0.1-100 m); ids 1-4: the DVL's Janus beams, tilt 30 deg,
#: fore, starboard, aft, port (azimuth 0, 90, 180, 270 deg), 0.5-50 m.
DEFAULT_BEAMS: tuple[Beam, ...] = (
    Beam(ALTIMETER_ID, 0.0, 0.0, 0.1, 100.0),
    Beam(1, _JANUS, 0.0, 0.5, 50.0),
    Beam(2, _JANUS, math.pi / 2, 0.5, 50.0),
    Beam(3, _JANUS, math.pi, 0.5, 50.0),
    Beam(4, _JANUS, 3 * math.pi / 2, 0.5, 50.0),
)


def beam_direction(theta: float, beam: Beam) -> tuple[float, float]:
    """The beam's unit direction's world vertical-plane components (dx, dz) at pitch theta
    [rad] (the lateral part is left out: it does not change where the beam hits)."""
    sb, cb = math.sin(beam.tilt_rad), math.cos(beam.tilt_rad)
    fwd = sb * math.cos(beam.azimuth_rad)
    st, ct = math.sin(theta), math.cos(theta)
    return ct * fwd + st * cb, -st * fwd + ct * cb


def cast(seabed: Seabed, x: float, z: float, theta: float, beam: Beam) -> float | None:
    """Slant range [m] from (x, z) [m] along ``beam`` at pitch ``theta`` [rad] to the seabed.

    0.0 when (x, z) is at or below the bottom; None when the beam points upward (dz < 0) or
    does not reach the bottom within ``beam.r_max_m``. The ray is marched in steps of at most
    :data:`MARCH_STEP_M`; on a knot seabed the points where it crosses a knot's x are added,
    so between two samples both the ray and the bottom are linear and no feature (a cliff two
    knots 1 mm apart, a spike narrower than a step) is skipped. The first bracket is bisected
    to :data:`TOL_M` and the range interpolated linearly within it (exact on a linear piece).
    """
    b0 = seabed.depth(x)
    if z >= b0:
        return 0.0
    dx, dz = beam_direction(theta, beam)
    if dz < 0.0:
        return None
    r_max = beam.r_max_m
    n = max(1, math.ceil(r_max / MARCH_STEP_M))
    grid = np.linspace(0.0, r_max, n + 1)
    if seabed.knots and dx != 0.0:
        xa = seabed.xs_array
        x_end = x + dx * r_max
        lo, hi = (x, x_end) if dx > 0 else (x_end, x)
        inside = xa[(xa > lo) & (xa < hi)]
        if inside.size:
            grid = np.union1d(grid, (inside - x) / dx)
    g_prev, r_prev = z - b0, 0.0
    for start in range(1, grid.size, _CHUNK):
        r = grid[start:start + _CHUNK]
        g = z + dz * r - seabed.depth_array(x + dx * r)
        hit = np.flatnonzero(g >= 0.0)
        if hit.size:
            i = int(hit[0])
            if i:
                r_prev, g_prev = float(r[i - 1]), float(g[i - 1])
            return _refine(seabed, x, z, dx, dz, r_prev, g_prev, float(r[i]), float(g[i]))
        r_prev, g_prev = float(r[-1]), float(g[-1])
    return None


def _refine(seabed: Seabed, x: float, z: float, dx: float, dz: float,
            lo: float, g_lo: float, hi: float, g_hi: float) -> float:
    """Bisect g(r) = z + dz r - b(x + dx r) on [lo, hi] (g_lo < 0 <= g_hi) to TOL_M, then
    interpolate linearly within the last bracket."""
    while hi - lo > TOL_M:
        mid = 0.5 * (lo + hi)
        g = z + dz * mid - seabed.depth(x + dx * mid)
        if g >= 0.0:
            hi, g_hi = mid, g
        else:
            lo, g_lo = mid, g
    return lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)


@dataclass(frozen=True)
class ForwardSonar:
    """The forward-looking single-beam sonar: ``half_width_rad`` [rad] the vertical half-width w
    of its conical beam (default 10 deg: a 20 deg cone, an obstacle-avoidance sonar's; a 6 deg
    cone on the body axis looks over a cliff at the vehicle's depth: the vehicle flies about
    3.7 deg nose-up), ``rays`` K >= 2 the
    rays its first return is the minimum of (:func:`forward_rays`), ``rate_hz`` [Hz] its ping
    rate (on the control grid, as the other beams; its own schedule), valid ranges
    [``r_min_m``, ``r_max_m``] [m] (0.5-30 m). Noise, dropouts, outliers, latency and lost windows
    are the :class:`RangeSensorModel`'s, as for every other beam.

    Raises:
        ValueError: (one line) a value not finite; w not in (0, 45 deg]; K not an integer in
            [2, 64]; a rate <= 0; r_min < 0 or r_max <= r_min.
    """

    half_width_rad: float = math.radians(10.0)
    rays: int = 7
    rate_hz: float = 5.0
    r_min_m: float = 0.5
    r_max_m: float = 30.0

    def __post_init__(self) -> None:
        for name in ("half_width_rad", "rate_hz", "r_min_m", "r_max_m"):
            _finite(f"forward {name}", getattr(self, name))
        if not 0.0 < self.half_width_rad <= math.pi / 4:
            raise ValueError(f"forward half-width {math.degrees(self.half_width_rad):g} deg is "
                             "not in (0, 45]")
        if isinstance(self.rays, bool) or int(self.rays) != self.rays or not 2 <= self.rays <= 64:
            raise ValueError(f"forward rays = {self.rays!r} is not an integer in [2, 64]")
        if self.rate_hz <= 0.0:
            raise ValueError(f"forward rate {self.rate_hz!r} Hz is not > 0")
        if not 0.0 <= self.r_min_m < self.r_max_m:
            raise ValueError(f"forward range [{self.r_min_m:g}, {self.r_max_m:g}] m needs "
                             "0 <= r_min < r_max")

    @property
    def beam(self) -> Beam:
        """The sensor as one :class:`Beam` (id :data:`FORWARD_ID`, along body x: tilt 90 deg,
        azimuth 0; its valid ranges): what its readings carry."""
        return Beam(FORWARD_ID, math.pi / 2, 0.0, self.r_min_m, self.r_max_m)


def forward_rays(fwd: ForwardSonar) -> tuple[Beam, ...]:
    """The K rays of the forward sonar's cone: depressions e_k = w k / (K - 1) below the body x
    axis, k = 0 .. K-1, each a :class:`Beam` of tilt 90 deg - e_k [rad] from body z, azimuth 0,
    id :data:`FORWARD_ID` and the sensor's valid ranges (cast as every other beam)."""
    k1 = fwd.rays - 1
    return tuple(Beam(FORWARD_ID, math.pi / 2 - fwd.half_width_rad * k / k1, 0.0, fwd.r_min_m,
                      fwd.r_max_m) for k in range(fwd.rays))


def cast_forward(seabed: Seabed, x: float, z: float, theta: float,
                 rays: tuple[Beam, ...]) -> float | None:
    """The forward sonar's true first return [m] from (x, z) [m] at pitch ``theta`` [rad]: the
    shortest :func:`cast` of its ``rays`` (:func:`forward_rays`); None when no ray reaches the
    bottom within its range (or every ray points upward: a nose-up pitch beyond w); 0.0 at or
    below the bottom."""
    best = None
    for ray in rays:
        r = cast(seabed, x, z, theta, ray)
        if r is not None and (best is None or r < best):
            best = r
    return best


class Reading(NamedTuple):
    """One delivered reading: beam ``ident``; ``t_meas`` [s] when it was measured;
    ``range_m`` [m] slant range, None for no return (dropout, out of range, lost window);
    the beam's ``r_min_m``, ``r_max_m`` [m]; ``noise_sd_m`` [m] of the Gaussian noise (for the
    message's covariance)."""

    ident: int
    t_meas: float
    range_m: float | None
    r_min_m: float
    r_max_m: float
    noise_sd_m: float


def _finite(name: str, v: float) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {v!r} is not a number") from None
    if not math.isfinite(f):
        raise ValueError(f"{name} = {v!r} is not finite")
    return f


@dataclass(frozen=True)
class RangeSensorModel:
    """The range sensors' error and timing model.

    * Rates: the altimeter (beam :data:`ALTIMETER_ID`) measures at ``rate_hz_alt`` [Hz], the DVL
      beams (all others) together at ``rate_hz_dvl`` [Hz], on the control grid: a beam measures
      at the control step whose time first reaches its next sample time n / rate (n = 0, 1, ...;
      at t = 0 first). Rates must not exceed the control rate (checked by :meth:`stream`).
    * ``latency_s`` [s]: a reading measured at t_m is delivered at the first control step with
      t >= t_m + latency; its ``t_meas`` stays t_m.
    * ``noise_sd_m`` [m]: zero-mean Gaussian noise added to the true range.
    * ``dropout_p``: probability that a reading has no return.
    * Outliers, ``outlier_rate_hz`` [1/s] Poisson arrivals per beam, ``outlier_mean_m``,
      ``outlier_sd_m`` [m], as in ArduSub's synthetic-seafloor SITL rangefinder
      (ArduPilot ``libraries/AP_Scripting/examples/sub_test_synthetic_seafloor.lua``, the
      NoiseModel of ``add_noise_funcfactory``): at each sample, with the probability
      1 - exp(-rate dt) of at least one arrival in the interval dt since the beam's previous
      sample (1 / rate for the first), an outlier N(mean, sd) is ADDED to the already noisy range
      (it does not replace it). ArduSub's config bundle 2 is 0.1 m noise, 0.2 outliers/s, mean
      5 m, sd 2 m (:data:`ARDUSUB_OUTLIERS`).
    * ``lost``: windows [t0, t1) [s] in which every beam has no return (t_meas inside).
    * A range below 0 after noise and outlier is clipped to 0; one outside [r_min, r_max] is no
      return. So is a beam that does not reach the bottom within r_max, and one measured with the
      vehicle at or below the bottom (range 0 < r_min).
    * ``forward``: the forward-looking sonar (``forward_sonar``: :class:`ForwardSonar`, id
      :data:`FORWARD_ID`) measures at its own ``forward_sonar.rate_hz`` with the same noise sd,
      dropout probability, outliers (per beam), latency and lost windows as every beam; its
      true range is :func:`cast_forward` (the first return of its K rays), no return beyond
      its ``r_max_m`` (30 m) or below its ``r_min_m`` (0.5 m). It is not a DVL beam (the DVL's
      altitude does not use it).
    * Determinism: one ``Generator(PCG64)`` per beam, spawned from ``SeedSequence(seed)``; each
      measurement of a beam draws the same four numbers in the same order (two standard
      normals: noise, outlier size; two uniforms: dropout, outlier arrival) whatever the settings, so streams are reproducible bit for
      bit, independent of latency, and models differing only in magnitudes share their draws.
      The forward sonar's generator is child ``len(beams)`` of the same SeedSequence (spawned
      after the beams'), so fitting it leaves every other beam's draws unchanged.

    Raises:
        ValueError: (one line) no beams or duplicate beam ids; a rate not finite and > 0; a
            latency, noise sd, outlier rate or outlier sd negative or not finite; a dropout
            probability outside [0, 1]; a seed < 0; a lost window not finite with t0 < t1;
            ``forward_sonar`` not a ForwardSonar, or with ``forward`` a beam of id FORWARD_ID.
    """

    beams: tuple[Beam, ...] = DEFAULT_BEAMS
    rate_hz_alt: float = 10.0
    rate_hz_dvl: float = 5.0
    latency_s: float = 0.0
    noise_sd_m: float = 0.0
    dropout_p: float = 0.0
    outlier_rate_hz: float = 0.0
    outlier_mean_m: float = 5.0
    outlier_sd_m: float = 2.0
    seed: int = 0
    lost: tuple[tuple[float, float], ...] = ()
    #: the altimeter fitted (False: a vehicle with the DVL only; its altitude stands in)
    altimeter: bool = True
    #: the DVL reports its altitude (the shortest beam) beside each beam's range
    dvl_altitude: bool = True
    #: the forward-looking sonar fitted (False, the default: a vehicle without it, whose
    #: streams are bit for bit those of before the sensor existed)
    forward: bool = False
    #: the forward sonar's beam, rate and ranges (used when ``forward``)
    forward_sonar: ForwardSonar = ForwardSonar()

    def __post_init__(self) -> None:
        beams = tuple(self.beams)
        if not beams:
            raise ValueError("RangeSensorModel: no beams")
        ids = [b.ident for b in beams]
        if len(set(ids)) != len(ids):
            raise ValueError(f"RangeSensorModel: duplicate beam ids in {ids}")
        object.__setattr__(self, "beams", beams)
        for name in ("rate_hz_alt", "rate_hz_dvl"):
            if _finite(name, getattr(self, name)) <= 0.0:
                raise ValueError(f"{name} = {getattr(self, name)!r} Hz is not > 0")
        for name in ("latency_s", "noise_sd_m", "outlier_rate_hz", "outlier_sd_m"):
            if _finite(name, getattr(self, name)) < 0.0:
                raise ValueError(f"{name} = {getattr(self, name)!r} is negative")
        _finite("outlier_mean_m", self.outlier_mean_m)
        if not (0.0 <= _finite("dropout_p", self.dropout_p) <= 1.0):
            raise ValueError(f"dropout_p = {self.dropout_p!r} is not in [0, 1]")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed = {self.seed!r} is not an integer >= 0")
        lost = []
        for w in self.lost:
            try:
                t0, t1 = (float(v) for v in w)
            except (TypeError, ValueError):
                raise ValueError(f"lost window {w!r} is not a pair (t0, t1) of numbers") from None
            if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
                raise ValueError(f"lost window {w!r} needs finite t0 < t1 [s]")
            lost.append((t0, t1))
        object.__setattr__(self, "lost", tuple(lost))
        if not isinstance(self.forward_sonar, ForwardSonar):
            raise ValueError(f"forward_sonar = {self.forward_sonar!r} is not a ForwardSonar")
        if not isinstance(self.forward, bool):
            raise ValueError(f"forward = {self.forward!r} is not true or false")
        if self.forward and FORWARD_ID in ids:
            raise ValueError(f"RangeSensorModel: beam id {FORWARD_ID} is the forward sonar's")

    def rate_hz(self, beam: Beam) -> float:
        """The sample rate [Hz] of ``beam``: ``rate_hz_alt`` for the altimeter, the forward
        sonar's for id :data:`FORWARD_ID` with ``forward``, else the DVL's."""
        if beam.ident == ALTIMETER_ID:
            return self.rate_hz_alt
        if self.forward and beam.ident == FORWARD_ID:
            return self.forward_sonar.rate_hz
        return self.rate_hz_dvl

    def all_beams(self) -> tuple[Beam, ...]:
        """The beams measured, in stream order: ``beams``, then the forward sonar's
        (:attr:`ForwardSonar.beam`) with ``forward``."""
        return self.beams + ((self.forward_sonar.beam,) if self.forward else ())

    def stream(self, seabed: Seabed, h: float) -> RangeStream:
        """A reading stream over ``seabed`` for the control period ``h`` [s].

        Raises:
            ValueError: h not finite and > 0, or a rate above the control rate 1 / h.
        """
        return RangeStream(self, seabed, h)


#: ArduSub's synthetic-seafloor bundle 2: 0.1 m noise, 0.2 outliers/s of N(5 m, 2 m) added.
ARDUSUB_OUTLIERS = RangeSensorModel(noise_sd_m=0.1, outlier_rate_hz=0.2, outlier_mean_m=5.0,
                                    outlier_sd_m=2.0)
#: Altimeter-grade Gaussian noise only, 0.1 m.
ALTIMETER_NOISE = RangeSensorModel(noise_sd_m=0.1)


class RangeStream:
    """The readings of a :class:`RangeSensorModel` over a seabed, one call per control step.

    ``stream(t, x, z, theta)`` with the TRUE state at control time t = k h [s] (x, z [m], theta
    [rad]), in order, returns the readings delivered at this step (possibly empty), sorted by
    (t_meas, ident): the beams', the DVL's altitude (id 5), then the forward sonar's (id 6, with
    ``model.forward``).

    Raises:
        ValueError: at construction, h not finite and > 0 or a rate above 1 / h (the forward
            sonar's rate too); at a call, t
            not finite or earlier than the previous call's.
    """

    def __init__(self, model: RangeSensorModel, seabed: Seabed, h: float) -> None:
        h = _finite("h", h)
        if h <= 0.0:
            raise ValueError(f"h = {h!r} s is not > 0")
        rates = [("rate_hz_alt", model.rate_hz_alt), ("rate_hz_dvl", model.rate_hz_dvl)]
        if model.forward:
            rates.append(("forward rate", model.forward_sonar.rate_hz))
        for name, rate in rates:
            if rate * h > 1.0 + 1e-9:
                raise ValueError(f"{name} = {rate:g} Hz is above the control rate {1.0 / h:g} Hz")
        self.model = model
        self.seabed = seabed
        self.h = h
        self._eps = 1e-6 * h
        beams = model.all_beams()
        self._beams = beams
        #: the index of the forward sonar in the stream's beams (-1: not fitted)
        self._fwd_i = len(model.beams) if model.forward else -1
        self._fwd_rays = forward_rays(model.forward_sonar) if model.forward else ()
        children = np.random.SeedSequence(int(model.seed)).spawn(len(beams))
        self._rng = [np.random.Generator(np.random.PCG64(c)) for c in children]
        self._rate = [model.rate_hz(b) for b in beams]
        self._next_n = [0] * len(beams)
        self._t_last: list[float | None] = [None] * len(beams)
        self._pending: deque[Reading] = deque()
        self._t_prev = -math.inf

    def _lost(self, t: float) -> bool:
        return any(t0 <= t < t1 for t0, t1 in self.model.lost)

    def _true_range(self, beam: Beam, x: float, z: float, theta: float) -> float | None:
        """The true slant range [m] of ``beam`` from the pose (:func:`cast`; a 3-D stream,
        sim_plant.models.rangers3, overrides it)."""
        return cast(self.seabed, x, z, theta, beam)

    def _forward_range(self, x: float, z: float, theta: float) -> float | None:
        """The forward sonar's true first return [m]: the shortest :meth:`_true_range` of its
        rays (:func:`cast_forward`; a 3-D stream's rays are cast through its whole pose)."""
        best = None
        for ray in self._fwd_rays:
            r = self._true_range(ray, x, z, theta)
            if r is not None and (best is None or r < best):
                best = r
        return best

    def _measure(self, i: int, t: float, x: float, z: float, theta: float) -> Reading:
        m, beam = self.model, self._beams[i]
        rng = self._rng[i]
        noise, out = rng.standard_normal(2)
        u_drop, u_out = rng.random(2)
        dt = 1.0 / self._rate[i] if self._t_last[i] is None else t - self._t_last[i]
        self._t_last[i] = t
        r = (self._forward_range(x, z, theta) if i == self._fwd_i
             else self._true_range(beam, x, z, theta))
        if r is not None and (self._lost(t) or u_drop < m.dropout_p):
            r = None
        if r is not None:
            r += m.noise_sd_m * noise
            if m.outlier_rate_hz > 0.0 and u_out < -math.expm1(-m.outlier_rate_hz * dt):
                r += m.outlier_mean_m + m.outlier_sd_m * out
            r = max(r, 0.0)
            if not (beam.r_min_m <= r <= beam.r_max_m):
                r = None
        return Reading(beam.ident, t, r, beam.r_min_m, beam.r_max_m, m.noise_sd_m)

    def __call__(self, t: float, x: float, z: float, theta: float) -> list[Reading]:
        t = _finite("t", t)
        if t < self._t_prev:
            raise ValueError(f"t = {t!r} s is earlier than the previous step's {self._t_prev!r} s")
        self._t_prev = t
        m = self.model
        shortest = None  # (vertical range [m], its beam) of this step's DVL readings
        dvl_beams = 0
        fwd_rd = None  # the forward sonar's reading of this step
        for i, rate in enumerate(self._rate):
            if t + self._eps >= self._next_n[i] / rate:
                beam = self._beams[i]
                rd = self._measure(i, t, x, z, theta)
                self._next_n[i] = math.floor((t + self._eps) * rate) + 1
                if beam.ident == ALTIMETER_ID:
                    if m.altimeter:
                        self._pending.append(rd)
                    continue
                if i == self._fwd_i:  # the forward sonar: after the DVL's altitude (below)
                    fwd_rd = rd
                    continue
                self._pending.append(rd)
                dvl_beams += 1
                if rd.range_m is not None:
                    v = rd.range_m * math.cos(beam.tilt_rad)
                    if shortest is None or v < shortest[0]:
                        shortest = (v, beam)
        if dvl_beams and m.dvl_altitude:
            # the DVL's altitude: its shortest beam, vertical (no return: none of them)
            dvl = [b for b in m.beams if b.ident != ALTIMETER_ID]
            lo = min(b.r_min_m * math.cos(b.tilt_rad) for b in dvl)
            hi = max(b.r_max_m * math.cos(b.tilt_rad) for b in dvl)
            self._pending.append(Reading(DVL_ALTITUDE_ID, t, None if shortest is None
                                         else shortest[0], lo, hi, m.noise_sd_m))
        if fwd_rd is not None:  # id 6: last, so the pending readings stay in (t_meas, ident)
            self._pending.append(fwd_rd)
        out: list[Reading] = []
        lat = self.model.latency_s
        while self._pending and t + self._eps >= self._pending[0].t_meas + lat:
            out.append(self._pending.popleft())
        return out

