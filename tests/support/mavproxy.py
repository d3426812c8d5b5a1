"""A real MAVProxy driven by a test: ``.venv/bin/mavproxy.py`` non-interactive on pipes
(commands in, output lines collected by a thread with the time each was read), as an operator
runs it with its default modules (tests/runtime/test_mavproxy_session.py,
test_mavproxy_mission.py)."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

MAVPROXY = str(Path(sys.executable).parent / "mavproxy.py")


class Session:
    """MAVProxy on pipes: commands in, output lines collected by a thread."""

    def __init__(self, argv) -> None:
        self.p = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, bufsize=1,
                                  start_new_session=True)
        self.lines: list[str] = []
        self.times: list[float] = []  # time.monotonic() each line was read [s]
        self.t = threading.Thread(target=self._read, daemon=True)
        self.t.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.times.append(time.monotonic())
            self.lines.append(line.rstrip("\n"))

    def when(self, pattern: str) -> float:
        """The time [s, monotonic] of the first output line matching ``pattern``."""
        rx = re.compile(pattern)
        return next(t for t, ln in zip(self.times, self.lines, strict=False) if rx.search(ln))

    def send(self, cmd: str) -> int:
        """Send a command; the index of the output from which its answer is looked for."""
        mark = len(self.lines)
        self.p.stdin.write(cmd + "\n")
        self.p.stdin.flush()
        return mark

    def expect(self, pattern: str, since: int = 0, timeout: float = 10.0) -> re.Match:
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        i = since
        while True:
            while i < len(self.lines):
                m = rx.search(self.lines[i])
                if m:
                    return m
                i += 1
            if time.monotonic() > end or self.p.poll() is not None:
                raise AssertionError(f"MAVProxy never printed {pattern!r}; output:\n"
                                     + "\n".join(self.lines[-60:]))
            time.sleep(0.05)

    def repeat(self, cmd: str, pattern: str, timeout: float = 10.0,
               every: float = 0.5) -> tuple[re.Match, int]:
        """Send ``cmd`` every ``every`` [s] until an output line after a send matches
        ``pattern`` (a command whose effect comes later: MAVProxy's ``param set`` is queued and
        prints nothing, ``param show`` shows it once the vehicle's PARAM_VALUE is in). Returns
        (the match, the index of the line it is in). Raises AssertionError (the output's tail):
        no match within ``timeout`` [s], or MAVProxy exited."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout
        i = self.send(cmd)
        first = i
        nxt = time.monotonic() + every
        while True:
            while i < len(self.lines):
                m = rx.search(self.lines[i])
                if m:
                    return m, i
                i += 1
            now = time.monotonic()
            if now > end or self.p.poll() is not None:
                raise AssertionError(f"MAVProxy never printed {pattern!r} after {cmd!r}; "
                                     "output:\n" + "\n".join(self.lines[first - 5:][-60:]))
            if now >= nxt:
                self.send(cmd)
                nxt = now + every
            time.sleep(0.02)

    def seq_lines(self, word: str, since: int = 0) -> list[tuple[int, float]]:
        """(N, time [s, monotonic]) of every output line ``WORD N`` from line ``since`` on,
        MAVProxy's prompt before it allowed: the wp module's ``waypoint N`` on each change of
        MISSION_CURRENT.seq (MAVProxy/modules/mavproxy_wp.py, ``mavlink_packet``)."""
        rx = re.compile(rf"(?:^|> ){re.escape(word)} (\d+)$")
        out = []
        for ln, t in zip(self.lines[since:], self.times[since:], strict=False):
            m = rx.search(ln.rstrip())
            if m:
                out.append((int(m.group(1)), t))
        return out

    def close(self) -> None:
        if self.p.poll() is None:
            try:
                self.p.stdin.close()
            except OSError:
                pass
            self.p.terminate()
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
