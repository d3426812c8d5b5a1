#!/usr/bin/env python3
"""The surfacing study: every failsafe trigger x the campaign's initial-state range x
disturbance 0-2x, judged on z(t) and theta(t) (sim_plant/studies/surfacing.py states the injections,
the verdict and the stated times).

    python tools/surfacing_study.py                         # 8 corners + 16 draws per trigger
    python tools/surfacing_study.py --random 40 --jobs 2 --out docs/surfacing
    python tools/surfacing_study.py --triggers DEPTH,PITCH --random 4 --out /tmp/s

Writes OUT/runs.csv (one row per case), OUT/report.md (the verdicts per trigger) and
OUT/z_theta_<TRIGGER>.png (z(t) and theta(t) of every case, time from the trigger's action).
Prints one line per trigger and exits 1 if any judged case failed.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

from sim_plant.studies.surfacing import (  # noqa: E402
    FIN_IMMOBILE,
    TRIGGERS,
    Case,
    Outcome,
    cases,
    fly,
    surface_time_bound,
)

FIELDS = ("trigger", "x0", "z0", "theta0", "disturbance", "t_fire_set", "t_first_event",
          "action", "t_action", "z_action", "t_surfaced", "surface_time_s", "stated_time_s",
          "max_abs_theta_deg", "z_max_after_m", "z_end_m", "theta_end_deg", "verdict")


def _fly(c: Case) -> Outcome:
    o = fly(c, keep=True)
    step = 20  # keep 10 Hz for the plots
    o.t, o.z, o.theta = o.t[::step], o.z[::step], o.theta[::step]
    return o


def _row(o: Outcome) -> dict:
    c = o.case
    st = (o.t_surfaced - o.t_action) if (o.t_surfaced is not None
                                         and o.t_action is not None) else None
    return {"trigger": c.trigger, "x0": f"{c.x0:.2f}", "z0": f"{c.z0:.2f}",
            "theta0": f"{c.theta0:.3f}", "disturbance": f"{c.disturbance:.3f}",
            "t_fire_set": f"{c.t_fire:.2f}", "t_first_event": o.t_fire, "action": o.action,
            "t_action": o.t_action, "z_action": f"{o.z_action:.2f}",
            "t_surfaced": o.t_surfaced, "surface_time_s": None if st is None else f"{st:.1f}",
            "stated_time_s": f"{surface_time_bound(o.z_action):.0f}" if o.action == "SURFACE"
            else "", "max_abs_theta_deg": f"{o.max_abs_theta_deg:.1f}",
            "z_max_after_m": f"{o.z_max_after_m:.2f}", "z_end_m": f"{o.z_end_m:.2f}",
            "theta_end_deg": f"{o.theta_end_deg:.1f}", "verdict": o.verdict}


def _plot(trig: str, outs: list[Outcome], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for o in outs:
        t0 = o.t_action if o.t_action is not None else 0.0
        col = "tab:red" if not o.ok else ("tab:gray" if o.verdict.startswith("not") else
                                          "tab:blue")
        a1.plot(o.t - t0, o.z, color=col, lw=0.7, alpha=0.7)
        a2.plot(o.t - t0, np.degrees(o.theta), color=col, lw=0.7, alpha=0.7)
    a1.invert_yaxis()
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set(ylabel="z [m] (down)", title=f"{trig}: {len(outs)} cases (blue ok, gray not judged,"
           " red fail); t from the action's start")
    for y in (-90, 90):
        a2.axhline(y, color="r", lw=0.5, ls="--")
    a2.set(xlabel="t - t_action [s]", ylabel="theta [deg]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--random", type=int, default=16, help="random draws per trigger")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--triggers", default=",".join(TRIGGERS))
    ap.add_argument("--duration", type=float, default=340.0, help="each run [s, simulated]")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs" / "surfacing"))
    ap.add_argument("--no-plots", action="store_true")
    a = ap.parse_args(argv)
    trigs = tuple(t.strip().upper() for t in a.triggers.split(",") if t.strip())
    bad = [t for t in trigs if t not in TRIGGERS]
    if bad or a.random < 0 or a.jobs < 1 or not 10.0 <= a.duration <= 3600.0:
        ap.error(f"bad arguments (unknown triggers {bad}; --random >= 0, --jobs >= 1, "
                 "--duration in [10, 3600])")
    out = Path(a.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        ap.error(f"--out {out}: {e.strerror}")
    todo = list(cases(a.random, a.seed, trigs, a.duration))
    t0 = time.monotonic()
    with mp.get_context("fork").Pool(a.jobs) as pool:
        outs = pool.map(_fly, todo, chunksize=1)
    wall = time.monotonic() - t0
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for o in outs:
            w.writerow(_row(o))
    lines = ["# Surfacing study", "",
             f"`python tools/surfacing_study.py --random {a.random} --seed {a.seed} "
             f"--duration {a.duration:g}`: {len(outs)} runs, {wall:.0f} s wall with "
             f"{a.jobs} jobs. Injections, verdict and stated times: `sim_plant/studies/surfacing.py`; "
             "the actions: `docs/failsafes.md`. Per trigger: the 8 corners of the range "
             "(z0 1/50 m, theta0 -1.2/+1.2 rad, disturbance 0/2x, fired at 4 s) and "
             f"{a.random} draws (x0 in [-30, 30] m, z0 in [1, 50] m, theta0 in [-1.2, 1.2] rad, "
             "disturbance in [0, 2], fired at 0.5-40 s).", "",
             "| trigger | cases | ok | not judged | failed | max abs(theta) [deg] | "
             "slowest surfacing / stated [s] | final action(s) |",
             "|---|---|---|---|---|---|---|---|"]
    n_fail = 0
    for trig in trigs:
        os_ = [o for o in outs if o.case.trigger == trig]
        ok = sum(o.ok and not o.verdict.startswith("not") for o in os_)
        nj = sum(o.verdict.startswith("not") for o in os_)
        fail = [o for o in os_ if not o.ok]
        n_fail += len(fail)
        ratios = [((o.t_surfaced - o.t_action), surface_time_bound(o.z_action)) for o in os_
                  if o.action == "SURFACE" and o.t_surfaced is not None and o.ok
                  and not o.verdict.startswith("not")]
        worst = max(ratios, key=lambda r: r[0] / r[1]) if ratios else None
        acts = sorted({o.action for o in os_})
        lines.append(f"| {trig} | {len(os_)} | {ok} | {nj} | {len(fail)} | "
                     f"{max(o.max_abs_theta_deg for o in os_):.0f} | "
                     f"{'-' if worst is None else f'{worst[0]:.0f} / {worst[1]:.0f}'} | "
                     f"{', '.join(acts)} |")
        print(f"{trig:15s} {len(os_):3d} cases: {ok} ok, {nj} not judged, {len(fail)} failed"
              + (f"  e.g. {fail[0].verdict}" if fail else ""))
        if not a.no_plots:
            _plot(trig, os_, out / f"z_theta_{trig}.png")
    lines += ["", "Not judged: " + ", ".join(sorted(FIN_IMMOBILE)) + " (the fin cannot move) "
              "and navigation lost before the trim is learnt (SENSOR before 15 s): see "
              "docs/failsafes.md, 'Not covered'.", ""]
    if n_fail:
        lines += ["## Failed cases", ""] + [f"- {o.case}: {o.verdict}" for o in outs
                                            if not o.ok]
    if not a.no_plots:
        lines += ["", *[f"![{t}](z_theta_{t}.png)" for t in trigs]]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print(f"{len(outs)} runs in {wall:.0f} s; {n_fail} failed; report: {out / 'report.md'}")
    return 1 if n_fail else 0


if __name__ == "__main__":
    sys.exit(main())
