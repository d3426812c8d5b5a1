"""The 3-D core (issue 24): paths, the horizontal plane as the paper's law mirrored, the one step
of both planes, and the 3-D cycle's supervisor (on the cycle's outputs; the vehicle-level
checks are in tests/sim/test_closed_loop3.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot import core
from autopilot.core3d import (
    HORIZONTAL_ROWS,
    Measurement3,
    along_track,
    horizontal_params,
    initial_state3,
    make_config3,
    step3,
    unwrap,
)
from autopilot.cycle3 import Cycle3Config, Cycle3Input, cycle3, initial_cycle3_state
from autopilot.params import Params
from autopilot.path import path_frame
from autopilot.path3d import (
    MAX_SEGMENTS,
    DepthProfile,
    Helix,
    Lawnmower,
    Path3DError,
    parse_path3d,
)
from autopilot.record3 import LATERAL_COLUMNS, N_CYCLE3_COLUMNS
from autopilot.supervisor import Action, Trigger
from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle

V6 = load_vehicle6()


def _c3(params: Params | None = None, path=None):
    return make_config3(params or Params(), path or Lawnmower(4, 100.0, 50.0, 20.0),
                        V6.vertical, yaw_plane_vehicle(V6))


# --- paths ------------------------------------------------------------------------------------

def test_lawnmower_geometry_legs_turns_and_c1_joins() -> None:
    p = Lawnmower(4, 100.0, 50.0, 20.0)
    hp = p.horizontal()
    # four legs, three turns of arc + 10 m straight + arc: 400 + 3 (pi 20 + 10) m
    assert p.length == pytest.approx(400.0 + 3 * (math.pi * 20.0 + 10.0), abs=1e-9)
    ends = [(sg.label, sg.kind) for sg in p.segments]
    assert [lab for lab, _ in ends] == [0, 1, 1, 1, 2, 3, 3, 3, 4, 5, 5, 5, 6]
    # the legs: +x from the origin, then -x at y = 50, +x at 100, -x at 150
    for leg, (x0, y0, chi) in enumerate(((0, 0, 0.0), (100, 50, math.pi), (0, 100, 0.0),
                                         (100, 150, math.pi))):
        sg = [s for s in p.segments if s.label == 2 * leg][0]
        assert (sg.x0, sg.y0) == pytest.approx((x0, y0), abs=1e-9) and sg.chi0 == chi
    # C1: the point and the tangent are continuous at every join; the curvature is 1/R in arcs
    for sg in p.segments[1:]:
        a, b = hp.derivs(sg.s0 - 1e-9), hp.derivs(sg.s0 + 1e-9)
        assert a[:4] == pytest.approx(b[:4], abs=1e-6)
    for s in np.linspace(-10.0, p.length + 10.0, 997):
        pp = path_frame(hp, float(s))
        assert pp.norm_dp == pytest.approx(1.0, abs=1e-12)  # arc length parameter
        assert abs(pp.kappa) in (pytest.approx(0.0, abs=1e-12), pytest.approx(0.05))
    assert hp.derivs(p.length + 5.0)[:2] == pytest.approx((-5.0, 150.0), abs=1e-9)
    assert hp.derivs(-3.0)[:2] == (-3.0, 0.0)


def test_helix_and_profiles() -> None:
    hx = Helix(15.0, 2.0, 5.0)
    hp = hx.horizontal()
    assert hx.length == pytest.approx(4 * math.pi * 15.0)
    for s in np.linspace(0.0, hx.length, 50):
        x, y = hp.derivs(float(s))[:2]
        assert math.hypot(x - hx.segments[0].cx, y - hx.segments[0].cy) == pytest.approx(15.0)
    assert hx.vertical().derivs(10.0) == (10.0, 20.0 + math.tan(math.radians(5.0)) * 10.0,
                                          1.0, math.tan(math.radians(5.0)), 0.0, 0.0)
    assert Lawnmower(2, 50.0, 40.0, 20.0, 12.0).vertical() == DepthProfile(12.0, 0.0)


@pytest.mark.parametrize("spec, why", [
    ("lawnmower:4,100,30,20", "twice the turn radius"),
    ("lawnmower:4.5,100,50,20", "not an integer"),
    ("lawnmower:4,100,50", "expected"),
    ("lawnmower:4,nan,50,20", "not a finite number"),
    ("lawnmower:4,abc,50,20", "not a number"),
    ("lawnmower:0,100,50,20", "outside"),
    (f"lawnmower:{MAX_SEGMENTS},100,50,20", "outside"),
    ("spiral:1,2", "unknown kind"),
    ("helix:0.1,2", "outside"),
])
def test_bad_paths_get_one_clear_line(spec: str, why: str) -> None:
    with pytest.raises(Path3DError, match=why) as e:
        parse_path3d(spec)
    assert "\n" not in str(e.value)


# --- the mirror ---------------------------------------------------------------------------------

def test_horizontal_params_take_the_h_rows_and_no_seabed() -> None:
    p = Params({"H_GUID_K_LOS": 9.5, "H_FIN_DC_MAX_DEG": 20.0, "SB_ENABLE": 1})
    hp = horizontal_params(p)
    assert hp.guid_k_los == 9.5 and hp.fin_dc_max_deg == 20.0 and hp.sb_enable == 0
    for h, v in HORIZONTAL_ROWS.items():
        assert hp[v] == p[h]
    assert hp.adap_eta1 == p.adap_eta1 and hp.flt_th_s == p.flt_th_s  # the rest is shared


def test_unwrap_is_continuous_through_pi() -> None:
    psi = 0.0
    for a in np.linspace(0.0, 6 * math.pi, 400):
        psi_n = unwrap(psi, math.remainder(float(a), 2 * math.pi))
        assert abs(psi_n - psi) < 0.1
        psi = psi_n
    assert psi == pytest.approx(6 * math.pi)
    assert unwrap(math.nan, 1.0) == 1.0


def test_step3_is_the_paper_law_on_the_mirror_and_xi_along_track() -> None:
    """The horizontal plane is core.step on (t, x, y, -psi, u, v, -r) and its command is minus
    the rudder; the vertical plane is core.step on (t, xi, z, theta, u, w, q)."""
    c3 = _c3()
    st = initial_state3(c3)
    sh = core.initial_state(c3.horiz)
    sv = core.initial_state(c3.vert)
    rng = np.random.default_rng(3)
    for k in range(200):
        m = Measurement3(k * 0.005, 1.25 * k * 0.005, 2.0 + 0.01 * rng.standard_normal(),
                         18.0, 0.01, 0.02, 0.1 * rng.standard_normal(), 1.25, 0.05, 0.02,
                         0.0, 0.01, 0.03 * rng.standard_normal())
        st, o = step3(c3, st, m)
        s_h0 = sh.s
        sh, oh = core.step(c3.horiz, sh, core.Measurement(m.t, m.x, m.y, -m.psi, m.u, m.v,
                                                          -m.r))
        xi = along_track(c3.path, s_h0, m.x, m.y)
        sv, ov = core.step(c3.vert, sv, core.Measurement(m.t, xi, m.z, m.theta, m.u, m.w,
                                                         m.q))
        assert (o.rudder, o.elevator, o.xi) == (-oh.delta_c, ov.delta_c, xi)
    assert st.horiz.s == sh.s and st.vert.s == sv.s
    # xi is the distance along the path: a point 3 m to starboard of the second leg's middle
    hp = c3.path
    s_mid = 100.0 + math.pi * 20.0 + 10.0 + 50.0
    x, y = hp.derivs(s_mid)[:2]
    assert along_track(hp, s_mid - 2.0, x, y + 3.0) == pytest.approx(s_mid, abs=1e-9)


def test_step3_rejects_a_non_finite_sample_in_both_planes() -> None:
    c3 = _c3()
    st = initial_state3(c3)
    good = Measurement3(0.0, 0.0, 1.0, 18.0, 0.0, 0.0, 0.0, 1.25, 0.0, 0.0, 0.0, 0.0, 0.0)
    st, _ = step3(c3, st, good)
    st2, o = step3(c3, st, good._replace(t=0.005, psi=math.nan))
    assert st2.horiz.rejected == 1 and st2.vert.rejected == 0  # psi only feeds the rudder law
    assert math.isfinite(o.rudder) and math.isfinite(o.elevator) and st2.psi_u == st.psi_u
    st3, o = step3(c3, st2, good._replace(t=0.01, z=math.inf))
    assert st3.vert.rejected == 1 and math.isfinite(o.elevator)


# --- the 3-D cycle ------------------------------------------------------------------------------

def _fly_cycle(meas, params=None, **inp):
    c3 = _c3(params)
    cc = Cycle3Config(c3)
    cs = initial_cycle3_state(c3)
    outs = []
    for m in meas:
        cs, o = cycle3(cc, cs, Cycle3Input(m, **inp))
        outs.append(o)
    return cs, outs


def _level(k: int, **kw) -> Measurement3:
    base = dict(t=k * 0.005, x=1.25 * k * 0.005, y=0.2, z=20.0, phi=0.0, theta=0.0, psi=0.0,
                u=1.25, v=0.0, w=0.0, p=0.0, q=0.0, r=0.0)
    base.update(kw)
    return Measurement3(**base)


def test_cycle3_row_has_both_planes_and_x_is_north() -> None:
    _, outs = _fly_cycle([_level(k) for k in range(20)])
    row = outs[-1].row
    assert len(row) == N_CYCLE3_COLUMNS
    lat = dict(zip(LATERAL_COLUMNS, row[N_CYCLE3_COLUMNS - len(LATERAL_COLUMNS):],
                   strict=True))
    assert row[1] == _level(19).x  # x: the north position
    assert lat["y"] == 0.2 and lat["y_e"] == pytest.approx(0.2, abs=1e-3)
    assert lat["xi"] == pytest.approx(_level(19).x, abs=1e-3) and lat["seg"] == 0.0
    assert lat["rudder_c"] == outs[-1].rudder and math.isfinite(lat["r_d"])


def test_roll_beyond_the_limit_trips_roll_and_neutralises_the_rudder() -> None:
    meas = [_level(k, phi=math.radians(50.0) if k >= 10 else 0.0, y=3.0) for k in range(40)]
    _, outs = _fly_cycle(meas)
    assert all(o.rudder != 0.0 for o in outs[:10])  # 3 m off the line: the law steers
    trip = [o for o in outs if Trigger.ROLL in o.decision.active]
    assert trip and trip[0].decision.action == Action.SURFACE
    assert all(o.rudder == 0.0 for o in trip)


def test_cross_track_limit_trips_xtrack() -> None:
    _, outs = _fly_cycle([_level(k, y=60.0) for k in range(10)])
    assert Trigger.XTRACK in outs[-1].decision.active and outs[-1].rudder == 0.0


def test_a_rudder_that_reports_a_fault_trips_rudder_fault() -> None:
    from autopilot.cycle import ServoReport

    c3 = _c3()
    cc = Cycle3Config(c3)
    cs = initial_cycle3_state(c3)
    for k in range(10):
        cs, o = cycle3(cc, cs, Cycle3Input(_level(k), rudder_servo=ServoReport(
            k * 0.005, 0.0, k >= 3)))
    assert Trigger.RUDDER_FAULT in o.decision.active and o.rudder == 0.0
    assert o.decision.action == Action.SURFACE


def test_disarmed_or_without_navigation_the_rudder_is_neutral() -> None:
    _, outs = _fly_cycle([_level(k, y=3.0) for k in range(5)], armed=False)
    assert all(o.rudder == 0.0 for o in outs)
    _, outs = _fly_cycle([_level(k, y=3.0) for k in range(5)], nav_ok=False)
    assert all(o.rudder == 0.0 for o in outs)
