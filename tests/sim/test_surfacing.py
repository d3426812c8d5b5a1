"""The failsafe actions judged on the vehicle (z(t), theta(t)), in process: SURFACE reaches the
surface within its stated time and never loops, NEUTRAL holds level, the plant has a water
surface, and a subset of the surfacing study (tools/surfacing_study.py runs all of it).

The first four reproduce the defects of the fixed-fin surfacing (issue 10): a DEPTH trigger at
3.9 s looped the vehicle (116 deg at 20 s); without disturbance it dove from 16 m to 27 m; a
PITCH trigger on a nose-up excursion pitched further up (51.6 -> 95 deg); the vehicle flew to
z = -36 m, above the water.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.params import Params, preset_values
from autopilot.record import LOG_COLUMNS
from sim_plant.closed_loop import RunSpec, run

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
P = Params({})
H = 1.0 / P.ctrl_rate_hz


def fly(duration: float, **kw):
    """t, true z, true theta and the failsafe events of an in-process supervised run."""
    kw.setdefault("controller", "saturated")
    res = run(RunSpec(duration_s=duration, supervise=True, **kw))
    d = res.data
    return d[:, C["t"]], d[:, C["z"]], d[:, C["theta"]], res.summary["failsafe_events"]


def t_event(events, prefix: str) -> float:
    e = next(e for e in events if e.startswith(prefix))
    return float(e.split("t=")[1].split("s")[0])


def surface_bound(z: float) -> float:
    """The stated time [s] (docs/failsafes.md): 30 s + (z + 5 m) / 0.2 m/s."""
    return 30.0 + (z + 5.0) / 0.2


@pytest.mark.parametrize("dist,zmax", [(0.0, 16.0), (1.0, 16.0), (2.0, 15.3)])
def test_depth_trigger_surfaces_and_never_loops(dist, zmax):
    """Case I with FS_DEPTH_MAX_M just below the first dive (16 m; 15.3 m at 2x, where the
    disturbance pitches the vehicle up sooner): DEPTH fires in the first seconds; SURFACE brings
    it to FS_SURF_Z_M within the stated time, |theta| < 90 deg throughout, it never goes more
    than 5 m below the trigger depth, and stays at the surface."""
    t, z, th, ev = fly(200.0, initial=(-4.0, 15.0, 0.0), disturbance=dist,
                       params={"FS_DEPTH_MAX_M": zmax})
    t0 = t_event(ev, "FAILSAFE DEPTH")
    assert t0 < 6.0
    assert np.max(np.abs(th)) < math.radians(90.0), np.degrees(np.max(np.abs(th)))
    after = t >= t0
    assert np.max(z[after]) < zmax + 5.0, np.max(z[after])
    hit = np.flatnonzero(after & (z <= P.fs_surf_z_m))
    assert hit.size, f"not surfaced: z_end {z[-1]:.2f} m"
    assert t[hit[0]] - t0 <= surface_bound(zmax), t[hit[0]] - t0
    assert np.max(z[hit[0]:]) <= 2.0
    assert any(e.startswith("SURFACED") for e in ev)


def test_pitch_trigger_on_a_nose_up_excursion_pitches_down():
    """Initial pitch 51.6 deg nose-up, beyond FS_PITCH_DEG = 45 (the default before issue 22;
    now 70 deg, set from the envelope): PITCH at once; the surface action brings the nose down
    to its climb pitch, never further up."""
    t, z, th, ev = fly(60.0, initial=(-4.0, 15.0, 0.9), disturbance=1.0,
                       params={"FS_PITCH_DEG": 45.0})
    assert t_event(ev, "FAILSAFE PITCH") == 0.0
    assert np.max(th) <= 0.9 + math.radians(2.0), np.degrees(np.max(th))
    late = t >= 20.0
    assert np.all(np.abs(th[late] - math.radians(P.fs_surf_ptch_deg)) < math.radians(25.0))


def test_the_vehicle_cannot_fly_above_the_water():
    """The surface action from 3 m at 20 deg nose-up: z(t) >= 0 (the water surface), and the
    vehicle levels off there."""
    t, z, th, ev = fly(60.0, initial=(0.0, 3.0, 0.35), disturbance=1.0,
                       params={"FS_DEPTH_MAX_M": 0.1})
    assert np.min(z) >= 0.0
    assert np.any(z == 0.0)
    assert np.max(np.abs(th[t >= 40.0])) < math.radians(15.0)


def test_plant_refuses_a_start_above_the_surface():
    from autopilot.vehicle import load_vehicle
    from sim_plant.models.plant import Plant, PlantError

    with pytest.raises(PlantError, match="initial z"):
        Plant(load_vehicle()).initial(0.0, -1.0, 0.0)


def test_neutral_holds_level_pitch():
    """CORE (FS_EST_MAX = 1: the paper's law's first updates exceed it) -> NEUTRAL at the nominal
    disturbance: the vehicle levels off (|theta| <= 10 deg after 20 s: the stated level; the
    pitch loop has no integrator, its steady error is the trim fin over FS_PITCH_KP) and never
    loops."""
    t, z, th, ev = fly(60.0, initial=(-4.0, 15.0, 0.3), disturbance=1.0,
                       params={**preset_values("paper"), "FS_EST_MAX": 1.0,
                               "FS_HEIGHT_M": 1000.0})
    assert t_event(ev, "FAILSAFE CORE") < 1.0
    assert np.max(np.abs(th[t >= 20.0])) < math.radians(10.0), np.degrees(np.abs(th[-1]))


@pytest.mark.parametrize("dist,overshoot_deg", [(0.5, 1.0), (1.0, 5.0)])
def test_surface_climb_is_damped_from_a_nose_down_start(dist, overshoot_deg):
    """The surface action's damping term FS_PITCH_KD (issue 23 item 8: without it only a formula
    test noticed). From 34 deg nose-down at 60 m (DEPTH fires at t = 0), under the disturbance:
    the true pitch overshoots the climb pitch FS_SURF_PTCH_DEG by at most ``overshoot_deg``
    (measured 0.3 / 4.2 deg; without the term 2.5 / 6.4 deg), and once the climb is established
    (t > 10 s) the pitch rate stays below 0.5 deg/s (measured 0.12 / 0.22 deg/s; without the
    term the pitch loop rings at 1.6-2.1 deg/s)."""
    res = run(RunSpec(duration_s=30.0, supervise=True, controller="saturated",
                      initial=(-4.0, 60.0, -0.6), disturbance=dist,
                      params={"FS_DEPTH_MAX_M": 20.0}))
    d = res.data
    t, th, q = d[:, C["t"]], d[:, C["theta"]], d[:, C["q"]]
    assert t_event(res.summary["failsafe_events"], "FAILSAFE DEPTH") == 0.0
    assert np.min(d[:, C["z"]]) > P.fs_surf_blend_m  # the whole run at the full climb pitch
    over = np.degrees(np.max(th)) - P.fs_surf_ptch_deg
    assert over <= overshoot_deg, over
    q_tail = np.degrees(np.max(np.abs(q[t > 10.0])))
    assert q_tail < 0.5, q_tail


# --- a subset of the study (the whole: python tools/surfacing_study.py) ----------------------
SUBSET = [
    # trigger, x0, z0, theta0, disturbance, t_fire
    ("SENSOR", 0.0, 30.0, 0.0, 1.0, 20.0),
    ("SERVO_FOLLOW", 10.0, 40.0, -0.6, 1.5, 8.0),
    ("SERVO_FAULT", -10.0, 5.0, 0.6, 0.5, 12.0),
    ("CORE", 0.0, 50.0, -1.2, 0.0, 4.0),
    ("PITCH", 0.0, 1.0, 1.2, 2.0, 4.0),
    ("HEIGHT", 0.0, 1.0, 0.0, 1.0, 10.0),
    ("GCS", -20.0, 25.0, 0.3, 2.0, 30.0),
]


@pytest.mark.parametrize("case", SUBSET, ids=[c[0] for c in SUBSET])
def test_study_subset(case):
    from sim_plant.studies.surfacing import Case
    from sim_plant.studies.surfacing import fly as fly_case

    o = fly_case(Case(*case, duration_s=300.0))
    assert o.ok and not o.verdict.startswith("not judged"), o
    assert o.max_abs_theta_deg < 90.0


def test_study_tool_writes_its_report(tmp_path):
    """tools/surfacing_study.py end to end on a tiny study (8 corner cases of DEPTH, 20 s: too
    short to surface, so it exits 1 and names the failures); bad arguments: exit 2."""
    import csv
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parents[2] / "tools" / "surfacing_study.py"
    r = subprocess.run([sys.executable, str(tool), "--triggers", "DEPTH", "--random", "0",
                        "--duration", "20", "--no-plots", "--jobs", "1", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "DEPTH" in r.stdout and "8 cases" in r.stdout
    rows = list(csv.DictReader(open(tmp_path / "runs.csv")))
    assert len(rows) == 8 and all(x["action"] == "SURFACE" for x in rows)
    assert "## Failed cases" in (tmp_path / "report.md").read_text()
    bad = subprocess.run([sys.executable, str(tool), "--triggers", "NOPE", "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown triggers" in bad.stderr
