"""Checks on a path's geometry shared by the path tests (tests/core/test_path_waypoints.py,
test_mission_flight_plan.py)."""

from __future__ import annotations

import pytest

from autopilot.path3d import _point


def joints(p) -> float:
    """The largest jump of (x, y, x', y') over every joint of ``p``'s segments (a WaypointPath
    or any path with ``segments``); asserts the segments follow each other in s."""
    worst = 0.0
    for a, b in zip(p.segments, p.segments[1:], strict=False):
        assert b.s0 == pytest.approx(a.s0 + a.length, abs=1e-9)
        e, s = _point(a, a.length), _point(b, 0.0)
        worst = max(worst, *(abs(e[j] - s[j]) for j in range(4)))
    return worst
