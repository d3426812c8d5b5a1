#!/usr/bin/env python3
"""Tables of several seabed-study grids side by side (issue 27: before, after, after with the
forward sonar): per family x set-point over the sensor conditions, and the totals.

    python tools/seabed_compare.py --out REPORT.md LABEL=DIR/runs.csv ...
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def _f(v: str) -> float:
    try:
        return float(v)
    except ValueError:
        return math.nan


def load(path: Path) -> dict[tuple[str, str, float], dict[str, str]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return {(r["family"], r["condition"], float(r["altitude_m"])): r for r in rows
            if r.get("path", "online") == "online"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUNS.CSV")
    a = ap.parse_args(argv)
    grids = {}
    for spec in a.runs:
        label, _, p = spec.partition("=")
        if not p or not Path(p).exists():
            print(f"seabed_compare: {spec!r} is not LABEL=an existing runs.csv", file=sys.stderr)
            return 2
        grids[label] = load(Path(p))
    labels = list(grids)
    keys = sorted(set.intersection(*(set(g) for g in grids.values())))
    fams = sorted({k[0] for k in keys})
    alts = sorted({k[2] for k in keys})
    L = ["# The seabed study before and after issue 27", "",
         "Each grid: `tools/seabed_study.py` (families x the five sensor conditions x set-points, "
         "210 s, compiled engine). Per family and set-point over the conditions: collisions, the "
         "lowest true altitude, the largest RMS altitude error after the approach, and the "
         "runs that engaged STEEP or CLOSE.", "",
         "| family | set-point [m] | " + " | ".join(
             f"{lab}: hits / min alt [m] / worst RMS [m] / STEEP+CLOSE runs" for lab in labels)
         + " |", "|---|---|" + "---|" * len(labels)]
    tot = {lab: [0, math.inf, 0.0, 0, 0] for lab in labels}
    for f in fams:
        for alt in alts:
            cells = []
            for lab in labels:
                rs = [grids[lab][k] for k in keys if k[0] == f and k[2] == alt]
                hits = sum(int(_f(r["collisions"]) > 0) for r in rs)
                mn = min(_f(r["min_altitude_all_m"]) for r in rs)
                rms = max((_f(r["altitude_error_rms_m"]) for r in rs
                           if not math.isnan(_f(r["altitude_error_rms_m"]))), default=math.nan)
                eng = sum(int(_f(r["mode_STEEP_s"]) > 0 or _f(r["mode_CLOSE_s"]) > 0)
                          for r in rs)
                t = tot[lab]
                t[0] += hits
                t[1] = min(t[1], mn / alt)
                t[2] = max(t[2], rms) if not math.isnan(rms) else t[2]
                t[3] += eng
                t[4] += len(rs)
                cells.append(f"{hits} / {mn:.2f} / {rms:.3f} / {eng}")
            L.append(f"| {f} | {alt:g} | " + " | ".join(cells) + " |")
    L += ["", "| totals | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels),
          "| runs | " + " | ".join(str(tot[lab][4]) for lab in labels) + " |",
          "| collisions | " + " | ".join(str(tot[lab][0]) for lab in labels) + " |",
          "| lowest altitude / set-point | " + " | ".join(
              f"{tot[lab][1]:.2f}" for lab in labels) + " |",
          "| worst RMS after the approach [m] | " + " | ".join(
              f"{tot[lab][2]:.3f}" for lab in labels) + " |",
          "| runs with STEEP or CLOSE | " + " | ".join(str(tot[lab][3]) for lab in labels)
          + " |", ""]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(L) + "\n")
    print("\n".join(L))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
