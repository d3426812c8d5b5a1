"""Shared test helpers."""

from __future__ import annotations

import math

import pytest

from autopilot import Params, core


@pytest.fixture
def cfg_factory():
    def make(ctrl: str = "saturated", **over: float) -> core.CoreConfig:
        p = {"CTRL_TYPE": core.controller_id(ctrl)}
        p.update(over)
        return core.make_config(Params(p))

    return make


def close(a: float, b: float, rel: float = 1e-12, abs_: float = 1e-12) -> bool:
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)
