"""Fault injection at the senders of the SIL links, by composition (beyond the paper; all off by
default). Nothing here patches an object: the harness wraps the link objects before the process
uses them, and the process sees an endpoint and a bus as usual.

* :class:`FaultyEndpoint` wraps an :class:`autopilot.runtime.udp.UdpEndpoint`: each datagram it
  sends (``sendto``, and so ``send``) is dropped, corrupted (one bit flipped: the MAVLink CRC
  refuses it), duplicated or delayed, each with its own probability, decided by
  ``random.Random(seed)`` in datagram order, and only while the simulation time (``clock()``
  [s]) is inside the active window [t_start, t_end]. Every other attribute is the endpoint's.
* :class:`FaultyBus` (python-can's own pattern: a :class:`can.BusABC` around a real bus) drops,
  duplicates or corrupts a share of the CAN frames sent on it (a corrupted FIN_CMD fails the
  protocol's CRC at the servo).
* :class:`CanSpoof`: forged frames of a second sender (a far-step, same-step or replayed
  FIN_CMD, a FIN_STATUS with a fault bit) put on the bus at a simulated time: on the
  in-process servo chain (``RunSpec.servo_faults``, sim_plant.models.servo_chain) and, as
  ``--can-spoof-at T`` (one far-step FIN_CMD), by :class:`FaultyBus` in front of the
  autopilot's bus (docs/can-security.md). :class:`DronecanSpoof`: the DroneCAN profile's
  second senders (our node id with a transfer-id jump, a foreign node first, a forged servo
  Status) on the in-process DroneCAN chain (docs/dronecan.md).
* :func:`make_link_wrapper` builds, from the two configurations, the ``wrap_links(plant_ep, bus,
  clock)`` hook that :func:`autopilot.runtime.main.main` calls once with its links, and the
  ``counts()`` of what was injected.

Options (auv-plant and the harness's auv-autopilot, :mod:`sim_plant.processes.harness.autopilot_node`;
auv-sil passes them on, and the ``[faults]`` table of a ``--scenario`` file sets the same names
without the ``--`` and with ``_``): ``--udp-drop P``, ``--udp-dup P``, ``--udp-corrupt P``,
``--udp-delay-ms MS`` with ``--udp-delay-share P``, ``--udp-window T0,T1``, ``--can-drop P``,
``--can-dup P``, ``--can-corrupt P``, ``--can-window T0,T1``, ``--can-spoof-at T``,
``--fault-seed N``. See docs/faults.md.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ._bus import FaultyBus

__all__ = ["UdpFaultConfig", "CanFaultConfig", "CanSpoof", "DronecanSpoof", "FaultyEndpoint", "FaultyBus",
           "make_link_wrapper", "add_link_fault_args", "udp_config_from_args",
           "can_config_from_args", "parse_window"]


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
    """CAN faults of the frames one process sends (shares in [0, 1]; ``window`` [s];
    ``spoof_at`` [s, simulated]: one forged far-step FIN_CMD before the first command sent at
    or after it, None: none)."""

    drop: float = 0.0
    dup: float = 0.0
    corrupt: float = 0.0
    window: tuple[float, float] = (0.0, math.inf)
    seed: int = 0
    spoof_at: float | None = None

    def __post_init__(self) -> None:
        for n in ("drop", "dup", "corrupt"):
            _share(f"can {n}", getattr(self, n))
        if self.spoof_at is not None and not (math.isfinite(self.spoof_at)
                                              and self.spoof_at >= 0):
            raise ValueError(f"can spoof time must be >= 0 s, got {self.spoof_at}")

    @property
    def active(self) -> bool:
        return bool(self.drop or self.dup or self.corrupt or self.spoof_at is not None)


#: what :class:`CanSpoof` forges
SPOOF_KINDS = ("far_step", "same_step", "replay", "status_fault")


@dataclass(frozen=True)
class CanSpoof:
    """A second sender on the servo bus: ``count`` forged frames, one per control step from
    the first step at or after ``at_s`` [s, simulated time], each sent just before the
    genuine FIN_CMD of that step.

    Kinds: ``far_step`` a FIN_CMD ``offset`` steps ahead of the genuine one (the probe's case:
    default 10**6) with ``angle_deg``, and the counter the genuine sender uses next;
    ``same_step`` a FIN_CMD of the very step the genuine sender is about to send, with
    ``angle_deg`` (it wins that one step: without authentication it is indistinguishable);
    ``replay`` the genuine FIN_CMD of ``offset`` steps before (default 5), byte for byte;
    ``status_fault`` a FIN_STATUS with FAULT_STUCK and the counter after the last one the
    autopilot accepted (seen by the servo as a foreign status source). For
    :class:`sim_plant.models.servo_chain.ServoChain` (``RunSpec.servo_faults``). Raises ValueError
    for an unknown kind, a negative or non-finite time, a count below 1.
    """

    kind: str = "far_step"
    at_s: float = 0.0
    count: int = 1
    offset: int | None = None
    angle_deg: float = 30.0

    def __post_init__(self) -> None:
        if self.kind not in SPOOF_KINDS:
            raise ValueError(f"unknown spoof {self.kind!r} ({', '.join(SPOOF_KINDS)})")
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise ValueError(f"spoof time must be >= 0 s, got {self.at_s}")
        if int(self.count) < 1:
            raise ValueError("spoof count must be >= 1")

    def frames(self, k: int, link, h: float, sent: dict[int, bytes]) -> list:
        """The forged frames to put on the bus before the genuine command of step ``k``
        (stateless): ``link`` is the genuine sender's ServoLink (its next counter, its
        decoder), ``h`` the control period [s], ``sent`` the genuine FIN_CMD bytes by step."""
        import can

        from autopilot.runtime import servo_codec as sc

        first = math.ceil(self.at_s / h - 1e-9)
        if not first <= k < first + int(self.count):
            return []
        if self.kind == "replay":
            old = sent.get(k - (self.offset or 5))
            if old is None:
                return []
            return [can.Message(arbitration_id=sc.CMD_ID, data=old, is_extended_id=False)]
        if self.kind == "status_fault":
            tr = link.decoder.trackers.get(sc.STATUS_ID)
            c = 0 if tr is None or tr.last is None else (tr.last + 1) & 0x0F
            st = sc.Status(0.0, 0.0, sc.STATE_ENABLED, sc.FAULT_STUCK, c, (k + 1) & 0xFF)
            return [can.Message(arbitration_id=sc.STATUS_ID, data=sc.encode_status(st),
                                is_extended_id=False)]
        step = k + (self.offset if self.offset is not None else 10**6) \
            if self.kind == "far_step" else k
        cmd = sc.Command(self.angle_deg, True, link.counter, step % (1 << 32), True)
        return [can.Message(arbitration_id=sc.CMD_ID, data=sc.encode_command(cmd),
                            is_extended_id=False)]


#: what :class:`DronecanSpoof` forges
DRONECAN_SPOOF_KINDS = ("own_id", "foreign_first", "status")


@dataclass(frozen=True)
class DronecanSpoof:
    """A second sender on a DroneCAN servo bus (docs/dronecan.md), for
    :class:`sim_plant.models.servo_chain.DronecanChain` (``RunSpec.servo_faults``): ``count`` steps
    from the first step at or after ``at_s`` [s, simulated], frames put on the bus just before
    the genuine ArrayCommand of each step (seen by the servo and the autopilot's link).

    Kinds (issue #22 item 5):

    * ``own_id``: an ArrayCommand for the fin's actuator with the *autopilot's* node id and
      transfer id = the last one on the bus + ``tid_jump`` (default 16), ``angle_deg``;
    * ``foreign_first``: an ArrayCommand from node ``node_id`` (default 30) with the genuine
      step's transfer id (with ``at_s`` = 0 it speaks before the autopilot's first command);
    * ``status``: an actuator Status from the *servo's* node id with the transfer id of the
      genuine Status that will answer this step (k + 1) and position ``angle_deg``.

    Raises ValueError for an unknown kind, a negative or non-finite time, a count below 1, a
    node id outside 1..125 or a transfer-id jump outside 1..31.
    """

    kind: str = "own_id"
    at_s: float = 0.0
    count: int = 1
    angle_deg: float = 28.0
    node_id: int = 30
    tid_jump: int = 16

    def __post_init__(self) -> None:
        if self.kind not in DRONECAN_SPOOF_KINDS:
            raise ValueError(f"unknown DroneCAN spoof {self.kind!r} "
                             f"({', '.join(DRONECAN_SPOOF_KINDS)})")
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise ValueError(f"spoof time must be >= 0 s, got {self.at_s}")
        if int(self.count) < 1:
            raise ValueError("spoof count must be >= 1")
        if not 1 <= int(self.node_id) <= 125:
            raise ValueError(f"spoof node id must be in [1, 125], got {self.node_id}")
        if not 1 <= int(self.tid_jump) <= 31:
            raise ValueError(f"transfer-id jump must be in [1, 31], got {self.tid_jump}")

    def frames(self, k: int, link, h: float, sent: dict) -> list:
        """The forged frames before the genuine command of step ``k`` (stateless): ``link`` is
        the autopilot's :class:`~autopilot.runtime.dronecan_link.DronecanLink` (its node id,
        the servo's, the actuator id), ``h`` the control period [s]; ``sent`` unused."""
        from autopilot.runtime import dronecan_codec as dc

        first = math.ceil(self.at_s / h - 1e-9)
        if not first <= k < first + int(self.count):
            return []
        rad = math.radians(self.angle_deg)
        if self.kind == "own_id":  # the genuine command of step k - 1 was the last on the bus
            tid = (k - 1 + int(self.tid_jump)) % 32
            return dc.encode_array_command([(link.actuator_id, rad)], link.node_id, tid)
        if self.kind == "foreign_first":
            return dc.encode_array_command([(link.actuator_id, rad)], int(self.node_id), k % 32)
        return dc.encode_status(link.actuator_id, rad, 0.0, link.servo_node_id, (k + 1) % 32)


# --- UDP ---------------------------------------------------------------------------------------
class FaultyEndpoint:
    """A UdpEndpoint whose sent datagrams suffer faults. ``clock()`` is the simulation time [s].

    Per datagram sent inside the window, in this order and with one draw each (so the decisions
    depend only on the seed and the datagram's index among those sent inside the window): drop;
    else corrupt (one random bit flipped); then duplicate (sent twice); then delay (held
    ``delay_ms`` of wall time). Counted in ``counts``. The delayed datagrams are sent by the
    first ``sendto`` / ``send`` / ``recv_wait_raw`` / ``recv_wait`` / ``recv`` after they are
    due (the process's loops call one of them at least once per receive timeout), or by
    :meth:`pump`. Everything else (``port``, ``sock``, ``decoder``, ``tlog``, ``pack_*``,
    ``set_recv_timeout``, ``close``, the counters ...) is the inner endpoint's.
    """

    _OWN = frozenset({"inner", "cfg", "sim_clock", "rng", "held", "n", "counts"})

    def __init__(self, inner, cfg: UdpFaultConfig, clock: Callable[[], float]) -> None:
        self.inner = inner
        self.cfg = cfg
        self.sim_clock = clock  # not ``clock``: that is the endpoint's tlog clock [us]
        self.rng = random.Random(cfg.seed)
        self.held: list[tuple[float, int, bytes, object]] = []
        self.n = 0
        self.counts = {"seen": 0, "dropped": 0, "corrupted": 0, "duplicated": 0, "delayed": 0}

    # the endpoint's other attributes, read and written through
    def __getattr__(self, name: str):
        try:
            inner = self.__dict__["inner"]
        except KeyError:  # not yet initialised (copy, pickle): no endpoint to ask
            raise AttributeError(name) from None
        return getattr(inner, name)

    def __setattr__(self, name: str, value) -> None:
        if name in self._OWN:
            object.__setattr__(self, name, value)
        else:
            setattr(self.inner, name, value)

    def __repr__(self) -> str:
        return f"FaultyEndpoint({self.inner!r}, {self.cfg!r})"

    # --- sending ------------------------------------------------------------------------
    def sendto(self, data: bytes, addr) -> bool:
        if self.held:
            self.pump()
        c = self.cfg
        t0, t1 = c.window
        t = self.sim_clock()
        raw = self.inner.sendto
        if not (t0 <= t <= t1):
            return raw(data, addr)
        counts = self.counts
        counts["seen"] += 1
        r = self.rng
        u_drop, u_cor, u_dup, u_del = r.random(), r.random(), r.random(), r.random()
        bit = r.randrange(max(1, len(data) * 8))
        if u_drop < c.drop:
            counts["dropped"] += 1
            return True  # lost on the way: the sender cannot tell
        if u_cor < c.corrupt and data:
            b = bytearray(data)
            b[bit // 8] ^= 1 << (bit % 8)
            data = bytes(b)
            counts["corrupted"] += 1
        copies = 2 if u_dup < c.dup else 1
        if copies == 2:
            counts["duplicated"] += 1
        if c.delay_ms > 0 and u_del < c.delay_share:
            counts["delayed"] += 1
            due = time.monotonic() + c.delay_ms * 1e-3
            for _ in range(copies):
                self.n += 1
                heapq.heappush(self.held, (due, self.n, data, addr))
            return True
        ok = True
        for _ in range(copies):
            ok = raw(data, addr) and ok
        return ok

    def send(self, msgs, addr) -> bool:
        """:meth:`UdpEndpoint.send` through the faulty :meth:`sendto`."""
        if not isinstance(msgs, (list, tuple)):
            msgs = (msgs,)
        pack = self.inner.pack
        return self.sendto(b"".join(pack(m) for m in msgs), addr)

    def pump(self) -> None:
        """Send the delayed datagrams that are due (cheap when none are held)."""
        held = self.held
        if not held:
            return
        now = time.monotonic()
        raw = self.inner.sendto
        while held and held[0][0] <= now:
            _, _, data, addr = heapq.heappop(held)
            raw(data, addr)

    def next_due(self) -> float | None:
        """Wall time (``time.monotonic()``) the next delayed datagram is due, or None."""
        return self.held[0][0] if self.held else None

    # --- receiving: the endpoint's, after sending what is due ---------------------------
    def recv_wait_raw(self):
        if self.held:
            self.pump()
        return self.inner.recv_wait_raw()

    def recv_wait(self):
        if self.held:
            self.pump()
        return self.inner.recv_wait()

    def recv(self, max_datagrams: int = 64):
        """The endpoint's :meth:`recv` generator, the due datagrams sent first (at this call,
        not at the first iteration)."""
        if self.held:
            self.pump()
        return self.inner.recv(max_datagrams)


# --- CAN ---------------------------------------------------------------------------------------
def __getattr__(name: str):
    # FaultyBus subclasses can.BusABC: python-can is imported only when it is asked for (the
    # plant, which only needs the options and FaultyEndpoint, starts without it)
    if name == "FaultyBus":
        from ._bus import FaultyBus

        return FaultyBus
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --- composition -------------------------------------------------------------------------------
def make_link_wrapper(udp_cfg: UdpFaultConfig | None, can_cfg: CanFaultConfig | None):
    """``(wrap_links, counts)`` for :func:`autopilot.runtime.main.main`.

    ``wrap_links(plant_ep, bus, clock) -> (plant_ep', bus')``: the plant endpoint in a
    :class:`FaultyEndpoint` (window on ``clock()``, the process's simulation time [s]) when
    ``udp_cfg`` injects anything, the CAN bus (None: no servo) in a :class:`FaultyBus` when
    ``can_cfg`` does (window on the frame timestamps: the control time the runtime stamps each
    FIN_CMD with), else each unchanged. ``counts()`` -> ``{"udp_sent": {...} | None,
    "can_sent": {...} | None}`` (None: not wrapped).
    """
    made: dict[str, object] = {"udp": None, "can": None}

    def wrap_links(plant_ep, bus, clock: Callable[[], float]):
        if udp_cfg is not None and udp_cfg.active:
            plant_ep = made["udp"] = FaultyEndpoint(plant_ep, udp_cfg, clock)
        if bus is not None and can_cfg is not None and can_cfg.active:
            from ._bus import FaultyBus

            bus = made["can"] = FaultyBus(bus, can_cfg)
        return plant_ep, bus

    def counts() -> dict:
        u, c = made["udp"], made["can"]
        return {"udp_sent": dict(u.counts) if u is not None else None,  # type: ignore[attr-defined]
                "can_sent": dict(c.counts) if c is not None else None}  # type: ignore[attr-defined]

    return wrap_links, counts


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
        g.add_argument("--can-spoof-at", type=float, default=None, metavar="T",
                       help="one forged far-step FIN_CMD before the first command at or "
                            "after T [s, simulated] (docs/can-security.md)")
    g.add_argument("--fault-seed", type=int, default=0, help="seed of the fault decisions")


def udp_config_from_args(a: argparse.Namespace, seed_offset: int = 0) -> UdpFaultConfig:
    win = parse_window(a.udp_window) if getattr(a, "udp_window", None) else (0.0, math.inf)
    return UdpFaultConfig(a.udp_drop, a.udp_dup, a.udp_corrupt, a.udp_delay_ms,
                          a.udp_delay_share, win, int(a.fault_seed) + seed_offset)


def can_config_from_args(a: argparse.Namespace) -> CanFaultConfig:
    win = parse_window(a.can_window) if getattr(a, "can_window", None) else (0.0, math.inf)
    return CanFaultConfig(getattr(a, "can_drop", 0.0), getattr(a, "can_dup", 0.0),
                          getattr(a, "can_corrupt", 0.0), win, int(a.fault_seed),
                          getattr(a, "can_spoof_at", None))
