"""Bottom-following autopilot core for flight-style AUVs (Yu, Xiang, Wilson, Zhang).

The core (every module here but the I/O edge ``autopilot.runtime`` and the C binding
``autopilot.ccore``) is pure: it imports no socket, pymavlink or python-can (tests/test_purity.py
checks). See :mod:`autopilot.core`.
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
