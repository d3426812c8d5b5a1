"""ctypes binding of the C99 reference core (``firmware_c``).

:func:`make_c_step` returns a callable with the signature and return types of
:func:`autopilot.core.step` (``(cfg, state, meas, dt=None) -> (CoreState, StepOutput)``) that
runs the C core, so the in-process simulator can fly either (``Scenario(step_fn=make_c_step)``).

What both sides share comes from ``autopilot/data/shared.toml`` (:data:`autopilot.params.SHARED`):
the fixed sizes mirrored here, the vehicle field order, the error codes (:data:`ERRORS`; a C
function returns ``-code``). Every ctypes mirror is checked field by field against the C
library's ``offsetof`` table (``auv_abi_layout``) when a build is loaded (:func:`abi_mismatches`),
and the library's compiled-in parameter table (``auv_param_def_get``: names, defaults, bounds,
types) against :data:`autopilot.params.PARAM_TABLE` (:func:`param_table_mismatches`).

This module only finds and loads a built library: it never builds one and reads nothing outside
the package but the library (and, for the repository's build output, the modification times of
the C sources). The shared libraries ``libauvcore_{double,float}.so`` are built by
``make -C firmware_c shared`` (``./tools/setup`` runs it; the test suite runs it once per
session). Where they are looked for (:func:`lib_path`):

* ``$AUV_CORE_LIB`` (the double build) and ``$AUV_CORE_LIB_FLOAT`` (the float build): the path
  of the library file, or of a directory holding ``libauvcore_<real>.so``;
* else ``firmware_c/build/libauvcore_<real>.so`` next to the package (an editable install, a
  checkout, CI). That one must also be newer than every C source and header of ``firmware_c``
  (``src/*.[ch]``, ``include/*.h``).

A library that is missing, stale, not loadable, or built from another ABI or parameter table
raises :class:`CCoreUnavailable` (an ``OSError``: the command-line tools report it as one line,
exit 2). The double build reproduces the Python core to the last bit except for the fuzzy dot
products; the float build is the one that runs on the Cortex-M4F (values are rounded to float32
on the way in).
"""

from __future__ import annotations

import ctypes as ct
import os
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Protocol

import numpy as np

from .core import CoreConfig, CoreState, Diagnostics, Measurement, StepOutput
from .core3d import Core3Config, Core3State, Measurement3, Step3Output
from .guidance import Guidance
from .params import PARAM_TABLE, SHARED, ParamDef, Params
from .path import SinusoidPath, StraightPath
from .path3d import MAX_SEGMENTS, DepthProfile, HorizontalPath
from .seabed import LocalPath, RangeInput, SeabedState, SeabedTerms
from .vehicle import Vehicle

_tnew = tuple.__new__  # a NamedTuple without its Python-level __new__ (same fields, in order)
#: the fields of autopilot.seabed.SeabedState / SeabedTerms the C structs mirror (in this order)
_SB_FIELDS = ("cell_i", "cell_b", "cell_n", "z0", "z1", "z_hold", "mode", "t_valid", "accepted",
              "rejected", "pend_b", "pend_n", "z2", "zt", "zt_s", "fwd_x", "fwd_b", "fwd_px",
              "fwd_pb", "fwd_pn", "fwd_nr")
_SB_TERMS = ("b_under", "alt_hat", "alt_min", "b_ahead", "rise", "z_t", "z2", "z2_cmd",
             "t_valid", "accepted", "rejected", "z_env")

__all__ = [
    "FIRMWARE_DIR",
    "LIB_ENV",
    "BUILD_HINT",
    "AUV_MAX_RULES",
    "ERRORS",
    "ERROR_CODES",
    "C_STRUCT_NAMES",
    "CCoreUnavailable",
    "CLib",
    "StepFn",
    "abi_mismatches",
    "lib_path",
    "load",
    "make_c_step",
    "make_c_step3",
    "param_table_mismatches",
]

FIRMWARE_DIR = FsPath(__file__).resolve().parent.parent / "firmware_c"
#: The environment variable naming each build's library (a file, or a directory holding
#: libauvcore_<real>.so); unset: FIRMWARE_DIR/build.
LIB_ENV: dict[str, str] = {"double": "AUV_CORE_LIB", "float": "AUV_CORE_LIB_FLOAT"}
#: What to do about a missing or stale library (in every CCoreUnavailable message).
BUILD_HINT = "run `make -C firmware_c shared` (./tools/setup does)"
#: Sizes of the host build (shared.toml [limit]; the C side gets them from auv_shared_gen.h).
AUV_MAX_RULES: int = SHARED.limits["MAX_RULES"]
N_FUZZY_INPUTS: int = SHARED.limits["N_FUZZY_INPUTS"]
HIST_LEN: int = SHARED.limits["HIST_LEN"]
N_W: int = SHARED.limits["N_W"]
#: Input filters of CoreState.flt (z, theta, w, q, x): AUV_N_FLT of auv_core.h.
N_FLT = 5
N_PARAMS = len(PARAM_TABLE)
MAX_MF = int(PARAM_TABLE["FZ_N_MF"].max)
#: Seabed estimator sizes (shared.toml [limit]: AUV_SB_N_BEAMS, AUV_SB_N_CELLS, AUV_SB_N_REJECT).
SB_N_BEAMS: int = SHARED.limits["SB_N_BEAMS"]
SB_N_CELLS: int = SHARED.limits["SB_N_CELLS"]
SB_N_REJECT: int = SHARED.limits["SB_N_REJECT"]

#: Error code -> message (shared.toml [error]); a failing C function returns -code, >= 0 is
#: success (0 for the configuration functions, the step status for auv_step).
ERRORS: dict[int, str] = {0: "ok"} | {e.code: e.message for e in SHARED.errors.values()}
#: Error name (AUV_E_<name>) -> code.
ERROR_CODES: dict[str, int] = {e.name: e.code for e in SHARED.errors.values()}

#: Fields of auv_vehicle, in struct order (shared.toml [vehicle]).
VEHICLE_FIELDS: tuple[str, ...] = tuple(f.name for f in SHARED.vehicle_fields)
GUIDANCE_FIELDS = Guidance._fields

#: The C name of every struct mirrored here (keys of CLib.S).
C_STRUCT_NAMES = {
    "Params": "auv_params", "Path": "auv_path", "Vehicle": "auv_vehicle", "Basis": "auv_basis",
    "Config": "auv_config", "Meas": "auv_measurement", "State": "auv_state",
    "Guid": "auv_guidance", "Diag": "auv_diag", "Output": "auv_output",
    "PathPoint": "auv_path_point", "Ranges": "auv_ranges", "SbState": "auv_sb_state",
    "SbTerms": "auv_sb_terms", "ServoCmd": "servo_cmd_t", "ServoStatus": "servo_status_t",
    "ServoHeartbeat": "servo_heartbeat_t", "ServoCounter": "servo_counter_t",
    "Segment": "auv_segment", "HPath": "auv_hpath", "Meas3": "auv_meas3",
    "State3": "auv_state3", "Output3": "auv_output3",
}
#: the reals of autopilot.path3d.Segment the C auv_segment holds (then kind, label: int32)
_SEG_REALS = ("s0", "length", "x0", "y0", "chi0", "cx", "cy", "radius", "turn")


class CCoreUnavailable(OSError):
    """The C core's shared library cannot be used: not built, older than its sources, not a
    loadable library, or built from another ABI or parameter table than this package's. The
    message is one line and says what to do (:data:`BUILD_HINT`)."""


class AbiEntry(ct.Structure):
    """auv_abi_entry: one member (or, with field "", the struct itself) of a public struct."""

    _fields_ = [("type", ct.c_char_p), ("field", ct.c_char_p), ("offset", ct.c_size_t),
                ("size", ct.c_size_t)]


class StepFn(Protocol):
    """The signature of :func:`autopilot.core.step` (dt: the period of this step [s], None for
    the configuration's h)."""

    def __call__(self, cfg: CoreConfig, st: CoreState, m: Measurement,
                 dt: float | None = None, rng: RangeInput | None = None
                 ) -> tuple[CoreState, StepOutput]: ...


def _check_real(real: str) -> None:
    if real not in ("double", "float"):
        raise ValueError(f"real must be 'double' or 'float', not {real!r}")


def lib_path(real: str = "double") -> FsPath:
    """Path of the shared library of a build (``real`` is "double" or "float"): from
    ``$AUV_CORE_LIB`` / ``$AUV_CORE_LIB_FLOAT`` (:data:`LIB_ENV`; a file, or a directory
    holding ``libauvcore_<real>.so``), else the repository's ``firmware_c/build``. Whether it
    exists is not checked here."""
    _check_real(real)
    name = f"libauvcore_{real}.so"
    env = os.environ.get(LIB_ENV[real])
    if env:
        p = FsPath(env).expanduser()
        return p / name if p.is_dir() else p
    return FIRMWARE_DIR / "build" / name


def _sources() -> list[FsPath]:
    """The C sources and headers of the repository's build: the prerequisites of the .so
    rules of firmware_c/Makefile (not the Makefile itself, which make does not track: a
    library older than it would stay "stale" after ``make shared``)."""
    return (
        sorted((FIRMWARE_DIR / "src").glob("*.[ch]"))
        + sorted((FIRMWARE_DIR / "include").glob("*.h"))
    )


def _find(real: str) -> FsPath:
    """The library file of build ``real``; CCoreUnavailable when it is missing or (the
    repository's build output) older than a source."""
    so = lib_path(real)
    var = LIB_ENV[real]
    explicit = bool(os.environ.get(var))
    if not so.is_file():
        where = f"${var} = {os.environ[var]}: {so} not found" if explicit else f"{so} not found"
        raise CCoreUnavailable(f"the C core is not built ({where}): {BUILD_HINT}")
    if not explicit:  # the repository's build: stale when a source is newer
        t = so.stat().st_mtime
        newer = [p for p in _sources() if p.exists() and p.stat().st_mtime > t]
        if newer:
            raise CCoreUnavailable(
                f"the C core is stale ({so} is older than {newer[0].relative_to(FIRMWARE_DIR)}"
                f"{f' and {len(newer) - 1} more' if len(newer) > 1 else ''}): {BUILD_HINT}")
    return so


def _structs(real_t):
    """ctypes mirrors of the public structs of auv_core.h for one real type."""

    class Params_(ct.Structure):
        _fields_ = [("v", real_t * N_PARAMS)]

    class Path_(ct.Structure):
        _fields_ = [("derivs", ct.c_void_p), ("prm", real_t * 4), ("user", ct.c_void_p)]

    class Vehicle_(ct.Structure):
        _fields_ = [(n, real_t) for n in VEHICLE_FIELDS]  # shared.toml [vehicle] order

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
            ("sb_dir", (real_t * 2) * SB_N_BEAMS), ("sb_slope", real_t), ("sb_desc", real_t),
            ("sb_fwd_dir", real_t * 2), ("w0_prior", real_t), ("cap_bnd_rad", real_t),
        ]

    class Meas_(ct.Structure):
        _fields_ = [(n, real_t) for n in Measurement._fields]

    class Ranges_(ct.Structure):
        _fields_ = [("mode", ct.c_int32), ("r", real_t * SB_N_BEAMS),
                    ("age", real_t * SB_N_BEAMS), ("fwd_r", real_t), ("fwd_age", real_t)]

    class SbState_(ct.Structure):
        _fields_ = [
            ("cell_i", real_t * SB_N_CELLS), ("cell_b", real_t * SB_N_CELLS),
            ("cell_n", real_t * SB_N_CELLS), ("z0", real_t), ("z1", real_t),
            ("z_hold", real_t), ("t_valid", real_t), ("z2", real_t),
            ("zt", real_t), ("zt_s", real_t), ("pend_b", real_t * SB_N_BEAMS),
            ("fwd_x", real_t), ("fwd_b", real_t), ("fwd_px", real_t), ("fwd_pb", real_t),
            ("mode", ct.c_int32), ("accepted", ct.c_uint32),
            ("rejected", ct.c_uint32 * SB_N_REJECT), ("pend_n", ct.c_uint32 * SB_N_BEAMS),
            ("fwd_pn", ct.c_uint32), ("fwd_nr", ct.c_uint32),
        ]

    class SbTerms_(ct.Structure):
        _fields_ = [(n, real_t) for n in _SB_TERMS[:9]] + [
            ("accepted", ct.c_uint32), ("rejected", ct.c_uint32 * SB_N_REJECT),
            ("z_env", real_t)]

    class State_(ct.Structure):
        _fields_ = [
            ("s", real_t), ("E_hat", real_t), ("delta_c", real_t), ("cap", real_t),
            ("hist", real_t * HIST_LEN), ("flt", real_t * N_FLT),
            ("has_hist", ct.c_uint32), ("steps", ct.c_uint32), ("rejected", ct.c_uint32),
            ("nonfinite", ct.c_uint32), ("has_sb", ct.c_uint32), ("sb", SbState_),
            ("W", (real_t * AUV_MAX_RULES) * N_W),
        ]

    class Guid_(ct.Structure):
        _fields_ = [(n, real_t) for n in GUIDANCE_FIELDS]

    class Diag_(ct.Structure):
        _fields_ = [
            ("g", Guid_), ("A", real_t), ("delta_0", real_t), ("delta_1A", real_t),
            ("E_sgn", real_t), ("comp", real_t), ("delta_ca", real_t), ("saturated", ct.c_int),
            ("E_hat", real_t), ("w_norm", real_t * N_W), ("has_sb", ct.c_int),
            ("sb", SbTerms_),
        ]

    class Output_(ct.Structure):
        _fields_ = [("delta_c", real_t), ("status", ct.c_int), ("diag", Diag_)]

    class PathPoint_(ct.Structure):
        _fields_ = [(n, real_t) for n in ("x_d", "z_d", "v_d", "kappa", "norm_dp")]

    class Segment_(ct.Structure):
        _fields_ = [(n, real_t) for n in _SEG_REALS] + [("kind", ct.c_int32),
                                                        ("label", ct.c_int32)]

    class HPath_(ct.Structure):
        _fields_ = [("seg", Segment_ * MAX_SEGMENTS), ("starts", real_t * MAX_SEGMENTS),
                    ("n", ct.c_int32)]

    class Meas3_(ct.Structure):
        _fields_ = [(n, real_t) for n in ("t", "x", "y", "z", "phi", "theta", "psi", "u", "v",
                                          "w", "p", "q", "r")]

    class State3_(ct.Structure):
        _fields_ = [("vert", State_), ("horiz", State_), ("psi_u", real_t), ("xi", real_t)]

    class Output3_(ct.Structure):
        _fields_ = [("elevator", real_t), ("rudder", real_t), ("xi", real_t),
                    ("status", ct.c_int), ("status_h", ct.c_int), ("vert", Output_),
                    ("horiz", Output_)]

    return dict(
        Params=Params_, Path=Path_, Vehicle=Vehicle_, Basis=Basis_, Config=Config_,
        Meas=Meas_, State=State_, Guid=Guid_, Diag=Diag_, Output=Output_, PathPoint=PathPoint_,
        Ranges=Ranges_, SbState=SbState_, SbTerms=SbTerms_, Segment=Segment_, HPath=HPath_,
        Meas3=Meas3_, State3=State3_, Output3=Output3_,
        **SERVO_STRUCTS,
    )


class ServoCmd(ct.Structure):
    """servo_cmd_t (FIN_CMD), raw units: angle_cdeg [0.01 deg]."""

    _fields_ = [("angle_cdeg", ct.c_int16), ("enable", ct.c_uint8), ("lockstep", ct.c_uint8),
                ("counter", ct.c_uint8), ("step", ct.c_uint32)]


class ServoStatus(ct.Structure):
    """servo_status_t (FIN_STATUS), raw units: meas_cdeg, tracked_cdeg [0.01 deg]."""

    _fields_ = [("meas_cdeg", ct.c_int16), ("tracked_cdeg", ct.c_int16),
                ("state", ct.c_uint8), ("faults", ct.c_uint8), ("counter", ct.c_uint8),
                ("step_lsb", ct.c_uint8)]


class ServoHeartbeat(ct.Structure):
    """servo_heartbeat_t (FIN_HEARTBEAT), raw units: current_raw [0.05 A], voltage_raw
    [0.1 V]."""

    _fields_ = [("uptime_s", ct.c_uint16), ("current_raw", ct.c_uint8),
                ("temperature_c", ct.c_int8), ("voltage_raw", ct.c_uint8),
                ("fw_version", ct.c_uint8), ("counter", ct.c_uint8)]


class ServoCounter(ct.Structure):
    """servo_counter_t: the 4-bit rolling counter check."""

    _fields_ = [("valid", ct.c_uint8), ("last", ct.c_uint8), ("stale_run", ct.c_uint8),
                ("lost", ct.c_uint32)]


#: ctypes mirrors of the servo codec's structs (servo_codec.h; the same in both builds).
SERVO_STRUCTS = dict(ServoCmd=ServoCmd, ServoStatus=ServoStatus, ServoHeartbeat=ServoHeartbeat,
                     ServoCounter=ServoCounter)


def c_layout(lib: ct.CDLL) -> dict[str, dict[str, tuple[int, int]]]:
    """The C library's layout table: struct -> {field: (offset, size)}, "" -> (0, sizeof)."""
    n = ct.c_size_t()
    f = lib.auv_abi_layout
    f.restype = ct.POINTER(AbiEntry)
    f.argtypes = [ct.POINTER(ct.c_size_t)]
    rows = f(ct.byref(n))
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for i in range(n.value):
        e = rows[i]
        out.setdefault(e.type.decode(), {})[e.field.decode()] = (int(e.offset), int(e.size))
    return out


def abi_mismatches(structs: dict[str, type[ct.Structure]],
                   layout: dict[str, dict[str, tuple[int, int]]]) -> list[str]:
    """Every difference between ctypes mirrors (CLib.S) and the C layout (:func:`c_layout`):
    struct sizes, each field's offset and size, fields on one side only. Empty when they
    agree."""
    bad: list[str] = []
    for key, cls in structs.items():
        cname = C_STRUCT_NAMES[key]
        c = layout.get(cname)
        if c is None:
            bad.append(f"{cname}: not in the C layout table")
            continue
        if c[""][1] != ct.sizeof(cls):
            bad.append(f"sizeof({cname}): C {c[''][1]}, ctypes {ct.sizeof(cls)}")
        py_fields = [name for name, *_ in cls._fields_]
        for name in py_fields:
            if name not in c:
                bad.append(f"{cname}.{name}: not a C member")
                continue
            desc = getattr(cls, name)
            if (desc.offset, desc.size) != c[name]:
                bad.append(f"{cname}.{name}: C offset/size {c[name]}, ctypes "
                           f"{(desc.offset, desc.size)}")
        for name in c:
            if name and name not in py_fields:
                bad.append(f"{cname}.{name}: C member missing in the ctypes mirror")
    return bad


def _param_def_struct(real_t) -> type[ct.Structure]:
    """auv_param_def (auv_core.h) for one real type (cached: ctypes pointer types compare by
    identity)."""
    cls = _PARAM_DEF.get(real_t)
    if cls is None:
        cls = type("ParamDef_", (ct.Structure,), {"_fields_": [
            ("name", ct.c_char_p), ("def_", real_t), ("min", real_t), ("max", real_t),
            ("is_int", ct.c_uint8), ("reset", ct.c_uint8)]})
        _PARAM_DEF[real_t] = cls
    return cls


_PARAM_DEF: dict[type, type[ct.Structure]] = {}


def param_table_mismatches(lib: ct.CDLL, real: str = "double",
                           table: Mapping[str, ParamDef] | None = None) -> list[str]:
    """Every difference between a library's compiled-in parameter table (``auv_param_def_get``,
    generated from params.toml into auv_params_gen.h) and ``table`` (default
    :data:`autopilot.params.PARAM_TABLE`): order, names, defaults, bounds (rounded to float32
    for the float build), type, the reset flag, the number of rows. Empty when they agree."""
    _check_real(real)
    table = PARAM_TABLE if table is None else table
    real_t = ct.c_double if real == "double" else ct.c_float
    cls = _param_def_struct(real_t)
    get = lib.auv_param_def_get
    get.restype = ct.c_int8
    get.argtypes = [ct.c_int, ct.POINTER(cls)]
    rnd = float if real == "double" else (lambda v: float(np.float32(v)))
    bad: list[str] = []
    d = cls()
    for i, (name, pd) in enumerate(table.items()):
        if get(i, ct.byref(d)) != 0:
            bad.append(f"{name}: no row {i} in the C table")
            break
        cname = (d.name or b"").decode(errors="replace")
        if cname != name:
            bad.append(f"row {i}: C {cname}, Python {name}")
            continue
        for what, c, py in (("default", d.def_, rnd(pd.default)), ("min", d.min, rnd(pd.min)),
                            ("max", d.max, rnd(pd.max)), ("int", bool(d.is_int),
                                                          pd.type == "int"),
                            ("reset", bool(d.reset), bool(pd.reset))):
            if c != py:
                bad.append(f"{name} {what}: C {c!r}, params.toml {py!r}")
    else:
        if get(len(table), ct.byref(d)) == 0:
            bad.append(f"the C table has more than {len(table)} rows "
                       f"({(d.name or b'').decode(errors='replace')})")
    return bad


class CLib:
    """One loaded build of the C core with typed entry points and struct mirrors."""

    def __init__(self, real: str = "double", path: FsPath | None = None) -> None:
        """Load build ``real`` from ``path`` (default: :func:`lib_path`, checked for staleness
        there) and check it. Raises :class:`CCoreUnavailable` (never builds)."""
        _check_real(real)
        self.real = real
        self.real_t = ct.c_double if real == "double" else ct.c_float
        self.np_t = np.float64 if real == "double" else np.float32
        self.so = FsPath(path) if path is not None else _find(real)
        try:
            self.lib = ct.CDLL(str(self.so))
        except OSError as exc:
            raise CCoreUnavailable(
                f"the C core library {self.so} cannot be loaded ({exc}): {BUILD_HINT}") from None
        self.S = _structs(self.real_t)
        try:
            self._declare()
        except AttributeError as exc:  # a symbol of this binding missing: another version
            raise CCoreUnavailable(
                f"the C core library {self.so} is of another version ({exc}): "
                f"{BUILD_HINT}") from None
        self._check_abi()
        self._check_params()

    def _declare(self) -> None:
        L, S, r = self.lib, self.S, self.real_t
        P = ct.POINTER

        def sig(name, res, *args):
            f = getattr(L, name)
            f.restype = res
            f.argtypes = list(args)

        i8 = ct.c_int8  # the library's result type: >= 0 success, -AUV_E_* failure
        sig("auv_param_index", ct.c_int, ct.c_char_p)
        sig("auv_param_def_get", i8, ct.c_int, P(_param_def_struct(r)))
        sig("auv_abi_layout", P(AbiEntry), P(ct.c_size_t))
        sig("auv_param_check", i8, ct.c_int, r, P(r))
        sig("auv_params_default", None, P(S["Params"]))
        sig("auv_params_set", i8, P(S["Params"]), ct.c_int, r)
        sig("auv_params_validate", i8, P(S["Params"]), P(ct.c_int))
        sig("auv_params_n_rules", ct.c_long, P(S["Params"]))
        sig("auv_vehicle_default", None, P(S["Vehicle"]))
        sig("auv_vehicle_check", i8, P(S["Vehicle"]))
        sig("auv_vehicle_d", r, P(S["Vehicle"]), r)
        for n in ("auv_vehicle_f_w", "auv_vehicle_f_q"):
            sig(n, r, P(S["Vehicle"]), r, r, r, r, r)
        sig("auv_vehicle_g_q", r, P(S["Vehicle"]), r)
        sig("auv_vehicle_disturbance", None, P(S["Vehicle"]), r, r, P(r), P(r))
        sig("auv_path_sinusoid", None, P(S["Path"]), r, r, r, r)
        sig("auv_path_sinusoid_default", None, P(S["Path"]))
        sig("auv_path_straight", None, P(S["Path"]), r, r, r)
        sig("auv_path_local", None, P(S["Path"]), r, r, r, r)
        sig("auv_path_frame", None, P(S["Path"]), r, P(S["PathPoint"]))
        sig("auv_wrap_pi", r, r)
        sig("auv_sinc", r, r)
        sig("auv_hypot", r, r, r)
        sig("auv_guidance_eval", None, P(S["Path"]), *([r] * 13), P(S["Guid"]))
        sig("auv_basis_init", i8, P(S["Basis"]), ct.c_int, ct.c_int, P(r))
        sig("auv_basis_memberships", None, P(S["Basis"]), ct.c_int, r, P(r))
        sig("auv_basis_eval", None, P(S["Basis"]), P(r), P(r))
        sig("auv_config_init", i8, P(S["Config"]), P(S["Params"]), P(S["Path"]),
            P(S["Vehicle"]), r)
        sig("auv_state_init", None, P(S["Config"]), P(S["State"]), r)
        sig("auv_step", i8, P(S["Config"]), P(S["State"]), P(S["Meas"]), P(S["Output"]))
        sig("auv_step_dt", i8, P(S["Config"]), P(S["State"]), P(S["Meas"]), r, P(S["Output"]))
        sig("auv_step_rng", i8, P(S["Config"]), P(S["State"]), P(S["Meas"]), r,
            P(S["Ranges"]), P(S["Output"]))
        # 3-D paths and core (auv_path3d.c, auv_core3d.c)
        sig("auv_hpath_init", i8, P(S["HPath"]), P(S["Segment"]), ct.c_int)
        sig("auv_hpath_locate", ct.c_int, P(S["HPath"]), r)
        sig("auv_hpath_eval", None, P(S["HPath"]), r, P(r))
        sig("auv_path_horizontal", None, P(S["Path"]), P(S["HPath"]))
        sig("auv_path_profile", None, P(S["Path"]), r, r)
        sig("auv_state3_init", None, P(S["Config"]), P(S["Config"]), P(S["State3"]), r, r)
        sig("auv_unwrap", r, r, r)
        sig("auv_along_track", r, P(S["HPath"]), r, r, r)
        c3 = (P(S["Config"]), P(S["Config"]), P(S["HPath"]), P(S["State3"]), P(S["Meas3"]))
        sig("auv_step3", i8, *c3, P(S["Output3"]))
        sig("auv_step3_dt", i8, *c3, r, P(S["Output3"]))
        sig("auv_step3_rng", i8, *c3, r, P(S["Ranges"]), P(S["Output3"]))

    def _check_abi(self) -> None:
        """Every mirrored struct: sizeof and each field's offset and size as in C."""
        self.layout = c_layout(self.lib)
        bad = abi_mismatches(self.S, self.layout)
        if bad:
            raise CCoreUnavailable(
                f"the C core library {self.so} has another ABI than autopilot/ccore.py "
                f"({len(bad)} differences: {'; '.join(bad[:3])}{'; ...' if len(bad) > 3 else ''})"
                f": {BUILD_HINT}, or update autopilot/ccore.py")

    def _check_params(self) -> None:
        """The library's compiled-in parameter table is autopilot/data/params.toml's."""
        bad = param_table_mismatches(self.lib, self.real)
        if bad:
            raise CCoreUnavailable(
                f"the C core library {self.so} was built from another parameter table than "
                f"autopilot/data/params.toml ({len(bad)} differences: {'; '.join(bad[:3])}"
                f"{'; ...' if len(bad) > 3 else ''}): regenerate the headers (python "
                f"tools/gen_c_params.py) and {BUILD_HINT.removeprefix('run ')}")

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

    def hpath(self, hp: HorizontalPath):
        """The C auv_hpath of a HorizontalPath. Raises ValueError when C refuses it (more than
        MAX_SEGMENTS segments, a non-finite or impossible segment, starts not increasing) or
        when its starts are not its segments' s0 (the C curve has no separate starts)."""
        segs = tuple(hp.segments)
        if tuple(hp.starts) != tuple(sg.s0 for sg in segs):
            raise ValueError("HorizontalPath.starts are not its segments' s0")
        n = len(segs)
        arr = (self.S["Segment"] * max(n, 1))()
        try:
            for i, sg in enumerate(segs):
                c = arr[i]
                for f in _SEG_REALS:
                    setattr(c, f, getattr(sg, f))
                c.kind, c.label = sg.kind, sg.label
        except (TypeError, AttributeError, ct.ArgumentError) as exc:
            raise ValueError(f"not a path3d.Segment: {exc}") from None
        chp = self.S["HPath"]()
        e = self.lib.auv_hpath_init(ct.byref(chp), arr, n)
        if e < 0:
            raise ValueError(f"C core refused the horizontal path ({n} segments): "
                             f"{ERRORS.get(-e, e)} ({e})")
        return chp

    def path(self, path) -> object:
        """The C auv_path of a path. For a HorizontalPath the returned object holds the C
        auv_hpath its user pointer points to (attribute ``hpath``): keep it alive."""
        cpath = self.S["Path"]()
        if isinstance(path, HorizontalPath):
            chp = self.hpath(path)
            self.lib.auv_path_horizontal(ct.byref(cpath), ct.byref(chp))
            cpath.hpath = chp  # the C path points into it
        elif isinstance(path, DepthProfile):
            self.lib.auv_path_profile(ct.byref(cpath), path.z0, path.slope)
        elif isinstance(path, SinusoidPath):
            self.lib.auv_path_sinusoid(ct.byref(cpath), path.a, path.z0, path.b, path.omega)
        elif isinstance(path, StraightPath):
            self.lib.auv_path_straight(ct.byref(cpath), path.x0, path.z0, path.gamma)
        elif isinstance(path, LocalPath):
            self.lib.auv_path_local(ct.byref(cpath), path.s0, path.z0, path.z1, path.z2)
        else:
            raise NotImplementedError(
                "the C core supports SinusoidPath, StraightPath, LocalPath, HorizontalPath "
                "and DepthProfile, not "
                f"{type(path).__name__}"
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
        if e < 0:
            raise ValueError(f"C core refused the configuration: {ERRORS.get(-e, e)} ({e})")
        cc.keep = cpath  # a HorizontalPath's auv_hpath, pointed to by cc.path.user
        if cc.ctrl != cfg.ctrl or cc.basis.n_rules != cfg.basis.n_rules:
            raise ValueError("CoreConfig is inconsistent with its params (ctrl / rules)")
        if self.real == "double" and (cc.h != cfg.h or cc.dc_max != cfg.dc_max):
            raise ValueError("CoreConfig h / dc_max are inconsistent with its params")
        return cc


_libs: dict[str, CLib] = {}


def load(real: str = "double") -> CLib:
    """The (cached) loaded build ``real`` (found by :func:`lib_path`).

    Raises:
        CCoreUnavailable: the library is missing, stale or does not match this package (one
            line: what to run). Nothing is built here.
    """
    lib = _libs.get(real)
    if lib is None:
        _check_real(real)
        lib = _libs[real] = CLib(real)
    return lib


class _Plane:
    """The conversions of one plane between a CoreState / StepOutput and the C auv_state /
    auv_output ``cst`` / ``co`` (standalone, or the members of an auv_state3 / auv_output3):
    :meth:`put` writes a state into C before a step, :meth:`get` reads the step's result."""

    def __init__(self, L: CLib, cfg: CoreConfig, cst, co) -> None:
        self.cfg = cfg
        self.cst, self.co = cst, co
        self.n = cfg.basis.n_rules
        self.fuzzy = cfg.ctrl != 0
        self.Wview = np.ctypeslib.as_array(cst.W)  # (3, AUV_MAX_RULES) view on the C state
        self.is_double = L.real == "double"
        self.sb_on = bool(cfg.params.sb_enable)
        if self.sb_on and (SeabedState._fields != _SB_FIELDS or SeabedTerms._fields != _SB_TERMS):
            # autopilot.seabed changed its state or terms: the C mirror (auv_sb_state,
            # auv_sb_terms) and this binding must follow it first
            raise NotImplementedError(
                f"the C core mirrors SeabedState{_SB_FIELDS} and SeabedTerms{_SB_TERMS}, not "
                f"{SeabedState._fields} / {SeabedTerms._fields}")
        csb = self.csb = cst.sb
        # numpy views on the C grid and counters (reads by .tolist(), writes by slice)
        self.v_ci, self.v_cb, self.v_cn = (np.ctypeslib.as_array(a)
                                           for a in (csb.cell_i, csb.cell_b, csb.cell_n))
        self.v_pb = np.ctypeslib.as_array(csb.pend_b)
        self.v_rej = np.ctypeslib.as_array(csb.rejected)
        self.v_pn = np.ctypeslib.as_array(csb.pend_n)
        # the SeabedState the C state holds (None: unknown, copy in), and before the last put
        self.cache = None
        self.prior = self.sb0 = None

    def sb_in(self, sb) -> None:
        """Copy a SeabedState into the C state (the counters modulo 2^32)."""
        self.cache = None
        csb = self.csb
        try:
            (ci, cb, cn, z0, z1, zh, mode, tv, acc, rej, pb, pn, z2, zt, zts, fx, fb, fpx, fpb,
             fpn, fnr) = sb
            if not (len(ci) == len(cb) == len(cn) == SB_N_CELLS and len(rej) == SB_N_REJECT
                    and len(pb) == len(pn) == SB_N_BEAMS):
                raise ValueError
            self.v_ci[:] = ci
            self.v_cb[:] = cb
            self.v_cn[:] = cn
            self.v_pb[:] = pb
            self.v_rej[:] = [int(k) & _MASK32 for k in rej]
            self.v_pn[:] = [int(k) & _MASK32 for k in pn]
            csb.z0, csb.z1, csb.z_hold, csb.t_valid, csb.z2 = z0, z1, zh, tv, z2
            csb.zt, csb.zt_s = zt, zts
            csb.fwd_x, csb.fwd_b, csb.fwd_px, csb.fwd_pb = fx, fb, fpx, fpb
            csb.fwd_pn, csb.fwd_nr = int(fpn) & _MASK32, int(fnr) & _MASK32
            csb.mode = mode
            csb.accepted = acc & _MASK32
        except (TypeError, ValueError, OverflowError):
            raise ValueError("state sb is not a SeabedState (autopilot.seabed): "
                             f"{type(sb).__name__}") from None
        self.cst.has_sb = 1

    def sb_out(self, sb0, same_grid: bool):
        """The SeabedState of the C state after a step from sb0 (() or a SeabedState);
        same_grid: the C grid held exactly sb0's values before the step."""
        csb = self.csb
        if sb0:
            acc0, rej0 = sb0[8], sb0[9]
        else:
            acc0, rej0 = 0, (0,) * SB_N_REJECT
        acc_c = csb.accepted
        acc = acc0 + ((acc_c - (acc0 & _MASK32)) & _MASK32)
        rc = self.v_rej.tolist()
        rej = tuple(r0 + ((c - (r0 & _MASK32)) & _MASK32)
                    for r0, c in zip(rej0, rc, strict=True))
        if same_grid and acc == acc0:
            # no reading accepted: the grid is sb0's (copied in or the cached one)
            ci, cb, cn = sb0[0], sb0[1], sb0[2]
        else:
            ci, cb, cn = (tuple(self.v_ci.tolist()), tuple(self.v_cb.tolist()),
                          tuple(self.v_cn.tolist()))
        if sb0 and rej == rej0:
            rej = rej0
        return _tnew(SeabedState, (ci, cb, cn, csb.z0, csb.z1, csb.z_hold, csb.mode,
                                   csb.t_valid, acc, rej, tuple(self.v_pb.tolist()),
                                   tuple(self.v_pn.tolist()), csb.z2, csb.zt,
                                   csb.zt_s, csb.fwd_x, csb.fwd_b, csb.fwd_px, csb.fwd_pb,
                                   csb.fwd_pn, csb.fwd_nr)), acc, rej

    def put(self, st: CoreState):
        """Write ``st`` into the C state; the bookkeeping :meth:`get` needs."""
        cst, n = self.cst, self.n
        W_in = np.asarray(st.W, dtype=np.float64)
        if W_in.shape != (3, n):
            raise ValueError(f"state W has shape {W_in.shape}, expected (3, {n})")
        cst.s = st.s
        cst.E_hat = st.E_hat
        cst.delta_c = st.delta_c
        cst.cap = st.cap
        hist, flt = st.hist, st.flt
        if hist:
            # one C flag for both: core.step sets hist and flt together, initial_state clears both
            if len(hist) != HIST_LEN or len(flt) != N_FLT:
                raise ValueError(f"state hist / flt have lengths {len(hist)} / {len(flt)}, "
                                 f"expected {HIST_LEN} / {N_FLT} (or both empty)")
            hist_arr, flt_arr = cst.hist, cst.flt
            for i in range(HIST_LEN):
                hist_arr[i] = hist[i]
            for i in range(N_FLT):
                flt_arr[i] = flt[i]
            cst.has_hist = 1
        else:
            if flt:
                raise ValueError("state has filter outputs (flt) but no history (hist): the "
                                 "core sets both on every accepted step")
            cst.has_hist = 0
        s0, r0, n0 = st.steps & _MASK32, st.rejected & _MASK32, st.nonfinite & _MASK32
        cst.steps, cst.rejected, cst.nonfinite = s0, r0, n0
        self.Wview[:, :n] = W_in
        if self.fuzzy:
            # the estimates used at this step, as the C core sees them
            W_used = W_in if self.is_double else W_in.astype(np.float32).astype(np.float64)
        else:
            W_used = None
        sb0 = st.sb
        same_grid = False
        self.prior, self.sb0 = self.cache, sb0
        if self.sb_on:
            if not sb0:
                cst.has_sb = 0
            elif sb0 is not self.cache:
                self.sb_in(sb0)
                same_grid = self.is_double  # the float build rounds the grid on the way in
            else:
                same_grid = True
            self.cache = None  # until the step returns
        return (s0, r0, n0, W_used, sb0, same_grid)

    def refused(self, ctx) -> None:
        """The C step refused its arguments (nothing touched)."""
        sb0 = ctx[4]
        if self.sb_on and sb0:
            self.cache = sb0

    def unput(self) -> None:
        """No step after :meth:`put` (a malformed argument): the C state's sb is what it was
        or sb0 copied in (not marked as held)."""
        if self.sb_on:
            self.cache = self.prior if self.prior is self.sb0 else None

    def get(self, st: CoreState, ctx, status: int) -> tuple[CoreState, StepOutput]:
        """The new state and the output of a step of status ``status`` (>= 0) from ``st``."""
        s0, r0, n0, W_used, sb0, same_grid = ctx
        cst, co = self.cst, self.co
        sb_on = self.sb_on
        if status == _S_REJECTED or status == _S_NONFINITE:
            if sb_on and sb0:
                self.cache = sb0  # the C state's sb is sb0 again (a refused step restores it)
            if status == _S_REJECTED:
                return st._replace(
                    rejected=st.rejected + ((cst.rejected - r0) & _MASK32)), StepOutput(
                    float(co.delta_c), status, None)
            return st._replace(
                nonfinite=st.nonfinite + ((cst.nonfinite - n0) & _MASK32)
            ), StepOutput(float(co.delta_c), status, None)
        if status != _S_OK:
            raise RuntimeError(f"C core step returned status {status}")
        d = co.diag
        gd = d.g
        g = Guidance(*(getattr(gd, f) for f in GUIDANCE_FIELDS))
        if sb_on:
            sb_new, acc, rej = self.sb_out(sb0, same_grid)
            self.cache = sb_new
            dsb = d.sb
            terms = _tnew(SeabedTerms, (dsb.b_under, dsb.alt_hat, dsb.alt_min, dsb.b_ahead,
                                        dsb.rise, dsb.z_t, dsb.z2, dsb.z2_cmd,
                                        self.csb.t_valid if acc > 0 else _NAN,
                                        acc, rej, dsb.z_env))
        else:
            sb_new, terms = sb0, None
        diag = Diagnostics(
            g=g, A=d.A, delta_0=d.delta_0, delta_1A=d.delta_1A, E_sgn=d.E_sgn, comp=d.comp,
            delta_ca=d.delta_ca, saturated=bool(d.saturated), E_hat=d.E_hat, W=W_used,
            sb=terms,
        )
        new = CoreState(
            s=cst.s, W=np.array(self.Wview[:, :self.n], dtype=np.float64), E_hat=cst.E_hat,
            hist=tuple(cst.hist), delta_c=cst.delta_c, flt=tuple(cst.flt),
            steps=st.steps + ((cst.steps - s0) & _MASK32), rejected=st.rejected,
            nonfinite=st.nonfinite, sb=sb_new, cap=cst.cap,
        )
        return new, StepOutput(float(co.delta_c), _S_OK, diag)


_MASK32 = 0xFFFFFFFF
_NAN = float("nan")
_S_OK, _S_REJECTED, _S_NONFINITE = (SHARED.status[k] for k in ("OK", "REJECTED_INPUT",
                                                              "NONFINITE_UPDATE"))


def _put_ranges(crng, rng) -> None:
    mode, r, age = rng[0], rng[1], rng[2]
    fwd_r, fwd_age = (rng[3], rng[4]) if len(rng) > 3 else (_NAN, 0.0)
    try:
        crng.mode = mode
        crng.r[:] = r
        crng.age[:] = age
        crng.fwd_r = fwd_r
        crng.fwd_age = fwd_age
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rng is not a RangeInput of {SB_N_BEAMS} beams: {exc}") from None


def make_c_step(cfg: CoreConfig, real: str = "double") -> StepFn:
    """A drop-in replacement of :func:`autopilot.core.step` for ``cfg`` running the C core.

    The returned callable takes ``(cfg, state, meas, dt=None, rng=None)`` like the Python one
    (``cfg`` must be the configuration given here; ``dt`` [s] the measured period of this step,
    None for ``cfg.h``; ``rng`` the seabed inputs of the step, an
    :class:`autopilot.seabed.RangeInput`, used with SB_ENABLE = 1: ``auv_step``,
    ``auv_step_dt`` or ``auv_step_rng``) and returns ``(CoreState, StepOutput)`` with every
    field filled from the C state and diagnostics (W as a (3, n_rules) float64 array, hist and
    flt as tuples; with SB_ENABLE = 1 ``sb`` a :class:`~autopilot.seabed.SeabedState` and
    ``Diagnostics.sb`` a :class:`~autopilot.seabed.SeabedTerms`, with Python's types: floats,
    ints, tuples; the counters unbounded as Python's). The seabed grid is copied into the C
    state only when ``state.sb`` is not the object this callable returned last (a closed loop
    passes it back: no copy). The callable raises ValueError when C refuses dt (not finite and
    positive), for a state whose ``hist`` and ``flt`` are not both empty or both full (the C
    state has one flag for both: :func:`autopilot.core.step` always sets them together), and
    for a malformed ``rng`` or ``state.sb``.

    Raises:
        NotImplementedError: a path type other than SinusoidPath / StraightPath / LocalPath /
            HorizontalPath / DepthProfile.
        ValueError: the C core refuses the configuration.
        CCoreUnavailable: the C library is not built, stale or does not match (:func:`load`).
    """
    L = load(real)
    lib = L.lib
    cc = L.config(cfg)
    cst = L.S["State"]()
    cm = L.S["Meas"]()
    co = L.S["Output"]()
    crng = L.S["Ranges"]()
    plane = _Plane(L, cfg, cst, co)
    p_cfg, p_st, p_m, p_o, p_rng = (ct.byref(cc), ct.byref(cst), ct.byref(cm), ct.byref(co),
                                    ct.byref(crng))
    c_step = lib.auv_step
    c_step_dt = lib.auv_step_dt
    c_step_rng = lib.auv_step_rng
    h_c = cc.h  # the C configuration's period (float32 in the float build): dt None
    sb_on = plane.sb_on
    put, get = plane.put, plane.get

    def c_step_fn(cfg_: CoreConfig, st: CoreState, m: Measurement, dt: float | None = None,
                  rng: RangeInput | None = None):
        if cfg_ is not cfg and cfg_ != cfg:
            raise ValueError("this C step was made for another CoreConfig")
        ctx = put(st)
        cm.t, cm.x, cm.z, cm.theta, cm.u, cm.w, cm.q = m
        if sb_on:
            if rng is not None:
                try:
                    _put_ranges(crng, rng)
                except ValueError:
                    plane.unput()
                    raise
            status = c_step_rng(p_cfg, p_st, p_m, h_c if dt is None else dt,
                                None if rng is None else p_rng, p_o)
        elif dt is None:
            status = c_step(p_cfg, p_st, p_m, p_o)
        else:
            status = c_step_dt(p_cfg, p_st, p_m, dt, p_o)
        if status < 0:
            plane.refused(ctx)
            raise ValueError(f"C core refused the step (dt = {dt!r}): {ERRORS.get(-status)}")
        return get(st, ctx, status)

    c_step_fn.real = real  # type: ignore[attr-defined]
    c_step_fn.cconfig = cc  # type: ignore[attr-defined]
    return c_step_fn


def make_c_step3(cfg3: Core3Config, real: str = "double"):
    """A drop-in replacement of :func:`autopilot.core3d.step3` for ``cfg3`` running the C 3-D
    core (``auv_step3``, ``auv_step3_dt`` or, with the vertical plane's SB_ENABLE = 1,
    ``auv_step3_rng``): ``(cfg, state, meas, dt=None, rng=None) -> (Core3State, Step3Output)``,
    each plane's state and diagnostics converted as :func:`make_c_step` does.

    Raises:
        ValueError: the C core refuses a configuration or the horizontal path.
        CCoreUnavailable: the C library is not built, stale or does not match (:func:`load`).
    """
    L = load(real)
    lib = L.lib
    ccv = L.config(cfg3.vert)
    cch = L.config(cfg3.horiz)
    # the horizontal curve of along_track (core3d uses cfg.path there, cfg.horiz.path in the
    # step): the configuration's own when they are the same path
    hpk = getattr(cch.keep, "hpath", None)
    chp = hpk if hpk is not None and cfg3.path == cfg3.horiz.path else L.hpath(cfg3.path)
    st3 = L.S["State3"]()
    m3 = L.S["Meas3"]()
    o3 = L.S["Output3"]()
    crng = L.S["Ranges"]()
    pv = _Plane(L, cfg3.vert, st3.vert, o3.vert)
    ph = _Plane(L, cfg3.horiz, st3.horiz, o3.horiz)
    args = (ct.byref(ccv), ct.byref(cch), ct.byref(chp), ct.byref(st3), ct.byref(m3))
    p_o, p_rng = ct.byref(o3), ct.byref(crng)
    c3, c3_dt, c3_rng = lib.auv_step3, lib.auv_step3_dt, lib.auv_step3_rng
    h_c = ccv.h
    sb_on = pv.sb_on

    def c_step3_fn(cfg_: Core3Config, st: Core3State, m: Measurement3,
                   dt: float | None = None, rng: RangeInput | None = None):
        if cfg_ is not cfg3 and cfg_ != cfg3:
            raise ValueError("this C step was made for another Core3Config")
        ctx_h = ph.put(st.horiz)
        try:
            ctx_v = pv.put(st.vert)
        except ValueError:
            ph.unput()
            raise
        st3.psi_u, st3.xi = st.psi_u, st.xi
        (m3.t, m3.x, m3.y, m3.z, m3.phi, m3.theta, m3.psi, m3.u, m3.v, m3.w, m3.p, m3.q,
         m3.r) = m
        if sb_on:
            if rng is not None:
                try:
                    _put_ranges(crng, rng)
                except ValueError:
                    pv.unput()
                    raise
            status = c3_rng(*args, h_c if dt is None else dt, None if rng is None else p_rng,
                            p_o)
        elif dt is None:
            status = c3(*args, p_o)
        else:
            status = c3_dt(*args, dt, p_o)
        if status < 0:
            pv.refused(ctx_v)
            raise ValueError(f"C core refused the step (dt = {dt!r}): {ERRORS.get(-status)}")
        hst, oh = ph.get(st.horiz, ctx_h, o3.status_h)
        vst, ov = pv.get(st.vert, ctx_v, o3.vert.status)
        xi = st3.xi
        new = _tnew(Core3State, (vst, hst, st3.psi_u, xi))
        return new, _tnew(Step3Output, (ov[0], -oh[0], max(ov[1], oh[1]), ov[2], oh[2], xi,
                                        oh[1]))

    c_step3_fn.real = real  # type: ignore[attr-defined]
    c_step3_fn.cconfig = (ccv, cch, chp)  # type: ignore[attr-defined]
    return c_step3_fn
