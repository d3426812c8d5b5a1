"""The failsafe supervisor's decisions where tests/core/test_supervisor.py left mutants alive (issue 23
item 8, tools/mutation.py): the thresholds at their documented boundaries ("beyond" is strictly
beyond), the GCS trigger, a DISARM action's fin, the surface action's basis reports and its
SURFACED report after an operator clear, the recovery timer between samples, the expected fin
of the servo monitor, and what an input that gives only (t, armed, sensor_t) means."""

from __future__ import annotations

import math

import pytest

from autopilot.core import STATUS_NONFINITE_UPDATE, STATUS_REJECTED_INPUT
from autopilot.fallback import BASIS_NAV, BASIS_OPEN_LOOP
from autopilot.supervisor import (
    Action,
    SupervisorInput,
    Trigger,
    clear_latched,
    fin_reference,
)
from tests.support.supervision import H, P, fly


def nominal(t, **kw):
    base = dict(t=t, armed=True, sensor_t=t)
    base.update(kw)
    return SupervisorInput(**base)


def events(out):
    return [e for _, d in out for e in d.events]


def active_after_two(p=P, **kw):
    """The active triggers after two steps of the same condition (a debounce of one step)."""
    _, out = fly([nominal(0.0, **kw), nominal(H, **kw)], p)
    return out[-1][1].active


# --- thresholds: "beyond" is strictly beyond -------------------------------------------------
@pytest.mark.parametrize("trig, field, at, p", [
    (Trigger.DEPTH, "z", P.fs_depth_max_m, P),
    (Trigger.HEIGHT, "z_e", -P.fs_height_m, P),
    (Trigger.PITCH, "theta", P.derived.fs_pitch_rad, P),
    (Trigger.PITCH, "theta", -P.derived.fs_pitch_rad, P),
    (Trigger.CORE, "est_max", P.fs_est_max, P),
])
def test_at_the_limit_is_inside_the_envelope(trig, field, at, p):
    """At exactly the limit the vehicle is inside its envelope; the smallest step beyond it is
    outside (FS_DEPTH_MAX_M, FS_HEIGHT_M above the path, |theta| FS_PITCH_DEG, FS_EST_MAX)."""
    assert trig not in active_after_two(p, **{field: at})
    beyond = math.nextafter(at, math.copysign(math.inf, at))
    assert trig in active_after_two(p, **{field: beyond})


def test_only_a_nonfinite_update_is_a_core_fault():
    """The core's REJECTED_INPUT (a bad sample, nothing computed) is not a core failsafe; its
    NONFINITE_UPDATE is."""
    assert Trigger.CORE not in active_after_two(core_status=STATUS_REJECTED_INPUT)
    assert Trigger.CORE in active_after_two(core_status=STATUS_NONFINITE_UPDATE)


def test_servo_follow_error_limit_is_fs_srv_err_deg():
    """SERVO_FOLLOW: an error beyond FS_SRV_ERR_DEG held FS_SRV_ERR_S raises it, at the limit
    not (and a non-finite error at once counts as beyond)."""
    lim = P.derived.fs_srv_err_rad
    n = int(P.fs_srv_err_s / H) + 3
    for err, raised in ((lim, False), (math.nextafter(lim, 1.0), True), (math.nan, True)):
        _, out = fly([nominal(k * H, servo_link=True, servo_t=k * H, servo_cmd=0.0,
                              servo_meas=err) for k in range(n)])
        assert (Trigger.SERVO_FOLLOW in out[-1][1].active) == raised, err


# --- the GCS trigger ------------------------------------------------------------------------
def _gcs_run(p, last_hb: float, t_end: float, armed: bool = True):
    ins = [nominal(k * H, gcs_link=True, gcs_t=min(k * H, last_hb), armed=armed)
           for k in range(int(round(t_end / H)) + 1)]
    return fly(ins, p)[1]


@pytest.mark.parametrize("tmo", [0.5, 1.0, 2.5])
def test_gcs_lost_surfaces_after_its_timeout_and_recovers(tmo):
    """Armed, no GCS heartbeat for FS_GCS_TMO_S: the GCS trigger, action FS_ACT_GCS (surface);
    it clears by itself FS_RECOVER_S after the heartbeat is back."""
    p = P.replace(FS_GCS_TMO_S=tmo)
    out = _gcs_run(p, last_hb=1.0, t_end=1.0 + tmo + 0.5)
    t_on = next(t for t, d in out if Trigger.GCS in d.active)
    assert t_on == pytest.approx(1.0 + tmo, abs=1.5 * H)
    assert out[-1][1].action == Action.SURFACE
    # the heartbeat back: recovered after FS_RECOVER_S
    s, _ = fly([nominal(k * H, gcs_link=True, gcs_t=min(k * H, 1.0))
                for k in range(int((1.0 + tmo + 0.5) / H))], p)
    t0 = 1.0 + tmo + 0.5
    s, out2 = fly([nominal(t0 + k * H, gcs_link=True, gcs_t=t0 + k * H)
                   for k in range(int((p.fs_recover_s + 0.2) / H))], p, s)
    rec = [t for t, d in out2 if any("RECOVERED GCS" in e for e in d.events)]
    assert rec and rec[0] == pytest.approx(t0 + p.fs_recover_s, abs=1.5 * H)


def test_gcs_trigger_off_disarmed_or_tmo_zero():
    """FS_GCS_TMO_S = 0 is off; disarmed, a lost GCS is no failsafe."""
    assert not any(Trigger.GCS in d.active for _, d in _gcs_run(P.replace(FS_GCS_TMO_S=0.0),
                                                                 0.0, 5.0))
    assert not any(Trigger.GCS in d.active for _, d in _gcs_run(P.replace(FS_GCS_TMO_S=0.5),
                                                                 0.0, 3.0, armed=False))


# --- actions ----------------------------------------------------------------------------------
def test_disarm_action_sends_a_neutral_fin_whatever_the_pitch():
    """A trigger whose action is DISARM: decision DISARM, fin 0 (not the pitch loop's fin),
    even with the vehicle pitched and turning."""
    p = P.replace(FS_ACT_CORE=3)
    _, out = fly([nominal(k * H, core_status=STATUS_NONFINITE_UPDATE, theta=0.4, q=0.2)
                  for k in range(3)], p)
    d = out[-1][1]
    assert d.action == Action.DISARM and d.fin_override == 0.0
    # the same trigger with NEUTRAL does fly the pitch loop: a non-zero fin
    _, out = fly([nominal(k * H, core_status=STATUS_NONFINITE_UPDATE, theta=0.4, q=0.2)
                  for k in range(3)], P.replace(FS_ACT_CORE=1))
    assert out[-1][1].action == Action.NEUTRAL and out[-1][1].fin_override != 0.0


def test_disarmed_with_an_active_trigger_the_fin_is_neutral():
    """Disarmed, a latched trigger still active: no pitch loop, the fin is 0."""
    s, _ = fly([nominal(k * H, z=P.fs_depth_max_m + 1.0, theta=0.3, q=0.1) for k in range(3)])
    s, out = fly([nominal(1.0 + k * H, z=5.0, theta=0.3, q=0.1, armed=False)
                  for k in range(3)], P, s)
    assert Trigger.DEPTH in out[-1][1].active
    assert all(d.fin_override == 0.0 for _, d in out)


def test_height_and_gcs_triggers_have_their_own_actions():
    """HEIGHT acts by FS_ACT_ENV, GCS by FS_ACT_GCS (each its own trigger)."""
    p = P.replace(FS_ACT_ENV=1, FS_ACT_GCS=2, FS_GCS_TMO_S=0.5)
    _, out = fly([nominal(k * H, z_e=-(p.fs_height_m + 1.0)) for k in range(3)], p)
    d = out[-1][1]
    assert d.active == frozenset({Trigger.HEIGHT}) and d.action == Action.NEUTRAL
    assert any("FAILSAFE HEIGHT" in e and "NEUTRAL" in e for e in events(out))
    out = _gcs_run(p, last_hb=0.0, t_end=1.0)
    assert out[-1][1].active == frozenset({Trigger.GCS})
    assert out[-1][1].action == Action.SURFACE


# --- the surface action's reports -------------------------------------------------------------
def test_surface_basis_reported_when_it_degrades_and_comes_back():
    """SURFACE on full navigation says nothing about its basis; the position lost (attitude
    and depth fresh) it says it flies the attitude pitch loop; back, it says so again."""
    p = P.replace(FS_ACT_ENV=2)
    z = p.fs_depth_max_m + 5.0
    s, out = fly([nominal(k * H, z=z) for k in range(3)], p)
    assert not any("SURFACE BASIS" in e for e in events(out))
    assert s.surface_basis == BASIS_NAV
    t0 = 3 * H
    lost = [nominal(t0 + k * H, z=z, sensor_t=t0, att_t=t0 + k * H, depth_t=t0 + k * H)
            for k in range(int(1.0 / H))]
    s, out = fly(lost, p, s)
    ev = [e for e in events(out) if "SURFACE BASIS" in e]
    assert len(ev) == 1 and "attitude pitch loop, depth levels off" in ev[0]
    t1 = t0 + 1.0
    s, out = fly([nominal(t1 + k * H, z=z) for k in range(3)], p, s)
    ev = [e for e in events(out) if "SURFACE BASIS" in e]
    assert len(ev) == 1 and ev[0].endswith(BASIS_NAV)


def test_surface_on_no_navigation_reports_its_open_loop_basis_at_once():
    """A SURFACE action that starts with nothing fresh (GCS lost while the navigation is stale)
    reports at its first step that it flies open loop."""
    p = P.replace(FS_GCS_TMO_S=0.5, FS_ACT_SENS=0)  # the sensor trigger itself: report only
    ins = [nominal(k * H, sensor_t=0.0, att_t=0.0, depth_t=0.0, gcs_link=True, gcs_t=0.0)
           for k in range(int(1.0 / H))]
    s, out = fly(ins, p)
    ev = [e for e in events(out) if "SURFACE BASIS" in e]
    assert ev and ev[0].endswith(BASIS_OPEN_LOOP)
    assert s.surface_basis == BASIS_OPEN_LOOP


def test_attitude_fresh_at_the_navigations_own_timeout():
    """The attitude counts as fresh by the navigation's own rule: at an age of exactly
    FS_SENS_TMO_S the surface action still flies the attitude pitch loop."""
    p = P.replace(FS_GCS_TMO_S=0.5, FS_ACT_SENS=0)
    tmo = p.fs_sens_tmo_s
    t = 1.0 + tmo  # 1.5 - 1.0 == 0.5 exactly in binary
    assert t - 1.0 == tmo
    s, _ = fly([nominal(k * 0.25, gcs_link=True, gcs_t=0.0, sensor_t=0.0, depth_t=0.0,
                        att_t=min(k * 0.25, 1.0)) for k in range(6)], p)
    s, out = fly([nominal(t, gcs_link=True, gcs_t=0.0, sensor_t=0.0, depth_t=0.0, att_t=1.0,
                          theta=0.0, q=0.0)], p, s)
    assert out[-1][1].action == Action.SURFACE
    assert s.surface_basis.startswith("attitude pitch loop")


def test_surfaced_at_the_surface_depth_and_again_after_an_operator_clear():
    """SURFACED is reported once z <= FS_SURF_Z_M (at the depth itself too); an operator clear
    re-arms the report for the next surfacing."""
    p = P.replace(FS_ACT_CORE=2)
    zs = p.fs_surf_z_m
    ins = [nominal(k * H, core_status=STATUS_NONFINITE_UPDATE, z=zs + 0.2 - k * 0.1)
           for k in range(3)]  # z: zs + 0.2, zs + 0.1, zs
    ins[-1] = ins[-1]._replace(z=zs)
    s, out = fly(ins, p)
    ev = [e for e in events(out) if e.startswith("SURFACED")]
    assert len(ev) == 1 and f"t={2 * H:.3f}s" in ev[0] and f"z = {zs:.2f} m" in ev[0]
    assert s.surfaced
    n = s.transitions
    s, cleared = clear_latched(s, 1.0)
    assert cleared and s.transitions == n + len(cleared) and not s.surfaced
    assert Trigger.CORE not in s.active
    s, out = fly([nominal(1.0 + k * H, core_status=STATUS_NONFINITE_UPDATE, z=zs)
                  for k in range(3)], p, s)
    assert any(e.startswith("SURFACED") for e in events(out))


def test_transitions_count_every_event_including_operator_clears():
    """SupervisorState.transitions is the number of events so far (FAILSAFE, CLEARED, ...)."""
    s, out = fly([nominal(k * H, z=P.fs_depth_max_m + 1.0, theta=1.3)
                  for k in range(3)])  # DEPTH and PITCH latched
    n = len(events(out))
    assert n == 2 and s.transitions == 2
    s, ev = clear_latched(s, 1.0)
    assert len(ev) == 2 and s.transitions == 4
    s2, ev2 = clear_latched(s, 1.1)  # nothing latched any more: nothing happens
    assert ev2 == () and s2 is s and s2.transitions == 4


# --- timing -----------------------------------------------------------------------------------
def test_recovery_between_sample_instants():
    """A recoverable trigger clears at the first step at least FS_RECOVER_S after its condition
    went away, also when no step falls exactly FS_RECOVER_S after it (a 0.3 s step)."""
    dt = 0.3
    ins = [nominal(k * dt, sensor_t=min(k * dt, 0.3) if k * dt < 1.5 else k * dt)
           for k in range(30)]
    _, out = fly(ins)
    t_on = next(t for t, d in out if Trigger.SENSOR in d.active)
    t_back = next(t for t, d in out if t > t_on and Trigger.SENSOR not in d.active)
    assert t_back == pytest.approx(1.5 + 2.1, abs=1e-9)  # 1.5 + FS_RECOVER_S rounded up to 0.3
    assert t_back - 1.5 >= P.fs_recover_s


# --- the servo monitor's expected fin (3) -----------------------------------------------------
@pytest.mark.parametrize("lam", [0.0, -0.05])
def test_no_lag_expected_fin_is_the_limited_command(lam):
    """A time constant lam <= 0 is no lag: the expected fin is the command within the limit."""
    assert fin_reference(0.1, 0.3, H, lam, 0.5) == 0.3
    assert fin_reference(0.1, 0.9, H, lam, 0.5) == 0.5
    assert fin_reference(0.1, -0.9, H, lam, 0.5) == -0.5


def test_expected_fin_lags_the_command_by_lambda():
    """With lam > 0 the expected fin moves towards the limited command by 1 - exp(-dt/lam)."""
    x = fin_reference(0.0, 1.0, 0.1, 0.1, 0.5)
    assert x == pytest.approx(0.5 * (1.0 - math.exp(-1.0)))
    assert fin_reference(0.2, math.nan, 0.1, 0.1, 0.5) == 0.2


# --- the input's defaults ---------------------------------------------------------------------
def test_a_minimal_input_is_a_level_vehicle_on_the_path_without_links():
    """An input giving only (t, armed, sensor_t) is a level vehicle at the surface on the path,
    its core healthy, no servo and no GCS link: nothing is ever raised, even with the envelope
    limits at their tightest; under a failsafe action its fin is the level one (0)."""
    tight = P.replace(FS_HEIGHT_M=0.1, FS_DEPTH_MAX_M=0.1, FS_EST_MAX=1.0, FS_PITCH_DEG=1.0,
                      FS_GCS_TMO_S=0.5, FS_SRV_TMO_S=0.01)
    _, out = fly([SupervisorInput(k * H, True, k * H) for k in range(400)], tight)
    assert all(not d.active and d.fin_override is None for _, d in out)
    # a NEUTRAL failsafe from outside (the sensor lost, the attitude fresh): level -> fin 0
    p = P.replace(FS_ACT_SENS=1)
    _, out = fly([SupervisorInput(k * H, True, 0.0, att_t=k * H) for k in range(200)], p)
    assert out[-1][1].action == Action.NEUTRAL and out[-1][1].fin_override == 0.0
    # SURFACE: at the surface already (z = 0): SURFACED at once, and the level fin
    p = P.replace(FS_ACT_SENS=2)
    _, out = fly([SupervisorInput(k * H, True, 0.0, att_t=k * H, depth_t=k * H)
                  for k in range(200)], p)
    assert out[-1][1].fin_override == 0.0
    assert any(e.startswith("SURFACED") and "z = 0.00 m" in e for e in events(out))


def test_gcs_heartbeat_exactly_the_timeout_old_is_not_lost():
    """A heartbeat FS_GCS_TMO_S old is not lost yet ("for FS_GCS_TMO_S": beyond it is)."""
    p = P.replace(FS_GCS_TMO_S=0.5)
    ins = [nominal(t, gcs_link=True, gcs_t=min(t, 1.0)) for t in (0.0, 0.5, 1.0, 1.5)]
    assert 1.5 - 1.0 == p.fs_gcs_tmo_s
    _, out = fly(ins, p)
    assert Trigger.GCS not in out[-1][1].active
    _, out = fly(ins + [nominal(math.nextafter(1.5, 2.0), gcs_link=True, gcs_t=1.0)], p)
    assert Trigger.GCS in out[-1][1].active


@pytest.mark.parametrize("code, action", [(0, Action.NONE), (1, Action.NEUTRAL),
                                          (2, Action.SURFACE), (3, Action.DISARM)])
def test_the_tables_action_codes(code, action):
    """FS_ACT_* of the parameter table: 0 report only (the core's command goes through),
    1 neutral, 2 surface, 3 disarm; the event names the action."""
    p = P.replace(FS_ACT_CORE=code)
    _, out = fly([nominal(k * H, core_status=STATUS_NONFINITE_UPDATE, z=5.0, theta=0.1)
                  for k in range(3)], p)
    d = out[-1][1]
    assert d.action == action and Trigger.CORE in d.active
    assert (d.fin_override is None) == (code == 0)
    assert any(e.startswith("FAILSAFE CORE") and e.endswith(f"action {action.name}")
               for e in events(out))


# --- MISSION_HOLD's boundaries (issue 25) ----------------------------------------------------

def test_a_hold_turns_height_off_only_while_it_acts() -> None:
    """HEIGHT is off from a hold's first step only when the hold acts (armed, a 3-D vehicle):
    disarmed, or on a 2-D vehicle (no MISSION_HOLD there), far above the path is HEIGHT."""
    far = -2.0 * P.fs_height_m
    assert active_after_two(z_e=far, lateral=True, mission_hold=True) == frozenset(
        {Trigger.MISSION_HOLD})
    assert Trigger.HEIGHT in active_after_two(z_e=far, lateral=True, mission_hold=True,
                                              armed=False)
    assert active_after_two(z_e=far, mission_hold=True) == frozenset({Trigger.HEIGHT})
    # the mission's end and a hold together: one event each, no FAILSAFE
    _, out = fly([nominal(0.0, z=10.0, lateral=True, mission_hold=True, mission_end=True)])
    assert sorted(out[0][1].events) == ["MISSION END at t=0.000s: action SURFACE",
                                        "MISSION HOLD at t=0.000s: action SURFACE"]
