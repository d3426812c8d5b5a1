"""``auv-autopilot`` in the SIL harness: the flight software with link faults around it.

    python -m sim_plant.processes.harness.autopilot_node [fault options] [auv-autopilot options]

The fault options are those of :func:`sim_plant.processes.harness.faults.add_link_fault_args`
(``--udp-drop P``, ``--udp-dup P``, ``--udp-corrupt P``, ``--udp-delay-ms MS``,
``--udp-delay-share P``, ``--udp-window T0,T1``, ``--can-drop P``, ``--can-dup P``,
``--can-corrupt P``, ``--can-window T0,T1``, ``--fault-seed N``), or the ``[faults]`` table of the
``--scenario`` file (an option given on the command line wins); every other argument goes to
:func:`autopilot.runtime.main.main` unchanged. The UDP decisions use ``--fault-seed`` + 1 (not
the plant's draws), the CAN decisions ``--fault-seed`` (+ 7919 inside :class:`FaultyBus`).

The faults are put around the links by composition: ``main`` is given ``wrap_links``, which the
autopilot calls once with its plant endpoint and CAN bus. After it returns,
``<--out>/faults.json`` holds ``{"udp_sent": counts | null, "can_sent": counts | null}`` (null:
that link had no faults). The exit status is the autopilot's (2 also for a bad fault option).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from .faults import (
    add_link_fault_args,
    can_config_from_args,
    make_link_wrapper,
    udp_config_from_args,
)

__all__ = ["main", "build_parser"]

PROG = "auv-autopilot"


def build_parser() -> argparse.ArgumentParser:
    """The harness's own options (the rest is the autopilot's)."""
    p = argparse.ArgumentParser(prog=f"{PROG} (SIL harness)", add_help=False, allow_abbrev=False,
                                description=__doc__.split("\n\n")[0])
    add_link_fault_args(p)
    return p


def _peek(argv: Sequence[str]) -> argparse.Namespace:
    """``--out`` and ``--scenario`` of the autopilot's arguments (left in them)."""
    p = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    p.add_argument("--out", default=None)
    p.add_argument("--scenario", default=None)
    return p.parse_known_args(list(argv))[0]


def _apply_scenario_faults(a: argparse.Namespace, path: str, argv: Sequence[str]) -> None:
    """The fault options from the ``[faults]`` table of the scenario file (auv-sil hands its
    faults to the children that way), those given on the command line excepted."""
    from sim_plant.processes.harness.fault_table import apply_fault_table
    from sim_plant.scenario import Scenario

    faults = Scenario.load(path).faults  # ScenarioError (a ValueError) for a bad file
    if faults:
        given = {s.split("=")[0] for s in argv if s.startswith("--")}
        apply_fault_table(a, dict(faults), given)


def write_counts(out: str, counts: dict) -> Path:
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    path = d / "faults.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(counts, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def main(argv: Sequence[str] | None = None, *, run: Callable[..., int] | None = None) -> int:
    """Parse the fault options, run ``run(rest, wrap_links=...)`` (default
    :func:`autopilot.runtime.main.main`), write ``faults.json``; the run's exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if run is None:
        from autopilot.runtime.main import main as run
    p = build_parser()
    a, rest = p.parse_known_args(argv)
    if "-h" in rest or "--help" in rest:
        p.print_help()
        print()
    peek = _peek(rest)
    try:
        if peek.scenario:
            _apply_scenario_faults(a, peek.scenario, argv)
        udp_cfg = udp_config_from_args(a, seed_offset=1)  # not the plant's draws
        can_cfg = can_config_from_args(a)
    except ValueError as exc:  # UsageError and ScenarioError are ValueErrors
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    wrap_links, counts = make_link_wrapper(udp_cfg, can_cfg)
    try:
        status = run(rest, wrap_links=wrap_links)
    finally:
        if peek.out:
            write_counts(peek.out, counts())
    return status


if __name__ == "__main__":
    sys.exit(main())
