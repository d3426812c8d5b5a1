"""The minimum-time approach: what the fin can do at all (issue 11, item 3).

For one initial state of Case II (x, z, theta; u = u0, w = q = 0, fin at 0) this finds the
shortest time T after which the vehicle, flown by the true model (1), (3) with the fin lag of
(3), the +-fin_max mechanical limit and the disturbances (39) at their true phase
(d(t) = 1 + d_amp sin(d_omega t), t from 0), is inside the settle band and stays there for a
hold of H s. It is an optimal-control problem solved by direct multiple shooting (CasADi, IPOPT):

* state y = (x, z, theta, w, q, delta) [m, m, rad, m/s, rad/s, rad], u = u0 (Assumption 2);
* control: the fin command delta_c in [-fin_max, +fin_max] [rad], piecewise constant on the grid
  (a zero-order hold, as the plant holds each command over a control period);
* approach phase [0, T]: ``n_intervals`` intervals of T / n_intervals, T free;
* hold phase [T, T + H]: intervals of ``hold_dt`` s; the band is imposed at every RK4 sub-step
  point of the hold (and at t = T), not only at the shooting nodes;
* objective: T (plus a negligible smoothing term on the command's steps, ``reg``);
* constraints: the dynamics (RK4 on each interval, sub-steps of at most ``substep_s``), the
  initial state, the fin limit, the water surface z >= 0 (inactive here), the band on [T, T+H].

**The band.** The product's settle band (``autopilot/record.py``) is |z_e| < 0.05 m and
|v_e| < 1 deg, z_e and v_e being (7) at the law's virtual target s(t). The law's target moves
by (10), s_dot = (k1 x_e + U cos v_e) / |p_d'|, which drives the along-path error x_e to 0; once
x_e = 0 the target is the foot of the perpendicular from the vehicle to the path, i.e. (for a
distance well below the radius of curvature of (40), 150 m) the closest path point. There (7)
gives z_e = the signed cross-track distance to the path (positive below it) and
v_e = (theta - alpha) - v_d, the angle between the direction of the velocity (elevation angle
theta - alpha, alpha = atan2(w, u)) and the path's tangent angle v_d of (5). So the bound uses
that geometric definition, which depends on the vehicle's state only and not on a controller's
internal target: any law's band reduces to it once its target has caught up (x_e -> 0), and a
law whose x_e is not yet 0 is judged on a target that lags the closest point. The closest point
is found by Newton's method on x_e(s) = 0 (three steps in the NLP: within the band the start
s = x / a is already within 1e-2 of the root and the convergence is quadratic).

**Held.** The band must hold over the whole of [T, T + H], H = 5 s by default (the product's
settle rule asks the band to hold >= 5 s before the end of a run). What happens after T + H is
not constrained; :func:`min_time_approach` with a longer ``hold_s`` shows whether the figure
depends on it (the tool reports it for state 1).

**Verification.** The optimum is checked on the real :class:`sim_plant.models.plant.Plant` (its own RK4,
0.01 s sub-steps, the fin limit and the surface clamp), independently of the NLP's integrator:
(a) the optimal commands held over the NLP's own grid intervals, (b) the commands resampled at
the 200 Hz control rate (the mean of the optimal command over each 5 ms control period, held
over it). The band
is evaluated every 5 ms with the product's guidance (7) (``autopilot.guidance.guidance``) at
the target slid to x_e = 0 (:func:`band_errors`).

What the figure is: the shortest approach *found* (a local optimum of a non-convex NLP on a
finite grid; the piecewise-constant control on a grid can only be slower than the continuous
optimum, and the grid study shows how fast T converges). A verified T is achievable on the
plant by an open-loop command sequence that knows the disturbance exactly: it bounds what any
feedback law can do from below only in that sense (no law can beat the optimum of the same
problem; a law also has to cope without knowing the disturbance).

CasADi is imported where it is needed: :func:`load_bounds` works without it.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path as FsPath

import numpy as np

from autopilot.guidance import guidance
from autopilot.params import Params
from autopilot.path import Path, SinusoidPath, path_frame
from autopilot.record import SETTLE_V_RAD, SETTLE_Z_M
from autopilot.vehicle import Vehicle, load_vehicle

from ..models.plant import Plant, PlantState

__all__ = [
    "Band", "Guess", "Verification", "MinTimeResult", "casadi_rhs", "casadi_band",
    "band_errors", "law_guess", "guess_from_result", "min_time_approach", "verify",
    "geometric_settle_time", "per_state_bounds", "line_guess", "load_bounds",
    "DEFAULT_BOUND_FILE", "DEFAULT_GRIDS", "CONTROL_DT_S",
]

log = logging.getLogger(__name__)

#: The product's control period [s] (CTRL_RATE_HZ's default, 200 Hz: the parameter table's
#: derived period): the verification's step.
CONTROL_DT_S = Params().derived.h
#: The approach grids N of the grid study, coarse to fine.
DEFAULT_GRIDS = (25, 50, 100, 200)
#: Where tools/min_time_bound.py writes the per-state bounds.
DEFAULT_BOUND_FILE = FsPath(__file__).resolve().parents[2] / "docs" / "min_time" / "bound.json"


@dataclass(frozen=True)
class Band:
    """The settle band: |z_e| < z_m [m] and |v_e| < v_rad [rad] (autopilot/record.py)."""

    z_m: float = SETTLE_Z_M
    v_rad: float = SETTLE_V_RAD

    def violation(self, z_e: np.ndarray, v_e: np.ndarray) -> np.ndarray:
        """max(|z_e| / z_m, |v_e| / v_rad) - 1 [-]: negative inside the band, 0 on its edge."""
        return np.maximum(np.abs(z_e) / self.z_m, np.abs(v_e) / self.v_rad) - 1.0


# --- the model in CasADi symbols ------------------------------------------------------------

def casadi_rhs(vehicle: Vehicle, disturbance_scale: float = 1.0):
    """The plant's right-hand side as a CasADi ``Function('rhs', [t, y, delta_c], [y_dot])``.

    y = (x, z, theta, u, w, q, delta) in the order of :class:`sim_plant.models.plant.PlantState`
    [m, m, rad, m/s, m/s, rad/s, rad]; t [s] (the phase of d(t) in (39)); delta_c [rad] the fin
    command the fin receives (after the limit). It is the kinematics (1), the heave and pitch
    dynamics (3) with f_w, f_q, g_q of :class:`autopilot.vehicle.Vehicle` (re-expressed here in
    CasADi symbols), the disturbances (39) scaled by ``disturbance_scale`` and the fin lag
    delta_dot = (delta_c - delta) / lambda_s; u_dot = 0 (Assumption 2). It is what
    :meth:`sim_plant.models.plant.Plant.deriv` computes (tests/studies/test_min_time.py holds them equal).
    """
    import casadi as ca

    if not vehicle.lambda_s > 0:
        raise ValueError("the minimum-time problem needs a fin lag lambda_s > 0")
    v = vehicle
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 7)
    dc = ca.SX.sym("delta_c")
    x, z, th, u, w, q, de = (y[i] for i in range(7))
    m = v.m
    d = 1.0 + v.d_amp * ca.sin(v.d_omega * t)  # d(t) of (39)
    dist_w = disturbance_scale * v.a_w * d  # tau_Ew / (m - Z_wdot) of (39) [m/s^2]
    dist_q = disturbance_scale * v.a_q * d  # tau_Eq / (I_yy - M_qdot) of (39) [rad/s^2]
    f_w = (m * v.z_G * q * q + m * u * q + v.Z_uq * u * q + v.Z_uw * u * w
           + v.Z_ww * w * ca.fabs(w) + v.Z_qq * q * ca.fabs(q)
           + (v.W - v.B) * ca.cos(th)) / (m - v.Z_wdot) + dist_w  # f_w of (3)
    f_q = (-m * v.x_G * u * q - m * v.z_G * w * q + v.M_uq * u * q + v.M_uw * u * w
           + v.M_ww * w * ca.fabs(w) + v.M_qq * q * ca.fabs(q)
           - v.x_G * v.W * ca.cos(th) - v.z_G * v.W * ca.sin(th)) / (v.I_yy - v.M_qdot) + dist_q
    g_q = v.M_uudelta * u * u / (v.I_yy - v.M_qdot)  # g_q of (3)
    y_dot = ca.vertcat(
        u * ca.cos(th) + w * ca.sin(th),  # (1)
        -u * ca.sin(th) + w * ca.cos(th),  # (1), z down
        q,
        0.0,  # constant surge (Assumption 2)
        f_w,  # (3)
        f_q + g_q * de,  # (3)
        (dc - de) / v.lambda_s,  # fin lag of (3)
    )
    return ca.Function("rhs", [t, y, dc], [y_dot], ["t", "y", "delta_c"], ["y_dot"])


def _sinusoid(path: Path) -> SinusoidPath:
    if not isinstance(path, SinusoidPath):
        raise TypeError(f"the minimum-time problem knows the sinusoid (40) only, not {path!r}")
    return path


def casadi_band(path: Path, u0: float, newton_steps: int = 3):
    """(z_e, v_e) at the closest path point as a CasADi ``Function('band', [y6], [z_e, v_e])``.

    y6 = (x, z, theta, w, q, delta); u = ``u0`` [m/s]. The path is (40), x_d = a s,
    z_d = z0 + b sin(omega s). The closest point: ``newton_steps`` Newton steps on
    g(s) = (x - x_d) x_d' + (z - z_d) z_d' = 0 (x_e = 0 of (7)) from s = x / a. Then (5):
    v_d = -atan2(z_d', x_d'); (7): z_e = dx sin v_d + dz cos v_d [m],
    v_e = theta - atan2(w, u0) - v_d [rad] (small angles: no wrap needed in the band).
    """
    import casadi as ca

    p = _sinusoid(path)
    y = ca.SX.sym("y", 6)
    x, z, th, w = y[0], y[1], y[2], y[3]

    def derivs(s):
        sn, cs = ca.sin(p.omega * s), ca.cos(p.omega * s)
        return (p.a * s, p.z0 + p.b * sn, p.a, p.b * p.omega * cs, 0.0,
                -p.b * p.omega * p.omega * sn)

    s = x / p.a
    for _ in range(newton_steps):
        xd, zd, dx, dz, ddx, ddz = derivs(s)
        g = (x - xd) * dx + (z - zd) * dz
        gp = -(dx * dx + dz * dz) + (x - xd) * ddx + (z - zd) * ddz
        s = s - g / gp
    xd, zd, dx, dz, _, _ = derivs(s)
    v_d = -ca.atan2(dz, dx)  # (5)
    z_e = (x - xd) * ca.sin(v_d) + (z - zd) * ca.cos(v_d)  # (7)
    v_e = th - ca.atan2(w, u0) - v_d  # (7), elevation angle theta - alpha
    return ca.Function("band", [y], [z_e, v_e], ["y"], ["z_e", "v_e"])


def band_errors(path: Path, x: float, z: float, theta: float, u: float, w: float,
                tol: float = 1e-12, max_iter: int = 60) -> tuple[float, float, float]:
    """(z_e [m], v_e [rad], s) of the product's guidance (7) with the target slid to x_e = 0.

    Independent of the NLP: ``autopilot.guidance.guidance`` evaluates (7) at s, and s moves by
    x_e / |p_d'| until |x_e| < ``tol`` [m] (the fixed point of (10) with k1 > 0: the closest path
    point). Works for any :class:`autopilot.path.Path`.
    """
    s = x / _path_scale(path)
    g = None
    for _ in range(max_iter):
        g = guidance(path, s, x, z, theta, u, w, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.1)
        if abs(g.x_e) < tol:
            break
        s += g.x_e / g.norm_dp
    assert g is not None
    return g.z_e, g.v_e, s


def _path_scale(path: Path) -> float:
    """|x_d'| at s = 0 (a of (40)): the first guess s = x / a of the closest point."""
    pp = path_frame(path, 0.0)
    dx = pp.norm_dp * math.cos(pp.v_d)
    return dx if abs(dx) > 1e-9 else 1.0


def geometric_settle_time(path: Path, t: np.ndarray, states: np.ndarray, u0: float,
                          band: Band = Band(), hold_s: float | None = None) -> float | None:
    """Settle time [s] of a sampled trajectory judged by the geometric band (:func:`band_errors`).

    ``states`` rows (x, z, theta, w, ...). hold_s None: the first sample time after which the
    band holds to the last sample (the product's rule); a number: the first sample time from
    which it holds for at least ``hold_s`` s. None if never.
    """
    inside = np.array([
        (lambda e: abs(e[0]) < band.z_m and abs(e[1]) < band.v_rad)(
            band_errors(path, r[0], r[1], r[2], u0, r[3])) for r in states])
    if hold_s is None:
        if not inside[-1]:
            return None
        bad = np.nonzero(~inside)[0]
        return float(t[0 if len(bad) == 0 else bad[-1] + 1])
    start = None
    for i, ok in enumerate(inside):
        if not ok:
            start = None
            continue
        if start is None:
            start = i
        if t[i] - t[start] >= hold_s - 1e-9:
            return float(t[start])
    return None


# --- initial guesses --------------------------------------------------------------------------

@dataclass(frozen=True)
class Guess:
    """A trajectory to start the NLP from: node times t [s] (K+1,), states y (K+1, 6) as
    (x, z, theta, w, q, delta), commands cmd (K,) [rad] held on [t_i, t_i+1), the guessed
    approach time T [s] and where it comes from."""

    t: np.ndarray
    y: np.ndarray
    cmd: np.ndarray
    T: float
    source: str

    def states_at(self, tq: np.ndarray) -> np.ndarray:
        """States linearly interpolated at times tq (clamped to the guess's span)."""
        return np.stack([np.interp(tq, self.t, self.y[:, j]) for j in range(6)], axis=1)

    def mean_cmd(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """The mean command over each [t0_i, t1_i] [rad] (exact for the held commands)."""
        c = np.concatenate([[0.0], np.cumsum(self.cmd * np.diff(self.t))])
        return (np.interp(t1, self.t, c) - np.interp(t0, self.t, c)) / np.maximum(t1 - t0, 1e-12)


def law_guess(initial: Sequence[float], duration_s: float = 60.0, controller: str = "saturated",
              vehicle: Vehicle | None = None, disturbance_scale: float = 1.0):
    """The paper's law (the table's ``paper`` preset) flown in process
    (``sim_plant.closed_loop.run``) as a :class:`Guess`, with T = its settle time (the product's
    rule; 20 s if it never settles), and the run's result (for its summary and log)."""
    from autopilot.params import preset_values

    from ..closed_loop import RunSpec, run

    res = run(RunSpec(controller=controller, initial=tuple(initial), duration_s=duration_s,
                      vehicle=vehicle, disturbance=disturbance_scale,
                      params=preset_values("paper")))
    col = {c: i for i, c in enumerate(res.columns)}
    d = res.data
    t = d[:, col["t"]]
    y = d[:, [col[k] for k in ("x", "z", "theta", "w", "q", "delta")]]
    cmd = d[:-1, col["delta_c"]]
    settle = res.summary.get("settle_time_s")
    return Guess(t, y, cmd, float(settle) if settle is not None else 20.0, controller), res


def line_guess(initial: Sequence[float], T: float, path: Path | None = None,
               u0: float = 1.25) -> Guess:
    """A guess that knows nothing of the dynamics: x = x0 + u0 t, z straight to the path's depth
    at T, on the path after it, level pitch, fin 0 (to test that an optimum is not the law's
    guess's)."""
    p = _sinusoid(path or SinusoidPath())
    x0, z0, _ = (float(v) for v in initial)
    t = np.linspace(0.0, T + 15.0, 400)
    x = x0 + u0 * t
    zp = p.z0 + p.b * np.sin(p.omega * x / p.a)
    z = np.where(t < T, z0 + (np.interp(T, t, zp) - z0) * t / T, zp)
    zero = np.zeros_like(t)
    return Guess(t, np.stack([x, z, zero, zero, zero, zero], axis=1), zero[:-1], T,
                 f"straight line T={T:g} s")


def guess_from_result(r: MinTimeResult) -> Guess:
    """A solved problem as a :class:`Guess` (to refine the grid from a coarser solution)."""
    return Guess(r.t, r.states, r.controls, r.T, f"min-time N={r.n_intervals}")


# --- the problem ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Verification:
    """The optimal commands flown open loop on :class:`sim_plant.models.plant.Plant`.

    mode: "grid" (held over the NLP's intervals) or "200Hz" (resampled at the control rate).
    entry_time_s: the first 5 ms sample after which the band holds to T + H (None: never);
    held: the band holds at every sample of [T, T + H]; max_abs_z_e_m [m], max_abs_v_e_deg
    [deg] and max_violation (:meth:`Band.violation`, < 0 inside) over [T, T + H];
    max_state_gap: largest |plant - NLP| of (x, z, theta, w, q, delta) at the NLP's nodes
    (grid mode; [m, rad, m/s, rad/s]).
    """

    mode: str
    entry_time_s: float | None
    held: bool
    max_abs_z_e_m: float
    max_abs_v_e_deg: float
    max_violation: float
    max_state_gap: float | None
    t: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)  # (n, 6) x, z, theta, w, q, delta
    cmd: np.ndarray = field(repr=False)  # (n,) the command in force from each sample
    z_e: np.ndarray = field(repr=False)
    v_e: np.ndarray = field(repr=False)

    def summary(self) -> dict:
        """The scalar figures (JSON-ready)."""
        return {k: v for k, v in asdict(self).items()
                if k not in ("t", "states", "cmd", "z_e", "v_e")}


@dataclass(frozen=True)
class MinTimeResult:
    """A solved minimum-time problem.

    T [s]: the approach time (the band entered at T and held to T + hold_s); t [s] (N+M+1,)
    the node times; states (N+M+1, 6): (x, z, theta, w, q, delta) [m, m, rad, m/s, rad/s, rad]
    at the nodes; controls (N+M,) [rad]: delta_c held on [t_i, t_i+1); status: IPOPT's
    return status, success; iterations; solve_s [s] the wall time of the solve;
    verification: grid and 200 Hz plant runs (:func:`verify`), empty if not asked.
    """

    initial: tuple[float, float, float]
    T: float
    hold_s: float
    n_intervals: int
    n_hold: int
    t: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)
    controls: np.ndarray = field(repr=False)
    status: str
    success: bool
    iterations: int
    solve_s: float
    guess_source: str
    verification: dict[str, Verification] = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        """The scalar figures and the verifications (JSON-ready)."""
        th = self.states[:, 2]
        alpha = np.arctan2(self.states[:, 3], self.u0)
        return {
            "initial": list(self.initial), "T_s": self.T, "hold_s": self.hold_s,
            "n_intervals": self.n_intervals, "n_hold": self.n_hold, "status": self.status,
            "success": self.success, "iterations": self.iterations, "solve_s": self.solve_s,
            "guess": self.guess_source,
            "max_abs_theta_deg": float(np.degrees(np.max(np.abs(th)))),
            "max_abs_alpha_deg": float(np.degrees(np.max(np.abs(alpha)))),
            "max_abs_cmd_deg": float(np.degrees(np.max(np.abs(self.controls)))),
            "verification": {k: v.summary() for k, v in self.verification.items()},
        }

    u0: float = 1.25  # m/s, the surge of the model (for alpha)


def min_time_approach(
    initial: Sequence[float],
    *,
    n_intervals: int = 100,
    hold_s: float = 5.0,
    hold_dt: float = 0.1,
    substep_s: float = 0.02,
    band: Band = Band(),
    margin: float = 0.01,
    reg: float = 1e-6,
    vehicle: Vehicle | None = None,
    path: Path | None = None,
    disturbance_scale: float = 1.0,
    guess: Guess | None = None,
    verify_plant: bool = True,
    ipopt_options: dict | None = None,
) -> MinTimeResult:
    """Solve the minimum-time approach from ``initial`` = (x [m], z [m], theta [rad]).

    Args:
        n_intervals: intervals N of the approach phase [0, T] (each T / N long).
        hold_s: the hold H [s]; hold_dt: its control interval [s] (M = H / hold_dt intervals).
        substep_s: largest RK4 sub-step of the NLP's integrator [s] (approach: from the guess's T).
        band: the settle band; margin: the NLP imposes (1 - margin) x band, so that the optimum
            (which rides the band's edge) is strictly inside the true band on the plant.
        reg: weight of the smoothing term reg * sum((delta_c,i+1 - delta_c,i)^2) [1/rad^2 s]
            (rad^2 of steps; it changes T by far less than the grid does).
        vehicle, path, disturbance_scale: the model (default: Table I, (40), (39) at 1x).
        guess: the initial guess (default: the paper's saturated law flown for 60 s).
        verify_plant: fly the optimum on the plant (:func:`verify`).
        ipopt_options: extra IPOPT options.
    """
    import casadi as ca

    veh = vehicle or load_vehicle()
    pth = path or SinusoidPath()
    x0, z0, th0 = (float(v) for v in initial)
    if guess is None:
        guess, _ = law_guess((x0, z0, th0), vehicle=veh, disturbance_scale=disturbance_scale)
    N = int(n_intervals)
    M = max(1, int(round(hold_s / hold_dt)))
    hdt = hold_s / M
    u0 = veh.u0
    fmax = veh.fin_max_rad

    rhs7 = casadi_rhs(veh, disturbance_scale)
    ys = ca.SX.sym("y", 6)
    ts, cs, dts = ca.SX.sym("t"), ca.SX.sym("c"), ca.SX.sym("dt")

    def f6(t, y, c):
        d7 = rhs7(t, ca.vertcat(y[0], y[1], y[2], u0, y[3], y[4], y[5]), c)
        return ca.vertcat(d7[0], d7[1], d7[2], d7[4], d7[5], d7[6])

    def rk4(n_sub: int, keep: bool):
        h = dts / n_sub
        y = ys
        pts = []
        for i in range(n_sub):
            t = ts + i * h
            k1 = f6(t, y, cs)
            k2 = f6(t + h / 2, y + h / 2 * k1, cs)
            k3 = f6(t + h / 2, y + h / 2 * k2, cs)
            k4 = f6(t + h, y + h * k3, cs)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            pts.append(y)
        outs = [y, ca.horzcat(*pts)] if keep else [y]
        return ca.Function("F", [ys, cs, ts, dts], outs)

    n_sub_a = max(1, math.ceil(guess.T / N / substep_s - 1e-9))
    n_sub_h = max(1, math.ceil(hdt / substep_s - 1e-9))
    Fa = rk4(n_sub_a, False).map(N)
    Fh = rk4(n_sub_h, True).map(M)
    B = casadi_band(pth, u0)

    opti = ca.Opti()
    T = opti.variable()
    Y = opti.variable(6, N + M + 1)
    U = opti.variable(1, N + M)
    ka = ca.DM(np.arange(N)).T
    kh = ca.DM(np.arange(M)).T
    dt_a = T / N
    opti.subject_to(Y[:, 0] == ca.DM([x0, z0, th0, 0.0, 0.0, 0.0]))
    opti.subject_to(Y[:, 1:N + 1] == Fa(Y[:, :N], U[:, :N], ka * dt_a, ca.repmat(dt_a, 1, N)))
    yh_end, yh_pts = Fh(Y[:, N:N + M], U[:, N:], T + kh * hdt, ca.repmat(hdt, 1, M))
    opti.subject_to(Y[:, N + 1:] == yh_end)
    pts = ca.horzcat(Y[:, N], yh_pts)
    ze, ve = B.map(pts.shape[1])(pts)
    zb, vb = (1.0 - margin) * band.z_m, (1.0 - margin) * band.v_rad
    opti.subject_to(opti.bounded(-zb, ze, zb))
    opti.subject_to(opti.bounded(-vb, ve, vb))
    opti.subject_to(opti.bounded(-fmax, U, fmax))
    opti.subject_to(Y[1, :] >= 0.0)  # the water surface (z down)
    opti.subject_to(opti.bounded(0.2, T, 120.0))
    dU = U[:, 1:] - U[:, :-1]
    opti.minimize(T + reg * ca.sumsqr(dU))

    # the initial guess: the guess's trajectory stretched onto this grid
    tg_a = np.arange(N + 1) * guess.T / N
    tg_h = guess.T + np.arange(1, M + 1) * hdt
    tg = np.concatenate([tg_a, tg_h])
    opti.set_initial(T, guess.T)
    opti.set_initial(Y, guess.states_at(tg).T)
    opti.set_initial(U, np.clip(guess.mean_cmd(tg[:-1], tg[1:]), -fmax, fmax)[None, :])

    opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
            "ipopt.max_iter": 3000, "ipopt.tol": 1e-9}
    opts.update({f"ipopt.{k}" if not k.startswith("ipopt.") else k: v
                 for k, v in (ipopt_options or {}).items()})
    opti.solver("ipopt", opts)
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        val = sol.value
        stats = sol.stats()
    except RuntimeError as exc:  # not converged: keep the last iterate, report the status
        log.warning("IPOPT did not converge from %s (N=%d): %s", initial, N, exc)
        val = opti.debug.value
        stats = opti.stats()
    solve_s = time.perf_counter() - t0
    T_opt = float(val(T))
    t_nodes = np.concatenate([np.arange(N + 1) * T_opt / N, T_opt + np.arange(1, M + 1) * hdt])
    res = MinTimeResult(
        initial=(x0, z0, th0), T=T_opt, hold_s=hold_s, n_intervals=N, n_hold=M, t=t_nodes,
        states=np.asarray(val(Y)).T.copy(), controls=np.asarray(val(U)).ravel().copy(),
        status=str(stats.get("return_status")), success=bool(stats.get("success")),
        iterations=int(stats.get("iter_count", -1)), solve_s=solve_s,
        guess_source=guess.source, u0=u0)
    log.info("state %s N=%d: T = %.4f s (%s, %d iterations, %.1f s)", initial, N, T_opt,
             res.status, res.iterations, solve_s)
    if verify_plant:
        res = replace(res, verification={
            "grid": verify(res, veh, pth, disturbance_scale, band, mode="grid"),
            "200Hz": verify(res, veh, pth, disturbance_scale, band, mode="200Hz")})
    return res


def verify(res: MinTimeResult, vehicle: Vehicle | None = None, path: Path | None = None,
           disturbance_scale: float = 1.0, band: Band = Band(), mode: str = "grid",
           dt: float = CONTROL_DT_S) -> Verification:
    """Fly ``res``'s commands open loop on :class:`sim_plant.models.plant.Plant` and judge the band.

    mode "grid": each command held over its NLP interval, the plant advanced in pieces of at
    most ``dt`` [s] within it (to sample the band); "200Hz": over every control period
    [k dt, (k+1) dt] the mean of the optimal command over that period is held (what a 200 Hz
    autopilot replaying the sequence can send: a grid switch inside a period becomes one
    intermediate command).
    The band is evaluated at every sample by :func:`band_errors` (the product's (7)).
    """
    veh = vehicle or load_vehicle()
    pth = path or SinusoidPath()
    plant = Plant(veh, disturbance_scale=disturbance_scale, fin_limit=True)
    x0, z0, th0 = res.initial
    s: PlantState = plant.initial(x0, z0, th0)
    edges = res.t
    t_end = float(edges[-1])
    ts, ys, cmds = [0.0], [s], []
    gap = None
    if mode == "grid":
        gaps = [0.0]
        t = 0.0
        for k, c in enumerate(res.controls):
            span = float(edges[k + 1] - edges[k])
            n = max(1, math.ceil(span / dt - 1e-9))
            for i in range(n):
                s = plant.advance(t + i * span / n, s, float(c), span / n)
                ts.append(float(edges[k]) + (i + 1) * span / n)
                ys.append(s)
                cmds.append(float(c))
            t = float(edges[k + 1])
            node = np.array([s.x, s.z, s.theta, s.w, s.q, s.delta])
            gaps.append(float(np.max(np.abs(node - res.states[k + 1]))))
        gap = max(gaps)
    elif mode == "200Hz":
        n = int(math.floor(t_end / dt + 1e-9))
        cum = np.concatenate([[0.0], np.cumsum(res.controls * np.diff(edges))])
        tk = np.arange(n + 1) * dt
        per = np.diff(np.interp(tk, edges, cum)) / dt  # the mean command over each period
        for k in range(n):
            c = float(per[k])
            s = plant.advance(k * dt, s, c, dt)
            ts.append((k + 1) * dt)
            ys.append(s)
            cmds.append(c)
    else:
        raise ValueError(f"unknown verification mode {mode!r}")
    cmds.append(cmds[-1])
    t_arr = np.array(ts)
    st = np.array([[p.x, p.z, p.theta, p.w, p.q, p.delta] for p in ys])
    errs = np.array([band_errors(pth, p.x, p.z, p.theta, p.u, p.w)[:2] for p in ys])
    z_e, v_e = errs[:, 0], errs[:, 1]
    viol = band.violation(z_e, v_e)
    inside = viol < 0.0
    bad = np.nonzero(~inside)[0]
    entry = None
    if inside[-1]:
        entry = float(t_arr[0 if len(bad) == 0 else bad[-1] + 1])
    win = t_arr >= res.T - 1e-9
    return Verification(
        mode=mode, entry_time_s=entry, held=bool(inside[win].all()),
        max_abs_z_e_m=float(np.max(np.abs(z_e[win]))),
        max_abs_v_e_deg=float(np.degrees(np.max(np.abs(v_e[win])))),
        max_violation=float(np.max(viol[win])), max_state_gap=gap,
        t=t_arr, states=st, cmd=np.array(cmds), z_e=z_e, v_e=v_e)


def per_state_bounds(states: Sequence[Sequence[float]],
                     grids: Sequence[int] = DEFAULT_GRIDS, *, hold_s: float = 5.0,
                     margin: float = 0.01) -> dict[int, dict]:
    """The minimum-time bound of each initial state, by state number (1, 2, ...).

    states: (x, z, theta) [m, m, rad] (tools/min_time_bound.py: Case II, Table II).
    For each: the paper's saturated law flown 60 s (its settle time; the initial guess), then
    the NLP on every grid of ``grids`` (the first from the law's trajectory, each finer one
    warm-started from the coarser solution, each verified on the plant) and the finest grid once
    more from the law's trajectory. Each value: "initial", "T_min_s" (finest grid),
    "verified_entry_s" (200 Hz replay), "verified_grid_entry_s", "verified" (held on the plant,
    both replays, and IPOPT converged), "law_settle_s" (the product's rule),
    "law_settle_geometric_s" (:func:`geometric_settle_time`), "ratio" (law / T_min),
    "T_finest_from_law_guess_s" and its status, plus "results" (a :class:`MinTimeResult` per
    grid) and "law" (the law's run).
    """
    veh = load_vehicle()
    path = SinusoidPath()
    out: dict[int, dict] = {}
    for i, st in enumerate(states, 1):
        g, law = law_guess(st)
        col = {c: j for j, c in enumerate(law.columns)}
        d = law.data
        law_geo = geometric_settle_time(path, d[:, col["t"]],
                                        d[:, [col[k] for k in ("x", "z", "theta", "w")]],
                                        veh.u0)
        results: list[MinTimeResult] = []
        for n in grids:
            results.append(min_time_approach(
                st, n_intervals=n, hold_s=hold_s, margin=margin,
                guess=g if not results else guess_from_result(results[-1])))
        cold = min_time_approach(st, n_intervals=grids[-1], hold_s=hold_s, margin=margin,
                                 guess=g, verify_plant=False)
        best = results[-1]
        v = best.verification
        law_settle = law.summary["settle_time_s"]
        out[i] = {
            "initial": [float(c) for c in st],
            "T_min_s": best.T,
            "verified_entry_s": v["200Hz"].entry_time_s,
            "verified_grid_entry_s": v["grid"].entry_time_s,
            "verified": bool(v["grid"].held and v["200Hz"].held and best.success),
            "law_settle_s": law_settle,
            "law_settle_geometric_s": law_geo,
            "ratio": (law_settle / best.T) if law_settle is not None else None,
            "T_finest_from_law_guess_s": cold.T,
            "finest_from_law_guess_status": cold.status,
            "results": results,
            "law": law,
        }
    return out


def load_bounds(path: str | FsPath | None = None) -> dict[int, dict]:
    """The per-state bounds written by tools/min_time_bound.py, by state number (1-4).

    Each value: {"initial": [x, z, theta], "T_min_s": ..., "verified_entry_s": ...,
    "law_settle_s": ..., "ratio": ...} ([m, m, rad], [s]). Raises OSError if the file is absent.
    """
    doc = json.loads(FsPath(path or DEFAULT_BOUND_FILE).read_text())
    return {int(r["state"]): {k: r[k] for k in ("initial", "T_min_s", "verified_entry_s",
                                                "law_settle_s", "ratio")}
            for r in doc["states"]}
