"""Every figure of the simulator, in one module: a run's (``auv-sim run``, ``auv-sil``: the
path, the errors, the fin, the seabed) and the studies' (the paper's figures, the campaign's,
the seabed study's). matplotlib is imported inside each function: without the sim extra (a
flight-only install) importing this module works and drawing raises ImportError
(:data:`PLOTS_NEED_SIM` is the line the commands print then)."""

from __future__ import annotations

import math
from pathlib import Path as FsPath

import numpy as np

from autopilot.path import SinusoidPath
from autopilot.record import LOG_COLUMNS
from autopilot.seabed import MODE

__all__ = ["PLOTS_NEED_SIM", "plot_run", "plot_seabed", "paper_figures", "region_map",
           "campaign_figures", "seabed_family", "seabed_alt_error", "seabed_known_vs_online"]

#: said once (stderr) when matplotlib is missing: a flight-only install, ``pip install .``
PLOTS_NEED_SIM = "plots need the sim extra (pip install '.[sim]'); the run goes on without them"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(rows: np.ndarray, out: FsPath, path=None, title: str = "",
             alt_set: float | None = None) -> list[FsPath]:
    """path.png (path vs desired path: the log's own x_d, z_d with bottom following),
    errors.png (z_e, v_e: measured, and true where the log has them), fin.png (delta_c, delta),
    and seabed.png where the log has a seabed (:func:`plot_seabed`; ``alt_set`` [m] the
    altitude set-point)."""
    plt = _plt()
    path = path or SinusoidPath()
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    t = rows[:, c["t"]]
    s = rows[:, c["s"]]
    if np.isfinite(rows[:, c["bf_mode"]]).any():  # bottom following: the online path
        xd, zd = rows[:, c["x_d"]], rows[:, c["z_d"]]
    else:
        xd = np.array([path.derivs(v)[0] for v in s])
        zd = np.array([path.derivs(v)[1] for v in s])
    files = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(xd, zd, "k--", label="desired path p_d(s)")
    ax.plot(rows[:, c["x"]], rows[:, c["z"]], "b", label="vehicle")
    ax.invert_yaxis()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z (depth) [m]")
    ax.set_title(f"{title} path")
    ax.legend()
    ax.grid(True)
    files.append(out / "path.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    z_t, v_t = rows[:, c["z_e_true"]], rows[:, c["v_e_true"]]
    has_true = bool(np.isfinite(z_t).any())
    a1.plot(t, rows[:, c["z_e"]], color="tab:blue", alpha=0.5 if has_true else 1.0,
            label="measured (the autopilot's)")
    a2.plot(t, np.degrees(rows[:, c["v_e"]]), color="tab:blue", alpha=0.5 if has_true else 1.0)
    if has_true:
        a1.plot(t, z_t, color="k", lw=1.0, label="true state")
        a2.plot(t, np.degrees(v_t), color="k", lw=1.0)
        a1.legend(loc="upper right")
    a1.set_ylabel("z_e [m]")
    a1.grid(True)
    a2.set_ylabel("v_e [deg]")
    a2.set_xlabel("t [s]")
    a2.grid(True)
    a1.set_title(f"{title} guidance errors")
    files.append(out / "errors.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.degrees(rows[:, c["delta_c"]]), label="command delta_c")
    ax.plot(t, np.degrees(rows[:, c["delta"]]), label="fin angle delta")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[deg]")
    ax.set_title(f"{title} fin")
    ax.legend()
    ax.grid(True)
    files.append(out / "fin.png")
    fig.tight_layout()
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    if np.isfinite(rows[:, c["b_true"]]).any() or np.isfinite(rows[:, c["b_hat"]]).any():
        files.append(plot_seabed(rows, out / "seabed.png", title, alt_set))
    return files


def plot_seabed(rows: np.ndarray, file: FsPath, title: str = "",
                alt_set: float | None = None) -> FsPath:
    """seabed.png: above, against x (depth axis down), the true seabed (b_true), its estimate
    (b_hat), the path (z_d) and the vehicle (z); below, against t, the altitude, true
    (alt_true) and estimated (alt_hat), with the set-point ``alt_set`` [m]."""
    plt = _plt()
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    col = lambda n: rows[:, c[n]]  # noqa: E731
    x, t = col("x"), col("t")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5))
    for name, style, label in (("b_true", dict(color="saddlebrown", lw=2.0), "true seabed"),
                               ("b_hat", dict(color="tab:orange", lw=1.0), "estimated seabed"),
                               ("z_d", dict(color="k", ls="--", lw=1.0), "path z_d"),
                               ("z", dict(color="tab:blue", lw=1.2), "vehicle z")):
        v = col(name)
        if np.isfinite(v).any():
            a1.plot(x, v, label=label, **style)
    a1.invert_yaxis()
    a1.set_xlabel("x [m]")
    a1.set_ylabel("depth [m]")
    a1.set_title(f"{title} seabed and path")
    a1.legend(loc="best", fontsize="small")
    a1.grid(True)
    for name, style, label in (("alt_true", dict(color="k", lw=1.2), "true altitude"),
                               ("alt_hat", dict(color="tab:orange", lw=1.0),
                                "estimated altitude")):
        v = col(name)
        if np.isfinite(v).any():
            a2.plot(t, v, label=label, **style)
    if alt_set is not None:
        a2.axhline(alt_set, color="tab:green", ls=":", label=f"set-point {alt_set:g} m")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("altitude [m]")
    a2.legend(loc="best", fontsize="small")
    a2.grid(True)
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return file


# --- the paper (sim_plant.studies.paper) ------------------------------------------------------
# --------------------------------------------------------------------------------- figures
_PAPER_COL = {"backstepping": "tab:red", "unsaturated": "tab:blue", "saturated": "tab:green"}


def paper_figures(out: FsPath, runs: dict, dc_max_deg: float) -> dict[str, str]:
    """The paper's Figs. 6-12 of the runs of :func:`sim_plant.studies.paper.reproduce`
    (``runs``: key -> a Run with ``col(name)``) into ``out``; ``dc_max_deg`` the command
    limit drawn. Returns {figure key: file name}."""
    plt = _plt()
    path = SinusoidPath()
    figs: dict[str, str] = {}

    def save(fig, name: str, key: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        figs[key] = name

    ctrls = ("backstepping", "unsaturated", "saturated")
    for suffix, title in (("", "mechanical fin limit +-30 deg"), ("_idealfin", "ideal fin")):
        # Fig. 6: paths
        fig, ax = plt.subplots(figsize=(8, 3.6))
        sx = np.linspace(-1, 60, 400)
        ax.plot(path.a * sx, [path.derivs(s)[1] for s in sx], "k--", label="desired path (40)")
        for c in ctrls:
            r = runs[f"case1_{c}{suffix}"]
            ax.plot(r.col("x"), r.col("z"), color=_PAPER_COL[c], label=c)
        ax.invert_yaxis()
        ax.set(xlabel="x [m]", ylabel="z [m] (down)", title=f"Fig. 6 - Case I paths ({title})")
        ax.legend(fontsize=8)
        save(fig, f"fig06_case1_paths{suffix}.png", f"fig6{suffix}")
        # Fig. 7: errors
        fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        for c in ctrls:
            r = runs[f"case1_{c}{suffix}"]
            axs[0].plot(r.col("t"), r.col("z_e"), color=_PAPER_COL[c], label=c)
            axs[1].plot(r.col("t"), np.degrees(r.col("v_e")), color=_PAPER_COL[c], label=c)
        axs[0].set(ylabel="z_e [m]", title=f"Fig. 7 - Case I errors ({title})")
        axs[1].set(ylabel="v_e [deg]", xlabel="t [s]")
        axs[0].legend(fontsize=8)
        save(fig, f"fig07_case1_errors{suffix}.png", f"fig7{suffix}")
        # Fig. 8: pitch rate
        fig, ax = plt.subplots(figsize=(8, 3.4))
        for c in ctrls:
            r = runs[f"case1_{c}{suffix}"]
            ax.plot(r.col("t"), r.col("q"), color=_PAPER_COL[c], label=c, lw=0.8)
        ax.set(xlabel="t [s]", ylabel="q [rad/s]", title=f"Fig. 8 - Case I pitch rate ({title})")
        ax.legend(fontsize=8)
        save(fig, f"fig08_case1_pitch_rate{suffix}.png", f"fig8{suffix}")
        # Fig. 9: fin commands (symlog: the benchmarks reach thousands of degrees)
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        for c in ctrls:
            r = runs[f"case1_{c}{suffix}"]
            dc = np.degrees(r.col("delta_c"))
            axs[0].plot(r.col("t"), dc, color=_PAPER_COL[c], label=c, lw=0.8)
            axs[1].plot(r.col("t"), dc, color=_PAPER_COL[c], label=c, lw=0.8)
        axs[0].set_yscale("symlog", linthresh=30)
        axs[0].set(ylabel="delta_c [deg] (symlog)", title=f"Fig. 9 - Case I fin commands ({title})")
        for a in axs:
            a.axhline(dc_max_deg, color="k", ls=":", lw=0.8)
            a.axhline(-dc_max_deg, color="k", ls=":", lw=0.8)
        axs[1].set(ylim=(-60, 60), ylabel="delta_c [deg] (zoom)", xlabel="t [s]")
        axs[0].legend(fontsize=8)
        save(fig, f"fig09_case1_fin_commands{suffix}.png", f"fig9{suffix}")

    for suffix, title in (("", "paper's law"), ("_bounded", "bounded adaptation"),
                          ("_field", "field preset")):
        fig, ax = plt.subplots(figsize=(8, 3.6))
        sx = np.linspace(-10, 60, 400)
        ax.plot(path.a * sx, [path.derivs(s)[1] for s in sx], "r--", label="desired path (40)")
        for i in range(1, 5):
            r = runs[f"case2_state{i}{suffix}"]
            ax.plot(r.col("x"), r.col("z"), label=f"state {i}")
        ax.invert_yaxis()
        ax.set(xlabel="x [m]", ylabel="z [m] (down)", title=f"Fig. 10 - Case II paths ({title})")
        ax.legend(fontsize=8)
        save(fig, f"fig10_case2_paths{suffix}.png", f"fig10{suffix}")
        fig, axs = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
        for i in range(1, 5):
            r = runs[f"case2_state{i}{suffix}"]
            axs[0].plot(r.col("t"), r.col("x_e"), label=f"state {i}")
            axs[1].plot(r.col("t"), r.col("z_e"))
            axs[2].plot(r.col("t"), np.degrees(r.col("v_e")))
        axs[0].set(ylabel="x_e [m]", title=f"Fig. 11 - Case II errors ({title})")
        axs[1].set(ylabel="z_e [m]")
        axs[2].set(ylabel="v_e [deg]", xlabel="t [s]")
        axs[0].legend(fontsize=8)
        save(fig, f"fig11_case2_errors{suffix}.png", f"fig11{suffix}")
        fig, axs = plt.subplots(2, 1, figsize=(8, 5.5))
        for i in range(1, 5):
            r = runs[f"case2_state{i}{suffix}"]
            (ln,) = axs[0].plot(r.col("t"), np.degrees(r.col("delta_c")), lw=0.7, alpha=0.6,
                                label=f"state {i} delta_c")
            axs[0].plot(r.col("t"), np.degrees(r.col("delta")), lw=1.2, color=ln.get_color(),
                        ls="--", label=f"state {i} delta")
        r = runs[f"case2_state1{suffix}"]
        m = r.col("t") <= 20.0
        axs[1].plot(r.col("t")[m], np.degrees(r.col("delta_c"))[m], label="delta_c (state 1)")
        axs[1].plot(r.col("t")[m], np.degrees(r.col("delta"))[m], label="delta (state 1)")
        axs[0].set(ylabel="[deg]", title=f"Fig. 12 - fin angle vs command ({title})")
        axs[1].set(ylabel="[deg]", xlabel="t [s] (first 20 s, state 1)")
        axs[0].legend(fontsize=6, ncol=4)
        axs[1].legend(fontsize=8)
        save(fig, f"fig12_case2_fin{suffix}.png", f"fig12{suffix}")
    return figs


# --- the campaign (sim_plant.studies.campaign) ------------------------------------------------
def region_map(z: np.ndarray, th: np.ndarray, st: np.ndarray, out: FsPath) -> FsPath:
    """``out/region_map.png``: the settle time [s] (NaN: no convergence) over the grid of
    initial depths ``z`` [m] and pitches ``th`` [rad] (sim_plant.studies.campaign)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    pc = ax.pcolormesh(z - 20.0, th, st, shading="nearest", cmap="viridis", vmin=0, vmax=60)
    bad = np.isnan(st)
    ax.scatter((z - 20.0)[bad], th[bad], marker="x", c="r", label="no convergence in 60 s")
    fig.colorbar(pc, ax=ax, label="settle time [s] (|z_e| < 0.05 m, |v_e| < 1 deg)")
    ax.set(xlabel="initial offset z0 - 20 m (+ below the path)", ylabel="theta0 [rad]",
           title="Convergence region, nominal REMUS, saturated controller, x0 = -4 m")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / "region_map.png", dpi=110)
    plt.close(fig)
    return out / "region_map.png"


def campaign_figures(by: dict[str, list[dict]], out: FsPath, allowed: float, lim: float) -> None:
    """``region.png``, ``settle_hist.png``, ``trim.png`` of the campaign's rows per preset
    (``by``), the feasible trim ``allowed`` and the fin limit ``lim`` [deg]."""
    plt = _plt()
    k = max(1, len(by))
    fig, axs = plt.subplots(1, k, figsize=(5.5 * k, 4.2), sharey=True, squeeze=False)
    for ax, (v, rs) in zip(axs[0], by.items(), strict=False):
        for sel, col, lab in ((lambda r: r["feasible"] and r["success"], "tab:green", "converged"),
                              (lambda r: r["feasible"] and not r["success"], "tab:red",
                               "feasible, did not"),
                              (lambda r: not r["feasible"], "0.7", "infeasible")):
            pts = [(r["z0"] - 20.0, r["theta0"]) for r in rs if sel(r)]
            if pts:
                a = np.array(pts)
                ax.scatter(a[:, 0], a[:, 1], s=8, c=col, label=f"{lab} ({len(pts)})")
        ax.set(title=f"{v}: initial state", xlabel="z0 - 20 m (initial offset, + below path)")
        ax.legend(fontsize=8)
    axs[0][0].set_ylabel("theta0 [rad]")
    fig.tight_layout()
    fig.savefig(out / "region.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for v, rs in by.items():
        st = [r["settle_s"] for r in rs if r["success"] and r["feasible"]]
        if st:
            ax.hist(st, bins=40, alpha=0.6, label=v)
    ax.set(xlabel="settle time [s]", ylabel="runs", title="Settle-time distribution (feasible)")
    if by:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "settle_hist.png", dpi=110)
    plt.close(fig)
    fig, axs = plt.subplots(1, k, figsize=(5.5 * k, 4.0), sharey=True, squeeze=False)
    for ax, (v, rs) in zip(axs[0], by.items(), strict=False):
        for ok, col, lab in ((True, "tab:green", "success"), (False, "tab:red", "failure")):
            pts = [(r["disturbance"], r["trim_max_deg"]) for r in rs
                   if r["success"] == ok and r["trim_max_deg"] is not None]
            if pts:
                a = np.array(pts)
                ax.scatter(a[:, 0], a[:, 1], s=8, c=col, label=f"{lab} ({len(pts)})")
        ax.axhline(allowed, color="k", ls="--", lw=1, label=f"feasible <= {allowed:.0f} deg")
        ax.axhline(lim, color="k", lw=1, label=f"fin limit {lim:.0f} deg")
        ax.set(title=f"{v}", xlabel="disturbance scale of (39)")
        ax.legend(fontsize=8)
    axs[0][0].set_ylabel("max |trim fin| [deg]")
    fig.tight_layout()
    fig.savefig(out / "trim.png", dpi=110)
    plt.close(fig)


# --- the seabed study (sim_plant.studies.seabed_study) ---------------------------------------
_MODE_COLOR = {"HOLD": "tab:olive", "CLIMB": "tab:purple", "STEEP": "tab:orange",
               "CLOSE": "tab:red"}


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where mask is True."""
    m = np.concatenate(([False], mask, [False]))
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def _shade_modes(ax, xs: np.ndarray, mode: np.ndarray) -> None:
    seen = set()
    for name, col in _MODE_COLOR.items():
        for a, b in _true_runs(mode == MODE[name]):
            lab = name if name not in seen else None
            seen.add(name)
            ax.axvspan(xs[a], xs[min(b, len(xs) - 1)], color=col, alpha=0.2, lw=0, label=lab)


def seabed_family(r: dict, path: FsPath, dpi: float) -> None:
    """One run of the seabed study (its ``_trace``): the seabed, its estimate, the path and the
    vehicle against x, the bottom-following modes shaded."""
    plt = _plt()
    tr = r["_trace"]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    x = tr["x"]
    _shade_modes(ax, x, tr["bf_mode"])
    ax.fill_between(x, tr["b_true"], np.nanmax(tr["b_true"]) + 1.0, color="tan", alpha=0.6,
                    lw=0)
    ax.plot(x, tr["b_true"], color="saddlebrown", lw=1.2, label="seabed b (true)")
    ax.plot(x, tr["b_hat"], color="k", lw=0.6, ls=":", label="estimate b_hat")
    ax.plot(x, tr["z_d"], color="tab:green", lw=0.9, ls="--", label="path z_d")
    ax.plot(x, tr["z"], color="tab:blue", lw=1.2, label="vehicle z")
    if r["collisions"]:
        ax.plot([x[-1]], [tr["z"][-1]], "rx", ms=10, mew=2, label="collision")
    ax.invert_yaxis()
    mn = r["min_altitude_all_m"]
    ax.set(xlabel="x [m]", ylabel="depth [m] (down)",
           title=f"{r['family']}, {r['altitude_m']:g} m, {r['condition']}: {r['verdict']}, "
           f"min altitude {mn:.2f} m, rms {r['altitude_error_rms_m'] or math.nan:.2f} m")
    ax.legend(fontsize=7, loc="upper right", ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def seabed_alt_error(rs: list[dict], alt: float, path: FsPath, band_m: float, dpi: float) -> None:
    """The altitude error of the seabed study's runs ``rs`` at the set-point ``alt`` [m], the
    settle band +-``band_m`` [m] shaded."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    cmap = plt.get_cmap("tab10")
    for k, r in enumerate(rs):
        tr = r["_trace"]
        ax.plot(tr["t"], tr["alt_true"] - alt, lw=0.8, color=cmap(k % 10), label=r["family"])
        if r["collisions"]:
            ax.plot([tr["t"][-1]], [tr["alt_true"][-1] - alt], "x", color=cmap(k % 10), ms=9,
                    mew=2)
    ax.axhspan(-band_m, band_m, color="0.85", lw=0)
    ax.axhline(-alt, color="saddlebrown", lw=1.0, ls="--", label="seabed (altitude 0)")
    ax.axhline(-0.5 * alt, color="r", lw=0.6, ls=":", label="half the set-point")
    lo = max(-alt - 0.3, -6.0)
    ax.set_ylim(lo, 4.0)
    ax.set(xlabel="t [s]", ylabel="altitude - set-point [m]",
           title=f"altitude error, set-point {alt:g} m, 0.1 m noise (x: collision; "
           f"band +-{band_m} m)")
    ax.legend(fontsize=7, ncol=4, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def seabed_known_vs_online(known: dict, online: dict, path: FsPath, alt_m: float, band_m: float,
                           dpi: float) -> None:
    """The paper seabed flown on the known path and on the path from the sensors (set-point
    ``alt_m`` [m], band +-``band_m`` [m])."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6))
    tk, to = known["_trace"], online["_trace"]
    a1.plot(tk["x"], tk["b_true"], color="saddlebrown", lw=1.2, label="seabed")
    a1.plot(tk["x"], tk["z_d"], color="tab:green", lw=0.8, ls="--", label="known path (40)")
    a1.plot(tk["x"], tk["z"], color="tab:blue", lw=1.1, label="z, path known")
    a1.plot(to["x"], to["z_d"], color="tab:orange", lw=0.8, ls="--", label="online path z_d")
    a1.plot(to["x"], to["z"], color="tab:red", lw=1.1, label="z, path from the sensors")
    a1.invert_yaxis()
    a1.set(xlabel="x [m]", ylabel="depth [m] (down)",
           title="paper seabed, 5 m, 0.1 m noise: path known vs path unknown")
    a1.legend(fontsize=7, ncol=3)
    a2.plot(tk["t"], tk["alt_true"] - alt_m, color="tab:blue", lw=1.0, label="path known")
    a2.plot(to["t"], to["alt_true"] - alt_m, color="tab:red", lw=1.0,
            label="path from the sensors")
    a2.axhspan(-band_m, band_m, color="0.85", lw=0, label="+-0.25 m")
    a2.set_ylim(-1.0, 6.0)
    a2.set(xlabel="t [s]", ylabel="altitude - 5 m [m]")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
