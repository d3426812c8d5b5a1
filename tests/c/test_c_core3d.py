"""The C 3-D core (firmware_c/src/auv_path3d.c, auv_core3d.c; issue 24) against the Python one
(autopilot/path3d.py, core3d.py), double build, bit for bit:

* the horizontal curve (HorizontalPath.derivs, locate) at ~2000 arc lengths over a lawnmower
  and a helix, before the start and beyond the end included; the depth profile likewise;
  auv_hpath_init refusing malformed segment lists; unwrap and along_track;
* the 3-D closed loop (sim_plant.closed_loop3.run3) flown with the C core in both planes
  (``step_fn=make_c_step``): every log row identical to the Python core's, without and with
  bottom following (SB_ENABLE, the rough 2-D seabed, the ArduSub range sensors with outliers);
* ``make_c_step3`` (auv_step3 / _dt / _rng) against ``core3d.step3`` over the measurement and
  range sequence of a recorded closed loop, with heading jumps of 2 pi, NaN fields and measured
  periods mixed in: every state and output field identical.

The float build: the same closed loop flies (finite, nothing rejected) and its curve agrees
with the double one to float precision.
"""

from __future__ import annotations

import ctypes as ct
import math

import numpy as np
import pytest

from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore, core, core3d  # noqa: E402
from autopilot.path3d import DepthProfile, Helix, HorizontalPath, Lawnmower, Segment  # noqa: E402
from sim_plant.closed_loop3 import RunSpec3, run3  # noqa: E402
from sim_plant.models.rangers import ARDUSUB_OUTLIERS  # noqa: E402
from sim_plant.models.seabed2d import make_seabed2d  # noqa: E402

L = ccore.load("double")
E_ARG = -ccore.ERROR_CODES["ARG"]
PATHS = {"lawnmower": Lawnmower(4, 100, 50, 20), "helix": Helix(15, 2, 5)}
SB = {"SB_ENABLE": 1, "SB_ALT_M": 5.0}


def c_derivs(lib: ccore.CLib, chp, s: float) -> tuple[float, ...]:
    d = (lib.real_t * 6)()
    lib.lib.auv_hpath_eval(ct.byref(chp), s, d)
    return tuple(d)


def arc_lengths(length: float) -> list[float]:
    """~2000 arc lengths over [-60, length + 60], the segment starts and ends exactly, and
    the odd ones (-0.0, huge, infinite, NaN)."""
    s = list(np.linspace(-60.0, length + 60.0, 1987).tolist())
    return s + [0.0, -0.0, length, math.nextafter(length, math.inf), 1e9, -1e9, math.inf,
                -math.inf, math.nan]


def same(a: float, b: float) -> bool:
    return a == b or (a != a and b != b)


# ---- paths ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PATHS)
def test_horizontal_curve_bit_equal(name):
    p = PATHS[name]
    hp = p.horizontal()
    chp = L.hpath(hp)
    assert chp.n == len(hp.segments)
    starts = [sg.s0 for sg in hp.segments]
    ss = arc_lengths(p.length) + starts + [sg.s0 + sg.length for sg in hp.segments]
    bad = []
    for s in ss:
        c, py = c_derivs(L, chp, s), hp.derivs(s)
        if not all(same(x, y) for x, y in zip(c, py, strict=True)):
            bad.append((s, c, py))
        if L.lib.auv_hpath_locate(ct.byref(chp), s) != hp.locate(s):
            bad.append((s, "locate", hp.locate(s)))
    assert not bad, bad[:3]


def test_depth_profile_bit_equal():
    for prof in (DepthProfile(20.0, 0.0), PATHS["helix"].vertical(), DepthProfile(7.5, -0.3)):
        cp = L.path(prof)
        d = (ct.c_double * 6)()
        fn = ct.CFUNCTYPE(None, ct.POINTER(L.S["Path"]), ct.c_double, ct.POINTER(ct.c_double))
        derivs = ct.cast(cp.derivs, fn)
        for s in arc_lengths(300.0):
            derivs(ct.byref(cp), s, d)
            assert all(same(x, y) for x, y in zip(tuple(d), prof.derivs(s), strict=True)), s


def test_path_frame_through_c_config():
    """The horizontal curve inside an auv_config (the user pointer kept alive by the config)
    gives path_frame's values."""
    from autopilot.path import path_frame

    hp = PATHS["lawnmower"].horizontal()
    cp = L.path(hp)
    assert isinstance(cp.hpath, L.S["HPath"])
    pp = L.S["PathPoint"]()
    for s in (-5.0, 0.0, 99.9, 131.4, 250.0, 1e4):
        L.lib.auv_path_frame(ct.byref(cp), s, ct.byref(pp))
        ref = path_frame(hp, s)
        assert (pp.x_d, pp.z_d, pp.v_d, pp.kappa, pp.norm_dp) == tuple(ref), s


def _segs(hp: HorizontalPath):
    arr = (L.S["Segment"] * ccore.MAX_SEGMENTS)()
    for i, sg in enumerate(hp.segments):
        for f in ccore._SEG_REALS:
            setattr(arr[i], f, getattr(sg, f))
        arr[i].kind, arr[i].label = sg.kind, sg.label
    return arr


def test_hpath_init_refuses_bad_input():
    hp = PATHS["lawnmower"].horizontal()
    n = len(hp.segments)
    init = L.lib.auv_hpath_init
    chp = L.S["HPath"]()
    assert init(ct.byref(chp), _segs(hp), n) == 0
    assert chp.n == n
    for bad_n in (0, -1, ccore.MAX_SEGMENTS + 1):
        assert init(ct.byref(chp), _segs(hp), bad_n) == E_ARG
    assert init(None, _segs(hp), n) == E_ARG
    assert init(ct.byref(chp), None, n) == E_ARG
    cases = [("length", 0.0), ("length", -1.0), ("x0", math.nan), ("chi0", math.inf),
             ("s0", 1e9), ("kind", 2), ("radius", 0.0), ("turn", 0.0), ("cy", -math.inf)]
    for field, v in cases:
        arr = _segs(hp)
        i = 1 if field in ("radius", "turn") else 2  # segment 1 is an arc
        setattr(arr[i], field, v)
        before = bytes(chp)
        assert init(ct.byref(chp), arr, n) == E_ARG, (field, v)
        assert bytes(chp) == before  # unchanged on error
    # the binding: too many segments, starts not the segments' s0
    seg = Segment(0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    many = tuple(seg._replace(s0=float(i)) for i in range(ccore.MAX_SEGMENTS + 1))
    with pytest.raises(ValueError, match="refused the horizontal path"):
        L.hpath(HorizontalPath(many, tuple(sg.s0 for sg in many)))
    with pytest.raises(ValueError, match="starts"):
        L.hpath(HorizontalPath(hp.segments, (0.0,) * n))
    L.hpath(HorizontalPath(many[:-1], tuple(sg.s0 for sg in many[:-1])))  # the limit itself


def test_unwrap_and_along_track():
    hp = PATHS["lawnmower"].horizontal()
    chp = L.hpath(hp)
    rng = np.random.default_rng(3)
    for _ in range(500):
        prev = float(rng.uniform(-40.0, 40.0))
        psi = float(rng.uniform(-4.0, 4.0))
        assert L.lib.auv_unwrap(prev, psi) == core3d.unwrap(prev, psi)
        s, x, y = (float(v) for v in rng.uniform(-50.0, 600.0, 3))
        assert L.lib.auv_along_track(ct.byref(chp), s, x, y) == core3d.along_track(hp, s, x, y)
    assert L.lib.auv_unwrap(math.nan, 1.25) == 1.25


# ---- the 3-D closed loop, both planes in C ----------------------------------------------
def spec3(step_fn=None, sb: bool = False) -> RunSpec3:
    kw = dict(params=SB, seabed=make_seabed2d("rough2d", seed=1),
              rangers=ARDUSUB_OUTLIERS) if sb else {}
    return RunSpec3(Lawnmower(2, 40.0, 25.0, 10.0), duration_s=60.0, step_fn=step_fn, **kw)


def assert_same_rows(a, b):
    assert a.shape == b.shape
    eq = (a == b) | (np.isnan(a) & np.isnan(b))
    if not eq.all():
        k, j = np.argwhere(~eq)[0]
        pytest.fail(f"first difference at row {k}, column {j}: {a[k, j]!r} vs {b[k, j]!r}")
    # bit for bit, -0.0 and NaN payloads included
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("sb", [False, True], ids=["depth", "bottom_following"])
def test_closed_loop3_byte_equal(sb):
    py = run3(spec3(sb=sb))
    c = run3(spec3(ccore.make_c_step, sb=sb))
    assert_same_rows(py.data, c.data)
    assert py.summary == c.summary or repr(py.summary) == repr(c.summary)
    if sb:  # bottom following really ran: readings accepted, the outliers gated
        assert py.summary["readings_accepted"] > 1000
        assert py.summary["outliers_rejected"]["GATE"] > 0


def test_closed_loop3_float_build_flies():
    c = run3(spec3(lambda cfg: ccore.make_c_step(cfg, "float")))
    py = run3(spec3())
    assert np.isfinite(c.data[:, c.columns.index("delta_c")]).all()
    assert c.summary["rejected_inputs"] == 0
    j = c.columns.index("y")
    assert np.max(np.abs(c.data[:, j] - py.data[:, j])) < 0.5  # m, the track flown


def test_float_curve_close_to_double():
    Lf = ccore.load("float")
    for p in PATHS.values():
        hp = p.horizontal()
        chd, chf = L.hpath(hp), Lf.hpath(hp)
        for s in np.linspace(-10.0, p.length + 10.0, 200).tolist():
            d, f = c_derivs(L, chd, s), c_derivs(Lf, chf, s)
            assert np.allclose(f, d, rtol=2e-5, atol=2e-4 * max(1.0, abs(s))), s


# ---- make_c_step3 against core3d.step3 ---------------------------------------------------
def recorded(sb: bool):
    """(Measurement3, RangeInput | None) of each step of a 20 s closed loop, rebuilt from what
    the Python core's two planes were given."""
    calls: list = []

    def factory(cfg):
        horiz = not cfg.params.sb_enable and isinstance(cfg.path, HorizontalPath)

        def fn(cfg_, st, m, dt=None, rng=None):
            calls.append((horiz, m, rng))
            return core.step(cfg_, st, m, dt, rng)

        return fn

    sc = spec3(factory, sb=sb)
    sc.duration_s = 20.0
    run3(sc)
    seq = []
    for (h1, mh, _), (h2, mv, rng) in zip(calls[::2], calls[1::2], strict=True):
        assert h1 and not h2 and mh.t == mv.t
        seq.append((core3d.Measurement3(mh.t, mh.x, mh.z, mv.z, 0.01, mv.theta, -mh.theta,
                                        mv.u, mh.w, mv.w, -0.002, mv.q, -mh.q), rng))
    return seq


def flat(x, out: list) -> list:
    """Every leaf of nested tuples / arrays, in order, as (type name, value)."""
    if isinstance(x, np.ndarray):
        out.extend(("f", float(v)) for v in x.ravel())
    elif isinstance(x, tuple):
        out.append(("t", len(x)))
        for v in x:
            flat(v, out)
    elif isinstance(x, bool):
        out.append(("b", x))
    elif isinstance(x, int):
        out.append(("i", x))
    elif isinstance(x, float):
        out.append(("f", x))
    else:
        out.append((type(x).__name__, x))
    return out


def assert_same(a, b, what):
    fa, fb = flat(a, []), flat(b, [])
    assert len(fa) == len(fb), what
    for k, (x, y) in enumerate(zip(fa, fb, strict=True)):
        same_v = x[1] == y[1] or (x[0] == "f" and x[1] != x[1] and y[1] != y[1])
        if x[0] != y[0] or not same_v or (x[0] == "f" and math.copysign(1, x[1])
                                          != math.copysign(1, y[1])):
            pytest.fail(f"{what}: leaf {k} differs: {x} vs {y}")


@pytest.mark.parametrize("sb", [False, True], ids=["depth", "bottom_following"])
def test_make_c_step3_equals_step3(sb):
    from autopilot.params import Params
    from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle

    seq = recorded(sb)
    params = Params({**(SB if sb else {}), "CTRL_TYPE": core.controller_id("saturated")})
    v6 = load_vehicle6()
    cfg = core3d.make_config3(params, Lawnmower(2, 40.0, 25.0, 10.0), v6.vertical,
                              yaw_plane_vehicle(v6))
    c_step3 = ccore.make_c_step3(cfg)
    x0, y0 = 0.0, 0.0
    st_py = st_c = core3d.initial_state3(cfg, 0.0, core3d.along_track(cfg.path, 0.0, x0, y0))
    n_status = {0: 0, 1: 0, 2: 0}
    for k, (m, rng) in enumerate(seq):
        dt = None
        if k % 97 == 5:
            m = m._replace(psi=m.psi + 2.0 * math.pi * (1 if k % 2 else -3))  # heading wraps
        if k % 251 == 17:
            m = m._replace(psi=math.nan)  # no heading: the horizontal plane rejects
        if k % 313 == 40:
            m = m._replace(z=math.nan)  # the vertical plane rejects, the horizontal flies
        if k % 401 == 99:
            m = m._replace(x=math.inf)  # both reject; xi held
        if k % 7 == 3:
            dt = 0.005 * (1.0 + 0.01 * (k % 5))
        st_py, o_py = core3d.step3(cfg, st_py, m, dt, rng)
        st_c, o_c = c_step3(cfg, st_c, m, dt, rng)
        assert_same(o_c, o_py, f"step {k} output")
        assert_same(st_c, st_py, f"step {k} state")
        n_status[o_py.status] += 1
    assert n_status[0] > 3000 and n_status[1] > 5  # both paths exercised
    with pytest.raises(ValueError, match="refused the step"):
        c_step3(cfg, st_c, seq[0][0], -1.0)
    with pytest.raises(ValueError, match="another Core3Config"):
        c_step3(core3d.make_config3(params, Helix(15, 2, 5), v6.vertical,
                                    yaw_plane_vehicle(v6)), st_c, seq[0][0])


def test_abi_of_the_3d_structs():
    for real in ("double", "float"):
        lib = ccore.load(real)
        lay = lib.layout
        for key in ("Segment", "HPath", "Meas3", "State3", "Output3"):
            assert ccore.C_STRUCT_NAMES[key] in lay
        assert not ccore.abi_mismatches(
            {k: lib.S[k] for k in ("Segment", "HPath", "Meas3", "State3", "Output3")}, lay)
