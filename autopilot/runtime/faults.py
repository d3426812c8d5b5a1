"""Fault injection at the senders of the SIL links (beyond the paper; all off by default).

* :class:`UdpFaults` wraps :meth:`UdpEndpoint.sendto` (and so ``send``): each datagram is
  dropped, corrupted (one bit flipped: the MAVLink CRC refuses it), duplicated or delayed, each
  with its own probability, decided by ``random.Random(seed)`` in datagram order, and only while
  the simulation time (``clock()`` [s]) is inside the active window [t_start, t_end].
* :class:`CanFaults` wraps ``bus.send`` of :class:`autopilot.runtime.servo_link.ServoLink`
  (drop / duplicate / corrupt a share of the CAN frames; a corrupted frame fails the
  protocol's CRC at the servo).

Options (auv-plant and auv-autopilot; auv-sil passes them on, and the ``[faults]`` table of a
``--scenario`` file sets the same names without the ``--`` and with ``_``): ``--udp-drop P``,
``--udp-dup P``, ``--udp-corrupt P``, ``--udp-delay-ms MS`` with ``--udp-delay-share P``,
``--udp-window T0,T1``, ``--can-drop P``, ``--can-dup P``, ``--can-corrupt P``,
``--can-window T0,T1``, ``--fault-seed N``. See docs/faults.md.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["UdpFaultConfig", "CanFaultConfig", "UdpFaults", "CanFaults", "add_link_fault_args",
           "udp_config_from_args", "can_config_from_args", "parse_window", "install_udp_faults"]


def parse_window(text) -> tuple[float, float]:
    """``"T0,T1"`` or a 2-sequence -> (t0, t1) [s]; T1 may be 'inf'. Raises ValueError."""
    if isinstance(text, str):
        parts = [p.strip() for p in text.split(",")]
    else:
        parts = list(text)
    if len(parts) != 2:
        raise ValueError(f"a window is T0,T1 (2 numbers), got {text!r}")
    t0, t1 = float(parts[0]), float(parts[1])
    if math.isnan(t0) or math.isnan(t1) or t0 < 0 or t1 < t0:
        raise ValueError(f"a window needs 0 <= T0 <= T1, got {text!r}")
    return t0, t1


def _share(name: str, v: float) -> float:
    v = float(v)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be a share in [0, 1], got {v}")
    return v


@dataclass(frozen=True)
class UdpFaultConfig:
    drop: float = 0.0
    dup: float = 0.0
    corrupt: float = 0.0
    delay_ms: float = 0.0
    delay_share: float = 0.0
    window: tuple[float, float] = (0.0, math.inf)
    seed: int = 0

    def __post_init__(self) -> None:
        for n in ("drop", "dup", "corrupt", "delay_share"):
            _share(f"udp {n}", getattr(self, n))
        if not (math.isfinite(self.delay_ms) and 0 <= self.delay_ms <= 10_000):
            raise ValueError(f"udp delay must be in [0, 10000] ms, got {self.delay_ms}")

    @property
    def active(self) -> bool:
        return bool(self.drop or self.dup or self.corrupt or (self.delay_ms and self.delay_share))


@dataclass(frozen=True)
class CanFaultConfig:
    drop: float = 0.0
    dup: float = 0.0
    corrupt: float = 0.0
    window: tuple[float, float] = (0.0, math.inf)
    seed: int = 0

    def __post_init__(self) -> None:
        for n in ("drop", "dup", "corrupt"):
            _share(f"can {n}", getattr(self, n))

    @property
    def active(self) -> bool:
        return bool(self.drop or self.dup or self.corrupt)


class UdpFaults:
    """Sender-side faults of one UdpEndpoint. ``clock()`` is the simulation time [s].

    Per datagram, in this order and with one draw each (so the decisions depend only on the
    seed and the datagram's index among those sent inside the window): drop; else corrupt (one
    random bit flipped); then duplicate (sent twice); then delay (held ``delay_ms`` of wall
    time, sent by :meth:`pump` or by the next send after it is due). Counted in ``counts``.
    """

    def __init__(self, cfg: UdpFaultConfig, raw_sendto: Callable, clock: Callable[[], float]):
        self.cfg = cfg
        self.raw = raw_sendto
        self.clock = clock
        self.rng = random.Random(cfg.seed)
        self.held: list[tuple[float, int, bytes, object]] = []
        self.n = 0
        self.counts = {"seen": 0, "dropped": 0, "corrupted": 0, "duplicated": 0, "delayed": 0}

    def sendto(self, data: bytes, addr) -> bool:
        self.pump()
        c = self.cfg
        t0, t1 = c.window
        t = self.clock()
        if not (t0 <= t <= t1):
            return self.raw(data, addr)
        self.counts["seen"] += 1
        r = self.rng
        u_drop, u_cor, u_dup, u_del = r.random(), r.random(), r.random(), r.random()
        bit = r.randrange(max(1, len(data) * 8))
        if u_drop < c.drop:
            self.counts["dropped"] += 1
            return True  # lost on the way: the sender cannot tell
        if u_cor < c.corrupt and data:
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            data = bytes(b)
            self.counts["corrupted"] += 1
        copies = 2 if u_dup < c.dup else 1
        if copies == 2:
            self.counts["duplicated"] += 1
        if c.delay_ms > 0 and u_del < c.delay_share:
            self.counts["delayed"] += 1
            due = time.monotonic() + c.delay_ms * 1e-3
            for _ in range(copies):
                self.n += 1
                heapq.heappush(self.held, (due, self.n, data, addr))
            return True
        ok = True
        for _ in range(copies):
            ok = self.raw(data, addr) and ok
        return ok

    def pump(self) -> None:
        """Send the delayed datagrams that are due (cheap when none are held)."""
        held = self.held
        if not held:
            return
        now = time.monotonic()
        while held and held[0][0] <= now:
            _, _, data, addr = heapq.heappop(held)
            self.raw(data, addr)

    def next_due(self) -> float | None:
        return self.held[0][0] if self.held else None


def install_udp_faults(ep, cfg: UdpFaultConfig, clock: Callable[[], float]) -> UdpFaults | None:
    """Wrap ``ep.sendto`` (``ep.send`` goes through it) when ``cfg`` injects anything."""
    if not cfg.active:
        return None
    inj = UdpFaults(cfg, ep.sendto, clock)
    ep.sendto = inj.sendto  # instance attribute: the class method stays untouched
    ep.faults = inj
    return inj


class CanFaults:
    """Wraps ``bus.send`` for the CAN frames one node sends (python-can Messages)."""

    def __init__(self, cfg: CanFaultConfig, raw_send: Callable,
                 clock: Callable[[], float] | None = None) -> None:
        self.cfg = cfg
        self.raw = raw_send
        self.clock = clock
        self.rng = random.Random(cfg.seed + 7919)  # not the UDP stream of the same seed
        self.counts = {"seen": 0, "dropped": 0, "corrupted": 0, "duplicated": 0}

    def send(self, msg, timeout=None) -> None:
        c = self.cfg
        t = self.clock() if self.clock is not None else float(msg.timestamp)
        if not (c.window[0] <= t <= c.window[1]):
            self.raw(msg)
            return
        self.counts["seen"] += 1
        r = self.rng
        u_drop, u_cor, u_dup = r.random(), r.random(), r.random()
        bit = r.randrange(max(1, len(msg.data) * 8))
        if u_drop < c.drop:
            self.counts["dropped"] += 1
            return
        if u_cor < c.corrupt and len(msg.data):
            import can

            d = bytearray(msg.data)
            d[bit // 8] ^= 1 << (bit % 8)
            msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(d),
                              is_extended_id=msg.is_extended_id, timestamp=msg.timestamp)
            self.counts["corrupted"] += 1
        self.raw(msg)
        if u_dup < c.dup:
            self.counts["duplicated"] += 1
            self.raw(msg)


# --- command-line options ----------------------------------------------------------------------
UDP_OPTS = ("udp_drop", "udp_dup", "udp_corrupt", "udp_delay_ms", "udp_delay_share")
CAN_OPTS = ("can_drop", "can_dup", "can_corrupt")


def add_link_fault_args(p: argparse.ArgumentParser, can_faults: bool = True) -> None:
    g = p.add_argument_group("fault injection (docs/faults.md; all off by default)")
    g.add_argument("--udp-drop", type=float, default=0.0, metavar="P",
                   help="share of the UDP datagrams this process sends that are dropped")
    g.add_argument("--udp-dup", type=float, default=0.0, metavar="P", help="... duplicated")
    g.add_argument("--udp-corrupt", type=float, default=0.0, metavar="P",
                   help="... with one bit flipped (refused by the CRC)")
    g.add_argument("--udp-delay-ms", type=float, default=0.0, metavar="MS",
                   help="delay of the delayed datagrams [ms, wall]")
    g.add_argument("--udp-delay-share", type=float, default=0.0, metavar="P",
                   help="share of the datagrams delayed by --udp-delay-ms")
    g.add_argument("--udp-window", default=None, metavar="T0,T1",
                   help="UDP faults only in this simulated-time window [s] (default always)")
    if can_faults:
        g.add_argument("--can-drop", type=float, default=0.0, metavar="P",
                       help="with --servo: share of the CAN commands dropped")
        g.add_argument("--can-dup", type=float, default=0.0, metavar="P", help="... duplicated")
        g.add_argument("--can-corrupt", type=float, default=0.0, metavar="P",
                       help="... with one bit flipped (refused by the servo's CRC)")
        g.add_argument("--can-window", default=None, metavar="T0,T1",
                       help="CAN faults only in this simulated-time window [s]")
    g.add_argument("--fault-seed", type=int, default=0, help="seed of the fault decisions")


def udp_config_from_args(a: argparse.Namespace, seed_offset: int = 0) -> UdpFaultConfig:
    win = parse_window(a.udp_window) if getattr(a, "udp_window", None) else (0.0, math.inf)
    return UdpFaultConfig(a.udp_drop, a.udp_dup, a.udp_corrupt, a.udp_delay_ms,
                          a.udp_delay_share, win, int(a.fault_seed) + seed_offset)


def can_config_from_args(a: argparse.Namespace) -> CanFaultConfig:
    win = parse_window(a.can_window) if getattr(a, "can_window", None) else (0.0, math.inf)
    return CanFaultConfig(getattr(a, "can_drop", 0.0), getattr(a, "can_dup", 0.0),
                          getattr(a, "can_corrupt", 0.0), win, int(a.fault_seed))
