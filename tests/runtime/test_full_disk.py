"""A full log disk does not kill the flight software (issue #22 item 7).

Before: on a 3 MB tmpfs the autopilot died at 7.5 s with two chained tracebacks (``tlog.write``,
OSError 28), with 200 KB at 0 steps, and auv-sil left a 0-byte ``summary.json.tmp``. Now every
writer goes through :mod:`autopilot.runtime.safe_io`: on ENOSPC / EFBIG / EIO it stops writing
that file (cut back to whole records), counts what it drops, says so once, and the control loop
flies to the end; the summary (written last, best effort, no 0-byte tmp left) says what was
dropped per file (``logging.dropped``).

The faults are portable: ``/dev/full`` (ENOSPC on every write) for the writers in process, and
RLIMIT_FSIZE with SIGXFSZ ignored (EFBIG once a file reaches the limit) in the autopilot child
of a two-process lockstep SIL, which flies against a real auv-plant whose own disk is fine."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import sys

import numpy as np
import pytest

from autopilot.record import LOG_COLUMNS, LogRow, read_log_csv
from autopilot.runtime.recorder import Recorder
from autopilot.runtime.tlog import Tlog
from tests.support.sil_util import PY, Procs, autopilot_argv, wait_file

H = 1.0 / 200.0
DEV_FULL = "/dev/full"
STEPS = 400  # 2 s at 200 Hz


def _row(i: int) -> LogRow:
    return LogRow(*([i * H] + [float(i) + 0.25] * (len(LOG_COLUMNS) - 1)))


@pytest.fixture
def full(tmp_path):
    if not os.path.exists(DEV_FULL):
        pytest.fail("/dev/full is needed (Linux)")

    def link(p):
        p.parent.mkdir(parents=True, exist_ok=True)
        p.symlink_to(DEV_FULL)
        return p
    return link


def test_tlog_on_a_full_disk_counts_what_it_drops(tmp_path, full, capsys):
    p = full(tmp_path / "x.tlog")
    t = Tlog(p)
    for k in range(3000):  # > one 64 KiB buffer
        t.write(k * 5000, b"\xfd" + bytes(40))
    t.close()
    t.close()
    g = t.guard
    assert g.failed and "ENOSPC" in g.error
    assert g.dropped == 3000 and g.written == 0 and g.dropped_bytes == 3000 * 49
    err = capsys.readouterr().err
    assert err.count("x.tlog") == 1 and "No space left on device" in err


def test_tlog_cut_back_to_whole_entries(tmp_path):
    """EFBIG in the middle of a batch (RLIMIT_FSIZE): the file keeps whole entries only."""
    p = tmp_path / "a.tlog"
    t = Tlog(p)
    entry = 8 + 41
    old = resource.getrlimit(resource.RLIMIT_FSIZE)
    h = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, old[1]))
    try:
        for k in range(5000):
            t.write(k, b"\xfd" + bytes(40))
        t.close()
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old)
        signal.signal(signal.SIGXFSZ, h)
    size = p.stat().st_size
    assert 0 < size <= 100_000 and size % entry == 0
    assert t.guard.written == size // entry and t.guard.written + t.guard.dropped == 5000
    assert "EFBIG" in t.guard.error


def test_recorder_on_a_full_disk_keeps_flying_and_says_it_once(tmp_path, full, capsys):
    out = tmp_path / "ap"
    full(out / "log.csv")
    rec = Recorder(out)
    for i in range(5000):  # more than one batch
        rec.row(_row(i))
        rec.maybe_flush()
    s = rec.summary(H, 0, 0)
    assert s["steps"] == 0  # nothing on disk to summarise ...
    rec.write(s)
    summ = json.loads((out / "summary.json").read_text())
    d = summ["logging"]["dropped"]["log.csv"]
    assert d["dropped_rows"] == 5000 and d["written_rows"] == 0 and "ENOSPC" in d["error"]
    assert summ["logging"]["rows_flown"] == 5000  # ... but every step was flown
    assert [e for e in summ["events"] if "log.csv" in e["text"]]  # the event of the run
    err = capsys.readouterr().err
    assert err.count("log.csv") == 1


def test_summary_on_a_full_disk_leaves_no_tmp(tmp_path, full, capsys):
    out = tmp_path / "ap"
    rec = Recorder(out)
    for i in range(10):
        rec.row(_row(i))
    (out / "summary.json.tmp").unlink()  # the room kept for it (safe_io.ReservedFile) is gone
    full(out / "summary.json.tmp")
    rec.write(rec.summary(H, 0, 0))  # does not raise
    assert not (out / "summary.json.tmp").exists() and not (out / "summary.json").exists()
    assert "summary.json" in capsys.readouterr().err
    _, rows = read_log_csv(out / "log.csv")  # the log is complete
    assert len(rows) == 10


def test_the_summary_gets_the_room_kept_for_it_on_a_disk_the_logs_filled(tmp_path):
    """A real full file system (a 256 KB tmpfs: root, as CI): the logs fill it during the run,
    the summary still goes into the room kept for it from the start (safe_io.ReservedFile)."""
    import subprocess

    from tests.support import require as _require

    _require.require(os.geteuid() == 0, "mounting a tmpfs needs root (CI runs as root)")
    out = tmp_path / "ap"
    out.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(out)],
                       capture_output=True, text=True)
    _require.require(r.returncode == 0, f"mount -t tmpfs: {r.stderr.strip()}")
    try:
        rec = Recorder(out)
        for i in range(2000):  # about 1.2 MB of rows: far beyond the disk
            rec.row(_row(i))
            if i % 100 == 0:
                rec.flush()
        with open(out / "filler", "wb", buffering=0) as f:  # and another writer takes the rest
            try:
                while True:
                    f.write(b"\0" * 512)
            except OSError:
                pass
        rec.write(rec.summary(H, 0, 0))
        summ = json.loads((out / "summary.json").read_text())
        d = summ["logging"]["dropped"]["log.csv"]
        assert "ENOSPC" in d["error"] and d["written_rows"] + d["dropped_rows"] == 2000
        assert summ["steps"] == d["written_rows"] > 0 and summ["logging"]["rows_flown"] == 2000
        assert not (out / "summary.json.tmp").exists()
    finally:
        subprocess.run(["umount", "-l", str(out)], capture_output=True)


class _FailingLogger:
    """A python-can Logger whose disk fills after ``n`` frames."""

    def __init__(self, n: int) -> None:
        self.n, self.got, self.stopped = n, 0, 0

    def __call__(self, msg) -> None:
        if self.got >= self.n:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.got += 1

    def stop(self) -> None:
        self.stopped += 1


def test_can_log_guard_counts_frames(tmp_path, capsys):
    from autopilot.runtime import safe_io

    inner = _FailingLogger(3)
    g = safe_io.safe_listener(lambda _p: inner, tmp_path / "can.log")
    for _ in range(10):
        g("frame")
    g.stop()
    assert inner.got == 3 and inner.stopped == 1
    assert g.guard.written == 3 and g.guard.dropped == 7
    assert capsys.readouterr().err.count("can.log") == 1


def _limit_fsize(limit: int):
    def pre() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of the signal
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return pre


def _fly(tmp_path, limit: int):
    """auv-autopilot (its files limited to ``limit`` bytes each) against auv-plant, 2 s."""
    procs = Procs()
    try:
        out = tmp_path / "ap"
        ap = procs.start(autopilot_argv(out, "--arm", "--timeout=10"),
                         preexec_fn=_limit_fsize(limit))
        port = wait_file(out / "ready.json", 60.0, ap)["plant_port"]
        pl = procs.start([PY, "-m", "sim_plant.processes.plant_node", "--controller=saturated",
                          "--initial=-4,15,0", f"--duration={STEPS * H!r}", "--clock=lockstep",
                          f"--autopilot=127.0.0.1:{port}", f"--out={tmp_path / 'plant'}"])
        pl_out, pl_err = pl.communicate(timeout=60)
        ap_out, ap_err = ap.communicate(timeout=30)
        return ap.returncode, ap_err, pl.returncode, pl_err, out
    finally:
        procs.close()


def _plant_flew_every_step(tmp_path) -> None:
    header, rows = read_log_csv(tmp_path / "plant" / "plant.csv")
    assert len(rows) == STEPS, len(rows)
    dc = rows[:, header.index("delta_c_applied")]
    assert np.isfinite(dc).all() and np.count_nonzero(dc) > STEPS // 2  # commanded, not held
    ps = json.loads((tmp_path / "plant" / "plant_summary.json").read_text())
    assert ps["steps"] == STEPS, ps.get("steps")


def test_sil_autopilot_on_a_full_disk_flies_to_the_end(tmp_path):
    rc, err, prc, perr, out = _fly(tmp_path, 48_000)
    assert rc == 0, err
    assert prc == 0, perr
    assert "Traceback" not in err
    _plant_flew_every_step(tmp_path)
    summ = json.loads((out / "summary.json").read_text())
    d = summ["logging"]["dropped"]
    assert d["log.csv"]["dropped_rows"] > 0 and "EFBIG" in d["log.csv"]["error"]
    assert d["log.csv"]["dropped_rows"] + d["log.csv"]["written_rows"] == STEPS
    assert d["log.csv"]["written_rows"] > 50  # the rows up to the limit are kept, whole
    assert d["autopilot.tlog"]["dropped_messages"] > 0
    assert summ["logging"]["rows_flown"] == STEPS
    assert summ["failsafe"]["events"] == [] and summ["runtime"]["failsafe_events"] == 0
    for f in ("log.csv", "autopilot.tlog"):  # said once each
        assert sum(f"{f}: File too large" in ln for ln in err.splitlines()) == 1, err
    _, rows = read_log_csv(out / "log.csv")  # what is on disk is whole rows, in order
    assert len(rows) == d["log.csv"]["written_rows"]
    assert np.allclose(rows[:, 0], np.arange(len(rows)) * H)


def test_sil_autopilot_with_no_room_at_all_flies_to_the_end(tmp_path):
    """As the issue's 200 KB disk (died at 0 steps): not even the log's header fits, nor the
    summary: the flight still goes on to its end, exit 0, the loss said on stderr, no tmp."""
    rc, err, prc, perr, out = _fly(tmp_path, 200)
    assert rc == 0, err
    assert prc == 0, perr
    _plant_flew_every_step(tmp_path)
    assert "summary.json" in err and "Traceback" not in err
    assert not (out / "summary.json.tmp").exists() and not (out / "summary.json").exists()
    assert (out / "log.csv").stat().st_size == 0


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
