"""ctypes wrapper of the compiled closed loop in 3-D (``src/auv_loop3.c``, issue 26 item 1).

:func:`run_compiled3` flies a :class:`sim_plant.closed_loop3.RunSpec3` with no Python per step
and returns the :class:`~sim_plant.closed_loop3.RunResult3` of
:func:`sim_plant.closed_loop3.run3` with the C core (``step_fn=autopilot.ccore.make_c_step``):
the same rows (:data:`autopilot.record3.LOG3_COLUMNS`, every double the same bits) and the same
summary. Compiled, in C:

* the 6-DOF plant of :mod:`sim_plant.models.plant6` (``_make_rhs6``, ``Plant6._advance``: RK4
  with both fin commands held, the fin lags, the mechanical and the slew limits, the water
  surface, the divergence check and the exceptions Python raises inside the integration:
  the same :class:`~sim_plant.models.plant.PlantError` text), ``couple``, ``k_prop``, the
  disturbance scale, the ocean current (:class:`sim_plant.models.current.Current`: constant,
  or its random walk from the knots the current itself draws, made here before the loop);
* the 3-D cycle of :func:`autopilot.cycle3.cycle3`: the horizontal plane's C step on the
  mirrored measurement (:func:`autopilot.core3d.horizontal_step`), the along-track distance,
  the vertical cycle (:func:`autopilot.cycle.cycle`: the same C code as the 2-D loop's,
  ``vcycle`` in src/auv_loop.c), the supervisor's 2-D triggers and the 3-D ones ROLL, XTRACK,
  MISSION_END (``end_s``) and MISSION_HOLD (``hold``), the rudder logic, the row;
* per-leg altitudes (``Cycle3Config.altitudes``): one C core configuration per entry (SB_ALT_M
  the entry's), chosen each step by bisection on the horizontal target's s before the step,
  the vertical state carried over;
* the seabed b(x, y) of :mod:`sim_plant.models.seabed2d`: a profile (knots, ``Sinusoid``,
  ``SpectralSum``), a bilinear grid (``GridDepths``), the plane waves (``PlaneWaves``, rough2d);
  ``b_true``, ``alt_true``, the contact check;
* the range beams in 3-D (:func:`sim_plant.models.rangers3.stream3`): ``cast3`` at the whole
  pose (the march with the knots' or the grid lines' crossings, the bisection), the draws per
  beam made here before the loop in ``_measure``'s order, rates, latency, noise, dropouts,
  outliers, lost windows, the DVL's altitude, the link's DISTANCE_SENSOR rounding and the
  collector (the 2-D loop's code with the 3-D cast);
* the truth overlay :func:`sim_plant.closed_loop3.with_truth3`.

The summary is computed here from the rows, as run3 does (``summarise``, ``mission_figures``,
``bottom_summary`` with SB_ENABLE, ``lateral_summary``). A spec with a feature the loop does not
fly raises :class:`~sim_plant.compiled.loop.NotCompiled` (:func:`unsupported3`, one line per
feature). The forward-looking sonar (``RangeSensorModel.forward``) is flown as in the 2-D
loop: its rays in the slots after the beams, cast through the whole attitude (their lateral
component 0 in the body, as rangers3's). The library is the 2-D loop's (:func:`sim_plant.compiled.loop.library`): one
translation unit, built on first use. docs/compiled.md ("3-D") has the equality table.
"""

from __future__ import annotations

import ctypes as ct
import math
from types import SimpleNamespace

import numpy as np

from autopilot import core
from autopilot.core3d import along_track
from autopilot.cycle3 import Cycle3Config
from autopilot.params import Params
from autopilot.path3d import Helix, Lawnmower
from autopilot.path_waypoints import WaypointPath
from autopilot.record import LOG_COLUMNS, bottom_summary
from autopilot.record3 import LOG3_COLUMNS, lateral_summary
from autopilot.seabed import N_BEAMS
from autopilot.vehicle6 import Vehicle6

from ..analysis import summarise
from ..closed_loop3 import (
    RunResult3,
    RunSpec3,
    mission_figures,
    params_of3,
    prepare3,
)
from ..models.current import Current
from ..models.plant6 import Plant6, _inverse3
from ..models.rangers import RangeSensorModel, RangeStream
from ..models.seabed import HULL_RADIUS_M, Seabed, Sinusoid, SpectralSum
from ..models.seabed2d import GridDepths, PlaneWaves, Seabed2D
from . import loop as _loop
from .loop import NotCompiled, Result, Spec

__all__ = ["run_compiled3", "unsupported3", "N_COLS3", "NotCompiled"]

#: Columns of a 3-D row (autopilot.record3.LOG3_COLUMNS).
N_COLS3 = len(LOG3_COLUMNS)
_N2 = len(LOG_COLUMNS)
_END_DOMAIN, _END_ZERODIV = 3, 4
_CUR_NONE, _CUR_CONSTANT, _CUR_WALK = 0, 1, 2
_SB3_PROFILE, _SB3_GRID, _SB3_WAVES = 0, 1, 2
_DP = ct.POINTER(ct.c_double)

#: the plant's reals of auvl_spec3 before the inverse mass matrix, in order
_PLANT_A = ("m", "inv_w", "inv_q", "mzg", "mxg", "Zuq", "Zuw", "Zww", "Zqq", "WB", "Muq", "Muw",
            "Mww", "Mqq", "xGW", "zGWB", "Mud", "aw", "aq", "damp", "dom", "lam_e", "Zvp", "Zrp",
            "Mvp", "Mrp", "Ixx_Izz")
_PLANT_B = ("Yuv", "Yvv", "Yur", "Yrr", "Ywp", "Ypq", "Nuv", "Nvv", "Nur", "Nrr", "Nwp", "Npq",
            "Kpp", "Kprop", "Izz_Iyy", "Iyy_Ixx", "Yud", "Nud", "lam_r", "rate_limit",
            "fin_max", "rudder_max")


class Spec3(ct.Structure):
    """auvl_spec3 (src/auv_loop3.h), field for field."""

    _fields_ = (
        [(n, ct.c_double) for n in _PLANT_A] + [("inv", ct.c_double * 9)]
        + [(n, ct.c_double) for n in _PLANT_B]
        + [(n, ct.c_int32) for n in ("couple", "fin_limit", "n_sub", "current_kind")]
        + [("h", ct.c_double), ("hs", ct.c_double), ("n_steps", ct.c_int64),
           ("x0", ct.c_double * 14), ("cur_bx", ct.c_double), ("cur_by", ct.c_double),
           ("cur_tau", ct.c_double), ("cur_knots", _DP), ("cur_n", ct.c_int64),
           ("end_s", ct.c_double)]
        + [(n, ct.c_int32) for n in ("hold", "h_fuzzy", "h_n_rules", "act_env", "act_mis",
                                     "pad_")]
        + [("fs_roll_rad", ct.c_double), ("fs_xtrack_m", ct.c_double)]
        + [(n, ct.c_int32) for n in ("sb3_kind", "sb3_nx", "sb3_ny", "sb3_n")]
        + [(n, _DP) for n in ("sb3_xs", "sb3_ys", "sb3_d", "sb3_amp", "sb3_kx", "sb3_ky",
                              "sb3_ph")]
        + [("sb3_mean", ct.c_double), ("beam_stbd", ct.c_double * _loop.SLOTS), ("march3", _DP),
           ("march3_cap", ct.c_int64), ("n_alt", ct.c_int64), ("alt_s", _DP), ("alt_m", _DP),
           ("alt_cfg", ct.POINTER(ct.c_void_p)), ("alt_k", ct.POINTER(ct.c_int32))]
    )


_declared: list[object] = []


def _lib():
    """The loop's library (sim_plant.compiled.loop.library) with auvl_run3 declared. Raises
    CompiledUnavailable (also for a library of another 3-D ABI), CCoreUnavailable."""
    lib = _loop.library()
    if not _declared:
        L = lib.lib
        try:
            L.auvl_abi3.restype = ct.c_int64
            L.auvl_abi3.argtypes = []
        except AttributeError:
            raise _loop.CompiledUnavailable(
                "the compiled loop's library has no 3-D loop (auvl_run3): rebuild it") from None
        if L.auvl_abi3() != ct.sizeof(Spec3):
            raise _loop.CompiledUnavailable("the compiled loop has another 3-D ABI than "
                                            "sim_plant/compiled/loop3.py: rebuild it")
        vp = ct.c_void_p
        L.auvl_run3.restype = ct.c_int32
        L.auvl_run3.argtypes = [ct.POINTER(Spec3), ct.POINTER(Spec), vp, vp, vp, vp, _DP, _DP,
                                ct.POINTER(Result)]
        _declared.append(L)
    return lib


def unsupported3(sc: RunSpec3) -> list[str]:
    """What of ``sc`` the compiled 3-D loop does not fly (empty: it flies all of it)."""
    bad = []
    if sc.step_fn is not None and getattr(sc.step_fn, "__name__", "") != "make_c_step":
        bad.append("step_fn (the compiled loop always flies the C core's double build)")
    for name, what in (("encode", "a measurement encoding"), ("encode_cmd", "a command encoding"),
                       ("servo", "a CAN servo chain"), ("plant_factory", "a plant variant")):
        if getattr(sc, name) is not None:
            bad.append(f"{name} ({what})")
    if sc.servo_faults:
        bad.append("servo_faults")
    if not isinstance(sc.path, (Lawnmower, Helix, WaypointPath)):
        bad.append(f"path {type(sc.path).__name__} (Lawnmower, Helix, WaypointPath only)")
    sb = sc.seabed
    if sb is not None and not isinstance(sb, Seabed2D):
        bad.append("seabed (a sim_plant.models.seabed2d.Seabed2D only)")
    elif sb is not None and sb.profile is not None and not isinstance(sb.profile, Seabed):
        bad.append("seabed profile (a sim_plant.models.seabed.Seabed only)")
    elif sb is not None and sb.profile is not None and sb.profile.func is not None and not \
            isinstance(sb.profile.func, (Sinusoid, SpectralSum)):
        bad.append(f"seabed function {type(sb.profile.func).__name__}")
    elif sb is not None and sb.grid is not None and not isinstance(sb.grid, GridDepths):
        bad.append("seabed grid (a GridDepths only)")
    elif sb is not None and sb.func is not None and not isinstance(sb.func, PlaneWaves):
        bad.append(f"seabed field {type(sb.func).__name__} (PlaneWaves only)")
    rg = sc.rangers
    if rg is not None and not isinstance(rg, RangeSensorModel):
        bad.append("rangers (a sim_plant.models.rangers.RangeSensorModel only)")
    elif rg is not None:
        ids = sorted(b.ident for b in rg.beams)
        if not set(ids) <= set(range(N_BEAMS)):
            bad.append(f"range beams {ids} (ids 0-{N_BEAMS - 1})")
        if rg.forward and rg.forward_sonar.rays > _loop.FWD_RAYS:
            bad.append(f"a forward sonar of {rg.forward_sonar.rays} rays (at most "
                       f"{_loop.FWD_RAYS})")
    if sc.current is not None and not isinstance(sc.current, Current):
        bad.append("current (a sim_plant.models.current.Current only)")
    if sc.vehicle6 is not None and not isinstance(sc.vehicle6, Vehicle6):
        bad.append("vehicle6 (a Vehicle6 only)")
    return bad


def _plant_into(s3: Spec3, plant: Plant6) -> None:
    """plant6._make_rhs6's constants, with its operations, and the limits."""
    v6 = plant.vehicle6
    veh = v6.vertical
    m = veh.m
    scale = plant.disturbance_scale
    vals = {
        "m": m, "inv_w": 1.0 / (m - veh.Z_wdot), "inv_q": 1.0 / (veh.I_yy - veh.M_qdot),
        "mzg": m * veh.z_G, "mxg": m * veh.x_G, "Zuq": veh.Z_uq, "Zuw": veh.Z_uw,
        "Zww": veh.Z_ww, "Zqq": veh.Z_qq, "WB": veh.W - veh.B, "Muq": veh.M_uq,
        "Muw": veh.M_uw, "Mww": veh.M_ww, "Mqq": veh.M_qq, "xGW": veh.x_G * veh.W,
        "zGWB": veh.z_G * veh.W - v6.z_B * veh.B, "Mud": veh.M_uudelta,
        "aw": veh.a_w * scale, "aq": veh.a_q * scale, "damp": veh.d_amp, "dom": veh.d_omega,
        "lam_e": veh.lambda_s, "Zvp": v6.Z_vp, "Zrp": v6.Z_rp, "Mvp": v6.M_vp, "Mrp": v6.M_rp,
        "Ixx_Izz": v6.I_xx - v6.I_zz,
        "Yuv": v6.Y_uv, "Yvv": v6.Y_vv, "Yur": v6.Y_ur, "Yrr": v6.Y_rr, "Ywp": v6.Y_wp,
        "Ypq": v6.Y_pq, "Nuv": v6.N_uv, "Nvv": v6.N_vv, "Nur": v6.N_ur, "Nrr": v6.N_rr,
        "Nwp": v6.N_wp, "Npq": v6.N_pq, "Kpp": v6.K_pp,
        "Kprop": v6.K_prop if plant.k_prop else 0.0, "Izz_Iyy": v6.I_zz - veh.I_yy,
        "Iyy_Ixx": veh.I_yy - v6.I_xx, "Yud": v6.Y_uudr, "Nud": v6.N_uudr,
        "lam_r": v6.rudder_lambda_s, "rate_limit": plant.fin_rate_limit,
        "fin_max": veh.fin_max_rad, "rudder_max": v6.rudder_max_rad,
    }
    for name in _PLANT_A + _PLANT_B:
        setattr(s3, name, float(vals[name]))
    inv = _inverse3(v6.lateral_mass_matrix())
    s3.inv[:] = [float(c) for r in inv for c in r]
    s3.couple = 1 if plant.couple else 0
    s3.fin_limit = 1 if plant.fin_limit else 0


def _current_into(s3: Spec3, cur: Current | None, dur: float, keep: list) -> None:
    """The current's fields: its base and, for a random walk, the knots it draws (through the
    current's own generator, so both loops read the same ones) up to the run's end."""
    if cur is None:
        s3.current_kind = _CUR_NONE
        return
    bx, by, _ = cur.velocity_ned(0.0)  # t <= 0: the base
    s3.cur_bx, s3.cur_by = bx, by
    if cur.is_constant:
        s3.current_kind = _CUR_CONSTANT
        return
    s3.current_kind = _CUR_WALK
    s3.cur_tau = cur.walk_tau_s
    k_max = int(dur / cur.walk_tau_s) + 2  # the RK4's last time is the run's end
    cur.velocity_ned(k_max * cur.walk_tau_s)  # draws the knots up to k_max + 1
    knots = np.array(cur.__dict__["_knots"][:k_max + 2], dtype=float).reshape(-1, 2)
    keep.append(knots)
    s3.cur_knots, s3.cur_n = knots.ctypes.data_as(_DP), len(knots)


class _MarchRoom:
    """What loop._bottom_into reads of a seabed (``len(xs)``: the march scratch's room for
    the crossings, beside the beams' grids) for a seabed b(x, y) whose march has its own
    scratch (a grid, the plane waves: auvl_spec3.march3)."""

    xs: tuple = ()


def _vertical_spec(params: Params, sc: RunSpec3, c3, h: float, n: int, keep: list) -> Spec:
    """The 2-D loop's spec of the vertical cycle (its supervisor, bottom following and the
    range beams' draws, grids and buffers)."""
    spec = Spec()
    cfg = c3.vert
    spec.h = h
    spec.n_sub = 1
    spec.n_steps = n
    spec.fuzzy = 1 if cfg.ctrl != 0 else 0
    spec.n_rules = cfg.basis.n_rules
    spec.truth_path = 0 if params.sb_enable else 1
    _loop._supervisor_into(spec, params, cfg)
    spec.supervise = 1 if sc.supervise else 0
    sb = sc.seabed
    if sb is not None:
        spec.clearance = HULL_RADIUS_M  # seabed2d.contact2d's
        if sb.profile is not None:
            _loop._seabed_into(spec, sb.profile, keep)
    if params.sb_enable:
        room = None if sb is None else sb.profile if sb.profile is not None else _MarchRoom()
        # RangeStream3's checks are RangeStream's (h, the rates): _bottom_into makes them
        _loop._bottom_into(spec, params, sc, room, h, n, keep)
    return spec


def _seabed3_into(s3: Spec3, sc: RunSpec3, spec: Spec, keep: list) -> None:
    """A grid or a PlaneWaves seabed's fields (a profile is the vertical spec's), and the
    beams' lateral direction components with the 3-D march's scratch."""
    sb = sc.seabed
    rg = sc.rangers
    if rg is not None:
        for i, beam in enumerate(rg.beams):  # rangers3.beam_direction3's stbd
            s3.beam_stbd[i] = math.sin(beam.tilt_rad) * math.sin(beam.azimuth_rad)
    if sb is None or sb.profile is not None:
        s3.sb3_kind = _SB3_PROFILE
        return
    n_cross = 0
    if sb.grid is not None:
        g = sb.grid
        xs, ys = (np.ascontiguousarray(a, dtype=float) for a in (g.xs, g.ys))
        d = np.ascontiguousarray(g.depths, dtype=float)
        keep += [xs, ys, d]
        s3.sb3_kind, s3.sb3_nx, s3.sb3_ny = _SB3_GRID, len(xs), len(ys)
        s3.sb3_xs, s3.sb3_ys, s3.sb3_d = (a.ctypes.data_as(_DP) for a in (xs, ys, d))
        n_cross = len(xs) + len(ys)
    else:
        f = sb.func
        am, kx, ky, ph = (np.array(v, dtype=float) for v in (f.amps, f.kxs, f.kys, f.phases))
        keep += [am, kx, ky, ph]
        s3.sb3_kind, s3.sb3_n, s3.sb3_mean = _SB3_WAVES, len(am), float(f.mean)
        s3.sb3_amp, s3.sb3_kx, s3.sb3_ky, s3.sb3_ph = (a.ctypes.data_as(_DP)
                                                       for a in (am, kx, ky, ph))
    n_grid = max((spec.beam_ngrid[i] for i in range(spec.n_beams + spec.fwd_nrays)),
                 default=0)
    march = np.zeros(n_grid + n_cross + 8)
    keep.append(march)
    s3.march3, s3.march3_cap = march.ctypes.data_as(_DP), len(march)


def _altitudes_into(s3: Spec3, cc: Cycle3Config, params: Params, L, n: int,
                    keep: list) -> tuple[list[Params], np.ndarray] | None:
    """Per-leg altitudes (Cycle3Config.alt_s, alt_vert): each entry's SB_ALT_M and C core
    configuration; the per-step entry array. Returns each entry's parameters and the array of
    the entry flown per step (None: no altitudes flown). Raises NotCompiled when an entry differs from the run's in more than
    SB_ALT_M (bottom following's other reals of the vertical spec)."""
    if not cc.alt_s:
        return None
    ents = cc.alt_vert
    base = [getattr(params.derived if d else params, nm) for nm, d in _loop._SB_PARAMS[1:]]
    pars = []
    for e in ents:
        p_e = e.core.params
        if [getattr(p_e.derived if d else p_e, nm) for nm, d in _loop._SB_PARAMS[1:]] != base:
            raise NotCompiled("the compiled 3-D loop does not fly: altitudes whose entries "
                              "differ in more than SB_ALT_M")
        pars.append(p_e)
    cfgs = [L.config(e.core) for e in ents]
    ptrs = (ct.c_void_p * len(cfgs))(*[ct.addressof(c) for c in cfgs])
    alt_s = np.array(cc.alt_s, dtype=float)
    alt_m = np.array([float(p_e.sb_alt_m) for p_e in pars])
    alt_k = np.zeros(n, dtype=np.int32)
    keep += [cfgs, ptrs, alt_s, alt_m, alt_k]
    s3.n_alt = len(ents)
    s3.alt_s, s3.alt_m = alt_s.ctypes.data_as(_DP), alt_m.ctypes.data_as(_DP)
    s3.alt_cfg = ct.cast(ptrs, ct.POINTER(ct.c_void_p))
    s3.alt_k = alt_k.ctypes.data_as(ct.POINTER(ct.c_int32))
    return pars, alt_k


def run_compiled3(sc: RunSpec3, check: dict | None = None) -> RunResult3:
    """Fly ``sc`` in the compiled 3-D loop: the rows (LOG3_COLUMNS) and the summary of
    :func:`sim_plant.closed_loop3.run3` with the C core (``step_fn=make_c_step``). ``check``
    (a dict) gets ``forward`` as :func:`sim_plant.compiled.loop.run_compiled`'s.

    Raises:
        NotCompiled: ``sc`` uses a feature the compiled 3-D loop does not fly
            (:func:`unsupported3`), or per-leg altitudes whose entries differ from the run in
            more than SB_ALT_M.
        ValueError: as run3 (a range model's rate above the control rate included): ParamError, PlantError (a bad option or initial state, or the
            integration diverged: the same text), VehicleError, Path3DError, a bad duration.
        CompiledUnavailable, autopilot.ccore.CCoreUnavailable: a library is missing.
    """
    bad = unsupported3(sc)
    if bad:
        params_of3(sc)  # a bad parameter is told first, as run3 tells it
        raise NotCompiled("the compiled 3-D loop does not fly: " + "; ".join(bad))
    params, v6, c3, alts, plant, ps, h, dur = prepare3(sc)
    cc3 = Cycle3Config(c3, core.step, core.step, sc.supervise, sc.end_s, alts, None, sc.hold)
    n = int(round(dur / h))
    lib = _lib()
    L = lib.core
    cc_v, cc_h = L.config(c3.vert), L.config(c3.horiz)
    st_v, st_h = L.S["State"](), L.S["State"]()
    keep: list = []
    s3 = Spec3()
    _plant_into(s3, plant)
    nsub = max(1, math.ceil(h / plant.max_substep - 1e-9))
    s3.n_sub, s3.hs, s3.h, s3.n_steps = nsub, h / nsub, h, n
    s3.x0[:] = tuple(ps)
    _current_into(s3, sc.current, n * h, keep)
    s3.end_s = float(sc.end_s)
    s3.hold = 1 if sc.hold else 0
    s3.h_fuzzy = 1 if c3.horiz.ctrl != 0 else 0
    s3.h_n_rules = c3.horiz.basis.n_rules
    s3.act_env, s3.act_mis = int(params.fs_act_env), int(params.fs_act_mis)
    s3.fs_roll_rad, s3.fs_xtrack_m = float(params.derived.fs_roll_rad), float(params.fs_xtrack_m)
    if sc.rangers is not None and sc.seabed is not None:
        RangeStream(sc.rangers, sc.seabed, h)  # run3's stream3: its checks (h, the rates)
    spec = _vertical_spec(params, sc, c3, h, n, keep)
    _seabed3_into(s3, sc, spec, keep)
    legs = _altitudes_into(s3, cc3, params, L, n, keep)
    # the vertical target at the along-track distance of the first measurement (run3's cs)
    s_v0 = along_track(c3.path, 0.0, ps.x, ps.y)
    data = np.empty((n, N_COLS3))
    state3 = np.empty(14)
    cap = 256
    while True:
        ev = np.zeros((cap, _loop._EV_COLS))
        spec.events, spec.ev_cap = ev.ctypes.data_as(_DP), cap
        L.lib.auv_state_init(ct.byref(cc_v), ct.byref(st_v), s_v0)
        L.lib.auv_state_init(ct.byref(cc_h), ct.byref(st_h), 0.0)
        res = Result()
        end = lib.lib.auvl_run3(ct.byref(s3), ct.byref(spec), ct.addressof(cc_v),
                                ct.addressof(st_v), ct.addressof(cc_h), ct.addressof(st_h),
                                data.ctypes.data_as(_DP), state3.ctypes.data_as(_DP),
                                ct.byref(res))
        if res.ev_count <= cap:
            break
        cap = int(res.ev_count)  # more events than the buffer held: fly again with room
    _raise_end(end, res, state3)
    data = data[:res.rows]
    evs = ev[:res.ev_count]
    summ = summarise(data[:, :_N2], h, int(res.rejected), int(res.nonfinite),
                     fin_limit_deg=params.fin_dc_max_deg)
    summ["model"] = "6dof"
    summ["path_length_m"] = sc.path.length
    summ["failsafe_events"] = _loop._events(evs, h)[0] if sc.supervise else []
    alt_set = params.sb_alt_m if (sc.seabed is not None or params.sb_enable) else None
    # per-leg altitudes: the mission's own figures take each leg's (run3's rule)
    varied = len({a for _, a in alts}) > 1 and bool(params.sb_enable)
    mdata = mission_figures(sc, data, params, None if varied else alt_set, summ)
    if alt_set is not None:
        bottom_events = _bottom_events3(evs, h, params, legs)
        collision_t = res.t_end if end == _loop.END_COLLISION else None
        if collision_t is not None:
            x, y, z = state3[0], state3[1], state3[2]
            bottom_events.append(f"COLLISION at t={collision_t:.3f}s: x = {x:.2f} m, "
                                 f"y = {y:.2f} m, z = {z:.2f} m, seabed "
                                 f"{sc.seabed.depth(x, y):.2f} m")
        sb_state = SimpleNamespace(accepted=int(res.sb_accepted),
                                   rejected=tuple(res.sb_rejected)) if res.has_sb else ()
        summ.update(bottom_summary(mdata[:, :_N2], h, params, sb_state, bottom_events,
                                   collision_t))
    summ.update(lateral_summary(mdata, h, params.h_fin_dc_max_deg, alt_set))
    if check is not None:
        check["forward"] = (int(res.fwd_n), float(res.fwd_sum), float(res.fwd_age_sum))
    return RunResult3(sc, LOG3_COLUMNS, data, summ)


def _bottom_events3(evs: np.ndarray, h: float, params: Params,
                    legs: tuple[list[Params], np.ndarray] | None) -> list[str]:
    """The bottom-following mode's transitions worded as autopilot.bottom does, each with the
    parameters of the leg it happened on (its SB_ALT_M: CLOSE's threshold)."""
    if legs is None:
        return _loop._bottom_events(evs, h, params)
    alt_pars, alt_k = legs
    out = []
    for row in evs:
        if int(row[1]) == _loop._EV_BOTTOM:
            out += _loop._bottom_events(row[None, :], h, alt_pars[int(alt_k[int(row[0])])])
    return out


def _raise_end(end: int, res: Result, y: np.ndarray) -> None:
    """The PlantError (or RuntimeError) of a run that did not end by its duration."""
    from ..models.plant import PlantError

    if end == _loop.END_ARG:
        raise RuntimeError("the compiled 3-D loop refused its arguments (a defect of loop3.py)")
    if end == _loop.END_DIVERGED:
        raise PlantError(f"the vehicle's state diverged at t = {res.t_end:.3f} s (x, y, z, "
                         f"phi, theta, psi, u, v, w, p, q, r, de, dr = "
                         f"{', '.join(f'{c_:.3g}' for c_ in y.tolist())}): the model is "
                         "numerically unstable (check the vehicle file)")
    if end in (_END_DOMAIN, _END_ZERODIV):
        why = "math domain error" if end == _END_DOMAIN else "float division by zero"
        raise PlantError(f"the vehicle's state diverged at t = {res.t_end:.3f} s ({why}): the "
                         "model is numerically unstable (check the vehicle file)")
