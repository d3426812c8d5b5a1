"""Soak: one simulated hour with sensor noise and bounded adaptation, supervisor in the loop.

The hour is flown by the compiled closed loop (sim_plant.compiled: the C core and the plant in
C, issue 26): this test is about what an hour of noise does to the adaptation and the tracking,
not about which implementation runs it. The C core is the Python core bit for bit
(tests/c/test_c_equivalence.py, tests/c/test_c_closed_loop.py) and the compiled loop is
sim_plant.closed_loop.run with that core bit for bit (tests/sim/test_compiled_loop.py), at a
fraction of the time (issue 26 item 4: room in CI; 33 s before in the full suite). What that
costs: no hour-long run of the Python implementation itself; its long-run behaviour is held by
those equalities on every step of the shorter runs."""

from __future__ import annotations

import math

import numpy as np

from autopilot import ccore
from sim_plant.closed_loop import RunSpec, run
from sim_plant.compiled.loop import run_compiled
from sim_plant.models.sensors import SensorModel
from sim_plant.studies.paper import BOUNDED
from tests.support.cbuild import require_c_core


def test_one_hour_with_noise_and_bounded_adaptation() -> None:
    require_c_core(module=False)
    res = run_compiled(RunSpec(controller="saturated", duration_s=3600.0, params=dict(BOUNDED),
                               sensors=SensorModel(noise_scale=1.0, seed=42),
                               supervise=True, step_fn=ccore.make_c_step))
    s = res.summary
    c = res.columns
    D = res.data
    assert s["finite"] and s["steps"] == 720_000
    assert s["failsafe_events"] == []  # no failsafe fires
    t = D[:, c.index("t")]
    late = t > 60.0
    # errors stay bounded (measured, so noise included) after the approach
    assert np.abs(D[late, c.index("z_e")]).max() < 0.3
    assert np.abs(D[late, c.index("v_e")]).max() < math.radians(5)
    # every estimate within its projection box, no drift between the 2nd and the last 10 minutes
    for k in ("w0_norm", "w1_norm", "w2_norm"):
        n_rules = 27
        assert D[:, c.index(k)].max() <= BOUNDED["ROB_PROJ_W"] * math.sqrt(n_rules) + 1e-12
    E = D[:, c.index("E_hat")]
    assert E.max() <= BOUNDED["ROB_PROJ_E"] + 1e-12
    # tracking quality does not degrade over the hour (no drift-induced bursting)
    z = np.abs(D[:, c.index("z_e")])
    early = z[(t > 600) & (t < 1200)].mean()
    final = z[t > 3000].mean()
    assert final < 1.5 * early + 0.005


def test_supervisor_in_the_loop_is_quiet_in_case_i() -> None:
    # sanity: with the paper's law in Case I the supervisor stays quiet too
    res = run(RunSpec(controller="saturated", duration_s=60.0, supervise=True))
    assert res.summary["failsafe_events"] == []
