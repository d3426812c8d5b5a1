#!/usr/bin/env python3
"""Benchmark of the C core beside the Python core.

Prints, for the saturated controller (default parameters = the field preset, 27 rules):
  * ns per step of the C core on the host (firmware_c/build/bench_double, median of repeats),
  * us per step of the Python core in the same run (same synthetic inputs), and the ratio,
  * instructions per step of the C core from valgrind --tool=callgrind (difference of two run
    lengths, so start-up is excluded),
  * the Cortex-M4F figures of `make m4-report` (flash = text + data, static RAM = data + bss of
    a minimal image holding one config and one state, worst stack chain).
Goals: < 1 us per step on the host and under 10,000 instructions per step (issue 26); M4 under
16 KiB flash and 4 KiB RAM.

    python tools/bench_c.py [--steps 200000] [--repeats 7] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FW = ROOT / "firmware_c"
#: instructions per step of the field preset's saturated step (issue 26)
INSTR_GOAL = 10_000


def make(*targets: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(FW), *targets], capture_output=True, text=True)


def c_ns_per_step(steps: int, repeats: int) -> list[float]:
    r = subprocess.run([str(FW / "build" / "bench_double"), str(steps), str(repeats)],
                       capture_output=True, text=True, check=True)
    return [float(m) for m in re.findall(r"ns_per_step ([0-9.]+)", r.stdout)]


def py_us_per_step(steps: int, repeats: int) -> list[float]:
    from autopilot import core
    from autopilot.params import Params

    cfg = core.make_config(Params())
    out = []
    for _ in range(repeats):
        st = core.initial_state(cfg)
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * 0.005
            m = core.Measurement(
                t, -4.0 + 1.25 * t, 15.0 + 5.0 * (1.0 - math.exp(-0.2 * t)) + 0.1 * math.sin(0.3 * t),
                0.1 * math.sin(0.2 * t), 1.25, 0.02 * math.cos(0.2 * t), 0.02 * math.cos(0.2 * t))
            st, _ = core.step(cfg, st, m)
        out.append((time.perf_counter() - t0) / steps * 1e6)
    return out


def callgrind_instr(steps: int) -> int | None:
    exe = FW / "build" / "bench_double"
    r = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                        str(exe), str(steps), "1"], capture_output=True, text=True)
    m = re.search(r"Collected\s*:\s*(\d+)", r.stderr)
    return int(m.group(1)) if m else None


def m4_figures() -> dict | None:
    r = make("m4-report")
    if r.returncode != 0 or "SKIP" in r.stdout:
        print("M4: " + (r.stdout.strip().splitlines() or ["make m4-report failed"])[-1])
        return None
    out = r.stdout
    m = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+\S*auv_m4\.elf", out, re.M)
    core_m = re.search(r"^\s*(\d+)\s+(\d+)\s+(\d+)\s+\d+\s+[0-9a-f]+\s+\S*auvcore_m4\.o", out, re.M)
    chain = re.search(r"worst (\d+) bytes", out)
    maxf = re.search(r"max frame: (\d+) bytes \((.*)\)", out)
    fig = {}
    if core_m:
        fig["core_text"], fig["core_data"], fig["core_bss"] = map(int, core_m.groups())
    if m:
        text, data, bss = map(int, m.groups())
        fig.update(image_text=text, image_data=data, image_bss=bss, flash=text + data,
                   static_ram=data + bss)
    if chain:
        fig["stack_chain"] = int(chain.group(1))
    if maxf:
        fig["max_frame"] = int(maxf.group(1))
        fig["max_frame_fn"] = maxf.group(2).rsplit(":", 1)[-1]
    return fig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="C core benchmark")
    ap.add_argument("--steps", type=int, default=200000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--py-steps", type=int, default=4000)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    r = make("bench")
    if r.returncode != 0:
        print("cannot build the C bench:\n" + r.stdout + r.stderr, file=sys.stderr)
        return 1
    res: dict = {}
    ns = c_ns_per_step(a.steps, a.repeats)
    res["c_ns_per_step"] = statistics.median(ns)
    us = py_us_per_step(a.py_steps, max(3, a.repeats // 2))
    res["py_us_per_step"] = statistics.median(us)
    res["ratio"] = res["py_us_per_step"] * 1e3 / res["c_ns_per_step"]
    print(f"C core (host, double, saturated, 27 rules): {res['c_ns_per_step']:.1f} ns/step "
          f"(median of {len(ns)}: {', '.join(f'{v:.0f}' for v in ns)})  goal < 1000 ns: "
          f"{'met' if res['c_ns_per_step'] < 1000 else 'NOT met'}")
    print(f"Python core (same run):                     {res['py_us_per_step']:.2f} us/step "
          f"(median of {len(us)})")
    print(f"ratio Python / C:                           {res['ratio']:.0f}x")
    if shutil.which("valgrind"):
        n1, n2 = 2000, 12000
        i1, i2 = callgrind_instr(n1), callgrind_instr(n2)
        if i1 is not None and i2 is not None:
            res["callgrind_instr_per_step"] = (i2 - i1) / (n2 - n1)
            n = res["callgrind_instr_per_step"]
            print(f"callgrind: {n:.0f} instructions/step (({i2} - {i1}) / {n2 - n1}, libm "
                  f"included)  goal < {INSTR_GOAL}: {'met' if n < INSTR_GOAL else 'NOT met'}")
        else:
            print("callgrind: could not parse valgrind output")
    else:
        print("callgrind: SKIP, valgrind not installed (firmware_c/setup.sh installs it)")
    fig = m4_figures()
    if fig:
        res["m4"] = fig
        print(f"Cortex-M4F core object: text {fig.get('core_text')} B, data {fig.get('core_data')}"
              f" B, bss {fig.get('core_bss')} B (libm not linked)")
        print(f"Cortex-M4F image (core + newlib libm + minimal main): text {fig['image_text']} B, "
              f"data {fig['image_data']} B, bss {fig['image_bss']} B -> flash "
              f"{fig['flash']} B ({'under' if fig['flash'] < 16384 else 'OVER'} 16 KiB), static "
              f"RAM {fig['static_ram']} B")
        ram = fig["static_ram"] + fig.get("stack_chain", 0)
        print(f"  max stack frame {fig.get('max_frame')} B ({fig.get('max_frame_fn')}), worst "
              f"chain {fig.get('stack_chain')} B + libm; RAM total ~{ram} B "
              f"({'under' if ram < 4096 else 'OVER'} 4 KiB; auv_state alone is 3128 B with "
              f"AUV_MAX_RULES = 256)")
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
