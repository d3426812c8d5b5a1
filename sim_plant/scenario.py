"""The simulation scenario: what one simulated run is, as plain data (a frozen dataclass), read
from and written to TOML: the flight configuration (:class:`autopilot.flight_config.FlightConfig`)
and what only a simulation has (the initial state, the sensors' noise, the fin's limits, the
seabed, the range sensors, the faults).

Every process of a run gets the same file (``--scenario FILE``): ``auv-sil`` writes
``DIR/scenario.toml`` and hands it to ``auv-autopilot``, ``auv-plant`` and ``auv-servo``; each
takes what concerns it (the autopilot: controller, parameters, vehicle model, duration; the
plant: the initial state, disturbance, sensors, fin; the harness: the ``[faults]`` table). The
file's keys are the flight configuration's and::

    initial = [-4.0, 15.0, 0.0]       # x [m], z [m, down], theta [rad]
    fin_limit = true                  # false: the ideal fin (no mechanical limit)
    sensor_noise = 0.0                # scale of the typical navigation noise; sensor_seed = 0
    sensor_noise_model = "gauss-markov"   # or "white" (sim_plant.models.sensors)
    fin_rate_limit = inf              # servo slew limit [deg/s]
    seabed = "paper"                  # the simulated seabed: paper, flat, slopeN (N deg), ridge,
                                      #   step, rough, or a CSV file "x,depth"
                                      #   (sim_plant.models.seabed); the plant's collisions and
                                      #   range sensors
    seabed_seed = 0                   # the seed of "rough"
    altitude = 5.0                    # (flight) without it, a seabed is flown on the known path
    [ranges]                          # the simulated range sensors (sim_plant.models.rangers)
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
    forward = true                    # the forward-looking sonar (default false: none); with
    forward_rate = 5.0                #   it: Hz (at most the control rate),
    forward_half_width_deg = 3.0      #   the cone's vertical half-width (0, 45] deg,
    forward_max = 30.0                #   its range limit [m] (> its 0.5 m minimum)
    [faults]                          # the SIL harness's fault injection (docs/faults.md)

:class:`Scenario` is registered under the entry point group
:data:`autopilot.flight_config.EXTENSION_GROUP` (pyproject.toml), so ``auv-autopilot`` reads and
checks a whole scenario file as the simulator does (it flies its flight fields alone).

On the command line, the options of :func:`add_scenario_args` override the file's values.
Bad values raise :class:`ScenarioError` (a ValueError) with one clear line naming the key: an
unknown key (top level, ``[params]``, ``[faults]`` and its ``kill`` tables, ``[ranges]``), a
value of the wrong type or out of its bounds. The seabed's name or file is checked by the
simulator that makes it (``sim_plant.run_spec.spec_from_scenario``), and so is a seabed missing
where the simulated sensors need one. The ``[faults]`` values are checked for their type here
and for their range by the SIL harness that applies them (``sim_plant.processes.harness``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from types import MappingProxyType
from typing import Any, ClassVar

from autopilot.flight_config import DEFAULT_PATH3D as _FC_DEFAULT_PATH3D
from autopilot.flight_config import MODELS as _FC_MODELS
from autopilot.flight_config import FlightConfig, ScenarioError, freeze, is_number, type_ok

__all__ = ["Scenario", "ScenarioError", "add_scenario_args", "scenario_from_args",
           "parse_initial", "SENSOR_NOISE_MODELS", "RANGE_KEYS", "RANGE_MODELS",
           "FAULT_TYPES", "KILL_KEYS", "check_faults", "parse_window"]

#: The sensor noise models of the simulated plant (sim_plant.models.sensors): first-order
#: Gauss-Markov (band-limited, the default) or white.
SENSOR_NOISE_MODELS = ("gauss-markov", "white")

#: Keys of the ``[faults]`` table (docs/faults.md) and the type each takes: "number", "window"
#: (a list of 2 numbers T0, T1 [s]), "freeze" (a number or a list of 1-2 numbers), "int",
#: "bool", "strings" (a string or a list of strings), "kills" (a table or a list of tables of
#: :data:`KILL_KEYS`). The same names as ``sim_plant.processes.harness.fault_table.FAULT_KEYS`` (a test checks).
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


#: The range sensor models (presets of sim_plant.models.rangers.RangeSensorModel): ideal (exact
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
    "forward": ("bool", "", "--range-forward"),
    "forward_rate": ("number", ">0", "--range-forward-rate"),
    "forward_half_width_deg": ("number", ">0", "--range-forward-half-width"),
    "forward_max": ("number", ">0", "--range-forward-max"),
})
#: the forward sonar's own keys: they need ``forward = true``
_FORWARD_KEYS = ("forward_rate", "forward_half_width_deg", "forward_max")
#: the forward sonar's largest half-width [deg] and its minimum range [m]
#: (sim_plant.models.rangers.ForwardSonar)
_FORWARD_HALF_WIDTH_MAX_DEG, _FORWARD_R_MIN_M = 45.0, 0.5
#: The largest value of a [ranges] number (m, Hz, s): beyond it is a typo, not a sensor.
_RANGE_MAX = 1e4


def _check_ranges(ranges: Mapping[str, Any], rate_hz: float) -> dict[str, Any]:
    """The ``[ranges]`` table checked (keys, types, bounds; the sensor rates at most the
    control rate ``rate_hz``; the forward sonar's keys only with ``forward = true``, its
    half-width in (0, 45] deg, its range limit above its 0.5 m minimum), as plain values.
    Raises ScenarioError naming ``ranges.KEY``."""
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
            if key in ("rate_alt", "rate_dvl", "forward_rate") and v > rate_hz * (1 + 1e-9):
                raise ScenarioError(f"{name} = {v:g} Hz is above the control rate {rate_hz:g} Hz")
            if key == "forward_half_width_deg" and v > _FORWARD_HALF_WIDTH_MAX_DEG:
                raise ScenarioError(f"{name} must be in (0, {_FORWARD_HALF_WIDTH_MAX_DEG:g}] "
                                    f"deg, got {val!r}")
            if key == "forward_max" and v <= _FORWARD_R_MIN_M:
                raise ScenarioError(f"{name} must be above the forward sonar's minimum range "
                                    f"{_FORWARD_R_MIN_M:g} m, got {val!r}")
            out[key] = v
    if out.get("forward") is not True:
        for key in _FORWARD_KEYS:
            if key in out:
                raise ScenarioError(f"ranges.{key} ({RANGE_KEYS[key][2]}) describes the forward "
                                    "sonar: it needs ranges.forward = true (--range-forward)")
    return out




def _is_number(v: Any) -> bool:
    return is_number(v)


def _type_ok(kind: str, v: Any) -> bool:
    if kind == "window":
        return isinstance(v, (list, tuple)) and len(v) == 2 and all(is_number(x) for x in v)
    if kind == "freeze":
        return is_number(v) or (isinstance(v, (list, tuple)) and 1 <= len(v) <= 2
                                and all(is_number(x) for x in v))
    return type_ok(kind, v)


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




#: The plants a scenario may fly (--model) and the 6-DOF default path: the flight
#: configuration's (autopilot.flight_config: the vehicle flies the path, so it knows it
#: without the simulator)
MODELS = _FC_MODELS
DEFAULT_PATH3D = _FC_DEFAULT_PATH3D


@dataclass(frozen=True)
class Scenario(FlightConfig):
    """One simulated run: the flight configuration and the simulation's own fields. Units: m,
    rad, s, deg/s for the slew limit. Validated on construction."""

    #: Keys of a scenario file and the dataclass field each sets (the file's order).
    KEYS: ClassVar[Mapping[str, str]] = MappingProxyType({
        "controller": "controller", "preset": "preset", "initial": "initial",
        "duration": "duration_s", "vehicle": "vehicle", "disturbance": "disturbance",
        "fin_limit": "fin_limit", "sensor_noise": "sensor_noise", "sensor_seed": "sensor_seed",
        "sensor_noise_model": "sensor_noise_model", "fin_rate_limit": "fin_rate_limit_deg_s",
        "servo": "servo", "servo_protocol": "servo_protocol", "params": "params",
        "faults": "faults", "seabed": "seabed", "seabed_seed": "seabed_seed",
        "altitude": "altitude_m", "ranges": "ranges", "model": "model", "path": "path",
        "current": "current", "mission": "mission", "origin": "origin"})
    #: The fields that are plain numbers.
    NUMBERS: ClassVar[tuple[str, ...]] = ("duration_s", "disturbance", "sensor_noise",
                                          "fin_rate_limit_deg_s")

    initial: tuple[float, float, float] = (-4.0, 15.0, 0.0)  # x, z, theta: Case I
    fin_limit: bool = True
    sensor_noise: float = 0.0
    sensor_seed: int = 0
    sensor_noise_model: str = "gauss-markov"  # SENSOR_NOISE_MODELS
    fin_rate_limit_deg_s: float = math.inf
    faults: Mapping[str, Any] = field(default_factory=lambda: freeze({}))
    #: the simulated seabed (sim_plant.models.seabed.make_seabed: a name or a CSV file); None
    seabed: str | None = None
    seabed_seed: int = 0  # the seed of the "rough" seabed
    #: the simulated range sensors (RANGE_KEYS; sim_plant.run_spec makes the model)
    ranges: Mapping[str, Any] = field(default_factory=lambda: freeze({}))
    # model ("3dof" / "6dof": the plant, and the autopilot it flies) and path (the 3-D path)
    # are the flight configuration's fields (autopilot.flight_config.FlightConfig)
    #: the ocean current (speed [m/s], direction it flows to [deg clockwise from +x]); None
    current: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not (isinstance(self.initial, (list, tuple)) and all(is_number(v)
                                                                for v in self.initial)):
            raise ScenarioError(f"initial must be 3 numbers x, z, theta, got {self.initial!r}")
        init = tuple(float(v) for v in self.initial)
        if len(init) != 3 or not all(math.isfinite(v) for v in init):
            raise ScenarioError(f"initial must be 3 finite numbers x, z, theta, got "
                                f"{self.initial!r}")
        set_(self, "initial", init)
        if not isinstance(self.fin_limit, bool):
            raise ScenarioError(f"fin_limit must be true or false, got {self.fin_limit!r}")
        super().__post_init__()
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
        if self.seabed is not None and not (isinstance(self.seabed, str) and self.seabed.strip()):
            raise ScenarioError(f"seabed must be a seabed name or a CSV file name, got "
                                f"{self.seabed!r}")
        self._check_3d()
        if isinstance(self.seabed_seed, bool) or not isinstance(self.seabed_seed, int) or \
                not 0 <= self.seabed_seed < 2**63:
            raise ScenarioError(f"seabed_seed must be an integer in [0, 2**63), got "
                                f"{self.seabed_seed!r}")
        for key in ("faults", "ranges"):
            if not isinstance(getattr(self, key), Mapping):
                raise ScenarioError(f"{key} must be a table, got {getattr(self, key)!r}")
        check_faults(self.faults)
        set_(self, "faults", freeze(self.faults))
        set_(self, "ranges", freeze(_check_ranges(self.ranges, self.rate_hz())))

    def _check_3d(self) -> None:
        """The simulation's 3-D key (current; model and path: FlightConfig's). Raises
        ScenarioError with one line."""
        if self.current is not None:
            cur = self.current
            if not (isinstance(cur, (list, tuple)) and len(cur) == 2
                    and all(is_number(v) and math.isfinite(v) for v in cur)):
                raise ScenarioError(f"current must be 2 finite numbers SPEED_M_S,DIRECTION_DEG, "
                                    f"got {cur!r}")
            if not 0.0 <= float(cur[0]) <= 5.0:
                raise ScenarioError(f"current speed {cur[0]!r} m/s is outside [0, 5]")
            if self.model != "6dof":
                raise ScenarioError("current needs model = \"6dof\" (--model 6dof)")
            object.__setattr__(self, "current", (float(cur[0]), float(cur[1])))

    # path3d(): FlightConfig's (the 3-D path of a 6-DOF scenario, None for a 3-DOF one)

    def flight(self) -> FlightConfig:
        """The flight configuration alone (what the vehicle is configured with)."""
        return FlightConfig(**{a: getattr(self, a) for a in FlightConfig.KEYS.values()})

    # --- TOML ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        if self.seabed_seed == 0:
            out.pop("seabed_seed", None)
        return out

    @classmethod
    def _resolve_paths(cls, kw: dict[str, Any], base_dir: FsPath) -> None:
        super()._resolve_paths(kw, base_dir)
        v = kw.get("seabed")  # a CSV file next to the scenario file (a name stays a name)
        if isinstance(v, str) and not FsPath(v).is_absolute() and (base_dir / v).is_file():
            kw["seabed"] = str((base_dir / v).resolve())

    # --- the command line ---------------------------------------------------------------------
    @classmethod
    def _add_state_args(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument("--initial", default=None, help="x,z,theta [m,m,rad]; Case I: -4,15,0")

    @classmethod
    def _add_model_args(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument("--sensor-noise", type=float, default=None,
                       help="scale of the typical navigation noise (sim_plant.models.sensors); "
                       "0 = exact")
        p.add_argument("--sensor-seed", type=int, default=None, help="seed of the sensor noise")
        p.add_argument("--sensor-noise-model", default=None,
                       metavar="{" + ",".join(SENSOR_NOISE_MODELS) + "}",
                       help="sensor noise model: band-limited first-order Gauss-Markov per "
                       "channel (default) or white (sim_plant.models.sensors)")
        p.add_argument("--fin-rate-limit", type=float, default=None,
                       help="servo slew limit [deg/s] (default: none)")

    @classmethod
    def _add_more_args(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--no-fin-limit", action="store_true", default=None,
            help="apply commands beyond the mechanical fin limit (ideal fin, as the paper's "
            "benchmarks)",
        )

    @classmethod
    def add_args(cls, p: argparse.ArgumentParser) -> None:
        """The options that define a scenario (auv-sim, auv-autopilot, auv-plant, auv-sil).
        Each defaults to the scenario file's value (``--scenario``), else the default."""
        super().add_args(p)
        g = p.add_argument_group("seabed and range sensors (scenario keys seabed, [ranges])")
        g.add_argument("--seabed", default=None, metavar="NAME|FILE",
                       help="the simulated seabed: paper, flat, slopeN (N deg, e.g. slope10), "
                       "ridge, step, rough, or a CSV file 'x,depth' [m] "
                       "(sim_plant.models.seabed); the plant's collisions and range sensors")
        g.add_argument("--seabed-seed", type=int, default=None, metavar="N",
                       help="the seed of the rough seabed (0)")
        _add_range_args(g)

    @classmethod
    def _add_3d_args(cls, g3) -> None:
        g3.add_argument("--current", default=None, metavar="SPEED_M_S,DIRECTION_DEG",
                        help="an ocean current (6dof): the direction it flows to, clockwise "
                        "from +x")

    @classmethod
    def _changes(cls, a: argparse.Namespace, base) -> dict[str, Any]:
        ch = super()._changes(a, base)
        if getattr(a, "initial", None) is not None:
            ch["initial"] = parse_initial(a.initial)
        for opt, attr in (("sensor_noise", "sensor_noise"), ("sensor_seed", "sensor_seed"),
                          ("sensor_noise_model", "sensor_noise_model"),
                          ("fin_rate_limit", "fin_rate_limit_deg_s")):
            if getattr(a, opt, None) is not None:
                ch[attr] = getattr(a, opt)
        if getattr(a, "no_fin_limit", None):
            ch["fin_limit"] = False
        if getattr(a, "seabed", None) is not None:
            sb = a.seabed
            ch["seabed"] = str(FsPath(sb).resolve()) if FsPath(sb).is_file() else sb
        if getattr(a, "seabed_seed", None) is not None:
            ch["seabed_seed"] = a.seabed_seed
        if getattr(a, "current", None) is not None:
            ch["current"] = parse_current(a.current)
        ranges = dict(base.ranges)
        for dest, key in _RANGE_OPTS:
            v = getattr(a, dest, None)
            if v is None:
                continue
            ranges[key] = [parse_window(w) for w in v] if key == "lost" else v
        if ranges != dict(base.ranges):
            ch["ranges"] = ranges
        return ch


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


def parse_current(text: str) -> tuple[float, float]:
    """Parse ``SPEED_M_S,DIRECTION_DEG``. Raises ScenarioError on anything but two finite
    numbers."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        raise ScenarioError(f"--current expects SPEED_M_S,DIRECTION_DEG (2 finite numbers), "
                            f"got {text!r}")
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


def _add_range_args(g) -> None:
    """The --range-* options ([ranges])."""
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
    g.add_argument("--range-forward", action="store_const", const=True, default=None,
                   help="fit the forward-looking sonar (DISTANCE_SENSOR id 6, "
                   "MAV_SENSOR_ROTATION_NONE; the other --range-* errors apply to it)")
    g.add_argument("--range-forward-rate", type=float, default=None, metavar="HZ",
                   help="the forward sonar's rate [Hz] (5; at most the control rate)")
    g.add_argument("--range-forward-half-width", type=float, default=None, metavar="DEG",
                   help="the forward sonar's vertical half-width [deg] (10: a 20 deg cone)")
    g.add_argument("--range-forward-max", type=float, default=None, metavar="M",
                   help="the forward sonar's range limit [m] (30)")


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The options that define a scenario (auv-sim, auv-plant, auv-sil): :meth:`Scenario.add_args`."""
    Scenario.add_args(p)


def scenario_from_args(a: argparse.Namespace, base: FlightConfig | None = None) -> Scenario:
    """The scenario of the command line: the ``--scenario`` file (or ``base``, or the defaults)
    with the options given explicitly applied on top. Raises ScenarioError."""
    return Scenario.from_args(a, base)
