"""The engines a study flies its runs with (issue 26), one place for every study (the
robustness campaign, the seabed study): ``compiled`` (the default:
:func:`sim_plant.compiled.loop.run_compiled`, the whole closed loop in C) or ``python``
(:func:`sim_plant.closed_loop.run`, the reference and the SIL's twin). The two give the same
rows (docs/compiled.md; tests/studies/test_campaign_engine.py, test_seabed_engine.py)."""

from __future__ import annotations

import logging

from ..closed_loop import RunResult, RunSpec, run

__all__ = ["ENGINES", "DEFAULT_ENGINE", "check_engine", "fly"]

log = logging.getLogger(__name__)

ENGINES: tuple[str, ...] = ("compiled", "python")
DEFAULT_ENGINE = "compiled"


def check_engine(engine: str) -> str:
    """``engine`` if it is one of ENGINES.

    Raises:
        ValueError: another name (one line naming the choices)."""
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    return engine


def fly(spec: RunSpec, engine: str = DEFAULT_ENGINE) -> tuple[RunResult, str]:
    """Fly ``spec`` with ``engine``; returns (the result, the engine that flew it).

    ``compiled``: :func:`sim_plant.compiled.loop.run_compiled` (imported on first use: it
    builds its library); a spec it refuses (``NotCompiled``: a feature it does not fly) is
    flown by the Python engine, and the second item says ``python``. ``python``:
    :func:`sim_plant.closed_loop.run` (the Python core unless ``spec.step_fn`` names another).

    Raises:
        ValueError: an unknown engine; what closed_loop.run raises (a bad spec, PlantError).
        sim_plant.compiled.loop.CompiledUnavailable (an OSError): no C compiler or library."""
    if check_engine(engine) == "compiled":
        from ..compiled.loop import NotCompiled, run_compiled

        try:
            return run_compiled(spec), "compiled"
        except NotCompiled as exc:
            log.debug("compiled engine refused the run (%s); flying it in Python", exc)
    return run(spec), "python"
