"""sim_plant.studies.feasibility's C kernel (issue 26): the campaign's per-scenario check, fast and
equal to the numpy code it replaces.

The reference is the old code: ``tools/bench_feasibility.py`` keeps ``trim_profile`` / ``assess``
as they were (numpy, ~60 ms a draw). 200 draws of it would take 12 s, so the 200-draw check runs
the old RK4 loop once for all draws at once (:func:`batched_reference_ws`: the module's own
``_w_dot`` on a vehicle whose coefficients are (200, 1) columns, the same elementwise
operations), holds that batch equal to the verbatim reference on 3 draws, and feeds each draw's
old w into ``trim_profile``'s unchanged post-processing for the old Feasibility.

Tolerance, and why: the C kernel's atan2 is libm's; numpy's ``arctan2`` is its AVX-512 (SVML)
routine on a CPU that has it (one ulp apart on ~4 % of arguments), libm's elsewhere. So w is
bitwise equal or within 1e-12 m/s, the Feasibility angles within 1e-9 deg (measured: 1e-14), and
the verdicts and their reasons identical.
"""

from __future__ import annotations

import importlib.util
import math
import pathlib
import time
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.path import SinusoidPath
from sim_plant.studies import feasibility as F
from tests.support.require import require

ROOT = pathlib.Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("bench_feasibility",
                                               ROOT / "tools" / "bench_feasibility.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

N_DRAWS = 200
SEED = 1
W_TOL = 1e-12  # m/s
DEG_TOL = 1e-9  # deg (and deg/s for the rate)

_CACHE: dict = {}


@pytest.fixture(autouse=True)
def _c_kernel() -> None:
    require(F.kernel_available(), "the feasibility C kernel (a C compiler: cc or gcc)")


def batched_reference_ws(args: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """The old numpy RK4 loop of trim_profile, for all ``args`` (vehicle, S, slew) at once:
    (w at the end (N, n_d), w over the last period (N, n_d, n_s)) [m/s]."""
    names = ("m", "z_G", "Z_uq", "Z_uw", "Z_ww", "Z_qq", "W", "B", "Z_wdot", "a_w", "d_amp",
             "u0")
    col = {k: np.array([[getattr(a[0], k)] for a in args]) for k in names}
    assert np.all(col["u0"] == col["u0"][0]) and np.all(col["d_amp"] == col["d_amp"][0])
    veh = SimpleNamespace(**col)
    u = float(col["u0"][0, 0])
    S = np.array([[a[1]] for a in args])
    path, n_s, n_d, periods = SinusoidPath(), F.N_S, F.N_D, 2
    s, period = F._grid(path, n_s)
    ds = period / n_s
    d = np.linspace(1.0 - float(col["d_amp"][0, 0]), 1.0 + float(col["d_amp"][0, 0]), n_d)
    dist_w = S * veh.a_w * d  # (N, n_d): (S a_w) d, as disturbance_scale * vehicle.a_w * d
    full, half = F._geometry(path, n_s)
    # the library's own loop, over the draws and d at once (elementwise: the same arithmetic)
    return F._integrate_numpy(veh, u, dist_w, full, half, n_s, periods, ds)


def _draws() -> dict:
    if not _CACHE:
        args = [bench.scenario_args(SEED, i) for i in range(N_DRAWS)]
        w_end, ws = batched_reference_ws(args)
        _CACHE.update(args=args, w_end=w_end, ws=ws)
    return _CACHE


def _old_feasibility(monkeypatch: pytest.MonkeyPatch, k: int) -> F.Feasibility:
    """Draw k's Feasibility from the old loop's w and trim_profile's post-processing."""
    c = _draws()
    v, S, slew = c["args"][k]
    with monkeypatch.context() as m:
        m.setattr(F, "_integrate", lambda *a, **kw: (c["w_end"][k], c["ws"][k]))
        return F.assess(v, S, fin_rate_limit=slew)


def test_batched_reference_is_the_old_code(monkeypatch: pytest.MonkeyPatch) -> None:
    """The batch of the old loop, through trim_profile's post-processing, gives on 3 draws the
    verbatim old assess (tools/bench_feasibility.py) to the last bit: w and every field."""
    c = _draws()
    for k in (0, 7, 11):
        v, S, slew = c["args"][k]
        tr = bench.reference_trim_profile(v, S)
        np.testing.assert_array_equal(tr.w, np.where(tr.ok, c["ws"][k], np.nan))
        assert _old_feasibility(monkeypatch, k) == bench.reference_assess(
            v, S, fin_rate_limit=slew)


def test_c_kernel_equals_the_old_loop_on_200_draws(monkeypatch: pytest.MonkeyPatch) -> None:
    """w from the C kernel against the old numpy loop; then every Feasibility field and the
    verdict of assess, as the campaign calls it (feasibility_of's arguments)."""
    c = _draws()
    n_bitwise, worst_w, worst = 0, 0.0, dict.fromkeys(bench.NUM_FIELDS, 0.0)
    feasible = 0
    for k, (v, S, slew) in enumerate(c["args"]):
        dist_w = S * v.a_w * np.linspace(1.0 - v.d_amp, 1.0 + v.d_amp, F.N_D)
        full, half = F._geometry(SinusoidPath(), F.N_S)
        ds = 2.0 * math.pi / SinusoidPath().omega / F.N_S
        w_end, ws = F._integrate(v, v.u0, dist_w, full, half, F.N_S, 2, ds, "c")
        ok = np.isfinite(c["ws"][k])
        assert np.array_equal(np.isfinite(ws), ok)
        dw = float(np.max(np.abs(ws[ok] - c["ws"][k][ok]), initial=0.0))
        worst_w = max(worst_w, dw)
        n_bitwise += bool(np.array_equal(ws, c["ws"][k], equal_nan=True))
        old = _old_feasibility(monkeypatch, k)
        new = F.assess(v, S, fin_rate_limit=slew)
        assert (new.feasible, new.reason) == (old.feasible, old.reason), k
        feasible += new.feasible
        for f in bench.NUM_FIELDS:
            x, y = getattr(old, f), getattr(new, f)
            assert math.isnan(x) == math.isnan(y), (k, f)
            if not math.isnan(x):
                worst[f] = max(worst[f], abs(x - y))
    print(f"bitwise w on {n_bitwise}/{N_DRAWS} draws, max |dw| {worst_w:.3g} m/s, "
          f"feasible {feasible}, max |d field| {worst}")
    assert worst_w <= W_TOL
    assert max(worst.values()) <= DEG_TOL
    assert 0 < feasible < N_DRAWS  # both verdicts are exercised
    assert n_bitwise >= N_DRAWS // 2


def test_numpy_and_auto_kernels_and_the_cost() -> None:
    """kernel="numpy" is the old loop itself, "auto" the C one; the C check costs a few ms."""
    v, S, slew = _draws()["args"][3]
    a = F.trim_profile(v, S, kernel="numpy")
    b = bench.reference_trim_profile(v, S)
    for f in ("w", "delta", "delta_c", "delta_dot", "alpha", "theta", "q"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    c = F.trim_profile(v, S, kernel="auto")
    assert np.allclose(c.delta_c, a.delta_c, rtol=0, atol=math.radians(DEG_TOL))
    t0 = time.perf_counter()
    for _ in range(20):
        F.assess(v, S, fin_rate_limit=slew)
    assert (time.perf_counter() - t0) / 20 < 0.005  # measured ~0.9 ms, old ~60 ms
    with pytest.raises(ValueError, match="kernel"):
        F.trim_profile(v, S, kernel="fortran")
