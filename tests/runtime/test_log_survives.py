"""The autopilot's log survives a SIGKILL (issue 10 item 5).

Before: the rows were kept in memory until exit, so ``kill -9`` lost them all. Now the recorder
writes log.csv as it goes (whole lines, flushed at least every FLUSH_S of wall time): after a
kill, the rows up to within 1 s of it are on disk and the CSV reads back. The complete log is
byte-identical to the old writer's (tests/sil_can/test_golden_logs.py)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS, LogRow, read_log_csv, write_log_csv
from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.recorder import FLUSH_S, Recorder
from tests.support.sil_util import Peer, autopilot_argv, wait_file

H = 1.0 / 200.0



def test_rows_are_on_disk_within_a_second_of_a_kill(tmp_path, procs):
    out = tmp_path / "ap"
    ap = procs.start(autopilot_argv(out, "--arm", "--timeout=30"))
    addr = ("127.0.0.1", wait_file(out / "ready.json", 60.0, ap)["plant_port"])
    plant = Peer()
    answered: list[tuple[float, int]] = []  # (monotonic time of the answer, samples answered)
    end = time.monotonic() + 3.0
    k = 0
    while time.monotonic() < end:
        tu = codec.time_usec_of(k, H)
        plant.send([codec.fin_status_message(tu, 0.0),
                    codec.odometry_message(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0)],
                   addr)
        plant.sock.settimeout(2.0)
        got = False
        while not got:  # the answer (the autopilot sends nothing else to the plant)
            data, _ = plant.sock.recvfrom(65535)
            got = any(m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu
                      for m in plant.dec.decode(data))
        k += 1
        answered.append((time.monotonic(), k))
    t_kill = time.monotonic()
    os.killpg(ap.pid, signal.SIGKILL)
    ap.wait(10)
    plant.close()
    header, rows = read_log_csv(out / "log.csv")
    assert header == list(LOG_COLUMNS)
    before = max(n for t, n in answered if t <= t_kill - 1.0)
    assert before > 100
    assert len(rows) >= before, (len(rows), before, k)
    assert len(rows) <= k
    assert np.allclose(rows[:, 0], np.arange(len(rows)) * H)  # the first rows, in order


def _row(i: int) -> LogRow:
    return LogRow(*([i * H] + [float(i) + 0.1] * (len(LOG_COLUMNS) - 1)))


def test_streamed_log_equals_the_one_shot_writer(tmp_path):
    rows = [_row(i) for i in range(500)]
    rows[3] = rows[3]._replace(z_e=float("nan"), A=float("inf"))
    rec = Recorder(tmp_path / "a")
    for r in rows:
        rec.row(r)
    rec.flush()
    assert (tmp_path / "a" / "log.csv").stat().st_size > 0  # on disk before the end
    rec.write({"x": 1})
    write_log_csv(tmp_path / "ref.csv", rows)
    assert (tmp_path / "a" / "log.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
    assert rec.summary(H, 0, 0)["steps"] == 500  # the summary is of the rows on disk
    assert FLUSH_S <= 1.0


def test_a_torn_last_line_is_ignored_by_the_reader(tmp_path):
    p = tmp_path / "log.csv"
    write_log_csv(p, [_row(i) for i in range(3)])
    whole = p.read_bytes()
    p.write_bytes(whole + b"0.015,1.1,2.")  # a line cut by a kill (no newline)
    header, rows = read_log_csv(p)
    assert rows.shape == (3, len(LOG_COLUMNS))
    p.write_bytes(whole + b"garbage,here\n")  # a complete but malformed line is still an error
    with pytest.raises(ValueError):
        read_log_csv(p)
