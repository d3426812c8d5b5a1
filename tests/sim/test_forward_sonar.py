"""The forward-looking sonar (issue 27 item 3; sim_plant/models/rangers.py ForwardSonar): its
cone's first return over a wall and a flat floor, pitch and roll, its stream (rate, noise, lost
windows, the other beams' draws untouched), the option and the scenario keys, and a lockstep
run over the ``step`` seabed that delivers its readings into the core's RangeInput (in process;
the SIL: tests/runtime/test_forward_link.py)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from autopilot import core
from autopilot.ranges import FORWARD_ID, RangeCollector, decode, encode
from sim_plant.closed_loop import run
from sim_plant.models.rangers import (
    FORWARD_ID as SIM_FORWARD_ID,
)
from sim_plant.models.rangers import (
    ForwardSonar,
    RangeSensorModel,
    cast_forward,
    forward_rays,
)
from sim_plant.models.rangers3 import stream3
from sim_plant.models.seabed import Seabed, make_seabed
from sim_plant.models.seabed2d import Seabed2D
from sim_plant.run_spec import rangers_of, spec_from_scenario
from sim_plant.scenario import Scenario, ScenarioError

FLAT = make_seabed("flat")  # 25 m deep
B_FLAT = FLAT.depth(0.0)
#: a wall at x = 10 m: 40 m deep before it, 5 m deep after it
WALL = Seabed("wall", xs=(-100.0, 10.0, 10.001, 200.0), depths=(40.0, 40.0, 5.0, 5.0))
W = math.radians(3.0)
H = 0.005


def test_rays_span_the_cone_below_the_axis() -> None:
    rays = forward_rays(ForwardSonar(half_width_rad=W))
    assert len(rays) == 7 and {r.ident for r in rays} == {FORWARD_ID} == {SIM_FORWARD_ID}
    dep = [math.pi / 2 - r.tilt_rad for r in rays]
    assert dep[0] == 0.0 and dep[-1] == pytest.approx(W) and dep == sorted(dep)
    assert all(r.azimuth_rad == 0.0 and (r.r_min_m, r.r_max_m) == (0.5, 30.0) for r in rays)


def test_a_wall_ahead_returns_its_distance() -> None:
    """A wall 10 m ahead at the vehicle's depth: the axis ray's 10 m (the cone's other rays
    10 / cos e, longer); through the stream and the link's cm."""
    rays = forward_rays(ForwardSonar(half_width_rad=W))
    assert cast_forward(WALL, 0.0, 20.0, 0.0, rays) == pytest.approx(10.0, abs=2e-3)
    rd = [r for r in RangeSensorModel(forward=True).stream(WALL, H)(0.0, 0.0, 20.0, 0.0)
          if r.ident == FORWARD_ID]
    assert len(rd) == 1 and rd[0].range_m == pytest.approx(10.0, abs=2e-3)
    ident, r, age = decode(encode(*rd[0][:5]), 0.0)
    assert (ident, r, age) == (FORWARD_ID, 10.0, 0.0)


def test_over_a_flat_floor_the_cone_edge_returns_first() -> None:
    """A 3 deg cone (W; the default is 10 deg). At 2 m altitude the lowest ray meets the floor
    at 2 / sin(3 deg) = 38.2 m: beyond the 30 m range, no return; a nose-down pitch shortens it to 2 / sin(3 deg + dive);
    nose-up beyond the half-width every ray points up."""
    z = B_FLAT - 2.0
    far = ForwardSonar(half_width_rad=W, r_max_m=60.0)
    assert cast_forward(FLAT, 0.0, z, 0.0, forward_rays(far)) == pytest.approx(
        2.0 / math.sin(W), abs=2e-3)
    rays = forward_rays(ForwardSonar(half_width_rad=W))
    assert cast_forward(FLAT, 0.0, z, 0.0, rays) is None
    dive = math.radians(-5.0)
    r5 = cast_forward(FLAT, 0.0, z, dive, rays)
    assert r5 == pytest.approx(2.0 / math.sin(W - dive), abs=2e-3) and r5 < 30.0
    assert cast_forward(FLAT, 0.0, z, math.radians(-10.0), rays) < r5
    assert cast_forward(FLAT, 0.0, z, math.radians(4.0), forward_rays(far)) is None
    # the stream: no return is a reading with range None (sent as "no return")
    rd = [r for r in RangeSensorModel(forward=True, forward_sonar=ForwardSonar(
        half_width_rad=W)).stream(FLAT, H)(0.0, 0.0, z, 0.0)
          if r.ident == FORWARD_ID]
    assert len(rd) == 1 and rd[0].range_m is None
    assert decode(encode(*rd[0][:5]), 0.0)[1] == 0.0


def test_3d_rays_equal_the_2d_ones_and_carry_roll() -> None:
    """Over an extruded seabed at roll 0 the 3-D stream's forward readings are the 2-D
    stream's; rolled 60 deg the cone's plane tilts and its edge reaches the floor at
    2 / (sin 3 deg cos 60 deg)."""
    m = RangeSensorModel(forward=True, noise_sd_m=0.1, forward_sonar=ForwardSonar(
        half_width_rad=W, r_max_m=100.0))
    s2, s3 = m.stream(FLAT, H), stream3(m, Seabed2D.from_profile(FLAT), H)
    z = B_FLAT - 2.0
    for k in range(200):
        th = math.radians(-3.0 + 0.05 * k)
        assert s2(k * H, 0.5 * k * H, z, th) == s3(k * H, 0.5 * k * H, 0.0, z, 0.0, th, 0.0)
    s3r = stream3(dataclasses.replace(m, noise_sd_m=0.0), Seabed2D.from_profile(FLAT), H)
    rd = [r for r in s3r(0.0, 0.0, 0.0, z, math.radians(60.0), 0.0, 0.3) if r.ident == 6]
    assert rd[0].range_m == pytest.approx(2.0 / (math.sin(W) * 0.5), abs=5e-3)
    # (W = 3 deg here: the geometry of a narrow cone; the default is 10 deg)


def test_stream_rate_noise_lost_and_the_other_beams_unchanged() -> None:
    """5 Hz by default (its own rate), the model's noise and lost windows; every other beam's
    readings bit for bit those of a model without the sensor (its draws come after theirs)."""
    base = RangeSensorModel(noise_sd_m=0.1, outlier_rate_hz=0.2, dropout_p=0.1, seed=3,
                            lost=((1.0, 1.5),))
    with_f = dataclasses.replace(base, forward=True)
    a, b = base.stream(WALL, H), with_f.stream(WALL, H)
    fwd = []
    for k in range(int(3.0 / H)):
        t = k * H
        ra, rb = a(t, 0.0, 20.0, 0.0), b(t, 0.0, 20.0, 0.0)
        assert ra == [r for r in rb if r.ident != FORWARD_ID]
        fwd += [r for r in rb if r.ident == FORWARD_ID]
    assert [round(r.t_meas, 9) for r in fwd] == [round(0.2 * i, 9) for i in range(15)]
    got = np.array([r.range_m for r in fwd if r.range_m is not None])
    assert 8 <= len(got) <= 13  # 10 % dropouts, 0.5 s lost (t_meas 1.0, 1.2, 1.4)
    assert all(r.range_m is None for r in fwd if 1.0 <= r.t_meas < 1.5)
    assert abs(np.median(got) - 10.0) < 0.15 and np.std(got) > 0.01
    assert all(r.noise_sd_m == 0.1 for r in fwd)
    fast = dataclasses.replace(with_f, forward_sonar=ForwardSonar(rate_hz=20.0))
    n = sum(r.ident == FORWARD_ID for k in range(200) for r in fast.stream(WALL, H)(0.0, 0, 20, 0))
    assert n == 200  # a fresh stream each call: its first sample
    with pytest.raises(ValueError, match="above the control rate"):
        dataclasses.replace(with_f, forward_sonar=ForwardSonar(rate_hz=500.0)).stream(WALL, H)


@pytest.mark.parametrize("kw, match", [
    ({"half_width_rad": 0.0}, "half-width"), ({"half_width_rad": 1.0}, "half-width"),
    ({"rays": 1}, "rays"), ({"rays": 2.5}, "rays"), ({"rate_hz": 0.0}, "rate"),
    ({"r_max_m": 0.4}, "range"), ({"r_min_m": math.nan}, "not finite"),
])
def test_bad_sonar_values_are_one_line(kw: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match) as e:
        ForwardSonar(**kw)
    assert "\n" not in str(e.value)


def test_the_forward_id_is_not_a_beam_id() -> None:
    from sim_plant.models.rangers import Beam

    with pytest.raises(ValueError, match="forward sonar"):
        RangeSensorModel(beams=(Beam(6, 0.0, 0.0, 0.1, 10.0),), forward=True)


# ---- the option and the scenario keys -----------------------------------------------------------

def test_scenario_keys_make_the_sensor(tmp_path) -> None:
    sc = Scenario(seabed="step", ranges={"forward": True, "forward_rate": 10.0,
                                         "forward_half_width_deg": 4.0, "forward_max": 25.0,
                                         "noise": 0.05})
    m = rangers_of(sc)
    assert m.forward and m.noise_sd_m == 0.05
    assert m.forward_sonar == ForwardSonar(half_width_rad=math.radians(4.0), rate_hz=10.0,
                                           r_max_m=25.0)
    assert not rangers_of(Scenario(seabed="step", ranges={"noise": 0.1})).forward
    f = tmp_path / "s.toml"
    f.write_text(sc.to_toml())
    assert dict(Scenario.load(f).ranges) == dict(sc.ranges)


@pytest.mark.parametrize("ranges, match", [
    ({"forward": 1}, "ranges.forward .* true or false"),
    ({"forward_rate": 2.0}, "needs ranges.forward = true"),
    ({"forward": True, "forward_rate": 500.0}, "above the control rate"),
    ({"forward": True, "forward_half_width_deg": 60.0}, r"\(0, 45\]"),
    ({"forward": True, "forward_half_width_deg": 0.0}, r"ranges.forward_half_width_deg"),
    ({"forward": True, "forward_max": 0.3}, "minimum range"),
    ({"forward": True, "forward_max": "far"}, "must be a number"),
])
def test_bad_scenario_values_are_one_line(ranges: dict, match: str) -> None:
    with pytest.raises(ScenarioError, match=match) as e:
        Scenario(seabed="step", ranges=ranges)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("bad", [["--range-forward-half-width=50"],
                                 ["--range-forward-rate=5"], ["--range-forward-max=0.2"]])
def test_bad_options_are_one_line_and_exit_2(tmp_path, bad: list[str]) -> None:
    r = subprocess.run([sys.executable, "-m", "sim_plant.cli", "run", "--seabed=step",
                        "--altitude=2", "--duration=1", f"--out={tmp_path}",
                        *(["--range-forward"] if "rate" not in bad[0] else []), *bad],
                       capture_output=True, text=True, timeout=60)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith("auv-sim: error:"), r.stderr


# ---- end to end (in process) --------------------------------------------------------------------

def _counting_step(counts: list):
    """A step_fn: the Python core's step, counting the RangeInputs with a forward reading."""
    def make(cfg):
        def step(cfg_, st, m, dt=None, rng=None):
            if rng is not None and rng.fwd_r == rng.fwd_r:
                counts.append((m.t, rng.fwd_r, rng.fwd_age))
            return core.step(cfg_, st, m, dt, rng)
        return step
    return make


#: the start: 2 m above the step's lower floor (25 m), 35 m before its 2 m cliff (x = 50 m)
X0_M, CLIFF_X_M = 15.0, 50.0


def _fly(forward: bool, counts: list, dur: float = 12.0):
    rg = {"forward": True} if forward else {}
    sc = Scenario(controller="saturated", initial=(X0_M, 23.0, 0.0), duration_s=dur,
                  seabed="step", altitude_m=2.0, ranges={"noise": 0.1, **rg})
    spec = dataclasses.replace(spec_from_scenario(sc), step_fn=_counting_step(counts))
    return run(spec)


def test_a_lockstep_run_over_the_step_delivers_forward_readings_into_the_core() -> None:
    """Over the step seabed at 2 m with --range-forward: one forward reading each 0.2 s into
    RangeInput (fwd_r: the first return [m], <= 0 none within range; fwd_age 0, no latency);
    the 2 m cliff at x = 50 m is seen more than 25 m ahead, at its distance."""
    got: list = []
    res = _fly(True, got)
    n = res.data.shape[0]
    assert len(got) == n // 40  # 5 Hz at 200 Hz
    assert all(abs(a) < 1e-9 for _, _, a in got)  # measured at the tick (ms rounding)
    c = {k: i for i, k in enumerate(res.columns)}
    x = res.data[:, c["x"]]
    seen = [(t, r) for t, r, _ in got if r > 0.0]
    assert seen, "no forward return over the step"
    # each return is the cliff ahead, from 30 m before it (x + r lands on its face or, the
    # vehicle a little above the top, on the upper floor just past the edge), or the floor in
    # front of it: the 20 deg cone's lower edge meets the floor 2 m below about 18 m ahead
    # (the vehicle flies 2-6 deg nose-up)
    land = [float(x[int(round(t / H))]) + r for t, r in seen]
    face = [f for f in land if CLIFF_X_M - 0.5 < f < CLIFF_X_M + 4.0]
    assert all(f < CLIFF_X_M + 4.0 for f in land), land
    assert len(face) >= 5
    assert np.median(face) == pytest.approx(CLIFF_X_M, abs=0.5)
    xs = [float(x[int(round(t / H))]) for (t, r), f in zip(seen, land, strict=True)
          if CLIFF_X_M - 0.5 < f]
    assert min(xs) < CLIFF_X_M - 15.0


class _PairCollector(RangeCollector):
    """The collector as it was before the forward sonar: take() gives (r, age) only."""

    def take(self):  # type: ignore[override]
        out = super().take()
        return None if out is None else out[:2]


def test_without_the_option_the_log_is_the_one_of_the_old_range_input(monkeypatch) -> None:
    """Without --range-forward no RangeInput carries a forward reading, and the log is
    bit for bit the one flown when the collector gave the cycle (r, age) pairs (the shape
    before the sensor)."""
    none: list = []
    res = _fly(False, none)
    assert none == []
    import sim_plant.closed_loop as cl

    monkeypatch.setattr(cl, "RangeCollector", _PairCollector)
    old: list = []
    res_old = _fly(False, old)
    assert old == [] and res.data.shape == res_old.data.shape
    assert res.data.tobytes() == res_old.data.tobytes()


# ---- the seabed study ----------------------------------------------------------------------------

def test_the_compiled_loops_refuse_more_rays_than_they_hold_in_one_line() -> None:
    from sim_plant.compiled.loop import FWD_RAYS, NotCompiled, run_compiled  # (before a build)
    from sim_plant.studies.seabed_study import Job

    spec = Job("step", "clean", 2.0, 5.0, forward=True).spec()
    rg = dataclasses.replace(spec.rangers, forward_sonar=ForwardSonar(rays=FWD_RAYS + 1))
    with pytest.raises(NotCompiled, match="forward sonar of 17 rays") as e:
        run_compiled(dataclasses.replace(spec, rangers=rg))
    assert "\n" not in str(e.value)


def test_the_study_flies_every_job_with_the_sensor(tmp_path) -> None:
    """--range-forward: every job carries the sensor (the compiled engine flies it: no
    fallback), its rows say forward = 1, the report says so; without it forward = 0."""
    import csv

    from sim_plant.studies import seabed_study as st

    _compiled_or_skip()  # (the study's default engine)

    argv = ["--families", "step", "--conditions", "clean", "--altitudes", "2", "--duration",
            "10", "--no-plots", "--workers", "1", "--code-version", "test"]
    assert st.main([*argv, "--range-forward", "--out", str(tmp_path / "f")]) == 0
    assert st.main([*argv, "--out", str(tmp_path / "n")]) == 0
    for d, want in (("f", "1"), ("n", "0")):
        with open(tmp_path / d / "runs.csv") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == 3 and {r["forward"] for r in rows} == {want}, rows
    rep = (tmp_path / "f" / "report.md").read_text()
    assert "--range-forward" in rep and "forward-looking sonar" in rep
    assert "forward-looking sonar" not in (tmp_path / "n" / "report.md").read_text()
    stats: dict = {}
    st.study([st.Job("step", "clean", 2.0, 10.0, forward=True)], 1, "compiled", stats)
    assert stats["engine_fallbacks"] == 0


# ---- the compiled loops -------------------------------------------------------------------------

class _Recorder(RangeCollector):
    """The collector, recording the forward readings it gives the cycle (fwd_r, fwd_age)."""

    log: list = []

    def take(self):  # type: ignore[override]
        out = super().take()
        if out is not None and out[2] == out[2]:
            _Recorder.log.append((out[2], out[3]))
        return out


def _check(log: list) -> tuple[int, float, float]:
    """(count, sum fwd_r, sum fwd_age) in step order, as the compiled loop's ``check``."""
    s = a = 0.0
    for r, age in log:
        s += r
        a += age
    return len(log), s, a


def _compiled_or_skip():
    from tests.support.cbuild import require_c_core

    require_c_core(module=False)
    from sim_plant.compiled import loop

    try:
        loop.library()
    except loop.CompiledUnavailable as exc:  # no compiler: skip locally, fail in CI
        from tests.support import require as _require

        _require.missing(str(exc))
    return loop


def test_the_compiled_loop_is_byte_equal_with_the_sensor(monkeypatch) -> None:
    """The seabed study's step at 2 m with dropouts and latency, a 10 deg cone of 16 rays:
    the compiled loop's rows and summary are the Python loop's (the C core) bit for bit, and
    so are the forward readings handed to the core (count, sums in step order)."""
    loop = _compiled_or_skip()
    import sim_plant.closed_loop as cl
    from autopilot.ccore import make_c_step
    from sim_plant.studies.seabed_study import Job

    spec = Job("step", "dropouts", 2.0, 46.0, forward=True).spec()
    spec = dataclasses.replace(spec, rangers=dataclasses.replace(
        spec.rangers, forward_sonar=ForwardSonar(half_width_rad=math.radians(10.0), rays=16)))
    monkeypatch.setattr(cl, "RangeCollector", _Recorder)
    _Recorder.log = []
    a = cl.run(dataclasses.replace(spec, step_fn=make_c_step))
    chk: dict = {}
    b = loop.run_compiled(spec, chk)
    assert a.data.tobytes() == b.data.tobytes() and repr(a.summary) == repr(b.summary)
    assert chk["forward"] == _check(_Recorder.log)
    n, s, age = chk["forward"]
    assert n > 150 and s > 500.0 and age > 0.0  # 5 Hz (218 to today's collision at 43.7 s)


def test_the_compiled_3d_loop_is_byte_equal_with_the_sensor(monkeypatch) -> None:
    """A lawnmower over rough2d (turns: roll carried) with ArduSub's ranges and a 6 deg
    half-width: the compiled 3-D loop's rows, summary and forward readings are run3's."""
    _compiled_or_skip()
    import sim_plant.closed_loop3 as cl3
    from autopilot.ccore import make_c_step
    from autopilot.path3d import Lawnmower
    from sim_plant.compiled import loop3
    from sim_plant.models.rangers import ARDUSUB_OUTLIERS
    from sim_plant.models.seabed2d import make_seabed2d

    rg = dataclasses.replace(ARDUSUB_OUTLIERS, forward=True,
                             forward_sonar=ForwardSonar(half_width_rad=math.radians(6.0)))
    sc = cl3.RunSpec3(Lawnmower(2, 60.0, 45.0, 20.0), seabed=make_seabed2d("rough2d", seed=1),
                      params={"SB_ENABLE": 1, "SB_ALT_M": 3.0}, rangers=rg, duration_s=20.0)
    monkeypatch.setattr(cl3, "RangeCollector", _Recorder)
    _Recorder.log = []
    a = cl3.run3(dataclasses.replace(sc, step_fn=make_c_step))
    chk: dict = {}
    b = loop3.run_compiled3(sc, chk)
    assert a.data.tobytes() == b.data.tobytes() and repr(a.summary) == repr(b.summary)
    assert chk["forward"] == _check(_Recorder.log) and chk["forward"][0] == 100
