"""Reproduction of the paper's Section IV (Case I and Case II): runs, figures, report.md.

Every claim of Section IV is checked by a computed criterion stated in the report, and the
numbers are the ones this project measures; where they differ from the paper's the report says
by how much and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from autopilot.params import Params, preset_values
from autopilot.record import SETTLE_HOLD_S, settle_time

from .. import plots
from ..closed_loop import RunResult, RunSpec, run, write_outputs

__all__ = ["reproduce", "CASE_II_STATES", "BOUNDED", "reversals", "fin_time_constant_s", "excursions"]

#: Table II of the paper, [x(0) m, z(0) m, theta(0) rad].
CASE_II_STATES = ((-4.0, 15.0, 0.0), (-12.0, 16.0, 0.15), (8.0, 17.0, 0.0), (6.0, 18.0, -0.15))
#: The bounded-adaptation variant shown beside the paper's law (beyond the paper).
BOUNDED = {"ROB_PROJ_W": 1.0, "ROB_PROJ_E": 0.5, "ROB_SGN_BL": 0.05}
PAPER_SETTLE_S = 14.8
#: Rate of the ideal-fin variants: the unsaturated law with an unlimited fin diverges at 200 Hz
#: (from states 1 and 3) and flies every state at 400 Hz.
IDEAL_FIN_RATE_HZ = 400.0
DC_MAX_DEG = 30.0


@dataclass
class Run:
    key: str
    label: str
    res: RunResult

    def col(self, name: str) -> np.ndarray:
        return self.res.data[:, self.res.columns.index(name)]


def reversals(y: np.ndarray, min_swing: float) -> int:
    """Direction reversals of ``y`` whose swing from the last extremum exceeds ``min_swing``."""
    n = 0
    direction = 0  # +1 rising, -1 falling, 0 not yet known
    hi = lo = float(y[0]) if len(y) else 0.0
    for v in map(float, y[1:]):
        if direction >= 0:
            hi = max(hi, v)
            if v < hi - min_swing:
                n += direction == 1
                direction, lo = -1, v
                continue
        if direction <= 0:
            lo = min(lo, v)
            if v > lo + min_swing:
                n += direction == -1
                direction, hi = 1, v
    return n


def excursions(t: np.ndarray, y_deg: np.ndarray, limit: float, t_end: float) -> int:
    """Separate intervals within t < t_end where |y| exceeds limit."""
    m = (np.abs(y_deg) > limit) & (t < t_end)
    return int(np.sum(m[1:] & ~m[:-1]) + (1 if len(m) and m[0] else 0))


def fin_time_constant_s(t: np.ndarray, delta_c: np.ndarray, delta: np.ndarray,
                        limit: float, min_gap: float = math.radians(1.0)) -> float:
    """Median time constant [s] of the fin lag seen in a log.

    Over each period the applied command c (delta_c clipped at the fin limit) is held, so a
    first-order lag gives delta_{k+1} - c = (delta_k - c) exp(-h / lambda); this inverts it on
    every step where |delta_k - c| > min_gap [rad]. NaN when no step qualifies.
    """
    h = t[1] - t[0]
    c = np.clip(delta_c[:-1], -limit, limit)
    g0 = delta[:-1] - c
    g1 = delta[1:] - c
    ok = (np.abs(g0) > min_gap) & (g1 / np.where(g0 == 0, 1, g0) > 0)
    if not ok.any():
        return math.nan
    return float(np.median(-h / np.log(g1[ok] / g0[ok])))


def _settle(r: Run, z_tol: float, v_tol_deg: float) -> float | None:
    """Settle time [s] with another band (true errors), held SETTLE_HOLD_S as the summary's."""
    t = r.col("t")
    return settle_time(t, r.col("z_e_true"), r.col("v_e_true"), float(t[1] - t[0]), z_tol,
                       math.radians(v_tol_deg))


def _tail_chatter(r: Run, t0: float = 30.0) -> float:
    """Reversals of delta_c larger than 5 deg per second after t0: 0 when the command is smooth."""
    t, dc = r.col("t"), np.degrees(r.col("delta_c"))
    m = t >= t0
    return reversals(dc[m], 5.0) / max(float(t[-1] - t0), 1e-9)


def _fmt(v: float | None, nd: int = 2) -> str:
    if v is None:
        return "never"
    if isinstance(v, bool):
        return str(v)
    if abs(v) >= 1e5:
        return f"{v:.3g}"
    return f"{v:.{nd}f}"


def reproduce(out: FsPath, rate_hz: float | None = None) -> FsPath:
    """Run Case I and Case II, write per-run logs, figures and ``out/report.md``."""
    out.mkdir(parents=True, exist_ok=True)
    # the paper's law as specified: the table's `paper` preset under every run but the field ones
    paper = preset_values("paper")
    base = dict(paper)
    if rate_hz is not None:
        base["CTRL_RATE_HZ"] = rate_hz
    rate = Params(base).ctrl_rate_hz
    base["CTRL_RATE_HZ"] = rate
    runs: dict[str, Run] = {}

    def fly(key: str, label: str, **kw) -> Run:
        params = dict(base)
        if kw.pop("field", False):  # the product's default law: the table's defaults
            params = {"CTRL_RATE_HZ": rate}
        params.update(kw.pop("params", {}))
        res = run(RunSpec(params=params, duration_s=60.0, **kw))
        write_outputs(res, out / "runs" / key)
        runs[key] = Run(key, label, res)
        return runs[key]

    for c in ("backstepping", "unsaturated", "saturated"):
        fly(f"case1_{c}", f"Case I {c}", controller=c)
        fly(f"case1_{c}_idealfin", f"Case I {c}, ideal fin, {IDEAL_FIN_RATE_HZ:g} Hz",
            controller=c, fin_limit=False,
            params={"CTRL_RATE_HZ": max(rate, IDEAL_FIN_RATE_HZ)})
    for i, s in enumerate(CASE_II_STATES, 1):
        fly(f"case2_state{i}", f"Case II state {i}", controller="saturated", initial=s)
        fly(f"case2_state{i}_bounded", f"Case II state {i}, bounded adaptation",
            controller="saturated", initial=s, params=BOUNDED)
        fly(f"case2_state{i}_field", f"Case II state {i}, field preset", controller="saturated",
            initial=s, field=True)

    figs = plots.paper_figures(out, runs, DC_MAX_DEG)
    return _report(out, runs, figs, rate)


# ---------------------------------------------------------------------------------- report
def _limit_section(runs: dict[str, Run]) -> list[str]:
    """The report's rows of the minimum-time bound (docs/min_time/bound.json, written by
    tools/min_time_bound.py) against the settle times of the paper's law, the bounded variant
    and the field preset."""
    from .min_time import load_bounds

    lines = ["## The physical limit: the minimum-time approach", ""]
    try:
        bounds = load_bounds()
    except (OSError, ValueError, KeyError) as exc:
        return lines + [f"(no bound: {exc}; run `python tools/min_time_bound.py`)", ""]
    lines += [
        "The fastest approach any fin command can fly from each state into the settle band, "
        f"held {SETTLE_HOLD_S:g} s: the true model with (39), the +-30 deg fin and its 0.1 s "
        "lag, by multiple shooting (CasADi + IPOPT), each optimum replayed on the plant "
        "(`python tools/min_time_bound.py`, docs/min_time/report.md).", "",
        "| state | bound [s] | paper's law [s] | bounded [s] | field preset [s] | "
        "field / bound |", "|---|---|---|---|---|---|"]
    for i in range(1, 5):
        b = bounds.get(i, {}).get("T_min_s")
        st = [runs[f"case2_state{i}{k}"].res.summary["settle_time_s"]
              for k in ("", "_bounded", "_field")]
        ratio = f"{st[2] / b:.2f}" if b and st[2] is not None else "-"
        lines.append(f"| {i} | {_fmt(b)} | {_fmt(st[0])} | {_fmt(st[1])} | {_fmt(st[2])} | "
                     f"{ratio} |")
    b1 = bounds.get(1, {}).get("T_min_s")
    if b1:
        lines += ["", f"The paper's {PAPER_SETTLE_S} s from state 1 is "
                  + ("below" if PAPER_SETTLE_S < b1 else "above")
                  + f" the bound ({b1:.2f} s) of this model, band and fin."]
    return lines + [""]


def _report(out: FsPath, runs: dict[str, Run], figs: dict[str, str], rate: float) -> FsPath:
    paper_p = Params(preset_values("paper"))
    lines = ["# Section IV reproduction", ""]
    lines += [
        f"Control rate {rate:g} Hz, plant RK4 with the command held over each period, "
        "disturbances (39) on, Table I coefficients, path (40), s(0) = 0, u = 1.25 m/s. "
        "Settle time: first time after which |z_e| < 0.05 m and |v_e| < 1 deg hold to the "
        f"end of the 60 s run, and hold for at least {SETTLE_HOLD_S:g} s (else 'never'), on the "
        "true state. Every run flies the table's `paper` preset (the law as specified) except "
        "the 'field preset' runs, which fly the product's default law (the table's defaults: "
        "docs/fin-command.md). 'mechanical limit' runs clip the command at the fin to +-30 deg "
        "(a real fin); 'ideal fin' runs apply the benchmarks' commands as computed, as the "
        f"paper's figures imply, at {IDEAL_FIN_RATE_HZ:g} Hz (the unsaturated law with an "
        "unlimited fin diverges at 200 Hz). 'bounded adaptation' adds, beyond the paper, "
        f"{', '.join(f'{k} = {v:g}' for k, v in BOUNDED.items())}.",
        "",
    ]
    # ---- claims first (the readable part)
    cl: list[tuple[str, bool, str, str]] = []
    sat = [runs["case1_saturated"]] + [runs[f"case2_state{i}"] for i in range(1, 5)]
    mx = max(r.res.summary["max_abs_delta_c_deg"] for r in sat)
    cl.append(("The saturated command stays within +-30 deg (Case I and all four Case II states)",
               mx <= DC_MAX_DEG + 1e-9, f"largest |delta_c| {mx:.6f} deg", "fig9, fig12"))
    st = [runs[f"case2_state{i}"].res.summary["settle_time_s"] for i in range(1, 5)]
    cl.append(("The saturated controller converges from all four states of Table II",
               all(s is not None for s in st),
               "settle times " + ", ".join(_fmt(s) + " s" for s in st), "fig10, fig11"))
    for suffix, what in (("", "mechanical limit"), ("_idealfin", "ideal fin")):
        r = runs[f"case1_unsaturated{suffix}"]
        t, dc = r.col("t"), np.degrees(r.col("delta_c"))
        n_ex = excursions(t, dc, DC_MAX_DEG, 10.0)
        m10 = float(np.max(np.abs(dc[t < 10.0])))
        cl.append((f"The unsaturated command leaves +-30 deg in the first 10 s ({what})",
                   n_ex >= 1,
                   f"{n_ex} excursion(s), peak {m10:.3g} deg (paper: twice, modestly)", "fig9"))
    for suffix, what in (("", "mechanical limit"), ("_idealfin", "ideal fin")):
        r = runs[f"case1_backstepping{suffix}"]
        t, dc = r.col("t"), np.degrees(r.col("delta_c"))
        m5 = t < 5.0
        nrev = reversals(dc[m5], 5.0)
        peak = float(np.max(np.abs(dc)))
        shakes = nrev >= 6
        cl.append((f"The backstepping command shakes in the first 5 s and far exceeds +-30 deg "
                   f"({what})", shakes and peak > 10 * DC_MAX_DEG,
                   f"{nrev} reversals > 5 deg in 0-5 s (criterion >= 6), peak {peak:.4g} deg "
                   f"(criterion > 300)", "fig9, fig8"))
        rev_tail = reversals(dc[t >= 20.0], 5.0)
        cl.append((f"... and the shaking is confined to the first seconds ({what})",
                   rev_tail < 6, f"{rev_tail} reversals > 5 deg after 20 s", "fig9"))
    r = runs["case2_state1"]
    lam_fit = fin_time_constant_s(r.col("t"), r.col("delta_c"), r.col("delta"), math.radians(30))
    gap = float(np.max(np.abs(np.degrees(r.col("delta_c") - r.col("delta")))))
    lam = r.res.scenario.vehicle.lambda_s if r.res.scenario.vehicle else 0.1
    cl.append(("delta lags delta_c (Fig. 12)", abs(lam_fit - lam) < 0.01 and gap > 1.0,
               f"time constant seen in the log {lam_fit:.4f} s (lambda = {lam} s), largest "
               f"|delta_c - delta| {gap:.2f} deg", "fig12"))
    conv = {c: runs[f"case1_{c}"].res.summary for c in ("backstepping", "unsaturated", "saturated")}
    cl.append(("All three controllers bring the vehicle to the path in Case I (mechanical limit)",
               all(abs(s["final_z_e"]) < 0.05 for s in conv.values()),
               ", ".join(f"{c} final z_e {s['final_z_e']:.2e} m" for c, s in conv.items()),
               "fig6, fig7"))
    ch = _tail_chatter(runs["case1_saturated"])
    chb = _tail_chatter(runs["case2_state1_bounded"])
    chf = max(_tail_chatter(runs[f"case2_state{i}_field"]) for i in range(1, 5))
    cl.append(("The saturated command settles without shaking (paper's law as specified)",
               ch < 0.1, f"{ch:.2f} reversals > 5 deg per second after 30 s "
               f"(bounded adaptation: {chb:.2f}/s; field preset, worst state: {chf:.2f}/s)",
               "fig12, fig12_bounded, fig12_field"))
    s1 = runs["case2_state1"].res.summary["settle_time_s"]
    cl.append(("State 1 settles at 14.8 s (paper)", s1 is not None and abs(s1 - PAPER_SETTLE_S)
               <= 1.0, f"{_fmt(s1)} s here, {(s1 or math.nan) - PAPER_SETTLE_S:+.2f} s from the "
               "paper (met if within 1 s)", "fig11"))

    lines += ["## Claims of Section IV", "",
              "| claim | met | measured | figures |", "|---|---|---|---|"]
    for text, ok, meas, fig in cl:
        files = ", ".join(
            f"[{f.strip()}]({figs[f.strip()]})"
            for f in fig.split(",") if f.strip() in figs
        )
        lines.append(f"| {text} | {'met' if ok else '**not met**'} | {meas} | {files} |")
    lines.append("")

    # ---- metrics of every run
    lines += ["## Metrics of every run", "",
              "| run | settle [s] | max abs delta_c [deg] | max abs delta [deg] | IAE z_e [m s] | "
              "final z_e [m] | final v_e [rad] | reversals/s after 30 s | finite |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in runs.values():
        s = r.res.summary
        lines.append(
            f"| {r.label} | {_fmt(s['settle_time_s'])} | {_fmt(s['max_abs_delta_c_deg'])} | "
            f"{_fmt(s['max_abs_delta_deg'])} | {_fmt(s['iae_z_e'])} | {s['final_z_e']:.2e} | "
            f"{s['final_v_e']:.2e} | {_tail_chatter(r):.2f} | {s['finite']} |"
        )
    lines.append("")

    # ---- the physical limit
    lines += _limit_section(runs)

    # ---- differences, honestly (every number from the logs of this run)
    r1 = runs["case2_state1"]
    loose = {tol: _settle(r1, *tol) for tol in ((0.05, 1.0), (0.1, 2.0), (0.25, 5.0), (0.5, 5.0))}
    c1 = {c: runs[f"case1_{c}"].res.summary["settle_time_s"]
          for c in ("backstepping", "unsaturated", "saturated")}
    c1_ok = [v for v in c1.values() if v is not None]
    q_max = max(float(np.max(np.abs(runs[f"case1_{c}"].col("q")))) for c in c1)
    un = runs["case1_unsaturated"]
    A0, qd0 = float(un.col("A")[0]), float(un.col("q_d")[0])
    un_peaks = [float(np.max(np.abs(np.degrees(runs[k].col("delta_c")))))
                for k in ("case1_unsaturated", "case1_unsaturated_idealfin")]
    d_settle, fz = [], []
    for i in range(1, 5):
        a = runs[f"case2_state{i}"].res.summary
        b = runs[f"case2_state{i}_bounded"].res.summary
        fz.append(abs(b["final_z_e"]) * 1e3)
        if a["settle_time_s"] is not None and b["settle_time_s"] is not None:
            d_settle.append(b["settle_time_s"] - a["settle_time_s"])
    cost = (f"{min(d_settle):+.2f} to {max(d_settle):+.2f} s of settle time" if d_settle
            else "settle time: not comparable (a run did not settle)")
    lines += [
        "## Where this differs from the paper, and why", "",
        f"- **Settle time, state 1**: {_fmt(s1)} s here against 14.8 s in the paper "
        f"({(s1 or math.nan) - PAPER_SETTLE_S:+.2f} s). The paper states no tolerance. With "
        "looser tolerances the same run gives "
        + ", ".join(f"{_fmt(v)} s (|z_e| < {z} m, |v_e| < {d} deg)" for (z, d), v in loose.items())
        + ". The minimum-time bound above says what any fin command can do: the +-30 deg fin's "
        "authority against the restoring, Munk and disturbance moments limits the dive. In "
        "Case I (mechanical limit) the three controllers settle at "
        + ", ".join(f"{c} {_fmt(v)} s" for c, v in c1.items())
        + (f" (spread {max(c1_ok) - min(c1_ok):.2f} s)" if len(c1_ok) > 1 else "")
        + f"; the largest |q| of the three is {q_max:.3f} rad/s.",
        "- **Magnitude of the benchmarks' commands**: the unsaturated law's w1 adapts with "
        f"1/eta1 = {1.0 / paper_p.adap_eta1:g} on q_e A, and A = -k3 q_e - v_e + v_v is large at "
        f"the start (A(0) = {A0:.1f} rad/s: q_d of (11) asks for q_d(0) = {qd0:.2f} rad/s). Its "
        f"command therefore reaches {un_peaks[0]:.2g} deg with the mechanical limit and "
        f"{un_peaks[1]:.2g} deg with the ideal fin, not the modest excursions of the paper's "
        "Fig. 9; the paper's fuzzy design (inputs, membership functions, initial weights) is not "
        "given, and the magnitude depends on it. With the ideal fin the unsaturated loop flies "
        "Case I only at 400 Hz and above (at 200 Hz it diverges after about 20 s from states 1 "
        "and 3).",
        "- **Backstepping shaking**: (9) uses q_ddot from a backward second difference of q; "
        "with the fin lag this closes a lightly damped loop (natural frequency "
        "1/sqrt(lambda h), damping sqrt(h/lambda)/2: about 0.1 at 200 Hz). With the ideal fin it shakes from the start and keeps shaking (it does not "
        "die out after 5 s as in the paper); with the mechanical limit the saturated fin opens "
        "that loop and the command decreases smoothly while far beyond +-30 deg.",
        "- **Saturated command after convergence**: with the paper's law, w1 winds up while the "
        "fin is saturated (no anti-windup, leakage or projection), so after convergence the "
        "effective gain on A is huge and the command switches between the limits every few "
        "steps (the chatter column of the table); the fin lag filters it and the errors still "
        "go to zero. The bounded-adaptation variant keeps every estimate in a box and removes "
        f"the chatter at a cost of {cost}, and leaves a final |z_e| of "
        f"{min(fz):.0f}-{max(fz):.0f} mm. The field preset (anti-windup, w1 started at the "
        "model's 1/g_q, lower inner gains and input filters) removes it without that cost: see "
        "the physical limit above and docs/fin-command.md.",
        "",
    ]
    lines += ["## Figures", ""] + [f"- `{v}`" for v in figs.values()] + [""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p
