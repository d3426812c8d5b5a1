"""The compiled closed loops for tests about the vehicle (issue 26 item 4): their libraries
built on first use; a missing compiler skips locally and fails in CI (tests.support.require)."""

from __future__ import annotations

from collections.abc import Callable


def run_compiled3() -> Callable:
    """sim_plant.compiled.loop3.run_compiled3 (the compiled 3-D loop, byte-equal to run3 with
    the C core: tests/sim/test_compiled_loop3.py), its libraries built."""
    from tests.support import require
    from tests.support.cbuild import require_c_core

    require_c_core(module=False)
    from sim_plant.compiled import loop, loop3

    try:
        loop3._lib()
    except loop.CompiledUnavailable as exc:
        require.missing(str(exc))
    return loop3.run_compiled3


def run_compiled() -> Callable:
    """sim_plant.compiled.loop.run_compiled (the compiled 2-D loop, byte-equal to
    closed_loop.run with the C core: tests/sim/test_compiled_loop.py), its library built."""
    from tests.support import require
    from tests.support.cbuild import require_c_core

    require_c_core(module=False)
    from sim_plant.compiled import loop

    try:
        loop.library()
    except loop.CompiledUnavailable as exc:
        require.missing(str(exc))
    return loop.run_compiled
