"""The simulated vehicle in six degrees of freedom: the REMUS 100 of Prestero (2001) built so that
it reduces EXACTLY to the paper's vertical-plane plant (:mod:`sim_plant.models.plant`) when there
is no lateral motion, integrated with classical RK4 while the fin commands are held over each
control period (zero-order hold).

Frames and signs (Fossen, Prestero). Earth frame NED: x north, y east, z down; the water surface
is z = 0. Body frame: x forward, y starboard, z down, the origin at the centre of buoyancy.
Euler angles (zyx): psi yaw (clockwise from +x seen from above), theta pitch (nose up positive),
phi roll (starboard down positive). u, v, w are the body velocity RELATIVE TO THE WATER; p, q, r
the body rates. A positive elevator angle de pitches the nose down (M_uudelta < 0, as (3)); a
positive rudder angle dr pushes the tail to starboard (Y_uudr > 0) and yaws the nose to port
(N_uudr < 0): r < 0, a counter-clockwise turn seen from above.

Modelling choices:

* Surge: u (through the water) is held at u0 by a speed controller (Assumption 2): u_dot = 0,
  the surge equation is not integrated (its lateral terms are taken up by the controller).
* Heave and pitch are EXACTLY autopilot.vehicle's f_w and f_q of (3): the diagonal masses
  m - Z_wdot and I_yy - M_qdot (the cross terms Z_qdot, M_wdot and m x_G are dropped, as (3)
  does), the same terms in the same order, the elevator's moment M_uudelta u^2 de and no
  elevator force, the disturbances (39) scaled by ``disturbance_scale``; PLUS the terms that
  vanish without lateral motion (Fossen's rigid body with y_G = 0, Prestero's added-mass cross
  terms): heave -m v p + m z_G p^2 - m x_G r p + Z_vp v p + Z_rp r p, the restoring
  (W - B) cos(theta) cos(phi); pitch -(I_xx - I_zz) r p + m z_G v r + m x_G v p + M_vp v p +
  M_rp r p, the restoring -x_G W cos(theta) cos(phi) - (z_G W - z_B B) sin(theta).
* Sway, roll and yaw with the full lateral mass matrix
  [[m - Y_vdot, -m z_G, m x_G - Y_rdot], [-m z_G, I_xx - K_pdot, 0], [m x_G - N_vdot, 0,
  I_zz - N_rdot]] (its inverse precomputed once), forces
  Y = -m u r + m w p - m z_G q r - m x_G p q + Y_uv u v + Y_vv v|v| + Y_ur u r + Y_rr r|r|
  + Y_wp w p + Y_pq p q + (W - B) cos(theta) sin(phi) + Y_uudr u^2 dr,
  K = K_pp p|p| - (z_G W - z_B B) cos(theta) sin(phi) + K_prop - (I_zz - I_yy) q r
  - m z_G w p + m z_G u r,
  N = N_uv u v + N_vv v|v| + N_ur u r + N_rr r|r| + N_wp w p + N_pq p q - (I_yy - I_xx) p q
  - m x_G u r + m x_G w p + x_G W cos(theta) sin(phi) + N_uudr u^2 dr.
  The rudder's sway force is kept (Prestero) although (3) drops the elevator's heave force.
* Kinematics: the full Euler-angle 6-DOF, position rate = R(phi, theta, psi) (u, v, w) + the
  current's velocity (NED); phi_dot = p + (q sin phi + r cos phi) tan theta, theta_dot =
  q cos phi - r sin phi, psi_dot = (q sin phi + r cos phi) / cos theta (singular at theta =
  +-90 deg: a diverging state raises PlantError). With phi = psi = 0, v = p = r = 0 they are
  (1): x_dot = u cos theta + w sin theta, z_dot = -u sin theta + w cos theta.
* The current (:class:`sim_plant.models.current.Current`) is horizontal and irrotational; the
  dynamics are written in the relative velocity, which is exact for a constant current
  (Fossen); the force of the water's acceleration under a varying current (its slow random
  walk) is neglected.
* Fins: one angle per pair (elevators de, rudders dr), each with its first-order lag
  (lambda_s, rudder_lambda_s), the rate limit ``fin_rate_limit`` and the mechanical limit
  (fin_max_rad, rudder_max_rad), as plant.py.
* ``couple=False`` drops every lateral -> vertical term: the coupling terms of heave and pitch,
  the cos(phi) of their restoring, and the roll/yaw parts of theta_dot and z_dot (then
  theta_dot = q, z_dot = -u sin theta + w cos theta): z, theta, w, q follow plant.py's (1) and
  (3) whatever the lateral motion does. The horizontal position still turns with psi:
  x_dot = (u cos theta + w sin theta) cos psi - v sin psi (+ current), y_dot likewise. The
  vertical -> lateral terms stay.

The water surface at z = 0 is plant.py's: a step that would take z above 0 ends at z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.vehicle6 import Vehicle6

from .current import Current
from .plant import INITIAL_BOUNDS, STATE_MAX, PlantError, PlantState

__all__ = ["PlantState6", "Plant6", "INITIAL_BOUNDS6", "vertical_state"]


class PlantState6(NamedTuple):
    """x, y, z [m] (NED, z down), phi, theta, psi [rad], u, v, w [m/s] (body, relative to the
    water), p, q, r [rad/s], de, dr [rad] (the elevator pair's and the rudder pair's angles)."""

    x: float
    y: float
    z: float
    phi: float
    theta: float
    psi: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float
    de: float
    dr: float


#: Bounds on an initial state that a user may give: plant.INITIAL_BOUNDS plus the lateral ones.
INITIAL_BOUNDS6: dict[str, tuple[float, float]] = {
    **INITIAL_BOUNDS,
    "y": (-1e5, 1e5),
    "phi": (-math.pi, math.pi),
    "psi": (-2.0 * math.pi, 2.0 * math.pi),
}

_N = len(PlantState6._fields)
_tnew = tuple.__new__

Rhs = Callable[[float, tuple, float, float], tuple]


def vertical_state(s: PlantState6) -> PlantState:
    """The vertical-plane part of a 6-DOF state as plant.py's state (x, z, theta, u, w, q, de)."""
    return _tnew(PlantState, (s.x, s.z, s.theta, s.u, s.w, s.q, s.de))


@dataclass(frozen=True)
class Plant6:
    """RK4 integrator of the 6-DOF model (the module's docstring gives the equations).

    Args:
        vehicle6: the coefficients (autopilot.vehicle6.Vehicle6).
        disturbance_scale: multiplies the vertical disturbances (39); 0 turns them off.
        fin_limit: apply the mechanical limits (fin_max_rad, rudder_max_rad) to the commands.
        max_substep: the control period is split into RK4 steps of at most this [s].
        fin_rate_limit: largest fin rate of both pairs [rad/s]; inf = none.
        current: the ocean current (None: still water).
        couple: False drops every lateral -> vertical coupling term (module docstring).
        k_prop: False drops the propeller torque K_prop.

    Raises:
        PlantError: an option out of range, or ``current`` not a Current.
    """

    vehicle6: Vehicle6
    disturbance_scale: float = 1.0
    fin_limit: bool = True
    max_substep: float = 0.01
    fin_rate_limit: float = math.inf
    current: Current | None = None
    couple: bool = True
    k_prop: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle6, Vehicle6):
            raise PlantError(f"vehicle6 must be a Vehicle6, got {type(self.vehicle6).__name__}")
        if not self.fin_rate_limit > 0:
            raise PlantError(f"fin rate limit {self.fin_rate_limit} must be positive")
        if not math.isfinite(self.disturbance_scale) or not 0.0 <= self.disturbance_scale <= 100:
            raise PlantError(f"disturbance scale {self.disturbance_scale} not in [0, 100]")
        if not (self.max_substep > 0 and math.isfinite(self.max_substep)):
            raise PlantError("max_substep must be positive")
        if self.current is not None and not isinstance(self.current, Current):
            raise PlantError(f"current must be a Current or None, got "
                             f"{type(self.current).__name__}")

    def initial(self, x: float, y: float, z: float, theta: float, psi: float,
                phi: float = 0.0, w: float = 0.0, q: float = 0.0) -> PlantState6:
        """The state at t = 0 with u = u0 (Assumption 2), v = p = r = 0, the fins at neutral.
        Units: m, rad, m/s, rad/s.

        Raises:
            PlantError: a value is non-finite or outside INITIAL_BOUNDS6.
        """
        for name, val in (("x", x), ("y", y), ("z", z), ("phi", phi), ("theta", theta),
                          ("psi", psi), ("w", w), ("q", q)):
            if isinstance(val, bool) or not isinstance(val, (int, float)) \
                    or not math.isfinite(val):
                raise PlantError(f"initial {name} = {val!r} is not a finite number")
            lo, hi = INITIAL_BOUNDS6[name]
            if not lo <= val <= hi:
                raise PlantError(f"initial {name} = {val:g} is outside [{lo:g}, {hi:g}]")
        u0 = self.vehicle6.vertical.u0
        return _tnew(PlantState6, (float(x), float(y), float(z), float(phi), float(theta),
                                   float(psi), u0, 0.0, float(w), 0.0, float(q), 0.0, 0.0, 0.0))

    @property
    def _rhs(self) -> Rhs:
        rhs = self.__dict__.get("_rhs_fn")
        if rhs is None:
            rhs = _make_rhs6(self.vehicle6, self.disturbance_scale, self.fin_rate_limit,
                             self.current, self.couple, self.k_prop)
            object.__setattr__(self, "_rhs_fn", rhs)
        return rhs

    def deriv(self, t: float, s: PlantState6 | tuple, cmd: tuple[float, float]) -> tuple:
        """Time derivative of the state at t [s] with the fin commands cmd = (de_c, dr_c) [rad]
        (as given: not limited; :meth:`clamp_command` is what :meth:`advance` applies)."""
        return self._rhs(t, s, cmd[0], cmd[1])

    def clamp_command(self, cmd: tuple[float, float]) -> tuple[float, float]:
        """The commands (de, dr) [rad] the fins actually receive: a non-finite one is 0; each
        limited to its mechanical limit when ``fin_limit``."""
        v6 = self.vehicle6
        out = []
        for c, lim in ((cmd[0], v6.vertical.fin_max_rad), (cmd[1], v6.rudder_max_rad)):
            c = float(c)
            if not math.isfinite(c):
                c = 0.0
            elif self.fin_limit:
                c = lim if c > lim else (-lim if c < -lim else c)
            out.append(c)
        return out[0], out[1]

    def ground_velocity(self, t: float, s: PlantState6) -> tuple[float, float, float]:
        """The body-frame velocity over ground at t [s]: (u, v, w) + the current rotated into
        the body [m/s] (what a DVL in bottom track measures)."""
        if self.current is None:
            return (s.u, s.v, s.w)
        vx, vy, vz = self.current.velocity_ned(t)
        cf, sf = math.cos(s.phi), math.sin(s.phi)
        ct, st = math.cos(s.theta), math.sin(s.theta)
        cp, sp = math.cos(s.psi), math.sin(s.psi)
        # R^T (vx, vy, vz), R = R_z(psi) R_y(theta) R_x(phi)
        uc = cp * ct * vx + sp * ct * vy - st * vz
        vc = (cp * st * sf - sp * cf) * vx + (cp * cf + sp * st * sf) * vy + ct * sf * vz
        wc = (sp * sf + cp * cf * st) * vx + (sp * st * cf - cp * sf) * vy + ct * cf * vz
        return (s.u + uc, s.v + vc, s.w + wc)

    def advance(self, t: float, s: PlantState6, cmd: tuple[float, float], dt: float,
                fin_end: tuple[float | None, float | None] | None = None) -> PlantState6:
        """Integrate from t over dt [s] with the commands cmd = (de_c, dr_c) [rad] held (RK4,
        substeps <= max_substep).

        ``fin_end`` [rad]: (de, dr) a pair's external servo reported at t + dt: that pair then
        goes linearly from its angle in ``s`` to it, and its command, lag and limit are not used
        (plant.py's semantics, per pair; a None element: that pair follows its model).

        Raises:
            PlantError: dt not a positive finite number, or the state left the finite range (a
                component not finite or beyond STATE_MAX; one line, never OverflowError, a
                math domain error or ZeroDivisionError).
        """
        if not (dt > 0 and math.isfinite(dt)):
            raise PlantError(f"advance: dt = {dt!r} s is not a positive finite number")
        try:
            y = self._advance(t, s, cmd, dt, fin_end)
        except (OverflowError, ValueError, ZeroDivisionError) as exc:
            raise PlantError(f"the vehicle's state diverged at t = {t:.3f} s ({exc}): the "
                             "model is numerically unstable (check the vehicle file)") from None
        lim = STATE_MAX
        for c in y:
            if not -lim <= c <= lim:
                raise PlantError(f"the vehicle's state diverged at t = {t + dt:.3f} s (x, y, z, "
                                 f"phi, theta, psi, u, v, w, p, q, r, de, dr = "
                                 f"{', '.join(f'{c_:.3g}' for c_ in y)}): the model is "
                                 "numerically unstable (check the vehicle file)")
        return y

    def _advance(self, t: float, s: PlantState6, cmd: tuple[float, float], dt: float,
                 fin_end: tuple[float | None, float | None] | None) -> PlantState6:
        """:meth:`advance` without the divergence check."""
        ce, cr = self.clamp_command(cmd)
        rhs = self._rhs
        v6 = self.vehicle6
        end_e = end_r = None
        if fin_end is not None:
            end_e, end_r = fin_end
        y = list(s)
        if end_e is None and v6.vertical.lambda_s <= 0:
            y[12] = ce
        if end_r is None and v6.rudder_lambda_s <= 0:
            y[13] = cr
        if end_e is not None or end_r is not None:
            rate_e = None if end_e is None else (end_e - s[12]) / dt
            rate_r = None if end_r is None else (end_r - s[13]) / dt
            base = rhs

            def line_rhs(t_: float, y_: tuple, ce_: float, cr_: float) -> tuple:
                d = base(t_, y_, ce_, cr_)
                return d[:12] + (d[12] if rate_e is None else rate_e,
                                 d[13] if rate_r is None else rate_r)

            rhs = line_rhs
        n = max(1, math.ceil(dt / self.max_substep - 1e-9))
        hs = dt / n
        hh = 0.5 * hs
        h6 = hs / 6.0
        for i in range(n):
            ti = t + i * hs
            k1 = rhs(ti, y, ce, cr)
            k2 = rhs(ti + hh, [a + hh * b for a, b in zip(y, k1, strict=True)], ce, cr)
            k3 = rhs(ti + hh, [a + hh * b for a, b in zip(y, k2, strict=True)], ce, cr)
            k4 = rhs(ti + hs, [a + hs * b for a, b in zip(y, k3, strict=True)], ce, cr)
            y = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                 for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)]
            if y[2] < 0.0:  # the water surface: the vehicle broaches and stays at z = 0
                y[2] = 0.0
        if end_e is not None:
            y[12] = end_e
        elif v6.vertical.lambda_s <= 0:
            y[12] = ce
        if end_r is not None:
            y[13] = end_r
        elif v6.rudder_lambda_s <= 0:
            y[13] = cr
        return _tnew(PlantState6, y)


def _inverse3(a: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, ...], ...]:
    """The inverse of a non-singular 3x3 matrix (rows), by cofactors."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = -(a10 * a22 - a12 * a20)
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det
    return (
        (c00 * inv, -(a01 * a22 - a02 * a21) * inv, (a01 * a12 - a02 * a11) * inv),
        (c01 * inv, (a00 * a22 - a02 * a20) * inv, -(a00 * a12 - a02 * a10) * inv),
        (c02 * inv, -(a00 * a21 - a01 * a20) * inv, (a00 * a11 - a01 * a10) * inv),
    )


def _make_rhs6(v6: Vehicle6, scale: float, rate_limit: float = math.inf,
               current: Current | None = None, couple: bool = True,
               k_prop: bool = True) -> Rhs:
    """A fast closure (plain floats) evaluating the module's equations: heave and pitch written
    term for term as plant._make_rhs (so that they round identically without lateral motion),
    the lateral equations, the kinematics, the fin lags and (39)."""
    veh = v6.vertical
    m = veh.m
    # --- vertical, exactly as plant._make_rhs ---
    inv_w = 1.0 / (m - veh.Z_wdot)
    inv_q = 1.0 / (veh.I_yy - veh.M_qdot)
    mzg = m * veh.z_G
    mxg = m * veh.x_G
    Zuq, Zuw, Zww, Zqq, WB = veh.Z_uq, veh.Z_uw, veh.Z_ww, veh.Z_qq, veh.W - veh.B
    Muq, Muw, Mww, Mqq = veh.M_uq, veh.M_uw, veh.M_ww, veh.M_qq
    xGW = veh.x_G * veh.W
    zGWB = veh.z_G * veh.W - v6.z_B * veh.B  # = z_G W when z_B = 0 (exactly)
    Mud = veh.M_uudelta
    aw, aq = veh.a_w * scale, veh.a_q * scale
    damp, dom = veh.d_amp, veh.d_omega
    lam_e = veh.lambda_s
    # --- coupling into heave and pitch ---
    Zvp, Zrp, Mvp, Mrp = v6.Z_vp, v6.Z_rp, v6.M_vp, v6.M_rp
    Ixx_Izz = v6.I_xx - v6.I_zz
    # --- lateral ---
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = _inverse3(v6.lateral_mass_matrix())
    Yuv, Yvv, Yur, Yrr, Ywp, Ypq = v6.Y_uv, v6.Y_vv, v6.Y_ur, v6.Y_rr, v6.Y_wp, v6.Y_pq
    Nuv, Nvv, Nur, Nrr, Nwp, Npq = v6.N_uv, v6.N_vv, v6.N_ur, v6.N_rr, v6.N_wp, v6.N_pq
    Kpp = v6.K_pp
    Kprop = v6.K_prop if k_prop else 0.0
    Izz_Iyy = v6.I_zz - veh.I_yy
    Iyy_Ixx = veh.I_yy - v6.I_xx
    Yud, Nud = v6.Y_uudr, v6.N_uudr
    lam_r = v6.rudder_lambda_s
    cos, sin = math.cos, math.sin
    if current is None:
        cur = None
        cvx = cvy = 0.0
    elif current.is_constant:
        cur = None
        cvx, cvy, _ = current.velocity_ned(0.0)
    else:
        cur = current.velocity_ned
        cvx = cvy = 0.0

    def rhs(t: float, s, ce: float, cr: float) -> tuple:
        x, y, z, ph, th, ps, u, v, w, p, q, r, de, dr = s
        d = 1.0 + damp * sin(dom * t)
        ct, st = cos(th), sin(th)
        cf, sf = cos(ph), sin(ph)
        aw_ = abs(w)
        aq_ = abs(q)
        if couple:
            cwz = -m * v * p + mzg * p * p - mxg * r * p + Zvp * v * p + Zrp * r * p
            cmq = -Ixx_Izz * r * p + mzg * v * r + mxg * v * p + Mvp * v * p + Mrp * r * p
            ctf = ct * cf
        else:
            cwz = cmq = 0.0
            ctf = ct
        w_dot = (
            mzg * q * q + m * u * q + Zuq * u * q + Zuw * u * w + Zww * w * aw_
            + Zqq * q * aq_ + WB * ctf + cwz
        ) * inv_w + aw * d
        q_dot = (
            -mxg * u * q - mzg * w * q + Muq * u * q + Muw * u * w + Mww * w * aw_
            + Mqq * q * aq_ - xGW * ctf - zGWB * st + cmq
        ) * inv_q + aq * d + Mud * u * u * inv_q * de
        # lateral: forces, then the inverse mass matrix
        ctsf = ct * sf
        uu = u * u
        Y = (-m * u * r + m * w * p - mzg * q * r - mxg * p * q + Yuv * u * v + Yvv * v * abs(v)
             + Yur * u * r + Yrr * r * abs(r) + Ywp * w * p + Ypq * p * q + WB * ctsf
             + Yud * uu * dr)
        K = (Kpp * p * abs(p) - zGWB * ctsf + Kprop - Izz_Iyy * q * r - mzg * w * p
             + mzg * u * r)
        N = (Nuv * u * v + Nvv * v * abs(v) + Nur * u * r + Nrr * r * abs(r) + Nwp * w * p
             + Npq * p * q - Iyy_Ixx * p * q - mxg * u * r + mxg * w * p + xGW * ctsf
             + Nud * uu * dr)
        v_dot = i00 * Y + i01 * K + i02 * N
        p_dot = i10 * Y + i11 * K + i12 * N
        r_dot = i20 * Y + i21 * K + i22 * N
        # fins
        de_dot = (ce - de) / lam_e if lam_e > 0 else 0.0
        if de_dot > rate_limit:
            de_dot = rate_limit
        elif de_dot < -rate_limit:
            de_dot = -rate_limit
        dr_dot = (cr - dr) / lam_r if lam_r > 0 else 0.0
        if dr_dot > rate_limit:
            dr_dot = rate_limit
        elif dr_dot < -rate_limit:
            dr_dot = -rate_limit
        # kinematics
        cp, sp = cos(ps), sin(ps)
        if cur is None:
            vx, vy = cvx, cvy
        else:
            vx, vy, _ = cur(t)
        qsrc = q * sf + r * cf
        if couple:
            x_dot = cp * ct * u + (cp * st * sf - sp * cf) * v + (sp * sf + cp * cf * st) * w
            y_dot = sp * ct * u + (cp * cf + sf * st * sp) * v + (st * sp * cf - cp * sf) * w
            z_dot = -st * u + ctsf * v + ctf * w
            th_dot = q * cf - r * sf
        else:
            hs_ = u * ct + w * st
            x_dot = hs_ * cp - v * sp
            y_dot = hs_ * sp + v * cp
            z_dot = -u * st + w * ct
            th_dot = q
        if cur is not None or vx != 0.0 or vy != 0.0:
            x_dot += vx
            y_dot += vy
        return (x_dot, y_dot, z_dot, p + qsrc * (st / ct), th_dot, qsrc / ct,
                0.0, v_dot, w_dot, p_dot, q_dot, r_dot, de_dot, dr_dot)

    return rhs
