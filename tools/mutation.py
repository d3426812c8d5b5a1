#!/usr/bin/env python3
"""Mutation testing of the core, the supervisor, the seabed estimator and the navigation port
(autopilot/runtime/nav_port.py) with cosmic-ray (issue 23 item 8). Not part of CI: a sampled run
takes ~10-20 minutes on 2 cores.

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
the self-comparison NaN tests ``x == x`` made ``x <= x`` / ``x >= x``, and the single mutants
listed, each with its reason, in :data:`EQUIVALENT_MUTANTS`; all counted as ``equiv``. Exit 1 when the kill rate over all drawn mutants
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
        "tests/core/test_equations.py", "tests/core/test_properties.py", "tests/core/test_mutants_core.py",
        "tests/sim/test_closed_loop.py::test_case_ii_converges",
        "tests/core/test_bottom_follow.py::test_too_close_climbs_at_the_pitch_limit")),
    "supervisor": ("autopilot/supervisor.py", (
        "tests/core/test_supervisor.py", "tests/core/test_mutants_supervisor.py")),
    "seabed": ("autopilot/seabed.py", (
        "tests/core/test_mutants_seabed.py", "tests/core/test_bottom_follow.py", "-k",
        "not ardusub and not deterministic and not plots and not paper_seabed")),
    "nav_port": ("autopilot/runtime/nav_port.py", (
        "tests/runtime/test_plant_time.py", "tests/runtime/test_plant_binding.py",
        "tests/sil_can/test_plant_resync.py")),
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


#: single mutants equivalent here (no observable difference possible), each (module file, the
#: source line, the mutated line, both stripped, and why): not drawn, counted as ``equiv``
EQUIVALENT_MUTANTS: tuple[tuple[str, str, str, str], ...] = (
    ("autopilot/core.py",
     "if not _finite_meas(m) or (dt is not None and not (0.0 < dt < math.inf)):",
     "if not _finite_meas(m) or (dt is not None and not (0.0 < dt != math.inf)):",
     "once 0 < dt holds (NaN fails it), dt < inf and dt != inf agree for every float"),
    ("autopilot/core.py",
     "and (sbt is None or (math.isfinite(sb.z0) and math.isfinite(sb.z1)",
     "and (sbt is None or (math.isfinite(sb.z0) or math.isfinite(sb.z1)",
     "z0 non-finite with z1 finite needs |z_d| ~ 1e308 before the step (|z1|, |ds| are "
     "bounded): z_e and the command are non-finite first, refused by the same check"),
    ("autopilot/core.py", "f_q = 0.0", "f_q = 1.0",
     "a fuzzy law's f_q in hist is never read: only (9) reads it, and CTRL_TYPE is a reset "
     "parameter (a change starts from initial_state, hist empty)"),
    ("autopilot/seabed.py", "NO_RANGES = RangeInput(_TRACK, (_NAN,) * N_BEAMS, (0.0,) * N_BEAMS)",
     "NO_RANGES = RangeInput(_TRACK, (_NAN,) * N_BEAMS, ( 1.0,) * N_BEAMS)",
     "every range is NaN (no reading): no age is ever read"),
    ("autopilot/seabed.py", "NO_RANGES = RangeInput(_TRACK, (_NAN,) * N_BEAMS, (0.0,) * N_BEAMS)",
     "NO_RANGES = RangeInput(_TRACK, (_NAN,) * N_BEAMS, ( -1.0,) * N_BEAMS)",
     "every range is NaN (no reading): no age is ever read"),
    ("autopilot/seabed.py", "return SeabedState((0.0,) * N_CELLS, (0.0,) * N_CELLS, (0.0,) * N_CELLS, "
     "z, 0.0, z, _TRACK, 0.0, 0, (0,) * N_REJECT, (0.0,) * N_BEAMS, (0,) * N_BEAMS, 0.0)",
     "return SeabedState((0.0,) * N_CELLS, (0.0,) * N_CELLS, (0.0,) * N_CELLS, z, 0.0, z, "
     "_TRACK, 1.0, 0, (0,) * N_REJECT, (0.0,) * N_BEAMS, (0,) * N_BEAMS, 0.0)",
     "t_valid is read only once a reading was accepted, and the first accepted one sets it"),
    ("autopilot/seabed.py", "return SeabedState((0.0,) * N_CELLS, (0.0,) * N_CELLS, (0.0,) * N_CELLS, "
     "z, 0.0, z, _TRACK, 0.0, 0, (0,) * N_REJECT, (0.0,) * N_BEAMS, (0,) * N_BEAMS, 0.0)",
     "return SeabedState((0.0,) * N_CELLS, (0.0,) * N_CELLS, (0.0,) * N_CELLS, z, 0.0, z, "
     "_TRACK, -1.0, 0, (0,) * N_REJECT, (0.0,) * N_BEAMS, (0,) * N_BEAMS, 0.0)",
     "t_valid is read only once a reading was accepted, and the first accepted one sets it"),
    ("autopilot/core.py", "if aw >= 2:", "if aw == 2:", "ROB_AW <= 2 by its bounds"),
    ("autopilot/core.py", "if T > 0.0 or T_x > 0.0:", "if T > 0.0 or T_x > -1.0:",
     "the block only runs its `T > 0` and `T_x > 0` branches: entered with both 0 it does nothing"),
    ("autopilot/core.py", "if T > 0.0 or T_x > 0.0:", "if T > -1.0 or T_x > 0.0:",
     "the block only runs its `T > 0` and `T_x > 0` branches: entered with both 0 it does nothing"),
    ("autopilot/supervisor.py", "elif act == _DISARM:", "elif act >= _DISARM:",
     "only NONE or DISARM reach this branch (NEUTRAL, SURFACE are taken above)"),
    ("autopilot/supervisor.py", "if on:  # a condition on: the full step",
     "if not on:  # a condition on: the full step",
     "the quiet fast path only saves work: the full path decides the same on a quiet step, "
     "and no step has every condition on (SENSOR on means PITCH, DEPTH, HEIGHT off)"),
    ("autopilot/supervisor.py",
     "i.core_status == _NONFINITE_UPDATE or not math.isfinite(i.est_max)",
     "i.core_status >= _NONFINITE_UPDATE or not math.isfinite(i.est_max)",
     "the core's statuses are 0..2 (shared.toml [status]): NONFINITE_UPDATE is the largest"),
    ("autopilot/supervisor.py", "if i.gcs_link and p.fs_gcs_tmo_s > 0:",
     "if i.gcs_link and p.fs_gcs_tmo_s != 0:", "FS_GCS_TMO_S >= 0 by its bounds"),
    ("autopilot/supervisor.py",
     "c = limit if cmd > limit else (-limit if cmd < -limit else cmd)",
     "c = limit if cmd >= limit else (-limit if cmd < -limit else cmd)",
     "at cmd == limit both branches give the same value"),
    ("autopilot/supervisor.py",
     "c = limit if cmd > limit else (-limit if cmd < -limit else cmd)",
     "c = limit if cmd > limit else (-limit if cmd <= -limit else cmd)",
     "at cmd == -limit both branches give the same value"),
    ("autopilot/supervisor.py", "core_status: int = 0  # autopilot.core STATUS_* of the last step",
     "core_status: int = 1  # autopilot.core STATUS_* of the last step",
     "only NONFINITE_UPDATE (2) is read: a default of 0 or 1 is no fault alike"),
    ("autopilot/supervisor.py", "core_status: int = 0  # autopilot.core STATUS_* of the last step",
     "core_status: int = -1  # autopilot.core STATUS_* of the last step",
     "only NONFINITE_UPDATE (2) is read: a default of 0 or -1 is no fault alike"),
    ("autopilot/supervisor.py", "est_max: float = 0.0  # largest |estimate| in the core",
     "est_max: float = 1.0  # largest |estimate| in the core",
     "FS_EST_MAX >= 1 by its bounds: est_max > FS_EST_MAX is false for 0 and 1 alike"),
    ("autopilot/supervisor.py", "est_max: float = 0.0  # largest |estimate| in the core",
     "est_max: float = -1.0  # largest |estimate| in the core",
     "FS_EST_MAX >= 1 by its bounds: est_max > FS_EST_MAX is false for 0 and -1 alike"),
    ("autopilot/supervisor.py",
     "z_e: float = 0.0  # m, cross-path error (negative: above the path)",
     "z_e: float = 1.0  # m, cross-path error (negative: above the path)",
     "only HEIGHT reads z_e, above the path: -z_e > FS_HEIGHT_M >= 0.1 is false for 0 and 1"),
    ("autopilot/supervisor.py", "SENSOR = 0", "SENSOR = -1",
     "trigger values are only identities and an order (sorted): -1 stays the first"),
    ("autopilot/supervisor.py",
     "SERVO_CONFLICT = 9  # two sources on the servo link (commands or statuses): a spoofer",
     "SERVO_CONFLICT = 10  # two sources on the servo link (commands or statuses): a spoofer",
     "trigger values are only identities and an order (sorted): 10 stays the last"),
)


def _gt0(module_file: str, line: str, what: str, nth: int = 0) -> tuple[str, str, str, str]:
    """The mutant ``x > 0.0`` -> ``x != 0.0`` (the nth ``> 0.0`` of the line) where x cannot be
    negative (``what`` says why): both tests agree."""
    i = -1
    for _ in range(nth + 1):
        i = line.index(" > 0.0", i + 1)
    mutated = line[:i] + " != 0.0" + line[i + len(" > 0.0"):]
    return (module_file, line, mutated, f"{what}: > 0 and != 0 agree")


EQUIVALENT_MUTANTS += (
    _gt0("autopilot/core.py", "if T > 0.0:", "FLT_*_S >= 0 by their bounds"),
    _gt0("autopilot/core.py", "if T > 0.0 or T_x > 0.0:", "FLT_Z_S >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if T > 0.0 or T_x > 0.0:", "FLT_X_S >= 0 by its bounds", 1),
    _gt0("autopilot/core.py", "if T_x > 0.0:", "FLT_X_S >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if gs > 0.0 and ctrl != 0:", "GS_ZE_M >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if phi > 0.0:", "ROB_SGN_BL >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if p.rob_proj_w > 0.0:", "ROB_PROJ_W >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if p.rob_proj_e > 0.0:", "ROB_PROJ_E >= 0 by its bounds"),
    _gt0("autopilot/core.py", "if sigma > 0.0:", "ROB_LEAK >= 0 by its bounds"),
    _gt0("autopilot/seabed.py", "if ci[sl] == j and cn[sl] > 0.0:",
         "cell_n counts readings (0 empty)"),
    _gt0("autopilot/seabed.py", "fresh = not (ci[sl] == i and cn[sl] > 0.0)",
         "cell_n counts readings (0 empty)"),
    _gt0("autopilot/seabed.py", "if tau > 0.0:", "SB_CURV_TAU_M >= 0 by its bounds"),
)

#: a self-comparison ``x == x`` (the NaN test) turned into ``x <= x`` or ``x >= x``: the same
#: result for every float (False only for NaN)
_SELF_EQ = re.compile(r"(?<![\w.])([A-Za-z_][\w.]*(?:\[[^\]]*\])?) (==|<=|>=) \1(?![\w.\[])")


def _self_compare_swap(orig: str, mutated: str) -> bool:
    """``mutated`` is ``orig`` with one self-comparison ``x == x`` made ``x <= x`` / ``x >= x``."""
    for m in _SELF_EQ.finditer(mutated):
        if m.group(2) == "==":
            continue
        a, b = m.span(2)
        if mutated[:a] + "==" + mutated[b:] == orig:
            return True
    return False


def _mutated_line(source: str, item) -> tuple[str, str] | None:
    """(source line, mutated line), both stripped, of a single-mutation work item (None when
    cosmic-ray cannot apply it here); the lines that differ, joined, if it changes more than
    one."""
    import cosmic_ray.plugins
    from cosmic_ray.mutating import mutate_code

    if len(item.mutations) != 1:
        return None
    m = item.mutations[0]
    op = cosmic_ray.plugins.get_operator(m.operator_name)(**(m.operator_args or {}))
    mutated = mutate_code(source, op, m.occurrence)
    if mutated is None:
        return None
    # the lines that differ (a mutant may join a continuation line to the one before), their
    # whitespace collapsed
    a, b = source.splitlines(), mutated.splitlines()
    i = 0
    while i < min(len(a), len(b)) and a[i] == b[i]:
        i += 1
    j = 0
    while j < min(len(a), len(b)) - i and a[-1 - j] == b[-1 - j]:
        j += 1
    return " ".join(" ".join(a[i:len(a) - j]).split()), " ".join(" ".join(b[i:len(b) - j]).split())


def _equivalent_mutant(module_file: str, source: str, item) -> str | None:
    """Why the work item is a listed equivalent mutant (:data:`EQUIVALENT_MUTANTS`, or a
    self-comparison swap), or None."""
    lines = _mutated_line(source, item)
    if lines is None:
        return None
    orig, mut = lines
    for f, o, mm, why in EQUIVALENT_MUTANTS:
        if f == module_file and " ".join(o.split()) == orig and " ".join(mm.split()) == mut:
            return why
    if _self_compare_swap(orig, mut):
        return "x == x and x <= x (x >= x) agree for every float"
    return None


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


def _sample(session: Path, source: Path, n: int, seed: int,
            module_file: str = "") -> tuple[int, int, int]:
    """Mark the equivalent mutants (:func:`_equivalent`, :func:`_equivalent_mutant`) skipped,
    keep n of the others drawn with the seed (0: all), mark the rest skipped. Returns
    (generated, excluded, drawn)."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    text = source.read_text()
    spans = _annotation_spans(text)
    with use_db(str(session), WorkDB.Mode.open) as db:
        items = sorted(db.pending_work_items, key=lambda w: w.job_id)
        excluded = [w.job_id for w in items if _equivalent(w, spans)
                    or _equivalent_mutant(module_file, text, w) is not None]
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
    generated, excluded, _ = _sample(session, work / module_file, n, seed, module_file)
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
