#!/usr/bin/env python3
"""Time the campaign's per-scenario feasibility check (issue 26), before and after, in one sitting.

``before`` is :func:`reference_assess`: the numpy code of ``sim_plant.studies.feasibility``
as it was before the C kernel (its ``trim_profile`` and ``assess`` kept here verbatim, on the
module's unchanged ``f_w`` / ``f_q`` / ``_w_dot``); ``after`` is ``assess`` as the campaign
calls it (``feasibility_of``: the drawn vehicle, its disturbance scale and servo slew). Each
figure is the median over the draws ``campaign.draw(seed, i)``, i < n, of one call's wall time.

    .venv/bin/python tools/bench_feasibility.py [--n 50] [--seed 1] [--compare 0]

prints ``feasibility: before X ms/draw, after Y ms/draw (ratio R)``; ``--compare N`` also holds
the two equal on N draws (verdicts identical, the largest difference of each field in deg).
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import time

import numpy as np

from autopilot.path import PATH_EPS, Path, SinusoidPath
from autopilot.vehicle import Vehicle
from sim_plant.studies import campaign
from sim_plant.studies.feasibility import (
    ALPHA_MAX_RAD,
    FIN_MARGIN_FRAC,
    Feasibility,
    Trim,
    _dds,
    _grid,
    _w_dot,
    assess,
    f_q,
)

log = logging.getLogger("bench_feasibility")

#: The fields of Feasibility compared as numbers [deg, deg/s].
NUM_FIELDS = ("trim_max_deg", "trim_lo_deg", "trim_hi_deg", "fin_max_deg", "allowed_deg",
              "alpha_max_deg", "rate_max_dps")


def reference_trim_profile(vehicle: Vehicle, disturbance_scale: float, path: Path | None = None,
                           n_s: int = 180, n_d: int = 5, periods: int = 2) -> Trim:
    """``feasibility.trim_profile`` before the C kernel, verbatim but for its two log messages
    (numpy, per-call geometry)."""
    path = path or SinusoidPath()
    s, period = _grid(path, n_s)
    ds = period / n_s
    d = (np.linspace(1.0 - vehicle.d_amp, 1.0 + vehicle.d_amp, n_d) if n_d > 1
         else np.ones(1))
    u = vehicle.u0
    dist_w = disturbance_scale * vehicle.a_w * d  # (39) / (m - Z_wdot)
    dist_q = (disturbance_scale * vehicle.a_q * d)[:, None]  # (39) / (I_yy - M_qdot)

    def geom(si: float) -> tuple[float, float, float]:
        _, _, dx, dz, ddx, ddz = path.derivs(si)
        norm = max(math.hypot(dx, dz), PATH_EPS)
        return -math.atan2(dz, dx), -(dx * ddz - dz * ddx) / norm ** 3, norm  # (5), (6)

    half = [geom((i + 0.5) * ds) for i in range(n_s)]
    full = [geom(i * ds) for i in range(n_s)]

    def dw_ds(w: np.ndarray, g: tuple[float, float, float]) -> np.ndarray:
        v_d, kappa, norm = g
        wd, _ = _w_dot(vehicle, u, w, kappa, v_d, dist_w)
        return wd * norm / np.sqrt(u * u + w * w)  # / s_dot

    w = np.zeros(len(d))
    ws = np.empty((len(d), n_s))
    for p in range(max(2, periods)):
        for i in range(n_s):
            if p == periods - 1:
                ws[:, i] = w
            g0, gh, g1 = full[i], half[i], full[(i + 1) % n_s]
            k1 = dw_ds(w, g0)
            k2 = dw_ds(w + 0.5 * ds * k1, gh)
            k3 = dw_ds(w + 0.5 * ds * k2, gh)
            k4 = dw_ds(w + ds * k3, g1)
            w = w + ds / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    v_d = np.array([g[0] for g in full])
    kappa = np.array([g[1] for g in full])
    norm = np.array([g[2] for g in full])
    w = ws
    V = np.hypot(u, w)
    _, q = _w_dot(vehicle, u, w, kappa, v_d, dist_w[:, None])
    slope = 1.0 - (vehicle.m + vehicle.Z_uq) * u * u / ((vehicle.m - vehicle.Z_wdot) * V * V)
    alpha = np.arctan2(w, u)
    ok = np.isfinite(w) & (np.abs(alpha) < ALPHA_MAX_RAD) & (slope > 0.0)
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


def reference_assess(vehicle: Vehicle, disturbance_scale: float, path: Path | None = None,
                     fin_rate_limit: float = math.inf, margin_frac: float = FIN_MARGIN_FRAC
                     ) -> Feasibility:
    """``feasibility.assess`` before the C kernel, verbatim (on :func:`reference_trim_profile`)."""
    tr = reference_trim_profile(vehicle, disturbance_scale, path)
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


def scenario_args(seed: int, index: int) -> tuple[Vehicle, float, float]:
    """(vehicle, disturbance scale, slew [rad/s]) of scenario (seed, index), as
    ``campaign.feasibility_of`` passes them to ``assess``."""
    d = campaign.draw(seed, index)
    return campaign.vehicle_of(d), d.disturbance, math.radians(d.rate_dps)


def old_and_new(seed: int, index: int) -> tuple[Feasibility, Feasibility]:
    """The feasibility of one scenario by the old code and by the new (``assess``)."""
    v, dist, slew = scenario_args(seed, index)
    return (reference_assess(v, dist, fin_rate_limit=slew),
            assess(v, dist, fin_rate_limit=slew))


def compare(seed: int, n: int) -> dict:
    """Old against new on draws 0..n-1: the number of draws whose verdict (feasible, reason)
    differs, of those not bitwise equal, and the largest difference per numeric field."""
    verdict_diff, not_bitwise = 0, 0
    worst = dict.fromkeys(NUM_FIELDS, 0.0)
    for i in range(n):
        a, b = old_and_new(seed, i)
        verdict_diff += (a.feasible, a.reason) != (b.feasible, b.reason)
        not_bitwise += any(not (getattr(a, f) == getattr(b, f)
                                or (math.isnan(getattr(a, f)) and math.isnan(getattr(b, f))))
                           for f in NUM_FIELDS)
        for f in NUM_FIELDS:
            x, y = getattr(a, f), getattr(b, f)
            if not (math.isnan(x) and math.isnan(y)):
                worst[f] = max(worst[f], abs(x - y))
    return {"n": n, "verdict_diff": verdict_diff, "not_bitwise": not_bitwise, "max_abs": worst}


def _median_ms(fn, args: list) -> float:
    times = []
    for a in args:
        t0 = time.perf_counter()
        fn(a[0], a[1], fin_rate_limit=a[2])
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def bench(seed: int, n: int) -> tuple[float, float]:
    """(before, after) median ms per draw over draws 0..n-1 of ``seed``, the same sitting."""
    args = [scenario_args(seed, i) for i in range(n)]
    assess(*args[0][:2])  # build / load the C kernel and the geometry cache outside the timing
    before = _median_ms(reference_assess, args)
    after = _median_ms(assess, args)
    return before, after


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="draws timed (default 50)")
    ap.add_argument("--seed", type=int, default=1, help="the campaign's seed (default 1)")
    ap.add_argument("--compare", type=int, default=0, metavar="N",
                    help="also compare old and new on N draws")
    a = ap.parse_args(argv)
    before, after = bench(a.seed, a.n)
    print(f"feasibility: before {before:.2f} ms/draw, after {after:.3f} ms/draw "
          f"(ratio {before / after:.0f})")
    if a.compare:
        c = compare(a.seed, a.compare)
        worst = ", ".join(f"{k} {v:.3g}" for k, v in c["max_abs"].items())
        print(f"compare on {c['n']} draws: verdicts differ on {c['verdict_diff']}, "
              f"not bitwise on {c['not_bitwise']}; max |old - new|: {worst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
