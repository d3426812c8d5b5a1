"""``auv-sim``: the in-process closed-loop simulator (core + plant in one process).

    auv-sim run --controller saturated --initial=-4,15,0 --duration 60 --out DIR
    auv-sim paper --out DIR

Bad input (unknown controller, a non-finite or out-of-range initial state or parameter, a
missing vehicle file) gives a one-line error on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath

from autopilot import scenario
from autopilot.params import ParamError
from autopilot.scenario import Scenario, add_scenario_args
from autopilot.vehicle import VehicleError, load_vehicle

from .closed_loop import RunSpec, run, write_outputs
from .plant import PlantError
from .sensors import SensorModel

__all__ = ["main", "scenario_from_args", "spec_from_scenario", "settle_text", "UsageError"]

log = logging.getLogger("auv-sim")


class UsageError(ValueError):
    """A command-line value is invalid."""


def spec_from_scenario(sc: Scenario) -> RunSpec:
    """The in-process run of a scenario (sensor model, servo model, the vehicle loaded), with
    the initial state checked against the plant's bounds. Raises ScenarioError, ParamError,
    VehicleError, PlantError."""
    vehicle = sc.load_vehicle() if sc.vehicle else None
    sensors = None
    if sc.sensor_noise != 0.0 or sc.sensor_seed != 0:
        sensors = SensorModel(noise_scale=sc.sensor_noise, seed=sc.sensor_seed,
                              kind=sc.sensor_noise_model)
    spec = RunSpec(
        controller=sc.controller,
        initial=sc.initial,
        duration_s=sc.duration_s,
        params=sc.core_params(),
        vehicle=vehicle,
        disturbance=sc.disturbance,
        fin_limit=sc.fin_limit,
        sensors=sensors,
        fin_rate_limit=math.radians(sc.fin_rate_limit_deg_s),
    )
    if sc.servo:
        from .servo_node import ServoConfig

        veh = vehicle or load_vehicle()
        spec.servo = ServoConfig(lambda_s=veh.lambda_s, limit_deg=math.degrees(veh.fin_max_rad),
                                 rate_limit_dps=sc.fin_rate_limit_deg_s)
    from .plant import Plant

    Plant(vehicle or load_vehicle(), disturbance_scale=sc.disturbance).initial(*sc.initial)
    return spec


def scenario_from_args(a: argparse.Namespace) -> RunSpec:
    """The in-process run of the command line's scenario (see :func:`spec_from_scenario`)."""
    sc = scenario.scenario_from_args(a)
    if sc.duration_s <= 0:
        raise UsageError(f"--duration must be in (0, 86400] s, got {sc.duration_s}")
    return spec_from_scenario(sc)


def settle_text(s: dict) -> str:
    """The settle time of a summary as printed: "18.85 s", "never", and the measured one beside
    it when the figures are on the true state and the two differ."""
    def fmt(v: float | None) -> str:
        return "never" if v is None else f"{v:.2f} s"

    out = fmt(s.get("settle_time_s"))
    if s.get("error_basis", "measured") != "measured" and \
            s.get("settle_time_measured_s") != s.get("settle_time_s"):
        out += f" (true state; measured {fmt(s.get('settle_time_measured_s'))})"
    return out


def _cmd_run(a: argparse.Namespace) -> int:
    sc = scenario_from_args(a)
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
    return 0


def _cmd_paper(a: argparse.Namespace) -> int:
    from .paper import reproduce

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
    r.add_argument("--c-real", choices=("double", "float"), default="double")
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
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input)."""
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (UsageError, ParamError, VehicleError, PlantError, ValueError) as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"auv-sim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

