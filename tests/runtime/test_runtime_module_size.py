"""No module of the runtime over about 400 lines, each with one job (issue 23, item 2).

Every module of ``autopilot/runtime/`` is at most :data:`MAX_LINES` lines (400 and a little room,
so a docstring line added to a module near the limit does not force a split). A module that
outgrows it is split at its seams (as gcs_port into gcs_telemetry, gcs_commands, gcs_receive
and gcs_signing), the original module re-exporting what moved.
"""

from __future__ import annotations

import pathlib

RUNTIME = pathlib.Path(__file__).resolve().parents[2] / "autopilot" / "runtime"
MAX_LINES = 420


def test_every_runtime_module_is_at_most_about_400_lines() -> None:
    mods = sorted(RUNTIME.glob("*.py"))
    assert len(mods) >= 15, mods
    sizes = {p.name: len(p.read_text().splitlines()) for p in mods}
    over = {name: n for name, n in sizes.items() if n > MAX_LINES}
    assert not over, (f"modules of autopilot/runtime/ over {MAX_LINES} lines (issue 23, item "
                      f"2: split them at their seams): "
                      + ", ".join(f"{name} {n}" for name, n in sorted(over.items())))
