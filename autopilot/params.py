"""The core's parameter table, loaded from ``autopilot/data/params.toml`` (the single source), and
the constants the Python and C cores share, loaded from ``autopilot/data/shared.toml``.

The parameter table gives every parameter's name, type, unit, default and inclusive bounds. It is
what the Python core, the generated C header and the MAVLink parameter protocol all use.

The shared table (:data:`SHARED`) holds what both cores must agree on: the step status codes, the
error codes of the C library and of the servo decoder's rejection reasons, the fixed sizes (e.g.
:data:`MAX_RULES`), two numerical guards, the defaults of the paper's path (40) and the field
order of the vehicle model. ``tools/gen_c_params.py`` writes the C header
``firmware_c/include/auv_shared_gen.h`` from the same file (``--check`` in the tests).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType
from typing import Any, NamedTuple

__all__ = [
    "ParamDef", "ParamError", "PARAM_TABLE", "Params", "Derived", "derive", "parse_assignment",
    "ErrorDef", "VehicleField", "SharedTable", "SHARED", "parse_shared", "MAX_RULES",
    "N_FUZZY_INPUTS", "PRESETS", "DEFAULT_PRESET", "preset_values",
]

_MAX_NAME = 16  # MAVLink param_id length


class ParamError(ValueError):
    """A parameter name is unknown, or a value is non-finite, not an integer where one is needed,
    or outside the table's bounds."""


@dataclass(frozen=True)
class ParamDef:
    """One row of the parameter table."""

    name: str
    type: str  # "float" or "int"
    default: float
    min: float
    max: float
    unit: str
    desc: str
    reset: bool = False
    #: a safety parameter (failsafe thresholds and actions, the fin limit, the altitude
    #: set-point's bounds, the GCS link's own safety switches): a ground station cannot change it
    #: while armed unless GCS_ARMED_EDIT = 1 (docs/gcs.md, "Parameters")
    armed_lock: bool = False

    def check(self, value: float) -> float:
        """Return ``value`` converted to the row's type.

        Raises:
            ParamError: non-finite, non-integer for an int parameter, or outside [min, max].
        """
        try:
            v = float(value)
        except (TypeError, ValueError) as exc:
            raise ParamError(f"{self.name}: {value!r} is not a number") from exc
        if not math.isfinite(v):
            raise ParamError(f"{self.name}: {value!r} is not finite")
        if self.type == "int":
            if v != math.floor(v):
                raise ParamError(f"{self.name}: {value!r} is not an integer")
        if not (self.min <= v <= self.max):
            raise ParamError(
                f"{self.name}: {v:g} {self.unit} is outside [{self.min:g}, {self.max:g}]"
            )
        return float(int(v)) if self.type == "int" else v


_ROW_KEYS = frozenset(("type", "default", "min", "max", "unit", "desc", "reset", "armed_lock"))


def _load_table() -> tuple[dict[str, ParamDef], dict[str, str], dict[str, dict[str, float]]]:
    raw = tomllib.loads(resources.files("autopilot").joinpath("data/params.toml").read_text())
    presets = {str(k): str(v) for k, v in dict(raw.pop("presets", {})).items()}
    values: dict[str, dict[str, float]] = {k: {} for k in presets}
    table: dict[str, ParamDef] = {}
    for name, row in raw.items():
        if len(name) > _MAX_NAME:
            raise RuntimeError(f"parameter name {name!r} is longer than {_MAX_NAME} characters")
        d = ParamDef(
            name=name,
            type=row["type"],
            default=float(row["default"]),
            min=float(row["min"]),
            max=float(row["max"]),
            unit=row["unit"],
            desc=row["desc"],
            reset=bool(row.get("reset", False)),
            armed_lock=bool(row.get("armed_lock", False)),
        )
        d.check(d.default)
        table[name] = d
        for key, v in row.items():
            if key in _ROW_KEYS:
                continue
            if key not in presets:
                raise RuntimeError(f"params.toml: [{name}] {key!r} is neither a field nor a preset")
            values[key][name] = d.check(v)
    return table, presets, values


_TABLE, _PRESET_DESCS, _PRESET_VALUES = _load_table()
PARAM_TABLE: Mapping[str, ParamDef] = _TABLE
#: Named presets of the table (name -> what it is for). A preset is the defaults with the
#: values its rows give (``paper = ...`` in a row); ``field`` is the defaults themselves.
PRESETS: Mapping[str, str] = MappingProxyType(_PRESET_DESCS)
#: The preset the products fly when none is named.
DEFAULT_PRESET = "field"


def preset_values(name: str) -> dict[str, float]:
    """The values preset ``name`` sets (name -> value; only where it differs from the default).

    Raises:
        ParamError: ``name`` is not a preset of the table.
    """
    try:
        return dict(_PRESET_VALUES[name])
    except KeyError:
        raise ParamError(
            f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None


@dataclass(frozen=True, slots=True)
class Derived:
    """The quantities the core derives from the parameter table, computed once per parameter
    set (issue 23 item 5): the control period, the angle limits in radians, the tangents of the
    seabed slopes and the DVL's geometry. Built by :func:`derive` when a :class:`Params` is made
    (``p.derived``); a parameter change at run time makes a new ``Params``
    (:meth:`Params.replace`), so the derived values always follow the table. Each is the one
    expression the core used to write at its use (``math.radians(x)``,
    ``math.tan(math.radians(x))``, ``1.0 / rate``): the values are bit-identical."""

    h: float  # s, control period 1 / CTRL_RATE_HZ (the Euler step of (10), (22), (34))
    fin_dc_max_rad: float  # rad, delta_c,max of the saturation (30) (FIN_DC_MAX_DEG)
    fs_pitch_rad: float  # rad, the PITCH trigger's limit on |theta| (FS_PITCH_DEG)
    fs_roll_rad: float  # rad, the 3-D ROLL trigger's limit on |phi| (FS_ROLL_DEG)
    fs_srv_err_rad: float  # rad, the SERVO_FOLLOW trigger's error limit (FS_SRV_ERR_DEG)
    fs_surf_ptch_rad: float  # rad, the SURFACE action's climb pitch (FS_SURF_PTCH_DEG)
    fs_surf_trim_rad: float  # rad, SURFACE's open-loop nose-up margin (FS_SURF_TRIM_DEG)
    sb_climb_rad: float  # rad, the CLOSE mode's climb pitch (SB_CLIMB_DEG)
    sb_steep_tan: float  # -, tan(SB_STEEP_DEG): the rise that enters STEEP
    sb_slope_tan: float  # -, tan(SB_SLOPE_DEG): the online path's climb limit, z_d' >= -it
    sb_desc_tan: float  # -, tan(SB_DESC_DEG): the online path's descent limit, z_d' <= it
    sb_steep_exit_tan: float  # -, STEEP lasts while the rise is above this:
    # tan(min(SB_SLOPE_DEG, 0.8 SB_STEEP_DEG)), the hysteresis from SB_STEEP_DEG down
    sb_dvl_tilt_rad: float  # rad, the DVL beams' tilt from the body's down axis (SB_DVL_TILT_DEG)
    sb_dvl_sin: float  # -, sin of the DVL tilt
    sb_dvl_cos: float  # -, cos of the DVL tilt
    sb_dvl_tan: float  # -, tan of the DVL tilt: how far ahead the fore beam sees per metre of
    # altitude
    #: per beam (altimeter, DVL fore, starboard, aft, port): the body-frame (forward, down)
    #: parts of its unit direction, (sin(tilt) cos(azimuth), cos(tilt))
    beam_dirs: tuple[tuple[float, float], ...]
    #: the forward sonar's lower beam edge in the body frame (forward, down): (cos, sin) of
    #: SB_FWD_HALF_DEG below the x axis
    sb_fwd_dir: tuple[float, float]
    cap_bnd_rad: float  # rad, the capture's band on |v_e| (GUID_CAP_BND_DEG)


def derive(values: Mapping[str, float]) -> Derived:
    """The :class:`Derived` quantities of a parameter table (upper-case name -> value)."""
    rad = math.radians
    tilt = rad(values["SB_DVL_TILT_DEG"])
    sb, cb = math.sin(tilt), math.cos(tilt)
    return Derived(
        h=1.0 / values["CTRL_RATE_HZ"],
        fin_dc_max_rad=rad(values["FIN_DC_MAX_DEG"]),
        fs_pitch_rad=rad(values["FS_PITCH_DEG"]),
        fs_roll_rad=rad(values["FS_ROLL_DEG"]),
        fs_srv_err_rad=rad(values["FS_SRV_ERR_DEG"]),
        fs_surf_ptch_rad=rad(values["FS_SURF_PTCH_DEG"]),
        fs_surf_trim_rad=rad(values["FS_SURF_TRIM_DEG"]),
        sb_climb_rad=rad(values["SB_CLIMB_DEG"]),
        sb_steep_tan=math.tan(rad(values["SB_STEEP_DEG"])),
        sb_slope_tan=math.tan(rad(values["SB_SLOPE_DEG"])),
        sb_desc_tan=math.tan(rad(values["SB_DESC_DEG"])),
        sb_steep_exit_tan=math.tan(rad(min(values["SB_SLOPE_DEG"], 0.8 * values["SB_STEEP_DEG"]))),
        sb_dvl_tilt_rad=tilt,
        sb_dvl_sin=sb,
        sb_dvl_cos=cb,
        sb_dvl_tan=math.tan(tilt),
        beam_dirs=((0.0, 1.0), (sb, cb), (0.0, cb), (-sb, cb), (0.0, cb)),
        sb_fwd_dir=(math.cos(rad(values["SB_FWD_HALF_DEG"])),
                    math.sin(rad(values["SB_FWD_HALF_DEG"]))),
        cap_bnd_rad=rad(values["GUID_CAP_BND_DEG"]),
    )


class Params:
    """A validated, immutable set of parameter values (defaults unless overridden).

    Attribute access by lower-case name is provided for the core, e.g. ``p.guid_k1``; the
    quantities derived from them (radians, the period, the DVL geometry) are ``p.derived``
    (:class:`Derived`, computed once here).

    Raises:
        ParamError: on any unknown name or invalid value in ``overrides``.
    """

    __slots__ = ("_values", "derived") + tuple(n.lower() for n in PARAM_TABLE)

    def __init__(self, overrides: Mapping[str, float] | None = None) -> None:
        values = {n: d.default for n, d in PARAM_TABLE.items()}
        for name, value in (overrides or {}).items():
            key = name.upper()
            if key not in PARAM_TABLE:
                raise ParamError(f"unknown parameter {name!r}")
            values[key] = PARAM_TABLE[key].check(value)
        _check_structure(values)
        object.__setattr__(self, "_values", values)
        for n, v in values.items():
            object.__setattr__(self, n.lower(), v)
        object.__setattr__(self, "derived", derive(values))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Params is immutable; use replace()")

    def replace(self, **changes: float) -> Params:
        """A copy with ``changes`` applied (names in any case). Raises ParamError."""
        merged = dict(self._values)
        merged.update({k.upper(): v for k, v in changes.items()})
        return Params(merged)

    def as_dict(self) -> dict[str, float]:
        """Name -> value, in table order."""
        return dict(self._values)

    def __getitem__(self, name: str) -> float:
        return self._values[name.upper()]

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and other._values == self._values

    def __repr__(self) -> str:
        changed = {
            k: v for k, v in self._values.items() if v != PARAM_TABLE[k].default
        }
        return f"Params({changed})"


class ErrorDef(NamedTuple):
    """One error code of the C library (``AUV_E_<name>``, returned as ``-code``)."""

    name: str
    code: int  # positive, < 128
    message: str  # what the Python binding reports
    desc: str


class VehicleField(NamedTuple):
    """One field of the vehicle model (``Vehicle`` and ``auv_vehicle``), in struct order."""

    name: str
    unit: str
    section: str  # where a vehicle file gives it: [section] key.value
    key: str
    convert: str | None  # "radians": the file gives degrees
    desc: str


@dataclass(frozen=True)
class SharedTable:
    """``shared.toml``, validated: what the Python and C cores share (see the file for units)."""

    status: Mapping[str, int]  # step status name -> value (>= 0)
    errors: Mapping[str, ErrorDef]  # error name -> definition, in table order
    can_reject: Mapping[str, int]  # servo decoder reason -> error code, in check order
    limits: Mapping[str, int]  # fixed sizes
    limit_override: frozenset[str]  # limits a C build may lower with -D
    consts: Mapping[str, float]  # numerical guards
    sb_reject: Mapping[str, int]  # seabed reading rejection reason -> counter index
    bf_mode: Mapping[str, int]  # bottom-following mode -> value
    dronecan: Mapping[str, int]  # the DroneCAN profile's ids, priorities, timeouts
    link: Mapping[str, float]  # the plant link's sample limits (mavlink_codec.sample_from_fields)
    pil_row: Mapping[str, int]  # the firmware's AUV_ROW report: value name -> index in data[]
    pil_counter: Mapping[str, int]  # the firmware's counters (NAMED_VALUE_INT) -> report order
    sinusoid: Mapping[str, float]  # defaults of the path (40): a, z0, b, omega
    vehicle_fields: tuple[VehicleField, ...]
    units: Mapping[str, str]  # "section.NAME" -> unit, for documentation
    descs: Mapping[str, str]  # "section.NAME" -> description


_C_NAME = re.compile(r"^[A-Z][A-Z0-9_]*$")
_FIELD_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SINUSOID_KEYS = ("a", "z0", "b", "omega")


def _num(where: str, v: Any, kind: type) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise RuntimeError(f"shared.toml: {where} must be a number, not {v!r}")
    if kind is int:
        if not isinstance(v, int):
            raise RuntimeError(f"shared.toml: {where} must be an integer, not {v!r}")
        return v
    v = float(v)
    if not math.isfinite(v):
        raise RuntimeError(f"shared.toml: {where} is not finite")
    return v


def parse_shared(raw: Mapping[str, Any]) -> SharedTable:
    """Validate the parsed ``shared.toml`` (names, unique codes, types) into a SharedTable.

    Raises:
        RuntimeError: a missing section or key, a bad name, a duplicate code or value.
    """
    try:
        units: dict[str, str] = {}
        descs: dict[str, str] = {}

        def named(section: str) -> dict[str, Mapping[str, Any]]:
            rows = dict(raw[section])
            for name, row in rows.items():
                if not _C_NAME.match(name):
                    raise RuntimeError(f"shared.toml: [{section}.{name}]: not an upper-case C name")
                units[f"{section}.{name}"] = str(row.get("unit", ""))
                descs[f"{section}.{name}"] = str(row["desc"])
            return rows

        status = {n: _num(f"status.{n}", r["value"], int) for n, r in named("status").items()}
        if len(set(status.values())) != len(status) or min(status.values()) < 0:
            raise RuntimeError("shared.toml: status values must be unique and >= 0")
        errors = {
            n: ErrorDef(n, _num(f"error.{n}", r["code"], int), str(r["message"]), str(r["desc"]))
            for n, r in named("error").items()
        }
        codes = [e.code for e in errors.values()]
        if len(set(codes)) != len(codes) or not all(0 < c < 128 for c in codes):
            raise RuntimeError("shared.toml: error codes must be unique and in [1, 127]")
        can_reject = {}
        for reason, ename in dict(raw["can_reject"]).items():
            if ename not in errors:
                raise RuntimeError(f"shared.toml: can_reject.{reason}: no error {ename!r}")
            can_reject[str(reason)] = errors[ename].code
        lim_rows = named("limit")
        limits = {n: _num(f"limit.{n}", r["value"], int) for n, r in lim_rows.items()}
        if min(limits.values()) < 1:
            raise RuntimeError("shared.toml: limits must be positive")
        override = frozenset(n for n, r in lim_rows.items() if r.get("override", False))
        consts = {n: _num(f"const.{n}", r["value"], float) for n, r in named("const").items()}
        enums = {}
        for sec in ("sb_reject", "bf_mode", "pil_row", "pil_counter"):
            e = {n: _num(f"{sec}.{n}", r["value"], int) for n, r in named(sec).items()}
            if sorted(e.values()) != list(range(len(e))):
                raise RuntimeError(f"shared.toml: [{sec}] values must be 0..n-1")
            enums[sec] = e
        if len(enums["sb_reject"]) != limits.get("SB_N_REJECT"):
            raise RuntimeError("shared.toml: limit.SB_N_REJECT must count [sb_reject]")
        if len(enums["pil_row"]) > 58:  # DEBUG_FLOAT_ARRAY.data
            raise RuntimeError("shared.toml: [pil_row] has more than 58 values")
        if any(len(n) > 10 for n in enums["pil_counter"]):  # NAMED_VALUE_INT.name
            raise RuntimeError("shared.toml: a [pil_counter] name is longer than 10 characters")
        dronecan = {n: _num(f"dronecan.{n}", r["value"], int)
                    for n, r in named("dronecan").items()}
        link = {n: _num(f"link.{n}", r["value"], float) for n, r in named("link").items()}
        sin_rows = dict(raw["path"]["sinusoid"])
        if tuple(sin_rows) != _SINUSOID_KEYS:
            raise RuntimeError(f"shared.toml: [path.sinusoid] must give {_SINUSOID_KEYS} in order")
        sinusoid = {k: _num(f"path.sinusoid.{k}", r["value"], float) for k, r in sin_rows.items()}
        for k, r in sin_rows.items():
            units[f"path.sinusoid.{k}"] = str(r["unit"])
            descs[f"path.sinusoid.{k}"] = str(r["desc"])
        vf = []
        for name, r in dict(raw["vehicle"]).items():
            section, dot, key = str(r["from"]).partition(".")
            convert = r.get("convert")
            if not _FIELD_NAME.match(name) or not dot or convert not in (None, "radians"):
                raise RuntimeError(f"shared.toml: [vehicle] {name}: bad name, from or convert")
            vf.append(VehicleField(name, str(r["unit"]), section, key, convert, str(r["desc"])))
    except (KeyError, TypeError) as exc:
        raise RuntimeError(f"shared.toml: missing or malformed entry: {exc!r}") from exc
    ro = MappingProxyType
    return SharedTable(
        status=ro(status), errors=ro(errors), can_reject=ro(can_reject), limits=ro(limits),
        limit_override=override, consts=ro(consts), sb_reject=ro(enums["sb_reject"]),
        bf_mode=ro(enums["bf_mode"]), dronecan=ro(dronecan), link=ro(link),
        pil_row=ro(enums["pil_row"]), pil_counter=ro(enums["pil_counter"]), sinusoid=ro(sinusoid),
        vehicle_fields=tuple(vf), units=ro(units), descs=ro(descs),
    )


#: The shared table (autopilot/data/shared.toml), read once at import.
SHARED: SharedTable = parse_shared(
    tomllib.loads(resources.files("autopilot").joinpath("data/shared.toml").read_text())
)
#: Maximum number of fuzzy rules FZ_N_MF ** popcount(FZ_IN_MASK) (shared.toml limit.MAX_RULES).
MAX_RULES: int = SHARED.limits["MAX_RULES"]
#: Candidate fuzzy inputs (bits of FZ_IN_MASK; shared.toml limit.N_FUZZY_INPUTS).
N_FUZZY_INPUTS: int = SHARED.limits["N_FUZZY_INPUTS"]


def _check_structure(values: Mapping[str, float]) -> None:
    n_in = bin(int(values["FZ_IN_MASK"])).count("1")
    rules = int(values["FZ_N_MF"]) ** n_in
    if rules > MAX_RULES:
        raise ParamError(
            f"FZ_N_MF={int(values['FZ_N_MF'])} with {n_in} inputs gives {rules} rules, "
            f"more than {MAX_RULES}"
        )


def parse_assignment(items: Iterable[str]) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings (as given to ``--param``) into a dict.

    Raises:
        ParamError: on a malformed item, an unknown name or a value that is not a number.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParamError(f"--param expects NAME=VALUE, got {item!r}")
        key = name.strip().upper()
        if key not in PARAM_TABLE:
            raise ParamError(f"unknown parameter {name.strip()!r}")
        out[key] = PARAM_TABLE[key].check(value.strip())
    return out
