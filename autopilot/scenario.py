"""The scenario: what one run is, as plain data (a frozen dataclass), read from and written to TOML.

Every process of a run gets the same file (``--scenario FILE``): ``auv-sil`` writes
``DIR/scenario.toml`` and hands it to ``auv-autopilot``, ``auv-plant`` and ``auv-servo``; each
takes what concerns it (the autopilot: controller, parameters, vehicle model, duration; the
plant: the initial state, disturbance, sensors, fin; the harness: the ``[faults]`` table). The
file's keys::

    controller = "saturated"          # backstepping | unsaturated | saturated
    initial = [-4.0, 15.0, 0.0]       # x [m], z [m, down], theta [rad]
    duration = 60.0                   # s of simulated time (0: until the plant stops; autopilot)
    rate = 100.0                      # optional: CTRL_RATE_HZ (also settable in [params])
    vehicle = "my_auv.toml"           # optional: vehicle file (default: REMUS 100, Table I)
    disturbance = 1.0                 # scale of (39); 0 = off
    fin_limit = true                  # false: the ideal fin (no mechanical limit)
    sensor_noise = 0.0                # scale of the typical navigation noise; sensor_seed = 0
    fin_rate_limit = inf              # servo slew limit [deg/s]
    servo = false                     # the fin is the CAN servo
    [params]                          # any row of autopilot/data/params.toml
    GUID_K1 = 2.0
    [faults]                          # the SIL harness's fault injection (docs/faults.md)

On the command line, the options of :func:`add_scenario_args` override the file's values.
Bad values raise :class:`ScenarioError` (a ValueError) with one clear line.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from types import MappingProxyType
from typing import Any

from .core import CONTROLLERS, controller_id
from .params import ParamError, Params, parse_assignment

__all__ = ["Scenario", "ScenarioError", "add_scenario_args", "scenario_from_args",
           "parse_initial"]

#: Keys of a scenario file and the dataclass field each sets.
_KEYS = {"controller": "controller", "initial": "initial", "duration": "duration_s",
         "vehicle": "vehicle", "disturbance": "disturbance", "fin_limit": "fin_limit",
         "sensor_noise": "sensor_noise", "sensor_seed": "sensor_seed",
         "fin_rate_limit": "fin_rate_limit_deg_s", "servo": "servo", "params": "params",
         "faults": "faults"}


class ScenarioError(ValueError):
    """A scenario value or file is invalid (one line, fit for ``prog: error: ...``)."""


def _freeze(m: Mapping | None) -> Mapping:
    return MappingProxyType(dict(m or {}))


@dataclass(frozen=True)
class Scenario:
    """One run. Units: m, rad, s, deg/s for the slew limit. Validated on construction."""

    controller: str = "saturated"
    initial: tuple[float, float, float] = (-4.0, 15.0, 0.0)  # x, z, theta: Case I
    duration_s: float = 60.0
    params: Mapping[str, float] = field(default_factory=lambda: _freeze({}))
    vehicle: str | None = None  # vehicle file; None: REMUS 100 (autopilot/data/remus100.toml)
    disturbance: float = 1.0
    fin_limit: bool = True
    sensor_noise: float = 0.0
    sensor_seed: int = 0
    fin_rate_limit_deg_s: float = math.inf
    servo: bool = False
    faults: Mapping[str, Any] = field(default_factory=lambda: _freeze({}))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.controller not in CONTROLLERS:
            raise ScenarioError(f"unknown controller {self.controller!r}; choose one of "
                                f"{', '.join(CONTROLLERS)}")
        try:
            init = tuple(float(v) for v in self.initial)
        except (TypeError, ValueError):
            raise ScenarioError(f"initial must be 3 numbers x, z, theta, got {self.initial!r}") \
                from None
        if len(init) != 3 or not all(math.isfinite(v) for v in init):
            raise ScenarioError(f"initial must be 3 finite numbers x, z, theta, got "
                                f"{self.initial!r}")
        set_(self, "initial", init)
        num = {"duration_s": self.duration_s, "disturbance": self.disturbance,
               "sensor_noise": self.sensor_noise, "fin_rate_limit_deg_s": self.fin_rate_limit_deg_s}
        for k, v in num.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"{k} must be a number, got {v!r}")
            set_(self, k, float(v))
        if not (math.isfinite(self.duration_s) and 0 <= self.duration_s <= 86400):
            raise ScenarioError(f"duration must be in [0, 86400] s, got {self.duration_s}")
        if not (math.isfinite(self.disturbance) and 0 <= self.disturbance <= 100):
            raise ScenarioError(f"disturbance must be in [0, 100], got {self.disturbance}")
        if not (math.isfinite(self.sensor_noise) and 0 <= self.sensor_noise <= 100):
            raise ScenarioError(f"sensor_noise must be in [0, 100], got {self.sensor_noise}")
        if not self.fin_rate_limit_deg_s > 0:
            raise ScenarioError(f"fin_rate_limit must be positive [deg/s], got "
                                f"{self.fin_rate_limit_deg_s}")
        if isinstance(self.sensor_seed, bool) or not isinstance(self.sensor_seed, int):
            raise ScenarioError(f"sensor_seed must be an integer, got {self.sensor_seed!r}")
        for k in ("fin_limit", "servo"):
            if not isinstance(getattr(self, k), bool):
                raise ScenarioError(f"{k} must be true or false, got {getattr(self, k)!r}")
        if self.vehicle is not None and not isinstance(self.vehicle, str):
            raise ScenarioError(f"vehicle must be a file name, got {self.vehicle!r}")
        if not isinstance(self.params, Mapping) or not isinstance(self.faults, Mapping):
            raise ScenarioError("params and faults must be tables")
        try:
            p = Params(dict(self.params))  # names, types and bounds from the table
        except (ParamError, TypeError) as exc:
            raise ScenarioError(str(exc)) from None
        set_(self, "params", _freeze({k.upper(): p[k.upper()] for k in self.params}))
        set_(self, "faults", _freeze(self.faults))

    def __reduce__(self):  # picklable (a mapping proxy is not): rebuilt from its tables
        return (Scenario.from_dict, (self.to_dict(),))

    # --- what the processes take ----------------------------------------------------------
    def core_params(self) -> dict[str, float]:
        """The parameter overrides with CTRL_TYPE set from the controller."""
        out = dict(self.params)
        out["CTRL_TYPE"] = controller_id(self.controller)
        return out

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
            if v is None:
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
        return cls(**kw)

    @classmethod
    def load(cls, path: str | FsPath) -> Scenario:
        """Read a scenario file. Raises ScenarioError (unreadable, not TOML, bad values)."""
        p = FsPath(path)
        try:
            raw = tomllib.loads(p.read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ScenarioError(f"cannot read scenario file {p}: {exc}") from None
        try:
            return cls.from_dict(raw, p.parent)
        except ScenarioError as exc:
            raise ScenarioError(f"scenario file {p}: {exc}") from None
        except TypeError as exc:
            raise ScenarioError(f"scenario file {p}: {exc}") from None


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


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    """The options that define a scenario (auv-sim, auv-autopilot, auv-plant, auv-sil). Each
    defaults to the scenario file's value (``--scenario``), else the Scenario default."""
    p.add_argument("--scenario", default=None, metavar="FILE",
                   help="TOML scenario file (autopilot.scenario); options given explicitly win")
    p.add_argument("--controller", default=None, help=f"one of {', '.join(CONTROLLERS)}")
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
    p.add_argument("--fin-rate-limit", type=float, default=None,
                   help="servo slew limit [deg/s] (default: none)")
    p.add_argument("--servo", action="store_true", default=None,
                   help="the fin is the CAN servo: its model and the protocol's 0.01 deg grid "
                   "(in process for auv-sim; auv-servo on CAN for auv-sil)")
    p.add_argument(
        "--no-fin-limit", action="store_true", default=None,
        help="apply commands beyond the mechanical fin limit (ideal fin, as the paper's benchmarks)",
    )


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
    if a.initial is not None:
        ch["initial"] = parse_initial(a.initial)
    if a.duration is not None:
        ch["duration_s"] = a.duration
    if a.vehicle is not None:
        ch["vehicle"] = str(FsPath(a.vehicle).resolve())
    for opt, attr in (("disturbance", "disturbance"), ("sensor_noise", "sensor_noise"),
                      ("sensor_seed", "sensor_seed"), ("fin_rate_limit", "fin_rate_limit_deg_s")):
        if getattr(a, opt, None) is not None:
            ch[attr] = getattr(a, opt)
    if getattr(a, "servo", None):
        ch["servo"] = True
    if getattr(a, "no_fin_limit", None):
        ch["fin_limit"] = False
    params = dict(sc.params)
    try:
        params.update(parse_assignment(list(a.param)))
        if a.rate is not None:
            params.update(parse_assignment([f"CTRL_RATE_HZ={a.rate}"]))
    except ParamError as exc:
        raise ScenarioError(str(exc)) from None
    ch["params"] = params
    return sc.replace(**ch)

