"""auv-sil's outputs of a 3-D run (``--model 6dof``): the autopilot's 3-D rows merged with the
6-DOF plant's true state (:func:`merge_logs3`: :func:`sim_plant.closed_loop3.with_truth3`, as the
in-process run makes its rows), the run's figures (:func:`figures3`: those of
``closed_loop3.run3``) and the files (:func:`write_run3`: ``closed_loop3.write_outputs3``, the
3-D plots). :mod:`.sil_merge` calls them for a 3-D run; the rest of the summary (links, timing,
events) is its own."""

from __future__ import annotations

import sys
from pathlib import Path as FsPath
from types import SimpleNamespace

import numpy as np

from autopilot import core
from autopilot.core3d import make_config3
from autopilot.params import Params
from autopilot.record import LOG_COLUMNS, N_CYCLE_COLUMNS, bottom_summary, read_log_csv
from autopilot.record3 import LATERAL_COLUMNS, LOG3_COLUMNS, lateral_summary
from autopilot.seabed import N_REJECT, REJECT

from ..analysis import summarise
from ..models.plant6 import PlantState6
from ..plots import PLOTS_NEED_SIM
from .sil_supervise import SilError

__all__ = ["merge_logs3", "figures3", "write_run3", "PLOTS3"]

#: the 3-D run's figures (sim_plant.plots3d.plot_run3d)
PLOTS3 = ("map.png", "view3d.png", "altitude_along_track.png", "fins3d.png")
_N2 = len(LOG_COLUMNS)
_NL = len(LATERAL_COLUMNS)
_STATE6 = PlantState6._fields


def _params(spec) -> Params:
    """The run's parameters as closed_loop3.run3 makes them."""
    over = dict(spec.params)
    over["CTRL_TYPE"] = core.controller_id(spec.controller)
    return Params(over)


def merge_logs3(ap_csv: FsPath, plant_csv: FsPath, spec) -> np.ndarray:
    """LOG3_COLUMNS rows: each autopilot row (its cycle's row: the 2-D cycle's columns and the
    lateral ones, the measured state) with the plant's true 6-DOF state and body velocity over
    ground at the same time_usec (:func:`sim_plant.closed_loop3.with_truth3` on the run's path
    and seabed, ``spec`` a :class:`sim_plant.closed_loop3.RunSpec3`). Rows without a plant row
    are dropped. Raises SilError (a log of the wrong columns or cut short), OSError,
    ValueError."""
    from ..closed_loop3 import with_truth3

    ah, arows = read_log_csv(ap_csv)
    ph, prows = read_log_csv(plant_csv)
    if tuple(ah) != LOG3_COLUMNS:
        raise SilError(f"{ap_csv}: not a 3-D log (is auv-autopilot flying --model 6dof?)")
    if not set(_STATE6) | {"t", "u_g", "v_g", "w_g"} <= set(ph):
        raise SilError(f"{plant_csv}: not a 6-DOF plant log, or cut short (see plant.log)")
    it = ph.index("t")
    si = [ph.index(c) for c in _STATE6]
    gi = [ph.index(c) for c in ("u_g", "v_g", "w_g")]
    params = _params(spec)
    v6 = spec.vehicle6
    from autopilot.vehicle6 import load_vehicle6, yaw_plane_vehicle

    m6 = spec.model6 or v6 or load_vehicle6()
    c3 = make_config3(params, spec.path, m6.vertical, yaw_plane_vehicle(m6), spec.disturbance)
    path_v = None if params.sb_enable else c3.vert.path
    by_t = {round(r[it] * 1e6): r for r in prows.tolist()}
    out = []
    for r in arows.tolist():
        p = by_t.get(round(r[0] * 1e6))
        if p is None:
            continue
        row = (*r[:N_CYCLE_COLUMNS], *r[_N2:_N2 + _NL])  # the cycle's row, back from the log
        ps = PlantState6(*(p[i] for i in si))
        out.append(with_truth3(row, ps, tuple(p[i] for i in gi), path_v=path_v,
                               path_h=c3.path, seabed=spec.seabed))
    return np.array(out, dtype=float).reshape(-1, len(LOG3_COLUMNS))


def figures3(rows: np.ndarray, spec, ap_sum: dict, pl_sum: dict) -> dict:
    """The figures of ``closed_loop3.run3`` on the merged rows: summarise (the vertical
    plane's columns, the true errors), model, path length, the supervisor's events, with a
    seabed or bottom following the bottom figures (the estimator's counters from the
    autopilot's summary, the collision from the plant's), the lateral figures."""
    params = _params(spec)
    h = params.derived.h
    data2 = rows[:, :_N2]
    summ = summarise(data2, h, fin_limit_deg=params.fin_dc_max_deg) if len(rows) else \
        {"steps": 0}
    summ["model"] = "6dof"
    summ["path_length_m"] = spec.path.length
    summ["failsafe_events"] = list((ap_sum.get("failsafe") or {}).get("events", []))
    alt_set = params.sb_alt_m if (spec.seabed is not None or params.sb_enable) else None
    from ..closed_loop3 import mission_figures

    rows = mission_figures(spec, rows, params, alt_set, summ)
    data2 = rows[:, :_N2]
    if alt_set is not None:
        rej = [0] * N_REJECT
        for name, n in (ap_sum.get("outliers_rejected") or {}).items():
            if name in REJECT:
                rej[REJECT[name]] = int(n)
        sb = SimpleNamespace(rejected=tuple(rej),
                             accepted=int(ap_sum.get("readings_accepted", 0)))
        events = list(ap_sum.get("bottom_events", []))
        col = pl_sum.get("collision")
        t_col = None
        if col:
            t_col = float(col["t_s"])
            events.append(f"COLLISION at t={t_col:.3f}s: x = {col['x_m']:.2f} m, y = "
                          f"{col['y_m']:.2f} m, z = {col['z_m']:.2f} m, seabed "
                          f"{col['seabed_m']:.2f} m")
        if len(rows):
            summ.update(bottom_summary(data2, h, params, sb, events, t_col))
        summ["range_readings"] = {
            "sent_by_plant": pl_sum.get("link", {}).get("distance_sensor_sent"),
            "autopilot": ap_sum.get("link", {}).get("plant", {}).get("ranges")}
    if len(rows):
        summ.update(lateral_summary(rows, h, params.h_fin_dc_max_deg, alt_set))
    return summ


def write_run3(a, spec, summ: dict, rows: np.ndarray) -> list[FsPath]:
    """``log.csv`` and ``summary.json`` of a 3-D run (``closed_loop3.write_outputs3``), then
    its plots (unless ``--no-plots``; without matplotlib one line and none). Returns the plot
    files. Raises OSError."""
    from ..closed_loop3 import RunResult3, write_outputs3

    out = FsPath(a.out)
    plots = not a.no_plots and len(rows) > 0
    try:  # log.csv and summary.json first, then the figures
        write_outputs3(RunResult3(spec, LOG3_COLUMNS, rows, summ), out, plots=plots)
    except ImportError:  # a flight-only install (no sim extra): the run goes on
        print(f"auv-sil: {PLOTS_NEED_SIM}", file=sys.stderr)
        return []
    return [out / n for n in PLOTS3 if (out / n).exists()] if plots else []
