#!/usr/bin/env python3
"""Plot fields of a MAVLink telemetry log (.tlog) against time, or list what a tlog holds.

    tools/plot_tlog.py FILE.tlog --field ODOMETRY.z [--field MSG.field ...] --out plot.png
                       [--x time|time_usec]
    tools/plot_tlog.py FILE.tlog --list

pymavlink's own ``mavgraph.py`` does not work with the matplotlib this project installs (it calls
``plot_date``, which matplotlib removed); this is the replacement for the tlogs ``auv-sil`` writes
(``out/sil/autopilot/autopilot.tlog``, ``out/sil/plant/plant.tlog``).

Each ``MSG.field`` (an array element as ``MSG.field[i]``, e.g. ``ACTUATOR_OUTPUT_STATUS.actuator[0]``)
gets its own panel on a shared time axis: with ``--x time`` (default) the tlog's time stamp of each
message from the start of the run, with ``--x time_usec`` the message's own ``time_usec`` (or
``time_boot_ms``). The start is the run's tlog epoch when the tlog's folder has the runner's summary
(``summary.json`` / ``plant_summary.json`` with ``tlog_epoch_s``: a lockstep run, whose stamps are
epoch + simulated time, so the axis is the simulated time), else the first message's stamp (a
real-time run: wall-clock stamps). A depth
(``ODOMETRY.z``, ``LOCAL_POSITION_NED.z``: NED, down positive) is drawn with the axis pointing down.
``--list`` prints every message type present with its count and fields.

Exit status: 0 done; 2 bad input (missing file, not a tlog, unknown message or field, no such
messages in the file), reported in one line ``plot_tlog: error: ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections import Counter

os.environ.setdefault("MAVLINK20", "1")  # the SIL tlogs are MAVLink 2

import numpy as np  # noqa: E402

# Fields whose value is a depth (NED z, down positive): drawn with the axis pointing down.
DEPTH_FIELDS = frozenset({"ODOMETRY.z", "LOCAL_POSITION_NED.z", "GLOBAL_POSITION_INT.relative_alt"})
_SPEC = re.compile(r"^([A-Z0-9_]+)\.([a-z0-9_]+)(?:\[(\d+)\])?$")


#: the MAVLink dialect tlogs are read with (ArduPilot's: common.xml and more)
DIALECT = "ardupilotmega"


class TlogError(Exception):
    """Bad input: reported as one line, exit 2."""


def _open(path: str):
    if not os.path.exists(path):
        raise TlogError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise TlogError(f"{path}: not a file")
    if os.path.getsize(path) == 0:
        raise TlogError(f"{path}: empty file, not a tlog")
    from pymavlink import mavutil

    try:
        # the dialect named, not the process's current one (mavutil's is global: whoever
        # set it last in this process would decide what this tlog holds)
        return mavutil.mavlink_connection(path, robust_parsing=True, dialect=DIALECT)
    except Exception as e:  # pymavlink raises assorted types on unreadable files
        raise TlogError(f"{path}: cannot read as a tlog ({e})") from None


def _messages(path: str, type_: str | None = None):
    """Yield the decoded messages of a tlog (of one type if given), skipping bad data."""
    m = _open(path)
    try:
        while True:
            try:
                msg = m.recv_match(type=type_) if type_ else m.recv_match()
            except Exception as e:
                raise TlogError(f"{path}: not a readable tlog ({e})") from None
            if msg is None:
                return
            if msg.get_type() != "BAD_DATA":
                yield msg
    finally:
        m.close()


def _message_class(name: str):
    import importlib

    dialect = importlib.import_module(f"pymavlink.dialects.v20.{DIALECT}")
    for cls in dialect.mavlink_map.values():
        if cls.msgname == name:
            return cls
    raise TlogError(f"unknown MAVLink message {name!r}")


def parse_field(spec: str) -> tuple[str, str, int | None]:
    """``'MSG.field'`` or ``'MSG.field[i]'`` -> (MSG, field, index or None), checked against the
    MAVLink dialect."""
    mt = _SPEC.match(spec)
    if not mt:
        raise TlogError(f"bad field {spec!r} (want MSG.field or MSG.field[i], e.g. ODOMETRY.z)")
    name, field, idx = mt.group(1), mt.group(2), mt.group(3)
    cls = _message_class(name)
    if field not in cls.fieldnames:
        raise TlogError(f"message {name} has no field {field!r} (fields: {', '.join(cls.fieldnames)})")
    length = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=False)).get(field, 0)
    if idx is not None:
        if not length:
            raise TlogError(f"{name}.{field} is not an array, cannot index it")
        if int(idx) >= length:
            raise TlogError(f"{name}.{field} has {length} elements, index {idx} is out of range")
        return name, field, int(idx)
    if length:
        raise TlogError(f"{name}.{field} is an array of {length}: give an element, {spec}[0]")
    return name, field, None


def run_epoch(path: str) -> int | None:
    """The lockstep tlog epoch [s] of the run that wrote ``path``: ``tlog_epoch_s`` of the
    runner's summary in the same folder (None: no summary, or a real-time run)."""
    folder = os.path.dirname(os.path.abspath(path))
    for name in ("summary.json", "plant_summary.json"):
        try:
            with open(os.path.join(folder, name)) as f:
                ep = json.load(f).get("tlog_epoch_s")
        except (OSError, ValueError, AttributeError):
            continue
        if isinstance(ep, int) and not isinstance(ep, bool) and ep >= 0:
            return ep
    return None


def time_origin(path: str) -> tuple[float, str]:
    """(start [s since 1970], what it is) of the ``--x time`` axis of ``path``: the run's tlog
    epoch (:func:`run_epoch`: the axis is then the simulated time), else the first message's
    stamp. Raises :class:`TlogError` on bad input."""
    ep = run_epoch(path)
    if ep is not None:
        return float(ep), "simulated time [s] (tlog time - epoch)"
    first = next(iter(_messages(path)), None)
    if first is None:
        raise TlogError(f"{path}: not a tlog (no MAVLink messages in it)")
    return float(first._timestamp), "tlog time [s] from the first message"


def series(path: str, spec: str, x: str = "time") -> tuple[np.ndarray, np.ndarray]:
    """(t [s], values) of the field ``spec`` (``MSG.field`` or ``MSG.field[i]``) in the tlog
    ``path``; ``t`` is the tlog time stamp from :func:`time_origin` (``x='time'``: in lockstep
    the simulated time) or the message's own ``time_usec`` / ``time_boot_ms``
    (``x='time_usec'``). Raises :class:`TlogError` on bad input."""
    if x not in ("time", "time_usec"):
        raise TlogError(f"bad --x {x!r} (time or time_usec)")
    name, field, idx = parse_field(spec)
    cls = _message_class(name)
    if x == "time_usec":
        if "time_usec" in cls.fieldnames:
            tfield, tscale = "time_usec", 1e-6
        elif "time_boot_ms" in cls.fieldnames:
            tfield, tscale = "time_boot_ms", 1e-3
        else:
            raise TlogError(f"message {name} has neither time_usec nor time_boot_ms (use --x time)")
    t, v = [], []
    for msg in _messages(path, name):
        val = getattr(msg, field)
        t.append(getattr(msg, tfield) * tscale if x == "time_usec" else msg._timestamp)
        v.append(val[idx] if idx is not None else val)
    if not t:
        if next(iter(_messages(path)), None) is None:
            raise TlogError(f"{path}: not a tlog (no MAVLink messages in it)")
        raise TlogError(f"no {name} messages in {path}")
    t = np.asarray(t, dtype=float)
    if x == "time":
        t -= time_origin(path)[0]
    return t, np.asarray(v, dtype=float)


def list_tlog(path: str) -> str:
    """The message types of a tlog with their counts and fields, one line each."""
    counts: Counter[str] = Counter()
    fields: dict[str, list[str]] = {}
    for msg in _messages(path):
        name = msg.get_type()
        counts[name] += 1
        fields.setdefault(name, list(msg.get_fieldnames()))
    if not counts:
        raise TlogError(f"{path}: not a tlog (no MAVLink messages in it)")
    width = max(map(len, counts))
    return "\n".join(f"{name:<{width}}  {counts[name]:>8}  {', '.join(fields[name])}"
                     for name in sorted(counts))


def plot(path: str, specs: list[str], out: str, x: str = "time") -> None:
    """Plot each field of ``specs`` against time into the image ``out`` (one panel per field)."""
    data = [(spec, *series(path, spec, x)) for spec in specs]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(data), 1, sharex=True, squeeze=False,
                             figsize=(8, 2.2 + 1.8 * len(data)))
    for ax, (spec, t, v) in zip(axes[:, 0], data, strict=True):
        ax.plot(t, v, lw=1.0)
        base = spec.split("[")[0]
        ax.set_ylabel(f"{spec} [m], down" if base in DEPTH_FIELDS else spec)
        if base in DEPTH_FIELDS:
            ax.invert_yaxis()
        ax.grid(True, alpha=0.3)
    if x == "time":
        origin, xlabel = time_origin(path)
        xlabel += f", start {time.strftime('%Y-%m-%d %H:%M:%S', time.gmtime(origin))} UTC"
    else:
        xlabel = "message time_usec / time_boot_ms [s]"
    axes[-1, 0].set_xlabel(xlabel)
    axes[0, 0].set_title(os.path.basename(path))
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=100)
    except OSError as e:
        raise TlogError(f"cannot write {out}: {e.strerror or e}") from None
    finally:
        plt.close(fig)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints the usage too)
        print(f"plot_tlog: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def main(argv: list[str] | None = None) -> int:
    p = _Parser(prog="plot_tlog", description=__doc__.split("\n")[0])
    p.add_argument("tlog", help="a MAVLink telemetry log (.tlog)")
    p.add_argument("--field", action="append", default=[], metavar="MSG.field",
                   help="a field to plot, e.g. ODOMETRY.z (repeatable)")
    p.add_argument("--out", help="the image to write, e.g. plot.png")
    p.add_argument("--x", choices=("time", "time_usec"), default="time",
                   help="time axis: the tlog time stamp from the run's start (default; "
                   "lockstep: the simulated time) or the message's own time")
    p.add_argument("--list", action="store_true", help="print the message types and fields present")
    a = p.parse_args(argv)
    try:
        if a.list:
            print(list_tlog(a.tlog))
            return 0
        if not a.field:
            raise TlogError("give at least one --field MSG.field (or --list)")
        if not a.out:
            raise TlogError("give --out FILE.png")
        for spec in a.field:
            parse_field(spec)  # all names checked before reading the file
        plot(a.tlog, a.field, a.out, a.x)
        print(f"wrote {a.out}")
        return 0
    except TlogError as e:
        print(f"plot_tlog: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
