"""The fin servo as the loop sees it: a declared interface and the links that provide it.

:class:`FinServo` is what :class:`autopilot.runtime.loop.Autopilot` calls on its servo link,
whatever the CAN profile: the DBC one (:class:`autopilot.runtime.servo_link.ServoLink`,
fin_servo.dbc) and DroneCAN (:class:`autopilot.runtime.dronecan_link.DronecanLink`,
docs/dronecan.md) both satisfy it structurally (``tests/runtime/test_fin_servo_protocol.py``). Times
are the runtime's control clock [s] (simulation time in lockstep, the monotonic clock in real
time); angles are in rad.

:data:`FIN_SERVO_LINKS` maps a profile name (the scenario's ``servo_protocol``,
:data:`autopilot.flight_config.SERVO_PROTOCOLS`) to the constructor of its link;
:func:`make_fin_servo` builds one. A new profile is a new row, not a branch in the loop. The
link modules are imported when a link is built (they import python-can).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

from autopilot.params import Params

__all__ = ["FinServo", "FinServoFactory", "FIN_SERVO_LINKS", "make_fin_servo"]

log = logging.getLogger(__name__)


@runtime_checkable
class FinServo(Protocol):
    """One fin servo on a CAN bus: commands out, status in (what the loop and the supervisor
    use of a servo link)."""

    #: a second sender of one of the link's frame ids was seen (latched; SERVO_CONFLICT)
    conflict: bool
    #: the control-clock time [s] of the last valid status (None: none yet; SERVO_SILENT)
    t_status: float | None

    @property
    def fault(self) -> bool:
        """The servo reports a fault, or is offline (SERVO_FAULT)."""
        ...

    @property
    def fin_angle_rad(self) -> float | None:
        """The last measured fin angle [rad] (None before the first status)."""
        ...

    def send_command(self, angle_rad: float, now: float, *, step: int | None = None,
                     enable: bool = True) -> object:
        """Command the fin to ``angle_rad`` [rad] for control step ``step`` at ``now`` [s]
        (None: one more than the last step sent); a non-finite angle is replaced by the last
        one sent. Returns what was sent (the profile's command, or None when nothing was)."""
        ...

    def poll(self, now: float) -> list:
        """Drain every frame waiting on the bus without blocking, received at ``now`` [s]; the
        valid statuses in order."""
        ...

    def wait_step(self, step: int, now: float, wall_timeout_s: float) -> object | None:
        """Lockstep: read until the status of ``step`` arrives, at most ``wall_timeout_s`` of
        wall time; None if it did not come."""
        ...

    def stats(self) -> dict[str, Any]:
        """The link's counters (summary.json ``servo``)."""
        ...

    def close(self) -> None:
        """Shut the bus down (if any)."""
        ...


#: ``factory(bus, *, lockstep, log, params, key, log_epoch_s, armed) -> FinServo``: ``bus`` a
#: python-can bus (or None: encode only), ``log`` a python-can Listener (or None), ``params``
#: the parameters (the DroneCAN ids and rates), ``key`` the CAN authentication key (the dbc
#: profile's; None: off), ``log_epoch_s`` the CAN log's epoch in lockstep, ``armed()`` whether
#: the vehicle is armed. Raises ValueError on a setting the profile refuses.
FinServoFactory = Callable[..., FinServo]


def _dbc_link(bus: object, *, lockstep: bool, log: object, params: Params, key: bytes | None,
              log_epoch_s: float | None, armed: Callable[[], bool]) -> FinServo:
    """The DBC profile's link (fin_servo.dbc; authenticated with ``key``)."""
    from .servo_link import ServoLink

    return ServoLink(bus, lockstep=lockstep, log=log, key=key, log_epoch_s=log_epoch_s)


def _dronecan_link(bus: object, *, lockstep: bool, log: object, params: Params,
                   key: bytes | None, log_epoch_s: float | None,
                   armed: Callable[[], bool]) -> FinServo:
    """The DroneCAN profile's link (ids, rate, command type from the DC_* parameters; no
    authentication: ``key`` is refused at start by auv-autopilot). Raises ValueError on an id,
    rate, command type or scale out of range."""
    from .dronecan_link import DronecanLink

    p = params
    return DronecanLink(bus, lockstep=lockstep, log=log, node_id=int(p.dc_node_id),
                        servo_node_id=int(p.dc_srv_node_id), actuator_id=int(p.dc_act_id),
                        cmd_hz=float(p.dc_cmd_hz), command_type=int(p.dc_cmd_type),
                        unitless_deg=float(p.dc_cmd_scale_deg), log_epoch_s=log_epoch_s,
                        armed=armed)


#: the servo's CAN profile (``RuntimeConfig.servo_protocol``) -> its link's constructor
FIN_SERVO_LINKS: Mapping[str, FinServoFactory] = MappingProxyType({
    "dbc": _dbc_link,
    "dronecan": _dronecan_link,
})


def make_fin_servo(protocol: str, bus: object, **kwargs: Any) -> FinServo:
    """The link of the CAN profile ``protocol`` on ``bus`` (``kwargs``: those of
    :data:`FinServoFactory`). Raises ValueError for a profile not in :data:`FIN_SERVO_LINKS`
    or a setting the profile refuses."""
    try:
        factory = FIN_SERVO_LINKS[protocol]
    except KeyError:
        raise ValueError(f"unknown servo protocol {protocol!r}: "
                         f"{', '.join(FIN_SERVO_LINKS)}") from None
    link = factory(bus, **kwargs)
    log.debug("fin servo link: %s (%s)", protocol, type(link).__name__)
    return link
