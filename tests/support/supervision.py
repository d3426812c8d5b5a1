"""The supervisor flown over a sequence of inputs, for the tests of the pure state machine."""

from __future__ import annotations

from collections.abc import Iterable

from autopilot.params import Params
from autopilot.supervisor import Decision, SupervisorInput, SupervisorState, supervise

__all__ = ["P", "H", "fly", "first"]

P = Params()
H = 0.005  # s, the default control period (CTRL_RATE_HZ = 200)


def fly(inputs: Iterable[SupervisorInput], p: Params = P,
        s: SupervisorState | None = None) -> tuple[SupervisorState, list[tuple[float, Decision]]]:
    """Run the supervisor over the inputs: (final state, [(t [s], Decision)])."""
    s = s or SupervisorState()
    out = []
    for inp in inputs:
        s, d = supervise(p, s, inp)
        out.append((inp.t, d))
    return s, out


def first(out: list[tuple[float, Decision]], trig) -> float | None:
    """The first time [s] ``trig`` is active in ``out`` (None: never)."""
    return next((t for t, d in out if trig in d.active), None)
