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


@pytest.mark.parametrize("aw", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_anti_windup_conditional_integration_by_hand(cfg_factory, aw, sign) -> None:
    """ROB_AW (beyond the paper, issue 23 item 8: inverted, only the committed vectors noticed):
    while (30) clips, 1 stops the laws of w0, w1 (22) and E_hat, 2 stops w2 (34) too, 0 stops
    nothing; while it does not clip every law integrates by (22)/(34), Euler over h. Worked from
    the step's own guidance terms, not from stored vectors."""
    cfg = cfg_factory("saturated", ROB_AW=aw)
    h = cfg.h
    st0 = core.initial_state(cfg)
    for big in (True, False):
        W = np.zeros_like(st0.W)
        W[0, :] = sign * (10.0 if big else 1e-3)  # w0 . xi = 10 rad (clips) or 1 mrad
        st = st0._replace(W=W, E_hat=0.01)
        st1, out = core.step(cfg, st, M0)
        d = out.diag
        assert d.saturated is big and abs(out.delta_c) <= math.radians(30.0)
        xi = cfg.basis((d.g.z_e, d.g.v_e - d.g.v_v, d.g.q_e, d.g.x_e, 0.0, 0.0))
        qe, A = d.g.q_e, d.A
        assert qe != 0.0 and A != 0.0
        stop01 = big and aw >= 1
        stop2 = big and aw >= 2
        w0 = W[0] + (0.0 if stop01 else h * qe / 110.0) * xi
        w1 = W[1] + (0.0 if stop01 else h * qe * A / 0.01) * xi
        w2 = W[2] + (0.0 if stop2 else -h * qe / 10.75) * xi
        np.testing.assert_allclose(st1.W[0], w0, rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(st1.W[1], w1, rtol=1e-13, atol=1e-300)
        np.testing.assert_allclose(st1.W[2], w2, rtol=1e-13, atol=1e-300)
        e = 0.01 + (0.0 if stop01 else h * abs(qe) / 1000.0)
        assert st1.E_hat == pytest.approx(e, rel=1e-14)
        # the frozen laws are frozen exactly, the others moved
        assert (st1.W[0] == W[0]).all() == stop01 and (st1.E_hat == 0.01) == stop01
        assert (st1.W[2] == W[2]).all() == stop2


# --- what the mutation run (tools/mutation.py) found untested in the core ----------------------

def test_a_zero_or_negative_period_is_rejected(cfg_factory) -> None:
    """dt must be a positive finite number: 0 is rejected like a non-finite measurement."""
    cfg = cfg_factory("saturated")
    st = core.initial_state(cfg)
    for dt in (0.0, -cfg.h, math.inf, math.nan):
        st1, out = core.step(cfg, st, M0, dt=dt)
        assert out.status == core.STATUS_REJECTED_INPUT and st1.rejected == st.rejected + 1
    st1, out = core.step(cfg, st, M0, dt=1e-6)
    assert out.status == core.STATUS_OK


def test_leakage_pulls_e_hat_by_sigma_h(cfg_factory) -> None:
    """ROB_LEAK sigma: E_hat loses h sigma E_hat per step on top of its law (22)/(34)."""
    st0 = core.initial_state(cfg_factory("saturated"))._replace(E_hat=0.2)
    lk = cfg_factory("saturated", ROB_LEAK=2.0)
    e1 = core.step(lk, st0, M0)[0].E_hat
    e0 = core.step(cfg_factory("saturated"), st0, M0)[0].E_hat
    assert e1 - e0 == pytest.approx(-lk.h * 2.0 * 0.2, rel=1e-12)


def test_depth_filter_complementary_by_hand(cfg_factory) -> None:
    """FLT_Z_S = T: z_f = z_p + h / (T + h) (z - z_p), z_p = z_f' + h (w cos theta - u sin theta)
    (the kinematics (1)); the first sample passes."""
    T = 0.4
    cfg = cfg_factory("saturated", FLT_Z_S=T)
    h = cfg.h
    st1, _ = core.step(cfg, core.initial_state(cfg), M0._replace(theta=0.1))
    assert st1.flt[0] == 15.0
    st2, _ = core.step(cfg, st1, M0._replace(t=h, z=15.5, w=0.1, theta=0.1))
    z_p = 15.0 + h * (0.1 * math.cos(0.1) - 1.25 * math.sin(0.1))
    assert st2.flt[0] == pytest.approx(z_p + h / (T + h) * (15.5 - z_p), rel=1e-14)


@pytest.mark.parametrize("acc_est", [0, 1])
def test_guidance_acceleration_estimate_switch(cfg_factory, acc_est) -> None:
    """GUID_ACC_EST 0: U_dot, alpha_dot of (11) from backward differences of u, w; 1: zero.
    Checked on q_d against guidance() called with those accelerations."""
    cfg = cfg_factory("saturated", GUID_ACC_EST=acc_est)
    h = cfg.h
    st1, out1 = core.step(cfg, core.initial_state(cfg), M0)
    m1 = M0._replace(t=h, u=1.3, w=0.05)
    _, out2 = core.step(cfg, st1, m1)
    u_dot, w_dot = ((1.3 - 1.25) / h, 0.05 / h) if acc_est == 0 else (0.0, 0.0)
    p = cfg.params
    g = guidance(cfg.path, st1.s, m1.x, m1.z, m1.theta, 1.3, 0.05, 0.0, u_dot, w_dot,
                 p.guid_k1, p.guid_k2, p.guid_k_los, p.guid_u_min)
    assert out2.diag.g.q_d == pytest.approx(g.q_d, rel=1e-12)
    other = guidance(cfg.path, st1.s, m1.x, m1.z, m1.theta, 1.3, 0.05, 0.0, 0.0, 0.0,
                     p.guid_k1, p.guid_k2, p.guid_k_los, p.guid_u_min)
    assert (out2.diag.g.q_d == pytest.approx(other.q_d, rel=1e-12)) == (acc_est == 1)


def test_backstepping_9_third_step_uses_q_ddot(cfg_factory) -> None:
    """From the third step (9) has q_ddot = (q_k - 2 q_k-1 + q_k-2) / h^2 (third and fourth
    steps checked: the history shifts)."""
    cfg = cfg_factory("backstepping")
    h = cfg.h
    v = cfg.vehicle
    qs = (0.0, -0.01, -0.015, -0.012)
    st = core.initial_state(cfg)
    outs = []
    for k, q in enumerate(qs):
        st, out = core.step(cfg, st, M0._replace(t=k * h, q=q, w=0.02 * k))
        outs.append(out)
    for k in (2, 3):
        da, db = outs[k - 1].diag, outs[k].diag
        f_a = v.f_q(1.25, 0.02 * (k - 1), qs[k - 1], 0.0, 0.1 * v.d((k - 1) * h))
        f_b = v.f_q(1.25, 0.02 * k, qs[k], 0.0, 0.1 * v.d(k * h))
        q_ddot = (qs[k] - 2.0 * qs[k - 1] + qs[k - 2]) / (h * h)
        expect = (0.1 * q_ddot - 0.1 * (f_b - f_a) / h - f_b
                  + (db.g.q_d - da.g.q_d) / h + db.A) / v.g_q(1.25)
        assert outs[k].delta_c == pytest.approx(expect, rel=1e-12), k


def test_nonfinite_updates_are_counted_one_by_one(cfg_factory) -> None:
    """A step whose update is not finite is not committed and counts once in ``nonfinite``."""
    cfg = cfg_factory("saturated")
    st = core.initial_state(cfg)._replace(E_hat=math.inf)
    for n in (1, 2, 3):
        st, out = core.step(cfg, st, M0)
        assert out.status == core.STATUS_NONFINITE_UPDATE and st.nonfinite == n


def test_along_track_filter_alone_by_hand(cfg_factory) -> None:
    """FLT_X_S = T alone (FLT_Z_S = 0): x_f = x_p + h / (T + h) (x - x_p),
    x_p = x_f' + h (u cos theta + w sin theta)."""
    T = 0.5
    cfg = cfg_factory("saturated", FLT_X_S=T)
    h = cfg.h
    st1, _ = core.step(cfg, core.initial_state(cfg), M0)
    st2, _ = core.step(cfg, st1, M0._replace(t=h, x=-3.9, w=0.1, theta=0.1))
    x_p = -4.0 + h * (1.25 * math.cos(0.1) + 0.1 * math.sin(0.1))
    assert st2.flt[4] == pytest.approx(x_p + h / (T + h) * (-3.9 - x_p), rel=1e-14)
    assert st2.flt[0] == 15.0  # z passes unfiltered


def test_steps_are_counted(cfg_factory) -> None:
    cfg = cfg_factory("saturated")
    st = core.initial_state(cfg)
    for k in range(1, 4):
        st, _ = core.step(cfg, st, M0._replace(t=(k - 1) * cfg.h))
        assert st.steps == k


@pytest.mark.parametrize("ctrl", ["saturated", "backstepping"])
def test_gain_schedule_on_q_d_by_hand(cfg_factory, ctrl) -> None:
    """GS_ZE_M, GS_K_FRAC (beyond the paper, model-free laws only): kf = frac + (1 - frac)
    min(1, |z_e| / GS_ZE_M); q_d = q_d(11) + (1 - kf) k2 (v_e - v_v). The backstepping law is
    not scheduled."""
    cfg = cfg_factory(ctrl, GS_ZE_M=20.0, GS_K_FRAC=0.3)
    m = M0._replace(w=0.1)
    _, out = core.step(cfg, core.initial_state(cfg), m)
    p = cfg.params
    g = guidance(cfg.path, 0.0, m.x, m.z, m.theta, m.u, m.w, m.q, 0.0, 0.0,
                 p.guid_k1, p.guid_k2, p.guid_k_los, p.guid_u_min)
    kf = 0.3 + 0.7 * min(1.0, abs(g.z_e) / 20.0)
    assert 0.3 < kf < 1.0 and g.v_e != g.v_v
    if ctrl == "saturated":
        want = g.q_d + (1.0 - kf) * p.guid_k2 * (g.v_e - g.v_v)
    else:  # (its guidance has the model's accelerations): as without the schedule
        plain = cfg_factory(ctrl)
        want = core.step(plain, core.initial_state(plain), m)[1].diag.g.q_d
    assert out.diag.g.q_d == pytest.approx(want, rel=1e-12)
