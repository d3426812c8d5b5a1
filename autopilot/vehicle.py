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

__all__ = ["Vehicle", "VehicleError", "load_vehicle", "DEFAULT_VEHICLE_FILE", "MASS_MIN_SHARE",
           "read_coefficient_file", "coefficient"]

DEFAULT_VEHICLE_FILE = "remus100.toml"

#: The keys of one coefficient entry of a vehicle file (``unit`` and ``desc`` are informative).
_ENTRY_KEYS = {"value", "unit", "desc"}


class VehicleError(ValueError):
    """A coefficient file is missing, malformed, or gives a physically invalid vehicle.

    ``field``: the Vehicle field at fault (None when it is not one field's)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


#: Near-singular mass matrix [-]: m - Z_wdot and I_yy - M_qdot must be at least this share of m
#: and I_yy, and the determinant of the heave-pitch mass matrix at least this share of the
#: product of its diagonal. A real hull's added mass is positive (the added-mass matrix is
#: positive semi-definite: it is the kinetic energy of the fluid moved), so both terms exceed
#: the rigid body's (Table I: 66 kg against 30.5 kg, 8.3 against 3.45 kg m^2; determinant 0.99
#: of the diagonal product): 0.1 leaves room for identification error, and bounds the
#: amplification of the forces by (3)'s division to 10 x the rigid body's.
MASS_MIN_SHARE = 0.1

#: Largest mechanical fin limit [rad]: 90 deg (a fin beyond it lifts the other way).
FIN_MAX_LIMIT_RAD = math.pi / 2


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
        """Check the physical bounds. Raises VehicleError naming the field (``.field``): a
        non-finite coefficient; m, W, B, I_yy or u0 not positive; lambda_s, d_amp or d_omega
        negative; fin_max_rad outside (0, pi/2]; m - Z_wdot or I_yy - M_qdot (the masses of (3)
        with the added mass) not positive, or near-singular: below MASS_MIN_SHARE of m, I_yy,
        or the heave-pitch mass matrix's determinant below MASS_MIN_SHARE of its diagonal's
        product; g_q not negative (Assumption 2)."""
        if not isinstance(self.name, str):
            raise VehicleError(f"name must be a string, got {self.name!r}", "name")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name != "name" and (isinstance(v, bool) or not isinstance(v, (int, float))
                                     or not math.isfinite(v)):
                raise VehicleError(f"{f.name} = {v!r} is not a finite number", f.name)

        def bad(name: str, why: str) -> VehicleError:
            return VehicleError(f"{name} = {getattr(self, name)!r}: {why}", name)

        for name, what in (("m", "the mass [kg]"), ("W", "the weight [N]"),
                           ("B", "the buoyancy [N]"), ("I_yy", "the pitch inertia [kg m^2]"),
                           ("u0", "the surge speed [m/s]")):
            if not getattr(self, name) > 0:
                raise bad(name, f"{what} must be positive")
        for name, what in (("lambda_s", "the fin time constant [s]"),
                           ("d_amp", "the disturbance amplitude [-]"),
                           ("d_omega", "the disturbance frequency [rad/s]")):
            if getattr(self, name) < 0:
                raise bad(name, f"{what} must not be negative")
        if not 0 < self.fin_max_rad <= FIN_MAX_LIMIT_RAD + 1e-12:
            raise bad("fin_max_rad", "the fin limit must be in (0, 90] deg")
        if self.m - self.Z_wdot <= 0:
            raise bad("Z_wdot", f"m - Z_wdot = {self.m - self.Z_wdot:g} kg (the heave mass with "
                      "the added mass) must be positive")
        if self.I_yy - self.M_qdot <= 0:
            raise bad("M_qdot", f"I_yy - M_qdot = {self.I_yy - self.M_qdot:g} kg m^2 (the pitch "
                      "inertia with the added inertia) must be positive")
        # near-singular (issue #22 item 9): (3) divides by these terms, so a term near zero
        # multiplies every force by its inverse (I_yy - M_qdot = 1e-7: accelerations of 1e7
        # times the physical ones, a state beyond float range within a second)
        lo = MASS_MIN_SHARE
        if self.m - self.Z_wdot < lo * self.m:
            raise bad("Z_wdot", f"m - Z_wdot = {self.m - self.Z_wdot:.6g} kg is near-singular: "
                      f"the heave mass with the added mass must be at least {lo:g} m "
                      f"({lo * self.m:.4g} kg; a real hull's added mass makes it more than m)")
        if self.I_yy - self.M_qdot < lo * self.I_yy:
            raise bad("M_qdot", f"I_yy - M_qdot = {self.I_yy - self.M_qdot:.6g} kg m^2 is "
                      f"near-singular: the pitch inertia with the added inertia must be at "
                      f"least {lo:g} I_yy ({lo * self.I_yy:.4g} kg m^2)")
        diag = (self.m - self.Z_wdot) * (self.I_yy - self.M_qdot)
        det = diag - (self.m * self.x_G + self.M_wdot) ** 2
        if det < lo * diag:
            raise bad("x_G", f"the heave-pitch mass matrix [[m - Z_wdot, -(m x_G + M_wdot)], "
                      f"[-(m x_G + M_wdot), I_yy - M_qdot]] is near-singular: its determinant "
                      f"{det:.6g} kg^2 m^2 is below {lo:g} of the product of its diagonal "
                      f"({diag:.6g}): check x_G and M_wdot")
        if self.g_q(self.u0) >= 0:
            raise bad("M_uudelta", "g_q = M_uudelta u0^2 / (I_yy - M_qdot) must be negative "
                      "(Assumption 2: the fin's lift moment)")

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


def read_coefficient_file(path: str | FsPath | None, default_file: str,
                          sections: dict[str, set[str]]) -> tuple[dict, str]:
    """Read and check a coefficient file's layout (the vehicle files of :func:`load_vehicle` and
    :func:`autopilot.vehicle6.load_vehicle6`): ``(raw TOML table, the name it is quoted by)``.

    Args:
        path: the file; None reads the packaged ``default_file`` (autopilot/data).
        sections: the keys the file may have, per section (a typo is refused, not ignored).

    Raises:
        VehicleError: one line: the file is missing or unreadable, not valid TOML (hostile
            nesting included), its ``name`` is not a string, or it has an unknown section or
            key, a section or entry that is not a table, an entry key other than value, unit,
            desc.
    """
    try:
        if path is None:
            text = resources.files("autopilot").joinpath("data", default_file).read_text()
            where = default_file
        else:
            text = FsPath(path).read_text()
            where = str(path)
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise VehicleError(f"cannot read vehicle file {path}: {why}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        why = str(exc).replace("\n", " ")
        raise VehicleError(f"vehicle file {where} is not valid TOML: {why}") from None
    except (RecursionError, MemoryError, ValueError, OverflowError) as exc:  # hostile input
        why = ("nested too deeply (arrays or tables within each other)"
               if isinstance(exc, RecursionError) else f"{type(exc).__name__}: {exc}")
        raise VehicleError(f"vehicle file {where} is not valid TOML: {why}") from None
    if not isinstance(raw.get("name", ""), str):
        raise VehicleError(f"vehicle file {where}: name must be a string, got {raw['name']!r}")
    for sec, body in raw.items():
        if sec == "name":
            continue
        if sec not in sections:
            raise VehicleError(f"vehicle file {where}: unknown key {sec!r} (one of name, "
                               f"{', '.join(sections)})")
        if not isinstance(body, dict):
            raise VehicleError(f"vehicle file {where}: [{sec}] must be a table")
        for key, entry in body.items():
            if key not in sections[sec]:
                raise VehicleError(f"vehicle file {where}: unknown key [{sec}] {key} (one of "
                                   f"{', '.join(sorted(sections[sec]))})")
            extra = set(entry) - _ENTRY_KEYS if isinstance(entry, dict) else set()
            if extra:
                raise VehicleError(f"vehicle file {where}: [{sec}] {key}: unknown key "
                                   f"{sorted(extra)[0]!r} (one of value, unit, desc)")
    return raw, where


def coefficient(raw: dict, where: str, section: str, key: str) -> float:
    """``[section] key.value`` of a coefficient file read by :func:`read_coefficient_file`.
    Raises VehicleError (one line): missing, or not a number."""
    try:
        v = raw[section][key]["value"]
    except (KeyError, TypeError):
        raise VehicleError(f"vehicle file {where}: missing [{section}] {key}.value") from None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise VehicleError(f"vehicle file {where}: [{section}] {key} = {v!r} is not a number")
    return float(v)


def load_vehicle(path: str | FsPath | None = None) -> Vehicle:
    """Load a coefficient file (TOML, the layout of ``data/remus100.toml``).

    Args:
        path: file to read; None reads the packaged REMUS 100 file (Table I).

    Raises:
        VehicleError: the file is missing, unreadable, malformed, lacks a key, has an unknown
            key, or gives a physically invalid vehicle (:meth:`Vehicle.__post_init__`); the
            message names the file's ``[section] key = value``.
    """
    where_of = {f.name: f for f in SHARED.vehicle_fields}
    sections: dict[str, set[str]] = {}
    for f in SHARED.vehicle_fields:
        sections.setdefault(f.section, set()).add(f.key)
    raw, where = read_coefficient_file(path, DEFAULT_VEHICLE_FILE, sections)

    # where each field is in the file, and its conversion: shared.toml [vehicle]
    kw = {}
    for f in SHARED.vehicle_fields:
        v = coefficient(raw, where, f.section, f.key)
        kw[f.name] = math.radians(v) if f.convert == "radians" else v
    try:
        return Vehicle(name=str(raw.get("name", where)), **kw)
    except VehicleError as exc:
        f = where_of.get(exc.field or "")
        if f is None:
            raise VehicleError(f"vehicle file {where}: {exc}", exc.field) from None
        why = str(exc).split(": ", 1)[-1]
        raise VehicleError(f"vehicle file {where}: [{f.section}] {f.key} = "
                           f"{raw[f.section][f.key]['value']!r}: {why}", exc.field) from None
