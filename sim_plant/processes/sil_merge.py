"""auv-sil's outputs from the children's: the merged log (the autopilot's rows with the plant's
true state: :func:`merge_logs`), the run's summary (:func:`collect`) and the files
(:func:`write_run`: log.csv, summary.json, the plots of :mod:`sim_plant.plots`)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path as FsPath

import numpy as np

from autopilot.params import Params
from autopilot.path import Path, SinusoidPath
from autopilot.record import LOG_COLUMNS, LogRow, read_log_csv, rows_array, write_summary
from autopilot.record3 import LOG3_COLUMNS

from ..analysis import summarise, with_truth
from ..closed_loop import RunResult, write_outputs
from ..plots import PLOTS_NEED_SIM, plot_run
from ..summary_text import failsafe_line
from .sil_merge3 import figures3, merge_logs3, write_run3
from .sil_supervise import SilError, load_json

__all__ = ["merge_logs", "collect", "write_run"]


def _is_3d(sc) -> bool:
    """The run's spec is a 3-D one (sim_plant.closed_loop3.RunSpec3)."""
    from ..closed_loop3 import RunSpec3

    return isinstance(sc, RunSpec3)


def merge_logs(ap_csv: FsPath, plant_csv, keep_unmatched: bool = False,
               path: Path | None = None, online_path: bool = False,
               seabed: Callable[[float], float] | None = None) -> np.ndarray:
    """LOG_COLUMNS rows: the autopilot's rows with the plant's true state at the same t and the
    true guidance errors on ``path``, the run's path (default: the paper's (40))
    (:func:`sim_plant.analysis.with_truth`, as the in-process loop makes its rows); with
    ``online_path`` (bottom following: the path is the autopilot's own) the true errors from
    the row's path point. ``b_true`` / ``alt_true``: from the plant.csv ``seabed`` column where
    it has one, else from ``seabed`` (b(x) [m]), else NaN.

    ``plant_csv``: one plant.csv or a list (a killed and restarted plant: one per life). Rows
    without a plant row are dropped, or with ``keep_unmatched`` kept with the autopilot's
    measured state and NaN true errors (the rows of a killed plant's life: it had no time to
    write its log)."""
    ah, arows = read_log_csv(ap_csv)
    if isinstance(plant_csv, (list, tuple)):
        parts = [read_log_csv(p) for p in plant_csv]
        ph = parts[0][0]
        prows = np.vstack([r for _, r in parts])
    else:
        ph, prows = read_log_csv(plant_csv)
    if ah == [""]:
        raise SilError(f"{ap_csv}: empty (the autopilot could write none of it: a full disk? "
                       "see autopilot.log)")
    if tuple(ah) != LOG_COLUMNS:
        raise SilError(f"{ap_csv}: unexpected columns")
    if not {"t", "x", "z", "theta", "u", "w", "q", "delta"} <= set(ph):
        raise SilError(f"{plant_csv}: empty or cut short (the plant could not write it: a full "
                       "disk? see plant.log)")
    pi = [ph.index(c) for c in ("x", "z", "theta", "u", "w", "q", "delta")]
    # matched on the integer microsecond of the sample (time_usec): in real time the autopilot's
    # t = time_usec * 1e-6 and the plant's t = k * h differ in the last bit
    it = ph.index("t")
    ib = ph.index("seabed") if "seabed" in ph else None
    path = None if online_path else (path if path is not None else SinusoidPath())
    by_t = {round(r[it] * 1e6): r for r in prows.tolist()}
    out = []
    for r in arows.tolist():
        row = LogRow._make(r)
        p = by_t.get(round(row.t * 1e6))
        if p is None:
            if keep_unmatched:
                out.append(row)
            continue
        sb = seabed if ib is None else (lambda _x, b=p[ib]: b)
        out.append(with_truth(row, *(p[i] for i in pi), path=path, seabed=sb))
    return rows_array(out)


def collect(a, sc, info: dict) -> tuple[dict | None, np.ndarray]:
    """The run's summary and merged rows from the children's outputs (nothing is written).
    (None, empty) when the children left no usable logs (``info["logs"]`` says why)."""
    out = FsPath(a.out)
    ap_sum = load_json(out / "autopilot" / "summary.json")
    pl_dirs = [out / "plant"] + sorted((d for d in out.glob("plant_r*") if d.is_dir()),
                                     key=lambda d: int(d.name[7:]))
    pl_dirs = [d for d in pl_dirs if (d / "plant.csv").exists()]
    pl_sum = load_json((pl_dirs[-1] if pl_dirs else out / "plant") / "plant_summary.json")
    apc = out / "autopilot" / "log.csv"
    empty = np.empty((0, len(LOG3_COLUMNS) if _is_3d(sc) else len(LOG_COLUMNS)))
    if not (apc.exists() and pl_dirs):
        info["logs"] = "the children wrote no logs"
        return None, empty
    pp = Params(dict(sc.params))
    online = bool(pp.sb_enable)
    depth = sc.seabed.depth if sc.seabed is not None else None
    six = _is_3d(sc)
    try:
        if six:  # the 3-D run (sil_merge3)
            rows = merge_logs3(apc, pl_dirs[0] / "plant.csv", sc)
        elif a.kill:
            rows = merge_logs(apc, [d / "plant.csv" for d in pl_dirs], keep_unmatched=True,
                              path=sc.path, online_path=online, seabed=depth)
        else:
            rows = merge_logs(apc, pl_dirs[0] / "plant.csv", path=sc.path, online_path=online,
                              seabed=depth)
    except (OSError, ValueError, SilError) as exc:  # a log cut short (a full disk, a kill)
        info["logs"] = f"the children's logs cannot be merged: {exc}"
        return None, empty
    h = pp.derived.h
    if six:
        summ = figures3(rows, sc, ap_sum, pl_sum)
    elif len(rows):
        summ = summarise(rows, h, fin_limit_deg=pp.fin_dc_max_deg)
    else:
        summ = {"steps": 0}
    for k in ("rejected_inputs", "nonfinite_updates"):
        if k in ap_sum:
            summ[k] = ap_sum[k]
    sim_s = len(rows) * h
    info["rtf"] = sim_s / info["wall_s"] if info["wall_s"] > 0 else None
    ap_link, pl_link = ap_sum.get("link", {}), pl_sum.get("link", {})
    summ["sil"] = info
    summ["link"] = {"autopilot": ap_link, "plant": pl_link}
    summ["bad_input"] = {
        "autopilot_plant_port": ap_link.get("plant", {}).get("bad", {}),
        "autopilot_gcs_port": ap_link.get("gcs", {}).get("bad", {}),
        "plant_port": pl_link.get("bad", {}),
        "total": sum(ap_link.get(p, {}).get("bad_total", 0) for p in ("plant", "gcs"))
        + pl_link.get("bad_total", 0),
    }
    summ["runtime"] = ap_sum.get("runtime", {})
    summ["timing_us_per_step"] = {"autopilot": ap_sum.get("timing_us_per_step", {}),
                                  "plant": pl_sum.get("timing_us_per_step", {})}
    if "realtime" in ap_sum:
        summ["realtime"] = ap_sum["realtime"]
    if "tick_lateness_us" in pl_sum:
        summ["plant_tick_lateness_us"] = pl_sum["tick_lateness_us"]
    summ["events"] = ap_sum.get("events", [])
    summ["failsafe"] = ap_sum.get("failsafe", {})
    summ["logging"] = _logging_of(out, ap_sum, pl_sum)
    if "param_changes" in ap_sum:  # every run-time parameter change, accepted or refused
        summ["param_changes"] = ap_sum["param_changes"]
        summ["param_changes_total"] = ap_sum.get("param_changes_total", {})
    if ap_sum.get("autopilot") == "pil":  # the firmware's own figures (sim_plant.processes.pil)
        summ["firmware"] = ap_sum.get("firmware", {})
        summ["bridge"] = ap_sum.get("bridge", {})
    ap_faults = load_json(out / "autopilot" / "faults.json")  # the harness's wrappers
    if ap_faults or "faults" in pl_sum:
        summ["faults"] = {"autopilot": ap_faults or None, "plant": pl_sum.get("faults")}
    if getattr(sc, "servo", None) is not None:
        summ["servo"] = {"autopilot_link": ap_sum.get("servo", {}),
                         "plant_link": pl_sum.get("servo", {}),
                         "node": load_json(out / "servo" / "summary.json")}
    if (sc.seabed is not None or online) and not six:  # (3-D: figures3's)
        summ.update(_bottom(rows, h, pp, ap_sum, pl_sum))
    summ["failsafe_summary"] = failsafe_line(summ)
    return summ, rows


def _logging_of(out: FsPath, ap_sum: dict, pl_sum: dict) -> dict:
    """``logging`` of the run's summary (issue #22 item 7): what the autopilot's files dropped on
    a full disk (its summary's ``logging.dropped``, per file), the rows its loop made
    (``autopilot_rows_flown``), the steps the plant flew, and whether the autopilot's
    summary.json could be written at all."""
    ap = ap_sum.get("logging") or {}
    return {"autopilot": ap.get("dropped", {}), "autopilot_rows_flown": ap.get("rows_flown"),
            "plant_steps": pl_sum.get("steps"),
            "autopilot_summary_written": (out / "autopilot" / "summary.json").exists()}


def _bottom(rows: np.ndarray, h: float, pp: Params, ap_sum: dict, pl_sum: dict) -> dict:
    """The bottom figures of the merged log (:func:`autopilot.record.bottom_summary`, on the
    true altitude): the estimator's counters and the mode's events from the autopilot's
    summary, the collision from the plant's (with the in-process loop's event text)."""
    from types import SimpleNamespace

    from autopilot.record import bottom_summary
    from autopilot.seabed import N_REJECT, REJECT

    rej = [0] * N_REJECT
    for name, n in (ap_sum.get("outliers_rejected") or {}).items():
        if name in REJECT:
            rej[REJECT[name]] = int(n)
    sb = SimpleNamespace(rejected=tuple(rej), accepted=int(ap_sum.get("readings_accepted", 0)))
    events = list(ap_sum.get("bottom_events", []))
    col = pl_sum.get("collision")
    t_col = None
    if col:
        t_col = float(col["t_s"])
        events.append(f"COLLISION at t={t_col:.3f}s: x = {col['x_m']:.2f} m, z = "
                      f"{col['z_m']:.2f} m, seabed {col['seabed_m']:.2f} m")
    out = bottom_summary(rows, h, pp, sb, events, t_col)
    out["range_readings"] = {"sent_by_plant": pl_sum.get("link", {}).get("distance_sensor_sent"),
                             "autopilot": ap_sum.get("link", {}).get("plant", {}).get("ranges")}
    return out


def write_run(a, sc, summ: dict | None, rows: np.ndarray, info: dict) -> list[FsPath]:
    """``log.csv``, ``summary.json`` (each written to a temporary file, then renamed: a full disk
    never leaves a truncated or empty file in their place), then the plots. Without a summary
    (no usable logs) ``summary.json`` has only ``{"sil": info}``. Returns the plot files.
    Raises OSError (a full disk, ...): what was written before stays."""
    out = FsPath(a.out)
    if summ is None:
        write_summary(out / "summary.json", {"sil": info})
        return []
    if _is_3d(sc):
        return write_run3(a, sc, summ, rows)
    log_csv = out / "log.csv"  # removed at the start of the run (run_sil)
    try:
        write_outputs(RunResult(sc, LOG_COLUMNS, rows, summ), out)
    except OSError as exc:  # log.csv first, then summary.json (closed_loop.write_outputs)
        try:  # a merged log cut short by the full disk is no log: no .tmp is left
            (out / "log.csv.tmp").unlink(missing_ok=True)
        except OSError:
            pass
        failed = summ_file = out / "summary.json"
        if not log_csv.exists():  # the log failed: the summary alone, if it can be written
            failed = log_csv
            try:
                write_summary(summ_file, dict(summ, outputs_error=f"{log_csv}: {exc}"))
            except OSError:
                pass
        raise OSError(exc.errno, exc.strerror, str(exc.filename or failed)) from None
    if not a.no_plots and len(rows):
        try:
            alt = Params(dict(sc.params)).sb_alt_m if "altitude_error_rms_m" in summ else None
            return plot_run(rows, out, sc.path, title=f"{sc.controller} SIL:", alt_set=alt)
        except ImportError:  # a flight-only install (no sim extra): the run goes on
            print(f"auv-sil: {PLOTS_NEED_SIM}", file=sys.stderr)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(exc.filename or out / "*.png")) from None
    return []
