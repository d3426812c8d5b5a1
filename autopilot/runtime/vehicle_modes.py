"""The vehicle's modes in ArduSub's numbers: what the HEARTBEAT's custom_mode says the vehicle
does (:func:`vehicle_mode`), shared by the ground-station port (:mod:`.gcs_port`: HEARTBEAT,
DO_SET_MODE) and its small services (:mod:`.gcs_services`: AVAILABLE_MODES, CURRENT_MODE).

A module of its own so that neither of the two imports the other's module for them (no import
circle: tests/house/test_import_graph.py); :mod:`.gcs_port` re-exports every name.
"""

from __future__ import annotations

from typing import Protocol

__all__ = ["SUB_STABILIZE", "SUB_ACRO", "SUB_ALT_HOLD", "SUB_SURFACE", "SUB_MANUAL",
           "SUB_SURFTRAK", "SUB_AUTO", "SUB_GUIDED", "SUB_MODES", "ModeStatus", "vehicle_mode", "mode_name"]

#: ArduSub's custom modes this autopilot reports (pymavlink's mode_mapping_sub; SURFTRAK = 21
#: is ArduSub 4.5's, unknown to pymavlink 2.4.50, which shows it as "Mode(21)")
SUB_STABILIZE, SUB_ACRO, SUB_ALT_HOLD, SUB_SURFACE, SUB_MANUAL, SUB_SURFTRAK = 0, 1, 2, 9, 19, 21
SUB_AUTO, SUB_GUIDED = 3, 4
SUB_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE",
             9: "SURFACE", 16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT", 21: "SURFTRAK"}
#: the supervisor's actions (autopilot.supervisor.Action) that are a mode of their own
_ACTION_NEUTRAL, _ACTION_SURFACE = 1, 2


class ModeStatus(Protocol):
    """What :func:`vehicle_mode` reads of a status snapshot (:class:`.gcs_port.GcsStatus`)."""

    armed: bool
    sb_enable: int
    action: int
    auto_mode: bool  # the held mission is flown (issue 25)
    guided_mode: bool  # a single target is flown to (issue 25)


def vehicle_mode(ap: ModeStatus) -> int:
    """The HEARTBEAT custom_mode: what the vehicle does, in ArduSub's mode numbers. Armed with a
    failsafe action of its own: SURFACE (the supervisor climbs to the surface) or STABILIZE (it
    holds level pitch); otherwise the path source: SURFTRAK (bottom following, SB_ENABLE = 1:
    holding an altitude over the seabed, as ArduSub's surface tracking) or ALT_HOLD (the
    configured depth path); armed flying the held mission (``auto_mode``): AUTO, as ArduSub's
    mission mode; armed flying to a single target (``guided_mode``): GUIDED. Disarmed the mode stays the path source (as ArduSub keeps its mode when
    disarmed); the armed flag and system_status STANDBY say the fin is neutral."""
    if ap.armed and ap.action == _ACTION_SURFACE:
        return SUB_SURFACE
    if ap.armed and ap.action == _ACTION_NEUTRAL:
        return SUB_STABILIZE
    if ap.armed and getattr(ap, "auto_mode", False):
        return SUB_AUTO
    if ap.armed and getattr(ap, "guided_mode", False):
        return SUB_GUIDED
    return SUB_SURFTRAK if ap.sb_enable else SUB_ALT_HOLD


def mode_name(mode: int) -> str:
    """A mode's ArduSub name, ``Mode(N)`` for a number ArduSub does not have."""
    return SUB_MODES.get(int(mode), f"Mode({int(mode)})")
