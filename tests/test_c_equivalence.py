"""Step-by-step equivalence of the C core (double build, through autopilot.ccore) with the
committed vectors generated from the Python core by tools/gen_vectors.py.

Every output (status, command, new state incl. W and the history, every diagnostic) must satisfy
|c - py| <= 1e-15 + 1e-12 |py|. The tolerance is not zero only because numpy's ``W @ xi`` (BLAS)
sums in another order than the C loop; everything else is bit-identical (same libm calls, same
order of operations, CPython's own hypot algorithm).
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from c_vectors import VEC_DIR, flat_diag, flat_state, read_steps, worst

from autopilot import core
from autopilot.fuzzy import FuzzyBasis
from autopilot.params import Params
from autopilot.vehicle import load_vehicle

if shutil.which("make") is None or (shutil.which("cc") is None and shutil.which("gcc") is None):
    pytest.skip("no C compiler / make: the C core cannot be built", allow_module_level=True)

from autopilot import ccore  # noqa: E402

ATOL, RTOL = 1e-15, 1e-12
CASES = read_steps()
STATS: dict[str, float] = {"max_rel": 0.0, "bit_identical_fields": 0, "fields": 0}


@pytest.fixture(scope="module")
def lib():
    try:
        return ccore.load("double")
    except RuntimeError as exc:  # pragma: no cover - build environment broken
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
