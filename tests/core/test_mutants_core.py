"""The core's step where tests/core/test_equations.py and tests/core/test_properties.py left mutants alive
(issue 23 item 8, tools/mutation.py): the backstepping law has no estimates (its logged weight
norms are zero, the log's w*_norm columns), and a period that is not a positive finite number
is refused like a non-finite measurement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import core
from autopilot.params import Params

M0 = core.Measurement(0.0, 0.0, 1.0, 0.0, 1.25, 0.0, 0.0)


def _steps(ctrl: int, n: int = 20):
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl}))
    st = core.initial_state(cfg)
    out = None
    for k in range(n):
        m = M0._replace(t=k * cfg.h, x=1.25 * k * cfg.h)
        st, out = core.step(cfg, st, m)
    return cfg, st, out


def test_backstepping_has_no_estimates_to_log():
    """The model-based law (9) adapts nothing: its diagnostics' weight norms are all zero,
    while the fuzzy laws' are the norms of their (moving) estimates."""
    _, _, out = _steps(0)
    assert out.status == core.STATUS_OK and out.diag.W is None
    assert out.diag.w_norms == (0.0, 0.0, 0.0)
    assert core.w_norms(None) == (0.0, 0.0, 0.0)
    for ctrl in (1, 2):
        _, st, out = _steps(ctrl)
        n = out.diag.w_norms
        assert n == pytest.approx(tuple(np.linalg.norm(out.diag.W, axis=1)))
        assert max(n) > 0.0
        if ctrl == 1:  # (22) has no truncation compensator w2
            assert n[2] == 0.0 and n[0] > 0.0


@pytest.mark.parametrize("dt", [0.0, -0.005, math.inf, -math.inf, math.nan])
def test_a_period_that_is_not_positive_and_finite_is_refused(dt):
    """dt <= 0 or non-finite: nothing is integrated, the last command is held, the step counts
    as rejected; a positive finite dt is taken."""
    cfg, st, out = _steps(2, 5)
    m = M0._replace(t=5 * cfg.h, x=0.03, z=1.2)
    st2, out2 = core.step(cfg, st, m, dt)
    assert out2.status == core.STATUS_REJECTED_INPUT and out2.delta_c == st.delta_c
    assert st2.rejected == st.rejected + 1 and st2.s == st.s and st2.steps == st.steps
    st3, out3 = core.step(cfg, st, m, 2.0 * cfg.h)
    assert out3.status == core.STATUS_OK and st3.steps == st.steps + 1 and st3.s != st.s


NO_FILTERS = {"FLT_Z_S": 0.0, "FLT_X_S": 0.0, "FLT_TH_S": 0.0, "FLT_W_S": 0.0, "FLT_Q_S": 0.0}


def test_backstepping_at_zero_speed_refuses_the_update():
    """u = 0: g_q of (3) is 0 and (9) is undefined: nothing is committed but the nonfinite
    counter, the last command is held (status NONFINITE_UPDATE)."""
    cfg, st, out = _steps(0, 5)
    st2, out2 = core.step(cfg, st, M0._replace(t=5 * cfg.h, u=0.0))
    assert out2.status == core.STATUS_NONFINITE_UPDATE and out2.delta_c == st.delta_c
    assert st2.nonfinite == st.nonfinite + 1 and st2.steps == st.steps and st2.s == st.s
    st3, _ = core.step(cfg, st2, M0._replace(t=6 * cfg.h, u=0.0))
    assert st3.nonfinite == st.nonfinite + 2


def test_zero_time_constants_pass_the_samples_bit_for_bit():
    """Every input filter with T = 0 passes its sample: the law sees the measurement itself."""
    cfg = core.make_config(Params(NO_FILTERS))
    st = core.initial_state(cfg)
    rs = np.random.default_rng(7)
    for k in range(200):
        m = core.Measurement(k * cfg.h, *rs.uniform(-3.0, 3.0, 2), *rs.uniform(-0.5, 0.5, 4))
        st, out = core.step(cfg, st, m)
        assert out.status == core.STATUS_OK
        assert st.flt == (m.z, m.theta, m.w, m.q, m.x)


@pytest.mark.parametrize("name, idx, field", [
    ("FLT_W_S", 2, "w"), ("FLT_Q_S", 3, "q"), ("FLT_TH_S", 1, "theta"), ("FLT_Z_S", 0, "z"),
    ("FLT_X_S", 4, "x")])
def test_input_filters_have_their_time_constants(name, idx, field):
    """Each input filter (backward Euler of T y' + y = x; theta, z, x complementary, their
    kinematic prediction (1) zero here: the vehicle at rest, q = 0): after a step of the sample
    from 0 to 1 the law's value after n steps is 1 - (T / (T + h))^n."""
    T = 0.2
    cfg = core.make_config(Params({**NO_FILTERS, name: T}))
    st = core.initial_state(cfg)
    rest = core.Measurement(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    st, _ = core.step(cfg, st, rest)  # the first sample initialises the filter: 0
    assert st.flt[idx] == 0.0
    h = cfg.h
    for n in range(1, 41):
        st, _ = core.step(cfg, st, rest._replace(t=n * h, **{field: 1.0}))
        assert st.flt[idx] == pytest.approx(1.0 - (T / (T + h)) ** n, rel=1e-12)
        # the other filters are off: the law sees those samples as they are
        assert all(v == 0.0 for i, v in enumerate(st.flt) if i != idx)


def test_the_w1_prior_is_a_fuzzy_estimate_backstepping_has_none():
    """ADAP_W1_PRIOR starts w1_hat at 1/g_q of the model at u0 for the fuzzy laws; the
    model-based law (9) has no estimates: its state's weights stay zero (the supervisor's
    est_max sees none)."""
    for ctrl in (0, 1, 2):
        cfg = core.make_config(Params({"CTRL_TYPE": ctrl, "ADAP_W1_PRIOR": 1}))
        W = core.initial_state(cfg).W
        if ctrl == 0:
            assert not W.any()
        else:
            veh = cfg.vehicle
            assert (W[1] == 1.0 / veh.g_q(veh.u0)).all() and not W[0].any() and not W[2].any()


def test_backstepping_guidance_takes_u_constant_and_the_models_w_dot():
    """The model-based law's guidance (11) gets U_dot, alpha_dot from the model with u
    constant (Assumption 2): u_dot = 0, w_dot = f_w of (3) with the disturbance (39)."""
    from autopilot.guidance import guidance

    p = Params({**NO_FILTERS, "CTRL_TYPE": 0})
    cfg = core.make_config(p)
    st = core.initial_state(cfg)
    m = core.Measurement(0.3, 0.4, 19.5, 0.05, 1.25, 0.1, 0.02)
    _, out = core.step(cfg, st, m)
    veh = cfg.vehicle
    dw, _ = veh.disturbance(m.t, cfg.disturbance_scale)
    g = guidance(cfg.path, 0.0, m.x, m.z, m.theta, m.u, m.w, m.q, 0.0,
                 veh.f_w(m.u, m.w, m.q, m.theta, dw), p.guid_k1, p.guid_k2, p.guid_k_los,
                 p.guid_u_min)
    assert out.diag.g == g


@pytest.mark.parametrize("phi", [0.3, 1.0])  # |q_e| is 0.19-0.58 here
def test_the_boundary_layer_replaces_sgn_by_a_ramp(phi):
    """ROB_SGN_BL = phi > 0: the robust term of (21) / (33) is E_hat sat(q_e / phi), a ramp
    through 0 inside |q_e| < phi, +-E_hat outside, of the sign of q_e."""
    cfg = core.make_config(Params({"CTRL_TYPE": 1, "ROB_SGN_BL": phi}))
    st = core.initial_state(cfg)
    rs = np.random.default_rng(3)
    seen_in = seen_out = 0
    for k in range(300):
        m = core.Measurement(k * cfg.h, 1.25 * k * cfg.h, 20.0 + 0.3 * math.sin(0.05 * k),
                             0.1 * math.sin(0.03 * k), 1.25, 0.0, float(rs.normal(0.0, 0.05)))
        st, out = core.step(cfg, st, m)
        d = out.diag
        q_e = d.g.q_e
        want = max(-1.0, min(1.0, q_e / phi))
        assert d.E_sgn == pytest.approx(d.E_hat * want, rel=1e-12, abs=0.0)
        if d.E_hat > 0.0:
            seen_in += abs(q_e) < phi
            seen_out += abs(q_e) > phi
            assert math.copysign(1.0, d.E_sgn) == math.copysign(1.0, q_e) or d.E_sgn == 0.0
    assert seen_in > 0 and (seen_out > 0) == (phi < 0.5)
