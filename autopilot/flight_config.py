"""The flight configuration: what the vehicle itself is configured with, as plain data (a frozen
dataclass), read from and written to TOML.

The law, the parameter preset and table, the vehicle model, the disturbance scale of the law's
model (39), the duration of a run, the fin servo's link and protocol, and bottom following's
altitude. The file's keys::

    controller = "saturated"          # backstepping | unsaturated | saturated
    preset = "field"                  # a preset of the parameter table: field (default), paper
    duration = 60.0                   # s (0: until the navigation source stops)
    rate = 100.0                      # optional: CTRL_RATE_HZ (also settable in [params])
    vehicle = "my_auv.toml"           # optional: vehicle file (default: REMUS 100, Table I)
    disturbance = 1.0                 # scale of (39); 0 = off
    servo = false                     # the fin is the CAN servo
    servo_protocol = "dbc"            # its protocol: dbc (fin_servo.dbc) or dronecan
                                      #   (ArrayCommand / Status / NodeStatus, docs/dronecan.md)
    altitude = 5.0                    # bottom following at this altitude [m]: SB_ENABLE = 1,
                                      #   SB_ALT_M = altitude
    model = "6dof"                    # the 3-D autopilot (issue 24: both fin pairs, the 6-DOF
                                      #   navigation); default "3dof", the vertical plane
    path = "lawnmower:4,100,50,20"    # with 6dof: the 3-D path (autopilot.path3d), default
                                      #   DEFAULT_PATH3D
    [params]                          # any row of autopilot/data/params.toml (over the preset)
    GUID_K1 = 2.0

A scenario file holds more than this (what a simulation has besides the vehicle): a class that
extends :class:`FlightConfig` with those keys and options is registered under the entry point
group :data:`EXTENSION_GROUP`; :func:`config_class` returns it where it is installed and
importable, so the autopilot process (``--scenario FILE``) reads, checks and refuses a whole
scenario file as the simulator does, and reads its own keys alone where it is not.

Bad values raise :class:`ScenarioError` (a ValueError) with one clear line naming the key: an
unknown key (top level, ``[params]``), a value of the wrong type or out of its bounds.
``duration`` is 0 or at least one control period (1 / ``rate``), at most 86400 s. ``altitude``
contradicting ``params.SB_ENABLE = 0`` or another ``params.SB_ALT_M`` is refused.
"""

from __future__ import annotations

import argparse
import functools
import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from types import MappingProxyType
from typing import Any, ClassVar

from .core import CONTROLLERS, controller_id
from .params import (
    DEFAULT_PRESET,
    PARAM_TABLE,
    PRESETS,
    ParamError,
    Params,
    parse_assignment,
    preset_values,
)

__all__ = ["FlightConfig", "ScenarioError", "add_flight_args", "flight_from_args",
           "config_class", "SERVO_PROTOCOLS", "MAX_DURATION_S", "EXTENSION_GROUP",
           "is_number", "type_ok", "toml_failure", "MODELS", "DEFAULT_PATH3D"]

#: The entry point group of the classes that extend FlightConfig (see the module doc).
EXTENSION_GROUP = "autopilot.flight_config"

#: The fin servo's CAN protocols: the project's DBC frames, DroneCAN (docs/dronecan.md).
SERVO_PROTOCOLS = ("dbc", "dronecan")

#: Longest duration of a run [s] (one day).
MAX_DURATION_S = 86400.0

#: What the vehicle flies (``model``): "3dof" the vertical plane (the paper's), "6dof" the 3-D
#: autopilot of issue 24 (both planes, both fin pairs, a 3-D path); a simulation's plant too
MODELS = ("3dof", "6dof")
#: The path of a 6-DOF configuration without one: four 100 m lines 50 m apart, 20 m turns
DEFAULT_PATH3D = "lawnmower:4,100,50,20"


class ScenarioError(ValueError):
    """A configuration value or file is invalid (one line, fit for ``prog: error: ...``)."""


def is_number(v: Any) -> bool:
    """A real number that is not a bool (TOML ``true`` is not 1) nor a string."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def type_ok(kind: str, v: Any) -> bool:
    """``v`` is of ``kind``: "number", "int" (a whole number), "bool", "string", "strings" (a
    string or a list of strings)."""
    if kind == "number":
        return is_number(v)
    if kind == "int":
        return is_number(v) and math.isfinite(v) and float(v).is_integer()
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "string":
        return isinstance(v, str)
    if kind == "strings":
        return isinstance(v, str) or (isinstance(v, (list, tuple))
                                      and all(isinstance(x, str) for x in v))
    raise AssertionError(kind)


def freeze(m: Mapping | None) -> Mapping:
    """A read-only copy of a table."""
    return MappingProxyType(dict(m or {}))


def toml_failure(exc: BaseException) -> str:
    """One line for an exception ``tomllib.loads`` raised on hostile input (issue #22 item 9):
    a RecursionError (arrays or inline tables nested thousands deep), a MemoryError, a
    ValueError or OverflowError of a value."""
    if isinstance(exc, RecursionError):
        return "not valid TOML: nested too deeply (arrays or tables within each other)"
    if isinstance(exc, MemoryError):
        return "not valid TOML: too large to parse"
    return f"not valid TOML: {type(exc).__name__}: {exc}"


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


@dataclass(frozen=True)
class FlightConfig:
    """What the vehicle flies with. Units: m, s. Validated on construction."""

    #: Keys of the file and the dataclass field each sets (in the file's order).
    KEYS: ClassVar[Mapping[str, str]] = MappingProxyType({
        "controller": "controller", "preset": "preset", "duration": "duration_s",
        "vehicle": "vehicle", "disturbance": "disturbance", "servo": "servo",
        "servo_protocol": "servo_protocol", "params": "params", "altitude": "altitude_m",
        "model": "model", "path": "path", "mission": "mission", "origin": "origin"})
    #: The fields that are plain numbers.
    NUMBERS: ClassVar[tuple[str, ...]] = ("duration_s", "disturbance")

    controller: str = "saturated"
    preset: str = DEFAULT_PRESET  # a preset of the parameter table (PRESETS); params go on top
    duration_s: float = 60.0
    params: Mapping[str, float] = field(default_factory=lambda: freeze({}))
    vehicle: str | None = None  # vehicle file; None: REMUS 100 (autopilot/data/remus100.toml)
    disturbance: float = 1.0  # scale of the disturbance (39) of the law's model
    servo: bool = False
    servo_protocol: str = "dbc"  # SERVO_PROTOCOLS
    #: bottom following at this altitude [m] (SB_ENABLE = 1, SB_ALT_M); None: off (the path)
    altitude_m: float | None = None
    #: "3dof" (the vertical plane) or "6dof" (the 3-D autopilot: both planes, both fin pairs)
    model: str = "3dof"
    #: the 3-D path (autopilot.path3d.parse_path3d: lawnmower:LEGS,LENGTH_M,SPACING_M,RADIUS_M
    #: or helix:RADIUS_M,TURNS[,GAMMA_DEG]); None with 6dof: DEFAULT_PATH3D
    path: str | None = None
    #: a mission file (QGC WPL 110 ``.waypoints``, or a QGroundControl ``.plan``) flown as the
    #: 3-D path (autopilot.mission_flight; 6dof); None: ``path``
    mission: str | None = None
    #: the local frame's geodetic origin (latitude, longitude [deg][, ellipsoid height m]);
    #: None: the mission's home (autopilot.mission_flight.mission_origin)
    origin: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        self._check_model()
        if self.controller not in CONTROLLERS:
            raise ScenarioError(f"unknown controller {self.controller!r}; choose one of "
                                f"{', '.join(CONTROLLERS)}")
        if not (isinstance(self.preset, str) and self.preset in PRESETS):
            raise ScenarioError(f"unknown preset {self.preset!r}; choose one of "
                                f"{', '.join(PRESETS)}")
        for key, attr in self.KEYS.items():  # named by the file's key (duration, not duration_s)
            v = getattr(self, attr)
            if attr in self.NUMBERS:
                if not is_number(v):
                    raise ScenarioError(f"{key} must be a number, got {v!r}")
                set_(self, attr, float(v))
        if not (math.isfinite(self.duration_s) and 0 <= self.duration_s <= MAX_DURATION_S):
            raise ScenarioError(f"duration must be 0 or in [one control period, "
                                f"{MAX_DURATION_S:g}] s, got {self.duration_s}")
        if not (math.isfinite(self.disturbance) and 0 <= self.disturbance <= 100):
            raise ScenarioError(f"disturbance must be in [0, 100], got {self.disturbance}")
        if not isinstance(self.servo, bool):
            raise ScenarioError(f"servo must be true or false, got {self.servo!r}")
        if not (isinstance(self.servo_protocol, str) and self.servo_protocol in SERVO_PROTOCOLS):
            raise ScenarioError(f"servo_protocol must be one of {', '.join(SERVO_PROTOCOLS)}, "
                                f"got {self.servo_protocol!r}")
        if self.vehicle is not None and not isinstance(self.vehicle, str):
            raise ScenarioError(f"vehicle must be a file name, got {self.vehicle!r}")
        if self.altitude_m is not None:
            if not is_number(self.altitude_m):
                raise ScenarioError(f"altitude must be a number [m], got {self.altitude_m!r}")
            d = PARAM_TABLE["SB_ALT_M"]
            alt = float(self.altitude_m)
            if not (math.isfinite(alt) and d.min <= alt <= d.max):
                raise ScenarioError(f"altitude must be in [{d.min:g}, {d.max:g}] m (SB_ALT_M), "
                                    f"got {self.altitude_m!r}")
            set_(self, "altitude_m", alt)
        if not isinstance(self.params, Mapping):
            raise ScenarioError(f"params must be a table, got {self.params!r}")
        for k, v in self.params.items():
            if not is_number(v):  # Params would take "2" or true as 2.0 / 1
                raise ScenarioError(f"params.{k} must be a number, got {v!r}")
        try:
            p = Params({**preset_values(self.preset), **self.params})  # the table's bounds
        except (ParamError, TypeError) as exc:
            raise ScenarioError(str(exc)) from None
        set_(self, "params", freeze({k.upper(): p[k.upper()] for k in self.params}))
        if self.altitude_m is not None:
            if self.params.get("SB_ENABLE", 1) != 1:
                raise ScenarioError(f"altitude {self.altitude_m:g} m turns bottom following on: "
                                    "params.SB_ENABLE = 0 contradicts it")
            if self.params.get("SB_ALT_M", self.altitude_m) != self.altitude_m:
                raise ScenarioError(f"altitude {self.altitude_m:g} m contradicts params.SB_ALT_M"
                                    f" = {self.params['SB_ALT_M']:g}")
        self._check_mission()
        h = p.derived.h
        if 0 < self.duration_s < h:
            raise ScenarioError(f"duration must be 0 or at least one control period "
                                f"(1 / rate = {h:g} s), at most {MAX_DURATION_S:g} s, got "
                                f"{self.duration_s:g}")

    def _check_model(self) -> None:
        """``model`` and ``path``. Raises ScenarioError with one line."""
        if self.model not in MODELS:
            raise ScenarioError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.path is not None:
            if not isinstance(self.path, str):
                raise ScenarioError(f"path must be a string, got {self.path!r}")
            if self.model != "6dof":
                raise ScenarioError(f"path {self.path!r} needs model = \"6dof\" (--model "
                                    "6dof): the 3-DOF plant flies the vertical plane only")
            from .path3d import Path3DError, parse_path3d

            try:
                parse_path3d(self.path)
            except Path3DError as exc:
                raise ScenarioError(str(exc)) from None

    def _check_mission(self) -> None:
        """``mission`` and ``origin``: the file is read and its flight built once here (every
        refusal one line). Raises ScenarioError."""
        set_ = object.__setattr__
        org = None
        if self.origin is not None:
            from .geodetic import make_origin

            v = self.origin
            if isinstance(v, str):
                v = v.split(",")
            try:
                nums = tuple(float(x) for x in v)
                if not 2 <= len(nums) <= 3:
                    raise ValueError(f"{len(nums)} numbers")
                org = make_origin(*nums)
            except (TypeError, ValueError) as exc:
                raise ScenarioError(f"origin must be LAT,LON[,ALT] (deg, deg, m): {exc}"
                                    ) from None
            set_(self, "origin", tuple(org))
        set_(self, "_mission_flight", None)
        if self.mission is None:
            return
        if not isinstance(self.mission, str):
            raise ScenarioError(f"mission must be a file name, got {self.mission!r}")
        if self.model != "6dof":
            raise ScenarioError("mission needs model = \"6dof\" (--model 6dof): a mission is "
                                "flown by the 3-D autopilot")
        if self.path is not None:
            raise ScenarioError("mission and path both given: the mission is the path")
        from .mission import MissionError
        from .mission_files import MissionFileError
        from .mission_flight import mission_flight, read_mission_file

        try:
            items = read_mission_file(self.mission)
            mf = mission_flight(items, org, Params({**preset_values(self.preset),
                                                     **self.params}))
        except (MissionFileError, MissionError) as exc:
            raise ScenarioError(f"mission {self.mission}: {exc}") from None
        if mf.altitude_m is not None:
            if self.altitude_m is not None and self.altitude_m != mf.altitude_m:
                raise ScenarioError(f"altitude {self.altitude_m:g} m contradicts the "
                                    f"mission's {mf.altitude_m:g} m above the seabed")
            if self.params.get("SB_ENABLE", 1) != 1:
                raise ScenarioError("the mission follows the seabed: params.SB_ENABLE = 0 "
                                    "contradicts it")
        elif self.altitude_m is not None:
            raise ScenarioError("the mission flies depths: --altitude contradicts it")
        set_(self, "_mission_flight", mf)

    def mission_flight(self):
        """The mission's flight (autopilot.mission_flight.MissionFlight), None without one."""
        return self._mission_flight

    def path3d(self):
        """The 3-D path of a 6-DOF configuration (autopilot.path3d; the mission's when there is
        one), its depth the paper's z0; None for a 3-DOF one."""
        if self.model != "6dof":
            return None
        if self._mission_flight is not None:
            return self._mission_flight.path
        from .path3d import parse_path3d

        return parse_path3d(self.path or DEFAULT_PATH3D)

    def mission_end_s(self) -> float:
        """The horizontal path parameter where the mission ends the dive [m] (the supervisor's
        MISSION_END); inf without a mission or when it does not end it."""
        return math.inf if self._mission_flight is None else self._mission_flight.end_s

    def __reduce__(self):  # picklable (a mapping proxy is not): rebuilt from its tables
        return (type(self).from_dict, (self.to_dict(),))

    # --- what the autopilot takes ---------------------------------------------------------
    def core_params(self) -> dict[str, float]:
        """The parameter overrides: the preset's values, the ``params`` over them, CTRL_TYPE
        set from the controller."""
        out = preset_values(self.preset)
        out.update(self.params)
        out["CTRL_TYPE"] = controller_id(self.controller)
        alt = self.altitude_m
        if self._mission_flight is not None and self._mission_flight.altitude_m is not None:
            alt = self._mission_flight.altitude_m
        if alt is not None:  # bottom following (SB_ENABLE), at this altitude
            out["SB_ENABLE"] = 1
            out["SB_ALT_M"] = alt
        return out

    def bottom_following(self) -> bool:
        """True when the core follows the seabed (SB_ENABLE = 1: ``altitude``, or the
        parameter itself)."""
        return bool(Params(self.core_params()).sb_enable)

    def rate_hz(self) -> float:
        return float(Params(self.core_params()).ctrl_rate_hz)

    def load_vehicle(self):
        """The vehicle model (autopilot.vehicle.Vehicle). Raises VehicleError."""
        from .vehicle import load_vehicle

        return load_vehicle(self.vehicle) if self.vehicle else load_vehicle()

    def replace(self, **changes: Any):
        return replace(self, **changes)

    # --- TOML ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, attr in self.KEYS.items():
            v = getattr(self, attr)
            if v is None:
                continue
            if isinstance(v, Mapping):
                if not v:
                    continue
                v = _plain(v)
            elif isinstance(v, tuple):
                v = list(v)
            out[key] = v
        if self.model == "3dof":  # a 2-D configuration's file is as before
            out.pop("model", None)
        return out

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def save(self, path: str | FsPath) -> FsPath:
        """Write the configuration as TOML (atomically). Returns the path."""
        p = FsPath(path)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(self.to_toml())
        tmp.replace(p)
        return p

    @classmethod
    def _resolve_paths(cls, kw: dict[str, Any], base_dir: FsPath) -> None:
        """Make the file names of ``kw`` relative to ``base_dir`` (the file's folder)."""
        for key in ("vehicle", "mission"):
            v = kw.get(key)
            if isinstance(v, str) and not FsPath(v).is_absolute():
                kw[key] = str((base_dir / v).resolve())

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], base_dir: FsPath | None = None):
        """From a file's tables. Unknown keys are refused. A relative file name is taken
        relative to ``base_dir`` (the file's folder). Raises ScenarioError."""
        kw: dict[str, Any] = {}
        if not isinstance(raw.get("params", {}), Mapping):
            raise ScenarioError("params must be a table")
        params = dict(raw.get("params", {}))
        for key, val in raw.items():
            if key == "rate":
                if not is_number(val):
                    raise ScenarioError(f"rate must be a number [Hz], got {val!r}")
                params["CTRL_RATE_HZ"] = val
                continue
            if key not in cls.KEYS:
                raise ScenarioError(f"unknown key {key!r} (one of {', '.join(sorted(cls.KEYS))}, "
                                    "rate)")
            if key != "params":
                kw[cls.KEYS[key]] = val
        kw["params"] = params
        if base_dir is not None:
            cls._resolve_paths(kw, base_dir)
        return cls(**kw)

    @classmethod
    def load(cls, path: str | FsPath):
        """Read a file. Raises ScenarioError (unreadable, not TOML, an unknown key, a value of
        the wrong type or out of bounds): ``scenario file: <key's problem> (in FILE)``."""
        p = FsPath(path)
        try:
            raw = tomllib.loads(p.read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ScenarioError(f"cannot read scenario file {p}: {why}") from None
        except (RecursionError, MemoryError, ValueError, OverflowError) as exc:  # hostile input
            raise ScenarioError(f"cannot read scenario file {p}: {toml_failure(exc)}") from None
        try:
            return cls.from_dict(raw, p.parent)
        except (ScenarioError, TypeError) as exc:
            raise ScenarioError(f"scenario file: {exc} (in {p})") from None

    # --- the command line ---------------------------------------------------------------------
    @classmethod
    def add_args(cls, p: argparse.ArgumentParser) -> None:
        """The options of the configuration. Each defaults to the file's value
        (``--scenario``), else the default."""
        p.add_argument("--scenario", default=None, metavar="FILE",
                       help="TOML scenario file; options given explicitly win")
        p.add_argument("--controller", default=None, help=f"one of {', '.join(CONTROLLERS)}")
        p.add_argument("--preset", default=None,
                       help=f"parameter preset, one of {', '.join(PRESETS)} (default "
                            f"{DEFAULT_PRESET}; --param values go on top)")
        cls._add_state_args(p)
        p.add_argument("--duration", type=float, default=None, help="simulated seconds (60)")
        p.add_argument("--rate", type=float, default=None, help="control rate [Hz] (CTRL_RATE_HZ)")
        p.add_argument("--vehicle", default=None, help="vehicle coefficient file (TOML)")
        p.add_argument(
            "--param", action="append", default=[], metavar="NAME=VALUE",
            help="set a parameter of the table (repeatable), e.g. --param GUID_K1=2.0",
        )
        p.add_argument("--disturbance", type=float, default=None, help="scale of (39); 0 = off")
        cls._add_model_args(p)
        p.add_argument("--servo", action="store_true", default=None,
                       help="the fin is the CAN servo: its model and the protocol's 0.01 deg "
                       "grid (in process for auv-sim; auv-servo on CAN for auv-sil)")
        p.add_argument("--servo-protocol", default=None, choices=SERVO_PROTOCOLS,
                       help="with --servo: the servo's protocol, dbc (fin_servo.dbc, default) or "
                       "dronecan (ArrayCommand / Status / NodeStatus, docs/dronecan.md)")
        cls._add_more_args(p)
        p.add_argument("--altitude", type=float, default=None, metavar="M",
                       help="follow the seabed at this altitude [m] (SB_ENABLE=1, SB_ALT_M=M); "
                       "without it the known path is flown")
        g3 = p.add_argument_group("3-D (keys model, path; issue 24)")
        g3.add_argument("--model", default=None, choices=MODELS,
                        help="3dof (the paper's vertical plane; default) or 6dof (the 3-D "
                        "autopilot: both planes, rudder and elevator pairs)")
        g3.add_argument("--path", default=None, metavar="lawnmower:LEGS,LENGTH_M,SPACING_M,"
                        "RADIUS_M", help="the 3-D path (6dof): the first leg along +x from the "
                        "origin, the next alternating, joined by turns of that radius; or "
                        "helix:RADIUS_M,TURNS[,GAMMA_DEG]. Default " + DEFAULT_PATH3D)
        g3.add_argument("--mission", default=None, metavar="FILE",
                        help="fly a mission (6dof): a QGC WPL 110 .waypoints file (MAVProxy's "
                        "wp save) or a QGroundControl .plan (tools/plan_to_wpl.py drops the "
                        "items the autopilot does not fly); docs/missions.md")
        g3.add_argument("--origin", default=None, metavar="LAT,LON[,ALT]",
                        help="the local frame's geodetic origin [deg, deg, m] (default: the "
                        "mission's home)")
        cls._add_3d_args(g3)

    @classmethod
    def _add_state_args(cls, p: argparse.ArgumentParser) -> None:
        """Options an extension adds after --preset."""

    @classmethod
    def _add_model_args(cls, p: argparse.ArgumentParser) -> None:
        """Options an extension adds after --disturbance."""

    @classmethod
    def _add_more_args(cls, p: argparse.ArgumentParser) -> None:
        """Options an extension adds after --servo-protocol."""

    @classmethod
    def _add_3d_args(cls, g) -> None:
        """Options an extension adds to the 3-D group (after --path)."""

    @classmethod
    def _changes(cls, a: argparse.Namespace, base) -> dict[str, Any]:
        """The fields the options given explicitly set over ``base``. Raises ScenarioError."""
        ch: dict[str, Any] = {}
        if a.controller is not None:
            ch["controller"] = a.controller
        if getattr(a, "preset", None) is not None:
            ch["preset"] = a.preset
        if a.duration is not None:
            ch["duration_s"] = a.duration
        if a.vehicle is not None:
            ch["vehicle"] = str(FsPath(a.vehicle).resolve())
        if getattr(a, "disturbance", None) is not None:
            ch["disturbance"] = a.disturbance
        if getattr(a, "servo", None):
            ch["servo"] = True
        if getattr(a, "servo_protocol", None) is not None:
            ch["servo_protocol"] = a.servo_protocol
        if getattr(a, "altitude", None) is not None:
            ch["altitude_m"] = a.altitude
        for opt in ("model", "path", "origin"):
            if getattr(a, opt, None) is not None:
                ch[opt] = getattr(a, opt)
        if getattr(a, "mission", None) is not None:
            ch["mission"] = str(FsPath(a.mission).resolve())
        params = dict(base.params)
        try:
            params.update(parse_assignment(list(a.param)))
            if a.rate is not None:
                params.update(parse_assignment([f"CTRL_RATE_HZ={a.rate}"]))
        except ParamError as exc:
            raise ScenarioError(str(exc)) from None
        ch["params"] = params
        return ch

    @classmethod
    def from_args(cls, a: argparse.Namespace, base: FlightConfig | None = None):
        """The configuration of the command line: the ``--scenario`` file (or ``base``, or the
        defaults) with the options given explicitly applied on top. Raises ScenarioError."""
        if getattr(a, "scenario", None):
            sc = cls.load(a.scenario)
        elif base is None:
            sc = cls()
        elif isinstance(base, cls):
            sc = base
        else:  # the flight part of a smaller class: the rest at its defaults
            sc = cls.from_dict(base.to_dict())
        return sc.replace(**cls._changes(a, sc))


@functools.cache
def config_class() -> type[FlightConfig]:
    """The fullest configuration class installed: the one registered under EXTENSION_GROUP
    (the simulator's scenario) where it imports, else FlightConfig."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=EXTENSION_GROUP):
        try:
            cls = ep.load()
        except ImportError:  # not installed with the flight software, or blocked
            continue
        if isinstance(cls, type) and issubclass(cls, FlightConfig):
            return cls
    return FlightConfig


def add_flight_args(p: argparse.ArgumentParser) -> None:
    """The options of :func:`config_class` (auv-autopilot)."""
    config_class().add_args(p)


def flight_from_args(a: argparse.Namespace, base: FlightConfig | None = None) -> FlightConfig:
    """The configuration of the command line, of :func:`config_class` (a FlightConfig: the
    autopilot reads its fields alone). Raises ScenarioError."""
    return config_class().from_args(a, base)
