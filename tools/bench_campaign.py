#!/usr/bin/env python3
"""Campaign throughput, from one sitting: scenarios per second of the compiled engine
(sim_plant.compiled.loop.run_compiled: the whole closed loop in C) and of the Python engine
(sim_plant.closed_loop.run, as the campaign flies it: the Python core; and with the C core's
step), on one process and on two, on the campaign's scenarios (auv-campaign's draws: 60 s at
200 Hz, the field preset, sensor noise on). With ``--campaign`` also the campaign itself
(sim_plant.studies.campaign.run_study: 1 and 2 processes and a local Dask cluster).

Each figure is the median of ``--repeats`` batches (the machine is shared: figures move between
runs). The two-process figures run batches of scenarios on a warm pool (its start-up, the
imports and the library loads, excluded; said in the line)."""

from __future__ import annotations

import argparse
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

SEED = 11


def _specs(start: int, n: int):
    from sim_plant.studies.campaign import draw, scenario_of

    return [scenario_of(draw(SEED, i), "field") for i in range(start, start + n)]


def _fly(engine: str, start: int, n: int) -> int:
    """Fly scenarios start .. start + n - 1 with ``engine`` ("compiled", "python",
    "python+c"); returns n."""
    from sim_plant.closed_loop import run

    specs = _specs(start, n)
    if engine == "compiled":
        from sim_plant.compiled.loop import run_compiled

        for sc in specs:
            run_compiled(sc)
    elif engine == "python+c":
        from autopilot.ccore import make_c_step

        for sc in specs:
            run(replace(sc, step_fn=make_c_step))
    else:
        for sc in specs:
            run(sc)
    return n


def _warm(engine: str) -> int:
    return _fly(engine, 10_000, 1)


def _ready(_: int) -> int:
    """A task that holds its worker a moment, so that every worker of the pool starts (and runs
    its initializer, the warm-up) before the timing."""
    time.sleep(0.5)
    return os.getpid()


def rate_one(engine: str, n: int, repeats: int) -> float:
    """Median scenarios/s of ``repeats`` batches of n scenarios in this process."""
    _warm(engine)
    rates = []
    for r in range(repeats):
        t0 = time.perf_counter()
        _fly(engine, r * n, n)
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def rate_pool(engine: str, n: int, repeats: int, workers: int) -> float:
    """Median scenarios/s of ``repeats`` batches of n scenarios on a warm pool of ``workers``
    processes (each gets n / workers scenarios in one task)."""
    with ProcessPoolExecutor(workers, initializer=_warm, initargs=(engine,)) as pool:
        pids = set(pool.map(_ready, range(workers)))
        if len(pids) != workers:
            raise RuntimeError(f"the pool started {len(pids)} of {workers} workers")
        rates = []
        per = max(1, n // workers)
        for r in range(repeats):
            t0 = time.perf_counter()
            done = sum(pool.map(_fly, [engine] * workers,
                                [r * n + w * per for w in range(workers)], [per] * workers))
            rates.append(done / (time.perf_counter() - t0))
    return statistics.median(rates)


def campaign_rates(n: int, n_python: int) -> None:
    """The campaign itself (run_study, paper variant), with each engine, same sitting: n
    scenarios with the compiled engine, n_python with the Python one."""
    from sim_plant.studies.campaign import ENGINES, run_study

    def rate(engine: str, **kw) -> float:
        m = n if engine == "compiled" else n_python
        t0 = time.perf_counter()
        run_study(SEED, m, variants=("paper",), engine=engine, **kw)
        return m / (time.perf_counter() - t0)

    cores = min(2, os.cpu_count() or 1)
    for engine in ENGINES:
        one = rate(engine, workers=1)
        two = rate(engine, workers=cores)
        m = n if engine == "compiled" else n_python
        print(f"campaign (run_study, {engine} engine), {m} scenarios of 60 s at 200 Hz:")
        print(f"  1 process : {one:.2f} scenarios/s")
        print(f"  {cores} processes: {two:.2f} scenarios/s (scaling {two / one:.2f}x)")
    try:
        t0 = time.perf_counter()
        dk = rate("compiled", workers=cores, dask_local=True)
        print(f"  compiled engine, local Dask cluster ({cores} workers, start-up included): {dk:.2f} "
              f"scenarios/s ({time.perf_counter() - t0:.1f} s)")
    except RuntimeError as exc:
        print(f"  Dask: skipped ({exc})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=240,
                    help="compiled scenarios per batch (split over the processes: a batch of "
                         "60 is too short for the two-process figure, 0.3 s a worker)")
    ap.add_argument("--n-python", type=int, default=4, help="Python scenarios per batch")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-pool", action="store_true", help="skip the two-process figures")
    ap.add_argument("--campaign", action="store_true",
                    help="also the campaign itself (run_study, 1 and 2 processes, Dask)")
    a = ap.parse_args()
    print(f"engines, the campaign's scenarios (seed {SEED}): 60 s at 200 Hz, field preset, "
          f"sensor noise on; median of {a.repeats} batches")
    c1 = rate_one("compiled", a.n, a.repeats)
    p1 = rate_one("python", a.n_python, a.repeats)
    pc1 = rate_one("python+c", a.n_python, a.repeats)
    print(f"compiled engine, 1 process: {c1:.1f} scenarios/s")
    print(f"python engine, 1 process: {p1:.2f} scenarios/s")
    print(f"python engine with the C core's step, 1 process: {pc1:.2f} scenarios/s")
    print(f"compiled / python: {c1 / p1:.0f}x")
    workers = min(2, os.cpu_count() or 1)
    if not a.no_pool and workers > 1:
        c2 = rate_pool("compiled", a.n, a.repeats, workers)
        p2 = rate_pool("python", a.n_python, a.repeats, workers)
        print(f"compiled engine, {workers} processes: {c2:.1f} scenarios/s (scaling "
              f"{c2 / c1:.2f}x; warm pool, start-up excluded)")
        print(f"python engine, {workers} processes: {p2:.2f} scenarios/s (scaling "
              f"{p2 / p1:.2f}x; warm pool, start-up excluded)")
    if a.campaign:
        campaign_rates(400, 12)


if __name__ == "__main__":
    main()
