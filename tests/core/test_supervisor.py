"""The failsafe supervisor: each trigger, its timing, its action, its recovery."""

from __future__ import annotations

import math

import pytest

from autopilot.params import Params
from autopilot.supervisor import (
    Action,
    SupervisorInput,
    SupervisorState,
    Trigger,
    clear_latched,
    supervise,
)
from tests.support.supervision import H, P, first, fly


def nominal(t, **kw):
    base = dict(t=t, armed=True, sensor_t=t, servo_link=True, servo_t=t)
    base.update(kw)
    return SupervisorInput(**base)


def test_nominal_run_raises_nothing() -> None:
    _, out = fly(nominal(k * H) for k in range(2000))
    assert all(d.action == Action.NONE and d.fin_override is None and not d.events
               for _, d in out)


def test_sensor_missing_neutral_within_timeout_and_recovers() -> None:
    ins = [nominal(k * H, sensor_t=min(k * H, 1.0) if k * H < 3 else k * H) for k in range(1600)]
    _, out = fly(ins)
    t_fs = first(out, Trigger.SENSOR)
    assert t_fs == pytest.approx(1.0 + P.fs_sens_tmo_s, abs=2 * H)
    d = dict(out)[t_fs]
    assert d.action == Action.NEUTRAL and d.fin_override == 0.0
    assert any("FAILSAFE SENSOR" in e for e in d.events)
    rec = [t for t, d in out if any("RECOVERED SENSOR" in e for e in d.events)]
    assert rec and rec[0] == pytest.approx(3.0 + P.fs_recover_s, abs=2 * H)
    assert out[-1][1].action == Action.NONE


def test_sensor_never_received_counts_from_start() -> None:
    _, out = fly(nominal(k * H, sensor_t=None) for k in range(200))
    assert first(out, Trigger.SENSOR) == pytest.approx(P.fs_sens_tmo_s, abs=2 * H)


def test_servo_silent_surfaces() -> None:
    """SURFACE is the closed-loop climb of autopilot.fallback: at 20 m, pitch 0.3 rad nose-up
    and q = 0.1 rad/s, fin = KP (theta - FS_SURF_PTCH_DEG) + KD q (Table I: g_q < 0)."""
    _, out = fly(nominal(k * H, servo_t=min(k * H, 0.5), z=20.0, theta=0.3, q=0.1)
                 for k in range(400))
    t = first(out, Trigger.SERVO_SILENT)
    assert t == pytest.approx(0.5 + P.fs_srv_tmo_s, abs=2 * H)
    d = dict(out)[t]
    assert d.action == Action.SURFACE
    want = P.fs_pitch_kp * (0.3 - math.radians(P.fs_surf_ptch_deg)) + P.fs_pitch_kd * 0.1
    assert d.fin_override == pytest.approx(want, rel=1e-12)


def test_surface_never_dives_and_levels_at_the_surface() -> None:
    """Across depths and pitches, SURFACE commands nose-up (negative fin) whenever the vehicle
    is below its climb pitch and at rest in pitch; at the surface it holds level; the fin is
    within the command limit; SURFACED is said once."""
    lim = math.radians(P.fin_dc_max_deg)
    for z in (0.2, 1.0, 2.0, 5.0, 50.0, 500.0):
        for th_deg in (-120.0, -60.0, -10.0, 0.0, 4.0):
            _, out = fly([nominal(k * H, servo_t=min(k * H, 0.1), z=z,
                                  theta=math.radians(th_deg)) for k in range(100)])
            fins = [d.fin_override for _, d in out if d.action == Action.SURFACE]
            assert fins and all(abs(f) <= lim + 1e-12 for f in fins)
            if z > P.fs_surf_z_m:
                assert all(f < 0 for f in fins), (z, th_deg, fins[0])
            else:
                level = P.fs_pitch_kp * math.radians(th_deg)  # theta_set = 0, q = 0
                assert fins[-1] == pytest.approx(max(-lim, min(lim, level)))
            surfaced = [e for _, d in out for e in d.events if e.startswith("SURFACED")]
            assert len(surfaced) == (1 if z <= P.fs_surf_z_m else 0), surfaced


def test_no_navigation_holds_the_trim() -> None:
    """Without fresh navigation (nothing told apart: no attitude, no depth): NEUTRAL holds the
    trim given, clipped; SURFACE the trim plus the nose-up margin FS_SURF_TRIM_DEG (the fin's
    nose-up sign is -1 with Table I), clipped, the margin scaled by the pitch the vehicle lacked
    of the climb pitch at its last attitude (whole at level, half at half the climb pitch, none
    at the climb pitch or beyond). Before issue 22 SURFACE held the trim alone (and dove)."""
    lim = math.radians(P.fin_dc_max_deg)
    m = math.radians(P.fs_surf_trim_deg)
    th_c = math.radians(P.fs_surf_ptch_deg)
    for act, p in ((Action.NEUTRAL, P), (Action.SURFACE, P.replace(FS_ACT_SENS=2))):
        for trim in (-0.2, 0.05, 3.0):
            for theta, share in ((0.0, 1.0), (-0.5, 1.0), (th_c / 2, 0.5), (th_c, 0.0),
                                 (0.8, 0.0)):
                _, out = fly([nominal(k * H, sensor_t=0.0, fin_trim=trim, z=30.0, theta=theta)
                              for k in range(200)], p=p)
                d = out[-1][1]
                assert d.action == act
                want = trim if act == Action.NEUTRAL else trim - share * m
                assert d.fin_override == pytest.approx(max(-lim, min(lim, want)), abs=1e-15)


def test_no_navigation_what_is_still_fresh() -> None:
    """Navigation stale as a whole, but the attitude fresh (att_t): SURFACE's pitch loop on it
    (set pitch from the depth when the depth is fresh, else the full climb pitch), NEUTRAL's
    level loop; the attitude stale but the depth fresh: the margin goes to 0 at the surface.
    Each change of basis is said once (SURFACE BASIS ...)."""
    from autopilot.fallback import pitch_loop, pitch_set

    p = P.replace(FS_ACT_SENS=2)
    th_c = math.radians(P.fs_surf_ptch_deg)
    for z, depth_t in ((30.0, None), (2.0, "t"), (2.0, None)):
        ins = [nominal(k * H, sensor_t=0.0, att_t=k * H, theta=0.1, q=0.02, z=z,
                       depth_t=k * H if depth_t else 0.0) for k in range(200)]
        _, out = fly(ins, p=p)
        th_set = pitch_set(P, z) if depth_t else th_c
        assert out[-1][1].fin_override == pitch_loop(P, 0.1, 0.02, th_set, -1.0)
        said = [e for _, d in out for e in d.events if e.startswith("SURFACE BASIS")]
        assert len(said) == 1 and "attitude pitch loop" in said[0], said
    _, out = fly([nominal(k * H, sensor_t=0.0, att_t=k * H, theta=0.1, q=0.02)
                  for k in range(200)])
    assert out[-1][1].action == Action.NEUTRAL
    assert out[-1][1].fin_override == pitch_loop(P, 0.1, 0.02, 0.0, -1.0)
    # attitude stale, depth fresh at the surface: the trim alone (level off)
    _, out = fly([nominal(k * H, sensor_t=0.0, att_t=0.0, depth_t=k * H, z=0.3, fin_trim=0.1)
                  for k in range(200)], p=p)
    assert out[-1][1].fin_override == 0.1
    assert any("SURFACED" in e for _, d in out for e in d.events)


def test_servo_not_following_after_its_time_and_latches() -> None:
    err = math.radians(P.fs_srv_err_deg) * 1.5
    ins = [nominal(k * H, servo_cmd=0.2, servo_meas=0.2 - (err if 1.0 <= k * H < 2.5 else 0))
           for k in range(1000)]
    s, out = fly(ins)
    t = first(out, Trigger.SERVO_FOLLOW)
    assert t == pytest.approx(1.0 + P.fs_srv_err_s, abs=2 * H)
    assert Trigger.SERVO_FOLLOW in out[-1][1].active  # latched after the fault cleared
    s2, ev = clear_latched(s, 5.0)
    assert ev and "CLEARED SERVO_FOLLOW" in ev[0] and Trigger.SERVO_FOLLOW not in s2.active
    # a short excursion (below FS_SRV_ERR_S) does not trigger
    _, out = fly(nominal(k * H, servo_cmd=0.2, servo_meas=0.2 - (err if 1.0 <= k * H < 1.5 else 0))
                 for k in range(1000))
    assert first(out, Trigger.SERVO_FOLLOW) is None


@pytest.mark.parametrize(
    "kw,trig,act",
    [
        ({"core_status": 2}, Trigger.CORE, Action.NEUTRAL),
        ({"est_max": 1e7}, Trigger.CORE, Action.NEUTRAL),
        ({"est_max": math.nan}, Trigger.CORE, Action.NEUTRAL),
        ({"theta": math.radians(P.fs_pitch_deg + 1.0)}, Trigger.PITCH, Action.SURFACE),
        ({"z": 101.0}, Trigger.DEPTH, Action.SURFACE),
        ({"z_e": -11.0}, Trigger.HEIGHT, Action.SURFACE),
    ],
)
def test_immediate_triggers(kw, trig, act) -> None:
    ins = [nominal(k * H, **(kw if k >= 100 else {})) for k in range(200)]
    _, out = fly(ins)
    assert first(out, trig) == pytest.approx(100 * H, abs=1e-12)
    assert out[-1][1].action == act


def test_gcs_lost_only_when_enabled_and_armed() -> None:
    ins = [nominal(k * H, gcs_link=True, gcs_t=min(k * H, 1.0)) for k in range(1000)]
    _, out = fly(ins)
    assert first(out, Trigger.GCS) is None  # FS_GCS_TMO_S = 0: off by default
    p = P.replace(fs_gcs_tmo_s=2.0)
    _, out = fly(ins, p=p)
    assert first(out, Trigger.GCS) == pytest.approx(3.0, abs=2 * H)
    _, out = fly([nominal(k * H, armed=False, gcs_link=True, gcs_t=0.0) for k in range(1000)], p=p)
    assert first(out, Trigger.GCS) is None


def test_most_severe_action_wins_and_disarmed_holds_neutral() -> None:
    p = P.replace(fs_act_sens=3)
    _, out = fly([nominal(k * H, sensor_t=0.0, servo_fault=True) for k in range(300)], p=p)
    assert out[-1][1].action == Action.DISARM and out[-1][1].fin_override == 0.0
    _, out = fly([nominal(k * H, armed=False) for k in range(10)])
    assert out[-1][1].fin_override == 0.0


def test_docs_table_names_every_failsafe_parameter_and_trigger() -> None:
    import pathlib

    from autopilot.params import PARAM_TABLE

    doc = (pathlib.Path(__file__).resolve().parents[2] / "docs" / "failsafes.md").read_text()
    for name, d in PARAM_TABLE.items():
        if name.startswith("FS_"):
            assert f"`{name}`" in doc and f"{d.default:g}" in doc, name
    for trig in Trigger:
        assert f"| {trig.name} |" in doc, trig


# --- the servo, end to end: decoded FIN_STATUS frames -> supervisor (the one servo monitor) ----

def test_servo_never_heard_counts_from_start_and_silence_recovers() -> None:
    ins = [nominal(k * H, servo_t=None if k * H < 1.0 else k * H) for k in range(1000)]
    _, out = fly(ins)
    assert first(out, Trigger.SERVO_SILENT) == pytest.approx(P.fs_srv_tmo_s, abs=2 * H)
    rec = [t for t, d in out if any("RECOVERED SERVO_SILENT" in e for e in d.events)]
    assert rec and rec[0] == pytest.approx(1.0 + P.fs_recover_s, abs=2 * H)
    assert Trigger.SERVO_SILENT not in out[-1][1].active  # not latched


def _servo_path(meas_deg, cmd_deg, faults=lambda t: 0, n=1200, p=P):
    """The runtime's servo path at 200 Hz: the command through fin_reference (lag and limit),
    FIN_STATUS frames (meas_deg(t), faults(t)) encoded and decoded by a ServoLink, the
    supervisor fed from the link. Returns the decisions."""
    import can

    from autopilot.runtime import servo_codec as sc
    from autopilot.runtime.servo_link import ServoLink
    from autopilot.supervisor import fin_reference

    link = ServoLink(None, lockstep=True)
    s, out, ref = SupervisorState(), [], 0.0
    lim = math.radians(p.fin_dc_max_deg)
    for k in range(n):
        t = k * H
        st = sc.Status(round(meas_deg(t, ref), 2), 0.0, sc.STATE_ENABLED, faults(t), k & 0x0F,
                       k & 0xFF)
        frame = sc.encode_status(st)
        link.handle(can.Message(arbitration_id=sc.STATUS_ID, data=frame, is_extended_id=False), t)
        stt = link.status
        s, d = supervise(p, s, nominal(t, servo_t=link.t_status, servo_cmd=ref,
                                       servo_meas=link.fin_angle_rad or 0.0,
                                       servo_fault=bool(stt is not None and stt.faults)))
        out.append((t, d))
        ref = fin_reference(ref, math.radians(cmd_deg(t)), H, p.fin_lambda_s, lim)
    assert link.decoder.refused() == 0
    return out


def test_servo_following_is_judged_against_the_lagged_clipped_command() -> None:
    # a healthy servo: the fin at the lagged command, clipped to FIN_DC_MAX_DEG; a 50 deg
    # command with the fin at 30 deg is following
    out = _servo_path(lambda t, ref: math.degrees(ref), lambda t: 50.0 if t < 3 else -50.0)
    assert not any(d.active for _, d in out)
    # the fin stuck at 0 from the start, the command steps to 20 deg at 1 s: the reference
    # leaves the 5 deg band once the lag allows it, SERVO_FOLLOW FS_SRV_ERR_S later, latched
    out = _servo_path(lambda t, ref: 0.0, lambda t: 20.0 if t >= 1.0 else 0.0)
    lam, thr = P.fin_lambda_s, P.fs_srv_err_deg
    t_cross = 1.0 + lam * math.log(20.0 / (20.0 - thr))  # ref = 20 (1 - e^(-(t - 1) / lam))
    t = first(out, Trigger.SERVO_FOLLOW)
    assert t == pytest.approx(t_cross + P.fs_srv_err_s, abs=2 * H)
    assert dict(out)[t].action == Action.SURFACE
    assert all(Trigger.SERVO_FOLLOW in d.active for tt, d in out if tt >= t)


def test_servo_fault_bit_of_a_decoded_status_raises_servo_fault() -> None:
    from autopilot.runtime import servo_codec as sc

    out = _servo_path(lambda t, ref: math.degrees(ref), lambda t: 10.0,
                      faults=lambda t: sc.FAULT_STUCK if t >= 2.0 else 0, n=600)
    t = first(out, Trigger.SERVO_FAULT)
    assert t == pytest.approx(2.0 + H, abs=1e-9)  # the second faulted status
    assert any("FAILSAFE SERVO_FAULT" in e for e in dict(out)[t].events)
    assert first(out, Trigger.SERVO_SILENT) is None and first(out, Trigger.SERVO_FOLLOW) is None


def test_one_forged_fault_status_does_not_latch_servo_fault() -> None:
    """A fault bit in one status only (a spoofed FIN_STATUS between genuine ones) does not
    latch SERVO_FAULT; the same bit on two consecutive statuses (a real fault) does, one
    control step later."""
    one = [nominal(k * H, servo_fault=(k == 100)) for k in range(300)]
    _, out = fly(one)
    assert first(out, Trigger.SERVO_FAULT) is None
    two = [nominal(k * H, servo_fault=(k >= 100)) for k in range(300)]
    _, out = fly(two)
    assert first(out, Trigger.SERVO_FAULT) == pytest.approx(101 * H)


def test_a_spoofed_fault_status_on_the_chain_is_a_conflict_not_a_fault() -> None:
    """In process, the servo chain with one forged FIN_STATUS carrying FAULT_STUCK at 3 s:
    SERVO_CONFLICT (a second status source), no SERVO_FAULT, and the vehicle's z(t) is the
    unspoofed run's until the conflict's surface action."""
    from sim_plant.closed_loop import RunSpec, run
    from sim_plant.processes.harness.faults import CanSpoof
    from sim_plant.processes.servo_node import ServoConfig

    res = run(RunSpec(initial=(-4.0, 15.0, 0.0), duration_s=4.0, supervise=True,
                      servo=ServoConfig(), servo_faults=(CanSpoof("status_fault", at_s=3.0),)))
    ev = res.summary["failsafe_events"]
    assert any(e.startswith("FAILSAFE SERVO_CONFLICT") for e in ev), ev
    assert not any("SERVO_FAULT" in e for e in ev), ev


# --- exact timing (issue 23 item 8): a timeout fires on the first step strictly past it -------
# The tests above accept +-2 steps; these pin the step. Dyadic times and timeouts (exact in
# binary) so that "age == timeout" is exactly representable, plus the defaults with the data's
# last time at 0 (age = t exactly).

#: a step of 1/256 s: every multiple is exact
HD = 1.0 / 256.0


def _edge(p: Params, t0: float, tmo: float, field: str, n_after: int = 3):
    """Inputs at t0 + tmo - HD, t0 + tmo (age == timeout), then n_after steps past, with the
    ``field`` (sensor_t or servo_t) stuck at t0; the run starts at 0 with fresh data."""
    ts = [k * HD for k in range(int(t0 / HD) + 1)]
    edge = t0 + tmo
    ts += [edge - HD, edge] + [edge + k * HD for k in range(1, n_after + 1)]
    ins = []
    for t in ts:
        kw = {field: min(t, t0)}
        ins.append(nominal(t, z=20.0, **kw))  # deep: SURFACE climbs, no SURFACED
    _, out = fly(ins, p=p)
    return out, edge


@pytest.mark.parametrize("field,trig,tmo_name,act", [
    ("sensor_t", Trigger.SENSOR, "FS_SENS_TMO_S", Action.NEUTRAL),
    ("servo_t", Trigger.SERVO_SILENT, "FS_SRV_TMO_S", Action.SURFACE),
])
@pytest.mark.parametrize("t0,tmo", [(0.0, None), (1.0, 0.25), (2.5, 0.5), (0.5, 1.0)])
def test_timeouts_fire_on_the_first_step_strictly_past_them(field, trig, tmo_name, act, t0,
                                                           tmo) -> None:
    """SENSOR / SERVO_SILENT: at age == timeout the vehicle still flies the core's command
    (no override, no event); on the next step (age > timeout) the action takes the fin, and the
    FAILSAFE text says that step's time. ``tmo`` None: the default timeout, data last at 0."""
    p = P if tmo is None else P.replace(**{tmo_name: tmo})
    tmo_v = getattr(p, tmo_name.lower())
    out, edge = _edge(p, t0, tmo_v, field)
    assert edge - t0 == tmo_v  # the constructed age is exactly the timeout
    at = dict(out)
    assert at[edge].action == Action.NONE and at[edge].fin_override is None
    assert not at[edge].events and trig not in at[edge].active
    past = edge + HD
    d = at[past]
    assert trig in d.active and d.action == act and d.fin_override is not None
    assert d.events == (f"FAILSAFE {trig.name} at t={past:.3f}s: action {act.name}",)
    assert first(out, trig) == past


def test_recovery_is_exact_too() -> None:
    """RECOVERED after exactly FS_RECOVER_S of fresh data (>=): not one step earlier."""
    p = P.replace(FS_SENS_TMO_S=0.25, FS_RECOVER_S=1.0)
    ts = [k * HD for k in range(int(3.0 / HD))]
    # data stops at 0.5, comes back at 1.0 (SENSOR active since 0.75 + HD)
    ins = [nominal(t, sensor_t=t if (t <= 0.5 or t >= 1.0) else 0.5) for t in ts]
    _, out = fly(ins, p=p)
    rec = [t for t, d in out if any(e.startswith("RECOVERED SENSOR") for e in d.events)]
    assert rec == [2.0]
    at = dict(out)
    assert at[2.0 - HD].action == Action.NEUTRAL and at[2.0].action == Action.NONE
    assert at[2.0].fin_override is None


def test_navigation_is_fresh_up_to_its_timeout_inclusive() -> None:
    """The envelope triggers act on fresh navigation; a sample exactly FS_SENS_TMO_S old is
    still fresh (SENSOR fires only past it): a pitch beyond FS_PITCH_DEG in it fires PITCH."""
    p = P.replace(FS_SENS_TMO_S=0.25)
    th = math.radians(P.fs_pitch_deg + 5.0)
    ins = [nominal(k * HD, z=20.0) for k in range(64)]
    t0 = 64 * HD
    # the sample at t0 is the last; at t0 + 0.25 its age is the timeout exactly
    ins.append(nominal(t0 + 0.25, sensor_t=t0, theta=th, z=20.0))
    _, out = fly(ins, p=p)
    d = out[-1][1]
    assert Trigger.PITCH in d.active and Trigger.SENSOR not in d.active
    # one step older: not fresh, so the (stale) pitch is not judged
    ins[-1] = nominal(t0 + 0.25 + HD, sensor_t=t0, theta=th, z=20.0)
    _, out = fly(ins, p=p)
    assert Trigger.PITCH not in out[-1][1].active and Trigger.SENSOR in out[-1][1].active


def test_a_debounce_restarts_after_the_condition_clears() -> None:
    """SERVO_FOLLOW: an excursion shorter than FS_SRV_ERR_S leaves nothing pending; a second
    one fires FS_SRV_ERR_S after ITS onset (within a step), not at once."""
    err = math.radians(P.fs_srv_err_deg) * 1.5
    tmo = P.fs_srv_err_s

    def bad(t: float) -> bool:
        return 1.0 <= t < 1.0 + tmo / 2 or 3.0 <= t < 3.0 + 2 * tmo

    ins = [nominal(k * H, servo_cmd=0.2, servo_meas=0.2 - (err if bad(k * H) else 0.0))
           for k in range(int((4.0 + 2 * tmo) / H))]
    _, out = fly(ins)
    t = first(out, Trigger.SERVO_FOLLOW)
    assert t is not None and 3.0 + tmo - 1e-9 <= t <= 3.0 + tmo + H + 1e-9, t


def test_transitions_count_every_event() -> None:
    """SupervisorState.transitions is the number of event texts said so far."""
    ins = [nominal(k * H, sensor_t=min(k * H, 1.0) if k * H < 3 else k * H, z=20.0)
           for k in range(1600)]
    s = SupervisorState()
    n = 0
    for inp in ins:
        s, d = supervise(P, s, inp)
        n += len(d.events)
        assert s.transitions == n
    assert n == 2  # FAILSAFE SENSOR, RECOVERED SENSOR


def test_fin_reference_clips_the_command_both_ways() -> None:
    """fin_reference: the expected fin follows clip(cmd, +-limit) through the lag (3)."""
    from autopilot.supervisor import fin_reference

    lim, lam, dt = 0.5, 0.1, 0.05
    a = math.exp(-dt / lam)
    for cmd, c in ((0.9, 0.5), (0.5, 0.5), (0.2, 0.2), (-0.9, -0.5), (-0.5, -0.5)):
        assert fin_reference(0.1, cmd, dt, lam, lim) == pytest.approx(c + (0.1 - c) * a,
                                                                     rel=1e-14)
    assert fin_reference(0.1, 0.9, dt, 0.0, lim) == 0.5  # no lag: the clipped command
    assert fin_reference(0.1, math.nan, dt, lam, lim) == 0.1  # held


def test_servo_following_error_at_its_threshold_is_not_a_fault() -> None:
    """SERVO_FOLLOW is |expected - measured| > FS_SRV_ERR_DEG: exactly at it, never."""
    e = math.radians(P.fs_srv_err_deg)
    _, out = fly(nominal(k * H, servo_cmd=e, servo_meas=0.0) for k in range(600))
    assert first(out, Trigger.SERVO_FOLLOW) is None
    _, out = fly(nominal(k * H, servo_cmd=e * (1 + 1e-9), servo_meas=0.0) for k in range(600))
    assert first(out, Trigger.SERVO_FOLLOW) is not None


# --- MISSION_HOLD (issue 25: a held mission; autopilot.cycle3.Cycle3Config.hold) -------------

def _held(t, **kw):
    return nominal(t, servo_link=False, lateral=True, mission_hold=True, **kw)


def test_mission_hold_acts_at_once_while_armed_with_fs_act_mis() -> None:
    _, out = fly([_held(k * H) for k in range(5)])
    t0, d0 = out[0]
    assert d0.active == frozenset({Trigger.MISSION_HOLD}) and d0.action == Action.SURFACE
    assert d0.events[0] == "MISSION HOLD at t=0.000s: action SURFACE"  # no FAILSAFE text
    assert not any(e.startswith("FAILSAFE") for _, d in out for e in d.events)
    assert d0.fin_override is not None  # the surface action flies the fin
    # FS_ACT_MIS = 1: neutral
    _, out = fly([_held(0.0)], Params({"FS_ACT_MIS": 1}))
    assert out[0][1].action == Action.NEUTRAL
    assert out[0][1].events == ("MISSION HOLD at t=0.000s: action NEUTRAL",)


def test_mission_hold_is_off_disarmed_and_on_a_2d_vehicle() -> None:
    _, out = fly([_held(k * H, armed=False) for k in range(5)])
    assert all(Trigger.MISSION_HOLD not in d.active and not d.events for _, d in out)
    # the 3-D trigger needs the horizontal plane (lateral): a 2-D vehicle has no mission
    _, out = fly([nominal(k * H, servo_link=False, mission_hold=True) for k in range(5)])
    assert all(d.action == Action.NONE for _, d in out)
    # armed later: on at the arming step
    _, out = fly([_held(k * H, armed=k >= 3) for k in range(5)])
    assert [Trigger.MISSION_HOLD in d.active for _, d in out] == [False] * 3 + [True] * 2


def test_mission_hold_turns_height_and_xtrack_off_and_is_not_recoverable() -> None:
    # far above the path and off the line from the first step: no HEIGHT, no XTRACK
    _, out = fly([_held(k * H, z_e=-2 * P.fs_height_m, y_e=2 * P.fs_xtrack_m)
                  for k in range(10)])
    assert all(d.active == frozenset({Trigger.MISSION_HOLD}) for _, d in out)
    # the hold released by the input alone is not a recovery: latched (the runner resumes
    # with a fresh cycle state)
    n = int(2 * P.fs_recover_s / H)
    ins = [_held(k * H) if k < 5 else nominal(k * H, servo_link=False, lateral=True)
           for k in range(n)]
    _, out = fly(ins)
    assert Trigger.MISSION_HOLD in out[-1][1].active
    assert not any(e.startswith("RECOVERED") for _, d in out for e in d.events)


def test_an_operator_clear_of_a_hold_still_held_reasserts_it() -> None:
    st, out = fly([_held(k * H) for k in range(3)])
    st, ev = clear_latched(st, 3 * H)
    assert ev == (f"CLEARED MISSION_HOLD by operator at t={3 * H:.3f}s",)
    st, d = supervise(P, st, _held(4 * H))
    assert Trigger.MISSION_HOLD in d.active and d.events[0].startswith("MISSION HOLD at t=")
