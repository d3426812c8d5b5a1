#!/usr/bin/env python3
"""Generate the C-equivalence vectors tests/vectors/*.txt from the Python core.

    python tools/gen_vectors.py           # rewrite tests/vectors/
    python tools/gen_vectors.py --check   # exit 1 if the committed vectors differ

step.txt: one step of autopilot.core.step per line, every float as float.hex():
    name npar (PNAME value)*npar path p0 p1 p2 p3 dist
    STATE_IN meas(7) status delta_c STATE_OUT has_diag [DIAG]
  STATE = s E_hat delta_c has_hist steps rejected nonfinite hist(7) flt(5) n_rules W(3*n_rules)
    (has_hist covers hist and flt: core.step sets both on every accepted step)
  DIAG  = Guidance(18) A delta_0 delta_1A E_sgn comp delta_ca saturated E_hat w_norms(3)
  path is "sin" (a z0 b omega) or "line" (x0 z0 gamma 0).
prims.txt: "fn args... -> result" lines for wrap_pi, sinc, hypot, memberships.
seabed.txt: steps of core.step(cfg, st, m, dt=None, rng) with SB_ENABLE=1 (bottom following,
autopilot.seabed), the path of the configuration being (40) with the paper's values:
    name npar (PNAME value)*npar STATE_IN SB_IN meas(7) RNG status delta_c STATE_OUT SB_OUT
    has_diag [DIAG TERMS]
  SB    = has_sb [cell_i(64) cell_b(64) cell_n(64) z0 z1 z_hold t_valid z2 zt zt_s pend_b(5) mode
          accepted rejected(5) pend_n(5)]  (has_sb 0: CoreState.sb == ())
  RNG   = has_rng [mode r(5) age(5)]  (has_rng 0: rng None)
  TERMS = b_under alt_hat alt_min b_ahead rise z_t z2 z2_cmd t_valid accepted rejected(5)
  sampled along closed loops over simulated seabeds (sim_plant.models.seabed, sim_plant.models.rangers: the
  first steps, readings gated and lost, mode changes) plus crafted readings (every rejection
  reason, non-finite and huge values), a beam's run of gated readings (compared with its first
  reading, ended by any other outcome), the newest measurement time, z_d'' without its
  low-pass (SB_CURV_TAU_M = 0), a place beyond the float range and a refused step; CLOSE
  (the path anchored to the vehicle: its depth, its slope -tan(gamma) of the flight-path angle
  gamma = theta - atan2(w, u) within the slope bound, no curvature) in a closed loop started
  1.5 m above a flat seabed and on crafted steps (pitched up and down beyond the slope bound,
  u <= 0, a huge theta, a NaN gamma in a refused step).

Cases: the three controllers, saturation on and off, the robustness options, the terms beyond
the paper (input filters FLT_*, gain schedule GS_*, anti-windup ROB_AW, prior ADAP_W1_PRIOR),
several fuzzy grids and paths, sampled along closed-loop runs (plant of sim_plant), plus crafted
edge cases:
z_e = 1e3, v_e near +-pi, v_e == v_v exactly (0/0 in the sinc), U < u_min and U = 0, huge
inputs (1e300) and non-finite measurement fields.
"""

from __future__ import annotations

import argparse
import math
import sys
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

from autopilot import core  # noqa: E402
from autopilot.fuzzy import FuzzyBasis  # noqa: E402
from autopilot.guidance import sinc, wrap_pi  # noqa: E402
from autopilot.params import Params, preset_values  # noqa: E402
from autopilot.path import SinusoidPath, StraightPath, path_frame  # noqa: E402
from autopilot.vehicle import load_vehicle  # noqa: E402
from sim_plant.models.plant import Plant  # noqa: E402

OUT = ROOT / "tests" / "vectors"


def hx(v: float) -> str:
    return float(v).hex()


def state_tokens(st: core.CoreState) -> list[str]:
    assert bool(st.hist) == bool(st.flt), "hist and flt are set together"
    hist = st.hist if st.hist else (0.0,) * 7
    flt = st.flt if st.flt else (0.0,) * 5
    toks = [hx(st.s), hx(st.E_hat), hx(st.delta_c), "1" if st.hist else "0", str(st.steps),
            str(st.rejected), str(st.nonfinite)]
    toks += [hx(v) for v in hist]
    toks += [hx(v) for v in flt]
    W = st.W
    toks.append(str(W.shape[1]))
    toks += [hx(v) for v in W.reshape(-1)]
    return toks


def diag_tokens(d: core.Diagnostics | None) -> list[str]:
    if d is None:
        return ["0"]
    toks = ["1"] + [hx(v) for v in d.g]
    toks += [hx(d.A), hx(d.delta_0), hx(d.delta_1A), hx(d.E_sgn), hx(d.comp), hx(d.delta_ca),
             "1" if d.saturated else "0", hx(d.E_hat)]
    toks += [hx(v) for v in d.w_norms]
    return toks


def path_tokens(path) -> list[str]:
    if isinstance(path, SinusoidPath):
        return ["sin", hx(path.a), hx(path.z0), hx(path.b), hx(path.omega)]
    return ["line", hx(path.x0), hx(path.z0), hx(path.gamma), hx(0.0)]


def line(name: str, over: dict, path, dist: float, cfg, st, m) -> str:
    try:
        st2, out = core.step(cfg, st, m)
    except ZeroDivisionError:
        # Python core bug (see firmware_c/README.md): backstepping divides by g_q = 0 when
        # u = 0. Recorded as status "raise"; the C core must refuse the update (status 2).
        st2 = st._replace(nonfinite=st.nonfinite + 1)
        out = core.StepOutput(st.delta_c, -1, None)
    toks = [name, str(len(over))]
    for k, v in over.items():
        toks += [k, hx(v)]
    toks += path_tokens(path) + [hx(dist)]
    toks += state_tokens(st) + [hx(v) for v in m]
    toks += ["raise" if out.status == -1 else str(out.status), hx(out.delta_c)] + state_tokens(st2) + diag_tokens(out.diag)
    return " ".join(toks)


CONFIGS = [
    # name, overrides, path, disturbance, initial (x, z, theta), steps to fly, samples
    ("sat", {"CTRL_TYPE": 2}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 2400, 14),
    ("unsat", {"CTRL_TYPE": 1}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 1600, 12),
    ("bs", {"CTRL_TYPE": 0}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 1600, 12),
    ("sat_rob", {"CTRL_TYPE": 2, "ROB_SGN_BL": 0.05, "ROB_PROJ_W": 0.5, "ROB_PROJ_E": 0.004,
                 "ROB_LEAK": 0.5}, SinusoidPath(), 1.0, (-12.0, 16.0, 0.15), 2400, 12),
    ("unsat_rob", {"CTRL_TYPE": 1, "GUID_ACC_EST": 1, "ROB_LEAK": 2.0, "ROB_SGN_BL": 0.2,
                   "ROB_PROJ_W": 20.0}, SinusoidPath(), 1.0, (8.0, 17.0, 0.0), 1600, 10),
    ("sat_line", {"CTRL_TYPE": 2, "CTRL_RATE_HZ": 100.0, "FIN_DC_MAX_DEG": 10.0},
     StraightPath(0.0, 20.0, 0.1), 0.5, (6.0, 18.0, -0.15), 1200, 10),
    ("sat_256", {"CTRL_TYPE": 2, "FZ_N_MF": 4, "FZ_IN_MASK": 15}, SinusoidPath(), 1.0,
     (-4.0, 15.0, 0.0), 800, 4),
    ("sat_1", {"CTRL_TYPE": 2, "FZ_N_MF": 1, "FZ_IN_MASK": 1}, SinusoidPath(), 1.0,
     (-4.0, 15.0, 0.0), 800, 6),
    ("sat_64", {"CTRL_TYPE": 2, "FZ_N_MF": 2, "FZ_IN_MASK": 63, "FZ_R_ZE": 2.0},
     SinusoidPath(1.2, 25.0, 2.0, 0.15), 1.0, (-4.0, 30.0, 0.1), 800, 6),
    ("bs_line", {"CTRL_TYPE": 0, "FIN_LAMBDA_S": 0.0}, StraightPath(0.0, 20.0, -0.2), 0.0,
     (-4.0, 15.0, 0.0), 800, 6),
    # the terms beyond the paper: input filters, gain schedule, anti-windup, prior of w1
    ("sat_flt", {"CTRL_TYPE": 2, "FLT_Z_S": 0.3, "FLT_TH_S": 0.1, "FLT_W_S": 0.3,
                 "FLT_Q_S": 0.05}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 1600, 10),
    ("sat_gs", {"CTRL_TYPE": 2, "GS_ZE_M": 1.0, "GS_K_FRAC": 0.3}, SinusoidPath(), 1.0,
     (-4.0, 15.0, 0.0), 2400, 12),
    ("sat_aw1", {"CTRL_TYPE": 2, "ROB_AW": 1}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 1600,
     12),
    ("sat_aw2", {"CTRL_TYPE": 2, "ROB_AW": 2, "ROB_LEAK": 0.5, "ROB_PROJ_W": 0.5,
                 "ROB_PROJ_E": 0.004, "ROB_SGN_BL": 0.05}, SinusoidPath(), 1.0,
     (-12.0, 16.0, 0.15), 1600, 12),
    ("unsat_prior", {"CTRL_TYPE": 1, "ADAP_W1_PRIOR": 1, "GS_ZE_M": 2.0, "GS_K_FRAC": 0.5,
                     "FLT_W_S": 0.2, "FLT_Q_S": 0.02, "ROB_AW": 2}, SinusoidPath(), 1.0,
     (-4.0, 15.0, 0.0), 1600, 10),
    ("bs_flt", {"CTRL_TYPE": 0, "FLT_Z_S": 0.2, "FLT_TH_S": 0.05, "FLT_W_S": 0.1,
                "FLT_Q_S": 0.02, "GS_ZE_M": 1.0, "GS_K_FRAC": 0.3, "ADAP_W1_PRIOR": 1},
     SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 1600, 10),
    ("sat_all", {"CTRL_TYPE": 2, "ROB_AW": 1, "ADAP_W1_PRIOR": 1, "ADAP_ETA1": 1.0,
                 "GS_ZE_M": 1.0, "GS_K_FRAC": 0.3, "FLT_Z_S": 0.3, "FLT_W_S": 0.3,
                 "FLT_TH_S": 0.1, "FLT_Q_S": 0.05}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0),
     2400, 14),
    # the product's default law (the field preset: the table's defaults)
    ("field", {"CTRL_TYPE": 2}, SinusoidPath(), 1.0, (-4.0, 15.0, 0.0), 2400, 14),
    ("field_line", {"CTRL_TYPE": 2, "CTRL_RATE_HZ": 100.0}, StraightPath(0.0, 20.0, 0.1), 0.5,
     (6.0, 18.0, -0.15), 1200, 10),
    ("sat_all_line", {"CTRL_TYPE": 2, "ROB_AW": 2, "ADAP_W1_PRIOR": 1, "GS_ZE_M": 3.0,
                      "GS_K_FRAC": 0.01, "FLT_Z_S": 10.0, "FLT_TH_S": 0.5, "FLT_Q_S": 0.005,
                      "CTRL_RATE_HZ": 100.0, "FIN_DC_MAX_DEG": 10.0},
     StraightPath(0.0, 20.0, 0.1), 0.5, (6.0, 18.0, -0.15), 1200, 10),
]

#: Configurations that also get the crafted edge cases.
EDGE_CONFIGS = ("sat", "unsat", "bs", "sat_rob", "sat_1", "sat_aw1", "sat_all", "bs_flt",
                "field")


def fly(over, path, dist, initial, n):
    """Python closed loop; returns the list of (state, measurement) at every step."""
    cfg = core.make_config(Params(over), path, load_vehicle(), disturbance_scale=dist)
    plant = Plant(cfg.vehicle, disturbance_scale=dist)
    ps = plant.initial(*initial)
    st = core.initial_state(cfg)
    seq = []
    for k in range(n):
        t = k * cfg.h
        m = core.Measurement(t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q)
        seq.append((st, m))
        st, out = core.step(cfg, st, m)
        ps = plant.advance(t, ps, out.delta_c, cfg.h)
    return cfg, seq


def edge_measurements(cfg, st, m):
    """Crafted measurements around a state: large errors, delicate points, bad values."""
    pp = path_frame(cfg.path, st.s)
    out = []
    # the filters move z and theta off the crafted values: the exact v_e == v_v cases need raw ones
    filtered = any(cfg.params[n] > 0.0 for n in ("FLT_Z_S", "FLT_TH_S", "FLT_W_S", "FLT_Q_S"))
    out.append(("ze1e3", m._replace(z=pp.z_d + 1e3, x=pp.x_d)))
    out.append(("ze-1e3", m._replace(z=pp.z_d - 1e3, x=pp.x_d)))
    alpha = math.atan2(m.w, m.u)
    for tag, dv in (("vepi-", math.pi - 1e-9), ("vepi+", -math.pi + 1e-9), ("vepi", math.pi),
                    ("ve3pi", 3 * math.pi + 0.3)):
        out.append((tag, m._replace(theta=pp.v_d + alpha + dv)))
    # v_e == v_v == 0 exactly: on the path, aligned with the tangent, w = 0
    if not filtered:
        out.append(("vev0", m._replace(x=pp.x_d, z=pp.z_d, theta=pp.v_d, w=0.0)))
    # v_e == v_v != 0 exactly: search a z offset that makes them equal to the last bit
    found = 0
    for j in range(1, 4000 if not filtered else 1):
        zo = 0.37 * j / 4000.0 * 5.0
        g0 = _g(cfg, st, m._replace(x=pp.x_d, z=pp.z_d + zo, w=0.0, theta=0.0))
        th = g0.v_v + pp.v_d
        mm = m._replace(x=pp.x_d, z=pp.z_d + zo, w=0.0, theta=th)
        g1 = _g(cfg, st, mm)
        if g1.v_e == g1.v_v and g1.v_e != 0.0:
            out.append((f"vevv{found}", mm))
            found += 1
            if found == 2:
                break
    if found == 0 and not filtered:
        raise RuntimeError("no exact v_e == v_v case found")
    out.append(("Ulow", m._replace(u=0.01, w=-0.02)))
    out.append(("U0", m._replace(u=0.0, w=0.0)))
    out.append(("Uneg0", m._replace(u=-0.0, w=-0.0)))
    out.append(("q1e300", m._replace(q=1e300)))
    out.append(("q-1e300", m._replace(q=-1e300)))
    out.append(("z1e300", m._replace(z=1e300)))
    out.append(("x1e300", m._replace(x=-1e300)))
    out.append(("w1e300", m._replace(w=1e300)))
    out.append(("th1e300", m._replace(theta=1e300)))
    out.append(("t1e300", m._replace(t=1e300)))
    out.append(("max", m._replace(u=1.7976931348623157e308, w=1.7976931348623157e308)))
    out.append(("tiny", m._replace(u=5e-324, w=-5e-324, q=5e-324)))
    for fld in ("t", "x", "z", "theta", "u", "w", "q"):
        for tag, v in (("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf)):
            if fld in ("x", "q", "theta") or tag == "nan":
                out.append((f"{fld}{tag}", m._replace(**{fld: v})))
    return out


def _g(cfg, st, m):
    """Guidance of a step (any controller)."""
    _, out = core.step(cfg, st, m)
    return out.diag.g


def gen_step() -> list[str]:
    lines = []
    for name, over, path, dist, initial, n, samples in CONFIGS:
        # every configuration is relative to the paper's law (its values are written into the
        # vector, so the C side sees them whatever its defaults), but the field ones
        if not name.startswith("field"):
            over = {**preset_values("paper"), **over}
        cfg, seq = fly(over, path, dist, initial, n)
        idx = sorted(set([0, 1, 2, 3] + [int(i * (n - 1) / (samples - 1)) for i in range(samples)]))
        for k in idx:
            st, m = seq[k]
            lines.append(line(f"{name}@{k}", over, path, dist, cfg, st, m))
        if name in EDGE_CONFIGS:
            st, m = seq[n // 2]
            for tag, mm in edge_measurements(cfg, st, m):
                lines.append(line(f"{name}:{tag}", over, path, dist, cfg, st, mm))
            # a huge estimate in the state: the update overflows -> NONFINITE_UPDATE
            if cfg.ctrl != 0:
                W = st.W.copy()
                W[1, :] = 1.7e308
                lines.append(line(f"{name}:Wmax", over, path, dist, cfg, st._replace(W=W), m))
                lines.append(line(f"{name}:Einf", over, path, dist, cfg,
                                  st._replace(E_hat=1.7e308), m._replace(q=1e10)))
                # w1 at -DBL_MAX and q_e A huge but finite: the w1 update overflows (refused),
                # unless the anti-windup freezes it while (30) clips (accepted)
                W = st.W.copy()
                W[1, :] = -sys.float_info.max
                lines.append(line(f"{name}:W1aw", over, path, dist, cfg, st._replace(W=W),
                                  m._replace(q=1e150)))
            lines.append(line(f"{name}:s1e300", over, path, dist, cfg, st._replace(s=1e300), m))
    return lines


def gen_prims() -> list[str]:
    lines = []
    vals = [0.0, -0.0, 1e-300, 5e-324, 1e-5, -1e-5, 9.99e-5, 1e-4, 0.5, -1.0, 3.0, math.pi,
            -math.pi, math.pi - 1e-16, 2 * math.pi, -3 * math.pi, 7.5, -1e3, 1e10, 1e300,
            -1e300, math.nan, math.inf, -math.inf]
    for v in vals:
        lines.append(f"wrap_pi {hx(v)} {hx(wrap_pi(v))}")
        if math.isfinite(v) or math.isnan(v):
            lines.append(f"sinc {hx(v)} {hx(sinc(v)) if math.isfinite(v) else hx(math.nan)}")
    pairs = [(3.0, 4.0), (1.25, 0.0), (0.0, 0.0), (-0.0, 0.0), (1e-320, 3e-321), (1e300, 1e300),
             (1.7e308, 1.7e308), (math.inf, math.nan), (math.nan, 1.0), (1.25, 0.03),
             (1.2499999, -0.1), (5e-324, 5e-324)]
    import random

    rng = random.Random(17)
    for _ in range(200):
        pairs.append((rng.uniform(-3, 3) * 10 ** rng.randint(-8, 8), rng.gauss(0, 1)))
    for a, b in pairs:
        lines.append(f"hypot {hx(a)} {hx(b)} {hx(math.hypot(a, b))}")
    for mask, n_mf in ((7, 3), (1, 1), (63, 2), (15, 4), (1, 7)):
        basis = FuzzyBasis(mask=mask, n_mf=n_mf, ranges=(5.0, 0.5, 0.5, 5.0, 0.5, 0.5))
        for k, i in enumerate(basis.inputs):
            for x in (0.0, 0.1, -2.3, 1e3, 1e300, -1e300, 1.7976931348623157e308, 4.99, 5e-324):
                ms = basis.memberships(i, x)
                lines.append(f"mf {mask} {n_mf} {k} {hx(x)} " + " ".join(hx(v) for v in ms))
    return lines


def sb_tokens(sb) -> list[str]:
    if not sb:
        return ["0"]
    toks = ["1"] + [hx(v) for v in (*sb.cell_i, *sb.cell_b, *sb.cell_n)]
    toks += [hx(sb.z0), hx(sb.z1), hx(sb.z_hold), hx(sb.t_valid), hx(sb.z2),
             hx(sb.zt), hx(sb.zt_s)]
    toks += [hx(v) for v in sb.pend_b]
    toks += [str(sb.mode), str(sb.accepted)] + [str(v) for v in sb.rejected]
    toks += [str(v) for v in sb.pend_n]
    return toks


def sb_line(name: str, over: dict, cfg, st, m, rng) -> str:
    st2, out = core.step(cfg, st, m, None, rng)
    toks = [name, str(len(over))]
    for k, v in over.items():
        toks += [k, hx(v)]
    toks += state_tokens(st) + sb_tokens(st.sb) + [hx(v) for v in m]
    toks += ["0"] if rng is None else (["1", str(rng.mode)] + [hx(v) for v in (*rng.r, *rng.age)])
    toks += [str(out.status), hx(out.delta_c)] + state_tokens(st2) + sb_tokens(st2.sb)
    toks += diag_tokens(out.diag)
    if out.diag is not None:
        t = out.diag.sb
        toks += [hx(v) for v in t[:9]] + [str(t.accepted)] + [str(v) for v in t.rejected]
    return " ".join(toks)


#: bottom-following closed loops: name, overrides, seabed, range sensor model kwargs, duration
#: [, initial (x, z, theta)]
SB_CONFIGS = [
    ("sb_paper", {"SB_ENABLE": 1}, "paper", {"noise_sd_m": 0.1}, 20.0),
    ("sb_ardusub", {"SB_ENABLE": 1}, "paper",
     {"noise_sd_m": 0.1, "outlier_rate_hz": 0.2, "outlier_mean_m": 5.0, "outlier_sd_m": 2.0},
     20.0),
    ("sb_lost", {"SB_ENABLE": 1, "SB_FORGET_N": 3, "SB_LOOK_M": 0.0}, "paper",
     {"noise_sd_m": 0.05, "lost": ((5.0, 14.0),), "latency_s": 0.05}, 20.0),
    ("sb_step", {"SB_ENABLE": 1, "CTRL_TYPE": 1, "SB_CELL_M": 0.3}, "step",
     {"noise_sd_m": 0.05}, 70.0),
    # 1.5 m above the flat 25 m seabed with a 5 m set-point: CLOSE, then TRACK
    ("sb_close", {"SB_ENABLE": 1, "SB_ALT_M": 5.0}, "flat", {"noise_sd_m": 0.05}, 20.0,
     (-4.0, 23.5, 0.0)),
]


def _recorder(seq: list, cfg):
    """A step_fn (sim_plant RunSpec) running the Python core and recording every step's inputs
    and its new state in seq."""
    def f(cfg_, st, m, dt=None, rng=None):
        st2, out = core.step(cfg_, st, m, dt, rng)
        seq.append((cfg_, st, m, rng, st2))
        return st2, out
    return f


def _one_beam(seabed, j: int, r: float, age: float):
    rr, aa = [math.nan] * seabed.N_BEAMS, [0.0] * seabed.N_BEAMS
    rr[j], aa[j] = r, age
    return seabed.RangeInput(seabed.MODE["TRACK"], tuple(rr), tuple(aa))


def gen_seabed() -> list[str]:
    from autopilot import seabed
    from sim_plant.closed_loop import RunSpec, run
    from sim_plant.models.rangers import RangeSensorModel
    from sim_plant.models.seabed import make_seabed

    lines = []
    for name, over, bed, rkw, dur, *init in SB_CONFIGS:
        seq: list = []
        run(RunSpec(controller=core.CONTROLLERS[int(over.get("CTRL_TYPE", 2))],
                    duration_s=dur, params=over, seabed=make_seabed(bed),
                    rangers=RangeSensorModel(**rkw), supervise=True,
                    step_fn=partial(_recorder, seq),
                    initial=init[0] if init else (0.0, 20.0, 0.0)))
        cfg = seq[0][0]
        assert cfg.params == Params(over)  # what the vector line gives the C side
        pick = {0, 1, 2, 3}
        pick |= {int(i * (len(seq) - 1) / 11) for i in range(12)}
        gated = lost = changed = 0
        for k, (_, st, _m, _rng, st2) in enumerate(seq):
            if not st.sb or not st2.sb:
                continue
            d = [b - a for a, b in zip(st.sb.rejected, st2.sb.rejected, strict=True)]
            if d[seabed.REJECT["GATE"]] and gated < 6:
                pick.add(k)
                gated += 1
            if d[seabed.REJECT["NO_RETURN"]] and lost < 3:
                pick.add(k)
                lost += 1
            if st.sb.mode != st2.sb.mode and changed < 6:
                pick.add(k)
                changed += 1
        for k in sorted(pick):
            _, st, m, rng, _ = seq[k]
            lines.append(sb_line(f"{name}@{k}", over, cfg, st, m, rng))
        if name != "sb_paper":
            continue
        # crafted readings of one beam on a grid built in flight
        _, st, m, _, _ = seq[len(seq) // 2]
        nan5 = (math.nan,) * seabed.N_BEAMS
        for tag, j, r, age in (("nan", 0, math.nan, 0.0), ("zero", 0, 0.0, 0.0),
                               ("-inf", 1, -math.inf, 0.0), ("agenan", 2, 5.0, math.nan),
                               ("ageinf", 3, 5.0, math.inf), ("ageneg", 4, 5.0, -0.01),
                               ("age-0", 0, 5.0, -0.0), ("old", 0, 5.0, 0.51),
                               ("age-1ms", 1, 5.8, -0.001), ("age-1.1ms", 1, 5.8, -0.0011),
                               ("rinf", 1, math.inf, 0.0), ("r1e300", 0, 1e300, 0.0),
                               ("rmax", 0, sys.float_info.max, 0.1), ("short", 0, 0.2, 0.0),
                               ("gate", 0, 12.0, 0.0), ("ok", 3, 5.9, 0.3)):
            rr, aa = list(nan5), [0.0] * seabed.N_BEAMS
            rr[j], aa[j] = r, age
            rng = seabed.RangeInput(seabed.MODE["TRACK"], tuple(rr), tuple(aa))
            lines.append(sb_line(f"{name}:{tag}", over, cfg, st, m, rng))
        all5 = seabed.RangeInput(seabed.MODE["TRACK"], (5.0, 5.8, 5.8, 5.8, 5.8),
                                 (0.0, 0.1, 0.2, 0.3, 0.4))
        lines.append(sb_line(f"{name}:graze", over, cfg, st, m._replace(theta=1.5), all5))
        for mode in seabed.MODE.values():
            lines.append(sb_line(f"{name}:mode{mode}", over, cfg, st, m,
                                 seabed.RangeInput(mode, nan5, (0.0,) * seabed.N_BEAMS)))
        lines.append(sb_line(f"{name}:mode99", over, cfg, st, m,
                             seabed.RangeInput(99, nan5, (0.0,) * seabed.N_BEAMS)))
        lines.append(sb_line(f"{name}:norng", over, cfg, st, m, None))
        lines.append(sb_line(f"{name}:refused", over, cfg, st._replace(s=math.nan), m, all5))
        lines.append(sb_line(f"{name}:first", over, cfg, st._replace(sb=(), s=-3.0), m, all5))
        lines.append(sb_line(f"{name}:xnan", over, cfg, st, m._replace(x=math.nan), all5))
        lines.append(sb_line(f"{name}:xhuge", over, cfg, st, m._replace(x=1.7e308), all5))
        lines.append(sb_line(f"{name}:zhuge", over, cfg, st, m._replace(z=1.7e308), all5))
        # ages out of order: t_valid is the newest measurement time, not the last one's
        lines.append(sb_line(f"{name}:ages", over, cfg, st, m, seabed.RangeInput(
            seabed.MODE["TRACK"], (5.0, 5.8, 5.8, 5.8, 5.8), (0.4, 0.0, 0.3, -0.001, 0.2))))
        # a beam's run of gated readings: started by a gated reading (12 m, the bottom at
        # about 5 m), compared with that first reading, ended by any other outcome
        one = partial(_one_beam, seabed, 0)
        st_g, _ = core.step(cfg, st, m, None, one(12.0, 0.0))
        assert st_g.sb.pend_n[0] == 1
        m2 = m._replace(t=m.t + cfg.h)
        for tag, r, age in (("run-agree", 12.6, 0.0), ("run-drift", 13.2, 0.0),
                            ("run-noret", 0.0, 0.0), ("run-stale", 12.0, 0.6),
                            ("run-range", 0.1, 0.0), ("run-ok", 5.0, 0.0)):
            lines.append(sb_line(f"{name}:{tag}", over, cfg, st_g, m2, one(r, age)))
        st_g2, _ = core.step(cfg, st_g, m2, None, one(12.6, 0.0))
        m3 = m2._replace(t=m2.t + cfg.h)
        for tag, r in (("run3-agree", 12.9), ("run3-drift", 13.3)):
            lines.append(sb_line(f"{name}:{tag}", over, cfg, st_g2, m3, one(r, 0.0)))
        lines.append(sb_line(f"{name}:graze-run", over, cfg, st_g, m2._replace(theta=1.5),
                             one(12.0, 0.0)))
        # z_d'' without its low-pass, and a long one
        for tau in (0.0, 20.0):
            over2 = {**over, "SB_CURV_TAU_M": tau}
            cfg2 = core.make_config(Params(over2))
            lines.append(sb_line(f"{name}:tau{tau:g}", over2, cfg2, st, m, all5))
        # CLOSE: the path anchored to the vehicle (depth z, slope -tan(gamma) within the slope
        # bound, z_d'' 0); gamma = theta - atan2(w, u) of the filtered theta and w, the raw u
        close = seabed.MODE["CLOSE"]
        nf = {**over, "FLT_Z_S": 0.0, "FLT_X_S": 0.0, "FLT_TH_S": 0.0, "FLT_W_S": 0.0,
              "FLT_Q_S": 0.0}
        cfg_nf = core.make_config(Params(nf))
        for tag, mm in (("up", m._replace(theta=0.12, w=0.05)),
                        ("down", m._replace(theta=-0.2, w=-0.1)),
                        ("steep-up", m._replace(theta=1.2)), ("steep-down", m._replace(theta=-1.4)),
                        ("half-pi", m._replace(theta=math.pi / 2, w=0.0)),
                        ("u0", m._replace(theta=0.1, u=0.0, w=0.0)),
                        ("u-neg", m._replace(theta=0.1, u=-1.5, w=0.2)),
                        ("w-huge", m._replace(theta=0.0, w=1e300)),
                        ("theta-huge", m._replace(theta=1e300))):
            rc = seabed.RangeInput(close, all5.r, all5.age)
            lines.append(sb_line(f"{name}:close-{tag}", nf, cfg_nf, st, mm, rc))
        # with the filters on, and with no reading (the last mode: CLOSE held)
        lines.append(sb_line(f"{name}:close-flt", over, cfg, st, m._replace(theta=0.3),
                             seabed.RangeInput(close, nan5, (0.0,) * seabed.N_BEAMS)))
        st_c, _ = core.step(cfg, st, m, None, seabed.RangeInput(close, nan5, all5.age))
        assert st_c.sb.mode == close
        lines.append(sb_line(f"{name}:close-norng", over, cfg, st_c,
                             m._replace(t=m.t + cfg.h, theta=-0.1), None))
        lines.append(sb_line(f"{name}:close-track", over, cfg, st_c, m._replace(t=m.t + cfg.h),
                             all5))
        # a NaN gamma (the theta filter overflows: inf - inf): no exception, the step refused
        st_n = st._replace(flt=(*st.flt[:1], sys.float_info.max, *st.flt[2:]))
        mn = m._replace(theta=0.0, q=1e308)
        assert core.step(cfg, st_n, mn, None, None)[1].status == core.STATUS_NONFINITE_UPDATE
        lines.append(sb_line(f"{name}:close-gamma-nan", over, cfg, st_n, mn,
                             seabed.RangeInput(close, nan5, (0.0,) * seabed.N_BEAMS)))
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="generate tests/vectors from the Python core")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    files = {
        "step.txt": "\n".join(gen_step()) + "\n",
        "prims.txt": "\n".join(gen_prims()) + "\n",
        "seabed.txt": "\n".join(gen_seabed()) + "\n",
    }
    if a.check:
        bad = [n for n, t in files.items() if not (OUT / n).exists() or (OUT / n).read_text() != t]
        if bad:
            print("out of date:", ", ".join(bad), file=sys.stderr)
            return 1
        print("vectors up to date")
        return 0
    OUT.mkdir(parents=True, exist_ok=True)
    for n, t in files.items():
        (OUT / n).write_text(t)
        print(f"wrote {OUT / n}: {t.count(chr(10))} lines, {len(t)} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
