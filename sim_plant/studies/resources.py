"""What a long study costs the machine (issue 26): its peak resident memory, and a progress
line for runs that take minutes.

The peak is read from the kernel's own accounting (``getrusage``: ``ru_maxrss`` of this process,
and the largest of its waited-for children), so it costs nothing while the study runs. A study
on ``w`` worker processes has at most ``parent + w x largest child`` resident at once: that sum
is the bound a report states (the true peak of the sum is at or below it).
"""

from __future__ import annotations

import resource
import sys
import time
from typing import TextIO

__all__ = ["peak_rss", "Progress"]

_KIB = 1024.0  # ru_maxrss is in KiB on Linux


def peak_rss(workers: int) -> dict[str, float]:
    """The peak resident set sizes so far [MiB]: ``peak_rss_parent_mib`` (this process),
    ``peak_rss_worker_mib`` (the largest child that has ended and been waited for; 0 when the
    study ran in this process) and ``peak_rss_bound_mib`` = parent + ``workers`` x worker (the
    parent alone for ``workers`` <= 1)."""
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / _KIB
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / _KIB
    bound = me + (max(1, workers) * kids if workers > 1 else 0.0)
    return {"peak_rss_parent_mib": round(me, 1), "peak_rss_worker_mib": round(kids, 1),
            "peak_rss_bound_mib": round(bound, 1)}


class Progress:
    """A progress line on ``stream`` (stderr) at most every ``every_s`` seconds: done of total
    units, the rate and the time left. ``update(n)`` adds n units done."""

    def __init__(self, total: int, what: str, prog: str, every_s: float = 30.0,
                 stream: TextIO | None = None) -> None:
        self.total, self.what, self.prog, self.every_s = total, what, prog, every_s
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.t0 = self._last = time.monotonic()

    def update(self, n: int) -> None:
        self.done += n
        now = time.monotonic()
        if now - self._last < self.every_s or self.done >= self.total:
            return
        self._last = now
        rate = self.done / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        print(f"{self.prog}: {self.done} of {self.total} {self.what}, {rate:.1f}/s, "
              f"about {left / 60:.0f} min left", file=self.stream, flush=True)
