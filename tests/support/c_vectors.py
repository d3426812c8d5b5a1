"""Reader of the C-equivalence vectors (tests/vectors/*.txt, written by tools/gen_vectors.py)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot import core
from autopilot.path import SinusoidPath, StraightPath

VEC_DIR = Path(__file__).resolve().parents[1] / "vectors"


@dataclass
class StepCase:
    name: str
    over: dict
    path: object
    dist: float
    st_in: core.CoreState
    meas: core.Measurement
    status: int | None  # None: the Python core raised
    delta_c: float
    st_out: core.CoreState
    diag: tuple | None  # flat: Guidance(18), A, delta_0, delta_1A, E_sgn, comp, delta_ca,
    # saturated, E_hat, w_norms(3)


class _Tok:
    def __init__(self, toks: list[str]) -> None:
        self.t = toks
        self.i = 0

    def s(self) -> str:
        v = self.t[self.i]
        self.i += 1
        return v

    def f(self) -> float:
        return float.fromhex(self.s())

    def n(self) -> int:
        return int(self.s())


def _state(tk: _Tok) -> core.CoreState:
    s, E, dc = tk.f(), tk.f(), tk.f()
    has = tk.n()
    steps, rej, nonf = tk.n(), tk.n(), tk.n()
    hist = tuple(tk.f() for _ in range(7))
    flt = tuple(tk.f() for _ in range(5))
    nr = tk.n()
    W = np.array([tk.f() for _ in range(3 * nr)]).reshape(3, nr)
    return core.CoreState(s=s, W=W, E_hat=E, hist=hist if has else (), delta_c=dc,
                          flt=flt if has else (), steps=steps, rejected=rej, nonfinite=nonf)


def read_steps(path: Path = VEC_DIR / "step.txt") -> list[StepCase]:
    cases = []
    for ln in path.read_text().splitlines():
        if not ln.strip() or ln.startswith("#"):
            continue
        tk = _Tok(ln.split())
        name = tk.s()
        over = {}
        for _ in range(tk.n()):
            k = tk.s()
            over[k] = tk.f()
        kind = tk.s()
        prm = [tk.f() for _ in range(4)]
        p = SinusoidPath(*prm) if kind == "sin" else StraightPath(*prm[:3])
        dist = tk.f()
        st_in = _state(tk)
        meas = core.Measurement(*(tk.f() for _ in range(7)))
        stt = tk.s()
        status = None if stt == "raise" else int(stt)
        dc = tk.f()
        st_out = _state(tk)
        diag = None
        if tk.n():
            vals = [tk.f() for _ in range(24)]
            sat = tk.n()
            vals += [float(sat), tk.f()] + [tk.f() for _ in range(3)]
            diag = tuple(vals)
        cases.append(StepCase(name, over, p, dist, st_in, meas, status, dc, st_out, diag))
    return cases


def flat_diag(d: core.Diagnostics) -> tuple:
    return tuple(d.g) + (d.A, d.delta_0, d.delta_1A, d.E_sgn, d.comp, d.delta_ca,
                         float(d.saturated), d.E_hat) + d.w_norms


def flat_state(st: core.CoreState) -> np.ndarray:
    """s, E_hat, delta_c, has_hist, counters, hist(7), has_flt, flt(5), W: the whole state."""
    hist = st.hist if st.hist else (0.0,) * 7
    flt = st.flt if st.flt else (0.0,) * 5
    return np.concatenate([
        [st.s, st.E_hat, st.delta_c, 1.0 if st.hist else 0.0, st.steps, st.rejected,
         st.nonfinite], hist, [1.0 if st.flt else 0.0], flt,
        np.asarray(st.W, dtype=float).reshape(-1)])


def worst(a, b, atol: float, rtol: float):
    """(ok, index, a_i, b_i, excess) of |a - b| <= atol + rtol |b| (NaN == NaN)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return False, None, a.shape, b.shape, np.inf
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.abs(a - b)
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        d = np.where(same, 0.0, d)
        d = np.where(np.isnan(d), np.inf, d)
        ex = d - (atol + rtol * np.abs(np.where(np.isfinite(b), b, 0.0)))
    if ex.size == 0:
        return True, None, None, None, 0.0
    i = int(np.argmax(ex))
    return bool(ex.flat[i] <= 0.0), i, float(a.flat[i]), float(b.flat[i]), float(ex.flat[i])


def rel_err(a, b) -> float:
    """max |a - b| / max(|b|, 1e-300) over finite pairs (0 for identical)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        m = np.isfinite(a) & np.isfinite(b)
        if not m.any():
            return 0.0
        d = np.abs(a[m] - b[m]) / np.maximum(np.abs(b[m]), 1e-300)
    return float(d.max())
