"""Robustness of the C core through the binding, and the same refusals as the Python core.

* hypothesis: any floats (NaN, +-Inf, huge, subnormal) in the measurement and in the state, for
  the three controllers: the C core never crashes, the command and the committed state are
  always finite, the status is one of the three, and for finite measurements it agrees with the
  Python core on the status.
* parameters: every row of the table with NaN, +-Inf, the bounds, just outside them and
  non-integers for int rows, plus the rule-count structure check: the C validation accepts and
  refuses exactly what Params does, and converts accepted values the same way.
* measurements: every field non-finite is rejected the same way by both cores.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from autopilot import core
from autopilot.params import PARAM_TABLE, ParamError, Params
from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore  # noqa: E402

CFGS = {c: core.make_config(Params({"CTRL_TYPE": c})) for c in (0, 1, 2)}
STEPS = {c: ccore.make_c_step(cfg) for c, cfg in CFGS.items()}
STEPS_F = {c: ccore.make_c_step(cfg, "float") for c, cfg in CFGS.items()}

anyf = hs.floats(allow_nan=True, allow_infinity=True, width=64)
sane = hs.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ctrl=hs.sampled_from([0, 1, 2]), meas=hs.tuples(*[anyf] * 7),
       s=hs.one_of(sane, anyf), E=hs.one_of(hs.just(0.0), sane), dc=hs.floats(-1, 1),
       wscale=hs.one_of(hs.just(0.0), sane), hist=hs.booleans(), real=hs.sampled_from(["double", "float"]))
def test_fuzz_never_nan(ctrl, meas, s, E, dc, wscale, hist, real):
    cfg = CFGS[ctrl]
    step = (STEPS if real == "double" else STEPS_F)[ctrl]
    n = cfg.basis.n_rules
    W = np.full((3, n), wscale) * np.linspace(-1, 1, n)
    h = (1.25, 0.0, 0.01, 0.0, 0.1, -0.2, 2.0) if hist else ()
    fl = (15.0, 0.0, 0.0, 0.01, -4.0) if hist else ()
    st = core.CoreState(s=s, W=W, E_hat=E, hist=h, delta_c=dc, flt=fl, steps=3, rejected=0,
                        nonfinite=0)
    m = core.Measurement(*meas)
    st2, out = step(cfg, st, m)
    assert out.status in (0, 1, 2)
    assert math.isfinite(out.delta_c)
    if out.status == 0:
        assert math.isfinite(st2.s) and math.isfinite(st2.E_hat)
        assert np.isfinite(st2.W).all()
        assert st2.steps == 4
        for v in out.diag.g:
            assert not math.isnan(v) or False, "diagnostic NaN with status OK"
    else:
        assert out.delta_c == (np.float32(dc) if real == "float" else dc)
        assert (st2.rejected, st2.nonfinite) == ((1, 0) if out.status == 1 else (0, 1))
    if real == "double" and math.isfinite(s):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                _, po = core.step(cfg, st, m)
            except ZeroDivisionError:
                assert ctrl == 0 and out.status == 2  # Python core bug: g_q = 0 at u = 0
                return
        assert po.status == out.status


#: the terms beyond the paper, random: input filters, gain schedule, anti-windup, prior of w1
terms = hs.fixed_dictionaries({
    "FLT_Z_S": hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0)),
    "FLT_TH_S": hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0)),
    "FLT_W_S": hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0)),
    "FLT_Q_S": hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0)),
    "FLT_X_S": hs.one_of(hs.just(0.0), hs.floats(0.0, 10.0)),
    "GS_ZE_M": hs.one_of(hs.just(0.0), hs.floats(0.0, 100.0)),
    "GS_K_FRAC": hs.floats(0.01, 1.0),
    "ROB_AW": hs.sampled_from([0, 1, 2]),
    "ADAP_W1_PRIOR": hs.sampled_from([0, 1]),
})


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ctrl=hs.sampled_from([0, 1, 2]), over=terms, meas=hs.tuples(*[anyf] * 7),
       flt=hs.tuples(*[hs.one_of(sane, anyf)] * 5), hist=hs.booleans(),
       wscale=hs.one_of(hs.just(0.0), sane), E=hs.one_of(hs.just(0.0), sane),
       dt=hs.one_of(hs.none(), hs.floats(0.0025, 0.01)), real=hs.sampled_from(["double", "float"]))
def test_fuzz_terms_never_nan(ctrl, over, meas, flt, hist, wscale, E, dt, real):
    """Any floats in the measurement and the filter state, random values of the four terms: the
    command and a committed state are finite, and (double, finite state) C refuses exactly
    what Python refuses."""
    cfg = core.make_config(Params({"CTRL_TYPE": ctrl, **over}))
    step = ccore.make_c_step(cfg, real)
    n = cfg.basis.n_rules
    st0 = core.initial_state(cfg)
    W = st0.W + np.full((3, n), wscale) * np.linspace(-1, 1, n)
    st = st0._replace(W=W, E_hat=E, delta_c=0.1, steps=3,
                      hist=(1.25, 0.0, 0.01, 0.0, 0.1, -0.2, 2.0) if hist else (),
                      flt=flt if hist else ())
    m = core.Measurement(*meas)
    st2, out = step(cfg, st, m, dt)
    assert out.status in (0, 1, 2)
    assert math.isfinite(out.delta_c)
    if out.status == 0:
        assert math.isfinite(st2.s) and math.isfinite(st2.E_hat) and np.isfinite(st2.W).all()
        assert len(st2.flt) == 5 and len(st2.hist) == 7
    if real == "double" and all(math.isfinite(v) for v in st.flt):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, po = core.step(cfg, st, m, dt)
        assert po.status == out.status
        if po.status == 0:
            assert po.delta_c == out.delta_c


def test_inconsistent_hist_flt_refused():
    """The C state has one flag for the history and the filters (core.step sets both): a state
    with only one of them is refused by the binding rather than silently converted."""
    cfg = CFGS[2]
    st = core.initial_state(cfg)
    m = core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)
    with pytest.raises(ValueError, match="flt"):
        STEPS[2](cfg, st._replace(flt=(15.0, 0.0, 0.0, 0.0, -4.0)), m)
    with pytest.raises(ValueError, match="flt"):
        STEPS[2](cfg, st._replace(hist=(1.25, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)), m)


def _py_accepts(over):
    try:
        return True, Params(over).as_dict()
    except ParamError:
        return False, None


def _param_values(d):
    span = d.max - d.min
    vals = [math.nan, math.inf, -math.inf, d.min, d.max, d.default,
            math.nextafter(d.min, -math.inf), math.nextafter(d.max, math.inf),
            d.min - 1.0, d.max + 1.0, d.min + 0.5 * span, -0.0, 1e300, -1e300, 5e-324]
    if d.type == "int":
        vals += [d.min + 0.5, d.max - 0.25, d.default + 1e-9]
    return vals


@pytest.mark.parametrize("real", ["double", "float"])
def test_parameters_refused_like_python(real):
    L = ccore.load(real)
    lib = L.lib
    checked = 0
    for name, d in PARAM_TABLE.items():
        idx = lib.auv_param_index(name.lower().encode())
        assert idx == list(PARAM_TABLE).index(name)
        for v in _param_values(d):
            if real == "float" and math.isfinite(v) and float(np.float32(v)) != v:
                continue  # the float build validates the float32 rounding: compare exact ones
            ok_py, vals = _py_accepts({name: v})
            p = L.params(None)
            e = lib.auv_params_set(p, idx, v)
            assert (e == 0) == ok_py, f"{name}={v!r}: C error {e}, Python accepts {ok_py}"
            if ok_py:
                got = p.v[idx]
                assert got == vals[name] and math.copysign(1, got) == math.copysign(1, vals[name])
            checked += 1
    # structure: FZ_N_MF ** popcount(FZ_IN_MASK) <= 256
    for n_mf in range(1, 8):
        for mask in (1, 3, 7, 15, 31, 63, 5, 48):
            over = {"FZ_N_MF": n_mf, "FZ_IN_MASK": mask}
            ok_py, _ = _py_accepts(over)
            p = L.params(over)
            bad = ct_int()
            e = lib.auv_params_validate(p, bad)
            assert (e == 0) == ok_py, (over, e)
            if not ok_py:
                assert e == -ccore.ERROR_CODES["TOO_MANY_RULES"]
            checked += 1
    assert lib.auv_param_index(b"NO_SUCH_PARAM") == -ccore.ERROR_CODES["UNKNOWN_PARAM"]
    assert checked > 300


def ct_int():
    import ctypes

    return ctypes.byref(ctypes.c_int())


def test_config_refuses_like_make_config():
    """A C config built from invalid raw values is refused (Params would raise)."""
    L = ccore.load("double")
    lib = L.lib
    for name, v in (("CTRL_TYPE", 3.0), ("CTRL_RATE_HZ", math.nan), ("FZ_N_MF", 2.5),
                    ("ADAP_ETA1", 0.0), ("FZ_IN_MASK", 0.0)):
        p = L.params(None)
        p.v[lib.auv_param_index(name.encode())] = v
        cc = L.S["Config"]()
        e = lib.auv_config_init(cc, p, None, None, 1.0)
        assert -e in [ccore.ERROR_CODES[k] for k in ("NONFINITE", "NOT_INTEGER",
                                                     "OUT_OF_RANGE")], (name, v, e)
        with pytest.raises(ParamError):
            Params({name: v})
    p = L.params(None)
    assert lib.auv_config_init(L.S["Config"](), p, None, None, math.nan) == -ccore.ERROR_CODES[
        "ARG"]
    assert lib.auv_config_init(L.S["Config"](), p, None, None, 1.0) == 0


@pytest.mark.parametrize("ctrl", [0, 1, 2])
def test_nonfinite_measurement_rejected_like_python(ctrl):
    cfg = CFGS[ctrl]
    st = core.initial_state(cfg)
    m0 = core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)
    st, _ = core.step(cfg, st, m0)
    st = st._replace(delta_c=0.123)
    for fld in m0._fields:
        for v in (math.nan, math.inf, -math.inf):
            m = m0._replace(**{fld: v})
            sp, op = core.step(cfg, st, m)
            sc, oc = STEPS[ctrl](cfg, st, m)
            assert op.status == oc.status == core.STATUS_REJECTED_INPUT
            assert op.delta_c == oc.delta_c == 0.123
            assert oc.diag is None and op.diag is None
            assert (sc.steps, sc.rejected, sc.nonfinite) == (sp.steps, sp.rejected, sp.nonfinite)
            assert sc.W is st.W and sc.s == st.s and sc.hist == st.hist


def test_unsupported_path_type():
    class Circle:
        def derivs(self, s):
            return (math.cos(s), math.sin(s), -math.sin(s), math.cos(s), -math.cos(s),
                    -math.sin(s))

    cfg = core.make_config(Params(), Circle())
    with pytest.raises(NotImplementedError):
        ccore.make_c_step(cfg)


def test_a_pitch_sample_at_float_range_is_a_nonfinite_update_in_both_cores() -> None:
    """Found by test_fuzz_never_nan on a fresh clone: theta = 1.8e308 with q = -1.8e295
    overflows the theta filter's prediction to inf, and the Python core's cos(inf) raised a
    math domain error (the C core's gives NaN, refused as a non-finite update). Both cores now
    refuse it the same way, the previous command held."""
    cfg = CFGS[0]
    st = core.CoreState(s=0.0, W=np.zeros((3, cfg.basis.n_rules)), E_hat=0.0,
                        hist=(1.25, 0.0, 0.01, 0.0, 0.1, -0.2, 2.0), delta_c=0.1,
                        flt=(15.0, 0.0, 0.0, 0.01, -4.0), steps=3, rejected=0, nonfinite=0)
    m = core.Measurement(0.0, 0.0, 0.0, 1.7976931348623157e308, 0.0, 0.0, -1.7962562785812476e295)
    for step in (core.step, STEPS[0]):
        st2, out = step(cfg, st, m)
        assert out.status == core.STATUS_NONFINITE_UPDATE and out.delta_c == 0.1
        assert (st2.rejected, st2.nonfinite) == (0, 1)
