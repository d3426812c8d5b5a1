"""Each equation against values worked by hand (independent arithmetic, literal numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import Params, core
from autopilot.guidance import guidance, sinc, wrap_pi
from autopilot.path import SinusoidPath, StraightPath, path_frame
from autopilot.vehicle import load_vehicle

P40 = SinusoidPath()
S_TOP = 5.0 * math.pi  # 0.1 s = pi/2: crest of (40)


def test_path_40_and_tangent_5_curvature_6() -> None:
    pp = path_frame(P40, 0.0)
    assert (pp.x_d, pp.z_d) == (0.0, 20.0)
    assert pp.v_d == pytest.approx(-math.atan(0.15 / 1.5), abs=1e-15)  # (5)
    assert pp.kappa == pytest.approx(0.0, abs=1e-15)
    assert pp.norm_dp == pytest.approx(math.sqrt(1.5**2 + 0.15**2), abs=1e-15)
    pp = path_frame(P40, S_TOP)
    assert pp.z_d == pytest.approx(21.5, abs=1e-12)
    assert pp.v_d == pytest.approx(0.0, abs=1e-15)
    # x'' = 0, z'' = -1.5 * 0.01 = -0.015: kappa = -(1.5 * -0.015) / 1.5^3 = 1/150
    assert pp.kappa == pytest.approx(1.0 / 150.0, rel=1e-12)


def test_curvature_matches_tangent_rate_6() -> None:
    # (6): d v_d / ds = kappa |p'|, checked by central differences along (40).
    for s in (0.3, 7.0, 19.0, 33.3):
        e = 1e-5
        dv = (path_frame(P40, s + e).v_d - path_frame(P40, s - e).v_d) / (2 * e)
        pp = path_frame(P40, s)
        assert dv == pytest.approx(pp.kappa * pp.norm_dp, rel=1e-6)


def test_guidance_7_10_11_12_13_by_hand() -> None:
    # Vehicle 1 m ahead of and 2 m above the crest of (40), theta = 0.1, u = 1.25, w = 0, q = 0.05.
    x = 1.5 * S_TOP + 1.0
    g = guidance(P40, S_TOP, x, 19.5, 0.1, 1.25, 0.0, 0.05, 0.0, 0.0, 1.5, 5.0, 13.5, 0.05)
    assert g.x_e == pytest.approx(1.0, abs=1e-12)  # (7) with v_d = 0
    assert g.z_e == pytest.approx(-2.0, abs=1e-12)
    assert g.v_e == pytest.approx(0.1, abs=1e-15)
    s_dot = (1.5 * 1.0 + 1.25 * math.cos(0.1)) / 1.5  # (10)
    assert g.s_dot == pytest.approx(s_dot, rel=1e-14)
    v_v = math.atan(-2.0 / (13.5 * 1.25))  # (13)
    assert g.v_v == pytest.approx(v_v, rel=1e-14)
    kappa = 1.0 / 150.0
    z_e_dot = kappa * 1.0 * s_dot * 1.5 - 1.25 * math.sin(0.1)  # (8)
    v_v_dot = 13.5 * 1.25 * z_e_dot / ((13.5 * 1.25) ** 2 + 4.0)
    q_d = (
        v_v_dot
        + (-2.0) * 1.25 * (math.sin(0.1) - math.sin(v_v)) / (0.1 - v_v)
        - 5.0 * (0.1 - v_v)
        + 0.0
        + kappa * s_dot * 1.5
    )  # (11)
    assert g.q_d == pytest.approx(q_d, rel=1e-12)
    assert g.q_e == pytest.approx(0.05 - q_d, rel=1e-12)  # (12)


def test_guidance_alpha_terms() -> None:
    # w != 0: alpha = atan(w/u), v = theta - alpha, alpha_dot = (u w_dot - w u_dot)/U^2.
    g = guidance(StraightPath(), 0.0, 0.0, 20.0, 0.2, 1.2, 0.3, 0.0, 0.1, -0.4, 1.5, 5, 13.5, 0.05)
    assert g.alpha == pytest.approx(math.atan(0.3 / 1.2), rel=1e-14)
    assert g.v_e == pytest.approx(0.2 - math.atan(0.25), rel=1e-14)
    U2 = 1.2**2 + 0.3**2
    assert g.alpha_dot == pytest.approx((1.2 * -0.4 - 0.3 * 0.1) / U2, rel=1e-14)


def test_sinc_form_is_exact_at_the_0_over_0_point() -> None:
    # (sin a - sin b)/(a - b) -> cos(a) when a == b; the form used must be finite there.
    assert sinc(0.0) == 1.0
    for x in (1e-9, 1e-5, 9e-5, 2e-4, 0.3, 2.0):
        assert sinc(x) == pytest.approx(math.sin(x) / x, rel=1e-15)
    # Choose z_e so that v_v == v_e exactly: vehicle on a straight path with theta = v_v.
    z_e = -1.0
    vv = math.atan2(z_e, 13.5 * 1.25)
    g = guidance(StraightPath(), 0.0, 0.0, 20.0 + z_e, vv, 1.25, 0.0, 0.0, 0, 0, 1.5, 5, 13.5, 0.05)
    assert g.v_e == g.v_v
    assert math.isfinite(g.q_d)
    assert g.sinc_term == pytest.approx(z_e * 1.25 * math.cos(vv), rel=1e-15)


def test_wrap_pi() -> None:
    assert wrap_pi(math.pi) == pytest.approx(-math.pi)
    assert wrap_pi(3 * math.pi + 0.1) == pytest.approx(-math.pi + 0.1)
    assert wrap_pi(-0.3) == -0.3


def test_vehicle_model_3_by_hand() -> None:
    v = load_vehicle()
    assert v.g_q(1.25) == pytest.approx(-6.15 * 1.5625 / 8.33, rel=1e-14)
    assert v.g_q(1.25) == pytest.approx(-1.15, abs=0.01)  # the notes: about -1.15
    u, w, q, th = 1.25, 0.1, -0.2, 0.05
    fw = (
        30.48 * 0.0196 * q * q + 30.48 * u * q - 5.22 * u * q - 28.6 * u * w
        - 131 * w * abs(w) - 0.632 * q * abs(q) + (299 - 306) * math.cos(th)
    ) / (30.48 + 35.5)
    assert v.f_w(u, w, q, th, 0.0) == pytest.approx(fw, rel=1e-13)
    fq = (
        -30.48 * 0.0196 * w * q - 2 * u * q + 24 * u * w + 3.18 * w * abs(w)
        - 188 * q * abs(q) - 0.0196 * 299 * math.sin(th)
    ) / (3.45 + 4.88)
    assert v.f_q(u, w, q, th, 0.0) == pytest.approx(fq, rel=1e-13)
    # (39): 0.15 d(t) and 0.1 d(t), d = 1 + 0.1 sin(0.25 t)
    dw, dq = v.disturbance(2.0)
    d = 1 + 0.1 * math.sin(0.5)
    assert (dw, dq) == (pytest.approx(0.15 * d), pytest.approx(0.1 * d))


M0 = core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)


def test_backstepping_9_first_step_by_hand(cfg_factory) -> None:
    cfg = cfg_factory("backstepping")
    st, out = core.step(cfg, core.initial_state(cfg), M0)
    d = out.diag
    v = cfg.vehicle
    f_q = v.f_q(1.25, 0.0, 0.0, 0.0, 0.1 * v.d(0.0))
    g_q = v.g_q(1.25)
    A = -12.5 * d.g.q_e - d.g.v_e + d.g.v_v
    # No history yet: q_ddot = f_q_dot = q_d_dot = 0 in (9).
    assert d.A == pytest.approx(A, rel=1e-14)
    assert out.delta_c == pytest.approx((-f_q + A) / g_q, rel=1e-13)
    # Second step: backward differences appear.
    m1 = M0._replace(t=cfg.h, q=-0.01)
    st2, out2 = core.step(cfg, st, m1)
    d2 = out2.diag
    f_q1 = v.f_q(1.25, 0.0, -0.01, 0.0, 0.1 * v.d(cfg.h))
    qd_dot = (d2.g.q_d - d.g.q_d) / cfg.h
    fq_dot = (f_q1 - f_q) / cfg.h
    expect = (0.1 * 0.0 - 0.1 * fq_dot - f_q1 + qd_dot + d2.A) / g_q
    assert out2.delta_c == pytest.approx(expect, rel=1e-12)
    _, out3 = core.step(cfg, st2, m1._replace(t=2 * cfg.h, q=-0.015))
    assert math.isfinite(out3.delta_c)


@pytest.mark.parametrize("ctrl", ["unsaturated", "saturated"])
def test_fuzzy_laws_21_22_33_34_by_hand(cfg_factory, ctrl) -> None:
    cfg = cfg_factory(ctrl)
    h = cfg.h
    st0 = core.initial_state(cfg)
    st1, out1 = core.step(cfg, st0, M0)
    assert out1.delta_c == 0.0  # zero estimates, E_hat = 0
    d = out1.diag
    xi = cfg.basis((d.g.z_e, d.g.v_e - d.g.v_v, d.g.q_e, d.g.x_e, 0.0, 0.0))
    qe, A = d.g.q_e, d.A
    # (22)/(34), Euler: w0 += h qe xi / eta0; w1 += h qe xi A / eta1; E += h |qe| / eta2;
    # w2 += -h qe xi / eta3 (saturated only).
    np.testing.assert_allclose(st1.W[0], h * qe * xi / 110.0, rtol=1e-14)
    np.testing.assert_allclose(st1.W[1], h * qe * A * xi / 0.01, rtol=1e-14)
    w2 = -h * qe * xi / 10.75 if ctrl == "saturated" else np.zeros_like(xi)
    np.testing.assert_allclose(st1.W[2], w2, rtol=1e-14, atol=0)
    assert st1.E_hat == pytest.approx(h * abs(qe) / 1000.0, rel=1e-14)
    # Next step: (21) / (33) with those estimates.
    m1 = M0._replace(t=h, q=-0.003)
    _, out2 = core.step(cfg, st1, m1)
    d2 = out2.diag
    xi2 = cfg.basis((d2.g.z_e, d2.g.v_e - d2.g.v_v, d2.g.q_e, d2.g.x_e, 0.0, -0.003))
    dca = (st1.W[0] @ xi2) + (st1.W[1] @ xi2) * d2.A + st1.E_hat * math.copysign(1, d2.g.q_e)
    if ctrl == "saturated":
        dca -= st1.W[2] @ xi2
    assert d2.delta_ca == pytest.approx(dca, rel=1e-12)
    lim = math.radians(30)
    expect = max(-lim, min(lim, dca)) if ctrl == "saturated" else dca
    assert out2.delta_c == pytest.approx(expect, rel=1e-12)
    if ctrl == "saturated":
        assert d2.saturated == (abs(dca) > lim)


def test_saturation_30_clips_both_ways(cfg_factory) -> None:
    cfg = cfg_factory("saturated")
    st = core.initial_state(cfg)
    lim = math.radians(30)
    for sign in (1.0, -1.0):
        W = np.zeros_like(st.W)
        W[0, :] = sign * 10.0  # w0 . xi = 10 rad (xi sums to 1)
        _, out = core.step(cfg, st._replace(W=W), M0)
        assert out.delta_c == sign * lim and out.diag.saturated
        assert out.diag.delta_ca == pytest.approx(sign * 10.0 + out.diag.comp + out.diag.delta_1A)


def test_robustness_options(cfg_factory) -> None:
    cfg = cfg_factory("saturated", ROB_PROJ_W=0.01, ROB_PROJ_E=1e-6, ROB_SGN_BL=0.5)
    st = core.initial_state(cfg)._replace(E_hat=0.2)
    for k in range(50):
        st, out = core.step(cfg, st, M0._replace(t=k * cfg.h))
    assert np.abs(st.W).max() <= 0.01 + 1e-15
    assert 0.0 <= st.E_hat <= 1e-6
    d = out.diag
    assert abs(d.E_sgn) <= d.E_hat * min(1.0, abs(d.g.q_e) / 0.5) + 1e-15
    # Leakage pulls an estimate toward 0 when q_e = 0 is impossible to arrange: check algebra.
    cl = cfg_factory("unsaturated", ROB_LEAK=2.0)
    W = np.ones((3, cl.basis.n_rules))
    st1, _ = core.step(cl, core.initial_state(cl)._replace(W=W), M0)
    st0, _ = core.step(cfg_factory("unsaturated"), core.initial_state(cl)._replace(W=W), M0)
    np.testing.assert_allclose(st1.W - st0.W, -cl.h * 2.0 * W, rtol=1e-12)


def test_paper_preset_is_section_iv() -> None:
    from autopilot.params import preset_values

    p = Params(preset_values("paper"))
    assert p.rob_aw == p.adap_w1_prior == 0 and p.gs_ze_m == 0.0
    assert p.flt_z_s == p.flt_th_s == p.flt_w_s == p.flt_q_s == 0.0
    assert (p.guid_k1, p.guid_k2, p.ctrl_k3, p.guid_k_los) == (1.5, 5.0, 12.5, 13.5)
    assert (p.adap_eta0, p.adap_eta1, p.adap_eta2, p.adap_eta3) == (110, 0.01, 1000, 10.75)
    assert (p.fin_dc_max_deg, p.fin_lambda_s) == (30.0, 0.1)
    assert p.rob_sgn_bl == p.rob_proj_w == p.rob_proj_e == p.rob_leak == 0.0
