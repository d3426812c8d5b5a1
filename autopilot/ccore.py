"""ctypes binding of the C99 reference core (``firmware_c``).

:func:`make_c_step` returns a callable with the signature and return types of
:func:`autopilot.core.step` (``(cfg, state, meas) -> (CoreState, StepOutput)``) that runs the C
core, so the in-process simulator can fly either (``Scenario(step_fn=make_c_step)``).

The shared libraries ``firmware_c/build/libauvcore_{double,float}.so`` are built on demand with
``make -C firmware_c shared`` (:func:`ensure_built`). The double build reproduces the Python core
to the last bit except for the fuzzy dot products; the float build is the one that runs on the
Cortex-M4F (values are rounded to float32 on the way in).
"""

from __future__ import annotations

import ctypes as ct
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path as FsPath

import numpy as np

from .core import CoreConfig, CoreState, Diagnostics, Measurement, StepOutput
from .guidance import Guidance
from .params import PARAM_TABLE, Params
from .path import SinusoidPath, StraightPath
from .vehicle import Vehicle

__all__ = [
    "FIRMWARE_DIR",
    "AUV_MAX_RULES",
    "ERRORS",
    "CLib",
    "ensure_built",
    "lib_path",
    "load",
    "make_c_step",
]

FIRMWARE_DIR = FsPath(__file__).resolve().parent.parent / "firmware_c"
AUV_MAX_RULES = 256
N_FUZZY_INPUTS = 6
HIST_LEN = 7
N_PARAMS = len(PARAM_TABLE)
MAX_MF = int(PARAM_TABLE["FZ_N_MF"].max)

#: auv_err codes of the C core.
ERRORS = {
    0: "ok",
    1: "unknown parameter",
    2: "not finite",
    3: "not an integer",
    4: "out of range",
    5: "too many rules",
    6: "invalid vehicle",
    7: "invalid path",
    8: "invalid argument",
    9: "invalid fuzzy basis",
}

VEHICLE_FIELDS = (
    "m", "W", "B", "I_yy", "x_G", "z_G", "M_qdot", "M_wdot", "M_ww", "M_qq", "M_uq", "M_uw",
    "M_uudelta", "Z_wdot", "Z_ww", "Z_qq", "Z_uw", "Z_uq", "fin_max_rad", "lambda_s", "u0",
    "a_w", "a_q", "d_amp", "d_omega",
)
GUIDANCE_FIELDS = Guidance._fields


def lib_path(real: str = "double") -> FsPath:
    """Path of the shared library of a build (``real`` is "double" or "float")."""
    if real not in ("double", "float"):
        raise ValueError(f"real must be 'double' or 'float', not {real!r}")
    return FIRMWARE_DIR / "build" / f"libauvcore_{real}.so"


def _sources() -> list[FsPath]:
    return (
        sorted((FIRMWARE_DIR / "src").glob("*.[ch]"))
        + sorted((FIRMWARE_DIR / "include").glob("*.h"))
        + [FIRMWARE_DIR / "Makefile"]
    )


_build_lock = threading.Lock()


def _check_generated_header() -> None:
    """The generated parameter header must match params.toml (else the ABI differs)."""
    import importlib.util

    gen = FIRMWARE_DIR.parent / "tools" / "gen_c_params.py"
    header = FIRMWARE_DIR / "include" / "auv_params_gen.h"
    if not gen.exists():
        return
    spec = importlib.util.spec_from_file_location("_auv_gen_c_params", gen)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    if not header.exists() or header.read_text() != mod.generate():
        raise RuntimeError(
            f"{header} is out of date with autopilot/data/params.toml: "
            "run python tools/gen_c_params.py"
        )


def ensure_built(real: str = "double") -> FsPath:
    """Build the shared library with ``make -C firmware_c shared`` if it is missing or older
    than any source. Returns its path.

    Raises:
        RuntimeError: make is missing or the build fails (its output is in the message).
    """
    so = lib_path(real)
    _check_generated_header()
    with _build_lock:
        newest = max((p.stat().st_mtime for p in _sources() if p.exists()), default=0.0)
        if so.exists() and so.stat().st_mtime >= newest:
            return so
        try:
            r = subprocess.run(
                ["make", "-C", str(FIRMWARE_DIR), "shared"],
                capture_output=True, text=True, timeout=300,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise RuntimeError(f"cannot build the C core (make -C {FIRMWARE_DIR} shared): {exc}") from exc
        if r.returncode != 0 or not so.exists():
            raise RuntimeError(
                f"building the C core failed (make -C {FIRMWARE_DIR} shared, exit "
                f"{r.returncode}):\n{r.stdout}\n{r.stderr}"
            )
    return so


def _structs(real_t):
    """ctypes mirrors of the public structs of auv_core.h for one real type."""

    class Params_(ct.Structure):
        _fields_ = [("v", real_t * N_PARAMS)]

    class Path_(ct.Structure):
        _fields_ = [("derivs", ct.c_void_p), ("prm", real_t * 4), ("user", ct.c_void_p)]

    class Vehicle_(ct.Structure):
        _fields_ = [(n, real_t) for n in VEHICLE_FIELDS]

    class Basis_(ct.Structure):
        _fields_ = [
            ("n_in", ct.c_int), ("n_mf", ct.c_int), ("n_rules", ct.c_int),
            ("input", ct.c_int * N_FUZZY_INPUTS),
            ("centre", (real_t * MAX_MF) * N_FUZZY_INPUTS),
            ("sigma", real_t * N_FUZZY_INPUTS),
            ("lo", real_t * N_FUZZY_INPUTS), ("hi", real_t * N_FUZZY_INPUTS),
        ]

    class Config_(ct.Structure):
        _fields_ = [
            ("params", Params_), ("path", Path_), ("vehicle", Vehicle_), ("basis", Basis_),
            ("h", real_t), ("dc_max", real_t), ("disturbance_scale", real_t),
            ("ctrl", ct.c_int), ("acc_est", ct.c_int),
        ]

    class Meas_(ct.Structure):
        _fields_ = [(n, real_t) for n in Measurement._fields]

    class State_(ct.Structure):
        _fields_ = [
            ("s", real_t), ("E_hat", real_t), ("delta_c", real_t),
            ("hist", real_t * HIST_LEN),
            ("has_hist", ct.c_uint32), ("steps", ct.c_uint32), ("rejected", ct.c_uint32),
            ("nonfinite", ct.c_uint32),
            ("W", (real_t * AUV_MAX_RULES) * 3),
        ]

    class Guid_(ct.Structure):
        _fields_ = [(n, real_t) for n in GUIDANCE_FIELDS]

    class Diag_(ct.Structure):
        _fields_ = [
            ("g", Guid_), ("A", real_t), ("delta_0", real_t), ("delta_1A", real_t),
            ("E_sgn", real_t), ("comp", real_t), ("delta_ca", real_t), ("saturated", ct.c_int),
            ("E_hat", real_t), ("w_norm", real_t * 3),
        ]

    class Output_(ct.Structure):
        _fields_ = [("delta_c", real_t), ("status", ct.c_int), ("diag", Diag_)]

    class PathPoint_(ct.Structure):
        _fields_ = [(n, real_t) for n in ("x_d", "z_d", "v_d", "kappa", "norm_dp")]

    return dict(
        Params=Params_, Path=Path_, Vehicle=Vehicle_, Basis=Basis_, Config=Config_,
        Meas=Meas_, State=State_, Guid=Guid_, Diag=Diag_, Output=Output_, PathPoint=PathPoint_,
    )


class CLib:
    """One loaded build of the C core with typed entry points and struct mirrors."""

    def __init__(self, real: str = "double", path: FsPath | None = None) -> None:
        self.real = real
        self.real_t = ct.c_double if real == "double" else ct.c_float
        self.np_t = np.float64 if real == "double" else np.float32
        self.so = path or ensure_built(real)
        self.lib = ct.CDLL(str(self.so))
        self.S = _structs(self.real_t)
        self._declare()
        self._check_abi()

    def _declare(self) -> None:
        L, S, r = self.lib, self.S, self.real_t
        P = ct.POINTER

        def sig(name, res, *args):
            f = getattr(L, name)
            f.restype = res
            f.argtypes = list(args)

        sig("auv_param_index", ct.c_int, ct.c_char_p)
        sig("auv_param_check", ct.c_int, ct.c_int, r, P(r))
        sig("auv_params_default", None, P(S["Params"]))
        sig("auv_params_set", ct.c_int, P(S["Params"]), ct.c_int, r)
        sig("auv_params_validate", ct.c_int, P(S["Params"]), P(ct.c_int))
        sig("auv_params_n_rules", ct.c_long, P(S["Params"]))
        sig("auv_vehicle_default", None, P(S["Vehicle"]))
        sig("auv_vehicle_check", ct.c_int, P(S["Vehicle"]))
        sig("auv_vehicle_d", r, P(S["Vehicle"]), r)
        for n in ("auv_vehicle_f_w", "auv_vehicle_f_q"):
            sig(n, r, P(S["Vehicle"]), r, r, r, r, r)
        sig("auv_vehicle_g_q", r, P(S["Vehicle"]), r)
        sig("auv_vehicle_disturbance", None, P(S["Vehicle"]), r, r, P(r), P(r))
        sig("auv_path_sinusoid", None, P(S["Path"]), r, r, r, r)
        sig("auv_path_sinusoid_default", None, P(S["Path"]))
        sig("auv_path_straight", None, P(S["Path"]), r, r, r)
        sig("auv_path_frame", None, P(S["Path"]), r, P(S["PathPoint"]))
        sig("auv_wrap_pi", r, r)
        sig("auv_sinc", r, r)
        sig("auv_hypot", r, r, r)
        sig("auv_guidance_eval", None, P(S["Path"]), *([r] * 13), P(S["Guid"]))
        sig("auv_basis_init", ct.c_int, P(S["Basis"]), ct.c_int, ct.c_int, P(r))
        sig("auv_basis_memberships", None, P(S["Basis"]), ct.c_int, r, P(r))
        sig("auv_basis_eval", None, P(S["Basis"]), P(r), P(r))
        sig("auv_config_init", ct.c_int, P(S["Config"]), P(S["Params"]), P(S["Path"]),
            P(S["Vehicle"]), r)
        sig("auv_state_init", None, P(S["Config"]), P(S["State"]), r)
        sig("auv_step", ct.c_int, P(S["Config"]), P(S["State"]), P(S["Meas"]), P(S["Output"]))
        sig("auv_abi_sizes", ct.c_int, P(ct.c_size_t), ct.c_int)

    def _check_abi(self) -> None:
        S = self.S
        sizes = (ct.c_size_t * 6)()
        n = self.lib.auv_abi_sizes(sizes, 6)
        want = [ct.sizeof(S[k]) for k in ("Config", "State", "Meas", "Output", "Params", "Path")]
        if n != 6 or list(sizes) != want:
            raise RuntimeError(
                f"C core ABI mismatch ({self.so}): C sizes {list(sizes)}, ctypes {want}; "
                "rebuild firmware_c or update autopilot/ccore.py"
            )

    # --- conversions -------------------------------------------------------------------
    def params(self, p: Params | dict | None = None, raw: bool = True):
        """A C auv_params from a Params (values written raw, to be validated by C)."""
        cp = self.S["Params"]()
        self.lib.auv_params_default(ct.byref(cp))
        if p is not None:
            values = p.as_dict() if isinstance(p, Params) else dict(p)
            for name, v in values.items():
                idx = self.lib.auv_param_index(name.encode())
                if idx < 0:
                    raise KeyError(name)
                cp.v[idx] = v
        return cp

    def path(self, path) -> object:
        cpath = self.S["Path"]()
        if isinstance(path, SinusoidPath):
            self.lib.auv_path_sinusoid(ct.byref(cpath), path.a, path.z0, path.b, path.omega)
        elif isinstance(path, StraightPath):
            self.lib.auv_path_straight(ct.byref(cpath), path.x0, path.z0, path.gamma)
        else:
            raise NotImplementedError(
                f"the C core supports SinusoidPath and StraightPath, not {type(path).__name__}"
            )
        return cpath

    def vehicle(self, veh: Vehicle) -> object:
        cv = self.S["Vehicle"]()
        for n in VEHICLE_FIELDS:
            setattr(cv, n, getattr(veh, n))
        return cv

    def config(self, cfg: CoreConfig):
        """The C auv_config of a CoreConfig. Raises ValueError when C refuses it."""
        cc = self.S["Config"]()
        cp = self.params(cfg.params)
        cpath = self.path(cfg.path)
        cv = self.vehicle(cfg.vehicle)
        e = self.lib.auv_config_init(ct.byref(cc), ct.byref(cp), ct.byref(cpath), ct.byref(cv),
                                     cfg.disturbance_scale)
        if e != 0:
            raise ValueError(f"C core refused the configuration: {ERRORS.get(e, e)} ({e})")
        if cc.ctrl != cfg.ctrl or cc.basis.n_rules != cfg.basis.n_rules:
            raise ValueError("CoreConfig is inconsistent with its params (ctrl / rules)")
        if self.real == "double" and (cc.h != cfg.h or cc.dc_max != cfg.dc_max):
            raise ValueError("CoreConfig h / dc_max are inconsistent with its params")
        return cc


_libs: dict[str, CLib] = {}


def load(real: str = "double") -> CLib:
    """The (cached) loaded build ``real``; builds it first if needed."""
    lib = _libs.get(real)
    if lib is None:
        lib_path(real)  # validates real
        lib = _libs[real] = CLib(real)
    return lib


def make_c_step(
    cfg: CoreConfig, real: str = "double"
) -> Callable[[CoreConfig, CoreState, Measurement], tuple[CoreState, StepOutput]]:
    """A drop-in replacement of :func:`autopilot.core.step` for ``cfg`` running the C core.

    The returned callable takes ``(cfg, state, meas)`` like the Python one (``cfg`` must be the
    configuration given here) and returns ``(CoreState, StepOutput)`` with every field filled
    from the C state and diagnostics (W as a (3, n_rules) float64 array).

    Raises:
        NotImplementedError: a path type other than SinusoidPath / StraightPath.
        ValueError: the C core refuses the configuration.
        RuntimeError: the C library cannot be built or loaded.
    """
    L = load(real)
    lib = L.lib
    cc = L.config(cfg)
    n = cfg.basis.n_rules
    fuzzy = cfg.ctrl != 0
    cst = L.S["State"]()
    cm = L.S["Meas"]()
    co = L.S["Output"]()
    Wview = np.ctypeslib.as_array(cst.W)  # (3, AUV_MAX_RULES) view on the C state
    hist_arr = cst.hist
    p_cfg, p_st, p_m, p_o = ct.byref(cc), ct.byref(cst), ct.byref(cm), ct.byref(co)
    c_step = lib.auv_step
    mask32 = 0xFFFFFFFF
    is_double = L.real == "double"

    def c_step_fn(cfg_: CoreConfig, st: CoreState, m: Measurement):
        if cfg_ is not cfg and cfg_ != cfg:
            raise ValueError("this C step was made for another CoreConfig")
        W_in = np.asarray(st.W, dtype=np.float64)
        if W_in.shape != (3, n):
            raise ValueError(f"state W has shape {W_in.shape}, expected (3, {n})")
        cst.s = st.s
        cst.E_hat = st.E_hat
        cst.delta_c = st.delta_c
        hist = st.hist
        if hist:
            for i in range(HIST_LEN):
                hist_arr[i] = hist[i]
            cst.has_hist = 1
        else:
            cst.has_hist = 0
        s0, r0, n0 = st.steps & mask32, st.rejected & mask32, st.nonfinite & mask32
        cst.steps, cst.rejected, cst.nonfinite = s0, r0, n0
        Wview[:, :n] = W_in
        cm.t, cm.x, cm.z, cm.theta, cm.u, cm.w, cm.q = m
        if fuzzy:
            # the estimates used at this step, as the C core sees them
            W_used = W_in if is_double else W_in.astype(np.float32).astype(np.float64)
        else:
            W_used = None
        status = c_step(p_cfg, p_st, p_m, p_o)
        if status == 1:
            return st._replace(rejected=st.rejected + ((cst.rejected - r0) & mask32)), StepOutput(
                float(co.delta_c), status, None)
        if status == 2:
            return st._replace(
                nonfinite=st.nonfinite + ((cst.nonfinite - n0) & mask32)
            ), StepOutput(float(co.delta_c), status, None)
        if status != 0:
            raise RuntimeError(f"C core step returned status {status}")
        d = co.diag
        gd = d.g
        g = Guidance(*(getattr(gd, f) for f in GUIDANCE_FIELDS))
        diag = Diagnostics(
            g=g, A=d.A, delta_0=d.delta_0, delta_1A=d.delta_1A, E_sgn=d.E_sgn, comp=d.comp,
            delta_ca=d.delta_ca, saturated=bool(d.saturated), E_hat=d.E_hat, W=W_used,
        )
        new = CoreState(
            s=cst.s, W=np.array(Wview[:, :n], dtype=np.float64), E_hat=cst.E_hat,
            hist=tuple(hist_arr), delta_c=cst.delta_c,
            steps=st.steps + ((cst.steps - s0) & mask32), rejected=st.rejected,
            nonfinite=st.nonfinite,
        )
        return new, StepOutput(float(co.delta_c), 0, diag)

    c_step_fn.real = real  # type: ignore[attr-defined]
    c_step_fn.cconfig = cc  # type: ignore[attr-defined]
    return c_step_fn
