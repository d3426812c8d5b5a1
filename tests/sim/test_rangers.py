"""The simulated altimeter and 4-beam DVL (sim_plant/models/rangers.py): ray casting over the seabed
families (geometry and pitch sign, cliffs, range limits), and the reading stream's rates,
latency, noise, ArduSub-style outliers, dropouts, "bottom lost" windows and determinism."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from sim_plant.models.rangers import (
    ALTIMETER_NOISE,
    ARDUSUB_OUTLIERS,
    DEFAULT_BEAMS,
    Beam,
    RangeSensorModel,
    Reading,
    beam_direction,
    cast,
)
from sim_plant.models.seabed import Seabed, make_seabed

FLAT = make_seabed("flat")
ALT, FORE, STBD, AFT, PORT = DEFAULT_BEAMS
C30 = math.cos(math.radians(30.0))
TOL = 2e-4  # m: bisection to 1e-4 plus the interpolation


def _run(model: RangeSensorModel, seabed: Seabed, h: float, n: int,
         x: float = 0.0, z: float = 20.0, theta: float = 0.0) -> list[tuple[float, Reading]]:
    """(delivery time, reading) of ``n`` control steps with the vehicle held at (x, z, theta)."""
    s = model.stream(seabed, h)
    return [(k * h, r) for k in range(n) for r in s(k * h, x, z, theta)]


def _by_beam(out: list[tuple[float, Reading]]) -> dict[int, list[Reading]]:
    d: dict[int, list[Reading]] = {}
    for _, r in out:
        d.setdefault(r.ident, []).append(r)
    return d


# ---- geometry ----------------------------------------------------------------------------------

def test_default_beams() -> None:
    assert [b.ident for b in DEFAULT_BEAMS] == [0, 1, 2, 3, 4]
    assert (ALT.tilt_rad, ALT.r_min_m, ALT.r_max_m) == (0.0, 0.1, 100.0)
    for b, az in zip(DEFAULT_BEAMS[1:], (0, 90, 180, 270), strict=True):
        assert b.tilt_rad == pytest.approx(math.radians(30.0))
        assert b.azimuth_rad == pytest.approx(math.radians(az))
        assert (b.r_min_m, b.r_max_m) == (0.5, 50.0)


def test_beam_direction_is_unit_in_the_plane_for_fore_aft_beams() -> None:
    for th in (-0.4, 0.0, 0.2, 1.0):
        for b in (ALT, FORE, AFT):
            dx, dz = beam_direction(th, b)
            assert math.hypot(dx, dz) == pytest.approx(1.0)
    # nose-up pitch: the altimeter points forward (body z -> world (sin th, cos th))
    dx, dz = beam_direction(0.3, ALT)
    assert dx == pytest.approx(math.sin(0.3)) and dz == pytest.approx(math.cos(0.3))


def test_flat_level_ranges() -> None:
    assert cast(FLAT, 0.0, 20.0, 0.0, ALT) == pytest.approx(5.0, abs=TOL)
    for b in (FORE, STBD, AFT, PORT):
        assert cast(FLAT, 0.0, 20.0, 0.0, b) == pytest.approx(5.0 / C30, abs=TOL)


def test_pitch_sign_fore_beam_grows_nose_up() -> None:
    th = math.radians(10.0)
    fore = cast(FLAT, 0.0, 20.0, th, FORE)
    aft = cast(FLAT, 0.0, 20.0, th, AFT)
    assert fore == pytest.approx(5.0 / math.cos(math.radians(40.0)), abs=TOL)
    assert aft == pytest.approx(5.0 / math.cos(math.radians(20.0)), abs=TOL)
    assert fore > aft
    # the side beams see the pitch only through the vertical component cos(th) cos(30)
    side = 5.0 / (math.cos(th) * C30)
    assert cast(FLAT, 0.0, 20.0, th, STBD) == pytest.approx(side, abs=TOL)
    assert cast(FLAT, 0.0, 20.0, th, PORT) == pytest.approx(side, abs=TOL)
    assert cast(FLAT, 0.0, 20.0, th, ALT) == pytest.approx(5.0 / math.cos(th), abs=TOL)
    # nose-down swaps them
    assert cast(FLAT, 0.0, 20.0, -th, FORE) == pytest.approx(aft, abs=TOL)


def test_cliff_ahead_seen_by_the_fore_beam_first() -> None:
    step = make_seabed("step")
    # at x = 48, z = 20 the fore beam reaches x = 50 after 2 / sin30 = 4 m, at z = 23.46:
    # it hits the cliff face (1 mm wide: 4 m + up to 2 mm); the altimeter and the aft beam
    # still see the 25 m bottom
    assert cast(step, 48.0, 20.0, 0.0, FORE) == pytest.approx(4.0 + 0.77e-3 / 0.5, abs=TOL)
    assert cast(step, 48.0, 20.0, 0.0, ALT) == pytest.approx(5.0, abs=TOL)
    assert cast(step, 48.0, 20.0, 0.0, AFT) == pytest.approx(5.0 / C30, abs=TOL)
    # on the way in, the first x where each beam sees the shallower bottom
    xs = np.arange(40.0, 56.0, 0.01)
    first = {}
    for b in (FORE, ALT, AFT):
        seen = [x for x in xs if cast(step, float(x), 20.0, 0.0, b) < 5.0 / b_cos(b) - 0.01]
        first[b.ident] = seen[0]
    assert first[FORE.ident] < first[ALT.ident] < first[AFT.ident]
    assert first[FORE.ident] == pytest.approx(50.0 - 5.0 * math.tan(math.radians(30.0)), abs=0.02)
    assert first[ALT.ident] == pytest.approx(50.0, abs=0.02)
    # above the plateau: 3 m
    assert cast(step, 80.0, 20.0, 0.0, ALT) == pytest.approx(3.0, abs=TOL)


def b_cos(b: Beam) -> float:
    return math.cos(b.tilt_rad)


def test_thin_spike_is_not_skipped() -> None:
    # a 4 mm wide, 3 m high spike at x = 10: a 0.05 m march alone could step over it
    spike = Seabed("spike", (0.0, 9.998, 10.0, 10.002, 20.0), (25.0, 25.0, 22.0, 25.0, 25.0))
    beam = Beam(7, math.radians(60.0), 0.0, 0.1, 50.0)
    hits = 0
    for x0 in np.linspace(7.0, 8.5, 31):
        r = cast(spike, float(x0), 21.0, 0.0, beam)
        # the ray reaches x = 10 at r = (10 - x0) / sin60, at depth 21 + r cos60: below the
        # spike's top (22 m) it hits the spike, within its 2 mm half-width
        r_spike = (10.0 - x0) / math.sin(math.radians(60.0))
        if 21.0 + r_spike * 0.5 < 22.0 + 0.01:
            continue
        hits += 1
        assert r == pytest.approx(r_spike, abs=0.003), x0
    assert hits > 20


def test_slope_and_paper_ranges_match_geometry() -> None:
    sb = make_seabed("slope20")
    # altimeter on the rising flank: b(x) - z
    x = 30.0 + 10.0
    assert cast(sb, x, 10.0, 0.0, ALT) == pytest.approx(sb.depth(x) - 10.0, abs=TOL)
    paper = make_seabed("paper")
    for x in (0.0, 12.0, 40.0):
        r = cast(paper, x, 20.0, 0.0, FORE)
        dx, dz = beam_direction(0.0, FORE)
        assert 20.0 + dz * r == pytest.approx(paper.depth(x + dx * r), abs=1e-4)
    rough = make_seabed("rough")
    for x in (3.0, 77.0, 512.0):
        th = 0.1
        r = cast(rough, x, 22.0, th, AFT)
        dx, dz = beam_direction(th, AFT)
        assert 22.0 + dz * r == pytest.approx(rough.depth(x + dx * r), abs=1e-4)


def test_out_of_range_upward_and_below_bottom() -> None:
    short = Beam(9, 0.0, 0.0, 0.1, 4.0)
    assert cast(FLAT, 0.0, 20.0, 0.0, short) is None
    assert cast(FLAT, 0.0, 21.5, 0.0, short) == pytest.approx(3.5, abs=TOL)
    # at 80 deg nose-up the fore beam (30 deg from body z) points 20 deg above the horizontal
    assert cast(FLAT, 0.0, 20.0, math.radians(80.0), FORE) is None
    assert cast(FLAT, 0.0, 25.0, 0.0, ALT) == 0.0
    assert cast(FLAT, 0.0, 26.0, 0.3, FORE) == 0.0
    # altimeter 100 m limit
    deep = Seabed("deep", (0.0, 1.0), (150.0, 150.0))
    assert cast(deep, 0.0, 20.0, 0.0, ALT) is None
    assert cast(deep, 0.0, 60.0, 0.0, ALT) == pytest.approx(90.0, abs=TOL)


def test_readings_out_of_beam_range_are_no_return() -> None:
    # 0.3 m off the bottom: the altimeter (0.1 m min) reads, the DVL beams (0.5 m min) do not
    out = _run(RangeSensorModel(), FLAT, 0.01, 1, z=24.7)
    got = {r.ident: r.range_m for _, r in out}
    assert got[0] == pytest.approx(0.3, abs=TOL)
    assert [got[i] for i in (1, 2, 3, 4)] == [None] * 4
    # 60 m off the bottom: the DVL (50 m max) has no return; the altimeter reads
    deep = Seabed("deep", (0.0, 1.0), (80.0, 80.0))
    got = {r.ident: r.range_m for _, r in _run(RangeSensorModel(), deep, 0.01, 1, z=20.0)}
    assert got[0] == pytest.approx(60.0, abs=TOL)
    assert [got[i] for i in (1, 2, 3, 4)] == [None] * 4


# ---- the stream ---------------------------------------------------------------------------------

def test_rates_on_the_control_grid() -> None:
    out = _run(RangeSensorModel(dvl_altitude=False), FLAT, 0.01, 200)  # 2 s
    counts = Counter(r.ident for _, r in out)
    assert counts == {0: 20, 1: 10, 2: 10, 3: 10, 4: 10}
    by = _by_beam(out)
    np.testing.assert_allclose([r.t_meas for r in by[0]], np.arange(20) * 0.1, atol=1e-12)
    for i in (1, 2, 3, 4):
        np.testing.assert_allclose([r.t_meas for r in by[i]], np.arange(10) * 0.2, atol=1e-12)
    for t, r in out:
        assert t == r.t_meas  # no latency: delivered when measured
        assert r.noise_sd_m == 0.0
        assert (r.r_min_m, r.r_max_m) == ((0.1, 100.0) if r.ident == 0 else (0.5, 50.0))
        assert r.range_m == pytest.approx(5.0 if r.ident == 0 else 5.0 / C30, abs=TOL)


def test_rate_not_dividing_the_control_rate() -> None:
    # 3 Hz at 100 Hz over 10 s: 30 samples, each at the first step at or after n / 3 s
    out = _run(RangeSensorModel(rate_hz_alt=3.0, rate_hz_dvl=3.0), FLAT, 0.01, 1000)
    t = [r.t_meas for r in _by_beam(out)[0]]
    assert len(t) == 30
    for n, tm in enumerate(t):
        assert n / 3 - 1e-9 <= tm < n / 3 + 0.01


def test_rate_above_control_rate_rejected() -> None:
    with pytest.raises(ValueError, match="control rate"):
        RangeSensorModel(rate_hz_alt=20.0).stream(FLAT, 0.1)
    RangeSensorModel(rate_hz_alt=10.0, rate_hz_dvl=10.0).stream(FLAT, 0.1)  # equal is fine


def test_latency_shifts_delivery_keeps_t_meas() -> None:
    h, lat = 0.01, 0.25
    base = _run(ARDUSUB_OUTLIERS, FLAT, h, 300)
    late = _run(RangeSensorModel(noise_sd_m=0.1, outlier_rate_hz=0.2, latency_s=lat), FLAT, h, 300)
    assert late and late[0][0] == pytest.approx(lat)
    for t, r in late:
        assert lat - 1e-9 <= t - r.t_meas < lat + h
    # the same readings (draws independent of latency), only the tail not yet delivered
    base_r = [r for _, r in base]
    late_r = [r for _, r in late]
    assert late_r == base_r[:len(late_r)]
    assert all(r.t_meas > 3.0 - lat - 1e-9 for r in base_r[len(late_r):])
    # a latency between grid points is delivered at the next step
    odd = _run(RangeSensorModel(latency_s=0.034), FLAT, h, 100)
    for t, r in odd:
        assert t == pytest.approx(r.t_meas + 0.04)


def test_noise_sd() -> None:
    out = _run(ALTIMETER_NOISE, FLAT, 0.1, 6000)  # 600 s: 6000 altimeter readings
    by = _by_beam(out)
    alt = np.array([r.range_m for r in by[0]])
    assert alt.size == 6000
    assert np.std(alt - 5.0) == pytest.approx(0.1, rel=0.10)
    assert abs(np.mean(alt - 5.0)) < 4 * 0.1 / math.sqrt(alt.size)
    assert all(r.noise_sd_m == 0.1 for r in by[0])
    fore = np.array([r.range_m for r in by[1]])
    assert np.std(fore - 5.0 / C30) == pytest.approx(0.1, rel=0.10)
    # the beams are independent
    assert abs(np.corrcoef(fore, np.array([r.range_m for r in by[3]]))[0, 1]) < 0.1


def test_noisy_range_clipped_at_zero_then_range_checked() -> None:
    beam = Beam(0, 0.0, 0.0, 0.0, 100.0)  # r_min 0: the clip shows
    m = RangeSensorModel(beams=(beam,), noise_sd_m=1.0)
    out = _run(m, FLAT, 0.1, 2000, z=24.9)
    ranges = np.array([r.range_m for _, r in out])
    assert ranges.min() == 0.0
    assert np.mean(ranges == 0.0) == pytest.approx(0.46, abs=0.05)  # P(0.1 + N(0,1) < 0)


def test_outliers_are_added_at_the_poisson_rate() -> None:
    h, n, T = 0.1, 10000, 1000.0
    clean = _run(RangeSensorModel(), FLAT, h, n, z=5.0)
    dirty = _run(RangeSensorModel(outlier_rate_hz=0.2), FLAT, h, n, z=5.0)
    assert [r.t_meas for _, r in clean] == [r.t_meas for _, r in dirty]
    jumps: dict[int, list[float]] = {}
    for (_, c), (_, d) in zip(clean, dirty, strict=True):
        assert c.ident == d.ident and c.range_m is not None and d.range_m is not None
        if d.range_m != c.range_m:
            jumps.setdefault(d.ident, []).append(d.range_m - c.range_m)
    for ident, rate in ((0, 10.0), (1, 5.0), (2, 5.0), (3, 5.0), (4, 5.0)):
        samples = int(T * rate)
        p = 1.0 - math.exp(-0.2 / rate)
        mean, sd = samples * p, math.sqrt(samples * p * (1 - p))
        k = len(jumps.get(ident, []))
        assert abs(k - mean) < 4 * sd, (ident, k, mean)
        assert k / T == pytest.approx(0.2, rel=0.3)
    # added N(5, 2): the jumps' mean and sd (a replacement would give 5 - true range)
    allj = np.concatenate([np.array(v) for v in jumps.values()])
    assert np.mean(allj) == pytest.approx(5.0, abs=4 * 2.0 / math.sqrt(allj.size))
    assert np.std(allj) == pytest.approx(2.0, rel=0.15)


def test_dropout_fraction() -> None:
    out = _run(RangeSensorModel(dropout_p=0.3, dvl_altitude=False), FLAT, 0.1, 4000)
    none = np.array([r.range_m is None for _, r in out])
    n = none.size
    assert abs(none.mean() - 0.3) < 4 * math.sqrt(0.3 * 0.7 / n)
    assert all(r.range_m == pytest.approx(5.0, abs=TOL) for _, r in out
               if r.ident == 0 and r.range_m is not None)
    assert all(r.range_m is None for _, r in _run(RangeSensorModel(dropout_p=1.0), FLAT, 0.1, 20))
    assert all(r.range_m is not None for _, r in _run(RangeSensorModel(), FLAT, 0.1, 20))


def test_lost_windows() -> None:
    m = RangeSensorModel(lost=((1.0, 2.0), (3.5, 3.6)), noise_sd_m=0.05)
    out = _run(m, FLAT, 0.01, 500)
    for _, r in out:
        inside = 1.0 <= r.t_meas < 2.0 or 3.5 <= r.t_meas < 3.6
        assert (r.range_m is None) == inside, r
    assert any(r.range_m is None for _, r in out)
    ts = {round(r.t_meas, 6) for _, r in out if r.range_m is None}
    assert 1.0 in ts and 2.0 not in ts and 3.5 in ts


def test_determinism_same_seed_identical_different_seeds_differ() -> None:
    kw = dict(noise_sd_m=0.1, outlier_rate_hz=0.5, dropout_p=0.1, latency_s=0.05)
    rough = make_seabed("rough", seed=2)

    def run(seed: int) -> list[tuple[float, Reading]]:
        s = RangeSensorModel(seed=seed, **kw).stream(rough, 0.01)
        return [(k * 0.01, r) for k in range(1000)
                for r in s(k * 0.01, 1.5 * k * 0.01, 22.0 + 0.3 * math.sin(k * 0.01), 0.05)]

    a, b, c = run(7), run(7), run(8)
    assert a == b  # NamedTuples of floats: bit for bit
    assert len(a) == len(c)
    assert [r.range_m for _, r in a] != [r.range_m for _, r in c]


def test_time_must_not_go_back() -> None:
    s = RangeSensorModel().stream(FLAT, 0.01)
    s(0.0, 0.0, 20.0, 0.0)
    s(0.01, 0.0, 20.0, 0.0)
    with pytest.raises(ValueError, match="earlier"):
        s(0.0, 0.0, 20.0, 0.0)


@pytest.mark.parametrize(("kw", "what"), [
    (dict(rate_hz_alt=0.0), "rate_hz_alt"),
    (dict(rate_hz_dvl=-1.0), "rate_hz_dvl"),
    (dict(rate_hz_dvl=math.inf), "rate_hz_dvl"),
    (dict(noise_sd_m=-0.1), "noise_sd_m"),
    (dict(noise_sd_m=math.nan), "noise_sd_m"),
    (dict(dropout_p=1.5), "dropout_p"),
    (dict(dropout_p=-0.1), "dropout_p"),
    (dict(outlier_rate_hz=-0.2), "outlier_rate_hz"),
    (dict(outlier_sd_m=-2.0), "outlier_sd_m"),
    (dict(outlier_mean_m=math.nan), "outlier_mean_m"),
    (dict(latency_s=-0.01), "latency_s"),
    (dict(seed=-1), "seed"),
    (dict(lost=((2.0, 1.0),)), "lost window"),
    (dict(lost=((0.0, math.inf),)), "lost window"),
    (dict(beams=()), "no beams"),
    (dict(beams=(ALT, ALT)), "duplicate"),
])
def test_model_validation(kw: dict, what: str) -> None:
    with pytest.raises(ValueError, match=what) as exc:
        RangeSensorModel(**kw)
    assert "\n" not in str(exc.value)


def test_beam_validation() -> None:
    with pytest.raises(ValueError, match="r_min < r_max"):
        Beam(5, 0.0, 0.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="tilt"):
        Beam(5, 2.0, 0.0, 0.1, 1.0)
    with pytest.raises(ValueError, match="finite"):
        Beam(5, 0.0, math.nan, 0.1, 1.0)


def test_presets() -> None:
    assert (ARDUSUB_OUTLIERS.noise_sd_m, ARDUSUB_OUTLIERS.outlier_rate_hz,
            ARDUSUB_OUTLIERS.outlier_mean_m, ARDUSUB_OUTLIERS.outlier_sd_m) == (0.1, 0.2, 5.0, 2.0)
    assert (ALTIMETER_NOISE.noise_sd_m, ALTIMETER_NOISE.outlier_rate_hz) == (0.1, 0.0)
