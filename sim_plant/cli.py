"""``auv-sim``: the in-process closed-loop simulator (core + plant in one process).

    auv-sim run --controller saturated --initial=-4,15,0 --duration 60 --out DIR
    auv-sim run --seabed paper --altitude 5 --range-model ardusub --out DIR
    auv-sim paper --out DIR

With ``--seabed`` the plant flies over a seabed (contact ends the run as a collision) with the
down-looking range sensors (``--range-*``, :mod:`sim_plant.rangers`); ``--altitude M`` turns
bottom following on (without it the known path is flown over the seabed, for comparison) and
needs ``--seabed``: the simulated sensors need one.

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

__all__ = ["main", "scenario_from_args", "spec_from_scenario", "settle_text", "UsageError",
           "seabed_of", "rangers_of", "bottom_text"]

log = logging.getLogger("auv-sim")


class UsageError(ValueError):
    """A command-line value is invalid."""


def seabed_of(sc: Scenario):
    """The scenario's seabed (:func:`sim_plant.seabed.make_seabed`), or None. Raises
    ScenarioError with one line: an unknown name that is no file, a CSV file that does not
    parse (its first problem, and how many more)."""
    if sc.seabed is None:
        return None
    from .seabed import SEABED_NAMES, SeabedError, make_seabed

    name = sc.seabed.strip()
    is_name = name in SEABED_NAMES or name.startswith("slope")
    if not is_name and not FsPath(name).exists():
        raise scenario.ScenarioError(
            f"seabed {sc.seabed!r} is neither a seabed name ("
            f"{', '.join(n for n in SEABED_NAMES if not n.startswith('slope'))}, slopeN with N "
            "in (0, 45] deg) nor a file")
    try:
        return make_seabed(name, seed=sc.seabed_seed)
    except SeabedError as exc:
        lines = str(exc).splitlines() or ["invalid"]
        n = len(lines) - 1
        more = f" (and {n} more problem{'s' if n > 1 else ''})" if n else ""
        raise scenario.ScenarioError(f"seabed: {lines[0]}{more}") from None


#: [ranges] keys -> RangeSensorModel fields
_RANGE_FIELDS = {"noise": "noise_sd_m", "outliers": "outlier_rate_hz",
                 "outlier_mean": "outlier_mean_m", "outlier_sd": "outlier_sd_m",
                 "dropout": "dropout_p", "latency": "latency_s", "rate_alt": "rate_hz_alt",
                 "rate_dvl": "rate_hz_dvl", "seed": "seed", "lost": "lost",
                 "altimeter": "altimeter", "dvl_altitude": "dvl_altitude"}


def rangers_of(sc: Scenario):
    """The range sensor model of the scenario's ``[ranges]`` (the model's preset, the keys on
    top: :class:`sim_plant.rangers.RangeSensorModel`). Raises ScenarioError."""
    import dataclasses

    from . import rangers

    base = {"ideal": rangers.RangeSensorModel(), "ardusub": rangers.ARDUSUB_OUTLIERS,
            "altimeter": rangers.ALTIMETER_NOISE}[sc.ranges.get("model", "ideal")]
    kw = {}
    for k, v in sc.ranges.items():
        if k == "lost":
            kw["lost"] = tuple(tuple(w) for w in v)
        elif k != "model":
            kw[_RANGE_FIELDS[k]] = v
    try:
        return dataclasses.replace(base, **kw)
    except ValueError as exc:
        raise scenario.ScenarioError(f"ranges: {exc}") from None


def spec_from_scenario(sc: Scenario) -> RunSpec:
    """The in-process run of a scenario (sensor model, servo model, the seabed and the range
    sensors, the vehicle loaded), with the initial state checked against the plant's bounds.
    Bottom following (``altitude``, SB_ENABLE) and a ``[ranges]`` table need a seabed: the
    simulated sensors see one. Raises ScenarioError, ParamError, VehicleError, PlantError."""
    seabed = seabed_of(sc)
    if seabed is None and sc.bottom_following():
        raise scenario.ScenarioError(
            ("--altitude" if sc.altitude_m is not None else "SB_ENABLE = 1")
            + " needs --seabed (scenario key seabed): the simulated range sensors need a seabed")
    if seabed is None and sc.ranges:
        raise scenario.ScenarioError("the range sensor options ([ranges]) need --seabed "
                                     "(scenario key seabed)")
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
        seabed=seabed,
        rangers=rangers_of(sc) if seabed is not None else None,
    )
    if sc.servo:
        from .servo_node import ServoConfig

        veh = vehicle or load_vehicle()
        spec.servo = ServoConfig(lambda_s=veh.lambda_s, limit_deg=math.degrees(veh.fin_max_rad),
                                 rate_limit_dps=sc.fin_rate_limit_deg_s)
        spec.servo_protocol = sc.servo_protocol
    from .plant import Plant

    Plant(vehicle or load_vehicle(), disturbance_scale=sc.disturbance).initial(*sc.initial)
    if seabed is not None:
        from .seabed import contact

        x0, z0 = sc.initial[0], sc.initial[1]
        if contact(seabed, x0, z0):
            raise scenario.ScenarioError(
                f"the initial state (x = {x0:g} m, z = {z0:g} m) is on or below the seabed "
                f"{seabed.name} ({seabed.depth(x0):.2f} m there)")
    return spec


def scenario_warnings(sc: Scenario) -> list[str]:
    """The scenario's doubtful settings that still fly (issue #22 item 9), one line each: a
    range latency (``--range-latency``) at or beyond SB_MAX_AGE_S (every reading arrives STALE
    and is rejected: bottom following flies without a reading), an altitude set-point (SB_ALT_M)
    deeper than the water at the start (the path would be above the surface). Raises
    ScenarioError as :func:`spec_from_scenario` (a bad seabed or range table)."""
    out: list[str] = []
    if not sc.bottom_following():
        return out
    from autopilot.params import Params

    p = Params(dict(sc.core_params()))
    seabed = seabed_of(sc)
    if seabed is None:
        return out
    lat = rangers_of(sc).latency_s
    if lat >= p.sb_max_age_s:
        out.append(f"--range-latency {lat:g} s >= SB_MAX_AGE_S {p.sb_max_age_s:g} s: every "
                   "range reading arrives STALE and is rejected (bottom following flies on no "
                   "reading)")
    x0 = sc.initial[0]
    b0 = seabed.depth(x0)
    if p.sb_alt_m > b0:
        out.append(f"the altitude set-point {p.sb_alt_m:g} m (SB_ALT_M) is deeper than the "
                   f"water: the seabed {seabed.name} is {b0:.2f} m deep at the start (x = "
                   f"{x0:g} m), so the path is above the surface there")
    return out


def bottom_text(s: dict) -> str | None:
    """The bottom-following figures of a summary as printed (None without them)."""
    if "altitude_error_rms_m" not in s:
        return None

    def f(v, unit="m", fmt=".3f"):
        return "n/a" if v is None else f"{v:{fmt}} {unit}"

    modes = ", ".join(f"{k} {v:.2f} s" for k, v in (s.get("mode_time_s") or {}).items() if v)
    rej = s.get("outliers_rejected") or {}
    coll = s.get("collisions", 0)
    ct = s.get("collision_t_s")
    return (f"bottom ({s.get('altitude_basis', '?')} altitude, set-point "
            f"{s.get('altitude_setpoint_m', math.nan):g} m): altitude error settled within "
            f"+-0.25 m at {f(s.get('altitude_settle_s'), 's', '.2f').replace('n/a', 'never')}, RMS "
            f"{f(s.get('altitude_error_rms_m'))}, max {f(s.get('altitude_error_max_m'))} (from "
            f"{f(s.get('approach_end_s'), 's', '.2f')}), min altitude "
            f"{f(s.get('min_altitude_m'))} (whole run {f(s.get('min_altitude_all_m'))}), "
            f"collisions {coll}{f' at {ct:.3f} s' if ct is not None else ''}; modes "
            f"{modes or 'none'}; readings accepted {s.get('readings_accepted', 0)}, rejected "
            f"{sum(rej.values())} ({', '.join(f'{k} {v}' for k, v in rej.items() if v) or 'none'})")


def scenario_from_args(a: argparse.Namespace) -> RunSpec:
    """The in-process run of the command line's scenario (see :func:`spec_from_scenario`)."""
    sc = scenario.scenario_from_args(a)
    if sc.duration_s <= 0:
        raise UsageError(f"--duration must be in (0, 86400] s, got {sc.duration_s}")
    return spec_from_scenario(sc)


def settle_text(s: dict) -> str:
    """The settle time of a summary as printed: "18.85 s", "never", and the measured one beside
    it when the figures are on the true state and the two differ. For bottom following (the
    summary has the altitude figures) the altitude error's settle time (+-0.25 m): the path
    errors (7) of an online path that moves with the estimate are not the run's figure."""
    def fmt(v: float | None) -> str:
        return "never" if v is None else f"{v:.2f} s"

    if "altitude_settle_s" in s and s.get("sb_enable"):
        return f"{fmt(s.get('altitude_settle_s'))} (altitude within +-0.25 m)"

    out = fmt(s.get("settle_time_s"))
    if s.get("error_basis", "measured") != "measured" and \
            s.get("settle_time_measured_s") != s.get("settle_time_s"):
        out += f" (true state; measured {fmt(s.get('settle_time_measured_s'))})"
    return out


def _cmd_run(a: argparse.Namespace) -> int:
    from autopilot.runtime.recorder import check_not_source

    check_not_source(a.out, "--out", extra=(FsPath(__file__).resolve().parent,))  # ValueError
    for w in scenario_warnings(scenario.scenario_from_args(a)):
        print(f"auv-sim: warning: {w}", file=sys.stderr)
    sc = scenario_from_args(a)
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
        from .sil import failsafe_line

        print(failsafe_line({"failsafe": {"events": s.get("failsafe_events", [])}}))
    bt = bottom_text(s)
    if bt:
        print(bt)
    if a.plots:
        from autopilot.params import Params

        from .sil import PLOTS_NEED_SIM, plot_run

        alt = Params(dict(sc.params)).sb_alt_m if "altitude_error_rms_m" in s else None
        try:
            files = plot_run(res.data, d, sc.path, title=f"{sc.controller}:", alt_set=alt)
        except ImportError:  # a flight-only install (no sim extra): the run is written already
            print(f"auv-sim: {PLOTS_NEED_SIM}", file=sys.stderr)
            return 0
        print("plots: " + ", ".join(f.name for f in files))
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
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["seabed"]:  # the study has its own options (auv-sim seabed --help)
        from .seabed_study import main as study_main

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
        from .sil import PLOTS_NEED_SIM

        print(f"auv-sim: error: {args.cmd}: {PLOTS_NEED_SIM.split(';')[0]} ({exc})",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

