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

``--capture capture`` (issue 27 item 1) also flies the field preset with the capture
(GUID_BRK_A = 0.046 with the w0 prior ADAP_W0_PRIOR = 1, the other rows at their defaults;
``capture+NAME=V`` changes a row; ``A,VMAX,K`` is the braking-curve reference (13') alone, as
first measured) beside the field preset as the table has it: per Case II state the settle time, the bound and
their ratio, with the plant's fin and the 60 deg/s servo, noise off and on (band-limited, seed 0;
with noise judged on the campaign's looser 0.2 m / 3 deg band, marked "~": the strict band's
figure is the last noise-driven excursion of the true v_e past 1 deg), and Case I's fin metrics
through the servo with noise (band-limited seeds 0-2, white seed 0).
``--perturbed N`` adds the median ratio over the first N draws (seed 2026, the draws of
tests/core/test_fin_command.py) of the settle time to each feasible vehicle's own minimum-time
bound (CasADi, 50 intervals; cached in docs/min_time/perturbed_bounds.json, about 10 minutes
the first time).

    python tools/fin_command_study.py [--presets paper,field] [--capture capture]
                                      [--perturbed 40] [--only-brake]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from autopilot.params import PRESETS, preset_values  # noqa: E402
from autopilot.record import LOG_COLUMNS, fin_metrics, settle_time  # noqa: E402
from autopilot.vehicle import load_vehicle  # noqa: E402
from sim_plant.closed_loop import RunSpec, run  # noqa: E402
from sim_plant.models.sensors import SensorModel  # noqa: E402
from sim_plant.processes.servo_node import ServoConfig  # noqa: E402
from sim_plant.studies.min_time import load_bounds  # noqa: E402
from sim_plant.studies.paper import CASE_II_STATES  # noqa: E402

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
CASE_I = (-4.0, 15.0, 0.0)
#: the hydrodynamic coefficients the perturbed-vehicle study draws (x U(0.8, 1.2)), then the fin
#: effectiveness M_uudelta x U(0.7, 1.3): tests/core/test_fin_command.py's draws, seed 2026
COEFFS = ("M_qdot", "M_ww", "M_qq", "M_uq", "M_uw", "Z_wdot", "Z_ww", "Z_qq", "Z_uw", "Z_uq")
PERTURBED_SEED = 2026
PERTURBED_CACHE = Path(__file__).resolve().parents[1] / "docs" / "min_time" / "perturbed_bounds.json"
#: the campaign's looser band for noisy runs (sim_plant/studies/campaign.py OK_Z_M, OK_V_DEG)
LOOSE_Z_M, LOOSE_V_DEG = 0.2, 3.0
DURATION_S = 40.0


def _f(v: float | None, nd: int = 2) -> str:
    return "never" if v is None else f"{v:.{nd}f}"


def case_i_fin(p: dict) -> tuple[float, list]:
    """Case I through the CAN servo with noise, after the noise-free settle time t0 [s]: (t0,
    [(kind, seed, fin_metrics, max |z_e| true after t0 [m])]) for band-limited seeds 0-2 and
    white seed 0."""
    t0 = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig())).summary["settle_time_s"]
    t0 = 30.0 if t0 is None else t0
    rows = []
    for kind, seed in (("gauss-markov", 0), ("gauss-markov", 1), ("gauss-markov", 2),
                       ("white", 0)):
        d = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig(),
                        sensors=SensorModel(noise_scale=1.0, seed=seed, kind=kind))).data
        f = fin_metrics(d[:, C["t"]], d[:, C["delta_c"]], d[:, C["delta"]],
                        d[1, 0] - d[0, 0], t0, 30.0)
        rows.append((kind, seed, f, float(np.nanmax(np.abs(d[d[:, C["t"]] >= t0,
                                                                C["z_e_true"]])))))
    return t0, rows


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
        t0, rows = case_i_fin(preset_values(name))
        for kind, seed, f, zt in rows:
            out.append(f"| {name} | {kind} seed {seed} (after {t0:.2f} s) | "
                       f"{f['cmd_reversals_per_s']:.2f} | {f['cmd_travel_deg_s']:.1f} | "
                       f"{f['fin_travel_deg_s']:.2f} | {f['peak_fin_rate_deg_s']:.1f} | "
                       f"{zt:.3f} |")
    return "\n".join(out) + "\n"


#: the capture as measured (docs/fin-command.md): GUID_BRK_A on, the w0 prior, the other rows at
#: their defaults
CAPTURE = {"GUID_BRK_A": 0.046, "ADAP_W0_PRIOR": 1}


def brake_params(spec: str) -> dict:
    """The field preset with ``spec``: "off" (GUID_BRK_A = 0, the LOS law), "capture" (CAPTURE),
    "A,VMAX,K" (the braking-curve rows, no w0 prior: the reference alone), or NAME=VALUE items
    separated by "+" on top of "capture" (e.g. "capture+GUID_CAP_K2=9")."""
    p = preset_values("field")
    if spec == "off":
        p.update(GUID_BRK_A=0.0)
    elif spec.startswith("capture"):
        p.update(CAPTURE)
        for item in spec.split("+")[1:]:
            name, val = item.split("=")
            p[name.strip().upper()] = float(val)
    else:
        a, vm, k = (float(v) for v in spec.split(","))
        p.update(GUID_BRK_A=a, GUID_BRK_VMAX=vm, GUID_BRK_K_S=k)
    return p


def _settle(args: tuple) -> tuple[float | None, bool]:
    """(settle time [s], judged on the loose band) of one Case II run (a worker's job)."""
    params, state, servo, noise, vehicle = args
    r = run(RunSpec(initial=state, params=params, duration_s=DURATION_S,
                    servo=ServoConfig(rate_limit_dps=60.0) if servo else None,
                    sensors=SensorModel(noise_scale=1.0, seed=0) if noise else None,
                    vehicle=vehicle, model=load_vehicle() if vehicle is not None else None))
    if not noise:
        return r.summary["settle_time_s"], False
    # with noise the true v_e keeps leaving the strict 1 deg band (the vehicle follows slow
    # measurement errors, docs/fin-command.md): the strict figure is the noise's last excursion
    d = r.data
    return settle_time(d[:, C["t"]], d[:, C["z_e_true"]], d[:, C["v_e_true"]],
                       d[1, C["t"]] - d[0, C["t"]], LOOSE_Z_M, math.radians(LOOSE_V_DEG)), True


def brake_study(specs: list[str], workers: int = 2) -> str:
    """The Case II table (settle, bound, ratio) and Case I's fin metrics per ``specs`` entry."""
    bounds = {k: v["T_min_s"] for k, v in load_bounds().items()}
    out = ["| reference | fin | noise | " + " | ".join(
        f"state {i}: settle [s] / ratio" for i in range(1, 5)) + " | max ratio |",
        "|---|---|---|---|---|---|---|---|"]
    jobs = [(spec, servo, noise, i) for spec in specs for servo in (False, True)
            for noise in (False, True) for i in range(4)]
    with ProcessPoolExecutor(workers) as ex:
        res = list(ex.map(_settle, [(brake_params(sp), CASE_II_STATES[i], sv, nz, None)
                                    for sp, sv, nz, i in jobs]))
    by = dict(zip(jobs, res, strict=True))
    for spec in specs:
        for servo in (False, True):
            for noise in (False, True):
                cells, rats = [], []
                for i in range(4):
                    t, loose = by[(spec, servo, noise, i)]
                    if t is None:
                        cells.append("never")
                        rats.append(math.inf)
                        continue
                    rat = t / bounds[i + 1]
                    rats.append(rat)
                    cells.append(f"{'~' if loose else ''}{t:.2f} / {rat:.2f}")
                out.append(f"| {spec} | {'servo 60 deg/s' if servo else 'plant lag 0.1 s'} | "
                           f"{'seed 0' if noise else 'off'} | " + " | ".join(cells)
                           + f" | {max(rats):.2f} |")
    out.append("| bound | (docs/min_time) | | " + " | ".join(
        f"{bounds[i]:.2f}" for i in range(1, 5)) + " | |")
    out += ["", "~: with noise, on the campaign's looser band "
            f"({LOOSE_Z_M} m, {LOOSE_V_DEG:g} deg).", "",
            "| reference | Case I, servo, noise | reversals/s | fin travel [deg/s] | "
            "peak fin rate [deg/s] | max \\|z_e\\| true after [m] |", "|---|---|---|---|---|---|"]
    for spec in specs:
        t0, rows = case_i_fin(brake_params(spec))
        for kind, seed, f, zt in rows:
            out.append(f"| {spec} | {kind} seed {seed} (after {t0:.2f} s) | "
                       f"{f['cmd_reversals_per_s']:.2f} | {f['fin_travel_deg_s']:.2f} | "
                       f"{f['peak_fin_rate_deg_s']:.1f} | {zt:.3f} |")
    return "\n".join(out) + "\n"


def perturbed_vehicles(n: int) -> list[tuple[int, object]]:
    """The first ``n`` draws of the perturbed-vehicle study (seed 2026): (index, Vehicle)."""
    nom = load_vehicle()
    rng = np.random.default_rng(PERTURBED_SEED)
    out = []
    for i in range(n):
        f = {k: float(rng.uniform(0.8, 1.2)) for k in COEFFS}
        fe = float(rng.uniform(0.7, 1.3))
        out.append((i, dataclasses.replace(nom, **{k: getattr(nom, k) * v for k, v in f.items()},
                                           M_uudelta=nom.M_uudelta * fe)))
    return out


def _bound(args: tuple) -> float | None:
    """One vehicle's minimum-time bound from one Case II state [s] (None: not solved)."""
    from sim_plant.studies.min_time import min_time_approach

    veh, state = args
    try:
        r = min_time_approach(state, n_intervals=50, vehicle=veh, verify_plant=False)
    except Exception:  # noqa: BLE001 - an NLP that fails is a missing figure, reported as such
        return None
    return float(r.T) if r.success else None


def perturbed_bounds(n: int, workers: int = 2) -> dict[str, list]:
    """{draw index: [bound of state 1..4] or None (infeasible)}, from the cache or computed."""
    from sim_plant.studies.feasibility import assess

    cache: dict[str, list] = {}
    if PERTURBED_CACHE.exists():
        cache = json.loads(PERTURBED_CACHE.read_text())["bounds"]
    todo = [(i, v) for i, v in perturbed_vehicles(n) if str(i) not in cache]
    feas = {i: assess(v, 1.0).feasible for i, v in todo}
    for i, _ in todo:
        if not feas[i]:
            cache[str(i)] = None
    jobs = [(i, v, s) for i, v in todo if feas[i] for s in CASE_II_STATES]
    with ProcessPoolExecutor(workers) as ex:
        res = list(ex.map(_bound, [(v, s) for _, v, s in jobs]))
    for (i, _, _), b in zip(jobs, res, strict=True):
        cache.setdefault(str(i), []).append(b)
    PERTURBED_CACHE.write_text(json.dumps({
        "generated_by": "tools/fin_command_study.py --perturbed",
        "what": "minimum-time bound [s] of Case II states 1-4 per perturbed vehicle (seed 2026 "
                "draws; sim_plant.studies.min_time, 50 intervals, not replayed on the plant); "
                "null: cannot be trimmed within the fin limit (feasibility)",
        "bounds": dict(sorted(cache.items(), key=lambda kv: int(kv[0])))}, indent=1) + "\n")
    return cache


def perturbed_study(specs: list[str], n: int, workers: int = 2) -> str:
    """The median and range of settle / own bound over the feasible draws, per ``specs``."""
    bounds = perturbed_bounds(n, workers)
    vehs = [(i, v) for i, v in perturbed_vehicles(n) if bounds.get(str(i))]
    out = ["| reference | feasible draws | runs | settled | median ratio | range | "
           "worst draw, state |", "|---|---|---|---|---|---|---|"]
    for spec in specs:
        p = brake_params(spec)
        jobs = [(i, j) for i, _ in vehs for j in range(4)]
        with ProcessPoolExecutor(workers) as ex:
            res = list(ex.map(_settle, [(p, CASE_II_STATES[j], False, False, v)
                                        for i, v in vehs for j in range(4)]))
        rats = []
        for (i, j), (t, _) in zip(jobs, res, strict=True):
            b = bounds[str(i)][j]
            if t is not None and b:
                rats.append((t / b, i, j + 1))
        r = np.array([x[0] for x in rats])
        w = max(rats)
        out.append(f"| {spec} | {len(vehs)} | {len(jobs)} | {len(rats)} | {np.median(r):.3f} | "
                   f"{r.min():.2f}-{r.max():.2f} | draw {w[1]}, state {w[2]} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--brake", "--capture", dest="brake", default=None,
                    help="'capture' (the measured capture), 'capture+NAME=V+...', or A,VMAX,K "
                         "of the braking-curve reference alone; compared with 'off'")
    ap.add_argument("--perturbed", type=int, default=0, help="draws of the perturbed study")
    ap.add_argument("--only-brake", action="store_true", help="skip the presets' tables")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.presets.split(",") if n.strip()]
    bad = [n for n in names if n not in PRESETS]
    if bad:
        print(f"fin_command_study: unknown preset {bad[0]!r}; choose from {', '.join(PRESETS)}",
              file=sys.stderr)
        return 2
    if not a.only_brake:
        print(study(names), end="")
    if a.brake:
        specs = ["off", a.brake]
        print()
        print(brake_study(specs, a.workers), end="")
        if a.perturbed:
            print()
            print(perturbed_study(specs, a.perturbed, a.workers), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
