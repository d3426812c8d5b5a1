#!/usr/bin/env python3
"""The firmware on the target against the host's float build: Case I and the four Case II
states flown by ``auv-sil --autopilot pil`` (the C core as firmware in QEMU mps2-an386, newlib's
libm, lockstep against ``auv-plant``) and in process by the host's float build through the same
link encoding (``auv-sim run --core c --c-real float --link-encoding float32``, glibc's libm).

    .venv/bin/python tools/pil_equivalence.py [--duration 60] [--out out/pil_equivalence]

Prints one row per state: the settle times, peak commands and IAE(z_e) of both and their
differences, the largest depth and command differences along the run, the first step at which
the commands differ and the share of steps whose commands are bit-identical. The tolerance the
tests hold (tests/c/test_pil.py, docs/pil.md): settle within 0.05 s, peak command and IAE within
1 %, depth within 0.02 m.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent

from autopilot.ccore import make_c_step  # noqa: E402
from autopilot.record import LOG_COLUMNS, read_log_csv  # noqa: E402
from sim_plant.closed_loop import RunResult, RunSpec, run  # noqa: E402
from sim_plant.link import link_scenario  # noqa: E402
from sim_plant.studies.paper import CASE_II_STATES  # noqa: E402

STATES = {"case1": (-4.0, 15.0, 0.0),
          **{f"case2_state{i}": s for i, s in enumerate(CASE_II_STATES, 1)}}
#: the tolerance (tests/c/test_pil.py): settle [s], peak command and IAE [share], depth [m]
TOL = {"settle_s": 0.05, "peak_share": 0.01, "iae_share": 0.01, "depth_m": 0.02}
_C = {n: i for i, n in enumerate(LOG_COLUMNS)}


def host_float(initial, duration_s: float) -> RunResult:
    """The host's float build flown in process through the link's float32 encoding."""
    spec = RunSpec(controller="saturated", initial=tuple(initial), duration_s=duration_s,
                   step_fn=lambda cfg: make_c_step(cfg, real="float"))
    return run(link_scenario(spec))


def fly_pil(out: Path, initial, duration_s: float, epoch: str = "1767225600",
            timeout_s: float | None = None) -> subprocess.CompletedProcess:
    """``auv-sil --autopilot pil`` of one state into ``out``."""
    return subprocess.run(
        [sys.executable, "-m", "sim_plant.processes.sil", "--autopilot=pil", "--controller=saturated",
         "--initial=" + ",".join(repr(float(v)) for v in initial),
         f"--duration={duration_s!r}", f"--out={out}", "--no-plots", "--quiet"],
        capture_output=True, text=True,
        timeout=timeout_s if timeout_s is not None else 120.0 + 12.0 * duration_s,
        env=dict(os.environ, SOURCE_DATE_EPOCH=epoch))


def compare(pil_summary: dict, pil_rows: np.ndarray, ref: RunResult) -> dict:
    """The figures of one state (see the module doc) and whether they are within TOL."""
    r = ref.summary
    s = pil_summary
    d = ref.data
    n = min(len(pil_rows), len(d))
    dz = np.abs(pil_rows[:n, _C["z"]] - d[:n, _C["z"]])
    dc = np.abs(pil_rows[:n, _C["delta_c"]] - d[:n, _C["delta_c"]])
    differ = np.flatnonzero(dc != 0.0)

    def rel(a, b):
        return abs(a - b) / abs(b) if b else abs(a - b)

    out = {
        "steps": (len(pil_rows), len(d)),
        "settle_s": (s.get("settle_time_s"), r.get("settle_time_s")),
        "peak_deg": (s["max_abs_delta_c_deg"], r["max_abs_delta_c_deg"]),
        "iae": (s["iae_z_e"], r["iae_z_e"]),
        "max_dz_m": float(dz.max()) if n else float("nan"),
        "max_ddelta_c_deg": float(np.degrees(dc.max())) if n else float("nan"),
        "first_differing_step": int(differ[0]) if differ.size else None,
        "identical_commands_share": float(np.mean(dc == 0.0)) if n else float("nan"),
    }
    st = out["settle_s"]
    # both settled within TOL of each other, or neither yet (a run shorter than the approach)
    settle_ok = (st[0] is None and st[1] is None) or (
        st[0] is not None and st[1] is not None and abs(st[0] - st[1]) <= TOL["settle_s"])
    out["ok"] = bool(
        out["steps"][0] == out["steps"][1] and settle_ok
        and rel(*out["peak_deg"]) <= TOL["peak_share"]
        and rel(*out["iae"]) <= TOL["iae_share"]
        and out["max_dz_m"] <= TOL["depth_m"])
    return out


def main(argv=None) -> int:
    import json

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds per state")
    p.add_argument("--out", default="out/pil_equivalence")
    a = p.parse_args(argv)
    out = Path(a.out)
    ok = True
    print("| state | settle PIL / host [s] | peak PIL / host [deg] | IAE PIL / host [m s] | "
          "max abs dz [m] | max abs d delta_c [deg] | first differing step | identical "
          "commands | within tolerance |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, s in STATES.items():
        r = fly_pil(out / name, s, a.duration)
        if r.returncode != 0:
            print(f"{name}: auv-sil --autopilot pil failed: {r.stderr.strip()}", file=sys.stderr)
            return 1
        summ = json.loads((out / name / "summary.json").read_text())
        _, rows = read_log_csv(out / name / "log.csv")
        c = compare(summ, rows, host_float(s, a.duration))
        ok &= c["ok"]
        st, pk, ia = c["settle_s"], c["peak_deg"], c["iae"]
        print(f"| {name} {s} | {st[0]} / {st[1]} | {pk[0]:.4f} / {pk[1]:.4f} | "
              f"{ia[0]:.4f} / {ia[1]:.4f} | {c['max_dz_m']:.2e} | {c['max_ddelta_c_deg']:.2e} | "
              f"{c['first_differing_step']} | {100 * c['identical_commands_share']:.1f} % | "
              f"{'yes' if c['ok'] else 'NO'} |")
    print(f"tolerance: {TOL}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
