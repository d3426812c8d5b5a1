"""Plant, in-process closed loop, determinism, bad input, and the auv-sim command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from autopilot import core
from autopilot.params import preset_values
from autopilot.record import LOG_COLUMNS
from autopilot.vehicle import load_vehicle
from sim_plant.closed_loop import RunSpec, run
from sim_plant.models.plant import Plant, PlantError
from sim_plant.studies.paper import CASE_II_STATES, excursions, fin_time_constant_s, reversals

AUV_SIM = [sys.executable, "-m", "sim_plant.cli"]


def test_fin_lag_is_first_order_and_limited() -> None:
    p = Plant(load_vehicle(), disturbance_scale=0.0)
    s = p.initial(0.0, 20.0, 0.0)
    s1 = p.advance(0.0, s, 0.2, 0.1)  # one lambda
    assert s1.delta == pytest.approx(0.2 * (1 - math.exp(-1.0)), rel=1e-6)
    s2 = p.advance(0.0, s, 10.0, 2.0)  # far beyond the limit
    assert s2.delta == pytest.approx(math.radians(30), rel=1e-6)
    assert p.clamp_command(float("nan")) == 0.0


def test_plant_kinematics_1_straight_run() -> None:
    p = Plant(load_vehicle(), disturbance_scale=0.0)
    s = p.initial(0.0, 20.0, 0.0)
    d = p.deriv(0.0, s, 0.0)
    assert d[0] == pytest.approx(1.25) and d[1] == pytest.approx(0.0)  # (1)
    assert d[3] == 0.0  # constant surge (Assumption 2)


@pytest.mark.parametrize("bad", [(math.nan, 15, 0), (0, math.inf, 0), (0, 15, 2.0)])
def test_plant_refuses_bad_initial_state(bad) -> None:
    with pytest.raises(PlantError):
        Plant(load_vehicle()).initial(*bad)


@pytest.mark.parametrize("preset,z_tol", [("paper", 0.01), ("field", 0.03)])
@pytest.mark.parametrize("state", CASE_II_STATES)
def test_case_ii_converges(state, preset, z_tol) -> None:
    """Both presets from the four states: settled, on the path (the field preset's lower gains
    near the path track it within 2-3 cm, the paper's high-gain law within 1 cm)."""
    res = run(RunSpec(controller="saturated", initial=state, duration_s=60.0,
                      params=preset_values(preset)))
    s = res.summary
    assert s["finite"] and s["steps"] == 12000
    assert s["settle_time_s"] is not None and s["settle_time_s"] < 25.0
    assert abs(s["final_z_e"]) < z_tol and abs(s["final_v_e"]) < math.radians(0.5)
    assert s["max_abs_delta_c_deg"] <= 30.0 + 1e-9


def test_log_has_the_required_columns() -> None:
    need = "t,x,z,theta,w,q,delta,delta_c,x_e,z_e,v_e,q_e,s".split(",")
    assert list(LOG_COLUMNS[: len(need)]) == need


def test_bad_measurement_is_rejected_never_nan(cfg_factory) -> None:
    for ctrl in ("backstepping", "unsaturated", "saturated"):
        cfg = cfg_factory(ctrl)
        st = core.initial_state(cfg)
        m = core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)
        st, out = core.step(cfg, st, m)
        good = out.delta_c
        for bad in (math.nan, math.inf, -math.inf):
            for i in range(7):
                fields = list(m)
                fields[i] = bad
                st2, out2 = core.step(cfg, st, core.Measurement(*fields))
                assert out2.status == core.STATUS_REJECTED_INPUT
                assert out2.delta_c == good and math.isfinite(out2.delta_c)
                assert st2.rejected == st.rejected + 1 and st2.s == st.s
                assert st2.W is st.W


def test_nonfinite_update_is_not_committed(cfg_factory) -> None:
    cfg = cfg_factory("unsaturated")
    st = core.initial_state(cfg)
    W = np.full_like(st.W, 1e308)
    st = st._replace(W=W)
    m = core.Measurement(0.0, -4.0, 15.0, 0.0, 1.25, 0.0, 0.0)
    st2, out = core.step(cfg, st, m)
    assert out.status == core.STATUS_NONFINITE_UPDATE
    assert st2.W is W and st2.nonfinite == 1 and math.isfinite(out.delta_c)


def test_metric_helpers() -> None:
    t = np.arange(0, 10, 0.01)
    y = 40 * np.sin(2 * np.pi * t)  # 10 periods: 20 extrema, each a reversal
    assert reversals(y, 5.0) == 20
    assert reversals(np.linspace(0, 100, 50), 5.0) == 0
    assert excursions(t, y, 30.0, 2.0) == 4
    c = np.where(t < 5, 0.3, -0.2)
    d = np.zeros_like(t)
    for k in range(len(t) - 1):  # exact ZOH first-order lag, lambda = 0.1
        d[k + 1] = c[k] + (d[k] - c[k]) * math.exp(-0.01 / 0.1)
    assert fin_time_constant_s(t, c, d, 1.0) == pytest.approx(0.1, rel=1e-9)


def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([*AUV_SIM, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_cli_run_writes_log_and_summary_and_is_byte_identical(tmp_path) -> None:
    args = ["run", "--controller", "saturated", "--initial=-4,15,0", "--duration", "8"]
    r1 = _cli(*args, "--out", str(tmp_path / "a"))
    r2 = _cli(*args, "--out", str(tmp_path / "b"))
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr
    a = (tmp_path / "a" / "log.csv").read_bytes()
    assert a == (tmp_path / "b" / "log.csv").read_bytes()
    assert a.startswith(b"t,x,z,theta,w,q,delta,delta_c,x_e,z_e,v_e,q_e,s,")
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    for k in ("settle_time_s", "max_abs_delta_c_deg", "iae_z_e", "final_z_e", "final_v_e",
              "steps", "finite"):
        assert k in s
    assert s["steps"] == 1600 and s["finite"] is True


def test_cli_options_rate_param_disturbance_vehicle(tmp_path) -> None:
    veh = tmp_path / "v.toml"
    src = (load_vehicle.__globals__["resources"].files("autopilot") / "data" / "remus100.toml")
    veh.write_text(src.read_text().replace("value = 1.25", "value = 1.5"))
    r = _cli("run", "--duration", "2", "--rate", "50", "--param", "GUID_K1=2.0",
             "--param", "ctrl_k3=10", "--disturbance", "0", "--vehicle", str(veh),
             "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["steps"] == 100 and s["rate_hz"] == 50.0
    assert s["scenario"]["params"] == {"GUID_K1": 2.0, "CTRL_K3": 10.0, "CTRL_RATE_HZ": 50.0,
                                       "CTRL_TYPE": 2}
    u = np.loadtxt(tmp_path / "o" / "log.csv", delimiter=",", skiprows=1)[:, LOG_COLUMNS.index("u")]
    assert (u == 1.5).all()


@pytest.mark.parametrize(
    "args",
    [
        ["--initial=nan,15,0"],
        ["--initial=-4,inf,0"],
        ["--initial=-4,15,3"],
        ["--initial=-4,15"],
        ["--controller", "pid"],
        ["--param", "GUID_K1=nan"],
        ["--param", "GUID_K1=-1"],
        ["--param", "NO_SUCH=1"],
        ["--param", "FZ_N_MF=2.5"],
        ["--param", "FZ_N_MF=7", "--param", "FZ_IN_MASK=63"],
        ["--rate", "inf"],
        ["--rate", "1e6"],
        ["--duration", "nan"],
        ["--disturbance", "-1"],
        ["--vehicle", "/no/such/file.toml"],
    ],
)
def test_cli_bad_input_one_line_error(tmp_path, args) -> None:
    r = _cli("run", "--duration", "1", *args, "--out", str(tmp_path / "o"))
    assert r.returncode == 2, (args, r.stdout, r.stderr)
    err = r.stderr.strip()
    assert "Traceback" not in r.stderr and len(err.splitlines()) == 1, r.stderr
    assert err.startswith("auv-sim: error:")


def test_cli_bad_vehicle_file(tmp_path) -> None:
    p = tmp_path / "bad.toml"
    for text in ("not = [toml", "[coefficients]\nm = { value = 1 }\n"):
        p.write_text(text)
        r = _cli("run", "--duration", "1", "--vehicle", str(p), "--out", str(tmp_path / "o"))
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_plant_fast_rhs_matches_the_model_equations() -> None:
    v = load_vehicle()
    p = Plant(v, disturbance_scale=0.7)
    for s in [(1.0, 20.0, 0.1, 1.25, 0.2, -0.3, 0.05), (0, 0, -0.5, 1.25, -0.4, 0.6, -0.4)]:
        t = 3.3
        dw, dq = v.disturbance(t, 0.7)
        d = p.deriv(t, s, 0.2)
        x, z, th, u, w, q, de = s
        assert d[0] == pytest.approx(u * math.cos(th) + w * math.sin(th), rel=1e-14)
        assert d[1] == pytest.approx(-u * math.sin(th) + w * math.cos(th), rel=1e-14)
        assert d[4] == pytest.approx(v.f_w(u, w, q, th, dw), rel=1e-12)
        assert d[5] == pytest.approx(v.f_q(u, w, q, th, dq) + v.g_q(u) * de, rel=1e-12)
        assert d[6] == pytest.approx((0.2 - de) / 0.1, rel=1e-14)
