"""``auv-bench``: speed of the Python core and of the in-process simulator.

Prints microseconds per control step of each controller (median of repeats, the core alone,
replaying the measurements of a Case I run), and the in-process simulator's real-time factor
(simulated seconds over wall seconds, plant included) at 100 Hz. Goals (issue 2): saturated
step under 20 us, simulator over 300x real time at 100 Hz.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence

from autopilot import Params, core

from ..closed_loop import RunSpec, run


def _measurements(n: int) -> list[core.Measurement]:
    res = run(RunSpec(controller="saturated", duration_s=n / 200.0))
    c = res.columns
    idx = [c.index(k) for k in ("t", "x", "z", "theta", "u", "w", "q")]
    return [core.Measurement(*(float(r[i]) for i in idx)) for r in res.data]


def step_us(ctrl: str, meas: list[core.Measurement], repeats: int) -> list[float]:
    """Per-step time [us] of the core alone, one figure per repeat."""
    cfg = core.make_config(Params({"CTRL_TYPE": core.controller_id(ctrl)}))
    out = []
    for _ in range(repeats):
        st = core.initial_state(cfg)
        step = core.step
        t0 = time.perf_counter()
        for m in meas:
            st, _ = step(cfg, st, m)
        out.append((time.perf_counter() - t0) / len(meas) * 1e6)
    return out


def rtf(rate_hz: float, duration_s: float, repeats: int) -> list[float]:
    """Real-time factors of the in-process closed loop (core + RK4 plant + logging)."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(RunSpec(controller="saturated", duration_s=duration_s,
                     params={"CTRL_RATE_HZ": rate_hz}))
        out.append(duration_s / (time.perf_counter() - t0))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="auv-bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args(argv)
    meas = _measurements(a.steps)
    print(f"core step, Python, {len(meas)} steps x {a.repeats} repeats (median, min):")
    for ctrl in core.CONTROLLERS:
        v = step_us(ctrl, meas, a.repeats)
        goal = "  (goal < 20 us)" if ctrl == "saturated" else ""
        print(f"  {ctrl:13s} {statistics.median(v):7.2f} us  min {min(v):7.2f} us{goal}")
    r = rtf(100.0, 60.0, max(3, a.repeats // 2))
    print(
        f"in-process simulator at 100 Hz, 60 s Case I saturated: real-time factor median "
        f"{statistics.median(r):.0f}x (min {min(r):.0f}x, max {max(r):.0f}x; goal > 300x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
