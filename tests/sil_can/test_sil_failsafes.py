"""Fault injection in the SIL (plain UDP, no CAN) and the failsafe supervisor's reaction: one
test per trigger, the stated time, the stated action in the fin command (log.csv delta_c,
status 12), the event in the logs, and the recovery where recovery is allowed (docs/faults.md).

Times: lockstep, so every time below is simulated time, read from the supervisor's events
(summary.json "failsafe"/"events": ``FAILSAFE <TRIGGER> at t=...s``). At 200 Hz the supervisor
runs every h = 5 ms; "within" bounds allow one step.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.params import Params
from autopilot.record import LOG_COLUMNS
from autopilot.record import read_log_csv as read_csv
from sim_plant.closed_loop import RunSpec, run
from sim_plant.link import link_scenario
from tests.support.sil_util import CASE_I, PY, fallback_fin, held_trim, wait_file

M = mavutil.mavlink
H = 1.0 / 200.0
P = Params({})
C = {c: i for i, c in enumerate(LOG_COLUMNS)}
SURF, NEUTRAL = "surface", "neutral"  # closed-loop actions (autopilot.fallback)
EPS = 1e-9



def sil(out: Path, *extra: str, duration: float = 6.0, timeout: float = 120) -> dict:
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", *CASE_I, f"--duration={duration}",
                        "--no-plots", "--quiet", f"--out={out}", *extra],
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads((out / "summary.json").read_text())


def ev_time(s: dict, kind: str, trig: str) -> float | None:
    """Time of the first supervisor event ``KIND TRIGGER at t=...s`` (KIND FAILSAFE/RECOVERED)."""
    for e in s["failsafe"]["events"]:
        if e.startswith(f"{kind} {trig} "):
            return float(e.split("t=")[1].split("s")[0])
    return None


def rows(out: Path, which: str = "log.csv") -> np.ndarray:
    return read_csv(out / which)[1]


def between(d: np.ndarray, t0: float, t1: float = math.inf) -> np.ndarray:
    t = d[:, C["t"]]
    return d[(t >= t0 - EPS) & (t < t1 - EPS)]


def assert_action(d: np.ndarray, fin) -> None:
    """Every row under the supervisor's override (status 12) with the stated fin: a number
    [rad], or "surface"/"neutral": the fallback law on the row's measured theta, q, z (``d``
    must then be the autopilot's own log)."""
    assert len(d), "no rows in the failsafe window"
    assert (d[:, C["status"]] == 12).all(), np.unique(d[:, C["status"]])
    want = fallback_fin(d, fin) if isinstance(fin, str) else fin
    assert np.allclose(d[:, C["delta_c"]], want, atol=1e-12), (d[:3, C["delta_c"]], want)


# --- link faults -----------------------------------------------------------------------------
def test_udp_faults_only_delay_the_lockstep_run(tmp_path):
    """10 % dropped, 2 % duplicated, 2 % corrupted, 5 % delayed by 20 ms, both directions, from
    the scenario file's [faults] table: the control results equal the fault-free in-process run
    bit for bit (drops only delay, corrupted datagrams are refused by the CRC and re-sent)."""
    scen = tmp_path / "scen.toml"
    scen.write_text('controller = "saturated"\ninitial = [-4.0, 15.0, 0.0]\nduration = 5.0\n\n'
                    "[faults]\nseed = 3\nudp_drop = 0.1\nudp_dup = 0.02\nudp_corrupt = 0.02\n"
                    "udp_delay_ms = 20\nudp_delay_share = 0.05\n")
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", f"--scenario={scen}", "--no-plots", "--quiet",
                        f"--out={tmp_path / 'o'}"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    f = s["faults"]
    for side in ("autopilot", "plant"):
        c = f[side]["udp_sent"]
        assert c["dropped"] > 0.05 * c["seen"] and c["corrupted"] > 0 and c["duplicated"] > 0
        assert c["delayed"] > 0
    assert s["link"]["plant"]["resends"] > 50
    assert s["bad_input"]["autopilot_plant_port"]["bad_crc"] > 0
    assert s["link"]["autopilot"]["plant"]["repeated_samples"] > 0
    assert s["failsafe"]["events"] == []
    ref = run(link_scenario(RunSpec(controller="saturated", initial=(-4.0, 15.0, 0.0),
                                     duration_s=5.0)))
    assert np.array_equal(rows(tmp_path / "o"), ref.data, equal_nan=True)


# --- SENSOR ----------------------------------------------------------------------------------
def test_sensor_stale_freeze_window_then_recovery(tmp_path):
    """Navigation frozen over [3, 4.5) s: SENSOR at 3 + FS_SENS_TMO_S (the first frozen sample
    at 3.0 still differs from 2.995; the trigger needs an age > 0.5 s: 3.505), fin neutral;
    RECOVERED FS_RECOVER_S after the data move again (4.5 + 2)."""
    s = sil(tmp_path, "--sensor-freeze=3,4.5", duration=7.0)
    t = ev_time(s, "FAILSAFE", "SENSOR")
    assert t is not None, s["failsafe"]
    assert 3.0 + P.fs_sens_tmo_s < t <= 3.0 + P.fs_sens_tmo_s + H + EPS
    tr = ev_time(s, "RECOVERED", "SENSOR")
    assert tr is not None and abs(tr - (4.5 + P.fs_recover_s)) <= H + EPS
    d = rows(tmp_path)
    ap = rows(tmp_path, "autopilot/log.csv")
    # no navigation: the fin holds the trim of the closed-loop flight before (autopilot.fallback);
    # navigation back (4.5 s) but SENSOR not yet recovered: NEUTRAL's level-pitch loop
    assert_action(between(d, t, 4.5), held_trim(ap, t))
    assert_action(between(ap, 4.5, tr), NEUTRAL)
    assert (between(d, tr + H)[:, C["status"]] < 10).all()
    assert s["failsafe"]["active_at_end"] == []


def test_sensor_stale_freeze_from_scenario_file_stays(tmp_path):
    """``sensor_freeze = 2.0`` (no end: SensorModel.freeze_after_s): SENSOR at 2.5 s, held."""
    scen = tmp_path / "s.toml"
    scen.write_text("[faults]\nsensor_freeze = 2.0\n")
    s = sil(tmp_path / "o", f"--scenario={scen}", duration=4.0)
    t = ev_time(s, "FAILSAFE", "SENSOR")
    assert t is not None and 2.5 < t <= 2.5 + H + EPS
    assert s["failsafe"]["active_at_end"] == ["SENSOR"]
    trim = held_trim(rows(tmp_path / "o", "autopilot/log.csv"), t)
    assert_action(between(rows(tmp_path / "o"), t), trim)


def test_sensor_freeze_surface_goes_up_open_loop(tmp_path):
    """Issue 22 item 4, the issue's run: ``--sensor-freeze 20 --param FS_ACT_SENS=2``, 60 s,
    disturbance 1. SENSOR at 20.505 s -> SURFACE on the trim plus the nose-up margin (nothing
    is fresh: open loop); the vehicle goes up (before: 21.4 m -> 27.3 m), never loops, and the
    summary's events say the basis and the hardware abort it needs."""
    s = sil(tmp_path, "--sensor-freeze=20", "--param=FS_ACT_SENS=2", duration=60.0)
    t0 = ev_time(s, "FAILSAFE", "SENSOR")
    assert t0 is not None and abs(t0 - (20.0 + P.fs_sens_tmo_s + H)) <= EPS
    basis = [e for e in s["failsafe"]["events"] if e.startswith("SURFACE BASIS")]
    assert basis and "open-loop trim+margin" in basis[0] and "drop weight" in basis[0], basis
    d = between(rows(tmp_path), t0)
    z, th = d[:, C["z"]], d[:, C["theta"]]
    assert np.max(z) < z[0] + 0.5 and z[-1] < z[0] - 4.0, (z[0], np.max(z), z[-1])
    assert np.max(np.abs(th)) < math.radians(60.0)


def test_sensor_invalid_nan_window_then_recovery(tmp_path):
    """NaN navigation fields for [3, 4) s: refused (answered with the held command), SENSOR
    FS_SENS_TMO_S after the last valid sample (2.995 + 0.5 -> 3.5), RECOVERED FS_RECOVER_S
    after valid data are back (4 + 2)."""
    s = sil(tmp_path, "--nan-window=3,4", duration=7.0)
    t = ev_time(s, "FAILSAFE", "SENSOR")
    assert t is not None and 2.995 + P.fs_sens_tmo_s < t <= 3.0 + P.fs_sens_tmo_s + EPS
    tr = ev_time(s, "RECOVERED", "SENSOR")
    assert tr is not None and abs(tr - (4.0 + P.fs_recover_s)) <= H + EPS
    ap = s["link"]["autopilot"]["plant"]
    assert ap["bad"]["invalid"] == 200 and ap["invalid_samples_answered"] == 200
    d = rows(tmp_path)
    assert len(between(d, 3.0, 4.0)) == 0  # the core never saw them
    # navigation back at 4.0 s, SENSOR not yet recovered: NEUTRAL's level-pitch loop
    assert_action(between(rows(tmp_path, "autopilot/log.csv"), 4.0, tr), NEUTRAL)
    assert (between(d, tr + H)[:, C["status"]] < 10).all()
    # no navigation in between: the answers to the NaN samples carry the held trim (the same
    # value at every step; float32 on the link). The refused samples have no rows, so the trim
    # recomputed from the log misses the fin_reference steps they added: within 0.01 rad
    pl = rows(tmp_path, "plant/plant.csv")
    tp = pl[:, 0]
    held = pl[(tp >= t + H - EPS) & (tp < 4.0), 8]
    assert len(held) and np.ptp(held) == 0.0, held
    assert abs(held[0] - held_trim(rows(tmp_path, "autopilot/log.csv"), t)) < 1e-2


def test_sensor_missing_kill_and_restart_the_plant(tmp_path):
    """The plant is SIGKILLed at t = 3 s (scenario file ``kill``) and restarted 1 s later: the
    runtime's sensor failsafe (wall clock: lockstep time stops with the plant) engages after
    --sensor-timeout, fin neutral; the restarted plant resumes its saved state at t = 3 + 1 s and
    the failsafe clears on its first valid sample; the run completes."""
    scen = tmp_path / "s.toml"
    scen.write_text('[faults]\nkill = [{process = "plant", at_s = 3.0, restart_after_s = 1.0}]\n')
    s = sil(tmp_path / "o", f"--scenario={scen}", duration=7.0)
    texts = [e["text"] for e in s["events"]]
    fs = [e for e in s["events"] if e["text"].startswith("sensor failsafe")]
    assert len(fs) == 1 and "fin neutral" in fs[0]["text"], texts
    assert "sensor data back: failsafe cleared" in texts
    assert s["runtime"]["failsafe_events"] == 1 and not s["runtime"]["failsafe_at_end"]
    k = s["sil"]["kills"][0]
    assert k["at_s"] == 3.0 and k["restarted_at_sim_s"] == pytest.approx(4.0)
    d = rows(tmp_path / "o")
    t = d[:, C["t"]]
    assert t[599] == pytest.approx(2.995) and t[600] == pytest.approx(4.0)
    assert len(d) == 600 + 600 and t[-1] == pytest.approx(6.995)
    assert (d[:, C["status"]] < 10).all()  # no supervisor action: the sample clock stopped
    assert s["link"]["autopilot"]["plant"]["time_gaps"] == 1
    assert json.loads((tmp_path / "o" / "plant_r1" / "plant_summary.json").read_text())[
        "resumed"] == {"from_step": 600, "at_step": 800}


# --- CORE and the envelope (latched) ---------------------------------------------------------
def _first_t(d: np.ndarray, cond) -> float:
    i = np.flatnonzero(cond(d))
    assert len(i), "the condition never held"
    return float(d[i[0], C["t"]])


@pytest.mark.parametrize("trig,param,fin,cond", [
    # the paper's law: its first update (w1 jumps by ~150) exceeds 50 (the field preset's
    # projection keeps every estimate within 5)
    ("CORE", "FS_EST_MAX=50 --preset paper", NEUTRAL, None),
    ("HEIGHT", "FS_HEIGHT_M=2", SURF, lambda d: -d[:, C["z_e"]] > 2.0),
    ("PITCH", "FS_PITCH_DEG=5", SURF, lambda d: np.abs(d[:, C["theta"]]) > math.radians(5)),
    ("DEPTH", "FS_DEPTH_MAX_M=16", SURF, lambda d: d[:, C["z"]] > 16.0),
])
def test_latched_trigger(tmp_path, trig, param, fin, cond):
    """At the first step whose (measured) value crosses the bound, the stated action from that
    step to the end (latched: no RECOVERED, still active at the end)."""
    name, *more = param.split()
    s = sil(tmp_path, f"--param={name}", *more, duration=5.0)
    t = ev_time(s, "FAILSAFE", trig)
    assert t is not None, s["failsafe"]
    ap = rows(tmp_path, "autopilot/log.csv")  # what the autopilot measured
    stated = 0.0 if cond is None else _first_t(ap, cond)
    assert abs(t - stated) <= EPS, (t, stated)
    assert_action(between(ap, t), fin)
    assert ev_time(s, "RECOVERED", trig) is None and trig in s["failsafe"]["active_at_end"]


# --- GCS lost / operator recovery (paced at real time) -------------------------------------------
def _gcs(port: int):
    return mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                      source_component=190)


def test_gcs_lost_and_back(tmp_path, procs):
    """FS_GCS_TMO_S = 1: heartbeats (MAV_TYPE_GCS) stop for 2.5 s -> GCS failsafe 1 s after the
    last one (simulated time = the autopilot's GCS clock in lockstep; --speed=1 keeps it close
    to wall time), fin -15 deg; they resume -> RECOVERED FS_RECOVER_S later. The heartbeat times
    are read back from the autopilot's tlog (stamped with the same clock)."""
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=8", "--speed=1",
                     "--no-plots", "--quiet", "--param=FS_GCS_TMO_S=1", f"--out={tmp_path}"])
    ports = wait_file(tmp_path / "ports.json", proc=p)
    gcs = _gcs(ports["gcs_port"])
    t0 = time.monotonic()
    try:
        while p.poll() is None and time.monotonic() - t0 < 30:
            el = time.monotonic() - t0
            if not 2.0 <= el < 4.5:
                gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.1)
    finally:
        gcs.close()
    assert p.wait(30) == 0, p.communicate()
    s = json.loads((tmp_path / "summary.json").read_text())
    t = ev_time(s, "FAILSAFE", "GCS")
    tr = ev_time(s, "RECOVERED", "GCS")
    assert t is not None and tr is not None, s["failsafe"]
    hb = []
    epoch = s["sil"]["tlog_epoch_s"]  # lockstep tlog stamps: epoch + simulated time
    tl = mavutil.mavlink_connection(str(tmp_path / "autopilot" / "autopilot.tlog"))
    while (m := tl.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcSystem() == 255 and m.type == M.MAV_TYPE_GCS:
            hb.append(m._timestamp - epoch)
    hb = np.array(hb)
    last = hb[hb < t].max()
    # FS_GCS_TMO_S = 1 (event times are printed to the ms: allow that rounding)
    assert 1.0 - 1e-3 <= t - last <= 1.0 + H + 1e-3, (t, last)
    back = hb[hb > t].min()
    assert back + P.fs_recover_s - 1e-3 <= tr <= back + P.fs_recover_s + 2 * H + 1e-3
    assert_action(between(rows(tmp_path, "autopilot/log.csv"), t, tr), SURF)
    assert (between(rows(tmp_path), tr + H)[:, C["status"]] < 10).all()


def test_rearm_clears_a_latched_failsafe(tmp_path, procs):
    """CORE latched (the paper's law, FS_EST_MAX = 20000, exceeded at 1.18 s): raising FS_EST_MAX does
    not clear it (latched); disarm + arm by COMMAND_LONG does: CLEARED CORE by operator, and the
    law flies again."""
    p = procs.start([PY, "-m", "sim_plant.processes.sil", *CASE_I, "--duration=6", "--speed=2",
                     "--no-plots", "--quiet", "--param=FS_EST_MAX=20000", "--preset=paper",
                     "--param=GCS_ARMED_EDIT=1",  # FS_EST_MAX is raised while armed
                     f"--out={tmp_path}"])
    ports = wait_file(tmp_path / "ports.json", proc=p)
    gcs = _gcs(ports["gcs_port"])

    def wait(type_, cond, timeout=5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            m = gcs.recv_match(type=type_, blocking=True, timeout=0.2)
            if m is not None and cond(m):
                return m
        return None

    try:
        assert wait("STATUSTEXT", lambda m: m.text.startswith("FAILSAFE CORE")) is not None
        gcs.mav.param_set_send(1, 1, b"FS_EST_MAX", 1e6, M.MAV_PARAM_TYPE_REAL32)
        assert wait("PARAM_VALUE", lambda m: m.param_id == "FS_EST_MAX"
                    and m.param_value == 1e6) is not None
        time.sleep(0.3)
        for arm in (0.0, 1.0):
            gcs.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0,
                                      0, 0)
            ack = wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        # (the CLEARED STATUSTEXT came with the ACK; it is checked in the summary below)
    finally:
        gcs.close()
    assert p.wait(30) == 0, p.communicate()
    s = json.loads((tmp_path / "summary.json").read_text())
    t = ev_time(s, "FAILSAFE", "CORE")
    tc = next(float(e.split("t=")[1].split("s")[0]) for e in s["failsafe"]["events"]
              if e.startswith("CLEARED CORE by operator"))
    assert t is not None and t < 2.0 and t < tc
    assert ev_time(s, "RECOVERED", "CORE") is None  # latched: only the operator clears it
    d = rows(tmp_path)
    before = between(rows(tmp_path, "autopilot/log.csv"), t, tc)
    st = before[:, C["status"]]
    assert set(np.unique(st)) <= {10.0, 12.0} and (st == 12).any()  # overridden, then disarmed
    assert_action(before[st == 12], NEUTRAL)  # CORE's action: hold level pitch
    assert np.all(before[st == 10, C["delta_c"]] == 0.0)  # disarmed: fin 0
    after = between(d, tc + H)
    assert len(after) and (after[:, C["status"]] < 10).all()  # the law's command again
    assert "CORE" not in s["failsafe"]["active_at_end"]


# --- packet loss in real time ------------------------------------------------------------------
def test_ten_percent_loss_in_real_time_still_converges(tmp_path):
    """--clock realtime, 10 % of the datagrams dropped both ways (tools/loss_sweep.py runs the
    60 s sweep): the saturated law still brings Case I onto the path (settle about 19 s, as
    without loss). Lenient on timing (shared machine): only convergence is asserted, plus that
    the loss really happened."""
    s = sil(tmp_path, "--clock=realtime", "--udp-drop=0.1", "--fault-seed=1", duration=25.0,
            timeout=120)
    f = s["faults"]
    for side in ("autopilot", "plant"):
        c = f[side]["udp_sent"]
        assert 0.05 * c["seen"] < c["dropped"] < 0.15 * c["seen"], c
    assert s["realtime"]["ticks_without_new_sample"] > 0.05 * s["realtime"]["ticks"]
    assert abs(s["final_z_e"]) < 0.05, s["final_z_e"]
    assert s["settle_time_s"] is not None and s["settle_time_s"] < 24.0
