#!/usr/bin/env python3
"""Write tests/vectors/dronecan_frames.txt: reference frames of the DroneCAN fin-servo profile.

The frames come from pydronecan (``dronecan``: the DSDL types of uavcan.equipment.actuator and
uavcan.protocol, ``dronecan.transport.Transfer(...).to_frames()``), so any other implementation
(firmware_c/src/dronecan_codec.c) can be checked against them byte for byte. Deterministic
(seeded); docs/dronecan.md fixes the protocol.

    python tools/gen_dronecan_vectors.py            # rewrite the file
    python tools/gen_dronecan_vectors.py --check    # exit 1 if the committed file is out of date

Line kinds (space-separated key=value):

    f16 f32=XXXXXXXX f16=XXXX sat=XXXX back=XXXXXXXX
        float32 bits -> f16_from_f32 (f16), the saturated float16 field's bits (sat), and
        f32_from_f16(f16) as float32 bits (back; a NaN: compare NaN and sign only)
    encode msg=M [values=V,...] frames=F,...
        encoding message M gives exactly frames F (and decoding them, frame by frame, gives M
        back on the last one); values: the floats the float16 fields were set from (repr)
    rx frames=F,... expect=R,... [msg=M] pydronecan=same|accepts
        frames fed one by one to a fresh receiver: R is each frame's result (PENDING, DONE or
        the error name of autopilot/data/shared.toml, without AUV_E_); msg is the transfer of
        the last DONE; pydronecan says what pydronecan's TransferManager + from_frames do with
        the same frames: the same transfers of the three types (same), or it accepts one the C
        receiver refuses (accepts: the C receiver is stricter there, firmware_c/README.md)

Messages M (hex fields are float16 bits):
    AC/prio/src/tid/actuator_id:command_type:F16,...      uavcan.equipment.actuator.ArrayCommand
    ST/prio/src/tid/actuator_id:position:force:speed:power_rating_pct     ...actuator.Status
    NS/prio/src/tid/uptime_sec:health:mode:sub_mode:vendor_specific_status_code  NodeStatus
Frames F: ID#DATA (29-bit id in hex, candump style), s:ID#DATA for a standard 11-bit frame.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import random
import struct
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "vectors" / "dronecan_frames.txt"
SEED = 20261215

#: the float edge values of the float16 fields (rad, rad/s): the profile's angles, the float16
#: range's limits and beyond, subnormals, signed zero, NaN and the infinities
EDGES = [0.0, -0.0, 0.5236, -0.5236, 0.5235987755982988, math.pi, -math.pi, 1.0, -2.0, 0.1,
         math.nan, math.inf, -math.inf, 65504.0, -65504.0, 65519.99, 65520.0, 70000.0, -70000.0,
         1e300, -1e300, 1e-6, -1e-6, 6.1e-5, 6.103515625e-05, 3e-5, 5.960464477539063e-08,
         2.98e-8, 3e-8, 1e-8, 1e-45, 65503.0, 2047.5, 2048.5, 0.33325, 1e-4]


def _dc():
    import dronecan

    return dronecan


def f32_bits(x: float) -> int:
    return struct.unpack("<I", struct.pack("<f", x))[0]


def f32_of(bits: int) -> float:
    return struct.unpack("<f", struct.pack("<I", bits))[0]


def field_bits(value) -> int:
    """The raw bits of a pydronecan PrimitiveValue."""
    return int(value._bits, 2)


# ---- messages: pydronecan objects <-> canonical strings ------------------------------------
def _transfer(m, prio, src, tid):
    tr = _dc().transport.Transfer(transfer_id=tid, source_node_id=src, payload=m,
                                  transfer_priority=prio)
    tr.msg = m  # a sent transfer's payload is its bytes: keep the message
    return tr


def ac_msg(prio, src, tid, cmds):
    dc = _dc()
    C = dc.uavcan.equipment.actuator.Command
    m = dc.uavcan.equipment.actuator.ArrayCommand(
        commands=[C(actuator_id=a, command_type=t, command_value=v) for a, t, v in cmds])
    return _transfer(m, prio, src, tid)


def st_msg(prio, src, tid, aid, pos, force, speed, pwr):
    dc = _dc()
    m = dc.uavcan.equipment.actuator.Status(actuator_id=aid, position=pos, force=force,
                                            speed=speed, power_rating_pct=pwr)
    return _transfer(m, prio, src, tid)


def ns_msg(prio, src, tid, up, health, mode, sub, vendor):
    dc = _dc()
    m = dc.uavcan.protocol.NodeStatus(uptime_sec=up, health=health, mode=mode, sub_mode=sub,
                                      vendor_specific_status_code=vendor)
    return _transfer(m, prio, src, tid)


def canonical(tr) -> str:
    """M of a pydronecan transfer (sent or received)."""
    p = getattr(tr, "msg", None) or tr.payload
    name = p._type.full_name
    head = f"{tr.transfer_priority}/{tr.source_node_id}/{tr.transfer_id}/"
    if name == "uavcan.equipment.actuator.ArrayCommand":
        cmds = [f"{c.actuator_id}:{c.command_type}:{field_bits(c._fields['command_value']):04X}"
                for c in p.commands]
        return "AC/" + head + ",".join(cmds)
    if name == "uavcan.equipment.actuator.Status":
        f = p._fields
        return "ST/" + head + ":".join([str(p.actuator_id)] + [
            f"{field_bits(f[k]):04X}" for k in ("position", "force", "speed")] +
            [str(p.power_rating_pct)])
    assert name == "uavcan.protocol.NodeStatus", name
    return "NS/" + head + ":".join(str(getattr(p, k)) for k in (
        "uptime_sec", "health", "mode", "sub_mode", "vendor_specific_status_code"))


# ---- frames -------------------------------------------------------------------------------
def fr(fid: int, data: bytes, ext: bool = True) -> tuple[int, bytes, bool]:
    return fid, bytes(data), ext


def frames_of(tr) -> list[tuple[int, bytes, bool]]:
    return [fr(f.message_id, bytes(f.bytes)) for f in tr.to_frames()]


def fmt_frames(frames) -> str:
    return ",".join(("" if ext else "s:") + f"{fid:X}#{data.hex().upper()}"
                    for fid, data, ext in frames)


def raw_frames(dtid, seed, payload: bytes, prio, src, tid, multi: bool = False):
    """Frames of an arbitrary payload, framed as pydronecan's to_frames does (for payloads no
    pydronecan message gives: too long, wrong length)."""
    fid = (prio << 24) | (dtid << 8) | src
    rem = bytes(payload)
    if len(rem) > 7 or multi:
        dc = _dc()
        crc = dc.dsdl.common.crc16_from_bytes(payload, initial=seed)
        rem = bytes([crc & 0xFF, crc >> 8]) + rem
    out, k = [], 0
    while True:
        chunk, rem = rem[:7], rem[7:]
        tail = (0x80 if k == 0 else 0) | (0x40 if not rem else 0) | (0x20 if k % 2 else 0) | tid
        out.append(fr(fid, chunk + bytes([tail])))
        k += 1
        if not rem:
            return out


def with_tail(f, tail: int):
    fid, data, ext = f
    return fid, data[:-1] + bytes([tail]), ext


def flip(f, i: int, mask: int = 0x01):
    fid, data, ext = f
    b = bytearray(data)
    b[i] ^= mask
    return fid, bytes(b), ext


# ---- pydronecan as a receiver -------------------------------------------------------------
def pydronecan_receive(frames) -> list[str]:
    """The transfers of the three types pydronecan's TransferManager + Transfer.from_frames
    take from the frames (29-bit message frames only: pydronecan's frame object has no
    extended flag)."""
    dc = _dc()
    tm = dc.transport.TransferManager()
    got = []
    for fid, data, ext in frames:
        if not ext or not data or len(data) > 8 or fid >> 29:
            continue
        done = tm.receive_frame(dc.transport.Frame(fid, data))
        if done is None:
            continue
        t = dc.transport.Transfer()
        try:
            t.from_frames(done)
        except Exception:  # noqa: BLE001 - pydronecan raises TransferError, ValueError, ...
            continue
        if t.service_not_message or t.source_node_id == 0 or t.data_type_id not in (
                1010, 1011, 341):
            continue  # not one of the codec's three message types
        got.append(canonical(t))
    return got


# ---- the file -----------------------------------------------------------------------------
def generate() -> str:
    dc = _dc()
    rng = random.Random(SEED)
    lines = [
        "# DroneCAN fin-servo reference frames, generated by tools/gen_dronecan_vectors.py with",
        f"# pydronecan (dronecan {dc.version.__version__}). Do not edit; regenerate.",
        "# f16 f32= f16= sat= back= | encode msg= [values=] frames= |"
        " rx frames= expect= [msg=] pydronecan=",
    ]

    # -- float16 conversions
    bits = sorted({f32_bits(v) for v in EDGES if not (math.isfinite(v) and abs(v) > 3.4e38)})
    bits += [0xFFC00000, 0x7F800001, 0xFF800001, 0x7FFFFFFF, 0x00000001, 0x80000001, 0x007FFFFF,
             0x00800000, 0x33000000, 0x33000001, 0xB3000000, 0x337FFFFF, 0x387FC000, 0x387FE000,
             0x387FF000, 0x38800000, 0x477FE000, 0x477FEFFF, 0x477FF000, 0x7F7FFFFF, 0xFF7FFFFF]
    # the exponents float16 spans (and beyond), mantissas at the rounding boundaries
    for e in [0, 1, 254, 255] + list(range(96, 146)):
        for m in (0, 0x000FFF, 0x001000, 0x001FFF, 0x002000, 0x003000, 0x7FF000, 0x7FFFFF):
            bits.append((e << 23) | m)
    bits += [rng.getrandbits(32) for _ in range(300)]
    seen = set()
    f16_lines = 0
    for b in bits:
        if b in seen:
            continue
        seen.add(b)
        x = f32_of(b)
        h = dc.transport.f16_from_f32(x)
        cmd = dc.uavcan.equipment.actuator.Command(command_value=x)
        sat = field_bits(cmd._fields["command_value"])
        back = f32_bits(dc.transport.f32_from_f16(h))
        lines.append(f"f16 f32={b:08X} f16={h:04X} sat={sat:04X} back={back:08X}")
        f16_lines += 1

    # -- encode: ArrayCommand
    prios = [0, 1, 16, 31]
    nodes = [1, 10, 127]
    tid = 0
    for i, v in enumerate(EDGES):
        tr = ac_msg(prios[i % 4], nodes[i % 3], tid % 32, [(1, 1, v)])
        lines.append(f"encode msg={canonical(tr)} values={v!r} frames={fmt_frames(frames_of(tr))}")
        tid += 1
    for n in list(range(1, 16)) + [15, 15, 2, 2, 8]:
        cmds = []
        for _ in range(n):
            v = rng.choice([rng.uniform(-math.pi, math.pi), rng.choice(EDGES),
                            rng.uniform(-1e5, 1e5)])
            cmds.append((rng.randrange(256), rng.randrange(256), v))
        tr = ac_msg(rng.choice(prios), rng.choice(nodes), tid % 32, cmds)
        vals = ",".join(repr(c[2]) for c in cmds)
        lines.append(f"encode msg={canonical(tr)} values={vals} frames={fmt_frames(frames_of(tr))}")
        tid += 1
    # COMMAND_TYPE_UNITLESS (DC_CMD_TYPE = 0): [-1, 1] and its edges (no random draw here:
    # the vectors after these are unchanged)
    for i, v in enumerate((1.0, -1.0, 0.5, -0.5, 0.0, 10.0 / 30.0, 2.0 ** -11, 1.0 - 2.0 ** -11)):
        tr = ac_msg(1, 10, i, [(1, 0, v)])
        lines.append(f"encode msg={canonical(tr)} values={v!r} frames={fmt_frames(frames_of(tr))}")
    for t in range(32):  # every transfer id: the tail byte
        v = rng.uniform(-0.5236, 0.5236)
        tr = ac_msg(1, 10, t, [(1, 1, v)])
        lines.append(f"encode msg={canonical(tr)} values={v!r} frames={fmt_frames(frames_of(tr))}")
    for _ in range(60):
        n = rng.randint(1, 15)
        cmds = [(rng.randrange(256), rng.randrange(5), rng.uniform(-4.0, 4.0)) for _ in range(n)]
        tr = ac_msg(rng.randrange(32), rng.randint(1, 127), rng.randrange(32), cmds)
        vals = ",".join(repr(c[2]) for c in cmds)
        lines.append(f"encode msg={canonical(tr)} values={vals} frames={fmt_frames(frames_of(tr))}")

    # -- encode: Status (two frames: CRC, toggle)
    for t in range(32):
        pos = EDGES[t % len(EDGES)]
        spd = EDGES[(t * 7 + 3) % len(EDGES)]
        pwr = [0, 1, 64, 100, 126, 127][t % 6]
        prio = [16, 0, 31][t % 3]
        src = [20, 1, 127][t % 3]
        tr = st_msg(prio, src, t, [1, 0, 255][t % 3], pos, 0.0 if t % 4 else -0.0, spd, pwr)
        lines.append(f"encode msg={canonical(tr)} values={pos!r},{0.0 if t % 4 else -0.0!r},"
                     f"{spd!r} frames={fmt_frames(frames_of(tr))}")
    for _ in range(40):
        vals = [rng.choice([rng.uniform(-math.pi, math.pi), rng.choice(EDGES),
                            rng.uniform(-100.0, 100.0)]) for _ in range(3)]
        tr = st_msg(rng.randrange(32), rng.randint(1, 127), rng.randrange(32), rng.randrange(256),
                    *vals, rng.randrange(128))
        lines.append(f"encode msg={canonical(tr)} values={','.join(map(repr, vals))}"
                     f" frames={fmt_frames(frames_of(tr))}")

    # -- encode: NodeStatus
    ups = [0, 1, 59, 3600, 0x01020304, 2**31, 2**32 - 1]
    k = 0
    for health in range(4):
        for mode in (0, 1, 2, 3, 7):
            for sub in (0, 5, 7):
                vendor = [0, 0xFFFF, 0x0103, 0x8001, 0x00FF][k % 5]
                tr = ns_msg([20, 0, 31][k % 3], nodes[k % 3], k % 32, ups[k % len(ups)], health,
                            mode, sub, vendor)
                lines.append(f"encode msg={canonical(tr)} frames={fmt_frames(frames_of(tr))}")
                k += 1
    for up in ups:
        tr = ns_msg(20, 10, 7, up, 0, 0, 0, 0)
        lines.append(f"encode msg={canonical(tr)} frames={fmt_frames(frames_of(tr))}")
    for _ in range(20):
        tr = ns_msg(rng.randrange(32), rng.randint(1, 127), rng.randrange(32),
                    rng.getrandbits(32), rng.randrange(4), rng.randrange(8), rng.randrange(8),
                    rng.getrandbits(16))
        lines.append(f"encode msg={canonical(tr)} frames={fmt_frames(frames_of(tr))}")

    # -- rx: malformed frame sequences, the expected results from the spec
    st = st_msg(16, 20, 5, 1, 0.25, 0.0, -1.5, 127)
    f1, f2 = frames_of(st)
    s_ok = canonical(st)
    ns = ns_msg(20, 20, 9, 3600, 0, 0, 0, 0x0101)
    (n1,) = frames_of(ns)
    ac15 = ac_msg(1, 10, 3, [(i + 1, 1, 0.01 * i) for i in range(15)])
    acf = frames_of(ac15)
    assert len(acf) == 9
    ac1 = ac_msg(1, 10, 4, [(1, 1, 0.5)])
    (a1,) = frames_of(ac1)
    P, D = "PENDING", "DONE"
    AC, STID, NSID = 1010, 1011, 341
    sig_crc = {AC: ac15.data_type_crc, STID: st.data_type_crc, NSID: ns.data_type_crc}
    st_payload = bytes(st.payload)  # the sent transfer's bytes
    fid1 = f1[0]
    tail1, tail2 = f1[1][-1], f2[1][-1]

    def restamp(f, fid):
        return fid, f[1], f[2]

    cases = [
        # (frames, expect, msg or None, pydronecan)
        ([f1, f2], [P, D], s_ok, "same"),
        ([flip(f1, 0)], [P], None, "same"),
        ([flip(f1, 0), f2], [P, "DC_BAD_CRC"], None, "same"),
        ([flip(f1, 1, 0x80), f2], [P, "DC_BAD_CRC"], None, "same"),
        ([f1, flip(f2, 0)], [P, "DC_BAD_CRC"], None, "same"),
        ([flip(f1, 6, 0x10), f2], [P, "DC_BAD_CRC"], None, "same"),
        ([f2, f1], ["DC_MISSED_START", P], None, "same"),
        ([f2, f1, f2], ["DC_MISSED_START", P, D], s_ok, "same"),
        ([f1, with_tail(f2, tail2 & ~0x20)], [P, "DC_BAD_TOGGLE"], None, "same"),
        ([with_tail(f1, tail1 | 0x20), f2], ["DC_BAD_TOGGLE", "DC_MISSED_START"], None, "same"),
        ([f1, with_tail(f2, (tail2 & ~0x1F) | ((tail2 + 1) & 0x1F))], [P, "DC_TRANSFER_ID"],
         None, "same"),
        ([f1, with_tail(f2, (tail2 & ~0x1F) | ((tail2 + 1) & 0x1F)), f2],
         [P, "DC_TRANSFER_ID", D], s_ok, "same"),
        ([f1, with_tail(f2, tail2 | 0x80)], [P, "DC_BAD_TOGGLE"], None, "same"),
        ([f1, with_tail(f2, tail2 | 0x80), f2], [P, "DC_BAD_TOGGLE", "DC_MISSED_START"], None,
         "same"),
        ([with_tail(f1, tail1 | 0x40)], ["DC_PAYLOAD_SHORT"], None, "same"),
        ([f1, f1, f2], [P, P, D], s_ok, "same"),
        ([f1, n1, f2], [P, D, D], canonical(ns) + ";" + s_ok, "same"),
        ([f1, restamp(f2, (fid1 & ~0x7F) | 21)], [P, "DC_MISSED_START"], None, "same"),
        ([f1, restamp(f2, (fid1 & ~0x7F) | 21), f2], [P, "DC_MISSED_START", D], s_ok, "same"),
        ([f1, restamp(f2, fid1 + (1 << 24)), f2], [P, "DC_MISSED_START", D], s_ok, "same"),
        ([f1, (f2[0], f2[1][:-1] + b"\x00" + f2[1][-1:], True)], [P, "DC_PAYLOAD_LONG"], None,
         "same"),
        ([(fid1, f1[1], False)], ["DC_NOT_EXTENDED"], None, "same"),
        ([(a1[0] & 0x7FF, a1[1], False)], ["DC_NOT_EXTENDED"], None, "same"),
        ([(a1[0] | 0x80, a1[1], True)], ["DC_SERVICE_FRAME"], None, "same"),
        ([(a1[0] & ~0x7F, a1[1], True)], ["DC_ANONYMOUS_FRAME"], None, "same"),
        ([(n1[0] & ~0x7F, n1[1], True)], ["DC_ANONYMOUS_FRAME"], None, "same"),
        ([((a1[0] & ~0xFFFF00) | (1012 << 8), a1[1], True)], ["DC_UNKNOWN_TYPE"], None, "same"),
        ([((a1[0] & ~0xFFFF00) | (1030 << 8), a1[1], True)], ["DC_UNKNOWN_TYPE"], None,
         "same"),  # esc.RawCommand to pydronecan
        ([((a1[0] & ~0xFFFF00) | (0 << 8), a1[1], True)], ["DC_UNKNOWN_TYPE"], None, "same"),
        ([((a1[0] & ~0xFFFF00) | (0xFFFF << 8), a1[1], True)], ["DC_UNKNOWN_TYPE"], None,
         "same"),
        ([(a1[0], b"", True)], ["DC_BAD_LENGTH"], None, "same"),
        ([(a1[0], a1[1][:-1] + bytes(4) + a1[1][-1:], True)], ["DC_BAD_LENGTH"], None, "same"),
        ([(fid1, f1[1][:6] + f1[1][-1:], True), f2], ["DC_BAD_LENGTH", "DC_MISSED_START"], None,
         "same"),
        ([(a1[0] | (1 << 29), a1[1], True)], ["OUT_OF_RANGE"], None, "same"),
        ([(a1[0] | (1 << 31), a1[1], True)], ["OUT_OF_RANGE"], None, "same"),
        ([(n1[0], n1[1][:6] + n1[1][-1:], True)], ["DC_PAYLOAD_SHORT"], None, "same"),
        ([(a1[0], a1[1][:1] + a1[1][-1:], True)], ["DC_PAYLOAD_SHORT"], None, "same"),
        ([(a1[0], a1[1][:5] + a1[1][-1:], True)], ["DC_PAYLOAD_SHORT"], None, "same"),
        ([a1], [D], canonical(ac1), "same"),
        ([with_tail(a1, a1[1][-1] | 0x20)], ["DC_BAD_TOGGLE"], None, "same"),
        ([with_tail(a1, a1[1][-1] & ~0x40)], ["DC_BAD_LENGTH"], None, "same"),
        (acf, [P] * 8 + [D], canonical(ac15), "same"),
        (acf[:4] + acf[5:], [P] * 4 + ["DC_BAD_TOGGLE"] + ["DC_MISSED_START"] * 3, None, "same"),
        (acf[:3] + acf[2:], [P] * 3 + ["DC_BAD_TOGGLE"] + ["DC_MISSED_START"] * 6, None, "same"),
        (acf[:8] + [flip(acf[8], 0)], [P] * 8 + ["DC_BAD_CRC"], None, "same"),
        (acf[:8] + [a1, acf[8]], [P] * 8 + [D, D], canonical(ac1) + ";" + canonical(ac15),
         "same"),
        (acf[:5] + [acf[0]] + acf[1:], [P] * 6 + [P] * 7 + [D], canonical(ac15), "same"),
        (acf[:8] + [with_tail(acf[8], acf[8][1][-1] & ~0x40)], [P] * 8 + ["DC_BAD_LENGTH"],
         None, "same"),
    ]
    # payloads no message gives: 16 commands (the C receiver refuses more than 15, pydronecan
    # takes them), Status with extra bytes (pydronecan ignores them), a lone-frame NodeStatus
    # CRC seeded with another type's signature, an empty ArrayCommand (0 commands: valid)
    p16 = b"".join(bytes([i + 1, 1, 0, 0x3C]) for i in range(16))
    f16 = raw_frames(AC, sig_crc[AC], p16, 1, 10, 6)
    assert len(f16) == 10
    cases.append((f16, [P] * 8 + ["DC_ARRAY_LENGTH", "DC_MISSED_START"], None, "accepts"))
    p62 = p16[:62]
    cases.append((raw_frames(AC, sig_crc[AC], p62, 1, 10, 6),
                  [P] * 8 + ["DC_ARRAY_LENGTH", "DC_MISSED_START"], None, "same"))
    p58 = p16[:58]
    cases.append((raw_frames(AC, sig_crc[AC], p58, 1, 10, 6), [P] * 8 + ["DC_PAYLOAD_SHORT"],
                  None, "same"))
    cases.append((raw_frames(STID, sig_crc[STID], st_payload + b"\x00", 16, 20, 5),
                  [P, "DC_PAYLOAD_LONG"], None, "accepts"))
    cases.append((raw_frames(STID, sig_crc[STID], st_payload + bytes(5), 16, 20, 5),
                  [P, "DC_PAYLOAD_LONG", "DC_MISSED_START"], None, "accepts"))
    cases.append((raw_frames(STID, sig_crc[NSID], st_payload, 16, 20, 5), [P, "DC_BAD_CRC"],
                  None, "same"))
    cases.append((raw_frames(STID, sig_crc[STID], st_payload[:7] + b"", 16, 20, 5),
                  ["DC_PAYLOAD_SHORT"], None, "same"))
    e0 = raw_frames(AC, sig_crc[AC], b"", 1, 10, 0)
    cases.append((e0, [D], "AC/1/10/0/", "same"))
    # a NodeStatus sent as a two-frame transfer (valid: the receiver takes any framing)
    ns2 = raw_frames(NSID, sig_crc[NSID], bytes(ns.payload), 20, 20, 9, multi=True)
    cases.append((ns2, [P, D], canonical(ns), "same"))
    # every transfer id and the tail byte of the second frame
    for t in (0, 1, 30, 31):
        s = st_msg(16, 20, t, 2, -0.5236, 0.0, 0.0, 100)
        g1, g2 = frames_of(s)
        cases.append(([g1, g2], [P, D], canonical(s), "same"))
        cases.append(([g1, with_tail(g2, g2[1][-1] ^ 0x01)], [P, "DC_TRANSFER_ID"], None, "same"))

    n_rx = 0
    for frames, expect, msg, pyd in cases:
        assert len(frames) == len(expect), (frames, expect)
        py = pydronecan_receive(frames)
        want = msg.split(";") if msg else []
        if pyd == "same":
            assert py == want, (fmt_frames(frames), py, want)
        else:
            assert pyd == "accepts" and py and not want, (fmt_frames(frames), py)
        line = f"rx frames={fmt_frames(frames)} expect={','.join(expect)}"
        if msg:
            line += f" msg={want[-1]}"
        lines.append(line + f" pydronecan={pyd}")
        n_rx += 1
    n_enc = sum(1 for ln in lines if ln.startswith("encode "))
    lines.insert(3, f"# {f16_lines} f16 lines, {n_enc} encode lines, {n_rx} rx lines")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is out of date")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    text = generate()
    out = pathlib.Path(a.out)
    if a.check:
        if not out.exists() or out.read_text() != text:
            print(f"{out} is out of date: run tools/gen_dronecan_vectors.py", file=sys.stderr)
            return 1
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out} ({text.count(chr(10))} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
