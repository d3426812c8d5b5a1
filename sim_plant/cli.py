"""``auv-sim``: the in-process closed-loop simulator (core + plant in one process).

    auv-sim run --controller saturated --initial=-4,15,0 --duration 60 --out DIR
    auv-sim run --seabed paper --altitude 5 --range-model ardusub --out DIR
    auv-sim paper --out DIR

With ``--seabed`` the plant flies over a seabed (contact ends the run as a collision) with the
down-looking range sensors (``--range-*``, :mod:`sim_plant.models.rangers`); ``--altitude M`` turns
bottom following on (without it the known path is flown over the seabed, for comparison) and
needs ``--seabed``: the simulated sensors need one.

Bad input (unknown controller, a non-finite or out-of-range initial state or parameter, a
missing vehicle file) gives a one-line error on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot.params import ParamError
from autopilot.vehicle import VehicleError

from . import scenario
from .closed_loop import run, write_outputs
from .models.plant import PlantError
from .run_spec import (  # re-exported: auv-sil and auv-plant read scenarios the same way
    UsageError,
    rangers_of,
    run_spec_of,
    scenario_from_args,
    scenario_warnings,
    seabed_of,
    spec_from_scenario,
)
from .scenario import add_scenario_args
from .summary_text import bottom_text, failsafe_line, settle_text

__all__ = ["main", "scenario_from_args", "spec_from_scenario", "settle_text", "UsageError",
           "seabed_of", "rangers_of", "bottom_text"]

log = logging.getLogger("auv-sim")


def _cmd_run(a: argparse.Namespace) -> int:
    from autopilot.runtime.recorder import check_not_source

    check_not_source(a.out, "--out", extra=(FsPath(__file__).resolve().parent,))  # ValueError
    scen = scenario.scenario_from_args(a)  # read once: warned about, then flown
    if scen.model == "6dof":
        return _run3(a, scen)
    for w in scenario_warnings(scen):
        print(f"auv-sim: warning: {w}", file=sys.stderr)
    sc = run_spec_of(scen)
    sc.supervise = not a.no_supervisor  # the product flies with its failsafe supervisor
    if a.core == "c":
        from autopilot.ccore import make_c_step

        sc.step_fn = lambda cfg: make_c_step(cfg, real=a.c_real)
    if a.link_encoding == "float32":
        from .link import float32_command, float32_measurement

        sc.encode = float32_measurement
        sc.encode_cmd = float32_command
    res = run(sc)
    d = write_outputs(res, a.out)
    s = res.summary
    settle = settle_text(s)
    print(
        f"{sc.controller}: {s['steps']} steps at {s['rate_hz']:g} Hz, settle {settle}, "
        f"max |delta_c| {s['max_abs_delta_c_deg']:.4g} deg, IAE(z_e) {s['iae_z_e']:.3f} m s, "
        f"final z_e {s['final_z_e']:.2e} m, finite {s['finite']} -> {d}"
    )
    if sc.supervise:  # as auv-sil prints it: every trigger and recovery, or none
        print(failsafe_line({"failsafe": {"events": s.get("failsafe_events", [])}}))
    bt = bottom_text(s)
    if bt:
        print(bt)
    if a.plots:
        from autopilot.params import Params

        from .plots import PLOTS_NEED_SIM, plot_run

        alt = Params(dict(sc.params)).sb_alt_m if "altitude_error_rms_m" in s else None
        try:
            files = plot_run(res.data, d, sc.path, title=f"{sc.controller}:", alt_set=alt)
        except ImportError:  # a flight-only install (no sim extra): the run is written already
            print(f"auv-sim: {PLOTS_NEED_SIM}", file=sys.stderr)
            return 0
        print("plots: " + ", ".join(f.name for f in files))
    return 0


def _run3(a: argparse.Namespace, scen: scenario.Scenario) -> int:
    """``auv-sim run --model 6dof``: the 3-D closed loop (sim_plant.closed_loop3)."""
    from .closed_loop3 import run3, write_outputs3
    from .run_spec import spec3_from_scenario
    from .summary_text import lateral_text

    if a.link_encoding != "none":
        raise UsageError("--link-encoding is 2-D only (the 3-D link is the SIL's ODOMETRY)")
    sc = spec3_from_scenario(scen)
    sc.supervise = not a.no_supervisor
    if a.core == "c":
        from autopilot.ccore import make_c_step

        sc.step_fn = lambda cfg: make_c_step(cfg, real=a.c_real)
    res = run3(sc)
    s = res.summary
    plots_ok = True
    try:
        d = write_outputs3(res, a.out, plots=a.plots)
    except ImportError:  # a flight-only install: write the run without the figures
        from .plots import PLOTS_NEED_SIM

        d = write_outputs3(res, a.out)
        print(f"auv-sim: {PLOTS_NEED_SIM}", file=sys.stderr)
        plots_ok = False
    print(f"{sc.controller} 6dof: {s['steps']} steps at {s['rate_hz']:g} Hz over "
          f"{s['path_length_m']:.1f} m of path, settle {settle_text(s)}, "
          f"finite {s['finite']} -> {d}")
    print(lateral_text(s))
    if sc.supervise:
        print(failsafe_line({"failsafe": {"events": s.get("failsafe_events", [])}}))
    bt = bottom_text(s)
    if bt:
        print(bt)
    if a.plots and plots_ok:
        print("plots: map.png, view3d.png, altitude_along_track.png, fins3d.png")
    return 0


def _cmd_paper(a: argparse.Namespace) -> int:
    from .studies.paper import reproduce

    report = reproduce(FsPath(a.out), rate_hz=a.rate)
    print(report.read_text().split("\n## ")[1].strip() if a.quiet else report.read_text())
    print(f"report: {report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auv-sim", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly one scenario, write DIR/log.csv and DIR/summary.json")
    add_scenario_args(r)
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--core", choices=("python", "c"), default="python", help="core to fly")
    r.add_argument("--plots", action="store_true",
                   help="also write path.png, errors.png, fin.png (and seabed.png over a seabed)")
    r.add_argument("--c-real", choices=("double", "float"), default="double")
    r.add_argument("--no-supervisor", action="store_true",
                   help="fly the bare law, without the failsafe supervisor (the paper's "
                        "benchmarks; the product, auv-sil and auv-autopilot, always supervise)")
    r.add_argument(
        "--link-encoding", choices=("none", "float32"), default="none",
        help="pass measurements and commands through the MAVLink link's float32 fields",
    )
    r.set_defaults(func=_cmd_run)
    q = sub.add_parser("paper", help="reproduce the paper's Section IV: figures and report.md")
    q.add_argument("--out", required=True)
    q.add_argument("--rate", type=float, default=None, help="control rate [Hz]")
    q.add_argument("--quiet", action="store_true", help="print only the claims section")
    q.set_defaults(func=_cmd_paper)
    # (main() hands `auv-sim seabed ...` to the study's own parser; listed here for --help)
    sub.add_parser("seabed", help="the bottom-following study over seabed families x sensor "
                   "conditions x set-points (docs/seabed/report.md; auv-sim seabed --help)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input)."""
    from autopilot.runtime.safe_io import set_prog

    set_prog("auv-sim")
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["seabed"]:  # the study has its own options (auv-sim seabed --help)
        from .studies.seabed_study import main as study_main

        return int(study_main(argv[1:]))
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (UsageError, ParamError, VehicleError, PlantError, ValueError) as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # auv-sim paper's figures in a flight-only install
        if "matplotlib" not in str(exc):
            raise
        from .plots import PLOTS_NEED_SIM

        print(f"auv-sim: error: {args.cmd}: {PLOTS_NEED_SIM.split(';')[0]} ({exc})",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

