"""The 6-DOF REMUS 100 plant (sim_plant.models.plant6) and its coefficients (autopilot.vehicle6):
it reduces exactly to the vertical-plane plant, its yaw plane is the mirrored vertical model, the
roll, turn and current behave physically, and bad inputs give one-line errors."""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path

import pytest

from autopilot import core
from autopilot.params import Params
from autopilot.vehicle import VehicleError
from autopilot.vehicle6 import Vehicle6, load_vehicle6, yaw_plane_vehicle
from sim_plant.models.current import Current
from sim_plant.models.plant import Plant, PlantError
from sim_plant.models.plant6 import Plant6, PlantState6, vertical_state

H = 0.005  # s, the control period of the paper (200 Hz)
V6 = load_vehicle6()
SRC6 = resources.files("autopilot").joinpath("data", "remus100_6dof.toml").read_text()


def _neutral(v6: Vehicle6) -> Vehicle6:
    """v6 with W = B and z_G = 0: no restoring, so the vertical plane stays at rest and the
    roll is not excited by a turn (the isolated yaw plane)."""
    vv = v6.vertical
    return v6.scaled({"W": vv.B / vv.W, "z_G": 0.0})


# --- reduction to the vertical-plane plant ------------------------------------------------------

def test_reduces_exactly_to_the_vertical_plant_along_case_i() -> None:
    """Case I, 60 s at 200 Hz, the paper's saturated controller, the disturbances (39): the
    6-DOF plant with the rudder at 0, no current, no propeller torque flies the same vertical
    trajectory as plant.Plant (measured: bit-identical, max difference 0.0) and its lateral
    states stay exactly 0."""
    cfg = core.make_config(Params({"CTRL_TYPE": 2}))
    h = cfg.h
    p3 = Plant(V6.vertical)
    p6 = Plant6(V6, k_prop=False)
    s3 = p3.initial(-4.0, 15.0, 0.0)
    s6 = p6.initial(-4.0, 0.0, 15.0, 0.0, 0.0)
    c3 = core.initial_state(cfg)
    c6 = core.initial_state(cfg)
    worst = {"x": 0.0, "z": 0.0, "theta": 0.0, "w": 0.0, "q": 0.0, "delta": 0.0}
    for k in range(int(round(60.0 / h))):
        t = k * h
        c3, o3 = core.step(cfg, c3, core.Measurement(t, *s3[:6]))
        c6, o6 = core.step(cfg, c6, core.Measurement(t, *vertical_state(s6)[:6]))
        s3 = p3.advance(t, s3, o3.delta_c, h)
        s6 = p6.advance(t, s6, (o6.delta_c, 0.0), h)
        for name, a in zip(worst, (s6.x, s6.z, s6.theta, s6.w, s6.q, s6.de), strict=True):
            worst[name] = max(worst[name], abs(a - getattr(s3, name)))
        assert (s6.y, s6.phi, s6.psi, s6.v, s6.p, s6.r, s6.dr) == (0.0,) * 7
    assert max(worst.values()) < 1e-9, worst
    assert abs(s3.z - 15.0) < 5.0  # it flew the path, not a degenerate run


def test_without_coupling_the_vertical_plane_ignores_a_turn() -> None:
    """couple=False: z, theta, w, q, de follow plant.Plant exactly while the rudder turns the
    vehicle and it rolls; with the coupling they do not."""
    p3 = Plant(V6.vertical)
    dec = Plant6(V6, couple=False)
    cpl = Plant6(V6)
    s3 = p3.initial(0.0, 30.0, 0.0)
    sd = dec.initial(0.0, 0.0, 30.0, 0.0, 0.0)
    sc = cpl.initial(0.0, 0.0, 30.0, 0.0, 0.0)
    gap = 0.0
    for k in range(int(20.0 / H)):
        t = k * H
        de = 0.1 * math.sin(0.5 * t)
        s3 = p3.advance(t, s3, de, H)
        sd = dec.advance(t, sd, (de, math.radians(15.0)), H)
        sc = cpl.advance(t, sc, (de, math.radians(15.0)), H)
        assert (sd.z, sd.theta, sd.w, sd.q, sd.de) == (s3.z, s3.theta, s3.w, s3.q, s3.delta)
        gap = max(gap, abs(sc.z - s3.z))
    assert abs(sd.psi) > 1.0 and abs(sd.phi) > 0.01  # it did turn and roll
    assert gap > 0.01  # the coupling does move the vertical plane


# --- the yaw plane as a mirrored vertical plane --------------------------------------------------

def _fly_mirror(v6: Vehicle6, T: float = 30.0) -> dict[str, float]:
    """Fly the 6-DOF plant's yaw plane and plant.Plant(yaw_plane_vehicle(v6)) with the mirrored
    rudder command; the largest differences of the mirrored states."""
    p6 = Plant6(v6, disturbance_scale=0.0, k_prop=False)
    p3 = Plant(yaw_plane_vehicle(v6), disturbance_scale=0.0)
    s6 = p6.initial(0.0, 50.0, 20.0, 0.0, 0.0)
    s3 = p3.initial(0.0, 50.0, 0.0)
    worst: dict[str, float] = {}
    for k in range(int(round(T / H))):
        t = k * H
        dr = 0.1 + 0.3 * math.sin(0.4 * t)
        s6 = p6.advance(t, s6, (0.0, dr), H)
        s3 = p3.advance(t, s3, -dr, H)
        for name, a, b in (("x", s6.x, s3.x), ("y", s6.y, s3.z), ("psi", s6.psi, -s3.theta),
                           ("v", s6.v, s3.w), ("r", s6.r, -s3.q), ("dr", s6.dr, -s3.delta)):
            worst[name] = max(worst.get(name, 0.0), abs(a - b))
        assert (s6.z, s6.theta, s6.phi, s6.w, s6.q, s6.p) == (20.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return worst


def test_yaw_plane_is_the_mirrored_vertical_model() -> None:
    """With what (3) drops removed from the 6-DOF yaw plane (the rudder's sway force, the
    sway-yaw added-mass cross terms) and no roll or heave excitation (W = B, z_G = 0), the yaw
    plane and the mirrored vertical plant agree to rounding (measured: ~1e-16)."""
    iso = _neutral(V6).scaled({"Y_uudr": 0.0, "Y_rdot": 0.0, "N_vdot": 0.0})
    worst = _fly_mirror(iso)
    assert max(worst.values()) < 1e-9, worst


def test_yaw_plane_vehicle_fields() -> None:
    yv = yaw_plane_vehicle(V6)
    assert (yv.I_yy, yv.M_qdot, yv.M_uq, yv.M_uw, yv.M_ww, yv.M_qq, yv.M_uudelta) == (
        V6.I_zz, V6.N_rdot, V6.N_ur, -V6.N_uv, -V6.N_vv, V6.N_rr, V6.N_uudr)
    assert (yv.Z_wdot, yv.Z_uq, yv.Z_uw, yv.Z_ww, yv.Z_qq) == (
        V6.Y_vdot, -V6.Y_ur, V6.Y_uv, V6.Y_vv, -V6.Y_rr)
    assert yv.M_wdot == -V6.N_vdot == V6.vertical.M_wdot  # the axisymmetric hull
    assert yv.W == yv.B and yv.x_G == yv.z_G == 0.0
    assert yv.a_w == yv.a_q == yv.d_amp == 0.0
    assert yv.fin_max_rad == V6.rudder_max_rad and yv.lambda_s == V6.rudder_lambda_s
    assert yv.g_q(yv.u0) == pytest.approx(V6.g_r(V6.vertical.u0))
    # REMUS's yaw plane mirrors its pitch plane except N_r|r| (-94 against M_q|q| = -188)
    assert yv.M_uw == V6.vertical.M_uw and yv.Z_uq == V6.vertical.Z_uq


# --- roll, turn ---------------------------------------------------------------------------------

def _hold_pitch(s: PlantState6) -> float:
    """A pitch-holding elevator command [rad] (positive de pitches the nose down)."""
    return 2.0 * s.theta + 1.0 * s.q


def test_roll_restoring_period_and_decay() -> None:
    """Released at phi = 20 deg it oscillates with 2 pi sqrt((I_xx - K_pdot) / (z_G W - z_B B))
    (1.291 s; measured 1.28-1.30 s: the sway-roll added mass shortens it ~1 %) and decays."""
    vv = V6.vertical
    period = 2.0 * math.pi * math.sqrt((V6.I_xx - V6.K_pdot) / (vv.z_G * vv.W - V6.z_B * vv.B))
    p6 = Plant6(V6, disturbance_scale=0.0, k_prop=False)
    s = p6.initial(0.0, 0.0, 50.0, 0.0, 0.0, phi=math.radians(20.0))
    crossings: list[float] = []
    peaks: list[float] = []
    peak = 0.0
    for k in range(int(8.0 / H)):
        t = k * H
        s2 = p6.advance(t, s, (_hold_pitch(s), 0.0), H)
        peak = max(peak, abs(s2.phi))
        if s.phi > 0.0 >= s2.phi:  # downward zero crossing, interpolated
            crossings.append(t + H * s.phi / (s.phi - s2.phi))
            peaks.append(peak)
            peak = 0.0
        s = s2
    periods = [b - a for a, b in zip(crossings, crossings[1:], strict=False)]
    assert len(periods) >= 4
    for T in periods[:4]:
        assert T == pytest.approx(period, rel=0.03), (T, period)
    assert all(b < a for a, b in zip(peaks, peaks[1:], strict=False)), peaks  # it decays
    assert peaks[3] < 0.6 * math.radians(20.0)


def test_steady_turn_at_fixed_rudder() -> None:
    """dr = +10 deg (N_uudr < 0): a turn to port, r < 0, sway v > 0 (the tail pushed out), a
    steady heel into the turn; measured (k_prop off, pitch held): r = -0.271 rad/s, diameter
    2 U / |r| = 9.35 m (7.0 vehicle lengths of 1.33 m), drift angle 8.7 deg, roll -2.0 deg
    (30 deg: 6.96 m, -2.7 deg). At -10 deg, the mirror image."""
    for sign in (1.0, -1.0):
        p6 = Plant6(V6, disturbance_scale=0.0, k_prop=False)
        s = p6.initial(0.0, 0.0, 50.0, 0.0, 0.0)
        track = []
        for k in range(int(60.0 / H)):
            s = p6.advance(k * H, s, (_hold_pitch(s), sign * math.radians(10.0)), H)
            if k * H >= 30.0:
                track.append((s.x, s.y))
        assert sign * s.r < 0.0 and sign * s.v > 0.0
        U = math.hypot(s.u, s.v)
        D = 2.0 * U / abs(s.r)
        # the track's own diameter: twice the mean distance from its centroid (>1 revolution)
        cx = sum(p[0] for p in track) / len(track)
        cy = sum(p[1] for p in track) / len(track)
        D_track = 2.0 * sum(math.hypot(px - cx, py - cy) for px, py in track) / len(track)
        assert 5.0 < D < 60.0 and D_track == pytest.approx(D, rel=0.05), (D, D_track)
        # heels into the turn (port down turning to port): the CG below the CB swings out
        assert 0.0 < -sign * s.phi < math.radians(10.0)


# --- the current ---------------------------------------------------------------------------------

def test_constant_current_drifts_the_vehicle() -> None:
    """0.2 m/s to 90 deg (east, +y): heading +x the vehicle drifts in +y at 0.2 m/s over ground,
    its water-relative velocity is unaffected, and ground_velocity says so."""
    cur = Current(0.2, 90.0)
    p6 = Plant6(V6, disturbance_scale=0.0, k_prop=False, current=cur)
    s = p6.initial(0.0, 0.0, 50.0, 0.0, 0.0)
    for k in range(int(10.0 / H)):
        s = p6.advance(k * H, s, (_hold_pitch(s), 0.0), H)
    assert s.y == pytest.approx(2.0, abs=1e-9) and s.v == s.psi == s.phi == 0.0
    ug, vg, wg = p6.ground_velocity(10.0, s)
    assert vg == pytest.approx(0.2, abs=1e-12) and ug == s.u and wg == pytest.approx(s.w)
    # heading east with the current: 0.2 m/s more over ground
    s = p6.initial(0.0, 0.0, 50.0, 0.0, math.pi / 2)
    assert p6.ground_velocity(0.0, s)[0] == pytest.approx(s.u + 0.2, abs=1e-12)
    assert Plant6(V6).ground_velocity(0.0, s) == (s.u, s.v, s.w)


def test_current_random_walk_is_deterministic_and_bounded() -> None:
    a = Current(0.1, 45.0, walk_sd_m_s=0.05, walk_tau_s=10.0, seed=7)
    b = Current(0.1, 45.0, walk_sd_m_s=0.05, walk_tau_s=10.0, seed=7)
    c = Current(0.1, 45.0, walk_sd_m_s=0.05, walk_tau_s=10.0, seed=8)
    ts = [0.37 * i for i in range(30000)]  # ~11000 s
    va = [a.velocity_ned(t) for t in ts]
    vb = [b.velocity_ned(t) for t in reversed(ts)][::-1]  # asked in another order
    assert va == vb and va != [c.velocity_ned(t) for t in ts]
    base = (0.1 * math.cos(math.radians(45.0)), 0.1 * math.sin(math.radians(45.0)))
    bound = a.walk_bound
    assert bound == pytest.approx(0.15)
    assert all(abs(v[0] - base[0]) <= bound + 1e-12 and abs(v[1] - base[1]) <= bound + 1e-12
               and v[2] == 0.0 for v in va)
    assert max(abs(v[0] - base[0]) for v in va) > 0.5 * bound  # it does walk
    # continuous (linear between knots): a small step in t moves it little
    assert max(math.dist(a.velocity_ned(t), a.velocity_ned(t + 1e-6)) for t in ts[:500]) < 1e-6
    # the plant with a walking current runs and is reproducible
    runs = []
    for cur in (a, b):
        p6 = Plant6(V6, disturbance_scale=0.0, current=cur)
        s = p6.initial(0.0, 0.0, 50.0, 0.0, 0.0)
        for k in range(400):
            s = p6.advance(k * H, s, (_hold_pitch(s), 0.05), H)
        runs.append(s)
    assert runs[0] == runs[1]


@pytest.mark.parametrize("kw, what", [
    ({"speed_m_s": -0.1}, "negative"),
    ({"speed_m_s": math.nan}, "finite"),
    ({"speed_m_s": 6.0}, "above"),
    ({"direction_deg": math.inf}, "finite"),
    ({"walk_sd_m_s": -1.0}, "negative"),
    ({"walk_tau_s": 0.0}, "positive"),
    ({"speed_m_s": 4.9, "walk_sd_m_s": 0.1}, "exceed"),
    ({"seed": 1.5}, "integer"),
    ({"speed_m_s": True}, "finite"),
])
def test_bad_current_is_one_line(kw: dict, what: str) -> None:
    with pytest.raises(PlantError, match=what) as e:
        Current(**kw)
    assert isinstance(e.value, ValueError) and "\n" not in str(e.value)


# --- fins ----------------------------------------------------------------------------------------

def test_fin_pairs_lag_limit_and_servo_line() -> None:
    p6 = Plant6(V6, disturbance_scale=0.0)
    s = p6.initial(0.0, 0.0, 50.0, 0.0, 0.0)
    # the limits: each pair to its own
    assert p6.clamp_command((1.0, -1.0)) == (V6.vertical.fin_max_rad, -V6.rudder_max_rad)
    assert p6.clamp_command((math.nan, math.inf)) == (0.0, 0.0)
    # the lag: after one time constant 1 - 1/e of the step
    for k in range(20):
        s = p6.advance(k * H, s, (0.1, -0.2), H)
    assert s.de == pytest.approx(0.1 * (1 - math.exp(-1.0)), rel=1e-6)
    assert s.dr == pytest.approx(-0.2 * (1 - math.exp(-1.0)), rel=1e-6)
    # an external servo on the rudder only: the rudder ends where it reported, the elevator lags
    s2 = p6.advance(0.1, s, (0.1, -0.2), H, fin_end=(None, 0.05))
    assert s2.dr == 0.05 and 0.0 < s2.de - s.de < 0.01
    # a rate limit
    slow = Plant6(V6, disturbance_scale=0.0, fin_rate_limit=0.5)
    s = slow.initial(0.0, 0.0, 50.0, 0.0, 0.0)
    s = slow.advance(0.0, s, (0.5, 0.5), 0.1)
    assert s.de == pytest.approx(0.05) and s.dr == pytest.approx(0.05)


# --- bad inputs ----------------------------------------------------------------------------------

@pytest.mark.parametrize("kw", [
    {"x": math.nan}, {"y": math.inf}, {"z": -1.0}, {"theta": 2.0}, {"psi": math.nan},
    {"phi": -math.inf}, {"w": 10.0}, {"q": math.nan},
])
def test_bad_initial_state_is_one_line(kw: dict) -> None:
    args = {"x": 0.0, "y": 0.0, "z": 10.0, "theta": 0.0, "psi": 0.0} | kw
    with pytest.raises(PlantError) as e:
        Plant6(V6).initial(**args)
    assert next(iter(kw)) in str(e.value) and "\n" not in str(e.value)


def test_bad_plant_options() -> None:
    for kw in ({"fin_rate_limit": 0.0}, {"disturbance_scale": -1.0}, {"max_substep": 0.0},
               {"current": 0.2}):
        with pytest.raises(PlantError):
            Plant6(V6, **kw)
    with pytest.raises(PlantError, match="dt"):
        Plant6(V6).advance(0.0, Plant6(V6).initial(0, 0, 10, 0, 0), (0.0, 0.0), 0.0)


def test_diverging_dynamics_raise_plant_error() -> None:
    p6 = Plant6(V6)
    s = p6.initial(0.0, 0.0, 10.0, 0.0, 0.0)._replace(v=1e200, r=1e200)
    with pytest.raises(PlantError, match="diverged") as e:
        for k in range(10):
            s = p6.advance(k * H, s, (0.0, 0.0), H)
    assert "\n" not in str(e.value)
    # negative sway damping (a sign error in a file): a finite-time blow-up, caught
    bad = Plant6(V6.scaled({"Y_vv": -1e3, "N_vv": -1e3}), disturbance_scale=0.0)
    s = bad.initial(0.0, 0.0, 50.0, 0.0, 0.0)
    with pytest.raises(PlantError, match="diverged"):
        for k in range(int(60.0 / H)):
            s = bad.advance(k * H, s, (0.0, 0.3), H)


# --- the coefficient file ------------------------------------------------------------------------

def _with(key: str, value: str) -> str:
    """The packaged 6-DOF file with ``key``'s value replaced."""
    new, n = re.subn(rf"(?m)^({re.escape(key)}\s*=\s*{{\s*value\s*=\s*)[^,]+", rf"\g<1>{value}",
                     SRC6, count=1)
    assert n == 1, key
    return new


def test_the_packaged_6dof_vehicle() -> None:
    assert V6.vertical.m == 30.48 and V6.I_xx == 0.177 and V6.N_uudr == -6.15
    assert V6.rudder_max_rad == pytest.approx(math.radians(30.0)) and V6.rudder_lambda_s == 0.1
    assert V6.g_r(V6.vertical.u0) < 0
    s = V6.scaled({"I_xx": 2.0, "m": 1.1})
    assert s.I_xx == 2 * V6.I_xx and s.vertical.m == pytest.approx(1.1 * V6.vertical.m)
    with pytest.raises(VehicleError, match="cannot scale"):
        V6.scaled({"I_yyy": 2.0})
    # positive definite but near-singular: det 13.3 < 0.1 of the diagonal's product 135.8
    with pytest.raises(VehicleError, match="near-singular") as e:
        V6.scaled({"Y_rdot": 22.0 / 1.93, "N_vdot": 22.0 / 1.93})
    assert e.value.field == "N_vdot"
    with pytest.raises(VehicleError, match="g_r"):
        V6.scaled({"N_uudr": -1.0})


@pytest.mark.parametrize("key, value, field", [
    ("I_xx", "-0.1", "I_xx"),
    ("K_pdot", "1.0", "K_pdot"),  # I_xx - K_pdot < 0
    ("N_rdot", "3.45", "N_rdot"),  # I_zz - N_rdot = 0
    ("Y_vdot", "31.0", "Y_vdot"),
    ("N_vdot", "200.0", "N_vdot"),  # the lateral mass matrix not positive definite
    ("N_uudr", "6.15", "N_uudr"),  # g_r > 0
    ("rudder_max_deg", "91.0", "rudder_max_deg"),
    ("rudder_lambda_s", "-0.1", "rudder_lambda_s"),
    ("Y_vv", "nan", "Y_vv"),
    ("Y_vv", '"big"', "Y_vv"),
    ("K_prop", "true", "K_prop"),
])
def test_bad_6dof_coefficient_names_the_key(tmp_path: Path, key: str, value: str,
                                            field: str) -> None:
    f = tmp_path / "v6.toml"
    f.write_text(_with(key, value))
    with pytest.raises(VehicleError) as e:
        load_vehicle6(f)
    msg = str(e.value)
    assert re.search(rf"\b{re.escape(field)}\b", msg) and str(f) in msg and "\n" not in msg, msg


@pytest.mark.parametrize("text, what", [
    ("[coefficients]\nI_xx = { value = 0.177 }\n", "missing"),
    (SRC6 + "\n[extra]\nfoo = { value = 1.0 }\n", "unknown key 'extra'"),
    (SRC6.replace("I_zz =", "I_zzz ="), "I_zzz"),
    (SRC6.replace('unit = "kg",         desc = "added mass in sway"', 'unit = "kg", vaule = 3'),
     "vaule"),
    (SRC6.replace('name = "REMUS 100 lateral (Prestero 2001)"', "name = 3"), "name"),
    (SRC6.replace("[propeller]\nK_prop = {", "[propeller]\nK_prop = 3\nX = {"), "K_prop"),
    ("not toml ===", "not valid TOML"),
])
def test_malformed_6dof_file_is_one_line(tmp_path: Path, text: str, what: str) -> None:
    f = tmp_path / "v6.toml"
    f.write_text(text)
    with pytest.raises(VehicleError, match=re.escape(what)) as e:
        load_vehicle6(f)
    assert "\n" not in str(e.value)


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(VehicleError, match="cannot read"):
        load_vehicle6(tmp_path / "nope.toml")
    with pytest.raises(VehicleError, match="cannot read"):
        load_vehicle6(None, tmp_path / "nope.toml")
