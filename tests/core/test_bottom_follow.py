"""Bottom following over a seabed the autopilot has never seen (issue 12), checked on what the
vehicle does: its altitude above the true seabed, collisions, z(t) in each mode.

The in-process loop (``sim_plant.closed_loop``) flies the Python core with the supervisor, the
simulated altimeter and DVL (``sim_plant.models.rangers``) and the readings through the link's
DISTANCE_SENSOR encoding. The SIL equality and the C equality are in test_sil_seabed.py and
test_c_seabed.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import bottom, seabed
from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.rangers import ARDUSUB_OUTLIERS, RangeSensorModel
from sim_plant.models.seabed import make_seabed

C = {n: i for i, n in enumerate(LOG_COLUMNS)}
NOISE = RangeSensorModel(noise_sd_m=0.1)


def fly(family: str, *, alt: float = 5.0, online: bool = True, rangers=NOISE,
        duration: float = 120.0, z_above: float = 5.0, params: dict | None = None):
    sb = make_seabed(family)
    prm = {"SB_ENABLE": 1, "SB_ALT_M": alt} if online else {}
    prm.update(params or {})
    z0 = max(1.0, sb.depth(-4.0) - alt - z_above)
    return run(RunSpec(initial=(-4.0, z0, 0.0), duration_s=duration, params=prm, seabed=sb,
                       rangers=rangers, supervise=True))


@pytest.fixture(scope="module")
def paper_runs():
    return fly("paper", online=True), fly("paper", online=False)


def test_paper_seabed_unknown_path_settles_within_band(paper_runs):
    """The issue's first claim: over the paper's seabed, path not given, 5 m set-point, 0.1 m
    altimeter noise: the altitude error settles within +-0.25 m and the altitude stays above
    2.5 m after the approach; beside the same run with the path known."""
    on, known = paper_runs
    s, k = on.summary, known.summary
    assert s["collisions"] == 0 and k["collisions"] == 0
    assert s["altitude_basis"] == "true"
    assert s["altitude_settle_s"] is not None and s["altitude_settle_s"] < 40.0
    assert s["min_altitude_m"] > 2.5
    assert s["altitude_error_rms_m"] < 0.12
    # the known path (40) over the same seabed is a 5 m altitude too: both settle, and the
    # online path is not far behind it
    assert k["altitude_settle_s"] is not None
    assert s["altitude_error_rms_m"] < k["altitude_error_rms_m"] + 0.1
    # and the online path was really flown: modes, readings, the path is not (40)
    assert s["readings_accepted"] > 1000 and s["mode_time_s"]["TRACK"] == pytest.approx(120.0)
    d = on.data
    tail = d[d[:, C["t"]] > 40.0]
    err = tail[:, C["alt_true"]] - 5.0
    assert np.max(np.abs(err)) < 0.25
    # the estimate of the seabed under the vehicle follows the true one
    assert np.max(np.abs(tail[:, C["b_hat"]] - tail[:, C["b_true"]])) < 0.3


@pytest.mark.parametrize("family", ["slope5", "slope10", "slope15", "step"])
def test_slopes_and_step_no_collision_above_half_setpoint(family):
    r = fly(family)
    s = r.summary
    assert s["collisions"] == 0
    assert s["min_altitude_all_m"] >= 2.5, s["min_altitude_all_m"]
    assert np.all(np.isfinite(r.data[:, C["delta_c"]]))


def test_a_rise_within_the_climb_limit_is_followed_in_track():
    """slope20 rises at 20 deg, within the nominal vehicle's climb limit (26.2 deg, from its
    trim: autopilot.trim): it is followed in TRACK without climbing early (STEEP; with a 15 deg
    limit it needed it), never 1 m below the set-point. CLOSE still comes on at the top of the
    ramp: the terrain SB_LOOK_M ahead is 1.3 m higher (CLOSE looks ahead)."""
    s = fly("slope20").summary
    assert s["collisions"] == 0
    assert s["mode_time_s"]["STEEP"] == 0.0
    assert s["min_altitude_all_m"] > 4.0


def test_too_steep_climbs_early_instead_of_hitting():
    """slope30 rises faster than the vehicle's climb limit (26.2 deg): the vehicle climbs early
    (STEEP, and CLOSE at the minimum altitude) and does not hit it. Measured: min altitude
    2.20 m (2.16 m with the 15 deg limits of before); the down-looking beams see the rise
    2.9 m ahead, which is what the forward sonar is for."""
    r = fly("slope30")
    s = r.summary
    assert s["collisions"] == 0
    assert s["mode_time_s"]["STEEP"] > 1.0
    assert s["min_altitude_all_m"] > 2.0
    assert any("TRACK -> STEEP" in e for e in s["bottom_events"])
    # it climbs on the ramp's foot already: the first STEEP is before the ramp's top (x < 60)
    d = r.data
    first = d[d[:, C["bf_mode"]] == bottom.STEEP][0]
    assert first[C["x"]] < 40.0


def test_ardusub_outliers_move_the_vehicle_less_than_half_a_metre():
    """ArduSub's synthetic-seafloor outliers (0.2/s, mean 5 m, sd 2 m, on 0.1 m noise): no
    reaction more than 0.5 m larger than the noise-free run's; they are rejected by the gate."""
    for family in ("paper", "step"):
        clean = fly(family, rangers=RangeSensorModel(), duration=90.0)
        noisy = fly(family, rangers=ARDUSUB_OUTLIERS, duration=90.0)
        assert noisy.summary["collisions"] == 0
        # the vehicle's largest altitude error is not 0.5 m worse than without them ...
        assert (noisy.summary["altitude_error_max_m"]
                <= clean.summary["altitude_error_max_m"] + 0.5)
        # ... and, stricter, its depth never leaves the noise-free run's by more than 0.5 m
        dz = np.abs(noisy.data[:, C["z"]] - clean.data[:, C["z"]])
        assert np.max(dz) <= 0.5, (family, float(np.max(dz)))
        assert noisy.summary["outliers_rejected"]["GATE"] >= 50


def test_bottom_lost_holds_depth_then_climbs():
    """The bottom lost for 10 s (t = 40-50 s): HOLD after SB_LOST_S, the depth held; CLIMB after
    SB_HOLD_S more, the vehicle climbs; TRACK again when a return comes."""
    p = Params()
    r = fly("paper", duration=80.0,
            rangers=RangeSensorModel(noise_sd_m=0.1, lost=((40.0, 50.0),)))
    s = r.summary
    ev = s["bottom_events"]
    assert [e.split(" at ")[0] for e in ev] == ["BOTTOM TRACK -> HOLD", "BOTTOM HOLD -> CLIMB",
                                                "BOTTOM CLIMB -> TRACK"]
    d = r.data
    t, z, mode = d[:, C["t"]], d[:, C["z"]], d[:, C["bf_mode"]]
    hold = mode == bottom.HOLD
    climb = mode == bottom.CLIMB
    t_hold, t_climb = t[hold][0], t[climb][0]
    # the last return before the loss is at about 40 s (10 Hz altimeter)
    assert t_hold == pytest.approx(40.0 + p.sb_lost_s, abs=0.15)
    assert t_climb == pytest.approx(t_hold + p.sb_hold_s, abs=0.05)
    z_entry = z[hold][0]
    assert np.max(np.abs(z[hold] - z_entry)) < 0.3  # holds depth
    zc = z[climb]
    assert zc[-1] < zc[0] - 0.4  # climbs
    assert np.all(np.diff(zc[len(zc) // 2:]) < 0.0)
    assert t[climb][-1] < 50.2  # tracking again right after the return
    assert s["collisions"] == 0 and s["min_altitude_all_m"] > 4.0


def test_too_close_climbs_at_the_pitch_limit():
    """Starting 1.5 m above the seabed with a 5 m set-point: CLOSE, the fin climbs at
    SB_CLIMB_DEG pitch until the altitude is back above SB_CLOSE_EXIT x 5 m; no collision."""
    r = fly("flat", duration=40.0, z_above=-3.5)
    s = r.summary
    d = r.data
    mode, alt, th = d[:, C["bf_mode"]], d[:, C["alt_true"]], d[:, C["theta"]]
    close = mode == bottom.CLOSE
    assert close[1:100].all()  # from the second step on (the first has no estimate yet)
    assert s["collisions"] == 0
    assert np.max(np.degrees(th[close])) > 12.0  # nose up towards SB_CLIMB_DEG
    assert alt[close][-1] > 0.8 * 5.0 - 0.2
    assert np.min(alt) > 1.3
    assert any("CLOSE -> TRACK" in e for e in s["bottom_events"])


def test_bottom_following_is_deterministic():
    a = fly("rough", rangers=ARDUSUB_OUTLIERS, duration=30.0)
    b = fly("rough", rangers=ARDUSUB_OUTLIERS, duration=30.0)
    assert a.data.tobytes() == b.data.tobytes()


# --- the estimator and the generator ----------------------------------------------------------

P = Params({"SB_ENABLE": 1})
NAN5 = (math.nan,) * 5
ZERO5 = (0.0,) * 5


def _rng(r0=math.nan, age=0.0, j=0, mode=bottom.TRACK):
    r = list(NAN5)
    a = list(ZERO5)
    r[j], a[j] = r0, age
    return seabed.RangeInput(mode, tuple(r), tuple(a))


def _feed(sb, r, t=0.0, x=0.0, z=20.0, j=0, age=0.0, theta=0.0):
    return seabed.update(P, sb, _rng(r, age, j), t, x, z, theta, 1.5, 0.0, 0.0)


def test_rejection_reasons():
    sb = seabed.initial(20.0)
    R = seabed.REJECT
    sb = _feed(sb, 0.0)  # no return
    sb = _feed(sb, 5.0, age=-0.1)  # from the future
    sb = _feed(sb, 5.0, age=math.nan)
    sb = _feed(sb, 5.0, age=P.sb_max_age_s + 0.01)  # stale
    sb = _feed(sb, P.sb_r_max_m + 1.0)  # beyond the range gate
    sb = _feed(sb, math.inf)
    sb = _feed(sb, 0.1)  # below SB_R_MIN_M
    sb = _feed(sb, 5.0, j=1, theta=math.radians(75.0))  # the fore beam near horizontal
    assert sb.rejected[R["NO_RETURN"]] == 1
    assert sb.rejected[R["STALE"]] == 3
    assert sb.rejected[R["RANGE"]] == 3
    assert sb.rejected[R["GEOMETRY"]] == 1
    assert sb.accepted == 0
    sb = _feed(sb, 5.0)
    assert sb.accepted == 1 and seabed.lookup(sb, 0.0, P.sb_cell_m) == 25.0
    # the link's time stamps are whole ms: an age down to -1 ms is now, not the future
    sb = _feed(sb, 5.0, age=-0.0009)
    assert sb.accepted == 2 and sb.rejected[R["STALE"]] == 3
    sb = _feed(sb, 5.0, age=-0.0011)
    assert sb.rejected[R["STALE"]] == 4


def test_no_reading_is_lost_to_the_links_ms_rounding():
    """At a control rate whose period is not a whole number of ms (128 Hz), the readings'
    time_boot_ms rounds to the nearest ms: none of them may be refused as STALE."""
    sb = make_seabed("flat")
    r = run(RunSpec(initial=(-4.0, 19.0, 0.0), duration_s=10.0,
                    params={"SB_ENABLE": 1, "CTRL_RATE_HZ": 128.0}, seabed=sb,
                    rangers=RangeSensorModel(), supervise=True))
    s = r.summary
    assert sum(s["outliers_rejected"].values()) == 0
    assert s["readings_accepted"] == 10 * (10 + 4 * 5)


def test_gate_rejects_an_outlier_and_accepts_a_step():
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    sb = _feed(sb, 10.0, t=1.0)  # one outlier: rejected
    assert sb.rejected[seabed.REJECT["GATE"]] == 1
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == 25.0
    sb = _feed(sb, 5.0, t=1.1)  # a good one resets the beam's run
    # a real step: SB_GATE_N consecutive agreeing readings of one beam -> accepted
    for k in range(int(P.sb_gate_n)):
        sb = _feed(sb, 3.0, t=1.2 + 0.1 * k)
    assert sb.rejected[seabed.REJECT["GATE"]] == 1 + int(P.sb_gate_n) - 1
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == 23.0


def test_latency_places_the_reading_where_it_was_measured():
    """A fore-beam reading of age 0.4 s taken 0.6 m back along track lands 0.6 m behind."""
    sb = seabed.initial(20.0)
    sb = _feed(sb, 5.0 / math.cos(math.radians(30.0)), x=10.0, j=1, age=0.4)
    cell = P.sb_cell_m
    x_hit = 10.0 - 0.4 * 1.5 + 5.0 * math.tan(math.radians(30.0))
    assert seabed.lookup_cell(sb, x_hit, cell)[1] == math.floor(x_hit / cell)
    assert seabed.lookup(sb, x_hit, cell) == pytest.approx(25.0)


def test_generator_respects_slope_and_curvature_limits():
    """Over a random walk of targets and modes the path's slope stays within
    tan(SB_SLOPE_DEG) and its second derivative within SB_CURV; LocalPath gives them."""
    rs = np.random.default_rng(1)
    sb = seabed.initial(20.0)
    s = 0.0
    m = math.tan(math.radians(P.sb_slope_deg))
    for k in range(4000):
        if k % 7 == 0:
            sb = _feed(sb, float(rs.uniform(0.5, 30.0)), t=k * 0.005, x=s, z=sb.z0,
                       j=int(rs.integers(0, 5)))
        mode = int(rs.integers(0, 5)) if k % 500 == 0 else sb.mode
        sb, terms, path = seabed.generator_target(P, sb, mode, s, s, sb.z0)
        assert abs(terms.z2) <= P.sb_curv and abs(terms.z2_cmd) <= P.sb_curv
        x_d, z_d, dx, dz, ddx, ddz = path.derivs(s)
        assert (x_d, z_d, dx, dz, ddz) == (s, sb.z0, 1.0, sb.z1, terms.z2)
        z2_before = sb.z2
        ds = float(rs.uniform(-0.001, 0.02))
        sb = seabed.advance(P, sb, terms.z2_cmd, ds)
        s += ds
        assert abs(sb.z1) <= m + 1e-15
        # the curvature moves towards its command by the low-pass's share of the step only
        a = abs(ds) / (P.sb_curv_tau_m + abs(ds))
        assert abs(sb.z2 - z2_before) <= a * abs(terms.z2_cmd - z2_before) + 1e-15
        assert math.isfinite(sb.z0)


def test_mode_machine_transitions_and_texts():
    p = Params({"SB_ENABLE": 1})
    T = seabed.SeabedTerms
    bs = bottom.BottomState()
    ok = T(25.0, 5.0, 5.0, 25.0, 0.0, 20.0, 0.0, 0.0, 0.0, 1, (0,) * 5)
    bs, mode, ev = bottom.bottom_mode(p, bs, 0.0, ok)
    assert mode == bottom.TRACK and ev == ()
    bs, mode, ev = bottom.bottom_mode(p, bs, p.sb_lost_s + 0.01, ok)  # no reading since t = 0
    assert mode == bottom.HOLD and ev[0].startswith("BOTTOM TRACK -> HOLD at t=")
    bs, mode, ev = bottom.bottom_mode(p, bs, p.sb_lost_s + p.sb_hold_s + 0.02, ok)
    assert mode == bottom.CLIMB
    fresh = ok._replace(t_valid=10.0)
    bs, mode, ev = bottom.bottom_mode(p, bs, 10.0, fresh)
    assert mode == bottom.TRACK and "return found" in ev[0]
    steep = fresh._replace(rise=math.tan(math.radians(p.sb_steep_deg + 1.0)))
    bs, mode, ev = bottom.bottom_mode(p, bs, 10.0, steep)
    assert mode == bottom.STEEP
    # the rise over but the altitude still below SB_CLOSE_EXIT x the set-point: stays STEEP;
    # above it: TRACK (its generator levels off at the set-point)
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_hat=3.9))
    assert mode == bottom.STEEP
    # ... or the terrain still steeper than the path's limit (hysteresis down to SB_SLOPE_DEG)
    mid = math.tan(math.radians(0.5 * (p.sb_slope_deg + p.sb_steep_deg)))
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_hat=4.1, rise=mid))
    assert mode == bottom.STEEP
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_hat=4.1))
    assert mode == bottom.TRACK
    close = fresh._replace(alt_hat=0.5 * 5.0, alt_min=0.5 * 5.0)
    bs, mode, ev = bottom.bottom_mode(p, bs, 10.0, close)
    assert mode == bottom.CLOSE and ev[0].endswith("altitude 2.50 m < 3.00 m")
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_min=3.5))  # hysteresis
    assert mode == bottom.CLOSE
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_min=4.1))
    assert mode == bottom.TRACK
    # a cliff ahead: the altitude under the vehicle is fine, the one ahead is not
    bs, mode, ev = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_min=1.0))
    assert mode == bottom.CLOSE and ev[0].endswith("altitude 1.00 m < 3.00 m ahead")
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, fresh._replace(alt_min=4.1))
    # odd inputs: NaN terms are unknown, never an exception
    bs, mode, _ = bottom.bottom_mode(p, bs, 10.0, T(*(math.nan,) * 10, (0,) * 5))
    assert mode in (bottom.HOLD, bottom.CLIMB, bottom.TRACK)
    assert bs.transitions >= 6


def test_auv_sim_run_plots_the_seabed_the_estimate_and_the_vehicle(tmp_path, capsys):
    from sim_plant.cli import main

    out = tmp_path / "bf"
    assert main(["run", "--seabed", "step", "--altitude", "5", "--range-noise", "0.1",
                 "--duration", "5", "--plots", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "altitude error settled" in printed and "seabed.png" in printed
    assert (out / "seabed.png").stat().st_size > 10_000
    with pytest.raises(SystemExit) as e:  # the study's own options behind auv-sim seabed
        main(["seabed", "--help"])
    assert e.value.code == 0


def test_the_dvls_altitude_stands_in_for_a_missing_altimeter():
    """The DVL reports its shortest beam as one more down-looking reading (id 5): unused beside
    the altimeter, the altimeter's stand-in without one; a DVL-only vehicle follows too."""
    from autopilot.ranges import DVL_ALTITUDE_ID, RangeCollector, decode, encode
    from sim_plant.models.rangers import DVL_ALTITUDE_ID as SIM_ID

    assert SIM_ID == DVL_ALTITUDE_ID
    st = RangeSensorModel().stream(make_seabed("flat"), 0.005)
    got = st(0.0, 0.0, 20.0, 0.0)
    dvl = [rd for rd in got if rd.ident == DVL_ALTITUDE_ID]
    assert len(dvl) == 1 and dvl[0].range_m == pytest.approx(5.0, abs=1e-3)
    col = RangeCollector()
    for rd in got:
        col.add(*decode(encode(rd.ident, rd.t_meas, rd.range_m, rd.r_min_m, rd.r_max_m), 0.0))
    r, *_ = col.take()
    assert r[0] == 5.0 and col.dvl_altitude_unused == 1  # the altimeter's own reading
    col.add(DVL_ALTITUDE_ID, 4.5, 0.0)
    r, *_ = col.take()
    assert r[0] == 4.5 and col.dvl_altitude_used == 1
    with_alt = fly("paper", duration=60.0)
    dvl_only = fly("paper", duration=60.0,
                   rangers=RangeSensorModel(noise_sd_m=0.1, altimeter=False))
    s = dvl_only.summary
    assert s["collisions"] == 0 and s["altitude_settle_s"] is not None
    assert s["min_altitude_m"] > 4.5
    assert s["readings_accepted"] < with_alt.summary["readings_accepted"]


# --- issue 23 item 8: the gate at its width, the cells' memory ----------------------------------

def test_outliers_inside_twice_the_gate_do_not_move_the_vehicle():
    """Outliers that shift the bottom point by 1.4-1.6 m (range + 1.6 m: beyond SB_GATE_M = 1 m,
    within twice it), 0.5/s per beam over a flat seabed: every one is rejected (GATE), and the
    vehicle's depth (its altitude: the seabed is flat) stays within 0.1 m of the same run
    without them. (The ArduSub outliers, 5 +- 2 m, lie beyond twice the gate: that test cannot
    tell a gate of 1 m from one of 2 m; with the gate doubled these move the vehicle 0.48 m.)"""
    assert P.sb_gate_m == 1.0
    clean = fly("flat", rangers=RangeSensorModel(noise_sd_m=0.05), duration=30.0, z_above=0.0)
    noisy = fly("flat", rangers=RangeSensorModel(noise_sd_m=0.05, outlier_rate_hz=0.5,
                                                 outlier_mean_m=1.6, outlier_sd_m=0.03),
                duration=30.0, z_above=0.0)
    gated = noisy.summary["outliers_rejected"]["GATE"]
    assert gated >= 50
    assert clean.summary["readings_accepted"] - noisy.summary["readings_accepted"] == gated
    dz = np.abs(noisy.data[:, C["z"]] - clean.data[:, C["z"]])
    assert np.max(dz) <= 0.1, float(np.max(dz))


def test_a_lone_reading_within_twice_the_gate_is_rejected_and_the_altitude_stays():
    """In the estimator: after a filled cell, single readings 1.05 to 1.95 gates off (each
    followed by a good one, so no run of SB_GATE_N forms) are each rejected; the estimated
    altitude under the vehicle does not move by a bit."""
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    _, t0, _ = seabed.generator_target(P, sb, bottom.TRACK, 0.0, 0.0, 20.0)
    assert t0.alt_hat == 5.0
    n = 0
    for f in (1.05, 1.3, 1.6, 1.95, -1.05, -1.5, -1.95):
        sb = _feed(sb, 5.0 + f * P.sb_gate_m, t=1.0 + 0.2 * n)
        sb = _feed(sb, 5.0, t=1.1 + 0.2 * n)
        n += 1
        assert sb.rejected[seabed.REJECT["GATE"]] == n, f
        _, terms, _ = seabed.generator_target(P, sb, bottom.TRACK, 0.0, 0.0, 20.0)
        assert terms.alt_hat == 5.0, f
    # exactly at the gate, and just inside it, is taken (the gate is no narrower than SB_GATE_M)
    assert P.sb_gate_m == 1.0  # (6.0 m: exactly 1 m off, no rounding)
    sb_at = _feed(sb, 6.0, t=5.0)
    assert sb_at.rejected[seabed.REJECT["GATE"]] == n and sb_at.accepted == sb.accepted + 1
    sb = _feed(sb, 5.0 + 0.95 * P.sb_gate_m, t=5.0)
    assert sb.rejected[seabed.REJECT["GATE"]] == n
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) > 25.0
    # a negative range is no return, as 0
    sb = _feed(sb, -1.0, t=5.1)
    assert sb.rejected[seabed.REJECT["NO_RETURN"]] == 1


@pytest.mark.parametrize("forget_n", [1, 4, 8, 20])
def test_the_estimate_follows_a_seabed_that_moves_after_its_cells_were_filled(forget_n):
    """A cell filled with 60 altimeter readings (6 s at 10 Hz) of a bottom at 25 m; then the
    seabed under the vehicle rises by 0.8 m (within the gate: not a step). The estimated
    altitude follows with the memory SB_FORGET_N: after k readings the estimate is
    25.8 - 0.8 (1 - 1/N)^k, so it is within 10 % of the change after
    ceil(ln 0.1 / ln(1 - 1/N)) readings (N = 8: 18 readings, 1.8 s at 10 Hz) - not the
    60 + k of a running mean that never forgets (still 0.62 m off after 18)."""
    p = P.replace(SB_FORGET_N=forget_n)
    z = 20.0
    sb = seabed.initial(z)
    t = 0.0
    for _ in range(60):
        sb = seabed.update(p, sb, _rng(5.0), t, 0.0, z, 0.0, 1.5, 0.0, 0.0)
        t += 0.1
    n90 = 1 if forget_n == 1 else math.ceil(math.log(0.1) / math.log(1.0 - 1.0 / forget_n))
    alt = []
    for _ in range(n90):
        sb = seabed.update(p, sb, _rng(4.2), t, 0.0, z, 0.0, 1.5, 0.0, 0.0)
        t += 0.1
        alt.append(seabed.generator_target(p, sb, bottom.TRACK, 0.0, 0.0, z)[1].alt_hat)
    want = [4.2 + 0.8 * (1.0 - 1.0 / forget_n) ** k for k in range(1, n90 + 1)]
    np.testing.assert_allclose(alt, want, rtol=0, atol=1e-9)
    assert abs(alt[-1] - 4.2) <= 0.08 + 1e-9
    assert sb.rejected[seabed.REJECT["GATE"]] == 0


@pytest.mark.parametrize("mode", [bottom.CLIMB, bottom.STEEP])
def test_the_climbing_modes_aim_above_the_path(mode):
    """CLIMB and STEEP aim SB_CLIMB_AIM_M above the path's depth (shared.toml), so the
    generator climbs at its curvature limit towards the slope limit, whatever the estimate."""
    from autopilot.params import SHARED

    aim = SHARED.consts["SB_CLIMB_AIM_M"]
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    for z0 in (20.0, 7.25, 0.5):
        sb1 = sb._replace(z0=z0, z1=0.0, z2=0.0)
        _, terms, _ = seabed.generator_target(P, sb1, mode, 0.0, 0.0, z0)
        assert terms.z_t == z0 - aim
        assert terms.z2_cmd == -P.sb_curv  # nose up, at the limit


def test_first_readings_are_a_running_mean_and_a_gated_beam_leaves_the_others():
    """A cell's first SB_FORGET_N readings are averaged exactly (running mean); in one step, a
    gated outlier on one beam does not stop the other beams' readings of that step."""
    sb = seabed.initial(20.0)
    for k, r in enumerate((5.0, 5.2, 5.6)):
        sb = _feed(sb, r, t=0.1 * k)
    assert seabed.lookup(sb, 0.0, P.sb_cell_m) == pytest.approx(20.0 + (5.0 + 5.2 + 5.6) / 3,
                                                                 abs=1e-12)
    assert sb.cell_n[seabed._slot(0.0)] == 3.0
    # beam 0 an outlier (3 m off), beam 2 (starboard, 30 deg tilt) a good reading, one step
    r = list(NAN5)
    r[0], r[2] = 8.0, 5.27 / math.cos(math.radians(30.0))
    sb2 = seabed.update(P, sb, seabed.RangeInput(bottom.TRACK, tuple(r), ZERO5), 1.0, 0.0, 20.0,
                        0.0, 1.5, 0.0, 0.0)
    assert sb2.rejected[seabed.REJECT["GATE"]] == 1 and sb2.accepted == sb.accepted + 1
    assert sb2.cell_n[seabed._slot(0.0)] == 4.0


def test_generator_command_inside_its_limit_by_hand():
    """TRACK near the target: z2_cmd = SB_WN^2 (z_t - z0) - 2 SB_WN z1, not clipped."""
    sb = seabed.initial(20.0)
    for k in range(8):
        sb = _feed(sb, 5.0, t=0.1 * k)
    sb1 = sb._replace(z0=19.98, z1=0.001, z2=0.0)
    _, terms, _ = seabed.generator_target(P, sb1, bottom.TRACK, 0.0, 0.0, 19.98)
    assert terms.z_t == 20.0
    want = P.sb_wn ** 2 * (20.0 - 19.98) - 2.0 * P.sb_wn * 0.001
    assert abs(want) < P.sb_curv
    assert terms.z2_cmd == pytest.approx(want, rel=1e-12)


def test_latency_places_the_reading_with_heave_and_pitch():
    """An altimeter reading of age a from a pitched vehicle with heave: the pose at measurement
    time is back along (1): x_m = x - a (u cos th + w sin th), z_m = z - a (w cos th - u sin th),
    then the beam (straight down the body) from there."""
    a, th, u, w, r = 0.4, 0.1, 1.5, 0.2, 5.0
    sb = seabed.update(P, seabed.initial(20.0), _rng(r, a), 1.0, 10.0, 20.0, th, u, w, 0.0)
    xm = 10.0 - a * (u * math.cos(th) + w * math.sin(th))
    zm = 20.0 - a * (w * math.cos(th) - u * math.sin(th))
    xh, bh = xm + r * math.sin(th), zm + r * math.cos(th)
    cell = P.sb_cell_m
    assert seabed.lookup_cell(sb, xh, cell) == (pytest.approx(bh, abs=1e-12),
                                                math.floor(xh / cell))
