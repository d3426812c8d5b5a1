"""The REMUS 100 six-degree-of-freedom coefficients: the paper's vertical-plane vehicle (3)
(:class:`autopilot.vehicle.Vehicle`, Table I) plus the lateral (sway, roll, yaw) and the
lateral-vertical coupling coefficients of Prestero (2001), and their coefficient file.

This module is pure (no I/O besides reading a coefficient file when asked; it never imports the
simulator). ``sim_plant.models.plant6`` integrates the 6-DOF model; :func:`yaw_plane_vehicle`
writes the horizontal plane as a vertical-plane :class:`Vehicle`, so that the vertical law of
``autopilot.core`` can steer the rudder.

Conventions (Prestero, Fossen): body axes x forward, y starboard, z down, the origin at the centre
of buoyancy; a positive rudder angle dr gives a positive sway force (Y_uudr > 0) and a negative
yaw moment (N_uudr < 0), i.e. a turn to port (r < 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path as FsPath

from .vehicle import (
    FIN_MAX_LIMIT_RAD,
    MASS_MIN_SHARE,
    Vehicle,
    VehicleError,
    coefficient,
    load_vehicle,
    read_coefficient_file,
)

__all__ = ["Vehicle6", "load_vehicle6", "yaw_plane_vehicle", "DEFAULT_VEHICLE6_FILE",
           "LATERAL_FILE_KEYS"]

DEFAULT_VEHICLE6_FILE = "remus100_6dof.toml"

#: The keys of one coefficient entry of a vehicle file (``unit`` and ``desc`` are informative).

#: Where each lateral field of :class:`Vehicle6` is in the 6-DOF file: field -> (section, key,
#: conversion: "radians" converts the file's degrees).
LATERAL_FILE_KEYS: dict[str, tuple[str, str, str | None]] = {
    "I_xx": ("coefficients", "I_xx", None),
    "I_zz": ("coefficients", "I_zz", None),
    "z_B": ("coefficients", "z_B", None),
    "Y_vdot": ("added_mass", "Y_vdot", None),
    "Y_rdot": ("added_mass", "Y_rdot", None),
    "N_vdot": ("added_mass", "N_vdot", None),
    "N_rdot": ("added_mass", "N_rdot", None),
    "K_pdot": ("added_mass", "K_pdot", None),
    "Y_vv": ("damping", "Y_vv", None),
    "Y_rr": ("damping", "Y_rr", None),
    "N_vv": ("damping", "N_vv", None),
    "N_rr": ("damping", "N_rr", None),
    "K_pp": ("damping", "K_pp", None),
    "Y_uv": ("lift", "Y_uv", None),
    "Y_ur": ("lift", "Y_ur", None),
    "N_uv": ("lift", "N_uv", None),
    "N_ur": ("lift", "N_ur", None),
    "Y_wp": ("coupling", "Y_wp", None),
    "Y_pq": ("coupling", "Y_pq", None),
    "N_wp": ("coupling", "N_wp", None),
    "N_pq": ("coupling", "N_pq", None),
    "Z_vp": ("coupling", "Z_vp", None),
    "Z_rp": ("coupling", "Z_rp", None),
    "M_vp": ("coupling", "M_vp", None),
    "M_rp": ("coupling", "M_rp", None),
    "Y_uudr": ("rudder", "Y_uudr", None),
    "N_uudr": ("rudder", "N_uudr", None),
    "K_prop": ("propeller", "K_prop", None),
    "rudder_max_rad": ("actuator", "rudder_max_deg", "radians"),
    "rudder_lambda_s": ("actuator", "rudder_lambda_s", None),
}


@dataclass(frozen=True)
class Vehicle6:
    """The 6-DOF coefficients in SI units (angles in rad): ``vertical`` (the paper's (3), Table
    I: m, W, B, I_yy, x_G, z_G, the heave and pitch terms, the elevator, u0, (39)) and the
    lateral fields of Prestero (2001), named as there (Y_vv is Y_v|v|, Y_uudr is Y_uu delta_r).
    y_G = 0 and x_B = y_B = 0 (the origin is the centre of buoyancy)."""

    vertical: Vehicle
    name: str
    I_xx: float  # kg m^2, roll inertia
    I_zz: float  # kg m^2, yaw inertia
    z_B: float  # m, centre of buoyancy below the origin
    Y_vdot: float  # kg
    Y_rdot: float  # kg m / rad
    N_vdot: float  # kg m
    N_rdot: float  # kg m^2 / rad
    K_pdot: float  # kg m^2 / rad
    Y_vv: float  # kg / m
    Y_rr: float  # kg m / rad^2
    N_vv: float  # kg
    N_rr: float  # kg m^2 / rad^2
    K_pp: float  # kg m^2 / rad^2
    Y_uv: float  # kg / m
    Y_ur: float  # kg / rad
    N_uv: float  # kg
    N_ur: float  # kg m / rad
    Y_wp: float  # kg / rad
    Y_pq: float  # kg m / rad
    N_wp: float  # kg m / rad
    N_pq: float  # kg m^2 / rad^2
    Z_vp: float  # kg / rad
    Z_rp: float  # kg / rad
    M_vp: float  # kg m / rad
    M_rp: float  # kg m^2 / rad^2
    Y_uudr: float  # kg / (m rad), rudder lift force
    N_uudr: float  # kg / rad, rudder lift moment
    K_prop: float  # N m, propeller torque
    rudder_max_rad: float  # rad, mechanical rudder limit
    rudder_lambda_s: float  # s, rudder time constant

    def __post_init__(self) -> None:
        """Check the physical bounds. Raises VehicleError naming the field (``.field``):
        ``vertical`` not a Vehicle; ``name`` not a string; a non-finite lateral coefficient;
        I_xx or I_zz not positive; rudder_lambda_s negative; rudder_max_rad outside (0, pi/2];
        m - Y_vdot, I_xx - K_pdot or I_zz - N_rdot (the lateral masses with the added mass) not
        positive or below MASS_MIN_SHARE of m, I_xx, I_zz; the lateral mass matrix
        (:meth:`lateral_mass_matrix`) not positive definite (its symmetric part) or near-singular
        (determinant below MASS_MIN_SHARE of its diagonal's product); g_r not negative."""
        if not isinstance(self.vertical, Vehicle):
            raise VehicleError(f"vertical must be a Vehicle, got {type(self.vertical).__name__}",
                               "vertical")
        if not isinstance(self.name, str):
            raise VehicleError(f"name must be a string, got {self.name!r}", "name")
        for f in fields(self):
            if f.name in ("vertical", "name"):
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise VehicleError(f"{f.name} = {v!r} is not a finite number", f.name)

        def bad(name: str, why: str) -> VehicleError:
            return VehicleError(f"{name} = {getattr(self, name)!r}: {why}", name)

        for name, what in (("I_xx", "the roll inertia [kg m^2]"),
                           ("I_zz", "the yaw inertia [kg m^2]")):
            if not getattr(self, name) > 0:
                raise bad(name, f"{what} must be positive")
        if self.rudder_lambda_s < 0:
            raise bad("rudder_lambda_s", "the rudder time constant [s] must not be negative")
        if not 0 < self.rudder_max_rad <= FIN_MAX_LIMIT_RAD + 1e-12:
            raise bad("rudder_max_rad", "the rudder limit must be in (0, 90] deg")
        m = self.vertical.m
        lo = MASS_MIN_SHARE
        for name, total, rigid, what in (
            ("Y_vdot", m - self.Y_vdot, m, "m - Y_vdot [kg] (the sway mass"),
            ("K_pdot", self.I_xx - self.K_pdot, self.I_xx,
             "I_xx - K_pdot [kg m^2] (the roll inertia"),
            ("N_rdot", self.I_zz - self.N_rdot, self.I_zz,
             "I_zz - N_rdot [kg m^2] (the yaw inertia"),
        ):
            if total <= 0:
                raise bad(name, f"{what} with the added mass) = {total:g} must be positive")
            if total < lo * rigid:
                raise bad(name, f"{what} with the added mass) = {total:.6g} is near-singular: it "
                          f"must be at least {lo:g} of the rigid body's ({lo * rigid:.4g})")
        M = self.lateral_mass_matrix()
        # the symmetric part positive definite (leading principal minors), then not near-singular
        S = [[0.5 * (M[i][j] + M[j][i]) for j in range(3)] for i in range(3)]
        minor2 = S[0][0] * S[1][1] - S[0][1] * S[1][0]
        if minor2 <= 0 or _det3(S) <= 0:
            raise bad("N_vdot", "the lateral mass matrix [[m - Y_vdot, -m z_G, m x_G - Y_rdot], "
                      "[-m z_G, I_xx - K_pdot, 0], [m x_G - N_vdot, 0, I_zz - N_rdot]] is not "
                      "positive definite: check Y_rdot, N_vdot and z_G")
        diag = M[0][0] * M[1][1] * M[2][2]
        det = _det3(M)
        if det < lo * diag:
            raise bad("N_vdot", f"the lateral mass matrix is near-singular: its determinant "
                      f"{det:.6g} is below {lo:g} of the product of its diagonal ({diag:.6g}): "
                      "check Y_rdot, N_vdot and z_G")
        if self.g_r(self.vertical.u0) >= 0:
            raise bad("N_uudr", "g_r = N_uudr u0^2 / (I_zz - N_rdot) must be negative (the "
                      "rudder's lift moment, the sign the yaw-plane law assumes)")

    def lateral_mass_matrix(self) -> tuple[tuple[float, float, float], ...]:
        """The sway-roll-yaw mass matrix (rigid body plus added mass), rows (Y, K, N), columns
        (v_dot, p_dot, r_dot) [kg, kg m, kg m^2]:
        [[m - Y_vdot, -m z_G, m x_G - Y_rdot], [-m z_G, I_xx - K_pdot, 0],
        [m x_G - N_vdot, 0, I_zz - N_rdot]] (y_G = 0; Prestero (2001), Fossen)."""
        v = self.vertical
        m = v.m
        return (
            (m - self.Y_vdot, -m * v.z_G, m * v.x_G - self.Y_rdot),
            (-m * v.z_G, self.I_xx - self.K_pdot, 0.0),
            (m * v.x_G - self.N_vdot, 0.0, self.I_zz - self.N_rdot),
        )

    def g_r(self, u: float) -> float:
        """g_r = N_uudr u^2 / (I_zz - N_rdot) [1/s^2]: the rudder's yaw acceleration per rad at
        surge u [m/s] (without the sway-yaw added-mass coupling); negative."""
        return self.N_uudr * u * u / (self.I_zz - self.N_rdot)

    def scaled(self, factors: dict[str, float]) -> Vehicle6:
        """A copy with named coefficients multiplied by the given factors [-]: names of the
        lateral fields, or of :class:`Vehicle`'s (applied to ``vertical``).

        Raises:
            VehicleError: an unknown or non-numeric name (``vertical``, ``name``), or the scaled
                vehicle is invalid (:meth:`__post_init__`, :meth:`Vehicle.__post_init__`).
        """
        lat_names = {f.name for f in fields(self)} - {"vertical", "name"}
        vert_names = {f.name for f in fields(Vehicle)} - {"name"}
        lat: dict[str, float] = {}
        vert: dict[str, float] = {}
        for k, f in factors.items():
            if k in lat_names:
                lat[k] = getattr(self, k) * f
            elif k in vert_names:
                vert[k] = f
            else:
                raise VehicleError(f"cannot scale {k!r}: not a coefficient of Vehicle6 or "
                                   "Vehicle", k)
        vertical = self.vertical.scaled(vert) if vert else self.vertical
        return replace(self, vertical=vertical, **lat)


def _det3(a) -> float:
    """The determinant of a 3x3 matrix (rows)."""
    return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))


def load_vehicle6(path: str | FsPath | None = None,
                  vertical: str | FsPath | None = None) -> Vehicle6:
    """Load a 6-DOF vehicle: the lateral file (TOML, the layout of ``data/remus100_6dof.toml``)
    and the vertical-plane file (:func:`autopilot.vehicle.load_vehicle`).

    Args:
        path: the lateral file; None reads the packaged REMUS 100 file (Prestero 2001).
        vertical: the vertical-plane file; None reads the packaged one (Table I).

    Raises:
        VehicleError: either file is missing, unreadable, not valid TOML, lacks a key, has an
            unknown key or a value that is not a number, or gives a physically invalid vehicle
            (:meth:`Vehicle6.__post_init__`); one line naming the file's ``[section] key``.
    """
    vert = load_vehicle(vertical)
    sections: dict[str, set[str]] = {}
    for sec, key, _ in LATERAL_FILE_KEYS.values():
        sections.setdefault(sec, set()).add(key)
    raw, where = read_coefficient_file(path, DEFAULT_VEHICLE6_FILE, sections)

    kw: dict[str, float] = {}
    for name, (sec, key, conv) in LATERAL_FILE_KEYS.items():
        v = coefficient(raw, where, sec, key)
        kw[name] = math.radians(v) if conv == "radians" else v
    try:
        return Vehicle6(vertical=vert, name=str(raw.get("name", where)), **kw)
    except VehicleError as exc:
        loc = LATERAL_FILE_KEYS.get(exc.field or "")
        if loc is None:
            raise VehicleError(f"vehicle file {where}: {exc}", exc.field) from None
        sec, key, _ = loc
        why = str(exc).split(": ", 1)[-1]
        raise VehicleError(f"vehicle file {where}: [{sec}] {key} = "
                           f"{raw[sec][key]['value']!r}: {why}", exc.field) from None


def yaw_plane_vehicle(v6: Vehicle6) -> Vehicle:
    """The horizontal plane of ``v6`` written as the paper's vertical-plane model (3), so that
    the vertical law (autopilot.core) and the vertical plant can steer and fly the rudder.

    The mirror map: z' = y, theta' = -psi, w' = v, q' = -r, fin' = -dr, u' = u (x' = x). With
    it the yaw-sway equations at phi = theta = 0, p = 0 (x_G = 0),
    (I_zz - N_rdot) r_dot = N_uv u v + N_vv v|v| + N_ur u r + N_rr r|r| + N_uudr u^2 dr and
    (m - Y_vdot) v_dot = -m u r + Y_uv u v + Y_vv v|v| + Y_ur u r + Y_rr r|r|, become
    (I_zz - N_rdot) q'_dot = N_ur u q' - N_uv u w' - N_vv w'|w'| + N_rr q'|q'| + N_uudr u^2 fin'
    and (m - Y_vdot) w'_dot = m u q' - Y_ur u q' + Y_uv u w' + Y_vv w'|w'| - Y_rr q'|q'|: (3) with
    I_yy = I_zz, M_qdot = N_rdot, M_uq = N_ur, M_uw = -N_uv, M_ww = -N_vv, M_qq = N_rr,
    M_uudelta = N_uudr, Z_wdot = Y_vdot, Z_uq = -Y_ur, Z_uw = Y_uv, Z_ww = Y_vv, Z_qq = -Y_rr.

    What (3) drops, as it does in the vertical plane: the rudder's sway force Y_uudr u^2 dr
    (as (3) drops the elevator's Z_uuds) and the sway-yaw added-mass cross terms. The listed
    cross term is mirrored as M_wdot = -N_vdot (the yaw row's m x_G - N_vdot coefficient of
    v_dot becomes -(m x_G + M_wdot) of w'_dot, the vertical mass matrix's form; REMUS: -1.93 kg m,
    the same as Table I's M_wdot, as the axisymmetric hull makes it). No restoring in yaw:
    x_G = z_G = 0 and W = B (the vertical B for both), so a non-zero x_G of the vehicle (its
    -m x_G u r term) is not carried (REMUS: x_G = 0). No yaw disturbance ((39) is vertical):
    a_w = a_q = d_amp = 0 (d_omega kept). The fin limit and lag are the rudder's; u0 the
    vertical's.

    Raises:
        VehicleError: the mirrored coefficients do not make a valid Vehicle (not for a valid
            Vehicle6: its validation covers the same bounds).
    """
    v = v6.vertical
    return replace(
        v,
        name=f"{v6.name} (yaw plane)",
        W=v.B,
        I_yy=v6.I_zz,
        x_G=0.0,
        z_G=0.0,
        M_qdot=v6.N_rdot,
        M_wdot=-v6.N_vdot,
        M_ww=-v6.N_vv,
        M_qq=v6.N_rr,
        M_uq=v6.N_ur,
        M_uw=-v6.N_uv,
        M_uudelta=v6.N_uudr,
        Z_wdot=v6.Y_vdot,
        Z_ww=v6.Y_vv,
        Z_qq=-v6.Y_rr,
        Z_uw=v6.Y_uv,
        Z_uq=-v6.Y_ur,
        fin_max_rad=v6.rudder_max_rad,
        lambda_s=v6.rudder_lambda_s,
        a_w=0.0,
        a_q=0.0,
        d_amp=0.0,
    )
