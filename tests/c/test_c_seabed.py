"""The C core's bottom following (firmware_c/src/auv_seabed.c, auv_step_rng) against the Python
core (autopilot/seabed.py, core.step with SB_ENABLE=1): closed loops over simulated seabeds
with the simulated range sensors, byte for byte on every log column (double build); step by
step on crafted readings (every rejection reason, non-finite and huge values), state and
diagnostics bit for bit; the binding's copy of the grid in and out; the float build within a
stated tolerance."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from tests.support.cbuild import require_c_core

require_c_core()  # make -C firmware_c shared, once per process (autopilot.ccore only loads)

from autopilot import ccore, core, seabed  # noqa: E402
from autopilot.params import Params  # noqa: E402
from sim_plant.closed_loop import RunSpec, run  # noqa: E402
from sim_plant.models.rangers import ARDUSUB_OUTLIERS, RangeSensorModel  # noqa: E402
from sim_plant.models.seabed import make_seabed  # noqa: E402
from tests.support.bits import bits as _bits  # noqa: E402

REJECT = seabed.REJECT
NO_READING = (math.nan,) * seabed.N_BEAMS
AGE0 = (0.0,) * seabed.N_BEAMS
SB_ON = {"SB_ENABLE": 1}
NO_FILTERS = {"FLT_Z_S": 0.0, "FLT_X_S": 0.0, "FLT_TH_S": 0.0, "FLT_W_S": 0.0, "FLT_Q_S": 0.0}
#: the float build against the double one on the paper seabed: altitude error RMS [m]
FLOAT_ALT_RMS_TOL_M = 0.02


def c_double(cfg):
    return ccore.make_c_step(cfg, "double")


def c_float(cfg):
    return ccore.make_c_step(cfg, "float")


def spec(name: str, rangers: RangeSensorModel, duration: float, step_fn=None,
         initial=(0.0, 20.0, 0.0), params=None) -> RunSpec:
    return RunSpec(duration_s=duration, params=SB_ON if params is None else params,
                   seabed=make_seabed(name), rangers=rangers, supervise=True,
                   step_fn=step_fn, initial=initial)


# ---- closed loops, byte for byte --------------------------------------------------------
CASES = {
    # name: (seabed, range sensors, duration [s])
    "paper_noise": ("paper", RangeSensorModel(noise_sd_m=0.1), 30.0),
    "paper_ardusub": ("paper", ARDUSUB_OUTLIERS, 30.0),
    "paper_lost": ("paper", RangeSensorModel(noise_sd_m=0.05, lost=((10.0, 20.0),)), 30.0),
    "step": ("step", RangeSensorModel(noise_sd_m=0.05), 80.0),
    # CLOSE (the path anchored to the vehicle): started 1.5 m above the flat 25 m seabed, and
    # the 35 deg slope (TRACK, STEEP, CLOSE, TRACK; steeper than the vehicle climbs), both at a 5 m set-point
    "flat_close": ("flat", RangeSensorModel(noise_sd_m=0.05), 30.0),
    "slope35": ("slope35", RangeSensorModel(noise_sd_m=0.1), 60.0),
}
#: a case's initial (x, z, theta) and parameters, when not spec's defaults
CASE_START = {
    "flat_close": ((-4.0, 23.5, 0.0), {**SB_ON, "SB_ALT_M": 5.0}),
    "slope35": ((-4.0, 15.0, 0.0), {**SB_ON, "SB_ALT_M": 5.0}),
}
_runs: dict = {}


def runs(case: str):
    """(Python run, C double run) of a case, flown once per session."""
    if case not in _runs:
        name, rg, dur = CASES[case]
        init, prm = CASE_START.get(case, ((0.0, 20.0, 0.0), None))
        _runs[case] = tuple(run(spec(name, rg, dur, f, initial=init, params=prm))
                            for f in (None, c_double))
    return _runs[case]


def _first_difference(a: np.ndarray, b: np.ndarray, columns) -> str:
    if a.shape != b.shape:
        return f"shapes {a.shape} vs {b.shape}"
    same = (a.view(np.uint64) == b.view(np.uint64))
    r, c = np.argwhere(~same)[0]
    return f"row {r} column {columns[c]}: Python {a[r, c]!r}, C {b[r, c]!r}"


BOTTOM_KEYS = ("collisions", "collision_t_s", "approach_end_s", "altitude_error_rms_m",
               "altitude_error_max_m", "min_altitude_m", "altitude_settle_s", "mode_time_s",
               "outliers_rejected", "readings_accepted", "bottom_events")


@pytest.mark.parametrize("case", list(CASES))
def test_closed_loop_is_byte_identical(case: str) -> None:
    rp, rc = runs(case)
    assert rp.columns == rc.columns
    assert rp.data.shape == rc.data.shape and rp.data.dtype == rc.data.dtype == np.float64
    assert rp.data.tobytes() == rc.data.tobytes(), _first_difference(rp.data, rc.data,
                                                                     rp.columns)
    # the summaries (the final SeabedState's counters among them) agree too
    for k in BOTTOM_KEYS:
        assert rp.summary[k] == rc.summary[k], k


def test_the_cases_fly_what_they_are_for() -> None:
    """Each case exercises its part: readings accepted everywhere, the outliers gated, HOLD
    then CLIMB while the bottom is lost and TRACK again after, the step of the seabed
    re-accepted (its cells restarted from the gated readings, the estimate follows it)."""
    col = {c: i for i, c in enumerate(runs("paper_noise")[0].columns)}
    for case in CASES:
        s = runs(case)[0].summary
        assert s["readings_accepted"] > 300 and s["collisions"] == 0, (case, s)
    s = runs("paper_noise")[0].summary
    assert sum(s["outliers_rejected"].values()) == 0
    assert s["mode_time_s"]["TRACK"] == pytest.approx(30.0)
    s = runs("paper_ardusub")[0].summary
    assert s["outliers_rejected"]["GATE"] >= 10
    s = runs("paper_lost")[0].summary
    assert s["mode_time_s"]["HOLD"] > 1.0 and s["mode_time_s"]["CLIMB"] > 1.0
    assert s["outliers_rejected"]["NO_RETURN"] > 50
    d = runs("paper_lost")[0].data
    assert d[-1, col["bf_mode"]] == seabed.MODE["TRACK"]
    # CLOSE: from the first steps over the flat seabed, after STEEP on the slope; TRACK again
    # after; the path anchored at the vehicle's depth while in CLOSE
    for case, t_close in (("flat_close", 5.0), ("slope35", 5.0)):
        s = runs(case)[0].summary
        assert s["mode_time_s"]["CLOSE"] > t_close, (case, s["mode_time_s"])
        # CLOSE ends (to TRACK, or to STEEP on the slope and then TRACK) and TRACK flies on
        assert any("CLOSE -> TRACK" in e or "CLOSE -> STEEP" in e
                   for e in s["bottom_events"]), case
        assert s["bottom_events"][-1].split(" at ")[0].endswith("-> TRACK"), case
    assert any("STEEP -> CLOSE" in e for e in runs("slope35")[0].summary["bottom_events"])
    d = runs("flat_close")[0].data
    assert (d[1:100, col["bf_mode"]] == seabed.MODE["CLOSE"]).all()
    rp = runs("step")[0]
    s = rp.summary
    assert s["outliers_rejected"]["GATE"] >= 1
    # over the raised part of the step (x in [60, 110] m, 2 m shallower) the estimate is there
    x, b_hat, b_true = (rp.data[:, col[k]] for k in ("x", "b_hat", "b_true"))
    on = (x > 60.0) & (x < 110.0)
    assert on.sum() > 1000
    assert np.nanmax(np.abs(b_hat[on] - b_true[on])) < 0.5


def test_the_comparison_sees_one_ulp() -> None:
    """The byte comparison can fail: one ulp on the path's depth at one step changes the log."""
    name, rg, _ = CASES["paper_noise"]

    def nudged(cfg):
        c = c_double(cfg)

        def f(cfg_, st, m, dt=None, rng=None):
            if st.steps == 400 and st.sb:
                st = st._replace(sb=st.sb._replace(z0=math.nextafter(st.sb.z0, math.inf)))
            return c(cfg_, st, m, dt, rng)
        return f

    ref = runs("paper_noise")[1]
    rn = run(spec(name, rg, 30.0, nudged))
    assert ref.data.tobytes() != rn.data.tobytes()


def test_grid_copied_in_when_the_state_is_not_the_last_returned() -> None:
    """The binding copies st.sb into C unless it is the object it returned last: a loop that
    hands it a fresh copy of the state every step (copy in each time) flies the same bytes."""
    name, rg, _ = CASES["paper_ardusub"]

    def copying(cfg):
        c = c_double(cfg)

        def f(cfg_, st, m, dt=None, rng=None):
            if st.sb:
                sb = st.sb
                st = st._replace(sb=seabed.SeabedState(
                    tuple(sb.cell_i), tuple(sb.cell_b), tuple(sb.cell_n), sb.z0, sb.z1,
                    sb.z_hold, sb.mode, sb.t_valid, sb.accepted, tuple(sb.rejected),
                    tuple(sb.pend_b), tuple(sb.pend_n), sb.z2, sb.zt, sb.zt_s))
            return c(cfg_, st, m, dt, rng)
        return f

    rp = runs("paper_ardusub")[0]
    rc = run(spec(name, rg, 30.0, copying))
    assert rp.data.tobytes() == rc.data.tobytes(), _first_difference(rp.data, rc.data,
                                                                     rp.columns)


def test_float_build_flies_the_paper_seabed() -> None:
    """The Cortex-M4F build (float) against the double build on the paper seabed (0.1 m range
    noise, 60 s): altitude error RMS within FLOAT_ALT_RMS_TOL_M, no collision, a finite
    command at every step, the same readings accepted or rejected within 1 %."""
    rg = RangeSensorModel(noise_sd_m=0.1)
    rd = run(spec("paper", rg, 60.0, c_double))
    rf = run(spec("paper", rg, 60.0, c_float))
    sd, sf = rd.summary, rf.summary
    col = rd.columns.index("delta_c")
    assert np.isfinite(rf.data[:, col]).all()
    assert sd["collisions"] == sf["collisions"] == 0
    assert sf["approach_end_s"] is not None
    assert abs(sf["altitude_error_rms_m"] - sd["altitude_error_rms_m"]) <= FLOAT_ALT_RMS_TOL_M
    assert sf["altitude_error_rms_m"] < 0.3
    assert abs(sf["readings_accepted"] - sd["readings_accepted"]) <= 0.01 * sd["readings_accepted"]
    print(f"\nfloat vs double, paper seabed 60 s: altitude error RMS {sf['altitude_error_rms_m']:.4f}"
          f" vs {sd['altitude_error_rms_m']:.4f} m")


@pytest.mark.parametrize("case", ["flat_close", "slope35"])
def test_float_build_flies_close(case) -> None:
    """The float build through CLOSE (the anchored path): the same mode sequence as the double
    build, CLOSE as long within 0.1 s, the lowest altitude within 0.05 m, no collision
    (measured: 7.16 vs 7.165 s, 4.501 vs 4.501 m; 13.365 vs 13.355 s, 4.431 vs 4.439 m)."""
    name, rg, dur = CASES[case]
    init, prm = CASE_START[case]
    sd = runs(case)[1].summary
    sf = run(spec(name, rg, dur, c_float, initial=init, params=prm)).summary
    assert sf["collisions"] == sd["collisions"] == 0
    assert [e.split(" at ")[0] for e in sf["bottom_events"]] == [
        e.split(" at ")[0] for e in sd["bottom_events"]]
    assert abs(sf["mode_time_s"]["CLOSE"] - sd["mode_time_s"]["CLOSE"]) <= 0.1
    assert abs(sf["min_altitude_m"] - sd["min_altitude_m"]) <= 0.05


# ---- step by step -------------------------------------------------------------------------


def assert_same(a, b, what=""):
    """Python core output a against C b, state and diagnostics, bit for bit, same types."""
    (sa, oa), (sb_, ob) = a, b
    assert oa.status == ob.status, what
    assert _bits(oa.delta_c) == _bits(ob.delta_c), what
    for f in core.CoreState._fields:
        x, y = getattr(sa, f), getattr(sb_, f)
        if f == "W":
            assert np.array_equal(x, y), (what, f)
        else:
            assert _bits(x) == _bits(y), (what, f, x, y)
    if oa.diag is None:
        assert ob.diag is None, what
        return
    for f in core.Diagnostics._fields:
        if f in ("W",):
            continue
        assert _bits(getattr(oa.diag, f)) == _bits(getattr(ob.diag, f)), (what, f)


class Pair:
    """The Python and the C step on the same configuration."""

    def __init__(self, over=None, real="double"):
        self.cfg = core.make_config(Params({**SB_ON, **(over or {})}))
        self.c = ccore.make_c_step(self.cfg, real)

    def both(self, st, m, rng, dt=None, what=""):
        a = core.step(self.cfg, st, m, dt, rng)
        b = self.c(self.cfg, st, m, dt, rng)
        assert_same(a, b, what)
        return a


def meas(t, x, z=20.0, theta=0.0, u=1.5, w=0.0, q=0.0):
    return core.Measurement(t, x, z, theta, u, w, q)


def flat_state(pair: Pair, n: int = 40, alt: float = 5.0):
    """The state after n steps over a flat bottom at 25 m, every beam read every 4th step."""
    tilt = math.radians(30.0)
    st = core.initial_state(pair.cfg)
    for k in range(n):
        t = k * pair.cfg.h
        r = (alt, alt / math.cos(tilt), alt / math.cos(tilt), alt / math.cos(tilt),
             alt / math.cos(tilt)) if k % 4 == 0 else NO_READING
        st, out = pair.both(st, meas(t, 1.5 * t), seabed.RangeInput(0, r, AGE0), what=f"@{k}")
        assert out.status == core.STATUS_OK
    return st


def one_beam(j: int, r: float, age: float = 0.0, mode: int = 0) -> seabed.RangeInput:
    rr = list(NO_READING)
    aa = list(AGE0)
    rr[j] = r
    aa[j] = age
    return seabed.RangeInput(mode, tuple(rr), tuple(aa))


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("r,age,reason", [
    (math.nan, 0.0, None),           # no reading of the beam
    (0.0, 0.0, "NO_RETURN"),
    (-1.0, 0.0, "NO_RETURN"),
    (-math.inf, 0.0, "NO_RETURN"),
    (5.0, math.nan, "STALE"),
    (5.0, math.inf, "STALE"),
    (5.0, -math.inf, "STALE"),
    (5.0, -0.01, "STALE"),
    (5.0, -0.0011, "STALE"),
    (5.0, -0.0009, "accepted"),      # the link's 1 ms time resolution: now
    (5.0, -0.001, "accepted"),
    (5.0, 0.51, "STALE"),
    (math.inf, 0.0, "RANGE"),
    (1e300, 0.0, "RANGE"),
    (1.7976931348623157e308, 0.1, "RANGE"),
    (0.2, 0.0, "RANGE"),
    (50.5, 0.0, "RANGE"),
    (10.0, 0.0, "GATE"),             # 5 m deeper than the estimate
    (5.0, -0.0, "accepted"),
    (5.2, 0.3, "accepted"),
])
def test_reading_rejected_with_its_reason(real, r, age, reason) -> None:
    """One altimeter reading on a built grid: the reason counted (the first that applies), or
    accepted, and a finite command, in C as in Python (double: bit for bit)."""
    pair = Pair(real=real)
    if real == "double":
        st = flat_state(pair)
    else:
        st = flat_state(Pair())  # the grid built by the Python core, copied in
    m = meas(40 * pair.cfg.h, 1.5 * 40 * pair.cfg.h)
    rng = one_beam(0, r, age)
    if real == "double":
        st2, out = pair.both(st, m, rng)
    else:
        st2, out = pair.c(pair.cfg, st, m, None, rng)
        ref, _ = core.step(pair.cfg, st, m, None, rng)
        assert st2.sb.rejected == ref.sb.rejected and st2.sb.accepted == ref.sb.accepted
    assert out.status == core.STATUS_OK and math.isfinite(out.delta_c)
    rej0, rej1 = st.sb.rejected, st2.sb.rejected
    if reason in (None, "accepted"):
        assert rej1 == rej0
        assert st2.sb.accepted == st.sb.accepted + (reason == "accepted")
    else:
        want = list(rej0)
        want[REJECT[reason]] += 1
        assert rej1 == tuple(want) and st2.sb.accepted == st.sb.accepted
    assert out.diag.sb.rejected == rej1 and out.diag.sb.accepted == st2.sb.accepted


def test_grazing_beams_and_the_gate_re_acceptance() -> None:
    """Pitched 86 deg nose-up (filters off: the law sees it) the altimeter and the fore,
    starboard and port beams graze (GEOMETRY), the aft one does not; SB_GATE_N consecutive
    agreeing gated readings of a beam are a step of the seabed: the last is accepted and
    restarts its cell."""
    pair = Pair(NO_FILTERS)
    st = flat_state(pair)
    t0 = 40 * pair.cfg.h
    st2, out = pair.both(st, meas(t0, 1.5 * t0, theta=1.5),
                         seabed.RangeInput(0, (5.0,) * 5, AGE0), what="grazing")
    assert st2.sb.rejected[REJECT["GEOMETRY"]] - st.sb.rejected[REJECT["GEOMETRY"]] == 4
    gate_n = int(pair.cfg.params.sb_gate_n)
    s = st
    for k in range(gate_n):
        t = t0 + k * pair.cfg.h
        s2, out = pair.both(s, meas(t, 1.5 * t0), one_beam(0, 7.0), what=f"gated {k}")
        gated = s2.sb.rejected[REJECT["GATE"]] - s.sb.rejected[REJECT["GATE"]]
        assert gated == (1 if k < gate_n - 1 else 0)
        assert s2.sb.pend_n[0] == (k + 1 if k < gate_n - 1 else 0)
        s = s2
    assert s.sb.accepted == st.sb.accepted + 1
    i = math.floor(1.5 * t0 / pair.cfg.params.sb_cell_m)
    sl = i % seabed.N_CELLS
    assert s.sb.cell_n[sl] == 1.0 and s.sb.cell_b[sl] == pytest.approx(27.0)


def test_modes_first_step_and_all_beams() -> None:
    """The first step puts s at x and the path level at z; HOLD holds the depth it began at,
    CLIMB and an unknown mode climb at the slope limit, rng None keeps the last mode; readings
    of every beam with ages and rates (the pose extrapolated back)."""
    pair = Pair(NO_FILTERS)
    st = core.initial_state(pair.cfg, 7.0)
    st, out = pair.both(st, meas(0.0, 3.0, z=18.0, theta=0.05, w=0.1, q=0.02),
                        seabed.RangeInput(0, (5.0, 5.9, 5.8, 5.6, 5.8), (0.0, 0.1, 0.2, 0.3, 0.4)))
    assert st.sb.accepted == 5 and out.diag.sb.t_valid == 0.0
    assert out.diag.g.x_d == 3.0  # the virtual target at the vehicle's x
    t = 0.0
    for mode in (1, 1, 2, 3, 4, 7, None, 0, 1):
        for _ in range(3):
            t += pair.cfg.h
            rng = None if mode is None else seabed.RangeInput(mode, NO_READING, AGE0)
            st, out = pair.both(st, meas(t, 3.0 + 1.5 * t, theta=0.05, w=0.1, q=-0.01), rng,
                                what=f"mode {mode}")
            assert out.status == core.STATUS_OK


def test_empty_grid_dt_and_refused_steps() -> None:
    """No reading yet (NaN terms, t_valid NaN), a measured dt, a refused step (non-finite
    update) that leaves the grid as it was, a rejected measurement, a non-finite reading state
    from the binding: C as Python."""
    pair = Pair()
    st = core.initial_state(pair.cfg)
    st, out = pair.both(st, meas(0.0, 0.0), seabed.NO_RANGES)
    assert math.isnan(out.diag.sb.b_under) and math.isnan(out.diag.sb.t_valid)
    st = flat_state(pair)
    t = 40 * pair.cfg.h
    st2, out = pair.both(st, meas(t, 1.5 * t), one_beam(1, 5.8), dt=0.007)
    # a NaN virtual target: the step is refused after the reading was folded in
    bad = st2._replace(s=math.nan)
    st3, out = pair.both(bad, meas(t + 0.005, 1.5 * t), one_beam(0, 5.1))
    assert out.status == core.STATUS_NONFINITE_UPDATE
    assert st3.sb is bad.sb
    # the C state put the grid back: stepping on from the refused step's state agrees
    st4, out = pair.both(st3._replace(s=st2.s), meas(t + 0.01, 1.5 * t), one_beam(0, 5.1))
    assert out.status == core.STATUS_OK
    st5, out = pair.both(st4, meas(t + 0.015, math.nan), one_beam(0, 5.1))
    assert out.status == core.STATUS_REJECTED_INPUT and st5.sb is st4.sb
    pair.both(st5, meas(t + 0.02, 1.5 * t), one_beam(2, 5.7))


@pytest.mark.parametrize("x0", [1e16, -3.3e17, 2.0**60])
def test_far_along_track(x0) -> None:
    """Beyond 2^53 cells the cell indices are no longer consecutive floats (i - 1 == i): the
    grid walk (j -= 1, slot - 1) is mirrored as Python does it, not recomputed."""
    pair = Pair(NO_FILTERS)
    st = core.initial_state(pair.cfg)
    for k in range(12):
        t = k * pair.cfg.h
        r = (5.0 + 0.01 * k, 5.8, 5.7, 5.9, 5.8) if k % 2 == 0 else NO_READING
        st, out = pair.both(st, meas(t, x0 + 0.6 * k), seabed.RangeInput(0, r, AGE0),
                            what=f"x0 {x0} @{k}")
        assert math.isfinite(out.delta_c)


def test_hit_point_beyond_the_float_range() -> None:
    """x = 1.7e308: x / SB_CELL_M overflows. Both cores take it as no place: the grid lookups
    give no estimate (lookup_cell: x / cell not finite), the readings are GEOMETRY (the hit
    point's x / cell or depth not finite); C as Python, bit for bit."""
    pair = Pair(NO_FILTERS)
    st = flat_state(pair)
    t = 40 * pair.cfg.h
    rng = seabed.RangeInput(0, (5.0,) * 5, AGE0)
    for m in (meas(0.0, 1.7e308), meas(t, 1.5 * t, z=1.7e308), meas(t, 1.5 * t, w=1e308),
              meas(t, 1.7e308, u=-1e308)):
        for s0 in (core.initial_state(pair.cfg), st):
            a = core.step(pair.cfg, s0, m, None, rng)
            assert_same(a, pair.c(pair.cfg, s0, m, None, rng), m)
    # the refused updates above do not show the counts: the estimator on its own does
    sb = seabed.update(pair.cfg.params, st.sb, rng, t, 1.7e308, 20.0, 0.0, 1.5, 0.0, 0.0)
    assert sb.rejected[REJECT["GEOMETRY"]] - st.sb.rejected[REJECT["GEOMETRY"]] == 5
    assert seabed.lookup_cell(st.sb, 1.7e308, pair.cfg.params.sb_cell_m) == (
        pytest.approx(math.nan, nan_ok=True), pytest.approx(math.nan, nan_ok=True))
    # a depth beyond the float range: finite x, infinite hit depth
    sb = seabed.update(pair.cfg.params, st.sb, one_beam(2, 5.8, 0.4), t, 1.5 * t, 1.7e308,
                       0.0, 1.5, -1e308, 0.0)
    assert sb.rejected[REJECT["GEOMETRY"]] - st.sb.rejected[REJECT["GEOMETRY"]] == 1


@pytest.mark.parametrize("real", ["double", "float"])
def test_gated_run_compares_with_the_reading_before(real) -> None:
    """A beam's run of gated readings agrees reading by reading, each with the one before
    (issue 27: a drop whose readings deepen one after the other is a change of the seabed,
    followed without a lag of metres; isolated outliers do not agree with each other), and
    ends with any other outcome of the beam
    (no return, stale, out of range, grazing, accepted); the gated readings of the other beams
    do not touch it. C as Python (double: bit for bit; float: the counters and run lengths)."""
    pair = Pair(NO_FILTERS, real=real)
    ref = Pair(NO_FILTERS)
    st0 = flat_state(ref)
    h = pair.cfg.h
    t0 = 40 * h

    def fly(seq):
        st = sc = st0
        for k, (rng, theta) in enumerate(seq):
            t = t0 + k * h
            m = meas(t, 1.5 * t0, theta=theta)
            if real == "double":
                st, out = pair.both(st, m, rng, what=f"step {k}")
            else:  # each core on its own state
                st, _ = core.step(pair.cfg, st, m, None, rng)
                sc, out = pair.c(pair.cfg, sc, m, None, rng)
                assert (sc.sb.pend_n, sc.sb.rejected, sc.sb.accepted) == (
                    st.sb.pend_n, st.sb.rejected, st.sb.accepted), k
            assert out.status == core.STATUS_OK
        return st

    # deepening: each reading within the gate of the one before, the third 1.3 m from the
    # first: the third is accepted
    st = fly([(one_beam(0, r), 0.0) for r in (7.0, 7.6, 8.3)])
    assert st.sb.pend_n[0] == 0 and st.sb.accepted == st0.sb.accepted + 1
    # a jump within the run (1.2 m from the one before) starts a new run at it
    st = fly([(one_beam(0, r), 0.0) for r in (7.0, 7.6, 8.8)])
    assert st.sb.pend_n[0] == 1 and st.sb.pend_b[0] == pytest.approx(28.8)
    assert st.sb.accepted == st0.sb.accepted
    # any other outcome of the beam ends the run (the next gated reading starts a new one)
    for other, theta in ((one_beam(0, 0.0), 0.0), (one_beam(0, 7.0, 0.7), 0.0),
                         (one_beam(0, 0.1), 0.0), (one_beam(0, 7.0), 1.5),
                         (one_beam(0, 5.0), 0.0)):
        st = fly([(one_beam(0, 7.0), 0.0), (other, theta), (one_beam(0, 7.0), 0.0)])
        assert st.sb.pend_n[0] == 1, other
        assert st.sb.accepted == st0.sb.accepted + (other.r[0] == 5.0), other
    # another beam's outcome does not end it
    st = fly([(one_beam(0, 7.0), 0.0), (one_beam(2, 0.0), 0.0), (one_beam(0, 7.0), 0.0)])
    assert st.sb.pend_n[0] == 2


def test_t_valid_is_the_newest_measurement_time() -> None:
    """t_valid is the measurement time t - age of the newest accepted reading: the maximum over
    a step's readings whatever their beam order, never moved back by an older one later."""
    pair = Pair(NO_FILTERS)
    st = flat_state(pair)
    h = pair.cfg.h
    t = 40 * h
    tilt = math.radians(30.0)
    r5 = (5.0,) + (5.0 / math.cos(tilt),) * 4
    st, out = pair.both(st, meas(t, 1.5 * t), seabed.RangeInput(0, r5, (0.4, 0.0, 0.3, 0.1, 0.2)))
    assert st.sb.t_valid == t and out.diag.sb.t_valid == t
    st, out = pair.both(st, meas(t + h, 1.5 * t), one_beam(0, 5.0, 0.3))
    assert st.sb.t_valid == t and out.diag.sb.t_valid == t  # older: not moved back
    st, out = pair.both(st, meas(t + 2 * h, 1.5 * t), one_beam(0, 5.0, -0.001))
    assert st.sb.t_valid == t + 2 * h  # the link's 1 ms resolution: now
    # the first accepted reading sets it, whatever t_valid held
    st0 = core.initial_state(pair.cfg)
    st1, out = pair.both(st0, meas(-5.0, 0.0), one_beam(0, 5.0, 0.25))
    assert st1.sb.t_valid == -5.25


@pytest.mark.parametrize("tau", [0.0, 0.7, 20.0])
def test_curvature_low_pass(tau) -> None:
    """The path's z_d'' follows the generator's command through the low-pass along s of
    SB_CURV_TAU_M (0: it is the command): the path, the terms (z2 the path's, z2_cmd the
    command) and the state's z2, C as Python bit for bit, into a CLIMB and back to TRACK."""
    pair = Pair({**NO_FILTERS, "SB_CURV_TAU_M": tau})
    st = flat_state(pair, alt=5.0)
    h = pair.cfg.h
    lagged = 0
    for k in range(40, 240):
        t = k * h
        mode = seabed.MODE["CLIMB"] if k < 140 else seabed.MODE["TRACK"]
        r = (5.0,) + NO_READING[1:] if k % 2 == 0 else NO_READING
        st, out = pair.both(st, meas(t, 1.5 * t), seabed.RangeInput(mode, r, AGE0),
                            what=f"tau {tau} @{k}")
        assert out.status == core.STATUS_OK
        d = out.diag.sb
        assert abs(d.z2_cmd) <= pair.cfg.params.sb_curv and abs(d.z2) <= pair.cfg.params.sb_curv
        if tau == 0.0:
            assert st.sb.z2 == d.z2_cmd
        lagged += st.sb.z2 != d.z2_cmd
    assert (lagged == 0) == (tau == 0.0)


CLOSE = seabed.MODE["CLOSE"]


@pytest.mark.parametrize("theta,u,w", [
    (0.12, 1.5, 0.05), (-0.2, 1.5, -0.1), (1.2, 1.5, 0.0), (-1.4, 1.5, 0.0),
    (math.pi / 2, 1.5, 0.0), (0.1, 0.0, 0.0), (0.1, -1.5, 0.2), (0.0, 1.5, 1e6),
    (1e300, 1.5, 0.0), (0.0, 0.0, -0.0),
])
def test_close_anchors_the_path(theta, u, w) -> None:
    """CLOSE: the path anchored to the vehicle, its depth z, its slope -tan(gamma) of
    gamma = theta - atan2(w, u) within +-tan(SB_SLOPE_DEG), no curvature (z_t = z, the command
    0); alt_min the smallest altitude under the vehicle or up to SB_LOOK_M ahead. C as Python
    bit for bit."""
    pair = Pair(NO_FILTERS)
    st = flat_state(pair)
    t = 40 * pair.cfg.h
    m = meas(t, 1.5 * t, z=21.3, theta=theta, u=u, w=w)
    st2, out = pair.both(st, m, one_beam(0, 3.7, mode=CLOSE), what=(theta, u, w))
    assert out.status == core.STATUS_OK
    d = out.diag.sb
    climb, desc = pair.cfg.sb_lim  # the vehicle's climb and descent limits (autopilot.trim)
    slope = min(max(-math.sin(theta - math.atan2(w, u)) / math.cos(theta - math.atan2(w, u)),
                    -climb), desc)
    assert d.z_t == 21.3 and d.z2 == 0.0 and d.z2_cmd == 0.0
    assert out.diag.g.z_d == 21.3  # the path's depth at s: the vehicle's
    assert st2.sb.mode == CLOSE and st2.sb.z1 == slope and st2.sb.z2 == 0.0
    assert d.alt_min <= d.alt_hat and d.alt_min == pytest.approx(3.7, abs=1e-9)


def test_close_slope_bound_is_the_path_bound_in_both_builds() -> None:
    """The slope CLOSE clips -tan(gamma) to is the number the path's slope is bounded by
    (auv_sb_advance: cfg->sb_slope; the float build's sinf / cosf of the float radians): a
    steep pitch in CLOSE and a long CLIMB end at the same slope, bit for bit in each build;
    the float build's within 1e-5 of the double's (the climb limit is the float model's own
    trim bisection, autopilot.trim)."""
    bound = Pair(NO_FILTERS).cfg.sb_lim.climb
    for real in ("double", "float"):
        pair = Pair(NO_FILTERS, real=real)
        st = flat_state(Pair(NO_FILTERS))
        h = pair.cfg.h
        t = 40 * h
        sc, _ = pair.c(pair.cfg, st, meas(t, 1.5 * t, theta=1.2), None,
                       one_beam(0, 5.0, mode=CLOSE))
        sd, _ = pair.c(pair.cfg, st, meas(t, 1.5 * t, theta=-1.4), None,
                       one_beam(0, 5.0, mode=CLOSE))
        assert sd.sb.z1 > 0.0 > sc.sb.z1  # nose down: the descent limit; nose up: the climb's
        s2 = st
        for k in range(41, 2000):
            s2, out = pair.c(pair.cfg, s2, meas(k * h, 1.5 * k * h), None,
                             seabed.RangeInput(seabed.MODE["CLIMB"], NO_READING, AGE0))
            if s2.sb.z1 == sc.sb.z1:
                break
        assert s2.sb.z1 == sc.sb.z1, (real, s2.sb.z1, sc.sb.z1)
        if real == "double":
            assert sc.sb.z1 == -bound
            assert sd.sb.z1 == Pair(NO_FILTERS).cfg.sb_lim.desc
        else:
            assert abs(-sc.sb.z1 - bound) <= 1e-5, (sc.sb.z1, bound)


def test_close_nan_gamma_and_the_mode_held() -> None:
    """A NaN flight-path angle (the theta filter overflows: inf - inf) is no exception and the
    step is refused; CLOSE held with no reading (rng None) keeps anchoring; TRACK after CLOSE
    takes over from the anchored path. C as Python bit for bit."""
    pair = Pair()
    st = flat_state(pair)
    h = pair.cfg.h
    t = 40 * h
    close = seabed.RangeInput(CLOSE, NO_READING, AGE0)
    bad = st._replace(flt=(st.flt[0], sys.float_info.max, *st.flt[2:]))
    st_b, out = pair.both(bad, meas(t, 1.5 * t, q=1e308), close, what="gamma NaN")
    assert out.status == core.STATUS_NONFINITE_UPDATE and st_b.sb is bad.sb
    s = st
    for k, (rng, theta) in enumerate([(close, 0.2)] + [(None, 0.25)] * 5
                                     + [(seabed.RangeInput(0, NO_READING, AGE0), 0.25)] * 20):
        tk = t + k * h
        s, out = pair.both(s, meas(tk, 1.5 * tk, z=20.0 - 0.3 * k * h, theta=theta, w=0.02),
                           rng, what=f"held @{k}")
        assert out.status == core.STATUS_OK
        if k < 6:
            assert s.sb.mode == CLOSE and out.diag.sb.z_t == out.diag.g.z_d


def test_binding_refuses_malformed_inputs() -> None:
    pair = Pair()
    st = core.initial_state(pair.cfg)
    m = meas(0.0, 0.0)
    with pytest.raises(ValueError, match="RangeInput"):
        pair.c(pair.cfg, st, m, None, seabed.RangeInput(0, (5.0,) * 4, (0.0,) * 4))
    st1, _ = pair.c(pair.cfg, st, m, None, seabed.NO_RANGES)
    with pytest.raises(ValueError, match="SeabedState"):
        pair.c(pair.cfg, st1._replace(sb=st1.sb._replace(cell_b=(0.0,) * 3)), m, None, None)
    # SB_ENABLE = 0: rng is ignored and st.sb passed through, as in Python
    off = core.make_config(Params())
    c_off = ccore.make_c_step(off, "double")
    st0 = core.initial_state(off)
    a = core.step(off, st0, m, None, one_beam(0, 5.0))
    b = c_off(off, st0, m, None, one_beam(0, 5.0))
    assert_same(a, b)
    assert b[0].sb == () and b[1].diag.sb is None


def test_local_path_in_c() -> None:
    """auv_path_local: the derivs of seabed.LocalPath (through auv_path_frame)."""
    from autopilot.path import path_frame

    lib = ccore.load("double")
    pp = lib.S["PathPoint"]()
    for lp in (seabed.LocalPath(3.0, 20.0, 0.1, -0.05), seabed.LocalPath(-1e3, 5.0, -0.27, 0.05),
               seabed.LocalPath(0.0, 0.0, 0.0, 0.0)):
        cp = lib.path(lp)
        for s in (lp.s0, lp.s0 + 0.37, lp.s0 - 12.5, 1e6):
            lib.lib.auv_path_frame(cp, s, pp)
            ref = path_frame(lp, s)
            assert _bits(tuple(getattr(pp, f) for f in ref._fields)) == _bits(tuple(ref))
