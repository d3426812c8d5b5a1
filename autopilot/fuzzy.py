"""The fuzzy basis xi of Lemma 1 (Wang & Mendel 1992, the paper's ref. [37]).

Design (the paper leaves it open, see the notes):

* Inputs: a subset of six signals chosen by the bitmask ``FZ_IN_MASK`` (bit0 z_e [m], bit1
  v_e - v_v [rad], bit2 q_e [rad/s], bit3 x_e [m], bit4 w [m/s], bit5 q [rad/s]), in bit order.
  The default 7 takes (z_e, v_e - v_v, q_e). xi0, xi1 and xi2 share the one basis.
* Membership functions: ``FZ_N_MF`` Gaussians per input, centres evenly spread over
  [-R, +R] (R the input's universe half-range), width sigma equal to the centre spacing
  (sigma = R for a single MF, which is then the constant 1).
* Rules: the full grid, product t-norm, ``FZ_N_MF ** n_inputs`` rules, first input slowest.

With product t-norm on a full grid the normalised basis factorises,
``xi = kron(m_1, ..., m_n)`` with ``m_i = mu_i / sum(mu_i)``, because the sum over all rules of
the products is the product of the per-input sums. Each ``m_i`` is a softmax of
``-0.5 ((x_i - c_ij) / sigma_i)^2`` computed with the maximum subtracted, so it never underflows
to 0/0; inputs are first clipped to 1000 sigma beyond the outer centres, past which the basis no
longer changes in double precision. The result is finite, non-negative and sums to 1 (so
``||xi||_2 <= 1`` as Lemma 1 needs) for every finite input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import SHARED

__all__ = ["FuzzyBasis", "INPUT_NAMES", "CLIP_SIGMAS"]

#: Names of the candidate inputs, bit i of FZ_IN_MASK selects INPUT_NAMES[i].
INPUT_NAMES = ("z_e", "dv", "q_e", "x_e", "w", "q")
#: Inputs are clipped this many sigmas beyond the outermost centres (shared.toml const.CLIP_SIGMAS).
CLIP_SIGMAS: float = SHARED.consts["CLIP_SIGMAS"]


@dataclass(frozen=True)
class FuzzyBasis:
    """A normalised Gaussian grid basis over the inputs selected by ``mask``.

    Args:
        mask: bitmask of INPUT_NAMES.
        n_mf: membership functions per input (>= 1).
        ranges: universe half-range per candidate input (6 values, units of the input).
    """

    mask: int
    n_mf: int
    ranges: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (1 <= self.mask < 1 << len(INPUT_NAMES)):
            raise ValueError(f"fuzzy input mask {self.mask} out of range")
        if self.n_mf < 1:
            raise ValueError("n_mf must be >= 1")
        if len(self.ranges) != len(INPUT_NAMES) or not all(r > 0 for r in self.ranges):
            raise ValueError("ranges must be 6 positive numbers")
        tables = []
        for i in self.inputs:
            cs, sig = self.centres(i)
            tables.append((i, cs, sig, cs[0] - CLIP_SIGMAS * sig, cs[-1] + CLIP_SIGMAS * sig))
        object.__setattr__(self, "_tables", tuple(tables))

    @property
    def inputs(self) -> tuple[int, ...]:
        """Indices into INPUT_NAMES of the selected inputs, in order."""
        return tuple(i for i in range(len(INPUT_NAMES)) if self.mask >> i & 1)

    @property
    def n_rules(self) -> int:
        return self.n_mf ** len(self.inputs)

    def centres(self, i: int) -> tuple[tuple[float, ...], float]:
        """Centres and sigma of candidate input ``i``."""
        r = self.ranges[i]
        n = self.n_mf
        if n == 1:
            return (0.0,), r
        step = 2.0 * r / (n - 1)
        return tuple(-r + j * step for j in range(n)), step

    def memberships(self, i: int, x: float) -> list[float]:
        """Normalised memberships m_i (sum 1) of candidate input ``i`` at ``x`` (finite)."""
        cs, sig = self.centres(i)
        return _memberships(cs, sig, cs[0] - CLIP_SIGMAS * sig, cs[-1] + CLIP_SIGMAS * sig, x)

    def __call__(self, signals: tuple[float, ...]) -> np.ndarray:
        """xi for the 6 candidate signals (only the selected ones are read). Shape (n_rules,)."""
        xi: list[float] | None = None
        for i, cs, sig, lo, hi in self._tables:  # type: ignore[attr-defined]
            m = _memberships(cs, sig, lo, hi, signals[i])
            # Kronecker product, first input slowest (1.0 * m for the first input: exact)
            xi = m if xi is None else [a * b for a in xi for b in m]
        return np.array(xi)


def _memberships(cs: tuple[float, ...], sig: float, lo: float, hi: float, x: float) -> list[float]:
    """Softmax of -0.5 ((x - c) / sig)^2 over the centres, x clipped to [lo, hi]."""
    if x < lo:
        x = lo
    elif x > hi:
        x = hi
    if len(cs) == 3:  # the default, unrolled: the same operations as the general branch
        c0, c1, c2 = cs
        d0 = (x - c0) / sig
        d1 = (x - c1) / sig
        d2 = (x - c2) / sig
        a0 = -0.5 * (d0 * d0)
        a1 = -0.5 * (d1 * d1)
        a2 = -0.5 * (d2 * d2)
        amax = max(a0, a1, a2)
        e0 = math.exp(a0 - amax)
        e1 = math.exp(a1 - amax)
        e2 = math.exp(a2 - amax)
        tot = e0 + e1 + e2
        return [e0 / tot, e1 / tot, e2 / tot]
    a = [(x - c) / sig for c in cs]
    a = [-0.5 * (d * d) for d in a]
    amax = max(a)
    e = [math.exp(v - amax) for v in a]
    tot = 0.0
    for v in e:
        tot += v
    return [v / tot for v in e]
