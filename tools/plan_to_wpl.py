#!/usr/bin/env python3
"""Convert a QGroundControl .plan into a QGC WPL 110 file MAVProxy can ``wp load``.

    python tools/plan_to_wpl.py survey.plan -o survey.waypoints [--drop-unsupported]
                                [--supported 16,20,21]

The plan is read by :func:`autopilot.mission_files.read_qgc_plan` (home from
plannedHomePosition as item 0, survey and corridor-scan items expanded into the items QGC
generated, DO_JUMP aimed by seq) and written by :func:`~autopilot.mission_files.write_wpl`
(MAVProxy's own format). Items whose command the autopilot does not execute (``--supported``;
by default ``autopilot.mission.SUPPORTED_COMMANDS``, the commands its ``check_item`` accepts)
are listed on stdout, and with ``--drop-unsupported`` left out (the rest renumbered, a DO_JUMP
re-aimed). The mission holds at most 100 items, home included: a longer one is refused (after
the dropping).

Each note (and the summary) is one line on stdout; bad input (no such file, a plan the reader
refuses, too many items, an unwritable output) gives one line on stderr and exit 2, and no
output file.
"""

from __future__ import annotations

import argparse
import sys

# the default of --supported: the MAV_CMD values autopilot.mission executes (its check_item
# accepts): NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, DO_CHANGE_SPEED
from autopilot.mission import SUPPORTED_COMMANDS
from autopilot.mission_files import (
    MAX_ITEMS,
    MissionFileError,
    command_name,
    drop_unsupported,
    read_qgc_plan,
    write_wpl,
)

PROG = "plan_to_wpl"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{PROG}: error: {message}\n")


def _commands(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(c) for c in text.split(",") if c.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of MAV_CMD "
                                         f"numbers") from None
    if not out or any(not 0 <= c <= 65535 for c in out):
        raise argparse.ArgumentTypeError(f"{text!r}: MAV_CMD numbers 0..65535 are needed")
    return out


def convert(plan_bytes: bytes, supported: tuple[int, ...], drop: bool) -> tuple[str, list[str]]:
    """The WPL text of a plan, and the notes (one line each) on unsupported items.

    :raises MissionFileError: the plan is refused, or the mission has more than 100 items.
    """
    items = read_qgc_plan(plan_bytes, max_items=None)
    if drop:
        items, notes = drop_unsupported(items, supported)
    else:
        notes = [f"seq {it.seq}: command {it.command} ({command_name(it.command)}) is not "
                 f"supported (kept; --drop-unsupported drops it)"
                 for it in items[1:] if it.command not in supported]
    if len(items) > MAX_ITEMS:
        hint = "" if drop else " (--drop-unsupported may bring it down)"
        raise MissionFileError(f"{len(items)} mission items with home: more than {MAX_ITEMS} "
                               f"(the most a mission holds){hint}")
    return write_wpl(items), notes


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("plan", help="the QGroundControl .plan file")
    ap.add_argument("-o", "--output", required=True, help="the WPL file to write")
    ap.add_argument("--drop-unsupported", action="store_true",
                    help="leave out the items whose command is not supported")
    ap.add_argument("--supported", type=_commands, default=SUPPORTED_COMMANDS,
                    metavar="CMD,CMD,...",
                    help="the MAV_CMD numbers the autopilot executes (default: "
                         f"{','.join(map(str, SUPPORTED_COMMANDS))})")
    a = ap.parse_args(argv)
    try:
        with open(a.plan, "rb") as f:
            data = f.read()
    except OSError as exc:
        print(f"{PROG}: error: {a.plan}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        text, notes = convert(data, a.supported, a.drop_unsupported)
    except MissionFileError as exc:
        print(f"{PROG}: error: {a.plan}: {exc}", file=sys.stderr)
        return 2
    try:
        with open(a.output, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as exc:
        print(f"{PROG}: error: {a.output}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"{PROG}: {note}")
    print(f"{PROG}: wrote {text.count(chr(10)) - 1} items to {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
