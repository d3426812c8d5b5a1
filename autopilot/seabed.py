"""The seabed estimator and the online path (beyond the paper): bottom following from the
vehicle's own down-looking ranges. Pure; part of the core (:func:`autopilot.core.step` calls
:func:`update` and :func:`generator_target`, :func:`advance`; the C mirror is
``firmware_c/src/auv_seabed.c``). Docs: ``docs/bottom-following.md``.

**What is estimated.** The bottom depth b(x) [m, down] along track, on a ring of
``SB_N_CELLS`` cells of ``SB_CELL_M`` metres that moves with the vehicle (a cell is recycled
when a reading lands ``SB_N_CELLS x SB_CELL_M`` ahead of it). Each range reading of beam j
(0 the altimeter, 1-4 the DVL's Janus beams, tilt ``SB_DVL_TILT_DEG``, azimuths 0, 90, 180,
270 deg) becomes one bottom point from the pose at its measurement time (the filtered state
extrapolated back over its age with the kinematics (1)): with the beam's direction in the
vertical plane (roll 0, the seabed uniform across track)

    dx = cos(theta) sin(b) cos(a) + sin(theta) cos(b),  dz = -sin(theta) sin(b) cos(a) + cos(theta) cos(b)
    x_hit = x + r dx,  b_hit = z + r dz.

The fore beam sees ``altitude x tan(30 deg)`` ahead, the aft beam as far behind.

**Rejection, with a reason** (``SHARED.sb_reject``, counted per reason): no return, stale,
out of range, grazing geometry, and the gate: a point further than ``SB_GATE_M`` from the
estimate at its x (its cell, else the nearest filled cell behind) is an outlier, unless it is
the ``SB_GATE_N``-th consecutive gated reading of its beam and each agrees with the one before
within SB_GATE_M (a step in the seabed, or a drop whose readings deepen one after the other:
told from outliers, which do not agree with each other): then it restarts its cell.

**How fast it forgets.** A cell is the running mean of its first ``SB_FORGET_N`` readings,
then an exponential mean of weight ``1/SB_FORGET_N`` per reading; cells are forgotten when
recycled. Nothing forgets with time alone: a stopped sensor leaves the last estimate, and the
supervisor's mode machine (:mod:`autopilot.bottom`) reads the age of the last accepted reading.

**The online path** is a :class:`LocalPath`: x_d(s) = s (s in metres along x), z_d(s) a C1
curve with bounded, piecewise-constant second derivative, generated along s by the critically
damped second-order law

    z_d''_cmd = clip(SB_WN^2 (z_t - z_d) - 2 SB_WN z_d', +-SB_CURV),  |z_d'| <= tan(SB_SLOPE_DEG),

integrated over ds = h s_dot (10) after each step, z_d'' following z_d''_cmd through a
first-order low-pass along s of SB_CURV_TAU_M metres (so the curvature, and the pitch rate
(11) asks, has no steps when the estimate moves). The target z_t depends on the mode: TRACK
``b_hat(s + SB_LOOK_M) - SB_ALT_M`` (the look-ahead cancels the generator's lag 2/SB_WN on a
ramp; beyond the last estimate a rising terrain is extrapolated with its measured rise, a
falling one is not; no estimate: hold), low-passed along s over SB_TGT_TAU_M metres while
TRACK lasts (the estimate's cell-to-cell noise stays out of the curvature), HOLD the depth held when the mode began, CLIMB / STEEP
far above (the path climbs at its slope limit); in CLOSE (the fin climbs, overriding the law)
the path is anchored to the vehicle (its depth, its flight-path slope, no curvature). What the guidance (5)-(13) may assume: p_d is C1,
|p_d'| = sqrt(1 + z_d'^2) in [1, 1/cos(SB_SLOPE_DEG)], the curvature (6) is bounded by
SB_CURV, piecewise constant over a step and changes by at most |ds|/(SB_CURV_TAU_M + |ds|) of
its range per step (so q_d of (11) has no kappa-dot term and no steps), and the path
is only known at the virtual target (its Taylor expansion elsewhere).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import SHARED, Params

__all__ = [
    "N_BEAMS", "N_CELLS", "LOOKBACK", "REJECT", "N_REJECT", "MODE", "MODE_NAMES",
    "RangeInput", "SeabedState", "SeabedTerms", "LocalPath", "beam_dirs", "initial",
    "update", "lookup", "lookup_cell", "generator_target", "advance", "NO_RANGES",
]

N_BEAMS: int = SHARED.limits["SB_N_BEAMS"]
N_CELLS: int = SHARED.limits["SB_N_CELLS"]
LOOKBACK: int = SHARED.limits["SB_LOOKBACK"]
#: rejection reason -> index of SeabedState.rejected
REJECT = SHARED.sb_reject
N_REJECT: int = SHARED.limits["SB_N_REJECT"]
#: bottom-following mode name -> value (the supervisor's; autopilot.bottom)
MODE = SHARED.bf_mode
MODE_NAMES: tuple[str, ...] = tuple(sorted(MODE, key=MODE.get))
_TRACK, _HOLD, _CLOSE = MODE["TRACK"], MODE["HOLD"], MODE["CLOSE"]
_R_NO_RETURN, _R_STALE, _R_RANGE, _R_GEOM, _R_GATE = (
    REJECT[k] for k in ("NO_RETURN", "STALE", "RANGE", "GEOMETRY", "GATE"))
#: a beam whose direction has dz below this (less than 5.7 deg below the horizontal) is grazing
_DZ_MIN = SHARED.consts["SB_DZ_MIN"]
#: an age down to -1 ms is the link's time resolution (DISTANCE_SENSOR's time_boot_ms), not a
#: reading from the future
_AGE_TOL_S = SHARED.consts["SB_AGE_TOL_S"]
#: the climbing modes aim this far above the path (the slope limit then sets the climb)
_CLIMB_AIM_M = SHARED.consts["SB_CLIMB_AIM_M"]
#: the forward envelope's slope, as a fraction of the climb limit: the generator follows a
#: ramp with a lag, which it can only make up below its slope limit
_ENV_FRAC = 0.6
#: a forward return whose lower-edge point stands this fraction of SB_ALT_M above the bottom
#: under the vehicle is from something standing up, not the floor: it goes on the beam's axis
_FWD_UP = 0.25
_NAN = math.nan
_floor = math.floor


class RangeInput(NamedTuple):
    """The seabed inputs of one step: the supervisor's bottom-following ``mode``
    (``SHARED.bf_mode``) and, per beam, the range of a reading delivered at this step ``r``
    [m] (NaN: no reading at this step; 0 or below: the sensor reported no return) and its
    ``age`` [s] (control time - measurement time); and the forward-looking sonar's reading
    ``fwd_r`` [m] (the first return in its beam along the body's x axis, MAVLink
    ``MAV_SENSOR_ROTATION_NONE``; NaN: no reading at this step, <= 0: no return within its
    range) and its ``fwd_age`` [s]. A vehicle without a forward sonar leaves them NaN."""

    mode: int
    r: tuple[float, ...]
    age: tuple[float, ...]
    fwd_r: float = math.nan
    fwd_age: float = 0.0


#: no reading at this step, mode TRACK
NO_RANGES = RangeInput(_TRACK, (_NAN,) * N_BEAMS, (0.0,) * N_BEAMS)


class SeabedState(NamedTuple):
    """The estimator's grid and the path generator's state (m, s)."""

    cell_i: tuple[float, ...]  # N_CELLS: absolute cell index floor(x / SB_CELL_M) held
    cell_b: tuple[float, ...]  # N_CELLS: bottom depth estimate [m]
    cell_n: tuple[float, ...]  # N_CELLS: readings averaged (0: empty), at most SB_FORGET_N
    z0: float  # m, the path's depth z_d at the core's s
    z1: float  # the path's slope dz_d/ds at s
    z_hold: float  # m, the depth HOLD holds (set when HOLD begins)
    mode: int  # the mode of the last step
    t_valid: float  # s, measurement time of the newest reading ever accepted (an older one
    # accepted later does not move it back; valid when accepted > 0)
    accepted: int  # readings accepted
    rejected: tuple[int, ...]  # N_REJECT: readings rejected, per reason
    pend_b: tuple[float, ...]  # N_BEAMS: bottom depth of the last gated reading of the beam's
    # current run [m] (meaningful while pend_n > 0)
    pend_n: tuple[int, ...]  # N_BEAMS: consecutive agreeing gated readings of the beam
    z2: float = 0.0  # 1/m, the path's z_d'' at s: the generator's command low-passed along s
    zt: float = 0.0  # m, the generator's target of the last step (TRACK: low-passed along s)
    zt_s: float = 0.0  # m, the virtual target's s at that step
    # the forward sonar's obstacle: the newest accepted forward return (NaN: none)
    fwd_x: float = _NAN  # m, its along-track x (on the beam's lower edge)
    fwd_b: float = _NAN  # m, its depth
    fwd_px: float = 0.0  # m, x of the last reading of the current run of unconfirmed returns
    fwd_pb: float = 0.0  # m, its depth
    fwd_pn: int = 0  # readings in that run, each agreeing with the one before
    fwd_nr: int = 0  # consecutive forward readings without a return


class SeabedTerms(NamedTuple):
    """The estimator's and generator's terms at one step, for the log and the supervisor."""

    b_under: float  # m, estimated bottom depth under the vehicle (NaN: no estimate)
    alt_hat: float  # m, estimated altitude b_under - z (NaN: no estimate)
    alt_min: float  # m, the smallest estimated altitude from under the vehicle to SB_LOOK_M
    # ahead (the nearest estimate behind x + SB_LOOK_M; NaN: no estimate under the vehicle)
    b_ahead: float  # m, estimated bottom at s + SB_LOOK_M (a rising terrain extrapolated
    # beyond the last estimate; NaN: none)
    rise: float  # terrain rise ahead: (b(x) - b(x + L)) / (their cells' distance), positive
    # shallower ahead, from the cells the two estimates come from; 0: unknown or < 2 cells apart
    z_t: float  # m, the generator's target
    z2: float  # 1/m, the path's z_d'' at this step (SeabedState.z2)
    z2_cmd: float  # 1/m, the generator's command (limited to +-SB_CURV) the path's z_d'' follows
    t_valid: float  # s, measurement time of the newest accepted reading (NaN: none yet)
    accepted: int
    rejected: tuple[int, ...]
    z_env: float = _NAN  # m, the forward obstacle's bound on the path's depth at s (NaN: none)


class LocalPath(NamedTuple):
    """The online path around the virtual target s0: x_d = s, z_d = z0 + z1 d + z2 d^2 / 2,
    d = s - s0 (a :class:`autopilot.path.Path`)."""

    s0: float
    z0: float
    z1: float
    z2: float

    def derivs(self, s: float) -> tuple[float, float, float, float, float, float]:
        d = s - self.s0
        return (s, self.z0 + self.z1 * d + 0.5 * self.z2 * d * d, 1.0, self.z1 + self.z2 * d,
                0.0, self.z2)


def beam_dirs(p: Params) -> tuple[tuple[float, float], ...]:
    """Per beam (sin(tilt) cos(azimuth), cos(tilt)): the body-frame forward and down parts of
    its direction (the altimeter straight down, the DVL beams fore, starboard, aft, port)."""
    return p.derived.beam_dirs  # computed once per parameter set (autopilot.params.derive)


def initial(z: float, s: float = 0.0) -> SeabedState:
    """An empty grid; the path starts level at the vehicle's depth z [m] at the virtual
    target's s [m], and so does the generator's target."""
    return SeabedState((0.0,) * N_CELLS, (0.0,) * N_CELLS, (0.0,) * N_CELLS, z, 0.0, z, _TRACK,
                       0.0, 0, (0,) * N_REJECT, (0.0,) * N_BEAMS, (0,) * N_BEAMS, 0.0, z, s)


def _slot(i: float) -> int:
    return int(i - N_CELLS * _floor(i / N_CELLS))


def lookup(sb: SeabedState, x: float, cell: float) -> float:
    """The bottom estimate at x [m]: its cell's, else the nearest filled cell at most
    LOOKBACK cells behind; NaN when there is none."""
    return lookup_cell(sb, x, cell)[0]


def lookup_cell(sb: SeabedState, x: float, cell: float) -> tuple[float, float]:
    """(bottom estimate [m], index of the cell it comes from) at x [m], as :func:`lookup`;
    (NaN, NaN) when there is none."""
    qx = x / cell
    if not math.isfinite(qx):
        return _NAN, _NAN
    j = float(_floor(qx))
    return _walk(sb.cell_i, sb.cell_b, sb.cell_n, j, _slot(j))


def _walk(ci, cb, cn, j: float, sl: int) -> tuple[float, float]:
    """(estimate, cell index) of the first filled cell from cell j (in slot sl) back over
    LOOKBACK cells (the ring's slots down); (NaN, NaN) when there is none."""
    for _ in range(LOOKBACK + 1):
        if ci[sl] == j and cn[sl] > 0.0:
            return cb[sl], j
        j -= 1.0
        sl = sl - 1 if sl else N_CELLS - 1
    return _NAN, _NAN


def update(p: Params, sb: SeabedState, rng: RangeInput, t: float, x: float, z: float,
           theta: float, u: float, w: float, q: float) -> SeabedState:
    """Fold the step's readings into the grid (module doc). The pose (x, z [m], theta [rad])
    and rates (u, w [m/s], q [rad/s]) are the core's filtered ones at control time t [s]."""
    r_in, a_in = rng.r, rng.age
    dirs = p.derived.beam_dirs
    new = None
    for j in range(N_BEAMS):
        r = r_in[j]
        if r != r:  # NaN: no reading of this beam at this step
            continue
        if new is None:
            new = [list(sb.cell_i), list(sb.cell_b), list(sb.cell_n), list(sb.rejected),
                   list(sb.pend_b), list(sb.pend_n), sb.accepted, sb.t_valid]
        rej = new[3]
        pb, pn = new[4], new[5]
        if r <= 0.0:
            rej[_R_NO_RETURN] += 1
            pn[j] = 0  # any outcome but the gate ends the beam's run of gated readings
            continue
        a = a_in[j]
        if not (-_AGE_TOL_S <= a <= p.sb_max_age_s):
            rej[_R_STALE] += 1
            pn[j] = 0
            continue
        if a < 0.0:  # within the link's 1 ms time resolution: now
            a = 0.0
        if not (p.sb_r_min_m <= r <= p.sb_r_max_m):
            rej[_R_RANGE] += 1
            pn[j] = 0
            continue
        # the pose at the measurement time: back along the kinematics (1) over the age a
        th = theta - a * q
        ct, st = math.cos(theta), math.sin(theta)
        xm = x - a * (u * ct + w * st)
        zm = z - a * (w * ct - u * st)
        ct, st = math.cos(th), math.sin(th)
        hx, hz = dirs[j]
        dz = hz * ct - hx * st
        dx = hx * ct + hz * st
        xh = xm + r * dx
        bh = zm + r * dz
        cell = p.sb_cell_m
        qx = xh / cell
        if not (dz >= _DZ_MIN and math.isfinite(qx) and math.isfinite(bh)):
            # grazing, or a point that is not a place (absurd rates or positions)
            rej[_R_GEOM] += 1
            pn[j] = 0
            continue
        ci, cb, cn = new[0], new[1], new[2]
        i = float(_floor(qx))
        sl = _slot(i)
        fresh = not (ci[sl] == i and cn[sl] > 0.0)
        # the prediction: the cell's estimate, else the nearest filled cell behind
        pred = _walk(ci, cb, cn, i, sl)[0]
        if pred == pred and abs(bh - pred) > p.sb_gate_m:
            # gated: an outlier, unless SB_GATE_N consecutive readings of the beam agree,
            # each with the one before (a step in the seabed, or a steep drop whose readings
            # deepen from one to the next; isolated outliers do not agree with each other)
            if pn[j] > 0 and abs(bh - pb[j]) <= p.sb_gate_m:
                pn[j] += 1
                pb[j] = bh
            else:
                pn[j] = 1
                pb[j] = bh
            if pn[j] < p.sb_gate_n:
                rej[_R_GATE] += 1
                continue
            fresh = True  # a real change of the seabed: the cell restarts from this reading
        pn[j] = 0
        if fresh:
            ci[sl], cb[sl], cn[sl] = i, bh, 1.0
        else:
            n = cn[sl] + 1.0
            if n > p.sb_forget_n:
                n = p.sb_forget_n
            cn[sl] = n
            cb[sl] = cb[sl] + (bh - cb[sl]) / n
        tm = t - a  # the newest accepted reading's measurement time
        if new[6] == 0 or tm > new[7]:
            new[7] = tm
        new[6] += 1
    if new is not None:
        sb = sb._replace(cell_i=tuple(new[0]), cell_b=tuple(new[1]), cell_n=tuple(new[2]),
                         rejected=tuple(new[3]), pend_b=tuple(new[4]), pend_n=tuple(new[5]),
                         accepted=new[6], t_valid=new[7])
    fx = sb.fwd_x
    if fx == fx and x >= fx:
        sb = sb._replace(fwd_x=_NAN, fwd_b=_NAN)  # passed: the down-looking beams have it
    if len(rng) > 3:
        fr = rng[3]
        if fr == fr:
            sb = _forward(p, sb, fr, rng[4], x, z, theta, u, w, q)
    return sb


def _forward(p: Params, sb: SeabedState, r: float, a: float, x: float, z: float,
             theta: float, u: float, w: float, q: float) -> SeabedState:
    """Fold one forward-sonar reading (range r [m], age a [s]) into the obstacle (module doc):
    a return is the bottom point on the beam's lower edge (SB_FWD_HALF_DEG below the body's
    x axis) from the pose at its measurement time: the first return of a cone over a bottom
    below it; on its axis when that point stands more than _FWD_UP SB_ALT_M above the bottom
    under the vehicle; it replaces the obstacle when it agrees
    with it within SB_GATE_M (in x and depth), or when SB_GATE_N returns in a row agree, each
    with the one before (so an isolated spurious return moves nothing); SB_GATE_N readings in
    a row without a return forget it. Counted as the beams' readings (accepted, rejected)."""
    rej = sb.rejected
    if r <= 0.0:
        nr = sb.fwd_nr + 1
        rj = list(rej)
        rj[_R_NO_RETURN] += 1
        if nr >= p.sb_gate_n:
            return sb._replace(fwd_x=_NAN, fwd_b=_NAN, fwd_pn=0, fwd_nr=nr, rejected=tuple(rj))
        return sb._replace(fwd_pn=0, fwd_nr=nr, rejected=tuple(rj))
    why = -1
    if not (-_AGE_TOL_S <= a <= p.sb_max_age_s):
        why = _R_STALE
    elif not (p.sb_r_min_m <= r):
        why = _R_RANGE
    if why >= 0:
        rj = list(rej)
        rj[why] += 1
        return sb._replace(fwd_pn=0, rejected=tuple(rj))
    if a < 0.0:
        a = 0.0
    ct, st = math.cos(theta), math.sin(theta)
    xm = x - a * (u * ct + w * st)
    zm = z - a * (w * ct - u * st)
    th = theta - a * q
    ct, st = math.cos(th), math.sin(th)
    hx, hz = p.derived.sb_fwd_dir
    xh = xm + r * (hx * ct + hz * st)
    bh = zm + r * (hz * ct - hx * st)
    # a return from something that stands up from the bottom (its lower-edge point more than
    # _FWD_UP SB_ALT_M above the bottom under the vehicle: a floor return is at it) did not
    # come from the lower edge; it is put on the beam's axis, the body x axis, as high as the
    # cone can say it is (climb early rather than late: a wall at the vehicle's depth is seen
    # on the lower edge only r sin(SB_FWD_HALF_DEG) too deep)
    b_u = lookup(sb, x, p.sb_cell_m)
    if b_u == b_u and bh < b_u - _FWD_UP * p.sb_alt_m:
        xh = xm + r * ct
        bh = zm - r * st
    if not (math.isfinite(xh) and math.isfinite(bh)):
        rj = list(rej)
        rj[_R_GEOM] += 1
        return sb._replace(fwd_pn=0, rejected=tuple(rj))
    g = p.sb_gate_m
    fx, fb = sb.fwd_x, sb.fwd_b
    if fx == fx and abs(xh - fx) <= g and abs(bh - fb) <= g:
        return sb._replace(fwd_x=xh, fwd_b=bh, fwd_pn=0, fwd_nr=0, accepted=sb.accepted + 1)
    pn = sb.fwd_pn
    if pn > 0 and abs(xh - sb.fwd_px) <= g and abs(bh - sb.fwd_pb) <= g:
        pn += 1
    else:
        pn = 1
    if pn >= p.sb_gate_n:  # a new track
        return sb._replace(fwd_x=xh, fwd_b=bh, fwd_pn=0, fwd_nr=0, accepted=sb.accepted + 1)
    rj = list(rej)
    rj[_R_GATE] += 1
    return sb._replace(fwd_px=xh, fwd_pb=bh, fwd_pn=pn, fwd_nr=0, rejected=tuple(rj))


def generator_target(p: Params, sb: SeabedState, mode: int, s: float, x: float, z: float,
                     gamma: float = 0.0, lim: tuple[float, float] | None = None
                     ) -> tuple[SeabedState, SeabedTerms, LocalPath]:
    """The path of this step at the virtual target s [m] and the estimator's terms at the
    vehicle (x, z [m], filtered; gamma [rad] its flight-path angle theta - alpha, nose-up
    positive). ``mode``: the supervisor's bottom-following mode. In CLOSE (the fin climbs,
    overriding the law) the path is anchored to the vehicle: its depth, its slope -tan(gamma)
    (within the slope limit), no curvature, so that the law takes over from where the vehicle
    is when CLOSE ends. ``lim``: the path's (climb, descent) slope limits, tan (the core's
    ``CoreConfig.sb_lim``, from the vehicle model: :mod:`autopilot.trim`); None: the caps
    tan(SB_SLOPE_DEG), tan(SB_DESC_DEG)."""
    cell = p.sb_cell_m
    look = p.sb_look_m
    b_under, i_u = lookup_cell(sb, x, cell)
    # the terrain's rise between the cells the estimates come from (at least 2 cells apart)
    rise = 0.0
    b_f, i_f = lookup_cell(sb, x + look, cell)
    if b_f == b_f and b_under == b_under and i_f - i_u >= 2.0:
        rise = (b_under - b_f) / ((i_f - i_u) * cell)
    # the bottom at the look-ahead point; beyond the last estimate (the fore beam sees
    # altitude x tan(tilt) ahead) a rising terrain is extrapolated with its rise (a falling
    # one is not: descending before seeing the bottom is not safe)
    xa = s + look
    b_ahead, i_a = lookup_cell(sb, xa, cell)
    if rise > 0.0 and b_ahead == b_ahead:
        gap = xa - (i_a + 0.5) * cell
        if gap > 0.0:
            b_ahead = b_ahead - rise * gap
    z0, z1 = sb.z0, sb.z1
    if mode == _CLOSE:
        m, md = lim if lim is not None else (p.derived.sb_slope_tan, p.derived.sb_desc_tan)
        # -tan(gamma) as -sin/cos (the sin and cos the core links anyway: no tan in the
        # firmware image); NaN (a NaN gamma, cos 0) is 0
        z1 = -math.sin(gamma) / math.cos(gamma) if math.isfinite(gamma) else 0.0
        if not z1 == z1:
            z1 = 0.0
        z1 = md if z1 > md else (-m if z1 < -m else z1)
        z0 = z
        sb = sb._replace(z0=z0, z1=z1, z2=0.0)
    z_hold = sb.z_hold
    if mode == _TRACK:
        z_t = b_ahead - p.sb_alt_m if b_ahead == b_ahead else z0
        tau = p.sb_tgt_tau_m
        if sb.mode == _TRACK and tau > 0.0:
            # the target low-passed along s (SB_TGT_TAU_M), outside the generator's loop: the
            # estimate's cell-to-cell noise does not reach the curvature. Its input leads by
            # tau along the terrain's rise, so that on a ramp it does not lag (a first-order
            # low-pass of a ramp lags tau x slope). Entering TRACK it starts from the
            # estimate itself
            zt = sb.zt
            a = abs(s - sb.zt_s)
            z_t = zt + (a / (tau + a)) * (z_t - tau * rise - zt)
    elif mode == _HOLD:
        if sb.mode != _HOLD:
            z_hold = z0
        z_t = z_hold
    elif mode == _CLOSE:
        z_t = z0
    else:  # CLIMB, STEEP (and an unknown mode): climb at the slope limit
        z_t = z0 - _CLIMB_AIM_M
    # the forward obstacle's envelope: the path must be SB_ALT_M above it when it gets there,
    # climbing at m = _ENV_FRAC x the climb limit, after the curvature SB_CURV has turned it
    # to that slope (m^2 / (2 SB_CURV) of depth), SB_LOOK_M early (the generator's lag):
    # z_d(s) <= b_f - SB_ALT_M + m (x_f - s - SB_LOOK_M) - m^2 / (2 SB_CURV); TRACK's and
    # HOLD's targets no deeper than that
    z_env = _NAN
    fx = sb.fwd_x
    if fx == fx and mode != _CLOSE:
        mc = _ENV_FRAC * (lim[0] if lim is not None else p.derived.sb_slope_tan)
        z_env = sb.fwd_b - p.sb_alt_m + mc * (fx - s - look) - mc * mc / (2.0 * p.sb_curv)
        if z_env < z_t and (mode == _TRACK or mode == _HOLD):
            z_t = z_env
    if mode == _CLOSE:
        z2 = 0.0
    else:
        wn = p.sb_wn
        dzt = z_t - z0
        z2 = wn * wn * dzt - 2.0 * wn * z1
        c = p.sb_curv
        # the braking curve: the law above is the slope command z1_d = (wn / 2) dz, tracked
        # with gain 2 wn; beyond |dz| = 4 c / wn^2 the slope from which the curvature c still
        # levels off at the target is sqrt(2 c |dz| - 4 c^2 / wn^2) (continuous with
        # (wn / 2) dz there), and the command is no steeper towards the target than that
        # one's (ArduPilot's sqrt_controller shape), descending (dz > 0) and climbing
        lin = 4.0 * c / (wn * wn)
        if dzt > lin:
            zb = 2.0 * wn * (math.sqrt(2.0 * c * dzt - c * lin) - z1)
            if zb < z2:
                z2 = zb
        elif dzt < -lin:
            zb = 2.0 * wn * (-math.sqrt(-2.0 * c * dzt - c * lin) - z1)
            if zb > z2:
                z2 = zb
        if z2 > c:
            z2 = c
        elif z2 < -c:
            z2 = -c
    sb = sb._replace(z_hold=z_hold, mode=mode, zt=z_t, zt_s=s)
    z2p = sb.z2
    # the smallest altitude over the estimate from under the vehicle to SB_LOOK_M ahead
    b_min = b_f if (b_f == b_f and b_f < b_under) else b_under
    terms = SeabedTerms(b_under, b_under - z, b_min - z, b_ahead, rise, z_t, z2p, z2,
                        sb.t_valid if sb.accepted > 0 else _NAN, sb.accepted, sb.rejected,
                        z_env)
    return sb, terms, LocalPath(s, z0, z1, z2p)


def advance(p: Params, sb: SeabedState, z2_cmd: float, ds: float,
            lim: tuple[float, float] | None = None) -> SeabedState:
    """The path's depth and slope after the virtual target moved ds [m] with its z_d''
    (``sb.z2``), the slope held within [-climb, descent] of ``lim`` (the climb and descent
    limits, tan; None: the caps tan(SB_SLOPE_DEG), tan(SB_DESC_DEG); z down); then z_d'' moves towards the generator's command z2_cmd [1/m]
    by a first-order low-pass along s of SB_CURV_TAU_M metres (0: it is the command)."""
    m, md = lim if lim is not None else (p.derived.sb_slope_tan, p.derived.sb_desc_tan)
    z1 = sb.z1
    z2 = sb.z2
    z1n = z1 + z2 * ds
    if z1n > md:
        z1n = md
    elif z1n < -m:
        z1n = -m
    tau = p.sb_curv_tau_m
    if tau > 0.0:
        ads = abs(ds)
        z2n = z2 + (ads / (tau + ads)) * (z2_cmd - z2)
    else:
        z2n = z2_cmd
    return sb._replace(z0=sb.z0 + 0.5 * (z1 + z1n) * ds, z1=z1n, z2=z2n)
