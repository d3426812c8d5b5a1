"""The ground-station link of the autopilot runtime (MAVProxy / QGroundControl usable).

The protocol as a ground station sees it is described in docs/gcs.md, and in the docstrings of
the parts of the port, one job each: telemetry (:mod:`.gcs_telemetry`: the messages, their
schedule and rates), commands (:mod:`.gcs_commands`: the parameter protocol, the commands, the
modes), the receive budget (:mod:`.gcs_receive`: flooding), signing (:mod:`.gcs_signing`) and
the small services (:mod:`.gcs_services`; the mission and the origin: :mod:`.gcs_mission`).
This module is the port itself (:class:`GcsPort`):
its peers and destinations, sending, STATUSTEXT; and the one import path of the parts.

Telemetry goes to every GCS peer heard from in the last 30 s (:data:`PEER_TIMEOUT_S`, as
``udpin``; at most :data:`MAX_PEERS`) and to ``--gcs-target`` addresses (as PX4's ``udp remote
14550``). With no destination at all the messages are still packed at their rates and written
to the tlog (not sent): the tlog always holds the telemetry.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from collections.abc import Callable, Sequence

from autopilot.geodetic import GeoOrigin

from .gcs_commands import _NAMES, COMMAND_IDS, GcsCommandHandler, GcsCommands
from .gcs_receive import (
    HEAVY_PER_TICK,
    LIGHT_IDS,
    LIMIT_TEXT_S,
    RX_BYTES_PER_TICK,
    RX_PACKETS_PER_TICK,
    GcsReceive,
    source_of,
)
from .gcs_signing import (
    MAX_REFUSED_SOURCES,
    SIGNING_TEXT_S,
    GcsSigning,
    load_signing_key,
    sign_link,
)
from .gcs_telemetry import (
    DATA_STREAMS,
    FAST_KEYS,
    MAX_TELEMETRY_HZ,
    MESSAGE_KEYS,
    TELEMETRY,
    GcsStatus,
    GcsTelemetry,
    max_rate_hz,
)
from .mavlink_codec import mavlink
from .param_stream import ParamStream, per_tick_for
from .udp import UdpEndpoint
from .vehicle_modes import (  # noqa: F401 (re-exported: the modes live there, gcs_services reads them too)
    SUB_ACRO,
    SUB_ALT_HOLD,
    SUB_MANUAL,
    SUB_MODES,
    SUB_STABILIZE,
    SUB_SURFACE,
    SUB_SURFTRAK,
    mode_name,
    vehicle_mode,
)

__all__ = ["GcsPort", "GcsStatus", "GcsCommands", "load_signing_key", "TELEMETRY",
           "MESSAGE_KEYS", "DATA_STREAMS", "SUB_MODES", "vehicle_mode", "max_rate_hz",
           "PEER_TIMEOUT_S", "MAX_PEERS", "FAST_KEYS", "MAX_TELEMETRY_HZ", "SIGNING_TEXT_S",
           "MAX_REFUSED_SOURCES", "RX_PACKETS_PER_TICK", "RX_BYTES_PER_TICK",
           "HEAVY_PER_TICK", "LIGHT_IDS", "COMMAND_IDS", "LIMIT_TEXT_S", "source_of"]

PEER_TIMEOUT_S = 30.0
MAX_PEERS = 4


class GcsPort(GcsTelemetry, GcsReceive, GcsCommandHandler, GcsSigning):
    """The ground-station port: telemetry from :class:`GcsStatus` snapshots, the parameter and
    command protocols through :class:`GcsCommands`. It knows nothing else of the runtime."""

    def __init__(self, ep: UdpEndpoint, status: Callable[[], GcsStatus], commands: GcsCommands,
                 targets=(), fast_hz: float = 10.0, signing_key: bytes | None = None, *,
                 mission_store: str | None = None, mission_items: Sequence = (),
                 origin: GeoOrigin | None = None) -> None:
        """``mission_store``, ``mission_items``, ``origin``: ``--mission-store``,
        ``--mission``'s items, ``--origin`` (:mod:`.gcs_mission`). Raises ValueError when
        ``mission_items`` are not held (refused by the check, or not stored)."""
        self.status = status
        self.cmd = commands
        self.heard_any = False
        self.ep = ep
        self.targets = list(targets)
        self.peers: dict[tuple, float] = {}
        self.rates = dict(TELEMETRY)
        for k in FAST_KEYS:
            self.rates[k] = fast_hz
        if signing_key is None:
            del self.rates["SIG_REFUSE"]
        self.default_rates = dict(self.rates)
        self.logged_counts: dict[str, int] = {}  # packed into the tlog only (no destination)
        #: refused packets (no or bad signature) by source "host:port sys S comp C"
        self.signing_refused: dict[str, int] = {}
        self.due: dict[str, int] = {}
        self._next_due = -(1 << 62)  # earliest due time in self.due (telemetry's fast exit)
        self.sent_counts: dict[str, int] = {}
        self.received = 0
        self._text_last: dict[str, float] = {}
        self._text_id = 0
        self.signing = signing_key is not None
        self._refused_seen = 0
        #: the parameter stream (PARAM_VALUE paced per tick, :meth:`tick`)
        self.params_out = ParamStream(_NAMES, per_tick_for(len(_NAMES),
                                                           commands.get_param("CTRL_RATE_HZ")))
        self._inbox: deque = deque()  # (message, addr) decoded, waiting for the heavy budget
        self._rx_packets = self._rx_bytes = self._rx_heavy = 0  # this tick's
        self._rx_limited = False  # this tick's budget ran out (counted once)
        self._last_refusal: tuple | None = None  # (name, value) of the last PARAM_SET refused
        #: what the receive budget left out (summary.json ``link.gcs.rx_limit``)
        self.rx_limit = {"packets_per_tick": RX_PACKETS_PER_TICK,
                         "bytes_per_tick": RX_BYTES_PER_TICK, "heavy_per_tick": HEAVY_PER_TICK,
                         "ticks_at_limit": 0, "datagrams_cut": 0, "bytes_dropped": 0,
                         "messages_deferred": 0, "unsigned_refused": 0}
        if signing_key is not None:
            sign_link(ep.mav, signing_key)
        #: the mission service's configuration (:class:`.gcs_mission.GcsMission`)
        self.mission_cfg = {"store_path": mission_store, "items": tuple(mission_items),
                            "origin": origin}
        self.services  # noqa: B018 - made now: the stored mission is loaded at start

    def targets_known(self) -> bool:
        """A ground station is configured or has spoken (the GCS-lost failsafe applies)."""
        return bool(self.targets) or self.heard_any

    # --- sending -----------------------------------------------------------------------
    def destinations(self) -> list:
        now = time.monotonic()
        for a in [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT_S]:
            del self.peers[a]
        return self.targets + [a for a in self.peers if a not in self.targets]

    def send(self, msgs, dests=None, log_only: bool = False) -> None:
        """Pack ``msgs`` (each into the tlog) and send them to ``dests`` (None: every
        destination). With no destination nothing is packed, unless ``log_only`` (telemetry):
        then the messages go into the tlog only."""
        dests = self.destinations() if dests is None else dests
        if not dests and not log_only:
            return
        if not isinstance(msgs, (list, tuple)):
            msgs = (msgs,)
        counts = self.sent_counts if dests else self.logged_counts
        for m in msgs:
            name = m.get_type()
            counts[name] = counts.get(name, 0) + 1
        data = b"".join(self.ep.pack(m) for m in msgs)
        for d in dests:
            self.ep.sendto(data, d)

    def statustext(self, severity: int, text: str, key: str | None = None,
                   min_interval: float = 0.0) -> None:
        """Send a STATUSTEXT (chunked beyond 50 characters); also logged by the runtime."""
        if key is not None and min_interval > 0:
            now = time.monotonic()
            if now - self._text_last.get(key, -1e9) < min_interval:
                return
            self._text_last[key] = now
        self.cmd.event(severity, text)
        if len(text) <= 50:
            self.send(mavlink.MAVLink_statustext_message(severity, text.encode(), 0, 0))
            return
        self._text_id = self._text_id % 65535 + 1
        chunks = [text[i:i + 50] for i in range(0, len(text), 50)]
        self.send([
            mavlink.MAVLink_statustext_message(severity, c.encode(), self._text_id, i)
            for i, c in enumerate(chunks)
        ])

    def handle(self, msgs, addr) -> None:
        """The messages of one datagram from ``addr``: the sender becomes a peer, the messages
        are handled in order within this tick's budget (the rest wait for the next tick)."""
        if addr not in self.targets:
            if addr not in self.peers and len(self.peers) >= MAX_PEERS:
                oldest = min(self.peers, key=self.peers.get)
                del self.peers[oldest]
            self.peers[addr] = time.monotonic()
        self._inbox.extend((m, addr) for m in msgs)
        self._drain()

    def tick(self) -> None:
        """Once per control tick (:meth:`.gcs_receive.GcsReceive.tick`: the parameter stream's
        share, a new receive budget), and the mission protocol's clock
        (:meth:`.gcs_mission.GcsMission.tick`: an upload's re-requests and timeout)."""
        super().tick()
        self.services.mission.tick()

    @property
    def mission(self):
        """The mission and the geodetic origin (:class:`.gcs_mission.GcsMission`): what the
        flight code reads (``mission.server.items``, ``.version``, ``.current``,
        ``.resume_pending``, ``mission.origin``) and tells (``mission.set_current(seq)``,
        ``mission.reached(seq)``)."""
        return self.services.mission

    @functools.cached_property
    def services(self):
        """The small services (:class:`.gcs_services.GcsServices`: FTP, TIMESYNC,
        SYSTEM_TIME, HOME_POSITION, missions and the origin, AVAILABLE_MODES), made with the
        port."""
        from .gcs_services import GcsServices  # on first use: the FTP server, the modes table

        return GcsServices(self)
