"""One fin pair's servo as a link reports it (:class:`FinReport`; a module of its own so that the
links and :mod:`.fin_servo` share it without importing each other: tests/house/test_import_graph.py).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["FinReport"]


class FinReport(NamedTuple):
    """One fin pair's servo as a link sees it (the rudder's of a two-pair link)."""

    t_status: float | None  # s, the control-clock time of its last valid status (None: none)
    fin_angle_rad: float | None  # rad, its last measured angle (None before the first status)
    fault: bool  # it reports a fault, or its node is offline
    conflict: bool  # a second sender of one of its frames was seen (latched)
