"""ctypes wrapper of the compiled closed loop of the vertical plane (``src/auv_loop.c``).

:func:`run_compiled` flies a :class:`sim_plant.closed_loop.RunSpec` with no Python per step:
the plant (sim_plant/models/plant.py's model (1)-(3), (39) and its RK4), the sensor noise
(sim_plant/models/sensors.py; the normal draws made here with numpy, in bulk, from the same
generator in the same order), the C core's step (firmware_c's ``auv_step`` / ``auv_step_rng``,
compiled into the loop's library, with the configuration :mod:`autopilot.ccore` packs), the
failsafe supervisor (autopilot/supervisor.py, fallback.py and the cycle's navigation
freshness: SENSOR, CORE, PITCH, DEPTH, HEIGHT), bottom following (autopilot/bottom.py's mode,
the range sensors of sim_plant/models/rangers.py through the link's DISTANCE_SENSOR encoding of
autopilot/ranges.py; their draws made here per beam), the truth overlay
(:func:`sim_plant.analysis.with_truth`) and the seabed (``b_true``, ``alt_true``, the collision
check of :func:`sim_plant.models.seabed.contact`) are all stepped in C; the rows are written
into a numpy array this module owns. The result is a :class:`~sim_plant.closed_loop.RunResult`
with the summary of :func:`sim_plant.closed_loop.run`.

What the compiled loop flies is checked up front (:func:`unsupported`): a spec with a feature it
does not have (a CAN servo, encodings, parameter changes, a ground-station link, another path
or step function, a forward sonar of more than :data:`FWD_RAYS` rays) raises
:class:`NotCompiled` rather than flying something else (the studies then fly the job in Python).
The forward-looking sonar (``RangeSensorModel.forward``) is flown: its rays in the beam slots
after the beams (auv_loop.h AUVL_SLOTS), its stream after theirs, its reading the core's
``fwd_r``, ``fwd_age`` (:func:`run_compiled`'s ``check`` counts them). The
equalities with :func:`sim_plant.closed_loop.run` are in docs/compiled.md.

The library is built on first use (:func:`library`) from ``src/auv_loop3.c`` (the one
translation unit: it includes ``src/auv_loop.c``; the 3-D loop of :mod:`.loop3` beside it) with
the C compiler (``$CC``, else ``cc`` / ``gcc``) into ``sim_plant/compiled/build/``, rebuilt when a source or a
header (its own, firmware_c's) is newer, under a lock file (several processes may start at
once). ``$AUV_LOOP_LIB`` names a prebuilt library instead. A missing compiler or a failed build
raises :class:`CompiledUnavailable` with one line.
"""

from __future__ import annotations

import ctypes as ct
import fcntl
import math
import os
import shutil
import subprocess
from pathlib import Path as FsPath
from types import SimpleNamespace

import numpy as np

from autopilot import ccore, core
from autopilot.fallback import surface_basis
from autopilot.path import SinusoidPath, StraightPath
from autopilot.record import LOG_COLUMNS, bottom_summary
from autopilot.seabed import MODE_NAMES, N_BEAMS
from autopilot.supervisor import Action, Trigger
from autopilot.vehicle import Vehicle, load_vehicle

from ..analysis import summarise
from ..closed_loop import RunResult, RunSpec, _params_for
from ..models.plant import Plant, PlantError
from ..models.rangers import ALTIMETER_ID, MARCH_STEP_M, RangeSensorModel, forward_rays
from ..models.seabed import HULL_RADIUS_M, Seabed, Sinusoid, SpectralSum
from ..models.sensors import CHANNELS, TYPICAL_NOISE_STD, TYPICAL_NOISE_TAU_S

__all__ = ["CompiledUnavailable", "NotCompiled", "library", "lib_path", "unsupported",
           "run_compiled", "np_sum", "seabed_depth", "N_COLS", "BUILD_FLAGS"]

HERE = FsPath(__file__).resolve().parent
SRC_DIR = HERE / "src"
BUILD_DIR = HERE / "build"
LIB_NAME = "libauvloop.so"
#: The library's one translation unit: src/auv_loop3.c includes src/auv_loop.c (the 2-D loop),
#: which includes the C core's sources (one library for both loops, sim_plant/compiled/loop3.py)
UNIT = "auv_loop3.c"
#: The environment variable naming a prebuilt library (a file).
LIB_ENV = "AUV_LOOP_LIB"
#: The firmware's headers the loop includes (auv_core.h and its generated headers).
FIRMWARE_INCLUDE = ccore.FIRMWARE_DIR / "include"
#: The C core's sources, compiled into the loop's library (src/auv_loop.c includes them).
FIRMWARE_SRC = ccore.FIRMWARE_DIR / "src"
#: The compiler flags: firmware_c's floating-point flags (no fused multiply-add, the libm
#: sin/cos entry points CPython calls), so that every operation rounds as Python's does.
BUILD_FLAGS = ("-std=c99", "-O3", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
               "-Wdouble-promotion", "-Wshadow", "-ffp-contract=off", "-fno-builtin-sin",
               "-fno-builtin-cos", "-fPIC", "-shared", "-fvisibility=hidden")
#: Columns of a row (autopilot.record.LOG_COLUMNS).
N_COLS = len(LOG_COLUMNS)

END_DURATION, END_COLLISION, END_DIVERGED, END_ARG = 0, 1, 2, -1
_SB_NONE, _SB_KNOTS, _SB_SINUSOID, _SB_SPECTRAL = 0, 1, 2, 3
_NOISE_NONE, _NOISE_WHITE, _NOISE_GM = 0, 1, 2
_DP = ct.POINTER(ct.c_double)
_N_BEAMS = N_BEAMS  # the estimator's beams (ids 0-4); the DVL's altitude is id 5


class CompiledUnavailable(OSError):
    """The compiled loop's library cannot be built or loaded (one line: why, what to do)."""


class NotCompiled(ValueError):
    """The spec uses a feature the compiled loop does not fly (the message names it)."""


#: the supervisor's reals of auvl_spec, in order: Params names, then the cycle's fin_up and
#: the configuration's dc_max
_SUP_REALS = ("fs_sens_tmo_s", "fs_est_max", "fs_pitch_rad", "fs_depth_max_m", "fs_height_m",
              "fs_recover_s", "fs_surf_ptch_rad", "fs_surf_blend_m", "fs_surf_z_m",
              "fs_pitch_kp", "fs_pitch_kd", "fin_dc_max_rad", "fs_surf_trim_rad",
              "fs_trim_tau_s", "fin_lambda_s", "fin_up", "dc_max")
#: the derived ones (Params.derived)
_SUP_DERIVED = frozenset(("fs_pitch_rad", "fs_surf_ptch_rad", "fin_dc_max_rad",
                          "fs_surf_trim_rad"))
#: columns of an event record (AUVL_EV_COLS) and its kinds
_EV_COLS = 6
_EV_FAILSAFE, _EV_RECOVERED, _EV_BASIS, _EV_SURFACED, _EV_BOTTOM = 0, 1, 2, 3, 4
#: bottom following's reals of auvl_spec: (name, Params attribute, derived)
_SB_PARAMS = (("sb_alt_m", False), ("sb_lost_s", False), ("sb_hold_s", False),
              ("sb_close_frac", False), ("sb_close_exit", False), ("sb_steep_tan", True),
              ("sb_steep_exit_tan", True), ("sb_climb_rad", True))
_SB_REALS = tuple(n for n, _ in _SB_PARAMS)
#: columns of a pending range reading (AUVL_PEND_COLS)
_PEND_COLS = 5
#: the forward sonar's rays at most (AUVL_FWD_RAYS), and the beam slots (AUVL_SLOTS): the
#: beams, then the forward sonar's rays
FWD_RAYS = 16
SLOTS = 5 + FWD_RAYS


class Spec(ct.Structure):
    """auvl_spec (src/auv_loop.h), field for field."""

    _fields_ = (
        [(n, ct.c_double) for n in ("m", "inv_w", "inv_q", "mzg", "mxg", "Zuq", "Zuw", "Zww",
                                    "Zqq", "WB", "Muq", "Muw", "Mww", "Mqq", "xGW", "zGW",
                                    "Mud", "aw", "aq", "damp", "dom", "lam", "rate_limit",
                                    "fin_max", "h", "hs")]
        + [("n_sub", ct.c_int32), ("fin_limit", ct.c_int32), ("n_steps", ct.c_int64),
           ("x0", ct.c_double * 7),
           ("has_sensors", ct.c_int32), ("noise_kind", ct.c_int32),
           ("bias", ct.c_double * 6), ("std", ct.c_double * 6), ("gm_a", ct.c_double * 6),
           ("gm_b", ct.c_double * 6), ("noise", _DP), ("n_noise", ct.c_int64),
           ("freeze", ct.c_int32), ("freeze_mask", ct.c_int32), ("freeze_t", ct.c_double),
           ("truth_path", ct.c_int32), ("fuzzy", ct.c_int32), ("n_rules", ct.c_int32),
           ("seabed_kind", ct.c_int32), ("sb_n", ct.c_int32),
           ("sb_x", _DP), ("sb_d", _DP), ("sb_p", _DP),
           ("sb_mean", ct.c_double), ("sb_amp", ct.c_double), ("sb_k", ct.c_double),
           ("clearance", ct.c_double),
           ("supervise", ct.c_int32), ("act", ct.c_int32 * 5)]
        + [(n, ct.c_double) for n in _SUP_REALS]
        + [("events", _DP), ("ev_cap", ct.c_int64)]
        + [(n, ct.c_int32) for n in ("sb_enable", "has_rangers", "n_beams", "rg_altimeter",
                                     "rg_dvl_altitude")]
        + [("beam_id", ct.c_int32 * SLOTS), ("beam_ngrid", ct.c_int32 * SLOTS),
           ("pad2_", ct.c_int32)]
        + [(n, ct.c_double * SLOTS) for n in ("beam_fwd", "beam_cb", "beam_costilt",
                                              "beam_rmin", "beam_rmax", "beam_rate")]
        + [("beam_grid", _DP * SLOTS), ("beam_draws", _DP * SLOTS),
           ("beam_ndraws", ct.c_int64 * SLOTS)]
        + [(n, ct.c_double) for n in ("rg_noise_sd", "rg_dropout_p", "rg_out_rate",
                                      "rg_out_mean", "rg_out_sd", "rg_latency", "rg_eps")]
        + [("rg_lost", _DP), ("rg_nlost", ct.c_int64), ("dvl_lo", ct.c_double),
           ("dvl_hi", ct.c_double), ("pend", _DP), ("pend_cap", ct.c_int64), ("march", _DP),
           ("march_cap", ct.c_int64)]
        + [(n, ct.c_double) for n in _SB_REALS]
        + [(n, ct.c_int32) for n in ("has_fwd", "fwd_slot", "fwd_nrays", "pad3_")]
    )


class Result(ct.Structure):
    """auvl_result (src/auv_loop.h)."""

    _fields_ = [("rows", ct.c_int64), ("end", ct.c_int32), ("pad_", ct.c_int32),
                ("t_end", ct.c_double), ("state", ct.c_double * 7),
                ("rejected", ct.c_uint32), ("nonfinite", ct.c_uint32),
                ("noise_used", ct.c_int64), ("ev_count", ct.c_int64), ("has_sb", ct.c_int32),
                ("sb_accepted", ct.c_uint32), ("sb_rejected", ct.c_uint32 * 5),
                ("fwd_n", ct.c_int64), ("fwd_sum", ct.c_double), ("fwd_age_sum", ct.c_double)]


def _sources() -> list[FsPath]:
    return (sorted(SRC_DIR.glob("*.[ch]")) + sorted(FIRMWARE_SRC.glob("*.[ch]"))
            + sorted(FIRMWARE_INCLUDE.glob("*.h")))


def lib_path() -> FsPath:
    """The library file: ``$AUV_LOOP_LIB``, else ``sim_plant/compiled/build/libauvloop.so``."""
    env = os.environ.get(LIB_ENV)
    return FsPath(env).expanduser() if env else BUILD_DIR / LIB_NAME


def _stale(so: FsPath) -> bool:
    if not so.is_file():
        return True
    t = so.stat().st_mtime
    return any(p.stat().st_mtime > t for p in _sources())


def _compiler() -> str:
    for c in (os.environ.get("CC"), "cc", "gcc"):
        if c and shutil.which(c):
            return c
    raise CompiledUnavailable(
        "the compiled loop needs a C compiler to build sim_plant/compiled (none of $CC, cc, "
        "gcc found): install gcc (./tools/setup --test does) or fly sim_plant.closed_loop.run")


def build(force: bool = False) -> FsPath:
    """Build ``build/libauvloop.so`` if it is missing or older than a source (``force``:
    always), under a lock; returns its path. Raises CompiledUnavailable (no compiler, the
    compiler failed: the first line of its error; a build directory that cannot be written)."""
    so = BUILD_DIR / LIB_NAME
    try:
        BUILD_DIR.mkdir(exist_ok=True)
        with open(BUILD_DIR / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not force and not _stale(so):
                return so
            cc = _compiler()
            tmp = BUILD_DIR / f".{LIB_NAME}.{os.getpid()}"
            cmd = [cc, *BUILD_FLAGS, f"-I{FIRMWARE_INCLUDE}", f"-I{FIRMWARE_SRC}",
                   f"-I{SRC_DIR}", str(SRC_DIR / UNIT), "-o", str(tmp),
                   "-lm"]
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
            if r.returncode != 0:
                tmp.unlink(missing_ok=True)
                first = (r.stderr or r.stdout).strip().splitlines()[:1] or ["(no output)"]
                raise CompiledUnavailable(f"building sim_plant/compiled failed ({cc}, exit "
                                          f"{r.returncode}): {first[0]}")
            os.replace(tmp, so)
    except CompiledUnavailable:
        raise
    except (OSError, subprocess.SubprocessError) as exc:  # a read-only install, a hung compiler
        raise CompiledUnavailable(f"building sim_plant/compiled failed: {exc}") from None
    return so


class _Lib:
    def __init__(self, path: FsPath) -> None:
        try:
            self.lib = ct.CDLL(str(path))
        except OSError as exc:
            raise CompiledUnavailable(f"the compiled loop {path} cannot be loaded ({exc})"
                                      ) from None
        L = self.lib
        L.auvl_abi.restype = ct.c_int64
        L.auvl_abi.argtypes = []
        want = ct.sizeof(Spec) * 65536 + ct.sizeof(Result)
        if L.auvl_abi() != want:
            raise CompiledUnavailable(f"the compiled loop {path} has another ABI than "
                                      "sim_plant/compiled/loop.py: rebuild it")
        vp = ct.c_void_p
        L.auvl_run.restype = ct.c_int32
        L.auvl_run.argtypes = [ct.POINTER(Spec), vp, vp, _DP, ct.POINTER(Result)]
        L.auvl_np_sum.restype = ct.c_double
        L.auvl_np_sum.argtypes = [_DP, ct.c_int]
        L.auvl_seabed_depth.restype = ct.c_double
        L.auvl_seabed_depth.argtypes = [ct.POINTER(Spec), ct.c_double]
        core_lib = ccore.load("double")
        self.core = core_lib
        L.auvl_core_abi.restype = ct.c_int64
        L.auvl_core_abi.argtypes = []
        S = core_lib.S
        if L.auvl_core_abi() != ct.sizeof(S["Config"]) * 1048576 + ct.sizeof(S["State"]):
            raise CompiledUnavailable(f"the compiled loop {path} holds another C core than "
                                      f"{core_lib.so} (auv_config / auv_state sizes): rebuild")


_loaded: list[_Lib] = []


def library() -> _Lib:
    """The loaded library (built first when needed, see the module doc) and the C core's.

    Raises:
        CompiledUnavailable: no compiler, a failed build, a library that does not load or is
            of another ABI.
        autopilot.ccore.CCoreUnavailable: the C core's library is not built or is stale.
    """
    if not _loaded:
        so = lib_path() if os.environ.get(LIB_ENV) else build()
        _loaded.append(_Lib(so))
    return _loaded[0]


def np_sum(x: np.ndarray) -> float:
    """numpy's ``add.reduce`` of a 1-D float array, as the C loop computes it (for tests)."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return library().lib.auvl_np_sum(a.ctypes.data_as(_DP), len(a))


def unsupported(sc: RunSpec) -> list[str]:
    """What of ``sc`` the compiled loop does not fly (empty: it flies all of it)."""
    bad = []
    if sc.step_fn is not None and getattr(sc.step_fn, "__name__", "") != "make_c_step":
        bad.append("step_fn (the compiled loop always flies the C core's double build)")
    for name, what in (("encode", "a measurement encoding"), ("encode_cmd", "a command encoding"),
                       ("servo", "a CAN servo chain"), ("gcs_until_s", "a ground-station link")):
        if getattr(sc, name) is not None:
            bad.append(f"{name} ({what})")
    if sc.servo_faults:
        bad.append("servo_faults")
    if sc.param_changes:
        bad.append("param_changes")
    if not isinstance(sc.path, (SinusoidPath, StraightPath)):
        bad.append(f"path {type(sc.path).__name__} (SinusoidPath, StraightPath only)")
    if sc.seabed is not None and not isinstance(sc.seabed, Seabed):
        bad.append("seabed (a sim_plant.models.seabed.Seabed only)")
    elif sc.seabed is not None and sc.seabed.func is not None and not isinstance(
            sc.seabed.func, (Sinusoid, SpectralSum)):
        bad.append(f"seabed function {type(sc.seabed.func).__name__}")
    rg = sc.rangers
    if rg is not None and not isinstance(rg, RangeSensorModel):
        bad.append("rangers (a sim_plant.models.rangers.RangeSensorModel only)")
    elif rg is not None:
        ids = sorted(b.ident for b in rg.beams)
        if not set(ids) <= set(range(_N_BEAMS)) or len(ids) != len(set(ids)):
            bad.append(f"range beams {ids} (ids 0-{_N_BEAMS - 1}, each once)")
        if rg.forward and rg.forward_sonar.rays > FWD_RAYS:
            bad.append(f"a forward sonar of {rg.forward_sonar.rays} rays (at most {FWD_RAYS})")
    if sc.sensors is not None and sc.sensors.kind not in ("gauss-markov", "white"):
        bad.append(f"sensor model {sc.sensors.kind}")
    return bad


def _plant_constants(spec: Spec, veh: Vehicle, scale: float, rate_limit: float) -> None:
    """sim_plant.models.plant._make_rhs's constants, with its operations."""
    m = veh.m
    spec.m = m
    spec.inv_w = 1.0 / (m - veh.Z_wdot)
    spec.inv_q = 1.0 / (veh.I_yy - veh.M_qdot)
    spec.mzg = m * veh.z_G
    spec.mxg = m * veh.x_G
    spec.Zuq, spec.Zuw, spec.Zww, spec.Zqq = veh.Z_uq, veh.Z_uw, veh.Z_ww, veh.Z_qq
    spec.WB = veh.W - veh.B
    spec.Muq, spec.Muw, spec.Mww, spec.Mqq = veh.M_uq, veh.M_uw, veh.M_ww, veh.M_qq
    spec.xGW, spec.zGW = veh.x_G * veh.W, veh.z_G * veh.W
    spec.Mud = veh.M_uudelta
    spec.aw, spec.aq = veh.a_w * scale, veh.a_q * scale
    spec.damp, spec.dom = veh.d_amp, veh.d_omega
    spec.lam = veh.lambda_s
    spec.rate_limit = rate_limit


def _arr(a: np.ndarray):
    return a.ctypes.data_as(_DP)


def run_compiled(sc: RunSpec, check: dict | None = None) -> RunResult:
    """Fly ``sc`` in the compiled loop: the same rows (autopilot.record.LOG_COLUMNS) and summary
    as :func:`sim_plant.closed_loop.run` with the C core (``step_fn=make_c_step``). ``check``
    (a dict) gets ``forward``: (count, sum of fwd_r [m], sum of fwd_age [s]) of the forward
    sonar's readings handed to the core, in step order (the Python loop's collector gives the
    same; the rows do not show them while the estimator ignores them).

    Raises:
        NotCompiled: ``sc`` uses a feature the compiled loop does not fly (:func:`unsupported`).
        ValueError: a bad duration, ParamError, VehicleError, PlantError (a bad initial state,
            or the integration diverged), as sim_plant.closed_loop.run.
        CompiledUnavailable, autopilot.ccore.CCoreUnavailable: a library is missing.
    """
    bad = unsupported(sc)
    params = _params_for(sc)
    if bad:
        raise NotCompiled("the compiled loop does not fly: " + "; ".join(bad))
    vehicle = sc.vehicle or load_vehicle()
    if not (math.isfinite(sc.duration_s) and 0 < sc.duration_s <= 86400.0):
        raise ValueError(f"duration {sc.duration_s} s is not in (0, 86400]")
    cfg = core.make_config(params, sc.path, sc.model or vehicle, disturbance_scale=sc.disturbance)
    plant = Plant(vehicle, disturbance_scale=sc.disturbance, fin_limit=sc.fin_limit,
                  fin_rate_limit=sc.fin_rate_limit)
    ps = plant.initial(*sc.initial)
    lib = library()
    L = lib.core
    cc = L.config(cfg)
    cst = L.S["State"]()
    h = cfg.h
    n = int(round(sc.duration_s / h))
    spec = Spec()
    _plant_constants(spec, vehicle, sc.disturbance, sc.fin_rate_limit)
    spec.fin_max = vehicle.fin_max_rad
    spec.fin_limit = 1 if sc.fin_limit else 0
    spec.h = h
    nsub = max(1, math.ceil(h / plant.max_substep - 1e-9))
    spec.n_sub = nsub
    spec.hs = h / nsub
    spec.n_steps = n
    spec.x0[:] = tuple(ps)
    keep: list[np.ndarray] = []
    sens = sc.sensors
    if sens is not None:
        spec.has_sensors = 1
        std = np.array(TYPICAL_NOISE_STD) * sens.noise_scale
        spec.bias[:] = tuple(map(float, sens.bias))
        spec.std[:] = std.tolist()
        gm = sens.kind == "gauss-markov" and sens.noise_scale > 0
        if gm or sens.noise_scale > 0:
            spec.noise_kind = _NOISE_GM if gm else _NOISE_WHITE
            if gm:
                a = np.exp(-h / np.array(TYPICAL_NOISE_TAU_S))
                spec.gm_a[:] = a.tolist()
                spec.gm_b[:] = (np.sqrt(1.0 - a * a) * std).tolist()
            rng = np.random.Generator(np.random.PCG64(sens.seed))
            draws = rng.standard_normal((n, 6))
            keep.append(draws)
            spec.noise = _arr(draws)
            spec.n_noise = n
        if sens.freeze_after_s is not None:
            spec.freeze_t = sens.freeze_after_s
            if sens.freeze_channels is None:
                spec.freeze = 1
            else:
                spec.freeze = 2
                spec.freeze_mask = sum(1 << CHANNELS.index(c) for c in sens.freeze_channels)
    spec.truth_path = 1
    spec.fuzzy = 1 if cfg.ctrl != 0 else 0
    spec.n_rules = cfg.basis.n_rules
    sb = sc.seabed
    if sb is not None:
        spec.clearance = HULL_RADIUS_M
        _seabed_into(spec, sb, keep)
    _supervisor_into(spec, params, cfg)  # also the pitch loop of bottom following's CLOSE
    spec.supervise = 1 if sc.supervise else 0
    if params.sb_enable:
        spec.truth_path = 0  # the online path: the errors from the row's own path point
        _bottom_into(spec, params, sc, sb, h, n, keep)
    data = np.empty((n, N_COLS))
    cap = 256
    while True:
        ev = np.zeros((cap, _EV_COLS))
        spec.events, spec.ev_cap = _arr(ev), cap
        L.lib.auv_state_init(ct.byref(cc), ct.byref(cst), 0.0)
        res = Result()
        end = lib.lib.auvl_run(ct.byref(spec), ct.addressof(cc), ct.addressof(cst),
                               _arr(data), ct.byref(res))
        if res.ev_count <= cap:
            break
        cap = int(res.ev_count)  # more events than the buffer held: fly again with room
    if end == END_ARG:
        raise RuntimeError("the compiled loop refused its arguments (a defect of loop.py)")
    if end == END_DIVERGED:
        y = tuple(res.state)
        raise PlantError(f"the vehicle's state diverged at t = {res.t_end:.3f} s (x, z, "
                         f"theta, u, w, q, delta = {', '.join(f'{c:.3g}' for c in y)}): "
                         "the model is numerically unstable (check the vehicle file)")
    data = data[:res.rows]
    collision_t = res.t_end if end == END_COLLISION else None
    summ = summarise(data, h, int(res.rejected), int(res.nonfinite),
                     fin_limit_deg=params.fin_dc_max_deg)
    if sc.supervise:
        fs_events, bases = _events(ev[:res.ev_count], h)
        summ["failsafe_events"] = fs_events
        summ["failsafe_surface_basis"] = "; ".join(bases) if bases else None
    if sb is not None or params.sb_enable:
        events = _bottom_events(ev[:res.ev_count], h, params)
        if collision_t is not None:
            x, z = res.state[0], res.state[1]
            events.append(f"COLLISION at t={collision_t:.3f}s: x = {x:.2f} m, z = {z:.2f} m, "
                          f"seabed {sb.depth(x):.2f} m")
        sb_state = SimpleNamespace(accepted=int(res.sb_accepted),
                                   rejected=tuple(res.sb_rejected)) if res.has_sb else ()
        summ.update(bottom_summary(data, h, params, sb_state, events, collision_t))
    if check is not None:
        check["forward"] = (int(res.fwd_n), float(res.fwd_sum), float(res.fwd_age_sum))
    return RunResult(sc, LOG_COLUMNS, data, summ)


def _supervisor_into(spec: Spec, params, cfg: core.CoreConfig) -> None:
    """The supervisor's fields of ``spec`` (autopilot.supervisor's parameters, the cycle's
    fin_up, the configuration's dc_max)."""
    spec.act[:] = (int(params.fs_act_sens), int(params.fs_act_core), int(params.fs_act_env),
                   int(params.fs_act_env), int(params.fs_act_env))
    for name in _SUP_REALS:
        if name in _SUP_DERIVED:
            v = getattr(params.derived, name)
        elif name == "fin_up":  # autopilot.cycle.CycleConfig.fin_up
            v = 1.0 if cfg.vehicle.M_uudelta > 0 else -1.0
        elif name == "dc_max":
            v = cfg.dc_max
        else:
            v = getattr(params, name)
        setattr(spec, name, float(v))


#: the mission's own triggers (3-D) and the word their event says (autopilot.supervisor)
_MISSION_WORDS = {int(Trigger.MISSION_END): "MISSION END",
                  int(Trigger.MISSION_HOLD): "MISSION HOLD"}
#: the surface bases of the event records (auv_loop.h), as autopilot.fallback words them
_BASES = {code: surface_basis(*flags) for code, flags in (
    (1, (True, True, True)), (2, (False, True, True)), (3, (False, True, False)),
    (4, (False, False, True)), (5, (False, False, False)))}


def _events(ev: np.ndarray, h: float) -> tuple[list[str], list[str]]:
    """The supervisor's event texts (autopilot.supervisor.supervise's words) of the records,
    and the surface bases flown, each once in order (closed_loop.run's summary)."""
    out: list[str] = []
    bases: list[str] = []
    k_prev = None
    for k_, kind, code, act, z, basis in ev.tolist():
        if kind == _EV_BOTTOM:
            continue
        k = int(k_)
        t = k * h
        if kind == _EV_FAILSAFE:
            word = _MISSION_WORDS.get(int(code))
            if word is not None:  # the 3-D loop's mission triggers: no fault (supervisor)
                out.append(f"{word} at t={t:.3f}s: action {Action(int(act)).name}")
            else:
                out.append(f"FAILSAFE {Trigger(int(code)).name} at t={t:.3f}s: action "
                           f"{Action(int(act)).name}")
        elif kind == _EV_RECOVERED:
            out.append(f"RECOVERED {Trigger(int(code)).name} at t={t:.3f}s")
        elif kind == _EV_BASIS:
            out.append(f"SURFACE BASIS at t={t:.3f}s: {_BASES[int(code)]}")
        else:
            out.append(f"SURFACED at t={t:.3f}s: z = {z:.2f} m")
        if k != k_prev:  # once per step with events: the basis after it
            b = _BASES.get(int(basis), "")
            if b and b not in bases:
                bases.append(b)
            k_prev = k
    return out, bases


def _bottom_into(spec: Spec, params, sc: RunSpec, sb: Seabed | None, h: float, n: int,
                 keep: list) -> None:
    """Bottom following's fields of ``spec``: autopilot.bottom's parameters and the range
    sensors of ``sc.rangers`` over ``sb`` (their N(0, 1) and uniform draws made here, per beam
    and per measurement in the order RangeStream._measure draws them). Raises ValueError as
    RangeSensorModel.stream (a rate above the control rate)."""
    spec.sb_enable = 1
    for name, derived in _SB_PARAMS:
        setattr(spec, name, float(getattr(params.derived if derived else params, name)))
    m = sc.rangers
    if m is None or sb is None:
        return
    m.stream(sb, h)  # its checks (h, the rates)
    spec.has_rangers = 1
    spec.n_beams = len(m.beams)
    # the stream's entries: the beams, then the forward sonar (RangeStream: its generator the
    # SeedSequence's child len(beams)); its rays in the slots from fwd_slot on
    entries = list(m.all_beams())
    rays: tuple = ()
    if m.forward:
        rays = forward_rays(m.forward_sonar)
        spec.has_fwd, spec.fwd_slot, spec.fwd_nrays = 1, len(m.beams), len(rays)
    spec.rg_altimeter = 1 if m.altimeter else 0
    spec.rg_dvl_altitude = 1 if m.dvl_altitude else 0
    children = np.random.SeedSequence(int(m.seed)).spawn(len(entries))
    n_grid_max = 0
    for i, ray in enumerate(rays):  # the forward sonar's rays (slot fwd_slot: ray 0 too)
        j = len(m.beams) + i
        sbt, cbt = math.sin(ray.tilt_rad), math.cos(ray.tilt_rad)
        spec.beam_id[j] = ray.ident
        spec.beam_fwd[j] = sbt * math.cos(ray.azimuth_rad)
        spec.beam_cb[j] = cbt
        spec.beam_costilt[j] = cbt
        spec.beam_rmin[j], spec.beam_rmax[j] = ray.r_min_m, ray.r_max_m
        grid = np.linspace(0.0, ray.r_max_m, max(1, math.ceil(ray.r_max_m / MARCH_STEP_M)) + 1)
        n_grid_max = max(n_grid_max, len(grid))
        spec.beam_grid[j], spec.beam_ngrid[j] = _arr(grid), len(grid)
        keep.append(grid)
    for i, beam in enumerate(entries):
        sbt, cbt = math.sin(beam.tilt_rad), math.cos(beam.tilt_rad)
        spec.beam_id[i] = beam.ident
        spec.beam_fwd[i] = sbt * math.cos(beam.azimuth_rad)  # rangers.beam_direction
        spec.beam_cb[i] = cbt
        spec.beam_costilt[i] = math.cos(beam.tilt_rad)
        spec.beam_rmin[i], spec.beam_rmax[i] = beam.r_min_m, beam.r_max_m
        rate = m.rate_hz(beam)
        spec.beam_rate[i] = rate
        grid = np.linspace(0.0, beam.r_max_m, max(1, math.ceil(beam.r_max_m / MARCH_STEP_M)) + 1)
        n_grid_max = max(n_grid_max, len(grid))
        spec.beam_grid[i], spec.beam_ngrid[i] = _arr(grid), len(grid)
        gen = np.random.Generator(np.random.PCG64(children[i]))
        count = int(math.floor(n * h * rate)) + 2
        # standard_normal(2) then random(2) per measurement; scalar calls draw the same
        # numbers in the same order, faster
        sn, un = gen.standard_normal, gen.random
        seq: list[float] = []
        ap = seq.append
        for _ in range(count):
            ap(sn())
            ap(sn())
            ap(un())
            ap(un())
        draws = np.array(seq).reshape(count, 4)
        spec.beam_draws[i], spec.beam_ndraws[i] = _arr(draws), count
        keep += [grid, draws]
    spec.rg_noise_sd, spec.rg_dropout_p = m.noise_sd_m, m.dropout_p
    spec.rg_out_rate, spec.rg_out_mean, spec.rg_out_sd = (m.outlier_rate_hz, m.outlier_mean_m,
                                                          m.outlier_sd_m)
    spec.rg_latency, spec.rg_eps = m.latency_s, 1e-6 * h
    lost = np.array(m.lost, dtype=float).reshape(-1, 2)
    spec.rg_lost, spec.rg_nlost = _arr(lost), len(lost)
    dvl = [b for b in m.beams if b.ident != ALTIMETER_ID]
    if dvl:
        spec.dvl_lo = min(b.r_min_m * math.cos(b.tilt_rad) for b in dvl)
        spec.dvl_hi = max(b.r_max_m * math.cos(b.tilt_rad) for b in dvl)
    cap = (int(m.latency_s / h) + 4) * (len(entries) + 1)
    pend = np.zeros((cap, _PEND_COLS))
    march = np.zeros(n_grid_max + len(sb.xs) + 8)
    spec.pend, spec.pend_cap, spec.march, spec.march_cap = _arr(pend), cap, _arr(march), \
        len(march)
    keep += [lost, pend, march]


def _bottom_events(ev: np.ndarray, h: float, params) -> list[str]:
    """The bottom-following mode's transitions (autopilot.bottom.bottom_mode's words)."""
    out = []
    alt_set = params.sb_alt_m
    for k_, kind, code, why, v1, v2 in ev.tolist():
        if kind != _EV_BOTTOM:
            continue
        old, new = divmod(int(code), 16)
        t = int(k_) * h
        w = int(why)
        if w == 1:
            ahead = not (math.isfinite(v2) and v1 >= v2)
            txt = (f"altitude {v1:.2f} m < {params.sb_close_frac * alt_set:.2f} m"
                   + (" ahead" if ahead else ""))
        elif w == 2:
            txt = f"no valid return for {v1:.1f} s"
        elif w == 3:
            txt = f"terrain rises {math.degrees(math.atan(v1)):.1f} deg ahead"
        elif w == 4:
            txt = "return found"
        elif w == 5:
            txt = f"altitude {v1:.2f} m"
        elif w == 6:
            txt = "rise over" + (f", altitude {v2:.2f} m" if math.isfinite(v2) else "")
        else:
            txt = ""
        out.append(f"BOTTOM {MODE_NAMES[old]} -> {MODE_NAMES[new]} at t={t:.3f}s: {txt}")
    return out


def _seabed_into(spec: Spec, sb: Seabed, keep: list) -> None:
    """The seabed fields of ``spec`` for ``sb`` (its arrays appended to ``keep``, which must
    outlive the call that reads them)."""
    f = sb.func
    if f is None:
        xs, ds = np.array(sb.xs, dtype=float), np.array(sb.depths, dtype=float)
        keep += [xs, ds]
        spec.seabed_kind, spec.sb_n, spec.sb_x, spec.sb_d = _SB_KNOTS, len(xs), _arr(xs), _arr(ds)
    elif isinstance(f, Sinusoid):
        spec.seabed_kind = _SB_SINUSOID
        spec.sb_mean, spec.sb_amp, spec.sb_k = f.mean, f.amp, f.k
    else:
        ks, am, ph = (np.array(v, dtype=float) for v in (f.ks, f.amps, f.phases))
        keep += [ks, am, ph]
        spec.seabed_kind, spec.sb_n = _SB_SPECTRAL, len(ks)
        spec.sb_x, spec.sb_d, spec.sb_p, spec.sb_mean = _arr(ks), _arr(am), _arr(ph), f.mean


def seabed_depth(sb: Seabed, x: float) -> float:
    """b(x) [m] of ``sb`` as the compiled loop samples it (for tests)."""
    spec = Spec()
    keep: list[np.ndarray] = []
    _seabed_into(spec, sb, keep)
    return library().lib.auvl_seabed_depth(ct.byref(spec), x)
