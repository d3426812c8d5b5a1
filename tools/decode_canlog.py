#!/usr/bin/env python3
"""Decode a candump-style .log (or any python-can log) of the fin-servo bus into a table.

    python tools/decode_canlog.py FILE.log [--dbc autopilot/data/fin_servo.dbc] [--can-key KEY]

One row per frame: time (relative to the first frame; the first frame's date is printed
above the table), direction (R received / T sent by the logging node), id, frame name, the
validation verdict, the decoded content. Both profiles:

* DBC (11-bit ids, autopilot/data/fin_servo.dbc): the signals (angles in deg, STATE by name)
  and the codec's verdict (ok, or why the frame would be refused: bad_crc, counter, ...).
  Authenticator frames of a ``--can-key`` run (FIN_CMD_AUTH, FIN_SRV_AUTH;
  docs/can-security.md) are shown as such: FRESHNESS and MAC, ``unverified`` without the key;
  with ``--can-key FILE`` (the key file the run used) each is verified against the frames
  before it (``auth_ok``, or auth_bad_mac / auth_replay / auth_duplicate).
* DroneCAN (29-bit ids, docs/dronecan.md), decoded with pydronecan: message or service
  (request / response), the data type's name, source (and destination) node, transfer id,
  priority and every field, on the frame that completes the transfer (the frames before it:
  ``partial``); a broken transfer is ``bad_transfer``, a type pydronecan does not know
  ``unknown_type``.

Frames of other ids are shown with their bytes. Bad input (no such file, a file python-can
cannot read as a CAN log, an unreadable key or DBC file) gives one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import sys
from collections.abc import Iterator
from typing import Any

ROOT = pathlib.Path(__file__).resolve().parents[1]
PROG = "decode_canlog"


class InputError(ValueError):
    """Bad input: one line, exit 2."""


# --- DroneCAN -------------------------------------------------------------------------------

def _fmt_value(v: Any) -> str:
    """A pydronecan primitive or array as text (floats 6 significant digits; uint8 arrays as
    a string when printable, else hex)."""
    from dronecan import transport

    if isinstance(v, transport.ArrayValue):
        items = list(v)
        if items and all(isinstance(x, int) for x in items) and \
                getattr(getattr(v, "_type", None), "value_type", None) is not None and \
                getattr(v._type.value_type, "bitlen", 0) == 8:
            raw = bytes(items)
            if all(32 <= b < 127 for b in raw):
                return repr(raw.decode())
            return raw.hex()
        if not items and getattr(getattr(v._type, "value_type", None), "bitlen", 0) == 8:
            return "''"
        return "[" + ",".join(_fmt_value(x) for x in items) + "]"
    if isinstance(v, transport.PrimitiveValue):
        v = v.value
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _fields(obj: Any, prefix: str = "") -> Iterator[str]:
    """``name=value`` of every field of a pydronecan object, nested ones dotted, array
    elements indexed; an integer with a DSDL constant of its own gives its name too
    (``command_type=1:POSITION``)."""
    import dronecan
    from dronecan import transport

    if dronecan.is_union(obj):
        name = dronecan.get_active_union_field(obj)
        fields = {name: getattr(obj, name)}
    else:
        fields = dronecan.get_fields(obj)
    for name, v in fields.items():
        key = prefix + name
        if isinstance(v, transport.VoidValue):  # padding
            continue
        if isinstance(v, transport.CompoundValue):
            yield from _fields(v, key + ".")
        elif isinstance(v, transport.ArrayValue) and len(v) and isinstance(
                v[0], transport.CompoundValue):
            for i, x in enumerate(v):
                yield from _fields(x, f"{key}[{i}].")
        else:
            text = _fmt_value(v)
            raw = v.value if isinstance(v, transport.PrimitiveValue) else v
            if isinstance(raw, int) and not isinstance(raw, bool):
                try:
                    cname = dronecan.value_to_constant_name(obj, name)
                except Exception:  # no constants for this field
                    cname = None
                if isinstance(cname, str) and cname and not cname.isdigit():
                    text += ":" + cname
            yield f"{key}={text}"


class DronecanDecoder:
    """Reassembles a log's DroneCAN transfers with pydronecan (any data type its DSDL knows)."""

    MAX_PARTIAL = 64

    def __init__(self) -> None:
        self.partial: dict[tuple, list] = {}

    def row(self, msg) -> tuple[str, str, str]:
        """(frame name, verdict, content) of one 29-bit frame."""
        import dronecan
        from dronecan import transport

        mid = int(msg.arbitration_id) & 0x1FFFFFFF
        data = bytes(msg.data)
        service = bool(mid & 0x80)
        head = transport.Transfer()
        head.message_id = mid  # pydronecan's id parsing: kind, type id, nodes, priority
        kind = dronecan.dsdl.CompoundType.KIND_SERVICE if service else \
            dronecan.dsdl.CompoundType.KIND_MESSAGE
        dt = dronecan.DATATYPES.get((head.data_type_id, kind))
        name = dt.full_name if dt is not None else f"{'service' if service else 'message'} " \
            f"{head.data_type_id}"
        where = [("request" if head.request_not_response else "response") if service else "msg",
                 f"src={head.source_node_id}"]
        if service:
            where.append(f"dst={head.dest_node_id}")
        if not data:
            return name, "empty", " ".join(where)
        tail = data[-1]
        where += [f"tid={tail & 0x1F}", f"prio={head.transfer_priority}"]
        if dt is None:
            return name, "unknown_type", " ".join(where) + " " + data.hex().upper()
        frame = transport.Frame(mid, data)
        key = frame.transfer_key
        if tail & 0x80:
            self.partial[key] = []
            while len(self.partial) > self.MAX_PARTIAL:
                self.partial.pop(next(iter(self.partial)))
        got = self.partial.get(key)
        if got is None:
            return name, "no_start", " ".join(where) + " " + data.hex().upper()
        got.append(frame)
        if not tail & 0x40:
            return name, "partial", " ".join(where) + f" frame {len(got)}"
        del self.partial[key]
        tr = transport.Transfer()
        try:
            tr.from_frames(got)
        except transport.TransferError as exc:
            return name, "bad_transfer", " ".join(where) + f" ({exc})"
        except Exception as exc:  # pydronecan's unpacking of a short or odd payload
            return name, "bad_payload", " ".join(where) + f" ({type(exc).__name__})"
        if len(got) > 1:
            where.append(f"frames={len(got)}")
        try:
            fields = list(_fields(tr.payload))
        except Exception as exc:  # a payload pydronecan unpacked but cannot walk: its bytes
            fields = [f"({type(exc).__name__}) " + b"".join(bytes(f.bytes) for f in got).hex()]
        return name, "ok", " ".join([*where, *fields])


# --- DBC --------------------------------------------------------------------------------------

class DbcDecoder:
    """The DBC profile's frames: cantools' signals, the codec's verdict, the authenticators
    (verified with the key's per-sender Verifier when one is given)."""

    def __init__(self, dbc: str | None, key: bytes | None) -> None:
        import cantools

        from autopilot.runtime import servo_codec as sc

        self.sc = sc
        try:
            self.db = cantools.database.load_file(dbc) if dbc else sc.database()
        except Exception as exc:  # cantools raises many kinds on a bad file
            raise InputError(f"--dbc {dbc}: {' '.join(str(exc).split()) or type(exc).__name__}"
                             ) from None
        self.ids = {m.frame_id for m in self.db.messages}
        # authenticators are not frames of the codec's (its CRC and layout checks do not apply)
        self.plain = self.ids - set(sc.AUTH_IDS)
        self.checkers: dict[str, Any] = {}
        self.verifiers = ({i: sc.Verifier(key) for i in sc.AUTH_IDS} if key is not None
                          else None)
        #: which authenticator id protects which frame id
        self.auth_of = {sc.CMD_ID: sc.CMD_AUTH_ID, sc.STATUS_ID: sc.SRV_AUTH_ID,
                        sc.HEARTBEAT_ID: sc.SRV_AUTH_ID, sc.ALERT_ID: sc.SRV_AUTH_ID}

    def _signals(self, msg) -> tuple[str, str]:
        fid = int(msg.arbitration_id)
        text = bytes(msg.data).hex().upper()
        if fid not in self.ids:
            return "", text
        m = self.db.get_message_by_frame_id(fid)
        try:
            sig = m.decode(bytes(msg.data), decode_choices=True, scaling=True)
            text = " ".join(f"{k}={v}" for k, v in sig.items() if k != "CRC")
        except Exception as exc:  # a frame too short to decode
            text = f"{text} ({exc})"
        return m.name, text

    def row(self, msg, direction: str) -> tuple[str, str, str]:
        sc = self.sc
        fid = int(msg.arbitration_id)
        plain = not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id)
        name, text = self._signals(msg) if plain else ("", bytes(msg.data).hex().upper())
        if plain and fid in sc.AUTH_IDS:
            if self.verifiers is None:
                return name, "unverified", text
            v = self.verifiers[fid]
            before = dict(v.counts)
            got = v.check(bytes(msg.data))
            if got is not None:
                what = self.db.get_message_by_frame_id(got[0]).name \
                    if got[0] in self.ids else f"{got[0]:03X}"
                return name, "auth_ok", f"{text} (authenticates {what})"
            changed = [r for r in v.counts if v.counts[r] > before.get(r, 0)]
            return name, changed[0] if changed else "auth_refused", text
        key = direction if fid in (sc.CMD_ID, sc.STATUS_ID, sc.HEARTBEAT_ID) else "?"
        dec = self.checkers.setdefault(key, sc.Decoder(accept=self.plain))
        obj = dec.validate(msg)
        if obj is None:
            return name, dec.last_reason, text
        verdict = "ok" if dec.finish(fid, obj) is not None else dec.last_reason
        if self.verifiers is not None and fid in self.auth_of:
            self.verifiers[self.auth_of[fid]].hold(fid, bytes(msg.data), obj)
        return name, verdict, text


# --- the table --------------------------------------------------------------------------------

def read_log(path: str) -> list:
    """Every frame of the log (python-can's LogReader). Raises InputError on a file it cannot
    read as a CAN log."""
    import can

    p = pathlib.Path(path)
    if not p.is_file():
        raise InputError(f"no such file {path}")
    try:
        with can.LogReader(path) as reader:
            return list(reader)
    except Exception as exc:  # python-can's readers raise ValueError, IndexError, ...
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a CAN log python-can reads ({why})") from None


def rows(path: str, dbc: str | None = None, key: bytes | None = None):
    """(t [s] from the first frame, direction, id, frame name, content, verdict) per frame of
    the log at ``path``. Raises InputError on bad input."""
    return decode(read_log(path), dbc, key)


def decode(msgs: list, dbc: str | None = None, key: bytes | None = None):
    """:func:`rows` of frames already read. Raises InputError on a bad DBC file."""
    dbc_dec = DbcDecoder(dbc, key)
    dc_dec = DronecanDecoder()
    t0 = msgs[0].timestamp if msgs else 0.0
    for msg in msgs:
        direction = "R" if msg.is_rx else "T"
        if msg.is_extended_id and not msg.is_error_frame and not msg.is_remote_frame:
            name, verdict, text = dc_dec.row(msg)
            fid = f"{msg.arbitration_id:08X}"
        else:
            name, verdict, text = dbc_dec.row(msg, direction)
            fid = f"{msg.arbitration_id:03X}"
        yield (msg.timestamp - t0, direction, fid, name, text, verdict)


def _load_key(path: str) -> bytes:
    from autopilot.runtime.servo_link import load_can_key

    try:
        return load_can_key(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"--can-key {path}: {getattr(exc, 'strerror', None) or exc}") from None


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{PROG}: error: {message}\n")


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("log")
    ap.add_argument("--dbc", default=None, help="DBC file (default: the packaged one)")
    ap.add_argument("--can-key", default=None, metavar="FILE",
                    help="the run's CAN key file: verify the authenticator frames")
    a = ap.parse_args(argv)
    try:
        key = _load_key(a.can_key) if a.can_key else None
        msgs = read_log(a.log)
        table = list(decode(msgs, a.dbc, key))
        first = msgs[:1]
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if first:
        try:
            when = datetime.datetime.fromtimestamp(first[0].timestamp, datetime.UTC)
            print(f"# first frame {when.isoformat(timespec='microseconds')}")
        except (OverflowError, OSError, ValueError):
            print(f"# first frame at {first[0].timestamp} s")
    w = max([13, *(len(r[3]) for r in table)])
    print(f"{'t [s]':>10}  d  {'id':<8}  {'frame':<{w}}  {'verdict':<12}  content")
    for t, d, fid, name, text, verdict in table:
        print(f"{t:10.6f}  {d}  {fid:<8}  {name:<{w}}  {verdict:<12}  {text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
