"""``auv-campaign``: a Monte-Carlo robustness study of the saturated controller, run in process.

Each scenario i of a study with seed S is drawn from ``numpy.random.default_rng([S, i])`` alone,
so any run can be replayed by itself (``auv-campaign replay --seed S --index I --preset P``).
Drawn per scenario (uniform): initial state x0 in [-30, 30] m, z0 in [1, 50] m (the path is at
18.5-21.5 m), theta0 in [-1.2, 1.2] rad; disturbance scale in [0, 2]; every hydrodynamic
coefficient of (3) (M_* and Z_*) off by a factor in [0.7, 1.3]; sensor noise 0-2x the typical
suite; servo lag lambda in [0.05, 0.3] s; servo slew limit in [30, 300] deg/s.

Each scenario is flown once per preset of the parameter table (``autopilot.params.PRESETS``:
``paper``, ``field``; ``--presets paper,field``), the overrides read from
``preset_values(name)`` when the run is flown (what a preset set is written into every row).
``bounded`` (the paper's law with projection and a boundary layer, ``paper.BOUNDED``) is kept as
an extra named comparison, flown only when asked for.

Feasibility (``sim_plant.studies.feasibility``): from the drawn vehicle and disturbance alone, the trim
fin that holds path (40) over a whole period and d(t) in [0.9, 1.1]; a scenario whose trim
exceeds 90 % of the fin limit is infeasible: no law can hold the path there, and the report
counts success among the feasible scenarios beside the raw rate.

Success: finite, and the vehicle is within |z_e| < 0.2 m and |v_e| < 3 deg from some time on
to the end of the 60 s run, that time at least 5 s before the end (looser than the noise-free
0.05 m / 1 deg because of sensor noise); that time is the settle time of the study. The errors
are the true-state ones (log columns ``z_e_true``, ``v_e_true``) where the log has them, else
the autopilot's own (``z_e``, ``v_e``, from the measured state).

Runs go to local processes (``--workers``, all cores by default; nothing to start) or to a Dask
cluster (``--scheduler tcp://HOST:PORT``, or ``--dask-local`` for a local one), in batches of
scenarios (at most BATCH_SIZE runs a task). Engines (``--engine``, ENGINES): ``compiled``
(the default: sim_plant.compiled.loop.run_compiled, the whole closed loop in C) or ``python``
(sim_plant.closed_loop.run with the Python core, the reference); the rows are the same bytes. A
scenario the compiled engine refuses (NotCompiled) is flown by the Python engine and counted
(``engine_fallbacks``).
"""

from __future__ import annotations

import argparse
import csv
import functools
import itertools
import json
import logging
import math
import os
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path as FsPath

import numpy as np

from autopilot.params import PRESETS, ParamError, preset_values
from autopilot.record import LOG_COLUMNS
from autopilot.vehicle import Vehicle, load_vehicle

from .. import plots
from ..closed_loop import RunResult, RunSpec, run, write_outputs
from ..models.sensors import SensorModel
from .engines import DEFAULT_ENGINE, ENGINES, check_engine, fly
from .feasibility import FIN_MARGIN_FRAC, Feasibility, assess, check_against_closed_loop
from .paper import BOUNDED
from .resources import Progress, peak_rss
from .tails import QUANTILES, Metric, failure_rate, quantile_table, taxonomy, worst_runs

__all__ = ["ENGINES", "DEFAULT_ENGINE", "BATCH_SIZE", "check_engine", "fly", "fly_batch",
           "build_parser", "replay_command", "TAIL_METRICS", "WORST_KEY",
           "draw", "fly_one", "run_study", "main", "COEFFS", "EXTRA_VARIANTS", "variant_values",
           "variant_names", "feasibility_of", "vehicle_of", "failure_reason", "reason_kind",
           "error_columns", "write_report", "write_table", "read_table"]

log = logging.getLogger(__name__)

COEFFS = ("M_qdot", "M_ww", "M_qq", "M_uq", "M_uw", "M_uudelta",
          "Z_wdot", "Z_ww", "Z_qq", "Z_uw", "Z_uq")
#: Named comparisons beyond the table's presets (flown only when named in ``--presets``).
EXTRA_VARIANTS: dict[str, dict[str, float]] = {"bounded": dict(BOUNDED)}
OK_Z_M = 0.2
OK_V_DEG = 3.0
DURATION_S = 60.0
#: The settle time must be this much before the end of the run [s].
SETTLE_BEFORE_END_S = 5.0
#: Failure reasons look at the last TAIL_S of a run [s].
TAIL_S = 20.0
#: A run "leaves the envelope" when |z_e| grows this far beyond its start [m] ...
ENVELOPE_GROW_M = 5.0
#: ... or the pitch exceeds this [deg].
ENVELOPE_THETA_DEG = 80.0
#: Columns of a row that are text.
_STR_COLUMNS = frozenset(("preset", "variant", "preset_values", "errors", "reason",
                          "infeasible_why"))
#: The engines that fly a scenario: the compiled closed loop (C) and the Python reference.
#: At most this many runs (scenario x preset) per task given to a process or a Dask worker.
BATCH_SIZE = 50
#: The worst runs of the report are ranked by this key (higher is worse) ...
WORST_KEY = "max |z_e| over the last 10 s (a non-finite run first)"
#: ... and the tails are these columns of a row, over the feasible scenarios.
TAIL_METRICS: tuple[Metric, ...] = (
    Metric("min_alt_m", "min altitude [m]", "low"),
    Metric("settle_s", "settle time [s] (never: +inf)", "high", missing=math.inf),
    Metric("peak_fin_rate_dps", "peak fin rate, settled or 2nd half [deg/s]", "high"),
    Metric("max_abs_alt_err_m", "max altitude error [m]", "high"),
    Metric("max_abs_z_e_last10s", "depth error: max |z_e|, last 10 s [m] (non-finite: +inf)",
           "high", missing=math.inf),
)


def variant_names() -> tuple[str, ...]:
    """Every name ``--presets`` accepts: the table's presets, then EXTRA_VARIANTS."""
    return (*PRESETS, *EXTRA_VARIANTS)


def variant_values(name: str) -> dict[str, float]:
    """The parameter overrides of preset (or extra comparison) ``name``, read now.

    Raises:
        ValueError: an unknown name."""
    if name in EXTRA_VARIANTS:
        return dict(EXTRA_VARIANTS[name])
    try:
        return preset_values(name)
    except ParamError as exc:
        raise ValueError(f"unknown preset {name!r}; choose from {', '.join(variant_names())}"
                         ) from exc


@dataclass(frozen=True)
class Draw:
    """One scenario's draw: initial state [m, m, rad], disturbance scale of (39) [-],
    coefficient factors [-], sensor noise scale [-], servo lag [s] and slew [deg/s]."""

    seed: int
    index: int
    x0: float
    z0: float
    theta0: float
    disturbance: float
    factors: dict
    noise: float
    lag_s: float
    rate_dps: float


def draw(seed: int, index: int) -> Draw:
    """The scenario ``index`` of study ``seed`` (deterministic, independent of other indices)."""
    rng = np.random.default_rng([seed, index])
    u = rng.uniform
    return Draw(
        seed=seed, index=index,
        x0=float(u(-30, 30)), z0=float(u(1, 50)), theta0=float(u(-1.2, 1.2)),
        disturbance=float(u(0, 2)),
        factors={c: float(u(0.7, 1.3)) for c in COEFFS},
        noise=float(u(0, 2)), lag_s=float(u(0.05, 0.3)), rate_dps=float(u(30, 300)),
    )


@functools.lru_cache(maxsize=1)
def _base_vehicle() -> Vehicle:
    return load_vehicle()


def vehicle_of(d: Draw) -> Vehicle:
    """The drawn vehicle: Table I with the coefficient factors and the servo lag of ``d``."""
    return replace(_base_vehicle().scaled(d.factors), lambda_s=d.lag_s)


@functools.lru_cache(maxsize=256)
def feasibility_of(seed: int, index: int) -> Feasibility:
    """Feasibility of scenario (seed, index): its trim fin along path (40) (the same for every
    preset; cached per process)."""
    d = draw(seed, index)
    return assess(vehicle_of(d), d.disturbance, fin_rate_limit=math.radians(d.rate_dps))


def scenario_of(d: Draw, variant: str, duration_s: float = DURATION_S) -> RunSpec:
    """The closed-loop run of draw ``d`` with preset ``variant`` (values read now)."""
    return RunSpec(
        controller="saturated",
        initial=(d.x0, d.z0, d.theta0),
        duration_s=duration_s,
        params=variant_values(variant),
        vehicle=vehicle_of(d),
        disturbance=d.disturbance,
        sensors=SensorModel(noise_scale=d.noise, seed=d.seed * 1_000_003 + d.index),
        fin_rate_limit=math.radians(d.rate_dps),
    )


def error_columns(columns: Sequence[str] = LOG_COLUMNS) -> tuple[str, str, str]:
    """(z error, v error, "true" | "measured"): the true-state guidance errors where the log
    has them (z_e_true, v_e_true), else the autopilot's own (z_e, v_e)."""
    if "z_e_true" in columns and "v_e_true" in columns:
        return "z_e_true", "v_e_true", "true"
    return "z_e", "v_e", "measured"


def _ok_time(t: np.ndarray, z: np.ndarray, v: np.ndarray) -> float | None:
    inside = (np.abs(z) < OK_Z_M) & (np.abs(v) < math.radians(OK_V_DEG))
    if not len(inside) or not inside[-1]:
        return None
    bad = np.nonzero(~inside)[0]
    return float(t[0 if len(bad) == 0 else bad[-1] + 1])


def failure_reason(t: np.ndarray, z_e: np.ndarray, v_e: np.ndarray, theta: np.ndarray,
                   depth: np.ndarray, finite: bool, ok_t: float | None,
                   duration: float) -> str:
    """One line on why a run failed (t [s], z_e [m], v_e [rad], theta [rad], depth [m]).

    In order: non-finite; leaves the envelope (|z_e| grows ENVELOPE_GROW_M beyond its start,
    or |theta| > ENVELOPE_THETA_DEG); in band at the end but settled too late; still
    approaching (|z_e| falling over the last TAIL_S, not yet in band); a steady offset; a limit
    cycle of |z_e| (two exits from the band or more in the last TAIL_S); out of the band at the
    end; |v_e| out of band with z_e held. A broach of the surface is noted first."""
    if not finite:
        return "non-finite"
    pre = ""
    at_top = np.nonzero(depth[1:] <= 0.0)[0]
    if len(at_top):
        pre = f"broaches the surface at {t[1 + at_top[0]]:.0f} s; "
    az = np.abs(z_e)
    i = int(np.argmax(az))
    if az[i] > az[0] + ENVELOPE_GROW_M:
        return (f"{pre}leaves the envelope: |z_e| up to {az[i]:.1f} m at {t[i]:.0f} s "
                f"(started at {az[0]:.1f} m)")
    th = float(np.degrees(np.max(np.abs(theta))))
    if th > ENVELOPE_THETA_DEG:
        return f"{pre}leaves the envelope: |theta| up to {th:.0f} deg"
    if ok_t is not None:
        return (f"{pre}settles after the window: in band from {ok_t:.1f} s (needed by "
                f"{duration - SETTLE_BEFORE_END_S:.0f} s)")
    tail = t >= t[-1] - TAIL_S
    zt, vt = az[tail], np.degrees(np.abs(v_e[tail]))
    out = (zt >= OK_Z_M) | (vt >= OK_V_DEG)
    exits = int(np.sum(out[1:] & ~out[:-1]))
    if zt[-1] >= OK_Z_M and zt[-1] < 0.7 * zt[0] and zt.max() <= 1.05 * zt[0]:
        return (f"{pre}still approaching: |z_e| {zt[0]:.2f} -> {zt[-1]:.2f} m over the last "
                f"{TAIL_S:.0f} s (settles after the {duration:.0f} s window)")
    if zt.min() >= OK_Z_M:
        return f"{pre}steady offset: |z_e| {zt.min():.2f}-{zt.max():.2f} m over the last {TAIL_S:.0f} s"
    if zt.max() >= OK_Z_M and exits >= 2:
        return (f"{pre}limit cycle |z_e| up to {zt.max():.2f} m ({exits} exits from the band "
                f"in the last {TAIL_S:.0f} s)")
    if zt.max() >= OK_Z_M:
        return (f"{pre}out of the band at the end: |z_e| up to {zt.max():.2f} m in the last "
                f"{TAIL_S:.0f} s")
    return (f"{pre}|v_e| up to {vt.max():.1f} deg ({exits} exits from the band in the last "
            f"{TAIL_S:.0f} s; |z_e| < {OK_Z_M} m held)")


#: The kinds of failure_reason, in its order.
REASON_KINDS = ("non-finite", "leaves the envelope", "settles after the window",
                "still approaching", "steady offset", "limit cycle",
                "out of the band at the end", "|v_e| out of band")


def reason_kind(reason: str) -> str:
    """The kind (one of REASON_KINDS, or "other") of a failure_reason line."""
    r = reason.split("; ")[-1]
    if r.startswith("|v_e| up to"):
        return "|v_e| out of band"
    return next((k for k in REASON_KINDS if r.startswith(k)), "other")


def _none(x: float) -> float | None:
    return None if not math.isfinite(x) else x


def _parse_task(args: Sequence) -> tuple[int, int, str, float, str]:
    """(seed, index, preset, duration[, engine]) with the engine defaulted."""
    if len(args) == 4:
        return (*args, DEFAULT_ENGINE)  # type: ignore[return-value]
    if len(args) == 5:
        return tuple(args)  # type: ignore[return-value]
    raise ValueError(f"a task is (seed, index, preset, duration[, engine]), not {args!r}")


def _fly_row(args: Sequence) -> tuple[dict, bool]:
    """The row of one task and whether the Python engine flew it in the compiled one's place."""
    seed, index, variant, duration, engine = _parse_task(args)
    d = draw(seed, index)
    sc = scenario_of(d, variant, duration)
    res, by = fly(sc, engine)
    return _row_of(d, sc, res, variant, duration), by != engine


def fly_one(args: Sequence) -> dict:
    """Fly one (seed, index, preset, duration[, engine]) and return its table row (the engine
    defaults to DEFAULT_ENGINE; the row does not depend on it).

    Raises:
        ValueError: a malformed task, an unknown preset or engine; as :func:`fly`."""
    return _fly_row(args)[0]


def fly_batch(tasks: Sequence[Sequence]) -> list[tuple[dict, bool]]:
    """Fly a batch of tasks (one process or Dask task): per task, its row and whether the
    compiled engine refused it (flown in Python instead)."""
    return [_fly_row(t) for t in tasks]


def _row_of(d: Draw, sc: RunSpec, res: RunResult, variant: str, duration: float) -> dict:
    """The table row of draw ``d`` flown as ``sc`` with preset ``variant`` for ``duration``
    [s]: the draw, the feasibility, success, settle time [s], the failure reason, the
    integrated |z_e| [m s], max |z_e| over the last 10 s [m], max W1 norm, the peak fin rate
    [deg/s] (between two rows) from the summary's settle time on, else over the second half of
    the run (closed_loop's summary, autopilot.record.fin_metrics) and finiteness."""
    seed, index = d.seed, d.index
    c = res.columns
    D = res.data
    zc, vc, errors = error_columns(c)
    t, z, v = D[:, c.index("t")], D[:, c.index(zc)], D[:, c.index(vc)]
    if errors == "true" and not (np.isfinite(z).all() and np.isfinite(v).all()):
        zc, vc, errors = "z_e", "v_e", "measured"  # the truth is not known on every row
        z, v = D[:, c.index(zc)], D[:, c.index(vc)]
    finite = res.summary["finite"]
    ok_t = _ok_time(t, z, v) if finite else None
    success = bool(finite and ok_t is not None and ok_t < duration - SETTLE_BEFORE_END_S)
    w = D[:, c.index("w1_norm")]
    fe = feasibility_of(seed, index)
    reason = "" if success else failure_reason(
        t, z, v, D[:, c.index("theta")], D[:, c.index("z")], finite, ok_t, duration)
    return {
        "index": index, "seed": seed, "preset": variant,
        "preset_values": json.dumps(dict(sc.params), sort_keys=True),
        "x0": d.x0, "z0": d.z0, "theta0": d.theta0, "disturbance": d.disturbance,
        "noise": d.noise, "lag_s": d.lag_s, "rate_dps": d.rate_dps,
        **{f"f_{k}": v_ for k, v_ in d.factors.items()},
        "feasible": fe.feasible, "trim_lo_deg": _none(fe.trim_lo_deg),
        "trim_hi_deg": _none(fe.trim_hi_deg), "trim_max_deg": _none(fe.trim_max_deg),
        "infeasible_why": fe.reason,
        "errors": errors,
        "success": success,
        "settle_s": ok_t,
        "reason": reason,
        "iae_z_e": res.summary["iae_z_e"],
        "max_abs_z_e_last10s": float(np.max(np.abs(z[t >= duration - 10.0]))) if finite else None,
        "max_w1_norm": float(np.nanmax(w)) if finite else None,
        "finite": finite,
        "duration_s": float(duration),
        "peak_fin_rate_dps": (res.summary.get("fin") or {}).get("peak_fin_rate_deg_s"),
    }


def fly_grid_point(args: tuple[float, float, str, float]) -> dict:
    """Nominal vehicle (Table I, disturbance (39), no noise) from x0 = -4 m, z0, theta0."""
    z0, th0, variant, duration = args
    res = run(RunSpec(controller="saturated", initial=(-4.0, z0, th0), duration_s=duration,
                       params=variant_values(variant)))
    s = res.summary
    return {"z0": z0, "theta0": th0, "variant": variant, "settle_s": s["settle_time_s"],
            "finite": s["finite"], "final_z_e": s["final_z_e"]}


def region_study(nz: int, nt: int, workers: int | None, duration: float = DURATION_S,
                 variant: str = "paper") -> list[dict]:
    """Grid of initial depth z0 in [1, 60] m and pitch theta0 in [-1.4, 1.4] rad."""
    tasks = [(float(z), float(th), variant, duration)
             for z in np.linspace(1.0, 60.0, nz) for th in np.linspace(-1.4, 1.4, nt)]
    w = workers or os.cpu_count() or 1
    if w == 1:
        return [fly_grid_point(x) for x in tasks]
    with ProcessPoolExecutor(max_workers=w) as ex:
        return list(ex.map(fly_grid_point, tasks))


def write_region(rows: list[dict], out: FsPath, nz: int, nt: int) -> FsPath:
    z = np.array([r["z0"] for r in rows]).reshape(nz, nt)
    th = np.array([r["theta0"] for r in rows]).reshape(nz, nt)
    st = np.array([np.nan if r["settle_s"] is None else r["settle_s"] for r in rows]).reshape(nz, nt)
    bad = np.isnan(st)
    plots.region_map(z, th, st, out)
    lines = ["# Convergence region (nominal vehicle)", "",
             f"Grid of {nz} initial depths z0 in [1, 60] m x {nt} pitches theta0 in "
             "[-1.4, 1.4] rad, x0 = -4 m, Table I, disturbance (39), no noise, 60 s. Settle "
             "time per point (s; 'never' = not within 60 s):", "",
             "| z0 - 20 [m] | " + " | ".join(f"{v:+.2f}" for v in th[0]) + " |",
             "|---|" + "---|" * nt]
    for i in range(nz):
        cells = ["never" if np.isnan(v) else f"{v:.1f}" for v in st[i]]
        lines.append(f"| {z[i, 0] - 20:+.1f} | " + " | ".join(cells) + " |")
    conv = ~bad
    far = conv & (np.abs(z - 20.0) > 10.0)
    slope = (float(np.polyfit(np.abs(z[far] - 20.0), st[far], 1)[0])
             if far.sum() >= 3 else float("nan"))
    finite = all(r["finite"] for r in rows)
    i, j = np.unravel_index(int(np.nanargmax(st)), st.shape) if conv.any() else (0, 0)
    lines += ["", f"{int(conv.sum())} of {conv.size} points converge within 60 s; every run "
              f"{'stays finite' if finite else 'does NOT always stay finite'}. The slowest "
              f"settles in {np.nanmax(st):.1f} s (offset {z[i, j] - 20:+.1f} m, theta0 "
              f"{th[i, j]:+.2f} rad). Beyond 10 m of offset the settle time grows by about "
              f"{slope:.2f} s per metre: the fin-limited approach speed, so the 60 s horizon, "
              "not stability, bounds the region here.", "", "Figure: `region_map.png`.", ""]
    p = out / "region.md"
    p.write_text("\n".join(lines))
    return p


def _tasks(seed: int, n: int, variants: Iterable[str], duration: float,
           engine: str = DEFAULT_ENGINE) -> list[tuple]:
    return [(seed, i, v, duration, engine) for i in range(n) for v in variants]


def _batches(tasks: list[tuple], workers: int) -> list[list[tuple]]:
    """Consecutive batches of at most BATCH_SIZE tasks, at least four per worker when the
    tasks allow (a scenario's presets stay together where they can: its feasibility is cached
    per process)."""
    size = max(1, min(BATCH_SIZE, math.ceil(len(tasks) / (4 * max(1, workers)))))
    return [tasks[i:i + size] for i in range(0, len(tasks), size)]


def iter_study(seed: int, n: int, variants: Sequence[str] | None = None,
               workers: int | None = None, scheduler: str | None = None,
               dask_local: bool = False, duration: float = DURATION_S,
               engine: str = DEFAULT_ENGINE, stats: dict | None = None
               ) -> Iterator[tuple[dict, bool]]:
    """Fly the study and yield (row, fell back) per run as the batches come back, in (index,
    preset) order whatever the executor (see :func:`run_study`): a study of 100,000 scenarios
    holds a few batches at a time, not its results. ``stats`` is filled with ``batches`` and
    ``workers`` before the first row. Raises as :func:`run_study`, before any run."""
    variants = tuple(PRESETS) if variants is None else tuple(variants)
    for v in variants:
        variant_values(v)  # unknown names fail here, before any run
    check_engine(engine)
    tasks = _tasks(seed, n, variants, duration, engine)
    if scheduler or dask_local:
        try:
            from dask.distributed import Client, LocalCluster, as_completed
        except ImportError as exc:  # pragma: no cover - dask is a test extra
            raise RuntimeError("Dask is not installed: pip install 'dask[distributed]'") from exc
        cluster = None
        if dask_local:
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            w = max(1, sum(client.nthreads().values()))
            batches = _batches(tasks, w)
            if stats is not None:
                stats.update(batches=len(batches), workers=w)
            # a bounded window of batches in flight; the results are released once yielded
            window = 4 * w
            futs = {}
            order = iter(range(len(batches)))
            pending = as_completed()
            for i in itertools.islice(order, window):
                f = client.submit(fly_batch, batches[i], pure=False)
                futs[f.key] = i
                pending.add(f)
            ready: dict[int, list] = {}
            nxt = 0
            for f in pending:
                ready[futs.pop(f.key)] = f.result()
                f.release()
                for i in itertools.islice(order, 1):
                    g = client.submit(fly_batch, batches[i], pure=False)
                    futs[g.key] = i
                    pending.add(g)
                while nxt in ready:
                    yield from ready.pop(nxt)
                    nxt += 1
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    w = workers or os.cpu_count() or 1
    batches = _batches(tasks, w)
    if stats is not None:
        stats.update(batches=len(batches), workers=w)
    if w == 1:
        for b in batches:
            yield from fly_batch(b)
        return
    with ProcessPoolExecutor(max_workers=w) as ex:
        for done in ex.map(fly_batch, batches):
            yield from done


def run_study(seed: int, n: int, variants: Sequence[str] | None = None,
              workers: int | None = None, scheduler: str | None = None,
              dask_local: bool = False, duration: float = DURATION_S,
              engine: str = DEFAULT_ENGINE, stats: dict | None = None) -> list[dict]:
    """Fly the study, each scenario once per preset (``variants``; None: every preset of the
    table, ``PRESETS``) with ``engine`` (ENGINES); rows in (index, preset) order whatever the
    executor. The runs go in batches (:func:`fly_batch`, at most BATCH_SIZE runs each) to
    ``workers`` local processes (None: the cores; 1: this process) or to a Dask cluster
    (``scheduler`` address, or ``dask_local``). ``stats``, if given, is filled with
    ``engine``, ``engine_fallbacks`` (runs the compiled engine refused, flown in Python),
    ``batches`` and ``workers``. (:func:`iter_study` yields the rows as they come.)

    Raises:
        ValueError: an unknown preset or engine (before any run).
        RuntimeError: Dask asked for and not installed."""
    flat = list(iter_study(seed, n, variants, workers, scheduler, dask_local, duration,
                           engine, stats))
    if stats is not None:
        stats.update(engine=engine, engine_fallbacks=sum(fb for _, fb in flat))
    return [row for row, _ in flat]


class TableWriter:
    """runs.csv written row by row (the format of :func:`write_table`: the first row's keys
    as the header, floats as repr), flushed per batch of rows so that a study that is stopped
    keeps what it flew."""

    def __init__(self, path: FsPath) -> None:
        self._f = open(path, "w", newline="")  # noqa: SIM115 - closed by close()
        self._wr: csv.DictWriter | None = None

    def write(self, row: dict) -> None:
        if self._wr is None:
            self._wr = csv.DictWriter(self._f, fieldnames=list(row.keys()), lineterminator="\n")
            self._wr.writeheader()
        self._wr.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def write_table(rows: list[dict], path: FsPath) -> None:
    """Write the rows as CSV (floats as repr: the table reads back exactly)."""
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0].keys()), lineterminator="\n")
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


def read_table(path: FsPath) -> list[dict]:
    """The rows of a runs.csv written by write_table, with their types back (an older table's
    ``variant`` column is read as ``preset``)."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict = {}
            for k, v in r.items():
                if k == "variant":
                    k = "preset"
                if k in _STR_COLUMNS:
                    row[k] = v
                elif v in ("True", "False"):
                    row[k] = v == "True"
                elif v == "":
                    row[k] = None
                elif k in ("index", "seed"):
                    row[k] = int(v)
                else:
                    row[k] = float(v)
            out.append(row)
    return out


def _complete(rows: list[dict]) -> list[dict]:
    """Rows of an older table get their feasibility (from their draw) and an empty reason."""
    out = []
    for r in rows:
        if "feasible" not in r:
            fe = feasibility_of(r["seed"], r["index"])
            r = {**r, "feasible": fe.feasible, "trim_lo_deg": _none(fe.trim_lo_deg),
                 "trim_hi_deg": _none(fe.trim_hi_deg), "trim_max_deg": _none(fe.trim_max_deg),
                 "infeasible_why": fe.reason}
        r.setdefault("reason", "")
        r.setdefault("errors", "measured")
        r.setdefault("preset_values", "")
        out.append(r)
    return out


def _infeasible_successes(rows: list[dict], lim: float) -> str:
    """A sentence on the infeasible runs that succeeded anyway (empty if none)."""
    ok = [r for r in rows if r["success"] and not r["feasible"]]
    if not ok:
        return ""
    within = sum(r["trim_max_deg"] is not None and r["trim_max_deg"] <= lim for r in ok)
    return (f" {len(ok)} infeasible runs (all presets together) succeeded anyway: {within} of "
            f"them need at most the "
            f"{lim:.0f} deg limit (holdable, but without the margin), the other "
            f"{len(ok) - within} more than the limit somewhere on the path or at some phase "
            "of d(t), a combination their 60 s did not meet.")


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.1f} %)" if n else "-"


def _worst_factors(r: dict, k: int = 2) -> str:
    fs = sorted(((r[f"f_{c}"], c) for c in COEFFS), key=lambda x: -abs(x[0] - 1.0))[:k]
    return ", ".join(f"{c} x{f:.2f}" for f, c in fs)


def _cell(text: str) -> str:
    """Text for a Markdown table cell (its pipes escaped)."""
    return text.replace("|", "\\|")


def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def replay_command(row: dict, out: str | None = None) -> str:
    """The ``auv-campaign replay`` command that flies ``row``'s run alone (its seed, index,
    preset, and its duration when not DURATION_S), its logs into ``out`` (default
    ``replay/s{seed}_i{index}_{preset}``)."""
    d = row.get("duration_s") or DURATION_S
    out = out or f"replay/s{row['seed']}_i{row['index']}_{row['preset']}"
    dur = "" if d == DURATION_S else f" --duration {d:g}"
    return (f"auv-campaign replay --seed {row['seed']} --index {row['index']} "
            f"--preset {row['preset']}{dur} --out {out}")


def _worst_score(r: dict) -> float:
    """WORST_KEY of a row (higher is worse): max |z_e| over the last 10 s [m], +inf when the
    run is not finite."""
    v = r.get("max_abs_z_e_last10s")
    return math.inf if v is None or not r.get("finite", True) else float(v)


#: The report lists at most this many failed feasible runs one by one (the rest: runs.csv)
MAX_LISTED = 200


def replay_worst(rows: list[dict], k: int = 10, engine: str = "python") -> list[dict]:
    """Fly the ``k`` worst feasible runs (by WORST_KEY, as the report lists them) again alone
    with ``engine`` (the Python reference by default) and compare every field of their rows:
    per run its ``row``, ``replayed`` and ``differ`` (the keys whose values differ, by repr;
    [] when the replay gives the same row)."""
    out = []
    for r in worst_runs((r for r in rows if r["feasible"]), _worst_score, k):
        rr = fly_one((r["seed"], r["index"], r["preset"], r["duration_s"] or DURATION_S,
                      engine))
        differ = [key for key in rr if repr(rr[key]) != repr(r.get(key))]
        out.append({"row": r, "replayed": rr, "differ": differ})
    return out


def replay_section(replays: list[dict]) -> list[str]:
    """The report's lines on the worst runs replayed alone (:func:`replay_worst`)."""
    if not replays:
        return []
    same = sum(not x["differ"] for x in replays)
    lines = [f"The {len(replays)} worst feasible runs flown again alone by the Python engine "
             f"(`sim_plant.closed_loop.run`, the reference): {same} of {len(replays)} give the "
             f"same row, every one of its {len(replays[0]['replayed'])} fields.", "",
             "| index | preset | max \\|z_e\\| last 10 s [m], study | replay | settle [s], "
             "study | replay | fields that differ |", "|---|---|---|---|---|---|---|"]
    for x in replays:
        r, rr = x["row"], x["replayed"]
        lines.append(f"| {r['index']} | {r['preset']} | "
                     f"{_fmt(r['max_abs_z_e_last10s'], '.6f')} | "
                     f"{_fmt(rr['max_abs_z_e_last10s'], '.6f')} | {_fmt(r['settle_s'], '.2f')} | "
                     f"{_fmt(rr['settle_s'], '.2f')} | {', '.join(x['differ']) or 'none'} |")
    return lines + [""]


def tails_section(rows: list[dict], presets: Sequence[str], k_worst: int = 10) -> list[str]:
    """The report's "Tails" section (Markdown lines): per preset over the feasible scenarios,
    the quantiles of TAIL_METRICS (sim_plant.studies.tails), the failure rate with its 95 %
    Clopper-Pearson interval (feasible and all runs), the failure taxonomy (reason_kind), and
    the ``k_worst`` worst feasible runs by WORST_KEY with their replay commands."""
    feas = {v: [r for r in rows if r["preset"] == v and r["feasible"]] for v in presets}
    every = {v: [r for r in rows if r["preset"] == v] for v in presets}
    n_feas = sum(len(x) for x in feas.values())
    lines = ["## Tails", "",
             "Per preset over the feasible scenarios. Quantiles are empirical (numpy's "
             "`inverted_cdf`: the value of one run; the p-figure of n runs is the "
             "ceil(p n)-th best, so under 1,000 runs the p99.9 figure is the worst run's). "
             "`worse`: which tail is the bad one; for a `low` metric the p-figure is the "
             "value p of the runs stay at or above. A run that never settles counts as "
             "`never` (+inf), a non-finite one as +inf depth error. (The campaign flies no "
             "seabed: no min altitude, no altitude error.)", ""]
    lines += quantile_table(feas, TAIL_METRICS, QUANTILES)
    lines += ["", "Failure rate (failed runs / runs) with its two-sided 95 % Clopper-Pearson "
              "interval:", "",
              "| preset | feasible runs | failed | rate | 95 % interval | all runs | failed | "
              "rate | 95 % interval |", "|---|---|---|---|---|---|---|---|---|"]

    def _fr(rs: list[dict]) -> str:
        if not rs:
            return "0 | - | - | -"
        fr = failure_rate(sum(not r["success"] for r in rs), len(rs))
        return (f"{fr.n} | {fr.k} | {100 * fr.rate:.2f} % | "
                f"[{100 * fr.lo:.2f}, {100 * fr.hi:.2f}] %")

    for v in presets:
        lines.append(f"| {v} | {_fr(feas[v])} | {_fr(every[v])} |")
    kinds = {v: taxonomy((r["reason"] for r in feas[v] if not r["success"]), reason_kind)
             for v in presets}
    inf_kinds = taxonomy((r["reason"] for r in rows if not r["feasible"] and not r["success"]),
                         reason_kind)
    names = [k for k in (*REASON_KINDS, "other")
             if any(k in kinds[v] for v in presets) or k in inf_kinds]
    lines += ["", "Failure taxonomy (failed runs per kind of `failure_reason`):", ""]
    if not names:
        lines += ["No run failed.", ""]
    else:
        lines += ["| kind | " + " | ".join(f"{v} (feasible)" for v in presets)
                  + " | infeasible (all presets) |", "|---|" + "---|" * (len(presets) + 1)]
        for k in names:
            lines.append(f"| {_cell(k)} | " + " | ".join(str(kinds[v].get(k, 0)) for v in presets)
                         + f" | {inf_kinds.get(k, 0)} |")
        lines.append("")
    worst = worst_runs((r for v in presets for r in feas[v]), _worst_score, k_worst)
    lines += [f"The {len(worst)} worst feasible runs (of {n_feas}) by {WORST_KEY}; each "
              "replays alone (add `--engine python` for the reference engine):", "",
              "| # | index | preset | max \\|z_e\\| last 10 s [m] | settle [s] | kind | "
              "replay |", "|---|---|---|---|---|---|---|"]
    for j, r in enumerate(worst, 1):
        kind = "success" if r["success"] else reason_kind(r["reason"])
        lines.append(f"| {j} | {r['index']} | {r['preset']} | "
                     f"{_fmt(r['max_abs_z_e_last10s'], '.3f')} | {_fmt(r['settle_s'], '.1f')} | "
                     f"{_cell(kind)} | `{replay_command(r)}` |")
    lines.append("")
    return lines


def write_report(rows: list[dict], out: FsPath, seed: int, n: int,
                 check: bool = True, replays: list[dict] | None = None) -> FsPath:
    """Write ``report.md`` and the figures ``region.png``, ``settle_hist.png``, ``trim.png``
    into ``out``: per preset the raw success rate and the success among feasible scenarios,
    the infeasible ones, the failed feasible runs with their draws and reasons, and the
    tails (:func:`tails_section`: quantiles, failure rates with their Clopper-Pearson
    intervals, the failure taxonomy, the worst runs and their replay commands). ``check``:
    fly the nominal closed loop once to compare its settled fin with the computed trim."""
    rows = _complete(rows)
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    by = {v: [r for r in rows if r["preset"] == v] for v in presets}
    scen = {r["index"]: r for r in rows}  # one row per scenario for its draw and feasibility
    infeasible = [r for r in scen.values() if not r["feasible"]]
    lim = math.degrees(_base_vehicle().fin_max_rad)  # the mechanical limit of Table I
    allowed = (1.0 - FIN_MARGIN_FRAC) * lim
    errors = sorted({r["errors"] for r in rows})
    para = __doc__.split("\n\n")
    lines = [f"# Robustness campaign: {n} scenarios, seed {seed}", ""]
    for p in para[1:5]:
        lines += [p.replace("\n", " "), ""]
    lines += [f"Errors judged here: {', '.join(errors)} "
              f"({'z_e_true, v_e_true' if errors == ['true'] else 'z_e, v_e'}).", ""]
    vals = {v: by[v][0]["preset_values"] for v in presets if by[v]}
    lines += ["Preset values when flown (overrides of the table's defaults): "
              + "; ".join(f"`{v}` {vals[v] or '(not recorded)'}" for v in presets) + ".", ""]
    lines += ["| preset | runs | success (raw) | infeasible | success among feasible | "
              "infeasible yet succeeded | settle median [s] | p90 [s] | max [s] | non-finite | "
              "max w1 norm (median) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for v, rs in by.items():
        feas = [r for r in rs if r["feasible"]]
        succ = sum(r["success"] for r in rs)
        fsucc = sum(r["success"] for r in feas)
        isucc = sum(r["success"] for r in rs if not r["feasible"])
        st = np.array([r["settle_s"] for r in feas if r["success"]])
        w1 = [r["max_w1_norm"] for r in rs if r["max_w1_norm"] is not None]
        stc = (f"{np.median(st):.2f} | {np.percentile(st, 90):.2f} | {st.max():.2f}"
               if len(st) else "- | - | -")
        lines.append(f"| {v} | {len(rs)} | {_pct(succ, len(rs))} | {len(rs) - len(feas)} | "
                     f"{_pct(fsucc, len(feas))} | {isucc} | {stc} | "
                     f"{sum(not r['finite'] for r in rs)} | "
                     f"{np.median(w1) if w1 else float('nan'):.3g} |")
    lines += ["", "Settle times are over the feasible successes.", ""]
    # --- feasibility --------------------------------------------------------------------
    tmax = np.array([r["trim_max_deg"] for r in scen.values() if r["trim_max_deg"] is not None])
    lo = [r["trim_lo_deg"] for r in scen.values() if r["trim_lo_deg"] is not None]
    hi = [r["trim_hi_deg"] for r in scen.values() if r["trim_hi_deg"] is not None]
    lines += ["## Feasibility", "",
              "The trim fin of each drawn vehicle along a whole period of path (40), worst case "
              "over d(t) in [0.9, 1.1] (`sim_plant/studies/feasibility.py`: the heave equation of (3) "
              "along the path gives the angle of attack, the pitch equation the fin, the lag "
              f"the command). Feasible: max |trim| <= {allowed:.0f} deg, the {lim:.0f} deg "
              f"limit less {100 * FIN_MARGIN_FRAC:.0f} % kept for the law's transients "
              "(`FIN_MARGIN_FRAC`), and the trim's fin rate within the drawn slew (never "
              "binding: it needs under 1 deg/s). No initial state of the draw is infeasible by "
              "itself: z0 >= 1 m (none above the water), |theta0| <= 1.2 rad, and the farthest "
              "start (30 m off the path) is 24 s away at the surge speed.", "",
              f"{len(infeasible)} of {len(scen)} scenarios are infeasible "
              f"({100 * len(infeasible) / max(1, len(scen)):.1f} %)."
              + _infeasible_successes(rows, lim)
              + (f" Over the draw the trim spans {min(lo):+.1f} to {max(hi):+.1f} deg; max "
                 f"|trim| per scenario: median {np.median(tmax):.1f}, p90 "
                 f"{np.percentile(tmax, 90):.1f}, max {tmax.max():.1f} deg." if len(tmax)
                 else "")]
    lines += ["", "| disturbance scale | scenarios | infeasible | median of max abs trim [deg] |",
              "|---|---|---|---|"]
    for a, b in ((0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.0)):
        sc = [r for r in scen.values() if a <= r["disturbance"] < b + (b == 2.0)]
        tm = [r["trim_max_deg"] for r in sc if r["trim_max_deg"] is not None]
        lines.append(f"| [{a:.1f}, {b:.1f}) | {len(sc)} | {sum(not r['feasible'] for r in sc)} | "
                     f"{np.median(tm) if tm else float('nan'):.1f} |")
    lines.append("")
    if check:
        first = presets[0] if presets else "paper"
        ck = check_against_closed_loop(params=variant_values(first))
        lines += [f"Check of the trim against the closed loop (nominal vehicle, (39) x1, Case I "
                  f"start, exact sensors, preset `{first}`, 200 s, from 40 s on): the fin the "
                  f"saturated law holds (1 s mean; it chatters between {ck['raw_fin_lo_deg']:.1f}"
                  f" and {ck['raw_fin_hi_deg']:.1f} deg) spans {ck['fin_lo_deg']:.1f} to "
                  f"{ck['fin_hi_deg']:.1f} deg, the trim {ck['trim_lo_deg']:.1f} to "
                  f"{ck['trim_hi_deg']:.1f} deg; along the run they differ by "
                  f"{ck['mean_err_deg']:+.2f} deg on average, {ck['rms_err_deg']:.2f} deg rms, "
                  f"{ck['max_err_deg']:.2f} deg at most.", ""]
    # --- failures among the feasible ------------------------------------------------------
    ffails = [r for r in rows if r["feasible"] and not r["success"]]
    lines += ["## Failures among the feasible scenarios", ""]
    if not ffails:
        lines += ["None.", ""]
    else:
        counts: dict[str, int] = {}
        for r in ffails:
            key = reason_kind(r["reason"])
            counts[key] = counts.get(key, 0) + 1
        lines += [f"{len(ffails)} runs: " + ", ".join(f"{k} {c}" for k, c in
                                                      sorted(counts.items(), key=lambda x: -x[1]))
                  + ".", "",
                  "| index | preset | x0 [m] | z0 - 20 [m] | theta0 [rad] | dist | worst factors |"
                  " noise | lag [s] | slew [deg/s] | trim [deg] | reason |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        listed = sorted(ffails, key=lambda r: (r["index"], r["preset"]))[:MAX_LISTED]
        for r in listed:
            lines.append(
                f"| {r['index']} | {r['preset']} | {r['x0']:.1f} | {r['z0'] - 20:+.1f} | "
                f"{r['theta0']:+.2f} | {r['disturbance']:.2f} | {_worst_factors(r)} | "
                f"{r['noise']:.2f} | {r['lag_s']:.3f} | {r['rate_dps']:.0f} | "
                f"{_fmt(r['trim_lo_deg'], '+.1f')}..{_fmt(r['trim_hi_deg'], '+.1f')} | "
                f"{_cell(r['reason'])} |")
        if len(ffails) > len(listed):
            lines += ["", f"The first {len(listed)} of {len(ffails)} by index; every run is in "
                      "`runs.csv` (`success` False, `feasible` True)."]
        lines.append("")
    # --- where and why, among the feasible ------------------------------------------------
    feas_by = {v: [r for r in rs if r["feasible"]] for v, rs in by.items()}
    lines += ["## Where it stops converging (feasible scenarios)", "",
              "Success by initial offset from the path (z0 - 20 m):", "",
              "| offset [m] | " + " | ".join(presets) + " |", "|---|" + "---|" * len(presets)]
    edges = np.arange(-20, 31, 5)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        cells = []
        for v in presets:
            rs = [r for r in feas_by[v] if a <= r["z0"] - 20 < b]
            cells.append(f"{sum(r['success'] for r in rs)}/{len(rs)}" if rs else "-")
        lines.append(f"| [{a}, {b}) | " + " | ".join(cells) + " |")
    lines += ["", "Success by quartile of each drawn factor, feasible scenarios ("
              + " / ".join(presets) + "):", "", "| factor | Q1 | Q2 | Q3 | Q4 |",
              "|---|---|---|---|---|"]
    ref = feas_by[presets[0]] if presets else []
    for k in ["disturbance", "noise", "lag_s", "rate_dps", "theta0", "x0"] + [
            f"f_{c}" for c in COEFFS]:
        vals_k = np.array([r[k] for r in ref], dtype=float)
        if len(vals_k) < 4:
            continue
        qs = np.quantile(vals_k, [0, 0.25, 0.5, 0.75, 1])
        cells = []
        for i in range(4):
            a, b = qs[i], qs[i + 1]
            parts = []
            for v in presets:
                rs = [r for r in feas_by[v] if a <= r[k] <= b]
                parts.append(f"{100 * sum(r['success'] for r in rs) / max(1, len(rs)):.0f} %")
            cells.append(f"[{a:.3g}, {b:.3g}]: {' / '.join(parts)}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += [""] + tails_section(rows, presets) + replay_section(replays or [])
    lines += [f"Replay any run: `auv-campaign replay --seed {seed} --index I --preset P "
              "--out DIR` (`--engine compiled|python`).", "",
              "Figures: `region.png`, `settle_hist.png`, `trim.png`; table: `runs.csv`.", ""]
    plots.campaign_figures(by, out, allowed, lim)
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p


def _presets_arg(text: str) -> tuple[str, ...]:
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    if not names:
        raise argparse.ArgumentTypeError("give at least one preset")
    for v in names:
        if v not in variant_names():
            raise argparse.ArgumentTypeError(
                f"unknown preset {v!r}; choose from {', '.join(variant_names())}")
    return names


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``auv-campaign`` (run, region, report, replay)."""
    ap = argparse.ArgumentParser(prog="auv-campaign", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a study and write runs.csv, report.md and plots")
    r.add_argument("--n", type=int, default=1000, help="scenarios (each flown once per preset)")
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--out", required=True)
    r.add_argument("--presets", type=_presets_arg, default=None,
                   help=f"comma-separated, of {', '.join(variant_names())} (default: "
                        f"{','.join(PRESETS)})")
    r.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT")
    r.add_argument("--dask-local", action="store_true", help="start a local Dask cluster")
    r.add_argument("--duration", type=float, default=DURATION_S)
    r.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE,
                   help="compiled: the closed loop in C (default); python: the reference")
    r.add_argument("--replay-worst", type=int, default=10, metavar="K",
                   help="replay the K worst feasible runs alone in the Python engine and compare "
                        "their rows (default 10; 0: none)")
    rg = sub.add_parser("region", help="grid of initial states on the nominal vehicle")
    rg.add_argument("--out", required=True)
    rg.add_argument("--nz", type=int, default=15)
    rg.add_argument("--nt", type=int, default=9)
    rg.add_argument("--workers", type=int, default=None)
    rp = sub.add_parser("report", help="rebuild report.md and the plots from DIR/runs.csv")
    rp.add_argument("--out", required=True)
    rp.add_argument("--replay-worst", type=int, default=0, metavar="K",
                    help="also replay the K worst feasible runs alone in the Python engine "
                         "(default 0)")
    q = sub.add_parser("replay", help="fly one scenario of a study alone and write its logs")
    q.add_argument("--seed", type=int, required=True)
    q.add_argument("--index", type=int, required=True)
    q.add_argument("--preset", "--variant", dest="preset", choices=variant_names(),
                   default="paper")
    q.add_argument("--duration", type=float, default=DURATION_S)
    q.add_argument("--engine", choices=ENGINES, default=DEFAULT_ENGINE,
                   help="compiled (default) or python")
    q.add_argument("--out", required=True)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``auv-campaign run | region | report | replay``; exit status 2 on bad input. ``run``
    writes runs.csv, report.md (its last line: wall time, runs/s, the engine and its
    fallbacks), summary.json (the same figures) and the figures into ``--out``."""
    a = build_parser().parse_args(argv)
    try:
        if a.cmd == "region":
            if a.nz < 2 or a.nt < 2:
                raise ValueError("--nz and --nt must be >= 2")
            out = FsPath(a.out)
            out.mkdir(parents=True, exist_ok=True)
            rows = region_study(a.nz, a.nt, a.workers)
            write_table(rows, out / "region_grid.csv")
            print(write_region(rows, out, a.nz, a.nt).read_text())
            return 0
        if a.cmd == "report":
            out = FsPath(a.out)
            rows = read_table(out / "runs.csv")
            seed = rows[0]["seed"] if rows else 0
            n = len({r["index"] for r in rows})
            old = (out / "report.md").read_text() if (out / "report.md").exists() else ""
            if a.replay_worst < 0:
                raise ValueError("--replay-worst must be >= 0")
            replays = replay_worst(rows, a.replay_worst) if a.replay_worst else []
            rep = write_report(rows, out, seed, n, replays=replays)
            wall = [ln for ln in old.splitlines() if ln.startswith("Wall time")]
            if wall:
                with open(rep, "a") as f:
                    f.write(wall[-1] + "\n")
            print(rep.read_text())
            return 0
        if a.cmd == "replay":
            if a.index < 0 or a.seed < 0:
                raise ValueError("--seed and --index must be non-negative")
            d = draw(a.seed, a.index)
            sc = scenario_of(d, a.preset, a.duration)
            res, by = fly(sc, a.engine)
            write_outputs(res, a.out)
            row = _row_of(d, sc, res, a.preset, a.duration)
            (FsPath(a.out) / "campaign_row.json").write_text(json.dumps(row, indent=2) + "\n")
            print(json.dumps(row))
            print(f"auv-campaign: flown by the {by} engine", file=sys.stderr)
            return 0
        if a.n < 1 or a.seed < 0 or a.replay_worst < 0:
            raise ValueError("--n must be >= 1, --seed >= 0 and --replay-worst >= 0")
        out = FsPath(a.out)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        stats: dict = {}
        rows = []
        fallbacks = 0
        same: dict[str, str] = {}  # one string per preset's values: 100,000 rows share them
        writer = TableWriter(out / "runs.csv")
        try:
            it = iter_study(a.seed, a.n, a.presets, workers=a.workers,
                            scheduler=a.scheduler, dask_local=a.dask_local,
                            duration=a.duration, engine=a.engine, stats=stats)
            prog = Progress(a.n * len(a.presets or PRESETS), "runs", "auv-campaign")
            for row, fb in it:
                writer.write(row)
                row["preset_values"] = same.setdefault(row["preset_values"],
                                                       row["preset_values"])
                rows.append(row)
                fallbacks += fb
                prog.update(1)
        finally:
            writer.close()
        wall = time.perf_counter() - t0
        stats.update(engine=a.engine, engine_fallbacks=fallbacks)
        stats.update(runs=len(rows), scenarios=a.n, wall_s=wall, runs_per_s=len(rows) / wall,
                     scenarios_per_s=a.n / wall)
        # our own children: the local processes, or a local Dask cluster's workers and their
        # nannies; an outside scheduler's workers are not counted
        kids = (0 if a.scheduler else 2 * stats["workers"] if a.dask_local else stats["workers"])
        stats.update(peak_rss(kids))
        replays = (replay_worst(rows, a.replay_worst) if a.replay_worst > 0 else [])
        stats["worst_replayed"] = len(replays)
        stats["worst_replayed_same"] = sum(not x["differ"] for x in replays)
        (out / "summary.json").write_text(json.dumps(stats, indent=2) + "\n")
        rep = write_report(rows, out, a.seed, a.n, replays=replays)
        with open(rep, "a") as f:
            f.write(f"Wall time {wall:.0f} s for {len(rows)} runs "
                    f"({len(rows) / wall:.2f} runs/s, {a.n / wall:.2f} scenarios/s), "
                    f"{stats['engine']} engine, {stats['engine_fallbacks']} engine fallbacks, "
                    f"{stats['batches']} batches on {stats['workers']} workers; peak memory "
                    f"{stats['peak_rss_parent_mib']:.0f} MiB in the main process, "
                    f"{stats['peak_rss_worker_mib']:.0f} MiB in the largest worker, at most "
                    f"{stats['peak_rss_bound_mib']:.0f} MiB at once.\n")
        print(rep.read_text())
        return 0
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"auv-campaign: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
