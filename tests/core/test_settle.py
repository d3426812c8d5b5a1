"""Settle time that means settled, on the true state (issue 11, item 2): the band must hold for
SETTLE_HOLD_S before the end; the figures are on the true guidance errors where the log has
them (auv-sim run, the SIL's merged log), on the measured ones where not (the autopilot's own
log), and the summary says which."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.params import preset_values
from autopilot.path import SinusoidPath
from autopilot.record import (
    LOG_COLUMNS,
    N_CYCLE_COLUMNS,
    SETTLE_HOLD_S,
    LogRow,
    measured_row,
    read_log_csv,
)
from sim_plant.analysis import summarise, true_errors, with_truth
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.sensors import SensorModel
from sim_plant.processes.sil_merge import merge_logs

C = {c: i for i, c in enumerate(LOG_COLUMNS)}
H = 0.01


def _log(n: int, enter_k: int, true: bool) -> np.ndarray:
    """n rows at H, errors 1 m / 5 deg before row enter_k and 1 cm / 0.1 deg from it on, in
    the measured columns and (``true``) the true ones, or NaN true errors."""
    d = np.zeros((n, len(LOG_COLUMNS)))
    d[:, C["t"]] = np.arange(n) * H
    out = np.arange(n) < enter_k
    for ze, ve in (("z_e", "v_e"), ("z_e_true", "v_e_true")):
        d[:, C[ze]] = np.where(out, 1.0, 0.01)
        d[:, C[ve]] = np.where(out, math.radians(5.0), math.radians(0.1))
    if not true:
        d[:, C["z_e_true"]] = d[:, C["v_e_true"]] = math.nan
    return d


@pytest.mark.parametrize("true", [True, False])
def test_entering_the_band_in_the_last_moment_is_not_settled(true: bool) -> None:
    """60 s at 100 Hz entering the band 0.03 s before the end: None (the rule before reported
    59.97 s); entering 5.1 s before the end: that time; exactly SETTLE_HOLD_S: settled."""
    assert SETTLE_HOLD_S == 5.0
    s = summarise(_log(6000, 5997, true), H)
    assert s["settle_time_s"] is None and s["settle_time_measured_s"] is None
    assert s["settle_tolerance"] == {"z_e_m": 0.05, "v_e_deg": 1.0, "hold_s": 5.0}
    assert s["fin"]["from_s"] == pytest.approx(30.0)  # not settled: the second half
    s = summarise(_log(6000, 5490, true), H)
    assert s["settle_time_s"] == pytest.approx(54.9) and s["fin"]["from_s"] == s["settle_time_s"]
    assert s["settle_time_measured_s"] == s["settle_time_s"]
    assert summarise(_log(6000, 5500, true), H)["settle_time_s"] == pytest.approx(55.0)
    assert summarise(_log(6000, 5501, true), H)["settle_time_s"] is None
    assert s["error_basis"] == ("true" if true else "measured") and s["finite"]


def test_basis_true_measured_and_mixed() -> None:
    """The true errors decide where known: a log whose measured errors never settle but whose
    true ones do settles at the true time, the measured time (None) beside it; IAE and the
    final errors are the true ones. Rows without truth (NaN true errors) use the measured ones
    ("mixed"); an Inf true error is not finite, a NaN one is "not known"."""
    d = _log(6000, 2000, True)
    d[:, C["z_e"]] += 0.2 * (np.arange(6000) % 2)  # the measured error leaves the band
    s = summarise(d, H)
    assert s["error_basis"] == "true" and s["settle_time_s"] == pytest.approx(20.0)
    assert s["settle_time_measured_s"] is None
    assert s["final_z_e"] == 0.01 and s["iae_z_e"] == pytest.approx(20.0 + 0.4, rel=1e-9)
    d[:3000, C["z_e_true"]] = d[:3000, C["v_e_true"]] = math.nan
    m = summarise(d, H)
    assert m["error_basis"] == "mixed" and m["settle_time_s"] == pytest.approx(30.0)
    assert m["finite"]
    d[10, C["z_e_true"]] = math.inf
    assert not summarise(d, H)["finite"]
    d = _log(6000, 2000, False)
    d[5, C["x_meas"]] = math.nan  # a NaN anywhere else is still not finite
    assert not summarise(d, H)["finite"]


def test_rows_are_completed_the_same_way_by_every_runner() -> None:
    """A cycle's row (29 fields) completed without truth (the autopilot process) or with it
    (auv-sim, the SIL merge); the old columns keep their places and values."""
    cyc = tuple.__new__(LogRow, tuple(float(i) for i in range(N_CYCLE_COLUMNS)))
    assert LOG_COLUMNS[N_CYCLE_COLUMNS:] == ("x_meas", "z_meas", "theta_meas", "w_meas",
                                             "q_meas", "z_e_true", "v_e_true", "b_true",
                                             "alt_true")
    m = measured_row(cyc)
    assert type(m) is LogRow and m[:N_CYCLE_COLUMNS] == cyc
    assert (m.x_meas, m.z_meas, m.theta_meas, m.w_meas, m.q_meas) == (1.0, 2.0, 3.0, 4.0, 5.0)
    assert math.isnan(m.z_e_true) and math.isnan(m.v_e_true)
    assert measured_row(m) is m
    r = cyc._replace(t=9.0)  # the real-time loop re-stamps a cycle's row
    assert type(r) is LogRow and r[0] == 9.0 and r[1:-2] == m[1:-2] and math.isnan(r[-1])
    p = SinusoidPath()
    for r in (cyc, m):  # a cycle's row, or an autopilot log's complete row
        t = with_truth(r, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0, 0.1, path=p)
        assert t[1:7] == (-4.0, 15.0, 0.0, 0.0, 0.0, 0.1) and t[13] == 1.25
        assert t[7:13] == cyc[7:13] and t[14:N_CYCLE_COLUMNS] == cyc[14:]
        assert (t.x_meas, t.z_meas, t.theta_meas, t.w_meas, t.q_meas) == (1.0, 2.0, 3.0, 4.0, 5.0)
        assert (t.z_e_true, t.v_e_true) == true_errors(p, 12.0, -4.0, 15.0, 0.0, 1.25, 0.0)


def test_exact_sensors_true_errors_are_the_measured_ones() -> None:
    """Without noise the true errors are the autopilot's own, bit for bit (the same function
    of guidance.py on the same state and s): both settle times agree (Case I: 18.85 s). The
    paper's law: it has no input filters (the field preset's law sees filtered z and theta)."""
    r = run(RunSpec(duration_s=30.0, params=preset_values("paper")))
    d, s = r.data, r.summary
    assert np.array_equal(d[:, C["z_e"]], d[:, C["z_e_true"]])
    assert np.array_equal(d[:, C["v_e"]], d[:, C["v_e_true"]])
    assert np.array_equal(d[:, C["x"]], d[:, C["x_meas"]])
    assert s["error_basis"] == "true" and s["finite"]
    assert s["settle_time_s"] == s["settle_time_measured_s"] == pytest.approx(18.85)


def test_noisy_run_settles_on_the_truth_not_on_the_measurement() -> None:
    """Case I, typical noise drawn white (seed 0): the measured z_e keeps leaving the 0.05 m band
    (noise of 0.02 m sigma in z, 0.05 m in x), so the measured basis never settles; the true
    state settles, and settle_time_s is the true one, with the measured (None) beside it. The
    paper's law, which sees the raw measurement (no input filters)."""
    r = run(RunSpec(sensors=SensorModel(noise_scale=1.0, seed=0, kind="white"),
                    params=preset_values("paper")))
    d, s = r.data, r.summary
    late = d[:, C["t"]] > 30.0
    assert np.abs(d[late, C["z_e"]]).max() > 0.05  # the measurement leaves the band ...
    assert np.abs(d[late, C["z_e_true"]]).max() < 0.05  # ... the vehicle does not
    assert s["error_basis"] == "true" and s["finite"]
    assert s["settle_time_measured_s"] is None
    assert s["settle_time_s"] is not None and 18.0 < s["settle_time_s"] < 25.0
    assert s["fin"]["from_s"] == s["settle_time_s"]
    assert s["final_z_e"] == d[-1, C["z_e_true"]]
    assert not np.array_equal(d[:, C["x"]], d[:, C["x_meas"]])  # the measured state is kept


def test_sil_merged_log_has_the_true_errors(tmp_path: Path) -> None:
    """auv-sil (MAVLink chain, lockstep, noise on): the merged log's true errors are finite on
    every row and its summary's basis is the truth; the autopilot's own log has NaN true errors
    and its summary is on the measured errors, still finite. A plant log missing for part of
    the run (a killed plant) gives the "mixed" basis."""
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "sim_plant.processes.sil", "--initial=-4,15,0",
                        "--duration=3", "--sensor-noise=1", "--no-plots", "--quiet",
                        f"--out={out}"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    _, d = read_log_csv(out / "log.csv")
    assert np.isfinite(d[:, C["z_e_true"]]).all() and np.isfinite(d[:, C["v_e_true"]]).all()
    assert not np.array_equal(d[:, C["z_e"]], d[:, C["z_e_true"]])  # noise: they differ
    s = json.loads((out / "summary.json").read_text())
    assert s["error_basis"] == "true" and s["finite"] and "settle_time_measured_s" in s
    _, a = read_log_csv(out / "autopilot" / "log.csv")
    assert np.isnan(a[:, C["z_e_true"]]).all()
    assert np.array_equal(a[:, C["x"]], a[:, C["x_meas"]])
    sa = json.loads((out / "autopilot" / "summary.json").read_text())
    assert sa["error_basis"] == "measured" and sa["finite"]
    # the truth of the first half only: the rows after it keep the autopilot's errors
    ph = (out / "plant" / "plant.csv").read_text().splitlines(keepends=True)
    half = tmp_path / "half.csv"
    half.write_text("".join(ph[: 1 + (len(ph) - 1) // 2]))
    m = merge_logs(out / "autopilot" / "log.csv", [half], keep_unmatched=True,
                   path=SinusoidPath())
    assert len(m) == len(d)
    assert summarise(m, 0.005)["error_basis"] == "mixed"
