#!/usr/bin/env python3
"""The attack suite: the hostile probes of issue 22, run against the product, as a table.

    .venv/bin/python tools/attack_suite.py                  # every area, into out/attacks
    .venv/bin/python tools/attack_suite.py --only gcs,disk  # some areas
    .venv/bin/python tools/attack_suite.py --out DIR --json DIR/attacks.json

Each area is a module of ``tools/attacks/`` with ``attacks(out) -> list[Result]``: it flies the
attack (a GCS flood and amplification, parameter tampering, CAN spoofers of both profiles, a
full log disk) against the real processes or the in-process chain and measures what the
vehicle did: overruns, failsafes, how long a spoofer held the fin, whether the vehicle looped,
whether the flight reached its end. A row is ``held`` when the vehicle's figure is within the
bound the issue sets. The exit status is 0 when every row held, 1 when one did not, 2 for a
usage error (an unknown area); an area that raises is reported as a row that did not hold, and
the other areas still run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import traceback
from pathlib import Path

TOOLS = Path(__file__).resolve().parent

from attacks import Result  # noqa: E402

#: area name -> module under tools/attacks/
AREAS = {"gcs": "attacks.gcs", "can": "attacks.can", "disk": "attacks.disk"}


def run_area(name: str, out: Path) -> tuple[list[Result], float]:
    """Run one area's attacks into ``out / name``; a failure becomes one row that did not hold.

    Returns the rows and the wall time [s] the area took."""
    t0 = time.monotonic()
    try:
        mod = importlib.import_module(AREAS[name])
        rows = list(mod.attacks(out / name))
    except Exception as exc:  # noqa: BLE001 - one broken area must not hide the others
        tb = traceback.format_exc(limit=3).strip().splitlines()[-1]
        rows = [Result(name, "(the area's attacks)", "ran", f"{type(exc).__name__}: {tb}"[:90],
                       "ran", False)]
    return rows, time.monotonic() - t0


def table(rows: list[Result]) -> str:
    """The rows as a fixed-width text table."""
    head = ("area", "attack", "figure", "value", "bound", "held")
    cells = [head] + [(r.area, r.attack, r.figure, str(r.value), str(r.bound),
                       "yes" if r.held else "NO") for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head))]
    lines = ["  ".join(c[i].ljust(widths[i]) for i in range(len(head))).rstrip() for c in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="attack_suite", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/attacks", help="folder for every attack's runs")
    p.add_argument("--only", default=",".join(AREAS),
                   help=f"comma-separated areas ({', '.join(AREAS)})")
    p.add_argument("--json", default=None, help="also write the rows as JSON here")
    a = p.parse_args(argv)
    areas = [s.strip() for s in a.only.split(",") if s.strip()]
    unknown = [s for s in areas if s not in AREAS]
    if unknown or not areas:
        print(f"attack_suite: error: unknown area(s) {unknown or a.only!r} "
              f"(known: {', '.join(AREAS)})", file=sys.stderr)
        return 2
    out = Path(a.out)
    rows: list[Result] = []
    for name in areas:
        got, wall = run_area(name, out)
        print(f"attack_suite: {name}: {len(got)} rows in {wall:.1f} s", file=sys.stderr)
        rows += got
    print(table(rows))
    bad = [r for r in rows if not r.held]
    print(f"\n{len(rows) - len(bad)} of {len(rows)} held")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps([r._asdict() for r in rows], indent=1) + "\n")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
