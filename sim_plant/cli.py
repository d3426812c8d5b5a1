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

from autopilot.core import CONTROLLERS
from autopilot.params import ParamError, parse_assignment
from autopilot.vehicle import VehicleError, load_vehicle

from .closed_loop import Scenario, run, write_outputs
from .plant import PlantError
from .sensors import SensorModel

__all__ = ["main", "add_scenario_args", "scenario_from_args", "parse_initial", "UsageError"]

log = logging.getLogger("auv-sim")


class UsageError(ValueError):
    """A command-line value is invalid."""


def parse_initial(text: str) -> tuple[float, float, float]:
    """Parse ``x,z,theta`` [m, m, rad]. Raises UsageError on anything but three finite numbers."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 3:
        raise UsageError(f"--initial expects x,z,theta (3 numbers), got {text!r}")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise UsageError(f"--initial expects numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"--initial values must be finite, got {text!r}")
    return vals  # type: ignore[return-value]


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The options that define a scenario (shared by auv-sim, auv-plant, auv-sil)."""
    p.add_argument("--controller", default="saturated", help=f"one of {', '.join(CONTROLLERS)}")
    p.add_argument("--initial", default="-4,15,0", help="x,z,theta [m,m,rad]; Case I: -4,15,0")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    p.add_argument("--rate", type=float, default=None, help="control rate [Hz] (CTRL_RATE_HZ)")
    p.add_argument("--vehicle", default=None, help="vehicle coefficient file (TOML)")
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="set a parameter of the table (repeatable), e.g. --param GUID_K1=2.0",
    )
    p.add_argument("--disturbance", type=float, default=1.0, help="scale of (39); 0 = off")
    p.add_argument("--sensor-noise", type=float, default=0.0,
                   help="scale of the typical navigation noise (sim_plant.sensors); 0 = exact")
    p.add_argument("--sensor-seed", type=int, default=0, help="seed of the sensor noise")
    p.add_argument("--fin-rate-limit", type=float, default=math.inf,
                   help="servo slew limit [deg/s] (default: none)")
    p.add_argument("--servo", action="store_true",
                   help="the fin is the CAN servo: its model and the protocol's 0.01 deg grid "
                   "(in process for auv-sim; auv-servo on CAN for auv-sil)")
    p.add_argument(
        "--no-fin-limit", action="store_true",
        help="apply commands beyond the mechanical fin limit (ideal fin, as the paper's benchmarks)",
    )


def scenario_from_args(a: argparse.Namespace) -> Scenario:
    """Build and validate a Scenario. Raises UsageError, ParamError, VehicleError, PlantError."""
    if a.controller not in CONTROLLERS:
        raise UsageError(
            f"unknown controller {a.controller!r}; choose one of {', '.join(CONTROLLERS)}"
        )
    params = parse_assignment(a.param)
    if a.rate is not None:
        params.update(parse_assignment([f"CTRL_RATE_HZ={a.rate}"]))
    if not math.isfinite(a.duration) or not 0 < a.duration <= 86400:
        raise UsageError(f"--duration must be in (0, 86400] s, got {a.duration}")
    if not math.isfinite(a.disturbance) or not 0 <= a.disturbance <= 100:
        raise UsageError(f"--disturbance must be in [0, 100], got {a.disturbance}")
    vehicle = load_vehicle(a.vehicle) if a.vehicle else None
    if not (a.fin_rate_limit > 0):
        raise UsageError(f"--fin-rate-limit must be positive, got {a.fin_rate_limit}")
    sensors = None
    if a.sensor_noise != 0.0 or a.sensor_seed != 0:
        sensors = SensorModel(noise_scale=a.sensor_noise, seed=a.sensor_seed)
    sc = Scenario(
        controller=a.controller,
        initial=parse_initial(a.initial),
        duration_s=a.duration,
        params=params,
        vehicle=vehicle,
        disturbance=a.disturbance,
        fin_limit=not a.no_fin_limit,
        sensors=sensors,
        fin_rate_limit=math.radians(a.fin_rate_limit),
    )
    if getattr(a, "servo", False):
        from .servo_node import ServoConfig

        veh = vehicle or load_vehicle()
        sc.servo = ServoConfig(lambda_s=veh.lambda_s, limit_deg=math.degrees(veh.fin_max_rad),
                               rate_limit_dps=a.fin_rate_limit)
    # Validate the initial state and parameters now, for a clean one-line error.
    from autopilot.params import Params

    from .plant import Plant

    Params(params)
    Plant(vehicle or load_vehicle(), disturbance_scale=a.disturbance).initial(*sc.initial)
    return sc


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
    settle = "never" if s["settle_time_s"] is None else f"{s['settle_time_s']:.2f} s"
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

