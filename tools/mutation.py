#!/usr/bin/env python3
"""Mutation testing of the core, the supervisor, the seabed estimator and the plant port with
cosmic-ray (issue 23 item 8). Not part of CI: a sampled run takes ~10-20 minutes on 2 cores.

    .venv/bin/pip install -e '.[mutation]'
    .venv/bin/python tools/mutation.py                       # 20 mutants per module, seed 1
    .venv/bin/python tools/mutation.py --sample 40 --seed 7 --modules core,seabed
    .venv/bin/python tools/mutation.py --sample 0            # every mutant (hours)
    .venv/bin/python tools/mutation.py --list                # the modules and their tests

What it does: copies the tracked and untracked-but-not-ignored files of the tree (git ls-files)
into a temporary directory (cosmic-ray mutates the source file in place: never in the working
tree, where other tests run), and per module: ``cosmic-ray init`` (every mutant of the module),
draws ``--sample`` of them with ``--seed`` (the others are marked skipped in the session), runs
``cosmic-ray exec`` (each drawn mutant against the module's fast tests, :data:`MODULES`, with
``PYTHONPATH`` on the copy), and prints per module: drawn, killed, survived, timeouts (a
timeout counts as killed, as cosmic-ray counts it), incompetent, the kill rate, then each
surviving mutant (file, line, operator, diff). Not drawn: the mutants of two classes equivalent
here by construction (:data:`EQUIVALENT_OPERATORS`, identity for equality and back; a mutant
inside an annotation of a module with ``from __future__ import annotations``, never evaluated),
counted as ``equiv``. Exit 1 when the kill rate over all drawn mutants
is below ``--min-rate`` (default 0.90), 2 on a set-up error.
"""

from __future__ import annotations

import argparse
import ast
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: module key -> (source file, the fast tests of its area: pytest arguments). Each run is in
#: process (no SIL, no C build); a killed mutant stops at its first failure (-x).
MODULES: dict[str, tuple[str, tuple[str, ...]]] = {
    "core": ("autopilot/core.py", (
        "tests/test_equations.py", "tests/test_properties.py",
        "tests/test_closed_loop.py::test_case_ii_converges",
        "tests/test_bottom_follow.py::test_too_close_climbs_at_the_pitch_limit")),
    "supervisor": ("autopilot/supervisor.py", ("tests/test_supervisor.py",)),
    "seabed": ("autopilot/seabed.py", (
        "tests/test_bottom_follow.py", "-k",
        "not ardusub and not deterministic and not plots and not paper_seabed")),
    "plant_port": ("autopilot/runtime/plant_port.py", (
        "tests/test_plant_time.py", "tests/test_plant_binding.py",
        "tests/test_plant_resync.py")),
}

#: seconds a mutant's tests may take before it counts as a timeout (killed)
DEFAULT_TIMEOUT = 120.0


@dataclass
class Tally:
    """What happened to one module's drawn mutants."""

    total: int = 0  # mutants cosmic-ray generated
    excluded: int = 0  # of a class known to be equivalent (not drawn)
    drawn: int = 0
    killed: int = 0
    survived: int = 0
    timeouts: int = 0  # (among killed)
    incompetent: int = 0  # the test command could not start: neither killed nor survived
    survivors: list[str] = field(default_factory=list)

    @property
    def rate(self) -> float:
        """Killed over killed + survived (NaN when none was judged)."""
        judged = self.killed + self.survived
        return self.killed / judged if judged else float("nan")


def _copy_tree(dst: Path) -> None:
    """The tree's files as git lists them (tracked and untracked, not ignored) into dst."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           check=True, capture_output=True).stdout.split(b"\0")
    for raw in files:
        if not raw:
            continue
        rel = Path(os.fsdecode(raw))
        src = ROOT / rel
        if not src.is_file():  # (deleted but still listed)
            continue
        out = dst / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, out)


def _config(module_file: str, tests: tuple[str, ...], timeout: float) -> str:
    """The cosmic-ray session config (TOML) of one module."""
    cmd = " ".join([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                    *(_quote(t) for t in tests)])
    return (f'[cosmic-ray]\nmodule-path = "{module_file}"\ntimeout = {timeout}\n'
            f'excluded-modules = []\ntest-command = """{cmd}"""\n\n'
            f'[cosmic-ray.distributor]\nname = "local"\n')


def _quote(arg: str) -> str:
    """An argument of the test command (cosmic-ray splits it with shlex)."""
    return f"'{arg}'" if (" " in arg or not arg) else arg


#: operators whose mutants are equivalent here by construction: identity for equality and back
#: (``!=`` <-> ``is not`` on small ints, interned strings and None: the same result in CPython)
EQUIVALENT_OPERATORS = re.compile(r"ReplaceComparisonOperator_(\w+_Is(Not)?|Is(Not)?_\w+)$")


def _annotation_spans(source: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """(start, end) (line, col) of every annotation of a module that has ``from __future__
    import annotations`` (they are never evaluated: a mutant inside one is equivalent); none
    otherwise."""
    tree = ast.parse(source)
    if not any(isinstance(n, ast.ImportFrom) and n.module == "__future__"
               and any(a.name == "annotations" for a in n.names) for n in tree.body):
        return []
    spans = []
    for n in ast.walk(tree):
        anns = []
        if isinstance(n, ast.arg) and n.annotation is not None:
            anns.append(n.annotation)
        elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.returns is not None:
            anns.append(n.returns)
        elif isinstance(n, ast.AnnAssign):
            anns.append(n.annotation)
        for a in anns:
            spans.append(((a.lineno, a.col_offset), (a.end_lineno, a.end_col_offset)))
    return spans


def _equivalent(item, spans) -> bool:
    """A mutant of a class known to be equivalent (module doc): an identity/equality swap, or
    inside an unevaluated annotation."""
    for m in item.mutations:
        if EQUIVALENT_OPERATORS.search(m.operator_name):
            return True
        if any(a <= tuple(m.start_pos) and tuple(m.end_pos) <= b for a, b in spans):
            return True
    return False


def _sample(session: Path, source: Path, n: int, seed: int) -> tuple[int, int, int]:
    """Mark the equivalent mutants (:func:`_equivalent`) skipped, keep n of the others drawn
    with the seed (0: all), mark the rest skipped. Returns (generated, excluded, drawn)."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    spans = _annotation_spans(source.read_text())
    with use_db(str(session), WorkDB.Mode.open) as db:
        items = sorted(db.pending_work_items, key=lambda w: w.job_id)
        excluded = [w.job_id for w in items if _equivalent(w, spans)]
        ids = [w.job_id for w in items if w.job_id not in set(excluded)]
        keep = set(ids) if n <= 0 or n >= len(ids) else set(random.Random(seed).sample(ids, n))
        skip = excluded + [j for j in ids if j not in keep]
        if skip:
            db.set_multiple_results(skip, WorkResult(worker_outcome=WorkerOutcome.SKIPPED))
        return len(items), len(excluded), len(keep)


def _tally(session: Path, generated: int) -> Tally:
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    t = Tally(total=generated)
    with use_db(str(session), WorkDB.Mode.open) as db:
        for item, res in db.completed_work_items:
            if res.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            t.drawn += 1
            if res.test_outcome == TestOutcome.KILLED:
                t.killed += 1
                if (res.output or "").strip() == "timeout":
                    t.timeouts += 1
            elif res.test_outcome == TestOutcome.SURVIVED:
                t.survived += 1
                m = item.mutations[0]
                diff = "\n".join(ln for ln in (res.diff or "").splitlines()
                                 if ln.startswith(("+", "-"))
                                 and not ln.startswith(("+++", "---")))
                t.survivors.append(f"{m.module_path}:{m.start_pos[0]} {m.operator_name}\n"
                                   f"{diff}")
            else:
                t.incompetent += 1
    return t


def _run(cmd: list[str], cwd: Path, env: dict, log) -> None:
    r = subprocess.run(cmd, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {r.returncode} (log: {log.name})")


def run_module(key: str, work: Path, n: int, seed: int, timeout: float, log) -> Tally:
    """Init, sample and execute one module's session in the copy ``work``."""
    module_file, tests = MODULES[key]
    cfg = work / f".mutation-{key}.toml"
    session = work / f".mutation-{key}.sqlite"
    cfg.write_text(_config(module_file, tests, timeout))
    env = dict(os.environ, PYTHONPATH=str(work), PYTHONDONTWRITEBYTECODE="1")
    cr = [sys.executable, "-m", "cosmic_ray.cli"]
    _run([*cr, "init", str(cfg), str(session)], work, env, log)
    generated, excluded, _ = _sample(session, work / module_file, n, seed)
    # baseline: the tests must pass on the unmutated copy, else every mutant looks killed
    base = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                           *tests], cwd=work, env=env, stdout=log, stderr=subprocess.STDOUT)
    if base.returncode != 0:
        raise RuntimeError(f"{key}: its tests fail on the unmutated tree (log: {log.name})")
    _run([*cr, "exec", str(cfg), str(session)], work, env, log)
    t = _tally(session, generated)
    t.excluded = excluded
    return t


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modules", default=",".join(MODULES),
                    help=f"comma-separated subset of {', '.join(MODULES)}")
    ap.add_argument("--sample", type=int, default=20,
                    help="mutants drawn per module (0: all); default 20")
    ap.add_argument("--seed", type=int, default=1, help="the draw's seed (default 1)")
    ap.add_argument("--min-rate", type=float, default=0.90,
                    help="exit 1 below this kill rate over all drawn mutants (default 0.90)")
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT,
                    help=f"seconds per mutant's tests (default {DEFAULT_TIMEOUT:g})")
    ap.add_argument("--keep", type=Path, default=None,
                    help="work in this directory and keep it (sessions, log); default a "
                         "temporary one, removed")
    ap.add_argument("--list", action="store_true", help="print the modules and their tests")
    a = ap.parse_args(argv)
    keys = [k.strip() for k in a.modules.split(",") if k.strip()]
    bad = [k for k in keys if k not in MODULES]
    if bad:
        ap.error(f"unknown module(s) {', '.join(bad)} (known: {', '.join(MODULES)})")
    if a.list:
        for k in keys:
            print(f"{k:11s} {MODULES[k][0]:34s} {' '.join(MODULES[k][1])}")
        return 0
    try:
        import cosmic_ray  # noqa: F401
    except ImportError:
        print("mutation: cosmic-ray is not installed (pip install -e '.[mutation]')",
              file=sys.stderr)
        return 2
    work = a.keep if a.keep is not None else Path(tempfile.mkdtemp(prefix="auv-mutation-"))
    if a.keep is not None:
        if work.exists():
            shutil.rmtree(work)
        work.mkdir(parents=True)
    t0 = time.monotonic()
    tallies: dict[str, Tally] = {}
    try:
        _copy_tree(work)
        with open(work / ".mutation.log", "w") as log:
            for k in keys:
                t1 = time.monotonic()
                tallies[k] = run_module(k, work, a.sample, a.seed, a.timeout, log)
                tl = tallies[k]
                print(f"{k}: {tl.drawn} of {tl.total} mutants in "
                      f"{time.monotonic() - t1:.0f} s", flush=True)
    except RuntimeError as e:
        print(f"mutation: {e}", file=sys.stderr)
        return 2
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    print(f"\n{'module':11s} {'file':34s} {'drawn':>5s} {'of':>5s} {'equiv':>5s} {'killed':>6s} "
          f"{'surv':>5s} {'t/out':>5s} {'inc':>4s} {'rate':>7s}")
    tot = Tally()
    for k, tl in tallies.items():
        print(f"{k:11s} {MODULES[k][0]:34s} {tl.drawn:5d} {tl.total:5d} {tl.excluded:5d} "
              f"{tl.killed:6d} "
              f"{tl.survived:5d} {tl.timeouts:5d} {tl.incompetent:4d} {tl.rate:7.1%}")
        for f in ("total", "excluded", "drawn", "killed", "survived", "timeouts",
                  "incompetent"):
            setattr(tot, f, getattr(tot, f) + getattr(tl, f))
    print(f"{'all':11s} {'':34s} {tot.drawn:5d} {tot.total:5d} {tot.excluded:5d} "
          f"{tot.killed:6d} "
          f"{tot.survived:5d} {tot.timeouts:5d} {tot.incompetent:4d} {tot.rate:7.1%}")
    print(f"(seed {a.seed}, {a.sample or 'all'} per module, "
          f"{time.monotonic() - t0:.0f} s)")
    for tl in tallies.values():
        for s in tl.survivors:
            print(f"\nSURVIVED {s}")
    ok = tot.rate >= a.min_rate if tot.killed + tot.survived else False
    print(f"\nkill rate {tot.rate:.1%} {'>=' if ok else '<'} {a.min_rate:.0%}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
