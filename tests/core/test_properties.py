"""Properties: the fuzzy basis xi of Lemma 1, and the Lyapunov function V1 of (14)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.fuzzy import FuzzyBasis
from autopilot.guidance import guidance
from autopilot.path import SinusoidPath, StraightPath

finite = st.floats(allow_nan=False, allow_infinity=False)  # includes +-1.7e308
RANGES = (5.0, 0.5, 0.5, 5.0, 0.5, 0.5)


@settings(max_examples=400, deadline=None)
@given(
    sig=st.tuples(finite, finite, finite, finite, finite, finite),
    mask=st.integers(1, 63),
    n_mf=st.integers(1, 4),
)
def test_xi_finite_nonnegative_sums_to_one(sig, mask, n_mf) -> None:
    if n_mf ** bin(mask).count("1") > 256:
        n_mf = 2
    b = FuzzyBasis(mask, n_mf, RANGES)
    xi = b(sig)
    assert xi.shape == (b.n_rules,)
    assert np.isfinite(xi).all()
    assert (xi >= 0).all()
    assert abs(xi.sum() - 1.0) < 1e-12
    assert np.linalg.norm(xi) <= 1.0 + 1e-12  # Lemma 1 needs ||xi|| <= 1


@settings(max_examples=200, deadline=None)
@given(st.tuples(*(st.floats(-20, 20) for _ in range(3))))
def test_xi_equals_naive_normalised_product_for_moderate_inputs(x) -> None:
    b = FuzzyBasis(7, 3, RANGES)
    xi = b((*x, 0.0, 0.0, 0.0))
    cents = [b.centres(i) for i in range(3)]
    mus = [
        [math.exp(-0.5 * ((x[i] - c) / s) ** 2) for c in cs] for i, (cs, s) in enumerate(cents)
    ]
    naive = np.array([a * bb * c for a in mus[0] for bb in mus[1] for c in mus[2]])
    if naive.sum() > 1e-250:  # where the naive form has not underflowed
        np.testing.assert_allclose(xi, naive / naive.sum(), rtol=1e-9, atol=1e-300)


def test_xi_huge_inputs_pick_the_outer_rule() -> None:
    b = FuzzyBasis(7, 3, RANGES)
    xi = b((1e300, -1e300, 1e300, 0, 0, 0))
    assert np.isfinite(xi).all()
    # first input highest MF (index 2), second lowest (0), third highest (2): row-major 2,0,2
    assert np.argmax(xi) == 2 * 9 + 0 * 3 + 2
    assert xi.max() == 1.0


def _kin_rhs(path, y, k1, k2, k, U):
    """Kinematics (2) with w = 0 (alpha = 0), q = q_d of (11) exactly, s_dot of (10)."""
    x, z, th, s = y
    g = guidance(path, s, x, z, th, U, 0.0, 0.0, 0.0, 0.0, k1, k2, k, 1e-3)
    return np.array([U * math.cos(th), -U * math.sin(th), g.q_d, g.s_dot]), g


def _v1(g) -> float:
    return 0.5 * (g.x_e**2 + g.z_e**2 + (g.v_e - g.v_v) ** 2)  # (14) with q_e = 0


def _fly_kinematics(path, y0, T=80.0, h=0.01, k1=1.5, k2=5.0, k=13.5, U=1.25):
    y = np.array(y0, dtype=float)
    vs = []
    for _ in range(int(T / h)):
        f1, g = _kin_rhs(path, y, k1, k2, k, U)
        vs.append(_v1(g))
        f2, _ = _kin_rhs(path, y + 0.5 * h * f1, k1, k2, k, U)
        f3, _ = _kin_rhs(path, y + 0.5 * h * f2, k1, k2, k, U)
        f4, _ = _kin_rhs(path, y + h * f3, k1, k2, k, U)
        y = y + h / 6 * (f1 + 2 * f2 + 2 * f3 + f4)
    return np.array(vs), g


def test_v1_never_increases_and_errors_vanish_with_q_equal_q_d() -> None:
    # Sign errors in (7)-(13) make V1 grow somewhere along these runs.
    for path, y0 in (
        (SinusoidPath(), (-4.0, 15.0, 0.0, 0.0)),
        (SinusoidPath(), (8.0, 25.0, 0.5, 0.0)),
        (SinusoidPath(), (-12.0, 16.0, -1.0, 3.0)),
        (StraightPath(gamma=0.2), (3.0, 10.0, -0.4, 0.0)),
    ):
        v, g = _fly_kinematics(path, y0)
        dv = np.diff(v)
        assert dv.max() <= 1e-9 * max(1.0, v[0]), (y0, dv.max())
        assert v[-1] < 1e-4 * v[0]
        assert abs(g.z_e) < 1e-2 and abs(g.x_e) < 1e-2 and abs(g.v_e) < 1e-2


def test_v1_check_catches_a_sign_error() -> None:
    # The same check with the sign of k2 flipped must fail: the test has teeth.
    v, _ = _fly_kinematics(SinusoidPath(), (-4.0, 15.0, 0.0, 0.0), T=10.0, k2=-5.0)
    assert np.diff(v).max() > 1e-6
