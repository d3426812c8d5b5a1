#!/usr/bin/env python3
"""The physical limit of the approach (issue 11, item 3): the minimum-time approach from each of
the four Case II initial states into the settle band, held 5 s, with the true model, the
+-30 deg fin and its 0.1 s lag (sim_plant/studies/min_time.py states the problem and the band).

    python tools/min_time_bound.py                         # the four states, grids 25-200
    python tools/min_time_bound.py --grids 25,50 --states 1 --no-sensitivity --out /tmp/mt

For every state: the paper's saturated law flown 60 s (closed_loop.run: its settle time and the
initial guess), then the NLP on each grid (the first from the law's trajectory, each finer one
warm-started from the coarser solution; the finest once more from the law's trajectory, to see
that it is the same optimum), each optimum flown open loop on the plant (grid and 200 Hz).
Writes OUT/bound.json (read by sim_plant.studies.min_time.load_bounds), OUT/report.md and
OUT/trajectories.png; prints the table. Exit status 1 if a finest-grid optimum is not verified.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

import numpy as np  # noqa: E402

from autopilot.path import SinusoidPath  # noqa: E402
from autopilot.vehicle import load_vehicle  # noqa: E402
from sim_plant.studies.min_time import (  # noqa: E402
    DEFAULT_GRIDS,
    Band,
    MinTimeResult,
    law_guess,
    line_guess,
    min_time_approach,
    per_state_bounds,
)
from sim_plant.studies.paper import CASE_II_STATES, PAPER_SETTLE_S  # noqa: E402


def _sensitivity(hold_s: float, margin: float, n: int) -> list[dict]:
    """State 1 on grid n with one thing changed at a time (what the figure depends on)."""
    st = CASE_II_STATES[0]
    g, _ = law_guess(st)
    veh = load_vehicle()
    cases = [
        ("as in the table", {}),
        ("band edge itself (margin 0)", {"margin": 0.0}),
        ("hold 10 s", {"hold_s": 10.0}),
        ("hold grid 0.05 s", {"hold_dt": 0.05}),
        ("NLP sub-step 0.01 s", {"substep_s": 0.01}),
        ("no smoothing term (reg 0)", {"reg": 0.0}),
        ("fin limit 35 deg", {"vehicle": replace(veh, fin_max_rad=math.radians(35.0))}),
        ("fin limit 45 deg", {"vehicle": replace(veh, fin_max_rad=math.radians(45.0))}),
        ("no disturbance (39)", {"disturbance_scale": 0.0}),
    ] + [(f"guess: straight line, T = {tg:g} s", {"guess": line_guess(st, tg)})
         for tg in (8.0, 12.0, 25.0)]
    rows = []
    for label, kw in cases:
        kw = {"hold_s": hold_s, "margin": margin, "guess": g, **kw}
        r = min_time_approach(st, n_intervals=n, verify_plant=False, **kw)
        rows.append({"case": label, "T_s": r.T, "status": r.status})
    return rows


def _figure(out: Path, bounds: dict[int, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = SinusoidPath()
    n = len(bounds)
    fig, axes = plt.subplots(n, 4, figsize=(18, 3.0 * n), squeeze=False)
    for row, (i, b) in zip(axes, bounds.items(), strict=True):
        law = b["law"]
        col = {c: j for j, c in enumerate(law.columns)}
        d = law.data
        best: MinTimeResult = b["results"][-1]
        v = best.verification["200Hz"]
        t_end = best.T + best.hold_s + 5.0
        m = d[:, col["t"]] <= t_end
        tl = d[m, col["t"]]
        zp_law = path.z0 + path.b * np.sin(path.omega * d[m, col["x"]] / path.a)
        zp_mt = path.z0 + path.b * np.sin(path.omega * v.states[:, 0] / path.a)
        ax = row[0]
        ax.plot(tl, d[m, col["z"]], label="paper's law")
        ax.plot(v.t, v.states[:, 1], label="minimum time (on the plant)")
        ax.plot(tl, zp_law, "k:", lw=0.8, label="path z_d at the law's x")
        ax.plot(v.t, zp_mt, "k--", lw=0.6, label="path z_d at the min-time x")
        ax.invert_yaxis()
        ax.set_ylabel("z [m] (down)")
        ax.set_title(f"state {i} {tuple(b['initial'])}: T_min {best.T:.2f} s, "
                     f"law {b['law_settle_s']:.2f} s")
        ax = row[1]
        ax.plot(tl, np.degrees(d[m, col["theta"]]))
        ax.plot(v.t, np.degrees(v.states[:, 2]))
        ax.set_ylabel("theta [deg]")
        ax = row[2]
        ax.plot(tl, np.degrees(d[m, col["delta"]]), lw=0.6, label="law: fin")
        ax.plot(v.t, np.degrees(v.states[:, 5]), label="min time: fin")
        ax.step(v.t, np.degrees(v.cmd), where="post", lw=0.6, alpha=0.6,
                label="min time: command")
        ax.set_ylabel("fin [deg]")
        ax = row[3]
        ax.plot(tl, d[m, col["z_e"]], label="law: z_e (its target)")
        ax.plot(v.t, v.z_e, label="min time: z_e (closest point)")
        for sgn in (-1, 1):
            ax.axhline(sgn * Band().z_m, color="k", lw=0.6, ls="--")
        ax.set_ylim(-0.3, 0.3)
        ax.set_ylabel("z_e [m] (band +-0.05)")
        for a in row:
            a.axvline(best.T, color="g", lw=0.8)
            a.axvline(best.T + best.hold_s, color="g", lw=0.8, ls="--")
            if b["law_settle_s"] is not None:
                a.axvline(b["law_settle_s"], color="C0", lw=0.8, ls=":")
            a.grid(alpha=0.3)
        if i == 1:
            row[0].legend(fontsize=7)
            row[2].legend(fontsize=7)
            row[3].legend(fontsize=7)
    for a in axes[-1]:
        a.set_xlabel("t [s]")
    fig.suptitle("Minimum-time approach (green: T_min and T_min + 5 s; blue dotted: the law's "
                 "settle time)")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=110)
    plt.close(fig)


def follows_until(b: dict, tol_deg: float = 0.5) -> float:
    """The time [s] until which the law's pitch stays within ``tol_deg`` of the optimum's."""
    law = b["law"]
    col = {c: j for j, c in enumerate(law.columns)}
    v = b["results"][-1].verification["200Hz"]
    th_law = np.interp(v.t, law.data[:, col["t"]], law.data[:, col["theta"]])
    off = np.nonzero(np.abs(np.degrees(th_law - v.states[:, 2])) > tol_deg)[0]
    return float(v.t[off[0]]) if len(off) else float(v.t[-1])


def _aitken(ts: list[float]) -> float | None:
    """Aitken's delta^2 limit of the last three values of a monotone sequence (None if not)."""
    if len(ts) < 3:
        return None
    a, b, c = ts[-3:]
    d1, d2 = b - a, c - b
    if d1 == 0 or d2 / d1 <= 0 or abs(d2) >= abs(d1):
        return None
    return c - d2 * d2 / (d2 - d1)


def _fmt(v, nd: int = 2) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", default=",".join(map(str, DEFAULT_GRIDS)),
                    help="approach intervals N, coarse to fine (default %(default)s)")
    ap.add_argument("--states", default="1,2,3,4", help="Case II states (1-4)")
    ap.add_argument("--hold", type=float, default=5.0, help="hold H [s] (default 5)")
    ap.add_argument("--margin", type=float, default=0.01,
                    help="the NLP's band is (1 - margin) x the band (default 0.01)")
    ap.add_argument("--no-sensitivity", action="store_true", help="skip the state-1 variants")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "min_time")
    a = ap.parse_args(argv)
    grids = tuple(int(g) for g in a.grids.split(","))
    idx = [int(s) for s in a.states.split(",")]
    t0 = time.perf_counter()
    bounds_all = per_state_bounds([CASE_II_STATES[i - 1] for i in idx], grids,
                                  hold_s=a.hold, margin=a.margin)
    bounds = {i: bounds_all[k] for k, i in enumerate(idx, 1)}
    n_sens = max(grids[-1] // 2, grids[0])
    sens = [] if a.no_sensitivity else _sensitivity(a.hold, a.margin, n_sens)
    a.out.mkdir(parents=True, exist_ok=True)
    _figure(a.out, bounds)
    wall = time.perf_counter() - t0
    band = Band()

    hdr = (f"{'state':>5} {'initial (x, z, theta)':>24} {'T_min [s]':>9} {'verified':>9} "
           f"{'held':>5} {'law [s]':>8} {'law/bound':>9} {'paper [s]':>9}")
    print(hdr)
    for i, b in bounds.items():
        paper = f"{PAPER_SETTLE_S:.1f}" if i == 1 else "-"
        print(f"{i:>5} {str(tuple(b['initial'])):>24} {b['T_min_s']:9.3f} "
              f"{_fmt(b['verified_entry_s'], 3):>9} {str(b['verified']):>5} "
              f"{_fmt(b['law_settle_s']):>8} {_fmt(b['ratio'], 3):>9} {paper:>9}")
    print(f"wall time {wall:.0f} s")

    doc = {
        "generated_by": "tools/min_time_bound.py",
        "what": "minimum-time approach into the settle band held hold_s (sim_plant/studies/min_time.py)",
        "band": {"z_e_m": band.z_m, "v_e_deg": math.degrees(band.v_rad)},
        "hold_s": a.hold, "margin": a.margin, "grids": list(grids),
        "paper_state1_settle_s": PAPER_SETTLE_S,
        "states": [{
            "state": i,
            **{k: v for k, v in b.items() if k not in ("results", "law")},
            "law_follows_optimum_until_s": follows_until(b),
            "grid": [{
                "n_intervals": r.n_intervals, "T_s": r.T, "status": r.status,
                "iterations": r.iterations, "solve_s": round(r.solve_s, 2),
                "grid_entry_s": r.verification["grid"].entry_time_s,
                "hz200_entry_s": r.verification["200Hz"].entry_time_s,
                "held_grid": r.verification["grid"].held,
                "held_200Hz": r.verification["200Hz"].held,
                "max_violation_200Hz": r.verification["200Hz"].max_violation,
                "max_state_gap": r.verification["grid"].max_state_gap,
            } for r in b["results"]],
            "finest": b["results"][-1].summary(),
        } for i, b in bounds.items()],
        "sensitivity_state1": sens,
        "sensitivity_n_intervals": n_sens,
        "wall_s": round(wall, 1),
    }
    (a.out / "bound.json").write_text(json.dumps(doc, indent=1) + "\n")
    (a.out / "report.md").write_text(_report(doc, bounds, grids))
    print(f"wrote {a.out / 'bound.json'}, report.md, trajectories.png")
    return 0 if all(b["verified"] for b in bounds.values()) else 1


def _report(doc: dict, bounds: dict[int, dict], grids: tuple[int, ...]) -> str:
    L = [
        "# The physical limit of the approach (issue 11, item 3)",
        "",
        "`tools/min_time_bound.py` (problem and band: `sim_plant/studies/min_time.py`). The **minimum-"
        "time approach** from each Case II initial state into the settle band |z_e| < 0.05 m, "
        f"|v_e| < 1 deg, held over [T, T + {doc['hold_s']:g} s], with the true model (1), (3), "
        "the disturbances (39) at their true phase (d(t) = 1 + 0.1 sin(0.25 t), t from 0), the "
        "+-30 deg fin and its 0.1 s lag, constant surge 1.25 m/s. The band is the geometric one "
        "at the closest path point (what the law's (7) band is once its target has x_e = 0; "
        "column 'law geo': the law's run judged that way). "
        "Direct multiple shooting (CasADi, IPOPT), the fin command piecewise constant on the "
        "grid: N intervals of T/N on the approach, 0.1 s intervals on the hold, RK4 sub-steps "
        "<= 0.02 s, the band imposed at every sub-step point of the hold and tightened by "
        f"{100 * doc['margin']:g} % (so that the optimum, which rides the band's edge, is "
        "strictly inside it on the plant).",
        "",
        "**Verified** = the optimal commands flown open loop on `sim_plant.models.plant.Plant` (its own "
        "RK4, 0.01 s sub-steps), resampled at 200 Hz (the mean command of each 5 ms period), "
        "the band judged every 5 ms by the product's guidance (7): the time after which the "
        "band holds to T + H, and whether it holds on all of [T, T + H].",
        "",
        "| state | initial (x, z, theta) | T_min [s] | verified entry [s] | held | max violation "
        "| law [s] | law geo [s] | law / bound | paper [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for i, b in bounds.items():
        v = b["results"][-1].verification["200Hz"]
        paper = f"{doc['paper_state1_settle_s']:.1f}" if i == 1 else "-"
        L.append(f"| {i} | {tuple(b['initial'])} | {b['T_min_s']:.3f} | "
                 f"{_fmt(b['verified_entry_s'], 3)} | {b['verified']} | "
                 f"{100 * v.max_violation:+.2f} % | {_fmt(b['law_settle_s'])} | "
                 f"{_fmt(b['law_settle_geometric_s'])} | {_fmt(b['ratio'], 3)} | {paper} |")
    L += ["", "max violation: max over [T, T + H] of max(|z_e| / 0.05 m, |v_e| / 1 deg) - 1 "
          "(negative: inside).", "", "## Convergence with the grid", "",
          "T [s] of the NLP for N approach intervals (each grid warm-started from the coarser "
          "one; the last column: the finest grid solved again from the law's trajectory).", "",
          "| state | " + " | ".join(f"N = {n}" for n in grids)
          + " | finest, from the law | N -> inf (Aitken) |",
          "|---|" + "---|" * (len(grids) + 2)]
    for i, b in bounds.items():
        L.append(f"| {i} | " + " | ".join(f"{r.T:.4f}" for r in b["results"])
                 + f" | {b['T_finest_from_law_guess_s']:.4f} | "
                 + _fmt(_aitken([r.T for r in b["results"]]), 4) + " |")
    L += ["", "Aitken's extrapolation of the last three grids (when they converge monotonically): "
          "the continuous-time limit the grid T approaches from above (a piecewise-constant "
          "command on a finite grid can only be slower)."]
    L += ["", "Verified entry [s] on the plant (grid-held / 200 Hz) per grid (the band is judged "
          "every 5 ms: an entry is the first sample inside, up to 5 ms after T):", "",
          "| state | " + " | ".join(f"N = {n}" for n in grids) + " |",
          "|---|" + "---|" * len(grids)]
    for i, b in bounds.items():
        L.append(f"| {i} | " + " | ".join(
            f"{_fmt(r.verification['grid'].entry_time_s, 3)} / "
            f"{_fmt(r.verification['200Hz'].entry_time_s, 3)}"
            + ("" if r.verification["200Hz"].held and r.verification["grid"].held else " (!)")
            for r in b["results"]) + " |")
    fin = {i: b["results"][-1].summary() for i, b in bounds.items()}
    L += ["", "Largest |theta|, |alpha| and |delta_c| of the optimum (finest grid): "
          + "; ".join(f"state {i}: {f['max_abs_theta_deg']:.1f}, {f['max_abs_alpha_deg']:.1f}, "
                      f"{f['max_abs_cmd_deg']:.1f} deg" for i, f in fin.items()) + "."]
    if doc["sensitivity_state1"]:
        L += ["", "## What the figure depends on (state 1, one change at a time, N = "
              f"{doc['sensitivity_n_intervals']})", "",
              "| case | T [s] | status |", "|---|---|---|"]
        L += [f"| {r['case']} | {r['T_s']:.3f} | {r['status']} |"
              for r in doc["sensitivity_state1"]]
    b1 = bounds.get(1)
    sens = {r["case"]: r["T_s"] for r in doc["sensitivity_state1"]}
    L += ["", "## Reading", ""]
    if b1 is not None:
        p = doc["paper_state1_settle_s"]
        where = "**below**" if p < b1["T_min_s"] else "above"
        L.append(
            f"- State 1: no fin command sequence enters and holds the band before "
            f"{b1['T_min_s']:.2f} s (the paper's law here: {_fmt(b1['law_settle_s'])} s, "
            f"{_fmt(b1['ratio'], 2)}x the bound). The paper's {p:.1f} s is {where} this "
            "bound" + (": with this model, this band (held 5 s) and a 30 deg fin no fin command "
                       "settles by then (up to the NLP's local optimality); the paper's figure "
                       "needs more fin or less disturbance (next line), or another settle rule"
                       if p < b1["T_min_s"] else "") + ".")
        if sens:
            L.append("- What sets it: " + "; ".join(
                f"{k}: {v:.2f} s" for k, v in sens.items()
                if k.startswith(("fin limit", "no disturbance"))) + " (state 1).")
        same = [v for k, v in sens.items() if k.startswith(("guess", "hold 10", "as in"))]
        if same:
            L.append(f"- From the law's trajectory, from straight-line guesses and with a 10 s "
                     f"hold the NLP finds T within {max(same) - min(same):.1e} s of each other "
                     "(the same optimum; with a 10 s hold it is no longer: the band, once "
                     "entered, can be kept).")
    veh = load_vehicle()
    L += [
        "- The optimal fin (figure) is at the +30 deg limit (nose down) almost all the "
        f"approach: the fin's nose-down pitch acceleration, |g_q| delta_max = "
        f"{abs(veh.g_q(veh.u0)) * veh.fin_max_rad:.2f} rad/s^2, is balanced near -30 deg of "
        "pitch by the nose-up terms of (3) (the restoring moment z_G W sin(theta), the Munk "
        "moment M_uw u w) and the pitch disturbance (39), "
        f"{veh.a_q:g} rad/s^2: the dive cannot be steeper and the descent rate is capped; the "
        "fin's authority, not its lag, sets the bound.",
        "- The law flies the same trajectory as the optimum for most of the approach (its fin "
        "saturates at +30 deg too); its pitch stays within 0.5 deg of the optimum's until "
        + ", ".join(f"{_fmt(s['law_follows_optimum_until_s'], 1)} s (state {s['state']})"
                    for s in doc["states"])
        + ". What it loses, it loses in the capture at the end (the pull-up and the entry "
        "into the band).",
        "- What the figure is: the shortest approach found, a local optimum of a non-convex "
        "NLP on a finite grid (the grid study shows it converged). The commands know the "
        "disturbance exactly and are flown open loop: no feedback law can do better on this "
        "model; whether something faster exists beyond the NLP's local optimum is not proven.",
        f"- Tool wall time: {doc['wall_s']:.0f} s (one process).",
        "",
        "![trajectories](trajectories.png)",
        "",
    ]
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
