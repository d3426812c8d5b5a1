"""The C core over a measured period (auv_step_dt through autopilot.ccore.make_c_step(...)(cfg,
st, m, dt)) against the Python core (autopilot.core.step(cfg, st, m, dt)).

* dt = None and dt = h: bit-identical to each other and to the Python core (auv_step is
  auv_step_dt with cfg->h);
* dt jittered in [0.5 h, 2 h] (what the real-time runtime passes) along a closed loop: the C
  double build equals the Python core bit for bit at every step, for the three controllers;
* dt = 2 h equals a configuration whose h is 2 h (CTRL_RATE_HZ / 2), in both cores;
* the float build stays close and finite; a dt that is not finite and positive is refused.

The measurements come from a crude Euler integration of the vehicle model (3) driven by the
Python core's command, so both cores see realistic, closed-loop signals.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from autopilot import core
from autopilot.params import Params
from autopilot.vehicle import load_vehicle
from tests.support.c_vectors import flat_diag, flat_state
from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

VEH = load_vehicle()
CTRLS = [0, 1, 2]


def _plant(state: tuple[float, ...], delta: float, t: float, dt: float) -> tuple[float, ...]:
    """One explicit Euler step of (1), (3) with the fin at delta [rad] (clipped to the
    mechanical limit), u constant."""
    x, z, theta, w, q = state
    u = VEH.u0
    delta = max(-VEH.fin_max_rad, min(VEH.fin_max_rad, delta))
    dw, dq = VEH.disturbance(t)
    w_dot = VEH.f_w(u, w, q, theta, dw)
    q_dot = VEH.f_q(u, w, q, theta, dq) + VEH.g_q(u) * delta
    x_dot = u * math.cos(theta) + w * math.sin(theta)
    z_dot = -u * math.sin(theta) + w * math.cos(theta)
    return (x + dt * x_dot, z + dt * z_dot, theta + dt * q, w + dt * w_dot, q + dt * q_dot)


def _meas(t: float, s: tuple[float, ...]) -> core.Measurement:
    x, z, theta, w, q = s
    return core.Measurement(t, x, z, theta, VEH.u0, w, q)


def _assert_same(c, p, label: str) -> None:
    (sc, oc), (sp, op) = c, p
    assert oc.status == op.status, label
    assert oc.delta_c == op.delta_c, (label, oc.delta_c, op.delta_c)
    assert np.array_equal(flat_state(sc), flat_state(sp)), label
    assert (sc.steps, sc.rejected, sc.nonfinite) == (sp.steps, sp.rejected, sp.nonfinite)
    if op.diag is not None:
        assert flat_diag(oc.diag)[:-3] == flat_diag(op.diag)[:-3], label  # norms: numpy's sum


def _fly(cfg: core.CoreConfig, dts: list[float | None], c_step, n_check=None):
    """Both cores along one closed loop (the plant driven by the Python command); yields the
    pair of results at every step."""
    sp = sc = core.initial_state(cfg)
    plant = (-4.0, 15.0, 0.0, 0.0, 0.0)
    t = 0.0
    for dt in dts:
        m = _meas(t, plant)
        rp = core.step(cfg, sp, m, dt)
        rc = c_step(cfg, sc, m, dt)
        yield rc, rp
        sp, sc = rp[0], rc[0]
        h = cfg.h if dt is None else dt
        plant = _plant(plant, rp[1].delta_c, t, h)
        t += h


@pytest.mark.parametrize("ctrl", CTRLS)
def test_dt_equal_to_h_is_the_nominal_step(ctrl: int) -> None:
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl}))
    c_step = ccore.make_c_step(cfg)
    sp = s_none = s_h = core.initial_state(cfg)
    plant = (-4.0, 15.0, 0.0, 0.0, 0.0)
    for k in range(400):
        m = _meas(k * cfg.h, plant)
        r_none = c_step(cfg, s_none, m)
        r_h = c_step(cfg, s_h, m, cfg.h)
        rp = core.step(cfg, sp, m)
        _assert_same(r_none, r_h, f"C dt=None vs dt=h, step {k}")
        _assert_same(r_none, rp, f"C vs Python, step {k}")
        s_none, s_h, sp = r_none[0], r_h[0], rp[0]
        plant = _plant(plant, rp[1].delta_c, m.t, cfg.h)


@pytest.mark.parametrize("ctrl", CTRLS)
def test_jittered_dt_matches_python_bit_for_bit(ctrl: int) -> None:
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl}))
    c_step = ccore.make_c_step(cfg)
    rng = random.Random(ctrl)
    dts = [cfg.h * rng.uniform(0.5, 2.0) for _ in range(2000)]
    dts[::97] = [cfg.h * 0.5] * len(dts[::97])  # the clamp edges exactly
    dts[::89] = [cfg.h * 2.0] * len(dts[::89])
    moved = 0.0
    for k, (rc, rp) in enumerate(_fly(cfg, dts, c_step)):
        _assert_same(rc, rp, f"ctrl {ctrl} step {k} dt {dts[k]!r}")
        moved = max(moved, abs(rp[0].s))
    assert moved > 5.0  # the virtual target really travelled (s integrated over dt)


#: the four terms beyond the paper on (input filters, gain schedule, anti-windup, prior of w1)
TERMS = {"ROB_AW": 1, "ADAP_W1_PRIOR": 1, "ADAP_ETA1": 1.0, "GS_ZE_M": 1.0, "GS_K_FRAC": 0.3,
         "FLT_Z_S": 0.3, "FLT_W_S": 0.3, "FLT_TH_S": 0.1, "FLT_Q_S": 0.05}


@pytest.mark.parametrize("ctrl", CTRLS)
def test_jittered_dt_with_the_terms_beyond_the_paper(ctrl: int) -> None:
    """The filters (whose gain h / (T + h) and predictions use the step's period), the
    schedule, the anti-windup and the prior over jittered periods: bit for bit."""
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl, **TERMS}))
    c_step = ccore.make_c_step(cfg)
    rng = random.Random(10 + ctrl)
    dts = [cfg.h * rng.uniform(0.5, 2.0) for _ in range(1500)]
    for k, (rc, rp) in enumerate(_fly(cfg, dts, c_step)):
        _assert_same(rc, rp, f"ctrl {ctrl} step {k} dt {dts[k]!r}")
        assert rc[0].flt == rp[0].flt


@pytest.mark.parametrize("ctrl", CTRLS)
def test_dt_2h_is_a_config_of_period_2h(ctrl: int) -> None:
    """C with dt = 2h on the 200 Hz configuration == Python on the 100 Hz one (h = 2h)."""
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl}))
    cfg2 = core.make_config(Params({"CTRL_TYPE": ctrl, "CTRL_RATE_HZ": cfg.params.ctrl_rate_hz
                                    / 2.0}))
    assert cfg2.h == 2.0 * cfg.h
    c_step = ccore.make_c_step(cfg)
    sp = sc = core.initial_state(cfg)
    plant = (-4.0, 15.0, 0.0, 0.0, 0.0)
    for k in range(1000):
        m = _meas(k * cfg2.h, plant)
        rc = c_step(cfg, sc, m, 2.0 * cfg.h)
        rp = core.step(cfg2, sp, m)
        _assert_same(rc, rp, f"step {k}")
        sc, sp = rc[0], rp[0]
        plant = _plant(plant, rp[1].delta_c, m.t, cfg2.h)


@pytest.mark.parametrize("ctrl", CTRLS)
def test_float_build_with_dt(ctrl: int) -> None:
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl}))
    c_step = ccore.make_c_step(cfg, "float")
    rng = random.Random(100 + ctrl)
    dts = [cfg.h * rng.uniform(0.5, 2.0) for _ in range(1000)]
    worst = 0.0
    for rc, rp in _fly(cfg, dts, c_step):
        assert rc[1].status == rp[1].status == core.STATUS_OK
        assert math.isfinite(rc[1].delta_c)
        # float32 (6e-8 relative) along a loop driven by the Python command: the commands agree
        # closely (the unsaturated law's reach 1e2..1e3 rad: scaled as test_c_closed_loop)
        d = abs(rc[1].delta_c - rp[1].delta_c) / max(1.0, abs(rp[1].delta_c))
        worst = max(worst, d)
    print(f"\nfloat build, ctrl {ctrl}, jittered dt: max |d delta_c| / max(1, |delta_c|) = "
          f"{worst:.2e}")
    assert worst < 1e-3


@pytest.mark.parametrize("bad", [0.0, -0.005, math.nan, math.inf, -math.inf])
def test_bad_dt_is_refused(bad: float) -> None:
    cfg = core.make_config(Params())
    c_step = ccore.make_c_step(cfg)
    st = core.initial_state(cfg)
    with pytest.raises(ValueError, match="invalid argument"):
        c_step(cfg, st, _meas(0.0, (-4.0, 15.0, 0.0, 0.0, 0.0)), bad)
