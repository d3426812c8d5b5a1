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

A 3-D vehicle (issue 24) has a second fin pair, the rudder, on the same link: built with
``pairs=2`` (the DBC profile's RUD_CMD / RUD_STATUS frames; DroneCAN's ArrayCommand with a
second entry, actuator id DC_ACT_ID_R), it is commanded with :meth:`FinServo.send_pair` and
its rudder reported by :meth:`FinServo.rudder_report`; :func:`servo_reports` gives the loop
both :class:`autopilot.cycle.ServoReport` s. A one-pair link (a 2-D vehicle) sends and
reports exactly what it did before (its ``rudder_report()`` is None).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

from autopilot.cycle import ServoReport
from autopilot.params import Params

from .fin_report import FinReport

__all__ = ["FinServo", "FinServoFactory", "FIN_SERVO_LINKS", "make_fin_servo", "FinReport",
           "servo_reports", "PAIRS"]

#: the fin pairs a link can carry: 1 (the elevator pair: a 2-D vehicle) or 2 (and the rudder)
PAIRS = (1, 2)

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

    def send_pair(self, elev_rad: float, rudder_rad: float, now: float, *,
                  step: int | None = None, enable: bool = True) -> object:
        """A two-pair vehicle's command of control step ``step`` at ``now`` [s]: the elevator
        pair to ``elev_rad``, the rudder pair to ``rudder_rad`` [rad] (each non-finite angle
        replaced by that pair's last one). A one-pair link sends the elevator alone and counts
        ``rudder_unsent``. Returns what was sent."""
        ...

    def rudder_report(self) -> FinReport | None:
        """The rudder pair's servo (None: a one-pair link)."""
        ...

    def wait_pair(self, step: int, now: float, wall_timeout_s: float) -> tuple:
        """Lockstep: read until the statuses of ``step`` of every pair the link carries arrive,
        at most ``wall_timeout_s`` of wall time; (elevator's, rudder's), None for one that did
        not come (the rudder's always None on a one-pair link)."""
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


#: ``factory(bus, *, lockstep, log, params, key, log_epoch_s, armed, pairs=1) -> FinServo``: ``bus`` a
#: python-can bus (or None: encode only), ``log`` a python-can Listener (or None), ``params``
#: the parameters (the DroneCAN ids and rates), ``key`` the CAN authentication key (the dbc
#: profile's; None: off), ``log_epoch_s`` the CAN log's epoch in lockstep, ``armed()`` whether
#: the vehicle is armed, ``pairs`` the fin pairs it commands (1, or 2: a 3-D vehicle's elevator
#: and rudder). Raises ValueError on a setting the profile refuses.
FinServoFactory = Callable[..., FinServo]


def servo_reports(link: FinServo) -> tuple[ServoReport, ServoReport | None]:
    """The loop's view of a link for :func:`autopilot.cycle3.cycle3`: the elevator pair's
    :class:`ServoReport` (``Cycle3Input.servo``) and the rudder pair's
    (``Cycle3Input.rudder_servo``; None on a one-pair link: the RUDDER_* triggers stay off).
    An angle not yet reported is 0.0 rad, as the 2-D loop gives it."""
    elev = ServoReport(link.t_status, link.fin_angle_rad or 0.0, link.fault, link.conflict)
    r = link.rudder_report()
    if r is None:
        return elev, None
    return elev, ServoReport(r.t_status, r.fin_angle_rad or 0.0, r.fault, r.conflict)


def _check_pairs(pairs: object) -> int:
    if pairs not in PAIRS or isinstance(pairs, bool):
        raise ValueError(f"a servo link carries 1 or 2 fin pairs, got {pairs!r}")
    return int(pairs)  # type: ignore[call-overload]


def _dbc_link(bus: object, *, lockstep: bool, log: object, params: Params, key: bytes | None,
              log_epoch_s: float | None, armed: Callable[[], bool],
              pairs: int = 1) -> FinServo:
    """The DBC profile's link (fin_servo.dbc; authenticated with ``key``; ``pairs`` 2: the
    rudder on RUD_CMD / RUD_STATUS)."""
    from .servo_link import ServoLink

    return ServoLink(bus, lockstep=lockstep, log=log, key=key, log_epoch_s=log_epoch_s,
                     rudder=_check_pairs(pairs) == 2)


def _dronecan_link(bus: object, *, lockstep: bool, log: object, params: Params,
                   key: bytes | None, log_epoch_s: float | None,
                   armed: Callable[[], bool], pairs: int = 1) -> FinServo:
    """The DroneCAN profile's link (ids, rate, command type from the DC_* parameters; no
    authentication: ``key`` is refused at start by auv-autopilot; ``pairs`` 2: the rudder is
    actuator DC_ACT_ID_R of the same servo node). Raises ValueError on an id, rate, command
    type or scale out of range."""
    from .dronecan_link import DronecanLink

    p = params
    rud = int(p.dc_act_id_r) if _check_pairs(pairs) == 2 else None
    return DronecanLink(bus, lockstep=lockstep, log=log, node_id=int(p.dc_node_id),
                        servo_node_id=int(p.dc_srv_node_id), actuator_id=int(p.dc_act_id),
                        cmd_hz=float(p.dc_cmd_hz), command_type=int(p.dc_cmd_type),
                        unitless_deg=float(p.dc_cmd_scale_deg), log_epoch_s=log_epoch_s,
                        armed=armed, rudder_actuator_id=rud)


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
