"""Random seabeds: families x parameters, drawn deterministically per (seed, index) (issue 26,
item 3: "a random-seabed generator so that a study can draw 100,000 different seabeds").

Every seabed is a :class:`sim_plant.models.seabed.Seabed` the compiled closed loop flies
(sim_plant/compiled/loop.py): knots, a :class:`~sim_plant.models.seabed.Sinusoid` or a
:class:`~sim_plant.models.seabed.SpectralSum`. Frames as in sim_plant/models/seabed.py: x
forward [m], depth positive down [m]; the flat parts are at :data:`BASE_DEPTH_M`.

Families (:data:`RANDOM_FAMILIES`) and their parameters (ranges in :data:`RANGES`, uniform):

``ramp``       a ramp of ``slope_deg`` for ``length_m`` of track, up (``sign`` +1: shallower) or
               down (-1), starting at ``x0_m``; flat before and after.
``ridge``      a triangular ridge of ``height_m`` with flanks of ``slope_deg``, its foot at
               ``x0_m``.
``step``       a vertical step (two knots CLIFF_DX_M apart) of ``height_m``, up (``sign`` +1)
               or down (-1), at ``x0_m``; flat after it.
``cliff``      a drop-off: a face of ``face_deg`` (steeper than the path) going *down*
               ``height_m`` at ``x0_m``, deeper after it.
``sinusoid``   b = BASE_DEPTH_M + amp sin(2 pi x / wavelength): ``amp_m``, ``wavelength_m``.
``rough``      spectral roughness: :data:`ROUGH_N` sinusoids, wavelengths log-spaced over
               :data:`ROUGH_LAMBDA_M`, amplitude proportional to the wavelength below the
               ``corner_m`` wavelength (the same slope per component) and constant above it,
               phases uniform, scaled to ``rms_m`` over :data:`WINDOW_M`.
``ramp+step``  a ramp (``sign``) followed, ``gap_m`` later, by a step (``height_m``,
               ``step_sign``) (knots).
``swell+rough`` a sinusoid plus spectral roughness (one SpectralSum).

Feasibility (the seabed study's notion, sim_plant/studies/seabed_study.py ``_why``): the path
the autopilot generates climbs at most SB_SLOPE_DEG (15 deg, what the vehicle flies with its fin
under 0.9-1.1 x the disturbance (39)). A seabed is *feasible* when no rise (depth decreasing with
x, the direction of travel) is steeper than that over the window flown (:data:`WINDOW_M`);
descents of any slope are feasible (the vehicle gains altitude). The ranges are bounded so that
every family but ``step`` and ``ramp+step`` with a step up (``sign`` / ``step_sign`` +1)
draws only feasible seabeds: the
ramps' and ridges' slopes are at most SB_SLOPE_DEG, the sinusoid's amplitude is capped by
tan(SB_SLOPE_DEG) wavelength / (2 pi), the roughness's rms is reduced (by halving) until its
steepest rise over the window is within the limit. A step up is a vertical cliff (90 deg):
infeasible by this notion, kept because the fixed study flies one (``step``).

The total relief is bounded (:data:`MAX_RELIEF_M`) so that at the study's highest set-point
(10 m) the vehicle stays below the surface and above FS_DEPTH_MAX_M (100 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .seabed import CLIFF_DX_M, Seabed, Sinusoid, SpectralSum

__all__ = ["RANDOM_FAMILIES", "RANGES", "BASE_DEPTH_M", "MAX_RELIEF_M", "SLOPE_LIMIT_DEG",
           "WINDOW_M", "ROUGH_N", "ROUGH_LAMBDA_M", "RandomSeabed", "draw_seabed",
           "draw_random", "random_family", "random_name", "seabed_of", "max_rise_deg", "feasible"]

#: Depth [m] of the flat parts.
BASE_DEPTH_M = 30.0
#: Largest excursion [m] from BASE_DEPTH_M of any drawn seabed (up or down).
MAX_RELIEF_M = 12.0
#: The path's slope limit SB_SLOPE_DEG [deg] (autopilot/data/params.toml), the feasibility bound.
SLOPE_LIMIT_DEG = 15.0
#: The window [m] of x the slopes and the roughness's rms are judged over (the study's runs
#: start at x = -4 m and fly 210 s at 1.25 m/s: to about 260 m).
WINDOW_M = (-10.0, 300.0)
_DX_M = 0.05  # sampling of the window [m]
#: Roughness: number of components and wavelength band [m].
ROUGH_N = 24
ROUGH_LAMBDA_M = (4.0, 200.0)

#: The families, drawn with equal probability.
RANDOM_FAMILIES: tuple[str, ...] = ("ramp", "ridge", "step", "cliff", "sinusoid", "rough",
                                    "ramp+step", "swell+rough")

#: Parameter ranges [low, high] (uniform draws), units in the names; ``sign`` is +1 or -1.
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "ramp": {"slope_deg": (2.0, SLOPE_LIMIT_DEG), "length_m": (5.0, 60.0),
             "x0_m": (15.0, 60.0)},
    "ridge": {"slope_deg": (2.0, SLOPE_LIMIT_DEG), "height_m": (0.5, 8.0),
              "x0_m": (15.0, 60.0)},
    "step": {"height_m": (0.25, 3.0), "x0_m": (15.0, 60.0)},
    "cliff": {"face_deg": (30.0, 80.0), "height_m": (1.0, 10.0), "x0_m": (15.0, 60.0)},
    "sinusoid": {"amp_m": (0.25, 4.0), "wavelength_m": (15.0, 200.0)},
    "rough": {"rms_m": (0.1, 1.0), "corner_m": (10.0, 100.0)},
    "ramp+step": {"slope_deg": (2.0, SLOPE_LIMIT_DEG), "length_m": (5.0, 40.0),
                  "x0_m": (15.0, 40.0), "height_m": (0.25, 2.0), "gap_m": (10.0, 60.0)},
    "swell+rough": {"amp_m": (0.25, 3.0), "wavelength_m": (30.0, 200.0),
                    "rms_m": (0.1, 0.5), "corner_m": (10.0, 100.0)},
}


@dataclass(frozen=True)
class RandomSeabed:
    """One draw: its (seed, index), family, parameters (name -> value, units in the names),
    the seabed, its steepest rise over WINDOW_M [deg] and whether it is feasible."""

    seed: int
    index: int
    family: str
    params: dict
    seabed: Seabed
    max_rise_deg: float
    feasible: bool

    @property
    def name(self) -> str:
        """``r<seed>-<index>-<family>``: unique per (seed, index)."""
        return f"r{self.seed}-{self.index}-{self.family}"


def _window() -> np.ndarray:
    return np.arange(WINDOW_M[0], WINDOW_M[1] + 0.5 * _DX_M, _DX_M)


def max_rise_deg(seabed: Seabed) -> float:
    """The steepest rise [deg] (depth decreasing with x) of ``seabed`` over WINDOW_M: exact
    over the knots' segments (a cliff up, CLIFF_DX_M wide, counts 90 deg); sampled every
    0.05 m for an analytic profile (finite differences)."""
    if seabed.knots:
        worst = 0.0
        xs, ds = seabed.xs, seabed.depths
        for i in range(1, len(xs)):
            if xs[i] < WINDOW_M[0] or xs[i - 1] > WINDOW_M[1]:
                continue
            rise = ds[i - 1] - ds[i]
            if rise <= 0.0:
                continue
            run = xs[i] - xs[i - 1]
            ang = 90.0 if run <= CLIFF_DX_M * (1.0 + 1e-6) else math.degrees(math.atan2(rise, run))
            worst = max(worst, ang)
        return worst
    x = _window()
    b = seabed.depth_array(x)
    rise = -np.diff(b) / _DX_M
    return float(math.degrees(math.atan(max(0.0, float(np.max(rise))))))


def feasible(seabed: Seabed) -> bool:
    """True when no rise of ``seabed`` over WINDOW_M is steeper than SLOPE_LIMIT_DEG (module
    doc); a tolerance of 1e-9 deg for the rounding of a slope drawn at the limit."""
    return max_rise_deg(seabed) <= SLOPE_LIMIT_DEG + 1e-9


def _u(rng: np.random.Generator, lohi: tuple[float, float]) -> float:
    return float(rng.uniform(lohi[0], lohi[1]))


def _sign(rng: np.random.Generator) -> int:
    return 1 if rng.integers(0, 2) == 1 else -1


def _spectrum(rng: np.random.Generator, rms_m: float, corner_m: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(amps [m], ks [rad/m], phases [rad]) of the roughness: amplitude proportional to the
    wavelength up to corner_m, constant above, scaled to rms_m over WINDOW_M."""
    lam = np.geomspace(ROUGH_LAMBDA_M[0], ROUGH_LAMBDA_M[1], ROUGH_N)
    k = 2.0 * np.pi / lam
    phases = rng.uniform(0.0, 2.0 * np.pi, ROUGH_N)
    shape = np.minimum(lam, corner_m)
    x = _window()
    s = np.sin(np.outer(x, k) + phases) @ shape
    amps = shape * (rms_m / math.sqrt(float(np.mean(s * s))))
    return amps, k, phases


def _spectral(name: str, mean: float, amps: np.ndarray, ks: np.ndarray, phases: np.ndarray
              ) -> Seabed:
    x = _window()
    slope = float(np.max(np.abs(np.cos(np.outer(x, ks) + phases) @ (amps * ks))))
    return Seabed(name, func=SpectralSum(mean, tuple(amps.tolist()), tuple(ks.tolist()),
                                         tuple(phases.tolist()), math.degrees(math.atan(slope))))


def _fit_rough(name: str, mean: float, amps: np.ndarray, ks: np.ndarray, phases: np.ndarray,
               params: dict) -> Seabed:
    """The SpectralSum, its amplitudes halved until its steepest rise is within the limit
    (``params['rms_m']`` updated to the rms flown, ``params['rms_halved']`` the halvings)."""
    halved = 0
    while True:
        sb = _spectral(name, mean, amps, ks, phases)
        if feasible(sb) or halved >= 8:
            break
        amps = amps * 0.5
        halved += 1
    params["rms_halved"] = halved
    if halved:
        params["rms_m"] = params["rms_m"] * 0.5 ** halved
    return sb


def _ramp_knots(x0: float, slope_deg: float, length: float, sign: int,
                max_rise: float = MAX_RELIEF_M) -> tuple[list[float], list[float]]:
    """Knots of a ramp from BASE_DEPTH_M at x0 [m]: slope [deg], length [m] of track (cut so
    that the rise is at most max_rise [m]), up (sign +1) or down."""
    rise = min(length * math.tan(math.radians(slope_deg)), max_rise)
    run = rise / math.tan(math.radians(slope_deg))
    d1 = BASE_DEPTH_M - sign * rise
    return [x0, x0 + run], [BASE_DEPTH_M, d1]


def seabed_of(family: str, params: dict, name: str, rng: np.random.Generator | None = None
              ) -> Seabed:
    """The seabed of ``family`` with ``params`` (as :func:`draw_seabed` draws them; ``rng``
    draws the phases of ``rough`` / ``swell+rough``). Raises ValueError on an unknown family,
    or a spectral family without ``rng``."""
    p = params
    if family == "ramp":
        xs, ds = _ramp_knots(p["x0_m"], p["slope_deg"], p["length_m"], p["sign"])
        return Seabed(name, tuple(xs), tuple(ds))
    if family == "ridge":
        run = p["height_m"] / math.tan(math.radians(p["slope_deg"]))
        x0 = p["x0_m"]
        return Seabed(name, (x0, x0 + run, x0 + 2.0 * run),
                      (BASE_DEPTH_M, BASE_DEPTH_M - p["height_m"], BASE_DEPTH_M))
    if family == "step":
        x0, d1 = p["x0_m"], BASE_DEPTH_M - p["sign"] * p["height_m"]
        return Seabed(name, (x0, x0 + CLIFF_DX_M), (BASE_DEPTH_M, d1))
    if family == "cliff":
        x0 = p["x0_m"]
        run = p["height_m"] / math.tan(math.radians(p["face_deg"]))
        return Seabed(name, (x0, x0 + run), (BASE_DEPTH_M, BASE_DEPTH_M + p["height_m"]))
    if family == "sinusoid":
        return Seabed(name, func=Sinusoid(BASE_DEPTH_M, p["amp_m"],
                                          2.0 * math.pi / p["wavelength_m"]))
    if family == "ramp+step":
        xs, ds = _ramp_knots(p["x0_m"], p["slope_deg"], p["length_m"], p["sign"],
                             MAX_RELIEF_M - p["height_m"])
        xa = xs[-1] + p["gap_m"]
        d2 = ds[-1] - p["step_sign"] * p["height_m"]
        return Seabed(name, tuple(xs + [xa, xa + CLIFF_DX_M]), tuple(ds + [ds[-1], d2]))
    if family in ("rough", "swell+rough"):
        if rng is None:
            raise ValueError(f"family {family!r} needs the generator for its phases")
        amps, ks, ph = _spectrum(rng, p["rms_m"], p["corner_m"])
        if family == "swell+rough":
            amps = np.concatenate(([p["amp_m"]], amps))
            ks = np.concatenate(([2.0 * math.pi / p["wavelength_m"]], ks))
            ph = np.concatenate(([0.0], ph))
        return _fit_rough(name, BASE_DEPTH_M, amps, ks, ph, p)
    raise ValueError(f"unknown random family {family!r} (one of {', '.join(RANDOM_FAMILIES)})")


def _rng(seed: int, index: int) -> np.random.Generator:
    if seed < 0 or index < 0:
        raise ValueError(f"seed {seed} and index {index} must be >= 0")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))


def random_family(seed: int, index: int) -> str:
    """The family of draw ``index`` of ``seed`` (the first draw of its generator: what
    :func:`draw_random` draws, without the seabed; about 20 us).

    Raises:
        ValueError: ``seed`` or ``index`` negative."""
    return RANDOM_FAMILIES[int(_rng(seed, index).integers(0, len(RANDOM_FAMILIES)))]


def random_name(seed: int, index: int) -> str:
    """``r<seed>-<index>-<family>``, the name of draw ``index`` of ``seed``
    (:attr:`RandomSeabed.name`). Raises ValueError as :func:`random_family`."""
    return f"r{seed}-{index}-{random_family(seed, index)}"


def draw_random(seed: int, index: int) -> RandomSeabed:
    """Draw seabed ``index`` of ``seed``: the family (uniform over RANDOM_FAMILIES), its
    parameters (uniform over RANGES, signs fair), the seabed. Deterministic per (seed, index)
    and independent of any other draw: the generator is ``PCG64`` of the ``index``-th child of
    ``SeedSequence(seed)`` (``SeedSequence(seed).spawn(index + 1)[index]``, built directly).

    Raises:
        ValueError: ``seed`` or ``index`` negative."""
    rng = _rng(seed, index)
    family = RANDOM_FAMILIES[int(rng.integers(0, len(RANDOM_FAMILIES)))]
    params: dict = {k: _u(rng, v) for k, v in RANGES[family].items()}
    if family in ("ramp", "step", "ramp+step"):
        params["sign"] = _sign(rng)
    if family == "ramp+step":
        params["step_sign"] = _sign(rng)
    if family in ("sinusoid", "swell+rough"):
        cap = math.tan(math.radians(SLOPE_LIMIT_DEG)) * params["wavelength_m"] / (2.0 * math.pi)
        params["amp_m"] = min(params["amp_m"], cap)
    name = f"r{seed}-{index}-{family}"  # random_name(seed, index)
    sb = seabed_of(family, params, name, rng)
    rise = max_rise_deg(sb)
    return RandomSeabed(seed, index, family, params, sb, rise, rise <= SLOPE_LIMIT_DEG + 1e-9)


def draw_seabed(seed: int, index: int) -> tuple[str, dict, Seabed]:
    """(family, params, seabed) of draw ``index`` of ``seed`` (:func:`draw_random`).

    Raises:
        ValueError: ``seed`` or ``index`` negative."""
    d = draw_random(seed, index)
    return d.family, d.params, d.seabed
