#!/usr/bin/env python3
"""Fingerprints of lockstep logs, to prove that a refactor changed no behaviour.

    python tools/golden_logs.py --write tests/vectors/golden_logs.json   # record (before)
    python tools/golden_logs.py --check tests/vectors/golden_logs.json   # compare (after)
    python tools/golden_logs.py --check FILE --only sim_case1,sil_case1  # a subset

Each scenario is flown through the public commands (``auv-sim run``, ``auv-sil``), so the
fingerprints do not depend on any internal API; the SHA-256 of every ``log.csv`` (and of the
SIL's ``.tlog`` files) is recorded. ``--check`` exits 1 and names the files that differ.
Scenarios marked ``vcan`` need ``tools/with-vcan`` (real SocketCAN) and are run through it.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

#: name -> (command, args, files to fingerprint, needs vcan)
SCENARIOS: dict[str, tuple[str, list[str], list[str], bool]] = {
    "sim_case1": ("auv-sim", ["run", "--controller", "saturated", "--initial=-4,15,0",
                              "--duration", "8"], ["log.csv"], False),
    "sim_case1_paper": ("auv-sim", ["run", "--preset", "paper", "--controller", "saturated",
                                    "--initial=-4,15,0", "--duration", "8"], ["log.csv"], False),
    "sim_noise_servo_f32": ("auv-sim", ["run", "--initial=-2,18,0.3", "--duration", "6",
                                        "--sensor-noise", "1", "--sensor-seed", "3", "--servo",
                                        "--link-encoding", "float32"], ["log.csv"], False),
    "sim_unsat_rate": ("auv-sim", ["run", "--controller", "unsaturated", "--rate", "400",
                                   "--initial=-4,15,0", "--duration", "4", "--no-fin-limit",
                                   "--no-supervisor"],  # the paper's benchmark: the bare law
                       ["log.csv"], False),
    "sim_backstepping": ("auv-sim", ["run", "--controller", "backstepping", "--initial=-4,15,0",
                                     "--duration", "4"], ["log.csv"], False),
    "sim_c_core": ("auv-sim", ["run", "--core", "c", "--initial=-4,15,0", "--duration", "4"],
                   ["log.csv"], False),
    "sil_case1": ("auv-sil", ["--controller", "saturated", "--initial=-4,15,0", "--duration", "6",
                              "--no-plots", "--quiet"],
                  ["log.csv", "autopilot/log.csv", "plant/plant.csv", "autopilot/autopilot.tlog",
                   "plant/plant.tlog"], False),
    "sil_faults": ("auv-sil", ["--initial=-4,15,0", "--duration", "5", "--udp-drop", "0.05",
                               "--fault-seed", "2", "--nan-window", "2,2.5", "--no-plots",
                               "--quiet"],
                   ["autopilot/log.csv"], False),
    "sil_servo": ("auv-sil", ["--servo", "--initial=-4,15,0", "--duration", "5", "--no-plots",
                              "--quiet"],
                  ["log.csv", "autopilot/log.csv", "plant/plant.csv"], True),
}


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.exists() else "missing"


def fly(name: str) -> dict[str, str]:
    cmd, args, files, vcan = SCENARIOS[name]
    with tempfile.TemporaryDirectory(prefix=f"golden-{name}-") as d:
        argv = [str(BIN / cmd), *args, "--out", d]
        if vcan:
            argv = [str(ROOT / "tools" / "with-vcan"), *argv]
        # tlog epoch 0: the SIL tlogs stamped with the simulated time alone, as recorded
        env = dict(os.environ, PYTHONHASHSEED="0", SOURCE_DATE_EPOCH="0")
        r = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
        if r.returncode != 0:
            raise RuntimeError(f"{name}: {' '.join(argv)} exited {r.returncode}: "
                               f"{(r.stderr or r.stdout).strip().splitlines()[-1:]}")
        return {f: sha(Path(d) / f) for f in files}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="FILE")
    g.add_argument("--check", metavar="FILE")
    p.add_argument("--only", default=None, help="comma-separated scenario names")
    a = p.parse_args(argv)
    names = a.only.split(",") if a.only else list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        print(f"golden_logs: error: unknown scenarios {unknown}", file=sys.stderr)
        return 2
    got = {}
    for n in names:
        try:
            got[n] = fly(n)
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            print(f"golden_logs: error: {exc}", file=sys.stderr)
            return 1
        print(f"{n}: " + ", ".join(f"{f} {h[:12]}" for f, h in got[n].items()))
    if a.write:
        Path(a.write).write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        return 0
    want = json.loads(Path(a.check).read_text())
    bad = [f"{n}/{f}" for n in names for f, h in got[n].items() if want.get(n, {}).get(f) != h]
    if bad:
        print("golden_logs: differ from the recorded logs: " + ", ".join(bad), file=sys.stderr)
        return 1
    print(f"golden_logs: {sum(len(v) for v in got.values())} files identical")
    return 0


if __name__ == "__main__":
    sys.exit(main())
