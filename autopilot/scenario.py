"""The scenario: what one run is, as plain data (a frozen dataclass), read from and written to TOML.

Every process of a run gets the same file (``--scenario FILE``): ``auv-sil`` writes
``DIR/scenario.toml`` and hands it to ``auv-autopilot``, ``auv-plant`` and ``auv-servo``; each
takes what concerns it (the autopilot: controller, parameters, vehicle model, duration; the
plant: the initial state, disturbance, sensors, fin; the harness: the ``[faults]`` table). The
file's keys::

    controller = "saturated"          # backstepping | unsaturated | saturated
    preset = "field"                  # a preset of the parameter table: field (default), paper
    initial = [-4.0, 15.0, 0.0]       # x [m], z [m, down], theta [rad]
    duration = 60.0                   # s of simulated time (0: until the plant stops; autopilot)
    rate = 100.0                      # optional: CTRL_RATE_HZ (also settable in [params])
    vehicle = "my_auv.toml"           # optional: vehicle file (default: REMUS 100, Table I)
    disturbance = 1.0                 # scale of (39); 0 = off
    fin_limit = true                  # false: the ideal fin (no mechanical limit)
    sensor_noise = 0.0                # scale of the typical navigation noise; sensor_seed = 0
    sensor_noise_model = "gauss-markov"   # or "white" (sim_plant.sensors)
    fin_rate_limit = inf              # servo slew limit [deg/s]
    servo = false                     # the fin is the CAN servo
    servo_protocol = "dbc"            # its protocol: dbc (fin_servo.dbc) or dronecan
                                      #   (ArrayCommand / Status / NodeStatus, docs/dronecan.md)
    seabed = "paper"                  # the simulated seabed: paper, flat, slopeN (N deg), ridge,
                                      #   step, rough, or a CSV file "x,depth" (sim_plant.seabed);
                                      #   the plant's collisions and range sensors
    seabed_seed = 0                   # the seed of "rough"
    altitude = 5.0                    # bottom following at this altitude [m]: SB_ENABLE = 1,
                                      #   SB_ALT_M = altitude (without it, a seabed is flown
                                      #   on the known path: today's mode, for comparison)
    [params]                          # any row of autopilot/data/params.toml (over the preset)
    GUID_K1 = 2.0
    [ranges]                          # the simulated range sensors (sim_plant.rangers)
    model = "ardusub"                 # ideal (default: exact), ardusub (0.1 m noise, 0.2
                                      #   outliers/s of N(5, 2) m), altimeter (0.1 m noise);
                                      #   the keys below go on top of the model's values
    noise = 0.1                       # m, Gaussian noise sd of every range
    outliers = 0.2                    # Hz, Poisson rate of additive outliers per beam ...
    outlier_mean = 5.0                #   ... of N(outlier_mean, outlier_sd) m
    outlier_sd = 2.0
    dropout = 0.0                     # probability of no return
    latency = 0.0                     # s from measurement to delivery
    rate_alt = 10.0                   # Hz, the altimeter (at most the control rate)
    rate_dvl = 5.0                    # Hz, the 4 DVL beams
    seed = 0                          # of the sensors' noise
    lost = [[20.0, 25.0]]             # windows [t0, t1) [s] without any return
    [faults]                          # the SIL harness's fault injection (docs/faults.md)

On the command line, the options of :func:`add_scenario_args` override the file's values.
Bad values raise :class:`ScenarioError` (a ValueError) with one clear line naming the key: an
unknown key (top level, ``[params]``, ``[faults]`` and its ``kill`` tables), a value of the wrong
type (a string for a number, a number for a flag, a table for a list, ...) or out of its bounds.
``duration`` is 0 (the autopilot: until the plant stops) or at least one control period
(1 / ``rate``), at most 86400 s. ``altitude`` contradicting ``params.SB_ENABLE = 0`` or another
``params.SB_ALT_M`` is refused; the seabed's name or file is checked by the simulator that
makes it (``sim_plant.cli.spec_from_scenario``: the autopilot process needs no seabed, the real
vehicle has one), and so is a seabed missing where the simulated sensors need one. The ``[faults]`` values are checked for their type here and for
their range by the SIL harness that applies them (``sim_plant.harness``).
"""

from __future__ import annotations

import argparse
import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from types import MappingProxyType
from typing import Any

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

__all__ = ["Scenario", "ScenarioError", "add_scenario_args", "scenario_from_args",
           "parse_initial", "SENSOR_NOISE_MODELS", "SERVO_PROTOCOLS", "RANGE_KEYS", "RANGE_MODELS", "parse_window"]

#: Keys of a scenario file and the dataclass field each sets.
_KEYS = {"controller": "controller", "preset": "preset", "initial": "initial", "duration": "duration_s",
         "vehicle": "vehicle", "disturbance": "disturbance", "fin_limit": "fin_limit",
         "sensor_noise": "sensor_noise", "sensor_seed": "sensor_seed",
         "sensor_noise_model": "sensor_noise_model",
         "fin_rate_limit": "fin_rate_limit_deg_s", "servo": "servo",
         "servo_protocol": "servo_protocol", "params": "params",
         "faults": "faults", "seabed": "seabed", "seabed_seed": "seabed_seed",
         "altitude": "altitude_m", "ranges": "ranges"}
#: The fields that are plain numbers.
_NUMBERS = ("duration_s", "disturbance", "sensor_noise", "fin_rate_limit_deg_s")


#: The fin servo's CAN protocols: the project's DBC frames, DroneCAN (docs/dronecan.md).
SERVO_PROTOCOLS = ("dbc", "dronecan")

#: The sensor noise models of the simulated plant (sim_plant.sensors): first-order Gauss-Markov
#: (band-limited, the default) or white.
SENSOR_NOISE_MODELS = ("gauss-markov", "white")

#: Longest duration of a run [s] (one day of simulated time).
MAX_DURATION_S = 86400.0

#: Keys of the ``[faults]`` table (docs/faults.md) and the type each takes: "number", "window"
#: (a list of 2 numbers T0, T1 [s]), "freeze" (a number or a list of 1-2 numbers), "int",
#: "bool", "strings" (a string or a list of strings), "kills" (a table or a list of tables of
#: :data:`KILL_KEYS`). The same names as ``sim_plant.plant_node.FAULT_KEYS`` (a test checks).
FAULT_TYPES: Mapping[str, str] = MappingProxyType({
    "udp_drop": "number", "udp_dup": "number", "udp_corrupt": "number",
    "udp_delay_ms": "number", "udp_delay_share": "number", "udp_window": "window",
    "can_drop": "number", "can_dup": "number", "can_corrupt": "number", "can_window": "window",
    "fault_seed": "int", "seed": "int", "resend": "number", "sensor_freeze": "freeze",
    "nan_window": "window", "servo_fault": "strings", "servo_report_faults": "bool",
    "kill": "kills"})

#: Keys of one ``kill`` table of ``[faults]`` and their types.
KILL_KEYS: Mapping[str, str] = MappingProxyType({
    "process": "string", "at_s": "number", "at_wall_s": "number", "restart_after_s": "number"})

_EXPECTED = {"number": "a number", "window": "a list of 2 numbers T0, T1 [s]",
             "freeze": "a number T0 or a list of 1-2 numbers T0, T1 [s]",
             "int": "an integer", "bool": "true or false",
             "strings": "a string or a list of strings", "string": "a string",
             "kills": "a table or a list of tables"}


#: The range sensor models (presets of sim_plant.rangers.RangeSensorModel): ideal (exact
#: ranges, the model's defaults), ardusub (ARDUSUB_OUTLIERS), altimeter (ALTIMETER_NOISE).
RANGE_MODELS = ("ideal", "ardusub", "altimeter")

#: Keys of the ``[ranges]`` table: (type, check, the option, what it is). Types as FAULT_TYPES
#: plus "windows" (a list of [t0, t1] pairs) and "model" (one of RANGE_MODELS).
RANGE_KEYS: Mapping[str, tuple[str, str, str]] = MappingProxyType({
    "model": ("model", "", "--range-model"),
    "noise": ("number", ">=0", "--range-noise"),
    "outliers": ("number", ">=0", "--range-outliers"),
    "outlier_mean": ("number", "finite", "--range-outlier-mean"),
    "outlier_sd": ("number", ">=0", "--range-outlier-sd"),
    "dropout": ("number", "[0,1]", "--range-dropout"),
    "latency": ("number", ">=0", "--range-latency"),
    "rate_alt": ("number", ">0", "--range-rate-alt"),
    "rate_dvl": ("number", ">0", "--range-rate-dvl"),
    "seed": ("int", ">=0", "--range-seed"),
    "lost": ("windows", "", "--range-lost"),
    "altimeter": ("bool", "", "--range-no-altimeter"),
    "dvl_altitude": ("bool", "", "--range-no-dvl-altitude"),
})
#: The largest value of a [ranges] number (m, Hz, s): beyond it is a typo, not a sensor.
_RANGE_MAX = 1e4


def _check_ranges(ranges: Mapping[str, Any], rate_hz: float) -> dict[str, Any]:
    """The ``[ranges]`` table checked (keys, types, bounds; the sensor rates at most the
    control rate ``rate_hz``), as plain values. Raises ScenarioError naming ``ranges.KEY``."""
    out: dict[str, Any] = {}
    for key, val in ranges.items():
        spec = RANGE_KEYS.get(key)
        if spec is None:
            raise ScenarioError(f"unknown key ranges.{key} (one of {', '.join(RANGE_KEYS)})")
        kind, bound, opt = spec
        name = f"ranges.{key} ({opt})"
        if kind == "model":
            if not (isinstance(val, str) and val in RANGE_MODELS):
                raise ScenarioError(f"{name} must be one of {', '.join(RANGE_MODELS)}, got "
                                    f"{val!r}")
            out[key] = val
        elif kind == "windows":
            if not isinstance(val, (list, tuple)):
                raise ScenarioError(f"{name} must be a list of windows [t0, t1] [s], got {val!r}")
            wins = []
            for w in val:
                if not (isinstance(w, (list, tuple)) and len(w) == 2
                        and all(_is_number(x) for x in w)):
                    raise ScenarioError(f"{name} has a bad window {w!r}: expected [t0, t1] [s]")
                t0, t1 = float(w[0]), float(w[1])
                if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1):
                    raise ScenarioError(f"{name} window {w!r} needs finite 0 <= t0 < t1 [s]")
                wins.append([t0, t1])
            out[key] = wins
        elif kind == "bool":
            if not isinstance(val, bool):
                raise ScenarioError(f"{name} must be true or false, got {val!r}")
            out[key] = val
        elif kind == "int":
            if not (_type_ok("int", val) and 0 <= val < 2**63):
                raise ScenarioError(f"{name} must be an integer in [0, 2**63), got {val!r}")
            out[key] = int(val)
        else:
            if not _is_number(val):
                raise ScenarioError(f"{name} must be a number, got {val!r}")
            v = float(val)
            ok = math.isfinite(v) and abs(v) <= _RANGE_MAX and {
                ">=0": v >= 0, ">0": v > 0, "[0,1]": 0 <= v <= 1, "finite": True}[bound]
            if not ok:
                what = {">=0": f"in [0, {_RANGE_MAX:g}]", ">0": f"in (0, {_RANGE_MAX:g}]",
                        "[0,1]": "a probability in [0, 1]",
                        "finite": f"in [-{_RANGE_MAX:g}, {_RANGE_MAX:g}]"}[bound]
                raise ScenarioError(f"{name} must be {what}, got {val!r}")
            if key in ("rate_alt", "rate_dvl") and v > rate_hz * (1 + 1e-9):
                raise ScenarioError(f"{name} = {v:g} Hz is above the control rate {rate_hz:g} Hz")
            out[key] = v
    return out


class ScenarioError(ValueError):
    """A scenario value or file is invalid (one line, fit for ``prog: error: ...``)."""


def _is_number(v: Any) -> bool:
    """A real number that is not a bool (TOML ``true`` is not 1) nor a string."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _type_ok(kind: str, v: Any) -> bool:
    if kind == "number":
        return _is_number(v)
    if kind == "int":
        return _is_number(v) and math.isfinite(v) and float(v).is_integer()
    if kind == "bool":
        return isinstance(v, bool)
    if kind == "string":
        return isinstance(v, str)
    if kind == "strings":
        return isinstance(v, str) or (isinstance(v, (list, tuple))
                                      and all(isinstance(x, str) for x in v))
    if kind == "window":
        return isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_number(x) for x in v)
    if kind == "freeze":
        return _is_number(v) or (isinstance(v, (list, tuple)) and 1 <= len(v) <= 2
                                 and all(_is_number(x) for x in v))
    raise AssertionError(kind)


def check_faults(faults: Mapping[str, Any]) -> None:
    """Check the keys and the value types of a ``[faults]`` table (the ranges are the harness's
    to check). Raises ScenarioError naming the key (``faults.KEY``, ``faults.kill[i].KEY``)."""
    for key, val in faults.items():
        kind = FAULT_TYPES.get(key)
        if kind is None:
            raise ScenarioError(f"unknown key faults.{key} (one of {', '.join(FAULT_TYPES)})")
        if kind != "kills":
            if not _type_ok(kind, val):
                raise ScenarioError(f"faults.{key} has a bad value {val!r}: expected "
                                    f"{_EXPECTED[kind]}")
            continue
        tables = val if isinstance(val, (list, tuple)) else [val]
        for i, t in enumerate(tables):
            if not isinstance(t, Mapping):
                raise ScenarioError(f"faults.{key} has a bad value {val!r}: expected "
                                    f"{_EXPECTED[kind]}")
            for k, v in t.items():
                if k not in KILL_KEYS:
                    raise ScenarioError(f"unknown key faults.kill[{i}].{k} (one of "
                                        f"{', '.join(KILL_KEYS)})")
                if not _type_ok(KILL_KEYS[k], v):
                    raise ScenarioError(f"faults.kill[{i}].{k} has a bad value {v!r}: expected "
                                        f"{_EXPECTED[KILL_KEYS[k]]}")


def _freeze(m: Mapping | None) -> Mapping:
    return MappingProxyType(dict(m or {}))


@dataclass(frozen=True)
class Scenario:
    """One run. Units: m, rad, s, deg/s for the slew limit. Validated on construction."""

    controller: str = "saturated"
    preset: str = DEFAULT_PRESET  # a preset of the parameter table (PRESETS); params go on top
    initial: tuple[float, float, float] = (-4.0, 15.0, 0.0)  # x, z, theta: Case I
    duration_s: float = 60.0
    params: Mapping[str, float] = field(default_factory=lambda: _freeze({}))
    vehicle: str | None = None  # vehicle file; None: REMUS 100 (autopilot/data/remus100.toml)
    disturbance: float = 1.0
    fin_limit: bool = True
    sensor_noise: float = 0.0
    sensor_seed: int = 0
    sensor_noise_model: str = "gauss-markov"  # SENSOR_NOISE_MODELS
    fin_rate_limit_deg_s: float = math.inf
    servo: bool = False
    servo_protocol: str = "dbc"  # SERVO_PROTOCOLS
    faults: Mapping[str, Any] = field(default_factory=lambda: _freeze({}))
    #: the simulated seabed (sim_plant.seabed.make_seabed: a name or a CSV file); None: none
    seabed: str | None = None
    seabed_seed: int = 0  # the seed of the "rough" seabed
    #: bottom following at this altitude [m] (SB_ENABLE = 1, SB_ALT_M); None: off (the path)
    altitude_m: float | None = None
    #: the simulated range sensors (RANGE_KEYS; sim_plant.cli makes the model)
    ranges: Mapping[str, Any] = field(default_factory=lambda: _freeze({}))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.controller not in CONTROLLERS:
            raise ScenarioError(f"unknown controller {self.controller!r}; choose one of "
                                f"{', '.join(CONTROLLERS)}")
        if not (isinstance(self.preset, str) and self.preset in PRESETS):
            raise ScenarioError(f"unknown preset {self.preset!r}; choose one of "
                                f"{', '.join(PRESETS)}")
        if not (isinstance(self.initial, (list, tuple)) and all(_is_number(v)
                                                                for v in self.initial)):
            raise ScenarioError(f"initial must be 3 numbers x, z, theta, got {self.initial!r}")
        init = tuple(float(v) for v in self.initial)
        if len(init) != 3 or not all(math.isfinite(v) for v in init):
            raise ScenarioError(f"initial must be 3 finite numbers x, z, theta, got "
                                f"{self.initial!r}")
        set_(self, "initial", init)
        for key, attr in _KEYS.items():  # named by the file's key (duration, not duration_s)
            v = getattr(self, attr)
            if attr in _NUMBERS:
                if not _is_number(v):
                    raise ScenarioError(f"{key} must be a number, got {v!r}")
                set_(self, attr, float(v))
        if not (math.isfinite(self.duration_s) and 0 <= self.duration_s <= MAX_DURATION_S):
            raise ScenarioError(f"duration must be 0 or in [one control period, "
                                f"{MAX_DURATION_S:g}] s, got {self.duration_s}")
        if not (math.isfinite(self.disturbance) and 0 <= self.disturbance <= 100):
            raise ScenarioError(f"disturbance must be in [0, 100], got {self.disturbance}")
        if not (math.isfinite(self.sensor_noise) and 0 <= self.sensor_noise <= 100):
            raise ScenarioError(f"sensor_noise must be in [0, 100], got {self.sensor_noise}")
        if not (self.fin_rate_limit_deg_s > 0):  # inf: no limit; nan refused
            raise ScenarioError(f"fin_rate_limit must be positive [deg/s], got "
                                f"{self.fin_rate_limit_deg_s}")
        if isinstance(self.sensor_seed, bool) or not isinstance(self.sensor_seed, int):
            raise ScenarioError(f"sensor_seed must be an integer, got {self.sensor_seed!r}")
        if not 0 <= self.sensor_seed < 2**63:
            raise ScenarioError(f"sensor_seed must be in [0, 2**63), got {self.sensor_seed}")
        if not (isinstance(self.sensor_noise_model, str)
                and self.sensor_noise_model in SENSOR_NOISE_MODELS):
            raise ScenarioError(f"sensor_noise_model must be one of "
                                f"{', '.join(SENSOR_NOISE_MODELS)}, got "
                                f"{self.sensor_noise_model!r}")
        for k in ("fin_limit", "servo"):
            if not isinstance(getattr(self, k), bool):
                raise ScenarioError(f"{k} must be true or false, got {getattr(self, k)!r}")
        if not (isinstance(self.servo_protocol, str) and self.servo_protocol in SERVO_PROTOCOLS):
            raise ScenarioError(f"servo_protocol must be one of {', '.join(SERVO_PROTOCOLS)}, "
                                f"got {self.servo_protocol!r}")
        if self.vehicle is not None and not isinstance(self.vehicle, str):
            raise ScenarioError(f"vehicle must be a file name, got {self.vehicle!r}")
        if self.seabed is not None and not (isinstance(self.seabed, str) and self.seabed.strip()):
            raise ScenarioError(f"seabed must be a seabed name or a CSV file name, got "
                                f"{self.seabed!r}")
        if isinstance(self.seabed_seed, bool) or not isinstance(self.seabed_seed, int) or \
                not 0 <= self.seabed_seed < 2**63:
            raise ScenarioError(f"seabed_seed must be an integer in [0, 2**63), got "
                                f"{self.seabed_seed!r}")
        if self.altitude_m is not None:
            if not _is_number(self.altitude_m):
                raise ScenarioError(f"altitude must be a number [m], got {self.altitude_m!r}")
            d = PARAM_TABLE["SB_ALT_M"]
            alt = float(self.altitude_m)
            if not (math.isfinite(alt) and d.min <= alt <= d.max):
                raise ScenarioError(f"altitude must be in [{d.min:g}, {d.max:g}] m (SB_ALT_M), "
                                    f"got {self.altitude_m!r}")
            set_(self, "altitude_m", alt)
        for key in ("params", "faults", "ranges"):
            if not isinstance(getattr(self, key), Mapping):
                raise ScenarioError(f"{key} must be a table, got {getattr(self, key)!r}")
        for k, v in self.params.items():
            if not _is_number(v):  # Params would take "2" or true as 2.0 / 1
                raise ScenarioError(f"params.{k} must be a number, got {v!r}")
        try:
            p = Params({**preset_values(self.preset), **self.params})  # the table's bounds
        except (ParamError, TypeError) as exc:
            raise ScenarioError(str(exc)) from None
        set_(self, "params", _freeze({k.upper(): p[k.upper()] for k in self.params}))
        if self.altitude_m is not None:
            if self.params.get("SB_ENABLE", 1) != 1:
                raise ScenarioError(f"altitude {self.altitude_m:g} m turns bottom following on: "
                                    "params.SB_ENABLE = 0 contradicts it")
            if self.params.get("SB_ALT_M", self.altitude_m) != self.altitude_m:
                raise ScenarioError(f"altitude {self.altitude_m:g} m contradicts params.SB_ALT_M"
                                    f" = {self.params['SB_ALT_M']:g}")
        h = 1.0 / float(p.ctrl_rate_hz)
        if 0 < self.duration_s < h:
            raise ScenarioError(f"duration must be 0 or at least one control period "
                                f"(1 / rate = {h:g} s), at most {MAX_DURATION_S:g} s, got "
                                f"{self.duration_s:g}")
        check_faults(self.faults)
        set_(self, "faults", _freeze(self.faults))
        set_(self, "ranges", _freeze(_check_ranges(self.ranges, float(p.ctrl_rate_hz))))

    def __reduce__(self):  # picklable (a mapping proxy is not): rebuilt from its tables
        return (Scenario.from_dict, (self.to_dict(),))

    # --- what the processes take ----------------------------------------------------------
    def core_params(self) -> dict[str, float]:
        """The parameter overrides: the preset's values, the scenario's ``params`` over them,
        CTRL_TYPE set from the controller."""
        out = preset_values(self.preset)
        out.update(self.params)
        out["CTRL_TYPE"] = controller_id(self.controller)
        if self.altitude_m is not None:  # bottom following (SB_ENABLE), at this altitude
            out["SB_ENABLE"] = 1
            out["SB_ALT_M"] = self.altitude_m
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

    def replace(self, **changes: Any) -> Scenario:
        return replace(self, **changes)

    # --- TOML ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, attr in _KEYS.items():
            v = getattr(self, attr)
            if v is None or (key == "seabed_seed" and v == 0):
                continue
            if isinstance(v, Mapping):
                if not v:
                    continue
                v = _plain(v)
            elif isinstance(v, tuple):
                v = list(v)
            out[key] = v
        return out

    def to_toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def save(self, path: str | FsPath) -> FsPath:
        """Write the scenario as TOML (atomically). Returns the path."""
        p = FsPath(path)
        tmp = p.with_name(p.name + ".tmp")
        tmp.write_text(self.to_toml())
        tmp.replace(p)
        return p

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], base_dir: FsPath | None = None) -> Scenario:
        """From a file's tables. Unknown keys are refused. A relative vehicle path is taken
        relative to ``base_dir`` (the scenario file's folder). Raises ScenarioError."""
        kw: dict[str, Any] = {}
        if not isinstance(raw.get("params", {}), Mapping):
            raise ScenarioError("params must be a table")
        params = dict(raw.get("params", {}))
        for key, val in raw.items():
            if key == "rate":
                if not _is_number(val):
                    raise ScenarioError(f"rate must be a number [Hz], got {val!r}")
                params["CTRL_RATE_HZ"] = val
                continue
            if key not in _KEYS:
                raise ScenarioError(f"unknown key {key!r} (one of {', '.join(sorted(_KEYS))}, "
                                    "rate)")
            if key != "params":
                kw[_KEYS[key]] = val
        kw["params"] = params
        v = kw.get("vehicle")
        if isinstance(v, str) and base_dir is not None and not FsPath(v).is_absolute():
            kw["vehicle"] = str((base_dir / v).resolve())
        v = kw.get("seabed")  # a CSV file next to the scenario file (a name stays a name)
        if isinstance(v, str) and base_dir is not None and not FsPath(v).is_absolute() and \
                (base_dir / v).is_file():
            kw["seabed"] = str((base_dir / v).resolve())
        return cls(**kw)

    @classmethod
    def load(cls, path: str | FsPath) -> Scenario:
        """Read a scenario file. Raises ScenarioError (unreadable, not TOML, an unknown key, a
        value of the wrong type or out of bounds): ``scenario file: <key's problem> (in FILE)``."""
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


def parse_initial(text: str) -> tuple[float, float, float]:
    """Parse ``x,z,theta`` [m, m, rad]. Raises ScenarioError on anything but three finite
    numbers."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ScenarioError(f"--initial expects x,z,theta (3 numbers), got {text!r}")
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise ScenarioError(f"--initial expects numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise ScenarioError(f"--initial values must be finite, got {text!r}")
    return vals  # type: ignore[return-value]


def parse_window(text: str, option: str = "--range-lost") -> list[float]:
    """Parse ``T0,T1`` [s] (finite, 0 <= T0 < T1). Raises ScenarioError."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals) or not 0 <= vals[0] < vals[1]:
        raise ScenarioError(f"{option} expects T0,T1 [s] with 0 <= T0 < T1, got {text!r}")
    return vals


#: the [ranges] options of add_scenario_args: (dest, key)
_RANGE_OPTS = tuple((opt[2:].replace("-", "_"), key) for key, (_k, _b, opt) in RANGE_KEYS.items())


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The options that define a scenario (auv-sim, auv-autopilot, auv-plant, auv-sil). Each
    defaults to the scenario file's value (``--scenario``), else the Scenario default."""
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="TOML scenario file (autopilot.scenario); options given explicitly win")
    p.add_argument("--controller", default=None, help=f"one of {', '.join(CONTROLLERS)}")
    p.add_argument("--preset", default=None,
                   help=f"parameter preset, one of {', '.join(PRESETS)} (default "
                        f"{DEFAULT_PRESET}; --param values go on top)")
    p.add_argument("--initial", default=None, help="x,z,theta [m,m,rad]; Case I: -4,15,0")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (60)")
    p.add_argument("--rate", type=float, default=None, help="control rate [Hz] (CTRL_RATE_HZ)")
    p.add_argument("--vehicle", default=None, help="vehicle coefficient file (TOML)")
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="set a parameter of the table (repeatable), e.g. --param GUID_K1=2.0",
    )
    p.add_argument("--disturbance", type=float, default=None, help="scale of (39); 0 = off")
    p.add_argument("--sensor-noise", type=float, default=None,
                   help="scale of the typical navigation noise (sim_plant.sensors); 0 = exact")
    p.add_argument("--sensor-seed", type=int, default=None, help="seed of the sensor noise")
    p.add_argument("--sensor-noise-model", default=None,
                   metavar="{" + ",".join(SENSOR_NOISE_MODELS) + "}",
                   help="sensor noise model: band-limited first-order Gauss-Markov per channel "
                   "(default) or white (sim_plant.sensors)")
    p.add_argument("--fin-rate-limit", type=float, default=None,
                   help="servo slew limit [deg/s] (default: none)")
    p.add_argument("--servo", action="store_true", default=None,
                   help="the fin is the CAN servo: its model and the protocol's 0.01 deg grid "
                   "(in process for auv-sim; auv-servo on CAN for auv-sil)")
    p.add_argument("--servo-protocol", default=None, choices=SERVO_PROTOCOLS,
                   help="with --servo: the servo's protocol, dbc (fin_servo.dbc, default) or "
                   "dronecan (ArrayCommand / Status / NodeStatus, docs/dronecan.md)")
    p.add_argument(
        "--no-fin-limit", action="store_true", default=None,
        help="apply commands beyond the mechanical fin limit (ideal fin, as the paper's benchmarks)",
    )
    g = p.add_argument_group("seabed and bottom following (scenario keys seabed, altitude, "
                             "[ranges])")
    g.add_argument("--seabed", default=None, metavar="NAME|FILE",
                   help="the simulated seabed: paper, flat, slopeN (N deg, e.g. slope10), "
                   "ridge, step, rough, or a CSV file 'x,depth' [m] (sim_plant.seabed); the "
                   "plant's collisions and range sensors")
    g.add_argument("--seabed-seed", type=int, default=None, metavar="N",
                   help="the seed of the rough seabed (0)")
    g.add_argument("--altitude", type=float, default=None, metavar="M",
                   help="follow the seabed at this altitude [m] (SB_ENABLE=1, SB_ALT_M=M); "
                   "without it a seabed is flown on the known path")
    g.add_argument("--range-model", default=None, metavar="{" + ",".join(RANGE_MODELS) + "}",
                   help="range sensor preset: ideal (exact; default), ardusub (0.1 m noise, "
                   "0.2 outliers/s of N(5, 2) m added, as ArduSub's synthetic seafloor), "
                   "altimeter (0.1 m noise); the --range-* values go on top")
    g.add_argument("--range-noise", type=float, default=None, metavar="M",
                   help="Gaussian noise sd of every range [m]")
    g.add_argument("--range-outliers", type=float, default=None, metavar="RATE_HZ",
                   help="Poisson rate of additive outliers per beam [1/s]")
    g.add_argument("--range-outlier-mean", type=float, default=None, metavar="M",
                   help="mean of an outlier [m] (5)")
    g.add_argument("--range-outlier-sd", type=float, default=None, metavar="M",
                   help="sd of an outlier [m] (2)")
    g.add_argument("--range-dropout", type=float, default=None, metavar="P",
                   help="probability that a reading has no return")
    g.add_argument("--range-latency", type=float, default=None, metavar="S",
                   help="delay from measurement to delivery [s]")
    g.add_argument("--range-rate-alt", type=float, default=None, metavar="HZ",
                   help="altimeter rate [Hz] (10; at most the control rate)")
    g.add_argument("--range-rate-dvl", type=float, default=None, metavar="HZ",
                   help="DVL beams' rate [Hz] (5)")
    g.add_argument("--range-seed", type=int, default=None, metavar="N",
                   help="seed of the range sensors' noise (0)")
    g.add_argument("--range-lost", action="append", default=None, metavar="T0,T1",
                   help="no return from any beam for T0 <= t < T1 [s] (repeatable)")
    g.add_argument("--range-no-altimeter", action="store_const", const=False, default=None,
                   help="a vehicle without the altimeter: the DVL's altitude (its shortest "
                   "beam) stands in for it")
    g.add_argument("--range-no-dvl-altitude", action="store_const", const=False, default=None,
                   help="the DVL does not report its altitude (its shortest beam), only each "
                   "beam's range")


def scenario_from_args(a: argparse.Namespace, base: Scenario | None = None) -> Scenario:
    """The scenario of the command line: the ``--scenario`` file (or ``base``, or the defaults)
    with the options given explicitly applied on top. Raises ScenarioError."""
    if getattr(a, "scenario", None):
        sc = Scenario.load(a.scenario)
    else:
        sc = base or Scenario()
    ch: dict[str, Any] = {}
    if a.controller is not None:
        ch["controller"] = a.controller
    if getattr(a, "preset", None) is not None:
        ch["preset"] = a.preset
    if a.initial is not None:
        ch["initial"] = parse_initial(a.initial)
    if a.duration is not None:
        ch["duration_s"] = a.duration
    if a.vehicle is not None:
        ch["vehicle"] = str(FsPath(a.vehicle).resolve())
    for opt, attr in (("disturbance", "disturbance"), ("sensor_noise", "sensor_noise"),
                      ("sensor_seed", "sensor_seed"), ("sensor_noise_model", "sensor_noise_model"),
                      ("fin_rate_limit", "fin_rate_limit_deg_s")):
        if getattr(a, opt, None) is not None:
            ch[attr] = getattr(a, opt)
    if getattr(a, "servo", None):
        ch["servo"] = True
    if getattr(a, "servo_protocol", None) is not None:
        ch["servo_protocol"] = a.servo_protocol
    if getattr(a, "no_fin_limit", None):
        ch["fin_limit"] = False
    if getattr(a, "seabed", None) is not None:
        sb = a.seabed
        ch["seabed"] = str(FsPath(sb).resolve()) if FsPath(sb).is_file() else sb
    if getattr(a, "seabed_seed", None) is not None:
        ch["seabed_seed"] = a.seabed_seed
    if getattr(a, "altitude", None) is not None:
        ch["altitude_m"] = a.altitude
    ranges = dict(sc.ranges)
    for dest, key in _RANGE_OPTS:
        v = getattr(a, dest, None)
        if v is None:
            continue
        ranges[key] = [parse_window(w) for w in v] if key == "lost" else v
    if ranges != dict(sc.ranges):
        ch["ranges"] = ranges
    params = dict(sc.params)
    try:
        params.update(parse_assignment(list(a.param)))
        if a.rate is not None:
            params.update(parse_assignment([f"CTRL_RATE_HZ={a.rate}"]))
    except ParamError as exc:
        raise ScenarioError(str(exc)) from None
    ch["params"] = params
    return sc.replace(**ch)

