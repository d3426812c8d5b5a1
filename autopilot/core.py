"""The autopilot core: one pure, fixed-step function per control period.

``step(cfg, state, meas) -> (state', out)``: no I/O, no clock, no globals. ``cfg`` is built once
by :func:`make_config` from a :class:`~autopilot.params.Params`, a path and (for the model-based
benchmark) a vehicle model. The three controllers of the paper, chosen by ``CTRL_TYPE``:

* 0 ``backstepping``: the model-based law (9). It evaluates the true model f_q, g_q of (3)
  (disturbance (39) included, "measured online" as the paper assumes) and, as the paper does,
  obtains q_ddot, f_q_dot and q_d_dot by backward differences over the control period.
  alpha_dot and U_dot in (11) come from the model's f_w (u constant, Assumption 2).
* 1 ``unsaturated``: the model-free law (21) with the adaptive laws (22).
* 2 ``saturated``: the model-free law (30)-(33) with the truncation compensator and (34).

The model-free controllers get alpha_dot, U_dot for (11) by backward differences of the
measured u, w (``GUID_ACC_EST = 0``) or take them as zero (``1``). Adaptive laws are integrated
with explicit Euler at the control period h; s with (10) likewise. Estimates are updated after
the command is computed (the command at step k uses the estimates of step k).

Numerical guards (beyond the paper): a measurement with any non-finite field is rejected (state
unchanged, the last command held, ``status`` says so); estimates are committed only when all are
finite, and a command is always finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import seabed as _sb
from .fuzzy import FuzzyBasis
from .guidance import Guidance, guidance
from .params import SHARED, Params
from .path import Path, SinusoidPath
from .trim import SlopeLimits, level_fin, slope_limits
from .vehicle import Vehicle, load_vehicle

__all__ = [
    "CONTROLLERS",
    "CoreConfig",
    "CoreState",
    "Diagnostics",
    "Measurement",
    "StepOutput",
    "STATUS_OK",
    "STATUS_REJECTED_INPUT",
    "STATUS_NONFINITE_UPDATE",
    "controller_id",
    "initial_state",
    "make_config",
    "step",
    "w_norms",
]

#: Controller names, index = CTRL_TYPE.
CONTROLLERS = ("backstepping", "unsaturated", "saturated")

#: Step status codes, from autopilot/data/shared.toml (the C enum auv_status is generated from it).
STATUS_OK = SHARED.status["OK"]
#: The measurement had a non-finite field: nothing updated, previous command held.
STATUS_REJECTED_INPUT = SHARED.status["REJECTED_INPUT"]
#: The update produced a non-finite estimate or command: not committed, previous command held.
STATUS_NONFINITE_UPDATE = SHARED.status["NONFINITE_UPDATE"]


def controller_id(name: str) -> int:
    """CTRL_TYPE value of a controller name. Raises ValueError on an unknown name."""
    try:
        return CONTROLLERS.index(name)
    except ValueError:
        raise ValueError(
            f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}"
        ) from None


class Measurement(NamedTuple):
    """Navigation data at one control instant: t [s], x, z [m] (z down), theta [rad],
    u, w [m/s] (body), q [rad/s]."""

    t: float
    x: float
    z: float
    theta: float
    u: float
    w: float
    q: float


@dataclass(frozen=True)
class CoreConfig:
    """Everything constant during a run: parameters, path, fuzzy basis, model, period."""

    params: Params
    path: Path
    vehicle: Vehicle
    basis: FuzzyBasis
    h: float  # s, control period 1 / CTRL_RATE_HZ (params.Derived.h)
    ctrl: int
    dc_max: float  # rad, delta_c,max of (30) (params.Derived.fin_dc_max_rad)
    disturbance_scale: float  # scale of (39) in the backstepping model
    #: the online path's climb and descent limits from the vehicle model (autopilot.trim)
    sb_lim: SlopeLimits = SlopeLimits(math.nan, math.nan)
    #: rad, the level trim fin of the model (autopilot.trim.level_fin): w0_hat's ADAP_W0_PRIOR
    w0_prior: float = 0.0


class CoreState(NamedTuple):
    """State carried between steps (all SI, rad)."""

    s: float  # path parameter of the virtual target
    W: np.ndarray  # (3, n_rules): rows w0_hat, w1_hat, w2_hat
    E_hat: float  # estimate of the approximation-error bound E
    hist: tuple[float, ...]  # (u, w, q, q one step earlier, q_d, f_q, n_past<=2) of the last
    # accepted step; empty before the first step
    delta_c: float  # rad, last command sent
    steps: int  # steps taken (accepted measurements)
    rejected: int  # measurements rejected as non-finite
    nonfinite: int  # updates refused as non-finite
    flt: tuple[float, ...] = ()  # input filter outputs (z [m], theta [rad], w [m/s], q [rad/s],
    # x [m]) of the last accepted step; empty before the first step
    sb: _sb.SeabedState | tuple = ()  # the seabed estimator and online path (SB_ENABLE);
    # empty before the first step and when the path is the configured one
    cap: float = 0.0  # the capture's weight (GUID_BRK_A > 0): 1 capturing, 0 tracking


class Diagnostics(NamedTuple):
    """Every term of the control law at one step (rad, rad/s, m)."""

    g: Guidance
    A: float  # -k3 q_e - v_e + v_v, (18)
    delta_0: float  # w0^T xi0 (21) / model delta_0 (18) for backstepping
    delta_1A: float  # (w1^T xi1) A (21) / A / g_q for backstepping
    E_sgn: float  # E_hat sgn(q_e)
    comp: float  # -w2^T xi2 (33), 0 for the other controllers
    delta_ca: float  # unsaturated command (31)
    saturated: bool  # |delta_ca| > delta_c,max and the saturated controller clipped it
    E_hat: float
    W: np.ndarray | None  # (3, n_rules) estimates used at this step, None for backstepping
    sb: _sb.SeabedTerms | None = None  # the seabed estimator's terms (SB_ENABLE), else None

    @property
    def w_norms(self) -> tuple[float, float, float]:
        """Euclidean norms of w0_hat, w1_hat, w2_hat (zeros for backstepping)."""
        return w_norms(self.W)


class StepOutput(NamedTuple):
    delta_c: float  # rad, fin command to send
    status: int
    diag: Diagnostics | None  # None when the measurement was rejected


def make_config(
    params: Params | None = None,
    path: Path | None = None,
    vehicle: Vehicle | None = None,
    disturbance_scale: float = 1.0,
) -> CoreConfig:
    """Build the constant configuration. Defaults: Section IV parameters, path (40), Table I."""
    p = params or Params()
    basis = FuzzyBasis(
        mask=int(p.fz_in_mask),
        n_mf=int(p.fz_n_mf),
        ranges=(p.fz_r_ze, p.fz_r_ve, p.fz_r_qe, p.fz_r_ze, p.fz_r_qe, p.fz_r_qe),
    )
    veh = vehicle or load_vehicle()
    return CoreConfig(
        params=p,
        path=path or SinusoidPath(),
        vehicle=veh,
        basis=basis,
        h=p.derived.h,
        ctrl=int(p.ctrl_type),
        dc_max=p.derived.fin_dc_max_rad,
        disturbance_scale=disturbance_scale,
        sb_lim=slope_limits(p, veh, disturbance_scale),
        w0_prior=level_fin(veh, disturbance_scale, p.derived.fin_dc_max_rad),
    )


def initial_state(cfg: CoreConfig, s0: float = 0.0) -> CoreState:
    """Zero estimates (or, with ADAP_W1_PRIOR, w1_hat = 1/g_q of the model at u0 in every
    rule; with ADAP_W0_PRIOR, w0_hat = the model's level trim fin, ``cfg.w0_prior``), s = s0
    (the paper: s(0) = 0), neutral fin; the capture armed (cap = 1) when GUID_BRK_A > 0 on the
    fuzzy laws (docs/fin-command.md, "The capture")."""
    W = np.zeros((3, cfg.basis.n_rules))
    if cfg.ctrl != 0 and int(cfg.params.adap_w1_prior):
        veh = cfg.vehicle
        W[1, :] = 1.0 / veh.g_q(veh.u0)
    if cfg.ctrl != 0 and int(cfg.params.adap_w0_prior):
        W[0, :] = cfg.w0_prior
    return CoreState(
        s=s0,
        W=W,
        E_hat=0.0,
        hist=(),
        delta_c=0.0,
        steps=0,
        rejected=0,
        nonfinite=0,
        cap=1.0 if (cfg.ctrl != 0 and cfg.params.guid_brk_a > 0.0) else 0.0,
    )


_tnew = tuple.__new__
_sqrt, _add_reduce = np.sqrt, np.add.reduce
_minimum, _maximum, _f64 = np.minimum, np.maximum, np.float64


def w_norms(W: np.ndarray | None) -> tuple[float, float, float]:
    """Euclidean norms of the rows w0_hat, w1_hat, w2_hat of W (zeros for None: backstepping).
    The log's w*_norm columns; one numpy reduction per row (the same rounding everywhere)."""
    if W is None:
        return (0.0, 0.0, 0.0)
    return tuple(_sqrt(_add_reduce(W * W, 1)).tolist())


def _gs_frac(az: float, ze_m: float, frac: float) -> float:
    """The gain schedule's factor: frac + (1 - frac) min(1, az / ze_m) (az = |z_e| [m], ze_m
    > 0 [m])."""
    return frac + (1.0 - frac) * min(1.0, az / ze_m)


def _finite_meas(m: Measurement) -> bool:
    for v in m:
        if not math.isfinite(v):
            return False
    return True


def step(
    cfg: CoreConfig, st: CoreState, m: Measurement, dt: float | None = None,
    rng: _sb.RangeInput | None = None,
) -> tuple[CoreState, StepOutput]:
    """One control period: guidance, the selected fin law, the adaptive updates.

    With ``SB_ENABLE`` the path is the online one (:mod:`autopilot.seabed`): ``rng`` brings
    the range readings delivered at this step and the supervisor's bottom-following mode
    (None: no reading, the mode of the last step); the first step puts the virtual target at
    the vehicle's x and starts the path level at its depth.

    ``dt`` [s] is the period to integrate over (the real-time runtime passes the measured
    period, clamped to [0.5 h, 2 h]); None: the nominal ``cfg.h`` (lockstep, in-process). A dt
    that is not a positive finite number is rejected like a non-finite measurement.

    Never raises on bad data: a measurement with a non-finite field returns ``st`` with only
    ``rejected`` incremented and the previous command (status STATUS_REJECTED_INPUT); a
    non-finite result is not committed (STATUS_NONFINITE_UPDATE).
    """
    if not _finite_meas(m) or (dt is not None and not (0.0 < dt < math.inf)):
        # a non-finite measurement, or a period that is not a positive finite number
        return st._replace(rejected=st.rejected + 1), StepOutput(
            st.delta_c, STATUS_REJECTED_INPUT, None
        )
    p = cfg.params
    h = cfg.h if dt is None else dt
    veh = cfg.vehicle
    ctrl = cfg.ctrl
    hist = st.hist
    u = m.u
    # Input filters (beyond the paper), each y = y_p + a (x - y_p), a = h / (T + h) (backward
    # Euler of T y' + y = x), T = 0 passes the sample, the first sample initialises them; in
    # this order: q, w low-pass (y_p = y); theta, z, x complementary (y_p = y + h * rate of the
    # kinematics (1)). The law sees the filtered x, z, theta, w, q; u stays raw.
    fl = st.flt
    x_f, z_f, th_f, w, q = m.x, m.z, m.theta, m.w, m.q
    if fl:
        T = p.flt_q_s
        if T > 0.0:
            q = fl[3] + (h / (T + h)) * (q - fl[3])
        T = p.flt_th_s
        if T > 0.0:
            # complementary: predicted by the kinematics (1), theta_dot = q (the filtered
            # gyro rate), corrected towards the sample
            th_p = fl[1] + h * q
            th_f = th_p + (h / (T + h)) * (th_f - th_p)
            if not math.isfinite(th_f):
                # a finite sample of float range's size overflowed the prediction: the
                # kinematics' cos/sin below would raise (math domain error); refused as a
                # non-finite update, as the C core's NaN makes it (tests/c/test_c_fuzz.py)
                return st._replace(nonfinite=st.nonfinite + 1), StepOutput(
                    st.delta_c, STATUS_NONFINITE_UPDATE, None)
        T = p.flt_w_s
        if T > 0.0:
            w = fl[2] + (h / (T + h)) * (w - fl[2])
        T, T_x = p.flt_z_s, p.flt_x_s
        if T > 0.0 or T_x > 0.0:
            # the rates of (1), z_dot = -u sin(theta) + w cos(theta), x_dot = u cos(theta) +
            # w sin(theta), on the filtered theta and the measured w (its low-pass would lag
            # the prediction)
            ct, sn = math.cos(th_f), math.sin(th_f)
            if T > 0.0:
                z_p = fl[0] + h * (m.w * ct - u * sn)
                z_f = z_p + (h / (T + h)) * (z_f - z_p)
            if T_x > 0.0:
                x_p = fl[4] + h * (u * ct + m.w * sn)
                x_f = x_p + (h / (T_x + h)) * (x_f - x_p)
    fl = (z_f, th_f, w, q, x_f)

    s_cur = st.s
    sb = st.sb
    sbt = None
    if p.sb_enable:
        # the online path (autopilot.seabed): readings into the grid, then this step's path
        if not sb:
            s_cur = x_f
            sb = _sb.initial(z_f, s_cur)
        if rng is not None:
            sb = _sb.update(p, sb, rng, m.t, x_f, z_f, th_f, u, w, q)
        sb, sbt, path = _sb.generator_target(p, sb, sb.mode if rng is None else rng.mode,
                                             s_cur, x_f, z_f, th_f - math.atan2(w, u),
                                             cfg.sb_lim)
    else:
        path = cfg.path

    if ctrl == 0:
        # Model-based: accelerations from the model (u constant).
        dist_w, dist_q = veh.disturbance(m.t, cfg.disturbance_scale)
        u_dot = 0.0
        w_dot = veh.f_w(u, w, q, th_f, dist_w)
    elif p.guid_acc_est == 0 and hist:
        u_dot = (u - hist[0]) / h
        w_dot = (w - hist[1]) / h
    else:
        u_dot = 0.0
        w_dot = 0.0

    g = guidance(
        path, s_cur, x_f, z_f, th_f, u, w, q, u_dot, w_dot,
        p.guid_k1, p.guid_k2, p.guid_k_los, p.guid_u_min,
        p.guid_brk_a, p.guid_brk_vmax, p.guid_brk_k_s, st.cap,
    )
    k3 = p.ctrl_k3
    gs = p.gs_ze_m
    cap = st.cap
    if cap > 0.0 and ctrl != 0:
        # the capture (beyond the paper; issue 27): the gains blend from the capture's (k2, k3
        # scheduled by GS_CAP_ZE_M, GS_CAP_FRAC) to the tracking law's (GS_ZE_M, GS_K_FRAC)
        az = abs(g.z_e)
        k2t, k3t = p.guid_k2, k3
        if gs > 0.0:
            kf = _gs_frac(az, gs, p.gs_k_frac)
            k2t, k3t = kf * k2t, kf * k3t
        k2c, k3c = p.guid_cap_k2, p.ctrl_cap_k3
        gc = p.gs_cap_ze_m
        if gc > 0.0:
            kf = _gs_frac(az, gc, p.gs_cap_frac)
            k2c, k3c = kf * k2c, kf * k3c
        k2e = k2t + cap * (k2c - k2t)
        k3 = k3t + cap * (k3c - k3t)
        q_d = g.q_d + (p.guid_k2 - k2e) * (g.v_e - g.v_v)
        g = _tnew(Guidance, (*g[:16], q_d, q - q_d))
    elif gs > 0.0 and ctrl != 0:
        # gain schedule (beyond the paper): k2, k3 fall to GS_K_FRAC of their values near the path
        kf = _gs_frac(abs(g.z_e), gs, p.gs_k_frac)
        q_d = g.q_d + (1.0 - kf) * p.guid_k2 * (g.v_e - g.v_v)
        g = _tnew(Guidance, (*g[:16], q_d, q - q_d))  # g._replace(q_d=..., q_e=...)
        k3 = kf * k3
    q_e = g.q_e
    A = -k3 * q_e - g.v_e + g.v_v  # (18)
    W = st.W
    E_hat = st.E_hat
    comp = 0.0
    saturated = False
    f_q = 0.0

    if ctrl == 0:
        # (9): delta_c = (lambda q_ddot - lambda f_q_dot - f_q + q_d_dot)/g_q + A/g_q
        g_q = veh.g_q(u)
        if g_q == 0.0:  # u = 0 (or |u| < 1e-154): (9) is undefined; nothing is committed
            return st._replace(nonfinite=st.nonfinite + 1), StepOutput(
                st.delta_c, STATUS_NONFINITE_UPDATE, None
            )
        f_q = veh.f_q(u, w, q, th_f, dist_q)
        lam = p.fin_lambda_s
        # Backward differences over h (zero until enough history exists).
        q_ddot = f_q_dot = q_d_dot = 0.0
        if hist:
            f_q_dot = (f_q - hist[5]) / h
            q_d_dot = (g.q_d - hist[4]) / h
            if hist[6] >= 2.0:
                q_ddot = (q - 2.0 * hist[2] + hist[3]) / (h * h)
        delta_0 = (lam * q_ddot - lam * f_q_dot - f_q + q_d_dot) / g_q
        delta_1A = A / g_q
        E_sgn = 0.0
        delta_ca = delta_0 + delta_1A
        delta_c = delta_ca
        W_new, E_new = W, E_hat
        xi = None
    else:
        xi = cfg.basis((g.z_e, g.v_e - g.v_v, q_e, g.x_e, w, q))
        # (w0.xi, w1.xi, w2.xi), summed left to right (cumsum is sequential): the same
        # rounding as a plain C loop, whatever BLAS numpy has (W @ xi is not reproducible).
        y = np.cumsum(W * xi, axis=1)[:, -1]
        delta_0 = float(y[0])
        delta_1A = float(y[1]) * A
        phi = p.rob_sgn_bl
        if phi > 0.0:
            sg = max(-1.0, min(1.0, q_e / phi))
        else:
            sg = (q_e > 0.0) - (q_e < 0.0)
        E_sgn = E_hat * sg
        if ctrl == 2:
            comp = -float(y[2])
            delta_ca = delta_0 + delta_1A + E_sgn + comp  # argument of sat in (33)
            dmax = cfg.dc_max
            if delta_ca > dmax:  # (30)
                delta_c, saturated = dmax, True
            elif delta_ca < -dmax:
                delta_c, saturated = -dmax, True
            else:
                delta_c = delta_ca
        else:
            delta_ca = delta_0 + delta_1A + E_sgn  # (21)
            delta_c = delta_ca
        # Adaptive laws (22) / (34), explicit Euler over h, optional leakage and projection.
        r1 = q_e * A / p.adap_eta1
        if not math.isfinite(r1):  # q_e A overflowed: refuse before numpy warns about inf * 0
            return st._replace(nonfinite=st.nonfinite + 1), StepOutput(
                st.delta_c, STATUS_NONFINITE_UPDATE, None
            )
        r0 = q_e / p.adap_eta0
        r2 = -q_e / p.adap_eta3 if ctrl == 2 else 0.0
        aw = int(p.rob_aw)
        if saturated and aw:
            # anti-windup (beyond the paper): conditional integration while (30) clips
            r0 = r1 = 0.0
            if aw >= 2:
                r2 = 0.0
        rates = np.array((r0, r1, r2))
        W_new = W + h * np.multiply.outer(rates, xi)
        E_new = E_hat + (0.0 if (saturated and aw) else h * abs(q_e) / p.adap_eta2)
        sigma = p.rob_leak
        if sigma > 0.0:
            W_new = W_new - (h * sigma) * W
            E_new = E_new - h * sigma * E_hat
        if p.rob_proj_w > 0.0:
            # np.clip(W_new, -b, b) by its two ufuncs in place (the same values, less overhead)
            b = _f64(p.rob_proj_w)
            _minimum(_maximum(W_new, -b, out=W_new), b, out=W_new)
        if p.rob_proj_e > 0.0:
            E_new = min(max(E_new, 0.0), p.rob_proj_e)

    if cap > 0.0 or (p.guid_brk_a > 0.0 and ctrl != 0):
        # the capture's state: re-armed (1) beyond GUID_CAP_REARM_M of the path, run down to 0
        # over GUID_CAP_BLEND_S while inside the band (GUID_CAP_BND_M, GUID_CAP_BND_DEG)
        az = abs(g.z_e)
        if az > p.guid_cap_rearm_m:
            cap = 1.0
        elif cap > 0.0 and az < p.guid_cap_bnd_m and abs(g.v_e) < p.derived.cap_bnd_rad:
            cap = cap - h / p.guid_cap_blend_s
            if cap < 0.0:
                cap = 0.0
    ds = h * g.s_dot
    s_new = s_cur + ds
    if sbt is not None:
        sb = _sb.advance(p, sb, sbt.z2_cmd, ds, cfg.sb_lim)
    # hist = (u, w, q, q of the step before, q_d, f_q, number of past steps, at most 2)
    if hist:
        hist_new = (u, w, q, hist[2], g.q_d, f_q, 2.0)
    else:
        hist_new = (u, w, q, q, g.q_d, f_q, 1.0)

    ok = (
        math.isfinite(delta_c)
        and math.isfinite(x_f) and math.isfinite(z_f) and math.isfinite(th_f)
        and math.isfinite(w) and math.isfinite(q)
        and math.isfinite(s_new)
        and (sbt is None or (math.isfinite(sb.z0) and math.isfinite(sb.z1)
                             and math.isfinite(sb.z2) and math.isfinite(sb.zt)))
        and math.isfinite(E_new)
        and (xi is None or bool(np.isfinite(W_new).all()))
    )
    if not ok:
        return st._replace(nonfinite=st.nonfinite + 1), StepOutput(
            st.delta_c, STATUS_NONFINITE_UPDATE, None
        )
    # the NamedTuples by tuple.__new__ (their generated __new__ is a Python call), in field order
    diag = _tnew(Diagnostics, (g, A, delta_0, delta_1A, E_sgn, comp, delta_ca, saturated, E_hat,
                               W if xi is not None else None, sbt))
    new = _tnew(CoreState, (s_new, W_new, E_new, hist_new, delta_c, st.steps + 1,
                            st.rejected, st.nonfinite, fl, sb, cap))
    return new, _tnew(StepOutput, (delta_c, STATUS_OK, diag))

