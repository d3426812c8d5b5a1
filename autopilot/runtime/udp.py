"""The UDP socket of a MAVLink port: a non-blocking endpoint with its encoder/decoder and tlog tap
(the message side is :mod:`autopilot.runtime.mavlink_codec`)."""

from __future__ import annotations

import errno
import ipaddress
import select
import socket
import struct
from dataclasses import dataclass, field

from .mavlink_codec import (
    ACTUATOR_CODEC,
    FIN_STATUS_CODEC,
    ODOMETRY_CODEC,
    DatagramDecoder,
    FastCodec,
    LinkSigning,
    actuator2_message,
    actuator2_payload,
    actuator_message,
    actuator_payload,
    fin_status2_message,
    fin_status2_payload,
    fin_status_message,
    fin_status_payload,
    mavlink,
    odometry6_message,
    odometry6_payload,
    odometry_message,
    odometry_payload,
)
from .tlog import Tlog

__all__ = ["UdpEndpoint", "parse_hostport", "check_bind_address", "frames_within",
           "is_loopback"]

#: per-call non-blocking flag (0 where the platform has none: then sockets are non-blocking)
_DONTWAIT = getattr(socket, "MSG_DONTWAIT", 0)


def parse_hostport(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT`` or ``PORT`` -> (host, port). Raises ValueError."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = default_host, text
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"bad address {text!r}: port is not an integer") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"bad address {text!r}: port out of range")
    return host or default_host, p


def is_loopback(addr: str) -> bool:
    """``addr`` (an IPv4 address in dotted form) is a loopback address (127.0.0.0/8): only
    processes of this host can reach a socket bound to it. False for anything else."""
    try:
        return ipaddress.IPv4Address(addr).is_loopback
    except ValueError:
        return False


def frames_within(data: bytes, max_packets: int, max_bytes: int) -> tuple[int, int]:
    """(end, frames): the first ``end`` bytes of the datagram ``data`` hold ``frames`` whole
    MAVLink frames (v1 or v2, by their headers' lengths; garbage between them is kept for the
    decoder to count), at most ``max_packets`` of them and at most ``max_bytes`` bytes (the
    first frame is kept even if longer: a frame is at most 280 bytes). The rest of the datagram
    is over the budget. Cost: one step per frame kept (garbage is skipped by ``bytes.find``)."""
    n = len(data)
    i = frames = 0
    while i < n:
        b = data[i]
        if b == 0xFD:
            if n - i < 3:
                return n, frames
            length = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        elif b == 0xFE:
            if n - i < 2:
                return n, frames
            length = 8 + data[i + 1]
        else:  # garbage up to the next start byte
            j1, j2 = data.find(b"\xfd", i), data.find(b"\xfe", i)
            j = min(j for j in (j1, j2, n) if j >= 0)
            if j > max_bytes:
                return max_bytes, frames
            i = j
            continue
        if frames >= max_packets or (frames and i + length > max_bytes):
            return i, frames
        frames += 1
        i += length
    return min(i, n), frames


def check_bind_address(addr: str) -> str:
    """``addr`` if a UDP socket can be bound to it: an IPv4 address in dotted form that is
    this host's (or 0.0.0.0, every interface). Raises ValueError saying why not."""
    try:
        ip = ipaddress.IPv4Address(addr)
    except ValueError:
        raise ValueError(f"{addr!r} is not an IPv4 address (e.g. 127.0.0.1, 0.0.0.0)") from None
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((str(ip), 0))
    except OSError as exc:
        if exc.errno == errno.EADDRNOTAVAIL:
            raise ValueError(f"{addr} is not an address of this host") from None
        raise ValueError(f"cannot bind to {addr}: {exc.strerror or exc}") from None
    finally:
        s.close()
    return str(ip)


@dataclass
class UdpEndpoint:
    """A non-blocking UDP socket with a MAVLink encoder/decoder and a tlog tap.

    Optional MAVLink 2 signing of everything it sends and receives: :meth:`enable_signing`
    (:class:`autopilot.runtime.mavlink_codec.LinkSigning`; the GCS port uses pymavlink's own
    signing instead). Raises OSError with the address when the socket cannot be bound."""

    host: str
    port: int
    sysid: int
    compid: int
    tlog: Tlog
    clock: object = None  # callable -> tlog timestamp [us]
    sock: socket.socket = field(init=False)
    mav: mavlink.MAVLink = field(init=False)
    decoder: DatagramDecoder = field(init=False)
    sent: int = 0
    send_errors: int = 0
    signing: LinkSigning | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise OSError(f"UDP port {self.port} out of range [0, 65535]")
        self._open()
        self.mav = mavlink.MAVLink(None, self.sysid, self.compid)
        self.mav.robust_parsing = True
        self.decoder = DatagramDecoder(self.mav)

    def _open(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((self.host, self.port))
        except (OSError, OverflowError) as exc:
            self.sock.close()
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise OSError(f"cannot bind UDP {self.host}:{self.port}: {why}") from None
        # Blocking in the kernel with a receive timeout (SO_RCVTIMEO, :meth:`recv_wait`: one
        # system call per datagram in lockstep, no select), every other call non-blocking by
        # MSG_DONTWAIT. Without MSG_DONTWAIT (not Linux/BSD): a plain non-blocking socket.
        self._nb = _DONTWAIT
        self.sock.setblocking(bool(_DONTWAIT))
        self._rcvtimeo = None
        self.port = self.sock.getsockname()[1]

    def enable_signing(self, key: bytes, link_id: int = 0) -> LinkSigning:
        """Sign every frame sent from now on and refuse every received frame that is not
        signed with ``key`` (32 bytes; ValueError otherwise) or is replayed."""
        self.signing = LinkSigning(key, link_id)
        self.decoder.signing = self.signing
        return self.signing

    def now_usec(self) -> int:
        return int(self.clock()) if self.clock is not None else 0

    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.signing is not None:
            buf = self.signing.sign_frame(buf)
        self.tlog.write(self.now_usec(), buf)
        return buf

    def pack_fast(self, codec: FastCodec, payload: bytes) -> bytes:
        """Frame a full-size payload with the fast codec: the bytes :meth:`pack` gives for
        the same message (same sequence number, tlog entry)."""
        mav = self.mav
        seq = mav.seq
        if self.signing is None:
            buf = codec.frame(payload, seq, mav.srcSystem, mav.srcComponent)
        else:
            buf = codec.frame_signed(payload, seq, mav.srcSystem, mav.srcComponent, self.signing)
        mav.seq = (seq + 1) % 256
        self.tlog.write(self.now_usec(), buf)
        return buf

    def pack_odometry(self, time_usec: int, x, z, theta, u, w, q) -> bytes:
        if self.mav.signing.sign_outgoing:
            return self.pack(odometry_message(time_usec, x, z, theta, u, w, q))
        return self.pack_fast(ODOMETRY_CODEC, odometry_payload(time_usec, x, z, theta, u, w, q))

    def pack_fin_status(self, time_usec: int, delta: float) -> bytes:
        if self.mav.signing.sign_outgoing:
            return self.pack(fin_status_message(time_usec, delta))
        return self.pack_fast(FIN_STATUS_CODEC, fin_status_payload(time_usec, delta))

    def pack_actuator(self, time_usec: int, delta_c: float, armed: bool, lockstep: bool) -> bytes:
        if self.mav.signing.sign_outgoing:
            return self.pack(actuator_message(time_usec, delta_c, armed, lockstep))
        return self.pack_fast(ACTUATOR_CODEC, actuator_payload(time_usec, delta_c, armed, lockstep))

    def pack_odometry6(self, time_usec: int, *state: float) -> bytes:
        """ODOMETRY of a 6-DOF state (x, y, z, phi, theta, psi, u, v, w, p, q, r;
        :mod:`.mavlink3d`)."""
        if self.mav.signing.sign_outgoing:
            return self.pack(odometry6_message(time_usec, *state))
        return self.pack_fast(ODOMETRY_CODEC, odometry6_payload(time_usec, *state))

    def pack_fin_status2(self, time_usec: int, de: float, dr: float) -> bytes:
        """ACTUATOR_OUTPUT_STATUS of both fin pairs [rad]."""
        if self.mav.signing.sign_outgoing:
            return self.pack(fin_status2_message(time_usec, de, dr))
        return self.pack_fast(FIN_STATUS_CODEC, fin_status2_payload(time_usec, de, dr))

    def pack_actuator2(self, time_usec: int, de_c: float, dr_c: float, armed: bool,
                       lockstep: bool) -> bytes:
        """HIL_ACTUATOR_CONTROLS of both fin pairs' commands [rad]."""
        if self.mav.signing.sign_outgoing:
            return self.pack(actuator2_message(time_usec, de_c, dr_c, armed, lockstep))
        return self.pack_fast(ACTUATOR_CODEC, actuator2_payload(time_usec, de_c, dr_c, armed,
                                                                lockstep))

    def sendto(self, data: bytes, addr) -> bool:
        try:
            self.sock.sendto(data, self._nb, addr)
            self.sent += 1
            return True
        except OSError:  # peer gone (ECONNREFUSED on loopback), buffer full: counted, not fatal
            self.send_errors += 1
            return False

    def set_recv_timeout(self, seconds: float) -> None:
        """Timeout of :meth:`recv_wait` (SO_RCVTIMEO; set only when it changes)."""
        if seconds != self._rcvtimeo:
            self._rcvtimeo = seconds
            if self._nb:
                us = max(1, int(seconds * 1e6))
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                                     struct.pack("@ll", us // 1_000_000, us % 1_000_000))

    def recv_wait(self):
        """Wait (up to the :meth:`set_recv_timeout` timeout) for one datagram; return
        (messages, addr) as :meth:`recv` yields them, or None."""
        got = self.recv_wait_raw()
        if got is None:
            return None
        return self.decode_logged(got[0]), got[1]

    def decode_logged(self, data: bytes) -> list:
        """The messages of a received datagram, each written to the tlog."""
        msgs = self.decoder.decode(data)
        if msgs:
            t = self.now_usec()
            w = self.tlog.write
            for m in msgs:
                w(t, m._msgbuf)
        return msgs

    def recv_wait_raw(self):
        """:meth:`recv_wait` without the decoding: (datagram, addr) or None."""
        try:
            if self._nb:
                data, addr = self.sock.recvfrom(65535)
            else:
                r, _, _ = select.select([self.sock], [], [], self._rcvtimeo or 0.0)
                if not r:
                    return None
                data, addr = self.sock.recvfrom(65535)
        except OSError:  # timeout (EAGAIN), ICMP port unreachable of an earlier send
            return None
        return data, addr

    def send(self, msgs, addr) -> bool:
        """Pack ``msgs`` (one message or a list) into one datagram and send it to ``addr``."""
        if not isinstance(msgs, (list, tuple)):
            msgs = (msgs,)
        return self.sendto(b"".join(self.pack(m) for m in msgs), addr)

    def recv_limited(self, max_packets: int, max_bytes: int):
        """One waiting datagram, decoded only as far as the budget goes: (messages, addr,
        bytes used, bytes dropped) or None if none waits. Its first frames within
        ``max_packets`` and ``max_bytes`` (:func:`frames_within`) are decoded (and written to
        the tlog); the rest of it is dropped (the caller counts it). The GCS port's per-tick
        receive budget (docs/gcs.md, "Flooding and limits"); the plant port does not use it."""
        try:
            data, addr = self.sock.recvfrom(65535, self._nb)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # ICMP port unreachable of an earlier send: nothing to decode
            return [], None, 0, 0
        end, _frames = frames_within(data, max_packets, max_bytes)
        msgs = self.decode_logged(data[:end] if end < len(data) else data)
        return msgs, addr, end, len(data) - end

    def recv(self, max_datagrams: int = 64):
        """Yield (messages, addr) for the datagrams waiting (at most max_datagrams)."""
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535, self._nb)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable reported on a later recv: ignore
                continue
            msgs = self.decoder.decode(data)
            if msgs:
                t = self.now_usec()
                for m in msgs:
                    self.tlog.write(t, m.get_msgbuf())
            yield msgs, addr

    def close(self) -> None:
        self.sock.close()
