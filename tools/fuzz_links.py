#!/usr/bin/env python3
"""Fuzz the autopilot's MAVLink input paths (plant port and ground-station port) over UDP.

A running ``auv-autopilot`` (lockstep, armed) gets a valid plant sample every few inputs and,
between them, fuzz inputs of four kinds: frames of random common-dialect messages with random
field values (NaN, Inf, extremes) and a *valid* CRC, so they get past the parser; the same
frames with bits flipped; truncated frames; random bytes. After every sample the test checks
that the autopilot answered, with a finite command. The process must survive to the end.

Spoofing (``spoof=True``, the default), between two genuine samples at most one of each:
valid samples from foreign MAVLink ids (from another socket, and from the plant's own socket);
a forged time jump (the plant's ids and address, time_usec off by +-1 h or +-10 s); a replay of
an earlier genuine datagram. With ``signed=True`` the plant link is signed
(``--plant-signing-key``): the genuine samples are signed, the spoofs are unsigned, signed with
another key, or replayed signed bytes. No spoof may lock the genuine plant out (every sample is
answered), and every refusal is counted (the counts are returned).

    python tools/fuzz_links.py --n 100000        # the longer run; CI runs a few thousand
    python tools/fuzz_links.py --n 20000 --signed
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from autopilot.runtime import mavlink_codec as codec
from autopilot.runtime.mavlink_codec import mavlink as M

H = 1.0 / 200.0
#: the genuine timeline starts at K0 h = 100 s (so a forged jump back by 10 s is one)
K0 = 20_000
_FLOATS = (0.0, -0.0, 1.0, -1.0, 1e38, -3.4e38, math.nan, math.inf, -math.inf, 1e-45)
_MSG_CLASSES = sorted(M.mavlink_map.values(), key=lambda c: c.id)


def _value(rnd: random.Random, ftype: str, length: int):
    def one():
        if ftype in ("float", "double"):
            return rnd.choice(_FLOATS) if rnd.random() < 0.5 else rnd.uniform(-1e6, 1e6)
        if ftype == "char":
            return bytes(rnd.randrange(256) for _ in range(max(1, length)))
        bits = int("".join(ch for ch in ftype if ch.isdigit()) or "8")
        if ftype.startswith("u"):
            return rnd.choice((0, 2**bits - 1, rnd.randrange(2**bits)))
        return rnd.choice((-(2 ** (bits - 1)), 2 ** (bits - 1) - 1, rnd.randrange(-(2 ** (bits - 1)), 2 ** (bits - 1))))

    if ftype == "char":
        return one()
    if length:
        return [one() for _ in range(length)]
    return one()


def random_frame(rnd: random.Random, mav) -> bytes:
    """A well-formed MAVLink 2 frame (valid CRC) of a random message with random fields."""
    while True:
        cls = rnd.choice(_MSG_CLASSES)
        try:
            args = [
                _value(rnd, t, cls.array_lengths[i] if i < len(cls.array_lengths) else 0)
                for i, t in enumerate(cls.fieldtypes)
            ]
            # fieldtypes follow fieldnames order; the constructor takes fieldnames order
            msg = cls(*args)
            return msg.pack(mav)
        except (struct.error, TypeError, ValueError, OverflowError, AttributeError, IndexError):
            continue


def fuzz_input(rnd: random.Random, mav) -> bytes:
    k = rnd.random()
    if k < 0.55:
        return random_frame(rnd, mav)
    if k < 0.75:
        b = bytearray(random_frame(rnd, mav))
        for _ in range(rnd.randint(1, 4)):
            b[rnd.randrange(len(b))] ^= 1 << rnd.randrange(8)
        return bytes(b)
    if k < 0.9:
        b = random_frame(rnd, mav)
        return b[: rnd.randrange(1, len(b))]
    return bytes(rnd.randrange(256) for _ in range(rnd.randint(1, 300)))


def _sample_bytes(mav, k: int, tu: int | None = None) -> bytes:
    tu = codec.time_usec_of(k, H) if tu is None else tu
    data = b""
    for m in (codec.fin_status_message(tu, 0.0),
              codec.odometry_message(tu, -4.0 + 1.25 * k * H, 15.0, 0.0, 1.25, 0.0, 0.0)):
        data += m.pack(mav)
        mav.seq = (mav.seq + 1) % 256
    return data


def _signed_mav(key: bytes, sysid: int = 1, compid: int = codec.PLANT_COMPID):
    mav = M.MAVLink(None, sysid, compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = int((time.time() - codec.SIGNING_EPOCH_S) * 1e5)
    return mav


def run(n: int, seed: int = 1, out: Path | None = None, per_sample: int = 5,
        spoof: bool = True, signed: bool = False) -> dict:
    """Send ``n`` fuzz inputs (and the spoofs, module doc); return counts. Raises
    AssertionError on a missing or NaN answer."""
    rnd = random.Random(seed)
    tmp = Path(out or tempfile.mkdtemp(prefix="fuzz_links_"))
    tmp.mkdir(parents=True, exist_ok=True)
    key = bytes(rnd.randrange(256) for _ in range(32))
    extra = []
    if signed:
        (tmp / "plant.key").write_bytes(key)
        extra = [f"--plant-signing-key={tmp / 'plant.key'}"]
    spoofer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoofer.bind(("127.0.0.1", 0))
    sent_spoofs = {"foreign_ids": 0, "time_jump": 0, "replay": 0, "wrong_key": 0}
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    plant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant.bind(("127.0.0.1", 0))
    plant.settimeout(2.0)
    ap = subprocess.Popen(
        [sys.executable, "-m", "autopilot.runtime.main", "--controller=saturated",
         "--initial=-4,15,0", "--arm", "--plant-port=0", "--gcs-port=0", "--timeout=10",
         f"--gcs-target=127.0.0.1:{gcs.getsockname()[1]}",
         f"--ready-file={tmp / 'ready.json'}", f"--out={tmp}", *extra],
        start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 20
        while not (tmp / "ready.json").exists():
            if ap.poll() is not None or time.monotonic() > end:
                raise AssertionError(f"autopilot did not start: {ap.communicate()}")
            time.sleep(0.02)
        time.sleep(0.05)
        ports = json.loads((tmp / "ready.json").read_text())
        paddr = ("127.0.0.1", ports["plant_port"])
        gaddr = ("127.0.0.1", ports["gcs_port"])
        mav = _signed_mav(key) if signed else M.MAVLink(None, 1, codec.PLANT_COMPID)
        fmav = M.MAVLink(None, 1, codec.PLANT_COMPID)
        history: list[bytes] = []
        dec = codec.DatagramDecoder(M.MAVLink(None, 250, 1))
        sent = answers = 0
        k = 0
        worst = 0.0
        while sent < n or k == 0:
            tu = codec.time_usec_of(K0 + k, H)
            data = _sample_bytes(mav, k, tu)
            history.append(data)
            del history[:-50]
            plant.sendto(data, paddr)
            got = None
            deadline = time.monotonic() + 3.0
            while got is None and time.monotonic() < deadline:
                try:
                    d, _ = plant.recvfrom(65535)
                except TimeoutError:
                    break
                for m in dec.decode(d):
                    if m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == tu:
                        got = m
            if got is None:
                raise AssertionError(f"no answer to sample {k} after {sent} fuzz inputs "
                                     f"(autopilot alive: {ap.poll() is None})")
            c = got.controls[0]
            if not math.isfinite(c):
                raise AssertionError(f"non-finite command {c} at sample {k}")
            worst = max(worst, abs(c))
            answers += 1
            for _ in range(per_sample):
                if sent >= n:
                    break
                blob = fuzz_input(rnd, fmav)
                (plant if rnd.random() < 0.5 else gcs).sendto(blob, paddr if rnd.random() < 0.6 else gaddr)
                sent += 1
            if spoof:
                _spoof(rnd, k, plant, spoofer, paddr, history, sent_spoofs, signed)
            k += 1
        plant.sendto(M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, 8, 0, 0,
                                                 M.MAV_STATE_POWEROFF, 3).pack(mav), paddr)
        rc = ap.wait(20)
        if rc != 0:
            raise AssertionError(f"autopilot exited {rc}: {ap.communicate()}")
        summ = json.loads((tmp / "summary.json").read_text())
        link = summ.get("link", {})
        pl = link.get("plant", {})
        return {"fuzz_inputs": sent, "samples_answered": answers, "max_abs_command_rad": worst,
                "bad_counted_plant_port": pl.get("bad", {}),
                "bad_counted_gcs_port": link.get("gcs", {}).get("bad", {}),
                "spoofs_sent": sent_spoofs, "foreign_refused": pl.get("foreign"),
                "time_jumps": pl.get("time_jumps"), "signing": pl.get("signing"),
                "finite": summ.get("finite"), "steps": summ.get("steps")}
    finally:
        if ap.poll() is None:
            os.killpg(ap.pid, signal.SIGKILL)
            ap.communicate()
        plant.close()
        gcs.close()
        spoofer.close()


def _spoof(rnd: random.Random, k: int, plant, spoofer, paddr, history: list, sent: dict,
           signed: bool) -> None:
    """At most one spoof of each kind after genuine sample k (module doc)."""
    if rnd.random() < 0.5:  # foreign ids: from another socket, or from the plant's own
        ids = (rnd.randrange(2, 256), rnd.randrange(0, 256))
        sock = spoofer if rnd.random() < 0.5 else plant
        sock.sendto(_sample_bytes(M.MAVLink(None, *ids), k + 1), paddr)
        sent["foreign_ids"] += 1
    if rnd.random() < 0.3:  # a forged time jump with the plant's ids from its address
        off = rnd.choice((3_600_000_000, -3_600_000_000, 10_000_000, -10_000_000))
        tu = max(0, codec.time_usec_of(K0 + k, H) + off)
        mav = M.MAVLink(None, 1, codec.PLANT_COMPID)
        plant.sendto(_sample_bytes(mav, k + 1, tu), paddr)
        sent["time_jump"] += 1
    if rnd.random() < 0.3 and len(history) > 2:  # a replay of an earlier genuine datagram
        plant.sendto(history[rnd.randrange(len(history) - 1)], paddr)
        sent["replay"] += 1
    if signed and rnd.random() < 0.3:  # signed with another key
        mav = _signed_mav(bytes(rnd.randrange(256) for _ in range(32)))
        plant.sendto(_sample_bytes(mav, k + 1), paddr)
        sent["wrong_key"] += 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-spoof", action="store_true", help="no spoofing inputs")
    ap.add_argument("--signed", action="store_true", help="sign the plant link")
    a = ap.parse_args()
    t0 = time.perf_counter()
    r = run(a.n, a.seed, Path(a.out) if a.out else None, spoof=not a.no_spoof, signed=a.signed)
    r["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
