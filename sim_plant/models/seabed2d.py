"""The seabed as a surface b(x, y): bottom depth [m, positive down] over the horizontal plane.

Frames: NED, x north, y east, z DOWN positive [m]. b(x, y) > 0 is the bottom's depth [m]. A
:class:`Seabed2D` has one of three sources:

* ``profile``: a 1-D :class:`~sim_plant.models.seabed.Seabed` b1(x) extruded across track,
  b(x, y) = b1(x), bit for bit (:meth:`Seabed2D.from_profile`);
* ``grid``: depths on a rectilinear grid (strictly increasing x and y axes, any spacing),
  bilinear within a cell and constant beyond the grid's edges (the nearest edge value:
  :meth:`Seabed2D.from_grid`, :func:`load_grid_csv`, :func:`load_grid_netcdf`);
* ``func``: an analytic field (:class:`AnalyticField`), e.g. :class:`PlaneWaves`.

Named families (:func:`make_seabed2d`): every 1-D family of
:func:`~sim_plant.models.seabed.make_seabed` (``paper``, ``flat``, ``slopeN``, ``ridge``,
``step``, ``rough``, a 1-D ``x,depth`` CSV file) extruded; ``flat2d`` (25 m everywhere);
``rough2d`` / ``rough2d:RMS_M`` (:func:`rough_field`: 30 seeded plane waves, wavelengths
log-spaced 10-80 m, amplitude proportional to wavelength**1.5, directions and phases uniform from
the seed, scaled to exactly 0.5 m RMS (or RMS_M) over the reference window x in [0, 1000] m,
y in [-100, 100] m sampled every 1 m, mean 25 m; its largest slope over that window is 9.9-13.0
deg for seeds 0-9 at 0.5 m RMS); a grid CSV file (header ``x,y,depth``); a NetCDF file
(``.nc``, needs xarray).
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from sim_plant.models.seabed import (
    DEFAULT_DEPTH_M,
    HULL_RADIUS_M,
    MAX_DEPTH_M,
    ROUGH_RMS_M,
    DepthRows,
    Seabed,
    SeabedError,
    make_seabed,
)

__all__ = [
    "AnalyticField", "GridDepths", "MAX_LISTED_MISSING", "NETCDF_SUFFIXES", "PlaneWaves",
    "ROUGH2D_LAMBDA_M", "ROUGH2D_N_COMPONENTS", "ROUGH2D_REF_X_M", "ROUGH2D_REF_Y_M",
    "SEABED2D_NAMES", "Seabed2D", "contact2d", "example_grid", "is_grid_csv", "load_grid_csv",
    "load_grid_netcdf", "make_seabed2d", "rough_field", "write_grid_csv",
]

#: rough2d: number of plane waves, wavelength range [m], amplitude exponent (a_k ~ lambda**1.5),
#: and the reference window [m] (x, y) over which the RMS is set and the max slope measured.
ROUGH2D_N_COMPONENTS = 30
ROUGH2D_LAMBDA_M = (10.0, 80.0)
_ROUGH2D_BETA = 1.5
ROUGH2D_REF_X_M = (0.0, 1000.0)
ROUGH2D_REF_Y_M = (-100.0, 100.0)
_ROUGH2D_D_M = 1.0  # sampling of the reference window [m]
#: a grid CSV's missing points listed one per line; further ones are counted on one more line
MAX_LISTED_MISSING = 10
#: file suffixes read as NetCDF by make_seabed2d
NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".cdf")
#: the names make_seabed2d knows beyond make_seabed's families
SEABED2D_NAMES: tuple[str, ...] = ("flat2d", "rough2d")
_GRID_HEADER = ["x", "y", "depth"]


@runtime_checkable
class AnalyticField(Protocol):
    """An analytic bottom b(x, y) [m]: ``f(x, y)`` for scalars [m], ``f.array(xs, ys)`` for
    broadcastable arrays, ``f.slope_deg_max`` its largest |grad b| as an angle [deg]."""

    slope_deg_max: float

    def __call__(self, x: float, y: float) -> float: ...

    def array(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class PlaneWaves:
    """b(x, y) = mean + sum_i amps[i] sin(kxs[i] x + kys[i] y + phases[i]) [m].

    kxs, kys [rad/m]; phases [rad]. ``slope_deg_max`` [deg] is given by the maker (the largest
    slope over its window); ``slope_bound_deg`` = atan(sum |a_i| |k_i|) [deg] is the supremum
    over the whole plane (approached where the phases align).
    """

    mean: float
    amps: tuple[float, ...]
    kxs: tuple[float, ...]
    kys: tuple[float, ...]
    phases: tuple[float, ...]
    slope_deg_max: float
    _comps: tuple[tuple[float, float, float, float], ...] = field(
        init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_comps", tuple(zip(self.amps, self.kxs, self.kys, self.phases,
                                                     strict=True)))

    @property
    def slope_bound_deg(self) -> float:
        """atan(sum |a_i| sqrt(kx_i^2 + ky_i^2)) [deg]: no slope anywhere exceeds it."""
        return math.degrees(math.atan(sum(abs(a) * math.hypot(kx, ky)
                                          for a, kx, ky, _ in self._comps)))

    def __call__(self, x: float, y: float) -> float:
        s = self.mean
        for a, kx, ky, p in self._comps:
            s += a * math.sin(kx * x + ky * y + p)
        return s

    def array(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        xb, yb = np.broadcast_arrays(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))
        out = np.full(xb.shape, self.mean)
        for a, kx, ky, p in self._comps:
            out += a * np.sin(kx * xb + ky * yb + p)
        return out


def _axis(name: str, what: str, v: ArrayLike) -> np.ndarray:
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise SeabedError(f"seabed {name!r}: the {what} axis is not an array of numbers") from None
    if a.ndim != 1 or a.size < 2:
        raise SeabedError(f"seabed {name!r}: the {what} axis has shape {a.shape}; "
                          "at least 2 values in 1-D are needed")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        i = int(bad[0])
        raise SeabedError(f"seabed {name!r}: {what}[{i}] = {a[i]!r} is not finite")
    step = np.flatnonzero(np.diff(a) <= 0.0)
    if step.size:
        i = int(step[0]) + 1
        raise SeabedError(f"seabed {name!r}: {what}[{i}] = {a[i]:g} m is not > "
                          f"{what}[{i - 1}] = {a[i - 1]:g} m (the axis must be strictly increasing)")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class GridDepths:
    """Depths [m] on a rectilinear grid: ``depths[i, j]`` = b(xs[i], ys[j]); ``xs``, ``ys`` [m]
    strictly increasing, at least 2 each; depths finite, > 0 and <= MAX_DEPTH_M. Bilinear in a
    cell, constant (the nearest edge's value) beyond the grid. Arrays are stored read-only.

    Raises:
        SeabedError: (one line) an axis not 1-D, shorter than 2, not finite or not strictly
            increasing; depths not of shape (len(xs), len(ys)), not finite, <= 0 or deeper than
            MAX_DEPTH_M.
    """

    xs: np.ndarray
    ys: np.ndarray
    depths: np.ndarray
    name: str = "grid"
    _xl: list[float] = field(init=False, repr=False)
    _yl: list[float] = field(init=False, repr=False)
    _dl: list[list[float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = self.name
        xs, ys = _axis(n, "x", self.xs), _axis(n, "y", self.ys)
        try:
            d = np.array(self.depths, dtype=float)
        except (TypeError, ValueError):
            raise SeabedError(f"seabed {n!r}: the depths are not an array of numbers") from None
        if d.shape != (xs.size, ys.size):
            raise SeabedError(f"seabed {n!r}: depths have shape {d.shape}; expected "
                              f"(len(xs), len(ys)) = ({xs.size}, {ys.size})")
        for test, what in ((~np.isfinite(d), "is not finite"), (d <= 0.0, "is not > 0"),
                           (d > MAX_DEPTH_M, f"is deeper than the deepest ocean "
                                             f"({MAX_DEPTH_M:.0f} m)")):
            bad = np.argwhere(test)
            if bad.size:
                i, j = (int(v) for v in bad[0])
                raise SeabedError(f"seabed {n!r}: depth at x = {xs[i]:g}, y = {ys[j]:g} m "
                                  f"({d[i, j]!r}) {what}")
        d.flags.writeable = False
        object.__setattr__(self, "xs", xs)
        object.__setattr__(self, "ys", ys)
        object.__setattr__(self, "depths", d)
        object.__setattr__(self, "_xl", xs.tolist())
        object.__setattr__(self, "_yl", ys.tolist())
        object.__setattr__(self, "_dl", d.tolist())

    @property
    def slope_deg_max(self) -> float:
        """The largest |grad b| of the bilinear surface as an angle [deg]. In a cell |grad b|^2
        is convex in the cell coordinates, so its maximum is at a corner; this is exact."""
        d, hx, hy = self.depths, np.diff(self.xs)[:, None], np.diff(self.ys)[None, :]
        gx0 = (d[1:, :-1] - d[:-1, :-1]) / hx  # d/dx along the cell's low-y edge
        gx1 = (d[1:, 1:] - d[:-1, 1:]) / hx  # along its high-y edge
        gy0 = (d[:-1, 1:] - d[:-1, :-1]) / hy  # d/dy along its low-x edge
        gy1 = (d[1:, 1:] - d[1:, :-1]) / hy  # along its high-x edge
        worst = max(float(np.max(np.hypot(gx, gy))) for gx in (gx0, gx1) for gy in (gy0, gy1))
        return math.degrees(math.atan(worst))

    def __call__(self, x: float, y: float) -> float:
        xs, ys, d = self._xl, self._yl, self._dl
        i = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
        j = min(max(bisect.bisect_right(ys, y) - 1, 0), len(ys) - 2)
        tx = min(max((x - xs[i]) / (xs[i + 1] - xs[i]), 0.0), 1.0)
        ty = min(max((y - ys[j]) / (ys[j + 1] - ys[j]), 0.0), 1.0)
        r0, r1 = d[i], d[i + 1]
        return ((1.0 - tx) * ((1.0 - ty) * r0[j] + ty * r0[j + 1])
                + tx * ((1.0 - ty) * r1[j] + ty * r1[j + 1]))

    def array(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        xa, ya, d = self.xs, self.ys, self.depths
        xb, yb = np.broadcast_arrays(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))
        i = np.clip(np.searchsorted(xa, xb, side="right") - 1, 0, xa.size - 2)
        j = np.clip(np.searchsorted(ya, yb, side="right") - 1, 0, ya.size - 2)
        tx = np.clip((xb - xa[i]) / (xa[i + 1] - xa[i]), 0.0, 1.0)
        ty = np.clip((yb - ya[j]) / (ya[j + 1] - ya[j]), 0.0, 1.0)
        return ((1.0 - tx) * ((1.0 - ty) * d[i, j] + ty * d[i, j + 1])
                + tx * ((1.0 - ty) * d[i + 1, j] + ty * d[i + 1, j + 1]))


@dataclass(frozen=True)
class Seabed2D:
    """A bottom b(x, y) [m, positive down] of x, y [m] (NED).

    Give exactly one source: ``profile`` (a 1-D :class:`Seabed`, extruded: b(x, y) =
    profile.depth(x) bit for bit), ``grid`` (:class:`GridDepths`, bilinear, constant beyond its
    edges) or ``func`` (an :class:`AnalyticField`). ``slope_deg_max`` [deg]: the largest slope
    magnitude (the profile's; the grid's exact bilinear maximum; the field's own figure).

    Raises:
        SeabedError: no source or more than one.
    """

    name: str
    profile: Seabed | None = None
    grid: GridDepths | None = None
    func: AnalyticField | None = None
    slope_deg_max: float = field(init=False)

    def __post_init__(self) -> None:
        given = [s for s in (self.profile, self.grid, self.func) if s is not None]
        if len(given) != 1:
            raise SeabedError(f"seabed {self.name!r}: give exactly one of profile, grid, func "
                              f"({len(given)} given)")
        object.__setattr__(self, "slope_deg_max", float(given[0].slope_deg_max))

    @classmethod
    def from_profile(cls, seabed: Seabed, name: str | None = None) -> Seabed2D:
        """The 1-D ``seabed`` extruded across track (uniform in y); ``name`` defaults to its."""
        return cls(seabed.name if name is None else name, profile=seabed)

    @classmethod
    def from_grid(cls, xs: ArrayLike, ys: ArrayLike, depths2d: ArrayLike,
                  name: str = "grid") -> Seabed2D:
        """A bilinear grid seabed: ``depths2d[i][j]`` [m] = b(xs[i], ys[j]) (shape
        (len(xs), len(ys)), "ij" indexing), xs, ys [m].

        Raises:
            SeabedError: as :class:`GridDepths` (axes not strictly increasing or shorter than 2,
                values not finite, depths <= 0 or beyond MAX_DEPTH_M, wrong shape).
        """
        return cls(name, grid=GridDepths(xs, ys, depths2d, name))  # type: ignore[arg-type]

    @property
    def kind(self) -> str:
        """``"profile"``, ``"grid"`` or ``"analytic"``."""
        return "profile" if self.profile is not None else "grid" if self.grid is not None \
            else "analytic"

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]] | None:
        """((x_min, x_max), (y_min, y_max)) [m] of a grid (constant beyond), None for a profile
        or an analytic field (defined everywhere)."""
        g = self.grid
        if g is None:
            return None
        return (float(g.xs[0]), float(g.xs[-1])), (float(g.ys[0]), float(g.ys[-1]))

    def depth(self, x: float, y: float) -> float:
        """Bottom depth b(x, y) [m, positive down] at x, y [m]."""
        if self.profile is not None:
            return self.profile.depth(x)
        if self.grid is not None:
            return self.grid(x, y)
        assert self.func is not None
        return self.func(x, y)

    def depth_array(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Bottom depths [m] at (xs, ys) [m], broadcast together (any shapes numpy broadcasts)."""
        if self.profile is not None:
            xa = np.asarray(xs, dtype=float)
            shape = np.broadcast_shapes(xa.shape, np.shape(ys))
            return self.profile.depth_array(xa if xa.shape == shape
                                            else np.broadcast_to(xa, shape))
        if self.grid is not None:
            return self.grid.array(xs, ys)
        assert self.func is not None
        return self.func.array(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float))


def contact2d(seabed2d: Seabed2D, x: float, y: float, z: float,
              clearance_m: float = HULL_RADIUS_M) -> bool:
    """True when the hull touches the bottom: z + clearance_m >= b(x, y) (all in m)."""
    return z + clearance_m >= seabed2d.depth(x, y)


# ---- rough2d ------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=32)
def rough_field(seed: int = 0, *, mean_m: float = DEFAULT_DEPTH_M,
                rms_m: float = ROUGH_RMS_M) -> PlaneWaves:
    """The seeded 2-D roughness about ``mean_m`` [m].

    :data:`ROUGH2D_N_COMPONENTS` plane waves, wavelengths log-spaced over
    :data:`ROUGH2D_LAMBDA_M`, amplitude proportional to wavelength**1.5; from
    ``Generator(PCG64(seed))`` first the directions, then the phases, each uniform in
    [0, 2 pi). Scaled so the RMS of b - mean over the window :data:`ROUGH2D_REF_X_M` x
    :data:`ROUGH2D_REF_Y_M` sampled every 1 m is ``rms_m`` (to rounding); ``slope_deg_max`` is
    the largest |grad b| over the same samples (exact gradient, not differences). Cached
    (about 0.1 s to make).

    Raises:
        SeabedError: ``seed`` < 0 or not an integer, ``mean_m`` or ``rms_m`` not finite and
            > 0, or a mean so shallow that the field could reach depth <= 0.
    """
    if int(seed) != seed or seed < 0:
        raise SeabedError(f"rough2d seabed: seed {seed!r} is not an integer >= 0")
    for what, v in (("mean", mean_m), ("rms", rms_m)):
        if not (math.isfinite(v) and v > 0.0):
            raise SeabedError(f"rough2d seabed: {what} {v!r} m is not finite and > 0")
    n = ROUGH2D_N_COMPONENTS
    lam = np.geomspace(ROUGH2D_LAMBDA_M[0], ROUGH2D_LAMBDA_M[1], n)
    k = 2.0 * np.pi / lam
    rng = np.random.Generator(np.random.PCG64(int(seed)))
    heading = rng.uniform(0.0, 2.0 * np.pi, n)
    phases = rng.uniform(0.0, 2.0 * np.pi, n)
    kx, ky = k * np.cos(heading), k * np.sin(heading)
    a = lam ** _ROUGH2D_BETA
    d = _ROUGH2D_D_M
    gx = np.arange(ROUGH2D_REF_X_M[0], ROUGH2D_REF_X_M[1] + 0.5 * d, d)
    gy = np.arange(ROUGH2D_REF_Y_M[0], ROUGH2D_REF_Y_M[1] + 0.5 * d, d)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    h = np.zeros_like(X)
    sx = np.zeros_like(X)
    sy = np.zeros_like(X)
    for i in range(n):
        arg = kx[i] * X + ky[i] * Y + phases[i]
        h += a[i] * np.sin(arg)
        c = a[i] * np.cos(arg)
        sx += c * kx[i]
        sy += c * ky[i]
    scale = rms_m / math.sqrt(float(np.mean(h * h)))
    amps = scale * a
    if float(np.sum(amps)) >= mean_m:
        raise SeabedError(f"rough2d seabed: rms {rms_m:g} m about a mean of {mean_m:g} m could "
                          "reach the surface (depth <= 0)")
    slope = scale * float(np.max(np.hypot(sx, sy)))
    return PlaneWaves(float(mean_m), tuple(amps.tolist()), tuple(kx.tolist()),
                      tuple(ky.tolist()), tuple(phases.tolist()), math.degrees(math.atan(slope)))


# ---- files --------------------------------------------------------------------------------------

def _read(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise SeabedError(f"{p}: cannot read the seabed file: {reason}") from None


def is_grid_csv(path: str | Path) -> bool:
    """True when ``path`` is a readable text file whose first line that is not blank or a
    ``#`` comment is the header ``x,y,depth`` (whitespace around the cells tolerated)."""
    try:
        with open(path, encoding="utf-8") as f:
            for raw in f:
                line = raw.split("#", 1)[0].strip()
                if line:
                    return [c.strip() for c in line.split(",")] == _GRID_HEADER
    except (OSError, UnicodeDecodeError):
        return False
    return False


def load_grid_csv(path: str | Path) -> Seabed2D:
    """A bilinear grid seabed from a CSV file: header ``x,y,depth`` (whitespace tolerated),
    then rows ``x,y,depth`` in metres (depth positive down) in any order; blank lines and ``#``
    comments (whole-line or trailing) are skipped. The points must form a complete rectilinear
    grid (every distinct x with every distinct y exactly once; the spacing need not be uniform),
    at least 2 x 2; all finite; 0 < depth <= MAX_DEPTH_M.

    Raises:
        SeabedError: the file is missing or unreadable, or any problem of its content; one line
            per problem, ``<path>:<line>: <what is wrong>`` (a missing grid point has no line:
            ``<path>: grid point x = .., y = .. is missing``; past :data:`MAX_LISTED_MISSING`
            of them one more line counts the rest).
    """
    p = Path(path)
    text = _read(p)
    problems: list[str] = []
    seen: dict[tuple[float, float], int] = {}
    depth_of: dict[tuple[float, float], float] = {}
    rows = DepthRows(text, p, tuple(_GRID_HEADER), problems)
    for lineno, (x, y, d) in rows:
        key = (x, y)
        if key in seen:
            problems.append(f"{p}:{lineno}: duplicate point x = {x:g}, y = {y:g} m "
                            f"(first on line {seen[key]})")
            continue
        seen[key] = lineno
        depth_of[key] = d
    if not rows.header_seen:
        problems.append(f"{p}:{max(rows.last_line, 1)}: no header; expected 'x,y,depth'")
        raise SeabedError("\n".join(problems))
    xs = sorted({k[0] for k in depth_of})
    ys = sorted({k[1] for k in depth_of})
    if len(xs) < 2 or len(ys) < 2:
        if not problems:
            problems.append(f"{p}:{rows.last_line}: {len(depth_of)} point(s) with {len(xs)} distinct "
                            f"x and {len(ys)} distinct y; a grid of at least 2 x 2 is needed")
        raise SeabedError("\n".join(problems))
    missing = [(x, y) for x in xs for y in ys if (x, y) not in depth_of]
    for x, y in missing[:MAX_LISTED_MISSING]:
        problems.append(f"{p}: grid point x = {x:g}, y = {y:g} m is missing (the points' "
                        f"{len(xs)} x by {len(ys)} y values must all be present)")
    if len(missing) > MAX_LISTED_MISSING:
        problems.append(f"{p}: and {len(missing) - MAX_LISTED_MISSING} more grid points are "
                        "missing")
    if problems:
        raise SeabedError("\n".join(problems))
    depths = [[depth_of[(x, y)] for y in ys] for x in xs]
    return Seabed2D.from_grid(xs, ys, depths, name=str(p))


def write_grid_csv(path: str | Path, xs: ArrayLike, ys: ArrayLike, depths2d: ArrayLike) -> None:
    """Write a grid (``depths2d[i][j]`` [m] at (xs[i], ys[j]) [m]) as a ``x,y,depth`` CSV file
    that :func:`load_grid_csv` reads back exactly (``repr`` of the floats).

    Raises:
        SeabedError: the grid is invalid (as :meth:`Seabed2D.from_grid`).
        OSError: the file cannot be written.
    """
    g = GridDepths(xs, ys, depths2d)  # type: ignore[arg-type]
    rows = ["x,y,depth"]
    for i, x in enumerate(g.xs.tolist()):
        for j, y in enumerate(g.ys.tolist()):
            rows.append(f"{x!r},{y!r},{float(g.depths[i, j])!r}")
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")


def example_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An example grid (xs, ys, depths [m]): 200 m x 120 m (x in [0, 200], y in [-60, 60]) at
    5 m spacing; a ramp 30 m deep at x = y = 0 getting 0.03 m/m shallower northward and 0.02 m/m
    deeper eastward, plus two Gaussian bumps (3 m high, sigma 12 m, at (80, -20) and
    (150, 25) m). Largest slope 11.3 deg."""
    xs = np.arange(0.0, 200.0 + 2.5, 5.0)
    ys = np.arange(-60.0, 60.0 + 2.5, 5.0)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    d = 30.0 - 0.03 * X + 0.02 * Y
    for bx, by in ((80.0, -20.0), (150.0, 25.0)):
        d -= 3.0 * np.exp(-((X - bx) ** 2 + (Y - by) ** 2) / (2.0 * 12.0 ** 2))
    return xs, ys, d


def load_grid_netcdf(path: str | Path) -> Seabed2D:
    """A bilinear grid seabed from a NetCDF file, read with xarray (``xarray.load_dataset``).

    The variable ``depth`` if there is one, else the first 2-D data variable, depth [m]
    positive down. Its dimensions ``x`` and ``y`` [m] (any order) when it has both, else its
    two dimensions taken in the CF order (y, x). A decreasing axis is reversed.

    Raises:
        SeabedError: xarray is not installed ("reading NetCDF needs xarray: pip install
            xarray"); the file cannot be read; no 2-D variable; or the grid is invalid (as
            :meth:`Seabed2D.from_grid`).
    """
    try:
        import xarray as xr
    except ImportError:
        raise SeabedError("reading NetCDF needs xarray: pip install xarray") from None
    p = Path(path)
    try:
        ds = xr.load_dataset(p)
    except Exception as exc:  # the backends raise OSError, ValueError, KeyError, ...
        raise SeabedError(f"{p}: cannot read the NetCDF file: {exc}") from None
    if "depth" in ds.data_vars:
        da = ds["depth"]
    else:
        two_d = [v for v in ds.data_vars.values() if v.ndim == 2]
        if not two_d:
            raise SeabedError(f"{p}: no 'depth' variable and no 2-D data variable")
        da = two_d[0]
    if da.ndim != 2:
        raise SeabedError(f"{p}: variable {da.name!r} has {da.ndim} dimensions; expected 2")
    dims = tuple(str(d) for d in da.dims)
    xdim, ydim = ("x", "y") if set(dims) == {"x", "y"} else (dims[1], dims[0])
    da = da.transpose(xdim, ydim)
    xs = np.asarray(da[xdim].values, dtype=float)
    ys = np.asarray(da[ydim].values, dtype=float)
    d = np.asarray(da.values, dtype=float)
    if xs.size > 1 and xs[0] > xs[-1]:
        xs, d = xs[::-1], d[::-1, :]
    if ys.size > 1 and ys[0] > ys[-1]:
        ys, d = ys[::-1], d[:, ::-1]
    return Seabed2D.from_grid(xs, ys, d, name=str(p))


# ---- families -----------------------------------------------------------------------------------

def make_seabed2d(spec: str, *, seed: int = 0) -> Seabed2D:
    """The seabed ``spec`` names: ``flat2d`` (25 m), ``rough2d`` or ``rough2d:RMS_M``
    (:func:`rough_field` with ``seed``, RMS 0.5 m or RMS_M [m]), a grid CSV file (header
    ``x,y,depth``: :func:`load_grid_csv`), a NetCDF file (suffix in :data:`NETCDF_SUFFIXES`:
    :func:`load_grid_netcdf`), or anything :func:`make_seabed` takes (its families and 1-D
    ``x,depth`` CSV files, ``seed`` passed on), extruded across track.

    Raises:
        SeabedError: an RMS that is not a number (or not finite and > 0), a negative seed, or
            any problem :func:`make_seabed` or the file loaders raise.
    """
    name = spec.strip()
    if name == "flat2d":
        return Seabed2D.from_profile(make_seabed("flat"), name="flat2d")
    if name == "rough2d" or name.startswith("rough2d:"):
        rms = ROUGH_RMS_M
        if ":" in name:
            txt = name.split(":", 1)[1].strip()
            try:
                rms = float(txt)
            except ValueError:
                raise SeabedError(f"seabed {name!r}: RMS {txt!r} is not a number [m]") from None
        label = name if seed == 0 else f"{name}(seed={seed})"
        return Seabed2D(label, func=rough_field(seed, rms_m=rms))
    if Path(name).suffix.lower() in NETCDF_SUFFIXES:
        return load_grid_netcdf(name)
    if is_grid_csv(name):
        return load_grid_csv(name)
    return Seabed2D.from_profile(make_seabed(spec, seed=seed))
