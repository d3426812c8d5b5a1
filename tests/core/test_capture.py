"""Issue 27 item 1: the braking-curve reference (13') (autopilot.guidance.brake_reference).

What it must show, checked on the vehicle and on the function:

* the reference itself: C1 at the joint of its linear part and its sqrt braking curve, the LOS
  angle (13) to first order near the path, capped at v_max, and v_v_dot its exact time
  derivative (against a finite difference along a moving z_e, U); finite for absurd inputs
  (z_e 1e6 and 1e300, U 0, subnormal U), NaN in -> NaN out, never an exception;
* off (GUID_BRK_A = 0, the paper preset) it is (13) operation for operation: guidance() and a
  closed-loop log are bit-identical to the LOS law's;
* the C core equals Python bit for bit: the reference on a grid of inputs (ctypes on the
  library's auv_guidance_brake) and a closed loop with it on (every log column);
* the capture (GUID_BRK_A > 0 on the fuzzy laws, with the w0 prior ADAP_W0_PRIOR = 1): its
  weight starts at 1, runs down to 0 over GUID_CAP_BLEND_S once the vehicle is in the band and is
  re-armed beyond GUID_CAP_REARM_M; in C as in Python (every log column of a closed loop through
  the capture, its blend and a re-arm);
* on the vehicle (Case II states 1-4, the plant's fin and the 60 deg/s servo), with CAPTURE:
  **every state settles within 1.10 of its minimum-time bound** (docs/min_time/bound.json, the
  plant's fin: the bound's own fin model; issue 27's goal), through the servo within
  SERVO_MAX, each earlier than the LOS law; and Case I through the servo with band-limited
  noise keeps issue 11's fin metrics (< 0.5 reversals/s, < 5 deg/s of fin travel) after the
  approach.
"""

from __future__ import annotations

import ctypes as ct
import math

import numpy as np
import pytest

from autopilot import guidance as gmod
from autopilot.guidance import brake_reference, guidance
from autopilot.params import Params, preset_values
from autopilot.path import SinusoidPath
from autopilot.record import LOG_COLUMNS, fin_metrics
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.sensors import SensorModel
from sim_plant.processes.servo_node import ServoConfig
from sim_plant.studies.min_time import load_bounds
from sim_plant.studies.paper import CASE_II_STATES
from tests.support.cbuild import require_c_core

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
CASE_I = (-4.0, 15.0, 0.0)
#: the capture as measured (docs/fin-command.md): the reference (13') on, the w0 prior, the other
#: rows at their defaults (GUID_BRK_VMAX 50, GUID_BRK_K_S 1.09, GUID_CAP_* ...)
CAPTURE = {"GUID_BRK_A": 0.046, "ADAP_W0_PRIOR": 1}
GOAL = 1.10
#: what it gives through the 60 deg/s servo (settle / bound of the plant-lag fin: 1.044 1.085
#: 1.121 1.091), rounded up
SERVO_MAX = {1: 1.06, 2: 1.10, 3: 1.14, 4: 1.11}
#: the LOS law's settle times [s] (docs/fin-command.md, "Measured"): (plant lag, servo)
TODAY = {1: (16.93, 17.43), 2: (15.44, 15.70), 3: (14.36, 14.61), 4: (11.92, 13.11)}
DURATION_S = 30.0
A, VMAX, K = CAPTURE["GUID_BRK_A"], Params().guid_brk_vmax, Params().guid_brk_k_s


def _field(capture: bool) -> dict:
    p = preset_values("field")
    p.update(CAPTURE if capture else {"GUID_BRK_A": 0.0})
    return p


# --- the reference ---------------------------------------------------------------------------

def test_reference_is_c1_at_the_joint_and_the_los_angle_near_the_path() -> None:
    U = 1.25
    zj = A * K * K  # the joint [m]
    r_lo = U * math.sin(brake_reference(-zj * (1 - 1e-9), 0, U, 0, A, VMAX, K)[0])
    r_hi = U * math.sin(brake_reference(-zj * (1 + 1e-9), 0, U, 0, A, VMAX, K)[0])
    assert r_lo == pytest.approx(-A * K, rel=1e-6) and r_hi == pytest.approx(-A * K, rel=1e-6)
    # the slope dr/dz_e is 1/k on both sides: v_v_dot for z_e_dot = 1 m/s is 1/(k U cos v_v)
    for z in (zj * (1 - 1e-7), zj * (1 + 1e-7)):
        vv, vvd = brake_reference(z, 1.0, U, 0.0, A, VMAX, K)
        assert vvd * U * math.cos(vv) == pytest.approx(1.0 / K, rel=1e-5)
    # near the path: the LOS angle (13) with k = GUID_BRK_K_S to first order (third-order gap)
    for z in (1e-4, 1e-3, 1e-2):
        vv = brake_reference(z, 0.0, U, 0.0, A, VMAX, K)[0]
        assert abs(vv - math.atan2(z, K * U)) < (z / (K * U)) ** 3
    # far from it: the cap, in both directions, with the sign of z_e
    for z in (50.0, 1e6, 1e300, math.inf):
        for sg in (1.0, -1.0):
            vv, vvd = brake_reference(sg * z, 1.0, U, 0.0, A, VMAX, K)
            assert vv == pytest.approx(sg * math.radians(VMAX), rel=1e-12) and vvd == 0.0
    # monotone and odd in z_e
    zs = np.linspace(-5.0, 5.0, 2001)
    vv = np.array([brake_reference(float(z), 0.0, U, 0.0, A, VMAX, K)[0] for z in zs])
    assert (np.diff(vv) >= 0).all() and np.allclose(vv, -vv[::-1], rtol=0, atol=1e-15)


@pytest.mark.parametrize("z0", [-2.5, -0.3, -0.05, 0.02, 0.6, 3.0])
def test_v_v_dot_is_the_exact_time_derivative(z0: float) -> None:
    """Along z_e(t) = z0 + c t, U(t) = U0 + b t: the central difference of v_v against v_v_dot
    (away from the cap's corner, where the derivative jumps)."""
    c, b, U0, dt = -0.2, 0.05, 1.2, 1e-6
    for t in np.linspace(0.0, 2.0, 21):
        z, U = z0 + c * t, U0 + b * t
        _, vvd = brake_reference(z, c, U, b, A, VMAX, K)
        vp = brake_reference(z + c * dt, c, U + b * dt, b, A, VMAX, K)[0]
        vm = brake_reference(z - c * dt, c, U - b * dt, b, A, VMAX, K)[0]
        r = U * math.sin(brake_reference(z, c, U, b, A, VMAX, K)[0])
        if abs(abs(r) - U * math.sin(math.radians(VMAX))) < 1e-3:
            continue  # at the cap's corner
        assert vvd == pytest.approx((vp - vm) / (2 * dt), rel=1e-5, abs=1e-9), (z, U)


@pytest.mark.parametrize("z_e,z_e_dot,U,U_dot", [
    (1e6, 0.0, 1.25, 0.0), (-1e6, 3.0, 1.25, 0.5), (1e300, 1e300, 1e300, 1e300),
    (-1e300, -1e300, 1e-300, -1e300), (0.5, 1.0, 0.0, 0.0), (-0.5, 1.0, 0.0, 1.0),
    (0.0, 0.0, 0.0, 0.0), (1e-320, 1e-320, 5e-324, 0.0), (-3.0, 1.0, -1.0, 0.0),
])
def test_finite_for_absurd_inputs(z_e, z_e_dot, U, U_dot) -> None:
    vv, vvd = brake_reference(z_e, z_e_dot, U, U_dot, A, VMAX, K)
    assert math.isfinite(vv) and math.isfinite(vvd)
    assert abs(vv) <= math.radians(VMAX) * (1 + 1e-12)


def test_nan_in_nan_out_never_an_exception() -> None:
    for args in ((math.nan, 0.0, 1.25, 0.0), (0.5, math.nan, 1.25, 0.0),
                 (0.5, 0.0, math.nan, 0.0), (math.nan, math.nan, math.nan, math.nan)):
        vv, vvd = brake_reference(*args, A, VMAX, K)
        assert math.isnan(vv) or math.isnan(vvd)
    # through guidance(): a NaN state gives NaN terms, no exception
    g = guidance(SinusoidPath(), 0.0, math.nan, 20.0, 0.0, 1.25, 0.0, 0.0, 0.0, 0.0,
                 1.5, 4.0, 13.5, 0.05, A, VMAX, K)
    assert math.isnan(g.v_v)


def test_off_is_the_los_law_operation_for_operation() -> None:
    """brk_a = 0: guidance() is (13) bit for bit, whatever the other two rows say; the paper
    preset has it off, and a closed-loop log of the paper preset does not see the rows."""
    rng = np.random.default_rng(27)
    for _ in range(200):
        x, z, th = rng.uniform(-50, 50), rng.uniform(10, 30), rng.uniform(-0.5, 0.5)
        u, w, q = rng.uniform(0.5, 2), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        args = (SinusoidPath(), rng.uniform(-10, 60), x, z, th, u, w, q, rng.uniform(-1, 1),
                rng.uniform(-1, 1), 1.5, 4.0, 13.5, 0.05)
        assert guidance(*args) == guidance(*args, 0.0, 5.0, 1.0)
    assert Params(preset_values("paper")).guid_brk_a == 0.0
    paper = preset_values("paper")
    a = run(RunSpec(initial=CASE_I, duration_s=3.0, params=paper)).data
    b = run(RunSpec(initial=CASE_I, duration_s=3.0,
                    params={**paper, "GUID_BRK_VMAX": 5.0, "GUID_BRK_K_S": 1.0})).data
    assert a.tobytes() == b.tobytes()


# --- C == Python ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def clib():
    require_c_core()
    from autopilot import ccore

    lib = ccore.load("double").lib
    f = lib.auv_guidance_brake
    d = ct.c_double
    f.argtypes = [d] * 7 + [ct.POINTER(d), ct.POINTER(d)]
    f.restype = None
    return f


def test_c_reference_equals_python_bit_for_bit(clib) -> None:
    rng = np.random.default_rng(2027)
    vals = [0.0, -0.0, 1e-320, 1e-3, 0.0196, 0.049, 0.05, 0.3, 2.5, 1e6, 1e300, math.inf]
    cases = [(s * z, rng.uniform(-2, 2), U, rng.uniform(-1, 1), a, vm, k)
             for z in vals for s in (1, -1) for U in (0.0, 1e-12, 0.05, 1.25, 3.0)
             for a, vm, k in ((A, VMAX, K), (0.5, 30.0, 13.5), (1e-4, 1.0, 0.01))]
    cases += [tuple(rng.uniform([-5, -2, 0, -1, 1e-4, 1, 0.1], [5, 2, 3, 1, 2, 80, 30]))
              for _ in range(2000)]
    vv, vvd = ct.c_double(), ct.c_double()
    for cs in cases:
        clib(*cs, ct.byref(vv), ct.byref(vvd))
        py = brake_reference(*cs)
        got = (vv.value, vvd.value)
        assert all((math.isnan(x) and math.isnan(y)) or x.hex() == y.hex()
                   for x, y in zip(got, py, strict=True)), (cs, got, py)


def _recording(caps: list):
    """A step_fn factory: the Python core, recording the capture's weight of each step."""
    from autopilot import core

    def make(cfg):
        def step(cfg_, st, m, dt=None, rng=None):
            st2, out = core.step(cfg_, st, m, dt, rng)
            caps.append(st2.cap)
            return st2, out
        return step
    return make


@pytest.mark.parametrize("state", [CASE_II_STATES[1], CASE_II_STATES[3]], ids=["state2", "state4"])
def test_c_closed_loop_with_the_capture_equals_python(state) -> None:
    """Through the capture, its blend and a re-arm (GUID_CAP_REARM_M 0.5 m: state 2 and 4
    start beyond it), every log column is the same in C and Python."""
    require_c_core()
    from autopilot import ccore

    caps: list = []
    spec = dict(initial=state, duration_s=20.0,
                params={**_field(True), "GUID_CAP_REARM_M": 0.5, "GUID_CAP_BLEND_S": 2.0})
    py = run(RunSpec(**spec, step_fn=_recording(caps))).data
    c = run(RunSpec(**spec, step_fn=ccore.make_c_step)).data
    assert py.shape == c.shape
    assert np.array_equal(py, c, equal_nan=True)
    # the weight went 1 -> (blend) -> 0 in that run
    caps = np.array(caps)
    assert caps[0] == 1.0 and caps[-1] == 0.0 and ((caps > 0.0) & (caps < 1.0)).any()
    # it does brake: v_v is not the LOS angle of the same z_e while capturing
    los = np.arctan2(py[:, C["z_e"]], 13.5 * np.hypot(py[:, C["u"]], py[:, C["w_meas"]]))
    assert np.nanmax(np.abs(py[:, C["v_v"]] - los)) > math.radians(1.0)


def test_the_capture_runs_down_in_the_band_and_rearms() -> None:
    """The weight (core.CoreState.cap) is 1 until the vehicle is inside the band, then falls
    by h / GUID_CAP_BLEND_S per step while inside, reaches 0, and a push beyond
    GUID_CAP_REARM_M (a step of the path, here a 3 m jump of the measured depth) sets it to 1."""
    from autopilot import core

    p = Params({**_field(True)})
    cfg = core.make_config(p)
    st = core.initial_state(cfg)
    assert st.cap == 1.0
    assert core.initial_state(core.make_config(Params(_field(False)))).cap == 0.0
    assert core.initial_state(core.make_config(Params({**_field(True), "CTRL_TYPE": 0}))).cap == 0.0
    caps = []
    res = run(RunSpec(initial=CASE_II_STATES[3], duration_s=25.0, params=_field(True),
                      step_fn=_recording(caps)))
    caps = np.array(caps)
    d = res.data
    inside = (np.abs(d[:, C["z_e"]]) < p.guid_cap_bnd_m) & (
        np.abs(d[:, C["v_e"]]) < math.radians(p.guid_cap_bnd_deg))
    first = int(np.argmax(inside))
    assert inside.any() and (caps[:first] == 1.0).all()
    steps = int(round(p.guid_cap_blend_s / cfg.h))
    assert caps[-1] == 0.0 and int(np.argmax(caps == 0.0)) >= first + steps - 1
    assert (np.diff(caps) <= 1e-12).all()  # only falls (no re-arm in this run)
    # a re-arm: the core's own z_e beyond GUID_CAP_REARM_M
    st = core.initial_state(cfg)._replace(cap=0.0)
    m = core.Measurement(0.0, 0.0, 20.0 + 0.5 + p.guid_cap_rearm_m, 0.0, 1.25, 0.0, 0.0)
    st2, out = core.step(cfg, st, m)
    assert out.status == core.STATUS_OK and st2.cap == 1.0
    st3, _ = core.step(cfg, st._replace(cap=0.0), m._replace(z=20.0))
    assert st3.cap == 0.0  # near the path it stays tracking


# --- on the vehicle ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def settles() -> dict:
    """Settle times [s] of Case II 1-4 with the capture, (plant lag, servo)."""
    return {(i, servo): run(RunSpec(initial=s, duration_s=DURATION_S, params=_field(True),
                                    servo=ServoConfig(rate_limit_dps=60.0) if servo else None)
                            ).summary["settle_time_s"]
            for i, s in enumerate(CASE_II_STATES, 1) for servo in (False, True)}


@pytest.fixture(scope="module")
def bounds() -> dict:
    return {k: v["T_min_s"] for k, v in load_bounds().items()}


@pytest.mark.parametrize("i", [1, 2, 3, 4], ids=[f"state{i}" for i in range(1, 5)])
def test_issue_27_goal_within_10_percent_of_the_bound(settles, bounds, i) -> None:
    """The plant's fin (its 0.1 s lag, the bound's model): within 1.10 of the bound."""
    t = settles[(i, False)]
    assert t is not None
    assert t / bounds[i] <= GOAL, (t, bounds[i])
    assert t < TODAY[i][0], (t, TODAY[i][0])


@pytest.mark.parametrize("i", [1, 2, 3, 4], ids=[f"state{i}" for i in range(1, 5)])
def test_case_ii_through_the_servo_settles_earlier_than_the_los_law(settles, bounds, i) -> None:
    t = settles[(i, True)]
    assert t is not None
    assert t / bounds[i] <= SERVO_MAX[i], (t, bounds[i])
    assert t < TODAY[i][1], (t, TODAY[i][1])


@pytest.mark.parametrize("kind,seed", [("gauss-markov", 1)])
def test_case_i_fin_does_not_chatter_with_the_reference(kind, seed) -> None:
    """The seed with the most fin travel of tools/fin_command_study.py's four (4.82 deg/s)."""
    p = _field(True)
    t0 = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig(),
                     duration_s=DURATION_S)).summary["settle_time_s"]
    assert t0 is not None and t0 < 20.0
    res = run(RunSpec(initial=CASE_I, params=p, servo=ServoConfig(),
                      sensors=SensorModel(noise_scale=1.0, seed=seed, kind=kind)))
    d = res.data
    f = fin_metrics(d[:, C["t"]], d[:, C["delta_c"]], d[:, C["delta"]],
                    d[1, C["t"]] - d[0, C["t"]], t0, 30.0)
    assert f["window_s"] > 35.0
    assert f["cmd_reversals_per_s"] < 0.5, f
    assert f["fin_travel_deg_s"] < 5.0, f
    assert f["peak_fin_rate_deg_s"] < 60.0, f
    late = d[:, C["t"]] >= t0
    assert np.nanmax(np.abs(d[late, C["z_e_true"]])) < 0.2


def test_module_constants_are_the_tables() -> None:
    """CAPTURE is within the table's bounds (Params refuses otherwise) and the default is off."""
    Params(CAPTURE)
    assert Params().guid_brk_a == 0.0
    assert gmod._DEG == math.pi / 180.0


def test_after_the_capture_the_law_is_the_field_law_bit_for_bit() -> None:
    """Weight 0 (captured, tracking): a step with the capture's rows on is the field law's step,
    the same bits in every output, whatever the capture's rows say; so once in the band the
    product flies today's LOS (13) with today's gains (and its noise figures)."""
    from autopilot import core

    on = core.make_config(Params({**_field(True), "GUID_CAP_K2": 30.0, "CTRL_CAP_K3": 1.0,
                                  "GUID_BRK_K_S": 0.3}))
    off = core.make_config(Params(_field(False)))
    rng = np.random.default_rng(1127)
    st0 = core.initial_state(off)
    for _ in range(300):
        m = core.Measurement(0.0, rng.uniform(-20, 60), rng.uniform(18.5, 21.5),
                             rng.uniform(-0.3, 0.3), rng.uniform(1.0, 1.5),
                             rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2))
        W = st0.W + rng.normal(0, 0.5, st0.W.shape)
        st = st0._replace(W=W, E_hat=float(rng.uniform(0, 0.3)))
        a_st, a = core.step(on, st._replace(cap=0.0), m)
        b_st, b = core.step(off, st, m)
        assert a.delta_c.hex() == b.delta_c.hex()
        assert a.diag.g == b.diag.g and a.diag.A == b.diag.A
        assert np.array_equal(a_st.W, b_st.W) and a_st.E_hat == b_st.E_hat
        # near the path it stays tracking; beyond GUID_CAP_REARM_M it re-arms
        assert a_st.cap == (1.0 if abs(a.diag.g.z_e) > on.params.guid_cap_rearm_m else 0.0)


def test_the_compiled_loop_flies_the_capture_as_the_in_process_run() -> None:
    """The compiled closed loop (issue 26; the C core's own state init: the w0 prior and the
    weight from auv_state_init) gives the in-process run's log byte for byte with the capture."""
    require_c_core()
    from tests.support.compiled import run_compiled

    spec = RunSpec(initial=CASE_II_STATES[3], params=_field(True), duration_s=20.0)
    a = run(spec).data
    b = run_compiled()(spec).data
    assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
