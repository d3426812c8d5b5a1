"""In-process closed loop: the autopilot core and the simulated plant, stepped in lockstep.

At each control instant t_k = k h the plant state is measured (exactly, or through an encoding
such as the float32 fields of a link), the core computes the fin command, and the plant is
integrated over [t_k, t_k + h] with the command held. One log row per control step.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from autopilot import core
from autopilot.params import Params
from autopilot.path import Path, SinusoidPath
from autopilot.supervisor import SupervisorInput, SupervisorState, fin_reference, supervise
from autopilot.vehicle import Vehicle, load_vehicle

from .plant import Plant, PlantState
from .sensors import SensorModel
from .servo_node import ServoConfig

__all__ = ["Scenario", "RunResult", "run", "LOG_COLUMNS", "summarise", "write_outputs"]

#: Columns of log.csv (SI units, rad). The first 13 are the ones the issue names.
LOG_COLUMNS = (
    "t", "x", "z", "theta", "w", "q", "delta", "delta_c", "x_e", "z_e", "v_e", "q_e", "s",
    "u", "v_v", "q_d", "s_dot", "A", "delta_0", "delta_1A", "E_sgn", "comp", "delta_ca",
    "saturated", "E_hat", "w0_norm", "w1_norm", "w2_norm", "status",
)

SETTLE_Z_M = 0.05
SETTLE_V_RAD = math.radians(1.0)


@dataclass
class Scenario:
    """One closed-loop run. Units: m, rad, s, Hz."""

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
    #: the fin is a CAN servo (sim_plant.servo_chain): its model and the protocol's 0.01 deg
    #: quantisation replace the plant's own lag; None: the plant's lag model
    servo: ServoConfig | None = None
    servo_faults: tuple = ()
    #: run the failsafe supervisor (autopilot.supervisor) in the loop: its fin override goes to
    #: the plant and its events to summary["failsafe_events"]
    supervise: bool = False
    #: applied to every fin command before the plant sees it (e.g. a link's quantisation)
    encode_cmd: Callable[[float], float] | None = None


@dataclass
class RunResult:
    scenario: Scenario
    columns: tuple[str, ...]
    data: np.ndarray  # (steps, len(columns))
    summary: dict


def _params_for(sc: Scenario) -> Params:
    over = dict(sc.params)
    over["CTRL_TYPE"] = core.controller_id(sc.controller)
    return Params(over)


def run(sc: Scenario) -> RunResult:
    """Fly the scenario. Raises ValueError (ParamError, PlantError, VehicleError) on bad input."""
    params = _params_for(sc)
    vehicle = sc.vehicle or load_vehicle()
    if not (math.isfinite(sc.duration_s) and 0 < sc.duration_s <= 86400.0):
        raise ValueError(f"duration {sc.duration_s} s is not in (0, 86400]")
    cfg = core.make_config(params, sc.path, vehicle, disturbance_scale=sc.disturbance)
    plant = Plant(vehicle, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                  fin_rate_limit=sc.fin_rate_limit)
    sense = sc.sensors.stream() if sc.sensors is not None else None
    chain = None
    if sc.servo is not None:
        from .servo_chain import ServoChain

        chain = ServoChain(sc.servo, cfg.h, tuple(sc.servo_faults))
    x0, z0, th0 = sc.initial
    ps: PlantState = plant.initial(x0, z0, th0)
    st = core.initial_state(cfg)
    h = cfg.h
    n = int(round(sc.duration_s / h))
    out_rows: list[tuple] = []
    enc = sc.encode
    enc_cmd = sc.encode_cmd
    step_fn = core.step if sc.step_fn is None else sc.step_fn(cfg)
    last_diag = None
    sup_state = SupervisorState() if sc.supervise else None
    fs_events: list[str] = []
    last_valid_t: float | None = None
    fin_ref = 0.0  # expected fin angle for the servo monitor [rad]
    w_used: dict[int, np.ndarray] = {}  # estimates of each step; norms computed after the loop
    for k in range(n):
        t = k * h
        m = core.Measurement(t, ps.x, ps.z, ps.theta, ps.u, ps.w, ps.q)
        if sense is not None:
            m = sense(m)
        if enc is not None:
            m = enc(m)
        s_logged = st.s  # path parameter used at this step
        st, out = step_fn(cfg, st, m)
        d = out.diag if out.diag is not None else last_diag
        last_diag = d
        if d is None:
            g_vals = (math.nan,) * 4
            rest = (math.nan,) * 14
        else:
            g = d.g
            g_vals = (g.x_e, g.z_e, g.v_e, g.q_e)
            rest = (
                ps.u, g.v_v, g.q_d, g.s_dot, d.A, d.delta_0, d.delta_1A, d.E_sgn, d.comp,
                d.delta_ca, float(d.saturated), d.E_hat, 0.0, 0.0, 0.0,
            )
            if d.W is not None:
                w_used[k] = d.W
        out_rows.append((
            t, ps.x, ps.z, ps.theta, ps.w, ps.q, ps.delta, out.delta_c, *g_vals, s_logged,
            *rest, float(out.status),
        ))
        cmd = out.delta_c
        if out.status != core.STATUS_REJECTED_INPUT:
            last_valid_t = t
        if sup_state is not None:
            est = float(np.abs(st.W).max()) if st.W.size else 0.0
            srv = {}
            if chain is not None:
                lk = chain.autopilot
                srv = dict(servo_link=True, servo_t=lk.t_status, servo_cmd=fin_ref,
                           servo_meas=lk.fin_angle_rad or 0.0,
                           servo_fault=bool(lk.status is not None and lk.status.faults))
            sup_state, dec = supervise(params, sup_state, SupervisorInput(
                t=t, armed=True, sensor_t=last_valid_t,
                theta=m.theta, z=m.z, z_e=d.g.z_e if d is not None else 0.0,
                core_status=out.status, est_max=max(est, abs(st.E_hat)), **srv))
            fs_events.extend(dec.events)
            if dec.fin_override is not None:
                cmd = dec.fin_override
            # the angle a healthy servo reaches at t_{k+1} under this command
            fin_ref = fin_reference(fin_ref, cmd, h, params.fin_lambda_s, cfg.dc_max)
        fin_end = None
        if chain is not None:
            fin_end = chain.step(k, cmd)
            if fin_end is None:  # no status from the servo: the plant keeps the last angle
                fin_end = ps.delta
        if enc_cmd is not None:
            cmd = enc_cmd(cmd)
        ps = plant.advance(t, ps, cmd, h, fin_end)
    rows = np.array(out_rows, dtype=float).reshape(n, len(LOG_COLUMNS))
    if w_used:
        ks = np.fromiter(w_used.keys(), dtype=np.intp, count=len(w_used))
        Ws = np.stack(list(w_used.values()))
        i0 = LOG_COLUMNS.index("w0_norm")
        rows[ks, i0 : i0 + 3] = np.sqrt((Ws * Ws).sum(axis=2))
    summ = summarise(LOG_COLUMNS, rows, h, st)
    if sup_state is not None:
        summ["failsafe_events"] = fs_events
    return RunResult(sc, LOG_COLUMNS, rows, summ)


def summarise(columns: Sequence[str], rows: np.ndarray, h: float, st=None) -> dict:
    """The summary.json figures of a log (see README for their definitions)."""
    col = {c: i for i, c in enumerate(columns)}
    t = rows[:, col["t"]]
    z_e = rows[:, col["z_e"]]
    v_e = rows[:, col["v_e"]]
    dc = rows[:, col["delta_c"]]
    finite = bool(np.isfinite(rows).all())
    inside = (np.abs(z_e) < SETTLE_Z_M) & (np.abs(v_e) < SETTLE_V_RAD)
    settle = None
    if len(inside) and inside[-1]:
        bad = np.nonzero(~inside)[0]
        idx = 0 if len(bad) == 0 else int(bad[-1]) + 1
        settle = float(t[idx])
    out = {
        "steps": int(len(rows)),
        "duration_s": float(len(rows) * h),
        "rate_hz": float(1.0 / h),
        "settle_time_s": settle,
        "settle_tolerance": {"z_e_m": SETTLE_Z_M, "v_e_deg": 1.0},
        "max_abs_delta_c_deg": float(np.degrees(np.nanmax(np.abs(dc)))) if len(dc) else 0.0,
        "max_abs_delta_deg": float(np.degrees(np.nanmax(np.abs(rows[:, col["delta"]])))),
        "iae_z_e": float(np.nansum(np.abs(z_e)) * h),
        "final_z_e": float(z_e[-1]),
        "final_v_e": float(v_e[-1]),
        "finite": finite,
    }
    if st is not None:
        out["rejected_inputs"] = int(st.rejected)
        out["nonfinite_updates"] = int(st.nonfinite)
    return out


def write_outputs(res: RunResult, out_dir: str | FsPath) -> FsPath:
    """Write ``log.csv`` (repr floats, byte-reproducible) and ``summary.json`` into out_dir."""
    d = FsPath(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "log.csv", "w", newline="\n") as f:
        f.write(",".join(res.columns) + "\n")
        for r in res.data.tolist():
            f.write(",".join(map(repr, r)) + "\n")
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
    (d / "summary.json").write_text(json.dumps(summ, indent=2, sort_keys=True) + "\n")
    return d
