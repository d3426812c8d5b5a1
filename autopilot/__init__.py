"""The flight software of a bottom-following autopilot for flight-style AUVs (Yu, Xiang, Wilson,
Zhang). It imports nothing of the simulator (``sim_plant``) or its dependencies.

The core (every module here but the I/O edge ``autopilot.runtime`` and the C binding
``autopilot.ccore``) is pure: it imports no socket, pymavlink or python-can (tests/house/test_purity.py
checks). :mod:`autopilot.core` is the control law, :mod:`autopilot.cycle` the one control cycle
every runner calls (core, supervisor, log row), :mod:`autopilot.record` the log row and the
summary, :mod:`autopilot.flight_config` the flight configuration file (the simulation scenario
that extends it is sim_plant.scenario's). The layout: docs/architecture.md.
"""

from .core import (
    CONTROLLERS,
    CoreConfig,
    CoreState,
    Measurement,
    StepOutput,
    controller_id,
    initial_state,
    make_config,
    step,
)
from .params import PARAM_TABLE, ParamError, Params

__all__ = [
    "CONTROLLERS",
    "CoreConfig",
    "CoreState",
    "Measurement",
    "PARAM_TABLE",
    "ParamError",
    "Params",
    "StepOutput",
    "controller_id",
    "initial_state",
    "make_config",
    "step",
]
__version__ = "0.1.0"
