"""The seabed estimator where tests/core/test_bottom_follow.py left mutants alive (issue 23 item 8,
tools/mutation.py): a reading within the link's 1 ms time resolution is a reading of now (the
same bottom point, the same time of validity), gated readings that scatter are no step of the
seabed, and beyond the last estimate only a rising terrain is extrapolated."""

from __future__ import annotations

import math

import pytest

from autopilot import seabed
from autopilot.params import Params

P = Params({"SB_ENABLE": 1})
NAN5 = (math.nan,) * seabed.N_BEAMS
ZERO5 = (0.0,) * seabed.N_BEAMS
U = 1.5  # m/s


def _rng(r: float, age: float = 0.0, j: int = 0) -> seabed.RangeInput:
    rr, aa = list(NAN5), list(ZERO5)
    rr[j], aa[j] = r, age
    return seabed.RangeInput(seabed.MODE["TRACK"], tuple(rr), tuple(aa))


def _feed(sb, r, t=0.0, x=0.0, z=20.0, j=0, age=0.0, theta=0.0, q=0.0, p=P):
    return seabed.update(p, sb, _rng(r, age, j), t, x, z, theta, U, 0.0, q)


@pytest.mark.parametrize("age", [-0.0009, -0.0001, -1e-9])
def test_a_reading_within_the_links_ms_is_a_reading_of_now(age):
    """An age in [-1 ms, 0) (the link's whole-ms time stamps) is now: the bottom point and the
    time of validity are those of age 0, not a pose extrapolated into the future."""
    for j in (0, 1):  # the altimeter, the DVL's fore beam (the pose moves the point)
        now = _feed(seabed.initial(20.0), 5.0, t=3.0, x=10.0, j=j, age=0.0, theta=0.1, q=0.2)
        neg = _feed(seabed.initial(20.0), 5.0, t=3.0, x=10.0, j=j, age=age, theta=0.1, q=0.2)
        assert neg.accepted == 1
        assert (neg.cell_i, neg.cell_b, neg.cell_n) == (now.cell_i, now.cell_b, now.cell_n)
        assert neg.t_valid == now.t_valid == 3.0


def test_gated_readings_that_scatter_are_no_step():
    """SB_GATE_N (and more) consecutive gated readings of one beam that do not agree with each
    other (outliers on both sides) are all rejected: the estimate stays."""
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    b0 = seabed.lookup(sb, 0.0, P.sb_cell_m)
    assert b0 == 25.0
    gate = P.sb_gate_m
    n = 3 * int(P.sb_gate_n)
    for k in range(n):  # +-2.5 gates about the estimate: each 5 gates from the one before
        sb = _feed(sb, 5.0 + (2.5 if k % 2 else -2.5) * gate, t=1.0 + 0.1 * k)
    assert sb.rejected[seabed.REJECT["GATE"]] == n
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == b0


def test_a_step_run_restarts_from_its_own_first_reading():
    """A run of gated readings is judged against its own first reading: after a good reading
    ended a run, a new run that agrees only with the old run's first reading is not a step
    until it has SB_GATE_N readings of its own."""
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    g = seabed.REJECT["GATE"]
    sb = _feed(sb, 8.0, t=1.0)  # a run of one at 28 m
    sb = _feed(sb, 5.0, t=1.1)  # a good reading: the run is over
    n_gate = sb.rejected[g]
    for k in range(int(P.sb_gate_n) - 1):  # a new run at 28 m: one short of SB_GATE_N
        sb = _feed(sb, 8.0, t=1.2 + 0.1 * k)
    assert sb.rejected[g] == n_gate + int(P.sb_gate_n) - 1
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == 25.0
    sb = _feed(sb, 8.0, t=2.0)  # the SB_GATE_N-th: the step is accepted
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == 28.0


def _terrain(slope: float, x_last: float = 5.0):
    """The grid after altimeter readings over a planar bottom b(x) = 25 - slope x, up to
    x_last [m] (slope > 0: rising, shallower ahead)."""
    sb = seabed.initial(20.0)
    cell = P.sb_cell_m
    n = int(round(x_last / cell))
    for i in range(n + 1):
        x = (i + 0.5) * cell
        sb = _feed(sb, 5.0 - slope * x, t=0.01 * i, x=x)
    return sb


def test_beyond_the_last_estimate_a_rising_terrain_is_extrapolated():
    """Rising terrain: the bottom at the look-ahead point beyond the last estimate is the last
    estimate raised by its rise over the gap (climb before seeing it)."""
    sb = _terrain(0.2)
    x = 4.0
    _, t, _ = seabed.generator_target(P, sb, seabed.MODE["TRACK"], x, x, 20.0)
    cell = P.sb_cell_m
    b_f, i_f = seabed.lookup_cell(sb, x + P.sb_look_m, cell)
    assert t.rise == pytest.approx(0.2)
    gap = x + P.sb_look_m - (i_f + 0.5) * cell
    assert gap > 0.0
    assert t.b_ahead == pytest.approx(b_f - 0.2 * gap) and t.b_ahead < b_f
    # the target follows it: the set altitude above the extrapolated bottom (entering TRACK,
    # so that the target is not low-passed from an earlier one: SB_TGT_TAU_M)
    _, t, _ = seabed.generator_target(P, sb._replace(mode=seabed.MODE["HOLD"]),
                                      seabed.MODE["TRACK"], x, x, 20.0)
    assert t.z_t == pytest.approx(t.b_ahead - P.sb_alt_m)


@pytest.mark.parametrize("slope", [0.0, 0.2, -0.2])
@pytest.mark.parametrize("tau", [0.0, 1.0, 3.0])
def test_the_target_is_low_passed_along_s_while_track_lasts(tau, slope):
    """SB_TGT_TAU_M: in TRACK after TRACK the target moves |s - s_prev| / (tau + |s - s_prev|)
    of the way from the last step's target to the estimate's led by tau along the terrain's
    rise (estimate - tau x rise: no lag on a ramp); entering TRACK (and with tau 0) it is the
    estimate's; every mode leaves its target and s in the state."""
    p = Params({"SB_ENABLE": 1, "SB_TGT_TAU_M": tau})
    sb = _terrain(slope)  # b(x) = 25 - slope x up to 5 m
    x = 4.0
    track, hold = seabed.MODE["TRACK"], seabed.MODE["HOLD"]
    _, t0, _ = seabed.generator_target(p, sb._replace(mode=hold), track, x, x, 20.0)
    raw = t0.b_ahead - p.sb_alt_m  # the estimate's own target (entering TRACK)
    assert t0.z_t == raw and t0.rise == pytest.approx(slope, abs=1e-12)
    prev = sb._replace(zt=17.0, zt_s=x - 0.5, mode=track)
    sb1, t, _ = seabed.generator_target(p, prev, track, x, x, 20.0)
    k = 0.5 / (tau + 0.5) if tau > 0.0 else 1.0
    lead = tau * t0.rise if tau > 0.0 else 0.0
    assert t.z_t == pytest.approx(17.0 + k * (raw - lead - 17.0), abs=1e-12)
    assert (sb1.zt, sb1.zt_s) == (t.z_t, x)
    # the same step entering TRACK from HOLD: the estimate's own target
    _, t2, _ = seabed.generator_target(p, prev._replace(mode=hold), track, x, x, 20.0)
    assert t2.z_t == pytest.approx(raw, abs=1e-12)
    # HOLD keeps its held depth as target, and the state remembers it
    sb3, t3, _ = seabed.generator_target(p, prev, hold, x, x, 20.0)
    assert t3.z_t == sb3.z_hold == sb3.zt and sb3.zt_s == x
    # a step that does not move (s - s_prev = 0) keeps the target where it was
    if tau > 0.0 and slope == 0.0:
        _, t4, _ = seabed.generator_target(p, prev._replace(zt_s=x), track, x, x, 20.0)
        assert t4.z_t == 17.0


def test_beyond_the_last_estimate_a_falling_terrain_is_not_extrapolated():
    """Falling (or level) terrain: the bottom ahead is the last estimate, not deeper (do not
    descend before seeing the bottom)."""
    for slope in (-0.2, 0.0):
        sb = _terrain(slope)
        x = 4.0
        _, t, _ = seabed.generator_target(P, sb, seabed.MODE["TRACK"], x, x, 20.0)
        b_f = seabed.lookup(sb, x + P.sb_look_m, P.sb_cell_m)
        assert t.rise == pytest.approx(slope, abs=1e-12)
        assert t.b_ahead == b_f


def test_the_local_path_is_its_taylor_expansion():
    """LocalPath: x_d = s, z_d = z0 + z1 d + z2 d^2 / 2 (d = s - s0), and its first and second
    derivatives (what the guidance (5)-(6) reads)."""
    lp = seabed.LocalPath(10.0, 20.0, -0.1, 0.3)
    for s in (10.0, 12.0, 7.5):
        d = s - 10.0
        x, z, dx, dz, ddx, ddz = lp.derivs(s)
        assert (x, dx, ddx) == (s, 1.0, 0.0)
        assert z == pytest.approx(20.0 - 0.1 * d + 0.15 * d * d, rel=1e-15)
        assert dz == pytest.approx(-0.1 + 0.3 * d, rel=1e-15)
        assert ddz == 0.3


@pytest.mark.parametrize("r_at", ["sb_r_min_m", "sb_r_max_m"])
def test_a_range_at_the_sensors_limits_is_accepted(r_at):
    """SB_R_MIN_M and SB_R_MAX_M are the shortest / longest accepted ranges: a reading at
    either is accepted, one just beyond is rejected as out of range."""
    r = getattr(P, r_at)
    sb = _feed(seabed.initial(20.0), r)
    assert sb.accepted == 1 and seabed.lookup(sb, 0.0, P.sb_cell_m) == 20.0 + r
    beyond = math.nextafter(r, 0.0 if r_at == "sb_r_min_m" else math.inf)
    sb = _feed(seabed.initial(20.0), beyond)
    assert sb.accepted == 0 and sb.rejected[seabed.REJECT["RANGE"]] == 1


def _hold_run(first_mode: str, z_then: float):
    """The generator in first_mode, then HOLD over steps that move the path: the depths HOLD
    aims at, the depth the path had when HOLD began, and the modes recorded."""
    sb = _terrain(0.0)  # a level bottom at 25 m, altitude 5 m: TRACK aims at 20 m
    sb = sb._replace(z0=18.0, z_hold=18.0)
    x = 2.0
    sb, _, _ = seabed.generator_target(P, sb, seabed.MODE[first_mode], x, x, 18.0)
    sb = seabed.advance(P, sb, 0.0, 0.3)._replace(z0=z_then)  # the path moved on (or back)
    z_began = sb.z0
    aims, modes = [], []
    for k in range(5):
        sb, t, _ = seabed.generator_target(P, sb, seabed.MODE["HOLD"], x + k, x + k, 17.0)
        aims.append(t.z_t)
        modes.append(sb.mode)
        sb = seabed.advance(P, sb, t.z2_cmd, 0.5)._replace(z0=z_then - 0.2 * (k + 1))
    return aims, z_began, modes


@pytest.mark.parametrize("z_then", [17.0, 18.0])  # 18: the depth a HOLD before left
@pytest.mark.parametrize("first", ["TRACK", "CLIMB", "STEEP", "CLOSE"])
def test_hold_holds_the_depth_it_began_at(first, z_then):
    """HOLD (no reading for SB_LOST_S) aims at the path's depth when it began, whatever the
    mode before, while the path moves; the mode is recorded from the first HOLD step."""
    aims, z_began, modes = _hold_run(first, z_then)
    assert aims == [z_began] * 5
    assert modes == [seabed.MODE["HOLD"]] * 5


@pytest.mark.parametrize("gamma", [0.1, -0.1, 0.0, 0.8, -0.8])
def test_close_anchors_the_path_to_the_vehicles_flight_path(gamma):
    """CLOSE: the path starts at the vehicle's depth with its flight-path slope
    dz/dx = -tan(gamma) (nose-up gamma > 0 climbs: z falls), within [-climb, descent] (no
    limits given: the caps tan(SB_SLOPE_DEG), tan(SB_DESC_DEG)), and no curvature."""
    sb = _terrain(0.0)
    _, t, lp = seabed.generator_target(P, sb, seabed.MODE["CLOSE"], 2.0, 2.0, 19.0, gamma)
    m, md = math.tan(math.radians(P.sb_slope_deg)), math.tan(math.radians(P.sb_desc_deg))
    want = max(-m, min(md, -math.tan(gamma)))
    assert (lp.z0, lp.z2) == (19.0, 0.0) and t.z_t == 19.0
    assert lp.z1 == pytest.approx(want, rel=1e-15, abs=0.0)
    if gamma > 0.0:
        assert lp.z1 < 0.0  # climbing


def test_a_reading_as_old_as_sb_max_age_s_is_accepted():
    """SB_MAX_AGE_S is the oldest accepted age: a reading that old is placed (where the
    vehicle was), one just older is stale."""
    a = P.sb_max_age_s
    sb = _feed(seabed.initial(20.0), 5.0, t=2.0, x=10.0, age=a)
    assert sb.accepted == 1 and sb.t_valid == 2.0 - a
    assert seabed.lookup(sb, 10.0 - a * U, P.sb_cell_m) == 25.0
    sb = _feed(seabed.initial(20.0), 5.0, t=2.0, x=10.0, age=math.nextafter(a, 1.0))
    assert sb.accepted == 0 and sb.rejected[seabed.REJECT["STALE"]] == 1


@pytest.mark.parametrize("slope, ahead_is_min", [(0.2, True), (-0.2, False)])
def test_the_smallest_altitude_looks_ahead(slope, ahead_is_min):
    """alt_min (CLOSE's input) is the smaller of the estimated altitudes under the vehicle and
    SB_LOOK_M ahead: on a rising terrain the one ahead, on a falling one the one under it."""
    sb = _terrain(slope, x_last=8.0)
    x, z = 2.0, 19.0
    _, t, _ = seabed.generator_target(P, sb, seabed.MODE["TRACK"], x, x, z)
    b_u = seabed.lookup(sb, x, P.sb_cell_m)
    b_f = seabed.lookup(sb, x + P.sb_look_m, P.sb_cell_m)
    assert t.alt_hat == b_u - z
    assert t.alt_min == (b_f if ahead_is_min else b_u) - z
    assert t.alt_min <= t.alt_hat
