#!/usr/bin/env python3
"""Packet-loss sweep of the SIL in real time: Case I, the saturated controller, ``--clock
realtime``, a share of the UDP datagrams dropped in both directions (plant -> autopilot samples
and autopilot -> plant commands), one run per drop rate; prints a Markdown table.

    .venv/bin/python tools/loss_sweep.py [--drops 0,0.1,0.3,0.5] [--duration 60] [--out DIR]
                                         [--seed 1] [--servo]

Converged = the run settles (summary settle_time_s: |z_e| < 0.05 m and |v_e| < 1 deg to the end,
held for at least 5 s).
The runs are sequential (each is real time: about ``duration`` s of wall time apiece).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path


def run_one(drop: float, a: argparse.Namespace) -> dict:
    out = Path(a.out) / f"drop{int(round(drop * 100)):02d}"
    argv = [sys.executable, "-m", "sim_plant.processes.sil", "--controller=saturated", "--initial=-4,15,0",
            f"--duration={a.duration}", "--clock=realtime", "--no-plots", "--quiet",
            f"--out={out}", f"--fault-seed={a.seed}"]
    if drop > 0:
        argv.append(f"--udp-drop={drop}")
    if a.servo:
        argv.append("--servo")
        if drop > 0:
            argv.append(f"--can-drop={drop}")
    r = subprocess.run(argv, capture_output=True, text=True, timeout=a.duration * 3 + 60)
    if r.returncode != 0:
        return {"drop": drop, "error": (r.stderr.strip().splitlines() or ["?"])[-1]}
    s = json.loads((out / "summary.json").read_text())
    rt = s.get("realtime", {})
    f = s.get("faults") or {}
    sent = lambda side: ((f.get(side) or {}).get("udp_sent") or {})  # noqa: E731
    ap, pl = sent("autopilot"), sent("plant")
    return {"drop": drop, "settle": s.get("settle_time_s"), "final_z_e": s["final_z_e"],
            "final_v_e_deg": s["final_v_e"] * 57.29577951308232, "iae": s["iae_z_e"],
            "max_dc": s["max_abs_delta_c_deg"], "steps": s["steps"],
            "ticks_without_new_sample": rt.get("ticks_without_new_sample"),
            "dropped": (pl.get("dropped", 0), ap.get("dropped", 0)),
            "overruns": rt.get("overruns")}


def table(rows: list[dict]) -> str:
    lines = ["| drop (each way) | settle [s] | final z_e [m] | final v_e [deg] | IAE(z_e) [m s] | "
             "steps | ticks without a new sample | datagrams dropped (plant, autopilot) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['drop']:.0%} | run failed: {r['error']} |||||||")
            continue
        st = "never" if r["settle"] is None else f"{r['settle']:.2f}"
        lines.append(f"| {r['drop']:.0%} | {st} | {r['final_z_e']:.2e} | {r['final_v_e_deg']:.3f} "
                     f"| {r['iae']:.3f} | {r['steps']} | {r['ticks_without_new_sample']} | "
                     f"{r['dropped'][0]}, {r['dropped'][1]} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--drops", default="0,0.1,0.3,0.5")
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--out", default="out/loss_sweep")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--servo", action="store_true", help="fin on CAN too (needs vcan0)")
    a = p.parse_args(argv)
    rows = []
    for d in (float(v) for v in a.drops.split(",")):
        rows.append(run_one(d, a))
        print(f"drop {d:.0%}: {rows[-1]}", file=sys.stderr, flush=True)
    print(table(rows))
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "sweep.json").write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
