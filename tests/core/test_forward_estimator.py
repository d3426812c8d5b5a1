"""Issue 27 item 3, the core's side: the forward-looking sonar's reading (RangeInput.fwd_r,
fwd_age) into the seabed estimator's obstacle, and the obstacle's envelope on the online path
(autopilot/seabed.py ``_forward`` and ``generator_target``; firmware_c/src/auv_seabed.c, bit
for bit). The vehicle-level check (a 2 m cliff at a 2 m set-point, every sensor condition) is
tests/sim/test_forward_cliff.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import ccore, core, seabed
from autopilot.params import Params
from tests.support.bits import bits as _bits

NO_READING = (math.nan,) * seabed.N_BEAMS
AGE0 = (0.0,) * seabed.N_BEAMS
NO_FILTERS = {"FLT_Z_S": 0.0, "FLT_X_S": 0.0, "FLT_TH_S": 0.0, "FLT_W_S": 0.0, "FLT_Q_S": 0.0}




class Pair:
    """The Python and the C core's step on one configuration, compared bit for bit."""

    def __init__(self, over: dict) -> None:
        self.cfg = core.make_config(Params({"SB_ENABLE": 1, **over}))
        self.c = ccore.make_c_step(self.cfg, "double")

    def both(self, st, m, rng, what=""):
        a = core.step(self.cfg, st, m, None, rng)
        b = self.c(self.cfg, st, m, None, rng)
        for f in core.CoreState._fields:
            x, y = getattr(a[0], f), getattr(b[0], f)
            assert (np.array_equal(x, y) if f == "W" else _bits(x) == _bits(y)), (what, f)
        assert a[1].status == b[1].status and _bits(a[1].delta_c) == _bits(b[1].delta_c)
        if a[1].diag is not None:
            assert _bits(a[1].diag.sb) == _bits(b[1].diag.sb), what
        return a


def meas(t, x, z=20.0, theta=0.0, u=1.5, w=0.0, q=0.0):
    return core.Measurement(t, x, z, theta, u, w, q)


def flat_state(pair: Pair, n: int = 40, alt: float = 5.0):
    """The state after n steps over a flat bottom at 25 m, every beam read every 4th step."""
    c = alt / math.cos(math.radians(30.0))
    st = core.initial_state(pair.cfg)
    for k in range(n):
        t = k * pair.cfg.h
        r = (alt, c, c, c, c) if k % 4 == 0 else NO_READING
        st, out = pair.both(st, meas(t, 1.5 * t), seabed.RangeInput(0, r, AGE0), what=f"@{k}")
        assert out.status == core.STATUS_OK
    return st

TRACK = seabed.MODE["TRACK"]
CLOSE = seabed.MODE["CLOSE"]
REJ = seabed.REJECT


def fwd(r: float, age: float = 0.0, mode: int = TRACK) -> seabed.RangeInput:
    return seabed.RangeInput(mode, NO_READING, AGE0, r, age)


def fly(pair: Pair, st, seq, x0: float = 1.5 * 40 * (1 / 200.0)):
    """Steps of the pair (C == Python checked at every one) holding x; returns the states."""
    h = pair.cfg.h
    t0 = 40 * h
    out = []
    for k, rng in enumerate(seq):
        st, o = pair.both(st, meas(t0 + k * h, x0), rng, what=f"step {k}")
        assert o.status == core.STATUS_OK
        out.append((st, o))
    return out


@pytest.fixture(scope="module")
def pair() -> Pair:
    return Pair({**NO_FILTERS, "SB_ALT_M": 5.0})


def test_a_wall_is_an_obstacle_after_three_agreeing_returns(pair) -> None:
    st0 = flat_state(pair)  # 5 m above a flat bottom at 25 m
    seq = fly(pair, st0, [fwd(10.0)] * 3)
    (s1, _), (s2, _), (s3, o3) = seq
    assert math.isnan(s1.sb.fwd_x) and math.isnan(s2.sb.fwd_x)  # one or two: not yet
    assert s1.sb.rejected[REJ["GATE"]] == st0.sb.rejected[REJ["GATE"]] + 1
    # its lower-edge point (1.7 m below the vehicle) stands 3.3 m above the bottom under the
    # vehicle, more than SB_ALT_M / 4: something stands up, so it goes on the beam's axis
    x0 = 1.5 * 40 / 200.0
    assert s3.sb.fwd_x == pytest.approx(x0 + 10.0) and s3.sb.fwd_b == pytest.approx(20.0)
    # the envelope: 5 m above it at x + 10, climbing at 0.6 of the climb limit after the turn
    mc = 0.6 * pair.cfg.sb_lim.climb
    want = (s3.sb.fwd_b - 5.0 + mc * (s3.sb.fwd_x - x0 - pair.cfg.params.sb_look_m)
            - mc * mc / (2 * 0.06))
    d = o3.diag.sb
    assert d.z_env == pytest.approx(want, abs=0.01) and d.z_t == d.z_env < 20.0


def test_a_floor_return_is_placed_on_the_lower_edge_and_binds_nothing(pair) -> None:
    st0 = flat_state(pair)
    w = math.radians(pair.cfg.params.sb_fwd_half_deg)
    r = 5.0 / math.sin(w)  # where the lower edge meets the floor 5 m below
    (*_, (s3, o3)) = fly(pair, st0, [fwd(r)] * 3)
    assert s3.sb.fwd_b == pytest.approx(25.0, abs=1e-6)
    assert o3.diag.sb.z_env > 20.0 and o3.diag.sb.z_t == pytest.approx(20.0, abs=0.01)


def test_an_isolated_spurious_return_moves_nothing(pair) -> None:
    st0 = flat_state(pair)
    seq = fly(pair, st0, [fwd(4.0), fwd(0.0), fwd(12.0), fwd(25.0)])
    for st, o in seq:
        assert math.isnan(st.sb.fwd_x) and math.isnan(o.diag.sb.z_env)
    assert seq[-1][0].sb.accepted == st0.sb.accepted


def test_no_returns_forget_the_obstacle_and_passing_it_clears_it(pair) -> None:
    st0 = flat_state(pair)
    (*_, (s3, _)) = fly(pair, st0, [fwd(10.0)] * 3)
    seq = fly(pair, s3, [fwd(0.0), fwd(-1.0)])
    assert seq[-1][0].sb.fwd_x == s3.sb.fwd_x  # two: a dropout
    (s6, _), = fly(pair, seq[-1][0], [fwd(0.0)])
    assert math.isnan(s6.sb.fwd_x)  # SB_GATE_N in a row: nothing ahead any more
    # passed: the vehicle beyond the obstacle's x
    h = pair.cfg.h
    st, o = pair.both(s3, meas(41 * h + 10.0, 1.5 * 40 / 200.0 + 10.5), seabed.NO_RANGES)
    st, o = pair.both(st, meas(42 * h + 10.0, 1.5 * 40 / 200.0 + 10.5),
                      seabed.RangeInput(TRACK, NO_READING, AGE0))
    assert math.isnan(st.sb.fwd_x)


@pytest.mark.parametrize("r,age,reason", [
    (5.0, math.nan, "STALE"), (5.0, 10.0, "STALE"), (0.1, 0.0, "RANGE"),
    (math.inf, 0.0, "GEOMETRY"), (1e308, 0.0, "GATE"), (-math.inf, 0.0, "NO_RETURN"),
])
def test_bad_forward_readings_are_counted_and_dropped(pair, r, age, reason) -> None:
    st0 = flat_state(pair)
    (st, o), = fly(pair, st0, [fwd(r, age)])
    assert st.sb.rejected[REJ[reason]] == st0.sb.rejected[REJ[reason]] + 1, reason
    assert math.isfinite(o.delta_c) and math.isnan(st.sb.fwd_x)


def test_close_ignores_the_envelope_and_without_a_sonar_nothing_changes(pair) -> None:
    st0 = flat_state(pair)
    (*_, (s3, _)) = fly(pair, st0, [fwd(10.0)] * 3)
    (sc, oc), = fly(pair, s3, [fwd(math.nan, mode=CLOSE)])
    assert math.isnan(oc.diag.sb.z_env)
    # the same steps without forward readings: the beams' state as before, no obstacle
    plain = fly(pair, st0, [seabed.RangeInput(TRACK, NO_READING, AGE0)] * 3)
    assert math.isnan(plain[-1][0].sb.fwd_x) and math.isnan(plain[-1][1].diag.sb.z_env)
