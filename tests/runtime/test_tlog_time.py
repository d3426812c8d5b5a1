"""Lockstep tlogs are stamped epoch + simulated time (issue 13): the epoch is the run's start time
(whole seconds) unless ``SOURCE_DATE_EPOCH`` or ``--tlog-epoch`` fixes it; auv-sil hands one
epoch to both children and records it (``tlog_epoch_s``). Same epoch: byte-identical tlogs;
another epoch: the same tlogs with every stamp moved by the difference; MAVLink tools show the
run's date; real-time tlogs keep the wall clock; bad epochs are one line and exit 2."""

from __future__ import annotations

import datetime
import json
import os
import struct
import subprocess
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from autopilot.runtime.tlog import EPOCH_ENV, MAX_EPOCH_S, Tlog, resolve_epoch
from tests.support.sil_util import PY

E1 = 1767225600  # 2026-01-01 00:00:00 UTC
SIL = [PY, "-m", "sim_plant.processes.sil", "--duration=3", "--no-plots", "--quiet"]
TLOGS = ("autopilot/autopilot.tlog", "plant/plant.tlog")
MAVLOGDUMP = Path(PY).parent / "mavlogdump.py"


def _env(**kw) -> dict:
    env = {k: v for k, v in os.environ.items() if k != EPOCH_ENV}
    env.update(kw)
    return env


def _sil(out: Path, *extra: str, env: dict | None = None) -> subprocess.CompletedProcess:
    r = subprocess.run([*SIL, f"--out={out}", *extra], capture_output=True, text=True,
                       timeout=180, env=env if env is not None else _env())
    assert r.returncode == 0, r.stdout + r.stderr
    return r


def _epochs(out: Path) -> tuple:
    """tlog_epoch_s of auv-sil's, the autopilot's and the plant's summaries."""
    return (json.loads((out / "summary.json").read_text())["sil"]["tlog_epoch_s"],
            json.loads((out / "autopilot" / "summary.json").read_text())["tlog_epoch_s"],
            json.loads((out / "plant" / "plant_summary.json").read_text())["tlog_epoch_s"])


def entries(data: bytes) -> list[tuple[int, bytes]]:
    """(stamp [us], frame) of every tlog entry (one MAVLink frame each)."""
    out, i = [], 0
    while i < len(data):
        (ts,) = struct.unpack_from(">Q", data, i)
        i += 8
        magic, n = data[i], data[i + 1]
        if magic == 0xFD:
            size = 12 + n + (13 if data[i + 2] & 1 else 0)
        elif magic == 0xFE:
            size = 8 + n
        else:
            raise AssertionError(f"no MAVLink frame at byte {i}")
        out.append((ts, data[i:i + size]))
        i += size
    return out


# --- the epoch --------------------------------------------------------------------------------
def test_resolve_epoch_option_then_environment_then_now() -> None:
    now = lambda: 1797334545.9  # noqa: E731
    assert resolve_epoch(None, {}, now) == 1797334545  # whole seconds
    assert resolve_epoch(None, {EPOCH_ENV: ""}, now) == 1797334545  # empty: unset
    assert resolve_epoch(None, {EPOCH_ENV: "1767225600"}, now) == E1
    assert resolve_epoch(None, {EPOCH_ENV: " 0\n"}, now) == 0
    assert resolve_epoch("123", {EPOCH_ENV: "5"}, now) == 123  # the option wins
    assert resolve_epoch(123, {}, now) == 123
    assert resolve_epoch("now", {EPOCH_ENV: "5"}, now) == 1797334545
    assert resolve_epoch("NOW", {EPOCH_ENV: "garbage"}, now) == 1797334545
    assert resolve_epoch(str(MAX_EPOCH_S), {}, now) == MAX_EPOCH_S


@pytest.mark.parametrize("bad", ["abc", "-5", "1.5", "", "1e9", "+3", "0x10", "１２",
                                 str(MAX_EPOCH_S + 1), "5 6"])
def test_resolve_epoch_refuses_anything_but_whole_seconds(bad) -> None:
    with pytest.raises(ValueError, match="--tlog-epoch"):
        resolve_epoch(bad, {})
    if bad.strip():
        with pytest.raises(ValueError, match=EPOCH_ENV):
            resolve_epoch(None, {EPOCH_ENV: bad})


def test_the_tlog_adds_its_offset_to_every_stamp(tmp_path) -> None:
    t = Tlog(tmp_path / "x.tlog", E1 * 1_000_000)
    t.write(0, b"\xfe\x00\x00\x00\x00\x00\x00\x00")
    t.write(5000, b"\xfe\x00\x01\x00\x00\x00\x00\x00")
    t.close()
    assert [ts for ts, _ in entries((tmp_path / "x.tlog").read_bytes())] == \
        [E1 * 1_000_000, E1 * 1_000_000 + 5000]


# --- lockstep runs ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("tlogtime")
    _sil(d / "env", env=_env(SOURCE_DATE_EPOCH=str(E1)))  # the epoch by the environment
    _sil(d / "opt", f"--tlog-epoch={E1}")  # by the option
    before = time.time()
    _sil(d / "now")  # neither: the start time
    after = time.time()
    return d, before, after


def test_same_epoch_byte_identical_tlogs(runs) -> None:
    d, _, _ = runs
    for f in ("log.csv", "plant/plant.csv", *TLOGS):
        assert (d / "env" / f).read_bytes() == (d / "opt" / f).read_bytes(), f
    assert _epochs(d / "env") == _epochs(d / "opt") == (E1, E1, E1)


def test_another_epoch_moves_every_stamp_by_the_difference(runs) -> None:
    d, before, after = runs
    ep = _epochs(d / "now")
    assert ep[0] == ep[1] == ep[2], ep  # auv-sil gave both children its one epoch
    assert int(before) <= ep[0] <= after, (before, ep, after)  # the run's start time
    assert (d / "now" / "log.csv").read_bytes() == (d / "env" / "log.csv").read_bytes()
    shift = (ep[0] - E1) * 1_000_000
    for f in TLOGS:
        a = entries((d / "env" / f).read_bytes())
        b = entries((d / "now" / f).read_bytes())
        assert len(a) == len(b) > 1000, f
        assert [fr for _, fr in a] == [fr for _, fr in b], f  # the same frames
        assert {tb - ta for (ta, _), (tb, _) in zip(a, b, strict=True)} == {shift}, f
        assert a[0][0] == E1 * 1_000_000  # the first entry at simulated time 0
        assert a[-1][0] - a[0][0] == pytest.approx(3e6, abs=0.01e6)  # 3 s of simulated time


def test_mavlink_tools_show_the_run_date(runs) -> None:
    d, _, _ = runs
    ep = _epochs(d / "now")[0]
    for f in TLOGS:
        conn = mavutil.mavlink_connection(str(d / "now" / f))
        m = conn.recv_match()
        conn.close()
        assert abs(m._timestamp - ep) < 86400, (f, m._timestamp, ep)
    r = subprocess.run([PY, str(MAVLOGDUMP), "--types", "HEARTBEAT",
                        str(d / "now" / "plant" / "plant.tlog")], capture_output=True,
                       text=True, timeout=120, env=_env(TZ="UTC"))
    assert r.returncode == 0, r.stderr
    day = datetime.datetime.fromtimestamp(ep, datetime.UTC).strftime("%Y-%m-%d")
    first = r.stdout.splitlines()[0]
    assert first.startswith(day) and "HEARTBEAT" in first, first
    assert not first.startswith("1970")


def test_realtime_tlogs_carry_the_wall_clock(tmp_path) -> None:
    before = time.time()
    _sil(tmp_path / "rt", "--clock=realtime", "--duration=0.5",
         env=_env(SOURCE_DATE_EPOCH=str(E1)))  # not used in real time
    after = time.time()
    assert _epochs(tmp_path / "rt") == (None, None, None)
    for f in TLOGS:
        e = entries((tmp_path / "rt" / f).read_bytes())
        assert len(e) > 10, f
        assert before * 1e6 <= e[0][0] <= e[-1][0] <= after * 1e6, f


# --- bad input --------------------------------------------------------------------------------
AP = ["-m", "autopilot.runtime.main", "--plant-port=0", "--gcs-port=0", "--duration=0.1"]
PL = ["-m", "sim_plant.processes.plant_node", "--autopilot=127.0.0.1:9", "--duration=0.1"]
SL = ["-m", "sim_plant.processes.sil", "--duration=0.1"]


@pytest.mark.parametrize("prog, argv, env, word", [
    ("auv-autopilot", [*AP, "--tlog-epoch", "abc"], None, "--tlog-epoch"),
    ("auv-autopilot", [*AP, "--tlog-epoch=-5"], None, "--tlog-epoch"),
    ("auv-autopilot", AP, "garbage", EPOCH_ENV),
    ("auv-plant", [*PL, "--tlog-epoch=1.5"], None, "--tlog-epoch"),
    ("auv-plant", [*PL, "--tlog-epoch=-1"], None, "--tlog-epoch"),
    ("auv-plant", PL, "-7", EPOCH_ENV),
    ("auv-sil", [*SL, "--tlog-epoch=abc"], None, "--tlog-epoch"),
    ("auv-sil", [*SL, "--tlog-epoch=-5"], None, "--tlog-epoch"),
    ("auv-sil", SL, "garbage", EPOCH_ENV),
])
def test_a_bad_epoch_is_one_line_and_exit_2(tmp_path, prog, argv, env, word) -> None:
    out = tmp_path / "out"
    r = subprocess.run([PY, *argv, f"--out={out}"], capture_output=True, text=True, timeout=60,
                       env=_env() if env is None else _env(SOURCE_DATE_EPOCH=env))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), r.stderr
    assert word in lines[0] and "whole seconds" in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists() or not any(out.iterdir())  # refused before anything ran
