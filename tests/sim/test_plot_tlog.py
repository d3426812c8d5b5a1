"""tools/plot_tlog.py: depth against time from the plant's tlog of a short lockstep auv-sil run
(the data plotted equal the plant's own csv within float32 rounding), and bad input -> one line,
exit 2 (pymavlink's mavgraph.py does not work with this project's matplotlib)."""

from __future__ import annotations

import importlib.util
import json
import pathlib
import subprocess

import numpy as np
import pytest

from tests.support.sil_util import PY

ROOT = pathlib.Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "plot_tlog.py"
spec = importlib.util.spec_from_file_location("plot_tlog", TOOL)
plot_tlog = importlib.util.module_from_spec(spec)
spec.loader.exec_module(plot_tlog)


@pytest.fixture(scope="module")
def sil_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("plot_tlog") / "sil"
    r = subprocess.run([PY, "-m", "sim_plant.processes.sil", "--duration", "3", "--no-plots", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out


def _tool(*args, cwd=None):
    return subprocess.run([PY, str(TOOL), *map(str, args)], capture_output=True, text=True,
                          timeout=60, cwd=cwd)


def _plant_csv(out):
    cols = (out / "plant" / "plant.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(out / "plant" / "plant.csv", delimiter=",", skiprows=1, ndmin=2)
    return data[:, cols.index("t")], data[:, cols.index("z")]


def test_depth_series_equals_the_plant_csv(sil_out):
    tlog = sil_out / "plant" / "plant.tlog"
    t, z = plot_tlog.series(str(tlog), "ODOMETRY.z")
    t_csv, z_csv = _plant_csv(sil_out)
    assert len(t) == len(t_csv) > 500  # 3 s at 200 Hz: one ODOMETRY per sample
    # lockstep: the tlog stamp is epoch + simulation time; the axis (the stamp less the epoch of
    # plant_summary.json) is the simulation time, the sample's own time_usec the same
    np.testing.assert_allclose(t, t_csv, rtol=0, atol=1e-6)
    t_usec, z_usec = plot_tlog.series(str(tlog), "ODOMETRY.z", x="time_usec")
    np.testing.assert_allclose(t_usec, t_csv, rtol=0, atol=1e-6)
    assert np.array_equal(z_usec, z)
    # float32 in the message, float64 in the csv: equal within float32 rounding (half an ulp)
    ulp = np.spacing(np.abs(z_csv).astype(np.float32)).astype(float)
    assert np.all(np.abs(z - z_csv) <= 0.5 * ulp + 1e-12), np.max(np.abs(z - z_csv))
    assert np.array_equal(z, z_csv.astype(np.float32).astype(float))


def test_time_axis_without_the_summary_starts_at_the_first_message(sil_out, tmp_path):
    """A tlog on its own (no summary beside it): time from its first message (stamped at
    simulated time 0 in lockstep), not the absolute stamps (the run's date)."""
    tlog = tmp_path / "plant.tlog"
    tlog.write_bytes((sil_out / "plant" / "plant.tlog").read_bytes())
    epoch = json.loads((sil_out / "plant" / "plant_summary.json").read_text())["tlog_epoch_s"]
    assert isinstance(epoch, int) and plot_tlog.run_epoch(str(tlog)) is None
    assert plot_tlog.run_epoch(str(sil_out / "plant" / "plant.tlog")) == epoch
    t, _ = plot_tlog.series(str(tlog), "ODOMETRY.z")
    t_csv, _ = _plant_csv(sil_out)
    np.testing.assert_allclose(t, t_csv, rtol=0, atol=1e-6)
    origin, what = plot_tlog.time_origin(str(tlog))
    assert origin == pytest.approx(epoch, abs=1e-6) and "first message" in what


def test_plot_depth_png(sil_out, tmp_path):
    png = tmp_path / "depth.png"
    r = _tool(sil_out / "plant" / "plant.tlog", "--field", "ODOMETRY.z", "--out", png)
    assert r.returncode == 0, r.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10000
    # several fields, the message's own time axis, the autopilot's tlog too
    png2 = tmp_path / "two.png"
    r = _tool(sil_out / "plant" / "plant.tlog", "--field", "ODOMETRY.z", "--field",
              "ACTUATOR_OUTPUT_STATUS.actuator[0]", "--x", "time_usec", "--out", png2)
    assert r.returncode == 0, r.stderr
    assert png2.stat().st_size > 10000


def test_list(sil_out):
    r = _tool(sil_out / "plant" / "plant.tlog", "--list")
    assert r.returncode == 0, r.stderr
    rows = {line.split()[0]: line.split()[1] for line in r.stdout.splitlines()}
    assert rows["ODOMETRY"] == "600" and "HIL_ACTUATOR_CONTROLS" in rows
    assert " z," in r.stdout
    r = _tool(sil_out / "autopilot" / "autopilot.tlog", "--list")
    assert r.returncode == 0 and "HIL_ACTUATOR_CONTROLS" in r.stdout, r.stderr


@pytest.mark.parametrize("case, args, words", [
    ("missing", ["{d}/nope.tlog", "--field", "ODOMETRY.z", "--out", "{d}/x.png"], "no such file"),
    ("not a tlog", ["{d}/text.tlog", "--field", "ODOMETRY.z", "--out", "{d}/x.png"], "not a tlog"),
    ("not a tlog, list", ["{d}/text.tlog", "--list"], "not a tlog"),
    ("empty", ["{d}/empty.tlog", "--list"], "empty"),
    ("directory", ["{d}", "--list"], "not a file"),
    ("unknown message", ["{t}", "--field", "NOSUCH.z", "--out", "{d}/x.png"], "unknown"),
    ("unknown field", ["{t}", "--field", "ODOMETRY.depth", "--out", "{d}/x.png"], "no field"),
    ("bad spec", ["{t}", "--field", "ODOMETRY", "--out", "{d}/x.png"], "bad field"),
    ("array", ["{t}", "--field", "ODOMETRY.q", "--out", "{d}/x.png"], "array"),
    ("no messages", ["{t}", "--field", "ATTITUDE.roll", "--out", "{d}/x.png"], "no ATTITUDE"),
    ("no time_usec", ["{t}", "--field", "HEARTBEAT.type", "--x", "time_usec", "--out",
                      "{d}/x.png"], "time_usec"),
    ("no field", ["{t}", "--out", "{d}/x.png"], "--field"),
    ("no out", ["{t}", "--field", "ODOMETRY.z"], "--out"),
    ("bad option", ["{t}", "--bogus"], "unrecognized"),
    ("bad x", ["{t}", "--field", "ODOMETRY.z", "--x", "foo", "--out", "{d}/x.png"], "--x"),
    ("unwritable", ["{t}", "--field", "ODOMETRY.z", "--out", "{d}/no/dir/x.png"], "cannot write"),
])
def test_bad_input_one_line_exit_2(sil_out, tmp_path, case, args, words):
    (tmp_path / "text.tlog").write_text("this is not a telemetry log\n" * 50)
    (tmp_path / "empty.tlog").write_bytes(b"")
    t = sil_out / "plant" / "plant.tlog"
    r = _tool(*(a.format(d=tmp_path, t=t) for a in args))
    assert r.returncode == 2, (case, r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("plot_tlog: error: "), r.stderr
    assert words in lines[0], lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert not (tmp_path / "x.png").exists()


def test_the_tlog_dialect_does_not_depend_on_the_process_current_one(sil_out) -> None:
    """pymavlink's mavutil keeps one dialect per process: another module that set it (here
    "minimal", which has no ODOMETRY) must not change what a tlog is read as (the failure a
    parallel test run showed)."""
    from pymavlink import mavutil

    saved = (mavutil.current_dialect, mavutil.mavlink)  # set_dialect's globals, as they were
    try:
        mavutil.set_dialect("minimal")
        t, v = plot_tlog.series(str(sil_out / "plant" / "plant.tlog"), "ODOMETRY.z")
        assert len(t) > 10
    finally:
        mavutil.current_dialect, mavutil.mavlink = saved
