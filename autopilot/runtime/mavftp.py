"""MAVLink FTP (``FILE_TRANSFER_PROTOCOL``, common.xml id 110), read-only: the parameter file.

The protocol is mavlink.io's "File Transfer Protocol" (docs/gcs.md, "FTP"). Every request is
the 251-byte ``payload`` of a FILE_TRANSFER_PROTOCOL message; its first 12 bytes are the header
(little-endian, :data:`HEADER`):

=====  ==================  ========================================================
bytes  field               meaning
=====  ==================  ========================================================
0-1    seq (uint16)        request number; a reply carries the request's seq + 1
2      session (uint8)     the client's session id (echoed: ArduPilot's behaviour)
3      opcode (uint8)      :class:`Op`; replies are ACK (128) or NAK (129)
4      size (uint8)        bytes used in ``data`` (a NAK: 1, the error code)
5      req_opcode (uint8)  in a reply: the opcode it answers
6      burst_complete      1 on the last packet of a BurstReadFile burst
7      padding             0
8-11   offset (uint32)     file offset of ReadFile / BurstReadFile / their replies
12-    data[239]           path (requests), file bytes or error code (replies)
=====  ==================  ========================================================

What this server holds is one virtual file, ``@PARAM/param.pck`` (ArduPilot's packed parameter
file, :func:`encode_param_pck`; ``?withdefaults=1`` adds the defaults), so MAVProxy and
QGroundControl load every parameter in one burst instead of one PARAM_VALUE each. Supported:
OpenFileRO, ReadFile, BurstReadFile, TerminateSession, ResetSessions, None (ACK). Everything
else is NAK UnknownCommand (the spec's answer to an opcode the server does not implement); a
path that is not held is NAK FileNotFound; a malformed request (shorter than the header, size
beyond 239, an empty path) is NAK InvalidDataSize; a read on a session that is not open is NAK
InvalidSession; a read at or past the end is NAK EOF. A repeated request (same seq) gets the
same answer again, computed afresh: every answer is a pure function of the request and the
session's snapshot (the file is built once, when it is opened).

No I/O here: :meth:`FtpServer.handle` takes a request payload and returns the reply payloads;
:mod:`.gcs_services` wraps them in FILE_TRANSFER_PROTOCOL messages.
"""

from __future__ import annotations

import logging
import math
import struct
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from enum import IntEnum

from pymavlink import mavftp_op as fop

__all__ = ["HEADER", "HEADER_LEN", "DATA_MAX", "PAYLOAD_LEN", "PARAM_FILE", "Op", "FtpError",
           "FtpPacket", "FtpFormatError", "FtpServer", "encode_param_pck"]

log = logging.getLogger(__name__)

#: seq, session, opcode, size, req_opcode, burst_complete, padding, offset
HEADER = struct.Struct("<HBBBBBBI")
HEADER_LEN = HEADER.size  # 12 bytes
PAYLOAD_LEN = 251  # FILE_TRANSFER_PROTOCOL.payload
DATA_MAX = PAYLOAD_LEN - HEADER_LEN  # 239 bytes of data per packet
#: the parameter file's path (ArduPilot's and MAVProxy's name)
PARAM_FILE = "@PARAM/param.pck"
#: packets of one BurstReadFile burst at most (239 B each; the parameter file needs about 5)
BURST_MAX_PACKETS = 16
#: open sessions kept at most; a new one beyond replaces the least recently used
MAX_SESSIONS = 8
#: param.pck magic numbers: values only / values and defaults
PCK_MAGIC, PCK_MAGIC_DEFAULTS = 0x671B, 0x671C
#: param.pck type codes (AP_PARAM_INT8 .. AP_PARAM_FLOAT) used here
PCK_INT32, PCK_FLOAT = 3, 4


class Op(IntEnum):
    """FTP opcodes (mavlink.io, "OpCodes"), pymavlink's (:mod:`pymavlink.mavftp_op`)."""

    NONE = fop.OP_None
    TERMINATE_SESSION = fop.OP_TerminateSession
    RESET_SESSIONS = fop.OP_ResetSessions
    LIST_DIRECTORY = fop.OP_ListDirectory
    OPEN_FILE_RO = fop.OP_OpenFileRO
    READ_FILE = fop.OP_ReadFile
    CREATE_FILE = fop.OP_CreateFile
    WRITE_FILE = fop.OP_WriteFile
    REMOVE_FILE = fop.OP_RemoveFile
    CREATE_DIRECTORY = fop.OP_CreateDirectory
    REMOVE_DIRECTORY = fop.OP_RemoveDirectory
    OPEN_FILE_WO = fop.OP_OpenFileWO
    TRUNCATE_FILE = fop.OP_TruncateFile
    RENAME = fop.OP_Rename
    CALC_FILE_CRC32 = fop.OP_CalcFileCRC32
    BURST_READ_FILE = fop.OP_BurstReadFile
    ACK = fop.OP_Ack
    NAK = fop.OP_Nack


class FtpError(IntEnum):
    """NAK error codes (``data[0]`` of a NAK; mavlink.io, "NAK Error Information"). pymavlink
    2.4.50 has them only in its FTP client (``pymavlink.mavftp.FtpError``, which imports
    mavutil into the flight process), so they are written out here, with the spec's values."""

    NONE = 0
    FAIL = 1
    FAIL_ERRNO = 2
    INVALID_DATA_SIZE = 3
    INVALID_SESSION = 4
    NO_SESSIONS_AVAILABLE = 5
    EOF = 6
    UNKNOWN_COMMAND = 7
    FILE_EXISTS = 8
    FILE_PROTECTED = 9
    FILE_NOT_FOUND = 10


class FtpFormatError(ValueError):
    """A payload that is not an FTP packet (shorter than the header, size beyond the data)."""


@dataclass(frozen=True)
class FtpPacket:
    """One FTP packet: the header's fields and ``data`` (``size`` bytes of it are used)."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int = 0
    burst_complete: int = 0
    offset: int = 0
    data: bytes = b""

    def pack(self) -> bytes:
        """The 251-byte payload (data zero-padded; MAVLink 2 trims the trailing zeros).

        Raises :class:`FtpFormatError` if ``data`` exceeds 239 bytes or a field its width."""
        if len(self.data) > DATA_MAX:
            raise FtpFormatError(f"FTP data of {len(self.data)} bytes (at most {DATA_MAX})")
        try:  # pymavlink's FTP_OP packs the header (HEADER's layout) and the data
            raw = fop.FTP_OP(self.seq, self.session, self.opcode, self.size, self.req_opcode,
                             self.burst_complete, self.offset, bytearray(self.data)).pack()
        except struct.error as exc:
            raise FtpFormatError(f"FTP header field out of range: {exc}") from None
        return bytes(raw) + bytes(DATA_MAX - len(self.data))

    @classmethod
    def unpack(cls, payload: bytes | Iterable[int]) -> FtpPacket:
        """Parse a request payload (bytes or the list of ints pymavlink decodes).

        Raises :class:`FtpFormatError` if it is shorter than the header or its size field
        exceeds the data it can hold."""
        raw = bytes(payload)
        if len(raw) < HEADER_LEN:
            raise FtpFormatError(f"FTP payload of {len(raw)} bytes (header is {HEADER_LEN})")
        seq, session, opcode, size, req_opcode, burst, _pad, offset = HEADER.unpack_from(raw)
        if size > DATA_MAX:
            raise FtpFormatError(f"FTP size {size} beyond {DATA_MAX}")
        data = raw[HEADER_LEN:HEADER_LEN + size]
        return cls(seq, session, opcode, size, req_opcode, burst, offset, data)


def _common_prefix(a: bytes, b: bytes) -> int:
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def _pck_value(v: float, as_int: bool) -> bytes:
    """A param.pck value: int32 or float32, little-endian (a default beyond int32: clipped)."""
    if as_int:
        return struct.pack("<i", max(-2**31, min(2**31 - 1, int(v))))
    return struct.pack("<f", v)


def encode_param_pck(params: Iterable[tuple[str, float, bool]],
                     defaults: Mapping[str, float] | None = None) -> bytes:
    """ArduPilot's packed parameter file (``@PARAM/param.pck``), as MAVProxy's
    ``param_ftp.ftp_param_decode`` reads it.

    ``params``: (name, value, is_int) in index order (the order of PARAM_VALUE's param_index).
    Header: magic (0x671B; 0x671C with ``defaults``), count in the file, total count (uint16
    each). Then per parameter: a type byte (low nibble: 3 int32, 4 float32; high nibble bit 0:
    a default follows, only when ``defaults`` is given and it differs from the value), a length
    byte (high nibble: name bytes stored - 1, low nibble: bytes shared with the previous name,
    at most 15), the stored name bytes, the value (little-endian), the default if flagged.
    An integer parameter outside int32 is written as float32.

    Raises ValueError for a name that is empty, longer than 16 bytes or not ASCII, a non-finite
    value, or more than 65535 parameters."""
    rows = list(params)
    if len(rows) > 0xFFFF:
        raise ValueError(f"{len(rows)} parameters: param.pck holds at most 65535")
    out = bytearray(struct.pack("<HHH", PCK_MAGIC if defaults is None else PCK_MAGIC_DEFAULTS,
                                len(rows), len(rows)))
    last = b""
    for name, value, is_int in rows:
        nb = name.encode("ascii")
        if not 1 <= len(nb) <= 16:
            raise ValueError(f"parameter name {name!r}: 1 to 16 ASCII characters")
        if not math.isfinite(value):
            raise ValueError(f"parameter {name}: non-finite value {value!r}")
        as_int = is_int and float(value).is_integer() and -2**31 <= value < 2**31
        code = PCK_INT32 if as_int else PCK_FLOAT
        blob = _pck_value(value, as_int)
        flags = 0
        if defaults is not None and name in defaults and defaults[name] != value:
            flags = 1
            blob += _pck_value(defaults[name], as_int)
        common = min(15, _common_prefix(last, nb), len(nb) - 1)
        stored = nb[common:]
        out += bytes(((flags << 4) | code, ((len(stored) - 1) << 4) | common)) + stored + blob
        last = nb
    return bytes(out)


class FtpServer:
    """The read-only FTP server over a set of virtual files.

    ``files``: path -> a callable ``(query) -> bytes`` building the file when it is opened
    (``query``: the part of the path after ``?``, e.g. ``withdefaults=1``). Sessions are keyed
    by ``(client, session id)``; ``client`` is whatever the caller uses to tell clients apart
    (the UDP address and the sender's system/component)."""

    def __init__(self, files: Mapping[str, Callable[[str], bytes]],
                 max_sessions: int = MAX_SESSIONS) -> None:
        self.files = dict(files)
        self.max_sessions = max_sessions
        self.sessions: OrderedDict[tuple, bytes] = OrderedDict()
        #: requests by opcode name, NAKs by error name (summary, tests)
        self.counts: dict[str, int] = {}

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def handle(self, client, payload: bytes | Iterable[int]) -> list[bytes]:
        """The reply payloads (251 bytes each) to one request payload from ``client``.

        A payload that is not an FTP packet gets NAK InvalidDataSize if its header can be read
        and nothing otherwise; an ACK or NAK sent to us (a client's mistake) gets nothing.
        Never raises for any payload."""
        raw = bytes(payload)
        try:
            req = FtpPacket.unpack(raw)
        except FtpFormatError as exc:
            self._count("malformed")
            log.debug("FTP: %s", exc)
            if len(raw) < HEADER_LEN:
                return []
            seq, session, opcode = HEADER.unpack_from(raw)[:3]
            head = FtpPacket(seq, session, opcode, 0)
            return [self._nak(head, FtpError.INVALID_DATA_SIZE).pack()]
        try:
            name = Op(req.opcode).name
        except ValueError:
            name = f"op{req.opcode}"
        self._count(name)
        if req.opcode in (Op.ACK, Op.NAK):
            return []
        return [p.pack() for p in self._dispatch(client, req)]

    # --- replies -------------------------------------------------------------------------
    def _reply(self, req: FtpPacket, **kw) -> FtpPacket:
        base = dict(seq=(req.seq + 1) & 0xFFFF, session=req.session, opcode=Op.ACK, size=0,
                    req_opcode=req.opcode, burst_complete=0, offset=0, data=b"")
        base.update(kw)
        return FtpPacket(**base)

    def _nak(self, req: FtpPacket, error: FtpError) -> FtpPacket:
        self._count(f"nak_{error.name.lower()}")
        return self._reply(req, opcode=Op.NAK, size=1, data=bytes((int(error),)),
                           offset=req.offset)

    def _dispatch(self, client, req: FtpPacket) -> list[FtpPacket]:
        op = req.opcode
        key = (client, req.session)
        if op == Op.NONE:
            return [self._reply(req)]
        if op == Op.RESET_SESSIONS:  # this client's sessions; always ACK
            for k in [k for k in self.sessions if k[0] == client]:
                del self.sessions[k]
            return [self._reply(req)]
        if op == Op.TERMINATE_SESSION:
            self.sessions.pop(key, None)  # ACK even if it was not open (idempotent on retries)
            return [self._reply(req)]
        if op == Op.OPEN_FILE_RO:
            return [self._open(key, req)]
        if op in (Op.READ_FILE, Op.BURST_READ_FILE):
            data = self.sessions.get(key)
            if data is None:
                return [self._nak(req, FtpError.INVALID_SESSION)]
            self.sessions.move_to_end(key)
            chunk = min(req.size or DATA_MAX, DATA_MAX)
            if req.offset >= len(data):
                return [self._nak(req, FtpError.EOF)]
            if op == Op.READ_FILE:
                part = data[req.offset:req.offset + chunk]
                return [self._reply(req, size=len(part), offset=req.offset, data=part)]
            return self._burst(req, data, chunk)
        return [self._nak(req, FtpError.UNKNOWN_COMMAND)]

    def _open(self, key, req: FtpPacket) -> FtpPacket:
        path = req.data.split(b"\0", 1)[0]
        if not path:
            return self._nak(req, FtpError.INVALID_DATA_SIZE)
        try:
            text = path.decode("ascii")
        except UnicodeDecodeError:
            return self._nak(req, FtpError.FILE_NOT_FOUND)
        base, _, query = text.partition("?")
        make = self.files.get(base)
        if make is None:
            return self._nak(req, FtpError.FILE_NOT_FOUND)
        try:
            data = make(query)
        except Exception as exc:  # noqa: BLE001 - a file that cannot be built is a failure
            log.warning("FTP: building %s failed: %r", base, exc)
            return self._nak(req, FtpError.FAIL)
        self.sessions.pop(key, None)  # a re-open (a retried request) replaces the snapshot
        while len(self.sessions) >= self.max_sessions:
            self.sessions.popitem(last=False)
        self.sessions[key] = data
        return self._reply(req, size=4, data=struct.pack("<I", len(data)))

    def _burst(self, req: FtpPacket, data: bytes, chunk: int) -> list[FtpPacket]:
        """Packets of ``chunk`` bytes from the offset to the end (at most BURST_MAX_PACKETS);
        burst_complete on the last. A last packet shorter than ``chunk`` tells the client the
        file ended (MAVProxy's rule); a file ending on a packet boundary is told by the NAK EOF
        of the client's next burst request."""
        out = []
        seq = req.seq
        off = req.offset
        while off < len(data) and len(out) < BURST_MAX_PACKETS:
            part = data[off:off + chunk]
            out.append(FtpPacket((seq + 1) & 0xFFFF, req.session, Op.ACK, len(part),
                                 req.opcode, 0, off, part))
            seq += 1
            off += len(part)
        last = out[-1]
        out[-1] = FtpPacket(last.seq, last.session, last.opcode, last.size, last.req_opcode, 1,
                            last.offset, last.data)
        return out
