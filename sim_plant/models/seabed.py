"""The seabed of the simulated plant: a bottom-depth profile b(x) in the vertical plane.

Frames: x forward along track [m], z DOWN positive (depth) [m]. The bottom is a function of x
only (uniform across track); b(x) > 0 is its depth [m]. A profile is either

* piecewise-linear between sorted knots (``xs``, ``depths``), constant beyond the end knots. A
  vertical cliff is two knots :data:`CLIFF_DX_M` (1 mm) apart, so the profile stays a function;
  or
* analytic: a picklable callable (:class:`AnalyticProfile`) with a scalar and an array form.

Named families (:data:`SEABED_NAMES`, :func:`make_seabed`):

``paper``  b(x) = z0 + PAPER_ALTITUDE_M + b sin(omega x / a) = 25 + 1.5 sin(x / 15): the paper's
           path (40) (x_d = a s, z_d = z0 + b sin(omega s), constants from
           ``autopilot.params.SHARED.sinusoid``) lowered by :data:`PAPER_ALTITUDE_M` = 5 m, so a
           5 m altitude set-point flies the paper's path. Max slope atan(0.1) = 5.71 deg.
``flat``   25 m.
``slopeN`` flat 25 m to x = 30 m, rising (shallower) at N deg for 8 m (to 17 m), flat for 40 m,
           falling at N deg back to 25 m, flat after. N in (0, 45] deg (``slope5``, ``slope7.5``).
``ridge``  25 m with a triangular ridge 4 m high, flanks at 12 deg, crest (21 m) at x = 70 m.
``step``   25 m to x = 50 m, a 2 m vertical cliff up (23 m) to x = 120 m, a 2 m cliff down.
``terrace`` (not in the study's grid: :data:`EXTRA_NAMES`) a seafloor shaped like ArduSub's
           terrain-following autotest: 50 m to x = 60 m, a 22 deg rise of 8 m, flat 42 m to
           x = 120 m, a 45 deg drop of 10 m, flat 52 m to x = 180 m, a 27 deg drop of 8 m,
           flat 60 m after.
``rough``  25 m plus seeded spectral roughness (:func:`rough_profile`): 40 sinusoids,
           wavelengths log-spaced 4-200 m, amplitude proportional to the wavelength (so every
           component contributes the same slope amplitude), phases uniform from the seed,
           scaled to 0.5 m RMS over x in [0, 1000] m. Its largest slope over that window is
           about 7-9 deg (seed 0: 6.7 deg; seeds 0-9: 6.7-9.3 deg); the theoretical bound
           atan(sum A_k k_k), approached only far away where the phases align, is 18-23 deg.
anything else: a CSV file (:func:`load_seabed_csv`).
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from autopilot.params import SHARED

__all__ = [
    "AnalyticProfile", "CLIFF_DX_M", "DEFAULT_DEPTH_M", "HULL_RADIUS_M", "MAX_DEPTH_M",
    "PAPER_ALTITUDE_M",
    "ROUGH_N_COMPONENTS", "ROUGH_REF_X_M", "ROUGH_RMS_M", "SEABED_NAMES", "Seabed",
    "SeabedError", "Sinusoid", "SpectralSum", "contact", "load_seabed_csv", "make_seabed", "rough_profile",
]

#: Altitude [m] of the paper's path (40) above the ``paper`` seabed.
PAPER_ALTITUDE_M = 5.0
#: Depth [m] of the flat parts of the named families.
DEFAULT_DEPTH_M = 25.0
#: Horizontal width [m] of a vertical cliff (two knots this far apart).
CLIFF_DX_M = 1e-3
#: Deepest seabed depth taken [m]: the deepest ocean (Challenger Deep, about 10,935 m) with a
#: margin. A deeper knot is an error of the file (1e308 m was flown: the range sensors and the
#: altitude figures then overflow), not a seabed.
MAX_DEPTH_M = 11_000.0
#: Hull radius [m]: REMUS 100, diameter 0.19 m.
HULL_RADIUS_M = 0.095
#: Roughness: number of sinusoids, RMS [m], and the window [m] the RMS (and the reported max
#: slope) is computed over.
ROUGH_N_COMPONENTS = 40
ROUGH_RMS_M = 0.5
ROUGH_REF_X_M = (0.0, 1000.0)
_ROUGH_LAMBDA_M = (4.0, 200.0)
_ROUGH_DX_M = 0.05  # sampling of the reference window [m]

SEABED_NAMES: tuple[str, ...] = (
    "paper", "flat", "slope5", "slope10", "slope15", "slope20", "ridge", "step", "rough",
)

_SLOPE_RE = re.compile(r"slope([0-9]+(?:\.[0-9]*)?|\.[0-9]+)")


class SeabedError(ValueError):
    """A seabed is invalid: one line per problem, ``file:line: what is wrong`` for a CSV file."""


@runtime_checkable
class AnalyticProfile(Protocol):
    """An analytic bottom profile: ``p(x)`` [m] for a scalar x [m], ``p.array(xs)`` for an
    array, ``p.slope_deg_max`` the largest |slope| [deg] it reaches (for reports)."""

    slope_deg_max: float

    def __call__(self, x: float) -> float: ...

    def array(self, xs: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Sinusoid:
    """b(x) = mean + amp sin(k x) [m]; k [rad/m]."""

    mean: float
    amp: float
    k: float

    @property
    def slope_deg_max(self) -> float:
        """atan(|amp k|) [deg]."""
        return math.degrees(math.atan(abs(self.amp * self.k)))

    def __call__(self, x: float) -> float:
        return self.mean + self.amp * math.sin(self.k * x)

    def array(self, xs: np.ndarray) -> np.ndarray:
        return self.mean + self.amp * np.sin(self.k * np.asarray(xs, dtype=float))


@dataclass(frozen=True)
class SpectralSum:
    """b(x) = mean + sum_i amps[i] sin(ks[i] x + phases[i]) [m]; ks [rad/m], phases [rad].

    ``slope_deg_max`` [deg] is given by the maker (the largest slope over its window)."""

    mean: float
    amps: tuple[float, ...]
    ks: tuple[float, ...]
    phases: tuple[float, ...]
    slope_deg_max: float
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _k: np.ndarray = field(init=False, repr=False, compare=False)
    _p: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_a", np.array(self.amps, dtype=float))
        object.__setattr__(self, "_k", np.array(self.ks, dtype=float))
        object.__setattr__(self, "_p", np.array(self.phases, dtype=float))

    def __call__(self, x: float) -> float:
        return self.mean + float(np.dot(self._a, np.sin(self._k * x + self._p)))

    def array(self, xs: np.ndarray) -> np.ndarray:
        xs = np.asarray(xs, dtype=float)
        out = np.full(xs.shape, self.mean)
        for a, k, p in zip(self.amps, self.ks, self.phases, strict=True):
            out += a * np.sin(k * xs + p)
        return out


@dataclass(frozen=True)
class Seabed:
    """A bottom profile b(x) [m, positive down] of x [m].

    Give either knots (``xs`` strictly increasing [m], ``depths`` [m] > 0, at least 2; linear
    between them, constant beyond the ends) or ``func`` (an :class:`AnalyticProfile`).

    ``slope_deg_max`` [deg]: the largest |slope| of the profile (a segment at most
    :data:`CLIFF_DX_M` wide with a rise counts as a vertical cliff, 90 deg).

    Raises:
        SeabedError: neither or both of knots and ``func``; knots of unequal lengths, fewer
            than 2, not finite, x not strictly increasing, or a depth <= 0 or beyond
            MAX_DEPTH_M.
    """

    name: str
    xs: tuple[float, ...] = ()
    depths: tuple[float, ...] = ()
    func: AnalyticProfile | None = None
    slope_deg_max: float = field(init=False)
    _xa: np.ndarray = field(init=False, repr=False, compare=False)
    _da: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.name
        if self.func is not None:
            if self.xs or self.depths:
                raise SeabedError(f"seabed {n!r}: give knots or an analytic func, not both")
            object.__setattr__(self, "slope_deg_max", float(self.func.slope_deg_max))
            object.__setattr__(self, "_xa", np.empty(0))
            object.__setattr__(self, "_da", np.empty(0))
            return
        xs = tuple(float(v) for v in self.xs)
        ds = tuple(float(v) for v in self.depths)
        if len(xs) != len(ds):
            raise SeabedError(f"seabed {n!r}: {len(xs)} xs but {len(ds)} depths")
        if len(xs) < 2:
            raise SeabedError(f"seabed {n!r}: {len(xs)} knots; at least 2 are needed")
        for i, (x, d) in enumerate(zip(xs, ds, strict=True)):
            if not (math.isfinite(x) and math.isfinite(d)):
                raise SeabedError(f"seabed {n!r}: knot {i} ({x!r}, {d!r}) is not finite")
            if d <= 0.0:
                raise SeabedError(f"seabed {n!r}: knot {i} depth {d:g} m is not > 0")
            if d > MAX_DEPTH_M:
                raise SeabedError(f"seabed {n!r}: knot {i} depth {d:g} m is deeper than the "
                                  f"deepest ocean ({MAX_DEPTH_M:.0f} m)")
            if i and x <= xs[i - 1]:
                raise SeabedError(f"seabed {n!r}: knot {i} x = {x:g} m is not > {xs[i - 1]:g} m")
        object.__setattr__(self, "xs", xs)
        object.__setattr__(self, "depths", ds)
        xa, da = np.array(xs), np.array(ds)
        xa.flags.writeable = False
        da.flags.writeable = False
        object.__setattr__(self, "_xa", xa)
        object.__setattr__(self, "_da", da)
        worst = 0.0
        for i in range(1, len(xs)):
            run, rise = xs[i] - xs[i - 1], abs(ds[i] - ds[i - 1])
            if rise == 0.0:
                continue
            ang = 90.0 if run <= CLIFF_DX_M * (1.0 + 1e-6) else math.degrees(math.atan2(rise, run))
            worst = max(worst, ang)
        object.__setattr__(self, "slope_deg_max", worst)

    @property
    def knots(self) -> bool:
        """True for a piecewise-linear (knot) profile, False for an analytic one."""
        return self.func is None

    @property
    def xs_array(self) -> np.ndarray:
        """The knots' x [m] as a read-only array (empty for an analytic profile)."""
        return self._xa

    def depth(self, x: float) -> float:
        """Bottom depth b(x) [m, positive down] at x [m]."""
        if self.func is not None:
            return self.func(x)
        xs, ds = self.xs, self.depths
        i = bisect.bisect_right(xs, x)
        if i == 0:
            return ds[0]
        if i == len(xs):
            return ds[-1]
        x0, x1 = xs[i - 1], xs[i]
        return ds[i - 1] + (ds[i] - ds[i - 1]) * (x - x0) / (x1 - x0)

    def depth_array(self, xs: np.ndarray) -> np.ndarray:
        """Bottom depths [m] at the positions ``xs`` [m] (any shape)."""
        if self.func is not None:
            return self.func.array(np.asarray(xs, dtype=float))
        return np.interp(np.asarray(xs, dtype=float), self._xa, self._da)


def contact(seabed: Seabed, x: float, z: float, clearance_m: float = HULL_RADIUS_M) -> bool:
    """True when the hull touches the bottom: z + clearance_m >= b(x) (x, z, clearance in m)."""
    return z + clearance_m >= seabed.depth(x)


# ---- named families -----------------------------------------------------------------------------

def _paper() -> Seabed:
    s = SHARED.sinusoid
    k = s["omega"] / s["a"]  # rad per m of x: s = x / a
    return Seabed("paper", func=Sinusoid(s["z0"] + PAPER_ALTITUDE_M, s["b"], k))


def _flat() -> Seabed:
    return Seabed("flat", (0.0, 1.0), (DEFAULT_DEPTH_M, DEFAULT_DEPTH_M))


def _slope(deg: float, name: str) -> Seabed:
    if not (0.0 < deg <= 45.0):
        raise SeabedError(f"seabed {name!r}: slope {deg:g} deg is not in (0, 45]")
    rise, start, top = 8.0, 30.0, 40.0
    run = rise / math.tan(math.radians(deg))
    d0, d1 = DEFAULT_DEPTH_M, DEFAULT_DEPTH_M - rise
    xs = (start, start + run, start + run + top, start + 2 * run + top)
    return Seabed(name, xs, (d0, d1, d1, d0))


def _ridge() -> Seabed:
    half = 4.0 / math.tan(math.radians(12.0))
    d0 = DEFAULT_DEPTH_M
    return Seabed("ridge", (70.0 - half, 70.0, 70.0 + half), (d0, d0 - 4.0, d0))


def _step() -> Seabed:
    d0, d1 = DEFAULT_DEPTH_M, DEFAULT_DEPTH_M - 2.0
    return Seabed("step", (50.0, 50.0 + CLIFF_DX_M, 120.0, 120.0 + CLIFF_DX_M), (d0, d1, d1, d0))


def _terrace() -> Seabed:
    t = math.tan
    r = math.radians
    x1 = 60.0 + 8.0 / t(r(22.0))
    x3 = 120.0 + 10.0 / t(r(45.0))
    x5 = 180.0 + 8.0 / t(r(27.0))
    return Seabed("terrace", (0.0, 60.0, x1, 120.0, x3, 180.0, x5, 400.0),
                  (50.0, 50.0, 42.0, 42.0, 52.0, 52.0, 60.0, 60.0))


#: named seabeds :func:`make_seabed` knows beyond :data:`SEABED_NAMES` (the study's grid)
EXTRA_NAMES: tuple[str, ...] = ("terrace",)


def rough_profile(seed: int = 0, *, mean_m: float = DEFAULT_DEPTH_M,
                  rms_m: float = ROUGH_RMS_M) -> SpectralSum:
    """The seeded spectral roughness about ``mean_m`` [m].

    :data:`ROUGH_N_COMPONENTS` sinusoids, wavelengths log-spaced 4-200 m, amplitude
    proportional to the wavelength, phases uniform in [0, 2 pi) drawn from
    ``Generator(PCG64(seed))``, scaled so the RMS of b - mean over :data:`ROUGH_REF_X_M`
    (sampled every 0.05 m) is ``rms_m``; ``slope_deg_max`` is the largest slope over that window.

    Raises:
        SeabedError: ``seed`` < 0, or ``rms_m`` not finite and > 0.
    """
    if seed < 0:
        raise SeabedError(f"rough seabed: seed {seed} is negative")
    if not (math.isfinite(rms_m) and rms_m > 0.0):
        raise SeabedError(f"rough seabed: rms {rms_m!r} m is not finite and > 0")
    lam = np.geomspace(_ROUGH_LAMBDA_M[0], _ROUGH_LAMBDA_M[1], ROUGH_N_COMPONENTS)
    k = 2.0 * np.pi / lam
    phases = np.random.Generator(np.random.PCG64(seed)).uniform(0.0, 2.0 * np.pi, lam.size)
    x = np.arange(ROUGH_REF_X_M[0], ROUGH_REF_X_M[1] + 0.5 * _ROUGH_DX_M, _ROUGH_DX_M)
    arg = np.outer(x, k) + phases
    scale = rms_m / math.sqrt(float(np.mean((np.sin(arg) @ lam) ** 2)))
    amps = scale * lam
    slope = float(np.max(np.abs(np.cos(arg) @ (amps * k))))
    return SpectralSum(float(mean_m), tuple(amps.tolist()), tuple(k.tolist()),
                       tuple(phases.tolist()), math.degrees(math.atan(slope)))


def _rough(seed: int) -> Seabed:
    return Seabed("rough" if seed == 0 else f"rough(seed={seed})", func=rough_profile(seed))


_FAMILIES: dict[str, Callable[[int], Seabed]] = {
    "paper": lambda seed: _paper(),
    "flat": lambda seed: _flat(),
    "ridge": lambda seed: _ridge(),
    "step": lambda seed: _step(),
    "rough": _rough,
    "terrace": lambda seed: _terrace(),
}


def make_seabed(spec: str, *, seed: int = 0) -> Seabed:
    """The seabed ``spec`` names: a family of :data:`SEABED_NAMES`, ``slope<deg>`` with deg in
    (0, 45], or else the path of a CSV file (:func:`load_seabed_csv`). ``seed`` is used by
    ``rough`` only.

    Raises:
        SeabedError: a slope outside (0, 45] deg, a negative seed for ``rough``, or any problem
            of the CSV file (missing, unreadable, malformed).
    """
    name = spec.strip()
    if name in _FAMILIES:
        return _FAMILIES[name](seed)
    m = _SLOPE_RE.fullmatch(name)
    if m:
        return _slope(float(m.group(1)), name)
    return load_seabed_csv(spec)


_COUNT_WORDS = {2: "two", 3: "three"}


class DepthRows:
    """The data rows of a seabed CSV text (:func:`load_seabed_csv`, the grid's
    ``seabed2d.load_grid_csv``), read as they are iterated: the header ``header`` (its last field
    the depth [m]), then rows of that many numbers; blank lines and ``#`` comments skipped.
    Iterating yields (line number, the row's values) of each good row; a row with a wrong field
    count, a value that is not a finite number, or a depth not in (0, MAX_DEPTH_M] is left out,
    its problem appended to ``problems`` (``<path>:<line>: <what>``) in line order with the
    caller's own. After the iteration: ``header_seen``, ``last_line``."""

    def __init__(self, text: str, p: Path, header: tuple[str, ...], problems: list[str]):
        self.text, self.p, self.header, self.problems = text, p, header, problems
        self.header_seen = False
        self.last_line = 0

    def __iter__(self) -> Iterator[tuple[int, tuple[float, ...]]]:
        p, header, problems = self.p, self.header, self.problems
        names = ",".join(header)
        n = len(header)
        for lineno, raw in enumerate(self.text.splitlines(), start=1):
            self.last_line = lineno
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            cells = [c.strip() for c in line.split(",")]
            if not self.header_seen:
                self.header_seen = True
                if cells != list(header):
                    problems.append(f"{p}:{lineno}: header is {line!r}; expected '{names}'")
                continue
            if len(cells) != n:
                problems.append(f"{p}:{lineno}: {len(cells)} fields in {line!r}; expected "
                                f"{names}")
                continue
            try:
                vals = tuple(float(c) for c in cells)
            except ValueError:
                problems.append(f"{p}:{lineno}: {line!r} is not {_COUNT_WORDS.get(n, n)} "
                                "numbers")
                continue
            if not all(math.isfinite(v) for v in vals):
                problems.append(f"{p}:{lineno}: {line!r} is not finite")
                continue
            d = vals[-1]
            if d <= 0.0:
                problems.append(f"{p}:{lineno}: depth {d:g} m is not > 0 (depth is positive "
                                "down)")
                continue
            if d > MAX_DEPTH_M:
                problems.append(f"{p}:{lineno}: depth {d:g} m is deeper than the deepest ocean "
                                f"({MAX_DEPTH_M:.0f} m)")
                continue
            yield lineno, vals


def load_seabed_csv(path: str | Path) -> Seabed:
    """A knot seabed from a CSV file: header ``x,depth`` (whitespace tolerated), then rows
    ``x,depth`` in metres (depth positive down); blank lines and ``#`` comments (whole-line or
    trailing) are skipped. At least 2 rows, x strictly increasing, all finite, depth > 0.

    Raises:
        SeabedError: the file is missing or unreadable, or any problem of its content; the
            message has one line per problem, ``<path>:<line>: <what is wrong>``.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise SeabedError(f"{p}: cannot read the seabed file: {reason}") from None
    problems: list[str] = []
    xs: list[float] = []
    ds: list[float] = []
    rows = DepthRows(text, p, ("x", "depth"), problems)
    for lineno, (x, d) in rows:
        if xs and x <= xs[-1]:
            problems.append(f"{p}:{lineno}: x = {x:g} m is not greater than the previous "
                            f"x = {xs[-1]:g} m (x must be strictly increasing)")
            continue
        xs.append(x)
        ds.append(d)
    if not rows.header_seen:
        problems.append(f"{p}:{max(rows.last_line, 1)}: no header; expected 'x,depth'")
    elif len(xs) < 2 and not problems:
        problems.append(f"{p}:{rows.last_line}: {len(xs)} data row(s); at least 2 are needed")
    if problems:
        raise SeabedError("\n".join(problems))
    return Seabed(str(p), tuple(xs), tuple(ds))
