"""The C core's finiteness check of the adaptive update (22) / (34) (``auv_w_finite``,
firmware_c/src/auv_core.c) against the Python core.

The C step proves "every updated estimate is finite" from a bound (memberships in [0, 1], the
norms of W, the rates, h, h sigma) and walks the rules element by element only when the bound
does not hold. These tests drive that exact path, where the answer can go either way: estimates
and rates near the largest double (an update that overflows is refused without the projection
and clipped back to a finite value with it), sums of squares that overflow while every update is
finite, NaN and inf estimates, NaN memberships; with the anti-windup freezing the rates and
without. Each step is compared with ``autopilot.core.step`` bit for bit (status, command, the
whole new state, the diagnostics but the logged norms), and the float build's status with what
float arithmetic gives near FLT_MAX.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from autopilot import core
from autopilot.params import Params
from tests.support.c_vectors import flat_diag, flat_state
from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

#: the logged norms of W (core.w_norms, numpy) overflow for estimates near DBL_MAX: expected
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")

DMAX = sys.float_info.max
#: the vehicle 5 m above the path (the saturated law clips, the anti-windup freezes the rates)
M_OFF = core.Measurement(0.0, 0.0, 15.0, 0.0, 1.25, 0.0, 0.0)
#: the vehicle at the path (the law does not clip)
M_ON = core.Measurement(0.0, 0.0, 20.0, 0.05, 1.25, 0.01, 0.02)


def _one_step(over: dict, W_fn, m: core.Measurement, warm: int = 3):
    """`warm` ordinary steps (history, filters), then W replaced by W_fn(W) and one step, in both
    cores from the same state; returns (Python output, Python state, C output, C state)."""
    cfg = core.make_config(Params(over))
    c_step = ccore.make_c_step(cfg)
    st = core.initial_state(cfg)
    for k in range(warm):
        st, _ = core.step(cfg, st, m._replace(t=k * cfg.h))
    st = st._replace(W=W_fn(np.array(st.W, dtype=float)))
    m1 = m._replace(t=warm * cfg.h)
    with np.errstate(all="ignore"):
        sp, op = core.step(cfg, st, m1)
    sc, oc = c_step(cfg, st, m1)
    return op, sp, oc, sc


def _same(op, sp, oc, sc) -> None:
    assert oc.status == op.status
    assert oc.delta_c == op.delta_c or (math.isnan(oc.delta_c) and math.isnan(op.delta_c))
    assert np.array_equal(flat_state(sc), flat_state(sp), equal_nan=True)
    if op.diag is not None:
        # the logged norms of W aside (numpy's pairwise sum of squares, never fed back)
        assert np.array_equal(np.asarray(flat_diag(oc.diag)[:-3], dtype=float),
                              np.asarray(flat_diag(op.diag)[:-3], dtype=float), equal_nan=True)


def _set(v: float, row: int | None = None, rule: int | None = None):
    def f(W: np.ndarray) -> np.ndarray:
        W = W.copy()
        rows = slice(None) if row is None else row
        rules = slice(None) if rule is None else rule
        W[rows, rules] = v
        return W
    return f


#: q = 1e150 (low-passed to 1.1e149): q_e and A about 1e149, the w1 rate about -1e298, so an
#: estimate at -DBL_MAX overflows
M_FAR = M_OFF._replace(q=1e150)
OK, REFUSED = core.STATUS_OK, core.STATUS_NONFINITE_UPDATE

# (name, parameters, estimates, measurement, expected Python status of the saturated law)
CASES = [
    # the w1 rate pushes -DBL_MAX over: -inf, refused without the projection ...
    ("overflow_noproj", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(-DMAX, 1), M_FAR, REFUSED),
    ("overflow_noproj_one", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(-DMAX, 1, 14), M_FAR,
     REFUSED),
    # ... clipped back to -ROB_PROJ_W with it: finite, accepted
    ("overflow_proj", {"ROB_PROJ_W": 5.0, "ROB_AW": 0}, _set(-DMAX, 1), M_FAR, OK),
    # the anti-windup freezes the w1 rate (the law clips): the frozen update is finite
    ("overflow_frozen", {"ROB_PROJ_W": 0.0, "ROB_AW": 1}, _set(-DMAX, 1), M_FAR, OK),
    ("overflow_frozen2", {"ROB_PROJ_W": 0.0, "ROB_AW": 2}, _set(-DMAX, 1), M_FAR, OK),
    # estimates at +-DBL_MAX that the rates move away from the edge or not at all: accepted
    ("max_finite_w0", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(DMAX, 0), M_OFF, OK),
    ("max_finite_w1", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(DMAX, 1), M_FAR, OK),
    ("max_finite_w2", {"ROB_PROJ_W": 0.0, "ROB_AW": 1}, _set(-DMAX, 2), M_ON, OK),
    # every element huge: the sum of squares overflows (no bound) but no update does
    ("huge_norm", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(1e307), M_OFF, OK),
    ("huge_norm_leak", {"ROB_PROJ_W": 0.0, "ROB_AW": 0, "ROB_LEAK": 0.5}, _set(1e307), M_OFF,
     OK),
    # about the bound's threshold (DBL_MAX / 16), both sides
    ("threshold_below", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(DMAX / 200.0, 1, 4), M_OFF, OK),
    ("threshold_above", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(DMAX / 8.0, 1, 4), M_OFF, OK),
    # huge rates, the estimates small or huge
    ("huge_rate", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(0.0), M_FAR, None),
    ("huge_rate_w", {"ROB_PROJ_W": 0.0, "ROB_AW": 0}, _set(1e300), M_OFF._replace(q=1e5),
     None),
    ("overflow_rate", {"ROB_PROJ_W": 5.0}, _set(0.0), M_OFF._replace(q=1e300), REFUSED),
    # NaN and inf estimates, with and without the projection
    ("nan_w", {"ROB_PROJ_W": 5.0}, _set(math.nan, 2, 0), M_OFF, REFUSED),
    ("inf_w_proj", {"ROB_PROJ_W": 5.0, "ROB_AW": 0}, _set(math.inf, 0, 5), M_OFF, None),
    ("inf_w_noproj", {"ROB_PROJ_W": 0.0}, _set(-math.inf, 1, 5), M_ON, REFUSED),
    # guidance terms that are not finite: NaN memberships
    ("nan_membership", {"ROB_PROJ_W": 5.0}, _set(0.0), M_OFF._replace(z=1e308, x=-1e308),
     None),
    # the ordinary case (the bound holds), clipping and not
    ("ordinary_sat", {}, _set(0.3), M_OFF, OK),
    ("ordinary_lin", {}, _set(0.3), M_ON, OK),
]


@pytest.mark.parametrize("ctrl", [1, 2])
@pytest.mark.parametrize("name,over,W_fn,m,want", CASES, ids=[c[0] for c in CASES])
def test_exact_path_equals_python(name, over, W_fn, m, want, ctrl):
    """The step through the exact check (or the bound) equals the Python core bit for bit."""
    op, sp, oc, sc = _one_step({"CTRL_TYPE": ctrl, **over}, W_fn, m)
    if want is not None and ctrl == 2:
        assert op.status == want, (name, op.status)
    _same(op, sp, oc, sc)


def test_frozen_cases_clip():
    """The anti-windup cases above do freeze the rates: the saturated law clips there."""
    for name, over, W_fn, m, _ in CASES:
        if "frozen" in name or name == "ordinary_sat":
            op, *_ = _one_step({"CTRL_TYPE": 2, **over}, W_fn, m)
            assert op.status == OK and op.diag.saturated, name


@pytest.mark.parametrize("proj", [0.0, 5.0])
def test_closed_loop_with_huge_estimates_equals_python(proj):
    """A 1 s closed loop (the plant driven by the Python command) from estimates at 1e306: both
    cores alike at every step. With the projection the first update is clipped back into
    [-5, 5] (the exact check decides: the norms overflow); without it the estimates stay huge
    (the exact check at every step). Either way the law sits at the fin limit (the anti-windup
    freezes w0, w1) and the vehicle pitches away."""
    from sim_plant.models.plant import Plant

    cfg = core.make_config(Params({"ROB_PROJ_W": proj, "ROB_AW": 1}))
    c_step = ccore.make_c_step(cfg)
    plant = Plant(cfg.vehicle)
    ps = plant.initial(0.0, 20.0, 0.0)
    sp = sc = core.initial_state(cfg)._replace(W=np.full((3, cfg.basis.n_rules), 1e306))
    t = 0.0
    cmds = []
    for k in range(200):
        m = core.Measurement(t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q)
        with np.errstate(all="ignore"):
            sp, op = core.step(cfg, sp, m)
        sc, oc = c_step(cfg, sc, m)
        assert oc.status == op.status == OK, k
        assert oc.delta_c == op.delta_c, k
        assert np.array_equal(flat_state(sc), flat_state(sp)), k
        cmds.append(op.delta_c)
        ps = plant.advance(t, ps, op.delta_c, cfg.h)
        t += cfg.h
    # the estimates (5 rad in every w0 rule, or 1e306) hold the law at the fin limit: the
    # vehicle pitches away
    assert (np.abs(np.array(cmds)) == cfg.dc_max).all() and abs(ps.theta) > 0.1
    if proj > 0.0:
        assert np.abs(np.asarray(sp.W)).max() <= proj
    else:
        assert np.abs(np.asarray(sp.W)).max() > 1e305


FMAX = float(np.finfo(np.float32).max)


@pytest.mark.parametrize("proj,want", [(0.0, REFUSED), (5.0, OK)])
def test_float_build_overflow_near_flt_max(proj, want):
    """Float build: estimates at -FLT_MAX pushed over by the w1 rate (q = 1e18: the rate about
    -1e33) are refused without the projection and clipped with it; estimates at 1e37 (above the
    float bound's threshold FLT_MAX / 16) whose updates stay finite are accepted."""
    cfg = core.make_config(Params({"CTRL_TYPE": 2, "ROB_PROJ_W": proj, "ROB_AW": 0}))
    c_step = ccore.make_c_step(cfg, "float")
    st = core.initial_state(cfg)
    for k in range(3):
        st, _ = c_step(cfg, st, M_OFF._replace(t=k * cfg.h))
    m = M_OFF._replace(t=3 * cfg.h)
    W = np.array(st.W, dtype=float)
    W[1, :] = -FMAX
    sc, oc = c_step(cfg, st._replace(W=W), m._replace(q=1e18))
    assert oc.status == want
    if want == OK:
        assert np.asarray(sc.W)[1].min() == -proj  # clipped back
    W = np.full_like(W, 1e37)
    sc, oc = c_step(cfg, st._replace(W=W), m)
    assert oc.status == OK
    assert np.isfinite(np.asarray(sc.W)).all()
