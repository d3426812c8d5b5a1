"""The attack suite's attacks, one module per area (tools/attack_suite.py runs them).

Each module defines ``attacks(out: pathlib.Path) -> list[Result]``: it flies the attack against
the real processes (or the in-process chain where that is the point), into folders under
``out``, and returns one :class:`Result` per figure the issue bounds.
"""

from __future__ import annotations

from typing import NamedTuple


class Result(NamedTuple):
    """One row of the attack table."""

    area: str  # "gcs", "params", "can-dbc", "can-dronecan", "disk", ...
    attack: str  # what was done, short ("3000 PARAM_REQUEST_LIST in one datagram")
    figure: str  # what was measured ("overruns", "failsafe", "fin held by spoofer [s]")
    value: str  # the measured value, as printed
    bound: str  # the bound it must hold ("0", "none", "<= 0.2 s")
    held: bool  # the vehicle's figure is within the bound
