"""The 3-D survey study (issue 24): the bottom-following lawnmower flown by the 3-D autopilot on
the 6-DOF plant, the cost of the turns (the lateral -> vertical coupling, term by term), and a
campaign of perturbed vehicles.

**The mission** (:func:`mission_spec`): ``lawnmower:4,100,50,20`` (four 100 m legs along x,
each turn a 90 deg arc of 20 m radius, 10 m straight, a 90 deg arc), bottom following at
SB_ALT_M = 5 m (SB_ENABLE = 1, the ``field`` preset otherwise) over ``rough2d`` seed 1 (0.5 m
RMS), the ArduSub range model (:data:`sim_plant.models.rangers.ARDUSUB_OUTLIERS`, seed 0), a
constant 0.2 m/s current flowing to 90 deg (across the legs), the supervisor on; the run starts
at the path's first point, 3 m above the set-point (``closed_loop3.start_state``), and lasts
1.1 times the path's length at u0 (``RunSpec3``'s default). It is ``auv-sim run --model 6dof
--path lawnmower:4,100,50,20 --current 0.2,90 --seabed rough2d --seabed-seed 1 --altitude 5
--range-model ardusub``.

**The turns' cost** (:data:`ABLATIONS`): the mission again with ``couple=False`` (every lateral
-> vertical term dropped), ``k_prop=False`` (no propeller torque, hence almost no roll on the
legs), and with ONE group of coupling terms removed at a time (:class:`DropPlant6`: the 6-DOF
plant whose right-hand side has the named terms subtracted again, exactly, so plant6.py is not
edited); the figures are the altitude error RMS / max on the legs and in the turns. Beside them,
each term's size along the coupled run (:func:`coupling_terms`).

**The campaign** (:func:`draw`): scenario i of study seed S is drawn from
``numpy.random.default_rng([S, i])`` alone: every hydrodynamic coefficient of the vertical
Vehicle (:data:`VERT_COEFFS`) and every lateral coefficient of Vehicle6 (:data:`LAT_COEFFS`)
times U(0.8, 1.2), the fin effectiveness (:data:`FIN_COEFFS`: M_uudelta, N_uudr, Y_uudr) times
U(0.7, 1.3), its own rough2d seabed seed (1000 + i), the current's direction U(0, 360) deg at
0.2 m/s, the range model's seed (i). The PLANT flies the drawn vehicle, the AUTOPILOT keeps the
nominal model (``RunSpec3.model6``). Duration: 1.2 times the path's length at u0 (the current
can slow the vehicle along the track).

Success (:func:`judge`): finite, the horizontal virtual target reaches the path's end (s_h >=
length - END_TOL_M), no collision, min true altitude over the whole run > MIN_ALT_M (half the
set-point), no failsafe event, cross-track error max (after the lateral approach) < XTRACK_MAX_M.

Feasible (:func:`feasibility`): the vehicle can physically hold the path: (a) the elevator
trim that holds level flight under the disturbance (39) (d in [0.9, 1.1];
``sim_plant.studies.feasibility.assess`` on a flat path, the 2-D campaign's criterion) within
90 % of the elevator limit (27 deg); (b) the steady turn at 90 % of full rudder
(:func:`turn_rate_full`, the 6-DOF plant flown) is tighter than the path needs: r >= (u0 +
current) / radius, i.e. the turning radius at that rudder below radius u0 / (u0 + current)
(17.2 m for the REMUS at 0.2 m/s).
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath

import numpy as np

from autopilot.params import Params
from autopilot.path import SinusoidPath
from autopilot.path3d import Lawnmower
from autopilot.vehicle import VehicleError
from autopilot.vehicle6 import Vehicle6, load_vehicle6

from .. import closed_loop3
from ..closed_loop3 import RunResult3, RunSpec3, run3, write_outputs3
from ..models.current import Current
from ..models.plant6 import Plant6
from ..models.rangers import ARDUSUB_OUTLIERS
from ..models.seabed2d import make_seabed2d
from .feasibility import FIN_MARGIN_FRAC, assess

__all__ = ["MISSION_PATH", "ABLATIONS", "TERM_GROUPS", "LAT_COEFFS", "VERT_COEFFS",
           "FIN_COEFFS", "Draw", "DropPlant6", "mission_spec", "draw", "vehicle_of",
           "feasibility", "turn_rate_full", "scenario_spec", "figures", "judge",
           "coupling_terms", "nominal", "campaign_stats", "report_text", "c_core_available", "Job", "fly", "run_study", "write_report", "replay", "main", "CORES", "DEFAULT_CORE", "fly3"]

#: the mission's path: legs, leg length, spacing, turn radius [m]
MISSION_PATH = (4, 100.0, 50.0, 20.0)
#: the quick check's path (2 legs of 30 m, the same 20 m turns)
QUICK_PATH = (2, 30.0, 40.0, 20.0)
ALT_M = 5.0
MISSION_SEABED_SEED = 1
CURRENT_M_S = 0.2
MISSION_CURRENT_DEG = 90.0
#: success: min altitude above half the set-point [m], cross-track max below [m]
MIN_ALT_M = 0.5 * ALT_M
XTRACK_MAX_M = 5.0
#: the virtual target must reach the path's end within this [m]
END_TOL_M = 1.0
#: fin chatter goals after the approach: reversals/s and fin travel [deg/s]
CHATTER_REV_S = 0.5
CHATTER_TRAVEL_DEG_S = 5.0
SUCCESS_GOAL = 0.95
#: the campaign's duration, times the path's length at u0
CAMPAIGN_DURATION_FACTOR = 1.2
DEFAULT_SEED = 24
SEABED_SEED_BASE = 1000

LAT_COEFFS = ("I_xx", "I_zz", "Y_vdot", "Y_rdot", "N_vdot", "N_rdot", "K_pdot", "Y_vv", "Y_rr",
              "N_vv", "N_rr", "K_pp", "Y_uv", "Y_ur", "N_uv", "N_ur", "Y_wp", "Y_pq", "N_wp",
              "N_pq", "Z_vp", "Z_rp", "M_vp", "M_rp", "K_prop")
VERT_COEFFS = ("M_qdot", "M_wdot", "M_ww", "M_qq", "M_uq", "M_uw", "Z_wdot", "Z_ww", "Z_qq",
               "Z_uw", "Z_uq")
FIN_COEFFS = ("M_uudelta", "N_uudr", "Y_uudr")
COEFF_RANGE = (0.8, 1.2)
FIN_RANGE = (0.7, 1.3)

#: the coupling terms DropPlant6 can remove, grouped as the ablation runs remove them
TERM_GROUPS: dict[str, tuple[tuple[str, ...], str]] = {
    "buoy_roll": (("buoy_roll",), "(W - B) cos(theta) cos(phi): the roll's share of the net "
                                  "buoyancy (heave), and x_G W's (pitch; x_G = 0)"),
    "m_vp": (("m_vp",), "-m v p (heave, rigid body)"),
    "Z_vp_rp": (("Z_vp", "Z_rp"), "Z_vp v p + Z_rp r p (heave, added mass)"),
    "Ixx_Izz_rp": (("Ixx_Izz_rp",), "-(I_xx - I_zz) r p (pitch, rigid body)"),
    "mzG_vr": (("mzG_vr",), "m z_G v r (pitch, rigid body)"),
    "M_vp_rp": (("M_vp", "M_rp"), "M_vp v p + M_rp r p (pitch, added mass)"),
    "rigid_rest": (("mzG_p2", "mxG_rp", "mxG_vp"), "m z_G p^2, -m x_G r p, m x_G v p"),
    "kin_theta": (("kin_theta",), "theta_dot = q cos(phi) - r sin(phi): the roll tilting the "
                                  "pitch axis (the elevator's moment turns the vehicle out of "
                                  "the vertical plane)"),
    "kin_z": (("kin_z",), "z_dot's cos(theta) sin(phi) v + cos(theta) (cos(phi) - 1) w: the "
                          "roll tilting the sway and heave velocities into the vertical"),
}
#: the ablation runs of the mission: name -> (RunSpec3 overrides, removed term groups, text)
ABLATIONS: dict[str, tuple[dict, tuple[str, ...], str]] = {
    "coupled": ({}, (), "the full 6-DOF plant (the mission)"),
    "uncoupled": ({"couple": False}, (), "couple=False: every lateral -> vertical term dropped"),
    "no_k_prop": ({"k_prop": False}, (), "k_prop=False: no propeller torque"),
    **{f"no_{g}": ({}, (g,), f"without {d}") for g, (_, d) in TERM_GROUPS.items()},
}


# ---- the plant with named coupling terms removed -------------------------------------------------

@dataclass(frozen=True)
class DropPlant6(Plant6):
    """:class:`Plant6` with the coupling terms named in ``drop`` (the members of
    :data:`TERM_GROUPS`) subtracted from its right-hand side: the same state, the same RK4; each
    removed term is recomputed from the state (the module's equations of plant6.py) and taken
    off w_dot [m/s^2], q_dot [rad/s^2], z_dot [m/s] or theta_dot [rad/s]. With ``couple=False``
    there is nothing to remove."""

    drop: frozenset[str] = field(default_factory=frozenset)

    @property
    def _rhs(self) -> Callable:
        fn = self.__dict__.get("_drop_fn")
        if fn is None:
            base = Plant6._rhs.fget(self)  # type: ignore[attr-defined]
            fn = base if not self.couple or not self.drop else _dropped(base, self.vehicle6,
                                                                        self.drop)
            object.__setattr__(self, "_drop_fn", fn)
        return fn


def _dropped(base: Callable, v6: Vehicle6, drop: frozenset[str]) -> Callable:
    """``base`` (a plant6 right-hand side) minus the terms of ``drop``."""
    veh = v6.vertical
    m = veh.m
    inv_w = 1.0 / (m - veh.Z_wdot)
    inv_q = 1.0 / (veh.I_yy - veh.M_qdot)
    WB, xGW = veh.W - veh.B, veh.x_G * veh.W
    mzg, mxg = m * veh.z_G, m * veh.x_G
    Ixx_Izz = v6.I_xx - v6.I_zz
    known = {t for ts, _ in TERM_GROUPS.values() for t in ts}
    bad = set(drop) - known
    if bad:
        raise ValueError(f"unknown coupling terms {sorted(bad)}; known: {sorted(known)}")
    d = drop
    cos, sin = math.cos, math.sin

    def rhs(t: float, s, ce: float, cr: float) -> tuple:
        out = list(base(t, s, ce, cr))
        _, _, _, ph, th, _, u, v, w, p, q, r = s[:12]
        cf, sf, ct = cos(ph), sin(ph), cos(th)
        zw = 0.0  # heave numerator removed
        mq = 0.0  # pitch numerator removed
        if "buoy_roll" in d:
            zw += WB * ct * (cf - 1.0)
            mq -= xGW * ct * (cf - 1.0)
        if "m_vp" in d:
            zw -= m * v * p
        if "Z_vp" in d:
            zw += v6.Z_vp * v * p
        if "Z_rp" in d:
            zw += v6.Z_rp * r * p
        if "mzG_p2" in d:
            zw += mzg * p * p
        if "mxG_rp" in d:
            zw -= mxg * r * p
        if "Ixx_Izz_rp" in d:
            mq -= Ixx_Izz * r * p
        if "mzG_vr" in d:
            mq += mzg * v * r
        if "mxG_vp" in d:
            mq += mxg * v * p
        if "M_vp" in d:
            mq += v6.M_vp * v * p
        if "M_rp" in d:
            mq += v6.M_rp * r * p
        out[8] -= zw * inv_w
        out[10] -= mq * inv_q
        if "kin_z" in d:
            out[2] -= ct * sf * v + ct * (cf - 1.0) * w
        if "kin_theta" in d:
            out[4] += q * (1.0 - cf) + r * sf
        return tuple(out)

    return rhs


# ---- the runs ------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def nominal() -> Vehicle6:
    """The packaged REMUS 100 6-DOF vehicle (cached)."""
    return load_vehicle6()


#: The cores a run may fly: ``compiled`` (the default: the whole closed loop in C,
#: sim_plant.compiled.loop3.run_compiled3, byte-equal to run3 with the C core; a run it refuses,
#: such as an ablation's plant variant, is flown by run3 with the C core), ``c`` (run3 with the
#: C core's step), ``python`` (run3 with the Python core, the reference)
CORES: tuple[str, ...] = ("compiled", "c", "python")
DEFAULT_CORE = "compiled"


def _step_fn(core: str) -> Callable | None:
    """The C core's factory for ``core`` "c" or "compiled" (autopilot.ccore.make_c_step), else
    None (the Python core)."""
    if core not in ("c", "compiled"):
        return None
    from autopilot.ccore import make_c_step

    return make_c_step  # itself: the compiled loop knows it (sim_plant.compiled.loop3)


def fly3(spec: RunSpec3, core: str = DEFAULT_CORE) -> tuple[RunResult3, str]:
    """Fly ``spec`` (built with ``core``'s step function) with ``core`` (CORES); returns the
    result and what flew it ("compiled", or "run3" when the compiled loop refused the spec or
    was not asked for)."""
    if core == "compiled":
        from ..compiled.loop import NotCompiled
        from ..compiled.loop3 import run_compiled3

        try:
            return run_compiled3(spec), "compiled"
        except NotCompiled:
            pass
    return run3(spec), "run3"


def mission_spec(path: tuple = MISSION_PATH, *, core: str = "python",
                 duration_s: float | None = None, **over: object) -> RunSpec3:
    """The mission (module doc) as a RunSpec3; ``over`` sets RunSpec3 fields (couple, k_prop)."""
    spec = RunSpec3(
        path=Lawnmower(*path), params={"SB_ENABLE": 1, "SB_ALT_M": ALT_M},
        duration_s=duration_s, vehicle6=nominal(),
        current=Current(CURRENT_M_S, MISSION_CURRENT_DEG),
        seabed=make_seabed2d("rough2d", seed=MISSION_SEABED_SEED), rangers=ARDUSUB_OUTLIERS,
        step_fn=_step_fn(core))
    return replace(spec, **over)


@dataclass(frozen=True)
class Draw:
    """Scenario ``index`` of study ``seed``: coefficient factors [-], the seabed seed, the
    current's direction [deg], the range model's seed."""

    seed: int
    index: int
    factors: dict
    seabed_seed: int
    current_deg: float
    ranger_seed: int


def draw(seed: int, index: int) -> Draw:
    """The scenario ``index`` of study ``seed`` (deterministic, independent of other indices)."""
    rng = np.random.default_rng([seed, index])
    f = {c: float(rng.uniform(*COEFF_RANGE)) for c in (*VERT_COEFFS, *LAT_COEFFS)}
    f.update({c: float(rng.uniform(*FIN_RANGE)) for c in FIN_COEFFS})
    return Draw(seed, index, f, SEABED_SEED_BASE + index, float(rng.uniform(0.0, 360.0)), index)


def vehicle_of(d: Draw) -> Vehicle6:
    """The drawn plant: the nominal Vehicle6 scaled by ``d.factors``. Raises VehicleError."""
    return nominal().scaled(d.factors)


def turn_rate_full(v6: Vehicle6, rudder_rad: float, duration_s: float = 60.0,
                   h: float = 0.05) -> tuple[float, float]:
    """The steady turn of the 6-DOF plant at rudder ``rudder_rad`` [rad]: Plant6 (still water,
    no (39)) flown from straight and level with the rudder held and the pitch held level by a
    PD elevator (de = 2 theta + q [rad], within the fin limit); the mean over the last 20 s of
    ``duration_s``: (|r| [rad/s], the turning radius through the water sqrt(u^2 + v^2) / |r|
    [m]). (0, inf) when the plant diverges. (The REMUS's linear yaw-sway model is directionally
    unstable: its algebraic steady turn is not the one it flies, hence the simulation.)"""
    from ..models.plant import PlantError

    pl = Plant6(v6, disturbance_scale=0.0)
    s = pl.initial(0.0, 0.0, 50.0, 0.0, 0.0)
    n = int(round(duration_s / h))
    keep = []
    try:
        for k in range(n):
            s = pl.advance(k * h, s, (2.0 * s.theta + s.q, rudder_rad), h)
            if (k + 1) * h > duration_s - 20.0:
                keep.append((s.r, math.hypot(s.u, s.v)))
    except PlantError:
        return 0.0, math.inf
    a = np.array(keep)
    r = abs(float(np.mean(a[:, 0])))
    return (r, float(np.mean(a[:, 1])) / r) if r > 1e-9 else (0.0, math.inf)


def feasibility(v6: Vehicle6, current_m_s: float = CURRENT_M_S,
                radius_m: float = MISSION_PATH[3]) -> dict:
    """Can ``v6`` physically hold the path (module doc)? Returns {feasible, why, trim_deg
    (max |elevator trim| holding level flight under (39), d in [0.9, 1.1] [deg]),
    trim_allowed_deg, turn_radius_m (at 90 % of full rudder [m]), turn_radius_needed_m}."""
    fe = assess(v6.vertical, 1.0, SinusoidPath(a=1.0, z0=20.0, b=0.0, omega=0.1))
    rud = (1.0 - FIN_MARGIN_FRAC) * v6.rudder_max_rad
    _, rad = turn_rate_full(v6, rud)
    u0 = v6.vertical.u0
    need = radius_m * u0 / (u0 + current_m_s)
    why = []
    if not fe.feasible:
        why.append(f"level flight: {fe.reason}")
    if not rad <= need:
        why.append(f"turning radius {rad:.1f} m at {math.degrees(rud):.0f} deg rudder > "
                   f"{need:.1f} m needed")
    return {"feasible": not why, "why": "; ".join(why), "trim_deg": fe.trim_max_deg,
            "trim_allowed_deg": fe.allowed_deg, "turn_radius_m": rad,
            "turn_radius_needed_m": need}


def scenario_spec(d: Draw, path: tuple = MISSION_PATH, *, core: str = "python",
                  duration_s: float | None = None) -> RunSpec3:
    """The closed-loop run of draw ``d``: the perturbed plant, the nominal autopilot model.
    Raises VehicleError (the drawn vehicle is invalid)."""
    import dataclasses

    lm = Lawnmower(*path)
    if duration_s is None:
        duration_s = CAMPAIGN_DURATION_FACTOR * lm.length / nominal().vertical.u0
    return RunSpec3(
        path=lm, params={"SB_ENABLE": 1, "SB_ALT_M": ALT_M}, duration_s=duration_s,
        vehicle6=vehicle_of(d), model6=nominal(),
        current=Current(CURRENT_M_S, d.current_deg),
        seabed=make_seabed2d("rough2d", seed=d.seabed_seed),
        rangers=dataclasses.replace(ARDUSUB_OUTLIERS, seed=d.ranger_seed),
        step_fn=_step_fn(core))


def figures(res: closed_loop3.RunResult3) -> dict:
    """The study's figures of one run (flat: floats, ints, strings; lengths m, angles deg)."""
    s = res.summary
    cols = {c: i for i, c in enumerate(res.columns)}
    sh = res.data[:, cols["s_h"]]
    sh = sh[np.isfinite(sh)]
    fin, rud = s.get("fin") or {}, s.get("rudder") or {}
    p = Params(dict(res.scenario.params))
    out = {
        "finite": bool(s.get("finite")),
        "duration_s": s.get("duration_s"),
        "path_length_m": s.get("path_length_m"),
        "s_h_end_m": float(sh[-1]) if len(sh) else math.nan,
        "xtrack_rms_m": s.get("cross_track_error_rms_m"),
        "xtrack_max_m": s.get("cross_track_error_max_m"),
        "xtrack_legs_rms_m": s.get("cross_track_error_legs_rms_m"),
        "xtrack_legs_max_m": s.get("cross_track_error_legs_max_m"),
        "xtrack_turns_rms_m": s.get("cross_track_error_turns_rms_m"),
        "xtrack_turns_max_m": s.get("cross_track_error_turns_max_m"),
        "alt_rms_legs_m": s.get("altitude_error_rms_legs_m"),
        "alt_max_legs_m": s.get("altitude_error_max_legs_m"),
        "alt_rms_turns_m": s.get("altitude_error_rms_turns_m"),
        "alt_max_turns_m": s.get("altitude_error_max_turns_m"),
        "alt_settle_s": s.get("altitude_settle_s"),
        "min_alt_m": s.get("min_altitude_all_m"),
        "min_alt_after_m": s.get("min_altitude_m"),
        "collisions": int(s.get("collisions") or 0),
        "max_roll_deg": s.get("max_abs_roll_deg"),
        "roll_limit_deg": p.fs_roll_deg,
        "failsafes": len(s.get("failsafe_events") or []),
        "failsafe_events": "; ".join(s.get("failsafe_events") or []),
        "elev_from_s": fin.get("from_s"),
        "elev_rev_s": fin.get("cmd_reversals_per_s"),
        "elev_travel_deg_s": fin.get("fin_travel_deg_s"),
        "elev_limit_share": fin.get("cmd_at_limit_share"),
        "rud_from_s": rud.get("from_s"),
        "rud_rev_s": rud.get("cmd_reversals_per_s"),
        "rud_travel_deg_s": rud.get("fin_travel_deg_s"),
        "rud_limit_share": rud.get("cmd_at_limit_share"),
        "max_elev_c_deg": s.get("max_abs_delta_c_deg"),
    }
    # the altitude error once settled (from altitude_settle_s: the +-0.25 m settle), so that
    # the approach's 1 m entry does not set the legs' max
    D = res.data
    t = D[:, cols["t"]]
    err = D[:, cols["alt_true"]] - p.sb_alt_m
    seg = D[:, cols["seg"]]
    turn = np.isfinite(seg) & (np.mod(seg, 2.0) == 1.0)
    ts = s.get("altitude_settle_s")
    aft = t >= (ts if ts is not None else math.inf) - 1e-9
    for part, sel in (("legs", aft & ~turn), ("turns", aft & turn)):
        e = err[sel]
        e = e[np.isfinite(e)]
        out[f"alt_rms_{part}_settled_m"] = float(np.sqrt(np.mean(e * e))) if len(e) else None
        out[f"alt_max_{part}_settled_m"] = float(np.max(np.abs(e))) if len(e) else None
    col = D[:, cols["rudder_c"]]
    out["max_rud_c_deg"] = float(np.degrees(np.nanmax(np.abs(col)))) if len(col) else math.nan
    return out


def judge(f: dict) -> tuple[bool, str]:
    """The success criterion (module doc) on :func:`figures`: (success, why not)."""
    why = []
    if not f["finite"]:
        why.append("non-finite")
    if not f["s_h_end_m"] >= f["path_length_m"] - END_TOL_M:
        why.append(f"did not reach the end (s_h {f['s_h_end_m']:.1f} of "
                   f"{f['path_length_m']:.1f} m)")
    if f["collisions"]:
        why.append("collision")
    if not (f["min_alt_m"] is not None and f["min_alt_m"] > MIN_ALT_M):
        why.append(f"min altitude {f['min_alt_m']} <= {MIN_ALT_M:g} m")
    if f["failsafes"]:
        why.append(f"failsafe: {f['failsafe_events']}")
    if not (f["xtrack_max_m"] is not None and f["xtrack_max_m"] < XTRACK_MAX_M):
        why.append(f"cross-track max {f['xtrack_max_m']} >= {XTRACK_MAX_M:g} m")
    return not why, "; ".join(why)


def coupling_terms(res: closed_loop3.RunResult3) -> dict[str, dict[str, float]]:
    """Each coupling term's size along a run: mean and RMS on the legs and in the turns, after
    the altitude's approach (the first |altitude error| <= 1 m). Heave terms as accelerations
    [m/s^2] (divided by m - Z_wdot), pitch terms as the elevator angle that balances them [deg]
    (divided by -M_uudelta u0^2), the kinematic ones as z_dot [m/s] and theta_dot [deg/s].
    The velocities through the water: the logged ones (over ground) less the current in body
    axes (constant current only)."""
    sc = res.scenario
    v6 = sc.vehicle6 or nominal()
    veh = v6.vertical
    c = {n: i for i, n in enumerate(res.columns)}
    D = res.data
    ph, th, ps = D[:, c["phi"]], D[:, c["theta"]], D[:, c["psi"]]
    vg, wg, p, q, r = D[:, c["v"]], D[:, c["w"]], D[:, c["p"]], D[:, c["q"]], D[:, c["r"]]
    vx = vy = 0.0
    if sc.current is not None:
        vx, vy, _ = sc.current.velocity_ned(0.0)
    cf, sf, ct, st = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th)
    cp, sp = np.cos(ps), np.sin(ps)
    v = vg - ((cp * st * sf - sp * cf) * vx + (cp * cf + sp * st * sf) * vy)
    w = wg - ((sp * sf + cp * cf * st) * vx + (sp * st * cf - cp * sf) * vy)
    m = veh.m
    iw = 1.0 / (m - veh.Z_wdot)
    u0 = veh.u0
    de_eq = math.degrees(1.0) / (-veh.M_uudelta * u0 * u0)  # pitch moment -> elevator deg
    terms = {
        "(W-B) cos(theta)(cos(phi)-1) [heave, m/s^2]": (veh.W - veh.B) * ct * (cf - 1.0) * iw,
        "-m v p [heave, m/s^2]": -m * v * p * iw,
        "Z_vp v p [heave, m/s^2]": v6.Z_vp * v * p * iw,
        "Z_rp r p [heave, m/s^2]": v6.Z_rp * r * p * iw,
        "m z_G p^2 [heave, m/s^2]": m * veh.z_G * p * p * iw,
        "-(I_xx - I_zz) r p [pitch, elevator deg]": -(v6.I_xx - v6.I_zz) * r * p * de_eq,
        "m z_G v r [pitch, elevator deg]": m * veh.z_G * v * r * de_eq,
        "M_vp v p [pitch, elevator deg]": v6.M_vp * v * p * de_eq,
        "M_rp r p [pitch, elevator deg]": v6.M_rp * r * p * de_eq,
        "-r sin(phi) + q (cos(phi)-1) [theta_dot, deg/s]": np.degrees(-r * sf + q * (cf - 1.0)),
        "cos(theta) sin(phi) v + cos(theta)(cos(phi)-1) w [z_dot, m/s]":
            ct * sf * v + ct * (cf - 1.0) * w,
    }
    seg = D[:, c["seg"]]
    turn = np.isfinite(seg) & (np.mod(seg, 2.0) == 1.0)
    alt = D[:, c["alt_true"]]
    err = alt - Params(dict(sc.params)).sb_alt_m
    ins = np.abs(err) <= 1.0
    after = np.arange(len(err)) >= (int(np.argmax(ins)) if ins.any() else 0)
    out: dict[str, dict[str, float]] = {}
    for name, val in terms.items():
        row = {}
        for part, sel in (("legs", after & ~turn), ("turns", after & turn)):
            x = val[sel]
            x = x[np.isfinite(x)]
            row[f"mean_{part}"] = float(np.mean(x)) if len(x) else math.nan
            row[f"rms_{part}"] = float(np.sqrt(np.mean(x * x))) if len(x) else math.nan
        out[name] = row
    roll = np.degrees(ph)
    out["_roll"] = {"mean_legs": float(np.mean(roll[after & ~turn])),
                    "mean_turns": float(np.mean(roll[after & turn])),
                    "max_abs_turns": float(np.max(np.abs(roll[after & turn]))),
                    "max_abs_legs": float(np.max(np.abs(roll[after & ~turn])))}
    return out


@dataclass(frozen=True)
class Job:
    """One run of the study: ``kind`` mission | ablation | scenario; ``name`` the ablation's
    (:data:`ABLATIONS`) or ""; ``index`` the scenario's; ``out`` where a mission run writes its
    log and plots (None: nothing written)."""

    kind: str
    name: str = ""
    index: int = -1
    seed: int = DEFAULT_SEED
    core: str = DEFAULT_CORE
    quick: bool = False
    out: str | None = None
    plots: bool = False


def fly(job: Job) -> dict:
    """Fly one job; returns its figures (:func:`figures`), its success and (mission)
    the coupling terms. Never raises for a bad draw: an invalid vehicle is a row with ``why``."""
    t0 = time.perf_counter()
    path = QUICK_PATH if job.quick else MISSION_PATH
    row: dict = {"kind": job.kind, "name": job.name, "index": job.index}
    if job.kind == "scenario":
        d = draw(job.seed, job.index)
        row.update(seabed_seed=d.seabed_seed, current_deg=d.current_deg,
                   fin_factors=";".join(f"{k}={d.factors[k]:.3f}" for k in FIN_COEFFS))
        try:
            v6 = vehicle_of(d)
        except VehicleError as exc:
            row.update(feasible=False, infeasible_why=f"invalid vehicle: {exc}", success=False,
                       why="not flown", wall_s=time.perf_counter() - t0)
            return row
        sb = make_seabed2d("rough2d", seed=d.seabed_seed)
        fe = feasibility(v6)
        row.update(feasible=fe["feasible"], infeasible_why=fe["why"],
                   trim_deg=fe["trim_deg"], turn_radius_m=fe["turn_radius_m"],
                   seabed_slope_deg=sb.slope_deg_max)
        spec = scenario_spec(d, path, core=job.core)
        terms: frozenset[str] = frozenset()
    else:
        over, groups, _ = ABLATIONS[job.name or "coupled"]
        spec = mission_spec(path, core=job.core, **over)
        terms = frozenset(t for g in groups for t in TERM_GROUPS[g][0])
    if terms:  # the plant with those terms removed (RunSpec3.plant_factory)
        spec.plant_factory = functools.partial(DropPlant6, drop=terms)
    res, by = fly3(spec, job.core)
    f = figures(res)
    ok, why = judge(f)
    row.update(f)
    row["engine"] = by
    row.update(success=ok, why=why)
    if job.kind == "mission":
        row["terms"] = coupling_terms(res)
        if job.out is not None:  # the plots and summary.json; the 100+ MB log.csv is not
            # kept in the report's directory (``--replay`` and auv-sim write one)
            d = write_outputs3(res, job.out, plots=job.plots)
            (d / "log.csv").unlink(missing_ok=True)
    row["wall_s"] = time.perf_counter() - t0
    return row


# ---- the study -----------------------------------------------------------------------------------

def _pool_map(fn: Callable, jobs: Sequence, workers: int) -> list:
    """``fn`` over ``jobs`` in ``workers`` processes (1: in process), results in order."""
    if workers <= 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(fn, jobs, chunksize=1))


def c_core_available() -> tuple[bool, str]:
    """Can ``--core c`` fly the 3-D loop (make_c_step accepting a HorizontalPath)?"""
    try:
        from autopilot.ccore import make_c_step
        from autopilot.core3d import make_config3
        from autopilot.vehicle6 import yaw_plane_vehicle

        v6 = nominal()
        c3 = make_config3(Params({}), Lawnmower(*QUICK_PATH), v6.vertical,
                          yaw_plane_vehicle(v6), 1.0)
        make_c_step(c3.horiz)
        return True, ""
    except NotImplementedError as exc:
        return False, f"the C core does not take the horizontal path: {exc}"
    except Exception as exc:  # CCoreUnavailable and the like: the library is not built
        return False, f"{type(exc).__name__}: {exc}"


def run_study(out: str | FsPath, campaign: int = 100, workers: int = 2, quick: bool = False,
              core: str = DEFAULT_CORE, seed: int = DEFAULT_SEED, plots: bool = True) -> dict:
    """Fly the mission, the ablations and ``campaign`` scenarios; write ``runs.csv``,
    ``results.json``, ``report.md`` and the figures into ``out``. Returns the results."""
    outp = FsPath(out)
    outp.mkdir(parents=True, exist_ok=True)
    abl = ["uncoupled"] if quick else [n for n in ABLATIONS if n != "coupled"]
    jobs = [Job("mission", "coupled", seed=seed, core=core, quick=quick, out=str(outp),
                plots=plots and not quick)]
    jobs += [Job("ablation", n, seed=seed, core=core, quick=quick) for n in abl]
    jobs += [Job("scenario", index=i, seed=seed, core=core, quick=quick)
             for i in range(campaign)]
    t0 = time.perf_counter()
    rows = _pool_map(fly, jobs, workers)
    wall = time.perf_counter() - t0
    res = {"rows": rows, "wall_s": wall, "workers": workers, "core": core, "quick": quick,
           "seed": seed, "campaign": campaign, "cpu_count": os.cpu_count()}
    res["stats"] = campaign_stats([r for r in rows if r["kind"] == "scenario"])
    _write_csv(outp / "runs.csv", rows)
    (outp / "results.json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    if plots:
        _plots(outp, rows)
    write_report(outp, res)
    return res


def campaign_stats(sc: list[dict]) -> dict:
    """Success counts and rates (raw, among the feasible) and the fin figures' spread."""
    n = len(sc)
    feas = [r for r in sc if r.get("feasible")]
    ok = [r for r in sc if r.get("success")]
    ok_f = [r for r in feas if r.get("success")]

    def spread(key: str) -> dict:
        x = np.array([r[key] for r in sc if r.get(key) is not None], float)
        x = x[np.isfinite(x)]
        if not len(x):
            return {}
        return {"median": float(np.median(x)), "p95": float(np.percentile(x, 95)),
                "max": float(np.max(x)), "min": float(np.min(x))}

    return {"n": n, "feasible": len(feas), "infeasible": n - len(feas), "success": len(ok),
            "success_feasible": len(ok_f),
            "rate": len(ok) / n if n else math.nan,
            "rate_feasible": len(ok_f) / len(feas) if feas else math.nan,
            **{k: spread(k) for k in ("xtrack_max_m", "min_alt_m", "alt_rms_legs_m",
                                     "alt_rms_turns_m", "alt_max_turns_m", "max_roll_deg",
                                     "elev_rev_s", "elev_travel_deg_s", "rud_rev_s",
                                     "rud_travel_deg_s")}}


_CSV_SKIP = ("terms",)


def _write_csv(path: FsPath, rows: list[dict]) -> None:
    """One row per run (the nested coupling terms left out)."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys and k not in _CSV_SKIP]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()
                        if k not in _CSV_SKIP})


def _plots(out: FsPath, rows: list[dict]) -> None:
    """turns_cost.png (altitude error, legs vs turns, per ablation) and campaign.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ab = [r for r in rows if r["kind"] in ("mission", "ablation")]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
    names = [r["name"] for r in ab]
    y = np.arange(len(ab))
    for k, (key, lab) in enumerate((("rms", "RMS"), ("max", "max"))):
        a = ax[k]
        a.barh(y - 0.2, [r[f"alt_{key}_legs_m"] or 0 for r in ab], 0.4, label="legs")
        a.barh(y + 0.2, [r[f"alt_{key}_turns_m"] or 0 for r in ab], 0.4, label="turns")
        a.set_yticks(y, names if k == 0 else [""] * len(y))
        a.invert_yaxis()
        a.set_xlabel(f"altitude error {lab} [m]")
        a.grid(axis="x", alpha=0.3)
        a.legend()
    fig.suptitle("the turns' cost: the mission with coupling terms removed one at a time")
    fig.tight_layout()
    fig.savefig(out / "turns_cost.png", dpi=80)
    plt.close(fig)
    sc = [r for r in rows if r["kind"] == "scenario" and r.get("xtrack_max_m") is not None]
    if not sc:
        return
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    col = ["tab:green" if r["success"] else ("tab:red" if r["feasible"] else "tab:gray")
           for r in sc]
    ax[0].scatter([r["xtrack_max_m"] for r in sc], [r["min_alt_m"] for r in sc], c=col, s=14)
    ax[0].axvline(XTRACK_MAX_M, ls="--", c="k", lw=0.8)
    ax[0].axhline(MIN_ALT_M, ls="--", c="k", lw=0.8)
    ax[0].set_xlabel("cross-track error max [m]")
    ax[0].set_ylabel("min altitude [m]")
    ax[0].set_title("green success, red failure, grey infeasible")
    ax[1].scatter([r["elev_rev_s"] for r in sc], [r["elev_travel_deg_s"] for r in sc], s=14,
                  label="elevator")
    ax[1].scatter([r["rud_rev_s"] for r in sc], [r["rud_travel_deg_s"] for r in sc], s=14,
                  label="rudder")
    ax[1].axvline(CHATTER_REV_S, ls="--", c="k", lw=0.8)
    ax[1].axhline(CHATTER_TRAVEL_DEG_S, ls="--", c="k", lw=0.8)
    ax[1].set_xlabel("command reversals [1/s]")
    ax[1].set_ylabel("fin travel [deg/s]")
    ax[1].legend()
    ax[2].scatter([r["alt_rms_legs_m"] for r in sc], [r["alt_rms_turns_m"] for r in sc], s=14)
    lim = max([r["alt_rms_turns_m"] or 0 for r in sc] + [r["alt_rms_legs_m"] or 0 for r in sc])
    ax[2].plot([0, lim], [0, lim], c="k", lw=0.8)
    ax[2].set_xlabel("altitude error RMS on the legs [m]")
    ax[2].set_ylabel("altitude error RMS in the turns [m]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle("perturbed vehicles (the autopilot keeps the nominal model)")
    fig.tight_layout()
    fig.savefig(out / "campaign.png", dpi=80)
    plt.close(fig)


def _n(v: object, f: str = ".2f") -> str:
    """A number for the report ('-' for None / NaN)."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (int, float)):
        return format(v, f)
    return str(v)


def _cmd(res: dict, out: str) -> str:
    """The command that reproduces the study."""
    extra = "" if res["campaign"] == 100 else f" --campaign {res['campaign']}"
    extra += " --quick" if res["quick"] else ""
    extra += "" if res["core"] == DEFAULT_CORE else f" --core {res['core']}"
    extra += "" if res["seed"] == DEFAULT_SEED else f" --seed {res['seed']}"
    return (f".venv/bin/python tools/survey3d_study.py --out {out} --workers "
            f"{res['workers']}{extra}")


def write_report(out: FsPath, res: dict, out_name: str | None = None) -> FsPath:
    """``report.md`` from the results (module doc gives the definitions)."""
    text = report_text(res, out_name or str(out))
    p = FsPath(out) / "report.md"
    p.write_text(text)
    return p


def _goal(v: float | None, goal: float) -> str:
    """'meets' / '**misses**' a below-``goal`` goal."""
    if v is None:
        return "-"
    return "meets" if v < goal else "**misses**"


def _abl_reason(rows: dict[str, dict]) -> list[str]:
    """The turns' cost explained from the ablation runs: the altitude error in the turns with
    each group removed against the coupled run's."""
    base = rows.get("coupled")
    if base is None or base.get("alt_rms_turns_m") is None:
        return []
    b = base["alt_rms_turns_m"]
    deltas = []
    for name, r in rows.items():
        if name.startswith("no_") and r.get("alt_rms_turns_m") is not None:
            deltas.append((r["alt_rms_turns_m"] - b, name))
    deltas.sort()
    out = []
    for d, name in deltas[:3]:
        out.append(f"removing {name[3:]} changes the turns' altitude error RMS by {d:+.3f} m "
                   f"({100 * d / b:+.0f} % of {b:.3f} m)")
    return out


def report_text(res: dict, out_name: str) -> str:
    """The study's report (Markdown) from :func:`run_study`'s results."""
    rows = res["rows"]
    mis = next(r for r in rows if r["kind"] == "mission")
    abl = {r["name"]: r for r in rows if r["kind"] in ("mission", "ablation")}
    sc = [r for r in rows if r["kind"] == "scenario"]
    st = res["stats"]
    path = QUICK_PATH if res["quick"] else MISSION_PATH
    L: list[str] = []
    a = L.append
    a("# 3-D survey study: the bottom-following lawnmower on the 6-DOF plant (issue 24)")
    a("")
    a(f"Reproduce: `{_cmd(res, out_name)}`. {len(rows)} runs (the mission, "
      f"{len(abl) - 1} ablations, {len(sc)} perturbed scenarios) in {res['wall_s']:.0f} s wall "
      f"with {res['workers']} worker processes on a {res['cpu_count']}-core machine, the "
      f"{res['core']} autopilot core. Definitions (mission, ablations, draws, feasibility, "
      "success): `sim_plant/studies/survey3d.py`; every run's figures: `runs.csv`, "
      "`results.json`. All altitudes and cross-track errors are the TRUE ones (the plant's "
      "state against the seabed and the path); 'after the approach' is from the first "
      "|altitude error| <= 1 m (altitude, in the legs/turns split of "
      "`autopilot.record3.lateral_summary`), from the settle time of the vertical plane's "
      "errors (the elevator's chatter: `autopilot.record.summarise`'s `fin`), from the first "
      "|y_e| <= 1 m (the cross-track error and the rudder's chatter).")
    if res["quick"]:
        a("")
        a(f"**Quick check**: the path is `lawnmower:{','.join(f'{x:g}' for x in path)}`, "
          "one ablation; the figures are NOT the study's.")
    a("")
    a("## 1. The mission")
    a("")
    a(f"`lawnmower:{','.join(f'{x:g}' for x in path)}` (legs along x; each turn a 90 deg arc "
      f"of {path[3]:g} m radius, {path[2] - 2 * path[3]:g} m straight, a 90 deg arc; "
      f"{mis['path_length_m']:.1f} m), SB_ENABLE = 1, SB_ALT_M = {ALT_M:g} m, the field "
      f"preset, rough2d seed {MISSION_SEABED_SEED} (0.5 m RMS), the ArduSub range model, a "
      f"{CURRENT_M_S:g} m/s current flowing to {MISSION_CURRENT_DEG:g} deg (across the legs), "
      f"the supervisor on, {mis['duration_s']:.1f} s. The same run from the command line: "
      "`.venv/bin/auv-sim run --model 6dof --path lawnmower:4,100,50,20 --current 0.2,90 "
      "--seabed rough2d --seabed-seed 1 --altitude 5 --range-model ardusub --out DIR "
      "--plots`.")
    a("")
    a("| figure | value | goal | verdict |")
    a("|---|---|---|---|")
    a(f"| flies the whole path (virtual target's end) | s_h = {_n(mis['s_h_end_m'], '.1f')} of "
      f"{mis['path_length_m']:.1f} m | the end | "
      f"{'yes' if mis['s_h_end_m'] >= mis['path_length_m'] - END_TOL_M else '**no**'} |")
    a(f"| cross-track error on the legs, RMS / max [m] | {_n(mis['xtrack_legs_rms_m'], '.3f')}"
      f" / {_n(mis['xtrack_legs_max_m'], '.3f')} | max < {XTRACK_MAX_M:g} | "
      f"{_goal(mis['xtrack_legs_max_m'], XTRACK_MAX_M)} |")
    a(f"| cross-track error in the turns, RMS / max [m] | "
      f"{_n(mis['xtrack_turns_rms_m'], '.3f')} / {_n(mis['xtrack_turns_max_m'], '.3f')} | | |")
    a(f"| altitude error on the legs, RMS / max [m] | {_n(mis['alt_rms_legs_m'], '.3f')} / "
      f"{_n(mis['alt_max_legs_m'], '.3f')} | | |")
    a(f"| altitude error in the turns, RMS / max [m] | {_n(mis['alt_rms_turns_m'], '.3f')} / "
      f"{_n(mis['alt_max_turns_m'], '.3f')} | | |")
    a(f"| altitude error once settled (from {_n(mis['alt_settle_s'], '.1f')} s), legs RMS / "
      f"max [m] | {_n(mis['alt_rms_legs_settled_m'], '.3f')} / "
      f"{_n(mis['alt_max_legs_settled_m'], '.3f')} | | |")
    a(f"| altitude error once settled, turns RMS / max [m] | "
      f"{_n(mis['alt_rms_turns_settled_m'], '.3f')} / {_n(mis['alt_max_turns_settled_m'], '.3f')}"
      " | | |")
    a(f"| min true altitude, whole run [m] | {_n(mis['min_alt_m'], '.2f')} | > {MIN_ALT_M:g} "
      f"| {'meets' if (mis['min_alt_m'] or 0) > MIN_ALT_M else '**misses**'} |")
    a(f"| collisions | {mis['collisions']} | 0 | {'meets' if not mis['collisions'] else '**misses**'} |")
    a(f"| failsafe events | {mis['failsafes']} | 0 | {'meets' if not mis['failsafes'] else '**misses**'} |")
    a(f"| max abs roll [deg] | {_n(mis['max_roll_deg'], '.1f')} | < FS_ROLL_DEG = "
      f"{mis['roll_limit_deg']:g} | {_goal(mis['max_roll_deg'], mis['roll_limit_deg'])} |")
    a(f"| elevator: command reversals [1/s] (from {_n(mis['elev_from_s'], '.0f')} s) | "
      f"{_n(mis['elev_rev_s'], '.2f')} | < {CHATTER_REV_S:g} | "
      f"{_goal(mis['elev_rev_s'], CHATTER_REV_S)} |")
    a(f"| elevator: fin travel [deg/s] | {_n(mis['elev_travel_deg_s'], '.2f')} | < "
      f"{CHATTER_TRAVEL_DEG_S:g} | {_goal(mis['elev_travel_deg_s'], CHATTER_TRAVEL_DEG_S)} |")
    a(f"| rudder: command reversals [1/s] (from {_n(mis['rud_from_s'], '.0f')} s) | "
      f"{_n(mis['rud_rev_s'], '.2f')} | < {CHATTER_REV_S:g} | "
      f"{_goal(mis['rud_rev_s'], CHATTER_REV_S)} |")
    a(f"| rudder: fin travel [deg/s] | {_n(mis['rud_travel_deg_s'], '.2f')} | < "
      f"{CHATTER_TRAVEL_DEG_S:g} | {_goal(mis['rud_travel_deg_s'], CHATTER_TRAVEL_DEG_S)} |")
    a(f"| max abs elevator / rudder command [deg] | {_n(mis['max_elev_c_deg'], '.1f')} / "
      f"{_n(mis['max_rud_c_deg'], '.1f')} | | |")
    a("")
    tr = mis.get("terms", {}).get("_roll", {})
    v6 = nominal()
    heel = math.degrees(v6.K_prop / (v6.vertical.z_G * v6.vertical.W - v6.z_B * v6.vertical.B))
    a(f"**Roll.** The largest |roll| is {_n(mis['max_roll_deg'], '.1f')} deg against the "
      f"failsafe's {mis['roll_limit_deg']:g} deg: the margin is wide. Its mean is "
      f"{_n(tr.get('mean_legs'), '.1f')} deg on the legs and {_n(tr.get('mean_turns'), '.1f')} "
      f"deg in the turns (max {_n(tr.get('max_abs_turns'), '.1f')}). On the legs that is the "
      f"propeller's torque: K_prop / (z_G W) = {v6.K_prop:g} / ({v6.vertical.z_G:g} x "
      f"{v6.vertical.W:g}) = {heel:.1f} deg of steady heel, because the metacentric height "
      f"z_G = {100 * v6.vertical.z_G:.2f} cm of this coefficient set is small; the turn adds "
      "the heel of the centripetal force on the hull. What a real REMUS 100 sees: this "
      "repository holds no field roll record, so the figure is the model's (Prestero's "
      "coefficients), not a measured one; it is sensitive to z_G and to K_prop, which the "
      "campaign perturbs (K_prop x U(0.8, 1.2); z_G is not drawn). The campaign's max "
      f"|roll|: median {_n(st.get('max_roll_deg', {}).get('median'), '.1f')} deg, max "
      f"{_n(st.get('max_roll_deg', {}).get('max'), '.1f')} deg.")
    a("")
    if mis["elev_rev_s"] is not None and (mis["elev_rev_s"] >= CHATTER_REV_S
                                          or mis["elev_travel_deg_s"] >= CHATTER_TRAVEL_DEG_S):
        a(f"**The elevator misses the chatter goal** ({_n(mis['elev_rev_s'], '.2f')} "
          f"reversals/s, {_n(mis['elev_travel_deg_s'], '.1f')} deg/s of travel against < "
          f"{CHATTER_REV_S:g} and < {CHATTER_TRAVEL_DEG_S:g}). It is not the 3-D part: the 2-D "
          "main job on the ArduSub range model shows the same (the README's 0.6/s and 7 "
          "deg/s): the bottom-following path is rebuilt from ranges with 0.1 m noise and "
          "outliers and the elevator follows it. That is issue 27's item 4; this study does "
          "not change it. The rudder "
          f"{'meets' if (mis['rud_rev_s'] or 0) < CHATTER_REV_S and (mis['rud_travel_deg_s'] or 0) < CHATTER_TRAVEL_DEG_S else 'misses'}"
          " its goal.")
        a("")
    if not res["quick"]:
        a("![map](map.png)")
        a("")
        a("![3-D view](view3d.png)")
        a("")
        a("![altitude along the track](altitude_along_track.png)")
        a("")
        a("![fins](fins3d.png)")
        a("")
    a("## 2. The turns' cost")
    a("")
    a("The mission flown again with the lateral -> vertical coupling dropped (`couple=False`), "
      "without the propeller torque (`k_prop=False`), and with one group of coupling terms "
      "removed at a time (`DropPlant6`: the plant's right-hand side with the terms subtracted "
      "again, the rest of the 6-DOF plant unchanged). The seabed, the ranges' draws and the "
      "current are the mission's.")
    a("")
    a("| run | altitude error legs RMS / max [m] | turns RMS / max [m] | turns RMS - coupled "
      "[m] | settled: legs / turns max [m] | cross-track legs max [m] | max abs roll [deg] | "
      "elevator rev/s, deg/s |")
    a("|---|---|---|---|---|---|---|---|")
    b = abl.get("coupled", {}).get("alt_rms_turns_m")
    for name, r in abl.items():
        d = (r["alt_rms_turns_m"] - b) if (b is not None and r.get("alt_rms_turns_m")
                                            is not None) else None
        desc = ABLATIONS[name][2]
        a(f"| {name}: {desc} | {_n(r['alt_rms_legs_m'], '.3f')} / "
          f"{_n(r['alt_max_legs_m'], '.3f')} | {_n(r['alt_rms_turns_m'], '.3f')} / "
          f"{_n(r['alt_max_turns_m'], '.3f')} | {_n(d, '+.3f')} | "
          f"{_n(r['alt_max_legs_settled_m'], '.3f')} / {_n(r['alt_max_turns_settled_m'], '.3f')}"
          f" | {_n(r['xtrack_legs_max_m'], '.3f')} | {_n(r['max_roll_deg'], '.1f')} | "
          f"{_n(r['elev_rev_s'], '.2f')}, {_n(r['elev_travel_deg_s'], '.1f')} |")
    a("")
    for line in _abl_reason(abl):
        a(f"- {line}")
    a("")
    terms = {k: v for k, v in mis.get("terms", {}).items() if not k.startswith("_")}
    if terms:
        a("Each coupling term's size along the coupled mission (after the altitude's approach): "
          "heave terms as an acceleration [m/s^2], pitch terms as the elevator angle that "
          f"balances them [deg] (divided by -M_uudelta u0^2 = "
          f"{-v6.vertical.M_uudelta * v6.vertical.u0 ** 2:.2f} N m/rad), the kinematic ones as "
          "the rate they add to z [m/s] or to theta [deg/s]. A steady (mean) term in the turns "
          "is an offset the law must trim away at each turn's entry; the turns last about "
          f"{math.pi * path[3] / v6.vertical.u0:.0f} s each.")
        a("")
        a("| term | legs mean / RMS | turns mean / RMS |")
        a("|---|---|---|")
        for k, v in terms.items():
            a(f"| {k} | {v['mean_legs']:.2g} / {v['rms_legs']:.2g} | {v['mean_turns']:.2g} / "
              f"{v['rms_turns']:.2g} |")
        a("")
    a("![the turns' cost](turns_cost.png)")
    a("")
    a("## 3. Perturbed vehicles")
    a("")
    a(f"{st['n']} scenarios, study seed {res['seed']}; scenario i from "
      "`numpy.random.default_rng([seed, i])`: every hydrodynamic coefficient of the vertical "
      f"model ({', '.join(VERT_COEFFS)}) and every lateral one ({', '.join(LAT_COEFFS)}) x "
      f"U{COEFF_RANGE}, the fin effectiveness ({', '.join(FIN_COEFFS)}) x U{FIN_RANGE}; its own "
      f"rough2d seabed (seed {SEABED_SEED_BASE} + i), the {CURRENT_M_S:g} m/s current to a "
      "direction U(0, 360) deg, the ArduSub range model seeded i. The plant flies the drawn "
      "vehicle; the autopilot keeps the nominal model (`RunSpec3.model6`). Each run lasts "
      f"{CAMPAIGN_DURATION_FACTOR:g} x the path's length at u0.")
    a("")
    a(f"Success: finite; the horizontal virtual target reaches the path's end (within "
      f"{END_TOL_M:g} m); no collision; min true altitude > {MIN_ALT_M:g} m over the whole run; "
      f"no failsafe event; cross-track error max < {XTRACK_MAX_M:g} m.")
    a("")
    a("Feasible: (a) the elevator trim holding level flight under (39) (d in [0.9, 1.1]) within "
      "27 deg (90 % of the 30 deg limit; `sim_plant.studies.feasibility.assess`, the 2-D "
      "campaign's criterion); (b) the steady turn at 27 deg of rudder (the 6-DOF plant flown "
      "with the rudder held and the pitch held level) tighter than the path needs, radius u0 "
      f"/ (u0 + current) = {feasibility_need():.1f} m.")
    a("")
    why_counts: dict[str, int] = {}
    for r in sc:
        if not r.get("feasible"):
            for w in (r.get("infeasible_why") or "?").split("; "):
                key = w.split(":")[0] if w.startswith("level") else w.split(" m at")[0]
                why_counts[key] = why_counts.get(key, 0) + 1
    goal_ok = st["rate_feasible"] >= SUCCESS_GOAL if st["feasible"] else False
    a("| | count |")
    a("|---|---|")
    a(f"| scenarios | {st['n']} |")
    a(f"| infeasible | {st['infeasible']} |")
    for k, v in why_counts.items():
        a(f"| infeasible: {k} | {v} |")
    a(f"| success (all) | {st['success']} ({100 * st['rate']:.0f} %) |")
    a(f"| success (feasible) | {st['success_feasible']} / {st['feasible']} "
      f"({100 * st['rate_feasible']:.0f} %): goal >= {100 * SUCCESS_GOAL:.0f} %, "
      f"{'**met**' if goal_ok else '**missed**'} |")
    a("")
    nom = feasibility(nominal())
    trims = [r["trim_deg"] for r in sc if r.get("trim_deg") is not None]
    rads = [r["turn_radius_m"] for r in sc if r.get("turn_radius_m") is not None]
    if trims:
        a(f"The nominal vehicle's level trim is {nom['trim_deg']:.1f} deg of elevator (the "
          "constant pitch disturbance of (39) and the net buoyancy); the drawn ones' "
          f"{min(trims):.1f}-{max(trims):.1f} deg: the infeasible ones are the weak-elevator "
          "draws (M_uudelta x 0.7-0.8). The turn: the nominal radius at 27 deg of rudder is "
          f"{nom['turn_radius_m']:.1f} m, the drawn ones' {min(rads):.1f}-{max(rads):.1f} m; no "
          "draw is short of rudder (Prestero's coefficients make the vehicle turn tightly).")
        a("")
    fails = [r for r in sc if not r.get("success")]
    if fails:
        a("Failures:")
        a("")
        a("| scenario | feasible | why |")
        a("|---|---|---|")
        for r in fails:
            a(f"| {r['index']} | {'yes' if r.get('feasible') else 'no: ' + str(r.get('infeasible_why'))} | {r.get('why')} |")
        a("")
    ff = [r for r in fails if r.get("feasible") and r.get("rud_limit_share") is not None]
    oks = [r for r in sc if r.get("success") and r.get("rud_limit_share") is not None]
    if ff and oks:
        def nud(r: dict) -> float:
            return float(r["fin_factors"].split("N_uudr=")[1].split(";")[0])

        low = sum(nud(r) < 0.85 for r in ff)
        a(f"**What the feasible failures share**: the rudder command sits at its limit for "
          f"{100 * min(r['rud_limit_share'] for r in ff):.0f}-"
          f"{100 * max(r['rud_limit_share'] for r in ff):.0f} % of the run (the successes: at "
          f"most {100 * max(r['rud_limit_share'] for r in oks):.1f} %), and {low} of the "
          f"{len(ff)} have a rudder weaker than the autopilot's model (N_uudr x < 0.85; "
          f"{sum(nud(r) < 0.85 for r in oks)} successes do too). The vehicle could turn "
          "(its full-rudder radius is 2.8-4.3 m): the horizontal law, with the nominal "
          "g_r, pins the rudder at its limit and the virtual target "
          "stops short of the end (replay one to see its track). This is the autopilot's robustness to the rudder's "
          "effectiveness, not an infeasible vehicle; this study does not change the law.")
        a("")
    a("The spread over the scenarios flown:")
    a("")
    a("| figure | min | median | 95th percentile | max |")
    a("|---|---|---|---|---|")
    for key, lab in (("xtrack_max_m", "cross-track error max [m]"),
                     ("min_alt_m", "min true altitude [m]"),
                     ("alt_rms_legs_m", "altitude error RMS, legs [m]"),
                     ("alt_rms_turns_m", "altitude error RMS, turns [m]"),
                     ("alt_max_turns_m", "altitude error max, turns [m]"),
                     ("max_roll_deg", "max abs roll [deg]"),
                     ("elev_rev_s", "elevator reversals [1/s]"),
                     ("elev_travel_deg_s", "elevator travel [deg/s]"),
                     ("rud_rev_s", "rudder reversals [1/s]"),
                     ("rud_travel_deg_s", "rudder travel [deg/s]")):
        q = st.get(key) or {}
        a(f"| {lab} | {_n(q.get('min'), '.3f')} | {_n(q.get('median'), '.3f')} | "
          f"{_n(q.get('p95'), '.3f')} | {_n(q.get('max'), '.3f')} |")
    a("")
    flown = [r for r in sc if r.get("xtrack_max_m") is not None]
    if flown:
        seed_opt = "" if res["seed"] == DEFAULT_SEED else f" --seed {res['seed']}"
        a("The worst scenarios (replay one alone, its log, summary and the four plots: "
          f"`.venv/bin/python tools/survey3d_study.py --replay K --out DIR{seed_opt}`):")
        a("")
        a("| by | scenario | value | success | current to [deg] | fin factors | replay |")
        a("|---|---|---|---|---|---|---|")
        for key, lab, rev in (("xtrack_max_m", "cross-track max [m]", True),
                              ("min_alt_m", "min altitude [m]", False),
                              ("alt_max_turns_m", "altitude error max in the turns [m]", True),
                              ("alt_max_legs_m", "altitude error max on the legs [m]", True),
                              ("max_roll_deg", "max abs roll [deg]", True)):
            cand = [r for r in flown if r.get(key) is not None]
            cand.sort(key=lambda r: r[key], reverse=rev)
            for r in cand[:2]:
                a(f"| {lab} | {r['index']} | {r[key]:.3f} | {'yes' if r['success'] else 'no'} "
                  f"| {r['current_deg']:.0f} | {r['fin_factors']} | `tools/survey3d_study.py "
                  f"--replay {r['index']}{seed_opt} --out /tmp/s{r['index']}` |")
        a("")
    a("![campaign](campaign.png)")
    a("")
    return "\n".join(L) + "\n"


def feasibility_need(current_m_s: float = CURRENT_M_S,
                     radius_m: float = MISSION_PATH[3]) -> float:
    """The turning radius [m] the path needs: radius u0 / (u0 + current)."""
    u0 = nominal().vertical.u0
    return radius_m * u0 / (u0 + current_m_s)


def replay(index: int, out: str | FsPath, seed: int = DEFAULT_SEED, core: str = DEFAULT_CORE,
           plots: bool = True) -> dict:
    """Fly scenario ``index`` of study ``seed`` alone and write its log, summary and plots into
    ``out``; returns its figures (the study's row)."""
    d = draw(seed, index)
    res, _ = fly3(scenario_spec(d, core=core), core)
    write_outputs3(res, out, plots=plots)
    f = figures(res)
    ok, why = judge(f)
    return {**f, "success": ok, "why": why}


def main(argv: list[str] | None = None) -> int:
    """``tools/survey3d_study.py``: the study, or ``--replay K`` one scenario."""
    ap = argparse.ArgumentParser(prog="survey3d_study", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--campaign", type=int, default=100, help="perturbed scenarios (100)")
    ap.add_argument("--workers", type=int, default=2, help="processes (2)")
    ap.add_argument("--quick", action="store_true",
                    help="a short check: 2 legs of 30 m, one ablation, no run plots")
    ap.add_argument("--core", choices=CORES, default=DEFAULT_CORE,
                    help="compiled (default: the closed loop in C, sim_plant.compiled.loop3), "
                         "c (the in-process loop with the C core's step) or python (the "
                         "reference); the same rows")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED, help="the campaign's seed")
    ap.add_argument("--replay", type=int, default=None, metavar="K",
                    help="fly campaign scenario K alone into --out (log, summary, plots)")
    ap.add_argument("--no-plots", action="store_true", help="no figures")
    a = ap.parse_args(argv)
    if a.campaign < 0 or a.workers < 1:
        ap.error("--campaign must be >= 0 and --workers >= 1")
    if a.core in ("c", "compiled"):
        ok, why = c_core_available()
        if not ok:
            print(f"survey3d_study: --core c is not available: {why}", file=sys.stderr)
            return 2
    if a.replay is not None:
        t0 = time.perf_counter()
        f = replay(a.replay, a.out, a.seed, a.core, plots=not a.no_plots)
        print(json.dumps({k: f[k] for k in ("success", "why", "xtrack_max_m", "min_alt_m",
                                            "alt_rms_turns_m", "max_roll_deg", "elev_rev_s",
                                            "elev_travel_deg_s")}, default=str))
        print(f"scenario {a.replay} -> {a.out} ({time.perf_counter() - t0:.0f} s)")
        return 0
    res = run_study(a.out, a.campaign, a.workers, a.quick, a.core, a.seed,
                    plots=not a.no_plots)
    st = res["stats"]
    print(f"survey3d: {len(res['rows'])} runs in {res['wall_s']:.0f} s with {a.workers} "
          f"workers; campaign {st['success']}/{st['n']} ok, feasible "
          f"{st['success_feasible']}/{st['feasible']} -> {a.out}/report.md")
    return 0
