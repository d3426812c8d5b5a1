"""``auv-autopilot``: the autopilot core behind MAVLink/UDP (plant link + ground-station link).

    auv-autopilot [scenario options] [--clock lockstep|realtime] [--arm]
                  [--plant-port 14560] [--gcs-port 14550] [--gcs-bind 127.0.0.1]
                  [--gcs-target HOST:PORT] [--gcs-require-signing]
                  [--sensor-timeout 0.5] [--timeout 5] [--out DIR] [--signing-key FILE]
                  [--plant-signing-key FILE] [--plant-sysid 1] [--plant-compid 25]
                  [--can-key FILE]
                  [--core python|c] [--scenario FILE]
                  [--mission-store FILE]

The scenario options are those of ``auv-sim run`` (``--controller``, ``--param NAME=VALUE``,
``--rate``, ``--vehicle``, ``--disturbance``, ``--duration``; the initial state belongs to the
plant and is ignored here, and so are the seabed and the range sensor options: the plant's).
``--altitude M`` turns bottom following on (SB_ENABLE = 1, SB_ALT_M = M) without a
``--seabed``: the vehicle's seabed is the real one, its ranges come in DISTANCE_SENSOR from the
navigation source (:mod:`autopilot.runtime.nav_port`). Ports 0 bind any free port; ``--ready-file`` receives
``{"plant_port", "gcs_port", "pid"}`` once both are bound (what ``auv-sil`` waits for).
The GCS socket is bound to ``--gcs-bind ADDR`` (default 127.0.0.1, this host only; 0.0.0.0 or
one of the host's addresses for a ground station on another machine); once it listens, one
line ``auv-autopilot: GCS listening on ADDR:PORT`` goes to stderr. A ``--gcs-bind`` that is
not a loopback address without ``--signing-key`` is allowed but warned about: one line
``auv-autopilot: warning: GCS port bound to ADDR without --signing-key: ...`` on stderr (and an
event). ``--gcs-require-signing`` (or ``--param GCS_REQ_SIGN=1``) refuses every unsigned
command and needs ``--signing-key`` (without one: exit 2); docs/gcs.md, "Signing".
See :mod:`autopilot.runtime.loop` for the clocks, arming, the start-up handshake and the
failsafe, and :mod:`autopilot.runtime.gcs_port` for the ground-station messages. The scenario
file (``--scenario``, :mod:`autopilot.flight_config`) is the one ``auv-sil`` hands every process.
Fault injection is not part of the flight software: the SIL harness wraps the links
(``sim_plant.processes.harness``).

Missions (docs/gcs.md, "Missions"; :mod:`autopilot.runtime.gcs_mission`): the mission flown
(``--mission FILE`` with ``--model 6dof``, :mod:`autopilot.mission_flight`) is also the one the
ground station sees, held as if uploaded; the geodetic origin of telemetry and missions is
``--origin LAT,LON[,ALT]`` (a negative latitude needs the ``=`` form,
``--origin=-33.9,18.4``), else the mission's home, else none until a ground station sends
SET_GPS_GLOBAL_ORIGIN. ``--mission-store FILE`` keeps the held mission (and its current item)
on disk: a stored mission is held again at start (a corrupt file: one warning, no mission);
``--mission`` replaces it (unless it is the same mission: then its current item is kept).

Bad usage (an unknown option, a port that is not an integer in [0, 65535] or is in use, an
output path that is a directory where a file is expected, a ``--gcs-bind`` that is not an
IPv4 address of this host, not a directory where one is, or not
writable, an unreadable key, an ``--origin`` that is not LAT,LON[,ALT] within range
(:func:`autopilot.geodetic.make_origin`), a ``--mission`` file that cannot be read, is not a
mission file or holds a mission that is refused (:func:`autopilot.mission.check_mission`, the
flight's checks), a ``--mission-store`` whose directory is missing or not writable, a
``--tlog-epoch`` or ``SOURCE_DATE_EPOCH`` that is not whole seconds >= 0) gives one line
``auv-autopilot: error: ...`` on stderr and exit status 2, before anything runs.

Outputs in ``--out DIR``: ``log.csv`` and ``summary.json`` (as ``auv-sim run``, from the
autopilot's view, plus link counters, timing, events), ``autopilot.tlog`` (every message sent
and received on both ports; stamped with the wall clock in real time, in lockstep with
``--tlog-epoch`` (default ``SOURCE_DATE_EPOCH``, else the start time, whole seconds) + simulated
time: ``tlog_epoch_s`` in summary.json, :mod:`autopilot.runtime.tlog`). Exit status: 0 done, 2 bad usage, 3 plant stalled, 1 other.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Sequence

from autopilot.flight_config import FlightConfig, ScenarioError, add_flight_args, flight_from_args
from autopilot.geodetic import GeoOrigin
from autopilot.params import ParamError, Params
from autopilot.vehicle import VehicleError

from .config import EXIT_STALL, LinkWrapper, RuntimeConfig, Stalled, gcs_bind_warning
from .gcs_port import load_signing_key
from .loop import Autopilot
from .nav_port import NAV_COMPID, NAV_SYSID
from .recorder import check_output_dir, check_output_file
from .tlog import resolve_epoch
from .udp import check_bind_address, parse_hostport

__all__ = ["main", "build_parser", "OneLineParser"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line ``PROG: error: ...`` (exit 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


class Stop(Exception):
    """A termination signal arrived."""


def _on_signal(signum, _frame):
    raise Stop(signal.Signals(signum).name)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-autopilot", description=__doc__.split("\n\n")[0])
    add_flight_args(p)
    p.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--core", choices=("python", "c"), default="python",
                   help="the core to fly: the Python one or the C99 mirror (autopilot.ccore)")
    p.add_argument("--arm", action="store_true", help="arm at start (SIL)")
    # the navigation source (the INS/DVL; auv-plant in the SIL): --plant-* and --nav-* are
    # the same options (the --plant-* spellings are what the scripts use)
    p.add_argument("--plant-port", "--nav-port", dest="plant_port", type=int, default=14560,
                   help="UDP port for the plant / navigation source (0: any)")
    p.add_argument("--gcs-port", type=int, default=14550,
                   help="UDP port for ground stations (0: any); telemetry goes to every peer")
    p.add_argument("--gcs-bind", default="127.0.0.1", metavar="ADDR",
                   help="IPv4 address the GCS socket is bound to (0.0.0.0: every interface, "
                   "for a GCS on another machine; default 127.0.0.1: this host only)")
    p.add_argument("--gcs-target", action="append", default=[], metavar="HOST:PORT",
                   help="also push telemetry to this address (repeatable)")
    p.add_argument("--sensor-timeout", type=float, default=0.5,
                   help="s without valid sensor data before the failsafe (fin neutral)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="lockstep: s without plant data, once it has been heard, before exiting "
                   "with status 3 (0: never)")
    p.add_argument("--telemetry-hz", type=float, default=10.0,
                   help="rate of ATTITUDE, LOCAL_POSITION_NED, FIN_*, guidance errors")
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing on the GCS link (unsigned commands refused)")
    p.add_argument("--gcs-require-signing", action="store_true",
                   help="refuse every unsigned GCS command (GCS_REQ_SIGN = 1); needs "
                   "--signing-key")
    p.add_argument("--plant-signing-key", "--nav-signing-key", dest="plant_signing_key",
                   default=None, metavar="FILE",
                   help="MAVLink 2 signing on the plant link (unsigned, badly signed or replayed "
                   "samples refused; auv-plant --signing-key with the same key)")
    p.add_argument("--plant-sysid", "--nav-sysid", dest="plant_sysid", type=int,
                   default=NAV_SYSID,
                   help="MAVLink system id of the plant / navigation source (1-255)")
    p.add_argument("--plant-compid", "--nav-compid", dest="plant_compid", type=int,
                   default=NAV_COMPID,
                   help="MAVLink component id of the plant / navigation source (1-255)")
    p.add_argument("--can-key", default=None, metavar="FILE",
                   help="authenticate the CAN servo link (truncated HMAC + freshness, "
                   "docs/can-security.md; auv-servo --can-key with the same key)")
    p.add_argument("--can-interface", default=None,
                   help="python-can interface (default: python-can's environment/config, "
                   "else socketcan)")
    p.add_argument("--can-channel", default=None,
                   help="python-can channel (default: python-can's environment/config, else vcan0)")
    p.add_argument("--ready-file", default=None, help="write the bound ports here (JSON)")
    p.add_argument("--progress-file", default=None,
                   help="rewrite {t, steps, wall} here twice a second (auv-sil's progress line)")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="real time: run the loop at SCHED_FIFO priority N (1-99; 0: default "
                   "policy); needs CAP_SYS_NICE")
    p.add_argument("--tlog-epoch", default=None, metavar="SECONDS|now",
                   help="lockstep: the tlog's stamps are this epoch (whole s since 1970) + "
                   "simulated time (default: $SOURCE_DATE_EPOCH if set, else the start time)")
    p.add_argument("--mission-store", default=None, metavar="FILE",
                   help="keep the held mission (and its current item) in FILE; a stored "
                   "mission is held again at start")
    p.add_argument("--out", default=None, help="output folder")
    return p


def _key(path: str | None, option: str) -> bytes | None:
    """The signing key of ``option`` (None without one). Raises ValueError."""
    if not path:
        return None
    try:
        return load_signing_key(path)
    except OSError as exc:
        raise ValueError(f"{option} {path}: {exc.strerror or exc}") from None


def config_from_args(a: argparse.Namespace) -> RuntimeConfig:
    """The runtime configuration of the command line. Raises ScenarioError, ValueError,
    VehicleError, OSError."""
    sc = flight_from_args(a, FlightConfig(duration_s=0.0))
    for name in ("sensor_timeout", "timeout", "telemetry_hz"):
        v = getattr(a, name)
        if not (math.isfinite(v) and v >= 0) or (name != "timeout" and v <= 0):
            raise ScenarioError(f"--{name.replace('_', '-')} must be positive, got {v}")
    if not 0 <= a.rt_priority <= 99:
        raise ScenarioError(f"--rt-priority must be in [0, 99], got {a.rt_priority}")
    for name in ("plant_port", "gcs_port"):
        v = getattr(a, name)
        if not 0 <= v <= 65535:
            raise ScenarioError(f"--{name.replace('_', '-')} must be in [0, 65535], got {v}")
    for name in ("plant_sysid", "plant_compid"):
        v = getattr(a, name)
        if not 1 <= v <= 255:
            raise ScenarioError(f"--{name.replace('_', '-')} must be in [1, 255], got {v}")
    try:
        a.gcs_bind = check_bind_address(a.gcs_bind)
    except ValueError as exc:
        raise ValueError(f"--gcs-bind: {exc}") from None
    if a.out:
        check_output_dir(a.out, "--out")
    for name in ("ready_file", "progress_file"):
        if getattr(a, name):
            check_output_file(getattr(a, name), f"--{name.replace('_', '-')}")
    tlog_epoch = resolve_epoch(a.tlog_epoch)  # ValueError: --tlog-epoch / SOURCE_DATE_EPOCH
    # the mission and the origin are the flight configuration's (--mission, --origin; checked
    # there): the ground station holds the mission flown, placed on the same origin (the one
    # given, else the mission's home)
    mf = sc.mission_flight()
    origin = mf.origin if mf is not None else GeoOrigin(*sc.origin) if sc.origin else None
    # the items FlightConfig read and checked (check_mission through build_plan): the file is
    # read once, and the mission held is the one flown
    mission_items: tuple = mf.items if mf is not None else ()
    if a.mission_store:
        check_output_file(a.mission_store, "--mission-store")
    key = _key(a.signing_key, "--signing-key")
    plant_key = _key(a.plant_signing_key, "--plant-signing-key")
    params = sc.core_params()
    if a.gcs_require_signing:
        params["GCS_REQ_SIGN"] = 1.0
    if params.get("GCS_REQ_SIGN") and key is None:
        why = "--gcs-require-signing" if a.gcs_require_signing else "GCS_REQ_SIGN = 1"
        raise ValueError(f"{why} needs --signing-key FILE (without a key no command could "
                         "ever be accepted)")
    can_key = None
    if a.can_key:
        from .servo_link import load_can_key

        try:
            can_key = load_can_key(a.can_key)
        except OSError as exc:
            raise ValueError(f"--can-key {a.can_key}: {exc.strerror or exc}") from None
        except ValueError as exc:
            raise ValueError(f"--can-key {a.can_key}: {exc}") from None
    if sc.servo and sc.servo_protocol == "dronecan":
        if can_key is not None:
            raise ValueError("--can-key is the dbc servo profile's: DroneCAN v0 has no "
                             "authentication (docs/dronecan.md)")
        cp = Params(sc.core_params())
        if cp.dc_node_id == cp.dc_srv_node_id:
            raise ValueError(f"DC_NODE_ID and DC_SRV_NODE_ID are both {cp.dc_node_id:g}: the "
                             "autopilot and the servo need their own DroneCAN node ids")
        if a.clock == "lockstep" and 0 < cp.dc_cmd_hz < cp.ctrl_rate_hz:
            raise ValueError(f"DC_CMD_HZ = {cp.dc_cmd_hz:g} Hz: lockstep needs one ArrayCommand "
                             f"per control step (0, or at least CTRL_RATE_HZ = "
                             f"{cp.ctrl_rate_hz:g} Hz)")
    veh = sc.load_vehicle()
    three = _three_d(sc)
    duration = sc.duration_s
    if sc.model == "6dof" and duration == 60.0:
        # the default duration of a 6-DOF configuration flies the whole path: the plant's
        # duration (its path's length at u0, plus 10 %), so the autopilot runs until the
        # navigation source says it is done
        duration = 0.0
    return RuntimeConfig(
        params=params, vehicle=veh, disturbance=sc.disturbance,
        duration_s=duration, clock=a.clock, plant_port=a.plant_port, gcs_port=a.gcs_port,
        gcs_host=a.gcs_bind,
        gcs_targets=tuple(parse_hostport(t) for t in a.gcs_target), arm=a.arm,
        sensor_timeout=a.sensor_timeout, stall_timeout=a.timeout, telemetry_hz=a.telemetry_hz,
        out=a.out, ready_file=a.ready_file, progress_file=a.progress_file, signing_key=key,
        plant_signing_key=plant_key, plant_sysid=a.plant_sysid, plant_compid=a.plant_compid,
        servo=sc.servo, servo_protocol=sc.servo_protocol, can_interface=a.can_interface,
        can_channel=a.can_channel, can_key=can_key,
        core_impl=a.core, rt_priority=a.rt_priority, tlog_epoch_s=tlog_epoch,
        model=sc.model, **three, mission_store=a.mission_store, mission_items=mission_items,
        origin=origin,
        scenario_info={
            "controller": sc.controller, "duration_s": sc.duration_s,
            "disturbance": sc.disturbance, "preset": sc.preset, "params": dict(sc.params),
            "vehicle": veh.name,
            "clock": a.clock, "core": a.core,
            **({"altitude_m": sc.altitude_m} if sc.altitude_m is not None else {}),
            **({"model": sc.model, "path": sc.path} if sc.model == "6dof" else {}),
        },
    )


def _three_d(sc: FlightConfig) -> dict:
    """The 3-D autopilot's part of the runtime configuration (``model = "6dof"``): its path
    and 6-DOF model; {} for the vertical plane (a CAN servo carries both fin pairs then:
    :mod:`.links`). Raises VehicleError."""
    if sc.model != "6dof":
        return {}
    from autopilot.vehicle6 import load_vehicle6

    v6 = load_vehicle6(vertical=sc.vehicle) if sc.vehicle else load_vehicle6()
    mf = sc.mission_flight()
    return {"path3d": sc.path3d(), "vehicle6": v6,
            "mission_flight": mf, "mission_end_s": sc.mission_end_s()}


def main(argv: Sequence[str] | None = None, *, wrap_links: LinkWrapper | None = None) -> int:
    """Run the autopilot. ``wrap_links``: a harness's composition hook (see
    :data:`autopilot.runtime.loop.LinkWrapper`). Returns the exit status."""
    from . import safe_io

    safe_io.set_prog("auv-autopilot")
    argv = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(argv)
    try:
        rc = config_from_args(a)
        if rc.model == "6dof":  # the 3-D autopilot (issue 24)
            from .loop3 import Autopilot3

            ap = Autopilot3(rc, wrap_links)
        else:
            ap = Autopilot(rc, wrap_links)
    except (ScenarioError, ParamError, VehicleError, ValueError, OSError,
            RuntimeError) as exc:
        print(f"auv-autopilot: error: {exc}", file=sys.stderr)
        return 2
    warn = gcs_bind_warning(rc.gcs_host, rc.signing_key is not None)
    if warn:
        print(f"auv-autopilot: warning: {warn}", file=sys.stderr, flush=True)
    print(f"auv-autopilot: GCS listening on {ap.gcs.ep.host}:{ap.gcs.ep.port}", file=sys.stderr,
          flush=True)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    w0 = time.monotonic()
    status = 0
    reason = ""
    try:
        ap.write_ready()
    except OSError as exc:  # checked at start; the folder may have gone since
        print(f"auv-autopilot: error: --ready-file {rc.ready_file}: {exc.strerror or exc}",
              file=sys.stderr)
        ap.close()
        return 2
    try:
        print(f"auv-autopilot: listening: plant UDP port {ap.nav.ep.port}, GCS UDP port "
              f"{ap.gcs.ep.port} ({rc.clock}, {rc.core_impl} core)", file=sys.stderr, flush=True)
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
        print(f"auv-autopilot: stopped by {exc} after {ap.stats.steps} steps", file=sys.stderr)
        status = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        ap.write(time.monotonic() - w0, reason)
        ap.close()
    return status


if __name__ == "__main__":
    sys.exit(main())
