"""The autopilot process's configuration and its few shared definitions.

:class:`RuntimeConfig` is what ``auv-autopilot``'s command line becomes
(:func:`autopilot.runtime.main.config_from_args`) and what
:class:`autopilot.runtime.loop.Autopilot` is built from. Its ``plant_*`` fields are the
navigation source's (the INS/DVL on a vehicle, ``auv-plant`` in the SIL): they keep the names of
the options they come from (``--plant-port``, ``--plant-sysid``, ...).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from autopilot.geodetic import GeoOrigin
from autopilot.vehicle import Vehicle

from .nav_port import NAV_COMPID, NAV_SYSID
from .udp import UdpEndpoint, is_loopback

__all__ = ["RuntimeConfig", "Stalled", "EXIT_STALL", "LinkWrapper", "gcs_bind_warning"]

#: exit status of a lockstep stall (no navigation data for ``stall_timeout``)
EXIT_STALL = 3

#: ``wrap_links(plant_endpoint, can_bus_or_None, clock) -> (endpoint, bus)``: composition hook
#: of a harness (fault injection in the SIL); ``clock()`` is the autopilot's time [s].
LinkWrapper = Callable[[UdpEndpoint, object, Callable[[], float]], tuple]


class Stalled(RuntimeError):
    """No plant data for longer than the stall timeout."""


def gcs_bind_warning(host: str, signed: bool) -> str:
    """The warning of a GCS socket other hosts can reach without signing ("" otherwise): bound
    to an address that is not loopback (0.0.0.0 or an interface's) and no signing key."""
    if signed or is_loopback(host):
        return ""
    return (f"GCS port bound to {host} without --signing-key: any host that reaches it can "
            f"command the vehicle (use --signing-key FILE, --gcs-require-signing)")


@dataclass
class RuntimeConfig:
    """The configuration of one autopilot process (times in s, rates in Hz)."""

    params: Mapping[str, float] = field(default_factory=dict)  # includes CTRL_TYPE
    vehicle: Vehicle | None = None
    disturbance: float = 1.0
    duration_s: float = 0.0  # 0: until the plant says it is done (or a signal)
    clock: str = "lockstep"
    host: str = "127.0.0.1"  # the navigation (plant) port's address
    gcs_host: str = "127.0.0.1"  # the GCS port's (auv-autopilot --gcs-bind: another machine's GCS)
    plant_port: int = 14560  # the navigation source's UDP port (--plant-port, --nav-port)
    gcs_port: int = 14550
    plant_sysid: int = NAV_SYSID  # the navigation source's MAVLink ids (nav_port: the binding)
    plant_compid: int = NAV_COMPID
    plant_signing_key: bytes | None = None  # MAVLink 2 signing of the navigation link
    gcs_targets: tuple = ()
    arm: bool = False
    sensor_timeout: float = 0.5  # s of wall time without a valid sample -> failsafe
    stall_timeout: float = 5.0  # s (lockstep): exit 3; 0 = never
    telemetry_hz: float = 10.0
    out: str | None = None
    ready_file: str | None = None
    progress_file: str | None = None  # {t, steps, wall} rewritten twice a second (auv-sil)
    signing_key: bytes | None = None
    scenario_info: dict = field(default_factory=dict)
    servo: bool = False  # the fin is a CAN servo (autopilot.runtime.fin_servo)
    servo_protocol: str = "dbc"  # "dbc" (fin_servo.dbc) or "dronecan" (docs/dronecan.md)
    can_interface: str | None = None  # python-can interface (None: its config, else socketcan)
    can_channel: str | None = None  # (None: python-can's config, else vcan0)
    can_key: bytes | None = None  # CAN authentication key (docs/can-security.md); None: off
    core_impl: str = "python"  # "python" or "c" (the C core through autopilot.ccore)
    rt_priority: int = 0  # real time: SCHED_FIFO priority of the process (0: the default policy)
    tlog_epoch_s: int | None = None  # lockstep: tlog stamp = epoch + simulated time (.tlog;
    # None: SOURCE_DATE_EPOCH, else the start time); real time: the wall clock, this unused
    model: str = "3dof"  # "6dof": the 3-D autopilot (autopilot.runtime.loop3, cycle3)
    path3d: object | None = None  # with 6dof: the 3-D path (autopilot.path3d)
    vehicle6: object | None = None  # with 6dof: the 6-DOF model (autopilot.vehicle6.Vehicle6)
    #: --mission-store FILE: the held mission kept on disk (its directory exists; gcs_mission)
    mission_store: str | None = None
    #: --mission FILE: a mission (autopilot.mission.MissionItem, checked) uploaded at start
    mission_items: tuple = ()
    #: --origin LAT,LON[,ALT]: the local frame's geodetic origin (None: none until a GCS sets it)
    origin: GeoOrigin | None = None
    #: with 6dof and --mission: the mission flown (autopilot.mission_flight.MissionFlight; its
    #: path is path3d) and the horizontal path parameter [m] where it ends the dive (inf: never)
    mission_flight: object | None = None
    mission_end_s: float = float("inf")
