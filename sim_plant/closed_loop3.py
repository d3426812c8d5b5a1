"""In-process 3-D closed loop (issue 24): the 6-DOF plant (:mod:`sim_plant.models.plant6`), the
3-D cycle (:func:`autopilot.cycle3.cycle3`: both planes' laws, the supervisor, one row), the
ocean current, the seabed b(x, y) and the range beams in 3-D, stepped in lockstep.

At each control instant t_k = k h the 6-DOF state is measured (the body velocity over ground,
what a DVL in bottom track gives), the cycle computes the elevator and rudder commands, and the
plant is integrated over [t_k, t_k + h] with them held. One row per step: the cycle's row with
the true state overlaid (:func:`with_truth3`).

With ``RunSpec3.servo`` the fins are CAN servos (:mod:`sim_plant.models.servo_chain`, the DBC
or DroneCAN profile, one servo model per fin pair): the cycle gets both pairs' ServoReports
(``servo``, ``rudder_servo``: the RUDDER_* failsafes are on) and the plant each pair's angle at
t_{k+1} as the servo reports it (``fin_end``; a status that did not come: the pair keeps its
angle). ``servo_faults`` items name their pair (``Fault(..., pair="rudder")``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import NamedTuple

import numpy as np

from autopilot import core
from autopilot.core3d import Core3Config, Measurement3, along_track, make_config3
from autopilot.cycle import ServoReport
from autopilot.cycle3 import Cycle3Config, Cycle3Input, cycle3, initial_cycle3_state
from autopilot.guidance import wrap_pi
from autopilot.params import Params
from autopilot.path3d import Helix, Lawnmower
from autopilot.ranges import RangeCollector, decode, encode
from autopilot.record import (
    LOG_COLUMNS,
    N_CYCLE_COLUMNS,
    bottom_summary,
    write_log_csv,
    write_summary,
)
from autopilot.record3 import LOG3_COLUMNS, lateral_summary
from autopilot.vehicle6 import Vehicle6, load_vehicle6, yaw_plane_vehicle

from .analysis import summarise, true_errors
from .models.plant6 import Plant6, PlantState6
from .models.servo_model import ServoConfig

__all__ = ["RunSpec3", "RunResult3", "run3", "write_outputs3", "with_truth3", "start_state",
           "run_altitudes", "params_of3", "prepare3", "Prepared3"]

_NAN = math.nan
_N2 = len(LOG_COLUMNS)
_I_XD = LOG_COLUMNS.index("x_d")
#: Without --initial, a 3-D run starts this far above the set-point [m] (issue 24)
START_ABOVE_M = 3.0


#: a mission that ends the dive flies on this long by default [s]: the surfacing
SURFACING_S = 90.0


@dataclass
class RunSpec3:
    """One in-process 3-D run. Units: m, rad, s."""

    path: Lawnmower | Helix
    controller: str = "saturated"
    #: (x, y, z, theta, psi) [m, rad]; None: the path's first point, START_ABOVE_M above the
    #: set-point (the path's depth, or the seabed's depth there minus SB_ALT_M), on its course
    initial: tuple[float, float, float, float, float] | None = None
    duration_s: float | None = None  # None: the path's length at u0, plus 10 %
    params: Mapping[str, float] = field(default_factory=dict)
    vehicle6: Vehicle6 | None = None
    model6: Vehicle6 | None = None  # the autopilot's model (None: the plant's)
    disturbance: float = 1.0
    fin_limit: bool = True
    fin_rate_limit: float = math.inf  # rad/s, both pairs
    current: object | None = None  # sim_plant.models.current.Current
    seabed: object | None = None  # sim_plant.models.seabed2d.Seabed2D
    rangers: object | None = None  # sim_plant.models.rangers.RangeSensorModel
    step_fn: Callable[[core.CoreConfig], Callable] | None = None  # the C core's factory
    supervise: bool = True
    couple: bool = True  # the 6-DOF coupling into the vertical plane (False: dropped)
    k_prop: bool = True  # the propeller torque
    #: builds the plant from Plant6's arguments (None: Plant6); a study's variant of the plant
    #: (e.g. sim_plant.studies.survey3d.DropPlant6, terms removed) by composition
    plant_factory: Callable[..., Plant6] | None = None
    #: applied to every measurement before the cycle sees it (the link's float32 rounding:
    #: sim_plant.link.link_scenario3, the in-process reference of a SIL run)
    encode: Callable[[Measurement3], Measurement3] | None = None
    #: applied to the (elevator, rudder) commands [rad] before the plant sees them
    encode_cmd: Callable[[tuple[float, float]], tuple[float, float]] | None = None
    #: the fins are CAN servos (module doc): this servo configuration for both pairs (None:
    #: the plant's own lag model)
    servo: ServoConfig | None = None
    #: the rudder pair's servo configuration if it differs (None: ``servo``'s)
    servo_rudder: ServoConfig | None = None
    #: servo faults (sim_plant.models.servo_model.Fault, ``pair`` "elevator" or "rudder") and
    #: CAN spoofs (sim_plant.processes.harness.faults)
    servo_faults: tuple = ()
    #: the servos' profile: "dbc" (fin_servo.dbc, RUD_CMD / RUD_STATUS) or "dronecan"
    servo_protocol: str = "dbc"
    #: the horizontal path parameter [m] where a mission ends the dive (the supervisor's
    #: MISSION_END: autopilot.mission_flight.MissionFlight.end_s); inf: it does not
    end_s: float = math.inf
    #: the mission flown (autopilot.mission_flight.MissionFlight; its path is ``path``, its
    #: end ``end_s``, its per-leg altitudes ``altitudes`` when it has them): the summary's
    #: ``mission`` figures; None: no mission
    mission: object | None = None
    #: per-leg altitudes above the seabed ((s_h0 [m], altitude [m]), ...; the first s_h0 -inf:
    #: autopilot.cycle3.Cycle3Config.altitudes), flown with SB_ENABLE 1; None: the mission's
    #: (``mission.altitudes``), else () (SB_ALT_M throughout)
    altitudes: tuple[tuple[float, float], ...] | None = None
    #: the mission is held from the start (autopilot.cycle3.Cycle3Config.hold: the
    #: supervisor's MISSION_HOLD, the surface by default, the rudder neutral)
    hold: bool = False


@dataclass
class RunResult3:
    scenario: RunSpec3
    columns: tuple[str, ...]
    data: np.ndarray
    summary: dict


def mission_figures(sc: RunSpec3, data: np.ndarray, params: Params, alt_set: float | None,
                    summ: dict) -> np.ndarray:
    """A mission run's own figures into ``summ`` (``mission``:
    autopilot.mission_flight.mission_report) and the rows the path's figures are taken on:
    up to the mission's end when it ended the dive (``path_figures_until_s``; the surfacing
    after it leaves the path by design), else all of them. Every runner's summary (run3, the
    SIL's merge) calls it."""
    if sc.mission is None or len(data) == 0:
        return data
    from autopilot.mission_flight import mission_report

    rep = mission_report(sc.mission, data, LOG3_COLUMNS, params.mis_acc_r_m, alt_set)
    summ["mission"] = rep
    if rep["end_t_s"] is None:
        return data
    summ["path_figures_until_s"] = rep["end_t_s"]
    return data[data[:, 0] < rep["end_t_s"]]


def run_duration_s(sc: RunSpec3, u0: float) -> float:
    """A run's duration [s]: ``sc.duration_s``, else the path at u0 [m/s] and 10 %, and
    SURFACING_S more when a mission ends the dive (every runner: run3, the SIL, its plant)."""
    if sc.duration_s is not None:
        return sc.duration_s
    return 1.1 * sc.path.length / u0 + (SURFACING_S if sc.end_s < math.inf else 0.0)


def run_altitudes(sc: RunSpec3) -> tuple[tuple[float, float], ...]:
    """The per-leg altitudes a run flies (see RunSpec3.altitudes): ``sc.altitudes``, else the
    mission's, else ()."""
    if sc.altitudes is not None:
        return tuple(sc.altitudes)
    return tuple(getattr(sc.mission, "altitudes", None) or ())


def start_state(sc: RunSpec3, params: Params) -> tuple[float, float, float, float, float]:
    """The initial (x, y, z, theta, psi) of a run (see RunSpec3.initial; with per-leg
    altitudes the first one's set-point, the approach's)."""
    if sc.initial is not None:
        return sc.initial
    seg = sc.path.segments[0]
    x0, y0 = seg.x0, seg.y0
    if params.sb_enable and sc.seabed is not None:
        alts = run_altitudes(sc)
        alt = alts[0][1] if alts else params.sb_alt_m
        z0 = sc.seabed.depth(x0, y0) - alt - START_ABOVE_M
    else:
        z0 = sc.path.depth(0.0)[0] - START_ABOVE_M
    return (x0, y0, max(z0, 0.5), 0.0, seg.chi0)


def with_truth3(row: tuple, ps: PlantState6, vg: tuple[float, float, float], *, path_v,
                path_h, seabed) -> tuple:
    """The 3-D cycle's row with the true state in place of the measured one, the measured
    kept in the ``*_meas`` columns, and the true errors: the vertical plane's (7) at the row's
    s over the true along-track distance xi_true (:func:`autopilot.core3d.along_track` at the
    row's s_h), the true cross-track error y_e_true, the true seabed and altitude."""
    n = N_CYCLE_COLUMNS
    lat = row[n:]
    s_h = lat[13]
    has_law = row[14] == row[14]
    ug, vv, wg = vg
    if s_h == s_h:
        xi_t = along_track(path_h, s_h, ps.x, ps.y)
        ye_t = true_errors(path_h, s_h, ps.x, ps.y, -ps.psi, ug, vv)[0]
    else:
        xi_t = ye_t = _NAN
    if path_v is not None:
        ze, ve = true_errors(path_v, row[12], xi_t, ps.z, ps.theta, ug, wg)
    else:
        x_d, z_d, v_d = row[_I_XD], row[_I_XD + 1], row[_I_XD + 2]
        if x_d == x_d and z_d == z_d and v_d == v_d:
            cd, sd = math.cos(v_d), math.sin(v_d)
            ze = (xi_t - x_d) * sd + (ps.z - z_d) * cd
            ve = wrap_pi(ps.theta - math.atan2(wg, ug) - v_d)
        else:
            ze = ve = _NAN
    if seabed is None:
        bt = at = _NAN
    else:
        bt = seabed.depth(ps.x, ps.y)
        at = bt - ps.z
    vert = (row[0], ps.x, ps.z, ps.theta, wg, ps.q, ps.de, *row[7:13],
            ug if has_law else row[13], *row[14:n],
            row[1], row[2], row[3], row[4], row[5], ze, ve, bt, at)
    lat_t = (ps.y, ps.phi, lat[2] + wrap_pi(ps.psi - lat[2])
             if lat[2] == lat[2] else ps.psi, vv, ps.p, ps.r, ps.dr, *lat[7:])
    return (*vert, *lat_t, *lat[:6], ye_t, xi_t)


def params_of3(sc: RunSpec3) -> Params:
    """The run's parameters: ``sc.params`` with CTRL_TYPE from ``sc.controller``. Raises
    ParamError (a ValueError) on a bad name or value."""
    over = dict(sc.params)
    over["CTRL_TYPE"] = core.controller_id(sc.controller)
    return Params(over)


class Prepared3(NamedTuple):
    """What every 3-D runner (run3, sim_plant.compiled.loop3) sets up from a spec."""

    params: Params
    vehicle6: Vehicle6  # the plant's vehicle
    c3: Core3Config  # both planes' core configuration (on the autopilot's model, model6)
    altitudes: tuple[tuple[float, float], ...]  # run_altitudes(sc)
    plant: Plant6  # sc.plant_factory's, else Plant6
    initial: PlantState6  # the plant's state at t = 0 (start_state)
    h: float  # s, the control period
    duration_s: float  # s, run_duration_s, in (0, 86400]


def prepare3(sc: RunSpec3) -> Prepared3:
    """The parameters, vehicles, configuration, altitudes, plant, initial state, period and
    duration of ``sc``, as every 3-D runner flies them.

    Raises:
        ValueError: ParamError, PlantError (an option or initial state), VehicleError,
            Path3DError, a duration not in (0, 86400] s."""
    params = params_of3(sc)
    v6 = sc.vehicle6 or load_vehicle6()
    m6 = sc.model6 or v6
    c3 = make_config3(params, sc.path, m6.vertical, yaw_plane_vehicle(m6), sc.disturbance)
    plant = (sc.plant_factory or Plant6)(v6, disturbance_scale=sc.disturbance,
                                         fin_limit=sc.fin_limit,
                                         fin_rate_limit=sc.fin_rate_limit, current=sc.current,
                                         couple=sc.couple, k_prop=sc.k_prop)
    x0, y0, z0, th0, psi0 = start_state(sc, params)
    ps = plant.initial(x0, y0, z0, th0, psi0)
    dur = run_duration_s(sc, v6.vertical.u0)
    if not (math.isfinite(dur) and 0 < dur <= 86400.0):
        raise ValueError(f"duration {dur} s is not in (0, 86400]")
    return Prepared3(params, v6, c3, run_altitudes(sc), plant, ps, c3.vert.h, dur)


def run3(sc: RunSpec3) -> RunResult3:
    """Fly the 3-D scenario. Raises ValueError (ParamError, PlantError, VehicleError,
    Path3DError) on bad input."""
    params, v6, c3, alts, plant, ps, h, dur = prepare3(sc)
    x0, y0 = ps.x, ps.y
    step_v = core.step if sc.step_fn is None else sc.step_fn(c3.vert)
    step_h = core.step if sc.step_fn is None else sc.step_fn(c3.horiz)
    cc = Cycle3Config(c3, step_v, step_h, sc.supervise, sc.end_s, alts, sc.step_fn, sc.hold)
    enc, enc_cmd = sc.encode, sc.encode_cmd
    chain = None
    if sc.servo is not None:
        from .models.servo_chain import DronecanChain, ServoChain

        rud_cfg = sc.servo_rudder or sc.servo
        if sc.servo_protocol == "dronecan":
            chain = DronecanChain(sc.servo, h, tuple(sc.servo_faults), params=params,
                                  rudder=rud_cfg)
        elif sc.servo_protocol == "dbc":
            chain = ServoChain(sc.servo, h, tuple(sc.servo_faults), rudder=rud_cfg)
        else:
            raise ValueError(f"unknown servo protocol {sc.servo_protocol!r}: dbc, dronecan")
    srv = rsrv = None
    cs = None  # the vertical target at the along-track distance of the first measurement
    n = int(round(dur / h))
    seabed = sc.seabed
    rstream = None
    if sc.rangers is not None and seabed is not None:
        from .models.rangers3 import stream3

        rstream = stream3(sc.rangers, seabed, h)
    collector = RangeCollector()
    path_v = None if params.sb_enable else c3.vert.path
    rows: list[tuple] = []
    fs_events: list[str] = []
    bottom_events: list[str] = []
    collision_t = None
    contact = None
    if seabed is not None:
        from .models.seabed2d import contact2d as contact
    _tnew = tuple.__new__
    for k in range(n):
        tk = k * h
        vg = plant.ground_velocity(tk, ps)
        m = _tnew(Measurement3, (tk, ps.x, ps.y, ps.z, ps.phi, ps.theta, ps.psi, vg[0], vg[1],
                                 vg[2], ps.p, ps.q, ps.r))
        if enc is not None:
            m = enc(m)
        if cs is None:
            cs = initial_cycle3_state(c3, 0.0, along_track(c3.path, 0.0, m.x, m.y))
        ranges = None
        if rstream is not None:
            for rd in rstream(tk, ps.x, ps.y, ps.z, ps.phi, ps.theta, ps.psi):
                d = decode(encode(rd.ident, rd.t_meas, rd.range_m, rd.r_min_m, rd.r_max_m,
                                  rd.noise_sd_m), tk)
                if d is not None:
                    collector.add(*d)
            ranges = collector.take()
        if chain is not None:
            lk = chain.autopilot
            srv = ServoReport(lk.t_status, lk.fin_angle_rad or 0.0, lk.fault, lk.conflict)
            r = lk.rudder_report()
            rsrv = ServoReport(r.t_status, r.fin_angle_rad or 0.0, r.fault, r.conflict)
        cs, o = cycle3(cc, cs, Cycle3Input(m, ps.de, ps.dr, servo=srv, rudder_servo=rsrv,
                                           ranges=ranges, t=tk))
        rows.append(with_truth3(o.row, ps, vg, path_v=path_v, path_h=c3.path, seabed=seabed))
        if o.decision.events:
            fs_events.extend(o.decision.events)
        if o.bottom_events:
            bottom_events.extend(o.bottom_events)
        cmd = (o.command, o.rudder)
        fin_end = None
        if chain is not None:
            de_end, dr_end = chain.step_pair(k, o.command, o.rudder)
            # a status that did not come: that pair keeps its angle (the plant's last)
            fin_end = (ps.de if de_end is None else de_end, ps.dr if dr_end is None else dr_end)
        ps = plant.advance(tk, ps, cmd if enc_cmd is None else enc_cmd(cmd), h, fin_end)
        if contact is not None and contact(seabed, ps.x, ps.y, ps.z):
            collision_t = (k + 1) * h
            bottom_events.append(f"COLLISION at t={collision_t:.3f}s: x = {ps.x:.2f} m, "
                                 f"y = {ps.y:.2f} m, z = {ps.z:.2f} m, seabed "
                                 f"{seabed.depth(ps.x, ps.y):.2f} m")
            break
    data = np.array(rows, dtype=float).reshape(-1, len(LOG3_COLUMNS))
    if cs is None:  # no step at all
        cs = initial_cycle3_state(c3, 0.0, along_track(c3.path, 0.0, x0, y0))
    st_v = cs.vert.core
    summ = summarise(data[:, :_N2], h, st_v.rejected + cs.horiz.rejected,
                     st_v.nonfinite + cs.horiz.nonfinite, fin_limit_deg=params.fin_dc_max_deg)
    summ["model"] = "6dof"
    summ["path_length_m"] = sc.path.length
    summ["failsafe_events"] = fs_events
    alt_set = params.sb_alt_m if (seabed is not None or params.sb_enable) else None
    # per-leg altitudes: the mission's own figures take each leg's (a set-point of None)
    varied = len({a for _, a in alts}) > 1 and bool(params.sb_enable)
    mdata = mission_figures(sc, data, params, None if varied else alt_set, summ)
    if alt_set is not None:
        summ.update(bottom_summary(mdata[:, :_N2], h, params, st_v.sb, bottom_events,
                                   collision_t))
    summ.update(lateral_summary(mdata, h, params.h_fin_dc_max_deg, alt_set))
    return RunResult3(sc, LOG3_COLUMNS, data, summ)


def write_outputs3(res: RunResult3, out_dir: str | FsPath, plots: bool = False) -> FsPath:
    """``log.csv`` (the 3-D columns, repr floats) and ``summary.json`` into out_dir; with
    ``plots`` the 3-D figures (sim_plant.plots3d)."""
    d = FsPath(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_log_csv(d / "log.csv", res.data.tolist(), res.columns)
    summ = dict(res.summary)
    sc = res.scenario
    summ["scenario"] = {"controller": sc.controller, "model": "6dof",
                        "initial": None if sc.initial is None else list(sc.initial),
                        "params": dict(sc.params), "couple": sc.couple}
    write_summary(d / "summary.json", summ)
    if sc.mission is not None:
        write_track(d, res.data, res.columns, sc.mission)
    if plots:
        from .plots3d import plot_run3d

        sb = sc.seabed
        path_xy = sample_path(sc.path)
        alt = summ.get("altitude_setpoint_m")
        plot_run3d(list(res.columns), res.data, d,
                   seabed_depth=(sb.depth_array if sb is not None else None),
                   path_xy=path_xy, set_point_m=alt)
    return d


def write_track(d: FsPath, data: np.ndarray, columns, mf) -> None:
    """A mission run's track for GIS tools (issue 25 item 5): ``track.geojson`` (RFC 7946,
    lon/lat on WGS-84 through the mission's origin, elevation = -depth) and ``track.kml``, the
    waypoints as points. The true state (x, y, z, alt_true) of the log."""
    from autopilot.geodetic import degE7, ned_to_geodetic
    from autopilot.mission import MissionItem
    from autopilot.track_export import track_geojson, track_kml, write_geojson

    col = {c: i for i, c in enumerate(columns)}
    org = mf.origin
    x, y, z = data[:, col["x"]], data[:, col["y"]], data[:, col["z"]]
    lat = np.full(len(x), np.nan)
    lon = np.full(len(x), np.nan)
    for k in range(len(x)):
        if math.isfinite(x[k]) and math.isfinite(y[k]):
            lat[k], lon[k], _ = ned_to_geodetic(org, float(x[k]), float(y[k]), 0.0)
    alt = data[:, col["alt_true"]] if "alt_true" in col else np.full(len(x), np.nan)
    wps = []
    for seq, (n, e) in zip(mf.plan.seqs, mf.plan.positions, strict=True):
        if seq < 0:  # a resumed flight's start vertex: no item
            continue
        la, lo, _ = ned_to_geodetic(org, n, e, 0.0)
        wps.append(MissionItem(seq, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, degE7(la), degE7(lo),
                               0.0, 0))
    props = {"origin_lat_deg": org.lat_deg, "origin_lon_deg": org.lon_deg}
    t = data[:, col["t"]]
    write_geojson(d / "track.geojson", track_geojson(lat, lon, z, alt, t, waypoints=wps,
                                                     properties=props))
    (d / "track.kml").write_text(track_kml(lat, lon, z, alt, t, waypoints=wps,
                                           properties=props))


def sample_path(path, step_m: float = 1.0) -> np.ndarray:
    """(N, 2) points (x, y) [m] of a path's horizontal curve every ``step_m``."""
    hp = path.horizontal()
    n = max(2, int(path.length / step_m) + 1)
    return np.array([hp.derivs(s)[:2] for s in np.linspace(0.0, path.length, n)])
