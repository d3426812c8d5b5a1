#!/usr/bin/env python3
"""Campaign throughput: scenarios per second on one core, on two (the scaling), and through a
local Dask cluster, on the same scenarios (60 s runs, paper variant)."""

from __future__ import annotations

import argparse
import os
import time

from sim_plant.studies.campaign import run_study


def rate(n: int, **kw) -> float:
    t0 = time.perf_counter()
    run_study(11, n, variants=("paper",), **kw)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=12)
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    one = rate(a.n, workers=1)
    two = rate(a.n, workers=min(2, cores))
    print(f"campaign, {a.n} scenarios of 60 s at 200 Hz:")
    print(f"  1 process : {one:.2f} scenarios/s")
    print(f"  {min(2, cores)} processes: {two:.2f} scenarios/s (scaling {two / one:.2f}x)")
    try:
        t0 = time.perf_counter()
        dk = rate(a.n, workers=min(2, cores), dask_local=True)
        print(f"  local Dask cluster ({min(2, cores)} workers, start-up included): {dk:.2f} "
              f"scenarios/s ({time.perf_counter() - t0:.1f} s)")
    except RuntimeError as exc:
        print(f"  Dask: skipped ({exc})")


if __name__ == "__main__":
    main()
