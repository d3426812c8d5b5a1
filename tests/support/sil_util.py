"""Helpers of the SIL tests: child processes that are always cleaned up, a fake peer socket."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from autopilot.runtime import mavlink_codec as codec

PY = sys.executable
CASE_I = ["--controller=saturated", "--initial=-4,15,0"]


class Procs:
    """Start processes in their own process groups; kill them all on close()."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, argv, **kw) -> subprocess.Popen:
        kw.setdefault("stdout", subprocess.PIPE)
        kw.setdefault("stderr", subprocess.PIPE)
        p = subprocess.Popen(argv, start_new_session=True, text=True, **kw)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                p.communicate(timeout=5)
            except (subprocess.TimeoutExpired, ValueError):
                pass


def wait_file(path: Path, timeout: float = 15.0, proc=None) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            try:
                return json.loads(path.read_text())
            except ValueError:
                pass
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process exited early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError(f"{path} did not appear within {timeout} s")


def autopilot_argv(out: Path, *extra) -> list[str]:
    return [PY, "-m", "autopilot.runtime.main", *CASE_I, "--plant-port=0", "--gcs-port=0",
            f"--ready-file={out / 'ready.json'}", f"--out={out}", *extra]


class Peer:
    """A UDP socket speaking MAVLink (a fake plant, autopilot or GCS)."""

    def __init__(self, sysid: int = 1, compid: int = codec.PLANT_COMPID) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.mav = codec.mavlink.MAVLink(None, sysid, compid)
        self.dec = codec.DatagramDecoder(codec.mavlink.MAVLink(None, 250, 1))
        self.last_addr = None

    def pack(self, msg) -> bytes:
        b = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return b

    def send(self, msgs, addr) -> None:
        if not isinstance(msgs, (list, tuple)):
            msgs = [msgs]
        self.sock.sendto(b"".join(self.pack(m) for m in msgs), addr)

    def raw(self, data: bytes, addr) -> None:
        self.sock.sendto(data, addr)

    def recv(self, timeout: float = 0.05):
        """Messages of every datagram that arrives within ``timeout``."""
        out = []
        end = time.monotonic() + timeout
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
                self.last_addr = addr
                out.extend(self.dec.decode(data))
                continue
            except (TimeoutError, BlockingIOError):
                pass
            if time.monotonic() >= end:
                return out

    def wait_for(self, pred, timeout: float):
        """All messages received until ``pred(msg)`` holds for one (returned last) or timeout.
        Returns as soon as it holds: the datagrams after it stay in the socket."""
        seen = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                data, addr = self.sock.recvfrom(65535)  # blocks up to the socket's 0.05 s
            except (TimeoutError, BlockingIOError):
                continue
            self.last_addr = addr
            for m in self.dec.decode(data):
                seen.append(m)
                if pred(m):
                    return m, seen
        return None, seen

    def close(self) -> None:
        self.sock.close()


def fallback_fin(ap_rows, action: str):
    """The fin [rad] the supervisor's fallback law (autopilot.fallback) commands on each row of
    the autopilot's own log (its measured theta, q, z): ``action`` "surface" or "neutral"."""
    import numpy as np

    from autopilot.fallback import neutral_fin, surface_fin
    from autopilot.params import Params
    from autopilot.record import LOG_COLUMNS

    p = Params({})
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    th, q, z = ap_rows[:, c["theta"]], ap_rows[:, c["q"]], ap_rows[:, c["z"]]
    if action == "surface":
        return np.array([surface_fin(p, True, a, b, d) for a, b, d in zip(th, q, z, strict=True)])
    return np.array([neutral_fin(p, True, a, b) for a, b in zip(th, q, strict=True)])


def held_trim(ap_rows, t_fire: float, h: float = 1.0 / 200.0) -> float:
    """The trim [rad] the fallback holds without navigation from t_fire [s]: the cycle's
    low-pass (autopilot.fallback.trim_update) of the expected fin angle over the rows of the
    autopilot's log before t_fire, fresh rows only (a row equal to the last is a frozen
    sample). Exact when no row is missing (no refused samples)."""
    import math

    from autopilot.fallback import trim_update
    from autopilot.params import Params
    from autopilot.record import LOG_COLUMNS
    from autopilot.supervisor import fin_reference

    p = Params({})
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    cols = [c[n] for n in ("x", "z", "theta", "u", "w", "q")]
    lim = math.radians(p.fin_dc_max_deg)
    fin_ref = trim = 0.0
    prev = None
    for r in ap_rows:
        if r[c["t"]] >= t_fire - 1e-9:
            break
        vals = tuple(r[cols])
        fresh = vals != prev
        prev = vals
        fin_ref = fin_reference(fin_ref, r[c["delta_c"]], h, p.fin_lambda_s, lim)
        if fresh and r[c["status"]] != 10:
            trim = trim_update(p, trim, fin_ref, h)
    return trim


def recv_match(gcs, type_, timeout=3.0, cond=None):
    """The first message of ``type_`` (and ``cond``) a pymavlink connection receives within
    ``timeout`` [s], or None."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(type=type_, blocking=True, timeout=0.2)
        if m is not None and (cond is None or cond(m)):
            return m
    return None


def sil_under_attack(sil_args, out: Path, attack, timeout: float = 60.0):
    """Run ``python -m sim_plant.processes.sil *sil_args --out=out`` and, once its GCS port is known,
    ``attack((host, gcs_port), stop, sink)`` in a thread until the run ends (``stop`` set).
    Returns (returncode, stdout, stderr, sink: the list the attack filled)."""
    procs = Procs()
    p = procs.start([sys.executable, "-m", "sim_plant.processes.sil", *sil_args, f"--out={out}"])
    stop = threading.Event()
    sink: list = []
    try:
        ports = wait_file(out / "ports.json", proc=p, timeout=timeout)
        threading.Thread(target=attack, args=(("127.0.0.1", ports["gcs_port"]), stop, sink),
                         daemon=True).start()
        stdout, stderr = p.communicate(timeout=timeout)
    finally:
        stop.set()
        procs.close()
    return p.returncode, stdout, stderr, sink
