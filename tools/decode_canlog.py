#!/usr/bin/env python3
"""Decode a candump-style .log (or any python-can log) of the fin-servo bus into a table.

    python tools/decode_canlog.py FILE.log [--dbc autopilot/data/fin_servo.dbc] [--raw]

One row per frame: time (relative to the first frame), direction (R received / T sent by the
logging node), id, frame name, the decoded signals (angles in deg, STATE by name), and the
validation verdict of the codec (ok, or why the frame would be refused: bad_crc, counter, ...).
Frames of other ids are shown with their bytes.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def rows(path: str, dbc: str | None = None):
    import can
    import cantools

    from autopilot.runtime import servo_codec as sc

    db = cantools.database.load_file(dbc) if dbc else sc.database()
    ids = {m.frame_id for m in db.messages}
    checkers: dict[str, sc.Decoder] = {}
    t0 = None
    for msg in can.LogReader(path):
        t0 = msg.timestamp if t0 is None else t0
        direction = "R" if msg.is_rx else "T"
        key = direction if msg.arbitration_id in (sc.CMD_ID, sc.STATUS_ID, sc.HEARTBEAT_ID) else "?"
        dec = checkers.setdefault(key, sc.Decoder(accept=ids))
        verdict = "ok" if dec.decode(msg) is not None else dec.last_reason
        name, text = "", msg.data.hex().upper()
        if (not msg.is_error_frame and not msg.is_remote_frame and not msg.is_extended_id
                and msg.arbitration_id in ids):
            m = db.get_message_by_frame_id(msg.arbitration_id)
            name = m.name
            try:
                sig = m.decode(bytes(msg.data), decode_choices=True, scaling=True)
                text = " ".join(f"{k}={v}" for k, v in sig.items() if k != "CRC")
            except Exception as exc:  # a frame too short to decode
                text = f"{text} ({exc})"
        yield (msg.timestamp - t0, direction, f"{msg.arbitration_id:03X}", name, text, verdict)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log")
    ap.add_argument("--dbc", default=None, help="DBC file (default: the packaged one)")
    a = ap.parse_args(argv)
    if not pathlib.Path(a.log).exists():
        print(f"decode_canlog: no such file {a.log}", file=sys.stderr)
        return 2
    print(f"{'t [s]':>10}  d  id   {'frame':<13}  {'verdict':<16}  signals")
    for t, d, fid, name, text, verdict in rows(a.log, a.dbc):
        print(f"{t:10.6f}  {d}  {fid}  {name:<13}  {verdict:<16}  {text}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
