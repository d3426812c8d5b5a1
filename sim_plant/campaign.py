"""``auv-campaign``: a Monte-Carlo robustness study of the saturated controller, run in process.

Each scenario i of a study with seed S is drawn from ``numpy.random.default_rng([S, i])`` alone,
so any run can be replayed by itself (``auv-campaign replay --seed S --index I``). Drawn per
scenario (uniform): initial state x0 in [-30, 30] m, z0 in [1, 50] m (the path is at 18.5-21.5 m),
theta0 in [-1.2, 1.2] rad; disturbance scale in [0, 2]; every hydrodynamic coefficient of (3)
(M_* and Z_*) off by a factor in [0.7, 1.3]; sensor noise 0-2x the typical suite; servo lag
lambda in [0.05, 0.3] s; servo slew limit in [30, 300] deg/s. Each scenario is flown twice:
with the paper's law and with bounded adaptation (projection + boundary layer).

Success: finite, and the vehicle is within |z_e| < 0.2 m and |v_e| < 3 deg from some time on
to the end of the 60 s run (looser than the noise-free 0.05 m / 1 deg because of sensor noise);
that time is the settle time of the study.

Runs go to local processes (``--workers``, all cores by default; nothing to start) or to a Dask
cluster (``--scheduler tcp://HOST:PORT``, or ``--dask-local`` for a local one).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from autopilot.vehicle import load_vehicle

from .closed_loop import RunSpec, run, write_outputs
from .paper import BOUNDED
from .sensors import SensorModel

__all__ = ["draw", "fly_one", "run_study", "main", "VARIANTS", "COEFFS"]

COEFFS = ("M_qdot", "M_ww", "M_qq", "M_uq", "M_uw", "M_uudelta",
          "Z_wdot", "Z_ww", "Z_qq", "Z_uw", "Z_uq")
VARIANTS = {"paper": {}, "bounded": dict(BOUNDED)}
OK_Z_M = 0.2
OK_V_DEG = 3.0
DURATION_S = 60.0


@dataclass(frozen=True)
class Draw:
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


def scenario_of(d: Draw, variant: str, duration_s: float = DURATION_S) -> RunSpec:
    base = load_vehicle()
    veh = base.scaled(d.factors)
    from dataclasses import replace

    veh = replace(veh, lambda_s=d.lag_s)
    return RunSpec(
        controller="saturated",
        initial=(d.x0, d.z0, d.theta0),
        duration_s=duration_s,
        params=dict(VARIANTS[variant]),
        vehicle=veh,
        disturbance=d.disturbance,
        sensors=SensorModel(noise_scale=d.noise, seed=d.seed * 1_000_003 + d.index),
        fin_rate_limit=math.radians(d.rate_dps),
    )


def _ok_time(t: np.ndarray, z: np.ndarray, v: np.ndarray) -> float | None:
    inside = (np.abs(z) < OK_Z_M) & (np.abs(v) < math.radians(OK_V_DEG))
    if not len(inside) or not inside[-1]:
        return None
    bad = np.nonzero(~inside)[0]
    return float(t[0 if len(bad) == 0 else bad[-1] + 1])


def fly_one(args: tuple[int, int, str, float]) -> dict:
    """Fly one (seed, index, variant, duration) and return its table row."""
    seed, index, variant, duration = args
    d = draw(seed, index)
    res = run(scenario_of(d, variant, duration))
    c = res.columns
    D = res.data
    t, z, v = D[:, c.index("t")], D[:, c.index("z_e")], D[:, c.index("v_e")]
    finite = res.summary["finite"]
    ok_t = _ok_time(t, z, v) if finite else None
    w = D[:, c.index("w1_norm")]
    return {
        "index": index, "seed": seed, "variant": variant,
        "x0": d.x0, "z0": d.z0, "theta0": d.theta0, "disturbance": d.disturbance,
        "noise": d.noise, "lag_s": d.lag_s, "rate_dps": d.rate_dps,
        **{f"f_{k}": v_ for k, v_ in d.factors.items()},
        "success": bool(finite and ok_t is not None and ok_t < duration - 5.0),
        "settle_s": ok_t,
        "iae_z_e": res.summary["iae_z_e"],
        "max_abs_z_e_last10s": float(np.max(np.abs(z[t >= duration - 10.0]))) if finite else None,
        "max_w1_norm": float(np.nanmax(w)) if finite else None,
        "finite": finite,
    }


def fly_grid_point(args: tuple[float, float, str, float]) -> dict:
    """Nominal vehicle (Table I, disturbance (39), no noise) from x0 = -4 m, z0, theta0."""
    z0, th0, variant, duration = args
    res = run(RunSpec(controller="saturated", initial=(-4.0, z0, th0), duration_s=duration,
                       params=dict(VARIANTS[variant])))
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    z = np.array([r["z0"] for r in rows]).reshape(nz, nt)
    th = np.array([r["theta0"] for r in rows]).reshape(nz, nt)
    st = np.array([np.nan if r["settle_s"] is None else r["settle_s"] for r in rows]).reshape(nz, nt)
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    pc = ax.pcolormesh(z - 20.0, th, st, shading="nearest", cmap="viridis", vmin=0, vmax=60)
    bad = np.isnan(st)
    ax.scatter((z - 20.0)[bad], th[bad], marker="x", c="r", label="no convergence in 60 s")
    fig.colorbar(pc, ax=ax, label="settle time [s] (|z_e| < 0.05 m, |v_e| < 1 deg)")
    ax.set(xlabel="initial offset z0 - 20 m (+ below the path)", ylabel="theta0 [rad]",
           title="Convergence region, nominal REMUS, saturated controller, x0 = -4 m")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / "region_map.png", dpi=110)
    plt.close(fig)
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


def _tasks(seed: int, n: int, variants: Iterable[str], duration: float) -> list[tuple]:
    return [(seed, i, v, duration) for i in range(n) for v in variants]


def run_study(seed: int, n: int, variants: Sequence[str] = ("paper", "bounded"),
              workers: int | None = None, scheduler: str | None = None,
              dask_local: bool = False, duration: float = DURATION_S) -> list[dict]:
    """Fly the study; rows in (index, variant) order whatever the executor."""
    tasks = _tasks(seed, n, variants, duration)
    if scheduler or dask_local:
        try:
            from dask.distributed import Client, LocalCluster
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
            futs = client.map(fly_one, tasks, pure=False)
            rows = client.gather(futs)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return list(rows)
    w = workers or os.cpu_count() or 1
    if w == 1:
        return [fly_one(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=w) as ex:
        return list(ex.map(fly_one, tasks, chunksize=max(1, len(tasks) // (8 * w))))


def write_table(rows: list[dict], path: FsPath) -> None:
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0].keys()), lineterminator="\n")
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


def read_table(path: FsPath) -> list[dict]:
    """The rows of a runs.csv written by write_table, with their types back."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict = {}
            for k, v in r.items():
                if v in ("True", "False"):
                    row[k] = v == "True"
                elif v == "":
                    row[k] = None
                elif k in ("index", "seed"):
                    row[k] = int(v)
                elif k == "variant":
                    row[k] = v
                else:
                    row[k] = float(v)
            out.append(row)
    return out


def write_report(rows: list[dict], out: FsPath, seed: int, n: int) -> FsPath:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [f"# Robustness campaign: {n} scenarios, seed {seed}", "",
             __doc__.split("\n\n")[1].replace("\n", " "), "",
             __doc__.split("\n\n")[2].replace("\n", " "), ""]
    by = {v: [r for r in rows if r["variant"] == v] for v in VARIANTS}
    lines += ["| variant | runs | success | settle median [s] | p90 [s] | max [s] | "
              "non-finite | max w1 norm (median) |", "|---|---|---|---|---|---|---|---|"]
    for v, rs in by.items():
        if not rs:
            continue
        st = np.array([r["settle_s"] for r in rs if r["success"]])
        succ = sum(r["success"] for r in rs)
        w1 = [r["max_w1_norm"] for r in rs if r["max_w1_norm"] is not None]
        lines.append(
            f"| {v} | {len(rs)} | {succ} ({100 * succ / len(rs):.1f} %) | "
            f"{np.median(st):.2f} | {np.percentile(st, 90):.2f} | {st.max():.2f} | "
            f"{sum(not r['finite'] for r in rs)} | {np.median(w1):.3g} |"
            if len(st) else f"| {v} | {len(rs)} | 0 | - | - | - | - | - |")
    lines.append("")
    # convergence region: success against the initial offset from the path and pitch
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (v, rs) in zip(axs, by.items(), strict=False):
        for ok, col, lab in ((True, "tab:green", "converged"), (False, "tab:red", "did not")):
            pts = [(r["z0"] - 20.0, r["theta0"]) for r in rs if r["success"] == ok]
            if pts:
                a = np.array(pts)
                ax.scatter(a[:, 0], a[:, 1], s=8, c=col, label=f"{lab} ({len(pts)})")
        ax.set(title=f"{v}: initial state", xlabel="z0 - 20 m (initial offset, + below path)")
        ax.legend(fontsize=8)
    axs[0].set_ylabel("theta0 [rad]")
    fig.tight_layout()
    fig.savefig(out / "region.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for v, rs in by.items():
        st = [r["settle_s"] for r in rs if r["success"]]
        if st:
            ax.hist(st, bins=40, alpha=0.6, label=v)
    ax.set(xlabel="settle time [s]", ylabel="runs", title="Settle-time distribution")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "settle_hist.png", dpi=110)
    plt.close(fig)
    # boundary: failures binned by offset
    lines += ["## Where it stops converging", "",
              "Success rate by initial offset from the path (z0 - 20 m), both variants:", "",
              "| offset [m] | paper | bounded |", "|---|---|---|"]
    edges = np.arange(-20, 31, 5)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        cells = []
        for v in VARIANTS:
            rs = [r for r in by[v] if lo <= r["z0"] - 20 < hi]
            cells.append(f"{sum(r['success'] for r in rs)}/{len(rs)}" if rs else "-")
        lines.append(f"| [{lo}, {hi}) | {cells[0]} | {cells[1]} |")
    lines.append("")
    lines += ["## What makes it fail", "",
              "Success rate by quartile of each drawn factor (paper's law / bounded adaptation):",
              "", "| factor | Q1 | Q2 | Q3 | Q4 |", "|---|---|---|---|---|"]
    factors = ["disturbance", "noise", "lag_s", "rate_dps", "theta0", "x0"] + [
        f"f_{c}" for c in COEFFS]
    for k in factors:
        vals = np.array([r[k] for r in by["paper"]], dtype=float)
        if not len(vals):
            continue
        qs = np.quantile(vals, [0, 0.25, 0.5, 0.75, 1])
        cells = []
        for i in range(4):
            lo, hi = qs[i], qs[i + 1]
            parts = []
            for v in VARIANTS:
                rs = [r for r in by[v] if lo <= r[k] <= hi]
                parts.append(f"{100 * sum(r['success'] for r in rs) / max(1, len(rs)):.0f} %")
            cells.append(f"[{lo:.3g}, {hi:.3g}]: {' / '.join(parts)}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines.append("")
    fails = [r for r in rows if not r["success"]]
    lines += [f"Failures: {len(fails)}. Worst cases (failures first, then the slowest):", "",
              "| index | variant | x0 | z0 | theta0 | dist | noise | lag [s] | slew [deg/s] | "
              "settle [s] | max abs z_e last 10 s [m] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    worst = sorted(rows, key=lambda r: (r["success"], -(r["settle_s"] or 1e9)))[:15]
    for r in worst:
        mz = r["max_abs_z_e_last10s"]
        lines.append(
            f"| {r['index']} | {r['variant']} | {r['x0']:.1f} | {r['z0']:.1f} | "
            f"{r['theta0']:.2f} | {r['disturbance']:.2f} | {r['noise']:.2f} | {r['lag_s']:.3f} | "
            f"{r['rate_dps']:.0f} | {r['settle_s'] if r['settle_s'] is None else round(r['settle_s'], 2)} | "
            f"{'nan' if mz is None else f'{mz:.3f}'} |")
    lines += ["", f"Replay any run: `auv-campaign replay --seed {seed} --index I --variant V "
              "--out DIR`.", "", "Figures: `region.png`, `settle_hist.png`; table: `runs.csv`.", ""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="auv-campaign", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a study and write runs.csv, report.md and plots")
    r.add_argument("--n", type=int, default=1000, help="scenarios (each flown in both variants)")
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--out", required=True)
    r.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    r.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://HOST:PORT")
    r.add_argument("--dask-local", action="store_true", help="start a local Dask cluster")
    r.add_argument("--duration", type=float, default=DURATION_S)
    rg = sub.add_parser("region", help="grid of initial states on the nominal vehicle")
    rg.add_argument("--out", required=True)
    rg.add_argument("--nz", type=int, default=15)
    rg.add_argument("--nt", type=int, default=9)
    rg.add_argument("--workers", type=int, default=None)
    rp = sub.add_parser("report", help="rebuild report.md and the plots from DIR/runs.csv")
    rp.add_argument("--out", required=True)
    q = sub.add_parser("replay", help="fly one scenario of a study alone and write its logs")
    q.add_argument("--seed", type=int, required=True)
    q.add_argument("--index", type=int, required=True)
    q.add_argument("--variant", choices=tuple(VARIANTS), default="paper")
    q.add_argument("--duration", type=float, default=DURATION_S)
    q.add_argument("--out", required=True)
    a = ap.parse_args(argv)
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
            rep = write_report(rows, out, seed, n)
            wall = [ln for ln in old.splitlines() if ln.startswith("Wall time")]
            if wall:
                with open(rep, "a") as f:
                    f.write(wall[-1] + "\n")
            print(rep.read_text())
            return 0
        if a.cmd == "replay":
            if a.index < 0 or a.seed < 0:
                raise ValueError("--seed and --index must be non-negative")
            res = run(scenario_of(draw(a.seed, a.index), a.variant, a.duration))
            write_outputs(res, a.out)
            row = fly_one((a.seed, a.index, a.variant, a.duration))
            (FsPath(a.out) / "campaign_row.json").write_text(json.dumps(row, indent=2) + "\n")
            print(json.dumps(row))
            return 0
        if a.n < 1 or a.seed < 0:
            raise ValueError("--n must be >= 1 and --seed >= 0")
        out = FsPath(a.out)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        rows = run_study(a.seed, a.n, workers=a.workers, scheduler=a.scheduler,
                         dask_local=a.dask_local, duration=a.duration)
        wall = time.perf_counter() - t0
        write_table(rows, out / "runs.csv")
        rep = write_report(rows, out, a.seed, a.n)
        with open(rep, "a") as f:
            f.write(f"Wall time {wall:.0f} s for {len(rows)} runs "
                    f"({len(rows) / wall:.2f} runs/s).\n")
        print(rep.read_text())
        return 0
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"auv-campaign: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
