"""Bottom-following modes and their safety (beyond the paper): the supervisor's part of bottom
following. Pure: ``bottom_mode(params, state, t, terms) -> (state', mode, events)``; the core's
path generator (:mod:`autopilot.seabed`) flies the mode, and in CLOSE the cycle replaces the
fin command by a climb at SB_CLIMB_DEG (:func:`close_fin`).

| mode | entered when | the vehicle | left when |
|---|---|---|---|
| TRACK | otherwise | follows b_hat(x) - SB_ALT_M | - |
| HOLD | no accepted reading for SB_LOST_S | holds the path's depth | a reading is accepted |
| CLIMB | still none after SB_LOST_S + SB_HOLD_S | the path climbs at its climb limit (autopilot.trim) | a reading is accepted |
| STEEP | the terrain ahead rises steeper than SB_STEEP_DEG | the path climbs at its climb limit at once (climb early) | the rise is below 0.8 SB_STEEP_DEG (at most SB_SLOPE_DEG) and the altitude is back above SB_CLOSE_EXIT x SB_ALT_M (TRACK's generator then levels off at the set-point without overshoot) |
| CLOSE | the smallest estimated altitude, under the vehicle or up to SB_LOOK_M ahead, < SB_CLOSE_FRAC x SB_ALT_M | the fin climbs at SB_CLIMB_DEG pitch; the path is anchored to the vehicle | that altitude > SB_CLOSE_EXIT x SB_ALT_M |

Priority: CLOSE (a fresh estimate below the minimum) over lost (HOLD, CLIMB) over STEEP
over TRACK. Every transition is an event text ``BOTTOM <old> -> <new> at t=...s: <why>``
(STATUSTEXT, the log's ``bf_mode`` column, the summary's ``bottom_events``). Times are the
runtime's clock [s]; nothing here reads a clock.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .fallback import pitch_loop
from .params import Params
from .seabed import MODE, MODE_NAMES, SeabedTerms

__all__ = ["BottomState", "bottom_mode", "close_fin", "TRACK", "HOLD", "CLIMB", "STEEP",
           "CLOSE"]

TRACK, HOLD, CLIMB, STEEP, CLOSE = (MODE[k] for k in ("TRACK", "HOLD", "CLIMB", "STEEP", "CLOSE"))


class BottomState(NamedTuple):
    mode: int = TRACK
    start_t: float | None = None  # first call: "never had a return" counts from here [s]
    transitions: int = 0


def bottom_mode(p: Params, bs: BottomState, t: float, terms: SeabedTerms | None
                ) -> tuple[BottomState, int, tuple[str, ...]]:
    """The mode at time t [s] from the estimator's terms of the last step (None: no step yet).
    Never raises on odd inputs (non-finite terms count as unknown)."""
    start = t if bs.start_t is None else bs.start_t
    alt_set = p.sb_alt_m
    if terms is None:
        t_valid, alt, alt_min, rise = math.nan, math.nan, math.nan, 0.0
    else:
        t_valid, alt, alt_min, rise = terms.t_valid, terms.alt_hat, terms.alt_min, terms.rise
    age = t - (t_valid if t_valid == t_valid else start)
    if not math.isfinite(age):
        age = math.inf
    lost = age > p.sb_lost_s
    alt_ok = math.isfinite(alt)
    min_ok = math.isfinite(alt_min)  # the smallest altitude under and ahead (CLOSE's)
    steep = math.isfinite(rise) and rise > p.derived.sb_steep_tan
    old = bs.mode
    why = ""
    if old == CLOSE and not lost and not (min_ok and alt_min > p.sb_close_exit * alt_set):
        new = CLOSE
    elif not lost and min_ok and alt_min < p.sb_close_frac * alt_set:
        new, why = CLOSE, (f"altitude {alt_min:.2f} m < {p.sb_close_frac * alt_set:.2f} m"
                           + (" ahead" if not (alt_ok and alt_min >= alt) else ""))
    elif lost:
        if old == CLIMB or age > p.sb_lost_s + p.sb_hold_s:
            new, why = CLIMB, f"no valid return for {age:.1f} s"
        else:
            new, why = HOLD, f"no valid return for {age:.1f} s"
    elif steep:
        new, why = STEEP, f"terrain rises {math.degrees(math.atan(rise)):.1f} deg ahead"
    elif old == STEEP and ((alt_ok and alt < p.sb_close_exit * alt_set)
                           or rise > p.derived.sb_steep_exit_tan):
        # climbing back (TRACK's generator takes over before the set-point), or the terrain
        # still steep (the hysteresis from SB_STEEP_DEG down to 0.8 of it, at most
        # SB_SLOPE_DEG)
        new = STEEP
    else:
        new = TRACK
        if old in (HOLD, CLIMB):
            why = "return found"
        elif old == CLOSE:
            why = f"altitude {alt_min:.2f} m"
        elif old == STEEP:
            why = "rise over" + (f", altitude {alt:.2f} m" if alt_ok else "")
    if new == old:
        if bs.start_t is None:
            return bs._replace(start_t=start), new, ()
        return bs, new, ()
    ev = (f"BOTTOM {MODE_NAMES[old]} -> {MODE_NAMES[new]} at t={t:.3f}s: {why}",)
    return BottomState(new, start, bs.transitions + 1), new, ev


def close_fin(p: Params, theta: float, q: float, fin_up: float) -> float:
    """The CLOSE mode's fin [rad]: the pitch loop of :mod:`autopilot.fallback` to SB_CLIMB_DEG
    nose-up on the measured pitch theta [rad] and rate q [rad/s]."""
    return pitch_loop(p, theta, q, p.derived.sb_climb_rad, fin_up)
