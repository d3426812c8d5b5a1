"""A scenario file's ``[faults]`` table onto a process's fault options (docs/faults.md): auv-sil
hands its faults to its children in the run's scenario file; each child sets the options of
the table's keys it has (``_`` for ``-``), those given on its command line excepted."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from ...run_spec import UsageError
from ...scenario import Scenario

__all__ = ["FAULT_KEYS", "apply_scenario_file", "apply_fault_table"]


def apply_scenario_file(a: argparse.Namespace, argv: Sequence[str]) -> None:
    """Set the fault options from the ``[faults]`` table of the ``--scenario`` file (those not
    given on the command line). The scenario itself is read by ``scenario_from_args``."""
    if not getattr(a, "scenario", None):
        return
    sc = Scenario.load(a.scenario)
    if sc.faults:
        given = {s.split("=")[0] for s in argv if s.startswith("--")}
        apply_fault_table(a, dict(sc.faults), given)


#: keys of a scenario file's [faults] table (docs/faults.md); each sets the option of the same
#: name (``_`` for ``-``) of the processes that have it, unless given on the command line
FAULT_KEYS = ("udp_drop", "udp_dup", "udp_corrupt", "udp_delay_ms", "udp_delay_share",
              "udp_window", "can_drop", "can_dup", "can_corrupt", "can_window", "fault_seed",
              "seed", "resend", "sensor_freeze", "nan_window", "servo_fault",
              "servo_report_faults", "kill")


def _fault_value(dest: str, val, current):
    """The option value of one [faults] entry. Raises TypeError, ValueError."""
    if dest in ("udp_window", "can_window", "nan_window", "sensor_freeze"):
        vals = val if isinstance(val, (list, tuple)) else [val]
        return ",".join(repr(float(v)) for v in vals)
    if dest == "servo_fault":
        if isinstance(val, str):
            return list(current) + [val]
        if not all(isinstance(v, str) for v in val):
            raise TypeError(val)
        return list(current) + list(val)
    if dest == "kill":
        return list(current) + (list(val) if isinstance(val, list) else [val])
    if dest == "servo_report_faults":
        if not isinstance(val, bool):
            raise TypeError(val)
        return val
    if isinstance(val, bool):
        raise TypeError(val)
    if dest == "fault_seed":
        if isinstance(val, float) and not val.is_integer():
            raise ValueError(val)
        return int(val)
    return float(val)


def apply_fault_table(a: argparse.Namespace, faults: dict, given: set) -> None:
    if not isinstance(faults, dict):
        raise UsageError("scenario file: [faults] must be a table")
    for key, val in faults.items():
        if key not in FAULT_KEYS:
            raise UsageError(f"scenario file: unknown key faults.{key} (one of "
                             f"{', '.join(FAULT_KEYS)})")
        dest = "fault_seed" if key == "seed" else key
        if not hasattr(a, dest) or f"--{dest.replace('_', '-')}" in given:
            continue  # not an option of this process, or given explicitly
        try:
            val = _fault_value(dest, val, getattr(a, dest))
        except (TypeError, ValueError):
            raise UsageError(f"scenario file: faults.{key} has a bad value {val!r}") from None
        setattr(a, dest, val)
