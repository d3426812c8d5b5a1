"""sim_plant/plots3d.py: the four figures of a 3-D survey run, from a synthetic lawnmower log
(4 north-south legs of 200 m, 3 semicircular turns of radius 20 m, bottom following at 5 m
over an analytic rough seabed). The files are written, not trivial, byte-identical across two
renders, carry no matplotlib version; NaN columns, an empty log and missing columns neither
crash nor pass silently (a missing required column is a ValueError naming it)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS

pytest.importorskip("matplotlib")

from sim_plant import plots3d  # noqa: E402

LATERAL = ("y", "phi", "psi", "v", "p", "r", "rudder", "rudder_c", "xi", "y_e", "chi_e", "r_d",
           "r_e", "s_h", "x_dh", "y_dh", "seg", "h_saturated")
COLUMNS: tuple[str, ...] = (*LOG_COLUMNS, *LATERAL)
LEG_M, R_M, N_LEGS, U_MS, DT_S, ALT_M = 200.0, 20.0, 4, 1.5, 0.5, 5.0
NAMES = ("map.png", "view3d.png", "altitude_along_track.png", "fins3d.png")


def seabed(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """A rough analytic seabed [m, down positive] at north xs, east ys [m]."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    return (30.0 + 3.0 * np.sin(xs / 40.0) + 2.0 * np.cos(ys / 25.0)
            + 0.6 * np.sin(0.31 * xs + 0.17 * ys) + 0.02 * xs)


def _lawnmower(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The planned path at arc lengths s [m]: x north, y east [m], heading psi [rad], seg
    (even: leg k/2, odd: a turn). Legs alternate north and south, 2 R apart eastward."""
    turn = math.pi * R_M
    period = LEG_M + turn
    k = np.minimum(np.floor(s / period), N_LEGS - 1).astype(int)
    r = s - k * period
    north = k % 2 == 0
    in_leg = (r <= LEG_M) | (k == N_LEGS - 1)
    x = np.where(north, r, LEG_M - r)
    y = 2.0 * R_M * k
    psi = np.where(north, 0.0, math.pi)
    seg = 2.0 * k
    a = (r - LEG_M) / R_M  # the angle turned [rad], in a turn
    sgn = np.where(north, 1.0, -1.0)  # turning east: right after a north leg, left after south
    xt = np.where(north, LEG_M, 0.0) + sgn * R_M * np.sin(a)
    yt = y + R_M * (1.0 - np.cos(a))
    x = np.where(in_leg, x, xt)
    y = np.where(in_leg, y, yt)
    psi = np.where(in_leg, psi, np.where(north, a, math.pi - a))
    seg = np.where(in_leg, seg, seg + 1.0)
    return x, y, psi, seg


def make_log() -> np.ndarray:
    """The synthetic log: one row per DT_S, COLUMNS in order (SI units, rad)."""
    total = N_LEGS * LEG_M + (N_LEGS - 1) * math.pi * R_M
    t = np.arange(0.0, total / U_MS, DT_S)
    s = U_MS * t
    xp, yp, psi, seg = _lawnmower(s)
    rng = np.random.default_rng(7)
    turn = seg % 2 == 1
    period = LEG_M + math.pi * R_M
    frac = np.clip((s % period - LEG_M) / (math.pi * R_M), 0.0, 1.0)  # of the turn flown
    # the cross-track error [m], to starboard of the heading: wider in the turns
    y_e = 0.4 * np.sin(t / 9.0) + np.where(turn, 1.5 * np.sin(np.pi * frac), 0.0)
    x = xp - y_e * np.sin(psi)
    y = yp + y_e * np.cos(psi)
    alt_true = ALT_M + 0.6 * np.sin(t / 15.0) - np.where(turn, 1.2, 0.0)
    b = seabed(x, y)
    z = b - alt_true
    d = {n: np.full(t.shape, np.nan) for n in COLUMNS}
    d.update(t=t, x=x, y=y, z=z, psi=psi, seg=seg, xi=s, s_h=s, x_dh=xp, y_dh=yp, y_e=y_e,
             u=np.full(t.shape, U_MS), alt_true=alt_true, b_true=b,
             alt_hat=alt_true + rng.normal(0.0, 0.1, t.shape), b_hat=b,
             theta=np.radians(3.0 * np.sin(t / 7.0)), phi=np.where(turn, np.radians(8.0), 0.0),
             delta=np.radians(np.clip(25.0 * np.sin(t / 5.0), -30, 30)),
             delta_c=np.radians(np.clip(33.0 * np.sin(t / 5.0), -40, 40)),
             rudder=np.where(turn, np.radians(-20.0), np.radians(2.0 * np.sin(t / 3.0))),
             rudder_c=np.where(turn, np.radians(-24.0), np.radians(2.2 * np.sin(t / 3.0))),
             saturated=(np.abs(33.0 * np.sin(t / 5.0)) > 30).astype(float),
             h_saturated=np.zeros(t.shape), bf_mode=np.zeros(t.shape))
    return np.column_stack([d[n] for n in COLUMNS])


def planned_path() -> np.ndarray:
    """The planned path, (N, 2) x, y [m]."""
    total = N_LEGS * LEG_M + (N_LEGS - 1) * math.pi * R_M
    x, y, _, _ = _lawnmower(np.linspace(0.0, total, 600))
    return np.column_stack((x, y))


@pytest.fixture(scope="module")
def renders(tmp_path_factory) -> tuple[list[Path], list[Path]]:
    """The four figures of the synthetic run, rendered twice."""
    data = make_log()
    kw = dict(seabed_depth=seabed, path_xy=planned_path(), set_point_m=ALT_M)
    a = plots3d.plot_run3d(COLUMNS, data, tmp_path_factory.mktemp("a") / "figs", **kw)
    b = plots3d.plot_run3d(COLUMNS, data, tmp_path_factory.mktemp("b"), **kw)
    return a, b


def test_synthetic_log_is_a_lawnmower():
    data = make_log()
    c = {n: i for i, n in enumerate(COLUMNS)}
    seg = data[:, c["seg"]]
    assert set(np.unique(seg).tolist()) == {0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0}
    step = np.hypot(np.diff(data[:, c["x"]]), np.diff(data[:, c["y"]]))
    assert step.max() < 3 * U_MS * DT_S  # a continuous track: no jump at a leg/turn joint
    assert np.all(data[:, c["alt_true"]] > 2.5)


def test_four_files_written_nontrivial_identical(renders):
    a, b = renders
    assert [p.name for p in a] == list(NAMES) == [p.name for p in b]
    for pa, pb in zip(a, b, strict=True):
        assert pa.is_file() and pa.stat().st_size > 10_000, (pa, pa.stat().st_size)
        assert pa.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert pa.read_bytes() == pb.read_bytes(), pa.name


def test_no_matplotlib_version_in_the_png(renders):
    for p in renders[0]:
        assert b"Matplotlib" not in p.read_bytes() and b"Software" not in p.read_bytes()


def test_nan_columns_do_not_crash(tmp_path):
    """No seabed, no xi, no seg, no fins, no attitude: every figure still drawn, and different
    from the full one (the notes instead of the curves)."""
    data = make_log()
    c = {n: i for i, n in enumerate(COLUMNS)}
    for n in ("alt_true", "alt_hat", "b_true", "b_hat", "xi", "seg", "y_e", "rudder",
              "rudder_c", "delta", "delta_c", "phi", "theta", "h_saturated", "saturated"):
        data[:, c[n]] = np.nan
    files = plots3d.plot_run3d(COLUMNS, data, tmp_path / "nan", set_point_m=ALT_M)
    full = plots3d.plot_run3d(COLUMNS, make_log(), tmp_path / "full", set_point_m=ALT_M)
    for p, q in zip(files, full, strict=True):
        assert p.stat().st_size > 5_000
        assert p.read_bytes() != q.read_bytes(), p.name


def test_seabed_nan_or_flat(tmp_path):
    """A seabed callable that answers NaN everywhere, or a scalar (a flat seabed)."""
    data = make_log()
    for name, fn in (("nan", lambda xs, ys: np.full(np.shape(xs), np.nan)),
                     ("flat", lambda xs, ys: 30.0)):
        p = plots3d.plot_map(COLUMNS, data, tmp_path / f"map_{name}.png", seabed_depth=fn)
        q = plots3d.plot_3d(COLUMNS, data, tmp_path / f"v3_{name}.png", seabed_depth=fn)
        assert p.stat().st_size > 5_000 and q.stat().st_size > 5_000


def test_positions_all_nan(tmp_path):
    data = make_log()[:50]
    c = {n: i for i, n in enumerate(COLUMNS)}
    data[:, [c["x"], c["y"], c["z"]]] = np.nan
    for p in plots3d.plot_run3d(COLUMNS, data, tmp_path, seabed_depth=seabed,
                                set_point_m=ALT_M):
        assert p.is_file()


@pytest.mark.parametrize("empty", [np.zeros((0, len(COLUMNS))), np.array([]), []])
def test_empty_log_says_no_data(tmp_path, empty):
    files = plots3d.plot_run3d(COLUMNS, empty, tmp_path, seabed_depth=seabed,
                               path_xy=planned_path(), set_point_m=ALT_M)
    assert [p.name for p in files] == list(NAMES)
    blank = plots3d._no_data(tmp_path / "blank.png", "")
    for p in files:
        assert p.stat().st_size > 2_000
        assert p.read_bytes() != blank.read_bytes()  # the title differs, the "no data" stays


@pytest.mark.parametrize("missing", plots3d.REQUIRED)
def test_missing_required_column_is_named(tmp_path, missing):
    data = make_log()[:20]
    keep = [i for i, n in enumerate(COLUMNS) if n != missing]
    cols = [COLUMNS[i] for i in keep]
    for fn in (plots3d.plot_map, plots3d.plot_3d, plots3d.plot_altitude_along_track,
               plots3d.plot_fins):
        with pytest.raises(ValueError, match=f"'{missing}'"):
            fn(cols, data[:, keep], tmp_path / "x.png")
    with pytest.raises(ValueError, match=f"'{missing}'"):
        plots3d.plot_run3d(cols, data[:, keep], tmp_path)
    with pytest.raises(ValueError, match=f"'{missing}'"):  # the empty log too
        plots3d.plot_run3d(cols, np.zeros((0, len(cols))), tmp_path)
    assert not (tmp_path / "x.png").exists()


def test_only_the_required_columns(tmp_path):
    """A log of t, x, y, z only (every optional column missing): the four figures, the
    along-track axis the distance flown."""
    c = {n: i for i, n in enumerate(COLUMNS)}
    data = make_log()[:, [c[n] for n in plots3d.REQUIRED]]
    files = plots3d.plot_run3d(plots3d.REQUIRED, data, tmp_path, seabed_depth=seabed)
    assert all(p.stat().st_size > 5_000 for p in files)


def test_shape_mismatch_and_bad_path(tmp_path):
    with pytest.raises(ValueError, match="columns"):
        plots3d.plot_fins(COLUMNS, np.zeros((3, 4)), tmp_path / "f.png")
    with pytest.raises(ValueError, match="path_xy"):
        plots3d.plot_map(COLUMNS, make_log()[:10], tmp_path / "m.png", path_xy=np.zeros(5))


def test_single_row(tmp_path):
    for p in plots3d.plot_run3d(COLUMNS, make_log()[0], tmp_path, seabed_depth=seabed,
                                set_point_m=ALT_M):
        assert p.is_file()
