"""Vertical-plane vehicle model of the paper, equations (3) and (39), and its coefficient file.

This module is pure (no I/O besides reading a coefficient file when asked). The simulated plant
(``sim_plant``) integrates it as the truth; the model-based backstepping benchmark (9) evaluates
it as its "exact" model. Coefficients come from a TOML file with units (``data/remus100.toml``
is Table I), so another vehicle is described by another file with the same keys.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path as FsPath

from .params import SHARED

__all__ = ["Vehicle", "VehicleError", "load_vehicle", "DEFAULT_VEHICLE_FILE"]

DEFAULT_VEHICLE_FILE = "remus100.toml"


class VehicleError(ValueError):
    """A coefficient file is missing, malformed, or gives a physically invalid vehicle."""


@dataclass(frozen=True)
class Vehicle:
    """Coefficients of (3) in SI units (angles in rad); names follow Table I."""

    name: str
    m: float  # kg
    W: float  # N
    B: float  # N
    I_yy: float  # kg m^2
    x_G: float  # m
    z_G: float  # m
    M_qdot: float  # kg m^2 / rad
    M_wdot: float  # kg m (listed, not used by (3))
    M_ww: float  # kg
    M_qq: float  # kg m^2 / rad^2
    M_uq: float  # kg m / rad
    M_uw: float  # kg
    M_uudelta: float  # kg / rad
    Z_wdot: float  # kg
    Z_ww: float  # kg / m
    Z_qq: float  # kg m / rad^2
    Z_uw: float  # kg / m
    Z_uq: float  # kg / rad
    fin_max_rad: float  # rad, mechanical fin limit
    lambda_s: float  # s, fin time constant
    u0: float  # m/s, constant surge (Assumption 2)
    a_w: float  # m/s^2, heave disturbance scale of (39)
    a_q: float  # rad/s^2, pitch disturbance scale of (39)
    d_amp: float  # -, d(t) = 1 + d_amp sin(d_omega t)
    d_omega: float  # rad/s

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "name" and not math.isfinite(getattr(self, f.name)):
                raise VehicleError(f"vehicle coefficient {f.name} is not finite")
        if self.m - self.Z_wdot <= 0 or self.I_yy - self.M_qdot <= 0:
            raise VehicleError("m - Z_wdot and I_yy - M_qdot must be positive")
        if self.fin_max_rad <= 0 or self.lambda_s < 0 or self.u0 <= 0:
            raise VehicleError("fin_max_deg and u0 must be positive, lambda_s non-negative")
        if self.g_q(self.u0) >= 0:
            raise VehicleError(
                "g_q = M_uudelta u^2 / (I_yy - M_qdot) must be negative (Assumption 2)"
            )

    # --- (3) -------------------------------------------------------------------------------
    def d(self, t: float) -> float:
        """d(t) of (39) [-]."""
        return 1.0 + self.d_amp * math.sin(self.d_omega * t)

    def f_w(self, u: float, w: float, q: float, theta: float, dist: float) -> float:
        """f_w of (3) [m/s^2]; ``dist`` is tau_Ew / (m - Z_wdot) [m/s^2]."""
        m = self.m
        num = (
            m * self.z_G * q * q
            + m * u * q
            + self.Z_uq * u * q
            + self.Z_uw * u * w
            + self.Z_ww * w * abs(w)
            + self.Z_qq * q * abs(q)
            + (self.W - self.B) * math.cos(theta)
        )
        return num / (m - self.Z_wdot) + dist

    def f_q(self, u: float, w: float, q: float, theta: float, dist: float) -> float:
        """f_q of (3) [rad/s^2]; ``dist`` is tau_Eq / (I_yy - M_qdot) [rad/s^2]."""
        m = self.m
        num = (
            -m * self.x_G * u * q
            - m * self.z_G * w * q
            + self.M_uq * u * q
            + self.M_uw * u * w
            + self.M_ww * w * abs(w)
            + self.M_qq * q * abs(q)
            - self.x_G * self.W * math.cos(theta)
            - self.z_G * self.W * math.sin(theta)
        )
        return num / (self.I_yy - self.M_qdot) + dist

    def g_q(self, u: float) -> float:
        """g_q = M_uudelta u^2 / (I_yy - M_qdot) of (3) [1/s^2], negative."""
        return self.M_uudelta * u * u / (self.I_yy - self.M_qdot)

    def disturbance(self, t: float, scale: float = 1.0) -> tuple[float, float]:
        """(tau_Ew / (m - Z_wdot), tau_Eq / (I_yy - M_qdot)) of (39) at t [m/s^2, rad/s^2]."""
        d = scale * self.d(t)
        return self.a_w * d, self.a_q * d

    def scaled(self, factors: dict[str, float]) -> Vehicle:
        """A copy with named coefficients multiplied by the given factors."""
        return replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})


# The field order (after `name`) is the C struct auv_vehicle's, from shared.toml [vehicle]: the
# generated header lays the struct out from the same list. Refuse to import on a mismatch.
_FIELD_ORDER = tuple(f.name for f in SHARED.vehicle_fields)
if tuple(f.name for f in fields(Vehicle))[1:] != _FIELD_ORDER:
    raise RuntimeError(
        "autopilot.vehicle.Vehicle fields differ from autopilot/data/shared.toml [vehicle]: "
        f"{tuple(f.name for f in fields(Vehicle))[1:]} != {_FIELD_ORDER}"
    )


def load_vehicle(path: str | FsPath | None = None) -> Vehicle:
    """Load a coefficient file (TOML, the layout of ``data/remus100.toml``).

    Args:
        path: file to read; None reads the packaged REMUS 100 file (Table I).

    Raises:
        VehicleError: the file is missing, unreadable, malformed, lacks a key, or gives an
            invalid vehicle.
    """
    try:
        if path is None:
            text = resources.files("autopilot").joinpath("data", DEFAULT_VEHICLE_FILE).read_text()
            where = DEFAULT_VEHICLE_FILE
        else:
            text = FsPath(path).read_text()
            where = str(path)
    except OSError as exc:
        raise VehicleError(f"cannot read vehicle file {path}: {exc.strerror or exc}") from exc
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"vehicle file {where} is not valid TOML: {exc}") from exc

    def val(section: str, key: str) -> float:
        try:
            v = raw[section][key]["value"]
        except (KeyError, TypeError) as exc:
            raise VehicleError(f"vehicle file {where}: missing [{section}] {key}.value") from exc
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise VehicleError(f"vehicle file {where}: [{section}] {key} is not a number")
        return float(v)

    # where each field is in the file, and its conversion: shared.toml [vehicle]
    kw = {}
    for f in SHARED.vehicle_fields:
        v = val(f.section, f.key)
        kw[f.name] = math.radians(v) if f.convert == "radians" else v
    return Vehicle(name=str(raw.get("name", where)), **kw)
