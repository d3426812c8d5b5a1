#!/usr/bin/env python3
"""The fin command of each preset, measured on the vehicle (issue 11; docs/fin-command.md).

For the presets of the parameter table (paper, field) it flies, in process:

* the four Case II states on the nominal vehicle, with the plant's fin lag and with a 60 deg/s
  CAN servo: settle time on the true state (band held 5 s), largest |z_e| over the last 10 s;
* Case I through the CAN servo with typical navigation noise (band-limited, seeds 0-2, and
  white, seed 0): after the approach (the noise-free settle time), command reversals > 5 deg per
  second, command and fin travel, peak fin rate;
* the settle times against the minimum-time bound (docs/min_time/bound.json).

and prints the tables as markdown. About 2 minutes on one core.

    python tools/fin_command_study.py [--presets paper,field]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from autopilot.params import PRESETS, preset_values  # noqa: E402
from autopilot.record import LOG_COLUMNS, fin_metrics  # noqa: E402
from sim_plant.closed_loop import RunSpec, run  # noqa: E402
from sim_plant.models.sensors import SensorModel  # noqa: E402
from sim_plant.processes.servo_node import ServoConfig  # noqa: E402
from sim_plant.studies.min_time import load_bounds  # noqa: E402
from sim_plant.studies.paper import CASE_II_STATES  # noqa: E402

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
CASE_I = (-4.0, 15.0, 0.0)


def _f(v: float | None, nd: int = 2) -> str:
    return "never" if v is None else f"{v:.{nd}f}"


def study(presets: list[str]) -> str:
    out: list[str] = []
    try:
        bounds = {k: v["T_min_s"] for k, v in load_bounds().items()}
    except OSError:
        bounds = {}
    out += ["| preset | fin | state 1 | state 2 | state 3 | state 4 | max \\|z_e\\| last 10 s [mm] |",
            "|---|---|---|---|---|---|---|"]
    settle: dict[str, list] = {}
    for name in presets:
        p = preset_values(name)
        for label, servo in (("plant lag 0.1 s", None),
                             ("CAN servo 60 deg/s", ServoConfig(rate_limit_dps=60.0))):
            rs = [run(RunSpec(initial=s, params=p, servo=servo)) for s in CASE_II_STATES]
            st = [r.summary["settle_time_s"] for r in rs]
            if servo is None:
                settle[name] = st
            zl = max(float(np.nanmax(np.abs(r.data[-2000:, C["z_e_true"]]))) for r in rs)
            out.append(f"| {name} | {label} | " + " | ".join(_f(s) for s in st)
                       + f" | {1000 * zl:.1f} |")
    if bounds:
        out.append("| bound | (docs/min_time) | " + " | ".join(
            _f(bounds.get(i)) for i in range(1, 5)) + " | |")
        for name in presets:
            out.append(f"| {name} / bound | | " + " | ".join(
                "-" if s is None else f"{s / bounds[i]:.2f}"
                for i, s in enumerate(settle[name], 1)) + " | |")
    out += ["", "| preset | noise | reversals/s | command travel [deg/s] | fin travel [deg/s] | "
            "peak fin rate [deg/s] | max \\|z_e\\| true [m] |", "|---|---|---|---|---|---|---|"]
    for name in presets:
        p = preset_values(name)
        t0 = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig())).summary["settle_time_s"]
        t0 = 30.0 if t0 is None else t0
        for kind, seed in (("gauss-markov", 0), ("gauss-markov", 1), ("gauss-markov", 2),
                           ("white", 0)):
            r = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig(),
                            sensors=SensorModel(noise_scale=1.0, seed=seed, kind=kind)))
            d = r.data
            f = fin_metrics(d[:, C["t"]], d[:, C["delta_c"]], d[:, C["delta"]],
                            d[1, 0] - d[0, 0], t0, 30.0)
            late = d[:, C["t"]] >= t0
            zt = float(np.nanmax(np.abs(d[late, C["z_e_true"]])))
            out.append(f"| {name} | {kind} seed {seed} (after {t0:.2f} s) | "
                       f"{f['cmd_reversals_per_s']:.2f} | {f['cmd_travel_deg_s']:.1f} | "
                       f"{f['fin_travel_deg_s']:.2f} | {f['peak_fin_rate_deg_s']:.1f} | "
                       f"{zt:.3f} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default=",".join(PRESETS))
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.presets.split(",") if n.strip()]
    bad = [n for n in names if n not in PRESETS]
    if bad:
        print(f"fin_command_study: unknown preset {bad[0]!r}; choose from {', '.join(PRESETS)}",
              file=sys.stderr)
        return 2
    print(study(names), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
