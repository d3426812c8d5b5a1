"""``auv-autopilot``: the autopilot core behind MAVLink/UDP (plant link + ground-station link).

    auv-autopilot [scenario options] [--clock lockstep|realtime] [--arm]
                  [--plant-port 14560] [--gcs-port 14550] [--gcs-target HOST:PORT]
                  [--sensor-timeout 0.5] [--timeout 5] [--out DIR] [--signing-key FILE]

The scenario options are those of ``auv-sim run`` (``--controller``, ``--param NAME=VALUE``,
``--rate``, ``--vehicle``, ``--disturbance``, ``--duration``; the initial state belongs to the
plant and is ignored here). Ports 0 bind any free port; ``--ready-file`` receives
``{"plant_port", "gcs_port", "pid"}`` once both are bound (what ``auv-sil`` waits for).
See :mod:`autopilot.runtime.node` for the clocks, arming and failsafe, and
:mod:`autopilot.runtime.gcs` for the ground-station messages.

Outputs in ``--out DIR``: ``log.csv`` and ``summary.json`` (as ``auv-sim run``, from the
autopilot's view, plus link counters, timing, events), ``autopilot.tlog`` (every message sent
and received on both ports). Exit status: 0 done, 2 bad usage, 3 plant stalled, 1 other.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Sequence

from autopilot import core
from autopilot.params import ParamError
from autopilot.vehicle import VehicleError

__all__ = ["main", "build_parser"]


class Stop(Exception):
    """A termination signal arrived."""


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    from sim_plant.cli import add_scenario_args
    from sim_plant.plant_node import add_scenario_file_arg

    p = argparse.ArgumentParser(prog="auv-autopilot", description=__doc__.split("\n\n")[0])
    add_scenario_args(p)
    add_scenario_file_arg(p)
    p.set_defaults(duration=0.0)
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--arm", action="store_true", help="arm at start (SIL)")
    p.add_argument("--plant-port", type=int, default=14560, help="UDP port for the plant (0: any)")
    p.add_argument("--gcs-port", type=int, default=14550,
                   help="UDP port for ground stations (0: any); telemetry goes to every peer")
    p.add_argument("--gcs-target", action="append", default=[], metavar="HOST:PORT",
                   help="also push telemetry to this address (repeatable)")
    p.add_argument("--sensor-timeout", type=float, default=0.5,
                   help="s without valid sensor data before the failsafe (fin neutral)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="lockstep: s without plant data before exiting with status 3 (0: never)")
    p.add_argument("--telemetry-hz", type=float, default=10.0,
                   help="rate of ATTITUDE, LOCAL_POSITION_NED, FIN_*, guidance errors")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing on the GCS link (unsigned commands refused)")
    p.add_argument("--can-interface", default=None,
                   help="python-can interface (default: python-can's environment/config, "
                   "else socketcan)")
    p.add_argument("--can-channel", default=None,
                   help="python-can channel (default: python-can's environment/config, else vcan0)")
    p.add_argument("--ready-file", default=None, help="write the bound ports here (JSON)")
    from .faults import add_link_fault_args

    add_link_fault_args(p)
    p.add_argument("--out", default=None, help="output folder")
    return p


def config_from_args(a: argparse.Namespace, argv: Sequence[str]):
    from sim_plant.cli import UsageError, scenario_from_args
    from sim_plant.plant_node import apply_scenario_file

    from .gcs import load_signing_key
    from .node import RuntimeConfig
    from .udp import parse_hostport

    apply_scenario_file(a, argv)
    dur = a.duration
    if not (math.isfinite(dur) and 0 <= dur <= 86400):
        raise UsageError(f"--duration must be in [0, 86400] s (0: unlimited), got {dur}")
    a.duration = dur if dur > 0 else 1.0  # scenario_from_args wants a positive one
    sc = scenario_from_args(a)
    for name in ("sensor_timeout", "timeout", "telemetry_hz"):
        v = getattr(a, name)
        if not (math.isfinite(v) and v >= 0) or (name != "timeout" and v <= 0):
            raise UsageError(f"--{name.replace('_', '-')} must be positive, got {v}")
    params = dict(sc.params)
    params["CTRL_TYPE"] = core.controller_id(sc.controller)
    key = load_signing_key(a.signing_key) if a.signing_key else None
    from .faults import can_config_from_args, udp_config_from_args

    udp_faults = udp_config_from_args(a, seed_offset=1)  # not the plant's draws
    can_faults = can_config_from_args(a)
    return RuntimeConfig(
        params=params, vehicle=sc.vehicle, disturbance=sc.disturbance, duration_s=dur,
        clock=a.clock, plant_port=a.plant_port, gcs_port=a.gcs_port,
        gcs_targets=tuple(parse_hostport(t) for t in a.gcs_target), arm=a.arm,
        sensor_timeout=a.sensor_timeout, stall_timeout=a.timeout, telemetry_hz=a.telemetry_hz,
        out=a.out, ready_file=a.ready_file, signing_key=key, controller_name=sc.controller,
        servo=bool(a.servo), can_interface=a.can_interface, can_channel=a.can_channel,
        udp_faults=udp_faults if udp_faults.active else None,
        can_faults=can_faults if can_faults.active else None,
        scenario_info={
            "controller": sc.controller, "duration_s": dur, "disturbance": sc.disturbance,
            "params": dict(sc.params), "vehicle": sc.vehicle.name if sc.vehicle else "REMUS 100",
            "clock": a.clock,
        },
    )


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    from sim_plant.cli import UsageError
    from sim_plant.plant import PlantError

    from .node import EXIT_STALL, Autopilot, Stalled

    try:
        rc = config_from_args(a, argv)
        ap = Autopilot(rc)
    except (UsageError, ParamError, VehicleError, PlantError, ValueError, OSError) as exc:
        print(f"auv-autopilot: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    w0 = time.monotonic()
    status = 0
    reason = ""
    try:
        ap.write_ready()
        if ap.lockstep:
            ap.run_lockstep()
        else:
            ap.run_realtime()
        reason = ap.done_reason or "done"
    except Stalled as exc:
        reason = str(exc)
        print(f"auv-autopilot: error: {exc}", file=sys.stderr)
        status = EXIT_STALL
    except Stop as exc:
        reason = f"stopped by {exc}"
        print(f"auv-autopilot: stopped by {exc} after {ap.timed_steps} steps", file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        ap.write(time.monotonic() - w0, reason)
        ap.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
