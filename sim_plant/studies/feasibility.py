"""Feasibility of a scenario: the fin angle a vehicle needs to hold the path (its trim).

A law can only hold the path (40) if the fin that keeps the vehicle on it lies inside the fin
limit, with some authority left for the transients. This module computes that fin from the
model (3) of :mod:`autopilot.vehicle` alone (no control law is involved) and judges a drawn
scenario by it.

On the path the vehicle's flight-path angle is the path's tangent angle (5),
gamma = theta - alpha = v_d(s) with alpha = atan2(w, u), its rate is gamma_dot = kappa V (6)
with V = sqrt(u^2 + w^2) = s_dot |p_d'|, and u is the constant surge (Assumption 2). Then

* the heave equation of (3), w_dot = f_w(u, w, q, theta, tau_Ew), with theta = v_d + alpha and
  q = gamma_dot + alpha_dot, fixes the angle of attack (w) the vehicle must fly at;
* the pitch equation, q_dot = f_q(u, w, q, theta, tau_Eq) + g_q delta (the fin acts on pitch
  only), then gives the fin: delta = (q_dot - f_q) / g_q;
* the fin lag of (3), lambda delta_dot = delta_c - delta, gives the command
  delta_c = delta + lambda delta_dot, which is what the mechanical limit bounds.

Choice of solution: *quasi-steady in d, exact along the path*. The disturbance (39) is
tau = S a (1 + d_amp sin(d_omega t)); its factor d(t) is frozen at each value of a grid over
[1 - d_amp, 1 + d_amp] (0.9-1.1 for Table I), and for each frozen d the periodic flight along
one period of the path is solved exactly: holding the path leaves the heave equation as a
first-order ODE in w along s (the zero dynamics, stable: Z_uw and Z_ww damp it in about a
second), integrated with RK4 until periodic; its path-derivative terms (w_dot, alpha_dot,
q_dot, delta_dot along s) are all kept. The trim is the worst case over both axes: path phase
and d phase are incommensurate (a path period is about 75 s, d's 25 s), so a long flight meets
every combination. What is neglected is the rate of d itself (d_dot <= d_amp d_omega =
0.025 1/s), slow against the heave's second. A boundary-value or long closed-loop solution
would carry that term but would belong to one time-phasing of path and disturbance and cost a
simulation per scenario; the check against the closed loop (:func:`check_against_closed_loop`,
tests/studies/test_feasibility.py, docs/campaign/report.md) shows what it is worth: the saturated law's
settled fin (1 s mean) is the trim within 0.5 deg rms, 1.1 deg at most, on the nominal vehicle;
with the fin limit lifted to 89 deg it holds the computed trim of 34-50 deg at 2x (39) within
0.6 deg rms, 1.8 deg at most.

Everything here is vectorised with numpy over the (d, s) grid; the terms of f_w and f_q are the
same as :meth:`Vehicle.f_w` / :meth:`Vehicle.f_q` (a test holds them equal).

Speed (issue 26: the campaign judges every scenario by :func:`assess`). The RK4 along s is
sequential, 2 x 180 steps x 4 stages of a 3-step Newton solve on arrays of n_d = 5 values: in
numpy that is about 1,440 x 30 ufunc calls on 5 elements, ~65 ms of interpreter overhead per
draw. That loop (:func:`_integrate`, ``kernel``) runs in C by default
(``feasibility_c/feas_kernel.c``, built on first use with the compiled loop's floating-point
flags, loaded with ctypes), the same operations in the same order; the path's geometry is
computed once per path (:func:`_geometry`), and the rest (the fin from the pitch equation, the
central differences) stays the numpy code it was. What differs is one function: the C kernel's
atan2 is libm's, and numpy's ``arctan2`` is its own AVX-512 (SVML) routine on a CPU that has
AVX-512, libm's elsewhere; they differ by one ulp on about 4 % of arguments. So the C kernel
equals the numpy one to the last bit on a CPU without AVX-512 and within about 1e-13 deg on the
trim (relative 1e-14) on one with it, with the verdicts identical
(tests/studies/test_feasibility_fast.py, ``tools/bench_feasibility.py``). No C compiler: the
numpy kernel, the same results, at its old cost.
"""

from __future__ import annotations

import ctypes as ct
import fcntl
import functools
import logging
import math
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from autopilot.path import PATH_EPS, Path, SinusoidPath
from autopilot.vehicle import Vehicle

__all__ = ["Trim", "Feasibility", "trim_profile", "trim_at", "assess", "f_w", "f_q",
           "FIN_MARGIN_FRAC", "N_S", "N_D", "ALPHA_MAX_RAD",
           "check_against_closed_loop", "KERNELS", "kernel_available", "FeasKernelUnavailable"]

log = logging.getLogger(__name__)

#: Share of the fin limit kept free of the trim for the law's transient authority (disturbance
#: rejection, noise, the approach's end): feasible means max |trim command| <= (1 - this) limit,
#: 27 deg of the 30 deg fin. 10 % is the order of the closed loop's fin excursion about the trim
#: once settled (a few degrees; see the check in the report).
FIN_MARGIN_FRAC = 0.10
#: Points of the path grid over one period of (40).
N_S = 180
#: Values of d(t) in [1 - d_amp, 1 + d_amp].
N_D = 5
#: Largest angle of attack searched for the heave trim [rad]; beyond it no trim (infeasible).
ALPHA_MAX_RAD = math.radians(60.0)


def f_w(v: Vehicle, u: float, w: np.ndarray, q: np.ndarray, theta: np.ndarray,
        dist: np.ndarray | float) -> np.ndarray:
    """f_w of (3) [m/s^2], vectorised; ``dist`` = tau_Ew / (m - Z_wdot) [m/s^2]."""
    m = v.m
    num = (m * v.z_G * q * q + m * u * q + v.Z_uq * u * q + v.Z_uw * u * w
           + v.Z_ww * w * np.abs(w) + v.Z_qq * q * np.abs(q) + (v.W - v.B) * np.cos(theta))
    return num / (m - v.Z_wdot) + dist


def f_q(v: Vehicle, u: float, w: np.ndarray, q: np.ndarray, theta: np.ndarray,
        dist: np.ndarray | float) -> np.ndarray:
    """f_q of (3) [rad/s^2], vectorised; ``dist`` = tau_Eq / (I_yy - M_qdot) [rad/s^2]."""
    m = v.m
    num = (-m * v.x_G * u * q - m * v.z_G * w * q + v.M_uq * u * q + v.M_uw * u * w
           + v.M_ww * w * np.abs(w) + v.M_qq * q * np.abs(q) - v.x_G * v.W * np.cos(theta)
           - v.z_G * v.W * np.sin(theta))
    return num / (v.I_yy - v.M_qdot) + dist


@dataclass(frozen=True)
class Trim:
    """The trim flight along one period of the path, per frozen value of d(t).

    Arrays are (len(d), len(s)); angles in rad, rates in rad/s, w in m/s. ``ok`` is False
    where no angle of attack within ALPHA_MAX_RAD balances the heave equation (there the other
    arrays are NaN)."""

    s: np.ndarray  # path parameter grid (one period) [unit s]
    d: np.ndarray  # frozen values of d(t) [-]
    w: np.ndarray  # heave velocity [m/s]
    alpha: np.ndarray  # angle of attack atan2(w, u) [rad]
    theta: np.ndarray  # pitch [rad]
    q: np.ndarray  # pitch rate [rad/s]
    delta: np.ndarray  # fin angle [rad]
    delta_dot: np.ndarray  # fin rate along the path [rad/s]
    delta_c: np.ndarray  # fin command through the lag, delta + lambda delta_dot [rad]
    ok: np.ndarray  # bool, heave trim found
    period: float  # period of the grid in s [unit s]


#: The integrators of the heave zero dynamics: "c" (feasibility_c/feas_kernel.c), "numpy" (the
#: reference loop), "auto" (C when it builds and loads, else numpy).
KERNELS = ("auto", "c", "numpy")
_C_DIR = FsPath(__file__).resolve().parent / "feasibility_c"
_C_SRC = _C_DIR / "feas_kernel.c"
_C_LIB = _C_DIR / "build" / "libfeaskernel.so"
_C_ABI = 1
#: The compiled loop's floating-point flags (sim_plant/compiled/loop.py BUILD_FLAGS): no fused
#: multiply-add, so that every operation rounds as numpy's does.
_C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
            "-fno-builtin-sin", "-fno-builtin-cos", "-fPIC", "-shared")
#: The coefficients passed to the kernel, in its order (enum in feas_kernel.c).
_COEF_NAMES = ("u", "m", "z_G", "Z_uq", "Z_uw", "Z_ww", "Z_qq", "W-B", "Z_wdot")
_DP = ct.POINTER(ct.c_double)
_kernel_lib: list = []  # the loaded library, or the reason it is unavailable (a str)


class FeasKernelUnavailable(RuntimeError):
    """The C kernel cannot be built or loaded (no compiler, a failed build, a foreign ABI)."""


def _build_kernel() -> FsPath:
    """Build feasibility_c/build/libfeaskernel.so if missing or older than its source, under a
    lock (several processes may start at once). Raises FeasKernelUnavailable."""
    try:
        _C_LIB.parent.mkdir(exist_ok=True)
        with open(_C_LIB.parent / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if _C_LIB.is_file() and _C_LIB.stat().st_mtime >= _C_SRC.stat().st_mtime:
                return _C_LIB
            cc = next((c for c in (os.environ.get("CC"), "cc", "gcc") if c and shutil.which(c)),
                      None)
            if cc is None:
                raise FeasKernelUnavailable("no C compiler ($CC, cc, gcc)")
            tmp = _C_LIB.with_name(f".{_C_LIB.name}.{os.getpid()}")
            r = subprocess.run([cc, *_C_FLAGS, str(_C_SRC), "-o", str(tmp), "-lm"],
                               capture_output=True, text=True, timeout=120)
            if r.returncode != 0:
                tmp.unlink(missing_ok=True)
                first = (r.stderr or r.stdout).strip().splitlines()[:1] or ["(no output)"]
                raise FeasKernelUnavailable(f"{cc} failed (exit {r.returncode}): {first[0]}")
            os.replace(tmp, _C_LIB)
    except (OSError, subprocess.SubprocessError) as exc:
        raise FeasKernelUnavailable(f"building {_C_LIB.name} failed: {exc}") from None
    return _C_LIB


def _kernel() -> ct.CDLL:
    """The loaded C kernel (built first when needed). Raises FeasKernelUnavailable (once
    unavailable in a process, it stays so)."""
    if not _kernel_lib:
        try:
            lib = ct.CDLL(str(_build_kernel()))
            if lib.feas_abi() != _C_ABI:
                raise FeasKernelUnavailable(f"{_C_LIB} is of ABI {lib.feas_abi()}, not {_C_ABI}")
            lib.feas_rk4.restype = ct.c_int
            lib.feas_rk4.argtypes = (_DP, ct.c_int, _DP, ct.c_int, ct.c_int, ct.c_int,
                                     ct.c_double, _DP, _DP, _DP, _DP)
            _kernel_lib.append(lib)
        except (FeasKernelUnavailable, OSError) as exc:
            _kernel_lib.append(str(exc))
            log.info("feasibility: C kernel unavailable (%s); the numpy kernel is used", exc)
    if isinstance(_kernel_lib[0], str):
        raise FeasKernelUnavailable(_kernel_lib[0])
    return _kernel_lib[0]


def kernel_available() -> bool:
    """True when the C kernel builds and loads in this process."""
    try:
        _kernel()
    except FeasKernelUnavailable:
        return False
    return True


def _grid(path: Path, n_s: int) -> tuple[np.ndarray, float]:
    if not isinstance(path, SinusoidPath):
        raise ValueError("trim_profile needs a periodic path: SinusoidPath (40)")
    period = 2.0 * math.pi / path.omega
    return np.arange(n_s) * (period / n_s), period


def _dds(y: np.ndarray, ds: float) -> np.ndarray:
    """Periodic central difference along the last axis [per unit s]."""
    return (np.roll(y, -1, axis=-1) - np.roll(y, 1, axis=-1)) / (2.0 * ds)


def _w_dot(vehicle: Vehicle, u: float, w: np.ndarray, kappa: float, v_d: float,
           dist_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w_dot, q) on the path at heave velocity w: the heave equation of (3) solved for w_dot
    with q = gamma_dot + alpha_dot = kappa V + u w_dot / V^2 (alpha = atan2(w, u)).

    f_w depends on q, hence on w_dot, through (m + Z_uq) u q, m z_G q^2 and Z_qq q|q|: a scalar
    equation per point, solved by Newton from the linear part (3 steps: the q^2 terms are
    small). Its slope 1 - (m + Z_uq) u^2 / ((m - Z_wdot) V^2) must stay positive (checked by
    the caller through ``ok``)."""
    V2 = u * u + w * w
    V = np.sqrt(V2)
    theta = v_d + np.arctan2(w, u)
    q0 = kappa * V
    k_q = u / V2  # d q / d w_dot
    wd = np.zeros_like(w)
    for _ in range(3):
        q = q0 + k_q * wd
        g = f_w(vehicle, u, w, q, theta, dist_w) - wd
        dg = (2.0 * vehicle.m * vehicle.z_G * q + (vehicle.m + vehicle.Z_uq) * u
              + 2.0 * vehicle.Z_qq * np.abs(q)) * k_q / (vehicle.m - vehicle.Z_wdot) - 1.0
        wd = wd - g / dg
    return wd, q0 + k_q * wd


@functools.lru_cache(maxsize=16)
def _geometry(path: SinusoidPath, n_s: int) -> tuple[np.ndarray, np.ndarray]:
    """(v_d (5), kappa (6), |p_d'|) of ``path`` at s_i = i ds and at s_i + ds / 2, i < n_s:
    two read-only (n_s, 3) arrays [rad, 1/m, m per unit s] (cached: the path is frozen)."""
    _, period = _grid(path, n_s)
    ds = period / n_s

    def geom(si: float) -> tuple[float, float, float]:
        _, _, dx, dz, ddx, ddz = path.derivs(si)
        norm = max(math.hypot(dx, dz), PATH_EPS)
        return -math.atan2(dz, dx), -(dx * ddz - dz * ddx) / norm ** 3, norm  # (5), (6)

    full = np.array([geom(i * ds) for i in range(n_s)], dtype=float).reshape(n_s, 3)
    half = np.array([geom((i + 0.5) * ds) for i in range(n_s)], dtype=float).reshape(n_s, 3)
    full.setflags(write=False)
    half.setflags(write=False)
    return full, half


def _integrate(vehicle: Vehicle, u: float, dist_w: np.ndarray, full: np.ndarray,
               half: np.ndarray, n_s: int, periods: int, ds: float, kernel: str
               ) -> tuple[np.ndarray, np.ndarray]:
    """RK4 in s of dw/ds = w_dot / s_dot from w = 0 over max(2, periods) periods, per value of
    ``dist_w`` [m/s^2]: (w at the end [m/s], (n_d, n_s) w at the steps of period
    ``periods - 1`` [m/s]). ``kernel`` as :func:`trim_profile`'s. Raises
    FeasKernelUnavailable for ``kernel="c"`` without the C kernel."""
    n_d = len(dist_w)
    loops = max(2, periods)
    if kernel != "numpy":
        try:
            lib = _kernel()
        except FeasKernelUnavailable:
            if kernel == "c":
                raise
        else:
            coef = np.array([u, vehicle.m, vehicle.z_G, vehicle.Z_uq, vehicle.Z_uw,
                             vehicle.Z_ww, vehicle.Z_qq, vehicle.W - vehicle.B,
                             vehicle.Z_wdot], dtype=float)
            dw = np.ascontiguousarray(dist_w, dtype=float)
            ws = np.empty((n_d, n_s))
            w = np.empty(n_d)
            f = np.ascontiguousarray(full)
            h = np.ascontiguousarray(half)
            rc = lib.feas_rk4(coef.ctypes.data_as(_DP), n_d, dw.ctypes.data_as(_DP), n_s,
                              loops, periods - 1, ds, f.ctypes.data_as(_DP),
                              h.ctypes.data_as(_DP), ws.ctypes.data_as(_DP),
                              w.ctypes.data_as(_DP))
            if rc != 0:
                raise ValueError(f"feas_rk4: bad sizes (n_d {n_d}, n_s {n_s})")
            return w, ws
    return _integrate_numpy(vehicle, u, dist_w, full, half, n_s, periods, ds)


def _integrate_numpy(vehicle: Vehicle, u: float, dist_w: np.ndarray, full: np.ndarray,
                     half: np.ndarray, n_s: int, periods: int, ds: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The reference of :func:`_integrate`: the numpy loop over s, vectorised over d (and over
    any leading axes of ``dist_w``: elementwise, so each element's arithmetic is the same)."""
    full_g = [tuple(map(float, g)) for g in full]
    half_g = [tuple(map(float, g)) for g in half]

    def dw_ds(w: np.ndarray, g: tuple[float, float, float]) -> np.ndarray:
        v_d, kappa, norm = g
        wd, _ = _w_dot(vehicle, u, w, kappa, v_d, dist_w)
        return wd * norm / np.sqrt(u * u + w * w)  # / s_dot

    w = np.zeros(np.shape(dist_w))
    ws = np.empty((*np.shape(dist_w), n_s))
    for p in range(max(2, periods)):
        for i in range(n_s):
            if p == periods - 1:
                ws[..., i] = w
            g0, gh, g1 = full_g[i], half_g[i], full_g[(i + 1) % n_s]
            k1 = dw_ds(w, g0)
            k2 = dw_ds(w + 0.5 * ds * k1, gh)
            k3 = dw_ds(w + 0.5 * ds * k2, gh)
            k4 = dw_ds(w + ds * k3, g1)
            w = w + ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return w, ws


def trim_profile(vehicle: Vehicle, disturbance_scale: float, path: Path | None = None,
                 n_s: int = N_S, n_d: int = N_D, periods: int = 2, kernel: str = "auto"
                 ) -> Trim:
    """The trim of ``vehicle`` along one period of ``path`` (default (40)) at u = vehicle.u0.

    For each frozen d the heave equation along the path is the first-order ODE
    dw/ds = w_dot(w, s) / s_dot (the zero dynamics of holding the path, stable: Z_uw, Z_ww < 0
    damp it in about a second). It is integrated with RK4 in s over ``periods`` periods of
    the path from w = 0; the last period is the periodic trim (the start is forgotten within a
    few metres). Then q_dot and delta_dot follow by periodic central differences in s and the
    pitch equation gives the fin.

    Args:
        vehicle: coefficients of (3) (perturbed as drawn).
        disturbance_scale: the scale S of (39) (tau = S a d(t)); 0 = no disturbance.
        path: a :class:`SinusoidPath`; None is (40) with the paper's values.
        n_s, n_d: grid sizes along s (one period) and over d in [1 - d_amp, 1 + d_amp].
        periods: periods integrated (>= 2; all but the last are the run-in).
        kernel: the RK4's integrator, one of KERNELS (see the module doc: "numpy" is the
            reference, "c" equals it within 1e-13 deg of trim, "auto" is "c" when available).

    Raises:
        ValueError: a path that is not a SinusoidPath, an unknown ``kernel``.
        FeasKernelUnavailable: ``kernel="c"`` and the C kernel cannot be built or loaded.
    """
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, not {kernel!r}")
    path = path or SinusoidPath()
    s, period = _grid(path, n_s)
    ds = period / n_s
    d = (np.linspace(1.0 - vehicle.d_amp, 1.0 + vehicle.d_amp, n_d) if n_d > 1
         else np.ones(1))
    u = vehicle.u0
    dist_w = disturbance_scale * vehicle.a_w * d  # (39) / (m - Z_wdot)
    dist_q = (disturbance_scale * vehicle.a_q * d)[:, None]  # (39) / (I_yy - M_qdot)

    geo_full, geo_half = _geometry(path, n_s)
    w, ws = _integrate(vehicle, u, dist_w, geo_full, geo_half, n_s, periods, ds, kernel)
    v_d, kappa, norm = geo_full[:, 0], geo_full[:, 1], geo_full[:, 2]
    closure = float(np.max(np.abs(w - ws[:, 0])))  # periodic: the end meets the start
    if not closure < 1e-6:
        log.warning("trim_profile: the trim is not periodic (end - start of w: %.3g m/s)",
                    closure)
    w = ws
    V = np.hypot(u, w)
    _, q = _w_dot(vehicle, u, w, kappa, v_d, dist_w[:, None])
    slope = 1.0 - (vehicle.m + vehicle.Z_uq) * u * u / ((vehicle.m - vehicle.Z_wdot) * V * V)
    alpha = np.arctan2(w, u)
    ok = np.isfinite(w) & (np.abs(alpha) < ALPHA_MAX_RAD) & (slope > 0.0)
    if not ok.all():
        log.info("trim_profile: no bounded heave trim on %d of %d points", int((~ok).sum()),
                 ok.size)
    s_dot = V / norm
    theta = v_d + alpha
    q_dot = _dds(q, ds) * s_dot
    delta = (q_dot - f_q(vehicle, u, w, q, theta, dist_q)) / vehicle.g_q(u)  # (3), pitch
    delta_dot = _dds(delta, ds) * s_dot
    delta_c = delta + vehicle.lambda_s * delta_dot  # the fin lag of (3)
    nan = np.where(ok, 1.0, np.nan)
    return Trim(s=s, d=d, w=w * nan, alpha=alpha * nan, theta=theta * nan, q=q * nan,
                delta=delta * nan, delta_dot=delta_dot * nan, delta_c=delta_c * nan,
                ok=ok, period=period)


def trim_at(trim: Trim, s: np.ndarray, d: np.ndarray, what: str = "delta") -> np.ndarray:
    """A field of ``trim`` (default the fin angle) at path parameters ``s`` and values ``d`` of
    d(t), bilinear on the grid (s periodic; d clipped to the grid's range)."""
    f = getattr(trim, what)
    s = np.asarray(s, dtype=float)
    d = np.asarray(d, dtype=float)
    n_s = len(trim.s)
    xs = np.mod(s, trim.period) / (trim.period / n_s)
    i0 = np.floor(xs).astype(int) % n_s
    i1 = (i0 + 1) % n_s
    a = xs - np.floor(xs)
    if len(trim.d) == 1:
        return (1 - a) * f[0, i0] + a * f[0, i1]
    yd = np.clip((d - trim.d[0]) / (trim.d[1] - trim.d[0]), 0.0, len(trim.d) - 1 - 1e-12)
    j0 = np.floor(yd).astype(int)
    b = yd - j0
    return ((1 - b) * ((1 - a) * f[j0, i0] + a * f[j0, i1])
            + b * ((1 - a) * f[j0 + 1, i0] + a * f[j0 + 1, i1]))


@dataclass(frozen=True)
class Feasibility:
    """Verdict on one scenario. Angles in degrees."""

    feasible: bool
    trim_max_deg: float  # max |delta_c| of the trim over the path and d's range (NaN: none)
    trim_lo_deg: float  # smallest signed trim command
    trim_hi_deg: float  # largest signed trim command
    fin_max_deg: float  # the limit on the surface's command to the fin
    allowed_deg: float  # (1 - FIN_MARGIN_FRAC) fin_max_deg
    alpha_max_deg: float  # max |angle of attack| on the trim
    rate_max_dps: float  # max |fin rate| the trim needs [deg/s]
    reason: str  # why infeasible; "" when feasible


def assess(vehicle: Vehicle, disturbance_scale: float, path: Path | None = None,
           fin_rate_limit: float = math.inf, margin_frac: float = FIN_MARGIN_FRAC,
           kernel: str = "auto") -> Feasibility:
    """Is the path holdable by ``vehicle`` at ``disturbance_scale`` of (39)?

    Feasible when a heave trim exists all along the path for every d in [1 - d_amp,
    1 + d_amp], max |trim command| <= (1 - margin_frac) fin_max, and the trim's fin rate is
    within ``fin_rate_limit`` [rad/s] (the servo's slew). ``kernel``: :func:`trim_profile`'s
    (the same verdicts with every kernel). Raises as :func:`trim_profile`."""
    tr = trim_profile(vehicle, disturbance_scale, path, kernel=kernel)
    lim = math.degrees(vehicle.fin_max_rad)
    allowed = (1.0 - margin_frac) * lim
    if not tr.ok.all():
        bad = float(np.mean(~tr.ok))
        return Feasibility(False, math.nan, math.nan, math.nan, lim, allowed, math.nan,
                           math.nan, f"no heave trim within |alpha| < "
                           f"{math.degrees(ALPHA_MAX_RAD):.0f} deg on {100 * bad:.0f} % of "
                           "the path")
    dc = np.degrees(tr.delta_c)
    tmax = float(np.max(np.abs(dc)))
    rate = float(np.degrees(np.max(np.abs(tr.delta_dot))))
    amax = float(np.degrees(np.max(np.abs(tr.alpha))))
    reason = ""
    if tmax > allowed:
        reason = (f"trim fin {tmax:.1f} deg > {allowed:.1f} deg (limit {lim:.0f} deg less "
                  f"{100 * margin_frac:.0f} %)")
    elif rate > math.degrees(fin_rate_limit):
        reason = (f"trim fin rate {rate:.1f} deg/s > slew {math.degrees(fin_rate_limit):.0f} "
                  "deg/s")
    return Feasibility(not reason, tmax, float(dc.min()), float(dc.max()), lim, allowed,
                       amax, rate, reason)


def check_against_closed_loop(vehicle: Vehicle | None = None, disturbance: float = 1.0,
                              duration_s: float = 200.0, t_from_s: float = 40.0,
                              smooth_s: float = 1.0, params: dict | None = None) -> dict:
    """Compare the trim with the fin the saturated law holds once settled (Case I start).

    Flies ``sim_plant.closed_loop.run`` (exact sensors), takes the fin angle (log column
    ``delta``) from ``t_from_s`` on, averages it over ``smooth_s`` [s] (the law's command
    chatters about the trim at up to ~10 Hz) and compares it with the trim at the same path
    parameter s(t) and d(t). Returns errors and ranges in degrees and the settle time [s]."""
    from autopilot.vehicle import load_vehicle

    from ..closed_loop import RunSpec, run

    veh = vehicle or load_vehicle()
    res = run(RunSpec(duration_s=duration_s, disturbance=disturbance, vehicle=veh,
                      params=dict(params or {})))
    c = res.columns
    D = res.data
    t = D[:, c.index("t")]
    h = float(t[1] - t[0])
    win = max(1, int(round(smooth_s / h)))
    fin = np.convolve(D[:, c.index("delta")], np.ones(win) / win, mode="same")
    tr = trim_profile(veh, disturbance)
    pred = trim_at(tr, D[:, c.index("s")], np.array([veh.d(float(x)) for x in t]))
    k = (t >= t_from_s) & (t <= t[-1] - smooth_s)
    err = np.degrees(fin[k] - pred[k])
    return {
        "settle_time_s": res.summary["settle_time_s"],
        "mean_err_deg": float(err.mean()), "rms_err_deg": float(np.sqrt(np.mean(err ** 2))),
        "max_err_deg": float(np.max(np.abs(err))),
        "fin_lo_deg": float(np.degrees(fin[k].min())),
        "fin_hi_deg": float(np.degrees(fin[k].max())),
        "trim_lo_deg": float(np.degrees(np.nanmin(tr.delta))),
        "trim_hi_deg": float(np.degrees(np.nanmax(tr.delta))),
        "raw_fin_lo_deg": float(np.degrees(D[k, c.index("delta")].min())),
        "raw_fin_hi_deg": float(np.degrees(D[k, c.index("delta")].max())),
    }
