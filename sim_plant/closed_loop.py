"""In-process closed loop: the autopilot core and the simulated plant, stepped in lockstep.

At each control instant t_k = k h the plant state is measured (exactly, or through an encoding
such as the float32 fields of a link), the core computes the fin command, and the plant is
integrated over [t_k, t_k + h] with the command held. One log row per control step: the
autopilot's row with the true state overlaid and the true guidance errors beside the measured
ones (:func:`sim_plant.analysis.with_truth`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath

import numpy as np

from autopilot import core
from autopilot.cycle import CycleConfig, CycleInput, ServoReport, cycle, initial_cycle_state
from autopilot.params import PARAM_TABLE, Params
from autopilot.path import Path, SinusoidPath
from autopilot.ranges import RangeCollector, decode, encode
from autopilot.record import (
    LOG_COLUMNS,
    LogRow,
    bottom_summary,
    rows_array,
    write_log_csv,
    write_summary,
)
from autopilot.vehicle import Vehicle, load_vehicle

from .analysis import summarise, with_truth
from .models.plant import Plant, PlantState
from .models.seabed import contact
from .models.sensors import SensorModel
from .models.servo_model import ServoConfig

__all__ = ["RunSpec", "RunResult", "run", "write_outputs"]


@dataclass
class RunSpec:
    """One in-process closed-loop run (the data of an :class:`sim_plant.scenario.Scenario` made
    into objects, plus the in-process hooks). Units: m, rad, s, Hz."""

    controller: str = "saturated"
    initial: tuple[float, float, float] = (-4.0, 15.0, 0.0)  # x, z, theta of Case I
    duration_s: float = 60.0
    params: Mapping[str, float] = field(default_factory=dict)
    vehicle: Vehicle | None = None
    disturbance: float = 1.0
    fin_limit: bool = True
    path: Path = field(default_factory=SinusoidPath)
    #: applied to every measurement before the core sees it (e.g. float32 rounding of a link)
    encode: Callable[[core.Measurement], core.Measurement] | None = None
    #: sensor noise / bias / freeze model (None: exact measurements)
    sensors: SensorModel | None = None
    #: fin slew limit of the servo [rad/s]
    fin_rate_limit: float = math.inf
    #: factory: CoreConfig -> step callable with the signature of autopilot.core.step
    #: (None: the Python core). Used to fly the C core (autopilot.ccore.make_c_step).
    step_fn: Callable[[core.CoreConfig], Callable] | None = None
    #: the fin is a CAN servo (sim_plant.models.servo_chain): its model and the protocol's 0.01 deg
    #: quantisation replace the plant's own lag; None: the plant's lag model
    servo: ServoConfig | None = None
    servo_faults: tuple = ()
    #: the servo's protocol: "dbc" (fin_servo.dbc) or "dronecan" (docs/dronecan.md)
    servo_protocol: str = "dbc"
    #: run the failsafe supervisor (autopilot.supervisor) in the loop: its fin override goes to
    #: the plant and its events to summary["failsafe_events"]
    supervise: bool = False
    #: applied to every fin command before the plant sees it (e.g. a link's quantisation)
    encode_cmd: Callable[[float], float] | None = None
    #: (time [s], {NAME: value}) pairs: parameters set during the run, as a ground station's
    #: PARAM_SET would (non-structural ones only: the core's state is kept)
    param_changes: tuple[tuple[float, Mapping[str, float]], ...] = ()
    #: a ground-station link whose heartbeats (one per control step) stop at this time [s];
    #: None: no ground-station link
    gcs_until_s: float | None = None
    #: the vehicle model the autopilot is configured with (None: the plant's ``vehicle``)
    model: Vehicle | None = None
    #: the seabed (sim_plant.models.seabed.Seabed: depth(x) [m]); contact with it ends the run as a
    #: collision. None: no seabed (open water)
    seabed: object | None = None
    #: the down-looking range sensors over the seabed (sim_plant.models.rangers.RangeSensorModel);
    #: their readings reach the autopilot as the link's DISTANCE_SENSOR would carry them
    rangers: object | None = None


@dataclass
class RunResult:
    scenario: RunSpec
    columns: tuple[str, ...]
    data: np.ndarray  # (steps, len(columns))
    summary: dict


def _params_for(sc: RunSpec) -> Params:
    over = dict(sc.params)
    over["CTRL_TYPE"] = core.controller_id(sc.controller)
    return Params(over)


def run(sc: RunSpec) -> RunResult:
    """Fly the scenario. Raises ValueError (ParamError, PlantError, VehicleError) on bad input."""
    params = _params_for(sc)
    vehicle = sc.vehicle or load_vehicle()
    if not (math.isfinite(sc.duration_s) and 0 < sc.duration_s <= 86400.0):
        raise ValueError(f"duration {sc.duration_s} s is not in (0, 86400]")
    # the autopilot's model of the vehicle (its w1 prior, fin sign, backstepping model): the
    # plant's own unless the spec gives another (a perturbed plant, a nominal model)
    cfg = core.make_config(params, sc.path, sc.model or vehicle,
                           disturbance_scale=sc.disturbance)
    plant = Plant(vehicle, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                  fin_rate_limit=sc.fin_rate_limit)
    sense = sc.sensors.stream(cfg.h) if sc.sensors is not None else None
    chain = None
    if sc.servo is not None:
        from .models.servo_chain import DronecanChain, ServoChain

        if sc.servo_protocol == "dronecan":
            chain = DronecanChain(sc.servo, cfg.h, tuple(sc.servo_faults), params=params)
        else:
            chain = ServoChain(sc.servo, cfg.h, tuple(sc.servo_faults))
    x0, z0, th0 = sc.initial
    ps: PlantState = plant.initial(x0, z0, th0)
    cc = CycleConfig(cfg, core.step if sc.step_fn is None else sc.step_fn(cfg), sc.supervise)
    cs = initial_cycle_state(cfg)
    h = cfg.h
    n = int(round(sc.duration_s / h))
    rows: list[LogRow] = []
    _tnew = tuple.__new__  # the hot loop's NamedTuples without their Python-level __new__
    Measurement = core.Measurement
    path = sc.path
    enc = sc.encode
    enc_cmd = sc.encode_cmd
    fs_events: list[str] = []
    servo = None
    changes = sorted(sc.param_changes, key=lambda c: c[0])
    over = params.as_dict() if changes else {}
    gcs_until = sc.gcs_until_s
    seabed = sc.seabed
    depth_fn = seabed.depth if seabed is not None else None
    rstream = (sc.rangers.stream(seabed, h)
               if sc.rangers is not None and seabed is not None else None)
    collector = RangeCollector()
    truth_path = None if params.sb_enable else path
    bottom_events: list[str] = []
    bases: list[str] = []  # what the surface action flew on, in order (supervisor)
    collision_t = None
    for k in range(n):
        while changes and k * h >= changes[0][0] - 1e-12:
            over.update(changes.pop(0)[1])
            new_p = Params(over)
            if any(new_p[k_] != params[k_] for k_, d_ in PARAM_TABLE.items() if d_.reset):
                raise ValueError("param_changes: structural parameters cannot change mid-run")
            params = new_p
            cfg = replace(cfg, params=params)
            cc = CycleConfig(cfg, cc.step, cc.supervise)
        m = _tnew(Measurement, (k * h, *ps[:6]))  # x, z, theta, u, w, q
        if sense is not None:
            m = sense(m)
        if enc is not None:
            m = enc(m)
        if chain is not None:
            lk = chain.autopilot
            servo = ServoReport(lk.t_status, lk.fin_angle_rad or 0.0, lk.fault, lk.conflict)
        ranges = None
        if rstream is not None:
            tk = k * h
            for rd in rstream(tk, ps.x, ps.z, ps.theta):
                # through the link's encoding (DISTANCE_SENSOR: cm, ms), as auv-plant sends it
                d = decode(encode(rd.ident, rd.t_meas, rd.range_m, rd.r_min_m, rd.r_max_m,
                                  rd.noise_sd_m), tk)
                if d is not None:
                    collector.add(*d)
            ranges = collector.take()
        cs, o = cycle(cc, cs, CycleInput(
            m, ps.delta, servo=servo, gcs_link=gcs_until is not None,
            gcs_t=None if gcs_until is None else min(k * h, gcs_until), ranges=ranges))
        rows.append(with_truth(o.row, *ps, path=truth_path, seabed=depth_fn))
        if o.decision.events:
            fs_events.extend(o.decision.events)
            b = cs.sup.surface_basis
            if b and b not in bases:
                bases.append(b)
        if o.bottom_events:
            bottom_events.extend(o.bottom_events)
        cmd = o.command
        fin_end = None
        if chain is not None:
            fin_end = chain.step(k, cmd)
            if fin_end is None:  # no status from the servo: the plant keeps the last angle
                fin_end = ps.delta
        if enc_cmd is not None:
            cmd = enc_cmd(cmd)
        ps = plant.advance(k * h, ps, cmd, h, fin_end)
        if seabed is not None and contact(seabed, ps.x, ps.z):
            collision_t = (k + 1) * h
            bottom_events.append(f"COLLISION at t={collision_t:.3f}s: x = {ps.x:.2f} m, "
                                 f"z = {ps.z:.2f} m, seabed {seabed.depth(ps.x):.2f} m")
            break
    data = rows_array(rows)
    summ = summarise(data, h, cs.core.rejected, cs.core.nonfinite,
                     fin_limit_deg=params.fin_dc_max_deg)
    if sc.supervise:
        summ["failsafe_events"] = fs_events
        # what SURFACE flew on (autopilot.fallback.surface_basis), each once in order; None: no
        # surface action
        summ["failsafe_surface_basis"] = "; ".join(bases) if bases else None
    if seabed is not None or params.sb_enable:
        summ.update(bottom_summary(data, h, params, cs.core.sb, bottom_events, collision_t))
    return RunResult(sc, LOG_COLUMNS, data, summ)


def write_outputs(res: RunResult, out_dir: str | FsPath) -> FsPath:
    """Write ``log.csv`` (repr floats, byte-reproducible) and ``summary.json`` into out_dir."""
    d = FsPath(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    write_log_csv(d / "log.csv", res.data.tolist())
    summ = dict(res.summary)
    sc = res.scenario
    summ["scenario"] = {
        "controller": sc.controller,
        "initial": list(sc.initial),
        "duration_s": sc.duration_s,
        "disturbance": sc.disturbance,
        "fin_limit": sc.fin_limit,
        "params": dict(sc.params),
        "vehicle": (sc.vehicle or load_vehicle()).name,
    }
    write_summary(d / "summary.json", summ)
    return d
