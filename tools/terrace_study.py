#!/usr/bin/env python3
"""Bottom following over a seafloor shaped like ArduSub's terrain-following autotest (issue 27):
a 22 deg rise of 8 m, a 45 deg drop of 10 m, a 27 deg drop of 8 m, at a 10 m set-point with
ArduSub's range model (0.1 m noise, 0.2 outliers/s of N(5, 2) m), 260 s from x = -4 m.

    python tools/terrace_study.py fly --label NAME --out DIR     # one run: DIR/NAME.csv
    python tools/terrace_study.py report --out DIR A B ...        # DIR/report.md, altitude.png

``fly`` uses only the closed loop's public API (RunSpec, run), so the same file flies an older
checkout of the product (PYTHONPATH) for the "before" column. The seafloor is built here from
its knots (``sim_plant.models.seabed`` calls it ``terrace``).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

ALT_M = 10.0
BAND_M = 1.5
COLS = ("t", "x", "z", "theta", "z_d", "b_true", "alt_true", "b_hat", "bf_mode")
#: the features: (name, x0, x1 [m], slope [deg], positive rising)
FEATURES = (("rise 22 deg", 60.0, 60.0 + 8.0 / math.tan(math.radians(22.0)), 22.0),
            ("drop 45 deg", 120.0, 130.0, -45.0),
            ("drop 27 deg", 180.0, 180.0 + 8.0 / math.tan(math.radians(27.0)), -27.0))


def seafloor():
    from sim_plant.models.seabed import Seabed

    r = math.radians
    x1 = 60.0 + 8.0 / math.tan(r(22.0))
    x3 = 120.0 + 10.0 / math.tan(r(45.0))
    x5 = 180.0 + 8.0 / math.tan(r(27.0))
    return Seabed("terrace", (0.0, 60.0, x1, 120.0, x3, 180.0, x5, 400.0),
                  (50.0, 50.0, 42.0, 42.0, 52.0, 52.0, 60.0, 60.0))


def fly(label: str, out: Path, params: dict[str, float]) -> Path:
    from autopilot.record import LOG_COLUMNS
    from sim_plant.closed_loop import RunSpec, run
    from sim_plant.models.rangers import ARDUSUB_OUTLIERS

    spec = RunSpec(initial=(-4.0, 40.0, 0.0), duration_s=260.0,
                   params={"SB_ENABLE": 1, "SB_ALT_M": ALT_M, **params}, seabed=seafloor(),
                   rangers=ARDUSUB_OUTLIERS, supervise=True)
    res = run(spec)
    idx = [list(LOG_COLUMNS).index(c) for c in COLS]
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{label}.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLS)
        for row in res.data[::10, idx]:
            w.writerow([repr(float(v)) for v in row])
    print(f"{label}: collisions {res.summary['collisions']}, min altitude "
          f"{res.summary['min_altitude_m']:.2f} m -> {path}")
    return path


def load(path: Path) -> dict[str, np.ndarray]:
    with path.open() as f:
        r = csv.reader(f)
        head = next(r)
        a = np.array([[float(v) for v in row] for row in r])
    return {c: a[:, i] for i, c in enumerate(head)}


def figures(d: dict[str, np.ndarray]) -> dict[str, float | str]:
    """The report's figures of one run."""
    x, e, t = d["x"], d["alt_true"] - ALT_M, d["t"]
    out: dict[str, float | str] = {
        "min altitude [m]": float(d["alt_true"].min()),
        "error RMS after 10 s [m]": float(np.sqrt(np.mean(e[t > 10.0] ** 2))),
        "max abs error [m]": float(np.abs(e[t > 10.0]).max()),
    }
    # where the terrain is within the limits: before the first drop (the flat, the rise, the
    # plateau), and after each drop once the vehicle is back in the band
    feas = (x > 10.0) & (x < 120.0)
    out["max abs error, flat + rise + plateau [m]"] = float(np.abs(e[feas]).max())
    for name, x0, x1, _ in FEATURES[1:]:
        nxt = [f[1] for f in FEATURES if f[1] > x0]
        x_end = nxt[0] if nxt else float(x.max())
        after = np.flatnonzero((x > x1) & (x < x_end) & (np.abs(e) < BAND_M))
        if after.size:
            xb = float(x[after[0]])
            out[f"{name}: back in +-1.5 m at x [m]"] = xb
            tail = (x > xb) & (x < x_end)
            out[f"{name}: max abs error after [m]"] = float(np.abs(e[tail]).max())
        else:
            out[f"{name}: back in +-1.5 m at x [m]"] = "never"
        # the path's steepest descent over the recovery [deg]
        m = (x > x0) & (x < x_end)
        zd, xs = d["z_d"][m], x[m]
        if zd.size > 20:
            sl = np.diff(zd) / np.maximum(np.diff(xs), 1e-9)
            out[f"{name}: path's steepest descent [deg]"] = float(
                math.degrees(math.atan(np.percentile(sl, 99))))
    return out


def report(out: Path, labels: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {lab: load(out / f"{lab}.csv") for lab in labels}
    figs = {lab: figures(d) for lab, d in runs.items()}
    keys = list(next(iter(figs.values())))
    L = ["# Bottom following over an ArduSub-shaped seafloor (issue 27)", "",
         "`python tools/terrace_study.py` (module doc). A 22 deg rise of 8 m at x = 60 m, a 45 deg "
         "drop of 10 m at x = 120 m, a 27 deg drop of 8 m at x = 180 m; 10 m set-point; ArduSub's "
         "range model; 260 s. The goal: within +-1.5 m wherever the terrain is within the "
         "vehicle's climb and descent limits, and back at the descent limit after each drop.", "",
         "| figure | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for k in keys:
        cells = []
        for lab in labels:
            v = figs[lab].get(k, "")
            cells.append(f"{v:.2f}" if isinstance(v, float) else str(v))
        L.append(f"| {k} | " + " | ".join(cells) + " |")
    L += ["", "![altitude](altitude.png)", ""]
    fig, ax = plt.subplots(2, 1, figsize=(10, 7))
    for lab, d in runs.items():
        ax[0].plot(d["t"], d["alt_true"], label=lab)
        ax[1].plot(d["x"], d["z"], label=f"z, {lab}")
    d0 = next(iter(runs.values()))
    ax[0].axhspan(ALT_M - BAND_M, ALT_M + BAND_M, color="0.9")
    ax[0].set_ylabel("true altitude [m]")
    ax[0].set_xlabel("t [s]")
    ax[0].legend()
    ax[1].plot(d0["x"], d0["b_true"], "k", label="seabed")
    ax[1].invert_yaxis()
    ax[1].set_xlabel("x [m]")
    ax[1].set_ylabel("depth [m]")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out / "altitude.png", dpi=80)
    (out / "report.md").write_text("\n".join(L) + "\n")
    print("\n".join(L))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("fly")
    f.add_argument("--label", required=True)
    f.add_argument("--out", type=Path, required=True)
    f.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    r = sub.add_parser("report")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("labels", nargs="+")
    a = ap.parse_args(argv)
    if a.cmd == "fly":
        try:
            params = {k: float(v) for k, v in (p.split("=", 1) for p in a.param)}
        except ValueError:
            print("terrace_study: --param must be NAME=NUMBER", file=sys.stderr)
            return 2
        fly(a.label, a.out, params)
    else:
        missing = [lab for lab in a.labels if not (a.out / f"{lab}.csv").exists()]
        if missing:
            print(f"terrace_study: no run {', '.join(missing)} in {a.out}", file=sys.stderr)
            return 2
        report(a.out, a.labels)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
