"""auv-campaign's engines (issue 26 item 2): the compiled closed loop and the Python reference
give the same rows on a small sample (the sample CI checks), a scenario the compiled engine
refuses is flown in Python and counted, the runs go in batches, a bad engine name is one
line, and the report's worst runs carry replay commands the campaign's own parser accepts and
that fly the same run again."""

from __future__ import annotations

import dataclasses
import json
import shlex

import numpy as np
import pytest

from autopilot.params import PRESETS
from sim_plant.studies import campaign
from sim_plant.studies.campaign import (
    BATCH_SIZE,
    ENGINES,
    build_parser,
    fly,
    fly_one,
    main,
    read_table,
    replay_command,
    run_study,
    scenario_of,
)

N, DURATION = 6, 15.0


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> dict:
    """The campaign run from its CLI with each engine (n = 6, both presets, 15 s); the nominal
    check of the report flown once for both."""
    mp = pytest.MonkeyPatch()
    mp.setattr(campaign, "check_against_closed_loop", _cached_check())
    out = {}
    try:
        for engine in ENGINES:
            d = tmp_path_factory.mktemp(engine)
            assert main(["run", "--n", str(N), "--duration", str(DURATION), "--workers", "1",
                         "--engine", engine, "--out", str(d)]) == 0
            out[engine] = d
    finally:
        mp.undo()
    return out


def _cached_check():
    real = campaign.check_against_closed_loop
    memo: dict = {}

    def check(params: dict) -> dict:
        key = json.dumps(params, sort_keys=True)
        if key not in memo:
            memo[key] = real(params=params)
        return memo[key]

    return check


def test_compiled_and_python_engines_give_identical_rows(sample) -> None:
    a, b = (sample[e] / "runs.csv" for e in ENGINES)
    assert a.read_bytes() == b.read_bytes()
    rows = read_table(a)
    assert [(r["index"], r["preset"]) for r in rows] == [(i, p) for i in range(N) for p in PRESETS]
    # the vehicle did something: finite runs, some of them settled in the window
    assert all(r["finite"] for r in rows)
    ok = [r for r in rows if r["success"]]
    assert ok and all(r["settle_s"] < DURATION - campaign.SETTLE_BEFORE_END_S for r in ok)
    assert all(r["duration_s"] == DURATION for r in rows)
    for e in ENGINES:
        s = json.loads((sample[e] / "summary.json").read_text())
        assert s["engine"] == e and s["engine_fallbacks"] == 0 and s["runs"] == 2 * N
        assert 1 < s["batches"] < 2 * N  # batches of runs, not one task per run
        rep = (sample[e] / "report.md").read_text()
        assert f"{e} engine, 0 engine fallbacks" in rep.splitlines()[-1]


def test_report_has_the_tails_section(sample) -> None:
    rep = (sample["compiled"] / "report.md").read_text()
    assert "## Feasibility" in rep and "## Failures among the feasible scenarios" in rep
    tails = rep.split("## Tails")[1]
    assert "| metric | worse | group | runs | p50 | p90 | p99 | p99.9 | worst |" in tails
    for p in PRESETS:
        assert f"| settle time [s] (never: +inf) | high | {p} |" in tails
    assert "95 % Clopper-Pearson" in tails and "Failure taxonomy" in tails
    assert "| min altitude [m] |" not in tails  # no seabed in this campaign


def test_worst_runs_replay_with_the_campaigns_parser(sample, tmp_path) -> None:
    rep = (sample["compiled"] / "report.md").read_text()
    worst = rep.split("worst feasible runs")[1].split("Replay any run")[0]
    cmds = [ln.split("`")[1] for ln in worst.splitlines() if ln.startswith("| ") and "`" in ln]
    assert 1 <= len(cmds) <= 10
    rows = {(r["index"], r["preset"]): r for r in read_table(sample["compiled"] / "runs.csv")}
    for cmd in cmds:
        argv = shlex.split(cmd)
        assert argv[:2] == ["auv-campaign", "replay"]
        a = build_parser().parse_args(argv[1:])
        assert (a.seed, a.duration, a.engine) == (1, DURATION, "compiled")
        assert (a.index, a.preset) in rows
    # the worst one, replayed in the reference engine, is the same row
    a = build_parser().parse_args(shlex.split(cmds[0])[1:])
    assert main(["replay", "--seed", str(a.seed), "--index", str(a.index), "--preset", a.preset,
                 "--duration", str(a.duration), "--engine", "python",
                 "--out", str(tmp_path)]) == 0
    row = json.loads((tmp_path / "campaign_row.json").read_text())
    assert row == rows[(a.index, a.preset)]
    # the replayed trajectory is the one judged: its depth error over the last 10 s
    log = np.genfromtxt(tmp_path / "log.csv", delimiter=",", names=True)
    late = log["t"] >= DURATION - 10.0
    assert np.max(np.abs(log["z_e_true"][late])) == row["max_abs_z_e_last10s"]
    assert replay_command({"seed": 3, "index": 7, "preset": "field"}, "o") == (
        "auv-campaign replay --seed 3 --index 7 --preset field --out o")


def test_a_refused_scenario_is_flown_in_python_and_counted(monkeypatch) -> None:
    from sim_plant.compiled.loop import NotCompiled, run_compiled

    sc = scenario_of(campaign.draw(2, 0), "field", 5.0)
    refused = dataclasses.replace(sc, param_changes=((100.0, {}),))  # after the run's end
    with pytest.raises(NotCompiled):
        run_compiled(refused)
    res, by = fly(refused, "compiled")
    ref, by_py = fly(sc, "python")
    assert (by, by_py) == ("python", "python")
    assert np.array_equal(res.data, ref.data, equal_nan=True)
    assert fly(sc, "compiled")[1] == "compiled"
    real = campaign.scenario_of

    def patched(d, variant, duration=campaign.DURATION_S):
        s = real(d, variant, duration)
        return dataclasses.replace(s, param_changes=((100.0, {}),)) if d.index == 1 else s

    monkeypatch.setattr(campaign, "scenario_of", patched)
    stats: dict = {}
    rows = run_study(2, 3, workers=1, duration=5.0, engine="compiled", stats=stats)
    assert stats["engine_fallbacks"] == len(PRESETS) and stats["engine"] == "compiled"
    assert rows[len(PRESETS)] == fly_one((2, 1, tuple(PRESETS)[0], 5.0, "python"))


def test_bad_engine_is_one_clear_line(tmp_path, capsys) -> None:
    with pytest.raises(ValueError, match="unknown engine 'c'; choose from compiled, python"):
        run_study(1, 1, engine="c")
    with pytest.raises(ValueError, match="unknown engine"):
        fly_one((1, 0, "paper", 5.0, "numba"))
    with pytest.raises(SystemExit) as exc:
        main(["run", "--n", "1", "--engine", "c", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "invalid choice: 'c'" in err


def test_batches_cover_the_tasks_in_order() -> None:
    tasks = campaign._tasks(1, 1000, PRESETS, 60.0, "compiled")
    for w in (1, 2, 8):
        bs = campaign._batches(tasks, w)
        assert [t for b in bs for t in b] == tasks
        assert max(len(b) for b in bs) == BATCH_SIZE and len(bs) == len(tasks) // BATCH_SIZE
    small = campaign._batches(tasks[:12], 2)
    assert [len(b) for b in small] == [2] * 6
