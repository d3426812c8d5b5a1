"""The autopilot process's links, opened in order: the navigation and GCS endpoints (UDP), the
CAN bus and its log, a harness's wrappers, the fin servo's link (:mod:`.fin_servo`; a 3-D
vehicle's, ``model = "6dof"``, carries both fin pairs: ``make_fin_servo(..., pairs=2)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from autopilot.params import Params

from .config import LinkWrapper, RuntimeConfig
from .fin_servo import FinServo, make_fin_servo
from .mavlink_codec import AUTOPILOT_COMPID, AUTOPILOT_SYSID
from .tlog import Tlog
from .udp import UdpEndpoint

__all__ = ["Links", "open_links"]


@dataclass
class Links:
    """What :func:`open_links` opened."""

    nav_ep: UdpEndpoint  # the navigation source's (the plant's) endpoint
    gcs_ep: UdpEndpoint
    servo: FinServo | None  # None: the fin is the plant's (no CAN servo)
    can_log: object | None  # the CAN log's python-can Listener (None: no servo or no --out)


def open_links(rc: RuntimeConfig, *, tlog: Tlog, clock: Callable[[], int], out: Path | None,
               params: Params, lockstep: bool, log_epoch_s: float | None,
               wrap_links: LinkWrapper | None, t_clock: Callable[[], float],
               armed: Callable[[], bool]) -> Links:
    """Open the links of ``rc``: both endpoints logged to ``tlog`` stamped by ``clock()`` [us];
    with a servo the CAN bus (its log in ``out``), wrapped by ``wrap_links`` (given the
    navigation endpoint, the bus and ``t_clock()``, the autopilot's time [s]) and its link
    built from the profile table. Raises OSError naming the port that could not be bound (or
    the bus that could not be opened), ValueError on a servo setting the profile refuses."""
    try:
        nav_ep = UdpEndpoint(rc.host, rc.plant_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID, tlog,
                             clock)
    except OSError as exc:
        raise OSError(f"plant port: {exc}") from None
    try:
        gcs_ep = UdpEndpoint(rc.gcs_host, rc.gcs_port, AUTOPILOT_SYSID, AUTOPILOT_COMPID, tlog,
                             clock)
    except OSError as exc:
        nav_ep.close()
        raise OSError(f"GCS port: {exc}") from None
    if rc.plant_signing_key is not None:
        nav_ep.enable_signing(rc.plant_signing_key)
    bus = None
    can_log = None
    if rc.servo:
        import can

        from .safe_io import safe_listener
        from .servo_link import open_bus

        if out:
            can_log = safe_listener(can.Logger, out / "can.log")  # full disk: counted
        bus = open_bus(rc.can_interface, rc.can_channel)
    if wrap_links is not None:
        nav_ep, bus = wrap_links(nav_ep, bus, t_clock)
    servo = None
    if rc.servo:
        # a 3-D vehicle (issue 24): both fin pairs on the one link (fin_servo, pairs=2)
        pairs = {"pairs": 2} if rc.model == "6dof" else {}
        servo = make_fin_servo(rc.servo_protocol, bus, lockstep=lockstep, log=can_log,
                               params=params, key=rc.can_key, log_epoch_s=log_epoch_s,
                               armed=armed, **pairs)
    return Links(nav_ep, gcs_ep, servo, can_log)
