"""Step-by-step equivalence of the C core (double build, through autopilot.ccore) with the
committed vectors generated from the Python core by tools/gen_vectors.py.

Every output (status, command, new state incl. W and the history, every diagnostic) must satisfy
|c - py| <= 1e-15 + 1e-12 |py|. The tolerance is not zero only because numpy's ``W @ xi`` (BLAS)
sums in another order than the C loop; everything else is bit-identical (same libm calls, same
order of operations, CPython's own hypot algorithm).
"""

from __future__ import annotations

import ctypes as ct
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from autopilot import core
from autopilot.fuzzy import FuzzyBasis
from autopilot.params import Params
from autopilot.vehicle import load_vehicle
from tests.support.c_vectors import VEC_DIR, flat_diag, flat_state, read_steps, worst
from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

ATOL, RTOL = 1e-15, 1e-12
CASES = read_steps()
STATS: dict[str, float] = {"max_rel": 0.0, "bit_identical_fields": 0, "fields": 0}


@pytest.fixture(scope="module")
def lib():
    try:
        return ccore.load("double")
    except ccore.CCoreUnavailable as exc:  # pragma: no cover - build environment broken
        pytest.fail(str(exc))


_cfg_cache: dict = {}


def _cfg_and_step(case, real="double"):
    key = (tuple(sorted(case.over.items())), case.path, case.dist, real)
    if key not in _cfg_cache:
        cfg = core.make_config(Params(case.over), case.path, load_vehicle(),
                               disturbance_scale=case.dist)
        _cfg_cache[key] = (cfg, ccore.make_c_step(cfg, real))
    return _cfg_cache[key]


def _check(label, a, b, atol=ATOL, rtol=RTOL):
    ok, i, ai, bi, ex = worst(a, b, atol, rtol)
    assert ok, f"{label}: worst index {i}: C {ai!r} ({float(ai).hex() if isinstance(ai, float) else ai}) vs Python {bi!r} ({float(bi).hex() if isinstance(bi, float) else bi}), excess {ex:.3e}"
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        m = np.isfinite(a) & np.isfinite(b) & (b != 0)
        if m.any():
            STATS["max_rel"] = max(STATS["max_rel"], float((np.abs(a[m] - b[m]) / np.abs(b[m])).max()))
    STATS["fields"] += a.size
    STATS["bit_identical_fields"] += int(((a == b) | (np.isnan(a) & np.isnan(b))).sum())


def test_vectors_cover_the_delicate_points():
    names = {c.name.split(":")[-1] for c in CASES}
    for tag in ("ze1e3", "vepi-", "vepi+", "vev0", "vevv0", "U0", "Ulow", "q1e300", "xnan",
                "qinf", "Wmax"):
        assert tag in names, tag
    ctrls = {int(c.over["CTRL_TYPE"]) for c in CASES}
    assert ctrls == {0, 1, 2}
    sat = [c.diag[24] for c in CASES if c.diag is not None and c.over["CTRL_TYPE"] == 2]
    assert 0.0 in sat and 1.0 in sat, "saturation on and off"
    statuses = {c.status for c in CASES}
    assert {0, 1, 2} <= statuses
    for c in CASES:
        if c.name.endswith(("vev0", "vevv0", "vevv1")) and c.diag is not None:
            assert c.diag[9] == c.diag[11], "v_e == v_v exactly"


def _on(c, name):
    return c.over.get(name, 0.0) > 0.0


def test_vectors_cover_the_terms_beyond_the_paper():
    """Filters (first sample and recurrence, every channel, the backstepping law too), the gain
    schedule inside and outside GS_ZE_M, the anti-windup freezing while (30) clips (and the
    overflowing w1 update it freezes), and the prior of w1 in the initial state."""
    flt = [c for c in CASES if any(_on(c, f"FLT_{k}_S") for k in ("Z", "TH", "W", "Q"))]
    assert {int(c.over["CTRL_TYPE"]) for c in flt} == {0, 1, 2}
    assert any(not c.st_in.flt and c.status == 0 for c in flt), "first sample"
    assert any(c.st_in.flt and c.status == 0 and c.st_out.flt != (c.meas.z, c.meas.theta,
                                                                   c.meas.w, c.meas.q)
               for c in flt), "recurrence"
    for k in ("Z", "TH", "W", "Q"):
        assert any(_on(c, f"FLT_{k}_S") for c in flt), k
    gs = [c for c in CASES if _on(c, "GS_ZE_M") and c.over["CTRL_TYPE"] != 0 and c.diag]
    assert any(abs(c.diag[8]) < c.over["GS_ZE_M"] for c in gs), "schedule active"
    assert any(abs(c.diag[8]) >= c.over["GS_ZE_M"] for c in gs), "schedule at full gain"
    assert any(_on(c, "GS_ZE_M") and c.over["CTRL_TYPE"] == 0 for c in CASES)
    for aw in (1, 2):
        frozen = [c for c in CASES if c.over.get("ROB_AW") == aw and c.status == 0
                  and c.diag[24] == 1.0]
        assert frozen, f"ROB_AW={aw} while clipping"
    for c in CASES:
        if c.over.get("ROB_AW", 0) >= 1 and c.status == 0 and c.diag[24] == 1.0 and not (
                _on(c, "ROB_LEAK") or _on(c, "ROB_PROJ_W") or _on(c, "ROB_PROJ_E")):
            assert np.array_equal(c.st_out.W[:2], c.st_in.W[:2]), c.name
            assert c.st_out.E_hat == c.st_in.E_hat, c.name
            if c.over["ROB_AW"] == 2:
                assert np.array_equal(c.st_out.W[2], c.st_in.W[2]), c.name
    byname = {c.name: c for c in CASES}
    assert byname["sat:W1aw"].status == core.STATUS_NONFINITE_UPDATE
    assert byname["sat_aw1:W1aw"].status == core.STATUS_OK
    prior = [c for c in CASES if c.over.get("ADAP_W1_PRIOR") == 1 and c.st_in.steps == 0]
    assert {int(c.over["CTRL_TYPE"]) for c in prior} == {0, 1, 2}
    g_q = load_vehicle().g_q(load_vehicle().u0)
    for c in prior:
        want = 0.0 if c.over["CTRL_TYPE"] == 0 else 1.0 / g_q
        assert (c.st_in.W[1] == want).all() and not c.st_in.W[[0, 2]].any(), c.name


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_step_vector(lib, case):
    cfg, c_step = _cfg_and_step(case)
    st, out = c_step(cfg, case.st_in, case.meas)
    if case.status is None:
        # the Python core raised ZeroDivisionError (backstepping with g_q = 0): C refuses
        assert out.status == core.STATUS_NONFINITE_UPDATE
        assert st.nonfinite == case.st_in.nonfinite + 1
        assert out.delta_c == case.st_in.delta_c
        return
    assert out.status == case.status, case.name
    _check(f"{case.name} delta_c", [out.delta_c], [case.delta_c])
    _check(f"{case.name} state", flat_state(st), flat_state(case.st_out))
    assert bool(st.hist) == bool(case.st_out.hist)
    assert (st.steps, st.rejected, st.nonfinite) == (
        case.st_out.steps, case.st_out.rejected, case.st_out.nonfinite)
    if case.diag is None:
        assert out.diag is None
    else:
        assert out.diag is not None
        _check(f"{case.name} diag", flat_diag(out.diag), case.diag)
        if case.over["CTRL_TYPE"] != 0:
            _check(f"{case.name} diag.W", out.diag.W, case.st_in.W, 0.0, 0.0)
        else:
            assert out.diag.W is None


def test_report_worst_step_error():
    """Runs after the vectors (file order): prints the worst relative error seen."""
    print(f"\nC double vs Python, step vectors: worst relative error {STATS['max_rel']:.3e}, "
          f"{STATS['bit_identical_fields']}/{STATS['fields']} fields bit-identical")
    assert STATS["max_rel"] <= RTOL


def _prims():
    for ln in (VEC_DIR / "prims.txt").read_text().splitlines():
        yield ln.split()


def test_primitives_bit_exact(lib):
    """wrap_pi, sinc, hypot (CPython's vector_norm) and the memberships: identical bits."""
    L = lib.lib
    r = lib.real_t
    n = 0
    for t in _prims():
        fn = t[0]
        if fn == "wrap_pi":
            x, want = float.fromhex(t[1]), float.fromhex(t[2])
            got = L.auv_wrap_pi(x)
        elif fn == "sinc":
            x, want = float.fromhex(t[1]), float.fromhex(t[2])
            got = L.auv_sinc(x)
        elif fn == "hypot":
            a, b, want = (float.fromhex(v) for v in t[1:4])
            got = L.auv_hypot(a, b)
        elif fn == "mf":
            mask, n_mf, k, x = int(t[1]), int(t[2]), int(t[3]), float.fromhex(t[4])
            want_m = [float.fromhex(v) for v in t[5:]]
            b = lib.S["Basis"]()
            assert L.auv_basis_init(b, mask, n_mf, (r * 6)(5.0, 0.5, 0.5, 5.0, 0.5, 0.5)) == 0
            out = (r * ccore.MAX_MF)()
            L.auv_basis_memberships(b, k, x, out)
            got_m = list(out)[:n_mf]
            assert got_m == want_m, (t[:5], got_m, want_m)
            n += 1
            continue
        else:
            raise AssertionError(fn)
        assert (got == want) or (math.isnan(got) and math.isnan(want)), (t, got.hex(), want.hex())
        if not math.isnan(want):
            assert math.copysign(1.0, got) == math.copysign(1.0, want), t
        n += 1
    assert n > 300


def test_basis_eval_matches_python(lib):
    """Full xi vectors (Kronecker order, ((1.0*a)*b)*c products) identical for random inputs."""
    L, r = lib.lib, lib.real_t
    rng = np.random.default_rng(3)
    for mask, n_mf in ((7, 3), (63, 2), (15, 4), (1, 1), (5, 7)):
        basis = FuzzyBasis(mask=mask, n_mf=n_mf, ranges=(5.0, 0.5, 0.5, 5.0, 0.5, 0.5))
        b = lib.S["Basis"]()
        assert L.auv_basis_init(b, mask, n_mf, (r * 6)(5.0, 0.5, 0.5, 5.0, 0.5, 0.5)) == 0
        assert b.n_rules == basis.n_rules
        for _ in range(200):
            sig = tuple(float(v) for v in rng.normal(size=6) * 10.0 ** rng.integers(-3, 4, 6))
            xi = (r * ccore.AUV_MAX_RULES)()
            L.auv_basis_eval(b, (r * 6)(*sig), xi)
            got = np.array(list(xi)[: basis.n_rules])
            assert np.array_equal(got, basis(sig)), (mask, n_mf, sig)
        for big in (1e300, -1e300, 1.7976931348623157e308):
            sig = (big,) * 6
            xi = (r * ccore.AUV_MAX_RULES)()
            L.auv_basis_eval(b, (r * 6)(*sig), xi)
            got = np.array(list(xi)[: basis.n_rules])
            assert np.array_equal(got, basis(sig))
            assert abs(got.sum() - 1.0) < 1e-12


def test_vehicle_model_bit_exact(lib):
    L = lib.lib
    veh = load_vehicle()
    cv = lib.vehicle(veh)
    rng = np.random.default_rng(5)
    for _ in range(500):
        u, w, q, th, d, t = (float(v) for v in rng.normal(size=6) * [1, 0.5, 0.5, 1, 0.2, 30])
        assert L.auv_vehicle_f_w(cv, u, w, q, th, d) == veh.f_w(u, w, q, th, d)
        assert L.auv_vehicle_f_q(cv, u, w, q, th, d) == veh.f_q(u, w, q, th, d)
        assert L.auv_vehicle_g_q(cv, u) == veh.g_q(u)
        assert L.auv_vehicle_d(cv, t) == veh.d(t)
    assert L.auv_vehicle_check(cv) == 0
    dv = lib.S["Vehicle"]()
    L.auv_vehicle_default(dv)
    for f in ccore.VEHICLE_FIELDS:
        assert getattr(dv, f) == getattr(veh, f), f


def test_vectors_still_match_the_python_core():
    """The committed expectations are what the current Python core computes (regenerate with
    tools/gen_vectors.py when the core changes)."""
    import warnings

    for case in CASES[::3]:
        cfg, _ = _cfg_and_step(case)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                st, out = core.step(cfg, case.st_in, case.meas)
            except ZeroDivisionError:
                assert case.status is None
                continue
        assert out.status == case.status, case.name
        _check(f"py {case.name}", flat_state(st), flat_state(case.st_out), 0.0, 0.0)


@pytest.mark.parametrize("real", ["double", "float"])
def test_initial_state_matches_python(real):
    """auv_config_init + auv_state_init give core.initial_state (the priors of w1 and w0 and
    the capture's weight included): the state the runtime re-initialises on a reset parameter
    (autopilot/runtime/loop.py set_param: initial_state of the new configuration, s kept), bit
    for bit in double."""
    L = ccore.load(real)
    veh_b = dataclasses.replace(load_vehicle(), u0=1.6, M_uudelta=-40.0)
    checked = 0
    for veh in (load_vehicle(), veh_b):
        for ctrl in (0, 1, 2):
            for prior, w0p, brk in ((0, 0, 0.0), (1, 0, 0.0), (1, 1, 0.05), (0, 1, 0.0)):
                for grid in ({}, {"FZ_N_MF": 2, "FZ_IN_MASK": 63}):
                    cfg = core.make_config(Params({"CTRL_TYPE": ctrl, "ADAP_W1_PRIOR": prior,
                                                   "ADAP_W0_PRIOR": w0p, "GUID_BRK_A": brk,
                                                   **grid}), vehicle=veh)
                    cc = L.config(cfg)
                    if real == "double":
                        assert cc.w0_prior == cfg.w0_prior
                        assert cc.cap_bnd_rad == cfg.params.derived.cap_bnd_rad
                    cst = L.S["State"]()
                    ct.memset(ct.byref(cst), 0x55, ct.sizeof(cst))
                    L.lib.auv_state_init(ct.byref(cc), ct.byref(cst), 3.25)
                    py = core.initial_state(cfg, s0=3.25)
                    n = cfg.basis.n_rules
                    W = np.ctypeslib.as_array(cst.W).astype(np.float64)
                    if real == "double":
                        assert np.array_equal(W[:, :n], py.W), (ctrl, prior)
                    else:
                        assert np.allclose(W[:, :n], py.W, rtol=1e-6, atol=0.0), (ctrl, prior)
                    assert not W[:, n:].any()
                    assert (ctrl != 0 and prior == 1) == bool(W[1, :n].all())
                    assert (ctrl != 0 and w0p == 1) == bool(W[0, :n].all())
                    assert cst.cap == py.cap == (1.0 if ctrl != 0 and brk > 0.0 else 0.0)
                    assert cst.has_hist == 0 and not any(cst.flt) and not any(cst.hist)
                    assert (cst.s, cst.E_hat, cst.delta_c) == (3.25, 0.0, 0.0)
                    assert (cst.steps, cst.rejected, cst.nonfinite) == (0, 0, 0)
                    assert py.hist == () and py.flt == ()
                    checked += 1
    assert checked == 48


_t = hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ctrl=hs.sampled_from([0, 1, 2]), flt=hs.tuples(_t, _t, _t, _t),
       gs=hs.one_of(hs.just(0.0), hs.floats(0.0, 100.0)), frac=hs.floats(0.01, 1.0),
       aw=hs.sampled_from([0, 1, 2]), prior=hs.sampled_from([0, 1]),
       eta1=hs.sampled_from([0.01, 1.0]), jitter=hs.booleans(),
       init=hs.tuples(hs.floats(-10.0, 10.0), hs.floats(14.0, 26.0), hs.floats(-0.2, 0.2)),
       seed=hs.integers(0, 2**16))
def test_random_terms_bit_identical_along_a_loop(ctrl, flt, gs, frac, aw, prior, eta1, jitter,
                                                 init, seed):
    """Random values of the four terms (filters, schedule, anti-windup, prior), 150 steps of a
    closed loop (the plant driven by the Python command), nominal or jittered periods: the C
    double build equals the Python core bit for bit at every step (the logged norms of W
    aside: numpy's pairwise sum)."""
    from sim_plant.models.plant import Plant

    over = {"CTRL_TYPE": ctrl, "FLT_Z_S": flt[0], "FLT_TH_S": flt[1], "FLT_W_S": flt[2],
            "FLT_Q_S": flt[3], "GS_ZE_M": gs, "GS_K_FRAC": frac, "ROB_AW": aw,
            "ADAP_W1_PRIOR": prior, "ADAP_ETA1": eta1}
    cfg = core.make_config(Params(over))
    c_step = ccore.make_c_step(cfg)
    plant = Plant(cfg.vehicle)
    ps = plant.initial(*init)
    rng = np.random.default_rng(seed)
    sp = sc = core.initial_state(cfg)
    t = 0.0
    for k in range(150):
        dt = float(cfg.h * rng.uniform(0.5, 2.0)) if jitter else None
        m = core.Measurement(t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q)
        sp, op = core.step(cfg, sp, m, dt)
        sc, oc = c_step(cfg, sc, m, dt)
        assert oc.status == op.status, k
        assert oc.delta_c == op.delta_c, (k, oc.delta_c, op.delta_c)
        assert np.array_equal(flat_state(sc), flat_state(sp)), k
        assert sc.flt == sp.flt and sc.hist == sp.hist, k
        if op.diag is not None:
            assert flat_diag(oc.diag)[:-3] == flat_diag(op.diag)[:-3], k
        h = cfg.h if dt is None else dt
        ps = plant.advance(t, ps, op.delta_c, h)
        t += h
