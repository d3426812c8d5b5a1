"""The figures of a 3-D (6-DOF) survey run: what a marine-robotics engineer looks at first.

* :func:`plot_map` (``map.png``): the top view, east (y) across and north (x) up at equal
  scale, over the seabed depth contours, with the planned path, the flown track (its turns
  highlighted), start and end markers, a north arrow and a scale bar in metres;
* :func:`plot_3d` (``view3d.png``): the track over the seabed surface in 3-D, depth down;
* :func:`plot_altitude_along_track` (``altitude_along_track.png``): the altitude above the
  seabed and the cross-track error against the along-track distance, turns shaded;
* :func:`plot_fins` (``fins3d.png``): elevator, rudder (angle and command, with their limits)
  and the roll and pitch against time;
* :func:`plot_run3d`: all four into a directory.

Every function takes the log as ``columns`` (the column names, as in the header of log.csv:
:data:`autopilot.record.LOG_COLUMNS` then the lateral columns ``y``, ``phi``, ``psi``, ``v``,
``p``, ``r``, ``rudder``, ``rudder_c``, ``xi``, ``y_e``, ``chi_e``, ``r_d``, ``r_e``, ``s_h``,
``x_dh``, ``y_dh``, ``seg``, ``h_saturated``) and ``data`` (one row per control step, SI units,
rad). x is north, y east, z depth (down positive) [m]. The columns :data:`REQUIRED` must be
there (else ``ValueError`` naming the first one missing); any other column may be missing or
all NaN: its curve is left out and the panel says so. A log with no rows gives a figure saying
"no data".

The PNGs are byte-identical run to run: the Agg backend (as :mod:`sim_plant.plots`), fixed
sizes, dpi, legend places and view angles, and no ``Software`` (matplotlib version) entry in
the PNG metadata, so the bytes do not change with the matplotlib release either. matplotlib is
imported inside each function (a flight-only install imports this module;
drawing raises ImportError, :data:`sim_plant.plots.PLOTS_NEED_SIM`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["REQUIRED", "SeabedDepth", "plot_map", "plot_3d", "plot_altitude_along_track",
           "plot_fins", "plot_run3d"]

#: The columns every figure needs: time [s] and the NED position x north, y east, z depth [m].
REQUIRED: tuple[str, ...] = ("t", "x", "y", "z")

#: A vectorised seabed: ``depth(xs, ys)`` [m, down positive] at the north positions ``xs`` and
#: east positions ``ys`` [m] (1-D arrays of one length; a scalar answer is a flat seabed).
SeabedDepth = Callable[[np.ndarray, np.ndarray], Any]

_DPI = 110
#: PNG metadata: no "Software: Matplotlib version ..." (byte-identical across releases too).
_PNG_META: dict[str, str | None] = {"Software": None}
_LEG = "tab:red"  # the flown track on a straight leg
_TURN = "gold"  # ... and in a turn (odd seg), drawn with a black outline
_PLAN = "k"  # the planned path, dashed
_SEABED_CMAP = "Blues"  # deeper is darker
_NOTE = dict(ha="center", va="center", fontsize=9, color="0.35",
             bbox=dict(boxstyle="round", fc="white", ec="0.6", alpha=0.9))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class _Log:
    """The log's columns by name: a missing optional column reads as all NaN."""

    def __init__(self, columns: Sequence[str], data: Any) -> None:
        self.names = [str(c) for c in columns]
        for name in REQUIRED:
            if name not in self.names:
                raise ValueError(f"log has no column {name!r} (required: {', '.join(REQUIRED)})")
        a = np.asarray(data, dtype=float)
        if a.size == 0:
            a = np.zeros((0, len(self.names)))
        elif a.ndim == 1:
            a = a.reshape(1, -1)
        if a.ndim != 2 or a.shape[1] != len(self.names):
            raise ValueError(f"log data of shape {a.shape} does not match its "
                             f"{len(self.names)} columns")
        self.a = a
        self.idx = {n: i for i, n in enumerate(self.names)}

    @property
    def n(self) -> int:
        """The number of rows."""
        return int(self.a.shape[0])

    def col(self, name: str) -> np.ndarray:
        """The column ``name`` (all NaN when the log has none)."""
        i = self.idx.get(name)
        return np.full(self.n, np.nan) if i is None else self.a[:, i]

    def has(self, name: str) -> bool:
        """True when the column is there and has a finite value."""
        return bool(np.isfinite(self.col(name)).any())


def _save(plt, fig, out_png: Path | str) -> Path:
    """Save ``fig`` as a reproducible PNG (dpi 110, no Software metadata) and close it."""
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=_DPI, metadata=_PNG_META)
    plt.close(fig)
    return out


def _no_data(out_png: Path | str, title: str, what: str = "no data") -> Path:
    """A figure saying ``what`` (an empty log)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.set_axis_off()
    ax.text(0.5, 0.5, what, transform=ax.transAxes, ha="center", va="center", fontsize=20,
            color="0.4")
    ax.set_title(title)
    return _save(plt, fig, out_png)


def _note(ax, text: str, y: float = 0.5) -> None:
    """A grey boxed note in the middle of a 2-D panel (axes coordinates)."""
    ax.text(0.5, y, text, transform=ax.transAxes, **_NOTE)


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where ``mask`` is True."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def _turn_mask(log: _Log) -> np.ndarray:
    """True on the rows in a turn: ``seg`` odd (NaN or missing: no turn)."""
    seg = log.col("seg")
    ok = np.isfinite(seg)
    out = np.zeros(log.n, dtype=bool)
    out[ok] = np.round(seg[ok]).astype(np.int64) % 2 == 1
    return out


def _nice(v: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``v`` (> 0)."""
    if not (v > 0 and math.isfinite(v)):
        return 1.0
    e = 10.0 ** math.floor(math.log10(v))
    return max(m * e for m in (1.0, 2.0, 5.0) if m * e <= v * (1 + 1e-12))


def _seabed_grid(seabed_depth: SeabedDepth, xs: np.ndarray, ys: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seabed depth [m] on the grid of north ``xs`` x east ``ys`` [m]: (X, Y, D), each of
    shape (len(xs), len(ys)); the callable is given the grid flattened (1-D)."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    d = np.asarray(seabed_depth(X.ravel(), Y.ravel()), dtype=float)
    D = np.broadcast_to(d.reshape(X.shape) if d.size == X.size else d, X.shape).copy()
    return X, Y, D


def _extent(log: _Log, path_xy: np.ndarray | None, frac: float = 0.12, least: float = 5.0
            ) -> tuple[float, float, float, float] | None:
    """(x_min, x_max, y_min, y_max) [m] of the track and the planned path, plus a margin
    (``frac`` of the larger span, at least ``least`` m); None with no finite position."""
    x, y = log.col("x"), log.col("y")
    if path_xy is not None and len(path_xy):
        x = np.concatenate((x, path_xy[:, 0]))
        y = np.concatenate((y, path_xy[:, 1]))
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return None
    x0, x1, y0, y1 = x[ok].min(), x[ok].max(), y[ok].min(), y[ok].max()
    m = max(least, frac * max(x1 - x0, y1 - y0))
    return float(x0 - m), float(x1 + m), float(y0 - m), float(y1 + m)


def _path_array(path_xy: Any) -> np.ndarray | None:
    """``path_xy`` as an (N, 2) float array of (x north, y east) [m], or None."""
    if path_xy is None:
        return None
    p = np.asarray(path_xy, dtype=float)
    if p.size == 0:
        return None
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"path_xy must be an (N, 2) array of x, y; got shape {p.shape}")
    return p


def _along_track(log: _Log) -> tuple[np.ndarray, str]:
    """The along-track distance [m] and its axis label: ``xi`` where the log has it, else the
    cumulative horizontal distance flown (hypot of the x, y steps)."""
    if log.has("xi"):
        return log.col("xi"), "along-track distance xi [m]"
    x, y = log.col("x"), log.col("y")
    d = np.hypot(np.diff(x), np.diff(y))
    d[~np.isfinite(d)] = 0.0
    return np.concatenate(([0.0], np.cumsum(d)))[: log.n], "horizontal distance flown [m]"


def _headroom(ax, frac: float = 0.3) -> None:
    """Raise the top of a panel by ``frac`` of its span: room for the legend above the data."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + frac * (hi - lo))


def _shade_turns(ax, xs: np.ndarray, turn: np.ndarray, label: bool = True) -> None:
    """Shade the along-``xs`` spans where ``turn`` (odd seg) holds."""
    first = True
    for a, b in _true_runs(turn):
        lo, hi = xs[a], xs[min(b, len(xs) - 1)]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            continue
        ax.axvspan(min(lo, hi), max(lo, hi), color="0.6", alpha=0.25, lw=0,
                   label="turn (odd seg)" if (label and first) else None)
        first = False


def plot_map(columns: Sequence[str], data: Any, out_png: Path | str, *,
             seabed_depth: SeabedDepth | None = None, path_xy: Any = None,
             title: str = "") -> Path:
    """The top view (``map.png``): east y [m] across, north x [m] up, equal scale.

    ``seabed_depth`` (a vectorised ``depth(xs, ys)`` [m], see :data:`SeabedDepth`) gives the
    filled depth contours (colourbar "seabed depth [m]") over the track's extent plus a margin;
    ``path_xy`` ((N, 2): x, y [m]) the planned path, dashed. The flown track is red on the
    straight legs and gold in the turns (``seg`` odd); start and end are marked; a north arrow
    and a scale bar [m] are drawn. Returns the file written."""
    log = _Log(columns, data)
    path = _path_array(path_xy)
    title = title or "survey track (top view)"
    if log.n == 0:
        return _no_data(out_png, title)
    plt = _plt()
    import matplotlib.patheffects as pe
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    fig, ax = plt.subplots(figsize=(8, 8))
    ext = _extent(log, path)
    x, y = log.col("x"), log.col("y")
    if ext is None:
        _note(ax, "no position data (x, y all NaN)")
        ax.set_title(title)
        return _save(plt, fig, out_png)
    x0, x1, y0, y1 = ext
    if seabed_depth is not None:
        X, Y, D = _seabed_grid(seabed_depth, np.linspace(x0, x1, 121), np.linspace(y0, y1, 121))
        if np.isfinite(D).any() and np.nanmax(D) > np.nanmin(D):
            cf = ax.contourf(Y, X, D, levels=14, cmap=_SEABED_CMAP)
            cs = ax.contour(Y, X, D, levels=cf.levels[::2], colors="0.25", linewidths=0.4)
            ax.clabel(cs, fmt="%.1f", fontsize=6, inline=True)
            fig.colorbar(cf, ax=ax, label="seabed depth [m]", shrink=0.8)
        elif np.isfinite(D).any():
            _note(ax, f"flat seabed at {np.nanmax(D):.1f} m", y=0.04)
        else:
            _note(ax, "seabed depth not defined over the track", y=0.04)
    if path is not None:
        ax.plot(path[:, 1], path[:, 0], color=_PLAN, ls="--", lw=1.0, label="planned path")
    ax.plot(y, x, color=_LEG, lw=1.4, label="flown track")
    turn = _turn_mask(log)
    first = True
    for a, b in _true_runs(turn):  # each turn joined to its neighbours: no gaps in the line
        sl = slice(max(a - 1, 0), min(b + 1, log.n))
        ax.plot(y[sl], x[sl], color=_TURN, lw=2.2, label="flown, in a turn" if first else None,
                path_effects=[pe.withStroke(linewidth=3.6, foreground="k")])
        first = False
    ok = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    ax.plot(y[ok[0]], x[ok[0]], "^", ms=10, mfc="limegreen", mec="k", label="start", zorder=5)
    ax.plot(y[ok[-1]], x[ok[-1]], "s", ms=9, mfc="white", mec="k", label="end", zorder=5)
    ax.set_xlim(y0, y1)
    ax.set_ylim(x0, x1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_title(title)
    ax.grid(True, lw=0.4, alpha=0.6)
    bar = _nice(0.2 * (y1 - y0))
    ax.add_artist(AnchoredSizeBar(ax.transData, bar, f"{bar:g} m", loc="lower left",
                                  pad=0.5, borderpad=0.6, sep=4, frameon=True, size_vertical=0))
    ax.annotate("N", xy=(0.96, 0.97), xytext=(0.96, 0.86), xycoords="axes fraction",
                ha="center", va="center", fontsize=11, fontweight="bold",
                arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5))
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    return _save(plt, fig, out_png)


def plot_3d(columns: Sequence[str], data: Any, out_png: Path | str, *,
            seabed_depth: SeabedDepth | None = None, title: str = "") -> Path:
    """The 3-D view (``view3d.png``): the track (red legs, gold turns) over the seabed surface
    of ``seabed_depth`` [m] (a vectorised ``depth(xs, ys)``), east y and north x across, depth
    z [m] down (the z axis inverted), with the track's shadow on the seabed (grey). The box is
    to scale across; depth is exaggerated (the factor in the title) to at least 0.3 of the
    larger horizontal span. Returns the file written."""
    log = _Log(columns, data)
    title = title or "survey track over the seabed (3-D)"
    if log.n == 0:
        return _no_data(out_png, title)
    plt = _plt()
    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(projection="3d")
    x, y, z = log.col("x"), log.col("y"), log.col("z")
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if not ok.any():
        ax.text2D(0.5, 0.5, "no position data (x, y, z all NaN)", transform=ax.transAxes,
                  **_NOTE)
        ax.set_title(title)
        return _save(plt, fig, out_png)
    ext = _extent(log, None, frac=0.08, least=3.0)
    assert ext is not None
    x0, x1, y0, y1 = ext
    zs = [z[ok]]
    bed_note = "no seabed given"
    if seabed_depth is not None:
        X, Y, D = _seabed_grid(seabed_depth, np.linspace(x0, x1, 45), np.linspace(y0, y1, 45))
        if np.isfinite(D).any():
            ax.plot_surface(Y, X, D, cmap=_SEABED_CMAP, alpha=0.55, linewidth=0,
                            antialiased=False, rstride=1, cstride=1, zorder=1)
            zs.append(D[np.isfinite(D)])
            shadow = np.asarray(seabed_depth(x[ok], y[ok]), dtype=float)
            shadow = np.broadcast_to(shadow, x[ok].shape)
            ax.plot(y[ok], x[ok], shadow, color="0.3", lw=0.8, ls="--",
                    label="track on the seabed")
            bed_note = ""
        else:
            bed_note = "seabed depth not defined over the track"
    elif log.has("b_true"):  # no surface, the seabed under the vehicle from the log
        b = log.col("b_true")
        ax.plot(y, x, b, color="saddlebrown", lw=0.8, ls="--", label="seabed under the track")
        zs.append(b[np.isfinite(b)])
        bed_note = ""
    ax.plot(y, x, z, color=_LEG, lw=1.5, label="flown track", zorder=5)
    first = True
    for a, b_ in _true_runs(_turn_mask(log)):
        sl = slice(max(a - 1, 0), min(b_ + 1, log.n))
        ax.plot(y[sl], x[sl], z[sl], color=_TURN, lw=2.4, zorder=6,
                label="flown, in a turn" if first else None)
        first = False
    i0, i1 = np.flatnonzero(ok)[[0, -1]]
    ax.scatter([y[i0]], [x[i0]], [z[i0]], marker="^", s=60, c="limegreen", edgecolors="k",
               label="start", depthshade=False)
    ax.scatter([y[i1]], [x[i1]], [z[i1]], marker="s", s=50, c="white", edgecolors="k",
               label="end", depthshade=False)
    zall = np.concatenate(zs)
    zlo, zhi = float(zall.min()), float(zall.max())
    pad = max(0.5, 0.05 * (zhi - zlo))
    zlo, zhi = zlo - pad, zhi + pad
    hx, hy, hz = y1 - y0, x1 - x0, zhi - zlo
    exag = max(1.0, _nice(0.3 * max(hx, hy) / hz))
    ax.set_xlim(y0, y1)
    ax.set_ylim(x0, x1)
    ax.set_zlim(zlo, zhi)
    ax.invert_zaxis()
    ax.set_box_aspect((hx, hy, hz * exag))
    ax.view_init(elev=28.0, azim=-125.0)
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_zlabel("depth z [m]")
    ax.set_title(f"{title}\nvertical exaggeration x{exag:g}" + (f"; {bed_note}" if bed_note
                                                                    else ""))
    ax.legend(loc="upper left", fontsize=8)
    fig.subplots_adjust(left=0.02, right=0.95, bottom=0.03, top=0.92)
    return _save(plt, fig, out_png)


def plot_altitude_along_track(columns: Sequence[str], data: Any, out_png: Path | str, *,
                              set_point_m: float | None = None, title: str = "") -> Path:
    """``altitude_along_track.png``: above, the altitude above the seabed [m], true
    (``alt_true``, solid) and estimated (``alt_hat``, dashed), with the set-point
    ``set_point_m`` [m] and half of it (the safety bound), the lowest true altitude marked;
    below, the cross-track error ``y_e`` [m]. Both against the along-track distance ``xi`` [m]
    (the cumulative horizontal distance flown where xi is NaN), the turns (odd ``seg``)
    shaded. Returns the file written."""
    log = _Log(columns, data)
    title = title or "altitude and cross-track error along track"
    if log.n == 0:
        return _no_data(out_png, title)
    plt = _plt()
    s, s_label = _along_track(log)
    turn = _turn_mask(log)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True,
                                 gridspec_kw=dict(height_ratios=(3, 2)))
    for ax in (a1, a2):
        _shade_turns(ax, s, turn, label=ax is a1)
    at, ah = log.col("alt_true"), log.col("alt_hat")
    drawn = False
    if log.has("alt_true"):
        a1.plot(s, at, color="k", lw=1.2, label="true altitude alt_true")
        i = int(np.nanargmin(at))
        a1.plot(s[i], at[i], "v", color="tab:red", ms=8,
                label=f"lowest {at[i]:.2f} m at {s[i]:.0f} m")
        drawn = True
    if log.has("alt_hat"):
        a1.plot(s, ah, color="tab:orange", lw=1.0, ls="--", label="estimated altitude alt_hat")
        drawn = True
    if set_point_m is not None:
        a1.axhline(set_point_m, color="tab:green", ls=":", lw=1.3,
                   label=f"set-point {set_point_m:g} m")
        a1.axhline(0.5 * set_point_m, color="tab:red", ls=":", lw=1.0,
                   label=f"safety bound {0.5 * set_point_m:g} m (half the set-point)")
    a1.axhline(0.0, color="saddlebrown", lw=1.5)
    if drawn:
        lo = min(0.0, float(np.nanmin(np.concatenate([at, ah]))))
        a1.set_ylim(bottom=lo - 0.3)
        _headroom(a1, 0.2)
    else:
        _note(a1, "no altitude in this log (alt_true, alt_hat all NaN: no seabed?)")
    a1.set_ylabel("altitude above seabed [m]")
    a1.set_title(title)
    a1.grid(True, lw=0.4)
    if a1.get_legend_handles_labels()[0]:
        a1.legend(loc="upper right", fontsize=7, ncol=2, framealpha=0.9)
    if log.has("y_e"):
        ye = log.col("y_e")
        a2.plot(s, ye, color="tab:blue", lw=1.0, label="cross-track error y_e")
        a2.axhline(0.0, color="k", lw=0.6, zorder=1)
        _headroom(a2, 0.15)
        a2.legend(loc="upper right", fontsize=7, framealpha=0.9)
    else:
        _note(a2, "no cross-track error in this log (y_e all NaN)")
    a2.set_ylabel("y_e [m]")
    a2.set_xlabel(s_label)
    fin = s[np.isfinite(s)]
    if fin.size and fin.max() > fin.min():
        a2.set_xlim(float(fin.min()), float(fin.max()))
    a2.grid(True, lw=0.4)
    fig.tight_layout()
    return _save(plt, fig, out_png)


def _fin_panel(ax, log: _Log, t: np.ndarray, angle: str, cmd: str, sat: str, what: str,
               limit_deg: float | None) -> None:
    """One fin's panel: command (thin) and angle [deg], the +-limit, the clipped steps shaded
    (red) and the turns (grey)."""
    _shade_turns(ax, t, _turn_mask(log))
    drawn = False
    if log.has(cmd):
        ax.plot(t, np.degrees(log.col(cmd)), color="tab:blue", lw=0.8, alpha=0.8,
                label=f"command {cmd}")
        drawn = True
    if log.has(angle):
        ax.plot(t, np.degrees(log.col(angle)), color="k", lw=1.2, label=f"angle {angle}")
        drawn = True
    if drawn and log.has(sat):
        first = True
        for a, b in _true_runs(log.col(sat) > 0.5):
            ax.axvspan(t[a], t[min(b, log.n - 1)], color="tab:red", alpha=0.12, lw=0,
                       label="law clipped" if first else None)
            first = False
    if limit_deg is not None:
        for sgn in (1.0, -1.0):
            ax.axhline(sgn * limit_deg, color="tab:red", ls=":", lw=1.0,
                       label=f"+-{limit_deg:g} deg limit" if sgn > 0 else None)
    if drawn:
        _headroom(ax, 0.25)
        ax.legend(loc="upper right", fontsize=7, ncol=5, framealpha=0.9)
    else:
        _note(ax, f"no {what} in this log ({angle}, {cmd} all NaN)")
    ax.set_ylabel(f"{what} [deg]")
    ax.grid(True, lw=0.4)


def plot_fins(columns: Sequence[str], data: Any, out_png: Path | str, *,
              elevator_limit_deg: float | None = 30.0, rudder_limit_deg: float | None = 30.0,
              title: str = "") -> Path:
    """``fins3d.png``, against time t [s]: the elevator (``delta``, command ``delta_c``), the
    rudder (``rudder``, command ``rudder_c``), each in degrees with its +-limit [deg] (None:
    not drawn) and the steps where its law clipped shaded (``saturated``, ``h_saturated``);
    then the roll ``phi`` and pitch ``theta`` [deg]; the turns (odd ``seg``) shaded grey.
    Returns the file written."""
    log = _Log(columns, data)
    title = title or "fins and attitude"
    if log.n == 0:
        return _no_data(out_png, title)
    plt = _plt()
    t = log.col("t")
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    _fin_panel(a1, log, t, "delta", "delta_c", "saturated", "elevator", elevator_limit_deg)
    a1.set_title(title)
    _fin_panel(a2, log, t, "rudder", "rudder_c", "h_saturated", "rudder", rudder_limit_deg)
    _shade_turns(a3, t, _turn_mask(log))
    drawn = False
    for name, color, label in (("phi", "tab:purple", "roll phi"),
                               ("theta", "tab:green", "pitch theta")):
        if log.has(name):
            a3.plot(t, np.degrees(log.col(name)), color=color, lw=1.0, label=label)
            drawn = True
    if drawn:
        a3.axhline(0.0, color="k", lw=0.6, zorder=1)
        _headroom(a3, 0.25)
        a3.legend(loc="upper right", fontsize=7, ncol=2, framealpha=0.9)
    else:
        _note(a3, "no attitude in this log (phi, theta all NaN)")
    a3.set_ylabel("attitude [deg]")
    a3.set_xlabel("t [s]")
    a3.grid(True, lw=0.4)
    fig.tight_layout()
    return _save(plt, fig, out_png)


def plot_run3d(columns: Sequence[str], data: Any, out_dir: Path | str, *,
               seabed_depth: SeabedDepth | None = None, path_xy: Any = None,
               set_point_m: float | None = None, title: str = "") -> list[Path]:
    """The four figures of a 3-D run into ``out_dir`` (made if missing): map.png
    (:func:`plot_map`), view3d.png (:func:`plot_3d`), altitude_along_track.png
    (:func:`plot_altitude_along_track`, ``set_point_m`` [m]) and fins3d.png
    (:func:`plot_fins`); ``title`` (e.g. the controller) prefixes each title. Returns the
    paths, in that order."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    pre = f"{title} " if title else ""
    return [
        plot_map(columns, data, d / "map.png", seabed_depth=seabed_depth, path_xy=path_xy,
                 title=f"{pre}survey track (top view)"),
        plot_3d(columns, data, d / "view3d.png", seabed_depth=seabed_depth,
                title=f"{pre}survey track over the seabed (3-D)"),
        plot_altitude_along_track(columns, data, d / "altitude_along_track.png",
                                  set_point_m=set_point_m,
                                  title=f"{pre}altitude and cross-track error along track"),
        plot_fins(columns, data, d / "fins3d.png", title=f"{pre}fins and attitude"),
    ]
